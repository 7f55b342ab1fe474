"""Paper-style figures of a run (matplotlib, Agg backend).

One consistent style for all figures: the xy trajectories with start, goal
and headings; q(t), p(t), τ(t) and H_d(t) per agent; and, for runs with
several agents, a side-by-side comparison (the paper's proposed vs PBSC).
Figures are drawn from the saved arrays only, so they can be redrawn from
``trajectory.npz`` without simulating again.

Teams of up to ``_MAX_LEGEND`` agents get one artist per curve and a legend
naming them. Larger teams (hundreds or thousands of robots) get one
collection per panel instead (curves, start and end markers, headings,
influence circles), in the same colours, and a count in place of the
legend, so that the cost of a figure does not grow with one matplotlib
artist per agent.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.axes import Axes  # noqa: E402
from matplotlib.collections import EllipseCollection, LineCollection  # noqa: E402
from mpl_toolkits.mplot3d.art3d import Line3DCollection  # noqa: E402

_STYLE = {
    "figure.dpi": 110,
    "savefig.dpi": 130,
    "font.size": 9,
    "axes.grid": True,
    "grid.alpha": 0.3,
    "axes.spines.top": False,
    "axes.spines.right": False,
    "legend.frameon": False,
    "lines.linewidth": 1.6,
}
_COLORS = ["#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b", "#e377c2", "#17becf"]


#: How heading arrows are drawn (per agent, or for a whole team at once).
_HEADING_ARROWS = {
    "angles": "xy",
    "scale_units": "xy",
    "scale": 1.0,
    "width": 0.006,
    "headwidth": 4.0,
    "headlength": 5.0,
    "alpha": 0.8,
}

#: Above this many agents (or edges), figures draw them as collections with a count in
#: place of a legend naming them.
_MAX_LEGEND = 12


def _many(count: int) -> bool:
    """Whether ``count`` curves are drawn as one collection and counted, not named."""
    return count > _MAX_LEGEND


def _color(index: int) -> str:
    """The colour of the agent at ``index`` (the palette cycles)."""
    return _COLORS[index % len(_COLORS)]


def _count_text(ax: Axes, count: int, noun: str) -> None:
    """Write ``<count> <noun>`` in the upper left corner of ``ax`` (instead of a legend)."""
    # 3-D axes place text in data space with ``text``; ``text2D`` is the axes-space one.
    text = getattr(ax, "text2D", ax.text)
    text(0.01, 0.98, f"{count} {noun}", transform=ax.transAxes, va="top", fontsize=7)


def _add_curves(ax: Axes, segments: list[np.ndarray], colors: Sequence[str], **kwargs: Any) -> None:
    """Add the curves ``segments`` (arrays of (x, y) rows) to ``ax`` as one LineCollection.

    The data limits follow the curves, as they would for ``ax.plot``.
    """
    if not segments:
        return
    ax.add_collection(LineCollection(segments, colors=list(colors), **kwargs), autolim=True)
    ax.autoscale_view()


def _add_rules(
    ax: Axes,
    values: Sequence[float],
    colors: Sequence[str],
    vertical: bool,
    **kwargs: Any,
) -> None:
    """Lines across the whole axes at ``values``: one collection of ``axvline``/``axhline``.

    Args:
        ax: the axes.
        values: x of vertical lines, or y of horizontal ones (data coordinates).
        colors: one colour per line.
        vertical: vertical lines (``axvline``) or horizontal ones (``axhline``).
        **kwargs: passed to the LineCollection (linestyles, linewidths).
    """
    if not len(values):
        return
    at = np.asarray(values, dtype=float)
    ends = np.zeros(len(at))
    if vertical:
        segments = np.stack([np.column_stack([at, ends]), np.column_stack([at, ends + 1.0])], 1)
        transform = ax.get_xaxis_transform()
    else:
        segments = np.stack([np.column_stack([ends, at]), np.column_stack([ends + 1.0, at])], 1)
        transform = ax.get_yaxis_transform()
    rules = LineCollection(list(segments), colors=list(colors), transform=transform, **kwargs)
    ax.add_collection(rules, autolim=False)
    # Like axvline/axhline: the lines' positions count for the data limits, along one axis.
    ax.update_datalim(np.column_stack([at, at]), updatex=vertical, updatey=not vertical)
    ax.autoscale_view()


def _agent_legend(ax, *args, **kwargs) -> None:  # type: ignore[no-untyped-def]
    """A legend of agents, or a count of them when there are too many to name."""
    handles, _ = ax.get_legend_handles_labels()
    if len(handles) <= _MAX_LEGEND:
        ax.legend(*args, **kwargs)
    else:
        # 3-D axes place text in data space with ``text``; ``text2D`` is the axes-space one.
        text = getattr(ax, "text2D", ax.text)
        text(0.01, 0.98, f"{len(handles)} curves", transform=ax.transAxes, va="top", fontsize=7)


def _ordered_names(arrays: Mapping[str, np.ndarray], order: Sequence[str] | None) -> list[str]:
    names = []
    for key in arrays:
        if key.endswith("/q"):  # agents; team/ and edges/ series are not agents
            name = key.split("/")[0]
            if name not in names:
                names.append(name)
    if order:
        present, ordered = set(names), set(order)
        names = [n for n in order if n in present] + [n for n in names if n not in ordered]
    return names


def draw_figures(
    arrays: Mapping[str, np.ndarray],
    meta: Mapping[str, Mapping[str, Any]],
    directory: Path,
    fmt: str = "png",
) -> list[Path]:
    """Draw every figure of a run into ``directory``.

    Args:
        arrays: the arrays of trajectory.npz.
        meta: per agent: ``goal_s``, ``goal_r`` (or None), ``coordinates``,
            ``inputs``, ``controller`` and ``status`` (from the summary).
        directory: output folder.
        fmt: file format (png, svg or pdf).

    Returns:
        The files written.
    """
    directory = Path(directory)
    names = _ordered_names(arrays, list(meta))
    written = []
    with plt.rc_context(_STYLE):  # type: ignore[arg-type]
        written.append(_trajectories(arrays, meta, names, directory / f"trajectories.{fmt}"))
        for quantity, label, file in (
            ("q", "q", "states"),
            ("nu", "ν (reduced velocities, q̇ = S ν)", "velocities"),
            ("p", "p = M q̇", "momenta"),
            ("tau", "τ [N m]", "inputs"),
        ):
            written.append(
                _time_series(arrays, meta, names, quantity, label, directory / f"{file}.{fmt}")
            )
        written.append(_energy(arrays, meta, names, directory / f"energy.{fmt}"))
        if any(f"{name}/saturated" in arrays for name in names):
            written.append(_saturation(arrays, names, directory / f"saturation.{fmt}"))
        if len(names) >= 2:
            written.append(_comparison(arrays, meta, names[:4], directory / f"comparison.{fmt}"))
        if "avoidance/min_distance" in arrays:
            written.append(_distances(arrays, directory / f"distances.{fmt}"))
        if "team/lyapunov" in arrays:
            written.append(_consensus(arrays, names, directory / f"consensus.{fmt}"))
            written.append(
                _trajectories_3d(arrays, meta, names, directory / f"trajectories_3d.{fmt}")
            )
        if any(key.startswith("network/") and key.endswith("/age") for key in arrays):
            written.append(_network(arrays, directory / f"network.{fmt}"))
    return written


def _saturation(arrays, names, path: Path) -> Path:
    """When the actuator limits changed the law's τ: one row per limited agent, over time."""
    t = np.asarray(arrays["t"], dtype=float)
    limited = [name for name in names if f"{name}/saturated" in arrays]
    rows = np.array([np.asarray(arrays[f"{name}/saturated"], dtype=float) for name in limited])
    fig, (top, bottom) = plt.subplots(
        2, 1, figsize=(6.4, 4.2), sharex=True, gridspec_kw={"height_ratios": [1, 2]}
    )
    top.step(t, rows.sum(axis=0), where="post", color=_color(0))
    top.set_ylabel("agents limited")
    edges = np.append(t, t[-1] + (t[-1] - t[-2] if t.size > 1 else 1.0))
    bottom.pcolormesh(edges, np.arange(len(limited) + 1), rows, cmap="Greys", vmin=0, vmax=1)
    if len(limited) <= 12:
        bottom.set_yticks(np.arange(len(limited)) + 0.5, limited)
    else:
        bottom.set_ylabel("agent")
    bottom.set_xlabel("t [s]")
    top.set_title("actuator limits acting (dark: some input limited)")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path


