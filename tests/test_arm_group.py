"""Pinocchio arms in FamilyGroup: the stacked model and law against each member alone.

The arm family (PinocchioModel, ManipulatorController, FramePositionPotential,
FramePositionVariable) is written over a batch axis, so the simulator steps
arms with :class:`~nhpbc.simulation.groups.FamilyGroup`. The reference is
the per-agent API: each member's own model and controller, called alone.
"""

from __future__ import annotations

import copy
import dataclasses
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

from nhpbc.io import load_scenario, scenario_from_dict
from nhpbc.simulation import simulate
from nhpbc.simulation.groups import FamilyGroup, PerAgentGroup
from nhpbc.simulation.simulator import _Team

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))
import scaling  # noqa: E402

ARM = str(ROOT / "urdf" / "arm3" / "arm3.urdf")

#: Relative tolerance of every comparison with the per-agent path.
TOL = 1e-12


def _arm(name: str, i: int, count: int, controller: dict, **extra: Any) -> dict:
    """An arm3 on a circle (each with its own base placement and armature)."""
    angle = 2 * np.pi * i / count
    return {
        "name": name,
        "model": {
            "type": "urdf",
            "urdf": ARM,
            "armature": [0.1 + 0.02 * i, 0.01 * i, 0.0],
            "world": {"position": [3 * np.cos(angle), 3 * np.sin(angle), 0.0], "yaw": angle},
        },
        "initial": {"q": [0.0, 0.3, -0.6]},
        "controller": {"type": "ida_pbc", "K_v": [12.0 + i, 12.0, 6.0 - 0.3 * i], **controller},
        **extra,
    }


def _arm3_team() -> dict:
    """Twelve arm3 in four families (by law structure) with every parameter varied.

    - t0..t5, a ring: task goals on ee_link or link3 (frames differ), posture
      terms, z on ee_link or link3, a leader, K_d on some;
    - z0, z1, team members with no potential of their own (moved by the network);
    - c0, c1, joint goals, in no team;
    - d0, d1, constant desired inertias (the general law, kinetic shaping), in no team.
    """
    gains = [25.0, [30.0, 20.0, 10.0], [[30, 2, 0], [2, 20, 1], [0, 1, 10]], 40.0, 15.0, 60.0]
    agents = []
    for i in range(6):
        frame = "ee_link" if i % 2 == 0 else "link3"
        law = {
            "goal": {"frame": frame, "position": [0.4 + 0.05 * i, 0.5 - 0.1 * i, 1.2]},
            "K_p": gains[i],
            "posture_weight": [2.0 - 0.2 * i, 1.0, 0.5 + 0.1 * i],
            "posture": [0.1 * i, 0.2, -0.3],
        }
        cooperative = {"frame": "link3" if i in (1, 4) else "ee_link"}
        agents.append(_arm(f"t{i}", i, 12, law, cooperative=cooperative))
    for i in range(2):
        agents.append(_arm(f"z{i}", 6 + i, 12, {}, cooperative={"frame": "ee_link"}))
    for i in range(2):
        law = {"goal": {"q": [0.1 * i, 0.5, -1.0 + 0.2 * i]}, "K_p": [50.0, 40.0 + i, 30.0]}
        agents.append(_arm(f"c{i}", 8 + i, 12, law))
    for i, M_d in enumerate(([[2.0, 0.1, 0.0], [0.1, 1.5, 0.0], [0.0, 0.0, 0.4]], [1.0, 2.0, 0.5])):
        law = {
            "goal": {"frame": "ee_link", "position": [0.6, 0.7 - 0.2 * i, 1.4]},
            "K_p": 60.0,
            "desired_inertia": M_d,
        }
        agents.append(_arm(f"d{i}", 10 + i, 12, law))
    ring = [f"t{i}" for i in range(6)]
    return {
        "name": "arm_family_test",
        "duration": 0.3,
        "control_rate": 100,
        "agents": agents,
        "graph": {
            "topologies": [{"kind": "ring", "agents": ring, "weight": 1.5, "offset": 0.1}],
            "edges": [
                {"tail": "t2", "head": "z0", "weight": 2.0, "offset": [0.1, 0.0, 0.0]},
                {"tail": "z0", "head": "z1", "weight": 0.5},
            ],
            "leaders": [{"agent": "t0", "gain": 2.0, "target": [0.0, 0.0, 1.2]}],
            "K_d": {
                "t0": 3.0,
                "t2": [[2.0, 0.5, 0.0], [0.5, 1.0, 0.0], [0.0, 0.0, 4.0]],
                "z1": 1.0,
            },
        },
    }


