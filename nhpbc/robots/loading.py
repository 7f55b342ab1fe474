"""Loading robots from URDF: a file, a URDF string, or an example-robot-data name.

yourdfpy validates the description first, so a malformed file gets a readable
error; Pinocchio then builds the kinematic model and the collision and visual
geometry. example-robot-data 6 ships no Python module: its files are found
through the package metadata, and its ``share`` folder is passed to Pinocchio
as the package directory so that ``package://`` mesh paths resolve.

Before Pinocchio reads anything, the URDF's physics is checked link by link
(:func:`inertial_problem`: masses ≥ 0, a massless link without inertia,
principal moments ≥ 0 that satisfy the triangle inequality) and every mesh
it names must lie inside an allowed folder (:func:`mesh_problem`): the
URDF's own folder tree, a ``package://`` folder nhpbc knows
(example-robot-data, the ``package_dirs`` given by the caller), or a folder
listed in the environment variable :data:`MESH_PATH_VARIABLE`. A mesh
anywhere else (``../secret/x.stl``, ``/home/me/notes.obj``, a link out of the
tree) is refused with its path, so that no private file is read into a
robot or a scene.
"""

from __future__ import annotations

import importlib.metadata
import math
import os
import tempfile
from collections import OrderedDict
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from ..exceptions import ConfigurationError, NotFound

#: example-robot-data robots nhpbc knows by name: name → path below ``robots/``.
EXAMPLE_ROBOTS: Mapping[str, str] = {
    "ur3": "ur_description/urdf/ur3_robot.urdf",
    "ur5": "ur_description/urdf/ur5_robot.urdf",
    "ur10": "ur_description/urdf/ur10_robot.urdf",
    "panda": "panda_description/urdf/panda.urdf",
    "kinova": "kinova_description/robots/kinova.urdf",
    "double_pendulum": "double_pendulum_description/urdf/double_pendulum.urdf",
}


#: Environment variable: more folders meshes may come from (os.pathsep-separated).
MESH_PATH_VARIABLE = "NHPBC_MESH_PATH"


@dataclass
class RobotDescription:
    """A robot loaded from URDF.

    Attributes:
        name: the robot's name (URDF ``<robot name>``).
        model: Pinocchio kinematic/dynamic model.
        collision_model: Pinocchio collision geometry.
        visual_model: Pinocchio visual geometry.
        source: where it came from (a path, ``"<string>"`` or an example-robot-data name).
        urdf_path: the URDF file (a temporary copy for a string source).
        package_dirs: folders Pinocchio searched for ``package://`` paths.
        locked_joints: joints removed by model reduction, with their values.
    """

    name: str
    model: pin.Model
    collision_model: pin.GeometryModel
    visual_model: pin.GeometryModel
    source: str
    urdf_path: Path
    package_dirs: list[str] = field(default_factory=list)
    locked_joints: dict[str, float] = field(default_factory=dict)

    @property
    def joint_names(self) -> list[str]:
        """Names of the movable joints, in q order."""
        return [str(name) for name in list(self.model.names)[1:]]

    @property
    def frame_names(self) -> list[str]:
        """Names of every frame (links, joints, fixed frames)."""
        return [str(frame.name) for frame in self.model.frames]


@lru_cache(maxsize=1)
def example_robot_data_share() -> Path | None:
    """The ``share`` folder of example-robot-data, or None when not installed."""
    try:
        distribution = importlib.metadata.distribution("example-robot-data")
    except importlib.metadata.PackageNotFoundError:
        return None
    for entry in distribution.files or ():
        parts = Path(str(entry)).parts
        if "example-robot-data" in parts and "robots" in parts:
            index = parts.index("example-robot-data")
            share = Path(str(distribution.locate_file(Path(*parts[:index]))))
            if share.is_dir():
                return share
    return None


def example_robot_path(name: str, field: str = "robot") -> Path:
    """URDF path of an example-robot-data robot known by name."""
    share = example_robot_data_share()
    if share is None:
        raise ConfigurationError(
            field, "example-robot-data is not installed", "pip install example-robot-data"
        )
    if name not in EXAMPLE_ROBOTS:
        raise NotFound(field, "example-robot-data robot", name, sorted(EXAMPLE_ROBOTS))
    path = share / "example-robot-data" / "robots" / EXAMPLE_ROBOTS[name]
    if not path.is_file():
        raise NotFound(field, "URDF file", str(path))
    return path


