"""Run a sweep: the runs of a design, in parallel, into a table (``nhpbc sweep``).

:func:`sweep` reads the sweep file (:mod:`nhpbc.sweeps.spec`), checks
everything that can be checked before a run starts (the file, the engine,
the output folder), skips the runs that an earlier call into the same
folder finished (same id: the hash of the resolved scenario; ``timeout``
and ``error`` rows run again), runs the rest on the local engine
(:mod:`nhpbc.sweeps.local`) or on Ray (:mod:`nhpbc.sweeps.ray_`), and
writes rows as they come. A run that raises, diverges or hangs is a row;
Ctrl-C stops the workers, saves the finished rows and is raised again.
"""

from __future__ import annotations

import json
import math
import os
import sys
import time
from collections import Counter
from collections.abc import Generator
from pathlib import Path
from typing import Any, NamedTuple

from ..exceptions import ConfigurationError
from ..io import limits
from .folder import SweepFolder
from .paths import get_value
from .spec import Sweep, Task, load_sweep
from .task import FINAL_STATUSES, ROW_STATUSES, TaskOutcome, run_task

#: Seconds between two writes of the results tables during a sweep.
FLUSH_EVERY = 2.0
#: What ``--keep`` may keep besides summary.json.
KEEPABLE = ("trajectories",)


class SweepResult(NamedTuple):
    """A finished sweep: its table, its exit code and what it did."""

    table: Any  # pandas.DataFrame
    exit_code: int
    counts: dict[str, int]
    ran: int
    skipped: int
    output: Path | None
    figures: list[Path]


def sweep(
    source: str | Path | dict[str, Any],
    output: str | Path | None = None,
    *,
    engine: str = "local",
    workers: int | None = None,
    address: str | None = None,
    keep: tuple[str, ...] | list[str] = (),
    quiet: bool = True,
    figures: bool = True,
    figure_format: str = "png",
) -> Any:
    """Run a sweep and return its table (a pandas DataFrame, one row per run).

    Args:
        source: the sweep file, or a sweep mapping (relative paths then start
            at the current folder).
        output: the sweep folder (results.parquet, results.csv, runs/,
            figures/); None: nothing is written and nothing is resumed.
        engine: "local" (a process pool) or "ray".
        workers: worker processes (local; default: the CPU count) or CPUs of
            the local Ray instance.
        address: a Ray cluster to connect to (engine "ray" only).
        keep: ``("trajectories",)`` also writes ``runs/<id>/trajectory.npz``.
        quiet: no progress bar and no report.
        figures: draw the sweep's figures into ``output/figures``.
        figure_format: png, svg or pdf.

    Raises:
        ConfigurationError: a bad sweep file, option or output folder; nothing
            is written then.
    """
    return run_sweep(
        source,
        output,
        engine=engine,
        workers=workers,
        address=address,
        keep=keep,
        quiet=quiet,
        figures=figures,
        figure_format=figure_format,
    ).table


