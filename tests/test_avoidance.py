"""Avoidance: distance gradients, repulsion in the laws, honest outcomes (docs/theory.md §10)."""

from pathlib import Path

import numpy as np
import pytest

from nhpbc.collision.avoidance import Avoidance
from nhpbc.collision.distance import make_backend
from nhpbc.collision.geometry import PinocchioGeometry, PlanarBodyGeometry
from nhpbc.potentials.repulsive_potential import RepulsivePotential
from nhpbc.robots import load_robot, place_in_world, world_placement

ROOT = Path(__file__).resolve().parents[1]
DDR = ROOT / "urdf" / "diff_drive" / "diff_drive.urdf"
ARM = ROOT / "urdf" / "arm3" / "arm3.urdf"


def _arm(position, yaw, backend):
    robot = load_robot(str(ARM))
    place_in_world(robot, world_placement(position, yaw))
    return PinocchioGeometry(robot.model, robot.collision_model, backend)


def _ddr(backend):
    return PlanarBodyGeometry(load_robot(str(DDR)), backend)


def _avoidance(geometries, rho_0=2.0, gain=0.2, max_deceleration=None):
    backend = make_backend("coal")
    fields = [RepulsivePotential(gain, rho_0, max_deceleration) for _ in geometries]
    return Avoidance([f"a{i}" for i in range(len(geometries))], geometries, fields, backend)


def _distance(avoidance, qs):
    contacts = avoidance.sense(qs)
    assert len(contacts) == 1
    return contacts[0]


def _check_gradient(avoidance, qs, h=1e-6, tol=1e-6):
    contact = _distance(avoidance, qs)
    for side, gradient in ((0, contact.gradient_a), (1, contact.gradient_b)):
        fd = np.zeros_like(gradient)
        for k in range(gradient.size):
            plus = [q.copy() for q in qs]
            minus = [q.copy() for q in qs]
            plus[side][k] += h
            minus[side][k] -= h
            fd[k] = (_distance(avoidance, plus).distance - _distance(avoidance, minus).distance) / (
                2 * h
            )
        assert np.allclose(gradient, fd, atol=tol), (side, gradient, fd)
    return contact


def test_planar_distance_gradient_matches_finite_differences():
    backend = make_backend("coal")
    avoidance = _avoidance([_ddr(backend), _ddr(backend)])
    rng = np.random.default_rng(5)
    for _ in range(6):
        qa = np.array([0.0, 0.0, rng.uniform(-np.pi, np.pi)])
        angle = rng.uniform(-np.pi, np.pi)
        qb = np.array([0.9 * np.cos(angle), 0.9 * np.sin(angle), rng.uniform(-np.pi, np.pi)])
        contact = _check_gradient(avoidance, [qa, qb])
        assert 0.0 < contact.distance < 0.9


def test_arm_distance_gradient_matches_finite_differences():
    backend = make_backend("coal")
    avoidance = _avoidance([_arm([0, 0, 0], 0.0, backend), _arm([1.6, 0.1, 0], np.pi, backend)])
    rng = np.random.default_rng(6)
    checked = 0
    while checked < 5:
        qa = rng.uniform([-0.6, 0.0, -1.2], [0.6, 0.6, -0.2])
        qb = rng.uniform([-0.6, 0.0, -1.2], [0.6, 0.6, -0.2])
        contacts = avoidance.sense([qa, qb])
        # ρ > 0: the gradient of a penetration depth is EPA's, not exact.
        if len(contacts) != 1 or contacts[0].distance < 0.02:
            continue
        _check_gradient(avoidance, [qa, qb], tol=2e-6)
        checked += 1