def _network(arrays, path: Path) -> Path:
    """Per link: the age of what the receiver holds, the share lost so far; the edge errors."""
    t = arrays["t"]
    links = sorted(
        key.removesuffix("/age")
        for key in arrays
        if key.startswith("network/") and key.endswith("/age")
    )
    fig, axes = plt.subplots(3, 1, figsize=(6.4, 7.2), sharex=True)
    many = _many(len(links))
    cycle = plt.rcParams["axes.prop_cycle"].by_key().get("color", _COLORS)
    for k, base in enumerate(links):
        label = (
            base.removeprefix("network/")
            .replace("/tail_to_head", " →")
            .replace("/head_to_tail", " ←")
        )
        color = cycle[k % len(cycle)]
        age = np.where(arrays[f"{base}/active"], arrays[f"{base}/age"], np.nan)
        axes[0].plot(t, age, color=color, label=None if many else label, linewidth=1.0)
        sent = np.maximum(arrays[f"{base}/sent"], 1)
        axes[1].plot(t, arrays[f"{base}/lost"] / sent, color=color, linewidth=1.0)
    ages = [arrays[f"{base}/age"] for base in links]
    top = max((float(np.nanmax(a)) for a in ages if np.any(np.isfinite(a))), default=0.0)
    axes[0].set_ylim(0.0, max(1.2 * top, 1e-3))
    axes[1].set_ylim(0.0, None)
    axes[0].set_ylabel("age of held z [s]")
    axes[0].set_title("Network: delay and loss per link (→ tail to head, ← head to tail)")
    if many:
        _count_text(axes[0], len(links), "links")
    else:
        axes[0].legend(loc="best", fontsize=7)
    axes[1].set_ylabel("share lost so far")
    edges = sorted(k for k in arrays if k.startswith("edges/"))
    for k, key in enumerate(edges):
        axes[2].semilogy(
            t,
            np.maximum(arrays[key], 1e-12),
            color=cycle[k % len(cycle)],
            label=None if _many(len(edges)) else key.removeprefix("edges/"),
        )
    axes[2].axhline(0.01, color="k", linestyle=":", linewidth=1.0)
    if edges and not _many(len(edges)):
        axes[2].legend(loc="best", fontsize=7)
    axes[2].set_ylabel("‖z_h − z_t − r‖")
    axes[2].set_xlabel("t [s]")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path


