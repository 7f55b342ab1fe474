r"""IDA-PBC of underactuated holonomic agents with a known design (THEORY §7–8).

A design gives what solves the matching PDEs for one system: the desired
inertia M_d(q) with its derivative, the gyroscopic term J(q, p), a shaping
potential V_s(q), the cooperative variable z = h(q) with Ψ = (∂h/∂q)ᵀ and
the annihilator F^⊥(q). The controller adds a quadratic potential on z,

.. math::

    V_d = V_s(q) + \tfrac12 (z - z^*)^T K_z (z - z^*),

and damping on ż = Ψᵀ M⁻¹ p, entered as
-(FᵀF)⁻¹Fᵀ M_d M⁻¹ Ψ K_d ż (Valk & Keviczky 2018). Both act only through
M_d M⁻¹ Ψ, which lies in the range of F when F^⊥ M_d M⁻¹ Ψ = 0 (the network
matching condition), so the closed loop stays the desired one with
dH_d/dt = -żᵀ K_d ż - wᵀ F K_v Fᵀ w ≤ 0.

At construction the kinetic, potential and network matching conditions are
evaluated at seeded random states; a design that fails one is refused with
the residual and the state (:class:`~nhpbc.exceptions.MatchingConditionsFailed`).
"""

from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np
import numpy.typing as npt

from ..checks import as_matrix, as_vector, check_positive_definite
from ..exceptions import ConfigurationError, MatchingConditionsFailed
from ..linalg import solve
from ..models.model import ConstrainedModel, ReducedState
from ..potentials.potential import Potential
from .controller import Array, GoalError
from .ida_pbc import IdaPbcController


class UnderactuatedDesign(ABC):
    """The closed forms of one IDA-PBC design (see the module docstring)."""

    @abstractmethod
    def desired_inertia(self, q: Array) -> tuple[Array, Array]:
        """M_d(q) [r, r] and ∂M_d/∂q [r, r, n]."""

    @abstractmethod
    def interconnection(self, state: ReducedState) -> Array:
        """J(q, p) [r, r], skew."""

    @abstractmethod
    def shaping_value(self, q: Array) -> float:
        """V_s(q)."""

    @abstractmethod
    def shaping_gradient(self, q: Array) -> Array:
        """∂V_s/∂q [n]."""

    @abstractmethod
    def cooperative_variable(self, q: Array) -> tuple[Array, Array]:
        """z(q) [ℓ] and Ψ(q) [n, ℓ]."""

    @abstractmethod
    def annihilator(self, q: Array) -> Array:
        """F^⊥(q) [n - m, n] with F^⊥ F = 0."""

    @abstractmethod
    def sample(self, rng: np.random.Generator) -> Array:
        """A configuration in the design's domain, for the matching checks."""

    def domain_problem(self, q: Array) -> str | None:
        """Why ``q`` is outside the design's domain, or None."""
        return None

    def attitude_error(self, q: Array) -> float | None:
        """Error of the unactuated coordinates at the goal (None if not defined)."""
        return None

    def describe(self) -> str:
        """Short description."""
        return type(self).__name__


class _LastValue:
    """One-entry cache of a function of q: the law asks for M_d and z several times per state."""

    def __init__(self, function):  # type: ignore[no-untyped-def]
        self.function = function
        self.key: bytes | None = None
        self.value = None

    def __call__(self, q: Array):  # type: ignore[no-untyped-def]
        key = q.tobytes()
        if key != self.key:
            self.value = self.function(q)
            self.key = key
        return self.value


class _CooperativePotential(Potential):
    """V_s(q) + ½ (z - z*)ᵀ K_z (z - z*)."""

    def __init__(self, design: UnderactuatedDesign, target: Array, weight: Array) -> None:
        self.design = design
        self.target = target
        self.weight = weight

    def compute_value(self, q: Array) -> float:
        z, _ = self.design.cooperative_variable(q)
        e = z - self.target
        return self.design.shaping_value(q) + 0.5 * float(e @ self.weight @ e)

    def compute_gradient(self, q: Array) -> Array:
        z, Psi = self.design.cooperative_variable(q)
        return self.design.shaping_gradient(q) + Psi @ (self.weight @ (z - self.target))


