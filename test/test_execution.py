"""Execution logic without DDS: step timing, the run sequencer, the monitor's decisions
and its one restart policy, the success predicate and the morph-streaming policy."""

import math

import numpy as np
import pytest

from pff_ros.core.devices import load_device
from pff_ros.core.devices.compiler import NotRealisableError, morph_refusal
from pff_ros.core.fields.fields import Morph, Squeeze
from pff_ros.core.geometry.library import load_part
from pff_ros.core.planning.plan_context import DeviceContext, PlanningError
from pff_ros.core.run.engine import step_starts
from pff_ros.core.run.execution import (
    CompiledStrategy,
    ExecutionMonitor,
    RestartPolicy,
    StrategyRun,
    run_report,
    strategy_workspace,
)
from pff_ros.core.run.strategy import Prediction, Step, Strategy


def _strategy(device="microcilia", durations=(2.0, 3.0, 5.0)):
    part = load_part("rect_3x1")
    angles = [0.0, math.pi / 2, 0.0]
    steps = [Step(Squeeze(a), d) for a, d in zip(angles, durations)]
    pred = Prediction(np.array([[0.0, 0.0, 0.0]]), 2, 1e-5, 0.02)
    meta = {"step_orientations": [[0.0], [0.0], [0.0]]}
    return Strategy(part, steps, device, "squeeze", predicted=pred, metadata=meta)


def test_step_boundaries_are_the_running_sums_of_the_durations():
    np.testing.assert_allclose(step_starts([2.0, 3.0, 5.0]), [0.0, 2.0, 5.0, 10.0])
    c = CompiledStrategy(_strategy(), load_device("microcilia"))
    assert c.total == pytest.approx(10.0)
    assert [c.step_at(t) for t in (0.0, 1.99, 2.0, 4.9, 5.0, 9.99, 10.0, 12.0)] == [
        0,
        0,
        1,
        1,
        2,
        2,
        3,
        3,
    ]
    assert c.time_left(3.0, 1) == pytest.approx((2.0, 7.0))
    assert c.exact


def test_run_sequences_steps_and_ends_done():
    c = CompiledStrategy(_strategy(), load_device("microcilia"))
    run = StrategyRun(c)
    run.start(100.0)
    ticks = [run.tick(100.0 + t) for t in (0.0, 0.5, 2.0, 5.0, 10.0)]
    assert [t.kind for t in ticks] == ["step", "step", "step", "step", "done"]
    assert [t.step for t in ticks[:4]] == [0, 0, 1, 2]
    assert [t.new_step for t in ticks[:4]] == [True, False, True, True]
    assert ticks[0].boundary_in == pytest.approx(2.0) and ticks[1].boundary_in == pytest.approx(
        1.5
    )
    np.testing.assert_array_equal(ticks[2].command, c.steps[1][1].command)


def test_a_late_tick_lengthens_a_step_but_never_shortens_or_skips_the_next():
    """Durations 2, 3, 5 s.  The tick that ends step 1 comes 1 s late: step 2 still gets
    its 3 s from then.  A tick 20 s late (a stalled node) starts step 3, not the end."""
    c = CompiledStrategy(_strategy(), load_device("microcilia"))
    run = StrategyRun(c)
    run.start(0.0)
    assert run.tick(0.0).step == 0
    late = run.tick(3.0)  # step 1 was due to end at 2.0
    assert late.step == 1 and late.new_step and late.boundary_in == pytest.approx(3.0)
    assert run.tick(5.5).step == 1  # on the absolute schedule, step 2 would run
    stalled = run.tick(26.0)
    assert stalled.step == 2 and stalled.new_step and stalled.boundary_in == pytest.approx(5.0)
    assert run.tick(30.9).step == 2
    assert run.tick(31.0).kind == "done" and run.tick(40.0).kind == "done"
    back = StrategyRun(c)  # a clock that goes back restarts the running step's time
    back.start(10.0)
    back.tick(10.0)
    assert back.tick(12.5).step == 1
    again = back.tick(1.0)
    assert again.step == 1 and not again.new_step and again.boundary_in == pytest.approx(3.0)


def test_restart_policy_counts_and_resets_on_give_up():
    policy = RestartPolicy(2)
    assert policy.take() and policy.take()
    assert policy.used == 2
    assert not policy.take()  # giving up ...
    assert policy.used == 0  # ... starts the count again (one policy, one rule)
    assert policy.take()


