"""Generate the scenario-schema page from the pydantic models of ``nhpbc.io.schema``.

The page has one table per model reachable from :class:`ScenarioSpec`, in the
order a reader meets them in a YAML file (depth first), with every field's
type, default, constraints and description. ``docs/hooks.py`` adds the page to
the build as ``yaml_schema.md``; ``tests/test_docs.py`` imports this module
directly, so it needs neither mkdocs nor a build.

Run ``python docs/gen_yaml_reference.py`` to print the page.
"""

from __future__ import annotations

import types
import typing
from dataclasses import dataclass

import annotated_types
from pydantic import BaseModel
from pydantic.fields import FieldInfo
from pydantic_core import PydanticUndefined

from nhpbc.io import schema

#: Where the generated page lives, relative to docs/.
PAGE = "yaml_schema.md"

# A gain, as the schema spells it: scalar (times I), vector (diagonal) or matrix.
_GAIN = float | list[float] | list[list[float]]

_INTRO = """\
# Scenario schema (generated)

This page is generated at build time from the pydantic models in
`nhpbc/io/schema.py`, so it always matches the code. It lists every key the
loader accepts, with its type, default and constraints. Units, sizes, which
controller goes with which model and worked examples are in the hand-written
[scenario file reference](yaml_reference.md).

Reading the tables:

- *gain*: a number (that multiple of I), a list (the diagonal) or a list of
  equal-length rows (the full matrix); see
  [gains and matrices](yaml_reference.md#gains-and-matrices).
- *required*: the key has no default and must be given.
- Constraints such as `> 0` or `2 items` are checked when the file is read;
  sizes that depend on the model (n, m, k, p, ℓ) are checked when the
  scenario is built.
- Unknown keys are errors at every level, and NaN or infinity is refused.
"""


#: Where the hand-written reference explains each model (anchors in yaml_reference.md).
#: The strict build checks these anchors; a model missing here gets no link.
EXPLAINED_IN = {
    "ScenarioSpec": "top-level",
    "IntegratorSpec": "integrator",
    "TolerancesSpec": "tolerances",
    "AgentSpec": "agentsi",
    "InitialSpec": "agentsi",
    "DifferentialDriveSpec": "type-differential_drive",
    "KnifeEdgeSpec": "type-knife_edge",
    "UrdfModelSpec": "type-urdf-fully-actuated-robot-from-urdf",
    "WorldSpec": "type-urdf-fully-actuated-robot-from-urdf",
    "UrdfWheeledSpec": "type-urdf_wheeled-wheeled-base-from-urdf",
    "DeclaredConstraintSpec": "type-urdf_wheeled-wheeled-base-from-urdf",
    "CoordinateSplitSpec": "type-urdf_wheeled-wheeled-base-from-urdf",
    "WheeledOverridesSpec": "type-urdf_wheeled-wheeled-base-from-urdf",
    "PvtolSpec": "type-pvtol-planar-vtol-aircraft-underactuated",
    "CartPendulumSpec": "type-cart_pendulum-underactuated",
    "PointMassSpec": "type-point_mass",
    "PassiveControllerSpec": "type-passive",
    "PcdControllerSpec": "type-pcd_ida_pbc-the-proposed-law",
    "GoalSpec": "type-pcd_ida_pbc-the-proposed-law",
    "BranchSwitchSpec": "type-pcd_ida_pbc-the-proposed-law",
    "StallEscapeSpec": "type-pcd_ida_pbc-the-proposed-law",
    "LimitsSpec": "models",
    "PbscControllerSpec": "type-pbsc-baseline-a-reconstruction",
    "PbscGoalSpec": "type-pbsc-baseline-a-reconstruction",
    "PbscSwitchingSpec": "type-pbsc-baseline-a-reconstruction",
    "ManipulatorControllerSpec": "type-ida_pbc-fully-actuated-robots-from-urdf",
    "ManipulatorGoalSpec": "type-ida_pbc-fully-actuated-robots-from-urdf",
    "RPassiveControllerSpec": "type-r_passive-team-arms-after-de-groot-et-al-2023",
    "SingularityPushSpec": "type-r_passive-team-arms-after-de-groot-et-al-2023",
    "PvtolControllerSpec": "type-pvtol_ida_pbc",
    "PvtolGoalSpec": "type-pvtol_ida_pbc",
    "CartPendulumControllerSpec": "type-cart_pendulum_ida_pbc",
    "CartPendulumGoalSpec": "type-cart_pendulum_ida_pbc",
    "CooperativeSpec": "agentsicooperative",
    "GraphSpec": "graph-teams",
    "EdgeSpec": "graphedgesi",
    "TopologySpec": "graphtopologiesi",
    "LeaderSpec": "graphleadersi",
    "AvoidanceSpec": "avoidance-collision-avoidance",
    "VelocityDependentSpec": "avoidance-collision-avoidance",
    "AvoidanceAgentSpec": "avoidance-collision-avoidance",
    "CirculationSpec": "avoidance-collision-avoidance",
    "ReciprocalSpec": "avoidance-collision-avoidance",
    "GeometrySpec": "avoidance-collision-avoidance",
    "NetworkSpec": "network-delays-loss-failures",
    "EdgeNetworkSpec": "network-delays-loss-failures",
    "LinkNetworkSpec": "network-delays-loss-failures",
    "AgentFailureSpec": "network-delays-loss-failures",
    "EdgeFailureSpec": "network-delays-loss-failures",
}


