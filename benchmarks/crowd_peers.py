"""nhpbc against ORCA → unicycle on the shipped crowd scenarios (issue 13, item 4).

For each of swap_8_ddr, cross_4_ddr and swarm_100_ddr, the same starts,
goals, horizon, tolerance and safety margin are run two ways:

- **nhpbc**: the scenario file as shipped (its law, its fields), through
  :func:`nhpbc.simulation.simulate`;
- **ORCA → unicycle**: reciprocal velocity obstacles (van den Berg et al.
  2011, from the PyPI package ``pyrvo``, the ``bench`` extra) pick a planar
  velocity for every robot (the disc about the tracked point that holds the
  robot's footprint, inflated by half the safety margin), and each robot
  tracks it as a unicycle, exactly
  at a point 0.05 m ahead of its axle (the near-identity transform: forward
  speed and turn rate from the point's velocity), clipped at the diff
  drive's limits (1 m/s and 5 rad/s from the URDF's 20 rad/s wheel
  speed). The unicycle is kinematic; its poses are checked with nhpbc's
  own distance layer on the same URDF geometry, so both columns measure
  closest approach and collisions alike.

Two bugs of the first version of this baseline, fixed (issue 13): the
preferred velocity steered the tracked point, 5 cm ahead of the axle, to the
goal, while arrival is measured at the axle, so every robot ended 5 cm short
of a 2 cm tolerance (0 of 8 and 0 of 4 arrived); and the disc was the
geometry's 3-D bounding radius about the axle plus the look-ahead (0.383 m +
0.025 m), wider than half the 0.767 m between neighbouring swarm goals, so
parked robots pushed each other off their goals (19 of 100). The preferred
velocity is now computed from the axle's error, and the disc is the planar
footprint's about the tracked point (0.266 m + 0.025 m).

The nhpbc column runs the shipped files, whose avoidance is the reciprocal
reference of docs/theory.md §10.11 (our own ORCA inside the IDA-PBC law).

Reported per run: robots arrived (within the scenario's position tolerance
at the end), the time at which the last of them came within tolerance for
good, robots that reached the tolerance at some time and when the last did
(first reached), the closest approach over the run (and the pair), collisions, wall
time. ORCA is a baseline here, not part of nhpbc.

Run ``python benchmarks/crowd_peers.py`` (writes
benchmarks/results/crowd_peers.json and docs/img/crowd_peers.png);
``--only swap_8_ddr`` runs one scenario, ``--plot`` redraws from the json.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from nhpbc.collision.avoidance import AgentRows  # noqa: E402
from nhpbc.collision.reciprocal import footprint_radius  # noqa: E402
from nhpbc.io import load_scenario  # noqa: E402
from nhpbc.simulation import simulate  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results" / "crowd_peers.json"
FIGURE = ROOT / "docs" / "img" / "crowd_peers.png"
SCENARIOS = ("swap_8_ddr", "cross_4_ddr", "swarm_100_ddr")

#: Unicycle limits of urdf/diff_drive: 20 rad/s wheels of radius 0.05 m, half track 0.2 m.
MAX_SPEED = 1.0  # [m/s]
MAX_TURN = 5.0  # [rad/s]
#: The tracked point's distance ahead of the axle [m].
LOOKAHEAD = 0.05
#: ORCA's settings: neighbour distance [m], neighbours, time horizon [s].
NEIGHBOUR_DISTANCE, NEIGHBOURS, HORIZON = 3.0, 10, 2.0
#: Preferred speed min(MAX_SPEED, distance / SLOWDOWN): slowing down within a metre [s].
SLOWDOWN = 1.0
#: Size of the random perturbation of preferred velocities [m/s] and its seed.
PERTURBATION, SEED = 1e-2, 13
#: ORCA's step [s] (velocities are chosen at this rate; the unicycle integrates at the scenario's).
ORCA_STEP = 0.05


def arrival_time(t: np.ndarray, error: np.ndarray, tolerance: float) -> float | None:
    """First time after which ``error`` stays within ``tolerance`` (None: not at the end)."""
    outside = np.flatnonzero(error > tolerance)
    if outside.size == 0:
        return float(t[0])
    last = int(outside[-1])
    return float(t[last + 1]) if last + 1 < t.size else None


def _summary(
    names: list[str],
    t: np.ndarray,
    errors: np.ndarray,
    tolerance: float,
    closest: tuple[float, str, str, float] | None,
    collided: set[tuple[str, str]],
    wall: float,
    margin: float,
) -> dict:
    times = [arrival_time(t, errors[:, i], tolerance) for i in range(len(names))]
    arrived = [x for x in times if x is not None]
    inside = errors <= tolerance
    reached = [float(t[np.argmax(inside[:, i])]) for i in range(len(names)) if inside[:, i].any()]
    return {
        "robots": len(names),
        "arrived": len(arrived),
        "reached": len(reached),
        "all_first_reached_s": max(reached) if len(reached) == len(names) else None,
        "all_arrived_s": max(arrived) if len(arrived) == len(names) else None,
        "last_arrival_s": max(arrived) if arrived else None,
        "closest_approach_m": None if closest is None else closest[0],
        "closest_pair": None if closest is None else [closest[1], closest[2]],
        "closest_time_s": None if closest is None else closest[3],
        "below_safety_margin": bool(closest is not None and closest[0] < margin),
        "collisions": len(collided),
        "wall_s": wall,
        "simulated_s": float(t[-1]),
    }


def run_nhpbc(name: str) -> dict:
    """The scenario as shipped."""
    scenario = load_scenario(ROOT / "scenarios" / f"{name}.yaml")
    start = time.perf_counter()
    result = simulate(scenario.agents, scenario.options, avoidance=scenario.avoidance)
    wall = time.perf_counter() - start
    names = [a.name for a in scenario.agents]
    errors = np.column_stack(
        [
            np.linalg.norm(result.agents[n].q[:, :2] - a.controller.goal_s, axis=1)
            for n, a in zip(names, scenario.agents, strict=True)
        ]
    )
    avoidance = result.avoidance
    collided = {pair for pair, (d, _) in avoidance.pair_minimum.items() if d < 0.0}
    out = _summary(
        names,
        result.t,
        errors,
        scenario.tolerances.position,
        avoidance.closest,
        collided,
        wall,
        scenario.avoidance.safety_margin,
    )
    out["failure"] = result.failure
    return out


def run_orca(name: str) -> dict:
    """ORCA velocities tracked by kinematic unicycles, distances by nhpbc (module docstring)."""
    import pyrvo

    scenario = load_scenario(ROOT / "scenarios" / f"{name}.yaml")
    avoidance = scenario.avoidance
    margin = avoidance.safety_margin
    names = [a.name for a in scenario.agents]
    count = len(names)
    q = np.array([a.initial.q for a in scenario.spec.agents], dtype=float)
    goals = np.array([a.controller.goal_s for a in scenario.agents], dtype=float)
    # The disc about the tracked point that holds the footprint, plus half the
    # margin. (Taking the geometry's 3-D bounding radius about the axle plus
    # LOOKAHEAD, 0.383 m, made the discs of neighbouring swarm goals, 0.767 m
    # apart, overlap: parked robots pushed each other off their goals.)
    footprint = max(footprint_radius(g, (LOOKAHEAD, 0.0)) for g in avoidance.geometries)
    period = 1.0 / float(scenario.options.control_rate or 100)
    duration = scenario.options.duration
    simulator = pyrvo.RVOSimulator(
        ORCA_STEP,
        NEIGHBOUR_DISTANCE,
        NEIGHBOURS,
        HORIZON,
        HORIZON,
        footprint + 0.5 * margin,
        MAX_SPEED,
    )
    for i in range(count):
        simulator.add_agent((float(q[i, 0]), float(q[i, 1])))
    tolerance = scenario.tolerances.position
    log_every = max(1, int(round(0.05 / period)))
    steps = int(round(duration / period))
    orca_every = max(1, int(round(ORCA_STEP / period)))
    times, errors = [], []
    velocity = np.zeros((count, 2))
    wanted = np.zeros((count, 2))
    closest: tuple[float, str, str, float] | None = None
    collided: set[tuple[str, str]] = set()
    rng = np.random.default_rng(SEED)
    start = time.perf_counter()
    for step in range(steps + 1):
        t = step * period
        if step % orca_every == 0:
            point = q[:, :2] + LOOKAHEAD * np.column_stack([np.cos(q[:, 2]), np.sin(q[:, 2])])
            for i in range(count):
                simulator.set_agent_position(i, (float(point[i, 0]), float(point[i, 1])))
                simulator.set_agent_velocity(i, (float(velocity[i, 0]), float(velocity[i, 1])))
                # The goal is the axle's (the scenario's s*, where arrival is
                # measured), not the tracked point's: steering the point to
                # s* leaves the axle LOOKAHEAD short of it, outside a 2 cm
                # tolerance for ever (the bug that gave ORCA 0/8 and 0/4).
                # Commanding the point's velocity from the axle's error,
                # ṗ = v_pref(s* - s), puts the point at s* + LOOKAHEAD·heading
                # at rest: the axle on the goal.
                to_goal = goals[i] - q[i, :2]
                distance = float(np.linalg.norm(to_goal))
                speed = min(MAX_SPEED, distance / SLOWDOWN)
                pref = to_goal / distance * speed if distance > 1e-9 else np.zeros(2)
                # RVO2's own examples perturb the preferred velocity a little,
                # or perfectly symmetric crowds stop (ORCA's LP has a
                # symmetric optimum at zero velocity).
                angle, size = rng.uniform(0.0, 2.0 * math.pi), rng.uniform(0.0, PERTURBATION)
                pref = pref + size * np.array([math.cos(angle), math.sin(angle)])
                simulator.set_agent_pref_velocity(i, (float(pref[0]), float(pref[1])))
            simulator.do_step()
            wanted = np.array([simulator.get_agent_velocity(i).to_tuple() for i in range(count)])
        if step % log_every == 0 or step == steps:
            times.append(t)
            errors.append(np.linalg.norm(q[:, :2] - goals, axis=1))
            contacts = avoidance.sense(AgentRows(q, [3] * count))
            for c in contacts:
                if closest is None or c.distance < closest[0]:
                    closest = (float(c.distance), names[c.a], names[c.b], t)
                if c.distance < 0.0:
                    collided.add((names[c.a], names[c.b]))
        if step == steps:
            break
        # The unicycle tracks ORCA's velocity at the point LOOKAHEAD ahead of
        # its axle exactly (the near-identity transform of unicycle control),
        # up to the speed and turn-rate limits.
        c, s_ = np.cos(q[:, 2]), np.sin(q[:, 2])
        forward = np.clip(c * wanted[:, 0] + s_ * wanted[:, 1], -MAX_SPEED, MAX_SPEED)
        turn = np.clip((-s_ * wanted[:, 0] + c * wanted[:, 1]) / LOOKAHEAD, -MAX_TURN, MAX_TURN)
        q[:, 0] += period * forward * c
        q[:, 1] += period * forward * s_
        q[:, 2] += period * turn
        c, s_ = np.cos(q[:, 2]), np.sin(q[:, 2])
        velocity = np.column_stack(
            [forward * c - LOOKAHEAD * turn * s_, forward * s_ + LOOKAHEAD * turn * c]
        )
    wall = time.perf_counter() - start
    return _summary(
        names,
        np.array(times),
        np.array(errors),
        tolerance,
        closest,
        collided,
        wall,
        margin,
    )


def plot(results: dict) -> None:
    """crowd_peers.png: arrived and time until all arrived, side by side."""
    names = [n for n in SCENARIOS if n in results["scenarios"]]
    fig, axes = plt.subplots(1, 3, figsize=(11, 3.4))
    x = np.arange(len(names))
    for offset, peer, colour in ((-0.2, "nhpbc", "tab:blue"), (0.2, "orca_unicycle", "tab:orange")):
        rows = [results["scenarios"][n][peer] for n in names]
        axes[0].bar(
            x + offset, [r["arrived"] / r["robots"] for r in rows], 0.4, label=peer, color=colour
        )
        axes[1].bar(
            x + offset,
            [
                r["all_arrived_s"] if r["all_arrived_s"] is not None else r["simulated_s"]
                for r in rows
            ],
            0.4,
            color=colour,
            hatch=None,
        )
        for xi, r in zip(x + offset, rows, strict=True):
            if r["all_arrived_s"] is None:
                axes[1].text(xi, r["simulated_s"], "not all", ha="center", va="bottom", fontsize=7)
        axes[2].bar(x + offset, [r["closest_approach_m"] or 0.0 for r in rows], 0.4, color=colour)
    margin = 0.05
    axes[2].axhline(margin, color="k", linestyle="--", linewidth=0.8, label="safety margin")
    axes[0].set_ylabel("arrived (fraction)")
    axes[1].set_ylabel("time until all arrived [s]")
    axes[2].set_ylabel("closest approach [m]")
    for ax in axes:
        ax.set_xticks(x, names, fontsize=8)
    axes[0].legend(fontsize=8)
    axes[2].legend(fontsize=8)
    fig.suptitle("nhpbc vs ORCA → unicycle on the shipped crowd scenarios", fontsize=10)
    fig.tight_layout()
    FIGURE.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(FIGURE, dpi=110)
    plt.close(fig)


def main(argv: list[str]) -> int:
    """Run the comparison (or redraw the figure)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--only", choices=SCENARIOS, action="append")
    parser.add_argument("--peer", choices=("nhpbc", "orca_unicycle"), action="append")
    parser.add_argument("--plot", action="store_true")
    args = parser.parse_args(argv)
    results = json.loads(RESULTS.read_text()) if RESULTS.exists() else {"scenarios": {}}
    if not args.plot:
        for name in args.only or SCENARIOS:
            for peer in args.peer or ("nhpbc", "orca_unicycle"):
                row = run_nhpbc(name) if peer == "nhpbc" else run_orca(name)
                print(name, peer, json.dumps(row), flush=True)
                # Merge into the file as it is now (other runs may have written it).
                results = json.loads(RESULTS.read_text()) if RESULTS.exists() else {}
                results.setdefault("scenarios", {}).setdefault(name, {})[peer] = row
                RESULTS.write_text(json.dumps(results, indent=2) + "\n")
        results["settings"] = {
            "orca": {
                "package": "pyrvo 0.4.3",
                "step_s": ORCA_STEP,
                "neighbour_distance_m": NEIGHBOUR_DISTANCE,
                "neighbours": NEIGHBOURS,
                "time_horizon_s": HORIZON,
                "radius": "planar footprint disc of the diff drive about the tracked point "
                "(0.266 m) + half the safety margin",
                "max_speed_m_s": MAX_SPEED,
                "preferred_speed": "min(max speed, distance to goal / 1 s)",
                "preferred_velocity_perturbation_m_s": PERTURBATION,
                "seed": SEED,
            },
            "baseline_fixes": "preferred velocity from the axle's error (was the tracked "
            "point's, which left every axle 5 cm short of the goal); disc = planar footprint "
            "about the tracked point (was 3-D bounding radius about the axle + look-ahead)",
            "unicycle": {
                "max_speed_m_s": MAX_SPEED,
                "max_turn_rad_s": MAX_TURN,
                "tracked_point_ahead_m": LOOKAHEAD,
            },
        }
        RESULTS.write_text(json.dumps(results, indent=2) + "\n")
    if all(
        "nhpbc" in results["scenarios"].get(n, {}) and "orca_unicycle" in results["scenarios"][n]
        for n in SCENARIOS
    ):
        plot(results)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
