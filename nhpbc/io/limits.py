"""Limits on what a scenario may ask for, checked before anything is simulated.

A scenario file is input from anywhere, so every bound that keeps a run
finite in time and memory is checked when the file is read (``nhpbc
validate`` refuses the same files as ``nhpbc run``), and each refusal names
the YAML field and the limit:

- the file: at most :data:`MAX_FILE_BYTES`; YAML aliases at most
  :data:`MAX_ALIASES` references, expanding to at most :data:`MAX_YAML_NODES`
  nodes and :data:`MAX_YAML_DEPTH` levels (a "billion laughs" document is
  refused in milliseconds, before it is expanded);
- every number: finite and of magnitude at most :data:`MAX_MAGNITUDE`;
  the fields of the schema carry tighter ranges where they need them
  (``duration`` ≤ :data:`MAX_DURATION`, rates ≤ :data:`MAX_RATE`, ...);
- names: :data:`NAME_PATTERN`, at most :data:`MAX_NAME_LENGTH` characters
  (they become folder names and keys of trajectory.npz);
- a sweep: at most :data:`MAX_SWEEP_RUNS` runs, counted before any is made;
- the work: at most :data:`MAX_RK_STEPS` Runge–Kutta steps in sampled mode
  and at most :data:`MAX_LOG_BYTES` of logs, estimated from the duration,
  the rates and the state sizes of the agents.

A start state beyond the simulator's bounds (``max_position``,
``max_velocity``) is not an input error: the run is ``diverged`` at t = 0
(:func:`start_state_problem`).
"""

from __future__ import annotations

import math
import re
from collections.abc import Sequence
from typing import Any

import numpy as np

from ..exceptions import ConfigurationError

#: Largest scenario file read [bytes].
MAX_FILE_BYTES = 16 * 2**20
#: Largest number of alias references (``*name``) in one scenario file.
MAX_ALIASES = 10_000
#: Largest number of YAML nodes after expanding every alias.
MAX_YAML_NODES = 1_000_000
#: Deepest nesting of YAML mappings and lists.
MAX_YAML_DEPTH = 64
#: Largest magnitude of any number in a scenario.
MAX_MAGNITUDE = 1e9
#: Longest simulated time [s].
MAX_DURATION = 1e6
#: Highest control or log rate [Hz].
MAX_RATE = 1e6
#: Most RK4 steps per control period (``integrator.substeps``).
MAX_SUBSTEPS = 1000
#: Tightest relative tolerance of the continuous integrator (100 ε).
MIN_RTOL = 1e-13
#: Tightest absolute tolerance of the continuous integrator.
MIN_ATOL = 1e-20
#: Longest wall-clock limit one may set [s] (about four months).
MAX_WALL_CLOCK = 1e7
#: Most axes of a point mass.
MAX_DIM = 1000
#: Most RK4 steps of a sampled run: duration × control_rate × substeps.
MAX_RK_STEPS = 10**8
#: Largest estimated size of a run's logs [bytes] (4 GiB).
MAX_LOG_BYTES = 4 * 2**30
#: Highest frame rate of scene.html (``--fps``) [Hz].
MAX_FPS = 240.0
#: Most frames × agents in scene.html; the default frame rate is lowered to fit.
MAX_SCENE_FRAMES = 2_000_000
#: Most runs in one sweep (``nhpbc sweep``); the manifest of its folder lists every file.
MAX_SWEEP_RUNS = 10_000
#: Most worker processes of a local sweep (``--workers``).
MAX_WORKERS = 256
#: Names of scenarios and agents: letters, digits, ``_ - . +``; not starting
#: with ``.``, ``-`` or ``+`` (so never ``.``, ``..`` or an option).
NAME_PATTERN = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.+-]*")
#: Longest name of a scenario or an agent [characters].
MAX_NAME_LENGTH = 64


def check_name(value: str) -> str:
    """A scenario or agent name, refused unless safe as a folder name and a key."""
    if len(value) > MAX_NAME_LENGTH:
        raise ValueError(
            f"is {len(value)} characters long; use at most {MAX_NAME_LENGTH} (it names the "
            "output folder and keys of the outputs)"
        )
    if not NAME_PATTERN.fullmatch(value):
        bad = sorted({c for c in value if not re.fullmatch(r"[A-Za-z0-9_.+-]", c)})
        shown = ", ".join(repr(c) for c in bad) if bad else f"{value[:1]!r} at the start"
        raise ValueError(
            f"{value[:40]!r} has characters a name may not use ({shown}); use letters, digits "
            "and _ - . + (not starting with . - +), as it names folders and output keys"
        )
    return value


