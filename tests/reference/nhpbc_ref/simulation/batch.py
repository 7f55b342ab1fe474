r"""Batched wheeled groups: differential drives evaluated with arrays (docs/theory.md §11).

Two groups step differential drives
(:class:`~nhpbc.models.DifferentialDriveModel`, or
:class:`~nhpbc.models.UrdfWheeledModel` with a built-in constraint kind) as
one struct of arrays: :class:`WheeledTeamGroup` under the proposed law in a
team (:class:`~nhpbc.team.pcd_cooperative.PcdCooperativeController`) and
:class:`WheeledGoalGroup` under the proposed law to their own goals
(:class:`~nhpbc.controllers.PcdController`, branches 1–3). For these
models everything is closed form (docs/theory.md §3): with c, s = cos θ,
sin θ and the body inertia M_b = [[m, 0, -m e], [0, m, m d], [-m e, m d, I₀]],

.. math::

    S = \begin{bmatrix} c & 0 \\ s & 0 \\ 0 & 1 \end{bmatrix}, \quad
    \tilde M = \begin{bmatrix} m & -m e \\ -m e & I_0 \end{bmatrix}, \quad
    Y = m d\, ω \begin{bmatrix} 0 & 1 \\ -1 & 0 \end{bmatrix}, \quad
    \partial \tilde H / \partial q = 0,

so the plant is q̇ = (c v, s v, ω), ṗ̃ = Y ν + F̃ τ with F̃ = [[1, 1], [b, -b]]/R_w
(wheel torques) or I (force and torque). The laws are those of the two
controllers, term by term, around one steering expression
(:meth:`_WheeledGroup._steering`), with the consensus input from
:class:`~nhpbc.simulation.groups.NetworkArrays` and the sensed repulsion from
the avoidance layer's arrays. Tests check every quantity against the
per-agent path to round-off.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from ..controllers.pcd_controller import HOLD, REAIM, STEER, PcdController, PcdMode, wrap
from ..models.differential_drive import DifferentialDriveModel
from ..models.urdf_wheeled_model import UrdfWheeledModel
from ..team.pcd_cooperative import PcdCooperativeController
from .groups import MAX_INSTANT_TRANSITIONS, AgentGroup, NetworkArrays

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


def _rolling(model: Any) -> bool:
    """A differential drive in closed form: the built-in model, or a URDF one of a built-in kind."""
    if type(model) is DifferentialDriveModel:
        return True
    return type(model) is UrdfWheeledModel and model._rolling


class _WheeledGroup(AgentGroup):
    """What the wheeled groups share: the plant, the IDA-PBC law around a potential gradient."""

    @staticmethod
    def _law_of(controller: Any) -> Any:
        return controller

    def _init_wheeled(self) -> None:
        bodies = np.array([_body(a.model)[:6] for a in self.agents])
        self.mass, self.md, self.me, self.inertia, self.b, self.R = bodies.T
        torques = {_body(a.model)[6] for a in self.agents}
        if len(torques) != 1:
            raise ValueError("a batched group needs one actuation")
        self.wheel_torques = torques.pop()
        laws = [self._law_of(a.controller) for a in self.agents]
        self.det = self.mass * self.inertia - self.me * self.me  # det M̃
        self.M_d = np.array([law.M_d for law in laws])
        self.M_d_inv = np.array([law.M_d_inv for law in laws])
        self.B = None if laws[0].B is None else np.array([law.B for law in laws])
        self.K_v = None if laws[0].K_v is None else np.array([law.K_v for law in laws])
        if any((law.B is None) != (self.B is None) for law in laws):
            raise ValueError("a batched group needs one kind of damping")
        self.J = np.array([law.J for law in laws])  # J₀ [N, 2, 2]
        self.has_J = bool(np.any(self.J))
        self._laws = laws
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
            function = self._law_of(agent.controller)._J_function
            if function is not None:
                self.gyroscopic[j] = function.gain
                self.reference[j] = function.reference
        self.rotation = rotations if any_rotation else None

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

    def _steering(
        self, state: WheeledState, base: Array, stiffness: Array
    ) -> tuple[Array, Array, Array, Array]:
        """Pieces of ∂V_d/∂q around g = ``base`` + ∂U_s/∂s (rotated), with ∂base/∂s = ``stiffness``.

        Returns (translation and repulsion part [N, 3], steering part [N, 3],
        A_sᵀ g [N], U_i [N]): the gradient of V_ds + U_i is the first, the
        steering term V_dr = ½ Q_r (A_sᵀ g)² adds the second (as
        :class:`~nhpbc.potentials.SteeringPotential`).
        """
        U, gU, Us, gUs, HUs = self._repulsion()
        steering_planar = gUs[:, :2]
        steering_rows = HUs[:, :2, :]
        if self.rotation is not None:
            steering_planar = np.einsum("nab,nb->na", self.rotation, steering_planar)
            steering_rows = np.einsum("nab,nbk->nak", self.rotation, steering_rows)
        g = base + steering_planar
        c, s = state.c, state.s
        a = s * g[:, 0] - c * g[:, 1]  # A_sᵀ g with A_s = (sin θ, -cos θ)
        weighted = self.Q_r * a
        dg = steering_rows.copy()
        dg[:, :, :2] += stiffness
        gradient = np.zeros((len(self), 3))
        gradient[:, 2] = gU[:, 2]
        gradient[:, :2] = base + gU[:, :2]
        along = s[:, None] * dg[:, 0, :] - c[:, None] * dg[:, 1, :]  # A_sᵀ ∂g/∂q [N, 3]
        turn = c * g[:, 0] + s * g[:, 1]  # gᵀ ∂A_s/∂θ
        steering = weighted[:, None] * along
        steering[:, 2] += weighted * turn
        return gradient, steering, a, U

    def _input_from_gradient(self, state: WheeledState, gradient: Array) -> Array:
        """τ of paper eq. feedback_law for ∂V_d/∂q = ``gradient`` [N, 3] (∂H̃/∂q = 0)."""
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


class WheeledTeamGroup(_WheeledGroup):
    """Wheeled team members under the proposed law, as arrays (module docstring)."""

    cooperative = True

    @staticmethod
    def accepts(agent: Any) -> bool:
        """True for a differential drive under the team's proposed law."""
        return type(agent.controller) is PcdCooperativeController and _rolling(agent.model)

    @staticmethod
    def _law_of(controller: Any) -> Any:
        return controller.law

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
        self._init_wheeled()
        controllers = [a.controller for a in self.agents]
        self.Q_r = np.array([float(c.potential.weight[0, 0]) for c in controllers])
        self.Psi_s = np.array([c.potential.Psi_s for c in controllers])  # [N, 2, ℓ]
        self.variable_dim = dim
        self.height = np.array([c.variable.height for c in controllers])
        self.network = NetworkArrays([c.coupling for c in controllers], index, dim)
        self.stiffness_s = np.einsum(
            "nal,nlk,nbk->nab", self.Psi_s, self.network.stiffness, self.Psi_s
        )  # Ψ_s K Ψ_sᵀ [N, 2, 2]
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

    # -- plant -----------------------------------------------------------------

    # -- law -------------------------------------------------------------------

    def cooperative_variables(self, state: WheeledState) -> Array:
        """Z = (x, y[, h]) [N, ℓ]."""
        if self.variable_dim == 2:
            return state.q[:, :2]
        return np.column_stack([state.q[:, :2], self.height])

    def _potential_gradient(
        self, state: WheeledState, modes: npt.NDArray[np.int64], z_team: Array
    ) -> Array:
        """∂(U_i + V_dr)/∂q with the neighbours' z fixed [N, 3] (as _NetworkSteeringPotential)."""
        z = self.cooperative_variables(state)
        u = self.network.compute(z, z_team)
        network = -np.einsum("nal,nl->na", self.Psi_s, u)  # -Ψ_s u [N, 2]
        gradient, steering, a, U = self._steering(state, network, self.stiffness_s)
        steer = (modes != HOLD) | ~self.has_goal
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
        return self._input_from_gradient(state, self._potential_gradient(state, modes, z))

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


