r"""Batches of family objects: N agents' models and laws as one object over a leading axis.

Every model, potential and controller in nhpbc is written once, for arrays
with leading batch axes (docs/theory.md §11): its methods take ``q``
[..., n] and its parameters may carry the same leading axes. A single agent
is an object whose parameters have no batch axis; :func:`stack` turns N
objects of one family into one object whose parameters are stacked along a
new leading axis, so the same methods evaluate all N at once. Nothing is
written twice: the simulator's groups call the family's own methods on the
stacked object.

What :func:`stack` does with each attribute (recursively, attribute by
attribute of ``vars(obj)``, tuples and lists element by element):

- numbers and float arrays are *data*: stacked to [N, ...], or kept as
  they are when every member has the same value (a gain shared by a team of
  a thousand is then one matrix, and broadcasting does the rest);
- ``str`` values are labels (a YAML field for messages): the first member's;
- ``None`` and ``bool`` values, types, slices, and integer or boolean arrays
  (indices, masks) are *structure*: they must be equal;
- family objects (anything with a ``__dict__``, frozen dataclasses and
  named tuples included) are stacked recursively, and shared references
  stay shared;
- a class may take over with a ``__batch__(cls, objects)`` class method (for
  example a Pinocchio model, which keeps per-member Pinocchio calls).

:func:`signature` is the hashable description of that structure: objects
with equal signatures can be stacked, and the simulator groups agents by
it. A subclass of a law is batched like its base class, unless it sets
``batchable = False`` (its methods handle one agent only), in which case its
agents are stepped one by one, through the same methods.
"""

from __future__ import annotations

import copy
from collections.abc import Callable, Hashable, Sequence
from typing import Any, TypeVar

import numpy as np

T = TypeVar("T")


class Unstackable(ValueError):
    """The objects differ in structure (they have different signatures)."""


_DATA = (int, float, np.integer, np.floating, np.ndarray, complex)
_STRUCTURE = (type(None), bool, np.bool_, type, range, frozenset, slice)


def _is_named_tuple(value: Any) -> bool:
    return isinstance(value, tuple) and hasattr(value, "_fields")


def batchable(obj: Any) -> bool:
    """False when ``obj``, or a family object it holds, opts out (``batchable = False``)."""
    return _batchable(obj, set())


def _batchable(value: Any, seen: set[int]) -> bool:
    if isinstance(value, (np.ndarray, str, *_DATA, *_STRUCTURE)) or id(value) in seen:
        return True
    seen.add(id(value))
    if isinstance(value, (tuple, list)):
        return all(_batchable(item, seen) for item in value)
    if isinstance(value, dict):
        return all(_batchable(item, seen) for item in value.values())
    if not getattr(value, "batchable", True):
        return False
    kind = type(value)
    if getattr(kind, "__batch__", None) is not None or _is_function(value):
        return True
    attributes = _attributes(value)
    return attributes is None or all(_batchable(item, seen) for _, item in attributes)


def signature(obj: Any) -> Hashable:
    """Hashable description of what must agree for :func:`stack` (module docstring)."""
    return _signature(obj, {}, [True])


def batch_key(obj: Any) -> Hashable | None:
    """:func:`signature` of ``obj``, or None when something in it opts out (one walk)."""
    flag = [True]
    key = _signature(obj, {}, flag)
    return key if flag[0] else None


def _signature(value: Any, seen: dict[int, int], flag: list[bool]) -> Hashable:
    if isinstance(value, np.ndarray):
        if value.dtype.kind in "biu":  # indices and masks: structure
            return ("index", value.shape, value.tobytes())
        return ("array", value.shape, value.dtype.kind)
    if isinstance(value, slice):  # not hashable before Python 3.12
        return ("slice", value.start, value.stop, value.step)
    if isinstance(value, _STRUCTURE):
        return ("value", value)
    if isinstance(value, _DATA):
        return ("number",)
    if isinstance(value, str):
        return ("label",)
    key = id(value)
    if key in seen:
        return ("ref", seen[key])
    if isinstance(value, (tuple, list)):
        seen[key] = len(seen)
        items = tuple(_signature(item, seen, flag) for item in value)
        return (type(value), items)
    if isinstance(value, dict):
        seen[key] = len(seen)
        return (
            "dict",
            tuple((k, _signature(v, seen, flag)) for k, v in sorted(value.items(), key=_key)),
        )
    hook = getattr(type(value), "__batch_signature__", None)
    if hook is not None:
        seen[key] = len(seen)
        return (type(value), hook(value))
    if callable(value) and not hasattr(value, "__dict__"):
        return ("callable", id(value))
    if _is_function(value):
        return ("function", id(value))
    attributes = _attributes(value)
    if attributes is None:
        return ("object", id(value))
    seen[key] = len(seen)
    if not getattr(value, "batchable", True):
        flag[0] = False
    return (
        type(value),
        tuple((name, _signature(item, seen, flag)) for name, item in attributes),
    )


