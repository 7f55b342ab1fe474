"""Seeded randomized crossings: 50 scenarios, 2 to 10 robots, zero collisions, zero deadlocks.

Random starts, goals and headings in a square whose side grows with the team,
every straight path likely to cross others. The robots use the crowd method
of the shipped crowd scenarios (docs/theory.md §10.11: the goal force turned
toward a reciprocal-collision-avoidance velocity, Khatib's field kept near
contact). The test demands that nobody collides, nobody comes within the
safety margin, nothing diverges and nobody ends in a deadlock; robots still
manoeuvring at the horizon (`unfinished`) or `stalled` at the spurious
equilibria of the paper's potential (docs/theory.md §6.1) are counted and
shown in the terminal summary, not hidden. With the potential-field settings
this file used before (steering rotation 1.4 rad, η 0.2, ρ₀ 0.6 m) the same
50 crossings ended with 10 robots in a deadlock.
"""

from collections import Counter
from pathlib import Path

import numpy as np
from conftest import REPORT

from nhpbc.io import scenario_from_dict
from nhpbc.simulation import simulate
from nhpbc.simulation.analysis import Tolerances, summarize

ROOT = Path(__file__).resolve().parents[1]
DDR = str(ROOT / "urdf" / "diff_drive" / "diff_drive.urdf")
COUNT, SEED, DURATION = 50, 2026, 10.0

#: Avoidance: the reciprocal reference (tie-break 0.5 rad, as swap_8_ddr), Khatib's field
#: near contact.
AVOIDANCE = {
    "gain": 0.05,
    "influence_distance": 0.3,
    "safety_margin": 0.05,
    "report_distance": 1.0,
    "reciprocal": {"tank": 100.0, "tie_break": 0.5},
}
#: The proposed law with a capped goal force and a stiff translation (as the crowd scenarios).
LAW = {
    "type": "pcd_ida_pbc",
    "Q_s": 48.0,
    "Q_r": 0.05,
    "goal_force_limit": 43.2,
    "reduced_damping": [48.0, 3.0],
    "stall_escape": {"velocity_threshold": 0.01, "weight": 10.0},
}


def _points(rng, n, side, spacing):
    """n points in the square, pairwise at least ``spacing`` apart (rejection sampling)."""
    points = []
    while len(points) < n:
        p = rng.uniform(-side / 2, side / 2, 2)
        if all(np.linalg.norm(p - other) >= spacing for other in points):
            points.append(p)
    return points


def _scenario(rng, index):
    n = int(rng.integers(2, 11))
    side = 2.0 + 0.5 * n
    starts = _points(rng, n, side, 0.9)
    goals = _points(rng, n, side, 0.9)
    agents = []
    for i, (start, goal) in enumerate(zip(starts, goals, strict=True)):
        agents.append(
            {
                "name": f"r{i}",
                "model": {"type": "urdf_wheeled", "urdf": DDR},
                "initial": {
                    "q": [float(start[0]), float(start[1]), float(rng.uniform(-np.pi, np.pi))]
                },
                "controller": dict(LAW, goal={"s": [float(goal[0]), float(goal[1])]}),
            }
        )
    return {
        "name": f"crossing_{index}",
        "duration": DURATION,
        "control_rate": 100,
        "log_rate": 10,
        "integrator": {"substeps": 1},
        "tolerances": {"position": 0.02, "rest_speed": 0.01},
        "avoidance": AVOIDANCE,
        "agents": agents,
    }


def test_randomized_crossings_never_collide_nor_deadlock():
    rng = np.random.default_rng(SEED)
    statuses: Counter = Counter()
    closest = np.inf
    robots = 0
    for index in range(COUNT):
        data = _scenario(rng, index)
        scenario = scenario_from_dict(data)
        result = simulate(scenario.agents, scenario.options, avoidance=scenario.avoidance)
        summary = summarize(
            scenario.agents, result, DURATION, Tolerances(position=0.02, rest_speed=0.01)
        )
        robots += len(scenario.agents)
        for name, entry in summary["agents"].items():
            statuses[entry["status"]] += 1
            assert entry["status"] not in ("collided", "diverged", "deadlock"), (
                index,
                name,
                entry["status"],
            )
        assert not summary["avoidance"]["collided"], index
        if summary["avoidance"]["min_distance"] is not None:
            closest = min(closest, summary["avoidance"]["min_distance"]["distance"])
    assert closest > AVOIDANCE["safety_margin"]
    REPORT.append(
        f"randomized crossings: {COUNT} scenarios, {robots} robots, closest approach "
        f"{closest:.3f} m, statuses {dict(sorted(statuses.items()))} "
        f"(deadlocks: {statuses.get('deadlock', 0)})"
    )
