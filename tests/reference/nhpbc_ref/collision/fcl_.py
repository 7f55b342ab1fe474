"""Signed distance with python-fcl (FCL 0.7 through Cython), the comparison backend.

Two limits of python-fcl 0.7.0.x shape what this backend can do, both read
from its ``fcl.pyx`` and checked numerically:

- its ``DistanceRequest`` forwards only ``enable_nearest_points``,
  ``enable_signed_distance`` and ``gjk_solver_type``. The C++ constructor's
  third parameter is ``rel_err``, not the solver type, so the solver type
  lands in ``rel_err`` and FCL always runs libccd (GST_INDEP and GST_LIBCCD
  give bit-identical results);
- libccd's ``distance_tolerance`` therefore stays at FCL's 1e-6 and cannot
  be set from Python. Boxes and small random hulls rarely feel it: GJK and
  EPA end on the exact closest features (roundoff, ~1e-16). Curved shapes
  (sphere, cylinder, cone, capsule: FCL has no sphere closed forms on this
  path) and hulls of curved meshes (UR5 links) do: libccd stops within its
  relative tolerance, errors up to ~1e-6 (sphere-sphere, UR5 hulls) and
  ~3e-5 (separated cylinders), see ``tests/test_collision_backends.py``.

Witness points come back in the world frame (FCL >= 0.6), checked in the tests.
FCL returns no normal; it is rebuilt from the witness points.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import fcl
import numpy as np
import pinocchio as pin

from ..exceptions import NhpbcError
from .distance import DistanceBackend, DistanceResult, Shape

#: Below this |distance| [m] the witness points do not fix a normal; the
#: direction between the two frame origins is used instead.
_TOUCHING = 1e-12


class FclHandle(NamedTuple):
    """A prepared shape: the FCL geometry and one collision object per query slot.

    FCL poses live in collision objects; two objects sharing the geometry let
    one handle be both a and b of the same query.
    """

    geometry: Any
    object_a: fcl.CollisionObject
    object_b: fcl.CollisionObject


class FclBackend(DistanceBackend):
    """Distance backend on ``fcl.distance`` (libccd GJK/EPA, see the module docstring)."""

    name = "fcl"

    def __init__(self) -> None:
        self._request = fcl.DistanceRequest(enable_nearest_points=True, enable_signed_distance=True)

    def prepare(self, shape: Shape) -> FclHandle:
        """An FCL geometry for ``shape`` and its two collision objects."""
        geometry = _fcl_geometry(shape)
        return FclHandle(geometry, fcl.CollisionObject(geometry), fcl.CollisionObject(geometry))

    def distance(
        self, handle_a: FclHandle, pose_a: pin.SE3, handle_b: FclHandle, pose_b: pin.SE3
    ) -> DistanceResult:
        """Signed distance; see :meth:`DistanceBackend.distance`."""
        object_a, object_b = handle_a.object_a, handle_b.object_b
        t_a, t_b = pose_a.translation, pose_b.translation
        object_a.setRotation(pose_a.rotation)
        object_a.setTranslation(t_a)
        object_b.setRotation(pose_b.rotation)
        object_b.setTranslation(t_b)
        # python-fcl keeps the smaller of the stored and the new distance: a
        # fresh result per query (cheap: a plain Python object).
        result = fcl.DistanceResult()
        try:
            value = float(fcl.distance(object_a, object_b, self._request, result))
        except Exception as error:  # Cython re-raises C++ exceptions as RuntimeError and others
            raise NhpbcError(f"python-fcl failed on a distance query: {error}") from error
        point_a, point_b = result.nearest_points
        if abs(value) > _TOUCHING:
            normal = (point_b - point_a) / value
        else:
            normal = t_b - t_a
        norm = np.linalg.norm(normal)
        normal = normal / norm if norm > 0.0 else np.array([1.0, 0.0, 0.0])
        return DistanceResult(value, point_a, point_b, normal)


def _fcl_geometry(shape: Shape) -> Any:
    """The python-fcl geometry of a shape (FCL takes full sizes and lengths)."""
    if shape.kind == "box":
        return fcl.Box(*(2.0 * np.asarray(shape.half_extents)))
    if shape.kind == "sphere":
        return fcl.Sphere(shape.radius)
    if shape.kind == "cylinder":
        return fcl.Cylinder(shape.radius, shape.length)
    if shape.kind == "capsule":
        return fcl.Capsule(shape.radius, shape.length)
    if shape.kind == "cone":
        return fcl.Cone(shape.radius, shape.length)
    faces = np.asarray(shape.faces)
    # FCL's face list is flat: [3, i, j, k, 3, i, j, k, ...].
    flat = np.column_stack([np.full(len(faces), 3), faces]).ravel()
    return fcl.Convex(np.asarray(shape.vertices), len(faces), flat.tolist())