def test_monitor_end_decisions():
    s = _strategy()
    policy = RestartPolicy(1)
    mon = ExecutionMonitor(s, policy)
    good = np.array(
        [[0.0, 0.0, 0.0], [0.0, 0.0, math.pi]]
    )  # 2-fold symmetric: a half turn is the same pose
    assert mon.at_end(good).action == "success"
    bad = np.array([[0.0, 0.0, 0.0], [1e-3, 0.0, 0.0]])
    d = mon.at_end(bad)
    assert d.action == "restart" and d.bad == (1,) and d.level == "warn" and "1/1" in d.message
    d = mon.at_end(bad)
    assert d.action == "give_up" and d.level == "error" and "after 1 restarts" in d.message
    assert policy.used == 0
    assert mon.at_end(np.zeros((0, 3))).action == "unknown"
    assert mon.at_end(None).action == "unknown"
    nan = np.array([[np.nan, np.nan, np.nan]])
    assert mon.at_end(nan).action != "success"  # NaN poses are never success


def test_monitor_step_decisions_share_the_policy():
    s = _strategy()
    policy = RestartPolicy(1)
    mon = ExecutionMonitor(s, policy)
    assert mon.after_step(0, np.array([[0.0, 0.0, 0.01]])).action == "continue"
    assert mon.after_step(0, np.array([[0.0, 0.0, 1.0]])).action == "restart"
    d = mon.after_step(0, np.array([[0.0, 0.0, 1.0]]))
    assert d.action == "give_up" and "after step 1 part(s) [0] are outside" in d.message
    assert policy.used == 0
    assert mon.after_step(0, np.array([[0.0, 0.0, np.nan]])).action == "restart"
    assert mon.after_step(0, np.zeros((0, 3))).action == "continue"  # nothing observed yet


def test_run_restarts_from_the_first_step_when_the_monitor_says_so():
    s = _strategy()
    c = CompiledStrategy(s, load_device("microcilia"))
    run = StrategyRun(c, ExecutionMonitor(s, RestartPolicy(3)))
    run.start(0.0)
    assert run.tick(0.0, None).step == 0
    tick = run.tick(2.5, np.array([[0.0, 0.0, 1.0]]))  # step 1 ended with a wrong orientation
    assert tick.decision.action == "restart" and tick.step == 0 and tick.new_step
    assert run.t0 == 2.5
    good = np.array([[0.0, 0.0, 0.0]])
    assert [run.tick(2.5 + t, good).step for t in (2.0, 5.0)] == [1, 2]
    end = run.tick(2.5 + 10.0, np.array([[5e-3, 0.0, 0.0]]))
    assert end.kind == "restart" and end.decision.action == "restart"
    done = StrategyRun(c, ExecutionMonitor(s, RestartPolicy(3)))
    done.start(0.0)
    done.tick(0.0, None)
    assert [done.tick(t, good).kind for t in (2.0, 5.0, 10.0)] == ["step", "step", "done"]


def test_within_is_pose_errors_within_tolerance_and_rejects_nan():
    s = _strategy()
    pred = s.predicted
    poses = np.array(
        [
            [0.0, 0.0, 0.0],
            [0.9e-5, 0.0, 0.019],
            [1.1e-5, 0.0, 0.0],
            [0.0, 0.0, 0.021],
            [np.nan, 0.0, 0.0],
        ]
    )
    np.testing.assert_array_equal(pred.within(s.part, poses), [True, True, False, False, False])


def test_prediction_describes_half_turn_pairs_in_words():
    one = Prediction(np.array([[0.0, 0.0, 0.3]]), 1)
    two = Prediction(np.array([[0.0, 0.0, 0.3], [0.0, 0.0, 0.3 + math.pi]]), 1)
    three = Prediction(np.array([[0.0, 0.0, 0.3], [0.0, 0.0, 1.0], [0.0, 0.0, 2.0]]), 1)
    assert one.describe() == "one pose"
    assert two.describe() == "2 poses, a half turn apart"
    assert three.describe() == "3 poses"


