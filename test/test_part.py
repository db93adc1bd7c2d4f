"""Parts: mass properties against closed forms, symmetry, validation messages."""

import math

import numpy as np
import pytest
from shapely.geometry import Polygon
from shapes import random_polygon, regular_polygon

from pff_ros.core.geometry.part import Part


def test_rectangle_mass_properties_match_closed_form():
    w, h = 3e-3, 1e-3
    theta = 0.3
    c, s = math.cos(theta), math.sin(theta)
    corners = np.array([[0, 0], [w, 0], [w, h], [0, h]]) @ np.array([[c, s], [-s, c]]) + [
        1e-3,
        2e-3,
    ]
    m = Part([corners]).mass
    assert m.area == pytest.approx(w * h, rel=1e-12)
    centre = np.array([w / 2, h / 2]) @ np.array([[c, s], [-s, c]]) + [1e-3, 2e-3]
    np.testing.assert_allclose(m.centroid, centre, rtol=1e-12)
    assert m.polar_moment == pytest.approx(w * h * (w * w + h * h) / 12, rel=1e-10)
    np.testing.assert_allclose(m.principal_moments, [h * w**3 / 12, w * h**3 / 12], rtol=1e-10)
    assert m.principal_angle == pytest.approx(theta, abs=1e-10)
    assert m.radius == pytest.approx(math.hypot(w, h) / 2, rel=1e-12)


def test_mass_properties_agree_with_shapely_for_holes_and_pads(rng):
    outer = regular_polygon(7, 2e-3)
    hole = regular_polygon(5, 0.5e-3, center=(0.3e-3, -0.2e-3))
    pad = random_polygon(rng) + [6e-3, 0]
    part = Part([[outer, hole], pad])
    ref = Polygon(outer, [hole]).union(Polygon(pad))
    assert part.mass.area == pytest.approx(ref.area, rel=1e-12)
    np.testing.assert_allclose(part.mass.centroid, [ref.centroid.x, ref.centroid.y], rtol=1e-10)


@pytest.mark.parametrize("n", [3, 4, 5, 6, 8, 64])
def test_regular_polygons_have_their_symmetry_order(n):
    assert Part([regular_polygon(n, 1e-3, 0.1)]).symmetry_order() == n


def test_symmetry_of_irregular_and_nearly_regular_parts(rng, l_part):
    assert l_part.symmetry_order() == 1
    assert Part([random_polygon(rng)]).symmetry_order() == 1
    sq = regular_polygon(4, 1e-3) + rng.normal(scale=1e-8, size=(4, 2))  # 1e-5 relative noise
    assert Part([sq]).symmetry_order() == 4
    rect = np.array([[-2, -1], [2, -1], [2, 1], [-2, 1]]) * 1e-3
    assert Part([rect]).symmetry_order() == 2
    # four pads placed with 4-fold symmetry around a centre away from the origin
    pads = [
        regular_polygon(4, 0.3e-3, center=(1e-3 + 2e-3 * math.cos(a), 2e-3 * math.sin(a)))
        for a in np.arange(4) * math.pi / 2
    ]
    assert Part(pads).symmetry_order() == 4


def test_near_symmetry_of_a_square_is_its_18_degree_turn_in_closed_form():
    """A unit square's turns by 90 deg are symmetries; of the others up to 2 pi / 12 the
    closest is 72 deg (18 deg from a symmetry).  Turned by alpha about its centre, each
    side of the copy cuts a corner triangle of legs (1 - tan(alpha/2)) / 2 and
    (1 - (1 - sin alpha) / cos alpha) / 2, so the symmetric difference is 4ab."""
    alpha = math.radians(18.0)
    a = 0.5 * (1.0 - math.tan(alpha / 2.0))
    b = 0.5 * (1.0 - (1.0 - math.sin(alpha)) / math.cos(alpha))
    square = Part([[(0, 0), (1e-3, 0), (1e-3, 1e-3), (0, 1e-3)]])
    k, share = square.near_symmetry()
    assert k == 5
    assert share == pytest.approx(4.0 * a * b, rel=1e-9)


def test_near_symmetry_tells_nearly_symmetric_parts_from_asymmetric_ones(rng, l_part):
    hexagon = regular_polygon(6, 1.5e-3) * (1.0 + 0.01 * rng.standard_normal(6))[:, None]
    nearly = Part([hexagon])
    assert nearly.symmetry_order() == 1
    k, share = nearly.near_symmetry()
    assert k in (2, 3, 6) and 0.0 < share < 0.05
    assert l_part.near_symmetry()[1] > 0.5
    k12, share12 = Part([regular_polygon(12, 1e-3)]).near_symmetry()
    assert 12 % k12 and share12 > 0.0  # its exact symmetries are skipped


def test_world_pose_convention():
    part = Part([[[0, 0], [1, 0], [0, 1]]])
    world = part.world_points(np.array([[1.0, 0.0]]), [[2.0, 3.0, math.pi / 2]])
    np.testing.assert_allclose(world[0, 0], [2.0, 4.0], atol=1e-12)
    pose = part.pose_from_centroid(part.centroid_world([[0.5, -0.2, 1.1]]), [1.1])
    np.testing.assert_allclose(pose[0], [0.5, -0.2, 1.1], atol=1e-12)


