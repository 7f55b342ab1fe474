"""benchmarks/compare_tools.py: python-control and Drake reproduce nhpbc's closed loop.

Short horizon (2 s). Each comparison also checks that the run did something
(the robot moved, the switch fired) and that the tolerance can tell a wrong
law from the right one.
"""

import importlib.util
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
TOL = 1e-7  # final-state agreement [m, rad, kg m/s]; observed ~1e-11 at rtol 1e-9
SWITCH_TOL = 1e-7  # switch-time agreement [s]


def _load_benchmark():
    spec = importlib.util.spec_from_file_location(
        "compare_tools", ROOT / "benchmarks" / "compare_tools.py"
    )
    module = importlib.util.module_from_spec(spec)
    sys.modules["compare_tools"] = module  # dataclasses look the module up
    spec.loader.exec_module(module)
    return module


bench = _load_benchmark()


@pytest.fixture(scope="module")
def paper():
    case = bench.load_case("paper", duration=2.0)
    return case, bench.run_nhpbc(case)


@pytest.fixture(scope="module")
def switching():
    # Wide thresholds so that branch 1 → 2 happens inside the 2 s horizon.
    case = bench.load_case(
        "switch",
        duration=2.0,
        goal_r=0.0,
        switch={"position_threshold": 2.0, "velocity_threshold": 2.0},
    )
    return case, bench.run_nhpbc(case)


def test_reference_runs_are_not_trivial(paper, switching):
    case, run = paper
    assert run.t_final == pytest.approx(2.0)
    assert np.linalg.norm(run.x_final[:2] - case.x0[:2]) > 1.0  # the robot moved
    assert run.switch_times == []  # θ free: branch 1 only
    _, run = switching
    assert len(run.switch_times) == 1 and 0.0 < run.switch_times[0] < 2.0


def test_hand_written_law_matches_nhpbc_law_pointwise(paper):
    case, _ = paper
    model, controller = case.agent.model, case.agent.controller
    eq = bench.Equations(case)
    rng = np.random.default_rng(3)
    mode = controller.initial_mode(0.0, model.reduce(case.x0[:3], case.x0[3:]))
    for _ in range(20):
        x = np.concatenate(
            [rng.uniform(0, 5, 2), rng.uniform(-np.pi, np.pi, 1), rng.normal(size=2)]
        )
        state = model.reduce(x[:3], x[3:])
        tau = controller.compute_input(state, mode)
        np.testing.assert_allclose(eq.law(x, 1), tau, rtol=1e-12, atol=1e-12)
        qdot, p_t_dot = model.dynamics(state, tau)
        np.testing.assert_allclose(
            eq.plant(x, tau), np.concatenate([qdot, p_t_dot]), rtol=1e-12, atol=1e-12
        )


@pytest.mark.parametrize(
    "variant", ["closed_loop_numpy", "interconnect_numpy", "closed_loop_nhpbc"]
)
def test_python_control_final_state_matches_nhpbc(paper, variant):
    pytest.importorskip("control")
    case, reference = paper
    run = bench.run_control(case, variant)
    assert run.t_final == pytest.approx(reference.t_final)
    np.testing.assert_allclose(run.x_final, reference.x_final, rtol=0.0, atol=TOL)


@pytest.mark.parametrize("variant", ["closed_loop_numpy", "closed_loop_nhpbc"])
def test_python_control_piecewise_switch_matches_nhpbc(switching, variant):
    pytest.importorskip("control")
    case, reference = switching
    run = bench.run_control(case, variant)
    assert len(run.switch_times) == 1
    assert run.switch_times[0] == pytest.approx(reference.switch_times[0], abs=SWITCH_TOL)
    np.testing.assert_allclose(run.x_final, reference.x_final, rtol=0.0, atol=TOL)


def test_tolerance_catches_a_wrong_law(paper):
    # 1 % more damping must already be visible: the comparison is not vacuous.
    pytest.importorskip("control")
    case, reference = paper
    wrong = replace(case, B=case.B * 1.01)
    run = bench.run_control(wrong, "closed_loop_numpy")
    assert np.max(np.abs(run.x_final - reference.x_final)) > 100 * TOL


@pytest.mark.parametrize("integrator", ["runge_kutta3", "runge_kutta5"])
def test_drake_final_state_matches_nhpbc(paper, switching, integrator):
    pytest.importorskip("pydrake")
    for case, reference in (paper, switching):
        run = bench.run_drake(case, integrator)
        assert run.t_final == pytest.approx(reference.t_final)
        assert len(run.switch_times) == len(reference.switch_times)
        np.testing.assert_allclose(run.switch_times, reference.switch_times, atol=SWITCH_TOL)
        np.testing.assert_allclose(run.x_final, reference.x_final, rtol=0.0, atol=TOL)
