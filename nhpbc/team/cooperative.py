r"""Agents in a team: cooperative variables and the distributed law (THEORY §8).

Each agent has a cooperative variable z = h(q) ∈ R^ℓ with Ψ = (∂h/∂q)ᵀ. Its
controller is its own local IDA-PBC law plus the network input,

.. math::

    τ_i = τ_{local}(q_i, p_i)
        + (F̃ᵀF̃)^{-1} F̃ᵀ M_d M̃^{-1} Sᵀ Ψ (u_i - K_d ż_i),
    \qquad ż_i = Ψᵀ q̇_i,

with u_i = -∂V_c/∂z_i computed by the agent's :class:`LocalCoupling` from
its neighbours' z only. The network term reaches the closed loop as
-M_d M̃⁻¹ SᵀΨ(∂V_c/∂z + K_d ż), so each agent is passive from u_i to ż_i and
Σ H_d,i + V_c is a Lyapunov function of the team: its rate is
Σ (-damping_i - żᵢᵀ K_d ż_i) ≤ 0. For underactuated agents this needs
F^⊥ M_d M⁻¹ Ψ = 0, which their controllers check at load time.

Locality is structural: :meth:`CooperativeController.compute_input` takes
the agent's state and a mapping of its neighbours' z, and nothing else.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import numpy.typing as npt

from ..checks import as_matrix, check_positive_definite
from ..controllers.controller import Controller, DesiredEnergy, GoalError
from ..controllers.ida_pbc import IdaPbcController
from ..exceptions import ConfigurationError
from ..linalg import mtv, mv, solve, transpose
from ..models.model import ReducedState
from ..models.pinocchio_model import PinocchioModel
from .graph import LocalCoupling

Array = npt.NDArray[np.float64]


class CooperativeVariable(ABC):
    """z = h(q) and Ψ = (∂h/∂q)ᵀ."""

    dim: int

    @abstractmethod
    def compute(self, q: Array) -> tuple[Array, Array]:
        """(z [..., ℓ], Ψ [..., n, ℓ]) for q [..., n] (Ψ without batch axes when constant)."""


class DesignVariable(CooperativeVariable):
    """The z of an underactuated design (PVTOL, cart-pendulum), which keeps it matched.

    It delegates to the design, which is written over leading batch axes: the
    variable stacks with the law that holds the same design
    (:func:`nhpbc.batching.stack` keeps the shared reference shared).
    """

    def __init__(self, design: Any) -> None:
        """Args: design: an :class:`UnderactuatedDesign`."""
        self.design = design
        z, _ = design.cooperative_variable(design.sample(np.random.default_rng(0)))
        self.dim = z.shape[-1]

    def compute(self, q: Array) -> tuple[Array, Array]:
        """The design's z [..., ℓ] and Ψ [..., n, ℓ] for q [..., n]."""
        z, Psi = self.design.cooperative_variable(q)
        return z, Psi


class CoordinateVariable(CooperativeVariable):
    """z = q[indices] (a point mass: z = q)."""

    def __init__(self, n: int, indices: Sequence[int]) -> None:
        """Args: n: size of q; indices: the coordinates that form z."""
        self.indices = list(indices)
        self.dim = len(self.indices)
        self._Psi = np.zeros((n, self.dim))
        for column, index in enumerate(self.indices):
            self._Psi[index, column] = 1.0

    def compute(self, q: Array) -> tuple[Array, Array]:
        """q[indices] (shape [..., ℓ]) and a selection matrix (shape [n, ℓ])."""
        return q[..., self.indices], self._Psi


class FramePositionVariable(CooperativeVariable):
    """World position of a robot frame (components selectable), Ψ from its Jacobian.

    Over a batch axis the frame may be each member's own (``frame_id`` [N]);
    the components are structure (one set for the batch).
    """

    def __init__(
        self,
        model: PinocchioModel,
        frame: str,
        components: Sequence[int] = (0, 1, 2),
        field: str = "cooperative",
    ) -> None:
        """Args: model: the robot; frame: its name; components: which of x, y, z."""
        self.model = model
        self.frame_id = model.frame_id(frame, f"{field}.frame")
        if not list(components) or any(c not in (0, 1, 2) for c in components):
            raise ConfigurationError(f"{field}.components", "use indices among 0, 1, 2 (x, y, z)")
        # An index array: structure for nhpbc.batching (members must agree).
        self.components = np.array(components, dtype=np.int64)
        self.dim = len(self.components)
        self._all = self.components.tolist() == [0, 1, 2]

    def compute(self, q: Array) -> tuple[Array, Array]:
        """The selected components of x(q) (shape [..., ℓ]) and Ψ (shape [..., n, ℓ])."""
        x, J = self.model.frame_position_jacobian(q, self.frame_id)
        if self._all:
            return x, transpose(J)
        return x[..., self.components], transpose(J[..., self.components, :])


