r"""Sensing for inter-agent avoidance: distances, witness points, repulsion (docs/theory.md §10).

Sensing is local and separate from the communication graph: every agent
reacts to whichever agent comes within its own influence distance, whether
or not they talk. One :meth:`Avoidance.update` per evaluation of the team's
laws

1. places every agent's collision pieces for its configuration;
2. keeps the agent pairs whose bounding spheres are within the influence
   distance (the broad phase, :mod:`nhpbc.collision.broadphase`), then the
   piece pairs whose bounding spheres are (vectorised);
3. asks the distance backend (coal or python-fcl) for the signed distance
   and witness points of each remaining piece pair; the distance between two
   agents ρ_ij is the smallest over their piece pairs (the distance between
   the two sets), so the field is continuous even where the closest pieces
   change;
4. gives agent i, for each agent j within its influence,
   U_i += U(ρ_ij), ∂U_i/∂q_i += U'(ρ_ij) ∇_i ρ_ij and the Gauss–Newton
   Hessian U'' ∇ρ ∇ρᵀ, with ∇_i ρ = ∓ J_i(p)ᵀ n from the witness point and
   the agent's point Jacobian, and writes them into the agent's
   :class:`~nhpbc.potentials.repulsive_potential.RepulsionPotential`.

The approach speed of a pair, v = -ρ̇ = -nᵀ (J_b q̇_b - J_a q̇_a), feeds the
velocity-dependent field. Pairs named in ``exclude`` (docking partners whose
contact is the goal) are never sensed.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

from ..potentials.repulsive_potential import RepulsionPotential, RepulsivePotential
from .broadphase import candidate_pairs
from .distance import DistanceBackend, DistanceResult
from .geometry import AgentGeometry, PlanarBodyGeometry, bounding_spheres

Array = npt.NDArray[np.float64]


@dataclass(frozen=True)
class Contact:
    """The distance between two agents and where it is attained.

    Attributes:
        a: index of the first agent (a < b).
        b: index of the second agent.
        distance: signed distance between their geometries [m].
        point_a: witness point on a, world [3].
        point_b: witness point on b, world [3].
        normal: unit normal from a to b [3].
        piece_a: index of a's closest piece.
        piece_b: index of b's closest piece.
        approach_speed: -ρ̇ [m/s] (positive when closing in).
        gradient_a: ∂ρ/∂q_a [n_a].
        gradient_b: ∂ρ/∂q_b [n_b].
    """

    a: int
    b: int
    distance: float
    point_a: Array
    point_b: Array
    normal: Array
    piece_a: int
    piece_b: int
    approach_speed: float
    gradient_a: Array = field(repr=False)
    gradient_b: Array = field(repr=False)


@dataclass
class RepulsionArrays:
    """Every agent's sensed repulsion, rows in agent order (padded to the largest n).

    Attributes:
        value: U_i [N].
        gradient: ∂U_i/∂q_i [N, n_max].
        hessian: Gauss–Newton ∂²U_i/∂q_i² [N, n_max, n_max].
        steering_value: U_s,i of the saturated field [N].
        steering_gradient: ∂U_s,i/∂q_i [N, n_max].
        steering_hessian: its Gauss–Newton Hessian [N, n_max, n_max].
        touched: agents with at least one contact [N].
    """

    value: Array
    gradient: Array
    hessian: Array
    steering_value: Array
    steering_gradient: Array
    steering_hessian: Array
    touched: npt.NDArray[np.bool_]

    @classmethod
    def zeros(cls, count: int, width: int) -> RepulsionArrays:
        """No repulsion anywhere."""
        return cls(
            np.zeros(count),
            np.zeros((count, width)),
            np.zeros((count, width, width)),
            np.zeros(count),
            np.zeros((count, width)),
            np.zeros((count, width, width)),
            np.zeros(count, dtype=bool),
        )


class _FieldParameters:
    """The agents' field parameters as arrays (for the vectorised terms)."""

    def __init__(self, fields: Sequence[RepulsivePotential]) -> None:
        self.gain = np.array([f.gain for f in fields])
        self.influence = np.array([f.influence_distance for f in fields])
        self.min_distance = np.array([f.min_distance for f in fields])
        self.steering_force = np.array([f.steering_force for f in fields])
        self.saturation = np.array([f._static_saturation for f in fields])
        self.velocity_dependent = np.array([f.velocity_dependent for f in fields])
        self.deceleration = np.array(
            [np.inf if f.max_deceleration is None else f.max_deceleration for f in fields]
        )
        self.any_velocity_dependent = bool(np.any(self.velocity_dependent))


