"""Bounded work (issue 17): YAML limits, magnitudes, budgets, t = 0 divergence, wall clock."""

from __future__ import annotations

import copy
import io
import json
import time
import tracemalloc
from pathlib import Path

import numpy as np
import pytest
import yaml
from test_bad_input import BASE

from nhpbc.cli import main
from nhpbc.exceptions import ConfigurationError
from nhpbc.io import limits
from nhpbc.io.run_guard import RunGuard, WallClockExceeded
from nhpbc.io.scenario import scenario_from_dict, scenario_from_text


def _bomb(levels: int = 9, width: int = 9) -> str:
    lines = ["a0: &a0 [" + ",".join(['"lol"'] * width) + "]"]
    for k in range(1, levels + 1):
        lines.append(f"a{k}: &a{k} [" + ",".join([f"*a{k - 1}"] * width) + "]")
    return "\n".join(lines) + f"\nname: bomb\nduration: 1\nagents: *a{levels}\n"


def test_an_alias_bomb_is_refused_in_well_under_a_second():
    text = _bomb()
    assert len(text) < 1300  # the 1.2 KB document: 9^10 nodes once expanded
    tracemalloc.start()
    start = time.perf_counter()
    with pytest.raises(ConfigurationError, match="expand to more than 1,000,000 nodes"):
        scenario_from_text(text)
    elapsed = time.perf_counter() - start
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    assert elapsed < 0.5, elapsed
    assert peak < 20 * 2**20, peak


def test_the_node_limit_in_both_directions(monkeypatch):
    text = _bomb(levels=3, width=10)
    # a0..a3 expand to 11, 111, 1111 and 11111 nodes; agents: *a3 to 11111 more;
    # the root mapping, its 7 keys and the scalars bomb and 1 add 10.
    size = 11 + 111 + 1111 + 11111 + 11111 + 10
    monkeypatch.setattr(limits, "MAX_YAML_NODES", size)
    with pytest.raises(ConfigurationError, match="agents"):  # parsed: the schema speaks
        scenario_from_text(text)
    monkeypatch.setattr(limits, "MAX_YAML_NODES", size - 1)
    with pytest.raises(ConfigurationError, match="<string>:1:1: the YAML aliases expand"):
        scenario_from_text(text)


def test_too_many_alias_references_are_refused():
    text = "a: &a 1\nb: [" + ",".join(["*a"] * (limits.MAX_ALIASES + 1)) + "]\n"
    with pytest.raises(ConfigurationError, match="more than 10,000 YAML alias references"):
        scenario_from_text(text)


def test_a_recursive_alias_and_deep_nesting_are_refused():
    with pytest.raises(ConfigurationError, match="refers to its own anchor"):
        scenario_from_text("name: x\nagents: &a [*a]\n")
    with pytest.raises(ConfigurationError, match="nested more than 64 levels"):
        scenario_from_text("name: " + "[" * 80 + "]" * 80 + "\n")


@pytest.mark.parametrize("levels", [62, 63, 64, 65])
@pytest.mark.parametrize("kind", ["list", "mapping", "empty"])
def test_the_depth_walk_without_aliases_agrees_with_the_full_walk(levels, kind):
    from nhpbc.io.yaml_errors import UniqueKeyLoader

    inner = {"list": "[1]", "mapping": "{k: 1}", "empty": "[]"}[kind]
    text = "[" * (levels - 1) + inner + "]" * (levels - 1)
    verdicts = []
    for check in (limits.check_yaml_tree, limits.check_yaml_depth):
        node = UniqueKeyLoader(text).get_single_node()
        try:
            check(node, "x.yaml")
            verdicts.append("ok")
        except ConfigurationError as error:
            assert "nested more than 64 levels" in str(error)
            verdicts.append("deep")
    assert verdicts[0] == verdicts[1]
    assert verdicts[0] == ("ok" if levels + (kind != "empty") <= 64 else "deep")


def test_the_shipped_anchors_still_work():
    text = (Path(__file__).parents[1] / "scenarios" / "swarm_100_ddr.yaml").read_text()
    assert text.count("*") > 100
    from nhpbc.io.yaml_errors import read_yaml

    data = read_yaml(text)
    assert len(data["agents"]) == 100


