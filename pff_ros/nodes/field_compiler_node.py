"""``pff_field_compiler`` (executable ``field_compiler_node``): compiles the latest
``strategy`` for its device and streams it as ``array/command`` at every step change and
at ``heartbeat_hz``; ``strategy/status``, ``field/markers``, ``~/execute``, ``~/abort``
(msg_docs/nodes.md).  Compiling, timing and the monitor's decisions live in
:mod:`pff_ros.core.run.execution`, which strategy is loaded, queued or refused and the run's
state in :mod:`pff_ros.core.run.run_control`; this node only moves messages and timers."""
from __future__ import annotations

import json
import time

import numpy as np
from geometry_msgs.msg import PoseArray
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.clock import Clock, ClockType, JumpThreshold
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.task import Future
from std_msgs.msg import Float32MultiArray, String
from std_srvs.srv import Trigger
from visualization_msgs.msg import MarkerArray

from ..core.devices import DEFAULT_DEVICE, device_names
from ..core.devices.compiler import NotRealisableError
from ..core.run import execution
from ..core.run.run_control import Intake, RunControl, execute_refusal
from ..core.run.strategy import Strategy, strategy_id
from .common import (
    ACK_TOPIC,
    DEFAULT_FRAME,
    ERROR,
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
    guarded,
    guarded_parameters,
    node_device,
    poses_from_msg,
    refuse,
    run_node,
    trigger,
)
from .latest import SUPERSEDED, LatestOnly

#: Longest an ``~/execute`` request waits for the newest strategy to compile (s, steady).
COMPILE_WAIT = 30.0
#: A forward jump of the node's clock (s) longer than this is time the node did not see:
#: the simulated array's /clock advances at most 0.25 s per tick.
CLOCK_JUMP_S = 0.5


def parameters():
    """The node's parameters, in the order it declares them: ``(name, default value or
    type, descriptor)`` (msg_docs/nodes.md documents each)."""
    return [
        ("device", DEFAULT_DEVICE, describe("device profile to compile for",
                                            constraints="one of: " + ", ".join(device_names()))),
        ("heartbeat_hz", 10.0, describe("command heartbeat rate, Hz", minimum=0.1, maximum=1e3)),
        ("nearest", False, describe(
            "approximate fields the device cannot realise (the error figures say how near)")),
        ("frame_id", DEFAULT_FRAME, describe("frame of the field markers")),
        ("marker_stride", 1, describe("draw every n-th pixel's arrow", minimum=1, maximum=1000,
                                      integer=True)),
        ("monitor.enabled", False, describe(
            "watch parts/poses (a camera) after each step and at the end of the strategy; "
            "restart it when a part is outside the predicted equilibrium set")),
        ("monitor.max_restarts", 3, describe("restarts before giving up", minimum=0,
                                             maximum=1000, integer=True)),
        ("array_timeout", 3.0, describe(
            "a run fails when no parts/poses arrive for this long, s of steady wall time "
            "(the array is gone); 0: do not watch (a driver without pose feedback)",
            minimum=0.0, maximum=3600.0)),
    ]


#: Parameters applied as they are set: ``name -> (attribute, type)``.
SIMPLE = {"array_timeout": ("array_timeout", float), "nearest": ("nearest", bool),
          "frame_id": ("frame_id", str), "marker_stride": ("marker_stride", int),
          "monitor.enabled": ("monitor_enabled", bool)}


