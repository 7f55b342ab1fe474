"""Closed-loop simulation of agents: continuous (events) or sampled (ZOH).

:func:`simulate` packs the agents into a :class:`~nhpbc.simulation.team.Team`
of groups and runs one of two integrators on it, both through the same
groups and the same log writer (:mod:`nhpbc.simulation.logs`):

- continuous (:mod:`nhpbc.simulation.continuous`): solve_ivp with the
  controllers' guards as terminal events, so no step straddles a switch;
- sampled (:mod:`nhpbc.simulation.sampled`): what a digital controller
  does, sensing, guards and τ at each sample, held over the period (ZOH),
  the plant integrated by classical Runge–Kutta.

Both are deterministic: the same input gives the same output, bit for bit,
on one machine.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any

from ..exceptions import ConfigurationError
from .continuous import run_continuous
from .logs import record_continuous
from .options import (
    BATCH_THRESHOLD,
    LARGE_TEAM,
    LARGE_TEAM_LOG_RATE,
    Agent,
    ProgressCallback,
    SimulationOptions,
    log_rate_of,
)
from .result import SimulationResult
from .sampled import run_sampled
from .team import Team

#: The team of a run (kept under its former name for code that imports it).
_Team = Team

__all__ = [
    "BATCH_THRESHOLD",
    "LARGE_TEAM",
    "LARGE_TEAM_LOG_RATE",
    "Agent",
    "SimulationOptions",
    "log_rate_of",
    "simulate",
]


def simulate(
    agents: Sequence[Agent],
    options: SimulationOptions,
    progress: ProgressCallback | None = None,
    graph: Any = None,
    avoidance: Any = None,
    network: Any = None,
) -> SimulationResult:
    """Simulate the closed loop of every agent.

    Args:
        agents: the robots (their names must be unique).
        options: duration, mode and tolerances.
        progress: called now and then with the simulated time [s].
        graph: the team's :class:`~nhpbc.team.CommunicationGraph`, to log the
            coupling potential V_c, the team Lyapunov function Σ H_d,i + V_c
            and the edge errors (the agents' controllers carry their own
            local views of it).
        avoidance: an :class:`~nhpbc.collision.Avoidance` over the same
            agents, in the same order: distances are sensed before each
            evaluation of the laws (the repulsion of agents that react) and
            logged (``result.avoidance``).
        network: the built ``network:`` section
            (:class:`~nhpbc.io.network_builder.NetworkPlan`): the agents then
            read their neighbours' messages through delayed, lossy links
            (sampled runs only; ``result.network``).

    Returns:
        The logs on the grid ``0, 1/log_rate, ..., duration``. A run whose
        state blows up stops there and says so in ``failure``; it is a
        result, not an exception.
    """
    names = [agent.name for agent in agents]
    if len(set(names)) != len(names):
        raise ConfigurationError("agents", "agent names must be unique")
    if avoidance is not None and list(avoidance.names) != names:
        raise ConfigurationError("avoidance", "the avoidance layer's agents differ from the run's")
    team = Team(agents, options, avoidance, graph, network)
    start = time.perf_counter()
    if network is not None and options.control_rate is None:
        raise ConfigurationError("network", "a simulated network needs a sampled run")
    if options.control_rate is None:
        run = run_continuous(team, options, progress)
        result = record_continuous(team, run)
        failure, failed_at = run.failure, run.failed_at
    else:
        result, failure, failed_at = run_sampled(team, options, progress)
    result.wall_time = time.perf_counter() - start
    result.failure = failure
    result.failed_at = failed_at
    result.mode = "continuous" if options.control_rate is None else "sampled"
    result.rhs_evaluations = team.evaluations
    return result
