"""meshcat backend: how each agent is drawn, and where its parts are for a given q.

An :class:`AgentVisual` holds meshcat objects ("shapes") that hang, each
with a fixed offset, below a few moving *nodes*, and maps a configuration q
to the world placement of every node. Only nodes move, so an animation
stores one rigid transform per node and frame, and a robot that is a single
rigid body (a wheeled base with its wheels at rest) costs one track.

- Pinocchio robots (:class:`~nhpbc.models.PinocchioModel`): one node per
  visual geometry object, placed by ``pin.updateGeometryPlacements``, with
  the URDF's meshes (``meshPath``, ``meshScale``) or primitives and colours.
  A mesh is parsed (trimesh) and sent as vertices, normals and triangles;
  the file's own bytes never reach a scene (an ``.obj`` file's comments and
  other non-geometry lines are dropped), and :func:`nhpbc.robots.load_robot`
  has already refused meshes outside the robot's allowed folders.
- Wheeled bases from URDF: the URDF's visual geometry, wheels at neutral, on
  one node at the planar pose (x, y, θ); base_link sits at axle height, one
  wheel radius above the floor.
- Built-in models without URDF are drawn with primitives: a box and two
  wheels (differential drive), a blade (knife edge), a flat box with two
  rotors (PVTOL, whose vertical plane is the world x–z plane), a cart and a
  pole (cart–pendulum), a sphere (point mass). One-dimensional agents are
  spread over lanes along world y so that they do not overlap.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import meshcat.geometry as g
import numpy as np
import numpy.typing as npt
import pinocchio as pin

from ..models import (
    CartPendulumModel,
    DifferentialDriveModel,
    KnifeEdgeModel,
    PinocchioModel,
    PointMassModel,
    PvtolModel,
    UrdfWheeledModel,
)

Array = npt.NDArray[np.float64]

#: Colours of agents drawn with primitives, in agent order (tab10).
PALETTE = (
    0x1F77B4,
    0xFF7F0E,
    0x2CA02C,
    0xD62728,
    0x9467BD,
    0x8C564B,
    0xE377C2,
    0x7F7F7F,
    0xBCBD22,
    0x17BECF,
)
_DARK = 0x202020
_LIGHT = 0xF0F0F0
#: Distance between the lanes of one-dimensional agents, along world y [m].
LANE_SPACING = 0.8


@dataclass(frozen=True)
class Shape:
    """A meshcat object fixed to a moving node.

    Attributes:
        node: name of the node it hangs from.
        name: its name below the node.
        object: the meshcat object (geometry and material).
        offset: its placement in the node's frame [4, 4] (may scale).
    """

    node: str
    name: str
    object: g.Object
    offset: Array


@dataclass
class AgentVisual:
    """How one agent is drawn; subclasses map q to the nodes' placements.

    Attributes:
        name: the agent's name (its namespace ``agents/<name>``).
        color: the agent's colour (0xRRGGBB), for its trail and goal.
        shapes: the objects, each on a node.
        goals: world points [3] to mark as the agent's goals.
        planar_base: the agent is a wheeled base on the floor (gets an
            influence disc).
    """

    name: str
    color: int
    shapes: list[Shape] = field(default_factory=list)
    goals: list[Array] = field(default_factory=list)
    planar_base: bool = False

    @property
    def nodes(self) -> list[str]:
        """Names of the moving nodes, in drawing order."""
        return list(dict.fromkeys(shape.node for shape in self.shapes))

    def compute_placements(self, q: Array) -> dict[str, Array]:
        """World placement [4, 4] of every node at configuration ``q``."""
        raise NotImplementedError

    def compute_anchor(self, q: Array) -> Array:
        """World point [3] of the agent: its trail and the end of its graph edges."""
        raise NotImplementedError


# -- transforms ----------------------------------------------------------------


def planar_transform(x: float, y: float, theta: float, z: float = 0.0) -> Array:
    """Translation (x, y, z) and yaw θ about world z [4, 4]."""
    c, s = np.cos(theta), np.sin(theta)
    T = np.eye(4)
    T[:2, :2] = [[c, -s], [s, c]]
    T[:3, 3] = (x, y, z)
    return T


def _translation(x: float, y: float, z: float) -> Array:
    T = np.eye(4)
    T[:3, 3] = (x, y, z)
    return T


def _pitch(angle: float, position: Sequence[float]) -> Array:
    """Rotation about world y by ``angle`` (z-axis → (sin, 0, cos)), then a translation."""
    c, s = np.cos(angle), np.sin(angle)
    T = np.eye(4)
    T[:3, :3] = [[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]]
    T[:3, 3] = position
    return T


# three.js builds cylinders along its y axis; URDF and Pinocchio along z.
_Y_TO_Z = np.array([[1.0, 0, 0, 0], [0, 0, -1.0, 0], [0, 1.0, 0, 0], [0, 0, 0, 1.0]])


def _material(color: int, opacity: float = 1.0) -> g.MeshPhongMaterial:
    return g.MeshPhongMaterial(color=color, opacity=opacity, transparent=opacity < 1.0)


def _rgb(rgba: npt.ArrayLike) -> tuple[int, float]:
    values = np.asarray(rgba, dtype=float).ravel()
    r, gr, b = (int(round(255 * min(max(float(c), 0.0), 1.0))) for c in values[:3])
    return (r << 16) | (gr << 8) | b, float(values[3]) if values.size > 3 else 1.0


def _box(node: str, name: str, size: Sequence[float], center: Sequence[float], color: int) -> Shape:
    return Shape(node, name, g.Mesh(g.Box(list(size)), _material(color)), _translation(*center))


def _cylinder(
    node: str, name: str, radius: float, length: float, offset: Array, color: int
) -> Shape:
    """A cylinder along the z axis of ``offset``."""
    mesh = g.Mesh(g.Cylinder(length, radius), _material(color))
    return Shape(node, name, mesh, offset @ _Y_TO_Z)


# -- geometry from Pinocchio -----------------------------------------------------

#: Mesh formats drawn (parsed by trimesh; .dae needs pycollada).
MESH_SUFFIXES = (".dae", ".stl", ".obj")


class ParsedMeshGeometry(g.TriangularMeshGeometry):
    """A triangle mesh as arrays: vertices, vertex normals and faces.

    meshcat's file geometries embed a mesh file as it is; this one carries
    only the numbers a renderer needs, re-encoded from the parsed mesh.
    """

    def __init__(self, vertices: Array, faces: npt.ArrayLike, normals: Array) -> None:
        super().__init__(vertices, faces)
        self.normals = np.asarray(normals, dtype=np.float32)

    def lower(self, object_data: Any) -> dict[str, Any]:
        """Lower to meshcat's BufferGeometry, with a normal attribute (smooth shading)."""
        lowered = super().lower(object_data)
        lowered["data"]["attributes"]["normal"] = g.pack_numpy_array(self.normals.T)
        return lowered


