"""Whitelist parser for formulas in scenario files.

A scenario may give e.g. the entries of a PCD constraint matrix ``A_s(r)`` as
``"sin(theta)"`` or ``"2*l*cos(phi)^2 - 1/sqrt(1 + x^2)"``. :func:`parse` gives
an immutable :class:`Expression` tree that evaluates with numpy (elementwise on
arrays and on complex input, for the complex-step method) and differentiates
symbolically. Nothing executes text: a hand-written tokenizer and
recursive-descent parser accept only numbers, the declared variables, ``pi``,
``e``, ``+ - * / ^`` (``**`` = ``^``), parentheses and one-argument calls of
:data:`FUNCTIONS`; anything else raises :class:`ExpressionError`, which points
at the offending character. Grammar (``^`` is right-associative and binds
tighter than unary minus)::

    sum     := product (('+' | '-') product)*
    product := unary (('*' | '/') unary)*
    unary   := ('+' | '-') unary | atom (('^' | '**') unary)?
    atom    := number | constant | variable | function '(' sum ')' | '(' sum ')'
"""

from __future__ import annotations

import functools
import keyword
import math
import re
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from dataclasses import field as dataclass_field
from functools import cached_property
from typing import Any, Union

import numpy as np
import numpy.typing as npt

from .exceptions import ConfigurationError

MAX_LENGTH = 1000
"""Longest accepted formula, in characters."""
MAX_DEPTH = 100
"""Deepest accepted nesting (parentheses, calls, signs, exponents) and tree height."""

Value = Union[float, complex, npt.NDArray[Any]]

CONSTANTS: dict[str, float] = {"pi": math.pi, "e": math.e}
"""The named constants a formula may use."""

_BINARY = {"+": np.add, "-": np.subtract, "*": np.multiply, "/": np.divide, "^": np.power}
_PREC = {"+": 1, "-": 1, "*": 2, "/": 2, "neg": 3, "^": 4}
_NUMBER = re.compile(r"(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?")
_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")
_WORD = re.compile(r"[A-Za-z0-9_.]*")
_FORBIDDEN = {
    **dict.fromkeys("[]", "brackets are not allowed"),
    **dict.fromkeys("{}", "braces are not allowed"),
    **dict.fromkeys("'\"", "strings are not allowed"),
    ".": "attribute access ('.') is not allowed",
    ",": "',' is not allowed: functions take exactly one argument",
    "=": "'=' is not allowed: give a formula, not an assignment or a comparison",
    ";": "';' is not allowed: give a single formula",
}


class ExpressionError(ConfigurationError):
    """A formula is not valid; the message shows it with a caret under the culprit.

    Attributes:
        text: the formula as given.
        position: 0-based index of the offending character (``len(text)`` at the end).
    """

    def __init__(self, field: str, text: str, position: int, problem: str, fix: str = "") -> None:
        self.text = text
        self.position = position
        super().__init__(field, problem, fix)
        where = f"position {position}" + (f"; {fix}" if fix else "")
        message = (f"{field}: " if field else "") + f"{problem} ({where})"
        start = max(0, min(position - 35, len(text) - 70))  # show at most 70 characters
        end = min(len(text), start + 70)
        prefix, suffix = ("..." if start else ""), ("..." if end < len(text) else "")
        shown = prefix + re.sub(r"\s", " ", text[start:end]) + suffix
        caret = " " * (len(prefix) + position - start) + "^"
        self.args = (f"{message}\n    {shown}\n    {caret}",)


