"""Push functions (issue 24, walls as fences): closed forms, a brute-force descent of the
support function sampled on a fine grid, and contact simulation against the rim."""

import math

import numpy as np
import pytest
import shapely
from shapes import regular_polygon

from pff_ros.core.devices import load_device
from pff_ros.core.fields.fields import Constant
from pff_ros.core.geometry.library import load_part, random_star
from pff_ros.core.geometry.part import Part
from pff_ros.core.physics.contact import TICK_TAUS, ContactWorld
from pff_ros.core.physics.dynamics import characteristic_time
from pff_ros.core.physics.pushing import push_function


def wrap(a):
    return np.mod(a, 2 * np.pi)


def gap(a, b):
    return np.abs(wrap(np.asarray(a) - np.asarray(b) + np.pi) - np.pi)


def same_angles(a, b, tol=1e-9):
    """The same set of angles on the circle (each of ``a`` within ``tol`` of one of ``b``)."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    return len(a) == len(b) and gap(a[:, None], b[None, :]).min(axis=1).max() < tol


def test_a_square_rests_on_each_side_with_basins_of_a_quarter_turn():
    pf = push_function(Part([regular_polygon(4, 1e-3, math.pi / 4)], name="sq"))
    assert same_angles(pf.stable, [0, np.pi / 2, np.pi, 3 * np.pi / 2])
    assert same_angles(pf.unstable, pf.stable + np.pi / 4)
    assert pf.clearance() == pytest.approx(np.pi / 4)
    assert np.allclose(pf.heights, 1e-3 / math.sqrt(2), rtol=1e-12)


def test_a_rectangle_tips_at_its_diagonals():
    """A 4 x 2 mm die: stable on every side; the boundaries are the diagonals' directions
    atan(1/2) and atan(2) off the long side's normal - the vertex straight ahead."""
    pf = push_function(load_part("chip_4x2mm"))
    d = math.atan2(1.0, 2.0)
    assert same_angles(pf.stable, [0, np.pi / 2, np.pi, 3 * np.pi / 2])
    assert same_angles(pf.unstable, [d, np.pi - d, np.pi + d, 2 * np.pi - d])
    assert np.allclose(np.sort(pf.heights), [1e-3, 1e-3, 2e-3, 2e-3])


def _descend(part, phi0, n=40000):
    """Brute force: the support function of the part's hull sampled at n angles (shapely
    hull, a plain max over vertices), each start walked downhill to its local minimum."""
    hull = np.asarray(shapely.convex_hull(part.geometry).exterior.coords)[:-1]
    v = hull - part.mass.centroid
    grid = np.linspace(0, 2 * np.pi, n, endpoint=False)
    h = (v @ np.stack([np.cos(grid), np.sin(grid)])).max(axis=0)
    out = []
    for p in phi0:
        i = int(round(wrap(p) / (2 * np.pi) * n)) % n
        while True:
            left, right = h[(i - 1) % n], h[(i + 1) % n]
            if min(left, right) >= h[i]:
                break
            i = (i - 1) % n if left < right else (i + 1) % n
        out.append(grid[i])
    return np.array(out)


@pytest.mark.parametrize("name", ["triangle", "trapezoid", "l_shape", "washer", "star"])
def test_the_push_function_is_the_descent_of_the_sampled_support_function(name, rng):
    part = (Part(random_star(40, 0.5e-3, 1.5e-3, 5), name="star") if name == "star"
            else load_part(name))
    pf = push_function(part)
    phi0 = rng.uniform(0, 2 * np.pi, 300)
    # starts within 0.5 deg of a basin boundary may go either way on a sampled grid
    near = gap(phi0[:, None], pf.unstable[None, :]).min(axis=1) < math.radians(0.5)
    want = _descend(part, phi0[~near])
    got = pf.final_phi(phi0[~near])
    assert gap(got, want).max() < 2 * (2 * np.pi / 40000), np.degrees(gap(got, want).max())
    # every stable orientation is reached from some start, and only those are
    assert gap(got[:, None], pf.stable[None, :]).min(axis=1).max() < 1e-12


def test_rotating_the_part_rotates_the_push_function(rng):
    pts = np.asarray(random_star(30, 0.5e-3, 1.5e-3, 9)[0])
    gamma = 0.7
    c, s = math.cos(gamma), math.sin(gamma)
    part = Part([pts], name="s")
    turned = Part([pts @ np.array([[c, s], [-s, c]])], name="t")
    a, b = push_function(part), push_function(turned)
    assert same_angles(a.stable + gamma, b.stable)
    phi = rng.uniform(0, 2 * np.pi, 100)
    assert gap(a.final_phi(phi) + gamma, b.final_phi(phi + gamma)).max() < 1e-9


