"""Speed of the array-first core against the code it replaced, in one process (issue 12).

The frozen snapshot of commit 0cd28e1 (``tests/reference/nhpbc_ref``, the
per-agent classes and the hand-written array groups) and today's package
run the same scenarios **alternately in one interpreter**, so that both see
the same machine load; each number is the least CPU time over the repeats
(``time.process_time``). On a shared 2-core machine wall-clock times of
separate runs differ by ±30 %, which is larger than the differences measured
here; alternating in one process is what makes the ratio meaningful.

Cases (the issue's speed targets):

- ``ddr_1000``: 1000 differential drives (urdf/diff_drive) in a ring
  formation with APF avoidance at 100 Hz, 2 s (benchmarks/scaling.py);
- ``ddr_200``: the same with 200 robots;
- ``arm_100``: 100 arm3 manipulators in a ring at 100 Hz, 2 s;
- ``paper``: scenarios/paper_single_robot.yaml (continuous, 20 s).

Today's side runs with ``model.limits: false`` and, in teams,
``graph.wheeled_law: neighbours_frozen``: the old code had neither actuator
limits nor the one-hop law, and the comparison is of the same physics.

Usage: ``python benchmarks/array_first.py [repeats [case ...]]`` (default 5
repeats of every case; about 4 minutes). Writes
benchmarks/results/array_first.json (all cases only).
"""

from __future__ import annotations

import copy
import gc
import json
import platform
import sys
import time
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))
sys.path.insert(0, str(ROOT / "tests" / "reference"))

import nhpbc_ref.io as ref_io  # noqa: E402
import nhpbc_ref.simulation as ref_simulation  # noqa: E402
import scaling  # noqa: E402

import nhpbc.io as new_io  # noqa: E402
import nhpbc.simulation as new_simulation  # noqa: E402

SIDES = {
    "before (0cd28e1)": (ref_io.scenario_from_dict, ref_simulation.simulate),
    "array-first": (new_io.scenario_from_dict, new_simulation.simulate),
}


def _cases() -> dict[str, tuple[dict, Path | None, float]]:
    paper = yaml.safe_load((ROOT / "scenarios" / "paper_single_robot.yaml").read_text())
    return {
        "ddr_1000": (scaling._ring("ddr", 1000, 2.0), None, 2.0),
        "ddr_200": (scaling._ring("ddr", 200, 2.0), None, 2.0),
        "arm_100": (scaling._ring("arm", 100, 2.0), None, 2.0),
        "paper": (paper, ROOT / "scenarios", float(paper["duration"])),
    }


def _same_physics(data: dict) -> dict:
    """``data`` without today's additions the old code did not have.

    No actuator limits, and a team's wheeled members on the earlier team law
    (the one-hop law, today's default, sends one more vector per member).
    """
    data = copy.deepcopy(data)
    for agent in data["agents"]:
        agent["model"] = {**agent["model"], "limits": False}
    if isinstance(data.get("graph"), dict):
        data["graph"] = {**data["graph"], "wheeled_law": "neighbours_frozen"}
    return data


def _once(side: str, data: dict, base: Path | None) -> float:
    build, simulate = SIDES[side]
    if side == "array-first":
        data = _same_physics(data)
    scenario = build(data, base) if base is not None else build(data)
    gc.collect()
    start = time.process_time()
    result = simulate(
        scenario.agents, scenario.options, graph=scenario.graph, avoidance=scenario.avoidance
    )
    spent = time.process_time() - start
    if result.failure is not None:
        raise RuntimeError(f"{side}: {result.failure}")
    return spent


def main(repeats: int = 5, only: list[str] | None = None) -> dict:
    """Alternate the two sides ``repeats`` times per case; least CPU time of each."""
    rows = {}
    for name, (data, base, duration) in _cases().items():
        if only and name not in only:
            continue
        times: dict[str, list[float]] = {side: [] for side in SIDES}
        for _ in range(repeats):
            for side in SIDES:
                times[side].append(_once(side, data, base))
        best = {side: min(values) for side, values in times.items()}
        before, after = best["before (0cd28e1)"], best["array-first"]
        rows[name] = {
            "simulated_s": duration,
            "cpu_s": best,
            "all_cpu_s": times,
            "realtime_factor_cpu": {side: duration / value for side, value in best.items()},
            "after_over_before": after / before,
        }
        print(f"{name}: before {before:.3f} s, after {after:.3f} s, ratio {after / before:.2f}")
    machine = platform.processor() or platform.machine()
    return {"machine": machine, "repeats": repeats, "cases": rows}


if __name__ == "__main__":
    chosen = sys.argv[2:]
    numbers = main(int(sys.argv[1]) if len(sys.argv) > 1 else 5, chosen)
    if not chosen:
        out = ROOT / "benchmarks" / "results" / "array_first.json"
        out.write_text(json.dumps(numbers, indent=2) + "\n")
