"""Bad input on the command line: one clear message, exit code 2, nothing written.

Every case starts from a small valid scenario (two differential-drive robots,
one under the proposed law, one under PBSC, 0.5 s) and breaks one thing.
"""

from __future__ import annotations

import copy
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
import yaml

from nhpbc.cli import main

BASE: dict[str, Any] = {
    "name": "bad_input_base",
    "duration": 0.5,
    "log_rate": 20,
    "agents": [
        {
            "name": "proposed",
            "model": {
                "type": "differential_drive",
                "mass": 1.0,
                "inertia": 1.0,
                "com_offset": 0.0,
                "wheel_radius": 0.05,
                "half_track": 0.2,
            },
            "initial": {"q": [1.0, 1.0, 0.0], "nu": [0.0, 0.0]},
            "controller": {
                "type": "pcd_ida_pbc",
                "goal": {"s": [4.0, 4.0], "r": None},
                "Q_s": 4.892,
                "Q_r": 0.01922,
                "reduced_damping": [4.588, 1.974],
            },
        },
        {
            "name": "pbsc",
            "model": {"type": "differential_drive", "mass": 1.0, "inertia": 1.0},
            "initial": {"q": [1.0, 1.0, 0.0]},
            "controller": {
                "type": "pbsc",
                "goal": {"s": [4.0, 4.0]},
                "K_s": 4.892,
                "K_r": 4.0,
                "r_sequence": [[0.0], [-1.5707963267948966]],
                "reduced_damping": [4.588, 1.974],
            },
        },
    ],
}

#: Returned by a mutation: do not write the scenario file at all.
MISSING = object()
#: Placeholder for the scenario file's path in an expected message.
FILE = "{file}"


def _model(d: dict, i: int = 0) -> dict:
    return d["agents"][i]["model"]


def _controller(d: dict, i: int = 0) -> dict:
    return d["agents"][i]["controller"]


def _set(get: Callable[[dict], dict], **values: Any) -> Callable[[dict], None]:
    return lambda d: get(d).update(values)


def _swap_damping(d: dict) -> None:
    controller = _controller(d)
    del controller["reduced_damping"]
    controller["K_v"] = [[1, 2], [2, 1]]


def _drop(get: Callable[[dict], dict], key: str) -> Callable[[dict], None]:
    return lambda d: get(d).pop(key)


def _text(text: str) -> Callable[[dict], str]:
    return lambda d: text


#: A small team of two point masses (sampled) for the network cases.
TEAM: dict[str, Any] = {
    "name": "bad_network_base",
    "duration": 0.5,
    "control_rate": 100.0,
    "agents": [
        {
            "name": name,
            "model": {"type": "point_mass", "mass": 1.0, "dim": 1},
            "initial": {"q": [q]},
            "controller": {"type": "passive", "K_v": 2.0},
        }
        for name, q in (("a", 0.0), ("b", 1.0))
    ],
    "graph": {
        "edges": [{"tail": "a", "head": "b", "weight": 1.0, "offset": 0.5}],
        "leaders": [{"agent": "b", "gain": 1.0, "target": 1.0}],
    },
    "network": {"delay": 0.05},
}


def _team(network: dict | None = None, edge: dict | None = None, wheeled: bool = False) -> Any:
    """A mutation: the data becomes :data:`TEAM` with these network settings."""

    def mutate(d: dict) -> None:
        d.clear()
        d.update(copy.deepcopy(TEAM))
        if network is not None:
            d["network"].update(network)
        if edge is not None:
            d["graph"]["edges"][0]["network"] = edge
        if wheeled:
            d["agents"][1] = {
                "name": "b",
                "model": {"type": "differential_drive", "mass": 2.0, "inertia": 0.1},
                "initial": {"q": [1.0, 0.0, 0.0]},
                "controller": {"type": "pcd_ida_pbc", "Q_r": 1.0, "reduced_damping": [2.0, 0.5]},
                "cooperative": {"point": [0.0, 0.0]},
            }
            d["agents"][0]["model"]["dim"] = 2
            d["agents"][0]["initial"]["q"] = [0.0, 0.0]
            d["graph"]["edges"][0]["offset"] = [0.5, 0.0]
            d["graph"]["leaders"][0]["target"] = [1.0, 0.0]

    return mutate