def test_arm_and_wheeled_robot_gradient_and_repulsion_gradient():
    backend = make_backend("coal")
    avoidance = _avoidance([_arm([0, 0, 0], 0.0, backend), _ddr(backend)], rho_0=1.5)
    qs = [np.array([0.2, 0.9, -1.4]), np.array([0.9, 0.3, 0.4])]
    _check_gradient(avoidance, qs, tol=2e-6)
    # U_i's gradient is U'(ρ) ∇ρ: check it against differences of U_i itself.
    for i in (0, 1):
        value, gradient, _, sources = avoidance.compute_repulsion(i, avoidance.sense(qs))
        assert sources == [1 - i] and value > 0
        h = 1e-6
        for k in range(gradient.size):
            plus = [q.copy() for q in qs]
            minus = [q.copy() for q in qs]
            plus[i][k] += h
            minus[i][k] -= h
            up = avoidance.compute_repulsion(i, avoidance.sense(plus))[0]
            down = avoidance.compute_repulsion(i, avoidance.sense(minus))[0]
            assert gradient[k] == pytest.approx((up - down) / (2 * h), rel=1e-5, abs=1e-6)


def test_approach_speed_is_minus_the_rate_of_the_distance():
    backend = make_backend("coal")
    avoidance = _avoidance([_ddr(backend), _ddr(backend)], max_deceleration=1.0)
    qa, qb = np.array([0.0, 0.0, 0.3]), np.array([0.8, 0.4, 2.0])
    va, vb = np.array([0.4, 0.1, 0.5]), np.array([-0.3, 0.0, -0.2])
    contact = avoidance.sense([qa, qb], [va, vb])[0]
    h = 1e-6
    later = _distance(avoidance, [qa + h * va, qb + h * vb]).distance
    earlier = _distance(avoidance, [qa - h * va, qb - h * vb]).distance
    assert contact.approach_speed == pytest.approx(-(later - earlier) / (2 * h), rel=1e-6)


def test_pairs_beyond_the_influence_distance_and_excluded_pairs_are_not_sensed():
    backend = make_backend("coal")
    geometries = [_ddr(backend), _ddr(backend), _ddr(backend)]
    fields = [RepulsivePotential(0.2, 0.5) for _ in geometries]
    avoidance = Avoidance(["a", "b", "c"], geometries, fields, backend, exclude=[("a", "b")])
    qs = [np.array([0.0, 0.0, 0.0]), np.array([0.8, 0.0, 0.0]), np.array([0.0, 0.75, 0.0])]
    contacts = avoidance.sense(qs)
    assert [(c.a, c.b) for c in contacts] == [(0, 2)]
    far = [qs[0], qs[1], np.array([5.0, 5.0, 0.0])]
    assert avoidance.sense(far) == []


# -- bad input: exit 2 with the field named, from validate and run alike ------

_TWO_DDR = """
name: two
duration: 1.0
avoidance: {avoidance}
agents:
  - name: a
    model: {model}
    initial: {{q: [-1.0, 0.0, 0.0]}}
    controller: {{type: pcd_ida_pbc, goal: {{s: [1.0, 0.0]}}, Q_s: 2.0, Q_r: 0.05,
                  reduced_damping: [10.0, 1.0]}}
  - name: b
    model: {model}
    initial: {{q: [1.0, 0.05, 3.14159]}}
    controller: {{type: pcd_ida_pbc, goal: {{s: [-1.0, 0.0]}}, Q_s: 2.0, Q_r: 0.05,
                  reduced_damping: [10.0, 1.0]}}
"""
_URDF_DDR = f"{{type: urdf_wheeled, urdf: {DDR}}}"


