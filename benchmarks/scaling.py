"""Speed at team scale (issue 7): wall time per simulated second against N.

Rings of N differential drives (urdf/diff_drive, so that avoidance has real
geometry) in formation with APF avoidance at 100 Hz sampled control,
N = 1, 10, 100, 1000, and rings of N arm3 manipulators at 100 Hz,
N = 1, 10, 100 (see :func:`_ring`). Every run is a fresh interpreter, with
its own peak memory (maximum resident set size). Also measured:

- the per-agent path (``batch: never``) beside the batched one;
- the batched engine alone with the same logging at every N (30 Hz,
  distances within the fields' reach), for the growth exponent;
- a 1000-robot, 60 s run with the default logs (memory target);
- profiles of the 1000-robot and 100-arm runs: where the time goes.

Targets (issue): 1000 wheeled robots and 100 arms ≥ 1× real time on one
core; growth exponent ≤ 1.15 from N = 10 to 1000; the 1000-agent 60 s run
under 1 GiB. Writes benchmarks/results/scaling.json and scaling.png
(about 8 minutes on the 2-core machine).
"""

from __future__ import annotations

import cProfile
import dataclasses
import json
import os
import platform
import pstats
import resource
import subprocess
import sys
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from nhpbc.io import scenario_from_dict  # noqa: E402
from nhpbc.simulation import simulate  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
DDR = str(ROOT / "urdf" / "diff_drive" / "diff_drive.urdf")
ARM = str(ROOT / "urdf" / "arm3" / "arm3.urdf")
ARM_Q0 = (0.0, 0.3, -0.6)


def _arm_tip() -> np.ndarray:
    """The arm3 end effector at ARM_Q0 relative to its base (the formation's offsets)."""
    from nhpbc.models import PinocchioModel
    from nhpbc.robots import load_robot

    model = PinocchioModel(load_robot(ARM))
    return model.frame_position(np.array(ARM_Q0), model.frame_id("ee_link"))


ARM_TIP = _arm_tip()


def _ring(kind: str, n: int, duration: float) -> dict:
    """A ring team of N agents in formation on a circle, the formation moved by its leader.

    Agents stand on a circle about 1.2 m apart; every edge asks for the
    offset they start with, so the team keeps its shape, and the leader
    (agent 0) pulls its cooperative point 0.5 m along x and 0.3 m along y:
    the whole ring follows through the network. Wheeled robots start with
    random headings (they must turn before they can follow) and avoid each
    other with APF; arms start in one posture and move their end effectors.
    """
    rng = np.random.default_rng(0)
    radius = max(3.0, 1.2 * n / (2 * np.pi))  # about 1.2 m between neighbours
    agents = []
    points = []
    for i in range(n):
        angle = 2 * np.pi * i / n
        base = np.array([radius * np.cos(angle), radius * np.sin(angle)])
        if kind == "ddr":
            points.append(base)
            agents.append(
                {
                    "name": f"r{i}",
                    "model": {"type": "urdf_wheeled", "urdf": DDR},
                    "initial": {"q": [float(base[0]), float(base[1]), float(rng.uniform(-3, 3))]},
                    "controller": {
                        "type": "pcd_ida_pbc",
                        "Q_r": 0.2,
                        "reduced_damping": [8.0, 3.0],
                    },
                    "cooperative": {"point": [0.0, 0.0]},
                }
            )
        else:
            points.append(np.array([base[0], base[1], 0.0]) + ARM_TIP)
            agents.append(
                {
                    "name": f"a{i}",
                    "model": {
                        "type": "urdf",
                        "urdf": ARM,
                        "armature": [0.1, 0.0, 0.0],
                        "world": {"position": [float(base[0]), float(base[1]), 0.0]},
                    },
                    "initial": {"q": list(ARM_Q0)},
                    "controller": {"type": "ida_pbc", "K_v": [12.0, 12.0, 6.0]},
                    "cooperative": {"frame": "ee_link"},
                }
            )
    names = [a["name"] for a in agents]
    shift = np.array([0.5, 0.3] if kind == "ddr" else [0.05, 0.05, -0.05])
    graph: dict = {
        "leaders": [{"agent": names[0], "gain": 1.0, "target": (points[0] + shift).tolist()}]
    }
    if n >= 2:
        pairs = [(i, (i + 1) % n) for i in range(n)] if n >= 3 else [(0, 1)]
        graph["edges"] = [
            {
                "tail": names[i],
                "head": names[j],
                "weight": 1.0,
                "offset": (points[j] - points[i]).tolist(),
            }
            for i, j in pairs
        ]
    data: dict = {
        "name": f"{kind}_ring_{n}",
        "duration": duration,
        "control_rate": 100,
        "agents": agents,
        "graph": graph,
    }
    if kind == "ddr":
        data["avoidance"] = {
            "gain": 0.2,
            "influence_distance": 0.6,
            "safety_margin": 0.05,
            "steering_force": 5.0,
            "steering_rotation": 1.4,
        }
    return data


