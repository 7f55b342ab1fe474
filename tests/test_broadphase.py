"""Broad phase: the kd-tree and FCL candidates equal the O(N²) brute force, edge cases."""

from __future__ import annotations

import numpy as np
import pytest

from nhpbc.collision.broadphase import DEFAULT_METHOD, METHODS, candidate_pairs, piece_pairs
from nhpbc.exceptions import ConfigurationError, NotFound, ShapeError


def brute_force(centers, radii, influence):
    """Straight from the definition, with Python loops."""
    rho = np.broadcast_to(influence, (len(centers),))
    pairs = []
    for i in range(len(centers)):
        for j in range(i + 1, len(centers)):
            gap = np.linalg.norm(centers[i] - centers[j]) - radii[i] - radii[j]
            if gap <= max(rho[i], rho[j]):
                pairs.append((i, j))
    return np.array(pairs, dtype=np.int64).reshape(-1, 2)


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("seed", range(5))
def test_equals_brute_force(method, seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(20, 120))
    dim = 2 + seed % 2
    centers = rng.uniform(0.0, 1.5 * np.sqrt(n), (n, dim))
    radii = rng.uniform(0.05, 0.6, n)  # varying sizes: r_max matters for the search radius
    influence = rng.uniform(0.0, 1.0, n) if seed % 2 else float(rng.uniform(0.2, 1.0))
    expected = brute_force(centers, radii, influence)
    got = candidate_pairs(centers, radii, influence, method=method)
    assert got.dtype == np.int64 and got.shape[1] == 2
    np.testing.assert_array_equal(got, expected)
    assert len(expected) > 0


def test_uses_the_larger_influence_of_the_pair():
    centers = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]])
    radii = np.array([0.25, 0.25])  # gap 0.5
    for method in METHODS:
        assert len(candidate_pairs(centers, radii, [0.1, 0.5], method=method)) == 1
        assert len(candidate_pairs(centers, radii, [0.5, 0.1], method=method)) == 1
        assert len(candidate_pairs(centers, radii, [0.1, 0.5 - 1e-9], method=method)) == 0


@pytest.mark.parametrize("method", METHODS)
def test_edge_cases(method):
    assert candidate_pairs(np.empty((0, 3)), np.empty(0), 0.5, method=method).shape == (0, 2)
    assert candidate_pairs(np.zeros((1, 3)), [0.2], 0.5, method=method).shape == (0, 2)
    coincident = candidate_pairs(np.zeros((4, 3)), np.full(4, 0.1), 0.0, method=method)
    np.testing.assert_array_equal(coincident, [[0, 1], [0, 2], [0, 3], [1, 2], [1, 3], [2, 3]])
    far = candidate_pairs(np.array([[0.0, 0, 0], [10.0, 0, 0]]), [0.1, 0.1], 0.5, method=method)
    assert far.shape == (0, 2)


def test_sorted_and_deterministic():
    rng = np.random.default_rng(7)
    centers = rng.uniform(0, 10, (300, 3))
    first = candidate_pairs(centers, np.full(300, 0.3), 0.8)
    order = np.lexsort((first[:, 1], first[:, 0]))
    np.testing.assert_array_equal(first, first[order])
    assert np.all(first[:, 0] < first[:, 1])
    np.testing.assert_array_equal(first, candidate_pairs(centers.copy(), np.full(300, 0.3), 0.8))


def test_bad_input():
    with pytest.raises(ShapeError):
        candidate_pairs(np.zeros((3, 3)), np.zeros(2), 0.5)
    with pytest.raises(ShapeError):
        candidate_pairs(np.zeros((3, 3)), np.zeros(3), np.zeros(2))
    with pytest.raises(ConfigurationError):
        candidate_pairs(np.zeros((3, 3)), -np.ones(3), 0.5)
    with pytest.raises(NotFound):
        candidate_pairs(np.zeros((3, 3)), np.zeros(3), 0.5, method="octree")
    assert DEFAULT_METHOD in METHODS


def test_piece_pairs_against_loops():
    rng = np.random.default_rng(8)
    for _ in range(20):
        c_a, c_b = rng.uniform(0, 2, (5, 3)), rng.uniform(0, 2, (7, 3)) + 0.5
        r_a, r_b = rng.uniform(0.05, 0.3, 5), rng.uniform(0.05, 0.3, 7)
        expected = [
            (i, j)
            for i in range(5)
            for j in range(7)
            if np.linalg.norm(c_a[i] - c_b[j]) - r_a[i] - r_b[j] <= 0.4
        ]
        got = piece_pairs(c_a, r_a, c_b, r_b, 0.4)
        np.testing.assert_array_equal(got, np.array(expected, dtype=np.int64).reshape(-1, 2))
    assert piece_pairs(np.zeros((0, 3)), [], np.zeros((2, 3)), [0.1, 0.1], 0.5).shape == (0, 2)
