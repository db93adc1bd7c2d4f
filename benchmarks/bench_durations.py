"""Issue 24, section 3: step durations that do not explode and do not jump.

For the library parts on microcilia and ideal, every free-part family (squeeze, radial,
elliptic, UFO; on microcilia radial, elliptic and UFO run as duty cycles) is planned as
shipped: each first step sized for 99.9 % of 2,000 uniform starts, each step ending once
the part is within a quarter of the prediction tolerance of where it settles.  Baseline
measured in the same run on the same fields: the sizing before this issue (strict settling
of the slowest of 32 starts and of the states they leave, plus the margin).  Stability:
the 4 x 2 mm die's squeeze plan on microcilia with its vertices perturbed by 1e-9
(relative), both ways.
"""

from __future__ import annotations

import time

import numpy as np

from benchmarks.common import Row
from pff_ros.core.geometry.library import load_part
from pff_ros.core.geometry.part import Part
from pff_ros.core.physics.dynamics import simulate
from pff_ros.core.planning.plan_context import PlanningError, PlanOptions, device_context
from pff_ros.core.planning.planner import plan

PARTS = ("chip_4x2mm", "rect_3x1", "triangle", "trapezoid", "l_shape", "washer")
FAMILIES = ("squeeze", "radial", "elliptic", "ufo")


def strict_sizing(strategy, ctx, opts, samples=32):
    """The sizing before issue 24: every step lasts the strict settle time of the slowest
    of ``samples`` starts (then of the states they leave), plus the margin."""
    part = strategy.part
    _, realised = ctx.realise([s.field for s in strategy.steps])
    poses = ctx.workspace.random_starts(part, samples, np.random.default_rng(opts.seed + 7919))
    out = []
    for fld in realised:
        res = simulate(fld, part, poses, None, ctx.dynamics, opts.settle)
        out.append(float(np.nanmax(res.settle_times)) * (1.0 + opts.duration_margin))
        poses = res.final
    return out


def _perturbed(part, rng):
    return Part([np.asarray(p.exterior.coords)[:-1] * (1 + 1e-9 * rng.standard_normal(
        (len(p.exterior.coords) - 1, 2))) for p in part.pads], name=part.name)


def run(quick=False):
    opts = PlanOptions(verify=False)
    devices = ("microcilia",) if quick else ("microcilia", "ideal")
    table, worst_new, worst_old, plan_times = [], 0.0, 0.0, []
    for dev in devices:
        ctx = device_context(dev)
        for name in PARTS[:3] if quick else PARTS:
            for fam in FAMILIES:
                t = time.perf_counter()
                try:
                    s = plan(load_part(name), device=dev, family=fam, options=opts).strategy
                except PlanningError as exc:
                    table.append(f"{dev}/{name}/{fam}: none ({str(exc)[:60]})")
                    continue
                plan_times.append(time.perf_counter() - t)
                old = strict_sizing(s, ctx, opts)
                worst_new = max(worst_new, s.total_duration)
                worst_old = max(worst_old, sum(old))
                table.append(f"{dev}/{name}/{fam}: {s.total_duration:.1f} s "
                             f"(strict {sum(old):.1f} s), {len(s.predicted.poses)} pose(s)")
    rng = np.random.default_rng(0)
    die = load_part("chip_4x2mm")
    ctx = device_context("microcilia")
    base = plan(die, device="microcilia", family="squeeze", options=opts).strategy
    jumps_new, jumps_old = [], []
    old_base = strict_sizing(base, ctx, opts)
    for _ in range(2 if quick else 4):
        other = plan(_perturbed(die, rng), device="microcilia", family="squeeze",
                     options=opts).strategy
        a = np.array([x.duration for x in base.steps])
        b = np.array([x.duration for x in other.steps])
        jumps_new.append(float(np.max(np.abs(b - a) / a)))
        old = np.array(strict_sizing(other, ctx, opts))
        jumps_old.append(float(np.max(np.abs(old - old_base) / np.array(old_base))))
    return [
        Row(24, "longest free-part plan, simulated execution (library parts, 4 families)", "s",
            60.0, worst_new, worst_old, "strict sizing, 32 starts", note="; ".join(table)),
        Row(24, "die squeeze plan: largest step change under 1e-9 vertex noise", "ratio", 0.05,
            max(jumps_new), max(jumps_old), "strict sizing, 32 starts"),
        Row(24, "slowest free-part family plan (no verification)", "s", 10.0,
            max(plan_times),
            note=f"median {np.median(plan_times):.1f} s over {len(plan_times)} plans"),
    ]


if __name__ == "__main__":
    from benchmarks.run import print_table

    print_table(run())
