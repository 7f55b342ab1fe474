"""Simulation: integrators, hybrid events, logs, and batched groups of agents."""

from .groups import AgentGroup, FamilyGroup, NetworkArrays, PerAgentGroup
from .result import AgentLog, SimulationResult, SwitchEvent
from .simulator import Agent, SimulationOptions, simulate

__all__ = [
    "Agent",
    "AgentGroup",
    "AgentLog",
    "FamilyGroup",
    "NetworkArrays",
    "PerAgentGroup",
    "SimulationOptions",
    "SimulationResult",
    "SwitchEvent",
    "simulate",
]
