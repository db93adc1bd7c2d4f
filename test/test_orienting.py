"""Maximum-clearance Goldberg plans (issue 13): the clearance the planner computes from
step intervals against a brute-force perturbation of the 2Phase map; the gripper model
against the field model; symmetry detection on exactly and nearly symmetric parts."""

import math

import numpy as np
import pytest
from shapes import random_polygon, regular_polygon

from pff_ros.core.analysis.equilibria import (
    gripper_squeeze_function,
    squeeze_analysis,
    symmetry_period,
)
from pff_ros.core.analysis.goldberg import _angles, _chain, _spans, plan_clearance, plan_orienting
from pff_ros.core.geometry.library import random_star
from pff_ros.core.geometry.part import Part


def _jittered(func, angles, theta0, deltas):
    """The 2Phase map of the plan with ``deltas[:, i]`` added before step i (i >= 1)."""
    theta = np.asarray(theta0, dtype=float)
    for i, alpha in enumerate(angles):
        if i:
            theta = theta + deltas[:, i]
        theta = alpha + func(theta - alpha)
    return np.mod(theta, func.period)


def _outcomes(func, angles, final, eps, rng, trials=20000):
    """Distinct final orientations (mod the period) over random starts and random
    errors of at most ``eps`` before each step, half of them at +-eps exactly."""
    theta0 = rng.uniform(0.0, 2.0 * math.pi, trials)
    deltas = rng.uniform(-eps, eps, (trials, len(angles)))
    edge = rng.random((trials, len(angles))) < 0.5
    deltas[edge] = np.sign(deltas[edge]) * eps
    out = _jittered(func, angles, theta0, deltas)
    gap = np.abs(np.mod(out - final + 0.5 * func.period, func.period) - 0.5 * func.period)
    return gap > 1e-9


def _shortest_chain_plan(func):
    """What the planner returned before: the first shortest chain, 1e-6 rad margin."""
    spans = _spans(func)
    chain = _chain(spans, func.period, 1e-6, 4 * func.n + 4)
    angles, final_psi = _angles(spans, chain, func.period)
    return angles, final_psi, plan_clearance(func, angles, final_psi)[0]


def _functions():
    """Reduced squeeze functions of random parts in both models, with several steps."""
    out = []
    for seed in range(12):
        part = Part(random_star(20, 0.4e-3, 1e-3, seed))
        period, _ = symmetry_period(part)
        out.append(("gripper", seed, gripper_squeeze_function(part).reduced(period)))
    for seed in (102, 103, 109):  # field squeeze functions with two stable orientations
        part = Part(random_star(16, 0.3e-3, 1.4e-3, seed))
        period, _ = symmetry_period(part)
        out.append(("field", seed, squeeze_analysis(part).function.reduced(period)))
    return out


FUNCTIONS = _functions()


@pytest.mark.parametrize("model,seed,func", FUNCTIONS, ids=[f"{m}{s}" for m, s, _ in FUNCTIONS])
def test_clearance_matches_a_brute_force_perturbation(model, seed, func):
    plan = plan_orienting(func)
    eps = plan.clearance
    rng = np.random.default_rng(seed)
    if len(plan.angles) == 1:
        assert eps == pytest.approx(0.5 * func.period)
        return
    assert 0 < eps < 0.5 * func.period
    assert eps <= min(plan.step_clearance) + 1e-12
    # within the clearance: one final orientation, whatever the errors
    assert not _outcomes(func, plan.angles, plan.final_theta, 0.99 * eps, rng).any()
    # past it: some errors end elsewhere
    assert _outcomes(func, plan.angles, plan.final_theta, 1.5 * eps, rng).any()


@pytest.mark.parametrize("model,seed,func", FUNCTIONS, ids=[f"{m}{s}" for m, s, _ in FUNCTIONS])
def test_maximum_clearance_plan_is_never_worse_than_the_shortest_chain(model, seed, func):
    plan = plan_orienting(func)
    angles, _, shortest = _shortest_chain_plan(func)
    assert len(plan.angles) == len(angles)
    assert plan.clearance >= shortest - 1e-12


def test_maximum_clearance_beats_the_shortest_chain_by_far_on_some_part():
    gains = []
    for _, _, func in FUNCTIONS:
        plan = plan_orienting(func)
        if len(plan.angles) > 1:
            gains.append(plan.clearance / _shortest_chain_plan(func)[2])
    assert max(gains) > 3.0  # the 20-vertex star: 0.10 deg against 3.5 deg


def test_min_clearance_trades_extra_steps():
    for _, _, func in FUNCTIONS:
        base = plan_orienting(func)
        if len(base.angles) == 1:
            continue
        wanted = 1.2 * base.clearance
        try:
            longer = plan_orienting(func, min_clearance=wanted)
        except ValueError as exc:
            assert "the largest is" in str(exc)
            continue
        assert len(base.angles) < len(longer.angles) <= len(base.angles) + 2
        assert longer.clearance >= wanted
        return
    pytest.fail("no part could trade a step for clearance")


