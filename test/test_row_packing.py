"""Row packing of 1 mm chips on microcilia (issue 25): squeezed onto lines, then pushed
along them against the rim, random drops end one part per slot."""

import dataclasses
import json
import math

import numpy as np
import pytest
import shapely
from runpff import pff

from pff_ros.core.devices import load_device
from pff_ros.core.geometry.library import load_part
from pff_ros.core.physics.contact import SKIN
from pff_ros.core.planning.row_packing import packing_capacity, plan_row_packing
from pff_ros.core.run.row_packing import run_row_packing

CHIP = load_part("chip_1x1mm")
DEV = load_device("microcilia")


PACK_KEYS = ["part", "device", "slots", "lines_y", "slot_pitch_m", "capacity", "parts",
             "final", "slot", "packed", "max_overlap", "time_s", "notes", "strategy"]


@pytest.fixture(scope="module")
def plan():
    return plan_row_packing(CHIP, DEV)


def test_slots_fill_each_half_line_from_its_rim_without_overlap(plan):
    """8 lines (16 pixel rows, one line per 2), and on each half of a line as many 1 mm
    slots as fit in 10 mm at a pitch of the chip's width and two contact skins: 9."""
    width = 1e-3
    pitch = width + 2 * SKIN * CHIP.mass.radius
    per_side = math.floor((DEV.cols * DEV.pitch[0] / 2 - width) / pitch) + 1
    assert (plan.slots_per_side, len(plan.lines_y)) == (per_side, DEV.rows // 2) == (9, 8)
    assert plan.slots == 144 == len(plan.strategy.predicted.poses)
    # the lines lie on pixel edges, midway between two pixel rows
    rows_below = (plan.lines_y - DEV.origin[1]) / DEV.pitch[1]
    np.testing.assert_allclose(rows_below, 2 * np.arange(8) + 1, atol=1e-9)
    shapes = [CHIP.world_geometry(p) for p in plan.strategy.predicted.poses]
    union = shapely.union_all(shapes)
    assert union.area == pytest.approx(sum(s.area for s in shapes), rel=1e-9)  # disjoint
    device = shapely.box(*DEV.origin, *(DEV.origin + [DEV.cols, DEV.rows] * DEV.pitch))
    assert device.contains(union)
    # the first slot of each half touches its rim, but for one skin; mirror images
    skin = SKIN * CHIP.mass.radius
    per_line = plan.slots_per_line
    np.testing.assert_allclose([s.bounds[0] for s in shapes[::per_line]],
                               DEV.origin[0] + skin, atol=1e-12)
    np.testing.assert_allclose([s.bounds[2] for s in shapes[per_side::per_line]],
                               DEV.origin[0] + DEV.cols * DEV.pitch[0] - skin, atol=1e-12)
    c = plan.slot_centres()
    np.testing.assert_allclose(c[per_side:per_line, 0], -c[:per_side, 0], atol=1e-12)


def test_the_device_realises_the_squeeze_onto_the_lines_and_the_push_exactly(plan):
    """Step 1: each pixel pushes towards the nearest line, along y only; step 2 adds a
    push towards the nearer rim: pixel forces (-m, +-m) on the left half, (+m, +-m) on
    the right."""
    m = DEV.force_per_area
    centres = DEV.origin + (np.stack(np.meshgrid(np.arange(16), np.arange(16)), -1) + 0.5) \
        * DEV.pitch
    row = np.arange(16)[:, None] * np.ones(16)
    toward_line = np.where(row % 2 == 0, m, -m)  # below a line: +y, above: -y
    squeeze, push = (f(centres) for f in plan.realised)
    np.testing.assert_array_equal(squeeze[..., 0], 0.0)
    np.testing.assert_array_equal(squeeze[..., 1], toward_line)
    col = np.ones(16)[:, None] * np.arange(16)
    np.testing.assert_array_equal(push[..., 0], np.where(col < 8, -m, m))
    np.testing.assert_array_equal(push[..., 1], toward_line)


def test_what_row_packing_cannot_plan_is_refused_by_name():
    with pytest.raises(ValueError, match="4-fold symmetry.*triangle has 1-fold"):
        plan_row_packing(load_part("triangle"), DEV)
    with pytest.raises(ValueError, match="pixel-controlled array with a rim; ideal is"):
        plan_row_packing(CHIP, "ideal")
    with pytest.raises(ValueError, match="line_pixels must be an even whole number"):
        plan_row_packing(CHIP, DEV, line_pixels=3)
    with pytest.raises(ValueError, match="not less than the 2.50 mm between lines"):
        plan_row_packing(load_part("die_3x3mm"), DEV)
    with pytest.raises(ValueError, match="from 1 to the 144 slots"):
        run_row_packing(plan_row_packing(CHIP, DEV), 153, [0])


@pytest.mark.slow
def test_20_seeded_drops_of_48_chips_end_one_per_slot(plan):
    """Issue 25's figure for the 1 mm chip, with contacts: in every one of 20 seeded
    random drops all 48 chips end in slots of their own at the rim's orientation, every
    half line is filled from its rim without a gap, and no two chips ever overlap by
    1 %.  (The 20-drop capacity is 63: ``python -m benchmarks.bench_capacity``.)"""
    for seed, out in enumerate(run_row_packing(plan, 48, range(20))):
        assert out.packed.all(), (seed, out.summary())
        assert out.max_overlap < 0.01
        half, place = np.divmod(out.slot, plan.slots_per_side)
        for j in np.unique(half):
            assert sorted(place[half == j]) == list(range((half == j).sum())), (seed, j)


def test_the_capacity_search_finds_a_known_threshold_and_caches_it(plan, tmp_path,
                                                                      monkeypatch):
    """The search wired to drops whose outcome is known: every drop of up to 57 parts
    ends packed, of more some drop (seed 5) does not; the search answers 57, runs no
    drop twice for a count, and the answer is cached (the real 20-drop figure, 63, is in
    ``python -m benchmarks.bench_capacity``)."""
    from types import SimpleNamespace

    from pff_ros.core.run import row_packing as run_mod

    asked = []

    def drops(plan_, n, seeds):
        asked.extend((n, s) for s in seeds)
        return [SimpleNamespace(packed=np.array([n <= 57 or s != 5] * n)) for s in seeds]

    monkeypatch.setenv("PFF_CACHE_DIR", str(tmp_path))
    monkeypatch.setattr(run_mod, "run_row_packing", drops)
    assert packing_capacity(plan, cached_only=True) is None
    assert packing_capacity(plan) == 57
    assert len(asked) == len(set(asked))
    assert {s for n, s in asked if n == 57} == set(range(20))  # the answer passed all 20
    asked.clear()
    assert packing_capacity(plan) == 57 and not asked  # read from the cache


@pytest.mark.slow
def test_pack_json_contract_and_refusal(tmp_path):
    png = tmp_path / "pack.png"
    proc = pff("pack", "chip_1x1mm", "--parts", "12", "--seed", "3", "--json", "--plot",
               str(png))
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)
    assert list(out) == PACK_KEYS
    assert (out["slots"], out["parts"]) == (144, 12)
    assert out["capacity"] is None or 48 <= out["capacity"] < 144  # cached or not measured
    assert out["packed"] == [True] * 12 and len(set(out["slot"])) == 12
    assert out["strategy"]["family"] == "row_packing"
    assert len(out["strategy"]["predicted"]["poses"]) == 144 and out["time_s"] == 7.0
    final = np.array(out["final"])
    centres = plan_row_packing(CHIP, DEV).slot_centres()[out["slot"]]
    np.testing.assert_allclose(final[:, :2], centres, atol=0.15e-3)  # the chip's centroid
    assert png.stat().st_size > 10_000
    proc = pff("pack", "chip_1x1mm", "--parts", "145")
    assert proc.returncode == 2
    last = proc.stderr.strip().splitlines()[-1]
    assert "145 parts are more than the 144 slots of the row packing" in last
    assert "Traceback" not in proc.stderr
    proc = pff("pack", "triangle")
    assert proc.returncode == 2 and "4-fold symmetry" in proc.stderr


@pytest.mark.slow
def test_pushed_without_squeezing_first_some_chips_stack_across_a_line(plan):
    """The first step is needed: with only the push step (squeeze and push at once),
    some of the same drops leave chips stacked across a line at the rim."""
    push_only = dataclasses.replace(
        plan, realised=plan.realised[1:],
        strategy=dataclasses.replace(plan.strategy, steps=plan.strategy.steps[1:]))
    outs = run_row_packing(push_only, 48, range(1, 5))
    assert not all(o.packed.all() for o in outs)
