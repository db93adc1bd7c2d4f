"""Fields and lifted forces: closed forms, brute-force integration, potentials,
symmetries, and the paper's claims (§3, §5)."""

import math

import numpy as np
import pytest
from shapely import affinity
from shapely.geometry import box
from shapes import random_polygon, regular_polygon

from pff_ros.core.fields.field_json import field_from_json
from pff_ros.core.fields.fields import (
    CoarseRadial,
    Constant,
    Elliptic,
    LinearRadial,
    Morph,
    Nodal,
    NoPotentialError,
    Radial,
    Skewed,
    Squeeze,
)
from pff_ros.core.geometry.part import Part
from pff_ros.core.physics.dynamics import simulate


def sample_integrals(field, part, pose, n=1500, s=None):
    """Independent reference: midpoint rule on a fine raster of the part's bounding box."""
    geom = part.world_geometry(pose)
    x0, y0, x1, y1 = geom.bounds
    xs = x0 + (np.arange(n) + 0.5) * (x1 - x0) / n
    ys = y0 + (np.arange(n) + 0.5) * (y1 - y0) / n
    gx, gy = np.meshgrid(xs, ys)
    pts = np.column_stack([gx.ravel(), gy.ravel()])
    import shapely

    inside = shapely.contains_xy(geom, pts[:, 0], pts[:, 1])
    pts = pts[inside]
    da = (x1 - x0) * (y1 - y0) / n**2
    f = field(pts, s)
    pc = part.centroid_world([pose])[0]
    r = pts - pc
    return f.sum(0) * da, (r[:, 0] * f[:, 1] - r[:, 1] * f[:, 0]).sum() * da


def bisecting_pose(part, theta, line_angle=0.0):
    """Pose at angle theta whose squeeze force vanishes (translation equilibrium,
    found by bisection on the offset with shapely - independent of the core)."""
    normal = np.array([-math.sin(line_angle), math.cos(line_angle)])
    lo, hi = -2 * part.mass.radius, 2 * part.mass.radius
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        pose = part.pose_from_centroid([mid * normal], [theta])[0]
        g = part.world_geometry(pose)
        big = 10 * part.mass.radius
        upper = affinity.rotate(
            box(-big, 0, big, big), line_angle, origin=(0, 0), use_radians=True
        )
        if g.intersection(upper).area > 0.5 * part.mass.area:
            hi = mid
        else:
            lo = mid
    return part.pose_from_centroid([0.5 * (lo + hi) * normal], [theta])[0]


def test_squeeze_lift_matches_shapely_half_plane_clipping(rng):
    part = Part([random_polygon(rng, 30)])
    field = Squeeze(0.7, through=(0.2e-3, -0.1e-3), magnitude=2.0)
    poses = np.column_stack([rng.uniform(-0.5e-3, 0.5e-3, (5, 2)), rng.uniform(0, 6.3, 5)])
    w = field.lift(part, poses)
    for k, pose in enumerate(poses):
        g = part.world_geometry(pose)
        big = 1.0
        left = affinity.rotate(box(-big, 0, big, big), 0.7, origin=(0, 0), use_radians=True)
        left = affinity.translate(left, 0.2e-3, -0.1e-3)
        pos, neg = g.intersection(left), g.difference(left)
        n = field.normal
        force = -2.0 * n * (pos.area - neg.area)
        pc = np.array(g.centroid.coords[0])
        rp = np.array(pos.centroid.coords[0]) - pc
        rn = np.array(neg.centroid.coords[0]) - pc
        moment = -2.0 * (
            pos.area * (rp[0] * n[1] - rp[1] * n[0]) - neg.area * (rn[0] * n[1] - rn[1] * n[0])
        )
        np.testing.assert_allclose(w.force[k], force, rtol=1e-9, atol=1e-18)
        assert w.moment[k] == pytest.approx(moment, rel=1e-8, abs=1e-20)


@pytest.mark.parametrize(
    "field",
    [
        Radial((0.3e-3, 0.1e-3)),
        Nodal([[-3e-3, 0.4e-3], [0, -0.2e-3], [3e-3, 0.6e-3]]),
        Skewed(1.0, (0, 0), -2 / 3),
        Elliptic((0.1e-3, 0), (2.0, 0.5), 0.4),
        CoarseRadial((0.2e-3, -0.1e-3)),
    ],
)
def test_lifts_match_brute_force_sampling(field, l_part):
    pose = l_part.pose_from_centroid([[0.1e-3, 0.2e-3]], [0.6])[0]
    w = field.lift(l_part, [pose])
    force, moment = sample_integrals(field, l_part, pose)
    scale = field.magnitude_scale(l_part) * l_part.mass.area
    np.testing.assert_allclose(w.force[0], force, atol=2e-3 * scale)
    assert w.moment[0] == pytest.approx(moment, abs=2e-3 * scale * l_part.mass.radius)


