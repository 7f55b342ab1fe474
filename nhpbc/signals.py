"""Holding SIGINT and SIGTERM over a block of code, for clean stops.

Python raises Ctrl-C as KeyboardInterrupt at the next bytecode, and nhpbc
raises SIGTERM the same way (:class:`nhpbc.cli.Terminated`), so that every
clean-up path runs. Raised in the wrong place, such an exception is lost or
changed: inside a callback or a destructor Python prints "Exception ignored"
and goes on, inside ``zipfile`` it becomes a ValueError, inside the import
of a compiled module an ImportError. :func:`deferred_signals` holds them over
such a block and raises them when it ends. This module imports nothing
heavy, so the command line can use it before it loads anything else.
"""

from __future__ import annotations

import os
import signal
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any


@contextmanager
def deferred_signals(until: str = "the files being written are complete") -> Iterator[None]:
    """Hold SIGINT and SIGTERM until the block ends, then deliver them.

    A signal raised as an exception in the middle of a write can land in
    library code that swallows it (a callback, a destructor: Python prints
    "Exception ignored" and goes on). Held to the end of the block, it is
    raised at a known place, where the staging folder is removed. Outside the
    main thread signals cannot be held, and the block runs as it is. The
    same holds for the import of a compiled module, whose initialisation
    turns an exception raised inside it into an ImportError.

    Args:
        until: what the block completes, for the message shown at a signal.
    """
    pending: list[int] = []  # signal numbers
    kinds = (signal.SIGINT, signal.SIGTERM)
    previous: dict[int, Any] = {}

    def deliver(kind: int) -> None:
        handler = previous[kind]
        if callable(handler):
            handler(kind, None)  # Ctrl-C: KeyboardInterrupt; nhpbc's SIGTERM: Terminated
        elif handler == signal.SIG_DFL:
            os.kill(os.getpid(), kind)

    def hold(kind: int, frame: Any) -> None:
        if pending:  # a second signal: the user insists, stop now
            for each, handler in previous.items():
                signal.signal(each, handler)
            deliver(kind)
            return
        pending.append(kind)
        print(
            f"nhpbc: stopping once {until} (send it again to stop at once)",
            file=sys.stderr,
            flush=True,
        )

    try:
        for kind in kinds:
            previous[kind] = signal.signal(kind, hold)
    except ValueError:  # not the main thread
        yield
        return
    try:
        yield
    finally:
        for held, handler in previous.items():
            signal.signal(held, handler)
        if pending:
            deliver(pending[0])
