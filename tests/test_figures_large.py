"""Figures of large teams: a bounded number of artists, and small teams keep their legends."""

import sys
from pathlib import Path

import matplotlib
import numpy as np
import pytest
import yaml
from conftest import ROOT

import nhpbc.viz.figures as figures
from nhpbc.cli import main

sys.path.insert(0, str(ROOT / "benchmarks"))
import scaling  # noqa: E402

#: What a ring team (formation, avoidance) draws: every figure of draw_figures.
RING_FIGURES = {
    "trajectories",
    "states",
    "velocities",
    "momenta",
    "inputs",
    "energy",
    "comparison",
    "distances",
    "consensus",
    "trajectories_3d",
    "saturation",  # the diff drive's URDF declares its actuator limits
}


class Spy:
    """Counts Axes.plot/scatter calls and, per saved figure, its artists, legends and texts."""

    def __init__(self, monkeypatch: pytest.MonkeyPatch) -> None:
        self.calls = {"plot": 0, "scatter": 0}
        self.figures: dict[str, dict] = {}
        Axes = matplotlib.axes.Axes
        for method in self.calls:
            original = getattr(Axes, method)

            def counted(*args, _original=original, _method=method, **kwargs):
                self.calls[_method] += 1
                return _original(*args, **kwargs)

            monkeypatch.setattr(Axes, method, counted)
        savefig = matplotlib.figure.Figure.savefig

        def spy(figure, path, *args, **kwargs):
            axes = figure.axes
            legends = [ax.get_legend() for ax in axes]
            self.figures[Path(path).stem] = {
                "artists": sum(
                    len(ax.lines) + len(ax.collections) + len(ax.patches) for ax in axes
                ),
                "legend_entries": [len(legend.get_texts()) for legend in legends if legend],
                "legend_texts": [t.get_text() for lg in legends if lg for t in lg.get_texts()],
                "texts": [text.get_text() for ax in axes for text in ax.texts],
            }
            return savefig(figure, path, *args, **kwargs)

        monkeypatch.setattr(matplotlib.figure.Figure, "savefig", spy)


def _ring_run(tmp_path: Path, count: int) -> Path:
    """A short ring of ``count`` differential drives, simulated without figures."""
    path = tmp_path / f"ring{count}.yaml"
    path.write_text(yaml.safe_dump(scaling._ring("ddr", count, 0.2), sort_keys=False))
    out = tmp_path / f"ring{count}"
    code = main(["run", str(path), "-o", str(out), "--quiet", "--no-scene", "--no-figures"])
    assert code in (0, 1)  # 0.2 s is too short to converge: unfinished is honest
    assert not (out / "figures").exists()
    return out


def test_a_large_team_is_drawn_with_a_bounded_number_of_artists(tmp_path, monkeypatch):
    """60 robots: every figure, non-empty, each with far fewer artists than robots."""
    count = 60
    out = _ring_run(tmp_path, count)
    spy = Spy(monkeypatch)
    assert main(["plot", str(out)]) == 0
    written = {p.stem: p for p in (out / "figures").iterdir()}
    assert set(written) == RING_FIGURES
    for path in written.values():
        assert path.suffix == ".png" and path.stat().st_size > 10_000, path.name
    assert set(spy.figures) == RING_FIGURES
    # One artist per agent (or per edge) would be 60 or more in each of them; the comparison
    # draws 4 agents whatever the team, distances the closest 8 pairs and two lines.
    bounds = {"comparison": 60, "distances": 10}
    for name, stats in spy.figures.items():
        assert stats["artists"] <= bounds.get(name, 8), (name, stats["artists"])
        assert all(entries <= figures._MAX_LEGEND for entries in stats["legend_entries"]), name
    for name in ("trajectories", "trajectories_3d", "states", "energy", "consensus"):
        assert f"{count} agents" in spy.figures[name]["texts"], name
    assert f"{count} edges" in spy.figures["consensus"]["texts"]
    # The per-agent version called plot about 12 times per robot (700 here).
    assert spy.calls["plot"] < 100, spy.calls
    assert spy.calls["scatter"] <= 10, spy.calls


