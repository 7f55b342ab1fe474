"""meshcat scenes of a run: a self-contained HTML recording, and a live viewer.

:func:`draw_scene` puts every agent under ``/meshcat/agents/<name>`` (its
shapes, a trail of its anchor point, goal markers, an optional influence
disc), the graph's edges under ``/meshcat/edges/<tail--head>``, and a
meshcat :class:`~meshcat.animation.Animation` resampled at ``fps`` frames
per second, so that meshcat's player runs at real speed.

It draws on any :class:`meshcat.Visualizer`. meshcat's own window starts a
ZMQ server in a subprocess; a recording needs none of it, so
:class:`SceneRecording` stands in for the window and keeps the commands in
memory (the last object, transform and properties of every path, as
meshcat's server does). :meth:`SceneRecording.static_html` packs them with
meshcat's viewer script into one HTML file that loads nothing from the
network: the commands are embedded as base64 text and decoded in the page
(no ``fetch``, no URL). :class:`LiveViewer` runs meshcat's
ZMQ/WebSocket bridge on 127.0.0.1 in a thread and replays a recording there.
"""

from __future__ import annotations

import asyncio
import base64
import contextlib
import html
import io
import json
import re
import threading
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import meshcat
import meshcat.geometry as g
import numpy as np
import numpy.typing as npt
import umsgpack
from meshcat.animation import Animation, AnimationClip, AnimationTrack

from ..exceptions import ConfigurationError, NotFound
from .meshcat_ import AgentVisual, scenario_visuals

Array = npt.NDArray[np.float64]

#: Default frame rate of the animation [frames/s].
DEFAULT_FPS = 30.0
_VIEWER_JS = Path(meshcat.__file__).parent / "viewer" / "dist" / "main.min.js"
_COMMANDS_ID = "nhpbc-scene-commands"


@dataclass(frozen=True)
class Scene:
    """What :func:`draw_scene` drew.

    Attributes:
        agents: agent names, each a namespace ``/meshcat/agents/<name>``.
        edges: edge keys, each at ``/meshcat/edges/<key>``.
        frame_times: simulated time of every animation frame [s], spaced 1/fps.
        fps: frame rate [frames/s].
        center: the scene's centre on the floor [3]; the root node is moved
            by its opposite so that the camera orbits it.
    """

    agents: tuple[str, ...]
    edges: tuple[str, ...]
    frame_times: Array
    fps: float
    center: Array


# -- resampling ------------------------------------------------------------------


def frame_times(t: npt.ArrayLike, fps: float = DEFAULT_FPS) -> Array:
    """Times t₀ + k / fps that fall within the log [s]."""
    t = np.asarray(t, dtype=float)
    if fps <= 0:
        raise ConfigurationError("fps", f"must be > 0, got {fps}")
    if t.size == 0:
        return np.zeros(0)
    count = int(np.floor((t[-1] - t[0]) * fps + 1e-9)) + 1
    return t[0] + np.arange(count) / fps


def resample(t: npt.ArrayLike, q: npt.ArrayLike, times: Array) -> Array:
    """Configurations at ``times``, by linear interpolation [len(times), n].

    Samples after the first non-finite one are dropped (a diverged run
    shows its last finite state).
    """
    t_log = np.asarray(t, dtype=float)
    q_log = np.asarray(q, dtype=float).reshape(len(t_log), -1)
    finite = np.all(np.isfinite(q_log), axis=1)
    if not finite.all():
        stop = max(int(np.argmin(finite)), 1)
        t_log, q_log = t_log[:stop], np.nan_to_num(q_log[:stop])
    columns = [np.interp(times, t_log, q_log[:, j]) for j in range(q_log.shape[1])]
    return np.column_stack(columns)


# -- drawing -----------------------------------------------------------------------


def _translation(p: npt.ArrayLike) -> Array:
    T = np.eye(4)
    T[:3, 3] = p
    return T


