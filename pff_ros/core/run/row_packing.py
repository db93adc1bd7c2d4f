"""Running a row packing (:mod:`pff_ros.core.planning.row_packing`) with contacts: seeded
random drops of parts, the two steps on the fields the device realises, and where each
part ended - in a slot of its own at the predicted pose, sharing a slot, or elsewhere."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .batches import run_seeded_drops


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
    """

    starts: np.ndarray
    final: np.ndarray
    slot: np.ndarray
    packed: np.ndarray
    shared: np.ndarray
    max_overlap: float

    def summary(self):
        n = len(self.packed)
        return (f"{int(self.packed.sum())}/{n} parts packed one per slot, "
                f"{int(self.shared.sum())} sharing a slot, "
                f"{int((~self.packed & ~self.shared).sum())} elsewhere; largest overlap "
                f"{100 * self.max_overlap:.2f} % of a part")


def run_row_packing(plan, n, seeds, check_every=10):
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

    Returns
    -------
    list of PackingOutcome, one per seed.
    """
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or not 1 <= n <= plan.slots:
        raise ValueError(f"the number of parts must be a whole number from 1 to the "
                         f"{plan.slots} slots, got {n!r}")
    s = plan.strategy
    starts, worlds, runs = run_seeded_drops(s, plan.realised, n, list(seeds), check_every)
    out = []
    for st, w, run in zip(starts, worlds, runs):
        final = w.poses
        slot = plan.slot_of(s.part.centroid_world(final))
        counts = np.bincount(slot[slot >= 0], minlength=plan.slots)
        shared = (slot >= 0) & (counts[np.maximum(slot, 0)] > 1)
        at_pose = s.predicted.within(s.part, final) & ~w.lost
        out.append(PackingOutcome(np.asarray(st), final, slot, at_pose & (slot >= 0) & ~shared,
                                  shared, float(run[-1].max_overlap)))
    return out
