"""The robot descriptions under urdf/: they load, keep every shape, and match the theory.

Numbers are read from the URDF XML (and, for the README-stated values, from the
README summary tables), never typed twice.
"""

import re
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import yourdfpy

ROOT = Path(__file__).resolve().parents[1]
URDF_DIR = ROOT / "urdf"
URDF_FILES = sorted(URDF_DIR.glob("*/*.urdf"))
ARM3 = URDF_DIR / "arm3" / "arm3.urdf"
DIFF_DRIVE = URDF_DIR / "diff_drive" / "diff_drive.urdf"
PVTOL = URDF_DIR / "pvtol" / "pvtol.urdf"
CART_PENDULUM = URDF_DIR / "cart_pendulum" / "cart_pendulum.urdf"
PRIMITIVES = {"box", "cylinder", "sphere"}


# --------------------------------------------------------------------------- helpers


def _xml(path: Path) -> ET.Element:
    return ET.parse(path).getroot()


def _floats(text: str) -> np.ndarray:
    return np.array([float(v) for v in text.split()])


def _joint(root: ET.Element, name: str) -> ET.Element:
    joint = root.find(f"./joint[@name='{name}']")
    assert joint is not None, f"no joint {name!r}"
    return joint


def _link(root: ET.Element, name: str) -> ET.Element:
    link = root.find(f"./link[@name='{name}']")
    assert link is not None, f"no link {name!r}"
    return link


def _joint_xyz(root: ET.Element, name: str) -> np.ndarray:
    origin = _joint(root, name).find("origin")
    return _floats(origin.get("xyz", "0 0 0")) if origin is not None else np.zeros(3)


def _mass(root: ET.Element, link: str) -> float:
    return float(_link(root, link).find("inertial/mass").get("value"))


def _inertia(root: ET.Element, link: str) -> dict[str, float]:
    element = _link(root, link).find("inertial/inertia")
    keys = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")
    return {k: float(element.get(k, "0")) for k in keys}


def _com(root: ET.Element, link: str) -> np.ndarray:
    return _floats(_link(root, link).find("inertial/origin").get("xyz"))


def _readme_table(path: Path) -> dict[str, float]:
    """Rows ``| `key` | value | ...`` of a README summary table."""
    rows = re.findall(r"^\|\s*`(\w+)`\s*\|\s*([-+0-9.eE]+)\s*\|", path.read_text(), re.M)
    return {key: float(value) for key, value in rows}


def _random_q(model: pin.Model, rng: np.random.Generator) -> np.ndarray:
    return rng.uniform(model.lowerPositionLimit, model.upperPositionLimit)


# --------------------------------------------------------------------------- every file


def test_the_four_robots_are_there():
    names = {p.stem for p in URDF_FILES}
    assert {"arm3", "diff_drive", "pvtol", "cart_pendulum"} <= names
    for path in URDF_FILES:
        assert (path.parent / "README.md").is_file(), f"{path.parent.name} has no README"


@pytest.mark.parametrize("path", URDF_FILES, ids=lambda p: p.stem)
def test_loads_with_yourdfpy(path):
    robot = yourdfpy.URDF.load(str(path), build_scene_graph=True, load_meshes=False)
    assert robot.validate(), robot._errors
    n_collision = len(_xml(path).findall("./link/collision"))
    assert sum(len(link.collisions) for link in robot.robot.links) == n_collision
    # the scene graph has every link
    assert set(robot.link_map) <= set(robot.scene.graph.nodes)


def test_every_digest_that_skips_yourdfpy_is_a_shipped_file_yourdfpy_validates():
    import hashlib

    from nhpbc.robots.loading import VALIDATED_DIGESTS, _already_validated

    entries = [line.split() for line in VALIDATED_DIGESTS.read_text().splitlines() if line]
    assert entries
    for digest, name in entries:
        path = VALIDATED_DIGESTS.parent / name
        assert hashlib.sha256(path.read_bytes()).hexdigest() == digest, (
            f"{name} changed: run 'sha256sum */*.urdf > validated.sha256' in urdf/ "
            "after checking it with yourdfpy"
        )
        assert yourdfpy.URDF.load(str(path), load_meshes=False).validate()
        assert _already_validated(path)


def test_an_edited_copy_of_a_shipped_file_is_validated_again(tmp_path):
    from nhpbc.robots.loading import _already_validated

    source = next(p for p in URDF_FILES if p.stem == "diff_drive")
    copy = tmp_path / "diff_drive.urdf"
    copy.write_bytes(source.read_bytes())
    assert _already_validated(copy)
    copy.write_text(source.read_text() + "\n<!-- edited -->\n")
    assert not _already_validated(copy)


