"""One run's result from the parts its processes wrote.

Each process logs the agents it hosts (:class:`~nhpbc.distributed.agent_loop.Part`);
the launcher puts them back in the scenario's order and rebuilds what spans
processes: the team's coupling potential and edge errors from the logged z
(:func:`~nhpbc.simulation.logs.coupling_of`, the formula of a single-process
run), the events in time order, and one avoidance log from the parts' (each
process senses the pairs with one of its agents: a pair that spans two
processes is sensed by both, the same distances in lockstep, and the smaller
is kept). Realtime statistics are summarised per edge
(latency p50, p99, max; messages lost) and per agent (deadline misses).
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np

from ..simulation.logs import coupling_of, edge_arrays, team_log
from ..simulation.result import AgentLog, AvoidanceLog, SimulationResult
from ..simulation.team import Team
from .agent_loop import Part


def _cut(log: AgentLog, rows: int) -> AgentLog:
    values: dict[str, Any] = {
        name: value[:rows] for name, value in vars(log).items() if value is not None
    }
    return replace(log, **values)


def _cut_avoidance(log: AvoidanceLog, rows: int) -> AvoidanceLog:
    return replace(
        log,
        min_distance=log.min_distance[:rows],
        pair_distances={key: value[:rows] for key, value in log.pair_distances.items()},
    )


def _merge_avoidance(parts: list[Part], rows: int, order: dict[str, int]) -> AvoidanceLog:
    """One team's avoidance log from the processes' (module docstring).

    Per log sample the smallest distance over the processes; per pair the
    smaller of the two processes' values where it spans two; an agent's
    circulation tank from the process that hosts it.
    """
    logs = [(part, part.result.avoidance) for part in parts if part.result.avoidance is not None]
    first = _cut_avoidance(logs[0][1], rows)
    pair_distances: dict[str, Any] = {}
    pair_minimum: dict[tuple[str, str], tuple[float, float]] = {}
    sources: dict[str, set[str]] = {}
    tank: dict[str, Any] = {}
    for part, log in logs:
        for key, value in log.pair_distances.items():
            held = pair_distances.get(key)
            value = value[:rows]
            pair_distances[key] = value if held is None else np.fmin(held, value)
        for pair, (distance, t) in log.pair_minimum.items():
            if pair not in pair_minimum or distance < pair_minimum[pair][0]:
                pair_minimum[pair] = (distance, t)
        for name, felt in log.final_sources.items():
            sources.setdefault(name, set()).update(felt)
        tank.update({name: log.tank[name][:rows] for name in part.names if name in log.tank})

    def pair_order(key: str) -> tuple[int, int]:
        a, b = key.split("--")
        return order[a], order[b]

    return replace(
        first,
        min_distance=np.min([log.min_distance[:rows] for _, log in logs], axis=0),
        pair_distances={key: pair_distances[key] for key in sorted(pair_distances, key=pair_order)},
        pair_minimum=dict(
            sorted(pair_minimum.items(), key=lambda item: (order[item[0][0]], order[item[0][1]]))
        ),
        final_sources={
            name: sorted(felt, key=order.__getitem__)
            for name, felt in sorted(sources.items(), key=lambda item: order[item[0]])
        },
        tank={name: tank[name] for name in sorted(tank, key=order.__getitem__)},
    )


def merge_parts(scenario: Any, parts: list[Part]) -> SimulationResult:
    """The run's :class:`~nhpbc.simulation.result.SimulationResult` from its parts.

    Agents whose process left no part are missing from ``agents``; the team
    log is then left out (its potential needs every member's z).
    """
    rows = min(part.result.t.size for part in parts)
    order = {agent.name: i for i, agent in enumerate(scenario.agents)}
    logs: dict[str, AgentLog] = {}
    for agent in scenario.agents:
        for part in parts:
            if agent.name in part.result.agents:
                logs[agent.name] = _cut(part.result.agents[agent.name], rows)
    events = sorted(
        (event for part in parts for event in part.result.events),
        key=lambda event: (event.time, order[event.agent]),
    )
    first = min(parts, key=lambda part: min(order[name] for name in part.names))
    failures = [part.result for part in parts if part.result.failure is not None]
    result = SimulationResult(
        t=first.result.t[:rows].copy(),
        agents=logs,
        events=events,
        wall_time=max(part.result.wall_time for part in parts),
        failure=failures[0].failure if failures else None,
        failed_at=failures[0].failed_at if failures else None,
        mode="sampled",
        rhs_evaluations=sum(part.result.rhs_evaluations for part in parts),
        avoidance=None if first.result.avoidance is None else _merge_avoidance(parts, rows, order),
    )
    graph = scenario.graph
    team = Team(scenario.agents, scenario.options, None, graph)
    members = [team.agents[i].name for i in sorted(team.cooperative)]
    if graph is not None and all(name in logs and logs[name].z is not None for name in members):
        z = np.full((rows, len(team.agents), team.dim), np.nan)
        for i in team.cooperative:
            z[:, i] = logs[team.agents[i].name].z
        edges = edge_arrays(graph, team.index, team.dim)
        coupling = np.empty(rows)
        errors = np.empty((rows, len(graph.edges)))
        for row in range(rows):
            coupling[row], errors[row] = coupling_of(edges, z[row])
        result.team = team_log(
            team,
            logs,
            coupling,
            {edge.key: errors[:, k] for k, edge in enumerate(graph.edges)},
        )
    return result


def _milliseconds(values: list[float]) -> dict[str, float]:
    latency = np.asarray(values) * 1e3
    return {
        "p50_ms": float(np.percentile(latency, 50)),
        "p99_ms": float(np.percentile(latency, 99)),
        "max_ms": float(np.max(latency)),
    }


def _ages(ages: list[int] | None) -> dict[str, Any]:
    """How old the b a law used was, in control samples (realtime; module Part.steering_age)."""
    if not ages:
        return {}
    values = np.asarray(ages)
    arrived = values[values >= 0]
    return {
        "b_age_samples": {
            "same_sample": float(np.mean(values == 0)),
            "mean": float(np.mean(arrived)) if arrived.size else None,
            "max": int(np.max(arrived)) if arrived.size else None,
            "none_yet": int(np.sum(values < 0)),
        }
    }


def network_statistics(parts: list[Part]) -> dict[str, Any]:
    """Summary entry ``network``: per edge ``sender->receiver`` and per agent.

    An edge is a hosted agent's law reading a neighbour's z (``/z``), its
    steering vector (``/b``, wheeled members under the one-hop law) or its
    pose (``/pose``, with avoidance). Latency is arrival minus send time on
    the wall clock (one clock on one machine; several machines need
    synchronised clocks).
    """
    edges: dict[str, Any] = {}
    agents: dict[str, Any] = {}
    for part in parts:
        for name in part.names:
            agents[name] = {"samples": part.steps, "deadline_misses": part.deadline_misses}
            agents[name]["deadline_miss_ratio"] = part.deadline_misses / max(part.steps, 1)
        for key, values in part.latency.items():
            sender, kind = key.rsplit("/", 1)
            readers = (
                [n for n, heard in part.listened.items() if sender in heard]
                if kind in ("z", "b")
                else part.names
            )
            for reader in readers:
                edges[f"{sender}->{reader}/{kind}"] = {
                    "received": len(values),
                    "lost": int(part.lost.get(key, 0)),
                    "first_sequence": int(part.first.get(key, 0)),
                    **_milliseconds(values),
                    **(_ages(part.steering_age.get(sender)) if kind == "b" else {}),
                }
    return {"edges": dict(sorted(edges.items())), "agents": agents}
