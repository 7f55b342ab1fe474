"""Command line: outputs of a run, plot, validate, JSON."""

import json

import numpy as np
import pytest
from conftest import SCENARIOS

from nhpbc.cli import main


def test_summary_keys(paper_run):
    _, _, summary, _ = paper_run
    for key in ("scenario", "duration", "wall_time_s", "realtime_factor", "agents"):
        assert key in summary
    for entry in summary["agents"].values():
        for key in (
            "model",
            "controller",
            "status",
            "final_q",
            "position_error",
            "orientation_error",
            "settling_time",
            "switch_time",
            "max_abs_tau",
            "tau_total_variation",
            "Hd_max_increase",
            "constraint_residual_max",
        ):
            assert key in entry
    assert summary["agents"]["proposed"]["orientation_error"] is None  # θ free


def test_trajectory_keys(paper_run):
    _, _, _, arrays = paper_run
    assert arrays["t"][0] == 0.0 and np.isclose(arrays["t"][-1], 20.0)
    for name in ("proposed", "pbsc"):
        for key in ("q", "nu", "p", "tau", "Hd", "branch"):
            assert arrays[f"{name}/{key}"].shape[0] == arrays["t"].size


def test_plot_redraws_from_saved_run(paper_run, tmp_path):
    _, out, _, _ = paper_run
    import shutil

    copy = tmp_path / "copy"
    shutil.copytree(out, copy)
    shutil.rmtree(copy / "figures")
    assert main(["plot", str(copy), "--format", "svg"]) == 0
    assert (copy / "figures" / "comparison.svg").stat().st_size > 10_000


def test_json_output(tmp_path, capsys):
    code = main(
        [
            "run",
            str(SCENARIOS / "knife_edge.yaml"),
            "-o",
            str(tmp_path / "k"),
            "--json",
            "--no-figures",
        ]
    )
    printed = json.loads(capsys.readouterr().out)
    assert code == 0 and printed["agents"]["blade"]["status"] == "converged"


def test_rerun_replaces_previous_results(tmp_path):
    """A second run replaces what the first one wrote (its figures too), nothing else."""
    out = tmp_path / "k"
    scenario = str(SCENARIOS / "knife_edge.yaml")
    assert main(["run", scenario, "-o", str(out), "--quiet", "--no-scene"]) == 0
    assert (out / "figures").is_dir() and (out / ".nhpbc-run.json").is_file()
    assert main(["run", scenario, "-o", str(out), "--quiet", "--no-figures"]) == 0
    assert not (out / "figures").exists() and (out / "summary.json").exists()
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".k.")]  # no staging left
    assert sorted(p.name for p in tmp_path.iterdir()) == ["k"]


def test_rerun_never_deletes_a_file_it_did_not_write(tmp_path, capsys):
    """The data loss of issue 17: a folder of the user's, or a user file in a run, is kept."""
    out = tmp_path / "k"
    out.mkdir()
    (out / "stale.txt").write_text("old")
    scenario = str(SCENARIOS / "knife_edge.yaml")
    assert main(["run", scenario, "-o", str(out), "--quiet", "--no-figures"]) == 2
    err = capsys.readouterr().err
    assert "not a folder written by nhpbc" in err and "stale.txt" in err
    assert (out / "stale.txt").read_text() == "old" and not (out / "summary.json").exists()
    (out / "stale.txt").unlink()
    assert main(["run", scenario, "-o", str(out), "--quiet", "--no-figures"]) == 0  # empty: ok
    (out / "notes.txt").write_text("mine")
    assert main(["run", scenario, "-o", str(out), "--quiet", "--no-figures"]) == 2
    assert "notes.txt" in capsys.readouterr().err
    assert (out / "notes.txt").read_text() == "mine" and (out / "summary.json").is_file()


def test_stalled_run_exits_one(tmp_path, capsys):
    import yaml

    data = yaml.safe_load((SCENARIOS / "paper_single_robot.yaml").read_text())
    data["agents"] = data["agents"][:1]
    data["agents"][0]["initial"]["q"] = [4.0, 2.0, 0.0]  # at rest, abeam of the goal
    data["duration"] = 3.0
    path = tmp_path / "stall.yaml"
    path.write_text(yaml.safe_dump(data))
    assert main(["run", str(path), "-o", str(tmp_path / "s"), "--no-figures"]) == 1
    output = capsys.readouterr().out
    assert "stalled" in output and "spurious equilibrium" in output