NETWORK_CASES = [
    pytest.param(
        _team({"delay": -0.1}), "network.delay", ["must not be negative"], id="net-negative-delay"
    ),
    pytest.param(
        _team({"delay": {"uniform": [0.2, 0.1]}}),
        "network.delay.uniform",
        ["below lo"],
        id="net-uniform-reversed",
    ),
    pytest.param(
        _team({"rate": -10.0}), "network.rate", ["must be positive"], id="net-negative-rate"
    ),
    pytest.param(
        _team({"rate": 30.0}), "network.rate", ["does not divide"], id="net-rate-not-divisor"
    ),
    pytest.param(_team({"loss": 1.0}), "network.loss", ["[0, 1)"], id="net-loss-one"),
    pytest.param(
        _team({"loss": -0.1}), "network.loss", ["must not be negative"], id="net-loss-negative"
    ),
    pytest.param(
        _team({"loss": {"burst": {"p_enter": 0.1, "p_leave": 0.0}}}),
        "network.loss.burst.p_leave",
        ["must be positive"],
        id="net-burst-never-leaves",
    ),
    pytest.param(
        _team({"channel": "scattering", "impedance": 0.0}),
        "network.impedance",
        ["must be positive"],
        id="net-impedance-zero",
    ),
    pytest.param(
        _team(edge={"head_to_tail": {"delay": -1.0}}),
        "graph.edges[0].network.head_to_tail.delay",
        ["must not be negative"],
        id="net-edge-direction-negative-delay",
    ),
    pytest.param(
        _team({"failures": [{"agent": "zed", "at": 1.0}]}),
        "network.failures[0].agent",
        ["zed"],
        id="net-failure-unknown-agent",
    ),
    pytest.param(
        _team({"failures": [{"edge": ["a", "c"], "at": 1.0}]}),
        "network.failures[0].edge",
        ["[a, b]"],
        id="net-failure-edge-not-in-graph",
    ),
    pytest.param(
        _team({"channel": "scattering"}, wheeled=True),
        "network.channel",
        ["agent 'b'", "passive (u, ż) port"],
        id="net-scattering-on-wheeled",
    ),
    pytest.param(
        lambda d: (_team()(d), d.pop("control_rate")),
        "network",
        ["sampled run"],
        id="net-continuous-run",
    ),
]

