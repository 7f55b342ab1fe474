"""Meta-test: what every model, law and potential family must satisfy (STYLE: "a meta-test that
walks every registered family").

The families are the concrete subclasses of ConstrainedModel, Controller and Potential that
nhpbc defines; each must appear in a shipped scenario (that is where its example comes from),
and for each example this file checks, at seeded random states, without code per family:

- batch of one against batch of N: the family's methods evaluated over a leading axis [N, ...]
  equal the same methods called for each state alone (reduce, τ, H_d, V_d, guards; 1e-12);
- derivatives against finite differences: ∂H̃/∂q of every model, ∂V/∂q of every potential a
  law holds;
- structure: Y skew, power balance dH̃/dt = ỹᵀτ of the open-loop plant;
- locality of team laws: a member's τ does not change when a non-neighbour's z does.

A new family is checked here as soon as a scenario uses it; a family no scenario uses fails
`test_every_family_has_an_example`.
"""

from __future__ import annotations

import inspect
from pathlib import Path

import numpy as np
import pytest

import nhpbc
from nhpbc.batching import batchable, signature, stack
from nhpbc.collision.avoidance import Avoidance
from nhpbc.controllers.controller import Controller
from nhpbc.io import load_scenario
from nhpbc.models.model import ConstrainedModel
from nhpbc.potentials.potential import Potential
from nhpbc.simulation.groups import FamilyGroup, PerAgentGroup
from nhpbc.simulation.team import Team

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = sorted((ROOT / "scenarios").glob("*.yaml"))
#: Scenarios too large to load for examples (their agents' families appear elsewhere).
SKIP = {"swarm_100_ddr.yaml"}
N = 5


def _subclasses(base: type) -> set[type]:
    found: set[type] = set()
    stack_ = [base]
    while stack_:
        for sub in stack_.pop().__subclasses__():
            if sub.__module__.startswith("nhpbc.") and sub not in found:
                found.add(sub)
                stack_.append(sub)
    return {c for c in found if not inspect.isabstract(c) and not c.__name__.startswith("_")}


def _potentials(obj, seen=None) -> list[Potential]:
    """Every potential reachable from ``obj``'s attributes."""
    seen = set() if seen is None else seen
    if id(obj) in seen or isinstance(obj, (np.ndarray, str, float, int, type(None))):
        return []
    seen.add(id(obj))
    found = [obj] if isinstance(obj, Potential) else []
    items = obj if isinstance(obj, (list, tuple)) else getattr(obj, "__dict__", {}).values()
    for item in items:
        # The avoidance layer is the team's (its reciprocal reference holds the
        # goal potentials of all shaped robots stacked), not part of one law.
        if isinstance(item, (ConstrainedModel, Avoidance)):
            continue
        found.extend(_potentials(item, seen))
    return found


@pytest.fixture(scope="module")
def examples():
    """(scenario, agent) pairs, one per (model class, law class)."""
    out = {}
    for path in SCENARIOS:
        if path.name in SKIP:
            continue
        scenario = load_scenario(path)
        for agent in scenario.agents:
            key = (type(agent.model), type(agent.controller))
            out.setdefault(key, (scenario, agent))
    return out


#: Families without a shipped example, and why (each is exercised by its own tests).
WITHOUT_EXAMPLE = {
    "PointMassModel": "built by the team leader's spec; shipped as valk2018's F through it",
    "UnderactuatedController": "the base of the PVTOL and cart-pendulum laws, not a YAML type",
    "RepulsionPotential": "set by the avoidance layer (tests/test_avoidance.py)",
    "RepulsionRows": "the batched RepulsionPotential (tests/test_batch.py)",
    "ZeroPotential": "a body without a potential of its own",
    "FramePositionPotential": "task-space arm goals (tests/test_pinocchio_model.py)",
}


def test_every_family_has_an_example(examples):
    models = {m for m, _ in examples}
    laws = {c for _, c in examples}
    for _, agent in examples.values():
        law = getattr(agent.controller, "law", None)
        if law is not None:
            laws.add(type(law))
    potentials = {type(p) for _, a in examples.values() for p in _potentials(a.controller)}
    missing = {
        c.__name__
        for c in (_subclasses(ConstrainedModel) - models)
        | (_subclasses(Controller) - laws)
        | (_subclasses(Potential) - potentials)
    }
    assert missing <= set(WITHOUT_EXAMPLE), sorted(missing - set(WITHOUT_EXAMPLE))


