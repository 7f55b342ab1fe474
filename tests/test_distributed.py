"""``nhpbc launch`` and ``nhpbc agent``: agents as processes over zenoh, on loopback.

Every test bounds its time (subprocess timeouts) and checks, by PID, that
every process it caused to start has ended.
"""

from __future__ import annotations

import json
import os
import re
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from nhpbc.cli import main

ROOT = Path(__file__).resolve().parents[1]
CLIENT = ROOT / "docs" / "examples" / "join_agent.py"


def scenario_copy(
    folder: Path, name: str, duration: float, extra: str = "", wheeled_law: str | None = None
) -> Path:
    """A shipped scenario, sampled at 100 Hz, shortened, with absolute URDF paths.

    ``wheeled_law`` sets ``graph.wheeled_law`` (default: the scenario's, one_hop).
    """
    text = (ROOT / "scenarios" / f"{name}.yaml").read_text(encoding="utf-8")
    text = re.sub(
        r"^duration: .*$",
        f"duration: {duration}\ncontrol_rate: 100{extra}",
        text,
        count=1,
        flags=re.MULTILINE,
    )
    text = text.replace("../urdf/", f"{ROOT}/urdf/")
    if wheeled_law is not None:
        law = f"graph:\n  wheeled_law: {wheeled_law}\n"
        text = re.sub(r"^graph:\n", law, text, count=1, flags=re.MULTILINE)
    path = folder / f"{name}.yaml"
    path.write_text(text, encoding="utf-8")
    return path


def environment() -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), *filter(None, [env.get("PYTHONPATH")])])
    return env


def launcher(*args: str) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [sys.executable, "-m", "nhpbc.cli", "launch", *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=environment(),
    )


def alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    try:  # a zombie is gone for our purpose
        return Path(f"/proc/{pid}/stat").read_text().split()[2] != "Z"
    except OSError:
        return False


def processes_mentioning(text: str) -> list[int]:
    """PIDs whose command line contains ``text`` (the scenario path of a test)."""
    found = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit() and int(entry.name) != os.getpid():
            try:
                command = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode()
            except OSError:
                continue
            if text in command and alive(int(entry.name)):
                found.append(int(entry.name))
    return found


def wait_for_file(path: Path, process: subprocess.Popen[str], seconds: float = 60.0) -> dict:
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        if path.is_file():
            return json.loads(path.read_text(encoding="utf-8"))
        assert process.poll() is None, process.communicate()
        time.sleep(0.05)
    raise AssertionError(f"{path} did not appear within {seconds} s")


def two_free_ports() -> int:
    """A port P with P and P + 1 free on 127.0.0.1."""
    for _ in range(50):
        with socket.socket() as probe:
            probe.bind(("127.0.0.1", 0))
            port = probe.getsockname()[1]
        if port >= 65535:
            continue
        try:
            with socket.socket() as a, socket.socket() as b:
                a.bind(("127.0.0.1", port))
                b.bind(("127.0.0.1", port + 1))
            return port
        except OSError:
            continue
    raise AssertionError("no two consecutive free ports")


def assert_same_run(launched: Path, single: Path, tolerance: float = 1e-9) -> float:
    """trajectory.npz of a launch equals that of ``nhpbc run``; returns the largest difference."""
    a, b = np.load(launched / "trajectory.npz"), np.load(single / "trajectory.npz")
    assert sorted(a.files) == sorted(b.files)
    worst = 0.0
    for key in b.files:
        x, y = a[key], b[key]
        assert x.shape == y.shape, key
        if y.dtype.kind != "f":
            assert np.array_equal(x, y), key
            continue
        assert np.array_equal(np.isnan(x), np.isnan(y)), key
        finite = ~np.isnan(y)
        if finite.any():
            xs, ys = x[finite], y[finite]
            gap = np.where(xs == ys, 0.0, np.abs(xs - ys))  # equal infinities are equal
            assert np.all(gap <= tolerance * (1.0 + np.abs(ys))), (key, gap.max())
            worst = max(worst, float(gap.max()))
    return worst


