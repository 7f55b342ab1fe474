"""The batched planar narrow phase against one backend query per piece pair (issue 13, item 3).

Times one :meth:`Avoidance.update` (sensing, repulsion sums; no per-agent
writes, as in a batched run) at fixed states, with
``batched_narrow_phase`` off and on, interleaved, best of ``REPEATS``:

- rings of N differential drives as in ``benchmarks/scaling.py`` (about
  1.2 m apart: few pairs in reach), N = 1000 and 10000;
- the start of ``swarm_100_ddr`` (streams 0.77 m apart), and the same
  positions scaled by 0.6 (a dense crowd, gaps of a few centimetres).

Also the whole 1000-robot ring run of ``scaling.py`` (2 s, 100 Hz) both
ways. Writes benchmarks/results/narrow_phase.json.
"""

from __future__ import annotations

import json
import os
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))

import scaling  # noqa: E402

from nhpbc.collision.avoidance import AgentRows  # noqa: E402
from nhpbc.io import load_scenario, scenario_from_dict  # noqa: E402
from nhpbc.simulation import simulate  # noqa: E402

REPEATS = 20


def _update_times(scenario, scale: float = 1.0) -> dict:
    avoidance = scenario.avoidance
    q = np.array([a.initial.q for a in scenario.spec.agents], dtype=float)
    q[:, :2] *= scale
    rng = np.random.default_rng(0)
    rows = AgentRows(q, [3] * len(q))
    qdots = AgentRows(rng.normal(0.0, 0.3, q.shape), [3] * len(q))
    skip = range(len(q))
    best = {False: np.inf, True: np.inf}
    contacts = {}
    for _ in range(2):
        for flag in (False, True):
            avoidance.batched_narrow_phase = flag
            for _ in range(REPEATS):
                start = time.perf_counter()
                found = avoidance.update(rows, qdots, skip=skip)
                best[flag] = min(best[flag], time.perf_counter() - start)
            contacts[flag] = len(found)
    assert contacts[False] == contacts[True]
    return {
        "agents": len(q),
        "contacts": contacts[True],
        "per_pair_backend_ms": 1e3 * best[False],
        "batched_ms": 1e3 * best[True],
        "speedup": best[False] / best[True],
    }


def _whole_run(n: int, duration: float, flag: bool) -> dict:
    data = scaling._ring("ddr", n, duration)
    data["log_rate"] = 2
    data["avoidance"]["report_distance"] = 0.0
    scenario = scenario_from_dict(data)
    scenario.avoidance.batched_narrow_phase = flag
    start = time.perf_counter()
    simulate(scenario.agents, scenario.options, graph=scenario.graph, avoidance=scenario.avoidance)
    wall = time.perf_counter() - start
    return {"agents": n, "batched": flag, "simulated_s": duration, "wall_s": wall}


def _ring(n: int) -> object:
    data = scaling._ring("ddr", n, 1.0)
    data["log_rate"] = 2  # the default logs of 10000 agents exceed the memory budget
    return scenario_from_dict(data)


def main() -> dict:
    """All the measurements."""
    swarm = load_scenario(ROOT / "scenarios" / "swarm_100_ddr.yaml")
    results = {
        "machine": {"cpu_count": os.cpu_count(), "load_average": os.getloadavg()},
        "update": {
            "ddr_ring_1000": _update_times(_ring(1000)),
            "ddr_ring_10000": _update_times(_ring(10000)),
            "swarm_100_start": _update_times(swarm),
            "swarm_100_scaled_0.6": _update_times(swarm, 0.6),
        },
        "whole_run_1000_ring_2s": [_whole_run(1000, 2.0, flag) for flag in (False, True)],
    }
    return results


if __name__ == "__main__":
    numbers = main()
    out = ROOT / "benchmarks" / "results" / "narrow_phase.json"
    out.write_text(json.dumps(numbers, indent=2) + "\n")
    print(json.dumps(numbers, indent=2))
