"""Issue 4 targets over real rclpy + Fast DDS: pff_array's pose rate with 10 parts on
microcilia and its command-to-pose latency, and the ~/plan round trip for a 50-vertex
part with verification.  Issue 22: 50 back-to-back ~/plan -> ~/execute pairs beside two
CPU-bound processes, every one running the strategy its plan returned."""

from __future__ import annotations

import os
import threading
import time

import numpy as np

from benchmarks.common import Row

os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")


class Rig:
    """Nodes from ``nodes_factory(context)`` on a Context of their own, one executor each."""

    def __init__(self, nodes_factory):
        import rclpy

        from pff_ros.nodes.harness import NodeGroup

        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx)
        self.nodes = nodes_factory(self.ctx)
        self.group = NodeGroup(self.ctx, self.nodes)

    def close(self):
        self.group.close()


def array_figures(duration=3.0, trials=20):
    from geometry_msgs.msg import PoseArray
    from rclpy.parameter import Parameter
    from std_msgs.msg import Float32MultiArray

    from pff_ros.core.devices import load_device
    from pff_ros.core.devices.compiler import compile_field
    from pff_ros.core.fields.fields import CoarseRadial, Constant
    from pff_ros.nodes.array_sim_node import ArraySimNode
    from pff_ros.nodes.common import STREAM_QOS, command_to_msg

    dev = load_device("microcilia")
    centre = compile_field(CoarseRadial(), dev)
    push = compile_field(Constant((1.0, 0.0)), dev)
    off = np.zeros_like(push.command)
    box = {"stamps": [], "x": None, "event": threading.Event(), "want": None}

    def make(ctx):
        import rclpy

        array = ArraySimNode(
            context=ctx,
            parameter_overrides=[
                Parameter("parts", value=10),
                Parameter("rate_hz", value=100.0),
                Parameter("watchdog_timeout", value=60.0),
            ],
        )
        probe = rclpy.create_node("bench_probe", context=ctx)

        def on_poses(msg):
            now = time.monotonic()
            box["stamps"].append(now)
            x = np.array([p.position.x for p in msg.poses])
            if box["want"] is not None and box["x"] is not None and np.all(x > box["x"] + 1e-12):
                box["latency"] = now - box["want"]
                box["want"] = None
                box["event"].set()
            box["x"] = x

        probe.create_subscription(PoseArray, "parts/poses", on_poses, STREAM_QOS)
        box["pub"] = probe.create_publisher(Float32MultiArray, "array/command", STREAM_QOS)
        return [array, probe]

    rig = Rig(make)
    try:
        time.sleep(1.0)
        box["pub"].publish(command_to_msg(centre.command, centre.labels))
        time.sleep(0.5)
        box["stamps"].clear()
        time.sleep(duration)
        stamps = np.array(box["stamps"])
        rate = (len(stamps) - 1) / (stamps[-1] - stamps[0])
        latencies = []
        for _ in range(trials):
            box["pub"].publish(command_to_msg(off, push.labels))
            time.sleep(0.15)
            box["event"].clear()
            box["latency"] = None
            box["want"] = time.monotonic()
            box["pub"].publish(command_to_msg(push.command, push.labels))
            if box["event"].wait(2.0) and box["latency"] is not None:
                latencies.append(box["latency"])
            time.sleep(0.1)
    finally:
        rig.close()
    return rate, latencies


def tick_baseline(parts=10):
    """Per-tick cost of the simple loop (a fresh simulate() per tick) vs the Stepper."""
    from pff_ros.core.devices import load_device
    from pff_ros.core.devices.compiler import compile_field
    from pff_ros.core.fields.fields import CoarseRadial
    from pff_ros.core.geometry.library import load_part
    from pff_ros.core.physics.dynamics import SettleRule, Stepper, simulate

    dev = load_device("microcilia")
    part = load_part("chip_4x2mm")
    grid = compile_field(CoarseRadial(), dev).realised
    poses = dev.workspace.random_starts(part, parts, np.random.default_rng(0))
    t = time.perf_counter()
    p = poses
    for _ in range(100):
        p = simulate(grid, part, p, 0.01, dev.dynamics, SettleRule(rtol=2e-3)).final
    naive = (time.perf_counter() - t) / 100
    st = Stepper(part, poses, dev.dynamics)
    t = time.perf_counter()
    for _ in range(100):
        st.advance(grid, 0.01)
    return naive, (time.perf_counter() - t) / 100


def plan_round_trip():
    from rclpy.parameter import Parameter
    from std_srvs.srv import Trigger

    from pff_ros.core.geometry.library import random_star
    from pff_ros.nodes.planner_node import PlannerNode

    verts = np.asarray(random_star(50, 0.5e-3, 1.5e-3, 11)[0]).ravel().tolist()

    def make(ctx):
        import rclpy

        # the ideal device: a random 50-vertex star's Goldberg angles are not multiples of
        # 45 deg, so binary microcilia has no strategy for it (the planner says so)
        planner = PlannerNode(
            context=ctx,
            parameter_overrides=[
                Parameter("part.vertices", value=verts),
                Parameter("device", value="ideal"),
            ],
        )
        return [planner, rclpy.create_node("bench_client", context=ctx)]

    rig = Rig(make)
    try:
        client = rig.nodes[1].create_client(Trigger, "/pff_planner/plan")
        client.wait_for_service(timeout_sec=10.0)
        times, results = [], []
        for _ in range(3):
            t = time.perf_counter()
            fut = client.call_async(Trigger.Request())
            while not fut.done():
                time.sleep(0.002)
            times.append(time.perf_counter() - t)
            results.append(fut.result())
    finally:
        rig.close()
    return times, results[-1]


