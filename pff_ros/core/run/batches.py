"""Running batches of parts with contacts (§1, §7 "massively parallel"): seeded drops on
a trap array, each part's outcome (singulated and oriented, jammed, left between cells),
and a continuous stream of parts through a feeder lane.  What the runs need of the plans
(:class:`BatchPlan`, :class:`FeederPlan`) is here; how they are made is in
:mod:`pff_ros.core.planning.batch`."""

from __future__ import annotations

import math
from dataclasses import dataclass
from dataclasses import field as dc_field

import numpy as np

from ..devices import ArrayDevice, DeviceProfile, load_device
from ..devices.compiler import NotRealisableError, realise_exactly, single_command
from ..fields.layouts import Tiled, Zoned
from ..geometry.part import Part
from ..geometry.workspace import Workspace
from ..physics.contact import ContactWorld, random_drop
from ..physics.dynamics import characteristic_time
from .engine import Schedule, run_contacts
from .strategy import Strategy


@dataclass
class TrapArray:
    """Cells of whole pixels tiling the device, each a sink (a coarse radial field about
    its centre, Claim 1) that holds one part; between two cells the fields point apart,
    a separating line no part rests on.

    Attributes
    ----------
    field : Tiled
    cell_pixels : int
        Pixels per cell side.
    """

    field: Tiled
    cell_pixels: int

    @property
    def cells(self):
        return self.field.rows * self.field.cols

    @property
    def centres(self):
        return self.field.centres()

    def describe(self):
        sx, sy = self.field.cell * 1e3
        return (
            f"{self.cells} cells ({self.field.rows} x {self.field.cols} of {sx:.3g} mm x "
            f"{sy:.3g} mm, "
            f"{self.cell_pixels} x {self.cell_pixels} pixels)"
        )


@dataclass
class BatchPlan:
    """A batch strategy and what it was made of.

    Attributes
    ----------
    strategy : Strategy
        ``family: batch``: the trap step, then every step of the single-part strategy
        tiled over the cells; ``predicted.poses`` lists one pose per cell.
    trap : TrapArray
    single : Strategy
        The single-part orienting strategy realised in each cell.
    realised : list of Field
        What the device produces for each step.
    roles : list of str
        What each step does, when the plan was made here (not read back from JSON):
        ``trap``, ``singulation``, ``turn``, ``orienting``.
    """

    strategy: Strategy
    trap: TrapArray
    single: Strategy
    realised: list
    notes: list = dc_field(default_factory=list)

    capacity: int | None = None
    roles: list = dc_field(default_factory=list)

    @property
    def cells(self):
        return self.trap.cells

    #: What a batch layout calls the places that hold one part each.
    places = cells


#: A feeder's tick (characteristic times): half a drop's.
FEED_TICK_TAUS = 0.1


def batch_plan_from_strategy(strategy: Strategy, device=None) -> BatchPlan:
    """The :class:`BatchPlan` of a ``family: batch`` strategy read back from JSON (its
    first step is the trap array; the capacity is not re-measured), on ``device`` (default:
    the profile the strategy names)."""
    if strategy.family != "batch" or not isinstance(strategy.steps[0].field, Tiled):
        raise ValueError("not a batch strategy: its first step must be a tiled trap field")
    dev = device if isinstance(device, DeviceProfile) else load_device(strategy.device)
    trap_field = strategy.steps[0].field
    k = int(round(float(trap_field.cell[0] / dev.pitch[0]))) if isinstance(dev, ArrayDevice) else 0
    try:
        _, realised = realise_exactly(single_command(dev), [s.field for s in strategy.steps])
    except NotRealisableError as exc:
        raise ValueError(f"{dev.name} cannot realise the batch strategy: {exc}") from None
    cap = strategy.report.capacity
    return BatchPlan(
        strategy,
        TrapArray(trap_field, k),
        strategy,
        realised,
        list(strategy.metadata.get("notes", [])),
        cap if isinstance(cap, int) else None,
    )


@dataclass
class BatchOutcome:
    """What a batch run did, part by part.

    Attributes
    ----------
    starts, final : ndarray (N, 3)
    oriented : ndarray (N,) of bool
        Within the strategy's tolerance of one of its predicted poses.
    cell : ndarray (N,) of int
        Cell holding the part's centroid (-1: outside every cell).
    jammed : ndarray (N,) of bool
        Shares its cell with another part.
    between : ndarray (N,) of bool
        Neither oriented nor jammed: left between cells (or lost).
    lost : ndarray (N,) of bool
    max_overlap : float
        Largest overlap over the smaller part's area during the run.
    max_overlap_m2 : float
    trajectories : list of list of ndarray
        Per step, per part ``[t, x, y, theta]`` rows, when recorded.
    """

    starts: np.ndarray
    final: np.ndarray
    oriented: np.ndarray
    cell: np.ndarray
    jammed: np.ndarray
    between: np.ndarray
    lost: np.ndarray
    max_overlap: float
    max_overlap_m2: float
    trajectories: list

    @property
    def success_fraction(self):
        return float(self.oriented.mean()) if len(self.oriented) else 1.0

    def summary(self):
        n = len(self.oriented)
        return (
            f"{int(self.oriented.sum())}/{n} parts singulated and oriented, "
            f"{int(self.jammed.sum())} jammed "
            f"(sharing a cell), {int(self.between.sum())} left between cells or lost; largest "
            "overlap "
            f"{100 * self.max_overlap:.2f} % of a part"
        )


