"""Writing a run to disk: summary.json, trajectory.npz, figures, scene.html.

Everything is written into a temporary folder beside the destination and
moved into place at the end, so an error or Ctrl-C never leaves a
half-written result that looks complete, and an older result in the same
place survives a failed run. Only a folder nhpbc wrote itself is replaced
(:mod:`nhpbc.io.output_dir`).
"""

from __future__ import annotations

import json
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from ..simulation.result import SimulationResult
from .output_dir import staged_output


def trajectory_arrays(result: SimulationResult) -> dict[str, np.ndarray]:
    """Arrays of trajectory.npz: ``t`` and ``<agent>/<quantity>``."""
    arrays: dict[str, np.ndarray] = {"t": result.t}
    for name, log in result.agents.items():
        arrays[f"{name}/q"] = log.q
        arrays[f"{name}/nu"] = log.nu
        arrays[f"{name}/p"] = log.p
        arrays[f"{name}/p_t"] = log.p_t
        arrays[f"{name}/tau"] = log.tau
        arrays[f"{name}/Hd"] = log.H_d
        arrays[f"{name}/Vd"] = log.V_d
        arrays[f"{name}/branch"] = log.branch
        arrays[f"{name}/constraint_residual"] = log.constraint_residual
        arrays[f"{name}/matching_residual"] = log.matching_residual
        if log.z is not None:
            arrays[f"{name}/z"] = log.z
        if log.saturated is not None:
            arrays[f"{name}/saturated"] = log.saturated
    if result.avoidance is not None:
        arrays["avoidance/min_distance"] = result.avoidance.min_distance
        arrays["avoidance/safety_margin"] = np.array(result.avoidance.safety_margin)
        for key, distances in result.avoidance.pair_distances.items():
            arrays[f"avoidance/pairs/{key}"] = distances
    if result.team is not None:
        arrays["team/lyapunov"] = result.team.lyapunov
        arrays["team/coupling"] = result.team.coupling
        for key, errors in result.team.edge_errors.items():
            arrays[f"edges/{key}"] = errors
    network = result.network
    if network is not None:
        # Per link: the z its receiver held, whether it used the edge, the age
        # of what it held, and the messages sent and lost so far.
        for k, link in enumerate(network.links):
            base = f"network/{link.edge}/{link.direction}"
            arrays[f"{base}/z_seen"] = network.seen[:, k]
            arrays[f"{base}/active"] = network.active[:, k]
            arrays[f"{base}/age"] = network.age[:, k]
            arrays[f"{base}/sent"] = network.sent[:, k]
            arrays[f"{base}/lost"] = network.lost[:, k]
        if network.energy is not None:
            arrays["network/channel_energy"] = network.energy
    return arrays


def staged_directory(destination: Path) -> Any:
    """Yield a temporary folder that replaces ``destination`` on success.

    The output folder contract of :func:`nhpbc.io.output_dir.staged_output`:
    on any exception (KeyboardInterrupt included) the temporary folder is
    removed and ``destination`` is left as it was; only an earlier run of
    nhpbc is ever replaced.
    """
    return staged_output(destination)


def json_safe(value: Any) -> Any:
    """Replace NaN and infinities by None, recursively (strict JSON has neither)."""
    if isinstance(value, float):
        return value if np.isfinite(value) else None
    if isinstance(value, dict):
        return {key: json_safe(item) for key, item in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(item) for item in value]
    return value


def save_arrays(path: Path, arrays: Mapping[str, np.ndarray]) -> None:
    """Write ``arrays`` as an uncompressed .npz file (``np.load`` reads it as before).

    Logged trajectories are float64 noise to a compressor: deflating them
    saved 4 % of the size of a 1000-robot run and took half of its save time
    (6.2 s against 3.2 s for 11,000 arrays, measured).
    """
    np.savez(path, **arrays)  # type: ignore[arg-type]


def write_run(
    destination: Path,
    result: SimulationResult,
    summary: dict[str, Any],
    draw_figures: Callable[[Path], list[Path]] | None = None,
    arrays: dict[str, np.ndarray] | None = None,
    files: Mapping[str, str] | None = None,
) -> Path:
    """Write summary.json, trajectory.npz and figures/ into ``destination``.

    ``arrays`` replaces the default content of trajectory.npz
    (:func:`trajectory_arrays`), e.g. to add derived series. ``files`` are
    further text files written beside them, by name (e.g. ``scene.html``),
    staged with the rest.
    """
    if arrays is None:
        arrays = trajectory_arrays(result)
    with staged_output(destination) as staging:
        with open(staging / "summary.json", "w", encoding="utf-8") as stream:
            json.dump(json_safe(summary), stream, indent=2, allow_nan=False)
            stream.write("\n")
        save_arrays(staging / "trajectory.npz", arrays)
        if draw_figures is not None:
            figures = staging / "figures"
            figures.mkdir()
            draw_figures(figures)
        for name, text in (files or {}).items():
            (staging / name).write_text(text, encoding="utf-8")
    return destination
