"""Wheeled bases from URDF: Pinocchio inertia, declared constraints, equivalence."""

import numpy as np
import pinocchio as pin
import pytest
import yaml
from conftest import ROOT, SCENARIOS
from factories import random_states

from nhpbc.cli import main
from nhpbc.exceptions import ConfigurationError, NotInPcdClass
from nhpbc.io import load_scenario
from nhpbc.models import DifferentialDriveModel
from nhpbc.models.urdf_wheeled_model import UrdfWheeledModel, wheeled_body_inertia
from nhpbc.simulation import simulate

URDF = ROOT / "urdf" / "diff_drive" / "diff_drive.urdf"
A_S = [["sin(theta)"], ["-cos(theta)"]]


@pytest.fixture(scope="module")
def body():
    return wheeled_body_inertia(str(URDF))


def test_body_numbers_from_pinocchio(body):
    """The README's hand computation: m = 5, d = 0.05, I₀ = 0.13936333, R_w = 0.05, b = 0.2."""
    assert np.isclose(body.mass, 5.0, atol=1e-12)
    assert np.isclose(body.com_offset, 0.05, atol=1e-12)
    assert abs(body.com_lateral_offset) < 1e-12
    assert np.isclose(body.inertia, 0.13936333333333334, atol=1e-10)
    assert np.isclose(body.wheel_radius, 0.05) and np.isclose(body.half_track, 0.2)


def test_mass_matrix_equals_pinocchio_at_every_heading(body):
    """M(θ) = T M_b Tᵀ against CRBA of the planar-root model at random poses and wheel angles."""
    model = UrdfWheeledModel(body, A_S)
    planar = pin.buildModelFromUrdf(str(URDF), pin.JointModelPlanar())
    data = planar.createData()
    rng = np.random.default_rng(0)
    for _ in range(10):
        x, y, theta = rng.uniform(-3, 3, 3)
        q = pin.randomConfiguration(planar)
        q[:4] = [x, y, np.cos(theta), np.sin(theta)]
        M_local = pin.crba(planar, data, q)[:3, :3]  # root block: wheels are the other dofs
        T = np.array(
            [[np.cos(theta), -np.sin(theta), 0], [np.sin(theta), np.cos(theta), 0], [0, 0, 1]]
        )
        assert (
            np.max(np.abs(T @ M_local @ T.T - model.mass_matrix(np.array([x, y, theta])))) < 1e-12
        )


def test_urdf_model_equals_builtin(body):
    """Same numbers → same M̃, F̃, Y and ∂H̃/∂q as the built-in differential drive."""
    urdf_model = UrdfWheeledModel(body, A_S)
    builtin = DifferentialDriveModel(body.parameters())
    urdf_model.check_pcd_class()
    for q, p_t in random_states(builtin, 20, seed=3):
        a, b = urdf_model.reduce(q, p_t), builtin.reduce(q, p_t)
        for name in ("M_t", "F_t", "Y", "dH_dq", "nu"):
            assert np.max(np.abs(getattr(a, name) - getattr(b, name))) < 1e-12, name
    assert np.max(np.abs(builtin.reduce(np.zeros(3), np.array([0.0, 1.0])).Y)) > 0.1  # d ≠ 0


def test_symbolic_constraint_derivative(body):
    model = UrdfWheeledModel(body, A_S)
    for theta in np.linspace(-3, 3, 7):
        r = np.array([theta])
        assert np.allclose(
            model.constraint_matrix_s_jacobian(r)[:, 0, 0], [np.cos(theta), np.sin(theta)]
        )
        assert np.allclose(
            model.unconstrained_basis_s_jacobian(r)[:, 0, 0], [-np.sin(theta), np.cos(theta)]
        )


def test_closed_loop_matches_the_paper_run():
    """The rescaled gains make the URDF robot's closed loop the paper robot's ODE."""
    urdf_run = load_scenario(SCENARIOS / "diff_drive_urdf.yaml")
    paper = load_scenario(SCENARIOS / "paper_single_robot.yaml")
    a = simulate(urdf_run.agents, urdf_run.options).agents["robot"].q
    b = simulate(paper.agents[:1], paper.options).agents["proposed"].q
    assert np.max(np.abs(a - b)) < 1e-6


def test_constraint_on_s_is_outside_the_pcd_class(body):
    with pytest.raises(NotInPcdClass, match="must depend on r only, and it uses x"):
        UrdfWheeledModel(body, [["sin(theta + x)"], ["-cos(theta)"]])
    with pytest.raises(ConfigurationError, match="2 x 1"):
        UrdfWheeledModel(body, [["sin(theta)", "1"], ["-cos(theta)", "0"]])


