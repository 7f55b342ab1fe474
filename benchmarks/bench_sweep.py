"""Sweep overhead benchmark (issue 16): the local engine's cost per run, and Ray's.

Runs N variants of the paper's single-robot scenario (the proposed law only,
start heading drawn at random so that every run differs) with the local
engine on 1 and on 2 workers, and optionally on a local Ray instance, and
prints, per engine:

- the run's own simulation time (``wall_time_s`` of its summary.json), mean;
- the sweep's wall time, and the overhead per run: workers × wall / N minus
  the mean simulation time, as a share of the simulation time (worker start,
  scenario building, pickling, writing the rows and summaries);
- the speed-up of 2 workers over 1.

Targets (issue 16): overhead ≤ 20 % of the simulation time; ≥ 1.7× with 2
workers on a 2-core machine. Both only mean something on an idle machine.
Writes benchmarks/results/sweep.json. Run:
``python benchmarks/bench_sweep.py --runs 1000 [--ray]``.
"""

from __future__ import annotations

import argparse
import json
import platform
import tempfile
import time
from pathlib import Path

import yaml

from nhpbc.sweeps import run_sweep

ROOT = Path(__file__).resolve().parents[1]


def _sweep(runs: int) -> dict:
    base = yaml.safe_load((ROOT / "scenarios" / "paper_single_robot.yaml").read_text())
    base["agents"] = [a for a in base["agents"] if a["name"] == "proposed"]
    return {
        "base": base,
        "parameters": [
            {"path": "agents[proposed].initial.q[2]", "random": {"uniform": [-0.5, 0.5]}}
        ],
        "design": "random",
        "samples": runs,
        "metrics": ["agents[proposed].status"],
    }


def measure(runs: int, engine: str, workers: int) -> dict:
    with tempfile.TemporaryDirectory() as folder:
        out = Path(folder) / "sweep"
        start = time.perf_counter()
        result = run_sweep(_sweep(runs), out, engine=engine, workers=workers, figures=False)
        wall = time.perf_counter() - start
        simulated = [
            json.loads((out / "runs" / rid / "summary.json").read_text())["wall_time_s"]
            for rid in result.table["run_id"]
        ]
    sim = sum(simulated) / len(simulated)
    per_run = workers * wall / runs
    return {
        "engine": engine,
        "workers": workers,
        "runs": runs,
        "wall_s": wall,
        "simulation_mean_s": sim,
        "overhead_per_run_s": per_run - sim,
        "overhead_share": (per_run - sim) / sim,
        "statuses": result.counts,
    }


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--runs", type=int, default=1000)
    parser.add_argument("--ray", action="store_true", help="also on a local Ray instance")
    args = parser.parse_args()
    rows = [measure(args.runs, "local", 1), measure(args.runs, "local", 2)]
    if args.ray:
        rows.append(measure(args.runs, "ray", 2))
    for row in rows:
        print(
            f"{row['engine']:<5} {row['workers']} workers: {row['runs']} runs in "
            f"{row['wall_s']:.1f} s; simulation {1e3 * row['simulation_mean_s']:.1f} ms/run, "
            f"overhead {1e3 * row['overhead_per_run_s']:.1f} ms/run "
            f"({100 * row['overhead_share']:.0f} %)"
        )
    speedup = rows[0]["wall_s"] / rows[1]["wall_s"]
    print(f"speed-up with 2 workers: {speedup:.2f}x")
    results = ROOT / "benchmarks" / "results"
    results.mkdir(exist_ok=True)
    record = {"machine": platform.platform(), "rows": rows, "speedup_2_workers": speedup}
    (results / "sweep.json").write_text(json.dumps(record, indent=1) + "\n")


if __name__ == "__main__":
    main()
