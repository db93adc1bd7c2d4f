"""Monte Carlo robustness of a strategy under uncertainty and faults (§7 "Uncertainty").

Runs come in groups: each group draws one perturbation (a part with jittered vertices,
field strength and direction errors per step, dead and stuck actuators, lost commands)
and simulates a batch of random starts through it, so that the batch simulation stays
vectorised.  The report gives the success probability with a 95 % Wilson interval and
the worst final errors.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from dataclasses import field as dc_field

import numpy as np

from ..devices import ArrayDevice
from ..fields.fields import Field, Wrench
from ..geometry.part import Part
from ..physics.dynamics import ANALYSIS_SETTLE
from .engine import Schedule, run_free


@dataclass(frozen=True)
class Uncertainty:
    """What may differ between the plan and the device.

    Attributes
    ----------
    vertex_tol : float
        Each vertex coordinate off by up to this much (m, uniform).
    magnitude_error : float
        Relative standard deviation of each step's field strength.
    direction_error : float
        Standard deviation (rad) of each step's field rotation about the device centre.
    dead_fraction, stuck_fraction : float
        Fractions of actuators that never fire / always fire (arrays).
    command_loss : float
        Probability that a command message is lost; a lost step change waits for the next
        heartbeat (``heartbeat`` seconds), the previous field acting meanwhile.
    heartbeat : float
        Command repetition period (s).
    """

    vertex_tol: float = 0.0
    magnitude_error: float = 0.0
    direction_error: float = 0.0
    dead_fraction: float = 0.0
    stuck_fraction: float = 0.0
    command_loss: float = 0.0
    heartbeat: float = 0.5


@dataclass
class RobustnessReport:
    runs: int
    successes: int
    ci_low: float
    ci_high: float
    worst_position_error: float
    worst_angle_error: float
    uncertainty: Uncertainty = dc_field(default_factory=Uncertainty)

    @property
    def success_probability(self):
        return self.successes / self.runs if self.runs else 0.0

    def to_json(self):
        return {
            "runs": self.runs,
            "successes": self.successes,
            "success_probability": self.success_probability,
            "ci95": [self.ci_low, self.ci_high],
            "worst_position_error": self.worst_position_error,
            "worst_angle_error": self.worst_angle_error,
            "uncertainty": asdict(self.uncertainty),
        }


def wilson_interval(successes, n, z=1.96):
    """95 % Wilson score interval of a binomial proportion."""
    if n == 0:
        return 0.0, 1.0
    p = successes / n
    denom = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return max(0.0, centre - half), min(1.0, centre + half)


class RotatedField(Field):
    """``field`` rotated by ``angle`` about ``centre`` (a direction error of the device);
    lifts exactly through the rotated pose."""

    type_name = "rotated"

    def __init__(self, field: Field, angle, centre):
        self.field, self.angle, self.centre = field, float(angle), np.asarray(centre, dtype=float)
        self.has_potential, self.time_varying = field.has_potential, field.time_varying
        c, s = math.cos(angle), math.sin(angle)
        self.rot = np.array([[c, -s], [s, c]])

    def __call__(self, points, s=None):
        p = np.asarray(points, dtype=float)
        back = (p - self.centre) @ self.rot + self.centre  # R^T (p - c) + c
        return self.field(back, s) @ self.rot.T

    def lift(self, part, poses, s=None):
        poses = np.atleast_2d(poses)
        back = poses.copy()
        back[:, :2] = (poses[:, :2] - self.centre) @ self.rot + self.centre
        back[:, 2] = poses[:, 2] - self.angle
        w = self.field.lift(part, back, s)
        return Wrench(w.force @ self.rot.T, w.moment, w.error)

    def magnitude_scale(self, part):
        return self.field.magnitude_scale(part)

    def to_json(self):
        raise TypeError("a rotated field is a perturbation model, not part of the strategy schema")


def jitter_part(part: Part, tol, rng, attempts=20):
    """The part with every vertex moved by up to ``tol`` per coordinate (a valid one)."""
    if tol <= 0:
        return part
    for _ in range(attempts):
        pads = []
        for poly in part.pads:
            rings = [np.asarray(poly.exterior.coords)[:-1]] + [
                np.asarray(h.coords)[:-1] for h in poly.interiors
            ]
            pads.append([r + rng.uniform(-tol, tol, r.shape) for r in rings])
        try:
            return Part(pads, name=part.name)
        except ValueError:
            continue
    return part


def _faulty_fields(strategy, fields, device, unc, rng):
    """Realised fields of one group: strength and direction errors; actuator faults."""
    from ..devices.compiler import compile_field, realised_from_command

    centre = device.workspace.centre if device is not None else np.zeros(2)
    out = []
    for step in strategy.steps:
        f = step.field
        scale = (
            max(0.05, 1.0 + unc.magnitude_error * rng.standard_normal())
            if unc.magnitude_error
            else 1.0
        )
        angle = unc.direction_error * rng.standard_normal() if unc.direction_error else 0.0
        g = scale * f if scale != 1.0 else f
        if angle:
            g = RotatedField(g, angle, centre)
        if isinstance(device, ArrayDevice):  # faults per actuator
            c = compile_field(f, device, nearest=True)
            cmd = np.array(c.command, dtype=float)
            if unc.dead_fraction or unc.stuck_fraction:
                u = rng.random(cmd.shape)
                cmd[u < unc.dead_fraction] = 0.0
                cmd[(u >= unc.dead_fraction) & (u < unc.dead_fraction + unc.stuck_fraction)] = 1.0
            grid = realised_from_command(device, cmd)
            grid = getattr(grid, "average", grid)  # a duty cycle: its time average
            g = scale * grid if scale != 1.0 else grid
            if angle:
                g = RotatedField(g, angle, centre)
        out.append(g)
    return out


def _run_group(strategy, unc, device, ws, n, seed_seq, settle):
    """One perturbation draw and ``n`` runs under it, from its own seed: the result does
    not depend on which process runs it.  Returns (successes, worst_pos, worst_ang)."""
    rng = np.random.default_rng(seed_seq)
    part = jitter_part(strategy.part, unc.vertex_tol, rng)
    fields = _faulty_fields(strategy, None, device, unc, rng)
    poses = ws.random_starts(part, n, rng)
    run, durations, previous = [], [], None
    for step, f in zip(strategy.steps, fields):
        delay = 0.0
        if unc.command_loss:  # lost commands: the previous field runs on until one arrives
            while rng.random() < unc.command_loss and delay < step.duration:
                delay += unc.heartbeat
        delay = min(delay, step.duration)
        if delay > 0 and previous is not None:
            run.append(previous)
            durations.append(delay)
        run.append(f)
        durations.append(step.duration - delay)
        previous = f
    poses, _ = run_free(Schedule(tuple(run), tuple(durations)), part, poses,
                        strategy.dynamics, settle)
    dpos, dang = strategy.predicted.errors(part, poses)
    good = strategy.predicted.within(part, poses)
    return int(good.sum()), float(dpos.max()), float(dang.max())


def monte_carlo(
    strategy,
    uncertainty: Uncertainty = Uncertainty(),
    runs=1000,
    groups=50,
    seed=0,
    device=None,
    settle=ANALYSIS_SETTLE,
    progress=None,
    executor=None,
) -> RobustnessReport:
    """Success probability of ``strategy`` under ``uncertainty`` over ``runs`` simulated
    executions (random starts over the device area), in ``groups`` perturbation draws.

    Each group draws from its own child of ``numpy.random.SeedSequence(seed)`` (``spawn``),
    so the result for a seed is the same in this process or on any number of workers
    (``executor``: a ``concurrent.futures``-style executor, e.g. from
    :func:`~pff_ros.core.scale.distributed.work_executor`)."""
    from ..devices import load_device
    from .execution import strategy_workspace

    if strategy.predicted is None:
        raise ValueError("monte_carlo: the strategy has no prediction to check against")
    if device is None:
        try:
            device = load_device(strategy.device)
        except ValueError:
            device = None
    ws = strategy_workspace(strategy, device)
    if device is not None and device.realises_any_field:
        device = None
    per = max(1, runs // groups)
    sizes = [per if g < groups - 1 else runs - per * (groups - 1) for g in range(groups)]
    sizes = [n for n in sizes if n > 0]
    seeds = np.random.SeedSequence(seed).spawn(len(sizes))
    args = [(strategy, uncertainty, device, ws, n, sq, settle) for n, sq in zip(sizes, seeds)]
    if executor is None:
        jobs = (_run_group(*a) for a in args)
    else:
        futures = [executor.submit(_run_group, *a) for a in args]
        jobs = (f.result() for f in futures)
    ok_count, worst_pos, worst_ang = 0, 0.0, 0.0
    for g, (good, wp, wa) in enumerate(jobs):
        ok_count += good
        worst_pos, worst_ang = max(worst_pos, wp), max(worst_ang, wa)
        if progress is not None:
            progress((g + 1) / len(args))
    total = sum(sizes)
    lo, hi = wilson_interval(ok_count, total)
    return RobustnessReport(total, ok_count, lo, hi, worst_pos, worst_ang, uncertainty)


def robustness_curve(
    strategy, name, values, base=Uncertainty(), runs=200, groups=20, seed=0, device=None
):
    """Success probability as one tolerance of ``base`` sweeps ``values``."""
    from dataclasses import replace

    return [
        (v, monte_carlo(strategy, replace(base, **{name: v}), runs, groups, seed, device))
        for v in values
    ]


def harden(
    strategy,
    uncertainty,
    target=0.95,
    runs=200,
    groups=20,
    seed=0,
    device=None,
    factor=1.5,
    rounds=4,
):
    """Lengthen every step (x ``factor`` per round) until the Monte Carlo success
    probability reaches ``target``; returns ``(strategy, report)`` (the last tried)."""
    import copy

    from .strategy import Step

    current = strategy
    report = monte_carlo(current, uncertainty, runs, groups, seed, device)
    for _ in range(rounds):
        if report.success_probability >= target:
            break
        current = copy.copy(current)
        current.steps = [Step(s.field, s.duration * factor) for s in current.steps]
        report = monte_carlo(current, uncertainty, runs, groups, seed, device)
    return current, report
