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
import math
from collections.abc import Callable, Iterable, Sequence
from collections.abc import Sequence as SequenceABC
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from ..potentials.repulsive_potential import RepulsionPotential, RepulsivePotential
from .broadphase import candidate_pairs
from .distance import DistanceBackend
from .geometry import AgentGeometry, PlanarBodyGeometry
from .planar_distance import PieceDistances, PlanarPieces, piece_distances
from .reciprocal import ReciprocalShaping

Array = npt.NDArray[np.float64]

#: Teams larger than this log distances only within the fields' reach by default.
LARGE_TEAM = 100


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


class AgentRows(SequenceABC):
    """Every agent's q (or q̇) as the rows of one padded array: ``rows[i]`` is agent i's.

    What a batched simulator hands to :meth:`Avoidance.update`, so that the
    wheeled bases are read as one block (``array[pool rows, :3]``) instead
    of agent by agent.
    """

    def __init__(self, array: Array, sizes: Sequence[int]) -> None:
        """Args: array: [N, n_max], agent i's vector in its first sizes[i] entries; sizes: n_i."""
        self.array = array
        self.sizes = list(sizes)

    def __len__(self) -> int:
        return len(self.sizes)

    def __getitem__(self, i: int) -> Array:  # type: ignore[override]
        return self.array[i, : self.sizes[i]]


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
        touched: agents with at least one contact, or a held shaping force [N].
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
    """:meth:`RepulsivePotential.compute_terms` for many (agent, ρ, v), operation for operation."""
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
        batched_narrow_phase: bool = True,
        circulation: float = 0.0,
        tank_energy: float = 0.0,
        circulating: Sequence[bool] | None = None,
        reciprocal: ReciprocalShaping | None = None,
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
                distance, or 0 for teams of more than :data:`LARGE_TEAM` agents.
            circulation: κ ≥ 0, the gain of the circulation force (see
                :meth:`_circulate`); 0: none.
            tank_energy: T₀ [J], each circulating agent's energy tank at the start.
            circulating: which agents get the circulation force (default all
                planar bases).
            reciprocal: the shaped ORCA reference of wheeled agents
                (:class:`~nhpbc.collision.reciprocal.ReciprocalShaping`), paid
                from the same kind of tank (``tank_energy``); None: none.
            batched_narrow_phase: wheeled bases' piece pairs get closed-form
                distances, all pairs at once
                (:mod:`nhpbc.collision.planar_distance`), and the backend only
                the pairs those cannot resolve; False: the backend for every
                piece pair, one by one.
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
        self.repulsions = repulsions if repulsions is not None else [None] * len(names)
        self._base_influence = np.array([f.influence_distance for f in self.fields])
        self._decelerations = np.array(
            [np.inf if f.max_deceleration is None else f.max_deceleration for f in self.fields]
        )
        if report_distance is None:
            # Large teams: every pair within twice the reach is thousands of
            # narrow-phase queries per log sample, more than the control costs.
            report_distance = (
                float(np.max(self._base_influence)) if len(self.names) <= LARGE_TEAM else 0.0
            )
        self.report_distance = float(report_distance)
        self.batched_narrow_phase = bool(batched_narrow_phase)
        if not (np.isfinite(circulation) and circulation >= 0.0):
            raise ValueError(f"circulation must be a number >= 0, got {circulation}")
        if (circulation or reciprocal is not None) and not (
            np.isfinite(tank_energy) and tank_energy > 0.0
        ):
            raise ValueError(f"tank_energy must be a positive number, got {tank_energy}")
        self.circulation = float(circulation)
        self.tank_capacity = float(tank_energy)
        count = len(self.names)
        if circulating is None:
            circulating = [isinstance(g, PlanarBodyGeometry) for g in self.geometries]
        self.circulating = np.asarray(circulating, dtype=bool)
        self.reciprocal = reciprocal
        if reciprocal is not None:
            self.circulating[reciprocal.rows] = True  # their tanks pay for the shaping
        #: The held shaping force of the reciprocal reference, planar (newtons), [N, 2].
        self.shaping_force = np.zeros((count, 2))
        #: Its safe velocities v_safe, planar [N, 2] (m/s).
        self.safe_velocity = np.full((count, 2), np.nan)
        self._allowed: npt.NDArray[np.bool_] | None = None
        self._shaping_held = False
        #: T_i, the energy each agent's circulation may still inject [J].
        self.tank = np.where(self.circulating, self.tank_capacity, 0.0)
        #: The circulation force each agent was last given, planar (newtons), [N, 2].
        self.circulation_force = np.zeros((count, 2))
        self._tank_position: Array | None = None
        self.contacts: list[Contact] = []
        self.pair_evaluations = 0
        self._width = max(g.n for g in self.geometries)
        planar = [i for i, g in enumerate(self.geometries) if isinstance(g, PlanarBodyGeometry)]
        self._pool = _PlanarPool(self.geometries, planar) if len(planar) >= 2 else None
        pooled = set(planar) if self._pool is not None else set()
        self._others = [i for i in range(len(self.geometries)) if i not in pooled]
        self._parameters = _FieldParameters(self.fields)
        self.arrays = RepulsionArrays.zeros(len(self.names), self._width)
        #: Agents whose pairs are sensed (None: every pair); see :meth:`focus_on`.
        self.focus: npt.NDArray[np.bool_] | None = None

    def focus_on(self, agents: Iterable[int] | None) -> None:
        """Sense only the pairs with at least one of ``agents`` (team indices); None: all.

        One process of a distributed run hosts some agents: the repulsions of
        the others are computed by their own processes, so the pairs between
        two of them are not its business. The contacts, the repulsion of the
        agents in focus and the logged distances of their pairs are those of
        sensing the whole team. :meth:`reset` (a new run) senses all again.
        """
        if agents is None:
            self.focus = None
            return
        focus = np.zeros(len(self.names), dtype=bool)
        focus[list(agents)] = True
        self.focus = focus

    @property
    def repulsions(self) -> tuple[RepulsionPotential | None, ...]:
        """Each agent's controller-side potential, or None for an agent that does not react."""
        return self._repulsions

    @repulsions.setter
    def repulsions(self, values: Sequence[RepulsionPotential | None]) -> None:
        # A tuple, so that the mask of reacting agents cannot go stale.
        self._repulsions = tuple(values)
        self._reacting = np.array([r is not None for r in self._repulsions], dtype=bool)

    def reset(self) -> None:
        """Forget what was sensed: no contact, no repulsion, nothing sensed yet.

        Called at the start of every run, so that a run never reads the
        distances of the end of the previous one.
        """
        self.contacts = []
        self.pair_evaluations = 0
        self.focus = None
        self.arrays = RepulsionArrays.zeros(len(self.names), self._width)
        self.shaping_force[:] = 0.0
        self.safe_velocity[:] = np.nan
        self._shaping_held = False
        for repulsion in self._repulsions:
            if repulsion is not None:
                repulsion.clear()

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
        Wheeled bases (:class:`PlanarBodyGeometry`) are placed, bounded and
        filtered piece by piece with arrays over all of them; only the piece
        pairs that survive reach the distance backend.
        """
        for i in self._others:
            self.geometries[i].update(qs[i])
        pool = self._pool
        if pool is not None:
            # Pooled bases are placed as arrays; their geometry objects only
            # where a narrow-phase query needs them (below).
            pool.place(qs, qdots)
        centers, radii = self._bounding_spheres()
        if qdots is None or not np.any(np.isfinite(self._decelerations)):
            speeds = np.zeros(len(qs))  # static fields: the cutoff does not depend on speed
        else:
            speeds = np.empty(len(qs))
            for i in self._others:
                speeds[i] = _speed_bound(self.geometries[i], qs[i], qdots[i])
            if pool is not None:
                speeds[pool.indices] = pool.speed_bounds()
        influence = self._influence_bounds(speeds) + margin
        pairs = candidate_pairs(centers, radii, influence)
        if len(pairs) and self.focus is not None:
            pairs = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
            pairs = pairs[self.focus[pairs[:, 0]] | self.focus[pairs[:, 1]]]
        if len(pairs) == 0:
            self.contacts = []
            return self.contacts
        pairs = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
        cutoffs = np.maximum(influence[pairs[:, 0]], influence[pairs[:, 1]])
        gaps: dict[int, Array] = {}
        found: dict[int, Contact] = {}
        skip = np.zeros(len(pairs), dtype=bool)
        if pool is not None:
            rows_a, rows_b = pool.row[pairs[:, 0]], pool.row[pairs[:, 1]]
            both = np.flatnonzero((rows_a >= 0) & (rows_b >= 0))
            if both.size:
                ra, rb = rows_a[both], rows_b[both]
                piece_gaps = pool.gaps(ra, rb)
                # The boxes' bound where the spheres do not already rule a piece pair out.
                m, k, l = np.nonzero(piece_gaps <= cutoffs[both, None, None])
                piece_gaps[m, k, l] = np.maximum(
                    piece_gaps[m, k, l], pool.box_bounds(ra[m], k, rb[m], l)
                )
                near = np.any(piece_gaps <= cutoffs[both, None, None], axis=(1, 2))
                skip[both[~near]] = True
                if self.batched_narrow_phase:
                    # Every pooled pair is settled here, in one vectorised pass.
                    skip[both] = True
                    found = self._pooled_contacts(
                        pairs, cutoffs, both[near], piece_gaps[near], qdots
                    )
                else:
                    for m in np.flatnonzero(near):
                        gaps[int(both[m])] = piece_gaps[m]
        if not np.any(~skip):
            self.contacts = list(found.values())
            return self.contacts
        contacts = []
        for m in sorted(set(np.flatnonzero(~skip).tolist()) | set(found)):
            if m in found:
                contacts.append(found[m])
                continue
            a, b = int(pairs[m, 0]), int(pairs[m, 1])
            if (a, b) in self.excluded:
                continue
            piece_gaps = gaps.get(int(m))
            poses = None
            if pool is not None:
                # Pooled bases' own geometry objects are placed only when needed.
                for i in (a, b):
                    if pool.row[i] >= 0:
                        self.geometries[i].update(qs[i])
                if piece_gaps is not None:
                    poses = (pool.poses(int(pool.row[a])), pool.poses(int(pool.row[b])))
            contact = self._closest(a, b, float(cutoffs[m]), qdots, piece_gaps, poses)
            if contact is not None:
                contacts.append(contact)
        self.contacts = contacts
        return contacts

    def _pooled_contacts(
        self,
        pairs: npt.NDArray[np.int64],
        cutoffs: Array,
        index: npt.NDArray[np.int64],
        stacked: Array,
        qdots: Sequence[Array] | None,
    ) -> dict[int, Contact]:
        """Contacts of the pooled base pairs ``pairs[index]`` (the batched narrow phase).

        ``stacked`` [M, P, P] holds lower bounds of their piece pairs' distances.

        Every piece pair within reach gets its closed-form distance
        (:mod:`nhpbc.collision.planar_distance`) in one vectorised pass; the
        piece pairs it cannot resolve go to the distance backend, one by one,
        only while their lower bound can still beat the base pair's best.
        Returns the contacts by index into ``pairs``; a pooled pair missing
        from the result has no contact within reach.
        """
        pool = self._pool
        assert pool is not None
        if self.excluded:
            keep = np.array(
                [tuple(pairs[m].tolist()) not in self.excluded for m in index.tolist()],
                dtype=bool,
            )
            index, stacked = index[keep], stacked[keep]
        if index.size == 0:
            return {}
        limit = cutoffs[index]
        count = len(index)
        rows_a, rows_b = pool.row[pairs[index, 0]], pool.row[pairs[index, 1]]
        centers, axes = pool.centers, pool.pieces.place_axes(pool._c, pool._s)
        # Two passes: the piece pair of least bound of every base pair first;
        # then only the piece pairs whose bound is below the best found.
        width = stacked.shape[1]
        flat = stacked.reshape(count, -1)
        first = np.argmin(flat, axis=1)
        everyone = np.arange(count)
        opening = piece_distances(
            pool.pieces, centers, axes, rows_a, first // width, rows_b, first % width
        )
        best = np.where(opening.resolved, opening.distance, np.inf)
        rest = flat <= np.minimum(best, limit)[:, None]
        rest[everyone, first] = False
        m, kl = np.nonzero(rest)
        m = np.concatenate([everyone, m])
        kl = np.concatenate([first, kl])
        k, l = kl // width, kl % width
        tail = piece_distances(
            pool.pieces, centers, axes, rows_a[m[count:]], k[count:], rows_b[m[count:]], l[count:]
        )
        result = PieceDistances(
            *(np.concatenate([x, y]) for x, y in zip(opening, tail, strict=True))
        )
        self.pair_evaluations += int(m.size)
        np.minimum.at(best, m[result.resolved], result.distance[result.resolved])
        # Exact distances of unresolved piece pairs that can still beat the best.
        rho = np.where(result.resolved, result.distance, np.inf)
        point_a, point_b = result.point_a, result.point_b
        bounds = np.maximum(stacked[m, k, l], result.bound)
        for j in np.flatnonzero(~result.resolved & (bounds < best[m]) & (bounds <= limit[m])):
            mj = int(m[j])
            if bounds[j] >= best[mj]:
                continue
            ra, rb = int(rows_a[mj]), int(rows_b[mj])
            a, b = int(pairs[index[mj], 0]), int(pairs[index[mj], 1])
            pieces_a, pieces_b = self.geometries[a].pieces, self.geometries[b].pieces
            exact = self.backend.distance(
                pieces_a[int(k[j])].handle,
                pool.pose(ra, int(k[j])),
                pieces_b[int(l[j])].handle,
                pool.pose(rb, int(l[j])),
            )
            self.pair_evaluations += 1
            rho[j] = float(exact.distance)
            point_a[j], point_b[j] = exact.point_a, exact.point_b
            best[mj] = min(best[mj], rho[j])
        # The closest piece pair of every base pair (the first of equals).
        order = np.lexsort((np.arange(m.size), rho, m))
        first = np.ones(order.size, dtype=bool)
        first[1:] = m[order][1:] != m[order][:-1]
        chosen = order[first]
        within = rho[chosen] <= limit[m[chosen]]
        chosen = chosen[within]
        if chosen.size == 0:
            return {}
        pm = index[m[chosen]]
        a, b = pairs[pm, 0], pairs[pm, 1]
        pa, pb = point_a[chosen], point_b[chosen]
        offset = pb - pa
        gap = np.linalg.norm(offset, axis=1)
        distance = rho[chosen]
        normal = np.zeros_like(offset)
        separated = (distance > 0.0) & (gap > 1e-12)
        normal[separated] = offset[separated] / gap[separated, None]
        # Touching or overlapping (from the backend): its normal, recomputed one by one.
        for j in np.flatnonzero(~separated).tolist():
            c = chosen[j]
            ra, rb = int(rows_a[m[c]]), int(rows_b[m[c]])
            exact = self.backend.distance(
                self.geometries[int(a[j])].pieces[int(k[c])].handle,
                pool.pose(ra, int(k[c])),
                self.geometries[int(b[j])].pieces[int(l[c])].handle,
                pool.pose(rb, int(l[c])),
            )
            normal[j] = np.asarray(exact.normal, dtype=float)
        base_a, base_b = pool.q[pool.row[a]], pool.q[pool.row[b]]
        # ∂ρ/∂q = ∓ nᵀ J(p), J(p) = [e_x, e_y, ẑ × (p - base)] (PlanarBodyGeometry).
        gradient_a = np.empty((chosen.size, 3))
        gradient_b = np.empty((chosen.size, 3))
        gradient_a[:, :2] = -normal[:, :2]
        gradient_b[:, :2] = normal[:, :2]
        gradient_a[:, 2] = -(
            -normal[:, 0] * (pa[:, 1] - base_a[:, 1]) + normal[:, 1] * (pa[:, 0] - base_a[:, 0])
        )
        gradient_b[:, 2] = -normal[:, 0] * (pb[:, 1] - base_b[:, 1]) + normal[:, 1] * (
            pb[:, 0] - base_b[:, 0]
        )
        approach = np.zeros(chosen.size)
        if qdots is not None and pool.qdot is not None:
            qd_a, qd_b = pool.qdot[pool.row[a]], pool.qdot[pool.row[b]]
            approach = -(np.sum(gradient_a * qd_a, 1) + np.sum(gradient_b * qd_b, 1))
        return {
            int(pm[j]): Contact(
                int(a[j]),
                int(b[j]),
                float(distance[j]),
                pa[j],
                pb[j],
                normal[j],
                int(k[chosen[j]]),
                int(l[chosen[j]]),
                float(approach[j]),
                gradient_a[j],
                gradient_b[j],
            )
            for j in range(chosen.size)
        }

    def _bounding_spheres(self) -> tuple[Array, Array]:
        """Every agent's bounding sphere (after the geometries are placed)."""
        count = len(self.geometries)
        centers = np.empty((count, 3))
        radii = np.empty(count)
        for i in self._others:
            centers[i], radii[i] = self.geometries[i].bounding_sphere()
        pool = self._pool
        if pool is not None:
            centers[pool.indices] = pool.base
            radii[pool.indices] = pool.radius
        return centers, radii

    def _closest(
        self,
        a: int,
        b: int,
        cutoff: float,
        qdots: Sequence[Array] | None,
        gaps: Array | None = None,
        poses: tuple[Callable[[int], Any], Callable[[int], Any]] | None = None,
    ) -> Contact | None:
        ga, gb = self.geometries[a], self.geometries[b]
        if gaps is None:
            ca, cb = ga.piece_centers(), gb.piece_centers()
            gaps = (
                np.linalg.norm(ca[:, None, :] - cb[None, :, :], axis=2)
                - ga.piece_radii()[:, None]
                - gb.piece_radii()[None, :]
            )
        else:
            gaps = gaps[: len(ga.pieces), : len(gb.pieces)]
        ks, ls = np.nonzero(gaps <= cutoff)
        if ks.size == 0:
            return None
        candidates = gaps[ks, ls]
        # Nearest bounding spheres first: the true minimum is usually among them.
        order = np.argsort(candidates, kind="stable")
        pose_a = ga.piece_pose if poses is None else poses[0]
        pose_b = gb.piece_pose if poses is None else poses[1]
        pieces_a, pieces_b = ga.pieces, gb.pieces
        distance = self.backend.distance
        best = None
        best_distance = np.inf
        best_pieces = (0, 0)
        for k, l, bound in zip(
            ks[order].tolist(), ls[order].tolist(), candidates[order].tolist(), strict=True
        ):
            if bound > best_distance:
                continue  # cannot beat the best distance found so far
            result = distance(pieces_a[k].handle, pose_a(k), pieces_b[l].handle, pose_b(l))
            self.pair_evaluations += 1
            if best is None or result.distance < best_distance:
                # The backends return fresh arrays (not buffers they reuse).
                best = result
                best_distance = float(result.distance)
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
        gap = math.sqrt(float(offset @ offset))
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
        advance: bool = False,
    ) -> list[Contact]:
        """Sense at ``qs`` (see :meth:`sense`) and write every reacting agent's repulsion.

        ``advance``: ``qs`` is the next sample of the trajectory (a zero-order
        hold's): the energy tanks of the circulation are charged with the work
        the held circulation force did since the last one (:meth:`_circulate`).

        The repulsion of every agent is also left in :attr:`arrays` (rows in
        agent order, padded to the largest n); the agents in ``skip`` (those a
        batched group evaluates from the arrays) get no per-agent write.
        """
        contacts = self.sense(qs, qdots, margin)
        self.arrays = self._accumulate(contacts)
        if self.circulation or self.reciprocal is not None:
            self._circulate(qs, advance, qdots)
        writes = self._reacting.copy()
        skipped = np.fromiter(skip, dtype=np.int64)
        writes[skipped] = False
        for i in np.flatnonzero(writes).tolist():
            self.write_repulsion(i, qs[i])
        return contacts

    def _circulate(
        self, qs: Sequence[Array], advance: bool, qdots: Sequence[Array] | None = None
    ) -> None:
        r"""Add the circulation force and the shaped reference to the planar rows, from a tank.

        Circulation: agent i is pushed along its saturated repulsion turned
        90° to the left (to the right of the other robot, seen from i, when
        it is ahead): F_c,i = -σ_i κ E ∂U_s,i/∂s with E = [[0, -1], [1, 0]],
        in both the translation's and the steering term's gradient, so that
        the robot also turns into it. Reciprocal reference (``reciprocal``):
        the shaping term w_i of
        :class:`~nhpbc.collision.reciprocal.ReciprocalShaping`, computed at
        each sample and held, enters both gradients as σ_i w_i (force
        -σ_i w_i). Neither force is a gradient: they can inject energy. Each
        agent's tank T_i pays for them: at every sample, T_i -= F_i · Δs_i
        (the work of the forces held since the last sample), and
        σ_i = clip(T_i / (0.1 T₀), 0, 1) switches them off as the tank
        empties; T_i never exceeds T₀ (energy the forces take out refills it
        up to there). So H_d,i + T_i does not rise where H_d,i alone would not
        (docs/theory.md §10.8, §10.11).
        """
        rows = np.flatnonzero(self.circulating)
        if isinstance(qs, AgentRows):
            position = qs.array[rows, :2]
        else:
            position = np.array([np.asarray(qs[i])[:2] for i in rows.tolist()]).reshape(-1, 2)
        if advance:
            if self._tank_position is not None:
                force = self.circulation_force[rows] + self.shaping_force[rows]
                work = np.sum(force * (position - self._tank_position), 1)
                self.tank[rows] = np.clip(self.tank[rows] - work, 0.0, self.tank_capacity)
            self._tank_position = position.copy()
        gate = np.clip(self.tank / (0.1 * self.tank_capacity), 0.0, 1.0)
        arrays = self.arrays
        if self.circulation:
            g = arrays.steering_gradient[rows, :2]
            turned = (self.circulation * gate[rows])[:, None] * np.column_stack([-g[:, 1], g[:, 0]])
            arrays.gradient[rows, :2] += turned
            arrays.steering_gradient[rows, :2] += turned
            self.circulation_force[rows] = -turned
        shaping = self.reciprocal
        if shaping is None:
            return
        if advance or not getattr(self, "_shaping_held", False):
            self._shape(shaping, qs, qdots, gate)
        w = -self.shaping_force[shaping.rows]
        arrays.gradient[shaping.rows, :2] += w
        arrays.steering_gradient[shaping.rows, :2] += w
        # A robot shaped by a neighbour beyond every field's reach has no
        # contact, but its law must read the force as a batched one does.
        arrays.touched[shaping.rows[np.any(w != 0.0, axis=1)]] = True

    def _shape(
        self,
        shaping: ReciprocalShaping,
        qs: Sequence[Array],
        qdots: Sequence[Array] | None,
        gate: Array,
    ) -> None:
        """Compute and hold the reciprocal reference's force (:meth:`_circulate`)."""
        planar = shaping.planar
        if isinstance(qs, AgentRows):
            q = qs.array[planar, :3]
        else:
            q = np.array([np.asarray(qs[i])[:3] for i in planar.tolist()]).reshape(-1, 3)
        if qdots is None:
            velocity = np.zeros((planar.size, 3))
        elif isinstance(qdots, AgentRows):
            velocity = qdots.array[planar, :3]
        else:
            velocity = np.array([np.asarray(qdots[i])[:3] for i in planar.tolist()]).reshape(-1, 3)
        if self._allowed is None:
            index = {int(j): k for k, j in enumerate(planar)}
            allowed = np.ones((planar.size, planar.size), dtype=bool)
            for a, b in self.excluded:
                if a in index and b in index:
                    allowed[index[a], index[b]] = allowed[index[b], index[a]] = False
            self._allowed = allowed
        w, v_safe = shaping.compute_shaping(q, velocity, self._allowed)
        self.shaping_force[shaping.rows] = -gate[shaping.rows, None] * w
        self.safe_velocity[shaping.rows] = v_safe
        self._shaping_held = True

    def write_repulsion(self, i: int, q: Array) -> None:
        """Write agent i's :class:`RepulsionPotential` at ``q`` from :attr:`arrays`.

        :meth:`update` does it for every reacting agent it does not skip; a
        batched group calls it for a member whose own controller must read
        its repulsion (a rare event, such as choosing a re-aim heading).
        """
        repulsion = self.repulsions[i]
        if repulsion is None:
            return
        arrays = self.arrays
        if not arrays.touched[i]:
            repulsion.clear(q)
            return
        n = self.geometries[i].n
        repulsion.set(
            q,
            float(arrays.value[i]),
            arrays.gradient[i, :n].copy(),
            arrays.hessian[i, :n, :n].copy(),
            (
                float(arrays.steering_value[i]),
                arrays.steering_gradient[i, :n].copy(),
                arrays.steering_hessian[i, :n, :n].copy(),
            ),
        )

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
        keep = np.flatnonzero(self._reacting[agent])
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
        if self._pool is not None and hasattr(self._pool, "q"):
            self._pool.sync(self.geometries)  # the others where last sensed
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
        if self.reciprocal is not None and self.circulating[i]:
            # The reciprocal reference's force is held over the sample: the
            # same wherever in it the law is evaluated (an event's location).
            w = -self.shaping_force[i]
            gradient = gradient.copy()
            gradient[:2] += w
            steering_gradient = steering[1].copy()
            steering_gradient[:2] += w
            steering = (steering[0], steering_gradient, steering[2])
        return value, gradient, hessian, steering

    def make_provider(self, i: int) -> Callable[[Array], tuple[Any, ...]]:
        """The provider of agent i's :class:`RepulsionPotential` (see :meth:`repulsion_at`)."""
        return lambda q: self.repulsion_at(i, q)

    def all_active_sources(self) -> list[list[str]]:
        """:meth:`active_sources` of every agent, from one pass over the contacts."""
        sources: list[list[str]] = [[] for _ in self.names]
        if not self.contacts:
            return sources
        agent = np.array([[c.a, c.b] for c in self.contacts], dtype=np.int64).ravel()
        other = np.array([[c.b, c.a] for c in self.contacts], dtype=np.int64).ravel()
        rho = np.repeat([c.distance for c in self.contacts], 2)
        speed = np.repeat([c.approach_speed for c in self.contacts], 2)
        u, du, *_ = _field_terms(self.fields, self._parameters, agent, rho, speed)
        for k in np.flatnonzero((u != 0.0) | (du != 0.0)):
            sources[int(agent[k])].append(self.names[int(other[k])])
        return sources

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