def test_the_triangle_against_the_left_wall_rests_where_contact_simulation_puts_it():
    """Issue 24's observation: the triangle pushed against microcilia's left wall comes to
    rest at 26.6, 135 or 270 deg depending on the start - three orientations that are
    not half-turn copies; the push function says which start ends where."""
    pf = push_function(load_part("triangle"))
    assert same_angles(pf.stable_thetas(math.pi), np.radians([26.565, 135.0, 270.0]), 2e-4)


def _pushed(part, theta0, push, dev, taus=300.0):
    """Orientation at rest after a push from the middle of the device, in ticks of
    ``TICK_TAUS`` characteristic times (the contact engine's own tick rule: a part must
    not cross more than a fraction of itself per tick)."""
    field = Constant((math.cos(push), math.sin(push)))
    tau = characteristic_time(field, part, dev.dynamics)
    world = ContactWorld([part], [[0.0, 0.0, theta0]], dev.workspace, "wall", dev.dynamics)
    last = None
    while world.time < taus * tau:
        for _ in range(25):
            world.advance(field, TICK_TAUS * tau)
        now = world.poses[0].copy()
        if last is not None and np.abs(now - last).max() < 1e-10:
            break
        last = now
    return float(wrap(world.poses[0][2]))


@pytest.mark.slow
@pytest.mark.parametrize("name", ["triangle", "trapezoid", "l_shape"])
def test_pushes_against_the_rim_end_where_the_push_function_says(name):
    """Contact simulation (pymunk, microcilia's rim as walls, friction 0.3) from starts at
    least 5 deg from a basin boundary, in three directions."""
    dev = load_device("microcilia")
    part = load_part(name)
    pf = push_function(part)
    rng = np.random.default_rng(2)
    checked = 0
    for push in (math.pi, 0.0, math.pi / 2):
        for theta0 in rng.uniform(0, 2 * np.pi, 4):
            if gap(push - theta0, pf.unstable).min() < math.radians(5):
                continue
            want = float(pf.final_theta(theta0, push))
            assert gap(_pushed(part, theta0, push, dev), want) < math.radians(0.5), (
                name, math.degrees(push), math.degrees(theta0), math.degrees(want))
            checked += 1
    assert checked >= 8


#: A hexagon of about 3 mm, each vertex moved off the regular one (issue 24's
#: "perturbed hexagon"): six hull edges, each a stable rest against a wall.
PERTURBED_HEXAGON = [(1.581e-3, 0.0), (0.7603e-3, 1.3169e-3), (-0.7151e-3, 1.2386e-3),
                     (-1.4888e-3, 0.0), (-0.7398e-3, -1.2814e-3), (0.7432e-3, -1.2872e-3)]


@pytest.mark.parametrize("travel", [
    0.02,
    pytest.param(0.005, marks=pytest.mark.xfail(strict=True, reason=(
        "known fault: the engine imposes the free velocity once per tick, and the "
        "velocities the solver leaves carry over the tick's later sub-steps; with sub-steps "
        "four times finer the part rocks a tick at a time 1.1 deg either side of flat "
        "and walks along the rim (imposing it at every sub-step settles it)"))),
])
def test_a_part_pushed_flat_against_a_wall_comes_to_rest_there_at_any_sub_step(
        travel, monkeypatch):
    """A part pushed into the rim settles flat on the hull edge the push function names
    and stays at rest, with the default sub-step and with one four times finer: a
    first-order contact model must converge as its sub-steps shrink."""
    from pff_ros.core.physics import contact
    from pff_ros.core.run.engine import run_independent

    monkeypatch.setattr(contact, "MAX_SUBSTEP_TRAVEL", travel)
    dev = load_device("microcilia")
    part = Part([PERTURBED_HEXAGON], name="hexagon_perturbed")
    pf = push_function(part)
    push = 1.5 * math.pi
    field = Constant((0.0, -1.0))
    thetas = np.radians(np.arange(0.0, 360.0, 30.0) + 7.0)
    # starts clear of a basin boundary, just above the bottom wall
    thetas = thetas[gap(push - thetas[:, None], pf.unstable[None, :]).min(axis=1)
                    > math.radians(5)]
    lift = dev.workspace.ymin + 1.1 * part.mass.radius
    starts = part.pose_from_centroid(np.column_stack([np.zeros_like(thetas),
                                                      np.full_like(thetas, lift)]), thetas)
    res = run_independent(part, starts, [field], [None], dev.workspace, "wall",
                          dev.dynamics, cap=20.0)[0]
    assert res.settled.all(), np.degrees(thetas[~res.settled])
    want = pf.final_theta(thetas, push)
    assert gap(res.final[:, 2], want).max() < math.radians(0.05), np.degrees(
        gap(res.final[:, 2], want))
