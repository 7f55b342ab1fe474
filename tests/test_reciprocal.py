"""Reciprocal velocity obstacles and the shaped reference (nhpbc/collision/reciprocal.py).

The linear program against an independent solver (scipy's SLSQP) on seeded
random crowds, the half-planes' meaning (every safe velocity keeps a pair of
discs apart over the horizon), the tie-break's side, the shaped reference
against finite differences of the potential it claims to be the gradient of,
a run of the exactly symmetric crossing, and bad input.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import minimize

from nhpbc.collision.reciprocal import (
    HalfPlanes,
    ReciprocalShaping,
    half_planes,
    safe_velocity,
)

ROOT = Path(__file__).resolve().parents[1]
DDR = str(ROOT / "urdf" / "diff_drive" / "diff_drive.urdf")


def _crowd(rng: np.random.Generator, count: int) -> tuple[np.ndarray, ...]:
    position = rng.uniform(-3.0, 3.0, (count, 2))
    velocity = rng.uniform(-1.0, 1.0, (count, 2))
    preferred = rng.uniform(-1.5, 1.5, (count, 2))
    return position, velocity, preferred


def _violation(lines: HalfPlanes, i: int, v: np.ndarray) -> np.ndarray:
    """det(d, p - v) of agent i's active lines at v (> 0: violated)."""
    d = lines.direction[i][lines.active[i]]
    p = lines.point[i][lines.active[i]]
    return d[:, 0] * (p[:, 1] - v[1]) - d[:, 1] * (p[:, 0] - v[0])


def test_safe_velocity_is_the_optimum_of_the_program():
    """Where the half-planes meet: feasible, and as close to v_pref as SLSQP gets (seeded)."""
    rng = np.random.default_rng(7)
    checked = 0
    for _ in range(40):
        count = int(rng.integers(2, 9))
        position, velocity, preferred = _crowd(rng, count)
        lines = half_planes(position, velocity, np.full(count, 0.3), 2.0, 0.1, 3.0, 10)
        vmax = np.full(count, 1.0)
        v = safe_velocity(lines, preferred, vmax)
        for i in range(count):
            constraints = [
                {"type": "ineq", "fun": lambda x, i=i, L=lines: -_violation(L, i, x)},
                {"type": "ineq", "fun": lambda x: 1.0 - x @ x},
            ]
            best = None
            for start in (np.zeros(2), v[i], 0.5 * preferred[i]):
                r = minimize(
                    lambda x, p=preferred[i]: np.sum((x - p) ** 2),
                    start,
                    constraints=constraints,
                    method="SLSQP",
                    options={"ftol": 1e-12, "maxiter": 200},
                )
                feasible = np.all(_violation(lines, i, r.x) <= 1e-7) and r.x @ r.x <= 1 + 1e-7
                if feasible and (best is None or r.fun < best.fun):
                    best = r
            if best is None:
                continue  # infeasible program: the relaxed optimum, tested below
            assert np.all(_violation(lines, i, v[i]) <= 1e-9)
            assert v[i] @ v[i] <= 1.0 + 1e-9
            assert np.sum((v[i] - preferred[i]) ** 2) <= best.fun + 1e-6
            checked += 1
    assert checked > 100


def test_infeasible_programs_violate_the_worst_line_least():
    """Discs boxed in from all sides: v minimises the largest violation (bisection's δ)."""
    angles = np.linspace(0.0, 2.0 * np.pi, 7)[:-1]
    position = np.vstack([[0.0, 0.0], 0.55 * np.column_stack([np.cos(angles), np.sin(angles)])])
    velocity = -0.5 * position  # everyone closing in on the centre
    lines = half_planes(position, velocity, np.full(7, 0.3), 2.0, 0.1, 3.0, 10)
    v = safe_velocity(lines, np.array([[1.0, 0.0]] * 7), np.full(7, 1.0))
    worst = np.max(_violation(lines, 0, v[0]))
    assert worst > 0.0  # the program is infeasible for the centre disc
    for trial in np.random.default_rng(3).uniform(-1.0, 1.0, (400, 2)):
        if trial @ trial <= 1.0:
            assert np.max(_violation(lines, 0, trial)) >= worst - 1e-6


