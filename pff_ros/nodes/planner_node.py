"""``pff_planner`` (executable ``planner_node``): plans sensorless strategies.

Input part: ``part/shape`` (geometry_msgs/PolygonStamped, metres, body frame) or the
parameters ``part.name`` / ``part.vertices``; the latest valid input wins.  ``~/plan``
(std_srvs/Trigger) plans for the current part and device, publishes the strategy JSON
on ``strategy`` (std_msgs/String, reliable, transient-local, depth 1) and returns it in
``message``.  See ``msg_docs/nodes.md``.
"""

from __future__ import annotations

import json
import threading
import time

import numpy as np
from geometry_msgs.msg import PolygonStamped
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile
from rclpy.task import Future
from std_msgs.msg import String
from std_srvs.srv import Trigger

from ..core.geometry.part import Part
from ..core.planning.partial import check_goal
from ..core.planning.planner import FAMILIES
from ..core.run.strategy import Strategy, strategy_id
from .common import (
    ACK_TOPIC,
    OK,
    STRATEGY_QOS,
    STREAM_QOS,
    WARN,
    Diagnostics,
    accept,
    guarded,
    guarded_parameters,
    node_device,
    node_part,
    optional_parameter,
    refuse,
    run_node,
    trigger,
)
from .parameters import plan_options, planner_parameters
from .plan_worker import PlanWorker

#: Most ``~/plan`` requests waiting behind the one being planned; more get "busy".
MAX_QUEUED = 8


def part_from_vertices(values, name="part.vertices"):
    """A one-polygon part from a flat ``[x0, y0, x1, y1, ...]`` list (metres)."""
    vals = np.asarray(list(values), dtype=float)
    if len(vals) % 2 or len(vals) < 6:
        raise ValueError(
            f"{name} needs an even number (at least 6) of values [x0, y0, x1, y1, ...], "
            f"got {len(vals)}"
        )
    return Part([vals.reshape(-1, 2)], name="custom")


