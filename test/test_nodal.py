"""The vibratory plate's nodal field (issue 16): the exact lift over nearest-feature
regions against a brute-force sampling of the boundary integrals and against adaptive
quadrature, on random parts and curves - parts across a segment, in a vertex wedge, far
from the curve, and in the overlap zone of a bent curve (where it falls back)."""

import math

import numpy as np
import pytest

from pff_ros.core.fields.fields import Nodal
from pff_ros.core.geometry import integrals
from pff_ros.core.geometry.library import random_star
from pff_ros.core.geometry.part import Part


def sampled_lift(part, poses, curve, panels=4000):
    """F = -oint U n ds and M = -oint U (p - p_c) x n ds by the midpoint rule on
    ``panels`` pieces of every edge, U = dist(p, curve) by brute force."""
    a, b = part.edges
    t = (np.arange(panels) + 0.5) / panels
    out_f, out_m = [], []
    for pose in poses:
        wa = part.world_points(a, pose[None])[0]
        wb = part.world_points(b, pose[None])[0]
        e = wb - wa
        pts = wa[:, None, :] + t[None, :, None] * e[:, None, :]
        u = integrals.polyline_distance(pts, curve)[0] / panels
        pc = part.centroid_world(pose[None])[0]
        fx = -(u * e[:, None, 1]).sum()
        fy = (u * e[:, None, 0]).sum()
        m = (u * ((pts - pc) * e[:, None, :]).sum(-1)).sum()
        out_f.append([fx, fy])
        out_m.append(m)
    return np.array(out_f), np.array(out_m)


def random_curve(rng, segments=5, bend=0.3, length=0.1):
    heading = rng.uniform(0, 2 * math.pi)
    pts = [np.zeros(2)]
    for _ in range(segments):
        heading += rng.uniform(-bend, bend)
        step = rng.uniform(0.5, 1.5) * length
        pts.append(pts[-1] + step * np.array([math.cos(heading), math.sin(heading)]))
    return np.array(pts)


def _check(part, poses, curve, rtol=1e-6):
    field = Nodal(curve, magnitude=1.0)
    w = field.lift(part, poses)
    f_ref, m_ref = sampled_lift(part, poses, curve)
    scale = part.mass.area
    np.testing.assert_allclose(w.force, f_ref, rtol=0, atol=rtol * scale)
    np.testing.assert_allclose(w.moment, m_ref, rtol=0, atol=rtol * scale * part.mass.radius)
    f_q, m_q, _ = field._quadrature_lift(part, poses)
    np.testing.assert_allclose(w.force, f_q, rtol=0, atol=rtol * scale)
    np.testing.assert_allclose(w.moment, m_q, rtol=0, atol=rtol * scale * part.mass.radius)
    few = poses[[0, -1]]  # the triangle quadrature takes most of a second a pose
    np.testing.assert_allclose(field.lifted_potential(part, few),
                               field._quadrature_potential(part, few), rtol=0,
                               atol=rtol * scale * part.mass.radius)
    return field


@pytest.mark.slow
@pytest.mark.parametrize("seed", range(4))
def test_exact_lift_on_random_parts_and_curves(seed):
    rng = np.random.default_rng(seed)
    curve = random_curve(rng)
    part = Part(random_star(10, 0.006, 0.02, seed))
    # along the curve (straddling it), beside it and far from it
    at = curve[rng.integers(0, len(curve) - 1, 6)] + rng.normal(scale=0.01, size=(6, 2))
    far = curve.mean(axis=0) + rng.normal(scale=0.3, size=(2, 2))
    centres = np.vstack([at, far])
    poses = part.pose_from_centroid(centres, rng.uniform(0, 2 * math.pi, len(centres)))
    field = _check(part, poses, curve)
    assert field.geometry.exact_for(part, poses[:6]).all()


