"""An agent's collision geometry in the world, as a function of its configuration.

Every piece is a convex :class:`~nhpbc.collision.distance.Shape` taken from
the robot's URDF collision geometry (Pinocchio's ``GeometryModel``). An
:class:`AgentGeometry` places the pieces for a configuration ``q`` and gives
the Jacobian of a point carried by a piece, which turns a distance's witness
points into the gradient ∂ρ/∂q (docs/theory.md §10):

    ρ = nᵀ (p_b - p_a)  ⇒  ∂ρ/∂q_a = -nᵀ J_a(p_a),  ∂ρ/∂q_b = nᵀ J_b(p_b),

with n the unit normal from a to b and J(p) the Jacobian of the body-fixed
point at p.

Two kinds:

- :class:`PinocchioGeometry` for robots whose q is Pinocchio's (arms): the
  placements come from ``pin.updateGeometryPlacements``, the point Jacobian
  from the parent joint's world-aligned Jacobian.
- :class:`PlanarBodyGeometry` for wheeled bases with q = (x, y, θ) of the
  axle midpoint: the pieces are rigidly attached to the base (wheels at
  rest; their cylinders are symmetric about their axle, so spinning does not
  move them), and everything is closed form and vectorised over the team.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from ..exceptions import ConfigurationError
from .distance import DistanceBackend, Shape

Array = npt.NDArray[np.float64]


@dataclass(frozen=True)
class Piece:
    """One convex piece of an agent.

    Attributes:
        name: the geometry object's name.
        shape: the convex shape in its own frame.
        handle: the backend's prepared object.
        radius: bounding-sphere radius about the shape's origin [m].
    """

    name: str
    shape: Shape
    handle: Any
    radius: float


def _skew(v: Array) -> Array:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


class AgentGeometry(ABC):
    """Collision pieces of one agent, placed by :meth:`update`."""

    pieces: tuple[Piece, ...]
    n: int  #: size of the agent's q (and of the gradients)

    @abstractmethod
    def update(self, q: Array) -> None:
        """Place every piece for configuration ``q``."""

    @abstractmethod
    def piece_centers(self) -> Array:
        """World origins of the pieces [P, 3] (after :meth:`update`)."""

    @abstractmethod
    def piece_pose(self, k: int) -> pin.SE3:
        """World placement of piece ``k`` (after :meth:`update`)."""

    @abstractmethod
    def compute_point_jacobian(self, k: int, point: Array) -> Array:
        """∂p/∂q [3, n] of the point of piece ``k`` now at world ``point``."""

    def piece_radii(self) -> Array:
        """Bounding radii of the pieces [P] (fixed: computed once)."""
        radii = self.__dict__.get("_radii")
        if radii is None:
            radii = self._radii = np.array([piece.radius for piece in self.pieces])
        return radii

    def bounding_sphere(self) -> tuple[Array, float]:
        """A sphere that contains every piece: (centre [3], radius)."""
        centers = self.piece_centers()
        center = 0.5 * (centers.min(axis=0) + centers.max(axis=0))
        radius = float(np.max(np.linalg.norm(centers - center, axis=1) + self.piece_radii()))
        return center, radius


def _pieces(
    geometry_model: pin.GeometryModel, backend: DistanceBackend, field: str
) -> list[tuple[pin.GeometryObject, Piece]]:
    pieces = []
    for obj in geometry_model.geometryObjects:
        shape = Shape.from_geometry_object(obj)
        pieces.append(
            (obj, Piece(obj.name, shape, backend.prepare(shape), float(shape.bounding_radius)))
        )
    if not pieces:
        raise ConfigurationError(
            field,
            "the robot has no collision geometry, but avoidance needs it",
            "add <collision> elements to its URDF, or turn avoidance off for this agent",
        )
    return pieces


class PinocchioGeometry(AgentGeometry):
    """Pieces of a Pinocchio robot whose q is the model's configuration (arms)."""

    def __init__(
        self,
        model: pin.Model,
        geometry_model: pin.GeometryModel,
        backend: DistanceBackend,
        field: str = "avoidance",
    ) -> None:
        """Build the pieces.

        Args:
            model: the kinematic model (already placed in the world).
            geometry_model: its collision geometry.
            backend: distance backend that prepares the shapes.
            field: YAML field for error messages.
        """
        built = _pieces(geometry_model, backend, field)
        self.model = model
        self.data = model.createData()
        self.geometry_model = geometry_model
        self.geometry_data = pin.GeometryData(geometry_model)
        self.pieces = tuple(piece for _, piece in built)
        self._joints = [int(obj.parentJoint) for obj, _ in built]
        self.n = model.nv
        self._q: Array | None = None
        self._jacobians_at: Array | None = None

    def update(self, q: Array) -> None:
        """Forward kinematics and the pieces' world placements."""
        q = np.asarray(q, dtype=float)
        if self._q is not None and np.array_equal(q, self._q):
            return
        pin.forwardKinematics(self.model, self.data, q)
        pin.updateGeometryPlacements(self.model, self.data, self.geometry_model, self.geometry_data)
        self._q = q.copy()
        self._jacobians_at = None

    def piece_centers(self) -> Array:
        """World origins of the pieces [P, 3]."""
        return np.array([self.geometry_data.oMg[k].translation for k in range(len(self.pieces))])

    def piece_pose(self, k: int) -> pin.SE3:
        """World placement ``oMg`` of piece ``k``."""
        return self.geometry_data.oMg[k]

    def compute_point_jacobian(self, k: int, point: Array) -> Array:
        """J_v - [p - o_j]× J_ω of the parent joint, world aligned [3, nv]."""
        assert self._q is not None
        if self._jacobians_at is None or not np.array_equal(self._jacobians_at, self._q):
            pin.computeJointJacobians(self.model, self.data, self._q)
            self._jacobians_at = self._q
        joint = self._joints[k]
        if joint == 0:
            return np.zeros((3, self.n))
        J = pin.getJointJacobian(self.model, self.data, joint, pin.LOCAL_WORLD_ALIGNED)
        offset = np.asarray(point) - self.data.oMi[joint].translation
        return J[:3] - _skew(offset) @ J[3:]


