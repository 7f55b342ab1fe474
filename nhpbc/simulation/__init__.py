"""Simulation: integrators, hybrid events, logs, and batched groups of agents."""

from .arm_group import ArmGroup
from .groups import AgentGroup, FamilyGroup, NetworkArrays, PerAgentGroup
from .result import AgentLog, SimulationResult, SwitchEvent
from .simulator import Agent, SimulationOptions, simulate
from .underactuated_group import UnderactuatedGroup

__all__ = [
    "Agent",
    "AgentGroup",
    "AgentLog",
    "FamilyGroup",
    "ArmGroup",
    "NetworkArrays",
    "PerAgentGroup",
    "SimulationOptions",
    "SimulationResult",
    "SwitchEvent",
    "UnderactuatedGroup",
    "simulate",
]
