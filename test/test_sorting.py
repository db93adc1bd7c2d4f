"""Sensorless sorting (Fig. 1), the search over a field vocabulary, and part contacts."""

import numpy as np
import pytest
from PIL import Image

from pff_ros import viz
from pff_ros.core.devices import load_device
from pff_ros.core.geometry.part import Part
from pff_ros.core.planning.sorting import fig1_sorter, plan_sorting, sorting_stages


def squares():
    s = Part(
        [[[-0.5e-3, -0.5e-3], [0.5e-3, -0.5e-3], [0.5e-3, 0.5e-3], [-0.5e-3, 0.5e-3]]],
        name="small",
    )
    big = Part(
        [[[-1.5e-3, -1.5e-3], [1.5e-3, -1.5e-3], [1.5e-3, 1.5e-3], [-1.5e-3, 1.5e-3]]],
        name="large",
    )
    return s, big


@pytest.mark.slow
def test_fig1_sorts_small_and_large_squares_from_random_starts():
    ws = load_device("ideal").workspace
    small, large = squares()
    vocabulary, regions = fig1_sorter(small, large, ws)
    plan = plan_sorting([small, large], regions, vocabulary, ws, max_length=3, starts=16, seed=1)
    assert plan.sorted and [name for name, _, _ in plan.sequence][:2] == ["centre", "separate"]
    # an independent seeded run of 40 starts per part: every one ends in its own region
    check = plan_sorting(
        [small, large], regions, plan.sequence, ws, max_length=1, starts=1, seed=99
    )
    from pff_ros.core.physics.dynamics import ANALYSIS_SETTLE, simulate

    rng = np.random.default_rng(7)
    for part, region in zip((small, large), regions):
        poses = ws.random_starts(part, 40, rng)
        for _, f, d in plan.sequence:
            poses = simulate(
                f, part, poses, d, settle=ANALYSIS_SETTLE, stop_when_settled=f.has_potential
            ).final
        c = part.centroid_world(poses)
        import shapely

        assert shapely.contains_xy(region, c[:, 0], c[:, 1]).all()
    assert check is not None


def test_no_sorting_without_the_separating_field():
    ws = load_device("ideal").workspace
    small, large = squares()
    vocabulary, regions = fig1_sorter(small, large, ws)
    plan = plan_sorting(
        [small, large],
        regions,
        [v for v in vocabulary if v[0] != "separate"],
        ws,
        max_length=2,
        starts=8,
    )
    assert not plan.sorted and min(plan.success.values()) < 1.0


@pytest.mark.slow
def test_sorting_picture_puts_the_parts_on_their_sides(tmp_path):
    ws = load_device("ideal").workspace
    small, large = squares()
    vocabulary, regions = fig1_sorter(small, large, ws)
    rng = np.random.default_rng(3)
    starts = [ws.random_starts(small, 6, rng), ws.random_starts(large, 6, rng)]
    path = tmp_path / "sort.png"
    stages = sorting_stages([small, large], vocabulary[:2], starts)
    viz.plot_sorting([small, large], vocabulary[:2], stages, path, ws)
    img = np.asarray(Image.open(path).convert("RGB")).astype(int)
    (x0, y0, w, h), _, _ = viz.LAYOUT[str(path)][-1]
    H = img.shape[0]
    last = img[int(H - y0 - h) : int(H - y0), int(x0) : int(x0 + w)]
    half = last.shape[0] // 2

    def orange(sub):  # the small part's hue (however many copies overlap)
        r, g, b = sub[..., 0], sub[..., 1], sub[..., 2]
        return ((r > g + 40) & (g > b + 20)).sum()

    def purple(sub):  # the large part's hue
        r, g, b = sub[..., 0], sub[..., 1], sub[..., 2]
        return ((b > g + 40) & (r > g + 15)).sum()

    assert orange(last[:half]) > 50 and orange(last[half:]) == 0  # small parts: top half
    assert purple(last[half:]) > 50 and purple(last[:half]) == 0  # large parts: bottom half


def test_contacts_are_detected():
    from pff_ros.core.physics.contact import touching_pairs

    small, large = squares()
    poses = [[0, 0, 0], [1.6e-3, 0, 0.3], [6e-3, 0, 0]]
    assert touching_pairs([large, small, small], np.array(poses), 0.0) == [(0, 1)]