def _key(item: tuple[Any, Any]) -> str:
    return repr(item[0])


def _is_function(value: Any) -> bool:
    return callable(value) and type(value).__name__ in ("function", "method", "builtin_function")


def _attributes(value: Any) -> list[tuple[str, Any]] | None:
    """The instance attributes of a family object, sorted by name (None: not a family object)."""
    try:
        attributes = vars(value)
    except TypeError:
        return None
    return sorted(attributes.items())


def stack(objects: Sequence[T]) -> T:
    """One object of the same family whose data carry a leading axis [N, ...].

    Args:
        objects: N ≥ 1 objects with equal :func:`signature`.

    Raises:
        Unstackable: the objects differ in structure.
    """
    if not objects:
        raise ValueError("nothing to stack")
    # One member is its own batch: data without a batch axis broadcast
    # against a state [1, ...] as they do against [N, ...].
    return _stack_members(list(objects), {})  # type: ignore[no-any-return]


def _stack_members(values: list[Any], memo: dict[tuple[int, ...], Any]) -> Any:
    first = values[0]
    if all(value is first for value in values):
        return first
    if isinstance(first, _STRUCTURE):
        if any(type(value) is not type(first) or value != first for value in values[1:]):
            raise Unstackable(f"structure differs: {first!r} and others")
        return first
    if isinstance(first, np.ndarray) and first.dtype.kind in "biu":
        if any(not np.array_equal(value, first) for value in values[1:]):
            raise Unstackable("index arrays differ")
        return first
    if isinstance(first, _DATA):
        return _stack_data(values)
    if isinstance(first, str):
        return first
    key = tuple(id(value) for value in values)
    if key in memo:
        return memo[key]
    kind = type(first)
    if any(type(value) is not kind for value in values):
        raise Unstackable(f"types differ: {kind.__name__} and others")
    hook: Callable[..., Any] | None = getattr(kind, "__batch__", None)
    if hook is not None:
        memo[key] = result = hook(values)
        return result
    if isinstance(first, (tuple, list)):
        if any(len(value) != len(first) for value in values):
            raise Unstackable("sequences of different lengths")
        items = [_stack_members([value[i] for value in values], memo) for i in range(len(first))]
        if _is_named_tuple(first):
            result = kind._make(items)  # type: ignore[attr-defined]
        else:
            result = kind(items)
        memo[key] = result
        return result
    if isinstance(first, dict):
        if any(value.keys() != first.keys() for value in values):
            raise Unstackable("mappings with different keys")
        memo[key] = result = {}
        for name in first:
            result[name] = _stack_members([value[name] for value in values], memo)
        return result
    if _is_function(first) or _attributes(first) is None:
        if all(value is first for value in values):
            return first
        raise Unstackable(f"different {kind.__name__} objects")
    names = vars(first).keys()
    if any(vars(value).keys() != names for value in values):
        raise Unstackable(f"{kind.__name__} objects with different attributes")
    result = copy.copy(first)
    memo[key] = result
    for name, _ in _attributes(first):  # type: ignore[union-attr]
        stacked = _stack_members([vars(value)[name] for value in values], memo)
        object.__setattr__(result, name, stacked)
    return result


def _stack_data(values: list[Any]) -> Any:
    first = values[0]
    try:
        stacked = np.array(values, dtype=np.result_type(*values))
    except ValueError as error:  # ragged: shapes differ
        raise Unstackable(f"array shapes differ: {np.shape(first)} and others") from error
    if stacked.dtype == object or stacked.shape[1:] != np.shape(first):
        raise Unstackable(f"array shapes differ: {np.shape(first)} and others")
    if np.all(stacked == stacked[0]):  # shared by every member: keep it unstacked
        return first
    return stacked
