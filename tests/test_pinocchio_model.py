"""Fully actuated robots from URDF: Pinocchio model, manipulator law, loading."""

import numpy as np
import pinocchio as pin
import pytest
import yaml
from conftest import ROOT, SCENARIOS

from nhpbc.cli import main
from nhpbc.controllers import ManipulatorController
from nhpbc.exceptions import ConfigurationError, NotFound
from nhpbc.io import load_scenario
from nhpbc.models import PinocchioModel
from nhpbc.robots import load_robot, place_in_world, world_placement
from nhpbc.simulation import simulate
from nhpbc.simulation.analysis import Tolerances, summarize

ARM3 = ROOT / "urdf" / "arm3" / "arm3.urdf"


@pytest.fixture(scope="module")
def arm3():
    return PinocchioModel(load_robot(ARM3), armature=[0.1, 0.0, 0.0])


@pytest.fixture(scope="module")
def ur5():
    return PinocchioModel(load_robot("ur5"), armature=0.05)


def _states(model, count, seed=0):
    rng = np.random.default_rng(seed)
    lower = np.maximum(model.pin_model.lowerPositionLimit, -2.5)
    upper = np.minimum(model.pin_model.upperPositionLimit, 2.5)
    for _ in range(count):
        yield rng.uniform(lower, upper), rng.normal(0.0, 1.0, model.n)


@pytest.mark.parametrize("robot", ["arm3", "ur5"])
def test_hamiltonian_gradient_matches_finite_differences(robot, request):
    model = request.getfixturevalue(robot)
    h = 1e-6
    for q, p in _states(model, 8):
        analytic = model.reduce(q, p).dH_dq
        numeric = np.array(
            [
                (model.hamiltonian(q + h * e, p) - model.hamiltonian(q - h * e, p)) / (2 * h)
                for e in np.eye(model.n)
            ]
        )
        assert np.max(np.abs(analytic - numeric)) < 1e-6 * max(1.0, np.max(np.abs(analytic)))


def test_mass_matrix_jacobian_matches_finite_differences(arm3):
    h = 1e-6
    for q, _ in _states(arm3, 5, seed=1):
        numeric = np.stack(
            [
                (arm3.mass_matrix(q + h * e) - arm3.mass_matrix(q - h * e)) / (2 * h)
                for e in np.eye(arm3.n)
            ],
            axis=-1,
        )
        assert np.max(np.abs(arm3.mass_matrix_jacobian(q) - numeric)) < 1e-7


def test_armature_enters_the_mass_matrix():
    plain = PinocchioModel(load_robot(ARM3))
    geared = PinocchioModel(load_robot(ARM3), armature=[0.1, 0.0, 0.0])
    q = np.array([0.2, 0.3, -0.4])
    difference = geared.mass_matrix(q) - plain.mass_matrix(q)
    assert np.allclose(difference, np.diag([0.1, 0.0, 0.0]), atol=1e-12)


def _law(model, frame, **kwargs):
    q0 = np.zeros(model.n)
    goal = model.frame_position(q0, model.frame_id(frame)) + np.array([0.05, -0.05, 0.05])
    defaults = dict(
        K_p=50.0, damping=np.diag(np.linspace(2.0, 4.0, model.n)), goal_position=goal, frame=frame
    )
    defaults.update(kwargs)
    return ManipulatorController(model, **defaults)


@pytest.mark.parametrize("shaped", [False, True])
def test_closed_loop_equals_desired_dynamics(arm3, shaped):
    """M_d = M (plant) and a constant M_d ≠ M (kinetic shaping) both match exactly."""
    law = _law(arm3, "ee_link", desired_inertia=np.diag([0.5, 1.0, 0.3]) if shaped else "plant")
    for q, p in _states(arm3, 8, seed=2):
        state = arm3.reduce(q, p)
        qdot, pdot = arm3.dynamics(state, law.compute_input(state))
        qdot_d, pdot_d = law.desired_dynamics(state)
        assert np.max(np.abs(qdot - qdot_d)) < 1e-12
        assert np.max(np.abs(pdot - pdot_d)) < 1e-9 * max(1.0, np.max(np.abs(pdot)))


def test_plant_inertia_law_is_gravity_compensation_plus_pd(arm3):
    """THEORY §8: with M_d = M the general law reduces to τ = g(q) - ∂V_s/∂q - K_v q̇."""
    from nhpbc.controllers import IdaPbcController

    law = _law(arm3, "ee_link")
    for q, p in _states(arm3, 5, seed=3):
        state = arm3.reduce(q, p)
        g = pin.computeGeneralizedGravity(arm3.pin_model, arm3.pin_model.createData(), q)
        expected = g - law.potential.compute_gradient(q) - law.K_v @ state.nu
        general = IdaPbcController.compute_input(law, state)
        assert np.allclose(general, expected, atol=1e-10)
        assert np.allclose(law.compute_input(state), general, atol=1e-10)


