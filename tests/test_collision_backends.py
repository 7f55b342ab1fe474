"""Signed distances of the coal and python-fcl backends, against each other and exact references.

Accuracy rules (see the coal_ and fcl_ module docstrings for the reasons):

- polytope pairs (box, random convex hulls), separated or overlapping: both
  backends equal the exact distance (Qhull on the Minkowski difference) to
  1e-9, and their witness points agree to 1e-9;
- UR5 mesh hulls (hundreds of nearly coplanar facets): coal 1e-9, python-fcl
  1e-5: libccd's fixed tolerance stops it before the exact feature (5.8e-7
  seen), as on curved shapes;
- curved pairs (cylinder), separated: coal lies inside a 1e-8 wide bracket
  from inscribed / circumscribed 20000-gon prisms; python-fcl only within
  1e-4, since libccd's distance tolerance (1e-6, relative) is not settable
  from Python;
- curved pairs, overlapping: both run EPA at a 1e-6 tolerance: 1e-5.

Witness points are compared only where they are unique: poses use random
rotations (scipy's uniform SO(3) sampling), so parallel faces or edges, the
only source of non-unique witnesses for polytopes, have probability zero.
"""

from __future__ import annotations

import itertools

import numpy as np
import pinocchio as pin
import pytest
from scipy.spatial import ConvexHull
from scipy.spatial.transform import Rotation

from nhpbc.collision import DEFAULT_BACKEND, DistanceResult, Shape, make_backend
from nhpbc.collision.distance import BACKENDS
from nhpbc.exceptions import ConfigurationError, NotFound

BACKEND_NAMES = ("coal", "fcl")


@pytest.fixture(scope="module")
def backends():
    return {name: make_backend(name) for name in BACKEND_NAMES}


# --- references ---------------------------------------------------------------------------


def _segment_distances(p, q):
    """Distance from the origin to each segment p_k q_k, shape (n,)."""
    d = q - p
    t = np.clip(-np.einsum("ij,ij->i", p, d) / np.einsum("ij,ij->i", d, d), 0.0, 1.0)
    return np.linalg.norm(p + t[:, None] * d, axis=1)


def exact_polytope_distance(points_a, points_b):
    """Signed distance between conv(A) and conv(B), exact up to roundoff.

    The distance is that from the origin to the Minkowski difference B - A.
    Inside: minus the distance to the nearest facet plane. Outside: the
    nearest of the hull's vertices, edges and facet interiors.
    """
    difference = (points_b[None, :, :] - points_a[:, None, :]).reshape(-1, 3)
    hull = ConvexHull(difference)
    normals, offsets = hull.equations[:, :3], hull.equations[:, 3]
    if np.all(offsets < 0.0):
        return float(np.max(offsets))
    a, b, c = (difference[hull.simplices[:, k]] for k in range(3))
    candidates = [np.linalg.norm(difference[hull.vertices], axis=1)]
    candidates += [_segment_distances(u, v) for u, v in ((a, b), (b, c), (c, a))]
    foot = -offsets[:, None] * normals  # the origin projected on each facet plane
    sides = np.array(
        [
            np.einsum("ij,ij->i", np.cross(v - u, foot - u), normals)
            for u, v in ((a, b), (b, c), (c, a))
        ]
    )
    inside = np.all(sides >= -1e-14, axis=0) | np.all(sides <= 1e-14, axis=0)
    candidates.append(np.abs(offsets[inside]))
    return float(min(x.min() for x in candidates if x.size))


def corners(shape):
    """Local vertices of a box or convex shape."""
    if shape.kind == "box":
        return np.array(list(itertools.product((-1.0, 1.0), repeat=3))) * shape.half_extents
    return np.asarray(shape.vertices)


def world(points, pose):
    return points @ pose.rotation.T + pose.translation


def point_cylinder_signed_distance(p, radius, half_length):
    """Signed distance from a point (cylinder frame) to a solid cylinder along z."""
    lateral = np.hypot(p[0], p[1]) - radius
    cap = abs(p[2]) - half_length
    if lateral <= 0.0 and cap <= 0.0:
        return max(lateral, cap)
    return float(np.hypot(max(lateral, 0.0), max(cap, 0.0)))


