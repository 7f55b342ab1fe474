r"""IDA-PBC of the normalised PVTOL aircraft (Acosta et al. 2005; THEORY §7).

Total energy shaping with a state-dependent desired inertia (c = cos θ,
s = sin θ),

.. math::

    M_d(θ) = \begin{bmatrix} k_1 ε c^2 + k_3 & k_1 ε c s & k_1 c \\
                             k_1 ε c s & -k_1 ε c^2 + k_3 & k_1 s \\
                             k_1 c & k_1 s & k_2 \end{bmatrix},

γ = k₁ - ε k₂, the gyroscopic term J = -(k₁γ/2) [[0, J₁, J₂], [-J₁, 0, J₃],
[-J₂, -J₃, 0]] with J₁ = wᵀ(2εc, 2εs, 1), J₂ = w₂, J₃ = -w₁ (w = M_d⁻¹ p),
and V_d = (g/γ)(1 - cos θ) + ½ (z - z*)ᵀ K_z (z - z*) on the cooperative
variable z = (x - (k₃/γ) s, y - ((k₃ - k₁ε)/γ)(1 - c)).

Note on J₁: THEORY §7 prints its first entry as -2εc; the kinetic matching
condition holds only with +2εc (derived in docs/theory.md and checked by
the tests at random states).

Damping on ż and the check of the three matching conditions are those of
:class:`~nhpbc.controllers.underactuated_controller.UnderactuatedController`.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from ..checks import check_positive
from ..exceptions import ConfigurationError
from ..linalg import solve
from ..models.model import ReducedState
from ..models.pvtol import PvtolModel
from .controller import Array
from .underactuated_controller import UnderactuatedController, UnderactuatedDesign


class PvtolDesign(UnderactuatedDesign):
    """The gains k₁, k₂, k₃ and the closed forms that depend only on them.

    Methods take q [..., 3]; the gains (and the design's copies of g and ε)
    may be arrays [N] after :func:`nhpbc.batching.stack`.
    """

    def __init__(self, model: PvtolModel, k1: float, k2: float, k3: float, field: str) -> None:
        self.eps = model.parameters.epsilon
        self.g = model.parameters.gravity
        self.k1 = check_positive(k1, f"{field}.k1")
        self.k2 = check_positive(k2, f"{field}.k2")
        self.k3 = check_positive(k3, f"{field}.k3")
        self.gamma = self.k1 - self.eps * self.k2
        if self.gamma <= 0.0:
            raise ConfigurationError(
                f"{field}.k2", f"γ = k1 - ε k2 = {self.gamma:.4g} must be > 0", "lower k2"
            )

    def desired_inertia(self, q: Array) -> tuple[Array, Array]:
        """M_d(θ) [..., 3, 3] and ∂M_d/∂q [..., 3, 3, 3] (only the θ column is non-zero)."""
        k1, k3, eps = self.k1, self.k3, self.eps
        theta = q[..., 2]
        c, s = np.cos(theta), np.sin(theta)
        k1_eps = k1 * eps
        M_d = np.empty(theta.shape + (3, 3))
        M_d[..., 0, 0] = k1_eps * c * c + k3
        M_d[..., 0, 1] = M_d[..., 1, 0] = k1_eps * c * s
        M_d[..., 0, 2] = M_d[..., 2, 0] = k1 * c
        M_d[..., 1, 1] = -k1_eps * c * c + k3
        M_d[..., 1, 2] = M_d[..., 2, 1] = k1 * s
        M_d[..., 2, 2] = self.k2
        dM = np.zeros(theta.shape + (3, 3, 3))
        dM[..., 0, 0, 2] = -2.0 * k1_eps * c * s
        dM[..., 0, 1, 2] = dM[..., 1, 0, 2] = k1_eps * (c * c - s * s)
        dM[..., 0, 2, 2] = dM[..., 2, 0, 2] = -k1 * s
        dM[..., 1, 1, 2] = 2.0 * k1_eps * c * s
        dM[..., 1, 2, 2] = dM[..., 2, 1, 2] = k1 * c
        return M_d, dM

    def interconnection(self, state: ReducedState) -> Array:
        """J(q, p) [..., 3, 3] (see the module docstring for the sign of J₁)."""
        M_d, _ = self.desired_inertia(state.q)
        w = solve(M_d, state.p_t)
        theta = state.q[..., 2]
        c, s = np.cos(theta), np.sin(theta)
        w0, w1, w2 = w[..., 0], w[..., 1], w[..., 2]
        scale = -0.5 * self.k1 * self.gamma
        J1 = scale * (2.0 * self.eps * (c * w0 + s * w1) + w2)
        J2, J3 = scale * w1, -scale * w0
        J = np.zeros(theta.shape + (3, 3))
        J[..., 0, 1], J[..., 1, 0] = J1, -J1
        J[..., 0, 2], J[..., 2, 0] = J2, -J2
        J[..., 1, 2], J[..., 2, 1] = J3, -J3
        return J

    def cooperative_variable(self, q: Array) -> tuple[Array, Array]:
        """z(q) [..., 2] and Ψ = (∂z/∂q)ᵀ [..., 3, 2]."""
        theta = q[..., 2]
        c, s = np.cos(theta), np.sin(theta)
        a = self.k3 / self.gamma
        b = (self.k3 - self.k1 * self.eps) / self.gamma
        z = np.empty(q.shape[:-1] + (2,))
        z[..., 0] = q[..., 0] - a * s
        z[..., 1] = q[..., 1] - b * (1.0 - c)
        Psi = np.zeros(theta.shape + (3, 2))
        Psi[..., 0, 0] = Psi[..., 1, 1] = 1.0
        Psi[..., 2, 0] = -a * c
        Psi[..., 2, 1] = -b * s
        return z, Psi

    def shaping_value(self, q: Array) -> Array:
        """V_s = (g/γ)(1 - cos θ) [...]."""
        return self.g / self.gamma * (1.0 - np.cos(q[..., 2]))  # type: ignore[no-any-return]

    def shaping_gradient(self, q: Array) -> Array:
        """∂V_s/∂q = (0, 0, (g/γ) sin θ) [..., 3]."""
        gradient = np.zeros(q.shape)
        gradient[..., 2] = self.g / self.gamma * np.sin(q[..., 2])
        return gradient

    def annihilator(self, q: Array) -> Array:
        """F^⊥ = (cos θ, sin θ, -ε) [..., 1, 3]."""
        theta = q[..., 2]
        rows = np.empty(theta.shape + (1, 3))
        rows[..., 0, 0] = np.cos(theta)
        rows[..., 0, 1] = np.sin(theta)
        rows[..., 0, 2] = -self.eps
        return rows

    def sample(self, rng: np.random.Generator) -> Array:
        """Configurations away from θ = ±π/2 (where M_d stays well conditioned)."""
        return np.concatenate([rng.uniform(-5.0, 5.0, 2), rng.uniform(-1.4, 1.4, 1)])

    def attitude_error(self, q: Array) -> float:
        """|θ| wrapped: the hover attitude is θ = 0."""
        return float(abs((q[2] + np.pi) % (2.0 * np.pi) - np.pi))

    def describe(self) -> str:
        """Short description."""
        gains = f"k1={self.k1:.4g}, k2={self.k2:.4g}, k3={self.k3:.4g}, γ={self.gamma:.4g}"
        return f"pvtol ida_pbc ({gains})"


class PvtolController(UnderactuatedController):
    """Hover control of the PVTOL aircraft by total energy shaping."""

    def __init__(
        self,
        model: PvtolModel,
        goal_z: npt.ArrayLike | None,
        K_z: npt.ArrayLike,
        K_d: npt.ArrayLike,
        k1: float = 2.0,
        k2: float | None = None,
        k3: float | None = None,
        damping: npt.ArrayLike = 0.0,
        field: str = "controller",
    ) -> None:
        """Build the law and check its matching conditions.

        Args:
            model: the aircraft.
            goal_z: z* [2], the hover point (z = (x, y) at θ = 0).
            K_z: stiffness on z [2, 2].
            K_d: damping on ż [2, 2].
            k1: gain k₁ (THEORY §7: 2).
            k2: gain k₂ (default 1/(1.5 ε)).
            k3: gain k₃ (default 5.1 k₁ ε).
            damping: K_v [2, 2] ⪰ 0 (default 0: all damping through K_d).
            field: prefix of error messages.

        Raises:
            MatchingConditionsFailed: a matching condition fails at a sampled state.
        """
        eps = model.parameters.epsilon
        design = PvtolDesign(
            model,
            k1,
            1.0 / (1.5 * eps) if k2 is None else k2,
            5.1 * k1 * eps if k3 is None else k3,
            field,
        )
        super().__init__(model, design, goal_z, K_z, K_d, damping, field)

    def compute_task_point(self, q: Array) -> Array:
        """(x, y, 0) for plots [..., 3]."""
        return np.stack([q[..., 0], q[..., 1], np.zeros_like(q[..., 0])], axis=-1)
