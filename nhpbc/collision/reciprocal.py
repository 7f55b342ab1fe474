r"""Reciprocal velocity obstacles over a batch of planar agents (docs/theory.md §10.11).

Our own implementation of the ORCA construction of van den Berg et al.
[vandenBerg2011]_, written once over the agent axis with numpy: for every
agent i and each of its (at most K) nearest neighbours j within a sensing
range, a half-plane of admissible velocities

    ORCA_ij = { v : (v - (v_i + ½ u_ij)) · n_ij ≥ 0 },

where u_ij is the smallest change of the relative velocity v_i - v_j that
takes it out of the truncated velocity obstacle of the two discs (radii
r_i + r_j, time horizon τ) and n_ij its outward normal; every agent takes
half of the avoidance. The safe velocity is the point of the intersection of
the half-planes and the disc ‖v‖ ≤ v_max closest to the preferred velocity
(a two-dimensional linear program, solved incrementally as in RVO2, one
constraint at a time, all agents at once); where the half-planes have no
common point, the velocity that violates the worst of them least is taken
instead (found by bisection on a uniform relaxation).

Nothing here knows about robots: :func:`footprint_radius` gives the disc of
a planar base's collision pieces, and
:class:`~nhpbc.collision.avoidance.Avoidance` turns the safe velocity into a
force of the wheeled law (the shaped reference, docs/theory.md §10.11).
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np
import numpy.typing as npt

Array = npt.NDArray[np.float64]

#: Determinants below this count as parallel lines (RVO2's RVO_EPSILON).
EPSILON = 1e-9


class HalfPlanes(NamedTuple):
    """ORCA half-planes of a batch of agents, padded to K per agent.

    A velocity v satisfies line k of agent i when
    det(direction[i, k], point[i, k] - v) ≤ 0 (v lies on its left).

    Attributes:
        point: a point of each line [N, K, 2] (m/s).
        direction: unit direction of each line [N, K, 2].
        active: the line exists (a neighbour within range) [N, K].
    """

    point: Array
    direction: Array
    active: npt.NDArray[np.bool_]


def _det(a: Array, b: Array) -> Array:
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def _dot(a: Array, b: Array) -> Array:
    return np.sum(a * b, axis=-1)


def footprint_disc(geometry: Any) -> tuple[Array, float]:
    """A disc that holds a planar base's footprint: centre in the base frame [2] (m), radius (m).

    Every piece is replaced by the box that contains it (in the piece's own
    frame), and the boxes' corners are projected onto the base's plane, so
    the disc holds the footprint for every height. The centre is the middle
    of the corners' bounding rectangle (for urdf/diff_drive 5 cm ahead of
    the axle, radius 0.266 m, against 0.309 m about the axle).

    Args:
        geometry: a :class:`~nhpbc.collision.geometry.PlanarBodyGeometry`.
    """
    from .avoidance import _local_box  # the box of a shape, shared with the broad phase

    corners = np.vstack(
        [
            (_local_box(piece.shape) @ geometry.local_rotations[k].T)[:, :2]
            + geometry.local_translations[k][:2]
            for k, piece in enumerate(geometry.pieces)
        ]
    )
    centre = 0.5 * (corners.min(axis=0) + corners.max(axis=0))
    return centre, float(np.max(np.linalg.norm(corners - centre, axis=1)))


def footprint_radius(geometry: Any, centre: npt.ArrayLike = (0.0, 0.0)) -> float:
    """Radius of the smallest disc about ``centre`` (base frame [2], m) that holds the footprint."""
    from .avoidance import _local_box

    c = np.asarray(centre, dtype=float)
    radius = 0.0
    for k, piece in enumerate(geometry.pieces):
        corners = _local_box(piece.shape) @ geometry.local_rotations[k].T
        corners = corners + geometry.local_translations[k]
        radius = max(radius, float(np.max(np.linalg.norm(corners[:, :2] - c, axis=1))))
    return radius


def half_planes(
    position: Array,
    velocity: Array,
    radius: Array,
    horizon: float,
    period: float,
    neighbour_distance: float,
    neighbours: int,
    allowed: npt.NDArray[np.bool_] | None = None,
) -> HalfPlanes:
    """The ORCA half-planes of every agent from its K nearest neighbours (RVO2's construction).

    Args:
        position: disc centres [N, 2] (m).
        velocity: the discs' current velocities [N, 2] (m/s).
        radius: disc radii [N] (m).
        horizon: τ, the time horizon of the velocity obstacles [s].
        period: the control period [s] (the horizon of the construction for
            discs that already overlap).
        neighbour_distance: centres farther apart than this are ignored [m].
        neighbours: K, the most neighbours an agent considers.
        allowed: [N, N], pairs that may be sensed (default: every pair).
    """
    count = position.shape[0]
    rel_p = position[None, :, :] - position[:, None, :]  # p_j - p_i [N, N, 2]
    dist_sq = _dot(rel_p, rel_p)
    within = dist_sq < neighbour_distance**2
    np.fill_diagonal(within, False)
    if allowed is not None:
        within &= allowed
    K = max(1, min(int(neighbours), count - 1))
    key = np.where(within, dist_sq, np.inf)
    order = np.argsort(key, axis=1, kind="stable")[:, :K]  # nearest first [N, K]
    rows = np.arange(count)[:, None]
    active = np.take_along_axis(within, order, axis=1)
    rel_p = rel_p[rows, order]  # [N, K, 2]
    dist_sq = dist_sq[rows, order]
    rel_v = velocity[:, None, :] - velocity[order]  # v_i - v_j
    R = radius[:, None] + radius[order]
    R_sq = R * R
    inv_tau = 1.0 / horizon
    # Not colliding: the truncated cone of relative velocities that collide within τ.
    w = rel_v - inv_tau * rel_p
    w_sq = _dot(w, w)
    dot1 = _dot(w, rel_p)
    on_circle = (dot1 < 0.0) & (dot1 * dot1 > R_sq * w_sq)
    w_len = np.sqrt(np.maximum(w_sq, 1e-300))
    unit_w = w / w_len[..., None]
    dir_circle = np.stack([unit_w[..., 1], -unit_w[..., 0]], axis=-1)
    u_circle = (R * inv_tau - w_len)[..., None] * unit_w
    leg = np.sqrt(np.maximum(dist_sq - R_sq, 0.0))
    px, py = rel_p[..., 0], rel_p[..., 1]
    safe_sq = np.maximum(dist_sq, 1e-300)
    left = _det(rel_p, w) > 0.0
    dir_left = np.stack([px * leg - py * R, px * R + py * leg], axis=-1) / safe_sq[..., None]
    dir_right = -np.stack([px * leg + py * R, -px * R + py * leg], axis=-1) / safe_sq[..., None]
    dir_leg = np.where(left[..., None], dir_left, dir_right)
    u_leg = _dot(rel_v, dir_leg)[..., None] * dir_leg - rel_v
    direction = np.where(on_circle[..., None], dir_circle, dir_leg)
    u = np.where(on_circle[..., None], u_circle, u_leg)
    # Already overlapping: leave the overlap within one control period.
    colliding = dist_sq <= R_sq
    w_c = rel_v - rel_p / period
    w_c_len = np.sqrt(np.maximum(_dot(w_c, w_c), 1e-300))
    unit_c = w_c / w_c_len[..., None]
    direction = np.where(
        colliding[..., None], np.stack([unit_c[..., 1], -unit_c[..., 0]], axis=-1), direction
    )
    u = np.where(colliding[..., None], (R / period - w_c_len)[..., None] * unit_c, u)
    point = velocity[:, None, :] + 0.5 * u
    return HalfPlanes(point, direction, active)


def _line_program(
    lines: HalfPlanes,
    k: int,
    radius: Array,
    optimum: Array,
    along: bool,
    result: Array,
) -> npt.NDArray[np.bool_]:
    """RVO2's linearProgram1 on line k, over the batch: the best point of line k.

    Writes the point into ``result`` where feasible and returns where it was.
    """
    point, direction = lines.point[:, k], lines.direction[:, k]
    dot = _dot(point, direction)
    discriminant = dot * dot + radius * radius - _dot(point, point)
    ok = discriminant >= 0.0
    root = np.sqrt(np.maximum(discriminant, 0.0))
    t_left, t_right = -dot - root, -dot + root
    for j in range(k):
        use = lines.active[:, j]
        denominator = _det(direction, lines.direction[:, j])
        numerator = _det(lines.direction[:, j], point - lines.point[:, j])
        parallel = np.abs(denominator) <= EPSILON
        ok &= ~(use & parallel & (numerator < 0.0))
        t = numerator / np.where(parallel, 1.0, denominator)
        cut = use & ~parallel
        t_right = np.where(cut & (denominator >= 0.0), np.minimum(t_right, t), t_right)
        t_left = np.where(cut & (denominator < 0.0), np.maximum(t_left, t), t_left)
        ok &= t_left <= t_right
    if along:
        t = np.where(_dot(optimum, direction) > 0.0, t_right, t_left)
    else:
        t = np.clip(_dot(direction, optimum - point), t_left, t_right)
    best = point + t[:, None] * direction
    result[ok] = best[ok]
    return ok


def _plane_program(
    lines: HalfPlanes, radius: Array, optimum: Array, along: bool
) -> tuple[Array, npt.NDArray[np.int64]]:
    """RVO2's linearProgram2 over the batch: the point of all half-planes closest to ``optimum``.

    ``along``: ``optimum`` is a unit direction, and the point farthest along
    it is sought. Returns the point [N, 2] and, per agent, the index of the
    first line that could not be met (K where all were).
    """
    count, K = lines.active.shape
    if along:
        result = optimum * radius[:, None]
    else:
        norm = np.linalg.norm(optimum, axis=1)
        scale = np.where(norm > radius, radius / np.maximum(norm, 1e-300), 1.0)
        result = optimum * scale[:, None]
    failed = np.full(count, K, dtype=np.int64)
    for k in range(K):
        going = failed == K
        violated = going & lines.active[:, k]
        violated &= _det(lines.direction[:, k], lines.point[:, k] - result) > 0.0
        if not violated.any():
            continue
        trial = result.copy()
        ok = _line_program(lines, k, radius, optimum, along, trial)
        result = np.where((violated & ok)[:, None], trial, result)
        failed[violated & ~ok] = k
    return result, failed


def safe_velocity(lines: HalfPlanes, preferred: Array, max_speed: Array) -> Array:
    """The velocity closest to ``preferred`` that meets every agent's half-planes [N, 2].

    Args:
        lines: the half-planes (:func:`half_planes`).
        preferred: preferred velocities [N, 2] (m/s).
        max_speed: v_max [N] (m/s); the result lies in ‖v‖ ≤ v_max.

    Where the half-planes and the disc have no common point, the result is
    the velocity of the disc that violates the worst half-plane least (the
    half-planes shifted outwards by the same amount δ until they meet, δ by
    bisection).
    """
    result, failed = _plane_program(lines, max_speed, preferred, False)
    stuck = np.flatnonzero(failed < lines.active.shape[1])
    if stuck.size == 0:
        return result
    sub = HalfPlanes(lines.point[stuck], lines.direction[stuck], lines.active[stuck])
    normal = np.stack([sub.direction[..., 1], -sub.direction[..., 0]], axis=-1)  # outward
    low = np.zeros(stuck.size)
    high = np.full(stuck.size, 2.0 * max_speed[stuck] + 1e-9)
    # Every half-plane shifted by δ = 2 v_max plus the farthest line's offset holds 0.
    offset = np.max(np.where(sub.active, -_dot(sub.point, normal), 0.0), axis=1)
    high = high + np.maximum(offset, 0.0)
    best = np.zeros((stuck.size, 2))
    for _ in range(30):
        middle = 0.5 * (low + high)
        shifted = HalfPlanes(sub.point + middle[:, None, None] * normal, sub.direction, sub.active)
        trial, fail = _plane_program(shifted, max_speed[stuck], preferred[stuck], False)
        feasible = fail == sub.active.shape[1]
        best = np.where(feasible[:, None], trial, best)
        high = np.where(feasible, middle, high)
        low = np.where(feasible, low, middle)
    result[stuck] = best
    return result


def _rotate(v: Array, angle: float | Array) -> Array:
    c, s = np.cos(angle), np.sin(angle)
    return np.stack([c * v[..., 0] - s * v[..., 1], s * v[..., 0] + c * v[..., 1]], axis=-1)


class ReciprocalShaping:
    r"""The shaped reference of wheeled agents: their goal force turned toward an ORCA velocity.

    For each shaped agent i (docs/theory.md §10.11), with g_i = ∂V_ds,i/∂s the
    gradient of its capped goal potential (‖g_i‖ ≤ G_i,
    :class:`~nhpbc.potentials.CappedQuadraticPotential`) and B_s,i its
    translational damping:

    - preferred velocity v_pref,i = -g_i / B_s,i, the law's own terminal
      velocity (‖v_pref,i‖ < v_max,i = G_i / B_s,i);
    - safe velocity v_safe,i: the ORCA velocity of the disc about s_i
      (:func:`half_planes`, :func:`safe_velocity`, speed bound v_max,i)
      closest to v_pref,i turned by the tie-break angle β to the right,
      where some half-plane excludes v_pref,i (an exactly symmetric crowd
      otherwise has the symmetric optimum, often v = 0); v_pref,i itself
      where none does;
    - shaping term w_i = B_s,i (v_pref,i - v_safe,i), added to ∂V_d/∂s of
      the translation and of the steering term, so that
      g_i + w_i = -B_s,i v_safe,i: the robot is pushed along, and turned
      toward, the safe velocity, which is its terminal velocity under the
      damping B_s,i. ‖w_i‖ ≤ 2 G_i, and w_i = 0 when no neighbour's
      half-plane excludes v_pref,i: the law is then the goal law itself.

    w_i is computed once per control sample and held (within a sample the
    closed loop is the IDA-PBC law of V_d + w_iᵀ s); the work of the force
    -w_i is paid from the agent's energy tank (:class:`Avoidance`).

    Args:
        rows: team indices of the shaped agents [M].
        goal: their goal potentials V_ds,i stacked into one
            (:func:`nhpbc.batching.stack`), evaluated at q [M, n].
        damping: B_s,i [M] (N s/m).
        limit: G_i [M] (N).
        radius: disc radius of every planar agent of the team [P] (m).
        centre: each disc's centre in its base frame [P, 2] (m).
        planar: team indices of every planar agent [P] (the discs ORCA sees).
        horizon: τ [s].
        neighbour_distance: sensing range of the construction [m].
        neighbours: K, the most neighbours considered.
        tie_break: β [rad], ≥ 0.
        period: the control period T [s] (the held force's duration).
    """

    def __init__(
        self,
        rows: npt.ArrayLike,
        goal: Any,
        damping: Array,
        limit: Array,
        radius: Array,
        centre: Array,
        planar: npt.ArrayLike,
        horizon: float,
        neighbour_distance: float,
        neighbours: int,
        tie_break: float,
        period: float,
    ) -> None:
        self.period = float(period)
        self.rows = np.asarray(rows, dtype=np.int64)
        self.planar = np.asarray(planar, dtype=np.int64)
        self.goal = goal
        self.damping = np.asarray(damping, dtype=float).reshape(-1)
        self.max_speed = np.asarray(limit, dtype=float).reshape(-1) / self.damping
        self.radius = np.asarray(radius, dtype=float).reshape(-1)
        self.centre = np.asarray(centre, dtype=float).reshape(-1, 2)
        self.horizon = float(horizon)
        self.neighbour_distance = float(neighbour_distance)
        self.neighbours = int(neighbours)
        self.tie_break = float(tie_break)
        #: Where each shaped agent sits among the planar ones [M].
        position = {int(j): k for k, j in enumerate(self.planar)}
        self._in_planar = np.array([position[int(i)] for i in self.rows], dtype=np.int64)

    def preferred(self, q: Array) -> Array:
        """v_pref [M, 2] at the shaped agents' configurations q [M, n]."""
        g = self.goal.compute_gradient(q)[..., :2]
        return -g / self.damping[:, None]  # type: ignore[no-any-return]

    def compute_shaping(
        self,
        q: Array,
        velocity: Array,
        allowed: npt.NDArray[np.bool_] | None = None,
    ) -> tuple[Array, Array]:
        """W [M, 2] and v_safe [M, 2] from every planar agent's q [P, n] and q̇ [P, n].

        The discs sit at s + R(θ) c and move at ṡ + θ̇ E R(θ) c (c the
        centre in the base frame, E the 90° rotation). ``allowed`` [P, P]:
        pairs that may see each other (exclusions).
        """
        c, s_ = np.cos(q[:, 2]), np.sin(q[:, 2])
        offset = np.stack(
            [
                c * self.centre[:, 0] - s_ * self.centre[:, 1],
                s_ * self.centre[:, 0] + c * self.centre[:, 1],
            ],
            axis=-1,
        )
        position = q[:, :2] + offset
        spin = velocity[:, 2:3] * np.stack([-offset[:, 1], offset[:, 0]], axis=-1)
        lines = half_planes(
            position,
            velocity[:, :2] + spin,
            self.radius,
            self.horizon,
            self.period,
            self.neighbour_distance,
            self.neighbours,
            allowed,
        )
        own = self._in_planar
        lines = HalfPlanes(lines.point[own], lines.direction[own], lines.active[own])
        v_pref = self.preferred(q[own])
        excluded = np.any(
            lines.active & (_det(lines.direction, lines.point - v_pref[:, None, :]) > 0.0), axis=1
        )
        aim = np.where(excluded[:, None], _rotate(v_pref, -self.tie_break), v_pref)
        v_safe = safe_velocity(lines, aim, self.max_speed)
        v_safe = np.where(excluded[:, None], v_safe, v_pref)
        return self.damping[:, None] * (v_pref - v_safe), v_safe