def _random_state(agent, rng):
    model = agent.model
    q = np.array(agent.q0, dtype=float) + rng.normal(0.0, 0.3, model.n)
    nu = rng.normal(0.0, 0.5, model.n - model.k)
    return q, model.reduced_momentum(q, nu)


def _ids(examples_dict):
    return [f"{m.__name__}-{c.__name__}" for m, c in examples_dict]


def _all_examples():
    out = {}
    for path in SCENARIOS:
        if path.name in SKIP:
            continue
        scenario = load_scenario(path)
        for agent in scenario.agents:
            out.setdefault((type(agent.model), type(agent.controller)), (path.name, agent.name))
    return out


EXAMPLES = _all_examples()


def _load(key):
    name, agent_name = EXAMPLES[key]
    scenario = load_scenario(ROOT / "scenarios" / name)
    agent = next(a for a in scenario.agents if a.name == agent_name)
    return scenario, agent


@pytest.mark.parametrize("key", list(EXAMPLES), ids=_ids(EXAMPLES))
def test_model_derivatives_and_structure(key):
    scenario, agent = _load(key)
    model = agent.model
    rng = np.random.default_rng(0)
    for _ in range(4):
        q, p_t = _random_state(agent, rng)
        state = model.reduce(q, p_t)
        np.testing.assert_allclose(state.Y, -state.Y.T, atol=1e-12)
        h = 1e-6
        numeric = np.array(
            [
                (model.hamiltonian(q + h * e, p_t) - model.hamiltonian(q - h * e, p_t)) / (2 * h)
                for e in np.eye(model.n)
            ]
        )
        scale = 1.0 + np.max(np.abs(numeric))
        assert np.max(np.abs(state.dH_dq - numeric)) < 1e-6 * scale
        # Power balance of the open-loop plant: dH̃/dt = ỹᵀ τ.
        tau = rng.normal(0.0, 1.0, model.m)
        qdot, p_t_dot = model.dynamics(state, tau)
        rate = state.dH_dq @ qdot + state.nu @ p_t_dot
        assert abs(rate - model.output(state) @ tau) < 1e-9 * (1.0 + abs(rate))


@pytest.mark.parametrize("key", list(EXAMPLES), ids=_ids(EXAMPLES))
def test_potential_gradients_match_finite_differences(key):
    scenario, agent = _load(key)
    rng = np.random.default_rng(1)
    potentials = [
        p
        for p in _potentials(agent.controller)
        if type(p).__name__ not in {"RepulsionPotential", "_SteeringView", "RepulsionRows"}
        and "Repulsion" not in repr(p.__dict__.keys())
    ]
    for potential in potentials:
        for _ in range(3):
            q, _ = _random_state(agent, rng)
            try:
                gradient = potential.compute_gradient(q)
            except (TypeError, AssertionError):
                continue  # a potential set per evaluation (the team's network view)
            h = 1e-6
            numeric = np.array(
                [
                    (potential.compute_value(q + h * e) - potential.compute_value(q - h * e))
                    / (2 * h)
                    for e in np.eye(q.size)
                ]
            )
            scale = 1.0 + np.max(np.abs(numeric))
            assert np.max(np.abs(gradient - numeric)) < 1e-5 * scale, type(potential).__name__


