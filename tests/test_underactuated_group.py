"""UnderactuatedGroup: batched PVTOLs and cart–pendulums against the per-agent path, to round-off.

The per-agent path (:class:`PerAgentGroup`: each model's reduce/dynamics,
each controller's compute_input/compute_energy/compute_matching_residuals)
is the reference: the group must give the same numbers at random states, the
same closed loop over a run, and read only its members' neighbours' z.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from scipy.linalg import null_space

from nhpbc.controllers.pvtol_controller import PvtolController
from nhpbc.io import load_scenario, scenario_from_dict
from nhpbc.models.cart_pendulum import CartPendulumModel
from nhpbc.models.pvtol import PvtolModel, PvtolParameters
from nhpbc.potentials.repulsive_potential import RepulsionPotential
from nhpbc.simulation import simulate
from nhpbc.simulation.groups import AgentGroup, PerAgentGroup
from nhpbc.simulation.simulator import _Team
from nhpbc.simulation.underactuated_group import UnderactuatedGroup
from nhpbc.team.cooperative import CooperativeController, CoordinateVariable

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / "scenarios"

#: Relative tolerance of every comparison with the per-agent path.
TOL = 1e-12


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
    """A ring of 5 PVTOLs (a leader, K_d, varied gains), 2 lone PVTOLs and 2 lone carts."""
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
    """Three cart–pendulums and a point-mass leader in a line (Valk & Keviczky 2018), one alone."""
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


@pytest.fixture(scope="module")
def pvtol_team():
    return scenario_from_dict(_pvtol_team())


@pytest.fixture(scope="module")
def cart_team():
    return scenario_from_dict(_cart_team())


def _offsets(agents: list[Any]) -> list[int]:
    return [int(o) for o in np.cumsum([0] + [2 * a.model.n for a in agents])[:-1]]


def _group(agents: list[Any], rows: list[int], dim: int | None = None) -> UnderactuatedGroup:
    offsets = _offsets(agents)
    index = {a.name: i for i, a in enumerate(agents)}
    return UnderactuatedGroup(
        [agents[i] for i in rows], rows, [offsets[i] for i in rows], index, dim
    )


def _random_x(agents: list[Any], rng: np.random.Generator) -> np.ndarray:
    """Random (q, p) of every agent, inside the designs' domains."""
    parts = []
    for agent in agents:
        if isinstance(agent.model, PvtolModel):
            q = np.r_[rng.normal(0.0, 2.0, 2), rng.uniform(-1.4, 1.4)]
        elif isinstance(agent.model, CartPendulumModel):
            q = np.r_[rng.uniform(-1.2, 1.2), rng.normal(0.0, 2.0)]
        else:
            q = rng.normal(0.0, 1.0, agent.model.n)
        parts += [q, rng.normal(0.0, 1.0, agent.model.n - agent.model.k)]
    return np.concatenate(parts)


def _per_agent(agents: list[Any], x: np.ndarray) -> dict[str, Any]:
    """Every agent's PerAgentGroup, its state and the team's z from the per-agent controllers."""
    offsets = _offsets(agents)
    index = {a.name: i for i, a in enumerate(agents)}
    singles = [PerAgentGroup(a, i, offsets[i], index) for i, a in enumerate(agents)]
    states = [g.evaluate(x) for g in singles]
    dims = [a.controller.variable.dim for a in agents if getattr(a.controller, "cooperative", 0)]
    z = np.full((len(agents), max(dims, default=0)), np.nan)
    for i, (agent, state) in enumerate(zip(agents, states, strict=True)):
        if getattr(agent.controller, "cooperative", False):
            z[i] = agent.controller.compute_cooperative_variable(state.q)
    return {"groups": singles, "states": states, "z": z}


def _close(actual: Any, expected: Any, tol: float = TOL, scale: float | None = None) -> None:
    actual, expected = np.asarray(actual, dtype=float), np.asarray(expected, dtype=float)
    assert actual.shape == expected.shape
    if scale is None:
        scale = max(1.0, float(np.max(np.abs(expected), initial=0.0)))
    assert float(np.max(np.abs(actual - expected), initial=0.0)) <= tol * scale


def _matching_pieces(agent: Any, state: Any) -> tuple[np.ndarray, np.ndarray]:
    """The per-agent kinetic and potential matching vectors before F^⊥ (ida_pbc.py's formulas)."""
    law = agent.controller.law if hasattr(agent.controller, "law") else agent.controller
    M_d, w, kinetic_d = law.desired_kinetic(state)
    kinetic = state.S.T @ (2.0 * (state.dH_dq - state.dV_dq))
    kinetic = kinetic - law._shaped(state, M_d, state.S.T @ (2.0 * kinetic_d))
    kinetic = kinetic - 2.0 * state.Y @ state.nu + 2.0 * law.interconnection_for(state) @ w
    gradient = law.desired_potential_gradient(state.q, None)
    potential = state.S.T @ state.dV_dq - law._shaped(state, M_d, state.S.T @ gradient)
    return kinetic, potential


