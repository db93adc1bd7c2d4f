"""The field compiler's output on ROS: ``array/command`` at every step change, heartbeat
and duty-cycle frame (all zeros when nothing runs), ``strategy/status`` at every tick and
``field/markers`` at each step change.  What to command when is decided in
:class:`pff_ros.core.run.run_control.RunControl`; this only publishes it and keeps the
step's timers."""

from __future__ import annotations

import json

import numpy as np
from std_msgs.msg import Float32MultiArray, String
from visualization_msgs.msg import MarkerArray

from ..core.run.execution import status_record
from .common import LEVELS, OK, STREAM_QOS, command_to_msg, field_markers
from .step_timers import StepTimers


class CommandStream:
    """Publishes ``node``'s run (``node.ctl``, a RunControl) for ``node.device``;
    ``tick()`` is the heartbeat, the step's end and every frame."""

    def __init__(self, node):
        self.node = node
        self.cmd_pub = node.create_publisher(Float32MultiArray, "array/command", STREAM_QOS)
        self.status_pub = node.create_publisher(String, "strategy/status", STREAM_QOS)
        self.marker_pub = node.create_publisher(MarkerArray, "field/markers", STREAM_QOS)
        self.steps = StepTimers(node, self.tick)

    def off(self):
        """All actuators off."""
        device = self.node.device
        shape, labels = device.unit_shape()
        if device.takes_commands:
            self.cmd_pub.publish(command_to_msg(np.zeros(shape), labels))

    def status(self, t=None, i=None):
        """``strategy/status`` now (``t``, ``i``: the run's time and step)."""
        c = self.node.ctl
        st = status_record(c.state, c.message, self.node.device.name, c.loaded, t, i,
                           c.checked)
        self.status_pub.publish(String(data=json.dumps(st)))

    def stop(self, state, message):
        """End the run (``done``, ``aborted``, ``failed``): actuators off, status, and the
        strategy that arrived meanwhile loaded."""
        node = self.node
        node.ctl.stop(state, message)
        self.steps.cancel()
        self.off()
        self.status()
        node.report_load(node.ctl.load_queued(node.device))

    def tick(self):
        node, ctl = self.node, self.node.ctl
        if not ctl.running:
            self.off()
            self.status()
            return
        tick = ctl.tick(node.now(), node.observed)
        d = tick.decision
        if d is not None and d.message:
            node.diag.report(LEVELS[d.level], d.message, restarts=ctl.policy.used)
        if tick.kind == "restart":
            self.off()
            self.tick()
            return
        if tick.kind == "done":
            self.stop("done", ctl.finish(d))
            if d is None:
                node.diag.report(OK, "strategy complete")
            return
        shape, labels = node.device.unit_shape()
        self.cmd_pub.publish(command_to_msg(np.asarray(tick.command).reshape(shape), labels))
        if tick.new_step:
            self._begin_step(tick)
        else:
            self.steps.ensure_boundary(tick.boundary_in)
        self.status(tick.t, tick.step)

    def _begin_step(self, tick):
        """Markers of the step's field, and its timers: a one-shot at its end switches
        exactly there, whatever the heartbeat; a duty cycle commands once per frame."""
        node = self.node
        stamp = node.get_clock().now().to_msg()
        shown = getattr(tick.realised, "average", tick.realised)  # a duty cycle's mean
        self.marker_pub.publish(field_markers(shown, node.device, node.frame_id,
                                              node.marker_stride, stamp))
        node.get_logger().info(f"step {tick.step + 1}/{len(node.ctl.loaded.steps)}")
        self.steps.start(tick.boundary_in, node.ctl.run.compiled.duty_frame_s(tick.step))