def _trajectories_3d(arrays, meta, names, path: Path) -> Path:
    """World paths of every agent's task point (end effector, plate, z) in 3-D."""
    fig = plt.figure(figsize=(6.0, 5.0))
    ax = fig.add_subplot(projection="3d")
    paths = []
    for name in names:
        if f"{name}/position" in arrays:
            paths.append(np.asarray(arrays[f"{name}/position"], dtype=float)[:, :3])
        else:
            q = arrays[f"{name}/q"]
            paths.append(np.column_stack([q[:, 0], q[:, 1], np.zeros(len(q))]))
    colors = [_color(index) for index in range(len(names))]
    if _many(len(names)):
        ax.add_collection3d(Line3DCollection(paths, colors=colors))
        points = np.concatenate(paths)
        ax.auto_scale_xyz(points[:, 0], points[:, 1], points[:, 2], had_data=True)
        starts = np.array([track[0] for track in paths])
        ends = np.array([track[-1] for track in paths])
        # No depth shading: one marker per call (the few-agent path) is never shaded either.
        ax.scatter(*starts.T, color=colors, marker="o", depthshade=False)
        ax.scatter(*ends.T, color=colors, marker="*", s=60, depthshade=False)
        _count_text(ax, len(names), "agents")
    else:
        for name, points, color in zip(names, paths, colors, strict=True):
            ax.plot(points[:, 0], points[:, 1], points[:, 2], color=color, label=_label(name, meta))
            ax.scatter(*points[0], color=color, marker="o")
            ax.scatter(*points[-1], color=color, marker="*", s=60)
        _agent_legend(ax, loc="best", fontsize=7)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.set_title("Team paths (o start, * end)")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path