def parsed_mesh(path: Path) -> ParsedMeshGeometry:
    """Read a mesh file into a :class:`ParsedMeshGeometry` (no file text is kept).

    Raises:
        ValueError: the file holds no triangles or cannot be parsed.
        OSError: the file cannot be read.
    """
    import trimesh

    try:
        mesh = trimesh.load(str(path), force="mesh")
    except (OSError, ImportError):
        raise
    except Exception as error:  # trimesh raises many kinds on a damaged file
        raise ValueError(f"cannot parse mesh {path}: {error}") from error
    vertices = np.asarray(getattr(mesh, "vertices", ()), dtype=np.float64)
    faces = np.asarray(getattr(mesh, "faces", ()), dtype=np.int64)
    if vertices.ndim != 2 or faces.ndim != 2 or not len(faces) or not np.isfinite(vertices).all():
        raise ValueError(f"mesh {path} holds no finite triangles")
    if int(faces.max()) >= len(vertices) or int(faces.min()) < 0:
        raise ValueError(f"mesh {path} has faces that name missing vertices")
    normals = np.asarray(mesh.vertex_normals, dtype=np.float64)  # type: ignore[attr-defined]
    return ParsedMeshGeometry(vertices, faces, normals)


def geometry_shape(obj: pin.GeometryObject, node: str, offset: Array | None = None) -> Shape | None:
    """The meshcat shape of a Pinocchio visual geometry object, or None.

    Primitives (box, sphere, cylinder, cone, capsule drawn as a cylinder)
    take ``meshColor``; meshes are parsed from ``meshPath`` (.dae, .stl,
    .obj), re-encoded as arrays (:class:`ParsedMeshGeometry`) and scaled by
    ``meshScale``. What meshcat cannot draw is skipped
    with a warning rather than failing the whole scene.

    Args:
        obj: the geometry object.
        node: the node the shape hangs from.
        offset: placement of the object in the node's frame (default identity).
    """
    import coal

    base = np.eye(4) if offset is None else offset
    color, opacity = _rgb(np.asarray(obj.meshColor))
    material = _material(color, opacity)
    shape = obj.geometry
    name = "shape"
    if isinstance(shape, coal.Box):
        return Shape(node, name, g.Mesh(g.Box(list(2.0 * shape.halfSide)), material), base)
    if isinstance(shape, coal.Sphere):
        return Shape(node, name, g.Mesh(g.Sphere(float(shape.radius)), material), base)
    if isinstance(shape, (coal.Cylinder, coal.Capsule)):
        length = 2.0 * float(shape.halfLength)
        if isinstance(shape, coal.Capsule):
            length += 2.0 * float(shape.radius)
        mesh = g.Mesh(g.Cylinder(length, float(shape.radius)), material)
        return Shape(node, name, mesh, base @ _Y_TO_Z)
    if isinstance(shape, coal.Cone):
        cone = g.Cylinder(
            2.0 * float(shape.halfLength), radiusTop=0.0, radiusBottom=float(shape.radius)
        )
        return Shape(node, name, g.Mesh(cone, material), base @ _Y_TO_Z)
    path = Path(str(obj.meshPath)) if obj.meshPath else None
    if path is not None and path.suffix.lower() in MESH_SUFFIXES:
        geometry = parsed_mesh(path)
        scale = np.diag([*np.asarray(obj.meshScale, dtype=float), 1.0])
        return Shape(node, name, g.Mesh(geometry, material), base @ scale)
    warnings.warn(
        f"geometry '{obj.name}' ({type(shape).__name__}, mesh '{obj.meshPath}') cannot be "
        "drawn by meshcat; it is left out of the scene",
        stacklevel=2,
    )
    return None


