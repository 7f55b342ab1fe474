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
from .model import Array, ConstrainedModel, ReducedState, reduce_unit_inertia


@dataclass(frozen=True)
class CartPendulumParameters:
    """Attributes: pole length L [m] and gravity g [m/s²]."""

    length: float = 1.0
    gravity: float = 9.81

    def __post_init__(self) -> None:
        check_positive(self.length, "length")
        check_positive(self.gravity, "gravity")


class CartPendulumModel(ConstrainedModel):
    """The normalised cart–pendulum (see module docstring).

    Every method takes q [..., 2] with any leading batch axes; after
    :func:`nhpbc.batching.stack` the parameters (and a, b) may be arrays [N]
    that broadcast against them.
    """

    n, k, m = 2, 0, 1
    coordinate_names = ("phi", "x")
    input_names = ("cart_acceleration",)

    def __init__(self, parameters: CartPendulumParameters | None = None) -> None:
        """Build the model (default L = 1 m, g = 9.81 m/s²)."""
        self.parameters = parameters or CartPendulumParameters()
        self.a = self.parameters.gravity / self.parameters.length
        self.b = 1.0 / self.parameters.length
        self._identity = np.eye(2)
        self._zeros = np.zeros((2, 2, 2))

    def mass_matrix(self, q: npt.NDArray) -> npt.NDArray:
        """M = I₂ [2, 2] (constant: it broadcasts over the batch)."""
        return self._identity

    def mass_matrix_jacobian(self, q: Array) -> Array:
        """Constant inertia: zeros [2, 2, 2] (broadcast over the batch)."""
        return self._zeros

    def _velocity_quadratic(self, q: Array, qdot: Array) -> Array:
        return np.zeros(qdot.shape)

    def potential(self, q: Array) -> Array:
        """V = a cos φ [...]."""
        return self.a * np.cos(q[..., 0])  # type: ignore[no-any-return]

    def potential_gradient(self, q: Array) -> Array:
        """∂V/∂q = (-a sin φ, 0) [..., 2]."""
        gradient = np.zeros(q.shape, dtype=np.result_type(q, float))
        gradient[..., 0] = -self.a * np.sin(q[..., 0])
        return gradient

    def input_matrix(self, q: Array) -> Array:
        """F = (-b cos φ, 1)ᵀ [..., 2, 1]."""
        phi = q[..., 0]
        F = np.empty(phi.shape + (2, 1), dtype=np.result_type(q, float))
        F[..., 0, 0] = -self.b * np.cos(phi)
        F[..., 1, 0] = 1.0
        return F

    def constraint_matrix(self, q: npt.NDArray) -> npt.NDArray:
        """No constraints: [..., 2, 0]."""
        return np.zeros(q.shape + (0,))

    def velocity_basis(self, q: npt.NDArray) -> npt.NDArray:
        """S = I [2, 2] (broadcast over the batch)."""
        return self._identity

    def velocity_basis_jacobian(self, q: Array) -> Array:
        """∂S/∂q = 0 [2, 2, 2] (broadcast over the batch)."""
        return self._zeros

    def reduce(self, q: Array, p_t: Array) -> ReducedState:
        """The reduced model in closed form (M = S = I: p̃ = p = q̇, Y = 0)."""
        return reduce_unit_inertia(self, q, p_t)

    def describe(self) -> str:
        """Short description."""
        return f"cart_pendulum(L={self.parameters.length}, g={self.parameters.gravity})"
