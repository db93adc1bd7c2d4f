"""Issue 24 targets on microcilia: every asymmetric library part (and seven asymmetric
polygons about 3 mm across) planned with ``plan`` (auto) to one pose in at most 10 s of
planning, with at most 60 s of simulated execution.  Baseline measured in the same run:
the squeeze family alone, which is what the planner chose before pushes existed."""

from __future__ import annotations

import math
import time

import numpy as np

from benchmarks.common import Row
from pff_ros.core.geometry.library import load_part
from pff_ros.core.geometry.part import Part
from pff_ros.core.planning.plan_context import PlanningError
from pff_ros.core.planning.planner import plan

LIBRARY = ("triangle", "trapezoid", "l_shape", "washer", "dumbbell")


def polygons():
    """The issue's seven asymmetric polygons, about 3 mm across (m)."""
    rng = np.random.default_rng(24)

    def ring(angles, radii):
        return [(1.5e-3 * r * math.cos(a), 1.5e-3 * r * math.sin(a))
                for a, r in zip(angles, radii)]

    hexagon = ring(np.arange(6) * math.pi / 3, 1 + 0.04 * rng.standard_normal(6))
    return {
        "pentagon": ring([0, 1.2, 2.6, 3.7, 5.0], [1, 0.8, 1, 0.9, 0.7]),
        "chevron": [(-1.5e-3, 1e-3), (0, -0.5e-3), (1.5e-3, 1e-3), (1.5e-3, 0.2e-3),
                    (0, -1.3e-3), (-1.5e-3, 0.2e-3)],
        "ell": [(0, 0), (3e-3, 0), (3e-3, 0.8e-3), (0.8e-3, 0.8e-3), (0.8e-3, 2.2e-3),
                (0, 2.2e-3)],
        "star_12": ring(np.arange(24) * math.pi / 12, np.where(np.arange(24) % 2, 0.55, 1.0)
                        * (1 + 0.05 * np.sin(np.arange(24)))),
        "quadrilateral": [(0, 0), (2.8e-3, 0.3e-3), (2.2e-3, 2.1e-3), (0.4e-3, 1.6e-3)],
        "scalene": [(0, 0), (3e-3, 0), (0.9e-3, 1.9e-3)],
        "hexagon_perturbed": hexagon,
    }


def _one(part):
    t = time.perf_counter()
    try:
        r = plan(part, device="microcilia")
    except PlanningError as exc:
        return None, time.perf_counter() - t, str(exc)
    return r, time.perf_counter() - t, ""


def _squeeze(part):
    try:
        s = plan(part, device="microcilia", family="squeeze").strategy
    except PlanningError:
        return "none", math.nan
    return len(s.predicted.poses), s.total_duration


def run(quick=False):
    parts = [load_part(n) for n in LIBRARY]
    if not quick:
        parts += [Part([v], name=k) for k, v in polygons().items()]
    rows, table = [], []
    worst_plan, worst_exec, unique = 0.0, 0.0, 0
    for part in parts:
        result, seconds, why = _one(part)
        before = _squeeze(part)
        if result is None:
            table.append(f"{part.name:18s} no strategy: {why}")
            continue
        s = result.strategy
        n = len(s.predicted.poses)
        unique += n == 1
        worst_plan = max(worst_plan, seconds)
        worst_exec = max(worst_exec, s.total_duration)
        table.append(
            f"{part.name:18s} before: squeeze {before[0]} pose(s) {before[1]:8.1f} s | after: "
            f"{s.family:8s} {n} pose(s) {s.total_duration:6.1f} s simulated, planned in "
            f"{seconds:5.1f} s, verified {result.verification.success_rate:.0%} of "
            f"{result.verification.trials}"
        )
    note = "; ".join(table)
    rows.append(Row(24, "asymmetric parts on microcilia with one predicted pose", "parts",
                    float(len(parts)), float(unique), higher_is_better=True, note=note))
    rows.append(Row(24, "slowest planning of an asymmetric part on microcilia (auto)", "s", 10.0,
                    worst_plan))
    rows.append(Row(24, "longest simulated execution of those plans", "s", 60.0, worst_exec))
    return rows


if __name__ == "__main__":
    from benchmarks.run import print_table

    print_table(run())
