"""Squeeze analysis and Goldberg's planner against closed forms, the paper's claims
and an independent shapely brute force."""

import math

import numpy as np
import pytest
from shapes import random_polygon, regular_polygon

from pff_ros import reference
from pff_ros.core.analysis.equilibria import (
    bisector_offsets,
    elliptic_equilibria,
    gripper_squeeze_function,
    pivot_point,
    radial_squeeze_analysis,
    squeeze_analysis,
    squeeze_moment,
    symmetry_period,
)
from pff_ros.core.analysis.goldberg import apply_plan, plan_orienting
from pff_ros.core.fields.fields import Elliptic, Squeeze
from pff_ros.core.geometry.library import library_part
from pff_ros.core.geometry.part import Part
from pff_ros.core.physics.dynamics import simulate


def stable_per_pi(part):
    return sorted(
        e.psi for e in squeeze_analysis(part).equilibria if e.stable and e.psi < math.pi - 1e-9
    )


@pytest.mark.parametrize("n, expected", [(3, 3), (5, 5), (6, 3), (8, 4), (4, 2)])
def test_regular_polygons_stable_orientations_per_pi(n, expected):
    """Prop. 6A: 3, 5, 3, 4 stable squeeze orientations per pi for the triangle,
    pentagon, hexagon and octagon (and 2 for the square: its diagonals)."""
    assert len(stable_per_pi(Part([regular_polygon(n, 1e-3, 0.3)]))) == expected


def test_square_and_rectangle_equilibria(square):
    st = stable_per_pi(square)  # edges along the axes at psi = 0: diagonals at 45, 135 deg
    np.testing.assert_allclose(np.degrees(st), [45.0, 135.0], atol=1e-7)
    rect = Part([[[0, 0], [3e-3, 0], [3e-3, 1e-3], [0, 1e-3]]])
    an = squeeze_analysis(rect)
    assert [(round(math.degrees(e.psi), 6), e.stable) for e in an.equilibria] == [
        (0.0, True),
        (90.0, False),
        (180.0, True),
        (270.0, False),
    ]


def test_bisector_offsets_split_the_area(rng, l_part):
    psi = rng.uniform(0, 2 * math.pi, 50)
    off, chord = bisector_offsets(l_part, psi)
    for p, o in zip(psi[:5], off[:5]):
        assert o == pytest.approx(reference.bisector_offset(l_part, p), abs=1e-12)
    assert np.all(chord > 0)


@pytest.mark.slow
@pytest.mark.parametrize("seed", [4, 9])
def test_equilibria_match_brute_force_on_random_nonconvex_polygons(seed):
    rng = np.random.default_rng(seed)
    part = Part([random_polygon(rng, 12)])
    ref = reference.squeeze_equilibria(part, samples=240, iterations=36)
    ours = [(e.psi, e.stable) for e in squeeze_analysis(part).equilibria if e.psi < math.pi]
    assert len(ours) == len(ref)
    for (a, sa), (b, sb) in zip(ours, ref):
        assert a == pytest.approx(b, abs=1e-8) and sa == sb


def test_offsets_of_equilibria_and_nonzero_offset_of_asymmetric_parts(l_part):
    an = squeeze_analysis(l_part)
    for e in an.equilibria:
        assert e.offset == pytest.approx(reference.bisector_offset(l_part, e.psi), abs=1e-12)
    assert any(abs(e.offset) > 1e-7 for e in an.equilibria)  # Fig. 9: usually not 0


def test_multi_pad_s_part_fig_18_to_20():
    """The S-part's stable equilibrium is near the orientation putting its r_A feet on
    the squeeze line (the paper's theta_min ~ pi/2 in axes with a vertical line), and the
    normalised moment slope there grows as the feet shrink."""
    slopes = []
    for name in ("s_part_10", "s_part_5", "s_part_1"):
        part = library_part(name)
        stable = [e for e in squeeze_analysis(part).equilibria if e.stable]
        best = min(stable, key=lambda e: abs(math.remainder(e.psi, math.pi)))
        assert abs(math.remainder(best.psi, math.pi)) < math.radians(2.0)
        h = 1e-6
        m = [squeeze_moment(part, np.array([best.psi + d]))[0][0] for d in (h, -h)]
        slopes.append(-(m[0] - m[1]) / (2 * h) / (part.mass.area * 1.2e-3))
    assert slopes[0] < slopes[1] < slopes[2]