def _field_terms(
    fields: Sequence[RepulsivePotential],
    par: _FieldParameters,
    agent: npt.NDArray[np.int64],
    rho: Array,
    speed: Array,
) -> tuple[Array, Array, Array, Array, Array, Array]:
    """:meth:`RepulsivePotential.compute_terms` for many (agent, ρ, v) at once, operation for operation."""
    rho_0 = par.influence[agent]
    rho_s = par.saturation[agent]
    if par.any_velocity_dependent:
        dependent = par.velocity_dependent[agent]
        v = np.maximum(speed, 0.0)
        widened = par.influence[agent] + v * v / (2.0 * par.deceleration[agent])
        rho_0 = np.where(dependent, widened, rho_0)
        rho_s = rho_s.copy()
        for k in np.flatnonzero(dependent):  # a scalar Newton solve per such contact
            rho_s[k] = fields[int(agent[k])].compute_saturation_distance(float(speed[k]))
    eta = par.gain[agent]
    force = par.steering_force[agent]
    r = np.maximum(rho, par.min_distance[agent])
    active = r < rho_0
    excess = 1.0 / r - 1.0 / rho_0
    r2 = r * r
    value = np.where(active, 0.5 * eta * excess * excess, 0.0)
    slope = np.where(active, -eta * excess / r2, 0.0)
    curvature = np.where(active, eta * (1.0 / (r2 * r2) + 2.0 * excess / (r2 * r)), 0.0)
    saturated = active & (rho < rho_s)
    excess_s = 1.0 / rho_s - 1.0 / rho_0
    value_s = np.where(saturated, 0.5 * eta * excess_s * excess_s + force * (rho_s - rho), value)
    slope_s = np.where(saturated, -force, slope)
    curvature_s = np.where(saturated, 0.0, curvature)
    return value, slope, curvature, value_s, slope_s, curvature_s