def _measure(kind: str, n: int, duration: float, batch: str = "auto", same: bool = False) -> dict:
    """One run in this process: wall time, real-time factor, what happened.

    ``same``: the same logging for every N (30 Hz, distances within the
    fields' reach only), so that the cost per agent compares across N.
    """
    data = _ring(kind, n, duration)
    if same:
        data["log_rate"] = 30
        if "avoidance" in data:
            data["avoidance"]["report_distance"] = 0.0
    scenario = scenario_from_dict(data)
    options = dataclasses.replace(scenario.options, batch=batch)
    start = time.perf_counter()
    result = simulate(scenario.agents, options, graph=scenario.graph, avoidance=scenario.avoidance)
    wall = time.perf_counter() - start
    simulated = float(result.t[-1])
    row = {
        "agents": n,
        "batch": batch,
        "logging": "30 Hz, distances within reach" if same else "defaults",
        "simulated_s": simulated,
        "wall_s": wall,
        "wall_per_simulated_s": wall / simulated,
        "realtime_factor": simulated / wall,
        "log_samples": int(result.t.size),
        "peak_rss_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
        "failure": result.failure,
        "leader_error_m": float(next(iter(result.team.leader_errors.values()))[-1]),
    }
    if result.avoidance is not None:
        closest = result.avoidance.closest
        row["closest_approach_m"] = None if closest is None else closest[0]
        row["below_safety_margin"] = bool(
            closest is not None and closest[0] < result.avoidance.safety_margin
        )
    return row


def _isolated(kind: str, n: int, duration: float, batch: str = "auto", same: bool = False) -> dict:
    """:func:`_measure` in a fresh interpreter (its own peak memory, nothing cached)."""
    output = subprocess.run(
        [sys.executable, __file__, "--one", kind, str(n), str(duration), batch, str(int(same))],
        check=True,
        capture_output=True,
        text=True,
    ).stdout
    return json.loads(output.strip().splitlines()[-1])


def _profile(kind: str, n: int, duration: float) -> dict:
    """Where the time of one run goes: cumulative time of the phases of a sampled step."""
    scenario = scenario_from_dict(_ring(kind, n, duration))
    profiler = cProfile.Profile()
    profiler.enable()
    simulate(scenario.agents, scenario.options, graph=scenario.graph, avoidance=scenario.avoidance)
    profiler.disable()
    stats = pstats.Stats(profiler).stats  # type: ignore[attr-defined]
    total = max(v[3] for v in stats.values())
    groups = ("batch.py", "arm_group.py", "groups.py")

    def cumulative(match) -> float:  # noqa: ANN001
        return sum(v[3] for k, v in stats.items() if match(k))

    phases = {
        "sensing (Avoidance.update: placement, filters, coal queries, repulsion sums)": (
            lambda k: k[0].endswith("avoidance.py") and k[2] == "update"
        ),
        "  of which coal narrow phase (CoalBackend.distance)": (
            lambda k: k[0].endswith("coal_.py") and k[2] == "distance"
        ),
        "plant (group.evaluate + group.dynamics, all RK4 stages)": (
            lambda k: k[0].endswith(groups) and k[2] in ("evaluate", "dynamics")
        ),
        "laws (group.inputs)": (lambda k: k[0].endswith(groups) and k[2] == "inputs"),
        "logs (_Recorder.record)": (lambda k: k[0].endswith("simulator.py") and k[2] == "record"),
        "Pinocchio wrappers (ArmGroup._coriolis, _gravity, _kinematics)": (
            lambda k: (
                k[0].endswith("arm_group.py") and k[2] in ("_coriolis", "_gravity", "_kinematics")
            )
        ),
    }
    out: dict = {"profiled_wall_s": round(total, 4)}
    for label, match in phases.items():
        cum = cumulative(match)
        if cum:
            out[label] = {"cumtime_s": round(cum, 4), "share": round(cum / total, 3)}
    return out


def _exponent(rows: list[dict], low: int, high: int) -> float:
    by_n = {row["agents"]: row["wall_per_simulated_s"] for row in rows}
    return float(np.log(by_n[high] / by_n[low]) / np.log(high / low))


