"""Reading a saved run back (``nhpbc plot``): summary.json and trajectory.npz.

Both files may have been damaged, truncated or edited since the run, so
they are read defensively: a size limit, no pickled objects, the shapes the
figures need; any problem becomes one :class:`~nhpbc.exceptions.ConfigurationError`
naming the file (exit code 2). Redrawn figures are staged and then moved
into ``figures/``, and an nhpbc run's manifest lists them, so that the next
``nhpbc run`` into the folder may replace them (:mod:`nhpbc.io.output_dir`).
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
import zipfile
import zlib
from pathlib import Path
from typing import Any

import numpy as np

from ..exceptions import ConfigurationError, NotFound
from .limits import MAX_LOG_BYTES, human_bytes
from .output_dir import SaveError, add_to_manifest, os_reason, read_manifest

#: Largest summary.json read [bytes].
MAX_SUMMARY_BYTES = 64 * 2**20
#: Largest total uncompressed size of trajectory.npz read [bytes].
MAX_TRAJECTORY_BYTES = 2 * MAX_LOG_BYTES

_FIX = "run the scenario again to rewrite it"


def _damaged(path: Path, problem: str) -> ConfigurationError:
    return ConfigurationError("outdir", f"{path} is damaged: {problem}", _FIX)


def read_summary(path: Path) -> dict[str, Any]:
    """The summary of a saved run, checked to be a mapping with mappings of figure data."""
    try:
        if path.stat().st_size > MAX_SUMMARY_BYTES:
            raise _damaged(path, f"larger than {human_bytes(MAX_SUMMARY_BYTES)}")
        summary = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError, RecursionError) as error:
        raise _damaged(path, f"{type(error).__name__}: {error}") from None
    if not isinstance(summary, dict):
        raise _damaged(path, "not a JSON object")
    meta = summary.get("figure_meta", {})
    if not isinstance(meta, dict) or not all(isinstance(v, dict) for v in meta.values()):
        raise _damaged(path, "figure_meta is not a mapping of agents")
    return summary


def read_trajectory(path: Path) -> dict[str, np.ndarray]:
    """The arrays of a saved run: numbers only, ``t`` and rows that match it."""
    try:
        with zipfile.ZipFile(path) as archive:
            size = sum(info.file_size for info in archive.infolist())
        if size > MAX_TRAJECTORY_BYTES:
            raise _damaged(path, f"it unpacks to {human_bytes(size)}")
        with np.load(path, allow_pickle=False) as data:
            arrays = {key: np.asarray(data[key]) for key in data.files}
    except ConfigurationError:
        raise
    except (OSError, ValueError, EOFError, KeyError, zipfile.BadZipFile, zlib.error) as error:
        raise _damaged(path, f"{type(error).__name__}: {error}") from None
    t = arrays.get("t")
    if t is None or t.ndim != 1 or t.size == 0 or not np.issubdtype(t.dtype, np.number):
        raise _damaged(path, "no time axis 't' (a non-empty list of numbers)")
    for key, value in arrays.items():
        if not np.issubdtype(value.dtype, np.number) and value.dtype != np.bool_:
            raise _damaged(path, f"'{key}' is not numeric ({value.dtype})")
        agent_series = "/" in key and not key.startswith(("avoidance/", "team/", "edges/"))
        if agent_series and (value.ndim == 0 or value.shape[0] != t.size):
            raise _damaged(path, f"'{key}' has {value.shape} rows, 't' has {t.size}")
    return arrays


def read_saved_run(folder: Path) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """summary.json and trajectory.npz of a folder written by ``nhpbc run``."""
    summary_path, trajectory_path = folder / "summary.json", folder / "trajectory.npz"
    for path in (summary_path, trajectory_path):
        if not path.is_file():
            raise NotFound("outdir", "file", str(path))
    return read_summary(summary_path), read_trajectory(trajectory_path)


def write_figures(
    folder: Path, arrays: dict[str, np.ndarray], summary: dict[str, Any], fmt: str
) -> tuple[Path, list[Path]]:
    """Redraw the figures of a saved run into ``folder/figures``; return it and the files.

    The figures are drawn into a staging folder first, so a failure leaves
    the old ones; in an nhpbc run (one with a manifest) a figure is never
    written over a file that nhpbc did not write.
    """
    from ..viz.figures import draw_figures

    figures = folder / "figures"
    manifest = read_manifest(folder)
    try:
        staging = Path(tempfile.mkdtemp(prefix=".figures.tmp-", dir=folder))
    except OSError as error:
        raise SaveError(folder, os_reason(error), what="cannot write figures into") from error
    try:
        try:
            drawn = draw_figures(arrays, summary.get("figure_meta", {}), staging, fmt=fmt)
        except (KeyError, IndexError, ValueError, TypeError) as error:
            raise ConfigurationError(
                "outdir",
                f"cannot draw the figures of {folder}: {type(error).__name__}: {error} (the saved "
                "run is damaged or from another version)",
                _FIX,
            ) from None
        owned = set(manifest["files"]) if manifest is not None else None
        for path in drawn:
            target = figures / path.name
            if owned is not None and target.exists() and f"figures/{path.name}" not in owned:
                raise ConfigurationError(
                    "outdir",
                    f"{target} exists and was not written by nhpbc",
                    "move it away; nhpbc never writes over files it did not write",
                )
        figures.mkdir(exist_ok=True)
        written = []
        for path in drawn:
            os.replace(path, figures / path.name)
            written.append(figures / path.name)
        add_to_manifest(folder, [f"figures/{p.name}" for p in written])
    except OSError as error:
        raise SaveError(
            figures, os_reason(error), "the figures there are as before", "cannot write figures to"
        ) from error
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    return figures, written
