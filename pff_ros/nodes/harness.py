"""Spin several nodes in one process: one SingleThreadedExecutor thread per node.

rclpy 7.1's MultiThreadedExecutor busy-spins under /clock traffic (ros2/rclpy#1452, fixed
upstream by #1547) and held a simulated array at a tenth of its rate; one single-threaded
executor per node keeps every node at full rate and lets them run concurrently."""

from __future__ import annotations

import threading
import time

import rclpy
from rclpy.executors import SingleThreadedExecutor


class Terminated(BaseException):
    """SIGTERM, raised in the main thread so that the nodes (and the plan worker) close."""


#: Set by a SIGTERM handler (:func:`request_stop`).  The handler also raises
#: :class:`Terminated` at once; waits check this too, because an exception raised by a
#: signal handler while a finalizer runs (a ``__del__`` the garbage collector called) is
#: printed and dropped, and the program would otherwise go on as if never signalled.
STOP = threading.Event()


def request_stop(signum=None, frame=None):
    """A SIGTERM handler: remember the request and raise :class:`Terminated`."""
    STOP.set()
    raise Terminated()


def check_stop():
    """Raise :class:`Terminated` if a stop was requested (:func:`request_stop`)."""
    if STOP.is_set():
        raise Terminated()


def wait_on(cv, predicate, timeout):
    """Wait on condition ``cv`` until ``predicate()`` holds (True) or ``timeout`` s pass
    (False); the caller's callbacks ``notify_all`` when their state changes."""
    end = time.monotonic() + timeout
    with cv:
        while not predicate():
            check_stop()
            left = end - time.monotonic()
            if left <= 0:
                return False
            cv.wait(min(left, 0.5))
    return True


class NodeGroup:
    """Spins ``nodes`` (created on ``context``) until :meth:`close`."""

    def __init__(self, context, nodes, start=True):
        self.context = context
        self.nodes = list(nodes)
        self.executors = [SingleThreadedExecutor(context=context) for _ in self.nodes]
        for ex, n in zip(self.executors, self.nodes):
            ex.add_node(n)
        self.threads = []  # the spinning ones: close() stops exactly these
        if start:
            self.start()

    def start(self):
        """Spin each node in a thread of its own."""
        for ex in self.executors[len(self.threads):]:
            t = threading.Thread(target=ex.spin, daemon=True)
            self.threads.append(t)
            t.start()

    def close(self, shutdown_context=True):
        """Quiesce (cancel timers, let in-flight callbacks drain) before shutting the
        executors down: entities destroyed under running callbacks raise in rclpy
        (ros2/rclpy#1142, #1355).  Nodes are destroyed before the context shuts down."""
        for n in self.nodes:
            for t in list(n.timers):
                t.cancel()
        time.sleep(0.3)
        for ex in self.executors:
            ex.shutdown(timeout_sec=5.0)
        for t in self.threads:
            t.join(timeout=10.0)
        for n in self.nodes:
            n.destroy_node()
        if shutdown_context:
            rclpy.shutdown(context=self.context)
