"""``nhpbc launch``: start the agent processes of a scenario, watch them, collect them.

The launcher checks the scenario, splits its agents into processes (one
per agent, or ``workers`` contiguous blocks), gives each a TCP port on
127.0.0.1 and starts ``nhpbc agent`` for each (process ``i`` listens on its
port and connects to the ports of the processes before it). Once every
process has opened its zenoh session it writes the pid file, tells them
the common start time (realtime pacing), and waits for them to end.

Faults:

- a process that cannot start (its scenario, its port) ends the launch
  before the run: :class:`AgentStartError` names its agents and quotes it,
  the other processes are stopped (exit 2);
- a process that dies during the run (SIGKILL) leaves no part: its agents
  are reported ``failed``, at the time its neighbours dropped them (the
  others carry on after ``network.timeout``; exit 1);
- SIGINT or SIGTERM to the launcher stop every process it started (SIGTERM,
  then SIGKILL after :data:`STOP_GRACE` seconds), remove their folders and
  write nothing (exit 130).
"""

from __future__ import annotations

import json
import os
import selectors
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

from ..exceptions import ConfigurationError, NhpbcError

STARTUP_TIMEOUT = 60.0
"""Seconds the agent processes may take to open their sessions, plus :data:`STARTUP_PER_PROCESS`."""

STARTUP_PER_PROCESS = 5.0
"""Further seconds per process: each loads nhpbc and its scenario (about 1.4 s of CPU, measured)."""

STOP_GRACE = 5.0
"""Seconds between SIGTERM and SIGKILL when the launcher stops its processes."""


class AgentStartError(NhpbcError):
    """An agent process could not start; the launch was stopped before the run.

    Attributes:
        agents: the agents of that process.
        reason: what it said (its last line on stderr), or why it was given up.
    """

    def __init__(self, agents: list[str], reason: str) -> None:
        self.agents = agents
        self.reason = reason
        who = ", ".join(agents)
        super().__init__(
            f"agent {who} could not start: {reason}; the other agent processes were stopped"
        )


@dataclass
class Worker:
    """One agent process of a launch."""

    agents: list[str]
    listen: str
    folder: Path
    process: subprocess.Popen[str] | None = None
    stderr: IO[str] | None = None
    ready: bool = False
    outcome: str = ""
    part: Any = None
    stderr_path: Path = field(default_factory=Path)

    def last_error(self) -> str:
        """The last non-empty line the process wrote on stderr."""
        try:
            lines = [
                line.strip()
                for line in self.stderr_path.read_text(encoding="utf-8").splitlines()
                if line.strip()
            ]
        except OSError:
            return ""
        message = lines[-1] if lines else ""
        return message.removeprefix("nhpbc: error: ")


@dataclass
class Launch:
    """What a launch produced: the workers, each with its part or its outcome."""

    workers: list[Worker]
    wall_time: float
    endpoints: list[str]


def free_ports(count: int) -> list[int]:
    """``count`` TCP ports of 127.0.0.1 that were free a moment ago (the OS picks them)."""
    sockets, ports = [], []
    try:
        for _ in range(count):
            probe = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
            probe.bind(("127.0.0.1", 0))
            sockets.append(probe)
            ports.append(probe.getsockname()[1])
    finally:
        for probe in sockets:
            probe.close()
    return ports


def split_agents(names: list[str], workers: int | None) -> list[list[str]]:
    """The agents in ``workers`` contiguous blocks (default: one per agent).

    Raises:
        ConfigurationError: ``--workers`` outside 1..len(names).
    """
    count = len(names) if workers is None else workers
    if not 1 <= count <= len(names):
        raise ConfigurationError(
            "--workers", f"must be in 1..{len(names)} (the agents to host), got {count}"
        )
    size, extra = divmod(len(names), count)
    blocks, start = [], 0
    for k in range(count):
        end = start + size + (1 if k < extra else 0)
        blocks.append(names[start:end])
        start = end
    return blocks


