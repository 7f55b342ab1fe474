"""The agents of one run: packing, groups, sensing, and one Runge–Kutta step.

A team's state vector packs every agent's ``(q_i, p̃_i)``. The agents are
split into groups (:mod:`nhpbc.simulation.groups`): agents of one batchable
family (:mod:`nhpbc.batching`) with one signature form a
:class:`~nhpbc.simulation.groups.FamilyGroup`, stepped with the family's
own methods over a batch axis; the rest are evaluated one by one. Both
continuous and sampled runs evaluate the closed loop through these groups.
"""

from __future__ import annotations

from collections.abc import Collection, Mapping, Sequence
from typing import Any

import numpy as np
import numpy.typing as npt

from ..batching import Unstackable
from ..exceptions import ConfigurationError
from .groups import AgentGroup, FamilyGroup, PerAgentGroup
from .options import BATCH_THRESHOLD, Agent, SimulationOptions

Array = npt.NDArray[np.float64]


class Team:
    """The agents of a run: their states packed in one vector, their groups, their sensing."""

    def __init__(
        self,
        agents: Sequence[Agent],
        options: SimulationOptions,
        avoidance: Any = None,
        graph: Any = None,
        network: Any = None,
    ) -> None:
        self.agents = list(agents)
        self.avoidance = avoidance
        if avoidance is not None:
            avoidance.reset()  # a run starts from nothing sensed, whatever ran before
        self.graph = graph
        #: The built ``network:`` section (:class:`~nhpbc.io.network_builder.NetworkPlan`), if any.
        self.network_plan = network
        # Closest approach per pair seen at true trajectory points: (distance, t).
        self.pair_minimum: dict[tuple[int, int], tuple[float, float]] = {}
        self.max_position = options.max_position
        self.max_velocity = options.max_velocity
        self.slices: list[tuple[slice, slice]] = []
        offset = 0
        for agent in self.agents:
            n, r = agent.model.n, agent.model.n - agent.model.k
            self.slices.append((slice(offset, offset + n), slice(offset + n, offset + n + r)))
            offset += n + r
        self.size = offset
        self._sizes = [agent.model.n for agent in self.agents]
        self.evaluations = 0
        self._initial: Array | None = None
        # Agents in a team (their controllers read neighbours' z).
        self.cooperative = {
            i
            for i, agent in enumerate(self.agents)
            if getattr(agent.controller, "cooperative", False)
        }
        names = {agent.name for agent in self.agents}
        self.index = {agent.name: i for i, agent in enumerate(self.agents)}
        for i in self.cooperative:
            missing = set(self.agents[i].controller.neighbours) - names  # type: ignore[attr-defined]
            if missing:
                raise ConfigurationError(
                    "graph",
                    f"{self.agents[i].name}'s neighbours {sorted(missing)} are not in the run",
                )

    @property
    def dim(self) -> int:
        """ℓ, the size of the team's cooperative variables (0 without a team)."""
        if self.graph is not None:
            return int(self.graph.dim)
        for i in sorted(self.cooperative):
            agent = self.agents[i]
            return int(agent.controller.compute_cooperative_variable(agent.q0).size)  # type: ignore[attr-defined]
        return 0

    # -- groups -------------------------------------------------

    def build_groups(
        self, batch: str = "auto", only: Collection[int] | None = None
    ) -> list[AgentGroup]:
        """The agents in groups: batched where allowed (``batch``), else one per agent.

        Agents whose model and law are written over a batch axis
        (:mod:`nhpbc.batching`) are grouped by (model class, law class,
        signature) into :class:`~nhpbc.simulation.groups.FamilyGroup`; the
        others are evaluated one by one. Groups are ordered by their first
        member; every agent is in exactly one. ``only`` (team indices) keeps
        the groups to those agents: one process of a distributed run
        (:mod:`nhpbc.distributed`) steps its own agents, the others' rows of
        the team state are left alone.
        """
        offsets = [sq.start for sq, _ in self.slices]
        kinds: dict[tuple[Any, ...], list[int]] = {}
        if batch != "never":
            for i, agent in enumerate(self.agents):
                if only is not None and i not in only:
                    continue
                key = _family_class_key(agent, i in self.cooperative)
                if key is None:
                    continue
                kinds.setdefault(key, []).append(i)
        smallest = 1 if batch == "always" else BATCH_THRESHOLD
        grouped: dict[int, AgentGroup] = {}
        batched: set[int] = set()
        pending = list(kinds.items())
        while pending:
            key, members = pending.pop(0)
            if len(members) < smallest:
                continue
            kind = key[0]
            try:
                group = kind(
                    [self.agents[i] for i in members],
                    members,
                    [offsets[i] for i in members],
                    self.index,
                    self.dim,
                )
            except Unstackable:
                # One class, several structures: split by signature (one walk per agent).
                split: dict[Any, list[int]] = {}
                for i in members:
                    signature = _family_key(self.agents[i], i in self.cooperative)
                    if signature is not None:
                        split.setdefault(signature, []).append(i)
                pending.extend(split.items())
                continue
            if kind is FamilyGroup and not _probe(group, self):
                continue  # a law that does not evaluate over a batch: one by one
            if self.avoidance is not None:
                group.attach_avoidance(self.avoidance)
            grouped[members[0]] = group
            if len(members) > 1:
                # Read from the avoidance layer's arrays, not from per-agent writes.
                batched.update(members)
        groups: list[AgentGroup] = []
        placed: set[int] = set()
        for group in grouped.values():
            placed.update(group.members.tolist())
        for i, agent in enumerate(self.agents):
            if i in grouped:
                groups.append(grouped[i])
            elif i not in placed and (only is None or i in only):
                groups.append(PerAgentGroup(agent, i, offsets[i], self.index))
        self.batched = batched
        return groups

    def first_diverged(self, groups: list[AgentGroup], states: list[Any]) -> int | None:
        """Team index of the first agent whose state is non-finite or out of bounds."""
        worst: int | None = None
        for group, state in zip(groups, states, strict=True):
            q = group.positions(state)
            _, nu = group.velocities(state)
            bad = ~(
                np.all(np.isfinite(q), axis=1)
                & np.all(np.isfinite(nu), axis=1)
                & (np.max(np.abs(q), axis=1) <= self.max_position)
                & (np.max(np.abs(nu), axis=1, initial=0.0) <= self.max_velocity)
            )
            if np.any(bad):
                first = int(group.members[np.flatnonzero(bad)[0]])
                worst = first if worst is None else min(worst, first)
        return worst

    def cooperative_array(self, groups: list[AgentGroup], states: list[Any]) -> Array | None:
        """Every agent's z [N, ℓ] (NaN rows for agents without one); None without a team."""
        if not self.cooperative:
            return None
        z = np.full((len(self.agents), self.dim), np.nan)
        for group, state in zip(groups, states, strict=True):
            if group.cooperative:
                z[group.members] = group.cooperative_variables(state)
        return z

    def steering_array(
        self,
        groups: list[AgentGroup],
        states: list[Any],
        modes: list[Any],
        z: Array | None | Sequence[Array | None],
    ) -> Array | None:
        """Every agent's steering vector b [N, ℓ], sent with its z (zero rows: none sent).

        ``z``: the team's z, or one view of it per group. None when no group
        sends one: a team without wheeled members under the one-hop law
        (docs/theory.md §9.6) exchanges z only.
        """
        views = z if isinstance(z, list) else [z] * len(groups)
        b: Array | None = None
        for group, state, mode, view in zip(groups, states, modes, views, strict=True):
            if view is None:
                continue
            rows = group.steering(state, mode, view)
            if rows is None:
                continue
            if b is None:
                b = np.zeros((len(self.agents), self.dim))
            b[group.members] = rows
        return b

    @property
    def damper_coupling(self) -> bool:
        """Every team member runs the r-passivity law: dampers on r, no coupling potential."""
        return bool(self.cooperative) and all(
            getattr(self.agents[i].controller, "damper_coupling", False) for i in self.cooperative
        )

    @property
    def sends_steering(self) -> bool:
        """Some member sends a steering vector with its z (wheeled, one-hop law)."""
        return any(
            getattr(self.agents[i].controller, "one_hop", False)
            and hasattr(self.agents[i].controller, "compute_team_steering")
            for i in self.cooperative
        )

    def make_network(self, groups: list[AgentGroup], period: float) -> Any:
        """The simulated network of the plan, attached to the groups (None without a plan)."""
        plan = self.network_plan
        if plan is None:
            return None
        from ..network.simulated import ScatteringChannel, SimulatedNetwork

        dim = self.dim
        width = 2 * dim if self.sends_steering else dim
        scattering = np.array([c == "scattering" for c in plan.channels], dtype=bool)
        if scattering.any():
            width = max(width, dim + 1)  # a wave, then the energy it carries
        network = SimulatedNetwork(
            plan.links,
            [agent.name for agent in self.agents],
            dim,
            width,
            period,
            plan.seed,
            plan.agent_failures,
        )
        if scattering.any():
            network.attach_scattering(
                self._scattering(network, scattering, plan, ScatteringChannel)
            )
        for group in groups:
            group.attach_network(network)
        return network

    def _scattering(self, network: Any, mask: Any, plan: Any, kind: Any) -> Any:
        """The wave-variable ends of the scattering links, at rest on a rigid line at t = 0."""
        assert self.graph is not None
        dim = self.dim
        z0 = np.zeros((len(self.agents), dim))
        for i in self.cooperative:
            agent = self.agents[i]
            z0[i] = agent.controller.compute_cooperative_variable(agent.q0)  # type: ignore[attr-defined]
        edges = {edge.key: edge for edge in self.graph.edges}
        count = len(network.links)
        weight = np.zeros((count, dim, dim))
        sign = np.zeros(count)
        x0 = np.zeros((count, dim))
        reverse = np.zeros(count, dtype=np.int64)
        pairs = {(lk.edge, lk.direction): k for k, lk in enumerate(network.links)}
        for k, link in enumerate(network.links):
            edge = edges[link.edge]
            weight[k] = edge.weight
            other = "head_to_tail" if link.direction == "tail_to_head" else "tail_to_head"
            reverse[k] = pairs[(link.edge, other)]
            # Both ends start on a rigid line of the edge's offset, halfway.
            tail = 0.5 * (z0[self.index[edge.tail]] + z0[self.index[edge.head]] - edge.offset)
            if link.direction == "head_to_tail":  # the receiver is the tail
                sign[k], x0[k] = 1.0, tail
            else:
                sign[k], x0[k] = -1.0, tail + edge.offset
        damper = np.array(
            [
                getattr(self.agents[link.receiver].controller, "damper_coupling", False)
                for link in network.links
            ],
            dtype=bool,
        )
        return kind(
            network, mask, np.asarray(plan.impedance), weight, sign, reverse, x0, damper & mask
        )

    def message_values(self, z: Array, b: Array | None, width: int) -> Array:
        """Every agent's outgoing message [N, width]: z, then b when the law sends one."""
        if width == z.shape[1]:
            return z
        values = getattr(self, "_message_buffer", None)
        if values is None or values.shape != (z.shape[0], width):
            values = self._message_buffer = np.zeros((z.shape[0], width))
        values[:, : z.shape[1]] = z
        values[:, z.shape[1] : 2 * z.shape[1]] = 0.0 if b is None else b
        return values

    def sense_groups(
        self,
        groups: list[AgentGroup],
        states: list[Any],
        t: float | None,
        margin: float,
        remote: Mapping[int, tuple[Array, Array]] | None = None,
    ) -> None:
        """Sense distances at the groups' states (with ``t``: a point of the trajectory).

        ``margin`` senses that much beyond the fields' reach (for the logs; the
        repulsion is the same). ``remote`` gives (q, q̇) of agents that no
        group here steps, by team index (a distributed run: the poses its
        neighbours sent).
        """
        if self.avoidance is None:
            return
        from ..collision.avoidance import AgentRows

        sizes = self._sizes
        width = max(sizes)
        q_rows = np.zeros((len(self.agents), width))
        qdot_rows = np.zeros((len(self.agents), width))
        for group, state in zip(groups, states, strict=True):  # one block per group
            qdot, _ = group.velocities(state)
            q_rows[group.members, : group.n] = group.positions(state)
            qdot_rows[group.members, : group.n] = qdot
        for i, (q, qdot) in (remote or {}).items():
            q_rows[i, : sizes[i]] = q
            qdot_rows[i, : sizes[i]] = qdot
        self.avoidance.update(
            AgentRows(q_rows, sizes),
            AgentRows(qdot_rows, sizes),
            margin,
            skip=self.batched,
            advance=t is not None,  # a sample: the circulation's tanks are charged
        )
        if t is None:
            return  # a Runge-Kutta stage or a solver's trial point, not the trajectory
        for c in self.avoidance.contacts:
            best = self.pair_minimum.get((c.a, c.b))
            if best is None or c.distance < best[0]:
                self.pair_minimum[(c.a, c.b)] = (c.distance, t)

    def inputs(
        self, groups: list[AgentGroup], states: list[Any], modes: list[Any], t: float
    ) -> list[Array]:
        """τ as applied, of every group at its state: team members read their neighbours' z only.

        The law's τ is clipped to the actuators' limits (:meth:`AgentGroup.saturate`).

        With avoidance the distances are sensed first (not a point of the
        trajectory: no closest approach is kept).
        """
        z = self.cooperative_array(groups, states)
        if self.avoidance is not None:
            self.sense_groups(groups, states, None, 0.0)
        b = self.steering_array(groups, states, modes, z)
        return [
            group.applied_inputs(state, modes[g], z, t, b).tau
            for g, (group, state) in enumerate(zip(groups, states, strict=True))
        ]

    def closed_loop(self, groups: list[AgentGroup], modes: list[Any], t: float, x: Array) -> Array:
        """Team ẋ of the closed loop at (t, x) with the groups in ``modes``."""
        states = [group.evaluate(x) for group in groups]
        return self.derivative(groups, states, self.inputs(groups, states, modes, t))

    def derivative(self, groups: list[AgentGroup], states: list[Any], taus: list[Array]) -> Array:
        """Team ẋ from the groups' states under the held inputs."""
        self.evaluations += 1
        # Zeros: rows of agents that no group steps (another process's) stay put.
        dx = np.zeros(self.size)
        for group, state, tau in zip(groups, states, taus, strict=True):
            qdot, p_t_dot = group.dynamics(state, tau)
            group.write(dx, qdot, p_t_dot)
        return dx

    def rk4(
        self,
        groups: list[AgentGroup],
        x: Array,
        states: list[Any],
        taus: list[Array],
        h: float,
        substeps: int,
    ) -> Array:
        """Classical Runge–Kutta over one sample period with τ held."""

        def at(xx: Array) -> list[Any]:
            return [group.evaluate(xx) for group in groups]

        for substep in range(substeps):
            k1 = self.derivative(groups, states if substep == 0 else at(x), taus)
            k2 = self.derivative(groups, at(x + 0.5 * h * k1), taus)
            k3 = self.derivative(groups, at(x + 0.5 * h * k2), taus)
            k4 = self.derivative(groups, at(x + h * k3), taus)
            x = x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        return x

    def initial_state(self) -> Array:
        """The team state at t = 0: every agent's q0 and p̃0 = M̃(q0) ν0 (a fresh copy)."""
        if self._initial is None:
            self._initial = self._initial_state()
        return self._initial.copy()

    def _initial_state(self) -> Array:
        x = np.zeros(self.size)
        for agent, (sq, sp) in zip(self.agents, self.slices, strict=True):
            x[sq] = agent.q0
            x[sp] = agent.model.reduced_momentum(agent.q0, agent.nu0)
        return x

    def reduce(self, i: int, x: Array) -> Any:
        """Agent i's reduced state at the team state ``x`` (its own model, one agent)."""
        sq, sp = self.slices[i]
        return self.agents[i].model.reduce(x[sq], x[sp])

    def bound_excess(self, groups: list[AgentGroup], states: list[Any]) -> float:
        """Largest of max|q|/max_position - 1 and max|ν|/max_velocity - 1 over the team."""
        worst = -1.0
        for group, state in zip(groups, states, strict=True):
            _, nu = group.velocities(state)
            worst = max(
                worst,
                float(np.max(np.abs(group.positions(state)))) / self.max_position - 1.0,
                float(np.max(np.abs(nu), initial=0.0)) / self.max_velocity - 1.0,
            )
        return worst