def _material(color: int, opacity: float = 1.0) -> g.MeshPhongMaterial:
    return g.MeshPhongMaterial(color=color, opacity=opacity, transparent=opacity < 1.0)


def _float32(values: Array) -> umsgpack.Ext:
    # meshcat's msgpack extension 0x17 arrives in the page as a Float32Array
    return umsgpack.Ext(0x17, np.ascontiguousarray(values, dtype=np.float32).tobytes())


class ArrayTrack(AnimationTrack):
    """A meshcat animation track held as arrays, one key per frame.

    meshcat's own track lowers to a list of ``{time, value}`` maps; three.js
    also reads a track's ``times`` and ``values`` as flat arrays, which is
    what this one sends, as float32 (4 bytes a number instead of ~15, and
    a precision of 1e-7 relative, far below a pixel).
    """

    def __init__(self, name: str, jstype: str, values: Array) -> None:
        values = np.asarray(values, dtype=float)
        super().__init__(name, jstype, list(range(len(values))), values)

    def lower(self) -> dict[str, Any]:
        """The track as three.js reads it: name, type, times [frames], flat values."""
        return {
            "name": "." + self.name,
            "type": self.jstype,
            "times": _float32(np.asarray(self.frames, dtype=float)),
            "values": _float32(np.asarray(self.values).ravel()),
        }


def decode_track(track: Mapping[str, Any]) -> tuple[Array, Array]:
    """(frames [N], values [N, d]) of a lowered :class:`ArrayTrack` (tests, inspection)."""
    times = np.frombuffer(track["times"].data, dtype=np.float32).astype(float)
    values = np.frombuffer(track["values"].data, dtype=np.float32).astype(float)
    return times, values.reshape(len(times), -1)


def _quaternions(R: Array) -> Array:
    """(x, y, z, w), three.js's order, of rotation matrices [N, 3, 3] → [N, 4]."""
    from scipy.spatial.transform import Rotation

    return Rotation.from_matrix(R).as_quat()


def _add_clip(animation: Animation, vis: meshcat.Visualizer, tracks: dict[str, ArrayTrack]) -> None:
    """Attach the tracks that change (a constant one adds nothing to the static pose)."""
    moving = {
        key: track
        for key, track in tracks.items()
        if len(track.values) > 1 and np.ptp(track.values, axis=0).max() > 1e-9
    }
    if moving:
        animation.clips[vis.path] = AnimationClip(moving, fps=animation.default_framerate)


def _rigid_tracks(T: Array) -> dict[str, ArrayTrack]:
    """Position and quaternion tracks of rigid transforms [N, 4, 4]."""
    return {
        "position": ArrayTrack("position", "vector3", T[:, :3, 3]),
        "quaternion": ArrayTrack("quaternion", "quaternion", _quaternions(T[:, :3, :3])),
    }


def _segments(tails: Array, heads: Array) -> tuple[Array, Array]:
    """Rotations [N, 4] taking x to ``head - tail``, and lengths [N]."""
    d = heads - tails
    length = np.linalg.norm(d, axis=1)
    u = d / np.maximum(length, 1e-12)[:, None]
    # the half-way quaternion between x and u: (x × u, 1 + x·u), normalised
    quat = np.column_stack([np.zeros(len(u)), -u[:, 2], u[:, 1], 1.0 + u[:, 0]])
    opposite = quat[:, 3] < 1e-9  # u = -x (or no segment): half a turn about z
    quat[opposite] = (0.0, 0.0, 1.0, 0.0)
    quat[length < 1e-9] = (0.0, 0.0, 0.0, 1.0)
    quat /= np.linalg.norm(quat, axis=1)[:, None]
    return quat, np.maximum(length, 1e-9)