def _compare(agents: list[Any], rows: list[int], seeds: range) -> None:
    group = _group(agents, rows)
    for seed in seeds:
        x = _random_x(agents, np.random.default_rng(seed))
        reference = _per_agent(agents, x)
        singles = [reference["groups"][i] for i in rows]
        states = [reference["states"][i] for i in rows]
        z_team = reference["z"]
        state = group.evaluate(x)
        modes = group.initial_modes(0.0, state)
        assert modes == [g.initial_modes(0.0, s)[0] for g, s in zip(singles, states, strict=True)]
        _close(group.positions(state), np.array([s.q for s in states]))
        qdot, nu = group.velocities(state)
        _close(qdot, np.array([s.qdot for s in states]))
        _close(nu, np.array([s.nu for s in states]))
        _close(group.reduced_momenta(state), np.array([s.p_t for s in states]))
        _close(group.momenta(state), np.array([s.p for s in states]))
        z = group.cooperative_variables(state)
        if group.cooperative:
            assert z is not None
            expected_z = z_team[rows]
            np.testing.assert_array_equal(np.isnan(z), np.isnan(expected_z))
            _close(np.nan_to_num(z), np.nan_to_num(expected_z))
        else:
            assert z is None
        tau = np.array(
            [g.inputs(s, [None], z_team, 0.0)[0] for g, s in zip(singles, states, strict=True)]
        )
        _close(group.inputs(state, modes, z_team, 0.0), tau)
        # The plant under the per-agent τ, against the model's own right-hand side.
        qdot, p_dot = group.dynamics(state, tau)
        for j, (single, s) in enumerate(zip(singles, states, strict=True)):
            q_ref, p_ref = single.dynamics(s, tau[j : j + 1])
            _close(qdot[j], q_ref[0])
            _close(p_dot[j], p_ref[0])
        H_d, V_d = group.energies(state, modes)
        energies = [g.energies(s, [None]) for g, s in zip(singles, states, strict=True)]
        _close(H_d, np.array([e[0][0] for e in energies]))
        _close(V_d, np.array([e[1][0] for e in energies]))
        np.testing.assert_array_equal(
            group.branch_codes(modes), [g.branch_codes([None])[0] for g in singles]
        )
        np.testing.assert_array_equal(
            group.residuals(state),
            [g.residuals(s)[0] for g, s in zip(singles, states, strict=True)],
        )
        # Matching: the vectors before F^⊥, F^⊥ itself (up to sign), and the logged number.
        kinetic, potential, annihilator = group.matching_terms(state)
        scales = []
        for j, (i, s) in enumerate(zip(rows, states, strict=True)):
            k_ref, v_ref = _matching_pieces(agents[i], s)
            _close(kinetic[j], k_ref)
            _close(potential[j], v_ref)
            basis = null_space(s.F_t.T).T[0]
            _close(annihilator[j] * np.sign(annihilator[j] @ basis), basis)
            scales.append(max(1.0, float(np.max(np.abs(np.r_[k_ref, v_ref])))))
        expected = [g.matching(s, [None])[0] for g, s in zip(singles, states, strict=True)]
        matching = group.matching(state, modes)
        for j, value in enumerate(expected):
            _close(matching[j], value, scale=scales[j])
        # Scatter: the team derivative's slices of the members.
        dx = np.full(x.size, np.nan)
        group.write(dx, qdot, p_dot)
        for j, single in enumerate(singles):
            reference_dx = np.full(x.size, np.nan)
            single.write(reference_dx, qdot[j : j + 1], p_dot[j : j + 1])
            where = ~np.isnan(reference_dx)
            np.testing.assert_array_equal(dx[where], reference_dx[where])


def test_pvtol_team_and_loners_match_the_per_agent_path(pvtol_team):
    """Ring members (a leader, K_d, a goal, K_v, varied g, ε, k's) and PVTOLs in no team."""
    agents = pvtol_team.agents
    assert all(UnderactuatedGroup.accepts(a) for a in agents)
    _compare(agents, list(range(7)), range(6))