@pytest.fixture(scope="module")
def valk(tmp_path_factory):
    """valk2018_pendulums for 1 s at 100 Hz and its single-process sampled run."""
    folder = tmp_path_factory.mktemp("valk")
    path = scenario_copy(folder, "valk2018_pendulums", 1.0)
    single = folder / "run"
    assert main(["run", str(path), "-o", str(single), "--quiet", "--no-figures", "--no-scene"]) == 1
    return path, single


ROUTER = """
import json, sys, time, zenoh
config = zenoh.Config()
config.insert_json5("mode", '"router"')
config.insert_json5("listen/endpoints", json.dumps([sys.argv[1]]))
config.insert_json5("scouting/multicast/enabled", "false")
session = zenoh.open(config)
print("ROUTER", flush=True)
time.sleep(120)
"""


@pytest.fixture
def router():
    """A zenoh router on a free loopback port (zenoh's own, from the Python package)."""
    endpoint = f"tcp/127.0.0.1:{two_free_ports()}"
    process = subprocess.Popen(
        [sys.executable, "-c", ROUTER, endpoint], stdout=subprocess.PIPE, text=True
    )
    try:
        assert process.stdout is not None and process.stdout.readline().strip() == "ROUTER"
        yield endpoint
    finally:
        process.kill()
        process.wait()


@pytest.mark.parametrize(
    ("name", "workers", "through_router", "wheeled_law"),
    [
        ("valk2018_pendulums", None, False, None),
        # The one-hop law (the default): b makes a second exchange per sample.
        ("ddr_formation", "2", True, None),
        ("ddr_formation", None, False, None),
        ("paper_heterogeneous", "2", False, None),
        ("paper_heterogeneous", "2", False, "neighbours_frozen"),
    ],
)
def test_lockstep_equals_the_sampled_run(
    tmp_path, valk, request, name, workers, through_router, wheeled_law
):
    if name == "valk2018_pendulums":
        path, single = valk
    else:
        path = scenario_copy(tmp_path, name, 0.4, wheeled_law=wheeled_law)
        single = tmp_path / "run"
        main(["run", str(path), "-o", str(single), "--quiet", "--no-figures", "--no-scene"])
    out = tmp_path / "launch"
    args = ["launch", str(path), "-o", str(out), "--quiet", "--no-figures", "--no-scene"]
    if workers:
        args += ["--workers", workers]
    endpoint = request.getfixturevalue("router") if through_router else None
    if endpoint:
        args += ["--connect", endpoint]
    code = main(args)
    reference = json.loads((single / "summary.json").read_text(encoding="utf-8"))
    summary = json.loads((out / "summary.json").read_text(encoding="utf-8"))
    assert code == reference["exit_code"]
    assert summary["distributed"]["mode"] == "lockstep"
    assert summary["distributed"]["processes"] == (
        int(workers) if workers else len(reference["agents"])
    )
    assert summary["distributed"]["dropped"] == []
    transport = f"zenoh client of {endpoint}" if endpoint else "zenoh peers"
    assert summary["distributed"]["transport"] == transport
    assert_same_run(out, single)
    for key in ("agents", "edges", "team", "avoidance"):
        assert (key in summary) == (key in reference), key
    for agent, entry in reference["agents"].items():
        assert summary["agents"][agent]["status"] == entry["status"]
    assert not processes_mentioning(str(path))


def test_an_external_program_joins_as_one_agent(tmp_path, valk):
    """docs/examples/join_agent.py plays F: D and E run as in the single process."""
    path, single = valk
    port = two_free_ports()
    out = tmp_path / "launch"
    process = launcher(
        str(path), "-o", str(out), "--external", "F", "--ports", str(port), "--no-figures",
        "--no-scene", "--json",
    )  # fmt: skip
    try:
        assert process.stderr is not None
        line = process.stderr.readline()
        assert f"tcp/127.0.0.1:{port} (D)" in line, line
        client = subprocess.run(
            [
                sys.executable,
                str(CLIENT),
                "--connect",
                f"tcp/127.0.0.1:{port}",
                "--connect",
                f"tcp/127.0.0.1:{port + 1}",
                "--rate",
                "100",
                "--duration",
                "1",
            ],  # fmt: skip
            capture_output=True,
            text=True,
            timeout=60,
        )
        assert client.returncode == 0, client.stderr
        stdout, stderr = process.communicate(timeout=60)
    finally:
        process.kill()
        process.wait()
    summary = json.loads(stdout)
    assert summary["agents"]["F"]["status"] == "external"
    a, b = np.load(out / "trajectory.npz"), np.load(single / "trajectory.npz")
    for key in ("D/q", "E/q", "D/tau", "E/tau", "E/z"):
        assert np.max(np.abs(a[key] - b[key])) < 1e-9, key
    assert "F/q" not in a.files
    trajectory = np.array(json.loads(client.stdout)["trajectory"])
    assert np.max(np.abs(trajectory[::5, 1] - b["F/q"][:, 0])) < 1e-9  # log every 5th sample
    assert not processes_mentioning(str(path))