def draw_scene(
    vis: meshcat.Visualizer,
    visuals: Sequence[AgentVisual],
    t: npt.ArrayLike,
    trajectories: Mapping[str, npt.ArrayLike],
    graph: Any = None,
    influence: Mapping[str, float] | None = None,
    fps: float = DEFAULT_FPS,
    play: bool = True,
) -> Scene:
    """Draw agents, trails, goals, influence discs and edges, and animate them.

    Every node is first placed at its frame-0 pose, so the page shows the
    start before (and without) playing; the animation then moves the nodes
    that move.

    Args:
        vis: the visualizer to draw on (a live one or a :class:`SceneRecording`'s).
        visuals: how each agent is drawn (:func:`~nhpbc.viz.meshcat_.scenario_visuals`).
        t: log times [T] [s].
        trajectories: q of each agent [T, n], by name.
        graph: a :class:`~nhpbc.team.graph.CommunicationGraph`; its edges
            are drawn between the agents' anchor points.
        influence: the radius of a translucent disc around a wheeled agent's
            base [m], by name (e.g. its avoidance influence distance).
        fps: frame rate of the animation [frames/s].
        play: start playing when the page opens.

    Raises:
        NotFound: a visual has no trajectory, or an edge end or an influence
            names no agent.
        ConfigurationError: an influence radius is not positive, or fps ≤ 0.
    """
    from scipy.spatial.transform import Rotation

    by_name = {visual.name: visual for visual in visuals}
    for name in by_name:
        if name not in trajectories:
            raise NotFound("trajectories", "trajectory of agent", name, sorted(trajectories))
    influence = dict(influence or {})
    for name, radius in influence.items():
        if name not in by_name:
            raise NotFound("influence", "agent", name, sorted(by_name))
        if not np.isfinite(radius) or radius <= 0:
            raise ConfigurationError(f"influence.{name}", f"must be > 0 [m], got {radius}")
    edges = [] if graph is None else list(graph.edges)
    for edge in edges:
        for end in (edge.tail, edge.head):
            if end not in by_name:
                raise NotFound("graph.edges", "agent", end, sorted(by_name))
    times = frame_times(t, fps)
    if len(times) == 0:
        raise ConfigurationError("t", "the log is empty: nothing to draw")
    q = {name: resample(t, trajectories[name], times) for name in by_name}
    anchors = {
        name: np.array([visual.compute_anchor(qk) for qk in q[name]]).reshape(-1, 3)
        for name, visual in by_name.items()
    }
    center = _center(anchors, visuals)
    vis.set_transform(_translation(-center))
    # meshcat's axes mark the three.js origin, which is the scene's centre here, not
    # the world origin: hide them rather than mislead.
    vis["/Axes"].set_property("visible", False)
    _set_camera(vis, anchors, visuals, center)

    animation = Animation(default_framerate=fps)
    for visual in visuals:
        space = vis["agents"][visual.name]
        for shape in visual.shapes:
            space[shape.node][shape.name].set_object(shape.object)
            space[shape.node][shape.name].set_transform(shape.offset)
        frames = [visual.compute_placements(qk) for qk in q[visual.name]]
        for node in frames[0]:
            T = np.array([frame[node] for frame in frames])  # (N, 4, 4)
            space[node].set_transform(T[0])
            _add_clip(animation, space[node], _rigid_tracks(T))
        points = anchors[visual.name]
        if len(points) > 1:
            trail = g.Line(g.PointsGeometry(points.T), g.LineBasicMaterial(color=visual.color))
            space["trail"].set_object(trail)
        for k, goal in enumerate(visual.goals):
            marker = space["goals"][f"goal{k}"]
            marker.set_object(g.Sphere(0.05), _material(visual.color, 0.6))
            marker.set_transform(_translation(goal))
        if visual.name in influence:
            disc = g.Cylinder(0.01, float(influence[visual.name]))
            space["influence"]["disc"].set_object(disc, _material(visual.color, 0.2))
            # three.js builds cylinders along y: turn it to lie on the floor
            lie = np.array([[1.0, 0, 0, 0], [0, 0, -1.0, 0], [0, 1.0, 0, 0.005], [0, 0, 0, 1.0]])
            space["influence"]["disc"].set_transform(lie)
            base = np.array([frame[next(iter(frame))][:3, 3] for frame in frames])
            base[:, 2] = 0.0
            space["influence"].set_transform(_translation(base[0]))
            position = ArrayTrack("position", "vector3", base)
            _add_clip(animation, space["influence"], {"position": position})
    for edge in edges:
        node = vis["edges"][edge.key]
        line = g.Line(
            g.PointsGeometry(np.array([[0.0, 1.0], [0.0, 0.0], [0.0, 0.0]])),
            g.LineBasicMaterial(color=0xC000C0),
        )
        node.set_object(line)
        tails = anchors[edge.tail]
        quat, length = _segments(tails, anchors[edge.head])
        T0 = _translation(tails[0])
        T0[:3, :3] = Rotation.from_quat(quat[0]).as_matrix() @ np.diag([length[0], 1.0, 1.0])
        node.set_transform(T0)
        tracks = {
            "position": ArrayTrack("position", "vector3", tails),
            "quaternion": ArrayTrack("quaternion", "quaternion", quat),
            "scale": ArrayTrack(
                "scale", "vector3", np.column_stack([length, np.ones((len(length), 2))])
            ),
        }
        _add_clip(animation, node, tracks)
    if len(times) > 1 and animation.clips:
        vis.set_animation(animation, play=play, repetitions=1)
    return Scene(
        agents=tuple(by_name),
        edges=tuple(edge.key for edge in edges),
        frame_times=times,
        fps=float(fps),
        center=center,
    )


