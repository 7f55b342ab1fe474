"""PVTOLs and cart–pendulums in FamilyGroup: the stacked law against each member alone.

The underactuated family (models, designs, UnderactuatedController and the
team law with the design's z) is written once over a batch axis, so the
simulator steps its agents in :class:`FamilyGroup` with the family's own
methods on stacked objects. The reference is each member evaluated alone,
through the per-agent API (a batch of none: ``model.reduce(q, p)``,
``controller.compute_input(state, mode)`` or, in a team, with its
neighbours' z): the group must give the same τ, H_d, V_d, z and matching
residuals at seeded random states, the same closed loop over a run, and a
member must read only its neighbours' z.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from scipy.linalg import null_space

from nhpbc.controllers.ida_pbc import IdaPbcController
from nhpbc.io import scenario_from_dict
from nhpbc.models.cart_pendulum import CartPendulumModel
from nhpbc.models.pvtol import PvtolModel, PvtolParameters
from nhpbc.simulation import simulate
from nhpbc.simulation.groups import AgentGroup, FamilyGroup
from nhpbc.simulation.simulator import _Team

ROOT = Path(__file__).resolve().parents[1]

#: Relative tolerance of every comparison with the member evaluated alone.
TOL = 1e-12

#: The largest relative differences seen, by quantity (reported by the last test).
WORST: dict[str, float] = {}


@pytest.fixture(scope="module", autouse=True)
def _report_differences():
    """After the module: the largest differences seen, in the terminal summary."""
    yield
    from conftest import REPORT

    if WORST:
        REPORT.append(
            "underactuated FamilyGroup vs each member alone, largest difference: "
            + ", ".join(f"{key} {value:.2g}" for key, value in sorted(WORST.items()))
        )


def _pvtol(name: str, i: int, **law: Any) -> dict:
    """A PVTOL with its own g, ε and gains."""
    return {
        "name": name,
        "model": {"type": "pvtol", "gravity": 9.81 + 0.2 * i, "epsilon": 0.08 + 0.01 * i},
        "initial": {"q": [1.5 * i, 0.2 * i, 0.05 * i - 0.1]},
        "controller": {"type": "pvtol_ida_pbc", "K_d": 2.0 + 0.3 * i, "k1": 1.5 + 0.2 * i, **law},
    }


def _cart(name: str, i: int, **law: Any) -> dict:
    """A cart–pendulum with its own L and gains."""
    return {
        "name": name,
        "model": {"type": "cart_pendulum", "length": 1.0 + 0.4 * i, "gravity": 9.81},
        "initial": {"q": [0.2 - 0.1 * i, 0.5 * i], "nu": [0.1, 0.0]},
        "controller": {
            "type": "cart_pendulum_ida_pbc",
            "k": 0.05 + 0.01 * i,
            "m22": 0.01 + 0.002 * i,
            "K_v": 0.08 + 0.01 * i,
            **law,
        },
    }


def _pvtol_team() -> dict:
    """A ring of 5 PVTOLs (a leader, K_d, varied gains), 3 lone PVTOLs and 2 lone carts."""
    team = [
        _pvtol("a0", 0),
        _pvtol("a1", 1, k2=5.0, k3=1.2),
        _pvtol("a2", 2, K_v=[[0.3, 0.1], [0.1, 0.2]]),
        _pvtol("a3", 3, goal={"z": [1.0, 2.0]}, K_z=[[1.0, 0.2], [0.2, 2.0]]),
        _pvtol("a4", 4, K_d=[[2.0, 0.4], [0.4, 1.0]], k3=0.9),
    ]
    alone = [
        _pvtol("b", 5, goal={"z": [0.5, -1.0]}, K_z=3.0, K_v=0.2),
        _pvtol("c", 6, goal={"z": [-1.0, 0.0]}, K_z=[[2.0, 0.0], [0.0, 1.0]], k2=4.0),
        _pvtol("g", 7, goal={"z": [0.3, 0.4]}, K_z=1.5),
        _cart("d", 0, goal={"z": [1.5]}, K_z=20.0),
        _cart("e", 1, goal={"z": [-0.5]}, K_z=10.0, K_d=0.3),
    ]
    return {
        "name": "pvtol_group_test",
        "duration": 0.5,
        "control_rate": 100,
        "agents": [*team, *alone],
        "graph": {
            "topologies": [
                {
                    "kind": "ring",
                    "agents": [a["name"] for a in team],
                    "weight": 1.5,
                    "offset": [0.1, 0.2],
                }
            ],
            "leaders": [{"agent": "a0", "gain": 2.0, "target": [0.0, 1.0]}],
            "K_d": {"a1": 1.0, "a3": [[2.0, 0.3], [0.3, 1.0]]},
        },
    }


def _cart_team() -> dict:
    """Three cart–pendulums and a point-mass leader in a line (Valk & Keviczky 2018), two alone."""
    carts = [_cart("D", 0), _cart("E", 1, K_d=0.2), _cart("G", 2, K_v=0.1)]
    return {
        "name": "cart_group_test",
        "duration": 0.5,
        "control_rate": 200,
        "agents": [
            *carts,
            {
                "name": "F",
                "model": {"type": "point_mass", "mass": 15.0, "dim": 1},
                "initial": {"q": [-1.0], "nu": [0.0]},
                "controller": {"type": "passive", "K_v": 15.0},
            },
            _cart("H", 3, goal={"z": [0.7]}, K_z=15.0),
            _cart("I", 4, goal={"z": [-0.2]}, K_z=5.0, K_d=0.1),
        ],
        "graph": {
            "edges": [
                {"tail": "D", "head": "E", "weight": 20.0, "offset": 0.5},
                {"tail": "E", "head": "F", "weight": 30.0, "offset": 0.5},
                {"tail": "G", "head": "E", "weight": 10.0, "offset": -0.3},
            ],
            "leaders": [{"agent": "F", "gain": 50.0, "target": 2.0}],
            "K_d": {"D": 0.5, "G": 1.0},
        },
    }


def _team(make: Any) -> _Team:
    scenario = scenario_from_dict(make())
    return _Team(scenario.agents, scenario.options, scenario.avoidance, scenario.graph)


def _underactuated(agent: Any) -> bool:
    return isinstance(agent.model, (PvtolModel, CartPendulumModel))


def _random_x(team: _Team, rng: np.random.Generator) -> np.ndarray:
    """Random (q, p̃) of every agent, inside the designs' domains."""
    x = team.initial_state()
    for agent, (sq, sp) in zip(team.agents, team.slices, strict=True):
        if isinstance(agent.model, PvtolModel):
            x[sq] = np.r_[rng.normal(0.0, 2.0, 2), rng.uniform(-1.4, 1.4)]
        elif isinstance(agent.model, CartPendulumModel):
            x[sq] = np.r_[rng.uniform(-1.2, 1.2), rng.normal(0.0, 2.0)]
        else:
            x[sq] = rng.normal(0.0, 1.0, agent.model.n)
        x[sp] = rng.normal(0.0, 1.0, agent.model.n - agent.model.k)
    return x


