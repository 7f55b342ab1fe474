"""The one-hop wheeled team law (docs/theory.md §9.6): passive with one-hop information.

Agent i descends Φ = V_c + Σ_k V_dr,k: its s-gradient gains
-Ψ_s Σ_{k ∈ N_i} W_ik b_k with b_k = Ψ_sᵀ A_s(θ_k) Q_r A_sᵀ g_k, which neighbour
k sends with z_k. Checked here on ddr_formation (five differential drives):

- the applied gradient of every agent is ∂Φ/∂q_i (finite differences of Φ);
- along the closed loop d(Σ H_d + V_c)/dt = -Σ wᵀ B w at seeded random
  states, and the earlier law (``neighbours_frozen``) violates it;
- a short run never lets Σ H_d + V_c rise (1e-8 relative), the earlier law does;
- locality: an agent reads its neighbours' messages only;
- equilibria: a consensus configuration at rest is one, whatever the headings.
"""

from __future__ import annotations

import copy

import numpy as np
import pytest
import yaml
from conftest import SCENARIOS

from nhpbc.io import scenario_from_dict
from nhpbc.simulation import simulate
from nhpbc.simulation.simulator import _Team


def _data(law: str, duration: float | None = None) -> dict:
    data = yaml.safe_load((SCENARIOS / "ddr_formation.yaml").read_text(encoding="utf-8"))
    data["graph"]["wheeled_law"] = law
    if duration is not None:
        data["duration"] = duration
    return data


@pytest.fixture(scope="module", params=["one_hop", "neighbours_frozen"])
def formation(request):
    return request.param, scenario_from_dict(_data(request.param), base_dir=SCENARIOS)


def _random_state(scenario, rng):
    team = _Team(scenario.agents, scenario.options, graph=scenario.graph)
    x = team.initial_state()
    for agent, (sq, sp) in zip(scenario.agents, team.slices, strict=True):
        x[sq] = agent.q0 + rng.normal(0.0, 0.6, agent.model.n)
        x[sp] = rng.normal(0.0, 0.5, sp.stop - sp.start)
    return team, x


def _storage(team, groups, x):
    """Σ H_d,i + V_c at the team state x (and the rate Σ -wᵀBw the law promises)."""
    states = [g.evaluate(x) for g in groups]
    modes = [g.initial_modes(0.0, s) for g, s in zip(groups, states, strict=True)]
    team.inputs(groups, states, modes, 0.0)
    H = sum(
        float(np.sum(g.energies(s, m)[0])) for g, s, m in zip(groups, states, modes, strict=True)
    )
    z = team.cooperative_array(groups, states)
    V_c = team.graph.potential({a.name: z[i] for i, a in enumerate(team.agents)})
    rate = 0.0
    for i, agent in enumerate(team.agents):
        state = team.reduce(i, x)
        rate += float(agent.controller.law.compute_energy_rate(state))
    return H + V_c, rate, modes


def test_storage_rate_is_the_damping_pointwise(formation):
    """dW/dt along ẋ (central differences) equals -Σ wᵀBw for one_hop, not for the earlier law."""
    law, scenario = formation
    rng = np.random.default_rng(14)
    worst = 0.0
    for _ in range(4):
        team, x = _random_state(scenario, rng)
        groups = team.build_groups("auto")
        W, rate, modes = _storage(team, groups, x)
        dx = team.closed_loop(groups, modes, 0.0, x)
        h = 1e-6
        numeric = (
            _storage(team, groups, x + h * dx)[0] - _storage(team, groups, x - h * dx)[0]
        ) / (2 * h)
        assert rate <= 0.0
        worst = max(worst, abs(numeric - rate) / (1.0 + abs(rate)))
    if law == "one_hop":
        assert worst < 1e-5
    else:
        assert worst > 1e-2  # the cross term Σ ∂V_dr,i/∂z_j ż_j that no agent sees


