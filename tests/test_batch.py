"""Batched groups (nhpbc.simulation.groups) against the per-agent path, to round-off.

The per-agent path (each model's reduce/dynamics, each controller's
compute_input/compute_energy) is the reference: the batched group must give
the same numbers at random states, the same closed loop over a run, and read
only its members' neighbours' z.
"""

from __future__ import annotations

import copy
import dataclasses
import sys
from pathlib import Path

import numpy as np
import pytest

from nhpbc.io import scenario_from_dict
from nhpbc.simulation import simulate
from nhpbc.simulation.groups import FamilyGroup, PerAgentGroup
from nhpbc.simulation.simulator import SimulationOptions, _Team, log_rate_of

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))
import scaling  # noqa: E402


def _team(n: int = 12, **changes) -> dict:
    data = scaling._ring("ddr", n, 1.0)
    for agent in data["agents"]:
        agent["controller"].update(changes.get("controller", {}))
    if "model" in changes:
        for agent in data["agents"]:
            agent["model"] = dict(changes["model"])
    if "avoidance" in changes:
        if changes["avoidance"] is None:
            data.pop("avoidance")
        else:
            data["avoidance"].update(changes["avoidance"])
    if "point" in changes:
        for agent in data["agents"]:
            agent["cooperative"] = {"point": changes["point"]}
        for edge in data["graph"]["edges"]:
            edge["offset"] = [*edge["offset"], 0.0]
        for leader in data["graph"]["leaders"]:
            leader["target"] = [*leader["target"], 0.3]
    return data


VARIANTS = {
    "urdf wheels + APF rotated": {},
    "gyroscopic": {"avoidance": {"gyroscopic": 2.0}},
    "velocity dependent": {"avoidance": {"velocity_dependent": {"max_deceleration": 2.0}}},
    "heading goal (branch 2)": {
        "controller": {
            "goal": {"r": [0.4]},
            "Q_r_goal": 2.0,
            "switch": {"position_threshold": 50.0, "velocity_threshold": 50.0},
        }
    },
    "K_v in input space": {
        "controller": {"reduced_damping": None, "K_v": [[0.03, 0.01], [0.01, 0.03]]}
    },
    "built-in model, z = (x, y, h)": {
        "model": {"type": "differential_drive", "mass": 2.0, "inertia": 0.5, "com_offset": 0.1},
        "avoidance": None,
        "point": [0.0, 0.0, 0.4],
    },
    "M_ds and M_dr": {"controller": {"M_ds": 3.0, "M_dr": 0.7}},
}


def _fixture(variant: dict, n: int = 12):
    data = _team(n, **copy.deepcopy(variant))
    for agent in data["agents"]:
        agent["controller"] = {k: v for k, v in agent["controller"].items() if v is not None}
    scenario = scenario_from_dict(data)
    team = _Team(scenario.agents, scenario.options, scenario.avoidance, scenario.graph)
    return scenario, team


def _random_state(team: _Team, rng: np.random.Generator, spread: float = 0.35) -> np.ndarray:
    x = team.initial_state()
    for (sq, sp), agent in zip(team.slices, team.agents, strict=True):
        x[sq] = agent.q0 + np.r_[rng.normal(0.0, spread, 2), rng.normal(0.0, 1.5)]
        x[sp] = rng.normal(0.0, 0.6, 2)
    return x


