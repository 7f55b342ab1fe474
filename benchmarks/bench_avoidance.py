"""Cost of one avoidance step versus team size (issue: collision avoidance).

An avoidance step is what the simulator does before each evaluation of the
laws: place every agent's collision pieces, the broad phase (k-d tree on
bounding spheres), the piece-pair filter, the narrow phase (coal), the
witness-point gradients, and every agent's repulsion. N differential drives
(urdf/diff_drive: five pieces each) stand on a jittered grid with 1.0 m
spacing, so that each robot has a few neighbours within the 0.5 m influence
distance, as in a dense crossing; N = 10, 100, 1000. The growth exponent of
cost in N is fitted from 100 to 1000. Then swarm_100_ddr (if present) is run
for its realtime factor over its first 10 s. Writes benchmarks/results/avoidance.json.

Target (issue): 1000 robots' avoidance step ≤ 5 ms on one core.
"""

from __future__ import annotations

import dataclasses
import json
import platform
import time
from pathlib import Path

import numpy as np

from nhpbc.collision.avoidance import Avoidance
from nhpbc.collision.distance import make_backend
from nhpbc.collision.geometry import PlanarBodyGeometry
from nhpbc.potentials.repulsive_potential import RepulsionPotential, RepulsivePotential
from nhpbc.robots import load_robot

ROOT = Path(__file__).resolve().parents[1]
TARGET_MS = 5.0


def _team(n: int, spacing: float = 1.0, seed: int = 0) -> tuple[Avoidance, list[np.ndarray]]:
    backend = make_backend("coal")
    template = PlanarBodyGeometry(
        load_robot(str(ROOT / "urdf/diff_drive/diff_drive.urdf")), backend
    )
    import copy

    geometries = [copy.copy(template) for _ in range(n)]
    fields = [RepulsivePotential(0.2, 0.5) for _ in range(n)]
    avoidance = Avoidance([f"r{i}" for i in range(n)], geometries, fields, backend)
    avoidance.repulsions = [RepulsionPotential(3) for _ in range(n)]
    side = int(np.ceil(np.sqrt(n)))
    rng = np.random.default_rng(seed)
    qs = []
    for i in range(n):
        x, y = (i % side) * spacing, (i // side) * spacing
        qs.append(
            np.array([x + rng.uniform(-0.1, 0.1), y + rng.uniform(-0.1, 0.1), rng.uniform(-3, 3)])
        )
    return avoidance, qs


def _time_step(n: int, repeats: int) -> dict:
    avoidance, qs = _team(n)
    avoidance.update(qs)  # warm-up
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        contacts = avoidance.update(qs)
        times.append(time.perf_counter() - start)
    before = avoidance.pair_evaluations
    avoidance.update(qs)
    return {
        "agents": n,
        "step_ms_best": 1e3 * min(times),
        "step_ms_median": 1e3 * float(np.median(times)),
        "agent_pairs_in_range": len(contacts),
        "narrow_phase_calls_per_step": avoidance.pair_evaluations - before,
        "meets_target": n != 1000 or 1e3 * min(times) <= TARGET_MS,
    }


def _swarm() -> dict | None:
    path = ROOT / "scenarios" / "swarm_100_ddr.yaml"
    if not path.exists():
        return None
    from nhpbc.io import load_scenario
    from nhpbc.simulation import simulate

    scenario = load_scenario(path)
    # The first 10 s (the streams meet in the middle later): the full 90 s run
    # is timed by `nhpbc run scenarios/swarm_100_ddr.yaml` (summary.json).
    scenario.options = dataclasses.replace(scenario.options, duration=10.0)
    start = time.perf_counter()
    result = simulate(scenario.agents, scenario.options, avoidance=scenario.avoidance)
    wall = time.perf_counter() - start
    return {
        "simulated_s": float(result.t[-1]),
        "wall_s": wall,
        "realtime_factor": float(result.t[-1]) / wall,
        "narrow_phase_calls": scenario.avoidance.pair_evaluations,
    }


def main() -> None:
    rows = [_time_step(n, repeats) for n, repeats in ((10, 200), (100, 50), (1000, 10))]
    small, large = rows[1], rows[2]
    exponent = np.log(large["step_ms_best"] / small["step_ms_best"]) / np.log(10.0)
    result = {
        "machine": {"python": platform.python_version(), "processor": platform.processor()},
        "avoidance_step": rows,
        "growth_exponent_100_to_1000": float(exponent),
        "target_ms_1000": TARGET_MS,
        "swarm_100_ddr": _swarm(),
    }
    out = ROOT / "benchmarks" / "results" / "avoidance.json"
    out.write_text(json.dumps(result, indent=2) + "\n")
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
