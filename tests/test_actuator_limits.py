"""Actuator limits (nhpbc.models.actuator_limits): the interval, its power, and runs.

The physical claims of docs/theory.md ("Actuator limits"), each checked so
that it could fail: the interval on both sides of its corners; a cut motoring
torque never adds power; along the saturated closed loop dH_d/dt equals
-wᵀ B w + (F̃ᵀ w)ᵀ (τ - τ_law) (finite differences) and is ≤ 0 unless a
braking torque was cut; in runs the limits bind and hold.
"""

from __future__ import annotations

import copy
from pathlib import Path

import numpy as np
import pytest

from nhpbc import simulate
from nhpbc.exceptions import ConfigurationError
from nhpbc.io.results import trajectory_arrays
from nhpbc.io.scenario import scenario_from_dict
from nhpbc.models.actuator_limits import ActuatorLimits, input_bounds, saturate
from nhpbc.simulation.analysis import Tolerances, summarize

ROOT = Path(__file__).resolve().parents[1]
KNEE = 0.9


def test_interval_at_its_corners_on_both_sides():
    effort, velocity = np.array([2.0]), np.array([20.0])
    eps = 1e-9
    for speed, upper in [
        (0.0, 2.0),
        (KNEE * 20.0 - eps, 2.0),  # full torque up to the knee
        (KNEE * 20.0 + 0.1, 2.0 * (1.0 - (KNEE * 20.0 + 0.1) / 20.0) / (1.0 - KNEE)),
        (20.0, 0.0),  # no motoring at the limit
        ((2.0 - KNEE) * 20.0, -2.0),  # full braking beyond it
        (100.0, -2.0),
    ]:
        for sign in (1.0, -1.0):
            lower, up = input_bounds(np.array([sign * speed]), effort, velocity, KNEE)
            if sign > 0:
                assert np.isclose(up[0], upper) and lower[0] == -2.0
            else:
                assert np.isclose(lower[0], -upper) and up[0] == 2.0
    # Without a velocity limit: |τ| ≤ τ̄ at any speed.
    lower, upper = input_bounds(np.array([1e6]), effort, np.array([np.inf]))
    assert (lower[0], upper[0]) == (-2.0, 2.0)


def test_interval_is_continuous_in_the_speed():
    y = np.linspace(-50.0, 50.0, 200001)
    lower, upper = input_bounds(y, np.array(2.0), np.array(20.0), KNEE)
    # Lipschitz with constant τ̄ / ((1 - κ) ω̄) = 1 N m per rad/s: no jumps, at 0 either.
    step = y[1] - y[0]
    assert np.max(np.abs(np.diff(upper))) <= 1.0 * step * (1 + 1e-9)
    assert np.max(np.abs(np.diff(lower))) <= 1.0 * step * (1 + 1e-9)


def test_cut_motoring_never_adds_power_cut_braking_is_bounded():
    rng = np.random.default_rng(7)
    count, m = 20000, 2
    tau = rng.normal(0.0, 4.0, (count, m))
    y = rng.normal(0.0, 25.0, (count, m))
    effort, velocity = np.array([2.0, 1.5]), np.array([20.0, 15.0])
    applied, bound = saturate(tau, y, effort, velocity, KNEE)
    delta = applied - tau
    power = y * delta  # per input
    braking_cut = (tau * np.sign(y) < -effort) & (delta != 0.0)
    assert np.all(power[~braking_cut] <= 1e-12)
    assert np.all(
        power[braking_cut] <= np.abs(y[braking_cut]) * (np.abs(tau) - effort)[braking_cut]
    )
    assert np.any(braking_cut) and np.any(~braking_cut & (delta != 0.0))  # both cases occur
    assert np.all(np.abs(applied) <= effort + 1e-12)
    assert np.array_equal(bound, np.any(delta != 0.0, axis=1))


def _drive_data(limits, q0=(0.0, 0.0, 0.3), duration=10.0, goal=(4.0, 1.0)):
    return {
        "name": "limits",
        "duration": duration,
        "control_rate": 100,
        "log_rate": 100,
        "agents": [
            {
                "name": "r",
                "model": {
                    "type": "urdf_wheeled",
                    "urdf": "urdf/diff_drive/diff_drive.urdf",
                    "limits": limits,
                },
                "initial": {"q": list(q0)},
                "controller": {
                    "type": "pcd_ida_pbc",
                    "goal": {"s": list(goal)},
                    "Q_s": 4.0,
                    "Q_r": 0.2,
                    "reduced_damping": [8.0, 3.0],
                },
            }
        ],
    }


