"""Unbalanced squeezes (issue 24): a squeeze whose two sides push unequally, its squeeze
function of period 2 pi, and the ``unbalanced`` family that plans with it - checked
against shapely's areas, free-part simulation of the field itself and the paper's
squeeze function."""

import json
import math

import numpy as np
import pytest
import shapely
from runpff import pff

from pff_ros.core import unbalanced_squeeze, unbalanced_squeeze_function
from pff_ros.core.analysis.equilibria import squeeze_analysis, unbalanced_offsets
from pff_ros.core.devices import load_device
from pff_ros.core.fields.field_json import field_from_json
from pff_ros.core.geometry.library import load_part
from pff_ros.core.physics.dynamics import simulate


@pytest.mark.parametrize("c", [0.5, -0.25])
def test_one_side_pushes_harder_by_the_stated_ratio_and_the_stronger_with_the_magnitude(c):
    angle = math.radians(30.0)
    f = unbalanced_squeeze(angle, (1e-3, -2e-3), 4.0, c)
    n = np.array([-math.sin(angle), math.cos(angle)])
    left, right = np.array([1e-3, -2e-3]) + 5e-4 * n, np.array([1e-3, -2e-3]) - 5e-4 * n
    fl, fr = f(np.array([left, right]))
    assert np.allclose(fl / np.linalg.norm(fl), -n) and np.allclose(fr / np.linalg.norm(fr), n)
    strong, weak = (fl, fr) if c > 0 else (fr, fl)
    assert np.linalg.norm(strong) == pytest.approx(4.0)
    ratio = np.linalg.norm(strong) / np.linalg.norm(weak)
    assert ratio == pytest.approx((1 + abs(c)) / (1 - abs(c)))
    again = field_from_json(json.loads(json.dumps(f.to_json())))  # a sum: no new JSON type
    pts = np.random.default_rng(1).uniform(-5e-3, 5e-3, (50, 2))
    assert np.array_equal(again(pts), f(pts))


@pytest.mark.parametrize("bad", [0.0, 1.0, -1.0, 1.5, float("nan")])
def test_an_imbalance_outside_the_open_interval_is_refused_by_name(bad):
    with pytest.raises(ValueError, match="imbalance"):
        unbalanced_squeeze(0.0, (0.0, 0.0), 1.0, bad)
    if bad != 0.0:  # 0 is the squeeze's own function
        with pytest.raises(ValueError, match="imbalance"):
            unbalanced_squeeze_function(load_part("l_shape"), bad)


def test_the_line_leaves_the_stated_share_of_the_area_on_its_left():
    part = load_part("l_shape")
    rng = np.random.default_rng(3)
    psi = rng.uniform(0, 2 * math.pi, 12)
    for c in (0.6, -0.3):
        offset, _ = unbalanced_offsets(part, psi, c)
        for p, s in zip(psi, offset):
            # the part at relative orientation p, its centroid s to the left of the x axis
            pose = part.pose_from_centroid(np.array([[0.0, s]]), np.array([p]))[0]
            placed = part.world_geometry(pose)
            left = placed.intersection(shapely.box(-1, 0, 1, 1)).area
            assert left / placed.area == pytest.approx((1 - c) / 2, abs=1e-9)


@pytest.mark.parametrize("name,c", [("l_shape", 0.3), ("l_shape", -0.6), ("triangle", 0.5),
                                    ("trapezoid", 0.2)])
def test_parts_resting_on_the_line_turn_as_the_function_says(name, c):
    """Free-part simulation of the field's lifted force and moment (not the root finder),
    from the translation equilibrium at every degree: each start at least 1 deg from a
    basin boundary ends at the stable orientation of its basin."""
    part = load_part(name)
    f = unbalanced_squeeze_function(part, c)
    assert f.period == pytest.approx(2 * math.pi)
    th = np.radians(np.arange(360.0))
    th = th[f.unstable_gap(th) > math.radians(1.0)]
    offset, _ = unbalanced_offsets(part, th, c)
    starts = part.pose_from_centroid(np.column_stack([np.zeros_like(th), offset]), th)
    run = simulate(unbalanced_squeeze(0.0, (0.0, 0.0), 1.0, c), part, starts)
    gap = np.abs(np.mod(run.final[:, 2] - f(th) + math.pi, 2 * math.pi) - math.pi)
    assert gap.max() < math.radians(0.05), math.degrees(gap.max())


def test_with_no_imbalance_it_is_the_squeeze_function_and_with_one_it_tells_the_half_turn():
    part = load_part("l_shape")
    plain = squeeze_analysis(part).function
    f0 = unbalanced_squeeze_function(part, 0.0)
    both = np.sort(np.mod(np.concatenate([plain.stable, plain.stable + math.pi]), 2 * math.pi))
    assert np.allclose(np.sort(f0.stable), both, atol=1e-8)

    def half_turn_invariant(f):
        s = np.asarray(f.stable)
        d = np.abs(np.mod(s[:, None] + math.pi - s[None, :] + math.pi, 2 * math.pi) - math.pi)
        return bool(d.min(axis=1).max() < math.radians(0.5))

    assert half_turn_invariant(f0)
    assert not half_turn_invariant(unbalanced_squeeze_function(part, 0.5))  # no 2-fold symmetry
    assert half_turn_invariant(unbalanced_squeeze_function(load_part("rect_3x1"), 0.5))