def run_sweep(
    source: str | Path | dict[str, Any],
    output: str | Path | None = None,
    *,
    engine: str = "local",
    workers: int | None = None,
    address: str | None = None,
    keep: tuple[str, ...] | list[str] = (),
    quiet: bool = True,
    figures: bool = True,
    figure_format: str = "png",
    runner: Any = run_task,
) -> SweepResult:
    """:func:`sweep`, returning also the exit code and counts (the command line's view).

    The exit code is 0 when every run of the design ran (its row is ``ok`` or
    ``failed``), else 1 (a row is ``invalid``, ``timeout`` or ``error``).
    ``runner`` replaces the function a worker runs (tests).
    """
    workers = _check_options(engine, workers, address, keep)
    if engine == "ray":
        from .ray_ import require_ray

        require_ray()
    spec = load_sweep(source)
    tasks = spec.tasks(keep_trajectories="trajectories" in keep)
    folder: SweepFolder | None = None
    earlier: list[dict[str, Any]] = []
    if output is not None:
        folder, earlier = SweepFolder.open(output, spec.describe())
    rows: dict[str, dict[str, Any]] = {row["run_id"]: row for row in earlier}
    order = [t.run_id for t in tasks]
    todo = [t for t in tasks if rows.get(t.run_id, {}).get("status") not in FINAL_STATUSES]
    skipped = len(tasks) - len(todo)
    bar = _bar(len(todo), spec.name, quiet)
    counts: Counter[str] = Counter()
    outcomes: Generator[tuple[Any, TaskOutcome], None, None]
    if engine == "ray":
        from .ray_ import ray_outcomes

        outcomes = ray_outcomes(todo, workers, address, runner)
    else:
        from .local import local_outcomes

        outcomes = local_outcomes(todo, workers or 1, runner)
    last_flush = time.monotonic()
    try:
        for task, outcome in outcomes:
            summary = _summary(outcome, task)
            rows[task.run_id] = _row(spec, task, outcome)
            counts[outcome.status] += 1
            if folder is not None:
                folder.add_run(task.run_id, summary, outcome.arrays)
                if time.monotonic() - last_flush > FLUSH_EVERY:
                    folder.write_table(_table(spec, rows, order))
                    last_flush = time.monotonic()
            if bar is not None:
                bar.update(1)
                bar.set_postfix_str(_counts_text(counts), refresh=False)
    except KeyboardInterrupt as interrupt:
        outcomes.close()  # stops every worker before the rows are saved
        if bar is not None:
            bar.close()
        if folder is not None:
            folder.write_table(_table(spec, rows, order))
            interrupt.saved = folder.shown  # type: ignore[attr-defined]
            interrupt.saved_what = "the finished rows were saved to {}"  # type: ignore[attr-defined]
        raise
    finally:
        outcomes.close()
        if bar is not None:
            bar.close()
    table = _table(spec, rows, order)
    drawn: list[Path] = []
    if folder is not None:
        folder.write_table(table)
        if figures:
            drawn = write_sweep_figures(folder, table, spec.describe(), figure_format)
    statuses = [rows[t.run_id]["status"] for t in tasks]
    code = 0 if all(s in ("ok", "failed") for s in statuses) else 1
    result = SweepResult(
        table,
        code,
        dict(Counter(statuses)),
        len(todo),
        skipped,
        None if folder is None else folder.path,
        drawn,
    )
    if not quiet:
        _report(spec, result, folder)
    return result


def _check_options(
    engine: str, workers: int | None, address: str | None, keep: tuple[str, ...] | list[str]
) -> int | None:
    if engine not in ("local", "ray"):
        raise ConfigurationError("--engine", f"unknown engine '{engine}'", "use local or ray")
    if workers is not None and not 1 <= workers <= limits.MAX_WORKERS:
        raise ConfigurationError("--workers", f"must be in 1..{limits.MAX_WORKERS}, got {workers}")
    if address is not None and engine != "ray":
        raise ConfigurationError("--address", "applies to --engine ray only", "add --engine ray")
    for item in keep:
        if item not in KEEPABLE:
            raise ConfigurationError(
                "--keep", f"unknown item '{item}'", f"use {', '.join(KEEPABLE)}"
            )
    if workers is None and engine == "local":
        workers = os.cpu_count() or 1
    return workers


def _cell(value: Any) -> Any:
    """A table cell: numbers, strings, booleans and None as they are, the rest as JSON."""
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    return json.dumps(value, separators=(",", ":"))


def _summary(outcome: TaskOutcome, task: Task) -> dict[str, Any] | None:
    if outcome.summary is None:
        return None
    return {**outcome.summary, "sweep": {"parameters": task.parameters}}


def _row(spec: Sweep, task: Task, outcome: TaskOutcome) -> dict[str, Any]:
    row: dict[str, Any] = {"run_id": task.run_id}
    row.update({k: _cell(v) for k, v in task.parameters.items()})
    row["status"] = outcome.status
    row["exit_code"] = outcome.exit_code
    for metric in spec.metrics:
        if metric.column not in row:
            found = None if outcome.summary is None else get_value(outcome.summary, metric.steps)
            row[metric.column] = _cell(found)
    row["wall_time_s"] = float(outcome.wall_time_s)
    row["error"] = outcome.error
    return row


