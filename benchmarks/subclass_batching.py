"""A subclass of a law is batched like its base class (issue 12's speed target).

200 differential drives (urdf/diff_drive) each drive to their own goal under
the proposed law (`pcd_ida_pbc`, 100 Hz sampled, no avoidance), once with
`PcdController` itself and once with a subclass that overrides nothing of
the law's arithmetic (it only renames itself), and once with a subclass
written for one agent at a time (`batchable = False`). Target: the subclass
within 1.2× the base class's time. Writes benchmarks/results/subclass.json.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from nhpbc.controllers import PcdController
from nhpbc.io import scenario_from_dict
from nhpbc.simulation import simulate

ROOT = Path(__file__).resolve().parents[1]
DDR = str(ROOT / "urdf" / "diff_drive" / "diff_drive.urdf")


class RenamedPcd(PcdController):
    """The proposed law under another name: a user's subclass that changes no arithmetic."""

    def describe(self) -> str:
        """Short description."""
        return "renamed " + super().describe()


class OneAtATimePcd(PcdController):
    """The same law declared as written for one agent at a time."""

    batchable = False


def _team(n: int, duration: float) -> dict:
    rng = np.random.default_rng(0)
    agents = []
    for i in range(n):
        start = rng.uniform(-20.0, 20.0, 2)
        agents.append(
            {
                "name": f"r{i}",
                "model": {"type": "urdf_wheeled", "urdf": DDR},
                "initial": {"q": [float(start[0]), float(start[1]), float(rng.uniform(-3, 3))]},
                "controller": {
                    "type": "pcd_ida_pbc",
                    "goal": {"s": [float(start[0] + 1.0), float(start[1] + 0.5)]},
                    "Q_s": 1.0,
                    "Q_r": 0.5,
                    "reduced_damping": [2.0, 1.0],
                },
            }
        )
    return {"name": "subclass", "duration": duration, "control_rate": 100, "agents": agents}


def measure(kind: type, n: int = 200, duration: float = 2.0, repeat: int = 3) -> float:
    """Best CPU time of the run with every controller of class ``kind`` [s]."""
    best = np.inf
    for _ in range(repeat):
        scenario = scenario_from_dict(_team(n, duration))
        for agent in scenario.agents:
            agent.controller.__class__ = kind
        start = time.process_time()
        simulate(scenario.agents, scenario.options)
        best = min(best, time.process_time() - start)
    return float(best)


def main() -> dict:
    """The three runs and their ratios."""
    base = measure(PcdController)
    renamed = measure(RenamedPcd)
    single = measure(OneAtATimePcd, repeat=1)
    return {
        "agents": 200,
        "simulated_s": 2.0,
        "cpu_s": {"PcdController": base, "subclass": renamed, "one_at_a_time": single},
        "subclass_over_base": renamed / base,
        "one_at_a_time_over_base": single / base,
        "target_subclass_within_1.2x": renamed / base <= 1.2,
    }


if __name__ == "__main__":
    numbers = main()
    out = ROOT / "benchmarks" / "results" / "subclass.json"
    out.write_text(json.dumps(numbers, indent=2) + "\n")
    print(json.dumps(numbers, indent=2))