@dataclass(frozen=True)
class Expression:
    """An immutable expression tree (compared and hashed by structure).

    Build one with :func:`parse`. ``str(expression)`` is a readable formula that
    :func:`parse` reads back to an expression that evaluates identically.

    Attributes:
        op: ``"number"``, ``"variable"``, ``"neg"``, one of ``+ - * / ^`` or a
            function name.
        args: the operands.
        value: the value of a number.
        name: the name of a variable or of a named constant (``pi``, ``e``).
    """

    op: str
    args: tuple[Expression, ...] = ()
    value: float = 0.0
    name: str = ""

    def evaluate(self, values: Mapping[str, Value]) -> Value:
        """Return the value of the expression.

        Args:
            values: a value for every name in :attr:`variables`: a float, a
                complex number or a numpy array (elementwise, broadcasting).

        Returns:
            The value, of the broadcast shape of the inputs (a float if
            :attr:`is_constant`).

        Raises:
            KeyError: a variable has no value.
        """
        if self.op == "number":
            return self.value
        if self.op == "variable":
            if self.name not in values:
                raise KeyError(f"no value given for variable '{self.name}'")
            value = values[self.name]
            integer = np.asarray(value).dtype.kind in "biu"  # avoid int ** negative int
            return np.asarray(value, dtype=float) if integer else value
        args: list[Any] = [arg.evaluate(values) for arg in self.args]
        if self.op == "neg":
            return -args[0]
        if self.op in _BINARY:
            return _BINARY[self.op](*args)
        return _FUNCTIONS[self.op][0](args[0])

    def derivative(self, name: str) -> Expression:
        """Return the partial derivative with respect to ``name``, lightly simplified.

        Args:
            name: a variable name (a name not in :attr:`variables` gives 0).

        Returns:
            A new expression. ``d/dx abs(x)`` is ``sign(x)``; ``d/dx a^b`` with
            ``b`` depending on ``x`` contains ``log(a)``, so needs ``a > 0``.
        """
        if name not in self.variables:
            return ZERO
        if self.op == "variable":
            return ONE
        if self.op == "neg":
            return _neg(self.args[0].derivative(name))
        if self.op in _FUNCTIONS:
            (u,) = self.args
            return _mul(_FUNCTIONS[self.op][1](u), u.derivative(name))
        (a, b), da, db = self.args, self.args[0].derivative(name), self.args[1].derivative(name)
        if self.op in "+-":
            return _add(da, db) if self.op == "+" else _sub(da, db)
        if self.op == "*":
            return _add(_mul(da, b), _mul(a, db))
        if self.op == "/":
            return _sub(_div(da, b), _div(_mul(a, db), _pow(b, TWO)))
        if name not in b.variables:  # a^c: c a^(c-1) a'
            return _mul(_mul(b, _pow(a, _sub(b, ONE))), da)
        if name not in a.variables:  # c^b: c^b log(c) b'
            return _mul(_mul(self, _call("log", a)), db)
        return _mul(self, _add(_mul(db, _call("log", a)), _div(_mul(b, da), a)))

    @cached_property
    def variables(self) -> frozenset[str]:
        """The variable names the expression uses."""
        if self.op == "variable":
            return frozenset((self.name,))
        return frozenset().union(*(arg.variables for arg in self.args))

    @property
    def is_constant(self) -> bool:
        """Whether the expression uses no variable."""
        return not self.variables

    @cached_property
    def height(self) -> int:
        """Height of the tree (0 for a number or a variable)."""
        return 1 + max((arg.height for arg in self.args), default=-1)

    def __repr__(self) -> str:
        return f"Expression({str(self)!r})"

    def _precedence(self) -> int:
        if self.op == "number" and self.value < 0 and not self.name:
            return _PREC["neg"]
        return _PREC.get(self.op, 5)

    def __str__(self) -> str:
        if self.op == "number":
            if self.name:
                return self.name
            integer = self.value.is_integer() and abs(self.value) < 1e15
            return str(int(self.value)) if integer else repr(self.value)
        if self.op == "variable":
            return self.name
        if self.op == "neg":
            return "-" + _wrap(self.args[0], _PREC["neg"])
        if self.op in _FUNCTIONS:
            return f"{self.op}({self.args[0]})"
        prec = _PREC[self.op]
        if self.op == "^":  # right-associative; the exponent is a unary
            left, right = _wrap(self.args[0], prec + 1), _wrap(self.args[1], _PREC["neg"])
        else:
            left, right = _wrap(self.args[0], prec), _wrap(self.args[1], prec + 1)
        return f"{left} {self.op} {right}" if prec == 1 else f"{left}{self.op}{right}"


def _wrap(node: Expression, min_precedence: int) -> str:
    return f"({node})" if node._precedence() < min_precedence else str(node)


def _const(value: float, name: str = "") -> Expression:
    return Expression("number", value=float(value), name=name)


def _call(func: str, arg: Expression) -> Expression:
    return Expression(func, (arg,))  # not folded: log(2) reads better than 0.693...


ZERO, ONE, TWO = _const(0), _const(1), _const(2)


