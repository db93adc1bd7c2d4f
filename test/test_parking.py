"""Parked layouts (issue 25): orient in the inlet cell, carry by a moving trap, park in
slots fitted to the oriented footprint - the layout's geometry against pixel occupancy
worked out here, the slot trap against symmetry, and runs with contacts."""

import math

import numpy as np
import pytest
import shapely

from pff_ros.core.devices import load_device
from pff_ros.core.geometry.library import load_part
from pff_ros.core.planning.parking import path_conflicts, plan_parking, slot_order
from pff_ros.core.planning.plan_context import PlanningError
from pff_ros.core.planning.planner import plan_for_cells
from pff_ros.core.run.parking import Slot, inlet_arrivals, run_parking, trap_pixels

DEV = load_device("microcilia")
DIE = load_part("chip_4x2mm")
INLET = Slot((12, 16), (0, 4))


@pytest.fixture(scope="module")
def die_layout():
    return plan_parking(DIE, DEV, plan_for_cells(DIE, DEV))


def _occupancy(slots):
    """Pixel owner grid: -1 free, else the index of the slot covering the pixel."""
    own = -np.ones((DEV.rows, DEV.cols), dtype=int)
    for k, s in enumerate(slots):
        assert np.all(own[s.pixels()] == -1), f"slot {k} overlaps another"
        own[s.pixels()] = k
    return own


def test_slots_tile_the_device_and_each_path_crosses_only_free_pixels():
    slots, paths = slot_order(DEV.rows, DEV.cols, (4, 2), INLET)
    own = _occupancy(slots)  # disjoint, on the grid
    inlet = np.zeros((DEV.rows, DEV.cols), dtype=bool)
    inlet[INLET.pixels()] = True
    # every slot outside the inlet, but the last, which the last part fills
    assert all(not inlet[s.pixels()].any() for s in slots[:-1])
    assert inlet[slots[-1].pixels()].all()
    # 16 x 16 pixels in slots of 4 x 2: 32, less the two inside the inlet, plus the last
    assert len(slots) == 32 - 2 + 1
    for k, (s, nodes) in enumerate(zip(slots, paths)):
        # one pixel at a time from the inlet's centre to the slot's
        steps = np.diff(np.array([INLET.vertex] + nodes), axis=0)
        assert np.all(np.abs(steps).sum(axis=1) == 1)
        assert nodes[-1] == s.vertex
        for vx, vy in nodes:  # the moving trap's 4 x 2 window: no pixel of a filled slot
            window = own[max(vy - 1, 0):vy + 1, max(vx - 2, 0):vx + 2]
            assert np.all((window == -1) | (window >= k)), (k, (vx, vy))
    assert path_conflicts(slots, paths, (2, 1)) == []
    # a fill order that breaks the rule is caught: the last two slots swapped
    swapped = slots[:-3] + [slots[-2], slots[-3], slots[-1]]
    p2 = paths[:-3] + [paths[-2], paths[-3], paths[-1]]
    assert path_conflicts(swapped, p2, (2, 1))


def test_a_slot_too_tall_for_the_inlet_is_refused():
    with pytest.raises(PlanningError, match="no row inside the inlet"):
        slot_order(DEV.rows, DEV.cols, (4, 6), INLET)


def test_the_slot_trap_holds_a_centred_part_and_pulls_an_offset_one_back():
    """By the window's mirror symmetries a centred, axis-aligned die feels no force and no
    moment; displaced, the force points back to the node."""
    from pff_ros.core.fields.grid import GridField

    node = (6, 9)
    grid = GridField(DEV.origin, DEV.pitch, trap_pixels((16, 16), node, (2, 1), 1.0))
    centre = np.asarray(DEV.origin) + np.asarray(node) * DEV.pitch
    at = DIE.pose_from_centroid(centre[None], np.zeros(1))
    w = grid.lift(DIE, at)
    assert np.allclose(w.force, 0.0, atol=1e-15) and abs(w.moment[0]) < 1e-18
    for d in ([0.4e-3, 0], [0, -0.3e-3], [-0.5e-3, 0.2e-3]):
        w = grid.lift(DIE, DIE.pose_from_centroid((centre + d)[None], np.zeros(1)))
        assert float(w.force[0] @ np.asarray(d)) < 0.0
    # turned a little, the moment turns it back (its long axis along the slot)
    for th in (0.05, -0.05):
        w = grid.lift(DIE, DIE.pose_from_centroid(centre[None], np.array([th])))
        assert w.moment[0] * th < 0.0


@pytest.mark.slow
def test_the_layout_packs_more_oriented_dies_than_the_trap_array_has_cells(die_layout):
    lay = die_layout
    assert lay.capacity == 31 and lay.capacity > 16
    # slots fitted to the oriented footprint: the die along x in 4 x 2 pixels
    assert lay.slot_half == (2, 1)
    assert math.isclose(math.remainder(float(lay.oriented[2]), math.pi), 0.0, abs_tol=1e-3)
    assert math.isclose(lay.parts_per_mm2, 31 / 400.0)
    # the predicted poses: one per slot centre, none overlapping another
    geoms = [DIE.world_geometry(p) for p in lay.prediction.poses]
    assert sum(g.area for g in geoms) == pytest.approx(shapely.union_all(geoms).area)
    c = DIE.centroid_world(lay.prediction.poses)
    np.testing.assert_allclose(c, [lay.node(s.vertex) for s in lay.slots], atol=1e-6)
    # arrivals: the whole die inside the inlet cell, in any orientation
    arr = inlet_arrivals(lay, 200, np.random.default_rng(0))
    cell = shapely.box(*lay.node((0, 12)), *lay.node((4, 16)))
    assert all(cell.buffer(1e-12).contains(DIE.world_geometry(p)) for p in arr)
    assert np.ptp(np.mod(arr[:, 2], 2 * math.pi)) > 5.0


@pytest.mark.slow
def test_dies_handed_to_the_inlet_one_after_another_all_end_parked_and_oriented(die_layout):
    """With contacts, two seeded arrival sequences of 8 dies: each ends in its own slot
    at the oriented angle, and the parked dies stay put while the next ones pass."""
    n = 8
    outs = run_parking(die_layout, n, [0, 1])
    for out in outs:
        assert out.parked.all(), out.summary()
        assert out.max_overlap < 0.01
        c = DIE.centroid_world(out.final)
        want = [die_layout.node(s.vertex) for s in die_layout.slots[:n]]
        assert np.abs(c - want).max() <= die_layout.prediction.position_tol
    with pytest.raises(ValueError, match="from 1 to the 31 slots"):
        run_parking(die_layout, 32, [0])
