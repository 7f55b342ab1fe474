r"""Agents stepped together: struct-of-arrays evaluation of a team (docs/theory.md §11).

A team's state vector packs every agent's ``(q_i, p̃_i)``. In sampled mode the
simulator hands it to *groups*: a group owns some of the agents and evaluates
them together, with arrays over its members, for

- the plant: the reduced states and ``(q̇, ṗ̃)`` of paper eq. ham_imp_constr_eom;
- the law: τ of every member from its own state, its neighbours' z (through
  edge arrays built from each member's :class:`~nhpbc.team.LocalCoupling`, so
  a member reads its neighbours' z and nobody else's) and its sensed
  repulsion;
- the logs: H_d, V_d, constraint residuals and branch codes.

:class:`FamilyGroup` is the general case: agents of one model class and one
law class, stacked (:mod:`nhpbc.batching`) and evaluated with the family's
own methods over a batch axis. :class:`PerAgentGroup` calls one agent's
model and controller as they are, for a law that does not batch (or a lone
agent); tests check both against each other to round-off.

Modes: a group keeps its members' modes as the law's own
:data:`~nhpbc.controllers.controller.Mode`: over the batch for a
:class:`FamilyGroup` (integer arrays with a leading axis), without a batch
axis for the one agent of a :class:`PerAgentGroup`.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from ..controllers.controller import Mode
from ..linalg import mtv
from ..models.actuator_limits import KNEE, Saturated, saturate
from ..models.model import ReducedState

if TYPE_CHECKING:
    from ..collision.avoidance import Avoidance
    from ..network.simulated import SimulatedNetwork
    from ..team.graph import LocalCoupling
    from .options import Agent

Array = npt.NDArray[np.float64]


class AgentGroup(ABC):
    """Some of a team's agents, evaluated together (module docstring).

    Attributes:
        members: team indices of the members [N].
        agents: the members' :class:`~nhpbc.simulation.Agent` objects.
        n: size of each member's q (batched groups: all equal).
        r: size of each member's p̃.
        m: size of each member's τ.
        cooperative: the members read their neighbours' z.
    """

    members: npt.NDArray[np.int64]
    agents: list[Agent]
    cooperative: bool = False

    def __init__(self, agents: Sequence[Agent], members: Sequence[int], offsets: Sequence[int]):
        """Build it.

        Args:
            agents: the members.
            members: their team indices.
            offsets: where each member's q starts in the team state vector.
        """
        self.agents = list(agents)
        self.members = np.asarray(members, dtype=np.int64)
        model = self.agents[0].model
        self.n, self.r, self.m = model.n, model.n - model.k, model.m
        start = np.asarray(offsets, dtype=np.int64)[:, None]
        # Gather/scatter indices into the team vector: q, then p̃, per member.
        self.index_q = start + np.arange(self.n)
        self.index_p = start + self.n + np.arange(self.r)
        # Actuator limits of the members [N, m] (inf: none), applied by saturate.
        limits = [getattr(agent, "limits", None) for agent in self.agents]
        none = np.full(self.m, np.inf)
        self.effort = np.array([none if lim is None else lim.effort for lim in limits])
        self.velocity = np.array([none if lim is None else lim.velocity for lim in limits])
        self.knee = np.array([[KNEE if lim is None else lim.knee] for lim in limits])
        self.limited = any(lim is not None for lim in limits)

    def effort_limited(self, j: int) -> bool:
        """Member ``j`` has actuator limits (its log gets a saturation column)."""
        return bool(np.any(np.isfinite(self.effort[j])))

    @property
    def names(self) -> list[str]:
        """Members' names."""
        return [agent.name for agent in self.agents]

    def __len__(self) -> int:
        return len(self.agents)

    # -- plant -----------------------------------------------------------------

    @abstractmethod
    def evaluate(self, x: Array) -> ReducedState:
        """The members' reduced states at the team state ``x`` (group-defined object)."""

    @abstractmethod
    def positions(self, state: ReducedState) -> Array:
        """Q of every member [N, n]."""

    @abstractmethod
    def velocities(self, state: ReducedState) -> tuple[Array, Array]:
        """(q̇ [N, n], ν [N, r]) of every member."""

    def reduced_momenta(self, state: ReducedState) -> Array:
        """p̃ of every member [N, r]."""
        return np.atleast_2d(state.p_t)

    @abstractmethod
    def dynamics(self, state: ReducedState, tau: Array) -> tuple[Array, Array]:
        """(q̇ [N, n], ṗ̃ [N, r]) under the inputs ``tau`` [N, m]."""

    def actuator_speeds(self, state: ReducedState) -> Array:
        """Y = F̃ᵀ ν of every member [N, m]: the rates of the actuated joints."""
        _, nu = self.velocities(state)
        F_t = np.broadcast_to(state.F_t, (len(self), self.r, self.m))  # F̃ may be constant
        return mtv(F_t, nu)  # type: ignore[no-any-return]

    def saturate(self, state: ReducedState, tau: Array) -> Saturated:
        """What the members' actuators deliver for the commanded ``tau`` [N, m].

        Every member's τ is clipped to its speed-dependent interval
        (:mod:`nhpbc.models.actuator_limits`), all members at once; members
        without limits keep their τ.
        """
        if not self.limited:
            return Saturated(tau, np.zeros(len(self), dtype=bool))
        y = self.actuator_speeds(state)
        return saturate(tau, y, self.effort, self.velocity, self.knee)

    def applied_inputs(
        self, state: ReducedState, modes: Mode, z: Array | None, t: float, b: Array | None = None
    ) -> Saturated:
        """The law's τ [N, m] (:meth:`inputs`) as the actuators deliver it (:meth:`saturate`)."""
        return self.saturate(state, np.asarray(self.inputs(state, modes, z, t, b), dtype=float))

    def attach_avoidance(self, avoidance: Avoidance) -> None:
        """Read the sensed repulsion; by default no member may react (they stay obstacles).

        Groups whose law takes the repulsion (the wheeled ones) override this.

        Raises:
            ValueError: a member reacts to ``avoidance``.
        """
        reacting = [
            agent.name
            for agent, i in zip(self.agents, self.members.tolist(), strict=True)
            if avoidance.repulsions[i] is not None
        ]
        if reacting:
            raise ValueError(f"{type(self).__name__} members cannot react to avoidance: {reacting}")

    def write(self, dx: Array, qdot: Array, p_t_dot: Array) -> None:
        """Scatter the members' derivatives into the team derivative ``dx``."""
        dx[self.index_q] = qdot
        dx[self.index_p] = p_t_dot

    # -- law -------------------------------------------------------------------

    def cooperative_variables(self, state: ReducedState) -> Array | None:
        """Z of every member [N, ℓ] (None unless ``cooperative``)."""
        return None

    @abstractmethod
    def inputs(
        self, state: ReducedState, modes: Mode, z: Array | None, t: float, b: Array | None = None
    ) -> Array:
        """τ [N, m] of every member.

        Args:
            state: from :meth:`evaluate`.
            modes: the members' modes.
            z: every team agent's z [N_team, ℓ] (rows of agents without one
                are NaN); a member reads only its neighbours' rows.
            t: time [s].
            b: every team agent's steering vector [N_team, ℓ] (zero rows for
                agents that send none; None: nobody sends one), sent with z
                (:meth:`steering`); a member reads only its neighbours' rows.
        """

    def attach_network(self, network: SimulatedNetwork) -> None:
        """Read the neighbours' messages from a simulated network (team members only)."""
        if self.cooperative:
            raise NotImplementedError(f"{type(self).__name__} cannot read a network")

    def steering(self, state: ReducedState, modes: Mode, z: Array | None) -> Array | None:
        """The members' steering vectors b = Ψ_sᵀ A_s Q_r v_ω [N, ℓ], sent with z.

        None when no member sends one (only wheeled members under the one-hop
        law do, docs/theory.md §9.6).
        """
        return None

    # -- modes -----------------------------------------------------------------

    @abstractmethod
    def initial_modes(self, t: float, state: ReducedState) -> Mode:
        """The members' modes at the start."""

    def settle(
        self, t: float, state: ReducedState, modes: Mode, z: Array | None
    ) -> tuple[Mode, list[tuple[int, str, int, int]]]:
        """Apply every transition whose guard is already positive.

        Returns the new modes and, for each transition made, (member position,
        guard name, branch before, branch after), member by member in order.
        """
        return modes, []

    #: Names of the members' guards (one law per group).
    guard_names: tuple[str, ...] = ()

    def guards(self, t: float, state: ReducedState, modes: Mode, z: Array | None) -> Array:
        """Guard values of every member [N, len(guard_names)]; > 0 fires."""
        return np.zeros((len(self), 0))

    def apply(
        self, t: float, state: ReducedState, modes: Mode, member: int, guard: int
    ) -> tuple[Mode, int, int]:
        """Fire guard ``guard`` of member ``member`` only: (modes, branch before, after)."""
        raise NotImplementedError(f"{type(self).__name__} has no guards")

    @abstractmethod
    def branch_codes(self, modes: Mode) -> npt.NDArray[np.int64]:
        """Branch code of each member's mode [N]."""

    # -- logs ------------------------------------------------------------------

    @abstractmethod
    def energies(self, state: ReducedState, modes: Mode) -> tuple[Array, Array]:
        """(H_d [N], V_d [N]) at ``state`` (after :meth:`inputs` at the same state)."""

    @abstractmethod
    def momenta(self, state: ReducedState) -> Array:
        """Full momenta p [N, n]."""

    @abstractmethod
    def residuals(self, state: ReducedState) -> Array:
        """Max |A(q)ᵀ q̇| of every member [N] (0 without constraints)."""

    def matching(self, state: ReducedState, modes: Mode) -> Array:
        """Largest matching-condition residual of every member [N] (NaN: nothing to match)."""
        return np.full(len(self), np.nan)


