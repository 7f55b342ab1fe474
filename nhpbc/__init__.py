"""nhpbc: distributed IDA-PBC for nonholonomic, fully actuated and underactuated robots.

The library has one family per concept (see ``docs/``):

- models: constrained mechanical systems in reduced port-Hamiltonian form;
- potentials: desired potentials that controllers sum;
- controllers: IDA-PBC, the proposed PCD law of Tsolakis & Keviczky 2021,
  and the PBSC baseline;
- simulation: continuous (events) and sampled (ZOH) closed loops, logs,
  honest outcomes;
- io: scenario files and results; viz: figures;
- sweeps: many runs of a scenario in parallel, into one table.
"""

from .controllers import (
    BranchSwitch,
    CartPendulumController,
    Controller,
    IdaPbcController,
    ManipulatorController,
    PbscController,
    PbscSwitching,
    PcdController,
    PvtolController,
    StallEscape,
    UnderactuatedController,
)
from .exceptions import ConfigurationError, NhpbcError, NotInPcdClass
from .models import (
    CartPendulumModel,
    ConstrainedModel,
    DifferentialDriveModel,
    DifferentialDriveParameters,
    KnifeEdgeModel,
    KnifeEdgeParameters,
    PcdModel,
    PinocchioModel,
    PvtolModel,
    ReducedState,
    UrdfWheeledModel,
)
from .potentials import (
    CappedQuadraticPotential,
    FramePositionPotential,
    Potential,
    QuadraticPotential,
    SteeringPotential,
    SumPotential,
)
from .robots import load_robot
from .simulation import Agent, SimulationOptions, SimulationResult, simulate
from .sweeps import sweep

__version__ = "0.1.0"

__all__ = [
    "Agent",
    "BranchSwitch",
    "CartPendulumController",
    "CartPendulumModel",
    "FramePositionPotential",
    "ManipulatorController",
    "PinocchioModel",
    "PvtolController",
    "PvtolModel",
    "UnderactuatedController",
    "UrdfWheeledModel",
    "load_robot",
    "ConfigurationError",
    "ConstrainedModel",
    "Controller",
    "DifferentialDriveModel",
    "DifferentialDriveParameters",
    "IdaPbcController",
    "KnifeEdgeModel",
    "KnifeEdgeParameters",
    "NhpbcError",
    "NotInPcdClass",
    "PbscController",
    "PbscSwitching",
    "PcdController",
    "PcdModel",
    "Potential",
    "CappedQuadraticPotential",
    "QuadraticPotential",
    "ReducedState",
    "SimulationOptions",
    "SimulationResult",
    "SteeringPotential",
    "StallEscape",
    "SumPotential",
    "simulate",
    "sweep",
]