def finite_difference_wrench(field, part, centroid, theta, h=1e-7):
    def U(c, t):
        return field.lifted_potential(part, part.pose_from_centroid([c], [t]))[0]

    c = np.asarray(centroid, dtype=float)
    gx = (U(c + [h, 0], theta) - U(c - [h, 0], theta)) / (2 * h)
    gy = (U(c + [0, h], theta) - U(c - [0, h], theta)) / (2 * h)
    gt = (U(c, theta + h * 1e3) - U(c, theta - h * 1e3)) / (2 * h * 1e3)
    return -np.array([gx, gy]), -gt


@pytest.mark.parametrize(
    "field",
    [
        Squeeze(0.4, (0.1e-3, 0.0)),
        Radial((0.2e-3, -0.1e-3)),
        Elliptic((0.0, 0.1e-3), (3.0, 1.0), 0.9),
        LinearRadial((0.2e-3, 0.3e-3), 2.0),
        CoarseRadial((0.1e-3, 0.05e-3)),
        Constant((1.0, -2.0)),
    ],
)
def test_negative_gradient_of_lifted_potential_is_the_wrench(field, rng):
    """Cor. 2, 3: (F, M) = -grad U_P; checked on a nonconvex part with a hole."""
    outer = random_polygon(rng, 25, 0.8e-3, 1.5e-3)
    part = Part([[outer, regular_polygon(6, 0.2e-3, center=(0.1e-3, 0.05e-3))]])
    for centroid, theta in [((0.05e-3, 0.1e-3), 0.3), ((-0.3e-3, 0.2e-3), 2.2)]:
        force, moment = finite_difference_wrench(field, part, centroid, theta)
        w = field.lift(part, part.pose_from_centroid([centroid], [theta]))
        scale = field.magnitude_scale(part) * part.mass.area
        np.testing.assert_allclose(w.force[0], force, atol=1e-6 * scale)
        assert w.moment[0] == pytest.approx(moment, abs=1e-6 * scale * part.mass.radius)


def test_skewed_field_has_no_potential():
    """Prop. 11: the work of the lifted wrench around a closed loop is not zero."""
    disk = Part([regular_polygon(96, 1e-3)])
    skew, squeeze = Skewed(math.pi / 2, epsilon=-2 / 3), Squeeze(math.pi / 2)
    theta = np.linspace(0, 2 * math.pi, 721)
    poses = disk.pose_from_centroid(np.zeros((len(theta), 2)), theta)
    work_skew = np.trapezoid(skew.lift(disk, poses).moment, theta)
    work_squeeze = np.trapezoid(squeeze.lift(disk, poses).moment, theta)
    assert abs(work_skew) > 0.1 * disk.mass.area * disk.mass.radius
    assert abs(work_squeeze) < 1e-9 * disk.mass.area * disk.mass.radius
    assert not skew.has_potential
    with pytest.raises(NoPotentialError):
        skew.potential(np.zeros((1, 2)))
    with pytest.raises(NoPotentialError):
        skew.lifted_potential(disk, poses[:1])


def test_square_in_squeeze_stable_diagonal_unstable_edge_and_gripper_reverse(square):
    """§3 / Fig. 13: the field makes the square's diagonal align with the squeeze
    line; a parallel-jaw gripper (minima of the width) aligns an edge."""
    field = Squeeze(0.0)
    thetas = np.radians(np.arange(0, 360, 7.5))
    moments = np.array([field.lift(square, [bisecting_pose(square, t)]).moment[0] for t in thetas])
    # equilibria at k * 45 deg: stable where the moment decreases through zero
    for k in range(8):
        i = int(round(k * 6))
        left, right = moments[(i - 1) % len(thetas)], moments[(i + 1) % len(thetas)]
        assert abs(moments[i]) < 1e-12
        diagonal = k % 2 == 1
        assert (left > 0 > right) == diagonal and (left < 0 < right) == (not diagonal)
    hull = square.geometry.convex_hull
    widths = [
        np.ptp([math.cos(t) * x + math.sin(t) * y for x, y in hull.exterior.coords])
        for t in thetas
    ]
    minima = [
        math.degrees(t)
        for t, wl, w, wr in zip(thetas, np.roll(widths, 1), widths, np.roll(widths, -1))
        if w < wl and w < wr
    ]
    # the gripper's stable orientations (width minima) are edge-on, the field's diagonal
    assert sorted(m % 90 for m in minima) == [0.0] * 4