def test_reciprocal_velocities_keep_two_discs_apart():
    """Two discs that both take a safe velocity do not collide within the horizon (seeded)."""
    rng = np.random.default_rng(11)
    for _ in range(200):
        position = rng.uniform(-2.0, 2.0, (2, 2))
        if np.linalg.norm(position[1] - position[0]) <= 0.65:
            continue
        velocity = rng.uniform(-1.0, 1.0, (2, 2))
        lines = half_planes(position, velocity, np.full(2, 0.3), 2.0, 0.1, 5.0, 4)
        v = safe_velocity(lines, rng.uniform(-1.0, 1.0, (2, 2)), np.full(2, 1.5))
        t = np.linspace(0.0, 2.0, 201)[:, None]
        gap = np.linalg.norm((position[1] - position[0]) + t * (v[1] - v[0]), axis=1)
        assert np.min(gap) >= 0.6 - 1e-6


def _shaping(goal, tie_break=0.3, damping=8.0, weight=4.0, limit=7.2):
    from nhpbc.batching import stack
    from nhpbc.potentials import CappedQuadraticPotential

    goal = np.asarray(goal, dtype=float)
    potentials = [CappedQuadraticPotential(weight * np.eye(2), g, range(2), 3, limit) for g in goal]
    count = len(goal)
    return ReciprocalShaping(
        np.arange(count),
        stack(potentials),
        np.full(count, damping),
        np.full(count, limit),
        np.full(count, 0.3),
        np.zeros((count, 2)),
        np.arange(count),
        2.0,
        3.0,
        10,
        tie_break,
        0.01,
    )


def _q(position):
    return np.column_stack([position, np.zeros(len(position))])


def test_exactly_head_on_pair_passes_on_the_right():
    """Exactly symmetric head-on: both turn right, the symmetry kept; β turns them further."""
    position = np.array([[-1.4, 0.0], [1.4, 0.0]])  # within the 3 m range
    velocity = np.array([[0.8, 0.0, 0.0], [-0.8, 0.0, 0.0]])  # q̇ = (ẋ, ẏ, θ̇)
    goal = np.array([[5.0, 0.0], [-5.0, 0.0]])
    _, v = _shaping(goal).compute_shaping(_q(position), velocity)
    # Right of travel: -y for the one going +x, +y for the one going -x.
    assert v[0, 1] < -0.05 and v[1, 1] > 0.05
    np.testing.assert_allclose(v[0], -v[1], atol=1e-12)  # the symmetry is kept, not broken
    # Without the tie-break ORCA's own convention (the right leg where the
    # relative velocity points at the other's centre) already picks the right.
    _, v0 = _shaping(goal, tie_break=0.0).compute_shaping(_q(position), velocity)
    assert v0[0, 1] < 0.0 and v0[1, 1] > 0.0
    assert -v[0, 1] > -v0[0, 1] + 0.05


def test_capped_goal_potential_against_finite_differences():
    """Gradient and Hessian of the pseudo-Huber V_ds by central differences; ‖∇V‖ < G."""
    from nhpbc.potentials import CappedQuadraticPotential

    rng = np.random.default_rng(5)
    for _ in range(20):
        A = rng.normal(size=(2, 2))
        Q = A @ A.T + 0.5 * np.eye(2)
        G = float(rng.uniform(0.5, 10.0))
        V = CappedQuadraticPotential(Q, rng.normal(size=2), range(2), 3, G)
        q = rng.uniform(-6.0, 6.0, 3)
        h = 1e-6
        eye = np.eye(3)
        fd = np.array(
            [(V.compute_value(q + h * e) - V.compute_value(q - h * e)) / (2 * h) for e in eye]
        )
        fh = np.array(
            [(V.compute_gradient(q + h * e) - V.compute_gradient(q - h * e)) / (2 * h) for e in eye]
        )
        np.testing.assert_allclose(V.compute_gradient(q), fd, rtol=1e-6, atol=1e-7)
        np.testing.assert_allclose(V.compute_hessian(q), fh, rtol=1e-5, atol=1e-7)
        assert np.linalg.norm(V.compute_gradient(q)) < G
        # Batch of 4 equals each member alone.
        qs = rng.uniform(-6.0, 6.0, (4, 3))
        np.testing.assert_allclose(
            V.compute_hessian(qs), np.array([V.compute_hessian(x) for x in qs]), rtol=1e-13
        )
    # Near the goal it is the quadratic: Hessian Q at e = 0.
    V = CappedQuadraticPotential(np.diag([3.0, 1.0]), [1.0, 2.0], range(2), 3, 2.0)
    np.testing.assert_allclose(
        V.compute_hessian(np.array([1.0, 2.0, 0.3]))[:2, :2], np.diag([3.0, 1.0])
    )