@pytest.mark.parametrize("name", list(VARIANTS))
def test_group_equals_the_per_agent_path_at_random_states(name):
    scenario, team = _fixture(VARIANTS[name])
    batched = team.build_groups("always")
    assert len(batched) == 1 and isinstance(batched[0], FamilyGroup)
    single = team.build_groups("never")
    assert all(isinstance(g, PerAgentGroup) for g in single)
    group = batched[0]
    rng = np.random.default_rng(3)
    contacts_seen = 0
    for _ in range(6):
        x = _random_state(team, rng)
        modes = np.where(rng.random(len(group)) < 0.5, 2, 1) if "goal" in name else None
        s_batch = group.evaluate(x)
        s_single = [g.evaluate(x) for g in single]
        modes_batch = group.initial_modes(0.0, s_batch) if modes is None else modes.astype(np.int64)
        modes_single = [[int(m)] for m in modes_batch]
        z = team.cooperative_array(batched, [s_batch])
        assert np.array_equal(z, team.cooperative_array(single, s_single))
        if team.avoidance is not None:
            team.batched = set()
            team.sense_groups(single, s_single, 0.0, 0.0)
            contacts_seen += len(team.avoidance.contacts)
        tau_b = group.inputs(s_batch, modes_batch, z, 0.0)
        tau_s = np.vstack(
            [g.inputs(s, m, z, 0.0) for g, s, m in zip(single, s_single, modes_single, strict=True)]
        )
        scale = max(1.0, float(np.max(np.abs(tau_s))))
        np.testing.assert_allclose(tau_b, tau_s, rtol=0, atol=1e-12 * scale)
        qdot_b, pdot_b = group.dynamics(s_batch, tau_b)
        for j, (g, s) in enumerate(zip(single, s_single, strict=True)):
            qdot, pdot = g.dynamics(s, tau_s[j : j + 1])
            np.testing.assert_allclose(qdot_b[j], qdot[0], rtol=0, atol=1e-13)
            np.testing.assert_allclose(pdot_b[j], pdot[0], rtol=0, atol=1e-11 * scale)
        H_b, V_b = group.energies(s_batch, modes_batch)
        for j, (g, s, m) in enumerate(zip(single, s_single, modes_single, strict=True)):
            H, V = g.energies(s, m)
            assert H_b[j] == pytest.approx(H[0], rel=1e-12, abs=1e-12)
            assert V_b[j] == pytest.approx(V[0], rel=1e-12, abs=1e-12)
            np.testing.assert_allclose(group.momenta(s_batch)[j], s.p, atol=1e-13)
            assert group.residuals(s_batch)[j] == pytest.approx(g.residuals(s)[0], abs=1e-13)
    if team.avoidance is not None:
        assert contacts_seen > 0  # the repulsion was part of the comparison


def test_group_guards_match_the_per_agent_guards():
    variant = copy.deepcopy(VARIANTS["heading goal (branch 2)"])
    variant["controller"]["switch"] = {"position_threshold": 0.3, "velocity_threshold": 0.4}
    scenario, team = _fixture(variant)
    group = team.build_groups("always")[0]
    single = team.build_groups("never")
    rng = np.random.default_rng(5)
    fired = total = 0
    for _ in range(8):
        x = _random_state(team, rng, spread=0.1)
        s_batch = group.evaluate(x)
        s_single = [g.evaluate(x) for g in single]
        z = team.cooperative_array(single, s_single)
        modes = group.initial_modes(0.0, s_batch)
        _, made = group.settle(0.0, s_batch, modes, z)
        expected = []
        for j, (g, s) in enumerate(zip(single, s_single, strict=True)):
            m = g.initial_modes(0.0, s)
            if g.settle(0.0, s, m, z)[1]:
                expected.append(j)
        assert [j for j, *_ in made] == expected
        fired += len(expected)
        total += len(group)
    assert 0 < fired < total  # the guards discriminate


def test_batched_run_equals_the_per_agent_run():
    wide = {"avoidance": {"influence_distance": 0.9}}
    scenario, _ = _fixture(wide, n=20)
    results = {}
    for batch in ("never", "always"):
        options = dataclasses.replace(scenario.options, batch=batch, duration=1.0)
        s2, _ = _fixture(wide, n=20)
        results[batch] = simulate(s2.agents, options, graph=s2.graph, avoidance=s2.avoidance)
    a, b = results["never"], results["always"]
    assert a.failure is None and b.failure is None
    assert np.nanmin(a.avoidance.min_distance) < 0.85  # the fields acted
    for name in a.agents:
        for key in ("q", "nu", "tau", "H_d", "V_d"):
            np.testing.assert_allclose(
                getattr(b.agents[name], key), getattr(a.agents[name], key), rtol=0, atol=1e-9
            )
    np.testing.assert_allclose(b.team.coupling, a.team.coupling, rtol=1e-12)


def test_a_second_run_of_the_same_agents_is_batched_and_equal_to_the_first(monkeypatch):
    # The avoidance layer keeps what it sensed at the end of a run; the next
    # run must start from nothing sensed (it once fell back to one group per
    # agent, 25 times slower, because the probe read the old distances).
    scenario, _ = _fixture({"avoidance": {"influence_distance": 0.9}}, n=20)
    options = dataclasses.replace(scenario.options, duration=1.0)
    built = []
    original = _Team.build_groups

    def spy(self, batch="auto"):
        groups = original(self, batch)
        built.append([type(g) for g in groups])
        return groups

    monkeypatch.setattr(_Team, "build_groups", spy)
    runs = [
        simulate(scenario.agents, options, graph=scenario.graph, avoidance=scenario.avoidance)
        for _ in range(2)
    ]
    assert built[0] == built[1] == [FamilyGroup]
    assert np.nanmin(runs[0].avoidance.min_distance) < 0.85  # the fields acted
    for name in runs[0].agents:
        for key in ("q", "nu", "tau"):
            np.testing.assert_array_equal(
                getattr(runs[1].agents[name], key), getattr(runs[0].agents[name], key)
            )