def test_sigkill_of_one_agent_is_survived_in_realtime(tmp_path):
    path = scenario_copy(tmp_path, "valk2018_pendulums", 3.0, "\nnetwork: {timeout: 0.5}")
    out, pids_path = tmp_path / "launch", tmp_path / "pids.json"
    process = launcher(
        str(path), "-o", str(out), "--mode", "realtime", "--pid-file", str(pids_path),
        "--quiet", "--no-figures", "--no-scene",
    )  # fmt: skip
    try:
        pids = wait_for_file(pids_path, process)
        assert sorted(pids) == ["D", "E", "F"] and len(set(pids.values())) == 3
        time.sleep(1.2)
        os.kill(pids["E"], signal.SIGKILL)
        _, stderr = process.communicate(timeout=60)
    finally:
        process.kill()
        process.wait()
    assert process.returncode == 1, stderr
    summary = json.loads((out / "summary.json").read_text(encoding="utf-8"))
    entry = summary["agents"]["E"]
    assert entry["status"] == "failed" and "SIGKILL" in entry["process"]
    # Dropped one timeout after its last message, well before the end.
    assert 0.4 <= entry["failed_at"] - entry["last_heard"] <= 1.5
    assert 0.5 < entry["last_heard"] < 2.6
    assert summary["distributed"]["dropped"] == ["E"]
    for name in ("D", "F"):
        assert summary["agents"][name]["status"] == "no_goal"
    arrays = np.load(out / "trajectory.npz")
    assert arrays["t"][-1] == pytest.approx(3.0) and "E/q" not in arrays.files
    network = summary["network"]
    # Measured by the receivers: E's own measurements died with it.
    assert sorted(network["edges"]) == ["E->D/z", "E->F/z"]
    for edge in ("E->D/z", "E->F/z"):
        stats = network["edges"][edge]
        assert 0 < stats["p50_ms"] <= stats["p99_ms"] <= stats["max_ms"] < 1000
        assert stats["lost"] >= 0 and stats["received"] > 50
        # Every process waited for its readers' subscriptions: nothing sent into the void.
        assert stats["first_sequence"] == 0
    assert network["agents"]["D"]["samples"] == 301
    assert 0 <= network["agents"]["D"]["deadline_misses"] <= 301
    assert not any(alive(pid) for pid in pids.values())


def test_sigint_to_the_launcher_ends_every_agent_and_writes_nothing(tmp_path):
    path = scenario_copy(tmp_path, "valk2018_pendulums", 60.0)
    out, pids_path = tmp_path / "launch", tmp_path / "pids.json"
    process = launcher(
        str(path), "-o", str(out), "--pid-file", str(pids_path), "--no-scene", "--workers", "2"
    )
    try:
        pids = wait_for_file(pids_path, process)
        assert sorted(pids) == ["D", "E", "F"] and pids["D"] == pids["E"] != pids["F"]
        time.sleep(0.5)
        process.send_signal(signal.SIGINT)
        _, stderr = process.communicate(timeout=30)
    finally:
        process.kill()
        process.wait()
    assert process.returncode == 130, stderr
    assert "Traceback" not in stderr and "nothing was written" in stderr
    assert not out.exists()
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []
    assert not any(alive(pid) for pid in pids.values())
    assert not processes_mentioning(str(path))


