"""The ROS 2 node suite over real rclpy and Fast DDS (launch-free): each fixture owns its
Context, one executor thread per node, destroys the nodes before shutdown and joins
its threads."""

import json
import math

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Point32, PolygonStamped
from rclpy.parameter import Parameter
from std_msgs.msg import Float32MultiArray, MultiArrayDimension, String
from std_srvs.srv import SetBool, Trigger

from pff_ros.core.run.strategy import Strategy, pose_errors
from pff_ros.nodes.bringup import Bringup
from pff_ros.nodes.common import STRATEGY_QOS, STREAM_QOS

pytestmark = [pytest.mark.ros, pytest.mark.slow]


class Watcher:
    """Extra endpoints on the harness's client node: diagnostics and raw publishers."""

    def __init__(self, b: Bringup):
        self.b = b
        self.node = b.client
        self.diags = []
        self.node.create_subscription(DiagnosticArray, "/diagnostics", self._on_diag, STREAM_QOS)
        self.strategy_pub = self.node.create_publisher(String, "strategy", STRATEGY_QOS)
        self.cmd_pub = self.node.create_publisher(Float32MultiArray, "array/command", STREAM_QOS)
        self.shape_pub = self.node.create_publisher(PolygonStamped, "part/shape", 10)

    def _on_diag(self, msg):
        with self.node.cv:
            self.diags.extend((s.name, s.level, s.message) for s in msg.status)
            self.node.cv.notify_all()

    def wait_diag(self, name, text, timeout=10.0):
        return self.node.wait_for(
            lambda: any(n == name and text in m for n, _, m in self.diags), timeout
        )

    def call(self, srv_type, name, request=None, timeout=60.0):
        client = self.node.create_client(srv_type, name)
        return self.node.call(client, timeout, request)


@pytest.fixture
def rig():
    b = Bringup(parts=5, seed=3, time_scale=40.0)
    w = Watcher(b)
    assert b.client.wait_poses(3, timeout=20.0)  # discovered, and the array is publishing
    yield b, w
    b.close()


@pytest.mark.parametrize("part, seed", [("chip_4x2mm", 3), ("rect_3x1", 8)])
def test_plan_execute_end_to_end_over_dds(part, seed):
    """One part at a seeded random pose on microcilia: plan -> execute -> the simulated
    final pose equals the predicted one within tolerance (up to symmetry)."""
    with Bringup(part=part, parts=1, seed=seed, time_scale=10.0) as b:
        strategy, starts, final, trajectory = b.run_once()
    dpos, dang = pose_errors(strategy.part, final, strategy.predicted)
    # checked by hand, not by Prediction.within
    assert np.all(dpos <= strategy.predicted.position_tol), dpos
    assert np.all(dang <= strategy.predicted.angle_tol), dang
    assert strategy.device == "microcilia" and len(trajectory) > 10


def test_batch_over_dds_singulates_and_orients_every_part_without_overlap():
    """Five dies dropped at random: the planner plans family batch, the compiler streams
    the tiled fields, the array simulates the five with contacts; every die ends at the
    predicted pose of its own cell and no two ever overlap."""
    from pff_ros.core.physics.contact import max_overlap_fraction

    with Bringup(parts=5, seed=3, time_scale=10.0, family="batch") as b:
        strategy, starts, final, trajectory = b.run_once()
    assert (
        strategy.family == "batch" and len(strategy.predicted.poses) == strategy.metadata["cells"]
    )
    assert len({tuple(np.round(s, 6)) for s in starts}) == 5
    dpos, dang = pose_errors(strategy.part, final, strategy.predicted)
    assert np.all(dpos <= strategy.predicted.position_tol), dpos
    assert np.all(dang <= strategy.predicted.angle_tol), dang
    # one part per cell: the nearest predicted poses are all different
    cents = strategy.part.centroid_world(final)
    targets = strategy.part.centroid_world(strategy.predicted.poses)
    nearest = np.linalg.norm(cents[:, None] - targets[None], axis=-1).argmin(axis=1)
    assert len(set(nearest.tolist())) == 5
    parts = [strategy.part] * 5
    worst = max(max_overlap_fraction(parts, poses)[0] for _, poses in trajectory)
    assert worst < 0.01


@pytest.fixture
def slow_rig():
    """The rig at 2x: the default plan then runs for seconds of wall time, so an abort or a
    check made while it runs does not race its end (at 40x it lasts about 0.15 s)."""
    b = Bringup(parts=5, seed=3, time_scale=2.0)
    w = Watcher(b)
    assert b.client.wait_poses(3, timeout=20.0)
    yield b, w
    b.close()


