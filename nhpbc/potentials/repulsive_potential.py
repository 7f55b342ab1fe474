r"""Artificial potential fields for inter-agent avoidance (docs/theory.md §10, Khatib 1985).

Two pieces, one concept:

- :class:`RepulsivePotential` is the scalar field of a distance ρ between
  two agents' collision geometries,

  .. math::

      U(ρ) = \tfrac12\, η \Big(\frac1ρ - \frac1{ρ_0}\Big)^2 \quad (ρ < ρ_0),
      \qquad U = 0 \quad (ρ \ge ρ_0),

  with gain η and influence distance ρ₀. It is C¹ at ρ₀ (value and slope
  vanish there) and grows without bound as ρ → 0. The *velocity-dependent*
  variant widens the influence with the approach speed v = -ρ̇ > 0,
  ρ₀(v) = ρ₀ + v² / (2 a_max) (the braking distance at deceleration a_max,
  the idea of Ge & Cui 2002): a fast approach is felt earlier. Because it
  depends on ρ̇, this field is not a function of q alone and the passivity
  argument of IDA-PBC does not hold strictly with it (THEORY §9).
- :class:`RepulsionPotential` is the field as an agent's controller sees it,
  a potential of the agent's own q with the other agents frozen:
  U_i(q) = Σ_j U(ρ_ij(q)). The avoidance layer senses the distances and sets
  its value, gradient ∂U_i/∂q = Σ_j U'(ρ_ij) ∂ρ_ij/∂q and Gauss–Newton Hessian
  Σ_j U''(ρ_ij) ∇ρ_ij ∇ρ_ijᵀ before each evaluation of the law. The Hessian
  leaves out U'·∇²ρ, the curvature of the distance itself, which is zero when
  the closest features are flat faces and is not known from FCL otherwise;
  only the steering term of wheeled agents uses it.

Distances are floored at ``min_distance`` so that the field stays finite
when geometries touch or overlap (the run then reports ``collided``).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import numpy.typing as npt

from ..exceptions import ConfigurationError
from ..linalg import mv
from .potential import Array, Potential


class RepulsivePotential:
    """Khatib's repulsive field U(ρ), optionally velocity dependent (module docstring)."""

    def __init__(
        self,
        gain: float,
        influence_distance: float,
        max_deceleration: float | None = None,
        min_distance: float = 1e-3,
        field: str = "avoidance",
        steering_force: float | None = None,
    ) -> None:
        """Build the field.

        Args:
            gain: η > 0 [J·m²].
            influence_distance: ρ₀ > 0 [m]: no force beyond it.
            max_deceleration: a_max > 0 [m/s²] of the velocity-dependent
                variant; None for Khatib's static field.
            min_distance: ρ is floored here [m] so that U stays finite.
            field: YAML field for error messages.
            steering_force: F_s > 0 [N], the largest repulsion a wheeled
                agent's steering term sees (:meth:`compute_steering_terms`);
                default the force at half the influence distance, 4 η / ρ₀³.
        """
        for name, value in (("gain", gain), ("influence_distance", influence_distance)):
            if not (np.isfinite(value) and value > 0.0):
                raise ConfigurationError(
                    f"{field}.{name}", f"must be a positive number, got {value}", "e.g. 0.05"
                )
        if max_deceleration is not None and not (
            np.isfinite(max_deceleration) and max_deceleration > 0.0
        ):
            raise ConfigurationError(
                f"{field}.velocity_dependent.max_deceleration",
                f"must be a positive number, got {max_deceleration}",
                "e.g. 2.0 [m/s²]",
            )
        if not 0.0 < min_distance < influence_distance:
            raise ConfigurationError(
                f"{field}.min_distance", f"must lie in (0, influence_distance), got {min_distance}"
            )
        self.gain = float(gain)
        self.influence_distance = float(influence_distance)
        self.max_deceleration = None if max_deceleration is None else float(max_deceleration)
        self.min_distance = float(min_distance)
        if steering_force is None:
            steering_force = 4.0 * self.gain / self.influence_distance**3
        if not (np.isfinite(steering_force) and steering_force > 0.0):
            raise ConfigurationError(
                f"{field}.steering_force", f"must be a positive number, got {steering_force}"
            )
        self.steering_force = float(steering_force)
        self._static_saturation = self.compute_saturation_distance(0.0)

    @property
    def velocity_dependent(self) -> bool:
        """True for the variant whose influence grows with the approach speed."""
        return self.max_deceleration is not None

    def compute_influence(self, approach_speed: npt.ArrayLike = 0.0) -> npt.NDArray[np.float64]:
        """ρ₀(v) = ρ₀ + max(v, 0)² / (2 a_max) [m]; ρ₀ for the static field."""
        v = np.asarray(approach_speed, dtype=float)
        if self.max_deceleration is None:
            return np.full(v.shape, self.influence_distance)
        v = np.maximum(v, 0.0)
        return self.influence_distance + v * v / (2.0 * self.max_deceleration)

    def _terms(
        self, rho: npt.ArrayLike, approach_speed: npt.ArrayLike
    ) -> tuple[Array, Array, Array]:
        rho_0 = self.compute_influence(approach_speed)
        r = np.maximum(np.asarray(rho, dtype=float), self.min_distance)
        active = r < rho_0
        excess = np.where(active, 1.0 / r - 1.0 / rho_0, 0.0)
        return r, excess, active

    def compute_value(self, rho: npt.ArrayLike, approach_speed: npt.ArrayLike = 0.0) -> Array:
        """U(ρ) [J] (elementwise)."""
        _, excess, _ = self._terms(rho, approach_speed)
        return 0.5 * self.gain * excess * excess

    def compute_derivative(self, rho: npt.ArrayLike, approach_speed: npt.ArrayLike = 0.0) -> Array:
        """dU/dρ = -η (1/ρ - 1/ρ₀) / ρ² [N] (elementwise; ≤ 0: U falls with ρ)."""
        r, excess, _ = self._terms(rho, approach_speed)
        return -self.gain * excess / (r * r)

    def compute_second_derivative(
        self, rho: npt.ArrayLike, approach_speed: npt.ArrayLike = 0.0
    ) -> Array:
        """d²U/dρ² = η (1/ρ⁴ + 2 (1/ρ - 1/ρ₀)/ρ³) [N/m] (elementwise)."""
        r, excess, active = self._terms(rho, approach_speed)
        r2 = r * r
        return np.where(active, self.gain * (1.0 / (r2 * r2) + 2.0 * excess / (r2 * r)), 0.0)

    def compute_saturation_distance(self, approach_speed: float = 0.0) -> float:
        """ρ_s where the field's force reaches the steering force: -U'(ρ_s) = F_s [m].

        With x = 1/ρ, η (x - x₀) x² = F_s is a cubic with one root above x₀.
        """
        x0 = 1.0 / float(self.compute_influence(approach_speed))
        c = self.steering_force / self.gain
        x = x0 + max(c ** (1.0 / 3.0), c / (x0 * x0))  # an upper bound of the root
        for _ in range(60):  # Newton from above: monotone for this convex cubic
            f = (x - x0) * x * x - c
            x_next = x - f / (3.0 * x * x - 2.0 * x0 * x)
            if abs(x_next - x) <= 1e-15 * x:
                x = x_next
                break
            x = x_next
        return 1.0 / x

    def compute_terms(
        self, rho: float, approach_speed: float = 0.0
    ) -> tuple[float, float, float, float, float, float]:
        """(U, U', U'', U_s, U_s', U_s'') at one distance, in plain floats.

        The same numbers as :meth:`compute_value`, :meth:`compute_derivative`,
        :meth:`compute_second_derivative` and :meth:`compute_steering_terms`
        (a test checks it), without numpy's per-call cost: the avoidance layer
        evaluates it once per contact and evaluation of the laws.
        """
        if self.max_deceleration is None:
            rho_0 = self.influence_distance
            rho_s = self._static_saturation
        else:
            v = max(approach_speed, 0.0)
            rho_0 = self.influence_distance + v * v / (2.0 * self.max_deceleration)
            rho_s = self.compute_saturation_distance(approach_speed)
        r = max(rho, self.min_distance)
        if r >= rho_0:
            return 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
        eta = self.gain
        excess = 1.0 / r - 1.0 / rho_0
        r2 = r * r
        value = 0.5 * eta * excess * excess
        slope = -eta * excess / r2
        curvature = eta * (1.0 / (r2 * r2) + 2.0 * excess / (r2 * r))
        if rho >= rho_s:
            return value, slope, curvature, value, slope, curvature
        excess_s = 1.0 / rho_s - 1.0 / rho_0
        value_s = 0.5 * eta * excess_s * excess_s + self.steering_force * (rho_s - rho)
        return value, slope, curvature, value_s, -self.steering_force, 0.0

    def compute_steering_terms(
        self, rho: float, approach_speed: float = 0.0
    ) -> tuple[float, float, float]:
        """(U_s, U_s', U_s'') of the field the steering term sees.

        U_s = U for ρ ≥ ρ_s and continues U linearly below it (C¹), so its
        force never exceeds the steering force F_s. Wheeled agents build their
        steering term on g = ∂(V_ds + U_s)/∂s: the quadratic steering potential
        ½ Q_r (A_sᵀ g)² would otherwise grow like 1/ρ⁴ and spin the robot
        near contact. The full field U still acts on the translation.
        """
        _, _, _, value, slope, curvature = self.compute_terms(rho, approach_speed)
        return value, slope, curvature

    def describe(self) -> str:
        """Short description."""
        text = f"APF η = {self.gain:g}, ρ₀ = {self.influence_distance:g} m"
        if self.max_deceleration is not None:
            text += f", velocity dependent (a_max = {self.max_deceleration:g} m/s²)"
        return text


