r"""Underactuated agents stepped together: PVTOLs and cart–pendulums as arrays (docs/theory.md §11).

:class:`UnderactuatedGroup` evaluates a group of agents of one built-in
underactuated model — :class:`~nhpbc.models.pvtol.PvtolModel` or
:class:`~nhpbc.models.cart_pendulum.CartPendulumModel` — under the model's
IDA-PBC design (:class:`~nhpbc.controllers.pvtol_controller.PvtolController`,
:class:`~nhpbc.controllers.cart_pendulum_controller.CartPendulumController`),
alone or as team members (:class:`~nhpbc.team.CooperativeController` with the
design's z, a :class:`~nhpbc.team.LocalCoupling` and K_d on ż). Members may
differ in parameters and gains: every constant is a per-member array.

Both models are holonomic with M = I, so S = I, M̃ = I, Y = 0 and
p̃ = p = q̇ = ν; the reduced plant is

.. math::

    \dot q = p, \qquad \dot p = -\partial V/\partial q + F(q) τ,

and the law of :class:`~nhpbc.controllers.underactuated_controller.UnderactuatedController`
(plus the team term of :class:`~nhpbc.team.CooperativeController`) is, with
w = M_d⁻¹ p, ż = Ψᵀ p and F⁺ = (FᵀF)⁻¹Fᵀ,

.. math::

    τ = F^+ \big(∂V/∂q - M_d (∂V_s/∂q - ½ wᵀ ∂M_d/∂q\, w
        + Ψ [K_z (z - z^*) + K_d ż - (u - K_{d,team} ż)]) + J w\big) - K_v Fᵀ w,

u being the consensus input of :class:`~nhpbc.simulation.groups.NetworkArrays`
(zero outside the team). With c, s the cosine and sine of the angle
(θ = q₃ of the PVTOL, φ = q₁ of the cart–pendulum) every piece is closed form:

- PVTOL: F = [I₂; (c, s)/ε], F⁺ f = f_xy + e (ε f₃ - e·f_xy)/(1 + ε²) with
  e = (c, s); M_d⁻¹ by its adjugate; J w = -(k₁γ/2) (J₁ + w₃)(w₂, -w₁, 0)
  with J₁ = 2ε(c w₁ + s w₂) + w₃; F^⊥ = (c, s, -ε)/√(1 + ε²).
- Cart–pendulum: F = (-b c, 1)ᵀ, F⁺ f = (-b c f₁ + f₂)/(1 + b²c²); M_d⁻¹ by
  the 2 × 2 inverse; J w = (wᵀα)(-w₂, w₁); F^⊥ = (1, b c)/√(1 + b²c²).

F^⊥ is the unit annihilator of F, as the per-agent matching residual takes
it (an orthonormal basis of ker Fᵀ), so the ``matching`` log is the same
number. Members keep no modes: both laws are smooth. A test checks every
quantity against the per-agent path to round-off.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, cast

import numpy as np
import numpy.typing as npt

from ..controllers.cart_pendulum_controller import CartPendulumController, CartPendulumDesign
from ..controllers.pvtol_controller import PvtolController, PvtolDesign
from ..controllers.underactuated_controller import (
    UnderactuatedController,
    _CooperativePotential,
    _LastValue,
)
from ..models.cart_pendulum import CartPendulumModel
from ..models.pvtol import PvtolModel
from ..team.cooperative import CooperativeController, DesignVariable
from ..team.graph import LocalCoupling
from .groups import AgentGroup, NetworkArrays

Array = npt.NDArray[np.float64]

#: The model, law and design classes that go together.
_FAMILIES: dict[type, tuple[type, type]] = {
    PvtolModel: (PvtolController, PvtolDesign),
    CartPendulumModel: (CartPendulumController, CartPendulumDesign),
}


def _law(agent: Any) -> tuple[UnderactuatedController | None, CooperativeController | None]:
    """(the agent's underactuated law, its team controller or None); (None, None) if neither."""
    controller = agent.controller
    if type(controller) in (PvtolController, CartPendulumController):
        return controller, None
    if type(controller) is CooperativeController and type(controller.law) in (
        PvtolController,
        CartPendulumController,
    ):
        return cast(UnderactuatedController, controller.law), controller
    return None, None


def _own(design: Any, name: str) -> bool:
    """Whether ``design.name`` is the design class's own method (possibly memoised)."""
    method = getattr(design, name, None)
    if isinstance(method, _LastValue):
        method = method.function
    return getattr(method, "__self__", None) is design and getattr(
        method, "__func__", None
    ) is getattr(type(design), name)


@dataclass
class UnderactuatedState:
    """The members' reduced states, as arrays over the group.

    ``q``, ``p_t``, ``c`` and ``s`` are set by :meth:`UnderactuatedGroup.evaluate`;
    the design's pieces are filled on first use (by the law or the logs) and
    kept, so each is computed at most once per state.
    """

    q: Array  #: configurations [N, n]
    p_t: Array  #: momenta p̃ = p = q̇ = ν (M = I, S = I) [N, n]
    c: Array  #: cosine of the angle [N]
    s: Array  #: sine of the angle [N]
    M_d: Array | None = None  #: desired inertia [N, n, n]
    w: Array | None = None  #: ∂H_d/∂p̃ = M_d⁻¹ p̃ [N, n]
    z: Array | None = None  #: the design's cooperative variable [N, ℓ]
    Psi: Array | None = None  #: Ψ = (∂z/∂q)ᵀ [N, n, ℓ]

    @property
    def qdot(self) -> Array:
        """The velocities q̇ = p [N, n]."""
        return self.p_t

    @property
    def nu(self) -> Array:
        """The reduced velocities ν = p̃ [N, n]."""
        return self.p_t

    @property
    def p(self) -> Array:
        """The full momenta p = p̃ [N, n]."""
        return self.p_t


class _PvtolArrays:
    """Closed forms of the PVTOL plant and of its design, over the members (module docstring)."""

    angle = 2

    def __init__(self, models: Sequence[PvtolModel], designs: Sequence[PvtolDesign]) -> None:
        """Read the members' plant parameters and gains.

        Args:
            models: the members' aircraft.
            designs: their laws' designs (each with its own copy of g and ε).
        """
        self.eps = np.array([model.parameters.epsilon for model in models])
        self.minus_g_eps = np.array(
            [-model.parameters.gravity / model.parameters.epsilon for model in models]
        )
        self.unit = 1.0 / np.sqrt(1.0 + self.eps * self.eps)  # 1/‖(c, s, -ε)‖
        self.k1 = np.array([d.k1 for d in designs])
        self.k2 = np.array([d.k2 for d in designs])
        self.k3 = np.array([d.k3 for d in designs])
        self.design_eps = np.array([d.eps for d in designs])
        self.k1_eps = self.k1 * self.design_eps
        gamma = np.array([d.gamma for d in designs])
        self.g_gamma = np.array([d.g for d in designs]) / gamma
        self.a = self.k3 / gamma
        self.b = (self.k3 - self.k1 * self.design_eps) / gamma
        self.scale = -0.5 * self.k1 * gamma

    # -- plant -----------------------------------------------------------------

    def potential_gradient(self, c: Array, s: Array) -> Array:
        """∂V/∂q = (0, 0, -(g/ε) sin θ) [N, 3]."""
        out = np.zeros((c.size, 3))
        out[:, 2] = self.minus_g_eps * s
        return out

    def input_force(self, c: Array, s: Array, tau: Array) -> Array:
        """F τ = (τ₁, τ₂, (c τ₁ + s τ₂)/ε) [N, 3]."""
        out = np.empty((c.size, 3))
        out[:, :2] = tau
        out[:, 2] = c / self.eps * tau[:, 0] + s / self.eps * tau[:, 1]
        return out

    def input_transpose(self, c: Array, s: Array, w: Array) -> Array:
        """Fᵀ w = (w₁ + c w₃/ε, w₂ + s w₃/ε) [N, 2]."""
        return w[:, :2] + np.stack([c / self.eps, s / self.eps], axis=1) * w[:, 2:3]

    def least_squares(self, c: Array, s: Array, force: Array) -> Array:
        """F⁺ force = f_xy + e (ε f₃ - e·f_xy)/(1 + ε²) with e = (c, s) [N, 2]."""
        f0, f1 = force[:, 0], force[:, 1]
        kappa = (self.eps * force[:, 2] - (c * f0 + s * f1)) / (1.0 + self.eps * self.eps)
        return np.stack([f0 + c * kappa, f1 + s * kappa], axis=1)

    def annihilator(self, c: Array, s: Array) -> Array:
        """F^⊥ = (c, s, -ε)/√(1 + ε²) [N, 3] (a unit vector, F^⊥ F = 0)."""
        return np.stack([c, s, -self.eps + 0.0 * c], axis=1) * self.unit[:, None]

    # -- design ----------------------------------------------------------------

    def desired_inertia(self, c: Array, s: Array) -> Array:
        """M_d(θ) [N, 3, 3] of :meth:`PvtolDesign.desired_inertia`."""
        k1, k1_eps, k3 = self.k1, self.k1_eps, self.k3
        M_d = np.empty((c.size, 3, 3))
        M_d[:, 0, 0] = k1_eps * c * c + k3
        M_d[:, 0, 1] = M_d[:, 1, 0] = k1_eps * c * s
        M_d[:, 0, 2] = M_d[:, 2, 0] = k1 * c
        M_d[:, 1, 1] = -k1_eps * c * c + k3
        M_d[:, 1, 2] = M_d[:, 2, 1] = k1 * s
        M_d[:, 2, 2] = self.k2
        return M_d

    def solve(self, M_d: Array, p: Array) -> Array:
        """M_d⁻¹ p [N, 3] by the adjugate of the symmetric M_d."""
        m00, m01, m02 = M_d[:, 0, 0], M_d[:, 0, 1], M_d[:, 0, 2]
        m11, m12, m22 = M_d[:, 1, 1], M_d[:, 1, 2], M_d[:, 2, 2]
        c00 = m11 * m22 - m12 * m12
        c01 = m02 * m12 - m01 * m22
        c02 = m01 * m12 - m02 * m11
        c11 = m00 * m22 - m02 * m02
        c12 = m01 * m02 - m00 * m12
        c22 = m00 * m11 - m01 * m01
        det = m00 * c00 + m01 * c01 + m02 * c02
        p0, p1, p2 = p[:, 0], p[:, 1], p[:, 2]
        return (
            np.stack(
                [
                    c00 * p0 + c01 * p1 + c02 * p2,
                    c01 * p0 + c11 * p1 + c12 * p2,
                    c02 * p0 + c12 * p1 + c22 * p2,
                ],
                axis=1,
            )
            / det[:, None]
        )

    def kinetic_gradient(self, c: Array, s: Array, w: Array) -> Array:
        """∂(½ p̃ᵀ M_d⁻¹ p̃)/∂q = (0, 0, -½ wᵀ (∂M_d/∂θ) w) [N, 3]."""
        k1, k1_eps = self.k1, self.k1_eps
        w0, w1, w2 = w[:, 0], w[:, 1], w[:, 2]
        d00 = -2.0 * k1_eps * c * s
        d01 = k1_eps * (c * c - s * s)
        d02, d12 = -k1 * s, k1 * c
        quadratic = d00 * (w0 * w0 - w1 * w1) + 2.0 * (
            d01 * w0 * w1 + d02 * w0 * w2 + d12 * w1 * w2
        )  # ∂M_d/∂θ has d₁₁ = -d₀₀ and d₂₂ = 0
        out = np.zeros((c.size, 3))
        out[:, 2] = -0.5 * quadratic
        return out

    def interconnection(self, c: Array, s: Array, w: Array) -> Array:
        """J w = -(k₁γ/2)(J₁ + w₃)(w₂, -w₁, 0) with J₁ = 2ε(c w₁ + s w₂) + w₃ [N, 3]."""
        w0, w1, w2 = w[:, 0], w[:, 1], w[:, 2]
        two_eps = 2.0 * self.design_eps
        factor = self.scale * (two_eps * c * w0 + two_eps * s * w1 + w2 + w2)
        out = np.zeros((c.size, 3))
        out[:, 0] = factor * w1
        out[:, 1] = -factor * w0
        return out

    def shaping_value(self, c: Array, s: Array) -> Array:
        """V_s = (g/γ)(1 - cos θ) [N]."""
        return self.g_gamma * (1.0 - c)

    def shaping_gradient(self, c: Array, s: Array) -> Array:
        """∂V_s/∂q = (0, 0, (g/γ) sin θ) [N, 3]."""
        out = np.zeros((c.size, 3))
        out[:, 2] = self.g_gamma * s
        return out

    def cooperative_variable(self, q: Array, c: Array, s: Array) -> tuple[Array, Array]:
        """Z = (x - a s, y - b (1 - c)) [N, 2] and Ψ [N, 3, 2]."""
        z = np.stack([q[:, 0] - self.a * s, q[:, 1] - self.b * (1.0 - c)], axis=1)
        Psi = np.zeros((c.size, 3, 2))
        Psi[:, 0, 0] = 1.0
        Psi[:, 1, 1] = 1.0
        Psi[:, 2, 0] = -self.a * c
        Psi[:, 2, 1] = -self.b * s
        return z, Psi


class _CartPendulumArrays:
    """Closed forms of the cart–pendulum plant and of its design, over the members."""

    angle = 0

    def __init__(
        self, models: Sequence[CartPendulumModel], designs: Sequence[CartPendulumDesign]
    ) -> None:
        """Read the members' plant parameters and gains.

        Args:
            models: the members' cart–pendulums.
            designs: their laws' designs (each with its own copy of a, b, L).
        """
        self.plant_a = np.array([model.a for model in models])
        self.plant_b = np.array([model.b for model in models])
        self.k = np.array([d.k for d in designs])
        self.m22 = np.array([d.m22 for d in designs])
        self.a = np.array([d.a for d in designs])
        self.b = np.array([d.b for d in designs])
        L = np.array([d.L for d in designs])
        self.three_L = 3.0 * L
        self.ratio = 6.0 * L * self.m22 / self.k
        self.kb = self.k * self.b
        self.kbb = self.kb * self.b
        self.shaping_scale = 3.0 * self.a / self.kbb
        self.gradient_scale = 6.0 * self.a / self.kbb

    # -- plant -----------------------------------------------------------------

    def potential_gradient(self, c: Array, s: Array) -> Array:
        """∂V/∂q = (-a sin φ, 0) [N, 2]."""
        out = np.zeros((c.size, 2))
        out[:, 0] = -self.plant_a * s
        return out

    def input_force(self, c: Array, s: Array, tau: Array) -> Array:
        """F τ = (-b cos φ τ, τ) [N, 2]."""
        return np.stack([-self.plant_b * c * tau[:, 0], tau[:, 0]], axis=1)

    def input_transpose(self, c: Array, s: Array, w: Array) -> Array:
        """Fᵀ w = -b c w₁ + w₂ [N, 1]."""
        return (-self.plant_b * c * w[:, 0] + w[:, 1])[:, None]

    def least_squares(self, c: Array, s: Array, force: Array) -> Array:
        """F⁺ force = (-b c f₁ + f₂)/(1 + b²c²) [N, 1]."""
        F0 = -self.plant_b * c
        return ((F0 * force[:, 0] + force[:, 1]) / (F0 * F0 + 1.0))[:, None]

    def annihilator(self, c: Array, s: Array) -> Array:
        """F^⊥ = (1, b c)/√(1 + b²c²) [N, 2] (a unit vector, F^⊥ F = 0)."""
        bc = self.plant_b * c
        return np.stack([np.ones_like(c), bc], axis=1) / np.sqrt(1.0 + bc * bc)[:, None]

    # -- design ----------------------------------------------------------------

    def desired_inertia(self, c: Array, s: Array) -> Array:
        """M_d(φ) [N, 2, 2] of :meth:`CartPendulumDesign.desired_inertia`."""
        M_d = np.empty((c.size, 2, 2))
        M_d[:, 0, 0] = self.kbb * c**3 / 3.0
        M_d[:, 0, 1] = M_d[:, 1, 0] = -self.kb * c * c / 2.0
        M_d[:, 1, 1] = self.k * c + self.m22
        return M_d

    def solve(self, M_d: Array, p: Array) -> Array:
        """M_d⁻¹ p [N, 2] by the 2 × 2 inverse (as :func:`nhpbc.linalg.solve`)."""
        a00, a01, a10, a11 = M_d[:, 0, 0], M_d[:, 0, 1], M_d[:, 1, 0], M_d[:, 1, 1]
        det = a00 * a11 - a01 * a10
        p0, p1 = p[:, 0], p[:, 1]
        return np.stack(
            [a11 / det * p0 + -a01 / det * p1, -a10 / det * p0 + a00 / det * p1], axis=1
        )

    def kinetic_gradient(self, c: Array, s: Array, w: Array) -> Array:
        """∂(½ p̃ᵀ M_d⁻¹ p̃)/∂q = (-½ wᵀ (∂M_d/∂φ) w, 0) [N, 2]."""
        w0, w1 = w[:, 0], w[:, 1]
        d00 = -self.kbb * c * c * s
        d01 = self.kb * c * s
        d11 = -self.k * s
        out = np.zeros((c.size, 2))
        out[:, 0] = -0.5 * (d00 * w0 * w0 + 2.0 * d01 * w0 * w1 + d11 * w1 * w1)
        return out

    def interconnection(self, c: Array, s: Array, w: Array) -> Array:
        """J w = (wᵀα)(-w₂, w₁), α = -(γ₁/2) k s (-b c, 1), γ₁ = -k b² c³/6 [N, 2]."""
        gamma1 = -self.kbb * c**3 / 6.0
        coefficient = -(gamma1 / 2.0) * self.k * s
        along = w[:, 0] * (coefficient * (-self.b * c)) + w[:, 1] * coefficient
        return np.stack([-along * w[:, 1], along * w[:, 0]], axis=1)

    def shaping_value(self, c: Array, s: Array) -> Array:
        """V_s = 3a / (k b² cos² φ) [N]."""
        return self.shaping_scale / (c * c)

    def shaping_gradient(self, c: Array, s: Array) -> Array:
        """∂V_s/∂q = (6a sin φ / (k b² cos³ φ), 0) [N, 2]."""
        out = np.zeros((c.size, 2))
        out[:, 0] = self.gradient_scale * s / c**3
        return out

    def cooperative_variable(self, q: Array, c: Array, s: Array) -> tuple[Array, Array]:
        """Z = x + 3L ln(sec φ + tan φ) + (6 L m₂₂⁰/k) tan φ [N, 1] and Ψ [N, 2, 1]."""
        sec = 1.0 / c
        tan = s / c
        z = q[:, 1] + self.three_L * np.log(sec + tan) + self.ratio * tan
        Psi = np.empty((c.size, 2, 1))
        Psi[:, 0, 0] = self.three_L * sec + self.ratio * sec * sec
        Psi[:, 1, 0] = 1.0
        return z[:, None], Psi


class UnderactuatedGroup(AgentGroup):
    """PVTOLs or cart–pendulums under their IDA-PBC designs, as arrays (module docstring).

    Attributes:
        cooperative: some member is in a team.
        team_rows: positions (in the group) of the team members [N_c].
        network: the team members' consensus inputs (None without team members).
        dim: ℓ of the team's z (the design's ℓ without team members).
    """

    @staticmethod
    def accepts(agent: Any) -> bool:
        """True for a PVTOL or cart–pendulum under its own IDA-PBC design, alone or in a team.

        The law is exactly a :class:`PvtolController` on a :class:`PvtolModel`
        or a :class:`CartPendulumController` on a :class:`CartPendulumModel`
        (the agent's own model), with its design's M_d(q), J(q, p), V_s and z
        (the design's own methods, no repulsion attached, input-space damping
        K_v, no modes); or such a law inside a :class:`CooperativeController`
        whose z is the design's (:class:`DesignVariable`) and whose coupling is
        a :class:`LocalCoupling`.
        """
        model = agent.model
        family = _FAMILIES.get(type(model))
        if family is None:
            return False
        law_class, design_class = family
        law, team = _law(agent)
        if law is None or type(law) is not law_class or law.model is not model:
            return False
        design = law.design
        if type(design) is not design_class:
            return False
        if not all(
            _own(design, name)
            for name in ("desired_inertia", "interconnection", "cooperative_variable")
        ):
            return False
        if law._plant_inertia or law._M_d_function is not design.desired_inertia:
            return False
        if law._J_function != design.interconnection:
            return False
        potential = law.potential
        if type(potential) is not _CooperativePotential or potential.design is not design:
            return False
        if law.repulsion is not None or law.B is not None or law.K_v is None:
            return False
        if law.guard_names:
            return False
        if team is not None:
            if team.model is not model or team.guard_names:
                return False
            if type(team.variable) is not DesignVariable or team.variable.design is not design:
                return False
            if type(team.coupling) is not LocalCoupling:
                return False
        return True

    def __init__(
        self,
        agents: Sequence[Any],
        members: Sequence[int],
        offsets: Sequence[int],
        index: dict[str, int] | None = None,
        dim: int | None = None,
    ) -> None:
        """Build the group's arrays.

        Args:
            agents: the members (each accepted by :meth:`accepts`, all of one model class).
            members: their team indices.
            offsets: where each member's q starts in the team state vector.
            index: team index of every agent name (needed with team members).
            dim: ℓ of the team's z (default: the design's).

        Raises:
            ValueError: a member is not accepted, the model classes differ,
                the team's ℓ is not the design's, or team members come
                without ``index``.
        """
        super().__init__(agents, members, offsets)
        for agent in self.agents:
            if not self.accepts(agent):
                raise ValueError(f"{agent.name}: not an agent that UnderactuatedGroup can batch")
        kinds = {type(agent.model) for agent in self.agents}
        if len(kinds) != 1:
            raise ValueError("an UnderactuatedGroup needs members of one model class")
        kind = kinds.pop()
        laws = [_law(agent) for agent in self.agents]
        designs: list[Any] = [law.design for law, _ in laws]  # type: ignore[union-attr]
        models = [agent.model for agent in self.agents]
        self.arrays: _PvtolArrays | _CartPendulumArrays = (
            _PvtolArrays(models, designs)
            if kind is PvtolModel
            else _CartPendulumArrays(models, designs)
        )
        self._angle = self.arrays.angle
        local = [law for law, _ in laws]
        self.K_v = np.array([law.K_v for law in local])  # type: ignore[union-attr]  # [N, m, m]
        self.K_d = np.array([law.K_d for law in local])  # type: ignore[union-attr]  # [N, ℓ, ℓ]
        self.K_z = np.array([law.potential.weight for law in local])  # type: ignore[union-attr]
        self.z_target = np.array([law.potential.target for law in local])  # type: ignore[union-attr]
        self._has_K_z = bool(np.any(self.K_z))
        self._has_K_d = bool(np.any(self.K_d))
        self._has_K_v = bool(np.any(self.K_v))
        design_dim = self.K_d.shape[1]
        team_rows = [i for i, (_, team) in enumerate(laws) if team is not None]
        self.team_rows = np.asarray(team_rows, dtype=np.int64)
        self.cooperative = bool(team_rows)
        self._all_team = len(team_rows) == len(self.agents)
        self.network: NetworkArrays | None = None
        self.dim = design_dim if dim is None else int(dim)
        if team_rows:
            if index is None:
                raise ValueError("team members need the team index of every agent")
            if self.dim != design_dim:
                raise ValueError(f"the team's ℓ = {self.dim} is not the design's ℓ = {design_dim}")
            teams = [laws[i][1] for i in team_rows]
            self.network = NetworkArrays(
                [team.coupling for team in teams],  # type: ignore[union-attr]
                index,
                self.dim,
            )
            self.K_d_team = np.array([team.K_d for team in teams])  # type: ignore[union-attr]

    # -- plant -----------------------------------------------------------------

    def evaluate(self, x: Array) -> UnderactuatedState:
        """The members' (q, p) and the cosine and sine of their angles; the rest on demand."""
        q = x[self.index_q]
        p = x[self.index_p]
        angle = q[:, self._angle]
        return UnderactuatedState(q, p, np.cos(angle), np.sin(angle))

    def positions(self, state: UnderactuatedState) -> Array:
        """The configurations q [N, n]."""
        return state.q

    def velocities(self, state: UnderactuatedState) -> tuple[Array, Array]:
        """(q̇ = p [N, n], ν = p [N, n])."""
        return state.p_t, state.p_t

    def dynamics(self, state: UnderactuatedState, tau: Array) -> tuple[Array, Array]:
        """The plant: q̇ = p, ṗ = -∂V/∂q + F τ."""
        arrays = self.arrays
        c, s = state.c, state.s
        p_dot = arrays.input_force(c, s, tau) - arrays.potential_gradient(c, s)
        return state.p_t, p_dot


    # -- the design's pieces, once per state -----------------------------------

    def _kinetic(self, state: UnderactuatedState) -> tuple[Array, Array]:
        """(M_d [N, n, n], w = M_d⁻¹ p [N, n]) (computed on first use)."""
        if state.M_d is None or state.w is None:
            state.M_d = self.arrays.desired_inertia(state.c, state.s)
            state.w = self.arrays.solve(state.M_d, state.p_t)
        return state.M_d, state.w

    def _variable(self, state: UnderactuatedState) -> tuple[Array, Array]:
        """(z [N, ℓ], Ψ [N, n, ℓ]) (computed on first use)."""
        if state.z is None or state.Psi is None:
            state.z, state.Psi = self.arrays.cooperative_variable(state.q, state.c, state.s)
        return state.z, state.Psi

    def _potential_gradient(self, state: UnderactuatedState) -> Array:
        """∂V_d/∂q = ∂V_s/∂q + Ψ K_z (z - z*) [N, n]."""
        gradient = self.arrays.shaping_gradient(state.c, state.s)
        if not self._has_K_z:
            return gradient
        z, Psi = self._variable(state)
        pull = np.einsum("nab,nb->na", self.K_z, z - self.z_target)
        return gradient + np.einsum("nil,nl->ni", Psi, pull)

    # -- law -------------------------------------------------------------------

    def cooperative_variables(self, state: UnderactuatedState) -> Array | None:
        """The members' z [N, ℓ] (NaN rows outside the team); None without team members."""
        if not self.cooperative:
            return None
        z, _ = self._variable(state)
        if self._all_team:
            return z.copy()
        out = np.full((len(self), self.dim), np.nan)
        out[self.team_rows] = z[self.team_rows]
        return out

    def inputs(self, state: UnderactuatedState, modes: Any, z: Array | None, t: float) -> Array:
        """τ of the module docstring for every member.

        Args:
            state: from :meth:`evaluate`.
            modes: the members' modes (unused: the laws are smooth).
            z: every team agent's z [N_team, ℓ]; a team member reads its
                neighbours' rows only (required with team members).
            t: time [s] (unused).
        """
        arrays = self.arrays
        c, s, p = state.c, state.s, state.p_t
        M_d, w = self._kinetic(state)
        # ∂H_d/∂q (V_s, z - z*, kinetic) plus the terms that act through M_d Ψ.
        gradient = self._potential_gradient(state) + arrays.kinetic_gradient(c, s, w)
        along: Array | None = None  # the ℓ-vector that Ψ maps: K_d ż - (u - K_d,team ż)
        if self._has_K_d or self.network is not None:
            z_own, Psi = self._variable(state)
            z_dot = np.einsum("nil,ni->nl", Psi, p)
            along = np.einsum("nab,nb->na", self.K_d, z_dot)
            if self.network is not None:
                if z is None:
                    raise TypeError("team members' inputs need the team's z")
                rows = self.team_rows
                if self._all_team:
                    own, rate = z_own, z_dot
                else:
                    own, rate = z_own[rows], z_dot[rows]
                drive = self.network.compute(own, z) - np.einsum("nab,nb->na", self.K_d_team, rate)
                if self._all_team:
                    along = along - drive
                else:
                    along[rows] -= drive
            gradient = gradient + np.einsum("nil,nl->ni", Psi, along)
        force = (
            arrays.potential_gradient(c, s)
            - np.einsum("nab,nb->na", M_d, gradient)
            + arrays.interconnection(c, s, w)
        )
        tau = arrays.least_squares(c, s, force)
        if self._has_K_v:
            tau = tau - np.einsum("nab,nb->na", self.K_v, arrays.input_transpose(c, s, w))
        return tau

    # -- modes -----------------------------------------------------------------

    def initial_modes(self, t: float, state: UnderactuatedState) -> list[Any]:
        """None for every member (the laws are smooth: no modes, no guards)."""
        return [None] * len(self)

    def branch_codes(self, modes: Any) -> npt.NDArray[np.int64]:
        """1 for every member (a smooth law's branch code)."""
        return np.ones(len(self), dtype=np.int64)

    # -- logs ------------------------------------------------------------------

    def energies(self, state: UnderactuatedState, modes: Any) -> tuple[Array, Array]:
        """(H_d = ½ pᵀ M_d⁻¹ p + V_d, V_d = V_s + ½ (z - z*)ᵀ K_z (z - z*)) [N]."""
        _, w = self._kinetic(state)
        V_d = self.arrays.shaping_value(state.c, state.s)
        if self._has_K_z:
            z, _ = self._variable(state)
            e = z - self.z_target
            V_d = V_d + 0.5 * np.einsum("na,nab,nb->n", e, self.K_z, e)
        return 0.5 * np.einsum("na,na->n", state.p_t, w) + V_d, V_d

    def momenta(self, state: UnderactuatedState) -> Array:
        """The momenta p [N, n] (p̃ = p: S = I)."""
        return state.p_t

    def residuals(self, state: UnderactuatedState) -> Array:
        """Zeros [N] (no constraints)."""
        return np.zeros(len(self))

    def matching_terms(self, state: UnderactuatedState) -> tuple[Array, Array, Array]:
        """The matching conditions before the annihilator, and the annihilator.

        Returns:
            (kinetic [N, n], potential [N, n], F^⊥ [N, n]): kinetic =
            2 (J w - M_d ∂(½ p̃ᵀ M_d⁻¹ p̃)/∂q) (the plant's kinetic terms vanish:
            M = I, Y = 0), potential = ∂V/∂q - M_d ∂V_d/∂q, and the unit
            annihilator of F; the residuals are F^⊥ · kinetic and F^⊥ · potential.
        """
        arrays = self.arrays
        c, s = state.c, state.s
        M_d, w = self._kinetic(state)
        kinetic = 2.0 * arrays.interconnection(c, s, w) - np.einsum(
            "nab,nb->na", M_d, 2.0 * arrays.kinetic_gradient(c, s, w)
        )
        potential = arrays.potential_gradient(c, s) - np.einsum(
            "nab,nb->na", M_d, self._potential_gradient(state)
        )
        return kinetic, potential, arrays.annihilator(c, s)

    def matching(self, state: UnderactuatedState, modes: Any) -> Array:
        """Largest |F^⊥ · kinetic| and |F^⊥ · potential| of every member [N]."""
        kinetic, potential, annihilator = self.matching_terms(state)
        return np.maximum(
            np.abs(np.einsum("ni,ni->n", annihilator, kinetic)),
            np.abs(np.einsum("ni,ni->n", annihilator, potential)),
        )