class Avoidance:
    """Distances between agents and the repulsion each agent feels (module docstring)."""

    def __init__(
        self,
        names: Sequence[str],
        geometries: Sequence[AgentGeometry],
        fields: Sequence[RepulsivePotential],
        backend: DistanceBackend,
        safety_margin: float = 0.0,
        exclude: Iterable[tuple[str, str]] = (),
        repulsions: Sequence[RepulsionPotential | None] | None = None,
        report_distance: float | None = None,
    ) -> None:
        """Build the sensing layer.

        Args:
            names: agent names, in the order of the other arguments.
            geometries: each agent's collision geometry.
            fields: each agent's repulsive field (its own gain and influence).
            backend: the distance backend.
            safety_margin: distance [m] below which a run is reported unsafe.
            exclude: pairs of agent names that are never sensed.
            repulsions: each agent's controller-side potential to write, or
                None for an agent that does not react (an obstacle).
            report_distance: how much farther than the influence distance the
                logs measure distances [m]; default the largest influence
                distance.
        """
        if not (len(names) == len(geometries) == len(fields)):
            raise ValueError("names, geometries and fields must have the same length")
        self.names = list(names)
        self.geometries = list(geometries)
        self.fields = list(fields)
        self.backend = backend
        self.safety_margin = float(safety_margin)
        index = {name: i for i, name in enumerate(self.names)}
        self.excluded = {tuple(sorted((index[a], index[b]))) for a, b in exclude}
        self.repulsions = list(repulsions) if repulsions is not None else [None] * len(names)
        self._base_influence = np.array([f.influence_distance for f in self.fields])
        self._decelerations = np.array(
            [np.inf if f.max_deceleration is None else f.max_deceleration for f in self.fields]
        )
        self.report_distance = (
            float(np.max(self._base_influence)) if report_distance is None else report_distance
        )
        self.contacts: list[Contact] = []
        self.pair_evaluations = 0
        self._width = max(g.n for g in self.geometries)
        self._parameters = _FieldParameters(self.fields)
        self.arrays = RepulsionArrays.zeros(len(self.names), self._width)

    # -- sensing ---------------------------------------------------------------

    def _influence_bounds(self, speeds: Array) -> Array:
        """Per-agent cutoff: ρ₀ widened by the largest possible approach speed."""
        closing = speeds + float(np.max(speeds, initial=0.0))
        return self._base_influence + closing * closing / (2.0 * self._decelerations)

    def sense(
        self, qs: Sequence[Array], qdots: Sequence[Array] | None = None, margin: float = 0.0
    ) -> list[Contact]:
        """Contacts of every pair within influence distance (+ ``margin``) at ``qs``.

        A positive ``margin`` senses farther than any field reaches, for the
        logs (the repulsion still only counts pairs within influence).
        """
        for geometry, q in zip(self.geometries, qs, strict=True):
            geometry.update(q)
        centers, radii = bounding_spheres(self.geometries)
        if qdots is None or not np.any(np.isfinite(self._decelerations)):
            speeds = np.zeros(len(qs))  # static fields: the cutoff does not depend on speed
        else:
            speeds = np.array(
                [
                    _speed_bound(g, q, qd)
                    for g, q, qd in zip(self.geometries, qs, qdots, strict=True)
                ]
            )
        influence = self._influence_bounds(speeds) + margin
        pairs = candidate_pairs(centers, radii, influence)
        contacts = []
        for a, b in pairs:
            a, b = int(a), int(b)
            if (a, b) in self.excluded:
                continue
            cutoff = float(max(influence[a], influence[b]))
            contact = self._closest(a, b, cutoff, qdots)
            if contact is not None:
                contacts.append(contact)
        self.contacts = contacts
        return contacts

    def _closest(
        self, a: int, b: int, cutoff: float, qdots: Sequence[Array] | None
    ) -> Contact | None:
        ga, gb = self.geometries[a], self.geometries[b]
        ca, cb = ga.piece_centers(), gb.piece_centers()
        gaps = (
            np.linalg.norm(ca[:, None, :] - cb[None, :, :], axis=2)
            - ga.piece_radii()[:, None]
            - gb.piece_radii()[None, :]
        )
        ks, ls = np.nonzero(gaps <= cutoff)
        if ks.size == 0:
            return None
        best = None
        best_pieces = (0, 0)
        # Nearest bounding spheres first: the true minimum is usually among them.
        for k, l in sorted(zip(ks.tolist(), ls.tolist(), strict=True), key=lambda kl: gaps[kl]):
            if best is not None and gaps[k, l] > best.distance:
                continue  # cannot beat the best distance found so far
            result = self.backend.distance(
                ga.pieces[k].handle, ga.piece_pose(k), gb.pieces[l].handle, gb.piece_pose(l)
            )
            self.pair_evaluations += 1
            if best is None or result.distance < best.distance:
                # Copies: a backend may reuse its result buffers on the next call.
                best = DistanceResult(
                    float(result.distance),
                    np.array(result.point_a, dtype=float),
                    np.array(result.point_b, dtype=float),
                    np.array(result.normal, dtype=float),
                )
                best_pieces = (k, l)
        assert best is not None
        if best.distance > cutoff:
            return None
        k, l = best_pieces
        J_a = ga.compute_point_jacobian(k, best.point_a)
        J_b = gb.compute_point_jacobian(l, best.point_b)
        # The witness points define the normal of separated shapes (what ρ's
        # gradient needs); the backend's normal only where they coincide.
        offset = np.asarray(best.point_b) - np.asarray(best.point_a)
        gap = float(np.linalg.norm(offset))
        n = offset / gap if best.distance > 0.0 and gap > 1e-12 else np.asarray(best.normal)
        gradient_a = -(n @ J_a)
        gradient_b = n @ J_b
        approach = 0.0
        if qdots is not None:
            approach = -float(gradient_a @ qdots[a] + gradient_b @ qdots[b])
        return Contact(
            a,
            b,
            float(best.distance),
            np.asarray(best.point_a, dtype=float),
            np.asarray(best.point_b, dtype=float),
            np.asarray(n, dtype=float),
            k,
            l,
            approach,
            gradient_a,
            gradient_b,
        )

    # -- repulsion -------------------------------------------------------------

    def compute_repulsion(
        self, i: int, contacts: Sequence[Contact]
    ) -> tuple[float, Array, Array, list[int]]:
        """U_i, ∂U_i/∂q_i, its Gauss–Newton Hessian, and the agents within i's influence."""
        value, gradient, hessian, _, sources = self._repulsion(i, contacts)
        return value, gradient, hessian, sources

    def _repulsion(
        self, i: int, contacts: Sequence[Contact]
    ) -> tuple[float, Array, Array, tuple[float, Array, Array], list[int]]:
        """As :meth:`compute_repulsion`, plus (U_s, ∂U_s/∂q, Hessian) of the saturated field."""
        n = self.geometries[i].n
        value, gradient, hessian = 0.0, np.zeros(n), np.zeros((n, n))
        value_s, gradient_s, hessian_s = 0.0, np.zeros(n), np.zeros((n, n))
        sources: list[int] = []
        field_i = self.fields[i]
        for c in contacts:
            if i not in (c.a, c.b):
                continue
            u, du, d2u, u_s, du_s, d2u_s = field_i.compute_terms(c.distance, c.approach_speed)
            if du == 0.0 and u == 0.0:
                continue  # beyond this agent's influence distance
            grad_rho = c.gradient_a if i == c.a else c.gradient_b
            outer = np.outer(grad_rho, grad_rho)
            value += u
            gradient += du * grad_rho
            hessian += d2u * outer
            value_s += u_s
            gradient_s += du_s * grad_rho
            hessian_s += d2u_s * outer
            sources.append(c.b if i == c.a else c.a)
        return value, gradient, hessian, (value_s, gradient_s, hessian_s), sources

    def update(
        self,
        qs: Sequence[Array],
        qdots: Sequence[Array] | None = None,
        margin: float = 0.0,
        skip: Iterable[int] = (),
    ) -> list[Contact]:
        """Sense at ``qs`` (see :meth:`sense`) and write every reacting agent's repulsion.

        The repulsion of every agent is also left in :attr:`arrays` (rows in
        agent order, padded to the largest n); the agents in ``skip`` (those a
        batched group evaluates from the arrays) get no per-agent write.
        """
        contacts = self.sense(qs, qdots, margin)
        self.arrays = arrays = self._accumulate(contacts)
        skipped = set(skip)
        for i, repulsion in enumerate(self.repulsions):
            if repulsion is None or i in skipped:
                continue
            if not arrays.touched[i]:
                repulsion.clear(qs[i])
                continue
            n = self.geometries[i].n
            repulsion.set(
                qs[i],
                float(arrays.value[i]),
                arrays.gradient[i, :n].copy(),
                arrays.hessian[i, :n, :n].copy(),
                (
                    float(arrays.steering_value[i]),
                    arrays.steering_gradient[i, :n].copy(),
                    arrays.steering_hessian[i, :n, :n].copy(),
                ),
            )
        return contacts

    def _accumulate(self, contacts: Sequence[Contact]) -> RepulsionArrays:
        """Every agent's U_i, ∂U_i/∂q_i and Gauss–Newton Hessian, and the saturated triple.

        The same sums as :meth:`_repulsion`, in the same order (contact by
        contact, an exact match), with the field terms evaluated for all
        contacts at once.
        """
        count, width = len(self.geometries), self._width
        arrays = RepulsionArrays.zeros(count, width)
        if not contacts:
            return arrays
        sides = 2 * len(contacts)
        agent = np.empty(sides, dtype=np.int64)
        rho = np.empty(sides)
        speed = np.empty(sides)
        grad = np.zeros((sides, width))
        for k, c in enumerate(contacts):
            agent[2 * k], agent[2 * k + 1] = c.a, c.b
            rho[2 * k] = rho[2 * k + 1] = c.distance
            speed[2 * k] = speed[2 * k + 1] = c.approach_speed
            grad[2 * k, : c.gradient_a.size] = c.gradient_a
            grad[2 * k + 1, : c.gradient_b.size] = c.gradient_b
        # The builder attaches the repulsions after construction: read them now.
        reacting = np.array([r is not None for r in self.repulsions], dtype=bool)
        keep = np.flatnonzero(reacting[agent])
        if keep.size == 0:
            return arrays
        agent, rho, speed, grad = agent[keep], rho[keep], speed[keep], grad[keep]
        u, du, d2u, u_s, du_s, d2u_s = _field_terms(
            self.fields, self._parameters, agent, rho, speed
        )
        outer = grad[:, :, None] * grad[:, None, :]
        np.add.at(arrays.value, agent, u)
        np.add.at(arrays.gradient, agent, du[:, None] * grad)
        np.add.at(arrays.hessian, agent, d2u[:, None, None] * outer)
        np.add.at(arrays.steering_value, agent, u_s)
        np.add.at(arrays.steering_gradient, agent, du_s[:, None] * grad)
        np.add.at(arrays.steering_hessian, agent, d2u_s[:, None, None] * outer)
        arrays.touched[agent] = True
        return arrays

    def repulsion_at(
        self, i: int, q: Array
    ) -> tuple[float, Array, Array, tuple[float, Array, Array]]:
        """Agent i's repulsion at its configuration ``q``, the others where last sensed.

        Approach speeds are those of the last :meth:`update` (zero for a pair
        not then in range).
        """
        geometry = self.geometries[i]
        geometry.update(q)
        center, radius = geometry.bounding_sphere()
        speeds = {(c.a, c.b): c.approach_speed for c in self.contacts}
        contacts = []
        for j, other in enumerate(self.geometries):
            if j == i or tuple(sorted((i, j))) in self.excluded:
                continue
            cutoff = float(
                max(
                    self.fields[i].compute_influence(speeds.get(tuple(sorted((i, j))), 0.0)),
                    self.fields[j].compute_influence(speeds.get(tuple(sorted((i, j))), 0.0)),
                )
            )
            other_center, other_radius = other.bounding_sphere()
            if np.linalg.norm(center - other_center) - radius - other_radius > cutoff:
                continue
            a, b = (i, j) if i < j else (j, i)
            contact = self._closest(a, b, cutoff, None)
            if contact is not None:
                speed = speeds.get((a, b), 0.0)
                contacts.append(dataclasses.replace(contact, approach_speed=speed))
        value, gradient, hessian, steering, _ = self._repulsion(i, contacts)
        return value, gradient, hessian, steering

    def make_provider(self, i: int) -> Callable[[Array], tuple[Any, ...]]:
        """The provider of agent i's :class:`RepulsionPotential` (see :meth:`repulsion_at`)."""
        return lambda q: self.repulsion_at(i, q)

    def active_sources(self, i: int) -> list[str]:
        """Names of the agents whose field agent i felt at the last update."""
        _, _, _, sources = self.compute_repulsion(i, self.contacts)
        return [self.names[j] for j in sources]

    def describe(self) -> str:
        """Short description."""
        return (
            f"avoidance: {self.backend.name} distances, {len(self.names)} agents, "
            f"safety margin {self.safety_margin:g} m"
        )


def _speed_bound(geometry: AgentGeometry, q: Array, qdot: Array) -> float:
    """An upper bound on the speed of any point of the agent [m/s]."""
    centers = geometry.piece_centers()
    radii = geometry.piece_radii()
    worst = 0.0
    for k in range(len(geometry.pieces)):
        J = geometry.compute_point_jacobian(k, centers[k])
        # Speed of the piece's origin plus what rotation adds within its radius.
        spin = radii[k] * _angular_speed(geometry, q, qdot)
        worst = max(worst, float(np.linalg.norm(J @ qdot)) + spin)
    return worst


def _angular_speed(geometry: AgentGeometry, q: Array, qdot: Array) -> float:
    # Planar bases turn at |θ̇|; for chains, Σ|q̇| bounds the angular speed of any link.
    if isinstance(geometry, PlanarBodyGeometry):
        return abs(float(qdot[2]))
    return float(np.sum(np.abs(qdot)))