class RepulsionPotential(Potential):
    """U_i(q): the repulsion an agent feels, as sensed at its current state.

    The avoidance layer calls :meth:`set` with the value, gradient and
    Gauss–Newton Hessian at the agent's current ``q`` before the law is
    evaluated; :meth:`clear` sets it back to zero (nobody within range).
    Evaluated at another ``q`` (an event function between two evaluations
    of the laws), it asks ``provider`` to sense again from that ``q`` with
    the other agents where they were last seen; without a provider that is
    an error of the caller.
    """

    def __init__(
        self,
        n: int,
        provider: Callable[[Array], tuple[Any, ...]] | None = None,
        source: Any = None,
        row: int | None = None,
    ) -> None:
        """Build it.

        Args:
            n: size of the agent's q.
            provider: q ↦ the arguments of :meth:`set` after q.
            source: the avoidance layer whose ``arrays`` hold every agent's
                sensed repulsion (needed to batch agents, see :meth:`__batch__`).
            row: this agent's row in ``source.arrays``.
        """
        self.n = n
        self.provider = provider
        self.source = source
        self.row = row
        self.steering = _SteeringView(self)
        self._q: Array | None = None
        self.value = 0.0
        self.gradient = np.zeros(n)
        self.hessian = np.zeros((n, n))

    def set(
        self,
        q: Array,
        value: float,
        gradient: Array,
        hessian: Array,
        steering: tuple[float, Array, Array] | None = None,
    ) -> None:
        """Store U_i, ∂U_i/∂q [n] and ∂²U_i/∂q² [n, n] at ``q``.

        ``steering`` is the same triple for the saturated field U_s (see
        :meth:`RepulsivePotential.compute_steering_terms`); default U itself.
        """
        self._q = np.array(q, dtype=float)
        self.value = float(value)
        self.gradient = gradient
        self.hessian = hessian
        self.steering.values = (value, gradient, hessian) if steering is None else steering

    def clear(self, q: Array | None = None) -> None:
        """No agent within range at ``q`` (None: never sensed): U_i = 0."""
        self._q = None if q is None else np.array(q, dtype=float)
        self.value = 0.0
        self.gradient = np.zeros(self.n)
        self.hessian = np.zeros((self.n, self.n))
        self.steering.values = (0.0, self.gradient, self.hessian)

    @classmethod
    def __batch__(cls, members: list[RepulsionPotential]) -> RepulsionRows:
        """The members' repulsions as one potential over their rows of the avoidance arrays."""
        return RepulsionRows(members)

    def __batch_signature__(self) -> tuple[Any, ...]:
        """What members must share: q's size, the avoidance layer, a steering rotation or not."""
        return (self.n, id(self.source), self.steering.rotation is None)

    def _check(self, q: Array) -> None:
        if self._q is None or np.array_equal(q, self._q):
            return
        if self.provider is None:
            raise RuntimeError("the repulsion was sensed at another configuration")
        self.set(q, *self.provider(q))

    def compute_value(self, q: Array) -> float:
        """U_i at the sensed q [J]."""
        self._check(q)
        return self.value

    def compute_gradient(self, q: Array) -> Array:
        """∂U_i/∂q at the sensed q [n]."""
        self._check(q)
        return self.gradient

    def compute_hessian(self, q: Array) -> Array:
        """Gauss–Newton ∂²U_i/∂q² at the sensed q [n, n]."""
        self._check(q)
        return self.hessian


