"""YAML reading and pydantic error translation for scenario files.

A key given twice is an error (PyYAML silently keeps the last one), and the
first pydantic error becomes one :class:`~nhpbc.exceptions.ConfigurationError`
whose field is a YAML path such as ``agents[0].controller.Q_s``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml
from pydantic import ValidationError

from ..exceptions import ConfigurationError, NotFound


def _discriminator_tags() -> tuple[str, ...]:
    """The ``type`` tags of every discriminated union of the schema (read from the schema).

    Pydantic inserts the tag of the union member it validated into an error
    path (``agents.0.model.urdf_wheeled.mass``); the YAML path leaves it out.
    """
    from typing import Annotated, get_args, get_origin

    from pydantic.fields import FieldInfo

    from . import schema

    tags: list[str] = []
    for value in vars(schema).values():
        args = get_args(value)
        if get_origin(value) is not Annotated:
            continue
        fields = [a for a in args[1:] if isinstance(a, FieldInfo) and a.discriminator]
        if not fields:
            continue
        for member in get_args(args[0]):
            tags.extend(get_args(member.model_fields[str(fields[0].discriminator)].annotation))
    return tuple(dict.fromkeys(tags))


#: Discriminator tags pydantic inserts in error paths (model and controller types).
DISCRIMINATOR_TAGS = _discriminator_tags()


#: libyaml's parser when PyYAML was built with it (several times faster on
#: large teams), else the pure-Python one; both report line and column.
_SafeLoader: type = getattr(yaml, "CSafeLoader", yaml.SafeLoader)


class UniqueKeyLoader(_SafeLoader):  # type: ignore[misc, valid-type]
    """SafeLoader that refuses a key given twice in one mapping (PyYAML keeps the last)."""

    def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> dict[Any, Any]:
        """Build a mapping, refusing duplicate keys."""
        seen: set[Any] = set()
        for key_node, _ in node.value:
            if key_node.tag == "tag:yaml.org,2002:merge":
                continue  # '<<: *anchor' may be overridden by later keys
            key = self.construct_object(key_node, deep=True)  # type: ignore[no-untyped-call]
            try:
                duplicate = key in seen
                seen.add(key)
            except TypeError:
                continue  # unhashable key: the base class reports it
            if duplicate:
                raise yaml.constructor.ConstructorError(
                    "while constructing a mapping",
                    node.start_mark,
                    f"duplicate key '{key}'",
                    key_node.start_mark,
                )
        return super().construct_mapping(node, deep=deep)


def read_yaml(text: str, source: str = "<string>") -> Any:
    """Parse one YAML document safely: no tags beyond plain data, no duplicate keys.

    The document is composed first and its aliases bounded
    (:func:`nhpbc.io.limits.check_yaml_tree`) before anything is built, so an
    alias bomb is refused in milliseconds.

    Raises:
        yaml.YAMLError: the text is not valid YAML.
        ConfigurationError: the aliases expand beyond the limits.
    """
    from .limits import check_yaml_depth, check_yaml_tree

    loader = UniqueKeyLoader(text)
    try:
        node = loader.get_single_node()
        if node is None:
            return None
        if "&" in text or "*" in text:
            check_yaml_tree(node, source)  # aliases: bound what they expand to
        else:
            check_yaml_depth(node, source)  # no alias: the tree is as large as the text
        return loader.construct_document(node)
    finally:
        loader.dispose()


def read_yaml_mapping(text: str, source: str, what: str, keys: str) -> dict[Any, Any]:
    """Parse ``text`` with :func:`read_yaml`; it must be a mapping (``what``, of ``keys``).

    Raises:
        ConfigurationError: malformed YAML (with line and column), aliases
            beyond the limits, or a document that is not a mapping.
    """
    try:
        data = read_yaml(text, source)  # a SafeLoader with bounded aliases
    except yaml.YAMLError as error:
        mark = getattr(error, "problem_mark", None)
        where = f"{source}:{mark.line + 1}:{mark.column + 1}" if mark else source
        problem = getattr(error, "problem", None) or str(error)
        raise ConfigurationError(
            where, f"malformed YAML: {problem}", "fix the YAML syntax"
        ) from error
    if not isinstance(data, dict):
        raise ConfigurationError(source, f"{what} must be a YAML mapping ({keys})")
    return data


def read_text_file(path: Path, field: str, max_bytes: int, hint: str) -> str:
    """The UTF-8 text of a small input file, refused beyond ``max_bytes`` (``hint`` says why)."""
    from .limits import human_bytes

    try:
        with open(path, "rb") as stream:
            raw = stream.read(max_bytes + 1)
        if len(raw) > max_bytes:
            raise ConfigurationError(
                field, f"the file is larger than {human_bytes(max_bytes)}", hint
            )
        return raw.decode("utf-8")
    except (OSError, UnicodeDecodeError) as error:
        raise ConfigurationError(field, f"cannot read the file: {error}") from error


#: Labels pydantic puts in an error path for the members of a plain union.
_UNION_MEMBERS = {
    "float": "a number",
    "list[float]": "a list of numbers (the diagonal)",
    "list[list[float]]": "a list of rows (the full matrix)",
    "bool": "true/false",
    "StallEscapeSpec": "a mapping of its settings",
    "LimitsSpec": "a mapping of effort, velocity and knee",
}


def _yaml_path(loc: tuple[int | str, ...], root: bool = False) -> tuple[str, str | None]:
    """Pydantic error location → (YAML path, union member the error is about).

    An error inside the mapping member of a union (a key of ``stall_escape``)
    keeps its full path unless ``root`` is set.
    """
    parts: list[str] = []
    for i, item in enumerate(loc):
        if isinstance(item, int):
            parts[-1:] = [f"{parts[-1]}[{item}]"] if parts else [f"[{item}]"]
        elif item in DISCRIMINATOR_TAGS:
            continue  # discriminator tags pydantic inserts in the path
        elif item in _UNION_MEMBERS or "[" in item:
            if item.endswith("Spec") and i < len(loc) - 1 and not root:
                continue
            return ".".join(parts) or "scenario", item
        else:
            parts.append(str(item))
    return ".".join(parts) or "scenario", None


def _shown(value: Any) -> str:
    if isinstance(value, bool) or value is None:  # as the YAML file spells them
        return {True: "true", False: "false", None: "null"}[value]
    text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."


def _problem(first: dict[str, Any]) -> tuple[str, str]:
    """(problem, fix) of one pydantic error, in the words of the other errors."""
    kind, ctx, got = first["type"], first.get("ctx", {}), first.get("input")
    if kind == "missing":
        return "required key is missing", "add it"
    if kind in ("greater_than", "greater_than_equal"):
        bound = f"{ctx.get('gt', ctx.get('ge')):g}"
        sign = ">" if kind == "greater_than" else "≥"
        positive = kind == "greater_than" and bound == "0"
        fix = "give a positive number" if positive else f"give a number {sign} {bound}"
        return f"must be {sign} {bound}, got {_shown(got)}", fix
    if kind in ("less_than", "less_than_equal"):
        bound = f"{ctx.get('lt', ctx.get('le')):g}"
        sign = "<" if kind == "less_than" else "≤"
        return f"must be {sign} {bound}, got {_shown(got)}", f"give a number {sign} {bound}"
    if kind == "bool_type":
        return f"must be true or false, got {_shown(got)}", ""
    if kind == "finite_number":
        return f"must be a finite number, got {_shown(got)}", "use finite numbers"
    if kind in ("float_type", "float_parsing", "int_type", "int_parsing", "int_from_float"):
        wanted = "an integer" if kind.startswith("int") else "a number"
        fix = "write the number without quotes" if isinstance(got, str) else ""
        if isinstance(got, bool):
            fix = "true and false are not numbers"
        return f"must be {wanted}, got {_shown(got)}", fix
    if kind in ("list_type", "too_short"):
        if kind == "list_type":
            return f"must be a list, got {_shown(got)}", ""
        least, length = ctx.get("min_length", 1), ctx.get("actual_length", 0)
        return f"needs at least {least} item(s), got {length}", ""
    if kind in ("string_type", "string_too_short"):
        if kind == "string_type":
            return f"must be a string, got {_shown(got)}", "put it in quotes"
        return "must not be empty", ""
    if kind in ("model_type", "model_attributes_type", "dict_type"):
        return f"must be a mapping (key: value), got {_shown(got)}", ""
    if kind == "literal_error":
        return f"unknown value {_shown(got)}", f"use {ctx.get('expected', '')}"
    if kind == "value_error":
        return str(first["msg"]).removeprefix("Value error, "), ""
    return str(first["msg"]), ""


def translate(error: ValidationError) -> ConfigurationError:
    """First pydantic error → ConfigurationError with a YAML-style path."""
    errors = error.errors()
    first = errors[0]
    field, member = _yaml_path(first["loc"])
    kind = first["type"]
    fields = {_yaml_path(item["loc"], root=True)[0] for item in errors}
    count = len(fields)
    more = f" (and {count - 1} more problem{'s' if count > 2 else ''})" if count > 1 else ""
    if kind == "extra_forbidden":
        return ConfigurationError(field, "unknown key" + more, "remove it or check its spelling")
    if kind == "union_tag_invalid":
        context = first.get("ctx", {})
        return NotFound(
            field + ".type",
            "type",
            str(context.get("tag", "?")),
            [tag.strip(" '") for tag in str(context.get("expected_tags", "")).split(",")],
        )
    if kind == "union_tag_not_found":
        return ConfigurationError(field + ".type", "required key is missing", "add it")
    if member is not None:
        # A plain union (a gain, stall_escape): say what the value may be.
        mine = [item for item in errors if _yaml_path(item["loc"])[0] == field]
        if any(item["type"] == "finite_number" for item in mine):
            problem = "contains a non-finite value" + more
            return ConfigurationError(field, problem, "use finite numbers")
        members = [m for m in dict.fromkeys(_yaml_path(item["loc"])[1] for item in mine) if m]
        words = [_UNION_MEMBERS.get(m, m) for m in members]
        allowed = words[0] if len(words) == 1 else ", ".join(words[:-1]) + " or " + words[-1]
        value = next(
            (item["input"] for item in errors if item["loc"][-1] == member), first["input"]
        )
        return ConfigurationError(field, f"must be {allowed}, got {_shown(value)}" + more)
    problem, fix = _problem(dict(first))
    return ConfigurationError(field, problem + more, fix)


def renamed(
    error: ConfigurationError, field: str | None = None, fix: str | None = None
) -> ConfigurationError:
    """``error`` with another field or fix, keeping its class (e.g. NotInPcdClass)."""
    new = error.__class__.__new__(error.__class__)
    new.__dict__.update(error.__dict__)
    field = error.field if field is None else field
    ConfigurationError.__init__(new, field, error.problem, error.fix if fix is None else fix)
    return new


def prefixed(error: ConfigurationError, prefix: str) -> ConfigurationError:
    """``error`` with its field put below ``prefix`` (unless already a full path)."""
    field = error.field
    if field.startswith("agents["):
        return error  # already a full YAML path: keep the message as it is (e.g. a caret line)
    return renamed(error, f"{prefix}.{field}" if field else prefix)
