"""Reduced port-Hamiltonian model: Y, gradients, T, power balance, and an
independent Lagrange–d'Alembert simulation."""

import numpy as np
import pytest
from factories import (
    ConstraintOnlyDrive,
    DerivedBasisDrive,
    knife_edge,
    offset_drive,
    random_states,
)
from scipy.integrate import solve_ivp

from nhpbc.models import complex_step_jacobian

MODELS = {
    "offset_drive": lambda: offset_drive(0.15, 0.0),
    "lateral_offset_drive": lambda: offset_drive(0.1, 0.07),
    "knife_edge": knife_edge,
    "constraint_only": lambda: ConstraintOnlyDrive(offset_drive(0.15, 0.05)),
    "derived_basis": lambda: DerivedBasisDrive(offset_drive(0.12, 0.0)),
}


@pytest.mark.parametrize("name", MODELS)
def test_velocity_basis_annihilates_constraints(name):
    model = MODELS[name]()
    for q, _ in random_states(model, 20):
        S = model.velocity_basis(q)
        A = model.constraint_matrix(q)
        assert S.shape == (model.n, model.n - model.k)
        assert np.max(np.abs(A.T @ S)) < 1e-13
        assert np.linalg.matrix_rank(S) == model.n - model.k


def test_generic_Y_equals_closed_form_for_offset_drive():
    """docs/theory.md §3: Y = [[0, m d ω], [-m d ω, 0]] for the differential drive."""
    model = offset_drive(0.15, 0.0)
    m, d = model.parameters.mass, model.parameters.com_offset
    for q, p_t in random_states(model, 30, seed=3):
        state = model.reduce(q, p_t)
        omega = state.nu[1]
        expected = np.array([[0.0, m * d * omega], [-m * d * omega, 0.0]])
        assert np.max(np.abs(state.Y - expected)) < 1e-13
    # And it is not trivially zero.
    assert abs(model.reduce(np.zeros(3), np.array([0.0, 1.0])).Y[0, 1]) > 0.1


@pytest.mark.parametrize("name", MODELS)
def test_Y_is_skew(name):
    model = MODELS[name]()
    for q, p_t in random_states(model, 20, seed=5):
        Y = model.reduce(q, p_t).Y
        assert np.max(np.abs(Y + Y.T)) < 1e-13


def test_lie_bracket_sign_convention():
    """[S1, S2] = (∂S2/∂q) S1 - (∂S1/∂q) S2 = (sin θ, -cos θ, 0): Y_12 = -p^T [S1, S2]."""
    model = offset_drive(0.15, 0.0)
    q = np.array([0.3, -0.2, 0.7])
    dS = model.velocity_basis_jacobian(q)
    S = model.velocity_basis(q)
    bracket = dS[:, 1, :] @ S[:, 0] - dS[:, 0, :] @ S[:, 1]
    assert np.allclose(bracket, [np.sin(0.7), -np.cos(0.7), 0.0], atol=1e-15)
    state = model.reduce(q, np.array([0.4, -0.9]))
    assert np.isclose(state.Y[0, 1], -state.p @ bracket, atol=1e-14)


@pytest.mark.parametrize("name", MODELS)
def test_dH_dq_matches_finite_differences(name):
    model = MODELS[name]()
    h = 1e-6
    for q, p_t in random_states(model, 10, seed=7):
        q[2] = np.clip(q[2], -1.0, 1.0)  # the projected basis of ConstraintOnlyDrive is local
        analytic = model.reduce(q, p_t).dH_dq
        numeric = np.array(
            [
                (model.hamiltonian(q + h * e, p_t) - model.hamiltonian(q - h * e, p_t)) / (2 * h)
                for e in np.eye(model.n)
            ]
        )
        assert np.max(np.abs(analytic - numeric)) < 1e-7 * max(1.0, np.max(np.abs(analytic)))


