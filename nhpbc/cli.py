"""Command line: ``nhpbc run``, ``view``, ``validate``, ``plot``, ``launch``, ``agent``, ``sweep``.

``launch`` and ``agent`` run a scenario's agents as separate processes over
zenoh (:mod:`nhpbc.distributed`, docs/distributed.md).

Exit codes: 0 every agent with a goal converged; 1 the run finished but an
agent stalled, did not finish or diverged, or it reached its wall-clock
limit, or it could not be saved (read-only, disk full: the message names the
path); 2 bad input (one message naming the field, no traceback), including
an output folder that holds files nhpbc did not write; 130 interrupted
(Ctrl-C or SIGTERM; the staging folder is removed and an earlier run kept).

``sweep`` (:mod:`nhpbc.sweeps`): 0 every run of the sweep ran (its row is
``ok`` or ``failed``); 1 a row is ``invalid``, ``timeout`` or ``error``, or
the table could not be saved; 2 a bad sweep file, option or output folder
(nothing written); 130 interrupted (the finished rows are saved).

The output folder contract (:mod:`nhpbc.io.output_dir`): nhpbc replaces only
a folder that it wrote itself, checked before simulating.

``run`` also writes scene.html (a meshcat recording, :mod:`nhpbc.viz.scene`)
unless ``--no-scene``. The scene is an extra: if it cannot be built (a mesh
file that cannot be read, meshcat missing or broken, a geometry it cannot
draw), ``run`` warns on stderr, leaves scene.html out, and writes every other
result and keeps its exit code; a failure that looks like a bug also prints
its traceback.
"""

from __future__ import annotations

import argparse
import gc
import json
import signal
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from . import __version__
from .exceptions import NhpbcError

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT, EXIT_INTERRUPTED = 0, 1, 2, 130

_EPILOG_RUN = """example:
  nhpbc run scenarios/paper_single_robot.yaml -o out/paper
  nhpbc run scenarios/full_state.yaml --json --quiet
  nhpbc run scenarios/ddr_formation.yaml --no-scene
"""

_EPILOG_SWEEP = """example:
  nhpbc sweep sweeps/paper_basin.yaml -o out/basin --workers 2
  nhpbc sweep sweeps/swap_eta_rate.yaml --engine ray
The same command on the same folder skips the finished runs.
"""

_EPILOG_VIEW = """example:
  nhpbc view scenarios/paper_heterogeneous.yaml --port 7000
  then open http://127.0.0.1:7000/static/ in a browser; Ctrl-C stops the server.
"""


_EPILOG_LAUNCH = """example:
  nhpbc launch scenarios/ddr_formation.yaml -o out/ddr --mode lockstep
  nhpbc launch scenarios/ddr_formation.yaml --mode realtime --workers 2 --pid-file pids.json
The scenario needs a control_rate. See docs/distributed.md for the wire format.
"""