def _node_name(name: str) -> str:
    return name.replace("/", "_") or "geometry"


# -- the visuals -------------------------------------------------------------------


class PinocchioVisual(AgentVisual):
    """A fixed-base robot: one node per visual geometry object, at Pinocchio's oMg."""

    def __init__(self, name: str, model: PinocchioModel, controller: Any, color: int) -> None:
        super().__init__(name, color)
        robot = model.robot
        self._model = robot.model
        self._data = robot.model.createData()
        self._visual = robot.visual_model
        self._visual_data = pin.GeometryData(robot.visual_model)
        self._controller = controller
        self._node_of: list[tuple[int, str]] = []
        taken: set[str] = set()
        for index, obj in enumerate(robot.visual_model.geometryObjects):
            node = _node_name(str(obj.name))
            while node in taken:
                node += "_"
            shape = geometry_shape(obj, node)
            if shape is not None:
                taken.add(node)
                self.shapes.append(shape)
                self._node_of.append((index, node))
        goal = getattr(controller, "goal_position", None)
        if goal is not None:
            self.goals.append(np.asarray(goal, dtype=float))

    def compute_placements(self, q: Array) -> dict[str, Array]:
        """Pinocchio's oMg of every drawn geometry object (``updateGeometryPlacements``)."""
        q = np.asarray(q, dtype=float)
        pin.forwardKinematics(self._model, self._data, q)
        pin.updateGeometryPlacements(self._model, self._data, self._visual, self._visual_data)
        oMg = self._visual_data.oMg
        return {node: oMg[index].homogeneous.copy() for index, node in self._node_of}

    def compute_anchor(self, q: Array) -> Array:
        """The controller's task point (end effector), else the last joint's origin."""
        point = self._controller.compute_task_point(np.asarray(q, dtype=float))
        if point is not None:
            return np.asarray(point, dtype=float)[:3]
        pin.forwardKinematics(self._model, self._data, np.asarray(q, dtype=float))
        return self._data.oMi[self._model.njoints - 1].translation.copy()


