r"""Fully actuated holonomic robots from URDF, with Pinocchio (THEORY §8).

The robot is a ``ConstrainedModel`` without constraints (k = 0, S = I,
p̃ = p = M(q) q̇) and with F = I (one torque per joint). Pinocchio gives
M(q) (CRBA), the gravity torque g(q), the potential energy and the Coriolis
matrix C(q, q̇). The gradient of the Hamiltonian at fixed momenta needs
∂T/∂q at fixed velocity, which equals Cᵀ q̇ for any factorisation with
Ṁ = C + Cᵀ (Pinocchio's): ∂H/∂q = g(q) - C(q, q̇)ᵀ q̇.

Over a batch axis (docs/theory.md §11, :mod:`nhpbc.batching`): Pinocchio
evaluates one configuration at a time, so N arms stacked into one model
keep their N Pinocchio models (each member's own, with its base placement
and armature) and ``pin.Data``, and every method calls Pinocchio once per
member behind the array interface: ``q`` [N, n] in, [N, ...] out. The model
of one agent takes ``q`` [..., n] as well (its rows in turn, with its one
Data), as the logs of a continuous run do. Per member and state,
:meth:`~PinocchioModel.reduce` makes three Pinocchio calls (M, g and C) and
the kinematics one per frame (its placement and Jacobian together); M⁻¹ p̃
is one stacked solve for a batch, and Pinocchio's M⁻¹ for a single
configuration (cheaper than a dense solve of one small system).
"""

from __future__ import annotations

import copy
from collections.abc import Callable, Sequence
from itertools import repeat
from typing import Any

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from ..checks import as_vector
from ..exceptions import ConfigurationError, NotFound
from ..linalg import mtv, solve
from ..robots.loading import RobotDescription
from .model import Array, ConstrainedModel, ReducedState

_WORLD_ALIGNED = pin.LOCAL_WORLD_ALIGNED

#: Frames whose kinematics a model keeps (the last state of each, see
#: :meth:`PinocchioModel.frame_position_jacobian`); a law uses one or two.
_KINEMATICS_KEPT = 8