def coal_prism(radius, half_length, sides, circumscribed):
    """A coal polytope inscribed in (or circumscribing) a cylinder."""
    import coal

    rim = radius / np.cos(np.pi / sides) if circumscribed else radius
    theta = 2.0 * np.pi * np.arange(sides) / sides
    ring = np.column_stack([rim * np.cos(theta), rim * np.sin(theta)])
    vertices = np.vstack(
        [np.column_stack([ring, np.full(sides, -half_length)]),
         np.column_stack([ring, np.full(sides, half_length)])]
    )  # fmt: skip
    i = np.arange(sides)
    j = (i + 1) % sides
    # Side triangles only: they hold every polytope edge, all the hill
    # climbing of coal's support function needs (a cap fan would give its
    # centre more neighbours than coal allows).
    faces = np.vstack(
        [np.column_stack([i, j, sides + j]), np.column_stack([i, sides + j, sides + i])]
    )
    points = coal.StdVec_Vec3s()
    points.extend(vertices)
    triangles = coal.StdVec_Triangle()
    triangles.extend(coal.Triangle(*map(int, f)) for f in faces)
    return coal.Convex(points, triangles)


# --- random cases -------------------------------------------------------------------------


def random_shape(kind, rng):
    if kind == "box":
        return Shape.box(rng.uniform(0.1, 0.5, 3))
    if kind == "sphere":
        return Shape.sphere(rng.uniform(0.1, 0.4))
    if kind == "cylinder":
        return Shape.cylinder(rng.uniform(0.1, 0.4), rng.uniform(0.2, 1.0))
    return Shape.convex(rng.normal(size=(20, 3)) * rng.uniform(0.1, 0.4))


def random_poses(shape_a, shape_b, rng, gap):
    """Generic random orientations; b's origin at about ``gap`` beyond contact."""
    pose_a = pin.SE3(Rotation.random(random_state=rng).as_matrix(), rng.normal(size=3))
    direction = rng.normal(size=3)
    direction /= np.linalg.norm(direction)
    reach = 0.5 * (shape_a.bounding_radius + shape_b.bounding_radius) + gap
    pose_b = pin.SE3(
        Rotation.random(random_state=rng).as_matrix(), pose_a.translation + reach * direction
    )
    return pose_a, pose_b


def check_conventions(result: DistanceResult):
    """Unit normal; point_b - point_a = distance * normal."""
    assert isinstance(result, DistanceResult)
    assert result.point_a.shape == result.point_b.shape == result.normal.shape == (3,)
    assert abs(np.linalg.norm(result.normal) - 1.0) < 1e-12
    np.testing.assert_allclose(
        result.point_b - result.point_a, result.distance * result.normal, atol=1e-9
    )


POLYTOPE_PAIRS = [("box", "box"), ("box", "convex"), ("convex", "box"), ("convex", "convex")]


@pytest.mark.parametrize(("kind_a", "kind_b"), POLYTOPE_PAIRS)
def test_polytopes_exact_and_backends_agree(backends, kind_a, kind_b):
    rng = np.random.default_rng(POLYTOPE_PAIRS.index((kind_a, kind_b)))
    signs = []
    for _ in range(40):
        a, b = random_shape(kind_a, rng), random_shape(kind_b, rng)
        pose_a, pose_b = random_poses(a, b, rng, rng.uniform(-0.3, 0.5))
        exact = exact_polytope_distance(world(corners(a), pose_a), world(corners(b), pose_b))
        results = {}
        for name, backend in backends.items():
            result = backend.distance(backend.prepare(a), pose_a, backend.prepare(b), pose_b)
            check_conventions(result)
            assert abs(result.distance - exact) < 1e-9, (name, result.distance, exact)
            results[name] = result
        signs.append(exact < 0.0)
        coal_r, fcl_r = results["coal"], results["fcl"]
        np.testing.assert_allclose(coal_r.point_a, fcl_r.point_a, atol=1e-9)
        np.testing.assert_allclose(coal_r.point_b, fcl_r.point_b, atol=1e-9)
        np.testing.assert_allclose(coal_r.normal, fcl_r.normal, atol=1e-9)
    # The sampler produced the intended cases (a test on only one sign would be weak).
    assert 5 <= sum(signs) <= 35


