"""Model family: constrained mechanical systems in reduced port-Hamiltonian form."""

from .cart_pendulum import CartPendulumModel, CartPendulumParameters
from .differential_drive import DifferentialDriveModel, DifferentialDriveParameters
from .knife_edge import KnifeEdgeModel, KnifeEdgeParameters
from .model import ConstrainedModel, ReducedState, complex_step_jacobian
from .pcd_model import PcdModel
from .pinocchio_model import PinocchioModel
from .point_mass import PointMassModel
from .pvtol import PvtolModel, PvtolParameters
from .rolling import RollingModel
from .urdf_wheeled_model import UrdfWheeledModel, WheeledBodyInertia, wheeled_body_inertia

__all__ = [
    "CartPendulumModel",
    "CartPendulumParameters",
    "PvtolModel",
    "PvtolParameters",
    "UrdfWheeledModel",
    "WheeledBodyInertia",
    "wheeled_body_inertia",
    "ConstrainedModel",
    "DifferentialDriveModel",
    "DifferentialDriveParameters",
    "KnifeEdgeModel",
    "KnifeEdgeParameters",
    "PcdModel",
    "PinocchioModel",
    "PointMassModel",
    "ReducedState",
    "RollingModel",
    "complex_step_jacobian",
]
