r"""Models in the class of the Passive Configuration Decomposition (docs/theory.md §3).

The configuration splits as ``q = (s, r)`` with ``s`` [n - p] constrained and
``r`` [p] free, and the constraint ``A_s(r)^T ṡ = 0`` depends on ``r`` only
and acts on ``s`` only (paper eq. constraint_on_s). Then

.. math::

    A(q) = \begin{bmatrix} A_s(r) \\ 0_{p \times k} \end{bmatrix}, \qquad
    S(q) = \begin{bmatrix} D_s(r) & 0 \\ 0 & I_p \end{bmatrix},

with ``D_s`` [n - p, n - p - k] spanning the kernel of ``A_s^T``. The reduced
coordinates are ``ν = (ν_s, ṙ)``. PCD further needs ``M = M(r)`` and
``M_sr^T D_s = 0`` (paper eq. mass_assumption); :meth:`PcdModel.check_pcd_class`
verifies all of these numerically.
"""

from __future__ import annotations

from abc import abstractmethod
from collections.abc import Hashable

import numpy as np
import numpy.typing as npt

from ..exceptions import NotInPcdClass
from .model import Array, ConstrainedModel, complex_step_jacobian

#: Signatures of models that passed :meth:`PcdModel.check_pcd_class`.
_CHECKED: set[Hashable] = set()