def test_robots_lists_shipped_and_example_robots(capsys):
    assert main(["robots", "--json"]) == 0
    catalog = json.loads(capsys.readouterr().out)
    assert {
        "differential_drive",
        "knife_edge",
        "urdf",
        "urdf_wheeled",
        "pvtol",
        "cart_pendulum",
    } == {entry["type"] for entry in catalog["builtin"]}
    shipped = {entry["name"]: entry for entry in catalog["shipped"]}
    assert {"arm3", "diff_drive", "pvtol", "cart_pendulum"} <= set(shipped)
    assert shipped["arm3"]["joints"] == ["joint1", "joint2", "joint3"]
    assert "ee_link" in shipped["arm3"]["frames"]
    examples = {entry["name"]: entry for entry in catalog["example_robot_data"]}
    assert examples["ur5"]["joints_count"] == 6 and "tool0" in examples["ur5"]["frames"]
    assert main(["robots", "--details"]) == 0
    assert "ee_link" in capsys.readouterr().out


def test_plot_never_simulates_and_redraws_every_figure(tmp_path, monkeypatch):
    """`nhpbc plot` reads trajectory.npz and summary.json only (avoidance run: distances too)."""
    out = tmp_path / "arms"
    assert (
        main(
            ["run", str(SCENARIOS / "arms_crossing.yaml"), "-o", str(out), "--quiet", "--no-scene"]
        )
        == 0
    )
    written = sorted(p.name for p in (out / "figures").iterdir())
    assert "distances.png" in written
    import shutil

    import nhpbc.simulation
    import nhpbc.simulation.simulator as simulator

    def refuse(*args, **kwargs):
        raise AssertionError("plot ran a simulation")

    monkeypatch.setattr(nhpbc.simulation, "simulate", refuse)
    for name in ("simulate", "run_continuous", "run_sampled", "record_continuous"):
        monkeypatch.setattr(simulator, name, refuse)
    shutil.rmtree(out / "figures")
    for fmt in ("png", "svg", "pdf"):
        assert main(["plot", str(out), "--format", fmt]) == 0
        redrawn = sorted(p.stem for p in (out / "figures").glob(f"*.{fmt}"))
        assert redrawn == sorted(name.removesuffix(".png") for name in written)


def test_a_large_team_runs_from_the_command_line_with_every_figure(tmp_path):
    """More agents than a legend names (13 arms in 3-D, 20 batched robots): no traceback."""
    import sys

    import yaml

    sys.path.insert(0, str(SCENARIOS.parent / "benchmarks"))
    import scaling

    for kind, count in (("arm", 13), ("ddr", 20)):
        path = tmp_path / f"{kind}.yaml"
        path.write_text(yaml.safe_dump(scaling._ring(kind, count, 0.3)))
        out = tmp_path / kind
        code = main(["run", str(path), "-o", str(out), "--quiet", "--no-scene"])
        assert code in (0, 1)  # 0.3 s is too short for consensus: unfinished is honest
        figures = {p.name for p in (out / "figures").iterdir()}
        assert {"trajectories.png", "trajectories_3d.png", "consensus.png"} <= figures
        summary = json.loads((out / "summary.json").read_text())
        assert len(summary["agents"]) == count


def _saved_run(tmp_path):
    out = tmp_path / "run"
    code = main(
        ["run", str(SCENARIOS / "knife_edge.yaml"), "-o", str(out), "--quiet", "--no-scene"]
    )
    assert code == 0
    return out


def _pickled(path):
    np.savez(path, t=np.zeros(2), **{"blade/q": np.array([{}, {}], dtype=object)})


def _rows(path):
    np.savez(path, t=np.zeros(3), **{"blade/q": np.zeros((2, 3))})


