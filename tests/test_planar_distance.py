"""The batched planar narrow phase against coal, pair by pair, on seeded random poses.

:mod:`nhpbc.collision.planar_distance` claims exact distances for prisms
(boxes and cylinders with a vertical axis), lying cylinders whose axis
height a prism spans, and spheres; these tests hold every resolved pair to
coal's distance, witness points and normal, check that it leaves the
pairs it cannot do unresolved (never wrong), and that the avoidance layer
gives the same contacts with and without it.
"""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pinocchio as pin
import pytest

from nhpbc.collision.avoidance import Avoidance
from nhpbc.collision.coal_ import CoalBackend
from nhpbc.collision.distance import Shape
from nhpbc.collision.planar_distance import LYING, PRISM, SPHERE, PlanarPieces, piece_distances
from nhpbc.io import scenario_from_dict

ROOT = Path(__file__).resolve().parents[1]
DDR = str(ROOT / "urdf" / "diff_drive" / "diff_drive.urdf")
BACKEND = CoalBackend()


def _rotation(axis: str, angle: float) -> np.ndarray:
    return pin.utils.rpyToMatrix(*(angle if a == axis else 0.0 for a in "xyz"))


def _base(pieces):
    """A stand-in for PlanarBodyGeometry: pieces, their local rotations and translations."""
    return SimpleNamespace(
        pieces=[
            SimpleNamespace(shape=shape, handle=BACKEND.prepare(shape)) for shape, _, _ in pieces
        ],
        local_rotations=np.array([R for _, R, _ in pieces]),
        local_translations=np.array([t for _, _, t in pieces]),
    )


def _random_pieces(rng):
    """One piece of each kind the closed forms handle, random sizes, heights and yaws."""
    yaw = rng.uniform(-np.pi, np.pi, 4)
    z = rng.uniform(-0.05, 0.05, 4)
    xy = rng.uniform(-0.1, 0.1, (4, 2))
    return [
        (Shape.box(rng.uniform(0.02, 0.2, 3)), _rotation("z", yaw[0]), np.r_[xy[0], z[0]]),
        (
            Shape.box(rng.uniform(0.02, 0.2, 3)),
            _rotation("z", yaw[1]) @ _rotation("x", np.pi / 2),  # its y axis vertical
            np.r_[xy[1], z[1]],
        ),
        (
            Shape.cylinder(rng.uniform(0.02, 0.1), rng.uniform(0.02, 0.2)),
            np.eye(3),
            np.r_[xy[2], z[2]],
        ),
        (
            Shape.cylinder(rng.uniform(0.02, 0.1), rng.uniform(0.02, 0.2)),
            _rotation("z", yaw[3]) @ _rotation("x", np.pi / 2),  # lying, axis at z = 0
            np.r_[xy[3], 0.0],
        ),
        (
            Shape.sphere(rng.uniform(0.01, 0.08)),
            np.eye(3),
            np.r_[rng.uniform(-0.1, 0.1, 2), rng.uniform(-0.1, 0.1)],
        ),
    ]


def _pose(geometry, q, k):
    c, s = np.cos(q[2]), np.sin(q[2])
    R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    t = np.array([q[0], q[1], 0.0]) + R @ geometry.local_translations[k]
    return pin.SE3(R @ geometry.local_rotations[k], t)


def test_the_pieces_are_classified():
    pieces = PlanarPieces([_base(_random_pieces(np.random.default_rng(0)))])
    assert pieces.kind[0].tolist() == [PRISM, PRISM, PRISM, LYING, SPHERE]


