"""The seeded 20-drop singulation test of the library's 4 x 2 mm die on microcilia: the
measured capacity holds in every drop, and one part more does not (with contacts).

The plan is the one ``pff batch chip_4x2mm --seed 3`` makes (the golden batch case), and
both run on one xdist worker: the capacity search (about 20 s) is made once and read
from the run's cache by the other."""

import pytest

from pff_ros.core.devices import load_device
from pff_ros.core.geometry.library import load_part
from pff_ros.core.planning.batch import CAPACITY_DROPS, plan_batch
from pff_ros.core.planning.planner import PlanOptions, plan_for_cells
from pff_ros.core.run.batches import run_drops

#: the golden batch case's seed (test_golden_outputs.py) and the group the two share
SEED, GROUP = 3, "die_capacity_seed3"
pytestmark = [pytest.mark.slow, pytest.mark.xdist_group(GROUP)]


@pytest.fixture(scope="module")
def die_plan():
    part, dev = load_part("chip_4x2mm"), load_device("microcilia")
    opts = PlanOptions(seed=SEED)
    return plan_batch(part, dev, plan_for_cells(part, dev, opts), opts)


def test_seeded_20_drop_singulation_up_to_the_capacity(die_plan):
    """For N = the capacity (at least 14 of the 16 cells), every one of the 20 seeded
    drops ends with every die singulated (one per cell) and oriented, and no two dies
    ever overlap by 1 %;
    one part more and some drop leaves two dies sharing a cell or between cells."""
    n = die_plan.capacity
    assert 14 <= n < die_plan.cells  # issue 25: at least 14 of the 16 cells filled
    for seed, out in enumerate(run_drops(die_plan, n, range(CAPACITY_DROPS))):
        assert out.oriented.all(), (seed, out.summary())
        assert len(set(out.cell.tolist())) == n and (out.cell >= 0).all()  # one per cell
        assert out.max_overlap < 0.01
    more = run_drops(die_plan, n + 1, range(CAPACITY_DROPS))
    missed = [out for out in more if not out.oriented.all()]
    assert missed, (f"all {CAPACITY_DROPS} drops of {n + 1} parts succeeded: the capacity "
                    "is not tight")
    for out in missed:  # every miss explained
        assert (out.jammed | out.between).sum() == (~out.oriented).sum()