def test_a_member_reads_only_its_neighbours_z():
    scenario, team = _fixture({"avoidance": None}, n=12)
    group = team.build_groups("always")[0]
    x = _random_state(team, np.random.default_rng(0))
    state = group.evaluate(x)
    z = team.cooperative_array([group], [state])
    modes = group.initial_modes(0.0, state)
    tau = group.inputs(state, modes, z, 0.0)
    # Agent 5's neighbours in the ring are 4 and 6: moving agent 9's z changes nothing for 5.
    moved = z.copy()
    moved[9] += 3.0
    tau_moved = group.inputs(group.evaluate(x), modes, moved, 0.0)
    assert np.array_equal(tau_moved[5], tau[5])
    assert not np.allclose(tau_moved[8], tau[8])  # 9's neighbour feels it
    moved = z.copy()
    moved[4] += 3.0
    assert not np.allclose(group.inputs(group.evaluate(x), modes, moved, 0.0)[5], tau[5])


def test_auto_batches_groups_of_two_or_more_and_keeps_a_lone_agent_per_agent():
    scenario, team = _fixture({}, n=12)
    groups = team.build_groups("auto")
    assert len(groups) == 1 and isinstance(groups[0], FamilyGroup) and len(groups[0]) == 12
    scenario, team = _goal_fixture("stall escape", n=1)
    assert isinstance(team.build_groups("auto")[0], PerAgentGroup)
    assert not isinstance(team.build_groups("always")[0], PerAgentGroup)


def test_log_rate_defaults():
    assert log_rate_of(SimulationOptions(1.0, control_rate=50.0), 10) == 50.0
    assert log_rate_of(SimulationOptions(1.0, control_rate=50.0), 101) == 30.0
    assert log_rate_of(SimulationOptions(1.0), 3) == 100.0
    assert log_rate_of(SimulationOptions(1.0, control_rate=50.0, log_rate=5.0), 1000) == 5.0


def test_sampled_logs_hold_the_applied_inputs():
    scenario, _ = _fixture({"avoidance": None}, n=4)
    options = dataclasses.replace(scenario.options, duration=0.3, log_rate=50.0)
    result = simulate(scenario.agents, options, graph=scenario.graph)
    assert result.t.tolist() == pytest.approx(
        [0.0, 0.02, 0.04, 0.06, 0.08, 0.1, 0.12, 0.14, 0.16, 0.18, 0.2, 0.22, 0.24, 0.26, 0.28, 0.3]
    )
    # τ logged at a sample is the law at that sample's state.
    team = _Team(scenario.agents, options, None, scenario.graph)
    groups = team.build_groups("never")
    x = np.concatenate(
        [np.r_[result.agents[a.name].q[7], result.agents[a.name].p_t[7]] for a in scenario.agents]
    )
    states = [g.evaluate(x) for g in groups]
    z = team.cooperative_array(groups, states)
    modes = [g.initial_modes(0.0, s) for g, s in zip(groups, states, strict=True)]
    b = team.steering_array(groups, states, modes, z)  # the one-hop law's steering vectors
    for g, s, mode in zip(groups, states, modes, strict=True):
        tau = g.inputs(s, mode, z, 0.14, b)
        np.testing.assert_allclose(result.agents[g.agent.name].tau[7], tau[0], atol=1e-12)


def test_batched_arm_run_equals_the_per_agent_run():
    data = scaling._ring("arm", 20, 0.5)
    results = {}
    for batch in ("never", "always"):
        scenario = scenario_from_dict(copy.deepcopy(data))
        options = dataclasses.replace(scenario.options, batch=batch)
        team = _Team(scenario.agents, options, None, scenario.graph)
        kinds = {type(g).__name__ for g in team.build_groups(batch)}
        assert kinds == ({"PerAgentGroup"} if batch == "never" else {"FamilyGroup"})
        results[batch] = simulate(scenario.agents, options, graph=scenario.graph)
    a, b = results["never"], results["always"]
    assert a.failure is None and b.failure is None
    moved = max(np.max(np.abs(log.q[-1] - log.q[0])) for log in a.agents.values())
    assert moved > 1e-3
    for name in a.agents:
        for key in ("q", "nu", "tau", "H_d"):
            np.testing.assert_allclose(
                getattr(b.agents[name], key), getattr(a.agents[name], key), rtol=0, atol=1e-10
            )


