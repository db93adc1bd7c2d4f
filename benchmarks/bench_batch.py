"""Issue 11 figures: contact physics for batches.

- pff_array with 50 parts and contacts at rate_hz = 100 (real rclpy over Fast DDS);
- ``pff batch`` for 20 parts (the 1 mm chip on microcilia), cold (capacity measured) and
  warm (capacity cached);
- 200 parts x 10 s of simulated time in the core.

Baselines measured in the same run: the per-pair shapely overlap check (every pair
intersected, what a hand-made contact test does each tick) and one drop after another
for the capacity's 20 drops.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time

import numpy as np

from benchmarks.common import Row

os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")


def pairwise_overlap_check(parts, poses):
    """The simple baseline: every pair of parts intersected with shapely."""
    geoms = [p.world_geometry(q) for p, q in zip(parts, poses)]
    worst = 0.0
    for i in range(len(geoms)):
        for j in range(i + 1, len(geoms)):
            a = geoms[i].intersection(geoms[j]).area
            worst = max(worst, a / min(geoms[i].area, geoms[j].area))
    return worst


def array_rate(parts=50, duration=3.0):
    """The rate of ``parts/poses`` from an ``array_sim_node`` process of its own (as it
    runs on a robot), commanded by and counted in this process."""
    import rclpy
    from geometry_msgs.msg import PoseArray
    from rclpy.executors import SingleThreadedExecutor
    from std_msgs.msg import Float32MultiArray

    from pff_ros.core.devices import load_device
    from pff_ros.core.devices.compiler import compile_field
    from pff_ros.core.fields.fields import CoarseRadial
    from pff_ros.core.geometry.library import load_part
    from pff_ros.core.physics.contact import max_overlap_fraction, overlap_stats
    from pff_ros.nodes.common import STREAM_QOS, command_to_msg, poses_from_msg

    dev = load_device("microcilia")
    centre = compile_field(CoarseRadial(), dev)
    proc = subprocess.Popen(
        [sys.executable, "-m", "pff_ros.nodes.array_sim_node", "--ros-args",
         "-p", "part.name:=chip_1x1mm", "-p", f"parts:={parts}", "-p", "rate_hz:=100.0",
         "-p", "watchdog_timeout:=60.0", "--log-level", "warn"],
        env=dict(os.environ),
    )
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node("bench_batch_probe", context=ctx)
    box = {"stamps": [], "last": None}

    def on_poses(msg):
        box["stamps"].append(time.monotonic())
        box["last"] = msg

    node.create_subscription(PoseArray, "parts/poses", on_poses, STREAM_QOS)
    pub = node.create_publisher(Float32MultiArray, "array/command", STREAM_QOS)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    try:
        deadline = time.monotonic() + 30.0
        while not box["stamps"] and time.monotonic() < deadline:
            ex.spin_once(timeout_sec=0.05)
        msg = command_to_msg(centre.command, centre.labels)
        t_end = time.monotonic() + 1.0
        while time.monotonic() < t_end:
            pub.publish(msg)
            ex.spin_once(timeout_sec=0.05)
        box["stamps"].clear()
        t_end = time.monotonic() + duration
        last_cmd = 0.0
        while time.monotonic() < t_end:
            if time.monotonic() - last_cmd > 0.2:
                pub.publish(msg)
                last_cmd = time.monotonic()
            ex.spin_once(timeout_sec=0.01)
        stamps = np.array(box["stamps"])
        poses = poses_from_msg(box["last"])
    finally:
        proc.terminate()
        proc.wait(timeout=10)
        node.destroy_node()
        rclpy.shutdown(context=ctx)
    part = load_part("chip_1x1mm")
    parts_list = [part] * len(poses)
    t = time.perf_counter()
    frac = overlap_stats(parts_list, poses)[0]
    tree = time.perf_counter() - t
    t = time.perf_counter()
    pairwise_overlap_check(parts_list, poses)
    naive = time.perf_counter() - t
    assert abs(frac - max_overlap_fraction(parts_list, poses)[0]) < 1e-12
    rate = (len(stamps) - 1) / (stamps[-1] - stamps[0]) if len(stamps) > 1 else 0.0
    return rate, frac, tree, naive


def pff_batch_times(parts=20):
    cmd = [
        sys.executable,
        "-m",
        "pff_ros.cli",
        "batch",
        "chip_1x1mm",
        "--parts",
        str(parts),
        "--seed",
        "1",
        "--json",
    ]
    env = dict(os.environ, PFF_CACHE_DIR=tempfile.mkdtemp(prefix="pff_bench_"))
    times, outs = [], []
    for _ in range(2):  # cold: the capacity is measured; warm: it is cached
        t = time.perf_counter()
        proc = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=1800)
        times.append(time.perf_counter() - t)
        outs.append(proc)
    return times, outs


def core_200(duration=10.0):
    from pff_ros.core.devices import load_device
    from pff_ros.core.devices.compiler import compile_field
    from pff_ros.core.fields.fields import CoarseRadial
    from pff_ros.core.geometry.library import load_part
    from pff_ros.core.physics.contact import random_drop
    from pff_ros.core.run.engine import run_world

    dev = load_device("m_chip_pixel")
    part = load_part("chip_1x1mm")
    field = compile_field(CoarseRadial(dev.workspace.centre, dev.force_per_area), dev).realised
    parts = [part] * 200
    starts = random_drop(parts, dev.workspace, np.random.default_rng(4))
    t = time.perf_counter()
    rep, world = run_world(
        field, parts, starts, duration, dev.workspace, dev.boundary, dev.dynamics
    )
    elapsed = time.perf_counter() - t
    ticks = int(round(world.time / (duration / max(1, int(np.ceil(duration / (0.2 * 1.0)))))))
    t = time.perf_counter()
    pairwise_overlap_check(parts, rep.final)
    naive = time.perf_counter() - t
    return elapsed, rep, naive, ticks


def capacity_speedup():
    from pff_ros.core.geometry.library import load_part
    from pff_ros.core.planning.batch import plan_batch
    from pff_ros.core.planning.planner import plan_for_cells
    from pff_ros.core.run.batches import run_batch, run_drops

    die = load_part("chip_4x2mm")
    bp = plan_batch(die, "microcilia", plan_for_cells(die, "microcilia"), capacity=False)
    t = time.perf_counter()
    together = run_drops(bp, 6, range(20))
    t_together = time.perf_counter() - t
    t = time.perf_counter()
    alone = [run_batch(bp, 6, seed=s) for s in range(20)]
    t_alone = time.perf_counter() - t
    same = all(np.allclose(a.final, b.final, atol=1e-9) for a, b in zip(together, alone))
    return t_together, t_alone, same


def compiled_cell_sum_speedup(drops=4):
    """``drops`` seeded drops of 14 dies on microcilia with the grid's cell sum compiled
    (numba) and in numpy (the baseline, the same run; the numpy forms of every
    integration kernel): seconds each, and whether every
    final pose is bitwise the same."""
    from pff_ros.core.geometry import integrals
    from pff_ros.core.geometry.library import load_part
    from pff_ros.core.planning.batch import plan_batch
    from pff_ros.core.planning.planner import plan_for_cells
    from pff_ros.core.run.batches import run_drops

    die = load_part("chip_4x2mm")
    bp = plan_batch(die, "microcilia", plan_for_cells(die, "microcilia"), capacity=False)
    run_drops(bp, 14, range(1))  # compile (or load) the loop first
    t = time.perf_counter()
    compiled = run_drops(bp, 14, range(drops))
    t_compiled = time.perf_counter() - t
    with integrals.numpy_forms():  # what a machine without numba runs
        t = time.perf_counter()
        numpy_form = run_drops(bp, 14, range(drops))
        t_numpy = time.perf_counter() - t
    same = all(np.array_equal(a.final, b.final) for a, b in zip(compiled, numpy_form))
    return t_compiled, t_numpy, same


def _compiled_row(quick):
    drops = 2 if quick else 4
    t_compiled, t_numpy, same = compiled_cell_sum_speedup(drops)
    return Row(23, f"{drops} seeded drops of 14 dies with contacts, cell sum compiled (numba)",
               "s", t_numpy, t_compiled, baseline=t_numpy, baseline_name="the numpy cell sum",
               report_only=True, note=f"final poses bitwise the same: {same}")


def run(quick=False):
    rows = [_compiled_row(quick)]
    rate, frac, tree, naive = array_rate(50, 2.0 if quick else 3.0)
    rows.append(
        Row(
            11,
            "pff_array pose rate, 50 parts with contacts at rate_hz=100 (own process)",
            "Hz",
            99.0,
            rate,
            higher_is_better=True,
            note=f"largest overlap {100 * frac:.3f} % of a part; overlap check "
            f"{tree * 1e3:.1f} ms "
            f"(STRtree) vs {naive * 1e3:.1f} ms (every pair): {naive / max(tree, 1e-9):.0f}x",
        )
    )
    elapsed, rep, naive200, _ = core_200(5.0 if quick else 10.0)
    sim = 5.0 if quick else 10.0
    rows.append(
        Row(
            11,
            f"core: 200 parts x {sim:g} s simulated with contacts (m_chip_pixel)",
            "s",
            30.0 * sim / 10.0,
            elapsed,
            note=f"largest overlap {100 * rep.max_overlap:.3f} %, lost {int(rep.lost.sum())}; "
            "one per-pair "
            f"shapely overlap check of the 200 takes {naive200 * 1e3:.0f} ms",
        )
    )
    t_together, t_alone, same = capacity_speedup()
    rows.append(
        Row(
            11,
            "20 seeded drops of 6 dies (the capacity test), batched",
            "s",
            t_alone,
            t_together,
            baseline=t_alone,
            baseline_name="one drop after another",
            report_only=True,
            note=f"same final poses: {same}",
        )
    )
    if not quick:
        times, outs = pff_batch_times(20)
        ok = all(p.returncode in (0, 1) for p in outs)
        failure = "" if ok else " FAILED: " + outs[-1].stderr[-200:]
        try:
            import json

            res = json.loads(outs[-1].stdout)
            cap = res["strategy"]["metadata"].get("capacity")
            oriented = (
                f"{sum(res['oriented'])}/20 oriented (capacity {cap} of {res['cells']} cells)"
            )
        except (ValueError, KeyError):
            oriented = "no JSON"
        rows.append(
            Row(
                11,
                "pff batch chip_1x1mm --parts 20 (capacity cached)",
                "s",
                10.0,
                times[1],
                baseline=times[0],
                baseline_name="first run (capacity measured)",
                note=f"first run {times[0]:.1f} s measures the capacity; {oriented}; exit codes "
                f"{[p.returncode for p in outs]}{failure}",
            )
        )
    return rows


if __name__ == "__main__":
    from benchmarks.run import print_table

    print_table(run())
