"""How plans size their steps and keep clearance (issue 24, sections 3 and 4).

- ``arrival_times`` of :func:`simulate` against the recorded trajectories (second method);
- the step-stride bound: a squeeze line crossed in one integration step turned 3 of 2,000
  trapezoids the wrong way; a run at 1e-8 tolerance is the reference;
- rare outcomes are left out of the prediction only within 1 - success_share;
- the default 2 deg clearance, soft, against Goldberg's own bisection of the largest
  clearance within reach.
"""

import dataclasses
import math

import numpy as np
import pytest

from pff_ros.core.analysis.equilibria import squeeze_analysis, symmetry_period
from pff_ros.core.analysis.goldberg import ClearanceError, plan_orienting
from pff_ros.core.devices import Workspace
from pff_ros.core.fields.fields import Squeeze
from pff_ros.core.geometry.library import load_part
from pff_ros.core.geometry.part import Part
from pff_ros.core.physics.dynamics import DEFAULT_SETTLE, PLANNING_SETTLE, Dynamics, simulate
from pff_ros.core.planning.durations import served_clusters
from pff_ros.core.planning.families import orienting_plan
from pff_ros.core.planning.plan_context import PlanningError, PlanOptions
from pff_ros.core.planning.planner import plan

#: A perturbed pentagon: its shortest field plan (2 squeezes) keeps 0.24 deg; one more
#: squeeze keeps 11.4 deg.
PENTAGON = [[1406.4, -34.9], [383.0, 1311.1], [-1219.1, 898.3], [-1204.5, -1065.8],
            [494.3, -1316.1]]
#: A perturbed hexagon that keeps at most 0.88 deg within two extra squeezes.
HEXAGON = [[1526.9, 20.6], [749.6, 1322.0], [-756.1, 1301.7], [-1481.9, 4.7],
           [-730.9, -1309.8], [780.4, -1292.5]]


def _part(vertices_um, name):
    return Part([np.array(vertices_um) * 1e-6], name=name)


def test_arrival_times_match_the_recorded_trajectories(rng):
    part = load_part("l_shape")
    ws = Workspace(-0.005, -0.005, 0.005, 0.005)
    starts = ws.random_starts(part, 8, rng)
    band = (2e-5, 5e-3)
    res = simulate(Squeeze(0.3, (0.0, 0.0), 1.0), part, starts, None, Dynamics(),
                   PLANNING_SETTLE, record=True, arrival_band=band)
    for i, tr in enumerate(res.trajectories):
        cents = part.centroid_world(tr[:, 1:])
        d = np.hypot(*(cents - cents[-1]).T)
        outside = (d > band[0]) | (np.abs(tr[:, 3] - tr[-1, 3]) > band[1])
        last = np.flatnonzero(outside)
        expected = tr[last[-1] + 1, 0] if len(last) else 0.0
        assert res.arrival_times[i] == pytest.approx(expected, abs=1e-12)
        assert res.arrival_times[i] <= res.settle_times[i]
    # a part that starts where it settles has arrived at once
    again = simulate(Squeeze(0.3, (0.0, 0.0), 1.0), part, res.final, None, Dynamics(),
                     PLANNING_SETTLE, arrival_band=band)
    assert np.all(again.arrival_times == 0.0)


@pytest.mark.slow
def test_a_squeeze_line_is_not_crossed_in_one_stride():
    """The state that turned the wrong way under the planning tolerance before each step's
    stride was bounded (3.80 deg instead of 100.16 deg); reference: tolerance 1e-6."""
    part = load_part("trapezoid")
    start = np.array([[-0.00558169, -0.00087433, 0.17738966]])
    field = Squeeze(0.5 * math.pi, (0.0, 0.0), 1.0)
    fast = simulate(field, part, start, None, Dynamics(), PLANNING_SETTLE)
    fine = simulate(field, part, start, None, Dynamics(),
                    dataclasses.replace(DEFAULT_SETTLE, rtol=1e-6))
    gap = math.remainder(fast.final[0, 2] - fine.final[0, 2], math.pi)
    assert abs(gap) < 1e-3, math.degrees(gap)


def test_served_clusters_keep_the_share():
    reps = [[None, None, 1, w] for w in (3.0, 1990.0, 5.0, 2.0)]
    kept, rare = served_clusters(reps, 0.999)
    # 0.999 of 2,000 is 1,998: 1,990 + 5 + 3
    assert [r[3] for r in kept] == [1990.0, 5.0, 3.0]
    assert [r[3] for r in rare] == [2.0]
    kept, rare = served_clusters(reps, 1.0)
    assert len(kept) == 4 and not rare


