"""PVTOL aircraft: underactuated IDA-PBC, matching conditions, hover."""

import numpy as np
import pytest
from conftest import SCENARIOS

from nhpbc.controllers.pvtol_controller import PvtolController
from nhpbc.exceptions import MatchingConditionsFailed
from nhpbc.io import load_scenario
from nhpbc.models.pvtol import PvtolModel
from nhpbc.simulation import simulate
from nhpbc.simulation.analysis import Tolerances, summarize


@pytest.fixture(scope="module")
def law():
    return PvtolController(PvtolModel(), goal_z=[0.0, 0.0], K_z=1.0, K_d=2.0)


def _states(count, seed=0):
    rng = np.random.default_rng(seed)
    for _ in range(count):
        q = np.concatenate([rng.uniform(-3, 3, 2), rng.uniform(-1.3, 1.3, 1)])
        yield q, rng.normal(0, 1, 3)


def test_input_annihilator():
    model = PvtolModel()
    for q, _ in _states(10):
        F = model.input_matrix(q)
        annihilator = np.array([np.cos(q[2]), np.sin(q[2]), -0.1])
        assert np.max(np.abs(annihilator @ F)) < 1e-15


def test_matching_conditions_hold_at_random_states(law):
    """THEORY §7: kinetic, potential and network conditions to round-off."""
    model = law.model
    worst = 0.0
    for q, p in _states(50, seed=1):
        residuals = law.compute_matching_residuals(model.reduce(q, p))
        worst = max(worst, np.max(np.abs(residuals.kinetic)), np.max(np.abs(residuals.potential)))
        M_d, _ = law.design.desired_inertia(q)
        _, Psi = law.design.cooperative_variable(q)
        worst = max(worst, np.max(np.abs(np.array([np.cos(q[2]), np.sin(q[2]), -0.1]) @ M_d @ Psi)))
    assert worst < 1e-9
    assert law.matching_residual < 1e-9


def test_printed_sign_of_J1_fails_the_kinetic_condition():
    """THEORY §7 prints J₁'s first entry as -2εc: that design is refused at load time."""

    law = PvtolController(PvtolModel(), goal_z=[0.0, 0.0], K_z=1.0, K_d=2.0)
    design = law.design

    def printed(state):
        J = design.interconnection(state)
        M_d, _ = design.desired_inertia(state.q)
        w = np.linalg.solve(M_d, state.p_t)
        extra = -0.5 * design.k1 * design.gamma * (-4.0 * design.eps * np.cos(state.q[2]) * w[0])
        J = J.copy()
        J[0, 1] += extra
        J[1, 0] -= extra
        return J

    law._J_function = printed
    with pytest.raises(MatchingConditionsFailed, match="kinetic"):
        law.check_matching(
            lambda rng: np.concatenate([rng.uniform(-1, 1, 2), rng.uniform(-1, 1, 1)])
        )


def test_desired_inertia_is_positive_definite_and_its_derivative_is_right(law):
    h = 1e-6
    for q, _ in _states(10, seed=2):
        M_d, dM = law.design.desired_inertia(q)
        assert np.min(np.linalg.eigvalsh(M_d)) > 0
        e = np.array([0, 0, h])
        numeric = (law.design.desired_inertia(q + e)[0] - law.design.desired_inertia(q - e)[0]) / (
            2 * h
        )
        assert np.max(np.abs(dM[:, :, 2] - numeric)) < 1e-8


def test_closed_loop_equals_desired_dynamics(law):
    model = law.model
    for q, p in _states(20, seed=3):
        state = model.reduce(q, p)
        qdot, pdot = model.dynamics(state, law.compute_input(state))
        qdot_d, pdot_d = law.desired_dynamics(state)
        assert np.max(np.abs(qdot - qdot_d)) < 1e-12
        assert np.max(np.abs(pdot - pdot_d)) < 1e-9


def test_energy_rate(law):
    model = law.model
    h = 1e-6
    for q, p in _states(10, seed=4):
        state = model.reduce(q, p)
        qdot, pdot = model.dynamics(state, law.compute_input(state))
        H = lambda qq, pp: law.compute_energy(model.reduce(qq, pp)).H_d  # noqa: E731
        rate = (H(q + h * qdot, p + h * pdot) - H(q - h * qdot, p - h * pdot)) / (2 * h)
        expected = law.compute_energy_rate(state)
        assert expected <= 0.0
        assert abs(rate - expected) < 1e-6 * max(1.0, abs(expected))


