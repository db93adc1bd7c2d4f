"""Every picture renders, and something true can be read back from its pixels."""

import numpy as np
import pytest
from PIL import Image
from scipy import ndimage

from pff_ros import viz
from pff_ros.core.devices import load_device
from pff_ros.core.devices.compiler import compile_field
from pff_ros.core.fields.fields import Squeeze
from pff_ros.core.geometry.library import library_part
from pff_ros.core.geometry.part import Part


def pixels(path):
    return np.asarray(Image.open(path).convert("RGB")).astype(int)


def color_mask(img, hex_color, tol=40):
    rgb = np.array([int(hex_color[i : i + 2], 16) for i in (1, 3, 5)])
    return np.abs(img - rgb).sum(-1) < tol


def data_to_pixel(path, axes_index, x, y, height):
    (x0, y0, w, h), (xa, xb), (ya, yb) = viz.LAYOUT[str(path)][axes_index]
    px = x0 + (x - xa) / (xb - xa) * w
    py = y0 + (y - ya) / (yb - ya) * h
    return px, height - py


def panel(img, path, axes_index):
    (x0, y0, w, h), _, _ = viz.LAYOUT[str(path)][axes_index]
    H = img.shape[0]
    return img[int(H - y0 - h) + 2 : int(H - y0) - 2, int(x0) + 2 : int(x0 + w) - 2]


def test_part_on_field_area_scales_with_the_part(tmp_path):
    small = Part(
        [[[-1e-3, -0.5e-3], [1e-3, -0.5e-3], [1e-3, 0.5e-3], [-1e-3, 0.5e-3]]], name="small"
    )
    big = Part([[[-2e-3, -1e-3], [2e-3, -1e-3], [2e-3, 1e-3], [-2e-3, 1e-3]]], name="big")
    ext = (-5e-3, -5e-3, 5e-3, 5e-3)
    counts = []
    for part in (small, big):
        path = tmp_path / f"{part.name}.png"
        viz.plot_field(part, Squeeze(0.3), [0, 0, 0.4], path, extent=ext)
        img = pixels(path)
        counts.append(color_mask(panel(img, path, 0), "#5580bb", tol=90).sum())
        # the centroid marker sits where the part's centroid is
        cx, cy = data_to_pixel(path, 0, 0.0, 0.0, img.shape[0])
        patch = img[int(cy) - 3 : int(cy) + 4, int(cx) - 3 : int(cx) + 4]
        assert (patch.sum(-1) < 150).any()  # black 'x'
    assert counts[1] / counts[0] == pytest.approx(4.0, rel=0.2)


@pytest.mark.parametrize("name, stable, unstable", [("chip_4x2mm", 2, 2), ("square", 4, 4)])
def test_turn_function_marks_every_equilibrium(tmp_path, name, stable, unstable):
    path = tmp_path / "squeeze.png"
    viz.plot_squeeze_functions(library_part(name), path)
    img = pixels(path)
    first = panel(img, path, 0)
    n_green = ndimage.label(color_mask(first, viz.STABLE_COLOR))[1]
    n_red = ndimage.label(color_mask(first, viz.UNSTABLE_COLOR))[1]
    # markers at 0 and 360 deg are clipped halves of one equilibrium: count those once
    assert n_green in (stable, stable + 1) and n_red in (unstable, unstable + 1)


def test_s_part_potential_minima_where_the_feet_meet_the_line(tmp_path):
    path = tmp_path / "potential.png"
    parts = [library_part("s_part_10")]
    viz.plot_potential_moment(parts, path, colors=("#1b9e77",))
    img = pixels(path)
    (x0, y0, w, h), (xa, xb), _ = viz.LAYOUT[str(path)][0]
    sub = panel(img, path, 0)
    mask = color_mask(sub, "#1b9e77", tol=60)
    rows, cols = np.nonzero(mask)
    lowest = rows.max()
    minima_cols = cols[rows >= lowest - 1]
    theta = xa + (minima_cols + 2) / (w - 4) * (xb - xa)
    # the squeeze line is the y axis: feet on it at theta = +-90 deg (the paper's theta_min ~ pi/2)
    assert np.min(np.abs(np.abs(theta) - 90.0)) < 6.0


def test_command_map_shows_which_actuators_fire(tmp_path):
    mc = load_device("microcilia")
    path = tmp_path / "cmd.png"
    viz.plot_command_map(compile_field(Squeeze(0.0), mc), path)
    img = pixels(path)
    plus_x, plus_y = panel(img, path, 0), panel(img, path, 1)
    assert plus_x.mean() > 240  # nothing pushes +x: white
    dark = 255 - plus_y.mean(axis=(1, 2))
    half = len(dark) // 2
    assert (
        dark[half + 5 :].mean() > 200 and dark[: half - 5].mean() < 20
    )  # below the line pushes +y


@pytest.mark.slow
def test_strategy_snapshots_and_animation(tmp_path):
    from pff_ros.core.planning.planner import PlanOptions, plan
    from pff_ros.core.run.execution import execute

    part = library_part("rect_3x1")
    s = plan(part, family="elliptic", options=PlanOptions(verify=False)).strategy
    starts = np.array([[3e-3, 2e-3, 0.5], [-4e-3, -1e-3, 2.0]])
    final, runs = execute(s, starts, record=True)
    png = tmp_path / "run.png"
    viz.plot_run(
        part,
        [("e", st.field) for st in s.steps],
        starts,
        final,
        [r.trajectories for r in runs],
        png,
        predicted=s.predicted.poses,
    )
    red = color_mask(panel(pixels(png), png, 0), "#ff0000", tol=80)
    assert red.sum() > 50  # the predicted outline is drawn
    gif = tmp_path / "run.gif"
    viz.animate_run(part, s, [r.trajectories for r in runs], gif, frames=12)
    im = Image.open(gif)
    assert im.n_frames == 12
    im.seek(0)
    first = np.asarray(im.convert("RGB")).astype(int)
    im.seek(11)
    last = np.asarray(im.convert("RGB")).astype(int)
    assert np.abs(first - last).sum() > 1000  # the parts moved


