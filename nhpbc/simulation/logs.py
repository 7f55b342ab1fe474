"""Logs of a run: one writer for continuous and sampled runs.

:class:`Recorder` holds preallocated arrays, one block per group, and writes
a logged sample from the groups' states, the inputs as applied, the modes
and the network's z. A sampled run records as it goes; a continuous run is
recorded afterwards from its samples (:func:`record_continuous`), through
the same groups. A lone agent whose family evaluates over a batch axis has
all its rows written at once: its samples are the members of one batch.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import numpy.typing as npt

from .continuous import ContinuousRun, Sample
from .groups import AgentGroup, FamilyGroup, PerAgentGroup
from .result import AgentLog, AvoidanceLog, SimulationResult, SwitchEvent, TeamLog
from .team import Team, _family_key

Array = npt.NDArray[np.float64]


class Recorder:
    """Preallocated logs of a run, one block of arrays per group: the one log writer."""

    def __init__(
        self, team: Team, groups: list[AgentGroup], rows: int, network: Any = None
    ) -> None:
        self.team = team
        self.network = network
        self.direct_edges: Array | None = None  # 0/1 per edge with scattering edges
        if network is not None:
            links = len(network.links)
            self.net_seen = np.full((rows, links, network.dim), np.nan)
            self.net_active = np.zeros((rows, links), dtype=bool)
            self.net_age = np.full((rows, links), np.nan)
            self.net_lost = np.zeros((rows, links), dtype=np.int64)
            self.net_sent = np.zeros((rows, links), dtype=np.int64)
            self.net_energy = np.zeros(rows)
            if network.scattering is not None and team.graph is not None:
                scattering_edges = {
                    link.edge
                    for link, flag in zip(network.links, network.scattering.mask, strict=True)
                    if flag
                }
                self.direct_edges = np.array(
                    [0.0 if edge.key in scattering_edges else 1.0 for edge in team.graph.edges]
                )
        if team.damper_coupling and team.graph is not None:
            # r-passive teams (§9.8): the edges are dampers on r and store nothing.
            self.direct_edges = np.zeros(len(team.graph.edges))
        self.groups = groups
        self.rows = rows
        self.row = 0
        self.t = np.empty(rows)
        self.blocks = []
        dim = team.dim
        for group in groups:
            count = len(group)
            self.blocks.append(
                {
                    "q": np.empty((rows, count, group.n)),
                    "nu": np.empty((rows, count, group.r)),
                    "p_t": np.empty((rows, count, group.r)),
                    "p": np.empty((rows, count, group.n)),
                    "tau": np.empty((rows, count, group.m)),
                    "H_d": np.empty((rows, count)),
                    "V_d": np.empty((rows, count)),
                    "branch": np.empty((rows, count), dtype=np.int64),
                    "segment": np.empty((rows, count), dtype=np.int64),
                    "residual": np.empty((rows, count)),
                    "matching": np.empty((rows, count)),
                    "z": np.empty((rows, count, dim)) if group.cooperative and dim else None,
                    "saturated": np.zeros((rows, count), dtype=bool),
                }
            )
        graph = team.graph
        self.edges = None
        if graph is not None:
            self.edges = edge_arrays(graph, team.index, dim)
            self.coupling = np.full(rows, np.nan)
            self.edge_errors = np.empty((rows, len(graph.edges)))
        self.min_distance = np.full(rows, np.inf)
        self.pair_logs: dict[tuple[int, int], Array] = {}
        circulating = team.avoidance is not None and team.avoidance.tank_capacity > 0.0
        self.tank = np.full((rows, len(team.agents)), np.nan) if circulating else None

    @property
    def last_time(self) -> float:
        """Time of the last logged sample [s]."""
        return float(self.t[self.row - 1]) if self.row else 0.0

    def record(
        self,
        t: float,
        states: list[Any],
        taus: list[Array],
        modes: list[Any],
        segments: list[npt.NDArray[np.int64]],
        z: Array | None,
        bound: list[Any] | None = None,
    ) -> None:
        """Write one log sample (τ as applied; energies after the law at this state).

        ``bound``: per group, which members' actuators limited their τ [N].
        """
        row = self.row
        self.t[row] = t
        bound = bound if bound is not None else [None] * len(self.groups)
        for group, block, state, tau, mode, segment, limited in zip(
            self.groups, self.blocks, states, taus, modes, segments, bound, strict=True
        ):
            if state is None:
                continue  # written by record_rows
            if limited is not None:
                block["saturated"][row] = limited
            block["q"][row] = group.positions(state)
            qdot, nu = group.velocities(state)
            block["nu"][row] = nu
            block["p_t"][row] = group.reduced_momenta(state)
            block["p"][row] = group.momenta(state)
            block["tau"][row] = tau
            H_d, V_d = group.energies(state, mode)
            block["H_d"][row] = H_d
            block["V_d"][row] = V_d
            block["branch"][row] = group.branch_codes(mode)
            block["segment"][row] = segment
            block["residual"][row] = group.residuals(state)
            block["matching"][row] = group.matching(state, mode)
            if block["z"] is not None:
                assert z is not None
                block["z"][row] = z[group.members]
        if self.edges is not None and z is not None:
            self.coupling[row], self.edge_errors[row] = coupling_of(
                self.edges, z, self.network, self.direct_edges
            )
        network = self.network
        if network is not None:
            seen = np.where(
                (network.held_seq >= 0)[:, None], network.held[:, : network.dim], np.nan
            )
            self.net_seen[row] = seen
            self.net_active[row] = network.active
            self.net_age[row] = network.age(t)
            self.net_lost[row] = network.counts.lost
            self.net_sent[row] = network.counts.sent
            self.net_energy[row] = network.stored_energy()
        avoidance = self.team.avoidance
        if avoidance is not None:
            for c in avoidance.contacts:
                log = self.pair_logs.get((c.a, c.b))
                if log is None:
                    log = self.pair_logs[(c.a, c.b)] = np.full(self.rows, np.nan)
                log[row] = c.distance
                if c.distance < self.min_distance[row]:
                    self.min_distance[row] = c.distance
            if self.tank is not None:
                self.tank[row] = avoidance.tank
        self.row += 1

    def record_rows(self, g: int, rows: dict[str, Array]) -> None:
        """Write every row of group ``g``'s block at once (a lone agent's whole log)."""
        block = self.blocks[g]
        for key, values in rows.items():
            block[key][:, 0] = values

    def result(self, events: list[SwitchEvent]) -> SimulationResult:
        """The logs up to the last sample written."""
        rows = self.row
        team = self.team
        logs: dict[str, AgentLog] = {}
        for group, block in zip(self.groups, self.blocks, strict=True):
            for j, agent in enumerate(group.agents):
                logs[agent.name] = AgentLog(
                    block["q"][:rows, j],
                    block["nu"][:rows, j],
                    block["p_t"][:rows, j],
                    block["p"][:rows, j],
                    block["tau"][:rows, j],
                    block["H_d"][:rows, j],
                    block["V_d"][:rows, j],
                    block["branch"][:rows, j],
                    block["segment"][:rows, j],
                    block["residual"][:rows, j],
                    block["matching"][:rows, j],
                    None if block["z"] is None else block["z"][:rows, j],
                    np.array(block["saturated"][:rows, j], dtype=bool)
                    if group.effort_limited(j)
                    else None,
                )
        # Team order; a distributed run's process logs only the agents it steps.
        logs = {agent.name: logs[agent.name] for agent in team.agents if agent.name in logs}
        team_entry = None
        graph = team.graph
        if graph is not None:
            coupling = self.coupling[:rows]
            team_entry = team_log(
                team,
                logs,
                coupling,
                {edge.key: self.edge_errors[:rows, k] for k, edge in enumerate(graph.edges)},
                None if self.network is None else self.net_energy[:rows],
            )
        avoidance_entry = None
        if team.avoidance is not None:
            avoidance_entry = avoidance_log(
                team, self.min_distance[:rows], {k: v[:rows] for k, v in self.pair_logs.items()}
            )
            if self.tank is not None:
                names = [agent.name for agent in team.agents]
                avoidance_entry.tank = {
                    name: self.tank[:rows, i]
                    for i, name in enumerate(names)
                    if team.avoidance.circulating[i]
                }
        network_entry = None
        if self.network is not None:
            network_entry = network_log(self.network, self.team.network_plan, self, rows)
        return SimulationResult(
            t=self.t[:rows].copy(),
            agents=logs,
            events=events,
            team=team_entry,
            avoidance=avoidance_entry,
            network=network_entry,
        )


def edge_arrays(graph: Any, index: dict[str, int], dim: int) -> tuple[Any, ...]:
    """The graph's edges and leaders as arrays over team indices, for :func:`coupling_of`."""
    return (
        np.array([index[e.tail] for e in graph.edges], dtype=np.int64),
        np.array([index[e.head] for e in graph.edges], dtype=np.int64),
        np.array([e.weight for e in graph.edges]).reshape(-1, dim, dim),
        np.array([e.offset for e in graph.edges]).reshape(-1, dim),
        np.array([index[ld.agent] for ld in graph.leaders], dtype=np.int64),
        np.array([ld.gain for ld in graph.leaders]).reshape(-1, dim, dim),
        np.array([ld.target for ld in graph.leaders]).reshape(-1, dim),
    )