@pytest.mark.parametrize(
    ("name", "damage", "fragment"),
    [
        ("summary.json", lambda p: p.write_bytes(b"\x00\xff{{{"), "summary.json is damaged"),
        ("summary.json", lambda p: p.write_text("[1, 2]"), "not a JSON object"),
        ("summary.json", lambda p: p.write_text("[" * 100000), "summary.json is damaged"),
        ("summary.json", lambda p: p.write_text('{"figure_meta": [1]}'), "figure_meta"),
        ("summary.json", lambda p: p.write_text(p.read_text()[:300]), "summary.json is damaged"),
        ("trajectory.npz", lambda p: p.write_bytes(b"PK\x03\x04xx"), "trajectory.npz is damaged"),
        ("trajectory.npz", lambda p: p.write_bytes(p.read_bytes()[:2000]), "is damaged"),
        ("trajectory.npz", lambda p: np.savez(p, x=np.zeros(3)), "no time axis 't'"),
        ("trajectory.npz", _pickled, "is damaged"),
        ("trajectory.npz", _rows, "'blade/q' has (2, 3) rows, 't' has 3"),
    ],
)
def test_plot_on_a_damaged_run_says_which_file(tmp_path, capsys, name, damage, fragment):
    out = _saved_run(tmp_path)
    before = sorted(p.name for p in (out / "figures").iterdir())
    damage(out / name)
    assert main(["plot", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("nhpbc: error: outdir: ") and fragment in err, err
    assert "Traceback" not in err and "run the scenario again" in err
    assert sorted(p.name for p in (out / "figures").iterdir()) == before
    assert not [p for p in out.iterdir() if p.name.startswith(".figures.tmp-")]


def test_plot_records_its_figures_so_the_next_run_may_replace_them(tmp_path):
    out = _saved_run(tmp_path)
    assert main(["plot", str(out), "--format", "svg"]) == 0
    manifest = json.loads((out / ".nhpbc-run.json").read_text())
    assert "figures/trajectories.svg" in manifest["files"]
    (out / "figures" / "mine.png").write_text("a user's figure")
    code = main(["run", str(SCENARIOS / "knife_edge.yaml"), "-o", str(out), "--quiet"])
    assert code == 2 and (out / "figures" / "mine.png").is_file()
    (out / "figures" / "mine.png").unlink()
    assert main(["run", str(SCENARIOS / "knife_edge.yaml"), "-o", str(out), "--quiet"]) == 0
    assert not (out / "figures" / "trajectories.svg").exists()


def test_view_checks_its_port_before_running(tmp_path, capsys):
    import socket

    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        out = tmp_path / "v"
        argv = ["view", str(SCENARIOS / "knife_edge.yaml"), "-o", str(out), "--port", str(port)]
        assert main([*argv, "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"nhpbc: error: --port: port {port} on 127.0.0.1 cannot be used")
    assert not out.exists()


def test_ctrl_c_in_view_keeps_the_runs_exit_code(tmp_path, monkeypatch, capsys):
    import time

    import nhpbc.viz.scene as scene

    class Socket:
        def send_multipart(self, parts):
            pass

        def recv(self):
            return b""

    class Window:
        zmq_socket = Socket()

    class Viewer:
        url = "http://127.0.0.1:0/static/"
        window = Window()

        def __init__(self, port=None):
            pass

        def start(self):
            return self

        def close(self):
            pass

    def interrupt(seconds):
        raise KeyboardInterrupt

    monkeypatch.setattr(scene, "LiveViewer", Viewer)
    monkeypatch.setattr(time, "sleep", interrupt)
    argv = ["view", str(SCENARIOS / "knife_edge.yaml"), "-o", str(tmp_path / "v"), "--quiet"]
    assert main(argv) == 0  # knife_edge converges: Ctrl-C stops the viewer, not the verdict
    assert "viewer stopped" in capsys.readouterr().err


def test_plot_that_cannot_write_exits_one_and_keeps_the_figures(tmp_path, capsys, monkeypatch):
    import errno
    import os

    import nhpbc.io.saved_run as saved_run

    out = _saved_run(tmp_path)
    before = {p.name: p.stat().st_mtime_ns for p in (out / "figures").iterdir()}

    def read_only(src, dst):
        raise OSError(errno.EROFS, os.strerror(errno.EROFS))

    monkeypatch.setattr(saved_run.os, "replace", read_only)
    assert main(["plot", str(out)]) == 1
    err = capsys.readouterr().err
    assert err.startswith(f"nhpbc: error: cannot write figures to {out / 'figures'}: ")
    assert "EROFS" in err and "the figures there are as before" in err
    assert {p.name: p.stat().st_mtime_ns for p in (out / "figures").iterdir()} == before
    assert not [p for p in out.iterdir() if p.name.startswith(".figures.tmp-")]


@pytest.mark.parametrize(
    ("fps", "fragment"),
    [("0", "must be in (0, 240]"), ("-1", "got -1"), ("nan", "got nan"), ("1e9", "got 1e+09")],
)
def test_a_bad_frame_rate_is_refused_before_the_run(tmp_path, capsys, fps, fragment):
    out = tmp_path / "k"
    argv = ["run", str(SCENARIOS / "knife_edge.yaml"), "-o", str(out), "--quiet", "--fps", fps]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("nhpbc: error: --fps: ") and fragment in err and not out.exists()


def test_the_scene_frame_budget_in_both_directions(tmp_path, capsys, monkeypatch):
    import nhpbc.io.limits as limits

    monkeypatch.setattr(limits, "MAX_SCENE_FRAMES", 150)
    scenario = str(SCENARIOS / "knife_edge.yaml")  # one agent, 15 s
    base = ["run", scenario, "--quiet", "--no-figures"]
    assert main([*base, "-o", str(tmp_path / "a"), "--fps", "10"]) == 0  # 150 frames
    assert main([*base, "-o", str(tmp_path / "b"), "--fps", "10.5"]) == 2
    assert "158 frames × agents in scene.html, above the limit of 150" in capsys.readouterr().err
    assert main(["run", scenario, "--no-figures", "-o", str(tmp_path / "c")]) == 0
    assert "scene.html at 10 fps" in capsys.readouterr().err  # the default, lowered
