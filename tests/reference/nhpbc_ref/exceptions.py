"""Exceptions raised by nhpbc.

Every error caused by user input derives from :class:`NhpbcError`. The command
line turns such an error into one message and exit code 2; anything else is a
bug and keeps its traceback.
"""

from __future__ import annotations

from collections.abc import Sequence


class NhpbcError(Exception):
    """Base class of every error that nhpbc raises on bad input."""


class ConfigurationError(NhpbcError):
    """A scenario or a constructor argument is invalid.

    Attributes:
        field: dotted path of the offending field, e.g. ``agents[0].model.mass``.
        problem: what is wrong.
        fix: what to do about it (may be empty).
    """

    def __init__(self, field: str, problem: str, fix: str = "") -> None:
        self.field = field
        self.problem = problem
        self.fix = fix
        message = f"{field}: {problem}" if field else problem
        if fix:
            message += f" ({fix})"
        super().__init__(message)


class ShapeError(ConfigurationError):
    """An array has the wrong shape."""

    def __init__(self, field: str, expected: tuple[int, ...], got: tuple[int, ...]) -> None:
        self.expected = expected
        self.got = got
        super().__init__(
            field,
            f"expected shape {expected}, got {got}",
            "give a value of the expected size",
        )


class NotPositiveDefinite(ConfigurationError):
    """A gain or inertia that must be symmetric positive definite is not."""

    def __init__(self, field: str, min_eigenvalue: float, symmetric: bool = True) -> None:
        self.min_eigenvalue = min_eigenvalue
        if not symmetric:
            problem = "matrix is not symmetric"
        else:
            problem = f"matrix is not positive definite (smallest eigenvalue {min_eigenvalue:.3g})"
        super().__init__(field, problem, "use a symmetric matrix with positive eigenvalues")


class NotSkewSymmetric(ConfigurationError):
    """An interconnection matrix J is not skew-symmetric."""

    def __init__(self, field: str, asymmetry: float) -> None:
        self.asymmetry = asymmetry
        super().__init__(
            field,
            f"matrix is not skew-symmetric (max |J + J^T| = {asymmetry:.3g})",
            "J must satisfy J = -J^T",
        )


class NotInPcdClass(ConfigurationError):
    """A model violates an assumption of the Passive Configuration Decomposition.

    Attributes:
        assumption: the assumption that failed.
        residual: the measured violation.
    """

    def __init__(self, field: str, assumption: str, residual: float) -> None:
        self.assumption = assumption
        self.residual = residual
        super().__init__(
            field,
            f"model is outside the PCD class: {assumption} (violated by {residual:.3g})",
            "PCD requires A_s(r) to depend on r only and act on s only, M = M(r) and "
            "M_sr^T D_s = 0; change the model or its declared constraint",
        )


class MatchingConditionsFailed(ConfigurationError):
    """An underactuated IDA-PBC design does not satisfy its matching conditions.

    Attributes:
        condition: which condition failed (kinetic, potential, network).
        residual: the largest residual found.
        q: configuration where it failed.
        p: momenta where it failed.
    """

    def __init__(self, field: str, condition: str, residual: float, q: object, p: object) -> None:
        self.condition = condition
        self.residual = residual
        self.q = q
        self.p = p
        super().__init__(
            field,
            f"the {condition} matching condition fails: residual {residual:.3g} at q = {q}, "
            f"p = {p}",
            "the design cannot be realised by this input matrix; check M_d, J, V_d",
        )


class NotFound(ConfigurationError):
    """A named item (file, controller type, frame, ...) does not exist."""

    def __init__(self, field: str, kind: str, name: str, available: Sequence[str] = ()) -> None:
        self.kind = kind
        self.name = name
        self.available = list(available)
        fix = f"available: {', '.join(self.available)}" if self.available else ""
        super().__init__(field, f"{kind} '{name}' not found", fix)


class SimulationError(NhpbcError):
    """The integrator failed (not a divergence of the closed loop, which is a result)."""