def coupling_of(
    edges: tuple[Any, ...], z: Array, network: Any = None, direct: Array | None = None
) -> tuple[float, Array]:
    """(V_c, edge errors [E]) at the team's z [N, ℓ], from :func:`edge_arrays`.

    With a simulated ``network`` whose scattering edges store their energy in
    their two springs (and the line, logged apart), V_c sums the ``direct``
    edges [E] (0/1) and the springs.
    """
    tails, heads, W, offsets, leaders, gains, targets = edges
    e = z[heads] - z[tails] - offsets
    waves = None if network is None else network.scattering
    if waves is None and direct is None:
        value = 0.5 * float(np.einsum("ea,eab,eb->", e, W, e))
    elif waves is None and direct is not None:
        value = 0.5 * float(np.einsum("ea,eab,eb,e->", e, W, e, direct))
    else:
        value = 0.5 * float(np.einsum("ea,eab,eb,e->", e, W, e, direct))
        value += waves.spring_energy(np.nan_to_num(z), network)
    if leaders.size:
        el = z[leaders] - targets
        value += 0.5 * float(np.einsum("ea,eab,eb->", el, gains, el))
    return value, np.linalg.norm(e, axis=1)


def network_log(network: Any, plan: Any, recorder: Recorder, rows: int) -> Any:
    """The run's :class:`~nhpbc.network.simulated.NetworkLog`."""
    from ..network.simulated import NetworkLog

    return NetworkLog(
        links=list(network.links),
        seen=recorder.net_seen[:rows],
        active=recorder.net_active[:rows],
        age=recorder.net_age[:rows],
        lost=recorder.net_lost[:rows],
        sent=recorder.net_sent[:rows],
        counts=network.counts,
        channel=list(plan.channels),
        energy=recorder.net_energy[:rows],
        failed_at=dict(plan.agent_failures),
        guarantee=plan.guarantee,
    )