def _close(name: str, actual: Any, expected: Any, scale: float | None = None) -> None:
    """|actual - expected| ≤ TOL · scale (default: max(1, |expected|)); records the worst."""
    actual, expected = np.asarray(actual, dtype=float), np.asarray(expected, dtype=float)
    assert actual.shape == expected.shape, name
    if scale is None:
        scale = max(1.0, float(np.max(np.abs(expected), initial=0.0)))
    error = float(np.max(np.abs(actual - expected), initial=0.0)) / scale
    WORST[name] = max(WORST.get(name, 0.0), error)
    assert error <= TOL, f"{name}: {error:.3g}"


def _alone(team: _Team, x: np.ndarray) -> dict[str, Any]:
    """Each agent alone: its reduced state, its z (team members) and its neighbours' z."""
    states = [team.reduce(i, x) for i in range(len(team.agents))]
    z = {
        team.agents[i].name: team.agents[i].controller.compute_cooperative_variable(states[i].q)
        for i in team.cooperative
    }
    z_rows = np.full((len(team.agents), team.dim), np.nan)
    for name, value in z.items():
        z_rows[team.index[name]] = value
    return {"states": states, "z": z, "z_rows": z_rows}


def _own_tau(team: _Team, i: int, state: Any, mode: Any, z: dict[str, np.ndarray]) -> np.ndarray:
    controller = team.agents[i].controller
    if i in team.cooperative:
        neighbours = {name: z[name] for name in controller.neighbours}
        return controller.compute_input(state, mode, neighbours)
    return controller.compute_input(state, mode)


