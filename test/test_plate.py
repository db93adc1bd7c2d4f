"""The vibratory plate end to end (issue 16): the scale check, plate strategies verified
from 200 random starts and checked against the squeeze equilibria of each node, Fig. 22,
and a plate strategy executed over DDS by the three nodes, with one part and with ten."""

import json
import math

import numpy as np
import pytest
from runpff import pff

from pff_ros.core.analysis.equilibria import squeeze_analysis
from pff_ros.core.devices import load_device
from pff_ros.core.geometry.library import library_part
from pff_ros.core.planning.partial import vocabulary_equilibria
from pff_ros.core.planning.plan_context import DeviceContext
from pff_ros.core.planning.planner import PlanOptions, plan
from pff_ros.core.run.strategy import pose_errors


def _stable_orientations(part, line_angle):
    """Body rotations at which a straight node at ``line_angle`` holds the part: the
    stable squeeze equilibria (§3), an independent closed analysis."""
    an = squeeze_analysis(part)
    return np.array([np.mod(line_angle + e.psi, 2 * math.pi) for e in an.equilibria if e.stable])


def _gap(a, b):
    return np.abs(np.mod(np.subtract.outer(a, b) + math.pi, 2 * math.pi) - math.pi)


@pytest.mark.parametrize("name", ["chip_4x2mm", "trapezoid"])
def test_a_millimetre_part_on_the_plate_is_one_line(name):
    out = pff("plan", name, "--device", "vibratory_plate")
    assert out.returncode == 2
    line = out.stderr.strip()
    assert len(line.splitlines()) == 1 and "another scale" in line and "plate_trapezoid" in line
    assert "mm across" in line and "500 mm x 400 mm" in line
    big = pff("plan", "plate_bar", "--device", "microcilia")
    assert big.returncode == 2 and "does not fit" in big.stderr


@pytest.mark.slow
@pytest.mark.parametrize("name", ["plate_trapezoid", "plate_triangle"])
def test_plate_strategy_is_verified_and_rests_on_the_squeeze_equilibria(name):
    part = library_part(name)
    res = plan(part, device="vibratory_plate", options=PlanOptions(trials=200))
    s = res.strategy
    assert res.verification.trials == 200 and res.verification.success_rate == 1.0
    assert s.family == "grammar" and s.predicted.free == ("along_line",)
    angle = s.predicted.free_line_angle
    assert s.metadata["complete"] is False  # no 2-fold symmetry: two orientations remain
    assert any("half turn" in n for n in s.metadata["notes"])
    predicted = s.predicted.poses[:, 2]
    assert len(predicted) == 2
    assert _gap(predicted, _stable_orientations(part, angle)).min(axis=1).max() < 2e-3
    # the offset across the line: the centroid on the node (a bisector of a straight line)
    normal = np.array([-math.sin(angle), math.cos(angle)])
    across = part.centroid_world(s.predicted.poses) @ normal
    an = squeeze_analysis(part)
    offsets = {round(e.offset, 6) for e in an.equilibria if e.stable}
    assert all(min(abs(a - o) for o in offsets) < s.predicted.position_tol for a in across)
    assert sum(p["share"] for p in s.metadata["reachable"]["poses"]) == pytest.approx(1.0)


def test_a_two_fold_part_gets_a_unique_orientation_on_the_plate(monkeypatch):
    from pff_ros.core.planning import grammar

    # a table another test built in this process would come from the cache, not report
    monkeypatch.setattr(grammar, "_TABLES", {})
    seen = []  # progress: the transition table, then the verification, never backwards
    res = plan(library_part("plate_bar"), device="vibratory_plate",
               options=PlanOptions(trials=200, goal="orientation"), progress=seen.append)
    assert seen and seen[-1] == pytest.approx(1.0) and np.all(np.diff(seen) >= -1e-12)
    assert any(0.0 < f < 0.5 for f in seen)  # the table reports as it goes
    assert res.strategy.metadata["complete"] is True
    assert len(res.strategy.predicted.poses) == 1 and res.verification.success_rate == 1.0


