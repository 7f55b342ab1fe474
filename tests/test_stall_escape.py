"""The re-aim remedy as the default of ``pcd_ida_pbc``: hard starts arrive, no dead band.

The starts below are from the basin map (benchmarks/stall_basin.py, paper
gains): inside ρ_c = √(B_r / (Q_r Q_s B_s)) = 2.14 m, at rest; under the
paper's law (``stall_escape: false``) each comes to rest abeam of the goal,
0.42–1.09 m short. With the default law every one ends within the position
tolerance and is reported ``converged``.
"""

from __future__ import annotations

import copy

import numpy as np
import pytest

from nhpbc import simulate
from nhpbc.controllers import StallEscape
from nhpbc.exceptions import ConfigurationError
from nhpbc.io.scenario import scenario_from_dict
from nhpbc.simulation.analysis import Tolerances, summarize

#: (x, y, θ) starts that stall under the paper's law, with their distance to (4, 4).
HARD_STARTS = {
    "abeam_side": (3.25, 4.0, 0.785),  # 0.75 m, heading 45° off the goal: stops 0.52 m short
    "nearly_facing": (2.5, 3.25, 0.785),  # 1.68 m, heading 18° off: stops 0.42 m short
    "near_rho_c": (2.5, 2.5, 0.0),  # 2.12 m (0.99 ρ_c): stops 1.09 m short
}
GAINS = {"Q_s": 4.892, "Q_r": 0.01922, "reduced_damping": [4.588, 1.974]}


def _data(escape: object, duration: float, tolerance: float = 0.01) -> dict:
    law: dict = {"type": "pcd_ida_pbc", "goal": {"s": [4.0, 4.0], "r": None}, **GAINS}
    if escape is not None:
        law["stall_escape"] = escape
    return {
        "name": "hard_starts",
        "duration": duration,
        "log_rate": 10,
        "integrator": {"method": "DOP853", "rtol": 1e-9, "atol": 1e-11},
        "tolerances": {"position": tolerance},
        "agents": [
            {
                "name": name,
                "model": {"type": "differential_drive", "mass": 1.0, "inertia": 1.0},
                "initial": {"q": list(q0)},
                "controller": copy.deepcopy(law),
            }
            for name, q0 in HARD_STARTS.items()
        ],
    }


def _run(escape: object, duration: float) -> tuple[dict, object]:
    scenario = scenario_from_dict(_data(escape, duration))
    result = simulate(scenario.agents, scenario.options)
    tol = scenario.tolerances
    tolerances = Tolerances(position=tol.position, rest_speed=tol.rest_speed)
    return summarize(scenario.agents, result, duration, tolerances)["agents"], result


@pytest.fixture(scope="module")
def default_run():
    return _run(None, 30.0)  # no stall_escape key: the default law


def test_hard_starts_stall_under_the_papers_law():
    entries, _ = _run(False, 30.0)
    for name, entry in entries.items():
        assert entry["status"] == "stalled", name
        assert entry["stall"]["abeam"], name
        assert 0.3 < entry["position_error"] < 2.14, name  # at rest inside ρ_c


def test_hard_starts_converge_with_the_default_law(default_run):
    entries, result = default_run
    for name, entry in entries.items():
        assert entry["status"] == "converged", (name, entry["position_error"])
        assert entry["position_error"] <= 0.01
        reaims = [s for s in entry["switches"] if s["guard"] == "stall"]
        assert 1 <= len(reaims) <= 3, (name, entry["switches"])
        assert entry["Hd_max_increase"] <= 1e-8 * entry["Hd_initial"]  # inside each mode


def test_stall_test_follows_the_tolerances():
    scenario = scenario_from_dict(_data(True, 1.0, tolerance=0.04))
    escape = scenario.agents[0].controller.stall_escape
    assert escape.min_distance == pytest.approx(0.02)  # half of tolerances.position
    assert escape.velocity_threshold == pytest.approx(1e-3)  # tolerances.rest_speed
    # Both sides of the dead-band boundary.
    StallEscape.for_tolerances(0.01, 1e-3, min_distance=0.01 - 1e-9)
    with pytest.raises(ConfigurationError, match="min_distance"):
        StallEscape.for_tolerances(0.01, 1e-3, min_distance=0.01)