# Constructors that simplify (0*x = 0, 1*x = x, x+0 = x, constant folding, signs
# moved outwards), used to build derivatives.
def _number(node: Expression) -> float | None:
    return node.value if node.op == "number" and not node.name else None


def _fold(op: str, a: Expression, b: Expression) -> Expression:
    na, nb = _number(a), _number(b)
    if na is not None and nb is not None:
        with np.errstate(all="ignore"):
            result = _BINARY[op](na, nb)
        if np.isfinite(result):
            return _const(result)
    return Expression(op, (a, b))


def _leading_number(node: Expression) -> float | None:
    """The number ``n`` of ``n``, ``n * u`` or ``n / u``."""
    return _number(node.args[0]) if node.op in ("*", "/") else _number(node)


def _is_negative(node: Expression) -> bool:
    return node.op == "neg" or (_leading_number(node) or 0.0) < 0


def _neg(a: Expression) -> Expression:
    if a.op == "neg":
        return a.args[0]
    if _number(a) is not None:
        return _const(-a.value)
    if (n := _leading_number(a)) is not None:
        return Expression(a.op, (_const(-n), a.args[1]))
    return Expression("neg", (a,))


def _add(a: Expression, b: Expression) -> Expression:
    if _number(a) == 0 or _number(b) == 0:
        return b if _number(a) == 0 else a
    return _sub(a, _neg(b)) if _is_negative(b) else _fold("+", a, b)


def _sub(a: Expression, b: Expression) -> Expression:
    if _number(b) == 0:
        return a
    if _number(a) == 0:
        return _neg(b)
    return _add(a, _neg(b)) if _is_negative(b) else _fold("-", a, b)


def _mul(a: Expression, b: Expression) -> Expression:
    na, nb = _number(a), _number(b)
    if na == 0 or nb == 0:
        return ZERO
    if na == 1 or nb == 1:
        return b if na == 1 else a
    if a.op == "neg" or (na or 0.0) < 0:
        return _neg(_mul(_neg(a), b))
    if b.op == "neg" or (nb or 0.0) < 0:
        return _neg(_mul(a, _neg(b)))
    if b.op == "/" and _number(b.args[0]) is not None:  # a * (n / d) = (a n) / d
        return _div(_mul(a, b.args[0]), b.args[1])
    if (a.op == "/" and _number(a.args[0]) is not None) or (na is None and nb is not None):
        return _mul(b, a)  # numbers first
    if na is not None and b.op == "*" and (n := _number(b.args[0])) is not None:
        return _mul(_const(na * n), b.args[1])
    return _fold("*", a, b)


def _div(a: Expression, b: Expression) -> Expression:
    if _number(a) == 0 or _number(b) == 1:
        return a
    if a.op == "neg":
        return _neg(_div(a.args[0], b))
    if b.op == "neg":
        return _neg(_div(a, b.args[0]))
    return _fold("/", a, b)


def _pow(a: Expression, b: Expression) -> Expression:
    if _number(b) == 0 or _number(a) == 1:
        return ONE
    if _number(b) == 1:
        return a
    if a.op == "^" and (n := _number(a.args[1])) is not None and _number(b) is not None:
        return _pow(a.args[0], _const(n * b.value))  # (u^n)^m = u^(n m)
    return _fold("^", a, b)


# name: (numpy function, d f(u) / du). abs and sign are not analytic: no complex step.
_FUNCTIONS: dict[str, tuple[Callable[[Any], Any], Callable[[Expression], Expression]]] = {
    "sin": (np.sin, lambda u: _call("cos", u)),
    "cos": (np.cos, lambda u: _neg(_call("sin", u))),
    "tan": (np.tan, lambda u: _div(ONE, _pow(_call("cos", u), TWO))),
    "asin": (np.arcsin, lambda u: _div(ONE, _call("sqrt", _sub(ONE, _pow(u, TWO))))),
    "acos": (np.arccos, lambda u: _div(_const(-1), _call("sqrt", _sub(ONE, _pow(u, TWO))))),
    "atan": (np.arctan, lambda u: _div(ONE, _add(ONE, _pow(u, TWO)))),
    "sinh": (np.sinh, lambda u: _call("cosh", u)),
    "cosh": (np.cosh, lambda u: _call("sinh", u)),
    "tanh": (np.tanh, lambda u: _div(ONE, _pow(_call("cosh", u), TWO))),
    "exp": (np.exp, lambda u: _call("exp", u)),
    "log": (np.log, lambda u: _div(ONE, u)),
    "sqrt": (np.sqrt, lambda u: _div(ONE, _mul(TWO, _call("sqrt", u)))),
    "abs": (np.abs, lambda u: _call("sign", u)),
    "sign": (np.sign, lambda u: ZERO),
}
FUNCTIONS: tuple[str, ...] = tuple(_FUNCTIONS)
"""The functions a formula may call, each with one argument."""


