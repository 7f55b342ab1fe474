"""Collision geometry and distances: shapes, signed-distance backends, broad phase.

- :mod:`.distance`: :class:`Shape`, :class:`DistanceResult`, the
  :class:`DistanceBackend` interface and :func:`make_backend`;
- :mod:`.coal_` (default) and :mod:`.fcl_`: the two backends;
- :mod:`.broadphase`: candidate agent pairs and piece pairs.
"""

from .broadphase import candidate_pairs, piece_pairs
from .distance import DEFAULT_BACKEND, DistanceBackend, DistanceResult, Shape, make_backend

__all__ = [
    "DEFAULT_BACKEND",
    "DistanceBackend",
    "DistanceResult",
    "Shape",
    "candidate_pairs",
    "make_backend",
    "piece_pairs",
]
