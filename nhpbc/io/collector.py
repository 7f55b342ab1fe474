"""Python's cyclic garbage collector, paused while a scenario is built.

Building a team of N agents allocates hundreds of thousands of small
objects (the parsed YAML, pydantic models, parameter arrays) and no
reference cycles worth collecting; every few hundred allocations the
collector would walk all of them again. Paused, the 1000-robot ring loads
in about half the time (0.6 s instead of 1.2 s of CPU, measured on the
2-core machine). Nothing is lost: what would have been collected is
collected when the pause ends.
"""

from __future__ import annotations

import contextlib
import gc
from collections.abc import Iterator


@contextlib.contextmanager
def collector_paused() -> Iterator[None]:
    """Pause automatic collection inside the block; restore it as it was."""
    enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if enabled:
            gc.enable()
