"""Shared ROS 2 plumbing of the pff_ros nodes: QoS, diagnostics, message conversions,
parameter descriptors and the Jazzy ``main()`` pattern.  No science here."""

from __future__ import annotations

import functools
import inspect
import math
import os
import sys
import time
import traceback

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Point, Pose, PoseArray, Quaternion
from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)
from rclpy.clock import JumpThreshold
from rclpy.duration import Duration
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import ColorRGBA, Float32MultiArray, MultiArrayDimension
from visualization_msgs.msg import Marker, MarkerArray

from ..core.devices import load_device
from ..core.devices.compiler import command_layout, decode_command
from ..core.geometry.library import load_part, part_dirs

#: ``strategy``: reliable, transient-local, depth 1 - a late subscriber gets the latest.
STRATEGY_QOS = QoSProfile(
    depth=1,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
    history=HistoryPolicy.KEEP_LAST,
)
#: commands, poses, status, markers, diagnostics: reliable, volatile, depth 10.
STREAM_QOS = QoSProfile(
    depth=10,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
    history=HistoryPolicy.KEEP_LAST,
)

#: Each field compiler says here what became of every strategy it received (JSON with the
#: strategy's id): the planner answers ``~/plan`` once every compiler has (msg_docs/nodes.md).
ACK_TOPIC = "strategy/ack"

OK, WARN, ERROR = DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.ERROR
#: The core's level words as diagnostic levels.
LEVELS = {"ok": OK, "warn": WARN, "error": ERROR}
DEFAULT_FRAME = "pff_array"


def network_guard():
    """Keep DDS discovery on this machine unless the user chose otherwise."""
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")


# ------------------------------------------------------------------ parameters
def describe(
    description, *, minimum=None, maximum=None, integer=False, read_only=False, constraints=""
):
    """A ParameterDescriptor with an optional numeric range (enforced by rclpy)."""
    d = ParameterDescriptor(
        description=description, read_only=read_only, additional_constraints=constraints
    )
    if minimum is not None or maximum is not None:
        if integer:
            d.integer_range = [
                IntegerRange(
                    from_value=int(minimum if minimum is not None else -(2**31)),
                    to_value=int(maximum if maximum is not None else 2**31 - 1),
                    step=0,
                )
            ]
        else:
            d.floating_point_range = [
                FloatingPointRange(
                    from_value=float(minimum if minimum is not None else -1e300),
                    to_value=float(maximum if maximum is not None else 1e300),
                    step=0.0,
                )
            ]
    return d


def optional_parameter(node, name):
    """Value of a parameter declared without a default, or None while unset."""
    from rclpy.exceptions import ParameterUninitializedException

    try:
        return node.get_parameter(name).value
    except ParameterUninitializedException:
        return None


def refuse(reason):
    return SetParametersResult(successful=False, reason=reason)


def accept():
    return SetParametersResult(successful=True)