class PlanarBodyVisual(AgentVisual):
    """A wheeled base, one rigid body on node ``base`` at the planar pose (x, y, θ)."""

    def __init__(self, name: str, controller: Any, color: int, height: float = 0.0) -> None:
        super().__init__(name, color, planar_base=True)
        self._controller = controller
        self._height = height
        goal = getattr(controller, "goal_s", None)
        if goal is not None and np.size(goal) in (2, 3):
            goal = np.asarray(goal, dtype=float)
            self.goals.append(np.array([goal[0], goal[1], goal[2] if goal.size == 3 else 0.0]))

    def compute_placements(self, q: Array) -> dict[str, Array]:
        """The base frame: (x, y, height) with yaw θ."""
        return {"base": planar_transform(q[0], q[1], q[2], self._height)}

    def compute_anchor(self, q: Array) -> Array:
        """The controller's task point (the cooperative point of a team member), else (x, y, 0)."""
        point = self._controller.compute_task_point(np.asarray(q, dtype=float))
        if point is not None:
            return np.asarray(point, dtype=float)[:3]
        return np.array([q[0], q[1], 0.0])


def _differential_drive_shapes(radius: float, half_track: float, color: int) -> list[Shape]:
    length, width, height = 2.2 * half_track, 1.5 * half_track, max(0.06, 0.8 * radius)
    z = radius + height / 2
    wheel = 0.15 * half_track
    shapes = [
        _box("base", "chassis", (length, width, height), (0.0, 0.0, z), color),
        _box(
            "base",
            "nose",
            (0.25 * length, 0.3 * width, 0.01),
            (0.35 * length, 0, z + height / 2),
            _LIGHT,
        ),
    ]
    for side, y in (("left_wheel", half_track), ("right_wheel", -half_track)):
        # A wheel's axis is y: a z-cylinder turned by -90° about x.
        offset = _translation(0.0, y, radius) @ _Y_TO_Z.T
        shapes.append(_cylinder("base", side, radius, wheel, offset, _DARK))
    return shapes


def _knife_edge_shapes(color: int) -> list[Shape]:
    return [
        _box("base", "blade", (0.5, 0.02, 0.15), (0.0, 0.0, 0.075), color),
        _box("base", "spine", (0.5, 0.06, 0.03), (0.0, 0.0, 0.165), _DARK),
        _box("base", "tip", (0.06, 0.06, 0.03), (0.25, 0.0, 0.165), _LIGHT),
    ]


