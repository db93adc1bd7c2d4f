"""Contact physics (pymunk): non-penetration between parts and against the rim, and the
no-contact case equal to the single-part integrator."""

import math

import numpy as np
import pytest
import shapely

from pff_ros.core.devices import load_device
from pff_ros.core.fields.fields import Constant, Radial, Squeeze
from pff_ros.core.geometry.library import load_part
from pff_ros.core.geometry.part import Part
from pff_ros.core.physics.contact import (
    FRICTION,
    TICK_TAUS,
    ContactWorld,
    convex_pieces,
    max_overlap_fraction,
    random_drop,
    touching_pairs,
)
from pff_ros.core.physics.dynamics import (
    Dynamics,
    SettleRule,
    Stepper,
    characteristic_time,
    simulate,
)
from pff_ros.core.run.engine import run_world

WS = load_device("microcilia").workspace


def test_two_squares_pushed_together_by_a_squeeze_end_touching_not_overlapping():
    sq = load_part("square")
    starts = np.array([[0.0, 3e-3, 0.0], [0.0, -3e-3, 0.0]])
    rep, world = run_world(Squeeze(0.0), [sq, sq], starts, 5.0, WS, check_every=1)
    assert rep.max_overlap == 0.0
    g = [sq.world_geometry(p) for p in rep.final]
    gap = g[0].distance(g[1])
    assert 0.0 < gap <= world.contact_gap  # touching: within the contact skin, never inside
    cy = sq.centroid_world(rep.final)[:, 1]
    assert cy[0] == pytest.approx(-cy[1], abs=1e-9)  # symmetric about the squeeze line
    assert touching_pairs([sq, sq], rep.final, world.contact_gap) == [(0, 1)]


def test_dense_drop_on_a_radial_field_never_overlaps_and_loses_nothing_through_the_wall():
    sq = load_part("square")
    parts = [sq] * 30
    starts = random_drop(parts, WS, np.random.default_rng(5))
    rep, world = run_world(Radial((0.0, 0.0)), parts, starts, 6.0, WS, check_every=1)
    assert rep.max_overlap < 0.01
    assert not rep.lost.any()
    inside = shapely.contains(
        shapely.box(WS.xmin, WS.ymin, WS.xmax, WS.ymax),
        np.array([sq.world_geometry(p) for p in rep.final]),
    )
    assert inside.all()
    # the radial field packed them into a pile: its mean radius is that of a disk of
    # their total area at a packing density of at least 0.6 (a uniform disk of radius R
    # has mean radius 2R/3)
    disk = math.sqrt(30 * sq.mass.area / (math.pi * 0.6))
    spread = np.linalg.norm(sq.centroid_world(rep.final), axis=1).mean()
    assert spread < 2.0 / 3.0 * disk


def test_without_contacts_the_batch_equals_the_single_part_integrator():
    chip = load_part("chip_4x2mm")
    starts = np.array([[-6e-3, -3e-3, 0.4], [6e-3, 3e-3, 2.0]])
    field = Squeeze(math.pi / 4)  # the two end far apart along the line
    rep, _ = run_world(field, [chip, chip], starts, 3.0, WS, boundary="open", dt=0.01)
    ticks = Stepper(chip, starts)
    for _ in range(300):
        ticks.advance(field, 0.01)
    np.testing.assert_allclose(rep.final[:, :2], ticks.poses[:, :2], atol=1e-12)
    gap = np.abs(
        np.remainder(rep.final[:, 2] - ticks.poses[:, 2] + math.pi, 2 * math.pi) - math.pi
    )
    assert gap.max() < 1e-9
    one = simulate(
        field, chip, starts, 3.0, Dynamics(), SettleRule(rtol=2e-3), stop_when_settled=False
    )
    d = np.linalg.norm(chip.centroid_world(rep.final) - chip.centroid_world(one.final), axis=1)
    assert d.max() < 1e-2 * chip.mass.radius


def test_mixed_nonconvex_batch_with_holes_decomposes_exactly_and_stays_apart():
    washer, ell = load_part("washer"), load_part("l_shape")
    for part in (washer, ell):
        union = shapely.union_all([shapely.Polygon(p) for p in convex_pieces(part)])
        assert union.symmetric_difference(part.geometry).area < 1e-9 * part.mass.area
    parts = [washer, ell, ell, washer, ell]
    starts = random_drop(parts, WS, np.random.default_rng(2))
    rep, _ = run_world(Radial((0.0, 0.0)), parts, starts, 6.0, WS, check_every=1)
    assert rep.max_overlap < 0.01


def test_overlapping_starts_are_refused_with_the_pair():
    chip = load_part("chip_4x2mm")
    with pytest.raises(ValueError, match="start poses overlap: parts 0 and 1"):
        ContactWorld([chip, chip], [[0.0, 0.0, 0.0], [1e-3, 0.0, 0.3]], WS)


def test_open_boundary_loses_a_part_pushed_off_and_a_wall_keeps_it():
    chip = load_part("chip_4x2mm")
    start = [[8e-3, 0.0, 0.0]]
    rep, _ = run_world(Constant((1.0, 0.0)), [chip], start, 2.0, WS, boundary="open")
    assert rep.lost.all()
    rep, _ = run_world(Constant((1.0, 0.0)), [chip], start, 2.0, WS, boundary="wall")
    assert not rep.lost.any()
    edge = np.asarray(chip.world_geometry(rep.final[0]).exterior.coords)[:, 0].max()
    assert WS.xmax - 0.1 * chip.mass.radius < edge <= WS.xmax