@pytest.mark.parametrize(
    "avoidance, model, field",
    [
        ("{gain: -0.1}", _URDF_DDR, "avoidance.gain"),
        ("{influence_distance: -0.5}", _URDF_DDR, "avoidance.influence_distance"),
        (
            "{influence_distance: 0.1, safety_margin: 0.2}",
            _URDF_DDR,
            "avoidance.influence_distance",
        ),
        (
            "{agents: {a: {influence_distance: 0.05}}, safety_margin: 0.1}",
            _URDF_DDR,
            "avoidance.agents.a.influence_distance",
        ),
        ("{exclude: [[a, c]]}", _URDF_DDR, "avoidance.exclude[0]"),
        ("{agents: {c: {gain: 1.0}}}", _URDF_DDR, "avoidance.agents.c"),
        ("{backend: bullet}", _URDF_DDR, "avoidance.backend"),
        ("{velocity_dependent: {max_deceleration: 0.0}}", _URDF_DDR, "max_deceleration"),
        # 'auto' needs a control period, and this run is continuous.
        ("{steering_limit: auto}", _URDF_DDR, "avoidance.steering_limit"),
        ("{steering_limit: -2.0}", _URDF_DDR, "avoidance.steering_limit"),
        ("{steering_limit: fast}", _URDF_DDR, "avoidance.steering_limit"),
        # The tank is charged per control sample, and this run is continuous.
        ("{circulation: {gain: 1.0, tank: 5.0}}", _URDF_DDR, "avoidance.circulation"),
        ("{circulation: {gain: -1.0, tank: 5.0}}", _URDF_DDR, "avoidance.circulation.gain"),
        ("{circulation: {gain: 1.0, tank: 0.0}}", _URDF_DDR, "avoidance.circulation.tank"),
        ("{circulation: {gain: 1.0}}", _URDF_DDR, "avoidance.circulation.tank"),
        (
            "{}",
            "{type: differential_drive, mass: 2.0, inertia: 0.1, wheel_radius: 0.05,"
            " half_track: 0.2}",
            "agents[0].model",
        ),
    ],
)
def test_bad_avoidance_input_exits_2_naming_the_field(
    avoidance, model, field, tmp_path, capsys, monkeypatch
):
    import nhpbc.simulation
    import nhpbc.simulation.simulator as simulator
    from nhpbc.cli import main

    def refuse(*args, **kwargs):
        raise AssertionError("bad input reached the simulator")

    monkeypatch.setattr(nhpbc.simulation, "simulate", refuse)
    monkeypatch.setattr(simulator, "simulate", refuse)

    path = tmp_path / "bad.yaml"
    path.write_text(_TWO_DDR.format(avoidance=avoidance, model=model))
    for command in (["validate", str(path)], ["run", str(path), "-o", str(tmp_path / "out")]):
        assert main(command) == 2
        err = capsys.readouterr().err
        assert field in err and "Traceback" not in err, err
    assert not (tmp_path / "out").exists()


def test_gyroscopic_term_on_an_arm_is_refused():
    import yaml

    from nhpbc.exceptions import ConfigurationError

    data = yaml.safe_load((ROOT / "scenarios" / "arms_crossing.yaml").read_text())
    data["avoidance"]["agents"] = {"a": {"gyroscopic": 2.0}}
    for agent in data["agents"]:
        agent["model"]["urdf"] = str(ARM)
    from nhpbc.io import scenario_from_dict

    with pytest.raises(ConfigurationError) as info:
        scenario_from_dict(data)
    assert "avoidance.agents.a.gyroscopic" in str(info.value)


