"""Basin map of the proposed law around its goal, with and without the re-aim remedy.

Every start of a grid of positions around the goal (4, 4), at every heading
of a set, at rest, runs the paper's gains (scenarios/paper_single_robot.yaml)
for ``--duration`` seconds; all starts of one law run as one batch (one
family group, sampled at ``--rate``). A start ends ``converged`` when it is
within the position tolerance (1 cm), ``stalled`` when it is at rest short
of it. The stalling starts of the plain law are compared with the critical
radius ρ_c = √(B_r / (Q_r Q_s B_s)) of docs/theory.md §13 (rest points abeam
of the goal closer than ρ_c attract).

    python benchmarks/stall_basin.py            # writes benchmarks/results/stall_basin.json
                                                # and docs/img/stall_basin.png
"""

from __future__ import annotations

import argparse
import json
import time
from collections import Counter
from pathlib import Path

import numpy as np

from nhpbc import Agent, PcdController, SimulationOptions, StallEscape, simulate
from nhpbc.models import DifferentialDriveModel, DifferentialDriveParameters
from nhpbc.simulation.analysis import Tolerances, summarize

ROOT = Path(__file__).resolve().parents[1]
GOAL = np.array([4.0, 4.0])
GAINS = {"Q_s": 4.892, "Q_r": 0.01922, "reduced_damping": [4.588, 1.974]}


def critical_radius() -> float:
    """ρ_c = √(B_r / (Q_r Q_s B_s)) [m] with the paper's gains."""
    B_s, B_r = GAINS["reduced_damping"]
    return float(np.sqrt(B_r / (GAINS["Q_r"] * GAINS["Q_s"] * B_s)))


def starts(half_width: float, count: int, headings: int) -> np.ndarray:
    """Starts (x, y, θ) [N, 3]: a count x count grid around the goal times the headings."""
    axis = np.linspace(-half_width, half_width, count)
    grid = [(GOAL[0] + dx, GOAL[1] + dy) for dx in axis for dy in axis if (dx, dy) != (0.0, 0.0)]
    thetas = np.arange(headings) * 2.0 * np.pi / headings - np.pi
    return np.array([(x, y, th) for x, y in grid for th in thetas])


def run(q0: np.ndarray, remedy: bool, duration: float, rate: float) -> list[dict]:
    """Every start under one law (one batch); the summary entry of each."""
    tolerances = Tolerances()
    model = DifferentialDriveModel(DifferentialDriveParameters(mass=1.0, inertia=1.0))
    escape = StallEscape.for_tolerances(tolerances.position, tolerances.rest_speed)
    agents = [
        Agent(
            f"s{i}",
            model,
            PcdController(model, goal_s=GOAL, stall_escape=escape if remedy else None, **GAINS),
            q,
            np.zeros(2),
        )
        for i, q in enumerate(q0)
    ]
    options = SimulationOptions(duration=duration, control_rate=rate, log_rate=1.0)
    result = simulate(agents, options)
    summary = summarize(agents, result, duration, tolerances)["agents"]
    out = []
    for i, q in enumerate(q0):
        entry = summary[f"s{i}"]
        out.append(
            {
                "q0": q.tolist(),
                "final_q": entry["final_q"],
                "status": entry["status"],
                "position_error": entry["position_error"],
                "settling_time": entry["settling_time"],
                "reaims": sum(1 for s in entry["switches"] if s["guard"] == "stall"),
            }
        )
    return out


