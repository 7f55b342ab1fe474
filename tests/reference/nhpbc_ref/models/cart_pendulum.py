r"""Cart–pendulum, feedback-linearised (Acosta et al. 2005; THEORY §7, §10).

q = (φ, x): φ the pole angle (0 upright), x the cart position; the input τ
is the cart acceleration. With a = g/L and b = 1/L,

.. math::

    M = I_2, \qquad V = a \cos φ, \qquad F = (-b \cos φ, 1)^T,

so L φ̈ = g sin φ - τ cos φ and ẍ = τ; F^⊥ = (1, b cos φ).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from ..checks import check_positive
from .model import Array, ConstrainedModel


@dataclass(frozen=True)
class CartPendulumParameters:
    """Attributes: pole length L [m] and gravity g [m/s²]."""

    length: float = 1.0
    gravity: float = 9.81

    def __post_init__(self) -> None:
        check_positive(self.length, "length")
        check_positive(self.gravity, "gravity")


class CartPendulumModel(ConstrainedModel):
    """The normalised cart–pendulum (see module docstring)."""

    n, k, m = 2, 0, 1
    coordinate_names = ("phi", "x")
    input_names = ("cart_acceleration",)

    def __init__(self, parameters: CartPendulumParameters | None = None) -> None:
        """Build the model (default L = 1 m, g = 9.81 m/s²)."""
        self.parameters = parameters or CartPendulumParameters()
        self.a = self.parameters.gravity / self.parameters.length
        self.b = 1.0 / self.parameters.length
        self._identity = np.eye(2)

    def mass_matrix(self, q: npt.NDArray) -> npt.NDArray:
        """M = I₂."""
        return self._identity

    def mass_matrix_jacobian(self, q: Array) -> Array:
        """Constant inertia."""
        return np.zeros((2, 2, 2))

    def _velocity_quadratic(self, q: Array, qdot: Array) -> Array:
        return np.zeros(2)

    def potential(self, q: Array) -> float:
        """V = a cos φ."""
        return float(self.a * np.cos(q[0]))

    def potential_gradient(self, q: Array) -> Array:
        """∂V/∂q = (-a sin φ, 0)."""
        return np.array([-self.a * np.sin(q[0]), 0.0])

    def input_matrix(self, q: Array) -> Array:
        """F = (-b cos φ, 1)ᵀ."""
        return np.array([[-self.b * np.cos(q[0])], [1.0]])

    def constraint_matrix(self, q: npt.NDArray) -> npt.NDArray:
        """No constraints."""
        return np.zeros((2, 0))

    def velocity_basis(self, q: npt.NDArray) -> npt.NDArray:
        """S = I."""
        return self._identity

    def velocity_basis_jacobian(self, q: Array) -> Array:
        """∂S/∂q = 0."""
        return np.zeros((2, 2, 2))

    def describe(self) -> str:
        """Short description."""
        return f"cart_pendulum(L={self.parameters.length}, g={self.parameters.gravity})"