@pytest.mark.parametrize("path", URDF_FILES, ids=lambda p: p.stem)
def test_loads_with_pinocchio_and_keeps_every_shape(path):
    root = _xml(path)
    model = pin.buildModelFromUrdf(str(path))
    movable = [j for j in root.findall("./joint") if j.get("type") != "fixed"]
    assert model.njoints - 1 == len(movable)
    for kind, tag in (
        (pin.GeometryType.COLLISION, "collision"),
        (pin.GeometryType.VISUAL, "visual"),
    ):
        elements = root.findall(f"./link/{tag}")
        for element in elements:
            shapes = {child.tag for child in element.find("geometry")}
            assert shapes <= PRIMITIVES, f"{tag} uses {shapes - PRIMITIVES}"
        geom = pin.buildGeomFromUrdf(model, str(path), kind)
        # Pinocchio drops unsupported shapes (e.g. <capsule>) without a word
        assert geom.ngeoms == len(elements), tag


# --------------------------------------------------------------------------- arm3


def _arm3_parameters():
    root = _xml(ARM3)
    readme = _readme_table(ARM3.parent / "README.md")
    l1 = _joint_xyz(root, "joint2")[2]
    l2 = _joint_xyz(root, "joint3")[0]
    l3 = _joint_xyz(root, "ee_joint")[0]
    m2, m3 = _mass(root, "link2"), _mass(root, "link3")
    izz1 = _inertia(root, "link1")["izz"]
    armature = readme["armature_joint1"]
    return {"l1": l1, "l2": l2, "l3": l3, "m2": m2, "m3": m3, "izz1": izz1, "armature": armature}


def _arm3_model():
    model = pin.buildModelFromUrdf(str(ARM3))
    model.armature = np.array([_arm3_parameters()["armature"], 0.0, 0.0])
    return model, model.createData()


def _arm3_closed_form(q, par, g):
    l1, l2, l3, m2, m3 = (par[k] for k in ("l1", "l2", "l3", "m2", "m3"))
    I1 = par["izz1"] + par["armature"]
    q1, q2, q3 = q
    c2, s2, c3 = np.cos(q2), np.sin(q2), np.cos(q3)
    c23, s23 = np.cos(q2 + q3), np.sin(q2 + q3)
    M = np.zeros((3, 3))
    M[0, 0] = (
        I1 + m2 * l2**2 / 3 * c2**2 + m3 * (l2**2 * c2**2 + l2 * l3 * c2 * c23 + l3**2 / 3 * c23**2)
    )
    M[1, 1] = m2 * l2**2 / 3 + m3 * (l2**2 + l2 * l3 * c3 + l3**2 / 3)
    M[1, 2] = M[2, 1] = m3 * (l2 * l3 * c3 / 2 + l3**2 / 3)
    M[2, 2] = m3 * l3**2 / 3
    G = np.array([0.0, g * ((m2 / 2 + m3) * l2 * c2 + m3 / 2 * l3 * c23), g * m3 / 2 * l3 * c23])
    rho = l2 * c2 + l3 * c23
    p = np.array([rho * np.cos(q1), rho * np.sin(q1), l1 + l2 * s2 + l3 * s23])
    drho = np.array([0.0, -(l2 * s2 + l3 * s23), -l3 * s23])
    J = np.zeros((3, 3))
    J[0] = drho * np.cos(q1)
    J[1] = drho * np.sin(q1)
    J[0, 0], J[1, 0] = -rho * np.sin(q1), rho * np.cos(q1)
    J[2] = [0.0, l2 * c2 + l3 * c23, l3 * c23]
    return M, G, p, J


def test_arm3_links_are_thin_uniform_rods():
    root = _xml(ARM3)
    par = _arm3_parameters()
    readme = _readme_table(ARM3.parent / "README.md")
    for key in ("l1", "l2", "l3", "m2", "m3", "izz1"):
        assert par[key] == pytest.approx(readme[key], abs=1e-12), key
    assert readme["m1"] == pytest.approx(_mass(root, "link1"), abs=1e-12)
    assert readme["I1"] == pytest.approx(par["izz1"] + par["armature"], abs=1e-12)
    for link, length, mass in (("link2", par["l2"], par["m2"]), ("link3", par["l3"], par["m3"])):
        inertia = _inertia(root, link)
        np.testing.assert_allclose(_com(root, link), [length / 2, 0, 0], atol=1e-15)
        assert inertia["ixx"] == 0.0
        assert inertia["iyy"] == pytest.approx(mass * length**2 / 12, rel=1e-15)
        assert inertia["izz"] == pytest.approx(mass * length**2 / 12, rel=1e-15)
        assert inertia["ixy"] == inertia["ixz"] == inertia["iyz"] == 0.0
    # link 1 stays on the yaw axis
    np.testing.assert_allclose(_com(root, "link1")[:2], 0.0, atol=1e-15)