def test_client_node_uses_every_service_and_topic(slow_rig):
    b, w = slow_rig
    commands = []

    def on_command(msg):
        with w.node.cv:
            commands.append(bool(np.any(msg.data)))
            w.node.cv.notify_all()

    w.node.create_subscription(Float32MultiArray, "array/command", on_command, STREAM_QOS)
    status = []
    w.node.create_subscription(
        String, "strategy/status", lambda m: status.append(json.loads(m.data)), STREAM_QOS
    )
    markers = []
    from visualization_msgs.msg import MarkerArray

    w.node.create_subscription(MarkerArray, "field/markers", markers.append, STREAM_QOS)
    strategies = []
    w.node.create_subscription(
        String, "strategy", lambda m: strategies.append(m.data), STRATEGY_QOS
    )
    res = w.call(Trigger, "/pff_planner/plan")
    assert res.success and Strategy.loads(res.message).family
    assert w.node.wait_for(
        lambda: strategies and strategies[-1] == res.message, 10.0
    )  # transient-local latch
    assert w.node.wait_for(lambda: status and status[-1]["state"] == "ready", 10.0)
    assert w.call(Trigger, "/pff_field_compiler/execute").success
    assert w.node.wait_for(lambda: status and status[-1]["state"] == "running", 10.0)
    assert w.node.wait_for(lambda: markers, 10.0)
    assert len([m for m in markers[-1].markers if m.type == m.ARROW]) > 0
    running = [s for s in status if s["state"] == "running"]
    assert running[-1]["steps"] >= 1 and running[-1]["total_time_left"] >= 0
    ab = w.call(Trigger, "/pff_field_compiler/abort")
    assert ab.success and "all actuators off" in ab.message
    assert w.node.wait_for(lambda: status[-1]["state"] == "aborted", 10.0)
    again = w.call(Trigger, "/pff_field_compiler/abort")
    assert not again.success and "nothing to abort" in again.message
    reset = w.call(Trigger, "/pff_array/reset")
    assert reset.success and reset.message.count("(") == 5
    off = w.call(SetBool, "/pff_array/set_enabled", SetBool.Request(data=False))
    assert off.success and "disabled" in off.message
    assert b.client.wait_poses(2)  # poses published after the switch
    before = b.client.last_poses.copy()
    commands.clear()
    assert w.call(Trigger, "/pff_field_compiler/execute").success
    # the strategy's commands arrive ...
    assert w.node.wait_for(lambda: any(commands), 10.0)
    assert b.client.wait_poses(10)  # ... for ten ticks of the array
    np.testing.assert_allclose(b.client.last_poses, before)  # disabled: nothing moves
    # stop the run (on a loaded machine it may have ended already)
    stop = w.call(Trigger, "/pff_field_compiler/abort")
    assert stop.success or "nothing to abort (state done)" in stop.message, stop.message
    assert w.call(SetBool, "/pff_array/set_enabled", SetBool.Request(data=True)).success
    assert w.call(Trigger, "/pff_field_compiler/execute").success
    # enabled: the field moves them
    assert b.client.wait_for(lambda: np.abs(b.client.last_poses - before).max() > 1e-5, 20.0)


def test_bad_strategies_are_rejected_and_the_compiler_keeps_serving(rig):
    b, w = rig
    good = w.call(Trigger, "/pff_planner/plan")
    assert good.success
    assert b.client.wait_for(lambda: b.client.status.get("state") == "ready", 10.0)
    family = b.client.status["family"]
    w.strategy_pub.publish(String(data="{not json"))
    assert w.wait_diag("pff_field_compiler", "rejected strategy: strategy: invalid JSON at line 1")
    bad = json.loads(good.message)
    bad["steps"][0]["field"]["angle"] = "north"
    w.strategy_pub.publish(String(data=json.dumps(bad)))
    assert w.wait_diag("pff_field_compiler", "steps[0].field")
    unrealisable = json.loads(good.message)
    squeeze = {"type": "squeeze", "angle": 0.0, "through": [0.0, 0.0], "magnitude": 1.0}
    unrealisable["steps"][0]["field"] = {"type": "morph", "from": squeeze,
                                         "to": {**squeeze, "angle": 1.0}}
    w.strategy_pub.publish(String(data=json.dumps(unrealisable)))
    assert w.wait_diag("pff_field_compiler", "microcilia cannot stream a morph step exactly")
    assert b.client.status["family"] == family  # the previous good strategy stays loaded
    # ... but execute never runs it in place of the newest, which was refused
    ex = w.call(Trigger, "/pff_field_compiler/execute")
    assert not ex.success and "the newest strategy was refused: " in ex.message
    assert "cannot stream a morph step" in ex.message
    w.strategy_pub.publish(String(data=good.message))  # sent again, it runs
    assert w.call(Trigger, "/pff_field_compiler/execute").success


