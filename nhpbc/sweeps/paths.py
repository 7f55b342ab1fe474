"""Paths into a scenario or a summary, e.g. ``agents[*].initial.q[2]``.

A path is a dotted list of keys, each followed by selectors in brackets:

- ``[name]`` picks the agent of that name from the ``agents`` list of a
  scenario (or the entry of that name in a mapping such as a summary's
  ``agents``);
- ``[*]`` picks every item of a list or a mapping (every agent);
- ``[i]`` picks item ``i`` of any other list (``q[2]``: the heading).

:func:`concrete_paths` expands ``[*]`` and checks the path against a
scenario mapping: every key on the way must exist, except the last one,
which may be a key the scenario leaves at its default (the schema then
judges it). :func:`set_value` writes a value at a concrete path and
:func:`get_value` reads one from a summary (None when absent).
"""

from __future__ import annotations

import difflib
import re
from typing import Any, NamedTuple

from ..exceptions import ConfigurationError

_STEP = re.compile(r"([A-Za-z_][A-Za-z0-9_]*)((?:\[[^\[\]]*\])*)")
_SELECTOR = re.compile(r"\[([^\[\]]*)\]")

#: Longest path accepted [characters].
MAX_PATH_LENGTH = 300


class Step(NamedTuple):
    """One step of a path: a mapping key, a name, every item, or a list index."""

    kind: str  # "key", "name", "all", "index"
    value: str | int | None = None


def parse_path(text: str, field: str) -> list[Step]:
    """Steps of ``text``; a malformed path is a ConfigurationError on ``field``."""
    if not isinstance(text, str) or not text or len(text) > MAX_PATH_LENGTH:
        raise ConfigurationError(
            field,
            f"must be a path of 1 to {MAX_PATH_LENGTH} characters, got {str(text)[:40]!r}",
            "write e.g. agents[proposed].controller.Q_s",
        )
    steps: list[Step] = []
    for part in text.split("."):
        match = _STEP.fullmatch(part)
        if match is None:
            raise ConfigurationError(
                field,
                f"'{text}' is not a path: cannot read '{part}'",
                "write keys separated by dots, each with optional [name], [*] or [index], "
                "e.g. agents[*].initial.q[2]",
            )
        steps.append(Step("key", match.group(1)))
        for selector in _SELECTOR.findall(match.group(2)):
            selector = selector.strip()
            if selector == "*":
                steps.append(Step("all"))
            elif re.fullmatch(r"\d+", selector):
                steps.append(Step("index", int(selector)))
            elif selector:
                steps.append(Step("name", selector))
            else:
                raise ConfigurationError(
                    field, f"'{text}' has an empty selector []", "write [name], [*] or [index]"
                )
    return steps


def format_path(steps: list[Step]) -> str:
    """The text of a path (the inverse of :func:`parse_path`)."""
    text = ""
    for step in steps:
        if step.kind == "key":
            text += f".{step.value}" if text else str(step.value)
        elif step.kind == "all":
            text += "[*]"
        else:
            text += f"[{step.value}]"
    return text


def _is_agent_list(node: Any) -> bool:
    return isinstance(node, list) and all(isinstance(i, dict) and "name" in i for i in node)


def _nearest(word: str, options: list[str]) -> str:
    close = difflib.get_close_matches(word, options, n=1, cutoff=0.5)
    shown = ", ".join(options[:20]) + (" ..." if len(options) > 20 else "")
    if close:
        return f"nearest: '{close[0]}'; keys there: {shown}"
    return f"keys there: {shown}" if options else "there are no keys there"