def available_example_robots() -> dict[str, Path]:
    """Known example-robot-data robots whose URDF is installed, by name."""
    found = {}
    for name in EXAMPLE_ROBOTS:
        try:
            found[name] = example_robot_path(name)
        except ConfigurationError:
            continue
    return found


#: SHA-256 digests of the shipped URDF files that yourdfpy validated
#: (``urdf/validated.sha256``; ``tests/test_urdf_files.py`` validates every
#: entry again). Importing yourdfpy takes 0.7 s of CPU (trimesh, scipy,
#: networkx), more than loading a 1000-robot team; a shipped file that is
#: byte for byte one of these skips it, an edited or a user's file does not.
VALIDATED_DIGESTS = Path(__file__).resolve().parents[2] / "urdf" / "validated.sha256"


@lru_cache(maxsize=1)
def _validated_digests() -> frozenset[str]:
    try:
        lines = VALIDATED_DIGESTS.read_text(encoding="utf-8").splitlines()
    except OSError:
        return frozenset()
    return frozenset(line.split()[0] for line in lines if line.strip())


def _already_validated(path: Path) -> bool:
    """``path`` holds exactly one of the shipped files yourdfpy validated."""
    import hashlib

    digests = _validated_digests()
    if not digests:
        return False
    try:
        digest = hashlib.sha256(path.read_bytes()).hexdigest()
    except OSError:
        return False
    return digest in digests


def _validate_urdf(path: Path, field: str, mesh_roots: Sequence[str] = ()) -> None:
    """Check the XML strictly, then the URDF structure with yourdfpy.

    yourdfpy alone recovers from broken XML and only logs, so the XML is
    parsed first without recovery: its error has the line and column. Then
    yourdfpy's own checks (joints naming existing links, a single root, ...)
    run, and what they log becomes the message (skipped for a shipped file
    yourdfpy validated, see :data:`VALIDATED_DIGESTS`).
    """
    import logging

    from lxml import etree

    fix = "fix the URDF at the place named above"
    try:
        tree = etree.parse(str(path), etree.XMLParser(recover=False, remove_comments=True))
    except etree.XMLSyntaxError as error:
        line, column = error.position
        raise ConfigurationError(
            field, f"malformed URDF {path}, line {line}, column {column}: {error.msg}", fix
        ) from error
    problem = _structure_problem(tree.getroot()) or inertial_problem(tree.getroot())
    if problem is not None:
        raise ConfigurationError(field, f"invalid URDF {path}: {problem}", fix)
    problem = mesh_problem(tree.getroot(), path, mesh_roots)
    if problem is not None:
        raise ConfigurationError(
            field,
            f"URDF {path}: {problem}",
            "keep meshes inside the URDF's folder or a package folder, or allow their folder "
            f"in {MESH_PATH_VARIABLE}",
        )
    if _already_validated(path):
        return
    import yourdfpy

    messages: list[str] = []

    class _Collect(logging.Handler):
        def emit(self, record: logging.LogRecord) -> None:
            if record.levelno >= logging.WARNING:
                messages.append(record.getMessage())

    logger = logging.getLogger("yourdfpy")
    handler = _Collect()
    logger.addHandler(handler)
    propagate, logger.propagate = logger.propagate, False
    try:
        urdf = yourdfpy.URDF.load(
            str(path), build_scene_graph=False, load_meshes=False, build_collision_scene_graph=False
        )
        valid = urdf.validate()
    except Exception as error:  # yourdfpy raises ValueError, KeyError, AttributeError, ...
        detail = str(error).strip() or type(error).__name__
        raise ConfigurationError(field, f"invalid URDF {path}: {detail}", fix) from error
    finally:
        logger.removeHandler(handler)
        logger.propagate = propagate
    if not valid:
        detail = "; ".join(messages) or "yourdfpy's validation failed"
        raise ConfigurationError(field, f"invalid URDF {path}: {detail}", fix)