class NetworkArrays:
    r"""The members' consensus inputs u_i = Σ W_ij (z_j - z_i + r_ji) + K_L (z*_i - z_i), as arrays.

    Built from each member's :class:`~nhpbc.team.LocalCoupling`: row i of the
    neighbour table lists member i's neighbours (team indices), weights and
    offsets in the coupling's order, so a member's input reads its
    neighbours' z and nothing else, and sums them in the same order as
    :meth:`LocalCoupling.compute_input`. Rows are padded to the largest degree
    with zero weights on the member's own z (an exact +0).
    """

    def __init__(self, couplings: Sequence[LocalCoupling], index: dict[str, int], dim: int) -> None:
        """Build it.

        Args:
            couplings: one LocalCoupling per member.
            index: team index of each agent name.
            dim: ℓ.
        """
        count = len(couplings)
        degree = max((len(c.neighbours) for c in couplings), default=0)
        self.dim = dim
        self.source = np.zeros((count, degree), dtype=np.int64)
        self.weight = np.zeros((count, degree, dim, dim))
        self.offset = np.zeros((count, degree, dim))
        self.leader_gain = np.zeros((count, dim, dim))
        self.leader_target = np.zeros((count, dim))
        self.stiffness = np.zeros((count, dim, dim))
        self.has_leader = np.zeros(count, dtype=bool)
        for i, coupling in enumerate(couplings):
            self.source[i] = index[coupling.agent]
            for j, (name, weight, offset) in enumerate(coupling.neighbours):
                self.source[i, j] = index[name]
                self.weight[i, j] = weight
                self.offset[i, j] = offset
            if coupling.leader is not None:
                self.has_leader[i] = True
                self.leader_gain[i] = coupling.leader.gain
                self.leader_target[i] = coupling.leader.target
            self.stiffness[i] = coupling.stiffness()
        self.any_leader = bool(np.any(self.has_leader))
        self.receivers = [index[c.agent] for c in couplings]
        self.net: SimulatedNetwork | None = None
        self.link: npt.NDArray[np.int64] | None = None
        self._cache: tuple[int, Array, Array] | None = None
        #: Bumped whenever :attr:`stiffness` changes (an edge dropped or back).
        self.stiffness_version = 0

    def drop_source(self, dead: int) -> bool:
        """Take every edge from team agent ``dead`` out: zero weights, stiffness without them.

        Returns whether any member had such an edge. Padding entries point at
        the member itself, never at another agent, so they are left alone.
        """
        rows = self.source == dead
        if not np.any(rows):
            return False
        self.weight[rows] = 0.0
        self._set_stiffness(np.ones(self.source.shape))
        return True

    def _set_stiffness(self, counted: Array) -> None:
        """Stiffness = Σ_j counted_ij W_ij + K_L (-∂u_i/∂z_i over the edges that count)."""
        stiffness = np.einsum("nd,ndab->nab", counted, self.weight)
        stiffness = stiffness + np.where(self.has_leader[:, None, None], self.leader_gain, 0.0)
        if not np.array_equal(stiffness, self.stiffness):
            self.stiffness = stiffness
            self.stiffness_version += 1

    def attach(self, network: SimulatedNetwork) -> None:
        """Read the neighbours' z from what ``network`` delivered, not from the team's z.

        A member then sums only the links its receiver holds as active (a
        silent neighbour's edge is dropped, docs/teams.md); the network's
        ``held`` rows carry z, then the steering vector b when the law sends one.
        """
        self.net = network
        self.link = network.link_table(self.receivers, self.source)

    def _gathered(self) -> tuple[Array, Array]:
        """(held values [N, D, width] with inactive slots zero, active as 0/1 [N, D, 1]).

        Gathered once per delivery (the network's ``version``) and shared by
        every call of the step (steering, guards, inputs, energies). A
        scattering link contributes its spring instead: 2 (x - z) in the z
        columns, with active 0 (docs/theory.md §9.7).
        """
        net = self.net
        assert net is not None, "attach() a network first"
        if self._cache is None or self._cache[0] != net.version:
            assert self.link is not None
            ok = self.link >= 0
            safe = np.where(ok, self.link, 0)
            live = ok & net.active[safe]
            held = net.held[safe] * live[..., None]
            scattering = net.scattering
            if scattering is not None:
                wave = ok & scattering.mask[safe]
                live = live & ~wave
                held = np.where(wave[..., None], 0.0, held)
                held[..., : self.dim] += np.where(wave[..., None], scattering.force[safe], 0.0)
                counted = live | wave  # a wave link keeps its W (its spring is not dropped)
            else:
                counted = live
            # A link that is not live (silent past the timeout, or failed) leaves
            # u_i, and so the stiffness the wheeled law's steering term reads.
            self._set_stiffness(counted.astype(float))
            self._cache = (net.version, held, live[..., None].astype(float))
        return self._cache[1], self._cache[2]

    def compute(self, z_own: Array, z_team: Array | None) -> Array:
        """U [N, ℓ] from the members' z [N, ℓ] and the team's z [N_team, ℓ] (or the network's)."""
        u = np.zeros_like(z_own)
        if self.net is not None:
            held, active = self._gathered()
        for j in range(self.source.shape[1]):
            if self.net is not None:
                error = held[:, j, : self.dim] + active[:, j] * (self.offset[:, j] - z_own)
            else:
                assert z_team is not None
                error = z_team[self.source[:, j]] - z_own + self.offset[:, j]
            u = u + np.einsum("nab,nb->na", self.weight[:, j], error)
        if self.any_leader:
            pull = np.einsum("nab,nb->na", self.leader_gain, self.leader_target - z_own)
            u = np.where(self.has_leader[:, None], u + pull, u)
        return u

    def pull(self, b_team: Array | None) -> Array | None:
        """Σ_j W_ij b_j [N, ℓ] from the team's steering vectors b [N_team, ℓ] (neighbours' rows).

        With a network attached, b_j is what the receiver holds from j (after
        z in the message); None when nobody sends one.
        """
        if self.net is not None:
            if self.net.width < 2 * self.dim:
                return None
        elif b_team is None:
            return None
        if self.net is not None:
            held, _ = self._gathered()
        pull = np.zeros((self.source.shape[0], self.dim))
        for j in range(self.source.shape[1]):
            if self.net is not None:
                b = held[:, j, self.dim : 2 * self.dim]
            else:
                assert b_team is not None
                b = b_team[self.source[:, j]]
            pull = pull + np.einsum("nab,nb->na", self.weight[:, j], b)
        return pull


