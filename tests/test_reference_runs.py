"""Whole runs of every shipped scenario: nhpbc against the frozen reference.

Each scenario is built twice from the same dict: by the reference
(tests/reference/nhpbc_ref, a snapshot of commit 0cd28e1) on its per-agent
path (``integrator.batch: never``), and by ``nhpbc`` as shipped (its default
batching). Both are simulated to the same horizon and compared:

- the same agents and the same sample times;
- per agent q, ν, p̃, τ, H_d, V_d (and every other array of trajectory.npz,
  team and avoidance series included) to ``TOL``: element by element
  ``|new - ref| <= TOL * (1 + |ref|)``, NaN/inf in the same places; branch
  codes equal; the same mode switches (agent, guard, branches; time to ``TOL``);
- summary.json as ``nhpbc run`` writes it: every agent's status, the run's
  status and exit code, the closest approach (to ``TOL``), team consensus.

Crowd scenarios (avoidance among at least ``CROWD`` agents) are chaotic at
round-off, so there only the count of each status and the closest approach
(to ``CROWD_RTOL`` relative) are compared.

Horizons are cut (``HORIZONS``) so that the file runs in about a minute;
``NHPBC_FULL_REFERENCE=1`` runs every scenario over its full duration (the
crowd scenarios then take many minutes on the reference's per-agent path).
Measured times go to the "nhpbc measurements" section of the pytest summary.
"""

from __future__ import annotations

import os
import time
from collections import Counter
from typing import Any

import numpy as np
import pytest
from conftest import REPORT
from reference import adapters
from reference.adapters import NEW, REFERENCE, array_difference

#: Mixed absolute/relative tolerance of whole runs (module docstring).
TOL = 1e-9
#: Relative tolerance of the closest approach in crowd scenarios.
CROWD_RTOL = 1e-3
#: Avoidance among this many agents or more makes a crowd scenario.
CROWD = 8
#: Crowd scenarios by name (also found by the rule above).
CROWD_SCENARIOS = {"swap_8_ddr", "swarm_100_ddr"}
#: Continuous runs whose agents nhpbc batches and the reference did not: the
#: adaptive integrator turns the batch's last-digit rounding into differences
#: at its own tolerance (arms_crossing: 2.8e-8 at 0.25 s with rtol 1e-9), so
#: here nhpbc also steps every agent alone (the same methods, a batch of one)
#: and the batched evaluation is compared with the per-agent one at seeded
#: states in tests/test_arm_group.py and tests/test_families.py.
ONE_BY_ONE = {"arms_crossing"}
#: Scenarios that use keys the reference predates, so it cannot load them;
#: their outcomes are tested where the feature is (the reason is given).
NEWER_THAN_REFERENCE = {
    "cross_4_ddr": "avoidance.reciprocal and goal_force_limit (issue 13) are newer "
    "than the reference; tests/test_avoidance.py runs this scenario",
    "swap_8_ddr": "avoidance.reciprocal and goal_force_limit (issue 13) are newer "
    "than the reference; tests/test_avoidance_scenarios.py runs this scenario",
    "swarm_100_ddr": "avoidance.reciprocal and goal_force_limit (issue 13) are newer "
    "than the reference; benchmarks/crowd_peers.py runs this scenario",
}
#: Per-agent quantities compared by name on ``result.agents[name]``.
QUANTITIES = ("q", "nu", "p_t", "tau", "H_d", "V_d")
#: Horizon of the test run [s]; None: the scenario's full duration. A
#: scenario not listed runs ``DEFAULT_HORIZON``. Chosen so that a pair of
#: runs takes a few seconds here (2 shared cores); the times measured when
#: they were chosen are in the comments (reference + nhpbc, loading included).
HORIZONS: dict[str, float | None] = {
    "arm3_reach": None,  # 8 s, ~1.3 s
    "arms_crossing": 0.3,  # of 8 s: the coal distances make 0.5 s cost ~7 s
    "cart_pendulum_upright": None,  # 60 s, ~1.2 s
    "cross_4_ddr": 1.0,  # of 20 s; skipped (NEWER_THAN_REFERENCE)
    "ddr_formation": 1.0,  # of 40 s, ~4 s
    "diff_drive_urdf": None,  # 20 s, ~3.5 s
    "full_state": None,  # 20 s (the branch switch at ~12 s), ~1.3 s
    "knife_edge": None,  # 15 s, ~1.5 s
    "panda_reach": None,  # 6 s, ~3.5 s
    "paper_heterogeneous": 0.5,  # of 16 s, ~3 s
    "paper_single_robot": None,  # 20 s (PBSC switches), ~2.2 s
    "pvtol_arms_docking": 2.0,  # of 40 s, ~3.4 s
    "pvtol_hover": None,  # 20 s, ~2 s
    "swap_8_ddr": 3.0,  # of 60 s, ~5 s
    "swarm_100_ddr": 1.0,  # of 90 s, ~12 s (the reference steps 100 agents one by one)
    "ur5_reach": None,  # 6 s, ~2.7 s
    "valk2018_pendulums": 20.0,  # of 60 s, ~5 s
}
DEFAULT_HORIZON = 1.0
#: Scenarios whose run changed by design after the reference was frozen; nhpbc
#: runs them with that change undone (here: ``model.limits: false``), so the
#: comparison still checks the law and the simulator the reference had. The
#: change itself is tested where it is made (tests/test_actuator_limits.py).
DESIGN_CHANGES: dict[str, str] = {
    # Actuator limits on by default (issue 13, item 5): the URDF's effort and
    # velocity limits bind in these runs (measured at their full horizons:
    # arm3 0.26 s at saturation; the crowds saturate most of their first seconds).
    "arm3_reach": "arm3's URDF limits (50 N m, 2 rad/s on joint 1) bind for 0.26 s",
    "arms_crossing": "arm3's URDF limits bind within the first 0.2 s (avoidance torques)",
    "paper_heterogeneous": "the diff drives' URDF limits (2 N m, 20 rad/s) bind",
    "swap_8_ddr": "the diff drives' URDF limits (2 N m, 20 rad/s) bind",
    "swarm_100_ddr": "the diff drives' URDF limits (2 N m, 20 rad/s) bind",
}
#: trajectory.npz keys that only nhpbc writes (features the reference predates).
NEW_ARRAY_KEYS = ("saturated",)
FULL = os.environ.get("NHPBC_FULL_REFERENCE") == "1"

