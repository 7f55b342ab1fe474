"""Speed at team scale (issue: batched evaluation): wall time per simulated second vs N.

Rings of N differential drives (urdf/diff_drive, so that avoidance has real
geometry) with ring consensus and APF avoidance at 100 Hz sampled control,
N = 1, 10, 100, 1000; rings of N arm3 manipulators with ring consensus at
100 Hz, N = 1, 10, 100. Each run is short (the horizon shrinks with N so the
benchmark finishes); the cost per simulated second is what is compared. Peak
memory is the process's maximum resident set size after each run. Writes
benchmarks/results/scaling.json and benchmarks/results/scaling.png.

Targets (issue): 1000 wheeled robots and 100 arms ≥ 1× real time on one
core; growth exponent ≤ 1.15 from N = 10 to 1000.
"""

from __future__ import annotations

import json
import resource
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


def _measure(kind: str, n: int, duration: float) -> dict:
    scenario = scenario_from_dict(_ring(kind, n, duration))
    start = time.perf_counter()
    result = simulate(
        scenario.agents, scenario.options, graph=scenario.graph, avoidance=scenario.avoidance
    )
    wall = time.perf_counter() - start
    simulated = float(result.t[-1])
    return {
        "agents": n,
        "simulated_s": simulated,
        "wall_s": wall,
        "wall_per_simulated_s": wall / simulated,
        "realtime_factor": simulated / wall,
        "peak_rss_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
        "failure": result.failure,
    }


def _exponent(rows: list[dict], low: int, high: int) -> float:
    by_n = {row["agents"]: row["wall_per_simulated_s"] for row in rows}
    return float(np.log(by_n[high] / by_n[low]) / np.log(high / low))


def main() -> dict:
    ddr = [_measure("ddr", n, d) for n, d in ((1, 2.0), (10, 1.0), (100, 0.5), (1000, 0.1))]
    arms = [_measure("arm", n, d) for n, d in ((1, 2.0), (10, 1.0), (100, 0.2))]
    results = {
        "ddr_ring_apf_100hz": ddr,
        "arm3_ring_100hz": arms,
        "ddr_growth_exponent_10_to_1000": _exponent(ddr, 10, 1000),
        "arm3_growth_exponent_10_to_100": _exponent(arms, 10, 100),
        "targets": {
            "ddr_1000_realtime": ddr[-1]["realtime_factor"] >= 1.0,
            "arm3_100_realtime": arms[-1]["realtime_factor"] >= 1.0,
            "growth_exponent_le_1.15": _exponent(ddr, 10, 1000) <= 1.15,
        },
    }
    fig, ax = plt.subplots(figsize=(5.5, 3.8))
    for rows, label in ((ddr, "differential drives, ring + APF"), (arms, "arm3, ring")):
        ax.loglog(
            [r["agents"] for r in rows],
            [r["wall_per_simulated_s"] for r in rows],
            "o-",
            label=label,
        )
    ax.axhline(1.0, color="k", linestyle=":", label="real time")
    ax.set_xlabel("agents N")
    ax.set_ylabel("wall time per simulated second [s]")
    ax.set_title("nhpbc at team scale (100 Hz sampled control)")
    ax.legend(loc="best", fontsize=8)
    fig.tight_layout()
    fig.savefig(ROOT / "benchmarks" / "results" / "scaling.png", dpi=120)
    plt.close(fig)
    return results


if __name__ == "__main__":
    numbers = main()
    out = ROOT / "benchmarks" / "results" / "scaling.json"
    out.write_text(json.dumps(numbers, indent=2) + "\n")
    print(json.dumps(numbers, indent=2))
