"""What a simulation needs besides the agents: options, and the agents themselves.

:class:`Agent` is one robot (model, controller, initial state);
:class:`SimulationOptions` says how to simulate (duration, continuous or
sampled, tolerances, batching, bounds). Both check themselves at
construction and name the YAML field of what they refuse.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from ..checks import as_vector, check_positive
from ..controllers.controller import Controller
from ..exceptions import ConfigurationError
from ..models.actuator_limits import ActuatorLimits
from ..models.model import ConstrainedModel

Array = npt.NDArray[np.float64]
ProgressCallback = Callable[[float], None]

#: Smallest group that ``batch: auto`` steps as one: measured faster than the
#: per-agent path from two members on (benchmarks/scaling.py); a lone agent
#: is cheaper through its own methods.
BATCH_THRESHOLD = 2

#: Teams larger than this log at :data:`LARGE_TEAM_LOG_RATE` unless told otherwise.
LARGE_TEAM = 100
LARGE_TEAM_LOG_RATE = 30.0


def log_rate_of(options: SimulationOptions, agents: int) -> float:
    """The log rate a run uses (see :class:`SimulationOptions`) [Hz]."""
    if options.log_rate is not None:
        return options.log_rate
    if agents > LARGE_TEAM:
        return LARGE_TEAM_LOG_RATE
    return options.control_rate if options.control_rate is not None else 100.0


@dataclass
class Agent:
    """One robot: its model, its controller and its initial state.

    Attributes:
        name: unique name.
        model: the plant.
        controller: the law (``controller.model`` should be ``model``).
        q0: initial configuration [n].
        nu0: initial reduced velocities ν [n - k].
        limits: the actuators' effort and velocity limits (None: the law's
            τ is applied as it is).
    """

    name: str
    model: ConstrainedModel
    controller: Controller
    q0: Array
    nu0: Array
    limits: ActuatorLimits | None = None

    def __post_init__(self) -> None:
        self.q0 = as_vector(self.q0, self.model.n, f"{self.name}.initial.q")
        self.nu0 = as_vector(self.nu0, self.model.n - self.model.k, f"{self.name}.initial.nu")
        if self.limits is not None and self.limits.size != self.model.m:
            raise ConfigurationError(
                f"{self.name}.limits",
                f"{self.limits.size} limits for {self.model.m} inputs",
                f"give one effort and one velocity per input ({', '.join(self.model.input_names)})",
            )


@dataclass(frozen=True)
class SimulationOptions:
    """How to simulate.

    Attributes:
        duration: simulated time [s].
        control_rate: None for the continuous closed loop, else the sample
            rate of the ZOH controller [Hz].
        log_rate: rate of the logged samples [Hz]; None: the control rate
            (100 Hz in continuous mode), or :data:`LARGE_TEAM_LOG_RATE` for
            teams of more than :data:`LARGE_TEAM` agents. In sampled mode
            samples are logged every k-th control period, k the nearest
            whole number to control_rate / log_rate.
        rtol: relative tolerance of the continuous integrator.
        atol: absolute tolerance of the continuous integrator.
        method: solve_ivp method of the continuous integrator.
        substeps: RK4 steps per sample period in sampled mode.
        batch: sampled mode: ``"auto"`` steps groups of at least
            :data:`BATCH_THRESHOLD` agents of one batchable model and law
            together (:mod:`nhpbc.simulation.batch`), ``"always"`` also
            groups of one, ``"never"`` every agent alone. Batching changes
            results at round-off only (a test checks it).
        max_position: a coordinate beyond this magnitude counts as diverged.
        max_velocity: a reduced velocity beyond this magnitude counts as
            diverged (it also keeps a blowing-up run from grinding the
            integrator to ever smaller steps) [m/s or rad/s].
    """

    duration: float
    control_rate: float | None = None
    log_rate: float | None = None
    rtol: float = 1e-9
    atol: float = 1e-11
    method: str = "DOP853"
    substeps: int = 1
    batch: str = "auto"
    max_position: float = 1e6
    max_velocity: float = 1e3

    def __post_init__(self) -> None:
        check_positive(self.duration, "duration")
        if self.log_rate is not None:
            check_positive(self.log_rate, "log_rate")
        if self.batch not in ("auto", "always", "never"):
            raise ConfigurationError(
                "integrator.batch", f"unknown value '{self.batch}'", "use auto, always or never"
            )
        if self.control_rate is not None:
            check_positive(self.control_rate, "control_rate")
        if self.substeps < 1:
            raise ConfigurationError("substeps", "must be at least 1")
        if self.method not in ("RK45", "RK23", "DOP853", "Radau", "BDF", "LSODA"):
            raise ConfigurationError(
                "integrator.method",
                f"unknown method '{self.method}'",
                "use RK45, RK23, DOP853, Radau, BDF or LSODA",
            )


class Diverged(Exception):
    """A state became non-finite or left its bounds at time ``t`` (a result, not an error)."""

    def __init__(self, t: float, message: str) -> None:
        super().__init__(message)
        self.t = t