# (mutation, field named at the start of the message, other expected fragments)
CASES = NETWORK_CASES + [
    pytest.param(
        _set(lambda d: d, colour="red"),
        "colour",
        ["unknown key", "spelling"],
        id="unknown-top-level-key",
    ),
    pytest.param(
        _set(_controller, Q_x=1.0),
        "agents[0].controller.Q_x",
        ["unknown key"],
        id="unknown-controller-key",
    ),
    pytest.param(
        _set(lambda d: d["agents"][0]["initial"], q=[1.0, 1.0]),
        "agents[0].initial.q",
        ["expected shape (3,), got (2,)"],
        id="initial-q-wrong-length",
    ),
    pytest.param(
        _set(lambda d: d["agents"][0]["initial"], nu=[0.0]),
        "agents[0].initial.nu",
        ["expected shape (2,), got (1,)"],
        id="initial-nu-wrong-length",
    ),
    pytest.param(
        _set(lambda d: _controller(d)["goal"], s=[4.0, 4.0, 0.0]),
        "agents[0].controller.goal.s",
        ["expected shape (2,), got (3,)"],
        id="goal-s-wrong-length",
    ),
    pytest.param(
        _set(_model, mass=-1.0),
        "agents[0].model.mass",
        ["must be > 0", "give a positive number"],
        id="negative-mass",
    ),
    pytest.param(
        _set(_model, wheel_radius=0.0),
        "agents[0].model.wheel_radius",
        ["must be > 0", "give a positive number"],
        id="zero-wheel-radius",
    ),
    pytest.param(
        _swap_damping,
        "agents[0].controller.K_v",
        ["not positive definite", "positive eigenvalues"],
        id="K_v-not-positive-definite",
    ),
    pytest.param(
        _set(_controller, Q_s=[[1.0, 0.5], [0.0, 1.0]]),
        "agents[0].controller.Q_s",
        ["not symmetric"],
        id="gain-not-symmetric",
    ),
    pytest.param(
        _set(_controller, J_s=0.3),
        "agents[0].controller.J_s",
        ["not skew-symmetric", "J = -J^T"],
        id="J_s-not-skew",
    ),
    pytest.param(
        _set(_controller, J_r=[[1.0]]),
        "agents[0].controller.J_r",
        ["not skew-symmetric"],
        id="J_r-not-skew",
    ),
    pytest.param(
        _set(_controller, type="lqr"),
        "agents[0].controller.type",
        ["'lqr' not found", "pcd_ida_pbc, pbsc"],
        id="unknown-controller-type",
    ),
    pytest.param(
        _set(_model, type="tricycle"),
        "agents[0].model.type",
        ["'tricycle' not found", "available: differential_drive, knife_edge"],
        id="unknown-model-type",
    ),
    pytest.param(
        lambda d: MISSING,
        "scenario",
        ["no_such_scenario.yaml", "not found", "path"],
        id="missing-file",
    ),
    pytest.param(
        _text("name: x\nduration: [0.5\nagents: []\n"),
        FILE + ":3:7",
        ["malformed YAML", "fix the YAML syntax"],
        id="malformed-yaml",
    ),
    pytest.param(
        _text("name: x\nduration: 0.5\nduration: 1.0\nagents: []\n"),
        FILE + ":3:1",
        ["duplicate key 'duration'"],
        id="duplicate-yaml-key",
    ),
    pytest.param(
        _text("- just\n- a list\n"), FILE, ["must be a YAML mapping"], id="yaml-not-a-mapping"
    ),
    pytest.param(
        _set(_model, com_lateral_offset=0.1),
        "agents[0].model.com_lateral_offset",
        ["outside the PCD class", "'pcd_ida_pbc' needs", "set com_lateral_offset to 0"],
        id="outside-pcd-class-proposed",
    ),
    pytest.param(
        _set(lambda d: _model(d, 1), com_lateral_offset=0.1),
        "agents[1].model.com_lateral_offset",
        ["outside the PCD class", "'pbsc' needs"],
        id="outside-pcd-class-pbsc",
    ),
    pytest.param(
        _set(_controller, K_v=1.0),
        "agents[0].controller.K_v",
        ["both given", "keep one"],
        id="both-dampings",
    ),
    pytest.param(
        _drop(_controller, "reduced_damping"),
        "agents[0].controller.K_v",
        ["no damping given", "reduced_damping"],
        id="no-damping",
    ),
    pytest.param(
        _set(lambda d: _controller(d, 1), r_sequence=[[0.0], [3.14159265]]),
        "agents[1].controller.r_sequence",
        ["do not span", "not parallel"],
        id="pbsc-parallel-headings",
    ),
    pytest.param(
        _set(lambda d: d["agents"][1], name="proposed"),
        "agents[1].name",
        ["duplicate agent name 'proposed'", "unique name"],
        id="duplicate-agent-names",
    ),
    pytest.param(
        _set(lambda d: d, duration=0.0),
        "duration",
        ["must be > 0", "give a positive number"],
        id="zero-duration",
    ),
    pytest.param(
        _set(lambda d: d, duration=-1.0), "duration", ["must be > 0"], id="negative-duration"
    ),
    pytest.param(
        _set(lambda d: d, duration=float("inf")), "duration", ["finite"], id="infinite-duration"
    ),
    pytest.param(
        _set(lambda d: d, control_rate=3.0),
        "control_rate",
        ["whole number of control periods", "multiple of 0.3333 s"],
        id="control-rate-not-dividing-duration",
    ),
    pytest.param(
        _set(_model, com_offset=1.5),
        "agents[0].model.inertia",
        ["must exceed m (d² + e²)", "reduce the centre-of-mass offset"],
        id="inertia-below-m-d-squared",
    ),
    pytest.param(
        _set(_model, com_offset=float("nan")),
        "agents[0].model.com_offset",
        ["finite"],
        id="nan-com-offset",
    ),
    pytest.param(
        _set(_controller, Q_s=[[1.0, 0.0], [0.0]]),
        "agents[0].controller.Q_s",
        ["rows have different lengths"],
        id="ragged-matrix",
    ),
    pytest.param(
        _set(_controller, Q_s="big"),
        "agents[0].controller.Q_s",
        ["must be a number, a list of numbers", "got 'big'"],
        id="gain-not-a-number",
    ),
    pytest.param(
        _set(_controller, stall_escape={"wieght": 2.0}),
        "agents[0].controller.stall_escape.wieght",
        ["unknown key"],
        id="unknown-stall-escape-key",
    ),
    pytest.param(
        _set(_controller, stall_escape={"min_distance": 0.02}),
        "agents[0].controller.stall_escape.min_distance",
        ["not below tolerances.position", "for ever"],
        id="stall-escape-dead-band",
    ),
    pytest.param(
        _set(_controller, stall_escape={"min_distance": -0.001}),
        "agents[0].controller.stall_escape.min_distance",
        [],
        id="stall-escape-negative-distance",
    ),
    pytest.param(
        _set(_model, limits={"effort": -1.0}),
        "agents[0].model.limits.effort",
        ["positive"],
        id="limits-negative-effort",
    ),
    pytest.param(
        _set(_model, limits={"effort": [1.0, 2.0, 3.0]}),
        "agents[0].model.limits.effort",
        ["3 values for 2 inputs", "tau_right, tau_left"],
        id="limits-wrong-length",
    ),
    pytest.param(
        _set(_model, limits={"effort": "strong"}),
        "agents[0].model.limits.effort",
        ["got 'strong'"],
        id="limits-not-a-number",
    ),
    pytest.param(
        _set(_model, limits={"velocity": [5.0, 5.0]}),
        "agents[0].model.limits.velocity",
        ["needs an effort limit"],
        id="limits-velocity-without-effort",
    ),
    pytest.param(
        _set(_model, limits={"effort": 1.0, "torque": 1.0}),
        "agents[0].model.limits.torque",
        ["unknown key"],
        id="limits-unknown-key",
    ),
    pytest.param(
        _drop(lambda d: d["agents"][0]["initial"], "q"),
        "agents[0].initial.q",
        ["required key is missing"],
        id="missing-initial-q",
    ),
    pytest.param(_set(lambda d: d, agents=[]), "agents", ["at least 1"], id="no-agents"),
    pytest.param(
        _set(lambda d: d, integrator={"method": "Euler"}),
        "integrator.method",
        ["unknown value 'Euler'", "DOP853"],
        id="unknown-integrator",
    ),
    # Issue 17: strict types (true is not 1.0, "0.5" is not 0.5, 2.0 is not an integer).
    pytest.param(
        _set(lambda d: d, duration=True),
        "duration",
        ["must be a number, got true", "not numbers"],
        id="duration-true",
    ),
    pytest.param(
        _set(lambda d: d, duration="0.5"),
        "duration",
        ["must be a number, got '0.5'", "without quotes"],
        id="duration-string",
    ),
    pytest.param(_set(_model, mass=False), "agents[0].model.mass", ["got false"], id="mass-false"),
    pytest.param(
        _set(lambda d: d["agents"][0]["initial"], q=[True, 1.0, 0.0]),
        "agents[0].initial.q[0]",
        ["must be a number, got true"],
        id="initial-q-boolean",
    ),
    pytest.param(
        _set(_controller, Q_s=True),
        "agents[0].controller.Q_s",
        ["got true"],
        id="gain-true",
    ),
    pytest.param(
        _set(lambda d: d, integrator={"substeps": 2.0}),
        "integrator.substeps",
        ["must be an integer, got 2.0"],
        id="substeps-float",
    ),
    # Issue 17: every number within its documented range.
    pytest.param(
        _set(lambda d: d, duration=1.0e308),
        "duration",
        ["beyond ±1e+09", "physical size"],
        id="duration-1e308",
    ),
    pytest.param(
        _set(lambda d: d, duration=10**400),
        "duration",
        ["an integer of 401 digits"],
        id="duration-huge-integer",
    ),
    pytest.param(
        _set(lambda d: d, duration=2.0e6), "duration", ["must be ≤ 1e+06"], id="duration-2e6"
    ),
    pytest.param(
        _set(lambda d: d, control_rate=1.0e308),
        "control_rate",
        ["beyond ±1e+09"],
        id="control-rate-1e308",
    ),
    pytest.param(
        _set(lambda d: d, log_rate=1.0e7), "log_rate", ["must be ≤ 1e+06"], id="log-rate-1e7"
    ),
    pytest.param(
        _set(lambda d: _controller(d)["goal"], s=[1e300, 0.0]),
        "agents[0].controller.goal.s[0]",
        ["1e+300 is beyond"],
        id="goal-1e300",
    ),
    pytest.param(
        _set(lambda d: d, integrator={"rtol": 1e-15, "atol": 1e-300}),
        "integrator.rtol",
        ["must be ≥ 1e-13"],
        id="rtol-1e-15",
    ),
    pytest.param(
        _set(lambda d: d, integrator={"atol": 1e-300}),
        "integrator.atol",
        ["must be ≥ 1e-20"],
        id="atol-1e-300",
    ),
    pytest.param(
        _set(lambda d: d, integrator={"wall_clock_limit": -1.0}),
        "integrator.wall_clock_limit",
        ["must be > 0"],
        id="wall-clock-limit-negative",
    ),
    # Issue 17: bounded work, estimated before simulating.
    pytest.param(
        _set(lambda d: d, duration=1.0e6),
        "duration",
        ["log samples", "GiB of memory", "limit of 4 GiB", "lower log_rate"],
        id="logs-too-large-duration",
    ),
    pytest.param(
        _set(lambda d: d, log_rate=1.0e6, duration=1000.0),
        "log_rate",
        ["log samples", "limit of 4 GiB"],
        id="logs-too-large-log-rate",
    ),
    pytest.param(
        _set(lambda d: d, control_rate=1.0e6, duration=1000.0, log_rate=1.0),
        "control_rate",
        ["1e+09 Runge–Kutta steps", "limit of 1e+08"],
        id="too-many-steps",
    ),
    pytest.param(
        _set(
            lambda d: d,
            control_rate=1.0e5,
            duration=2.0,
            log_rate=10.0,
            integrator={"substeps": 1000},
        ),
        "integrator.substeps",
        ["2e+08 Runge–Kutta steps"],
        id="too-many-substeps",
    ),
    # Issue 17: names are safe folder names and keys, checked before simulating.
    pytest.param(
        _set(lambda d: d, name="run\x00x"),
        "name",
        ["characters a name may not use"],
        id="name-nul-byte",
    ),
    pytest.param(
        _set(lambda d: d, name="r" * 300),
        "name",
        ["300 characters long", "at most 64"],
        id="name-300-characters",
    ),
    pytest.param(_set(lambda d: d, name=".."), "name", ["'.' at the start"], id="name-dotdot"),
    pytest.param(
        _set(lambda d: d["agents"][0], name=".."),
        "agents[0].name",
        ["may not use"],
        id="agent-name-dotdot",
    ),
    pytest.param(
        _set(lambda d: d["agents"][0], name="a/b"),
        "agents[0].name",
        ["'/'"],
        id="agent-name-slash",
    ),
    pytest.param(
        _set(lambda d: d["agents"][0], name="robot\u202e"),
        "agents[0].name",
        ["may not use"],
        id="agent-name-unicode-control",
    ),
    pytest.param(
        _set(lambda d: d["agents"][0], name=7),
        "agents[0].name",
        ["must be a string"],
        id="agent-name-number",
    ),
    pytest.param(
        _text(
            "a: &a [x, x, x, x, x, x, x, x, x, x]\n"
            + "".join(
                f"a{k}: &a{k} [{','.join([f'*a{k - 1}' if k > 1 else '*a'] * 10)}]\n"
                for k in range(1, 9)
            )
            + "name: bomb\nduration: 1\nagents: *a8\n"
        ),
        FILE + ":6:5",
        ["YAML aliases expand to more than 1,000,000 nodes"],
        id="yaml-billion-laughs",
    ),
]