def test_impossible_min_clearance_names_the_largest():
    _, _, func = FUNCTIONS[0]
    with pytest.raises(ValueError, match="keeps a clearance of .* the largest is"):
        plan_orienting(func, min_clearance=0.49 * func.period, max_extra_steps=0)


def test_square_equilibria_are_reversed_between_gripper_and_field(square):
    """Fig. 13: the gripper holds the square flush (0, 90 deg) and drops it from the
    diagonal; the squeeze field holds it on the diagonal (45, 135 deg)."""
    g = gripper_squeeze_function(square)
    np.testing.assert_allclose(sorted(np.degrees(g.stable)), [0.0, 90.0], atol=1e-9)
    np.testing.assert_allclose(sorted(np.degrees(g.unstable)), [45.0, 135.0], atol=1e-9)
    f = squeeze_analysis(square).function
    np.testing.assert_allclose(sorted(np.degrees(f.stable)), [45.0, 135.0], atol=1e-6)
    np.testing.assert_allclose(sorted(np.degrees(f.unstable)), [0.0, 90.0], atol=1e-6)


def test_gripper_squeeze_function_matches_a_sampled_width(rng):
    """Stable orientations are local minima and unstable ones local maxima of the width
    of the convex hull, sampled independently with shapely."""
    from shapely import affinity

    part = Part([random_polygon(rng, 30)])
    g = gripper_squeeze_function(part)

    def width(psi):  # jaws parallel to the x axis after turning the part by psi
        hull = affinity.rotate(part.geometry.convex_hull, psi, origin="centroid", use_radians=True)
        return hull.bounds[3] - hull.bounds[1]

    h = 1e-4
    for psi in g.stable:
        assert width(psi) < min(width(psi - h), width(psi + h))
    for psi in g.unstable:
        assert width(psi) > max(width(psi - h), width(psi + h))
    # and nothing else: the sampled width has as many minima as the function
    xs = np.linspace(0, math.pi, 20000, endpoint=False)
    w = np.array([width(x) for x in xs])
    minima = np.sum((w < np.roll(w, 1)) & (w < np.roll(w, -1)))
    assert minima == g.n


def _star(points, r_in, r_out, phase=0.0):
    a = phase + np.arange(2 * points) * math.pi / points
    r = np.where(np.arange(2 * points) % 2 == 0, r_out, r_in)
    return np.column_stack([r * np.cos(a), r * np.sin(a)])


SYMMETRIC = {
    "square": (regular_polygon(4, 1e-3), 4),
    "hexagon": (regular_polygon(6, 1e-3, 0.3), 6),
    "star12": (_star(12, 0.5e-3, 1e-3), 12),
}


@pytest.mark.parametrize("name", sorted(SYMMETRIC))
def test_symmetric_parts_get_their_symmetry_after_rotation_and_translation(name, rng):
    ring, k = SYMMETRIC[name]
    assert Part([ring]).symmetry_order() == k
    a = rng.uniform(0, 2 * math.pi)
    rot = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
    moved = ring @ rot.T + rng.uniform(-5e-3, 5e-3, 2)
    assert Part([moved]).symmetry_order() == k
    # a vertex sequence starting elsewhere, with an extra collinear vertex on every edge
    mids = 0.5 * (moved + np.roll(moved, -1, axis=0))
    dense = np.stack([moved, mids], axis=1).reshape(-1, 2)
    assert Part([np.roll(dense, 3, axis=0)]).symmetry_order() == k
    # within 1e-9 of symmetric (absolute, metres, and relative to the size)
    for scale in (1e-9, 1e-9 * 1e-3):
        noisy = moved + rng.uniform(-scale, scale, moved.shape)
        assert Part([noisy]).symmetry_order() == k
    period, order = symmetry_period(Part([moved]))
    assert order == k and period == pytest.approx(2 * math.pi / math.lcm(k, 2))


def test_broken_symmetry_is_not_taken_for_symmetry(rng):
    ring, _ = SYMMETRIC["star12"]
    bent = ring.copy()
    bent[0] *= 1.05  # one point 5 % longer
    assert Part([bent]).symmetry_order() == 1
    rect = np.array([[-2, -1], [2, -1], [2, 1], [-2, 1]]) * 1e-3
    assert Part([rect]).symmetry_order() == 2
    skew = rect.copy()
    skew[0, 0] -= 0.1e-3
    assert Part([skew]).symmetry_order() == 1