def _ur_team() -> dict:
    """Six-joint arms of three URDFs (UR3, UR5, UR10): one family per law structure.

    u0 (UR5) and v0 (UR3) are in a team on ℓ = 2 (x and z of tool0); u1 (UR5)
    and v1 (UR10) are in none; all four have a task goal and a posture term.
    """
    agents = []
    laws = [
        ("u0", "ur5", {"frame": "tool0", "position": [0.35, -0.1, 0.6]}, 200.0, True),
        ("v0", "ur3", {"frame": "wrist_3_link", "position": [1.3, 0.1, 0.4]}, 80.0, True),
        ("u1", "ur5", {"frame": "wrist_3_link", "position": [2.7, 0.2, 0.5]}, 100.0, False),
        ("v1", "ur10", {"frame": "tool0", "position": [3.6, -0.3, 0.7]}, 150.0, False),
    ]
    for i, (name, robot, goal, K_p, team) in enumerate(laws):
        agents.append(
            {
                "name": name,
                "model": {
                    "type": "urdf",
                    "robot": robot,
                    "armature": 0.05 + 0.01 * i,
                    "world": {"position": [1.2 * i, 0.0, 0.0], "yaw": 0.4 * i},
                },
                "initial": {"q": [0.0, -1.2, 1.2, -1.5, -1.5, 0.0]},
                "controller": {
                    "type": "ida_pbc",
                    "K_v": 10.0 + i,
                    "goal": goal,
                    "K_p": K_p,
                    "posture_weight": 2.0 + i,
                },
                **({"cooperative": {"frame": "tool0", "components": [0, 2]}} if team else {}),
            }
        )
    return {
        "name": "ur_family_test",
        "duration": 0.2,
        "control_rate": 100,
        "agents": agents,
        "graph": {
            "edges": [{"tail": "u0", "head": "v0", "weight": 3.0, "offset": [0.5, 0.0]}],
            "K_d": {"v0": 2.0},
        },
    }


def _team(data: dict, batch: str = "always") -> tuple[Any, _Team]:
    scenario = scenario_from_dict(copy.deepcopy(data), base_dir=ROOT / "scenarios")
    options = dataclasses.replace(scenario.options, batch=batch)
    return scenario, _Team(scenario.agents, options, scenario.avoidance, scenario.graph)


@pytest.fixture(scope="module")
def arm3_team():
    return _team(_arm3_team())


@pytest.fixture(scope="module")
def ur_team():
    return _team(_ur_team())


def _names(groups: list[Any]) -> list[tuple[str, list[str]]]:
    return [(type(group).__name__, group.names) for group in groups]


def test_build_groups_gives_family_groups_for_arms(arm3_team, ur_team):
    """Arms alone, in teams, reacting to avoidance: FamilyGroup, one per law structure."""
    _, team = arm3_team
    assert _names(team.build_groups("always")) == [
        ("FamilyGroup", [f"t{i}" for i in range(6)]),
        ("FamilyGroup", ["z0", "z1"]),
        ("FamilyGroup", ["c0", "c1"]),
        ("FamilyGroup", ["d0", "d1"]),
    ]
    assert {type(g) for g in team.build_groups("never")} == {PerAgentGroup}
    _, team = ur_team  # three URDFs of six joints: stacked by law structure, not by file
    assert _names(team.build_groups("always")) == [
        ("FamilyGroup", ["u0", "v0"]),
        ("FamilyGroup", ["u1", "v1"]),
    ]
    _, team = _team(scaling._ring("arm", 12, 0.1))  # benchmarks/scaling.py
    assert _names(team.build_groups("auto")) == [("FamilyGroup", [f"a{i}" for i in range(12)])]
    for name, arms in (
        ("arm3_reach", ["arm3"]),
        ("paper_heterogeneous", ["arm1", "arm2"]),
        ("arms_crossing", ["a", "b"]),  # both react to the other's field
    ):
        scenario = load_scenario(ROOT / "scenarios" / f"{name}.yaml")
        team = _Team(scenario.agents, scenario.options, scenario.avoidance, scenario.graph)
        assert ("FamilyGroup", arms) in _names(team.build_groups("always")), name


