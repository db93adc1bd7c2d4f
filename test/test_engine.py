"""The run engine (core/run/engine.py): schedules, the free and the contact engine, the
recorder, and the realised fields a strategy carries."""

import math
import pickle

import numpy as np
import pytest

from pff_ros.core.devices import load_device
from pff_ros.core.devices.compiler import compile_field
from pff_ros.core.devices.duty import DutyCycle
from pff_ros.core.fields.fields import Constant, Squeeze
from pff_ros.core.geometry.library import load_part
from pff_ros.core.physics.contact import TICK_TAUS, ContactWorld
from pff_ros.core.physics.dynamics import characteristic_time
from pff_ros.core.run.engine import (
    REST_TOL,
    RestRule,
    Schedule,
    realised_fields,
    run_contacts,
    run_free,
    run_independent,
)
from pff_ros.core.run.strategy import Step, Strategy

DEV = load_device("microcilia")
PART = load_part("rect_3x1")


def _strategy():
    steps = [Step(Squeeze(a), d) for a, d in ((0.0, 2.0), (math.pi / 2, 3.0))]
    return Strategy(PART, steps, "microcilia", "squeeze", dynamics=DEV.dynamics)


def test_a_schedule_is_the_strategys_steps_as_the_device_realises_them():
    s = _strategy()
    sch = Schedule.of(s)
    assert sch.durations == (2.0, 3.0) and sch.total == 5.0
    np.testing.assert_allclose(sch.starts, [0.0, 2.0, 5.0])
    pts = np.random.default_rng(0).uniform(-4e-3, 4e-3, (50, 2))
    for step, real in zip(s.steps, sch.fields):  # the compiler's realisation, step by step
        np.testing.assert_allclose(real(pts), compile_field(step.field, DEV).realised(pts))
    ideal = Schedule.of(s, device="ideal")
    assert all(a is st.field for a, st in zip(ideal.fields, s.steps))
    with pytest.raises(ValueError, match="2 fields but 1 durations"):
        Schedule((Squeeze(0.0), Squeeze(1.0)), (1.0,))


def test_a_strategy_carries_its_realised_fields_while_its_steps_stay_the_same():
    s = _strategy()
    first = realised_fields(s)
    again = realised_fields(s)
    assert all(a is b for a, b in zip(first, again))  # carried, not recomputed
    assert pickle.loads(pickle.dumps(s)).realised == {}  # travels without them
    s.steps[1] = Step(Squeeze(0.3), 3.0)
    third = realised_fields(s)
    assert third[1] is not first[1]
    pts = np.array([[1e-3, 2e-3], [-2e-3, 5e-4]])
    fresh = compile_field(Squeeze(0.3), DEV).realised
    mean = getattr(third[1], "average", third[1])  # a duty cycle: compare the means
    np.testing.assert_allclose(mean(pts), getattr(fresh, "average", fresh)(pts))


def test_the_contact_engine_runs_a_duty_cycle_frame_by_frame():
    """A radial field on microcilia is a duty cycle.  A part alone in the middle never
    touches the rim, so the contact engine must end where the free engine's
    frame-by-frame run does (not where the average takes it), in one tick per frame."""
    from pff_ros.core.devices.duty import run_frames
    from pff_ros.core.fields.fields import Radial

    cycle = compile_field(Radial(DEV.workspace.centre), DEV).realised
    assert isinstance(cycle, DutyCycle)
    start = PART.pose_from_centroid(np.array([[4e-4, -3e-4]]), np.array([0.4]))
    duration = 7.3 * cycle.frame_s  # ends within a frame: the last tick is shorter
    framed = run_frames(cycle, PART, start, duration, DEV.dynamics)
    averaged = run_free(Schedule((cycle.average,), (duration,)), PART, start,
                        DEV.dynamics)[0]
    world = ContactWorld([PART], start, DEV.workspace, DEV.boundary, DEV.dynamics)
    res = run_contacts([world], Schedule((cycle,), (duration,)),
                       tau=lambda f: characteristic_time(f, PART, DEV.dynamics))[0][0]
    tau = characteristic_time(cycle.average, PART, DEV.dynamics)
    per_frame = math.ceil(cycle.frame_s / (TICK_TAUS * tau))
    assert res.steps == math.ceil(duration / (cycle.frame_s / per_frame) - 1e-9)
    np.testing.assert_allclose(res.final[:, :2], framed.final[:, :2], atol=2e-7)
    assert abs(math.remainder(res.final[0, 2] - framed.final[0, 2], 2 * math.pi)) < 1e-5
    # the frames are not their average: the run would not tell them apart otherwise
    gap = np.hypot(*(PART.centroid_world(res.final) - PART.centroid_world(averaged)).T)
    assert gap.max() > 1e-7


def test_with_no_contact_the_contact_engine_ends_where_the_free_engine_does():
    """One part alone in the middle of the device, a squeeze that never brings it near
    the rim: the contact solver has nothing to change (the contact module's claim)."""
    s = _strategy()
    start = PART.pose_from_centroid(np.array([[3e-4, -2e-4]]), np.array([0.4]))
    sch = Schedule((Squeeze(0.0), Squeeze(0.6)), (2.0, 3.0))  # no unstable start
    final_free, _ = run_free(sch, PART, start, s.dynamics)
    world = ContactWorld([PART], start, DEV.workspace, DEV.boundary, s.dynamics)
    res = run_contacts([world], sch, tau=lambda f: characteristic_time(f, PART, s.dynamics),
                       check_every=5, record_every=3)[0]
    assert len(res) == 2
    np.testing.assert_allclose(res[-1].final[:, :2], final_free[:, :2], atol=2e-7)
    assert abs(math.remainder(res[-1].final[0, 2] - final_free[0, 2], 2 * math.pi)) < 1e-4
    assert res[-1].max_overlap == 0.0 and not res[-1].lost.any()
    # the tick rule: ticks of at most TICK_TAUS characteristic times
    tau = characteristic_time(sch.fields[0], PART, s.dynamics)
    assert res[0].steps == math.ceil(2.0 / (TICK_TAUS * tau))
    # the recorder: the start, every third tick and the last, times in order
    rows = res[0].trajectories[0]
    assert len(rows) == 1 + len(range(0, res[0].steps, 3)) + ((res[0].steps - 1) % 3 != 0)
    assert rows[0, 0] == 0.0 and rows[-1, 0] == pytest.approx(2.0)
    assert np.all(np.diff(rows[:, 0]) > 0)


def test_a_step_of_unknown_length_ends_once_every_part_rests_against_the_wall():
    """A constant push into the rim: each start ends pressed on the wall, the step stops
    early, and the settle times lie within it."""
    starts = PART.pose_from_centroid(np.array([[0.0, 0.0], [1e-3, 2e-3]]),
                                     np.array([0.2, 1.3]))
    push = Constant((1.0, 0.0))
    res = run_independent(PART, starts, [push], [None], DEV.workspace, DEV.boundary,
                          DEV.dynamics)[0]
    tau = characteristic_time(push, PART, DEV.dynamics)
    assert res.settled.all() and res.end_time < 1e4 * tau
    assert np.all(res.settle_times <= res.end_time)
    right = PART.centroid_world(res.final)[:, 0]
    assert np.all(right > DEV.workspace.xmax - 1.1 * PART.mass.radius)  # at the rim
    assert RestRule(REST_TOL, 2.0).cap_taus == 1e4