def test_applied_gradient_is_that_of_the_shared_potential():
    """Every agent's s- and θ-gradient equals ∂Φ/∂q_i, Φ = V_c + Σ_k V_dr,k (finite differences)."""
    scenario = scenario_from_dict(_data("one_hop"), base_dir=SCENARIOS)
    rng = np.random.default_rng(3)
    agents = scenario.agents
    names = [a.name for a in agents]
    q = {a.name: a.q0 + rng.normal(0.0, 0.5, 3) for a in agents}

    def u_of(name, qs):
        c = agents[names.index(name)].controller
        return c.compute_network_input(qs[name], {n: qs[n][:2] for n in c.neighbours})

    def phi(qs):
        value = scenario.graph.potential({n: qs[n][:2] for n in names})
        for a in agents:
            value += float(a.controller.compute_potential_value(qs[a.name], None, u_of(a.name, qs)))
        return value

    b = {}
    for a in agents:
        state = a.model.reduce(q[a.name], np.zeros(2))
        b[a.name] = a.controller.compute_team_steering(state, None, u_of(a.name, q))
    h = 1e-6
    for a in agents:
        c = a.controller
        pull = c.coupling.compute_pull({n: b[n] for n in c.neighbours})
        applied = c.compute_potential_gradient(q[a.name], None, u_of(a.name, q), pull)
        numeric = np.zeros(3)
        for k in range(3):
            for sign in (1.0, -1.0):
                moved = dict(q)
                moved[a.name] = q[a.name].copy()
                moved[a.name][k] += sign * h
                numeric[k] += sign * phi(moved) / (2 * h)
        assert np.max(np.abs(applied - numeric)) < 1e-6 * (1.0 + np.max(np.abs(numeric)))
        without = c.compute_potential_gradient(q[a.name], None, u_of(a.name, q))
        assert np.max(np.abs(without - numeric)) > 1e-3  # the neighbours' term matters


@pytest.mark.parametrize("law", ["one_hop", "neighbours_frozen"])
def test_team_storage_never_rises_on_ddr_formation(law):
    """A 3 s continuous run: no rise beyond 1e-8 relative under one_hop; the earlier law rises."""
    scenario = scenario_from_dict(_data(law, 3.0), base_dir=SCENARIOS)
    result = simulate(scenario.agents, scenario.options, graph=scenario.graph)
    W = result.team.lyapunov
    rise = float(np.max(np.diff(W)))
    if law == "one_hop":
        assert rise <= 1e-8 * W[0]
        assert W[-1] < 0.05 * W[0]
    else:
        assert rise > 1e-4 * W[0]  # measured 0.54 on 698.9 within 3 s


def test_one_hop_law_reads_only_its_neighbours():
    """Messages of non-neighbours are refused; a non-neighbour's b changes nothing in a group."""
    scenario = scenario_from_dict(_data("one_hop"), base_dir=SCENARIOS)
    a2 = scenario.agents[2]  # neighbours: c, a1, a3 (not a4)
    c = a2.controller
    assert set(c.neighbours) == {"c", "a1", "a3"}
    state = a2.model.reduce(a2.q0, np.zeros(2))
    z = {n: np.zeros(2) for n in c.neighbours}
    with pytest.raises(KeyError, match="non-neighbours"):
        c.compute_input(state, None, z, neighbour_steering={"a4": np.ones(2)})
    team = _Team(scenario.agents, scenario.options, graph=scenario.graph)
    x = team.initial_state()
    groups = team.build_groups("auto")
    states = [g.evaluate(x) for g in groups]
    modes = [g.initial_modes(0.0, s) for g, s in zip(groups, states, strict=True)]
    zz = team.cooperative_array(groups, states)
    b = team.steering_array(groups, states, modes, zz)
    assert b is not None and np.max(np.abs(b)) > 0
    before = np.concatenate(
        [g.inputs(s, m, zz, 0.0, b) for g, s, m in zip(groups, states, modes, strict=True)]
    )
    moved = b.copy()
    moved[4] += 3.0  # a4's message
    after = np.concatenate(
        [g.inputs(s, m, zz, 0.0, moved) for g, s, m in zip(groups, states, modes, strict=True)]
    )
    order = np.concatenate([g.members for g in groups])
    row = {int(i): k for k, i in enumerate(order)}
    assert np.array_equal(before[row[2]], after[row[2]])
    assert not np.allclose(before[row[1]], after[row[1]])  # a1 is a4's neighbour


def test_consensus_at_rest_is_an_equilibrium_for_any_heading():
    """At the formation with p = 0, g = 0 so b = 0 and every agent's gradient vanishes."""
    data = _data("one_hop")
    scenario = scenario_from_dict(data, base_dir=SCENARIOS)
    rng = np.random.default_rng(5)
    centre = np.array([2.0, 1.0])
    offsets = {"c": np.zeros(2)}
    for edge in data["graph"]["edges"][:4]:
        offsets[edge["head"]] = np.array(edge["offset"])
    q = {n: np.concatenate([centre + offsets[n], [rng.uniform(-3, 3)]]) for n in offsets}
    for a in scenario.agents:
        c = a.controller
        u = c.compute_network_input(q[a.name], {n: q[n][:2] for n in c.neighbours})
        state = a.model.reduce(q[a.name], np.zeros(2))
        assert np.max(np.abs(c.compute_team_steering(state, None, u))) < 1e-6
        tau = c.compute_input(
            state, None, {n: q[n][:2] for n in c.neighbours}, neighbour_steering={}
        )
        assert np.max(np.abs(tau)) < 1e-6
    moved = copy.deepcopy(q)
    moved["a1"][:2] += 0.1  # off consensus: not an equilibrium
    c = scenario.agents[1].controller
    u = c.compute_network_input(moved["a1"], {n: moved[n][:2] for n in c.neighbours})
    assert np.max(np.abs(u)) > 0.1


