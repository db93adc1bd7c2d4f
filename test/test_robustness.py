"""Field analysis, lower bounds, and robustness under uncertainty (§4, §5, §7)."""

import math

import numpy as np
import pytest
from shapely.geometry import Point

from pff_ros.core.analysis.analysis import analyse, connector_angles
from pff_ros.core.fields.fields import Constant, Elliptic, Radial, Scaled, Skewed, Squeeze, Sum
from pff_ros.core.geometry.library import library_part
from pff_ros.core.physics.dynamics import simulate
from pff_ros.core.planning.planner import PlanOptions, plan
from pff_ros.core.run.robustness import (
    RotatedField,
    Uncertainty,
    harden,
    monte_carlo,
    robustness_curve,
    wilson_interval,
)


def separating_field(width=1.5e-3):
    """Fig. 1c: push +y inside the band |x| < width, -y outside (no potential): built from
    skewed minus squeeze terms, whose x components cancel."""

    def side(x0):  # y force (2/3) sign(x - x0), x components cancel
        return Sum(
            [Skewed(math.pi / 2, (x0, 0.0), -2 / 3), Scaled(-1.0, Squeeze(math.pi / 2, (x0, 0.0)))]
        )

    return Sum([Constant((0.0, -1.0)), Scaled(1.5, side(-width)), Scaled(-1.5, side(width))])


def test_potential_test_and_inward_criterion():
    from pff_ros.core.devices import load_device

    ws = load_device("ideal").workspace
    for f in (Squeeze(0.4), Radial((1e-3, 0)), Elliptic((0, 0), (1.0, 2.0), 0.3)):
        assert analyse(f, ws, 1e-3).potential
    assert not analyse(Skewed(math.pi / 2, (0, 0), -2 / 3), ws, 1e-3).potential
    sep = separating_field()
    pts = np.array([[0.0, 0.0], [5e-3, 0.0], [-5e-3, 1e-3]])
    np.testing.assert_allclose(sep(pts), [[0, 1], [0, -1], [0, -1]], atol=1e-12)
    assert not analyse(sep, ws, 1e-3).potential
    disk = Point(0.0, 0.0).buffer(5e-3, 256)
    small, large = analyse(Radial(), disk, 2e-3), analyse(Radial(), disk, 6e-3)
    assert small.inward and small.lemma4
    assert not large.inward and not large.lemma4  # the part radius exceeds the margin


@pytest.mark.slow
def test_prop4_diagonally_skewed_square_has_no_equilibrium():
    square = library_part("square")
    theta = np.linspace(0, 2 * math.pi, 3601)
    for eps in (1.0, -1.0):
        to_force, to_line = connector_angles(square, eps, theta)
        assert np.degrees(to_line.min()) > 83.0  # the paper's figure
        assert np.degrees(to_force.min()) > 30.0  # so never parallel to the force
    # 1.5 s turns the square about 11 rad: no orientation holds it (30 s turned it 217 rad
    # in 39 s of CPU time, for the same two facts)
    res = simulate(
        Skewed(math.pi / 2, (0, 0), 1.0),
        square,
        square.pose_from_centroid([[0.4e-3, 0.0]], [0.2]),
        duration=1.5,
        record=True,
    )
    assert not res.settled[0]
    assert abs(res.trajectories[0][-1, 3] - res.trajectories[0][0, 3]) > 2 * math.pi


def test_rotated_field_lifts_like_the_rotated_part(l_part):
    f = Squeeze(0.2, (1e-3, 0))
    rot = RotatedField(f, 0.5, (0.0, 0.0))
    direct = Squeeze(0.7, (1e-3 * math.cos(0.5), 1e-3 * math.sin(0.5)))
    poses = np.array([[0.5e-3, 0.2e-3, 0.3], [-1e-3, 1e-3, 2.0]])
    a, b = rot.lift(l_part, poses), direct.lift(l_part, poses)
    np.testing.assert_allclose(a.force, b.force, atol=1e-15)
    np.testing.assert_allclose(a.moment, b.moment, atol=1e-18)


@pytest.mark.slow
def test_success_falls_as_actuator_failures_rise():
    s = plan(
        library_part("chip_4x2mm"),
        device="microcilia",
        family="squeeze",
        options=PlanOptions(verify=False),
    ).strategy
    rates = [
        rep.success_probability
        for _, rep in robustness_curve(
            s, "dead_fraction", (0.0, 0.04, 0.3), runs=120, groups=12, seed=5
        )
    ]
    assert rates[0] == 1.0 and rates[0] > rates[1] > rates[2]


def test_wilson_interval():
    lo, hi = wilson_interval(95, 100)
    assert lo < 0.95 < hi and hi - lo < 0.12
    assert wilson_interval(0, 50)[0] == 0.0 and wilson_interval(50, 50)[1] == 1.0


@pytest.mark.slow
def test_hardened_strategy_beats_the_default_on_a_fixed_seed():
    s = plan(
        library_part("rect_3x1"), family="squeeze", options=PlanOptions(verify=False)
    ).strategy
    unc = Uncertainty(magnitude_error=0.5, command_loss=0.6, heartbeat=2.0)
    base = monte_carlo(s, unc, runs=150, groups=15, seed=2)
    hardened, rep = harden(s, unc, target=0.99, runs=150, groups=15, seed=2)
    assert base.success_probability < 0.99
    assert rep.success_probability > base.success_probability
    assert all(h.duration > d.duration for h, d in zip(hardened.steps, s.steps))


@pytest.mark.slow
def test_robust_planning_option_records_its_report():
    opts = PlanOptions(
        robustness=Uncertainty(magnitude_error=0.3, command_loss=0.5, heartbeat=2.0),
        target_success=0.99,
        robustness_runs=100,
        trials=60,
    )
    result = plan(library_part("rect_3x1"), options=opts)
    rep = result.strategy.metadata["robustness"]
    assert rep["runs"] == 100 and 0 <= rep["success_probability"] <= 1
    assert any(n.startswith("robustness:") for n in result.notes)