_EPILOG_AGENT = """example (two terminals):
  nhpbc launch team.yaml --external F --ports 7447
  nhpbc agent team.yaml --name F --connect tcp/127.0.0.1:7447 --connect tcp/127.0.0.1:7448
"""


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="nhpbc",
        description="Distributed IDA-PBC for nonholonomic robot teams.",
    )
    parser.add_argument("--version", action="version", version=f"nhpbc {__version__}")
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    run = commands.add_parser(
        "run",
        help="simulate a scenario and write summary, trajectory and figures",
        epilog=_EPILOG_RUN,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    run.add_argument("scenario", type=Path, help="scenario YAML file")
    run.add_argument("-o", "--output", type=Path, help="output folder (default out/<name>)")
    run.add_argument("--quiet", action="store_true", help="no progress bar, no report")
    run.add_argument("--json", action="store_true", help="print the summary as JSON")
    run.add_argument("--no-figures", action="store_true", help="skip the figures")
    run.add_argument("--format", default="png", choices=("png", "svg", "pdf"), help="figure format")
    run.add_argument("--no-scene", action="store_true", help="skip scene.html (meshcat recording)")
    run.add_argument(
        "--fps",
        type=float,
        default=None,
        help="frame rate of scene.html (default 30, lower for teams above 10 agents)",
    )
    run.add_argument(
        "--wall-clock-limit",
        type=float,
        metavar="SECONDS",
        help="stop the run after SECONDS of wall-clock time (overrides "
        "integrator.wall_clock_limit)",
    )

    view = commands.add_parser(
        "view",
        help="run a scenario and play it in a live meshcat viewer on 127.0.0.1",
        epilog=_EPILOG_VIEW,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    view.add_argument("scenario", type=Path, help="scenario YAML file")
    view.add_argument(
        "--port", type=int, help="web port of the viewer (default: first free from 7000)"
    )
    view.add_argument("-o", "--output", type=Path, help="output folder (default out/<name>)")
    view.add_argument("--quiet", action="store_true", help="no progress bar, no report")
    view.add_argument(
        "--fps", type=float, default=None, help="frame rate of the animation (default as run)"
    )
    view.add_argument(
        "--serve-for",
        type=float,
        metavar="SECONDS",
        help="stop the server after SECONDS (default: at Ctrl-C)",
    )
    view.add_argument(
        "--wall-clock-limit",
        type=float,
        metavar="SECONDS",
        help="stop the run after SECONDS of wall-clock time",
    )
    view.set_defaults(json=False, no_figures=False, format="png", no_scene=False)

    validate = commands.add_parser(
        "validate",
        help="check a scenario without running it",
        epilog="example:\n  nhpbc validate scenarios/knife_edge.yaml",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    validate.add_argument("scenario", type=Path)
    validate.add_argument("--json", action="store_true", help="print the result as JSON")

    robots = commands.add_parser(
        "robots",
        help="list built-in models, shipped URDFs and example-robot-data robots",
        epilog="example:\n  nhpbc robots --details",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    robots.add_argument("--details", action="store_true", help="also list joints and frames")
    robots.add_argument("--json", action="store_true", help="print the list as JSON")

    launch = commands.add_parser(
        "launch",
        help="run a scenario as separate agent processes over zenoh (lockstep or real time)",
        epilog=_EPILOG_LAUNCH,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    launch.add_argument("scenario", type=Path, help="scenario YAML file (needs control_rate)")
    launch.add_argument("-o", "--output", type=Path, help="output folder (default out/<name>)")
    launch.add_argument(
        "--workers",
        type=int,
        metavar="K",
        help="host the agents in K processes (default: one each)",
    )
    launch.add_argument(
        "--mode",
        default="lockstep",
        choices=("lockstep", "realtime"),
        help="lockstep: simulated time, equal to 'nhpbc run'; realtime: wall-clock pacing",
    )
    launch.add_argument(
        "--connect",
        metavar="ENDPOINT",
        help="join a zenoh router (tcp/HOST:PORT) instead of peers on 127.0.0.1",
    )
    launch.add_argument(
        "--rt-priority",
        type=int,
        metavar="N",
        help="realtime: run the agent processes under SCHED_FIFO at priority N (1-99; needs "
        "root or CAP_SYS_NICE), so that other jobs on the machine do not delay their samples",
    )
    launch.add_argument(
        "--pid-file", type=Path, metavar="PATH", help="write {agent: pid} as JSON once all are up"
    )
    launch.add_argument(
        "--ports",
        type=int,
        metavar="FIRST",
        help="listen on 127.0.0.1 ports FIRST, FIRST+1, ... (default: free ports)",
    )
    launch.add_argument(
        "--external",
        action="append",
        default=[],
        metavar="NAME",
        help="agent hosted elsewhere (another computer, your own program): not started, "
        "waited for (repeatable)",
    )
    launch.add_argument("--quiet", action="store_true", help="no report")
    launch.add_argument("--json", action="store_true", help="print the summary as JSON")
    launch.add_argument("--no-figures", action="store_true", help="skip the figures")
    launch.add_argument("--format", default="png", choices=("png", "svg", "pdf"))
    launch.add_argument("--no-scene", action="store_true", help="skip scene.html")
    launch.add_argument("--fps", type=float, default=None, help="frame rate of scene.html")

    agent = commands.add_parser(
        "agent",
        help="run one agent (or several) of a scenario in this process, over zenoh",
        epilog=_EPILOG_AGENT,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    agent.add_argument("scenario", type=Path, help="scenario YAML file (the same on every host)")
    agent.add_argument("--name", required=True, help="the agent to host (NAME or NAME,NAME,...)")
    agent.add_argument(
        "--connect",
        action="append",
        metavar="ENDPOINT",
        help="zenoh endpoint to connect to: the other agents or a router (repeatable)",
    )
    agent.add_argument(
        "--listen", action="append", metavar="ENDPOINT", help="zenoh endpoint to listen on"
    )
    agent.add_argument("--client", action="store_true", help="be a client of a zenoh router")
    agent.add_argument("--mode", default="lockstep", choices=("lockstep", "realtime"))
    agent.add_argument(
        "--rt-priority",
        type=int,
        metavar="N",
        help="realtime: SCHED_FIFO at priority N (1-99; needs root or CAP_SYS_NICE)",
    )
    agent.add_argument(
        "--start-at",
        type=float,
        metavar="EPOCH",
        help="realtime: wall-clock time (Unix seconds) of the first sample (default: now)",
    )
    agent.add_argument(
        "-o", "--output", type=Path, help="output folder (default out/<name>-<agent>)"
    )
    agent.add_argument("--quiet", action="store_true", help="no report")
    agent.add_argument("--lifeline", action="store_true", help=argparse.SUPPRESS)

    sweep = commands.add_parser(
        "sweep",
        help="run many variants of a scenario in parallel into one table, with maps",
        epilog=_EPILOG_SWEEP,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    sweep.add_argument("sweep", type=Path, help="sweep YAML file (base scenario, parameters)")
    sweep.add_argument(
        "-o", "--output", type=Path, help="sweep folder (default out/<name>); resumes into it"
    )
    sweep.add_argument("--engine", default="local", choices=("local", "ray"))
    sweep.add_argument(
        "--workers", type=int, help="worker processes (default: the CPU count) or Ray CPUs"
    )
    sweep.add_argument("--address", help="Ray cluster to connect to (with --engine ray)")
    sweep.add_argument(
        "--keep",
        action="append",
        default=[],
        metavar="WHAT",
        help="also keep 'trajectories' (runs/<id>/trajectory.npz)",
    )
    sweep.add_argument("--no-figures", action="store_true", help="skip the figures")
    sweep.add_argument("--format", default="png", choices=("png", "svg", "pdf"))
    sweep.add_argument("--quiet", action="store_true", help="no progress bar, no report")

    plot = commands.add_parser(
        "plot",
        help="redraw the figures of a saved run or sweep",
        epilog="example:\n  nhpbc plot out/paper_single_robot --format pdf",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    plot.add_argument("outdir", type=Path, help="folder written by 'nhpbc run' or 'nhpbc sweep'")
    plot.add_argument("--format", default="png", choices=("png", "svg", "pdf"))
    return parser


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised like Ctrl-C so that every clean-up path runs."""


def _on_sigterm(signum: int, frame: Any) -> None:
    raise Terminated()


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``nhpbc`` console script."""
    try:
        previous = signal.signal(signal.SIGTERM, _on_sigterm)
    except ValueError:  # not the main thread (an embedding program): leave it be
        previous = None
    try:
        try:
            args = _parser().parse_args(argv)
        except KeyboardInterrupt as interrupt:
            return _interrupted(interrupt)
        return _main(args)
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


def _interrupted(interrupt: KeyboardInterrupt) -> int:
    what = "terminated (SIGTERM)" if isinstance(interrupt, Terminated) else "interrupted"
    saved = getattr(interrupt, "saved", None)
    said = getattr(interrupt, "saved_what", "the run was saved to {} first")
    done = said.format(saved) if saved else "nothing was written"
    print(f"nhpbc: {what}; {done}", file=sys.stderr)
    return EXIT_INTERRUPTED


def _main(args: argparse.Namespace) -> int:
    from .signals import deferred_signals

    try:
        # A signal while compiled modules initialise would become an ImportError.
        with deferred_signals("its modules are loaded"):
            from .io.output_dir import SaveError
            from .io.run_guard import WallClockExceeded
    except KeyboardInterrupt as interrupt:
        return _interrupted(interrupt)
    try:
        if args.command == "run":
            return _run(args)
        if args.command == "validate":
            return _validate(args)
        if args.command == "robots":
            return _robots(args)
        if args.command == "view":
            return _view(args)
        if args.command == "sweep":
            return _sweep(args)
        if args.command == "launch":
            return _launch(args)
        if args.command == "agent":
            from .distributed.process import agent_command

            return agent_command(args)
        return _plot(args)
    except (SaveError, WallClockExceeded) as error:
        # The run was simulated (or started) but has no saved result: a failed run.
        print(f"nhpbc: error: {error}", file=sys.stderr)
        return EXIT_FAILED
    except NhpbcError as error:
        print(f"nhpbc: error: {error}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt as interrupt:
        return _interrupted(interrupt)
    except BrokenPipeError:
        # The reader went away (e.g. `nhpbc validate ... | head`): stop quietly.
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return EXIT_OK


def _figure_meta(scenario: Any, summary: dict[str, Any]) -> dict[str, dict[str, Any]]:
    meta = {}
    for agent in scenario.agents:
        if agent.name not in summary["agents"]:
            continue  # a launch's agent that left no log
        goal_s = getattr(agent.controller, "goal_s", None)
        if goal_s is None:
            goal_s = getattr(agent.controller, "goal_position", None)
        goal_r = getattr(agent.controller, "goal_r", None)
        meta[agent.name] = {
            "goal_s": None if goal_s is None else np.asarray(goal_s).tolist(),
            "goal_r": None if goal_r is None else np.asarray(goal_r).tolist(),
            "coordinates": list(agent.model.coordinate_names),
            "inputs": list(agent.model.input_names),
            "controller": agent.controller.describe(),
            "status": summary["agents"][agent.name]["status"],
        }
    avoidance = getattr(scenario, "avoidance", None)
    if avoidance is not None:
        for i, agent in enumerate(scenario.agents):
            if agent.name not in meta:
                continue
            # Influence circle about the base (wheeled) or None (arms: not a disc).
            geometry = avoidance.geometries[i]
            radius = getattr(geometry, "radius", None)
            meta[agent.name]["influence"] = (
                None
                if radius is None
                else {"body_radius": radius, "distance": avoidance.fields[i].influence_distance}
            )
    return meta


def _run(args: argparse.Namespace, scene_sink: Any = None) -> int:
    """Simulate, summarise and write a run; ``scene_sink`` receives the scene recording."""
    from .io.output_dir import check_output
    from .signals import deferred_signals

    # A signal during the import of a compiled module (matplotlib, meshcat's
    # zmq) becomes an ImportError; held here, it is raised once they are loaded.
    with deferred_signals("its modules are loaded"):
        from .io.results import write_run  # noqa: F401  (loaded now, used by _finish)
        from .io.run_scenario import simulate_scenario
        from .io.scenario import load_scenario
        from .simulation.analysis import summarize  # noqa: F401  (loaded now, used by _finish)

        if not args.no_figures:  # matplotlib only when figures are drawn
            from .viz.figures import draw_figures  # noqa: F401  (loaded now, used by _finish)
        if not args.no_scene:
            try:
                from .viz import scene  # noqa: F401  (loaded now, used by _record_scene)
            except ImportError:
                pass  # _record_scene warns and leaves scene.html out

    scenario = load_scenario(args.scenario)
    output = args.output or Path("out") / scenario.name
    check_output(output)  # before simulating: never a run that cannot be saved there
    fps = None if args.no_scene else _scene_rate(args.fps, scenario, quiet=args.quiet)
    limit = getattr(args, "wall_clock_limit", None)
    if limit is not None and not 0 < limit <= 1e7:
        from .exceptions import ConfigurationError

        raise ConfigurationError("--wall-clock-limit", f"must be in (0, 1e7] s, got {limit:g}")
    if limit is None:
        limit = scenario.spec.integrator.wall_clock_limit
    progress, close = _progress(scenario.options.duration, quiet=args.quiet)
    # The team lives until the process ends: keep the collector's full
    # passes off its objects (about 10 % of a 1000-robot run).
    gc.freeze()
    try:
        result = simulate_scenario(scenario, limit, progress)
    finally:
        close()
    return _finish(args, scenario, result, output, fps, scene_sink=scene_sink)


def _finish(
    args: argparse.Namespace,
    scenario: Any,
    result: Any,
    output: Path,
    fps: float | None,
    agents: list[Any] | None = None,
    extra: dict[str, Any] | None = None,
    scene_sink: Any = None,
) -> int:
    """Summarise ``result`` and write the run (``nhpbc run`` and ``nhpbc launch``).

    ``agents`` are the agents that have logs (default: all); ``extra`` is
    merged into the summary last (a launch's failed agents and network).
    """
    from .io.results import trajectory_arrays, write_run
    from .io.run_scenario import tolerances_of
    from .simulation.analysis import summarize

    if not args.no_figures:
        from .viz.figures import draw_figures
    agents = list(scenario.agents) if agents is None else agents
    summary = summarize(agents, result, scenario.options.duration, tolerances_of(scenario))
    summary = {"scenario": scenario.name, "source": str(args.scenario), **summary}
    meta = _figure_meta(scenario, summary)
    summary["figure_meta"] = meta
    if extra:
        for key, value in extra.items():
            if isinstance(value, dict) and isinstance(summary.get(key), dict):
                summary[key] = {**summary[key], **value}
            else:
                summary[key] = value
    arrays = trajectory_arrays(result)
    for agent in agents:
        q = result.agents[agent.name].q
        points = agent.controller.compute_task_point(q) if len(q) else None
        if points is not None:  # every sample at once (the laws take a batch axis)
            arrays[f"{agent.name}/position"] = np.asarray(points, dtype=float).reshape(len(q), 3)

    def figures(folder: Path) -> list[Path]:
        return draw_figures(arrays, meta, folder, fmt=args.format)

    files = {}
    if not args.no_scene and len(agents) < len(scenario.agents):
        print("nhpbc: warning: scene.html not written: some agents have no log", file=sys.stderr)
    elif not args.no_scene:
        recording = _record_scene(scenario, arrays, meta, fps)
        if recording is not None:
            files["scene.html"] = recording.static_html(title=f"nhpbc: {scenario.name}")
            if scene_sink is not None:
                scene_sink(recording)
    write_run(output, result, summary, None if args.no_figures else figures, arrays, files=files)
    if args.json:
        from .io.results import json_safe

        print(json.dumps(json_safe(summary), indent=2))
    elif not args.quiet:
        _report(summary, output, figures=not args.no_figures)
    return int(summary["exit_code"])


def _launch(args: argparse.Namespace) -> int:
    """``nhpbc launch``: agent processes over zenoh, then one result as ``nhpbc run`` writes it."""
    from .io.output_dir import check_output
    from .signals import deferred_signals

    with deferred_signals("its modules are loaded"):
        from .distributed.agent_loop import check_distributable, network_timeout
        from .distributed.launch import launch
        from .distributed.merge import merge_parts, network_statistics
        from .io.scenario import load_scenario

        if not args.no_figures:
            from .viz.figures import draw_figures  # noqa: F401  (loaded now, used by _finish)

    from .distributed.process import check_rt_priority

    check_rt_priority(args.rt_priority, args.mode)
    scenario = load_scenario(args.scenario)
    check_distributable(scenario)
    output = args.output or Path("out") / scenario.name
    check_output(output)
    fps = None if args.no_scene else _scene_rate(args.fps, scenario, quiet=args.quiet)
    run = launch(
        args.scenario,
        scenario,
        mode=args.mode,
        workers=args.workers,
        connect=args.connect,
        pid_file=args.pid_file,
        ports=args.ports,
        external=tuple(args.external),
        quiet=args.quiet,
        rt_priority=args.rt_priority,
    )
    parts = [w.part for w in run.workers if w.part is not None]
    dead = {name: w.outcome for w in run.workers if w.part is None for name in w.agents}
    if not parts:
        outcomes = "; ".join(f"{', '.join(w.agents)}: {w.outcome}" for w in run.workers)
        print(f"nhpbc: error: no agent process finished ({outcomes})", file=sys.stderr)
        return EXIT_FAILED
    result = merge_parts(scenario, parts)  # wall time: the slowest process's loop
    failed: dict[str, Any] = {}
    for name in [*dead, *args.external]:
        noticed = [p.dropped[name] for p in parts if name in p.dropped]
        failed[name] = {
            # An external agent is failed once its neighbours dropped it.
            "status": "failed" if name in dead or noticed else "external",
            "failed_at": min((d["failed_at"] for d in noticed), default=None),
            "last_heard": max((d["last_heard"] or 0.0 for d in noticed), default=None),
            "process": dead.get(name, "hosted elsewhere"),
        }
        if name not in dead and not noticed:
            del failed[name]["failed_at"], failed[name]["last_heard"]
    hosted = [agent for agent in scenario.agents if agent.name in result.agents]
    extra: dict[str, Any] = {
        "agents": failed,
        "distributed": {
            "mode": args.mode,
            "processes": len(run.workers),
            "transport": f"zenoh client of {args.connect}" if args.connect else "zenoh peers",
            "endpoints": [] if args.connect else run.endpoints,
            "timeout_s": network_timeout(scenario),
            "launch_wall_time_s": run.wall_time,
            "rt_priority": args.rt_priority,
            "dropped": sorted({n for p in parts for n in p.dropped}),
        },
    }
    if args.mode == "realtime":
        extra["network"] = network_statistics(parts)
    if any(entry["status"] == "failed" for entry in failed.values()):
        extra["status"] = "failed"
        extra["exit_code"] = EXIT_FAILED
    return _finish(args, scenario, result, output, fps, agents=hosted, extra=extra)


def _report(summary: dict[str, Any], output: Path, figures: bool = True) -> None:
    print(
        f"{summary['scenario']}: {summary['simulated_time']:.3g} s simulated in "
        f"{summary['wall_time_s']:.3g} s ({summary['realtime_factor']:.3g}x real time, "
        f"{summary['mode']})"
    )
    if summary["failure"]:
        print(f"  integration stopped: {summary['failure']}")
    for name, entry in summary["agents"].items():
        line = f"  {name:<16} {entry['status']:<11}"
        if entry["status"] in ("failed", "external"):
            when = entry.get("failed_at")
            dropped = "" if when is None else f", dropped by its neighbours at {when:.3g} s"
            print(f"{line} {entry['process']}{dropped}")
            continue
        if entry["position_error"] is not None:
            line += f" position error {entry['position_error']:.3g} m"
        if entry["orientation_error"] is not None:
            line += f", orientation error {entry['orientation_error']:.4f} rad"
        if entry["settling_time"] is not None:
            line += f", settled at {entry['settling_time']:.2f} s"
        limits = entry.get("actuator_limits")
        if limits is not None and limits["time_at_saturation"] > 0.0:
            line += f", actuator limits acting {limits['time_at_saturation']:.2f} s"
        print(line)
        if entry["status"] == "stalled":
            stall = entry["stall"]
            q_stop = np.round(stall["q"], 4).tolist()
            print(f"  {'':<16} stopped at q = {q_stop}: {stall.get('explanation', '')}")
    for key, edge in summary.get("edges", {}).items():
        settled = edge["settling_time"]
        when = f", below 1 cm from {settled:.2f} s" if settled is not None else ", never below 1 cm"
        print(f"  edge {key:<22} final error {edge['final_error']:.3g}{when}")
    if "avoidance" in summary:
        entry = summary["avoidance"]
        closest = entry["min_distance"]
        mode = "APF on" if entry["reacting"] else "monitoring only"
        if closest is None:
            print(f"  avoidance ({mode}): no pair came within influence distance")
        else:
            verdict = "safe" if entry["safe"] else "UNSAFE"
            a, b = closest["pair"]
            print(
                f"  avoidance ({mode}): closest approach {closest['distance']:.3g} m "
                f"({a}--{b} at {closest['time']:.2f} s), safety margin "
                f"{entry['safety_margin']:g} m: {verdict}"
            )
        for collision in entry["collisions"]:
            a, b = collision["pair"]
            print(f"  COLLISION {a}--{b}: distance {collision['distance']:.3g} m")
    if "team" in summary:
        team = summary["team"]
        verdict = "consensus" if team["consensus"] else "NO consensus"
        print(
            f"  team: {verdict}; Σ H_d + V_c from {team['lyapunov_initial']:.4g} to "
            f"{team['lyapunov_final']:.4g}, largest rise {team['lyapunov_max_increase']:.3g}"
        )
    if "network" in summary:
        network = summary["network"]
        print(f"  network: {network['guarantee']}")
        for key, directions in network["edges"].items():
            for direction, c in directions.items():
                delay = "" if c["mean_delay"] is None else f", delay mean {c['mean_delay']:.3g} s"
                delay += "" if c["max_delay"] is None else f" max {c['max_delay']:.3g} s"
                print(
                    f"    {key} {direction}: sent {c['sent']}, delivered {c['delivered']}, "
                    f"lost {c['lost']}{delay}"
                )
        for name, at in network["failed"].items():
            print(f"    {name} failed at {at:g} s")
    written = "summary.json, trajectory.npz" + (", figures/" if figures else "")
    written += ", scene.html" if (output / "scene.html").is_file() else ""
    print(f"  results in {output}/ ({written})")


def _scene_rate(requested: float | None, scenario: Any, quiet: bool = False) -> float:
    """The frame rate of scene.html, checked before the run (``--fps``).

    An explicit rate must be finite, in (0, MAX_FPS], and keep frames × agents
    within :data:`~nhpbc.io.limits.MAX_SCENE_FRAMES`; the default rate is
    lowered to fit instead.
    """
    import math

    from .exceptions import ConfigurationError
    from .io.limits import MAX_FPS, MAX_SCENE_FRAMES

    if requested is not None and not (math.isfinite(requested) and 0 < requested <= MAX_FPS):
        raise ConfigurationError("--fps", f"must be in (0, {MAX_FPS:g}], got {requested:g}")
    agents = len(scenario.agents)
    rate = scene_frame_rate(agents, requested)
    frames = scenario.options.duration * rate * agents
    if frames <= MAX_SCENE_FRAMES:
        return rate
    if requested is not None:
        raise ConfigurationError(
            "--fps",
            f"{frames:.3g} frames × agents in scene.html, above the limit of {MAX_SCENE_FRAMES:,}",
            "lower --fps, or leave the scene out with --no-scene",
        )
    fitted = MAX_SCENE_FRAMES / (scenario.options.duration * agents)
    if not quiet:
        print(
            f"nhpbc: note: scene.html at {fitted:.3g} fps to stay within its size limit",
            file=sys.stderr,
        )
    return fitted


def scene_frame_rate(agents: int, requested: float | None = None) -> float:
    """Frame rate of scene.html: ``requested``, else 30 fps up to 10 agents, then 300/N (≥ 5).

    A recording's size grows with agents × frames; large teams get fewer
    frames so that a long run of a hundred robots stays a few megabytes.
    """
    if requested is not None:
        return requested
    return max(5.0, min(30.0, 300.0 / max(agents, 1)))


def _record_scene(
    scenario: Any, arrays: dict[str, Any], meta: dict[str, Any], fps: float | None
) -> Any:
    """The run's meshcat recording, or None after a warning (see the module docstring)."""
    import traceback

    influence = {}
    for name, entry in meta.items():
        circle = entry.get("influence")
        if circle:  # a disc around the base: body radius + influence distance
            influence[name] = float(circle["body_radius"]) + float(circle["distance"])
    try:
        from .viz.scene import record_scene

        trajectories = {agent.name: arrays[f"{agent.name}/q"] for agent in scenario.agents}
        rate = scene_frame_rate(len(scenario.agents), fps)
        recording, _ = record_scene(scenario, arrays["t"], trajectories, influence, fps=rate)
        return recording
    except (OSError, ImportError, ValueError, TypeError, NhpbcError) as error:
        print(f"nhpbc: warning: scene.html not written: {error}", file=sys.stderr)
    except Exception as error:  # a bug: keep the other results, show the traceback
        traceback.print_exc()
        print(f"nhpbc: warning: scene.html not written: {error!r}", file=sys.stderr)
    return None


def _view(args: argparse.Namespace) -> int:
    """Run the scenario, then serve its scene on 127.0.0.1 until Ctrl-C or --serve-for."""
    import time

    from .viz.scene import LiveViewer

    if args.port is not None and not 0 < args.port < 65536:
        from .exceptions import ConfigurationError

        raise ConfigurationError("--port", f"must be in 1..65535, got {args.port}")
    if args.port is not None:
        _check_port(args.port)  # before the run, not after its results are written
    recordings: list[Any] = []
    code = _run(args, scene_sink=recordings.append)
    if not recordings:
        print("nhpbc: error: the scene could not be built; nothing to show", file=sys.stderr)
        return EXIT_FAILED
    viewer = LiveViewer(port=args.port).start()
    try:
        recordings[0].replay(viewer.window)
        print(f"meshcat viewer at {viewer.url} (127.0.0.1 only); Ctrl-C stops it", flush=True)
        deadline = None if args.serve_for is None else time.monotonic() + args.serve_for
        while deadline is None or time.monotonic() < deadline:
            time.sleep(0.1)
    except KeyboardInterrupt:
        # The run is over and saved: stopping the viewer keeps its exit code.
        print("nhpbc: viewer stopped", file=sys.stderr)
    finally:
        viewer.close()
    return code


def _check_port(port: int) -> None:
    """Refuse a port of 127.0.0.1 that is taken (checked before the run)."""
    import socket

    from .exceptions import ConfigurationError

    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as probe:
        try:
            probe.bind(("127.0.0.1", port))
        except OSError as error:
            raise ConfigurationError(
                "--port",
                f"port {port} on 127.0.0.1 cannot be used: {error.strerror or error}",
                "choose another port, or leave --port out to take the first free one",
            ) from None


def _validate(args: argparse.Namespace) -> int:
    from .io.scenario import load_scenario

    scenario = load_scenario(args.scenario)
    report: dict[str, Any] = {
        "scenario": scenario.name,
        "valid": True,
        "agents": {
            agent.name: {"model": agent.model.describe(), "controller": agent.controller.describe()}
            for agent in scenario.agents
        },
    }
    if args.json:
        print(json.dumps(report, indent=2))
    else:
        print(f"{args.scenario}: valid ({len(scenario.agents)} agents)")
        for name, entry in report["agents"].items():
            print(f"  {name}: {entry['model']}; {entry['controller']}")
    return EXIT_OK


def _robots(args: argparse.Namespace) -> int:
    from .robots.catalog import robot_catalog

    catalog = robot_catalog()
    if args.json:
        print(json.dumps(catalog, indent=2))
        return EXIT_OK
    print("built-in models (model.type):")
    for entry in catalog["builtin"]:
        print(f"  {entry['type']:<20} {entry['description']}")
    for title, key in (("shipped URDFs", "shipped"), ("example-robot-data", "example_robot_data")):
        print(f"{title}:")
        if not catalog[key]:
            print("  (none found)")
        for entry in catalog[key]:
            if "error" in entry:
                print(f"  {entry['name']:<20} cannot be loaded: {entry['error']}")
                continue
            print(f"  {entry['name']:<20} {entry['joints_count']} joints  {entry['source']}")
            if args.details:
                print(f"  {'':<20} joints: {', '.join(entry['joints'])}")
                print(f"  {'':<20} frames: {', '.join(entry['frames'])}")
    return EXIT_OK


def _sweep(args: argparse.Namespace) -> int:
    from .sweeps import load_sweep, run_sweep

    output = args.output
    if output is None:
        output = Path("out") / load_sweep(args.sweep).name
    result = run_sweep(
        args.sweep,
        output,
        engine=args.engine,
        workers=args.workers,
        address=args.address,
        keep=tuple(args.keep),
        quiet=args.quiet,
        figures=not args.no_figures,
        figure_format=args.format,
    )
    return result.exit_code


def _plot(args: argparse.Namespace) -> int:
    from .io.saved_run import read_saved_run, write_figures
    from .sweeps.folder import SWEEP_JSON

    if (args.outdir / SWEEP_JSON).is_file():
        from .sweeps.driver import redraw_sweep_figures

        folder, written = redraw_sweep_figures(args.outdir, args.format)
        print(f"wrote {len(written)} figures to {folder}/")
        return EXIT_OK

    summary, arrays = read_saved_run(args.outdir)
    folder, written = write_figures(args.outdir, arrays, summary, args.format)
    print(f"wrote {len(written)} figures to {folder}/")
    return EXIT_OK


def _progress(duration: float, quiet: bool) -> tuple[Any, Any]:
    """A progress bar on stderr with simulated time and realtime factor.

    Shown only on a terminal, not with --quiet, and only once a run has
    lasted two seconds.
    """
    if quiet or not sys.stderr.isatty():
        return None, lambda: None
    from tqdm import tqdm

    bar = tqdm(
        total=duration,
        unit="s sim",
        delay=2.0,
        file=sys.stderr,
        leave=False,
        bar_format="{l_bar}{bar}| {n:.2f}/{total:.2f} s sim [{elapsed}, {rate_fmt}]",
    )
    state = {"t": 0.0}

    def update(t: float) -> None:
        t = min(t, duration)
        if t > state["t"]:
            bar.update(t - state["t"])
            state["t"] = t

    return update, bar.close


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