def test_a_part_in_a_vertex_wedge_and_across_a_vertex():
    curve = np.array([[0.0, 0.0], [0.1, 0.0], [0.18, 0.06]])  # a left turn of 37 deg
    part = Part(random_star(12, 0.005, 0.015, 3))
    outer = np.array([0.1, 0.0]) + 0.03 * np.array([math.sin(0.3), -math.cos(0.3)])
    centres = np.array([outer, [0.1, 0.0], [0.1, 0.004], [0.1, 0.02]])  # wedge, on, inner
    poses = part.pose_from_centroid(centres, [0.3, 1.0, 2.0, 3.0])
    field = _check(part, poses, curve)
    assert field.geometry.exact_for(part, poses).all()


@pytest.mark.slow
def test_the_overlap_zone_of_a_bent_curve_falls_back_and_stays_right():
    curve = np.array([[0.0, 0.0], [0.1, 0.0], [0.1, 0.1], [0.0, 0.1]])  # a U
    part = Part(random_star(8, 0.004, 0.01, 5))
    # beyond the open end the end points' regions overlap a slab: a parabolic tie
    mouth = part.pose_from_centroid([[-0.02, 0.05]], [0.4])
    field = _check(part, mouth, curve)
    assert not field.geometry.exact_for(part, mouth).any()
    assert field.lift(part, mouth).error[0] > 0  # quadrature reports its bound
    # inside and below the U three slabs overlap: straight bisectors, exact
    others = part.pose_from_centroid([[0.03, 0.05], [0.05, 0.045], [0.05, -0.03]], [0.4, 1, 2])
    _check(part, others, curve)
    assert field.geometry.exact_for(part, others).all()
    assert np.all(field.lift(part, others).error == 0)


def test_straight_curve_is_a_squeeze_and_a_far_part_feels_a_pull():
    """Across a straight node the field is the unit squeeze; far away, beyond its end, it
    is the unit radial field about the end point: force = area toward it."""
    from pff_ros.core.fields.fields import Radial, Squeeze

    part = Part(random_star(9, 0.003, 0.01, 1))
    curve = np.array([[-1.0, 0.0], [1.0, 0.0]])
    poses = part.pose_from_centroid([[0.0, 0.002], [0.3, -0.004]], [0.2, 1.3])
    w = Nodal(curve).lift(part, poses)
    ref = Squeeze(0.0).lift(part, poses)
    np.testing.assert_allclose(w.force, ref.force, atol=1e-12 * part.mass.area)
    np.testing.assert_allclose(w.moment, ref.moment, atol=1e-12 * part.mass.area * 0.01)
    scale = part.mass.area * part.mass.radius
    np.testing.assert_allclose(Nodal(curve).lifted_potential(part, poses),
                               Squeeze(0.0).lifted_potential(part, poses), atol=1e-12 * scale)
    beyond = part.pose_from_centroid([[1.5, 0.1]], [0.7])
    w = Nodal(curve).lift(part, beyond)
    ref = Radial((1.0, 0.0)).lift(part, beyond)
    np.testing.assert_allclose(w.force, ref.force, atol=1e-12 * part.mass.area)
    np.testing.assert_allclose(w.moment, ref.moment, atol=1e-12 * part.mass.area * 0.01)
    np.testing.assert_allclose(Nodal(curve).lifted_potential(part, beyond),
                               Radial((1.0, 0.0)).lifted_potential(part, beyond),
                               atol=1e-12 * scale)


def test_the_potential_counts_the_ties_inside_the_part():
    """A part across the inner corner of a bend holds the bisector of the two segments:
    the divergence theorem needs the flux of the jump there (without it, 15 % off)."""
    curve = np.array([[0.0, 0.0], [0.1, 0.0], [0.18, 0.06]])
    part = Part(random_star(12, 0.005, 0.015, 3))
    poses = part.pose_from_centroid([[0.1, 0.004], [0.1, 0.012], [0.05, -0.01]], [1.0, 2.0, 3])
    field = _check(part, poses, curve)
    assert field.geometry.exact_for(part, poses).all()