def _scenario(limits, **kwargs):
    return scenario_from_dict(copy.deepcopy(_drive_data(limits, **kwargs)), ROOT)


def test_urdf_limits_are_read_in_input_order():
    agent = _scenario(True).agents[0]
    assert agent.limits is not None
    assert agent.limits.effort.tolist() == [2.0, 2.0]  # urdf/diff_drive <limit effort="2.0">
    assert agent.limits.velocity.tolist() == [20.0, 20.0]
    assert _scenario(False).agents[0].limits is None
    mixed = _scenario({"effort": [1.0, 0.5]}).agents[0].limits
    assert mixed.effort.tolist() == [1.0, 0.5] and mixed.velocity.tolist() == [20.0, 20.0]


def test_energy_rate_of_the_saturated_loop_by_finite_differences():
    """dH_d/dt = -wᵀBw + (F̃ᵀw)ᵀ(τ - τ_law) at seeded states; ≤ 0 unless braking was cut."""
    agent = _scenario({"effort": 0.3, "velocity": 8.0}).agents[0]
    model, law, limits = agent.model, agent.controller, agent.limits
    rng = np.random.default_rng(3)
    seen = {"motoring": 0, "braking": 0}
    for _ in range(40):
        q = np.array([*rng.uniform(-3, 3, 2), rng.uniform(-np.pi, np.pi)])
        p_t = rng.normal(0.0, [3.0, 0.3])
        state = model.reduce(q, p_t)
        mode = law.initial_mode(0.0, state)
        tau = law.compute_input(state, mode)
        y = state.F_t.T @ state.nu
        applied, _ = saturate(tau, y, limits.effort, limits.velocity, limits.knee)
        qdot, p_t_dot = model.dynamics(state, applied)

        def H_d(s, q=q, p_t=p_t, qdot=qdot, p_t_dot=p_t_dot, mode=mode):
            return float(
                law.compute_energy(model.reduce(q + s * qdot, p_t + s * p_t_dot), mode).H_d
            )

        h = 1e-6
        rate = (H_d(h) - H_d(-h)) / (2 * h)
        w = law.desired_kinetic(state).w
        B = law.reduced_damping(state)
        delta = applied - tau
        expected = -w @ B @ w + (state.F_t.T @ w) @ delta
        assert rate == pytest.approx(expected, abs=1e-5 * (1 + abs(expected)))
        braking_cut = np.any((tau * np.sign(y) < -limits.effort) & (delta != 0.0))
        if np.any(delta != 0.0):
            seen["braking" if braking_cut else "motoring"] += 1
        if not braking_cut:
            assert rate <= 1e-7
    assert seen["motoring"] > 0 and seen["braking"] > 0  # both cases were exercised


def test_limits_bind_and_hold_in_a_run():
    """From 4 m the wheels would reach 29 rad/s; limited they stay near 20 rad/s, and τ ≤ τ̄."""
    runs = {}
    for limits in (False, True):
        scenario = _scenario(limits)
        result = simulate(scenario.agents, scenario.options)
        entry = summarize(scenario.agents, result, 10.0, Tolerances())["agents"]["r"]
        runs[limits] = (scenario, result, entry)
    free_scenario, free, free_entry = runs[False]
    state = free_scenario.agents[0].model.reduce(free.agents["r"].q, free.agents["r"].p_t)
    free_speed = np.abs(np.einsum("nrm,nr->nm", state.F_t, free.agents["r"].nu)).max()
    assert free_speed > 25.0  # the limit would bind
    assert "actuator_limits" not in free_entry
    _, result, entry = runs[True]
    limits = entry["actuator_limits"]
    assert max(limits["max_actuator_speed"]) <= 20.0 * 1.02  # ZOH at 100 Hz: within 2 %
    assert max(limits["max_abs_tau"]) <= 2.0
    assert limits["time_at_saturation"] > 0.5 and limits["source"] == "urdf"
    assert entry["status"] == "converged"
    saturated = trajectory_arrays(result)["r/saturated"]
    assert saturated.dtype == bool and saturated.any() and not saturated[-1]


