"""Small dense linear algebra with less call overhead than numpy.linalg.

The reduced models of wheeled robots have 1 to 3 reduced velocities; for
them ``np.linalg.solve`` spends most of its ~5 µs in dispatch. These
closed forms give the same result to round-off (tested) in about a fifth of
the time and fall back to numpy for larger systems.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

Array = npt.NDArray[np.float64]


def solve(A: Array, b: Array) -> Array:
    """Solve ``A x = b`` for a square ``A`` [d, d] and ``b`` [d] or [d, j]."""
    d = A.shape[0]
    if d == 1:
        return b / A[0, 0]  # type: ignore[no-any-return]
    if d == 2:
        a00, a01, a10, a11 = A[0, 0], A[0, 1], A[1, 0], A[1, 1]
        det = a00 * a11 - a01 * a10
        if det == 0.0:
            raise np.linalg.LinAlgError("Singular matrix")
        inverse = np.array([[a11, -a01], [-a10, a00]]) / det
        return inverse @ b  # type: ignore[no-any-return]
    return np.linalg.solve(A, b)  # type: ignore[return-value]