def test_witness_points_lie_on_the_shapes(backends):
    """Witness points are world-frame points on each box's boundary (|x_k| = h_k for some k)."""
    rng = np.random.default_rng(3)
    for _ in range(20):
        a, b = random_shape("box", rng), random_shape("box", rng)
        pose_a, pose_b = random_poses(a, b, rng, 0.2)
        for backend in backends.values():
            result = backend.distance(backend.prepare(a), pose_a, backend.prepare(b), pose_b)
            for point, shape, pose in ((result.point_a, a, pose_a), (result.point_b, b, pose_b)):
                local = pose.actInv(point)
                assert np.all(np.abs(local) <= shape.half_extents + 1e-9)
                assert np.min(shape.half_extents - np.abs(local)) < 1e-9  # on the boundary


#: Closed-form tolerance: coal uses closed forms; python-fcl runs libccd's GJK/EPA
#: on spheres too, at its fixed 1e-6 relative tolerance (7.9e-6 seen on
#: separated sphere pairs over 300 samples).
CLOSED_FORM_TOLERANCE = {"coal": 1e-12, "fcl": 5e-5}


#: Witness points on curved shapes: an error e in the distance allows ~sqrt(e)
#: along the surface, so libccd's 1e-6 gives ~1e-3 (6e-3 seen over 300
#: separated sphere pairs).
WITNESS_TOLERANCE = {"coal": 1e-9, "fcl": 2e-2}


@pytest.mark.parametrize("name", BACKEND_NAMES)
def test_sphere_sphere_closed_form(backends, name):
    backend = backends[name]
    rng = np.random.default_rng(4)
    for _ in range(30):
        r_a, r_b = rng.uniform(0.1, 0.5, 2)
        pose_a = pin.SE3(Rotation.random(random_state=rng).as_matrix(), rng.normal(size=3))
        pose_b = pin.SE3(Rotation.random(random_state=rng).as_matrix(), rng.normal(size=3) * 0.5)
        separation = np.linalg.norm(pose_b.translation - pose_a.translation)
        result = backend.distance(
            backend.prepare(Shape.sphere(r_a)), pose_a, backend.prepare(Shape.sphere(r_b)), pose_b
        )
        check_conventions(result)
        assert abs(result.distance - (separation - r_a - r_b)) < CLOSED_FORM_TOLERANCE[name]
        unit = (pose_b.translation - pose_a.translation) / separation
        np.testing.assert_allclose(result.normal, unit, atol=WITNESS_TOLERANCE[name])
        np.testing.assert_allclose(
            result.point_a, pose_a.translation + r_a * unit, atol=WITNESS_TOLERANCE[name]
        )


@pytest.mark.parametrize("name", BACKEND_NAMES)
def test_sphere_box_closed_form(backends, name):
    backend = backends[name]
    rng = np.random.default_rng(5)
    signs = set()
    for _ in range(60):
        sphere, box = random_shape("sphere", rng), random_shape("box", rng)
        pose_s, pose_b = random_poses(sphere, box, rng, rng.uniform(-0.3, 0.3))
        centre = pose_b.actInv(pose_s.translation)
        h = box.half_extents
        outside = np.linalg.norm(centre - np.clip(centre, -h, h))
        exact = (
            outside - sphere.radius
            if outside > 0
            else -(np.min(h - np.abs(centre)) + sphere.radius)
        )
        result = backend.distance(backend.prepare(sphere), pose_s, backend.prepare(box), pose_b)
        check_conventions(result)
        assert abs(result.distance - exact) < CLOSED_FORM_TOLERANCE[name]
        signs.add(bool(exact < 0))
    assert signs == {True, False}