def team_log(
    team: Team,
    logs: dict[str, AgentLog],
    coupling: Array,
    edge_logs: dict[str, Array],
    channel: Array | None = None,
) -> TeamLog:
    """The team's logs: V_c, Σ H_d + V_c (+ channel energy), edge errors, segments, leaders."""
    graph = team.graph
    members = [a.name for i, a in enumerate(team.agents) if i in team.cooperative]
    hamiltonians = np.sum([logs[name].H_d for name in members], axis=0)
    # A mode change of any member starts a new team segment (H_d may jump there).
    team_segment = np.asarray(
        np.sum([logs[name].segment for name in members], axis=0), dtype=np.int64
    )
    leader_logs = {
        leader.agent: np.linalg.norm(logs[leader.agent].z - leader.target, axis=1)  # type: ignore[operator]
        for leader in graph.leaders
    }
    return TeamLog(
        coupling=coupling,
        lyapunov=hamiltonians + coupling + (0.0 if channel is None else channel),
        edge_errors=edge_logs,
        segment=team_segment,
        leader_errors=leader_logs,
    )


def avoidance_log(
    team: Team, min_distance: Array, pair_logs: dict[tuple[int, int], Array]
) -> AvoidanceLog:
    """Distances of the run: closest approach per sample and per pair, sources, verdict."""
    avoidance = team.avoidance
    names = [agent.name for agent in team.agents]
    return AvoidanceLog(
        min_distance=min_distance,
        pair_distances={f"{names[a]}--{names[b]}": d for (a, b), d in pair_logs.items()},
        pair_minimum={
            (names[a], names[b]): value for (a, b), value in sorted(team.pair_minimum.items())
        },
        final_sources=dict(zip(names, avoidance.all_active_sources(), strict=True)),
        safety_margin=avoidance.safety_margin,
        reacting=[name for name, r in zip(names, avoidance.repulsions, strict=True) if r],
    )


