"""Validation of user-supplied arrays: shapes, symmetry, definiteness.

Each check names the field it is checking so that an error reaches the user
as ``field: problem (fix)``.
"""

from __future__ import annotations

import functools

import numpy as np
import numpy.typing as npt

from .exceptions import ConfigurationError, NotPositiveDefinite, NotSkewSymmetric, ShapeError

Array = npt.NDArray[np.float64]


def as_vector(value: npt.ArrayLike, size: int, field: str) -> Array:
    """Return ``value`` as a float vector of length ``size``.

    A scalar is accepted when ``size == 1``.
    """
    array = np.atleast_1d(np.asarray(value, dtype=float))
    if array.shape != (size,):
        raise ShapeError(field, (size,), array.shape)
    if not np.all(np.isfinite(array)):
        raise ConfigurationError(field, "contains a non-finite value", "use finite numbers")
    return array


def as_matrix(value: npt.ArrayLike, size: int, field: str) -> Array:
    """Return ``value`` as a ``(size, size)`` float matrix.

    A scalar gives ``value * I``, a vector of length ``size`` gives
    ``diag(value)``, a nested list gives the matrix itself.
    """
    array = np.asarray(value, dtype=float)
    if array.ndim == 0:
        array = float(array) * np.eye(size)
    elif array.ndim == 1:
        if array.shape != (size,):
            raise ShapeError(field, (size,), array.shape)
        array = np.diag(array)
    if array.shape != (size, size):
        raise ShapeError(field, (size, size), array.shape)
    if not np.all(np.isfinite(array)):
        raise ConfigurationError(field, "contains a non-finite value", "use finite numbers")
    return array


def check_positive_definite(matrix: Array, field: str, semidefinite: bool = False) -> Array:
    """Raise unless ``matrix`` is symmetric positive (semi)definite."""
    values = np.ascontiguousarray(matrix, dtype=float)  # the key's bytes are float64
    symmetric, min_eig = _definiteness(values.tobytes(), values.shape)
    if not symmetric:
        raise NotPositiveDefinite(field, float("nan"), symmetric=False)
    if min_eig < 0.0 or (not semidefinite and min_eig <= 0.0):
        raise NotPositiveDefinite(field, min_eig)
    return matrix


@functools.lru_cache(maxsize=256)
def _definiteness(data: bytes, shape: tuple[int, ...]) -> tuple[bool, float]:
    """(symmetric to 1e-12, smallest eigenvalue) of a float matrix given by its bytes.

    Cached: a team of a thousand robots gives every one the same gains, and
    each law checks several of them.
    """
    matrix = np.frombuffer(data, dtype=float).reshape(shape)
    scale = max(1.0, float(np.max(np.abs(matrix)))) if matrix.size else 1.0
    if matrix.size and np.max(np.abs(matrix - matrix.T)) > 1e-12 * scale:
        return False, float("nan")
    return True, float(np.min(np.linalg.eigvalsh(matrix))) if matrix.size else 1.0


def check_skew(matrix: Array, field: str) -> Array:
    """Raise unless ``matrix`` is skew-symmetric."""
    asymmetry = float(np.max(np.abs(matrix + matrix.T))) if matrix.size else 0.0
    if asymmetry > 1e-12 * max(1.0, float(np.max(np.abs(matrix)))):
        raise NotSkewSymmetric(field, asymmetry)
    return matrix


def check_positive(value: float, field: str) -> float:
    """Raise unless ``value`` is a finite number > 0."""
    if not np.isfinite(value) or value <= 0.0:
        raise ConfigurationError(field, f"must be > 0, got {value}", "give a positive number")
    return float(value)
