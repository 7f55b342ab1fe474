r"""The paper's steering potential: branch 1 of eq. V_dr_branch (docs/theory.md §4).

.. math::

    V_{dr}(q) = \tfrac12\, g^T A_s(r)\, Q_r\, A_s(r)^T g, \qquad
    g = \partial V_{ds} / \partial s,

i.e. ½ v_ωᵀ Q_r v_ω with v_ω = A_sᵀ g (paper eq. vomegavds). It is minimal
when the free directions D_s(r) line up with g, so that the s-dynamics can
drive g to zero. Its gradient has an s part, Hess(V_ds) A_s Q_r v_ω, and an r
part, (∂A_s/∂r_l)^T g · Q_r v_ω; the law uses both (the full gradient).

With a ``limit`` G the steering term aligns with the saturated g,
ĝ = g · min(1, G / ‖g‖), still a function of q (the storage function is
kept): the heading loop's stiffness, about Q_r ‖g‖², is then bounded, which
the zero-order hold of a sampled law needs near other robots, where g carries
their summed repulsion (docs/theory.md §10.6).

Warning (docs/theory.md §6.1, a hole in the paper's proof): ∂V_dr/∂r vanishes not only
when g = 0 but also where D_s^T g = 0 with g ≠ 0 (heading abeam of the goal,
for a wheeled robot); these states are equilibria of the closed loop. The
controller detects them (see :class:`~nhpbc.controllers.PcdController`).
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from ..linalg import mtv, mv, quadratic
from ..models.pcd_model import PcdModel
from .potential import Array, Potential


class SteeringPotential(Potential):
    """V_dr = ½ (A_s^T g)^T Q_r (A_s^T g) with g the s-gradient of a shaping potential."""

    def __init__(
        self,
        model: PcdModel,
        shaping: Potential,
        weight: npt.ArrayLike,
        limit: float | npt.ArrayLike | None = None,
    ) -> None:
        """Build the potential.

        Args:
            model: PCD model giving A_s(r) and ∂A_s/∂r.
            shaping: V_ds, the potential whose s-gradient g is steered to zero;
                it must provide a Hessian.
            weight: Q_r [k, k].
            limit: G > 0 [N], the largest ‖g‖ the term aligns with (scalar or
                one per batch member); None: g as it is.
        """
        self.model = model
        self.shaping = shaping
        self.weight = np.asarray(weight, dtype=float)
        self.limit = None if limit is None else np.asarray(limit, dtype=float)

    def _saturate(self, g: Array) -> tuple[Array, Array | None]:
        """ĝ = g min(1, G/‖g‖) [..., n_s] and ∂ĝ/∂g [..., n_s, n_s] (None: identity)."""
        if self.limit is None:
            return g, None
        norm = np.linalg.norm(g, axis=-1)
        over = norm > self.limit
        safe = np.where(over, norm, 1.0)
        scale = np.where(over, self.limit / safe, 1.0)
        unit = g / safe[..., None]
        eye = np.eye(g.shape[-1])
        # Beyond the limit ĝ = G g/‖g‖: ∂ĝ/∂g = (G/‖g‖) (I - ĝ₁ ĝ₁ᵀ), ĝ₁ = g/‖g‖.
        outer = np.where(over, 1.0, 0.0)[..., None, None] * (
            unit[..., :, None] * unit[..., None, :]
        )
        return g * scale[..., None], scale[..., None, None] * (eye - outer)

    def compute_value(self, q: Array) -> Array:
        """½ v_ω^T Q_r v_ω [...]."""
        n_s = self.model.n_s
        g, _ = self._saturate(self.shaping.compute_gradient(q)[..., :n_s])
        v_omega = mtv(self.model.constraint_matrix_s(q[..., n_s:]), g)
        return 0.5 * quadratic(self.weight, v_omega)

    def compute_gradient(self, q: Array) -> Array:
        """Full gradient: s part through Hess(V_ds), r part through ∂A_s/∂r."""
        model = self.model
        n_s = model.n_s
        r = q[..., n_s:]
        g, saturation = self._saturate(self.shaping.compute_gradient(q)[..., :n_s])
        A_s = model.constraint_matrix_s(r)  # [..., n_s, k]
        weighted = mv(self.weight, mtv(A_s, g))  # Q_r v_ω [..., k]
        hessian = self.shaping.compute_hessian(q)  # [..., n, n]
        # d/dq of g = Hess[:n_s, :]; V_dr = ½ v^T Q v with v = A_s^T ĝ.
        inner = mv(A_s, weighted)
        if saturation is not None:
            inner = mtv(saturation, inner)  # symmetric, so transposed or not alike
        gradient = mtv(hessian[..., :n_s, :], inner)
        shape = g.shape[:-1] + (model.n,)
        if gradient.shape != shape:  # a Hessian shared by the batch
            gradient = np.broadcast_to(gradient, shape).copy()
        dA = model.constraint_matrix_s_jacobian(r)  # [..., n_s, k, p]
        # Σ_a Σ_k g_a ∂A_s[a, k]/∂r_l (Q_r v_ω)_k, as two small products.
        k, p = dA.shape[-2:]
        gA = (g[..., None, :] @ dA.reshape(dA.shape[:-3] + (n_s, k * p))).reshape(
            g.shape[:-1] + (k, p)
        )
        gradient[..., n_s:] += (weighted[..., None, :] @ gA)[..., 0, :]
        return gradient
