"""Task-space potential on the world position of a robot frame (THEORY §8).

V(q) = ½ (x(q) - x*)^T K (x(q) - x*), with x(q) the frame's position from
Pinocchio's forward kinematics and ∂V/∂q = J(q)^T K (x(q) - x*) through the
frame Jacobian (LOCAL_WORLD_ALIGNED, linear part). Over a batch axis
(:mod:`nhpbc.batching`) the model, frame, target and weight are the
members' own: ``frame_id`` [N], ``target`` [N, 3], ``weight`` [N, 3, 3], or
shared.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from ..linalg import mtv, mv, quadratic
from ..models.pinocchio_model import PinocchioModel
from .potential import Array, Potential


class FramePositionPotential(Potential):
    """½ ‖x_frame(q) - x*‖²_K for a frame of a Pinocchio model."""

    def __init__(
        self, model: PinocchioModel, frame_id: int, target: npt.ArrayLike, weight: npt.ArrayLike
    ) -> None:
        """Build the potential.

        Args:
            model: the robot.
            frame_id: Pinocchio frame index (see :meth:`PinocchioModel.frame_id`).
            target: x* in the world [3].
            weight: K [3, 3], symmetric positive definite.
        """
        self.model = model
        self.frame_id = frame_id
        self.target = np.asarray(target, dtype=float)
        self.weight = np.asarray(weight, dtype=float)

    def compute_value(self, q: Array) -> Array:
        """½ eᵀ K e with e = x(q) - x* [...]."""
        e = self.model.frame_position(q, self.frame_id) - self.target
        return 0.5 * quadratic(self.weight, e)

    def compute_gradient(self, q: Array) -> Array:
        """Jᵀ K e [..., n]."""
        x, J = self.model.frame_position_jacobian(q, self.frame_id)
        return mtv(J, mv(self.weight, x - self.target))
