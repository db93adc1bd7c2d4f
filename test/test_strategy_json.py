"""The pff_ros/strategy/1 JSON contract: round trips and errors with JSON paths."""

import copy
import json
import math

import numpy as np
import pytest

from pff_ros.core.fields.fields import Radial, Squeeze
from pff_ros.core.physics.dynamics import Dynamics
from pff_ros.core.run.execution import execute
from pff_ros.core.run.strategy import Prediction, Step, Strategy, pose_errors


def sample_strategy(part):
    steps = [Step(Squeeze(0.0), 2.0), Step(Radial() + 0.1 * Squeeze(math.pi / 4), 3.0)]
    return Strategy(
        part,
        steps,
        device="ideal",
        family="custom",
        dynamics=Dynamics(0.01, 0.02),
        predicted=Prediction(np.array([[0.0, 0.0, 0.5]]), 1, 1e-4, 0.05),
    )


def test_round_trip_is_exact(l_part):
    s = sample_strategy(l_part)
    text = s.dumps()
    back = Strategy.loads(text)
    assert back.to_json() == json.loads(text)
    assert json.loads(text)["schema"] == "pff_ros/strategy/1"
    assert set(json.loads(text)) == {
        "schema",
        "part",
        "device",
        "family",
        "dynamics",
        "steps",
        "predicted",
    }


@pytest.mark.parametrize(
    "edit, message",
    [
        (
            lambda d: d["steps"][1]["field"]["terms"][1]["field"].update(angle="x"),
            "steps[1].field.terms[1].field.angle: expected a number",
        ),
        (
            lambda d: d["steps"][0]["field"].update(type="vortex"),
            "steps[0].field.type: unknown field type 'vortex'",
        ),
        (lambda d: d["steps"][0]["field"].pop("through"), "steps[0].field.through: missing"),
        (
            lambda d: d["steps"][0]["field"].update(through=[1, 2, 3]),
            "steps[0].field.through: expected a list of 2",
        ),
        (lambda d: d["steps"][0].update(duration=float("nan")), "steps[0].duration: not finite"),
        (lambda d: d["steps"][0].update(duration=-1), "steps[0].duration: must be > 0"),
        (lambda d: d.update(schema="pff_ros/strategy/0"), "schema: expected 'pff_ros/strategy/1'"),
        (lambda d: d.pop("dynamics"), "strategy.dynamics: missing"),
        (lambda d: d["predicted"].update(symmetry_order=0), "predicted.symmetry_order"),
        (lambda d: d.update(steps=[]), "steps: expected a non-empty list"),
        (
            lambda d: d["part"].update(polygons=[[[0, 0], [1, 1]]]),
            "part.polygons[0]: expected a ring [[x, y], ...] of at least 3 points",
        ),
        (
            lambda d: d["steps"][0]["field"].update(magnitud=1),
            "steps[0].field.magnitud: unknown key",
        ),
    ],
)
def test_errors_name_the_json_path(l_part, edit, message):
    d = copy.deepcopy(sample_strategy(l_part).to_json())
    edit(d)
    with pytest.raises(ValueError) as err:
        Strategy.from_json(d)
    assert message in str(err.value)


def test_invalid_json_text_is_reported():
    with pytest.raises(ValueError, match="invalid JSON at line 1"):
        Strategy.loads("{not json")


@pytest.mark.slow
def test_execute_and_pose_errors_up_to_symmetry(square):
    """Two orthogonal squeezes centre the square at the origin with a diagonal on
    the lines: every start ends at the same pose modulo 90 degrees."""
    s = Strategy(
        square,
        [Step(Squeeze(0.0), 3.0), Step(Squeeze(math.pi / 2), 3.0), Step(Squeeze(0.0), 3.0)],
        predicted=Prediction(square.pose_from_centroid([[0, 0]], [math.pi / 4]), 4, 1e-5, 1e-3),
    )
    rng = np.random.default_rng(3)
    starts = np.column_stack([rng.uniform(-3e-3, 3e-3, (10, 2)), rng.uniform(0, 2 * math.pi, 10)])
    final, results = execute(s, starts)
    dpos, dang = pose_errors(square, final, s.predicted)
    assert dpos.max() < 1e-5 and dang.max() < 1e-3
    assert len(results) == 3


def test_the_typed_report_reads_what_the_planner_wrote():
    from pff_ros.core.run.strategy import PlanReport

    meta = {"notes": ["a", "b"], "clearance": {"min": 0.05, "steps": [0.05, 3.14]},
            "step_orientations": [[0.1, 3.2], [0.1]], "durations": {"sample": 2000},
            "complete": False, "reason": "x is free",
            "reachable": {"poses": [{"pose": [0.001, 0.0, 0.5], "share": 0.75}]},
            "cells": 16, "capacity": 6}
    r = PlanReport.of(meta)
    assert r.notes == ("a", "b") and r.clearance == 0.05 and r.durations_sample == 2000
    assert r.step_orientations == ((0.1, 3.2), (0.1,)) and r.complete is False
    assert r.reason == "x is free" and r.pose_shares == {(0.001, 0.0, 0.5): 0.75}
    assert (r.cells, r.capacity) == (16, 6)
    empty = PlanReport.of({})
    assert empty.clearance is None and empty.complete is None and empty.pose_shares == {}
    assert PlanReport.of({"capacity": "6"}).capacity is None
