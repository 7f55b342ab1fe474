r"""Fully actuated arms stepped together: struct-of-arrays manipulators (docs/theory.md §11).

:class:`ArmGroup` evaluates a group of :class:`~nhpbc.models.PinocchioModel`
arms of one size n under the IDA-PBC law of
:class:`~nhpbc.controllers.ManipulatorController` with M_d = M, alone or as
team members (:class:`~nhpbc.team.CooperativeController` with a
:class:`~nhpbc.team.cooperative.FramePositionVariable`). For these arms k = 0,
S = F = I, Y = 0 and p̃ = p = M q̇, so the reduced model and the law reduce to

.. math::

    \dot q = M^{-1} p, \qquad \dot p = τ - g(q) + C(q, \dot q)^T \dot q,

    τ = g(q) - ∂V_s/∂q - K_v \dot q + Ψ (u - K_d Ψ^T \dot q),

with Ψ = J_zᵀ the transposed Jacobian of the frame of z and u the consensus
input of :class:`~nhpbc.simulation.groups.NetworkArrays` (the network term
(F̃ᵀF̃)⁻¹F̃ᵀ M_d M̃⁻¹ Sᵀ Ψ (u - K_d ż) of the per-agent law is Ψ (u - K_d ż) when
M_d = M̃ and S = F = I). Members may be different robots of the same n.

What is evaluated where:

- :meth:`ArmGroup.evaluate` (every Runge–Kutta stage) calls Pinocchio's
  ``computeMinverse`` once per member and forms q̇ = M⁻¹ p over the group;
- the plant (:meth:`ArmGroup.dynamics`) adds g (``computeGeneralizedGravity``)
  and Cᵀ q̇ (``computeCoriolisMatrix`` at q̇), once per member and state;
- the law (:meth:`ArmGroup.inputs`, once per control sample) shares g with
  the plant and adds the frame kinematics of z and of task-space potentials
  (``computeFrameJacobian``, which also places the frame), once per member,
  frame and state.

M itself is never needed. Everything else — M⁻¹ p, Cᵀ q̇, the joint-space
quadratic potentials (goal and posture terms, as arrays of weights and
targets), the task-space potentials Jᵀ K (x - x*), the damping and the network
term — is numpy over the group. Each member has its own ``pin.Data``; every
call passes its q, so states of the group may be evaluated in any order.
A test checks every quantity against the per-agent path to round-off.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from itertools import repeat
from typing import Any

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from ..controllers.manipulator_controller import ManipulatorController
from ..models.pinocchio_model import PinocchioModel
from ..potentials.frame_position_potential import FramePositionPotential
from ..potentials.potential import Potential, SumPotential, ZeroPotential
from ..potentials.quadratic_potential import QuadraticPotential
from ..team.cooperative import CooperativeController, FramePositionVariable
from ..team.graph import LocalCoupling
from .groups import AgentGroup, NetworkArrays

Array = npt.NDArray[np.float64]

_WORLD_ALIGNED = pin.LOCAL_WORLD_ALIGNED


def _flatten(potential: Potential) -> list[Potential] | None:
    """The terms of ``potential`` (SumPotential expanded), or None if one cannot be batched."""
    if type(potential) is SumPotential:
        terms: list[Potential] = []
        for term in potential.terms:
            inner = _flatten(term)
            if inner is None:
                return None
            terms.extend(inner)
        return terms
    if type(potential) in (QuadraticPotential, FramePositionPotential, ZeroPotential):
        return [potential]
    return None


def _law(agent: Any) -> tuple[ManipulatorController | None, CooperativeController | None]:
    """(the agent's manipulator law, its team controller or None); (None, None) if neither."""
    controller = agent.controller
    if type(controller) is ManipulatorController:
        return controller, None
    if type(controller) is CooperativeController and type(controller.law) is ManipulatorController:
        return controller.law, controller
    return None, None


@dataclass
class ArmState:
    """The members' reduced states, as arrays over the group.

    ``q``, ``p``, ``M_inv`` and ``qdot`` are set by :meth:`ArmGroup.evaluate`;
    the other fields are filled on first use (by the plant or the law) and
    kept, so each Pinocchio term is computed at most once per state.
    """

    q: Array  #: configurations [N, n]
    p: Array  #: momenta p̃ = p [N, n]
    M_inv: Array  #: M⁻¹ [N, n, n]
    qdot: Array  #: q̇ = ν = M⁻¹ p [N, n]
    gravity: Array | None = None  #: g(q) = ∂V/∂q [N, n]
    coriolis: Array | None = None  #: C(q, q̇)ᵀ q̇ = ∂T/∂q at fixed q̇ [N, n]
    frame_x: Array | None = None  #: world positions of the frame slots [S, N, 3]
    frame_J: Array | None = None  #: their Jacobians ∂x/∂q [S, N, 3, n]
    extra: dict[str, Any] = field(default_factory=dict)  #: per-state cache of the law

    @property
    def p_t(self) -> Array:
        """The reduced momenta p̃ = p [N, n] (S = I)."""
        return self.p


@dataclass
class _FrameSlot:
    """One frame per member (the members' s-th frame), for the kinematics."""

    rows: npt.NDArray[np.int64]  #: members that have an s-th frame
    full: bool  #: every member has one
    models: list[Any]
    datas: list[Any]
    frames: list[int]
    translations: list[Array]  #: views of the frames' oMf translations (Pinocchio updates them)


class ArmGroup(AgentGroup):
    """Pinocchio arms under the manipulator IDA-PBC law, as arrays (module docstring).

    Attributes:
        cooperative: some member is in a team.
        team_rows: positions (in the group) of the team members [N_c].
        network: the team members' consensus inputs (None without team members).
    """

    @staticmethod
    def accepts(agent: Any) -> bool:
        """True for a Pinocchio arm under the manipulator law with M_d = M and no repulsion.

        The law is a :class:`ManipulatorController` on the agent's own model,
        alone or inside a :class:`CooperativeController` whose z is a frame
        position of that model and whose coupling is a :class:`LocalCoupling`;
        its V_d is a sum of joint-space quadratic, task-space frame-position
        and zero potentials (of the same model).
        """
        model = agent.model
        if type(model) is not PinocchioModel:
            return False
        law, team = _law(agent)
        if law is None or law.model is not model:
            return False
        if not law._plant_inertia or law.repulsion is not None or law.K_v is None:
            return False
        if team is not None:
            variable = team.variable
            if type(variable) is not FramePositionVariable or variable.model is not model:
                return False
            if type(team.coupling) is not LocalCoupling:
                return False
        terms = _flatten(law.potential)
        if terms is None:
            return False
        for term in terms:
            if isinstance(term, QuadraticPotential) and term.n != model.n:
                return False
            if isinstance(term, FramePositionPotential) and term.model is not model:
                return False
            if isinstance(term, ZeroPotential) and term.n != model.n:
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
            agents: the members (each accepted by :meth:`accepts`, all of one n).
            members: their team indices.
            offsets: where each member's q starts in the team state vector.
            index: team index of every agent name (needed with team members).
            dim: ℓ of the team's z (default: the team members' own).

        Raises:
            ValueError: a member is not accepted, the sizes differ, or team
                members come without ``index``.
        """
        super().__init__(agents, members, offsets)
        for agent in self.agents:
            if not self.accepts(agent):
                raise ValueError(f"{agent.name}: not an arm that ArmGroup can batch")
            if agent.model.n != self.n:
                raise ValueError("an ArmGroup needs members of one size n")
        count, n = len(self.agents), self.n
        laws = [_law(agent) for agent in self.agents]
        self._models = [agent.model.pin_model for agent in self.agents]
        # One Data per member, the group's own (nothing else moves it between calls).
        self._datas = [model.createData() for model in self._models]
        full = np.array([agent.model._minverse_full for agent in self.agents])
        self._symmetrise: npt.NDArray[np.int64] | None = (
            None if np.all(full) else np.flatnonzero(~full)
        )
        manipulators = [law for law, _ in laws if law is not None]  # all, accepted above
        self.K_v = np.array([law.K_v for law in manipulators])  # [N, n, n]
        # Frames each member needs (z's, then the task potentials'), in slots.
        frames: list[list[int]] = [[] for _ in range(count)]

        def slot(i: int, frame: int) -> int:
            if frame not in frames[i]:
                frames[i].append(frame)
            return frames[i].index(frame)

        team_rows = [i for i, (_, team) in enumerate(laws) if team is not None]
        self.team_rows = np.asarray(team_rows, dtype=np.int64)
        self.cooperative = bool(team_rows)
        self._all_team = len(team_rows) == count
        teams = [laws[i][1] for i in team_rows]
        self.network: NetworkArrays | None = None
        if teams:
            if index is None:
                raise ValueError("team members need the team index of every agent")
            dims = {team.variable.dim for team in teams}  # type: ignore[union-attr]
            self.dim = int(dim) if dim is not None else dims.pop()
            if any(team.variable.dim != self.dim for team in teams):  # type: ignore[union-attr]
                raise ValueError("team members need cooperative variables of one size ℓ")
            self.network = NetworkArrays(
                [team.coupling for team in teams],  # type: ignore[union-attr]
                index,
                self.dim,
            )
            self.K_d = np.array([team.K_d for team in teams])  # type: ignore[union-attr]
            self._z_slot = np.array(
                [slot(i, laws[i][1].variable.frame_id) for i in team_rows],  # type: ignore[union-attr]
                dtype=np.int64,
            )
            self._z_components = np.array(
                [team.variable.components for team in teams],  # type: ignore[union-attr]
                dtype=np.int64,
            )
            common = {tuple(c) for c in self._z_components.tolist()}
            self._z_common: list[int] | None = list(common.pop()) if len(common) == 1 else None
            self._z_first_slot = self._all_team and bool(np.all(self._z_slot == 0))
        else:
            self.dim = int(dim) if dim is not None else 0
        # V_s: joint-space quadratic terms [N, Q, n, n] and task-space terms [N, T].
        quadratic: list[list[tuple[Array, Array]]] = [[] for _ in range(count)]
        task: list[list[tuple[int, Array, Array]]] = [[] for _ in range(count)]
        for i, law in enumerate(manipulators):
            for term in _flatten(law.potential) or []:
                if isinstance(term, QuadraticPotential):
                    weight = np.zeros((n, n))
                    target = np.zeros(n)
                    weight[np.ix_(term.indices, term.indices)] = term.weight
                    target[term.indices] = term.target
                    quadratic[i].append((weight, target))
                elif isinstance(term, FramePositionPotential):
                    task[i].append((slot(i, term.frame_id), term.weight, term.target))
        width = max((len(t) for t in quadratic), default=0)
        self._quadratic_K = np.zeros((count, width, n, n))
        self._quadratic_target = np.zeros((count, width, n))
        for i, quadratic_terms in enumerate(quadratic):
            for j, (weight, target) in enumerate(quadratic_terms):
                self._quadratic_K[i, j] = weight
                self._quadratic_target[i, j] = target
        width = max((len(t) for t in task), default=0)
        # Padding: slot 0 with K = 0 (an exact zero: the kinematics are finite).
        self._task_slot = np.zeros((count, width), dtype=np.int64)
        self._task_K = np.zeros((count, width, 3, 3))
        self._task_target = np.zeros((count, width, 3))
        for i, task_terms in enumerate(task):
            for j, (frame_slot, weight, target) in enumerate(task_terms):
                self._task_slot[i, j] = frame_slot
                self._task_K[i, j] = weight
                self._task_target[i, j] = target
        # Kinematics: one slot per frame rank (a member's first frame, second, ...).
        self._slots: list[_FrameSlot] = []
        for s in range(max((len(f) for f in frames), default=0)):
            rows = np.array([i for i in range(count) if len(frames[i]) > s], dtype=np.int64)
            datas = [self._datas[i] for i in rows]
            self._slots.append(
                _FrameSlot(
                    rows=rows,
                    full=rows.size == count,
                    models=[self._models[i] for i in rows],
                    datas=datas,
                    frames=[frames[i][s] for i in rows],
                    translations=[
                        data.oMf[frames[i][s]].translation
                        for data, i in zip(datas, rows, strict=True)
                    ],
                )
            )
        self._rows = np.arange(count)
        self._live_views = self._check_views()

    def _check_views(self) -> bool:
        """Whether the views of ``data.oMf[f].translation`` follow Pinocchio's updates.

        They do for Pinocchio's bindings (eigenpy references into Data); a
        binding that returned copies would make them stale, so it is checked
        once, and the positions are then read afresh instead.
        """
        if not self._slots:
            return True
        slot = self._slots[0]
        model, data, frame = slot.models[0], slot.datas[0], slot.frames[0]
        view = slot.translations[0]
        live = True
        for q in (pin.neutral(model), pin.neutral(model) + 0.3):
            pin.computeFrameJacobian(model, data, q, frame, _WORLD_ALIGNED)
            live = live and np.array_equal(view, data.oMf[frame].translation)
        return live

    # -- Pinocchio, once per member and state -----------------------------------

    def _gravity(self, state: ArmState) -> Array:
        """g(q) [N, n] (computed on first use)."""
        if state.gravity is None:
            state.gravity = np.array(
                list(map(pin.computeGeneralizedGravity, self._models, self._datas, state.q))
            )
        return state.gravity

    def _coriolis(self, state: ArmState) -> Array:
        """C(q, q̇)ᵀ q̇ [N, n] (computed on first use)."""
        if state.coriolis is None:
            C = np.array(
                list(map(pin.computeCoriolisMatrix, self._models, self._datas, state.q, state.qdot))
            )
            state.coriolis = np.einsum("na,nab->nb", state.qdot, C)
        return state.coriolis

    def _kinematics(self, state: ArmState) -> tuple[Array, Array]:
        """World positions [S, N, 3] and Jacobians [S, N, 3, n] of the frame slots."""
        if state.frame_x is None or state.frame_J is None:
            count = len(self)
            frame_x = np.zeros((len(self._slots), count, 3))
            frame_J = np.zeros((len(self._slots), count, 3, self.n))
            for s, slot in enumerate(self._slots):
                q = state.q if slot.full else state.q[slot.rows]
                # One call per member and frame: forward kinematics, the frame's
                # placement (read through the persistent views) and its Jacobian.
                J = np.array(
                    list(
                        map(
                            pin.computeFrameJacobian,
                            slot.models,
                            slot.datas,
                            q,
                            slot.frames,
                            repeat(_WORLD_ALIGNED),
                        )
                    )
                )[:, :3]
                if self._live_views:
                    x = np.array(slot.translations)
                else:
                    x = np.array(
                        [d.oMf[f].translation for d, f in zip(slot.datas, slot.frames, strict=True)]
                    )
                if slot.full:
                    frame_x[s] = x
                    frame_J[s] = J
                else:
                    frame_x[s, slot.rows] = x
                    frame_J[s, slot.rows] = J
            state.frame_x, state.frame_J = frame_x, frame_J
        return state.frame_x, state.frame_J

    # -- plant -----------------------------------------------------------------

    def evaluate(self, x: Array) -> ArmState:
        """The members' (q, p, M⁻¹, q̇) at the team state ``x``; the rest on demand."""
        q = x[self.index_q]
        p = x[self.index_p]
        M_inv = np.array(list(map(pin.computeMinverse, self._models, self._datas, q)))
        if self._symmetrise is not None:
            # Older Pinocchio fills only the upper triangle of M⁻¹.
            part = M_inv[self._symmetrise]
            upper = np.triu(part)
            M_inv[self._symmetrise] = upper + np.swapaxes(np.triu(part, 1), 1, 2)
        qdot = np.einsum("nab,nb->na", M_inv, p)
        return ArmState(q, p, M_inv, qdot)

    def positions(self, state: ArmState) -> Array:
        """The configurations q [N, n]."""
        return state.q

    def velocities(self, state: ArmState) -> tuple[Array, Array]:
        """(q̇ [N, n], ν = q̇ [N, n])."""
        return state.qdot, state.qdot

    def reduced_momenta(self, state: ArmState) -> Array:
        """The reduced momenta p̃ = p [N, n] (S = I)."""
        return state.p

    def dynamics(self, state: ArmState, tau: Array) -> tuple[Array, Array]:
        """q̇ = M⁻¹ p, ṗ = τ - ∂H/∂q = τ - (g - Cᵀ q̇)."""
        dH_dq = self._gravity(state) - self._coriolis(state)
        return state.qdot, tau - dH_dq

    # -- law -------------------------------------------------------------------

    def _team_terms(self, state: ArmState) -> tuple[Array, Array]:
        """(z [N_c, ℓ], J_z [N_c, ℓ, n]) of the team members (Ψ = J_zᵀ)."""
        cached = state.extra.get("team")
        if cached is None:
            frame_x, frame_J = self._kinematics(state)
            rows = self.team_rows
            if self._z_first_slot:  # all in the team, z's frame first for everyone
                x, J = frame_x[0], frame_J[0]
            else:
                x = frame_x[self._z_slot, rows]  # [N_c, 3]
                J = frame_J[self._z_slot, rows]  # [N_c, 3, n]
            components = self._z_components
            if self._z_common is None:
                z = np.take_along_axis(x, components, axis=1)
                J_z = np.take_along_axis(J, components[:, :, None], axis=1)
            elif self._z_common == [0, 1, 2]:
                z, J_z = x, J
            else:
                z, J_z = x[:, self._z_common], J[:, self._z_common]
            cached = state.extra["team"] = (z, J_z)
        return cached

    def cooperative_variables(self, state: ArmState) -> Array | None:
        """The members' z [N, ℓ] (NaN rows outside the team); None without team members."""
        if not self.cooperative:
            return None
        z, _ = self._team_terms(state)
        if self._all_team:
            return z.copy()
        out = np.full((len(self), self.dim), np.nan)
        out[self.team_rows] = z
        return out

    def _potential(self, state: ArmState, gradient: bool) -> Array:
        """∂V_s/∂q [N, n] (``gradient``) or V_s [N]: quadratic terms, then task-space terms."""
        count = len(self)
        total = np.zeros((count, self.n)) if gradient else np.zeros(count)
        if self._quadratic_K.shape[1]:
            e = state.q[:, None, :] - self._quadratic_target  # [N, Q, n]
            Ke = np.einsum("nsab,nsb->nsa", self._quadratic_K, e)
            if gradient:
                total = total + Ke.sum(axis=1)
            else:
                total = total + 0.5 * np.einsum("nsa,nsa->n", e, Ke)
        if self._task_K.shape[1]:
            frame_x, frame_J = self._kinematics(state)
            rows = self._rows[:, None]
            e = frame_x[self._task_slot, rows] - self._task_target  # [N, T, 3]
            Ke = np.einsum("ntab,ntb->nta", self._task_K, e)
            if gradient:
                J = frame_J[self._task_slot, rows]  # [N, T, 3, n]
                total = total + np.einsum("ntai,nta->ni", J, Ke)
            else:
                total = total + 0.5 * np.einsum("nta,nta->n", e, Ke)
        return total

    def inputs(self, state: ArmState, modes: Any, z: Array | None, t: float) -> Array:
        """τ = g - ∂V_s/∂q - K_v q̇, plus Ψ (u - K_d Ψᵀ q̇) for team members.

        Args:
            state: from :meth:`evaluate`.
            modes: the members' modes (unused: the laws are smooth).
            z: every team agent's z [N_team, ℓ]; a team member reads its
                neighbours' rows only (required with team members).
            t: time [s] (unused).
        """
        qdot = state.qdot
        tau = (self._gravity(state) - self._potential(state, gradient=True)) - np.einsum(
            "nab,nb->na", self.K_v, qdot
        )
        if self.network is None:
            return tau
        if z is None:
            raise TypeError("team members' inputs need the team's z")
        z_own, J_z = self._team_terms(state)
        u = self.network.compute(z_own, z)
        v = qdot if self._all_team else qdot[self.team_rows]
        z_dot = np.einsum("nla,na->nl", J_z, v)
        force = np.einsum("nla,nl->na", J_z, u - np.einsum("nlk,nk->nl", self.K_d, z_dot))
        if self._all_team:
            return tau + force
        tau[self.team_rows] += force
        return tau

    # -- modes -----------------------------------------------------------------

    def initial_modes(self, t: float, state: ArmState) -> list[Any]:
        """None for every member (the manipulator law is smooth: no modes, no guards)."""
        return [None] * len(self)

    def branch_codes(self, modes: Any) -> npt.NDArray[np.int64]:
        """1 for every member: the manipulator law is smooth (its controller's branch code)."""
        return np.ones(len(self), dtype=np.int64)

    # -- logs ------------------------------------------------------------------

    def energies(self, state: ArmState, modes: Any) -> tuple[Array, Array]:
        """(H_d = ½ pᵀ q̇ + V_s, V_s) [N] (M_d = M: the kinetic part is the plant's)."""
        V_d = self._potential(state, gradient=False)
        return 0.5 * np.einsum("na,na->n", state.p, state.qdot) + V_d, V_d

    def momenta(self, state: ArmState) -> Array:
        """The momenta p [N, n] (p̃ = p: S = I)."""
        return state.p

    def residuals(self, state: ArmState) -> Array:
        """Zeros [N] (no constraints)."""
        return np.zeros(len(self))

    def matching(self, state: ArmState, modes: Any) -> Array:
        """NaN [N] (fully actuated: nothing to match)."""
        return np.full(len(self), np.nan)
