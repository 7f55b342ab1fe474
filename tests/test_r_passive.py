"""The r-passivity law of fully actuated arms (nhpbc.team.r_passive, docs/theory.md §9.8).

- the closed loop at seeded random states: q̈ = a, ṙ = τ_c - γ ż, and the
  storage rate Ṡ = rᵀτ_c - γ|ż|² - κ|w|² (finite differences along the motion);
- the stacked law equals each member alone;
- the singularity push: idle above its threshold, never leaves a component of
  τ_c towards lower manipulability below it;
- passivity along runs: without a network (continuous) Σ S never rises; over
  the scattering channel with constant delays Σ S + the line's energy never
  rises beyond 1e-8 relative (sampled).
"""

from __future__ import annotations

import numpy as np
import pytest
import yaml
from conftest import SCENARIOS

from nhpbc.batching import stack
from nhpbc.io import scenario_from_dict
from nhpbc.simulation import simulate


def _data(name="degroot_two_manipulators", push=False, posture=True, duration=10.0):
    """The shipped arms, the second base moved to (-1, 0) so that they can meet."""
    data = yaml.safe_load((SCENARIOS / f"{name}.yaml").read_text(encoding="utf-8"))
    data["duration"] = duration
    data["agents"][1]["model"]["world"]["position"] = [-1.0, 0.0, 0.0]
    for agent in data["agents"]:
        if not push:
            del agent["controller"]["singularity_push"]
        if not posture:
            agent["controller"].pop("posture_weight", None)
    return data


def _arms(**kwargs):
    return scenario_from_dict(_data(**kwargs), base_dir=SCENARIOS)


def _state(agent, q, qdot):
    return agent.model.reduce(q, agent.model.mass_matrix(q) @ qdot)


def _rise(lyapunov):
    return float(np.max(lyapunov - np.minimum.accumulate(lyapunov))) / float(lyapunov[0])


@pytest.mark.parametrize("index", [0, 1])
def test_closed_loop_is_the_designed_one(index):
    """q̈ = a, ṙ = τ_c - γ ż and Ṡ = rᵀτ_c - γ|ż|² - κ|w|² at seeded random states."""
    agent = _arms(push=False).agents[index]
    law = agent.controller
    rng = np.random.default_rng(7 + index)
    for _ in range(4):
        q = rng.uniform(-1.2, 1.2, 3) + np.array([0.0, 0.6, 0.6])  # away from straight
        qdot = rng.normal(size=3)
        tau_c = rng.normal(size=2)
        state = _state(agent, q, qdot)
        parts = law.compute_parts(state, tau_c)
        _, p_dot = agent.model.dynamics(state, parts["tau"])
        h = 1e-6
        M_dot = (agent.model.mass_matrix(q + h * qdot) - agent.model.mass_matrix(q - h * qdot)) / (
            2 * h
        )
        qddot = np.linalg.solve(state.M, p_dot - M_dot @ qdot)
        assert np.allclose(qddot, parts["a"], atol=1e-7)

        def along(dt, q=q, qdot=qdot, qddot=qddot):
            s = _state(agent, q + dt * qdot + 0.5 * dt**2 * qddot, qdot + dt * qddot)
            return law.compute_cooperative_output(s), law.compute_storage(s)

        dt = 1e-5
        (r1, S1), (r0, S0) = along(dt), along(-dt)
        gamma, kappa = float(law.gamma[0]), float(law.kappa[0])
        r_dot = (r1 - r0) / (2 * dt)
        assert np.allclose(r_dot, tau_c - gamma * parts["z_dot"], atol=1e-5)
        w = parts["w"]
        expected = parts["r"] @ tau_c - gamma * parts["z_dot"] @ parts["z_dot"] - kappa * w @ w
        assert (S1 - S0) / (2 * dt) == pytest.approx(expected, rel=1e-5, abs=1e-6)
        # Without the null-space terms the storage would not fall as designed.
        assert abs(expected - (parts["r"] @ tau_c - gamma * parts["z_dot"] @ parts["z_dot"])) > 0