def _command(labels, sizes, data):
    msg = Float32MultiArray()
    strides, acc = [], 1
    for s in reversed(sizes):
        acc *= s
        strides.append(acc)
    msg.layout.dim = [
        MultiArrayDimension(label=lab, size=s, stride=st)
        for lab, s, st in zip(labels, sizes, reversed(strides))
    ]
    msg.data = data
    return msg


def test_bad_commands_are_rejected_and_the_array_keeps_serving(rig):
    b, w = rig
    w.cmd_pub.publish(_command(["row", "direction"], [16, 4], [0.0] * 64))
    assert w.wait_diag(
        "pff_array",
        "labels ['row', 'direction'] do not match the device's ['row', 'col', 'direction']",
    )
    w.cmd_pub.publish(_command(["row", "col", "direction"], [16, 15, 4], [0.0] * 960))
    assert w.wait_diag("pff_array", "sizes [16, 15, 4] do not match")
    w.cmd_pub.publish(_command(["row", "col", "direction"], [16, 16, 4], [float("nan")] * 1024))
    assert w.wait_diag("pff_array", "NaN")
    w.cmd_pub.publish(_command(["row", "col", "direction"], [16, 16, 4], [0.5] * 1023))
    assert w.wait_diag("pff_array", "1023 values")
    assert w.call(Trigger, "/pff_array/reset").success  # still serving


def test_bad_part_inputs_and_parameters(rig):
    b, w = rig
    msg = PolygonStamped()
    msg.polygon.points = [Point32(x=0.0, y=0.0), Point32(x=0.001, y=0.0), Point32(x=0.002, y=0.0)]
    w.shape_pub.publish(msg)
    assert w.wait_diag("pff_planner", "rejected part/shape: polygon 0 has zero area")
    bowtie = PolygonStamped()
    bowtie.polygon.points = [
        Point32(x=0.0, y=0.0),
        Point32(x=0.001, y=0.001),
        Point32(x=0.001, y=0.0),
        Point32(x=0.0, y=0.001),
    ]
    w.shape_pub.publish(bowtie)
    assert w.wait_diag("pff_planner", "Self-intersection")
    r = b.planner.set_parameters([Parameter("part.name", value="unicorn")])[0]
    assert not r.successful and "unknown part 'unicorn'" in r.reason
    r = b.planner.set_parameters([Parameter("device", value="nanobot")])[0]
    assert not r.successful and "unknown device 'nanobot'" in r.reason
    r = b.planner.set_parameters([Parameter("family", value="spiral")])[0]
    assert not r.successful and "unknown family 'spiral'" in r.reason
    r = b.planner.set_parameters([Parameter("trials", value=0)])[0]
    assert not r.successful  # below the descriptor's range
    r = b.array.set_parameters([Parameter("drop_probability", value=2.0)])[0]
    assert not r.successful
    r = b.planner.set_parameters([Parameter("part.vertices", value=[0.0, 0.0, 0.001])])[0]
    assert not r.successful and "even number" in r.reason
    # good changes take effect; the previous part stayed in force meanwhile
    assert b.planner.part.name == "chip_4x2mm"
    r = b.planner.set_parameters(
        [Parameter("family", value="squeeze"), Parameter("part.name", value="rect_3x1")]
    )
    assert all(x.successful for x in r)
    r = b.planner.set_parameters([Parameter("min_clearance", value=95.0)])[0]
    assert not r.successful  # degrees, below 90
    r = b.planner.set_parameters([Parameter("min_clearance", value=30.0)])[0]
    assert r.successful
    res = w.call(Trigger, "/pff_planner/plan")
    assert res.success and json.loads(res.message)["family"] == "squeeze"
    assert json.loads(res.message)["metadata"]["clearance"]["min"] >= math.radians(30.0)
    poly = json.loads(res.message)["part"]["polygons"][0]
    assert np.ptp(np.array(poly)[:, 0]) == pytest.approx(0.003)