@pytest.mark.parametrize(
    "polygons, message",
    [
        ([[[0, 0], [1, 0], [float("nan"), 1]]], "vertex 2 is not finite"),
        ([[[0, 0], [1, 0]]], "at least 3 vertices"),
        ([[[0, 0], [1, 0], [2, 0]]], "zero area"),
        ([[[0, 0], [1, 1], [1, 0], [0, 1]]], "Self-intersection[0.5 0.5]"),
        (
            [[[0, 0], [2, 0], [2, 2], [0, 2]], [[1, 1], [3, 1], [3, 3], [1, 3]]],
            "polygons 0 and 1 overlap",
        ),
        ([[[0, 0], [1, 0], ["a", 1]]], "must be numbers"),
        ([], "non-empty list"),
    ],
)
def test_bad_geometry_is_named(polygons, message):
    with pytest.raises(ValueError) as err:
        Part(polygons)
    assert message in str(err.value)


def test_vertex_limit():
    ring = regular_polygon(50, 1.0)
    with pytest.raises(ValueError, match="more than 40 vertices"):
        Part([ring], max_vertices=40)
    assert Part([ring], max_vertices=50).n_vertices == 50


def test_json_round_trip_keeps_holes():
    part = Part([[[[0, 0], [3, 0], [3, 3], [0, 3]], [[1, 1], [2, 1], [2, 2], [1, 2]]]])
    back = Part.from_json(part.to_json())
    assert back.mass.area == pytest.approx(8.0)
    assert Part.from_json({"vertices": [[0, 0], [1, 0], [0, 1]]}).mass.area == pytest.approx(0.5)
    with pytest.raises(ValueError, match=r"part.polygons\[0\]: expected a ring"):
        Part.from_json({"polygons": [[[0, 0], [1, 0]]]})


@pytest.mark.parametrize("name", ["triangle", "washer", "l_shape", "dumbbell"])
def test_world_geometries_place_the_part_as_shapely_affinity_does_pose_by_pose(name):
    """The batched placement (one ``shapely.transform``) is bitwise shapely's own
    ``affinity`` rotation and translation of each pose, holes and all, including the
    quarter turns where shapely flushes a cosine or sine to zero; ``world_geometry`` is
    one pose of it."""
    import shapely
    from shapely import affinity

    from pff_ros.core.geometry.library import load_part

    part = load_part(name)
    rng = np.random.default_rng(5)
    poses = np.column_stack([rng.uniform(-3e-3, 3e-3, (40, 2)), rng.uniform(-9, 9, 40)])
    poses[:4, 2] = [0.0, math.pi / 2, math.pi, -math.pi / 2]
    placed = part.world_geometries(poses)
    assert placed.shape == (40,)
    for pose, geom in zip(poses, placed):
        x, y, th = (float(v) for v in pose)
        ref = affinity.translate(
            affinity.rotate(part.geometry, th, origin=(0.0, 0.0), use_radians=True), x, y)
        for got in (geom, part.world_geometry(pose)):
            assert shapely.get_type_id(got) == shapely.get_type_id(ref)
            np.testing.assert_array_equal(shapely.get_coordinates(got),
                                          shapely.get_coordinates(ref))
            assert shapely.get_num_interior_rings(got) == shapely.get_num_interior_rings(ref)
    assert part.world_geometries(np.empty((0, 3))).shape == (0,)


def test_world_points_compiled_is_bitwise_the_numpy_form():
    """The compiled placement rounds as the numpy form, at every pose: strided pose rows
    (a batch's active members) and one pose alike."""
    from pff_ros.core.geometry.integrals import compiled, numpy_forms

    if compiled() is None:
        pytest.skip("numba is not installed: only the numpy form runs")
    part = Part([regular_polygon(7, 1e-3)])
    rng = np.random.default_rng(11)
    pts = rng.normal(size=(50, 2)) * 1e-3
    poses = np.column_stack([rng.normal(size=(300, 2)) * 1e-3, rng.uniform(-7, 7, 300)])
    for ps in (poses, poses[::3], poses[:1], poses[:0]):
        fast = part.world_points(pts, ps)
        with numpy_forms():
            slow = part.world_points(pts, ps)
        assert fast.shape == slow.shape == (len(ps), 50, 2)
        np.testing.assert_array_equal(fast, slow)


def test_pose_from_centroid_compiled_is_bitwise_the_numpy_form():
    """Body-origin poses from centroids: the compiled loop rounds as the numpy form, and
    placing the part there puts its centroid back where it was given (to rounding)."""
    from pff_ros.core.geometry.integrals import compiled, numpy_forms

    if compiled() is None:
        pytest.skip("numba is not installed: only the numpy form runs")
    rng = np.random.default_rng(12)
    part = Part([random_polygon(rng, 9)])
    cents = rng.normal(size=(257, 2)) * 1e-3
    thetas = rng.uniform(-7, 7, 257)
    for c, t in ((cents, thetas), (cents[::2], thetas[::2]), (cents[:1], thetas[:1])):
        fast = part.pose_from_centroid(c, t)
        with numpy_forms():
            slow = part.pose_from_centroid(c, t)
        np.testing.assert_array_equal(fast, slow)
        np.testing.assert_allclose(part.centroid_world(fast), c, atol=1e-15)
