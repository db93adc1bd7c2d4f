"""``pff_planner`` (executable ``planner_node``): plans sensorless strategies.

Input part: ``part/shape`` (geometry_msgs/PolygonStamped, metres, body frame) or the
parameters ``part.name`` / ``part.vertices``; the latest valid input wins.  ``~/plan``
(std_srvs/Trigger) plans for the current part and device, publishes the strategy JSON
on ``strategy`` (std_msgs/String, reliable, transient-local, depth 1) and returns it in
``message``.  See ``msg_docs/nodes.md``.
"""

from __future__ import annotations

import math
import threading

import numpy as np
from geometry_msgs.msg import PolygonStamped
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.task import Future
from std_msgs.msg import String
from std_srvs.srv import Trigger

from ..core.devices import DEFAULT_DEVICE, device_names, load_device
from ..core.library import default_part_name, load_part
from ..core.part import Part
from ..core.planner import FAMILIES
from ..core.strategy import Strategy
from .common import (
    OK,
    STRATEGY_QOS,
    WARN,
    Diagnostics,
    accept,
    describe,
    optional_parameter,
    refuse,
    run_node,
)
from .plan_worker import PlanWorker


def part_from_vertices(values, name="part.vertices"):
    """A one-polygon part from a flat ``[x0, y0, x1, y1, ...]`` list (metres)."""
    vals = list(values)
    if len(vals) % 2:
        raise ValueError(
            f"{name} needs an even number of values [x0, y0, x1, y1, ...], got {len(vals)}"
        )
    return Part([np.asarray(vals, dtype=float).reshape(-1, 2)], name="custom")