@pytest.mark.parametrize("name", BACKEND_NAMES)
@pytest.mark.parametrize("swap", [False, True], ids=["sphere-cylinder", "cylinder-sphere"])
def test_sphere_cylinder_closed_form(backends, name, swap):
    """Includes sphere centres inside the cylinder near a cap, where coal 3.0.3 alone is wrong."""
    backend = backends[name]
    rng = np.random.default_rng(6)
    inside = 0
    for _ in range(80):
        sphere, cylinder = random_shape("sphere", rng), random_shape("cylinder", rng)
        pose_s, pose_c = random_poses(sphere, cylinder, rng, rng.uniform(-0.3, 0.3))
        centre = pose_c.actInv(pose_s.translation)
        exact = (
            point_cylinder_signed_distance(centre, cylinder.radius, cylinder.length / 2)
            - sphere.radius
        )
        inside += point_cylinder_signed_distance(centre, cylinder.radius, cylinder.length / 2) < 0
        handle_s, handle_c = backend.prepare(sphere), backend.prepare(cylinder)
        if swap:
            result = backend.distance(handle_c, pose_c, handle_s, pose_s)
        else:
            result = backend.distance(handle_s, pose_s, handle_c, pose_c)
        check_conventions(result)
        assert abs(result.distance - exact) < CLOSED_FORM_TOLERANCE[name], (result.distance, exact)
    assert inside >= 10


@pytest.mark.parametrize("name", BACKEND_NAMES)
def test_axis_aligned_boxes_closed_form(backends, name):
    backend = backends[name]
    rng = np.random.default_rng(7)
    for _ in range(30):
        h_a, h_b = rng.uniform(0.1, 0.5, 3), rng.uniform(0.1, 0.5, 3)
        offset = rng.uniform(-1.2, 1.2, 3)
        gaps = np.abs(offset) - h_a - h_b  # per axis
        exact = np.linalg.norm(np.maximum(gaps, 0.0)) if np.any(gaps > 0) else np.max(gaps)
        result = backend.distance(
            backend.prepare(Shape.box(h_a)), pin.SE3.Identity(),
            backend.prepare(Shape.box(h_b)), pin.SE3(np.eye(3), offset),
        )  # fmt: skip
        assert abs(result.distance - exact) < 1e-12


@pytest.mark.parametrize(("kind_a", "kind_b"), [("box", "cylinder"), ("cylinder", "cylinder")])
def test_separated_curved_pairs_within_polygon_bracket(backends, kind_a, kind_b):
    """coal to the 1e-8 bracket; python-fcl's libccd only to 1e-4 (its fixed tolerance)."""
    import coal

    rng = np.random.default_rng(8)
    request, result = coal.DistanceRequest(), coal.DistanceResult()
    request.gjk_tolerance = 1e-15  # polytope pairs: GJK ends exactly, tolerance irrelevant
    request.gjk_max_iterations = 1000
    fcl_errors = []
    done = 0
    while done < 8:
        a, b = random_shape(kind_a, rng), random_shape(kind_b, rng)
        pose_a, pose_b = random_poses(a, b, rng, rng.uniform(0.05, 0.3))
        bounds = []
        for circumscribed in (False, True):
            poly = [
                backends["coal"].prepare(s) if s.kind == "box"
                else coal_prism(s.radius, s.length / 2, 20000, circumscribed)
                for s in (a, b)
            ]  # fmt: skip
            result.clear()
            bounds.append(coal.distance(poly[0], pose_a, poly[1], pose_b, request, result))
        upper, lower = bounds
        if lower <= 0.0:
            continue
        assert upper - lower < 1e-8
        coal_d = backends["coal"].shape_distance(a, pose_a, b, pose_b).distance
        assert lower - 1e-12 <= coal_d <= upper + 1e-12
        fcl_d = backends["fcl"].shape_distance(a, pose_a, b, pose_b).distance
        fcl_errors.append(max(lower - fcl_d, fcl_d - upper, 0.0))
        done += 1
    assert max(fcl_errors) < 1e-4


