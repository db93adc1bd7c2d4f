"""`pff batch`, `pff feed` and `pff park`: JSON contracts (keep exactly), refusals,
pictures."""

import json

import numpy as np
import pytest
from runpff import pff

from pff_ros.core.physics.contact import max_overlap_fraction
from pff_ros.core.run.strategy import Strategy

pytestmark = pytest.mark.slow

BATCH_KEYS = [
    "part",
    "device",
    "parts",
    "cells",
    "final",
    "oriented",
    "max_overlap_m2",
    "strategy",
]
FEED_KEYS = [
    "part",
    "device",
    "entered",
    "delivered",
    "oriented",
    "jammed",
    "throughput_per_min",
    "field",
]
PARK_KEYS = [
    "part",
    "device",
    "slots",
    "slot_pixels",
    "inlet_pixels",
    "parts_per_mm2",
    "trap_cells",
    "orientation_deg",
    "move_duration_s",
    "total_time_s",
    "layout",
    "notes",
    "parts",
    "final",
    "parked",
    "max_overlap",
    "time_s",
]




@pytest.fixture(scope="module")
def plate(tmp_path_factory):
    """A 6 mm x 3 mm plate: four 7.5 mm cells on microcilia (a quick capacity search)."""
    path = tmp_path_factory.mktemp("parts") / "plate_6x3.json"
    path.write_text(
        json.dumps(
            {
                "polygons": [
                    [[-0.003, -0.0015], [0.003, -0.0015], [0.003, 0.0015], [-0.003, 0.0015]]
                ]
            }
        )
    )
    return str(path)


@pytest.mark.xdist_group("plate_6x3_capacity")  # the bringup test reads its capacity
def test_batch_json_contract(plate, tmp_path):
    png = tmp_path / "batch.png"
    proc = pff("batch", plate, "--parts", "2", "--seed", "1", "--json", "--plot", str(png))
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)
    assert list(out) == BATCH_KEYS
    assert out["parts"] == 2 and out["cells"] == 4 and out["device"] == "microcilia"
    s = Strategy.from_json(out["strategy"])
    assert s.family == "batch" and len(s.predicted.poses) == out["cells"]
    final = np.array(out["final"])
    assert final.shape == (2, 3) and out["oriented"] == [True, True]
    np.testing.assert_array_equal(s.predicted.within(s.part, final), out["oriented"])
    assert (
        isinstance(out["max_overlap_m2"], float)
        and out["max_overlap_m2"] < 0.01 * s.part.mass.area
    )
    assert max_overlap_fraction([s.part, s.part], final)[0] < 0.01
    assert png.stat().st_size > 10_000


@pytest.mark.xdist_group("plate_6x3_capacity")
def test_batch_refuses_more_parts_than_cells_in_one_line(plate):
    proc = pff("batch", plate, "--parts", "5", "--seed", "1")  # the plan (and capacity) above
    assert proc.returncode == 2
    # the refusal is one line, the last; before it, in a log, only progress lines
    *progress, last = proc.stderr.strip().splitlines()
    assert "5 parts are more than the 4 cells" in last and "capacity" in last
    assert all(line.startswith("batch: ") for line in progress), progress
    assert "Traceback" not in proc.stderr


def test_feed_json_contract(tmp_path):
    gif = tmp_path / "feed.gif"
    proc = pff(
        "feed",
        "chip_4x2mm",
        "--rate",
        "60",
        "--duration",
        "25",
        "--seed",
        "2",
        "--json",
        "--gif",
        str(gif),
    )
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)
    assert list(out) == FEED_KEYS
    assert out["entered"] >= out["delivered"] >= out["oriented"] >= 0
    assert out["delivered"] >= 10 and out["oriented"] == out["delivered"] and out["jammed"] == 0
    assert out["throughput_per_min"] == pytest.approx(60.0 * out["delivered"] / 25.0)
    assert out["field"]["type"] == "zoned"
    assert gif.stat().st_size > 10_000


@pytest.mark.xdist_group("plate_6x3_capacity")
def test_plot_run_and_animate_draw_a_batch_strategy(plate, tmp_path):
    strategy_file = tmp_path / "batch.json"
    proc = pff("batch", plate, "--parts", "1", "--seed", "1", "--output", str(strategy_file),
               "--json")  # seed 1: the plan (and the capacity, cached) of the tests above
    assert proc.returncode == 0, proc.stderr
    png, gif = tmp_path / "run.png", tmp_path / "run.gif"
    proc = pff("plot", "run", "--strategy", str(strategy_file), "--starts", "2",
               "--output", str(png), "--json")
    assert proc.returncode == 0, proc.stderr
    proc = pff("animate", str(strategy_file), "--starts", "2", "--frames", "8",
               "--output", str(gif), "--json")
    assert proc.returncode == 0, proc.stderr
    assert png.stat().st_size > 10_000 and gif.stat().st_size > 10_000


def test_park_json_contract_and_refusal(plate, tmp_path):
    """The 6 x 3 mm plate: slots of 6 x 4 pixels; two plates handed to the inlet end in
    the first two slots of the layout, at the parked angle, and the picture is drawn."""
    png = tmp_path / "park.png"
    proc = pff("park", plate, "--parts", "2", "--json", "--plot", str(png))
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)
    assert list(out) == PARK_KEYS
    assert out["slot_pixels"] == [6, 4] and out["parts"] == 2 and out["parked"] == [True, True]
    assert out["slots"] == len(out["layout"]) and out["trap_cells"] == 4
    assert out["parts_per_mm2"] == pytest.approx(out["slots"] / 400.0)
    final = np.array(out["final"])
    centres = np.array([slot["centre"] for slot in out["layout"][:2]])
    # the plate's centroid is its body origin
    np.testing.assert_allclose(final[:, :2], centres, atol=5e-5)
    assert abs(out["orientation_deg"]) <= 90.0
    assert png.stat().st_size > 10_000
    proc = pff("park", plate, "--parts", str(out["slots"] + 1))
    assert proc.returncode == 2
    last = proc.stderr.strip().splitlines()[-1]
    assert f"more than the {out['slots']} slots of the parked layout" in last
    assert "Traceback" not in proc.stderr
