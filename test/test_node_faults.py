"""Issue 12: nodes that robot software can rely on.  Faults are injected into real
processes where the item is about processes (the planning worker, the array, Ctrl-C, the
barrage); the rest runs nodes in this process over real DDS.  Every wait is a condition
with a timeout."""

import json
import os
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest
from geometry_msgs.msg import Point32, PolygonStamped, Pose, PoseArray
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile
from rosprobe import NodeProcess, ProbeRig, interruptible
from std_msgs.msg import Float32MultiArray, MultiArrayDimension, String
from std_srvs.srv import Trigger

from pff_ros.nodes.array_sim_node import ArraySimNode
from pff_ros.nodes.common import OK, STRATEGY_QOS
from pff_ros.nodes.field_compiler_node import FieldCompilerNode
from pff_ros.nodes.harness import NodeGroup
from pff_ros.nodes.plan_worker import PlanWorker, pool_size

pytestmark = [pytest.mark.ros, pytest.mark.slow]

CHIP = {"polygons": [[[-0.002, -0.001], [0.002, -0.001], [0.002, 0.001], [-0.002, 0.001]]]}


def squeeze_strategy(duration=1000.0, steps=1, angle=0.0):
    """A one-field strategy the microcilia array realises exactly (no planner needed)."""
    return json.dumps({
        "schema": "pff_ros/strategy/1",
        "part": CHIP,
        "device": "microcilia",
        "family": "squeeze",
        "dynamics": {"translational_mobility": 0.01, "rotational_mobility": 0.01},
        "steps": [{"field": {"type": "squeeze", "angle": angle + 0.5 * np.pi * (i % 2),
                             "through": [0.0, 0.0], "magnitude": 1.0},
                   "duration": duration} for i in range(steps)],
        "predicted": None,
    })


@pytest.fixture
def rig():
    r = ProbeRig()
    yield r
    r.close()


class InProcess(NodeGroup):
    """Nodes of this process on the rig's context, one executor thread each; the rig
    shuts the context down."""

    def __init__(self, rig, *nodes):
        super().__init__(rig.context, nodes)

    def close(self):
        super().close(shutdown_context=False)


def _children(pid):
    try:
        with open(f"/proc/{pid}/task/{pid}/children") as fh:
            return [int(c) for c in fh.read().split()]
    except FileNotFoundError:
        return []


def _cpu_ticks(pids):
    """CPU time (clock ticks, user + system) the processes have used so far."""
    total = 0
    for pid in pids:
        try:
            with open(f"/proc/{pid}/stat") as fh:
                fields = fh.read().rsplit(")", 1)[1].split()
            total += int(fields[11]) + int(fields[12])
        except (FileNotFoundError, IndexError):
            pass
    return total


def _wait(predicate, timeout, step=0.05):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if predicate():
            return True
        time.sleep(step)
    return predicate()


# ------------------------------------------------------------ the planning worker
SLOW = {"trials": 100000, "verify": True}  # a verification of 10^5 starts: minutes


def _plan_in_thread(worker, options, timeout=None):
    box = {}
    t = threading.Thread(target=lambda: box.update(
        reply=worker.request(dict(CHIP, name="chip"), "microcilia", "squeeze", options, timeout)))
    t.start()
    return t, box


def test_a_worker_killed_mid_plan_fails_the_request_in_bounded_time_and_is_restarted():
    worker = PlanWorker()
    try:
        pid = worker.proc.pid
        # the worker's pool is up when every one of its processes is (on a loaded machine
        # they come up one by one: the first child alone may be one that never plans)
        assert _wait(lambda: len(_children(pid)) >= pool_size(), 60.0)
        pool = _children(pid)
        busy = _cpu_ticks(pool + [pid])
        t, box = _plan_in_thread(worker, SLOW)
        # the request has reached the worker when it and its pool start computing
        assert _wait(lambda: _cpu_ticks(pool + [pid]) > busy + 20, 60.0), "the plan never started"
        os.kill(pid, signal.SIGKILL)  # only the worker: its pool still holds the pipe
        killed = time.monotonic()
        t.join(timeout=15.0)
        assert not t.is_alive(), "the request never returned"
        assert time.monotonic() - killed < 5.0
        assert not box["reply"]["ok"] and "died while planning" in box["reply"]["payload"]
        assert _wait(lambda: not any(os.path.exists(f"/proc/{c}/stat") and
                                     open(f"/proc/{c}/stat").read().split()[2] != "Z"
                                     for c in pool), 10.0), "the pool outlived its worker"
        assert worker.restarts == 1 and worker.proc.pid != pid
        ok = worker.request(dict(CHIP, name="chip"), "microcilia", "squeeze",
                            {"verify": False}, 120.0)
        assert ok["ok"], ok["payload"]
    finally:
        worker.close()