class PcdModel(ConstrainedModel):
    """A constrained model with the PCD structure ``q = (s, r)``.

    Subclasses set ``n``, ``k``, ``m``, ``n_r`` (= p) and implement
    :meth:`mass_matrix`, :meth:`input_matrix` and :meth:`constraint_matrix_s`.
    """

    n_r: int

    @property
    def n_s(self) -> int:
        """Number of constrained coordinates ``s``."""
        return self.n - self.n_r

    def split(self, q: Array) -> tuple[Array, Array]:
        """``(s, r)`` parts of ``q``."""
        return q[: self.n_s], q[self.n_s :]

    @abstractmethod
    def constraint_matrix_s(self, r: npt.NDArray) -> npt.NDArray:
        """A_s(r) [n - p, k], of full column rank k."""

    def constraint_matrix_s_jacobian(self, r: Array) -> Array:
        """∂A_s/∂r [n - p, k, p]; the last axis indexes r."""
        return complex_step_jacobian(self.constraint_matrix_s, r)

    def unconstrained_basis_s(self, r: npt.NDArray) -> npt.NDArray:
        """D_s(r) [n - p, n - p - k] with D_s^T A_s = 0 (paper eq. distribution_ds).

        The default, for one free direction (n - p - k = 1), is the generalized
        cross product of the columns of A_s: entry i is det([A_s, e_i]). It is
        smooth and global wherever A_s has full column rank. With more free
        directions the projection construction of the base class is used.
        """
        A_s = self.constraint_matrix_s(r)
        n_s, k = A_s.shape
        if n_s - k == 1:
            columns = []
            for i in range(n_s):
                e_i = np.zeros((n_s, 1), dtype=A_s.dtype)
                e_i[i, 0] = 1.0
                columns.append(np.linalg.det(np.hstack([A_s, e_i])))
            return np.stack(columns).reshape(n_s, 1)
        A0 = np.asarray(self.constraint_matrix_s(np.zeros(self.n_r)), dtype=float)
        from scipy.linalg import null_space

        N0 = null_space(A0.T)
        return N0 - A_s @ np.linalg.solve(A_s.T @ A_s, A_s.T @ N0)

    def unconstrained_basis_s_jacobian(self, r: Array) -> Array:
        """∂D_s/∂r [n - p, n - p - k, p]."""
        return complex_step_jacobian(self.unconstrained_basis_s, r)

    # -- the full-configuration pieces, assembled from the blocks --------

    def constraint_matrix(self, q: npt.NDArray) -> npt.NDArray:
        """A(q) = [A_s(r); 0]."""
        A_s = self.constraint_matrix_s(q[self.n_s :])
        return np.vstack([A_s, np.zeros((self.n_r, self.k), dtype=A_s.dtype)])

    def velocity_basis(self, q: npt.NDArray) -> npt.NDArray:
        """S(q) = blockdiag(D_s(r), I_p)."""
        D_s = self.unconstrained_basis_s(q[self.n_s :])
        n_free = self.n_s - self.k
        S = np.zeros((self.n, n_free + self.n_r), dtype=D_s.dtype)
        S[: self.n_s, :n_free] = D_s
        S[self.n_s :, n_free:] = np.eye(self.n_r)
        return S

    def velocity_basis_jacobian(self, q: Array) -> Array:
        """∂S/∂q: only the D_s block varies, and only with r."""
        n_free = self.n_s - self.k
        dS = np.zeros((self.n, n_free + self.n_r, self.n))
        dS[: self.n_s, :n_free, self.n_s :] = self.unconstrained_basis_s_jacobian(q[self.n_s :])
        return dS

    # -- class check -------------------------------------------------------

    def check_pcd_class(
        self, field: str = "model", samples: int = 16, seed: int = 0, tol: float = 1e-9
    ) -> None:
        """Verify the PCD assumptions at seeded random states.

        Checks, at each sample: A has zero rows in r and does not change with
        s; A_s has full column rank; D_s^T A_s = 0 and D_s has full rank;
        M does not change with s; M_sr^T D_s = 0.

        A model that has passed once is not checked again: a team of a
        thousand copies of one robot is checked once (see
        :meth:`pcd_signature`).

        Raises:
            NotInPcdClass: naming the assumption that fails.
        """
        signature = self.pcd_signature()
        key = None if signature is None else (type(self), signature, samples, seed, tol)
        if key is not None and key in _CHECKED:
            return
        self._check_pcd_class(field, samples, seed, tol)
        if key is not None:
            _CHECKED.add(key)

    def pcd_signature(self) -> Hashable | None:
        """What determines this model's A(q) and M(q), hashable; None: check every instance."""
        return None

    def _check_pcd_class(self, field: str, samples: int, seed: int, tol: float) -> None:
        rng = np.random.default_rng(seed)
        n_s = self.n_s
        for _ in range(samples):
            q = np.concatenate([rng.uniform(-5.0, 5.0, n_s), rng.uniform(-np.pi, np.pi, self.n_r)])
            q_shifted = q.copy()
            q_shifted[:n_s] += rng.uniform(-5.0, 5.0, n_s)
            A = np.asarray(self.constraint_matrix(q), dtype=float)
            M = np.asarray(self.mass_matrix(q), dtype=float)
            scale_M = max(1.0, float(np.max(np.abs(M))))
            residual = float(np.max(np.abs(A[n_s:]))) if self.n_r else 0.0
            if residual > tol:
                raise NotInPcdClass(field, "the constraint acts on s only", residual)
            residual = float(np.max(np.abs(self.constraint_matrix(q_shifted) - A)))
            if residual > tol:
                raise NotInPcdClass(field, "the constraint depends on r only", residual)
            A_s = A[:n_s]
            sv = np.linalg.svd(A_s, compute_uv=False)
            if sv.size and sv[-1] < 1e-9 * max(1.0, sv[0]):
                raise NotInPcdClass(field, "A_s(r) has full column rank", float(sv[-1]))
            D_s = np.asarray(self.unconstrained_basis_s(q[n_s:]), dtype=float)
            residual = float(np.max(np.abs(D_s.T @ A_s))) if D_s.size else 0.0
            if residual > tol:
                raise NotInPcdClass(field, "D_s^T A_s = 0", residual)
            if D_s.size and np.linalg.matrix_rank(D_s) < n_s - self.k:
                raise NotInPcdClass(field, "D_s has full column rank", 0.0)
            residual = float(np.max(np.abs(self.mass_matrix(q_shifted) - M)))
            if residual > tol * scale_M:
                raise NotInPcdClass(field, "M depends on r only", residual)
            M_sr = M[:n_s, n_s:]
            residual = float(np.max(np.abs(M_sr.T @ D_s))) if M_sr.size else 0.0
            if residual > tol * scale_M:
                raise NotInPcdClass(field, "M_sr^T D_s = 0", residual)