class _Parser:
    """Tokenizer and recursive-descent parser over one formula (see the module grammar)."""

    def __init__(self, text: str, variables: tuple[str, ...], field: str) -> None:
        self.text, self.variables, self.field = text, variables, field
        self.pos = self.depth = 0  # pos: end of the current token
        self.kind, self.value, self.start = "end", "", 0
        self._advance()

    def _error(self, position: int, problem: str, fix: str = "") -> ExpressionError:
        return ExpressionError(self.field, self.text, position, problem, fix)

    def _advance(self) -> None:
        """Read the next token into ``kind``, ``value`` and ``start``."""
        text, pos = self.text, self.pos
        while pos < len(text) and text[pos].isspace():
            pos += 1
        self.start, char = pos, text[pos : pos + 1]
        if not char:
            self.kind, self.value = "end", ""
            return
        if (number := _NUMBER.match(text, pos)) is not None:
            end = number.end()
            if (tail := _WORD.match(text, end)) is not None and tail.end() > end:
                bad = text[pos : tail.end()]
                raise self._error(pos, f"malformed number '{bad}'", "write a product as 2*x")
            if not math.isfinite(float(number.group())):
                raise self._error(pos, f"number '{number.group()}' is out of range")
            self.kind = "number"
        elif (name := _NAME.match(text, pos)) is not None:
            self.kind, end = "name", name.end()
            if keyword.iskeyword(name.group()):
                raise self._error(pos, f"Python keyword '{name.group()}' is not allowed")
        elif char in "+-*/^()":
            double = text.startswith("**", pos)
            self.kind, end = ("op" if char in "+-*/^" else char), pos + 1 + double
        else:
            raise self._error(pos, _FORBIDDEN.get(char, f"unexpected character {char!r}"))
        self.value, self.pos = text[pos:end], end

    def _checked(self, node: Expression, position: int) -> Expression:
        if node.height > MAX_DEPTH or self.depth > MAX_DEPTH:
            raise self._error(position, f"formula is nested too deeply (limit {MAX_DEPTH})")
        return node

    def _enter(self) -> int:
        """Go one nesting level deeper past the current token; return its position."""
        start = self.start
        self.depth += 1
        self._checked(ZERO, start)
        self._advance()
        return start

    def parse(self) -> Expression:
        if self.kind == "end":
            raise self._error(self.start, "empty formula", "give one such as 'sin(theta)'")
        node = self._chain(0)
        if self.kind == ")":
            raise self._error(self.start, "unbalanced parentheses: this ')' has no matching '('")
        if self.kind != "end":
            problem = f"unexpected '{self.value}' after a complete formula"
            raise self._error(self.start, problem, "join terms with an operator such as '*'")
        return node

    def _chain(self, level: int) -> Expression:
        """Parse a left-associative chain of ``+ -`` (level 0) or ``* /`` (level 1)."""
        ops = ("*", "/") if level else ("+", "-")
        node = self._unary() if level else self._chain(1)
        while self.kind == "op" and self.value in ops:
            op, start = self.value, self.start
            self._advance()
            right = self._unary() if level else self._chain(1)
            node = self._checked(Expression(op, (node, right)), start)
        return node

    def _unary(self) -> Expression:
        if self.kind == "op" and self.value in ("+", "-"):
            sign, start = self.value, self._enter()
            operand = self._unary()
            self.depth -= 1
            return self._checked(Expression("neg", (operand,)), start) if sign == "-" else operand
        base = self._atom()
        if self.kind == "op" and self.value in ("^", "**"):
            start = self._enter()
            exponent = self._unary()
            self.depth -= 1
            return self._checked(Expression("^", (base, exponent)), start)
        return base

    def _atom(self) -> Expression:
        kind, value, start = self.kind, self.value, self.start
        if kind == "number":
            self._advance()
            return _const(float(value))
        if kind == "name":
            return self._name(value, start)
        if kind == "(":
            return self._group()
        what = "end of formula" if kind == "end" else f"'{value}'"
        raise self._error(start, f"unexpected {what}: expected a number, a name or '('")

    def _group(self) -> Expression:
        """Parse ``'(' sum ')'`` from the current ``'('``."""
        start = self._enter()
        node = self._chain(0)
        if self.kind == "end":
            raise self._error(start, "unbalanced parentheses: this '(' is never closed")
        if self.kind != ")":
            raise self._error(self.start, f"unexpected '{self.value}': expected ')'")
        self._advance()
        self.depth -= 1
        return node

    def _name(self, name: str, start: int) -> Expression:
        if self.text[self.pos :].lstrip().startswith("("):
            if name in self.variables:
                problem = f"'{name}' is a variable, not a function"
                raise self._error(start, problem, f"write {name}*(...)")
            if name not in _FUNCTIONS:
                problem = f"unknown function '{name}'; known: {', '.join(FUNCTIONS)}"
                raise self._error(start, problem)
            self._advance()
            return self._checked(_call(name, self._group()), start)
        if name in _FUNCTIONS:
            problem = f"function '{name}' must be called with one argument, e.g. {name}(x)"
            raise self._error(start, problem)
        if name not in self.variables and name not in CONSTANTS:
            known = ", ".join(self.variables) or "(none)"
            fix = f"use a declared variable or {', '.join(CONSTANTS)}"
            raise self._error(start, f"unknown name '{name}'; known: {known}", fix)
        self._advance()
        if name in self.variables:
            return Expression("variable", name=name)
        return _const(CONSTANTS[name], name)