class PlannerNode(Node):
    def __init__(self, **kwargs):
        super().__init__("pff_planner", **kwargs)
        for name, value, descriptor in planner_parameters():
            self.declare_parameter(name, value, descriptor)
        self.diag = Diagnostics(self, "pff_planner", "planner")
        node_device(self.get_parameter("device").value)
        self.part = node_part(self.get_parameter("part.name").value)
        verts = optional_parameter(self, "part.vertices")
        if verts:
            self.part = part_from_vertices(verts)
        self._pending_part = None
        self._part_refusal = None  # why the last part/shape was refused (until a good part)
        self._acks = {}  # strategy id -> {compiler node: (result, message)}, the newest 32
        self._ack_waiters = []
        self.add_on_set_parameters_callback(self._check_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)
        # planning is CPU-bound: a worker process keeps this node (and any executor it
        # shares) responsive and uses the second core
        self.worker = PlanWorker()
        self._requests = set()  # threads waiting on the worker (joined before destruction)
        self._waiting = 0  # ~/plan requests in progress or queued
        self.pub = self.create_publisher(String, "strategy", STRATEGY_QOS)
        self.create_subscription(PolygonStamped, "part/shape", self._on_shape, 10)
        self.create_subscription(String, ACK_TOPIC, self._on_ack, STREAM_QOS)
        # reentrant: every request is taken from DDS at once and awaits its turn here (a
        # mutually exclusive group held them in the service queue, which dropped some);
        # beyond MAX_QUEUED the reply is "busy, try again"
        self.create_service(
            Trigger,
            "~/plan",
            self._on_plan,
            qos_profile=QoSProfile(depth=100),
            callback_group=ReentrantCallbackGroup(),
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
    @guarded_parameters
    def _check_parameters(self, params):
        """Validate the whole request; nothing is applied here (see _apply_parameters)."""
        self._pending_part = None
        for p in params:
            try:
                if p.name == "device":
                    node_device(p.value)
                elif p.name == "goal":
                    check_goal(p.value)
                elif p.name == "family" and p.value != "auto" and p.value not in FAMILIES:
                    raise ValueError(
                        f"unknown family {p.value!r} (choose auto, {', '.join(FAMILIES)})"
                    )
                elif p.name == "part.name":
                    self._pending_part = self._fitting(node_part(p.value))
                elif p.name == "part.vertices" and p.type_ != Parameter.Type.NOT_SET:
                    self._pending_part = self._fitting(part_from_vertices(p.value))
            except ValueError as exc:
                self._pending_part = None
                return refuse(self.diag.reject(f"parameter {p.name}", exc))
        return accept()

    def _fitting(self, part):
        """``part`` if it fits the device (ValueError with both sizes otherwise: a part in
        millimetres where metres are expected is refused here, not after planning)."""
        device = self.get_parameter("device").value
        reason = node_device(device).workspace.fit_refusal(part, device)
        if reason:
            raise ValueError(reason)
        return part

    def _apply_parameters(self, params):
        if self._pending_part is not None:
            self.part, self._pending_part = self._pending_part, None
            self._part_refusal = None
            self.diag.report(OK, f"part set to {self.part.name}", part=self.part.name)

    @guarded("part/shape")
    def _on_shape(self, msg: PolygonStamped):
        try:
            pts = [[p.x, p.y] for p in msg.polygon.points]
            if len(pts) < 3:
                raise ValueError(f"a polygon needs at least 3 points, got {len(pts)}")
            part = self._fitting(Part([pts], name=(msg.header.frame_id or "shape")[:64]))
        except ValueError as exc:
            self._part_refusal = self.diag.reject("part/shape", exc)
            return
        self.part, self._part_refusal = part, None
        self.diag.report(OK, f"part set from part/shape ({len(pts)} vertices)", part=part.name)

    # -------------------------------------------------------------- service
    def _options(self):
        return plan_options(lambda name: self.get_parameter(name).value)

    @guarded("plan request")
    async def _on_plan(self, request, response):
        if self._waiting > MAX_QUEUED:
            response.success = False
            response.message = (
                f"busy: {self._waiting} plan requests are in progress or waiting; try again"
            )
            self.diag.report(WARN, response.message)
            return response
        self._waiting += 1
        try:
            return await self._plan(response)
        finally:
            self._waiting -= 1

    async def _in_worker(self, part_json, device, family, options, timeout):
        """Plan in the worker process; awaited, so this node keeps serving meanwhile.  The
        thread hands the reply over through a guard condition, which wakes the executor
        at once (a future completed from a plain thread waits for the next timer tick)."""
        future = Future(executor=self.executor)
        box = {}

        def deliver():
            if "reply" in box and not future.done():
                future.set_result(box["reply"])

        guard = self.create_guard_condition(deliver)

        def work():
            try:
                box["reply"] = self.worker.request(part_json, device, family, options, timeout)
            except Exception as exc:  # noqa: BLE001 - the request must get an answer
                box["reply"] = {"ok": False, "verification": None,
                                "payload": f"internal error {type(exc).__name__}: {exc}"}
            trigger(guard)
            self._requests.discard(threading.current_thread())

        thread = threading.Thread(target=work, daemon=True)
        self._requests.add(thread)
        thread.start()
        try:
            return await future
        finally:
            self.destroy_guard_condition(guard)

    async def _plan(self, response):
        if self._part_refusal is not None:
            # planning the part before it would answer a question nobody asked
            response.success = False
            response.message = (f"no plan: the last part/shape was refused ({self._part_refusal});"
                                " send a valid part")
            return response
        device, family = self.get_parameter("device").value, self.get_parameter("family").value
        timeout = float(self.get_parameter("plan_timeout").value)
        part = self.part
        part_json = dict(part.to_json(), name=part.name)
        options = self._options()
        reply = await self._in_worker(part_json, device, family, options, timeout)
        ok, payload, ver = reply["ok"], reply["payload"], reply["verification"]
        if not ok:
            response.success = False
            response.message = self.diag.reject(
                f"plan request for {part.name} on {device}", payload
            )
            return response
        strategy = Strategy.loads(payload)
        sid = strategy_id(payload)
        self._acks.pop(sid, None)  # the same text planned before: wait for fresh acks
        self.pub.publish(String(data=payload))
        acks, missing = await self._acknowledged(sid)
        refused = {n: m for n, (r, m) in acks.items() if r == "refused"}
        if refused:
            response.success = False
            response.message = self.diag.reject(
                f"plan for {part.name} on {device}",
                "the strategy is published but "
                + "; ".join(f"{n} refused it: {m}" for n, m in sorted(refused.items())),
            )
            return response
        if missing:
            self.diag.report(WARN, f"no acknowledgement of strategy {sid} within "
                                   f"{self.get_parameter('ack_timeout').value:g} s from "
                                   f"{', '.join(sorted(missing))}")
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

    # -------------------------------------------------------------- acknowledgements
    @guarded("strategy/ack")
    def _on_ack(self, msg):
        ack = json.loads(msg.data)
        sid, node = str(ack["strategy_id"]), str(ack["node"])
        self._acks.setdefault(sid, {})[node] = (str(ack["result"]), str(ack.get("message", "")))
        while len(self._acks) > 32:
            self._acks.pop(next(iter(self._acks)))
        for fut in self._ack_waiters:
            if not fut.done():
                fut.set_result(None)

    def _compilers(self):
        """The nodes that acknowledge strategies (every field compiler on this graph)."""
        infos = self.get_publishers_info_by_topic(self.resolve_topic_name(ACK_TOPIC))
        return {(i.node_namespace.rstrip("/") + "/" + i.node_name) for i in infos}

    async def _acknowledged(self, sid):
        """Wait until every field compiler acknowledged strategy ``sid`` (or ack_timeout
        s of steady time passed): ``(acks, missing)``, acks by compiler node."""
        end = time.monotonic() + float(self.get_parameter("ack_timeout").value)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        while True:
            acks = self._acks.get(sid, {})
            missing = self._compilers() - set(acks)
            left = end - time.monotonic()
            if not missing or left <= 0:
                return dict(acks), missing
            fut = Future(executor=self.executor)
            self._ack_waiters.append(fut)
            # re-check the graph now and then: a compiler may appear or go away meanwhile
            timer = self.create_timer(min(left, 0.2), lambda: fut.done() or fut.set_result(None),
                                      clock=steady)
            try:
                await fut
            finally:
                self.destroy_timer(timer)
                self._ack_waiters.remove(fut)

    def destroy_node(self):
        # the worker's death ends each waiting thread within PlanWorker.POLL_S; join them,
        # since a thread still in rclpy (its guard's trigger) at interpreter exit aborts
        # the process ("terminate called without an active exception")
        self.worker.close()
        for thread in list(self._requests):
            thread.join(timeout=5.0)
        return super().destroy_node()


def main(args=None):
    return run_node(PlannerNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
