"""Issue 22: the flows robot software runs, through real node processes over DDS.  A
client calls ``~/execute`` as soon as ``~/plan`` returned, with no wait for an internal
status in between; every wait in a check is a condition with a timeout."""

import json
import subprocess
import sys
import threading
import time

import pytest
from geometry_msgs.msg import Point32, PolygonStamped
from rclpy.parameter import Parameter
from rosprobe import NodeProcess, ProbeRig
from std_msgs.msg import String
from std_srvs.srv import Trigger

from pff_ros.core.run.strategy import Strategy, strategy_id
from pff_ros.nodes.common import ACK_TOPIC, STRATEGY_QOS, STREAM_QOS

pytestmark = [pytest.mark.ros, pytest.mark.slow]
#: Back-to-back pairs in the suite (benchmarks/bench_nodes.py runs 50).
PAIRS = 10


@pytest.fixture
def rig():
    r = ProbeRig()
    yield r
    r.close()


def cpu_burners(n=2):
    """``n`` CPU-bound processes (stopped by the caller): a loaded 2-core machine."""
    return [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(n)]


def three_nodes(**planner):
    return [
        NodeProcess("pff_array", parts=1, seed=4),
        NodeProcess("pff_field_compiler"),
        NodeProcess("pff_planner", **dict({"verify": False}, **planner)),
    ]


def lone_compiler(p, **params):
    """A field compiler process with no array (not watched), the list its acknowledgements
    arrive in, and a publisher of strategies it is subscribed to."""
    node = NodeProcess("pff_field_compiler", array_timeout=0.0, **params)
    assert p.wait_diag("pff_field_compiler", "waiting for a strategy", 60.0)
    acks = []
    p.create_subscription(String, ACK_TOPIC, lambda m: acks.append(json.loads(m.data)),
                          STREAM_QOS)
    pub = p.publisher(String, "strategy", STRATEGY_QOS)
    assert p.wait_for(lambda: pub.get_subscription_count() > 0, 30.0)
    return node, acks, pub


def ready(p, names=("pff_planner", "pff_field_compiler", "pff_array"), timeout=60.0):
    return all(p.wait_diag(n, "", timeout) for n in names)


@pytest.mark.slow
def test_back_to_back_plan_execute_pairs_beside_two_cpu_burners(rig):
    """Each pair: a new part (a parameter set, so every plan differs from the last), then
    ``~/plan`` and, the moment it returns, ``~/execute``: every execute runs the strategy
    that plan returned - when the compiler is idle and when it is running the previous
    one (the newest replaces it) - never a refusal, never the previous strategy."""
    p = rig.probe
    three_nodes()
    assert ready(p)
    burners = cpu_burners()
    running = {}
    p.create_subscription(String, "strategy/status",
                          lambda m: running.update({json.loads(m.data)["strategy_id"]: True})
                          if json.loads(m.data)["state"] == "running" else None, STREAM_QOS)
    try:
        parts = ["chip_4x2mm", "rect_3x1"]
        for k in range(PAIRS):
            res = p.set_parameters("pff_planner", [Parameter("part.name", value=parts[k % 2])])
            assert res and res[0].successful, res
            plan = p.call(Trigger, "/pff_planner/plan", timeout=120.0)
            ex = p.call(Trigger, "/pff_field_compiler/execute", timeout=60.0)
            assert plan is not None and plan.success, (k, plan)
            assert ex is not None and ex.success, (k, ex.message)
            sid = strategy_id(plan.message)
            steps = len(Strategy.loads(plan.message).steps)
            assert ex.message.startswith(f"executing {steps} steps"), (k, ex.message)
            assert p.wait_for(lambda: sid in running, 30.0), (k, sid)
            if k % 2:  # every other pair starts from an idle compiler
                assert p.call(Trigger, "/pff_field_compiler/abort").success
    finally:
        for b in burners:
            b.kill()
            b.wait()


