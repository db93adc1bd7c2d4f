"""``pff_field_compiler`` (executable ``field_compiler_node``): compiles each step of the
latest strategy for its device and runs the strategy in time.

Subscribes ``strategy`` (std_msgs/String JSON, transient-local); publishes
``array/command`` (std_msgs/Float32MultiArray, the layout contract of
``msg_docs/commands.md``) at every step change and at ``heartbeat_hz`` (all actuators off
when idle), morph steps streamed as interpolated commands; ``strategy/status``
(std_msgs/String JSON) and ``field/markers`` (visualization_msgs/MarkerArray).
Services ``~/execute`` and ``~/abort`` (std_srvs/Trigger).
"""
from __future__ import annotations

import json

import numpy as np
from geometry_msgs.msg import Point, PoseArray
from rclpy.node import Node
from std_msgs.msg import ColorRGBA, Float32MultiArray, String
from std_srvs.srv import Trigger
from visualization_msgs.msg import Marker, MarkerArray

from ..core.compiler import NotRealisableError, compile_field
from ..core.devices import DEFAULT_DEVICE, device_names, load_device
from ..core.strategy import Strategy, pose_errors
from .common import (DEFAULT_FRAME, ERROR, OK, STRATEGY_QOS, STREAM_QOS, WARN, Diagnostics, accept,
                     command_to_msg, describe, poses_from_msg, refuse, run_node)


class CompiledStrategy:
    """A strategy with every step compiled for one device (morph steps compile their
    end fields and are interpolated at run time)."""

    def __init__(self, strategy: Strategy, device, nearest=False):
        self.strategy = strategy
        self.device = device
        self.steps = []
        for i, step in enumerate(strategy.steps):
            try:
                if step.field.time_varying:
                    ends = (compile_field(step.field.start, device, nearest=nearest),
                            compile_field(step.field.end, device, nearest=nearest))
                    if device.kind == "array" and device.magnitude_mode != "continuous":
                        mid = compile_field(step.field, device, s=0.5, nearest=nearest)
                        if not mid.exact and not nearest:
                            raise NotRealisableError(f"{device.name} cannot stream the morph of step {i + 1}")
                    self.steps.append(("morph", ends))
                else:
                    self.steps.append(("static", compile_field(step.field, device, nearest=nearest)))
            except NotRealisableError as exc:
                raise NotRealisableError(f"step {i + 1}: {exc}") from None
        self.starts = np.concatenate([[0.0], np.cumsum([s.duration for s in strategy.steps])])

    @property
    def total(self):
        return float(self.starts[-1])

    def step_at(self, t):
        """Index of the step running ``t`` seconds after the start (len(steps) when done)."""
        return int(np.searchsorted(self.starts, t, side="right") - 1)

    def command(self, i, t):
        """Command tensor and realised field of step ``i`` at time ``t`` into the run."""
        kind, c = self.steps[i]
        if kind == "static":
            return c.command, c.realised
        s = (t - self.starts[i]) / self.strategy.steps[i].duration
        compiled = compile_field(self.strategy.steps[i].field, self.device, s=float(np.clip(s, 0, 1)), nearest=True)
        return compiled.command, compiled.realised


