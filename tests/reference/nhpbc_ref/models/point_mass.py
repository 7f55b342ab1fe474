"""A point mass in R^d with a force on every axis (Valk & Keviczky 2018's leader)."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from ..checks import check_positive
from ..exceptions import ConfigurationError
from .model import Array, ConstrainedModel


class PointMassModel(ConstrainedModel):
    """M = m I_d, V = 0, F = I_d, no constraints."""

    k = 0

    def __init__(self, mass: float = 1.0, dim: int = 1) -> None:
        """Args: mass: m [kg]; dim: number of axes d."""
        self.mass = check_positive(mass, "mass")
        if dim < 1:
            raise ConfigurationError("dim", "must be at least 1")
        self.n = self.m = int(dim)
        self.coordinate_names = tuple(f"x{i + 1}" if dim > 1 else "x" for i in range(dim))
        self.input_names = tuple(f"f{i + 1}" if dim > 1 else "f" for i in range(dim))
        self._M = self.mass * np.eye(dim)
        self._identity = np.eye(dim)

    def mass_matrix(self, q: npt.NDArray) -> npt.NDArray:
        """M = m I."""
        return self._M

    def mass_matrix_jacobian(self, q: Array) -> Array:
        """Constant inertia."""
        return np.zeros((self.n, self.n, self.n))

    def _velocity_quadratic(self, q: Array, qdot: Array) -> Array:
        return np.zeros(self.n)

    def input_matrix(self, q: Array) -> Array:
        """F = I."""
        return self._identity

    def constraint_matrix(self, q: npt.NDArray) -> npt.NDArray:
        """No constraints."""
        return np.zeros((self.n, 0))

    def velocity_basis(self, q: npt.NDArray) -> npt.NDArray:
        """S = I."""
        return self._identity

    def velocity_basis_jacobian(self, q: Array) -> Array:
        """∂S/∂q = 0."""
        return np.zeros((self.n, self.n, self.n))

    def describe(self) -> str:
        """Short description."""
        return f"point_mass(m={self.mass}, dim={self.n})"
