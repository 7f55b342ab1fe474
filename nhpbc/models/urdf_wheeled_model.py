r"""Wheeled bases from URDF: inertia from Pinocchio, constraints declared by the user.

The URDF gives the body: a planar root joint is attached at ``base_link``
(which must be the midpoint of the driven wheels' axle), the wheels are
locked, and Pinocchio's CRBA gives the body-frame inertia of the whole robot
about that point,

.. math::

    M_b = \begin{bmatrix} m & 0 & -m e \\ 0 & m & m d \\ -m e & m d & I_0 \end{bmatrix},

constant because the robot is one rigid body. In the coordinates
q = (x, y, θ) of the world, q̇ = blockdiag(R(θ), 1) v_b, so
M(θ) = blockdiag(R(θ), 1) M_b blockdiag(R(θ), 1)ᵀ, exact for every θ.

What a URDF cannot say is declared: the nonholonomic constraint A_s(θ),
either a built-in kind or a matrix of expressions in θ parsed by
:mod:`nhpbc.expressions` (whose derivatives are symbolic), and the
actuation: two wheel torques (``differential``), or a force along the
heading and a yaw torque (``force_torque``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from ..exceptions import ConfigurationError, NotFound, NotInPcdClass
from ..expressions import ExpressionMatrix, parse_matrix
from ..linalg import mtv, mv, transpose
from ..robots.loading import load_robot
from .differential_drive import DifferentialDriveParameters
from .model import Array, ReducedState
from .pcd_model import PcdModel
from .rolling import RollingModel, rolling_reduce

#: Built-in constraint kinds: the rolling constraint ẋ sin θ - ẏ cos θ = 0.
CONSTRAINT_KINDS: dict[str, list[list[str | float]]] = {
    "differential_drive": [["sin(theta)"], ["-cos(theta)"]],
    "knife_edge": [["sin(theta)"], ["-cos(theta)"]],
}
ACTUATIONS = ("differential", "force_torque")


@dataclass(frozen=True)
class WheeledBodyInertia:
    """Rigid-body numbers of a wheeled robot about its axle midpoint (base frame).

    Attributes:
        mass: total mass m [kg].
        com_offset: d, centre of mass ahead of the axle [m].
        com_lateral_offset: e, centre of mass to the left [m].
        inertia: I₀, yaw inertia about the axle midpoint [kg m²].
        wheel_radius: R_w [m] (from the wheel's collision cylinder).
        half_track: b [m] (from the wheel joints' placements).
    """

    mass: float
    com_offset: float
    com_lateral_offset: float
    inertia: float
    wheel_radius: float
    half_track: float

    def parameters(self) -> DifferentialDriveParameters:
        """The same numbers as built-in differential-drive parameters."""
        return DifferentialDriveParameters(
            mass=self.mass,
            inertia=self.inertia,
            com_offset=self.com_offset,
            com_lateral_offset=self.com_lateral_offset,
            wheel_radius=self.wheel_radius,
            half_track=self.half_track,
        )


#: Bodies already computed: (resolved path, modification time, size, wheels) -> body.
_BODIES: dict[tuple[object, ...], WheeledBodyInertia] = {}


def wheeled_body_inertia(
    urdf: str,
    wheels: Sequence[str] = ("left_wheel_joint", "right_wheel_joint"),
    field: str = "model",
) -> WheeledBodyInertia:
    """Mass, centre of mass, yaw inertia and wheel geometry from a URDF.

    A file already read (same path, modification time and size, same wheels)
    is not read again: a team of a thousand copies of one robot computes its
    body once.

    Args:
        urdf: path of the robot (``base_link`` at the axle midpoint).
        wheels: the two driven wheel joints (left, right).
        field: YAML field for error messages.
    """
    import os

    key: tuple[object, ...] | None = None
    try:
        status = os.stat(urdf)
        key = (os.path.realpath(urdf), status.st_mtime_ns, status.st_size, tuple(wheels))
    except OSError:
        pass  # load_robot names the problem
    if key is not None and key in _BODIES:
        return _BODIES[key]
    body = _wheeled_body_inertia(urdf, wheels, field)
    if key is not None:
        _BODIES[key] = body
    return body


def _wheeled_body_inertia(urdf: str, wheels: Sequence[str], field: str) -> WheeledBodyInertia:
    robot = load_robot(urdf, field=f"{field}.urdf")
    names = robot.joint_names
    for wheel in wheels:
        if wheel not in names:
            raise NotFound(f"{field}.wheels", "joint", wheel, names)
    placements = [robot.model.jointPlacements[robot.model.getJointId(w)] for w in wheels]
    offsets = [placement.translation for placement in placements]
    half_track = 0.5 * abs(offsets[0][1] - offsets[1][1])
    midpoint = 0.5 * (offsets[0] + offsets[1])
    if np.max(np.abs(midpoint[:2])) > 1e-9:
        raise ConfigurationError(
            f"{field}.wheels",
            f"base_link is not the midpoint of the wheel axle (midpoint at {midpoint.tolist()})",
            "put base_link's origin halfway between the driven wheels",
        )
    radius = _wheel_radius(robot, robot.model.getJointId(wheels[0]), f"{field}.wheels")
    # Whole-body inertia at the root, wheels at rest: a rigid body.
    planar = pin.buildModelFromUrdf(str(robot.urdf_path), pin.JointModelPlanar())
    data = planar.createData()
    q = pin.neutral(planar)
    pin.crba(planar, data, q)
    body = data.Ycrb[1]  # composite inertia of everything carried by the root joint
    mass = float(body.mass)
    lever = body.lever  # centre of mass in the root frame
    inertia_com = body.inertia
    yaw_inertia = float(inertia_com[2, 2] + mass * (lever[0] ** 2 + lever[1] ** 2))
    return WheeledBodyInertia(
        mass=mass,
        com_offset=float(lever[0]),
        com_lateral_offset=float(lever[1]),
        inertia=yaw_inertia,
        wheel_radius=radius,
        half_track=float(half_track),
    )


def _wheel_radius(robot, joint_id: int, field: str) -> float:
    import coal

    for obj in robot.collision_model.geometryObjects:
        if obj.parentJoint == joint_id and isinstance(obj.geometry, coal.Cylinder):
            return float(obj.geometry.radius)
    raise ConfigurationError(
        field, "the wheel has no collision cylinder to take its radius from", "give wheel_radius"
    )


class UrdfWheeledModel(PcdModel):
    """A planar rigid body from URDF with user-declared constraints and actuation.

    ``q = (x, y, θ)`` of the axle midpoint; ``s = (x, y)``, ``r = θ``.
    """

    n, k, n_r = 3, 1, 1
    coordinate_names: tuple[str, ...] = ("x", "y", "theta")

    def __init__(
        self,
        body: WheeledBodyInertia,
        constraint: str | Sequence[Sequence[str | float]] = "differential_drive",
        actuation: str = "differential",
        field: str = "model",
        s_names: Sequence[str] = ("x", "y"),
        r_name: str = "theta",
    ) -> None:
        """Build the model.

        Args:
            body: numbers from :func:`wheeled_body_inertia` (or overridden).
            constraint: a kind from :data:`CONSTRAINT_KINDS`, or A_s(θ) as a
                2 × 1 matrix of expressions in ``theta``.
            actuation: ``differential`` (wheel torques) or ``force_torque``.
            field: YAML field of this model for error messages.
            s_names: names of the constrained coordinates (the planar
                position of base_link), used in messages and logs.
            r_name: name of the free coordinate (the yaw), the only name
                the expressions of A_s may use.
        """
        names = [*s_names, r_name]
        if len(s_names) != 2 or len(set(names)) != 3:
            raise ConfigurationError(
                f"{field}.constraints.split",
                f"needs two s names and one r name, all different; got s = {list(s_names)}, "
                f"r = {r_name}",
            )
        self.coordinate_names = tuple(names)
        self._r_name = r_name
        self.body = body
        # A built-in kind is A_s = (sin r, -cos r): closed forms, no expression evaluation.
        self._rolling = isinstance(constraint, str)
        if isinstance(constraint, str):
            if constraint not in CONSTRAINT_KINDS:
                raise NotFound(
                    f"{field}.constraints", "constraint kind", constraint, list(CONSTRAINT_KINDS)
                )
            entries: Sequence[Sequence[str | float]] = [
                [str(e).replace("theta", r_name) for e in row]
                for row in CONSTRAINT_KINDS[constraint]
            ]
        else:
            entries = constraint
        where = f"{field}.constraints.A_s"
        # Parse against every coordinate so that a dependence on s is named as
        # what it is: a constraint outside the PCD class, not an unknown name.
        self.A_s: ExpressionMatrix = parse_matrix(entries, names, where)
        on_s = sorted(self.A_s.variables - {r_name})
        if on_s:
            raise NotInPcdClass(
                where,
                f"A_s must depend on r only, and it uses {', '.join(on_s)}, an s coordinate",
                1.0,
            )
        if self.A_s.shape != (2, 1):
            raise ConfigurationError(
                f"{field}.constraints.A_s",
                f"expected a 2 x 1 matrix (s = x, y; one constraint), got {self.A_s.shape}",
            )
        if actuation not in ACTUATIONS:
            raise NotFound(f"{field}.actuation", "actuation", actuation, list(ACTUATIONS))
        self.actuation = actuation
        self.m = 2
        self.input_names = (
            ("tau_right", "tau_left") if actuation == "differential" else ("force", "torque")
        )
        m, d, e = body.mass, body.com_offset, body.com_lateral_offset
        self._M_body = np.array([[m, 0.0, -m * e], [0.0, m, m * d], [-m * e, m * d, body.inertia]])

    def pcd_signature(self) -> tuple[str, ...]:
        """The declared A_s, the free coordinate's name, the body and the actuation."""
        return (str(self.A_s), self._r_name, repr(self.body), self.actuation)

    def reduce(self, q: Array, p_t: Array) -> ReducedState:
        """The reduced model; closed form for a built-in constraint kind (it rolls)."""
        if not self._rolling:
            return super().reduce(q, p_t)
        body = self.body
        m, b, R = body.mass, body.half_track, body.wheel_radius
        F_t: list[list[Array | float]] = (
            [[1.0 / R, 1.0 / R], [b / R, -b / R]]
            if self.actuation == "differential"
            else [[1.0, 0.0], [0.0, 1.0]]
        )
        return rolling_reduce(
            q, p_t, m, m * body.com_offset, m * body.com_lateral_offset, body.inertia, F_t
        )

    # -- inertia: the body inertia rotated into world coordinates -------------

    @staticmethod
    def _rotation(theta: npt.NDArray) -> npt.NDArray:
        """T(θ) = blockdiag(R(θ), 1) [..., 3, 3] and its derivative ∂T/∂θ."""
        c, s = np.cos(theta), np.sin(theta)
        T = np.zeros(np.shape(theta) + (3, 3), dtype=np.result_type(theta, float))
        T[..., 0, 0] = T[..., 1, 1] = c
        T[..., 0, 1] = -s
        T[..., 1, 0] = s
        T[..., 2, 2] = 1.0
        return T

    @staticmethod
    def _rotation_derivative(theta: npt.NDArray) -> npt.NDArray:
        c, s = np.cos(theta), np.sin(theta)
        dT = np.zeros(np.shape(theta) + (3, 3), dtype=np.result_type(theta, float))
        dT[..., 0, 0] = dT[..., 1, 1] = -s
        dT[..., 0, 1] = -c
        dT[..., 1, 0] = c
        return dT

    def mass_matrix(self, q: npt.NDArray) -> npt.NDArray:
        """M(θ) = T(θ) M_b T(θ)ᵀ with T = blockdiag(R(θ), 1)."""
        T = self._rotation(q[..., 2])
        return T @ self._M_body @ transpose(T)

    def mass_matrix_jacobian(self, q: Array) -> Array:
        """∂M/∂θ = T' M_b Tᵀ + T M_b T'ᵀ; zero for x and y."""
        T = self._rotation(q[..., 2])
        dT = self._rotation_derivative(q[..., 2])
        dM = np.zeros(q.shape[:-1] + (3, 3, 3))
        dM[..., 2] = dT @ self._M_body @ transpose(T) + T @ self._M_body @ transpose(dT)
        return dM

    def input_matrix(self, q: Array) -> Array:
        """Wheel torques (differential) or blade force and torque (force_torque)."""
        theta = q[..., 2]
        c, s = np.cos(theta), np.sin(theta)
        F = np.zeros(theta.shape + (3, 2))
        if self.actuation == "differential":
            b, R = self.body.half_track, self.body.wheel_radius
            F[..., 0, 0] = F[..., 0, 1] = c / R
            F[..., 1, 0] = F[..., 1, 1] = s / R
            F[..., 2, 0] = b / R
            F[..., 2, 1] = -b / R
            return F
        F[..., 0, 0] = c
        F[..., 1, 0] = s
        F[..., 2, 1] = 1.0
        return F

    # -- the declared constraint ---------------------------------------------

    def constraint_matrix_s(self, r: npt.NDArray) -> npt.NDArray:
        """A_s(θ) [..., 2, 1] from the parsed expressions (closed form for a built-in kind)."""
        if self._rolling:
            return RollingModel.constraint_matrix_s(self, r)  # type: ignore[arg-type]
        values = self.A_s.evaluate({self._r_name: r[..., 0]})  # [2, 1, ...]
        return np.moveaxis(np.asarray(values), (0, 1), (-2, -1))

    def constraint_matrix_s_jacobian(self, r: Array) -> Array:
        """∂A_s/∂θ [..., 2, 1, 1] from the symbolic derivative of the expressions."""
        if self._rolling:
            return RollingModel.constraint_matrix_s_jacobian(self, r)  # type: ignore[arg-type]
        values = self.A_s.evaluate_jacobian({self._r_name: r[..., 0]}, [self._r_name])
        return np.moveaxis(np.asarray(values), (0, 1, 2), (-3, -2, -1))

    def velocity_basis(self, q: npt.NDArray) -> npt.NDArray:
        """S(θ) = blockdiag(D_s, 1); closed form for a built-in kind (the heading)."""
        if not self._rolling:
            return super().velocity_basis(q)
        return RollingModel.velocity_basis(self, q)  # type: ignore[arg-type]

    def velocity_basis_jacobian(self, q: Array) -> Array:
        """∂S/∂q; closed form for a built-in kind: only ∂S_1/∂θ ≠ 0."""
        if not self._rolling:
            return super().velocity_basis_jacobian(q)
        return RollingModel.velocity_basis_jacobian(self, q)  # type: ignore[arg-type]

    def _velocity_quadratic(self, q: Array, qdot: Array) -> Array:
        """q̇ᵀ (∂M/∂q_l) q̇: only l = θ, 2 q̇ᵀ T' M_b Tᵀ q̇."""
        T = self._rotation(q[..., 2])
        dT = self._rotation_derivative(q[..., 2])
        out = np.zeros(qdot.shape)
        out[..., 2] = 2.0 * np.sum(mtv(dT, qdot) * mv(self._M_body, mtv(T, qdot)), axis=-1)
        return out

    def unconstrained_basis_s(self, r: npt.NDArray) -> npt.NDArray:
        """D_s = (-a₂, a₁): the generalized cross product of the base class, in closed form."""
        A = self.constraint_matrix_s(r)
        return np.stack([-A[..., 1, 0], A[..., 0, 0]], axis=-1)[..., None]

    def unconstrained_basis_s_jacobian(self, r: Array) -> Array:
        """∂D_s/∂θ with D_s = (-a₂, a₁) the cross product of A_s = (a₁, a₂)."""
        dA = self.constraint_matrix_s_jacobian(r)  # [..., 2, 1, 1]
        return np.stack([-dA[..., 1, 0, 0], dA[..., 0, 0, 0]], axis=-1)[..., None, None]

    def describe(self) -> str:
        """Short description."""
        body = self.body
        return (
            f"urdf_wheeled(m={body.mass:.4g}, I0={body.inertia:.4g}, d={body.com_offset:.4g}, "
            f"R_w={body.wheel_radius:.4g}, b={body.half_track:.4g}, A_s={self.A_s}, "
            f"{self.actuation})"
        )