def test_kinetic_gradient_is_not_trivial_when_reduced_inertia_varies():
    """With the projected basis M̃ = SᵀMS depends on θ, so ∂H̃/∂θ ≠ 0 at fixed p̃."""
    model = ConstraintOnlyDrive(offset_drive(0.15, 0.05))
    q = np.array([0.0, 0.0, 0.4])
    M_t = lambda q: model.velocity_basis(q).T @ model.mass_matrix(q) @ model.velocity_basis(q)  # noqa: E731
    assert np.max(np.abs(M_t(q) - M_t(q + [0, 0, 0.3]))) > 1e-2
    state = model.reduce(q, np.array([1.0, 0.5]))
    assert abs(state.dH_dq[2]) > 1e-3


def test_analytic_derivatives_match_complex_step():
    """The built-in closed forms agree with the generic complex-step derivatives."""
    model = offset_drive(0.12, 0.05)
    for q, _ in random_states(model, 10, seed=11):
        r = q[2:]
        assert (
            np.max(
                np.abs(model.mass_matrix_jacobian(q) - complex_step_jacobian(model.mass_matrix, q))
            )
            < 1e-14
        )
        cs_S = complex_step_jacobian(model.velocity_basis, q)
        assert np.max(np.abs(model.velocity_basis_jacobian(q) - cs_S)) < 1e-14
        cs_A = complex_step_jacobian(model.constraint_matrix_s, r)
        assert np.max(np.abs(model.constraint_matrix_s_jacobian(r) - cs_A)) < 1e-14


def test_complex_step_error_is_round_off():
    """The derivative fallback is exact to round-off, unlike finite differences."""
    f = lambda x: np.array([np.sin(x[0]) * np.exp(x[1]), x[0] ** 3])  # noqa: E731
    x = np.array([0.7, -0.3])
    exact = np.array([[np.cos(0.7) * np.exp(-0.3), np.sin(0.7) * np.exp(-0.3)], [3 * 0.49, 0.0]])
    assert np.max(np.abs(complex_step_jacobian(f, x) - exact)) < 1e-15


def test_derived_basis_is_the_heading():
    """The generalized cross product of A_s = (sin θ, -cos θ) is D_s = (cos θ, sin θ)."""
    model = DerivedBasisDrive(offset_drive())
    for theta in np.linspace(-3, 3, 7):
        assert np.allclose(
            model.unconstrained_basis_s(np.array([theta]))[:, 0], [np.cos(theta), np.sin(theta)]
        )


@pytest.mark.parametrize("name", MODELS)
def test_transformation_inverse(name):
    model = MODELS[name]()
    for q, _ in random_states(model, 10, seed=13):
        T = model.transformation(q)
        assert np.max(np.abs(T @ model.transformation_inverse(q) - np.eye(model.n))) < 1e-12


def test_reduced_momentum_from_velocity():
    """p̃₀ = Sᵀ M q̇₀ with q̇₀ = S ν₀, and ν = M̃⁻¹ p̃ recovers ν₀."""
    model = offset_drive(0.15, 0.05)
    q, nu = np.array([1.0, 2.0, 0.3]), np.array([0.4, -0.8])
    p_t = model.reduced_momentum(q, nu)
    qdot = model.velocity_basis(q) @ nu
    assert np.allclose(p_t, model.velocity_basis(q).T @ model.mass_matrix(q) @ qdot)
    assert np.allclose(model.reduce(q, p_t).nu, nu)
    # Full momenta on the constraint manifold: p = M S M̃⁻¹ p̃, so A^T M^{-1} p = 0.
    state = model.reduce(q, p_t)
    assert np.max(np.abs(model.constraint_matrix(q).T @ np.linalg.solve(state.M, state.p))) < 1e-14


def _input(seed: int, m: int):
    rng = np.random.default_rng(seed)
    amplitude = rng.uniform(0.2, 1.0, (m, 3))
    frequency = rng.uniform(0.3, 2.0, (m, 3))
    phase = rng.uniform(0, 2 * np.pi, (m, 3))
    return lambda t: np.sum(amplitude * np.sin(frequency * t + phase), axis=1)