@dataclass(frozen=True)
class _Section:
    """One model of the schema and the YAML paths where it appears."""

    model: type[BaseModel]
    paths: list[str]


def _is_model(tp: object) -> bool:
    return isinstance(tp, type) and issubclass(tp, BaseModel)


def _union_args(tp: object) -> tuple[object, ...] | None:
    if typing.get_origin(tp) in (typing.Union, types.UnionType):
        return typing.get_args(tp)
    return None


def _strip_annotated(tp: object) -> object:
    while typing.get_origin(tp) is typing.Annotated:
        tp = typing.get_args(tp)[0]
    return tp


def _anchor(model: type[BaseModel]) -> str:
    return model.__name__.lower()


def _discriminator(model: type[BaseModel]) -> str | None:
    """The ``type:`` value of a model in a discriminated union, if it has one."""
    field = model.model_fields.get("type")
    if field is None:
        return None
    args = typing.get_args(field.annotation)
    if typing.get_origin(field.annotation) is typing.Literal and len(args) == 1:
        return str(args[0])
    return None


def format_type(tp: object) -> str:
    """Markdown for a field's type; nested models link to their section."""
    tp = _strip_annotated(tp)
    if tp == _GAIN:
        return "gain"
    args = _union_args(tp)
    if args is not None:
        if set(args) >= set(typing.get_args(_GAIN)) and tp != _GAIN:
            rest = [a for a in args if a not in typing.get_args(_GAIN)]
            return " or ".join(["gain", *(format_type(a) for a in rest)])
        return " or ".join(format_type(a) for a in args)
    if tp is type(None):
        return "null"
    if _is_model(tp):
        return f"[{tp.__name__}](#{_anchor(tp)})"  # type: ignore[union-attr]
    origin = typing.get_origin(tp)
    if origin is typing.Literal:
        values = typing.get_args(tp)
        choices = ", ".join(f"`{value}`" for value in values)
        return choices if len(values) == 1 else f"one of {choices}"
    if origin is list:
        (item,) = typing.get_args(tp)
        return f"list of {format_type(item)}"
    if origin is dict:
        key, value = typing.get_args(tp)
        return f"mapping {format_type(key)} → {format_type(value)}"
    names = {float: "float", int: "int", str: "string", bool: "bool"}
    return names.get(tp, getattr(tp, "__name__", str(tp)))  # type: ignore[call-overload]


def format_default(field: FieldInfo) -> str:
    """Markdown for a field's default (``required`` when there is none)."""
    if field.default_factory is not None:
        value = field.default_factory()  # type: ignore[call-arg]
    elif field.default is PydanticUndefined:
        return "required"
    else:
        value = field.default
    if isinstance(value, BaseModel):
        return "all defaults"
    return f"`{_yaml_value(value)}`"