def test_the_stacked_law_equals_each_member():
    agents = _arms(push=True).agents
    laws = stack([agent.controller for agent in agents])
    models = stack([agent.model for agent in agents])
    rng = np.random.default_rng(3)
    q = rng.uniform(-1.0, 1.0, (2, 3))
    qdot = rng.normal(size=(2, 3))
    p = np.einsum("nij,nj->ni", models.mass_matrix(q), qdot)
    tau_c = rng.normal(size=(2, 2))
    tau = laws.compute_team_input(models.reduce(q, p), None, tau_c)
    for j, agent in enumerate(agents):
        alone = agent.controller.compute_team_input(_state(agent, q[j], qdot[j]), None, tau_c[j])
        assert np.allclose(tau[j], alone, atol=1e-9 * (1 + np.abs(alone).max()))


def test_singularity_push_is_idle_above_its_threshold_and_pushes_out_below():
    agent = _arms(push=True).agents[0]
    law = agent.controller
    threshold = float(law.push_threshold[0])
    rng = np.random.default_rng(5)
    bent_count = 0
    for _ in range(40):
        q = rng.uniform(-0.6, 0.6, 3) * np.array([3.0, 1.0, 1.0])
        tau_c = rng.normal(size=2) * 5.0
        m = float(law.compute_manipulability(q))
        bent, k = law.compute_push(q, tau_c)
        if m >= threshold:
            assert k == 0.0 and np.array_equal(bent, tau_c)
            continue
        bent_count += 1
        assert 0.0 < k <= 1.0
        # n: the direction in which m grows (a small step of z along it raises m).
        h = 1e-6
        grad = np.array(
            [
                (law.compute_manipulability(q + h * e) - law.compute_manipulability(q - h * e))
                / (2 * h)
                for e in np.eye(3)
            ]
        )
        _, _, J_pinv, _ = law._projector(q)
        n = J_pinv.T @ grad
        n /= np.linalg.norm(n)
        if k == 1.0:
            assert bent @ n >= float(law.push_gain[0]) - 1e-9
        assert bent @ n >= min(tau_c @ n, 0.0) - 1e-12
    assert bent_count > 0


def test_storage_never_rises_without_a_network():
    """Continuous, no network, no push: Σ S_i never rises (consecutive samples), consensus."""
    data = _data(duration=10.0)
    data.pop("network")
    data.pop("control_rate")
    scenario = scenario_from_dict(data, base_dir=SCENARIOS)
    result = simulate(scenario.agents, scenario.options, graph=scenario.graph)
    assert result.failure is None
    assert np.all(result.team.coupling == 0.0)  # dampers store nothing
    assert _rise(result.team.lyapunov) <= 1e-12
    assert result.team.lyapunov[-1] < 0.05 * result.team.lyapunov[0]
    for errors in result.team.edge_errors.values():
        assert errors[-1] < 1e-3  # |r_h - r_t|: λ |z_h - z_t| at rest


def test_scattering_with_constant_delays_is_passive():
    """0.1 s one way, 0.5 s back (sampled 100 Hz): Σ S + line energy never rises (1e-8)."""
    scenario = _arms(name="degroot_two_manipulators_delay", posture=False, duration=10.0)
    result = simulate(
        scenario.agents, scenario.options, graph=scenario.graph, network=scenario.network
    )
    assert result.failure is None
    assert "constant delays" in result.network.guarantee
    assert _rise(result.team.lyapunov) <= 1e-8
    energy = result.network.energy
    assert energy.min() >= 0.0 and energy.max() > 0.1
    for errors in result.team.edge_errors.values():
        assert errors[-1] < 1e-2


def test_launch_refuses_r_passive_teams():
    """nhpbc launch's processes exchange z, not r: refused, naming the controller type."""
    from nhpbc.distributed.agent_loop import check_distributable
    from nhpbc.exceptions import ConfigurationError

    with pytest.raises(ConfigurationError, match=r"agents\[0\]\.controller\.type"):
        check_distributable(_arms(push=True))