def check_capacity(plan: BatchPlan, n):
    """ValueError with the capacity when ``n`` parts are more than the cells."""
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise ValueError(f"the number of parts must be a whole number >= 1, got {n!r}")
    if n > plan.cells:
        cap = (
            f"capacity {plan.capacity} (singulated in every seeded drop), "
            if plan.capacity is not None
            else ""
        )
        raise ValueError(
            f"{n} parts are more than the {plan.cells} cells of the trap array for "
            f"{plan.strategy.part.name} "
            f"on {plan.strategy.device}: {cap}{plan.trap.describe()}"
        )


def shared_places(place, places):
    """Of parts in places ``place`` (cells or slots, -1: in none), which share theirs
    with another part."""
    place = np.asarray(place)
    counts = np.bincount(place[place >= 0], minlength=places)
    return (place >= 0) & (counts[np.maximum(place, 0)] > 1)


def _outcome(plan, starts, world, worst, worst_m2, trajectories):
    s = plan.strategy
    final = world.poses
    cents = s.part.centroid_world(final)
    oriented = s.predicted.within(s.part, final) & ~world.lost
    cell = plan.trap.field.cell_of(cents)
    jammed = shared_places(cell, plan.trap.cells)
    between = ~oriented & ~jammed
    return BatchOutcome(
        np.asarray(starts),
        final,
        oriented,
        cell,
        jammed,
        between,
        world.lost.copy(),
        worst,
        worst_m2,
        trajectories,
    )


def run_batch(
    plan: BatchPlan, n, seed=0, record=False, progress=None, starts=None
) -> BatchOutcome:
    """Drop ``n`` parts at random (non-overlapping, seeded) and run the batch strategy
    with contacts on the fields the device realises (exactly what drop ``seed`` of
    :func:`run_drops` does).

    Parameters
    ----------
    plan : BatchPlan
    n : int
        Parts dropped; at most the trap array's cells.
    seed : int
    record : bool
        Keep each part's trajectory per step.
    progress : callable, optional
        ``progress(fraction)``.
    starts : array_like (n, 3), optional
        Start poses instead of a random drop.

    Returns
    -------
    BatchOutcome
        Part by part: oriented, jammed, between cells, lost.
    """
    return run_drops(
        plan,
        n,
        [seed],
        record=record,
        progress=progress,
        starts=None if starts is None else [starts],
    )[0]


def run_seeded_drops(strategy, realised, n, seeds, check_every=10, record=False,
                     progress=None, starts=None):
    """``n`` parts of ``strategy`` dropped at random (non-overlapping, one seeded drop per
    seed, or ``starts``) on its device, and its steps run on the ``realised`` fields with
    contacts: independent worlds (one pymunk space each) whose free motion is one batched
    integrator call per tick.  Returns ``(starts, worlds, runs)`` (per world, one
    :class:`~pff_ros.core.run.engine.StepResult` per step)."""
    s = strategy
    dev = load_device(s.device)
    ws = dev.workspace
    parts = [s.part] * n
    if starts is None:
        starts = [random_drop(parts, ws, np.random.default_rng(seed)) for seed in seeds]
    worlds = [ContactWorld(parts, st, ws, dev.boundary, s.dynamics, fences=dev.fences)
              for st in starts]
    runs = run_contacts(
        worlds, Schedule(tuple(realised), tuple(st.duration for st in s.steps)),
        tau=lambda f: characteristic_time(f, s.part, s.dynamics), together=True,
        check_every=check_every, record_every=2 if record else None, progress=progress)
    return starts, worlds, runs


def run_drops(
    plan: BatchPlan, n, seeds, check_every=10, record=False, progress=None, starts=None
) -> list:
    """Run the batch strategy for many seeded drops at once: independent worlds (one
    pymunk space each) whose free motion is one batched integrator call per tick.  A drop
    ends the same whichever other drops run beside it.

    Returns
    -------
    list of BatchOutcome, one per seed (``trajectories`` per step and part when
    ``record``).
    """
    check_capacity(plan, n)
    starts, worlds, runs = run_seeded_drops(plan.strategy, plan.realised, n, seeds, check_every,
                                            record, progress, starts)
    return [
        _outcome(plan, st, w, run[-1].max_overlap, run[-1].max_overlap_m2,
                 [r.trajectories for r in run] if record else [])
        for st, w, run in zip(starts, worlds, runs)
    ]