SCENARIOS = adapters.scenario_names()


def horizon(name: str, data: dict[str, Any]) -> float:
    """Simulated time of the test run of scenario ``name`` [s]."""
    duration = float(data["duration"])
    if FULL:
        return duration
    chosen = HORIZONS.get(name, DEFAULT_HORIZON)
    return duration if chosen is None else min(chosen, duration)


def is_crowd(name: str, data: dict[str, Any]) -> bool:
    """Avoidance among at least CROWD agents: chaotic at round-off."""
    avoidance = data.get("avoidance")
    enabled = isinstance(avoidance, dict) and avoidance.get("enabled", True)
    return name in CROWD_SCENARIOS or (bool(enabled) and len(data["agents"]) >= CROWD)


def closest_approach(summary: dict[str, Any]) -> dict[str, Any] | None:
    """summary.json's closest approach ({distance, pair, time}), None if none was logged."""
    entry = summary.get("avoidance")
    return None if entry is None else entry["min_distance"]


def compare_full(name: str, ref: Any, new: Any, ref_summary: dict, new_summary: dict) -> list[str]:
    """Every difference beyond TOL between two runs, one message each."""
    problems: list[str] = []

    def check(message: str | None) -> None:
        if message is not None:
            problems.append(message)

    t = ref.t
    for agent, ref_log in ref.agents.items():
        new_log = new.agents[agent]
        for quantity in QUANTITIES:
            check(
                array_difference(
                    getattr(ref_log, quantity),
                    getattr(new_log, quantity),
                    TOL,
                    f"{name}: agent '{agent}' {quantity}",
                    t,
                )
            )
        check(
            array_difference(
                np.asarray(ref_log.branch, dtype=np.int64),
                np.asarray(new_log.branch, dtype=np.int64),
                0.0,
                f"{name}: agent '{agent}' branch",
                t,
            )
        )
    # Everything else nhpbc run writes to trajectory.npz (p, residuals, z,
    # team and avoidance series).
    ref_arrays, new_arrays = REFERENCE.trajectory_arrays(ref), NEW.trajectory_arrays(new)
    new_arrays = {
        key: value
        for key, value in new_arrays.items()
        if key.rsplit("/", 1)[-1] not in NEW_ARRAY_KEYS
    }
    if set(ref_arrays) != set(new_arrays):
        problems.append(
            f"{name}: trajectory.npz keys differ: only in nhpbc "
            f"{sorted(set(new_arrays) - set(ref_arrays))}, only in the reference "
            f"{sorted(set(ref_arrays) - set(new_arrays))}"
        )
    for key in sorted(set(ref_arrays) & set(new_arrays)):
        if key == "t" or key.rsplit("/", 1)[-1] in {"q", "nu", "p_t", "tau", "Hd", "Vd", "branch"}:
            continue  # compared above
        series = t if np.ndim(ref_arrays[key]) >= 1 and len(ref_arrays[key]) == len(t) else None
        check(array_difference(ref_arrays[key], new_arrays[key], TOL, f"{name}: {key}", series))

    ref_events = [(e.agent, e.guard, e.branch_before, e.branch_after) for e in ref.events]
    new_events = [(e.agent, e.guard, e.branch_before, e.branch_after) for e in new.events]
    if ref_events != new_events:
        problems.append(f"{name}: mode switches differ: nhpbc {new_events}, reference {ref_events}")
    else:
        check(
            array_difference(
                [e.time for e in ref.events],
                [e.time for e in new.events],
                TOL,
                f"{name}: switch times of {[e[0] for e in ref_events]}",
            )
        )
    if (ref.failure is None) != (new.failure is None):
        problems.append(f"{name}: failure {new.failure!r}, reference {ref.failure!r}")

    for agent, entry in ref_summary["agents"].items():
        status = new_summary["agents"][agent]["status"]
        if status != entry["status"]:
            problems.append(
                f"{name}: agent '{agent}' status '{status}', reference '{entry['status']}'"
            )
    for key in ("status", "exit_code"):
        if new_summary[key] != ref_summary[key]:
            problems.append(f"{name}: run {key} {new_summary[key]!r}, ref {ref_summary[key]!r}")
    ref_closest, new_closest = closest_approach(ref_summary), closest_approach(new_summary)
    if (ref_closest is None) != (new_closest is None):
        problems.append(f"{name}: closest approach {new_closest}, reference {ref_closest}")
    elif ref_closest is not None and new_closest is not None:
        if sorted(ref_closest["pair"]) != sorted(new_closest["pair"]):
            problems.append(
                f"{name}: closest pair {new_closest['pair']}, reference {ref_closest['pair']}"
            )
        check(
            array_difference(
                ref_closest["distance"], new_closest["distance"], TOL, f"{name}: closest approach"
            )
        )
    if "team" in ref_summary or "team" in new_summary:
        ref_team, new_team = ref_summary.get("team") or {}, new_summary.get("team") or {}
        if ref_team.get("consensus") != new_team.get("consensus"):
            problems.append(
                f"{name}: team consensus {new_team.get('consensus')}, "
                f"reference {ref_team.get('consensus')}"
            )
    return problems


