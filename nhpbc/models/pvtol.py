r"""Planar vertical take-off and landing aircraft, normalised (THEORY §7).

The model of Acosta et al. 2005 as used by Valk & Keviczky 2018: scaled
coordinates q = (x, y, θ), M = I₃, two inputs and

.. math::

    F(θ) = \begin{bmatrix} 1 & 0 \\ 0 & 1 \\ \cos θ / ε & \sin θ / ε \end{bmatrix},
    \qquad V(θ) = (g / ε) \cos θ,

so F^⊥ = (cos θ, sin θ, -ε): the aircraft is underactuated (3 coordinates,
2 inputs) and holonomic (no constraints, S = I).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from ..checks import check_positive
from .model import Array, ConstrainedModel, ReducedState, reduce_unit_inertia


@dataclass(frozen=True)
class PvtolParameters:
    """Attributes: gravity g [m/s²] and the coupling ε (scaled)."""

    gravity: float = 9.81
    epsilon: float = 0.1

    def __post_init__(self) -> None:
        check_positive(self.gravity, "gravity")
        check_positive(self.epsilon, "epsilon")


class PvtolModel(ConstrainedModel):
    """Normalised PVTOL aircraft (see module docstring).

    Every method takes q [..., 3] with any leading batch axes; after
    :func:`nhpbc.batching.stack` the parameters g and ε may be arrays [N]
    that broadcast against them.
    """

    n, k, m = 3, 0, 2
    # θ is the roll angle; named so that plots do not take it for a heading.
    coordinate_names = ("x", "y", "roll")
    input_names = ("u1", "u2")

    def __init__(self, parameters: PvtolParameters | None = None) -> None:
        """Build the model (default g = 9.81, ε = 0.1)."""
        self.parameters = parameters or PvtolParameters()
        self._identity = np.eye(3)
        self._zeros = np.zeros((3, 3, 3))

    def mass_matrix(self, q: npt.NDArray) -> npt.NDArray:
        """M = I₃ [3, 3] (constant: it broadcasts over the batch)."""
        return self._identity

    def mass_matrix_jacobian(self, q: Array) -> Array:
        """Constant inertia: zeros [3, 3, 3] (broadcast over the batch)."""
        return self._zeros

    def _velocity_quadratic(self, q: Array, qdot: Array) -> Array:
        return np.zeros(qdot.shape)

    def potential(self, q: Array) -> Array:
        """V = (g/ε) cos θ [...]."""
        par = self.parameters
        return par.gravity / par.epsilon * np.cos(q[..., 2])  # type: ignore[no-any-return]

    def potential_gradient(self, q: Array) -> Array:
        """∂V/∂q = (0, 0, -(g/ε) sin θ) [..., 3]."""
        par = self.parameters
        gradient = np.zeros(q.shape, dtype=np.result_type(q, float))
        gradient[..., 2] = -par.gravity / par.epsilon * np.sin(q[..., 2])
        return gradient

    def input_matrix(self, q: Array) -> Array:
        """F(θ) of the module docstring [..., 3, 2]."""
        eps = self.parameters.epsilon
        theta = q[..., 2]
        F = np.zeros(theta.shape + (3, 2), dtype=np.result_type(q, float))
        F[..., 0, 0] = F[..., 1, 1] = 1.0
        F[..., 2, 0] = np.cos(theta) / eps
        F[..., 2, 1] = np.sin(theta) / eps
        return F

    def constraint_matrix(self, q: npt.NDArray) -> npt.NDArray:
        """No constraints: [..., 3, 0]."""
        return np.zeros(q.shape + (0,))

    def velocity_basis(self, q: npt.NDArray) -> npt.NDArray:
        """S = I [3, 3] (broadcast over the batch)."""
        return self._identity

    def velocity_basis_jacobian(self, q: Array) -> Array:
        """∂S/∂q = 0 [3, 3, 3] (broadcast over the batch)."""
        return self._zeros

    def reduce(self, q: Array, p_t: Array) -> ReducedState:
        """The reduced model in closed form (M = S = I: p̃ = p = q̇, Y = 0)."""
        return reduce_unit_inertia(self, q, p_t)

    def describe(self) -> str:
        """Short description."""
        par = self.parameters
        return f"pvtol(g={par.gravity}, epsilon={par.epsilon})"