def test_three_by_one_rectangle_only_long_side_on_line(rng):
    rect = Part([[[0, 0], [3e-3, 0], [3e-3, 1e-3], [0, 1e-3]]])
    starts = np.column_stack([rng.uniform(-4e-3, 4e-3, (24, 2)), rng.uniform(0, 2 * math.pi, 24)])
    res = simulate(Squeeze(0.0), rect, starts)
    assert res.settled.all()
    assert np.allclose(np.mod(res.final[:, 2] + 0.01, math.pi), 0.01, atol=2e-3)


def test_skewed_disk_keeps_rotating_prop3():
    disk = Part([regular_polygon(128, 1e-3)])
    field = Skewed(math.pi / 2, epsilon=-2 / 3)
    at_centre = disk.pose_from_centroid([[0.0, 0.0]], [0.0])
    w = field.lift(disk, at_centre)
    assert np.linalg.norm(w.force) < 1e-9 * disk.mass.area
    assert w.moment[0] > 0.1 * disk.mass.area * disk.mass.radius  # positive moment (Fig. 14)
    res = simulate(
        field, disk, disk.pose_from_centroid([[0.5e-3, 0.3e-3]], [0.0]), duration=5.0, record=True
    )
    assert not res.settled[0]
    turned = res.trajectories[0][-1, 3] - res.trajectories[0][0, 3]
    assert turned > 4 * math.pi  # keeps turning counter-clockwise, never settles


def test_linear_radial_pivot_is_centroid_cor5(l_part, rng):
    field = LinearRadial((1e-3, -0.5e-3), 50.0)
    starts = np.column_stack([rng.uniform(-3e-3, 3e-3, (8, 2)), rng.uniform(0, 6.3, 8)])
    res = simulate(field, l_part, starts)
    np.testing.assert_allclose(
        l_part.centroid_world(res.final), np.tile([1e-3, -0.5e-3], (8, 1)), atol=1e-7
    )
    np.testing.assert_allclose(field.lift(l_part, starts).moment, 0.0, atol=1e-20)


def test_unit_radial_dumbbell_pivot_inside_big_square_fig9():
    big = [
        [-1e-3, -1e-3],
        [1e-3, -1e-3],
        [1e-3, -25e-6],
        [7.5e-3, -25e-6],
        [7.5e-3, -0.5e-3],
        [8.5e-3, -0.5e-3],
        [8.5e-3, 0.5e-3],
        [7.5e-3, 0.5e-3],
        [7.5e-3, 25e-6],
        [1e-3, 25e-6],
        [1e-3, 1e-3],
        [-1e-3, 1e-3],
    ]
    bell = Part([big])
    assert bell.mass.centroid[0] > 1e-3  # centroid outside the big square
    res = simulate(Radial((0.0, 0.0)), bell, [[3e-3, 2e-3, 0.4], [-2e-3, -1e-3, 2.5]])
    assert res.settled.all()
    for pose in res.final:
        square = box(-1e-3, -1e-3, 1e-3, 1e-3)
        placed = affinity.translate(
            affinity.rotate(square, pose[2], origin=(0, 0), use_radians=True), pose[0], pose[1]
        )
        assert placed.contains(affinity.translate(box(-1e-9, -1e-9, 1e-9, 1e-9), 0, 0))
        assert np.linalg.norm(bell.centroid_world([pose])[0]) > 1e-3


def test_rigid_motion_of_part_and_field_leaves_wrench_invariant(l_part):
    beta, shift = 1.1, np.array([2e-3, -1e-3])
    rot = np.array([[math.cos(beta), -math.sin(beta)], [math.sin(beta), math.cos(beta)]])
    pose = np.array([0.3e-3, 0.2e-3, 0.5])
    moved = np.concatenate([rot @ pose[:2] + shift, [pose[2] + beta]])
    pairs = [
        (Squeeze(0.3, (0.1e-3, 0)), Squeeze(0.3 + beta, rot @ [0.1e-3, 0] + shift)),
        (Radial((0.2e-3, 0.1e-3)), Radial(rot @ [0.2e-3, 0.1e-3] + shift)),
        (Elliptic((0, 0), (2, 1), 0.2), Elliptic(shift, (2, 1), 0.2 + beta)),
        (Skewed(0.3, (0, 0), 0.5), Skewed(0.3 + beta, shift, 0.5)),
    ]
    for f, g in pairs:
        a, b = f.lift(l_part, [pose]), g.lift(l_part, [moved])
        np.testing.assert_allclose(rot @ a.force[0], b.force[0], atol=1e-12 * l_part.mass.area)
        assert a.moment[0] == pytest.approx(b.moment[0], abs=1e-12 * l_part.mass.area * 1e-3)


