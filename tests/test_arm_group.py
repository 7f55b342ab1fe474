"""ArmGroup: batched Pinocchio arms against the per-agent path, to round-off."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from nhpbc.io import scenario_from_dict
from nhpbc.potentials.repulsive_potential import RepulsionPotential
from nhpbc.simulation.arm_group import ArmGroup

ROOT = Path(__file__).resolve().parents[1]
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
        "controller": {"type": "ida_pbc", "K_v": [12.0, 12.0, 6.0], **controller},
        **extra,
    }


def _arm3_team() -> dict:
    """A ring of 5 arm3 with varied laws, and 2 arms in no team."""
    team: list[dict[str, Any]] = [
        {},
        {"posture_weight": [2.0, 1.0, 0.5], "posture": [0.1, 0.2, -0.3]},
        {
            "goal": {"frame": "link3", "position": [0.5, 0.5, 1.2]},
            "K_p": [[30, 2, 0], [2, 20, 1], [0, 1, 10]],
        },
        {"goal": {"q": [0.2, 0.4, -0.8]}, "K_p": [40.0, 30.0, 20.0]},
        {
            "goal": {"frame": "ee_link", "position": [0.0, 0.4, 1.3]},
            "K_p": 25.0,
            "posture_weight": 1.0,
        },
    ]
    agents = [
        _arm(f"a{i}", i, 7, law, cooperative={"frame": "ee_link"}) for i, law in enumerate(team)
    ]
    agents.append(
        _arm(
            "b",
            5,
            7,
            {
                "goal": {"frame": "ee_link", "position": [0.6, 0.7, 1.4]},
                "K_p": 60.0,
                "posture_weight": [0.5, 0.5, 0.5],
            },
        )
    )
    agents.append(_arm("c", 6, 7, {"goal": {"q": [0.0, 0.5, -1.0]}, "K_p": 50.0}))
    names = [a["name"] for a in agents[:5]]
    return {
        "name": "arm_group_test",
        "duration": 0.1,
        "control_rate": 100,
        "agents": agents,
        "graph": {
            "topologies": [{"kind": "ring", "agents": names, "weight": 1.5, "offset": 0.1}],
            "leaders": [{"agent": "a0", "gain": 2.0, "target": [0.0, 0.0, 1.2]}],
            "K_d": {"a0": 3.0, "a2": [[2.0, 0.5, 0.0], [0.5, 1.0, 0.0], [0.0, 0.0, 4.0]]},
        },
    }


def _ur5_team() -> dict:
    """Two UR5 (n = 6) in a line on ℓ = 2 (x and z of tool0), one more UR5 alone."""
    agents = []
    laws = [
        {"goal": {"frame": "tool0", "position": [0.35, -0.1, 0.6]}, "K_p": 200.0},
        {"goal": {"q": [0.0, -1.0, 1.0, -1.5, -1.5, 0.0]}, "K_p": 50.0, "posture_weight": 2.0},
        {
            "goal": {"frame": "wrist_3_link", "position": [0.3, 0.2, 0.5]},
            "K_p": [100.0, 80.0, 60.0],
            "posture_weight": 5.0,
        },
    ]
    for i, law in enumerate(laws):
        agents.append(
            {
                "name": f"u{i}",
                "model": {
                    "type": "urdf",
                    "robot": "ur5",
                    "armature": 0.05,
                    "world": {"position": [1.2 * i, 0.0, 0.0], "yaw": 0.4 * i},
                },
                "initial": {"q": [0.0, -1.2, 1.2, -1.5, -1.5, 0.0]},
                "controller": {"type": "ida_pbc", "K_v": 10.0, **law},
                **({"cooperative": {"frame": "tool0", "components": [0, 2]}} if i < 2 else {}),
            }
        )
    return {
        "name": "ur5_group_test",
        "duration": 0.1,
        "control_rate": 100,
        "agents": agents,
        "graph": {
            "edges": [{"tail": "u0", "head": "u1", "weight": 3.0, "offset": [0.5, 0.0]}],
            "K_d": {"u1": 2.0},
        },
    }


@pytest.fixture(scope="module")
def arm3_team():
    return scenario_from_dict(_arm3_team())


@pytest.fixture(scope="module")
def ur5_team():
    return scenario_from_dict(_ur5_team())


def _group(agents: list[Any], rows: list[int] | None = None) -> tuple[ArmGroup, list[int]]:
    """The group of ``agents[rows]`` (default all) and every agent's offset in x."""
    offsets = list(np.cumsum([0] + [2 * a.model.n for a in agents])[:-1])
    rows = list(range(len(agents))) if rows is None else rows
    index = {a.name: i for i, a in enumerate(agents)}
    group = ArmGroup([agents[i] for i in rows], rows, [offsets[i] for i in rows], index, None)
    return group, offsets


def _random_x(agents: list[Any], rng: np.random.Generator) -> np.ndarray:
    parts = []
    for agent in agents:
        model = agent.model.pin_model
        lower = np.maximum(model.lowerPositionLimit, -3.0)
        upper = np.minimum(model.upperPositionLimit, 3.0)
        parts += [rng.uniform(lower, upper), rng.normal(0.0, 1.0, agent.model.n)]
    return np.concatenate(parts)


