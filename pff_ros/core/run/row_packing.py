"""Running a row packing (:mod:`pff_ros.core.planning.row_packing`) with contacts: seeded
random drops of parts, the two steps on the fields the device realises, and where each
part ended - in a slot of its own at the predicted pose, sharing a slot, or elsewhere.
What a run needs of the plan (:class:`RowPacking`) is here, as the trap array's
:class:`~pff_ros.core.run.batches.BatchPlan` is in :mod:`.batches`; how it is made is in
the planning package."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..devices import DeviceProfile, load_device
from ..devices.compiler import NotRealisableError, realise_exactly, single_command
from .batches import run_seeded_drops, shared_places
from .strategy import Strategy


def slot_centres(lines_y, rims, rim_offset, slot_pitch, slots_per_side):
    """Slot centres ``(S, 2)`` (m), line by line: on each line the left half's from the
    left rim inwards, then the right half's from the right rim inwards."""
    k = rim_offset + np.arange(slots_per_side) * slot_pitch
    xs = np.concatenate([rims[0] + k, rims[1] - k])
    gx, gy = np.meshgrid(xs, np.asarray(lines_y, dtype=float))
    return np.column_stack([gx.ravel(), gy.ravel()])


@dataclass
class RowPacking:
    """A planned row packing.

    Attributes
    ----------
    strategy : Strategy
        Two steps: the squeeze onto the lines, then squeeze and push, each half of the
        device towards its own rim; ``predicted`` holds every slot's pose.
    realised : tuple of Field
        What the device produces for each step.
    lines_y : ndarray (L,)
        World y of each line (m).
    rims : (float, float)
        x of the left and the right rim (m).
    rim_offset : float
        From a rim to the centre of the slot against it (m): half the part's width and
        one contact skin.
    slot_pitch : float
        Centre to centre along a line (m): the part's width and the contact model's
        two skins.
    slots_per_side : int
        Slots on each half of a line, each half filling from its own rim.
    notes : list of str
    capacity : int or None
        The most parts that end one per slot in every seeded drop
        (:func:`~pff_ros.core.planning.row_packing.packing_capacity`), once measured.
    """

    strategy: Strategy
    realised: tuple
    lines_y: np.ndarray
    rims: tuple
    rim_offset: float
    slot_pitch: float
    slots_per_side: int
    notes: list = field(default_factory=list)
    capacity: int | None = None

    @property
    def slots_per_line(self):
        return 2 * self.slots_per_side

    @property
    def slots(self):
        """Number of slots."""
        return len(self.lines_y) * self.slots_per_line

    #: What a batch layout calls the places that hold one part each.
    places = slots

    def slot_centres(self):
        """Slot centres ``(S, 2)`` (m), line by line (:func:`slot_centres`)."""
        return slot_centres(self.lines_y, self.rims, self.rim_offset, self.slot_pitch,
                            self.slots_per_side)

    def slot_of(self, centroids):
        """The slot index of each centroid ``(P, 2)`` (m): the nearest slot centre when
        within the prediction's position tolerance, else -1."""
        c = np.atleast_2d(np.asarray(centroids, dtype=float))
        centres = self.slot_centres()
        d = np.linalg.norm(c[:, None, :] - centres[None], axis=-1)
        nearest = d.argmin(axis=1)
        near = d[np.arange(len(c)), nearest] <= self.strategy.predicted.position_tol
        return np.where(near, nearest, -1)

    def describe_slot(self, slot):
        """``line j, slot k`` (from 1) of a slot index, ``no slot`` for -1."""
        if slot < 0:
            return "no slot"
        return f"line {slot // self.slots_per_line + 1}, slot {slot % self.slots_per_line + 1}"


