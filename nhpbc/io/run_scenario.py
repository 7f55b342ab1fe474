"""Simulate a built scenario and summarise it, as one function (each run of a sweep).

:func:`run_scenario` does what ``nhpbc run`` does between loading a scenario
and writing its folder (``nhpbc.cli._run`` calls :func:`simulate_scenario` and :func:`tolerances_of`
too, and adds the progress bar and the output folder): a
start state already beyond the simulator's bounds is a run that diverged at
t = 0, the wall-clock limit is enforced by
:class:`~nhpbc.io.run_guard.RunGuard`, and the result is summarised with the
scenario's tolerances (:func:`~nhpbc.simulation.analysis.summarize`).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple

from .. import simulation
from ..simulation.analysis import Tolerances, summarize
from ..simulation.result import SimulationResult
from .limits import start_state_problem
from .run_guard import RunGuard
from .start_result import is_empty, start_only_result


class RunOutcome(NamedTuple):
    """A simulated and summarised run."""

    result: SimulationResult
    summary: dict[str, Any]


def tolerances_of(scenario: Any) -> Tolerances:
    """The scenario's ``tolerances:`` as :func:`~nhpbc.simulation.analysis.summarize` takes them."""
    tol = scenario.tolerances
    return Tolerances(
        position=tol.position,
        orientation=tol.orientation,
        settle_position=tol.settle_position,
        rest_speed=tol.rest_speed,
        edge=tol.edge,
    )


def simulate_scenario(
    scenario: Any, limit: float | None, progress: Callable[[float], None] | None = None
) -> SimulationResult:
    """The run of ``scenario``: its agents, graph, avoidance and network, under a wall-clock limit.

    A start state beyond the simulator's bounds, or a run that fails before
    its first logged sample, is a run that diverged at t = 0.

    Raises:
        WallClockExceeded: the run reached ``limit`` [s] (None: no limit).
    """
    mode = "continuous" if scenario.options.control_rate is None else "sampled"
    beyond = start_state_problem(scenario.agents, scenario.options)
    if beyond is not None:
        # Already beyond max_position / max_velocity: diverged at t = 0, nothing to integrate.
        return start_only_result(scenario.agents, beyond, mode)
    guard = RunGuard(scenario.options.duration, limit, progress)
    # Looked up at call time, so that a test may replace nhpbc.simulation.simulate.
    result = simulation.simulate(
        scenario.agents,
        scenario.options,
        progress=guard,
        graph=scenario.graph,
        avoidance=scenario.avoidance,
        network=scenario.network,
    )
    if is_empty(result):
        # Failed before the first logged sample: a run diverged at t = 0.
        result = start_only_result(
            scenario.agents,
            result.failure or "no sample could be logged",
            result.mode,
            result.wall_time,
            result.rhs_evaluations,
        )
    return result


def run_scenario(
    scenario: Any,
    wall_clock_limit: float | None = None,
    progress: Callable[[float], None] | None = None,
) -> RunOutcome:
    """Simulate ``scenario`` (a :class:`~nhpbc.io.scenario.Scenario`) and summarise it.

    Args:
        scenario: the built scenario.
        wall_clock_limit: stop after this many seconds [s]; None: the
            scenario's ``integrator.wall_clock_limit``.
        progress: called with the simulated time [s] now and then.

    Raises:
        WallClockExceeded: the run reached its wall-clock limit.
    """
    limit = wall_clock_limit
    if limit is None:
        limit = scenario.spec.integrator.wall_clock_limit
    result = simulate_scenario(scenario, limit, progress)
    summary = summarize(scenario.agents, result, scenario.options.duration, tolerances_of(scenario))
    return RunOutcome(result, summary)