def test_without_an_excluding_neighbour_the_law_is_the_goal_law():
    """w = 0 exactly when nobody's half-plane excludes v_pref; v_pref = -∇V_ds / B_s."""
    goal = np.array([[0.0, 0.0], [100.0, 100.0]])
    shaping = _shaping(goal)
    rng = np.random.default_rng(2)
    for _ in range(20):
        s = rng.uniform(-4.0, 4.0, 2)
        q = _q(np.vstack([s, goal[1]]))
        w, v_safe = shaping.compute_shaping(q, np.zeros((2, 3)))
        np.testing.assert_array_equal(w[0], 0.0)
        g = shaping.goal.compute_gradient(q)[0, :2]
        np.testing.assert_allclose(v_safe[0], -g / 8.0, rtol=1e-14)
        assert np.linalg.norm(v_safe[0]) < 7.2 / 8.0


_CROSS = """
name: cross_reciprocal
duration: {duration}
control_rate: {rate}
log_rate: 20
integrator: {{substeps: 2}}
tolerances: {{position: 0.02}}
avoidance:
  gain: 0.05
  influence_distance: 0.3
  safety_margin: 0.05
  report_distance: 3.0
  reciprocal: {{tank: 100.0, tie_break: 0.5}}
agents:
{agents}
"""


def _cross_text(duration: float = 6.0, rate: float = 100.0, extra: str = "") -> str:
    corners = [(2.0, 2.0), (-2.0, 2.0), (-2.0, -2.0), (2.0, -2.0)]
    lines = []
    for k, (x, y) in enumerate(corners):
        heading = float(np.arctan2(-y, -x))
        lines.append(
            f"  - name: r{k}\n"
            f"    model: {{type: urdf_wheeled, urdf: {DDR}}}\n"
            f"    initial: {{q: [{x}, {y}, {heading!r}]}}\n"
            f"    controller: {{type: pcd_ida_pbc, goal: {{s: [{-x}, {-y}]}}, Q_s: 48.0, Q_r: 0.05,"
            f" reduced_damping: [48.0, 3.0], goal_force_limit: 43.2,"
            f" stall_escape: {{velocity_threshold: 0.01, weight: 10.0}}}}"
        )
    text = _CROSS.format(duration=duration, rate=rate, agents="\n".join(lines))
    return text.replace("  reciprocal: {", f"  reciprocal: {{{extra}") if extra else text


def test_exactly_symmetric_crossing_passes_without_approach_below_the_margin():
    """cross_4_ddr's exactly symmetric corners: all four converge by 12 s, nobody within 5 cm."""
    from nhpbc.io import scenario_from_text
    from nhpbc.simulation import simulate
    from nhpbc.simulation.analysis import Tolerances, summarize

    scenario = scenario_from_text(_cross_text(duration=12.0))
    result = simulate(scenario.agents, scenario.options, avoidance=scenario.avoidance)
    summary = summarize(scenario.agents, result, 12.0, Tolerances(position=0.02))
    assert {entry["status"] for entry in summary["agents"].values()} == {"converged"}
    closest = result.avoidance.closest
    assert closest is not None and closest[0] > 0.05
    for name in ("r0", "r1", "r2", "r3"):
        tank = result.avoidance.tank[name]
        assert np.all((tank >= 0.0) & (tank <= 100.0 + 1e-12))
        assert np.min(tank) < 100.0  # the shaping did work


def test_shaping_is_held_and_the_tank_pays_its_work():
    """T_i falls by exactly the work of the held force between samples (bookkeeping)."""
    from nhpbc.io import scenario_from_text

    scenario = scenario_from_text(_cross_text())
    avoidance = scenario.avoidance
    from nhpbc.collision.avoidance import AgentRows

    q = np.array([a.initial.q for a in scenario.spec.agents], dtype=float)
    q[:, :2] *= 0.5  # corners 2.8 m apart, closing at 1.6 m/s: within τ = 2 s
    qdot = np.zeros_like(q)
    qdot[:, :2] = 0.8 * -q[:, :2] / np.linalg.norm(q[:, :2], axis=1)[:, None]
    avoidance.reset()
    avoidance.update(AgentRows(q, [3] * 4), AgentRows(qdot, [3] * 4), advance=True)
    force = avoidance.shaping_force.copy()
    assert np.any(force != 0.0)  # they see each other coming
    tank = avoidance.tank.copy()
    step = 0.01 * qdot
    # An evaluation between samples: the force is held, the tank unchanged.
    avoidance.update(AgentRows(q + 0.5 * step, [3] * 4), AgentRows(qdot, [3] * 4))
    np.testing.assert_array_equal(avoidance.shaping_force, force)
    np.testing.assert_array_equal(avoidance.tank, tank)
    avoidance.update(AgentRows(q + step, [3] * 4), AgentRows(qdot, [3] * 4), advance=True)
    work = np.sum(force * step[:, :2], axis=1)
    np.testing.assert_allclose(avoidance.tank, np.clip(tank - work, 0.0, 100.0), atol=1e-12)


