"""Shipped scenarios mutated at random (issue 17): every run ends cleanly and in bounded time.

A mutation changes one place of a shipped scenario: a value replaced by one
of another type or of an extreme magnitude, a key removed, or an unknown key
added. The run is kept short (``duration`` clipped to 0.2 s, a wall-clock
limit of 20 s). Whatever the mutation, ``nhpbc run`` must return 0 or 1
(a normal run) or 2 with one line naming a field, never a traceback, and
within the time bound.
"""

from __future__ import annotations

import copy
import math
import time
from pathlib import Path
from typing import Any

import pytest
import yaml
from conftest import SCENARIOS

from nhpbc.cli import main

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

#: Small shipped scenarios of different families (built-in, URDF, team, underactuated).
NAMES = (
    "knife_edge.yaml",
    "paper_single_robot.yaml",
    "cart_pendulum_upright.yaml",
    "pvtol_hover.yaml",
    "arm3_reach.yaml",
    "ddr_formation.yaml",
)


def _absolute(data: Any) -> Any:
    """The scenario with its relative file paths made absolute (it is written elsewhere)."""
    if isinstance(data, dict):
        return {key: _absolute(value) for key, value in data.items()}
    if isinstance(data, list):
        return [_absolute(value) for value in data]
    if isinstance(data, str) and data.endswith(".urdf") and not data.startswith("/"):
        return str((SCENARIOS / data).resolve())
    return data


SHIPPED = {name: _absolute(yaml.safe_load((SCENARIOS / name).read_text())) for name in NAMES}

#: Replacement values: other types, extreme magnitudes, empty containers.
VALUES = st.one_of(
    st.booleans(),
    st.none(),
    st.text(max_size=8),
    st.integers(min_value=-(10**12), max_value=10**12),
    st.sampled_from([0.0, -1.0, 1e-300, 1e-15, 1e9, 1.5e9, 1e300, 1e308, -1e308, 10**400]),
    st.floats(allow_nan=True, allow_infinity=True),
    st.lists(st.floats(min_value=-10, max_value=10), max_size=4),
    st.just({}),
    st.just([[1.0, 2.0], [3.0]]),
)


def _places(data: Any, path: tuple = ()) -> list[tuple]:
    """Every key path and list index below ``data``."""
    found = []
    if isinstance(data, dict):
        for key, value in data.items():
            found.append((*path, key))
            found += _places(value, (*path, key))
    elif isinstance(data, list):
        for i, value in enumerate(data):
            found.append((*path, i))
            found += _places(value, (*path, i))
    return found


def _parent(data: Any, path: tuple) -> Any:
    for key in path[:-1]:
        data = data[key]
    return data


@st.composite
def mutated(draw: Any) -> tuple[str, dict]:
    name = draw(st.sampled_from(NAMES))
    data = copy.deepcopy(SHIPPED[name])
    data["duration"] = 0.2
    places = _places(data)
    leaves = [p for p in places if not isinstance(_parent(data, p)[p[-1]], (dict, list))]
    # Mostly one number, string or flag deep inside; sometimes a whole section.
    path = draw(st.sampled_from(leaves if draw(st.integers(0, 3)) else places))
    parent = _parent(data, path)
    action = draw(st.sampled_from(["replace", "replace", "remove", "add"]))
    if action == "replace":
        parent[path[-1]] = draw(VALUES)
    elif action == "remove":
        del parent[path[-1]]
    elif isinstance(parent, dict):
        parent[draw(st.sampled_from(["colour", "Q_x", "massa", "name2"]))] = draw(VALUES)
    else:
        parent.append(draw(VALUES))
    duration = data.get("duration")
    if isinstance(duration, (int, float)) and not isinstance(duration, bool):
        if math.isfinite(duration) and 0.2 < duration <= 1e6:
            data["duration"] = 0.2  # keep the test short; huge values stay to be refused
    return name, data


@settings(
    max_examples=80,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
@given(case=mutated())
def test_a_mutated_scenario_ends_cleanly(tmp_path_factory, capsys, case):
    name, data = case
    tmp = tmp_path_factory.mktemp("fuzz")
    path = tmp / name
    # yaml.safe_dump writes floats YAML reads back as the same value (inf as .inf).
    path.write_text(yaml.safe_dump(data), encoding="utf-8")
    start = time.monotonic()
    out = tmp / "out"
    args = ["run", str(path), "-o", str(out), "--quiet", "--no-figures", "--no-scene"]
    code = main([*args, "--wall-clock-limit", "20"])
    elapsed = time.monotonic() - start
    captured = capsys.readouterr()
    assert elapsed < 60, (elapsed, data)
    assert "Traceback" not in captured.err
    if code == 2:
        assert captured.err.startswith("nhpbc: error: "), captured.err
        assert captured.err.count("\n") == 1, captured.err
        field = captured.err.removeprefix("nhpbc: error: ").split(": ", 1)[0]
        assert field and " " not in field.strip(), captured.err  # a YAML path or a file
        assert not out.exists()
    else:
        assert code in (0, 1), (code, captured.err)
        assert (out / "summary.json").is_file() or "unfinished" in captured.err
    assert not [p for p in Path(tmp).iterdir() if ".tmp-" in p.name]
