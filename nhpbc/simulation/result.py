"""Simulation results: per-agent logs on a common time grid."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

Array = npt.NDArray[np.float64]


@dataclass(frozen=True)
class SwitchEvent:
    """A mode change of one agent's controller."""

    time: float  #: [s]
    agent: str
    guard: str  #: name of the guard that fired
    branch_before: int
    branch_after: int


@dataclass
class AgentLog:
    """Time series of one agent, one row per log sample.

    Attributes:
        q: configuration [N, n].
        nu: reduced velocities ν [N, n - k].
        p_t: reduced momenta p̃ [N, n - k].
        p: full momenta p = M q̇ [N, n].
        tau: input [N, m].
        H_d: desired Hamiltonian [N] (NaN when the law has none).
        V_d: desired potential [N].
        branch: mode code [N].
        segment: index of the mode segment each sample belongs to [N].
        constraint_residual: |A^T q̇| (max over constraints) [N].
        matching_residual: largest |residual| of the kinetic and potential
            matching conditions [N]; NaN when F̃ is square (nothing to match).
        z: cooperative variable [N, ℓ] of a team agent, else None.
        saturated: at each sample, whether an actuator limit changed the
            law's τ [N] (None: the agent has no limits).
    """

    q: Array
    nu: Array
    p_t: Array
    p: Array
    tau: Array
    H_d: Array
    V_d: Array
    branch: npt.NDArray[np.int64]
    segment: npt.NDArray[np.int64]
    constraint_residual: Array
    matching_residual: Array
    z: Array | None = None
    saturated: npt.NDArray[np.bool_] | None = None


@dataclass
class TeamLog:
    """Team-level series of a run with a communication graph.

    Attributes:
        coupling: V_c [N].
        lyapunov: Σ H_d,i + V_c [N].
        edge_errors: ‖z_h - z_t - r‖ per edge ``tail--head`` [N].
        segment: index of the team's mode segment (changes when any member
            switches) [N].
        leader_errors: ‖z_i - z*_i‖ per leader [N].
    """

    coupling: Array
    lyapunov: Array
    edge_errors: dict[str, Array]
    segment: npt.NDArray[np.int64] | None = None
    leader_errors: dict[str, Array] = field(default_factory=dict)


@dataclass
class AvoidanceLog:
    """Distances between agents' collision geometries over a run.

    Attributes:
        min_distance: smallest sensed distance at each log sample [N] [m];
            inf where no pair was within influence distance.
        pair_distances: distance per pair ``a--b`` that came within
            influence distance [N] (NaN where it was out of range).
        pair_minimum: per pair (a, b) that came within range, the smallest
            distance seen at true trajectory points (every accepted
            integrator step, every control sample, every log sample) and
            when: (distance [m], t [s]).
        final_sources: per agent, the agents whose field it felt at the end.
        safety_margin: the configured margin [m].
        reacting: agents whose controller reacts to the repulsion (all, with
            avoidance on; none when it only monitors).
    """

    min_distance: Array
    pair_distances: dict[str, Array]
    pair_minimum: dict[tuple[str, str], tuple[float, float]]
    final_sources: dict[str, list[str]]
    safety_margin: float
    reacting: list[str] = field(default_factory=list)

    @property
    def closest(self) -> tuple[float, str, str, float] | None:
        """(distance, a, b, t) of the closest approach of the run, or None."""
        if not self.pair_minimum:
            return None
        (a, b), (distance, t) = min(self.pair_minimum.items(), key=lambda item: item[1][0])
        return distance, a, b, t


@dataclass
class SimulationResult:
    """What a run produced.

    Attributes:
        t: log times [N].
        agents: per-agent logs, by name.
        events: mode changes, in time order.
        wall_time: wall-clock time of the run [s].
        failure: None, or why the integration stopped before the end
            (e.g. a non-finite state).
        failed_at: time of the failure [s], if any.
        mode: "continuous" or "sampled".
        rhs_evaluations: number of closed-loop right-hand-side evaluations.
    """

    t: Array
    agents: dict[str, AgentLog]
    events: list[SwitchEvent] = field(default_factory=list)
    wall_time: float = 0.0
    failure: str | None = None
    failed_at: float | None = None
    mode: str = "continuous"
    rhs_evaluations: int = 0
    team: TeamLog | None = None
    avoidance: AvoidanceLog | None = None
    #: What the simulated network did (:class:`~nhpbc.network.simulated.NetworkLog`).
    network: Any = None
