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
from dataclasses import dataclass, field

import numpy as np

from ..devices import load_device
from ..fields.fields import Constant, Squeeze, Sum
from ..fields.layouts import Tiled, Zoned
from ..geometry.part import Part
from ..physics.contact import SKIN
from ..run.strategy import Prediction, Step, Strategy
from .batch import CAPACITY_DROPS, every_drop_passes, measured_capacity

#: A part is in its slot when its centroid lies within this fraction of its width of the
#: slot centre (the next slot's centre is a whole width away) ...
SLOT_POSITION_FRACTION = 0.15
#: ... and its orientation within this angle (rad) of the rim's.
SLOT_ANGLE_TOL = math.radians(2.0)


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
        (:func:`packing_capacity`), once measured.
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

    def slot_centres(self):
        """Slot centres ``(S, 2)`` (m), line by line: the left half's from the left rim
        inwards, then the right half's from the right rim inwards."""
        k = self.rim_offset + np.arange(self.slots_per_side) * self.slot_pitch
        xs = np.concatenate([self.rims[0] + k, self.rims[1] - k])
        gx, gy = np.meshgrid(xs, self.lines_y)
        return np.column_stack([gx.ravel(), gy.ravel()])

    def slot_of(self, centroids):
        """The slot index of each centroid ``(P, 2)`` (m): the nearest slot centre when
        within the prediction's position tolerance, else -1."""
        c = np.atleast_2d(np.asarray(centroids, dtype=float))
        centres = self.slot_centres()
        d = np.linalg.norm(c[:, None, :] - centres[None], axis=-1)
        nearest = d.argmin(axis=1)
        near = d[np.arange(len(c)), nearest] <= self.strategy.predicted.position_tol
        return np.where(near, nearest, -1)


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
    centres = RowPacking(None, (), lines_y, rims, offset, pitch, per_side).slot_centres()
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
    strategy = Strategy(part, steps, dev.name, "row_packing", dev.dynamics, prediction,
                        {"notes": notes, "slots": n_lines * per_line})
    return RowPacking(strategy, tuple(realised), lines_y, rims, offset, pitch, per_side, notes)


def packing_capacity(plan: RowPacking, drops=CAPACITY_DROPS, progress=None, cached_only=False):
    """The most parts for which every one of ``drops`` seeded random drops (seeds 0, 1,
    ...) ends with every part in a slot of its own at the slot's pose, with contacts: a
    binary search over 1..slots, measured and cached as the trap array's capacity is
    (:func:`~pff_ros.core.planning.batch.measured_capacity`)."""
    from ..run.row_packing import run_row_packing

    def passes(n, seeds):
        return all(o.packed.all() for o in run_row_packing(plan, n, seeds))

    return measured_capacity(
        plan, plan.slots, lambda n, groups: every_drop_passes(passes, n, drops, groups),
        drops, progress, cached_only, groups_from_start=True)