class _SteeringView(Potential):
    """U_s, the saturated field of a :class:`RepulsionPotential`, as a steering term sees it.

    With ``rotation`` R (2 × 2, set for wheeled agents by
    ``avoidance.steering_rotation``), the planar part of the gradient is
    rotated, g_U = R ∂U_s/∂s, and its Jacobian with it (R times the
    Hessian's first two rows). g_U is then no longer a gradient, but the
    steering term ½ Q_r (A_sᵀ g)² built on it is still a function of q, so
    the closed loop keeps its storage function; what changes is where the
    heading points near another robot: off to one side, so that a head-on
    approach is not a balanced saddle with the heading along the line.
    """

    def __init__(self, parent: RepulsionPotential) -> None:
        self.parent = parent
        self.rotation: Array | None = None
        self.values: tuple[float, Array, Array] = (
            0.0,
            np.zeros(parent.n),
            np.zeros((parent.n, parent.n)),
        )

    @classmethod
    def __batch__(cls, members: list[_SteeringView]) -> _RowsSteeringView:
        """The steering view of the members' batched repulsion."""
        from ..batching import stack

        return stack([member.parent for member in members]).steering  # type: ignore[no-any-return]

    def __batch_signature__(self) -> tuple[Any, ...]:
        """That of the parent repulsion."""
        return self.parent.__batch_signature__()

    def compute_value(self, q: Array) -> float:
        """U_s at the sensed q [J]."""
        self.parent._check(q)
        return float(self.values[0])

    def compute_gradient(self, q: Array) -> Array:
        """∂U_s/∂q at the sensed q [n] (planar part rotated by R, if set)."""
        self.parent._check(q)
        gradient = self.values[1]
        if self.rotation is None:
            return gradient
        gradient = gradient.copy()
        gradient[:2] = self.rotation @ gradient[:2]
        return gradient

    def compute_hessian(self, q: Array) -> Array:
        """Gauss–Newton ∂²U_s/∂q² at the sensed q [n, n] (its Jacobian once rotated)."""
        self.parent._check(q)
        hessian = self.values[2]
        if self.rotation is None:
            return hessian
        hessian = hessian.copy()
        hessian[:2] = self.rotation @ hessian[:2]
        return hessian


