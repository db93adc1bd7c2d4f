"""Row packing (issue 25, "cells that hold one part by geometry"): parts dropped at random
on a walled pixel array are squeezed onto row lines, one every ``line_pixels`` pixel rows,
and then pushed along the lines against the rim while the squeeze holds them on their
lines.  Each line fills from the rim one part after another, face to face, so every part
ends in a *slot* - line ``j``, place ``k`` from the rim - and no slot can hold two: the
part before it fixes where the next one stops.

Squeezing first matters: pushed and squeezed at once, two parts reaching the rim together
on either side of a line stay stacked across it (4 of 10 drops of 48 1 mm chips on
microcilia); squeezed for a second first, they reach the rim on their lines (20 of 20).

The strategy is two steps of fields the strategy JSON already knows (a tiled squeeze, and
its sum with a constant push), which a binary array with actuators along +-x and +-y
realises exactly (two actuators on per pixel).  Where the parts end is fixed by contact
with the rim and with each other, so this module plans only parts whose footprint is
square and 4-fold symmetric (the 1 mm chip): pushed flat against the rim they keep the
orientation the rim gives them.  Running a packing with contacts is
:func:`pff_ros.core.run.row_packing.run_row_packing`.
"""

from __future__ import annotations

import math
from functools import partial

import numpy as np

from ..devices import load_device
from ..fields.fields import Constant, Squeeze, Sum
from ..fields.layouts import Tiled, Zoned
from ..geometry.part import Part
from ..physics.contact import SKIN
from ..run.row_packing import RowPacking, slot_centres
from ..run.strategy import Prediction, Step, Strategy
from .batch import CAPACITY_DROPS, measured_capacity

#: A part is in its slot when its centroid lies within this fraction of its width of the
#: slot centre (the next slot's centre is a whole width away) ...
SLOT_POSITION_FRACTION = 0.15
#: ... and its orientation within this angle (rad) of the rim's.
SLOT_ANGLE_TOL = math.radians(2.0)


def _square_orientation(part: Part):
    """The orientation (rad) that puts one of a 4-fold symmetric part's hull edges flat
    against a wall on its left (edge normal along -x), and its footprint (width, height)
    there (m)."""
    hull = np.asarray(part.geometry.convex_hull.exterior.coords)[:-1]
    edges = np.roll(hull, -1, axis=0) - hull
    longest = edges[np.argmax(np.hypot(edges[:, 0], edges[:, 1]))]
    theta = math.remainder(math.pi / 2 - math.atan2(longest[1], longest[0]), math.pi / 2)
    x0, y0, x1, y1 = part.world_geometry((0.0, 0.0, theta)).bounds
    return theta, x1 - x0, y1 - y0


