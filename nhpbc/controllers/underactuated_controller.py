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
from ..linalg import mtv, mv, quadratic, solve_columns, transpose
from ..models.model import ConstrainedModel, ReducedState
from ..potentials.potential import Potential
from .controller import Array, GoalError
from .ida_pbc import DesiredInertiaFunction, IdaPbcController, InterconnectionFunction


class UnderactuatedDesign(ABC):
    """The closed forms of one IDA-PBC design (see the module docstring).

    The closed forms are written once over leading batch axes
    (:mod:`nhpbc.batching`): they take q [..., n] (or a reduced state over
    the batch) and return their results with the same leading axes, and a
    design's gains may be arrays [N] after :func:`~nhpbc.batching.stack`.
    Shapes below are ``[..., per member]``; r = n (holonomic agents, S = I).
    :meth:`sample`, :meth:`domain_problem` and :meth:`attitude_error` are
    about one agent.
    """

    @abstractmethod
    def desired_inertia(self, q: Array) -> tuple[Array, Array]:
        """M_d(q) [..., r, r] and ∂M_d/∂q [..., r, r, n] (the last axis indexes q)."""

    @abstractmethod
    def interconnection(self, state: ReducedState) -> Array:
        """J(q, p) [..., r, r], skew."""

    @abstractmethod
    def shaping_value(self, q: Array) -> Array:
        """V_s(q) [...]."""

    @abstractmethod
    def shaping_gradient(self, q: Array) -> Array:
        """∂V_s/∂q [..., n]."""

    @abstractmethod
    def cooperative_variable(self, q: Array) -> tuple[Array, Array]:
        """z(q) [..., ℓ] and Ψ(q) = (∂z/∂q)ᵀ [..., n, ℓ]."""

    @abstractmethod
    def annihilator(self, q: Array) -> Array:
        """F^⊥(q) [..., n - m, n] of full row rank with F^⊥ F = 0."""

    @abstractmethod
    def sample(self, rng: np.random.Generator) -> Array:
        """A configuration [n] in the design's domain, for the matching checks."""

    def domain_problem(self, q: Array) -> str | None:
        """Why ``q`` [n] is outside the design's domain, or None."""
        return None

    def attitude_error(self, q: Array) -> float | None:
        """Error of the unactuated coordinates at the goal for q [n] (None if not defined)."""
        return None

    def describe(self) -> str:
        """Short description."""
        return type(self).__name__


class _DesignInertia:
    """The design's M_d(q) as the law's desired inertia.

    An object holding the design rather than the bound method, so that the
    law stacks with its design (:func:`nhpbc.batching.stack` stacks family
    objects, not bound methods) and a method replaced on the design class is
    the one called.
    """

    def __init__(self, design: UnderactuatedDesign) -> None:
        self.design = design

    def __call__(self, q: Array) -> tuple[Array, Array]:
        """(M_d [..., r, r], ∂M_d/∂q [..., r, r, n])."""
        return self.design.desired_inertia(q)


class _DesignInterconnection:
    """The design's J(q, p) as the law's interconnection (an object, as :class:`_DesignInertia`)."""

    def __init__(self, design: UnderactuatedDesign) -> None:
        self.design = design

    def __call__(self, state: ReducedState) -> Array:
        """J [..., r, r]."""
        return self.design.interconnection(state)


class _CooperativePotential(Potential):
    """V_s(q) + ½ (z - z*)ᵀ K_z (z - z*), over the batch.

    Attributes:
        design: the design (V_s, z, Ψ).
        target: z* [..., ℓ] (zeros without a goal).
        weight: K_z [..., ℓ, ℓ] (zeros without a goal).
    """

    def __init__(self, design: UnderactuatedDesign, target: Array, weight: Array) -> None:
        self.design = design
        self.target = target
        self.weight = weight

    def compute_value(self, q: Array) -> Array:
        """V_d [...]."""
        z, _ = self.design.cooperative_variable(q)
        return self.design.shaping_value(q) + 0.5 * quadratic(self.weight, z - self.target)

    def compute_gradient(self, q: Array) -> Array:
        """∂V_d/∂q = ∂V_s/∂q + Ψ K_z (z - z*) [..., n]."""
        z, Psi = self.design.cooperative_variable(q)
        return self.design.shaping_gradient(q) + mv(Psi, mv(self.weight, z - self.target))


