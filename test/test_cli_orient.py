"""`pff orient` (keep exactly) and `pff plan --min-clearance`: the JSON contract, and the
plans checked by independent simulations - the field model by the part's dynamics in
squeeze fields, the gripper model by walking down a shapely-sampled hull width."""

import json
import math

import numpy as np
import pytest
from runpff import pff as run_pff
from shapely import affinity

from pff_ros.core.fields.fields import Squeeze
from pff_ros.core.geometry.library import library_part, random_star
from pff_ros.core.geometry.part import Part
from pff_ros.core.physics.dynamics import simulate


def pff(*args, check=True):
    return run_pff(*args, check=check)


KEYS = ["part", "model", "symmetry_order", "angles", "final", "clearance", "time_s"]



@pytest.fixture
def star_file(tmp_path):
    """A 16-vertex random star whose field plan takes two squeezes."""
    path = tmp_path / "star102.json"
    path.write_text(json.dumps({"polygons": random_star(16, 0.3e-3, 1.4e-3, 102)}))
    return path


def _gap(a, b, period):
    return np.abs(np.mod(np.asarray(a) - b + 0.5 * period, period) - 0.5 * period)


def test_orient_contract_for_several_parts_in_one_process(star_file):
    names = ["square", "l_shape", "triangle", "washer", str(star_file)]
    for model in ("field", "gripper"):
        out = json.loads(pff("orient", *names, "--model", model, "--json").stdout)
        assert list(out) == ["results"]
        assert [r["part"] for r in out["results"]] == names
        for r in out["results"]:
            assert list(r) == KEYS
            assert r["model"] == model
            k = r["symmetry_order"]
            period = 2 * math.pi / math.lcm(k, 2)
            assert isinstance(k, int) and k >= 1
            assert all(isinstance(a, float) for a in r["angles"]) and r["angles"]
            assert 0.0 <= r["final"] < period
            assert 0.0 < r["clearance"] <= 0.5 * period + 1e-12
            assert r["time_s"] > 0
        by = {r["part"]: r for r in out["results"]}
        assert by["square"]["symmetry_order"] == 4
        # the washer's hole breaks its symmetry, but the gripper only sees the square hull
        assert by["washer"]["symmetry_order"] == (1 if model == "field" else 4)
        # Fig. 13, reversed equilibria: the field holds the square on its diagonal
        expected = math.pi / 4 if model == "field" else 0.0
        assert _gap(by["square"]["final"], expected, math.pi / 2) < 1e-6


def _run_field_plan(part, angles, starts):
    poses = starts
    for alpha in angles:
        poses = simulate(Squeeze(alpha), part, poses).final
    return poses[:, 2]


@pytest.mark.slow
@pytest.mark.parametrize("name", ["l_shape", "trapezoid", "star"])
def test_field_plans_orient_the_simulated_part(name, star_file, rng):
    spec = str(star_file) if name == "star" else name
    r = json.loads(pff("orient", spec, "--json").stdout)["results"][0]
    part = Part(random_star(16, 0.3e-3, 1.4e-3, 102)) if name == "star" else library_part(name)
    period = 2 * math.pi / math.lcm(r["symmetry_order"], 2)
    n = 40
    starts = part.pose_from_centroid(
        rng.uniform(-2e-3, 2e-3, (n, 2)), rng.uniform(0, 2 * math.pi, n)
    )
    final = _run_field_plan(part, r["angles"], starts)
    assert _gap(final, r["final"], period).max() < 5e-3
    if name == "star":
        assert len(r["angles"]) == 2


def _gripper_widths(hull, grid):
    """The jaw gap of the hull turned by every multiple of ``grid`` over half a turn: the
    extent across the jaws of the hull's vertices turned about the centroid."""
    xy = np.asarray(hull.exterior.coords)[:-1]
    phi = np.arange(round(math.pi / grid)) * grid
    across = np.outer(np.sin(phi), xy[:, 0]) + np.outer(np.cos(phi), xy[:, 1])
    return across.max(axis=1) - across.min(axis=1)


def _gripper_squeeze(widths, theta, alpha, grid):
    """Jaws along ``alpha``: the part (body rotation theta) turns downhill on the width,
    one grid step at a time, until a local minimum."""
    n = len(widths)
    k = round((theta - alpha) / grid)
    while True:
        here, left, right = widths[k % n], widths[(k - 1) % n], widths[(k + 1) % n]
        if here <= left and here <= right:
            return alpha + k * grid
        k = k - 1 if left < right else k + 1


@pytest.mark.slow
@pytest.mark.parametrize("name", ["l_shape", "triangle", "trapezoid"])
def test_gripper_plans_orient_an_independent_gripper(name, rng):
    r = json.loads(pff("orient", name, "--model", "gripper", "--json").stdout)["results"][0]
    part = library_part(name)
    hull = affinity.translate(part.geometry.convex_hull, *(-part.mass.centroid))
    period = 2 * math.pi / math.lcm(r["symmetry_order"], 2)
    grid = 1e-4
    widths = _gripper_widths(hull, grid)
    for theta in rng.uniform(0, 2 * math.pi, 25):
        for alpha in r["angles"]:
            theta = _gripper_squeeze(widths, theta, alpha, grid)
        assert _gap(theta, r["final"], period) < 3 * grid
    assert len(r["angles"]) >= 2  # these parts need more than one squeeze in the gripper


@pytest.mark.slow
def test_min_clearance_on_orient_and_plan(star_file):
    free = json.loads(pff("orient", str(star_file), "--json").stdout)["results"][0]
    eps = free["clearance"]
    bad = pff("orient", str(star_file), "--min-clearance", f"{math.degrees(eps) + 5}", check=False)
    assert bad.returncode == 2 and len(bad.stderr.strip().splitlines()) == 1
    assert f"the largest is {math.degrees(eps):.3g} deg" in bad.stderr
    # the planner's squeeze family carries the same clearance and honours the option
    s = json.loads(
        pff(
            "plan", str(star_file), "--family", "squeeze", "--device", "ideal", "--min-clearance",
            f"{math.degrees(eps) / 2}", "--no-verify", "--json",
        ).stdout
    )
    clearance = s["metadata"]["clearance"]
    assert clearance["min"] == pytest.approx(eps, rel=1e-9)
    assert len(clearance["steps"]) == 2 and clearance["min"] <= min(clearance["steps"]) + 1e-12
    bad = pff(
        "plan", str(star_file), "--family", "squeeze", "--device", "ideal", "--min-clearance",
        f"{math.degrees(eps) + 5}", "--no-verify", check=False,
    )
    assert bad.returncode == 2 and "the largest is" in bad.stderr


@pytest.mark.parametrize("value", ["-1", "90", "nan"])
def test_min_clearance_out_of_range_is_one_argparse_line(value):
    out = pff("orient", "square", "--min-clearance", value, check=False)
    assert out.returncode == 2 and "--min-clearance" in out.stderr