class _PlanarPool:
    """The pieces of every wheeled base, as arrays padded to the most pieces.

    Placement, bounding spheres, speed bounds and the piece-pair gaps of
    :meth:`Avoidance._closest` for all of them at once, with the same
    formulas as :class:`PlanarBodyGeometry` (padded pieces have a radius of
    -10¹² m: their gaps never pass a filter).
    """

    def __init__(self, geometries: Sequence[AgentGeometry], indices: Sequence[int]) -> None:
        self.indices = np.asarray(indices, dtype=np.int64)
        planar = [geometries[i] for i in indices]
        self.row = np.full(len(geometries), -1, dtype=np.int64)
        self.row[self.indices] = np.arange(len(planar))
        width = max(len(g.pieces) for g in planar)
        self.local = np.zeros((len(planar), width, 3))
        self.piece_radius = np.full((len(planar), width), -1e12)
        for j, g in enumerate(planar):
            count = len(g.pieces)
            self.local[j, :count] = g.local_translations  # type: ignore[attr-defined]
            self.piece_radius[j, :count] = g.piece_radii()
        self.radius = np.array([g.radius for g in planar])  # type: ignore[attr-defined]
        self.local_rotation = np.tile(np.eye(3), (len(planar), width, 1, 1))
        for j, g in enumerate(planar):
            self.local_rotation[j, : len(g.pieces)] = g.local_rotations  # type: ignore[attr-defined]
        self._poses: dict[tuple[int, int], pin.SE3] = {}
        self.pieces = PlanarPieces(planar)
        # Each piece's box in the base frame (centre, half extents), for the
        # separating-axis bound of :meth:`gaps`; padded pieces are empty.
        self.box_center = np.zeros((len(planar), width, 3))
        self.box_half = np.zeros((len(planar), width, 3))
        for j, g in enumerate(planar):
            for k, piece in enumerate(g.pieces):
                corners = _local_box(piece.shape)
                placed = corners @ g.local_rotations[k].T + g.local_translations[k]  # type: ignore[attr-defined]
                low, high = placed.min(axis=0), placed.max(axis=0)
                self.box_center[j, k] = 0.5 * (low + high)
                self.box_half[j, k] = 0.5 * (high - low)

    def place(self, qs: Sequence[Array], qdots: Sequence[Array] | None) -> None:
        """World piece origins [N_p, P, 3] at the bases' q (and their q̇)."""
        if isinstance(qs, AgentRows):
            q = qs.array[self.indices, :3]
        else:
            q = np.array([qs[i] for i in self.indices.tolist()])
        self.q = q
        if qdots is None:
            self.qdot = None
        elif isinstance(qdots, AgentRows):
            self.qdot = qdots.array[self.indices, :3]
        else:
            self.qdot = np.array([qdots[i] for i in self.indices.tolist()])
        c, s = np.cos(q[:, 2]), np.sin(q[:, 2])
        self.base = np.zeros((len(q), 3))
        self.base[:, :2] = q[:, :2]
        local = self.local
        self.centers = np.empty_like(local)
        # base + R(θ) t, R a rotation about the vertical.
        self.centers[:, :, 0] = q[:, None, 0] + (
            c[:, None] * local[:, :, 0] - s[:, None] * local[:, :, 1]
        )
        self.centers[:, :, 1] = q[:, None, 1] + (
            s[:, None] * local[:, :, 0] + c[:, None] * local[:, :, 1]
        )
        self.centers[:, :, 2] = local[:, :, 2]
        self._c, self._s = c, s
        self._poses = {}
        box = self.box_center
        self.box_world = np.empty_like(box)
        self.box_world[:, :, 0] = q[:, None, 0] + (
            c[:, None] * box[:, :, 0] - s[:, None] * box[:, :, 1]
        )
        self.box_world[:, :, 1] = q[:, None, 1] + (
            s[:, None] * box[:, :, 0] + c[:, None] * box[:, :, 1]
        )
        self.box_world[:, :, 2] = box[:, :, 2]

    def pose(self, row: int, k: int) -> pin.SE3:
        """World placement of piece ``k`` of base ``row`` (as PlanarBodyGeometry.piece_pose)."""
        pose = self._poses.get((row, k))
        if pose is None:
            c, s = float(self._c[row]), float(self._s[row])
            R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
            pose = self._poses[(row, k)] = pin.SE3(
                R @ self.local_rotation[row, k], self.centers[row, k]
            )
        return pose

    def poses(self, row: int) -> Callable[[int], pin.SE3]:
        """Piece placements of base ``row``, as a function of the piece index."""
        return lambda k: self.pose(row, k)

    def speed_bounds(self) -> Array:
        """:func:`_speed_bound` of every base [N_p]."""
        assert self.qdot is not None
        qd, q, centers = self.qdot, self.q, self.centers
        vx = qd[:, None, 0] - (centers[:, :, 1] - q[:, None, 1]) * qd[:, None, 2]
        vy = qd[:, None, 1] + (centers[:, :, 0] - q[:, None, 0]) * qd[:, None, 2]
        spin = self.piece_radius * np.abs(qd[:, None, 2])
        return np.maximum(np.max(np.hypot(vx, vy) + spin, axis=1), 0.0)

    def gaps(self, rows_a: npt.NDArray[np.int64], rows_b: npt.NDArray[np.int64]) -> Array:
        """Bounding-sphere gaps of every piece pair of the base pairs [M, P, P]."""
        ca, cb = self.centers[rows_a], self.centers[rows_b]
        delta = ca[:, :, None, :] - cb[:, None, :, :]
        distance = np.sqrt(np.einsum("mkli,mkli->mkl", delta, delta))
        return distance - self.piece_radius[rows_a, :, None] - self.piece_radius[rows_b, None, :]

    def box_bounds(
        self,
        rows_a: npt.NDArray[np.int64],
        k: npt.NDArray[np.int64],
        rows_b: npt.NDArray[np.int64],
        l: npt.NDArray[np.int64],
    ) -> Array:
        """Separating-axis lower bounds of the distance of pieces (row_a, k) and (row_b, l).

        Each piece's box in its base frame turns with the base about the
        vertical. Along a unit axis u the projections of two convex sets are
        at least |Δc·u| - h_a(u) - h_b(u) apart, so is the sets' distance; with
        the in-plane axes of both boxes and the vertical,
        ρ ≥ √(max(0, s_plane)² + max(0, s_z)²) (or the larger of the two when
        both overlap). The pieces are inside their boxes, so the bound holds
        for them.
        """
        c, s = self._c, self._s
        ca, sa, cb, sb = c[rows_a], s[rows_a], c[rows_b], s[rows_b]
        delta = self.box_world[rows_b, l] - self.box_world[rows_a, k]
        dx, dy, dz = delta[:, 0], delta[:, 1], delta[:, 2]
        ha, hb = self.box_half[rows_a, k], self.box_half[rows_b, l]
        cos_d = np.abs(ca * cb + sa * sb)  # |cos(θ_b - θ_a)|
        sin_d = np.abs(sb * ca - cb * sa)  # |sin(θ_b - θ_a)|
        a_on_b1 = ha[:, 0] * cos_d + ha[:, 1] * sin_d
        a_on_b2 = ha[:, 0] * sin_d + ha[:, 1] * cos_d
        b_on_a1 = hb[:, 0] * cos_d + hb[:, 1] * sin_d
        b_on_a2 = hb[:, 0] * sin_d + hb[:, 1] * cos_d
        plane = np.maximum(
            np.maximum(
                np.abs(dx * ca + dy * sa) - ha[:, 0] - b_on_a1,
                np.abs(dy * ca - dx * sa) - ha[:, 1] - b_on_a2,
            ),
            np.maximum(
                np.abs(dx * cb + dy * sb) - hb[:, 0] - a_on_b1,
                np.abs(dy * cb - dx * sb) - hb[:, 1] - a_on_b2,
            ),
        )
        vertical = np.abs(dz) - ha[:, 2] - hb[:, 2]
        return np.where(
            (plane > 0.0) | (vertical > 0.0),
            np.hypot(np.maximum(plane, 0.0), np.maximum(vertical, 0.0)),
            np.maximum(plane, vertical),
        )

    def sync(self, geometries: Sequence[AgentGeometry]) -> None:
        """Place every pooled geometry object where the pool last placed it."""
        for j, i in enumerate(self.indices.tolist()):
            geometries[i].update(self.q[j])


def _local_box(shape: Any) -> Array:
    """Corners of a box that contains ``shape``, in the shape's frame [8, 3]."""
    if shape.kind == "box":
        half = np.asarray(shape.half_extents, dtype=float)
    elif shape.kind == "sphere":
        half = np.full(3, shape.radius)
    elif shape.kind in ("cylinder", "cone"):
        half = np.array([shape.radius, shape.radius, 0.5 * shape.length])
    elif shape.kind == "capsule":
        half = np.array([shape.radius, shape.radius, 0.5 * shape.length + shape.radius])
    else:
        vertices = np.asarray(shape.vertices, dtype=float)
        low, high = vertices.min(axis=0), vertices.max(axis=0)
        signs = np.array([[(k >> 2) & 1, (k >> 1) & 1, k & 1] for k in range(8)], dtype=bool)
        return np.where(signs, high, low)
    signs = np.array([[(k >> 2) & 1, (k >> 1) & 1, k & 1] for k in range(8)]) * 2.0 - 1.0
    return signs * half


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