def test_tight_effort_binds_and_energy_does_not_rise_while_only_motoring_is_cut():
    scenario = _scenario({"effort": 0.2})
    result = simulate(scenario.agents, scenario.options)
    log = result.agents["r"]
    assert np.max(np.abs(log.tau)) == pytest.approx(0.2)
    law, model = scenario.agents[0].controller, scenario.agents[0].model
    state = model.reduce(log.q, log.p_t)
    y = np.einsum("nrm,nr->nm", state.F_t, log.nu)
    # The law's τ at each sample, to tell motoring cuts from braking cuts.
    commanded = np.array(
        [
            law.compute_input(model.reduce(q, p), law.initial_mode(0.0, model.reduce(q, p)))
            for q, p in zip(log.q, log.p_t, strict=True)
        ]
    )
    braking_cut = np.any((commanded * np.sign(y) < -0.2) & log.saturated[:, None], axis=1)
    motoring_only = log.saturated & ~braking_cut
    assert motoring_only.sum() > 20
    rises = np.diff(log.H_d)
    # Sample intervals that start with only motoring cut: H_d does not rise
    # (beyond the ZOH error the unlimited run also shows: 3.1e-5 J).
    assert np.max(rises[motoring_only[:-1]]) <= 1e-4


@pytest.mark.parametrize(
    ("limits", "field"),
    [
        ({"effort": -1.0}, "limits.effort"),
        ({"effort": [1.0, 2.0, 3.0]}, "limits.effort"),
        ({"effort": 1.0, "velocity": "fast"}, "limits.velocity"),
        ({"effort": 1.0, "knee": 1.0}, "limits.knee"),
    ],
)
def test_bad_limits_name_the_field(limits, field):
    with pytest.raises(ConfigurationError, match=rf"agents\[0\]\.model\.{field}"):
        _scenario(limits)


def test_velocity_without_effort_is_refused():
    data = _drive_data(False)
    data["agents"][0]["model"] = {"type": "differential_drive", "limits": {"velocity": 10.0}}
    with pytest.raises(ConfigurationError, match=r"agents\[0\]\.model\.limits\.velocity"):
        scenario_from_dict(data, ROOT)
    with pytest.raises(ConfigurationError, match="positive"):
        ActuatorLimits(np.array([1.0, 0.0]), np.array([np.inf, np.inf]))


def test_cli_run_reports_saturation(tmp_path):
    """`nhpbc run`: actuator_limits in summary.json, the saturated column, the figure."""
    import json

    import yaml

    from nhpbc.cli import main

    data = _drive_data(True, duration=3.0)
    data["agents"][0]["model"]["urdf"] = str(ROOT / "urdf/diff_drive/diff_drive.urdf")
    path = tmp_path / "limited.yaml"
    path.write_text(yaml.safe_dump(data), encoding="utf-8")
    out = tmp_path / "out"
    assert main(["run", str(path), "-o", str(out), "--quiet"]) in (0, 1)
    entry = json.loads((out / "summary.json").read_text(encoding="utf-8"))["agents"]["r"]
    assert entry["actuator_limits"]["time_at_saturation"] > 0.5
    assert entry["actuator_limits"]["effort"] == [2.0, 2.0]
    assert np.load(out / "trajectory.npz")["r/saturated"].any()
    assert (out / "figures" / "saturation.png").is_file()


@pytest.mark.parametrize("rate", [None, 50])
def test_limits_of_a_hand_written_model_in_every_path(rate):
    """YAML limits on a built-in model: batched and alone, continuous or sampled, the same run."""
    drive = {"type": "differential_drive", "limits": {"effort": 0.05, "velocity": 30.0}}
    law = {"type": "pcd_ida_pbc", "Q_s": 1.0, "Q_r": 0.5, "reduced_damping": [2.0, 1.0]}
    paths = {}
    for batch in ("auto", "never"):
        data = {
            "name": "hand_limits",
            "duration": 2.0,
            "log_rate": 20,
            "integrator": {"batch": batch},
            "agents": [
                {
                    "name": f"r{i}",
                    "model": drive,
                    "initial": {"q": [0.0, 0.5 * i, 0.2]},
                    "controller": {**law, "goal": {"s": [3.0, 0.5 * i]}},
                }
                for i in range(2)
            ],
        }
        if rate is not None:
            data["control_rate"] = rate
        scenario = scenario_from_dict(data)
        result = simulate(scenario.agents, scenario.options)
        for name in ("r0", "r1"):
            log = result.agents[name]
            assert np.max(np.abs(log.tau)) <= 0.05 + 1e-12
            assert log.saturated is not None and log.saturated.any()
        paths[batch] = np.concatenate([result.agents[n].q for n in ("r0", "r1")])
    # Continuous runs agree to the integrator's tolerance, sampled ones to round-off.
    assert np.max(np.abs(paths["auto"] - paths["never"])) < (1e-6 if rate is None else 1e-12)
