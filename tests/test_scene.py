"""meshcat scenes: structure of scene.html, placements, offline page, CLI options, live viewer."""

from __future__ import annotations

import re
import socket
import urllib.request
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import yaml
from conftest import SCENARIOS

from nhpbc.cli import main
from nhpbc.exceptions import NotFound
from nhpbc.io.scenario import load_scenario
from nhpbc.viz.meshcat_ import planar_transform, scenario_visuals
from nhpbc.viz.scene import (
    LiveViewer,
    SceneRecording,
    decode_track,
    draw_scene,
    frame_times,
    record_scene,
    scene_commands,
)


def short_copy(name: str, folder: Path, duration: float) -> Path:
    """A copy of a shipped scenario with a shorter duration (URDF paths made absolute)."""
    data = yaml.safe_load((SCENARIOS / name).read_text())
    data["duration"] = duration
    for agent in data["agents"]:
        model = agent["model"]
        if "urdf" in model and not Path(model["urdf"]).is_absolute():
            model["urdf"] = str((SCENARIOS / model["urdf"]).resolve())
    path = folder / name
    path.write_text(yaml.safe_dump(data))
    return path


@pytest.fixture(scope="module")
def hetero(tmp_path_factory):
    """paper_heterogeneous for 2 s at 25 fps (every 2nd log sample at 50 Hz is a frame)."""
    folder = tmp_path_factory.mktemp("hetero")
    path = short_copy("paper_heterogeneous.yaml", folder, 2.0)
    out = folder / "out"
    code = main(["run", str(path), "-o", str(out), "--quiet", "--no-figures", "--fps", "25"])
    page = (out / "scene.html").read_text(encoding="utf-8")
    with np.load(out / "trajectory.npz") as data:
        arrays = {key: data[key] for key in data.files}
    return code, path, out, page, arrays


def _animation(commands):
    (command,) = [c for c in commands if c["type"] == "set_animation"]
    return {entry["path"]: entry["clip"] for entry in command["animations"]}


def _transforms(commands):
    return {
        c["path"]: np.array(c["matrix"]).reshape(4, 4).T
        for c in commands
        if c["type"] == "set_transform"
    }


def _pose_at(clip, static, frame):
    """World pose [4, 4] of a node at a frame: its tracks, else its static transform."""
    T = static.copy()
    tracks = {track["name"]: decode_track(track) for track in clip["tracks"]} if clip else {}
    if ".position" in tracks:
        T[:3, 3] = tracks[".position"][1][frame]
    if ".quaternion" in tracks:
        x, y, z, w = tracks[".quaternion"][1][frame]
        T[:3, :3] = pin.Quaternion(w, x, y, z).toRotationMatrix()
    return T


def test_every_agent_has_its_namespace(hetero):
    code, path, _, page, _ = hetero
    assert code in (0, 1)
    commands = scene_commands(page)
    objects = [c["path"] for c in commands if c["type"] == "set_object"]
    for agent in load_scenario(path).agents:
        prefix = f"/meshcat/agents/{agent.name}/"
        assert any(p.startswith(prefix) for p in objects), agent.name
        assert f"{prefix}trail" in objects
    assert "/meshcat/edges/arm1--robot1" in objects
    assert "/meshcat/edges/arm2--robot2" in objects


def test_frames_are_decimated_to_the_frame_rate(hetero):
    _, _, _, page, arrays = hetero
    clips = _animation(scene_commands(page))
    assert len(arrays["t"]) == 101  # 2 s logged at 50 Hz
    for clip in clips.values():
        assert clip["fps"] == 25
        for track in clip["tracks"]:
            frames, _ = decode_track(track)
            np.testing.assert_array_equal(frames, np.arange(51))  # 2 s at 25 fps
    assert len(frame_times(arrays["t"], 30.0)) == 61
    assert len(frame_times(arrays["t"], 10.0)) == 21


