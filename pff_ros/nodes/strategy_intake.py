"""The field compiler's strategy intake on ROS: ``strategy`` messages numbered as they
arrive, compiled off the executor thread one at a time (the newest wins), each outcome
acknowledged on ``strategy/ack``, and ``~/execute`` requests that wait for the newest
strategy to settle.  Which outcome a compile has is decided in
:class:`pff_ros.core.run.run_control.Intake`; what the node does with it, by the node."""

from __future__ import annotations

import json

from rclpy.clock import Clock, ClockType
from rclpy.task import Future
from std_msgs.msg import String

from ..core.devices.compiler import NotRealisableError
from ..core.run.execution import CompiledStrategy
from ..core.run.run_control import Intake
from ..core.run.strategy import Strategy, strategy_id
from .common import ACK_TOPIC, STRATEGY_QOS, STREAM_QOS, guarded, trigger
from .latest import SUPERSEDED, LatestOnly


def compile_strategy(sid, text, device, nearest):
    """The :class:`CompiledStrategy` of strategy text, or the exception that refuses it
    (never raises: an internal error becomes a RuntimeError naming it)."""
    try:
        return CompiledStrategy(Strategy.loads(text), device, nearest, sid)
    except (ValueError, NotRealisableError) as exc:
        return exc
    except Exception as exc:  # noqa: BLE001 - reported, never fatal
        return RuntimeError(f"internal error {type(exc).__name__}: {exc}")


class StrategyIntake:
    """Subscribes to ``strategy`` on ``node`` and compiles each arrival for
    ``settings()`` (``(device, nearest)`` at arrival time).

    ``on_outcome(arrival, result, superseded)`` runs on the executor for each settled
    arrival with the compile's result (a :class:`CompiledStrategy` or the refusing
    exception) and returns its ``(outcome, message)``, which is recorded and
    acknowledged.
    """

    def __init__(self, node, settings, on_outcome):
        self.node = node
        self.log = Intake()
        self._settings = settings
        self._on_outcome = on_outcome
        self._compiled = {}  # (arrival, id) -> CompiledStrategy, the refusal or SUPERSEDED
        self._waiters = []   # (arrival, Future) of requests waiting on it
        self.ack_pub = node.create_publisher(String, ACK_TOPIC, STREAM_QOS)
        node.create_subscription(String, "strategy", self._on_strategy, STRATEGY_QOS)
        self._done = node.create_guard_condition(self._on_compiled)
        self.compiles = LatestOnly(compile_strategy, self._handed_over, "pff_compile")

    @guarded("strategy")
    def _on_strategy(self, msg: String):
        key = (self.log.arrive(), strategy_id(msg.data))
        self.compiles.submit(key, key[1], msg.data, *self._settings())

    @property
    def diag(self):  # for @guarded: the node's diagnostics
        return self.node.diag

    def get_logger(self):  # for @guarded
        return self.node.get_logger()

    def _handed_over(self, key, result):  # the compile thread
        self._compiled[key] = result
        trigger(self._done)

    def _on_compiled(self):
        for key in sorted(self._compiled):
            arrival, sid = key
            result = self._compiled.pop(key)
            outcome = self._on_outcome(arrival, result, result is SUPERSEDED)
            self.log.record(arrival, outcome)
            self.ack_pub.publish(String(data=json.dumps(
                {"node": self.node.get_fully_qualified_name(), "strategy_id": sid,
                 "result": outcome[0], "message": outcome[1]})))
        for target, fut in list(self._waiters):
            if target <= self.log.settled and not fut.done():
                fut.set_result(None)

    async def _settle(self, arrival, timeout):
        """Wait (at most ``timeout`` s of steady time) until ``arrival`` is compiled or
        refused; its outcome, or None when it is still compiling."""
        if 0 < arrival and self.log.outcome(arrival) is None and timeout > 0:
            fut = Future(executor=self.node.executor)
            entry = (arrival, fut)
            self._waiters.append(entry)
            timer = self.node.create_timer(timeout, lambda: fut.done() or fut.set_result(None),
                                           clock=Clock(clock_type=ClockType.STEADY_TIME))
            try:
                await fut
            finally:
                self.node.destroy_timer(timer)
                self._waiters.remove(entry)
        return self.log.outcome(arrival)

    async def newest_outcome(self, wait_s, now, first_wait_s=0.0):
        """The outcome of the newest arrival once it settled, waiting at most ``wait_s``
        seconds (``now()``: steady seconds) in all; arrivals during the wait move the
        target on.  None when the newest is still compiling.

        With nothing received yet, first wait up to ``first_wait_s`` for a first arrival:
        a strategy published right before the request travels on another DDS channel
        (and its publisher may not be matched yet), so it can arrive after the request.
        """
        deadline = now() + wait_s
        if self.log.arrivals == 0 and first_wait_s > 0:
            await self._settle(1, min(first_wait_s, wait_s))
        newest = self.log.arrivals
        outcome = await self._settle(newest, wait_s)
        while outcome is not None and self.log.arrivals > newest:  # a newer one came
            newest = self.log.arrivals
            outcome = await self._settle(newest, deadline - now())
        return outcome

    def close(self):
        self.compiles.close()
