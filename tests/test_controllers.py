"""IDA-PBC, PCD and PBSC laws: matching, energy decay, validation."""

import numpy as np
import pytest
from factories import SlidingConstraintModel, knife_edge, offset_drive, paper_drive, random_states

from nhpbc.controllers import IdaPbcController, PbscController, PcdController
from nhpbc.exceptions import (
    ConfigurationError,
    NotInPcdClass,
    NotPositiveDefinite,
    NotSkewSymmetric,
)
from nhpbc.models import KnifeEdgeModel, PcdModel
from nhpbc.potentials import QuadraticPotential, SteeringPotential, SumPotential


def _pcd(model, **kwargs):
    defaults = dict(goal_s=[1.0, -2.0], Q_s=[3.0, 0.5], Q_r=0.8, reduced_damping=[2.0, 1.0])
    defaults.update(kwargs)
    return PcdController(model, **defaults)


def _ida(model):
    V_ds = QuadraticPotential(np.diag([3.0, 0.5]), [1.0, -2.0], [0, 1], 3)
    potential = SumPotential([V_ds, SteeringPotential(model, V_ds, [[0.8]])])
    return IdaPbcController(
        model,
        potential,
        desired_inertia=[[1.5, 0.2], [0.2, 0.4]],
        damping=[[2.0, 0.3], [0.3, 1.0]],
        interconnection=[[0.0, 0.7], [-0.7, 0.0]],
    )


LAWS = {
    "pcd_offset_drive": lambda: _pcd(offset_drive(0.15)),
    "pcd_knife_edge": lambda: _pcd(knife_edge(), reduced_damping=None, damping=[2.0, 1.0]),
    "ida_pbc_offset_drive": lambda: _ida(offset_drive(0.15)),
    "pbsc_offset_drive": lambda: PbscController(
        offset_drive(0.15),
        goal_s=[1.0, -2.0],
        K_s=2.0,
        K_r=3.0,
        r_sequence=[[0.0], [-1.57]],
        reduced_damping=[2.0, 1.0],
    ),
}


@pytest.mark.parametrize("name", LAWS)
def test_closed_loop_equals_desired_dynamics(name):
    """Plant + law = paper eq. ham_desired_eom (fully actuated: exact)."""
    law = LAWS[name]()
    model = law.model
    for q, p_t in random_states(model, 15, seed=21):
        state = model.reduce(q, p_t)
        mode = law.initial_mode(0.0, state)
        tau = law.compute_input(state, mode)
        qdot, p_t_dot = model.dynamics(state, tau)
        qdot_d, p_t_dot_d = law.desired_dynamics(state, mode)
        assert np.max(np.abs(qdot - qdot_d)) < 1e-12
        assert np.max(np.abs(p_t_dot - p_t_dot_d)) < 1e-10 * max(1.0, np.max(np.abs(p_t_dot)))


@pytest.mark.parametrize("name", LAWS)
def test_energy_rate_is_the_damping_term(name):
    """dH_d/dt along the plant under the law = -wᵀ F̃ K_v F̃ᵀ w ≤ 0 (chain rule, FD in q)."""
    law = LAWS[name]()
    model = law.model
    h = 1e-6
    for q, p_t in random_states(model, 10, seed=22):
        state = model.reduce(q, p_t)
        mode = law.initial_mode(0.0, state)
        qdot, p_t_dot = model.dynamics(state, law.compute_input(state, mode))
        H = lambda qq, pp, mode=mode: law.compute_energy(model.reduce(qq, pp), mode).H_d  # noqa: E731
        rate = (H(q + h * qdot, p_t + h * p_t_dot) - H(q - h * qdot, p_t - h * p_t_dot)) / (2 * h)
        expected = law.compute_energy_rate(state, mode)
        assert expected <= 0.0
        assert abs(rate - expected) < 1e-6 * max(1.0, abs(expected))


def test_law_cancels_Y_even_with_zero_J():
    """Without the -Y ∂H̃/∂p̃ term the loop would keep the gyroscopic coupling."""
    law = _pcd(offset_drive(0.2))
    state = law.model.reduce(np.array([0.0, 0.0, 0.5]), np.array([0.3, 1.2]))
    assert np.max(np.abs(state.Y)) > 0.1
    _, p_t_dot = law.model.dynamics(state, law.compute_input(state, law.initial_mode(0, state)))
    _, desired = law.desired_dynamics(state, law.initial_mode(0, state))
    assert np.allclose(p_t_dot, desired, atol=1e-12)


class _ForceOnlyKnifeEdge(KnifeEdgeModel):
    """Underactuated in the constrained space: no steering torque (F̃ = (1, 0)ᵀ)."""

    m = 1
    input_names = ("force",)

    def input_matrix(self, q):
        return np.array([[np.cos(q[2])], [np.sin(q[2])], [0.0]])