def test_python_tags_are_refused():
    with pytest.raises(ConfigurationError, match="malformed YAML"):
        scenario_from_text("name: !!python/object/apply:os.system ['true']\n")


def test_a_huge_file_is_refused_before_it_is_parsed(tmp_path, monkeypatch):
    monkeypatch.setattr(limits, "MAX_FILE_BYTES", 1000)
    path = tmp_path / "big.yaml"
    path.write_text("# " + "x" * 1000 + "\n")
    assert main(["validate", str(path)]) == 2
    path.write_text("# " + "x" * 990 + "\n")  # 993 bytes: read, then refused as YAML
    assert main(["validate", str(path)]) == 2


def test_numbers_beyond_the_range_name_their_field():
    for value, shown in ((1.0e9, None), (1.0000001e9, "1e+09 is beyond")):
        data = copy.deepcopy(BASE)
        data["agents"][0]["controller"]["goal"]["s"] = [value, 0.0]
        if shown is None:
            limits.check_numbers(data)  # exactly at the limit: accepted
            continue
        with pytest.raises(ConfigurationError, match=r"agents\[0\]\.controller\.goal\.s\[0\]"):
            limits.check_numbers(data)
    limits.check_numbers({"flag": True, "nan": float("nan")})  # left to the schema


@pytest.mark.parametrize(
    ("name", "ok"),
    [
        ("robot_1", True),
        ("r-2.5+x", True),
        ("a" * 64, True),
        ("a" * 65, False),
        ("..", False),
        (".hidden", False),
        ("-rf", False),
        ("a b", False),
        ("a\x00b", False),
        ("é", False),
        ("a/b", False),
    ],
)
def test_names(name, ok):
    if ok:
        assert limits.check_name(name) == name
    else:
        with pytest.raises(ValueError):
            limits.check_name(name)


def test_budget_boundaries_in_both_directions(monkeypatch):
    data = copy.deepcopy(BASE)
    data.update(control_rate=100.0, duration=10.0, log_rate=10.0)
    scenario_from_dict(data)  # 1000 steps
    monkeypatch.setattr(limits, "MAX_RK_STEPS", 1000)
    scenario_from_dict(data)
    monkeypatch.setattr(limits, "MAX_RK_STEPS", 999)
    with pytest.raises(ConfigurationError, match="control_rate: duration × control_rate"):
        scenario_from_dict(data)
    monkeypatch.setattr(limits, "MAX_RK_STEPS", 10**8)
    data = copy.deepcopy(BASE)  # 0.5 s at 20 Hz: 12 samples
    scenario = scenario_from_dict(data)
    floats = limits._log_floats(scenario.agents) + 4
    monkeypatch.setattr(limits, "MAX_LOG_BYTES", 8 * 12 * floats)
    scenario_from_dict(data)
    monkeypatch.setattr(limits, "MAX_LOG_BYTES", 8 * 12 * floats - 1)
    with pytest.raises(ConfigurationError, match="duration: 12 log samples"):
        scenario_from_dict(data)


def test_validate_refuses_an_oversized_run_without_allocating(tmp_path, capsys):
    data = copy.deepcopy(BASE)
    data["duration"] = 1.0e6
    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump(data))
    tracemalloc.start()
    assert main(["validate", str(path)]) == 2
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    assert "limit of 4 GiB" in capsys.readouterr().err
    assert peak < 50 * 2**20


def _run(tmp_path: Path, data: dict, *extra: str) -> tuple[int, dict | None]:
    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump(data))
    out = tmp_path / "out"
    code = main(["run", str(path), "-o", str(out), "--quiet", "--no-scene", *extra])
    summary = json.loads((out / "summary.json").read_text()) if out.exists() else None
    return code, summary