#: Largest number of mode changes accepted at one instant (guards that keep
#: firing after a transition are a controller bug, not a result).
MAX_INSTANT_TRANSITIONS = 8


class PerAgentGroup(AgentGroup):
    """One agent, evaluated through its model's and controller's own methods.

    The state is the agent's :class:`~nhpbc.models.model.ReducedState`; a team
    member's neighbours' z are read from the team's z rows of its neighbours.
    """

    def __init__(self, agent: Agent, member: int, offset: int, index: dict[str, int]) -> None:
        """Build it.

        Args:
            agent: the agent.
            member: its team index.
            offset: where its q starts in the team vector.
            index: team index of every agent name.
        """
        super().__init__([agent], [member], [offset])
        self.agent = agent
        self.model = agent.model
        # A Controller, or a team law with the team interface of nhpbc.team.
        controller: Any = agent.controller
        self.controller = controller
        self.cooperative = bool(getattr(controller, "cooperative", False))
        self._neighbours = (
            [(name, index[name]) for name in controller.neighbours] if self.cooperative else []
        )
        self._q = self.index_q[0]
        self._p = self.index_p[0]
        self.guard_names = tuple(agent.controller.guard_names)
        self._index = index
        # With a simulated network: the member's coupling as arrays, read from the links.
        self._arrays: NetworkArrays | None = None
        self._u: Array | None = None
        self._stiffness_seen = 0
        self._dropped: NetworkArrays | None = None

    def attach_network(self, network: SimulatedNetwork) -> None:
        """Read the neighbours' messages from ``network`` (through the team law's array API)."""
        if not self.cooperative:
            return
        dim = network.dim
        self._arrays = NetworkArrays([self.controller.coupling], self._index, dim)
        self._arrays.attach(network)

    def _received_input(self, state: ReducedState, z: Array | None) -> Array:
        assert self._arrays is not None
        own = _sent_value(self.controller, state)[None, :]
        u = self._arrays.compute(own, None)[0]
        self._stiffness_seen = _follow_stiffness(
            self.controller, self._arrays, self._stiffness_seen, 0
        )
        return u  # type: ignore[no-any-return]

    def drop_source(self, dead: int) -> None:
        """Take the edge from team agent ``dead`` out of the law's stiffness (a launch drop).

        The edge's term in u_i is removed by the caller (the substituted z of
        :func:`nhpbc.distributed.agent_loop._drop_edges`).
        """
        if not self.cooperative:
            return
        if self._dropped is None:  # the edges as arrays, kept: drops accumulate
            coupling = self.controller.coupling
            self._dropped = NetworkArrays([coupling], self._index, coupling.stiffness().shape[0])
        if self._dropped.drop_source(dead):
            self._stiffness_seen = _follow_stiffness(
                self.controller, self._dropped, self._stiffness_seen, 0
            )

    def evaluate(self, x: Array) -> ReducedState:
        """The agent's reduced state."""
        return self.model.reduce(x[self._q], x[self._p])

    def positions(self, state: ReducedState) -> Array:
        """Q [1, n]."""
        return state.q[None, :]

    def velocities(self, state: ReducedState) -> tuple[Array, Array]:
        """(q̇ [1, n], ν [1, r])."""
        return state.qdot[None, :], state.nu[None, :]

    def dynamics(self, state: ReducedState, tau: Array) -> tuple[Array, Array]:
        """The model's right-hand side."""
        qdot, p_t_dot = self.model.dynamics(state, tau[0])
        return qdot[None, :], p_t_dot[None, :]

    def write(self, dx: Array, qdot: Array, p_t_dot: Array) -> None:
        """Scatter into the team derivative."""
        dx[self._q] = qdot[0]
        dx[self._p] = p_t_dot[0]

    def neighbour_z(self, z: Array | None) -> dict[str, Array]:
        """The neighbours' z, by name, from the team's z rows."""
        assert z is not None
        return {name: z[j] for name, j in self._neighbours}

    def cooperative_variables(self, state: ReducedState) -> Array | None:
        """Z [1, ℓ]."""
        if not self.cooperative:
            return None
        return _sent_value(self.controller, state)[None, :]

    def steering(self, state: ReducedState, modes: Mode, z: Array | None) -> Array | None:
        """[1, ℓ]: the controller's steering vector (None if it sends none)."""
        send = getattr(self.controller, "compute_steering", None)
        if not self.cooperative or send is None or not getattr(self.controller, "one_hop", False):
            return None
        if self._arrays is not None:
            u = self._received_input(state, z)
            b = self.controller.compute_team_steering(state, modes, u)
            return np.asarray(b, dtype=float)[None, :]
        return np.asarray(send(state, modes, self.neighbour_z(z)), dtype=float)[None, :]

    def inputs(
        self, state: ReducedState, modes: Mode, z: Array | None, t: float, b: Array | None = None
    ) -> Array:
        """τ [1, m] from the controller."""
        if self._arrays is not None:
            self._u = self._received_input(state, z)
            pull = self._arrays.pull(None)
            tau = self.controller.compute_team_input(
                state, modes, self._u, None if pull is None else pull[0]
            )
            return np.asarray(tau, dtype=float)[None, :]
        if self.cooperative:
            if b is None:
                tau = self.controller.compute_input(state, modes, self.neighbour_z(z))
            else:
                steering = {name: b[j] for name, j in self._neighbours}
                tau = self.controller.compute_input(
                    state, modes, self.neighbour_z(z), neighbour_steering=steering
                )
        else:
            tau = self.controller.compute_input(state, modes)
        return np.asarray(tau, dtype=float)[None, :]

    def _guards(self, t: float, state: ReducedState, mode: Mode, z: Array | None) -> Array:
        """The controller's guards (a team member's also see its neighbours' z)."""
        if self._arrays is not None:
            return self.controller.compute_team_guards(
                t, state, mode, self._received_input(state, z)
            )
        if self.cooperative:
            return self.controller.compute_guards(t, state, mode, self.neighbour_z(z))
        return self.controller.compute_guards(t, state, mode)

    def guards(self, t: float, state: ReducedState, modes: Mode, z: Array | None) -> Array:
        """[1, G]: the controller's guards."""
        return np.asarray(self._guards(t, state, modes, z), dtype=float).reshape(1, -1)

    def apply(
        self, t: float, state: ReducedState, modes: Mode, member: int, guard: int
    ) -> tuple[Mode, int, int]:
        """The controller's transition on guard ``guard``."""
        before = int(self.controller.branch_code(modes))
        modes = self.controller.transition(t, state, modes, guard)
        return modes, before, int(self.controller.branch_code(modes))

    def initial_modes(self, t: float, state: ReducedState) -> Mode:
        """The controller's initial mode (a lone agent's mode has no batch axis)."""
        return self.controller.initial_mode(t, state)

    def settle(
        self, t: float, state: ReducedState, modes: Mode, z: Array | None
    ) -> tuple[Mode, list[tuple[int, str, int, int]]]:
        """Fire the controller's positive guards, one at a time."""
        controller = self.controller
        if not controller.guard_names:
            return modes, []
        made: list[tuple[int, str, int, int]] = []
        for _ in range(MAX_INSTANT_TRANSITIONS):
            firing = np.flatnonzero(self._guards(t, state, modes, z) > 0.0)
            if firing.size == 0:
                return modes, made
            guard = int(firing[0])
            before = controller.branch_code(modes)
            modes = controller.transition(t, state, modes, guard)
            made.append(
                (
                    0,
                    controller.guard_names[guard],
                    int(before),
                    int(controller.branch_code(modes)),
                )
            )
        raise RuntimeError(f"{self.agent.name}: guards keep firing at t = {t}")

    def branch_codes(self, modes: Mode) -> npt.NDArray[np.int64]:
        """[branch code]."""
        return np.asarray(self.controller.branch_code(modes), dtype=np.int64).reshape(1)

    def energies(self, state: ReducedState, modes: Mode) -> tuple[Array, Array]:
        """([H_d], [V_d])."""
        if self._arrays is not None and self._u is not None:
            energy = self.controller.compute_team_energy(state, modes, self._u)
            return np.array([energy.H_d]), np.array([energy.V_d])
        energy = self.controller.compute_energy(state, modes)
        return np.array([energy.H_d]), np.array([energy.V_d])

    def momenta(self, state: ReducedState) -> Array:
        """P [1, n]."""
        return state.p[None, :]

    def residuals(self, state: ReducedState) -> Array:
        """[max |Aᵀ q̇|]."""
        res = self.model.constraint_residual(state.q, state.qdot)
        return np.array([float(np.max(np.abs(res))) if res.size else 0.0])

    def matching(self, state: ReducedState, modes: Mode) -> Array:
        """[largest matching residual] for an underactuated law, else [NaN]."""
        model = self.model
        if not (
            hasattr(self.controller, "compute_matching_residuals") and model.m < model.n - model.k
        ):
            return np.array([np.nan])
        kinetic, potential = self.controller.compute_matching_residuals(state, modes)
        return np.array([float(np.max(np.abs(np.concatenate([kinetic, potential]))))])