def _func(part):
    period, _ = symmetry_period(part)
    return squeeze_analysis(part).function.reduced(period)


def test_default_clearance_is_two_degrees_where_one_more_squeeze_buys_it():
    pent = _part(PENTAGON, "pentagon")
    func = _func(pent)
    shortest = plan_orienting(func)
    assert len(shortest.angles) == 2 and shortest.clearance < math.radians(2.0)
    *_, default = orienting_plan(pent, squeeze_analysis(pent), "squeeze", PlanOptions())
    assert default.clearance >= math.radians(2.0) and len(default.angles) == 3
    assert not default.note
    *_, zero = orienting_plan(pent, squeeze_analysis(pent), "squeeze",
                              PlanOptions(min_clearance=0.0))
    assert zero.angles == shortest.angles and zero.clearance == pytest.approx(shortest.clearance)
    # the planner keeps it by default and reports it
    s = plan(pent, device="ideal", family="squeeze", options=PlanOptions(verify=False)).strategy
    assert s.metadata["clearance"]["min"] >= math.radians(2.0)


def test_default_clearance_out_of_reach_keeps_the_most_and_says_so():
    hexa = _part(HEXAGON, "hexagon")
    with pytest.raises(ClearanceError) as exc:
        plan_orienting(_func(hexa), math.radians(2.0))
    largest = exc.value.largest
    assert 0 < largest < math.radians(2.0)
    *_, soft = orienting_plan(hexa, squeeze_analysis(hexa), "squeeze", PlanOptions())
    assert soft.clearance == pytest.approx(largest, rel=1e-6)
    assert "cannot keep 2 deg" in soft.note
    with pytest.raises(PlanningError, match="the largest is"):
        orienting_plan(hexa, squeeze_analysis(hexa), "squeeze",
                       PlanOptions(clearance_required=True))


def test_ready_times_are_when_a_state_stays_ready_and_poses_at_interpolates():
    """Two recorded runs: one that leaves the ready set and comes back (ready from the
    sample after its last miss), one that never leaves it (0), one that ends outside
    (inf).  ``poses_at`` is linear between samples and holds the last one after."""
    from pff_ros.core.planning.durations import poses_at, ready_times

    t = np.array([0.0, 1.0, 2.0, 3.0])
    back = np.column_stack([t, t, 2 * t, [0.1, 2.0, 0.3, 0.2]])
    inside = np.column_stack([t, t, t, [0.1, 0.2, 0.3, 0.2]])
    out = np.column_stack([t, t, t, [0.1, 0.2, 0.3, 2.5]])

    def ready(poses):
        return np.abs(poses[:, 2]) < 1.0

    assert list(ready_times([back, inside, out], ready)) == [2.0, 0.0, np.inf]
    at = poses_at([back, inside], 1.5)
    np.testing.assert_allclose(at, [[1.5, 3.0, 1.15], [1.5, 1.5, 0.25]])
    np.testing.assert_allclose(poses_at([back], 7.0), [[3.0, 6.0, 0.2]])


@pytest.mark.parametrize("name", ["dumbbell", "triangle", "l_shape"])
def test_a_squeeze_basin_reaches_to_the_unstable_orientations_around_it(name):
    """Orientations inside ``squeeze_basin`` of theta end where theta does under the
    squeeze function; just outside either end they end elsewhere (the next basin or the
    half-turn copy)."""
    from pff_ros.core.analysis.equilibria import squeeze_analysis
    from pff_ros.core.physics.pushing import push_function
    from pff_ros.core.planning.families import squeeze_basin
    from pff_ros.core.planning.push_plans import Operator

    part = load_part(name)
    f = squeeze_analysis(part).function
    line = 0.4
    op = Operator("squeeze", line, push_function(part), f)
    for theta in np.linspace(0.05, 2 * math.pi, 7):
        below, above = squeeze_basin(f, line, theta)
        assert below > 0 and above > 0 and below + above <= f.period + 1e-12

        def ends(th):  # orientation after the squeeze (the push planner's squeeze map)
            return op.apply(np.atleast_1d(th))[0]

        inside = theta + np.linspace(-below, above, 9)[1:-1]
        gap_in = np.abs(np.mod(ends(inside) - ends(theta) + math.pi, 2 * math.pi) - math.pi)
        assert np.all(gap_in < 1e-9)
        outside = np.array([theta - below - 1e-6, theta + above + 1e-6])
        gap = np.abs(np.mod(ends(outside) - ends(theta) + math.pi, 2 * math.pi) - math.pi)
        assert np.all(gap > 1e-3)
