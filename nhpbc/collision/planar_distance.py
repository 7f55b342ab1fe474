r"""Closed-form distances between the pieces of wheeled bases, for many piece pairs at once.

The narrow phase of :class:`~nhpbc.collision.avoidance.Avoidance` for
agents whose pieces are rigidly attached to a base that moves in the plane
(:class:`~nhpbc.collision.geometry.PlanarBodyGeometry`). Most pieces of such
a base are of three kinds, each with an exact distance that needs no
iteration (docs/theory.md §10.7):

- a *vertical prism*: a box with one axis vertical, or a cylinder with a
  vertical axis. It is F × [z₀, z₁] with F a footprint in the plane, a
  rectangle rounded by a radius m (m = 0 for a box; a disc is a rectangle of
  zero size rounded by the cylinder's radius);
- a *lying cylinder*, axis horizontal, centre at height z_c: its projection
  on the plane is a rectangle, and its cross-section at z_c *is* that
  rectangle;
- a *sphere*: a point rounded by its radius.

Exact distances follow from two facts. The distance between two convex sets
is at least the distance between their projections on the plane; when some
height z* has both cross-sections equal to the projections (a prism's whole
range, a lying cylinder's z_c), it is equal to it. And for two vertical
prisms the Minkowski difference is a prism too, so
ρ = √(ρ_F² + Δz²) with ρ_F the footprints' distance and Δz the gap of the
height intervals. A sphere against any of the three is a point-to-shape
distance minus its radius. Between two separated convex polygons (the
rectangles, rounding removed) the distance is attained at a vertex of one of
them: eight clamped point-to-rectangle projections give it, with both
witness points; separation is decided by the separating-axis test on the
four rectangle axes.

Pairs outside these cases (a lying cylinder against a prism that does not
contain its axis height, a piece of any other shape or orientation) and
overlapping pairs (a signed depth needs EPA) are *not* computed here: they
are returned as unresolved, and the caller asks the distance backend for
them, when their lower bound can still beat the pair's best distance.
``tests/test_planar_distance.py`` checks every case against coal pair by pair
on seeded random poses.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
import numpy.typing as npt

from .geometry import AgentGeometry

Array = npt.NDArray[np.float64]
Index = npt.NDArray[np.int64]

#: Piece kinds.
PRISM, LYING, SPHERE, OTHER = 0, 1, 2, 3

#: |z-component| of an axis below this counts as horizontal, above 1 - this as vertical.
_AXIS_TOLERANCE = 1e-9


class PieceDistances(NamedTuple):
    """Distances of many piece pairs (see :func:`piece_distances`).

    Attributes:
        distance: ρ [M] (NaN where unresolved).
        point_a: witness point on piece a, world [M, 3].
        point_b: witness point on piece b, world [M, 3].
        resolved: the closed form applies and the pieces are separated [M].
        bound: a lower bound of ρ where unresolved [M] (the footprints' or the
            heights' distance; -inf where nothing is known).
    """

    distance: Array
    point_a: Array
    point_b: Array
    resolved: npt.NDArray[np.bool_]
    bound: Array


class PlanarPieces:
    """The pieces of many wheeled bases in their base frames, classified (module docstring).

    Arrays are [B, P] (B bases, P the most pieces of one); padded pieces are
    of kind OTHER (the broad phase never lets them through).
    """

    def __init__(self, geometries: Sequence[AgentGeometry]) -> None:
        """Args: geometries: the bases' PlanarBodyGeometry, in pool row order."""
        count = len(geometries)
        width = max(len(g.pieces) for g in geometries)
        self.kind = np.full((count, width), OTHER, dtype=np.int64)
        self.center = np.zeros((count, width, 3))
        self.axis = np.zeros((count, width, 2))  # e₁ of the footprint rectangle, base frame
        self.axis[..., 0] = 1.0
        self.half = np.zeros((count, width, 2))  # half sizes along e₁, e₂ = ẑ × e₁
        self.rounding = np.zeros((count, width))  # m of the footprint (PRISM) or sphere radius
        self.z_low = np.zeros((count, width))
        self.z_high = np.zeros((count, width))
        for j, geometry in enumerate(geometries):
            for k, piece in enumerate(geometry.pieces):
                R = geometry.local_rotations[k]  # type: ignore[attr-defined]
                t = geometry.local_translations[k]  # type: ignore[attr-defined]
                self.center[j, k] = t
                self._classify(j, k, piece.shape, R, float(t[2]))

    def _classify(self, j: int, k: int, shape: object, R: Array, z: float) -> None:
        kind = getattr(shape, "kind", None)
        vertical = [abs(abs(R[2, c]) - 1.0) < _AXIS_TOLERANCE for c in range(3)]
        if kind == "sphere":
            radius = float(shape.radius)  # type: ignore[attr-defined]
            self.kind[j, k] = SPHERE
            self.rounding[j, k] = radius
            self.z_low[j, k], self.z_high[j, k] = z - radius, z + radius
        elif kind == "box" and any(vertical):
            up = vertical.index(True)
            first, second = [c for c in range(3) if c != up]
            h = np.asarray(shape.half_extents, dtype=float)  # type: ignore[attr-defined]
            e1 = R[:2, first] / np.linalg.norm(R[:2, first])
            e2 = np.array([-e1[1], e1[0]])
            # The second box axis is ±e₂: either sign spans the same rectangle.
            self.kind[j, k] = PRISM
            self.axis[j, k] = e1
            self.half[j, k] = (h[first], h[second])
            self.z_low[j, k], self.z_high[j, k] = z - h[up], z + h[up]
            assert abs(abs(float(R[:2, second] @ e2)) - 1.0) < 1e-6
        elif kind == "cylinder" and vertical[2]:
            half = 0.5 * float(shape.length)  # type: ignore[attr-defined]
            self.kind[j, k] = PRISM
            self.rounding[j, k] = float(shape.radius)  # type: ignore[attr-defined]
            self.z_low[j, k], self.z_high[j, k] = z - half, z + half
        elif kind == "cylinder" and abs(R[2, 2]) < _AXIS_TOLERANCE:
            radius = float(shape.radius)  # type: ignore[attr-defined]
            self.kind[j, k] = LYING
            self.axis[j, k] = R[:2, 2] / np.linalg.norm(R[:2, 2])
            self.half[j, k] = (0.5 * float(shape.length), radius)  # type: ignore[attr-defined]
            self.z_low[j, k], self.z_high[j, k] = z - radius, z + radius

    def place(self, q: Array) -> tuple[Array, Array]:
        """World centres [B, P, 3] and footprint axes e₁ [B, P, 2] at base poses q [B, 3]."""
        c, s = np.cos(q[:, 2]), np.sin(q[:, 2])
        local = self.center
        centers = np.empty_like(local)
        centers[..., 0] = q[:, None, 0] + c[:, None] * local[..., 0] - s[:, None] * local[..., 1]
        centers[..., 1] = q[:, None, 1] + s[:, None] * local[..., 0] + c[:, None] * local[..., 1]
        centers[..., 2] = local[..., 2]
        return centers, self.place_axes(c, s)

    def place_axes(self, c: Array, s: Array) -> Array:
        """World footprint axes e₁ [B, P, 2] for base headings with cos ``c``, sin ``s`` [B]."""
        axis = self.axis
        axes = np.empty_like(axis)
        axes[..., 0] = c[:, None] * axis[..., 0] - s[:, None] * axis[..., 1]
        axes[..., 1] = s[:, None] * axis[..., 0] + c[:, None] * axis[..., 1]
        return axes


def _clamp_to_rectangles(
    points: Array, center: Array, e1: Array, half: Array
) -> tuple[Array, Array]:
    """Nearest points of rectangles [M, 2] to points [M, V, 2], and the distances [M, V]."""
    e2 = np.stack([-e1[:, 1], e1[:, 0]], axis=1)
    offset = points - center[:, None, :]
    u = np.clip(np.einsum("mvi,mi->mv", offset, e1), -half[:, None, 0], half[:, None, 0])
    w = np.clip(np.einsum("mvi,mi->mv", offset, e2), -half[:, None, 1], half[:, None, 1])
    nearest = center[:, None, :] + u[..., None] * e1[:, None, :] + w[..., None] * e2[:, None, :]
    return nearest, np.linalg.norm(points - nearest, axis=2)


def _corners(center: Array, e1: Array, half: Array) -> Array:
    """The four corners of rectangles [M, 2] → [M, 4, 2]."""
    e2 = np.stack([-e1[:, 1], e1[:, 0]], axis=1)
    signs = np.array([[1.0, 1.0], [1.0, -1.0], [-1.0, 1.0], [-1.0, -1.0]])
    a = signs[None, :, 0, None] * (half[:, None, 0, None] * e1[:, None, :])
    b = signs[None, :, 1, None] * (half[:, None, 1, None] * e2[:, None, :])
    return center[:, None, :] + a + b


def _separated(ca: Array, ea: Array, ha: Array, cb: Array, eb: Array, hb: Array) -> Array:
    """Separating-axis test of two rectangles [M] (True: disjoint)."""
    delta = cb - ca
    fa = np.stack([-ea[:, 1], ea[:, 0]], axis=1)
    fb = np.stack([-eb[:, 1], eb[:, 0]], axis=1)
    out = np.zeros(len(ca), dtype=bool)
    for axis in (ea, fa, eb, fb):
        reach_a = ha[:, 0] * np.abs(np.sum(ea * axis, 1)) + ha[:, 1] * np.abs(np.sum(fa * axis, 1))
        reach_b = hb[:, 0] * np.abs(np.sum(eb * axis, 1)) + hb[:, 1] * np.abs(np.sum(fb * axis, 1))
        out |= np.abs(np.sum(delta * axis, 1)) > reach_a + reach_b
    return out


def _rectangle_distance(
    ca: Array, ea: Array, ha: Array, cb: Array, eb: Array, hb: Array
) -> tuple[Array, Array, Array, Array]:
    """Distance of two rectangles [M], their witness points [M, 2] each, and separation [M]."""
    corners_a, corners_b = _corners(ca, ea, ha), _corners(cb, eb, hb)
    near_b, to_b = _clamp_to_rectangles(corners_a, cb, eb, hb)
    near_a, to_a = _clamp_to_rectangles(corners_b, ca, ea, ha)
    both = np.concatenate([to_b, to_a], axis=1)  # [M, 8]
    best = np.argmin(both, axis=1)
    rows = np.arange(len(ca))
    from_a = best < 4
    corner = np.where(from_a, best, best - 4)
    point_a = np.where(from_a[:, None], corners_a[rows, corner], near_a[rows, corner])
    point_b = np.where(from_a[:, None], near_b[rows, corner], corners_b[rows, corner])
    separated = _separated(ca, ea, ha, cb, eb, hb)
    return both[rows, best], point_a, point_b, separated


def piece_distances(
    pieces: PlanarPieces,
    centers: Array,
    axes: Array,
    rows_a: Index,
    k: Index,
    rows_b: Index,
    l: Index,
) -> PieceDistances:
    """Distances of pieces (rows_a[m], k[m]) and (rows_b[m], l[m]) [M] (module docstring).

    Args:
        pieces: the classified pieces.
        centers: world piece centres [B, P, 3] (:meth:`PlanarPieces.place`).
        axes: world footprint axes [B, P, 2].
        rows_a: base of piece a, per pair [M].
        k: piece a's index in its base [M].
        rows_b: base of piece b [M].
        l: piece b's index in its base [M].
    """
    count = len(rows_a)
    distance = np.full(count, np.nan)
    point_a = np.zeros((count, 3))
    point_b = np.zeros((count, 3))
    resolved = np.zeros(count, dtype=bool)
    bound = np.full(count, -np.inf)
    if count == 0:
        return PieceDistances(distance, point_a, point_b, resolved, bound)
    kind_a, kind_b = pieces.kind[rows_a, k], pieces.kind[rows_b, l]
    # Order every pair so that a sphere, if any, is side a (swap back at the end).
    swap = (kind_b == SPHERE) & (kind_a != SPHERE)
    ra, ka = np.where(swap, rows_b, rows_a), np.where(swap, l, k)
    rb, kb = np.where(swap, rows_a, rows_b), np.where(swap, k, l)
    kind_a, kind_b = pieces.kind[ra, ka], pieces.kind[rb, kb]
    ca, cb = centers[ra, ka], centers[rb, kb]
    ea, eb = axes[ra, ka], axes[rb, kb]
    ha, hb = pieces.half[ra, ka], pieces.half[rb, kb]
    ma, mb = pieces.rounding[ra, ka], pieces.rounding[rb, kb]
    za_low, za_high = pieces.z_low[ra, ka], pieces.z_high[ra, ka]
    zb_low, zb_high = pieces.z_low[rb, kb], pieces.z_high[rb, kb]
    rho = np.full(count, np.nan)
    pa = np.zeros((count, 3))
    pb = np.zeros((count, 3))

    # Sphere against sphere, prism or lying cylinder: point to shape, minus the radius.
    sphere = (kind_a == SPHERE) & (kind_b != OTHER)
    if np.any(sphere):
        s = np.flatnonzero(sphere)
        point = ca[s]
        nearest = np.array(cb[s])  # the sphere centre of b, for a sphere b
        prism = kind_b[s] == PRISM
        if np.any(prism):
            p = s[prism]
            flat, _ = _clamp_to_rectangles(point[prism, None, :2], cb[p, :2], eb[p], hb[p])
            flat = flat[:, 0]
            offset = point[prism, :2] - flat
            gap = np.linalg.norm(offset, axis=1)
            reach = np.minimum(gap, mb[p])  # into the rounding
            with np.errstate(invalid="ignore", divide="ignore"):
                unit = np.where(gap[:, None] > 0.0, offset / gap[:, None], 0.0)
            nearest[prism, :2] = flat + reach[:, None] * unit
            nearest[prism, 2] = np.clip(point[prism, 2], zb_low[p], zb_high[p])
        lying = kind_b[s] == LYING
        if np.any(lying):
            p = s[lying]
            e = eb[p]
            offset = point[lying] - cb[p]
            along = np.clip(offset[:, 0] * e[:, 0] + offset[:, 1] * e[:, 1], -hb[p, 0], hb[p, 0])
            radial = offset.copy()
            radial[:, :2] -= (offset[:, 0] * e[:, 0] + offset[:, 1] * e[:, 1])[:, None] * e
            size = np.linalg.norm(radial, axis=1)
            with np.errstate(invalid="ignore", divide="ignore"):
                unit = np.where(size[:, None] > 0.0, radial / size[:, None], 0.0)
            nearest[lying] = (
                cb[p]
                + along[:, None] * np.column_stack([e, np.zeros(len(p))])
                + np.minimum(size, hb[p, 1])[:, None] * unit
            )
        offset = nearest - point
        gap = np.linalg.norm(offset, axis=1)
        inner = np.where(kind_b[s] == SPHERE, mb[s], 0.0)  # b's own radius, for two spheres
        value = gap - ma[s] - inner
        good = (gap > 0.0) & (value > 0.0)
        g = s[good]
        unit = offset[good] / gap[good, None]
        rho[g] = value[good]
        pa[g] = point[good] + ma[g, None] * unit
        pb[g] = nearest[good] - inner[good, None] * unit

    # Prisms and lying cylinders: footprints, and heights where both are full.
    flat = (kind_a != SPHERE) & (kind_a != OTHER) & (kind_b != SPHERE) & (kind_b != OTHER)
    if np.any(flat):
        f = np.flatnonzero(flat)
        full_a_low = np.where(kind_a[f] == PRISM, za_low[f], ca[f, 2])
        full_a_high = np.where(kind_a[f] == PRISM, za_high[f], ca[f, 2])
        full_b_low = np.where(kind_b[f] == PRISM, zb_low[f], cb[f, 2])
        full_b_high = np.where(kind_b[f] == PRISM, zb_high[f], cb[f, 2])
        common_low = np.maximum(full_a_low, full_b_low)
        common_high = np.minimum(full_a_high, full_b_high)
        both_prisms = (kind_a[f] == PRISM) & (kind_b[f] == PRISM)
        level = common_low <= common_high
        core, qa, qb, separated = _rectangle_distance(
            ca[f, :2], ea[f], ha[f], cb[f, :2], eb[f], hb[f]
        )
        footprint = core - ma[f] - mb[f]
        good = separated & (footprint > 0.0) & (level | both_prisms)
        with np.errstate(invalid="ignore", divide="ignore"):
            unit = (qb - qa) / core[:, None]
        # Heights: a common full height, or the facing ends of two stacked prisms.
        z_a = np.where(level, 0.5 * (common_low + common_high), 0.0)
        z_b = z_a.copy()
        above = ~level & (full_b_low > full_a_high)
        below = ~level & (full_a_low > full_b_high)
        z_a = np.where(above, full_a_high, np.where(below, full_a_low, z_a))
        z_b = np.where(above, full_b_low, np.where(below, full_b_high, z_b))
        # Elsewhere the projections' distance still bounds ρ from below.
        # (Only where the projections are apart: a signed depth has no such bound.)
        height_gap = np.maximum(zb_low[f] - za_high[f], za_low[f] - zb_high[f])
        bound[f] = np.maximum(
            np.where(separated & (footprint > 0.0), footprint, -np.inf),
            np.where(height_gap > 0.0, height_gap, -np.inf),
        )
        g = f[good]
        u = unit[good]
        pa[g, :2] = qa[good] + ma[g, None] * u
        pb[g, :2] = qb[good] - mb[g, None] * u
        pa[g, 2], pb[g, 2] = z_a[good], z_b[good]
        rho[g] = np.hypot(footprint[good], z_b[good] - z_a[good])

    ok = np.isfinite(rho)
    resolved[:] = ok
    distance[:] = rho
    point_a[:] = np.where(swap[:, None], pb, pa)
    point_b[:] = np.where(swap[:, None], pa, pb)
    return PieceDistances(distance, point_a, point_b, resolved, bound)