def plan_row_packing(part: Part, device, line_pixels=2, squeeze_s=2.0, push_s=5.0):
    """Plan a row packing of ``part`` on ``device`` (a walled array with actuators along
    +-x and +-y).

    Parameters
    ----------
    part : Part
        4-fold symmetric (a square footprint).
    device : DeviceProfile or str
    line_pixels : int
        Pixel rows per line: the lines run along the pixel edges between rows
        ``line_pixels * j + line_pixels // 2 - 1`` and the next.
    squeeze_s, push_s : float
        Durations (simulated s at the profile's nominal mobilities) of the squeeze alone
        and of the squeeze with the push.

    Returns
    -------
    RowPacking

    Raises
    ------
    ValueError
        Naming what the part or device lacks.
    """
    dev = load_device(device) if isinstance(device, str) else device
    if not getattr(dev, "controls_each_pixel", False) or dev.boundary != "wall":
        raise ValueError(f"row packing needs a pixel-controlled array with a rim; "
                         f"{dev.name} is {dev.controlled_as} with a boundary '{dev.boundary}'")
    k = part.symmetry_order()
    if k % 4:
        raise ValueError(f"row packing plans only parts with 4-fold symmetry (a square "
                         f"footprint); {part.name} has {k}-fold")
    if not isinstance(line_pixels, int) or line_pixels < 2 or line_pixels % 2:
        raise ValueError(f"line_pixels must be an even whole number >= 2, got {line_pixels!r}")
    theta, width, height = _square_orientation(part)
    px, py = (float(v) for v in dev.pitch)
    spacing = line_pixels * py
    if height >= spacing:
        raise ValueError(f"{part.name} is {height * 1e3:.2f} mm tall on its line, not less than "
                         f"the {spacing * 1e3:.2f} mm between lines")
    x0, y0 = (float(v) for v in dev.origin)
    span_x = dev.cols * px
    n_lines = dev.rows // line_pixels
    m = float(dev.force_per_area)
    lines = Tiled(Squeeze(0.0, (0.0, 0.0), m), (x0, y0), (span_x, spacing), (n_lines, 1))
    # each half of the device pushes towards its own rim: half as many parts in a row
    # (a row of 11 or more chips, all pushing on the first, buckles: some turn 3 deg)
    middle = dev.grid_node_near((x0 + 0.5 * span_x, y0))[0]
    push = Zoned([x0, middle, x0 + span_x],
                 [Sum([lines, Constant((-m, 0.0))]), Sum([lines, Constant((m, 0.0))])],
                 y0, y0 + dev.rows * py)
    fields, realised = dev.realise_exactly([lines, push])
    pitch = width + 2.0 * SKIN * part.mass.radius  # the contact model's two skins
    per_side = int((min(middle - x0, x0 + span_x - middle) - width) // pitch) + 1
    per_line = 2 * per_side
    lines_y = y0 + (np.arange(n_lines) + 0.5) * spacing
    rims, offset = (x0, x0 + span_x), 0.5 * width + SKIN * part.mass.radius
    centres = slot_centres(lines_y, rims, offset, pitch, per_side)
    poses = part.pose_from_centroid(centres, np.full(len(centres), theta))
    prediction = Prediction(poses, k, SLOT_POSITION_FRACTION * width, SLOT_ANGLE_TOL)
    notes = [
        f"row packing: {n_lines} lines {spacing * 1e3:.2f} mm apart, each with {per_side} slots "
        f"of {pitch * 1e3:.3f} mm from either rim: {n_lines * per_line} slots "
        f"({n_lines * per_line / (span_x * dev.rows * py * 1e6):.3f} per mm^2)",
        f"squeeze onto the lines for {squeeze_s:g} s, then push each half against its rim "
        f"for {push_s:g} s (simulated s at the profile's nominal mobilities)",
    ]
    steps = [Step(fields[0], squeeze_s), Step(fields[1], push_s)]
    layout = {"lines_y": lines_y.tolist(), "rims": list(rims), "rim_offset": offset,
              "slot_pitch": pitch, "slots_per_side": per_side}
    strategy = Strategy(part, steps, dev.name, "row_packing", dev.dynamics, prediction,
                        {"notes": notes, "slots": n_lines * per_line, "layout": layout})
    return RowPacking(strategy, tuple(realised), lines_y, rims, offset, pitch, per_side, notes)


def _drops_packed(plan: RowPacking, n, seeds):
    """Do the seeded drops of ``seeds`` (run at once) end with every one of ``n`` parts
    alone in its slot at the slot's pose?"""
    from ..run import row_packing as run

    return all(o.packed.all() for o in run.run_row_packing(plan, n, seeds))


#: The capacity search screens every count on this many drops first: a count above a
#: row packing's capacity fails in its first few drops (the 1 mm chip's: 130 s with
#: every passing count run 20 times, 53 s screened; 26 s with two workers).
PACKING_SCREEN = 2


def packing_capacity(plan: RowPacking, drops=CAPACITY_DROPS, progress=None, cached_only=False,
                     executor=None, workers=1):
    """The most parts for which every one of ``drops`` seeded random drops (seeds 0, 1,
    ...) ends with every part in a slot of its own at the slot's pose, with contacts.

    A binary search over 1..slots on the first :data:`PACKING_SCREEN` drops, its answer
    then checked on all, and a search below with all only if that fails
    (:func:`~pff_ros.core.planning.batch.measured_capacity`, which caches the answer as
    it does the trap array's).

    Parameters
    ----------
    plan : RowPacking
    drops : int
        Seeded drops every count must pass.
    progress : callable, optional
        ``progress(fraction)`` as checks are done.
    cached_only : bool
        Measure nothing: the cached answer or None.
    executor : concurrent.futures.Executor, optional
        Where the drops of a check run, in ``workers`` runs of consecutive seeds
        (:func:`~pff_ros.core.planning.batch.seeds_pass`); None: in this process.
    workers : int

    Returns
    -------
    int or None
        The capacity (0 when even one part fails a drop); None with ``cached_only`` and
        nothing cached.

    Examples
    --------
    >>> from pff_ros.core.geometry.library import load_part
    >>> plan = plan_row_packing(load_part("chip_1x1mm"), "microcilia")
    >>> plan.slots, len(plan.lines_y)  # packing_capacity(plan): 63 (about 45 s)
    (144, 8)
    """
    return measured_capacity(plan, plan.slots, partial(_drops_packed, plan), drops, progress,
                             cached_only, screen=PACKING_SCREEN, executor=executor,
                             workers=workers)


def record_packing_capacity(plan: RowPacking) -> RowPacking:
    """``plan.capacity``, when known, in the strategy's metadata and second in its notes."""
    if plan.capacity is not None and "capacity" not in plan.strategy.metadata:
        plan.strategy.metadata["capacity"] = plan.capacity
        plan.notes.insert(1, f"capacity {plan.capacity} parts: every one of {CAPACITY_DROPS} "
                             f"seeded random drops of {plan.capacity} ends one part per slot")
    return plan