def test_no_dead_band_between_min_distance_and_tolerance():
    """A robot at rest abeam of its goal between min_distance and the tolerance converges.

    Started at rest exactly abeam 8 mm from the goal (inside the 1 cm tolerance,
    outside the 5 mm min_distance): it is re-aimed and ends converged. The old
    default (min_distance 2 cm) left such a robot where it was.
    """
    data = _data(None, 20.0)
    data["agents"] = [dict(data["agents"][0], name="r", initial={"q": [4.0, 4.0 - 0.008, 0.0]})]
    scenario = scenario_from_dict(data)
    result = simulate(scenario.agents, scenario.options)
    entry = summarize(scenario.agents, result, 20.0, Tolerances())["agents"]["r"]
    assert entry["switches"][0]["guard"] == "stall"
    assert entry["status"] == "converged" and entry["position_error"] < 0.005
    assert np.isclose(result.t[-1], 20.0)


def test_reaim_ends_only_once_the_storage_has_fallen():
    """Guard `aligned` needs W ≤ κ W_s (docs/theory.md §6.3), both sides of it."""
    from nhpbc import PcdController
    from nhpbc.models import DifferentialDriveModel, DifferentialDriveParameters

    model = DifferentialDriveModel(DifferentialDriveParameters(mass=1.0, inertia=1.0))
    escape = StallEscape.for_tolerances(0.01, 1e-3)
    law = PcdController(model, goal_s=[4.0, 4.0], stall_escape=escape, **GAINS)
    gamma = GAINS["Q_r"] * GAINS["Q_s"] * (1 - escape.abeam_threshold**2)
    kappa = (1 + gamma / 2) / (1 + gamma)
    assert law._reaim_contraction == pytest.approx(kappa)
    # The stall speed σ d keeps the drift during a re-aim below γ d / (8 (1 + γ)²).
    B_s, M_s = GAINS["reduced_damping"][0], 1.0
    assert law._stall_rate == pytest.approx(gamma * B_s / (8 * (1 + gamma) ** 2 * M_s))
    near = 0.002 / law._stall_rate  # where σ d = 2e-3 > velocity_threshold 1e-3: no effect
    for d, speed, fires in [(1.0, 0.9e-3, True), (near, 0.9e-3, True), (0.006, 0.9e-3, False)]:
        state = model.reduce(np.array([4.0, 4.0 - d, 0.0]), np.array([speed, 0.0]))
        guard = law.compute_guards(0.0, state, law.initial_mode(0.0, state))[1]
        assert (guard > 0) == fires, (d, guard)
    stalled = model.reduce(np.array([4.0, 3.0, 0.0]), np.zeros(2))  # abeam, at rest, 1 m away
    mode = law.initial_mode(0.0, stalled)
    assert law.compute_guards(0.0, stalled, mode)[1] > 0
    reaim = law.transition(0.0, stalled, mode, 1)
    W_s = float(reaim.level)
    assert W_s == pytest.approx(0.5 * GAINS["Q_s"] * 1.0 * (1 + GAINS["Q_r"] * GAINS["Q_s"]))
    aim = float(reaim.aim[0])
    # Turned to the aim and at rest: W = V_ds = W_s / (1 + Q_r Q_s) < κ W_s: it may end.
    aligned = model.reduce(np.array([4.0, 3.0, aim]), np.zeros(2))
    assert law.compute_guards(0.0, aligned, reaim)[2] > 0
    # Turned and slow to turn, but rolling: W above κ W_s, so it may not end yet;
    # the earlier exit (aligned and slow) would have let it.
    speed = np.sqrt(2 * (kappa * W_s - 0.5 * GAINS["Q_s"]) / 1.0) * 1.05
    rolling = model.reduce(np.array([4.0, 3.0, aim]), np.array([speed, 0.0]))
    guards = law.compute_guards(0.0, rolling, reaim)
    assert guards[2] < 0
    assert law._storage(rolling) > kappa * W_s
    slower = model.reduce(np.array([4.0, 3.0, aim]), np.array([speed / 1.05 * 0.95, 0.0]))
    assert law.compute_guards(0.0, slower, reaim)[2] > 0