def test_execute_waits_for_a_strategy_still_compiling_and_fails_on_its_refusal(rig):
    """Strategies published straight to the compiler (no planner to wait for acks): the
    first ``~/execute``, sent right behind the first strategy, runs it once compiled (the
    compiler waits for a first strategy that may still be on its way); a client that
    replaces a strategy waits for its acknowledgement (msg_docs/nodes.md), and then
    ``~/execute`` runs the new one, or fails with the reason when the compiler refused
    it, not with the previous strategy; every strategy is acknowledged with its id."""
    p = rig.probe
    _, acks, pub = lone_compiler(p)
    from test_node_faults import squeeze_strategy

    def acked(text, result=None):
        return p.wait_for(lambda: any(a["strategy_id"] == strategy_id(text)
                                      and result in (None, a["result"]) for a in acks), 10.0)

    for steps in (3, 5):
        text = squeeze_strategy(steps=steps, duration=50.0)
        pub.publish(String(data=text))
        if steps == 5:  # replacing the running one: as the docs say, after its ack
            assert acked(text, "queued")
        ex = p.call(Trigger, "/pff_field_compiler/execute")
        assert ex.success and ex.message.startswith(f"executing {steps} steps"), ex.message
        assert acked(text)
    bad = json.loads(squeeze_strategy(steps=2))
    squeeze = {"type": "squeeze", "angle": 0.0, "through": [0.0, 0.0], "magnitude": 1.0}
    bad["steps"][0]["field"] = {"type": "morph", "from": squeeze, "to": {**squeeze, "angle": 1.0}}
    text = json.dumps(bad)
    assert p.call(Trigger, "/pff_field_compiler/abort").success
    pub.publish(String(data=text))
    assert acked(text, "refused")
    ex = p.call(Trigger, "/pff_field_compiler/execute")
    assert not ex.success and "refused" in ex.message and "morph" in ex.message, ex.message


def test_execute_with_nothing_received_waits_for_a_first_strategy_then_says_none(rig):
    """Nothing published: ``~/execute`` answers ``no strategy loaded`` after its short
    wait.  A strategy published while the request is in flight (either may arrive first)
    is the one it runs."""
    p = rig.probe
    _, acks, pub = lone_compiler(p)
    from test_node_faults import squeeze_strategy

    ex = p.call(Trigger, "/pff_field_compiler/execute")
    assert not ex.success and ex.message.startswith("no strategy loaded"), ex.message
    replies = []
    caller = threading.Thread(
        target=lambda: replies.append(p.call(Trigger, "/pff_field_compiler/execute")))
    caller.start()
    pub.publish(String(data=squeeze_strategy(steps=2, duration=50.0)))
    caller.join(60.0)
    assert replies and replies[0].success, replies
    assert replies[0].message.startswith("executing 2 steps"), replies[0].message
    assert p.call(Trigger, "/pff_field_compiler/abort").success


def test_plan_fails_with_the_reason_when_the_last_part_shape_was_refused(rig):
    p = rig.probe
    NodeProcess("pff_planner", verify=False)
    assert p.wait_diag("pff_planner", "ready", 60.0)
    pub = p.publisher(PolygonStamped, "part/shape", 10)
    assert p.wait_for(lambda: pub.get_subscription_count() > 0, 30.0)
    msg = PolygonStamped()
    msg.polygon.points = [Point32(x=0.0, y=0.0), Point32(x=0.001, y=0.0)]
    pub.publish(msg)
    assert p.wait_diag("pff_planner", "rejected part/shape", 20.0)
    res = p.call(Trigger, "/pff_planner/plan")
    assert not res.success and "part/shape was refused" in res.message, res.message
    assert "at least 3 points" in res.message
    # a good part clears it
    ok = p.set_parameters("pff_planner", [Parameter("part.name", value="rect_3x1")])
    assert ok[0].successful
    res = p.call(Trigger, "/pff_planner/plan", timeout=120.0)
    assert res.success and Strategy.loads(res.message).steps