def test_hover_scenario():
    scenario = load_scenario(SCENARIOS / "pvtol_hover.yaml")
    result = simulate(scenario.agents, scenario.options)
    entry = summarize(scenario.agents, result, scenario.options.duration, Tolerances())["agents"][
        "pvtol"
    ]
    assert entry["status"] == "converged"
    assert entry["position_error"] <= 0.01
    assert entry["matching_residual_max"] < 1e-9
    assert entry["Hd_max_increase"] <= 1e-8 * entry["Hd_initial"]
    q = result.agents["pvtol"].q
    assert np.max(np.abs(q[-1] - [0.0, 0.0, 0.0])) < 0.01  # z* = (0, 0) at θ = 0 is (x, y) = (0, 0)


def test_failing_design_exits_2_from_the_command_line(tmp_path, capsys, monkeypatch):
    """An underactuated design that fails its matching conditions is bad input."""
    from nhpbc.cli import main
    from nhpbc.controllers.pvtol_controller import PvtolDesign

    original = PvtolDesign.interconnection
    monkeypatch.setattr(
        PvtolDesign, "interconnection", lambda self, state: 2.0 * original(self, state)
    )
    out = tmp_path / "out"
    assert main(["run", str(SCENARIOS / "pvtol_hover.yaml"), "-o", str(out), "--quiet"]) == 2
    message = capsys.readouterr().err
    assert "error: agents[0].controller: the kinetic matching condition fails" in message
    assert "Traceback" not in message and not out.exists()


def test_batched_matching_residuals_vanish_at_random_states():
    """N aircraft with their own g, ε and gains, stacked: every condition ≈ 0 over [N, ...]."""
    from nhpbc.batching import stack
    from nhpbc.models.pvtol import PvtolParameters

    count = 6
    laws = [
        PvtolController(
            PvtolModel(PvtolParameters(gravity=9.0 + 0.3 * i, epsilon=0.05 + 0.02 * i)),
            goal_z=[0.1 * i, -0.2 * i],
            K_z=1.0 + i,
            K_d=2.0,
            k1=1.5 + 0.2 * i,
        )
        for i in range(count)
    ]
    law = stack(laws)
    assert np.shape(law.model.parameters.epsilon) == (count,)
    assert np.shape(law.design.k1) == (count,)
    rng = np.random.default_rng(7)
    for _ in range(5):
        q = np.concatenate([rng.uniform(-3, 3, (count, 2)), rng.uniform(-1.3, 1.3, (count, 1))], 1)
        p = rng.normal(0, 1, (count, 3))
        state = law.model.reduce(q, p)
        residuals = law.compute_matching_residuals(state)
        assert residuals.kinetic.shape == residuals.potential.shape == (count, 1)
        assert np.max(np.abs(residuals.kinetic)) < 1e-9
        assert np.max(np.abs(residuals.potential)) < 1e-9
        # F^⊥ M_d M⁻¹ Ψ = 0, the network condition, over the batch.
        M_d, _ = law.design.desired_inertia(q)
        _, Psi = law.design.cooperative_variable(q)
        assert np.max(np.abs(law.design.annihilator(q) @ M_d @ Psi)) < 1e-9
        # Each member alone gives the same residuals (the per-agent API is a batch of none).
        for j, own in enumerate(laws):
            alone = own.compute_matching_residuals(own.model.reduce(q[j], p[j]))
            assert np.max(np.abs(residuals.kinetic[j] - alone.kinetic)) < 1e-13
            assert np.max(np.abs(residuals.potential[j] - alone.potential)) < 1e-13
    # The stack sees the conditions fail where they fail: a plant whose ε is not the design's.
    law.model.parameters = PvtolParameters(gravity=9.81, epsilon=0.3)
    state = law.model.reduce(q, p)
    assert np.min(np.abs(law.compute_matching_residuals(state).potential)) > 1e-2