class MappedGeometry(PinocchioGeometry):
    """A URDF driven by a model whose q are some of its joints, in another order.

    For built-in models without a URDF of their own (``urdf/pvtol`` draws the
    PVTOL with joints x, z, pitch = the model's (x, y, θ)): coordinate i of
    the model is the Pinocchio coordinate ``index[i]``; Jacobians are taken
    in the model's order.
    """

    def __init__(
        self,
        model: pin.Model,
        geometry_model: pin.GeometryModel,
        index: Sequence[int],
        backend: DistanceBackend,
        field: str = "avoidance",
    ) -> None:
        """Args: as :class:`PinocchioGeometry`, plus the Pinocchio index of each coordinate."""
        super().__init__(model, geometry_model, backend, field)
        self.index = np.asarray(index, dtype=int)
        self.n = len(self.index)

    def update(self, q: Array) -> None:
        """Place the pieces for the model's q (other joints at neutral)."""
        full = pin.neutral(self.model)
        full[self.index] = q
        super().update(full)

    def compute_point_jacobian(self, k: int, point: Array) -> Array:
        """∂p/∂q in the model's coordinates [3, n]."""
        return super().compute_point_jacobian(k, point)[:, self.index]


class PlanarBodyGeometry(AgentGeometry):
    """Pieces rigidly attached to a wheeled base with q = (x, y, θ) (module docstring)."""

    n = 3

    def __init__(self, robot: Any, backend: DistanceBackend, field: str = "avoidance") -> None:
        """Build the pieces in the base frame (wheels and joints at neutral).

        Args:
            robot: a :class:`~nhpbc.robots.RobotDescription` whose root link is
                the base, with its origin at the axle midpoint on the floor.
            backend: distance backend that prepares the shapes.
            field: YAML field for error messages.
        """
        built = _pieces(robot.collision_model, backend, field)
        data = robot.model.createData()
        geometry_data = pin.GeometryData(robot.collision_model)
        pin.forwardKinematics(robot.model, data, pin.neutral(robot.model))
        pin.updateGeometryPlacements(robot.model, data, robot.collision_model, geometry_data)
        self.pieces = tuple(piece for _, piece in built)
        placements = [geometry_data.oMg[k] for k in range(len(self.pieces))]
        self.local_rotations = np.array([p.rotation for p in placements])  # [P, 3, 3]
        self.local_translations = np.array([p.translation for p in placements])  # [P, 3]
        self.radius = float(
            np.max(np.linalg.norm(self.local_translations, axis=1) + self.piece_radii())
        )
        self.update(np.zeros(3))

    @staticmethod
    def rotation(theta: float) -> Array:
        """Rotation about the vertical by θ."""
        c, s = np.cos(theta), np.sin(theta)
        return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])

    def update(self, q: Array) -> None:
        """Store the base pose (placements are computed when first asked for)."""
        self._q = np.asarray(q, dtype=float)
        self._pose: tuple[Array, Array] | None = None
        self._centers: Array | None = None
        self._poses: dict[int, pin.SE3] = {}

    @property
    def _R(self) -> Array:
        return self._placement()[0]

    @property
    def _base(self) -> Array:
        return self._placement()[1]

    def _placement(self) -> tuple[Array, Array]:
        if self._pose is None:
            self._pose = (
                self.rotation(float(self._q[2])),
                np.array([self._q[0], self._q[1], 0.0]),
            )
        return self._pose

    def base(self) -> Array:
        """World position of the axle midpoint [3]."""
        return self._base

    def piece_centers(self) -> Array:
        """World origins of the pieces [P, 3]."""
        if self._centers is None:
            self._centers = self._base + self.local_translations @ self._R.T
        return self._centers

    def bounding_sphere(self) -> tuple[Array, float]:
        """The sphere about the axle midpoint that contains every piece."""
        return self.base(), self.radius

    def piece_pose(self, k: int) -> pin.SE3:
        """World placement of piece ``k`` (computed once per update)."""
        pose = self._poses.get(k)
        if pose is None:
            pose = self._poses[k] = pin.SE3(
                self._R @ self.local_rotations[k], self._base + self._R @ self.local_translations[k]
            )
        return pose

    def compute_point_jacobian(self, k: int, point: Array) -> Array:
        """∂p/∂(x, y, θ) = [e_x, e_y, ẑ × (p - base)] [3, 3]."""
        J = np.zeros((3, 3))
        J[0, 0] = J[1, 1] = 1.0
        J[0, 2] = -(point[1] - self._q[1])
        J[1, 2] = point[0] - self._q[0]
        return J