def _yaml_value(value: object) -> str:
    # Written as YAML would want it: PyYAML reads 1e-09 as a string, 1.0e-9 as a float.
    if value is None:
        return "null"
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, float):
        if value != 0 and (abs(value) < 1e-3 or abs(value) >= 1e5):
            mantissa, exponent = f"{value:.1e}".split("e")
            return f"{mantissa}e{int(exponent)}"
        return repr(value)
    if isinstance(value, str):
        return f'"{value}"' if value == "" else value
    if isinstance(value, list):
        return "[" + ", ".join(_yaml_value(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{k}: {_yaml_value(v)}" for k, v in value.items()) + "}"
    return str(value)


def _bound(value: object) -> str:
    """A bound as a reader writes it: 0, 3.1416, 1e-13, 1e+06 (not 1000000.0)."""
    return f"{value:g}" if isinstance(value, float) else str(value)


def format_constraints(field: FieldInfo) -> str:
    """Markdown for the bounds and lengths pydantic checks on a field."""
    if _strip_annotated(field.annotation) is str:
        minimum = [m.min_length for m in field.metadata if isinstance(m, annotated_types.MinLen)]
        return "non-empty" if minimum and minimum[0] > 0 else ""
    words = []
    for item in field.metadata:
        if isinstance(item, annotated_types.Gt):
            words.append(f"> {_bound(item.gt)}")
        elif isinstance(item, annotated_types.Ge):
            words.append(f"≥ {_bound(item.ge)}")
        elif isinstance(item, annotated_types.Lt):
            words.append(f"< {_bound(item.lt)}")
        elif isinstance(item, annotated_types.Le):
            words.append(f"≤ {_bound(item.le)}")
        elif isinstance(item, annotated_types.MinLen) and item.min_length > 0:
            words.append(f"at least {item.min_length} items")
        elif isinstance(item, annotated_types.MaxLen):
            words.append(f"at most {item.max_length} items")
    # Exact lengths read better as one word.
    low = next(
        (m.min_length for m in field.metadata if isinstance(m, annotated_types.MinLen)), None
    )
    high = next(
        (m.max_length for m in field.metadata if isinstance(m, annotated_types.MaxLen)), None
    )
    if low is not None and low == high:
        words = [w for w in words if "items" not in w] + [f"exactly {low} items"]
    return ", ".join(words)


def _nested_models(tp: object) -> list[type[BaseModel]]:
    tp = _strip_annotated(tp)
    if _is_model(tp):
        return [tp]  # type: ignore[list-item]
    found: list[type[BaseModel]] = []
    for arg in typing.get_args(tp):
        if not isinstance(arg, (str, int, float, bool)):
            found.extend(_nested_models(arg))
    return found


def collect_sections(root: type[BaseModel] = schema.ScenarioSpec) -> list[_Section]:
    """Every model reachable from ``root``, depth first, with its YAML paths."""
    sections: dict[type[BaseModel], _Section] = {}

    def visit(model: type[BaseModel], path: str) -> None:
        if model in sections:
            sections[model].paths.append(path)
            return
        sections[model] = _Section(model, [path])
        for name, field in model.model_fields.items():
            nested = _nested_models(field.annotation)
            many = len(nested) > 1
            container = typing.get_origin(_strip_annotated(field.annotation))
            name = field.alias or name
            key = f"{path}.{name}" if path else name
            if container is list:
                key += "[i]"
            elif container is dict:
                key += ".<name>"
            for child in nested:
                tag = _discriminator(child)
                visit(child, f"{key} (type: {tag})" if many and tag else key)

    visit(root, "")
    return list(sections.values())


def _cell(text: str) -> str:
    return " ".join(text.replace("|", "\\|").split())


def render_section(section: _Section) -> str:
    """The heading, docstring, paths and field table of one model."""
    model = section.model
    lines = [f"## {model.__name__}", ""]
    doc = (model.__doc__ or "").strip()
    if doc:
        lines += [doc, ""]
    paths = [p for p in section.paths if p]
    where = ", ".join(f"`{p}`" for p in paths) if paths else "the top level of the file"
    lines.append(f"Where: {where}.")
    anchor = EXPLAINED_IN.get(model.__name__)
    if anchor is not None:
        lines[-1] += f" Explained in the [scenario file reference](yaml_reference.md#{anchor})."
    lines += ["", "| Key | Type | Default | Constraints | Description |", "|---|---|---|---|---|"]
    for name, field in model.model_fields.items():
        row = [
            f"`{field.alias or name}`",  # the YAML key (`lambda` for lambda_)
            format_type(field.annotation),
            format_default(field),
            format_constraints(field),
            field.description or "",
        ]
        lines.append("| " + " | ".join(_cell(c) for c in row) + " |")
    return "\n".join(lines) + "\n"


def render_page() -> str:
    """The whole generated page, as markdown."""
    sections = collect_sections()
    contents = " · ".join(f"[{s.model.__name__}](#{_anchor(s.model)})" for s in sections)
    parts = [_INTRO, f"Models: {contents}\n"]
    parts += [render_section(s) for s in sections]
    return "\n".join(parts)


if __name__ == "__main__":
    print(render_page())