def test_planning_failure_is_a_clear_answer():
    with Bringup(part="square", parts=1, seed=1) as b:
        w = Watcher(b)
        assert all(
            r.successful for r in b.planner.set_parameters([Parameter("family", value="ufo")])
        )
        res = w.call(Trigger, "/pff_planner/plan")
        assert not res.success and "ufo" in res.message
        assert w.wait_diag("pff_planner", "rejected plan request for square")
        assert all(
            r.successful for r in b.planner.set_parameters([Parameter("family", value="squeeze")])
        )
        assert w.call(Trigger, "/pff_planner/plan").success


def test_watchdog_turns_the_array_off_when_commands_stop():
    with Bringup(
        parts=2, seed=2, time_scale=10.0, extra_array=[Parameter("watchdog_timeout", value=2.0)]
    ) as b:
        w = Watcher(b)
        assert b.client.wait_for(lambda: b.array.last_command is not None, 10.0)
        b.compiler.timer.cancel()  # the compiler goes silent
        assert w.wait_diag(
            "pff_array", "watchdog: no command for 2 s, all actuators off", timeout=10.0
        )
        assert b.array.field is None


def test_parameter_yaml_loads_through_rcl():
    """config/pff_ros.yaml is a valid --params-file for all three nodes."""
    import rclpy

    from pff_ros.core.formats.resources import config_dir
    from pff_ros.nodes.array_sim_node import ArraySimNode
    from pff_ros.nodes.field_compiler_node import FieldCompilerNode
    from pff_ros.nodes.planner_node import PlannerNode

    path = str(config_dir() / "pff_ros.yaml")
    ctx = rclpy.Context()
    rclpy.init(context=ctx, args=["--ros-args", "--params-file", path])
    nodes = []
    try:
        nodes = [cls(context=ctx) for cls in (PlannerNode, FieldCompilerNode, ArraySimNode)]
        planner, compiler, array = nodes
        assert planner.get_parameter("device").value == "microcilia"
        assert planner.get_parameter("trials").value == 200
        assert compiler.get_parameter("heartbeat_hz").value == 10.0
        assert array.get_parameter("watchdog_timeout").value == 1.0
        assert array.get_parameter("part.name").value == "chip_4x2mm"
    finally:
        for n in nodes:
            n.destroy_node()
        rclpy.shutdown(context=ctx)


def test_array_resolves_and_reports_contacts_and_refuses_bad_batches():
    """Two dies pushed together by a squeeze: the array reports the contact and the jam
    (touching, not moving) and they never overlap; overlapping start poses, an unknown
    part in part.names and too many parts are refused with one clear reason, and the
    array keeps serving."""
    from pff_ros.core.devices import load_device
    from pff_ros.core.devices.compiler import compile_field
    from pff_ros.core.fields.fields import CoarseRadial
    from pff_ros.core.physics.contact import max_overlap_fraction
    from pff_ros.nodes.common import command_to_msg

    poses = [0.0, 4e-3, 0.0, 0.0, -4e-3, 0.0]  # two dies, one above the other
    with Bringup(parts=2, seed=1, start_poses=poses, time_scale=10.0) as b:
        w = Watcher(b)
        b.compiler.timer.cancel()  # only our command drives the array
        dev = load_device("microcilia")
        c = compile_field(CoarseRadial((0.0, 0.0)), dev)  # one sink: the two press together
        shape, labels = dev.unit_shape()
        msg = command_to_msg(np.asarray(c.command).reshape(shape), labels)
        jam = "jammed: touching another part and not moving"
        for _ in range(600):  # keep commanding (the watchdog) until the jam is reported
            w.cmd_pub.publish(msg)
            if w.wait_diag("pff_array", jam, timeout=0.2):
                break
        assert w.wait_diag("pff_array", jam, timeout=0.1)
        part = b.array.types[0]
        assert max_overlap_fraction([part, part], b.array.world.poses)[0] < 0.01
        overlapping = [0.0, 0.0, 0.0, 1e-3, 0.0, 0.3]
        r = b.array.set_parameters([Parameter("start_poses", value=overlapping)])[0]
        assert not r.successful and "start poses overlap: parts 0 and 1" in r.reason
        r = b.array.set_parameters([Parameter("part.names", value=["chip_4x2mm", "unicorn"])])[0]
        assert not r.successful and "unknown part 'unicorn'" in r.reason
        r = b.array.set_parameters([Parameter("parts", value=201)])[0]
        assert not r.successful
        assert w.call(Trigger, "/pff_array/reset").success  # still serving
        r = b.array.set_parameters(
            [Parameter("part.names", value=["chip_4x2mm", "l_shape", "washer"])]
        )[0]
        assert r.successful and [p.name for p in b.array.types] == [
            "chip_4x2mm",
            "l_shape",
            "washer",
        ]
        assert b.client.wait_for(
            lambda: b.client.last_poses is not None and len(b.client.last_poses) == 3, 10.0
        )