@pytest.mark.parametrize("key", list(EXAMPLES), ids=_ids(EXAMPLES))
def test_batch_of_n_equals_each_member_alone(key):
    """The family's methods over [N, ...] against one state at a time (batchable families)."""
    scenario, agent = _load(key)
    assert batchable(agent.model) and batchable(agent.controller), (
        f"{key[1].__name__} must be written over a batch axis (docs/extending.md)"
    )
    team = Team(scenario.agents, scenario.options, None, scenario.graph)
    i = team.index[agent.name]
    copies = [agent] * N
    group = FamilyGroup(copies, [i] * N, [0] * N, team.index, team.dim)
    rng = np.random.default_rng(2)
    states = [_random_state(agent, rng) for _ in range(N)]
    q = np.array([s[0] for s in states])
    p_t = np.array([s[1] for s in states])
    batch = group.model.reduce(q, p_t)
    singles = [agent.model.reduce(qq, pp) for qq, pp in states]
    for field in batch._fields:
        expected = np.array([getattr(s, field) for s in singles])
        got = np.broadcast_to(getattr(batch, field), expected.shape)
        np.testing.assert_allclose(got, expected, rtol=0, atol=1e-12, err_msg=field)
    modes = group.initial_modes(0.0, batch)
    z = None
    if group.cooperative:
        z = np.zeros((len(team.agents), team.dim))
        for j, other in enumerate(team.agents):
            z[j] = other.controller.compute_cooperative_variable(other.q0)
    tau = group.inputs(batch, modes, z, 0.0)
    H_d, V_d = group.energies(batch, modes)
    guards = group.guards(0.0, batch, modes, z)
    for j, single in enumerate(singles):
        mode = agent.controller.initial_mode(0.0, single)
        if group.cooperative:
            u = group.network.compute(z[[i]], z)[0]
            own = agent.controller.compute_team_input(single, mode, u)
            energy = agent.controller.compute_team_energy(single, mode, u)
            own_guards = agent.controller.compute_team_guards(0.0, single, mode, u)
        else:
            own = agent.controller.compute_input(single, mode)
            energy = agent.controller.compute_energy(single, mode)
            own_guards = agent.controller.compute_guards(0.0, single, mode)
        scale = 1.0 + np.max(np.abs(own))
        np.testing.assert_allclose(tau[j], own, rtol=0, atol=1e-12 * scale)
        assert H_d[j] == pytest.approx(float(energy[0]), rel=1e-12, abs=1e-12)
        assert V_d[j] == pytest.approx(float(energy[1]), rel=1e-12, abs=1e-12)
        np.testing.assert_allclose(guards[j], np.reshape(own_guards, -1), atol=1e-12)


@pytest.mark.parametrize(
    "key", [k for k in EXAMPLES if getattr(k[1], "cooperative", False)], ids=lambda k: k[1].__name__
)
def test_team_laws_read_only_their_neighbours(key):
    scenario, agent = _load(key)
    team = Team(scenario.agents, scenario.options, None, scenario.graph)
    groups = team.build_groups("never")
    x = team.initial_state()
    states = [g.evaluate(x) for g in groups]
    modes = [g.initial_modes(0.0, s) for g, s in zip(groups, states, strict=True)]
    z = team.cooperative_array(groups, states)
    i = team.index[agent.name]
    group = next(g for g in groups if int(g.members[0]) == i)
    assert isinstance(group, PerAgentGroup)
    tau = group.inputs(states[groups.index(group)], modes[groups.index(group)], z, 0.0)
    neighbours = {team.index[name] for name in agent.controller.neighbours}
    others = [j for j in sorted(team.cooperative) if j != i and j not in neighbours]
    moved = z.copy()
    for j in others:
        moved[j] += 5.0
    assert np.array_equal(
        group.inputs(states[groups.index(group)], modes[groups.index(group)], moved, 0.0), tau
    )
    if neighbours:
        moved = z.copy()
        moved[sorted(neighbours)[0]] += 5.0
        assert not np.array_equal(
            group.inputs(states[groups.index(group)], modes[groups.index(group)], moved, 0.0), tau
        )


def test_signature_groups_equal_structure_and_stack_refuses_other_structure():
    scenario = load_scenario(ROOT / "scenarios" / "ddr_formation.yaml")
    followers = scenario.agents[1:]
    assert len({signature((a.model, a.controller)) for a in followers}) == 1
    stacked = stack([a.controller for a in followers])
    assert type(stacked) is type(followers[0].controller)
    single = load_scenario(ROOT / "scenarios" / "full_state.yaml").agents[0].controller
    free = load_scenario(ROOT / "scenarios" / "paper_single_robot.yaml").agents[0].controller
    assert signature(single) != signature(free)  # one has an orientation goal
    with pytest.raises(nhpbc.batching.Unstackable):
        stack([single, free])


@pytest.mark.parametrize("key", list(EXAMPLES), ids=_ids(EXAMPLES))
def test_task_point_over_samples_equals_each_sample_alone(key):
    """compute_task_point takes a batch axis: what trajectory.npz's <agent>/position is built on."""
    _, agent = _load(key)
    rng = np.random.default_rng(7)
    q = np.array([_random_state(agent, rng)[0] for _ in range(N)])
    alone = [agent.controller.compute_task_point(row) for row in q]
    together = agent.controller.compute_task_point(q)
    if alone[0] is None:
        assert together is None
        return
    assert np.asarray(together).shape == (N, 3)
    np.testing.assert_allclose(together, np.array(alone), rtol=0, atol=1e-13)
