"""nhpbc sweep: designs, paths, bad sweep files, the local and Ray engines, resuming, Ctrl-C."""

import json
import multiprocessing
import os
import signal
import threading
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml

import nhpbc
from nhpbc.cli import main
from nhpbc.exceptions import ConfigurationError
from nhpbc.sweeps import load_sweep, run_sweep
from nhpbc.sweeps.design import Domain, design_points, run_count
from nhpbc.sweeps.paths import concrete_paths, format_path, get_value, parse_path

ROOT = Path(__file__).resolve().parents[1]

ROBOT = {
    "type": "differential_drive",
    "mass": 1.0,
    "inertia": 1.0,
    "com_offset": 0.0,
    "wheel_radius": 0.05,
    "half_track": 0.2,
}


def _agent(name, x=1.0):
    return {
        "name": name,
        "model": dict(ROBOT),
        "initial": {"q": [x, 1.0, 0.0], "nu": [0.0, 0.0]},
        "controller": {
            "type": "pcd_ida_pbc",
            "goal": {"s": [1.5, 1.5], "r": None},
            "Q_s": 4.892,
            "Q_r": 0.01922,
            "reduced_damping": [4.588, 1.974],
        },
    }


def _base(duration=0.5):
    return {
        "name": "tiny",
        "duration": duration,
        "log_rate": 20,
        "agents": [_agent("a"), _agent("b", 0.8)],
    }


def _sweep(parameters, **more):
    return {"base": _base(), "parameters": parameters, **more}


def _write(folder, data, name="sweep.yaml"):
    path = folder / name
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def _no_children():
    for child in multiprocessing.active_children():
        child.join(5)
    return multiprocessing.active_children() == []


# -- designs and paths (no simulation) -----------------------------------------------


def test_grid_is_every_combination_first_parameter_slowest():
    domains = [Domain(values=[1, 2]), Domain(values=["a", "b", "c"])]
    points = design_points("grid", domains, None, 0)
    assert run_count("grid", domains, None) == 6
    assert points[:3] == [(1, "a"), (1, "b"), (1, "c")] and points[3] == (2, "a")


def test_lhs_uses_every_stratum_once_and_random_repeats_with_its_seed():
    domains = [Domain(low=-1.0, high=3.0), Domain(values=list(range(10)))]
    points = design_points("lhs", domains, 10, seed=7)
    x = np.array([p[0] for p in points])
    strata = np.floor((x + 1.0) / 4.0 * 10).astype(int)
    assert sorted(strata) == list(range(10))  # one point per stratum
    assert sorted(p[1] for p in points) == list(range(10))
    first = design_points("random", domains, 50, seed=3)
    assert first == design_points("random", domains, 50, seed=3)
    assert first != design_points("random", domains, 50, seed=4)
    assert all(-1.0 <= p[0] < 3.0 and p[1] in range(10) for p in first)


def test_paths_select_agents_by_name_and_star():
    data = _base()
    steps = parse_path("agents[*].initial.q[2]", "f")
    found = concrete_paths(data, steps, "f", "agents[*].initial.q[2]")
    assert [format_path(p) for p in found] == ["agents[a].initial.q[2]", "agents[b].initial.q[2]"]
    summary = {"agents": {"a": {"status": "stalled"}}}
    assert get_value(summary, parse_path("agents[a].status", "f")) == "stalled"
    assert get_value(summary, parse_path("agents[b].status", "f")) is None
    assert get_value(summary, parse_path("team.consensus", "f")) is None


@pytest.mark.parametrize(
    "path, fragments",
    [
        ("agents[c].controller.Q_s", ["no item named 'c'", "names there: a, b"]),
        ("agents[a].controler.Q_s", ["no key 'controler'", "nearest: 'controller'"]),
        ("agents[a].controller.stall_escap", ["scenario schema", "nearest: 'stall_escape'"]),
        ("agents[a].initial.q[3]", ["has 3 items", "0 to 2"]),
        ("agents[0].initial.q[0]", ["select by name", "names: a, b"]),
        ("network.delay", ["no key 'network'"]),
        ("agents[a]..q", ["not a path"]),
    ],
)
def test_a_path_that_does_not_resolve_names_it_and_the_fix(path, fragments):
    with pytest.raises(ConfigurationError) as caught:
        load_sweep(_sweep([{"path": path, "values": [1.0]}]))
    assert caught.value.field == "parameters[0].path"
    for fragment in fragments:
        assert fragment in str(caught.value)


