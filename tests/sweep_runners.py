"""Worker functions for tests/test_sweeps.py: importable by spawned workers (tests/ is on sys.path).

The run's scenario ``description`` says what the worker does: ``hang``
sleeps far beyond any timeout (a run stuck where the wall-clock guard cannot
see it), ``crash`` ends the worker process at once (a crash in compiled
code), anything else runs the scenario.
"""

import os
import time

from nhpbc.sweeps.task import run_task


def misbehaving(task):
    what = task.data.get("description")
    if what == "hang":
        time.sleep(600)
    if what == "crash":
        os._exit(3)
    return run_task(task)
