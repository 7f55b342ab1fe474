r"""IDA-PBC for the reduced nonholonomic model (docs/theory.md §2).

The desired closed loop is (paper eq. ham_desired_eom)

.. math::

    \dot q = S \tilde M^{-1} M_d \partial_{\tilde p} H_d, \qquad
    \dot{\tilde p} = -M_d \tilde M^{-1} S^T \partial_q H_d
        + (J - \tilde F K_v \tilde F^T) \partial_{\tilde p} H_d,

with :math:`H_d = \tfrac12 \tilde p^T M_d^{-1} \tilde p + V_d(q)`, and the law
that produces it is paper eq. feedback_law:

.. math::

    \tau = (\tilde F^T \tilde F)^{-1} \tilde F^T \big( S^T \partial_q \tilde H
        - M_d \tilde M^{-1} S^T \partial_q H_d - Y \partial_{\tilde p} \tilde H
        + J \partial_{\tilde p} H_d \big) - K_v \tilde F^T \partial_{\tilde p} H_d.

The ``- Y ∂H̃/∂p̃`` term cancels the gyroscopic coupling of the constraints
even when ``J = 0``. Along the closed loop
``dH_d/dt = -(∂H_d/∂p̃)^T F̃ K_v F̃^T (∂H_d/∂p̃) ≤ 0``. When F̃ is not square the
law reaches the desired loop only where the matching conditions hold; see
:meth:`IdaPbcController.compute_matching_residuals`.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple

import numpy as np
import numpy.typing as npt

from ..checks import as_matrix, check_positive_definite, check_skew
from ..exceptions import ConfigurationError, MatchingConditionsFailed
from ..linalg import dot, mtv, mv, quadratic, solve, transpose
from ..models.model import ConstrainedModel, ReducedState
from ..potentials.potential import Potential
from ..potentials.repulsive_potential import RepulsionPotential
from .controller import Array, Controller, DesiredEnergy

InterconnectionFunction = Callable[[ReducedState], npt.NDArray[np.float64]]
DesiredInertiaFunction = Callable[
    [npt.NDArray[np.float64]], tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]
]


class DesiredKinetic(NamedTuple):
    """Kinetic part of H_d at a state, over its batch axes (a constant M_d has none)."""

    M_d: npt.NDArray[np.float64]  #: desired inertia [..., n - k, n - k]
    w: npt.NDArray[np.float64]  #: ∂H_d/∂p̃ = M_d⁻¹ p̃ [..., n - k]
    gradient: npt.NDArray[np.float64]  #: ∂(½ p̃ᵀ M_d⁻¹ p̃)/∂q at fixed p̃ [..., n]


class MatchingResiduals(NamedTuple):
    """Residuals of the matching conditions (paper eqs. mathcing_cond_kin/_pot).

    Both are empty when F̃ has full row rank (fully actuated in the
    constrained space: nothing to match).
    """

    kinetic: Array  #: F̃^⊥ (kinetic terms) [..., n - k - rank F̃]
    potential: Array  #: F̃^⊥ (S^T ∂V/∂q - M_d M̃^{-1} S^T ∂V_d/∂q) [..., n - k - rank F̃]


class IdaPbcController(Controller):
    """IDA-PBC law of paper eq. feedback_law for any :class:`ConstrainedModel`.

    Damping is given either as ``damping`` (K_v [m, m], input space, as in the
    paper) or as ``reduced_damping`` (B = F̃ K_v F̃^T [n - k, n - k], acting on
    ∂H_d/∂p̃; needs a square F̃).
    """

    def __init__(
        self,
        model: ConstrainedModel,
        potential: Potential,
        desired_inertia: npt.ArrayLike | str | DesiredInertiaFunction = "plant",
        damping: npt.ArrayLike | None = None,
        reduced_damping: npt.ArrayLike | None = None,
        interconnection: npt.ArrayLike | InterconnectionFunction | None = None,
        damping_semidefinite: bool = False,
    ) -> None:
        """Build the law.

        Args:
            model: the plant.
            potential: V_d(q).
            desired_inertia: M_d [n - k, n - k]: a constant symmetric positive
                definite matrix; ``"plant"`` for M_d = M̃(q) (no kinetic
                shaping: the kinetic terms cancel exactly); or a function of
                q returning ``(M_d, ∂M_d/∂q)`` with shapes [r, r] and [r, r, n].
            damping: K_v [m, m], symmetric positive definite.
            reduced_damping: B [n - k, n - k], symmetric positive definite
                (alternative to ``damping``).
            interconnection: J [n - k, n - k] skew (constant), or a function of
                the reduced state returning it; default zero.
            damping_semidefinite: accept K_v ⪰ 0 (for designs that damp
                elsewhere, e.g. on a cooperative variable).
        """
        self.model = model
        self.potential = potential
        r = model.n - model.k
        self._plant_inertia = isinstance(desired_inertia, str)
        self._M_d_function: DesiredInertiaFunction | None = None
        self.M_d: Array | None = None
        self.M_d_inv: Array | None = None
        if isinstance(desired_inertia, str):
            if desired_inertia != "plant":
                raise ConfigurationError(
                    "M_d", f"unknown desired inertia '{desired_inertia}'", "use 'plant' or a matrix"
                )
        elif callable(desired_inertia):
            self._M_d_function = desired_inertia
        else:
            self.M_d = check_positive_definite(as_matrix(desired_inertia, r, "M_d"), "M_d")
            self.M_d_inv = np.asarray(np.linalg.inv(self.M_d), dtype=np.float64)
        if (damping is None) == (reduced_damping is None):
            raise ConfigurationError(
                "K_v", "give exactly one of damping (K_v) and reduced_damping (B)"
            )
        self.K_v: Array | None = None
        self.B: Array | None = None
        if damping is not None:
            self.K_v = check_positive_definite(
                as_matrix(damping, model.m, "K_v"), "K_v", semidefinite=damping_semidefinite
            )
        else:
            if model.m != r:
                raise ConfigurationError(
                    "reduced_damping",
                    f"needs a square F̃ ({r} reduced velocities, {model.m} inputs)",
                    "give damping (K_v) in input space instead",
                )
            assert reduced_damping is not None
            self.B = check_positive_definite(
                as_matrix(reduced_damping, r, "reduced_damping"), "reduced_damping"
            )
        self._J_function: InterconnectionFunction | None = None
        self.J = np.zeros((r, r))
        if callable(interconnection):
            self._J_function = interconnection
        elif interconnection is not None:
            self.J = check_skew(as_matrix(interconnection, r, "J"), "J")
        self._has_J = bool(np.any(self.J))
        self.repulsion: RepulsionPotential | None = None

    # -- avoidance -----------------------------------------------------------

    def attach_repulsion(
        self, repulsion: RepulsionPotential, gyroscopic: float = 0.0, reference: float = 1.0
    ) -> None:
        """Add the sensed repulsion U_i to V_d in every mode (docs/theory.md §10).

        The law then applies -∂U_i/∂q shaped by M_d M̃⁻¹ like any other part of
        ∂V_d/∂q: all of it for a fully actuated agent (Jᵀ at the witness point
        for an arm), and for an underactuated agent only its matched part, the
        least-squares projection onto the range of F̃ (the logged matching
        residual shows what was left out). ``gyroscopic`` is for wheeled
        agents only (:func:`~nhpbc.controllers.pcd_controller.gyroscopic_interconnection`).
        """
        if gyroscopic:
            raise ConfigurationError(
                "avoidance.gyroscopic",
                "the gyroscopic term is for wheeled (PCD) agents only",
                "set it to 0 for this agent in avoidance.agents",
            )
        self.repulsion = repulsion

    # -- pieces that hybrid subclasses vary by mode ------------------------

    def potential_for(self, mode: Any) -> Potential:
        """V_d in ``mode``; a smooth law has one potential."""
        return self.potential

    def desired_potential_gradient(self, q: Array, mode: Any = None) -> Array:
        """∂V_d/∂q [..., n] in ``mode``, the sensed repulsion included."""
        gradient = self.potential_for(mode).compute_gradient(q)
        if self.repulsion is not None:
            gradient = gradient + self.repulsion.compute_gradient(q)
        return gradient

    def desired_potential_value(self, q: Array, mode: Any = None) -> Array:
        """V_d [...] in ``mode``, the sensed repulsion included."""
        value = self.potential_for(mode).compute_value(q)
        if self.repulsion is not None:
            value = value + self.repulsion.compute_value(q)
        return value

    def interconnection_for(self, state: ReducedState) -> Array:
        """J at ``state`` [..., n - k, n - k] (no batch axes when constant)."""
        if self._J_function is not None:
            return self._J_function(state)
        return self.J

    def desired_kinetic(self, state: ReducedState) -> DesiredKinetic:
        """M_d, ∂H_d/∂p̃ and ∂(½ p̃ᵀ M_d⁻¹ p̃)/∂q at ``state``."""
        if self._plant_inertia:
            # M_d = M̃: the kinetic parts of H_d and H̃ are the same function.
            return DesiredKinetic(state.M_t, state.nu, state.dH_dq - state.dV_dq)
        if self._M_d_function is not None:
            M_d, dM_d = self._M_d_function(state.q)
            w = solve(M_d, state.p_t)
            # ∂(½ p̃ᵀ M_d⁻¹ p̃)/∂q_l = -½ wᵀ (∂M_d/∂q_l) w.
            return DesiredKinetic(M_d, w, -0.5 * np.einsum("...a,...abl,...b->...l", w, dM_d, w))
        assert self.M_d is not None and self.M_d_inv is not None
        return DesiredKinetic(self.M_d, mv(self.M_d_inv, state.p_t), np.zeros(state.q.shape))

    def _shaped(self, state: ReducedState, M_d: Array, force: Array) -> Array:
        """M_d M̃⁻¹ force (the identity map when M_d = M̃)."""
        if self._plant_inertia:
            return force
        return mv(M_d, solve(state.M_t, force))

    # -- the law -------------------------------------------------------------

    def compute_input(self, state: ReducedState, mode: Any = None) -> Array:
        """τ [..., m] of paper eq. feedback_law."""
        return self.compute_input_from_gradient(
            state, self.desired_potential_gradient(state.q, mode)
        )

    def compute_input_from_gradient(self, state: ReducedState, dVd_dq: Array) -> Array:
        """τ [..., m] of paper eq. feedback_law for a given ∂V_d/∂q [..., n].

        The one implementation of the law: :meth:`compute_input` gives it the
        gradient of the mode's V_d, team laws the gradient of their network
        potential.
        """
        M_d, w, kinetic = self.desired_kinetic(state)
        S, F_t = state.S, state.F_t
        force = (
            mtv(S, state.dH_dq)
            - self._shaped(state, M_d, mtv(S, dVd_dq + kinetic))
            - mv(state.Y, state.nu)
        )
        if self._J_function is not None or self._has_J:
            force = force + mv(self.interconnection_for(state), w)
        if self.B is not None:
            # F̃ τ = force - B w: one solve for both terms (F̃ is square here).
            return solve(F_t, force - mv(self.B, w))
        if F_t.shape[-2] == F_t.shape[-1]:
            tau = solve(F_t, force)
        else:
            tau = solve(transpose(F_t) @ F_t, mtv(F_t, force))
        assert self.K_v is not None
        return tau - mv(self.K_v, mtv(F_t, w))

    def desired_dynamics(self, state: ReducedState, mode: Any = None) -> tuple[Array, Array]:
        """(q̇, ṗ̃) of the desired closed loop, paper eq. ham_desired_eom."""
        M_d, w, kinetic = self.desired_kinetic(state)
        dHd_dq = self.desired_potential_gradient(state.q, mode) + kinetic
        qdot = mv(state.S, solve(state.M_t, mv(M_d, w)))
        p_t_dot = -self._shaped(state, M_d, mtv(state.S, dHd_dq))
        p_t_dot = p_t_dot + mv(self.interconnection_for(state) - self.reduced_damping(state), w)
        return qdot, p_t_dot

    def reduced_damping(self, state: ReducedState) -> Array:
        """F̃ K_v F̃^T [..., n - k, n - k] at ``state``."""
        if self.K_v is not None:
            return state.F_t @ self.K_v @ transpose(state.F_t)
        assert self.B is not None
        return self.B

    def compute_energy(self, state: ReducedState, mode: Any = None) -> DesiredEnergy:
        """H_d = ½ p̃^T M_d^{-1} p̃ + V_d (paper eq. ham_desired_ham), over the batch."""
        return self.compute_energy_from_potential(
            state, self.desired_potential_value(state.q, mode)
        )

    def compute_energy_from_potential(self, state: ReducedState, V_d: Array) -> DesiredEnergy:
        """H_d for a given V_d [...] (team laws give their network potential's)."""
        w = self.desired_kinetic(state).w
        return DesiredEnergy(0.5 * dot(state.p_t, w) + V_d, V_d)

    def compute_energy_rate(self, state: ReducedState, mode: Any = None) -> Array:
        """dH_d/dt of the desired loop: -w^T F̃ K_v F̃^T w (≤ 0) [...]."""
        w = self.desired_kinetic(state).w
        return -quadratic(self.reduced_damping(state), w)

    def compute_annihilator(self, state: ReducedState) -> Array:
        """F̃^⊥ [..., n - k - rank F̃, n - k]: orthonormal rows with F̃^⊥ F̃ = 0.

        The generic basis of ker F̃ᵀ from the singular value decomposition
        (scipy's ``null_space`` for one agent; over a batch the members must
        share the rank of F̃). Laws that know F^⊥ in closed form override it
        (:class:`~nhpbc.controllers.underactuated_controller.UnderactuatedController`).
        """
        F_t_T = transpose(state.F_t)
        if F_t_T.ndim == 2:
            from scipy.linalg import null_space

            return null_space(F_t_T).T  # type: ignore[no-any-return]
        _, sigma, V_T = np.linalg.svd(F_t_T, full_matrices=True)
        # scipy.linalg.null_space's rank: singular values above max(σ) ε max(m, r).
        tol = np.max(sigma, axis=-1, initial=0.0, keepdims=True) * np.finfo(float).eps
        ranks = np.sum(sigma > tol * max(F_t_T.shape[-2:]), axis=-1)
        rank = int(np.max(ranks, initial=0))
        if np.any(ranks != rank):
            raise np.linalg.LinAlgError("F̃ changes rank across the batch")
        return V_T[..., rank:, :]  # type: ignore[no-any-return]

    def compute_matching_residuals(
        self, state: ReducedState, mode: Any = None
    ) -> MatchingResiduals:
        """Residuals of the kinetic and potential matching conditions (docs/theory.md §2).

        Over the batch: each residual is [..., n - k - rank F̃] (empty, with
        the batch axes, when F̃ has full row rank).
        """
        annihilator = self.compute_annihilator(state)  # F̃^⊥ with F̃^⊥ F̃ = 0
        if annihilator.shape[-2] == 0:
            empty = np.zeros(state.q.shape[:-1] + (0,))
            return MatchingResiduals(empty, empty.copy())
        S = state.S
        M_d, w, kinetic_d = self.desired_kinetic(state)
        # ∂(p̃ᵀ M̃⁻¹ p̃)/∂q = 2 (∂H̃/∂q - ∂V/∂q) and ∂(p̃ᵀ M_d⁻¹ p̃)/∂q = 2 kinetic_d.
        kinetic = mtv(S, 2.0 * (state.dH_dq - state.dV_dq))
        kinetic = kinetic - self._shaped(state, M_d, mtv(S, 2.0 * kinetic_d))
        kinetic = kinetic - 2.0 * mv(state.Y, state.nu)
        kinetic = kinetic + 2.0 * mv(self.interconnection_for(state), w)
        dVd_dq = self.desired_potential_gradient(state.q, mode)
        potential = mtv(S, state.dV_dq) - self._shaped(state, M_d, mtv(S, dVd_dq))
        return MatchingResiduals(mv(annihilator, kinetic), mv(annihilator, potential))

    def check_matching(
        self,
        sample_q: Callable[[np.random.Generator], Array],
        field: str = "controller",
        samples: int = 32,
        tol: float = 1e-9,
        seed: int = 0,
    ) -> float:
        """Refuse a design whose matching conditions fail at seeded random states.

        Args:
            sample_q: draws a configuration from a generator.
            field: YAML field for the error.
            samples: number of states tried.
            tol: largest absolute residual accepted.
            seed: seed of the generator.

        Returns:
            The largest residual found.

        Raises:
            MatchingConditionsFailed: with the residual and the state.
        """
        rng = np.random.default_rng(seed)
        worst = 0.0
        r = self.model.n - self.model.k
        for _ in range(samples):
            q = sample_q(rng)
            p_t = rng.normal(0.0, 1.0, r)
            state = self.model.reduce(q, p_t)
            residuals = self.compute_matching_residuals(state)
            for condition, values in (
                ("kinetic", residuals.kinetic),
                ("potential", residuals.potential),
            ):
                value = float(np.max(np.abs(values))) if values.size else 0.0
                worst = max(worst, value)
                if value > tol:
                    raise MatchingConditionsFailed(
                        field, condition, value, np.round(q, 6).tolist(), np.round(p_t, 6).tolist()
                    )
        return worst

    def describe(self) -> str:
        """Short description."""
        return "ida_pbc"
