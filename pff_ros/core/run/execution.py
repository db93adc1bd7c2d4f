"""Running a strategy: simulation step after step, the compiled and timed form a field
compiler streams, the execution monitor's decisions with its restart policy, and the
run report.  Nothing here needs the planner or ROS."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..devices import DeviceProfile
from ..devices.compiler import NotRealisableError, compile_field, morph_refusal
from ..devices.duty import DutyCycle
from ..geometry.part import display_degrees
from ..geometry.workspace import Workspace
from ..physics.dynamics import DEFAULT_SETTLE, SettleRule
from .engine import Schedule, device_profile, run_free, run_independent, step_starts
from .strategy import Strategy

#: The ideal device's workspace (2 cm x 2 cm), for strategies whose device is unknown here.
IDEAL_WORKSPACE = Workspace()


def strategy_workspace(strategy: Strategy, device=None) -> Workspace:
    """The active area a strategy runs on: its device's (or ``device``'s) workspace, the
    ideal 2 cm x 2 cm when the device is not a known profile."""
    dev = device_profile(strategy, device)
    return IDEAL_WORKSPACE if dev is None else dev.workspace


def walled_device(strategy: Strategy, device=None, contacts="pushes"):
    """The strategy's device when running it needs contacts with walls, else None.

    ``contacts="pushes"``: when the strategy pushes the part against a rim or fence;
    ``"walls"``: whenever the device has a rim or fences (verification: a part that
    starts beside the rim meets it under any field)."""
    from ..physics.pushing import has_walls, strategy_pushes

    dev = device_profile(strategy, device)
    if dev is None:
        return None
    if contacts == "walls":
        return dev if has_walls(dev) else None
    return dev if strategy_pushes(strategy, dev) else None


def execute(
    strategy: Strategy,
    start_poses,
    fields=None,
    settle: SettleRule = DEFAULT_SETTLE,
    record=False,
    progress=None,
    device=None,
    contacts="pushes",
    workers=None,
):
    """Simulate a strategy from many start poses, step after step.

    A strategy that pushes the part against walls (a constant-field step on a device
    with a rim or fences) runs with contacts, each start alone on its copy of the device
    (:func:`~pff_ros.core.run.engine.run_independent`), a duty cycle frame by frame; any
    other runs the single-part dynamics.

    Parameters
    ----------
    strategy : Strategy
    start_poses : array_like (P, 3)
    fields : list of Field, optional
        Fields to apply instead of the ideal ones (e.g. a device's realised grids).
    settle : SettleRule
    record : bool
    progress : callable, optional
        ``progress(fraction)`` over the whole strategy.
    device : str or DeviceProfile, optional
        The device whose walls apply (default the strategy's).
    contacts : {"pushes", "walls"}
        When to run with contacts: for push strategies only, or on every device with
        walls (:func:`walled_device`).
    workers : Workers, optional
        Processes to split a large batch of free parts over (the same results).

    Returns
    -------
    final : ndarray (P, 3)
    results : list of SimulationResult, one per step
    """
    poses = np.atleast_2d(np.asarray(start_poses, dtype=float))
    durations = tuple(s.duration for s in strategy.steps)
    schedule = Schedule(tuple(s.field for s in strategy.steps) if fields is None
                        else tuple(fields), durations)
    walled = walled_device(strategy, device, contacts)
    if walled is not None:
        results = run_independent(
            strategy.part, poses, schedule.fields, durations, walled.workspace,
            walled.boundary, strategy.dynamics, walled.fences, record=record,
            progress=progress)
        return results[-1].final, results
    return run_free(schedule, strategy.part, poses, strategy.dynamics, settle, record=record,
                    progress=progress, workers=workers)


class CompiledStrategy:
    """A strategy with every step compiled for one device, and its timing: morph steps
    compile their end fields and are interpolated at run time.

    Raises
    ------
    NotRealisableError
        Naming the step the device cannot realise (or whose morph it cannot stream).
    """

    def __init__(self, strategy: Strategy, device: DeviceProfile, nearest=False,
                 strategy_id=None):
        self.strategy = strategy
        self.device = device
        self.nearest = nearest
        #: the id of the message it came in (:func:`~pff_ros.core.run.strategy.strategy_id`)
        self.strategy_id = strategy_id
        self.steps = []
        for i, step in enumerate(strategy.steps):
            try:
                if step.field.time_varying:
                    reason = morph_refusal(device)
                    if reason and not nearest:
                        raise NotRealisableError(reason)
                    ends = (
                        compile_field(step.field.start, device, nearest=nearest),
                        compile_field(step.field.end, device, nearest=nearest),
                    )
                    self.steps.append(("morph", ends))
                else:
                    self.steps.append(
                        ("static", compile_field(step.field, device, nearest=nearest))
                    )
            except NotRealisableError as exc:
                raise NotRealisableError(f"step {i + 1}: {exc}") from None
            kind, c = self.steps[-1]
            for comp in c if kind == "morph" else (c,):
                if comp.command is not None and not np.all(np.isfinite(comp.command)):
                    raise ValueError(
                        f"step {i + 1}: the field compiles to non-finite actuator commands "
                        "(numbers too large for the device?)"
                    )
        self.starts = step_starts([s.duration for s in strategy.steps])

    @property
    def total(self):
        """Length of the whole strategy (s)."""
        return float(self.starts[-1])

    @property
    def exact(self):
        """Every static step realised exactly (the decomposition; grids stay discrete)."""
        return all(c.exact for kind, c in self.steps if kind == "static")

    def step_at(self, t):
        """Index of the step running ``t`` seconds after the start (len(steps) when done)."""
        return int(np.searchsorted(self.starts, t, side="right") - 1)

    def time_left(self, t, i):
        """``(step_time_left, total_time_left)`` at ``t`` s into the run, in step ``i``."""
        return max(0.0, float(self.starts[i + 1] - t)), max(0.0, self.total - t)

    def command(self, i, t):
        """Command tensor and realised field of step ``i`` at time ``t`` into the run."""
        kind, c = self.steps[i]
        if kind == "static" and isinstance(c.realised, DutyCycle):
            # the frame due now; the array applies the frames as they come, at the rate
            # the compiler sends them (duty_frame_s)
            return c.command[c.realised.frame_at(t - self.starts[i])], c.realised
        if kind == "static":
            return c.command, c.realised
        s = (t - self.starts[i]) / self.strategy.steps[i].duration
        compiled = compile_field(
            self.strategy.steps[i].field, self.device, s=float(np.clip(s, 0, 1)), nearest=True
        )
        return compiled.command, compiled.realised

    def duty_frame_s(self, i):
        """Frame length (s) of step ``i`` when the device plays it as a duty cycle (the
        compiler must then send a command every frame), else None."""
        kind, c = self.steps[i]
        return c.realised.frame_s if kind == "static" and isinstance(c.realised, DutyCycle) \
            else None

    def analyses(self):
        """The field analysis (potential, Lemma 4) of what the device realises, per static step."""
        radius = self.strategy.part.mass.radius
        return [c.analyse(radius) for kind, c in self.steps if kind == "static"]


class RestartPolicy:
    """At most ``limit`` restarts of one execution.  The count starts again at a new
    execution, after a success and after giving up."""

    def __init__(self, limit=3):
        self.limit = int(limit)
        self.used = 0

    def reset(self):
        self.used = 0

    def take(self):
        """True (and one restart used) while restarts are left; False resets the count."""
        if self.used >= self.limit:
            self.reset()
            return False
        self.used += 1
        return True


@dataclass
class MonitorDecision:
    """What the monitor concluded: ``action`` is ``continue`` (nothing to do), ``success``,
    ``restart``, ``give_up`` or ``unknown`` (nothing observed to check); ``level`` is
    ``ok``, ``warn`` or ``error``; ``bad`` lists the parts outside the prediction."""

    action: str
    level: str
    message: str
    bad: tuple = ()


class ExecutionMonitor:
    """Checks observed poses (a camera's ``parts/poses``) against a strategy: after each
    step, the orientations the plan expects then (``metadata.step_orientations``); at the
    end, the predicted poses.  Sensorless strategies work from any start, so a restart is
    always safe; :class:`RestartPolicy` bounds them."""

    def __init__(self, strategy: Strategy, policy: RestartPolicy):
        self.strategy = strategy
        self.policy = policy

    @staticmethod
    def _usable(observed):
        return observed is not None and len(observed) > 0

    def _restart_or_give_up(self, where, bad, detail=""):
        used_before = self.policy.used
        if self.policy.take():
            return MonitorDecision(
                "restart",
                "warn",
                f"monitor: {where}part(s) {bad} are outside the predicted "
                f"equilibrium set{detail}; restarting the strategy "
                f"({self.policy.used}/{self.policy.limit})",
                tuple(bad),
            )
        return MonitorDecision(
            "give_up",
            "error",
            f"monitor: {where}part(s) {bad} are outside the predicted "
            f"equilibrium set after {used_before} restarts; giving up",
            tuple(bad),
        )

    def after_step(self, i, observed):
        """Decision at the end of step ``i`` (0-based) from the observed poses (P, 3)."""
        expected = self.strategy.report.step_orientations
        pred = self.strategy.predicted
        if not expected or i >= len(expected) or pred is None or not self._usable(observed):
            return MonitorDecision("continue", "ok", "")
        period = 2.0 * math.pi / pred.symmetry_order
        theta = np.asarray(observed, dtype=float)[:, 2]
        exp = np.asarray(expected[i], dtype=float)
        gap = np.abs(np.remainder(theta[:, None] - exp[None, :] + period / 2, period) - period / 2)
        ok = (
            np.isfinite(theta) & (gap.min(axis=1) <= 2.0 * pred.angle_tol)
            if exp.size
            else np.zeros(len(theta), bool)
        )
        bad = np.flatnonzero(~ok).tolist()
        if not bad:
            return MonitorDecision("continue", "ok", "")
        return self._restart_or_give_up(f"after step {i + 1} ", bad)

    def at_end(self, observed):
        """Decision at the end of the strategy from the observed poses (P, 3)."""
        pred = self.strategy.predicted
        if pred is None or not self._usable(observed):
            return MonitorDecision(
                "unknown",
                "warn",
                "monitor: no poses observed or no prediction; cannot check the result",
            )
        obs = np.asarray(observed, dtype=float)
        ok = pred.within(self.strategy.part, obs) & np.all(np.isfinite(obs), axis=1)
        if ok.all():
            used = self.policy.used
            self.policy.reset()
            return MonitorDecision(
                "success",
                "ok",
                f"monitor: every part at the predicted pose (restarts used: {used})",
            )
        dpos, dang = pred.errors(self.strategy.part, obs)
        detail = (
            f" (worst {np.nanmax(dpos) * 1e3:.3f} mm, {math.degrees(np.nanmax(dang)):.2f} deg)"
            if np.isfinite(dpos).any()
            else " (poses not finite)"
        )
        return self._restart_or_give_up("", np.flatnonzero(~ok).tolist(), detail)


@dataclass
class RunTick:
    """What a field compiler does at one tick of :class:`StrategyRun`.

    ``kind`` is ``step`` (send ``command`` for step ``step``; ``new_step`` when it just
    began, ``boundary_in`` seconds before it ends), ``restart`` (the monitor restarted the
    run: send step 0 next) or ``done`` (all actuators off).  ``decision`` is the
    monitor's, when it checked at this tick."""

    kind: str
    step: int | None = None
    t: float = 0.0
    command: object = None
    realised: object = None
    new_step: bool = False
    boundary_in: float = 0.0
    decision: MonitorDecision | None = None


class StrategyRun:
    """One execution of a compiled strategy in time: which step runs at a given clock
    reading, the monitor's checks at each step boundary and at the end, and restarts.

    Parameters
    ----------
    compiled : CompiledStrategy
    monitor : ExecutionMonitor, optional
        Without one, nothing is checked and the run never restarts.
    """

    def __init__(self, compiled: CompiledStrategy, monitor: ExecutionMonitor | None = None):
        self.compiled = compiled
        self.monitor = monitor
        self.t0 = None
        self.current = None
        self.ended = False

    def start(self, now):
        """Begin (or begin again) at clock reading ``now`` (s)."""
        self.t0 = float(now)
        self.current = None
        self.ended = False

    def shift(self, seconds):
        """Move the rest of the schedule ``seconds`` later: time the caller did not see
        (its clock jumped) counts as the running step's, which may lengthen it and never
        shortens it."""
        if self.t0 is not None and seconds > 0:
            self.t0 += float(seconds)

    def _step_now(self, t):
        """``(step, t)``: the step to run at ``t`` s into the run (len(steps): the end),
        and ``t`` on the schedule shifted so that the step begins no earlier than now.

        A step ends once its duration has passed since it began; the next begins at the
        tick that sees it, never skipped, and a tick that comes late shifts the rest of
        the schedule by its lateness.  Each step is sized to bring the part to rest, so a
        late switch may lengthen a step but never shortens the next (under load a node's
        timer fired late and ran a step for a fraction of its duration).  A clock that
        went back (a reset simulation) starts the current step's time again."""
        c = self.compiled
        due = c.step_at(t)
        if self.ended:
            return len(c.steps), t
        if self.current is None:
            i = 0
        elif due > self.current:
            i = self.current + 1
        elif due < self.current:
            i = self.current
        else:
            return due, t
        late = t - float(c.starts[i])
        if late > 0 or i == self.current:
            self.t0 += late
            t = float(c.starts[i])
        return i, t

    def tick(self, now, observed=None) -> RunTick:
        """What to do at clock reading ``now`` (s), given the latest observed poses."""
        c = self.compiled
        i, t = self._step_now(float(now) - self.t0)
        n = len(c.steps)
        decision = None
        if self.monitor is not None and self.current is not None and i != self.current and i < n:
            decision = self.monitor.after_step(self.current, observed)
            if decision.action == "restart":
                self.start(now)
                t, i = 0.0, 0
        if i >= n:
            self.current, self.ended = None, True
            if self.monitor is not None:
                decision = self.monitor.at_end(observed)
                if decision.action == "restart":
                    self.start(now)
                    return RunTick("restart", t=t, decision=decision)
            return RunTick("done", t=t, decision=decision)
        command, realised = c.command(i, t)
        new = i != self.current
        self.current = i
        return RunTick("step", i, t, command, realised, new, float(c.starts[i + 1] - t), decision)


def status_record(state, message, device_name, compiled: CompiledStrategy | None = None, t=None,
                  step=None, checked=None):
    """The ``strategy/status`` JSON object (msg_docs/nodes.md): state, step, steps, time
    left in the step and in the strategy (s; None when not running), message, device,
    family, the strategy's id, and ``checked``: whether the monitor checked the end of the
    last run against the prediction (None: no monitor; False: it observed nothing)."""
    st = {"state": state, "step": step, "steps": len(compiled.steps) if compiled else 0,
          "step_time_left": None, "total_time_left": None, "message": message,
          "device": device_name, "family": compiled.strategy.family if compiled else None,
          "strategy_id": compiled.strategy_id if compiled else None, "checked": checked}
    if compiled is not None and t is not None and step is not None:
        st["step_time_left"], st["total_time_left"] = compiled.time_left(t, step)
    return st


def run_report(strategy: Strategy, starts, final, title):
    """The text report of a run, as ``pff demo``, ``pff_bringup`` and ``pff simulate``
    print it, and the per-part success flags.

    Returns
    -------
    text : str
    ok : ndarray (P,) of bool
        Each part within the prediction's tolerances (all True without a prediction).
    """
    starts, final = np.atleast_2d(starts), np.atleast_2d(final)
    pred = strategy.predicted
    lines = [title]
    if pred is not None:
        dpos, dang = pred.errors(strategy.part, final)
        ok = pred.within(strategy.part, final)
        places = strategy.report.places
        word = "slot" if strategy.family == "row_packing" else "cell"
        outcome = pred.describe() if places is None else f"{len(pred.poses)} poses, one per {word}"
        lines.append(f"predicted final: {outcome}")
        if places:
            lines.append(
                f"  one predicted pose in each of {places} {word}s; a part counts when it ends at "
                "one"
            )
        for pose in [] if places else pred.poses:
            lines.append(
                f"  predicted pose: x {pose[0] * 1e3:+.4f} mm  y {pose[1] * 1e3:+.4f} mm  "
                f"theta {display_degrees(pose[2]):8.3f} deg (mod {360 / pred.symmetry_order:g})"
            )
    else:
        dpos = dang = np.full(len(final), np.nan)
        ok = np.ones(len(final), dtype=bool)
        outcome = None
    for s, f, e, a, good in zip(starts, final, dpos, dang, ok):
        line = (
            f"  start ({s[0] * 1e3:+7.3f}, {s[1] * 1e3:+7.3f}) mm "
            f"{display_degrees(s[2]):7.1f} deg -> "
            f"({f[0] * 1e3:+.4f}, {f[1] * 1e3:+.4f}) mm {display_degrees(f[2]):8.3f} deg"
        )
        if pred is not None:
            line += (
                f"   error {e * 1e3:.4f} mm / {math.degrees(a):.3f} deg  "
                f"{'reached' if good else 'MISSED'}"
            )
        lines.append(line)
    if pred is not None:
        n_ok = int(ok.sum())
        verdict = (
            f"{n_ok}/{len(ok)} parts reached the prediction ({outcome})"
            if outcome != "one pose"
            else f"{n_ok}/{len(ok)} parts reached the predicted pose"
        )
        lines.append("result: " + verdict)
    return "\n".join(lines), ok