def _synthetic_team(count: int, steps: int = 40) -> tuple[dict, dict]:
    """Arrays and meta of a made-up wheeled team with everything a figure can show.

    Goals, influence circles, mode switches, an agent without energy (NaN H_d),
    cooperative variables on a ring of edges, one avoidance pair.
    """
    rng = np.random.default_rng(0)
    t = np.linspace(0.0, 2.0, steps)
    arrays: dict[str, np.ndarray] = {"t": t}
    meta: dict[str, dict] = {}
    for i in range(count):
        name = f"a{i}"
        start, goal = rng.uniform(-5.0, 5.0, 2), rng.uniform(-5.0, 5.0, 2)
        s = (1.0 - np.cos(np.pi * t / t[-1]))[:, None] / 2.0
        xy = start + s * (goal - start)
        q = np.column_stack([xy, np.full(steps, np.arctan2(*(goal - start)[::-1]))])
        nu = np.gradient(xy, t, axis=0)
        branch = (t > 1.0 + 0.01 * i).astype(int)
        arrays |= {
            f"{name}/q": q,
            f"{name}/nu": nu,
            f"{name}/p": 2.0 * nu,
            f"{name}/tau": np.gradient(nu, t, axis=0),
            f"{name}/Hd": np.full(steps, np.nan) if i == 1 else np.sum((xy - goal) ** 2, axis=1),
            f"{name}/branch": branch,
            f"{name}/z": xy,
            f"edges/a{i}--a{(i + 1) % count}": np.exp(-t) * (i + 1) * 1e-2,
        }
        meta[name] = {
            "goal_s": list(goal),
            "goal_r": None,
            "coordinates": ["x", "y", "theta"],
            "inputs": ["tau_right", "tau_left"],
            "controller": "made up",
            "status": "unfinished",
            "influence": {"body_radius": 0.3, "distance": 0.4},
        }
    arrays["team/lyapunov"] = np.exp(-t)
    arrays["avoidance/min_distance"] = 1.0 + np.cos(t)
    arrays["avoidance/safety_margin"] = np.array(0.05)
    arrays["avoidance/pairs/a0--a1"] = 1.0 + np.cos(t)
    return arrays, meta


def test_the_artists_of_a_large_team_do_not_grow_with_its_size(tmp_path, monkeypatch):
    """20 and 80 agents (goals, circles, switches, edges): the same artists, figure by figure."""
    counts = {}
    for count in (20, 80):
        spy = Spy(monkeypatch)
        arrays, meta = _synthetic_team(count)
        folder = tmp_path / str(count)
        folder.mkdir()
        written = figures.draw_figures(arrays, meta, folder)
        assert {path.stem for path in written} == RING_FIGURES - {"saturation"}  # no limits
        assert all(path.stat().st_size > 5_000 for path in written)
        counts[count] = {name: stats["artists"] for name, stats in spy.figures.items()}
        monkeypatch.undo()
    assert counts[20] == counts[80]


def test_a_small_team_keeps_its_legends(tmp_path, monkeypatch):
    """4 robots (at most _MAX_LEGEND): legends name the agents, one line per agent."""
    out = _ring_run(tmp_path, 4)
    spy = Spy(monkeypatch)
    assert main(["plot", str(out)]) == 0
    assert {p.stem for p in (out / "figures").iterdir()} == RING_FIGURES
    agents = [f"r{i}" for i in range(4)]
    for name in ("states", "velocities", "momenta", "inputs", "energy", "consensus"):
        assert set(agents) <= set(spy.figures[name]["legend_texts"]), name
        assert not any(text.endswith("agents") for text in spy.figures[name]["texts"]), name
    labels = spy.figures["trajectories"]["legend_texts"]
    assert len(labels) == 4 and all(label.startswith(tuple(agents)) for label in labels)
    assert len(spy.figures["trajectories_3d"]["legend_texts"]) == 4
    # The ring's 4 edges are named in the consensus figure too.
    assert {"r0--r1", "r1--r2", "r2--r3"} <= set(spy.figures["consensus"]["legend_texts"])
    # One artist per agent: each robot's start marker is a scatter of its own in 3-D.
    assert spy.calls["scatter"] == 2 * 4


def test_a_small_synthetic_team_is_drawn_as_before(tmp_path, monkeypatch):
    """At _MAX_LEGEND agents the per-agent path is kept: its artists grow with the team."""
    artists = {}
    for count in (figures._MAX_LEGEND - 4, figures._MAX_LEGEND):
        spy = Spy(monkeypatch)
        arrays, meta = _synthetic_team(count)
        figures._trajectories(arrays, meta, list(meta), tmp_path / f"{count}.png")
        artists[count] = spy.figures[str(count)]["artists"]
        assert len(spy.figures[str(count)]["legend_texts"]) == count
        monkeypatch.undo()
    # Path, start marker, headings, influence circle and goal per agent.
    assert artists[figures._MAX_LEGEND] - artists[figures._MAX_LEGEND - 4] == 4 * 5
