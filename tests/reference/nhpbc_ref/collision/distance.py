"""Signed distance between two convex shapes: the result, the shape, the backend interface.

A *backend* wraps a collision library (coal or python-fcl). It turns a
backend-independent :class:`Shape` into a native object once
(:meth:`DistanceBackend.prepare`) and then answers distance queries between
two prepared shapes at given world poses (:meth:`DistanceBackend.distance`).

Conventions, shared by every backend:

- ``distance`` is signed: positive is the gap between separated shapes,
  negative is minus the penetration depth of overlapping shapes.
- ``point_a`` and ``point_b`` are world-frame witness points on shape a and
  shape b, with ``point_b - point_a = distance * normal`` in both cases
  (for overlapping shapes ``point_a`` lies inside b and ``point_b`` inside a).
- ``normal`` is the unit vector from a to b: moving b by ``-distance * normal``
  brings the shapes into touching contact.
- A pose is a :class:`pinocchio.SE3`, the world placement of the shape's own
  frame (``data.oMg[i]`` after ``pin.updateGeometryPlacements`` for a
  geometry object). coal reads an SE3 without conversion.

Meshes are replaced by their convex hull (scipy's Qhull), so that the distance
is signed and well defined and both backends see the very same polytope.
"""

from __future__ import annotations

import abc
from dataclasses import dataclass
from typing import Any, Literal, NamedTuple

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from ..exceptions import ConfigurationError, NotFound, ShapeError

ShapeKind = Literal["box", "sphere", "cylinder", "capsule", "cone", "convex"]

#: Backend names accepted by :func:`make_backend`.
BACKENDS = ("coal", "fcl")

#: Backend used when none is named: coal, 2.8-3.2x faster than python-fcl on
#: separated pairs and 3.1-4.4x on overlapping ones (``benchmarks/
#: bench_distance.py``, through these wrappers), and more accurate (its
#: tolerances can be set from Python, python-fcl's cannot).
DEFAULT_BACKEND = "coal"


class DistanceResult(NamedTuple):
    """Signed distance between two shapes and where it is attained.

    Attributes:
        distance: signed distance [m]; negative = penetration depth.
        point_a: witness point on shape a, world frame [m], shape (3,).
        point_b: witness point on shape b, world frame [m], shape (3,).
        normal: unit vector from a to b, shape (3,); equals
            ``(point_b - point_a) / distance`` when ``distance != 0``.
    """

    distance: float
    point_a: npt.NDArray[np.float64]
    point_b: npt.NDArray[np.float64]
    normal: npt.NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class Shape:
    """A convex shape in its own frame, independent of any collision library.

    Primitive axes follow URDF and coal: cylinders, capsules and cones lie
    along their local z axis, centred at the origin (a cone's apex at
    ``+length / 2``). Build with the class methods, not the constructor.

    Attributes:
        kind: one of box, sphere, cylinder, capsule, cone, convex.
        half_extents: box half sizes along x, y, z [m], shape (3,); box only.
        radius: sphere, cylinder, capsule or cone radius [m].
        length: full length along z of a cylinder, cone, or of the
            cylindrical part of a capsule [m].
        vertices: hull vertices [m], shape (V, 3); convex only.
        faces: hull triangles as vertex indices, counter-clockwise seen from
            outside, shape (F, 3); convex only.
        name: label for messages (e.g. the geometry object's name).
    """

    kind: ShapeKind
    half_extents: npt.NDArray[np.float64] | None = None
    radius: float = 0.0
    length: float = 0.0
    vertices: npt.NDArray[np.float64] | None = None
    faces: npt.NDArray[np.int64] | None = None
    name: str = ""

    @classmethod
    def box(cls, half_extents: npt.ArrayLike, name: str = "") -> Shape:
        """A box given by its half extents (half of URDF's ``size``) [m]."""
        half = np.asarray(half_extents, dtype=float)
        if half.shape != (3,):
            raise ShapeError("half_extents", (3,), half.shape)
        _check_positive("half_extents", float(half.min()))
        half.setflags(write=False)
        return cls("box", half_extents=half, name=name)

    @classmethod
    def sphere(cls, radius: float, name: str = "") -> Shape:
        """A sphere of ``radius`` [m] centred at the origin."""
        _check_positive("radius", radius)
        return cls("sphere", radius=float(radius), name=name)

    @classmethod
    def cylinder(cls, radius: float, length: float, name: str = "") -> Shape:
        """A cylinder along z of ``radius`` and full ``length`` [m]."""
        _check_positive("radius", radius)
        _check_positive("length", length)
        return cls("cylinder", radius=float(radius), length=float(length), name=name)

    @classmethod
    def capsule(cls, radius: float, length: float, name: str = "") -> Shape:
        """A capsule along z: a cylinder of full ``length`` capped by hemispheres [m]."""
        _check_positive("radius", radius)
        _check_positive("length", length)
        return cls("capsule", radius=float(radius), length=float(length), name=name)

    @classmethod
    def cone(cls, radius: float, length: float, name: str = "") -> Shape:
        """A cone along z, base radius ``radius``, full ``length``, apex at +z [m]."""
        _check_positive("radius", radius)
        _check_positive("length", length)
        return cls("cone", radius=float(radius), length=float(length), name=name)

    @classmethod
    def convex(cls, vertices: npt.ArrayLike, name: str = "") -> Shape:
        """The convex hull of a point cloud [m], shape (V, 3), V >= 4 not coplanar."""
        points = np.asarray(vertices, dtype=float)
        if points.ndim != 2 or points.shape[1] != 3:
            raise ShapeError("vertices", (-1, 3), points.shape)
        hull_vertices, faces = _convex_hull(points, name or "vertices")
        return cls("convex", vertices=hull_vertices, faces=faces, name=name)

    @classmethod
    def from_geometry_object(cls, geometry_object: pin.GeometryObject) -> Shape:
        """The shape of a Pinocchio geometry object, a mesh replaced by its convex hull.

        The geometry object's ``placement`` (relative to its parent joint) is
        not part of the shape: pass the object's world placement
        (``data.oMg``) as the pose. Mesh vertices are taken as stored by
        coal, which already carry ``meshScale``.

        Raises:
            ConfigurationError: the geometry type is not supported.
        """
        import coal

        geometry = geometry_object.geometry
        name = str(geometry_object.name)
        if isinstance(geometry, coal.Box):
            return cls.box(np.array(geometry.halfSide), name=name)
        if isinstance(geometry, coal.Sphere):
            return cls.sphere(geometry.radius, name=name)
        if isinstance(geometry, coal.Cylinder):
            return cls.cylinder(geometry.radius, 2.0 * geometry.halfLength, name=name)
        if isinstance(geometry, coal.Capsule):
            return cls.capsule(geometry.radius, 2.0 * geometry.halfLength, name=name)
        if isinstance(geometry, coal.Cone):
            return cls.cone(geometry.radius, 2.0 * geometry.halfLength, name=name)
        if isinstance(geometry, coal.ConvexBase):
            points = np.array([geometry.points(i) for i in range(geometry.num_points)])
            return cls.convex(points, name=name)
        if hasattr(geometry, "vertices") and hasattr(geometry, "num_vertices"):
            return cls.convex(np.array(geometry.vertices()), name=name)
        raise ConfigurationError(
            f"geometry '{name}'",
            f"geometry type {type(geometry).__name__} is not supported",
            "use a box, sphere, cylinder, capsule, cone, convex or mesh geometry",
        )

    @property
    def bounding_radius(self) -> float:
        """Radius of the smallest origin-centred sphere holding the shape [m]."""
        if self.kind == "box":
            return float(np.linalg.norm(np.asarray(self.half_extents)))
        if self.kind == "sphere":
            return self.radius
        if self.kind == "cylinder" or self.kind == "cone":
            return float(np.hypot(self.radius, self.length / 2.0))
        if self.kind == "capsule":
            return self.radius + self.length / 2.0
        return float(np.linalg.norm(np.asarray(self.vertices), axis=1).max())