def test_squeeze_function_matches_simulated_dynamics(l_part, rng):
    """Lemma 3's map predicts where the first-order dynamics leave the part."""
    an = squeeze_analysis(l_part)
    theta0 = rng.uniform(0, 2 * math.pi, 30)
    starts = l_part.pose_from_centroid(np.column_stack([np.zeros(30), np.full(30, 3e-3)]), theta0)
    res = simulate(Squeeze(0.0), l_part, starts)
    predicted = an.function(theta0)
    diff = np.mod(res.final[:, 2] - predicted + math.pi / 2, math.pi) - math.pi / 2
    assert np.abs(diff).max() < 2e-3


def test_gripper_reverses_the_square_and_orients_it_in_one_squeeze(square):
    g = gripper_squeeze_function(square)
    np.testing.assert_allclose(sorted(np.degrees(g.stable)), [0.0, 90.0], atol=1e-6)
    np.testing.assert_allclose(sorted(np.degrees(g.unstable)), [45.0, 135.0], atol=1e-5)
    period, k = symmetry_period(square)
    assert k == 4 and len(plan_orienting(g.reduced(period)).angles) == 1
    assert len(plan_orienting(squeeze_analysis(square).function.reduced(period)).angles) == 1


@pytest.mark.parametrize("seed", range(6))
def test_goldberg_orients_random_parts_in_the_2phase_model(seed):
    rng = np.random.default_rng(100 + seed)
    part = Part([random_polygon(rng, 16, 0.3e-3, 1.5e-3)])
    period, _ = symmetry_period(part)
    func = squeeze_analysis(part).function.reduced(period)
    plan = plan_orienting(func)
    out = apply_plan(func, plan, rng.uniform(0, 2 * math.pi, 3000))
    dist = np.abs(np.mod(out - plan.final_theta + period / 2, period) - period / 2)
    assert dist.max() < 1e-9
    # Goldberg's bound: at most as many steps as stable orientations (+1)
    assert len(plan.angles) <= func.n + 1


def test_nearly_regular_part_keeps_its_symmetry_in_planning(rng):
    sq = regular_polygon(4, 1e-3, 0.2) + rng.normal(scale=2e-8, size=(4, 2))
    part = Part([sq])
    period, k = symmetry_period(part)
    assert k == 4 and period == pytest.approx(math.pi / 2)
    assert len(plan_orienting(squeeze_analysis(part).function.reduced(period)).angles) == 1


def test_pivot_minimises_the_distance_integral(l_part):
    v, stiffness = pivot_point(l_part)
    from pff_ros.core.fields.fields import Radial

    base = Radial(v).lifted_potential(l_part, np.zeros((1, 3)))[0]
    for d in ([1e-5, 0], [0, 1e-5], [-7e-6, 7e-6]):
        assert Radial(v + np.array(d)).lifted_potential(l_part, np.zeros((1, 3)))[0] > base
    assert stiffness > 0
    assert np.linalg.norm(v - l_part.mass.centroid) > 1e-5  # not the centroid (Fig. 9 idea)


def test_radial_squeeze_equilibria_come_in_half_turn_pairs(l_part):
    an = radial_squeeze_analysis(l_part)
    psis = np.array([e.psi for e in an.equilibria])
    half = len(psis) // 2
    np.testing.assert_allclose(psis[half:] - psis[:half], math.pi, atol=1e-9)
    assert an.function.n >= 1


def test_elliptic_equilibria_align_principal_axes(rng):
    rect = Part([[[0, 0], [3e-3, 0], [3e-3, 1e-3], [0, 1e-3]]])
    eqs, neutral = elliptic_equilibria(rect, (1.0, 2.0), 0.4)
    assert not neutral
    stable = [e.psi for e in eqs if e.stable]
    np.testing.assert_allclose(np.mod(stable, math.pi), [0.4, 0.4], atol=1e-12)
    start = rect.pose_from_centroid([[1e-3, -1e-3]], [1.5])
    res = simulate(Elliptic((0, 0), (1.0 / 1.6e-3, 2.0 / 1.6e-3), 0.4), rect, start)
    assert math.remainder(res.final[0, 2] - 0.4, math.pi) == pytest.approx(0.0, abs=2e-3)
    square = Part([regular_polygon(4, 1e-3)])
    assert elliptic_equilibria(square, (1.0, 2.0))[1]  # isotropic: neutral