def _compare(make: Any, seeds: range) -> list[FamilyGroup]:
    """Every group of ``build_groups("always")`` against its members alone at random states."""
    team = _team(make)
    groups = team.build_groups("always")
    for group in groups:
        if any(_underactuated(agent) for agent in group.agents):
            assert isinstance(group, FamilyGroup), group.names
    for seed in seeds:
        x = _random_x(team, np.random.default_rng(seed))
        alone = _alone(team, x)
        for group in groups:
            rows = group.members.tolist()
            states = [alone["states"][i] for i in rows]
            modes_alone = [
                team.agents[i].controller.initial_mode(0.0, s)
                for i, s in zip(rows, states, strict=True)
            ]
            state = group.evaluate(x)
            modes = group.initial_modes(0.0, state)
            _close("q", group.positions(state), np.array([s.q for s in states]))
            _close("p", group.momenta(state), np.array([s.p for s in states]))
            z = group.cooperative_variables(state)
            if group.cooperative:
                _close("z", z, alone["z_rows"][rows])
            tau = group.inputs(state, modes, alone["z_rows"], 0.0)
            own = [
                _own_tau(team, i, s, m, alone["z"])
                for i, s, m in zip(rows, states, modes_alone, strict=True)
            ]
            _close("tau", tau, np.array(own))
            qdot, p_dot = group.dynamics(state, tau)
            for j, (i, s) in enumerate(zip(rows, states, strict=True)):
                q_ref, p_ref = team.agents[i].model.dynamics(s, np.asarray(own[j]))
                _close("qdot", qdot[j], q_ref)
                _close("p_t_dot", p_dot[j], p_ref)
            H_d, V_d = group.energies(state, modes)
            energies = [
                team.agents[i].controller.compute_energy(s, m)
                for i, s, m in zip(rows, states, modes_alone, strict=True)
            ]
            _close("H_d", H_d, [e.H_d for e in energies])
            _close("V_d", V_d, [e.V_d for e in energies])
            np.testing.assert_array_equal(
                group.branch_codes(modes),
                [
                    team.agents[i].controller.branch_code(m)
                    for i, m in zip(rows, modes_alone, strict=True)
                ],
            )
            if not all(_underactuated(agent) for agent in group.agents):
                continue
            # Matching: the residual vectors of the stacked law and the logged number.
            kinetic, potential = group.controller.compute_matching_residuals(state, modes)
            logged = group.matching(state, modes)
            for j, (i, s, m) in enumerate(zip(rows, states, modes_alone, strict=True)):
                k_ref, v_ref = team.agents[i].controller.compute_matching_residuals(s, m)
                _close("matching", kinetic[j], k_ref)
                _close("matching", potential[j], v_ref)
                _close("matching", logged[j], np.max(np.abs(np.r_[k_ref, v_ref])))
    return groups


def test_pvtol_team_and_loners_equal_each_member_alone():
    """Ring members (a leader, K_d, a goal, K_v, varied g, ε, k's), loners, carts."""
    groups = _compare(_pvtol_team, range(6))
    names = sorted(tuple(g.names) for g in groups)
    assert names == [("a0", "a1", "a2", "a4"), ("a3",), ("b", "c", "g"), ("d", "e")]
    ring = next(g for g in groups if g.names[0] == "a0")
    # Mixed parameters: the stacked model and design carry the batch axis [N].
    assert np.shape(ring.model.parameters.epsilon) == (4,)
    assert np.shape(ring.controller.law.design.k1) == (4,)
    # One design per member, shared by the law, its potential and the team's z.
    design = ring.controller.law.design
    assert ring.controller.variable.design is design
    assert ring.controller.law.potential.design is design


def test_cart_pendulum_team_and_loners_equal_each_member_alone():
    """A team next to a point mass (its z read from the team rows) and lone carts."""
    groups = _compare(_cart_team, range(6))
    names = sorted(tuple(g.names) for g in groups)
    assert names == [("D", "E", "G"), ("F",), ("H", "I")]


