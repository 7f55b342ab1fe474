r"""Constrained mechanical systems in reduced port-Hamiltonian form.

A model declares the pieces of a mechanical system with Pfaffian constraints
(docs/theory.md §1, paper eq. ham_exp_constr_eom):

- configuration ``q`` [n], inertia ``M(q)`` [n, n], potential ``V(q)``,
- input matrix ``F(q)`` [n, m],
- constraints ``A(q)^T qdot = 0`` with ``A`` [n, k], or directly a velocity
  basis ``S(q)`` [n, n - k] with ``A^T S = 0``.

From these the base class computes the reduced model of paper eq.
ham_imp_constr_eom in the coordinates ``(q, p_t)`` with ``p_t = S^T p``:

.. math::

    \dot q = S \tilde M^{-1} \tilde p, \qquad
    \dot{\tilde p} = -S^T \partial_q \tilde H + Y \tilde M^{-1} \tilde p + \tilde F \tau,

where :math:`\tilde M = S^T M S`, :math:`\tilde F = S^T F`,
:math:`\tilde H = \tfrac12 \tilde p^T \tilde M^{-1} \tilde p + V` and
:math:`Y_{ij} = -p^T [S_i, S_j]` with the Lie bracket
:math:`[f, g] = (\partial g/\partial q) f - (\partial f/\partial q) g` and the
full momenta :math:`p = M S \tilde M^{-1} \tilde p`. ``Y`` is computed here,
generically, from the Jacobian of ``S``: no model hand-codes it.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable
from typing import NamedTuple

import numpy as np
import numpy.typing as npt

from ..linalg import mtv, mv, solve, solve_columns, transpose

Array = npt.NDArray[np.float64]

#: Step of the complex-step derivative. The method has no subtractive
#: cancellation, so the step can be tiny and the derivative is exact to
#: round-off for functions written with analytic numpy operations.
COMPLEX_STEP = 1e-30


def complex_step_jacobian(fun: Callable[[npt.NDArray], npt.NDArray], x: Array) -> Array:
    """Derivative of an array-valued function by the complex-step method.

    Args:
        fun: function of ``x`` [..., d] that also accepts complex input and is
            built from analytic operations (no ``abs``, ``real`` or branches
            on the value), with the batch axes of ``x`` leading its output.
        x: point [..., d].

    Returns:
        Array of shape ``fun(x).shape + (d,)``: the last axis indexes ``x``.
    """
    x = np.asarray(x, dtype=float)
    columns = []
    for i in range(x.shape[-1]):
        xc = x.astype(complex)
        xc[..., i] += 1j * COMPLEX_STEP
        columns.append(np.imag(fun(xc)) / COMPLEX_STEP)
    return np.stack(columns, axis=-1)


class ReducedState(NamedTuple):
    """Every quantity of the reduced model at a state ``(q, p_t)``, over a batch.

    Computed once per state by :meth:`ConstrainedModel.reduce` and shared by
    the plant and the controllers, so no term is evaluated twice. Every
    field has the batch axes of ``q`` in front (none for one agent, [N] for
    a group); the shapes below are per member.
    """

    q: Array  #: configuration [..., n]
    p_t: Array  #: reduced momenta p̃ = S^T p [..., n - k]
    S: Array  #: velocity basis [..., n, n - k]
    M: Array  #: inertia [..., n, n]
    M_t: Array  #: reduced inertia M̃ = S^T M S [..., n - k, n - k]
    F_t: Array  #: reduced input matrix F̃ = S^T F [..., n - k, m]
    nu: Array  #: reduced velocities ν = M̃^{-1} p̃ = ∂H̃/∂p̃ [..., n - k]
    qdot: Array  #: q̇ = S ν [..., n]
    p: Array  #: full momenta p = M q̇ [..., n]
    Y: Array  #: gyroscopic matrix from the Lie brackets, skew [..., n - k, n - k]
    dH_dq: Array  #: ∂H̃/∂q at fixed p̃, kinetic term included [..., n]
    dV_dq: Array  #: ∂V/∂q [..., n]


class ConstrainedModel(ABC):
    """Base class of constrained mechanical models (see module docstring).

    Subclasses set ``n``, ``k``, ``m`` and implement :meth:`mass_matrix` and
    :meth:`input_matrix`, and either :meth:`constraint_matrix` or
    :meth:`velocity_basis`. Derivatives that a subclass does not supply are
    computed by the complex-step method (exact to round-off for analytic
    numpy code; checked against closed forms in the tests).

    Attributes:
        n: number of configuration coordinates.
        k: number of independent Pfaffian constraints.
        m: number of inputs.
        coordinate_names: one name per coordinate.
        input_names: one name per input.
    """

    n: int
    k: int
    m: int
    coordinate_names: tuple[str, ...]
    input_names: tuple[str, ...]
    #: Reference basis used to derive S from A (set on first use).
    _reference_basis: Array | None = None

    # -- declared pieces -------------------------------------------------
    #
    # Every method takes q [..., n] with any leading batch axes and returns
    # its result with the same leading axes (a constant may omit them: it
    # broadcasts). A model's parameters may carry the batch axis too (see
    # nhpbc.batching.stack).

    @abstractmethod
    def mass_matrix(self, q: npt.NDArray) -> npt.NDArray:
        """Inertia matrix M(q) [..., n, n], symmetric positive definite."""

    def mass_matrix_jacobian(self, q: Array) -> Array:
        """∂M/∂q as an array [..., n, n, n]; the last axis indexes q."""
        return complex_step_jacobian(self.mass_matrix, q)

    def potential(self, q: Array) -> Array:
        """Potential energy V(q), one per member [J]; zero unless overridden."""
        return np.zeros(q.shape[:-1])

    def potential_gradient(self, q: Array) -> Array:
        """∂V/∂q [..., n]; zero unless overridden."""
        return np.zeros(q.shape)

    @abstractmethod
    def input_matrix(self, q: Array) -> Array:
        """Input matrix F(q) [..., n, m]."""

    def constraint_matrix(self, q: npt.NDArray) -> npt.NDArray:
        """Constraint matrix A(q) [..., n, k]: the constraints are A^T q̇ = 0."""
        if self.k == 0:
            return np.zeros(q.shape + (0,))
        raise NotImplementedError(f"{type(self).__name__} declares neither A(q) nor S(q)")

    def velocity_basis(self, q: npt.NDArray) -> npt.NDArray:
        """Velocity basis S(q) [..., n, n - k] with A^T S = 0.

        The default derives S from A by projecting a fixed basis ``N0`` of
        the kernel of ``A(q_ref)^T`` onto the kernel of ``A(q)^T``:
        ``S = (I - A (A^T A)^{-1} A^T) N0``. It is smooth and has full rank
        near ``q_ref``; models with a global basis should override it.
        """
        if self._reference_basis is None:
            A0 = np.asarray(self.constraint_matrix(np.zeros(self.n)), dtype=float)
            from scipy.linalg import null_space

            self._reference_basis = null_space(A0.T) if self.k else np.eye(self.n)
        N0 = self._reference_basis
        if self.k == 0:
            return N0 + 0.0 * q[..., :1, None]
        A = self.constraint_matrix(q)
        A_T = transpose(A)
        return N0 - A @ solve_columns(A_T @ A, A_T @ N0)

    def velocity_basis_jacobian(self, q: Array) -> Array:
        """∂S/∂q as an array [..., n, n - k, n]; the last axis indexes q."""
        return complex_step_jacobian(self.velocity_basis, q)

    def integrate(self, q: Array, dq: Array) -> Array:
        """Configuration reached from ``q`` after the displacement ``dq``."""
        return q + dq

    # -- computed pieces -------------------------------------------------

    def reduce(self, q: Array, p_t: Array) -> ReducedState:
        """Evaluate the reduced model at ``(q, p_t)`` (docs/theory.md §1).

        Args:
            q: configuration [..., n].
            p_t: reduced momenta p̃ [..., n - k].
        """
        S = self.velocity_basis(q)
        M = self.mass_matrix(q)
        dS = self.velocity_basis_jacobian(q)  # [..., n, n - k, n]
        MS = M @ S
        M_t = transpose(S) @ MS
        nu = solve(M_t, p_t)
        qdot = mv(S, nu)
        p = mv(MS, nu)
        # P[j, l] = sum_a p_a dS[a, j, l] = p^T ∂S_j/∂q_l.
        P = np.einsum("...a,...ajl->...jl", p, dS)
        # G[j, i] = p^T (∂S_j/∂q) S_i, so p^T [S_i, S_j] = G[j, i] - G[i, j]
        # and Y_ij = -p^T [S_i, S_j] = G[i, j] - G[j, i].
        G = P @ S
        Y = G - transpose(G)
        # ∂/∂q_l of ½ p̃^T M̃^{-1} p̃ at fixed p̃ is -½ ν^T (∂M̃/∂q_l) ν with
        # ∂M̃/∂q_l = dS_l^T M S + S^T dM_l S + S^T M dS_l, which gives
        # -(ν^T P[:, l] + ½ q̇^T dM_l q̇).
        kinetic_gradient = -mtv(P, nu) - 0.5 * self._velocity_quadratic(q, qdot)
        dV_dq = self.potential_gradient(q)
        return ReducedState(
            q=q,
            p_t=p_t,
            S=S,
            M=M,
            M_t=M_t,
            F_t=transpose(S) @ self.input_matrix(q),
            nu=nu,
            qdot=qdot,
            p=p,
            Y=Y,
            dH_dq=kinetic_gradient + dV_dq,
            dV_dq=dV_dq,
        )

    def _velocity_quadratic(self, q: Array, qdot: Array) -> Array:
        """Vector with entries q̇^T (∂M/∂q_l) q̇ [..., n]; override when M is constant."""
        dM = self.mass_matrix_jacobian(q)
        return np.einsum("...a,...abl,...b->...l", qdot, dM, qdot)

    def dynamics(self, state: ReducedState, tau: Array) -> tuple[Array, Array]:
        """Right-hand side of paper eq. ham_imp_constr_eom.

        Args:
            state: the reduced model at the current state.
            tau: input [..., m].

        Returns:
            ``(qdot, p_t_dot)``.
        """
        p_t_dot = -mtv(state.S, state.dH_dq) + mv(state.Y, state.nu) + mv(state.F_t, tau)
        return state.qdot, p_t_dot

    def reduced_momentum(self, q: Array, nu: Array) -> Array:
        """p̃ = S^T M S ν for reduced velocities ν [..., n - k] (docs/theory.md §1)."""
        S = self.velocity_basis(q)
        return mv(transpose(S) @ self.mass_matrix(q) @ S, np.asarray(nu, dtype=float))

    def hamiltonian(self, q: Array, p_t: Array) -> Array:
        """H̃(q, p̃) = ½ p̃^T M̃^{-1} p̃ + V(q), one per member [J]."""
        S = self.velocity_basis(q)
        M_t = transpose(S) @ self.mass_matrix(q) @ S
        return np.sum(0.5 * p_t * solve(M_t, p_t), axis=-1) + self.potential(q)

    def output(self, state: ReducedState) -> Array:
        """Passive output ỹ = F̃^T ∂H̃/∂p̃ [..., m]: dH̃/dt = ỹ^T τ."""
        return mtv(state.F_t, state.nu)

    def transformation(self, q: Array) -> Array:
        """T(q) = [S^T; A^T M^{-1}], shape [n, n] (paper eq. transformation_matrix)."""
        M = self.mass_matrix(q)
        A = self.constraint_matrix(q)
        return np.vstack([self.velocity_basis(q).T, np.linalg.solve(M, A).T])

    def transformation_inverse(self, q: Array) -> Array:
        """T^{-1} = [M S M̃^{-1}, A (A^T M^{-1} A)^{-1}] in closed form (docs/theory.md §1)."""
        M = self.mass_matrix(q)
        A = self.constraint_matrix(q)
        S = self.velocity_basis(q)
        M_t = S.T @ M @ S
        left = M @ S @ np.linalg.inv(M_t)
        right = A @ np.linalg.inv(A.T @ np.linalg.solve(M, A))
        return np.hstack([left, right])

    def constraint_residual(self, q: Array, qdot: Array) -> Array:
        """A^T(q) q̇ [..., k]: zero on the constraint manifold."""
        return mtv(self.constraint_matrix(q), qdot)

    def describe(self) -> str:
        """One-line description used in summaries."""
        return type(self).__name__


def reduce_unit_inertia(model: ConstrainedModel, q: Array, p_t: Array) -> ReducedState:
    """:meth:`ConstrainedModel.reduce` in closed form for a holonomic model with M = S = I.

    For the normalised models (PVTOL, cart–pendulum: k = 0, M = I, S = I)
    the reduced model is the model itself: M̃ = I, p̃ = p = q̇ = ν, Y = 0 (S
    is constant) and ∂H̃/∂q = ∂V/∂q (M is constant), F̃ = F. The generic
    construction gives the same numbers (tested) at several times the cost.

    Args:
        model: a model with ``k = 0`` whose ``mass_matrix`` and
            ``velocity_basis`` are the identity.
        q: configuration [..., n].
        p_t: momenta [..., n].
    """
    identity = model.mass_matrix(q)
    p_t = np.asarray(p_t, dtype=float)
    dV_dq = model.potential_gradient(q)
    return ReducedState(
        q=q,
        p_t=p_t,
        S=model.velocity_basis(q),
        M=identity,
        M_t=identity,
        F_t=model.input_matrix(q),
        nu=p_t.copy(),
        qdot=p_t.copy(),
        p=p_t.copy(),
        Y=np.zeros(p_t.shape + (p_t.shape[-1],)),
        dH_dq=dV_dq,
        dV_dq=dV_dq.copy(),
    )
