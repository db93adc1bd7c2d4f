"""The one integrator: the streaming Stepper (the array's tick loop) against one
simulate() call over the same time, both against scipy's Radau, and the iteration cap."""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from pff_ros.core.fields.fields import Radial, Squeeze
from pff_ros.core.geometry.library import load_part
from pff_ros.core.physics.dynamics import (
    STREAMING_RTOL,
    Dynamics,
    FieldRHS,
    SettleRule,
    Stepper,
    characteristic_time,
    simulate,
)

STARTS = np.array([[1.2e-3, 2.5e-3, 0.4], [-2.0e-3, 1.7e-3, 2.9], [0.3e-3, -1.9e-3, 5.1]])
CASES = [("squeeze", Squeeze(0.3, (0.0, 0.0), 1.0)), ("radial", Radial((0.0, 0.0), 1.0))]


def radau(field, part, starts, duration, dynamics):
    """Reference: scipy's implicit Radau IIA on the same right-hand side, tight tolerances."""
    rhs = FieldRHS(field, part, dynamics)
    out = []
    for pose in starts:
        y0 = np.concatenate([part.centroid_world(pose[None])[0], [pose[2]]])
        sol = solve_ivp(
            lambda t, y: rhs(y[None], np.array([t]))[0],
            (0.0, duration),
            y0,
            method="Radau",
            rtol=1e-9,
            atol=1e-12 * part.mass.radius,
        )
        assert sol.success, sol.message
        y = sol.y[:, -1]
        out.append(part.pose_from_centroid(y[None, :2], y[None, 2])[0])
    return np.array(out)


def angle_gap(a, b):
    return np.abs(np.remainder(a - b + np.pi, 2 * np.pi) - np.pi)


@pytest.mark.parametrize("name, field", CASES)
def test_stream_of_ticks_matches_one_simulate_call_and_radau(name, field):
    """100 ticks of the streaming stepper (the array node's loop) land where one simulate
    call over the same time lands, and both where Radau (rtol 1e-9) lands: within 1 % of
    the part radius and 0.01 rad, the accuracy their 2e-3 local tolerance buys."""
    part = load_part("l_shape")
    dyn = Dynamics()
    duration = 3.0 * characteristic_time(field, part, dyn)  # mid-approach: still moving
    ref = radau(field, part, STARTS, duration, dyn)
    one = simulate(
        field,
        part,
        STARTS,
        duration,
        dyn,
        SettleRule(rtol=STREAMING_RTOL),
        stop_when_settled=False,
    )
    stepper = Stepper(part, STARTS, dyn)
    for _ in range(100):
        stats = stepper.advance(field, duration / 100)
        assert not stats.capped
    ticks = stepper.poses
    r = part.mass.radius
    moved = np.linalg.norm(part.centroid_world(ref) - part.centroid_world(STARTS), axis=1)
    assert moved.min() > 0.1 * r  # the comparison is over real motion
    for got in (one.final, ticks):
        dpos = np.linalg.norm(part.centroid_world(got) - part.centroid_world(ref), axis=1)
        assert dpos.max() < 1e-2 * r, (name, dpos / r)
        assert angle_gap(got[:, 2], ref[:, 2]).max() < 1e-2
    dpos = np.linalg.norm(part.centroid_world(one.final) - part.centroid_world(ticks), axis=1)
    assert dpos.max() < 1e-2 * r


@pytest.mark.slow
def test_tight_simulate_converges_to_radau():
    """At a tight local tolerance simulate agrees with Radau to 1e-4 part radii: the
    error control, not the method, sets the accuracy."""
    part = load_part("l_shape")
    field = CASES[0][1]
    duration = 3.0 * characteristic_time(field, part, Dynamics())
    ref = radau(field, part, STARTS, duration, Dynamics())
    res = simulate(
        field, part, STARTS, duration, Dynamics(), SettleRule(rtol=1e-7), stop_when_settled=False
    )
    dpos = np.linalg.norm(part.centroid_world(res.final) - part.centroid_world(ref), axis=1)
    assert dpos.max() < 1e-4 * part.mass.radius
    assert angle_gap(res.final[:, 2], ref[:, 2]).max() < 1e-4


def test_iteration_cap_is_reported_not_silent():
    part = load_part("l_shape")
    field = CASES[1][1]
    res = simulate(field, part, STARTS, 50.0, max_iterations=3)
    assert res.capped and res.end_time < 50.0
    full = simulate(field, part, STARTS, 50.0, stop_when_settled=False)
    assert not full.capped and full.end_time == pytest.approx(50.0)
    stepper = Stepper(part, STARTS, max_iterations=2)
    stats = stepper.advance(field, 50.0)
    assert stats.capped and stats.iterations == 2
    assert not Stepper(part, STARTS).advance(field, 0.01).capped


def test_stepper_keeps_still_under_no_field_and_a_new_field_refreshes_jacobians():
    part = load_part("chip_4x2mm")
    stepper = Stepper(part, STARTS)
    before = stepper.poses.copy()
    assert stepper.advance(None, 1.0).iterations == 0
    np.testing.assert_array_equal(stepper.poses, before)
    a, b = Squeeze(0.0), Squeeze(np.pi / 2)
    stepper.advance(a, 0.01)
    assert (stepper.stepper.age < 10**9).all()
    stepper.advance(b, 0.01)
    # a fresh Jacobian for the new field: one accepted step per member since the refresh
    assert (stepper.stepper.age <= 3).all()


def test_settled_part_under_stepper_stays_at_the_simulated_equilibrium():
    """Ticks from a settled state do not drift: the streamed equilibrium is simulate's."""
    part = load_part("rect_3x1")
    field = Squeeze(0.0)
    res = simulate(
        field, part, STARTS, None, Dynamics(), SettleRule(rtol=STREAMING_RTOL, max_time_factor=1e4)
    )
    assert res.settled.all()
    stepper = Stepper(part, res.final)
    for _ in range(50):
        stepper.advance(field, 0.05)
    cy = part.centroid_world(stepper.poses)[:, 1]
    assert np.abs(cy).max() < 1e-3 * part.mass.radius
    half_turn_gap = np.abs(
        np.remainder(stepper.poses[:, 2] - res.final[:, 2] + np.pi / 2, np.pi) - np.pi / 2
    )
    assert half_turn_gap.max() < 1e-3