class RepulsionRows(Potential):
    """The sensed repulsion of a group of agents, read from the avoidance layer's arrays.

    The batched form of :class:`RepulsionPotential` (``nhpbc.batching.stack``
    of the members' potentials): value [N], gradient [N, n] and Gauss–Newton
    Hessian [N, n, n] are the members' rows of ``source.arrays``, which the
    avoidance layer writes for every agent at each sensing. Like the
    per-agent potential, it holds the values sensed at the current sample.
    """

    def __init__(self, members: list[RepulsionPotential]) -> None:
        """Args: members: the agents' potentials (one avoidance layer, one size of q)."""
        source = members[0].source
        if source is None or any(m.source is not source for m in members):
            raise ValueError("batched repulsions need the avoidance layer that senses them")
        self.source = source
        self.n = members[0].n
        self.rows = np.array([m.row for m in members], dtype=np.int64)
        rotations = [m.steering.rotation for m in members]
        self.rotation = None if rotations[0] is None else np.array(rotations)
        self.steering = _RowsSteeringView(self)

    def compute_value(self, q: Array) -> Array:
        """U_i of every member, shape [N] (in J)."""
        return self.source.arrays.value[self.rows]  # type: ignore[no-any-return]

    def compute_gradient(self, q: Array) -> Array:
        """∂U_i/∂q_i of every member [N, n]."""
        return self.source.arrays.gradient[self.rows, : self.n]  # type: ignore[no-any-return]

    def compute_hessian(self, q: Array) -> Array:
        """Gauss–Newton ∂²U_i/∂q_i² of every member [N, n, n]."""
        return self.source.arrays.hessian[self.rows, : self.n, : self.n]  # type: ignore[no-any-return]


class _RowsSteeringView(Potential):
    """U_s of a :class:`RepulsionRows`, planar part rotated as :class:`_SteeringView` does."""

    def __init__(self, parent: RepulsionRows) -> None:
        self.parent = parent

    def compute_value(self, q: Array) -> Array:
        """U_s of every member [N]."""
        parent = self.parent
        return parent.source.arrays.steering_value[parent.rows]  # type: ignore[no-any-return]

    def compute_gradient(self, q: Array) -> Array:
        """∂U_s/∂q of every member [N, n], planar part rotated."""
        parent = self.parent
        gradient = parent.source.arrays.steering_gradient[parent.rows, : parent.n]
        if parent.rotation is not None:
            gradient[:, :2] = mv(parent.rotation, gradient[:, :2])
        return gradient  # type: ignore[no-any-return]

    def compute_hessian(self, q: Array) -> Array:
        """Gauss–Newton ∂²U_s/∂q² of every member [N, n, n], planar rows rotated."""
        parent = self.parent
        hessian = parent.source.arrays.steering_hessian[parent.rows, : parent.n, : parent.n]
        if parent.rotation is not None:
            hessian[:, :2] = parent.rotation @ hessian[:, :2]
        return hessian  # type: ignore[no-any-return]
