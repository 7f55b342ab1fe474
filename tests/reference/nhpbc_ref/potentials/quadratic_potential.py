"""Quadratic potential on a subset of the coordinates (paper eq. Vds)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import numpy.typing as npt

from .potential import Array, Potential


class QuadraticPotential(Potential):
    """V(q) = ½ (q_I - q*)^T Q (q_I - q*) on the coordinates ``I``.

    Used for V_ds = ½ (s - s*)^T Q_s (s - s*) and for the second branch
    V_dr = ½ (r - r*)^T Q_r (r - r*).
    """

    def __init__(
        self, weight: npt.ArrayLike, target: npt.ArrayLike, indices: Sequence[int], n: int
    ) -> None:
        """Build the potential.

        Args:
            weight: Q [d, d], symmetric.
            target: q* [d].
            indices: the d coordinates of q that the potential acts on.
            n: size of q.
        """
        self.weight = np.asarray(weight, dtype=float)
        self.target = np.asarray(target, dtype=float)
        self.indices = np.asarray(indices, dtype=int)
        self.n = n
        hessian = np.zeros((n, n))
        hessian[np.ix_(self.indices, self.indices)] = self.weight
        self._hessian = hessian
        self._contiguous = slice(int(self.indices[0]), int(self.indices[-1]) + 1)
        if not np.array_equal(
            self.indices, np.arange(self._contiguous.start, self._contiguous.stop)
        ):
            self._contiguous = None  # type: ignore[assignment]

    def _error(self, q: Array) -> Array:
        part = q[self._contiguous] if self._contiguous is not None else q[self.indices]
        return part - self.target

    def compute_value(self, q: Array) -> float:
        """½ e^T Q e with e = q_I - q*."""
        e = self._error(q)
        return 0.5 * float(e @ self.weight @ e)

    def compute_gradient(self, q: Array) -> Array:
        """Q e embedded in [n]."""
        gradient = np.zeros(self.n)
        if self._contiguous is not None:
            gradient[self._contiguous] = self.weight @ (q[self._contiguous] - self.target)
        else:
            gradient[self.indices] = self.weight @ self._error(q)
        return gradient

    def compute_hessian(self, q: Array) -> Array:
        """Q embedded in [n, n]."""
        return self._hessian
