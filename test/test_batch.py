"""Batches: the trap array, parallel orienting in every cell, the singulation capacity
(the seeded 20-drop test) and the continuous feeder, all with contact physics."""

import math

import numpy as np
import pytest

from pff_ros.core.devices import load_device
from pff_ros.core.devices.compiler import compile_field
from pff_ros.core.fields.field_json import field_from_json
from pff_ros.core.fields.fields import CoarseRadial, Squeeze
from pff_ros.core.fields.layouts import Tiled
from pff_ros.core.geometry.library import load_part
from pff_ros.core.planning.batch import plan_batch, plan_feeder, plan_trap_array
from pff_ros.core.planning.plan_context import PlanningError
from pff_ros.core.planning.planner import plan_for_cells
from pff_ros.core.run.batches import batch_plan_from_strategy, check_capacity, run_feeder
from pff_ros.core.run.strategy import Strategy

DEV = load_device("microcilia")
DIE = load_part("chip_4x2mm")


@pytest.fixture(scope="module")
def die_plan():
    return plan_batch(DIE, DEV, plan_for_cells(DIE, DEV), capacity=False)


def test_trap_array_cells_fit_a_turning_part_on_pixel_corners():
    trap = plan_trap_array(DIE, DEV)
    cell = trap.field.cell
    assert np.all(cell >= 2 * DIE.mass.radius * 1.05)  # the die turns inside its cell
    assert np.all(cell - DEV.pitch * trap.cell_pixels == 0)  # whole pixels
    assert trap.cells == 16 and (trap.field.rows, trap.field.cols) == (4, 4)
    # every sink is a pixel corner, so every line of the field runs along pixel edges
    k = (trap.centres - DEV.origin) / DEV.pitch
    np.testing.assert_allclose(k, np.round(k), atol=1e-9)
    with pytest.raises(PlanningError, match="per-pixel control; m_chip_gen1 is row-controlled"):
        plan_trap_array(DIE, load_device("m_chip_gen1"))


def test_tiled_field_is_the_cell_field_about_each_centre_and_round_trips():
    base = Squeeze(0.3, (0.0, 0.0), 1.0) + CoarseRadial((0.0, 0.0), 0.5)
    tiled = Tiled(base, (-0.01, -0.01), (0.005, 0.004), (5, 4))
    rng = np.random.default_rng(1)
    pts = rng.uniform([-0.01, -0.01], [0.01, 0.01], (500, 2))
    cells = tiled.cell_of(pts)
    centres = tiled.centres()
    expect = np.array([base((p - centres[c])[None])[0] for p, c in zip(pts, cells)])
    np.testing.assert_allclose(tiled(pts), expect)
    assert np.all(tiled(np.array([[0.02, 0.0], [0.0, -0.5]])) == 0.0)  # nothing outside the cells
    again = field_from_json(tiled.to_json())
    np.testing.assert_allclose(again(pts), tiled(pts))
    with pytest.raises(ValueError, match=r"field.shape\[0\]: expected a whole number"):
        field_from_json(dict(tiled.to_json(), shape=[2.5, 3]))


@pytest.mark.slow
def test_batch_strategy_compiles_exactly_and_predicts_one_pose_per_cell(die_plan):
    s = die_plan.strategy
    assert s.family == "batch" and s.metadata["cells"] == 16
    for step in s.steps:
        assert compile_field(step.field, DEV).exact
    assert len(s.predicted.poses) == 16
    # each cell's predicted pose is the single-part prediction moved to the cell centre
    single = die_plan.single.predicted.poses[0]
    cents = DIE.centroid_world(s.predicted.poses)
    np.testing.assert_allclose(
        cents - DIE.centroid_world(single[None]), die_plan.trap.centres, atol=1e-12
    )
    back = batch_plan_from_strategy(Strategy.loads(s.dumps()))
    assert back.cells == 16 and back.capacity is None


@pytest.mark.slow
def test_more_parts_than_cells_is_refused_with_the_capacity(die_plan):
    die_plan.capacity = 6  # as measured (test_batch_singulation measures it)
    with pytest.raises(ValueError, match=r"17 parts are more than the 16 cells .* capacity 6"):
        check_capacity(die_plan, 17)
    with pytest.raises(ValueError, match="whole number"):
        check_capacity(die_plan, 0)