def compare_crowd(name: str, ref: Any, new: Any, ref_summary: dict, new_summary: dict) -> list[str]:
    """Crowd runs: the count of each status and the closest approach (to CROWD_RTOL)."""
    problems: list[str] = []
    ref_counts = Counter(e["status"] for e in ref_summary["agents"].values())
    new_counts = Counter(e["status"] for e in new_summary["agents"].values())
    if ref_counts != new_counts:
        problems.append(
            f"{name}: status counts {dict(sorted(new_counts.items()))}, "
            f"reference {dict(sorted(ref_counts.items()))}"
        )
    ref_closest, new_closest = closest_approach(ref_summary), closest_approach(new_summary)
    if (ref_closest is None) != (new_closest is None):
        problems.append(f"{name}: closest approach {new_closest}, reference {ref_closest}")
    elif ref_closest is not None and new_closest is not None:
        d_ref, d_new = float(ref_closest["distance"]), float(new_closest["distance"])
        if abs(d_new - d_ref) > CROWD_RTOL * abs(d_ref):
            problems.append(
                f"{name}: closest approach {d_new:.6g} m ({'--'.join(new_closest['pair'])} at "
                f"t = {new_closest['time']:.4g} s), reference {d_ref:.6g} m "
                f"({'--'.join(ref_closest['pair'])} at t = {ref_closest['time']:.4g} s): "
                f"differs by {abs(d_new - d_ref):.3e} > {CROWD_RTOL:g} relative"
            )
    if (ref.failure is None) != (new.failure is None):
        problems.append(f"{name}: failure {new.failure!r}, reference {ref.failure!r}")
    return problems