class DistanceBackend(abc.ABC):
    """A collision library answering signed-distance queries between convex shapes.

    Subclasses implement :meth:`prepare` (once per shape) and :meth:`distance`
    (once per query, on the hot path: keep it allocation-light). The
    conventions of the result are in this module's docstring.
    """

    #: Short name used by :func:`make_backend`.
    name: str = ""

    @abc.abstractmethod
    def prepare(self, shape: Shape) -> Any:
        """Build the backend-native object of ``shape``, reused by every query."""

    @abc.abstractmethod
    def distance(
        self, handle_a: Any, pose_a: pin.SE3, handle_b: Any, pose_b: pin.SE3
    ) -> DistanceResult:
        """Signed distance between two prepared shapes at their world poses.

        Args:
            handle_a: result of :meth:`prepare` for shape a.
            pose_a: world placement of shape a's frame.
            handle_b: result of :meth:`prepare` for shape b (may be ``handle_a``).
            pose_b: world placement of shape b's frame.
        """

    def shape_distance(
        self, shape_a: Shape, pose_a: pin.SE3, shape_b: Shape, pose_b: pin.SE3
    ) -> DistanceResult:
        """One-off :meth:`distance` between two shapes (prepares both; slower)."""
        return self.distance(self.prepare(shape_a), pose_a, self.prepare(shape_b), pose_b)


def make_backend(name: str = DEFAULT_BACKEND, field: str = "collision.backend") -> DistanceBackend:
    """A distance backend by name: ``"coal"`` or ``"fcl"``.

    Raises:
        NotFound: the name is unknown.
    """
    if name == "coal":
        from .coal_ import CoalBackend

        return CoalBackend()
    if name == "fcl":
        from .fcl_ import FclBackend

        return FclBackend()
    raise NotFound(field, "distance backend", name, BACKENDS)


def _check_positive(field: str, value: float) -> None:
    if not np.isfinite(value) or value <= 0.0:
        raise ConfigurationError(field, f"must be positive and finite, got {value}")


def _convex_hull(
    points: npt.NDArray[np.float64], field: str
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.int64]]:
    """Hull vertices (V, 3) and outward triangles (F, 3) of a point cloud.

    Only the hull's vertices are kept (a mesh's interior points would slow
    down both libraries' support functions). Qhull does not orient its
    triangles; each is flipped, when needed, so that its right-hand normal
    agrees with Qhull's outward facet normal.
    """
    from scipy.spatial import ConvexHull, QhullError

    if not np.all(np.isfinite(points)):
        raise ConfigurationError(field, "vertices must be finite")
    try:
        hull = ConvexHull(points)
    except (QhullError, ValueError) as error:
        raise ConfigurationError(
            field,
            f"cannot build a convex hull of {len(points)} points: {str(error).splitlines()[0]}",
            "give at least 4 points that are not coplanar",
        ) from error
    keep = hull.vertices
    index = np.full(len(points), -1, dtype=np.int64)
    index[keep] = np.arange(len(keep))
    vertices = points[keep].copy()
    faces = index[hull.simplices]
    a, b, c = (vertices[faces[:, k]] for k in range(3))
    flip = np.einsum("ij,ij->i", np.cross(b - a, c - a), hull.equations[:, :3]) < 0.0
    faces[flip] = faces[flip][:, [0, 2, 1]]
    vertices.setflags(write=False)
    faces.setflags(write=False)
    return vertices, faces
