"""Shipped avoidance scenarios, full length: safe and converged, and unsafe without avoidance."""

import json

import pytest
import yaml
from conftest import REPORT, SCENARIOS

from nhpbc.cli import main


def _copy(name, tmp_path, **changes):
    data = yaml.safe_load((SCENARIOS / name).read_text())
    for agent in data["agents"]:
        urdf = agent["model"].get("urdf")
        if urdf is not None and not urdf.startswith("/"):
            agent["model"]["urdf"] = str((SCENARIOS / urdf).resolve())
    for key, value in changes.items():
        if key == "avoidance":
            data["avoidance"].update(value)
        else:
            data[key] = value
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data))
    return path


def _run(path, out):
    code = main(["run", str(path), "-o", str(out), "--quiet", "--no-figures", "--no-scene"])
    return code, json.loads((out / "summary.json").read_text())


def test_arms_crossing_converges_above_the_safety_margin(tmp_path):
    code, summary = _run(SCENARIOS / "arms_crossing.yaml", tmp_path / "on")
    assert code == 0
    assert {e["status"] for e in summary["agents"].values()} == {"converged"}
    entry = summary["avoidance"]
    assert entry["safe"] and entry["min_distance"]["distance"] > entry["safety_margin"]
    REPORT.append(f"arms_crossing: closest approach {entry['min_distance']['distance']:.4f} m")


def test_arms_crossing_without_avoidance_collides_and_says_so(tmp_path):
    path = _copy("arms_crossing.yaml", tmp_path, avoidance={"enabled": False})
    code, summary = _run(path, tmp_path / "off")
    assert code == 1
    assert summary["avoidance"]["collided"] and not summary["avoidance"]["safe"]
    assert {e["status"] for e in summary["agents"].values()} == {"collided"}
    assert summary["avoidance"]["collisions"][0]["distance"] < 0.0


def test_swap_8_ddr_stays_above_the_safety_margin_and_reports_honestly(tmp_path):
    """The crowd is chaotic at round-off (docs/known_limits.md): which robots arrive
    changes with the order of floating-point operations, so the test holds what
    must hold whatever the round-off: nobody comes within the safety margin,
    and the exit code says whether every robot arrived."""
    code, summary = _run(SCENARIOS / "swap_8_ddr.yaml", tmp_path / "on")
    statuses = [e["status"] for e in summary["agents"].values()]
    assert set(statuses) <= {"converged", "unfinished", "stalled", "deadlock"}
    assert code == (0 if set(statuses) == {"converged"} else 1)
    entry = summary["avoidance"]
    assert entry["safe"] and entry["min_distance"]["distance"] > entry["safety_margin"]
    REPORT.append(
        f"swap_8_ddr: {statuses.count('converged')}/8 converged, closest approach "
        f"{entry['min_distance']['distance']:.4f} m "
        f"({'--'.join(entry['min_distance']['pair'])} at {entry['min_distance']['time']:.2f} s)"
    )


def test_swap_8_ddr_without_avoidance_collides_and_says_so(tmp_path):
    path = _copy("swap_8_ddr.yaml", tmp_path, avoidance={"enabled": False}, duration=5.0)
    code, summary = _run(path, tmp_path / "off")
    assert code == 1
    entry = summary["avoidance"]
    assert entry["collided"] and not entry["safe"] and entry["reacting"] == []
    collided = [n for n, e in summary["agents"].items() if e["status"] == "collided"]
    assert len(collided) >= 2
    REPORT.append(
        f"swap_8_ddr without avoidance: {len(collided)} robots collided, deepest "
        f"{min(c['distance'] for c in entry['collisions']):.3f} m"
    )


