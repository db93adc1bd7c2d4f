"""Issue 16 targets: the exact nodal lift per pose (a 10-vertex part on a 5-segment
curve) beside the adaptive quadrature it replaces, measured in the same run; planning
the Fig. 6 triangle and trapezoid on the vibratory plate with verification; and
pff_array running the plate (one-hot mode commands) at rate_hz = 100 with 10 parts, over
real rclpy and Fast DDS."""

from __future__ import annotations

import math
import time

import numpy as np

from benchmarks.bench_nodes import Rig
from benchmarks.common import Row
from pff_ros.core.fields.fields import Nodal
from pff_ros.core.geometry.library import library_part, random_star
from pff_ros.core.geometry.part import Part
from pff_ros.core.planning.planner import PlanOptions, plan


def bent_curve(segments=5, length=0.1, seed=3):
    rng = np.random.default_rng(seed)
    heading, pts = 0.0, [np.zeros(2)]
    for _ in range(segments):
        heading += rng.uniform(-0.3, 0.3)
        pts.append(pts[-1] + length * np.array([math.cos(heading), math.sin(heading)]))
    return np.array(pts) - np.mean(pts, axis=0)


def lift_figures(poses=2000, quadrature_poses=40):
    part = Part(random_star(10, 0.01, 0.03, 4))
    field = Nodal(bent_curve())
    rng = np.random.default_rng(0)
    centres = rng.normal(scale=0.08, size=(poses, 2))
    p = part.pose_from_centroid(centres, rng.uniform(0, 2 * math.pi, poses))
    field.lift(part, p[:10])  # region boundaries, once per curve
    best = float("inf")
    for _ in range(3):
        t = time.perf_counter()
        w = field.lift(part, p)
        best = min(best, time.perf_counter() - t)
    t = time.perf_counter()
    f_q, m_q, _ = field._quadrature_lift(part, p[:quadrature_poses])
    quad = (time.perf_counter() - t) / quadrature_poses
    err = np.abs(w.force[:quadrature_poses] - f_q).max() / part.mass.area
    exact = float(field.geometry.exact_for(part, p).mean())
    t = time.perf_counter()
    u = field.lifted_potential(part, p)
    pot = (time.perf_counter() - t) / poses
    t = time.perf_counter()
    u_q = field._quadrature_potential(part, p[:3])
    pot_quad = (time.perf_counter() - t) / 3
    pot_err = np.abs(u[:3] - u_q).max() / (part.mass.area * part.mass.radius)
    return best / poses, quad, err, exact, (pot, pot_quad, pot_err)


def plate_rate(duration=3.0, parts=10):
    """Pose rate of pff_array on the plate with ``parts`` hex nuts and node_a on."""
    import rclpy
    from geometry_msgs.msg import PoseArray
    from rclpy.parameter import Parameter
    from std_msgs.msg import Float32MultiArray

    from pff_ros.core.devices import load_device
    from pff_ros.core.devices.compiler import compile_field
    from pff_ros.nodes.array_sim_node import ArraySimNode
    from pff_ros.nodes.common import STREAM_QOS, command_to_msg

    dev = load_device("vibratory_plate")
    node = compile_field(dev.vocabulary[0].field, dev)
    box = {"stamps": []}

    def make(ctx):
        array = ArraySimNode(context=ctx, parameter_overrides=[
            Parameter("device", value="vibratory_plate"),
            Parameter("part.name", value="plate_hex_nut"),
            Parameter("parts", value=parts),
            Parameter("rate_hz", value=100.0),
            Parameter("watchdog_timeout", value=60.0),
        ])
        probe = rclpy.create_node("bench_plate_probe", context=ctx)
        probe.create_subscription(
            PoseArray, "parts/poses", lambda m: box["stamps"].append(time.monotonic()),
            STREAM_QOS,
        )
        box["pub"] = probe.create_publisher(Float32MultiArray, "array/command", STREAM_QOS)
        return [array, probe]

    rig = Rig(make)
    try:
        time.sleep(1.0)
        for _ in range(3):
            box["pub"].publish(command_to_msg(node.command, node.labels))
            time.sleep(0.1)
        box["stamps"].clear()
        time.sleep(duration)
        stamps = np.array(box["stamps"])
    finally:
        rig.close()
    return (len(stamps) - 1) / (stamps[-1] - stamps[0])


def run(quick=False):
    rows = []
    per_pose, quad, err, exact, (pot, pot_quad, pot_err) = lift_figures()
    rows.append(Row(16, "nodal lift, 10-vertex part on a 5-segment curve, per pose", "us", 50.0,
                    per_pose * 1e6, quad * 1e6, "adaptive boundary quadrature (rtol 1e-7)",
                    note=f"largest force difference {err:.1e} of m*area; {exact:.0%} of the "
                    "poses exact (the rest by quadrature)"))
    rows.append(Row(16, "nodal lifted potential, same part and curve, per pose", "us", 0.0,
                    pot * 1e6, pot_quad * 1e6, "adaptive triangle quadrature (rtol 1e-7)",
                    report_only=True, note=f"largest difference {pot_err:.1e} of m*area*r_P"))
    for name in ("plate_triangle", "plate_trapezoid"):
        part = library_part(name)
        t = time.perf_counter()
        res = plan(part, device="vibratory_plate", options=PlanOptions(trials=200))
        wall = time.perf_counter() - t
        rows.append(Row(16, f"plan + verify {name} on vibratory_plate (200 starts)", "s", 30.0,
                        wall, note=f"{res.strategy.predicted.describe()}; verified "
                        f"{res.verification.success_rate:.0%}; complete "
                        f"{res.strategy.metadata.get('complete')}"))
    rate = plate_rate(2.0 if quick else 3.0)
    rows.append(Row(16, "pff_array on vibratory_plate at rate_hz=100, 10 hex nuts, node_a on",
                    "Hz", 99.0, rate, higher_is_better=True,
                    note="poses per second over Fast DDS, contacts and wall on"))
    return rows


if __name__ == "__main__":
    from benchmarks.run import print_table

    print_table(run())