def human_bytes(count: float) -> str:
    """A byte count in KiB, MiB, GiB or TiB."""
    for unit, size in (("TiB", 2**40), ("GiB", 2**30), ("MiB", 2**20), ("KiB", 2**10)):
        if count >= size:
            return f"{count / size:.3g} {unit}"
    return f"{count:.0f} B"


# -- the YAML text -------------------------------------------------------------


def _children(node: Any) -> list[Any]:
    value = getattr(node, "value", None)
    if isinstance(value, list):
        if value and isinstance(value[0], tuple):  # a mapping: (key, value) pairs
            return [item for pair in value for item in pair]
        return list(value)
    return []


def check_yaml_tree(root: Any, source: str) -> None:
    """Refuse a composed YAML document whose aliases expand beyond the limits.

    PyYAML composes an alias as a second reference to the anchored node, so
    the document is a graph whose expanded size can be exponential in its
    length. This walks it once, with the expanded size and depth of every
    node memoised, and stops at the first limit crossed.

    Raises:
        ConfigurationError: too many aliases, too large once expanded, too
            deep, or an alias inside its own anchor.
    """
    size: dict[int, int] = {}
    depth: dict[int, int] = {}
    state: dict[int, int] = {}  # 1: on the current path, 2: finished
    aliases = 0
    stack: list[tuple[Any, bool]] = [(root, False)]

    def where(node: Any) -> str:
        mark = getattr(node, "start_mark", None)
        return f"{source}:{mark.line + 1}:{mark.column + 1}" if mark is not None else source

    while stack:
        node, finished = stack.pop()
        key = id(node)
        if finished:
            children = _children(node)
            size[key] = 1 + sum(size[id(child)] for child in children)
            depth[key] = 1 + max((depth[id(child)] for child in children), default=0)
            state[key] = 2
            if size[key] > MAX_YAML_NODES:
                raise ConfigurationError(
                    where(node),
                    f"the YAML aliases expand to more than {MAX_YAML_NODES:,} nodes",
                    "write the repeated parts out or nest fewer aliases",
                )
            if depth[key] > MAX_YAML_DEPTH:
                raise ConfigurationError(
                    where(node),
                    f"the YAML is nested more than {MAX_YAML_DEPTH} levels deep",
                    "flatten it",
                )
            continue
        if state.get(key) == 2:
            aliases += 1
            if aliases > MAX_ALIASES:
                raise ConfigurationError(
                    where(node),
                    f"more than {MAX_ALIASES:,} YAML alias references",
                    "write the repeated parts out",
                )
            continue
        state[key] = 1
        stack.append((node, True))
        for child in _children(node):
            if state.get(id(child)) == 1:
                raise ConfigurationError(
                    where(child), "a YAML alias refers to its own anchor (a loop)", "remove it"
                )
            stack.append((child, False))


def check_yaml_depth(root: Any, source: str) -> None:
    """Refuse a composed YAML document nested deeper than the limit.

    For a document without anchors and aliases, where every node appears
    once and :func:`check_yaml_tree`'s bookkeeping is not needed.

    Raises:
        ConfigurationError: nested more than :data:`MAX_YAML_DEPTH` levels.
    """
    stack: list[tuple[Any, int]] = [(root, 1)]
    while stack:
        node, level = stack.pop()
        value = node.value
        if not isinstance(value, list) or not value:
            continue
        if level >= MAX_YAML_DEPTH:
            mark = node.start_mark
            raise ConfigurationError(
                f"{source}:{mark.line + 1}:{mark.column + 1}",
                f"the YAML is nested more than {MAX_YAML_DEPTH} levels deep",
                "flatten it",
            )
        for item in value:
            if isinstance(item, tuple):
                stack.append((item[0], level + 1))
                stack.append((item[1], level + 1))
            else:
                stack.append((item, level + 1))