def _urdf_base_shapes(urdf: str | Path) -> list[Shape]:
    from ..robots import load_robot

    robot = load_robot(str(urdf))
    data = robot.model.createData()
    visual_data = pin.GeometryData(robot.visual_model)
    q = pin.neutral(robot.model)
    pin.forwardKinematics(robot.model, data, q)
    pin.updateGeometryPlacements(robot.model, data, robot.visual_model, visual_data)
    shapes = []
    for index, obj in enumerate(robot.visual_model.geometryObjects):
        shape = geometry_shape(obj, "base", visual_data.oMg[index].homogeneous.copy())
        if shape is not None:
            shapes.append(Shape("base", _node_name(str(obj.name)), shape.object, shape.offset))
    return shapes


class PvtolVisual(AgentVisual):
    """A PVTOL aircraft in the world x–z plane: q = (x, y, θ) with y up."""

    def __init__(self, name: str, color: int, lane: float = 0.0) -> None:
        super().__init__(name, color)
        self._lane = lane
        self.shapes = [_box("body", "frame", (0.6, 0.1, 0.03), (0.0, 0.0, 0.0), color)]
        for side, x in (("left_rotor", -0.3), ("right_rotor", 0.3)):
            offset = _translation(x, 0.0, 0.03)
            self.shapes.append(_cylinder("body", side, 0.1, 0.02, offset, _DARK))

    def compute_placements(self, q: Array) -> dict[str, Array]:
        """Body at (x, lane, y), rolled so that its thrust (−sin θ, cos θ) points up at θ = 0."""
        return {"body": _pitch(-q[2], (q[0], self._lane, q[1]))}

    def compute_anchor(self, q: Array) -> Array:
        """The body's centre (x, lane, y)."""
        return np.array([q[0], self._lane, q[1]])


class CartPendulumVisual(AgentVisual):
    """A cart on the x axis with a pole in the x–z plane: q = (φ, x), φ = 0 upright."""

    _PIVOT = 0.12  # height of the pivot (the cart's top) [m]

    def __init__(self, name: str, length: float, color: int, lane: float = 0.0) -> None:
        super().__init__(name, color)
        self._length = length
        self._lane = lane
        L = length
        pole = _translation(0.0, 0.0, L / 2)
        self.shapes = [
            _box("cart", "body", (0.3, 0.2, self._PIVOT), (0.0, 0.0, self._PIVOT / 2), color),
            _cylinder("pole", "rod", 0.015, length, pole, _DARK),
            Shape("pole", "bob", g.Mesh(g.Sphere(0.05), _material(color)), _translation(0, 0, L)),
        ]

    def compute_placements(self, q: Array) -> dict[str, Array]:
        """Cart at (x, lane, 0); pole from the pivot, tilted by φ about world y."""
        return {
            "cart": _translation(q[1], self._lane, 0.0),
            "pole": _pitch(q[0], (q[1], self._lane, self._PIVOT)),
        }

    def compute_anchor(self, q: Array) -> Array:
        """The pole's tip."""
        L = self._length
        return np.array([q[1] + L * np.sin(q[0]), self._lane, self._PIVOT + L * np.cos(q[0])])


class PointMassVisual(AgentVisual):
    """A sphere at (x, lane, r) for one coordinate, (x, y, r) for two, (x, y, z) for three."""

    _RADIUS = 0.1

    def __init__(self, name: str, color: int, lane: float = 0.0) -> None:
        super().__init__(name, color)
        self._lane = lane
        self.shapes = [
            Shape("body", "ball", g.Mesh(g.Sphere(self._RADIUS), _material(color)), np.eye(4))
        ]

    def compute_placements(self, q: Array) -> dict[str, Array]:
        """The sphere's centre."""
        return {"body": _translation(*self.compute_anchor(q))}

    def compute_anchor(self, q: Array) -> Array:
        """The sphere's centre."""
        q = np.atleast_1d(np.asarray(q, dtype=float))
        if q.size == 1:
            return np.array([q[0], self._lane, self._RADIUS])
        if q.size == 2:
            return np.array([q[0], q[1], self._RADIUS])
        return q[:3].copy()