def test_morph_is_the_interpolated_field(l_part):
    field = Morph(Squeeze(0.0), Radial((0.1e-3, 0.0)))
    pose = l_part.pose_from_centroid([[0.2e-3, 0.1e-3]], [0.4])[0]
    w = field.lift(l_part, [pose], s=0.25)
    force, moment = sample_integrals(field, l_part, pose, s=0.25)
    np.testing.assert_allclose(w.force[0], force, atol=2e-3 * l_part.mass.area)
    assert w.moment[0] == pytest.approx(moment, abs=2e-3 * l_part.mass.area * 1e-3)


def test_field_values_on_discontinuities():
    sq = Squeeze(0.0)
    np.testing.assert_array_equal(
        sq(np.array([[1.0, 0.0], [0.0, 2.0], [0.0, -1.0]])), [[0, 0], [0, -1], [0, 1]]
    )
    rad = Radial((1.0, 1.0))
    np.testing.assert_allclose(rad(np.array([[1.0, 1.0], [3.0, 1.0]])), [[0, 0], [-1, 0]])
    np.testing.assert_allclose(CoarseRadial()(np.array([[2.0, -3.0]])), [[-1, 1]])
    np.testing.assert_allclose(
        Skewed(math.pi / 2, epsilon=-2 / 3)(np.array([[1.0, 0.0]])), [[-1, 2 / 3]]
    )


def test_json_round_trip_of_every_field_type():
    fields = [
        Constant((1, 2)),
        Squeeze(0.3, (1, 2), 2.0),
        Radial((0, 1), 0.5),
        LinearRadial((1, 1), 3),
        Elliptic((0, 0), (2, 1), 0.4),
        Skewed(0.1, (0, 0), 0.5, 1.5),
        CoarseRadial((1, 0), 2),
        Nodal([[0, 0], [1, 0.1], [2, 0]], 1.0),
        Radial() + 0.1 * Squeeze(0.2),
        Morph(Squeeze(0.0), Squeeze(1.0)),
    ]
    pts = np.array([[0.3, -0.2], [1.5, 2.5], [-1.0, 0.7]])
    for f in fields:
        g = field_from_json(f.to_json())
        assert g.to_json() == f.to_json()
        np.testing.assert_allclose(g(pts, 0.5), f(pts, 0.5))


def test_distance_edge_integrals_equal_quadrature_on_every_kind_of_edge():
    """int_0^1 |p(t)| dt in closed form (one log for the two asinh) against scipy's
    quad: edges beyond, across and before the foot of the perpendicular, through the
    centre, far from it, and of no length."""
    from scipy.integrate import quad

    from pff_ros.core.geometry.integrals import distance_edge_integrals

    edges = np.array([
        [1.0, 0.2, 2.0, 0.3],     # wholly beyond the foot (s0, s1 > 0)
        [-1.0, 0.5, 1.5, 0.4],    # across it
        [-3.0, 0.1, -1.0, 0.12],  # wholly before it (s0, s1 < 0): no cancellation
        [-2.0, -2.0, 1.0, 1.0],   # on a line through the centre (h = 0)
        [1e3, 1e3, 1e3 + 1e-3, 1e3],  # tiny and far away
        [0.4, 0.4, 0.4, 0.4],     # of no length
    ]) * 1e-3
    got, k = distance_edge_integrals(*edges.T)
    for (ax, ay, bx, by), g, kk in zip(edges, got, k):
        if ax == bx and ay == by:
            assert g == 0.0
            continue
        ref = quad(lambda t: math.hypot(ax + t * (bx - ax), ay + t * (by - ay)), 0.0, 1.0,
                   epsabs=0.0, epsrel=1e-13, limit=200)[0]
        assert g == pytest.approx(ref, rel=1e-10)
        assert kk == pytest.approx(ax * (by - ay) - ay * (bx - ax), rel=1e-12, abs=1e-30)