def main() -> dict:
    """All the measurements (about 5 minutes on the 2-core machine)."""
    ddr = [_isolated("ddr", n, d) for n, d in ((1, 10.0), (10, 5.0), (100, 5.0), (1000, 5.0))]
    arms = [_isolated("arm", n, d) for n, d in ((1, 10.0), (10, 5.0), (100, 5.0))]
    per_agent = [
        _isolated("ddr", n, d, "never") for n, d in ((10, 5.0), (100, 1.0), (1000, 0.2))
    ] + [_isolated("arm", n, d, "never") for n, d in ((10, 5.0), (100, 1.0))]
    memory = _isolated("ddr", 1000, 60.0)
    # The batched engine alone, with the same logging at every N.
    same = [_isolated("ddr", n, d, "always", True) for n, d in ((10, 5.0), (100, 5.0), (1000, 5.0))]
    results = {
        "machine": {"cpu_count": os.cpu_count(), "python": platform.python_version()},
        "ddr_ring_apf_100hz": ddr,
        "arm3_ring_100hz": arms,
        "per_agent_path_for_comparison": per_agent,
        "memory_1000_ddr_60s": memory,
        "ddr_batched_same_logging": same,
        "ddr_batched_same_logging_exponent_10_to_1000": _exponent(same, 10, 1000),
        "ddr_growth_exponent_10_to_1000": _exponent(ddr, 10, 1000),
        "ddr_growth_exponent_100_to_1000": _exponent(ddr, 100, 1000),
        "arm3_growth_exponent_10_to_100": _exponent(arms, 10, 100),
        "profile_1000_ddr_1s": _profile("ddr", 1000, 1.0),
        "profile_100_arm3_1s": _profile("arm", 100, 1.0),
    }
    results["targets"] = {
        "ddr_1000_realtime": ddr[-1]["realtime_factor"] >= 1.0,
        "arm3_100_realtime": arms[-1]["realtime_factor"] >= 1.0,
        "growth_exponent_le_1.15": results["ddr_growth_exponent_10_to_1000"] <= 1.15
        and results["ddr_batched_same_logging_exponent_10_to_1000"] <= 1.15,
        "memory_1000_agents_60s_below_1GiB": memory["peak_rss_mib"] < 1024.0,
    }
    plot(results)
    return results


def plot(results: dict) -> None:
    """scaling.png from the numbers (``--plot`` redraws it from scaling.json)."""
    fig, ax = plt.subplots(figsize=(5.8, 4.0))
    per_agent = results["per_agent_path_for_comparison"]
    for rows, label, style in (
        (results["ddr_ring_apf_100hz"], "differential drives, ring + APF (batch: auto)", "o-"),
        (results["arm3_ring_100hz"], "arm3, ring (batch: auto)", "s-"),
        (
            [r for r in per_agent if "closest_approach_m" in r],
            "differential drives, per-agent path",
            "o:",
        ),
        ([r for r in per_agent if "closest_approach_m" not in r], "arm3, per-agent path", "s:"),
        (results["ddr_batched_same_logging"], "differential drives, batched, 30 Hz logs", "^-"),
    ):
        ax.loglog(
            [r["agents"] for r in rows],
            [r["wall_per_simulated_s"] for r in rows],
            style,
            label=label,
        )
    ax.axhline(1.0, color="k", linestyle="--", linewidth=0.8, label="real time")
    ax.set_xlabel("agents N")
    ax.set_ylabel("wall time per simulated second [s]")
    ax.set_title("nhpbc at team scale (100 Hz sampled control, one core)")
    ax.legend(loc="best", fontsize=7)
    fig.tight_layout()
    fig.savefig(ROOT / "benchmarks" / "results" / "scaling.png", dpi=120)
    plt.close(fig)


if __name__ == "__main__":
    if len(sys.argv) > 1 and sys.argv[1] == "--one":
        kind, n, duration = sys.argv[2], int(sys.argv[3]), float(sys.argv[4])
        batch = sys.argv[5] if len(sys.argv) > 5 else "auto"
        same = len(sys.argv) > 6 and sys.argv[6] == "1"
        print(json.dumps(_measure(kind, n, duration, batch, same)))
        sys.exit(0)
    if len(sys.argv) > 1 and sys.argv[1] == "--plot":
        plot(json.loads((ROOT / "benchmarks" / "results" / "scaling.json").read_text()))
        sys.exit(0)
    numbers = main()
    out = ROOT / "benchmarks" / "results" / "scaling.json"
    out.write_text(json.dumps(numbers, indent=2) + "\n")
    print(json.dumps(numbers, indent=2))