def _crowd(seed: int, spread: float, scenario) -> tuple[list, list]:
    rng = np.random.default_rng(seed)
    qs = [
        np.array(a.q0) + np.r_[rng.normal(0, spread, 2), rng.normal(0, 2)] for a in scenario.agents
    ]
    return qs, [rng.normal(0, 1, 3) for _ in scenario.agents]


def test_pooled_sensing_of_wheeled_bases_equals_the_per_agent_sensing():
    scenario, _ = _fixture({"avoidance": {"velocity_dependent": {"max_deceleration": 2.0}}}, n=30)
    avoidance = scenario.avoidance
    pool, others = avoidance._pool, avoidance._others
    assert pool is not None and not others
    queries = {"pool": 0, "per agent": 0}
    for seed in range(40):
        qs, qdots = _crowd(seed, 0.4, scenario)
        avoidance.pair_evaluations = 0
        pooled = {(c.a, c.b): c for c in avoidance.sense(qs, qdots, 0.3)}
        queries["pool"] += avoidance.pair_evaluations
        avoidance._pool, avoidance._others = None, list(range(len(qs)))
        avoidance.pair_evaluations = 0
        single = {(c.a, c.b): c for c in avoidance.sense(qs, qdots, 0.3)}
        queries["per agent"] += avoidance.pair_evaluations
        avoidance._pool, avoidance._others = pool, others
        assert pooled.keys() == single.keys()
        for key, c in single.items():
            d = pooled[key]
            assert d.distance == pytest.approx(c.distance, abs=1e-11)
            np.testing.assert_allclose(d.gradient_a, c.gradient_a, atol=1e-9)
            np.testing.assert_allclose(d.gradient_b, c.gradient_b, atol=1e-9)
            assert d.approach_speed == pytest.approx(c.approach_speed, abs=1e-9)
    assert queries["pool"] < queries["per agent"]  # the box bound prunes


def test_box_bound_is_a_lower_bound_of_the_piece_distance():
    scenario, _ = _fixture({}, n=6)
    avoidance = scenario.avoidance
    pool, geometries = avoidance._pool, avoidance.geometries
    pieces = len(geometries[0].pieces)
    tight = 0
    for seed in range(60):
        qs, _ = _crowd(seed, 0.7, scenario)
        for g, q in zip(geometries, qs, strict=True):
            g.update(q)
        pool.place(qs, None)
        k, l = np.meshgrid(np.arange(pieces), np.arange(pieces), indexing="ij")
        k, l = k.ravel(), l.ravel()
        zeros = np.zeros_like(k)
        bounds = pool.box_bounds(zeros, k, zeros + 1, l)
        for kk, ll, bound in zip(k.tolist(), l.tolist(), bounds.tolist(), strict=True):
            true = avoidance.backend.distance(
                geometries[0].pieces[kk].handle,
                geometries[0].piece_pose(kk),
                geometries[1].pieces[ll].handle,
                geometries[1].piece_pose(ll),
            ).distance
            assert bound <= true + 1e-9
            tight += bound > 0.9 * true > 0.0
    assert tight > 0


# -- robots to their own goals (PcdController) -----------------------------------


def _goal_team(
    n: int = 12,
    law: dict | None = None,
    avoidance: dict | None = None,
    heading: float | None = None,
) -> dict:
    data = scaling._ring("ddr", n, 1.0)
    data.pop("graph")
    rng = np.random.default_rng(1)
    for agent in data["agents"]:
        agent.pop("cooperative")
        goal = (np.array(agent["initial"]["q"][:2]) * -0.5 + rng.normal(0, 0.3, 2)).tolist()
        agent["controller"] = {
            "type": "pcd_ida_pbc",
            "goal": {"s": goal} if heading is None else {"s": goal, "r": [heading]},
            "Q_s": float(rng.uniform(0.5, 2.0)),
            "Q_r": 0.2,
            "reduced_damping": [8.0, 3.0],
            **(law or {}),
        }
    if avoidance is None:
        data.pop("avoidance")
    else:
        data["avoidance"].update(avoidance)
    return data