@pytest.mark.parametrize("n_vertices", [3, 8, 9, 100, 129, 300])
def test_the_compiled_halfplane_and_radial_kernels_are_bitwise_their_numpy_forms(n_vertices,
                                                                                  rng):
    """The numba loops add each pose's edge terms the way numpy's ``sum`` does (eight
    running sums, halves above 128 edges): the squeeze and radial lifts, the lifted
    radial potential and the half-plane moments with chords are the same to the last
    bit, for parts of 3 to 300 edges, the radial centre on a vertex included."""
    pytest.importorskip("numba")
    from pff_ros.core.geometry import compiled, integrals

    assert integrals.compiled() is compiled
    part = Part([random_polygon(rng, n_vertices, 0.5e-3, 1.5e-3)])
    poses = np.column_stack([rng.uniform(-3e-3, 3e-3, 700), rng.uniform(-3e-3, 3e-3, 700),
                             rng.uniform(-7.0, 7.0, 700)])
    radial, squeeze = Radial((1e-4, -2e-4), 1.3), Squeeze(0.3, (2e-4, 1e-4), 0.7)
    poses[0] = [*(radial.center - part.world_points(part.edges[0][:1], [[0, 0, 0.2]])[0, 0]),
                0.2]  # a vertex on the centre
    a, b = part.centered_edges
    phi, off = rng.uniform(-7.0, 7.0, 700), rng.uniform(-2e-3, 2e-3, 700)

    def everything():
        return (radial.lift(part, poses), squeeze.lift(part, poses),
                radial.lifted_potential(part, poses),
                integrals.halfplane_moments(a, b, phi, off, chord=True))

    loops = everything()
    with integrals.numpy_forms():
        numpy_forms = everything()
    for w_loop, w_numpy in zip(loops[:2], numpy_forms[:2]):
        np.testing.assert_array_equal(w_loop.force, w_numpy.force)
        np.testing.assert_array_equal(w_loop.moment, w_numpy.moment)
    np.testing.assert_array_equal(loops[2], numpy_forms[2])
    for x, y in zip(loops[3], numpy_forms[3]):
        np.testing.assert_array_equal(x, y)
    assert np.abs(loops[0].force).max() > 0 and np.abs(loops[3][3]).max() > 0


def test_the_compiled_pairwise_sum_adds_as_numpy_does(rng):
    """numpy's ``sum`` of a row, block by block and half by half, for every length up to
    300 and long rows (values over 40 orders of magnitude, where the order shows)."""
    pytest.importorskip("numba")
    from pff_ros.core.geometry.compiled import _pairwise_sum

    for n in [*range(301), 511, 1000, 4097, 100_000]:
        x = rng.standard_normal(n) * np.exp(rng.uniform(-46.0, 46.0, n))
        assert _pairwise_sum(x, n) == x.sum(), n


def test_a_radial_lift_split_over_threads_is_bitwise_one_thread_and_survives_a_fork(
        monkeypatch, rng):
    """A large radial lift runs as runs of poses on two threads: the same bits as one
    thread; and a process forked after the threads started still lifts (its pool is
    its own, not the parent's threads it never got)."""
    pytest.importorskip("numba")
    import os
    import pickle
    import select

    from pff_ros.core.geometry import compiled

    part = Part([random_polygon(rng, 100, 0.5e-3, 1.5e-3)])
    poses = np.column_stack([rng.uniform(-3e-3, 3e-3, 2000), rng.uniform(-3e-3, 3e-3, 2000),
                             rng.uniform(0.0, 7.0, 2000)])
    radial = Radial((1e-4, -2e-4))
    assert len(poses) * len(part.edges[0]) >= compiled.PARALLEL_WORK
    monkeypatch.setenv("PFF_JOBS", "1")
    one = radial.lift(part, poses)
    monkeypatch.setenv("PFF_JOBS", "2")
    assert compiled.kernel_threads() == 2
    two = radial.lift(part, poses)
    np.testing.assert_array_equal(one.force, two.force)
    np.testing.assert_array_equal(one.moment, two.moment)
    read, write = os.pipe()
    pid = os.fork()
    if pid == 0:  # the child: lift on two threads again, send the result, leave
        try:
            os.write(write, pickle.dumps(radial.lift(part, poses[:1500]).force))
        finally:
            os._exit(0)
    os.close(write)
    got = b""
    with os.fdopen(read, "rb", buffering=0) as pipe:
        while select.select([pipe], [], [], 60.0)[0] and (chunk := pipe.read(1 << 16)):
            got += chunk
    if not got:  # 60 s without a byte: the child hangs
        os.kill(pid, 9)
    os.waitpid(pid, 0)
    assert got, "the forked child's lift never answered"
    np.testing.assert_array_equal(pickle.loads(got), one.force[:1500])
