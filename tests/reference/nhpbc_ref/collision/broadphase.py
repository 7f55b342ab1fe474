"""Broad phase: which agents (and which of their pieces) are close enough to need a distance.

Each agent i is enclosed in a sphere of centre ``c_i`` and radius ``r_i`` and
has an influence distance ``rho_i`` (the APF's ρ0: beyond it no repulsion
acts). A pair needs a narrow-phase distance when its spheres' surface gap is
within the larger of the two influence distances::

    ||c_i - c_j|| - r_i - r_j <= max(rho_i, rho_j)

Every pair meeting it is a candidate; the narrow phase decides.

Methods (``benchmarks/bench_distance.py`` measures them):

- ``"kdtree"`` (default): scipy's cKDTree, ``query_pairs`` at the
  conservative radius ``2 r_max + rho_max``, then the exact test above,
  vectorised. O(N log N) per step at bounded density.
- ``"fcl"``: python-fcl's DynamicAABBTreeCollisionManager on spheres
  inflated by ``rho_max / 2``, then the same exact test. Same complexity, but
  each overlapping pair costs a Python callback: 3-14x slower (measured).
- ``"brute"``: all N (N - 1) / 2 pairs in numpy, the O(N²) reference.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
import numpy.typing as npt

from ..exceptions import ConfigurationError, NotFound, ShapeError

BroadPhaseMethod = Literal["kdtree", "fcl", "brute"]

#: Methods accepted by :func:`candidate_pairs`.
METHODS = ("kdtree", "fcl", "brute")

#: Method used when none is named: fastest measured for N = 10 ... 10000
#: (0.07 ms at 10, 5.9 ms at 10000 agents; time grows like N^1.07).
DEFAULT_METHOD: BroadPhaseMethod = "kdtree"


def candidate_pairs(
    centers: npt.ArrayLike,
    radii: npt.ArrayLike,
    influence: npt.ArrayLike,
    method: BroadPhaseMethod = DEFAULT_METHOD,
) -> npt.NDArray[np.int64]:
    """Agent pairs whose bounding spheres are within influence distance.

    Args:
        centers: bounding-sphere centres [m], shape (N, 3) (or (N, 2) in the plane).
        radii: bounding-sphere radii [m], shape (N,).
        influence: influence distance per agent [m], shape (N,), or a scalar.
        method: ``"kdtree"``, ``"fcl"`` or ``"brute"`` (see the module docstring).

    Returns:
        Pairs (i, j) with i < j, sorted lexicographically, shape (P, 2).

    Raises:
        ShapeError: the arrays do not match.
        ConfigurationError: a radius or influence distance is negative.
        NotFound: unknown method.
    """
    c, r, rho = _check(centers, radii, influence)
    if len(c) < 2:
        return np.empty((0, 2), dtype=np.int64)
    if method == "kdtree":
        pairs = _kdtree_pairs(c, r, rho)
    elif method == "fcl":
        pairs = _fcl_pairs(c, r, rho)
    elif method == "brute":
        i, j = np.triu_indices(len(c), k=1)
        pairs = np.column_stack([i, j])
    else:
        raise NotFound("method", "broad-phase method", str(method), METHODS)
    pairs = _keep_close(pairs, c, r, rho)
    order = np.lexsort((pairs[:, 1], pairs[:, 0]))
    return pairs[order]


def piece_pairs(
    centers_a: npt.ArrayLike,
    radii_a: npt.ArrayLike,
    centers_b: npt.ArrayLike,
    radii_b: npt.ArrayLike,
    influence: float,
) -> npt.NDArray[np.int64]:
    """Pieces of agent a and of agent b whose bounding spheres are within ``influence``.

    All pairs are tested at once (an agent has a handful of pieces: a
    tree would cost more than it saves).

    Args:
        centers_a: world centres of a's piece spheres [m], shape (K_a, 3).
        radii_a: their radii [m], shape (K_a,).
        centers_b: world centres of b's piece spheres [m], shape (K_b, 3).
        radii_b: their radii [m], shape (K_b,).
        influence: influence distance of the pair [m] (``max(rho_a, rho_b)``).

    Returns:
        Pairs (piece of a, piece of b), sorted lexicographically, shape (Q, 2).
    """
    c_a, r_a, _ = _check(centers_a, radii_a, 0.0, "a")
    c_b, r_b, _ = _check(centers_b, radii_b, 0.0, "b")
    if c_a.shape[1] != c_b.shape[1]:
        raise ShapeError("centers_b", (len(c_b), c_a.shape[1]), c_b.shape)
    if not influence >= 0.0:
        raise ConfigurationError("influence", f"must be >= 0, got {influence}")
    gap = np.linalg.norm(c_a[:, None, :] - c_b[None, :, :], axis=2) - r_a[:, None] - r_b[None, :]
    i, j = np.nonzero(gap <= influence)  # row-major: already sorted
    return np.column_stack([i, j]).astype(np.int64)


def _check(
    centers: npt.ArrayLike, radii: npt.ArrayLike, influence: npt.ArrayLike, suffix: str = ""
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """Validated centres (N, d), radii (N,) and influence distances (N,)."""
    tag = f"_{suffix}" if suffix else ""
    c = np.asarray(centers, dtype=float)
    if c.ndim == 1 and c.size == 0:
        c = c.reshape(0, 3)
    if c.ndim != 2 or c.shape[1] not in (2, 3):
        raise ShapeError(f"centers{tag}", (-1, 3), c.shape)
    r = np.asarray(radii, dtype=float).reshape(-1) if np.ndim(radii) else np.full(len(c), radii)
    if r.shape != (len(c),):
        raise ShapeError(f"radii{tag}", (len(c),), r.shape)
    rho = (
        np.broadcast_to(np.asarray(influence, dtype=float), (len(c),))
        if np.ndim(influence) == 0
        else np.asarray(influence, dtype=float)
    )
    if rho.shape != (len(c),):
        raise ShapeError("influence", (len(c),), rho.shape)
    if len(c) and (not np.all(r >= 0.0) or not np.all(rho >= 0.0)):
        raise ConfigurationError(
            f"radii{tag}" if not np.all(r >= 0.0) else "influence", "must be >= 0 and not NaN"
        )
    if not np.all(np.isfinite(c)):
        raise ConfigurationError(f"centers{tag}", "must be finite")
    return c, r, rho


def _keep_close(
    pairs: npt.NDArray[np.int64],
    c: npt.NDArray[np.float64],
    r: npt.NDArray[np.float64],
    rho: npt.NDArray[np.float64],
) -> npt.NDArray[np.int64]:
    """The pairs meeting the exact candidate test of the module docstring."""
    i, j = pairs[:, 0], pairs[:, 1]
    gap = np.linalg.norm(c[i] - c[j], axis=1) - r[i] - r[j]
    return pairs[gap <= np.maximum(rho[i], rho[j])].astype(np.int64, copy=False)


def _kdtree_pairs(
    c: npt.NDArray[np.float64], r: npt.NDArray[np.float64], rho: npt.NDArray[np.float64]
) -> npt.NDArray[np.int64]:
    """Superset of the candidates: centres within 2 r_max + rho_max (i < j)."""
    from scipy.spatial import cKDTree

    reach = 2.0 * float(r.max()) + float(rho.max())
    return cKDTree(c).query_pairs(reach, output_type="ndarray").astype(np.int64)


def _fcl_pairs(
    c: npt.NDArray[np.float64], r: npt.NDArray[np.float64], rho: npt.NDArray[np.float64]
) -> npt.NDArray[np.int64]:
    """Superset of the candidates from FCL's dynamic AABB tree on inflated spheres.

    Spheres of radius ``r_i + rho_max / 2`` overlap exactly when the gap is
    at most rho_max; FCL compares their AABBs, which over-approximate them.
    """
    import fcl

    inflate = 0.5 * float(rho.max())
    points = np.zeros((len(c), 3))
    points[:, : c.shape[1]] = c
    spheres = [fcl.Sphere(float(r[k]) + inflate) for k in range(len(c))]
    objects = [
        fcl.CollisionObject(s, fcl.Transform(p)) for s, p in zip(spheres, points, strict=True)
    ]
    manager = fcl.DynamicAABBTreeCollisionManager()
    manager.registerObjects(objects)
    manager.setup()
    # The callback receives fresh wrappers of the collision objects, but the
    # contacts it records name the original geometries: index by those.
    index = {id(sphere): k for k, sphere in enumerate(spheres)}
    request = fcl.CollisionRequest(num_max_contacts=len(c) * len(c), enable_contact=False)
    data = fcl.CollisionData(request=request)
    manager.collide(data, fcl.defaultCollisionCallback)
    if not data.result.contacts:
        return np.empty((0, 2), dtype=np.int64)
    found = [(index[id(contact.o1)], index[id(contact.o2)]) for contact in data.result.contacts]
    pairs = np.sort(np.array(found, dtype=np.int64), axis=1)
    return np.unique(pairs, axis=0)