def _child_environment() -> dict[str, str]:
    """The launcher's environment, with this nhpbc first on the path of the children."""
    env = dict(os.environ)
    root = str(Path(__file__).resolve().parents[2])
    env["PYTHONPATH"] = os.pathsep.join([root, *filter(None, [env.get("PYTHONPATH")])])
    env.setdefault("PYTHONUNBUFFERED", "1")
    return env


def _write_pid_file(path: Path, workers: list[Worker]) -> None:
    pids = {name: w.process.pid for w in workers for name in w.agents if w.process is not None}
    temporary = path.with_name(f".{path.name}.tmp")
    path.parent.mkdir(parents=True, exist_ok=True)
    temporary.write_text(json.dumps(pids, indent=2) + "\n", encoding="utf-8")
    os.replace(temporary, path)


def stop_all(workers: list[Worker], grace: float = STOP_GRACE) -> None:
    """End every process still running: SIGTERM, then SIGKILL after ``grace`` seconds."""
    running = [w.process for w in workers if w.process is not None and w.process.poll() is None]
    for process in running:
        try:
            process.send_signal(signal.SIGTERM)
        except ProcessLookupError:
            pass
    deadline = time.monotonic() + grace
    for process in running:
        try:
            process.wait(timeout=max(0.0, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()


def _close_pipes(workers: list[Worker]) -> None:
    for worker in workers:
        process = worker.process
        if process is None:
            continue
        for stream in (process.stdin, process.stdout):
            try:
                if stream is not None:
                    stream.close()
            except OSError:
                pass
        if worker.stderr is not None:
            worker.stderr.close()


def _describe_exit(code: int) -> str:
    if code < 0:
        try:
            return f"killed by {signal.Signals(-code).name}"
        except ValueError:
            return f"killed by signal {-code}"
    return f"exited with code {code}"


def launch(
    scenario_path: Path,
    scenario: Any,
    mode: str = "lockstep",
    workers: int | None = None,
    connect: str | None = None,
    pid_file: Path | None = None,
    ports: int | None = None,
    external: tuple[str, ...] = (),
    quiet: bool = True,
    rt_priority: int | None = None,
) -> Launch:
    """Run ``scenario`` as agent processes and collect their parts (module docstring).

    Args:
        scenario_path: the scenario file each process loads.
        scenario: the same, loaded (checked by the caller).
        mode: ``lockstep`` or ``realtime``.
        workers: number of processes (default one per hosted agent).
        connect: a zenoh router's endpoint: the processes are its clients.
        pid_file: where to write ``{agent: pid}`` once all are up.
        ports: first of consecutive listening ports (default: free ports).
        external: agents hosted elsewhere (``nhpbc agent`` on another
            computer, or a program of your own): not started here, waited for.
        quiet: do not print the endpoints.
        rt_priority: realtime: the agent processes' SCHED_FIFO priority (None: normal).

    Raises:
        AgentStartError: a process could not start (the others are stopped).
    """
    from .process import LAUNCH_PREFIX, read_part

    names = [agent.name for agent in scenario.agents]
    for name in external:
        if name not in names:
            raise ConfigurationError(
                "--external", f"no agent {name!r} in the scenario; agents: {', '.join(names)}"
            )
    hosted = [name for name in names if name not in external]
    if not hosted:
        raise ConfigurationError("--external", "every agent is external: nothing to launch")
    blocks = split_agents(hosted, workers)
    if ports is not None and not 1024 <= ports <= 65535 - len(blocks):
        raise ConfigurationError("--ports", f"must be in 1024..{65535 - len(blocks)}, got {ports}")
    numbers = (
        [ports + k for k in range(len(blocks))] if ports is not None else free_ports(len(blocks))
    )
    staging = Path(tempfile.mkdtemp(prefix=LAUNCH_PREFIX))
    pool = [
        Worker(block, f"tcp/127.0.0.1:{port}", staging / f"process-{k}")
        for k, (block, port) in enumerate(zip(blocks, numbers, strict=True))
    ]
    endpoints = [w.listen for w in pool]
    env = _child_environment()
    started = time.monotonic()
    try:
        for k, worker in enumerate(pool):
            command = [
                sys.executable,
                "-m",
                "nhpbc.cli",
                "agent",
                str(scenario_path),
                "--name",
                ",".join(worker.agents),
                "-o",
                str(worker.folder),
                "--mode",
                mode,
                "--lifeline",
                "--quiet",
            ]
            if rt_priority is not None:
                command += ["--rt-priority", str(rt_priority)]
            if connect is not None:
                command += ["--connect", connect, "--client"]
            else:
                command += ["--listen", worker.listen]
                for before in pool[:k]:
                    command += ["--connect", before.listen]
            worker.stderr_path = staging / f"process-{k}.stderr"
            worker.stderr = open(worker.stderr_path, "w", encoding="utf-8")  # noqa: SIM115
            worker.process = subprocess.Popen(
                command,
                stdin=subprocess.PIPE,
                stdout=subprocess.PIPE,
                stderr=worker.stderr,
                text=True,
                env=env,
            )
        _await_ready(pool)
        if not quiet:
            where = connect or ", ".join(f"{w.listen} ({', '.join(w.agents)})" for w in pool)
            print(f"nhpbc: agents up on {where}", file=sys.stderr, flush=True)
        if pid_file is not None:
            _write_pid_file(pid_file, pool)
        begin = time.time() + 0.2 if mode == "realtime" else None
        for worker in pool:
            assert worker.process is not None and worker.process.stdin is not None
            worker.process.stdin.write(f"START {'now' if begin is None else repr(begin)}\n")
            worker.process.stdin.flush()
        for worker in pool:
            assert worker.process is not None
            code = worker.process.wait()
            if not quiet:  # its warnings, if any, are the user's to see
                _forward_stderr(worker)
            if code == 0:
                try:
                    worker.part = read_part(worker.folder)
                except (OSError, EOFError) as error:
                    worker.outcome = f"exited without its part ({error})"
            else:
                reason = worker.last_error()
                worker.outcome = _describe_exit(code) + (f": {reason}" if reason else "")
        return Launch(pool, time.monotonic() - started, endpoints)
    except BaseException:
        stop_all(pool)
        raise
    finally:
        _close_pipes(pool)
        # Children are gone here; their folders were only the launcher's input.
        stop_all(pool, grace=0.0)
        shutil.rmtree(staging, ignore_errors=True)


def _forward_stderr(worker: Worker) -> None:
    """Print what an agent process wrote on stderr, each line prefixed with its agents."""
    try:
        text = worker.stderr_path.read_text(encoding="utf-8")
    except OSError:
        return
    who = ", ".join(worker.agents)
    for line in text.splitlines():
        if line.strip():
            print(f"nhpbc: agent {who}: {line.removeprefix('nhpbc: ')}", file=sys.stderr)


def _await_ready(pool: list[Worker]) -> None:
    """Wait until every process has printed READY; one that ends first fails the launch."""
    selector = selectors.DefaultSelector()
    for worker in pool:
        assert worker.process is not None and worker.process.stdout is not None
        selector.register(worker.process.stdout, selectors.EVENT_READ, worker)
    allowed = STARTUP_TIMEOUT + STARTUP_PER_PROCESS * len(pool)
    deadline = time.monotonic() + allowed
    try:
        while not all(w.ready for w in pool):
            for worker in pool:
                assert worker.process is not None
                if not worker.ready and worker.process.poll() is not None:
                    raise AgentStartError(
                        worker.agents,
                        worker.last_error() or _describe_exit(worker.process.returncode),
                    )
            if time.monotonic() > deadline:
                late = [name for w in pool if not w.ready for name in w.agents]
                raise AgentStartError(late, f"no session after {allowed:g} s (a loaded machine?)")
            for key, _ in selector.select(timeout=0.1):
                line = key.fileobj.readline()  # type: ignore[union-attr]
                if line.strip() == "READY":
                    key.data.ready = True
                    selector.unregister(key.fileobj)
                elif not line:
                    selector.unregister(key.fileobj)
    finally:
        selector.close()