_PVTOL_PAIR = """
name: pvtol_pair
duration: 20.0
log_rate: 50
avoidance:
  enabled: {enabled}
  gain: 0.05
  influence_distance: 0.4
  safety_margin: 0.02
  agents:
    a: {{geometry: {{urdf: {urdf}, joints: [x_joint, z_joint, pitch_joint]}}}}
    b: {{geometry: {{urdf: {urdf}, joints: [x_joint, z_joint, pitch_joint]}}}}
agents:
  - name: a
    model: {{type: pvtol, gravity: 9.81, epsilon: 0.1}}
    initial: {{q: [-1.5, 0.0, 0.0]}}
    controller: {{type: pvtol_ida_pbc, goal: {{z: [1.5, 0.05]}}, K_z: 1.0, K_d: 2.0, k1: 2.0}}
  - name: b
    model: {{type: pvtol, gravity: 9.81, epsilon: 0.1}}
    initial: {{q: [1.5, 0.05, 0.0]}}
    controller: {{type: pvtol_ida_pbc, goal: {{z: [-1.5, 0.0]}}, K_z: 1.0, K_d: 2.0, k1: 2.0}}
"""


@pytest.mark.parametrize("enabled", [True, False])
def test_two_pvtols_swap_through_matched_repulsion(enabled, tmp_path):
    """Underactuated agents: only the matched part of the field acts, and it suffices here."""
    urdf = SCENARIOS.parent / "urdf" / "pvtol" / "pvtol.urdf"
    path = tmp_path / "pair.yaml"
    path.write_text(_PVTOL_PAIR.format(enabled=str(enabled).lower(), urdf=urdf))
    code, summary = _run(path, tmp_path / "out")
    entry = summary["avoidance"]
    statuses = {e["status"] for e in summary["agents"].values()}
    if enabled:
        assert code == 0 and statuses == {"converged"}
        assert entry["safe"] and entry["min_distance"]["distance"] > 0.02
        # The field is not matched: the logged potential matching residual shows it.
        assert max(e["matching_residual_max"] for e in summary["agents"].values()) > 1e-6
        REPORT.append(
            f"two PVTOLs swapping: converged, closest approach "
            f"{entry['min_distance']['distance']:.4f} m"
        )
    else:
        assert code == 1 and entry["collided"] and "collided" in statuses


def test_exactly_symmetric_swap_stays_bounded_and_safe_with_the_steering_limit():
    """Every robot on the circle exactly, heading straight through the centre.

    With the parameters of swap_8_ddr and no steering limit, this start
    chattered in the jam, collided at 14.5 s and diverged (docs/theory.md
    §10.6); with ``steering_limit: auto`` nothing may diverge, collide or come
    within the safety margin over the same 16 s."""
    import numpy as np

    data = yaml.safe_load((SCENARIOS / "swap_8_ddr.yaml").read_text())
    for k, agent in enumerate(data["agents"]):
        angle = 2.0 * np.pi * k / 8
        start = 2.5 * np.array([np.cos(angle), np.sin(angle)])
        heading = np.arctan2(-start[1], -start[0])
        agent["initial"]["q"] = [float(start[0]), float(start[1]), float(heading)]
        agent["controller"] = dict(agent["controller"], goal={"s": (-start).tolist()})
        agent["model"]["urdf"] = str((SCENARIOS / agent["model"]["urdf"]).resolve())
    # The potential-field design swap_8_ddr shipped before the reciprocal
    # reference (docs/theory.md §10.5-10.6), with the steering limit.
    data["avoidance"] = {
        "gain": 0.3,
        "influence_distance": 0.8,
        "safety_margin": 0.05,
        "steering_force": 20.0,
        "steering_rotation": 1.4,
        "steering_limit": "auto",
    }
    for agent in data["agents"]:
        law = {k: v for k, v in agent["controller"].items() if k != "goal_force_limit"}
        law.update(Q_s=4.0, Q_r=0.2, reduced_damping=[8.0, 3.0])
        law["stall_escape"] = {"velocity_threshold": 0.01}
        agent["controller"] = law
    data["duration"] = 16.0
    from nhpbc.io import scenario_from_dict
    from nhpbc.simulation import simulate

    scenario = scenario_from_dict(data)
    result = simulate(scenario.agents, scenario.options, avoidance=scenario.avoidance)
    assert result.failure is None
    closest = result.avoidance.closest
    assert closest[0] > data["avoidance"]["safety_margin"], closest
    REPORT.append(
        f"exactly symmetric swap of 8, steering_limit auto, 16 s: closest approach "
        f"{closest[0]:.3f} m ({closest[1]}--{closest[2]} at {closest[3]:.2f} s)"
    )