def figure(q0: np.ndarray, plain: list[dict], remedied: list[dict], rho_c: float, path: Path):
    """Two panels: the plain law and the remedy; a start's colour is its status."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    colours = {"converged": "tab:green", "stalled": "tab:red", "unfinished": "tab:orange"}
    fig, axes = plt.subplots(1, 2, figsize=(10, 5), sharey=True)
    for ax, runs, title in (
        (axes[0], plain, "plain law (paper)"),
        (axes[1], remedied, "stall_escape (default)"),
    ):
        counts = Counter(r["status"] for r in runs)
        for status, colour in colours.items():
            pick = np.array([r["status"] == status for r in runs])
            if pick.any():
                q = q0[pick]
                ax.quiver(
                    q[:, 0],
                    q[:, 1],
                    np.cos(q[:, 2]),
                    np.sin(q[:, 2]),
                    color=colour,
                    angles="xy",
                    scale=40,
                    width=0.003,
                    label=f"{status} ({counts[status]})",
                )
        ends = np.array([r["final_q"] for r in runs if r["status"] == "stalled"])
        if ends.size:
            ax.plot(ends[:, 0], ends[:, 1], ".", color="k", ms=3, label="where stalls end")
        circle = plt.Circle(
            GOAL, rho_c, fill=False, ls="--", color="k", label=f"ρ_c = {rho_c:.2f} m"
        )
        ax.add_patch(circle)
        ax.plot(*GOAL, "k*", ms=12)
        ax.set_title(title)
        ax.set_aspect("equal")
        ax.set_xlabel("x0 [m]")
        ax.legend(loc="upper right", fontsize=8)
    axes[0].set_ylabel("y0 [m]")
    fig.suptitle("Starts at rest (arrow: initial heading), 1 cm tolerance")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)


def write_record(record: dict, path: Path) -> None:
    """The results as JSON, one run per line, numbers rounded to what they mean."""

    def rounded(value):
        if isinstance(value, float):
            return float(f"{value:.6g}")
        if isinstance(value, list):
            return [rounded(v) for v in value]
        if isinstance(value, dict):
            return {k: rounded(v) for k, v in value.items()}
        return value

    record = rounded(record)
    lines = ["{"]
    items = list(record.items())
    for i, (key, value) in enumerate(items):
        end = "," if i < len(items) - 1 else ""
        if isinstance(value, dict) and "runs" in value:
            head = {k: v for k, v in value.items() if k != "runs"}
            runs = ",\n".join("   " + json.dumps(run) for run in value["runs"])
            body = json.dumps(head)[:-1] + ', "runs": [\n' + runs + "\n  ]}"
            lines.append(f" {json.dumps(key)}: {body}{end}")
        else:
            lines.append(f" {json.dumps(key)}: {json.dumps(value)}{end}")
    lines.append("}")
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--half-width", type=float, default=3.0, help="grid half width [m]")
    parser.add_argument("--count", type=int, default=9, help="grid points per axis")
    parser.add_argument("--headings", type=int, default=8, help="headings per position")
    parser.add_argument("--duration", type=float, default=40.0, help="simulated time [s]")
    parser.add_argument("--rate", type=float, default=200.0, help="control rate [Hz]")
    parser.add_argument("--out", type=Path, default=ROOT / "benchmarks/results/stall_basin.json")
    parser.add_argument("--figure", type=Path, default=ROOT / "docs/img/stall_basin.png")
    args = parser.parse_args()
    q0 = starts(args.half_width, args.count, args.headings)
    rho_c = critical_radius()
    record: dict = {
        "goal": GOAL.tolist(),
        "gains": GAINS,
        "rho_c": rho_c,
        "duration": args.duration,
        "control_rate": args.rate,
        "tolerance": Tolerances().position,
        "starts": len(q0),
    }
    runs = {}
    for remedy in (False, True):
        began = time.perf_counter()
        runs[remedy] = run(q0, remedy, args.duration, args.rate)
        wall = time.perf_counter() - began
        counts = Counter(r["status"] for r in runs[remedy])
        key = "remedy" if remedy else "plain"
        distance = np.linalg.norm(q0[:, :2] - GOAL, axis=1)
        stalled = np.array([r["status"] == "stalled" for r in runs[remedy]])
        record[key] = {
            "counts": dict(counts),
            "converged_fraction": counts["converged"] / len(q0),
            "wall_time": wall,
            "stalled_start_distance_max": float(distance[stalled].max()) if stalled.any() else None,
            "stalled_final_error_max": (
                float(max(r["position_error"] for r in runs[remedy] if r["status"] == "stalled"))
                if stalled.any()
                else None
            ),
            "stalled_within_rho_c": int(np.sum(stalled & (distance < rho_c))),
            "starts_within_rho_c": int(np.sum(distance < rho_c)),
            "reaims_max": max(r["reaims"] for r in runs[remedy]),
            "settling_time_max": max(
                (r["settling_time"] for r in runs[remedy] if r["settling_time"] is not None),
                default=None,
            ),
            "runs": runs[remedy],
        }
        print(key, dict(counts), f"{wall:.1f} s wall", flush=True)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    write_record(record, args.out)
    figure(q0, runs[False], runs[True], rho_c, args.figure)
    print("wrote", args.out, args.figure)


if __name__ == "__main__":
    main()