def test_matching_residuals_that_do_not_vanish():
    """Plants whose g, ε (a, b) differ from their designs': O(1) residuals that still agree."""
    team = _team(_pvtol_team)
    for agent in team.agents[5:8]:
        agent.model.parameters = PvtolParameters(gravity=7.0, epsilon=0.15)
    for agent in team.agents[8:]:
        agent.model.a = 2.0 * agent.model.a
        agent.model.b = 1.3 * agent.model.b
    groups = [g for g in team.build_groups("always") if g.names[0] in ("b", "d")]
    assert [g.names for g in groups] == [["b", "c", "g"], ["d", "e"]]
    for seed in range(4):
        x = _random_x(team, np.random.default_rng(seed))
        for group in groups:
            state = group.evaluate(x)
            modes = group.initial_modes(0.0, state)
            kinetic, potential = group.controller.compute_matching_residuals(state, modes)
            for j, i in enumerate(group.members.tolist()):
                own = team.agents[i].controller.compute_matching_residuals(team.reduce(i, x))
                scale = max(1.0, float(np.max(np.abs(np.r_[own.kinetic, own.potential]))))
                _close("matching (unmatched)", kinetic[j], own.kinetic, scale)
                _close("matching (unmatched)", potential[j], own.potential, scale)
            assert np.min(np.abs(potential)) > 1e-2


def test_the_design_annihilator_is_the_generic_one_up_to_sign():
    """F^⊥ of the design, normalised, against scipy's null space and the batched SVD."""
    team = _team(_pvtol_team)
    for group in team.build_groups("always"):
        law = getattr(group.controller, "law", group.controller)
        for seed in range(3):
            state = group.evaluate(_random_x(team, np.random.default_rng(seed)))
            design = law.compute_annihilator(state)  # [N, 1, n]
            generic = IdaPbcController.compute_annihilator(law, state)  # batched SVD
            assert design.shape == generic.shape == (len(group), 1, group.n)
            for j, i in enumerate(group.members.tolist()):
                alone = team.agents[i].model.reduce(state.q[j], state.p_t[j])
                basis = null_space(alone.F_t.T).T
                for rows in (design[j], generic[j]):
                    _close("annihilator", rows * np.sign(np.sum(rows * basis)), basis)


def test_states_are_independent():
    """A state evaluated before another still gives its own numbers (no cache between calls)."""
    team = _team(_pvtol_team)
    group = next(g for g in team.build_groups("always") if g.names[0] == "b")
    x1 = _random_x(team, np.random.default_rng(10))
    x2 = _random_x(team, np.random.default_rng(11))
    first, second = group.evaluate(x1), group.evaluate(x2)
    for state, x in ((second, x2), (first, x1), (second, x2)):
        tau = group.inputs(state, None, None, 0.0)
        for j, i in enumerate(group.members.tolist()):
            _close("tau", tau[j], team.agents[i].controller.compute_input(team.reduce(i, x)))


def test_locality_non_neighbour_z_changes_nothing():
    """A member's τ reads its neighbours' z rows only."""
    team = _team(_pvtol_team)
    group = next(g for g in team.build_groups("always") if g.names[0] == "a0")
    assert group.names == ["a0", "a1", "a2", "a4"]
    x = _random_x(team, np.random.default_rng(3))
    z = _alone(team, x)["z_rows"]
    state = group.evaluate(x)
    modes = group.initial_modes(0.0, state)
    tau = group.inputs(state, modes, z, 0.0)
    assert set(team.agents[0].controller.neighbours) == {"a1", "a4"}
    moved = z.copy()
    moved[2] += 5.0  # a2: a neighbour of a1 (and a3), not of a0 or a4
    moved[5:] = 1e9  # rows of agents in no team
    changed = group.inputs(group.evaluate(x), modes, moved, 0.0)
    np.testing.assert_array_equal(changed[0], tau[0])  # a0
    np.testing.assert_array_equal(changed[3], tau[3])  # a4
    assert not np.allclose(changed[1], tau[1])
    moved = z.copy()
    moved[1] += 0.5  # a1: a neighbour of a0
    assert not np.allclose(group.inputs(state, modes, moved, 0.0)[0], tau[0])


