"""Issue 2 targets: lifted forces in a squeeze for 10,000 poses of a 1,000-vertex part,
and exact lifts on a 256 x 256 actuator grid; each against a shapely baseline."""

from __future__ import annotations

import math

import numpy as np
import shapely
from shapely import affinity
from shapely.geometry import box

from benchmarks.common import Row, best_time
from pff_ros.core.fields.fields import Squeeze
from pff_ros.core.fields.grid import GridField
from pff_ros.core.geometry.library import random_star
from pff_ros.core.geometry.part import Part


def naive_squeeze_lift(part, field, poses):
    """Baseline: shapely clip of the placed part by the half-plane, pose by pose."""
    big = 1.0
    left = affinity.rotate(box(-big, 0, big, big), field.angle, origin=(0, 0), use_radians=True)
    out = []
    for pose in poses:
        g = part.world_geometry(pose)
        pos, neg = g.intersection(left), g.difference(left)
        pc = np.array(g.centroid.coords[0])
        rp = np.array(pos.centroid.coords[0]) - pc if pos.area else np.zeros(2)
        rn = np.array(neg.centroid.coords[0]) - pc if neg.area else np.zeros(2)
        n = field.normal
        f = -n * (pos.area - neg.area)
        m = -(pos.area * (rp[0] * n[1] - rp[1] * n[0]) - neg.area * (rn[0] * n[1] - rn[1] * n[0]))
        out.append((f, m))
    return out


def naive_grid_lift(part, grid, pose, cells):
    """Baseline: shapely intersection of the placed part with every grid cell box."""
    g = part.world_geometry(pose)
    pieces = shapely.intersection(cells, g)
    area = shapely.area(pieces)
    cent = shapely.get_coordinates(shapely.centroid(pieces[area > 0]))
    f = grid.forces.reshape(-1, 2)
    return (area[:, None] * f).sum(0), cent


def run(quick=False):
    rng = np.random.default_rng(0)
    rows = []
    # 1. 1,000-vertex nonconvex part, unit squeeze, 10,000 poses
    part = Part(random_star(1000, 0.5e-3, 1.5e-3, 7))
    field = Squeeze(0.3)
    n = 10_000
    poses = np.column_stack([rng.uniform(-1e-3, 1e-3, (n, 2)), rng.uniform(0, 2 * math.pi, n)])
    t_fast, w = best_time(lambda: field.lift(part, poses), repeat=3)
    n_base = 100 if quick else 300
    t_base, ref = best_time(lambda: naive_squeeze_lift(part, field, poses[:n_base]), repeat=1)
    err = max(np.abs(w.force[k] - ref[k][0]).max() for k in range(n_base)) / part.mass.area
    rows.append(
        Row(
            2,
            "squeeze lift, 1,000-vertex part, 10,000 poses",
            "s",
            1.0,
            t_fast,
            t_base * n / n_base,
            "shapely clip per pose",
            note=f"max rel. force diff {err:.1e}",
        )
    )
    # 2. 200-vertex part on a 256 x 256 grid
    part2 = Part(random_star(200, 0.5e-3, 1.5e-3, 3))
    grid = GridField((-1e-2, -1e-2), 2e-2 / 256, rng.normal(size=(256, 256, 2)))
    m = 200
    poses2 = np.column_stack([rng.uniform(-5e-3, 5e-3, (m, 2)), rng.uniform(0, 2 * math.pi, m)])
    t_grid, wg = best_time(lambda: grid.lift(part2, poses2), repeat=3)
    t_one, _ = best_time(lambda: grid.lift(part2, poses2[:1]), repeat=5)
    xs = grid.origin[0] + np.arange(256) * grid.pitch[0]
    ys = grid.origin[1] + np.arange(256) * grid.pitch[1]
    gx, gy = np.meshgrid(xs, ys)
    cells = shapely.box(
        gx.ravel(), gy.ravel(), gx.ravel() + grid.pitch[0], gy.ravel() + grid.pitch[1]
    )
    k_base = 3 if quick else 10
    t_gbase, gref = best_time(
        lambda: [naive_grid_lift(part2, grid, p, cells) for p in poses2[:k_base]], repeat=1
    )
    gerr = max(np.abs(wg.force[k] - gref[k][0]).max() for k in range(k_base)) / part2.mass.area
    rows.append(
        Row(
            2,
            "grid lift, 200-vertex part, 256x256 grid, per pose (batch of 200)",
            "ms",
            5.0,
            1e3 * t_grid / m,
            1e3 * t_gbase / k_base,
            "shapely cell intersections",
            note=f"single pose {1e3 * t_one:.2f} ms; max rel. force diff {gerr:.1e}",
        )
    )
    return rows


if __name__ == "__main__":
    from benchmarks.run import print_table

    print_table(run())
