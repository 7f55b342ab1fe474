"""The failure paths of the command line, tried as a careful user and an attacker would.

Every case runs the real ``nhpbc`` process (``python -m nhpbc.cli``) in a
folder of its own, with a time limit, and is judged on what a person sees:
the exit code, no traceback on stderr, a message naming the field or path,
and what is left on disk (a user's files kept, no staging folder left).
The wall time and the peak memory (``wait4``'s maximum resident set) of each
process are measured; the worst ones close the report.

Run ``python benchmarks/failure_paths.py [--only SUBSTRING] [--jobs 2]``;
about 4 minutes on two cores. Cases that need root to mount a small
read-only or full file system are skipped elsewhere.
"""

from __future__ import annotations

import argparse
import copy
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))
from test_bad_input import BASE  # noqa: E402  (the small valid two-robot scenario)

PYTHON = sys.executable
TIMEOUT = 90.0


@dataclass
class Outcome:
    """What one process did."""

    code: int | None
    stdout: str
    stderr: str
    seconds: float
    peak_mib: float


@dataclass
class Case:
    """A bad input or a fault, and what a clean ending looks like."""

    name: str
    setup: Callable[[Path], list[list[str]]]  # returns the commands, run in order
    codes: tuple[int, ...]
    fragments: tuple[str, ...] = ()
    check: Callable[[Path, list[Outcome]], str | None] | None = None
    signal_after: float | None = None  # send SIGINT/SIGTERM this long after the last start
    signal_kind: int = signal.SIGTERM
    signal_on_staging: bool = False  # count signal_after from when the staging folder appears
    # count signal_after from when nhpbc is imported: a signal during the interpreter's
    # start-up meets Python's default handlers, before nhpbc can install its own
    signal_on_ready: bool = False
    needs_mount: bool = False
    env: dict[str, str] = field(default_factory=dict)
    umask: int | None = None


def run(
    command: list[str],
    cwd: Path,
    env: dict[str, str],
    signal_after: float | None = None,
    signal_kind: int = signal.SIGTERM,
    umask: int | None = None,
    on_staging: bool = False,
    on_ready: bool = False,
) -> Outcome:
    """One nhpbc process, timed, its peak memory sampled from /proc."""
    start = time.perf_counter()
    prefix = ["-m", "nhpbc.cli"]
    if on_ready:
        prefix = ["-c", _READY]
    process = subprocess.Popen(
        [PYTHON, *prefix, *command],
        cwd=cwd,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, **env},
        preexec_fn=(lambda: os.umask(umask)) if umask is not None else None,
    )
    ready = ""
    if signal_after is not None:
        if on_ready:
            assert process.stdout is not None
            ready = process.stdout.readline()
        if on_staging:
            deadline = time.monotonic() + TIMEOUT
            while time.monotonic() < deadline and process.poll() is None:
                if any(p.name.startswith(".d.tmp-") for p in cwd.iterdir()):
                    break
                time.sleep(0.005)
        time.sleep(signal_after)
        process.send_signal(signal_kind)
    try:
        out, err = process.communicate(timeout=TIMEOUT)
    except subprocess.TimeoutExpired:
        process.kill()
        out, err = process.communicate()
        return Outcome(None, out, err, time.perf_counter() - start, 0.0)
    out = out if ready == "ready\n" or not ready else ready + out
    seconds = time.perf_counter() - start
    # communicate() reaped the child: its rusage is in RUSAGE_CHILDREN only as a
    # maximum over all children, so each process is measured by /proc instead.
    peak = _peaks.pop(process.pid, None)
    return Outcome(process.returncode, out, err, seconds, peak or 0.0)


_peaks: dict[int, float] = {}

#: nhpbc's command line, saying "ready" once imported.
_READY = "import sys, nhpbc.cli as c; print('ready', flush=True); sys.exit(c.main(sys.argv[1:]))"


def _write(path: Path, data: Any) -> Path:
    if isinstance(data, bytes):
        path.write_bytes(data)
    else:
        path.write_text(data if isinstance(data, str) else yaml.safe_dump(data), encoding="utf-8")
    return path


def scenario(tmp: Path, mutate: Callable[[dict], Any] | None = None, name="s.yaml") -> Path:
    data = copy.deepcopy(BASE)
    if mutate is not None:
        mutate(data)
    return _write(tmp / name, data)


def _run(path: Path, out: str = "out", *extra: str) -> list[str]:
    return ["run", str(path), "-o", out, "--quiet", "--no-figures", "--no-scene", *extra]


def _c(d: dict, i: int = 0) -> dict:
    return d["agents"][i]["controller"]


def _m(d: dict, i: int = 0) -> dict:
    return d["agents"][i]["model"]


def _i(d: dict, i: int = 0) -> dict:
    return d["agents"][i]["initial"]


def bad_value(name: str, mutate: Callable[[dict], Any], field_text: str, code: int = 2) -> Case:
    """A scenario with one bad value: exit 2 and a message naming its field."""
    return Case(
        name,
        lambda tmp: [_run(scenario(tmp, mutate)), ["validate", str(tmp / "s.yaml")]],
        (code,),
        (field_text,),
        check=_nothing_written,
    )


def _nothing_written(tmp: Path, outcomes: list[Outcome]) -> str | None:
    left = sorted(p.name for p in tmp.iterdir() if p.name not in ("s.yaml", "robot", "secret"))
    if outcomes[0].code == 2 and left:
        return f"left behind: {left}"
    return None