def test_gyroscopic_term_is_skew_switched_by_the_field_and_turns_left():
    """J(q) = J₀ + γ σ E: wᵀ J w = 0 (power neutral), σ follows U, forward motion turns left."""
    from nhpbc.controllers import PcdController
    from nhpbc.models import DifferentialDriveModel
    from nhpbc.potentials.repulsive_potential import RepulsionPotential

    model = DifferentialDriveModel()
    plain = PcdController(model, goal_s=[2.0, 0.0], Q_s=1.0, Q_r=0.3, reduced_damping=[2.0, 1.0])
    law = PcdController(model, goal_s=[2.0, 0.0], Q_s=1.0, Q_r=0.3, reduced_damping=[2.0, 1.0])
    repulsion = RepulsionPotential(3)
    law.attach_repulsion(repulsion, gyroscopic=4.0, reference=0.5)
    q = np.array([0.0, 0.0, 0.0])
    state = model.reduce(q, model.reduced_momentum(q, np.array([0.8, 0.0])))  # driving forward
    w = np.linalg.solve(law.desired_kinetic(state).M_d, state.p_t)
    for value, sigma in ((0.0, 0.0), (0.25, 0.5), (2.0, 1.0)):
        repulsion.set(q, value, np.zeros(3), np.zeros((3, 3)))
        J = law.interconnection_for(state)
        assert np.allclose(J, -J.T) and abs(w @ J @ w) < 1e-15
        assert J[1, 0] == pytest.approx(4.0 * sigma)
    # Fully on, at rest elsewhere: the extra torque is +γ v (a left turn), nothing else changes.
    repulsion.set(q, 2.0, np.zeros(3), np.zeros((3, 3)))
    delta = law.compute_input(state) - plain.compute_input(state)
    torque = model.input_matrix(q)[2] @ delta
    assert torque == pytest.approx(4.0 * w[0], rel=1e-9)


def test_underactuated_law_applies_only_the_matched_part_of_the_repulsion():
    """PVTOL (F̃ is 3 × 2): Δτ = F̃⁺(-M_d M⁻¹ ∂U/∂q), and the logged residual shows the rest."""
    from nhpbc.controllers.pvtol_controller import PvtolController
    from nhpbc.linalg import solve
    from nhpbc.models.pvtol import PvtolModel
    from nhpbc.potentials.repulsive_potential import RepulsionPotential

    model = PvtolModel()
    plain = PvtolController(model, goal_z=[0.0, 0.0], K_z=1.0, K_d=2.0)
    reacting = PvtolController(model, goal_z=[0.0, 0.0], K_z=1.0, K_d=2.0)
    repulsion = RepulsionPotential(3)
    reacting.attach_repulsion(repulsion)
    rng = np.random.default_rng(9)
    for _ in range(5):
        q = np.concatenate([rng.uniform(-2, 2, 2), rng.uniform(-1, 1, 1)])
        state = model.reduce(q, rng.normal(0, 1, 3))
        gradient = rng.normal(0, 1, 3)
        repulsion.set(q, 0.3, gradient, np.zeros((3, 3)))
        delta = reacting.compute_input(state) - plain.compute_input(state)
        M_d, _ = reacting.design.desired_inertia(q)
        wanted = -M_d @ solve(state.M_t, state.S.T @ gradient)
        F = state.F_t
        assert np.allclose(delta, solve(F.T @ F, F.T @ wanted), atol=1e-10)
        # What F̃ cannot produce is left out, and the matching residual says how much.
        _, potential = reacting.compute_matching_residuals(state)
        _, before = plain.compute_matching_residuals(state)
        assert np.max(np.abs(potential - before)) > 1e-6


def test_arm_law_applies_the_full_repulsion_through_the_jacobian():
    """A fully actuated arm: Δτ = -∂U/∂q exactly (J(p)ᵀ n U' at the witness point)."""
    import yaml

    from nhpbc.io import scenario_from_dict
    from nhpbc.potentials.repulsive_potential import RepulsionPotential

    data = yaml.safe_load((ROOT / "scenarios" / "arm3_reach.yaml").read_text())
    data["agents"][0]["model"]["urdf"] = str(ARM)
    agent = scenario_from_dict(data).agents[0]
    plain = agent.controller.compute_input(agent.model.reduce(agent.q0, np.zeros(3)))
    repulsion = RepulsionPotential(3)
    agent.controller.attach_repulsion(repulsion)
    gradient = np.array([0.4, -1.2, 0.7])
    repulsion.set(agent.q0, 0.1, gradient, np.zeros((3, 3)))
    reacting = agent.controller.compute_input(agent.model.reduce(agent.q0, np.zeros(3)))
    assert np.allclose(reacting - plain, -gradient, atol=1e-12)


