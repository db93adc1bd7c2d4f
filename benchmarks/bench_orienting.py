"""Issue 13 targets: squeeze function plus symmetry of random stars in both models
(gripper by rotating calipers, field by the line clip), their growth with n, `pff orient`
of 16 parts in one process, and what maximum-clearance planning buys over the shortest
chain.  Baselines, measured in the same run: symmetry by shapely symmetric differences
for every order, the gripper's width sampled at 0.01 deg, the field's moment by shapely
brute-force bisection (extrapolated from a few samples)."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import tempfile
import time

import numpy as np
from shapely import affinity

from benchmarks.bench_planning import brute_force_cost_per_sample
from benchmarks.common import Row
from pff_ros.core.analysis.equilibria import (
    gripper_squeeze_function,
    squeeze_analysis,
    symmetry_period,
)
from pff_ros.core.analysis.goldberg import _angles, _chain, _spans, plan_clearance, plan_orienting
from pff_ros.core.geometry.library import part_library, random_star
from pff_ros.core.geometry.part import Part


def star(n, seed=7):
    return Part(random_star(n, 0.5e-3, 1.5e-3, seed))


def timed(work, n, repeat=3, seed=7):
    """Best time (s) of ``work(part)`` on fresh copies of an n-vertex star (no caches)."""
    best = float("inf")
    for _ in range(repeat):
        part = star(n, seed)
        t = time.perf_counter()
        work(part)
        best = min(best, time.perf_counter() - t)
    return best


def gripper_work(part):
    period, _ = symmetry_period(part)
    return gripper_squeeze_function(part).reduced(period)


def field_work(part):
    period, _ = symmetry_period(part)
    return squeeze_analysis(part).function.reduced(period)


def baseline_symmetry(part, tol=1e-3):
    """Every order from the vertex count down, by shapely symmetric difference."""
    c = tuple(part.mass.centroid)
    for k in range(min(part.n_vertices, 360), 1, -1):
        rotated = affinity.rotate(part.geometry, 2 * math.pi / k, origin=c, use_radians=True)
        if part.geometry.symmetric_difference(rotated).area <= tol * part.mass.area:
            return k
    return 1


def baseline_gripper(part, samples=18000):
    """Local minima of the hull width sampled every 0.01 degree."""
    hull = np.asarray(part.geometry.convex_hull.exterior.coords)[:-1]
    psi = np.arange(samples) * math.pi / samples
    proj = np.sin(psi)[:, None] * hull[None, :, 0] + np.cos(psi)[:, None] * hull[None, :, 1]
    w = proj.max(axis=1) - proj.min(axis=1)
    return psi[(w < np.roll(w, 1)) & (w <= np.roll(w, -1))]


def orient_in_one_process(names, model):
    """Wall time (s) of one `pff orient` process for all parts, startup included."""
    t = time.perf_counter()
    out = subprocess.run(
        [sys.executable, "-m", "pff_ros.cli", "orient", *names, "--model", model, "--json"],
        capture_output=True, text=True, check=True, env=dict(os.environ, PYTHONWARNINGS="ignore"),
    )
    return time.perf_counter() - t, json.loads(out.stdout)["results"]


def run(quick=False):
    rows = []
    for n, target in ((200, 0.020), (1000, 0.100)):
        t_sym = timed(lambda p: p.symmetry_order(), n)
        t_base_sym = timed(baseline_symmetry, n, repeat=1)
        rows.append(Row(13, f"symmetry detection, {n}-vertex random star", "ms", 1e3 * target,
                        1e3 * t_sym, 1e3 * t_base_sym, "shapely symmetric difference per order"))
        t_g = timed(gripper_work, n)
        t_base_g = timed(lambda p: (baseline_gripper(p), baseline_symmetry(p)), n, repeat=1)
        rows.append(Row(13, f"gripper squeeze function + symmetry, {n}-vertex star", "ms",
                        1e3 * target, 1e3 * t_g, 1e3 * t_base_g,
                        "width sampled at 0.01 deg + shapely symmetry"))
        t_f = timed(field_work, n)
        part = star(n)
        per_sample = brute_force_cost_per_sample(part, samples=4)
        roots = squeeze_analysis(part).function.n * 2
        est = per_sample * (360 + 36 * roots) + t_base_sym
        rows.append(Row(13, f"field squeeze function + symmetry, {n}-vertex star", "ms",
                        1e3 * target, 1e3 * t_f, 1e3 * est,
                        "shapely brute-force bisection (extrapolated) + shapely symmetry"))
    ns = [50, 100, 200, 400, 800, 1600] + ([] if quick else [3200])
    for name, work in (("gripper", gripper_work), ("field", field_work)):
        times = [timed(work, n, repeat=2) for n in ns]
        slope = float(np.polyfit(np.log(ns), np.log(times), 1)[0])
        rows.append(Row(
            13, f"{name} squeeze function + symmetry growth, n = {ns[0]}..{ns[-1]} (slope)", "",
            1.1 if name == "gripper" else 2.0, slope, report_only=True,
            note="log-log slope; times " + ", ".join(
                f"{n}: {t * 1e3:.2f} ms" for n, t in zip(ns, times)
            ),
        ))
    # the millimetre library (star_1000 included) and random stars, 16 in all
    names = [n for n in part_library()[0] if not n.startswith("plate_")][:16]
    library = len(names)
    with tempfile.TemporaryDirectory() as tmp:
        while len(names) < 16:
            path = os.path.join(tmp, f"star{len(names)}.json")
            with open(path, "w", encoding="utf-8") as fh:
                json.dump({"polygons": random_star(40, 0.5e-3, 1.5e-3, len(names))}, fh)
            names.append(path)
        for model in ("field", "gripper"):
            wall, results = orient_in_one_process(names, model)
            assert len(results) == 16
            rows.append(Row(
                13, f"pff orient of 16 parts ({model} model), one process, startup included",
                "s", 1.5, wall,
                note=f"{library} library parts incl. star_1000 + {16 - library} random star(s); "
                f"planning {sum(r['time_s'] for r in results):.2f} s of it",
            ))
    gains = []
    for seed in range(50):
        part = Part(random_star(20, 0.4e-3, 1e-3, seed))
        period, _ = symmetry_period(part)
        func = gripper_squeeze_function(part).reduced(period)
        spans = _spans(func)
        angles, final_psi = _angles(spans, _chain(spans, period, 1e-6, 4 * func.n + 4), period)
        old = plan_clearance(func, angles, final_psi)[0]
        gains.append((plan_orienting(func).clearance, old))
    new, old = np.array(gains).T
    rows.append(Row(
        13, "gripper plans of 50 random 20-vertex stars: median clearance", "deg", 0.0,
        math.degrees(float(np.median(new))), math.degrees(float(np.median(old))),
        "shortest chain (the previous planner)", higher_is_better=True, report_only=True,
        note=f"worst {math.degrees(new.min()):.2f} deg against {math.degrees(old.min()):.2f} deg;"
        f" {int(np.sum(new > old * 1.01))} of 50 plans gain, none loses: "
        f"{bool(np.all(new >= old - 1e-12))}",
    ))
    return rows


if __name__ == "__main__":
    from benchmarks.run import print_table

    print_table(run())