def _check_variables(variables: Sequence[str], field: str) -> tuple[str, ...]:
    if isinstance(variables, str):
        raise ConfigurationError(field, "variables must be a list of names, not a string")
    for name in variables:
        if not isinstance(name, str) or not _NAME.fullmatch(name) or keyword.iskeyword(name):
            raise ConfigurationError(field, f"invalid variable name {name!r}", "use identifiers")
        if name in _FUNCTIONS or name in CONSTANTS:
            raise ConfigurationError(field, f"variable name '{name}' is reserved", "rename it")
    return tuple(dict.fromkeys(variables))


def parse(text: str, variables: Sequence[str], field: str = "expression") -> Expression:
    """Parse a formula over the declared ``variables``.

    Args:
        text: the formula, e.g. ``"2*l*cos(phi)^2 - 1/sqrt(1 + x^2)"``.
        variables: the names the formula may use (besides ``pi`` and ``e``).
        field: path of the formula in the scenario, used in error messages.

    Returns:
        The expression tree, as written (not simplified).

    Raises:
        ExpressionError: the formula is not valid (message, position and caret).
        ConfigurationError: ``text`` is not a string or a variable name is invalid.
    """
    names = _check_variables(variables, field)
    if not isinstance(text, str):
        raise ConfigurationError(field, f"expected a formula string, got {type(text).__name__}")
    if len(text) > MAX_LENGTH:
        problem = f"formula is too long ({len(text)} > {MAX_LENGTH} characters)"
        raise ExpressionError(field, text, MAX_LENGTH, problem)
    try:
        return _parse_valid(text, names)
    except ExpressionError:
        return _Parser(text, names, field).parse()  # the same error, naming the field


@functools.lru_cache(maxsize=4096)
def _parse_valid(text: str, names: tuple[str, ...]) -> Expression:
    """The tree of a formula (trees are immutable: a team of N robots parses it once)."""
    return _Parser(text, names, "expression").parse()


def _stack(flat: list[Value], shape: tuple[int, ...]) -> np.ndarray:
    """Broadcast ``flat`` values together into an array of ``shape`` + batch shape."""
    if not flat:
        return np.zeros(shape)
    arrays = np.broadcast_arrays(*(np.asarray(value) for value in flat))
    out = np.stack(arrays).reshape(shape + arrays[0].shape)
    return out if np.iscomplexobj(out) else out.astype(float)