def test_energy_rate(arm3):
    law = _law(arm3, "ee_link")
    h = 1e-6
    for q, p in _states(arm3, 5, seed=4):
        state = arm3.reduce(q, p)
        qdot, pdot = arm3.dynamics(state, law.compute_input(state))
        H = lambda qq, pp: law.compute_energy(arm3.reduce(qq, pp)).H_d  # noqa: E731
        rate = (H(q + h * qdot, p + h * pdot) - H(q - h * qdot, p - h * pdot)) / (2 * h)
        expected = law.compute_energy_rate(state)
        assert abs(rate - expected) < 1e-6 * max(1.0, abs(expected))
        assert law.compute_energy_rate(state) <= 0.0


def test_open_loop_power_balance(arm3):
    """dH/dt = q̇ᵀ τ with gravity inside H (V from Pinocchio)."""
    from scipy.integrate import solve_ivp

    def tau(t):
        return np.array([0.5 * np.sin(t), 2.0 * np.cos(0.7 * t), -1.0 + 0.3 * t])

    def rhs(t, x):
        state = arm3.reduce(x[:3], x[3:6])
        qdot, pdot = arm3.dynamics(state, tau(t))
        return np.concatenate([qdot, pdot, [state.nu @ tau(t)]])

    q0 = np.array([0.1, 0.2, -0.3])
    x0 = np.concatenate([q0, arm3.mass_matrix(q0) @ [0.2, -0.1, 0.3], [0.0]])
    sol = solve_ivp(rhs, (0, 2), x0, rtol=1e-10, atol=1e-12)
    balance = arm3.hamiltonian(sol.y[:3, -1], sol.y[3:6, -1]) - arm3.hamiltonian(q0, x0[3:6])
    assert abs(balance - sol.y[6, -1]) < 1e-7
    assert abs(sol.y[6, -1]) > 0.1


@pytest.mark.parametrize("name", ["arm3_reach", "ur5_reach", "panda_reach"])
def test_arms_reach_their_goal(name):
    scenario = load_scenario(SCENARIOS / f"{name}.yaml")
    result = simulate(scenario.agents, scenario.options)
    tol = Tolerances(position=0.001)
    entry = next(
        iter(summarize(scenario.agents, result, scenario.options.duration, tol)["agents"].values())
    )
    assert entry["status"] == "converged", entry
    assert entry["position_error"] <= 1e-3
    assert entry["Hd_max_increase"] <= 1e-8 * entry["Hd_initial"]


def test_loading_sources_agree(tmp_path):
    """A path, the same URDF as a string, and a copy elsewhere give the same model."""
    from_path = load_robot(ARM3)
    from_string = load_robot(ARM3.read_text())
    q = np.array([0.3, -0.2, 0.5])
    M1 = PinocchioModel(from_path).mass_matrix(q)
    M2 = PinocchioModel(from_string).mass_matrix(q)
    assert np.allclose(M1, M2, atol=1e-14)
    assert from_string.source == "<string>"


def test_panda_fingers_are_locked():
    panda = load_robot("panda", locked_joints=["panda_finger_joint1", "panda_finger_joint2"])
    assert panda.model.nq == 7 and "panda_finger_joint1" not in panda.joint_names


def test_world_placement_moves_the_end_effector():
    robot = load_robot(ARM3)
    model = PinocchioModel(robot)
    q = np.array([0.4, 0.2, -0.3])
    frame = model.frame_id("ee_link")
    before = model.frame_position(q, frame)
    place_in_world(robot, world_placement([1.0, -2.0, 0.5], np.pi / 2))
    after = PinocchioModel(robot).frame_position(q, frame)
    expected = np.array([1.0 - before[1], -2.0 + before[0], 0.5 + before[2]])
    assert np.allclose(after, expected, atol=1e-12)


def test_loading_errors(tmp_path):
    with pytest.raises(NotFound, match="URDF file"):
        load_robot(tmp_path / "missing.urdf")
    with pytest.raises(NotFound, match="available: .*ur5"):
        load_robot("no_such_robot")
    broken = tmp_path / "broken.urdf"
    broken.write_text("<robot name='x'><link name='a'></robot>")
    with pytest.raises(ConfigurationError, match="line 1, column"):
        load_robot(broken)
    dangling = tmp_path / "dangling.urdf"
    dangling.write_text(
        "<robot name='x'><link name='a'/><joint name='j' type='fixed'>"
        "<parent link='a'/><child link='b'/></joint></robot>"
    )
    with pytest.raises(ConfigurationError, match="invalid URDF"):
        load_robot(dangling)
    with pytest.raises(NotFound, match="joint 'elbow'"):
        load_robot(ARM3, locked_joints=["elbow"])
    model = PinocchioModel(load_robot(ARM3))
    with pytest.raises(NotFound, match="available: .*ee_link"):
        model.frame_id("tool0")


