"""Push plans (issue 24): pushes against walls and fences, searched as maps of orientation
sets, sized and verified by contact simulation.  References: the single-part contact
world (for the tiled independent one), the cell sum (for the uniform-grid lift), the
2Phase squeeze model (for the squeeze operator), the push function (for the search),
and contact simulation from random starts (for the plans)."""

import math

import numpy as np
import pytest
from shapes import regular_polygon

from pff_ros.core.analysis.equilibria import squeeze_analysis
from pff_ros.core.devices import load_device, parse_device
from pff_ros.core.fields.fields import Constant
from pff_ros.core.fields.grid import GridField
from pff_ros.core.geometry.library import load_part
from pff_ros.core.geometry.part import Part
from pff_ros.core.physics.contact import TICK_TAUS, ContactWorld
from pff_ros.core.physics.dynamics import characteristic_time
from pff_ros.core.physics.pushing import push_function
from pff_ros.core.planning.durations import cluster_poses
from pff_ros.core.planning.plan_context import DeviceContext, PlanningError, PlanOptions
from pff_ros.core.planning.planner import plan
from pff_ros.core.planning.push_plans import (
    Operator,
    centrally_symmetric_hull,
    plan_operators,
    push_angles,
    push_family,
    search_pushes,
    wall_ahead,
)
from pff_ros.core.run.engine import run_independent
from pff_ros.core.run.verification import verify

TWO_PI = 2 * math.pi


def gap(a, b, period=TWO_PI):
    return np.abs(np.mod(np.asarray(a) - np.asarray(b) + period / 2, period) - period / 2)


def test_independent_starts_move_as_each_does_alone(rng):
    """Tiling the starts over copies of the device in one space changes nothing: each
    ends where a world holding only it puts it: the same distance from the wall and the
    same orientation; along the wall to the solver's creep (about 2e-3 radii per
    characteristic time, which differs with the batched integrator's step sizes)."""
    dev = load_device("microcilia")
    part = load_part("l_shape")
    starts = dev.workspace.random_starts(part, 3, rng)
    field = Constant((-1.0, 0.0))
    tau = characteristic_time(field, part, dev.dynamics)
    res = run_independent(part, starts, [field], [40 * tau], dev.workspace, "wall",
                          dev.dynamics)[0]
    for start, got in zip(starts, res.final):
        alone = ContactWorld([part], [start], dev.workspace, "wall", dev.dynamics)
        for _ in range(int(round(40 / TICK_TAUS))):
            alone.advance(field, TICK_TAUS * tau)
        want = alone.poses[0]
        assert abs(got[0] - want[0]) < 1e-6 * part.mass.radius
        assert abs(got[1] - want[1]) < 0.02 * part.mass.radius
        assert gap(got[2], want[2]) < 1e-6


def test_a_uniform_grid_lifts_as_its_cell_sum(rng):
    part = load_part("l_shape")
    grid = GridField((-0.01, -0.01), 0.00125, np.tile([0.0, -1.0], (16, 16, 1)))
    poses = np.column_stack([rng.uniform(-0.012, 0.012, (400, 2)), rng.uniform(0, TWO_PI, 400)])
    fast, cells = grid.lift(part, poses), grid._cell_lift(part, poses)
    area = part.mass.area
    assert np.abs(fast.force - cells.force).max() <= 1e-12 * area
    assert np.abs(fast.moment - cells.moment).max() <= 1e-12 * area * part.mass.radius
    # and some of those poses overhang the grid, where the force is smaller
    assert (np.abs(cells.force[:, 1]) < 0.999 * area).sum() > 20


def _profile(**extra):
    base = load_device("m_chip_pixel")
    data = {
        "name": "railed", "kind": "array", "control": "pixel",
        "geometry": {"origin": base.origin.tolist(), "pitch": base.pitch.tolist(),
                     "rows": base.rows, "cols": base.cols},
        "directions": base.directions.tolist(), "magnitude": {"mode": "binary"},
        "force_per_area": base.force_per_area, "update_rate_hz": 100,
        "dynamics": base.dynamics.to_json(), "boundary": "open",
    }
    data.update(extra)
    return parse_device(data, "railed")


def test_fences_parse_and_a_bad_one_is_named():
    dev = _profile(fences=[[[-0.0126, -0.01269], [-0.0126, 0.01269]]])
    assert dev.fences == (((-0.0126, -0.01269), (-0.0126, 0.01269)),)
    for bad, words in (([[[0, 0], [0, 0]]], "fence 0: its two ends coincide"),
                       ([[[0, 0], [1, 1]], [[0, 0]]], "fence 1: needs two finite points"),
                       ([[[0, 0], [1, float("nan")]]], "fence 0: needs two finite points")):
        with pytest.raises(ValueError, match=words):
            _profile(fences=bad)