def _kept(*names: str) -> Callable[[Path, list[Outcome]], str | None]:
    def check(tmp: Path, outcomes: list[Outcome]) -> str | None:
        for name in names:
            if not (tmp / name).exists():
                return f"{name} was deleted"
        staging = [p.name for p in tmp.rglob(".*tmp-*")]
        return f"staging left: {staging}" if staging else None

    return check


def _no_staging(tmp: Path, outcomes: list[Outcome]) -> str | None:
    staging = [str(p.relative_to(tmp)) for p in tmp.rglob(".*.tmp-*")]
    staging += [str(p.relative_to(tmp)) for p in tmp.rglob(".*.old-*")]
    return f"staging left: {staging}" if staging else None


# -- the cases -----------------------------------------------------------------


def _user_folder(tmp: Path, target: str) -> list[list[str]]:
    (tmp / "d" / "chapters").mkdir(parents=True)
    (tmp / "d" / "thesis.tex").write_text("x\n")
    (tmp / "d" / "chapters" / "one.tex").write_text("y\n")
    return [_run(scenario(tmp), target)]


def _user_file_in_run(tmp: Path) -> list[list[str]]:
    path = scenario(tmp)
    first = _run(path, "d")
    return [first, ["__touch__", "d/notes.txt"], first]


def _failed_over_old(tmp: Path) -> list[list[str]]:
    good = scenario(tmp)
    bad = scenario(tmp, lambda d: _m(d).update(mass=-1.0), "bad.yaml")
    return [_run(good, "d"), _run(bad, "d")]


def _diverged_over_old(tmp: Path) -> list[list[str]]:
    good = scenario(tmp)
    bad = scenario(tmp, lambda d: _i(d).update(nu=[5000.0, 0.0]), "bad.yaml")
    return [_run(good, "d"), _run(bad, "d")]


def _below_file(tmp: Path) -> list[list[str]]:
    (tmp / "f").write_text("a file\n")
    return [_run(scenario(tmp), "f/sub/run")]


def _onto_file(tmp: Path) -> list[list[str]]:
    (tmp / "f").write_text("a file\n")
    return [_run(scenario(tmp), "f")]


def _mount(tmp: Path, options: str) -> Path:
    point = tmp / "mnt"
    point.mkdir()
    subprocess.run(["mount", "-t", "tmpfs", "-o", options, "tmpfs", str(point)], check=True)
    return point


def _read_only(tmp: Path) -> list[list[str]]:
    point = _mount(tmp, "size=1m")
    (point / "old").mkdir()
    subprocess.run(["mount", "-o", "remount,ro", str(point)], check=True)
    return [_run(scenario(tmp), "mnt/run")]


def _full_disk(tmp: Path) -> list[list[str]]:
    _mount(tmp, "size=64k")
    return [_run(scenario(tmp, lambda d: d.update(log_rate=20000)), "mnt/run")]


def _full_disk_over_old(tmp: Path) -> list[list[str]]:
    point = _mount(tmp, "size=200k")
    path = scenario(tmp, lambda d: d.update(log_rate=5))
    big = scenario(tmp, lambda d: d.update(log_rate=20000), "big.yaml")
    del point
    return [_run(path, "mnt/run"), _run(big, "mnt/run")]


def _onto_mount_point(tmp: Path) -> list[list[str]]:
    _mount(tmp, "size=1m")
    return [_run(scenario(tmp), "mnt")]


def _unmount(tmp: Path) -> None:
    point = tmp / "mnt"
    if point.is_dir() and os.path.ismount(point):
        subprocess.run(["umount", "-l", str(point)], check=False)


def _check_code_message(expected: str) -> Callable[[Path, list[Outcome]], str | None]:
    def check(tmp: Path, outcomes: list[Outcome]) -> str | None:
        return None if expected in outcomes[-1].stderr else f"no '{expected}' in stderr"

    return check


def _both(*checks: Callable[[Path, list[Outcome]], str | None]) -> Callable[..., str | None]:
    def check(tmp: Path, outcomes: list[Outcome]) -> str | None:
        for one in checks:
            problem = one(tmp, outcomes)
            if problem:
                return problem
        return None

    return check


def _old_run_kept(tmp: Path, outcomes: list[Outcome]) -> str | None:
    summary = tmp / "d" / "summary.json"
    if not summary.is_file():
        return "the earlier run was lost"
    return None


def _old_run_kept_mnt(tmp: Path, outcomes: list[Outcome]) -> str | None:
    if outcomes[0].code not in (0, 1):
        return "the first run did not save"
    if not (tmp / "mnt" / "run" / "summary.json").is_file():
        return "the earlier run was lost"
    return None


def _billion_laughs() -> str:
    lines = ['a0: &a0 ["lol","lol","lol","lol","lol","lol","lol","lol","lol"]']
    for k in range(1, 10):
        refs = ",".join([f"*a{k - 1}"] * 9)
        lines.append(f"a{k}: &a{k} [{refs}]")
    return "\n".join(lines) + "\nname: bomb\nduration: 1\nagents: *a9\n"


def _text_case(name: str, text: Callable[[], str], fragment: str, code: int = 2) -> Case:
    def setup(tmp: Path) -> list[list[str]]:
        path = _write(tmp / "s.yaml", text())
        return [_run(path), ["validate", str(path)]]

    return Case(name, setup, (code,), (fragment,), check=_nothing_written)


