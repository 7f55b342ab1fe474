"""Knife edge (docs/theory.md §3).

``q = (x, y, θ)``; the blade cannot slide sideways. Inputs: a force along
the blade and a steering torque. ``M = diag(m, m, J)``, ``F̃ = I₂``, ``Y = 0``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from ..checks import check_positive
from .model import Array
from .rolling import RollingModel


@dataclass(frozen=True)
class KnifeEdgeParameters:
    """Physical parameters of a knife edge.

    Attributes:
        mass: mass m [kg].
        inertia: yaw inertia J [kg m²].
    """

    mass: float = 1.0
    inertia: float = 1.0

    def __post_init__(self) -> None:
        check_positive(self.mass, "mass")
        check_positive(self.inertia, "inertia")


class KnifeEdgeModel(RollingModel):
    """Knife edge (see module docstring)."""

    m = 2
    input_names = ("force", "torque")

    def __init__(self, parameters: KnifeEdgeParameters | None = None) -> None:
        """Build the model; parameters default to m = J = 1."""
        self.parameters = parameters or KnifeEdgeParameters()
        par = self.parameters
        self._M = np.diag([par.mass, par.mass, par.inertia])

    def mass_matrix(self, q: npt.NDArray) -> npt.NDArray:
        """M = diag(m, m, J)."""
        return self._M

    def mass_matrix_jacobian(self, q: Array) -> Array:
        """Constant inertia: zero."""
        return np.zeros((3, 3, 3))

    def _velocity_quadratic(self, q: Array, qdot: Array) -> Array:
        return np.zeros(3)

    def input_matrix(self, q: Array) -> Array:
        """F(θ) = [[cos θ, 0], [sin θ, 0], [0, 1]]."""
        c, s = np.cos(q[2]), np.sin(q[2])
        return np.array([[c, 0.0], [s, 0.0], [0.0, 1.0]])

    def describe(self) -> str:
        """Short description for summaries."""
        par = self.parameters
        return f"knife_edge(m={par.mass}, J={par.inertia})"