@pytest.mark.slow
def test_feeder_delivers_at_least_20_parts_all_in_one_orientation():
    fp = plan_feeder(DIE, DEV)
    out = run_feeder(fp, rate_per_min=30.0, duration=90.0, seed=3)
    assert out.delivered >= 20
    assert out.oriented == out.delivered  # modulo the die's half-turn symmetry
    assert out.jammed == 0 and out.max_overlap < 0.01
    assert out.throughput_per_min == pytest.approx(60.0 * out.delivered / 90.0)
    # the outlet orientation is the single-part model's: the die's long side along the lane
    assert min(fp.orientation, math.pi - fp.orientation) < 0.05


def test_the_cells_turning_field_is_binary_and_turns_an_axis_aligned_die_as_in_closed_form():
    """The turning field (a squeeze onto each cell's vertical line plus a shear) is
    realised exactly by binary actuators, and on a die centred in a cell along the x
    axis it gives no net force and the shear's moment, -f h w^2 / 4 (w = 4 mm along x,
    h = 2 mm): the squeeze gives a rectangle lying along the axes no moment, which is
    why the trap's axis-aligned rest needs the shear to leave it."""
    from pff_ros.core.devices.compiler import realise_exactly, single_command
    from pff_ros.core.planning.batch import shear_cells

    trap = plan_trap_array(DIE, DEV)
    f = DEV.force_per_area
    _, (real,) = realise_exactly(single_command(DEV), [shear_cells(trap, f)])
    assert set(np.unique(np.round(real.forces / f, 12))) <= {-1.0, 0.0, 1.0}
    centre = trap.centres[5]
    pose = DIE.pose_from_centroid(centre[None, :], np.array([0.0]))
    w = real.lift(DIE, pose)
    np.testing.assert_allclose(w.force, 0.0, atol=1e-12 * f)
    assert w.moment[0] == pytest.approx(-f * 2e-3 * (4e-3) ** 2 / 4, rel=1e-9)


@pytest.mark.slow
def test_the_turn_leaves_the_traps_rest_orientations_clear_of_the_first_squeezes_unstable(
        die_plan):
    """The trap rests the die along the axes; the single strategy's first squeeze is
    onto the x axis, unstable with the die across it (90 deg).  After the turn step of
    the batch plan, a die started at each rest orientation at a sink lies at least
    ``ENTRY_MARGIN`` from 90 deg (mod 180), by simulation of the realised turn step."""
    from pff_ros.core.physics.dynamics import simulate
    from pff_ros.core.planning.batch import ENTRY_MARGIN

    s = die_plan.strategy
    first = die_plan.single.steps[0].field
    assert isinstance(first, Squeeze) and first.angle == 0.0
    turn = next(i for i, n in enumerate(die_plan.notes) if n.startswith("turn:"))
    assert turn
    k = 1 + 4  # the trap, then one singulation round of four steps
    assert s.steps[k].field.to_json()["field"]["type"] == "sum"
    rest = np.radians([0.0, 90.0, 180.0, 270.0])
    starts = DIE.pose_from_centroid(np.repeat(die_plan.trap.centres[:1], 4, axis=0), rest)
    out = simulate(die_plan.realised[k], DIE, starts, s.steps[k].duration, DEV.dynamics,
                   stop_when_settled=False).final
    gap = np.abs(np.mod(out[:, 2] - math.pi / 2 + math.pi / 2, math.pi) - math.pi / 2)
    assert np.all(gap >= ENTRY_MARGIN - 1e-9), np.degrees(out[:, 2])


@pytest.mark.slow
def test_a_capacity_check_in_groups_answers_as_all_drops_at_once_and_stops_at_a_failure(
        die_plan, monkeypatch):
    """16 dies in 16 cells jam in some drops: the grouped check gives the answer of all
    six drops run at once, and runs no drop after the first group with a failure."""
    from pff_ros.core.planning import batch as batch_mod
    from pff_ros.core.run.batches import run_drops

    seeds = range(6)
    each = [bool(o.oriented.all()) for o in run_drops(die_plan, 16, seeds)]
    assert not all(each)  # the case that matters: some drop fails
    ran = []

    def counting(plan, n, which):
        ran.extend(which)
        return run_drops(plan, n, which)

    monkeypatch.setattr(batch_mod, "run_drops", counting)
    groups = (2, 2)
    assert batch_mod._every_drop_passes(die_plan, 16, len(seeds), groups) == all(each)
    first_bad = each.index(False)
    ends = np.cumsum(groups + (len(seeds),))
    assert len(ran) == min(int(ends[np.searchsorted(ends, first_bad + 1)]), len(seeds))
    ran.clear()
    assert batch_mod._every_drop_passes(die_plan, 8, 4, groups) is True
    assert ran == [0, 1, 2, 3]  # a passing count runs every drop once