@pytest.mark.parametrize(("kind_a", "kind_b"), [("box", "cylinder"), ("cylinder", "cylinder")])
def test_overlapping_curved_pairs_backends_agree(backends, kind_a, kind_b):
    rng = np.random.default_rng(9)
    for _ in range(40):
        a, b = random_shape(kind_a, rng), random_shape(kind_b, rng)
        pose_a, pose_b = random_poses(a, b, rng, rng.uniform(-0.3, -0.1))
        coal_r = backends["coal"].shape_distance(a, pose_a, b, pose_b)
        fcl_r = backends["fcl"].shape_distance(a, pose_a, b, pose_b)
        check_conventions(coal_r)
        check_conventions(fcl_r)
        assert coal_r.distance < 0.0 and fcl_r.distance < 0.0
        assert abs(coal_r.distance - fcl_r.distance) < 1e-5


def test_same_handle_as_both_shapes(backends):
    shape = Shape.convex(np.random.default_rng(10).normal(size=(15, 3)))
    pose_a, pose_b = pin.SE3.Identity(), pin.SE3(np.eye(3), np.array([4.0, 0.3, 0.1]))
    values = []
    for backend in backends.values():
        handle = backend.prepare(shape)
        values.append(backend.distance(handle, pose_a, handle, pose_b).distance)
    assert values[0] > 0.5
    assert abs(values[0] - values[1]) < 1e-12


def test_fcl_solver_type_is_ignored_by_python_fcl():
    """Documents the python-fcl limitation the fcl_ module states: GST_INDEP changes nothing."""
    import fcl

    box = fcl.CollisionObject(fcl.Box(0.4, 0.6, 0.8), fcl.Transform())
    cylinder = fcl.CollisionObject(
        fcl.Cylinder(0.2, 0.7),
        fcl.Transform(Rotation.from_rotvec([0.3, 0.5, 0.1]).as_matrix(), [0.9, 0.2, 0.1]),
    )
    values = []
    for solver in (fcl.GJKSolverType.GST_LIBCCD, fcl.GJKSolverType.GST_INDEP):
        request = fcl.DistanceRequest(
            enable_nearest_points=True, enable_signed_distance=True, gjk_solver_type=solver
        )
        values.append(fcl.distance(box, cylinder, request, fcl.DistanceResult()))
    assert values[0] == values[1]


@pytest.fixture(scope="module")
def ur5():
    from nhpbc.robots import load_robot

    try:
        return load_robot("ur5")
    except ConfigurationError as error:  # example-robot-data missing
        pytest.skip(str(error))


def test_ur5_meshes_become_hulls_that_both_backends_agree_on(backends, ur5):
    geometry_model = ur5.collision_model
    shapes = [Shape.from_geometry_object(g) for g in geometry_model.geometryObjects]
    assert {s.kind for s in shapes} == {"convex", "box"}
    mesh_objects = [g for g in geometry_model.geometryObjects if g.meshPath.endswith(".stl")]
    assert len(mesh_objects) == 7
    for geometry, shape in zip(geometry_model.geometryObjects, shapes, strict=True):
        if shape.kind != "convex":
            continue
        vertices = np.array(geometry.geometry.vertices())
        assert len(shape.vertices) <= len(vertices)
        # The hull holds every mesh vertex, and its vertices are mesh vertices.
        hull = ConvexHull(shape.vertices)
        assert np.all(vertices @ hull.equations[:, :3].T + hull.equations[:, 3] <= 1e-9)
        assert np.max(np.linalg.norm(vertices, axis=1)) == pytest.approx(shape.bounding_radius)
    data = ur5.model.createData()
    geometry_data = pin.GeometryData(geometry_model)
    rng = np.random.default_rng(11)
    errors = {name: [] for name in backends}
    upper_arm, wrist_2 = 2, 5
    for _ in range(6):
        q = rng.uniform(-np.pi, np.pi, ur5.model.nq)
        pin.framesForwardKinematics(ur5.model, data, q)
        pin.updateGeometryPlacements(ur5.model, data, geometry_model, geometry_data)
        pose_a, pose_b = geometry_data.oMg[upper_arm], geometry_data.oMg[wrist_2]
        a, b = shapes[upper_arm], shapes[wrist_2]
        exact = exact_polytope_distance(world(a.vertices, pose_a), world(b.vertices, pose_b))
        for name, backend in backends.items():
            result = backend.distance(backend.prepare(a), pose_a, backend.prepare(b), pose_b)
            check_conventions(result)
            errors[name].append(abs(result.distance - exact))
    assert max(errors["coal"]) < 1e-9
    # libccd stops within its 1e-6 relative tolerance: on hulls of curved
    # meshes (many nearly coplanar facets) that is before the exact feature.
    assert max(errors["fcl"]) < 1e-5