def _per_agent(agents: list[Any], offsets: list[int], x: np.ndarray) -> dict[str, Any]:
    """States, team z (NaN rows outside the team), τ and energies from the per-agent path."""
    states = []
    for agent, start in zip(agents, offsets, strict=True):
        n = agent.model.n
        states.append(agent.model.reduce(x[start : start + n], x[start + n : start + 2 * n]))
    team = [getattr(a.controller, "cooperative", False) for a in agents]
    dim = max(
        (a.controller.variable.dim for a, t in zip(agents, team, strict=True) if t), default=0
    )
    z = np.full((len(agents), dim), np.nan)
    by_name = {}
    for i, (agent, state) in enumerate(zip(agents, states, strict=True)):
        if team[i]:
            z[i] = by_name[agent.name] = agent.controller.compute_cooperative_variable(state.q)
    taus = []
    for i, (agent, state) in enumerate(zip(agents, states, strict=True)):
        controller = agent.controller
        if team[i]:
            local = {name: by_name[name] for name in controller.neighbours}
            taus.append(controller.compute_input(state, None, local))
        else:
            taus.append(controller.compute_input(state, None))
    energies = [a.controller.compute_energy(s, None) for a, s in zip(agents, states, strict=True)]
    return {"states": states, "z": z, "tau": taus, "energies": energies}


def _close(actual: np.ndarray, expected: np.ndarray, tol: float = TOL) -> None:
    actual, expected = np.asarray(actual), np.asarray(expected)
    assert actual.shape == expected.shape
    scale = max(1.0, float(np.max(np.abs(expected))) if expected.size else 1.0)
    assert float(np.max(np.abs(actual - expected), initial=0.0)) <= tol * scale


def _compare(
    agents: list[Any],
    rows: list[int],
    seeds: range,
    tweak: Callable[[ArmGroup], None] | None = None,
) -> None:
    group, offsets = _group(agents, rows)
    assert group._live_views
    if tweak is not None:
        tweak(group)
    for seed in seeds:
        x = _random_x(agents, np.random.default_rng(seed))
        reference = _per_agent(agents, offsets, x)
        states = [reference["states"][i] for i in rows]
        state = group.evaluate(x)
        modes = group.initial_modes(0.0, state)
        assert modes == [
            agents[i].controller.initial_mode(0.0, s) for i, s in zip(rows, states, strict=True)
        ]
        _close(group.positions(state), np.array([s.q for s in states]))
        qdot, nu = group.velocities(state)
        _close(qdot, np.array([s.qdot for s in states]))
        _close(nu, np.array([s.nu for s in states]))
        _close(group.momenta(state), np.array([s.p for s in states]))
        z = group.cooperative_variables(state)
        if group.cooperative:
            assert z is not None
            np.testing.assert_array_equal(np.isnan(z), np.isnan(reference["z"][rows]))
            _close(np.nan_to_num(z), np.nan_to_num(reference["z"][rows]))
        else:
            assert z is None
        tau = group.inputs(state, modes, reference["z"], 0.0)
        expected = np.array([reference["tau"][i] for i in rows])
        _close(tau, expected)
        # The plant under the per-agent τ, against the model's own right-hand side.
        qdot, p_dot = group.dynamics(state, expected)
        for j, (i, s) in enumerate(zip(rows, states, strict=True)):
            q_ref, p_ref = agents[i].model.dynamics(s, reference["tau"][i])
            _close(qdot[j], q_ref)
            _close(p_dot[j], p_ref)
        H_d, V_d = group.energies(state, modes)
        _close(H_d, np.array([reference["energies"][i].H_d for i in rows]))
        _close(V_d, np.array([reference["energies"][i].V_d for i in rows]))
        np.testing.assert_array_equal(
            group.branch_codes(modes), [agents[i].controller.branch_code(None) for i in rows]
        )
        np.testing.assert_array_equal(group.residuals(state), np.zeros(len(rows)))
        assert np.all(np.isnan(group.matching(state, modes)))
        # Scatter: the team derivative's slices of the members.
        dx = np.full(x.size, np.nan)
        group.write(dx, qdot, p_dot)
        for j, i in enumerate(rows):
            n = agents[i].model.n
            np.testing.assert_array_equal(dx[offsets[i] : offsets[i] + n], qdot[j])
            np.testing.assert_array_equal(dx[offsets[i] + n : offsets[i] + 2 * n], p_dot[j])


def test_arm3_team_and_loners_match_the_per_agent_path(arm3_team):
    """Ring members (varied V_s, K_d, a leader) and arms in no team, in one group."""
    agents = arm3_team.agents
    assert all(ArmGroup.accepts(a) for a in agents)
    _compare(agents, list(range(len(agents))), range(6))


def test_subgroups_match_the_per_agent_path(arm3_team):
    """Only team members; only loners; members out of team order."""
    agents = arm3_team.agents
    _compare(agents, [3, 0, 4], range(3))
    _compare(agents, [6, 5], range(3))
    group, _ = _group(agents, [6, 5])
    assert not group.cooperative and group.network is None