# ------------------------------------------------------------------ diagnostics
class Diagnostics:
    """Publishes one DiagnosticStatus per node on ``/diagnostics`` and keeps the last
    problem so that the periodic report repeats it until something good replaces it.

    Rejections are throttled: a burst of bad input logs one line and publishes one
    status per ``REJECTION_INTERVAL`` seconds (with the count of the others), and
    :meth:`recovered` clears the error when good input of the same kind returns."""

    REJECTION_INTERVAL = 1.0  # s (steady clock)

    def __init__(self, node, name, hardware_id):
        self.node = node
        self.name = name
        self.hardware_id = hardware_id
        self.pub = node.create_publisher(DiagnosticArray, "/diagnostics", STREAM_QOS)
        self.level = OK
        self.message = "ok"
        self.values = {}
        self.rejections = 0  # since start
        self._rejected_what = None
        self._last_shown = -math.inf
        self._unshown = 0
        self._unpublished = False

    def report(self, level, message, **values):
        if self._unpublished:  # a throttled rejection goes out before what replaces it
            self.publish()
        self.level, self.message = level, message
        self.values.update({k: str(v) for k, v in values.items()})
        self.publish()

    def publish(self):
        if not self.node.context.ok():
            return  # shutting down: nowhere to publish
        msg = DiagnosticArray()
        msg.header.stamp = self.node.get_clock().now().to_msg()
        st = DiagnosticStatus(
            level=self.level, name=self.name, message=self.message, hardware_id=self.hardware_id
        )
        st.values = [KeyValue(key=k, value=v) for k, v in sorted(self.values.items())]
        msg.status = [st]
        self.pub.publish(msg)
        self._unpublished = False

    def reject(self, what, exc):
        """Log and report a rejected input; the caller keeps its previous good state.
        Returns the reason (for a service reply or a parameter refusal), every time."""
        text = f"rejected {what}: {exc}"
        self.rejections += 1
        self._rejected_what = what
        now = time.monotonic()
        if now - self._last_shown < self.REJECTION_INTERVAL:
            self._unshown += 1  # a burst: counted, published by the next report or flush
            self.level, self.message = ERROR, text
            self.values.update(last_rejection=text, rejections=str(self.rejections))
            self._unpublished = True
            return text
        more = f" ({self._unshown} more rejections in the last second)" if self._unshown else ""
        self._last_shown, self._unshown = now, 0
        self.node.get_logger().error(text + more)
        self.report(ERROR, text, last_rejection=text, rejections=self.rejections)
        return text

    def recovered(self, what, message=None):
        """Good input of the kind last rejected: clear the error it left."""
        if self.level == ERROR and self._rejected_what == what:
            self._rejected_what = None
            self.report(OK, message or f"{what}: valid input again")  # after the last rejection

    def internal_error(self, what, exc):
        """An unexpected exception while handling ``what``: reported, never fatal."""
        return self.reject(what, f"internal error {type(exc).__name__}: {exc}")


def on_clock_jumps(node, min_forward_s, shift):
    """Call ``shift(seconds)`` whenever ``node``'s clock jumps forward by more than
    ``min_forward_s`` (time the node did not see, e.g. its executor stalled while /clock
    ran on); the handle to keep."""
    return node.get_clock().create_jump_callback(
        JumpThreshold(min_forward=Duration(seconds=min_forward_s), min_backward=None,
                      on_clock_change=False),
        post_callback=lambda jump: shift(jump.delta.nanoseconds * 1e-9))


def guarded(what):
    """Decorate a subscription or service callback (sync or async) so that no exception
    escapes it: the node reports it on ``/diagnostics`` and keeps serving.  Service
    replies get ``success = False`` and the reason."""

    def wrap(fn):
        def fail(self, exc, args):
            text = self.diag.internal_error(what, exc)
            if len(args) == 2 and hasattr(args[1], "success"):
                args[1].success, args[1].message = False, text
                return args[1]
            return None

        if inspect.iscoroutinefunction(fn):

            @functools.wraps(fn)
            async def run_async(self, *args):
                try:
                    return await fn(self, *args)
                except Exception as exc:  # noqa: BLE001 - the node must keep serving
                    return fail(self, exc, args)

            return run_async

        @functools.wraps(fn)
        def run(self, *args):
            try:
                return fn(self, *args)
            except Exception as exc:  # noqa: BLE001 - the node must keep serving
                return fail(self, exc, args)

        return run

    return wrap


def guarded_parameters(fn):
    """Decorate an on-set-parameters check: any exception refuses the set, with reason."""

    @functools.wraps(fn)
    def run(self, params):
        try:
            return fn(self, params)
        except Exception as exc:  # noqa: BLE001 - a parameter set must never kill the node
            names = ", ".join(p.name for p in params) or "?"
            return refuse(self.diag.internal_error(f"parameters {names}", exc))

    return run


def trigger(guard):
    """Wake an executor from a worker thread; a no-op once the node is destroyed."""
    try:
        guard.trigger()
    except Exception:  # noqa: BLE001 - InvalidHandle: the node went away meanwhile
        pass


def node_part(name):
    """A part for a node: a library name or a file inside the part folders
    (``config/parts``, ``$PFF_PART_DIRS``); ValueError otherwise."""
    return load_part(name, folders=part_dirs())


def node_device(name):
    """A device profile for a node, by profile name only (``config/devices``)."""
    return load_device(name, files=False)