def _urdf_case(name: str, edit: Callable[[str], str], fragment: str, code: int = 2) -> Case:
    """The arm3 scenario on an edited copy of urdf/arm3."""

    def setup(tmp: Path) -> list[list[str]]:
        folder = tmp / "robot"
        folder.mkdir(exist_ok=True)
        text = (ROOT / "urdf" / "arm3" / "arm3.urdf").read_text(encoding="utf-8")
        edited = edit(text).replace("{tmp}", str(tmp))
        (folder / "arm3.urdf").write_text(edited, encoding="utf-8")
        data = yaml.safe_load((ROOT / "scenarios" / "arm3_reach.yaml").read_text())
        data["duration"] = 0.5
        data["agents"][0]["model"]["urdf"] = "robot/arm3.urdf"
        path = _write(tmp / "s.yaml", data)
        return [["run", str(path), "-o", "out", "--quiet", "--no-figures"]]

    return Case(name, setup, (code,), (fragment,))


def _first_mass(value: str) -> Callable[[str], str]:
    def edit(text: str) -> str:
        start = text.index('<mass value="')
        end = text.index('"', start + 13)
        return text[:start] + f'<mass value="{value}"' + text[end + 1 :]

    return edit


def _first_inertia(values: str) -> Callable[[str], str]:
    def edit(text: str) -> str:
        start = text.index("<inertia ")
        end = text.index("/>", start)
        return text[:start] + f"<inertia {values}" + text[end:]

    return edit


def _all_masses_zero(text: str) -> str:
    import re

    text = re.sub(r'<mass value="[^"]*"', '<mass value="0"', text)
    return re.sub(
        r"<inertia [^/]*/>", '<inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>', text
    )


def _with_mesh(filename: str) -> Callable[[str], str]:
    def edit(text: str) -> str:
        start = text.index("<visual>")
        geometry = text.index("<geometry>", start)
        end = text.index("</geometry>", geometry)
        return text[: geometry + len("<geometry>")] + f'<mesh filename="{filename}"/>' + text[end:]

    return edit


def _mesh_setup(tmp: Path, where: str) -> None:
    """An .obj mesh with a private comment line, at ``where`` below tmp."""
    target = tmp / where
    target.parent.mkdir(parents=True, exist_ok=True)
    target.write_text(
        "# PRIVATE-NOTE do not share\nv 0 0 0\nv 0.1 0 0\nv 0 0.1 0\nf 1 2 3\n", encoding="utf-8"
    )


def _mesh_case(name: str, where: str, filename: str, code: int, env: dict | None = None) -> Case:
    base = _urdf_case(name, _with_mesh(filename), "", code)

    def setup(tmp: Path) -> list[list[str]]:
        _mesh_setup(tmp, where)
        commands = base.setup(tmp)
        if filename == "link.obj":
            (tmp / "robot" / "link.obj").symlink_to(tmp / where)
        return commands

    def check(tmp: Path, outcomes: list[Outcome]) -> str | None:
        scene = tmp / "out" / "scene.html"
        if scene.is_file():
            import base64
            import re

            page = scene.read_text()
            blobs = re.findall(r"[A-Za-z0-9+/=]{40,}", page)
            for blob in blobs:
                try:
                    if b"PRIVATE-NOTE" in base64.b64decode(blob):
                        return "the mesh file's private text is in scene.html"
                except ValueError:
                    continue
            if "PRIVATE-NOTE" in page:
                return "the mesh file's private text is in scene.html"
        elif code == 0:
            return "no scene.html"
        if code == 2 and "outside the folders" not in outcomes[0].stderr:
            return "the refusal does not name the mesh's folder"
        return None

    codes = (0, 1) if code == 0 else (code,)  # a run: unfinished after 0.5 s is fine
    return Case(name, setup, codes, (), check=check, env=env or {})


def _plot_case(name: str, damage: Callable[[Path], None]) -> Case:
    def setup(tmp: Path) -> list[list[str]]:
        return [_run(scenario(tmp), "d"), ["__damage__"], ["plot", "d"]]

    case = Case(name, setup, (2,), ("outdir",))
    case.damage = damage  # type: ignore[attr-defined]
    return case


def _garbage(name: str, content: bytes) -> Callable[[Path], None]:
    def damage(folder: Path) -> None:
        (folder / name).write_bytes(content)

    return damage


