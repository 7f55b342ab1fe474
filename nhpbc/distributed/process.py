"""``nhpbc agent``: one process hosting one or more agents of a scenario.

Started by hand (a robot's own computer) or by ``nhpbc launch``. It opens
its zenoh session, runs :func:`~nhpbc.distributed.agent_loop.run_agents`
and writes its part into its output folder (the output folder contract of
:mod:`nhpbc.io.output_dir`): ``part.pkl`` (the logs, read back by the
launcher; a pickle, so read only parts you wrote) and ``agent.json`` (what
it saw: neighbours dropped, deadline misses, latencies).

Under a launcher (``--lifeline``) it prints ``READY`` on stdout once its
session is open, waits for a line ``START <wall-clock time>`` on stdin, and
stops (exit 130) when its stdin closes, so that it never outlives the
launcher; a launcher that was killed leaves its temporary folder to them,
and the last of them to stop removes it (:func:`clean_orphaned`).
"""

from __future__ import annotations

import _thread
import json
import os
import pickle
import sys
import tempfile
import threading
from pathlib import Path
from typing import Any

from ..exceptions import ConfigurationError

#: Set once the launcher's end of stdin has closed: the launcher is gone.
_ORPHANED = threading.Event()

#: Prefix of a launcher's temporary folder (:func:`nhpbc.distributed.launch.launch`).
LAUNCH_PREFIX = "nhpbc-launch-"


def _watch_stdin() -> None:
    """Interrupt the main thread when the launcher's end of stdin closes."""
    sys.stdin.read()
    _ORPHANED.set()
    _thread.interrupt_main()


def _await_start() -> float | None:
    line = sys.stdin.readline()
    if not line:  # the launcher went away before the start
        _ORPHANED.set()
        raise KeyboardInterrupt()
    words = line.split()
    return float(words[1]) if len(words) > 1 and words[1] != "now" else None


def clean_orphaned(output: Path) -> None:
    """Remove this process's files from its dead launcher's folder, then the folder once empty.

    A launcher that was killed (SIGKILL) cannot remove its folder; its agent
    processes notice (their stdin closes) and each removes its own stderr
    file ``<output>.stderr`` and its output folder, then the launcher's
    folder if nothing else is left in it. Only a folder of the launcher's
    own making is touched: ``output``'s parent must be named
    ``nhpbc-launch-*`` and sit in the system's temporary directory.
    """
    folder = output.resolve().parent
    if not folder.name.startswith(LAUNCH_PREFIX):
        return
    if folder.parent != Path(tempfile.gettempdir()).resolve():
        return
    for path in (output.with_name(output.name + ".stderr"), output / "part.pkl"):
        path.unlink(missing_ok=True)
    for path in (output, folder):
        try:
            path.rmdir()  # only when empty: anything else there stays
        except OSError:
            pass


def check_rt_priority(priority: int | None, mode: str) -> None:
    """Refuse an ``--rt-priority`` that is out of range or given in lockstep.

    Raises:
        ConfigurationError: naming ``--rt-priority``.
    """
    if priority is None:
        return
    low, high = os.sched_get_priority_min(os.SCHED_FIFO), os.sched_get_priority_max(os.SCHED_FIFO)
    if not low <= priority <= high:
        raise ConfigurationError(
            "--rt-priority", f"must be in {low}..{high}, got {priority}", "e.g. --rt-priority 10"
        )
    if mode != "realtime":
        raise ConfigurationError(
            "--rt-priority",
            "a scheduling priority only matters in real time (lockstep waits for its neighbours)",
            "add --mode realtime, or leave --rt-priority out",
        )


def use_rt_priority(priority: int) -> None:
    """Put this process under SCHED_FIFO at ``priority`` (before its zenoh session opens).

    Threads inherit the policy when they are created, so zenoh's runtime
    threads and the loop's own run under it too. The kernel keeps 5 % of
    each second for other tasks (``sched_rt_runtime_us``), so a team that
    needs more CPU than the machine has cannot lock it up.

    Raises:
        ConfigurationError: the system does not permit it (naming the fix).
    """
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except (PermissionError, OSError) as error:
        raise ConfigurationError(
            "--rt-priority",
            f"SCHED_FIFO at priority {priority} is not permitted here ({error.strerror})",
            "run as root, grant CAP_SYS_NICE, or raise the rtprio limit (ulimit -r); "
            "or leave --rt-priority out",
        ) from None


def read_part(folder: Path) -> Any:
    """The :class:`~nhpbc.distributed.agent_loop.Part` that ``nhpbc agent`` wrote in ``folder``."""
    with open(folder / "part.pkl", "rb") as stream:
        return pickle.load(stream)


def agent_command(args: Any) -> int:
    """Body of ``nhpbc agent`` (exit 0 once its part is written)."""
    from ..io.output_dir import check_output, staged_output
    from ..io.scenario import load_scenario
    from .agent_loop import check_distributable, run_agents
    from .merge import network_statistics
    from .zenoh_ import ZenohLink

    scenario = load_scenario(args.scenario)
    check_distributable(scenario)
    names = [name for name in args.name.split(",") if name]
    known = [agent.name for agent in scenario.agents]
    for name in names:
        if name not in known:
            raise ConfigurationError(
                "--name", f"no agent {name!r} in {args.scenario}; agents: {', '.join(known)}"
            )
    if not names:
        raise ConfigurationError("--name", "name at least one agent of the scenario")
    output = args.output or Path("out") / f"{scenario.name}-{names[0]}"
    check_output(output)
    check_rt_priority(args.rt_priority, args.mode)
    if args.rt_priority is not None:
        use_rt_priority(args.rt_priority)
    link = ZenohLink(scenario.name, args.listen or [], args.connect or [], client=args.client)
    try:
        ready = None
        if args.lifeline:

            def ready() -> float | None:
                print("READY", flush=True)
                start = _await_start()
                threading.Thread(target=_watch_stdin, daemon=True).start()
                return start

        part = run_agents(scenario, names, link, mode=args.mode, start=args.start_at, ready=ready)
    except KeyboardInterrupt:
        if args.lifeline and _ORPHANED.is_set():
            link.close()
            clean_orphaned(output)
        raise
    finally:
        link.close()
    report = {
        "scenario": scenario.name,
        "agents": part.names,
        "mode": part.mode,
        "samples": part.steps,
        "dropped": part.dropped,
        "failure": part.result.failure,
        "network": network_statistics([part]),
        "wall_time_s": part.result.wall_time,
    }
    with staged_output(output) as staging:
        with open(staging / "part.pkl", "wb") as stream:
            pickle.dump(part, stream, protocol=pickle.HIGHEST_PROTOCOL)
        (staging / "agent.json").write_text(json.dumps(report, indent=2) + "\n", encoding="utf-8")
    if not args.quiet:
        dropped = ", ".join(f"{n} at {d['failed_at']:.3g} s" for n, d in part.dropped.items())
        print(
            f"{', '.join(part.names)}: {part.steps} samples in {part.result.wall_time:.3g} s "
            f"({part.mode}){'; dropped ' + dropped if dropped else ''}; results in {output}/"
        )
    return 0
