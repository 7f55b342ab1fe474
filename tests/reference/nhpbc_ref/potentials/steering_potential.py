r"""The paper's steering potential: branch 1 of eq. V_dr_branch (docs/theory.md §4).

.. math::

    V_{dr}(q) = \tfrac12\, g^T A_s(r)\, Q_r\, A_s(r)^T g, \qquad
    g = \partial V_{ds} / \partial s,

i.e. ½ v_ωᵀ Q_r v_ω with v_ω = A_sᵀ g (paper eq. vomegavds). It is minimal
when the free directions D_s(r) line up with g, so that the s-dynamics can
drive g to zero. Its gradient has an s part, Hess(V_ds) A_s Q_r v_ω, and an r
part, (∂A_s/∂r_l)^T g · Q_r v_ω; the law uses both (the full gradient).

Warning (docs/theory.md §6.1, a hole in the paper's proof): ∂V_dr/∂r vanishes not only
when g = 0 but also where D_s^T g = 0 with g ≠ 0 (heading abeam of the goal,
for a wheeled robot); these states are equilibria of the closed loop. The
controller detects them (see :class:`~nhpbc.controllers.PcdController`).
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from ..models.pcd_model import PcdModel
from .potential import Array, Potential


class SteeringPotential(Potential):
    """V_dr = ½ (A_s^T g)^T Q_r (A_s^T g) with g the s-gradient of a shaping potential."""

    def __init__(self, model: PcdModel, shaping: Potential, weight: npt.ArrayLike) -> None:
        """Build the potential.

        Args:
            model: PCD model giving A_s(r) and ∂A_s/∂r.
            shaping: V_ds, the potential whose s-gradient g is steered to zero;
                it must provide a Hessian.
            weight: Q_r [k, k].
        """
        self.model = model
        self.shaping = shaping
        self.weight = np.asarray(weight, dtype=float)

    def compute_value(self, q: Array) -> float:
        """½ v_ω^T Q_r v_ω."""
        n_s = self.model.n_s
        g = self.shaping.compute_gradient(q)[:n_s]
        v_omega = self.model.constraint_matrix_s(q[n_s:]).T @ g
        return 0.5 * float(v_omega @ self.weight @ v_omega)

    def compute_gradient(self, q: Array) -> Array:
        """Full gradient: s part through Hess(V_ds), r part through ∂A_s/∂r."""
        model = self.model
        n_s = model.n_s
        r = q[n_s:]
        g_full = self.shaping.compute_gradient(q)
        g = g_full[:n_s]
        A_s = model.constraint_matrix_s(r)
        weighted = self.weight @ (A_s.T @ g)  # Q_r v_ω [k]
        hessian = self.shaping.compute_hessian(q)  # [n, n]
        # d/dq of g = Hess[:n_s, :]; V_dr = ½ v^T Q v with v = A_s^T g.
        gradient = (A_s @ weighted) @ hessian[:n_s, :]
        dA = model.constraint_matrix_s_jacobian(r)  # [n_s, k, p]
        # Σ_a Σ_k g_a ∂A_s[a, k]/∂r_l (Q_r v_ω)_k, as two small products.
        k, p = dA.shape[1], dA.shape[2]
        gradient[n_s:] += weighted @ (g @ dA.reshape(n_s, k * p)).reshape(k, p)
        return gradient
