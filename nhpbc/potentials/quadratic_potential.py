"""Quadratic potential on a subset of the coordinates (paper eq. Vds)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import numpy.typing as npt

from ..linalg import mv, quadratic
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
            weight: Q [..., d, d], symmetric.
            target: q* [..., d].
            indices: the d coordinates of q that the potential acts on.
            n: size of q.
        """
        self.weight = np.asarray(weight, dtype=float)
        self.target = np.asarray(target, dtype=float)
        self.indices = np.asarray(indices, dtype=int)
        self.n = n
        hessian = np.zeros(self.weight.shape[:-2] + (n, n))
        hessian[..., self.indices[:, None], self.indices[None, :]] = self.weight
        self._hessian = hessian
        self._contiguous = slice(int(self.indices[0]), int(self.indices[-1]) + 1)
        if not np.array_equal(
            self.indices, np.arange(self._contiguous.start, self._contiguous.stop)
        ):
            self._contiguous = None  # type: ignore[assignment]

    def _error(self, q: Array) -> Array:
        part = q[..., self._contiguous] if self._contiguous is not None else q[..., self.indices]
        return part - self.target  # type: ignore[no-any-return]

    def compute_value(self, q: Array) -> Array:
        """½ e^T Q e with e = q_I - q* [...]."""
        return 0.5 * quadratic(self.weight, self._error(q))

    def compute_gradient(self, q: Array) -> Array:
        """Q e embedded in [..., n]."""
        force = mv(self.weight, self._error(q))
        gradient = np.zeros(force.shape[:-1] + (self.n,))
        if self._contiguous is not None:
            gradient[..., self._contiguous] = force
        else:
            gradient[..., self.indices] = force
        return gradient

    def compute_hessian(self, q: Array) -> Array:
        """Q embedded in [..., n, n] (no batch axes when Q is shared)."""
        return self._hessian


class CappedQuadraticPotential(QuadraticPotential):
    r"""A quadratic goal potential whose force is capped: a pseudo-Huber potential.

    With e = q_I - q*, u = eᵀ Q e, the cap G > 0 and k = λ_max(Q):

        V(q) = (G² / k) (√(1 + k u / G²) - 1),
        ∂V/∂e = Q e / ρ,  ρ = √(1 + k u / G²),
        ∂²V/∂e² = Q / ρ - (k / G²) (Q e)(Q e)ᵀ / ρ³.

    Near the goal it is the quadratic ½ eᵀ Q e (same Hessian at e = 0, so
    the local analysis of docs/theory.md §6 holds); far away the force tends
    to G in norm and never exceeds it (‖Q e‖² ≤ k u). Smooth, convex
    (ρ ≥ 1), with the single minimum at the goal. Used as V_ds by
    ``pcd_ida_pbc`` with ``goal_force_limit`` (docs/theory.md §10.11).
    """

    def __init__(
        self,
        weight: npt.ArrayLike,
        target: npt.ArrayLike,
        indices: Sequence[int],
        n: int,
        limit: float,
    ) -> None:
        """As :class:`QuadraticPotential`, plus ``limit``: G [N], the largest ‖∂V/∂q_I‖."""
        super().__init__(weight, target, indices, n)
        self.limit = float(limit)
        self.scale = float(np.max(np.linalg.eigvalsh(self.weight)))

    def _rho(self, e: Array) -> Array:
        return np.sqrt(1.0 + self.scale * quadratic(self.weight, e) / self.limit**2)

    def compute_value(self, q: Array) -> Array:
        """(G²/k)(√(1 + k eᵀQe/G²) - 1) [...]."""
        rho = self._rho(self._error(q))
        return self.limit**2 / self.scale * (rho - 1.0)

    def compute_gradient(self, q: Array) -> Array:
        """Q e / ρ embedded in [..., n]."""
        e = self._error(q)
        force = mv(self.weight, e) / self._rho(e)[..., None]
        gradient = np.zeros(force.shape[:-1] + (self.n,))
        gradient[..., self.indices] = force
        return gradient

    def compute_hessian(self, q: Array) -> Array:
        """Q / ρ - (k/G²)(Qe)(Qe)ᵀ/ρ³ embedded in [..., n, n]."""
        e = self._error(q)
        rho = self._rho(e)[..., None, None]
        Qe = mv(self.weight, e)
        block = (
            self.weight / rho
            - (self.scale / self.limit**2) * (Qe[..., :, None] * Qe[..., None, :]) / rho**3
        )
        hessian = np.zeros(block.shape[:-2] + (self.n, self.n))
        hessian[..., self.indices[:, None], self.indices[None, :]] = block
        return hessian
