r"""Batched groups: agents of one model and one law evaluated with arrays (docs/theory.md §11).

:class:`WheeledTeamGroup` steps wheeled team members — differential drives
(:class:`~nhpbc.models.DifferentialDriveModel`, or
:class:`~nhpbc.models.UrdfWheeledModel` with a built-in constraint kind) under
the proposed law in a team
(:class:`~nhpbc.team.pcd_cooperative.PcdCooperativeController`) — as one
struct of arrays. For these models everything is closed form (docs/theory.md
§3): with c, s = cos θ, sin θ and the body inertia M_b = [[m, 0, -m e],
[0, m, m d], [-m e, m d, I₀]],

.. math::

    S = \begin{bmatrix} c & 0 \\ s & 0 \\ 0 & 1 \end{bmatrix}, \quad
    \tilde M = \begin{bmatrix} m & -m e \\ -m e & I_0 \end{bmatrix}, \quad
    Y = m d\, ω \begin{bmatrix} 0 & 1 \\ -1 & 0 \end{bmatrix}, \quad
    \partial \tilde H / \partial q = 0,

so the plant is q̇ = (c v, s v, ω), ṗ̃ = Y ν + F̃ τ with F̃ = [[1, 1], [b, -b]]/R_w
(wheel torques) or I (force and torque). The law is the one of
:class:`~nhpbc.team.pcd_cooperative.PcdCooperativeController`, term by term,
with the consensus input from :class:`~nhpbc.simulation.groups.NetworkArrays`
and the sensed repulsion from the avoidance layer's arrays. A test checks
every quantity against the per-agent path to round-off.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from ..controllers.pcd_controller import HOLD, STEER
from ..models.differential_drive import DifferentialDriveModel
from ..models.urdf_wheeled_model import UrdfWheeledModel
from ..team.pcd_cooperative import PcdCooperativeController
from .groups import AgentGroup, NetworkArrays

Array = npt.NDArray[np.float64]


def _body(model: Any) -> tuple[float, float, float, float, float, float, bool]:
    """(m, m d, m e, I₀, b, R_w, wheel torques?) of a wheeled model."""
    if isinstance(model, DifferentialDriveModel):
        par = model.parameters
        return (
            par.mass,
            model._md,
            model._me,
            par.inertia,
            par.half_track,
            par.wheel_radius,
            True,
        )
    body = model.body
    return (
        body.mass,
        body.mass * body.com_offset,
        body.mass * body.com_lateral_offset,
        body.inertia,
        body.half_track,
        body.wheel_radius,
        model.actuation == "differential",
    )


@dataclass
class WheeledState:
    """The members' reduced states (arrays over the group)."""

    q: Array  #: [N, 3]
    p_t: Array  #: [N, 2]
    c: Array  #: cos θ [N]
    s: Array  #: sin θ [N]
    nu: Array  #: (v, ω) [N, 2]
    qdot: Array  #: [N, 3]
    # Set by the law at this state (the potential's pieces, for the logs).
    u: Array | None = None
    a: Array | None = None  #: A_sᵀ g [N]
    U: Array | None = None  #: sensed repulsion U_i [N]