GOAL_VARIANTS = {
    "orientation free + APF rotated + gyroscopic": ({}, {"gyroscopic": 1.0}),
    "stall escape + APF": (
        {"stall_escape": {"velocity_threshold": 0.5, "abeam_threshold": 0.3}},
        {"influence_distance": 0.9},
    ),
    "heading goal r*": ({"Q_r_goal": 2.0}, None),
    "stall escape": ({"stall_escape": {"velocity_threshold": 0.5, "abeam_threshold": 0.3}}, None),
}


def _goal_fixture(name: str, n: int = 12):
    law, avoidance = copy.deepcopy(GOAL_VARIANTS[name])
    data = _goal_team(n, law, avoidance, heading=0.3 if "Q_r_goal" in law else None)
    scenario = scenario_from_dict(data)
    return scenario, _Team(scenario.agents, scenario.options, scenario.avoidance, None)


def _per_agent_modes(group, modes):
    from nhpbc.controllers.pcd_controller import PcdMode

    return [[PcdMode(np.asarray(modes.branch[j]), modes.aim[j])] for j in range(len(group))]


@pytest.mark.parametrize("name", list(GOAL_VARIANTS))
def test_goal_group_equals_the_per_agent_path(name):
    from nhpbc.controllers.pcd_controller import PcdMode

    scenario, team = _goal_fixture(name)
    group = team.build_groups("always")[0]
    assert isinstance(group, FamilyGroup) and len(group) == 12
    single = team.build_groups("never")
    rng = np.random.default_rng(11)
    for _ in range(6):
        x = _random_state(team, rng, spread=0.5)
        branch = np.ones(len(group), dtype=np.int64)
        if "r*" in name:
            branch = rng.choice([1, 2], len(group))
        if "escape" in name:
            branch = rng.choice([1, 3], len(group))
        aim = np.where(branch == 3, rng.uniform(-3, 3, len(group)), np.nan)
        modes = PcdMode(branch, aim[:, None])
        s_batch = group.evaluate(x)
        s_single = [g.evaluate(x) for g in single]
        if team.avoidance is not None:
            team.batched = set()
            team.sense_groups(single, s_single, 0.0, 0.0)
        per_agent = _per_agent_modes(group, modes)
        tau_b = group.inputs(s_batch, modes, None, 0.0)
        tau_s = np.vstack(
            [g.inputs(s, m, None, 0.0) for g, s, m in zip(single, s_single, per_agent, strict=True)]
        )
        scale = max(1.0, float(np.max(np.abs(tau_s))))
        np.testing.assert_allclose(tau_b, tau_s, rtol=0, atol=1e-12 * scale)
        H_b, V_b = group.energies(s_batch, modes)
        for j, (g, s, m) in enumerate(zip(single, s_single, per_agent, strict=True)):
            H, V = g.energies(s, m)
            assert H_b[j] == pytest.approx(H[0], rel=1e-12, abs=1e-12)
            assert V_b[j] == pytest.approx(V[0], rel=1e-12, abs=1e-12)
            assert np.array_equal(group.branch_codes(modes)[j : j + 1], g.branch_codes(m))
        guards = group.guards(0.0, s_batch, modes, None)
        for j, (g, s, m) in enumerate(zip(single, s_single, per_agent, strict=True)):
            np.testing.assert_allclose(guards[j], g.guards(0.0, s, m, None)[0], atol=1e-12)


def test_goal_group_run_equals_the_per_agent_run_through_its_switches():
    results = {}
    for batch in ("never", "always"):
        scenario, _ = _goal_fixture("stall escape", n=16)
        options = dataclasses.replace(scenario.options, batch=batch, duration=1.0)
        results[batch] = simulate(scenario.agents, options)
    a, b = results["never"], results["always"]
    assert [(e.time, e.agent, e.guard) for e in b.events] == [
        (e.time, e.agent, e.guard) for e in a.events
    ]
    assert any(e.guard == "stall" for e in a.events)  # the re-aim branch was exercised
    for name in a.agents:
        for key in ("q", "tau", "H_d", "branch"):
            np.testing.assert_allclose(
                getattr(b.agents[name], key), getattr(a.agents[name], key), atol=1e-9
            )


