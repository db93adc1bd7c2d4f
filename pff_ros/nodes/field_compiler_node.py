"""``pff_field_compiler`` (executable ``field_compiler_node``): compiles the latest
``strategy`` for its device and streams it as ``array/command`` at every step change and
at ``heartbeat_hz``; ``strategy/status``, ``field/markers``, ``~/execute``, ``~/abort``
(msg_docs/nodes.md).  Compiling, timing and the monitor's decisions live in
:mod:`pff_ros.core.execution`; this node only moves messages."""
from __future__ import annotations

import json

import numpy as np
from geometry_msgs.msg import PoseArray
from rclpy.node import Node
from std_msgs.msg import Float32MultiArray, String
from std_srvs.srv import Trigger
from visualization_msgs.msg import MarkerArray

from ..core import execution
from ..core.compiler import NotRealisableError
from ..core.devices import DEFAULT_DEVICE, device_names, load_device
from ..core.strategy import Strategy
from .common import (
    DEFAULT_FRAME,
    LEVELS,
    OK,
    STRATEGY_QOS,
    STREAM_QOS,
    WARN,
    Diagnostics,
    accept,
    command_to_msg,
    describe,
    field_markers,
    poses_from_msg,
    refuse,
    run_node,
)


class FieldCompilerNode(Node):
    def __init__(self, **kwargs):
        super().__init__("pff_field_compiler", **kwargs)
        d = self.declare_parameter
        d("device", DEFAULT_DEVICE, describe("device profile to compile for",
                                             constraints="one of: " + ", ".join(device_names())))
        d("heartbeat_hz", 10.0, describe("command heartbeat rate, Hz", minimum=0.1, maximum=1e3))
        d("nearest", False, describe(
            "approximate fields the device cannot realise (the error figures say how near)"))
        d("frame_id", DEFAULT_FRAME, describe("frame of the field markers"))
        d("marker_stride", 1, describe("draw every n-th pixel's arrow", minimum=1, maximum=1000,
                                       integer=True))
        d("monitor.enabled", False, describe(
            "watch parts/poses (a camera) after each step and at the end of the strategy; "
            "restart it when a part is outside the predicted equilibrium set"))
        d("monitor.max_restarts", 3, describe("restarts before giving up", minimum=0, maximum=1000,
                                              integer=True))
        g = self.get_parameter
        self.device = load_device(g("device").value)
        self.nearest = bool(g("nearest").value)
        self.frame_id = g("frame_id").value
        self.marker_stride = int(g("marker_stride").value)
        self.monitor_enabled = bool(g("monitor.enabled").value)
        self.policy = execution.RestartPolicy(int(g("monitor.max_restarts").value))
        self.diag = Diagnostics(self, "pff_field_compiler", self.device.name)
        self.loaded = None       # CompiledStrategy
        self.run = None          # StrategyRun while running
        self.state = "idle"
        self.message = "waiting for a strategy"
        self.observed = None
        self._pending = {}
        self.add_on_set_parameters_callback(self._check_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)
        self.cmd_pub = self.create_publisher(Float32MultiArray, "array/command", STREAM_QOS)
        self.status_pub = self.create_publisher(String, "strategy/status", STREAM_QOS)
        self.marker_pub = self.create_publisher(MarkerArray, "field/markers", STREAM_QOS)
        self.create_subscription(String, "strategy", self._on_strategy, STRATEGY_QOS)
        self.create_subscription(PoseArray, "parts/poses", self._on_poses, STREAM_QOS)
        self.create_service(Trigger, "~/execute", self._on_execute)
        self.create_service(Trigger, "~/abort", self._on_abort)
        self.boundary = None
        self.timer = self.create_timer(1.0 / g("heartbeat_hz").value, self._tick)
        self.create_timer(1.0, self.diag.publish)
        self.diag.report(OK, self.message, device=self.device.name)

    # ------------------------------------------------------------ parameters
    def _check_parameters(self, params):
        """Validate the whole request; nothing is applied here (see _apply_parameters)."""
        self._pending = {}
        for p in params:
            if p.name == "device":
                if self.state == "running":
                    return refuse(self.diag.reject("parameter device",
                                                   "cannot change the device while running"))
                try:
                    dev = load_device(p.value)
                    nearest = next((q.value for q in params if q.name == "nearest"), self.nearest)
                    loaded = (execution.CompiledStrategy(self.loaded.strategy, dev, nearest)
                              if self.loaded else None)
                except ValueError as exc:
                    return refuse(self.diag.reject(f"parameter device={p.value!r}", exc))
                self._pending["device"] = (dev, loaded)
        return accept()

    def _apply_parameters(self, params):
        for p in params:
            if p.name == "device" and "device" in self._pending:
                self.device, self.loaded = self._pending.pop("device")
                self.diag.hardware_id = self.device.name
            elif p.name == "heartbeat_hz":
                self.destroy_timer(self.timer)
                self.timer = self.create_timer(1.0 / p.value, self._tick)
            elif p.name == "nearest":
                self.nearest = bool(p.value)
            elif p.name == "frame_id":
                self.frame_id = p.value
            elif p.name == "marker_stride":
                self.marker_stride = int(p.value)
            elif p.name == "monitor.enabled":
                self.monitor_enabled = bool(p.value)
            elif p.name == "monitor.max_restarts":
                self.policy.limit = int(p.value)

    # ------------------------------------------------------------ inputs
    def _now(self):
        return self.get_clock().now().nanoseconds * 1e-9

    def _on_strategy(self, msg: String):
        try:
            strategy = Strategy.loads(msg.data)
            compiled = execution.CompiledStrategy(strategy, self.device, self.nearest)
        except (ValueError, NotRealisableError) as exc:
            self.diag.reject("strategy", exc)
            return
        if self.state == "running":
            self.diag.report(WARN, "a new strategy arrived while running; it replaces the old one "
                                   "after abort")
            self._stop("aborted", "replaced by a new strategy")
        self.loaded = compiled
        self.state = "ready"
        self.message = (f"loaded a {strategy.family} strategy: {len(strategy.steps)} steps, "
                        f"{compiled.total:.2f} s, for {self.device.name}")
        reports = compiled.analyses()
        without = [i + 1 for i, r in enumerate(reports) if not r.potential]
        lemma4 = [i + 1 for i, r in enumerate(reports) if r.lemma4]
        self.diag.report(OK if compiled.exact else WARN, self.message, steps=len(strategy.steps),
                         exact="yes" if compiled.exact else "approximated",
                         steps_without_potential=",".join(map(str, without)) or "none",
                         steps_with_lemma4_guarantee=",".join(map(str, lemma4)) or "none")
        self.get_logger().info(self.message)
        self._publish_status()

    def _on_poses(self, msg):
        self.observed = poses_from_msg(msg)

    def _on_execute(self, request, response):
        if self.loaded is None:
            response.success = False
            response.message = "no strategy loaded (publish one on 'strategy' first)"
            self.diag.report(WARN, response.message)
            return response
        self.policy.reset()
        monitor = (execution.ExecutionMonitor(self.loaded.strategy, self.policy)
                   if self.monitor_enabled else None)
        self.run = execution.StrategyRun(self.loaded, monitor)
        self.run.start(self._now())
        self.state, self.message = "running", "executing"
        self._tick()
        response.success = True
        response.message = f"executing {len(self.loaded.steps)} steps ({self.loaded.total:.2f} s)"
        return response

    def _on_abort(self, request, response):
        if self.state != "running":
            response.success, response.message = False, f"nothing to abort (state {self.state})"
            return response
        self._stop("aborted", "aborted on request")
        response.success, response.message = True, "aborted; all actuators off"
        return response

    # ------------------------------------------------------------ sequencing
    def _publish_off(self):
        shape, labels = self.device.unit_shape()
        if self.device.kind != "ideal":
            self.cmd_pub.publish(command_to_msg(np.zeros(shape), labels))

    def _cancel_boundary(self):
        if self.boundary is not None:
            self.destroy_timer(self.boundary)
            self.boundary = None

    def _on_boundary(self):
        self._cancel_boundary()
        self._tick()

    def _stop(self, state, message):
        self.state, self.message = state, message
        self.run = None
        self._cancel_boundary()
        self._publish_off()
        self._publish_status()

    def _tick(self):
        if self.state != "running":
            self._publish_off()
            self._publish_status()
            return
        tick = self.run.tick(self._now(), self.observed)
        d = tick.decision
        if d is not None and d.message:
            self.diag.report(LEVELS[d.level], d.message, restarts=self.policy.used)
        if tick.kind == "restart":
            self.message = f"restarted by the monitor ({self.policy.used})"
            self._publish_off()
            self._tick()
            return
        if tick.kind == "done":
            self._stop("done", "strategy complete; all actuators off")
            if d is None:
                self.diag.report(OK, "strategy complete")
            return
        if d is not None and d.action == "restart":
            self.message = f"restarted by the monitor ({self.policy.used})"
        shape, labels = self.device.unit_shape()
        self.cmd_pub.publish(command_to_msg(np.asarray(tick.command).reshape(shape), labels))
        if tick.new_step:
            stamp = self.get_clock().now().to_msg()
            self.marker_pub.publish(field_markers(tick.realised, self.device, self.frame_id,
                                                  self.marker_stride, stamp))
            self.get_logger().info(f"step {tick.step + 1}/{len(self.loaded.steps)}")
            # a one-shot timer at the step's end switches exactly there, whatever the heartbeat
            self._cancel_boundary()
            self.boundary = self.create_timer(max(tick.boundary_in, 1e-6), self._on_boundary)
        self._publish_status(tick.t, tick.step)

    def _publish_status(self, t=None, i=None):
        st = execution.status_record(self.state, self.message, self.device.name, self.loaded, t, i)
        self.status_pub.publish(String(data=json.dumps(st)))


def main(args=None):
    return run_node(FieldCompilerNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