def _random_x(team: _Team, rng: np.random.Generator) -> np.ndarray:
    x = np.zeros(team.size)
    for agent, (sq, sp) in zip(team.agents, team.slices, strict=True):
        model = agent.model.pin_model
        lower = np.maximum(model.lowerPositionLimit, -3.0)
        upper = np.minimum(model.upperPositionLimit, 3.0)
        x[sq] = rng.uniform(lower, upper)
        x[sp] = rng.normal(0.0, 1.0, agent.model.n)
    return x


def _alone(team: _Team, x: np.ndarray) -> dict[str, Any]:
    """Every agent's state, z, τ and energies, each agent evaluated alone (the reference)."""
    states = [team.reduce(i, x) for i in range(len(team.agents))]
    z = np.full((len(team.agents), max(team.dim, 1)), np.nan)
    by_name = {}
    for i in sorted(team.cooperative):
        agent = team.agents[i]
        z[i] = by_name[agent.name] = agent.controller.compute_cooperative_variable(states[i].q)
    taus, energies = [], []
    for i, (agent, state) in enumerate(zip(team.agents, states, strict=True)):
        controller = agent.controller
        if i in team.cooperative:
            local = {name: by_name[name] for name in controller.neighbours}
            taus.append(controller.compute_input(state, None, local))
        else:
            taus.append(controller.compute_input(state, None))
        energies.append(controller.compute_energy(state, None))
    return {"states": states, "z": z[:, : team.dim], "tau": taus, "energies": energies}


def _close(actual: Any, expected: Any, tol: float = TOL) -> float:
    """Assert |actual - expected| ≤ tol · max(1, |expected|); return that relative difference."""
    actual, expected = np.asarray(actual, dtype=float), np.asarray(expected, dtype=float)
    assert actual.shape == expected.shape
    scale = max(1.0, float(np.max(np.abs(expected), initial=0.0)))
    worst = float(np.max(np.abs(actual - expected), initial=0.0)) / scale
    assert worst <= tol, worst
    return worst


def _compare(team: _Team, groups: list[Any], seeds: range) -> dict[str, float]:
    """Every quantity of every group against each member alone, at seeded random states.

    Returns the largest relative difference of each quantity.
    """
    worst: dict[str, float] = {}

    def check(key: str, actual: Any, expected: Any) -> None:
        worst[key] = max(worst.get(key, 0.0), _close(actual, expected))

    for seed in seeds:
        x = _random_x(team, np.random.default_rng(seed))
        reference = _alone(team, x)
        states = [group.evaluate(x) for group in groups]
        z = team.cooperative_array(groups, states)
        if z is not None:
            np.testing.assert_array_equal(np.isnan(z), np.isnan(reference["z"]))
            check("z", np.nan_to_num(z), np.nan_to_num(reference["z"]))
        for group, state in zip(groups, states, strict=True):
            rows = group.members.tolist()
            own = [reference["states"][i] for i in rows]
            modes = group.initial_modes(0.0, state)
            for key in ("q", "qdot", "nu", "p", "p_t", "dH_dq", "dV_dq"):
                expected = np.array([getattr(s, key) for s in own])
                check(key, np.reshape(getattr(state, key), expected.shape), expected)
            tau = group.inputs(state, modes, z, 0.0)
            check("tau", tau, np.array([reference["tau"][i] for i in rows]))
            H_d, V_d = group.energies(state, modes)
            energies = [reference["energies"][i] for i in rows]
            check("H_d", H_d, [e.H_d for e in energies])
            check("V_d", V_d, [e.V_d for e in energies])
            # The plant under each member's own τ, against the member's own right-hand side.
            own_tau = np.array([reference["tau"][i] for i in rows])
            qdot, p_dot = group.dynamics(state, own_tau)
            for j, (i, s) in enumerate(zip(rows, own, strict=True)):
                q_ref, p_ref = team.agents[i].model.dynamics(s, reference["tau"][i])
                check("qdot", qdot[j], q_ref)
                check("p_dot", p_dot[j], p_ref)
            np.testing.assert_array_equal(group.branch_codes(modes), np.ones(len(rows)))
            np.testing.assert_array_equal(group.residuals(state), np.zeros(len(rows)))
            assert np.all(np.isnan(group.matching(state, modes)))
    return worst


