"""What a field compiler does with the strategies it receives and the runs it makes of
them, free of ROS (the ``pff_field_compiler`` node moves messages and timers over it):

- :class:`Intake`: strategies arrive faster than they compile, and the newest wins; each
  arrival ends *loaded*, *queued* behind a running strategy, *refused* with the reason,
  or *superseded*, and ``~/execute`` waits for the newest one's outcome;
- :class:`RunControl`: the loaded strategy, the one queued behind a run, the run itself
  (:class:`~pff_ros.core.run.execution.StrategyRun`) and its state (``idle``, ``ready``,
  ``running``, ``done``, ``aborted``, ``failed``) with the message a client reads.
"""

from __future__ import annotations

from dataclasses import dataclass

from .execution import CompiledStrategy, ExecutionMonitor, RestartPolicy, StrategyRun

#: Arrivals whose outcome an ``~/execute`` request can still ask for.
KEPT_OUTCOMES = 64


class Intake:
    """Arrivals of strategies, numbered 1, 2, ...; the outcome of each once it compiled.

    Attributes
    ----------
    arrivals : int
        Strategies received.
    settled : int
        The newest arrival that compiled, was refused or superseded.
    """

    def __init__(self):
        self.arrivals = 0
        self.settled = 0
        self._outcomes = {}

    def arrive(self):
        """Number a new arrival."""
        self.arrivals += 1
        return self.arrivals

    def decide(self, arrival, result, device, running, superseded=False):
        """``(outcome, message)`` of arrival ``arrival`` whose compile gave ``result`` (a
        :class:`~pff_ros.core.run.execution.CompiledStrategy` or the exception that refused
        it) for ``device``; ``running``: a run is going; ``superseded``: a newer job
        replaced it before it started.  Outcomes: ``superseded``, ``refused``,
        ``queued`` (loaded when the run ends) or ``loaded``."""
        if superseded or arrival != self.arrivals:
            return "superseded", "a newer strategy arrived first"
        if isinstance(result, Exception):
            return "refused", str(result)
        if result.device is not device:
            return "superseded", "the device changed while it compiled"
        if running:  # a plan requested before this run must not abort it: it waits
            return "queued", "loaded when this run ends, or run at once by ~/execute"
        return "loaded", ""

    def record(self, arrival, outcome):
        """Keep ``outcome`` (``(kind, message)``) of ``arrival``, which is now settled."""
        self.settled = max(self.settled, arrival)
        self._outcomes[arrival] = outcome
        self._outcomes.pop(arrival - KEPT_OUTCOMES, None)

    def outcome(self, arrival):
        """The outcome of ``arrival``, or None while it is still compiling."""
        if self.settled < arrival:
            return None
        return self._outcomes.get(arrival, ("none", ""))


def execute_refusal(outcome, compile_wait_s, loaded, queued):
    """Why ``~/execute`` cannot run the newest strategy (None when it can): ``outcome`` of
    the newest arrival (None: still compiling after ``compile_wait_s``), whether a
    strategy is ``loaded`` or ``queued`` behind a run."""
    if outcome is None:
        return (f"the newest strategy is still compiling after {compile_wait_s:g} s; call "
                "~/execute again")
    if outcome[0] == "refused":
        return (f"the newest strategy was refused: {outcome[1]}; the previous one is not run "
                "in its place (publish it again to run it)")
    if not loaded and not queued:
        return "no strategy loaded (publish one on 'strategy' first)"
    return None


@dataclass
class LoadReport:
    """What loading a strategy says on ``/diagnostics``: the message, whether the device
    realises it exactly, and the key values."""

    message: str
    exact: bool
    values: dict


def load_report(compiled: CompiledStrategy, device_name):
    """The :class:`LoadReport` of ``compiled``: steps, simulated time, and which steps
    have a potential field or Lemma 4's guarantee."""
    strategy = compiled.strategy
    reports = compiled.analyses()
    without = [i + 1 for i, r in enumerate(reports) if not r.potential]
    lemma4 = [i + 1 for i, r in enumerate(reports) if r.lemma4]
    message = (f"loaded a {strategy.family} strategy: {len(strategy.steps)} steps, "
               f"{compiled.total:.2f} s simulated, for {device_name}")
    return LoadReport(message, compiled.exact, {
        "steps": len(strategy.steps),
        "exact": "yes" if compiled.exact else "approximated",
        "steps_without_potential": ",".join(map(str, without)) or "none",
        "steps_with_lemma4_guarantee": ",".join(map(str, lemma4)) or "none",
    })


