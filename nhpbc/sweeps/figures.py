"""Figures of a sweep, drawn from its table alone (``nhpbc plot OUT`` redraws them).

- Start poses swept (parameters ending in ``initial.q[0]`` and
  ``initial.q[1]``, optionally ``initial.q[2]``): a basin-of-attraction map
  per agent, the start positions coloured by the agent's final status, one
  panel per start heading (``basin_<agent>``).
- One parameter: each agent's final position error and settling time
  against it, coloured by status (``metrics``).
- Two or more: heat maps over the first two parameters of the success rate
  (the share of runs whose row is ``ok``), of the share of agents that
  converged, and of the mean settling time over agents and runs
  (``heatmaps``); further parameters are averaged over.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

#: Colour of each agent status and row status.
STATUS_COLOURS = {
    "converged": "#2ca02c",
    "stalled": "#ff7f0e",
    "unfinished": "#bcbd22",
    "diverged": "#d62728",
    "collided": "#9467bd",
    "deadlock": "#8c564b",
    "no_goal": "#7f7f7f",
    "ok": "#2ca02c",
    "failed": "#ff7f0e",
    "invalid": "#000000",
    "timeout": "#17becf",
    "error": "#e377c2",
}


def _pose_parameters(parameters: list[str]) -> tuple[str, str, str | None] | None:
    def ending(suffix: str) -> str | None:
        return next((p for p in parameters if p.endswith(f"initial.q{suffix}")), None)

    x, y = ending("[0]"), ending("[1]")
    if x is None or y is None:
        return None
    return x, y, ending("[2]")


def _agent_status(table: Any, agent: str) -> list[str]:
    column = f"agents[{agent}].status"
    own = table[column] if column in table else [None] * len(table)
    return [a if isinstance(a, str) else r for a, r in zip(own, table["status"], strict=True)]


def _legend(ax: Any, statuses: list[str]) -> None:
    from matplotlib.lines import Line2D

    present = [s for s in STATUS_COLOURS if s in set(statuses)]
    handles = [
        Line2D([], [], marker="s", linestyle="", color=STATUS_COLOURS[s], label=s) for s in present
    ]
    if handles:
        ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8)


def _basin(
    table: Any, meta: dict[str, Any], pose: tuple[str, str, str | None], out: Path, fmt: str
) -> list[Path]:
    import matplotlib.pyplot as plt

    x_col, y_col, h_col = pose
    headings = sorted(set(table[h_col])) if h_col else [None]
    drawn = []
    for agent in meta.get("agents", []):
        statuses = _agent_status(table, agent)
        columns = min(4, len(headings))
        rows = math.ceil(len(headings) / columns)
        fig, axes = plt.subplots(
            rows, columns, figsize=(3.2 * columns + 1.6, 3.2 * rows), squeeze=False
        )
        for k, heading in enumerate(headings):
            ax = axes[k // columns][k % columns]
            mask = (
                np.ones(len(table), bool) if h_col is None else table[h_col].to_numpy() == heading
            )
            colours = [
                STATUS_COLOURS.get(s, "#cccccc") for s, m in zip(statuses, mask, strict=True) if m
            ]
            ax.scatter(table[x_col][mask], table[y_col][mask], c=colours, marker="s", s=14)
            goal = (meta.get("goals") or {}).get(agent)
            if goal:
                ax.plot(goal[0], goal[1], marker="*", color="k", markersize=10)
            title = "" if heading is None else f"θ₀ = {float(heading):.3g} rad"
            share = np.mean([s == "converged" for s, m in zip(statuses, mask, strict=True) if m])
            ax.set_title(f"{title} ({100 * share:.0f} % converged)", fontsize=9)
            ax.set_aspect("equal")
            ax.set_xlabel("x₀ [m]", fontsize=8)
            ax.set_ylabel("y₀ [m]", fontsize=8)
        for k in range(len(headings), rows * columns):
            axes[k // columns][k % columns].set_visible(False)
        _legend(axes[0][columns - 1], statuses)
        fig.suptitle(f"{meta.get('name', '')}: final status of '{agent}' by start pose")
        fig.tight_layout()
        path = out / f"basin_{agent}.{fmt}"
        fig.savefig(path, format=fmt, dpi=110)
        plt.close(fig)
        drawn.append(path)
    return drawn


def _numeric(values: Any) -> np.ndarray | None:
    """Values as floats (None as NaN), or None if they are not numbers (true/false are not)."""
    if any(isinstance(v, (bool, np.bool_)) for v in values):
        return None
    try:
        array = np.asarray([np.nan if v is None else float(v) for v in values], dtype=float)
    except (TypeError, ValueError):
        return None
    return array


def _one_parameter(table: Any, meta: dict[str, Any], out: Path, fmt: str) -> list[Path]:
    import matplotlib.pyplot as plt

    parameter = meta["parameters"][0]
    x = _numeric(table[parameter])
    labels = None
    if x is None:  # categories (true/false, lists): one position each
        labels = sorted({str(v) for v in table[parameter]})
        x = np.array([labels.index(str(v)) for v in table[parameter]], dtype=float)
    agents = meta.get("agents", [])
    fig, axes = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
    every: list[str] = []
    for agent in agents:
        statuses = _agent_status(table, agent)
        every.extend(statuses)
        colours = [STATUS_COLOURS.get(s, "#cccccc") for s in statuses]
        for ax, metric in zip(axes, ("position_error", "settling_time"), strict=True):
            column = f"agents[{agent}].{metric}"
            if column not in table:
                continue
            y = _numeric(table[column])
            if y is None:
                continue
            ax.scatter(x, y, c=colours, s=18, label=agent)
            ax.plot(x[np.argsort(x)], y[np.argsort(x)], color="0.8", linewidth=0.8, zorder=0)
    axes[0].set_ylabel("final position error [m]")
    axes[0].set_yscale("symlog", linthresh=1e-4)
    axes[1].set_ylabel("settling time [s]")
    axes[1].set_xlabel(parameter)
    if labels is not None:
        axes[1].set_xticks(range(len(labels)), labels)
    _legend(axes[0], every or list(table["status"]))
    fig.suptitle(f"{meta.get('name', '')}: outcome against {parameter}")
    fig.tight_layout()
    path = out / f"metrics.{fmt}"
    fig.savefig(path, format=fmt, dpi=110)
    plt.close(fig)
    return [path]


def _axis(values: Any) -> tuple[list[Any], list[str]]:
    unique = list(dict.fromkeys(values))
    numbers = _numeric(unique)
    if numbers is not None:
        order = np.argsort(numbers)
        unique = [unique[i] for i in order]
        return unique, [f"{float(v):.3g}" for v in unique]
    unique = sorted(unique, key=str)
    return unique, [str(v) for v in unique]


def _heatmaps(table: Any, meta: dict[str, Any], out: Path, fmt: str) -> list[Path]:
    import matplotlib.pyplot as plt

    p_x, p_y = meta["parameters"][:2]
    xs, x_labels = _axis(list(table[p_x]))
    ys, y_labels = _axis(list(table[p_y]))
    success = np.full((len(ys), len(xs)), np.nan)
    agents_in = np.full((len(ys), len(xs)), np.nan)
    settling = np.full((len(ys), len(xs)), np.nan)
    settle_columns = [c for c in table.columns if c.endswith(".settling_time")]
    status_columns = [f"agents[{a}].status" for a in meta.get("agents", [])]
    status_columns = [c for c in status_columns if c in table]
    for i, y in enumerate(ys):
        for j, x in enumerate(xs):
            cell = table[(table[p_x].astype(str) == str(x)) & (table[p_y].astype(str) == str(y))]
            if len(cell) == 0:
                continue
            success[i, j] = float(np.mean(cell["status"] == "ok"))
            if status_columns:
                statuses = np.concatenate([cell[c].to_numpy() for c in status_columns])
                agents_in[i, j] = float(np.mean(statuses == "converged"))
            if settle_columns:
                times = np.concatenate([_numeric(cell[c]) for c in settle_columns])
                if np.any(np.isfinite(times)):
                    settling[i, j] = float(np.nanmean(times))
    panels = [(success, "share of runs ok (every agent converged)", "RdYlGn", True)]
    if status_columns:
        panels.append((agents_in, "share of agents converged", "RdYlGn", True))
    panels.append((settling, "mean settling time [s]", "viridis", False))
    fig, axes = plt.subplots(1, len(panels), figsize=(5.6 * len(panels), 4.8), squeeze=False)
    for ax, (grid, title, cmap, share) in zip(axes[0], panels, strict=True):
        limits = {"vmin": 0.0, "vmax": 1.0} if share else {}
        image = ax.imshow(grid, origin="lower", aspect="auto", cmap=cmap, **limits)
        for i in range(len(ys)):
            for j in range(len(xs)):
                if np.isfinite(grid[i, j]):
                    text = f"{grid[i, j]:.2f}" if share else f"{grid[i, j]:.1f}"
                    ax.text(j, i, text, ha="center", va="center", fontsize=8, color="k")
        ax.set_xticks(range(len(xs)), x_labels, rotation=45, fontsize=8)
        ax.set_yticks(range(len(ys)), y_labels, fontsize=8)
        ax.set_xlabel(p_x)
        ax.set_ylabel(p_y)
        ax.set_title(title, fontsize=10)
        fig.colorbar(image, ax=ax)
    rest = meta["parameters"][2:]
    note = f" (averaged over {', '.join(rest)})" if rest else ""
    fig.suptitle(f"{meta.get('name', '')}{note}")
    fig.tight_layout()
    path = out / f"heatmaps.{fmt}"
    fig.savefig(path, format=fmt, dpi=110)
    plt.close(fig)
    return [path]


def draw_sweep_figures(table: Any, meta: dict[str, Any], out: Path, fmt: str = "png") -> list[Path]:
    """Draw the figures that suit the sweep's parameters into ``out``; return their paths."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    if len(table) == 0:
        return []
    parameters = list(meta["parameters"])
    pose = _pose_parameters(parameters)
    if pose is not None:
        return _basin(table, meta, pose, out, fmt)
    if len(parameters) == 1:
        return _one_parameter(table, meta, out, fmt)
    return _heatmaps(table, meta, out, fmt)