def _table(spec: Sweep, rows: dict[str, dict[str, Any]], order: list[str]) -> Any:
    """The rows as a DataFrame: the design's order, then rows of earlier designs (resumed)."""
    import pandas as pd

    ours = [rows[i] for i in order if i in rows]
    known = set(order)
    ours += [row for key, row in rows.items() if key not in known]
    frame = pd.DataFrame(ours, columns=spec.columns)
    for column in frame.columns:
        if frame[column].dtype != object:
            continue
        kinds = {type(v) for v in frame[column] if v is not None and not _is_nan(v)}
        if len(kinds - {int, float}) > 0 and len(kinds) > 1:
            # Mixed kinds (a number here, a list there): one column type for parquet.
            frame[column] = [None if v is None else str(v) for v in frame[column]]
    return frame


def _is_nan(value: Any) -> bool:
    return isinstance(value, float) and math.isnan(value)


def _counts_text(counts: Counter[str]) -> str:
    return " · ".join(f"{s} {counts[s]}" for s in ROW_STATUSES if counts[s])


def _bar(total: int, name: str, quiet: bool) -> Any:
    if quiet or not sys.stderr.isatty() or total == 0:
        return None
    from tqdm import tqdm

    return tqdm(total=total, unit="run", desc=name, file=sys.stderr, leave=False)


def _report(spec: Sweep, result: SweepResult, folder: SweepFolder | None) -> None:
    counts = ", ".join(f"{s} {result.counts[s]}" for s in ROW_STATUSES if s in result.counts)
    done = f" ({result.skipped} already done)" if result.skipped else ""
    print(f"{spec.name}: {result.ran + result.skipped} runs{done}: {counts}")
    if folder is not None:
        what = "results.parquet, results.csv, runs/"
        what += ", figures/" if result.figures else ""
        print(f"  results in {folder.shown}/ ({what})")


def write_sweep_figures(
    folder: SweepFolder, table: Any, meta: dict[str, Any], fmt: str
) -> list[Path]:
    """Draw the sweep's figures from its table into ``figures/`` of its folder."""
    import shutil
    import tempfile

    from .figures import draw_sweep_figures

    staging = Path(tempfile.mkdtemp(prefix="nhpbc-sweep-figures-"))
    try:
        drawn = draw_sweep_figures(table, meta, staging, fmt)
        written = []
        for path in drawn:
            folder.add_file(f"figures/{path.name}", path)
            written.append(folder.path / "figures" / path.name)
        return written
    finally:
        shutil.rmtree(staging, ignore_errors=True)


def redraw_sweep_figures(path: Path, fmt: str = "png") -> tuple[Path, list[Path]]:
    """Redraw the figures of a sweep folder from its table (``nhpbc plot OUT``).

    Raises:
        ConfigurationError: the folder is not a sweep folder nhpbc wrote, its
            table is missing or damaged, or a figure's name is taken by a
            file that nhpbc did not write.
    """
    from ..io.output_dir import read_manifest
    from .folder import PARQUET, SWEEP_JSON, read_rows

    manifest = read_manifest(path)
    try:
        meta = json.loads((path / SWEEP_JSON).read_text(encoding="utf-8"))
    except (OSError, ValueError) as error:
        meta, problem = None, f"{type(error).__name__}: {error}"
    if manifest is None or not isinstance(meta, dict) or "parameters" not in meta:
        problem = "no manifest" if manifest is None else "sweep.json is damaged"
        raise ConfigurationError("outdir", f"{path} is not a sweep folder nhpbc wrote ({problem})")
    if not (path / PARQUET).is_file():
        raise ConfigurationError("outdir", f"{path} has no {PARQUET}", "run the sweep again")
    import pandas as pd

    rows = read_rows(path)
    table = pd.DataFrame(rows, columns=meta.get("columns") or None)
    owned = set(manifest["files"])
    folder = SweepFolder(path, str(path), owned)
    figures = path / "figures"
    if figures.is_dir():
        for entry in figures.iterdir():
            if entry.name.endswith(f".{fmt}") and f"figures/{entry.name}" not in owned:
                raise ConfigurationError(
                    "outdir",
                    f"{entry} exists and was not written by nhpbc",
                    "move it away; nhpbc never writes over files it did not write",
                )
    return figures, write_sweep_figures(folder, table, meta, fmt)