def _scenario_file(tmp_path: Path, mutate: Callable[[dict], Any]) -> Path:
    data = copy.deepcopy(BASE)
    result = mutate(data)
    if result is MISSING:
        return tmp_path / "no_such_scenario.yaml"
    path = tmp_path / "scenario.yaml"
    path.write_text(result if isinstance(result, str) else yaml.safe_dump(data), encoding="utf-8")
    return path


def _check_message(stderr: str, path: Path, field: str, fragments: list[str]) -> None:
    assert "Traceback" not in stderr
    assert stderr.startswith("nhpbc: error: "), stderr
    assert stderr.count("\n") == 1, stderr  # one line
    assert f"nhpbc: error: {field.replace(FILE, str(path))}: " in stderr, stderr
    for fragment in fragments:
        assert fragment in stderr, stderr
    # the path is the YAML one: no pydantic union labels, no internal prefix
    assert ".float" not in stderr and "list[" not in stderr and "scenario.duration" not in stderr


def test_base_scenario_is_valid(tmp_path, capsys):
    path = _scenario_file(tmp_path, lambda d: None)
    assert main(["validate", str(path)]) == 0
    assert capsys.readouterr().err == ""


@pytest.mark.parametrize(("mutate", "field", "fragments"), CASES)
def test_bad_input(tmp_path, capsys, mutate, field, fragments):
    path = _scenario_file(tmp_path, mutate)
    before = sorted(tmp_path.iterdir())
    out = tmp_path / "out"

    assert main(["run", str(path), "-o", str(out), "--quiet", "--no-figures"]) == 2
    captured = capsys.readouterr()
    _check_message(captured.err, path, field, fragments)
    assert captured.out == ""
    assert not out.exists()
    assert sorted(tmp_path.iterdir()) == before  # no staging folder left either

    assert main(["validate", str(path)]) == 2
    captured = capsys.readouterr()
    _check_message(captured.err, path, field, fragments)