def test_part_with_a_hole_keeps_the_symmetry_of_both_rings():
    outer = regular_polygon(6, 2e-3)
    assert Part([[outer, regular_polygon(3, 0.5e-3)[::-1]]]).symmetry_order() == 3
    assert Part([[outer, regular_polygon(6, 0.5e-3, 0.2)[::-1]]]).symmetry_order() == 6


@pytest.mark.parametrize("name", ["star", "washer", "s_part_5"])
def test_line_clip_agrees_with_the_edge_by_edge_clip(name, rng):
    """The line clip (whole edges by one matrix product, crossed edges one by one) against
    :func:`halfplane_moments`, for a nonconvex star, a pad with a hole and four pads; and
    moving the line without meeting a vertex against clipping it again."""
    from pff_ros.core.geometry.integrals import halfplane_moments
    from pff_ros.core.geometry.library import library_part

    part = Part(random_star(300, 0.4e-3, 1e-3, 5)) if name == "star" else library_part(name)
    a, b = part.centered_edges
    clip = part.line_clip
    r = part.mass.radius
    phi = rng.uniform(0, 2 * math.pi, 500)
    off = rng.uniform(-1.2 * r, 1.2 * r, 500)
    area, qu, _, chord = halfplane_moments(a, b, phi, off, chord=True)
    lines = clip.heights(phi)
    got_area, got_chord, bend, got_qu, cross = clip.moments(lines, off, qu=True, detail=True)
    np.testing.assert_allclose(got_area, area, atol=1e-13 * part.mass.area)
    np.testing.assert_allclose(got_chord, chord, atol=1e-13 * r)
    np.testing.assert_allclose(got_qu, qu, atol=1e-13 * part.mass.area * r)
    # a small move: where no vertex is met, the update equals a new clip
    delta = rng.uniform(-1e-3, 1e-3, 500) * r
    moved_area, moved_chord, _, moved_qu = clip.moments(lines, off + delta, qu=True)
    same = np.count_nonzero(lines[2] >= -(off + delta)[:, None], axis=1) == cross.above
    assert same.mean() > 0.5
    np.testing.assert_allclose(
        (got_qu + cross.qu_change(delta))[same], moved_qu[same], atol=1e-13 * part.mass.area * r
    )
    np.testing.assert_allclose((got_chord + bend * delta)[same], moved_chord[same], atol=1e-12 * r)


GRID = np.radians([0.0, 45.0, 90.0, 135.0])  # what a binary four-direction array commands


@pytest.mark.parametrize("model,seed,func", FUNCTIONS, ids=[f"{m}{s}" for m, s, _ in FUNCTIONS])
def test_plans_on_a_devices_angles_orient_and_keep_their_clearance(model, seed, func):
    """Squeezes only at multiples of 45 deg: the plan orients every start in the 2Phase
    map, uses only those angles, is never shorter than the unrestricted Goldberg plan
    (which is shortest over all angles), and its clearance passes the brute-force test."""
    from pff_ros.core.analysis.goldberg import apply_plan, plan_orienting_on

    try:
        plan = plan_orienting_on(func, GRID)
    except ValueError as exc:
        assert "the smallest set reached has" in str(exc)
        return
    gap = np.abs(np.mod(np.asarray(plan.angles)[:, None] - GRID[None, :] + 0.5 * func.period,
                        func.period) - 0.5 * func.period).min(axis=1)
    assert gap.max() < 1e-9
    rng = np.random.default_rng(seed)
    out = apply_plan(func, plan, rng.uniform(0, 2 * math.pi, 3000))
    dist = np.abs(np.mod(out - plan.final_theta + 0.5 * func.period, func.period)
                  - 0.5 * func.period)
    assert dist.max() < 1e-9
    assert len(plan.angles) >= len(plan_orienting(func).angles)
    if len(plan.angles) > 1:
        eps = plan.clearance
        assert not _outcomes(func, plan.angles, plan.final_theta, 0.99 * eps, rng).any()
        assert _outcomes(func, plan.angles, plan.final_theta, 1.5 * eps, rng).any()


def test_too_few_angles_name_the_smallest_set():
    """Two stable orientations per half turn and squeezes only at 0 and 90 deg: the two
    orientations swap places for ever (checked by hand on the squeeze function)."""
    from pff_ros.core.analysis.goldberg import plan_orienting_on

    part = Part(random_star(16, 0.3e-3, 1.4e-3, 102))
    period, _ = symmetry_period(part)
    func = squeeze_analysis(part).function.reduced(period)
    theta = np.mod(func.intervals()[2], period)
    for alpha in (0.0, 0.5 * math.pi, 0.0):
        theta = np.unique(np.round(np.mod(alpha + func(theta - alpha), period), 9))
        assert len(theta) == 2
    with pytest.raises(ValueError, match="the smallest set reached has 2"):
        plan_orienting_on(func, [0.0, 0.5 * math.pi])
    assert len(plan_orienting_on(func, GRID).angles) == 2
