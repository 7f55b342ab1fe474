"""Signed distance with coal (the collision library Pinocchio 3 ships).

coal runs GJK for separated shapes and EPA for overlapping ones, with the
exact (curved) support functions of spheres, cylinders, capsules and cones,
and closed forms for some pairs (sphere-sphere, sphere-box, sphere-cylinder).
Measured against exact references (``tests/test_collision_backends.py``):

- separated pairs, with the GJK settings below: polytopes to roundoff
  (~1e-15), curved shapes inside a 1e-8 wide polygonal bracket (coal's
  default 1e-6 tolerance leaves errors up to ~1e-6 there);
- overlapping polytopes: EPA ends on the exact facet, roundoff again;
- overlapping curved shapes: EPA at coal's default tolerance, ~1e-7. EPA
  cannot be tightened: at ``epa_tolerance`` <= 1e-8 it fails on a few
  percent of cylinder pairs (returns -DBL_MAX or a wrong depth), because the
  polytope it grows inside a curved Minkowski difference runs out of
  iterations and faces.

Two coal defects are worked around here (coal 3.0.3): a ``coal.Box`` as the
second shape comes out 1e-11..1e-10 too large (boxes are passed as 8-corner
polytopes instead), and the sphere-cylinder closed form reports the lateral
depth when the sphere's centre is inside the cylinder nearer a cap (that
case is recomputed here in closed form).
"""

from __future__ import annotations

from typing import Any

import coal
import numpy as np
import pinocchio as pin

from ..exceptions import NhpbcError
from .distance import DistanceBackend, DistanceResult, Shape

#: GJK stops when its duality gap, an upper bound on the distance error, is
#: below this [m] (absolute). GJK ends on polytopes after finitely many steps
#: anyway; on curved shapes it converges linearly, and 1e-12 costs no more
#: than the 1e-6 default (0.90 vs 0.91 µs per raw box-cylinder query). The
#: *relative* duality-gap criterion at this tolerance returns -DBL_MAX on
#: some box pairs: do not use it.
GJK_TOLERANCE = 1e-12
GJK_MAX_ITERATIONS = 1000

#: EPA tolerance and iteration cap: coal's defaults, see the module docstring.
EPA_TOLERANCE = 1e-6
EPA_MAX_ITERATIONS = 64

#: coal's value for a failed query (-DBL_MAX); anything beyond is a failure.
_FAILED = 1e300


class CoalBackend(DistanceBackend):
    """Distance backend on ``coal.distance``.

    One request and one result object are reused by every query (building them
    costs more than a box-box query). Not thread-safe for that reason: use
    one backend per thread.
    """

    name = "coal"

    def __init__(self) -> None:
        request = coal.DistanceRequest()
        request.enable_signed_distance = True
        request.gjk_tolerance = GJK_TOLERANCE
        request.epa_tolerance = EPA_TOLERANCE
        request.gjk_max_iterations = GJK_MAX_ITERATIONS
        request.epa_max_iterations = EPA_MAX_ITERATIONS
        request.gjk_convergence_criterion = coal.GJKConvergenceCriterion.DualityGap
        request.gjk_convergence_criterion_type = coal.GJKConvergenceCriterionType.Absolute
        self._request = request
        self._result = coal.DistanceResult()

    def prepare(self, shape: Shape) -> coal.CollisionGeometry:
        """A coal geometry for ``shape``."""
        if shape.kind == "box":
            # A box as the hull of its 8 corners: coal.Box's own support
            # function comes out ~1e-11 (axis-aligned) to ~1e-10 (rotated)
            # too large when the box is the second shape of a query,
            # whatever the tolerances; the polytope is exact and as fast.
            return _convex(_box_corners(np.asarray(shape.half_extents)), _BOX_FACES)
        if shape.kind == "sphere":
            return coal.Sphere(shape.radius)
        if shape.kind == "cylinder":
            return coal.Cylinder(shape.radius, shape.length)
        if shape.kind == "capsule":
            return coal.Capsule(shape.radius, shape.length)
        if shape.kind == "cone":
            return coal.Cone(shape.radius, shape.length)
        return _convex(np.asarray(shape.vertices), np.asarray(shape.faces))

    def distance(
        self, handle_a: Any, pose_a: pin.SE3, handle_b: Any, pose_b: pin.SE3
    ) -> DistanceResult:
        """Signed distance; see :meth:`DistanceBackend.distance`."""
        result = self._result
        result.clear()
        try:
            value = coal.distance(handle_a, pose_a, handle_b, pose_b, self._request, result)
        except RuntimeError as error:
            raise NhpbcError(f"coal failed on a distance query: {error}") from error
        if not abs(value) < _FAILED:
            raise NhpbcError(f"coal's GJK/EPA failed on a distance query (returned {value})")
        if value < 0.0 and type(handle_a) is not type(handle_b):
            fixed = None
            if type(handle_a) is coal.Sphere and type(handle_b) is coal.Cylinder:
                fixed = _sphere_in_cylinder(handle_a, pose_a, handle_b, pose_b, swapped=False)
            elif type(handle_a) is coal.Cylinder and type(handle_b) is coal.Sphere:
                fixed = _sphere_in_cylinder(handle_b, pose_b, handle_a, pose_a, swapped=True)
            if fixed is not None:
                return fixed
        # coal's nearest points are in the world frame, its normal points from
        # shape 1 to shape 2 for either sign: the module's conventions as is.
        # Copies: the result object is reused, and its arrays would change
        # under the caller at the next query.
        return DistanceResult(
            float(value),
            np.array(result.getNearestPoint1(), dtype=float),
            np.array(result.getNearestPoint2(), dtype=float),
            np.array(result.normal, dtype=float),
        )