def _distances(arrays, path: Path, closest: int = 8) -> Path:
    """Distance over time of the closest pairs, with the safety margin and contact."""
    t = arrays["t"]
    pairs = {k.removeprefix("avoidance/pairs/"): v for k, v in arrays.items() if "/pairs/" in k}
    ranked = sorted(pairs, key=lambda key: float(np.nanmin(pairs[key])))[:closest]
    fig, ax = plt.subplots(figsize=(6.4, 3.4))
    for index, key in enumerate(ranked):
        ax.plot(t, pairs[key], color=_COLORS[index % len(_COLORS)], label=key)
    margin = float(arrays.get("avoidance/safety_margin", np.array(0.0)))
    if margin > 0:
        ax.axhline(margin, color="k", linestyle="--", linewidth=1.0, label="safety margin")
    ax.axhline(0.0, color="r", linestyle=":", linewidth=1.0, label="contact")
    if not ranked:
        ax.text(
            0.5, 0.5, "no pair came within influence distance", ha="center", transform=ax.transAxes
        )
    ax.set_xlabel("t [s]")
    ax.set_ylabel("distance [m]")
    shown = f"closest {len(ranked)} of {len(pairs)} pairs in range" if pairs else "no pair in range"
    ax.set_title(f"Distances between collision geometries ({shown})")
    ax.legend(loc="best", fontsize=7, ncol=2)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path


def _consensus(arrays, names, path: Path) -> Path:
    """Cooperative variables z(t), edge errors and the team Lyapunov function."""
    t = arrays["t"]
    members = [name for name in names if f"{name}/z" in arrays]
    dim = arrays[f"{members[0]}/z"].shape[1]
    fig, axes = plt.subplots(dim + 2, 1, figsize=(6.4, 2.0 * (dim + 2)), sharex=True, squeeze=False)
    if _many(len(members)):
        for j in range(dim):
            segments = [np.column_stack([t, arrays[f"{name}/z"][:, j]]) for name in members]
            _add_curves(axes[j, 0], segments, [_color(i) for i in range(len(members))])
        _count_text(axes[0, 0], len(members), "agents")
    else:
        for index, name in enumerate(members):
            z = arrays[f"{name}/z"]
            for j in range(dim):
                axes[j, 0].plot(t, z[:, j], color=_color(index), label=name)
        _agent_legend(axes[0, 0], loc="best")
    for j in range(dim):
        axes[j, 0].set_ylabel(f"z{j + 1}" if dim > 1 else "z")
    axes[0, 0].set_title("Cooperative variables")
    ax = axes[dim, 0]
    edges = sorted(k for k in arrays if k.startswith("edges/"))
    if _many(len(edges)):
        ax.set_yscale("log")
        cycle = plt.rcParams["axes.prop_cycle"].by_key().get("color", _COLORS)
        segments = [np.column_stack([t, np.maximum(arrays[key], 1e-12)]) for key in edges]
        _add_curves(ax, segments, [cycle[i % len(cycle)] for i in range(len(edges))])
        ax.axhline(0.01, color="k", linestyle=":", linewidth=1.0)
        _count_text(ax, len(edges), "edges")
    else:
        for key in edges:
            ax.semilogy(t, np.maximum(arrays[key], 1e-12), label=key.removeprefix("edges/"))
        ax.axhline(0.01, color="k", linestyle=":", linewidth=1.0)
        ax.legend(loc="best", fontsize=7)
    ax.set_ylabel("‖z_h − z_t − r‖")
    ax = axes[dim + 1, 0]
    ax.plot(t, arrays["team/lyapunov"], color="k")
    ax.set_ylabel("Σ H_d + V_c")
    ax.set_xlabel("t [s]")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path


