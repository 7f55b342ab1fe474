"""Simulation: integrators, hybrid events, logs, and batched groups of agents."""

from .arm_group import ArmGroup
from .batch import WheeledGoalGroup, WheeledTeamGroup
from .groups import AgentGroup, NetworkArrays, PerAgentGroup
from .result import AgentLog, SimulationResult, SwitchEvent
from .simulator import Agent, SimulationOptions, simulate
from .underactuated_group import UnderactuatedGroup

__all__ = [
    "Agent",
    "AgentGroup",
    "AgentLog",
    "ArmGroup",
    "NetworkArrays",
    "PerAgentGroup",
    "SimulationOptions",
    "SimulationResult",
    "SwitchEvent",
    "UnderactuatedGroup",
    "WheeledGoalGroup",
    "WheeledTeamGroup",
    "simulate",
]
