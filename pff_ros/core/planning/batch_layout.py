"""Which batch layout holds more parts: the trap array (:mod:`.batch`: a sink per cell,
any part, oriented in its cell) or the row packing (:mod:`.row_packing`: slots along
lines that hold one part by geometry, square parts on walled pixel arrays).  Both are
judged the same way, by their capacity: the most parts that end one per place in each
of 20 seeded random drops, with contacts (the 1 mm chip on microcilia: 63 in the row
packing, 4 in the trap array's 64 cells)."""

from __future__ import annotations

from dataclasses import dataclass, field

from ..devices import DeviceProfile, load_device
from ..run.batches import BatchPlan, run_drops
from ..run.row_packing import RowPacking
from .batch import (
    failing_count,
    plan_batch,
    record_capacity,
    record_failing_count,
    singulation_capacity,
)
from .plan_context import PlanningError, PlanOptions
from .row_packing import packing_capacity, plan_row_packing, record_packing_capacity


@dataclass
class BatchLayout:
    """The layout chosen for a batch, and why.

    Attributes
    ----------
    plan : BatchPlan or RowPacking
        The chosen layout; its ``strategy`` is what to run (``family`` ``batch`` or
        ``row_packing``), ``places`` its cells or slots, ``capacity`` as far as known.
    choice : list of str
        Why this layout: the other's capacity or why it does not apply.
    other : BatchPlan or RowPacking or None
        The layout not chosen, when it applies.
    """

    plan: BatchPlan | RowPacking
    choice: list = field(default_factory=list)
    other: BatchPlan | RowPacking | None = None


def _trap_holds(trap: BatchPlan, n):
    """Does the trap array singulate and orient ``n`` parts in seeded drop 0?"""
    return bool(run_drops(trap, n, [0])[0].oriented.all())


def plan_batch_layout(part, device, plan_single, options: PlanOptions | None = None,
                      capacity=True, executor=None, workers=1, progress=None) -> BatchLayout:
    """Plan both batch layouts for ``part`` on ``device`` where they apply and choose the
    one that holds more parts.

    Parameters
    ----------
    part : Part
    device : str or DeviceProfile
    plan_single : callable
        ``plan_single(part, device, options)``: the single-part strategy the trap array
        repeats in every cell (:func:`~pff_ros.core.planning.planner.plan_for_cells`).
    options : PlanOptions, optional
    capacity : bool or "cached"
        ``True``: measure what the choice needs (the row packing's capacity, then one
        drop, seed 0, of one part more on the trap array - its failure is cached too -
        and the trap array's capacity only if it holds that drop); ``"cached"``: only
        what was measured before (the ROS planner does not wait minutes): the row
        packing is chosen when its capacity is cached and the trap array's is not, or is
        not larger.  Without the row packing (a part
        that is not square, a device without a rim), as
        :func:`~pff_ros.core.planning.batch.plan_batch`.
    executor, workers
        Where the capacity searches run their drops
        (:func:`~pff_ros.core.planning.batch.seeds_pass`).
    progress : callable, optional
        ``progress(fraction)`` while a capacity is measured.

    Returns
    -------
    BatchLayout
        Ties go to the row packing: two steps, seven simulated seconds.

    Raises
    ------
    PlanningError
        When neither layout applies, naming why for each.
    """
    opts = options or PlanOptions()
    measure = capacity is True
    dev = device if isinstance(device, DeviceProfile) else load_device(device)
    try:
        packing = plan_row_packing(part, dev)
    except ValueError as exc:
        packing, no_packing = None, str(exc)
    if packing is None:
        bp = plan_batch(part, dev, plan_single(part, dev, opts), opts, capacity=capacity,
                        executor=executor, workers=workers, progress=progress)
        return BatchLayout(bp, [f"trap array: {no_packing}"])
    try:
        trap = plan_batch(part, dev, plan_single(part, dev, opts), opts, capacity="cached")
    except PlanningError as exc:
        trap, no_trap = None, str(exc)
    packing.capacity = packing_capacity(packing, cached_only=not measure, executor=executor,
                                        workers=workers, progress=progress)
    record_packing_capacity(packing)
    if trap is None:
        return BatchLayout(packing, [f"row packing (the trap array does not apply: {no_trap})"])
    return _the_larger(packing, trap, measure, executor, workers, progress)


def _the_larger(packing: RowPacking, trap: BatchPlan, measure, executor, workers, progress):
    """Of a row packing and a trap array, the layout that holds more (ties: the row
    packing), measuring on the trap array only what the choice needs."""
    held = packing.capacity
    if held is None:
        return BatchLayout(trap, [
            f"trap array: the row packing ({packing.slots} slots) applies, but its capacity "
            "is not measured yet (pff batch or pff pack measures and caches it)"], packing)
    fails = failing_count(trap, trap.cells) if trap.capacity is None else None
    if fails is None and measure and trap.capacity is None and held < trap.cells:
        if _trap_holds(trap, held + 1):
            trap.capacity = singulation_capacity(trap, executor=executor, workers=workers,
                                                 progress=progress)
            record_capacity(trap)
        else:
            fails = held + 1
            record_failing_count(trap, trap.cells, fails)
    if fails is not None and fails <= held + 1:
        return BatchLayout(packing, [
            f"row packing: capacity {held}; the trap array's {trap.cells} cells left parts "
            f"of a drop of {fails} (seed 0) unsingulated"], trap)
    if trap.capacity is not None and trap.capacity > held:
        return BatchLayout(trap, [f"trap array: capacity {trap.capacity} against the row "
                                  f"packing's {held}"], packing)
    other = (f"{trap.capacity}" if trap.capacity is not None
             else f"at most its {trap.cells} cells" if held >= trap.cells
             else "not measured")
    return BatchLayout(packing, [f"row packing: capacity {held} against the trap array's "
                                 f"{other}"], trap)