class CooperativeController(Controller):
    """A local IDA-PBC law plus the distributed input (module docstring)."""

    cooperative = True

    def __init__(
        self,
        law: IdaPbcController,
        variable: CooperativeVariable,
        coupling: LocalCoupling,
        K_d: npt.ArrayLike = 0.0,
        field: str = "controller",
    ) -> None:
        """Build the team law of one agent.

        Args:
            law: the agent's own law (its V_d must not contain the network potential).
            variable: the agent's z and Ψ.
            coupling: the agent's local view of the graph.
            K_d: damping on ż [ℓ, ℓ] ⪰ 0.
            field: prefix of error messages.
        """
        self.law = law
        self.model = law.model
        self.variable = variable
        self.coupling = coupling
        self.K_d = check_positive_definite(
            as_matrix(K_d, variable.dim, f"{field}.K_d"), f"{field}.K_d", semidefinite=True
        )
        self.guard_names = law.guard_names

    @property
    def neighbours(self) -> tuple[str, ...]:
        """Names of the agents whose z this agent reads."""
        return self.coupling.neighbour_names

    def compute_cooperative_variable(self, q: Array) -> Array:
        """z_i = h_i(q_i): what the agent tells its neighbours."""
        return self.variable.compute(q)[0]

    def compute_network_input(self, state: ReducedState, neighbour_z: Mapping[str, Array]) -> Array:
        """u_i [ℓ] from the neighbours' z (one agent)."""
        z, _ = self.variable.compute(state.q)
        return self.coupling.compute_input(z, neighbour_z)

    def compute_team_input(
        self, state: ReducedState, mode: Any, u: Array, pull: Array | None = None
    ) -> Array:
        """τ [..., m]: the local law plus the network term for the network input u [..., ℓ].

        ``pull`` [..., ℓ] is Σ_j W_ij b_j from wheeled neighbours under the
        one-hop law (docs/theory.md §9.6): -∂(Σ_k V_dr,k)/∂z_i, added to u.
        """
        if pull is not None:
            u = u + pull
        _, Psi = self.variable.compute(state.q)
        z_dot = mtv(Psi, state.qdot)
        M_d = self.law.desired_kinetic(state).M_d
        force = self.law._shaped(state, M_d, mtv(state.S, mv(Psi, u - mv(self.K_d, z_dot))))
        F_t = state.F_t
        network = solve(transpose(F_t) @ F_t, mtv(F_t, force))
        return self.law.compute_input(state, mode) + network

    def compute_team_energy(self, state: ReducedState, mode: Any, u: Array) -> DesiredEnergy:
        """The local H_d (V_c is counted once, for the team)."""
        return self.law.compute_energy(state, mode)

    def compute_team_guards(self, t: float, state: ReducedState, mode: Any, u: Array) -> Array:
        """The local law's guards (they do not depend on the network)."""
        return self.law.compute_guards(t, state, mode)

    def compute_input(
        self,
        state: ReducedState,
        mode: Any = None,
        neighbour_z: Mapping[str, Array] | None = None,
        neighbour_steering: Mapping[str, Array] | None = None,
    ) -> Array:
        """τ_i from the agent's own state and its neighbours' z (and steering vectors b_j)."""
        if neighbour_z is None:
            raise TypeError("a team agent's input needs its neighbours' z")
        pull = (
            None if neighbour_steering is None else self.coupling.compute_pull(neighbour_steering)
        )
        return self.compute_team_input(
            state, mode, self.compute_network_input(state, neighbour_z), pull
        )

    def attach_repulsion(
        self, repulsion: Any, gyroscopic: float = 0.0, reference: float = 1.0
    ) -> None:
        """The local law reacts to the sensed repulsion (it enters its V_d)."""
        self.law.attach_repulsion(repulsion, gyroscopic, reference)

    def compute_energy(self, state: ReducedState, mode: Any = None) -> DesiredEnergy:
        """The local H_d (V_c is counted once, for the team)."""
        return self.law.compute_energy(state, mode)

    def compute_matching_residuals(self, state: ReducedState, mode: Any = None) -> Any:
        """The local law's matching residuals (the network term is matched by F^⊥ M_d M⁻¹ Ψ = 0)."""
        return self.law.compute_matching_residuals(state, mode)

    def initial_mode(self, t: float, state: ReducedState) -> Any:
        """The local law's mode."""
        return self.law.initial_mode(t, state)

    def compute_guards(
        self,
        t: float,
        state: ReducedState,
        mode: Any,
        neighbour_z: Mapping[str, Array] | None = None,
    ) -> Array:
        """The local law's guards (they do not depend on the network)."""
        return self.law.compute_guards(t, state, mode)

    def transition(self, t: float, state: ReducedState, mode: Any, guard: int) -> Any:
        """The local law's transitions."""
        return self.law.transition(t, state, mode, guard)

    def branch_code(self, mode: Any) -> int:
        """The local law's branch code."""
        return self.law.branch_code(mode)

    def compute_goal_error(self, q: Array) -> GoalError | None:
        """The local law's goal error (None for members without a goal of their own)."""
        return self.law.compute_goal_error(q)

    def compute_task_point(self, q: Array) -> Array | None:
        """The local law's task point, the frame of z (x, y, z), else z padded to 3-D [..., 3]."""
        point = self.law.compute_task_point(q)
        if point is not None:
            return point
        if isinstance(self.variable, FramePositionVariable):
            return self.variable.model.frame_position(q, self.variable.frame_id)
        z = self.compute_cooperative_variable(q)
        padding = np.zeros(z.shape[:-1] + (max(0, 3 - z.shape[-1]),))
        return np.concatenate([z, padding], axis=-1)[..., :3]

    def describe(self) -> str:
        """Short description."""
        return f"team[{', '.join(self.neighbours)}] + {self.law.describe()}"