def _structure_problem(root: Any) -> str | None:
    """First structural error of a URDF tree (line numbers included), or None."""
    if root.tag != "robot":
        return f"line {root.sourceline}: the root element is <{root.tag}>, not <robot>"
    links = [link.get("name") for link in root.findall("link")]
    children: set[str] = set()
    for joint in root.findall("joint"):
        name = joint.get("name")
        for role in ("parent", "child"):
            element = joint.find(role)
            link = None if element is None else element.get("link")
            if link not in links:
                return (
                    f"line {joint.sourceline}: joint '{name}' has {role} link '{link}', "
                    f"which does not exist (links: {', '.join(map(str, links))})"
                )
        children.add(str(joint.find("child").get("link")))
    for capsule in root.iter("capsule"):
        return (
            f"line {capsule.sourceline}: <capsule> is not supported (Pinocchio's parser "
            "drops it silently); use a cylinder"
        )
    roots = [link for link in links if link not in children]
    if len(roots) != 1:
        return f"the links form {len(roots)} trees (roots: {', '.join(map(str, roots))}), not one"
    return None


def _number(element: Any, attribute: str) -> float:
    text = element.get(attribute, "0")
    try:
        value = float(text)
    except ValueError:
        raise ValueError(f"{attribute}={text!r} is not a number") from None
    if not math.isfinite(value):
        raise ValueError(f"{attribute}={text!r} is not finite")
    return value


def inertial_problem(root: Any) -> str | None:
    """First physically impossible ``<inertial>`` of a URDF tree, or None.

    A link's mass must be ≥ 0; a link of mass 0 is a massless frame and must
    have no inertia. The inertia matrix, symmetric by construction, must
    have principal moments ≥ 0 that satisfy the triangle inequality
    (each at most the sum of the other two), as every rigid body's do; a thin
    rod (one moment 0, the others equal) and a point mass (all 0) are the
    limits allowed. A tolerance of 0.1 % of the trace absorbs rounded numbers.
    A robot whose links all have mass 0 is refused too.
    """
    total = 0.0
    for link in root.findall("link"):
        inertial = link.find("inertial")
        if inertial is None:
            continue
        name, line = link.get("name"), inertial.sourceline
        where = f"line {line}: link '{name}'"
        mass_element = inertial.find("mass")
        inertia_element = inertial.find("inertia")
        try:
            mass = 0.0 if mass_element is None else _number(mass_element, "value")
            keys = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")
            values = (
                dict.fromkeys(keys, 0.0)
                if inertia_element is None
                else {key: _number(inertia_element, key) for key in keys}
            )
        except ValueError as error:
            return f"{where}: {error}"
        inertia = np.array(
            [
                [values["ixx"], values["ixy"], values["ixz"]],
                [values["ixy"], values["iyy"], values["iyz"]],
                [values["ixz"], values["iyz"], values["izz"]],
            ]
        )
        if mass < 0.0:
            return f"{where} has mass {mass:g}; a mass must be ≥ 0 (0 for a massless frame)"
        if mass == 0.0:
            if np.any(inertia != 0.0):
                return f"{where} has mass 0 but an inertia; a massless frame has neither"
            continue
        total += mass
        moments = np.linalg.eigvalsh(inertia)
        tolerance = 1e-3 * max(float(np.sum(np.abs(moments))), 1e-300)
        if moments[0] < -tolerance:
            shown = ", ".join(f"{m:.4g}" for m in moments)
            return f"{where}: the inertia is not positive semidefinite (principal moments {shown})"
        if moments[2] > moments[0] + moments[1] + tolerance:
            shown = ", ".join(f"{m:.4g}" for m in moments)
            return (
                f"{where}: the principal moments ({shown}) violate the triangle inequality "
                "(the largest must not exceed the sum of the other two)"
            )
    if root.findall("link") and total == 0.0 and root.findall("link/inertial"):
        return "every link has mass 0: the robot has no mass to simulate"
    return None


def mesh_roots(path: Path | None, package_dirs: Sequence[str | Path]) -> list[Path]:
    """Folders meshes may come from: the URDF's folder, package folders, the variable."""
    roots = [Path(d) for d in package_dirs]
    if path is not None:
        roots.insert(0, Path(path).parent)
    roots += [Path(d) for d in os.environ.get(MESH_PATH_VARIABLE, "").split(os.pathsep) if d]
    return [Path(os.path.realpath(root)) for root in roots]