@pytest.mark.parametrize(
    "constraints, field",
    [
        ({"A_s": [["sin(theta) + y"], ["-cos(theta)"]]}, "agents[0].model.constraints.A_s"),
        ({"A_s": [["__import__('os')"], ["-cos(theta)"]]}, "agents[0].model.constraints.A_s[0][0]"),
        ({"A_s": [["sin(theta"], ["-cos(theta)"]]}, "agents[0].model.constraints.A_s[0][0]"),
    ],
)
def test_bad_declared_constraints_exit_2(tmp_path, capsys, constraints, field):
    data = yaml.safe_load((SCENARIOS / "diff_drive_urdf.yaml").read_text())
    data["agents"][0]["model"]["urdf"] = str(URDF)
    data["agents"][0]["model"]["constraints"] = constraints
    data["duration"] = 0.5
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(data))
    assert main(["run", str(path), "-o", str(tmp_path / "out"), "--quiet"]) == 2
    message = capsys.readouterr().err
    assert f"error: {field}" in message and "Traceback" not in message
    assert not (tmp_path / "out").exists()
    if "__import__" in str(constraints):
        assert "^" in message  # the caret line under the offending character reaches the user


def test_wheel_joint_must_exist(tmp_path):
    from nhpbc.exceptions import NotFound

    with pytest.raises(NotFound, match="left_wheel_joint"):
        wheeled_body_inertia(str(URDF), ["left_wheel", "right_wheel_joint"])


def test_urdf_and_builtin_give_the_same_closed_loop(body):
    """The URDF robot and the built-in model with its numbers, same law: same trajectory."""
    from nhpbc.controllers import PcdController
    from nhpbc.simulation import Agent, SimulationOptions

    options = SimulationOptions(duration=8.0, log_rate=20.0)
    runs = []
    for model in (UrdfWheeledModel(body, A_S), DifferentialDriveModel(body.parameters())):
        law = PcdController(
            model, goal_s=[2.0, 1.0], Q_s=10.0, Q_r=0.05, reduced_damping=[10.0, 1.0]
        )
        agent = Agent("robot", model, law, np.array([0.0, 0.0, 0.3]), np.array([0.2, 0.0]))
        runs.append(simulate([agent], options).agents["robot"])
    assert np.max(np.abs(runs[0].q - runs[1].q)) < 1e-9
    assert np.max(np.abs(runs[0].tau - runs[1].tau)) < 1e-9
    assert np.ptp(runs[0].q[:, 0]) > 0.5  # it did drive


def test_renamed_split(body):
    model = UrdfWheeledModel(
        body, [["sin(psi)"], ["-cos(psi)"]], s_names=("east", "north"), r_name="psi"
    )
    assert model.coordinate_names == ("east", "north", "psi")
    assert np.allclose(
        model.constraint_matrix_s(np.array([0.3]))[:, 0], [np.sin(0.3), -np.cos(0.3)]
    )
    with pytest.raises(NotInPcdClass, match="east"):
        UrdfWheeledModel(
            body, [["sin(psi) * east"], ["-cos(psi)"]], s_names=("east", "north"), r_name="psi"
        )


def test_built_in_kind_closed_forms_equal_the_declared_expressions(body):
    """The fast path of constraints: differential_drive equals A_s given as expressions."""
    import dataclasses

    lateral = dataclasses.replace(body, com_lateral_offset=0.03)  # exercise every M entry
    fast = UrdfWheeledModel(lateral, "differential_drive")
    declared = UrdfWheeledModel(lateral, [["sin(theta)"], ["-cos(theta)"]])
    rng = np.random.default_rng(3)
    for _ in range(20):
        q = rng.uniform(-3, 3, 3)
        p_t = rng.uniform(-1, 1, 2)
        a, b = fast.reduce(q, p_t), declared.reduce(q, p_t)
        for field in ("S", "M_t", "F_t", "nu", "qdot", "Y", "dH_dq"):
            assert np.allclose(getattr(a, field), getattr(b, field), atol=1e-13), field
        # The closed-form q̇ᵀ ∂M/∂q q̇ (used by both) against the generic einsum on ∂M/∂q.
        from nhpbc.models.model import ConstrainedModel

        qdot = rng.normal(0, 1, 3)
        generic = ConstrainedModel._velocity_quadratic(fast, q, qdot)
        assert np.allclose(fast._velocity_quadratic(q, qdot), generic, atol=1e-13)


def test_unknown_wheel_joint_names_the_wheels_field(tmp_path, capsys):
    data = yaml.safe_load((SCENARIOS / "diff_drive_urdf.yaml").read_text())
    data["agents"][0]["model"]["urdf"] = str(URDF)
    data["agents"][0]["model"]["wheels"] = ["left_wheel", "right_wheel_joint"]
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(data))
    assert main(["validate", str(path)]) == 2
    err = capsys.readouterr().err
    assert "agents[0].model.wheels" in err and "left_wheel_joint" in err