def _report(label: str, worst: dict[str, float]) -> None:
    print(f"{label}: " + ", ".join(f"{key} {value:.1e}" for key, value in worst.items()))


def test_arm3_families_equal_each_member_alone(arm3_team):
    """τ, H_d, V_d, the reduced state and the plant, to 1e-12, at seeded random states."""
    _, team = arm3_team
    _report(
        "arm3 families, relative differences", _compare(team, team.build_groups("always"), range(6))
    )


def test_six_joint_arms_of_three_urdfs_equal_each_member_alone(ur_team):
    _, team = ur_team
    _report(
        "UR3/UR5/UR10, relative differences", _compare(team, team.build_groups("always"), range(4))
    )


def test_members_in_any_order_and_subgroups(arm3_team):
    """A group of some members, out of team order (their rows of z, their own laws)."""
    _, team = arm3_team
    offsets = [sq.start for sq, _ in team.slices]
    for rows in ([3, 0, 5], [4, 1], [2], [11]):
        group = FamilyGroup(
            [team.agents[i] for i in rows], rows, [offsets[i] for i in rows], team.index, team.dim
        )
        others = [g for g in team.build_groups("always") if not set(g.members) & set(rows)]
        placed = {i for g in others for i in g.members.tolist()}
        singles = [
            PerAgentGroup(team.agents[i], i, offsets[i], team.index)
            for i in range(len(team.agents))
            if i not in placed and i not in rows
        ]
        _compare(team, [group, *others, *singles], range(2))


def test_fallbacks_for_other_pinocchio_versions():
    """CRBA filling one triangle (older Pinocchio) and bindings that copy oMf (no live views)."""
    for data in (_arm3_team(), _ur_team()):
        _, team = _team(data)
        groups = team.build_groups("always")
        for group in groups:
            for model in {id(m): m for m in _models(group)}.values():
                model._crba_full = False
                model._live_views = False
                model._views.clear()
                model._kinematics.clear()
        _compare(team, groups, range(2))


def _models(group: FamilyGroup) -> list[Any]:
    """The stacked Pinocchio models a group uses (its model, and its law's)."""
    controller = group.controller
    law = getattr(controller, "law", controller)
    found = [group.model, law.model]
    variable = getattr(controller, "variable", None)
    if variable is not None:
        found.append(variable.model)
    return found


def test_states_are_independent(arm3_team):
    """A state evaluated before another still gives its own numbers (one Data per member)."""
    _, team = arm3_team
    groups = team.build_groups("always")
    x1 = _random_x(team, np.random.default_rng(10))
    x2 = _random_x(team, np.random.default_rng(11))
    first = [g.evaluate(x1) for g in groups]
    second = [g.evaluate(x2) for g in groups]
    _alone(team, x1)  # moves the members' own Data too
    for x, states in ((x2, second), (x1, first)):
        reference = _alone(team, x)
        z = team.cooperative_array(groups, states)
        for group, state in zip(groups, states, strict=True):
            rows = group.members.tolist()
            tau = group.inputs(state, group.initial_modes(0.0, state), z, 0.0)
            _close(tau, np.array([reference["tau"][i] for i in rows]))


def test_locality_non_neighbour_z_changes_nothing(arm3_team):
    """A member's τ reads its neighbours' z rows only."""
    _, team = arm3_team
    group = team.build_groups("always")[0]  # the ring t0..t5
    x = _random_x(team, np.random.default_rng(3))
    state = group.evaluate(x)
    modes = group.initial_modes(0.0, state)
    z = _alone(team, x)["z"]
    tau = group.inputs(state, modes, z, 0.0)
    assert set(team.agents[0].controller.neighbours) == {"t1", "t5"}
    changed_z = z.copy()
    changed_z[3] += 5.0  # t3: not a neighbour of t0
    changed_z[6:] = 1e9  # z0, z1 (t2's neighbour z0 aside) and the rows of arms in no team
    changed_z[team.index["z0"]] = z[team.index["z0"]]
    changed = group.inputs(state, modes, changed_z, 0.0)
    np.testing.assert_array_equal(changed[0], tau[0])
    assert not np.allclose(changed[2], tau[2]) and not np.allclose(changed[4], tau[4])
    changed_z = z.copy()
    changed_z[1] += 0.5  # a neighbour of t0
    assert not np.allclose(group.inputs(state, modes, changed_z, 0.0)[0], tau[0])