def test_an_agent_that_cannot_start_stops_the_launch(tmp_path):
    path = scenario_copy(tmp_path, "valk2018_pendulums", 1.0)
    port = two_free_ports()
    out = tmp_path / "launch"
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", port + 1))
        taken.listen()
        # Two processes: D and E on the first port, F on the one that is taken.
        process = launcher(
            str(path), "-o", str(out), "--ports", str(port), "--no-scene", "--workers", "2"
        )
        try:
            _, stderr = process.communicate(timeout=60)
        finally:
            process.kill()
            process.wait()
    assert process.returncode == 2, stderr
    assert "agent F could not start" in stderr and f"127.0.0.1:{port + 1}" in stderr, stderr
    assert "Traceback" not in stderr and not out.exists()
    assert not processes_mentioning(str(path))


def test_bad_input_names_the_field(tmp_path, capsys):
    continuous = tmp_path / "continuous.yaml"
    text = (ROOT / "scenarios" / "valk2018_pendulums.yaml").read_text(encoding="utf-8")
    continuous.write_text(text, encoding="utf-8")
    assert main(["launch", str(continuous), "-o", str(tmp_path / "a")]) == 2
    assert "control_rate" in capsys.readouterr().err
    sampled = scenario_copy(tmp_path, "valk2018_pendulums", 1.0)
    assert main(["launch", str(sampled), "-o", str(tmp_path / "b"), "--workers", "4"]) == 2
    assert "--workers: must be in 1..3" in capsys.readouterr().err
    assert main(["launch", str(sampled), "-o", str(tmp_path / "c"), "--external", "Z"]) == 2
    assert "--external: no agent 'Z'" in capsys.readouterr().err
    assert main(["agent", str(sampled), "--name", "Z", "-o", str(tmp_path / "d")]) == 2
    assert "--name: no agent 'Z'" in capsys.readouterr().err
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        endpoint = f"tcp/127.0.0.1:{taken.getsockname()[1]}"
        args = [
            "agent",
            str(sampled),
            "--name",
            "D",
            "--listen",
            endpoint,
            "-o",
            str(tmp_path / "f"),
        ]
        assert main(args) == 2
    err = capsys.readouterr().err
    assert f"cannot open a zenoh session on {endpoint}" in err and "Address already in use" in err
    assert ".rs:" not in err and "Traceback" not in err
    bad = tmp_path / "timeout.yaml"
    bad.write_text(sampled.read_text() + "network: {timeout: -1}\n", encoding="utf-8")
    assert main(["launch", str(bad), "-o", str(tmp_path / "e")]) == 2
    assert "network.timeout" in capsys.readouterr().err
    for extra, says in (
        (["--rt-priority", "0"], "--rt-priority: must be in 1..99"),
        (["--rt-priority", "100"], "--rt-priority: must be in 1..99"),
        (["--rt-priority", "5"], "--rt-priority: a scheduling priority only matters in real"),
    ):
        assert main(["launch", str(sampled), "-o", str(tmp_path / "g"), *extra]) == 2
        assert says in capsys.readouterr().err
    assert not any(p.exists() for p in (tmp_path / x for x in "abcdefg"))


def test_a_neighbour_that_stops_sending_b_is_silent(tmp_path):
    """One quiet key is enough: z still coming, b not, is dropped as z not coming is."""
    from nhpbc.distributed.neighbours import Neighbours
    from nhpbc.distributed.zenoh_ import Received
    from nhpbc.io.scenario import load_scenario
    from nhpbc.network.inbox import Message, encode
    from nhpbc.simulation.team import Team

    scenario = load_scenario(scenario_copy(tmp_path, "ddr_formation", 0.4))
    team = Team(scenario.agents, scenario.options, scenario.avoidance, None)

    class Link:  # what Neighbours asks of a ZenohLink
        def subscribe(self, agent: str, kind: str) -> None:
            pass

    neighbours = Neighbours(team, [team.index["c"]], Link(), 0.2, 40)
    spokes = ["a1", "a2", "a3", "a4"]
    assert sorted(neighbours.keys) == sorted(
        (team.index[a], kind) for a in spokes for kind in ("z", "b")
    )

    def send(sequence: int, kinds: dict[str, list[str]]) -> None:
        for kind, agents in kinds.items():
            for agent in agents:
                payload = encode(Message(agent, sequence, 0.0, np.zeros(2)))
                neighbours.take(Received(agent, kind, payload, time.time()), True)

    send(0, {"z": spokes, "b": spokes})
    assert neighbours.silent() == []
    time.sleep(0.3)
    send(1, {"z": spokes, "b": spokes[1:]})  # a1 keeps sending z, but no b
    assert neighbours.silent() == [team.index["a1"]]
    send(40, {"z": ["a2"], "b": ["a2"]})  # the last sample on every key: finished
    assert not neighbours.finished(team.index["a1"]) and neighbours.finished(team.index["a2"])