def _truncate(name: str) -> Callable[[Path], None]:
    def damage(folder: Path) -> None:
        data = (folder / name).read_bytes()
        (folder / name).write_bytes(data[: len(data) // 2])

    return damage


def _npz(**arrays: Any) -> Callable[[Path], None]:
    def damage(folder: Path) -> None:
        import numpy as np

        np.savez(folder / "trajectory.npz", **arrays)

    return damage


def _stiff(d: dict) -> None:
    _m(d).update(mass=1e-9, inertia=1e-9)


def cases() -> list[Case]:
    import numpy as np

    out: list[Case] = []
    # 1. the output folder
    out += [
        Case(
            "output: user folder",
            lambda t: _user_folder(t, "d"),
            (2,),
            ("not a folder written",),
            check=_kept("d/thesis.tex", "d/chapters/one.tex"),
        ),
        Case(
            "output: user folder as d/.",
            lambda t: _user_folder(t, "d/."),
            (2,),
            ("thesis.tex",),
            check=_kept("d/thesis.tex", "d/chapters/one.tex"),
        ),
        Case(
            "output: user folder as d/chapters/..",
            lambda t: _user_folder(t, "d/chapters/.."),
            (2,),
            ("thesis.tex",),
            check=_kept("d/thesis.tex"),
        ),
        Case(
            "output: user folder as d/",
            lambda t: _user_folder(t, "d/"),
            (2,),
            ("thesis.tex",),
            check=_kept("d/thesis.tex"),
        ),
        Case(
            "output: the current folder",
            lambda t: [_run(scenario(t), ".")],
            (2,),
            ("current folder",),
            check=_kept("s.yaml"),
        ),
        Case(
            "output: the parent folder",
            lambda t: [_run(scenario(t), "..")],
            (2,),
            ("--output",),
            check=_kept("s.yaml"),
        ),
        Case(
            "output: user file inside an earlier run",
            _user_file_in_run,
            (2,),
            ("notes.txt",),
            check=_kept("d/notes.txt", "d/summary.json"),
        ),
        Case(
            "output: bad input over an earlier run",
            _failed_over_old,
            (2,),
            ("mass",),
            check=_both(_old_run_kept, _no_staging),
        ),
        Case(
            "output: diverged run over an earlier run",
            _diverged_over_old,
            (1,),
            (),
            check=_both(_old_run_kept, _no_staging),
        ),
        Case("output: below a regular file", _below_file, (2,), ("is a file",), check=_kept("f")),
        Case("output: onto a regular file", _onto_file, (2,), ("not a folder",), check=_kept("f")),
        Case(
            "output: name of 300 characters",
            lambda t: [_run(scenario(t), "x" * 300)],
            (2,),
            ("bytes",),
        ),
        Case(
            "output: read-only file system", _read_only, (2,), ("not writable",), needs_mount=True
        ),
        Case(
            "output: full disk",
            _full_disk,
            (1,),
            ("No space left", "could not", "saved"),
            needs_mount=True,
            check=_no_staging,
        ),
        Case(
            "output: full disk over an earlier run",
            _full_disk_over_old,
            (1,),
            ("No space",),
            needs_mount=True,
            check=_both(_old_run_kept_mnt, _no_staging),
        ),
        Case(
            "output: onto a mount point",
            _onto_mount_point,
            (2,),
            ("mount point",),
            needs_mount=True,
        ),
        Case(
            "output: /dev/shm (a mount point)",
            lambda t: [_run(scenario(t), "/dev/shm")],
            (2,),
            ("mount point",),
        ),
        Case(
            "output: umask 022 gives 0755",
            lambda t: [_run(scenario(t), "d")],
            (0, 1),
            (),
            umask=0o022,
            check=lambda t, o: (
                None
                if (os.stat(t / "d").st_mode & 0o777) == 0o755
                else f"mode {oct(os.stat(t / 'd').st_mode & 0o777)}"
            ),
        ),
        Case(
            "output: umask 077 gives 0700",
            lambda t: [_run(scenario(t), "d")],
            (0, 1),
            (),
            umask=0o077,
            check=lambda t, o: (
                None
                if (os.stat(t / "d").st_mode & 0o777) == 0o700
                else f"mode {oct(os.stat(t / 'd').st_mode & 0o777)}"
            ),
        ),
        Case(
            "signal: SIGINT during a run",
            lambda t: [_run(scenario(t, lambda d: d.update(duration=30.0)), "d")],
            (130,),
            ("interrupted",),
            signal_after=3.0,
            signal_on_ready=True,
            signal_kind=signal.SIGINT,
            check=_no_staging,
        ),
        Case(
            "signal: SIGINT during start-up, before nhpbc is imported (a known limit)",
            lambda t: [_run(scenario(t), "d")],
            (130,),
            ("interrupted",),
            signal_after=0.5,
            signal_kind=signal.SIGINT,
            check=_no_staging,
        ),
        Case(
            "signal: SIGTERM during a run",
            lambda t: [_run(scenario(t, lambda d: d.update(duration=30.0)), "d")],
            (130,),
            ("terminated",),
            signal_after=3.0,
            signal_on_ready=True,
            check=_no_staging,
        ),
    ]
    for kind, word in ((signal.SIGINT, "interrupted"), (signal.SIGTERM, "terminated")):
        for delay in (0.0, 0.2, 0.5, 1.0, 2.0):  # loading modules, the scenario, simulating
            out.append(
                Case(
                    f"signal: {signal.Signals(kind).name} {delay} s after nhpbc is imported",
                    lambda t: [_run(scenario(t, lambda d: d.update(duration=30.0)), "d")],
                    (130,),
                    (word,),
                    signal_after=delay,
                    signal_on_ready=True,
                    signal_kind=kind,
                    check=_no_staging,
                )
            )
    for delay in (0.0, 0.05, 0.1, 0.2, 0.4, 0.8):
        out.append(
            Case(
                f"signal: SIGTERM {delay} s into the write phase (figures)",
                lambda t: [
                    _run(scenario(t), "d"),
                    ["run", str(scenario(t, lambda d: d.update(log_rate=2000))), "-o", "d"],
                ],
                (130,),
                (),
                signal_after=delay,
                signal_on_staging=True,
                check=_both(_no_staging, _old_run_kept),
            )
        )
    out.append(
        Case(
            "concurrent: two runs to one folder",
            lambda t: [["__parallel__", *_run(scenario(t), "d")]],
            (0, 1),
            (),
            check=_both(
                _no_staging, lambda t, o: None if (t / "d" / "summary.json").is_file() else "no run"
            ),
        )
    )
    # 2. bounded work
    out += [
        bad_value(
            "work: control_rate 1e308", lambda d: d.update(control_rate=1.0e308), "control_rate"
        ),
        bad_value(
            "work: control_rate 1e6 for 1e3 s (1e9 steps)",
            lambda d: d.update(control_rate=1.0e6, duration=1000.0),
            "control_rate",
        ),
        bad_value(
            "work: substeps 1000 at 1e5 Hz",
            lambda d: d.update(control_rate=1.0e5, duration=2.0, integrator={"substeps": 1000}),
            "integrator.substeps",
        ),
        bad_value("work: duration 1e9", lambda d: d.update(duration=1.0e9), "duration"),
        bad_value(
            "work: duration 1e6 (logs 2 agents)", lambda d: d.update(duration=1.0e6), "duration"
        ),
        bad_value("work: log_rate 1e9", lambda d: d.update(log_rate=1.0e9), "log_rate"),
        bad_value(
            "work: log_rate 1e6 for 500 s",
            lambda d: d.update(log_rate=1.0e6, duration=500.0),
            "log_rate",
        ),
        bad_value("work: duration 1e308", lambda d: d.update(duration=1.0e308), "duration"),
        bad_value(
            "work: goal at 1e300",
            lambda d: _c(d)["goal"].update(s=[1e300, 0.0]),
            "agents[0].controller.goal.s[0]",
        ),
        bad_value(
            "work: rtol 1e-15", lambda d: d.update(integrator={"rtol": 1e-15}), "integrator.rtol"
        ),
        bad_value(
            "work: atol 1e-300", lambda d: d.update(integrator={"atol": 1e-300}), "integrator.atol"
        ),
        bad_value(
            "work: wall_clock_limit 0",
            lambda d: d.update(integrator={"wall_clock_limit": 0}),
            "integrator.wall_clock_limit",
        ),
        bad_value(
            "work: point mass dim 1e8",
            lambda d: d["agents"].append(
                {
                    "name": "pm",
                    "model": {"type": "point_mass", "dim": 100000000},
                    "initial": {"q": [0.0]},
                    "controller": {"type": "passive", "K_v": 1.0},
                }
            ),
            "agents[2].model.dim",
        ),
        Case(
            "work: start velocity beyond max_velocity",
            lambda t: [_run(scenario(t, lambda d: _i(d).update(nu=[2000.0, 0.0])))],
            (1,),
            (),
            check=lambda t, o: _status(t / "out", "diverged", "max_velocity"),
        ),
        Case(
            "work: start position beyond max_position",
            lambda t: [_run(scenario(t, lambda d: _i(d).update(q=[2.0e6, 0.0, 0.0])))],
            (1,),
            (),
            check=lambda t, o: _status(t / "out", "diverged", "max_position"),
        ),
        Case(
            "work: start velocity beyond max_velocity, sampled",
            lambda t: [
                _run(
                    scenario(
                        t, lambda d: (_i(d).update(nu=[2000.0, 0.0]), d.update(control_rate=100))
                    )
                )
            ],
            (1,),
            (),
            check=lambda t, o: _status(t / "out", "diverged", "max_velocity"),
        ),
        Case(
            "work: goal at 1e8 (sampled, blows up at once)",
            lambda t: [
                _run(
                    scenario(
                        t,
                        lambda d: (_c(d)["goal"].update(s=[1e8, 0.0]), d.update(control_rate=100)),
                    )
                )
            ],
            (1,),
            (),
            check=lambda t, o: _status(t / "out", "diverged", ""),
        ),
        Case(
            "work: tightest tolerances rtol 1e-13 atol 1e-20",
            lambda t: [
                _run(
                    scenario(t, lambda d: d.update(integrator={"rtol": 1e-13, "atol": 1e-20})),
                    "out",
                    "--wall-clock-limit",
                    "60",
                )
            ],
            (0, 1),
            (),
        ),
        Case(
            "work: stiff mass 1e-9 on DOP853, wall-clock limit 8 s",
            lambda t: [_run(scenario(t, _stiff), "out", "--wall-clock-limit", "8")],
            (1,),
            ("wall_clock_limit",),
            check=_nothing_written,
        ),
        Case(
            "work: stiff mass 1e-9, limit in the YAML",
            lambda t: [
                _run(
                    scenario(
                        t, lambda d: (_stiff(d), d.update(integrator={"wall_clock_limit": 5.0}))
                    )
                )
            ],
            (1,),
            ("unfinished",),
        ),
        Case(
            "work: stiff mass 1e-9, no limit: warned after 10 s, SIGINT at 16 s",
            lambda t: [_run(scenario(t, _stiff))],
            (130,),
            ("slow run",),
            signal_after=16.0,
            signal_on_ready=True,
            signal_kind=signal.SIGINT,
        ),
        _text_case(
            "yaml: billion laughs (513 bytes, 9^10 nodes expanded)", _billion_laughs, "YAML alias"
        ),
        _text_case(
            "yaml: recursive alias",
            lambda: "name: x\nduration: 1\nagents: &a [*a]\n",
            "refers to its own anchor",
        ),
        _text_case(
            "yaml: 20000 aliases",
            lambda: "a: &a 1\nb: [" + ",".join(["*a"] * 20000) + "]\n",
            "alias",
        ),
        _text_case(
            "yaml: nested 5000 deep", lambda: "name: " + "[" * 5000 + "]" * 5000 + "\n", "nesting"
        ),
        _text_case(
            "yaml: 50 MB file", lambda: "# " + "x" * (50 * 2**20) + "\nname: x\n", "larger than"
        ),
        _text_case(
            "yaml: !!python/object tag",
            lambda: "name: !!python/object/apply:os.system ['echo pwned']\n",
            "malformed YAML",
        ),
        _text_case("yaml: not UTF-8", lambda: b"name: caf\xe9\n", "cannot read"),
        _text_case("yaml: empty file", lambda: "", "YAML mapping"),
    ]
    # 3. strict types and names
    out += [
        bad_value("type: duration true", lambda d: d.update(duration=True), "duration"),
        bad_value(
            "type: duration '0.5' (a string)", lambda d: d.update(duration="0.5"), "duration"
        ),
        bad_value("type: mass false", lambda d: _m(d).update(mass=False), "agents[0].model.mass"),
        bad_value("type: Q_s true", lambda d: _c(d).update(Q_s=True), "agents[0].controller.Q_s"),
        bad_value(
            "type: initial q with a boolean",
            lambda d: _i(d).update(q=[True, 1.0, 0.0]),
            "agents[0].initial.q[0]",
        ),
        bad_value(
            "type: substeps 2.0",
            lambda d: d.update(integrator={"substeps": 2.0}),
            "integrator.substeps",
        ),
        bad_value(
            "type: substeps true",
            lambda d: d.update(integrator={"substeps": True}),
            "integrator.substeps",
        ),
        bad_value("type: integer of 400 digits", lambda d: d.update(duration=10**400), "duration"),
        bad_value("type: mass 1e12", lambda d: _m(d).update(mass=1e12), "agents[0].model.mass"),
        bad_value(
            "type: K_v a mapping",
            lambda d: _c(d, 1).update(reduced_damping={"a": 1}),
            "agents[1].controller.reduced_damping",
        ),
        bad_value("type: agents a string", lambda d: d.update(agents="robot"), "agents"),
        bad_value(
            "type: extra key in initial", lambda d: _i(d).update(p=[0.0]), "agents[0].initial.p"
        ),
        bad_value("name: NUL byte", lambda d: d.update(name="run\x00x"), "name"),
        bad_value("name: 300 characters", lambda d: d.update(name="r" * 300), "name"),
        bad_value("name: '..'", lambda d: d.update(name=".."), "name"),
        bad_value("name: a path", lambda d: d.update(name="../../etc"), "name"),
        bad_value("agent name: '..'", lambda d: d["agents"][0].update(name=".."), "agents[0].name"),
        bad_value(
            "agent name: NUL byte", lambda d: d["agents"][0].update(name="a\x00"), "agents[0].name"
        ),
        bad_value(
            "agent name: 300 characters",
            lambda d: d["agents"][0].update(name="a" * 300),
            "agents[0].name",
        ),
        bad_value(
            "agent name: starts with '-'",
            lambda d: d["agents"][0].update(name="-rf"),
            "agents[0].name",
        ),
        bad_value(
            "agent name: unicode",
            lambda d: d["agents"][0].update(name="robot\u202e"),
            "agents[0].name",
        ),
        bad_value(
            "agent name: a number", lambda d: d["agents"][0].update(name=7), "agents[0].name"
        ),
        bad_value("formula: not finite", _inf_formula, "agents[0].model.constraints.A_s[0][0]"),
        bad_value(
            "formula: injection",
            lambda d: _formula(d, "__import__('os').system('x')"),
            "agents[0].model.constraints.A_s[0][0]",
        ),
        bad_value(
            "formula: 1/0 at theta = 0",
            lambda d: _formula(d, "1/(theta-theta)"),
            "agents[0].model.constraints.A_s[0][0]",
        ),
    ]
    # 4. URDF physics
    inertia = 'ixx="{}" ixy="0" ixz="0" iyy="{}" iyz="0" izz="{}"'
    out += [
        _urdf_case("urdf: negative mass", _first_mass("-1"), "mass -1"),
        _urdf_case("urdf: NaN mass", _first_mass("nan"), "not finite"),
        _urdf_case("urdf: mass not a number", _first_mass("heavy"), "not a number"),
        _urdf_case(
            "urdf: negative inertia",
            _first_inertia(inertia.format(-1, 1, 1)),
            "positive semidefinite",
        ),
        _urdf_case(
            "urdf: triangle inequality",
            _first_inertia(inertia.format(1, 1, 5)),
            "triangle inequality",
        ),
        _urdf_case(
            "urdf: off-diagonal too large",
            _first_inertia('ixx="1" ixy="3" ixz="0" iyy="1" iyz="0" izz="1"'),
            "positive semidefinite",
        ),
        _urdf_case("urdf: all masses zero", _all_masses_zero, "no mass"),
        _urdf_case(
            "urdf: XXE entity",
            lambda text: text.replace(
                "<robot", '<!DOCTYPE r [<!ENTITY x SYSTEM "file:///etc/passwd">]><robot', 1
            ).replace('name="arm3"', 'name="&x;"', 1),
            "URDF",
        ),
        _mesh_case("mesh: ../secret/x.obj", "secret/x.obj", "../secret/x.obj", 2),
        _mesh_case("mesh: absolute path", "home/me/notes.obj", "{tmp}/home/me/notes.obj", 2),
        _mesh_case(
            "mesh: file:// absolute", "home/me/notes.obj", "file://{tmp}/home/me/notes.obj", 2
        ),
        _mesh_case("mesh: symbolic link out of the folder", "secret/x.obj", "link.obj", 2),
        _mesh_case(
            "mesh: package:// escaping",
            "secret/x.obj",
            "package://../../../../../../../..{tmp}/secret/x.obj",
            2,
        ),
        _mesh_case(
            "mesh: inside the robot folder, re-encoded", "robot/meshes/x.obj", "meshes/x.obj", 0
        ),
        _mesh_case(
            "mesh: allowed by NHPBC_MESH_PATH, re-encoded",
            "shared/x.obj",
            "{tmp}/shared/x.obj",
            0,
            env={"NHPBC_MESH_PATH": "{tmp}/shared"},
        ),
    ]
    # 5. nhpbc plot on damaged runs, and smaller points
    out += [
        _plot_case("plot: summary.json garbage", _garbage("summary.json", b"\x00\xff{{{")),
        _plot_case("plot: summary.json a list", _garbage("summary.json", b"[1, 2]")),
        _plot_case("plot: summary.json truncated", _truncate("summary.json")),
        _plot_case("plot: summary.json deep", _garbage("summary.json", b"[" * 100000)),
        _plot_case("plot: trajectory.npz garbage", _garbage("trajectory.npz", b"PK\x03\x04xx")),
        _plot_case("plot: trajectory.npz truncated", _truncate("trajectory.npz")),
        _plot_case("plot: trajectory.npz without t", _npz(x=np.zeros(3))),
        _plot_case(
            "plot: trajectory.npz pickled objects",
            _npz(t=np.zeros(2), **{"a/q": np.array([{}, {}], dtype=object)}),
        ),
        _plot_case(
            "plot: trajectory.npz rows mismatch",
            _npz(t=np.zeros(3), **{"proposed/q": np.zeros((2, 3))}),
        ),
        *[
            Case(
                f"options: {' '.join(extra)}",
                lambda t, extra=extra: [
                    ["run", str(scenario(t)), "-o", "out", "--quiet", "--no-figures", *extra]
                ],
                (2,),
                (extra[0],),
                check=_nothing_written,
            )
            for extra in (
                ("--fps", "1e9"),
                ("--fps", "nan"),
                ("--fps", "0"),
                ("--wall-clock-limit", "nan"),
                ("--wall-clock-limit", "0"),
            )
        ],
        Case(
            "options: view --port 70000",
            lambda t: [["view", str(scenario(t)), "-o", "out", "--port", "70000"]],
            (2,),
            ("--port",),
            check=_nothing_written,
        ),
        Case("plot: no such folder", lambda t: [["plot", "nowhere"]], (2,), ("not found",)),
        Case(
            "view: port in use, checked before the run",
            _port_taken,
            (2,),
            ("--port",),
            check=lambda t, o: "output written" if (t / "out").exists() else None,
        ),
        Case(
            "view: Ctrl-C keeps the run's exit code",
            _view_setup,
            (0,),
            ("viewer stopped",),
            signal_after=None,
        ),
        Case("validate: a directory", lambda t: [["validate", str(t)]], (2,), ("not found",)),
        Case(
            "run: scenario is /dev/zero",
            lambda t: [["run", "/dev/zero", "-o", "o"]],
            (2,),
            ("scenario",),
        ),
    ]
    return out


def _formula(d: dict, text: str) -> None:
    d["agents"][0]["model"] = {
        "type": "urdf_wheeled",
        "urdf": str(ROOT / "urdf" / "diff_drive" / "diff_drive.urdf"),
        "constraints": {"A_s": [[text], ["-cos(theta)"]]},
    }


def _inf_formula(d: dict) -> None:
    _formula(d, "exp(theta)*1e300*1e300")


def _status(folder: Path, status: str, reason: str) -> str | None:
    try:
        summary = json.loads((folder / "summary.json").read_text())
    except (OSError, ValueError):
        return "no summary.json"
    statuses = {entry["status"] for entry in summary["agents"].values()}
    if statuses != {status}:
        return f"statuses {statuses}"
    if reason not in (summary.get("failure") or ""):
        return f"failure {summary.get('failure')!r}"
    return None


def _port_taken(tmp: Path) -> list[list[str]]:
    return [["__bind__", "view", str(scenario(tmp)), "-o", "out", "--quiet"]]


def _view_setup(tmp: Path) -> list[list[str]]:
    path = ROOT / "scenarios" / "knife_edge.yaml"
    return [["__view_sigint__", "view", str(path), "-o", "out", "--quiet"]]


def execute(case: Case, base: Path) -> tuple[str, list[Outcome], str | None]:
    tmp = Path(tempfile.mkdtemp(prefix="case-", dir=base))
    env = {k: v.replace("{tmp}", str(tmp)) for k, v in case.env.items()}
    outcomes: list[Outcome] = []
    try:
        commands = case.setup(tmp)
        for index, command in enumerate(commands):
            command = [c.replace("{tmp}", str(tmp)) for c in command]
            if command[0] == "__touch__":
                (tmp / command[1]).write_text("a user's note\n")
                continue
            if command[0] == "__damage__":
                case.damage(tmp / "d")  # type: ignore[attr-defined]
                continue
            if command[0] == "__parallel__":
                args = command[1:]
                with ThreadPoolExecutor(2) as pool:
                    both = list(pool.map(lambda _: run(args, tmp, env), range(2)))  # noqa: B023
                outcomes += both
                continue
            if command[0] == "__bind__":
                import socket

                with socket.socket() as sock:
                    sock.bind(("127.0.0.1", 0))
                    sock.listen()
                    port = sock.getsockname()[1]
                    outcomes.append(run([*command[1:], "--port", str(port)], tmp, env))
                continue
            if command[0] == "__view_sigint__":
                outcomes.append(_view_interrupt(command[1:], tmp, env))
                continue
            last = index == len(commands) - 1
            outcomes.append(
                run(
                    command,
                    tmp,
                    env,
                    case.signal_after if last else None,
                    case.signal_kind,
                    case.umask,
                    case.signal_on_staging,
                    case.signal_on_ready,
                )
            )
        problem = None
        final = outcomes[-1]
        allowed = case.codes
        for outcome in outcomes if case.name.startswith("concurrent") else [final]:
            if outcome.code not in allowed:
                problem = f"exit {outcome.code}, expected {allowed}"
        if "Traceback" in "".join(o.stderr for o in outcomes):
            problem = "traceback"
        for fragment in case.fragments:
            if fragment not in final.stderr and fragment not in final.stdout:
                problem = problem or f"'{fragment}' not in the message"
        if problem is None and case.check is not None:
            problem = case.check(tmp, outcomes)
        return case.name, outcomes, problem
    except subprocess.CalledProcessError as error:
        return case.name, outcomes, f"setup failed: {error}"
    finally:
        _unmount(tmp)
        shutil.rmtree(tmp, ignore_errors=True)


def _view_interrupt(command: list[str], tmp: Path, env: dict[str, str]) -> Outcome:
    start = time.perf_counter()
    process = subprocess.Popen(
        [PYTHON, "-m", "nhpbc.cli", *command],
        cwd=tmp,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, **env},
    )
    assert process.stdout is not None
    deadline = time.monotonic() + TIMEOUT
    line = ""
    while time.monotonic() < deadline:
        line = process.stdout.readline()
        if "meshcat viewer at" in line or not line:
            break
    process.send_signal(signal.SIGINT)
    try:
        out, err = process.communicate(timeout=30)
    except subprocess.TimeoutExpired:
        process.kill()
        out, err = process.communicate()
    return Outcome(process.returncode, line + out, err, time.perf_counter() - start, 0.0)


def _can_mount() -> bool:
    if os.geteuid() != 0:
        return False
    with tempfile.TemporaryDirectory() as folder:
        done = subprocess.run(
            ["mount", "-t", "tmpfs", "-o", "size=64k", "tmpfs", folder], capture_output=True
        )
        if done.returncode != 0:
            return False
        subprocess.run(["umount", folder], check=False)
    return True


def _watch_memory(stop: list[bool]) -> None:
    """Sample the peak RSS of every nhpbc process this script started (via /proc)."""
    me = os.getpid()
    while not stop:
        for entry in Path("/proc").iterdir():
            if not entry.name.isdigit():
                continue
            try:
                status = (entry / "status").read_text()
                if f"PPid:\t{me}\n" not in status:
                    continue
                for line in status.splitlines():
                    if line.startswith("VmHWM:"):
                        kib = int(line.split()[1])
                        pid = int(entry.name)
                        _peaks[pid] = max(_peaks.get(pid, 0.0), kib / 1024)
            except (OSError, ValueError):
                continue
        time.sleep(0.05)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--only", default="", help="run the cases whose name contains this")
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--json", type=Path, help="also write the results here")
    args = parser.parse_args()
    import threading

    mount = _can_mount()
    selected = [c for c in cases() if args.only in c.name]
    stop: list[bool] = []
    watcher = threading.Thread(target=_watch_memory, args=(stop,), daemon=True)
    watcher.start()
    rows = []
    with tempfile.TemporaryDirectory(prefix="nhpbc-failure-paths-") as base:
        runnable = [c for c in selected if mount or not c.needs_mount]
        skipped = [c for c in selected if c not in runnable]
        with ThreadPoolExecutor(args.jobs) as pool:
            for name, outcomes, problem in pool.map(lambda c: execute(c, Path(base)), runnable):
                worst = max(outcomes, key=lambda o: o.seconds) if outcomes else None
                rows.append(
                    {
                        "case": name,
                        "codes": [o.code for o in outcomes],
                        "clean": problem is None,
                        "problem": problem,
                        "seconds": round(worst.seconds, 2) if worst else None,
                        "peak_mib": round(max((o.peak_mib for o in outcomes), default=0.0), 1),
                        "message": (outcomes[-1].stderr.strip().splitlines() or [""])[-1][:160]
                        if outcomes
                        else "",
                    }
                )
                mark = "ok " if problem is None else "BAD"
                print(
                    f"{mark} {name:<62} exit {rows[-1]['codes']} {rows[-1]['seconds']} s "
                    f"{rows[-1]['peak_mib']} MiB {problem or ''}",
                    flush=True,
                )
    stop.append(True)
    clean = sum(r["clean"] for r in rows)
    print(f"\n{clean} of {len(rows)} cases end cleanly; {len(skipped)} skipped (no mount)")
    slowest = max(rows, key=lambda r: r["seconds"] or 0)
    biggest = max(rows, key=lambda r: r["peak_mib"])
    print(f"slowest: {slowest['case']}: {slowest['seconds']} s")
    print(f"largest: {biggest['case']}: {biggest['peak_mib']} MiB")
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1))
    return 0 if clean == len(rows) else 1


if __name__ == "__main__":
    sys.exit(main())