def _runs(data: dict, **replace: Any) -> tuple[Any, Any]:
    """The same sampled run with batch "never" and "always"."""
    results = []
    for batch in ("never", "always"):
        scenario = scenario_from_dict(copy.deepcopy(data), base_dir=ROOT / "scenarios")
        options = dataclasses.replace(scenario.options, batch=batch, **replace)
        results.append(
            simulate(scenario.agents, options, graph=scenario.graph, avoidance=scenario.avoidance)
        )
    return results[0], results[1]


def _same_run(a: Any, b: Any, tol: float = 1e-9) -> float:
    """Each logged quantity of run b within tol · max(1, |a|) of run a; the largest such ratio."""
    assert a.failure is None and b.failure is None
    moved = max(np.max(np.abs(log.q[-1] - log.q[0])) for log in a.agents.values())
    assert moved > 1e-3
    worst = 0.0
    for name in a.agents:
        for key in ("q", "nu", "tau", "H_d", "V_d"):
            expected, actual = getattr(a.agents[name], key), getattr(b.agents[name], key)
            scale = max(1.0, float(np.max(np.abs(expected))))
            np.testing.assert_allclose(actual, expected, rtol=0, atol=tol * scale, err_msg=key)
            worst = max(worst, float(np.max(np.abs(actual - expected))) / scale)
    return worst


def _shipped(name: str, **changes: Any) -> dict:
    data = yaml.safe_load((ROOT / "scenarios" / f"{name}.yaml").read_text())
    data.update(changes)
    data.pop("integrator", None)
    return data


@pytest.mark.parametrize(
    "name",
    ["arm3 families", "UR3/UR5/UR10", "scaling ring", "paper_heterogeneous", "arms_crossing"],
)
def test_sampled_runs_always_equal_never(name):
    """Whole sampled runs: the batched groups against the per-agent path, to 1e-9."""
    data = {
        "arm3 families": _arm3_team,
        "UR3/UR5/UR10": _ur_team,
        "scaling ring": lambda: scaling._ring("arm", 20, 0.5),
        "paper_heterogeneous": lambda: _shipped(
            "paper_heterogeneous", duration=2.0, control_rate=100
        ),
        # Both arms react to the other's field (read from the avoidance arrays).
        "arms_crossing": lambda: _shipped("arms_crossing", duration=3.0, control_rate=200),
    }[name]()
    if name == "arm3 families":
        # arm3's URDF limits bind here: a clipped torque turns the batch's
        # last-digit rounding into 5e-9. Batching is what this compares (every
        # path's saturation is compared in tests/test_actuator_limits.py).
        for agent in data["agents"]:
            agent["model"]["limits"] = False
    never, always = _runs(data)
    worst = _same_run(never, always)
    if name == "arms_crossing":
        assert np.nanmin(never.avoidance.min_distance) < 0.3  # the fields acted
    print(f"{name}: largest relative difference over the run {worst:.1e}")


@pytest.mark.parametrize("name", ["arm3_reach", "ur5_reach"])
def test_continuous_logs_of_an_arm_at_once_equal_row_by_row(name, monkeypatch):
    """A lone arm in continuous mode: its log rows evaluated as one batch of rows."""
    import nhpbc.simulation.logs as logs

    scenario = load_scenario(ROOT / "scenarios" / f"{name}.yaml")
    options = dataclasses.replace(scenario.options, duration=1.0)
    calls = []
    original = logs._rows_at_once

    def spy(*args):
        rows = original(*args)
        calls.append(rows is not None)
        return rows

    monkeypatch.setattr(logs, "_rows_at_once", spy)
    at_once = simulate(scenario.agents, options)
    assert any(calls)  # the arm's rows were evaluated at once
    monkeypatch.setattr(logs, "_rows_at_once", lambda *args: None)
    per_row = simulate(scenario.agents, options)
    for agent, log in per_row.agents.items():
        other = at_once.agents[agent]
        for key in ("q", "nu", "p_t", "p", "tau", "H_d", "V_d"):
            np.testing.assert_allclose(
                getattr(other, key), getattr(log, key), rtol=1e-10, atol=1e-12, err_msg=key
            )