def test_a_compiler_refusal_fails_the_plan_request_with_its_reason(rig):
    """The planner on one device, the compiler on another: the planned strategy cannot be
    realised there, and ~/plan says so instead of leaving a client to run the old one."""
    p = rig.probe
    NodeProcess("pff_field_compiler", device="m_chip_gen1", array_timeout=0.0)
    NodeProcess("pff_planner", verify=False, device="microcilia")
    assert ready(p, ("pff_planner", "pff_field_compiler"))
    t0 = time.monotonic()
    res = p.call(Trigger, "/pff_planner/plan", timeout=120.0)
    assert res is not None and not res.success, res
    assert "/pff_field_compiler refused it" in res.message, res.message
    assert time.monotonic() - t0 < 60.0


# ------------------------------------------------------------------ resource bounds
def test_a_hundred_tiled_bombs_leave_the_compilers_memory_where_it_was(rig):
    """2 kB strategies asking for micrometre cells: each is refused before any grid is
    made, the node answers meanwhile, and its RSS stays within 10 % of the idle RSS."""
    p = rig.probe
    node, acks, pub = lone_compiler(p)
    from test_bounds import SQUEEZE_JSON, chip_strategy

    bomb = json.dumps(chip_strategy({"type": "tiled", "field": SQUEEZE_JSON, "origin": [0, 0],
                                     "cell": [1e-6, 1e-6], "shape": [10000, 10]}))
    assert len(bomb) < 2500
    good = json.dumps(chip_strategy(SQUEEZE_JSON))
    pub.publish(String(data=good))  # warm: the compile path is loaded once
    assert p.wait_for(lambda: len(acks) == 1, 30.0)
    idle = node.rss_kib()
    for k in range(100):  # one after the other (the topic keeps the last message only)
        pub.publish(String(data=bomb))
        assert p.wait_for(lambda: len(acks) == k + 2, 30.0), len(acks)
    assert {a["result"] for a in acks[1:]} == {"refused"}
    assert all("field samples" in a["message"] for a in acks[1:])
    assert node.rss_kib() <= 1.10 * idle, (idle, node.rss_kib())
    assert p.call(Trigger, "/pff_field_compiler/abort") is not None  # still serving


def test_an_alias_bomb_part_file_is_refused_by_the_planner_at_once(rig, tmp_path, monkeypatch):
    from test_bounds import ALIAS_BOMB

    (tmp_path / "bomb.yaml").write_text(ALIAS_BOMB)
    monkeypatch.setenv("PFF_PART_DIRS", str(tmp_path))
    p = rig.probe
    NodeProcess("pff_planner", verify=False)
    assert p.wait_diag("pff_planner", "ready", 60.0)
    t0 = time.monotonic()
    res = p.set_parameters("pff_planner",
                           [Parameter("part.name", value=str(tmp_path / "bomb.yaml"))])
    assert res is not None and not res[0].successful
    assert "anchors and aliases" in res[0].reason and time.monotonic() - t0 < 10.0
    plan = p.call(Trigger, "/pff_planner/plan", timeout=120.0)
    assert plan.success  # the previous part, still served


# ------------------------------------------------------------------ the array node
def test_runtime_part_sets_on_the_array_are_applied_or_refused_never_fatal(rig):
    from geometry_msgs.msg import PoseArray

    p = rig.probe
    node = NodeProcess("pff_array", parts=2, seed=1)
    counts = []
    p.create_subscription(PoseArray, "parts/poses", lambda m: counts.append(len(m.poses)),
                          STREAM_QOS)
    assert p.wait_for(lambda: counts and counts[-1] == 2, 60.0)
    # 30 dies of 4 x 2 mm do not fit on 2 cm x 2 cm: refused with the reason, node alive
    res = p.set_parameters("pff_array", [Parameter("part.names", value=["chip_4x2mm"] * 30)])
    assert res is not None and not res[0].successful, res
    assert "too crowded" in res[0].reason
    assert node.alive()
    n = len(counts)
    assert p.wait_for(lambda: len(counts) > n + 5, 20.0) and counts[-1] == 2
    # parts at run time is applied: the array publishes three poses from then on
    res = p.set_parameters("pff_array", [Parameter("parts", value=3)])
    assert res[0].successful, res
    assert p.wait_for(lambda: counts[-1] == 3, 20.0), counts[-5:]
    res = p.set_parameters("pff_array", [Parameter("part.names", value=["square", "rect_3x1"])])
    assert res[0].successful and p.wait_for(lambda: counts[-1] == 2, 20.0)
    res = p.set_parameters("pff_array", [Parameter("parts", value=5)])
    assert not res[0].successful and "part.names" in res[0].reason
    assert node.alive()


