"""Small dense linear algebra over a leading batch axis.

Every family in nhpbc is written once, for arrays with any number of
leading batch axes (``A`` [..., a, b], ``x`` [..., b]): a single agent has
none, a group of N agents has one. These helpers keep the equations
readable (``mv(M_d, w)`` for M_d w) and cheap for both cases:

- a matrix without batch axes (a gain shared by every member) is applied
  with one BLAS call, ``x @ A.T``, whatever the batch shape of ``x``;
- stacked matrices use ``np.matmul`` over the batch;
- 1 × 1 and 2 × 2 systems are solved in closed form: for the reduced models
  of wheeled robots ``np.linalg.solve`` spends most of its time in dispatch.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

Array = npt.NDArray[np.float64]


def mv(A: Array, x: Array) -> Array:
    """A x for ``A`` [..., a, b] and ``x`` [..., b]: [..., a]."""
    if A.ndim == 2:
        return x @ A.T  # type: ignore[no-any-return]
    return np.matmul(A, x[..., None])[..., 0]  # type: ignore[no-any-return]


def mtv(A: Array, x: Array) -> Array:
    """Aᵀ x for ``A`` [..., a, b] and ``x`` [..., a]: [..., b]."""
    if A.ndim == 2:
        return x @ A  # type: ignore[no-any-return]
    return np.matmul(x[..., None, :], A)[..., 0, :]  # type: ignore[no-any-return]


def quadratic(A: Array, x: Array) -> Array:
    """xᵀ A x for ``A`` [..., a, a] and ``x`` [..., a]: [...]."""
    return np.sum(x * mv(A, x), axis=-1)  # type: ignore[no-any-return]


def transpose(A: Array) -> Array:
    """Aᵀ over the last two axes."""
    return np.swapaxes(A, -1, -2)


def solve(A: Array, b: Array) -> Array:
    """Solve ``A x = b`` for ``A`` [..., d, d] and ``b`` [..., d].

    Closed forms for d = 1 and d = 2 (same result as ``np.linalg.solve`` to
    round-off, tested); a singular 2 × 2 system raises ``LinAlgError`` as
    numpy does.
    """
    d = A.shape[-1]
    if d == 1:
        return b / A[..., 0]  # type: ignore[no-any-return]
    if d == 2:
        a00, a01, a10, a11 = A[..., 0, 0], A[..., 0, 1], A[..., 1, 0], A[..., 1, 1]
        det = a00 * a11 - a01 * a10
        if np.any(det == 0.0):
            raise np.linalg.LinAlgError("Singular matrix")
        b0, b1 = b[..., 0], b[..., 1]
        x = np.empty(np.broadcast_shapes(np.shape(det), b.shape[:-1]) + (2,))
        x[..., 0] = (a11 * b0 - a01 * b1) / det
        x[..., 1] = (a00 * b1 - a10 * b0) / det
        return x
    if A.ndim == 2 and b.ndim == 1:
        return np.linalg.solve(A, b)  # type: ignore[no-any-return]
    # numpy's gufunc broadcasts the batch axes itself; a contiguous
    # right-hand side (no broadcast_arrays) is twice as fast and gives each
    # member bit for bit the result of its own solve.
    return np.linalg.solve(A, b[..., None])[..., 0]  # type: ignore[no-any-return]


def solve_columns(A: Array, B: Array) -> Array:
    """Solve ``A X = B`` for ``A`` [..., d, d] and a matrix ``B`` [..., d, j]."""
    return transpose(solve(A[..., None, :, :], transpose(B)))


def batch_shape(q: Array) -> tuple[int, ...]:
    """The leading batch axes of a configuration ``q`` [..., n]."""
    return q.shape[:-1]  # type: ignore[no-any-return]