class FamilyGroup(AgentGroup):
    """Agents of one family, stepped with the family's own methods on stacked objects.

    The members share a model class, a law class and a
    :func:`~nhpbc.batching.signature`; :func:`~nhpbc.batching.stack` makes
    one model and one controller whose parameters carry the batch axis, and
    every quantity (reduced state, τ, guards, modes, energies) is the
    family's own method evaluated over [N, ...]: nothing is written for the
    group. A team member's network input comes from
    :class:`~nhpbc.team.graph.NetworkArrays` (its neighbours' rows only).
    """

    def __init__(
        self,
        agents: Sequence[Agent],
        members: Sequence[int],
        offsets: Sequence[int],
        index: dict[str, int],
        dim: int,
    ) -> None:
        """Build it.

        Args:
            agents: the members (one signature).
            members: their team indices.
            offsets: where each member's q starts in the team state vector.
            index: team index of every agent name.
            dim: ℓ of the team's z.
        """
        from ..batching import stack

        super().__init__(agents, members, offsets)
        self.model = stack([agent.model for agent in self.agents])
        # The members' law stacked: a Controller, or a team law (nhpbc.team).
        self.controller: Any = stack([agent.controller for agent in self.agents])
        self.cooperative = bool(getattr(self.controller, "cooperative", False))
        self.network = (
            NetworkArrays(
                [agent.controller.coupling for agent in self.agents],  # type: ignore[attr-defined]
                index,
                dim,
            )
            if self.cooperative
            else None
        )
        self.guard_names = tuple(self.agents[0].controller.guard_names)
        self._u: Array | None = None
        self._pull: Array | None = None
        self._stiffness_seen = 0

    def attach_avoidance(self, avoidance: Avoidance) -> None:
        """Nothing to do: a member's law reads its sensed repulsion itself.

        The stacked laws hold the members' repulsions as one
        :class:`~nhpbc.potentials.repulsive_potential.RepulsionRows` over the
        avoidance layer's arrays.
        """

    def evaluate(self, x: Array) -> ReducedState:
        """The members' reduced state [N, ...]."""
        return self.model.reduce(x[self.index_q], x[self.index_p])

    def positions(self, state: ReducedState) -> Array:
        """Q [N, n]."""
        return state.q  # type: ignore[no-any-return]

    def velocities(self, state: ReducedState) -> tuple[Array, Array]:
        """(q̇ [N, n], ν [N, r])."""
        return state.qdot, state.nu

    def dynamics(self, state: ReducedState, tau: Array) -> tuple[Array, Array]:
        """The model's right-hand side over the group."""
        return self.model.dynamics(state, tau)  # type: ignore[no-any-return]

    def cooperative_variables(self, state: ReducedState) -> Array | None:
        """Z [N, ℓ]."""
        if not self.cooperative:
            return None
        return _sent_value(self.controller, state)

    def attach_network(self, network: SimulatedNetwork) -> None:
        """The members read their neighbours' z (and b) from ``network``'s held messages."""
        if self.network is not None:
            self.network.attach(network)

    def _network_input(self, state: ReducedState, z: Array | None) -> Array:
        assert self.network is not None
        if z is not None:
            u = self.network.compute(z[self.members], z)
        else:
            u = self.network.compute(_sent_value(self.controller, state), None)
        self._stiffness_seen = _follow_stiffness(
            self.controller, self.network, self._stiffness_seen, None
        )
        return u

    def drop_source(self, dead: int) -> None:
        """Take every edge from team agent ``dead`` out of the members' laws (a launch drop)."""
        if self.network is not None and self.network.drop_source(dead):
            self._stiffness_seen = _follow_stiffness(
                self.controller, self.network, self._stiffness_seen, None
            )

    def steering(self, state: ReducedState, modes: Mode, z: Array | None) -> Array | None:
        """The members' steering vectors [N, ℓ] (None unless the law sends them)."""
        send = getattr(self.controller, "compute_team_steering", None)
        if not self.cooperative or send is None or not getattr(self.controller, "one_hop", False):
            return None
        return send(state, modes, self._network_input(state, z))  # type: ignore[no-any-return]

    def inputs(
        self, state: ReducedState, modes: Mode, z: Array | None, t: float, b: Array | None = None
    ) -> Array:
        """τ [N, m] from the law (team members: with their network input)."""
        if self.cooperative:
            assert self.network is not None
            self._u = self._network_input(state, z)
            self._pull = self.network.pull(b)
            return self.controller.compute_team_input(state, modes, self._u, self._pull)  # type: ignore[no-any-return]
        return self.controller.compute_input(state, modes)  # type: ignore[no-any-return]

    def guards(self, t: float, state: ReducedState, modes: Mode, z: Array | None) -> Array:
        """Every member's guards [N, G] (team members: with their network input)."""
        if self.cooperative:
            u = self._network_input(state, z)
            return self.controller.compute_team_guards(t, state, modes, u)  # type: ignore[no-any-return]
        return self.controller.compute_guards(t, state, modes)  # type: ignore[no-any-return]

    def initial_modes(self, t: float, state: ReducedState) -> Mode:
        """The law's initial mode, over the group."""
        return self.controller.initial_mode(t, state)

    def settle(
        self, t: float, state: ReducedState, modes: Mode, z: Array | None
    ) -> tuple[Mode, list[tuple[int, str, int, int]]]:
        """Fire each member's first positive guard, again until none is positive."""
        if not self.guard_names:
            return modes, []
        made: list[tuple[int, str, int, int]] = []
        for _ in range(MAX_INSTANT_TRANSITIONS):
            guards = self.guards(t, state, modes, z)
            firing = guards > 0.0
            if not np.any(firing):
                made.sort(key=lambda event: event[0])  # member by member, stable
                return modes, made
            first = np.where(np.any(firing, axis=-1), np.argmax(firing, axis=-1), -1)
            before = self.branch_codes(modes)
            modes = self.controller.transition(t, state, modes, first)
            after = self.branch_codes(modes)
            for j in np.flatnonzero(first >= 0).tolist():
                made.append((j, self.guard_names[first[j]], int(before[j]), int(after[j])))
        raise RuntimeError(f"{self.names}: guards keep firing at t = {t}")

    def apply(
        self, t: float, state: ReducedState, modes: Mode, member: int, guard: int
    ) -> tuple[Mode, int, int]:
        """Fire guard ``guard`` of member ``member`` only (the others get -1: stay)."""
        chosen = np.full(len(self), -1, dtype=np.int64)
        chosen[member] = guard
        before = int(self.branch_codes(modes)[member])
        modes = self.controller.transition(t, state, modes, chosen)
        return modes, before, int(self.branch_codes(modes)[member])

    def branch_codes(self, modes: Mode) -> npt.NDArray[np.int64]:
        """Branch code of each member [N]."""
        codes = np.asarray(self.controller.branch_code(modes), dtype=np.int64)
        return codes if codes.ndim else np.full(len(self), int(codes))

    def energies(self, state: ReducedState, modes: Mode) -> tuple[Array, Array]:
        """(H_d [N], V_d [N]) (team members: at the network input of the last inputs)."""
        if self.cooperative:
            assert self._u is not None
            energy = self.controller.compute_team_energy(state, modes, self._u)
        else:
            energy = self.controller.compute_energy(state, modes)
        count = (len(self),)
        return np.broadcast_to(energy.H_d, count), np.broadcast_to(energy.V_d, count)

    def momenta(self, state: ReducedState) -> Array:
        """P [N, n]."""
        return state.p  # type: ignore[no-any-return]

    def matching(self, state: ReducedState, modes: Mode) -> Array:
        """Largest matching residual of each member [N] (NaN: F̃ produces every force)."""
        model = self.model
        check = getattr(self.controller, "compute_matching_residuals", None)
        if check is None or model.m >= model.n - model.k:
            return np.full(len(self), np.nan)
        kinetic, potential = check(state, modes)
        both = np.concatenate([np.abs(kinetic), np.abs(potential)], axis=-1)
        return np.max(both, axis=-1, initial=0.0)  # type: ignore[no-any-return]

    def residuals(self, state: ReducedState) -> Array:
        """Max |Aᵀ q̇| of each member [N]."""
        residual = self.model.constraint_residual(state.q, state.qdot)
        if residual.shape[-1] == 0:
            return np.zeros(len(self))
        return np.max(np.abs(residual), axis=-1)  # type: ignore[no-any-return]


def _follow_stiffness(controller: Any, arrays: NetworkArrays, seen: int, member: int | None) -> int:
    """Hand the law the edges' stiffness once it changed; returns the version handed.

    A law that reads Σ_j W_ij + K_L (the wheeled team law's steering term,
    :meth:`~nhpbc.team.PcdCooperativeController.set_coupling_stiffness`)
    follows the edges that count; ``member`` picks one row for a law of one
    agent (None: the group's stacked law takes every row).
    """
    if arrays.stiffness_version == seen:
        return seen
    setter = getattr(controller, "set_coupling_stiffness", None)
    if setter is not None:
        setter(arrays.stiffness if member is None else arrays.stiffness[member])
    return arrays.stiffness_version


def _sent_value(controller: Any, state: Any) -> Array:
    """What a team member sends [..., ℓ]: its z, or r = ż + λ z under the r-passivity law."""
    output = getattr(controller, "compute_cooperative_output", None)
    if output is not None:
        return output(state)  # type: ignore[no-any-return]
    return controller.compute_cooperative_variable(state.q)  # type: ignore[no-any-return]