@pytest.mark.slow
def test_pff_plan_unbalanced_brings_the_washer_to_one_pose_on_the_ideal_device():
    """As a user asks for it: one predicted pose for a part without 2-fold symmetry, with
    no wall, verified from 200 random starts; the steps are sums of a squeeze and a
    constant force, the last two on perpendicular lines."""
    proc = pff("plan", "washer", "--device", "ideal", "--family", "unbalanced", "--json")
    assert proc.returncode == 0, proc.stderr
    s = json.loads(proc.stdout)
    assert s["family"] == "unbalanced" and len(s["predicted"]["poses"]) == 1
    ver = s["metadata"]["verification"]
    assert ver["trials"] >= 200 and ver["success_rate"] == 1.0
    lines = []
    for step in s["steps"]:
        fld = step["field"]
        terms = fld["terms"] if fld["type"] == "sum" else [fld]
        assert {t["type"] for t in terms} <= {"squeeze", "constant"}
        lines.append(next(t["angle"] for t in terms if t["type"] == "squeeze"))
    assert any(st["field"]["type"] == "sum" for st in s["steps"])
    assert abs(abs(math.remainder(lines[-1] - lines[-2], math.pi)) - math.pi / 2) < 1e-9
    assert any("transient band" in n for n in s["metadata"]["notes"])


def test_auto_plans_unbalanced_squeezes_last_and_only_for_parts_without_2_fold_symmetry():
    from pff_ros.core.planning.plan_context import DeviceContext
    from pff_ros.core.planning.planner import _family_phases
    from pff_ros.core.planning.registry import AUTO_FAMILIES, AUTO_LAST

    ctx = DeviceContext(load_device("m_chip_pixel"))
    names = list(AUTO_FAMILIES + AUTO_LAST)
    assert AUTO_LAST == ("unbalanced",)
    odd = _family_phases(load_part("trapezoid"), ctx, names, True)
    assert odd[-1] == ["unbalanced"] and all("unbalanced" not in p for p in odd[:-1])
    even = _family_phases(load_part("rect_3x1"), ctx, names, True)
    assert all("unbalanced" not in p for p in even)
    assert _family_phases(load_part("rect_3x1"), ctx, ["unbalanced"], False) == [["unbalanced"]]


def test_a_part_with_2_fold_symmetry_is_sent_to_the_squeeze_family():
    from pff_ros.core.planning.plan_context import PlanningError
    from pff_ros.core.planning.planner import plan

    with pytest.raises(PlanningError, match="2-fold symmetry.*squeeze family"):
        plan(load_part("rect_3x1"), device="ideal", family="unbalanced")


@pytest.mark.slow
def test_the_trapezoid_reaches_one_pose_on_the_pixel_m_chip_by_duty_cycles():
    """Issue 24's m_chip_pixel without rails: the squeeze family leaves the trapezoid in
    two poses a half turn apart; unbalanced squeezes, the weaker side a duty cycle, leave
    one, verified frame by frame from 200 random starts."""
    from pff_ros.core.planning.planner import plan

    r = plan(load_part("trapezoid"), device="m_chip_pixel", family="unbalanced")
    s = r.strategy
    assert s.family == "unbalanced" and len(s.predicted.poses) == 1
    assert r.verification.trials >= 200 and r.verification.success_rate == 1.0
    assert any("cycle m_chip_pixel's binary actuators" in n for n in s.metadata["notes"])
    assert s.total_duration <= 60.0


def test_pff_plot_run_draws_a_duty_cycled_step_as_its_time_average(tmp_path):
    """``pff plot run`` on a strategy whose step a binary array plays as a duty cycle (it
    failed on the frames, which are no field): the panel shows their average."""
    from pff_ros.core.run.strategy import Step, Strategy

    dev = load_device("m_chip_pixel")
    step = Step(unbalanced_squeeze(0.0, (0.0, 0.0), dev.force_per_area, 0.6), 0.5)
    path, png = tmp_path / "s.json", tmp_path / "s.png"
    path.write_text(json.dumps(Strategy(load_part("trapezoid"), [step], dev.name, "custom",
                                        dev.dynamics, None, {}).to_json()))
    proc = pff("plot", "run", "--strategy", str(path), "--starts", "2", "--output", str(png),
               check=False)
    assert proc.returncode == 0, proc.stderr
    assert png.stat().st_size > 10_000


def test_pff_animate_draws_a_duty_cycled_step_too(tmp_path):
    from pff_ros.core.run.strategy import Step, Strategy

    dev = load_device("m_chip_pixel")
    step = Step(unbalanced_squeeze(0.0, (0.0, 0.0), dev.force_per_area, 0.6), 0.5)
    path, gif = tmp_path / "s.json", tmp_path / "s.gif"
    path.write_text(json.dumps(Strategy(load_part("trapezoid"), [step], dev.name, "custom",
                                        dev.dynamics, None, {}).to_json()))
    proc = pff("animate", str(path), "--starts", "2", "--frames", "4", "--output", str(gif))
    assert proc.returncode == 0, proc.stderr
    assert gif.stat().st_size > 10_000


def test_an_unbalanced_squeeze_is_labelled_as_one_and_other_sums_as_sums():
    from pff_ros.core.fields.fields import Constant, Squeeze, Sum, field_label

    assert field_label(unbalanced_squeeze(0.0, (0, 0), 1.0, 0.6)) == \
        "unbalanced squeeze at 0 deg (left side 4x)"
    assert field_label(unbalanced_squeeze(math.pi / 2, (0, 0), 1.0, -1 / 3)) == \
        "unbalanced squeeze at 90 deg (right side 2x)"
    # a push along the line, or one stronger than the squeeze, is no unbalanced squeeze
    assert field_label(Sum([Squeeze(0.0, (0, 0), 1.0), Constant((1.0, 0.0))])) == \
        "squeeze at 0 deg + constant +x (push)"
    assert "unbalanced" not in field_label(Sum([Squeeze(0.0, (0, 0), 1.0),
                                                Constant((0.0, 2.0))]))
