"""A guard on a run's wall-clock time, fed by the simulator's progress callback.

The simulator calls its ``progress`` callback now and then with the
simulated time (every 200 right-hand-side evaluations in continuous mode,
every 500 control periods in sampled mode). :class:`RunGuard` is such a
callback: it forwards to a progress bar, stops the run with
:class:`WallClockExceeded` once ``integrator.wall_clock_limit`` has passed,
and warns once, on stderr, when the pace of the run projects more than an
hour to go (a stiff model on an explicit integrator, a step size that
collapses), so that no run is a silent hang.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from typing import TextIO

from ..exceptions import NhpbcError

#: Wall-clock time before the pace of a run is judged [s].
WARN_AFTER = 10.0
#: Projected remaining wall-clock time above which the run is called slow [s].
SLOW_REMAINING = 3600.0


class WallClockExceeded(NhpbcError):
    """The run reached its wall-clock limit before the end of the simulated time.

    Attributes:
        t: simulated time reached [s].
        duration: simulated time asked for [s].
        limit: the wall-clock limit [s].
    """

    def __init__(self, t: float, duration: float, limit: float) -> None:
        self.t = t
        self.duration = duration
        self.limit = limit
        super().__init__(
            f"unfinished: integrator.wall_clock_limit of {limit:g} s reached at t = {t:.4g} s "
            f"of {duration:g} s simulated"
        )


def _duration_text(seconds: float) -> str:
    for unit, size in (("days", 86400.0), ("hours", 3600.0), ("minutes", 60.0)):
        if seconds >= 2 * size:
            return f"{seconds / size:.3g} {unit}"
    return f"{seconds:.3g} s"


class RunGuard:
    """Progress callback that enforces a wall-clock limit and reports a slow pace.

    Args:
        duration: simulated time of the run [s].
        limit: wall-clock limit [s], or None for none.
        progress: a further callback (a progress bar), or None.
        stream: where the slow-pace warning goes.
        clock: the wall clock (a parameter for tests).
    """

    def __init__(
        self,
        duration: float,
        limit: float | None = None,
        progress: Callable[[float], None] | None = None,
        stream: TextIO | None = None,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.duration = duration
        self.limit = limit
        self.progress = progress
        self.stream = stream if stream is not None else sys.stderr
        self.clock = clock
        self.start = clock()
        self.warned = False

    def __call__(self, t: float) -> None:
        """Take the simulated time ``t`` [s]; raise once the limit has passed."""
        if self.progress is not None:
            self.progress(t)
        elapsed = self.clock() - self.start
        if self.limit is not None and elapsed > self.limit and t < self.duration:
            raise WallClockExceeded(float(t), self.duration, self.limit)
        if self.warned or elapsed < WARN_AFTER or t >= self.duration:
            return
        pace = t / elapsed  # simulated seconds per wall-clock second
        remaining = (self.duration - t) / pace if pace > 0 else float("inf")
        if remaining > SLOW_REMAINING:
            self.warned = True
            projected = "for ever" if pace <= 0 else f"about {_duration_text(remaining)} more"
            print(
                f"nhpbc: warning: slow run: t = {t:.3g} s of {self.duration:g} s after "
                f"{elapsed:.0f} s, {projected} at this pace; a stiff model (a small mass or "
                "inertia, large gains) slows an explicit integrator: try integrator.method: "
                "Radau, or stop the run after a set time with integrator.wall_clock_limit",
                file=self.stream,
                flush=True,
            )