def _pool_processes(pid):
    """The worker's pool processes (spawned children; not multiprocessing's resource
    tracker)."""
    out = []
    for c in _children(pid):
        try:
            with open(f"/proc/{c}/cmdline", "rb") as fh:
                if b"spawn_main" in fh.read():
                    out.append(c)
        except FileNotFoundError:
            pass
    return out


def test_a_pool_process_killed_between_plans_costs_the_next_request_nothing():
    """A process of the worker's pool dies (SIGKILL, as the OOM killer sends): the pool
    is broken, the next request plans on a fresh pool, and the worker was never
    restarted."""
    worker = PlanWorker()
    try:
        pid = worker.proc.pid
        first = worker.request(dict(CHIP, name="chip"), "microcilia", "squeeze",
                               {"verify": False}, 120.0)
        assert first["ok"], first["payload"]
        before = _pool_processes(pid)
        assert len(before) >= pool_size()
        os.kill(before[0], signal.SIGKILL)
        reply = worker.request(dict(CHIP, name="chip"), "microcilia", "squeeze",
                               {"verify": False}, 120.0)
        assert reply["ok"], reply["payload"]
        assert reply["payload"] == first["payload"]
        assert worker.restarts == 0 and worker.proc.pid == pid
        fresh = _pool_processes(pid)
        assert len(fresh) >= pool_size() and before[0] not in fresh
    finally:
        worker.close()


def test_planning_time_is_bounded_by_the_timeout_and_the_worker_then_serves_again():
    worker = PlanWorker()
    try:
        t0 = time.monotonic()
        reply = worker.request(dict(CHIP, name="chip"), "microcilia", "squeeze", SLOW, 3.0)
        took = time.monotonic() - t0
        assert not reply["ok"] and "longer than 3 s (plan_timeout)" in reply["payload"]
        assert took < 3.0 + 5.0
        ok = worker.request(dict(CHIP, name="chip"), "microcilia", "squeeze",
                            {"verify": False}, 120.0)
        assert ok["ok"], ok["payload"]
    finally:
        worker.close()


def test_a_worker_closed_mid_plan_fails_the_request_and_starts_no_other():
    """Closing (the node's shutdown) ends a plan in flight, and nothing restarts the
    worker: a fresh one would outlive the node, and the thread still waiting on it would
    be in rclpy when the interpreter exits (an abort at exit)."""
    worker = PlanWorker()
    pid = worker.proc.pid
    t, box = _plan_in_thread(worker, SLOW)
    assert _wait(lambda: len(_children(pid)) >= 1, 60.0)
    worker.close()
    closed = time.monotonic()
    t.join(timeout=15.0)
    assert not t.is_alive(), "the request never returned"
    assert time.monotonic() - closed < 5.0
    assert not box["reply"]["ok"], box["reply"]
    assert worker.restarts == 0 and worker.proc.pid == pid and worker.proc.poll() is not None
    after = worker.request(dict(CHIP, name="chip"), "microcilia", "squeeze", {}, 10.0)
    assert after == {"ok": False, "payload": PlanWorker.CLOSED, "verification": None}
    assert worker.proc.pid == pid


