"""Choosing the batch layout (issue 25): the trap array or the row packing, whichever
holds more parts, in the planner's batch family, ``pff batch`` and over ROS; and the
capacity search that decides it - screened on the first drops, its drops split over
workers - giving the answer of the plain search."""

import json
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest
from runpff import pff

from pff_ros.core.devices import load_device
from pff_ros.core.geometry.library import load_part
from pff_ros.core.planning import batch_layout
from pff_ros.core.planning.batch import measured_capacity, plan_batch, seeds_pass
from pff_ros.core.planning.batch_layout import plan_batch_layout
from pff_ros.core.planning.planner import PlanOptions, plan_for_cells
from pff_ros.core.planning.row_packing import plan_row_packing
from pff_ros.core.run.batches import BatchPlan
from pff_ros.core.run.row_packing import RowPacking, row_packing_from_strategy
from pff_ros.core.run.strategy import Strategy

CHIP = load_part("chip_1x1mm")
DEV = load_device("microcilia")


@pytest.fixture(scope="module")
def packing():
    return plan_row_packing(CHIP, DEV)


@pytest.fixture(scope="module")
def chip_single():
    return plan_for_cells(CHIP, DEV, PlanOptions())


def _fresh_cache(monkeypatch, tmp_path, name):
    path = tmp_path / name
    monkeypatch.setenv("PFF_CACHE_DIR", str(path))
    return path


def _cache(plan, places, capacity):
    """Put ``capacity`` in the capacity cache for ``plan``, through the search itself
    (every drop of up to ``capacity`` parts passes, of more none)."""
    assert measured_capacity(plan, places, lambda n, seeds: n <= capacity) == capacity


@pytest.mark.parametrize("bad_seeds", [{0}, {5}, {19}, set(range(20))])
@pytest.mark.parametrize("threshold", [0, 1, 57, 143, 144])
def test_the_screened_search_answers_as_the_plain_one(packing, monkeypatch, tmp_path,
                                                      threshold, bad_seeds):
    """Drops whose outcome is known: every drop of up to ``threshold`` parts passes, of
    more the drops of ``bad_seeds`` fail.  Screened on 2 drops or not, the search answers
    ``threshold``, the answer's drops were all run, and a count above it was found to
    fail; where the first drop fails, the screened search runs fewer part-drops."""
    runs = {}

    def passes(n, seeds):
        runs.setdefault(mode, []).extend((n, s) for s in seeds)
        return all(n <= threshold or s not in bad_seeds for s in seeds)

    answers = {}
    for mode, screen in (("plain", 0), ("screened", 2)):
        _fresh_cache(monkeypatch, tmp_path, mode)
        answers[mode] = measured_capacity(packing, 144, passes, screen=screen)
        ran = runs[mode]
        assert len(ran) == len(set(ran)), mode  # no drop run twice
        if threshold:
            assert {s for n, s in ran if n == threshold} == set(range(20)), mode
        if threshold < 144:
            above = [(n, s) for n, s in ran if n == threshold + 1]
            assert any(s in bad_seeds for _, s in above), mode
    assert answers == {"plain": threshold, "screened": threshold}
    if 0 in bad_seeds and 0 < threshold < 144:
        def cost(mode):
            return sum(n for n, _ in runs[mode])

        assert cost("screened") < cost("plain")


def test_drops_split_over_workers_give_the_answer_of_all_at_once():
    """Seeds split into one run of consecutive seeds per worker: every seed runs once,
    and the answer is that of all of them at once, a failing seed in any run."""
    calls = []

    def passes(n, seeds):
        calls.append(list(seeds))
        return all(s != bad for s in seeds)

    with ThreadPoolExecutor(2) as pool:
        for bad in (-1, 3, 17):
            calls.clear()
            assert seeds_pass(passes, 5, range(2, 18), pool, workers=2) == (bad == -1)
            assert len(calls) == 2 and sorted(sum(calls, [])) == list(range(2, 18))
            assert all(c == list(range(c[0], c[-1] + 1)) for c in calls)  # consecutive
            calls.clear()
            assert seeds_pass(passes, 5, range(2, 18)) == (bad == -1)  # at once, here
            assert calls == [list(range(2, 18))]