def test_shipped_sweeps_resolve_and_the_coarse_basin_is_part_of_the_full_one():
    ids = {}
    runs = {"paper_basin": 21 * 21 * 8, "paper_basin_coarse": 11 * 11 * 8, "swap_eta_rate": 15}
    for name, count in runs.items():
        sweep = load_sweep(ROOT / "sweeps" / f"{name}.yaml")
        ids[name] = {t.run_id for t in sweep.tasks()}
        assert len(ids[name]) == count
        if name.startswith("paper_basin"):  # stall_escape set explicitly both ways
            escape = {a["name"]: a["controller"]["stall_escape"] for a in sweep.base["agents"]}
            assert escape == {"plain": False, "escape": True}
            assert 4.0 in sweep.parameters[0].domain.values  # the goal's x is on the grid
    assert ids["paper_basin_coarse"] < ids["paper_basin"]


# -- bad sweep files through the command line ------------------------------------------


BAD = [
    ("malformed", "base: [1, 2\nparameters: x\n", ["malformed YAML"]),
    (
        "empty-values",
        _sweep([{"path": "duration", "values": []}]),
        ["parameters[0].values", "at least 1"],
    ),
    (
        "num-zero",
        _sweep([{"path": "duration", "range": {"start": 1, "stop": 2, "num": 0}}]),
        ["parameters[0].range.num", "≥ 1"],
    ),
    (
        "billion-runs",
        _sweep(
            [
                {"path": p, "range": {"start": 0, "stop": 1, "num": 1000}}
                for p in ("duration", "agents[a].controller.Q_s", "agents[b].controller.Q_s")
            ]
        ),
        ["1,000,000,000 runs", "limit of 10,000"],
    ),
    ("no-parameters", _sweep([]), ["parameters", "at least 1"]),
    (
        "two-domains",
        _sweep([{"path": "duration", "values": [1], "range": {"start": 0, "stop": 1, "num": 2}}]),
        ["exactly one of"],
    ),
    (
        "random-in-grid",
        _sweep([{"path": "duration", "random": {"uniform": [1, 2]}}]),
        ["parameters[0].random", "design: random or lhs"],
    ),
    (
        "no-samples",
        _sweep([{"path": "duration", "random": {"uniform": [1, 2]}}], design="lhs"),
        ["samples", "required"],
    ),
    (
        "bad-base",
        {"base": {**_base(), "duration": -1}, "parameters": [{"path": "duration", "values": [1]}]},
        ["base.duration", "must be > 0"],
    ),
    (
        "unknown-key",
        _sweep([{"path": "duration", "values": [1]}], sampels=3),
        ["sampels", "unknown key"],
    ),
    (
        "metric-star",
        _sweep([{"path": "duration", "values": [1]}], metrics=["edges[*].x"]),
        ["metrics[0]", "only select agents"],
    ),
]


@pytest.mark.parametrize("name, content, fragments", BAD, ids=[b[0] for b in BAD])
def test_bad_sweep_file_exit_2_one_message_nothing_written(
    tmp_path, capsys, name, content, fragments
):
    source = tmp_path / "bad.yaml"
    source.write_text(content if isinstance(content, str) else yaml.safe_dump(content))
    out = tmp_path / "out"
    start = time.perf_counter()
    code = main(["sweep", str(source), "-o", str(out), "--quiet"])
    elapsed = time.perf_counter() - start
    err = capsys.readouterr().err
    assert code == 2, err
    assert "Traceback" not in err and err.count("\n") == 1
    for fragment in fragments:
        assert fragment in err
    assert not out.exists()
    assert elapsed < 5.0


