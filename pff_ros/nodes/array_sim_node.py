"""``pff_array`` (executable ``array_sim_node``): a simulated actuator array, the
stand-in for the M-CHIP or microcilia driver.

Subscribes ``array/command`` and checks it against its own device profile; simulates up
to 200 parts (one type, or a mixed batch from ``part.names``) with the core first-order
dynamics on the realised grid field, with contacts between parts and against the rim
(:mod:`pff_ros.core.physics.contact`), at ``rate_hz``; publishes ``parts/poses``
(geometry_msgs/PoseArray), ``part/pose`` (PoseStamped, the first part) and
``/diagnostics`` (contacts, jams, lost parts).  Services ``~/reset`` (std_srvs/Trigger)
and ``~/set_enabled`` (std_srvs/SetBool).  With ``publish_clock`` it publishes ``/clock``
and runs ``time_scale`` times faster than real time (other nodes: ``use_sim_time``).
"""

from __future__ import annotations

import threading
import time

import numpy as np
from geometry_msgs.msg import PoseArray, PoseStamped
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.time import Time
from rosgraph_msgs.msg import Clock as ClockMsg
from std_msgs.msg import Float32MultiArray
from std_srvs.srv import SetBool, Trigger

from ..argtypes import MAX_PARTS
from ..core.devices.compiler import load_kernels, realised_from_command
from ..core.physics.contact import ContactWorld, jams, max_overlap_fraction, random_drop
from ..core.run.engine import advance_world
from .common import (
    ERROR,
    OK,
    STREAM_QOS,
    WARN,
    Diagnostics,
    accept,
    command_from_msg,
    guarded,
    guarded_parameters,
    node_device,
    node_part,
    optional_parameter,
    poses_to_msg,
    refuse,
    run_node,
)
from .parameters import MAX_TICK_SIM_S, array_parameters

IDEAL_REFUSAL = (
    "pff_array simulates an actuator array or a plate; the 'ideal' profile has no actuators"
)


def tick_refusal(publish_clock, time_scale, rate_hz):
    """Why a clock setting cannot simulate right (None when it can)."""
    if publish_clock and time_scale / rate_hz > MAX_TICK_SIM_S + 1e-12:
        return (
            f"time_scale {time_scale:g} at rate_hz {rate_hz:g} advances {time_scale / rate_hz:g}"
            f" s of simulated time per tick, more than {MAX_TICK_SIM_S:g} s: set rate_hz to at "
            f"least {time_scale / MAX_TICK_SIM_S:g}"
        )
    return None


def start_poses_from(values):
    """``(P, 3)`` start poses from a flat ``[x0, y0, theta0, ...]`` list (ValueError)."""
    arr = np.asarray(values, dtype=float)
    if arr.size == 0 or arr.size % 3 or not np.all(np.isfinite(arr)):
        raise ValueError("start_poses needs finite triples [x, y, theta, ...]")
    if arr.size // 3 > MAX_PARTS:
        raise ValueError(f"start_poses: at most {MAX_PARTS} parts, got {arr.size // 3}")
    return arr.reshape(-1, 3)


