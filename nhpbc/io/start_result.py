"""The result of a run that is over at t = 0: one logged sample, the start state.

A start state already beyond the simulator's bounds (``max_position``,
``max_velocity``) is a run that has diverged at once, and a run whose very
first evaluation fails (a non-finite input, an integrator that cannot take
its first step) logs nothing. Both are results, not errors: the command
line writes them as a run whose agents are all ``diverged`` at t = 0, with
the reason in ``failure``, and exits with code 1.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from ..simulation.result import AgentLog, SimulationResult


def start_only_result(
    agents: Sequence[Any],
    failure: str,
    mode: str = "continuous",
    wall_time: float = 0.0,
    rhs_evaluations: int = 0,
) -> SimulationResult:
    """One sample at t = 0 per agent: its start q and ν; what was not evaluated is NaN.

    Args:
        agents: the run's :class:`~nhpbc.simulation.Agent` objects.
        failure: why the run is over (``result.failure``).
        mode: "continuous" or "sampled".
        wall_time: wall-clock time spent [s].
        rhs_evaluations: right-hand-side evaluations spent.
    """
    logs = {}
    for agent in agents:
        n, m = int(agent.model.n), int(agent.model.m)
        r = n - int(agent.model.k)
        logs[agent.name] = AgentLog(
            q=np.asarray(agent.q0, dtype=float).reshape(1, n).copy(),
            nu=np.asarray(agent.nu0, dtype=float).reshape(1, r).copy(),
            p_t=np.full((1, r), np.nan),
            p=np.full((1, n), np.nan),
            tau=np.full((1, m), np.nan),
            H_d=np.full(1, np.nan),
            V_d=np.full(1, np.nan),
            branch=np.zeros(1, dtype=np.int64),
            segment=np.zeros(1, dtype=np.int64),
            constraint_residual=np.full(1, np.nan),
            matching_residual=np.full(1, np.nan),
        )
    return SimulationResult(
        t=np.zeros(1),
        agents=logs,
        wall_time=wall_time,
        failure=failure,
        failed_at=0.0,
        mode=mode,
        rhs_evaluations=rhs_evaluations,
    )


def is_empty(result: SimulationResult) -> bool:
    """True when a run logged no sample (its summary cannot be computed)."""
    return result.t.size == 0 or any(log.q.shape[0] == 0 for log in result.agents.values())