@pytest.mark.parametrize("limit", [None, 0.7, 50.0])
@pytest.mark.parametrize("rotation", [0.0, 1.4])
def test_wheeled_law_uses_the_full_gradient_of_its_potential_with_repulsion(rotation, limit):
    """V_d = V_ds + U + V_dr(g_s): the law's ∂V_d/∂q equals differences of V_d (U quadratic).

    With a steering limit G the steering term is built on ĝ = g min(1, G/‖g‖)
    (active at 0.7 N here, inactive at 50 N), still a function of q."""
    from nhpbc.controllers import PcdController
    from nhpbc.models import DifferentialDriveModel
    from nhpbc.potentials.repulsive_potential import RepulsionPotential

    H = np.array([[3.0, 0.5, 0.2], [0.5, 2.0, -0.3], [0.2, -0.3, 0.4]])
    center = np.array([0.5, -0.2, 0.1])

    def provider(q):
        e = q - center
        return 0.5 * e @ H @ e, H @ e, H, (0.5 * e @ H @ e, H @ e, H)

    model = DifferentialDriveModel()
    law = PcdController(model, goal_s=[2.0, 1.0], Q_s=1.0, Q_r=0.3, reduced_damping=[2.0, 1.0])
    repulsion = RepulsionPotential(3, provider=provider)
    if rotation:
        c, s = np.cos(rotation), np.sin(rotation)
        repulsion.steering.rotation = np.array([[c, -s], [s, c]])
    law.attach_repulsion(repulsion, steering_limit=limit)
    q = np.array([-0.4, 0.3, 0.7])
    repulsion.set(q, *provider(q))
    V = law.potential
    gradient = V.compute_gradient(q)
    h = 1e-6
    fd = np.array(
        [(V.compute_value(q + h * e) - V.compute_value(q - h * e)) / (2 * h) for e in np.eye(3)]
    )
    assert np.allclose(gradient, fd, rtol=1e-6, atol=1e-7)
    # The steering term is built on g_s = ∂V_ds/∂s + R ∂U_s/∂s.
    g = law.shaping.compute_gradient(q)[:2]
    R = np.eye(2) if not rotation else repulsion.steering.rotation
    assert np.allclose(g, (q[:2] - [2.0, 1.0]) + R @ (H @ (q - center))[:2])
    steering = V.terms[1].compute_value(q)
    if limit is not None and np.linalg.norm(g) > limit:
        # The steering term saw ĝ, of norm G: ½ Q_r (A_sᵀ ĝ)² ≤ ½ Q_r G².
        assert steering <= 0.5 * 0.3 * limit**2 + 1e-12
        assert steering == pytest.approx(
            0.5
            * 0.3
            * (limit / np.linalg.norm(g)) ** 2
            * (np.array([-np.sin(q[2]), np.cos(q[2])]) @ g) ** 2
        )


def test_auto_steering_limit_bounds_the_heading_frequency_by_the_sample_period():
    """G = 0.2 √(M_dr/Q_r)/T: at ‖g‖ = G the heading loop's √(Q_r G²/M_dr) T is 0.2."""
    from nhpbc.controllers import PcdController
    from nhpbc.models import DifferentialDriveModel

    model = DifferentialDriveModel()
    law = PcdController(model, goal_s=[2.0, 1.0], Q_s=1.0, Q_r=0.3, reduced_damping=[2.0, 1.0])
    M_dr = law.M_d[1, 1]
    for rate in (100.0, 200.0):
        G = law.heading_limit(1.0 / rate)
        assert np.sqrt(0.3 * G**2 / M_dr) / rate == pytest.approx(0.2)
    assert law.heading_limit(0.005) == pytest.approx(2.0 * law.heading_limit(0.01))