def _arm_scenario(tmp_path, **changes):
    data = yaml.safe_load((SCENARIOS / "arm3_reach.yaml").read_text())
    data["duration"] = 0.5
    data["agents"][0]["model"]["urdf"] = str(ARM3)
    for path, value in changes.items():
        target = data["agents"][0]
        keys = path.split(".")
        for key in keys[:-1]:
            target = target[key]
        if value is None:
            target.pop(keys[-1], None)
        else:
            target[keys[-1]] = value
    file = tmp_path / "arm.yaml"
    file.write_text(yaml.safe_dump(data))
    return file


@pytest.mark.parametrize(
    "changes, field",
    [
        ({"model.urdf": "nowhere/arm.urdf"}, "agents[0].model.urdf"),
        ({"controller.goal.frame": "tool0"}, "agents[0].controller.goal.frame"),
        ({"initial.q": [0.0, 0.1]}, "agents[0].initial.q"),
        ({"initial.q": [0.0, 3.0, 0.0]}, "agents[0].initial.q"),
        (
            {"controller.K_p": [[1.0, 2.0, 0.0], [2.0, 1.0, 0.0], [0.0, 0.0, 1.0]]},
            "agents[0].controller.K_p",
        ),
        ({"model.locked_joints": {"nope": 0.0}}, "agents[0].model.locked_joints"),
        ({"model.armature": [0.1, 0.0]}, "agents[0].model.armature"),
        ({"model.urdf": None, "model.robot": "no_such_robot"}, "agents[0].model.robot"),
        (
            {"controller.desired_inertia": [[1.0, 2.0, 0.0], [2.0, 1.0, 0.0], [0.0, 0.0, 1.0]]},
            "agents[0].controller.desired_inertia",
        ),
        ({"model.robot": "ur5"}, "agents[0].model.urdf"),
    ],
)
def test_bad_robot_input_exits_2(tmp_path, capsys, changes, field):
    path = _arm_scenario(tmp_path, **changes)
    out = tmp_path / "out"
    assert main(["run", str(path), "-o", str(out), "--quiet"]) == 2
    message = capsys.readouterr().err
    assert f"error: {field}" in message and "Traceback" not in message
    assert not out.exists()


# -- over a batch axis (nhpbc.batching) ----------------------------------------


def _placed_arm3(i: int) -> PinocchioModel:
    """An arm3 with its own base placement and armature."""
    robot = load_robot(ARM3)
    place_in_world(robot, world_placement([0.5 * i, -0.3 * i, 0.1 * i], 0.7 * i))
    return PinocchioModel(robot, armature=[0.1 + 0.05 * i, 0.02 * i, 0.0])


@pytest.fixture(scope="module")
def arm3_members():
    return [_placed_arm3(i) for i in range(4)]


def _member_states(members, seed):
    rng = np.random.default_rng(seed)
    q = np.array([rng.uniform(-2.0, 2.0, m.n) for m in members])
    return q, rng.normal(0.0, 1.0, q.shape)


def test_a_batch_of_arms_equals_each_arm_alone(arm3_members):
    """Every method of the stacked model against each member's own, to round-off."""
    from nhpbc.batching import stack

    batch = stack(arm3_members)
    assert batch.batch_size == 4 and batch is not arm3_members[0]
    frames = np.array([arm3_members[0].frame_id(f) for f in ("ee_link", "link3") * 2])
    for seed in range(3):
        q, p = _member_states(arm3_members, seed)
        state = batch.reduce(q, p)
        for j, member in enumerate(arm3_members):
            own = member.reduce(q[j], p[j])
            for key in ("M", "M_t", "nu", "qdot", "p", "dH_dq", "dV_dq"):
                expected = getattr(own, key)
                scale = max(1.0, np.max(np.abs(expected)))
                assert np.max(np.abs(getattr(state, key)[j] - expected)) <= 1e-12 * scale, key
            assert np.allclose(batch.mass_matrix_jacobian(q)[j], member.mass_matrix_jacobian(q[j]))
            assert batch.potential(q)[j] == pytest.approx(member.potential(q[j]), abs=1e-12)
            assert batch.hamiltonian(q, p)[j] == pytest.approx(
                member.hamiltonian(q[j], p[j]), rel=1e-12
            )
            x, J = batch.frame_position_jacobian(q, frames)
            x_j, J_j = member.frame_position_jacobian(q[j], int(frames[j]))
            assert np.allclose(x[j], x_j, atol=1e-14) and np.allclose(J[j], J_j, atol=1e-14)
            assert np.allclose(batch.frame_position(q, frames)[j], x_j, atol=1e-14)
            shared = batch.frame_position(q, int(frames[0]))  # one frame for every member
            assert np.allclose(shared[j], member.frame_position(q[j], int(frames[0])), atol=1e-14)
        qdot, p_dot = batch.dynamics(state, np.ones((4, 3)))
        assert qdot is state.nu and np.array_equal(p_dot, 1.0 - state.dH_dq)
    # One configuration for every member (each member's own model at the same q).
    q0 = np.array([0.1, 0.2, -0.3])
    assert np.allclose(batch.mass_matrix(q0)[2], arm3_members[2].mass_matrix(q0))
    with pytest.raises(ValueError, match="q \\[N, n\\]"):
        batch.mass_matrix(np.zeros((3, 3)))
    # A member listed twice has a Data of its own in the batch (no aliasing).
    twice = stack([arm3_members[1], arm3_members[0], arm3_members[1]])
    assert twice._pin_datas[0] is not twice._pin_datas[2]
    q, p = _member_states(arm3_members[:3], 7)
    M = twice.mass_matrix(q)
    for j, member in enumerate([arm3_members[1], arm3_members[0], arm3_members[1]]):
        assert np.allclose(M[j], member.mass_matrix(q[j]), atol=1e-14)
    with pytest.raises(ValueError, match="batched again"):
        stack([batch, arm3_members[0]])