def test_max_overlap_fraction_against_a_closed_form():
    sq = load_part("square")  # 2 mm: shifted by 0.5 mm the overlap is 1.5 x 2 mm of 4 mm^2
    frac, pair = max_overlap_fraction([sq, sq], np.array([[0.0, 0.0, 0.0], [0.5e-3, 0.0, 0.0]]))
    assert frac == pytest.approx(0.75) and pair == (0, 1)


def test_jams_are_touching_parts_that_do_not_move_while_driven():
    """Two squares side by side touch; the one that did not move in a second of a field
    is jammed, the one that moved is not; a lost part counts in no pair; undriven, none
    is jammed."""
    from pff_ros.core.physics.contact import jams

    sq = Part([[[-1e-3, -1e-3], [1e-3, -1e-3], [1e-3, 1e-3], [-1e-3, 1e-3]]], name="sq")
    poses = np.array([[0.0, 0.0, 0.0], [2.0e-3, 0.0, 0.0], [9e-3, 9e-3, 0.0]])
    before = poses.copy()
    before[1, 0] += 1e-4  # part 1 moved 0.1 mm in the second: not jammed
    lost = np.array([False, False, True])
    pairs, jammed = jams([sq] * 3, poses, lost, before, 1.0, 1e-5, True)
    assert len(pairs) == 1 and jammed == [0]
    assert jams([sq] * 3, poses, lost, before, 1.0, 1e-5, False)[1] == []
    far = poses.copy()
    far[1, 0] = 5e-3
    assert jams([sq] * 3, far, lost, far, 1.0, 1e-5, True) == ([], [])


def test_one_tick_rule_for_every_contact_run():
    from pff_ros.core.physics.contact import TICK_TAUS, tick_count

    assert TICK_TAUS == 0.2
    assert tick_count(1.0, 0.1) == 50 and tick_count(1.01, 0.1) == 51
    assert tick_count(1e-9, 0.1) == 1 and tick_count(5.0, math.inf) == 1
    assert tick_count(1.0, 0.1, taus=0.1) == 100


def _sliding_speed(field, friction=None, fences=(), boundary="wall"):
    """Steady speed (m/s) along the bottom of microcilia of a 1 mm chip resting on it
    (or on a fence along it) under ``field``."""
    chip = load_part("chip_1x1mm")
    dyn = load_device("microcilia").dynamics
    kw = {} if friction is None else {"friction": friction}
    tau = characteristic_time(field, chip, dyn)
    world = ContactWorld([chip], [[-6e-3, WS.ymin + 0.6e-3, 0.0]], WS, boundary, dyn,
                         fences=fences, **kw)
    for _ in range(30):
        world.advance(field, TICK_TAUS * tau)
    x0, t0 = world.centroids()[0, 0], world.time
    for _ in range(20):
        world.advance(field, TICK_TAUS * tau)
    return (world.centroids()[0, 0] - x0) / (world.time - t0)


#: What the contact engine still gets wrong (kept as a failing check until it is fixed).
CREEP = ("known fault: the engine imposes the free velocity once per tick and Chipmunk "
         "moves bodies before it solves, so every tick's first sub-step carries a part "
         "along a wall unconstrained: it creeps by about 1/n of its free tangential "
         "motion whatever the friction (measured: 0.9 % of the free speed pressed almost "
         "straight into the rim; 8 % at mu = 1 and 45 deg, where it should stick)")


@pytest.mark.xfail(strict=True, reason=CREEP)
@pytest.mark.parametrize("friction", [None, 0.5])
def test_a_part_pushed_slantwise_into_the_rim_slides_as_coulomb_friction_says(friction):
    """Coulomb's law in the first-order model: pushed into the rim at an angle ``a`` from
    its normal, a part slides at its free speed times ``sin a - mu cos a`` when that is
    positive and sticks otherwise, with ``mu`` the world's friction (the default, and
    0.5).  Chipmunk multiplies its two shapes' coefficients; a world that handed each
    the coefficient itself would slide at ``mu ** 2``."""
    mu = FRICTION if friction is None else friction
    free = _sliding_speed(Constant((1.0, 0.0)), boundary="open")
    for deg in (10, 20, 30, 45, 60):
        a = math.radians(deg)
        got = _sliding_speed(Constant((math.sin(a), -math.cos(a))), friction)
        want = free * max(0.0, math.sin(a) - mu * math.cos(a))
        assert got == pytest.approx(want, rel=0.01, abs=1e-3 * free), (deg, got, want)


def test_a_fence_is_frictionless():
    """Along a fence (a smooth rail) a part slides at its free tangential speed."""
    fence = [((WS.xmin, WS.ymin + 0.05e-3), (WS.xmax, WS.ymin + 0.05e-3))]
    free = _sliding_speed(Constant((1.0, 0.0)), boundary="open")
    a = math.radians(30)
    got = _sliding_speed(Constant((math.sin(a), -math.cos(a))), fences=fence)
    assert got == pytest.approx(free * math.sin(a), rel=0.01)


def test_a_bad_friction_coefficient_is_refused_by_name():
    for bad in (-0.1, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="friction must be"):
            ContactWorld([load_part("square")], [[0.0, 0.0, 0.0]], WS, friction=bad)