@pytest.mark.slow
def test_vocabulary_equilibria_are_the_squeeze_equilibria_of_each_node(tmp_path):
    part = library_part("plate_trapezoid")
    dev = load_device("vibratory_plate")
    nodes = vocabulary_equilibria(part, DeviceContext(dev), starts=12, seed=2)
    assert [n["name"] for n in nodes] == [v.name for v in dev.vocabulary]
    for node in nodes:
        expected = _stable_orientations(part, node["line_angle"])
        got = node["equilibria"][:, 2]
        assert len(got) == len(expected) == 2
        assert _gap(got, expected).min(axis=1).max() < 2e-3
        assert np.all(node["which"] >= 0)  # every start ends in one of them
    png = tmp_path / "vocabulary.png"
    out = pff("plot", "vocabulary", "--device", "vibratory_plate", "--part", "plate_trapezoid",
              "--output", str(png), "--json")
    assert out.returncode == 0, out.stderr
    assert json.loads(out.stdout) == {"picture": str(png)} and png.stat().st_size > 20000
    bad = pff("plot", "vocabulary", "--device", "microcilia", "--part", "square")
    assert bad.returncode == 2 and "not a plate" in bad.stderr
    small = pff("plot", "vocabulary", "--part", "chip_4x2mm")
    assert small.returncode == 2 and "another scale" in small.stderr


@pytest.mark.slow
@pytest.mark.ros
@pytest.mark.parametrize("part, parts", [("plate_trapezoid", 1), ("plate_hex_nut", 10)])
def test_plate_strategy_over_dds(part, parts):
    """The planner plans for the plate, the compiler streams one-hot mode commands, the
    array runs the plate (contacts and its rim on) at 100 Hz; every part ends on the
    predicted line in a predicted orientation, and no two ever overlap."""
    from std_msgs.msg import Float32MultiArray

    from pff_ros.core.physics.contact import max_overlap_fraction
    from pff_ros.nodes.bringup import Bringup
    from pff_ros.nodes.common import STREAM_QOS

    commands = []
    with Bringup(part=part, device="vibratory_plate", parts=parts, seed=4, time_scale=40.0,
                 verbose=False) as b:
        b.client.create_subscription(
            Float32MultiArray, "array/command",
            lambda m: commands.append(([d.label for d in m.layout.dim], list(m.data))),
            STREAM_QOS,
        )
        strategy, starts, final, trajectory = b.run_once()
        if parts == 1:  # a part of another scale is refused by the node, the plan kept
            from rclpy.parameter import Parameter

            r = b.planner.set_parameters([Parameter("part.name", value="chip_4x2mm")])[0]
            assert not r.successful and "another scale" in r.reason
            assert b.planner.part.name == part
    assert strategy.device == "vibratory_plate" and strategy.family == "grammar"
    # one-hot mode commands: one vocabulary entry at a time (or all off)
    assert commands and all(labels == ["mode"] and len(v) == 3 for labels, v in commands)
    assert all(sorted(v) in ([0.0, 0.0, 1.0], [0.0, 0.0, 0.0]) for _, v in commands)
    assert any(sum(v) == 1.0 for _, v in commands)
    dpos, dang = pose_errors(strategy.part, final, strategy.predicted)
    assert np.all(dpos <= strategy.predicted.position_tol), dpos
    # the prediction is a lone part's: a nut pressed against a neighbour on the line may
    # be held turned (the array node keeps the contact engine's 0.2 characteristic-time
    # tick, as the planner's contact runs do; coarser ticks rattled them straight)
    from pff_ros.core.physics.contact import touching_pairs

    held = {i for pair in touching_pairs([strategy.part] * parts, final,
                                         0.06 * strategy.part.mass.radius) for i in pair}
    off = set(np.flatnonzero(dang > strategy.predicted.angle_tol).tolist())
    assert off <= held, (dang, held)
    assert np.all(dang <= 2.5 * strategy.predicted.angle_tol), dang
    assert len(off) <= parts // 2
    assert len(final) == parts and len(trajectory) > 10
    if parts > 1:
        worst = max(max_overlap_fraction([strategy.part] * parts, p)[0] for _, p in trajectory)
        assert worst < 0.01