@pytest.mark.parametrize("control_rate", [None, 100.0])
@pytest.mark.parametrize(
    ("initial", "bound"),
    [({"q": [2.0e6, 0.0, 0.0]}, "max_position"), ({"nu": [2000.0, 0.0]}, "max_velocity")],
)
def test_a_start_beyond_the_bounds_is_diverged_at_once(
    tmp_path, monkeypatch, initial, bound, control_rate
):
    import nhpbc.simulation

    monkeypatch.setattr(nhpbc.simulation, "simulate", lambda *a, **k: pytest.fail("simulated"))
    data = copy.deepcopy(BASE)
    data["agents"][0]["initial"].update(initial)
    if control_rate:
        data["control_rate"] = control_rate
    code, summary = _run(tmp_path, data)
    assert code == 1
    assert summary["simulated_time"] == 0.0 and bound in summary["failure"]
    assert summary["failure"].startswith("proposed: initial")
    assert {e["status"] for e in summary["agents"].values()} == {"diverged"}
    with np.load(tmp_path / "out" / "trajectory.npz") as arrays:
        assert arrays["t"].tolist() == [0.0]
        assert arrays["proposed/q"].shape == (1, 3)


def test_just_inside_the_bounds_is_simulated(tmp_path):
    data = copy.deepcopy(BASE)
    data["agents"][0]["initial"]["nu"] = [999.0, 0.0]
    data["duration"] = 0.05
    code, summary = _run(tmp_path, data, "--no-figures")
    assert code == 1 and summary["simulated_time"] > 0.0


def test_a_run_that_logs_nothing_is_diverged_at_t0(tmp_path, monkeypatch):
    """A first evaluation that fails leaves no sample: written as diverged, no IndexError."""
    import nhpbc.simulation
    from nhpbc.simulation.result import AgentLog, SimulationResult

    def empty(agents, options, **kwargs):
        logs = {a.name: AgentLog(*(np.zeros((0, 1)) for _ in range(11))) for a in agents}
        return SimulationResult(t=np.zeros(0), agents=logs, failure="state became non-finite")

    monkeypatch.setattr(nhpbc.simulation, "simulate", empty)
    code, summary = _run(tmp_path, copy.deepcopy(BASE))
    assert code == 1 and summary["failure"] == "state became non-finite"
    assert {e["status"] for e in summary["agents"].values()} == {"diverged"}
    assert (tmp_path / "out" / "figures").is_dir()


class _Clock:
    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        return self.now


def test_the_wall_clock_guard_in_both_directions():
    clock = _Clock()
    guard = RunGuard(10.0, limit=5.0, clock=clock, stream=io.StringIO())
    clock.now = 5.0
    guard(1.0)  # at the limit: goes on
    clock.now = 5.001
    with pytest.raises(WallClockExceeded, match="wall_clock_limit of 5 s reached at t = 2"):
        guard(2.0)
    guard(10.0)  # finished: never stopped at the end


def test_a_slow_pace_is_reported_once():
    clock, stream = _Clock(), io.StringIO()
    guard = RunGuard(1.0, clock=clock, stream=stream)
    clock.now = 9.0
    guard(1e-9)  # before WARN_AFTER: silent
    assert stream.getvalue() == ""
    clock.now = 11.0
    guard(1e-9)
    guard(2e-9)
    text = stream.getvalue()
    assert text.count("slow run") == 1 and "Radau" in text and "wall_clock_limit" in text
    fast = RunGuard(1.0, clock=clock, stream=io.StringIO())
    clock.now = 22.0
    fast(0.9)  # 0.1 s to go at this pace: not slow
    assert fast.stream.getvalue() == ""


def test_a_run_stopped_by_its_wall_clock_limit_exits_one(tmp_path, capsys):
    data = copy.deepcopy(BASE)
    data["agents"][0]["model"].update(mass=1e-9, inertia=1e-9)  # stiff on DOP853
    data["integrator"] = {"wall_clock_limit": 0.5}
    start = time.monotonic()
    code, summary = _run(tmp_path, data)
    assert time.monotonic() - start < 30
    assert code == 1 and summary is None
    err = capsys.readouterr().err
    assert err.startswith("nhpbc: error: unfinished: integrator.wall_clock_limit of 0.5 s")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.yaml"]


def test_the_command_line_limit_overrides_and_is_checked(tmp_path, capsys):
    data = copy.deepcopy(BASE)
    data["agents"][0]["model"].update(mass=1e-9, inertia=1e-9)
    code, _ = _run(tmp_path, data, "--wall-clock-limit", "0.3")
    assert code == 1 and "0.3 s reached" in capsys.readouterr().err
    code, _ = _run(tmp_path, data, "--wall-clock-limit", "-1")
    assert code == 2 and "--wall-clock-limit" in capsys.readouterr().err