@dataclass(frozen=True)
class ExpressionMatrix:
    """An immutable matrix of expressions, e.g. a constraint matrix ``A_s(r)``."""

    entries: tuple[tuple[Expression, ...], ...]
    field: str = "matrix"
    _derivatives: dict[str, ExpressionMatrix] = dataclass_field(
        default_factory=dict, init=False, compare=False, repr=False
    )

    @property
    def shape(self) -> tuple[int, int]:
        """``(rows, cols)``."""
        return len(self.entries), len(self.entries[0])

    def __batch_signature__(self) -> str:
        """A formula is structure: agents batch together when their formulas read the same."""
        return str(self)

    @classmethod
    def __batch__(cls, members: list[ExpressionMatrix]) -> ExpressionMatrix:
        """Equal formulas (same signature): the first member's stands for all."""
        return members[0]

    @cached_property
    def variables(self) -> frozenset[str]:
        """The variable names any entry uses."""
        return frozenset().union(*(entry.variables for row in self.entries for entry in row))

    def evaluate(self, values: Mapping[str, Value]) -> np.ndarray:
        """Return the matrix, of shape ``(rows, cols)`` + the broadcast shape of the inputs.

        The result is complex if an input is, float otherwise.
        """
        return _stack([entry.evaluate(values) for row in self.entries for entry in row], self.shape)

    def derivative(self, name: str) -> ExpressionMatrix:
        """Return the entrywise derivative with respect to ``name`` (cached)."""
        if name not in self._derivatives:
            rows = tuple(tuple(entry.derivative(name) for entry in row) for row in self.entries)
            self._derivatives[name] = ExpressionMatrix(rows, f"d{self.field}/d{name}")
        return self._derivatives[name]

    def jacobian(self, names: Sequence[str]) -> np.ndarray:
        """Return the derivatives: an object array of shape ``(rows, cols, len(names))``."""
        out = np.empty((*self.shape, len(names)), dtype=object)
        for k, name in enumerate(names):
            for i, j in np.ndindex(self.shape):
                out[i, j, k] = self.derivative(name).entries[i][j]
        return out

    def evaluate_jacobian(self, values: Mapping[str, Value], names: Sequence[str]) -> np.ndarray:
        """Return ``d entry[i][j] / d names[k]``, of shape ``(rows, cols, len(names))`` + batch."""
        derivatives = [self.derivative(name).entries for name in names]
        flat = [d[i][j].evaluate(values) for i, j in np.ndindex(self.shape) for d in derivatives]
        return _stack(flat, (*self.shape, len(names)))

    def __str__(self) -> str:
        return "[" + ", ".join("[" + ", ".join(map(str, row)) + "]" for row in self.entries) + "]"


def _entry(value: object, variables: Sequence[str], field: str) -> Expression:
    if isinstance(value, str):
        return parse(value, variables, field)
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.number)):
        problem = f"expected a formula or a number, got {type(value).__name__}"
        raise ConfigurationError(field, problem)
    if not math.isfinite(float(value)):  # type: ignore[arg-type]
        raise ConfigurationError(field, "contains a non-finite value", "use finite numbers")
    return _const(float(value))  # type: ignore[arg-type]


def _is_list(value: object) -> bool:
    return isinstance(value, (Sequence, np.ndarray)) and not isinstance(value, (str, bytes))


def parse_matrix(
    entries: Sequence[Sequence[str | float]], variables: Sequence[str], field: str = "matrix"
) -> ExpressionMatrix:
    """Parse a matrix given as a list of rows of formulas or numbers.

    Args:
        entries: rows of equal length, e.g. ``[["sin(theta)"], ["-cos(theta)"]]``.
        variables: the names the formulas may use.
        field: path of the matrix in the scenario; errors name ``field[i][j]``.

    Returns:
        The matrix of expressions.

    Raises:
        ExpressionError: a formula is not valid.
        ConfigurationError: the matrix is empty or ragged, or an entry is
            neither a string nor a number.
    """
    _check_variables(variables, field)
    if not _is_list(entries) or len(entries) == 0:
        raise ConfigurationError(field, "expected a non-empty list of rows", "e.g. [['sin(q)']]")
    rows = []
    for i, row in enumerate(entries):
        if not _is_list(row) or len(row) == 0:
            raise ConfigurationError(f"{field}[{i}]", "expected a non-empty list of entries")
        if len(row) != len(entries[0]):
            problem = f"row has {len(row)} entries, row 0 has {len(entries[0])}"
            raise ConfigurationError(f"{field}[{i}]", problem)
        rows.append(tuple(_entry(v, variables, f"{field}[{i}][{j}]") for j, v in enumerate(row)))
    return ExpressionMatrix(tuple(rows), field)
