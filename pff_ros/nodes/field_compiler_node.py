"""``pff_field_compiler`` (executable ``field_compiler_node``): compiles the latest
``strategy`` for its device and streams it as ``array/command`` at every step change and
at ``heartbeat_hz``; ``strategy/status``, ``field/markers``, ``~/execute``, ``~/abort``
(msg_docs/nodes.md).  Compiling, timing and the monitor's decisions live in
:mod:`pff_ros.core.run.execution`, which strategy is loaded, queued or refused and the run's
state in :mod:`pff_ros.core.run.run_control`.  Strategies come in through
:class:`~pff_ros.nodes.strategy_intake.StrategyIntake` and commands go out through
:class:`~pff_ros.nodes.command_stream.CommandStream`; this node holds its parameters and
services and wires them together."""
from __future__ import annotations

import time

from geometry_msgs.msg import PoseArray
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from std_srvs.srv import Trigger

from ..core.devices.compiler import load_kernels
from ..core.run.run_control import RunControl, execute_refusal
from .command_stream import CommandStream
from .common import (
    ERROR,
    OK,
    STREAM_QOS,
    WARN,
    Diagnostics,
    accept,
    guarded,
    guarded_parameters,
    node_device,
    on_clock_jumps,
    poses_from_msg,
    refuse,
    run_node,
)
from .parameters import COMPILER_SIMPLE, field_compiler_parameters
from .strategy_intake import StrategyIntake

#: Longest an ``~/execute`` request waits for the newest strategy to compile (s, steady).
COMPILE_WAIT = 30.0
#: With no strategy received yet, how long ``~/execute`` waits for a first one (s, steady)
#: before it answers "no strategy loaded".
FIRST_STRATEGY_WAIT = 2.0
#: A forward jump of the node's clock (s) longer than this is time the node did not see:
#: the simulated array's /clock advances at most 0.25 s per tick.
CLOCK_JUMP_S = 0.5


class FieldCompilerNode(Node):
    """The field compiler: strategies in, actuator commands out, one run at a time."""

    def __init__(self, **kwargs):
        super().__init__("pff_field_compiler", **kwargs)
        for name, value, descriptor in field_compiler_parameters():
            self.declare_parameter(name, value, descriptor)
        g = self.get_parameter
        self.device = node_device(g("device").value)
        load_kernels()  # now, not in the first compile (numba's load or compile)
        for name, (attr, kind) in COMPILER_SIMPLE.items():
            setattr(self, attr, kind(g(name).value))
        self.ctl = RunControl(int(g("monitor.max_restarts").value))
        self.diag = Diagnostics(self, "pff_field_compiler", self.device.name)
        self.observed = None     # the last parts/poses
        self._pending = {}
        self.add_on_set_parameters_callback(self._check_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)
        self.stream = CommandStream(self)  # array/command, strategy/status, field/markers
        self.create_subscription(PoseArray, "parts/poses", self._on_poses, STREAM_QOS)
        # reentrant: the request awaits a compile whose hand-over runs in the default group
        self.create_service(Trigger, "~/execute", self._on_execute,
                            callback_group=ReentrantCallbackGroup())
        self.create_service(Trigger, "~/abort", self._on_abort)
        self.timer = self.create_timer(1.0 / g("heartbeat_hz").value, self.stream.tick)
        self.create_timer(1.0, self.diag.publish)
        self.intake = StrategyIntake(self, lambda: (self.device, self.nearest), self._on_outcome)
        # the array is watched on the steady clock: with sim time, a dead array also stops
        # /clock, and sim-time timers would never fire again
        self.create_timer(0.25, self._watch_array,
                          clock=Clock(clock_type=ClockType.STEADY_TIME))
        # time this node did not see (its executor stalled while /clock ran on) counts as
        # the running step's: the step that began on the stale reading keeps its length
        self._jumps = on_clock_jumps(self, CLOCK_JUMP_S, self.ctl.shift)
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
                loaded = self.ctl.recompiled(dev, nearest)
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
            elif p.name in COMPILER_SIMPLE:
                attr, kind = COMPILER_SIMPLE[p.name]
                setattr(self, attr, kind(p.value))

    # ------------------------------------------------------------ inputs
    def now(self):
        """The node's clock (s; sim time with ``use_sim_time``)."""
        return self.get_clock().now().nanoseconds * 1e-9

    def _on_outcome(self, arrival, result, superseded):
        """What becomes of a compiled (or refused) arrival: ``(outcome, message)``."""
        outcome, report = self.ctl.receive(
            self.intake.log.decide(arrival, result, self.device, self.ctl.running,
                                   superseded=superseded), result, self.device.name)
        if outcome[0] == "refused":
            self.diag.reject("strategy", result)
        elif outcome[0] == "queued":
            self.diag.report(WARN, "a new strategy arrived while running; it is loaded when "
                                   "this run ends (call ~/execute or ~/abort to switch now)")
        self.report_load(report)
        return outcome

    def report_load(self, report):
        """Say what a load did (a LoadReport, or None: nothing loaded)."""
        if report is None:
            return
        self.diag.report(OK if report.exact else WARN, report.message, **report.values)
        self.get_logger().info(report.message)
        self.stream.status()

    def _watch_array(self):
        text = self.ctl.array_gone(time.monotonic(), self.array_timeout)
        if text:
            self.stream.stop("failed", text)
            self.diag.report(ERROR, text)
            self.get_logger().error(text)

    @guarded("parts/poses")
    def _on_poses(self, msg):
        self.ctl.heard_from_array(time.monotonic())
        self.observed = poses_from_msg(msg)

    @guarded("execute request")
    async def _on_execute(self, request, response):
        """Run the newest strategy received: one still compiling is waited for; one queued
        behind a run replaces that run; one refused fails the request with the reason (the
        previous good strategy stays loaded but never runs in its place)."""
        outcome = await self.intake.newest_outcome(COMPILE_WAIT, time.monotonic,
                                                   FIRST_STRATEGY_WAIT)
        refusal = execute_refusal(outcome, COMPILE_WAIT, self.ctl.loaded is not None,
                                  self.ctl.queued is not None)
        if refusal:
            response.success, response.message = False, refusal
            self.diag.report(WARN, refusal)
            return response
        if self.ctl.queued is not None:
            self.stream.steps.cancel()
        self.report_load(self.ctl.start(self.now(), self.monitor_enabled, self.device.name,
                                         steady_now=time.monotonic()))
        self.stream.tick()
        response.success = True
        response.message = (f"executing {len(self.ctl.loaded.steps)} steps "
                            f"({self.ctl.loaded.total:.2f} s simulated)")
        return response

    @guarded("abort request")
    def _on_abort(self, request, response):
        if not self.ctl.running:
            response.success = False
            response.message = f"nothing to abort (state {self.ctl.state})"
            return response
        self.stream.stop("aborted", "aborted on request")
        response.success, response.message = True, "aborted; all actuators off"
        return response

    def destroy_node(self):
        self.intake.close()
        return super().destroy_node()


def main(args=None):
    return run_node(FieldCompilerNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