def test_execution_monitor_detects_a_fault_and_the_restart_succeeds_once_it_is_removed():
    """A dead band of rows through the middle of the array keeps the die from its
    predicted pose; the monitor flags it and restarts; with the fault removed, the
    restarted strategy succeeds."""
    dead = Parameter("dead_rows", Parameter.Type.INTEGER_ARRAY, [6, 7, 8, 9])
    with Bringup(parts=1, seed=4, time_scale=40.0, extra_array=[dead]) as b:
        w = Watcher(b)
        assert all(
            r.successful
            for r in b.compiler.set_parameters(
                [
                    Parameter("monitor.enabled", value=True),
                    Parameter("monitor.max_restarts", value=5),
                ]
            )
        )
        assert w.call(Trigger, "/pff_planner/plan").success
        assert b.client.wait_for(lambda: b.client.status.get("state") == "ready", 10.0)
        assert w.call(Trigger, "/pff_field_compiler/execute").success
        assert w.wait_diag(
            "pff_field_compiler", "outside the predicted equilibrium set", timeout=30.0
        )
        assert b.array.set_parameters([Parameter("dead_rows", Parameter.Type.INTEGER_ARRAY, [])])[
            0
        ].successful
        assert w.wait_diag(
            "pff_field_compiler", "monitor: every part at the predicted pose", timeout=60.0
        )


def test_monitor_checks_every_step():
    """A strategy whose first step's expected orientations are wrong is caught at the
    first step boundary, not only at the end."""
    with Bringup(parts=1, seed=4, time_scale=40.0) as b:
        w = Watcher(b)
        assert all(
            r.successful
            for r in b.compiler.set_parameters(
                [
                    Parameter("monitor.enabled", value=True),
                    Parameter("monitor.max_restarts", value=1),
                ]
            )
        )
        res = w.call(Trigger, "/pff_planner/plan")
        assert res.success
        tampered = json.loads(res.message)
        tampered["metadata"]["step_orientations"][0] = [1.0]  # no die ends at 57 deg after step 1
        w.strategy_pub.publish(String(data=json.dumps(tampered)))
        assert b.client.wait_for(
            lambda: (
                b.compiler.ctl.loaded is not None
                and b.compiler.ctl.loaded.strategy.metadata["step_orientations"][0] == [1.0]
            ),
            10.0,
        )
        assert w.call(Trigger, "/pff_field_compiler/execute").success
        assert w.wait_diag(
            "pff_field_compiler",
            "after step 1 part(s) [0] are outside the predicted equilibrium set",
            timeout=30.0,
        )


def test_array_runs_the_feeder_layout_from_one_command():
    """The feeder's zoned field compiled once and published once: two dies at the inlet are
    carried to the outlet end (microcilia has a rim there, so they stop at it) and arrive
    in the feeder's outlet orientation."""
    from pff_ros.core.devices import load_device
    from pff_ros.core.devices.compiler import compile_field, single_command
    from pff_ros.core.geometry.library import load_part
    from pff_ros.core.planning.batch import plan_feeder
    from pff_ros.nodes.common import command_to_msg

    dev = load_device("microcilia")
    fp = plan_feeder(load_part("chip_4x2mm"), dev)
    c = compile_field(fp.field, single_command(dev), nearest=True)  # one command, no cycle
    shape, labels = dev.unit_shape()
    starts = [-7.5e-3, -6e-3, 0.4, -7.5e-3, 6e-3, 1.1]
    with Bringup(parts=2, seed=1, start_poses=starts, time_scale=20.0,
                 extra_array=[Parameter("watchdog_timeout", value=3600.0)]) as b:
        b.compiler.timer.cancel()  # nothing else drives the array
        assert b.client.wait_poses(3, timeout=20.0)
        Watcher(b).cmd_pub.publish(command_to_msg(np.asarray(c.command).reshape(shape), labels))
        period = 2 * math.pi / fp.symmetry_order

        def arrived():
            p = b.client.last_poses
            cx = b.array.types[0].centroid_world(p)[:, 0]
            gap = np.abs(np.remainder(p[:, 2] - fp.orientation + period / 2, period) - period / 2)
            return bool(np.all(cx > 0.0) and np.all(gap <= fp.angle_tol))

        assert b.client.wait_for(arrived, timeout=60.0)
        assert b.array.command is not None and b.array.field is not None  # still the one command