def test_arm3_stretched_along_x_at_zero():
    model, data = _arm3_model()
    par = _arm3_parameters()
    pin.framesForwardKinematics(model, data, np.zeros(3))
    ee = data.oMf[model.getFrameId("ee_link")].translation
    np.testing.assert_allclose(ee, [par["l2"] + par["l3"], 0.0, par["l1"]], atol=1e-15)
    # positive shoulder angle raises the arm
    pin.framesForwardKinematics(model, data, np.array([0.0, 0.3, 0.0]))
    assert data.oMf[model.getFrameId("ee_link")].translation[2] > par["l1"]


def test_arm3_matches_the_closed_form():
    model, data = _arm3_model()
    par = _arm3_parameters()
    g = float(np.linalg.norm(model.gravity.linear))
    assert g == pytest.approx(9.81)
    fid = model.getFrameId("ee_link")
    rng = np.random.default_rng(20240611)
    h = 1e-6
    for _ in range(20):
        q = _random_q(model, rng)
        M_cf, G_cf, p_cf, J_cf = _arm3_closed_form(q, par, g)
        M = pin.crba(model, data, q)
        M = np.triu(M) + np.triu(M, 1).T
        np.testing.assert_allclose(M, M_cf, rtol=0, atol=1e-10)
        np.testing.assert_allclose(
            pin.computeGeneralizedGravity(model, data, q), G_cf, rtol=0, atol=1e-10
        )
        pin.framesForwardKinematics(model, data, q)
        np.testing.assert_allclose(data.oMf[fid].translation, p_cf, rtol=0, atol=1e-12)
        J = pin.computeFrameJacobian(model, data, q, fid, pin.LOCAL_WORLD_ALIGNED)[:3]
        np.testing.assert_allclose(J, J_cf, rtol=0, atol=1e-12)
        J_fd = np.zeros((3, 3))  # of Pinocchio's position
        J_cf_fd = np.zeros((3, 3))  # of the closed form (checks the test's own derivative)
        for k in range(3):
            dq = np.zeros(3)
            dq[k] = h
            pin.framesForwardKinematics(model, data, q + dq)
            plus = data.oMf[fid].translation.copy()
            pin.framesForwardKinematics(model, data, q - dq)
            J_fd[:, k] = (plus - data.oMf[fid].translation) / (2 * h)
            J_cf_fd[:, k] = (
                _arm3_closed_form(q + dq, par, g)[2] - _arm3_closed_form(q - dq, par, g)[2]
            ) / (2 * h)
        np.testing.assert_allclose(J, J_fd, rtol=0, atol=1e-6)
        np.testing.assert_allclose(J_cf, J_cf_fd, rtol=0, atol=1e-6)


def test_arm3_mdot_minus_2c_is_skew():
    model, data = _arm3_model()
    rng = np.random.default_rng(7)
    h = 1e-6

    def mass_matrix(q):
        M = pin.crba(model, data, q).copy()
        return np.triu(M) + np.triu(M, 1).T

    for _ in range(10):
        q = _random_q(model, rng)
        v = rng.normal(size=3)
        M_dot = (mass_matrix(q + h * v) - mass_matrix(q - h * v)) / (2 * h)
        C = pin.computeCoriolisMatrix(model, data, q, v).copy()
        N = M_dot - 2 * C
        assert np.abs(N).max() > 1e-3  # not trivially zero
        np.testing.assert_allclose(N + N.T, 0.0, atol=1e-7)


# --------------------------------------------------------------------------- diff_drive


def _diff_drive_q(model, rng, x=0.0, y=0.0, theta=0.0):
    q = pin.neutral(model)
    q[:4] = [x, y, np.cos(theta), np.sin(theta)]
    for name in ("left_wheel_joint", "right_wheel_joint"):
        i = model.joints[model.getJointId(name)].idx_q
        a = rng.uniform(-np.pi, np.pi)
        q[i : i + 2] = [np.cos(a), np.sin(a)]
    return q


