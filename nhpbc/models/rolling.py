"""Rolling without sliding in the plane: the kinematics shared by wheeled models.

q = (x, y, θ); the point (x, y) cannot move sideways:
ẋ sin θ - ẏ cos θ = 0. In PCD form s = (x, y), r = θ,
A_s = (sin θ, -cos θ)ᵀ, D_s = (cos θ, sin θ)ᵀ (the heading) and
S = [[cos θ, 0], [sin θ, 0], [0, 1]]; all derivatives in closed form.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from ..linalg import matrix, vector
from .model import Array, ReducedState
from .pcd_model import PcdModel


class RollingModel(PcdModel):
    """Base of planar models whose reference point rolls along its heading."""

    n = 3
    k = 1
    n_r = 1
    coordinate_names = ("x", "y", "theta")

    def constraint_matrix_s(self, r: npt.NDArray) -> npt.NDArray:
        """A_s(θ) = (sin θ, -cos θ)^T [..., 2, 1]."""
        theta = r[..., 0]
        if np.iscomplexobj(r):
            return np.stack([np.sin(theta), -np.cos(theta)], axis=-1)[..., None]
        return matrix([[np.sin(theta)], [-np.cos(theta)]])

    def constraint_matrix_s_jacobian(self, r: Array) -> Array:
        """∂A_s/∂θ = (cos θ, sin θ)^T [..., 2, 1, 1]."""
        theta = r[..., 0]
        return matrix([[np.cos(theta)], [np.sin(theta)]])[..., None]

    def velocity_basis(self, q: npt.NDArray) -> npt.NDArray:
        """S(θ) = [[cos θ, 0], [sin θ, 0], [0, 1]] (closed form of blockdiag(D_s, 1))."""
        theta = q[..., 2]
        if np.iscomplexobj(q) or theta.ndim:
            S = np.zeros(theta.shape + (3, 2), dtype=np.result_type(q, float))
            S[..., 0, 0] = np.cos(theta)
            S[..., 1, 0] = np.sin(theta)
            S[..., 2, 1] = 1.0
            return S
        return matrix([[np.cos(theta), 0.0], [np.sin(theta), 0.0], [0.0, 1.0]])

    def velocity_basis_jacobian(self, q: Array) -> Array:
        """∂S/∂q: only ∂S_1/∂θ = (-sin θ, cos θ, 0) is non-zero."""
        theta = q[..., 2]
        dS = np.zeros(theta.shape + (3, 2, 3))
        dS[..., 0, 0, 2] = -np.sin(theta)
        dS[..., 1, 0, 2] = np.cos(theta)
        return dS

    def unconstrained_basis_s(self, r: npt.NDArray) -> npt.NDArray:
        """D_s(θ) = (cos θ, sin θ)^T: the heading [..., 2, 1]."""
        theta = r[..., 0]
        return np.stack([np.cos(theta), np.sin(theta)], axis=-1)[..., None]

    def unconstrained_basis_s_jacobian(self, r: Array) -> Array:
        """∂D_s/∂θ = (-sin θ, cos θ)^T [..., 2, 1, 1]."""
        theta = r[..., 0]
        return np.stack([-np.sin(theta), np.cos(theta)], axis=-1)[..., None, None]


def rolling_reduce(
    q: Array,
    p_t: Array,
    mass: Array | float,
    md: Array | float,
    me: Array | float,
    inertia: Array | float,
    F_t: list[list[Array | float]],
) -> ReducedState:
    r"""The reduced model of a planar rigid body rolling along its heading, in closed form.

    For q = (x, y, θ) of the rolling point, the body inertia
    M_b = [[m, 0, -m e], [0, m, m d], [-m e, m d, I₀]] (centre of mass at (d, e)
    in the body frame) rotated by T(θ) = blockdiag(R(θ), 1), and
    S = [[c, 0], [s, 0], [0, 1]] (docs/theory.md §11):

    .. math::

        \tilde M = \begin{bmatrix} m & -m e \\ -m e & I_0 \end{bmatrix}, \quad
        Y = m d\, ω \begin{bmatrix} 0 & 1 \\ -1 & 0 \end{bmatrix}, \quad
        \partial \tilde H / \partial q = 0,

    M̃ being constant. ``md``, ``me`` are m d and m e; ``F_t`` is the constant
    F̃ = Sᵀ F (rows of entries). Every argument may carry the batch axes. A test
    checks this against the generic construction of :class:`ConstrainedModel`.
    """
    theta = q[..., 2]
    c, s = np.cos(theta), np.sin(theta)
    batch = theta.shape
    on = bool(batch) or np.ndim(mass) > 0  # a batch axis (else plain numbers)
    p0, p1 = p_t[..., 0], p_t[..., 1]
    if not on:  # plain floats: cheaper entries for one agent
        c, s, p0, p1 = float(c), float(s), float(p0), float(p1)
    det = mass * inertia - me * me
    v = (inertia * p0 + me * p1) / det
    w = (me * p0 + mass * p1) / det
    m13, m23 = -(md * s + me * c), md * c - me * s
    M_t, F_t_, zero = _constants(mass, me, inertia, F_t, q.shape)
    return ReducedState(
        q=q,
        p_t=p_t,
        S=matrix([[c, 0.0], [s, 0.0], [0.0, 1.0]], on),
        M=matrix([[mass, 0.0, m13], [0.0, mass, m23], [m13, m23, inertia]], on),
        M_t=M_t,
        F_t=F_t_,
        nu=vector(v, w, batched=on),
        qdot=vector(c * v, s * v, w, batched=on),
        p=vector(v * mass * c + w * m13, v * mass * s + w * m23, -v * me + w * inertia, batched=on),
        Y=matrix([[0.0, md * w], [-md * w, 0.0]], on),
        dH_dq=zero,
        dV_dq=zero,
    )


#: M̃, F̃ and the zero ∂H̃/∂q of a batch whose members share their parameters,
#: by (parameters, shape of q): built once, handed out read-only.
_CONSTANTS: dict[tuple[object, ...], tuple[Array, Array, Array]] = {}


def _constants(
    mass: Array | float,
    me: Array | float,
    inertia: Array | float,
    F_t: list[list[Array | float]],
    shape: tuple[int, ...],
) -> tuple[Array, Array, Array]:
    """(M̃ [..., 2, 2], F̃ [..., 2, m], 0 [..., 3]) over the batch axes of ``shape``."""
    batch = shape[:-1]
    flat = (mass, me, inertia, *(e for row in F_t for e in row))
    shared = all(type(e) is not np.ndarray or e.ndim == 0 for e in flat)
    key = (*(float(e) for e in flat), len(F_t), shape) if shared else None
    if key is not None and key in _CONSTANTS:
        return _CONSTANTS[key]
    M_t = matrix([[mass, -me], [-me, inertia]])
    F_t_ = matrix(F_t)
    if batch and M_t.shape[:-2] != batch:
        M_t = np.broadcast_to(M_t, batch + M_t.shape[-2:])
    if batch and F_t_.shape[:-2] != batch:
        F_t_ = np.broadcast_to(F_t_, batch + F_t_.shape[-2:])
    zero = np.zeros(shape)
    for array in (M_t, F_t_, zero):
        array.flags.writeable = False
    if key is not None:
        if len(_CONSTANTS) > 64:
            _CONSTANTS.clear()
        _CONSTANTS[key] = (M_t, F_t_, zero)
    return M_t, F_t_, zero
