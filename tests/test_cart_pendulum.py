"""Cart–pendulum: underactuated IDA-PBC design of THEORY §10."""

import numpy as np
import pytest
from conftest import SCENARIOS

from nhpbc.controllers.cart_pendulum_controller import CartPendulumController
from nhpbc.exceptions import ConfigurationError, MatchingConditionsFailed
from nhpbc.io import load_scenario
from nhpbc.models.cart_pendulum import CartPendulumModel, CartPendulumParameters
from nhpbc.simulation import simulate
from nhpbc.simulation.analysis import Tolerances, summarize


def _law(length):
    model = CartPendulumModel(CartPendulumParameters(length=length))
    return CartPendulumController(model, goal_z=[1.0], K_z=20.0)


def _states(count, seed=0):
    rng = np.random.default_rng(seed)
    for _ in range(count):
        yield np.array([rng.uniform(-1.3, 1.3), rng.uniform(-3, 3)]), rng.normal(0, 1, 2)


@pytest.mark.parametrize("length", [1.0, 2.0])
def test_all_matching_conditions_hold(length):
    law = _law(length)
    worst = 0.0
    for q, p in _states(50):
        residuals = law.compute_matching_residuals(law.model.reduce(q, p))
        worst = max(worst, np.max(np.abs(residuals.kinetic)), np.max(np.abs(residuals.potential)))
        M_d, _ = law.design.desired_inertia(q)
        _, Psi = law.design.cooperative_variable(q)
        worst = max(worst, np.max(np.abs(law.design.annihilator(q) @ M_d @ Psi)))
    assert worst < 1e-9


def test_opposite_sign_of_W_is_refused():
    """Acosta et al. print W with the other sign; that J fails the kinetic condition."""
    law = _law(1.0)
    design = law.design
    law._J_function = lambda state: -design.interconnection(state)
    with pytest.raises(MatchingConditionsFailed, match="kinetic"):
        law.check_matching(design.sample)


def test_derivatives_of_the_design():
    law = _law(2.0)
    design = law.design
    h = 1e-6
    for q, _ in _states(10, seed=1):
        e = np.array([h, 0.0])
        dM = (design.desired_inertia(q + e)[0] - design.desired_inertia(q - e)[0]) / (2 * h)
        assert np.max(np.abs(design.desired_inertia(q)[1][:, :, 0] - dM)) < 1e-8
        dV = (design.shaping_value(q + e) - design.shaping_value(q - e)) / (2 * h)
        assert abs(design.shaping_gradient(q)[0] - dV) < 1e-5 * max(1.0, abs(dV))
        dz = (design.cooperative_variable(q + e)[0] - design.cooperative_variable(q - e)[0]) / (
            2 * h
        )
        assert abs(design.cooperative_variable(q)[1][0, 0] - dz[0]) < 1e-5


def test_closed_loop_and_energy_rate():
    law = _law(1.0)
    model = law.model
    h = 1e-7
    for q, p in _states(10, seed=2):
        state = model.reduce(q, p)
        qdot, pdot = model.dynamics(state, law.compute_input(state))
        qdot_d, pdot_d = law.desired_dynamics(state)
        assert np.max(np.abs(qdot - qdot_d)) < 1e-12
        assert np.max(np.abs(pdot - pdot_d)) < 1e-8 * max(1.0, np.max(np.abs(pdot)))
        H = lambda qq, pp: law.compute_energy(model.reduce(qq, pp)).H_d  # noqa: E731
        rate = (H(q + h * qdot, p + h * pdot) - H(q - h * qdot, p - h * pdot)) / (2 * h)
        expected = law.compute_energy_rate(state)
        assert expected <= 0.0
        assert abs(rate - expected) < 1e-5 * max(1.0, abs(expected))


def test_no_damping_is_refused():
    model = CartPendulumModel()
    with pytest.raises(ConfigurationError, match="no damping"):
        CartPendulumController(model, goal_z=[0.0], K_z=1.0, damping=0.0, K_d=0.0)


def test_upright_scenario():
    scenario = load_scenario(SCENARIOS / "cart_pendulum_upright.yaml")
    result = simulate(scenario.agents, scenario.options)
    entry = summarize(scenario.agents, result, scenario.options.duration, Tolerances())["agents"][
        "pendulum"
    ]
    assert entry["status"] == "converged"
    assert entry["position_error"] <= 1e-3 and entry["orientation_error"] <= 1e-3
    assert entry["matching_residual_max"] < 1e-9
    assert entry["Hd_max_increase"] <= 1e-8 * entry["Hd_initial"]
    assert np.max(np.abs(result.agents["pendulum"].q[:, 0])) < np.pi / 2


def test_initial_angle_outside_the_design_domain_exits_2(tmp_path, capsys):
    import yaml

    from nhpbc.cli import main

    data = yaml.safe_load((SCENARIOS / "cart_pendulum_upright.yaml").read_text())
    data["agents"][0]["initial"]["q"] = [1.7, 0.0]
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(data))
    assert main(["validate", str(path)]) == 2
    message = capsys.readouterr().err
    assert "error: agents[0].initial.q" in message and "pi/2" in message


def test_batched_matching_residuals_vanish_at_random_states():
    """N cart–pendulums with their own L and gains, stacked: every condition ≈ 0 over [N, ...]."""
    from nhpbc.batching import stack

    count = 5
    laws = [
        CartPendulumController(
            CartPendulumModel(CartPendulumParameters(length=0.5 + 0.4 * i)),
            goal_z=[0.3 * i],
            K_z=5.0 + i,
            K_d=0.1 * i,
            k=0.04 + 0.01 * i,
            m22=0.01 + 0.003 * i,
        )
        for i in range(count)
    ]
    law = stack(laws)
    assert np.shape(law.model.b) == (count,) and np.shape(law.design.k) == (count,)
    rng = np.random.default_rng(8)
    for _ in range(5):
        q = np.stack([rng.uniform(-1.3, 1.3, count), rng.uniform(-3, 3, count)], axis=1)
        p = rng.normal(0, 1, (count, 2))
        state = law.model.reduce(q, p)
        residuals = law.compute_matching_residuals(state)
        assert residuals.kinetic.shape == residuals.potential.shape == (count, 1)
        assert np.max(np.abs(residuals.kinetic)) < 1e-9
        assert np.max(np.abs(residuals.potential)) < 1e-9
        M_d, _ = law.design.desired_inertia(q)
        _, Psi = law.design.cooperative_variable(q)
        assert np.max(np.abs(law.design.annihilator(q) @ M_d @ Psi)) < 1e-9
        for j, own in enumerate(laws):
            alone = own.compute_matching_residuals(own.model.reduce(q[j], p[j]))
            assert np.max(np.abs(residuals.kinetic[j] - alone.kinetic)) < 1e-13
            assert np.max(np.abs(residuals.potential[j] - alone.potential)) < 1e-13
    # A plant whose a differs from the design's: the potential condition fails, member by member.
    law.model.a = 2.0 * law.model.a
    state = law.model.reduce(q, p)
    assert np.min(np.abs(law.compute_matching_residuals(state).potential)) > 1e-3