# ------------------------------------------------------------ the planner node
def test_concurrent_plan_calls_all_get_an_answer_from_a_sim_time_planner(rig):
    """16 concurrent ~/plan calls to a standalone planner with use_sim_time and no /clock:
    every call is answered, with a strategy or "busy, try again"."""
    planner = NodeProcess("pff_planner", use_sim_time=True, verify=False, family="squeeze")
    try:
        p = rig.probe
        # a client that sends 16 requests at once needs a response history that holds 16
        # (the default depth 10 drops replies when this process is slow to take them)
        client = p.create_client(Trigger, "/pff_planner/plan", qos_profile=QoSProfile(depth=100))
        assert client.wait_for_service(timeout_sec=60.0)
        futures = [client.call_async(Trigger.Request()) for _ in range(16)]
        assert p.wait_for(lambda: all(f.done() for f in futures), 240.0), (
            f"{sum(not f.done() for f in futures)} of 16 calls never answered"
        )
        replies = [f.result() for f in futures]
        planned = [r for r in replies if r.success]
        busy = [r for r in replies if not r.success]
        assert planned, "no call was planned"
        assert all(r.message.startswith("busy:") and "try again" in r.message for r in busy)
        for r in planned:
            assert json.loads(r.message)["family"] == "squeeze"
        assert planner.alive()
    finally:  # a loaded machine may need a while to stop DDS and the worker's pool
        assert planner.stop(timeout=60.0) == 0, planner.stderr
    assert "Traceback" not in planner.stderr


# ------------------------------------------------------------ the array
def _command(labels, sizes, data):
    msg = Float32MultiArray()
    stride, dims = 1, []
    for lab, s in reversed(list(zip(labels, sizes))):
        stride *= s
        dims.append(MultiArrayDimension(label=lab, size=s, stride=stride))
    msg.layout.dim = list(reversed(dims))
    msg.data = [float(v) for v in data]
    return msg


GOOD = ([["row", "col", "direction"], [16, 16, 4]], 1024)


def _array_and_command_publisher(rig, **params):
    """An array node of this process with ``params``, and the probe's ``array/command``
    publisher once the node has subscribed: ``(array, nodes, pub)``."""
    array = ArraySimNode(context=rig.context, parameter_overrides=[
        Parameter(name, value=value) for name, value in params.items()])
    nodes = InProcess(rig, array)
    pub = rig.probe.publisher(Float32MultiArray, "array/command")
    if not _wait(lambda: pub.get_subscription_count() > 0, 20.0):
        nodes.close()
        raise AssertionError("the array node did not subscribe to array/command")
    return array, nodes, pub


