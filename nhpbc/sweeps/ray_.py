"""The Ray engine: the same runs as Ray tasks, on a local Ray instance or a cluster.

``pip install -e ".[cluster]"`` installs Ray. Without ``--address`` a
local Ray instance is started with ``--workers`` CPUs (and shut down at the
end); with ``--address`` (``ray://host:10001`` or ``auto``) the sweep
connects to a running cluster, whose nodes need nhpbc installed and the
base scenario's files (URDFs) at the same paths. At most one task per CPU
is in flight, so a task's start is close to its submission, and a task
that outlives the hard deadline (:func:`~nhpbc.sweeps.local.hard_deadline`)
plus :data:`START_ALLOWANCE` after its submission (a new Ray worker first
imports nhpbc) is cancelled by force and becomes a ``timeout`` row. Ray reuses its
worker processes, so each imports nhpbc once.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Generator, Iterable
from typing import Any

from ..exceptions import ConfigurationError
from .local import hard_deadline
from .task import TaskOutcome, run_task

#: Time a Ray task may take to start (a new worker imports nhpbc) before its hard deadline [s].
START_ALLOWANCE = 60.0

_INSTALL = 'install the extra: pip install -e ".[cluster]" (or pip install "ray>=2.9")'


def require_ray() -> Any:
    """The ray module, or a ConfigurationError on ``--engine`` saying how to install it."""
    try:
        import ray
    except ImportError as error:
        raise ConfigurationError("--engine", f"ray is not installed ({error})", _INSTALL) from None
    return ray


def ray_outcomes(
    tasks: Iterable[Any],
    workers: int | None,
    address: str | None = None,
    runner: Callable[[Any], TaskOutcome] = run_task,
) -> Generator[tuple[Any, TaskOutcome], None, None]:
    """Run ``tasks`` as Ray tasks; yield (task, outcome) as runs finish."""
    ray = require_ray()
    started = False
    pending = list(tasks)
    pending.reverse()
    flight: dict[Any, tuple[Any, float]] = {}
    try:
        if not ray.is_initialized():
            options: dict[str, Any] = {
                "include_dashboard": False,
                "log_to_driver": False,
                "configure_logging": False,
            }
            if address:
                ray.init(address=address, **options)
            else:
                ray.init(num_cpus=workers or None, **options)
            started = True
        capacity = max(1, int(workers or ray.cluster_resources().get("CPU", 1)))
        remote = ray.remote(num_cpus=1, max_retries=0)(runner)
        while pending or flight:
            while pending and len(flight) < capacity:
                task = pending.pop()
                flight[remote.remote(task)] = (task, time.monotonic())
            deadlines = [
                t0 + d + START_ALLOWANCE
                for task, t0 in flight.values()
                if (d := hard_deadline(task.timeout)) is not None
            ]
            wait_for = max(0.0, min(deadlines) - time.monotonic()) if deadlines else None
            done, _ = ray.wait(list(flight), num_returns=1, timeout=wait_for)
            for ref in done:
                task, t0 = flight.pop(ref)
                try:
                    outcome = ray.get(ref)
                except ray.exceptions.RayError as error:
                    text = str(error).strip().splitlines()
                    outcome = TaskOutcome(
                        task.run_id, "error", 1, time.monotonic() - t0, text[-1] if text else "?"
                    )
                yield task, outcome
            now = time.monotonic()
            for ref, (task, t0) in list(flight.items()):
                limit = hard_deadline(task.timeout)
                if limit is not None and now - t0 >= limit + START_ALLOWANCE:
                    ray.cancel(ref, force=True)
                    del flight[ref]
                    yield (
                        task,
                        TaskOutcome(
                            task.run_id,
                            "timeout",
                            1,
                            now - t0,
                            f"timeout: no result after {now - t0:.3g} s "
                            f"(timeout {task.timeout:g} s),"
                            " so the Ray task was cancelled",
                        ),
                    )
    finally:
        for ref in flight:
            try:
                ray.cancel(ref, force=True)
            except Exception:  # noqa: BLE001  (already finished or gone: nothing to stop)
                pass
        if started:
            ray.shutdown()
