r"""IDA-PBC for fully actuated manipulators from URDF (THEORY §8).

With M_d = M (the default, no kinetic shaping) and J = 0, paper eq.
feedback_law reduces to

.. math::

    \tau = g(q) - \partial V_s/\partial q - K_v \dot q,

gravity compensation from Pinocchio, a shaped potential V_s and damping.
V_s is joint-space, ``½ (q - q*)ᵀ K_p (q - q*)``, or task-space on a frame's
world position, ``½ ‖x(q) - x*‖²_{K_p}`` through the frame Jacobian, plus an
optional joint-space posture term that fixes the null space of redundant
arms. Then H_d = ½ q̇ᵀ M q̇ + V_s and dH_d/dt = -q̇ᵀ K_v q̇ ≤ 0.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from ..checks import as_matrix, as_vector, check_positive_definite
from ..exceptions import ConfigurationError
from ..linalg import mv
from ..models.model import ReducedState
from ..models.pinocchio_model import PinocchioModel
from ..potentials.frame_position_potential import FramePositionPotential
from ..potentials.potential import Potential, SumPotential, ZeroPotential
from ..potentials.quadratic_potential import QuadraticPotential
from .controller import Array, GoalError
from .ida_pbc import DesiredInertiaFunction, IdaPbcController


class ManipulatorController(IdaPbcController):
    """Joint- or task-space IDA-PBC of a :class:`PinocchioModel`, over a batch axis.

    Stacked by :mod:`nhpbc.batching` like every law: gains, targets and frame
    indices carry the members' values [N, ...] (or are shared), and the
    model is the members' batched :class:`PinocchioModel`.
    """

    def __init__(
        self,
        model: PinocchioModel,
        K_p: npt.ArrayLike,
        damping: npt.ArrayLike,
        goal_q: npt.ArrayLike | None = None,
        goal_position: npt.ArrayLike | None = None,
        frame: str | None = None,
        posture: npt.ArrayLike | None = None,
        posture_weight: npt.ArrayLike | None = None,
        desired_inertia: npt.ArrayLike | str | DesiredInertiaFunction = "plant",
        field: str = "controller",
    ) -> None:
        """Build the law.

        Args:
            model: the robot.
            K_p: stiffness of V_s: [n, n] for a joint goal, [3, 3] for a
                position goal (scalar = multiple of I).
            damping: K_v [n, n] on the joint velocities.
            goal_q: joint-space goal q* [n] (exclusive with ``goal_position``).
            goal_position: world position x* [3] of ``frame``.
            frame: the frame of a position goal, also used to report the
                end-effector error of a joint goal.
            posture: q of the posture term (default: none).
            posture_weight: weight [n, n] of the posture term.
            desired_inertia: M_d; ``"plant"`` (default) for M_d = M.
            field: prefix of error messages.
        """
        n = model.n
        if goal_q is not None and goal_position is not None:
            raise ConfigurationError(
                f"{field}.goal", "give at most one of goal.q and goal.position"
            )
        self.frame_id: int | None = None
        if frame is not None:
            self.frame_id = model.frame_id(frame, f"{field}.goal.frame")
        self.goal_q: Array | None = None
        self.goal_position: Array | None = None
        terms: list[Potential] = []
        if goal_q is not None:
            self.goal_q = model.check_configuration(goal_q, f"{field}.goal.q")
            K = check_positive_definite(as_matrix(K_p, n, f"{field}.K_p"), f"{field}.K_p")
            terms.append(QuadraticPotential(K, self.goal_q, range(n), n))
            self._goal_point = (
                model.frame_position(self.goal_q, self.frame_id)
                if self.frame_id is not None
                else None
            )
        elif goal_position is not None:
            if self.frame_id is None:
                raise ConfigurationError(
                    f"{field}.goal.frame", "a position goal needs the frame it applies to"
                )
            self.goal_position = as_vector(goal_position, 3, f"{field}.goal.position")
            K = check_positive_definite(as_matrix(K_p, 3, f"{field}.K_p"), f"{field}.K_p")
            terms.append(FramePositionPotential(model, self.frame_id, self.goal_position, K))
            self._goal_point = self.goal_position
        else:
            # No goal of its own: a team member moved by the network (V_s = 0
            # unless a posture term is given).
            self._goal_point = None
        if posture_weight is not None:
            if posture is None:
                raise ConfigurationError(f"{field}.posture", "a posture weight needs a posture")
            weight = check_positive_definite(
                as_matrix(posture_weight, n, f"{field}.posture_weight"),
                f"{field}.posture_weight",
                semidefinite=True,
            )
            target = as_vector(posture, n, f"{field}.posture")
            terms.append(QuadraticPotential(weight, target, range(n), n))
        self.pin_robot = model
        if not terms:
            terms.append(ZeroPotential(n))
        potential = terms[0] if len(terms) == 1 else SumPotential(terms)
        super().__init__(model, potential, desired_inertia, damping=damping)

    def compute_input(self, state: ReducedState, mode: object = None) -> Array:
        """τ [..., n] = g(q) - ∂V_s/∂q - K_v q̇ when M_d = M; the general law otherwise.

        The short form is paper eq. feedback_law with M_d = M̃ = M, S = F = I,
        Y = 0 and J = 0, where the kinetic terms cancel exactly; a test checks
        it against the general law.
        """
        if not self._plant_inertia:
            return super().compute_input(state, mode)
        assert self.K_v is not None
        return state.dV_dq - self.desired_potential_gradient(state.q, mode) - mv(self.K_v, state.nu)

    def compute_task_point(self, q: Array) -> Array | None:
        """World position of the goal frame (the end effector) [..., 3]."""
        if self.frame_id is None:
            return None
        return self.pin_robot.frame_position(q, self.frame_id)

    def compute_goal_error(self, q: Array) -> GoalError | None:
        """End-effector distance [m] and, for a joint goal, ‖q - q*‖ [rad] (one agent)."""
        if self.goal_q is None and self.goal_position is None:
            return None
        position = None
        if self._goal_point is not None and self.frame_id is not None:
            x = self.pin_robot.frame_position(q, self.frame_id)
            position = float(np.linalg.norm(x - self._goal_point))
        joint = None if self.goal_q is None else float(np.linalg.norm(q - self.goal_q))
        return GoalError(position, None, joint)

    def describe(self) -> str:
        """Short description."""
        kind = (
            "joint"
            if self.goal_q is not None
            else "task"
            if self.goal_position is not None
            else "no"
        )
        inertia = "M_d = M" if self._plant_inertia else "shaped M_d"
        return f"ida_pbc manipulator ({kind}-space goal, {inertia})"