def test_run_report_marks_misses_and_says_the_outcome():
    s = _strategy()
    starts = np.array([[1e-3, 1e-3, 1.0], [2e-3, 0.0, 2.0]])
    final = np.array([[0.0, 0.0, 0.0], [1e-3, 0.0, 0.0]])
    text, ok = run_report(s, starts, final, "title")
    assert ok.tolist() == [True, False]
    assert text.splitlines()[0] == "title"
    assert "MISSED" in text and "1/2 parts reached the predicted pose" in text


def test_morph_policy_is_one_for_planner_and_compiler():
    """The planner (DeviceContext.realise) and the compiler (CompiledStrategy) refuse
    the same morphs, with the same reason."""
    morph = Morph(Squeeze(0.0), Squeeze(1.0))
    for name in ("ideal", "microcilia", "m_chip_pixel", "m_chip_gen1", "vibratory_plate"):
        dev = load_device(name)
        reason = morph_refusal(dev)
        strategy = Strategy(load_part("rect_3x1"), [Step(morph, 1.0)], name)
        try:
            CompiledStrategy(strategy, dev)
            compiled = None
        except NotRealisableError as exc:
            compiled = str(exc)
        try:
            DeviceContext(dev).realise([morph])
            planned = None
        except PlanningError as exc:
            planned = str(exc)
        if reason is None:
            assert compiled is None and planned is None, name
        else:
            assert planned == reason and compiled == f"step 1: {reason}", name
    assert morph_refusal(load_device("ideal")) is None
    assert "binary" in morph_refusal(load_device("microcilia"))


def test_strategy_workspace_falls_back_to_the_ideal_area():
    s = _strategy(device="no_such_device")
    ws = strategy_workspace(s)
    assert (ws.xmin, ws.xmax) == (-0.01, 0.01)
    assert strategy_workspace(_strategy()) == load_device("microcilia").workspace


def test_the_compilers_intake_keeps_the_newest_and_queues_behind_a_run():
    """Without ROS: strategies arrive 1, 2, 3; only the newest loads, one that compiled
    for another device or arrived during a run does not, and ~/execute says why not."""
    from pff_ros.core.run.run_control import Intake, execute_refusal

    class Compiled:
        def __init__(self, device):
            self.device = device

    dev, other = object(), object()
    intake = Intake()
    first, second = intake.arrive(), intake.arrive()
    assert intake.outcome(second) is None  # still compiling
    assert intake.decide(first, Compiled(dev), dev, False)[0] == "superseded"
    assert intake.decide(second, Compiled(other), dev, False)[0] == "superseded"
    assert intake.decide(second, Compiled(dev), dev, True)[0] == "queued"
    assert intake.decide(second, ValueError("bad field"), dev, False) == ("refused", "bad field")
    intake.record(second, ("refused", "bad field"))
    assert intake.outcome(first) == ("none", "") and intake.outcome(second)[0] == "refused"
    assert "was refused: bad field" in execute_refusal(intake.outcome(second), 30, True, False)
    assert "still compiling" in execute_refusal(None, 30, True, False)
    assert "no strategy loaded" in execute_refusal(("loaded", ""), 30, False, False)
    assert execute_refusal(("loaded", ""), 30, True, False) is None
    third = intake.arrive()
    assert intake.decide(third, Compiled(dev), dev, False)[0] == "loaded"


def test_run_control_reports_the_end_of_a_run_before_loading_what_came_during_it():
    from pff_ros.core.run.run_control import RunControl

    dev = load_device("microcilia")
    ctl = RunControl(max_restarts=2)
    assert (ctl.state, ctl.loaded) == ("idle", None)
    report = ctl.load(CompiledStrategy(_strategy(), dev), dev.name)
    assert ctl.state == "ready" and report.message.startswith("loaded a squeeze strategy: 3")
    assert ctl.start(0.0, False, dev.name) is None and ctl.running
    ctl.queued = CompiledStrategy(_strategy(durations=(1.0,)), dev)
    ctl.stop("aborted", "aborted on request")
    assert (ctl.state, ctl.message, ctl.run) == ("aborted", "aborted on request", None)
    assert ctl.load_queued(dev).values["steps"] == 1 and ctl.state == "ready"
    assert ctl.queued is None and len(ctl.loaded.steps) == 1
    # a strategy queued behind a run is the one the next start runs
    ctl.start(0.0, False, dev.name)
    ctl.queued = CompiledStrategy(_strategy(durations=(2.0, 2.0)), dev)
    assert ctl.start(5.0, True, dev.name).values["steps"] == 2
    assert len(ctl.run.compiled.steps) == 2 and ctl.run.monitor is not None
    assert "unchecked" in ctl.finish(type("D", (), {"action": "unknown"})())
    assert ctl.checked is False


