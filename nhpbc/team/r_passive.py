r"""The r-passivity team law of fully actuated arms (docs/theory.md §9.8).

After the idea of [deGroot2023] (§5 of the paper, and its public MATLAB and
C++ code, read but not copied): the arm is not made passive from the network
input to ż, as in §9.2, but to the *cooperative output*

.. math::  r = ż + λ z, \qquad ż = Ψᵀ q̇,

and the neighbours exchange r. The local law cancels the arm's dynamics in
two complementary parts of the joint space. With J⁺ = Ψ (ΨᵀΨ)⁻¹ and the
null-space projector P = I - J⁺Ψᵀ (symmetric, PΨ = 0), it asks for the joint
acceleration

.. math::

    a = J⁺ (τ_c - (λ + γ) ż - Ψ̇ᵀ q̇)
        - P (K_s q̇ + κ w + Ṗ (q̇ + ∇V_s)),
    \qquad w = P (q̇ + ∇V_s),

with V_s = ½ (q - q_s)ᵀ K_s (q - q_s) a posture potential that acts in the
null space only, and applies the computed torque

.. math::  τ = M a + Ṁ q̇ + ∂H/∂q

(so that ṗ = d(M q̇)/dt = M a + Ṁ q̇, i.e. q̈ = a). Then, exactly,

.. math::

    ṙ = τ_c - γ ż, \qquad ẇ = (I - P) Ṗ w - κ w,

because ΨᵀP = 0, PJ⁺ = 0 and PṖP = 0. With the storage

.. math::  S = ½ |r|² + ½ γ λ |z|² + ½ |w|²

the rate is Ṡ = rᵀτ_c - γ |ż|² - κ |w|² (wᵀ(I - P) = 0): the arm is passive
from τ_c to r, strictly in ż, and the null-space motion decays to the
gradient flow P q̇ = -P ∇V_s. Coupled by dampers on r,
τ_c,i = Σ_j W_ij (r_j - r_i) (no delay), Σ S_i falls at
-Σ γ_i |ż_i|² - Σ_edges |r_h - r_t|²_W and by LaSalle the arms come to rest
(ż = 0) with r_h = r_t, hence λ (z_h - z_t) = 0: consensus on z. Over the
scattering channel the damper sits at each end of the line (§9.8), so the
line's energy adds to Σ S_i and the sum is non-increasing for any constant
delay.

**Singularity push** (optional, the MATLAB code's ``getMom``; not passive).
The task-space law asks for any z̈, also at the edge of the workspace: two
arms at rest meet at the midpoint of their start positions (Σ τ_c = 0 makes
the mean of z̈ + (λ+γ) ż vanish), and in the peer's two-arm scenario that
point is 1.55 m from the first arm's base, beyond its 1.5 m reach. The peer
keeps the arms away from the singularity by bending τ_c: with the
manipulability m = √det(ΨᵀΨ), its task-space gradient direction
n = J⁺ᵀ ∇m / |J⁺ᵀ ∇m| and a smooth step k(m) (1 below m̄/2, 0 above m̄,
3s² - 2s³ between, s = 2 (m̄ - m)/m̄),

.. math::  τ_c ← τ_c + k (g_m n - \min(τ_cᵀ n, 0) n),

a push of g_m along n and the part of τ_c that drives m down removed. While
k > 0 it injects energy: the storage argument holds only where the push is
idle (the summaries say where it acted).

What is nhpbc's and not the peer's: the null-space part is the MATLAB code's
first-order form (w → 0) written with the projector and its exact rate, not
the C++ code's second-order form, which has no storage; Ψ̇ and Ṗ are central
differences along q̇ (step 1e-6 rad, error ≈ 1e-12), Ṁ q̇ comes from
Pinocchio's ∂M/∂q; the singularity push of the MATLAB code is not
implemented (ΨᵀΨ must stay invertible). Offsets and leaders are not
supported: the dampers couple r, whose rest value is λ z.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import numpy.typing as npt

from ..checks import as_matrix, as_vector, check_positive_definite
from ..controllers.controller import DesiredEnergy
from ..controllers.manipulator_controller import ManipulatorController
from ..exceptions import ConfigurationError
from ..linalg import mtv, mv, transpose
from ..models.model import ReducedState
from ..models.pinocchio_model import PinocchioModel
from .cooperative import CooperativeController, CooperativeVariable
from .graph import LocalCoupling

Array = npt.NDArray[np.float64]

#: Step of the central differences along q̇ [s] (Ψ̇ and Ṗ): error ≈ h² |q̇|³.
_STEP = 1e-6


class RPassiveController(CooperativeController):
    """r-passivity law of a fully actuated arm in a team (module docstring), over a batch axis."""

    #: Neighbours exchange r = ż + λ z, coupled by dampers (not springs on z).
    damper_coupling = True

    def __init__(
        self,
        model: PinocchioModel,
        variable: CooperativeVariable,
        coupling: LocalCoupling,
        lam: float = 1.0,
        gamma: float = 3.0,
        kappa: float = 1.0,
        posture: npt.ArrayLike | None = None,
        posture_weight: npt.ArrayLike | None = None,
        push_threshold: float | None = None,
        push_gain: float = 5.0,
        field: str = "controller",
    ) -> None:
        """Build the law.

        Args:
            model: the arm (fully actuated, from URDF).
            variable: its z and Ψ (a frame position).
            coupling: its local view of the graph (no offsets, no leader).
            lam: λ > 0 of r = ż + λ z [1/s].
            gamma: γ > 0, damping of ż in ṙ = τ_c - γ ż [1/s].
            kappa: κ > 0, rate of the null-space flow [1/s].
            posture: q_s of V_s [n] (default: zeros; unused without a weight).
            posture_weight: K_s [n, n] ⪰ 0 (default: no null-space potential).
            push_threshold: m̄ > 0 of the singularity push (default: no push).
            push_gain: g_m ≥ 0 of the push [m/s²].
            field: prefix of error messages (the controller's YAML path).
        """
        n = model.n
        for name, value in (("lambda", lam), ("gamma", gamma), ("kappa", kappa)):
            if not np.isfinite(value) or value <= 0.0:
                raise ConfigurationError(
                    f"{field}.{name}", f"must be positive (got {value})", "give a number > 0"
                )
        if variable.dim >= n:
            raise ConfigurationError(
                f"{field}.type",
                f"r_passive needs a z of fewer components than the arm's {n} joints",
                "use ida_pbc, or select fewer cooperative components",
            )
        offsets = [np.any(np.asarray(r) != 0.0) for _, _, r in coupling.neighbours]
        if any(offsets) or coupling.leader is not None:
            raise ConfigurationError(
                f"{field}.type",
                "r_passive couples r = ż + λ z by dampers: edge offsets and leaders are "
                "not supported",
                "use offset 0 and no leader, or ida_pbc",
            )
        # The inner law only carries the plumbing (modes, residuals, task point);
        # its torque is never applied.
        law = ManipulatorController(model, K_p=1.0, damping=1.0, frame=None, field=field)
        super().__init__(law, variable, coupling, 0.0, field=field)
        self.lam = np.array([float(lam)])
        self.gamma = np.array([float(gamma)])
        self.kappa = np.array([float(kappa)])
        if posture_weight is None:
            self.K_s = np.zeros((n, n))
        else:
            self.K_s = check_positive_definite(
                as_matrix(posture_weight, n, f"{field}.posture_weight"),
                f"{field}.posture_weight",
                semidefinite=True,
            )
        self.q_s = np.zeros(n) if posture is None else as_vector(posture, n, f"{field}.posture")
        if push_threshold is not None and not (np.isfinite(push_threshold) and push_threshold > 0):
            raise ConfigurationError(
                f"{field}.singularity_push.threshold",
                f"must be positive (got {push_threshold})",
                "give a manipulability > 0, or leave the push out",
            )
        if not np.isfinite(push_gain) or push_gain < 0.0:
            raise ConfigurationError(
                f"{field}.singularity_push.gain", f"must be ≥ 0 (got {push_gain})"
            )
        # Structure (one value for a batch): whether the push exists at all.
        self.push = push_threshold is not None
        self.push_threshold = np.array([push_threshold if self.push else 1.0])
        self.push_gain = np.array([float(push_gain)])

    # -- the law ------------------------------------------------------------

    def _projector(self, q: Array) -> tuple[Array, Array, Array, Array]:
        """(z, Ψ, J⁺, P) at q [..., n]."""
        z, Psi = self.variable.compute(q)
        Psi = np.broadcast_to(Psi, q.shape[:-1] + Psi.shape[-2:])
        J_pinv = np.swapaxes(np.linalg.solve(transpose(Psi) @ Psi, transpose(Psi)), -1, -2)
        P = np.eye(q.shape[-1]) - J_pinv @ transpose(Psi)  # J⁺ = Ψ (ΨᵀΨ)⁻¹ above
        return z, Psi, J_pinv, P

    def compute_manipulability(self, q: Array) -> Array:
        """M = √det(ΨᵀΨ) [...] (zero at a singular configuration)."""
        _, Psi = self.variable.compute(q)
        return np.sqrt(np.maximum(np.linalg.det(transpose(Psi) @ Psi), 0.0))  # type: ignore[no-any-return]

    def compute_push(self, q: Array, tau_c: Array) -> tuple[Array, Array]:
        """(τ_c bent by the singularity push [..., ℓ], its weight k [...]) (module docstring)."""
        m = self.compute_manipulability(q)
        m_bar = self.push_threshold[..., 0]
        s = np.clip(2.0 * (m_bar - m) / m_bar, 0.0, 1.0)
        k = s * s * (3.0 - 2.0 * s)
        if not np.any(k > 0.0):
            return tau_c, k
        h = _STEP
        n = q.shape[-1]
        grad = np.stack(
            [
                (self.compute_manipulability(q + h * e) - self.compute_manipulability(q - h * e))
                / (2.0 * h)
                for e in np.eye(n)
            ],
            axis=-1,
        )
        _, _, J_pinv, _ = self._projector(q)
        direction = mtv(J_pinv, grad)
        direction = direction / np.maximum(
            np.linalg.norm(direction, axis=-1, keepdims=True), 1e-300
        )
        inward = np.minimum(np.sum(tau_c * direction, axis=-1), 0.0)
        bent = tau_c + k[..., None] * (self.push_gain * direction - inward[..., None] * direction)
        return bent, k

    def compute_parts(self, state: ReducedState, tau_c: Array) -> dict[str, Array]:
        """Every term of the law at a state for the network input τ_c [..., ℓ]."""
        q, qdot = state.q, state.qdot
        push = np.zeros(q.shape[:-1])
        if self.push:
            tau_c, push = self.compute_push(q, tau_c)
        z, Psi, J_pinv, P = self._projector(q)
        h = _STEP
        _, Psi_p, _, P_p = self._projector(q + h * qdot)
        _, Psi_m, _, P_m = self._projector(q - h * qdot)
        Psi_dot = (Psi_p - Psi_m) / (2.0 * h)
        P_dot = (P_p - P_m) / (2.0 * h)
        z_dot = mtv(Psi, qdot)
        r = z_dot + self.lam * z
        grad_s = mv(self.K_s, q - self.q_s)
        v = qdot + grad_s
        w = mv(P, v)
        task = tau_c - (self.lam + self.gamma) * z_dot - mtv(Psi_dot, qdot)
        null = -mv(P, mv(self.K_s, qdot) + self.kappa * w + mv(P_dot, v))
        a = mv(J_pinv, task) + null
        dM = self.model.mass_matrix_jacobian(q)  # [..., n, n, n], last axis: ∂/∂q_k
        M_dot_qdot = np.einsum("...ijk,...k,...j->...i", dM, qdot, qdot)
        tau = mv(state.M, a) + M_dot_qdot + state.dH_dq
        return dict(
            z=z,
            z_dot=z_dot,
            r=r,
            w=w,
            a=a,
            tau=tau,
            Psi=Psi,
            P=P,
            Psi_dot=Psi_dot,
            tau_c=tau_c,
            push=push,
        )

    def compute_cooperative_output(self, state: ReducedState) -> Array:
        """R = ż + λ z [..., ℓ]: what the agent sends its neighbours."""
        z, Psi = self.variable.compute(state.q)
        return mtv(Psi, state.qdot) + self.lam * z

    def compute_team_input(
        self, state: ReducedState, mode: Any, u: Array, pull: Array | None = None
    ) -> Array:
        """τ [..., n] for the network input τ_c = u [..., ℓ] (dampers on r)."""
        return self.compute_parts(state, u)["tau"]

    def compute_storage(self, state: ReducedState) -> Array:
        """S = ½|r|² + ½γλ|z|² + ½|w|² [...] (module docstring)."""
        q, qdot = state.q, state.qdot
        z, Psi, _, P = self._projector(q)
        r = mtv(Psi, qdot) + self.lam * z
        w = mv(P, qdot + mv(self.K_s, q - self.q_s))
        gl = (self.gamma * self.lam)[..., 0]
        return 0.5 * (np.sum(r * r, axis=-1) + gl * np.sum(z * z, axis=-1) + np.sum(w * w, axis=-1))

    def compute_team_energy(self, state: ReducedState, mode: Any, u: Array) -> DesiredEnergy:
        """(S, ½γλ|z|²): the agent's storage, and its position-like part."""
        return self.compute_energy(state, mode)

    def compute_energy(self, state: ReducedState, mode: Any = None) -> DesiredEnergy:
        """(S, ½γλ|z|²) (module docstring)."""
        z = self.variable.compute(state.q)[0]
        gl = (self.gamma * self.lam)[..., 0]
        return DesiredEnergy(self.compute_storage(state), 0.5 * gl * np.sum(z * z, axis=-1))  # type: ignore[arg-type]

    def compute_input(
        self,
        state: ReducedState,
        mode: Any = None,
        neighbour_z: Any = None,
        neighbour_steering: Any = None,
    ) -> Array:
        """τ from the agent's state and its neighbours' r (given as ``neighbour_z``)."""
        if neighbour_z is None:
            raise TypeError("a team agent's input needs its neighbours' r")
        u = self.coupling.compute_input(self.compute_cooperative_output(state), neighbour_z)
        return self.compute_team_input(state, mode, u)

    def attach_repulsion(
        self, repulsion: Any, gyroscopic: float = 0.0, reference: float = 1.0
    ) -> None:
        """Avoidance is not part of this law."""
        raise ConfigurationError(
            "avoidance", "the r_passive law has no potential for the repulsion", "use ida_pbc"
        )

    def describe(self) -> str:
        """Short description."""
        return f"r_passive[{', '.join(self.neighbours)}] (λ = {float(self.lam.ravel()[0]):g})"