#: Outward triangles of the box corners ordered as in :func:`_box_corners`.
_BOX_FACES = np.array(
    [
        [0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5],  # x = -h, x = +h
        [0, 4, 5], [0, 5, 1], [2, 3, 7], [2, 7, 6],  # y = -h, y = +h
        [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3],  # z = -h, z = +h
    ]
)  # fmt: skip


def _box_corners(half_extents: np.ndarray) -> np.ndarray:
    """Corners of a box, index = 4 i_x + 2 i_y + i_z with i = 0 for -h, 1 for +h."""
    signs = np.array([[(k >> 2) & 1, (k >> 1) & 1, k & 1] for k in range(8)]) * 2.0 - 1.0
    return signs * half_extents


def _convex(vertices: np.ndarray, faces: np.ndarray) -> coal.Convex:
    """A coal convex polytope; the constructor builds the neighbour graph for hill climbing."""
    points = coal.StdVec_Vec3s()
    points.extend(np.asarray(vertex, dtype=float) for vertex in vertices)
    triangles = coal.StdVec_Triangle()
    triangles.extend(coal.Triangle(*map(int, face)) for face in faces)
    return coal.Convex(points, triangles)


def _sphere_in_cylinder(
    sphere: coal.Sphere,
    pose_sphere: pin.SE3,
    cylinder: coal.Cylinder,
    pose_cylinder: pin.SE3,
    swapped: bool,
) -> DistanceResult | None:
    """Overlapping sphere and cylinder, in closed form when the centre is inside.

    With the sphere's centre c inside the cylinder, the depth is the sphere
    radius plus the distance from c to the nearest cylinder face (lateral
    or cap); coal 3.0.3 always takes the lateral one. Outside, coal is right:
    None is returned.
    """
    c = pose_cylinder.actInv(pose_sphere.translation)  # centre, cylinder frame
    rho = float(np.hypot(c[0], c[1]))
    lateral = rho - cylinder.radius  # <= 0 inside
    cap = abs(c[2]) - cylinder.halfLength
    if lateral > 0.0 or cap > 0.0:
        return None
    if cap >= lateral:
        n_out = np.array([0.0, 0.0, 1.0 if c[2] >= 0.0 else -1.0])
        gap = -cap
    else:
        n_out = np.array([c[0] / rho, c[1] / rho, 0.0]) if rho > 0.0 else np.array([1.0, 0, 0])
        gap = -lateral
    n_world = pose_cylinder.rotation @ n_out
    centre = pose_sphere.translation
    point_cylinder = centre + gap * n_world
    point_sphere = centre - sphere.radius * n_world
    distance = -(gap + sphere.radius)
    # point_b - point_a = distance * normal fixes the normal's sign.
    if swapped:  # a = cylinder, b = sphere
        return DistanceResult(distance, point_cylinder, point_sphere, n_world)
    return DistanceResult(distance, point_sphere, point_cylinder, -n_world)