def test_fallbacks_for_other_pinocchio_versions(arm3_team, ur5_team):
    """Upper-triangular M⁻¹ (older Pinocchio) and frame positions read afresh (copying bindings)."""

    def older(group: ArmGroup) -> None:
        group._symmetrise = np.arange(0, len(group), 2)
        group._live_views = False

    _compare(arm3_team.agents, [4, 5, 2], range(2), older)
    _compare(ur5_team.agents, [2, 0], range(2), older)


def test_ur5_team_matches_the_per_agent_path(ur5_team):
    """Another robot (n = 6), ℓ = 2 from components (x, z), one member alone."""
    agents = ur5_team.agents
    assert all(ArmGroup.accepts(a) for a in agents)
    _compare(agents, [0, 1, 2], range(4))
    _compare(agents, [1, 0], range(2))


def test_states_are_independent(arm3_team):
    """A state evaluated before another still gives its own numbers (shared pin.Data)."""
    agents = arm3_team.agents
    group, offsets = _group(agents)
    x1 = _random_x(agents, np.random.default_rng(10))
    x2 = _random_x(agents, np.random.default_rng(11))
    first, second = group.evaluate(x1), group.evaluate(x2)
    reference = _per_agent(agents, offsets, x2)
    _per_agent(agents, offsets, x1)  # moves the models' own data too
    _close(
        group.inputs(second, [None] * len(agents), reference["z"], 0.0), np.array(reference["tau"])
    )
    reference = _per_agent(agents, offsets, x1)
    tau = np.array(reference["tau"])
    _close(group.inputs(first, [None] * len(agents), reference["z"], 0.0), tau)
    _, p_dot = group.dynamics(first, tau)
    expected = [
        a.model.dynamics(s, t)[1] for a, s, t in zip(agents, reference["states"], tau, strict=True)
    ]
    _close(p_dot, np.array(expected))


def test_locality_non_neighbour_z_changes_nothing(arm3_team):
    """A member's τ reads its neighbours' z rows only."""
    agents = arm3_team.agents
    group, offsets = _group(agents)
    x = _random_x(agents, np.random.default_rng(3))
    reference = _per_agent(agents, offsets, x)
    state = group.evaluate(x)
    modes = group.initial_modes(0.0, state)
    tau = group.inputs(state, modes, reference["z"], 0.0)
    assert set(agents[0].controller.neighbours) == {"a1", "a4"}
    z = reference["z"].copy()
    z[2] += 5.0  # a2: not a neighbour of a0
    z[5:] = 1e9  # rows of arms in no team
    changed = group.inputs(state, modes, z, 0.0)
    np.testing.assert_array_equal(changed[0], tau[0])
    np.testing.assert_array_equal(changed[5:], tau[5:])
    assert not np.allclose(changed[1], tau[1]) and not np.allclose(changed[3], tau[3])
    z = reference["z"].copy()
    z[1] += 0.5  # a neighbour of a0
    assert not np.allclose(group.inputs(state, modes, z, 0.0)[0], tau[0])


def test_accepts_refuses_what_it_cannot_batch(arm3_team):
    """Repulsion attached, a constant M_d, other robots: the per-agent path keeps them."""
    data = _arm3_team()
    data["agents"][6]["controller"]["desired_inertia"] = 2.0
    data["agents"].append(
        {
            "name": "p",
            "model": {"type": "point_mass", "dim": 3},
            "initial": {"q": [0.0, 0.0, 0.0]},
            "controller": {"type": "passive", "K_v": 1.0},
        }
    )
    data["graph"]["edges"] = [{"tail": "p", "head": "a3"}]  # a team member of another model
    scenario = scenario_from_dict(data)
    agents = scenario.agents
    assert ArmGroup.accepts(agents[5])
    assert not ArmGroup.accepts(agents[6])  # M_d constant
    agents[0].controller.attach_repulsion(RepulsionPotential(3))
    agents[5].controller.attach_repulsion(RepulsionPotential(3))
    assert not ArmGroup.accepts(agents[0]) and not ArmGroup.accepts(agents[5])
    assert ArmGroup.accepts(agents[1])
    for agent in agents[7:]:
        assert not ArmGroup.accepts(agent)
    with pytest.raises(ValueError, match="not an arm"):
        _group(agents, [1, 6])


def test_avoidance_members_must_not_react(arm3_team):
    """Members may be obstacles to others, but a reacting member is refused."""

    class Avoidance:
        repulsions = [None] * 7

    group, _ = _group(arm3_team.agents, [1, 2])
    group.attach_avoidance(Avoidance())
    Avoidance.repulsions = [None, None, RepulsionPotential(3)] + [None] * 4
    with pytest.raises(ValueError, match="a2"):
        group.attach_avoidance(Avoidance())


def test_one_size_per_group(arm3_team, ur5_team):
    """Members of different n cannot share arrays."""
    agents = [*arm3_team.agents[5:], *ur5_team.agents[2:]]
    with pytest.raises(ValueError, match="one size"):
        _group(agents)
