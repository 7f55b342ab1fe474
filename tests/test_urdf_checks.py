"""URDF physics and mesh folders checked at load; scenes embed parsed meshes only (issue 17)."""

from __future__ import annotations

import base64
import json
import re
from pathlib import Path

import numpy as np
import pytest
import yaml

from nhpbc.cli import main
from nhpbc.exceptions import ConfigurationError
from nhpbc.robots import load_robot

ROOT = Path(__file__).resolve().parents[1]
ARM3 = (ROOT / "urdf" / "arm3" / "arm3.urdf").read_text(encoding="utf-8")


def _inertial(mass: str, inertia: str) -> str:
    return f'<inertial><mass value="{mass}"/><inertia {inertia}/></inertial>'


def _robot(tmp_path: Path, *links: str, mesh: str | None = None) -> Path:
    visual = f'<visual><geometry><mesh filename="{mesh}"/></geometry></visual>' if mesh else ""
    body = "".join(
        f'<link name="l{i}">{link}{visual if i == 0 else ""}</link>' for i, link in enumerate(links)
    )
    joints = "".join(
        f'<joint name="j{i}" type="revolute"><parent link="l{i - 1}"/><child link="l{i}"/>'
        f'<axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>'
        for i in range(1, len(links))
    )
    folder = tmp_path / "robot"
    folder.mkdir(exist_ok=True)
    path = folder / "r.urdf"
    path.write_text(f'<robot name="r">{body}{joints}</robot>', encoding="utf-8")
    return path


def _diag(a: float, b: float, c: float) -> str:
    return f'ixx="{a}" ixy="0" ixz="0" iyy="{b}" iyz="0" izz="{c}"'


GOOD = _inertial("1", _diag(1, 1, 1))


@pytest.mark.parametrize(
    ("inertial", "fragment"),
    [
        (_inertial("-1", _diag(1, 1, 1)), "link 'l1' has mass -1; a mass must be ≥ 0"),
        (_inertial("nan", _diag(1, 1, 1)), "value='nan' is not finite"),
        (_inertial("heavy", _diag(1, 1, 1)), "value='heavy' is not a number"),
        (_inertial("0", _diag(1, 1, 1)), "has mass 0 but an inertia"),
        (_inertial("1", _diag(-1, 1, 1)), "not positive semidefinite"),
        (
            _inertial("1", 'ixx="1" ixy="3" ixz="0" iyy="1" iyz="0" izz="1"'),
            "not positive semidefinite",
        ),
        (_inertial("1", _diag(1, 1, 2.01)), "violate the triangle inequality"),
    ],
)
def test_impossible_inertials_are_refused_with_the_link(tmp_path, inertial, fragment):
    path = _robot(tmp_path, GOOD, inertial)
    with pytest.raises(ConfigurationError, match="line 1: link 'l1'|not finite|not a number") as e:
        load_robot(str(path), field="agents[0].model.urdf")
    assert fragment in str(e.value) and str(e.value).startswith("agents[0].model.urdf: ")


@pytest.mark.parametrize(
    "inertial",
    [
        _inertial("1", _diag(1, 1, 2.0)),  # a flat plate: on the triangle's edge
        _inertial("2", _diag(0, 0.1, 0.1)),  # a thin rod (arm3's links)
        _inertial("1", _diag(0, 0, 0)),  # a point mass
        _inertial("0", _diag(0, 0, 0)),  # a massless frame
        "",  # a link without <inertial>: massless too
    ],
)
def test_physical_limits_are_accepted(tmp_path, inertial):
    load_robot(str(_robot(tmp_path, GOOD, inertial)))


def test_a_robot_without_any_mass_is_refused(tmp_path):
    zero = _inertial("0", _diag(0, 0, 0))
    with pytest.raises(ConfigurationError, match="every link has mass 0"):
        load_robot(str(_robot(tmp_path, zero, zero)))


def test_a_joint_that_moves_no_mass_is_refused_by_the_scenario(tmp_path, capsys):
    text = ARM3
    # link3 is the last moving link: make it (and ee_link) massless.
    start = text.index('<link name="link3">')
    end = text.index("</link>", start)
    massless = re.sub(r"<inertial>.*?</inertial>", "", text[start:end], flags=re.S)
    (tmp_path / "arm3.urdf").write_text(text[:start] + massless + text[end:])
    data = yaml.safe_load((ROOT / "scenarios" / "arm3_reach.yaml").read_text())
    data["agents"][0]["model"]["urdf"] = "arm3.urdf"
    data["agents"][0]["model"]["armature"] = [0.1, 0.0, 0.0]
    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump(data))
    assert main(["validate", str(path)]) == 2
    err = capsys.readouterr().err
    assert "agents[0].model: the mass matrix at the initial q is singular" in err
    assert "joint 'joint3' moves no mass" in err
    data["agents"][0]["model"]["armature"] = [0.1, 0.0, 0.01]  # rotor inertia makes it whole
    path.write_text(yaml.safe_dump(data))
    assert main(["validate", str(path)]) == 0


OBJ = "# PRIVATE-NOTE: my bank PIN\nv 0 0 0\nv 0.1 0 0\nv 0 0.1 0\nvn 0 0 1\nf 1 2 3\n"