def _rows_at_once(
    team: Team, group: AgentGroup, samples: list[Sample], g: int
) -> dict[str, Array] | None:
    """A lone agent's logged quantities at every sample in one evaluation, or None.

    Possible for an agent whose family evaluates over a batch axis, outside
    a team and without avoidance: its samples are the members of one batch
    (one state and one mode per sample). The law is checked against the
    agent's own at the first and last sample.
    """
    if not isinstance(group, PerAgentGroup) or group.cooperative or team.avoidance is not None:
        return None
    agent = group.agents[0]
    i = int(group.members[0])
    if _family_key(agent, False) is None:
        return None
    rows = len(samples)
    sq, sp = team.slices[i]
    width = agent.model.n + agent.model.n - agent.model.k
    X = np.concatenate([np.concatenate([s.x[sq], s.x[sp]]) for s in samples])
    batch = FamilyGroup([agent] * rows, [i] * rows, np.arange(rows) * width, team.index, 0)
    modes = _stack_modes([s.modes[g] for s in samples])
    try:
        state = batch.evaluate(X)
        tau = np.asarray(batch.inputs(state, modes, None, 0.0))
        H_d, V_d = batch.energies(state, modes)
        applied = batch.saturate(state, tau)
    except Exception:  # noqa: BLE001 - a law written for one agent at a time: row by row
        return None
    for row in (0, rows - 1):
        own = agent.controller.compute_input(team.reduce(i, samples[row].x), samples[row].modes[g])
        if not np.all(np.abs(tau[row] - own) <= 1e-9 * (1.0 + float(np.max(np.abs(own))))):
            return None
    _, nu = batch.velocities(state)
    return {
        "q": batch.positions(state),
        "nu": nu,
        "p_t": batch.reduced_momenta(state),
        "p": batch.momenta(state),
        "tau": applied.tau,
        "saturated": applied.bound,
        "H_d": H_d,
        "V_d": V_d,
        "branch": batch.branch_codes(modes),
        "segment": np.array([s.segments[g][0] for s in samples]),
        "residual": batch.residuals(state),
        "matching": batch.matching(state, modes),
    }


def _stack_modes(modes: list[Any]) -> Any:
    """One agent's modes at several samples as one mode over a batch axis."""
    first = modes[0]
    if first is None:
        return None
    if isinstance(first, tuple) and hasattr(first, "_fields"):
        return type(first)._make(np.stack(fields) for fields in zip(*modes, strict=True))
    return np.stack([np.asarray(mode) for mode in modes])


def record_continuous(team: Team, run: ContinuousRun) -> SimulationResult:
    """The logs of a continuous run, evaluated at its samples through its groups."""
    groups, samples = run.groups, run.samples
    recorder = Recorder(team, groups, len(samples))
    at_once: dict[int, dict[str, Array]] = {}
    for g, group in enumerate(groups):
        rows = _rows_at_once(team, group, samples, g) if samples else None
        if rows is not None:
            at_once[g] = rows
            recorder.record_rows(g, rows)
    avoidance = team.avoidance
    # Log distances a little beyond the fields' reach: the closest approach
    # is then known even when no field acted.
    margin = avoidance.report_distance if avoidance is not None else 0.0
    for sample in samples:
        states = [
            None if g in at_once else group.evaluate(sample.x) for g, group in enumerate(groups)
        ]
        live = [
            (group, state) for group, state in zip(groups, states, strict=True) if state is not None
        ]
        z = (
            team.cooperative_array([gr for gr, _ in live], [st for _, st in live])
            if team.cooperative
            else None
        )
        if avoidance is not None:
            team.sense_groups(groups, states, sample.t, margin)  # type: ignore[arg-type]
        live_modes = [sample.modes[g] for g, state in enumerate(states) if state is not None]
        b = team.steering_array([gr for gr, _ in live], [st for _, st in live], live_modes, z)
        applied = [
            None if state is None else group.applied_inputs(state, sample.modes[g], z, sample.t, b)
            for g, (group, state) in enumerate(zip(groups, states, strict=True))
        ]
        taus: list[Any] = [None if a is None else a.tau for a in applied]
        bound: list[Any] = [None if a is None else a.bound for a in applied]
        recorder.record(sample.t, states, taus, sample.modes, sample.segments, z, bound)
    recorder.t[:] = [sample.t for sample in samples]
    return recorder.result(run.events)
