"""Sweep files: the schema, and the resolved sweep (base scenario, parameters, runs).

A sweep file names a ``base`` scenario (a file, relative to the sweep file,
or a scenario mapping written inline) and the ``parameters`` to vary, each
a path into the scenario (:mod:`nhpbc.sweeps.paths`) with ``values``, a
``range`` or a ``random`` interval; ``design`` says how they combine
(:mod:`nhpbc.sweeps.design`). Everything that can be checked without
simulating is checked when the file is read, and each refusal names its
field: the file's own size, aliases and numbers (:mod:`nhpbc.io.limits`),
the schema, the base scenario (which must be valid itself), every path
(against the base and the scenario schema), and the number of runs, which
is counted before a single run is made (at most
:data:`~nhpbc.io.limits.MAX_SWEEP_RUNS`). A value that makes a run's
scenario invalid is not an error of the sweep: that run's row says why.
"""

from __future__ import annotations

import copy
import hashlib
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, NamedTuple

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from ..exceptions import ConfigurationError, NotFound
from ..io import limits
from ..io.yaml_errors import prefixed, read_text_file, read_yaml_mapping, renamed, translate
from .design import Domain, design_points, run_count
from .paths import Step, concrete_paths, format_path, parse_path

#: Columns of every row besides the parameters and the metrics.
RESERVED_COLUMNS = ("run_id", "status", "exit_code", "wall_time_s", "error")

_FIX_SIZE = "split it into several sweeps, or use design: random or lhs with fewer samples"


class _Strict(BaseModel):
    # As the scenario schema: NaN, infinities, true for 1 and "2" for 2 are refused.
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False, strict=True)


class RangeSpec(_Strict):
    """``num`` evenly spaced values from ``start`` to ``stop``, both included."""

    start: float
    stop: float
    num: int = Field(ge=1, le=limits.MAX_SWEEP_RUNS, description="how many values")


class RandomSpec(_Strict):
    """An interval for design random or lhs."""

    uniform: list[float] = Field(min_length=2, max_length=2, description="[low, high]")

    @model_validator(mode="after")
    def _ordered(self) -> RandomSpec:
        low, high = self.uniform
        if not low < high:
            raise ValueError(f"uniform needs low < high, got [{low:g}, {high:g}]")
        return self


class ParameterSpec(_Strict):
    """One varied value: a path into the scenario and its values."""

    path: str = Field(min_length=1, description="e.g. agents[proposed].controller.Q_s")
    values: list[Any] | None = Field(
        None, min_length=1, max_length=limits.MAX_SWEEP_RUNS, description="the values, listed"
    )
    range: RangeSpec | None = None
    random: RandomSpec | None = None

    @model_validator(mode="after")
    def _one_domain(self) -> ParameterSpec:
        given = [k for k in ("values", "range", "random") if getattr(self, k) is not None]
        if len(given) != 1:
            shown = ", ".join(given) if given else "none of them"
            raise ValueError(f"give exactly one of values, range or random (got {shown})")
        return self


class SweepSpec(_Strict):
    """A sweep file."""

    name: str | None = Field(None, description="default: the file name without .yaml")
    description: str = ""
    base: str | dict[str, Any] = Field(
        description="the scenario: a file (relative to the sweep file) or a scenario mapping"
    )
    parameters: list[ParameterSpec] = Field(min_length=1)
    design: Literal["grid", "random", "lhs"] = "grid"
    samples: int | None = Field(
        None, ge=1, le=limits.MAX_SWEEP_RUNS, description="runs of design random or lhs"
    )
    seed: int = Field(0, ge=0, le=2**32 - 1, description="seed of design random or lhs")
    metrics: list[str] | None = Field(
        None, min_length=1, description="paths into summary.json, one column each"
    )
    timeout: float | None = Field(
        None, gt=0, le=limits.MAX_WALL_CLOCK, description="wall-clock limit of each run [s]"
    )


class Parameter(NamedTuple):
    """A resolved parameter: its column name, the places it writes and its domain."""

    column: str
    targets: list[list[Step]]
    domain: Domain


class Metric(NamedTuple):
    """A resolved metric: its column name and where it is read in summary.json."""

    column: str
    steps: list[Step]


class Task(NamedTuple):
    """One run: its id, parameter values, scenario mapping and what the worker needs."""

    run_id: str
    parameters: dict[str, Any]
    data: dict[str, Any]
    base_dir: str
    timeout: float | None
    keep_trajectories: bool = False


