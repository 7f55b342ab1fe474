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

V_dr depends on the neighbours' z through g. Under the one-hop law (the
default, docs/theory.md §9.6) the agent sends its steering vector
b = Ψ_sᵀ A_s Q_r A_sᵀ g with z (:meth:`PcdCooperativeController.compute_team_steering`),
and adds its neighbours' pull -Ψ_s Σ_k W_ik b_k = Σ_k ∂V_dr,k/∂s to its
s-gradient, so every agent descends Φ = V_c + Σ_k V_dr,k and Σ H_d,i + V_c
never rises. With ``one_hop=False`` (the earlier law, not passive) the rate
keeps a cross term ∂V_dr,i/∂z_j ż_j that no agent damps; the summary's
``team.lyapunov_max_increase`` reports what happens.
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
    GyroscopicInterconnection,
    check_block_damping,
)
from ..exceptions import ConfigurationError
from ..linalg import mtv, mv, quadratic, transpose
from ..models.model import ReducedState
from ..models.pcd_model import PcdModel
from ..potentials.potential import Potential, ZeroPotential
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
        """(x, y[, h]) [..., ℓ] and the selection Ψ [n, ℓ]."""
        if self.dim == 2:
            return q[..., :2], self._Psi
        z = np.empty(q.shape[:-1] + (3,))
        z[..., :2] = q[..., :2]
        z[..., 2] = self.height
        return z, self._Psi