def _center(anchors: Mapping[str, Array], visuals: Sequence[AgentVisual]) -> Array:
    points = [p for p in anchors.values() if len(p)] + [
        np.array(v.goals).reshape(-1, 3) for v in visuals if v.goals
    ]
    if not points:
        return np.zeros(3)
    stacked = np.vstack(points)
    center = 0.5 * (stacked.min(axis=0) + stacked.max(axis=0))
    center[2] = 0.0
    return center


def _set_camera(
    vis: meshcat.Visualizer,
    anchors: Mapping[str, Array],
    visuals: Sequence[AgentVisual],
    center: Array,
) -> None:
    """Camera looking at the centre from the front-left, far enough to see everything."""
    points = [p for p in anchors.values() if len(p)] + [
        np.array(v.goals).reshape(-1, 3) for v in visuals if v.goals
    ]
    extent = 1.0
    if points:
        extent = max(extent, float(np.max(np.abs(np.vstack(points) - center))) + 0.5)
    x, y, z = 0.4 * extent, -1.6 * extent, 1.1 * extent
    # the camera's position is in three.js coordinates (y up): (x, z, -y)
    vis["/Cameras/default/rotated/<object>"].set_property("position", [x, z, -y])


# -- recording and HTML --------------------------------------------------------------


class SceneRecording:
    """A meshcat window that records instead of sending: ``Visualizer(window=...)``.

    It keeps, per path, the last object, the last transform and the
    properties set since that object, and the last animation, which is
    what meshcat's server keeps and sends to a browser that connects.
    """

    def __init__(self) -> None:
        self._nodes: dict[str, dict[str, Any]] = {}
        self._animation: bytes | None = None

    def send(self, command: Any) -> None:
        """Record one meshcat command (``SetObject``, ``SetTransform``, ...)."""
        data = command.lower()
        kind, path = data["type"], data["path"]
        packed = umsgpack.packb(data)
        if kind == "set_animation":
            self._animation = packed
            return
        if kind == "delete":
            prefix = path.rstrip("/") + "/"
            for key in [k for k in self._nodes if k == path or k.startswith(prefix)]:
                del self._nodes[key]
            return
        node = self._nodes.setdefault(path, {"object": None, "transform": None, "properties": []})
        if kind == "set_object":
            node["object"], node["properties"] = packed, []
        elif kind == "set_transform":
            node["transform"] = packed
        elif kind == "set_property":
            node["properties"].append(packed)
        else:
            raise ValueError(f"meshcat command '{kind}' cannot be recorded")

    def packed_commands(self) -> list[tuple[str, str, bytes]]:
        """(type, path, msgpack bytes) of every command, objects before the animation."""
        out = []
        for path, node in self._nodes.items():
            if node["object"] is not None:
                out.append(("set_object", path, node["object"]))
            out.extend(("set_property", path, p) for p in node["properties"])
            if node["transform"] is not None:
                out.append(("set_transform", path, node["transform"]))
        if self._animation is not None:
            out.append(("set_animation", "", self._animation))
        return out

    def commands(self) -> list[dict[str, Any]]:
        """The recorded commands, decoded (for inspection and tests)."""
        return [umsgpack.unpackb(data) for _, _, data in self.packed_commands()]

    def visualizer(self) -> meshcat.Visualizer:
        """A meshcat visualizer that draws into this recording."""
        return meshcat.Visualizer(window=self)

    def replay(self, window: Any) -> None:
        """Send the recorded commands to a meshcat ``ViewerWindow`` (a live server)."""
        for kind, path, data in self.packed_commands():
            window.zmq_socket.send_multipart([kind.encode(), path.encode(), data])
            window.zmq_socket.recv()

    def static_html(self, title: str = "nhpbc scene") -> str:
        """One self-contained HTML page: meshcat's viewer script and the commands."""
        script = _VIEWER_JS.read_text(encoding="utf-8").replace("</script", "<\\/script")
        encoded = [base64.b64encode(data).decode("ascii") for _, _, data in self.packed_commands()]
        return _PAGE.format(
            title=html.escape(title),
            viewer=script,
            commands_id=_COMMANDS_ID,
            commands=json.dumps(encoded),
        )