class ArraySimNode(Node):
    def __init__(self, **kwargs):
        super().__init__("pff_array", **kwargs)
        for name, value, descriptor in array_parameters():
            self.declare_parameter(name, value, descriptor)
        self.lock = threading.Lock()
        self._read_parameters()
        reason = tick_refusal(self.publish_clock, self.time_scale, self.rate_hz)
        if reason:
            raise ValueError(reason)
        self.device = node_device(self.get_parameter("device").value)
        if not self.device.takes_commands:
            raise ValueError(IDEAL_REFUSAL)
        self.types = self._part_list(
            self.get_parameter("part.name").value,
            optional_parameter(self, "part.names"),
            int(self.get_parameter("parts").value),
        )
        self.diag = Diagnostics(self, "pff_array", self.device.name)
        self.rng = np.random.default_rng(int(self.get_parameter("seed").value))
        self.fault_rng = np.random.default_rng(int(self.get_parameter("seed").value) + 1)
        self.enabled = True
        self.field = None
        self.command = None
        self.sim_time = 0.0
        self.last_command = None
        self.watchdog_tripped = False
        self.rejected = 0
        self.world = self._world(self._place(self.types))
        load_kernels()  # now, not in the first tick of a run (numba's load or compile)
        self._previous, self._previous_time = self.world.poses, 0.0
        self._pending = {}
        self.add_on_set_parameters_callback(self._check_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)
        self.pose_pub = self.create_publisher(PoseArray, "parts/poses", STREAM_QOS)
        self.first_pub = self.create_publisher(PoseStamped, "part/pose", STREAM_QOS)
        self.clock_pub = self.create_publisher(ClockMsg, "/clock", STREAM_QOS)
        self.create_subscription(Float32MultiArray, "array/command", self._on_command, STREAM_QOS)
        self.create_service(Trigger, "~/reset", self._on_reset)
        self.create_service(SetBool, "~/set_enabled", self._on_set_enabled)
        self.wall = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(1.0, self._report, clock=self.wall)
        # the simulation runs in a driver loop of its own on the steady clock: a tick that
        # runs late (a busy executor, the 1 Hz report) is caught up, not lost
        self._stop = threading.Event()
        self._loop_thread = threading.Thread(target=self._loop, name="pff_array_loop", daemon=True)
        self._loop_thread.start()
        names = sorted({p.name for p in self.types})
        self.diag.report(
            OK,
            f"{len(self.types)} x {', '.join(names)} on {self.device.name}",
            parts=len(self.types),
        )

    # ------------------------------------------------------------ helpers
    @staticmethod
    def _part_list(name, names, n):
        """One Part per simulated part (shared objects for one type)."""
        if names:
            if len(names) > MAX_PARTS:
                raise ValueError(f"part.names: at most {MAX_PARTS} parts, got {len(names)}")
            cache = {}
            return [cache.setdefault(nm, node_part(nm)) for nm in names]
        return [node_part(name)] * int(n)

    def _world(self, poses, types=None, device=None):
        dev = device or self.device
        return ContactWorld(types or self.types, poses, dev.workspace, dev.boundary, dev.dynamics,
                            fences=dev.fences)

    def _place(self, types):
        poses = optional_parameter(self, "start_poses")
        if poses:
            arr = start_poses_from(poses)
            if len(arr) != len(types):
                raise ValueError(f"start_poses holds {len(arr)} poses for {len(types)} parts")
            return arr
        return random_drop(types, self.device.workspace, self.rng)

    def _stamp(self):
        if self.publish_clock:
            return Time(nanoseconds=int(self.sim_time * 1e9)).to_msg()
        return self.get_clock().now().to_msg()

    def _faulty(self, command):
        cmd = np.array(command, dtype=float)
        rows_first = self.device.unit_shape()[1][0] == "row"  # pixel or row control
        if self.dead_rows and cmd.ndim >= 2 and rows_first:
            cmd[[r for r in self.dead_rows if 0 <= r < cmd.shape[0]]] = 0.0
        if self.dead_actuators:
            flat = cmd.reshape(-1)
            flat[[i for i in self.dead_actuators if 0 <= i < flat.size]] = 0.0
        return cmd

    # ------------------------------------------------------------ parameters
    def _read_parameters(self):
        """Applied values live in attributes: the 100 Hz tick reads no parameter."""
        g = self.get_parameter
        self.rate_hz = float(g("rate_hz").value)
        self.watchdog_timeout = float(g("watchdog_timeout").value)
        self.drop_probability = float(g("drop_probability").value)
        self.pose_noise = float(g("pose_noise").value)
        self.publish_clock = bool(g("publish_clock").value)
        self.time_scale = float(g("time_scale").value)
        self.frame_id = g("frame_id").value
        self.dead_rows = list(optional_parameter(self, "dead_rows") or [])
        self.dead_actuators = list(optional_parameter(self, "dead_actuators") or [])

    @guarded_parameters
    def _check_parameters(self, params):
        """Validate the whole request; nothing is applied here (see _apply_parameters)."""
        self._pending = {}
        by_name = {p.name: p for p in params}
        try:
            value = {k: by_name[k].value if k in by_name else getattr(self, k)
                     for k in ("publish_clock", "time_scale", "rate_hz")}
            reason = tick_refusal(**value)
            if reason:
                raise ValueError(reason)
            if "device" in by_name:
                dev = node_device(by_name["device"].value)
                if not dev.takes_commands:
                    raise ValueError(IDEAL_REFUSAL)
                self._pending["device"] = dev
            if {"part.name", "part.names", "parts"} & set(by_name):
                self._pending["types"] = self._new_types(by_name)
            types = self._pending.get("types", self.types)
            dev = self._pending.get("device", self.device)
            if len(types) != len(self.types):
                # placed here, so that parts that do not fit refuse the set (node alive)
                self._pending["poses"] = random_drop(types, dev.workspace, self.rng)
            if "start_poses" in by_name and by_name["start_poses"].type_ != Parameter.Type.NOT_SET:
                arr = start_poses_from(by_name["start_poses"].value)
                types = self._pending.get("types", self.types)
                if len(arr) == len(types):
                    frac, pair = max_overlap_fraction(types, arr)
                    if frac > 0.01:
                        raise ValueError(
                            f"start poses overlap: parts {pair[0]} and {pair[1]} share "
                            f"{100 * frac:.1f} % of the smaller one's area; place them apart"
                        )
        except ValueError as exc:
            self._pending = {}
            name = next(iter(by_name), "?")
            return refuse(self.diag.reject(f"parameter {name}", exc))
        return accept()

    def _new_types(self, by_name):
        """The parts a set of part.name, part.names and parts asks for (ValueError)."""
        def value(name):
            if name in by_name:
                p = by_name[name]
                return None if p.type_ == Parameter.Type.NOT_SET else p.value
            return optional_parameter(self, name)

        names = value("part.names")
        if names and "parts" in by_name:
            raise ValueError("parts: the count is that of part.names while part.names is set "
                             "(unset part.names to drop parts of one type)")
        return self._part_list(value("part.name"), names, int(value("parts")))

    def _apply_parameters(self, params):
        names = {p.name for p in params}
        with self.lock:
            dev = self._pending.get("device", self.device)
            types = self._pending.get("types", self.types)
            if "device" in self._pending:
                self.field, self.command = None, None
                self.diag.hardware_id = dev.name
            if self._pending:
                poses = self._pending.get("poses", self.world.poses)
                self.device, self.types = dev, types
                self.world = self._world(poses)
            self._pending = {}
            old_rate = self.rate_hz
            self._read_parameters()
            if names & {"dead_rows", "dead_actuators"}:
                self.command = None  # the next command is realised with the new faults
        if "rate_hz" in names and self.rate_hz != old_rate:
            self.get_logger().info(f"simulation rate {self.rate_hz:g} Hz")

    # ------------------------------------------------------------ inputs
    @guarded("array/command")
    def _on_command(self, msg):
        if self.fault_rng.random() < self.drop_probability:
            return  # injected fault: the command is lost
        shape, labels = self.device.unit_shape()
        try:
            cmd = command_from_msg(msg, labels, shape)
        except ValueError as exc:
            self.rejected += 1
            self.diag.reject("array/command", exc)
            return
        with self.lock:
            if self.command is None or self.field is None or not np.array_equal(cmd, self.command):
                self.command = cmd
                self.field = realised_from_command(self.device, self._faulty(cmd))
            self.last_command = time.monotonic()
            if self.watchdog_tripped:
                self.watchdog_tripped = False
                self.diag.report(OK, "commands resumed")
        self.diag.recovered("array/command", "valid commands again")

    @guarded("reset request")
    def _on_reset(self, request, response):
        try:
            with self.lock:
                self.world = self._world(self._place(self.types))
        except ValueError as exc:
            response.success, response.message = False, self.diag.reject("reset", exc)
            return response
        response.success = True
        poses = self.world.poses
        response.message = "parts placed at " + "; ".join(
            f"({p[0]:.6f}, {p[1]:.6f}, {p[2]:.4f})" for p in poses
        )
        self.diag.report(OK, f"reset: {len(poses)} part(s) placed")
        return response

    @guarded("set_enabled request")
    def _on_set_enabled(self, request, response):
        self.enabled = bool(request.data)
        response.success, response.message = (
            True,
            "enabled" if self.enabled else "disabled: all actuators off",
        )
        self.diag.report(OK if self.enabled else WARN, response.message)
        return response

    # ------------------------------------------------------------ simulation
    def _loop(self):
        """Fixed-rate driver loop (steady wall clock): one tick per period; late ticks are
        caught up; after a stall of over half a second the schedule starts again."""
        deadline = time.monotonic()
        while not self._stop.is_set() and self.context.ok():
            deadline += 1.0 / self.rate_hz
            try:
                self._tick()
            except Exception as exc:  # noqa: BLE001 - the loop must survive any one tick
                if self._stop.is_set() or not self.context.ok():
                    break  # shutting down: nothing to publish to
                self.get_logger().error(
                    f"simulation tick failed: {exc}", throttle_duration_sec=5.0
                )
            delay = deadline - time.monotonic()
            if delay > 0:
                self._stop.wait(delay)
            elif delay < -0.5:
                deadline = time.monotonic()

    def destroy_node(self):
        self._stop.set()
        if self._loop_thread.is_alive() and self._loop_thread is not threading.current_thread():
            self._loop_thread.join(timeout=5.0)
        return super().destroy_node()

    def _tick(self):
        dt = 1.0 / self.rate_hz
        if self.publish_clock:
            dt *= self.time_scale
            self.sim_time += dt
            self.clock_pub.publish(
                ClockMsg(clock=Time(nanoseconds=int(self.sim_time * 1e9)).to_msg())
            )
        with self.lock:
            if (
                self.field is not None
                and self.last_command is not None
                and time.monotonic() - self.last_command > self.watchdog_timeout
            ):
                self.field = None
                self.watchdog_tripped = True
                self.diag.report(
                    WARN,
                    f"watchdog: no command for {self.watchdog_timeout:g} s, all actuators off",
                )
            if self.enabled and self.field is not None:
                advance_world(self.world, self.field, dt)
            poses = self.world.poses
        if self.pose_noise > 0:
            poses = poses + self.fault_rng.normal(
                scale=[self.pose_noise, self.pose_noise, self.pose_noise * 1e3], size=poses.shape
            )
        msg = poses_to_msg(poses, self._stamp(), self.frame_id)
        self.pose_pub.publish(msg)
        first = PoseStamped()
        first.header = msg.header
        first.pose = msg.poses[0]
        self.first_pub.publish(first)

    def _report(self):
        """Once a second: lost parts, contacts, jams (touching and not moving)."""
        with self.lock:
            world = self.world
            poses, lost = world.poses, world.lost.copy()
            moving = self.enabled and self.field is not None
        prev = self._previous if len(self._previous) == len(poses) else poses
        elapsed = max(world.time - self._previous_time, 1e-9)  # simulated s
        self._previous, self._previous_time = poses, world.time
        pairs, jammed = jams(world.parts, poses, lost, prev, elapsed, world.contact_gap, moving)
        self.diag.values.update(
            contacts=str(len(pairs)),
            jammed=str(len(jammed)),
            lost=str(int(lost.sum())),
            rejected_commands=str(self.rejected),
        )
        if lost.any():
            self.diag.report(
                ERROR, f"{int(lost.sum())} part(s) left the array: {np.flatnonzero(lost).tolist()}"
            )
        elif jammed:
            self.diag.report(
                WARN, f"part(s) {jammed} jammed: touching another part and not moving"
            )
        elif self.diag.level == ERROR and self.diag.message.startswith(("rejected", "watchdog")):
            self.diag.publish()
        else:
            if pairs:
                self.diag.message = f"{len(pairs)} contact(s) between parts, resolved"
            self.diag.publish()


def main(args=None):
    return run_node(ArraySimNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
