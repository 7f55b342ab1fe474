"""Distance-layer speed benchmark (issue: collision distance layer).

Prints, and writes to benchmarks/results/distance.json:

- µs per narrow-phase query for the coal and python-fcl backends, on
  separated and overlapping box-cylinder, cylinder-cylinder and UR5 mesh
  hull pairs (seeded random poses, prepared handles, pin.SE3 poses);
- ms per broad-phase step for N = 10 ... 10000 agents of radius 0.25 m at
  1.5 m mean spacing in a square, rho0 = 0.5 m (kd-tree, FCL dynamic AABB
  tree, brute force up to N = 1000), and the growth exponent of the time
  in N (log-log slope from 1000 to 10000; N log N gives ~1.1).

Run: ``python benchmarks/bench_distance.py``.
"""

from __future__ import annotations

import json
import platform
import time
from pathlib import Path

import numpy as np
import pinocchio as pin
from scipy.spatial.transform import Rotation

from nhpbc.collision import Shape, candidate_pairs, make_backend
from nhpbc.collision.distance import DEFAULT_BACKEND
from nhpbc.robots import load_robot

ROOT = Path(__file__).resolve().parents[1]


def _best_per_call(function, arguments, repeat=5) -> float:
    """Best-of-``repeat`` mean time per call over ``arguments`` [µs]."""
    best = np.inf
    for _ in range(repeat):
        start = time.perf_counter()
        for argument in arguments:
            function(*argument)
        best = min(best, (time.perf_counter() - start) / len(arguments))
    return best * 1e6


def _poses(shape_a, shape_b, rng, overlapping, count=200):
    """Pose pairs with the wanted sign of the distance (checked with coal)."""
    coal = make_backend("coal")
    h_a, h_b = coal.prepare(shape_a), coal.prepare(shape_b)
    poses = []
    while len(poses) < count:
        pose_a = pin.SE3(Rotation.random(random_state=rng).as_matrix(), np.zeros(3))
        u = rng.normal(size=3)
        u /= np.linalg.norm(u)
        reach = rng.uniform(0.2, 0.6 if overlapping else 1.2) * (
            shape_a.bounding_radius + shape_b.bounding_radius
        )
        pose_b = pin.SE3(Rotation.random(random_state=rng).as_matrix(), reach * u)
        if (coal.distance(h_a, pose_a, h_b, pose_b).distance < 0.0) == overlapping:
            poses.append((pose_a, pose_b))
    return poses


def narrow_phase() -> dict:
    ur5 = load_robot("ur5")
    hulls = [Shape.from_geometry_object(g) for g in ur5.collision_model.geometryObjects]
    pairs = {
        "box_cylinder": (Shape.box([0.2, 0.15, 0.3]), Shape.cylinder(0.15, 0.6)),
        "cylinder_cylinder": (Shape.cylinder(0.2, 0.5), Shape.cylinder(0.15, 0.6)),
        "mesh_mesh": (hulls[2], hulls[3]),  # UR5 upper arm and forearm hulls
    }
    results: dict = {"mesh_mesh_hull_vertices": [len(hulls[2].vertices), len(hulls[3].vertices)]}
    rng = np.random.default_rng(0)
    for label, (a, b) in pairs.items():
        for overlapping in (False, True):
            poses = _poses(a, b, rng, overlapping)
            case = f"{label}_{'overlapping' if overlapping else 'separated'}"
            for name in ("coal", "fcl"):
                backend = make_backend(name)
                h_a, h_b = backend.prepare(a), backend.prepare(b)
                arguments = [(h_a, pose_a, h_b, pose_b) for pose_a, pose_b in poses]
                results[f"{case}_{name}_us"] = _best_per_call(backend.distance, arguments)
            results[f"{case}_speedup_coal"] = results[f"{case}_fcl_us"] / results[f"{case}_coal_us"]
    return results


def broad_phase() -> dict:
    results: dict = {}
    rng = np.random.default_rng(1)
    sizes = (10, 100, 1000, 10000)
    for n in sizes:
        side = 1.5 * np.sqrt(n)  # mean spacing 1.5 m
        centers = np.column_stack([rng.uniform(0.0, side, (n, 2)), np.zeros(n)])
        radii = np.full(n, 0.25)
        for method in ("kdtree", "fcl", "brute"):
            if method == "brute" and n > 1000:
                continue
            repeat = 20 if n <= 1000 else 3
            best = np.inf
            for _ in range(repeat):
                start = time.perf_counter()
                pairs = candidate_pairs(centers, radii, 0.5, method=method)
                best = min(best, time.perf_counter() - start)
            results[f"N{n}_{method}_ms"] = best * 1e3
        results[f"N{n}_pairs"] = len(pairs)
    for method in ("kdtree", "fcl"):
        slope = np.log(results[f"N10000_{method}_ms"] / results[f"N1000_{method}_ms"]) / np.log(10)
        results[f"{method}_growth_exponent_1000_10000"] = float(slope)
    return results


def main() -> dict:
    results = {
        "machine": platform.processor() or platform.machine(),
        "python": platform.python_version(),
        "default_backend": DEFAULT_BACKEND,
    }
    results.update(narrow_phase())
    results.update(broad_phase())
    return results


if __name__ == "__main__":
    numbers = main()
    out = ROOT / "benchmarks" / "results" / "distance.json"
    out.write_text(json.dumps(numbers, indent=2) + "\n")
    for key, value in numbers.items():
        print(f"{key:48s} {value:.4g}" if isinstance(value, float) else f"{key:48s} {value}")