_PAGE = """<!DOCTYPE html>
<html>
<head>
<meta charset="utf-8">
<title>{title}</title>
<style>
body {{ margin: 0; }}
#meshcat-pane {{ width: 100vw; height: 100vh; overflow: hidden; }}
</style>
</head>
<body>
<div id="meshcat-pane"></div>
<script>
{viewer}
</script>
<script type="application/json" id="{commands_id}">{commands}</script>
<script>
// Written by nhpbc: the scene's meshcat commands, msgpack in base64, decoded here
// rather than fetched, so that the page needs no server and no network.
var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
JSON.parse(document.getElementById("{commands_id}").textContent).forEach(function (text) {{
  var raw = atob(text);
  var bytes = new Uint8Array(raw.length);
  for (var i = 0; i < raw.length; i++) {{ bytes[i] = raw.charCodeAt(i); }}
  viewer.handle_command_bytearray(bytes);
}});
</script>
</body>
</html>
"""


def scene_commands(page: str) -> list[dict[str, Any]]:
    """The meshcat commands embedded in a page written by :meth:`SceneRecording.static_html`."""
    pattern = f'<script type="application/json" id="{_COMMANDS_ID}">(.*?)</script>'
    match = re.search(pattern, page, re.S)
    if match is None:
        raise ValueError("not a scene page written by nhpbc (no embedded commands)")
    return [umsgpack.unpackb(base64.b64decode(text)) for text in json.loads(match.group(1))]


def record_scene(
    scenario: Any,
    t: npt.ArrayLike,
    trajectories: Mapping[str, npt.ArrayLike],
    influence: Mapping[str, float] | None = None,
    fps: float = DEFAULT_FPS,
) -> tuple[SceneRecording, Scene]:
    """Record the scene of a scenario's run.

    Args:
        scenario: a :class:`~nhpbc.io.scenario.Scenario` (agents, graph, URDF paths).
        t: log times [T] [s].
        trajectories: q of each agent [T, n], by name (``trajectory.npz``'s ``<name>/q``).
        influence: see :func:`draw_scene`.
        fps: frame rate [frames/s].
    """
    recording = SceneRecording()
    scene = draw_scene(
        recording.visualizer(),
        scenario_visuals(scenario),
        t,
        trajectories,
        graph=scenario.graph,
        influence=influence,
        fps=fps,
    )
    return recording, scene