def _reacting_pvtols() -> dict:
    """Three PVTOLs crossing, each reacting to the others' sensed repulsion (sampled mode)."""
    urdf = str(ROOT / "urdf" / "pvtol" / "pvtol.urdf")
    geometry = {"geometry": {"urdf": urdf, "joints": ["x_joint", "z_joint", "pitch_joint"]}}
    starts = [[-1.2, 0.0, 0.0], [1.2, 0.05, 0.0], [0.0, 1.0, 0.1]]
    goals = [[1.2, 0.05], [-1.2, 0.0], [0.0, -0.8]]
    return {
        "name": "reacting_pvtols",
        "duration": 1.5,
        "control_rate": 100,
        "avoidance": {
            "gain": 0.05,
            "influence_distance": 0.6,
            "safety_margin": 0.02,
            "agents": {name: geometry for name in ("a", "b", "c")},
        },
        "agents": [
            {
                **_pvtol(name, i, goal={"z": goal}, K_z=1.0 + 0.2 * i),
                "initial": {"q": start},
            }
            for i, (name, start, goal) in enumerate(zip("abc", starts, goals, strict=True))
        ],
    }


def test_reacting_pvtols_run_in_a_family_group_as_alone():
    """The sensed repulsion enters the stacked law through the avoidance arrays (RepulsionRows)."""
    runs = {}
    for batch in ("never", "always"):
        scenario = scenario_from_dict(_reacting_pvtols())
        team = _Team(scenario.agents, scenario.options, scenario.avoidance, scenario.graph)
        kinds = {type(g).__name__ for g in team.build_groups(batch)}
        assert kinds == ({"FamilyGroup"} if batch == "always" else {"PerAgentGroup"})
        runs[batch] = simulate(
            scenario.agents,
            dataclasses.replace(scenario.options, batch=batch),
            avoidance=scenario.avoidance,
        )
    reference, batched = runs["never"], runs["always"]
    assert reference.failure is None and batched.failure is None
    assert np.nanmin(reference.avoidance.min_distance) < 0.6  # the fields acted
    worst = 0.0
    for name, log in reference.agents.items():
        for key in ("q", "nu", "tau", "H_d", "V_d", "matching_residual"):
            difference = np.max(np.abs(getattr(batched.agents[name], key) - getattr(log, key)))
            worst = max(worst, float(difference))
            assert difference <= 1e-9, (name, key, difference)
    # The repulsion is not matched: the logged residual shows it, in both runs alike.
    assert np.nanmax(reference.agents["a"].matching_residual) > 1e-6
    np.testing.assert_allclose(
        batched.avoidance.min_distance, reference.avoidance.min_distance, rtol=0, atol=1e-9
    )
    WORST["run reacting"] = worst


@pytest.mark.parametrize("make", [_pvtol_team, _cart_team])
def test_batched_run_equals_the_per_agent_run(make, monkeypatch):
    """The whole sampled run: batch = never (each agent alone) against batch = always."""
    scenario = scenario_from_dict(make())
    options = dataclasses.replace(scenario.options, substeps=2)
    reference = simulate(
        scenario.agents, dataclasses.replace(options, batch="never"), graph=scenario.graph
    )
    original = _Team.build_groups
    seen: list[tuple[str, bool]] = []

    def spied(self: _Team, batch: str = "auto") -> list[AgentGroup]:
        groups = original(self, batch)  # the simulator's own grouping
        seen.extend((type(g).__name__, all(_underactuated(a) for a in g.agents)) for g in groups)
        return groups

    monkeypatch.setattr(_Team, "build_groups", spied)
    batched = simulate(
        scenario.agents, dataclasses.replace(options, batch="always"), graph=scenario.graph
    )
    assert ("FamilyGroup", True) in seen
    assert all(kind == "FamilyGroup" for kind, underactuated in seen if underactuated)
    assert reference.failure is None and batched.failure is None
    moved = max(np.max(np.abs(log.q[-1] - log.q[0])) for log in reference.agents.values())
    assert moved > 1e-2
    worst = 0.0
    for name, log in reference.agents.items():
        other = batched.agents[name]
        for key in ("q", "nu", "p_t", "p", "tau", "H_d", "V_d"):
            difference = np.max(np.abs(getattr(other, key) - getattr(log, key)))
            worst = max(worst, float(difference))
            assert difference <= 1e-9, (name, key, difference)
        np.testing.assert_array_equal(other.branch, log.branch)
        np.testing.assert_allclose(other.matching_residual, log.matching_residual, atol=1e-9)
        if log.z is not None:
            np.testing.assert_allclose(other.z, log.z, rtol=0, atol=1e-9)
    np.testing.assert_allclose(batched.team.coupling, reference.team.coupling, rtol=1e-9)
    WORST[f"run {make.__name__}"] = worst