def test_arm_placements_are_pinocchios_omg(hetero):
    _, path, _, page, arrays = hetero
    commands = scene_commands(page)
    clips, static = _animation(commands), _transforms(commands)
    scenario = load_scenario(path)
    arm = next(a for a in scenario.agents if a.name == "arm2")
    robot = arm.model.robot
    frame = 30  # t = 1.2 s = log sample 60
    assert arrays["t"][2 * frame] == pytest.approx(1.2)
    q = arrays["arm2/q"][2 * frame]
    data, visual_data = robot.model.createData(), pin.GeometryData(robot.visual_model)
    pin.forwardKinematics(robot.model, data, q)
    pin.updateGeometryPlacements(robot.model, data, robot.visual_model, visual_data)
    moved = 0
    for index, obj in enumerate(robot.visual_model.geometryObjects):
        node = f"/meshcat/agents/arm2/{obj.name}"
        pose = _pose_at(clips.get(node), static[node], frame)
        np.testing.assert_allclose(pose, visual_data.oMg[index].homogeneous, atol=2e-6)
        moved += node in clips
    assert moved >= 3  # the links move; the fixed base has no track


def test_wheeled_base_is_placed_at_its_planar_pose(hetero):
    _, _, _, page, arrays = hetero
    commands = scene_commands(page)
    clips, static = _animation(commands), _transforms(commands)
    node = "/meshcat/agents/robot2/base"
    x, y, theta = arrays["robot2/q"][2 * 40]
    expected = planar_transform(x, y, theta, 0.05)  # base_link at axle height
    np.testing.assert_allclose(_pose_at(clips[node], static[node], 40), expected, atol=2e-6)


def test_page_loads_nothing_from_the_network(hetero):
    page = hetero[3]
    urls = set(re.findall(r"https?://[^\s\"'`)<>]+", page))
    assert urls <= {"http://www.w3.org/1999/xhtml"}, urls  # an XML namespace, never loaded
    assert not re.search(r"""(src|href)\s*=\s*["']?\s*(https?:)?//""", page, re.I)
    assert not re.search(r"""fetch\(\s*["'`](https?:|//|data:)""", page)
    assert not re.search(r"""\.open\(\s*["'](GET|POST)["']\s*,\s*["'](https?:|//)""", page)
    tail = page[page.rindex("<script") :]  # nhpbc's own code: no websocket, no fetch
    assert "connect(" not in tail and "fetch(" not in tail


def test_paper_scene_is_small(paper_run):
    _, out, _, _ = paper_run
    size = (out / "scene.html").stat().st_size
    assert 0.5e6 < size < 5e6, size  # meshcat's viewer script alone is ~0.85 MB


def test_no_scene_option(tmp_path, capsys):
    path = short_copy("knife_edge.yaml", tmp_path, 1.0)
    with_scene, without = tmp_path / "with", tmp_path / "without"
    assert main(["run", str(path), "-o", str(with_scene), "--no-figures"]) in (0, 1)
    assert "scene.html" in capsys.readouterr().out
    assert (with_scene / "scene.html").is_file()
    assert main(["run", str(path), "-o", str(without), "--quiet", "--no-scene"]) in (0, 1)
    assert (without / "summary.json").is_file()
    assert not (without / "scene.html").exists()


@pytest.mark.parametrize("error", [OSError("mesh file unreadable"), RuntimeError("a bug")])
def test_a_failing_scene_keeps_the_other_results(tmp_path, capsys, monkeypatch, error):
    import nhpbc.viz.scene

    def broken(*args, **kwargs):
        raise error

    monkeypatch.setattr(nhpbc.viz.scene, "record_scene", broken)
    path = short_copy("knife_edge.yaml", tmp_path, 1.0)
    out = tmp_path / "out"
    code = main(["run", str(path), "-o", str(out), "--quiet", "--no-figures"])
    assert code in (0, 1)
    assert (out / "summary.json").is_file() and (out / "trajectory.npz").is_file()
    assert not (out / "scene.html").exists()
    err = capsys.readouterr().err
    assert "warning: scene.html not written" in err
    assert ("Traceback" in err) == isinstance(error, RuntimeError)


def test_view_help_has_an_example(capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["view", "--help"])
    assert exit_info.value.code == 0
    text = capsys.readouterr().out
    assert "example:" in text and "nhpbc view scenarios/" in text
    assert "--port" in text and "127.0.0.1" in text