class PinocchioModel(ConstrainedModel):
    """A fixed-base, fully actuated robot whose joints each have one coordinate.

    Attributes:
        robot: the loaded description (model and geometry); of the first
            member for a batch.
        pin_model: Pinocchio's model (of the first member for a batch: the
            per-agent queries :meth:`frame_id`, :meth:`neutral` and
            :meth:`check_configuration` answer for it).
        batch_size: N for a batch of N members (:meth:`__batch__`); None for one agent.
    """

    k = 0

    def __init__(
        self, robot: RobotDescription, armature: float | Sequence[float] | None = None
    ) -> None:
        """Wrap a loaded robot.

        Args:
            robot: from :func:`nhpbc.robots.load_robot`.
            armature: reflected rotor inertia per joint [kg m²] added to M's
                diagonal (Pinocchio's ``model.armature``); a scalar applies to
                every joint. URDF has no armature tag, so it is given here.
        """
        model = robot.model
        if model.nq != model.nv:
            bad = [
                str(model.names[j])
                for j in range(1, model.njoints)
                if model.joints[j].nq != model.joints[j].nv
            ]
            raise ConfigurationError(
                "",
                f"joints with cos/sin coordinates (continuous) are not supported: {', '.join(bad)}",
                "make them revolute joints with position limits in the URDF",
            )
        self.robot = robot
        self.pin_model = model
        self.data = model.createData()
        self.n = model.nv
        self.m = model.nv
        self.coordinate_names = tuple(robot.joint_names)
        self.input_names = tuple(f"tau_{name}" for name in robot.joint_names)
        if armature is not None:
            values = np.atleast_1d(np.asarray(armature, dtype=float))
            if values.size == 1:
                values = np.full(self.n, float(values[0]))
            if values.shape != (self.n,):
                raise ConfigurationError(
                    "armature",
                    f"needs one value or one per joint ({self.n}), got {values.size}",
                    f"joints: {', '.join(robot.joint_names)}",
                )
            if np.any(values < 0):
                raise ConfigurationError("armature", "must be ≥ 0")
            model.armature = np.array(values)
        self.batch_size: int | None = None
        self._pin_models = [model]
        self._pin_datas = [self.data]
        self._kinematics: dict[Any, tuple[Any, Array, Array]] = {}
        self._views: dict[Any, tuple[list[int], list[Array] | None]] = {}
        self._live_views = _views_are_live(self.data)
        self._identity = np.eye(self.n)
        self._zeros_basis_jacobian = np.zeros((self.n, self.n, self.n))
        self._zero_Y = np.zeros((self.n, self.n))
        self._zero_Y.setflags(write=False)
        # Recent Pinocchio fills both triangles of M in CRBA; older versions
        # only the upper one. Check once instead of symmetrising every call.
        q_test = (
            pin.randomConfiguration(model)
            if np.all(np.isfinite(model.upperPositionLimit))
            else pin.neutral(model)
        )
        M_test = pin.crba(model, self.data, q_test).copy()
        self._crba_full = bool(np.allclose(M_test, M_test.T))
        M_inv = pin.computeMinverse(model, self.data, q_test)
        self._minverse_full = bool(np.allclose(M_inv, M_inv.T))

    # -- a batch of arms (nhpbc.batching) ----------------------------------------

    @classmethod
    def __batch__(cls, members: Sequence[PinocchioModel]) -> PinocchioModel:
        """One model of N members: their Pinocchio models and ``pin.Data``.

        Every call passes its configuration and copies its results before
        the next call on the same Data, so a batch shares the members' own
        Data (the stacked model and the stacked law's model then work in the
        same, warm memory); a member listed twice gets a second Data.
        """
        if any(member.batch_size is not None for member in members):
            raise ValueError("a batch of Pinocchio models cannot be batched again")
        batched = copy.copy(members[0])
        batched.batch_size = len(members)
        batched._batch_q_shape = (len(members), batched.n)
        batched._pin_models = [member.pin_model for member in members]
        seen: set[int] = set()
        batched._pin_datas = []
        for member in members:
            fresh = id(member) in seen
            seen.add(id(member))
            batched._pin_datas.append(member.pin_model.createData() if fresh else member.data)
        batched._kinematics = {}
        batched._views = {}
        return batched

    def __batch_signature__(self) -> tuple[Any, ...]:
        """What members must share: the number of joints (and Pinocchio's conventions).

        Every member is evaluated with its own Pinocchio model and frame
        indices, so arms of one size batch together whatever their URDF.
        """
        return (self.n, self._crba_full, self._minverse_full)

    def _map(self, function: Callable[..., Any], q: Array, *rows: Array) -> Array:
        """``function(model, data, q, *rows)`` for each member, or each row of ``q``.

        Args:
            function: a Pinocchio call for one configuration.
            q: configuration [n] or [..., n] (a batch: [N, n], or [n] for every member).
            rows: more arguments with the batch axes of ``q`` in front (ν [..., n]).

        Returns:
            The results stacked [..., *result shape] (copies: nothing refers to a Data).
        """
        if self.batch_size is not None:
            if q.shape != self._batch_q_shape:
                q, *rows = self._broadcast_to_members(q, *rows)
            # One Data per member: np.array copies the N results after the N calls.
            return np.array(list(map(function, self._pin_models, self._pin_datas, q, *rows)))
        if q.ndim == 1:
            return np.array(function(self.pin_model, self.data, q, *rows))
        batch = q.shape[:-1]
        count = int(np.prod(batch))
        args = zip(
            q.reshape(count, self.n),
            *[np.reshape(r, (count,) + r.shape[q.ndim - 1 :]) for r in rows],
            strict=True,
        )
        model, data = self.pin_model, self.data
        q_0, *rows_0 = next(args)
        first = np.asarray(function(model, data, q_0, *rows_0))
        out = np.empty((count,) + first.shape, dtype=first.dtype)
        out[0] = first
        # One Data for every row: each result is copied into out at once.
        for i, (q_i, *rows_i) in enumerate(args, start=1):
            out[i] = function(model, data, q_i, *rows_i)
        return out.reshape(batch + first.shape)

    def _broadcast_to_members(self, q: Array, *rows: Array) -> list[Array]:
        """A configuration [n] (and its rows) for every member of a batch, or an error."""
        if q.ndim != 1:
            raise ValueError(f"a batch of {self.batch_size} arms takes q [N, n], got {q.shape}")
        size = (self.batch_size,)
        return [np.broadcast_to(a, size + np.shape(a)[-1:]) for a in (q, *rows)]

    # -- declared pieces -----------------------------------------------------

    def mass_matrix(self, q: npt.NDArray) -> npt.NDArray:
        """M(q) [..., n, n] from CRBA (symmetrised; armature included)."""
        return self._mass_matrix(np.asarray(q, dtype=float))

    def _mass_matrix(self, q: Array) -> Array:
        M = self._map(pin.crba, q)
        if self._crba_full:
            return M
        return np.triu(M) + np.swapaxes(np.triu(M, 1), -1, -2)

    def mass_matrix_jacobian(self, q: Array) -> Array:
        """∂M/∂q [..., n, n, n] from Pinocchio's RNEA derivatives.

        With v = 0, rnea(q, 0, e_j) = M(q) e_j + g(q), so ∂(M e_j)/∂q is the
        difference of the q-derivatives of RNEA at a = e_j and at a = 0.
        """
        return self._map(_mass_matrix_jacobian, np.asarray(q, dtype=float))

    def _inverse_mass(self, q: Array) -> Array:
        """M⁻¹ [n, n] of one configuration, from Pinocchio."""
        M_inv = pin.computeMinverse(self.pin_model, self.data, q)
        if self._minverse_full:
            return M_inv
        return np.triu(M_inv) + np.triu(M_inv, 1).T

    def potential(self, q: Array) -> Array:
        """Gravitational potential energy, one per member [J] (a float for one configuration)."""
        V = self._map(pin.computePotentialEnergy, np.asarray(q, dtype=float))
        return float(V) if V.ndim == 0 else V

    def potential_gradient(self, q: Array) -> Array:
        """Gravity torque g(q) = ∂V/∂q [..., n]."""
        return self._map(pin.computeGeneralizedGravity, np.asarray(q, dtype=float))

    def input_matrix(self, q: Array) -> Array:
        """F = I: every joint is actuated."""
        return self._identity

    def velocity_basis(self, q: npt.NDArray) -> npt.NDArray:
        """S = I: no constraints."""
        return self._identity

    def velocity_basis_jacobian(self, q: Array) -> Array:
        """∂S/∂q = 0."""
        return self._zeros_basis_jacobian

    def constraint_matrix(self, q: npt.NDArray) -> npt.NDArray:
        """No constraints: A is n × 0."""
        return np.zeros((self.n, 0))

    def constraint_residual(self, q: Array, qdot: Array) -> Array:
        """A^T q̇ [..., 0]: nothing to violate."""
        return np.zeros(np.shape(qdot)[:-1] + (0,))

    # -- the reduced model, specialised (S = I, Y = 0) -----------------------

    def reduce(self, q: Array, p_t: Array) -> ReducedState:
        """All terms at (q, p) [..., n] with Pinocchio; see the module docstring."""
        q = np.asarray(q, dtype=float)
        if self.batch_size is not None and q.shape == self._batch_q_shape:
            return self._reduce_members(q, p_t)
        M = self._mass_matrix(q)
        if q.ndim == 1 and self.batch_size is None:
            # Pinocchio's M⁻¹ (from the articulated-body recursion) is cheaper
            # than a dense solve; checked once at construction to be symmetric.
            nu = self._inverse_mass(q) @ p_t
        else:
            nu = solve(M, p_t)  # one stacked solve: cheaper than N calls for M⁻¹
        C = self._map(pin.computeCoriolisMatrix, q, nu)
        g = self._map(pin.computeGeneralizedGravity, q)
        identity = self._identity
        return ReducedState(
            q, p_t, identity, M, M, identity, nu, nu, p_t, self._zero_Y, g - mtv(C, nu), g
        )

    def _reduce_members(self, q: Array, p_t: Array) -> ReducedState:
        """:meth:`reduce` of a batch at q [N, n], written out: the simulator's inner loop.

        The same three calls per member and one stacked solve, without the
        layers that handle other shapes (they cost 5-10 % of a step of ten arms).
        """
        models, datas = self._pin_models, self._pin_datas
        M = np.array(list(map(pin.crba, models, datas, q)))
        if not self._crba_full:
            M = np.triu(M) + np.swapaxes(np.triu(M, 1), -1, -2)
        nu = np.linalg.solve(M, p_t[..., None])[..., 0]
        C = np.array(list(map(pin.computeCoriolisMatrix, models, datas, q, nu)))
        g = np.array(list(map(pin.computeGeneralizedGravity, models, datas, q)))
        dH_dq = g - np.matmul(nu[:, None, :], C)[:, 0]  # g - Cᵀ ν
        identity = self._identity
        return ReducedState(q, p_t, identity, M, M, identity, nu, nu, p_t, self._zero_Y, dH_dq, g)

    def dynamics(self, state: ReducedState, tau: Array) -> tuple[Array, Array]:
        """(q̇, ṗ) = (ν, τ - ∂H/∂q): paper eq. ham_imp_constr_eom with S = F = I and Y = 0."""
        return state.qdot, tau - state.dH_dq

    # -- kinematics ------------------------------------------------------------

    def frame_id(self, frame: str, field: str = "frame") -> int:
        """Index of a frame, with the list of frames when it does not exist."""
        if not self.pin_model.existFrame(frame):
            raise NotFound(field, "frame", frame, self.robot.frame_names)
        return int(self.pin_model.getFrameId(frame))

    def frame_position(self, q: Array, frame_id: int | npt.NDArray[np.int64]) -> Array:
        """World position of a frame [..., 3] (a batch: ``frame_id`` may be one per member).

        Read-only when it comes from the kept kinematics (see
        :meth:`frame_position_jacobian`).
        """
        q = np.asarray(q, dtype=float)
        kept = self._kinematics.get(_frame_key(frame_id))
        if kept is not None and kept[0] == _state_key(q):
            return kept[1]
        return self._placements(q, frame_id, jacobian=False)[0]

    def frame_position_jacobian(
        self, q: Array, frame_id: int | npt.NDArray[np.int64]
    ) -> tuple[Array, Array]:
        """World position [..., 3] and its Jacobian ∂x/∂q [..., 3, n] of a frame.

        A law asks for the same frame at the same state more than once (a
        team member's z, then its network term): the model keeps the last
        state of each frame, keyed by the bytes of ``q``, and hands out the
        same read-only arrays.
        """
        q = np.asarray(q, dtype=float)
        frame, state = _frame_key(frame_id), _state_key(q)
        kept = self._kinematics.get(frame)
        if kept is None or kept[0] != state:
            x, J = self._placements(q, frame_id, jacobian=True)
            assert J is not None
            x.flags.writeable = False
            J.flags.writeable = False
            if len(self._kinematics) >= _KINEMATICS_KEPT:
                self._kinematics.clear()
            kept = self._kinematics[frame] = (state, x, J)
        return kept[1], kept[2]

    def _placements(self, q: Array, frame_id: Any, jacobian: bool) -> tuple[Array, Array | None]:
        """A frame's world position [..., 3] and, with ``jacobian``, its ∂x/∂q [..., 3, n].

        One Pinocchio call per member or row (computeFrameJacobian also runs
        the forward kinematics and places the frame); the position is read
        from the member's Data through a view of ``oMf[frame].translation``,
        which Pinocchio updates in place, rather than through a new SE3.
        """
        if self.batch_size is not None:
            if q.shape != self._batch_q_shape:
                (q,) = self._broadcast_to_members(q)
            frames, views = self._frames(frame_id)
            models, datas = self._pin_models, self._pin_datas
            J = None
            if jacobian:
                calls = map(
                    pin.computeFrameJacobian, models, datas, q, frames, repeat(_WORLD_ALIGNED)
                )
                J = np.array(list(calls))[:, :3]
            else:
                list(map(pin.framesForwardKinematics, models, datas, q))
            return np.array(views if views is not None else self._translations(frames)), J
        frame = int(frame_id)
        model, data = self.pin_model, self.data
        _, views = self._frames(frame)

        def position() -> Array:
            return views[0] if views is not None else self._translations([frame])[0]

        if q.ndim == 1:
            J = None
            if jacobian:
                J = pin.computeFrameJacobian(model, data, q, frame, _WORLD_ALIGNED)[:3]
            else:
                pin.framesForwardKinematics(model, data, q)
            return np.array(position()), J
        batch = q.shape[:-1]
        rows = q.reshape(-1, self.n)
        x = np.empty((rows.shape[0], 3))
        J_rows = np.empty((rows.shape[0], 3, self.n)) if jacobian else None
        for i, q_i in enumerate(rows):
            if J_rows is not None:
                J_rows[i] = pin.computeFrameJacobian(model, data, q_i, frame, _WORLD_ALIGNED)[:3]
            else:
                pin.framesForwardKinematics(model, data, q_i)
            x[i] = position()
        if J_rows is None:
            return x.reshape(batch + (3,)), None
        return x.reshape(batch + (3,)), J_rows.reshape(batch + (3, self.n))

    def _frames(self, frame_id: Any) -> tuple[list[int], list[Array] | None]:
        """The members' frame indices, and views of their ``oMf[frame].translation``.

        Pinocchio's bindings hand out views into Data, which Pinocchio
        updates in place (checked once per model, :func:`_views_are_live`);
        reading them costs far less than a new SE3 per call. With a binding
        that copied, kept views would go stale: None, read afresh instead.
        """
        key = _frame_key(frame_id)
        kept = self._views.get(key)
        if kept is None:
            frames = [int(f) for f in np.broadcast_to(frame_id, (len(self._pin_datas),))]
            views = self._translations(frames) if self._live_views else None
            kept = self._views[key] = (frames, views)
        return kept

    def _translations(self, frames: list[int]) -> list[Array]:
        """Each member's ``data.oMf[frame].translation``, read now."""
        return [
            data.oMf[frame].translation for data, frame in zip(self._pin_datas, frames, strict=True)
        ]

    def neutral(self) -> Array:
        """Pinocchio's neutral configuration."""
        return pin.neutral(self.pin_model)

    def check_configuration(self, q: npt.ArrayLike, field: str) -> Array:
        """Q as a vector of the right length, inside the joint limits."""
        q = as_vector(q, self.n, field)
        lower = self.pin_model.lowerPositionLimit
        upper = self.pin_model.upperPositionLimit
        outside = np.flatnonzero((q < lower - 1e-9) | (q > upper + 1e-9))
        if outside.size:
            i = int(outside[0])
            raise ConfigurationError(
                field,
                f"{self.coordinate_names[i]} = {q[i]:.4g} is outside its limits "
                f"[{lower[i]:.4g}, {upper[i]:.4g}]",
            )
        return q

    def describe(self) -> str:
        """Short description."""
        return f"urdf({self.robot.name}, {self.n} joints, source {self.robot.source})"


def _frame_key(frame_id: Any) -> Any:
    if isinstance(frame_id, (int, np.integer)):
        return int(frame_id)
    return np.asarray(frame_id).tobytes()


def _state_key(q: Array) -> tuple[tuple[int, ...], bytes]:
    return q.shape, q.tobytes()


def _views_are_live(data: pin.Data) -> bool:
    """Whether two reads of ``data.oMf[0].translation`` are views of the same memory."""
    return bool(np.shares_memory(data.oMf[0].translation, data.oMf[0].translation))


def _mass_matrix_jacobian(model: pin.Model, data: pin.Data, q: Array) -> Array:
    """∂M/∂q [n, n, n] at one configuration (see PinocchioModel.mass_matrix_jacobian)."""
    n = model.nv
    zero = np.zeros(n)
    identity = np.eye(n)
    base = pin.computeRNEADerivatives(model, data, q, zero, zero)[0].copy()
    dM = np.empty((n, n, n))
    for j in range(n):
        dtau_dq = pin.computeRNEADerivatives(model, data, q, zero, identity[j])[0]
        dM[:, j, :] = dtau_dq - base
    return dM