def _stiffness_without(data: dict, dead: str) -> dict[str, np.ndarray]:
    """Σ_j W_ij + K_L of every agent over the edges that do not touch ``dead`` (from the YAML)."""
    names = [a["name"] for a in data["agents"]]
    total = {name: np.zeros((2, 2)) for name in names}
    for edge in data["graph"]["edges"]:
        if dead in (edge["tail"], edge["head"]):
            continue
        for end in (edge["tail"], edge["head"]):
            total[end] += edge["weight"] * np.eye(2)
    for leader in data["graph"]["leaders"]:
        total[leader["agent"]] += leader["gain"] * np.eye(2)
    return total


@pytest.mark.parametrize("batch", ["auto", "never"])
def test_a_dropped_neighbour_leaves_the_steering_stiffness(batch):
    """After a launch drops a1, every law's Ψ_s (Σ W_ij + K_L) Ψ_sᵀ lacks a1's edges (Ψ_s = I)."""
    from nhpbc.distributed.agent_loop import _drop_edges

    data = _data("one_hop")
    scenario = scenario_from_dict(copy.deepcopy(data), base_dir=SCENARIOS)
    team = _Team(scenario.agents, scenario.options, graph=scenario.graph)
    groups = team.build_groups(batch)
    names = [a.name for a in team.agents]
    before = {
        name: np.array(team.agents[i].controller.network_stiffness) for i, name in enumerate(names)
    }
    _drop_edges(groups, names.index("a1"), names)
    expected = _stiffness_without(data, "a1")
    for group in groups:
        stiffness = np.broadcast_to(group.controller.network_stiffness, (len(group.members), 2, 2))
        for row, i in enumerate(group.members.tolist()):
            if names[i] == "a1":
                continue
            np.testing.assert_allclose(stiffness[row], expected[names[i]], rtol=0, atol=1e-14)
    changed = [n for n in ("c", "a2", "a4") if not np.allclose(expected[n], before[n])]
    assert changed == ["c", "a2", "a4"]  # a1's neighbours: the check can fail
    _drop_edges(groups, names.index("a3"), names)  # a second death: both edges stay out
    both = {
        name: k - (_stiffness_without(data, "nobody")[name] - _stiffness_without(data, "a3")[name])
        for name, k in expected.items()
    }
    for group in groups:
        stiffness = np.broadcast_to(group.controller.network_stiffness, (len(group.members), 2, 2))
        for row, i in enumerate(group.members.tolist()):
            if names[i] not in ("a1", "a3"):
                np.testing.assert_allclose(stiffness[row], both[names[i]], rtol=0, atol=1e-14)


def test_a_silent_link_leaves_the_steering_stiffness_and_comes_back():
    """Simulated network: while a1's links are not active, its neighbours' stiffness lacks them."""
    data = _data("one_hop")
    data["control_rate"] = 100.0
    data["network"] = {"timeout": 0.5}
    scenario = scenario_from_dict(copy.deepcopy(data), base_dir=SCENARIOS)
    team = _Team(scenario.agents, scenario.options, graph=scenario.graph, network=scenario.network)
    groups = team.build_groups("auto")
    network = team.make_network(groups, 0.01)
    names = [a.name for a in team.agents]
    x = team.initial_state()
    states = [g.evaluate(x) for g in groups]
    modes = [g.initial_modes(0.0, s) for g, s in zip(groups, states, strict=True)]

    def stiffness_rows():
        team.inputs(groups, states, modes, 0.0)
        rows = {}
        for group in groups:
            k = np.broadcast_to(group.controller.network_stiffness, (len(group.members), 2, 2))
            rows.update({names[i]: k[r] for r, i in enumerate(group.members.tolist())})
        return rows

    network.held_seq[:] = 0  # every link has delivered once
    network.active[:] = True
    network.version += 1
    full = _stiffness_without(data, "nobody")
    for name, k in stiffness_rows().items():
        np.testing.assert_allclose(k, full[name], atol=1e-14)
    network.active[network.sender == names.index("a1")] = False  # a1 falls silent
    network.version += 1
    partial = _stiffness_without(data, "a1")
    silent = stiffness_rows()
    for name in ("c", "a2", "a4"):
        np.testing.assert_allclose(silent[name], partial[name], atol=1e-14)
        assert not np.allclose(silent[name], full[name])
    np.testing.assert_allclose(silent["a3"], full["a3"], atol=1e-14)  # not a1's neighbour
    network.active[:] = True  # a1 is heard again
    network.version += 1
    for name, k in stiffness_rows().items():
        np.testing.assert_allclose(k, full[name], atol=1e-14)