def _label(name: str, meta: Mapping[str, Mapping[str, Any]]) -> str:
    info = meta.get(name, {})
    status = info.get("status")
    return f"{name} ({status})" if status else name


def _trajectories(arrays, meta, names, path: Path) -> Path:
    fig, ax = plt.subplots(figsize=(5.2, 4.6))
    if _many(len(names)):
        _draw_agents(ax, arrays, meta, names)
        _count_text(ax, len(names), "agents")
    else:
        for index, name in enumerate(names):
            _draw_agent(ax, arrays, meta, name, _color(index))
        _agent_legend(ax, loc="best")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_title("Trajectories (o start, * goal, arrows: heading)")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path


def _planar_path(arrays, name: str, meta) -> np.ndarray:
    """Columns (x, y[, heading]) of what to draw in the xy plane for an agent.

    Wheeled robots: their configuration (x, y, θ). Other robots: the world
    position of their task point (end effector), logged as ``<name>/position``.
    """
    coordinates = list(meta.get(name, {}).get("coordinates") or [])
    if coordinates[:3] == ["x", "y", "theta"] or f"{name}/position" not in arrays:
        return arrays[f"{name}/q"]
    return arrays[f"{name}/position"][:, :2]


def _draw_agent(ax, arrays, meta, name: str, color: str) -> None:
    """Path (with headings for wheeled robots), start and goal of one agent."""
    path = _planar_path(arrays, name, meta)
    _draw_path(ax, path, color, _label(name, meta))
    influence = meta.get(name, {}).get("influence")
    if influence and path.shape[1] == 3:
        # Influence circle at the end: body radius + ρ₀ about the axle midpoint.
        circle = plt.Circle(
            (path[-1, 0], path[-1, 1]),
            influence["body_radius"] + influence["distance"],
            color=color,
            fill=False,
            linestyle="--",
            linewidth=0.8,
            alpha=0.6,
        )
        ax.add_patch(circle)
    goal = meta.get(name, {}).get("goal_s")
    if goal is not None and len(goal) >= 2:
        ax.plot(
            goal[0],
            goal[1],
            marker="*",
            color=color,
            markersize=13,
            markeredgecolor="k",
            linestyle="none",
        )


def _draw_agents(ax: Axes, arrays, meta, names: Sequence[str]) -> None:
    """What :func:`_draw_agent` draws, for many agents: one collection of each kind.

    Paths (one LineCollection), start markers and goals (one scatter each),
    headings (one quiver) and influence circles (one EllipseCollection), each
    agent in its palette colour.
    """
    paths, colors = [], []
    starts, goals, goal_colors = [], [], []
    arrows: list[np.ndarray] = []  # rows x, y, u, v
    arrow_colors: list[str] = []
    circles: list[tuple[float, float, float]] = []  # x, y, radius
    circle_colors: list[str] = []
    for index, name in enumerate(names):
        color = _color(index)
        q = _planar_path(arrays, name, meta)
        paths.append(q[:, :2])
        colors.append(color)
        starts.append(q[0, :2])
        if q.shape[1] == 3:
            marks, length = _heading_marks(q)
            arrows.append(
                np.column_stack(
                    [
                        q[marks, 0],
                        q[marks, 1],
                        length * np.cos(q[marks, 2]),
                        length * np.sin(q[marks, 2]),
                    ]
                )
            )
            arrow_colors.extend([color] * len(marks))
        info = meta.get(name, {})
        influence = info.get("influence")
        if influence and q.shape[1] == 3:
            radius = influence["body_radius"] + influence["distance"]
            circles.append((float(q[-1, 0]), float(q[-1, 1]), float(radius)))
            circle_colors.append(color)
        goal = info.get("goal_s")
        if goal is not None and len(goal) >= 2:
            goals.append((goal[0], goal[1]))
            goal_colors.append(color)
    _add_curves(ax, paths, colors)
    edge_width = plt.rcParams["lines.markeredgewidth"]
    start = np.array(starts)
    ax.scatter(
        start[:, 0],
        start[:, 1],
        s=6.0**2,
        color=colors,
        marker="o",
        linewidths=edge_width,
        zorder=2,
    )
    if arrows:
        field = np.concatenate(arrows)
        ax.quiver(
            field[:, 0],
            field[:, 1],
            field[:, 2],
            field[:, 3],
            color=arrow_colors,
            **_HEADING_ARROWS,
        )
    if circles:
        x, y, radius = np.array(circles).T
        ax.add_collection(
            EllipseCollection(
                2.0 * radius,
                2.0 * radius,
                np.zeros(len(radius)),
                units="xy",
                offsets=np.column_stack([x, y]),
                offset_transform=ax.transData,
                facecolors="none",
                edgecolors=circle_colors,
                linestyles="--",
                linewidths=0.8,
                alpha=0.6,
            ),
            autolim=False,
        )
        # As add_patch would for each circle: its whole extent counts for the limits.
        ax.update_datalim(np.column_stack([x - radius, y - radius]))
        ax.update_datalim(np.column_stack([x + radius, y + radius]))
        ax.autoscale_view()
    if goals:
        goal = np.array(goals, dtype=float)
        ax.scatter(
            goal[:, 0],
            goal[:, 1],
            s=13.0**2,
            color=goal_colors,
            marker="*",
            edgecolors="k",
            linewidths=edge_width,
            zorder=2,
        )