def _family_class_key(agent: Agent, cooperative: bool) -> tuple[Any, ...] | None:
    """(FamilyGroup, model class, law class) of an agent whose classes batch; None otherwise.

    The structure is checked when the group stacks its members (or by
    :func:`_family_key` when they differ).
    """
    model, controller = agent.model, agent.controller
    if cooperative != bool(getattr(controller, "cooperative", False)):
        return None
    parts = (model, controller, getattr(controller, "law", None))
    if not all(getattr(part, "batchable", True) for part in parts):
        return None
    return (FamilyGroup, type(model), type(controller))


def _family_key(agent: Agent, cooperative: bool) -> tuple[Any, ...] | None:
    """(FamilyGroup, classes, signature) of an agent whose model and law batch; None otherwise."""
    from ..batching import batch_key

    model, controller = agent.model, agent.controller
    if cooperative != bool(getattr(controller, "cooperative", False)):
        return None
    key = batch_key((model, controller))
    if key is None:
        return None
    return (FamilyGroup, type(model), type(controller), key)


def _probe(group: FamilyGroup, team: Team) -> bool:
    """The group's stacked law gives each member's own τ at the start (to round-off).

    A subclass that overrides a method with code for one agent only would
    silently mix the members up; such a group is stepped one agent at a
    time instead.
    """
    x = team.initial_state()
    try:
        state = group.evaluate(x)
        z = None
        if group.cooperative:
            z = np.full((len(team.agents), team.dim), np.nan)
            z[group.members] = group.cooperative_variables(state)
            for i in team.cooperative:
                if i not in set(group.members.tolist()):
                    agent = team.agents[i]
                    z[i] = agent.controller.compute_cooperative_variable(agent.q0)  # type: ignore[attr-defined]
        modes = group.initial_modes(0.0, state)
        tau = np.asarray(group.inputs(state, modes, z, 0.0))
    except Exception:  # noqa: BLE001 - any failure means: not batchable
        return False
    u = group._u
    count = len(group.agents)
    # A law written for one agent mixes the members up whichever members are
    # compared: the first, the last and two between them are enough.
    for j in sorted({0, count // 3, (2 * count) // 3, count - 1}):
        agent = group.agents[j]
        member = agent.model.reduce(agent.q0, x[group.index_p[j]])
        mode = agent.controller.initial_mode(0.0, member)
        if u is not None:
            own = agent.controller.compute_team_input(member, mode, u[j], None)  # type: ignore[attr-defined]
        else:
            own = agent.controller.compute_input(member, mode)
        scale = 1.0 + float(np.max(np.abs(own)))
        if tau.shape[0] != len(group) or not np.all(np.abs(tau[j] - own) <= 1e-9 * scale):
            return False
    return True
