r"""Fully actuated holonomic robots from URDF, with Pinocchio (THEORY §8).

The robot is a ``ConstrainedModel`` without constraints (k = 0, S = I,
p̃ = p = M(q) q̇) and with F = I (one torque per joint). Pinocchio gives
M(q) (CRBA), the gravity torque g(q), the potential energy and the Coriolis
matrix C(q, q̇). The gradient of the Hamiltonian at fixed momenta needs
∂T/∂q at fixed velocity, which equals Cᵀ q̇ for any factorisation with
Ṁ = C + Cᵀ (Pinocchio's): ∂H/∂q = g(q) - C(q, q̇)ᵀ q̇.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from ..checks import as_vector
from ..exceptions import ConfigurationError, NotFound
from ..robots.loading import RobotDescription
from .model import Array, ConstrainedModel, ReducedState


class PinocchioModel(ConstrainedModel):
    """A fixed-base, fully actuated robot whose joints each have one coordinate.

    Attributes:
        robot: the loaded description (model and geometry).
    """

    k = 0

    def __init__(
        self, robot: RobotDescription, armature: float | Sequence[float] | None = None
    ) -> None:
        """Wrap a loaded robot.

        Args:
            robot: from :func:`nhpbc.robots.load_robot`.
            armature: reflected rotor inertia per joint [kg m²] added to M's
                diagonal (Pinocchio's ``model.armature``); a scalar applies to
                every joint. URDF has no armature tag, so it is given here.
        """
        model = robot.model
        if model.nq != model.nv:
            bad = [
                str(model.names[j])
                for j in range(1, model.njoints)
                if model.joints[j].nq != model.joints[j].nv
            ]
            raise ConfigurationError(
                "",
                f"joints with cos/sin coordinates (continuous) are not supported: {', '.join(bad)}",
                "make them revolute joints with position limits in the URDF",
            )
        self.robot = robot
        self.pin_model = model
        self.data = model.createData()
        self.n = model.nv
        self.m = model.nv
        self.coordinate_names = tuple(robot.joint_names)
        self.input_names = tuple(f"tau_{name}" for name in robot.joint_names)
        if armature is not None:
            values = np.atleast_1d(np.asarray(armature, dtype=float))
            if values.size == 1:
                values = np.full(self.n, float(values[0]))
            if values.shape != (self.n,):
                raise ConfigurationError(
                    "armature",
                    f"needs one value or one per joint ({self.n}), got {values.size}",
                    f"joints: {', '.join(robot.joint_names)}",
                )
            if np.any(values < 0):
                raise ConfigurationError("armature", "must be ≥ 0")
            model.armature = np.array(values)
        self._identity = np.eye(self.n)
        self._zeros_basis_jacobian = np.zeros((self.n, self.n, self.n))
        self._zero_Y = np.zeros((self.n, self.n))
        self._zero_Y.setflags(write=False)
        # Recent Pinocchio fills both triangles of M in CRBA; older versions
        # only the upper one. Check once instead of symmetrising every call.
        q_test = (
            pin.randomConfiguration(model)
            if np.all(np.isfinite(model.upperPositionLimit))
            else pin.neutral(model)
        )
        M_test = pin.crba(model, self.data, q_test).copy()
        self._crba_full = bool(np.allclose(M_test, M_test.T))
        M_inv = pin.computeMinverse(model, self.data, q_test)
        self._minverse_full = bool(np.allclose(M_inv, M_inv.T))

    # -- declared pieces -----------------------------------------------------

    def mass_matrix(self, q: npt.NDArray) -> npt.NDArray:
        """M(q) from CRBA (symmetrised; armature included)."""
        M = pin.crba(self.pin_model, self.data, np.asarray(q, dtype=float))
        if self._crba_full:
            return M.copy()
        return np.triu(M) + np.triu(M, 1).T

    def mass_matrix_jacobian(self, q: Array) -> Array:
        """∂M/∂q [n, n, n] from Pinocchio's RNEA derivatives.

        With v = 0, rnea(q, 0, e_j) = M(q) e_j + g(q), so ∂(M e_j)/∂q is the
        difference of the q-derivatives of RNEA at a = e_j and at a = 0.
        """
        model, data = self.pin_model, self.data
        zero = np.zeros(self.n)
        base = pin.computeRNEADerivatives(model, data, q, zero, zero)[0].copy()
        dM = np.empty((self.n, self.n, self.n))
        for j in range(self.n):
            dtau_dq = pin.computeRNEADerivatives(model, data, q, zero, self._identity[j])[0]
            dM[:, j, :] = dtau_dq - base
        return dM

    def _inverse_mass(self, q: Array) -> Array:
        M_inv = pin.computeMinverse(self.pin_model, self.data, q)
        if self._minverse_full:
            return M_inv
        return np.triu(M_inv) + np.triu(M_inv, 1).T

    def potential(self, q: Array) -> float:
        """Gravitational potential energy [J]."""
        return float(pin.computePotentialEnergy(self.pin_model, self.data, q))

    def potential_gradient(self, q: Array) -> Array:
        """Gravity torque g(q) = ∂V/∂q."""
        return pin.computeGeneralizedGravity(self.pin_model, self.data, q).copy()

    def input_matrix(self, q: Array) -> Array:
        """F = I: every joint is actuated."""
        return self._identity

    def velocity_basis(self, q: npt.NDArray) -> npt.NDArray:
        """S = I: no constraints."""
        return self._identity

    def velocity_basis_jacobian(self, q: Array) -> Array:
        """∂S/∂q = 0."""
        return self._zeros_basis_jacobian

    def constraint_matrix(self, q: npt.NDArray) -> npt.NDArray:
        """No constraints: A is n × 0."""
        return np.zeros((self.n, 0))

    # -- the reduced model, specialised (S = I, Y = 0) -----------------------

    def reduce(self, q: Array, p_t: Array) -> ReducedState:
        """All terms at (q, p) with Pinocchio; see the module docstring."""
        model, data = self.pin_model, self.data
        M = self.mass_matrix(q)
        # Pinocchio's M⁻¹ (from the articulated-body recursion) is cheaper
        # than a dense solve; checked once at construction to be symmetric.
        nu = self._inverse_mass(q) @ p_t
        C = pin.computeCoriolisMatrix(model, data, q, nu)
        g = pin.computeGeneralizedGravity(model, data, q).copy()
        return ReducedState(
            q=q,
            p_t=p_t,
            S=self._identity,
            M=M,
            M_t=M,
            F_t=self._identity,
            nu=nu,
            qdot=nu,
            p=p_t,
            Y=self._zero_Y,
            dH_dq=g - nu @ C,
            dV_dq=g,
        )

    # -- kinematics ------------------------------------------------------------

    def frame_id(self, frame: str, field: str = "frame") -> int:
        """Index of a frame, with the list of frames when it does not exist."""
        if not self.pin_model.existFrame(frame):
            raise NotFound(field, "frame", frame, self.robot.frame_names)
        return int(self.pin_model.getFrameId(frame))

    def frame_position(self, q: Array, frame_id: int) -> Array:
        """World position of a frame [3]."""
        pin.framesForwardKinematics(self.pin_model, self.data, q)
        return self.data.oMf[frame_id].translation.copy()

    def frame_position_jacobian(self, q: Array, frame_id: int) -> tuple[Array, Array]:
        """World position [3] and its Jacobian ∂x/∂q [3, n] of a frame."""
        J = pin.computeFrameJacobian(
            self.pin_model, self.data, q, frame_id, pin.LOCAL_WORLD_ALIGNED
        )
        # computeFrameJacobian ran the forward kinematics of q.
        return self.data.oMf[frame_id].translation.copy(), J[:3].copy()

    def neutral(self) -> Array:
        """Pinocchio's neutral configuration."""
        return pin.neutral(self.pin_model)

    def check_configuration(self, q: npt.ArrayLike, field: str) -> Array:
        """Q as a vector of the right length, inside the joint limits."""
        q = as_vector(q, self.n, field)
        lower = self.pin_model.lowerPositionLimit
        upper = self.pin_model.upperPositionLimit
        outside = np.flatnonzero((q < lower - 1e-9) | (q > upper + 1e-9))
        if outside.size:
            i = int(outside[0])
            raise ConfigurationError(
                field,
                f"{self.coordinate_names[i]} = {q[i]:.4g} is outside its limits "
                f"[{lower[i]:.4g}, {upper[i]:.4g}]",
            )
        return q

    def describe(self) -> str:
        """Short description."""
        return f"urdf({self.robot.name}, {self.n} joints, source {self.robot.source})"