def _heading_marks(q: np.ndarray) -> tuple[np.ndarray, float]:
    """Samples of a wheeled path (x, y, θ) where to draw headings, and the arrow length.

    The samples are at evenly spaced arc lengths, so slow parts are not
    crowded; the last sample is always one.
    """
    step = np.linalg.norm(np.diff(q[:, :2], axis=0), axis=1)
    arc = np.concatenate([[0.0], np.cumsum(step)])
    count = 12
    if arc[-1] > 0:
        marks = np.searchsorted(arc, np.linspace(0.0, arc[-1], count))
        marks = np.unique(np.clip(marks, 0, q.shape[0] - 1))
    else:
        marks = np.array([0])
    marks = np.unique(np.append(marks, q.shape[0] - 1))
    span = max(np.ptp(q[:, 0]), np.ptp(q[:, 1]), 1.0)
    return marks, 0.08 * span


def _draw_path(ax, q: np.ndarray, color: str, label: str) -> None:
    ax.plot(q[:, 0], q[:, 1], color=color, label=label)
    ax.plot(q[0, 0], q[0, 1], marker="o", color=color, markersize=6, linestyle="none")
    if q.shape[1] == 3:
        marks, length = _heading_marks(q)
        ax.quiver(
            q[marks, 0],
            q[marks, 1],
            length * np.cos(q[marks, 2]),
            length * np.sin(q[marks, 2]),
            color=color,
            **_HEADING_ARROWS,
        )


def _time_series(arrays, meta, names, quantity: str, label: str, path: Path) -> Path:
    t = arrays["t"]
    columns = max(arrays[f"{name}/{quantity}"].shape[1] for name in names)
    fig, axes = plt.subplots(
        columns, 1, figsize=(6.4, 1.7 * columns + 0.6), sharex=True, squeeze=False
    )
    key = "coordinates" if quantity == "q" else ("inputs" if quantity == "tau" else None)
    symbol = {"p": "p", "nu": "ν"}.get(quantity)
    # Per panel j: the agents with a j-th component (index, name, series, goal or None).
    panels: list[list[tuple[int, str, np.ndarray, float | None]]] = [[] for _ in range(columns)]
    for index, name in enumerate(names):
        data = arrays[f"{name}/{quantity}"]
        component_names = meta.get(name, {}).get(key) if key else None
        for j in range(data.shape[1]):
            goal = _goal_component(meta.get(name, {}), j) if quantity == "q" else None
            panels[j].append((index, name, data[:, j], goal))
            # The last agent with this component names the panel.
            component = component_names[j] if component_names else f"{quantity}{j + 1}"
            axes[j, 0].set_ylabel(component if symbol is None else f"{symbol}{j + 1}")
    many = _many(len(names))
    for j, entries in enumerate(panels):
        ax = axes[j, 0]
        if many:
            _add_curves(
                ax,
                [np.column_stack([t, series]) for _, _, series, _ in entries],
                [_color(index) for index, _, _, _ in entries],
            )
            goals = [(goal, _color(index)) for index, _, _, goal in entries if goal is not None]
            _add_rules(
                ax,
                [goal for goal, _ in goals],
                [color for _, color in goals],
                vertical=False,
                linestyles=":",
                linewidths=1.0,
            )
            continue
        for index, name, series, goal in entries:
            ax.plot(t, series, color=_color(index), label=name)
            if goal is not None:
                ax.axhline(goal, color=_color(index), linestyle=":", linewidth=1.0)
    if many:
        _count_text(axes[0, 0], len(names), "agents")
    else:
        _agent_legend(axes[0, 0], loc="best")
    axes[0, 0].set_title(label)
    axes[-1, 0].set_xlabel("t [s]")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path


