"""Cost of one team control step versus team size (issue: distributed IDA-PBC).

A control step is one evaluation of the whole closed loop: every agent's
reduced state, its cooperative variable, its input from its neighbours' z,
and the plant right-hand side. Rings of N differential drives
(N = 10, 100, 1000) and of N arm3 manipulators (N = 10, 100) are timed, the
growth exponent of cost in N is fitted, and paper_heterogeneous is run for
its realtime factor. Writes benchmarks/results/team.json.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from nhpbc.io import load_scenario, scenario_from_dict
from nhpbc.simulation import simulate
from nhpbc.simulation.simulator import _Team

ROOT = Path(__file__).resolve().parents[1]


def _ring(kind: str, n: int) -> dict:
    rng = np.random.default_rng(0)
    agents = []
    for i in range(n):
        angle = 2 * np.pi * i / n
        if kind == "ddr":
            agents.append(
                {
                    "name": f"r{i}",
                    "model": {"type": "differential_drive", "mass": 2.0, "inertia": 0.1},
                    "initial": {
                        "q": [3 * np.cos(angle), 3 * np.sin(angle), float(rng.uniform(-3, 3))]
                    },
                    "controller": {
                        "type": "pcd_ida_pbc",
                        "Q_r": 5.0,
                        "reduced_damping": [4.0, 0.8],
                    },
                    "cooperative": {"point": [0.0, 0.0, 0.0]},
                }
            )
        else:
            agents.append(
                {
                    "name": f"a{i}",
                    "model": {
                        "type": "urdf",
                        "urdf": str(ROOT / "urdf" / "arm3" / "arm3.urdf"),
                        "armature": [0.1, 0.0, 0.0],
                        "world": {"position": [3 * np.cos(angle), 3 * np.sin(angle), 0.0]},
                    },
                    "initial": {"q": [0.0, 0.3, -0.6]},
                    "controller": {"type": "ida_pbc", "K_v": [12.0, 12.0, 6.0]},
                    "cooperative": {"frame": "ee_link"},
                }
            )
    names = [a["name"] for a in agents]
    return {
        "name": f"{kind}_ring_{n}",
        "duration": 1.0,
        "agents": agents,
        "graph": {
            "topologies": [{"kind": "ring", "agents": names, "weight": 1.0, "offset": 0.0}],
            "leaders": [{"agent": names[0], "gain": 1.0, "target": [0.0, 0.0, 0.5]}],
        },
    }


def step_time(kind: str, n: int, repeat: int = 5) -> float:
    """Best wall time of one closed-loop evaluation of the team [s]."""
    scenario = scenario_from_dict(_ring(kind, n))
    team = _Team(scenario.agents, scenario.options)
    x = team.initial_state()
    groups = team.build_groups(scenario.options.batch)
    modes = [
        g.initial_modes(0.0, state)
        for g, state in zip(groups, [g.evaluate(x) for g in groups], strict=True)
    ]
    best = np.inf
    for _ in range(repeat):
        start = time.perf_counter()
        team.closed_loop(groups, modes, 0.0, x)
        best = min(best, time.perf_counter() - start)
    return best


def main() -> dict:
    results: dict = {"ddr": {}, "arm3": {}}
    for n in (10, 100, 1000):
        results["ddr"][n] = step_time("ddr", n)
    for n in (10, 100):
        results["arm3"][n] = step_time("arm", n)
    for kind in ("ddr", "arm3"):
        sizes = np.array(sorted(results[kind]), dtype=float)
        times = np.array([results[kind][int(s)] for s in sizes])
        results[f"{kind}_growth_exponent"] = float(np.polyfit(np.log(sizes), np.log(times), 1)[0])
        results[f"{kind}_per_agent_us"] = {
            int(s): 1e6 * t / s for s, t in zip(sizes, times, strict=True)
        }
    scenario = load_scenario(ROOT / "scenarios" / "paper_heterogeneous.yaml")
    run = simulate(scenario.agents, scenario.options, graph=scenario.graph)
    results["paper_heterogeneous_realtime_factor"] = scenario.options.duration / run.wall_time
    results["paper_heterogeneous_rhs_evaluations"] = run.rhs_evaluations
    return results


if __name__ == "__main__":
    numbers = main()
    (ROOT / "benchmarks" / "results" / "team.json").write_text(json.dumps(numbers, indent=2) + "\n")
    print(json.dumps(numbers, indent=2))