def back_to_back(pairs=50, burners=2):
    """``pairs`` times: set the part (alternating, so each plan differs), ``~/plan``, and at
    once ``~/execute``, beside ``burners`` CPU-bound processes.  Returns (pairs whose
    execute ran the strategy its plan returned, seconds per pair, seconds per pair of a
    client that waits for strategy/status ``ready`` before executing - the only way that
    worked before)."""
    import json
    import subprocess
    import sys

    import rclpy
    from rclpy.parameter import Parameter
    from std_msgs.msg import String
    from std_srvs.srv import Trigger

    from pff_ros.core.run.strategy import strategy_id
    from pff_ros.nodes.common import STREAM_QOS
    from pff_ros.nodes.field_compiler_node import FieldCompilerNode
    from pff_ros.nodes.harness import wait_on
    from pff_ros.nodes.planner_node import PlannerNode

    cv, seen = threading.Condition(), {}

    def on_status(msg):
        st = json.loads(msg.data)
        with cv:
            seen[st.get("strategy_id")] = st["state"]
            cv.notify_all()

    def make(ctx):
        client = rclpy.create_node("bench_b2b", context=ctx)
        client.create_subscription(String, "strategy/status", on_status, STREAM_QOS)
        return [PlannerNode(context=ctx, parameter_overrides=[Parameter("verify", value=False)]),
                FieldCompilerNode(context=ctx, parameter_overrides=[
                    Parameter("array_timeout", value=0.0)]), client]

    def call(client, timeout=120.0):
        done = threading.Event()
        fut = client.call_async(Trigger.Request())
        fut.add_done_callback(lambda _: done.set())
        return fut.result() if done.wait(timeout) else None

    hogs = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(burners)]
    rig = Rig(make)
    try:
        planner, _, node = rig.nodes
        plan = node.create_client(Trigger, "/pff_planner/plan")
        execute = node.create_client(Trigger, "/pff_field_compiler/execute")
        plan.wait_for_service(timeout_sec=30.0)
        execute.wait_for_service(timeout_sec=30.0)
        parts = ["chip_4x2mm", "rect_3x1"]

        def pair(k, wait_ready):
            planner.set_parameters([Parameter("part.name", value=parts[k % 2])])
            p = call(plan)
            sid = strategy_id(p.message)
            if wait_ready:
                wait_on(cv, lambda: seen.get(sid) in ("ready", "running"), 30.0)
            e = call(execute)
            return bool(p.success and e is not None and e.success
                        and wait_on(cv, lambda: seen.get(sid) == "running", 30.0))

        t0 = time.perf_counter()
        good = sum(pair(k, False) for k in range(pairs))
        per_pair = (time.perf_counter() - t0) / pairs
        t0 = time.perf_counter()
        n_base = max(5, pairs // 5)
        for k in range(n_base):
            pair(k, True)
        base = (time.perf_counter() - t0) / n_base
    finally:
        rig.close()
        for h in hogs:
            h.kill()
            h.wait()
    return good, per_pair, base


def run(quick=False):
    import json

    rows = []
    rate, lat = array_figures(2.0 if quick else 3.0, 10 if quick else 20)
    naive, stepper = tick_baseline()
    rows.append(
        Row(
            4,
            "pff_array pose rate at rate_hz=100, 10 parts (within 1% of 100 Hz)",
            "Hz",
            99.0,
            rate,
            higher_is_better=True,
            note=f"simulation per tick {stepper * 1e3:.2f} ms (Stepper) vs {naive * 1e3:.2f} ms "
            f"(fresh simulate() per tick): {naive / stepper:.1f}x",
        )
    )
    med = float(np.median(lat)) * 1e3 if lat else float("inf")
    rows.append(
        Row(
            4,
            "median latency, command -> first pose reflecting it",
            "ms",
            20.0,
            med,
            note=f"{len(lat)} trials, max {max(lat) * 1e3 if lat else float('nan'):.1f} ms",
        )
    )
    times, res = plan_round_trip()
    fam = json.loads(res.message).get("family") if res.success else "FAILED: " + res.message[:200]
    rows.append(
        Row(
            4,
            "~/plan round trip, 50-vertex part (ideal device), with verification",
            "s",
            2.0,
            min(times[1:]),
            note=f"first call {times[0]:.2f} s (worker warm-up); family {fam}",
        )
    )
    pairs = 20 if quick else 50
    good, per_pair, base = back_to_back(pairs)
    rows.append(
        Row(
            22,
            f"back-to-back ~/plan -> ~/execute pairs that run the planned strategy, of "
            f"{pairs}, beside 2 CPU burners",
            "pairs",
            float(pairs),
            float(good),
            higher_is_better=True,
            note=f"{per_pair:.2f} s per pair; a client waiting for status 'ready' in between: "
            f"{base:.2f} s per pair",
        )
    )
    return rows


if __name__ == "__main__":
    from benchmarks.run import print_table

    print_table(run())
