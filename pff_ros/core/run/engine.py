"""The one way parts are run through a sequence of fields.

- :class:`Schedule`: what runs - for each step the field the device produces (a realised
  grid, a plate's vocabulary field, a duty cycle's frames, or the ideal field) and how
  long, from a strategy and a device;
- two engines: :func:`run_free` moves parts that never touch anything with the implicit
  integrator (:func:`~pff_ros.core.physics.dynamics.simulate`, a duty cycle frame by
  frame), :func:`run_contacts` moves :class:`~pff_ros.core.physics.contact.ContactWorld`
  s tick by tick (the tick rule :func:`~pff_ros.core.physics.contact.tick_count`);
- :class:`Recorder`: ``[t, x, y, theta]`` rows per part;
- one result per step, :class:`~pff_ros.core.physics.dynamics.SimulationResult`, with the
  contact engine's largest overlap and lost parts in it.

Verification, duration sizing, robustness, batch drops, the feeder, the CLI's runs and
pictures all run strategies through here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..devices import DeviceProfile, load_device
from ..devices.compiler import realise_exactly
from ..devices.duty import DutyCycle, run_frames
from ..geometry.part import Part
from ..geometry.workspace import Workspace
from ..physics.contact import TICK_TAUS, ContactWorld, advance_together, tick_count
from ..physics.dynamics import (
    DEFAULT_SETTLE,
    Dynamics,
    SettleRule,
    characteristic_time,
    simulate,
    split_over,
)
from ..physics.dynamics import SimulationResult as StepResult
from .strategy import Strategy


def step_starts(durations):
    """Start times of the steps and the end of the last: ``[0, d0, d0 + d1, ...]`` (s)."""
    return np.concatenate([[0.0], np.cumsum(np.asarray(durations, dtype=float))])


@dataclass(frozen=True)
class Schedule:
    """What a run applies, step after step.

    Attributes
    ----------
    fields : tuple of Field
        What the device produces in each step.
    durations : tuple of float or None
        Seconds of each step; None: until every part is at rest (contact runs).
    """

    fields: tuple
    durations: tuple

    def __post_init__(self):
        if len(self.fields) != len(self.durations):
            raise ValueError(f"{len(self.fields)} fields but {len(self.durations)} durations")

    @classmethod
    def of(cls, strategy: Strategy, device=None, fields=None) -> Schedule:
        """The strategy's steps as its device (or ``device``) realises them; ``fields``
        replaces the realised fields (e.g. faulty ones).  The ideal fields on the ideal
        device and on a device that is not a known profile.

        Raises
        ------
        NotRealisableError
            When the device cannot realise a step.
        """
        durations = tuple(s.duration for s in strategy.steps)
        if fields is None:
            fields = realised_fields(strategy, device)
        if fields is None:
            fields = [s.field for s in strategy.steps]
        return cls(tuple(fields), durations)

    def __len__(self):
        return len(self.fields)

    @property
    def starts(self):
        """Start times of the steps and the end of the last (s)."""
        return step_starts(self.durations)

    @property
    def total(self):
        """Seconds of the whole schedule."""
        return float(sum(self.durations))


def device_profile(strategy: Strategy, device=None):
    """``device`` or the strategy's profile as a :class:`DeviceProfile`; None when it
    names no known profile."""
    if isinstance(device, DeviceProfile):
        return device
    try:
        return load_device(device or strategy.device)
    except ValueError:
        return None


def realised_fields(strategy: Strategy, device=None):
    """What the strategy's device produces for each step: realised grids on arrays,
    vocabulary fields on plates; None on the ideal device or an unknown one (the ideal
    fields apply).

    Computed once per device and strategy: the strategy carries them
    (``Strategy.realised``) for as long as its steps are the same field objects, so
    verification, the main job and pictures of one plan realise its fields once.

    Raises
    ------
    NotRealisableError
        When the device cannot realise a step.
    """
    dev = device_profile(strategy, device)
    if dev is None or dev.realises_any_field:
        return None
    fields = tuple(s.field for s in strategy.steps)
    known = strategy.realised.get(id(dev))
    if known is not None and len(known[1]) == len(fields) and all(
            a is b for a, b in zip(known[1], fields)):
        return list(known[2])  # the strategy carries them: its steps are the same objects
    real = realise_exactly(dev, list(fields))[1]
    strategy.realised[id(dev)] = (dev, fields, tuple(real))  # dev kept: its id stays its
    return real


class Recorder:
    """``[t, x, y, theta]`` rows per part of one world over one step: at its start, every
    ``every``-th tick and at its last; theta unwrapped when ``unwrap`` (else the
    world's poses, theta in [0, 2 pi))."""

    def __init__(self, every=1, unwrap=False):
        self.every, self.unwrap = every, unwrap
        self.rows = []

    def _sample(self, world):
        poses = world.poses
        theta = world.angles() if self.unwrap else poses[:, 2]
        return np.column_stack([np.full(len(poses), world.time), poses[:, :2], theta])

    def start(self, world):
        self.rows = [[r] for r in self._sample(world)]

    def tick(self, world, k, last):
        if k % self.every == 0 or last:
            for rows, r in zip(self.rows, self._sample(world)):
                rows.append(r)

    def trajectories(self):
        return [np.vstack(r) for r in self.rows]


@dataclass
class _Rest:
    """When every part of a world has been at rest for a dwell: each part's last tick
    that moved it more than ``tol`` part radii (or radians)."""

    radius: float
    tol: float
    dwell: float
    t0: float
    prev: np.ndarray
    last_moved: np.ndarray

    @classmethod
    def start(cls, world, radius, tol, dwell):
        return cls(radius, tol, dwell, world.time, _state(world), np.zeros(len(world.bodies)))

    def tick(self, world):
        now = _state(world)
        moved = np.maximum(np.hypot(*(now[:, :2] - self.prev[:, :2]).T) / self.radius,
                           np.abs(now[:, 2] - self.prev[:, 2])) > self.tol
        self.last_moved[moved] = world.time - self.t0
        self.prev = now

    def resting(self, world, dwell=None):
        return (world.time - self.t0 - self.last_moved) >= (self.dwell if dwell is None
                                                            else dwell)


def _state(world):
    return np.column_stack([world.centroids(), world.angles()])


@dataclass(frozen=True)
class RestRule:
    """A step of unknown duration ends once every part has moved less than ``tol`` part
    radii (or radians) per tick for ``dwell_taus`` characteristic times, or after
    ``cap`` seconds (default ``cap_taus`` characteristic times)."""

    tol: float
    dwell_taus: float
    cap: float | None = None
    cap_taus: float = 1e4


class _Watch:
    """What a contact run keeps of one world: the largest overlap, the step's recording
    and its rest watch."""

    def __init__(self, world, check_every, record_every, unwrap):
        self.world, self.check_every = world, check_every
        self.record_every, self.unwrap = record_every, unwrap
        self.overlap = np.array(world.overlap() if check_every else (0.0, 0.0))
        self.rec = self.rest = None

    def start_step(self, rest: RestRule, t_char):
        w = self.world
        self.t0 = w.time
        if self.record_every:
            self.rec = Recorder(self.record_every, self.unwrap)
            self.rec.start(w)
        if rest is not None:
            self.rest = _Rest.start(w, w.parts[0].mass.radius, rest.tol, rest.dwell_taus * t_char)

    def tick(self, k, last):
        if self.check_every and (k % self.check_every == 0 or last):
            self.overlap = np.maximum(self.overlap, self.world.overlap())
        if self.rec is not None:
            self.rec.tick(self.world, k, last)
        if self.rest is not None:
            self.rest.tick(self.world)

    def resting(self):
        return self.rest.resting(self.world).all()

    def result(self, ticks, limit):
        w, x = self.world, self.rest
        settled = settle_times = None
        if x is not None:
            settled = x.resting(w, min(x.dwell, 0.5 * limit))
            settle_times = np.where(settled, x.last_moved, np.nan)
        measured = bool(self.check_every)
        return StepResult(
            w.poses, settled, settle_times, w.time - self.t0,
            self.rec.trajectories() if self.rec is not None else [], ticks, False,
            lost=w.lost.copy(), max_overlap=float(self.overlap[0]) if measured else None,
            max_overlap_m2=float(self.overlap[1]) if measured else None)


def run_contacts(worlds, schedule: Schedule, *, tau, together=False, taus=TICK_TAUS,
                 tick_s=None, check_every=None, record_every=None, unwrap=False,
                 rest: RestRule = None, before_tick=None, after_tick=None, progress=None):
    """Run contact worlds through a schedule, tick by tick: the contact engine.

    Parameters
    ----------
    worlds : list of ContactWorld
    schedule : Schedule
        A duty cycle runs its frames, from the start of its step, each frame in ticks of
        the tick rule (:class:`_StepTicks`).
    tau : callable
        ``tau(field)``: the characteristic time (s) the tick rule uses for a step.
    together : bool
        Worlds of one part type: the free motion of all their parts is one integrator
        call per tick (:func:`~pff_ros.core.physics.contact.advance_together`); else each
        world advances alone.
    taus : float
        Ticks of at most this many characteristic times.
    tick_s : float, optional
        Ticks of at most this many seconds instead.
    check_every : int, optional
        Measure the largest overlap at the start, every so many ticks of each step and
        at its last.
    record_every : int, optional
        Record ``[t, x, y, theta]`` rows every so many ticks (:class:`Recorder`).
    unwrap : bool
        Recorded theta unwrapped.
    rest : RestRule, optional
        How steps whose duration is None end; also gives each step's settle times.
    before_tick, after_tick : callable, optional
        ``f(k, t)`` around each tick (``t``: the time at the tick's start): parts that
        enter or leave (a feeder).
    progress : callable, optional
        ``progress(fraction)`` after each tick.

    Returns
    -------
    list of list of StepResult
        Per world, one result per step: final poses, lost parts, the largest overlap
        (``max_overlap``, ``max_overlap_m2``, so far in the run; None unless
        ``check_every``), trajectories when recorded, ticks in ``steps``, settle times
        with ``rest``.
    """
    worlds = list(worlds)
    watches = [_Watch(w, check_every, record_every, unwrap) for w in worlds]
    known = all(d is not None for d in schedule.durations)
    total, done = (schedule.total if known else 0.0), 0.0
    stepper, out = None, [[] for _ in worlds]
    for i, (fld, duration) in enumerate(zip(schedule.fields, schedule.durations)):
        t_char = tau(fld.average if isinstance(fld, DutyCycle) else fld)
        limit = duration if duration is not None else (rest.cap or rest.cap_taus * t_char)
        ticks = _StepTicks(fld, limit, t_char, taus, tick_s)
        for x in watches:
            x.start_step(rest, t_char)
        t0 = worlds[0].time if worlds else 0.0
        for k in range(ticks.count):
            h, f = ticks.length(k), ticks.field(k)
            if before_tick is not None:
                before_tick(k, t0 + k * ticks.h)
            if together:
                stepper = advance_together(worlds, f, h, stepper, invalidate=ticks.smooth)
            else:
                for w in worlds:
                    w.advance(f, h, invalidate=ticks.smooth)
            if after_tick is not None:
                after_tick(k, t0 + k * ticks.h)
            for x in watches:
                x.tick(k, k == ticks.count - 1)
            if progress is not None:
                progress((done + k * ticks.h + h) / total if known and total > 0
                         else (i + (k + 1) / ticks.count) / len(schedule))
            if duration is None and all(x.resting() for x in watches):
                break
        done += limit
        for j, x in enumerate(watches):
            out[j].append(x.result(k + 1, limit))
    return out


class _StepTicks:
    """The ticks of one step of a contact run: ``count`` ticks of the tick rule
    (:func:`~pff_ros.core.physics.contact.tick_count`, or of ``tick_s`` seconds) under
    one field; under a duty cycle, its frames one after the other from the step's start,
    each in as many ticks as the rule asks, so that no tick spans two frames."""

    def __init__(self, fld, limit, t_char, taus, tick_s):
        self.limit = limit
        self.frames = fld.frames if isinstance(fld, DutyCycle) else None
        span = fld.frame_s if self.frames else limit
        per = (tick_count(span, t_char, taus) if tick_s is None
               else max(1, int(math.ceil(span / tick_s))))
        self.h = span / per
        self.per_frame = per
        self.count = per if not self.frames else max(1, int(math.ceil(limit / self.h - 1e-9)))
        self._field = fld
        #: one field all step long (the integrator's Jacobians may be renewed when it
        #: changes); False for frames, whose changes keep them
        self.smooth = self.frames is None

    def length(self, k):
        """Seconds of tick ``k`` (the last may be shorter)."""
        return self.h if self.frames is None else min(self.h, self.limit - k * self.h)

    def field(self, k):
        """What the device produces during tick ``k``."""
        if self.frames is None:
            return self._field
        return self.frames[(k // self.per_frame) % len(self.frames)]


def advance_world(world, field, dt):
    """Advance one contact world ``dt`` seconds under ``field`` (None: nothing moves) by
    the tick rule, in ticks of at most ``TICK_TAUS`` characteristic times of its fastest
    part type: how a driver whose own period is longer (the simulated array ticks at up
    to 0.25 s) moves parts as the planner's contact runs predict.  A part pressed on a
    wall in ticks of 2.6 characteristic times rattles against it and can end in the
    wrong basin; in ticks of one it ended 0.1 mm off."""
    if field is None:
        world.advance(None, dt)
        return
    run_contacts([world], Schedule((field,), (dt,)), tau=fastest_part(world))


def fastest_part(world):
    """``tau(field)``: the characteristic time (s) of the world's fastest part type under
    ``field`` (infinite when nothing moves), the time a contact tick is measured in."""

    def tau(f):
        found = [characteristic_time(f, p, world.dynamics) for p in set(world.parts)]
        found = [t for t in found if math.isfinite(t)]
        return min(found) if found else math.inf

    return tau


#: A part counts as moving in a tick when it moved more than this many part radii (or
#: radians): 5e-3 radii per characteristic time at ``TICK_TAUS``.  Below it, what is left
#: is the contact solver's creep: a part pressed flat on a wall may slide along it at
#: about 2e-3 radii per characteristic time.
REST_TOL = 1e-3
#: A part is at rest once it has not moved for this many characteristic times.
REST_DWELL_TAUS = 2.0


def run_independent(part: Part, starts, fields, durations, workspace: Workspace,
                    boundary="wall", dynamics=Dynamics(), fences=(), cap=None, record=False,
                    progress=None):
    """Each start alone on its own copy of the device (rim and fences, no other part),
    through a strategy's steps with contacts: how verification and duration sizing run
    strategies that push parts against walls.

    Parameters
    ----------
    part : Part
    starts : array_like (P, 3)
    fields : list of Field
        What the device realises in each step.
    durations : list of float or None
        Seconds of each step; None: until every part has been at rest for
        ``REST_DWELL_TAUS`` characteristic times, or ``cap`` seconds.
    workspace, boundary, dynamics, fences
        The device (``DeviceProfile.workspace``, ``.boundary``, ``.dynamics``,
        ``.fences``).
    cap : float, optional
        Longest step of unknown duration (s); default 10,000 characteristic times.
    record : bool
        Keep every part's ``[t, x, y, theta]`` at every tick (theta unwrapped).
    progress : callable, optional
        ``progress(fraction)`` over the steps.

    Returns
    -------
    list of StepResult
        One per step: ``settle_times`` is the time into the step (s) at which each part
        last moved more than ``REST_TOL`` part radii (or radians) in a tick, NaN for a
        part still moving at the end (``settled`` False).
    """
    starts = np.atleast_2d(np.asarray(starts, dtype=float)).reshape(-1, 3)
    world = ContactWorld([part] * len(starts), starts, workspace, boundary, dynamics,
                         fences=fences, independent=True)
    return run_contacts(
        [world], Schedule(tuple(fields), tuple(durations)),
        tau=lambda f: characteristic_time(f, part, dynamics),
        record_every=1 if record else None, unwrap=True,
        rest=RestRule(REST_TOL, REST_DWELL_TAUS, cap), progress=progress,
    )[0]


def run_world(field, parts, poses, duration, workspace: Workspace, boundary="wall",
                    dynamics=Dynamics(), dt=None, record_every=None, check_every=10,
                    world=None, progress=None):
    """Run many parts with contacts under one field for ``duration`` seconds.

    Parameters
    ----------
    field : Field
    parts : list of Part
    poses : array_like (P, 3)
    duration : float
    workspace : Workspace
    boundary : {"wall", "open"}
    dynamics : Dynamics
    dt : float, optional
        Tick length (s); default ``TICK_TAUS`` characteristic times of the fastest part.
    record_every : int, optional
        Record poses every so many ticks.
    check_every : int
        Measure the largest overlap every so many ticks (and at the end).
    world : ContactWorld, optional
        Continue an existing world instead of building one (``parts``/``poses`` unused).
    progress : callable, optional
        ``progress(fraction)`` after each tick.

    Returns
    -------
    StepResult, ContactWorld
    """
    if world is None:
        world = ContactWorld(parts, poses, workspace, boundary, dynamics)

    res = run_contacts([world], Schedule((field,), (duration,)), tau=fastest_part(world),
                       tick_s=dt, check_every=check_every, record_every=record_every,
                       progress=progress)[0][0]
    return res, world


def run_free(schedule: Schedule, part: Part, starts, dynamics: Dynamics = Dynamics(),
             settle: SettleRule = DEFAULT_SETTLE, record=False, progress=None,
             stop_when_settled=None, workers=None):
    """Run free parts (no contact with anything) through a schedule: the free engine.
    Each step is one batched integrator run (:func:`~pff_ros.core.physics.dynamics.simulate`);
    a duty cycle runs its actual frames, not their average.  ``stop_when_settled`` as
    :func:`~pff_ros.core.physics.dynamics.simulate` (a field without a potential: False,
    the whole duration).  ``workers`` (:class:`~pff_ros.core.physics.dynamics.Workers`)
    runs consecutive runs of a large batch of starts through the whole schedule in its
    processes: the same results, bit for bit.

    Returns
    -------
    final : ndarray (P, 3)
    results : list of StepResult, one per step
    """
    poses = np.atleast_2d(np.asarray(starts, dtype=float))
    if split_over(workers, len(poses)):
        runs = workers.map_runs(_run_free_run, poses, (schedule, part, dynamics, settle,
                                                       record, stop_when_settled), progress)
        return _joined_runs(runs, len(schedule))
    results = []
    n = len(schedule)
    for i, (fld, duration) in enumerate(zip(schedule.fields, schedule.durations)):
        cb = None if progress is None else (lambda f, i=i: progress((i + f) / n))
        if isinstance(fld, DutyCycle):
            res = run_frames(fld, part, poses, duration, dynamics, record=record)
        else:
            res = simulate(fld, part, poses, duration, dynamics, settle, record=record,
                           progress=cb, stop_when_settled=stop_when_settled)
        results.append(res)
        poses = res.final
    return poses, results


def _run_free_run(starts, schedule, part, dynamics, settle, record, stop_when_settled):
    """One run of a split batch, in a worker process."""
    return run_free(schedule, part, starts, dynamics, settle, record=record,
                    stop_when_settled=stop_when_settled)


def _joined_runs(runs, n_steps):
    """``run_free``'s ``(final, results)`` of consecutive runs of starts, as one."""
    final = np.concatenate([r[0] for r in runs])
    return final, [StepResult.joined([r[1][i] for r in runs]) for i in range(n_steps)]