class RunControl:
    """The loaded strategy, the one queued behind a run, and the run.

    Attributes
    ----------
    state, message : str
        What ``strategy/status`` says.
    loaded : CompiledStrategy or None
    queued : CompiledStrategy or None
        Arrived while running: loaded when the run ends, or run by the next execute.
    run : StrategyRun or None
        While running.
    checked : bool or None
        Whether the monitor checked the last run's end (None: not monitored).
    policy : RestartPolicy
    """

    def __init__(self, max_restarts=3):
        self.state, self.message = "idle", "waiting for a strategy"
        self.loaded = self.queued = self.run = None
        self.checked = None
        self.policy = RestartPolicy(max_restarts)
        self._heard = None  # steady time the array last reported poses, or the run began

    def heard_from_array(self, steady_now):
        """Poses arrived from the array at ``steady_now`` (s of steady time)."""
        self._heard = steady_now

    @property
    def last_heard(self):
        """Steady time (s) the array last reported poses, or the run began (None: never)."""
        return self._heard

    def array_gone(self, steady_now, timeout_s):
        """Why the run failed when the array has been silent for more than
        ``timeout_s`` seconds of steady time while running (None while it is heard, or
        when not watched: ``timeout_s`` 0)."""
        if not self.running or timeout_s <= 0 or self._heard is None:
            return None
        quiet = steady_now - self._heard
        if quiet <= timeout_s:
            return None
        return (f"run failed: the array is gone (no parts/poses for {quiet:.1f} s, "
                f"array_timeout {timeout_s:g} s)")

    def recompiled(self, device, nearest):
        """The loaded strategy compiled again for ``device`` (None when nothing is
        loaded); raises what compiling raises."""
        old = self.loaded
        if old is None:
            return None
        return CompiledStrategy(old.strategy, device, nearest, old.strategy_id)

    @property
    def running(self):
        return self.state == "running"

    def load(self, compiled, device_name):
        """Load ``compiled`` (ready to run); its :class:`LoadReport`."""
        report = load_report(compiled, device_name)
        self.loaded, self.state, self.message = compiled, "ready", report.message
        return report

    def start(self, now, monitor, device_name, steady_now=None):
        """Start a run of the queued strategy if there is one, else of the loaded one, at
        ``now`` (s), watched by the execution monitor if ``monitor``; the
        :class:`LoadReport` of a queued strategy loaded for it, else None.  The array is
        heard from at ``steady_now`` (s of steady time) on, if given."""
        report = None
        if steady_now is not None:
            self._heard = steady_now
        if self.queued is not None:  # the newest strategy waited behind a run: it runs now
            nxt, self.queued = self.queued, None
            self.run = None
            report = self.load(nxt, device_name)
        self.policy.reset()
        watch = ExecutionMonitor(self.loaded.strategy, self.policy) if monitor else None
        self.run = StrategyRun(self.loaded, watch)
        self.run.start(now)
        self.state, self.message, self.checked = "running", "executing", None
        return report

    def receive(self, outcome, result, device_name):
        """Act on the intake's ``outcome`` (:meth:`Intake.decide`) for a compiled
        ``result``: queue it behind the run, or load it.  The outcome to acknowledge, and
        the :class:`LoadReport` of a load (else None)."""
        if outcome[0] == "queued":
            self.queued = result
        elif outcome[0] == "loaded":
            report = self.load(result, device_name)
            return ("loaded", self.message), report
        return outcome, None

    def tick(self, now, observed):
        """The running strategy's :class:`~pff_ros.core.run.execution.RunTick` at
        ``now`` (s) given the ``observed`` poses; a monitor's restart says so in the
        status message."""
        tick = self.run.tick(now, observed)
        d = tick.decision
        if tick.kind == "restart" or (d is not None and d.action == "restart"):
            self.message = f"restarted by the monitor ({self.policy.used})"
        return tick

    def shift(self, seconds):
        """Time the node did not see counts as the running step's (a clock jump)."""
        if self.run is not None:
            self.run.shift(seconds)

    def stop(self, state, message):
        """End the run: ``done``, ``aborted`` or ``failed``, with ``message``."""
        self.state, self.message = state, message
        self.run = None

    def load_queued(self, device):
        """After a run: load the strategy that arrived during it, if it was compiled for
        ``device``; its :class:`LoadReport`, else None."""
        if self.queued is None:
            return None
        nxt, self.queued = self.queued, None
        return self.load(nxt, device.name) if nxt.device is device else None

    def finish(self, decision):
        """The message of a run that reached its end, and ``checked``: the monitor checks
        the end (``decision`` None: not monitored; action ``unknown``: it saw nothing to
        check against)."""
        self.checked = None if decision is None else decision.action != "unknown"
        text = "strategy complete; all actuators off"
        if self.checked is False:
            text += "; the result is unchecked (the monitor observed no poses)"
        return text