def test_mapped_urdf_geometry_gradient_for_a_built_in_pvtol():
    """urdf/pvtol driven by the PVTOL's q = (x, y, θ): ∂ρ/∂q matches finite differences."""
    from nhpbc.collision.geometry import MappedGeometry

    backend = make_backend("coal")
    robot = load_robot(str(ROOT / "urdf" / "pvtol" / "pvtol.urdf"))
    index = [
        robot.model.joints[robot.model.getJointId(j)].idx_q
        for j in ("x_joint", "z_joint", "pitch_joint")
    ]
    geometries = [
        MappedGeometry(robot.model, robot.collision_model, index, backend) for _ in range(2)
    ]
    avoidance = _avoidance(geometries, rho_0=1.0)
    _check_gradient(avoidance, [np.array([0.0, 0.0, 0.3]), np.array([0.55, 0.1, -0.4])])


def test_circulation_force_is_the_turned_saturated_field_and_the_tank_pays_its_work():
    """F_c = -σ κ E ∂U_s/∂s: perpendicular to the saturated repulsion, κ times as large;
    at the next sample the tank loses F_c · Δs; an empty tank switches the force off."""
    from nhpbc.collision.avoidance import AgentRows

    backend = make_backend("coal")
    geometries = [_ddr(backend), _ddr(backend)]
    fields = [RepulsivePotential(0.3, 0.8, steering_force=20.0) for _ in geometries]
    avoidance = Avoidance(["a", "b"], geometries, fields, backend, circulation=1.5, tank_energy=2.0)
    q = np.array([[0.0, 0.0, 0.3], [0.7, 0.1, 2.0]])
    avoidance.update(AgentRows(q.copy(), [3, 3]), advance=True)
    plain = Avoidance(["a", "b"], geometries, fields, backend)
    plain.update(AgentRows(q.copy(), [3, 3]))
    g_s = plain.arrays.steering_gradient[:, :2]
    force = avoidance.circulation_force
    assert np.allclose(np.sum(force * g_s, axis=1), 0.0, atol=1e-12)
    assert np.allclose(np.linalg.norm(force, axis=1), 1.5 * np.linalg.norm(g_s, axis=1))
    # Turned to the left of the repulsive force -g_s: E (-g_s).
    assert np.allclose(force, np.column_stack([g_s[:, 1], -g_s[:, 0]]))
    assert np.allclose(avoidance.arrays.gradient[:, :2], plain.arrays.gradient[:, :2] - force)
    moved = q.copy()
    moved[:, :2] += np.array([[0.01, -0.02], [-0.03, 0.005]])
    held = force.copy()
    avoidance.update(AgentRows(moved, [3, 3]), advance=True)
    work = np.sum(held * (moved[:, :2] - q[:, :2]), axis=1)
    assert np.allclose(avoidance.tank, np.clip(2.0 - work, 0.0, 2.0))
    avoidance.tank[:] = 0.0
    avoidance.update(AgentRows(moved, [3, 3]), advance=True)
    assert np.all(avoidance.circulation_force == 0.0)


def test_cross_4_ddr_arrives_with_the_reciprocal_reference_and_stays_safe():
    """The shipped exactly symmetric crossing (reciprocal reference): all four
    arrive within 20 s (issue 13's target), nobody within the safety margin, tanks in
    [0, T₀]."""
    import yaml

    from nhpbc.io import scenario_from_dict
    from nhpbc.simulation import simulate
    from nhpbc.simulation.analysis import summarize

    data = yaml.safe_load((ROOT / "scenarios" / "cross_4_ddr.yaml").read_text())
    for agent in data["agents"]:
        agent["model"]["urdf"] = str(DDR)
    data["duration"] = 20.0
    scenario = scenario_from_dict(data)
    result = simulate(scenario.agents, scenario.options, avoidance=scenario.avoidance)
    summary = summarize(scenario.agents, result, 20.0, scenario.tolerances)
    assert {e["status"] for e in summary["agents"].values()} == {"converged"}
    assert result.avoidance.closest[0] > data["avoidance"]["safety_margin"]
    capacity = data["avoidance"]["reciprocal"]["tank"]
    for tank in result.avoidance.tank.values():
        assert np.all((tank >= 0.0) & (tank <= capacity))
