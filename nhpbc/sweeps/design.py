"""Designs of a sweep: which parameter values each run takes.

A parameter's domain is either a list of values (``values`` or ``range``)
or an interval (``random: {uniform: [lo, hi]}``).

- ``grid``: every combination of the value lists (an interval has no grid:
  use ``random`` or ``lhs``); the first parameter varies slowest.
- ``random``: ``samples`` independent draws; a value list is drawn from
  uniformly, an interval uniformly.
- ``lhs``: a Latin hypercube of ``samples`` points: each parameter's range
  is cut into ``samples`` equal strata and every stratum is used once, in
  an order shuffled per parameter (McKay, Beckman & Conover 1979); a value
  list is indexed by the stratified number.

Draws use ``numpy.random.default_rng(seed)``, so a design is the same on
every machine and every call (which is what makes a sweep resumable).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np


class Domain(NamedTuple):
    """Values a parameter takes: a list (``values``) or an interval (``low``, ``high``)."""

    values: list[Any] | None = None
    low: float = 0.0
    high: float = 0.0


def run_count(design: str, domains: Sequence[Domain], samples: int | None) -> int:
    """How many points ``design`` makes (computed without making them)."""
    if design == "grid":
        return math.prod(len(d.values or ()) for d in domains)
    return int(samples or 0)


def design_points(
    design: str, domains: Sequence[Domain], samples: int | None, seed: int
) -> list[tuple[Any, ...]]:
    """The points of the design: one tuple of values per run, in parameter order."""
    if design == "grid":
        return list(itertools.product(*[d.values or () for d in domains]))
    count = int(samples or 0)
    rng = np.random.default_rng(seed)
    columns: list[list[Any]] = []
    for domain in domains:
        if design == "lhs":
            u = (rng.permutation(count) + rng.random(count)) / count
        else:
            u = rng.random(count)
        if domain.values is not None:
            picks = np.minimum((u * len(domain.values)).astype(int), len(domain.values) - 1)
            columns.append([domain.values[int(k)] for k in picks])
        else:
            columns.append([float(domain.low + x * (domain.high - domain.low)) for x in u])
    return list(zip(*columns, strict=True))