def _goal_component(info: Mapping[str, Any], j: int) -> float | None:
    goal_s = info.get("goal_s")
    goal_r = info.get("goal_r")
    if goal_s is not None and j < len(goal_s):
        return float(goal_s[j])
    if goal_r is not None and goal_s is not None and j - len(goal_s) < len(goal_r):
        return float(goal_r[j - len(goal_s)])
    return None


def _energy(arrays, meta, names, path: Path) -> Path:
    t = arrays["t"]
    fig, ax = plt.subplots(figsize=(6.4, 3.0))
    many = _many(len(names))
    curves, colors = [], []
    switches: list[float] = []
    switch_colors: list[str] = []
    for index, name in enumerate(names):
        H_d = arrays[f"{name}/Hd"]
        branch = arrays.get(f"{name}/branch")
        changes = np.flatnonzero(np.diff(branch)) + 1 if branch is not None else np.zeros(0, int)
        if many:
            if np.any(np.isfinite(H_d)):
                curves.append(np.column_stack([t, H_d]))
                colors.append(_color(index))
            switches.extend(t[changes])
            switch_colors.extend([_color(index)] * len(changes))
            continue
        if np.any(np.isfinite(H_d)):
            ax.plot(t, H_d, color=_color(index), label=name)
        for k in changes:
            ax.axvline(t[k], color=_color(index), linestyle="--", linewidth=0.8)
    ax.set_yscale("symlog", linthresh=1e-3)
    if many:
        _add_curves(ax, curves, colors)
        _add_rules(ax, switches, switch_colors, vertical=True, linestyles="--", linewidths=0.8)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("H_d [J]")
    ax.set_title("Desired energy (dashed: mode switches)")
    if many:
        _count_text(ax, len(curves), "agents")
    else:
        _agent_legend(ax, loc="best")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path


def _comparison(arrays, meta, names, path: Path) -> Path:
    """The paper's comparison: one column per agent; path, q(t), p(t), τ(t)."""
    t = arrays["t"]
    columns = len(names)
    fig, axes = plt.subplots(4, columns, figsize=(4.2 * columns, 10.0), squeeze=False)
    for c, name in enumerate(names):
        info = meta.get(name, {})
        color = _COLORS[c % len(_COLORS)]
        ax = axes[0, c]
        _draw_agent(ax, arrays, meta, name, color)
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_title(f"{_label(name, meta)}\n{info.get('controller', '')}", fontsize=8)
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        for row, (quantity, ylabel, legend_key) in enumerate(
            (("q", "q", "coordinates"), ("p", "p = M q̇", None), ("tau", "τ", "inputs")), start=1
        ):
            ax = axes[row, c]
            data = arrays[f"{name}/{quantity}"]
            labels = info.get(legend_key) if legend_key else None
            for j in range(data.shape[1]):
                label = labels[j] if labels else f"{quantity}{j + 1}"
                ax.plot(t, data[:, j], label=label)
            ax.set_ylabel(ylabel)
            ax.legend(loc="best", fontsize=7)
        axes[3, c].set_xlabel("t [s]")
    for row in range(1, 4):
        low = min(axes[row, c].get_ylim()[0] for c in range(columns))
        high = max(axes[row, c].get_ylim()[1] for c in range(columns))
        for c in range(columns):
            axes[row, c].set_ylim(low, high)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path