@dataclass
class Sweep:
    """A sweep file, read, checked and resolved against its base scenario."""

    name: str
    base: dict[str, Any]
    base_dir: Path
    parameters: list[Parameter]
    metrics: list[Metric]
    design: str
    samples: int | None
    seed: int
    timeout: float | None
    agent_names: list[str]
    source: str = "<mapping>"
    points: list[tuple[Any, ...]] = field(default_factory=list)

    @property
    def columns(self) -> list[str]:
        """The table's columns, in order."""
        names = [p.column for p in self.parameters]
        metrics = [m.column for m in self.metrics if m.column not in RESERVED_COLUMNS]
        return ["run_id", *names, "status", "exit_code", *metrics, "wall_time_s", "error"]

    def scenario_data(self, point: tuple[Any, ...]) -> dict[str, Any]:
        """The base scenario with the values of ``point`` written in."""
        from .paths import set_value

        data = copy.deepcopy(self.base)
        for parameter, value in zip(self.parameters, point, strict=True):
            for target in parameter.targets:
                set_value(data, target, copy.deepcopy(value))
        return data

    def tasks(self, keep_trajectories: bool = False) -> list[Task]:
        """One task per point of the design; points that give the same scenario run once."""
        tasks: dict[str, Task] = {}
        for point in self.points:
            data = self.scenario_data(point)
            run_id = scenario_hash(data, self.base_dir)
            values = {p.column: v for p, v in zip(self.parameters, point, strict=True)}
            tasks.setdefault(
                run_id,
                Task(run_id, values, data, str(self.base_dir), self.timeout, keep_trajectories),
            )
        return list(tasks.values())

    def describe(self) -> dict[str, Any]:
        """What identifies the sweep in its folder (sweep.json)."""
        return {
            "name": self.name,
            "source": self.source,
            "parameters": [p.column for p in self.parameters],
            "metrics": [m.column for m in self.metrics],
            "columns": self.columns,
            "design": self.design,
            "runs": len(self.points),
            "agents": self.agent_names,
            "goals": {name: _goal(self.base, name) for name in self.agent_names},
        }


def _goal(base: dict[str, Any], name: str) -> list[float] | None:
    """The goal position ``controller.goal.s`` of an agent of the base scenario, if it has one."""
    for agent in base.get("agents") or []:
        if isinstance(agent, dict) and agent.get("name") == name:
            goal = (agent.get("controller") or {}).get("goal") or {}
            s = goal.get("s") if isinstance(goal, dict) else None
            return list(s) if isinstance(s, list) else None
    return None