def test_realtime_reports_how_old_the_steering_vectors_were(tmp_path):
    """One-hop law in realtime: each /b edge says how many samples old the b used was."""
    path = scenario_copy(tmp_path, "ddr_formation", 0.5)
    out = tmp_path / "launch"
    code = main(
        ["launch", str(path), "-o", str(out), "--mode", "realtime", "--workers", "2"]
        + ["--quiet", "--no-figures", "--no-scene"]
    )
    assert code in (0, 1)
    edges = json.loads((out / "summary.json").read_text(encoding="utf-8"))["network"]["edges"]
    steering = {k: v for k, v in edges.items() if k.endswith("/b")}
    assert steering, sorted(edges)
    for name, stats in steering.items():
        ages = stats["b_age_samples"]
        assert 0.0 <= ages["same_sample"] <= 1.0, name
        assert ages["mean"] is not None and 0.0 <= ages["mean"] <= ages["max"], name
        assert ages["none_yet"] >= 0
    for name, stats in edges.items():
        if name.endswith("/z"):
            assert "b_age_samples" not in stats
    assert not processes_mentioning(str(path))


def test_a_process_senses_the_pairs_of_its_own_agents_as_the_whole_team_would():
    """Avoidance.focus_on: the pairs with a hosted agent and their repulsions, nothing else."""
    import yaml

    from nhpbc.io import scenario_from_dict
    from nhpbc.simulation.team import Team

    data = yaml.safe_load((ROOT / "scenarios" / "cross_4_ddr.yaml").read_text(encoding="utf-8"))
    data["agents"] = [dict(a) for a in data["agents"]]
    for k, agent in enumerate(data["agents"]):  # four robots crowded around the centre
        angle = np.pi / 4 + k * np.pi / 2
        agent["initial"] = {"q": [0.3 * np.cos(angle), 0.3 * np.sin(angle), angle + 2.0]}
    scenario = scenario_from_dict(data, base_dir=ROOT / "scenarios")
    team = Team(scenario.agents, scenario.options, scenario.avoidance, None)
    groups = team.build_groups("auto")
    x = team.initial_state()
    states = [group.evaluate(x) for group in groups]
    avoidance = team.avoidance
    team.sense_groups(groups, states, None, 0.0)
    everything = {(c.a, c.b): c.distance for c in avoidance.contacts}
    gradient, value = avoidance.arrays.gradient.copy(), avoidance.arrays.value.copy()
    assert len(everything) == 6  # every pair is within reach: the filter has work to do
    avoidance.focus_on([1])
    team.sense_groups(groups, states, None, 0.0)
    focused = {(c.a, c.b): c.distance for c in avoidance.contacts}
    assert sorted(focused) == [(0, 1), (1, 2), (1, 3)]
    for pair, distance in focused.items():
        assert distance == everything[pair]
    np.testing.assert_array_equal(avoidance.arrays.gradient[1], gradient[1])
    assert avoidance.arrays.value[1] == value[1]
    team = Team(scenario.agents, scenario.options, scenario.avoidance, None)  # a new run
    assert avoidance.focus is None