def test_bounding_radius_encloses_and_is_tight():
    rng = np.random.default_rng(12)
    for kind in ("box", "sphere", "cylinder", "convex"):
        shape = random_shape(kind, rng)
        backend = make_backend("coal")
        handle = backend.prepare(shape)
        # The support point in direction u is at most R away; along the farthest direction, R.
        far = pin.SE3(np.eye(3), np.array([100.0, 0.0, 0.0]))
        probe = backend.prepare(Shape.sphere(1e-3))
        for _ in range(50):
            u = rng.normal(size=3)
            u /= np.linalg.norm(u)
            far.translation = 100.0 * u
            d = backend.distance(handle, pin.SE3.Identity(), probe, far).distance
            assert 100.0 - 1e-3 - d <= shape.bounding_radius + 1e-9
    assert Shape.box([1.0, 2.0, 2.0]).bounding_radius == pytest.approx(3.0)
    assert Shape.cylinder(3.0, 8.0).bounding_radius == pytest.approx(5.0)
    assert Shape.capsule(1.0, 2.0).bounding_radius == pytest.approx(2.0)


def test_make_backend_names():
    assert DEFAULT_BACKEND in BACKENDS
    assert {make_backend(name).name for name in BACKENDS} == set(BACKENDS)
    with pytest.raises(NotFound, match="available: coal, fcl"):
        make_backend("bullet")


@pytest.mark.parametrize(
    "build",
    [
        lambda: Shape.sphere(-1.0),
        lambda: Shape.cylinder(0.1, 0.0),
        lambda: Shape.box([0.1, 0.2]),
        lambda: Shape.convex(np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0.0]])),
    ],
    ids=["negative radius", "zero length", "box shape", "coplanar hull"],
)
def test_bad_shapes_raise(build):
    with pytest.raises(ConfigurationError):
        build()


@pytest.mark.parametrize("kind", ["capsule", "cone"])
def test_capsule_and_cone_backends_agree(backends, kind):
    rng = np.random.default_rng(13)
    factory = Shape.capsule if kind == "capsule" else Shape.cone
    for _ in range(10):
        a = factory(rng.uniform(0.1, 0.3), rng.uniform(0.2, 0.6))
        b = random_shape("box", rng)
        pose_a, pose_b = random_poses(a, b, rng, rng.uniform(0.1, 0.3))
        values = [bk.shape_distance(a, pose_a, b, pose_b).distance for bk in backends.values()]
        assert abs(values[0] - values[1]) < 1e-4


def test_coal_results_are_not_overwritten_by_the_next_query():
    """The backend reuses one coal result object; what it returns must be the caller's."""
    import pinocchio as pin

    from nhpbc.collision.distance import Shape, make_backend

    backend = make_backend("coal")
    a = backend.prepare(Shape.cylinder(0.05, 0.3))
    b = backend.prepare(Shape.box([0.2, 0.1, 0.05]))
    first = backend.distance(
        a, pin.SE3.Identity(), b, pin.SE3(np.eye(3), np.array([0.6, 0.1, 0.0]))
    )
    kept = [np.copy(x) for x in first[1:]]
    backend.distance(a, pin.SE3.Identity(), b, pin.SE3(np.eye(3), np.array([0.0, -0.5, 0.3])))
    for before, after in zip(kept, first[1:], strict=True):
        assert np.array_equal(before, after)