class PlannerNode(Node):
    def __init__(self, **kwargs):
        super().__init__("pff_planner", **kwargs)
        self.declare_parameter(
            "device",
            DEFAULT_DEVICE,
            describe(
                "device profile to plan for", constraints="one of: " + ", ".join(device_names())
            ),
        )
        self.declare_parameter(
            "family",
            "auto",
            describe("planner family", constraints="auto or one of: " + ", ".join(FAMILIES)),
        )
        self.declare_parameter(
            "verify", True, describe("verify every strategy by batch simulation")
        )
        self.declare_parameter(
            "trials",
            200,
            describe("random starts of the verification", minimum=1, maximum=100000, integer=True),
        )
        self.declare_parameter(
            "seed", 0, describe("seed of durations and verification", minimum=0, integer=True)
        )
        self.declare_parameter(
            "position_tolerance",
            0.0,
            describe(
                "prediction tolerance on position, m (0: 2% of the part radius)",
                minimum=0.0,
                maximum=1.0,
            ),
        )
        self.declare_parameter(
            "angle_tolerance",
            0.0,
            describe(
                "prediction tolerance on angle, rad (0: 0.02 rad)", minimum=0.0, maximum=math.pi
            ),
        )
        self.declare_parameter(
            "part.name", default_part_name(), describe("part from config/parts.yaml")
        )
        self.declare_parameter(
            "part.vertices",
            Parameter.Type.DOUBLE_ARRAY,
            describe(
                "one polygon as [x0, y0, x1, y1, ...] in metres (overrides part.name when set)"
            ),
        )
        self.diag = Diagnostics(self, "pff_planner", "planner")
        self.part = load_part(self.get_parameter("part.name").value)
        verts = optional_parameter(self, "part.vertices")
        if verts:
            self.part = part_from_vertices(verts)
        self._pending_part = None
        self.add_on_set_parameters_callback(self._check_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)
        # planning is CPU-bound: a worker process keeps this node (and any executor it
        # shares) responsive and uses the second core
        self.worker = PlanWorker()
        self.pub = self.create_publisher(String, "strategy", STRATEGY_QOS)
        self.create_subscription(PolygonStamped, "part/shape", self._on_shape, 10)
        self.create_service(
            Trigger, "~/plan", self._on_plan, callback_group=MutuallyExclusiveCallbackGroup()
        )
        self.create_timer(1.0, self.diag.publish)
        self.diag.report(
            OK,
            f"ready: part {self.part.name}, device {self.get_parameter('device').value}",
            part=self.part.name,
        )
        self.get_logger().info(
            f"pff_planner ready (part {self.part.name}, "
            f"device {self.get_parameter('device').value})"
        )

    # -------------------------------------------------------------- inputs
    def _check_parameters(self, params):
        """Validate the whole request; nothing is applied here (see _apply_parameters)."""
        self._pending_part = None
        for p in params:
            try:
                if p.name == "device":
                    load_device(p.value)
                elif p.name == "family" and p.value != "auto" and p.value not in FAMILIES:
                    raise ValueError(
                        f"unknown family {p.value!r} (choose auto, {', '.join(FAMILIES)})"
                    )
                elif p.name == "part.name":
                    self._pending_part = load_part(p.value)
                elif p.name == "part.vertices" and p.type_ != Parameter.Type.NOT_SET:
                    self._pending_part = part_from_vertices(p.value)
            except ValueError as exc:
                self._pending_part = None
                return refuse(self.diag.reject(f"parameter {p.name}", exc))
        return accept()

    def _apply_parameters(self, params):
        if self._pending_part is not None:
            self.part, self._pending_part = self._pending_part, None
            self.diag.report(OK, f"part set to {self.part.name}", part=self.part.name)

    def _on_shape(self, msg: PolygonStamped):
        try:
            pts = [[p.x, p.y] for p in msg.polygon.points]
            part = Part([pts], name=msg.header.frame_id or "shape")
        except ValueError as exc:
            self.diag.reject("part/shape", exc)
            return
        self.part = part
        self.diag.report(OK, f"part set from part/shape ({len(pts)} vertices)", part=part.name)

    # -------------------------------------------------------------- service
    def _options(self):
        g = self.get_parameter
        return {
            "verify": bool(g("verify").value),
            "trials": int(g("trials").value),
            "seed": int(g("seed").value),
            "position_tol": g("position_tolerance").value or None,
            "angle_tol": g("angle_tolerance").value or None,
        }

    async def _on_plan(self, request, response):
        device, family = self.get_parameter("device").value, self.get_parameter("family").value
        part = self.part
        part_json = dict(part.to_json(), name=part.name)
        options = self._options()
        # plan in the worker process; await it so this node keeps serving meanwhile.  The
        # thread hands the reply over through a guard condition, which wakes the executor
        # at once (a future completed from a plain thread waits for the next timer tick)
        future = Future(executor=self.executor)
        box = {}

        def deliver():
            if "reply" in box and not future.done():
                future.set_result(box["reply"])

        guard = self.create_guard_condition(deliver)

        def work():
            box["reply"] = self.worker.request(part_json, device, family, options)
            guard.trigger()

        threading.Thread(target=work, daemon=True).start()
        try:
            reply = await future
        finally:
            self.destroy_guard_condition(guard)
        ok, payload, ver = reply["ok"], reply["payload"], reply["verification"]
        if not ok:
            response.success = False
            response.message = self.diag.reject(
                f"plan request for {part.name} on {device}", payload
            )
            return response
        strategy = Strategy.loads(payload)
        self.pub.publish(String(data=payload))
        level = OK if ver is None or ver["success_rate"] == 1.0 else WARN
        self.diag.report(
            level,
            f"planned {strategy.family} for {part.name} on {device}: {len(strategy.steps)} steps",
            part=part.name,
            family=strategy.family,
            steps=len(strategy.steps),
            success_rate="n/a" if ver is None else f"{ver['success_rate']:.3f}",
        )
        self.get_logger().info(
            f"published a {strategy.family} strategy with {len(strategy.steps)} steps for "
            f"{part.name} on {device}"
        )
        response.success = True
        response.message = payload
        return response

    def destroy_node(self):
        self.worker.close()
        return super().destroy_node()


def main(args=None):
    return run_node(PlannerNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