def _push_command():
    """A good command: every pixel's first actuator on."""
    (labels, sizes), n = GOOD
    return _command(labels, sizes, [1.0, 0, 0, 0] * (n // 4))


def test_watchdog_runs_on_the_wall_clock_under_sim_time_without_clock(rig):
    _, nodes, pub = _array_and_command_publisher(rig, use_sim_time=True, watchdog_timeout=0.5)
    try:
        since = time.monotonic()
        pub.publish(_push_command())
        assert rig.probe.wait_diag("pff_array", "watchdog: no command for 0.5 s", 10.0, since)
    finally:
        nodes.close()


def test_the_last_rejection_of_a_burst_is_reported_when_the_watchdog_trips_next(rig):
    """A good command, then two bad ones within the throttling second, then silence: the
    first rejection is reported at once, the second waits for the next status, and the
    watchdog's trip half a second after the good command is that status.  Both
    rejections must reach /diagnostics, and the watchdog after them (its report
    overwrote the second unpublished)."""
    array, nodes, pub = _array_and_command_publisher(rig, watchdog_timeout=0.5)
    try:
        p = rig.probe
        (labels, sizes), n = GOOD
        assert p.wait_diag("pff_array", "", 10.0)
        since = time.monotonic()
        pub.publish(_push_command())
        assert _wait(lambda: array.field is not None, 10.0)
        pub.publish(_command(["row", "direction"], [16, 4], [0.0] * 64))
        pub.publish(_command(labels, sizes, [float("nan")] * n))
        assert _wait(lambda: array.diag.rejections >= 2, 10.0)
        assert p.wait_diag("pff_array", "watchdog: no command for 0.5 s", 10.0, since)
        assert p.wait_diag("pff_array", "do not match the device's", 10.0, since)
        assert p.wait_diag("pff_array", "NaN", 10.0, since), [
            d for d in p.diags if d[0] >= since]
    finally:
        nodes.close()


def test_time_scales_that_would_simulate_wrongly_are_refused(rig):
    array = ArraySimNode(context=rig.context)
    try:
        r = array.set_parameters([Parameter("time_scale", value=1000.0)])[0]
        assert not r.successful  # outside the documented range 0.01 - 100
        r = array.set_parameters_atomically([Parameter("publish_clock", value=True),
                                             Parameter("time_scale", value=100.0)])
        assert not r.successful and "set rate_hz to at least 400" in r.reason
        assert array.publish_clock is False and array.time_scale == 1.0  # nothing applied
        r = array.set_parameters_atomically([Parameter("publish_clock", value=True),
                                             Parameter("time_scale", value=100.0),
                                             Parameter("rate_hz", value=400.0)])
        assert r.successful and array.time_scale == 100.0 and array.rate_hz == 400.0
        # a 0.25 s tick at the most: the refusal keeps the physics right at every scale
        assert array.time_scale / array.rate_hz <= 0.25
    finally:
        array.destroy_node()


def test_refused_atomic_sets_change_nothing_and_rate_changes_leak_no_timer(rig):
    compiler = FieldCompilerNode(context=rig.context)
    array = ArraySimNode(context=rig.context)
    try:
        r = compiler.set_parameters_atomically([Parameter("heartbeat_hz", value=494.0),
                                                Parameter("device", value="nanobot")])
        assert not r.successful and "unknown device 'nanobot'" in r.reason
        assert compiler.get_parameter("heartbeat_hz").value == 10.0
        assert compiler.timer.timer_period_ns == 100_000_000
        r = array.set_parameters_atomically([Parameter("rate_hz", value=500.0),
                                             Parameter("device", value="ideal")])
        assert not r.successful and "no actuators" in r.reason
        assert array.rate_hz == 100.0 and array.device.name == "microcilia"
        timers = len(list(compiler.timers))
        for k in range(3000):
            compiler.set_parameters([Parameter("heartbeat_hz", value=1.0 + k % 500)])
        assert len(list(compiler.timers)) == timers
        assert compiler.timer.timer_period_ns == int(1e9 / (1.0 + 2999 % 500))
        r = compiler.set_parameters([Parameter("device", value="x" * 300)])[0]
        assert not r.successful and "longer than 255" in r.reason  # no OSError
    finally:
        compiler.destroy_node()
        array.destroy_node()


def test_a_burst_of_invalid_commands_is_throttled_and_good_commands_clear_the_error(rig):
    array = ArraySimNode(context=rig.context)
    nodes = InProcess(rig, array)
    try:
        p = rig.probe
        pub = p.publisher(Float32MultiArray, "array/command")
        assert _wait(lambda: pub.get_subscription_count() > 0, 20.0)
        assert p.wait_diag("pff_array", "", 10.0)
        bad = _command(["row", "direction"], [16, 4], [0.0] * 64)
        start = time.monotonic()
        for _ in range(1000):  # about 1 kHz for a second
            pub.publish(bad)
            time.sleep(0.001)
        assert _wait(lambda: array.diag.rejections >= 500, 10.0)
        took = time.monotonic() - start
        with p.cv:
            during = [d for d in p.diags if d[0] >= start and d[1] == "pff_array"]
        # one status per second of the burst plus the node's own 1 Hz report
        assert len(during) <= 3 * (took + 1.0) + 2, len(during)
        (labels, sizes), n = GOOD
        since = time.monotonic()
        pub.publish(_command(labels, sizes, [0.0] * n))
        assert p.wait_diag("pff_array", "valid commands again", 10.0, since)
        assert array.diag.level == OK
    finally:
        nodes.close()


def test_the_compiler_fails_a_run_when_the_array_process_dies(rig):
    array = NodeProcess("pff_array", parts=1)
    compiler = FieldCompilerNode(context=rig.context, parameter_overrides=[
        Parameter("array_timeout", value=2.0)])
    nodes = InProcess(rig, compiler)
    try:
        p = rig.probe
        assert p.wait_diag("pff_array", "", 60.0)
        pub = p.publisher(String, "strategy", STRATEGY_QOS)
        pub.publish(String(data=squeeze_strategy()))
        assert p.wait_for(lambda: p.status.get("state") == "ready", 30.0), p.status
        assert p.call(Trigger, "/pff_field_compiler/execute").success
        assert p.wait_for(lambda: p.status.get("state") == "running", 10.0)
        # the array's poses keep arriving during the run, and the run goes on
        started = time.monotonic()
        assert _wait(lambda: (compiler.ctl.last_heard or 0.0) > started + 1.0, 20.0)
        assert p.status.get("state") == "running"
        array.stop(signal.SIGKILL)
        killed = time.monotonic()
        assert p.wait_for(lambda: p.status.get("state") == "failed", 10.0), p.status
        assert "the array is gone" in p.status["message"]
        assert time.monotonic() - killed < 2.0 + 2.0
        assert p.wait_diag("pff_field_compiler", "the array is gone", 5.0)
    finally:
        nodes.close()
        array.stop(signal.SIGKILL)


def test_a_late_strategy_never_aborts_the_run_and_huge_ones_are_refused(rig):
    compiler = FieldCompilerNode(context=rig.context, parameter_overrides=[
        Parameter("array_timeout", value=0.0)])
    nodes = InProcess(rig, compiler)
    try:
        p = rig.probe
        pub = p.publisher(String, "strategy", STRATEGY_QOS)
        pub.publish(String(data=squeeze_strategy(steps=1)))
        assert p.wait_for(lambda: p.status.get("state") == "ready", 30.0), p.status
        assert p.call(Trigger, "/pff_field_compiler/execute").success
        assert p.wait_for(lambda: p.status.get("state") == "running", 10.0)
        since = time.monotonic()
        pub.publish(String(data=squeeze_strategy(steps=2)))  # the late plan
        assert p.wait_diag("pff_field_compiler", "loaded when this run ends", 20.0, since)
        assert p.status.get("state") == "running" and p.status.get("steps") == 1, p.status
        # 10^5 steps: refused at once, and the node answers meanwhile
        since = time.monotonic()
        pub.publish(String(data=squeeze_strategy(steps=100_000, duration=1.0)))
        assert p.wait_diag("pff_field_compiler", "rejected strategy: strategy: ", 30.0, since)
        assert "allowed" in compiler.diag.values["last_rejection"]
        # the largest allowed strategy compiles off the executor: abort answers at once
        pub.publish(String(data=squeeze_strategy(steps=1000, duration=1.0)))
        t0 = time.monotonic()
        reply = p.call(Trigger, "/pff_field_compiler/abort", timeout=10.0)
        assert reply is not None and reply.success and time.monotonic() - t0 < 2.0
        assert p.wait_for(lambda: p.status.get("state") == "ready"
                          and p.status.get("steps") in (2, 1000), 60.0), p.status
    finally:
        nodes.close()


# ------------------------------------------------------------ processes and Ctrl-C
@pytest.mark.parametrize("name", ["pff_planner", "pff_field_compiler", "pff_array"])
def test_ctrl_c_exits_quietly(rig, name):
    node = NodeProcess(name)
    try:
        assert rig.probe.wait_diag(name, "", 60.0), node.stderr
    finally:
        rc = node.stop(signal.SIGINT)
    assert rc == 0, node.stderr
    assert "Traceback" not in node.stderr and "leaked" not in node.stderr, node.stderr


def test_bringup_ctrl_c_exits_quietly_and_refuses_undocumented_time_scales(rig):
    env = dict(os.environ)
    bad = subprocess.run([sys.executable, "-m", "pff_ros.nodes.bringup", "--time-scale", "8000"],
                         capture_output=True, text=True, env=env, timeout=60)
    assert bad.returncode == 2
    assert "--time-scale: 8000 is outside 1 to 100" in bad.stderr
    assert "Traceback" not in bad.stderr
    # at time scale 1 the run lasts tens of seconds: the interrupt lands in the middle
    proc = subprocess.Popen([sys.executable, "-m", "pff_ros.nodes.bringup", "--parts", "1",
                             "--family", "squeeze", "--output", "", "--time-scale", "1"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
                            preexec_fn=interruptible)
    try:
        # interrupt in the middle of the execution (it lasts ~20 s at time scale 1)
        assert rig.probe.wait_for(lambda: rig.probe.status.get("state") == "running", 120.0)
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, err
    assert "Traceback" not in err and "leaked" not in err, err


# ------------------------------------------------------------ the barrage
BAD = [None, [], {}, [None], "x", True, -1, 2**63, 1e308, 10**30, [[0, 0]] * 3,
       {"type": ["squeeze"]}, {"type": {}}]


def _bad_strategies(rng):
    base = json.loads(squeeze_strategy())
    paths = [(), ("part",), ("part", "polygons"), ("part", "polygons", 0), ("steps",),
             ("steps", 0), ("steps", 0, "field"), ("steps", 0, "field", "type"),
             ("steps", 0, "duration"), ("dynamics",), ("predicted",), ("device",)]
    while True:
        kind = rng.integers(5)
        if kind == 0:
            yield "{" * int(rng.integers(1, 5000))
        elif kind == 1:
            yield '{"schema": ' + "7" * int(rng.integers(20, 500)) + "}"
        elif kind == 2:
            yield json.dumps(base)[: int(rng.integers(1, 200))]
        else:
            obj = json.loads(json.dumps(base))
            path = paths[rng.integers(len(paths))]
            value = BAD[rng.integers(len(BAD))]
            if not path:
                obj = value
            else:
                cur = obj
                for k in path[:-1]:
                    cur = cur[k]
                cur[path[-1]] = value
            yield json.dumps(obj)


def _bad_commands(rng):
    (labels, sizes), n = GOOD
    while True:
        kind = rng.integers(5)
        if kind == 0:
            yield _command(["row", "direction"], [16, 4], [0.0] * 64)
        elif kind == 1:
            yield _command(labels, sizes, [float("nan")] * n)
        elif kind == 2:
            yield _command(labels, sizes, [0.5] * int(rng.integers(0, n)))
        elif kind == 3:
            msg = _command(labels, sizes, [2.0] * n)
            msg.layout.data_offset = int(rng.integers(1, 100))
            yield msg
        else:
            yield _command(labels, [16, 16, 4000], [])


def _bad_shapes(rng):
    while True:
        msg = PolygonStamped()
        k = int(rng.integers(0, 40))
        pts = rng.normal(size=(k, 2)) * 10.0 ** rng.integers(-12, 3)
        if rng.random() < 0.3 and k:
            pts[rng.integers(k)] = np.nan
        msg.polygon.points = [Point32(x=float(x), y=float(y)) for x, y in pts]
        msg.header.frame_id = "f" * int(rng.integers(0, 1000))
        yield msg


def _bad_poses(rng):
    while True:
        msg = PoseArray()
        k = int(rng.integers(0, 4))
        msg.poses = [Pose() for _ in range(k)]
        for p in msg.poses:
            p.position.x = float(rng.choice([np.nan, np.inf, 1e30, 0.0]))
            p.orientation.w = float(rng.choice([0.0, np.nan, 1.0]))
        yield msg


PARAMETER_ATTACKS = [
    ("device", "x" * 300), ("device", "/etc/passwd"), ("device", "ideal"), ("device", ""),
    ("device", "../devices/microcilia.yaml"), ("part.name", "/etc/passwd"),
    ("part.name", "x" * 1000), ("part.name", "../../config/parts.yaml"),
    ("part.vertices", [1.0, 2.0, 3.0]), ("part.vertices", [float("nan")] * 6),
    ("part.vertices", [0.0, 0.0, 1.0, 1.0, 0.0, 1.0, 1.0, 0.0]),
    ("heartbeat_hz", 1e9), ("heartbeat_hz", -1.0), ("rate_hz", 0.0), ("rate_hz", 1e6),
    ("time_scale", 1e4), ("trials", -5), ("trials", 10**9), ("family", "spiral"),
    ("start_poses", [float("inf")] * 3), ("start_poses", [0.0] * 3000),
    ("part.names", ["x" * 300]), ("part.names", ["chip_4x2mm"] * 500),
    ("plan_timeout", 0.0), ("array_timeout", -1.0), ("marker_stride", 0),
    ("watchdog_timeout", 1e9), ("dead_rows", [10**6, -(10**6)]),
]


def test_barrage_of_malformed_input_kills_no_node_and_leaks_no_memory(rig, capsys):
    """10^4 malformed messages and parameter sets against the three nodes (processes);
    afterwards every service answers and no node's RSS grew by 10 % or more."""
    nodes = {
        "pff_planner": NodeProcess("pff_planner", verify=False, family="squeeze"),
        "pff_field_compiler": NodeProcess("pff_field_compiler", **{"monitor.enabled": True}),
        "pff_array": NodeProcess("pff_array", parts=3),
    }
    p = rig.probe
    rng = np.random.default_rng(12)
    streams = [
        (p.publisher(String, "strategy", STRATEGY_QOS), (String(data=t)
                                                          for t in _bad_strategies(rng))),
        (p.publisher(Float32MultiArray, "array/command"), _bad_commands(rng)),
        (p.publisher(PolygonStamped, "part/shape", 10), _bad_shapes(rng)),
        (p.publisher(PoseArray, "parts/poses"), _bad_poses(rng)),
    ]

    def barrage(n_messages, n_parameters):
        sent = 0
        for i in range(n_messages):
            pub, gen = streams[i % len(streams)]
            pub.publish(next(gen))
            sent += 1
            if i % 50 == 0:
                time.sleep(0.005)  # about 5 kHz: the nodes see most of it
        for i in range(n_parameters):
            name, value = PARAMETER_ATTACKS[i % len(PARAMETER_ATTACKS)]
            target = list(nodes)[i % 3]
            results = p.set_parameters(target, [Parameter(name, value=value)], timeout=20.0)
            assert results is not None, f"{target} did not answer a parameter set"
            sent += 1
        return sent

    try:
        for name in nodes:
            assert p.wait_diag(name, "", 60.0), nodes[name].stderr
        assert p.call(Trigger, "/pff_planner/plan", timeout=120.0).success
        sent = barrage(500, 60)  # warm-up: allocator pools, DDS history, caches
        assert all(n.alive() for n in nodes.values())
        before = {name: n.rss_kib() for name, n in nodes.items()}
        sent += barrage(9000, 440)
        assert sent >= 10_000
        dead = [name for name, n in nodes.items() if not n.alive()]
        assert not dead, {name: nodes[name].stderr[-2000:] for name in dead}
        # every service still answers, and the nodes still work
        ok = p.set_parameters("pff_planner", [Parameter("part.name", value="chip_4x2mm")])
        assert ok and ok[0].successful
        plan = p.call(Trigger, "/pff_planner/plan", timeout=120.0)
        assert plan is not None and plan.success, plan
        assert p.call(Trigger, "/pff_field_compiler/abort", timeout=20.0) is not None
        assert p.call(Trigger, "/pff_array/reset", timeout=20.0).success
        assert p.wait_for(lambda: p.status.get("family") == "squeeze", 30.0), p.status
        after = {name: n.rss_kib() for name, n in nodes.items()}
        with capsys.disabled():
            print(f"\nbarrage: {sent} messages and parameter sets, 0 crashes; RSS KiB "
                  + ", ".join(f"{k} {before[k]} -> {after[k]}" for k in nodes))
        for name in nodes:
            assert after[name] < 1.10 * before[name], (name, before[name], after[name])
    finally:
        codes = {name: n.stop(signal.SIGINT) for name, n in nodes.items()}
    assert all(rc == 0 for rc in codes.values()), {  # the failing ones first, in short
        name: (rc, nodes[name].stop_note, nodes[name].stderr[-1500:])
        for name, rc in sorted(codes.items(), key=lambda kv: kv[1] == 0)}


def test_the_fastest_documented_time_scale_still_ends_at_the_prediction():
    """At time_scale 100 (the top of the range; the array then ticks at 400 Hz) the run
    ends where the strategy predicts, as at the default 20."""
    from pff_ros.nodes.bringup import Bringup, report

    with Bringup(parts=1, seed=4, time_scale=100.0, verbose=False, family="squeeze") as b:
        assert b.array.rate_hz == 400.0 and b.array.time_scale == 100.0
        strategy, starts, final, _ = b.run_once(timeout=120.0)
    _, ok, dpos, dang = report(strategy, starts, final)
    assert ok.all(), (dpos, dang)


def test_a_compiler_that_stalls_as_a_run_starts_still_runs_every_step_its_full_length():
    """The compiler's executor stalls for 20 ms of wall time (2 s simulated at 100x) just
    before it sends the first step: it sends it on the clock reading from before the
    stall and then sees /clock jump.  Measured on the array's own simulated clock, the
    first step's command must still stand for its whole duration before the second's
    arrives (it stood for what the stall left of it), and the run ends at the prediction."""
    import threading

    from std_msgs.msg import Float32MultiArray

    from pff_ros.nodes.bringup import Bringup, report
    from pff_ros.nodes.common import STREAM_QOS

    with Bringup(parts=1, seed=4, time_scale=100.0, verbose=False, family="squeeze") as b:
        stalled = threading.Event()
        tick = b.compiler.stream.tick
        changes = []  # (array's simulated time, command) at each change of command

        def stall_once():
            if b.compiler.ctl.run is not None and not stalled.is_set():
                stalled.set()
                time.sleep(0.02)
            tick()

        def on_command(msg):
            cmd = np.asarray(msg.data)
            if not changes or not np.array_equal(cmd, changes[-1][1]):
                changes.append((b.array.sim_time, cmd))

        b.client.create_subscription(Float32MultiArray, "array/command", on_command, STREAM_QOS)
        b.compiler.stream.tick = stall_once  # what ~/execute calls
        strategy, starts, final, _ = b.run_once(timeout=120.0)
    on = [(t, c) for t, c in changes if np.any(c)]
    assert stalled.is_set() and len(on) >= 2
    first = strategy.steps[0].duration
    assert on[1][0] - on[0][0] >= first - 0.3, (on[1][0] - on[0][0], first)  # a tick: 0.25 s
    _, ok, dpos, dang = report(strategy, starts, final)
    assert ok.all(), (dpos, dang)


def test_the_planner_refuses_a_part_in_millimetres_with_the_sizes(rig):
    from pff_ros.nodes.planner_node import PlannerNode

    planner = PlannerNode(context=rig.context)
    try:
        mm = [0.0, 0.0, 4.0, 0.0, 4.0, 2.0, 0.0, 2.0]
        r = planner.set_parameters([Parameter("part.vertices", value=mm)])[0]
        assert not r.successful
        assert "are the coordinates in millimetres? parts are in metres" in r.reason
        assert "20 mm x 20 mm" in r.reason and planner.part.name == "chip_4x2mm"
        metres = [v * 1e-3 for v in mm]
        assert planner.set_parameters([Parameter("part.vertices", value=metres)])[0].successful
        r = planner.set_parameters([Parameter("goal", value="everything")])[0]
        assert not r.successful and "unknown goal 'everything' (choose pose, orientation)" in (
            r.reason)
    finally:
        planner.destroy_node()


def test_the_planner_node_stops_a_plan_at_plan_timeout_and_plans_again(rig):
    from pff_ros.nodes.planner_node import PlannerNode

    planner = PlannerNode(context=rig.context, parameter_overrides=[
        Parameter("plan_timeout", value=2.0), Parameter("trials", value=100000)])
    nodes = InProcess(rig, planner)
    try:
        t0 = time.monotonic()
        reply = rig.probe.call(Trigger, "/pff_planner/plan", timeout=60.0)
        assert reply is not None and not reply.success
        assert "planning took longer than 2 s (plan_timeout) and was stopped" in reply.message
        assert time.monotonic() - t0 < 2.0 + 20.0
        planner.set_parameters([Parameter("verify", value=False),
                                Parameter("plan_timeout", value=300.0)])
        again = rig.probe.call(Trigger, "/pff_planner/plan", timeout=120.0)
        assert again is not None and again.success, again
    finally:
        nodes.close()


def test_a_sigterm_dropped_inside_a_finalizer_still_ends_the_next_wait():
    """Python prints and drops an exception raised while a ``__del__`` runs, so the
    Terminated of a SIGTERM arriving then is lost; the waits of ``pff_bringup`` see the
    stop request all the same (in 0.5 s, not at the wait's 20 s timeout)."""
    code = r"""
import os, signal, sys, threading, time
from pff_ros.nodes.harness import Terminated, request_stop, wait_on
signal.signal(signal.SIGTERM, request_stop)
class Finalized:
    def __del__(self):
        os.kill(os.getpid(), signal.SIGTERM)
        for _ in range(100000):  # the handler runs here, and its exception is dropped
            pass
Finalized()
t0 = time.monotonic()
try:
    wait_on(threading.Condition(), lambda: False, 20.0)
except Terminated:
    print("terminated after", round(time.monotonic() - t0, 2))
    sys.exit(0)
print("not terminated")
sys.exit(1)
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=60)
    assert out.returncode == 0, out.stdout + out.stderr
    assert "Exception ignored" in out.stderr and "Terminated" in out.stderr, out.stderr
    assert float(out.stdout.split()[-1]) < 2.0