# ------------------------------------------------------------------ conversions
def command_to_msg(values, labels):
    msg = Float32MultiArray()
    arr = np.asarray(values, dtype=np.float32)
    msg.layout.dim = [
        MultiArrayDimension(label=lab, size=size, stride=stride)
        for lab, size, stride in command_layout(arr.shape, labels)
    ]
    msg.layout.data_offset = 0
    msg.data = arr.ravel().tolist()
    return msg


def command_from_msg(msg, labels, shape):
    """Decode and check a command against the receiver's device (ValueError on mismatch)."""
    if msg.layout.data_offset != 0:
        raise ValueError(f"command layout data_offset must be 0, got {msg.layout.data_offset}")
    layout = [(d.label, d.size, d.stride) for d in msg.layout.dim]
    return decode_command(layout, np.asarray(msg.data, dtype=float), labels, shape)


def yaw_quaternion(theta):
    return Quaternion(x=0.0, y=0.0, z=math.sin(0.5 * theta), w=math.cos(0.5 * theta))


def quaternion_yaw(q):
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def poses_to_msg(poses, stamp, frame_id):
    msg = PoseArray()
    msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    msg.poses = [
        Pose(
            position=Point(x=float(p[0]), y=float(p[1]), z=0.0),
            orientation=yaw_quaternion(float(p[2])),
        )
        for p in poses
    ]
    return msg


def poses_from_msg(msg):
    return np.array(
        [[p.position.x, p.position.y, quaternion_yaw(p.orientation)] for p in msg.poses]
    )


def field_markers(field, device, frame_id, stride, stamp):
    """RViz arrows of a realised field: one per pixel (every ``stride``-th) on arrays, a
    16 x 16 sample elsewhere; a DELETEALL marker first."""
    centres, spacing = device.display_points(stride)
    length = 0.4 * spacing
    f = field(centres)
    norm = np.hypot(f[:, 0], f[:, 1])
    peak = norm.max() if norm.size and norm.max() > 0 else 1.0
    out = MarkerArray()
    clear = Marker(action=Marker.DELETEALL)
    clear.header.frame_id = frame_id
    out.markers.append(clear)
    for k, (c, v, n) in enumerate(zip(centres, f, norm)):
        if n <= 0:
            continue
        m = Marker(ns="pff_field", id=k, type=Marker.ARROW, action=Marker.ADD)
        m.header.frame_id, m.header.stamp = frame_id, stamp
        tip = c + v / peak * length
        m.points = [
            Point(x=float(c[0]), y=float(c[1]), z=0.0),
            Point(x=float(tip[0]), y=float(tip[1]), z=0.0),
        ]
        m.scale.x, m.scale.y, m.scale.z = 0.08 * length, 0.2 * length, 0.3 * length
        m.color = ColorRGBA(r=0.1, g=0.4 + 0.6 * float(n / peak), b=0.9, a=0.9)
        m.pose.orientation.w = 1.0
        out.markers.append(m)
    return out


# ------------------------------------------------------------------ main()
def run_node(node_class, args=None):
    """The Jazzy pattern: init, spin, shut down cleanly on Ctrl-C or external shutdown.

    A SingleThreadedExecutor: rclpy 7.1's MultiThreadedExecutor busy-spins under /clock
    traffic (ros2/rclpy#1452) and starved the simulated array to a tenth of its rate;
    long work (planning) runs in a worker process and is awaited, not blocked on."""
    network_guard()
    rclpy.init(args=args)
    node = None
    try:
        # the executor first: a Ctrl-C right after the node announces itself must not
        # land inside the executor's constructor (a half-built executor warns at exit)
        executor = SingleThreadedExecutor()
        try:
            node = node_class()
        except (ValueError, ParameterException) as exc:
            # a start-up parameter the node refuses: the reason in one line, exit 2
            # the executable's name (installed script, or the module under python -m)
            print(f"{os.path.splitext(os.path.basename(sys.argv[0]))[0]}: error: {exc}",
                  file=sys.stderr)
            return 2
        executor.add_node(node)
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception:  # noqa: BLE001 - a start-up error: say it once, exit non-zero
        if node is not None and not rclpy.ok():
            return 0  # a callback raced the Ctrl-C shutdown (publishing on a closed context)
        traceback.print_exc()
        return 1
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0
