"""Rolling without sliding in the plane: the kinematics shared by wheeled models.

q = (x, y, θ); the point (x, y) cannot move sideways:
ẋ sin θ - ẏ cos θ = 0. In PCD form s = (x, y), r = θ,
A_s = (sin θ, -cos θ)ᵀ, D_s = (cos θ, sin θ)ᵀ (the heading) and
S = [[cos θ, 0], [sin θ, 0], [0, 1]]; all derivatives in closed form.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from .model import Array
from .pcd_model import PcdModel


class RollingModel(PcdModel):
    """Base of planar models whose reference point rolls along its heading."""

    n = 3
    k = 1
    n_r = 1
    coordinate_names = ("x", "y", "theta")

    def constraint_matrix_s(self, r: npt.NDArray) -> npt.NDArray:
        """A_s(θ) = (sin θ, -cos θ)^T."""
        return np.array([[np.sin(r[0])], [-np.cos(r[0])]])

    def constraint_matrix_s_jacobian(self, r: Array) -> Array:
        """∂A_s/∂θ = (cos θ, sin θ)^T."""
        return np.array([[[np.cos(r[0])]], [[np.sin(r[0])]]])

    def velocity_basis(self, q: npt.NDArray) -> npt.NDArray:
        """S(θ) = [[cos θ, 0], [sin θ, 0], [0, 1]] (closed form of blockdiag(D_s, 1))."""
        c, s = np.cos(q[2]), np.sin(q[2])
        return np.array([[c, 0.0], [s, 0.0], [0.0, 1.0]], dtype=np.result_type(q, float))

    def velocity_basis_jacobian(self, q: Array) -> Array:
        """∂S/∂q: only ∂S_1/∂θ = (-sin θ, cos θ, 0) is non-zero."""
        dS = np.zeros((3, 2, 3))
        dS[0, 0, 2] = -np.sin(q[2])
        dS[1, 0, 2] = np.cos(q[2])
        return dS

    def unconstrained_basis_s(self, r: npt.NDArray) -> npt.NDArray:
        """D_s(θ) = (cos θ, sin θ)^T: the heading."""
        return np.array([[np.cos(r[0])], [np.sin(r[0])]])

    def unconstrained_basis_s_jacobian(self, r: Array) -> Array:
        """∂D_s/∂θ = (-sin θ, cos θ)^T."""
        return np.array([[[-np.sin(r[0])]], [[np.cos(r[0])]]])