def row_packing_from_strategy(strategy: Strategy, device=None) -> RowPacking:
    """The :class:`RowPacking` of a ``family: row_packing`` strategy read back from JSON
    (its ``metadata.layout`` gives the slots; the capacity is not re-measured).

    Parameters
    ----------
    strategy : Strategy
    device : DeviceProfile, optional
        Default: the profile the strategy names.

    Returns
    -------
    RowPacking
        With the fields the device realises for each step, and ``capacity`` from
        ``metadata.capacity`` when there is one.

    Raises
    ------
    ValueError
        When it is no row packing, or the device does not realise its steps exactly.
    """
    layout = strategy.metadata.get("layout") if strategy.family == "row_packing" else None
    keys = ("lines_y", "rims", "rim_offset", "slot_pitch", "slots_per_side")
    if not isinstance(layout, dict) or any(k not in layout for k in keys):
        raise ValueError("not a row packing strategy: it needs family row_packing and "
                         f"metadata.layout with {', '.join(keys)}")
    dev = device if isinstance(device, DeviceProfile) else load_device(strategy.device)
    try:
        _, realised = realise_exactly(single_command(dev), [s.field for s in strategy.steps])
    except NotRealisableError as exc:
        raise ValueError(f"{dev.name} cannot realise the row packing: {exc}") from None
    plan = RowPacking(strategy, tuple(realised), np.asarray(layout["lines_y"], dtype=float),
                      tuple(float(v) for v in layout["rims"]), float(layout["rim_offset"]),
                      float(layout["slot_pitch"]), int(layout["slots_per_side"]),
                      list(strategy.metadata.get("notes", [])))
    if plan.slots != len(strategy.predicted.poses):
        raise ValueError(f"metadata.layout gives {plan.slots} slots, predicted.poses "
                         f"{len(strategy.predicted.poses)}")
    cap = strategy.report.capacity
    plan.capacity = cap if isinstance(cap, int) else None
    return plan


@dataclass
class PackingOutcome:
    """One drop of a row packing.

    Attributes
    ----------
    starts, final : ndarray (n, 3)
        Body-origin poses (m, rad).
    slot : ndarray (n,) of int
        The slot each part is in (-1: none within tolerance).
    packed : ndarray (n,) of bool
        In a slot of its own, at the slot's pose within the prediction's tolerances.
    shared : ndarray (n,) of bool
        In a slot with another part.
    max_overlap : float
        Largest overlap between two parts during the run (fraction of a part's area).
    max_overlap_m2 : float
        The same in m^2.
    lost : ndarray (n,) of bool
    trajectories : list of list of ndarray
        Per step, per part ``[t, x, y, theta]`` rows, when recorded.

    ``oriented``, ``cell``, ``jammed`` and ``between`` name ``packed``, ``slot``,
    ``shared`` and the rest as a trap array's
    :class:`~pff_ros.core.run.batches.BatchOutcome` does (``pff batch`` reports either).
    """

    starts: np.ndarray
    final: np.ndarray
    slot: np.ndarray
    packed: np.ndarray
    shared: np.ndarray
    max_overlap: float
    max_overlap_m2: float = 0.0
    lost: np.ndarray = None
    trajectories: list = field(default_factory=list)

    oriented = property(lambda self: self.packed)
    cell = property(lambda self: self.slot)
    jammed = property(lambda self: self.shared)
    between = property(lambda self: ~self.packed & ~self.shared)

    def summary(self):
        n = len(self.packed)
        return (f"{int(self.packed.sum())}/{n} parts packed one per slot, "
                f"{int(self.shared.sum())} sharing a slot, "
                f"{int((~self.packed & ~self.shared).sum())} elsewhere; largest overlap "
                f"{100 * self.max_overlap:.2f} % of a part")


def run_row_packing(plan, n, seeds, check_every=10, record=False, progress=None):
    """Drop ``n`` parts at random (non-overlapping, one seeded drop per seed) and run the
    packing with contacts, all drops at once (independent worlds, one batched integrator
    call per tick); a drop ends the same whichever drops run beside it.

    Parameters
    ----------
    plan : RowPacking
    n : int
        Parts per drop, from 1 to the plan's slots.
    seeds : iterable of int
        One drop per seed.
    check_every : int
        Measure the largest overlap every so many ticks.
    record : bool
        Keep each part's trajectory per step.
    progress : callable, optional
        ``progress(fraction)``.

    Returns
    -------
    list of PackingOutcome, one per seed.
    """
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or not 1 <= n <= plan.slots:
        raise ValueError(f"the number of parts must be a whole number from 1 to the "
                         f"{plan.slots} slots, got {n!r}")
    s = plan.strategy
    starts, worlds, runs = run_seeded_drops(s, plan.realised, n, list(seeds), check_every,
                                            record, progress)
    out = []
    for st, w, run in zip(starts, worlds, runs):
        final = w.poses
        slot = plan.slot_of(s.part.centroid_world(final))
        shared = shared_places(slot, plan.slots)
        at_pose = s.predicted.within(s.part, final) & ~w.lost
        out.append(PackingOutcome(np.asarray(st), final, slot, at_pose & (slot >= 0) & ~shared,
                                  shared, float(run[-1].max_overlap),
                                  float(run[-1].max_overlap_m2), w.lost.copy(),
                                  [r.trajectories for r in run] if record else []))
    return out
