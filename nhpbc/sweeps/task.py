"""One run of a sweep, as a worker process executes it (local pool or Ray).

:func:`run_task` builds the run's scenario, simulates it with the sweep's
per-run wall-clock limit and returns a :class:`TaskOutcome`; it never
raises for what a run does. Status of a row:

- ``ok``: the run finished and every agent with a goal converged (exit code 0);
- ``failed``: it finished, but an agent stalled, did not finish, diverged or
  collided (exit code 1, as ``nhpbc run``);
- ``invalid``: the values make the scenario invalid; ``error`` says why (2);
- ``timeout``: it reached the sweep's ``timeout`` (1);
- ``error``: it raised (a bug, or a failure of the integrator); ``error``
  holds the exception (1).

The worker writes nothing: the summary (and, with ``--keep trajectories``,
the arrays) go back to the process that owns the output folder, so a run on
a remote Ray node needs no shared file system.
"""

from __future__ import annotations

import time
import traceback
from typing import Any, NamedTuple

#: Row statuses, in the order the progress bar counts them.
ROW_STATUSES = ("ok", "failed", "invalid", "timeout", "error")
#: Row statuses that a resumed sweep keeps; ``timeout`` and ``error`` rows run again.
FINAL_STATUSES = ("ok", "failed", "invalid")


class TaskOutcome(NamedTuple):
    """What a worker sends back for one run."""

    run_id: str
    status: str
    exit_code: int
    wall_time_s: float
    error: str | None = None
    summary: dict[str, Any] | None = None
    arrays: dict[str, Any] | None = None


def run_task(task: Any) -> TaskOutcome:
    """Build, simulate and summarise one run of a sweep (a :class:`~nhpbc.sweeps.spec.Task`)."""
    import copy

    from ..exceptions import NhpbcError
    from ..io.results import json_safe, trajectory_arrays
    from ..io.run_guard import WallClockExceeded
    from ..io.run_scenario import run_scenario
    from ..io.scenario import scenario_from_dict

    start = time.perf_counter()

    def outcome(status: str, code: int, error: str | None = None, **more: Any) -> TaskOutcome:
        return TaskOutcome(task.run_id, status, code, time.perf_counter() - start, error, **more)

    try:
        scenario = scenario_from_dict(copy.deepcopy(task.data), task.base_dir)
    except NhpbcError as error:
        return outcome("invalid", 2, str(error))
    except Exception as error:  # a bug while building: a row, not the end of the sweep
        return outcome("error", 1, _describe(error))
    try:
        result, summary = run_scenario(scenario, wall_clock_limit=task.timeout)
    except WallClockExceeded as error:
        return outcome("timeout", 1, str(error))
    except NhpbcError as error:
        return outcome("error", 1, str(error))
    except Exception as error:
        return outcome("error", 1, _describe(error))
    summary = json_safe({"scenario": scenario.name, "run_id": task.run_id, **summary})
    arrays = trajectory_arrays(result) if task.keep_trajectories else None
    status = "ok" if summary["exit_code"] == 0 else "failed"
    failure = summary.get("failure")
    return outcome(status, int(summary["exit_code"]), failure, summary=summary, arrays=arrays)


def _describe(error: BaseException) -> str:
    """The exception and the line of nhpbc it came from (a row's ``error``)."""
    frames = traceback.extract_tb(error.__traceback__)
    ours = [f for f in frames if "nhpbc" in f.filename] or frames
    where = f" at {ours[-1].filename.rsplit('/', 1)[-1]}:{ours[-1].lineno}" if ours else ""
    return f"{type(error).__name__}: {error}{where}"
