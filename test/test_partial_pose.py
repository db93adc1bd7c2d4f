"""Issue 17: what a row-controlled array (M-CHIP gen 1) can still do - partial-pose
strategies with ``predicted.free``, checked against independent simulations."""

import json
import math

import numpy as np
import pytest

from pff_ros.core.devices import load_device
from pff_ros.core.geometry.library import load_part
from pff_ros.core.planning.planner import PlanningError, PlanOptions, plan
from pff_ros.core.run import execution
from pff_ros.core.run.engine import realised_fields
from pff_ros.core.run.execution import ExecutionMonitor, RestartPolicy, execute
from pff_ros.core.run.strategy import Prediction, Strategy, nearest_prediction

DEVICE = "m_chip_gen1"


@pytest.fixture(scope="module")
def rect_plan():
    return plan(load_part("rect_3x1"), device=DEVICE, family="squeeze",
                options=PlanOptions(goal="orientation"))


def _random_finals(strategy, n, seed):
    dev = load_device(DEVICE)
    starts = dev.workspace.random_starts(strategy.part, n, np.random.default_rng(seed))
    final, _ = execute(strategy, starts, fields=realised_fields(strategy, dev))
    return final


@pytest.mark.slow
def test_rect_3x1_one_row_squeeze_fixes_orientation_and_y_and_leaves_x_free(rect_plan):
    s = rect_plan.strategy
    assert len(s.steps) == 1 and s.steps[0].field.type_name == "squeeze"
    assert s.predicted.free == ("along_line",) and s.predicted.free_line_angle == 0.0
    assert s.metadata["complete"] is True and s.metadata["goal"] == "orientation"
    # independent of the planner's own verification: 200 other random starts
    final = _random_finals(s, 200, seed=99)
    c = s.part.centroid_world(final)
    line_y = s.steps[0].field.through[1]
    # closed form: the squeeze line halves the rectangle, so its centroid lies on the line,
    # with the long side along it (orientation 0 mod pi)
    assert np.abs(c[:, 1] - line_y).max() < 0.02 * s.part.mass.radius
    assert np.abs(np.remainder(final[:, 2] + 0.5 * math.pi, math.pi) - 0.5 * math.pi).max() < 0.02
    assert np.ptp(c[:, 0]) > 5e-3  # x is not fixed: the parts end all along the line
    assert s.predicted.within(s.part, final).all()
    assert "position free along the line at 0 deg" in s.predicted.describe()


def test_goal_pose_on_a_row_device_is_the_best_reachable_with_the_reason():
    r = plan(load_part("rect_3x1"), device=DEVICE, family="auto")
    s = r.strategy
    assert s.metadata["complete"] is False
    assert "row-controlled" in s.metadata["reason"] and "fix x" in s.metadata["reason"]
    assert r.verification.success_rate == 1.0


@pytest.mark.slow
def test_l_shape_smallest_reachable_set_and_shares_match_a_batch_simulation():
    r = plan(load_part("l_shape"), device=DEVICE, family="auto", options=PlanOptions(trials=400))
    s = r.strategy
    assert len(s.predicted.poses) == 2 and s.metadata["complete"] is False
    reach = s.metadata["reachable"]
    assert reach["text"].startswith("2 orientations, a half turn apart")
    shares = np.array([p["share"] for p in reach["poses"]])
    assert shares.sum() == pytest.approx(1.0) and shares.min() > 0.2
    # an independent batch of 400 other starts: each pose's share within 4 sigma
    final = _random_finals(s, 400, seed=2024)
    _, _, nearest = nearest_prediction(s.part, final, s.predicted)
    assert s.predicted.within(s.part, final).all()
    batch = np.bincount(nearest, minlength=2) / len(final)
    sigma = np.sqrt(shares * (1 - shares) * (1 / 400 + 1 / 400))
    assert np.all(np.abs(batch - shares) <= 4 * sigma + 1e-9), (batch, shares)


def test_every_row_device_strategy_compiles_exactly():
    dev = load_device(DEVICE)
    for name in ("rect_3x1", "l_shape", "chip_4x2mm", "triangle", "trapezoid"):
        s = plan(load_part(name), device=DEVICE, options=PlanOptions(verify=False)).strategy
        compiled = execution.CompiledStrategy(s, dev)
        assert compiled.exact, name


def test_monitor_sees_no_fault_while_a_part_slides_along_the_free_line(rect_plan):
    s = rect_plan.strategy
    mon = ExecutionMonitor(s, RestartPolicy(3))
    pose = s.predicted.poses[0]
    for dx in (-8e-3, 0.0, 5e-3):  # anywhere along the line: success
        assert mon.at_end(np.array([pose + [dx, 0.0, 0.0]])).action == "success"
    off = mon.at_end(np.array([pose + [0.0, 1e-3, 0.0]]))  # across the line: a fault
    assert off.action == "restart"


def test_free_in_json_round_trips_and_bad_values_are_refused(rect_plan):
    s = rect_plan.strategy
    back = Strategy.loads(s.dumps())
    assert back.predicted.free == ("along_line",) and back.predicted.free_line_angle == 0.0
    obj = json.loads(s.dumps())
    obj["predicted"]["free"] = ["z"]
    with pytest.raises(ValueError, match="'z' is not one of x, y, along_line"):
        Strategy.loads(json.dumps(obj))
    obj["predicted"]["free"] = ["along_line"]
    del obj["predicted"]["free_line_angle"]
    with pytest.raises(ValueError, match="predicted.free_line_angle: missing"):
        Strategy.loads(json.dumps(obj))
    unique = Prediction(np.zeros((1, 3)))
    assert unique.to_json()["free"] == [] and unique.describe() == "one pose"


def test_free_x_and_y_compare_only_the_fixed_coordinate(square):
    pred_x = Prediction(np.zeros((1, 3)), 4, 1e-4, 0.01, ("x",))
    pred_y = Prediction(np.zeros((1, 3)), 4, 1e-4, 0.01, ("y",))
    moved = np.array([[5e-3, 0.0, 0.0], [0.0, 5e-3, 0.0]])
    assert pred_x.within(square, moved).tolist() == [True, False]
    assert pred_y.within(square, moved).tolist() == [False, True]


def test_explicit_families_the_row_device_cannot_realise_are_refused_in_one_line():
    with pytest.raises(PlanningError) as info:
        plan(load_part("l_shape"), device=DEVICE, family="radial")
    text = str(info.value)
    assert "\n" not in text and len(text) < 300 and "row-controlled" in text
    with pytest.raises(PlanningError, match="unknown goal"):
        plan(load_part("l_shape"), device=DEVICE, options=PlanOptions(goal="everything"))


@pytest.mark.slow
@pytest.mark.ros
def test_row_device_plan_and_run_over_dds_end_at_the_free_line():
    """The three nodes on m_chip_gen1: a bare ~/plan (default part) returns the row-device
    strategy, and the run ends where it predicts, anywhere along the line."""
    from pff_ros.nodes.bringup import Bringup, report

    # at 10x: the pipeline's latency (tens of ms of wall time) stays a small share of the
    # strategy's 11 simulated seconds; at 40x it ate a quarter of them on a loaded machine
    with Bringup(device=DEVICE, parts=1, seed=2, time_scale=10.0, verbose=False) as b:
        strategy, starts, final, _ = b.run_once(timeout=120.0)
    assert strategy.device == DEVICE and strategy.predicted.free == ("along_line",)
    assert strategy.metadata["complete"] is False and "reachable" in strategy.metadata
    text, ok, dpos, dang = report(strategy, starts, final)
    assert ok.all(), text
    assert "position free along the line at 0 deg" in text
