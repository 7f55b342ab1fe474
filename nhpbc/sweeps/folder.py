"""The folder of a sweep: results tables, one summary per run, figures, and its manifest.

A sweep folder follows the output folder contract of
:mod:`nhpbc.io.output_dir`: it is used only if it is new, empty, or a sweep
folder that nhpbc wrote (every entry listed in its manifest); anything else
is refused before a run starts. Unlike a single run it is not replaced but
grown: finished rows are written as they come (``results.parquet`` and
``results.csv`` rewritten every few seconds and at the end, each through a
temporary file that the manifest lists, then renamed), so an interrupted
sweep keeps its finished rows and the same command resumes it. Files are
only ever written by the process that owns the folder, with Ctrl-C held
while a file is written (:func:`~nhpbc.signals.deferred_signals`).

``sweep.json`` records the sweep's parameters and metrics; a folder of
another sweep (other parameters or metrics) or of a single run is refused.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import Any

from ..exceptions import ConfigurationError
from ..io.output_dir import SaveError, check_output, os_reason, read_manifest, write_manifest
from ..signals import deferred_signals

#: The one temporary file of a sweep folder (listed in its manifest, so a
#: leftover of a killed sweep does not make the folder foreign).
TMP = ".nhpbc-sweep.tmp"
#: The sweep's identity: parameters, metrics, columns.
SWEEP_JSON = "sweep.json"
#: The results table, one row per run.
PARQUET, CSV = "results.parquet", "results.csv"


class SweepFolder:
    """A sweep's output folder, opened for adding rows."""

    def __init__(self, path: Path, shown: str, files: set[str]) -> None:
        self.path = path
        self.shown = shown
        self.files = files

    @classmethod
    def open(cls, output: Path | str, meta: dict[str, Any]) -> tuple[SweepFolder, list[dict]]:
        """Check ``output`` for the sweep ``meta``; return it and the rows already there.

        Raises:
            ConfigurationError: the folder holds files nhpbc did not write, a
                single run, or another sweep.
        """
        path = check_output(output)
        shown = os.fspath(output)
        rows: list[dict[str, Any]] = []
        files: set[str] = set()
        manifest = read_manifest(path) if path.is_dir() else None
        if manifest is not None:
            files = set(manifest["files"])
            earlier = _read_json(path / SWEEP_JSON)
            if earlier is None:
                raise ConfigurationError(
                    "--output",
                    f"'{shown}' holds an nhpbc run, not a sweep",
                    "choose another --output for the sweep",
                )
            for key in ("parameters", "metrics"):
                if earlier.get(key) != meta[key]:
                    raise ConfigurationError(
                        "--output",
                        f"'{shown}' holds another sweep (its {key}: "
                        f"{', '.join(map(str, earlier.get(key) or [])) or 'none'})",
                        "choose another --output; a sweep resumes only into its own folder",
                    )
            rows = read_rows(path)
        folder = cls(path, shown, files)
        with folder._writing():
            path.mkdir(parents=True, exist_ok=True)
            folder._write_text(SWEEP_JSON, json.dumps(meta, indent=1) + "\n")
        return folder, rows

    def _writing(self) -> Any:
        return _Writing(self)

    def _replace(self, relative: str, write: Any) -> None:
        """Write a file through the temporary file, then rename it into place."""
        target = self.path / relative
        target.parent.mkdir(parents=True, exist_ok=True)
        temporary = self.path / TMP
        write(temporary)
        os.replace(temporary, target)
        self.files.add(relative)

    def _write_text(self, relative: str, text: str) -> None:
        self._replace(relative, lambda p: p.write_text(text, encoding="utf-8"))

    def add_run(self, run_id: str, summary: dict[str, Any] | None, arrays: Any) -> None:
        """Write ``runs/<id>/summary.json`` (and trajectory.npz when kept)."""
        if summary is None and arrays is None:
            return
        from ..io.results import save_arrays

        with self._writing():
            if summary is not None:
                text = json.dumps(summary, indent=1, allow_nan=False) + "\n"
                self._write_text(f"runs/{run_id}/summary.json", text)
            if arrays is not None:
                # np.savez adds .npz to a name without it: write the temporary with open().
                def write(p: Path) -> None:
                    with open(p, "wb") as stream:
                        save_arrays(stream, arrays)  # type: ignore[arg-type]

                self._replace(f"runs/{run_id}/trajectory.npz", write)

    def write_table(self, table: Any) -> None:
        """Write ``results.parquet`` and ``results.csv`` (a pandas DataFrame), and the manifest."""
        with self._writing():
            self._replace(PARQUET, lambda p: table.to_parquet(p, index=False))
            self._replace(CSV, lambda p: table.to_csv(p, index=False))

    def add_file(self, relative: str, source: Path) -> None:
        """Move a finished file (a figure) into the folder at ``relative``."""
        with self._writing():
            self._replace(relative, lambda p: p.write_bytes(source.read_bytes()))


class _Writing:
    """Hold signals while files are written; map OSError to SaveError; update the manifest."""

    def __init__(self, folder: SweepFolder) -> None:
        self.folder = folder
        self.held = deferred_signals()

    def __enter__(self) -> None:
        self.held.__enter__()

    def __exit__(self, kind: Any, error: Any, trace: Any) -> None:
        try:
            if error is None:
                write_manifest(self.folder.path, [TMP, *self.folder.files])
            elif isinstance(error, OSError):
                raise SaveError(
                    self.folder.path,
                    os_reason(error),
                    "the rows saved before are kept",
                    what="the sweep could not write to",
                ) from error
        finally:
            self.held.__exit__(None, None, None)


def _read_json(path: Path) -> dict[str, Any] | None:
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) else None


def read_rows(path: Path) -> list[dict[str, Any]]:
    """The rows of ``results.parquet`` in a sweep folder (empty if there is none yet)."""
    table = path / PARQUET
    if not table.is_file():
        return []
    import pandas as pd

    try:
        frame = pd.read_parquet(table)
    except Exception as error:  # pyarrow raises its own types for a damaged file
        raise ConfigurationError(
            "--output",
            f"{table} is damaged: {type(error).__name__}: {error}",
            "move the folder away and run the sweep again",
        ) from None
    rows = frame.to_dict(orient="records")
    for row in rows:
        for key, value in row.items():
            if isinstance(value, float) and math.isnan(value):
                row[key] = None
    return rows