def test_walls_count_only_where_they_span_the_edge():
    rails = load_device("m_chip_pixel_rails")
    assert [wall_ahead(rails, a) for a in (0, math.pi / 2, math.pi, 1.5 * math.pi)] == [
        False, False, True, True]
    short = _profile(fences=[[[-0.0126, -0.01269], [-0.0126, 0.0]]])  # half the left edge
    assert not wall_ahead(short, math.pi)
    inside = _profile(fences=[[[-0.005, -0.01269], [-0.005, 0.01269]]])  # not on the edge
    assert not wall_ahead(inside, math.pi)
    assert push_angles(DeviceContext(load_device("microcilia"))) == [
        0.0, math.pi / 2, math.pi, 1.5 * math.pi]
    assert push_angles(DeviceContext(load_device("m_chip_pixel"))) == []


def test_a_fence_stops_a_pushed_part_where_the_push_function_puts_it():
    """On an open device a part pushed left is lost; with a rail along the left edge it
    rests with a hull edge flat on it, its centroid the push function's height away."""
    part = load_part("triangle")
    pf = push_function(part)
    start = np.array([[0.0, 0.0, 1.0]])
    for dev, stops in ((load_device("m_chip_pixel"), False),
                       (load_device("m_chip_pixel_rails"), True)):
        field = Constant((-dev.force_per_area, 0.0))
        res = run_independent(part, start, [field], [4.0], dev.workspace, dev.boundary,
                              dev.dynamics, dev.fences)[0]
        c = part.centroid_world(res.final)[0]
        if not stops:
            assert c[0] < dev.workspace.xmin  # went over the edge
            continue
        theta = float(pf.final_theta(1.0, math.pi))
        k = int(np.argmin(gap(pf.stable_thetas(math.pi), theta)))
        height = pf.heights[np.argsort(np.mod(math.pi - pf.stable, TWO_PI))][k]
        assert gap(res.final[0, 2], theta) < math.radians(0.2)
        # the fence is 0.05 radii thick about its line, the contact skin 0.02 radii
        assert abs(c[0] - (dev.workspace.xmin + height)) < 0.1 * part.mass.radius


def test_the_squeeze_operator_is_the_2phase_squeeze_map(rng):
    """Modulo pi it is alpha + f(theta - alpha) (Goldberg's model), and it turns each
    start by less than its basin's width, keeping the half turn it started in."""
    part = load_part("l_shape")
    func = squeeze_analysis(part).function
    op = Operator("squeeze", 0.7, push_function(part), func)
    theta = rng.uniform(0, TWO_PI, 500)
    out, edge = op.apply(theta)
    assert gap(out, 0.7 + func(theta - 0.7), math.pi).max() < 1e-9
    widths = np.diff(np.concatenate([func.unstable, func.unstable[:1] + math.pi]))
    assert gap(out, theta).max() < widths.max()
    assert np.all(edge >= 0) and edge.min() < 0.05


@pytest.mark.parametrize("name", ["triangle", "l_shape", "washer", "trapezoid"])
def test_a_searched_plan_leaves_one_orientation_from_every_start(name):
    """The operators applied to 3,600 start orientations (not the search's own sets):
    one orientation after the step the plan says, and clearance as reported."""
    part = load_part(name)
    ctx = DeviceContext(load_device("microcilia"))
    _, ops = plan_operators(part, ctx)
    plan_, reached = search_pushes(ops, TWO_PI, math.radians(2))
    assert plan_ is not None and reached
    theta = np.linspace(0, TWO_PI, 3600, endpoint=False)
    clear = []
    for i, op in enumerate(plan_.steps):
        theta, edge = op.apply(theta)
        if i:
            clear.append(edge.min())
        expected = np.asarray(plan_.orientations[i])
        assert gap(theta[:, None], expected[None, :]).min(axis=1).max() < 1e-6
    assert np.ptp(np.unwrap(theta)) < 1e-9
    assert min(clear) == pytest.approx(plan_.clearance, abs=1e-6)  # sets kept to 1e-7 rad
    assert plan_.clearance >= math.radians(2)
    assert plan_.steps[-1].kind == plan_.steps[-2].kind == "push"


def test_a_hull_symmetric_about_the_centroid_is_named():
    """A 4 x 2 mm plate with two holes of equal area at opposite points (a square one and
    a slot): no rotational symmetry, but its hull is centrally symmetric about the
    centroid, so pushes and squeezes commute with the half turn."""
    outer = [(-2e-3, -1e-3), (2e-3, -1e-3), (2e-3, 1e-3), (-2e-3, 1e-3)]
    hole_a = [(-1.2e-3, 0.3e-3), (-1.2e-3, 0.7e-3), (-0.8e-3, 0.7e-3), (-0.8e-3, 0.3e-3)]
    hole_b = [(0.6e-3, -0.6e-3), (0.6e-3, -0.4e-3), (1.4e-3, -0.4e-3), (1.4e-3, -0.6e-3)]
    import shapely

    part = Part(shapely.Polygon(outer, [hole_a, hole_b]), name="holed")
    assert part.symmetry_order() == 1
    assert centrally_symmetric_hull(push_function(part))
    assert not centrally_symmetric_hull(push_function(load_part("triangle")))
    with pytest.raises(PlanningError, match="centrally symmetric about its centroid"):
        push_family(part, DeviceContext(load_device("microcilia")))