def test_outside_pcd_class_is_a_not_in_pcd_class_error():
    from nhpbc.exceptions import NotInPcdClass
    from nhpbc.io.scenario import scenario_from_dict

    for i in (0, 1):
        data = copy.deepcopy(BASE)
        _model(data, i)["com_lateral_offset"] = 0.1
        with pytest.raises(NotInPcdClass, match=rf"agents\[{i}\]\.model"):
            scenario_from_dict(data)


def test_default_output_folder_is_not_created(tmp_path, capsys, monkeypatch):
    path = _scenario_file(tmp_path, _set(_model, mass=-1.0))
    monkeypatch.chdir(tmp_path)
    assert main(["run", str(path), "--quiet"]) == 2
    assert "agents[0].model.mass" in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["scenario.yaml"]


def test_existing_output_folder_survives_bad_input(tmp_path, capsys):
    out = tmp_path / "out"
    out.mkdir()
    (out / "keep.txt").write_text("an earlier run\n", encoding="utf-8")
    path = _scenario_file(tmp_path, _set(_controller, Q_s=[[1.0, 2.0], [2.0, 1.0]]))

    assert main(["run", str(path), "-o", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "agents[0].controller.Q_s" in err and "Traceback" not in err
    assert [p.name for p in out.iterdir()] == ["keep.txt"]
    assert (out / "keep.txt").read_text(encoding="utf-8") == "an earlier run\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out", "scenario.yaml"]


def test_output_that_is_a_file_is_refused(tmp_path, capsys):
    path = _scenario_file(tmp_path, lambda d: None)
    target = tmp_path / "notes.txt"
    target.write_text("not a folder\n", encoding="utf-8")

    assert main(["run", str(path), "-o", str(target), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("nhpbc: error: --output: ") and "not a folder" in err
    assert target.read_text(encoding="utf-8") == "not a folder\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["notes.txt", "scenario.yaml"]


SUBPROCESS_CASES = [
    pytest.param(
        _text("name: x\nduration: [0.5\nagents: []\n"), FILE + ":3:7", id="malformed-yaml"
    ),
    pytest.param(
        _set(_model, com_lateral_offset=0.1),
        "agents[0].model.com_lateral_offset",
        id="outside-pcd-class",
    ),
    pytest.param(
        _set(_controller, Q_s=[[1.0, 0.0], [0.0]]), "agents[0].controller.Q_s", id="ragged-matrix"
    ),
]


@pytest.mark.parametrize(("mutate", "field"), SUBPROCESS_CASES)
def test_bad_input_subprocess(tmp_path, mutate, field):
    """The real process: exit code 2, one line on stderr, no traceback."""
    path = _scenario_file(tmp_path, mutate)
    out = tmp_path / "out"
    commands = [["run", str(path), "-o", str(out), "--quiet"], ["validate", str(path)]]
    for command in commands:
        process = subprocess.run(
            [sys.executable, "-m", "nhpbc.cli", *command],
            capture_output=True,
            text=True,
            timeout=60,
            cwd=tmp_path,
        )
        assert process.returncode == 2, process.stderr
        _check_message(process.stderr, path, field, [])
        assert process.stdout == ""
        assert not out.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["scenario.yaml"]


@pytest.mark.parametrize(("mutate", "field", "fragments"), CASES)
def test_validate_catches_it_without_simulating(
    tmp_path, capsys, monkeypatch, mutate, field, fragments
):
    """`nhpbc validate` finds every case from the files alone: no integrator ever runs."""
    import nhpbc.simulation
    import nhpbc.simulation.simulator as simulator

    def refuse(*args, **kwargs):
        raise AssertionError("validate ran a simulation")

    monkeypatch.setattr(nhpbc.simulation, "simulate", refuse)
    for name in ("simulate", "run_continuous", "run_sampled"):
        monkeypatch.setattr(simulator, name, refuse)
    path = _scenario_file(tmp_path, mutate)
    assert main(["validate", str(path)]) == 2
    _check_message(capsys.readouterr().err, path, field, fragments)
