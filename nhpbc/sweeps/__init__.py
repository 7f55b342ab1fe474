"""Sweeps: many runs of a scenario, in parallel, into one table (``nhpbc sweep``).

A sweep file varies values of a base scenario (:mod:`nhpbc.sweeps.spec`,
paths :mod:`nhpbc.sweeps.paths`, designs :mod:`nhpbc.sweeps.design`); the
runs go to a local process pool (:mod:`nhpbc.sweeps.local`) or to Ray
(:mod:`nhpbc.sweeps.ray_`), and their rows to a folder that resumes
(:mod:`nhpbc.sweeps.folder`), with figures drawn from the table
(:mod:`nhpbc.sweeps.figures`); :mod:`nhpbc.sweeps.driver` runs a sweep. See docs/sweeps.md.
"""

from .driver import SweepResult, run_sweep, sweep
from .spec import Sweep, load_sweep

__all__ = ["Sweep", "SweepResult", "load_sweep", "run_sweep", "sweep"]