class PcdCooperativeController(Controller):
    """The proposed law of a wheeled agent, driven by its neighbours' z.

    The law is :meth:`IdaPbcController.compute_input_from_gradient` with the
    gradient of V_c (neighbours frozen) + U_i + V_dr, where V_dr is built on
    g = -Ψ_s u + ∂U_s/∂s (module docstring); every method works over a
    batch of agents (``nhpbc.batching``), with u [..., ℓ] the network input.
    """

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
        one_hop: bool = True,
        field: str = "controller",
    ) -> None:
        """Build the law (block-diagonal M_d and damping as in PCD).

        With ``goal_r`` the law switches to branch 2 once ‖g‖ < s^d and
        ‖ṡ‖ < ṡ^d (in a team s* is unknown, so the switch tests the network
        gradient g instead of ‖s - s*‖; ``switch.position_threshold`` is then
        a force [N]).

        ``one_hop`` (default): the agent sends its steering vector b with z
        and descends Φ = V_c + Σ_k V_dr,k, adding its neighbours' pull to the
        s-gradient (docs/theory.md §9.6), so Σ H_d + V_c never rises. False:
        the earlier law, which treats the neighbours as frozen and is not
        passive (docs/theory.md §9.5).
        """
        model.check_pcd_class()
        self.model = model
        self.one_hop = bool(one_hop)
        self.coupling = coupling
        self.variable = variable
        n_free = model.n_s - model.k
        self.Q_r = check_positive_definite(as_matrix(Q_r, model.k, f"{field}.Q_r"), f"{field}.Q_r")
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
        self.Psi_s = Psi[: model.n_s]  # [n_s, ℓ]
        self.law = IdaPbcController(
            model, ZeroPotential(model.n), M_d, damping=damping, reduced_damping=reduced_damping
        )
        check_block_damping(
            self.law, f"{field}.K_v" if damping is not None else f"{field}.reduced_damping"
        )
        self.set_coupling_stiffness(coupling.stiffness())
        self.repulsion: Potential | None = None  # the sensed APF, part of V_ds
        self.switch = switch or BranchSwitch()
        self.goal_r: Array | None = None
        self.Q_r_goal: Array | None = None
        self._last_u: Array | None = None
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

    def set_coupling_stiffness(self, stiffness: Array) -> None:
        """Σ_j W_ij + K_L [..., ℓ, ℓ] over the edges that count now.

        The steering term reads ∂g/∂s of the network part,
        Ψ_s (Σ_j W_ij + K_L) Ψ_sᵀ [..., n_s, n_s]; when an edge leaves u_i (a
        neighbour dropped as failed, a link silent past its timeout) it must
        leave this stiffness too, or the law descends a potential that is no
        longer the one it is built on (the groups call this).
        """
        self.network_stiffness = self.Psi_s @ stiffness @ transpose(self.Psi_s)

    @property
    def neighbours(self) -> tuple[str, ...]:
        """Names of the agents whose z this agent reads."""
        return self.coupling.neighbour_names

    def compute_cooperative_variable(self, q: Array) -> Array:
        """z_i = (x, y[, h]) [..., ℓ]."""
        return self.variable.compute(q)[0]

    def compute_network_input(self, q: Array, neighbour_z: Mapping[str, Array]) -> Array:
        """u_i [ℓ] from the agent's own q and its neighbours' z (one agent)."""
        return self.coupling.compute_input(self.compute_cooperative_variable(q), neighbour_z)

    # -- the potential V_c (neighbours frozen) + U_i + V_dr ----------------------

    def _g(self, q: Array, u: Array) -> Array:
        """G of the steering term: -Ψ_s u + ∂U_s/∂s (the saturated field) [..., n_s]."""
        g = -mv(self.Psi_s, u)
        if self.repulsion is not None:
            g = g + self.repulsion.steering.compute_gradient(q)[..., : self.model.n_s]
        return g

    def _holding(self, mode: Any) -> npt.NDArray[np.bool_] | None:
        """Members in branch 2 (None: nobody can be)."""
        if self.goal_r is None or mode is None:
            return None
        holding = np.asarray(mode) == HOLD
        return holding if np.any(holding) else None

    def compute_potential_gradient(
        self, q: Array, mode: Any, u: Array, pull: Array | None = None
    ) -> Array:
        """∂(V_c + U_i + V_dr)/∂q [..., n], the neighbours' z and the others' geometry fixed.

        ``pull`` [..., ℓ] (one-hop law): Σ_k W_ik b_k, the neighbours'
        steering vectors; -Ψ_s pull = Σ_k ∂V_dr,k/∂s_i is added to the
        translation, so the gradient is that of Φ = V_c + Σ_k V_dr,k
        (docs/theory.md §9.6). V_dr,i itself stays built on g of u alone.
        """
        model, n_s = self.model, self.model.n_s
        g = self._g(q, u)
        translation = -mv(self.Psi_s, u if pull is None or not self.one_hop else u + pull)
        gradient = np.zeros(g.shape[:-1] + (model.n,))
        if self.repulsion is not None:
            field = self.repulsion.compute_gradient(q)
            gradient[..., n_s:] = field[..., n_s:]
            translation = translation + field[..., :n_s]
        gradient[..., :n_s] = translation
        base = gradient.copy() if self.goal_r is not None else None
        # ∂g/∂q: the network's stiffness on s, plus the repulsion's Hessian rows.
        r = q[..., n_s:]
        A_s = model.constraint_matrix_s(r)
        weighted = mv(self.Q_r, mtv(A_s, g))
        lever = mv(A_s, weighted)  # A_s Q_r v_ω [..., n_s]
        gradient[..., :n_s] += mtv(self.network_stiffness, lever)
        if self.repulsion is not None:
            rows = self.repulsion.steering.compute_hessian(q)[..., :n_s, :]
            gradient += mtv(rows, lever)
        dA = model.constraint_matrix_s_jacobian(r)
        gradient[..., n_s:] += np.einsum("...a,...akl,...k->...l", g, dA, weighted)
        holding = self._holding(mode)
        if holding is not None:
            assert base is not None and self.goal_r is not None and self.Q_r_goal is not None
            base[..., n_s:] += mv(self.Q_r_goal, r - self.goal_r)
            gradient = np.where(holding[..., None], base, gradient)
        return gradient

    def compute_potential_value(self, q: Array, mode: Any, u: Array) -> Array:
        """V_dr (+ the repulsion U_i) [...]; V_c belongs to the team."""
        n_s = self.model.n_s
        v = mtv(self.model.constraint_matrix_s(q[..., n_s:]), self._g(q, u))
        value = 0.5 * quadratic(self.Q_r, v)
        holding = self._holding(mode)
        if holding is not None:
            assert self.goal_r is not None and self.Q_r_goal is not None
            hold = 0.5 * quadratic(self.Q_r_goal, q[..., n_s:] - self.goal_r)
            value = np.where(holding, hold, value)
        if self.repulsion is not None:
            value = value + self.repulsion.compute_value(q)
        return value

    def compute_team_steering(self, state: ReducedState, mode: Any, u: Array) -> Array:
        """B = Ψ_sᵀ a, a = A_s Q_r A_sᵀ g [..., ℓ]: what the agent sends with its z.

        Its neighbour i reads W_ik b_k = -∂V_dr,k/∂z_i (docs/theory.md §9.6);
        zero in branch 2, where V_dr is replaced by the heading goal, and
        zero under the earlier law (``one_hop`` false), which sends z only.
        """
        q = state.q
        n_s = self.model.n_s
        A_s = self.model.constraint_matrix_s(q[..., n_s:])
        lever = mv(A_s, mv(self.Q_r, mtv(A_s, self._g(q, u))))  # [..., n_s]
        b = mtv(self.Psi_s, lever)
        if not self.one_hop:
            return np.zeros_like(b)
        holding = self._holding(mode)
        if holding is not None:
            b = np.where(holding[..., None], 0.0, b)
        return b  # type: ignore[no-any-return]

    # -- the law -------------------------------------------------------------------

    def compute_team_input(
        self, state: ReducedState, mode: Any, u: Array, pull: Array | None = None
    ) -> Array:
        """τ [..., m] from the agent's own state, its network input u and its neighbours' pull."""
        gradient = self.compute_potential_gradient(state.q, mode, u, pull)
        return self.law.compute_input_from_gradient(state, gradient)

    def compute_team_energy(self, state: ReducedState, mode: Any, u: Array) -> DesiredEnergy:
        """Kinetic energy + V_dr (+ U_i) [...]."""
        return self.law.compute_energy_from_potential(
            state, self.compute_potential_value(state.q, mode, u)
        )

    def compute_team_guards(self, t: float, state: ReducedState, mode: Any, u: Array) -> Array:
        """Branch 1 → 2 once ‖g‖ < s^d and ‖ṡ‖ < ṡ^d (with an orientation goal) [..., 1]."""
        batch = state.q.shape[:-1]
        if self.goal_r is None:
            return np.full(batch + (1,), -1.0)
        g = -mv(self.Psi_s, u)
        speed = np.linalg.norm(state.qdot[..., : self.model.n_s], axis=-1)
        sw = self.switch
        guard = np.minimum(
            sw.position_threshold - np.linalg.norm(g, axis=-1), sw.velocity_threshold - speed
        )
        return np.where(np.asarray(mode) == HOLD, -1.0, guard)[..., None]

    # -- the per-agent API: neighbours' z by name ------------------------------------

    def compute_steering(
        self, state: ReducedState, mode: Any, neighbour_z: Mapping[str, Array]
    ) -> Array:
        """B_i [ℓ] of :meth:`compute_team_steering` from the neighbours' z (one agent)."""
        return self.compute_team_steering(
            state, mode, self.compute_network_input(state.q, neighbour_z)
        )

    def compute_input(
        self,
        state: ReducedState,
        mode: Any = None,
        neighbour_z: Mapping[str, Array] | None = None,
        neighbour_steering: Mapping[str, Array] | None = None,
    ) -> Array:
        """τ_i from the agent's own state, its neighbours' z and their steering vectors b_j.

        Without ``neighbour_steering`` the neighbours' pull is zero (as if
        they sent b = 0).
        """
        if neighbour_z is None:
            raise TypeError("a team agent's input needs its neighbours' z")
        self._last_u = self.compute_network_input(state.q, neighbour_z)
        pull = (
            None if neighbour_steering is None else self.coupling.compute_pull(neighbour_steering)
        )
        return self.compute_team_input(state, mode, self._last_u, pull)

    def compute_guards(
        self,
        t: float,
        state: ReducedState,
        mode: Any,
        neighbour_z: Mapping[str, Array] | None = None,
    ) -> Array:
        """The guards of :meth:`compute_team_guards` from the neighbours' z."""
        if neighbour_z is None:
            return np.full(1, -1.0)
        u = self.compute_network_input(state.q, neighbour_z)
        return self.compute_team_guards(t, state, mode, u)

    def compute_energy(self, state: ReducedState, mode: Any = None) -> DesiredEnergy:
        """Kinetic energy + V_dr at the last input's network input (NaN before any input)."""
        if self._last_u is None:
            return DesiredEnergy(float("nan"), float("nan"))
        return self.compute_team_energy(state, mode, self._last_u)

    def attach_repulsion(
        self, repulsion: Potential, gyroscopic: float = 0.0, reference: float = 1.0
    ) -> None:
        """Put the sensed repulsion into V_ds: g = -Ψ_s u + ∂U_i/∂s steers the heading away.

        ``gyroscopic`` > 0 adds the skew coupling of
        :class:`~nhpbc.controllers.pcd_controller.GyroscopicInterconnection`.
        """
        self.repulsion = repulsion
        if gyroscopic:
            self.law._J_function = GyroscopicInterconnection(
                self.model, self.law.J.copy(), repulsion, gyroscopic, reference
            )

    def initial_mode(self, t: float, state: ReducedState) -> npt.NDArray[np.int64]:
        """Branch 1, every member."""
        return np.full(state.q.shape[:-1], STEER, dtype=np.int64)

    def branch_code(self, mode: Any) -> npt.NDArray[np.int64]:
        """1 or 2, per member."""
        return np.asarray(STEER if mode is None else mode, dtype=np.int64)

    def transition(self, t: float, state: ReducedState, mode: Any, guard: Any) -> Any:
        """Enter branch 2 where guard 0 fired (-1: stay)."""
        return np.where(np.asarray(guard) == 0, HOLD, mode).astype(np.int64)

    def compute_goal_error(self, q: Array) -> GoalError | None:
        """Team agents have no goal of their own."""
        return None

    def compute_task_point(self, q: Array) -> Array:
        """The cooperative point in 3-D [..., 3]."""
        z = self.compute_cooperative_variable(q)
        return np.concatenate([z, np.zeros(z.shape[:-1] + (3 - z.shape[-1],))], axis=-1)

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
