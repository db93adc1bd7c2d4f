"""Magnitude by duty cycle on binary arrays (issue 24, section 2).

References: the frame pattern against the linear ramp it must follow (Bresenham's
discrepancy below one frame); the frames' time average against the coefficients the
field asks for; the frame-by-frame run against the averaged field's simulation, within
the ripple measured on the same part.
"""

import math

import numpy as np
import pytest

from pff_ros.core.devices import cell_targets, decompose, load_device, parse_device
from pff_ros.core.devices.compiler import compile_field, realised_from_command
from pff_ros.core.devices.duty import DutyCycle, frame_pattern, ripple, run_frames
from pff_ros.core.fields.fields import Radial, Squeeze
from pff_ros.core.geometry.library import load_part
from pff_ros.core.physics.dynamics import PLANNING_SETTLE, simulate


@pytest.mark.parametrize("n", [2, 5, 8, 16])
def test_frame_pattern_spreads_each_actuators_share_evenly(n, rng):
    levels = rng.integers(0, n + 1, size=(7, 9))
    phase = rng.integers(0, n, size=(7, 9))
    on = frame_pattern(levels, n, phase)
    assert on.shape == (n, 7, 9)
    assert np.array_equal(on.sum(axis=0), levels)
    # every stretch of frames holds its share to within one frame (Bresenham)
    for start in range(n):
        rolled = np.roll(on, -start, axis=0)
        count = np.cumsum(rolled, axis=0)
        ramp = levels[None] * np.arange(1, n + 1)[:, None, None] / n
        assert np.all(np.abs(count - ramp) < 1.0 + 1e-12)


def test_a_radial_field_compiles_to_frames_whose_average_is_the_rounded_share():
    mc = load_device("microcilia")
    assert mc.duty_cycle_frames == 8
    field = Radial((0.0, 0.0), 1.0)
    c = compile_field(field, mc)
    n = mc.duty_cycle_frames
    assert c.command.shape == (n, 16, 16, 4) and c.labels[0] == "frame"
    assert set(np.unique(c.command)) <= {0.0, 1.0}
    assert isinstance(c.realised, DutyCycle) and c.realised.n_frames == n
    assert c.realised.frame_s == pytest.approx(1.0 / mc.update_rate_hz)
    share = c.command.mean(axis=0)
    targets = cell_targets(field, mc)
    want = np.clip(decompose(c.scale * targets / mc.force_per_area, mc.directions), 0, 1)
    assert np.abs(share - want).max() <= 1.0 / n + 1e-12
    # the average is what a command of those shares would realise, and what the
    # array driver decodes from the frames
    again = realised_from_command(mc, c.command)
    assert np.allclose(again.average.forces, c.realised.average.forces)
    for a, b in zip(again.frames, c.realised.frames):
        assert np.array_equal(a.forces, b.forces)
    duty = c.errors["duty_cycle"]
    assert duty["frames"] == n and duty["period_s"] == pytest.approx(n / mc.update_rate_hz)
    assert duty["ripple_m"] > 0 and duty["ripple_rad"] > 0
    # squeezes along pixel edges stay single commands
    assert compile_field(Squeeze(0.0, (0.0, 0.0), 1.0), mc).command.shape == (16, 16, 4)


