"""Base class of desired potentials V_d(q).

A potential returns its value and its gradient with respect to the whole
configuration ``q`` [..., n] (any leading batch axes: none for one agent,
[N] for a group, see :mod:`nhpbc.batching`); controllers sum potentials and
always use the full gradient ∂V_d/∂q in the control law (docs/theory.md §4).
Potentials that shape the constrained coordinates also give their Hessian,
which the steering potential of the proposed method needs for its own
gradient.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Sequence

import numpy as np
import numpy.typing as npt

Array = npt.NDArray[np.float64]


class Potential(ABC):
    """A scalar function V(q) with gradient (and optionally Hessian)."""

    @abstractmethod
    def compute_value(self, q: Array) -> Array:
        """V(q), one per member [J]."""

    @abstractmethod
    def compute_gradient(self, q: Array) -> Array:
        """∂V/∂q [..., n]."""

    def compute_hessian(self, q: Array) -> Array:
        """∂²V/∂q² [..., n, n]; only potentials that feed a steering term need it."""
        raise NotImplementedError(f"{type(self).__name__} has no Hessian")


class SumPotential(Potential):
    """Sum of potentials: V = Σ V_i."""

    def __init__(self, terms: Sequence[Potential]) -> None:
        """Args: terms: the potentials to add."""
        self.terms = tuple(terms)

    def compute_value(self, q: Array) -> Array:
        """Σ V_i(q)."""
        value = self.terms[0].compute_value(q)
        for term in self.terms[1:]:
            value = value + term.compute_value(q)
        return value

    def compute_gradient(self, q: Array) -> Array:
        """Σ ∂V_i/∂q."""
        gradient = self.terms[0].compute_gradient(q)
        for term in self.terms[1:]:
            gradient = gradient + term.compute_gradient(q)
        return gradient

    def compute_hessian(self, q: Array) -> Array:
        """Σ ∂²V_i/∂q²."""
        hessian = self.terms[0].compute_hessian(q)
        for term in self.terms[1:]:
            hessian = hessian + term.compute_hessian(q)
        return hessian


class ZeroPotential(Potential):
    """V = 0 (a body with no potential of its own, e.g. a team leader)."""

    def __init__(self, n: int) -> None:
        """Args: n: size of q."""
        self.n = n

    def compute_value(self, q: Array) -> Array:
        """0 [...]."""
        return np.zeros(q.shape[:-1])

    def compute_gradient(self, q: Array) -> Array:
        """Zeros [..., n]."""
        return np.zeros(q.shape)

    def compute_hessian(self, q: Array) -> Array:
        """Zeros [..., n, n]."""
        return np.zeros(q.shape + (self.n,))