def test_no_walls_no_push_plan():
    with pytest.raises(PlanningError, match="no rim or fences"):
        push_family(load_part("triangle"), DeviceContext(load_device("m_chip_pixel")))


@pytest.mark.slow
@pytest.mark.parametrize("name", ["l_shape", "triangle"])
def test_plan_on_microcilia_gives_one_pose_verified_with_contacts(name):
    """``plan`` (auto) on the default device: one predicted pose for an asymmetric part,
    verified by the planner and again from 200 other random starts with contacts, in
    under 60 s of simulated time."""
    part = load_part(name)
    result = plan(part, device="microcilia")
    s = result.strategy
    assert s.family == "push" and len(s.predicted.poses) == 1
    assert result.verification.success_rate == 1.0 and result.verification.trials >= 200
    again = verify(s, 200, seed=99)
    assert again.success_rate == 1.0
    assert s.total_duration <= 60.0
    assert s.metadata["clearance"]["min"] >= math.radians(2) - 1e-12
    assert any("simulated time" in n for n in s.metadata["notes"])


@pytest.mark.slow
def test_a_corner_push_fixes_the_position_the_right_angle_push_leaves_open():
    """On m_chip_pixel_rails the triangle, one orientation on the left rail, turns off it
    while the last push (-y) presses it on the bottom rail, and ends at two places along
    it (contact simulation of the right-angle plan).  The push family then ends with a
    push towards both rails: the part keeps its edge flat on the left rail (the push
    function's orientation for -x) while it slides into the corner: one pose, verified
    with contacts from 200 other starts."""
    part = load_part("triangle")
    dev = load_device("m_chip_pixel_rails")
    ctx = DeviceContext(dev)
    s = push_family(part, ctx, PlanOptions(sizing_starts=512))
    last, before = s.steps[-1].field, s.steps[-2].field
    f = dev.force_per_area
    assert np.allclose(last.force, [-f, -f]) and np.allclose(before.force, [-f, 0.0])
    assert len(s.predicted.poses) == 1
    assert any("into the corner: pushed at right angles alone" in n
               for n in s.metadata["notes"])
    # the orientation is the -x push's: a hull edge flat on the left rail
    pf = push_function(part)
    theta = s.predicted.poses[0, 2]
    assert gap(pf.final_theta(np.array([theta]), math.pi), theta).max() < 1e-3
    # the right-angle ending, run with contacts, leaves more than one place
    starts = dev.workspace.random_starts(part, 48, np.random.default_rng(5))
    durations = [st.duration for st in s.steps]
    fields = [st.field for st in s.steps[:-1]] + [Constant((0.0, -dev.force_per_area))]
    _, real = ctx.realise(fields)
    right = run_independent(part, starts, real, durations, dev.workspace, dev.boundary,
                            dev.dynamics, dev.fences)[-1].final
    p = s.predicted
    assert len(cluster_poses(part, right, 1, p.position_tol, p.angle_tol)) >= 2
    again = verify(s, 200, seed=99)
    assert again.success_rate == 1.0


def test_regular_polygons_keep_their_symmetry_in_push_plans():
    """A square (k = 4) is one orientation modulo a quarter turn after any push."""
    part = Part([regular_polygon(4, 1.5e-3, 0.3)], name="sq")
    ctx = DeviceContext(load_device("microcilia"))
    _, ops = plan_operators(part, ctx)
    plan_, _ = search_pushes(ops, TWO_PI / 4, math.radians(2))
    assert len(plan_.orientations[0]) == 1 and len(plan_.steps) == 2



@pytest.mark.slow
def test_a_push_plan_thinner_than_contact_resolves_is_refused_and_auto_keeps_fewest_poses():
    """The dumbbell's only push sequences that leave one orientation keep 1e-6 deg of
    clearance: verified with contacts such a plan reached 55 %, so the push family refuses
    it and names the clearance.  ``auto`` then plans the held pendulum (a squeeze across
    G, R + delta G on a pixel centre, a squeeze along G, a coarse radial field): one
    pose, verified, and the half-turn-symmetric families are not planned (a reduced
    sample: the full plan is issue 24's benchmark)."""
    part = load_part("dumbbell")
    ctx = DeviceContext(load_device("microcilia"))
    _, ops = plan_operators(part, ctx)
    thin, _ = search_pushes(ops, TWO_PI)
    assert thin is not None and thin.clearance < math.radians(0.01)
    with pytest.raises(PlanningError, match=r"keep at most .* deg of clearance.*none is reliable"):
        push_family(part, ctx)
    result = plan(part, device="microcilia", options=PlanOptions(sizing_starts=256, trials=60))
    assert result.strategy.family == "ufo" and len(result.strategy.predicted.poses) == 1
    assert result.verification.success_rate == 1.0
    notes = result.strategy.metadata["notes"]
    assert any("none is reliable" in n for n in notes)
    # the half-turn-symmetric families are not even planned: the pendulum left one pose
    assert any(n.startswith("skipped: squeeze: not planned: its fields are symmetric under the "
                            "half turn") and n.endswith("the ufo plan leaves one pose")
               for n in notes)