class WheeledTeamGroup(AgentGroup):
    """Wheeled team members under the proposed law, as arrays (module docstring)."""

    cooperative = True

    @staticmethod
    def accepts(agent: Any) -> bool:
        """True for a differential drive under the team's proposed law."""
        model = agent.model
        if type(agent.controller) is not PcdCooperativeController:
            return False
        if type(model) is DifferentialDriveModel:
            return True
        return type(model) is UrdfWheeledModel and model._rolling

    def __init__(
        self,
        agents: Sequence[Any],
        members: Sequence[int],
        offsets: Sequence[int],
        index: dict[str, int],
        dim: int,
    ) -> None:
        """Build it.

        Args:
            agents: the members (all accepted).
            members: their team indices.
            offsets: where each member's q starts in the team vector.
            index: team index of every agent name.
            dim: ℓ of the team's z.
        """
        super().__init__(agents, members, offsets)
        bodies = np.array([_body(a.model)[:6] for a in self.agents])
        self.mass, self.md, self.me, self.inertia, self.b, self.R = bodies.T
        torques = {_body(a.model)[6] for a in self.agents}
        if len(torques) != 1:
            raise ValueError("a batched group needs one actuation")
        self.wheel_torques = torques.pop()
        laws = [a.controller.law for a in self.agents]
        controllers = [a.controller for a in self.agents]
        self.det = self.mass * self.inertia - self.me * self.me  # det M̃
        M_d = np.array([law.M_d for law in laws])
        self.M_d = M_d
        self.M_d_inv = np.array([law.M_d_inv for law in laws])
        self.B = None if laws[0].B is None else np.array([law.B for law in laws])
        self.K_v = None if laws[0].K_v is None else np.array([law.K_v for law in laws])
        if any((law.B is None) != (self.B is None) for law in laws):
            raise ValueError("a batched group needs one kind of damping")
        self.Q_r = np.array([float(c.potential.weight[0, 0]) for c in controllers])
        self.Psi_s = np.array([c.potential.Psi_s for c in controllers])  # [N, 2, ℓ]
        self.variable_dim = dim
        self.height = np.array([c.variable.height for c in controllers])
        self.network = NetworkArrays([c.coupling for c in controllers], index, dim)
        self.stiffness_s = np.einsum(
            "nal,nlk,nbk->nab", self.Psi_s, self.network.stiffness, self.Psi_s
        )  # Ψ_s K Ψ_sᵀ [N, 2, 2]
        self.J = np.array([c.law.J for c in controllers])  # J₀ [N, 2, 2]
        self.has_J = bool(np.any(self.J))
        self.goal_r = np.array(
            [np.nan if c.goal_r is None else float(c.goal_r[0]) for c in controllers]
        )
        self.Q_r_goal = np.array(
            [np.nan if c.Q_r_goal is None else float(c.Q_r_goal[0, 0]) for c in controllers]
        )
        self.position_threshold = np.array([c.switch.position_threshold for c in controllers])
        self.velocity_threshold = np.array([c.switch.velocity_threshold for c in controllers])
        self.has_goal = ~np.isnan(self.goal_r)
        self.guarded = bool(np.any(self.has_goal))
        # Avoidance: filled by attach_avoidance.
        self.avoidance: Any = None
        self.reacts = np.zeros(len(self), dtype=bool)
        self.rotation: Array | None = None
        self.gyroscopic = np.zeros(len(self))
        self.reference = np.ones(len(self))

    def attach_avoidance(self, avoidance: Any) -> None:
        """Read the members' sensed repulsion from ``avoidance``'s arrays."""
        self.avoidance = avoidance
        repulsions = [avoidance.repulsions[int(i)] for i in self.members]
        self.reacts = np.array([r is not None for r in repulsions])
        rotations = np.tile(np.eye(2), (len(self), 1, 1))
        any_rotation = False
        for j, (agent, repulsion) in enumerate(zip(self.agents, repulsions, strict=True)):
            if repulsion is None:
                continue
            if repulsion.steering.rotation is not None:
                rotations[j] = repulsion.steering.rotation
                any_rotation = True
            function = agent.controller.law._J_function
            if function is not None:
                self.gyroscopic[j] = function.gain
                self.reference[j] = function.reference
        self.rotation = rotations if any_rotation else None

    # -- plant -----------------------------------------------------------------

    def evaluate(self, x: Array) -> WheeledState:
        """Closed forms of the reduced model at every member's (q, p̃)."""
        q = x[self.index_q]
        p_t = x[self.index_p]
        c, s = np.cos(q[:, 2]), np.sin(q[:, 2])
        # ν = M̃⁻¹ p̃ with M̃ = [[m, -m e], [-m e, I₀]].
        v = (self.inertia * p_t[:, 0] + self.me * p_t[:, 1]) / self.det
        w = (self.me * p_t[:, 0] + self.mass * p_t[:, 1]) / self.det
        nu = np.stack([v, w], axis=1)
        qdot = np.stack([c * v, s * v, w], axis=1)
        return WheeledState(q, p_t, c, s, nu, qdot)

    def positions(self, state: WheeledState) -> Array:
        """Q [N, 3]."""
        return state.q

    def velocities(self, state: WheeledState) -> tuple[Array, Array]:
        """(q̇ [N, 3], ν [N, 2])."""
        return state.qdot, state.nu

    def _input_map(self, tau: Array) -> Array:
        """F̃ τ [N, 2]."""
        if not self.wheel_torques:
            return tau
        total = (tau[:, 0] + tau[:, 1]) / self.R
        turn = self.b * (tau[:, 0] - tau[:, 1]) / self.R
        return np.stack([total, turn], axis=1)

    def _gyroscopic(self, state: WheeledState) -> Array:
        """Y ν = m d ω (ω, -v) [N, 2]."""
        v, w = state.nu[:, 0], state.nu[:, 1]
        return np.stack([self.md * w * w, -self.md * w * v], axis=1)

    def dynamics(self, state: WheeledState, tau: Array) -> tuple[Array, Array]:
        """q̇ = S ν, ṗ̃ = Y ν + F̃ τ (∂H̃/∂q = 0)."""
        return state.qdot, self._gyroscopic(state) + self._input_map(tau)

    # -- law -------------------------------------------------------------------

    def cooperative_variables(self, state: WheeledState) -> Array:
        """Z = (x, y[, h]) [N, ℓ]."""
        if self.variable_dim == 2:
            return state.q[:, :2]
        return np.column_stack([state.q[:, :2], self.height])

    def _repulsion(self) -> tuple[Array, Array, Array, Array, Array]:
        """(U, ∂U/∂q, U_s, ∂U_s/∂q, ∂²U_s/∂q²) of every member (zero for those that don't react)."""
        count = len(self)
        if self.avoidance is None:
            zero = np.zeros(count)
            return zero, np.zeros((count, 3)), zero, np.zeros((count, 3)), np.zeros((count, 3, 3))
        arrays = self.avoidance.arrays
        rows = self.members
        U = arrays.value[rows]
        gU = arrays.gradient[rows, :3]
        Us = arrays.steering_value[rows]
        gUs = arrays.steering_gradient[rows, :3]
        HUs = arrays.steering_hessian[rows, :3, :3]
        if not np.all(self.reacts):
            keep = self.reacts
            U, Us = np.where(keep, U, 0.0), np.where(keep, Us, 0.0)
            gU = np.where(keep[:, None], gU, 0.0)
            gUs = np.where(keep[:, None], gUs, 0.0)
            HUs = np.where(keep[:, None, None], HUs, 0.0)
        return U, gU, Us, gUs, HUs

    def _potential_gradient(
        self, state: WheeledState, modes: npt.NDArray[np.int64], z_team: Array
    ) -> Array:
        """∂(U_i + V_dr)/∂q with the neighbours' z fixed [N, 3] (as _NetworkSteeringPotential)."""
        z = self.cooperative_variables(state)
        u = self.network.compute(z, z_team)
        network = -np.einsum("nal,nl->na", self.Psi_s, u)  # -Ψ_s u [N, 2]
        U, gU, Us, gUs, HUs = self._repulsion()
        steering_planar = gUs[:, :2]
        steering_rows = HUs[:, :2, :]
        if self.rotation is not None:
            steering_planar = np.einsum("nab,nb->na", self.rotation, steering_planar)
            steering_rows = np.einsum("nab,nbk->nak", self.rotation, steering_rows)
        g = network + steering_planar
        c, s = state.c, state.s
        a = s * g[:, 0] - c * g[:, 1]  # A_sᵀ g with A_s = (sin θ, -cos θ)
        weighted = self.Q_r * a
        dg = steering_rows.copy()
        dg[:, :, :2] += self.stiffness_s
        gradient = np.zeros((len(self), 3))
        gradient[:, 2] = gU[:, 2]
        gradient[:, :2] = network + gU[:, :2]
        steer = (modes != HOLD) | ~self.has_goal
        along = s[:, None] * dg[:, 0, :] - c[:, None] * dg[:, 1, :]  # A_sᵀ ∂g/∂q [N, 3]
        turn = c * g[:, 0] + s * g[:, 1]  # gᵀ ∂A_s/∂θ
        steering = weighted[:, None] * along
        steering[:, 2] += weighted * turn
        gradient = np.where(steer[:, None], gradient + steering, gradient)
        if self.guarded:
            hold = ~steer & self.has_goal
            held = gradient[:, 2] + self.Q_r_goal * (state.q[:, 2] - self.goal_r)
            gradient[:, 2] = np.where(hold, held, gradient[:, 2])
        state.u, state.a, state.U = u, a, U
        return gradient

    def inputs(self, state: WheeledState, modes: Any, z: Array | None, t: float) -> Array:
        """τ of paper eq. feedback_law with V_d = U_i + V_dr (module docstring)."""
        assert z is not None
        gradient = self._potential_gradient(state, modes, z)
        c, s = state.c, state.s
        # Sᵀ ∂V_d/∂q, then M_d M̃⁻¹ of it (M_d block diagonal).
        f0 = c * gradient[:, 0] + s * gradient[:, 1]
        f1 = gradient[:, 2]
        g0 = (self.inertia * f0 + self.me * f1) / self.det
        g1 = (self.me * f0 + self.mass * f1) / self.det
        shaped = np.stack(
            [
                self.M_d[:, 0, 0] * g0 + self.M_d[:, 0, 1] * g1,
                self.M_d[:, 1, 0] * g0 + self.M_d[:, 1, 1] * g1,
            ],
            axis=1,
        )
        force = -shaped - self._gyroscopic(state)
        w = np.einsum("nab,nb->na", self.M_d_inv, state.p_t)
        if self.has_J:
            force = force + np.einsum("nab,nb->na", self.J, w)
        if self.avoidance is not None and np.any(self.gyroscopic):
            assert state.U is not None
            sigma = self.gyroscopic * np.minimum(1.0, state.U / self.reference)
            force = force + sigma[:, None] * np.stack([-w[:, 1], w[:, 0]], axis=1)
        if self.B is not None:
            return self._solve_input(force - np.einsum("nab,nb->na", self.B, w))
        assert self.K_v is not None
        return self._solve_input(force) - np.einsum(
            "nab,nb->na", self.K_v, self._input_map_transpose(w)
        )

    def _solve_input(self, force: Array) -> Array:
        """τ with F̃ τ = force."""
        if not self.wheel_torques:
            return force
        half = 0.5 * self.R
        return np.stack(
            [
                half * (force[:, 0] + force[:, 1] / self.b),
                half * (force[:, 0] - force[:, 1] / self.b),
            ],
            axis=1,
        )

    def _input_map_transpose(self, w: Array) -> Array:
        """F̃ᵀ w [N, 2]."""
        if not self.wheel_torques:
            return w
        return np.stack(
            [(w[:, 0] + self.b * w[:, 1]) / self.R, (w[:, 0] - self.b * w[:, 1]) / self.R],
            axis=1,
        )

    # -- modes -----------------------------------------------------------------

    def initial_modes(self, t: float, state: WheeledState) -> npt.NDArray[np.int64]:
        """Branch 1 for everyone."""
        return np.full(len(self), STEER, dtype=np.int64)

    def settle(
        self, t: float, state: WheeledState, modes: Any, z: Array | None
    ) -> list[tuple[int, str, int, int]]:
        """Branch 1 → 2 where ‖-Ψ_s u‖ < s^d and ‖ṡ‖ < ṡ^d (members with a heading goal)."""
        if not self.guarded:
            return []
        assert z is not None
        candidates = self.has_goal & (modes != HOLD)
        if not np.any(candidates):
            return []
        u = self.network.compute(self.cooperative_variables(state), z)
        g = np.linalg.norm(np.einsum("nal,nl->na", self.Psi_s, u), axis=1)
        speed = np.linalg.norm(state.qdot[:, :2], axis=1)
        guard = np.minimum(self.position_threshold - g, self.velocity_threshold - speed)
        firing = np.flatnonzero(candidates & (guard > 0.0))
        modes[firing] = HOLD
        return [(int(j), "branch_switch", STEER, HOLD) for j in firing]

    def branch_codes(self, modes: Any) -> npt.NDArray[np.int64]:
        """1 or 2."""
        return np.asarray(modes, dtype=np.int64)

    # -- logs ------------------------------------------------------------------

    def energies(self, state: WheeledState, modes: Any) -> tuple[Array, Array]:
        """H_d = ½ p̃ᵀ M_d⁻¹ p̃ + V_dr + U_i (after :meth:`inputs` at this state)."""
        assert state.a is not None and state.U is not None
        steer = 0.5 * self.Q_r * state.a * state.a
        V_d = steer
        if self.guarded:
            e = state.q[:, 2] - self.goal_r
            hold = (modes == HOLD) & self.has_goal
            V_d = np.where(hold, 0.5 * self.Q_r_goal * e * e, steer)
        V_d = V_d + state.U
        w = np.einsum("nab,nb->na", self.M_d_inv, state.p_t)
        return 0.5 * np.einsum("na,na->n", state.p_t, w) + V_d, V_d

    def momenta(self, state: WheeledState) -> Array:
        """P = M q̇ [N, 3]."""
        c, s = state.c, state.s
        v, w = state.nu[:, 0], state.nu[:, 1]
        return np.stack(
            [
                v * self.mass * c + w * (-self.me * c - self.md * s),
                v * self.mass * s + w * (-self.me * s + self.md * c),
                -v * self.me + w * self.inertia,
            ],
            axis=1,
        )

    def residuals(self, state: WheeledState) -> Array:
        """|ẋ sin θ - ẏ cos θ| [N]."""
        return np.abs(state.qdot[:, 0] * state.s - state.qdot[:, 1] * state.c)