class FieldCompilerNode(Node):
    def __init__(self, **kwargs):
        super().__init__("pff_field_compiler", **kwargs)
        self.declare_parameter("device", DEFAULT_DEVICE, describe(
            "device profile to compile for", constraints="one of: " + ", ".join(device_names())))
        self.declare_parameter("heartbeat_hz", 10.0, describe("command heartbeat rate, Hz", minimum=0.1,
                                                              maximum=1000.0))
        self.declare_parameter("nearest", False, describe(
            "approximate fields the device cannot realise (the error figures say how near)"))
        self.declare_parameter("frame_id", DEFAULT_FRAME, describe("frame of the field markers"))
        self.declare_parameter("marker_stride", 1, describe("draw every n-th pixel's arrow", minimum=1,
                                                            maximum=1000, integer=True))
        self.declare_parameter("monitor.enabled", False, describe(
            "watch parts/poses (a camera) at the end of the strategy; restart it when a part is outside the "
            "predicted equilibrium set"))
        self.declare_parameter("monitor.max_restarts", 3, describe("restarts before giving up", minimum=0,
                                                                   maximum=1000, integer=True))
        self.device = load_device(self.get_parameter("device").value)
        self.diag = Diagnostics(self, "pff_field_compiler", self.device.name)
        self.loaded = None
        self.analysis = []
        self.state = "idle"
        self.t0 = None
        self.current_step = None
        self.boundary = None
        self.message = "waiting for a strategy"
        self.add_on_set_parameters_callback(self._on_parameters)
        self.cmd_pub = self.create_publisher(Float32MultiArray, "array/command", STREAM_QOS)
        self.status_pub = self.create_publisher(String, "strategy/status", STREAM_QOS)
        self.marker_pub = self.create_publisher(MarkerArray, "field/markers", STREAM_QOS)
        self.create_subscription(String, "strategy", self._on_strategy, STRATEGY_QOS)
        self.observed = None
        self.restarts = 0
        self.create_subscription(PoseArray, "parts/poses", self._on_poses, STREAM_QOS)
        self.create_service(Trigger, "~/execute", self._on_execute)
        self.create_service(Trigger, "~/abort", self._on_abort)
        self.timer = self.create_timer(1.0 / self.get_parameter("heartbeat_hz").value, self._tick)
        self.create_timer(1.0, self.diag.publish)
        self.diag.report(OK, self.message, device=self.device.name)

    # ------------------------------------------------------------ parameters
    def _on_parameters(self, params):
        for p in params:
            if p.name == "device":
                try:
                    dev = load_device(p.value)
                    loaded = CompiledStrategy(self.loaded.strategy, dev, self._nearest()) if self.loaded else None
                except ValueError as exc:
                    return refuse(self.diag.reject(f"parameter device={p.value!r}", exc))
                if self.state == "running":
                    return refuse(self.diag.reject("parameter device", "cannot change the device while running"))
                self.device, self.loaded = dev, loaded
            elif p.name == "heartbeat_hz":
                self.timer.cancel()
                self.timer = self.create_timer(1.0 / p.value, self._tick)
        return accept()

    def _nearest(self):
        return bool(self.get_parameter("nearest").value)

    def _now(self):
        return self.get_clock().now().nanoseconds * 1e-9

    # ------------------------------------------------------------ inputs
    def _on_strategy(self, msg: String):
        try:
            strategy = Strategy.loads(msg.data)
            compiled = CompiledStrategy(strategy, self.device, self._nearest())
        except ValueError as exc:
            self.diag.reject("strategy", exc)
            return
        if self.state == "running":
            self.diag.report(WARN, "a new strategy arrived while running; it replaces the old one after abort")
            self._stop("aborted", "replaced by a new strategy")
        self.loaded = compiled
        self.state = "ready"
        self.message = (f"loaded a {strategy.family} strategy: {len(strategy.steps)} steps, "
                        f"{compiled.total:.2f} s, for {self.device.name}")
        exact = all(c.exact for kind, c in compiled.steps if kind == "static")
        # the field analysis of what the device realises, per step (potential, Lemma 4)
        reports = [c.analyse(strategy.part.mass.radius) for kind, c in compiled.steps if kind == "static"]
        self.analysis = [r.to_json() for r in reports]
        without = [i + 1 for i, r in enumerate(reports) if not r.potential]
        self.diag.report(OK if exact else WARN, self.message, steps=len(strategy.steps),
                         exact="yes" if exact else "approximated",
                         steps_without_potential=",".join(map(str, without)) or "none",
                         steps_with_lemma4_guarantee=",".join(str(i + 1) for i, r in enumerate(reports) if r.lemma4)
                         or "none")
        self.get_logger().info(self.message)
        self._publish_status()

    def _on_poses(self, msg):
        self.observed = poses_from_msg(msg)

    def _monitor_check(self):
        """At the end of a run: are the observed parts where the strategy predicted?
        Sensorless strategies work from any start, so a restart is always safe."""
        predicted = self.loaded.strategy.predicted
        if self.observed is None or predicted is None or not len(self.observed):
            self.diag.report(WARN, "monitor: no poses observed or no prediction; cannot check the result")
            return False
        dpos, dang = pose_errors(self.loaded.strategy.part, self.observed, predicted)
        bad = np.flatnonzero((dpos > predicted.position_tol) | (dang > predicted.angle_tol))
        if not bad.size:
            self.diag.report(OK, f"monitor: every part at the predicted pose (restarts used: {self.restarts})",
                             restarts=self.restarts)
            self.restarts = 0
            return False
        limit = int(self.get_parameter("monitor.max_restarts").value)
        if self.restarts >= limit:
            self.diag.report(ERROR, f"monitor: part(s) {bad.tolist()} outside the predicted equilibrium set after "
                                    f"{self.restarts} restarts; giving up", restarts=self.restarts)
            self.restarts = 0
            return False
        self.restarts += 1
        self.diag.report(WARN, f"monitor: part(s) {bad.tolist()} outside the predicted equilibrium set (worst "
                               f"{dpos.max() * 1e3:.3f} mm, {np.degrees(dang.max()):.2f} deg); restarting the strategy "
                               f"({self.restarts}/{limit})", restarts=self.restarts)
        return True

    def _monitor_step(self, i):
        """After step i: is every observed orientation one the plan expects after it?"""
        expected = self.loaded.strategy.metadata.get("step_orientations")
        pred = self.loaded.strategy.predicted
        if not expected or i >= len(expected) or self.observed is None or pred is None:
            return False
        period = 2.0 * np.pi / pred.symmetry_order
        bad = [j for j, th in enumerate(self.observed[:, 2])
               if min(abs(np.remainder(th - e + period / 2, period) - period / 2) for e in expected[i])
               > 2.0 * pred.angle_tol]
        if not bad:
            return False
        limit = int(self.get_parameter("monitor.max_restarts").value)
        if self.restarts >= limit:
            self.diag.report(ERROR, f"monitor: after step {i + 1} part(s) {bad} are outside the predicted equilibrium "
                                    f"set after {self.restarts} restarts; giving up")
            return False
        self.restarts += 1
        self.diag.report(WARN, f"monitor: after step {i + 1} part(s) {bad} are outside the predicted equilibrium set; "
                               f"restarting the strategy ({self.restarts}/{limit})", restarts=self.restarts)
        return True

    def _on_execute(self, request, response):
        self.restarts = 0
        if self.loaded is None:
            response.success, response.message = False, "no strategy loaded (publish one on 'strategy' first)"
            self.diag.report(WARN, response.message)
            return response
        self.t0 = self._now()
        self.current_step = None
        self.state = "running"
        self.message = "executing"
        self._tick()
        response.success, response.message = True, f"executing {len(self.loaded.steps)} steps ({self.loaded.total:.2f} s)"
        return response

    def _on_abort(self, request, response):
        if self.state != "running":
            response.success, response.message = False, f"nothing to abort (state {self.state})"
            return response
        self._stop("aborted", "aborted on request")
        response.success, response.message = True, "aborted; all actuators off"
        return response

    # ------------------------------------------------------------ sequencing
    def _off(self):
        shape, labels = self.device.unit_shape()
        return np.zeros(shape), labels

    def _cancel_boundary(self):
        if self.boundary is not None:
            self.boundary.cancel()
            self.destroy_timer(self.boundary)
            self.boundary = None

    def _on_boundary(self):
        self._cancel_boundary()
        self._tick()

    def _stop(self, state, message):
        self.state, self.message = state, message
        self.current_step = None
        self._cancel_boundary()
        values, labels = self._off()
        self.cmd_pub.publish(command_to_msg(values, labels))
        self._publish_status()

    def _tick(self):
        if self.state != "running":
            values, labels = self._off()
            if self.device.kind != "ideal":
                self.cmd_pub.publish(command_to_msg(values, labels))
            self._publish_status()
            return
        t = self._now() - self.t0
        i = self.loaded.step_at(t)
        monitoring = self.get_parameter("monitor.enabled").value
        if monitoring and self.current_step is not None and i != self.current_step and i < len(self.loaded.steps) \
                and self._monitor_step(self.current_step):
            self.t0 = self._now()
            self.current_step = None
            self.message = f"restarted by the monitor ({self.restarts})"
            i = 0
            t = 0.0
        if i >= len(self.loaded.steps):
            self._stop("done", "strategy complete; all actuators off")
            if self.get_parameter("monitor.enabled").value and self._monitor_check():
                self.t0 = self._now()
                self.current_step = None
                self.state, self.message = "running", f"restarted by the monitor ({self.restarts})"
                return
            if not self.get_parameter("monitor.enabled").value:
                self.diag.report(OK, "strategy complete")
            return
        values, realised = self.loaded.command(i, t)
        shape, labels = self.device.unit_shape()
        self.cmd_pub.publish(command_to_msg(np.asarray(values).reshape(shape), labels))
        if i != self.current_step:
            self.current_step = i
            self.marker_pub.publish(self._markers(realised))
            self.get_logger().info(f"step {i + 1}/{len(self.loaded.steps)}")
            # a one-shot timer at the step's end switches exactly there, whatever the heartbeat
            self._cancel_boundary()
            left = float(self.loaded.starts[i + 1] - t)
            self.boundary = self.create_timer(max(left, 1e-6), self._on_boundary)
        self._publish_status(t, i)

    def _publish_status(self, t=None, i=None):
        st = {"state": self.state, "step": i, "steps": len(self.loaded.steps) if self.loaded else 0,
              "step_time_left": None, "total_time_left": None, "message": self.message,
              "device": self.device.name,
              "family": self.loaded.strategy.family if self.loaded else None}
        if t is not None and i is not None:
            st["step_time_left"] = max(0.0, float(self.loaded.starts[i + 1] - t))
            st["total_time_left"] = max(0.0, float(self.loaded.total - t))
        self.status_pub.publish(String(data=json.dumps(st)))

    def _markers(self, field):
        """Arrows of the realised field (RViz), one per pixel (every ``marker_stride``-th)."""
        frame = self.get_parameter("frame_id").value
        stride = int(self.get_parameter("marker_stride").value)
        ws = self.device.workspace
        if self.device.is_array:
            from ..core.grid import GridField
            centres = GridField.cell_centres(field) if isinstance(field, GridField) else None
            centres = centres[::stride, ::stride].reshape(-1, 2)
            length = 0.4 * float(self.device.pitch.min()) * stride
        else:
            xs = np.linspace(ws.xmin, ws.xmax, 17)[:-1] + 0.5 * (ws.xmax - ws.xmin) / 16
            ys = np.linspace(ws.ymin, ws.ymax, 17)[:-1] + 0.5 * (ws.ymax - ws.ymin) / 16
            centres = np.stack(np.meshgrid(xs, ys), -1).reshape(-1, 2)
            length = 0.4 * (ws.xmax - ws.xmin) / 16
        f = field(centres)
        norm = np.hypot(f[:, 0], f[:, 1])
        peak = norm.max() if norm.max() > 0 else 1.0
        out = MarkerArray()
        clear = Marker(action=Marker.DELETEALL)
        clear.header.frame_id = frame
        out.markers.append(clear)
        stamp = self.get_clock().now().to_msg()
        for k, (c, v, n) in enumerate(zip(centres, f, norm)):
            if n <= 0:
                continue
            m = Marker(ns="pff_field", id=k, type=Marker.ARROW, action=Marker.ADD)
            m.header.frame_id, m.header.stamp = frame, stamp
            tip = c + v / peak * length
            m.points = [Point(x=float(c[0]), y=float(c[1]), z=0.0), Point(x=float(tip[0]), y=float(tip[1]), z=0.0)]
            m.scale.x, m.scale.y, m.scale.z = 0.08 * length, 0.2 * length, 0.3 * length
            m.color = ColorRGBA(r=0.1, g=0.4 + 0.6 * float(n / peak), b=0.9, a=0.9)
            m.pose.orientation.w = 1.0
            out.markers.append(m)
        return out


def main(args=None):
    return run_node(FieldCompilerNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
