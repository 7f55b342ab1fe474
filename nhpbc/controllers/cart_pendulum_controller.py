r"""IDA-PBC of the cart–pendulum (Acosta et al. 2005, as used by Valk & Keviczky 2018).

With c = cos φ, s = sin φ (THEORY §10):

- M_d = [[k b² c³/3, -k b c²/2], [-k b c²/2, k c + m₂₂⁰]];
- V_s = 3a / (k b² c²), minimal upright;
- J = (wᵀ α₁) W, W = [[0, -1], [1, 0]], α₁ = -(γ₁/2) k s F, γ₁ = -k b² c³/6
  (the sign of W is the one that satisfies the kinetic matching condition;
  Acosta et al. print the opposite);
- z = x + 3L ln(sec φ + tan φ) + (6 L m₂₂⁰/k) tan φ (ℓ = 1),
  Ψ = (3L sec φ + (6 L m₂₂⁰/k) sec² φ, 1)ᵀ.

All three matching conditions hold exactly for |φ| < π/2; the controller
checks them at construction (:class:`UnderactuatedController`).
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from ..checks import check_positive
from ..linalg import solve
from ..models.cart_pendulum import CartPendulumModel
from ..models.model import ReducedState
from .controller import Array
from .underactuated_controller import UnderactuatedController, UnderactuatedDesign

_W = np.array([[0.0, -1.0], [1.0, 0.0]])


class CartPendulumDesign(UnderactuatedDesign):
    """Closed forms of the design for gains k and m₂₂⁰.

    Methods take q [..., 2]; the gains (and the design's copies of a, b, L)
    may be arrays [N] after :func:`nhpbc.batching.stack`.
    """

    def __init__(self, model: CartPendulumModel, k: float, m22: float, field: str) -> None:
        self.a, self.b, self.L = model.a, model.b, model.parameters.length
        self.k = check_positive(k, f"{field}.k")
        self.m22 = check_positive(m22, f"{field}.m22")

    def desired_inertia(self, q: Array) -> tuple[Array, Array]:
        """M_d(φ) [..., 2, 2] and ∂M_d/∂q [..., 2, 2, 2] (only the φ column is non-zero)."""
        k, b = self.k, self.b
        phi = q[..., 0]
        c, s = np.cos(phi), np.sin(phi)
        M_d = np.empty(phi.shape + (2, 2))
        M_d[..., 0, 0] = k * b * b * c**3 / 3.0
        M_d[..., 0, 1] = M_d[..., 1, 0] = -k * b * c * c / 2.0
        M_d[..., 1, 1] = k * c + self.m22
        dM = np.zeros(phi.shape + (2, 2, 2))
        dM[..., 0, 0, 0] = -k * b * b * c * c * s
        dM[..., 0, 1, 0] = dM[..., 1, 0, 0] = k * b * c * s
        dM[..., 1, 1, 0] = -k * s
        return M_d, dM

    def interconnection(self, state: ReducedState) -> Array:
        """J = (wᵀ α₁) W [..., 2, 2]."""
        phi = state.q[..., 0]
        c, s = np.cos(phi), np.sin(phi)
        gamma1 = -self.k * self.b * self.b * c**3 / 6.0
        coefficient = -(gamma1 / 2.0) * self.k * s  # α₁ = coefficient (-b c, 1)
        M_d, _ = self.desired_inertia(state.q)
        w = solve(M_d, state.p_t)
        along = coefficient * (-self.b * c) * w[..., 0] + coefficient * w[..., 1]
        return along[..., None, None] * _W  # type: ignore[no-any-return]

    def shaping_value(self, q: Array) -> Array:
        """V_s = 3a / (k b² cos² φ) [...]."""
        return 3.0 * self.a / (self.k * self.b * self.b * np.cos(q[..., 0]) ** 2)  # type: ignore[no-any-return]

    def shaping_gradient(self, q: Array) -> Array:
        """∂V_s/∂q = (6a sin φ / (k b² cos³ φ), 0) [..., 2]."""
        phi = q[..., 0]
        gradient = np.zeros(q.shape)
        scale = 6.0 * self.a / (self.k * self.b * self.b)
        gradient[..., 0] = scale * np.sin(phi) / np.cos(phi) ** 3
        return gradient

    def cooperative_variable(self, q: Array) -> tuple[Array, Array]:
        """z(q) [..., 1] and Ψ [..., 2, 1]."""
        phi = q[..., 0]
        sec, tan = 1.0 / np.cos(phi), np.tan(phi)
        ratio = 6.0 * self.L * self.m22 / self.k
        z = q[..., 1] + 3.0 * self.L * np.log(sec + tan) + ratio * tan
        Psi = np.empty(phi.shape + (2, 1))
        Psi[..., 0, 0] = 3.0 * self.L * sec + ratio * sec * sec
        Psi[..., 1, 0] = 1.0
        return z[..., None], Psi

    def annihilator(self, q: Array) -> Array:
        """F^⊥ = (1, b cos φ) [..., 1, 2]."""
        phi = q[..., 0]
        rows = np.empty(phi.shape + (1, 2))
        rows[..., 0, 0] = 1.0
        rows[..., 0, 1] = self.b * np.cos(phi)
        return rows

    def sample(self, rng: np.random.Generator) -> Array:
        """|φ| < 1.2 rad (the design lives in |φ| < π/2), any x."""
        return np.array([rng.uniform(-1.2, 1.2), rng.uniform(-5.0, 5.0)])

    def domain_problem(self, q: Array) -> str | None:
        """The design (sec φ, tan φ, V_s ∝ 1/cos² φ) needs |φ| < π/2 (one agent)."""
        if abs(q[0]) >= 0.5 * np.pi:
            return f"phi = {q[0]:.4g} rad: the design needs |phi| < pi/2 (the pole above the cart)"
        return None

    def attitude_error(self, q: Array) -> float:
        """|φ|: upright is φ = 0."""
        return float(abs(q[0]))

    def describe(self) -> str:
        """Short description."""
        return f"cart-pendulum ida_pbc (k={self.k:.4g}, m22={self.m22:.4g})"


class CartPendulumController(UnderactuatedController):
    """Upright stabilisation and z → z* of the cart–pendulum by energy shaping."""

    def __init__(
        self,
        model: CartPendulumModel,
        goal_z: npt.ArrayLike | None,
        K_z: npt.ArrayLike,
        damping: npt.ArrayLike = 0.08,
        K_d: npt.ArrayLike = 0.0,
        k: float = 0.05,
        m22: float = 0.01,
        field: str = "controller",
    ) -> None:
        """Build the law (THEORY §10 numbers by default) and check its matching.

        Args:
            model: the cart–pendulum.
            goal_z: z* [1].
            K_z: stiffness on z [1, 1].
            damping: K_v [1, 1] ⪰ 0 (THEORY §10: 0.08).
            K_d: damping on ż [1, 1] ⪰ 0 (THEORY §10: 0).
            k: gain k of M_d.
            m22: m₂₂⁰ of M_d.
            field: prefix of error messages.
        """
        design = CartPendulumDesign(model, k, m22, field)
        super().__init__(model, design, goal_z, K_z, K_d, damping, field)

    def compute_task_point(self, q: Array) -> Array:
        """The pole's tip in the vertical plane, (x + L sin φ, L cos φ, 0) [..., 3]."""
        L = self.design.L  # type: ignore[attr-defined]
        phi = q[..., 0]
        return np.stack([q[..., 1] + L * np.sin(phi), L * np.cos(phi), np.zeros_like(phi)], -1)