def agent_visual(
    agent: Any, index: int = 0, urdf: str | Path | None = None, lane: float = 0.0
) -> AgentVisual:
    """How to draw ``agent`` (a :class:`~nhpbc.simulation.Agent`).

    Args:
        agent: the agent (its model chooses the drawing).
        index: its position in the team, for its colour.
        urdf: the URDF of a :class:`~nhpbc.models.UrdfWheeledModel` (the
            model does not keep it); without it the base is drawn like a
            built-in differential drive of the same size.
        lane: world y of a one-dimensional or vertical-plane agent [m].

    Raises:
        TypeError: the model type has no drawing.
    """
    color = PALETTE[index % len(PALETTE)]
    model, controller = agent.model, agent.controller
    if isinstance(model, PinocchioModel):
        return PinocchioVisual(agent.name, model, controller, color)
    if isinstance(model, UrdfWheeledModel):
        visual = PlanarBodyVisual(agent.name, controller, color, height=model.body.wheel_radius)
        if urdf is not None:
            visual.shapes = _urdf_base_shapes(urdf)
        else:
            radius, track = model.body.wheel_radius, model.body.half_track
            visual.shapes = _shift(_differential_drive_shapes(radius, track, color), -radius)
        return visual
    if isinstance(model, DifferentialDriveModel):
        visual = PlanarBodyVisual(agent.name, controller, color)
        par = model.parameters
        visual.shapes = _differential_drive_shapes(par.wheel_radius, par.half_track, color)
        return visual
    if isinstance(model, KnifeEdgeModel):
        visual = PlanarBodyVisual(agent.name, controller, color)
        visual.shapes = _knife_edge_shapes(color)
        return visual
    if isinstance(model, PvtolModel):
        return PvtolVisual(agent.name, color, lane)
    if isinstance(model, CartPendulumModel):
        return CartPendulumVisual(agent.name, model.parameters.length, color, lane)
    if isinstance(model, PointMassModel):
        return PointMassVisual(agent.name, color, lane)
    raise TypeError(f"no meshcat drawing for model {type(model).__name__} (agent '{agent.name}')")


def _shift(shapes: list[Shape], dz: float) -> list[Shape]:
    """Move shapes built on the floor into a frame ``-dz`` higher (base_link at axle height)."""
    lift = _translation(0.0, 0.0, dz)
    return [Shape(s.node, s.name, s.object, lift @ s.offset) for s in shapes]


def scenario_visuals(scenario: Any) -> list[AgentVisual]:
    """Visuals of every agent of a :class:`~nhpbc.io.scenario.Scenario`, in order.

    The URDF of a wheeled base is taken from the scenario file (relative to
    its folder); one-dimensional agents (cart–pendulums, scalar point
    masses) get one lane each along world y; leaders of the graph whose
    target is a floor point get it as a goal.
    """
    base = Path(scenario.source).parent if scenario.source is not None else Path.cwd()
    visuals, lane = [], 0
    for i, agent in enumerate(scenario.agents):
        urdf = None
        if isinstance(agent.model, UrdfWheeledModel):
            kept = getattr(agent.model, "urdf_source", None)  # the model's own, if it keeps it
            path = Path(str(scenario.spec.agents[i].model.urdf))
            urdf = Path(kept) if kept else path if path.is_absolute() else base / path
        one_dimensional = isinstance(agent.model, CartPendulumModel) or (
            isinstance(agent.model, PointMassModel) and agent.model.n == 1
        )
        visual = agent_visual(agent, i, urdf, lane * LANE_SPACING if one_dimensional else 0.0)
        lane += int(one_dimensional)
        visuals.append(visual)
    if scenario.graph is not None:
        by_name = {visual.name: visual for visual in visuals}
        for leader in scenario.graph.leaders:
            visual = by_name[leader.agent]
            if visual.planar_base and leader.target.size in (2, 3):
                target = np.zeros(3)
                target[: leader.target.size] = leader.target
                visual.goals.append(target)
    return visuals
