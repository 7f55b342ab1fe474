"""The local engine: a pool of worker processes, each importing nhpbc once.

Each worker is a spawned process that takes one run at a time over its own
pipe, so the pool always knows which run a worker holds and since when. A
run that outlives the sweep's ``timeout`` by the grace period
(:func:`hard_deadline`) is a run that hangs somewhere the wall-clock guard
cannot see (inside compiled code): its worker is killed, the run becomes a
``timeout`` row and a fresh worker takes its place. A worker that dies (a
crash in compiled code) gives an ``error`` row in the same way. Workers
ignore Ctrl-C: the process that owns the output folder stops them, after it
has saved the finished rows.
"""

from __future__ import annotations

import multiprocessing
import os
import signal
import time
from collections import deque
from collections.abc import Callable, Generator, Iterable
from multiprocessing.connection import Connection, wait
from typing import Any

from .task import TaskOutcome, run_task

#: Time a worker gets to stop when asked to at the end [s].
_STOP_GRACE = 5.0
#: What a worker sends when it starts a run: its clock starts then, not when the run was
#: sent (a fresh worker spends seconds importing nhpbc first).
_STARTED = "started"


def hard_deadline(timeout: float | None) -> float | None:
    """Wall-clock time after which a run's worker is killed [s]: timeout + max(5 s, timeout / 2)."""
    if timeout is None:
        return None
    return timeout + max(5.0, 0.5 * timeout)


def _worker(connection: Connection, runner: Callable[[Any], TaskOutcome]) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent decides when to stop
    while True:
        try:
            task = connection.recv()
        except (EOFError, OSError):
            return
        if task is None:
            return
        connection.send(_STARTED)
        connection.send(runner(task))


class _Slot:
    """One worker process and the run it holds."""

    def __init__(self, context: Any, runner: Callable[[Any], TaskOutcome]) -> None:
        self.connection, child = context.Pipe(duplex=True)
        self.process = context.Process(target=_worker, args=(child, runner), daemon=True)
        self.process.start()
        child.close()
        self.task: Any = None
        self.started: float | None = None  # when the worker began the run

    def stop(self, kill: bool = False) -> None:
        if self.process.is_alive() and not kill:
            try:
                self.connection.send(None)
            except (OSError, ValueError):
                kill = True
            self.process.join(_STOP_GRACE)
        if self.process.is_alive():
            self.process.kill()
        self.process.join(_STOP_GRACE)
        self.connection.close()


def local_outcomes(
    tasks: Iterable[Any],
    workers: int,
    runner: Callable[[Any], TaskOutcome] = run_task,
) -> Generator[tuple[Any, TaskOutcome], None, None]:
    """Run ``tasks`` on ``workers`` processes; yield (task, outcome) as runs finish.

    Every worker is stopped when the generator ends, is closed or is
    interrupted (KeyboardInterrupt).
    """
    context = multiprocessing.get_context("spawn")
    queue = deque(tasks)
    slots: list[_Slot] = []
    # One thread per worker for numpy's BLAS: the workers are the parallelism.
    saved = {k: os.environ.get(k) for k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS")}
    finished = False
    try:
        for key in saved:
            os.environ.setdefault(key, "1")
        slots = [_Slot(context, runner) for _ in range(min(workers, len(queue)))]
        while queue or any(s.task is not None for s in slots):
            for slot in slots:
                if slot.task is None and queue:
                    slot.task, slot.started = queue.popleft(), None
                    slot.connection.send(slot.task)
            busy = [s for s in slots if s.task is not None]
            deadlines = [
                s.started + d
                for s in busy
                if s.started is not None and (d := hard_deadline(s.task.timeout)) is not None
            ]
            wait_for = max(0.0, min(deadlines) - time.monotonic()) if deadlines else None
            ready = wait([s.connection for s in busy], timeout=wait_for)
            for slot in busy:
                task, outcome = slot.task, None
                if slot.connection in ready:
                    try:
                        outcome = slot.connection.recv()
                        if outcome == _STARTED:
                            slot.started, outcome = time.monotonic(), None
                            continue
                    except (EOFError, OSError):
                        slot.process.join(_STOP_GRACE)
                        code = slot.process.exitcode
                        outcome = TaskOutcome(
                            task.run_id,
                            "error",
                            1,
                            time.monotonic() - (slot.started or time.monotonic()),
                            f"the worker process died (exit code {code})",
                        )
                else:
                    limit = hard_deadline(task.timeout)
                    if slot.started is None:
                        continue
                    elapsed = time.monotonic() - slot.started
                    if limit is not None and elapsed >= limit:
                        outcome = TaskOutcome(
                            task.run_id,
                            "timeout",
                            1,
                            elapsed,
                            f"timeout: no result after {elapsed:.3g} s "
                            f"(timeout {task.timeout:g} s), "
                            "so the worker was stopped",
                        )
                if outcome is None:
                    continue
                slot.task = None
                if slot.connection not in ready or not slot.process.is_alive():
                    slot.stop(kill=True)  # hung or dead: a fresh worker takes its place
                    slots.remove(slot)
                    if len(queue) > len([s for s in slots if s.task is None]):
                        slots.append(_Slot(context, runner))
                yield task, outcome
        finished = True
    finally:
        for slot in slots:
            slot.stop(kill=not finished)
        for key, value in saved.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value