def test_every_listed_horizon_names_a_shipped_scenario():
    assert sorted(set(HORIZONS) - set(SCENARIOS)) == []
    assert sorted(set(DESIGN_CHANGES) - set(SCENARIOS)) == []
    assert CROWD_SCENARIOS <= set(SCENARIOS)


@pytest.mark.parametrize("name", SCENARIOS, ids=SCENARIOS)
def test_run_matches_reference(name):
    if name in NEWER_THAN_REFERENCE:
        pytest.skip(NEWER_THAN_REFERENCE[name])
    data = adapters.scenario_data(name)
    full_duration = float(data["duration"])
    data["duration"] = horizon(name, data)
    crowd = is_crowd(name, data)
    if name in ONE_BY_ONE:
        data = adapters.reference_data(data)

    start = time.perf_counter()
    if name in DESIGN_CHANGES:
        ref_scenario, new_scenario = adapters.load_pair_as_reference(data)
    else:
        ref_scenario, new_scenario = adapters.load_pair(data)
    loaded = time.perf_counter()
    ref = REFERENCE.simulate(ref_scenario)
    ref_done = time.perf_counter()
    new = NEW.simulate(new_scenario)
    new_done = time.perf_counter()
    ref_summary = REFERENCE.summarize(ref_scenario, ref)
    new_summary = NEW.summarize(new_scenario, new)
    if crowd:
        counts = Counter(e["status"] for e in ref_summary["agents"].values())
        closest = closest_approach(ref_summary)
        seen = f"crowd: {dict(sorted(counts.items()))}, closest approach " + (
            "none logged" if closest is None else f"{closest['distance']:.4g} m"
        )
    else:
        largest = max(
            (
                adapters.largest_difference(getattr(log, q), getattr(new.agents[agent], q))
                for agent, log in ref.agents.items()
                for q in QUANTITIES
                if agent in new.agents
            ),
            default=0.0,
        )
        seen = f"{len(ref.events)} switches, largest |difference| {largest:.3g}"
    line = (
        f"reference run {name}: {data['duration']:g} of {full_duration:g} s ({seen}): "
        f"reference {ref_done - loaded:.2f} s, nhpbc {new_done - ref_done:.2f} s, "
        f"pair with loading {time.perf_counter() - start:.2f} s"
    )
    REPORT.append(line)
    print(line)

    assert list(new.agents) == list(ref.agents), "the runs have different agents"
    assert len(new.t) == len(ref.t), f"{len(new.t)} samples, reference {len(ref.t)}"
    message = array_difference(ref.t, new.t, 1e-12, f"{name}: sample times")
    assert message is None, message

    compare = compare_crowd if crowd else compare_full
    problems = compare(name, ref, new, ref_summary, new_summary)
    shown = problems[:20] + ([f"... and {len(problems) - 20} more"] if len(problems) > 20 else [])
    assert not problems, "nhpbc differs from the reference:\n" + "\n".join(shown)