@pytest.mark.parametrize(
    "options, fragment",
    [
        (["--address", "auto"], "--address: applies to --engine ray only"),
        (["--keep", "everything"], "--keep: unknown item 'everything'"),
        (["--workers", "0"], "--workers: must be in 1..256"),
    ],
)
def test_bad_options_exit_2(tmp_path, capsys, options, fragment):
    source = _write(tmp_path, _sweep([{"path": "duration", "values": [0.5]}]))
    code = main(["sweep", str(source), "-o", str(tmp_path / "out"), "--quiet", *options])
    assert code == 2 and fragment in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize(
    "files, fragment",
    [
        ({"summary.json": "{}"}, "holds an nhpbc run, not a sweep"),
        (
            {"sweep.json": json.dumps({"parameters": ["duration"], "metrics": []})},
            "holds another sweep (its metrics: none)",
        ),
    ],
)
def test_a_folder_of_a_run_or_of_another_sweep_is_refused(tmp_path, capsys, files, fragment):
    from nhpbc.io.output_dir import write_manifest

    out = tmp_path / "out"
    out.mkdir()
    for name, text in files.items():
        (out / name).write_text(text)
    write_manifest(out, list(files))
    source = _write(tmp_path, _sweep([{"path": "duration", "values": [0.5]}]))
    assert main(["sweep", str(source), "-o", str(out), "--quiet"]) == 2
    assert fragment in capsys.readouterr().err
    assert sorted(p.name for p in out.iterdir()) == sorted([".nhpbc-run.json", *files])


def test_engine_ray_without_ray_says_how_to_install_it(tmp_path, capsys, monkeypatch):
    import sys

    monkeypatch.setitem(sys.modules, "ray", None)  # import ray now raises ImportError
    source = _write(tmp_path, _sweep([{"path": "duration", "values": [0.5]}]))
    code = main(["sweep", str(source), "-o", str(tmp_path / "out"), "--engine", "ray"])
    err = capsys.readouterr().err
    assert code == 2 and "ray is not installed" in err and 'pip install -e ".[cluster]"' in err
    assert "Traceback" not in err and not (tmp_path / "out").exists()


# -- the local engine ---------------------------------------------------------------------


def test_local_sweep_rows_files_and_resume(tmp_path, capsys):
    parameters = [{"path": "agents[a].controller.Q_s", "values": [4.892, -1.0, 2.0]}]
    source = _write(tmp_path, _sweep(parameters))
    out = tmp_path / "out"
    assert main(["sweep", str(source), "-o", str(out), "--workers", "2", "--quiet"]) == 1
    table = pd.read_parquet(out / "results.parquet")
    assert list(table["status"]) == ["failed", "invalid", "failed"]  # 0.5 s: not there yet
    assert list(table["exit_code"]) == [1, 2, 1]
    assert "not positive definite" in table["error"][1]
    csv = pd.read_csv(out / "results.csv")
    assert list(csv["run_id"]) == list(table["run_id"])
    for _, row in table.iterrows():
        path = out / "runs" / row["run_id"] / "summary.json"
        assert path.is_file() == (row["status"] != "invalid")
        if path.is_file():
            summary = json.loads(path.read_text())
            assert (
                summary["sweep"]["parameters"]["agents[a].controller.Q_s"]
                == row["agents[a].controller.Q_s"]
            )
            assert summary["agents"]["a"]["position_error"] == row["agents[a].position_error"]
            assert summary["agents"]["b"]["status"] == row["agents[b].status"]
    manifest = json.loads((out / ".nhpbc-run.json").read_text())["files"]
    for entry in out.rglob("*"):
        if entry.is_file() and entry.name != ".nhpbc-run.json":
            assert entry.relative_to(out).as_posix() in manifest
    assert (out / "figures" / "metrics.png").is_file()
    # nhpbc plot redraws them from the table.
    (out / "figures" / "metrics.png").unlink()
    assert main(["plot", str(out)]) == 0
    assert (out / "figures" / "metrics.png").is_file()
    # The same command skips every finished run; one more value runs one more.
    result = run_sweep(source, out, workers=1, figures=False)
    assert (result.ran, result.skipped) == (0, 3)
    parameters[0]["values"].append(3.0)
    source = _write(tmp_path, _sweep(parameters))
    result = run_sweep(source, out, workers=1, figures=False)
    assert (result.ran, result.skipped, len(result.table)) == (1, 3, 4)
    # A file of the user's in the folder: refused, kept.
    (out / "notes.txt").write_text("mine")
    capsys.readouterr()
    assert main(["sweep", str(source), "-o", str(out), "--quiet"]) == 2
    assert "notes.txt" in capsys.readouterr().err and (out / "notes.txt").read_text() == "mine"
    assert _no_children()


