"""Issue 3 targets: squeeze functions of 1,000- and 100-vertex parts against a shapely
brute-force bisection (same equilibria), radial + squeeze planning and verification (and,
reported beside it, the same plan sized on the 32 starts of the time the 0.5 s target was
set, and on a pool), and the empirical growth of planning time with n beside the paper's
bounds."""

from __future__ import annotations

import math
import time

import numpy as np

from benchmarks.common import Row, best_time
from pff_ros import reference
from pff_ros.core.analysis.equilibria import (
    radial_squeeze_analysis,
    squeeze_analysis,
    symmetry_period,
)
from pff_ros.core.analysis.goldberg import plan_orienting
from pff_ros.core.geometry.library import random_star
from pff_ros.core.geometry.part import Part
from pff_ros.core.planning.planner import PlanOptions, plan
from pff_ros.core.run.verification import verify


def star(n, seed=7):
    return Part(random_star(n, 0.5e-3, 1.5e-3, seed))


def brute_force_cost_per_sample(part, samples=6):
    """Seconds per moment sample of the shapely baseline (60 bisection steps each)."""
    xs = np.linspace(0.1, 3.0, samples)
    t = time.perf_counter()
    for x in xs:
        reference.squeeze_moment(part, x)
    return (time.perf_counter() - t) / samples


def run(quick=False):
    rows = []
    p100 = star(100)
    _analysis_rows(rows, p100)
    _planning_rows(rows, p100)
    _growth_rows(rows, quick)
    return rows


def _analysis_rows(rows, p100):
    """The squeeze function of 100- and 1,000-vertex parts against shapely brute force."""
    t_fast, an = best_time(lambda: squeeze_analysis(p100), repeat=3)
    t_base, ref = best_time(
        lambda: reference.squeeze_equilibria(p100, samples=360, iterations=36), repeat=1
    )
    ours = [(e.psi, e.stable) for e in an.equilibria if e.psi < math.pi]
    same = len(ours) == len(ref) and all(
        abs(a - b) < 1e-7 and sa == sb for (a, sa), (b, sb) in zip(ours, ref)
    )
    rows.append(
        Row(
            3,
            "squeeze function (all equilibria), 100-vertex nonconvex part",
            "ms",
            50.0,
            1e3 * t_fast,
            1e3 * t_base,
            "shapely brute-force bisection",
            note=f"{len(ours)} equilibria per pi, same as the baseline: {same}",
        )
    )
    p1000 = star(1000)
    t1000, an1000 = best_time(lambda: squeeze_analysis(p1000), repeat=2)
    per = brute_force_cost_per_sample(p1000)
    est = per * (360 + 36 * len([e for e in an1000.equilibria if e.psi < math.pi]))
    rows.append(
        Row(
            3,
            "squeeze function (all equilibria), 1,000-vertex nonconvex part",
            "s",
            1.0,
            t1000,
            est,
            "shapely brute force (extrapolated from 6 samples)",
            note=f"{len(an1000.equilibria)} equilibria over 2 pi",
        )
    )


def _planning_rows(rows, p100):
    """Radial planning and verification of a 100-vertex part."""
    opts = PlanOptions(verify=False)
    plan(p100, family="radial", options=opts)  # warm caches and imports
    t_plan, res = best_time(lambda: plan(p100, family="radial", options=opts), repeat=3)
    rows.append(
        Row(
            3,
            "radial + squeeze planning, 100-vertex part (no verification)",
            "s",
            0.5,
            t_plan,
            note=f"{len(res.strategy.steps)} steps",
        )
    )
    rows.append(_sample_row(p100, t_plan))
    rows.append(_pooled_row(p100, opts, t_plan, res))
    t_ver, ver = best_time(lambda: verify(res.strategy, trials=200, seed=1), repeat=1)
    rows.append(
        Row(
            3,
            "verification of 200 random starts, 100-vertex radial strategy",
            "s",
            5.0,
            t_ver,
            note=f"success rate {ver.success_rate:.3f}",
        )
    )


#: Starts that sized a plan's first step when issue 23 set the 0.5 s target
#: (``PlanOptions.duration_samples = 32`` before b2f7851; issue 24 made it 2,000).
TARGET_SET_ON_STARTS = 32


def _sample_row(p100, t_full):
    """The same plan sized on the sample the target was set on: what the 0.5 s figure
    measures without issue 24's larger sample (reported beside the full plan)."""
    from pff_ros.core.planning.plan_context import SIZING_STARTS

    small = PlanOptions(verify=False, sizing_starts=TARGET_SET_ON_STARTS)
    plan(p100, family="radial", options=small)
    t, _ = best_time(lambda: plan(p100, family="radial", options=small), repeat=3)
    return Row(
        3,
        f"radial + squeeze planning, 100-vertex part, sized on {TARGET_SET_ON_STARTS} starts "
        "(the sample when the target was set)",
        "s",
        0.5,
        t,
        baseline=t_full,
        baseline_name=f"sized on {SIZING_STARTS} starts (issue 24)",
        report_only=True,
        note="the first step's sample is the only difference",
    )


def _pooled_row(p100, opts, t_inline, inline):
    """The same plan on a warm pool of one process per core, its sizing batches split
    over it (``plan(executor=..., workers=...)``, as the planner node's worker plans)."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    from pff_ros.core.scale.distributed import local_workers

    n = local_workers()
    with ProcessPoolExecutor(n, mp_context=multiprocessing.get_context("spawn")) as ex:
        plan(p100, family="radial", options=opts, executor=ex, workers=n)  # warm the pool
        t, res = best_time(
            lambda: plan(p100, family="radial", options=opts, executor=ex, workers=n), repeat=3)
    same = res.strategy.dumps() == inline.strategy.dumps()
    return Row(
        3,
        f"radial + squeeze planning, 100-vertex part, sizing split over a pool of {n}",
        "s",
        0.5,
        t,
        baseline=t_inline,
        baseline_name="in process",
        report_only=True,
        note="the in-process strategy to the bit" if same else "DIFFERS from in process",
    )


def _growth_rows(rows, quick):
    """Growth with n: analysis + Goldberg (what the paper's bounds count)."""
    ns = [50, 100, 200, 400, 800] + ([] if quick else [1600, 3200])
    for name, analyse, bound in (
        ("squeeze", squeeze_analysis, "O(k^2 n^4)"),
        ("radial", radial_squeeze_analysis, "O(k^2 n^2)"),
    ):
        times = []
        for n in ns:
            part = star(n, seed=3)

            def work(part=part):
                period, _ = symmetry_period(part)
                return plan_orienting(analyse(part).function.reduced(period))

            times.append(best_time(work, repeat=1)[0])
        slope = float(np.polyfit(np.log(ns), np.log(times), 1)[0])
        rows.append(
            Row(
                3,
                f"{name} planning time growth, n = {ns[0]}..{ns[-1]} (log-log slope)",
                "",
                4.0 if name == "squeeze" else 2.0,
                slope,
                report_only=True,
                note=f"beside the paper's bound {bound} (reference exponent shown as target); "
                "times " + ", ".join(f"{n}: {t * 1e3:.0f} ms" for n, t in zip(ns, times)),
            )
        )


if __name__ == "__main__":
    from benchmarks.run import print_table

    print_table(run())
