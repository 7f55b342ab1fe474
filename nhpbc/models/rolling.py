"""Rolling without sliding in the plane: the kinematics shared by wheeled models.

q = (x, y, θ); the point (x, y) cannot move sideways:
ẋ sin θ - ẏ cos θ = 0. In PCD form s = (x, y), r = θ,
A_s = (sin θ, -cos θ)ᵀ, D_s = (cos θ, sin θ)ᵀ (the heading) and
S = [[cos θ, 0], [sin θ, 0], [0, 1]]; all derivatives in closed form.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from ..linalg import matrix
from .model import Array
from .pcd_model import PcdModel


class RollingModel(PcdModel):
    """Base of planar models whose reference point rolls along its heading."""

    n = 3
    k = 1
    n_r = 1
    coordinate_names = ("x", "y", "theta")

    def constraint_matrix_s(self, r: npt.NDArray) -> npt.NDArray:
        """A_s(θ) = (sin θ, -cos θ)^T [..., 2, 1]."""
        theta = r[..., 0]
        if np.iscomplexobj(r):
            return np.stack([np.sin(theta), -np.cos(theta)], axis=-1)[..., None]
        return matrix([[np.sin(theta)], [-np.cos(theta)]])

    def constraint_matrix_s_jacobian(self, r: Array) -> Array:
        """∂A_s/∂θ = (cos θ, sin θ)^T [..., 2, 1, 1]."""
        theta = r[..., 0]
        return matrix([[np.cos(theta)], [np.sin(theta)]])[..., None]

    def velocity_basis(self, q: npt.NDArray) -> npt.NDArray:
        """S(θ) = [[cos θ, 0], [sin θ, 0], [0, 1]] (closed form of blockdiag(D_s, 1))."""
        theta = q[..., 2]
        if np.iscomplexobj(q) or theta.ndim:
            S = np.zeros(theta.shape + (3, 2), dtype=np.result_type(q, float))
            S[..., 0, 0] = np.cos(theta)
            S[..., 1, 0] = np.sin(theta)
            S[..., 2, 1] = 1.0
            return S
        return matrix([[np.cos(theta), 0.0], [np.sin(theta), 0.0], [0.0, 1.0]])

    def velocity_basis_jacobian(self, q: Array) -> Array:
        """∂S/∂q: only ∂S_1/∂θ = (-sin θ, cos θ, 0) is non-zero."""
        theta = q[..., 2]
        dS = np.zeros(theta.shape + (3, 2, 3))
        dS[..., 0, 0, 2] = -np.sin(theta)
        dS[..., 1, 0, 2] = np.cos(theta)
        return dS

    def unconstrained_basis_s(self, r: npt.NDArray) -> npt.NDArray:
        """D_s(θ) = (cos θ, sin θ)^T: the heading [..., 2, 1]."""
        theta = r[..., 0]
        return np.stack([np.cos(theta), np.sin(theta)], axis=-1)[..., None]

    def unconstrained_basis_s_jacobian(self, r: Array) -> Array:
        """∂D_s/∂θ = (-sin θ, cos θ)^T [..., 2, 1, 1]."""
        theta = r[..., 0]
        return np.stack([-np.sin(theta), np.cos(theta)], axis=-1)[..., None, None]