def test_hang_crash_and_wall_clock_are_rows(tmp_path, monkeypatch):
    import sweep_runners

    from nhpbc.sweeps import local

    # Past the in-run guard (1 s after the build), short of the default 5 s grace.
    monkeypatch.setattr(local, "hard_deadline", lambda timeout: timeout + 4.0)
    data = _sweep([{"path": "description", "values": ["hang", "crash", "slow"]}], timeout=1.0)
    data["base"]["duration"] = 1000.0
    data["base"]["integrator"] = {"rtol": 1e-12, "atol": 1e-14}
    start = time.perf_counter()
    result = run_sweep(
        data, tmp_path / "out", workers=2, figures=False, runner=sweep_runners.misbehaving
    )
    assert time.perf_counter() - start < 40
    rows = {row["description"]: row for _, row in result.table.iterrows()}
    assert rows["hang"]["status"] == "timeout" and "worker was stopped" in rows["hang"]["error"]
    assert rows["crash"]["status"] == "error" and "exit code 3" in rows["crash"]["error"]
    # The guard in the run: 1000 s at rtol 1e-12 cannot be simulated in 1 s.
    assert rows["slow"]["status"] == "timeout" and "wall_clock_limit" in rows["slow"]["error"]
    assert result.exit_code == 1
    assert _no_children()


def test_ctrl_c_keeps_the_finished_rows_and_stops_the_workers(tmp_path):
    import sweep_runners

    data = _sweep([{"path": "description", "values": ["run", "hang"]}])
    out = tmp_path / "out"

    def interrupt():
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline and not list(out.glob("runs/*/summary.json")):
            time.sleep(0.05)
        os.kill(os.getpid(), signal.SIGINT)

    threading.Thread(target=interrupt, daemon=True).start()
    with pytest.raises(KeyboardInterrupt) as caught:
        run_sweep(data, out, workers=2, keep=("trajectories",), runner=sweep_runners.misbehaving)
    assert caught.value.saved == str(out)
    table = pd.read_parquet(out / "results.parquet")
    assert list(table["description"]) == ["run"]
    with np.load(out / "runs" / table["run_id"][0] / "trajectory.npz") as arrays:
        assert arrays["t"][-1] == pytest.approx(0.5) and arrays["a/q"].shape[1] == 3
    manifest = json.loads((out / ".nhpbc-run.json").read_text())["files"]
    assert f"runs/{table['run_id'][0]}/trajectory.npz" in manifest
    assert _no_children()


# -- the Python API and the Ray engine ------------------------------------------------------


def test_python_api_and_the_ray_engine_give_the_same_rows(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    data = _sweep([{"path": "agents[*].initial.q[0]", "values": [0.9, 1.1]}])
    local_rows = nhpbc.sweep(data, workers=1)
    assert isinstance(local_rows, pd.DataFrame) and len(local_rows) == 2
    assert list(local_rows["agents[*].initial.q[0]"]) == [0.9, 1.1]
    assert list(tmp_path.iterdir()) == []  # no output folder: nothing written
    pytest.importorskip("ray", reason="ray is not installed (pip install -e '.[cluster]')")
    import ray

    def too_long(signum, frame):
        raise TimeoutError("the Ray sweep took more than 300 s")

    previous = signal.signal(signal.SIGALRM, too_long)  # bounded time, without a plugin
    signal.alarm(300)
    try:
        result = run_sweep(data, tmp_path / "out", engine="ray", workers=1, figures=False)
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)
        if ray.is_initialized():
            ray.shutdown()
    assert not ray.is_initialized()
    columns = [c for c in local_rows.columns if c != "wall_time_s"]
    pd.testing.assert_frame_equal(local_rows[columns], result.table[columns])
    assert (tmp_path / "out" / "results.parquet").is_file()


def test_a_run_of_a_sweep_goes_through_the_scenario_network():
    """A sweep's run simulates the ``network:`` section too (sweeps vary ``network.delay``)."""
    from nhpbc.io import scenario_from_dict
    from nhpbc.io.run_scenario import run_scenario

    data = yaml.safe_load((ROOT / "scenarios" / "valk2018_pendulums_delay.yaml").read_text())
    data["duration"] = 0.5
    outcome = run_scenario(scenario_from_dict(data, ROOT / "scenarios"))
    assert outcome.result.network is not None
    assert "network" in outcome.summary and outcome.summary["network"]["edges"]
