"""Test helpers: nodes as real processes (``python -m pff_ros.nodes.X --ros-args ...``, the
command ``ros2 run`` execs) and a probe node that talks to them over DDS."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.srv import SetParameters, SetParametersAtomically
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from std_msgs.msg import String

from pff_ros.nodes.common import STREAM_QOS
from pff_ros.nodes.harness import wait_on

MODULES = {
    "pff_planner": "pff_ros.nodes.planner_node",
    "pff_field_compiler": "pff_ros.nodes.field_compiler_node",
    "pff_array": "pff_ros.nodes.array_sim_node",
}


_RUNNING = []


def interruptible():
    """``preexec_fn``: the child takes Ctrl-C as a terminal user's program does, even when
    this test runs in a background job (whose SIGINT is ignored, and inherited so)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def stop_all():
    """Kill every node process a test left running (a failed assertion must not leave
    nodes talking in the domain of later tests)."""
    while _RUNNING:
        _RUNNING.pop().stop(signal.SIGKILL, timeout=5.0)


class NodeProcess:
    """One node in a process of its own (same ROS domain as the test)."""

    def __init__(self, name, **params):
        args = [sys.executable, "-m", MODULES[name], "--ros-args"]
        for k, v in params.items():
            args += ["-p", f"{k}:={json.dumps(v) if isinstance(v, (list, bool)) else v}"]
        self.name = name
        self.executable = MODULES[name].rsplit(".", 1)[-1]  # as ros2 run names it
        self.proc = subprocess.Popen(
            args, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, env=os.environ,
            preexec_fn=interruptible,
        )
        self._err = []
        self.stop_note = "not stopped"
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()
        _RUNNING.append(self)

    def _read(self):
        for line in self.proc.stderr:
            self._err.append(line)

    @property
    def stderr(self):
        return "".join(self._err)

    def rss_kib(self):
        with open(f"/proc/{self.proc.pid}/status") as fh:
            for line in fh:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1])
        raise RuntimeError("no VmRSS")

    def alive(self):
        return self.proc.poll() is None

    def stop(self, sig=signal.SIGINT, timeout=20.0):
        """Send ``sig`` and return the exit code (killed after ``timeout`` s: then
        ``stop_note`` says so, for the test's message)."""
        if self.alive():
            self.proc.send_signal(sig)
            t0 = time.monotonic()
            try:
                self.proc.wait(timeout)
                waited = time.monotonic() - t0
                self.stop_note = f"exited {self.proc.returncode} after {waited:.1f} s"
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
                self.stop_note = f"still running {timeout:g} s after {sig!r}: killed"
        else:
            self.stop_note = f"had already exited with {self.proc.returncode}"
        self._reader.join(timeout=5.0)
        if self in _RUNNING:
            _RUNNING.remove(self)
        return self.proc.returncode


class Probe(Node):
    """A test's own node: diagnostics log, raw publishers, services and parameters."""

    def __init__(self, context):
        super().__init__("pff_probe", context=context)
        self.cv = threading.Condition()
        self.diags = []  # (time.monotonic(), name, level, message)
        self.create_subscription(DiagnosticArray, "/diagnostics", self._on_diag, STREAM_QOS)
        self.status = {}
        self.create_subscription(String, "strategy/status", self._on_status, STREAM_QOS)
        self._pubs = {}

    def _on_diag(self, msg):
        with self.cv:
            now = time.monotonic()
            self.diags.extend((now, s.name, s.level, s.message) for s in msg.status)
            self.cv.notify_all()

    def _on_status(self, msg):
        with self.cv:
            self.status = json.loads(msg.data)
            self.cv.notify_all()

    def wait_for(self, predicate, timeout):
        return wait_on(self.cv, predicate, timeout)

    def wait_diag(self, name, text="", timeout=30.0, since=0.0):
        return self.wait_for(
            lambda: any(t >= since and n == name and text in m for t, n, _, m in self.diags),
            timeout,
        )

    def publisher(self, msg_type, topic, qos=STREAM_QOS):
        key = (msg_type, topic)
        if key not in self._pubs:
            self._pubs[key] = self.create_publisher(msg_type, topic, qos)
        return self._pubs[key]

    def call(self, srv_type, name, request=None, timeout=60.0):
        """The reply, or None when there was none within ``timeout`` s."""
        client = self.create_client(srv_type, name)
        try:
            if not client.wait_for_service(timeout_sec=timeout):
                return None
            done = threading.Event()
            fut = client.call_async(request if request is not None else srv_type.Request())
            fut.add_done_callback(lambda _: done.set())
            return fut.result() if done.wait(timeout) else None
        finally:
            self.destroy_client(client)

    def set_parameters(self, node, params, atomic=False, timeout=30.0):
        """Set parameters of a node in another process: list of SetParametersResult."""
        srv = SetParametersAtomically if atomic else SetParameters
        suffix = "set_parameters_atomically" if atomic else "set_parameters"
        req = srv.Request()
        req.parameters = [
            p.to_parameter_msg() if isinstance(p, Parameter) else p for p in params
        ]
        res = self.call(srv, f"/{node}/{suffix}", req, timeout)
        if res is None:
            return None
        return [res.result] if atomic else list(res.results)


class ProbeRig:
    """A Context, a Probe spun in a thread, and cleanup in the right order."""

    def __init__(self):
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.probe = Probe(self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.probe)
        self.thread = threading.Thread(target=self.executor.spin, daemon=True)
        self.thread.start()

    def close(self):
        stop_all()
        self.executor.shutdown(timeout_sec=5.0)
        self.thread.join(timeout=10.0)
        if self.thread.is_alive():
            # still spinning on a loaded machine: destroying the node under its wait set
            # crashed a pytest worker (in destroy_node) once; shut the context down first,
            # which wakes the spin, and destroy the node only once it has returned
            rclpy.try_shutdown(context=self.context)
            self.thread.join(timeout=30.0)
        self.probe.destroy_node()
        rclpy.try_shutdown(context=self.context)


__all__ = ["NodeProcess", "Probe", "ProbeRig", "ParameterMsg", "interruptible", "stop_all"]