def test_every_shipped_model_has_a_drawing():
    names = ["knife_edge", "full_state", "diff_drive_urdf", "pvtol_hover"]
    names += ["cart_pendulum_upright", "valk2018_pendulums", "arm3_reach"]
    for name in names:
        scenario = load_scenario(SCENARIOS / f"{name}.yaml")
        for visual, agent in zip(scenario_visuals(scenario), scenario.agents, strict=True):
            assert visual.shapes, name
            placements = visual.compute_placements(agent.q0)
            assert set(placements) == set(visual.nodes)
            for T in placements.values():
                assert T.shape == (4, 4) and np.all(np.isfinite(T))
                np.testing.assert_allclose(T[:3, :3] @ T[:3, :3].T, np.eye(3), atol=1e-12)
            assert np.all(np.isfinite(visual.compute_anchor(agent.q0)))


def _knife_scene(tmp_path, **kwargs):
    scenario = load_scenario(short_copy("knife_edge.yaml", tmp_path, 1.0))
    t = np.linspace(0.0, 1.0, 101)
    q = np.column_stack([t, 0.5 * t, 0.2 * t])
    recording = SceneRecording()
    visuals = scenario_visuals(scenario)
    scene = draw_scene(recording.visualizer(), visuals, t, {"blade": q}, **kwargs)
    return recording, scene


def test_influence_disc_follows_the_base(tmp_path):
    recording, scene = _knife_scene(tmp_path, influence={"blade": 0.7})
    commands = recording.commands()
    paths = {c["path"] for c in commands if c["type"] == "set_object"}
    assert "/meshcat/agents/blade/influence/disc" in paths
    clip = _animation(commands)["/meshcat/agents/blade/influence"]
    _, positions = decode_track(clip["tracks"][0])
    np.testing.assert_allclose(positions[-1], [1.0, 0.5, 0.0], atol=1e-6)
    plain, _ = _knife_scene(tmp_path)
    assert not any("influence" in c["path"] for c in plain.commands())
    with pytest.raises(NotFound):
        _knife_scene(tmp_path, influence={"nobody": 0.7})


def test_diverged_trajectory_still_draws(tmp_path):
    scenario = load_scenario(short_copy("knife_edge.yaml", tmp_path, 1.0))
    t = np.linspace(0.0, 1.0, 11)
    q = np.column_stack([t, t, t])
    q[6:] = np.nan
    recording, scene = record_scene(scenario, t, {"blade": q})
    clip = _animation(recording.commands())["/meshcat/agents/blade/base"]
    _, positions = decode_track(clip["tracks"][0])
    assert np.all(np.isfinite(positions))
    assert len(scene.frame_times) == 31


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _listening_addresses(port: int) -> set[str]:
    """IPv4 and IPv6 addresses listening on ``port`` (Linux /proc/net), as text."""
    found = set()
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        path = Path(table)
        if not path.is_file():
            pytest.skip("no /proc/net/tcp to read the listening sockets from")
        for line in path.read_text().splitlines()[1:]:
            local, state = line.split()[1], line.split()[3]
            address, port_hex = local.split(":")
            if int(port_hex, 16) == port and state == "0A":  # LISTEN
                raw = bytes.fromhex(address)
                if len(raw) == 4:
                    found.add(socket.inet_ntop(socket.AF_INET, raw[::-1]))
                else:
                    words = b"".join(raw[i : i + 4][::-1] for i in range(0, 16, 4))
                    found.add(socket.inet_ntop(socket.AF_INET6, words))
    assert found, f"nothing listens on port {port}"
    return found


def test_live_viewer_serves_on_localhost_and_stops(tmp_path):
    recording, _ = _knife_scene(tmp_path)
    port = _free_port()
    with LiveViewer(port=port) as viewer:
        assert viewer.url == f"http://127.0.0.1:{port}/static/"
        assert _listening_addresses(port) <= {"127.0.0.1"}
        recording.replay(viewer.window)
        with urllib.request.urlopen(viewer.url, timeout=5) as response:
            assert response.status == 200
            assert b"MeshCat" in response.read()
    with socket.socket() as s:  # the port is free again: the server stopped
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        s.bind(("127.0.0.1", port))


def test_view_command_serves_then_stops(tmp_path, capsys):
    path = short_copy("knife_edge.yaml", tmp_path, 1.0)
    port = _free_port()
    argv = ["view", str(path), "--port", str(port), "-o", str(tmp_path / "out")]
    code = main([*argv, "--quiet", "--serve-for", "0.3"])
    assert code in (0, 1)
    assert f"http://127.0.0.1:{port}/static/" in capsys.readouterr().out
    assert (tmp_path / "out" / "scene.html").is_file()