class FieldCompilerNode(Node):
    def __init__(self, **kwargs):
        super().__init__("pff_field_compiler", **kwargs)
        for name, value, descriptor in parameters():
            self.declare_parameter(name, value, descriptor)
        g = self.get_parameter
        self.device = node_device(g("device").value)
        for name, (attr, kind) in SIMPLE.items():
            setattr(self, attr, kind(g(name).value))
        self.ctl = RunControl(int(g("monitor.max_restarts").value))
        self.diag = Diagnostics(self, "pff_field_compiler", self.device.name)
        self.intake = Intake()   # which strategy arrived last, and what became of each
        self.observed = None     # the last parts/poses
        self._last_poses = None  # steady time of the last parts/poses
        self._run_started = 0.0
        self._compiled = {}      # (arrival, id) -> CompiledStrategy, the refusal, SUPERSEDED
        self._waiters = []       # (arrival, Future) of ~/execute requests waiting on it
        self._pending = {}
        self.add_on_set_parameters_callback(self._check_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)
        self.cmd_pub = self.create_publisher(Float32MultiArray, "array/command", STREAM_QOS)
        self.status_pub = self.create_publisher(String, "strategy/status", STREAM_QOS)
        self.ack_pub = self.create_publisher(String, ACK_TOPIC, STREAM_QOS)
        self.marker_pub = self.create_publisher(MarkerArray, "field/markers", STREAM_QOS)
        self.create_subscription(String, "strategy", self._on_strategy, STRATEGY_QOS)
        self.create_subscription(PoseArray, "parts/poses", self._on_poses, STREAM_QOS)
        # reentrant: the request awaits a compile whose hand-over runs in the default group
        self.create_service(Trigger, "~/execute", self._on_execute,
                            callback_group=ReentrantCallbackGroup())
        self.create_service(Trigger, "~/abort", self._on_abort)
        self.boundary = self.frames = None
        self.timer = self.create_timer(1.0 / g("heartbeat_hz").value, self._tick)
        self.create_timer(1.0, self.diag.publish)
        self._compile_done = self.create_guard_condition(self._on_compiled)
        self.compiles = LatestOnly(self._compile, self._handed_over, "pff_compile")
        # the array is watched on the steady clock: with sim time, a dead array also stops
        # /clock, and sim-time timers would never fire again
        self.create_timer(0.25, self._watch_array,
                          clock=Clock(clock_type=ClockType.STEADY_TIME))
        # time this node did not see (its executor stalled while /clock ran on) counts as
        # the running step's: the step that began on the stale reading keeps its length
        self._jumps = self.get_clock().create_jump_callback(
            JumpThreshold(min_forward=Duration(seconds=CLOCK_JUMP_S), min_backward=None,
                          on_clock_change=False),
            post_callback=self._on_clock_jump)
        self.diag.report(OK, self.ctl.message, device=self.device.name)

    # ------------------------------------------------------------ parameters
    @guarded_parameters
    def _check_parameters(self, params):
        """Validate the whole request; nothing is applied here (see _apply_parameters)."""
        self._pending = {}
        for p in (p for p in params if p.name == "device"):
            if self.ctl.running:
                return refuse(self.diag.reject("parameter device",
                                               "cannot change the device while running"))
            try:
                dev = node_device(p.value)
                nearest = next((q.value for q in params if q.name == "nearest"), self.nearest)
                old = self.ctl.loaded
                loaded = (execution.CompiledStrategy(old.strategy, dev, nearest, old.strategy_id)
                          if old else None)
            except ValueError as exc:
                return refuse(self.diag.reject(f"parameter device={p.value!r}", exc))
            self._pending["device"] = (dev, loaded)
        return accept()

    def _apply_parameters(self, params):
        for p in params:
            if p.name == "device" and "device" in self._pending:
                self.device, self.ctl.loaded = self._pending.pop("device")
                self.diag.hardware_id = self.device.name
            elif p.name == "heartbeat_hz":
                self.timer.timer_period_ns = int(1e9 / p.value)  # the same timer, re-timed
                self.timer.reset()
            elif p.name == "monitor.max_restarts":
                self.ctl.policy.limit = int(p.value)
            elif p.name in SIMPLE:
                attr, kind = SIMPLE[p.name]
                setattr(self, attr, kind(p.value))

    # ------------------------------------------------------------ inputs
    def _now(self):
        return self.get_clock().now().nanoseconds * 1e-9

    @guarded("strategy")
    def _on_strategy(self, msg: String):
        """Parse and compile off the executor thread (a large strategy takes a while and
        abort must stay responsive), one at a time: the newest arrival wins."""
        key = (self.intake.arrive(), strategy_id(msg.data))
        self.compiles.submit(key, key[1], msg.data, self.device, self.nearest)

    @staticmethod
    def _compile(sid, text, device, nearest):
        try:
            return execution.CompiledStrategy(Strategy.loads(text), device, nearest, sid)
        except (ValueError, NotRealisableError) as exc:
            return exc
        except Exception as exc:  # noqa: BLE001 - reported, never fatal
            return RuntimeError(f"internal error {type(exc).__name__}: {exc}")

    def _handed_over(self, key, result):  # the compile thread
        self._compiled[key] = result
        trigger(self._compile_done)

    def _on_compiled(self):
        for key in sorted(self._compiled):
            arrival, sid = key
            result = self._compiled.pop(key)
            outcome = self.intake.decide(arrival, result, self.device, self.ctl.running,
                                         superseded=result is SUPERSEDED)
            if outcome[0] == "refused":
                self.diag.reject("strategy", result)
            elif outcome[0] == "queued":
                self.ctl.queued = result
                self.diag.report(WARN, "a new strategy arrived while running; it is loaded "
                                       "when this run ends (call ~/execute or ~/abort to "
                                       "switch now)")
            elif outcome[0] == "loaded":
                self._load(result)
                outcome = ("loaded", self.ctl.message)
            self.intake.record(arrival, outcome)
            self.ack_pub.publish(String(data=json.dumps(
                {"node": self.get_fully_qualified_name(), "strategy_id": sid,
                 "result": outcome[0], "message": outcome[1]})))
        for target, fut in list(self._waiters):
            if target <= self.intake.settled and not fut.done():
                fut.set_result(None)

    async def _settle(self, arrival, timeout):
        """Wait (at most ``timeout`` s of steady time) until strategy ``arrival`` is
        compiled or refused; its outcome, or None when it is still compiling."""
        if 0 < arrival and self.intake.outcome(arrival) is None and timeout > 0:
            fut = Future(executor=self.executor)
            entry = (arrival, fut)
            self._waiters.append(entry)
            timer = self.create_timer(timeout, lambda: fut.done() or fut.set_result(None),
                                      clock=Clock(clock_type=ClockType.STEADY_TIME))
            try:
                await fut
            finally:
                self.destroy_timer(timer)
                self._waiters.remove(entry)
        return self.intake.outcome(arrival)

    def _load(self, compiled):
        self._report_load(self.ctl.load(compiled, self.device.name))

    def _report_load(self, report):
        if report is None:
            return
        self.diag.report(OK if report.exact else WARN, report.message, **report.values)
        self.get_logger().info(report.message)
        self._publish_status()

    def _watch_array(self):
        if not self.ctl.running or self.array_timeout <= 0:
            return
        quiet = time.monotonic() - max(self._last_poses or 0.0, self._run_started)
        if quiet > self.array_timeout:
            text = (f"run failed: the array is gone (no parts/poses for {quiet:.1f} s, "
                    f"array_timeout {self.array_timeout:g} s)")
            self._stop("failed", text)
            self.diag.report(ERROR, text)
            self.get_logger().error(text)

    @guarded("parts/poses")
    def _on_poses(self, msg):
        self._last_poses = time.monotonic()
        self.observed = poses_from_msg(msg)

    @guarded("execute request")
    async def _on_execute(self, request, response):
        """Run the newest strategy received: one still compiling is waited for; one queued
        behind a run replaces that run; one refused fails the request with the reason (the
        previous good strategy stays loaded but never runs in its place)."""
        deadline = time.monotonic() + COMPILE_WAIT
        newest = self.intake.arrivals
        outcome = await self._settle(newest, COMPILE_WAIT)
        while outcome is not None and self.intake.arrivals > newest:  # a newer one came
            newest = self.intake.arrivals
            outcome = await self._settle(newest, deadline - time.monotonic())
        refusal = execute_refusal(outcome, COMPILE_WAIT, self.ctl.loaded is not None,
                                  self.ctl.queued is not None)
        if refusal:
            response.success, response.message = False, refusal
            self.diag.report(WARN, refusal)
            return response
        self._start_run()
        response.success = True
        response.message = (f"executing {len(self.ctl.loaded.steps)} steps "
                            f"({self.ctl.loaded.total:.2f} s simulated)")
        return response

    def _start_run(self):
        if self.ctl.queued is not None:
            self._cancel_boundary()
        self._run_started = time.monotonic()
        self._report_load(self.ctl.start(self._now(), self.monitor_enabled, self.device.name))
        self._tick()

    @guarded("abort request")
    def _on_abort(self, request, response):
        if not self.ctl.running:
            response.success = False
            response.message = f"nothing to abort (state {self.ctl.state})"
            return response
        self._stop("aborted", "aborted on request")
        response.success, response.message = True, "aborted; all actuators off"
        return response

    # ------------------------------------------------------------ sequencing
    def _publish_off(self):
        shape, labels = self.device.unit_shape()
        if self.device.takes_commands:
            self.cmd_pub.publish(command_to_msg(np.zeros(shape), labels))

    def _cancel_boundary(self):
        """Drop the timers of the running step: its end, and its frames."""
        for timer in (self.boundary, self.frames):
            if timer is not None:
                self.destroy_timer(timer)
        self.boundary = self.frames = None

    def _on_boundary(self):
        self._cancel_boundary()
        self._tick()

    def _on_clock_jump(self, jump):
        if self.ctl.run is not None:
            self.ctl.run.shift(jump.delta.nanoseconds * 1e-9)

    def _stop(self, state, message):
        self.ctl.stop(state, message)
        self._cancel_boundary()
        self._publish_off()
        self._publish_status()
        self._report_load(self.ctl.load_queued(self.device))  # one that came meanwhile

    def _tick(self):
        if not self.ctl.running:
            self._publish_off()
            self._publish_status()
            return
        tick = self.ctl.run.tick(self._now(), self.observed)
        d = tick.decision
        if d is not None and d.message:
            self.diag.report(LEVELS[d.level], d.message, restarts=self.ctl.policy.used)
        if tick.kind == "restart":
            self.ctl.message = f"restarted by the monitor ({self.ctl.policy.used})"
            self._publish_off()
            self._tick()
            return
        if tick.kind == "done":
            self._stop("done", self.ctl.finish(d))
            if d is None:
                self.diag.report(OK, "strategy complete")
            return
        if d is not None and d.action == "restart":
            self.ctl.message = f"restarted by the monitor ({self.ctl.policy.used})"
        shape, labels = self.device.unit_shape()
        self.cmd_pub.publish(command_to_msg(np.asarray(tick.command).reshape(shape), labels))
        if not tick.new_step and self.boundary is None:  # a boundary that fired early
            self.boundary = self.create_timer(max(tick.boundary_in, 1e-6), self._on_boundary)
        if tick.new_step:
            self._begin_step(tick)
        self._publish_status(tick.t, tick.step)

    def _begin_step(self, tick):
        """Markers of the step's field, and its timers: a one-shot at its end switches
        exactly there, whatever the heartbeat; a duty cycle commands once per frame."""
        stamp = self.get_clock().now().to_msg()
        shown = getattr(tick.realised, "average", tick.realised)  # a duty cycle's mean
        self.marker_pub.publish(field_markers(shown, self.device, self.frame_id,
                                              self.marker_stride, stamp))
        self.get_logger().info(f"step {tick.step + 1}/{len(self.ctl.loaded.steps)}")
        self._cancel_boundary()
        self.boundary = self.create_timer(max(tick.boundary_in, 1e-6), self._on_boundary)
        frame_s = self.ctl.run.compiled.duty_frame_s(tick.step)
        if frame_s:
            self.frames = self.create_timer(frame_s, self._tick)

    def _publish_status(self, t=None, i=None):
        c = self.ctl
        st = execution.status_record(c.state, c.message, self.device.name, c.loaded, t, i,
                                     c.checked)
        self.status_pub.publish(String(data=json.dumps(st)))

    def destroy_node(self):
        self.compiles.close()
        return super().destroy_node()


def main(args=None):
    return run_node(FieldCompilerNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