def test_cart_pendulums_match_the_per_agent_path(pvtol_team, cart_team):
    """A team next to a point mass (its z read from the team rows), and groups of loners."""
    agents = cart_team.agents
    assert [UnderactuatedGroup.accepts(a) for a in agents] == [True, True, True, False, True]
    _compare(agents, [0, 1, 2, 4], range(6))
    _compare(agents, [4, 1], range(3))
    _compare(pvtol_team.agents, [7, 8], range(4))
    assert not _group(pvtol_team.agents, [7, 8]).cooperative


def test_subgroups_match_the_per_agent_path(pvtol_team):
    """Only team members, out of team order; only loners."""
    agents = pvtol_team.agents
    _compare(agents, [3, 0, 4], range(3))
    _compare(agents, [6, 5], range(3))
    group = _group(agents, [6, 5])
    assert not group.cooperative and group.network is None


def test_matching_residuals_that_do_not_vanish(pvtol_team):
    """A plant whose g, ε differ from its design's: the residuals are O(1) and still agree."""
    data = _pvtol_team()
    scenario = scenario_from_dict(data)
    agents = scenario.agents
    for agent in agents[:3]:
        agent.model.parameters = PvtolParameters(gravity=7.0, epsilon=0.15)
    for agent in agents[7:]:
        agent.model.a = 2.0 * agent.model.a
        agent.model.b = 1.3 * agent.model.b
    group = _group(agents, [0, 1, 2, 3])
    carts = _group(agents, [7, 8])
    for seed in range(3):
        x = _random_x(agents, np.random.default_rng(seed))
        reference = _per_agent(agents, x)
        for g, rows in ((group, [0, 1, 2, 3]), (carts, [7, 8])):
            state = g.evaluate(x)
            expected = [
                reference["groups"][i].matching(reference["states"][i], [None])[0] for i in rows
            ]
            assert min(expected[:2]) > 1e-2
            _close(g.matching(state, [None] * len(rows)), expected)
        _compare(agents, [0, 1, 2, 3], range(seed, seed + 1))
        _compare(agents, [7, 8], range(seed, seed + 1))


def test_states_are_independent(pvtol_team):
    """A state evaluated before another still gives its own numbers (per-state caches)."""
    agents = pvtol_team.agents
    rows = list(range(7))
    group = _group(agents, rows)
    x1 = _random_x(agents, np.random.default_rng(10))
    x2 = _random_x(agents, np.random.default_rng(11))
    first, second = group.evaluate(x1), group.evaluate(x2)
    for state, x in ((second, x2), (first, x1)):
        reference = _per_agent(agents, x)
        tau = [
            reference["groups"][i].inputs(reference["states"][i], [None], reference["z"], 0.0)[0]
            for i in rows
        ]
        _close(group.inputs(state, [None] * 7, reference["z"], 0.0), np.array(tau))


def test_locality_non_neighbour_z_changes_nothing(pvtol_team):
    """A member's τ reads its neighbours' z rows only."""
    agents = pvtol_team.agents
    group = _group(agents, list(range(7)))
    x = _random_x(agents, np.random.default_rng(3))
    z = _per_agent(agents, x)["z"]
    state = group.evaluate(x)
    modes = group.initial_modes(0.0, state)
    tau = group.inputs(state, modes, z, 0.0)
    assert set(agents[0].controller.neighbours) == {"a1", "a4"}
    moved = z.copy()
    moved[2] += 5.0  # a2: not a neighbour of a0
    moved[5:] = 1e9  # rows of agents in no team
    changed = group.inputs(group.evaluate(x), modes, moved, 0.0)
    np.testing.assert_array_equal(changed[0], tau[0])
    np.testing.assert_array_equal(changed[4], tau[4])
    np.testing.assert_array_equal(changed[5:], tau[5:])
    assert not np.allclose(changed[1], tau[1]) and not np.allclose(changed[3], tau[3])
    moved = z.copy()
    moved[1] += 0.5  # a neighbour of a0
    assert not np.allclose(group.inputs(state, modes, moved, 0.0)[0], tau[0])


def test_the_scenario_files_are_accepted():
    """The built-in PVTOL and cart–pendulum scenarios, alone and in teams."""
    expected = {
        "pvtol_hover.yaml": {"pvtol"},
        "cart_pendulum_upright.yaml": {"pendulum"},
        "valk2018_pendulums.yaml": {"D", "E"},
        "pvtol_arms_docking.yaml": {"pvtol"},
    }
    for name, accepted in expected.items():
        scenario = load_scenario(SCENARIOS / name)
        assert {a.name for a in scenario.agents if UnderactuatedGroup.accepts(a)} == accepted