def test_architecture_picture_has_the_three_nodes(tmp_path):
    path = tmp_path / "arch.png"
    viz.plot_architecture(path)
    boxes = ndimage.label(color_mask(pixels(path), "#08519c", tol=60))[1]
    assert boxes == 3


def test_layers_picture_has_a_band_per_subpackage_of_the_core(tmp_path):
    from pff_ros.layout import CORE, core_layout, layer_descriptions

    layout = core_layout()
    path = tmp_path / "layers.png"
    viz.plot_layers(layout, path, layer_descriptions())
    subpackages = {p.parent.name for p in CORE.glob("*/__init__.py")}
    assert set(layout[0]) == subpackages == set(layer_descriptions())
    # down a column inside the bands, right of their text: one filled run per layer
    img = pixels(path)
    column = img[:, int(0.79 * img.shape[1]), :3]
    filled = (column < 235).any(axis=1)
    runs = np.count_nonzero(np.diff(filled.astype(int)) == 1) + int(filled[0])
    assert runs == len(subpackages), runs


@pytest.mark.slow
def test_animation_frames_are_spaced_by_motion_not_by_time():
    """The L-shape's squeeze strategy rests for most of its 1,700 s of model time: frames
    spaced by time show parts at rest; spaced by motion, most frames show them moving."""
    from pff_ros.core.geometry.library import load_part
    from pff_ros.core.planning.planner import PlanOptions, plan
    from pff_ros.core.run.engine import realised_fields, step_starts
    from pff_ros.core.run.execution import execute, strategy_workspace
    from pff_ros.viz import motion_frame_times, trajectory_sampler

    s = plan(load_part("l_shape"), device="ideal", family="squeeze",
             options=PlanOptions(verify=False)).strategy
    starts = strategy_workspace(s).random_starts(s.part, 4, np.random.default_rng(1))
    _, runs = execute(s, starts, fields=realised_fields(s), record=True)
    bounds = step_starts([st.duration for st in s.steps])
    pose_at = trajectory_sampler(bounds, [r.trajectories for r in runs])

    def moves(times):
        """How far the parts move between consecutive frames: centroid travel in radii
        plus turning in radians, summed over the parts."""
        poses = np.array([pose_at(t)[1] for t in times])
        c = np.stack([s.part.centroid_world(p) for p in poses])
        return (np.linalg.norm(np.diff(c, axis=0), axis=-1) / s.part.mass.radius
                + np.abs(np.diff(poses[..., 2], axis=0))).sum(axis=1)

    uniform = np.linspace(0.0, bounds[-1], 60)
    warped = motion_frame_times(s.part, bounds, pose_at, 60)
    assert len(warped) == 60 and np.all(np.diff(warped) >= 0)
    assert warped[0] == 0.0 and warped[-1] == pytest.approx(bounds[-1])
    # a frame "at rest": the parts move less than a tenth of an even share of all motion
    still = 0.1 * moves(uniform).sum() / 59
    assert np.mean(moves(uniform) < still) > 0.8  # the problem: time-spaced frames rest
    assert np.mean(moves(warped) < still) < 0.25


def test_command_map_arrows_sit_at_cell_middles_off_the_squeeze_lines(monkeypatch, tmp_path):
    figures = []
    monkeypatch.setattr(viz, "_save", lambda fig, path: figures.append(fig) or path)
    dev = load_device("microcilia")
    viz.plot_command_map(compile_field(Squeeze(0.0), dev, nearest=True), str(tmp_path / "c.png"))
    quiver = figures[0].axes[-1].collections[0]
    xy = quiver.get_offsets()  # mm
    spacing = np.diff(np.unique(xy[:, 0]))[0]
    ws = dev.workspace
    assert xy[:, 0].min() > ws.xmin * 1e3 and xy[:, 0].max() < ws.xmax * 1e3  # no edge row
    assert xy[:, 1].min() > ws.ymin * 1e3 and xy[:, 1].max() < ws.ymax * 1e3
    assert np.abs(xy[:, 1]).min() >= 0.4 * spacing  # none on the squeeze line y = 0
    longest = np.hypot(quiver.U, quiver.V).max() / quiver.scale  # mm
    assert longest < 0.5 * spacing  # arrows from both sides of the line never meet


def test_the_sorting_picture_shows_the_strip_and_small_parts_on_top(tmp_path):
    from pff_ros.core.planning.sorting import separating_field, sorting_stages

    f = separating_field(0.5e-3, (0.0, 0.0))
    assert f.band == (-0.5e-3, 0.5e-3)
    small, large = library_part("chip_1x1mm"), library_part("die_3x3mm")
    ws = load_device("ideal").workspace
    rng = np.random.default_rng(0)
    starts = [ws.random_starts(small, 3, rng), ws.random_starts(large, 3, rng)]
    sequence = [("separate", f, 1.0)]
    out = viz.plot_sorting([small, large], sequence,
                           sorting_stages([small, large], sequence, starts),
                           str(tmp_path / "s.png"), ws)
    assert Image.open(out).size[0] > 0
