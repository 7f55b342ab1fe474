r"""The proposed controller: IDA-PBC + PCD with the non-smooth potential.

Paper §4 (docs/theory.md §3–4). For a model in the PCD class, with block-diagonal
``M_d = blockdiag(M_ds, M_dr)``, ``J = blockdiag(J_s, J_r)`` and damping
that is block diagonal in the reduced coordinates, the law of
:class:`~nhpbc.controllers.IdaPbcController` is used with

- ``V_ds = ½ (s - s*)^T Q_s (s - s*)`` (paper eq. Vds), and
- branch 1: ``V_dr = ½ v_ω^T Q_r v_ω`` with ``v_ω = A_s^T ∂V_ds/∂s``;
  branch 2, once ``‖s - s*‖ < s^d`` and ``‖ṡ‖ < ṡ^d``:
  ``V_dr = ½ (r - r*)^T Q_r* (r - r*)`` (paper eq. V_dr_branch).

With no orientation goal (``r* = None``, "θ free") the law stays in branch 1.
The full gradient ∂V_d/∂q is used (the paper's "orthogonality" holds only
when D_s^T Hess(V_ds) A_s = 0).

Stalls. Branch 1 has spurious equilibria where the free directions are
orthogonal to g = ∂V_ds/∂s ≠ 0 (docs/theory.md §6.1); the paper's proof misses them.
The *re-aim* remedy (:class:`StallEscape`; on by default in scenario files,
off unless given in Python) adds a
third mode: when the robot is at rest, away from the goal and abeam of g, the
desired potential becomes ``V_d = ½ (r - r_a)^T Q_a (r - r_a)`` where ``r_a``
minimises ``‖A_s(r)^T ĝ‖² / ‖A_s(r)‖²`` (free directions along g). V_ds is
left out in this mode, so s stays where it stopped (only damping acts on
it) and ``r_a`` stays valid while r turns. Once aligned and slow, the law
returns to branch 1, whose s-force now drives the robot along the line to
the goal; for a robot without avoidance and Q_s = c I the return also waits
until H_d of branch 1 has fallen below a fixed fraction of its value at the
stall, which makes the number of re-aims finite (docs/theory.md §6.3). H_d
may jump at these switches, as at any branch change; inside
each mode it does not rise.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import numpy.typing as npt

from ..checks import as_matrix, as_vector, check_positive, check_positive_definite, check_skew
from ..exceptions import ConfigurationError
from ..linalg import mtv, mv, quadratic
from ..models.model import ReducedState
from ..models.pcd_model import PcdModel
from ..potentials.potential import Potential, SumPotential
from ..potentials.quadratic_potential import CappedQuadraticPotential, QuadraticPotential
from ..potentials.steering_potential import SteeringPotential
from .controller import Array, GoalError
from .ida_pbc import IdaPbcController

#: Branch codes written to logs.
STEER, HOLD, REAIM = 1, 2, 3

#: Natural frequency × sample period of the heading loop that ``steering_limit: auto``
#: allows (:meth:`PcdController.heading_limit`): 0.2 kept the exactly symmetric
#: swap of 8 robots at 100 Hz bounded, 0.48 did not (docs/theory.md §10.6).
HEADING_RATIO = 0.2


@dataclass(frozen=True)
class BranchSwitch:
    """Switch from branch 1 to branch 2 (paper: stopping criteria s^d, ṡ^d).

    Attributes:
        position_threshold: s^d, on ‖s - s*‖ [m].
        velocity_threshold: ṡ^d, on ‖ṡ‖ [m/s].
    """

    position_threshold: float = 0.01
    velocity_threshold: float = 0.01

    def __post_init__(self) -> None:
        check_positive(self.position_threshold, "switch.position_threshold")
        check_positive(self.velocity_threshold, "switch.velocity_threshold")


@dataclass(frozen=True)
class StallEscape:
    """The re-aim remedy for the spurious equilibria of branch 1.

    The two thresholds that decide what counts as a stall are tied to the
    run's tolerances (:meth:`for_tolerances`, what a scenario file uses): a
    rest closer to the goal than ``min_distance`` is left alone, so
    ``min_distance`` must be smaller than the position tolerance, or a robot
    could rest between the two for ever, neither re-aimed nor converged (a
    dead band). The defaults here are those of the default tolerances
    (position 1 cm, rest speed 1e-3).

    Attributes:
        velocity_threshold: ‖ν‖ below which the robot counts as at rest.
        abeam_threshold: |cos| of the angle between the free directions and
            g below which the robot counts as abeam.
        aligned_threshold: |cos| above which re-aiming may end.
        rate_threshold: ‖ṙ‖ below which re-aiming may end [rad/s].
        min_distance: ‖s - s*‖ above which a rest counts as a stall [m].
        weight: Q_a [p, p] of the re-aim potential (scalar = multiple of I).
    """

    velocity_threshold: float = 1e-3
    abeam_threshold: float = 0.05
    aligned_threshold: float = 0.999
    rate_threshold: float = 0.05
    min_distance: float = 0.005
    weight: float | list[float] | list[list[float]] = 1.0

    #: min_distance as a fraction of the position tolerance (:meth:`for_tolerances`).
    DISTANCE_FRACTION = 0.5

    def __post_init__(self) -> None:
        check_positive(self.velocity_threshold, "stall_escape.velocity_threshold")
        check_positive(self.abeam_threshold, "stall_escape.abeam_threshold")
        check_positive(self.min_distance, "stall_escape.min_distance")
        check_positive(self.rate_threshold, "stall_escape.rate_threshold")
        if not self.abeam_threshold < self.aligned_threshold < 1.0:
            raise ConfigurationError(
                "stall_escape.aligned_threshold",
                "must lie between abeam_threshold and 1",
                "e.g. abeam_threshold 0.05, aligned_threshold 0.999",
            )

    @classmethod
    def for_tolerances(cls, position: float, rest_speed: float, **settings: object) -> StallEscape:
        """The remedy whose stall test agrees with the tolerances of a run.

        ``min_distance`` defaults to half the position tolerance [m] and
        ``velocity_threshold`` to the rest speed; ``settings`` may set any
        field, but a ``min_distance`` at or above ``position`` is refused
        (the dead band of the class docstring).

        Raises:
            ConfigurationError: ``min_distance`` ≥ ``position``, naming
                ``stall_escape.min_distance``.
        """
        given = {key: value for key, value in settings.items() if value is not None}
        given.setdefault("min_distance", cls.DISTANCE_FRACTION * position)
        given.setdefault("velocity_threshold", rest_speed)
        escape = cls(**given)  # type: ignore[arg-type]
        if escape.min_distance >= position:
            raise ConfigurationError(
                "stall_escape.min_distance",
                f"{escape.min_distance:g} m is not below tolerances.position {position:g} m: "
                "a robot could rest between the two for ever, neither re-aimed nor converged",
                f"leave it out (default {cls.DISTANCE_FRACTION:g} x tolerances.position) "
                "or make it smaller than tolerances.position",
            )
        return escape


def wrap(angle: Array) -> Array:
    """Angles wrapped to [-π, π)."""
    return (angle + np.pi) % (2.0 * np.pi) - np.pi


class PcdMode(NamedTuple):
    """Mode of the proposed controller, over the batch (a member per entry).

    The potential of each branch is the controller's: branch 1 its steering
    potential, branch 2 V_ds + the hold term, branch 3 the re-aim potential
    around ``aim``.
    """

    branch: npt.NDArray[np.int64]  #: STEER (1), HOLD (2) or REAIM (3) [...]
    aim: Array  #: r_a, the r being re-aimed to [..., p] (NaN outside REAIM)
    #: W_s, the branch-1 storage H_d when the re-aim began [...] (NaN outside
    #: REAIM; None: not recorded, the energy condition of the exit is skipped)
    level: Array | None = None


def _block_diagonal(upper: Array, lower: Array) -> Array:
    a, b = upper.shape[0], lower.shape[0]
    out = np.zeros((a + b, a + b))
    out[:a, :a] = upper
    out[a:, a:] = lower
    return out


def pcd_goal_error(model: PcdModel, goal_s: Array, goal_r: Array | None, q: Array) -> GoalError:
    """‖s - s*‖ and, with an orientation goal, max |wrap(r - r*)| (one agent)."""
    n_s = model.n_s
    position = float(np.linalg.norm(q[:n_s] - goal_s))
    if goal_r is None:
        return GoalError(position, None, None)
    wrapped = (q[n_s:] - goal_r + np.pi) % (2.0 * np.pi) - np.pi
    return GoalError(position, float(np.max(np.abs(wrapped))), None)


#: (model class, model signature, damping) combinations that passed check_block_damping.
_BLOCK_DAMPING_CHECKED: set[tuple[object, ...]] = set()


def check_block_damping(controller: IdaPbcController, field: str, samples: int = 8) -> None:
    """Raise unless F̃ K_v F̃^T is block diagonal in (ν_s, ṙ) (docs/theory.md §3).

    The PCD split of the closed loop into an s-system and an r-system needs
    damping that does not couple them (for a differential drive: equal wheel
    damping).
    """
    model = controller.model
    signature = getattr(model, "pcd_signature", lambda: None)()
    key = None
    if signature is not None:
        gains = [g.tobytes() for g in (controller.K_v, controller.B) if g is not None]
        key = (type(model), signature, controller.K_v is None, *gains)
        if key in _BLOCK_DAMPING_CHECKED:
            return  # a team of copies of one robot and one damping is checked once
    n_r = int(model.n_r)  # type: ignore[attr-defined]
    n_free = model.n - model.k - n_r
    rng = np.random.default_rng(1)
    for _ in range(samples):
        q = rng.uniform(-np.pi, np.pi, model.n)
        state = model.reduce(q, np.zeros(model.n - model.k))
        B = controller.reduced_damping(state)
        coupling = float(np.max(np.abs(B[:n_free, n_free:])))
        if coupling > 1e-9 * max(1.0, float(np.max(np.abs(B)))):
            raise ConfigurationError(
                field,
                f"damping couples the s and r subsystems (|off-diagonal block| {coupling:.3g})",
                "PCD needs F̃ K_v F̃^T block diagonal: use equal wheel damping or reduced_damping",
            )
    if key is not None:
        _BLOCK_DAMPING_CHECKED.add(key)


class GyroscopicInterconnection:
    r"""J(q) = J₀ + γ σ(q) E: a skew coupling of forward speed and turn rate near others.

    Pure APF has equilibria where fields balance — two robots head-on stop
    facing each other, with g along both headings, so the steering term has
    nothing to turn them with. A gyroscopic force breaks that without
    breaking passivity: with w = M_d⁻¹ p̃ = (v, ω) and
    E = [[0, -1], [1, 0]], the term J w adds γ σ v to the torque and
    -γ σ ω to the forward force, and wᵀ (γ σ E) w = 0, so dH_d/dt is
    unchanged. A robot that drives into another's field turns left, as two
    ships keeping to the right; σ = min(1, U_i / U_ref) switches it on with
    the sensed repulsion U_i (U_ref: the field's value at half its influence
    distance). The idea of gyroscopic collision avoidance is Chang, Shadden,
    Marsden & Olfati-Saber (CDC 2003).

    Only for one free direction and one r (a wheeled base): n - k = 2.
    """

    def __init__(
        self, model: PcdModel, base: Array, repulsion: Potential, gain: float, reference: float
    ) -> None:
        """J₀ = ``base`` [2, 2], U_i = ``repulsion``, γ = ``gain``, U_ref = ``reference``."""
        if model.n - model.k != 2 or model.n_r != 1:
            raise ConfigurationError(
                "avoidance.gyroscopic",
                "needs one forward speed and one turn rate (a wheeled base)",
                "set gyroscopic to 0 for this agent",
            )
        self.base = base
        self.repulsion = repulsion
        self.gain = gain
        self.reference = reference

    def __call__(self, state: ReducedState) -> Array:
        """J [..., 2, 2] at ``state``."""
        sigma = self.gain * np.minimum(1.0, self.repulsion.compute_value(state.q) / self.reference)
        J = np.zeros(np.shape(sigma) + (2, 2)) + self.base
        J[..., 0, 1] -= sigma
        J[..., 1, 0] += sigma
        return J


class PcdController(IdaPbcController):
    """Proposed IDA-PBC + PCD law with the paper's non-smooth potential."""

    #: A wheeled law: accepts the gyroscopic term and the rotated steering field.
    wheeled_avoidance = True

    guard_names = ("branch_switch", "stall", "aligned")

    def __init__(
        self,
        model: PcdModel,
        goal_s: npt.ArrayLike,
        Q_s: npt.ArrayLike,
        Q_r: npt.ArrayLike,
        goal_r: npt.ArrayLike | None = None,
        Q_r_goal: npt.ArrayLike | None = None,
        M_ds: npt.ArrayLike | None = None,
        M_dr: npt.ArrayLike | None = None,
        damping: npt.ArrayLike | None = None,
        reduced_damping: npt.ArrayLike | None = None,
        J_s: npt.ArrayLike | None = None,
        J_r: npt.ArrayLike | None = None,
        switch: BranchSwitch | None = None,
        stall_escape: StallEscape | None = None,
        goal_force_limit: float | None = None,
        field: str = "controller",
        model_field: str = "model",
    ) -> None:
        """Build the law.

        Args:
            model: a model in the PCD class (checked; raises NotInPcdClass).
            goal_s: s* [n - p].
            Q_s: weight of V_ds [n - p, n - p], positive definite.
            Q_r: weight of the steering branch [k, k], positive definite.
            goal_r: r* [p], or None for a free orientation (branch 1 only).
            Q_r_goal: weight of branch 2 [p, p]; required with ``goal_r``.
            M_ds: M_ds [n - p - k, n - p - k]; default the reduced inertia block.
            M_dr: M_dr [p, p]; default the inertia block M_r.
            damping: K_v [m, m]; F̃ K_v F̃^T must be block diagonal.
            reduced_damping: B = blockdiag(B_s, B_r) [n - k, n - k] instead of K_v.
            J_s: skew block of J for ν_s; default zero.
            J_r: skew block of J for ṙ; default zero.
            switch: branch-switch thresholds.
            stall_escape: enable the re-aim remedy; None disables it.
            goal_force_limit: G [N]: V_ds is the pseudo-Huber potential whose
                force never exceeds G
                (:class:`~nhpbc.potentials.CappedQuadraticPotential`); None:
                the quadratic V_ds of the paper.
            field: prefix of error messages (the YAML path of this controller).
            model_field: name of the model in error messages.
        """
        model.check_pcd_class(field=model_field)
        n_s, n_r, k = model.n_s, model.n_r, model.k
        n_free = n_s - k
        self.goal_s = as_vector(goal_s, n_s, f"{field}.goal.s")
        self.goal_r = None if goal_r is None else as_vector(goal_r, n_r, f"{field}.goal.r")
        self.Q_s = check_positive_definite(as_matrix(Q_s, n_s, f"{field}.Q_s"), f"{field}.Q_s")
        self.Q_r = check_positive_definite(as_matrix(Q_r, k, f"{field}.Q_r"), f"{field}.Q_r")
        # Q_r weighs v_ω = A_sᵀ g (a force), Q_r_goal weighs r - r* (an angle):
        # different units, so branch 2 gets its own weight, never a silent copy.
        self.Q_r_goal: Array | None = None
        if self.goal_r is not None:
            if Q_r_goal is None:
                raise ConfigurationError(
                    f"{field}.Q_r_goal",
                    "required when goal.r is set (the weight of branch 2)",
                    "add Q_r_goal, e.g. 2.0",
                )
            self.Q_r_goal = check_positive_definite(
                as_matrix(Q_r_goal, n_r, f"{field}.Q_r_goal"), f"{field}.Q_r_goal"
            )
        q_ref = np.zeros(model.n)
        S_ref = model.velocity_basis(q_ref)
        M_t_ref = S_ref.T @ model.mass_matrix(q_ref) @ S_ref
        M_ds_m = (
            M_t_ref[:n_free, :n_free] if M_ds is None else as_matrix(M_ds, n_free, f"{field}.M_ds")
        )
        M_dr_m = (
            M_t_ref[n_free:, n_free:] if M_dr is None else as_matrix(M_dr, n_r, f"{field}.M_dr")
        )
        check_positive_definite(M_ds_m, f"{field}.M_ds")
        check_positive_definite(M_dr_m, f"{field}.M_dr")
        J_s_m = (
            np.zeros((n_free, n_free)) if J_s is None else as_matrix(J_s, n_free, f"{field}.J_s")
        )
        J_r_m = np.zeros((n_r, n_r)) if J_r is None else as_matrix(J_r, n_r, f"{field}.J_r")
        check_skew(J_s_m, f"{field}.J_s")
        check_skew(J_r_m, f"{field}.J_r")
        self.switch = switch or BranchSwitch()
        self.stall_escape = stall_escape
        if stall_escape is not None:
            self.Q_aim = check_positive_definite(
                as_matrix(stall_escape.weight, n_r, f"{field}.stall_escape.weight"),
                f"{field}.stall_escape.weight",
            )
        self._energy_exit = False
        self._stall_speed = 0.0 if stall_escape is None else stall_escape.velocity_threshold
        #: σ [1/s]: a rest at distance d is a stall only below the speed σ d (huge: no bound).
        self._stall_rate = 1e300
        self._reaim_contraction = 1.0
        self.field = field
        self.goal_force_limit = (
            None
            if goal_force_limit is None
            else check_positive(goal_force_limit, f"{field}.goal_force_limit")
        )
        V_ds: QuadraticPotential = (
            QuadraticPotential(self.Q_s, self.goal_s, range(n_s), model.n)
            if goal_force_limit is None
            else CappedQuadraticPotential(
                self.Q_s, self.goal_s, range(n_s), model.n, float(goal_force_limit)
            )
        )
        #: V_ds, the goal potential (its gradient is the preferred force of §10.11).
        self.goal_potential = V_ds
        super().__init__(
            model,
            SumPotential([V_ds, SteeringPotential(model, V_ds, self.Q_r)]),
            _block_diagonal(M_ds_m, M_dr_m),
            damping=damping,
            reduced_damping=reduced_damping,
            interconnection=_block_diagonal(J_s_m, J_r_m),
        )
        check_block_damping(
            self, f"{field}.K_v" if damping is not None else f"{field}.reduced_damping"
        )
        self.pcd_model: PcdModel = model
        self._build_branches(V_ds)
        if stall_escape is not None:
            self._derive_reaim_exit(stall_escape, M_ds_m)

    def _derive_reaim_exit(self, escape: StallEscape, M_ds: Array) -> None:
        """The energy condition that makes the re-aims finitely many (docs/theory.md §6.3).

        With γ = λ_min(Q_r) λ_min(Q_s) (1 - ε²) a stall has W ≥ (1 + γ) V_ds,
        and a re-aim ends only once W ≤ κ W_s, κ = (1 + γ/2) / (1 + γ) < 1:
        W at the stalls then falls geometrically. For the end to be reachable
        the drift of s during a re-aim must stay below γ d / (8 (1 + γ)²) at
        the distance d of the stall, which bounds the speed at which a rest
        counts as a stall: ‖ν‖ < σ d, σ = γ λ_min(B_s) / (8 (1 + γ)² λ_max(M_ds))
        (and below ``velocity_threshold``). Used for one free direction and
        one r with Q_s = c I, where the argument holds.
        """
        model = self.pcd_model
        if not (model.n_s == 2 and model.k == 1 and model.n_r == 1):
            return
        if not np.allclose(self.Q_s, self.Q_s[0, 0] * np.eye(model.n_s)):
            return
        if self.goal_force_limit is not None:
            return  # the argument needs ‖g‖² = 2 c V_ds, which a capped V_ds breaks
        gamma = (
            float(np.min(np.linalg.eigvalsh(self.Q_r)))
            * float(self.Q_s[0, 0])
            * (1.0 - escape.abeam_threshold**2)
        )
        q_ref = np.zeros(model.n)
        B = self.reduced_damping(model.reduce(q_ref, np.zeros(model.n - model.k)))
        n_free = model.n_s - model.k
        B_s = float(np.min(np.linalg.eigvalsh(B[:n_free, :n_free])))
        self._energy_exit = True
        self._stall_rate = (
            gamma * B_s / (8.0 * (1.0 + gamma) ** 2 * float(np.max(np.linalg.eigvalsh(M_ds))))
        )
        self._reaim_contraction = (1.0 + 0.5 * gamma) / (1.0 + gamma)

    def _storage(self, state: ReducedState) -> Array:
        """W: H_d of branch 1 at ``state`` [...] (the storage the re-aim argument counts)."""
        w = self.desired_kinetic(state).w
        return 0.5 * np.sum(state.p_t * w, axis=-1) + self.potential.compute_value(state.q)

    def _build_branches(
        self,
        shaping: Potential,
        steered: Potential | None = None,
        steering_limit: float | None = None,
    ) -> None:
        """Branch potentials on V_ds = ``shaping``: V_ds + V_dr(g) and V_ds + hold.

        ``steered`` is the potential whose s-gradient g the steering term
        aligns with (default ``shaping``; with avoidance, V_ds + U_s), saturated
        at ``steering_limit`` [N] if given (:class:`SteeringPotential`).
        """
        model = self.pcd_model
        steered = shaping if steered is None else steered
        self.shaping = steered
        self.potential = SumPotential(
            [shaping, SteeringPotential(model, steered, self.Q_r, steering_limit)]
        )
        self._hold: Potential | None = None
        if self.goal_r is not None and self.Q_r_goal is not None:
            hold_r = QuadraticPotential(
                self.Q_r_goal, self.goal_r, range(model.n_s, model.n), model.n
            )
            self._hold = SumPotential([shaping, hold_r])

    def attach_repulsion(
        self,
        repulsion: Potential,
        gyroscopic: float = 0.0,
        reference: float = 1.0,
        steering_limit: float | None = None,
    ) -> None:
        """Put the sensed repulsion into V_ds, so that g includes it (THEORY §9).

        The steering term then turns the heading away from the other agent
        (v_ω = A_sᵀ g) while D_sᵀ g slows the robot along its free direction;
        the re-aim branch feels it too. With ``gyroscopic`` > 0 a skew
        interconnection also turns a robot that drives into a field
        (:func:`gyroscopic_interconnection`). With ``steering_limit`` G the
        steering term aligns with g saturated at ‖g‖ = G [N]
        (:class:`SteeringPotential`; see :meth:`heading_limit` for a G
        derived from the sample period).
        """
        self.repulsion_term = repulsion
        # With others' fields in W the energy condition of the re-aim exit
        # could wait for ever (a field that grows while the robot turns):
        # the exit is then the aligned-and-slow test alone.
        self._energy_exit = False
        if self.stall_escape is not None:
            self._stall_rate = 1e300
        V_ds = self.goal_potential
        # The full field acts on the translation; the steering term sees its
        # saturated form U_s (RepulsivePotential.compute_steering_terms).
        steering = getattr(repulsion, "steering", repulsion)
        self._build_branches(
            SumPotential([V_ds, repulsion]), SumPotential([V_ds, steering]), steering_limit
        )
        if gyroscopic:
            base = self.J.copy()
            self._J_function = GyroscopicInterconnection(
                self.pcd_model, base, repulsion, gyroscopic, reference
            )

    def heading_limit(self, period: float, ratio: float = HEADING_RATIO) -> float:
        """G = ratio · √(λ_min(M_dr) / λ_max(Q_r)) / T [N], a steering limit for sample period T.

        The steering term's stiffness about the heading is about
        Q_r ‖g‖² (‖A_s‖ = 1 for a wheeled base), against the heading inertia
        M_dr; with ‖g‖ ≤ G its natural frequency stays below ratio / T, the
        range where a zero-order hold at period T does not pump energy into
        it (docs/theory.md §10.6).
        """
        if not (np.isfinite(period) and period > 0.0):
            raise ConfigurationError("control_rate", f"a positive sample period, got {period}")
        assert self.M_d is not None
        n_free = self.pcd_model.n_s - self.model.k
        inertia = float(np.linalg.eigvalsh(self.M_d[n_free:, n_free:])[0])
        stiffness = float(np.linalg.eigvalsh(self.Q_r)[-1])
        return ratio * float(np.sqrt(inertia / stiffness)) / period

    # -- hybrid structure ----------------------------------------------------

    def initial_mode(self, t: float, state: ReducedState) -> PcdMode:
        """Start in branch 1, every member."""
        batch = state.q.shape[:-1]
        return PcdMode(
            np.full(batch, STEER, dtype=np.int64),
            np.full(batch + (self.pcd_model.n_r,), np.nan),
            np.full(batch, np.nan),
        )

    def _branches(self, mode: PcdMode | None) -> list[tuple[int, npt.NDArray[np.bool_] | None]]:
        """(branch, mask) of every branch some member is in (mask None: all of them)."""
        if mode is None:
            return [(STEER, None)]
        branch = mode.branch
        if branch.ndim == 0:  # one agent
            return [(int(branch), None)]
        present = [b for b in (STEER, HOLD, REAIM) if np.any(branch == b)]
        if len(present) == 1:
            return [(present[0], None)]
        return [(b, branch == b) for b in present]

    def _reaim_potential(self, q: Array, aim: Array, gradient: bool) -> Array:
        """Branch 3: ½ (r - r_a)ᵀ Q_a (r - r_a) (+ U_i), value [...] or gradient [..., n]."""
        n_s = self.pcd_model.n_s
        error = q[..., n_s:] - aim
        repulsion = getattr(self, "repulsion_term", None)
        if not gradient:
            value = 0.5 * quadratic(self.Q_aim, error)
            return value if repulsion is None else value + repulsion.compute_value(q)
        out = np.zeros(error.shape[:-1] + (self.model.n,))
        out[..., n_s:] = mv(self.Q_aim, error)
        return out if repulsion is None else out + repulsion.compute_gradient(q)

    def _by_branch(self, q: Array, mode: PcdMode | None, gradient: bool) -> Array:
        """V_d (or ∂V_d/∂q) of each member's branch."""
        result: Array | None = None
        for branch, mask in self._branches(mode):
            if branch == REAIM:
                assert mode is not None
                part = self._reaim_potential(q, mode.aim, gradient)
            else:
                potential = self.potential if branch == STEER else self._hold
                assert potential is not None
                part = potential.compute_gradient(q) if gradient else potential.compute_value(q)
            if mask is None:
                return part
            where = mask[..., None] if gradient else mask
            result = part * where if result is None else np.where(where, part, result)
        assert result is not None
        return result

    def desired_potential_gradient(self, q: Array, mode: PcdMode | None = None) -> Array:
        """∂V_d/∂q [..., n] of each member's branch."""
        return self._by_branch(q, mode, gradient=True)

    def desired_potential_value(self, q: Array, mode: PcdMode | None = None) -> Array:
        """V_d [...] of each member's branch."""
        return self._by_branch(q, mode, gradient=False)

    def potential_for(self, mode: PcdMode | None) -> Potential:
        """V_d of branch 1 or 2 for one agent (the re-aim branch is evaluated directly)."""
        if mode is None or int(mode.branch) == STEER:
            return self.potential
        if int(mode.branch) == HOLD and self._hold is not None:
            return self._hold
        raise ValueError("the re-aim branch has no fixed potential object")

    def branch_code(self, mode: PcdMode) -> npt.NDArray[np.int64]:
        """1, 2 or 3 (re-aim), per member."""
        return mode.branch

    def compute_goal_error(self, q: Array) -> GoalError:
        """‖s - s*‖ and, with an orientation goal, |r - r*|."""
        return pcd_goal_error(self.pcd_model, self.goal_s, self.goal_r, q)

    def _alignment(self, state: ReducedState) -> tuple[Array, Array]:
        """|cos| [...] of the angle between the free directions D_s and g, and g [..., n_s]."""
        n_s = self.pcd_model.n_s
        g = self.shaping.compute_gradient(state.q)[..., :n_s]
        D_s = state.S[..., :n_s, : n_s - self.model.k]
        norm_g = np.linalg.norm(g, axis=-1)
        along = np.linalg.norm(mtv(D_s, g), axis=-1)
        scale = np.linalg.norm(D_s, ord=2, axis=(-2, -1)) * norm_g
        with np.errstate(invalid="ignore", divide="ignore"):
            cosine = np.where(norm_g == 0.0, 1.0, along / np.where(scale == 0.0, 1.0, scale))
        return cosine, g

    def compute_guards(self, t: float, state: ReducedState, mode: PcdMode) -> Array:
        """Guard 0: branch 1 → 2; guard 1: stall (→ re-aim); guard 2: aligned (→ 1) [..., 3]."""
        n_s = self.pcd_model.n_s
        q, branch = state.q, mode.branch
        distance = np.linalg.norm(q[..., :n_s] - self.goal_s, axis=-1)
        guards = np.full(distance.shape + (3,), -1.0)
        if self._hold is not None:
            speed = np.linalg.norm(state.qdot[..., :n_s], axis=-1)
            switch = np.minimum(
                self.switch.position_threshold - distance, self.switch.velocity_threshold - speed
            )
            guards[..., 0] = np.where(branch != HOLD, switch, -1.0)
        escape = self.stall_escape
        if escape is not None and np.any((branch == STEER) | (branch == REAIM)):
            cosine, _ = self._alignment(state)
            stall = np.minimum(
                np.minimum(
                    np.minimum(self._stall_speed, self._stall_rate * distance)
                    - np.linalg.norm(state.nu, axis=-1),
                    escape.abeam_threshold - cosine,
                ),
                distance - escape.min_distance,
            )
            guards[..., 1] = np.where(branch == STEER, stall, -1.0)
            rate = np.linalg.norm(state.qdot[..., n_s:], axis=-1)
            # Back to branch 1 once aligned with g, or once the heading has
            # settled at its aim r_a: g may have changed since r_a was chosen
            # (another robot's field came and went), and r_a then no longer
            # aligns exactly; waiting for 0.999 would hold the robot forever.
            with np.errstate(invalid="ignore"):
                settled = 1e-3 - np.max(np.abs(wrap(q[..., n_s:] - mode.aim)), axis=-1)
            settled = np.where(np.isnan(settled), -1.0, settled)
            aligned = np.minimum(
                np.maximum(cosine - escape.aligned_threshold, settled),
                escape.rate_threshold - rate,
            )
            if self._energy_exit and mode.level is not None:
                # ... and W has fallen below κ W_s (relative, so the guard's scale is 1).
                level = np.where(np.isnan(mode.level), 1.0, mode.level)
                drop = (self._reaim_contraction * level - self._storage(state)) / np.maximum(
                    np.abs(level), 1e-300
                )
                aligned = np.where(np.isnan(mode.level), aligned, np.minimum(aligned, drop))
            guards[..., 2] = np.where(branch == REAIM, aligned, -1.0)
        return guards

    def transition(
        self, t: float, state: ReducedState, mode: PcdMode, guard: int | npt.NDArray[np.int64]
    ) -> PcdMode:
        """Enter branch 2, start re-aiming, or return to branch 1, per member (-1: stay)."""
        guard = np.asarray(guard)
        branch = np.where(guard == 0, HOLD, mode.branch)
        branch = np.where(guard == 1, REAIM, branch)
        branch = np.where(guard == 2, STEER, branch)
        aim = np.where((guard == 0)[..., None] | (guard == 2)[..., None], np.nan, mode.aim)
        previous = mode.level if mode.level is not None else np.full(branch.shape, np.nan)
        level = np.where(guard == 1, self._storage(state), np.where(guard < 0, previous, np.nan))
        if np.any(guard == 1):
            aim = np.array(aim, dtype=float)
            _, g = self._alignment(state)
            n_s = self.pcd_model.n_s
            for index in np.argwhere(guard == 1) if guard.ndim else [()]:
                aim[tuple(index)] = self._aim(g[tuple(index)], state.q[tuple(index)][n_s:])
        return PcdMode(branch.astype(np.int64), aim, np.asarray(level, dtype=float))

    def _aim(self, g: Array, r0: Array) -> Array:
        """r_a: the r nearest to ``r0`` [p] whose free directions line up with ``g`` [n - p]."""
        model = self.pcd_model
        g_hat = g / np.linalg.norm(g)

        def misalignment(r: Array) -> float:
            A_s = model.constraint_matrix_s(r).reshape(model.n_s, model.k)
            return float(np.sum((A_s.T @ g_hat) ** 2) / np.sum(A_s**2))

        from scipy.optimize import minimize  # imported only when an aim is searched for

        # The current r is a critical point (abeam): start on both sides of it.
        candidates = []
        for i in range(model.n_r):
            for sign in (-1.0, 1.0):
                start = r0.copy()
                start[i] += sign * np.pi / 2
                result = minimize(misalignment, start, method="BFGS", options={"gtol": 1e-10})
                candidates.append(
                    (round(result.fun, 8), float(np.linalg.norm(result.x - r0)), result.x)
                )
        candidates.sort(key=lambda item: (item[0], item[1]))
        return np.asarray(candidates[0][2], dtype=float)

    def describe(self) -> str:
        """Short description."""
        goal = "free" if self.goal_r is None else "goal"
        escape = ", stall_escape" if self.stall_escape else ""
        return f"pcd_ida_pbc(orientation {goal}{escape})"