def _inside(path: Path, roots: Sequence[Path]) -> bool:
    real = Path(os.path.realpath(path))
    return any(real == root or root in real.parents for root in roots)


def resolve_mesh(filename: str, urdf_path: Path, package_dirs: Sequence[str | Path]) -> Path:
    """Where Pinocchio would look for a mesh: ``package://``, ``file://``, absolute, relative."""
    if filename.startswith("package://"):
        rest = filename.removeprefix("package://")
        for folder in package_dirs:
            candidate = Path(folder) / rest
            if candidate.exists():
                return candidate
        raise FileNotFoundError(
            f"not found in the package folders ({', '.join(map(str, package_dirs))})"
        )
    if filename.startswith("file://"):
        filename = filename.removeprefix("file://")
    path = Path(filename)
    return path if path.is_absolute() else urdf_path.parent / path


def mesh_problem(root: Any, path: Path, roots: Sequence[str | Path]) -> str | None:
    """First mesh of a URDF tree outside the allowed folders ``roots``, or None.

    ``roots`` are the package folders searched for ``package://`` paths and
    the folders meshes may lie in (real paths are compared, so neither ``..``
    nor a symbolic link leads out of them).
    """
    allowed = [Path(os.path.realpath(r)) for r in roots]
    for mesh in root.iter("mesh"):
        filename = str(mesh.get("filename", ""))
        try:
            target = resolve_mesh(filename, path, [str(r) for r in roots])
        except FileNotFoundError as error:
            return f"line {mesh.sourceline}: mesh '{filename}' {error}"
        if not _inside(target, allowed):
            shown = os.path.realpath(target)
            return (
                f"line {mesh.sourceline}: mesh '{filename}' is {shown}, outside the folders "
                f"meshes may come from ({', '.join(map(str, allowed))})"
            )
    return None


def load_robot(
    source: str | Path,
    locked_joints: Mapping[str, float] | Sequence[str] = (),
    field: str = "urdf",
    package_dirs: Sequence[str | Path] = (),
    locked_field: str | None = None,
) -> RobotDescription:
    """Load a robot from a URDF path, a URDF string, or an example-robot-data name.

    Args:
        source: a path to a ``.urdf`` file, the XML text of a URDF (starts
            with ``<``), or a name from :data:`EXAMPLE_ROBOTS`.
        locked_joints: joints to remove by Pinocchio's model reduction, as
            names (locked at 0) or a mapping name → value.
        field: name of the YAML field in error messages.
        package_dirs: extra folders for ``package://`` paths.
        locked_field: name of ``locked_joints`` in error messages
            (default ``<field>.locked_joints``).

    Raises:
        NotFound: the file, robot name or a locked joint does not exist.
        ConfigurationError: the URDF is malformed or Pinocchio rejects it.
    """
    text = str(source)
    dirs = [str(d) for d in package_dirs]
    share = example_robot_data_share()
    if text.lstrip().startswith("<"):
        handle = tempfile.NamedTemporaryFile("w", suffix=".urdf", delete=False, encoding="utf-8")
        with handle:
            handle.write(text)
        path = Path(handle.name)
        label = "<string>"
    elif text.endswith(".urdf") or "/" in text or Path(text).suffix:
        path = Path(text)
        if not path.is_file():
            raise NotFound(field, "URDF file", text)
        label = text
        dirs.append(str(path.parent))
    else:
        path = example_robot_path(text, field)
        label = text
    if share is not None:
        dirs.append(str(share))
    # Meshes may come from the URDF's folder (in dirs for a file), the package
    # folders, and the folders the user lists in NHPBC_MESH_PATH.
    allowed = [str(p) for p in mesh_roots(None, dirs)]
    # A team of many copies of one robot parses its URDF once: the loaded
    # models are cached by file (and its modification time and size), locked
    # joints and package folders, and every call gets its own copies.
    if label == "<string>":
        key: tuple[Any, ...] = (text, repr(locked_joints), tuple(dirs), tuple(allowed))
    else:
        stat = path.stat()
        key = (
            str(path.resolve()),
            stat.st_mtime_ns,
            stat.st_size,
            repr(locked_joints),
            tuple(dirs),
            tuple(allowed),
        )
    cached = _LOADED.get(key)
    if cached is not None:
        _LOADED.move_to_end(key)
        return _copy(cached, label, path)
    _validate_urdf(path, field, allowed)
    try:
        model = pin.buildModelFromUrdf(str(path))
        collision = pin.buildGeomFromUrdf(
            model, str(path), pin.GeometryType.COLLISION, package_dirs=dirs
        )
        visual = pin.buildGeomFromUrdf(model, str(path), pin.GeometryType.VISUAL, package_dirs=dirs)
    except (RuntimeError, ValueError) as error:
        raise ConfigurationError(field, f"Pinocchio cannot load {path}: {error}") from error
    locked = _lock(model, locked_joints, locked_field or f"{field}.locked_joints")
    if locked:
        q_ref = pin.neutral(model)
        for name, value in locked.items():
            joint = model.getJointId(name)
            q_ref[model.idx_qs[joint]] = value
        ids = [model.getJointId(name) for name in locked]
        model, (collision, visual) = pin.buildReducedModel(model, [collision, visual], ids, q_ref)
    robot = RobotDescription(
        name=str(model.name),
        model=model,
        collision_model=collision,
        visual_model=visual,
        source=label,
        urdf_path=path,
        package_dirs=dirs,
        locked_joints=locked,
    )
    _LOADED[key] = robot
    if len(_LOADED) > _CACHE_SIZE:
        _LOADED.popitem(last=False)
    return _copy(robot, label, path)


