"""The team: communication graph, cooperative variables, distributed law."""

from .cooperative import (
    CooperativeController,
    CooperativeVariable,
    CoordinateVariable,
    DesignVariable,
    FramePositionVariable,
)
from .graph import CommunicationGraph, Edge, Leader, LocalCoupling, topology_edges
from .r_passive import RPassiveController

__all__ = [
    "CommunicationGraph",
    "CooperativeController",
    "CooperativeVariable",
    "CoordinateVariable",
    "DesignVariable",
    "Edge",
    "FramePositionVariable",
    "Leader",
    "LocalCoupling",
    "RPassiveController",
    "topology_edges",
]