def test_accepts_refuses_what_it_cannot_batch():
    """Repulsion, another z, a subclass, a replaced design method, a foreign model."""
    scenario = scenario_from_dict(_pvtol_team())
    agents = scenario.agents
    assert all(UnderactuatedGroup.accepts(a) for a in agents)
    agents[0].controller.attach_repulsion(RepulsionPotential(3))
    agents[5].controller.attach_repulsion(RepulsionPotential(3))
    assert not UnderactuatedGroup.accepts(agents[0]) and not UnderactuatedGroup.accepts(agents[5])
    # Another cooperative variable than the design's.
    team = agents[1].controller
    other = CooperativeController(team.law, CoordinateVariable(3, [0, 1]), team.coupling)
    assert not UnderactuatedGroup.accepts(dataclasses.replace(agents[1], controller=other))
    # A subclass of the law (it may change anything).

    class Tuned(PvtolController):
        pass

    law = agents[6].controller
    tuned = Tuned(agents[6].model, [0.0, 0.0], 1.0, 2.0)
    assert UnderactuatedGroup.accepts(
        dataclasses.replace(agents[6], controller=PvtolController(agents[6].model, [0, 0], 1, 2))
    )
    assert not UnderactuatedGroup.accepts(dataclasses.replace(agents[6], controller=tuned))
    # A design method replaced on the instance.
    law.design.interconnection = lambda state: np.zeros((3, 3))
    assert not UnderactuatedGroup.accepts(agents[6])
    # The law of another model instance than the agent's.
    assert not UnderactuatedGroup.accepts(dataclasses.replace(agents[2], model=PvtolModel()))
    # Other models.
    cart = scenario_from_dict(_cart_team()).agents
    assert not UnderactuatedGroup.accepts(cart[3])
    with pytest.raises(ValueError, match="not an agent"):
        _group(agents, [1, 6])


def test_one_model_class_and_one_l_per_group(pvtol_team, cart_team):
    """PVTOLs and carts cannot share arrays; the team's ℓ must be the design's."""
    with pytest.raises(ValueError, match="one model class"):
        _group(pvtol_team.agents, [5, 7])
    with pytest.raises(ValueError, match="ℓ"):
        _group(pvtol_team.agents, [0, 1], dim=3)
    with pytest.raises(ValueError, match="index"):
        UnderactuatedGroup([pvtol_team.agents[0]], [0], [0])
    _group(cart_team.agents, [0, 1], dim=1)


def test_avoidance_members_must_not_react(pvtol_team):
    """Members may be obstacles to others, but a reacting member is refused."""

    class Avoidance:
        repulsions: list[Any] = [None] * 9

    group = _group(pvtol_team.agents, [1, 2])
    group.attach_avoidance(Avoidance())
    Avoidance.repulsions = [None, None, RepulsionPotential(3)] + [None] * 6
    with pytest.raises(ValueError, match="a2"):
        group.attach_avoidance(Avoidance())


@pytest.mark.parametrize("make", [_pvtol_team, _cart_team])
def test_batched_run_equals_the_per_agent_run(make, monkeypatch):
    """The whole sampled run: per-agent (batch = never, the reference) against the groups."""
    scenario = scenario_from_dict(make())
    options = dataclasses.replace(scenario.options, substeps=2)
    reference = simulate(
        scenario.agents, dataclasses.replace(options, batch="never"), graph=scenario.graph
    )
    original = _Team.build_groups
    seen: list[str] = []

    def spied(self: _Team, batch: str = "auto") -> list[AgentGroup]:
        groups = original(self, batch)  # the simulator's own grouping
        seen.extend(type(g).__name__ for g in groups)
        return groups

    monkeypatch.setattr(_Team, "build_groups", spied)
    batched = simulate(
        scenario.agents, dataclasses.replace(options, batch="always"), graph=scenario.graph
    )
    assert "UnderactuatedGroup" in seen
    assert reference.failure is None and batched.failure is None
    moved = max(np.max(np.abs(log.q[-1] - log.q[0])) for log in reference.agents.values())
    assert moved > 1e-2
    for name, log in reference.agents.items():
        other = batched.agents[name]
        for key in ("q", "nu", "p_t", "p", "tau", "H_d", "V_d"):
            np.testing.assert_allclose(
                getattr(other, key), getattr(log, key), rtol=0, atol=1e-9, err_msg=key
            )
        np.testing.assert_array_equal(other.branch, log.branch)
        np.testing.assert_allclose(other.matching_residual, log.matching_residual, atol=1e-9)
        if log.z is not None:
            np.testing.assert_allclose(other.z, log.z, rtol=0, atol=1e-9)
    np.testing.assert_allclose(batched.team.coupling, reference.team.coupling, rtol=1e-9)