@pytest.mark.slow
def test_frames_end_where_the_average_predicts_within_the_ripple():
    mc = load_device("microcilia")
    part = load_part("chip_4x2mm")
    # R + 0.1 S: a stable pose (the unit radial field alone leaves the die's turn free)
    cycle = compile_field(Radial((0.0, 0.0), 1.0) + 0.1 * Squeeze(0.0, (0.0, 0.0), 1.0),
                          mc).realised
    assert isinstance(cycle, DutyCycle)
    # starts inside one basin: the realised R + 0.1 S holds the die at two orientations
    # of near-equal basins, and the ripple may carry a start near their border across
    rng = np.random.default_rng(4)
    rest = simulate(cycle.average, part, mc.workspace.random_starts(part, 1, rng), None,
                    mc.dynamics, PLANNING_SETTLE).final
    starts = rest + rng.uniform(-1, 1, (6, 3)) * [3e-4, 3e-4, 0.05]
    averaged = simulate(cycle.average, part, starts, None, mc.dynamics, PLANNING_SETTLE)
    assert averaged.settled.all()
    framed = run_frames(cycle, part, starts, float(averaged.settle_times.max()) + 2.0,
                        mc.dynamics)
    ripple_m, ripple_rad = ripple(cycle, part, averaged.final, mc.dynamics)
    gap = np.hypot(*(part.centroid_world(framed.final) - part.centroid_world(averaged.final)).T)
    turn = np.abs(np.remainder(framed.final[:, 2] - averaged.final[:, 2] + math.pi, 2 * math.pi)
                  - math.pi)
    assert gap.max() <= ripple_m and turn.max() <= ripple_rad, (gap, ripple_m, turn, ripple_rad)
    # and the ripple is real: the frames do not reproduce the average exactly
    assert gap.max() > 1e-7


def test_duty_cycle_profile_key_is_validated():
    base = {
        "name": "x", "kind": "array",
        "geometry": {"origin": [0, 0], "pitch": [0.001, 0.001], "rows": 4, "cols": 4},
        "control": "pixel", "directions": [[1, 0], [0, 1], [-1, 0], [0, -1]],
        "magnitude": {"mode": "binary"}, "force_per_area": 1.0, "update_rate_hz": 50,
        "dynamics": {"translational_mobility": 0.01, "rotational_mobility": 0.01},
    }
    assert parse_device({**base, "duty_cycle": {"frames": 4}}).duty_cycle_frames == 4
    with pytest.raises(ValueError, match="duty_cycle.frames: an integer from 2 to 64"):
        parse_device({**base, "duty_cycle": {"frames": 1}})
    with pytest.raises(ValueError, match="only binary pixel-controlled arrays"):
        parse_device({**base, "control": "row", "duty_cycle": {"frames": 4}})


@pytest.mark.slow
def test_the_held_pendulum_brings_the_dumbbell_to_one_pose_on_microcilia():
    """The library dumbbell (no 2-fold symmetry, pivot 1.38 mm off its centroid) on the
    duty-cycled pixel grid: a lone R + delta G step about the pixel corner at the centre
    leaves several poses, the held pendulum one - where the continuous pendulum hangs,
    the pivot-to-centroid arm along G (theta 0) - verified frame by frame with
    contacts."""
    from pff_ros.core.planning.durations import size_strategy
    from pff_ros.core.planning.families import pendulum_field
    from pff_ros.core.planning.plan_context import DeviceContext, PlanOptions
    from pff_ros.core.planning.planner import plan

    part = load_part("dumbbell")
    opts = PlanOptions(sizing_starts=256, trials=60)
    ctx = DeviceContext(load_device("microcilia"))
    lone = size_strategy(part, [pendulum_field(ctx.centre, 0.3, ctx.magnitude)], "ufo",
                         ctx, opts, [])
    assert len(lone.predicted.poses) > 1
    result = plan(part, device="microcilia", family="ufo", options=opts)
    s = result.strategy
    kinds = [st.field.type_name for st in s.steps]
    assert kinds[0] == "squeeze" and kinds[2:] == ["squeeze", "coarse_radial"]
    assert s.steps[0].field.angle == pytest.approx(s.steps[2].field.angle + math.pi / 2)
    # the pendulum only has to bring the part into the next squeeze's basin: it ends
    # long before the lone pendulum, which waits for the part to arrive at its equilibrium
    assert s.steps[1].duration < 0.5 * lone.steps[0].duration
    assert len(s.predicted.poses) == 1
    assert abs(math.remainder(s.predicted.poses[0][2], 2 * math.pi)) < 0.02
    assert result.verification.success_rate == 1.0 and result.verification.trials == 60
    assert s.total_duration < 60.0