@dataclass
class FeederPlan:
    """An orienting strategy laid out in space along +x: zone k holds a squeeze line at
    the plan's k-th angle (continuing where the last ended) plus a transport push along
    the lane, so parts entering at the inlet (left) leave at the outlet (right) in one
    orientation, with one constant field.

    Attributes
    ----------
    field : Zoned
    realised : Field
        What the device produces (the compiled grid on arrays).
    orientation : float
        Predicted outlet orientation (rad, modulo ``2 pi / k``).
    symmetry_order : int
    angle_tol : float
    exact : bool
        The device realises the layout exactly.
    notes : list of str
    """

    part: Part
    device: DeviceProfile
    field: Zoned
    realised: object
    orientation: float
    symmetry_order: int
    angle_tol: float
    exact: bool
    transit_time: float
    notes: list


@dataclass
class FeedOutcome:
    entered: int
    delivered: int
    oriented: int
    jammed: int
    duration: float
    max_overlap: float
    outlet_angles: list
    trajectories: list

    @property
    def throughput_per_min(self):
        return 60.0 * self.delivered / self.duration if self.duration > 0 else 0.0


def run_feeder(
    plan: FeederPlan, rate_per_min=30.0, duration=60.0, seed=0, record=False, progress=None
) -> FeedOutcome:
    """A stream of parts at ``rate_per_min`` entering at the inlet (random lateral place
    and orientation) for ``duration`` seconds, with contacts; a part is delivered when its
    centroid reaches the outlet, and jammed when it is still on the device after three
    nominal transits."""
    if not (math.isfinite(rate_per_min) and rate_per_min > 0):
        raise ValueError(
            f"the feed rate must be a positive number of parts per minute, got {rate_per_min!r}"
        )
    if not (math.isfinite(duration) and duration > 0):
        raise ValueError(
            f"the feed duration must be a positive number of seconds, got {duration!r}")
    part, dev = plan.part, plan.device
    ws: Workspace = dev.workspace
    r = part.mass.radius
    rng = np.random.default_rng(seed)
    world = ContactWorld(
        [], np.zeros((0, 3)), ws, "wall", dev.dynamics, open_sides=("right",), length=r,
        fences=dev.fences,
    )
    gap = 60.0 / rate_per_min
    arrivals = {"next": 0.0, "waiting": 0}
    entered_at, outlet = [], []
    trajectories = []

    def enter(k, t):  # parts arrive at the inlet every ``gap`` s, as room allows
        while arrivals["next"] <= t:
            arrivals["waiting"] += 1
            arrivals["next"] += gap
        if arrivals["waiting"]:
            pose_c = np.array(
                [ws.xmin + 1.05 * r, rng.uniform(ws.ymin + 1.05 * r, ws.ymax - 1.05 * r)])
            pose = part.pose_from_centroid(pose_c[None],
                                           np.array([rng.uniform(0, 2 * math.pi)]))[0]
            if world.add(part, pose):
                arrivals["waiting"] -= 1
                entered_at.append(t)

    def leave(k, t):  # parts whose centroid reached the outlet are delivered
        if world.bodies:
            cents = world.centroids()
            for i in np.flatnonzero((cents[:, 0] >= ws.xmax) & ~world.lost):
                outlet.append(float(world.poses[i, 2]))
                world.remove(int(i))
        if record and k % 4 == 0:
            trajectories.append((t, world.poses.copy(), world.lost.copy()))

    # a feeder ticks twice as finely: parts enter at the lane's edge every few ticks
    run = run_contacts([world], Schedule((plan.realised,), (duration,)),
                       tau=lambda f: characteristic_time(f, part, dev.dynamics),
                       taus=FEED_TICK_TAUS, check_every=10, before_tick=enter,
                       after_tick=leave, progress=progress)[0][-1]
    worst = run.max_overlap
    period = 2.0 * math.pi / plan.symmetry_order
    gaps = np.abs(
        np.remainder(np.asarray(outlet) - plan.orientation + 0.5 * period, period) - 0.5 * period
    )
    oriented = int((gaps <= plan.angle_tol).sum())
    on_device = [i for i in range(len(world.bodies)) if not world.lost[i]]
    jammed = sum(1 for i in on_device if duration - entered_at[i] > 3.0 * plan.transit_time)
    return FeedOutcome(
        len(entered_at), len(outlet), oriented, jammed, duration, worst, outlet, trajectories
    )