def test_a_row_packing_reads_back_from_its_json(packing):
    """The strategy JSON holds the slots (``metadata.layout``): read back, the plan has
    the same slot centres, the same realised forces and the same predicted poses."""
    back = row_packing_from_strategy(Strategy.from_json(json.loads(packing.strategy.dumps())))
    assert back.slots == packing.slots == 144
    np.testing.assert_allclose(back.slot_centres(), packing.slot_centres(), rtol=0, atol=1e-15)
    for a, b in zip(back.realised, packing.realised):
        assert np.array_equal(a.forces, b.forces)
    np.testing.assert_allclose(back.strategy.predicted.poses, packing.strategy.predicted.poses)
    other = Strategy.from_json(json.loads(packing.strategy.dumps()))
    other.family = "squeeze"
    with pytest.raises(ValueError, match="not a row packing strategy"):
        row_packing_from_strategy(other)


@pytest.mark.slow
def test_the_die_gets_the_trap_array_and_is_told_why(monkeypatch, tmp_path):
    """A 4 x 2 mm die has 2-fold symmetry: no row packing, the trap array, as
    ``plan_batch`` plans it alone."""
    _fresh_cache(monkeypatch, tmp_path, "die")
    die = load_part("chip_4x2mm")
    single = plan_for_cells(die, DEV, PlanOptions())
    layout = plan_batch_layout(die, DEV, lambda p, d, o: single, capacity="cached")
    assert isinstance(layout.plan, BatchPlan) and layout.other is None
    assert "4-fold" in layout.choice[0] and "2-fold" in layout.choice[0]
    alone = plan_batch(die, DEV, single, PlanOptions(), capacity="cached")
    assert layout.plan.strategy.to_json() == alone.strategy.to_json()


@pytest.mark.slow
def test_the_chip_gets_the_layout_that_holds_more(packing, chip_single, monkeypatch,
                                                  tmp_path):
    """The 1 mm chip, from what the cache holds: nothing measured - the trap array, saying
    the row packing's capacity is not measured; the row packing's capacity alone - the row
    packing; a trap array's capacity above it - the trap array; equal - the row packing
    (two steps)."""
    _fresh_cache(monkeypatch, tmp_path, "chip")

    def choose():
        return plan_batch_layout(CHIP, DEV, lambda p, d, o: chip_single, capacity="cached")

    first = choose()
    assert isinstance(first.plan, BatchPlan) and "not measured yet" in first.choice[0]
    _cache(packing, packing.slots, 50)
    got = choose()
    assert isinstance(got.plan, RowPacking) and got.plan.capacity == 50
    assert got.plan.strategy.metadata["capacity"] == 50
    assert got.choice == ["row packing: capacity 50 against the trap array's not measured"]
    trap = plan_batch(CHIP, DEV, chip_single, PlanOptions(), capacity=False)
    _cache(trap, trap.cells, 51)
    got = choose()
    assert isinstance(got.plan, BatchPlan) and got.plan.capacity == 51
    assert got.choice == ["trap array: capacity 51 against the row packing's 50"]
    monkeypatch.setenv("PFF_CACHE_DIR", str(tmp_path / "tie"))
    _cache(packing, packing.slots, 50)
    _cache(trap, trap.cells, 50)
    assert isinstance(choose().plan, RowPacking)


@pytest.mark.slow
def test_measuring_runs_only_what_the_choice_needs(packing, chip_single, monkeypatch,
                                                   tmp_path):
    """Measuring: the row packing's capacity first; then one drop of one part more on the
    trap array; its capacity only when it holds that drop.  A failed drop is cached: the
    next choice runs nothing."""
    asked = []

    def holds(trap, n):
        asked.append(n)
        return verdict

    def trap_capacity(trap, **kwargs):
        asked.append("search")
        return 55

    monkeypatch.setattr(batch_layout, "_trap_holds", holds)
    monkeypatch.setattr(batch_layout, "singulation_capacity", trap_capacity)
    for verdict, want, searched in ((False, RowPacking, False), (True, BatchPlan, True)):
        _fresh_cache(monkeypatch, tmp_path, f"measure_{verdict}")
        _cache(packing, packing.slots, 50)
        asked.clear()
        got = plan_batch_layout(CHIP, DEV, lambda p, d, o: chip_single)
        assert isinstance(got.plan, want) and asked[0] == 51
        assert ("search" in asked) == searched
        if not verdict:
            assert got.choice == ["row packing: capacity 50; the trap array's 64 cells left "
                                  "parts of a drop of 51 (seed 0) unsingulated"]
            asked.clear()
            again = plan_batch_layout(CHIP, DEV, lambda p, d, o: chip_single)
            assert isinstance(again.plan, RowPacking) and asked == []
            assert again.choice == got.choice
            cached = plan_batch_layout(CHIP, DEV, lambda p, d, o: chip_single,
                                       capacity="cached")
            assert cached.choice == got.choice and asked == []
    assert got.choice == ["trap array: capacity 55 against the row packing's 50"]
    assert got.plan.strategy.metadata["capacity"] == 55


