"""First-order dynamics: closed-form trajectories, batch consistency, settling."""

import math

import numpy as np
import pytest

from pff_ros.core.fields.fields import Constant, Morph, Squeeze
from pff_ros.core.geometry.part import Part
from pff_ros.core.physics.dynamics import Dynamics, SettleRule, simulate


def test_rectangle_approach_to_squeeze_line_matches_closed_form():
    """Aligned L x H rectangle: speed mt*m while wholly on one side, then
    exponential decay of the offset at rate 2 mt m / H."""
    L, H, m, mt = 3e-3, 1e-3, 2.0, 0.01
    rect = Part([[[-L / 2, -H / 2], [L / 2, -H / 2], [L / 2, H / 2], [-L / 2, H / 2]]])
    x0 = 2e-3
    res = simulate(
        Squeeze(0.0, magnitude=m), rect, [[0.0, x0, 0.0]], dynamics=Dynamics(mt, mt), record=True
    )
    traj = res.trajectories[0]
    t, y = traj[:, 0], traj[:, 2]
    t_cross = (x0 - H / 2) / (mt * m)
    expect = np.where(
        t < t_cross, x0 - mt * m * t, H / 2 * np.exp(-2 * mt * m / H * (t - t_cross))
    )
    assert np.abs(y - expect).max() < 1e-4 * H
    assert res.settled[0]
    assert res.steps < 1000  # no step-size collapse at the discontinuity (h_min would need ~1e9)


def test_morph_of_constants_moves_by_the_mean_force():
    part = Part([[[0, 0], [1e-3, 0], [1e-3, 1e-3], [0, 1e-3]]])
    f0, f1, T, mt = np.array([1.0, 0.0]), np.array([0.0, 2.0]), 0.5, 0.01
    res = simulate(
        Morph(Constant(f0), Constant(f1)), part, [[0, 0, 0]], duration=T, dynamics=Dynamics(mt, mt)
    )
    np.testing.assert_allclose(res.final[0, :2], mt * T * (f0 + f1) / 2, rtol=1e-6)
    assert res.final[0, 2] == pytest.approx(0.0, abs=1e-12)


@pytest.mark.slow
def test_batch_equals_individual_runs(l_part, rng):
    starts = np.column_stack([rng.uniform(-2e-3, 2e-3, (5, 2)), rng.uniform(0, 2 * math.pi, 5)])
    field = Squeeze(0.3)
    batch = simulate(field, l_part, starts)
    for k, s in enumerate(starts):
        one = simulate(field, l_part, [s])
        np.testing.assert_allclose(batch.final[k], one.final[0], atol=1e-12)
        assert batch.settle_times[k] == pytest.approx(one.settle_times[0])


def test_settle_rule_and_fixed_duration(l_part):
    res = simulate(Squeeze(0.0), l_part, [[0, 3e-3, 0.5]], duration=0.05)
    assert not res.settled[0] and math.isnan(res.settle_times[0])
    assert res.end_time == pytest.approx(0.05)
    res = simulate(
        Squeeze(0.0), l_part, [[0, 3e-3, 0.5]], settle=SettleRule(speed_tol=1e-7, dwell=0.5)
    )
    assert res.settled[0] and res.settle_times[0] > 0


def test_bad_inputs_are_named(l_part):
    with pytest.raises(ValueError, match="shape"):
        simulate(Squeeze(0.0), l_part, [[0, 0]])
    with pytest.raises(ValueError, match="finite"):
        simulate(Squeeze(0.0), l_part, [[0, np.nan, 0]])
    with pytest.raises(ValueError, match="time-varying"):
        simulate(Morph(Squeeze(0), Squeeze(1)), l_part, [[0, 0, 0]])
    with pytest.raises(ValueError, match="translational_mobility"):
        Dynamics(-1.0, 1.0)
