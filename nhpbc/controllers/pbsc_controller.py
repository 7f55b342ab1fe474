r"""PBSC baseline: passivity-based switching control (Lee 2007/2016), reconstructed.

The primary texts were not available; this is a reconstruction that
reproduces the path shape of the comparison figure of the thesis behind the
paper (docs/theory.md §5). It is documented as such and should not be cited as
Lee's exact law.

For a PCD model with navigation potential ``φ(s) = ½ (s - s*)^T K_s (s - s*)``:

- s-control: ``u_s = -B_s ν_s - D_s^T ∂φ/∂s`` (a force along the free directions);
- r-control: ``u_r = -B_r ṙ - K_r (r - r_d)``, a PD law to the current
  desired value ``r_d``;
- switching: ``r_d`` steps through a list of values (e.g. headings
  ``(0, -π/2)`` for a differential drive) each time translation stalls,
  ``‖ν_s‖ < ε_v`` and ``‖D_s^T ∂φ/∂s‖ < ε_g``, at least a dwell time after
  the previous switch. The list must make the D_s(r_i) span the s-space.

The reduced-space forces ``u`` are realised through the IDA-PBC law with
``M_d = M̃``, ``J = 0`` and ``V_d = φ(s) + ½ (r - r_d)^T K_r (r - r_d)``,
which gives exactly ``ṗ̃ = u`` plus the (cancelled) gyroscopic term; the
reconstruction keeps switching at the goal, where the stall condition holds
again and again, which is the chattering of the thesis figure.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import numpy.typing as npt

from ..checks import as_matrix, as_vector, check_positive, check_positive_definite
from ..exceptions import ConfigurationError
from ..linalg import mtv, mv, quadratic
from ..models.model import ReducedState
from ..models.pcd_model import PcdModel
from ..potentials.potential import Potential, SumPotential
from ..potentials.quadratic_potential import QuadraticPotential
from .controller import Array, GoalError
from .ida_pbc import IdaPbcController
from .pcd_controller import check_block_damping, pcd_goal_error


@dataclass(frozen=True)
class PbscSwitching:
    """When PBSC moves to the next desired r.

    Attributes:
        velocity_threshold: ε_v on ‖ν_s‖ [m/s].
        gradient_threshold: ε_g on ‖D_s^T ∂φ/∂s‖ [N].
        dwell_time: least time between two switches [s].
    """

    velocity_threshold: float = 0.02
    gradient_threshold: float = 0.02
    dwell_time: float = 0.5

    def __post_init__(self) -> None:
        check_positive(self.velocity_threshold, "switching.velocity_threshold")
        check_positive(self.gradient_threshold, "switching.gradient_threshold")
        check_positive(self.dwell_time, "switching.dwell_time")


class PbscMode(NamedTuple):
    """Index of the current desired r and the time it was selected, per member."""

    step: npt.NDArray[np.int64]  #: position in r_sequence [...]
    since: Array  #: time the current r_d was selected, per member [s]


class PbscController(IdaPbcController):
    """Reconstructed PBSC baseline (see module docstring)."""

    guard_names = ("stall_switch",)

    def __init__(
        self,
        model: PcdModel,
        goal_s: npt.ArrayLike,
        K_s: npt.ArrayLike,
        K_r: npt.ArrayLike,
        r_sequence: Sequence[npt.ArrayLike],
        damping: npt.ArrayLike | None = None,
        reduced_damping: npt.ArrayLike | None = None,
        switching: PbscSwitching | None = None,
        field: str = "controller",
        model_field: str = "model",
    ) -> None:
        """Build the law.

        Args:
            model: a PCD model.
            goal_s: s* [n - p].
            K_s: weight of the navigation potential φ [n - p, n - p].
            K_r: stiffness of the r PD law [p, p].
            r_sequence: desired values r_d visited in turn, starting with the first.
            damping: K_v [m, m] (input space).
            reduced_damping: blockdiag(B_s, B_r) [n - k, n - k] instead of K_v.
            switching: stall thresholds and dwell time.
            field: prefix of error messages.
            model_field: name of the model in error messages.
        """
        model.check_pcd_class(field=model_field)
        n_s, n_r = model.n_s, model.n_r
        self.goal_s = as_vector(goal_s, n_s, f"{field}.goal.s")
        self.K_s = check_positive_definite(as_matrix(K_s, n_s, f"{field}.K_s"), f"{field}.K_s")
        self.K_r = check_positive_definite(as_matrix(K_r, n_r, f"{field}.K_r"), f"{field}.K_r")
        if len(r_sequence) < 2:
            raise ConfigurationError(
                f"{field}.r_sequence", "needs at least two desired values to switch between"
            )
        self.r_sequence = [
            as_vector(r, n_r, f"{field}.r_sequence[{i}]") for i, r in enumerate(r_sequence)
        ]
        spanned = np.hstack([model.unconstrained_basis_s(r) for r in self.r_sequence])
        if np.linalg.matrix_rank(spanned, tol=1e-6) < n_s:
            raise ConfigurationError(
                f"{field}.r_sequence",
                "the free directions D_s(r_i) of these values do not span the s-space",
                "use values whose free directions are not parallel, e.g. headings 0 and -1.5708",
            )
        self.switching = switching or PbscSwitching()
        self.pcd_model = model
        self.navigation = QuadraticPotential(self.K_s, self.goal_s, range(n_s), model.n)
        self._potentials = [
            SumPotential(
                [self.navigation, QuadraticPotential(self.K_r, r, range(n_s, model.n), model.n)]
            )
            for r in self.r_sequence
        ]
        q_ref = np.zeros(model.n)
        S_ref = model.velocity_basis(q_ref)
        M_t = S_ref.T @ model.mass_matrix(q_ref) @ S_ref
        super().__init__(
            model, self._potentials[0], M_t, damping=damping, reduced_damping=reduced_damping
        )
        check_block_damping(
            self, f"{field}.K_v" if damping is not None else f"{field}.reduced_damping"
        )

    def initial_mode(self, t: float, state: ReducedState) -> PbscMode:
        """Start with the first desired r, every member."""
        batch = state.q.shape[:-1]
        return PbscMode(np.zeros(batch, dtype=np.int64), np.full(batch, float(t)))

    def _hold_terms(self, q: Array, mode: PbscMode | None) -> Array:
        """R - r_d of each member's current r_d [..., p]."""
        n_s = self.pcd_model.n_s
        targets = np.asarray(self.r_sequence)  # [steps, p]
        step = 0 if mode is None else mode.step
        return q[..., n_s:] - targets[step]  # type: ignore[no-any-return]

    def desired_potential_gradient(self, q: Array, mode: PbscMode | None = None) -> Array:
        """∂φ/∂q + K_r (r - r_d) [..., n] for each member's r_d."""
        gradient = self.navigation.compute_gradient(q)
        gradient[..., self.pcd_model.n_s :] += mv(self.K_r, self._hold_terms(q, mode))
        return gradient

    def desired_potential_value(self, q: Array, mode: PbscMode | None = None) -> Array:
        """φ(s) + ½ (r - r_d)ᵀ K_r (r - r_d) [...] for each member's r_d."""
        return self.navigation.compute_value(q) + 0.5 * quadratic(
            self.K_r, self._hold_terms(q, mode)
        )

    def potential_for(self, mode: PbscMode | None) -> Potential:
        """φ(s) + ½ (r - r_d)^T K_r (r - r_d) for one agent's current r_d."""
        return self._potentials[0 if mode is None else int(mode.step)]

    def compute_goal_error(self, q: Array) -> GoalError:
        """‖s - s*‖ (PBSC stabilises s only)."""
        return pcd_goal_error(self.pcd_model, self.goal_s, None, q)

    def branch_code(self, mode: PbscMode) -> npt.NDArray[np.int64]:
        """1 + index of the current r_d, per member."""
        return mode.step + 1

    def compute_guards(self, t: float, state: ReducedState, mode: PbscMode) -> Array:
        """Positive when translation has stalled and the dwell time is over [..., 1]."""
        n_s = self.pcd_model.n_s
        n_free = n_s - self.model.k
        D_s = state.S[..., :n_s, :n_free]
        force = mtv(D_s, self.navigation.compute_gradient(state.q)[..., :n_s])
        sw = self.switching
        guard = np.minimum(
            np.minimum(
                t - mode.since - sw.dwell_time,
                sw.velocity_threshold - np.linalg.norm(state.nu[..., :n_free], axis=-1),
            ),
            sw.gradient_threshold - np.linalg.norm(force, axis=-1),
        )
        return guard[..., None]  # type: ignore[no-any-return]

    def transition(
        self, t: float, state: ReducedState, mode: PbscMode, guard: int | npt.NDArray[np.int64]
    ) -> PbscMode:
        """Move to the next desired r (cyclically) where the guard fired (-1: stay)."""
        fired = np.asarray(guard) == 0
        step = np.where(fired, (mode.step + 1) % len(self.r_sequence), mode.step)
        return PbscMode(step.astype(np.int64), np.where(fired, float(t), mode.since))

    def describe(self) -> str:
        """Short description."""
        return "pbsc (reconstruction of Lee's switching rule)"
