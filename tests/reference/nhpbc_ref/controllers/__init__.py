"""Controller family: IDA-PBC, the proposed PCD law, and the PBSC baseline."""

from .cart_pendulum_controller import CartPendulumController, CartPendulumDesign
from .controller import Controller, DesiredEnergy, GoalError
from .ida_pbc import DesiredKinetic, IdaPbcController, MatchingResiduals
from .manipulator_controller import ManipulatorController
from .pbsc_controller import PbscController, PbscMode, PbscSwitching
from .pcd_controller import BranchSwitch, PcdController, PcdMode, StallEscape
from .pvtol_controller import PvtolController, PvtolDesign
from .underactuated_controller import UnderactuatedController, UnderactuatedDesign

__all__ = [
    "CartPendulumController",
    "CartPendulumDesign",
    "PvtolController",
    "PvtolDesign",
    "UnderactuatedController",
    "UnderactuatedDesign",
    "BranchSwitch",
    "Controller",
    "DesiredEnergy",
    "DesiredKinetic",
    "GoalError",
    "IdaPbcController",
    "ManipulatorController",
    "MatchingResiduals",
    "PbscController",
    "PbscMode",
    "PbscSwitching",
    "PcdController",
    "PcdMode",
    "StallEscape",
]
