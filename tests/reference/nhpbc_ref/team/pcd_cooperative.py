r"""Wheeled (PCD) agents in a team: the network enters the proposed potential (THEORY §8).

The agent's cooperative variable is a point carried above its axle midpoint,
z = (x, y, h) (h constant: a component that the robot cannot move is left to
its partners). The network potential takes the place of V_ds: with neighbours
fixed, V_c is a function of the agent's own s, with gradient

.. math::

    g = \partial V_c / \partial s = -Ψ_s u_i, \qquad
    \partial g / \partial s = Ψ_s (Σ_j W_{ij} + K_L) Ψ_s^T,

and the proposed steering branch is built on it,
V_dr = ½ gᵀ A_s Q_r A_sᵀ g (paper eq. vomegavds), so that the heading turns
towards what the network asks while D_sᵀ g drives along it. The law is the
IDA-PBC law of the agent with V_d = V_c + V_dr and the full gradient.

Known limit (documented, measured): V_dr depends on the neighbours' z through
g, so Σ H_d,i + V_c is not guaranteed to decrease for teams with wheeled
agents: the rate gets a cross term ∂V_dr,i/∂z_j ż_j that no agent damps. The
summary's ``team.lyapunov_max_increase`` reports what happens.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
import numpy.typing as npt

from ..checks import as_matrix, as_vector, check_positive_definite
from ..controllers.controller import Controller, DesiredEnergy, GoalError
from ..controllers.ida_pbc import IdaPbcController
from ..controllers.pcd_controller import (
    HOLD,
    STEER,
    BranchSwitch,
    check_block_damping,
    gyroscopic_interconnection,
)
from ..exceptions import ConfigurationError
from ..models.model import ReducedState
from ..models.pcd_model import PcdModel
from ..potentials.potential import Potential
from .cooperative import CooperativeVariable
from .graph import LocalCoupling

Array = npt.NDArray[np.float64]


class AxlePointVariable(CooperativeVariable):
    """z = (s, h): the point at height h above the axle midpoint (Ψ constant)."""

    def __init__(self, model: PcdModel, height: float | None, dim: int) -> None:
        """Args: model: the wheeled robot; height: h [m] (for dim 3); dim: ℓ (2 or 3)."""
        if dim not in (2, 3) or model.n_s != 2:
            raise ConfigurationError("cooperative", "a wheeled agent's z is (x, y) or (x, y, h)")
        self.dim = dim
        self.height = 0.0 if height is None else float(height)
        self._Psi = np.zeros((model.n, dim))
        self._Psi[0, 0] = self._Psi[1, 1] = 1.0

    def compute(self, q: Array) -> tuple[Array, Array]:
        """(x, y[, h]) and the selection Ψ."""
        z = q[:2] if self.dim == 2 else np.array([q[0], q[1], self.height])
        return z, self._Psi


class _NetworkSteeringPotential(Potential):
    """V_c (neighbours frozen) + V_dr built on g = ∂V_c/∂s, set per evaluation.

    In branch 2 (``hold``) V_dr is ½ (r - r*)ᵀ Q* (r - r*) instead.
    """

    def __init__(self, model: PcdModel, Psi: Array, weight: Array) -> None:
        self.model = model
        self.Psi_s = Psi[: model.n_s]  # [n_s, ℓ]
        self.weight = weight
        self.u: Array | None = None
        self.stiffness: Array | None = None
        self.hold: tuple[Array, Array] | None = None  # (r*, Q*) in branch 2
        self.repulsion: Potential | None = None  # the sensed APF, part of V_ds

    def _g(self, q: Array) -> Array:
        """G of the steering term: -Ψ_s u + ∂U_s/∂s (the saturated field)."""
        assert self.u is not None
        g = -self.Psi_s @ self.u
        if self.repulsion is not None:
            g = g + self.repulsion.steering.compute_gradient(q)[: self.model.n_s]
        return g

    def compute_value(self, q: Array) -> float:
        """V_dr (+ the repulsion U_i); V_c belongs to the team."""
        extra = 0.0 if self.repulsion is None else self.repulsion.compute_value(q)
        if self.hold is not None:
            e = q[self.model.n_s :] - self.hold[0]
            return 0.5 * float(e @ self.hold[1] @ e) + extra
        g = self._g(q)
        v = self.model.constraint_matrix_s(q[self.model.n_s :]).T @ g
        return 0.5 * float(v @ self.weight @ v) + extra

    def compute_gradient(self, q: Array) -> Array:
        """∂(V_c + U_i + V_dr)/∂q with the neighbours' z (and the others' geometry) fixed."""
        model, n_s = self.model, self.model.n_s
        assert self.stiffness is not None
        g = self._g(q)
        gradient = np.zeros(model.n)
        if self.repulsion is not None:
            gradient[n_s:] = self.repulsion.compute_gradient(q)[n_s:]
        # The translation feels the network and the full field U_i.
        translation = -self.Psi_s @ self.u  # type: ignore[operator]
        if self.repulsion is not None:
            translation = translation + self.repulsion.compute_gradient(q)[:n_s]
        if self.hold is not None:
            gradient[:n_s] = translation
            gradient[n_s:] += self.hold[1] @ (q[n_s:] - self.hold[0])
            return gradient
        A_s = model.constraint_matrix_s(q[n_s:])
        weighted = self.weight @ (A_s.T @ g)
        # ∂g/∂q: the network's stiffness on s, plus the repulsion's Hessian rows.
        dg = np.zeros((n_s, model.n))
        dg[:, :n_s] = self.Psi_s @ self.stiffness @ self.Psi_s.T
        if self.repulsion is not None:
            dg += self.repulsion.steering.compute_hessian(q)[:n_s]
        gradient[:n_s] = translation
        gradient += (A_s @ weighted) @ dg
        dA = model.constraint_matrix_s_jacobian(q[n_s:])
        k, p = dA.shape[1], dA.shape[2]
        gradient[n_s:] += weighted @ (g @ dA.reshape(n_s, k * p)).reshape(k, p)
        return gradient


class PcdCooperativeController(Controller):
    """The proposed law of a wheeled agent, driven by its neighbours' z."""

    #: A wheeled law: accepts the gyroscopic term and the rotated steering field.
    wheeled_avoidance = True

    cooperative = True

    def __init__(
        self,
        model: PcdModel,
        coupling: LocalCoupling,
        variable: AxlePointVariable,
        Q_r: npt.ArrayLike,
        damping: npt.ArrayLike | None = None,
        reduced_damping: npt.ArrayLike | None = None,
        M_ds: npt.ArrayLike | None = None,
        M_dr: npt.ArrayLike | None = None,
        goal_r: npt.ArrayLike | None = None,
        Q_r_goal: npt.ArrayLike | None = None,
        switch: BranchSwitch | None = None,
        field: str = "controller",
    ) -> None:
        """Build the law (block-diagonal M_d and damping as in PCD).

        With ``goal_r`` the law switches to branch 2 once ‖g‖ < s^d and
        ‖ṡ‖ < ṡ^d (in a team s* is unknown, so the switch tests the network
        gradient g instead of ‖s - s*‖; ``switch.position_threshold`` is then
        a force [N]).
        """
        model.check_pcd_class()
        self.model = model
        self.coupling = coupling
        self.variable = variable
        n_free = model.n_s - model.k
        Q = check_positive_definite(as_matrix(Q_r, model.k, f"{field}.Q_r"), f"{field}.Q_r")
        q_ref = np.zeros(model.n)
        S = model.velocity_basis(q_ref)
        M_t = S.T @ model.mass_matrix(q_ref) @ S
        M_d = M_t.copy()
        if M_ds is not None:
            M_d[:n_free, :n_free] = as_matrix(M_ds, n_free, f"{field}.M_ds")
        if M_dr is not None:
            M_d[n_free:, n_free:] = as_matrix(M_dr, model.n_r, f"{field}.M_dr")
        M_d[:n_free, n_free:] = M_d[n_free:, :n_free] = 0.0
        _, Psi = variable.compute(q_ref)
        self.potential = _NetworkSteeringPotential(model, Psi, Q)
        self.law = IdaPbcController(
            model, self.potential, M_d, damping=damping, reduced_damping=reduced_damping
        )
        check_block_damping(
            self.law, f"{field}.K_v" if damping is not None else f"{field}.reduced_damping"
        )
        self._stiffness = coupling.stiffness()
        self.switch = switch or BranchSwitch()
        self.goal_r: Array | None = None
        self.Q_r_goal: Array | None = None
        if goal_r is not None:
            self.goal_r = as_vector(goal_r, model.n_r, f"{field}.goal.r")
            if Q_r_goal is None:
                raise ConfigurationError(
                    f"{field}.Q_r_goal", "required when goal.r is set (the weight of branch 2)"
                )
            self.Q_r_goal = check_positive_definite(
                as_matrix(Q_r_goal, model.n_r, f"{field}.Q_r_goal"), f"{field}.Q_r_goal"
            )
            self.guard_names = ("branch_switch",)

    @property
    def neighbours(self) -> tuple[str, ...]:
        """Names of the agents whose z this agent reads."""
        return self.coupling.neighbour_names

    def compute_cooperative_variable(self, q: Array) -> Array:
        """z_i = (x, y[, h])."""
        return self.variable.compute(q)[0]

    def compute_input(
        self, state: ReducedState, mode: Any = None, neighbour_z: Mapping[str, Array] | None = None
    ) -> Array:
        """τ_i from the agent's own state and its neighbours' z."""
        if neighbour_z is None:
            raise TypeError("a team agent's input needs its neighbours' z")
        self._set(state.q, neighbour_z, mode)
        return self.law.compute_input(state)

    def attach_repulsion(
        self, repulsion: Potential, gyroscopic: float = 0.0, reference: float = 1.0
    ) -> None:
        """Put the sensed repulsion into V_ds: g = -Ψ_s u + ∂U_i/∂s steers the heading away.

        ``gyroscopic`` > 0 adds the skew coupling of
        :func:`~nhpbc.controllers.pcd_controller.gyroscopic_interconnection`.
        """
        self.potential.repulsion = repulsion
        if gyroscopic:
            self.law._J_function = gyroscopic_interconnection(
                self.model, self.law.J.copy(), repulsion, gyroscopic, reference
            )

    def _set(self, q: Array, neighbour_z: Mapping[str, Array], mode: Any = STEER) -> None:
        z, _ = self.variable.compute(q)
        self.potential.u = self.coupling.compute_input(z, neighbour_z)
        self.potential.stiffness = self._stiffness
        self._hold(mode)

    def _hold(self, mode: Any) -> None:
        if mode == HOLD and self.goal_r is not None and self.Q_r_goal is not None:
            self.potential.hold = (self.goal_r, self.Q_r_goal)
        else:
            self.potential.hold = None

    def initial_mode(self, t: float, state: ReducedState) -> int:
        """Branch 1."""
        return STEER

    def branch_code(self, mode: Any) -> int:
        """1 or 2."""
        return int(mode) if mode is not None else STEER

    def compute_guards(
        self,
        t: float,
        state: ReducedState,
        mode: Any,
        neighbour_z: Mapping[str, Array] | None = None,
    ) -> Array:
        """Branch 1 → 2 once ‖g‖ < s^d and ‖ṡ‖ < ṡ^d (with an orientation goal)."""
        if self.goal_r is None or mode == HOLD or neighbour_z is None:
            return np.full(1, -1.0)
        z, _ = self.variable.compute(state.q)
        g = -self.potential.Psi_s @ self.coupling.compute_input(z, neighbour_z)
        speed = float(np.linalg.norm(state.qdot[: self.model.n_s]))  # type: ignore[attr-defined]
        sw = self.switch
        return np.array(
            [min(sw.position_threshold - float(np.linalg.norm(g)), sw.velocity_threshold - speed)]
        )

    def transition(self, t: float, state: ReducedState, mode: Any, guard: int) -> int:
        """Enter branch 2."""
        return HOLD

    def compute_energy(self, state: ReducedState, mode: Any = None) -> DesiredEnergy:
        """Kinetic energy + V_dr (needs the last neighbours' z; NaN before any input)."""
        if self.potential.u is None:
            return DesiredEnergy(float("nan"), float("nan"))
        self._hold(mode)
        return self.law.compute_energy(state)

    def compute_goal_error(self, q: Array) -> GoalError | None:
        """Team agents have no goal of their own."""
        return None

    def compute_task_point(self, q: Array) -> Array:
        """The cooperative point in 3-D."""
        z = self.compute_cooperative_variable(q)
        return np.concatenate([z, np.zeros(3 - z.size)])

    def describe(self) -> str:
        """Short description."""
        heading = "θ free" if self.goal_r is None else f"θ* = {self.goal_r.tolist()}"
        return f"team[{', '.join(self.neighbours)}] + pcd_ida_pbc (network V_ds, {heading})"


def axle_point_variable(model: PcdModel, point: Any, field: str) -> AxlePointVariable:
    """A declared cooperative point: (0, 0) gives z = (x, y), (0, 0, h) gives z = (x, y, h).

    The point must sit above the axle midpoint.
    """
    values = np.atleast_1d(np.asarray(point, dtype=float))
    if values.shape not in ((2,), (3,)):
        raise ConfigurationError(
            f"{field}.point", f"expected 2 or 3 numbers, got {values.size}", "(0, 0) or (0, 0, h)"
        )
    dim = values.size
    if abs(values[0]) > 1e-12 or abs(values[1]) > 1e-12:
        raise ConfigurationError(
            f"{field}.point",
            "a wheeled agent's cooperative point must be above the axle midpoint (x = y = 0)",
            "the network then acts on s only, as PCD needs",
        )
    return AxlePointVariable(model, float(values[2]) if dim == 3 else None, dim)