@pytest.mark.slow
def test_pff_batch_packs_chips_when_the_row_packing_holds_more(packing, monkeypatch,
                                                               tmp_path):
    """``pff batch`` on the 1 mm chip with the row packing's capacity in the cache: one
    real drop of one chip more on the trap array fails, so it packs; every chip ends in
    a slot of its own at the slot's pose, the JSON keys as for a trap array."""
    _fresh_cache(monkeypatch, tmp_path, "cli")
    _cache(packing, packing.slots, 50)
    proc = pff("batch", "chip_1x1mm", "--parts", "16", "--seed", "4", "--json", "--jobs", "1")
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)
    assert sorted(out) == sorted(["part", "device", "parts", "cells", "final", "oriented",
                                  "max_overlap_m2", "strategy"])
    assert out["strategy"]["family"] == "row_packing" and out["cells"] == 144
    assert out["parts"] == 16 and all(out["oriented"])
    slots = packing.slot_of(CHIP.centroid_world(np.array(out["final"])))
    assert (slots >= 0).all() and len(set(slots.tolist())) == 16
    text = pff("batch", "chip_1x1mm", "--parts", "1", "--seed", "4", "--jobs", "1").stdout
    assert "layout: row packing: capacity 50; the trap array's 64 cells left parts of a " \
        "drop of 51 (seed 0) unsingulated" in text  # the failed drop, from the cache


@pytest.mark.slow
@pytest.mark.ros
def test_the_planner_node_packs_chips_over_dds(packing, monkeypatch, tmp_path):
    """Over ROS: the planner node's batch family chooses the row packing from the cache,
    the compiler streams its two steps, the array simulates 12 chips with contacts, and
    each ends at a slot of its own.  The cache is a folder of this test's own, which the
    planner's plan worker inherits (the run's shared cache is left alone: other workers'
    tests read and write it meanwhile)."""
    from pff_ros.nodes.bringup import Bringup

    _fresh_cache(monkeypatch, tmp_path, "dds")
    _cache(packing, packing.slots, 50)
    with Bringup(part="chip_1x1mm", parts=12, seed=2, time_scale=20.0,
                 family="batch") as b:
        strategy, starts, final, trajectory = b.run_once()
    assert strategy.family == "row_packing"
    assert strategy.metadata["notes"][0].startswith("layout: row packing: capacity 50")
    assert strategy.predicted.within(CHIP, final).all()
    slots = packing.slot_of(CHIP.centroid_world(final))
    assert (slots >= 0).all() and len(set(slots.tolist())) == 12


@pytest.mark.slow
@pytest.mark.ros
@pytest.mark.xdist_group("plate_6x3_capacity")  # with test_cli_batch: one search for both
def test_pff_bringup_measures_the_capacity_the_planner_node_reads(tmp_path, monkeypatch):
    """``pff_bringup``'s batch measures the capacity first, planned with the planner
    node's own default parameters and the run's seed: the node then finds it in the
    cache and its strategy states it (a 6 x 3 mm plate, four cells, a quick search).
    ``pff batch`` plans the same strategy for that seed (test_cli_batch), so the run's
    cache holds it once for both."""
    from pff_ros.nodes.bringup import Bringup, capacity_lines, measure_batch_capacity

    path = tmp_path / "plate_6x3.json"
    path.write_text(json.dumps({"polygons": [[[-0.003, -0.0015], [0.003, -0.0015],
                                              [0.003, 0.0015], [-0.003, 0.0015]]]}))
    monkeypatch.setenv("PFF_PART_DIRS", str(tmp_path))
    layout = measure_batch_capacity(load_part(str(path)), DEV, seed=1)
    assert isinstance(layout.plan, BatchPlan) and layout.plan.capacity is not None
    with Bringup(part=str(path), parts=2, seed=1, time_scale=20.0, family="batch") as b:
        strategy, starts, final, trajectory = b.run_once()
    assert strategy.metadata["capacity"] == layout.plan.capacity
    assert capacity_lines(strategy, 2)[0].startswith(f"capacity {layout.plan.capacity} parts")
    assert strategy.predicted.within(strategy.part, final).all()