def concrete_paths(data: Any, steps: list[Step], field: str, text: str) -> list[list[Step]]:
    """Every concrete path (``[*]`` expanded, names kept) that ``steps`` denotes in ``data``.

    Raises:
        ConfigurationError: on ``field``, naming the step that does not
            resolve and what exists there.
    """
    found: list[list[Step]] = []
    pending: list[tuple[Any, int, list[Step]]] = [(data, 0, [])]
    while pending:
        node, i, done = pending.pop(0)
        if i == len(steps):
            found.append(done)
            continue
        step = steps[i]
        where = format_path(done) or "the scenario"
        last = i == len(steps) - 1
        if step.kind == "key":
            if not isinstance(node, dict):
                raise ConfigurationError(
                    field, f"'{text}': {where} is not a mapping, so it has no key '{step.value}'"
                )
            if step.value not in node and not last:
                raise ConfigurationError(
                    field,
                    f"'{text}': {where} has no key '{step.value}'",
                    _nearest(str(step.value), [str(k) for k in node]),
                )
            pending.append((node.get(str(step.value)), i + 1, [*done, step]))
        elif step.kind == "all":
            if isinstance(node, dict):
                items = [(Step("name", str(k)), v) for k, v in node.items()]
            elif _is_agent_list(node):
                items = [(Step("name", str(v["name"])), v) for v in node]
            elif isinstance(node, list):
                items = [(Step("index", k), v) for k, v in enumerate(node)]
            else:
                raise ConfigurationError(field, f"'{text}': {where} is not a list, so [*] is empty")
            pending.extend((v, i + 1, [*done, s]) for s, v in items)
        elif step.kind == "name":
            child = _by_name(node, str(step.value))
            if child is None:
                names = _names(node)
                raise ConfigurationError(
                    field,
                    f"'{text}': {where} has no item named '{step.value}'",
                    f"names there: {', '.join(names)}" if names else "it is not a list of agents",
                )
            pending.append((child, i + 1, [*done, step]))
        else:
            index = int(step.value)  # type: ignore[arg-type]
            if not isinstance(node, list) or _is_agent_list(node):
                what = "a list of agents: select by name" if _is_agent_list(node) else "not a list"
                fix = f"names: {', '.join(_names(node))}" if _is_agent_list(node) else ""
                raise ConfigurationError(field, f"'{text}': {where} is {what}", fix)
            if index >= len(node):
                raise ConfigurationError(
                    field,
                    f"'{text}': {where} has {len(node)} items, so there is no item [{index}]",
                    f"use an index from 0 to {len(node) - 1}",
                )
            pending.append((node[index], i + 1, [*done, step]))
    return found


def _by_name(node: Any, name: str) -> Any:
    if isinstance(node, dict):
        return node.get(name)
    if isinstance(node, list):
        for item in node:
            if isinstance(item, dict) and str(item.get("name")) == name:
                return item
    return None


def _names(node: Any) -> list[str]:
    if isinstance(node, dict):
        return [str(k) for k in node]
    if isinstance(node, list):
        return [str(i["name"]) for i in node if isinstance(i, dict) and "name" in i]
    return []


def set_value(data: Any, steps: list[Step], value: Any) -> None:
    """Write ``value`` at a concrete path of ``data`` (checked by :func:`concrete_paths`)."""
    node = data
    for step in steps[:-1]:
        node = _by_name(node, str(step.value)) if step.kind == "name" else node[step.value]
    last = steps[-1]
    if last.kind == "name":
        for k, item in enumerate(node):
            if isinstance(item, dict) and str(item.get("name")) == last.value:
                node[k] = value
    else:
        node[last.value] = value


def get_value(data: Any, steps: list[Step]) -> Any:
    """The value at a concrete path of ``data``, or None where the path does not exist."""
    node = data
    for step in steps:
        if step.kind == "key":
            node = node.get(str(step.value)) if isinstance(node, dict) else None
        elif step.kind == "name":
            node = _by_name(node, str(step.value))
        elif step.kind == "index":
            ok = isinstance(node, list) and int(step.value) < len(node)  # type: ignore[arg-type]
            node = node[step.value] if ok else None
        else:
            return None
        if node is None:
            return None
    return node
