"""Small dense linear algebra over a leading batch axis.

Every family in nhpbc is written once, for arrays with any number of
leading batch axes (``A`` [..., a, b], ``x`` [..., b]): a single agent has
none, a group of N agents has one. These helpers keep the equations
readable (``mv(M_d, w)`` for M_d w) and cheap for both cases:

- a matrix without batch axes (a gain shared by every member) is applied
  with one BLAS call, ``x @ A.T``, whatever the batch shape of ``x``;
- stacked matrices use ``np.einsum`` over the batch (for 2 × 2 and 3 × 3
  blocks several times faster than ``np.matmul``'s loop);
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
        return A @ x if x.ndim == 1 else x @ A.T  # type: ignore[no-any-return]
    # Stacked small matrices: einsum's loop is several times faster than matmul's.
    return np.einsum("...ab,...b->...a", A, x)  # type: ignore[no-any-return]


def mtv(A: Array, x: Array) -> Array:
    """Aᵀ x for ``A`` [..., a, b] and ``x`` [..., a]: [..., b]."""
    if A.ndim == 2:
        return A.T @ x if x.ndim == 1 else x @ A  # type: ignore[no-any-return]
    return np.einsum("...ab,...a->...b", A, x)  # type: ignore[no-any-return]


def dot(a: Array, b: Array) -> Array:
    """aᵀ b over the last axis: [...]."""
    if a.ndim == 1 and b.ndim == 1:
        return a @ b  # type: ignore[no-any-return]
    return np.sum(a * b, axis=-1)  # type: ignore[no-any-return]


def quadratic(A: Array, x: Array) -> Array:
    """xᵀ A x for ``A`` [..., a, a] and ``x`` [..., a]: [...]."""
    if A.ndim == 2 and x.ndim == 1:
        return x @ A @ x  # type: ignore[no-any-return]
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
        if A.ndim == 2 and b.ndim == 1:  # one agent: the inverse in floats, then one product
            (a00, a01), (a10, a11) = A.tolist()
            det = a00 * a11 - a01 * a10
            if det == 0.0:
                raise np.linalg.LinAlgError("Singular matrix")
            return (np.array([[a11, -a01], [-a10, a00]]) / det) @ b  # type: ignore[no-any-return]
        a00, a01, a10, a11 = A[..., 0, 0], A[..., 0, 1], A[..., 1, 0], A[..., 1, 1]
        det = a00 * a11 - a01 * a10
        if np.any(det == 0.0):
            raise np.linalg.LinAlgError("Singular matrix")
        b0, b1 = b[..., 0], b[..., 1]
        # Entries of the inverse first, as the product above rounds them.
        i00, i01, i10, i11 = a11 / det, -a01 / det, -a10 / det, a00 / det
        return vector(i00 * b0 + i01 * b1, i10 * b0 + i11 * b1, batched=True)
    if A.ndim == 2 and b.ndim == 1:
        return np.linalg.solve(A, b)  # type: ignore[no-any-return]
    # numpy's gufunc broadcasts the batch axes itself; a contiguous
    # right-hand side (no broadcast_arrays) is twice as fast and gives each
    # member bit for bit the result of its own solve.
    return np.linalg.solve(A, b[..., None])[..., 0]  # type: ignore[no-any-return]


def solve_columns(A: Array, B: Array) -> Array:
    """Solve ``A X = B`` for ``A`` [..., d, d] and a matrix ``B`` [..., d, j]."""
    return transpose(solve(A[..., None, :, :], transpose(B)))


def _batch_shape(entries: list[Array | float]) -> tuple[int, ...]:
    """The broadcast shape of the array entries (usually one shape, found without broadcasting)."""
    shapes = {entry.shape for entry in entries if type(entry) is np.ndarray}
    if len(shapes) == 1:
        return shapes.pop()
    others = (np.shape(e) for e in entries if type(e) is not np.ndarray)
    return np.broadcast_shapes(*shapes, *others)


def _filled(entries: list[Array | float], batch: tuple[int, ...]) -> Array:
    """[..., len(entries)]: the entries along a last axis (zero entries are not written)."""
    out = np.zeros(batch + (len(entries),))
    for i, entry in enumerate(entries):  # one assignment per entry: no temporary stacks
        if type(entry) is np.ndarray or entry != 0.0:
            out[..., i] = entry
    return out


def vector(*entries: Array | float, batched: bool | None = None) -> Array:
    """The vector [..., d] of ``entries`` (scalars, or arrays over the batch axes).

    One agent's entries are scalars: one ``np.array`` call, much cheaper than
    stacking; a batch's entries are written into one array along a new last
    axis. ``batched`` says which (None: look at the entries).
    """
    if batched is None:
        batched = any(isinstance(entry, np.ndarray) and entry.ndim for entry in entries)
    if not batched:
        return np.array(entries, dtype=float)
    flat = list(entries)
    return _filled(flat, _batch_shape(flat))


def matrix(rows: list[list[Array | float]], batched: bool | None = None) -> Array:
    """The matrix [..., a, b] of nested ``rows`` of entries (scalars or arrays over the batch).

    ``batched`` as for :func:`vector`.
    """
    if batched is None:
        batched = any(isinstance(e, np.ndarray) and e.ndim for row in rows for e in row)
    if not batched:
        return np.array(rows, dtype=float)
    flat = [entry for row in rows for entry in row]
    batch = _batch_shape(flat)
    return _filled(flat, batch).reshape(batch + (len(rows), len(rows[0])))