def test_pooled_bases_beside_arms_sense_as_the_per_agent_path():
    from nhpbc.io import load_scenario

    scenario = load_scenario(ROOT / "scenarios" / "paper_heterogeneous.yaml")
    avoidance = scenario.avoidance
    pool, others = avoidance._pool, avoidance._others
    assert pool is not None and others  # two wheeled bases pooled, two arms not
    rng = np.random.default_rng(2)
    seen = 0
    for trial in range(30):
        qs = [
            np.array(a.q0) + rng.normal(0, 0.3 if trial else 0.0, a.q0.size)
            for a in scenario.agents
        ]
        qdots = [rng.normal(0, 0.5, a.q0.size) for a in scenario.agents]
        pooled = {(c.a, c.b): c.distance for c in avoidance.sense(qs, qdots, 0.5)}
        avoidance._pool, avoidance._others = None, list(range(len(qs)))
        single = {(c.a, c.b): c.distance for c in avoidance.sense(qs, qdots, 0.5)}
        avoidance._pool, avoidance._others = pool, others
        assert pooled.keys() == single.keys()
        for key, distance in single.items():
            assert pooled[key] == pytest.approx(distance, abs=1e-11)
        seen += len(single)
    assert seen > 0


def test_underactuated_agents_are_batched_in_sampled_runs():
    from nhpbc.io import load_scenario

    scenario = load_scenario(ROOT / "scenarios" / "valk2018_pendulums.yaml")
    runs = {}
    for batch in ("never", "always"):
        s = load_scenario(ROOT / "scenarios" / "valk2018_pendulums.yaml")
        options = SimulationOptions(2.0, control_rate=200.0, substeps=2, batch=batch)
        team = _Team(s.agents, options, s.avoidance, s.graph)
        groups = {tuple(g.names): type(g).__name__ for g in team.build_groups(batch)}
        if batch == "always":  # the two cart–pendulums, stacked in one FamilyGroup
            assert groups[("D", "E")] == "FamilyGroup"
        runs[batch] = simulate(s.agents, options, graph=s.graph, avoidance=s.avoidance)
    a, b = runs["never"], runs["always"]
    assert a.failure is None and b.failure is None
    for name in a.agents:
        for key in ("q", "tau", "H_d", "matching_residual"):
            np.testing.assert_allclose(
                getattr(b.agents[name], key), getattr(a.agents[name], key), rtol=0, atol=1e-9
            )
    assert scenario.graph is not None


def test_goal_group_run_with_avoidance_and_re_aiming_equals_the_per_agent_run():
    results = {}
    for batch in ("never", "always"):
        scenario, _ = _goal_fixture("stall escape + APF", n=16)
        options = dataclasses.replace(scenario.options, batch=batch, duration=1.0)
        results[batch] = simulate(scenario.agents, options, avoidance=scenario.avoidance)
    a, b = results["never"], results["always"]
    assert [(e.time, e.agent, e.guard) for e in b.events] == [
        (e.time, e.agent, e.guard) for e in a.events
    ]
    assert any(e.guard == "stall" for e in a.events)
    assert np.nanmin(a.avoidance.min_distance) < 0.9  # the fields acted
    for name in a.agents:
        for key in ("q", "tau", "H_d", "branch"):
            np.testing.assert_allclose(
                getattr(b.agents[name], key), getattr(a.agents[name], key), atol=1e-9
            )


@pytest.mark.parametrize(
    "name", ["paper_single_robot", "knife_edge", "pvtol_hover", "cart_pendulum_upright"]
)
def test_continuous_logs_evaluated_at_once_equal_the_per_sample_logs(name, monkeypatch):
    """A continuous run's logs of a batchable agent, all rows at once, against row by row."""
    import nhpbc.simulation.logs as logs
    from nhpbc.io import load_scenario

    scenario = load_scenario(ROOT / "scenarios" / f"{name}.yaml")
    options = dataclasses.replace(scenario.options, duration=min(scenario.options.duration, 3.0))
    calls = []
    original = logs._rows_at_once

    def spy(*args):
        rows = original(*args)
        calls.append(rows is not None)
        return rows

    monkeypatch.setattr(logs, "_rows_at_once", spy)
    at_once = simulate(scenario.agents, options, graph=scenario.graph)
    assert any(calls)  # at least one agent is evaluated at once
    monkeypatch.setattr(logs, "_rows_at_once", lambda *args: None)
    per_row = simulate(scenario.agents, options, graph=scenario.graph)
    for agent, log in per_row.agents.items():
        other = at_once.agents[agent]
        for key in ("q", "nu", "p_t", "p", "tau", "H_d", "V_d", "constraint_residual"):
            np.testing.assert_allclose(
                getattr(other, key), getattr(log, key), rtol=1e-10, atol=1e-12, err_msg=key
            )
        np.testing.assert_array_equal(other.branch, log.branch)
        np.testing.assert_allclose(other.matching_residual, log.matching_residual, atol=1e-10)