def test_resolved_distances_match_coal_pair_by_pair():
    rng = np.random.default_rng(13)
    resolved = unresolved = 0
    kinds = set()
    for _ in range(60):
        bases = [_base(_random_pieces(rng)), _base(_random_pieces(rng))]
        pieces = PlanarPieces(bases)
        q = np.array(
            [[0.0, 0.0, rng.uniform(-np.pi, np.pi)], [0.0, 0.0, rng.uniform(-np.pi, np.pi)]]
        )
        q[1, :2] = rng.uniform(0.15, 0.6) * np.array(
            [np.cos(a := rng.uniform(0, 2 * np.pi)), np.sin(a)]
        )
        centers, axes = pieces.place(q)
        k, l = np.meshgrid(np.arange(5), np.arange(5), indexing="ij")
        k, l = k.ravel(), l.ravel()
        zeros, ones = np.zeros(k.size, dtype=np.int64), np.ones(k.size, dtype=np.int64)
        out = piece_distances(pieces, centers, axes, zeros, k, ones, l)
        for j in range(k.size):
            exact = BACKEND.distance(
                bases[0].pieces[k[j]].handle,
                _pose(bases[0], q[0], k[j]),
                bases[1].pieces[l[j]].handle,
                _pose(bases[1], q[1], l[j]),
            )
            if not out.resolved[j]:
                unresolved += 1
                # Never wrong where it declines: the bound stays below the distance.
                assert out.bound[j] <= exact.distance + 1e-9
                continue
            resolved += 1
            kinds.add((pieces.kind[0, k[j]], pieces.kind[1, l[j]]))
            assert exact.distance > 0.0
            assert out.distance[j] == pytest.approx(exact.distance, abs=1e-9)
            offset = out.point_b[j] - out.point_a[j]
            assert np.linalg.norm(offset) == pytest.approx(out.distance[j], abs=1e-9)
            # The witness points lie on the pieces (distance 0 from each piece).
            for side, point, base, index, qq in (
                ("a", out.point_a[j], bases[0], k[j], q[0]),
                ("b", out.point_b[j], bases[1], l[j], q[1]),
            ):
                probe = BACKEND.prepare(Shape.sphere(1e-6))
                gap = BACKEND.distance(
                    probe,
                    pin.SE3(np.eye(3), point),
                    base.pieces[index].handle,
                    _pose(base, qq, index),
                ).distance
                assert gap <= 1e-6 + 1e-9, side
    assert resolved > 500 and unresolved > 0
    # Every combination of kinds was resolved somewhere.
    met = {tuple(sorted(int(x) for x in pair)) for pair in kinds}
    assert {(a, b) for a in (PRISM, LYING, SPHERE) for b in (PRISM, LYING, SPHERE) if a <= b} <= met


def _crowd(seed: int, count: int = 30, side: float = 3.0) -> dict:
    rng = np.random.default_rng(seed)
    return {
        "name": "crowd",
        "duration": 0.1,
        "control_rate": 100,
        "avoidance": {"gain": 0.2, "influence_distance": 0.6},
        "agents": [
            {
                "name": f"r{i}",
                "model": {"type": "urdf_wheeled", "urdf": DDR},
                "initial": {"q": [float(x), float(y), float(rng.uniform(-np.pi, np.pi))]},
                "controller": {
                    "type": "pcd_ida_pbc",
                    "goal": {"s": [0.0, 0.0]},
                    "Q_s": 1.0,
                    "Q_r": 0.2,
                    "reduced_damping": [8.0, 3.0],
                },
            }
            for i, (x, y) in enumerate(rng.uniform(-side / 2, side / 2, (count, 2)))
        ],
    }


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_avoidance_layer_senses_the_same_contacts_with_the_batched_narrow_phase(seed):
    scenario = scenario_from_dict(_crowd(seed))
    avoidance: Avoidance = scenario.avoidance
    rng = np.random.default_rng(seed)
    qs = [np.array(a.initial.q, dtype=float) for a in scenario.spec.agents]
    qdots = [rng.normal(0.0, 0.5, 3) for _ in qs]
    avoidance.batched_narrow_phase = False
    reference = avoidance.sense(qs, qdots)
    avoidance.batched_narrow_phase = True
    batched = avoidance.sense(qs, qdots)
    assert [(c.a, c.b) for c in batched] == [(c.a, c.b) for c in reference]
    assert len(reference) > 10
    for new, old in zip(batched, reference, strict=True):
        assert new.distance == pytest.approx(old.distance, abs=1e-9)
        if old.distance > 0.0:
            np.testing.assert_allclose(new.normal, old.normal, atol=1e-6)
            np.testing.assert_allclose(new.gradient_a[:2], old.gradient_a[:2], atol=1e-6)
            assert new.approach_speed == pytest.approx(
                -(new.gradient_a @ qdots[new.a] + new.gradient_b @ qdots[new.b])
            )


def test_the_batched_gradient_matches_finite_differences():
    """∂ρ/∂q from the witness points against central differences of the batched ρ."""
    scenario = scenario_from_dict(_crowd(7, count=12, side=2.0))
    avoidance: Avoidance = scenario.avoidance
    qs = [np.array(a.initial.q, dtype=float) for a in scenario.spec.agents]
    checked = 0
    for c in avoidance.sense(qs):
        if c.distance <= 0.0:
            continue
        for agent, gradient in ((c.a, c.gradient_a), (c.b, c.gradient_b)):
            numeric = np.zeros(3)
            for i in range(3):
                values = []
                for sign in (1.0, -1.0):
                    moved = [q.copy() for q in qs]
                    moved[agent][i] += sign * 1e-7
                    pair = [x for x in avoidance.sense(moved) if (x.a, x.b) == (c.a, c.b)]
                    values.append(pair[0].distance)
                numeric[i] = (values[0] - values[1]) / 2e-7
            np.testing.assert_allclose(gradient, numeric, atol=1e-5)
            checked += 1
    assert checked >= 4