@pytest.mark.parametrize(
    "change, field",
    [
        ({"reciprocal": "{tank: 0.0}"}, "avoidance.reciprocal.tank"),
        ({"reciprocal": "{time_horizon: 2.0}"}, "avoidance.reciprocal.tank"),
        ({"reciprocal": "{tank: 5.0, tie_break: 2.0}"}, "avoidance.reciprocal.tie_break"),
        ({"reciprocal": "{tank: 5.0, neighbours: 0}"}, "avoidance.reciprocal.neighbours"),
        ({"reciprocal": "{tank: 5.0, time_horizon: -1.0}"}, "avoidance.reciprocal.time_horizon"),
        ({"goal_force_limit": None}, "agents[0].controller.goal_force_limit"),
        ({"goal_force_limit": -1.0}, "agents[0].controller.goal_force_limit"),
        ({"reciprocal": "{tank: 5.0, speed: 1.0}"}, "avoidance.reciprocal.speed"),
        ({"control_rate": None}, "avoidance.reciprocal"),
        ({"circulation": "{gain: 1.0, tank: 5.0}"}, "avoidance.reciprocal"),
    ],
)
def test_bad_reciprocal_input_exits_2_naming_the_field(change, field, tmp_path, capsys):
    import yaml

    from nhpbc.cli import main

    data = yaml.safe_load(_cross_text(duration=0.2))
    for key, value in change.items():
        if key == "control_rate":
            data.pop("control_rate")
        elif key == "goal_force_limit":
            if value is None:
                data["agents"][0]["controller"].pop("goal_force_limit")
            else:
                data["agents"][0]["controller"]["goal_force_limit"] = value
        elif key == "reciprocal":
            data["avoidance"]["reciprocal"] = yaml.safe_load(value)
        else:
            data["avoidance"][key] = yaml.safe_load(value)
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(data))
    out = tmp_path / "out"
    for command in (["validate", str(path)], ["run", str(path), "-o", str(out)]):
        assert main(command) == 2
        err = capsys.readouterr().err
        assert field in err and "Traceback" not in err, err
    assert not out.exists()


def test_exactly_symmetric_swap_of_eight_converges_within_the_margin():
    """swap_8_ddr from exactly antipodal, centre-facing starts: 8/8 by 11 s, nobody within 5 cm."""
    import math

    import yaml

    from nhpbc.io import scenario_from_dict
    from nhpbc.simulation import simulate
    from nhpbc.simulation.analysis import Tolerances, summarize

    data = yaml.safe_load((ROOT / "scenarios" / "swap_8_ddr.yaml").read_text())
    data["duration"] = 11.0
    for k, agent in enumerate(data["agents"]):
        angle = k * math.pi / 4
        agent["initial"] = {"q": [2.5 * math.cos(angle), 2.5 * math.sin(angle), angle + math.pi]}
        agent["model"]["urdf"] = DDR
    scenario = scenario_from_dict(data)
    result = simulate(scenario.agents, scenario.options, avoidance=scenario.avoidance)
    summary = summarize(scenario.agents, result, 11.0, Tolerances(position=0.02))
    assert {entry["status"] for entry in summary["agents"].values()} == {"converged"}
    assert result.avoidance.closest[0] > 0.05


def test_each_robot_alone_reads_the_shaping_force_as_the_batch_does():
    """batch: never equals the batched run, also where ORCA acts beyond every field's reach.

    The shaping force of a robot whose neighbours are within ORCA's distance
    but beyond the repulsive fields' is held for its law too; a robot
    stepped on its own (a process of ``nhpbc launch``, a law that is not
    batched) once lost it: 2 N m of torque from 0.85 s of the crossing.
    """
    from nhpbc.io import scenario_from_text
    from nhpbc.simulation import simulate

    runs = {}
    for batch in ("auto", "never"):
        text = _cross_text(duration=1.5).replace(
            "integrator: {substeps: 2}", f"integrator: {{substeps: 2, batch: {batch}}}"
        )
        scenario = scenario_from_text(text)
        runs[batch] = simulate(scenario.agents, scenario.options, avoidance=scenario.avoidance)
    assert np.min(runs["auto"].avoidance.tank["r0"]) < 100.0  # the shaping acted
    for name, log in runs["auto"].agents.items():
        alone = runs["never"].agents[name]
        np.testing.assert_allclose(alone.tau, log.tau, rtol=0, atol=1e-9)
        np.testing.assert_allclose(alone.q, log.q, rtol=0, atol=1e-12)