class UnderactuatedController(IdaPbcController):
    """IDA-PBC with a design's M_d(q), J(q, p), V_s, and a potential and damping on z."""

    def __init__(
        self,
        model: ConstrainedModel,
        design: UnderactuatedDesign,
        goal_z: npt.ArrayLike | None,
        K_z: npt.ArrayLike,
        K_d: npt.ArrayLike,
        damping: npt.ArrayLike = 0.0,
        field: str = "controller",
    ) -> None:
        """Build the law and check the matching conditions.

        Args:
            model: the agent (holonomic: S = I).
            design: the closed forms of the design.
            goal_z: z* [ℓ], or None in a team (the network potential acts on z).
            K_z: stiffness on z [ℓ, ℓ], positive definite (ignored without goal).
            K_d: damping on ż [ℓ, ℓ], positive semidefinite.
            damping: K_v [m, m], positive semidefinite.
            field: prefix of error messages.

        Raises:
            MatchingConditionsFailed: a condition fails at a sampled state.
        """
        if model.k != 0:
            raise ConfigurationError(field, "underactuated designs here are for holonomic agents")
        self.design = design
        # Memoise the design's functions of q (pure functions: safe to cache).
        design.desired_inertia = _LastValue(design.desired_inertia)  # type: ignore[method-assign]
        design.cooperative_variable = _LastValue(design.cooperative_variable)  # type: ignore[method-assign]
        z0, _ = design.cooperative_variable(design.sample(np.random.default_rng(0)))
        dim = z0.size
        self.goal_z: Array | None = None
        if goal_z is None:
            target, K_z_m = np.zeros(dim), np.zeros((dim, dim))
        else:
            self.goal_z = target = as_vector(goal_z, dim, f"{field}.goal.z")
            K_z_m = check_positive_definite(as_matrix(K_z, dim, f"{field}.K_z"), f"{field}.K_z")
        self.K_d = check_positive_definite(
            as_matrix(K_d, dim, f"{field}.K_d"), f"{field}.K_d", semidefinite=True
        )
        super().__init__(
            model,
            _CooperativePotential(design, target, K_z_m),
            desired_inertia=design.desired_inertia,
            damping=damping,
            interconnection=design.interconnection,
            damping_semidefinite=True,
        )
        assert self.K_v is not None
        if not np.any(self.K_v) and not np.any(self.K_d):
            raise ConfigurationError(
                f"{field}.K_d", "no damping at all (K_v = 0 and K_d = 0)", "give K_d or K_v > 0"
            )
        self.matching_residual = self.check_matching(design.sample, field)
        self.matching_residual = max(self.matching_residual, self._check_network(field))

    def _check_network(self, field: str, samples: int = 32, tol: float = 1e-9) -> float:
        """F^⊥ M_d M⁻¹ Ψ = 0 at seeded random configurations."""
        rng = np.random.default_rng(1)
        worst = 0.0
        for _ in range(samples):
            q = self.design.sample(rng)
            M_d, _ = self.design.desired_inertia(q)
            _, Psi = self.design.cooperative_variable(q)
            shaped = M_d @ solve(self.model.mass_matrix(q), Psi)
            residual = float(np.max(np.abs(self.design.annihilator(q) @ shaped)))
            worst = max(worst, residual)
            if residual > tol:
                raise MatchingConditionsFailed(field, "network", residual, q.tolist(), [])
        return worst

    def _cooperative_damping(self, state: ReducedState) -> tuple[Array, Array]:
        """(τ, force) of the damping on ż: force = -M_d M⁻¹ Ψ K_d ż."""
        _, Psi = self.design.cooperative_variable(state.q)
        M_d, _ = self.design.desired_inertia(state.q)
        z_dot = Psi.T @ state.nu
        force = -M_d @ solve(state.M_t, Psi @ (self.K_d @ z_dot))
        F = state.F_t
        return solve(F.T @ F, F.T @ force), force

    def compute_input(self, state: ReducedState, mode: object = None) -> Array:
        """Energy-shaping law plus the damping on ż."""
        return super().compute_input(state, mode) + self._cooperative_damping(state)[0]

    def desired_dynamics(self, state: ReducedState, mode: object = None) -> tuple[Array, Array]:
        """Desired loop plus -M_d M⁻¹ Ψ K_d ż."""
        qdot, p_dot = super().desired_dynamics(state, mode)
        return qdot, p_dot + self._cooperative_damping(state)[1]

    def compute_energy_rate(self, state: ReducedState, mode: object = None) -> float:
        """-żᵀ K_d ż - wᵀ F K_v Fᵀ w."""
        _, Psi = self.design.cooperative_variable(state.q)
        z_dot = Psi.T @ state.nu
        return super().compute_energy_rate(state, mode) - float(z_dot @ self.K_d @ z_dot)

    def compute_goal_error(self, q: Array) -> GoalError | None:
        """Distance of z from z*, and the design's attitude error (None without a goal)."""
        if self.goal_z is None:
            return None
        z, _ = self.design.cooperative_variable(q)
        return GoalError(
            float(np.linalg.norm(z - self.goal_z)), self.design.attitude_error(q), None
        )

    def describe(self) -> str:
        """Short description."""
        return self.design.describe()