@dataclass
class GoalModes:
    """Modes of a :class:`WheeledGoalGroup`: each member's branch and re-aim heading."""

    branch: npt.NDArray[np.int64]  #: STEER (1), HOLD (2) or REAIM (3) [N]
    aim: Array  #: r_a of members re-aiming (NaN otherwise) [N]

    @classmethod
    def of(cls, modes: Sequence[PcdMode]) -> GoalModes:
        """From the controllers' own modes."""
        return cls(
            np.array([m.branch for m in modes], dtype=np.int64),
            np.array([np.nan if m.aim is None else float(m.aim[0]) for m in modes]),
        )


class WheeledGoalGroup(_WheeledGroup):
    """Differential drives under the proposed law to their own goals (:class:`PcdController`).

    The law of :class:`~nhpbc.controllers.PcdController` with the branches of
    the paper (1: steer, 2: hold the heading goal) and the re-aim branch of
    the stall escape (3), all as arrays: V_d is V_ds + U_i + V_dr in branch 1,
    V_ds + U_i + ½ Q_r*(r - r*)² in branch 2, and ½ Q_a (r - r_a)² + U_i in
    branch 3. The guards are evaluated for every member at once; a re-aim
    transition asks the member's own controller for its aim r_a (a rare
    event, a small optimisation per member).
    """

    cooperative = False

    @staticmethod
    def accepts(agent: Any) -> bool:
        """True for a differential drive under :class:`PcdController`."""
        return type(agent.controller) is PcdController and _rolling(agent.model)

    def __init__(
        self,
        agents: Sequence[Any],
        members: Sequence[int],
        offsets: Sequence[int],
        index: dict[str, int] | None = None,
        dim: int | None = None,
    ) -> None:
        """Build the group.

        Args:
            agents: the members (all accepted by :meth:`accepts`).
            members: their team indices.
            offsets: where each member's q starts in the team vector.
            index: unused (the members are in no team).
            dim: unused.
        """
        super().__init__(agents, members, offsets)
        self._init_wheeled()
        cs: list[PcdController] = [a.controller for a in self.agents]
        self.controllers = cs
        self.goal_s = np.array([c.goal_s for c in cs])
        self.Q_s = np.array([c.Q_s for c in cs])
        self.Q_r = np.array([float(c.Q_r[0, 0]) for c in cs])
        self.has_hold = np.array([c._hold is not None for c in cs])
        self.goal_r = np.array([np.nan if c.goal_r is None else float(c.goal_r[0]) for c in cs])
        self.Q_r_goal = np.array(
            [np.nan if c.Q_r_goal is None else float(c.Q_r_goal[0, 0]) for c in cs]
        )
        self.position_threshold = np.array([c.switch.position_threshold for c in cs])
        self.velocity_threshold = np.array([c.switch.velocity_threshold for c in cs])
        escapes = [c.stall_escape for c in cs]
        self.has_escape = np.array([e is not None for e in escapes])

        def field(name: str) -> Array:
            return np.array([np.nan if e is None else float(getattr(e, name)) for e in escapes])

        self.escape_velocity = field("velocity_threshold")
        self.escape_abeam = field("abeam_threshold")
        self.escape_aligned = field("aligned_threshold")
        self.escape_rate = field("rate_threshold")
        self.escape_distance = field("min_distance")
        self.Q_aim = np.array(
            [float(c.Q_aim[0, 0]) if c.stall_escape is not None else np.nan for c in cs]
        )
        self.guarded = bool(np.any(self.has_hold) or np.any(self.has_escape))

    def _gradient(self, state: WheeledState, modes: GoalModes) -> Array:
        """∂V_d/∂q of each member's branch [N, 3]."""
        error = state.q[:, :2] - self.goal_s
        base = np.einsum("nab,nb->na", self.Q_s, error)  # ∂V_ds/∂s
        gradient, steering, a, U = self._steering(state, base, self.Q_s)
        branch = modes.branch
        result = np.where((branch == STEER)[:, None], gradient + steering, gradient)
        theta = state.q[:, 2]
        hold = branch == HOLD
        if np.any(hold):
            result[:, 2] = np.where(
                hold, result[:, 2] + self.Q_r_goal * (theta - self.goal_r), result[:, 2]
            )
        aim = branch == REAIM
        if np.any(aim):
            # Branch 3 has no V_ds: the aim and the repulsion only.
            gU = self._repulsion()[1]
            result[:, :2] = np.where(aim[:, None], gU[:, :2], result[:, :2])
            result[:, 2] = np.where(
                aim, gradient[:, 2] + self.Q_aim * (theta - modes.aim), result[:, 2]
            )
        state.a, state.U = a, U
        state.u = error  # kept for the energies
        return result

    def inputs(self, state: WheeledState, modes: Any, z: Array | None, t: float) -> Array:
        """τ of paper eq. feedback_law in each member's branch."""
        return self._input_from_gradient(state, self._gradient(state, modes))

    # -- modes -----------------------------------------------------------------

    def initial_modes(self, t: float, state: WheeledState) -> GoalModes:
        """Branch 1 for everyone."""
        return GoalModes(np.full(len(self), STEER, dtype=np.int64), np.full(len(self), np.nan))

    def _guards(self, state: WheeledState, modes: GoalModes) -> Array:
        """:meth:`PcdController.compute_guards` of every member [N, 3]."""
        count = len(self)
        error = state.q[:, :2] - self.goal_s
        distance = np.linalg.norm(error, axis=1)
        guards = np.full((count, 3), -1.0)
        branch = modes.branch
        switch = self.has_hold & (branch != HOLD)
        if np.any(switch):
            speed = np.linalg.norm(state.qdot[:, :2], axis=1)
            value = np.minimum(self.position_threshold - distance, self.velocity_threshold - speed)
            guards[:, 0] = np.where(switch, value, -1.0)
        escape = self.has_escape & ((branch == STEER) | (branch == REAIM))
        if np.any(escape):
            U, gU, Us, gUs, HUs = self._repulsion()
            planar = gUs[:, :2]
            if self.rotation is not None:
                planar = np.einsum("nab,nb->na", self.rotation, planar)
            g = np.einsum("nab,nb->na", self.Q_s, error) + planar
            norm_g = np.linalg.norm(g, axis=1)
            along = np.abs(state.c * g[:, 0] + state.s * g[:, 1])
            with np.errstate(invalid="ignore", divide="ignore"):
                cosine = np.where(norm_g == 0.0, 1.0, along / norm_g)
            stall = np.minimum(
                np.minimum(
                    self.escape_velocity - np.linalg.norm(state.nu, axis=1),
                    self.escape_abeam - cosine,
                ),
                distance - self.escape_distance,
            )
            guards[:, 1] = np.where(escape & (branch == STEER), stall, -1.0)
            rate = np.abs(state.qdot[:, 2])
            settled = np.where(
                np.isnan(modes.aim), -1.0, 1e-3 - np.abs(wrap(state.q[:, 2] - modes.aim))
            )
            aligned = np.minimum(
                np.maximum(cosine - self.escape_aligned, settled), self.escape_rate - rate
            )
            guards[:, 2] = np.where(escape & (branch == REAIM), aligned, -1.0)
        return guards

    def settle(
        self, t: float, state: WheeledState, modes: Any, z: Array | None
    ) -> list[tuple[int, str, int, int]]:
        """Fire every positive guard (the first of each member's, as the controller does)."""
        if not self.guarded:
            return []
        made: list[tuple[int, str, int, int]] = []
        for _ in range(MAX_INSTANT_TRANSITIONS):
            guards = self._guards(state, modes)
            firing = np.flatnonzero(np.any(guards > 0.0, axis=1))
            if firing.size == 0:
                return made
            for j in firing.tolist():
                guard = int(np.flatnonzero(guards[j] > 0.0)[0])
                before = int(modes.branch[j])
                controller = self.controllers[j]
                if guard == 0:
                    modes.branch[j], modes.aim[j] = HOLD, np.nan
                elif guard == 1:
                    member = controller.model.reduce(state.q[j], state.p_t[j])
                    if self.avoidance is not None and self.reacts[j]:
                        # The member's own law chooses the aim: give it this sample's repulsion.
                        self.avoidance.write_repulsion(int(self.members[j]), member.q)
                    modes.branch[j] = REAIM
                    modes.aim[j] = float(controller._aim(member)[0])
                else:
                    modes.branch[j], modes.aim[j] = STEER, np.nan
                made.append((j, controller.guard_names[guard], before, int(modes.branch[j])))
        raise RuntimeError(f"guards keep firing at t = {t}")

    def branch_codes(self, modes: Any) -> npt.NDArray[np.int64]:
        """1, 2 or 3."""
        return np.asarray(modes.branch, dtype=np.int64)

    def energies(self, state: WheeledState, modes: Any) -> tuple[Array, Array]:
        """H_d = ½ p̃ᵀ M_d⁻¹ p̃ + V_d of each member's branch (after :meth:`inputs`)."""
        assert state.a is not None and state.U is not None and state.u is not None
        error = state.u
        shaping = 0.5 * np.einsum("na,nab,nb->n", error, self.Q_s, error)
        branch = modes.branch
        theta = state.q[:, 2]
        V_d = shaping + 0.5 * self.Q_r * state.a * state.a
        V_d = np.where(
            branch == HOLD, shaping + 0.5 * self.Q_r_goal * (theta - self.goal_r) ** 2, V_d
        )
        V_d = np.where(branch == REAIM, 0.5 * self.Q_aim * (theta - modes.aim) ** 2, V_d)
        V_d = V_d + state.U
        w = np.einsum("nab,nb->na", self.M_d_inv, state.p_t)
        return 0.5 * np.einsum("na,na->n", state.p_t, w) + V_d, V_d