def test_one_arm_over_rows_of_configurations(arm3):
    """One agent's model takes q [..., n]: its rows in turn (the logs of a continuous run)."""
    rng = np.random.default_rng(5)
    q = rng.uniform(-2.0, 2.0, (2, 4, 3))
    p = rng.normal(0.0, 1.0, (2, 4, 3))
    state = arm3.reduce(q, p)
    frame = arm3.frame_id("ee_link")
    x, J = arm3.frame_position_jacobian(q, frame)
    assert state.M.shape == (2, 4, 3, 3) and x.shape == (2, 4, 3) and J.shape == (2, 4, 3, 3)
    for a in range(2):
        for b in range(4):
            own = arm3.reduce(q[a, b], p[a, b])
            for key in ("M", "nu", "dH_dq", "dV_dq"):
                assert np.allclose(getattr(state, key)[a, b], getattr(own, key), atol=1e-12)
            x_ab, J_ab = arm3.frame_position_jacobian(q[a, b], frame)
            assert np.allclose(x[a, b], x_ab) and np.allclose(J[a, b], J_ab)
    assert np.allclose(arm3.frame_position(q, frame), x)
    assert arm3.potential(q).shape == (2, 4) and isinstance(arm3.potential(q[0, 0]), float)


def test_kept_kinematics_follow_the_configuration(arm3):
    """The last kinematics of each frame are kept by the bytes of q, read-only."""
    frame = arm3.frame_id("ee_link")
    q = np.array([0.3, -0.2, 0.5])
    x, J = arm3.frame_position_jacobian(q, frame)
    again = arm3.frame_position_jacobian(q.copy(), frame)
    assert again[0] is x and again[1] is J  # the same state: nothing recomputed
    with pytest.raises(ValueError, match="read-only"):
        x[0] = 1.0
    q[1] += 0.4  # the same array, moved in place: computed afresh
    moved, _ = arm3.frame_position_jacobian(q, frame)
    fresh = PinocchioModel(load_robot(ARM3), armature=[0.1, 0.0, 0.0])
    assert np.allclose(moved, fresh.frame_position(q, frame), atol=1e-15)
    assert not np.allclose(moved, x)
    other = arm3.frame_id("link3")  # another frame at the same q: its own entry
    assert np.allclose(arm3.frame_position(q, other), fresh.frame_position(q, other))
    assert arm3.frame_position_jacobian(q, frame)[0] is moved


def test_arms_of_one_size_batch_together_whatever_their_urdf(ur5):
    """The batch signature is the number of joints: UR3 and UR5 stack, arm3 and UR5 do not."""
    from nhpbc.batching import signature, stack

    ur3 = PinocchioModel(load_robot("ur3"), armature=0.02)
    arm3 = PinocchioModel(load_robot(ARM3))
    assert signature(ur3) == signature(ur5) != signature(arm3)
    batch = stack([ur3, ur5])
    q = np.array([[0.1, -1.0, 1.2, -1.5, -1.5, 0.0], [0.0, -1.2, 1.0, -1.0, -1.2, 0.3]])
    M = batch.mass_matrix(q)
    assert np.allclose(M[0], ur3.mass_matrix(q[0])) and np.allclose(M[1], ur5.mass_matrix(q[1]))
    assert not np.allclose(M[0], ur5.mass_matrix(q[0]))