def test_open_loop_power_balance():
    """dH̃/dt = ỹᵀτ along a random-input run (docs/theory.md §1)."""
    model = offset_drive(0.1, 0.05)
    tau = _input(1, model.m)

    def rhs(t, x):
        state = model.reduce(x[:3], x[3:5])
        qdot, p_t_dot = model.dynamics(state, tau(t))
        return np.concatenate([qdot, p_t_dot, [model.output(state) @ tau(t)]])

    q0 = np.array([0.5, -0.2, 0.4])
    x0 = np.concatenate([q0, model.reduced_momentum(q0, [0.3, -0.5]), [0.0]])
    sol = solve_ivp(rhs, (0, 5), x0, rtol=1e-11, atol=1e-12, dense_output=True)
    H0 = model.hamiltonian(x0[:3], x0[3:5])
    worst = 0.0
    for t in np.linspace(0, 5, 26):
        x = sol.sol(t)
        worst = max(worst, abs(model.hamiltonian(x[:3], x[3:5]) - H0 - x[5]))
    assert worst < 1e-8
    assert abs(sol.y[5, -1]) > 0.1  # the input did exchange energy


def _lagrange_dalembert(params, tau, q0, qdot0, duration):
    """Independent model: M q̈ + Ṁ q̇ - ½ ∂(q̇ᵀ M q̇)/∂q = F τ + A λ, Aᵀ q̇ = 0.

    Closed forms written here from the geometry, not taken from nhpbc.
    """
    m, I0, d, e = params.mass, params.inertia, params.com_offset, params.com_lateral_offset
    R, b = params.wheel_radius, params.half_track

    def rhs(t, x):
        th = x[2]
        qd = x[3:]
        c, s = np.cos(th), np.sin(th)
        M = np.array(
            [
                [m, 0, -m * (d * s + e * c)],
                [0, m, m * (d * c - e * s)],
                [-m * (d * s + e * c), m * (d * c - e * s), I0],
            ]
        )
        dM = np.zeros((3, 3))
        dM[0, 2] = dM[2, 0] = -m * (d * c - e * s)
        dM[1, 2] = dM[2, 1] = -m * (d * s + e * c)
        coriolis = dM @ qd * qd[2] - 0.5 * np.array([0.0, 0.0, qd @ dM @ qd])
        F = np.array([[c, c], [s, s], [b, -b]]) / R
        A = np.array([s, -c, 0.0])
        Adot = np.array([c, s, 0.0]) * qd[2]
        kkt = np.zeros((4, 4))
        kkt[:3, :3] = M
        kkt[:3, 3] = -A
        kkt[3, :3] = A
        rhs_vec = np.concatenate([F @ tau(t) - coriolis, [-Adot @ qd]])
        qdd = np.linalg.solve(kkt, rhs_vec)[:3]
        return np.concatenate([qd, qdd])

    return solve_ivp(
        rhs, (0, duration), np.concatenate([q0, qdot0]), rtol=1e-11, atol=1e-12, dense_output=True
    )


@pytest.mark.parametrize("lateral", [0.0, 0.06])
def test_reduced_plant_matches_lagrange_dalembert(lateral):
    model = offset_drive(0.15, lateral)
    tau = _input(4, 2)
    q0 = np.array([0.2, 0.1, -0.6])
    nu0 = np.array([0.5, 0.8])
    qdot0 = model.velocity_basis(q0) @ nu0

    def rhs(t, x):
        state = model.reduce(x[:3], x[3:])
        return np.concatenate(model.dynamics(state, tau(t)))

    reduced = solve_ivp(
        rhs,
        (0, 5),
        np.concatenate([q0, model.reduced_momentum(q0, nu0)]),
        rtol=1e-11,
        atol=1e-12,
        dense_output=True,
    )
    reference = _lagrange_dalembert(model.parameters, tau, q0, qdot0, 5.0)
    worst = 0.0
    for t in np.linspace(0, 5, 51):
        x = reduced.sol(t)
        qdot = model.reduce(x[:3], x[3:]).qdot
        worst = max(
            worst,
            np.max(np.abs(x[:3] - reference.sol(t)[:3])),
            np.max(np.abs(qdot - reference.sol(t)[3:])),
        )
    assert worst < 1e-6
    # The robot did move and turn (the comparison is not between two rests).
    assert np.ptp(reference.y[2]) > 0.5