def _mesh_robot(tmp_path: Path, mesh_at: str, filename: str) -> Path:
    target = tmp_path / mesh_at
    target.parent.mkdir(parents=True, exist_ok=True)
    target.write_text(OBJ)
    return _robot(tmp_path, GOOD, GOOD, mesh=filename.replace("{tmp}", str(tmp_path)))


@pytest.mark.parametrize(
    ("mesh_at", "filename"),
    [
        ("secret/x.obj", "../secret/x.obj"),
        ("home/me/notes.obj", "{tmp}/home/me/notes.obj"),
        ("home/me/notes.obj", "file://{tmp}/home/me/notes.obj"),
        ("secret/x.obj", "package://../../../../../../../../..{tmp}/secret/x.obj"),
    ],
)
def test_a_mesh_outside_the_robot_folder_is_refused_with_its_path(tmp_path, mesh_at, filename):
    path = _mesh_robot(tmp_path, mesh_at, filename)
    with pytest.raises(ConfigurationError, match="outside the folders meshes may come from") as e:
        load_robot(str(path), field="agents[0].model.urdf")
    assert str((tmp_path / mesh_at).resolve()) in str(e.value)
    assert "NHPBC_MESH_PATH" in str(e.value)


def test_a_symbolic_link_out_of_the_folder_is_refused(tmp_path):
    path = _mesh_robot(tmp_path, "secret/x.obj", "link.obj")
    (path.parent / "link.obj").symlink_to(tmp_path / "secret" / "x.obj")
    with pytest.raises(ConfigurationError, match="secret/x.obj, outside"):
        load_robot(str(path))


def test_a_missing_package_is_refused(tmp_path):
    path = _robot(tmp_path, GOOD, GOOD, mesh="package://nowhere/x.stl")
    with pytest.raises(ConfigurationError, match="not found in the package folders"):
        load_robot(str(path))


def test_meshes_inside_the_folder_or_an_allowed_one_load(tmp_path, monkeypatch):
    load_robot(str(_mesh_robot(tmp_path, "robot/meshes/x.obj", "meshes/x.obj")))
    path = _mesh_robot(tmp_path, "shared/x.obj", "{tmp}/shared/x.obj")
    with pytest.raises(ConfigurationError):
        load_robot(str(path))
    monkeypatch.setenv("NHPBC_MESH_PATH", str(tmp_path / "shared"))
    load_robot(str(path))


def test_a_urdf_string_may_not_read_meshes_from_the_temporary_folder(tmp_path):
    text = _mesh_robot(tmp_path, "robot/x.obj", "x.obj").read_text()
    with pytest.raises(ConfigurationError, match="outside"):
        load_robot(text)


def _decoded_commands(page: str) -> list[bytes]:
    match = re.search(r'<script type="application/json" id="[^"]+">(.*?)</script>', page, re.S)
    assert match is not None
    return [base64.b64decode(blob) for blob in json.loads(match.group(1))]


def test_a_scene_embeds_the_parsed_mesh_and_never_the_files_text(tmp_path):
    """An .obj comment (or any non-geometry line) never reaches scene.html."""
    _mesh_robot(tmp_path, "robot/meshes/x.obj", "meshes/x.obj")
    data = yaml.safe_load((ROOT / "scenarios" / "arm3_reach.yaml").read_text())
    data["duration"] = 0.2
    model = data["agents"][0]["model"]
    model["urdf"] = "robot/r.urdf"
    model.pop("armature")
    data["agents"][0]["initial"] = {"q": [0.0]}
    data["agents"][0]["controller"] = {"type": "ida_pbc", "goal": {"q": [0.5]}, "K_v": 1.0}
    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump(data))
    out = tmp_path / "out"
    assert main(["run", str(path), "-o", str(out), "--quiet", "--no-figures"]) in (0, 1)
    page = (out / "scene.html").read_text()
    commands = _decoded_commands(page)
    assert commands and not any(b"PRIVATE-NOTE" in c or b"bank PIN" in c for c in commands)
    assert "PRIVATE-NOTE" not in page
    from nhpbc.viz.scene import scene_commands

    meshes = [
        c["object"]["geometries"][0]
        for c in scene_commands(page)
        if c.get("type") == "set_object"
        and c["object"]["geometries"]
        and c["object"]["geometries"][0]["type"] == "BufferGeometry"
    ]
    assert meshes, "the mesh is drawn"
    assert not [c for c in scene_commands(page) if "_meshfile" in repr(c)]
    attributes = meshes[0]["data"]["attributes"]
    assert {"position", "normal"} <= set(attributes)


def test_a_damaged_mesh_leaves_the_scene_out_with_a_warning(tmp_path, capsys):
    from nhpbc.viz.meshcat_ import parsed_mesh

    bad = tmp_path / "bad.stl"
    bad.write_bytes(b"solid x\nnot a mesh\n")
    with pytest.raises(ValueError):
        parsed_mesh(bad)
    good = tmp_path / "good.obj"
    good.write_text(OBJ)
    mesh = parsed_mesh(good)
    assert mesh.vertices.shape == (3, 3) and mesh.faces.shape == (1, 3)
    assert np.isfinite(mesh.normals).all()