#: Robots loaded so far (pristine: callers get copies), least recently used first.
_LOADED: OrderedDict[tuple[Any, ...], RobotDescription] = OrderedDict()
_CACHE_SIZE = 64


def _copy(robot: RobotDescription, label: str, path: Path) -> RobotDescription:
    """A robot of its own: Pinocchio's model and geometry copied (deep, cheap)."""
    return RobotDescription(
        name=robot.name,
        model=robot.model.copy(),
        collision_model=robot.collision_model.copy(),
        visual_model=robot.visual_model.copy(),
        source=label,
        urdf_path=path,
        package_dirs=list(robot.package_dirs),
        locked_joints=dict(robot.locked_joints),
    )


def _lock(
    model: pin.Model, locked_joints: Mapping[str, float] | Sequence[str], field: str
) -> dict[str, float]:
    if isinstance(locked_joints, Mapping):
        locked = {str(k): float(v) for k, v in locked_joints.items()}
    else:
        locked = {str(name): 0.0 for name in locked_joints}
    names = [str(n) for n in list(model.names)[1:]]
    for name in locked:
        if name not in names:
            raise NotFound(field, "joint", name, names)
        joint = model.joints[model.getJointId(name)]
        if joint.nq != 1:
            raise ConfigurationError(
                f"{field}.{name}",
                "only one-coordinate joints can be locked at a value",
            )
    return locked


def world_placement(position: npt.ArrayLike = (0.0, 0.0, 0.0), yaw: float = 0.0) -> pin.SE3:
    """Placement of a robot base in the world: a translation and a yaw about z."""
    c, s = np.cos(yaw), np.sin(yaw)
    rotation = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return pin.SE3(rotation, np.asarray(position, dtype=float))


def place_in_world(robot: RobotDescription, placement: pin.SE3) -> None:
    """Move a fixed-base robot: everything attached to the universe is re-placed.

    Joints whose parent is the universe, frames on the universe joint, and
    geometry attached to it are premultiplied by ``placement``; gravity stays
    along world -z.
    """
    model = robot.model
    for joint_id in range(1, model.njoints):
        if model.parents[joint_id] == 0:
            model.jointPlacements[joint_id] = placement * model.jointPlacements[joint_id]
    # Pinocchio's Python containers hand out copies: write each item back.
    for index in range(model.nframes):
        frame = model.frames[index]
        if frame.parentJoint == 0 and frame.name != "universe":
            frame.placement = placement * frame.placement
            model.frames[index] = frame
    for geometry in (robot.collision_model, robot.visual_model):
        for index in range(geometry.ngeoms):
            obj = geometry.geometryObjects[index]
            if obj.parentJoint == 0:
                obj.placement = placement * obj.placement
                geometry.geometryObjects[index] = obj