def scenario_hash(data: dict[str, Any], base_dir: Path | str) -> str:
    """Id of a run: 16 hex digits of the SHA-256 of its resolved scenario and folder."""
    text = json.dumps([data, str(base_dir)], sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()[:16]


def load_sweep(source: str | Path | dict[str, Any], base_dir: str | Path | None = None) -> Sweep:
    """Read and resolve a sweep file (or a sweep mapping, relative to ``base_dir``).

    Raises:
        ConfigurationError: naming the field of the sweep file (or of its
            base scenario) and the fix.
    """
    if isinstance(source, dict):
        data, folder, shown, stem = source, Path(base_dir or Path.cwd()), "<mapping>", "sweep"
    else:
        path = Path(source)
        if not path.is_file():
            raise renamed(NotFound("sweep", "file", str(path)), fix="check the path")
        text = read_text_file(
            path, str(path), limits.MAX_FILE_BYTES, "a sweep file is a few kilobytes"
        )
        data = read_yaml_mapping(text, str(path), "a sweep file", "base, parameters, ...")
        folder, shown, stem = path.parent, str(path), path.stem
    limits.check_numbers(data)
    try:
        spec = SweepSpec.model_validate(data)
    except ValidationError as error:
        raise translate(error) from None
    base, scenario_dir = _read_base(spec.base, folder)
    from ..io.scenario import scenario_from_dict

    try:
        scenario = scenario_from_dict(copy.deepcopy(base), scenario_dir)
    except ConfigurationError as error:
        raise prefixed(error, "base") from None
    names = [agent.name for agent in scenario.agents]
    parameters = _parameters(spec, base, scenario.spec)
    count = run_count(spec.design, [p.domain for p in parameters], spec.samples)
    if count > limits.MAX_SWEEP_RUNS:
        where = "parameters" if spec.design == "grid" else "samples"
        raise ConfigurationError(
            where,
            f"the sweep has {count:,} runs, above the limit of {limits.MAX_SWEEP_RUNS:,}",
            _FIX_SIZE,
        )
    sweep = Sweep(
        name=limits.check_name(spec.name) if spec.name else _safe_stem(stem),
        base=base,
        base_dir=Path(scenario_dir).resolve(),
        parameters=parameters,
        metrics=_metrics(spec.metrics, base, names),
        design=spec.design,
        samples=spec.samples,
        seed=spec.seed,
        timeout=spec.timeout,
        agent_names=names,
        source=shown,
    )
    sweep.points = design_points(
        spec.design, [p.domain for p in parameters], spec.samples, spec.seed
    )
    return sweep


def _safe_stem(stem: str) -> str:
    try:
        return limits.check_name(stem)
    except ValueError:
        return "sweep"


def _read_base(base: str | dict[str, Any], folder: Path) -> tuple[dict[str, Any], Path]:
    if isinstance(base, dict):
        return base, folder
    path = Path(base) if Path(base).is_absolute() else folder / base
    if not path.is_file():
        raise renamed(
            NotFound("base", "file", str(path)),
            fix="a relative path starts at the folder of the sweep file",
        )
    text = read_text_file(path, "base", limits.MAX_FILE_BYTES, "a scenario is a few kilobytes")
    data = read_yaml_mapping(text, str(path), "a scenario", "name, duration, agents, ...")
    return data, path.parent


def _parameters(spec: SweepSpec, base: dict[str, Any], scenario_spec: Any) -> list[Parameter]:
    parameters: list[Parameter] = []
    seen: dict[str, int] = {}
    for i, item in enumerate(spec.parameters):
        field_name = f"parameters[{i}].path"
        steps = parse_path(item.path, field_name)
        targets = concrete_paths(base, steps, field_name, item.path)
        for target in targets:
            _check_schema_key(scenario_spec, target, field_name, item.path)
            key = format_path(target)
            if key in seen:
                raise ConfigurationError(
                    field_name,
                    f"'{item.path}' writes {key}, which parameters[{seen[key]}] writes too",
                    "vary each value in one parameter",
                )
            seen[key] = i
        if item.values is not None:
            domain = Domain(values=list(item.values))
        elif item.range is not None:
            r = item.range
            # Rounded to 12 digits: 1.2, not linspace's 1.2000000000000002, in the table.
            points = np.linspace(r.start, r.stop, r.num)
            domain = Domain(values=[float(v) for v in np.round(points, 12)])
        else:
            assert item.random is not None  # one of the three (checked by the schema)
            if spec.design == "grid":
                raise ConfigurationError(
                    f"parameters[{i}].random",
                    "design grid needs a list of values (values or range)",
                    "use design: random or lhs with samples, or give values or a range",
                )
            domain = Domain(low=item.random.uniform[0], high=item.random.uniform[1])
        parameters.append(Parameter(item.path, targets, domain))
    if spec.design == "grid" and spec.samples is not None:
        raise ConfigurationError(
            "samples", "applies to design random and lhs only", "remove it, or set design"
        )
    if spec.design != "grid" and spec.samples is None:
        raise ConfigurationError("samples", f"required with design: {spec.design}", "add it")
    return parameters


def _check_schema_key(scenario_spec: Any, target: list[Step], field_name: str, text: str) -> None:
    """Refuse a last key that the scenario schema does not have at that place."""
    node = scenario_spec
    for step in target[:-1]:
        if isinstance(node, BaseModel) and step.kind == "key":
            node = getattr(node, str(step.value), None)
        elif step.kind == "name" and isinstance(node, (list, tuple)):
            node = next((a for a in node if getattr(a, "name", None) == step.value), None)
        elif step.kind == "index" and isinstance(node, (list, tuple)):
            node = node[int(step.value)]  # type: ignore[arg-type]
        else:
            return  # below a plain mapping or a value: the schema judges the run
    last = target[-1]
    if isinstance(node, BaseModel) and last.kind == "key":
        allowed = list(type(node).model_fields)
        if str(last.value) not in allowed:
            import difflib

            close = difflib.get_close_matches(str(last.value), allowed, n=1, cutoff=0.5)
            where = format_path(target[:-1]) or "the scenario"
            nearest = f"nearest: '{close[0]}'; " if close else ""
            raise ConfigurationError(
                field_name,
                f"'{text}': {where} has no key '{last.value}' in the scenario schema",
                f"{nearest}keys there: {', '.join(allowed)}",
            )


def _metrics(paths: list[str] | None, base: dict[str, Any], names: list[str]) -> list[Metric]:
    if paths is None:
        paths = ["agents[*].status", "agents[*].position_error", "agents[*].settling_time"]
        if base.get("avoidance") is not None:
            paths.append("avoidance.min_distance.distance")
        if base.get("graph") is not None:
            paths.append("team.consensus")
    metrics: list[Metric] = []
    for i, text in enumerate(paths):
        field_name = f"metrics[{i}]"
        steps = parse_path(text, field_name)
        expanded: list[list[Step]] = [[]]
        for k, step in enumerate(steps):
            if step.kind != "all":
                expanded = [[*e, step] for e in expanded]
                continue
            if k != 1 or steps[0] != Step("key", "agents"):
                raise ConfigurationError(
                    field_name,
                    f"'{text}': [*] in a metric may only select agents (agents[*]...)",
                    "name the entry, e.g. edges[a->b].final_error",
                )
            expanded = [[*e, Step("name", n)] for e in expanded for n in names]
        for concrete in expanded:
            metrics.append(Metric(format_path(concrete), concrete))
    columns = [m.column for m in metrics]
    duplicate = next((c for i, c in enumerate(columns) if c in columns[:i]), None)
    if duplicate is not None:
        raise ConfigurationError("metrics", f"'{duplicate}' is listed twice", "list it once")
    return metrics
