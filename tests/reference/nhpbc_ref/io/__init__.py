"""Scenario files (YAML, pydantic schema) and results on disk."""

from .results import trajectory_arrays, write_run
from .scenario import Scenario, load_scenario, scenario_from_dict, scenario_from_text

__all__ = [
    "Scenario",
    "load_scenario",
    "scenario_from_dict",
    "scenario_from_text",
    "trajectory_arrays",
    "write_run",
]