def test_run_control_says_the_array_is_gone_after_its_timeout_of_silence_in_a_run():
    from pff_ros.core.run.run_control import RunControl

    dev = load_device("microcilia")
    ctl = RunControl()
    ctl.load(CompiledStrategy(_strategy(), dev), dev.name)
    assert ctl.array_gone(100.0, 2.0) is None  # not running: not watched
    ctl.start(0.0, False, dev.name, steady_now=10.0)
    assert ctl.array_gone(11.9, 2.0) is None  # the run began 1.9 s ago
    ctl.heard_from_array(11.5)
    assert ctl.last_heard == 11.5
    assert ctl.array_gone(13.4, 2.0) is None
    text = ctl.array_gone(13.6, 2.0)
    assert text.startswith("run failed: the array is gone (no parts/poses for 2.1 s")
    assert ctl.array_gone(1e6, 0.0) is None  # 0: not watched
    # the device changes: the loaded strategy compiles again for the new one
    again = ctl.recompiled(load_device("m_chip_pixel"), False)
    assert again.device.name == "m_chip_pixel" and again.strategy is ctl.loaded.strategy
    assert RunControl().recompiled(dev, False) is None


def test_verification_stops_after_a_first_chunk_that_fails_and_else_runs_the_rest_at_once():
    """A prediction no start reaches: the check ends after its first chunk; a true one:
    every start runs, with the report of the starts all run together."""
    import dataclasses

    from pff_ros.core.run.strategy import Prediction, Step, Strategy
    from pff_ros.core.run.verification import verify

    part = load_part("chip_4x2mm")
    good = Strategy(part, [Step(Squeeze(0.0), 30.0)], "ideal", "squeeze",
                    predicted=Prediction(np.zeros((1, 3)), 2, 1e9, 0.05))
    wrong = dataclasses.replace(good, predicted=Prediction(
        np.array([[0.0, 0.0, 1.0]]), 2, 1e9, 0.05))
    whole = verify(good, 120, 3)
    chunked = verify(good, 120, 3, stop_at_failure=True, chunk=40)
    assert chunked.trials == whole.trials == 120
    assert (chunked.successes, chunked.worst_angle_error) == (whole.successes,
                                                              whole.worst_angle_error)
    stopped = verify(wrong, 120, 3, stop_at_failure=True, chunk=40)
    assert stopped.trials == 40 and stopped.successes < 40


@pytest.mark.slow
def test_verification_on_a_device_with_a_rim_runs_with_contacts():
    """A squeeze onto a line beyond microcilia's right rim drives every part into the rim
    (it is no push, so the plain run ignores the rim).  Verification against where the
    free parts end (past the rim) fails every start: it ran them with contacts, and there
    they stop at the rim."""
    from pff_ros.core.run.engine import realised_fields
    from pff_ros.core.run.execution import execute
    from pff_ros.core.run.verification import verify

    dev = load_device("microcilia")
    part = load_part("chip_4x2mm")
    ws = dev.workspace
    line = Squeeze(math.pi / 2, (ws.xmax + 3e-3, 0.0), dev.force_per_area)
    s = Strategy(part, [Step(line, 10.0)], dev.name, "squeeze", dev.dynamics)
    starts = ws.random_starts(part, 5, np.random.default_rng(3))  # verify's starts, seed 3
    real = realised_fields(s)  # what verification runs
    free, _ = execute(s, starts, fields=real)
    walled, _ = execute(s, starts, fields=real, contacts="walls")
    assert np.all(part.centroid_world(free)[:, 0] > ws.xmax)
    assert np.all(part.centroid_world(walled)[:, 0] < ws.xmax - 0.9e-3)  # half its width
    s.predicted = Prediction(free, 2, 1e-5, 0.01)
    assert verify(s, 5, 3).successes == 0
    s.predicted = Prediction(walled, 2, 1e-5, 0.01)
    assert verify(s, 5, 3).successes == 5
