"""Base class of controllers.

A controller maps the reduced state of its own agent to an input ``τ``. It
may be hybrid: a discrete *mode* (a branch of the desired potential, the
current PBSC heading) selects the continuous law, and *guards* say when the
mode changes. The simulator treats every controller the same way:

- ``mode = controller.initial_mode(t0, state)``;
- between events, ``τ = controller.compute_input(state, mode)``;
- a guard is a continuous function that is negative while the mode holds;
  when guard ``i`` crosses zero upwards the simulator calls
  ``controller.transition(t, state, mode, i)`` and restarts the integrator
  (continuous mode), or checks the guards at each sample (sampled mode).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any, NamedTuple, TypeAlias

import numpy as np
import numpy.typing as npt

from ..models.model import ConstrainedModel, ReducedState

Array = npt.NDArray[np.float64]

#: The discrete state of a law over a batch: None for a smooth law, an integer
#: array [...] (the wheeled team law's branch), or a NamedTuple of arrays with
#: the batch axes in front (:class:`~nhpbc.controllers.PcdMode`,
#: :class:`~nhpbc.controllers.pbsc_controller.PbscMode`).
Mode: TypeAlias = "tuple[npt.NDArray[np.generic], ...] | npt.NDArray[np.int64] | None"


class GoalError(NamedTuple):
    """How far a configuration is from the controller's goal (None: not applicable)."""

    position: float | None  #: distance of the goal point (s or end effector) [m]
    orientation: float | None  #: |r - r*| wrapped to [-π, π), max over r [rad]
    joint: float | None  #: ‖q - q*‖ for joint-space goals [rad]


class DesiredEnergy(NamedTuple):
    """Closed-loop energy at one state."""

    H_d: float  #: desired Hamiltonian [J]
    V_d: float  #: desired potential [J]


class Controller(ABC):
    """A (possibly hybrid) state-feedback law for one agent.

    Attributes:
        model: the plant the law is designed for.
        guard_names: one name per guard (for logs); empty for a smooth law.
    """

    model: ConstrainedModel
    guard_names: tuple[str, ...] = ()

    def initial_mode(self, t: float, state: ReducedState) -> Mode:
        """Mode at the start of a run."""
        return None

    @abstractmethod
    def compute_input(self, state: ReducedState, mode: Any) -> Array:
        """τ [m] at ``state`` in ``mode``."""

    def compute_energy(self, state: ReducedState, mode: Any) -> DesiredEnergy:
        """H_d and V_d at ``state``; NaN for laws without a storage function."""
        return DesiredEnergy(float("nan"), float("nan"))

    def compute_guards(self, t: float, state: ReducedState, mode: Any) -> Array:
        """Guard values [..., len(guard_names)]; a mode change fires when one turns > 0."""
        return np.zeros(state.q.shape[:-1] + (0,))

    def transition(self, t: float, state: ReducedState, mode: Any, guard: int) -> Any:
        """Mode entered when guard ``guard`` fires."""
        raise NotImplementedError(f"{type(self).__name__} has no guards")

    def compute_task_point(self, q: Array) -> Array | None:
        """World position [..., 3] of the point the law steers (for plots); None if none."""
        return None

    def compute_goal_error(self, q: Array) -> GoalError | None:
        """Distance to the goal at ``q``; None for a law without a goal."""
        return None

    def branch_code(self, mode: Any) -> int:
        """Integer label of a mode for logs (1 for a smooth law)."""
        return 1

    def attach_repulsion(
        self, repulsion: Any, gyroscopic: float = 0.0, reference: float = 1.0
    ) -> None:
        """React to the sensed repulsion U_i (a :class:`~nhpbc.potentials.RepulsionPotential`).

        Laws that cannot take a repulsive potential refuse, so that a scenario
        with avoidance on never silently ignores it.
        """
        from ..exceptions import ConfigurationError

        raise ConfigurationError(
            "avoidance",
            f"the controller {self.describe()} cannot react to a repulsive potential",
            "exclude this agent from avoidance or use an IDA-PBC controller",
        )

    def describe(self) -> str:
        """One-line description for summaries."""
        return type(self).__name__