@pytest.mark.parametrize("name, params, reason", [
    ("pff_array", {"publish_clock": True, "time_scale": 50.0},
     "set rate_hz to at least 200"),
    ("pff_array", {"rate_hz": 0.0}, "rate_hz out of range"),
    ("pff_planner", {"part.name": "nonexistent"}, "unknown part 'nonexistent'"),
    ("pff_field_compiler", {"device": "nope"}, "unknown device 'nope'"),
])
def test_start_up_parameter_errors_are_one_line_and_exit_2(name, params, reason):
    node = NodeProcess(name, **params)
    assert node.proc.wait(60) == 2
    node.stop()
    err = node.stderr.strip().splitlines()
    assert len(err) == 1 and reason in err[0] and "Traceback" not in node.stderr, node.stderr
    assert err[0].startswith(f"{node.executable}: error: ")


def test_a_run_the_monitor_could_not_check_says_so_in_the_status(rig):
    p = rig.probe
    _, _, pub = lone_compiler(p, **{"monitor.enabled": True})
    from test_node_faults import squeeze_strategy

    pub.publish(String(data=squeeze_strategy(steps=1, duration=0.5)))
    assert p.call(Trigger, "/pff_field_compiler/execute").success
    assert p.wait_for(lambda: p.status.get("state") == "done", 30.0), p.status
    assert p.status["checked"] is False and "result is unchecked" in p.status["message"]


# ------------------------------------------------------------------ signals
def _plan_workers(parent):
    """The plan workers ``parent`` started (its children running the worker module)."""
    out = subprocess.run(["pgrep", "-P", str(parent), "-f", "pff_ros.nodes.plan_worker"],
                         capture_output=True, text=True)
    return {int(x) for x in out.stdout.split()}


def _alive(pids):
    import os

    alive = set()
    for pid in pids:
        try:
            os.kill(pid, 0)
            alive.add(pid)
        except ProcessLookupError:
            pass
    return alive


def _wait(predicate, timeout):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if predicate():
            return True
        time.sleep(0.1)
    return predicate()


@pytest.mark.parametrize("sig", ["SIGTERM", "SIGKILL"])
def test_a_planner_stopped_by_a_signal_leaves_no_plan_worker_behind(rig, sig):
    import signal

    node = NodeProcess("pff_planner")
    assert rig.probe.wait_diag("pff_planner", "ready", 60.0)
    assert _wait(lambda: _plan_workers(node.proc.pid), 30.0)
    mine = _plan_workers(node.proc.pid)
    node.stop(getattr(signal, sig))
    assert _wait(lambda: not _alive(mine), 20.0), _alive(mine)


def test_sigterm_to_bringup_mid_plan_leaves_no_plan_worker_behind(tmp_path):
    import os
    import signal

    from rosprobe import interruptible

    proc = subprocess.Popen(
        [os.path.join(os.path.dirname(sys.executable), "pff_bringup"), "--parts", "1",
         "--output", str(tmp_path / "x.png")],
        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, preexec_fn=interruptible)
    assert _wait(lambda: _plan_workers(proc.pid), 60.0)
    mine = _plan_workers(proc.pid)
    proc.send_signal(signal.SIGTERM)
    err = proc.communicate(timeout=60)[1]
    assert proc.returncode == 143 and "pff_bringup: terminated" in err, err
    assert _wait(lambda: not _alive(mine), 20.0), _alive(mine)