def check_numbers(data: Any, path: str = "") -> None:
    """Refuse any number of magnitude above :data:`MAX_MAGNITUDE`, naming its field.

    Non-finite numbers are left to the schema, which refuses them with its
    own message. Booleans are not numbers.
    """
    stack: list[tuple[Any, str]] = [(data, path)]
    while stack:
        value, where = stack.pop()
        if isinstance(value, dict):
            for key, item in value.items():
                name = str(key)
                stack.append((item, f"{where}.{name}" if where else name))
        elif isinstance(value, list):
            for i, item in enumerate(value):
                stack.append((item, f"{where}[{i}]"))
        elif isinstance(value, (int, float)) and not isinstance(value, bool):
            try:
                magnitude = abs(float(value))
            except OverflowError:  # an integer too large for a float
                magnitude = math.inf
            if math.isfinite(magnitude) and magnitude <= MAX_MAGNITUDE:
                continue
            if isinstance(value, float) and not math.isfinite(value):
                continue  # the schema says "must be a finite number"
            if magnitude == math.inf:  # an integer beyond any float
                shown = f"an integer of {len(str(abs(value)))} digits"
            else:
                shown = f"{float(value):.3g}"
            raise ConfigurationError(
                where or "scenario",
                f"{shown} is beyond ±{MAX_MAGNITUDE:g}, the range of every number in a scenario",
                "use a number of physical size (SI units)",
            )


# -- the work ----------------------------------------------------------------------


def _log_floats(agents: Sequence[Any]) -> int:
    """Numbers logged per sample: every agent's series, its state and task point."""
    total = 0
    for agent in agents:
        n, m = int(agent.model.n), int(agent.model.m)
        r = n - int(agent.model.k)
        # q, p [n]; ν, p̃ [r]; τ [m]; H_d, V_d, branch, segment, residuals;
        # the state kept per sample in continuous mode [n + r]; a task point [3];
        # a cooperative variable (at most n).
        total += 2 * n + 2 * r + m + 6 + (n + r) + 3 + n
    return total


def check_budget(spec: Any, agents: Sequence[Any], options: Any, avoidance: Any = None) -> None:
    """Refuse a run whose steps or logs exceed the limits, naming the field.

    Args:
        spec: the validated :class:`~nhpbc.io.schema.ScenarioSpec`.
        agents: the built agents (their state sizes).
        options: the run's :class:`~nhpbc.simulation.SimulationOptions`.
        avoidance: the avoidance layer, if any (a distance log per pair).

    Raises:
        ConfigurationError: on ``control_rate`` / ``integrator.substeps`` for
            too many steps, on ``log_rate`` or ``duration`` for too large logs.
    """
    from ..simulation.simulator import log_rate_of

    duration = float(options.duration)
    if options.control_rate is not None:
        steps = duration * float(options.control_rate) * int(options.substeps)
        if steps > MAX_RK_STEPS:
            field = "integrator.substeps" if options.substeps > 1 else "control_rate"
            raise ConfigurationError(
                field,
                f"duration × control_rate × substeps = {steps:.3g} Runge–Kutta steps, above the "
                f"limit of {MAX_RK_STEPS:.0e}",
                "lower control_rate or substeps, or shorten duration",
            )
    rate = float(log_rate_of(options, len(agents)))
    samples = math.floor(duration * rate) + 2
    count = len(agents)
    pairs = count * (count - 1) // 2 if avoidance is not None else 0
    edges = len(getattr(getattr(spec, "graph", None), "edges", None) or ())
    floats = _log_floats(agents) + pairs + edges + 4
    size = 8.0 * samples * floats
    if size > MAX_LOG_BYTES:
        # Name what is out of proportion: a log rate above the default, else the duration.
        default = options.control_rate if options.control_rate is not None else 100.0
        given = spec.log_rate is not None and spec.log_rate > default
        field = "log_rate" if given else "duration"
        raise ConfigurationError(
            field,
            f"{samples:.3g} log samples of {count} agent(s) need about {human_bytes(size)} of "
            f"memory, above the limit of {human_bytes(MAX_LOG_BYTES)}",
            "lower log_rate or shorten duration",
        )


def start_state_problem(agents: Sequence[Any], options: Any) -> str | None:
    """Why the start state is already beyond the simulator's bounds, or None.

    The simulator stops a run whose coordinates exceed ``max_position`` or
    whose reduced velocities exceed ``max_velocity``; a start beyond them is
    a run that has diverged at t = 0.
    """
    for agent in agents:
        q = np.abs(np.asarray(agent.q0, dtype=float))
        nu = np.abs(np.asarray(agent.nu0, dtype=float))
        if q.size and float(np.max(q)) > options.max_position:
            return (
                f"{agent.name}: initial |q| = {float(np.max(q)):.3g} is beyond max_position "
                f"{options.max_position:g} at t = 0"
            )
        if nu.size and float(np.max(nu)) > options.max_velocity:
            return (
                f"{agent.name}: initial |ν| = {float(np.max(nu)):.3g} is beyond max_velocity "
                f"{options.max_velocity:g} at t = 0"
            )
    return None