class UnderactuatedController(IdaPbcController):
    """IDA-PBC with a design's M_d(q), J(q, p), V_s, and a potential and damping on z.

    Written once over leading batch axes like its base class: states [..., ·],
    and the design, K_z, z*, K_d and K_v may carry the batch axis of a
    stacked group (:mod:`nhpbc.batching`).
    """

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
        inertia: DesiredInertiaFunction = _DesignInertia(design)
        interconnection: InterconnectionFunction = _DesignInterconnection(design)
        super().__init__(
            model,
            _CooperativePotential(design, target, K_z_m),
            desired_inertia=inertia,
            damping=damping,
            interconnection=interconnection,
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
        """F^⊥ M_d M⁻¹ Ψ = 0 at seeded random configurations (evaluated as one batch)."""
        rng = np.random.default_rng(1)
        q = np.stack([self.design.sample(rng) for _ in range(samples)])  # [samples, n]
        M_d, _ = self.design.desired_inertia(q)
        _, Psi = self.design.cooperative_variable(q)
        shaped = M_d @ solve_columns(self.model.mass_matrix(q), Psi)
        residual = np.max(np.abs(self.design.annihilator(q) @ shaped), axis=(-2, -1))
        failing = np.flatnonzero(residual > tol)
        if failing.size:
            j = int(failing[0])
            raise MatchingConditionsFailed(field, "network", float(residual[j]), q[j].tolist(), [])
        return float(np.max(residual))

    def _damping_gradient(self, state: ReducedState) -> Array:
        """Ψ K_d ż [..., n] with ż = Ψᵀ q̇: the damping on ż, as a term of ∂V_d/∂q."""
        _, Psi = self.design.cooperative_variable(state.q)
        return mv(Psi, mv(self.K_d, mtv(Psi, state.qdot)))

    def compute_input(self, state: ReducedState, mode: object = None) -> Array:
        """τ [..., m]: the energy-shaping law with the damping on ż.

        The damping enters the closed loop as -M_d M⁻¹ Ψ K_d ż, the way a
        gradient Ψ K_d ż of V_d would, so it is handed to the one law
        (:meth:`IdaPbcController.compute_input_from_gradient`) as part of
        ∂V_d/∂q; the network condition F^⊥ M_d M⁻¹ Ψ = 0 keeps it matched.
        """
        gradient = self.desired_potential_gradient(state.q, mode) + self._damping_gradient(state)
        return self.compute_input_from_gradient(state, gradient)

    def desired_dynamics(self, state: ReducedState, mode: object = None) -> tuple[Array, Array]:
        """Desired loop plus -M_d M⁻¹ Ψ K_d ż."""
        qdot, p_dot = super().desired_dynamics(state, mode)
        M_d = self.desired_kinetic(state).M_d
        damping = self._shaped(state, M_d, mtv(state.S, self._damping_gradient(state)))
        return qdot, p_dot - damping

    def compute_energy_rate(self, state: ReducedState, mode: object = None) -> Array:
        """-żᵀ K_d ż - wᵀ F K_v Fᵀ w [...]."""
        _, Psi = self.design.cooperative_variable(state.q)
        z_dot = mtv(Psi, state.qdot)
        return super().compute_energy_rate(state, mode) - quadratic(self.K_d, z_dot)

    def compute_annihilator(self, state: ReducedState) -> Array:
        """The design's F^⊥ with orthonormal rows [..., n - m, n] (S = I: F̃ = F).

        Orthonormal like the generic basis of ker F̃ᵀ, so the logged matching
        residual is the same number whichever path computes it.
        """
        rows = self.design.annihilator(state.q)
        if rows.shape[-2] == 1:
            return rows / np.linalg.norm(rows, axis=-1, keepdims=True)  # type: ignore[no-any-return]
        basis, _ = np.linalg.qr(transpose(rows))
        return transpose(basis)

    def compute_goal_error(self, q: Array) -> GoalError | None:
        """Distance of z from z* and the design's attitude error, one agent (None: no goal)."""
        if self.goal_z is None:
            return None
        z, _ = self.design.cooperative_variable(q)
        return GoalError(
            float(np.linalg.norm(z - self.goal_z)), self.design.attitude_error(q), None
        )

    def describe(self) -> str:
        """Short description."""
        return self.design.describe()
