"""Issue 24 target (walls as fences): the push function of a 1,000-vertex part in at most
10 ms, beside a brute-force baseline measured in the same run (the support function of the
part's hull sampled at 36,000 angles, one descent per start)."""

from __future__ import annotations

import time

import numpy as np
import shapely

from benchmarks.common import Row, best_time
from pff_ros.core.geometry.library import random_star
from pff_ros.core.geometry.part import Part
from pff_ros.core.physics.pushing import push_function


def sampled_push(part, starts, n=36000):
    """The baseline: hull by shapely, h(phi) sampled at n angles, each start walked downhill."""
    hull = np.asarray(shapely.convex_hull(part.geometry).exterior.coords)[:-1]
    v = hull - part.mass.centroid
    grid = np.linspace(0, 2 * np.pi, n, endpoint=False)
    h = (v @ np.stack([np.cos(grid), np.sin(grid)])).max(axis=0)
    idx = np.round(np.mod(starts, 2 * np.pi) / (2 * np.pi) * n).astype(int) % n
    out = np.empty(len(idx))
    for k, i in enumerate(idx):
        while True:
            a, b = h[(i - 1) % n], h[(i + 1) % n]
            if min(a, b) >= h[i]:
                break
            i = (i - 1) % n if a < b else (i + 1) % n
        out[k] = grid[i]
    return out


def run(quick=False):
    part = Part(random_star(1000, 0.5e-3, 1.5e-3, 3), name="star_1000")
    starts = np.random.default_rng(0).uniform(0, 2 * np.pi, 1000)
    fast, pf = best_time(lambda: push_function(part), repeat=5)
    t = time.perf_counter()
    base = sampled_push(part, starts[:100])
    base_t = time.perf_counter() - t
    agree = np.abs(np.mod(pf.final_phi(starts[:100]) - base + np.pi, 2 * np.pi) - np.pi).max()
    return [
        Row(24, "push function of a 1,000-vertex part (hull, stable edges, basins)", "ms", 10.0,
            fast * 1e3, baseline=base_t * 1e3,
            baseline_name="hull sampled at 36,000 angles, 100 descents",
            note=f"{len(pf.stable)} stable orientations; 100 starts agree with the baseline to "
                 f"{np.degrees(agree):.3f} deg (its sampling: 0.01 deg)"),
    ]


if __name__ == "__main__":
    from benchmarks.run import print_table

    print_table(run())