def test_a_killed_launcher_leaves_no_temporary_folder(tmp_path):
    """SIGKILL of the launcher: its agents stop, and the last of them removes its folder."""
    import tempfile

    path = scenario_copy(tmp_path, "valk2018_pendulums", 60.0)
    pids_path = tmp_path / "pids.json"
    before = set(Path(tempfile.gettempdir()).glob("nhpbc-launch-*"))
    process = launcher(
        str(path), "-o", str(tmp_path / "launch"), "--pid-file", str(pids_path), "--no-scene"
    )
    try:
        pids = wait_for_file(pids_path, process)
        created = set(Path(tempfile.gettempdir()).glob("nhpbc-launch-*")) - before
        assert len(created) == 1, created  # the launcher's own folder: the check has a target
        time.sleep(0.5)
        process.kill()  # SIGKILL: the launcher cannot clean up
        process.wait(timeout=10)
        deadline = time.monotonic() + 20.0
        while any(alive(pid) for pid in pids.values()) and time.monotonic() < deadline:
            time.sleep(0.1)
    finally:
        process.kill()
        process.wait()
    assert not any(alive(pid) for pid in pids.values())
    deadline = time.monotonic() + 5.0
    while any(folder.exists() for folder in created) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not any(folder.exists() for folder in created)
    assert not (tmp_path / "launch").exists()
    assert not processes_mentioning(str(path))


def _fifo_permitted() -> bool:
    probe = "import os; os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(1))"
    return subprocess.run([sys.executable, "-c", probe], capture_output=True).returncode == 0


@pytest.mark.skipif(not _fifo_permitted(), reason="SCHED_FIFO is not permitted here")
def test_realtime_agents_run_under_sched_fifo_when_asked(tmp_path):
    path = scenario_copy(tmp_path, "valk2018_pendulums", 2.0)
    out, pids_path = tmp_path / "launch", tmp_path / "pids.json"
    process = launcher(
        str(path), "-o", str(out), "--mode", "realtime", "--rt-priority", "3",
        "--pid-file", str(pids_path), "--quiet", "--no-figures", "--no-scene",
    )  # fmt: skip
    try:
        pids = wait_for_file(pids_path, process)
        policies = {name: os.sched_getscheduler(pid) for name, pid in pids.items()}
        priorities = {name: os.sched_getparam(pid).sched_priority for name, pid in pids.items()}
        _, stderr = process.communicate(timeout=60)
    finally:
        process.kill()
        process.wait()
    assert process.returncode in (0, 1), stderr
    assert set(policies.values()) == {os.SCHED_FIFO}
    assert set(priorities.values()) == {3}
    summary = json.loads((out / "summary.json").read_text(encoding="utf-8"))
    assert summary["distributed"]["rt_priority"] == 3
    assert not any(alive(pid) for pid in pids.values())


def test_rt_priority_that_the_system_refuses_names_the_fix(monkeypatch):
    from nhpbc.distributed.process import use_rt_priority
    from nhpbc.exceptions import ConfigurationError

    def refuse(*_args):
        raise PermissionError(1, "Operation not permitted")

    monkeypatch.setattr(os, "sched_setscheduler", refuse)
    with pytest.raises(ConfigurationError) as caught:
        use_rt_priority(10)
    assert caught.value.field == "--rt-priority"
    assert "CAP_SYS_NICE" in str(caught.value)


def test_lockstep_equals_the_run_with_the_reciprocal_crowd_reference(tmp_path):
    """cross_4_ddr (avoidance.reciprocal) for 1.2 s, past the first ORCA interaction at 0.85 s."""
    text = (ROOT / "scenarios" / "cross_4_ddr.yaml").read_text(encoding="utf-8")
    text = re.sub(r"^duration: .*$", "duration: 1.2", text, count=1, flags=re.MULTILINE)
    path = tmp_path / "cross_4_ddr.yaml"
    path.write_text(text.replace("../urdf/", f"{ROOT}/urdf/"), encoding="utf-8")
    single, out = tmp_path / "run", tmp_path / "launch"
    flags = ["--quiet", "--no-figures", "--no-scene"]
    main(["run", str(path), "-o", str(single), *flags])
    main(["launch", str(path), "-o", str(out), "--workers", "2", *flags])
    assert assert_same_run(out, single) < 1e-9
    tank = np.load(single / "trajectory.npz")["avoidance/tank/r0"]
    assert np.min(tank) < np.max(tank)  # the shaping acted within the run
    assert not processes_mentioning(str(path))