def test_dropping_Y_changes_the_trajectory():
    """Y matters: without it the offset drive goes elsewhere (docs/theory.md §1)."""
    model = offset_drive(0.15, 0.0)
    tau = _input(4, 2)
    q0 = np.array([0.2, 0.1, -0.6])
    x0 = np.concatenate([q0, model.reduced_momentum(q0, [0.5, 0.8])])

    def rhs(t, x, keep_y):
        state = model.reduce(x[:3], x[3:])
        qdot, p_t_dot = model.dynamics(state, tau(t))
        if not keep_y:
            p_t_dot = p_t_dot - state.Y @ state.nu
        return np.concatenate([qdot, p_t_dot])

    with_y = solve_ivp(rhs, (0, 5), x0, args=(True,), rtol=1e-10, atol=1e-12)
    without_y = solve_ivp(rhs, (0, 5), x0, args=(False,), rtol=1e-10, atol=1e-12)
    assert np.max(np.abs(with_y.y[:3, -1] - without_y.y[:3, -1])) > 0.05


@pytest.mark.parametrize("d, e", [(0.0, 0.0), (0.12, 0.0), (0.1, -0.05)])
def test_differential_drive_closed_form_reduce_matches_the_generic_construction(d, e):
    from nhpbc.models.differential_drive import DifferentialDriveModel, DifferentialDriveParameters
    from nhpbc.models.model import ConstrainedModel

    model = DifferentialDriveModel(
        DifferentialDriveParameters(mass=2.0, inertia=0.7, com_offset=d, com_lateral_offset=e)
    )
    rng = np.random.default_rng(4)
    for _ in range(20):
        q = rng.uniform(-4, 4, 3)
        p_t = rng.normal(0, 2, 2)
        fast = model.reduce(q, p_t)
        generic = ConstrainedModel.reduce(model, q, p_t)
        for name in fast._fields:
            np.testing.assert_allclose(
                getattr(fast, name), getattr(generic, name), rtol=1e-12, atol=1e-12, err_msg=name
            )


@pytest.mark.parametrize("kind", ["pvtol", "cart_pendulum"])
def test_unit_inertia_closed_form_reduce_matches_the_generic_construction(kind):
    """PVTOL and cart–pendulum (M = S = I): one agent, and a stack with its own parameters."""
    from nhpbc.batching import stack
    from nhpbc.models.cart_pendulum import CartPendulumModel, CartPendulumParameters
    from nhpbc.models.model import ConstrainedModel
    from nhpbc.models.pvtol import PvtolModel, PvtolParameters

    if kind == "pvtol":
        models = [PvtolModel(PvtolParameters(9.0 + i, 0.05 + 0.03 * i)) for i in range(4)]
    else:
        models = [CartPendulumModel(CartPendulumParameters(0.5 + 0.5 * i)) for i in range(4)]
    batch = stack(models)
    n = batch.n
    rng = np.random.default_rng(5)
    for _ in range(10):
        q = rng.uniform(-1.4, 1.4, (4, n))
        p_t = rng.normal(0, 2, (4, n))
        cases = [(batch, q, p_t)] + [(m, q[j], p_t[j]) for j, m in enumerate(models)]
        for model, qq, pp in cases:
            fast = model.reduce(qq, pp)
            generic = ConstrainedModel.reduce(model, qq, pp)
            for name in fast._fields:
                expected = np.broadcast_to(getattr(generic, name), np.shape(getattr(fast, name)))
                np.testing.assert_allclose(
                    getattr(fast, name), expected, rtol=1e-15, atol=1e-15, err_msg=name
                )
        # The closed form is the batch's members, one by one.
        fast = batch.reduce(q, p_t)
        for j, model in enumerate(models):
            np.testing.assert_array_equal(fast.F_t[j], model.reduce(q[j], p_t[j]).F_t)
            np.testing.assert_array_equal(fast.dV_dq[j], model.reduce(q[j], p_t[j]).dV_dq)