# -- live viewer -----------------------------------------------------------------------


def _local_bridge() -> type:
    """The meshcat bridge, with its web server bound to its host only.

    meshcat 0.3.2 binds ZMQ to ``host`` but starts the web server with
    ``app.listen(port)``, which listens on every interface; this bridge
    passes ``address=host`` to that call.
    """
    from meshcat.servers.zmqserver import ZMQWebSocketBridge

    class LocalBridge(ZMQWebSocketBridge):  # type: ignore[misc]
        def make_app(self) -> Any:
            app = super().make_app()
            listen = app.listen
            app.listen = lambda port, **kwargs: listen(port, address=self.host, **kwargs)
            return app

    return LocalBridge


class LiveViewer:
    """meshcat's ZMQ/WebSocket bridge on 127.0.0.1, run in a thread of this process.

    meshcat's ``Visualizer()`` starts the bridge in a subprocess on a port of
    its choice; here it runs in a thread with the web port given, and
    :meth:`close` (or leaving the ``with`` block) stops it and frees its
    ports. Use::

        with LiveViewer(port=7000) as viewer:
            recording.replay(viewer.window)
            print(viewer.url)
    """

    HOST = "127.0.0.1"

    def __init__(self, port: int | None = None) -> None:
        """Prepare the viewer; ``port`` is the web port (default: the first free from 7000)."""
        self.port = port
        self._ready = threading.Event()
        self._thread: threading.Thread | None = None
        self._bridge: Any = None
        self._error: BaseException | None = None
        self.visualizer: meshcat.Visualizer | None = None

    @property
    def url(self) -> str:
        """The page to open in a browser."""
        if self._bridge is None:
            raise RuntimeError("the viewer is not running")
        return str(self._bridge.web_url)

    @property
    def window(self) -> Any:
        """The meshcat window connected to the bridge (for :meth:`SceneRecording.replay`)."""
        if self.visualizer is None:
            raise RuntimeError("the viewer is not running")
        return self.visualizer.window

    def start(self, timeout: float = 10.0) -> LiveViewer:
        """Start the bridge and connect a visualizer to it.

        Raises:
            ConfigurationError: the port is in use or the server cannot start.
        """
        self._thread = threading.Thread(target=self._serve, name="meshcat-bridge", daemon=True)
        self._thread.start()
        if not self._ready.wait(timeout) or self._error is not None:
            self.close()
            problem = f"cannot start meshcat's server on {self.HOST}: {self._error}"
            raise ConfigurationError("--port", problem, "choose another port") from self._error
        with contextlib.redirect_stdout(io.StringIO()):  # meshcat prints the URL itself
            self.visualizer = meshcat.Visualizer(zmq_url=self._bridge.zmq_url)
        return self

    def _serve(self) -> None:
        loop = asyncio.new_event_loop()
        asyncio.set_event_loop(loop)
        try:
            self._bridge = _local_bridge()(host=self.HOST, port=self.port)
        except Exception as error:  # OSError (port in use), zmq.ZMQError, ...
            self._error = error
            self._bridge = None
            self._ready.set()
            loop.close()
            return
        self._ready.set()
        ioloop = self._bridge.ioloop
        try:
            ioloop.start()
        finally:
            self._bridge.zmq_stream.close(linger=0)
            ioloop.close(all_fds=True)

    def close(self) -> None:
        """Stop the server and join its thread (idempotent)."""
        if self.visualizer is not None:
            self.visualizer.window.zmq_socket.close(linger=0)
            self.visualizer = None
        if self._bridge is not None and self._thread is not None and self._thread.is_alive():
            ioloop = self._bridge.ioloop
            ioloop.add_callback(ioloop.stop)
        if self._thread is not None:
            self._thread.join(timeout=10.0)
            self._thread = None

    def __enter__(self) -> LiveViewer:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()