def test_matching_residuals_detect_an_unmatched_potential():
    """F̃ not square: a potential in s only is matched, a steering potential is not."""
    model = _ForceOnlyKnifeEdge()
    V_ds = QuadraticPotential(np.eye(2), [1.0, 1.0], [0, 1], 3)
    matched = IdaPbcController(model, V_ds, desired_inertia=np.diag([2.0, 0.5]), damping=[[1.0]])
    unmatched = IdaPbcController(
        model,
        SumPotential([V_ds, SteeringPotential(model, V_ds, [[1.0]])]),
        desired_inertia=np.diag([2.0, 0.5]),
        damping=[[1.0]],
    )
    state = model.reduce(np.array([0.0, 0.0, 0.3]), np.array([0.5, 0.2]))
    good = matched.compute_matching_residuals(state)
    bad = unmatched.compute_matching_residuals(state)
    assert good.potential.shape == (1,) and good.kinetic.shape == (1,)
    assert np.max(np.abs(good.potential)) < 1e-12 and np.max(np.abs(good.kinetic)) < 1e-12
    assert np.max(np.abs(bad.potential)) > 1e-3


def test_fully_actuated_has_no_matching_conditions():
    law = _pcd(offset_drive())
    state = law.model.reduce(np.zeros(3), np.ones(2))
    residuals = law.compute_matching_residuals(state, law.initial_mode(0, state))
    assert residuals.kinetic.size == 0 and residuals.potential.size == 0


def test_gains_are_validated():
    model = offset_drive()
    with pytest.raises(NotPositiveDefinite, match="Q_s"):
        _pcd(model, Q_s=[[1.0, 2.0], [2.0, 1.0]])
    with pytest.raises(NotPositiveDefinite, match="reduced_damping"):
        _pcd(model, reduced_damping=[1.0, -1.0])
    with pytest.raises(NotSkewSymmetric, match="J_r"):
        _pcd(model, J_r=[[0.3]])
    with pytest.raises(ConfigurationError, match="couples the s and r"):
        _pcd(model, reduced_damping=None, damping=[1.0, 2.0])  # unequal wheel damping
    # Equal wheel damping keeps F̃ K_v F̃ᵀ block diagonal.
    _pcd(model, reduced_damping=None, damping=[1.5, 1.5])


def test_pcd_class_is_checked():
    with pytest.raises(NotInPcdClass, match="M_sr"):
        _pcd(offset_drive(0.1, 0.05))  # lateral centre-of-mass offset
    with pytest.raises(NotInPcdClass, match="depends on r only"):
        _pcd(SlidingConstraintModel(offset_drive()))
    offset_drive(0.3).check_pcd_class()  # any longitudinal offset is fine
    knife_edge().check_pcd_class()


def test_pbsc_sequence_must_span():
    with pytest.raises(ConfigurationError, match="span"):
        PbscController(
            paper_drive(),
            goal_s=[4, 4],
            K_s=1.0,
            K_r=1.0,
            r_sequence=[[0.0], [np.pi]],
            reduced_damping=[1.0, 1.0],
        )


def test_branch_switch_guard_and_hold_potential():
    law = _pcd(
        paper_drive(),
        goal_s=[4.0, 4.0],
        goal_r=[0.5],
        Q_r_goal=2.0,
        Q_s=1.0,
        switch=__import__("nhpbc").BranchSwitch(0.01, 0.01),
    )
    model = law.model
    near = model.reduce(np.array([4.0, 4.005, 0.0]), np.zeros(2))
    far = model.reduce(np.array([3.0, 4.0, 0.0]), np.zeros(2))
    mode = law.initial_mode(0.0, near)
    assert law.compute_guards(0.0, near, mode)[0] > 0
    assert law.compute_guards(0.0, far, mode)[0] < 0
    hold = law.transition(0.0, near, mode, 0)
    assert law.branch_code(hold) == 2
    # Branch 2 pulls θ towards θ* = 0.5.
    tau_torque = law.compute_input(near, hold)
    assert (tau_torque[0] - tau_torque[1]) > 0


def test_stall_escape_aims_along_g():
    from nhpbc.controllers import StallEscape

    law = _pcd(paper_drive(), goal_s=[4.0, 4.0], Q_s=1.0, stall_escape=StallEscape())
    state = law.model.reduce(np.array([4.0, 2.0, 0.0]), np.zeros(2))
    mode = law.initial_mode(0.0, state)
    guards = law.compute_guards(0.0, state, mode)
    assert guards[1] > 0  # at rest, abeam, away from the goal
    aim = law.transition(0.0, state, mode, 1)
    assert int(aim.branch) == 3  # re-aim
    target = aim.aim
    assert np.isclose(abs(np.cos(target[0])), 0.0, atol=1e-6)  # heading ±π/2: along g


def test_pcd_model_interface_is_abstract():
    with pytest.raises(TypeError):
        PcdModel()  # type: ignore[abstract]


def test_branch_two_needs_its_own_weight():
    with pytest.raises(ConfigurationError, match="Q_r_goal"):
        _pcd(paper_drive(), goal_r=[0.0])


def test_pbsc_rejects_coupling_damping():
    with pytest.raises(ConfigurationError, match="couples the s and r"):
        PbscController(
            paper_drive(),
            goal_s=[4, 4],
            K_s=1.0,
            K_r=1.0,
            r_sequence=[[0.0], [-1.57]],
            damping=[1.0, 3.0],
        )