def test_diff_drive_mass_com_and_inertia_match_readme():
    readme = _readme_table(DIFF_DRIVE.parent / "README.md")
    m, d, I0 = readme["mass"], readme["d"], readme["I0"]
    model = pin.buildModelFromUrdf(str(DIFF_DRIVE), pin.JointModelPlanar())
    data = model.createData()
    assert model.nv == 5 and model.names[1] == "root_joint"
    assert pin.computeTotalMass(model) == pytest.approx(m, abs=1e-12)
    rng = np.random.default_rng(3)
    for _ in range(5):
        # wheels at any angle, root anywhere
        q = _diff_drive_q(model, rng, *rng.uniform(-2, 2, size=2), rng.uniform(-np.pi, np.pi))
        com_world = pin.centerOfMass(model, data, q)
        com_base = data.oMi[1].actInv(com_world)
        np.testing.assert_allclose(com_base[:2], [d, 0.0], atol=1e-12)
        M = pin.crba(model, data, q)
        M = np.triu(M) + np.triu(M, 1).T
        # planar root velocity (v_x, v_y, omega) in the base frame: the composite
        # rigid-body inertia of the whole robot at the axle midpoint
        np.testing.assert_allclose(
            M[:3, :3], [[m, 0, 0], [0, m, m * d], [0, m * d, I0]], rtol=0, atol=1e-9
        )
        # the same from Pinocchio's composite inertia of the root subtree
        Y = data.Ycrb[1]
        assert Y.mass == pytest.approx(m, abs=1e-12)
        np.testing.assert_allclose(Y.lever[:2], [d, 0.0], atol=1e-12)
        assert Y.matrix()[5, 5] == pytest.approx(I0, abs=1e-9)


def test_diff_drive_wheels_track_and_top_plate_match_readme():
    readme = _readme_table(DIFF_DRIVE.parent / "README.md")
    model = pin.buildModelFromUrdf(str(DIFF_DRIVE), pin.JointModelPlanar())
    geom = pin.buildGeomFromUrdf(model, str(DIFF_DRIVE), pin.GeometryType.COLLISION)
    for name, side in (("left_wheel_joint", 1.0), ("right_wheel_joint", -1.0)):
        jid = model.getJointId(name)
        placement = model.jointPlacements[jid]
        np.testing.assert_allclose(
            placement.translation, [0.0, side * readme["half_track"], 0.0], atol=1e-15
        )
        np.testing.assert_allclose(placement.rotation, np.eye(3), atol=1e-15)
        wheels = [g for g in geom.geometryObjects if g.parentJoint == jid]
        assert len(wheels) == 1
        assert type(wheels[0].geometry).__name__ == "Cylinder"
        assert wheels[0].geometry.radius == pytest.approx(readme["wheel_radius"], abs=1e-15)
        # the cylinder's axis is the wheel axle (base y)
        axis = wheels[0].placement.rotation[:, 2]
        np.testing.assert_allclose(np.abs(axis), [0.0, 1.0, 0.0], atol=1e-12)
    top = model.frames[model.getFrameId("top_plate")]
    assert top.parentJoint == 1
    np.testing.assert_allclose(
        top.placement.translation, [0.0, 0.0, readme["top_plate_height"]], atol=1e-15
    )
    # the wheels and the skid touch the same ground plane, R_w below the axle
    root = _xml(DIFF_DRIVE)
    caster_z = _joint_xyz(root, "caster_joint")[2]
    caster_r = float(_link(root, "caster").find("collision/geometry/sphere").get("radius"))
    assert caster_z - caster_r == pytest.approx(-readme["wheel_radius"], abs=1e-15)


# --------------------------------------------------------------------------- visual-only robots


def test_pvtol_conventions():
    model = pin.buildModelFromUrdf(str(PVTOL))
    data = model.createData()
    assert list(model.names)[1:] == ["x_joint", "z_joint", "pitch_joint"]
    assert model.nq == model.nv == 3
    x, z, theta = 0.4, 1.2, 0.3
    pin.framesForwardKinematics(model, data, np.array([x, z, theta]))
    body = data.oMf[model.getFrameId("body")]
    np.testing.assert_allclose(body.translation, [x, 0.0, z], atol=1e-15)
    # thrust (body z) tilts to (-sin, cos) in the x-z plane; the right rotor rises
    np.testing.assert_allclose(body.rotation[:, 2], [-np.sin(theta), 0, np.cos(theta)], atol=1e-15)
    right = data.oMf[model.getFrameId("right_rotor")].translation
    left = data.oMf[model.getFrameId("left_rotor")].translation
    assert right[2] > left[2]


