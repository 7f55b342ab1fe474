"""The continuous closed loop: adaptive integration with the guards as terminal events.

The team's closed loop is integrated by :func:`scipy.integrate.solve_ivp`
through the same groups as a sampled run (:class:`~nhpbc.simulation.team.Team`):
each right-hand side evaluates every group's reduced state, its members'
network inputs and τ, and the plant. Every guard of every member is an event
function; when one crosses zero upwards the integration stops there, that
member's law makes its transition, and the integrator restarts in the new
mode, so no step straddles a switch. With avoidance, distances are sensed
at every evaluation; at the points where solve_ivp evaluates the events
(points of the trajectory) the closest approach per pair is kept.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple

import numpy as np
import numpy.typing as npt

from .groups import AgentGroup
from .options import Diverged, ProgressCallback, SimulationOptions, log_rate_of
from .result import SwitchEvent
from .team import Team

Array = npt.NDArray[np.float64]


class Sample(NamedTuple):
    """One logged point of a continuous run."""

    t: float  #: time [s]
    x: Array  #: the team state
    modes: list[Any]  #: every group's modes
    segments: list[npt.NDArray[np.int64]]  #: every group's members' segment counters


class ContinuousRun(NamedTuple):
    """What :func:`run_continuous` returns."""

    groups: list[AgentGroup]
    samples: list[Sample]
    failure: str | None
    failed_at: float | None
    events: list[SwitchEvent]


def log_grid(options: SimulationOptions, rate: float) -> Array:
    """The logged times 0, 1/rate, ..., duration [s] (the duration always included)."""
    count = int(np.floor(options.duration * rate + 1e-9)) + 1
    grid = np.arange(count) / rate
    grid = grid[grid <= options.duration]  # 1/log_rate may round above the duration
    if grid[-1] < options.duration - 1e-12 * max(1.0, options.duration):
        grid = np.append(grid, options.duration)
    return grid


class _Point:
    """The groups evaluated at one (t, x): states, z and guards, each computed once."""

    def __init__(self, team: Team, groups: list[AgentGroup], t: float, x: Array) -> None:
        self.team, self.groups, self.t, self.x = team, groups, t, x
        self.states = [group.evaluate(x) for group in groups]
        self.z = team.cooperative_array(groups, self.states)
        self._guards: dict[int, Array] = {}

    def guard(self, modes: list[Any], g: int, j: int, k: int) -> float:
        if g not in self._guards:
            self._guards[g] = self.groups[g].guards(self.t, self.states[g], modes[g], self.z)
        return float(self._guards[g][j, k])


def run_continuous(
    team: Team, options: SimulationOptions, progress: ProgressCallback | None
) -> ContinuousRun:
    """Integrate the team's closed loop from its initial state (module docstring)."""
    from scipy.integrate import solve_ivp  # sampled runs never import the integrators

    grid = log_grid(options, log_rate_of(options, len(team.agents)))
    groups = team.build_groups(options.batch)
    x = team.initial_state()
    t = 0.0
    start = [group.evaluate(x) for group in groups]
    modes = [group.initial_modes(0.0, state) for group, state in zip(groups, start, strict=True)]
    segments = [np.zeros(len(group), dtype=np.int64) for group in groups]
    events: list[SwitchEvent] = []
    samples: list[Sample] = []
    guard_index = [
        (g, j, k)
        for g, group in enumerate(groups)
        for j in range(len(group))
        for k in range(len(group.guard_names))
    ]
    # solve_ivp calls every event function at the same (t, x) after each
    # step: evaluate the groups once per point. The number of mode changes
    # is part of the key: a restart at the event point must not see the
    # guards of the previous mode.
    cache: dict[str, Any] = {"key": None, "point": None}

    def point(tt: float, xx: Array) -> _Point:
        key = (tt, xx.tobytes(), len(events))
        if cache["key"] != key:
            at = _Point(team, groups, tt, xx)
            if team.avoidance is not None:
                team.sense_groups(groups, at.states, tt, 0.0)  # a point of the trajectory
            cache.update(key=key, point=at)
        return cache["point"]  # type: ignore[no-any-return]

    def make_event(g: int, j: int, k: int) -> Callable[[float, Array], float]:
        def event(tt: float, xx: Array) -> float:
            return point(tt, xx).guard(modes, g, j, k)

        event.terminal = True  # type: ignore[attr-defined]
        event.direction = 1.0  # type: ignore[attr-defined]
        return event

    def divergence(tt: float, xx: Array) -> float:
        # Positive once a coordinate or a reduced velocity leaves its bound.
        return team.bound_excess(groups, point(tt, xx).states)

    divergence.terminal = True  # type: ignore[attr-defined]
    divergence.direction = 1.0  # type: ignore[attr-defined]
    event_functions = [make_event(g, j, k) for g, j, k in guard_index] + [divergence]

    def rhs(tt: float, xx: Array) -> Array:
        if progress is not None and team.evaluations % 200 == 0:
            progress(tt)
        if not np.all(np.isfinite(xx)):
            raise Diverged(tt, "state became non-finite")
        return team.closed_loop(groups, modes, tt, xx)

    next_log = 0
    failure: str | None = None
    failed_at: float | None = None
    while True:
        at = point(t, x)
        for g, group in enumerate(groups):
            modes[g], made = group.settle(t, at.states[g], modes[g], at.z)
            for j, guard, before, after in made:
                segments[g][j] += 1
                events.append(SwitchEvent(float(t), group.agents[j].name, guard, before, after))
        t_eval = grid[next_log:]
        if t_eval.size and t_eval[0] < t:
            t_eval = t_eval[t_eval >= t]
        try:
            solution = solve_ivp(
                rhs,
                (t, options.duration),
                x,
                method=options.method,
                t_eval=t_eval,
                events=event_functions,
                rtol=options.rtol,
                atol=options.atol,
            )
        except Diverged as error:
            # Non-finite values inside a step: keep what was logged before.
            if not samples:
                samples.append(Sample(t, x.copy(), list(modes), [s.copy() for s in segments]))
            failure, failed_at = str(error), error.t
            break
        for k, tk in enumerate(solution.t):
            samples.append(
                Sample(
                    float(tk), solution.y[:, k].copy(), list(modes), [s.copy() for s in segments]
                )
            )
        # With t_eval, solve_ivp returns a list when no log point fell in the segment.
        next_log += len(solution.t)
        if solution.status == -1:
            failure = f"integrator failed: {solution.message}"
            failed_at = float(samples[-1].t if samples else t)
            break
        if solution.status == 0:
            break
        # A terminal event: the earliest one; switch that member's mode.
        t_event, e = min(
            (float(times[0]), e) for e, times in enumerate(solution.t_events) if times.size
        )
        if e == len(guard_index):
            x_end = solution.y_events[e][0]
            samples.append(Sample(t_event, x_end.copy(), list(modes), [s.copy() for s in segments]))
            failure, failed_at = "state left its bounds (max_position / max_velocity)", t_event
            break
        g, j, k = guard_index[e]
        x = solution.y_events[e][0].copy()
        t = t_event
        group = groups[g]
        modes[g], before, after = group.apply(t, point(t, x).states[g], modes[g], j, k)
        segments[g][j] += 1
        events.append(
            SwitchEvent(float(t), group.agents[j].name, group.guard_names[k], before, after)
        )
        if t >= options.duration:
            break
    if progress is not None:
        progress(samples[-1].t if samples else 0.0)
    return ContinuousRun(groups, samples, failure, failed_at, events)