def test_cart_pendulum_conventions():
    model = pin.buildModelFromUrdf(str(CART_PENDULUM))
    data = model.createData()
    assert list(model.names)[1:] == ["cart_joint", "pole_joint"]
    root = _xml(CART_PENDULUM)
    L = _joint_xyz(root, "bob_joint")[2]
    pivot = _joint_xyz(root, "pole_joint")[2]
    assert L == pytest.approx(1.0)
    x, phi = 0.7, 0.4
    pin.framesForwardKinematics(model, data, np.array([x, phi]))
    bob = data.oMf[model.getFrameId("bob")].translation
    np.testing.assert_allclose(bob, [x + L * np.sin(phi), 0.0, pivot + L * np.cos(phi)], atol=1e-15)


def test_loading_a_robot_twice_gives_independent_copies(tmp_path):
    """The URDF cache hands out copies: changing one robot leaves the next load alone."""
    import shutil

    from nhpbc.robots import load_robot

    source = tmp_path / "arm3.urdf"
    shutil.copy(URDF_DIR / "arm3" / "arm3.urdf", source)
    first = load_robot(str(source))
    first.model.armature[:] = 7.0
    second = load_robot(str(source))
    assert not np.any(second.model.armature == 7.0)
    assert second.model is not first.model
    # An edited file is parsed again (the cache keys on modification time and size).
    text = source.read_text().replace('name="arm3"', 'name="arm3_edited"', 1)
    source.write_text(text)
    assert load_robot(str(source)).name == "arm3_edited"


# --------------------------------------------------------------------------- planar3

PLANAR3 = URDF_DIR / "planar3" / "planar3.urdf"


def _planar3_closed_form(q: np.ndarray, L: float, m: float, I: float, c: float):
    """M(q), g(q) and the tip of a planar 3R arm, written out by hand (angles from +z, towards +x).

    Link k points along (sin φ_k, cos φ_k) in (x, z), φ_k = q_1 + … + q_k; its
    centre of mass is c along it. M = Σ m J_kᵀ J_k + I j_kᵀ j_k with J_k the
    centre of mass's Jacobian and j_k = (1, …, 1, 0, …) the link's angular rate.
    """
    phi = np.cumsum(q)
    M = np.zeros((3, 3))
    g = np.zeros(3)
    for k in range(3):
        J = np.zeros((2, 3))  # rows: x, z
        for i in range(k + 1):
            # ∂(position of COM k)/∂q_i: every link from i to k turns.
            for j in range(i, k + 1):
                length = c if j == k else L
                J[0, i] += length * np.cos(phi[j])
                J[1, i] += -length * np.sin(phi[j])
        rate = np.array([1.0 if i <= k else 0.0 for i in range(3)])
        M += m * J.T @ J + I * np.outer(rate, rate)
        g += m * 9.81 * J[1]  # ∂(m g z_com)/∂q
    tip = np.array([L * np.sum(np.sin(phi)), L * np.sum(np.cos(phi))])
    return M, g, tip


def test_planar3_matches_the_hand_written_planar_arm():
    readme = _readme_table(PLANAR3.parent / "README.md")
    L, m, I, c = readme["link_length"], readme["link_mass"], readme["link_inertia"], readme["com"]
    model = pin.buildModelFromUrdf(str(PLANAR3))
    data = model.createData()
    frame = model.getFrameId("ee_link")
    rng = np.random.default_rng(14)
    for _ in range(8):
        q = rng.uniform(-3.0, 3.0, 3)
        M, g, tip = _planar3_closed_form(q, L, m, I, c)
        assert np.allclose(pin.crba(model, data, q), M, atol=1e-12)
        assert np.allclose(pin.computeGeneralizedGravity(model, data, q), g, atol=1e-10)
        pin.framesForwardKinematics(model, data, q)
        position = data.oMf[frame].translation
        assert np.allclose(position[[0, 2]], tip, atol=1e-12) and abs(position[1]) < 1e-12


def test_planar3_starts_where_the_paper_says():
    """The peer's rest angles and bases give its published end-effector starts."""
    readme = _readme_table(PLANAR3.parent / "README.md")
    L, m, I, c = readme["link_length"], readme["link_mass"], readme["link_inertia"], readme["com"]
    for base, q, expected in (
        ((0.5, -1.0), (np.pi / 2, -0.1, 0.1), (1.9975, -0.9501)),
        ((-1.5, 0.5), (-0.1, -0.2, -0.3), (-1.9800, 1.8878)),
    ):
        tip = np.array(base) + _planar3_closed_form(np.array(q), L, m, I, c)[2]
        assert np.allclose(tip, expected, atol=1e-4)
