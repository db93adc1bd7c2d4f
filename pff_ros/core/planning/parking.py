"""Planning parked layouts (issue 25): orient, then park.

A trap array needs cells a part can turn in (at least 1.05 diameters across).  Once a
part is oriented it needs only a slot fitted to its oriented footprint: for the 4 x 2 mm
die on microcilia a slot of 4 x 2 pixels instead of a cell of 4 x 4.  The plan:

- the **inlet**: the trap array's top-left cell; each part arrives there (anywhere in
  the cell, any orientation) and the batch strategy's trap, turn and orienting steps,
  restricted to that cell, orient it at the cell's centre;
- the **slots**: the device tiled by slots of whole pixels fitted to the oriented
  footprint, a pixel node at each centre; the slots the inlet overlaps are left free
  (one of them is filled by the last part);
- the **moving trap**: a trap of the slot's size that steps one pixel at a time from the
  inlet's centre down to the corridor (the lowest row of slots inside the inlet), along
  it to the slot's column, and along the column to the slot.  Slots fill from the right
  column to the left, each column from the bottom up to the corridor and from the top
  down to it, so that a moving trap only ever crosses free slots;
- a parked part's slot keeps its trap while the parts after it arrive.

The one-pixel move's duration is sized by contact simulation of the longest path from
the oriented pose and its tolerances; verification (:func:`~pff_ros.core.run.parking.
run_parking`) hands parts to the inlet one after another, with contacts.
"""

from __future__ import annotations

import math

import numpy as np

from ..devices import DeviceProfile, load_device
from ..geometry.part import Part
from ..physics.contact import ContactWorld
from ..physics.dynamics import characteristic_time
from ..run.engine import Schedule, run_contacts
from ..run.parking import ParkingPlan, Slot
from ..run.strategy import Prediction, Strategy
from .batch import CELL_MARGIN, plan_batch, trap_array_refusal
from .plan_context import PlanningError, PlanOptions

#: Starts (the oriented pose and its tolerances) that size the one-pixel move.
MOVE_SAMPLES = 9
#: Longest one-pixel move tried, in times to cross a pixel at full speed.
MOVE_CAP = 64.0


def _even_pixels(length, pitch, margin):
    """Whole pixels, an even number, spanning ``length (1 + margin)`` (m)."""
    k = int(math.ceil(length * (1.0 + margin) / pitch - 1e-9))
    return k + k % 2


def _overlaps(a: Slot, b: Slot):
    return (a.rows[0] < b.rows[1] and b.rows[0] < a.rows[1]
            and a.cols[0] < b.cols[1] and b.cols[0] < a.cols[1])


def slot_order(rows, cols, size, inlet: Slot):
    """Slots of ``size`` = (columns, rows) pixels tiling a ``rows x cols`` grid from its
    lower-left corner, in the order a moving trap from ``inlet``'s centre fills them
    crossing only free slots, and each one's path of pixel nodes.

    Returns
    -------
    slots : list of Slot
    paths : list of list of (column, row)

    Raises
    ------
    PlanningError
        When no row of slots lies inside the inlet (no corridor).
    """
    kx, ky = size
    ncols, nrows = cols // kx, rows // ky
    grid = {(i, j): Slot((j * ky, (j + 1) * ky), (i * kx, (i + 1) * kx))
            for i in range(ncols) for j in range(nrows)}
    inside = [j for j in range(nrows)
              if grid[(0, j)].rows[0] >= inlet.rows[0] and grid[(0, j)].rows[1] <= inlet.rows[1]]
    if not inside:
        raise PlanningError(
            f"parking: slots of {kx} x {ky} pixels have no row inside the inlet cell "
            f"(rows {inlet.rows[0]}..{inlet.rows[1] - 1}) to leave it along"
        )
    jc = min(inside)
    x0, y0 = inlet.vertex
    yc = jc * ky + ky // 2

    def path(slot):
        vx, vy = slot.vertex
        step_y = 1 if yc > y0 else -1
        nodes = [(x0, y) for y in range(y0 + step_y, yc + step_y, step_y)] if yc != y0 else []
        step_x = 1 if vx > x0 else -1
        nodes += [(x, yc) for x in range(x0 + step_x, vx + step_x, step_x)] if vx != x0 else []
        if vy != yc:
            step = 1 if vy > yc else -1
            nodes += [(vx, y) for y in range(yc + step, vy + step, step)]
        return nodes

    order = []
    for i in range(ncols - 1, -1, -1):
        column = list(range(jc)) + list(range(nrows - 1, jc, -1)) + [jc]
        order += [grid[(i, j)] for j in column if not _overlaps(grid[(i, j)], inlet)]
    last = [s for s in (grid[(i, jc)] for i in range(ncols))
            if s.cols[0] >= inlet.cols[0] and s.cols[1] <= inlet.cols[1]]
    if last:
        order.append(last[0])
    return order, [path(s) for s in order]


def path_conflicts(slots, paths, half):
    """``(k, node)`` for every node of slot ``k``'s path whose moving-trap window (``half``
    = (columns, rows) pixels each side) overlaps a slot filled before ``k``: none in a
    plan that only crosses free slots."""
    out = []
    for k, nodes in enumerate(paths):
        for v in nodes:
            win = Slot((v[1] - half[1], v[1] + half[1]), (v[0] - half[0], v[0] + half[0]))
            if any(_overlaps(win, s) for s in slots[:k]):
                out.append((k, v))
    return out


def _inlet(trap, dev):
    """The trap array's top-left cell as whole pixels."""
    k = trap.cell_pixels
    c0 = int(round(float((trap.field.origin[0] - dev.origin[0]) / dev.pitch[0])))
    r0 = int(round(float((trap.field.origin[1] - dev.origin[1]) / dev.pitch[1])))
    top = r0 + (trap.field.rows - 1) * k
    return Slot((top, top + k), (c0, c0 + k))


def _orienting(bp, inlet):
    """The batch's trap, turn and orienting steps restricted to the inlet cell: pixel
    forces and durations (its singulation steps are for crowded cells)."""
    forces, durations = [], []
    for role, real, step in zip(bp.roles, bp.realised, bp.strategy.steps):
        if role == "singulation":
            continue
        f = np.zeros_like(real.forces)
        f[inlet.pixels()] = real.forces[inlet.pixels()]
        forces.append(f)
        durations.append(float(step.duration))
    return forces, durations


def _oriented_pose(bp, node):
    """The batch prediction's pose in the cell centred at ``node`` (m)."""
    s = bp.strategy
    if len(bp.single.predicted.poses) != 1:
        raise PlanningError(
            f"parking: the orienting strategy leaves {bp.single.predicted.describe()}; "
            "slots fitted to an oriented footprint need one pose"
        )
    c = s.part.centroid_world(s.predicted.poses)
    return s.predicted.poses[int(np.argmin(np.linalg.norm(c - node, axis=1)))].copy()


def _size_move(part, dev, plan: ParkingPlan, opts):
    """The shortest one-pixel move (``t0 * 2^(j/2)``, ``t0`` the time to cross a pixel
    at full speed) after which every sample - the oriented pose, and off by half the
    prediction's position and angle tolerances - follows the longest path node by node,
    within the tolerances at every node; times ``1 + margin``."""
    pos_tol, ang_tol = plan.prediction.position_tol, plan.prediction.angle_tol
    k = int(np.argmax([len(p) for p in plan.paths]))
    path = plan.paths[k]
    base = plan.oriented
    d = 0.5 * pos_tol
    offsets = [(0, 0, 0), (d, 0, 0), (-d, 0, 0), (0, d, 0), (0, -d, 0),
               (0, 0, 0.5 * ang_tol), (0, 0, -0.5 * ang_tol), (d, d, 0.5 * ang_tol),
               (-d, -d, -0.5 * ang_tol)][:MOVE_SAMPLES]
    starts = base[None, :] + np.array(offsets, float)
    fields = tuple(plan.grid(plan.trap(v)) for v in path)
    targets = [base + np.r_[plan.node(v) - plan.node(plan.inlet.vertex), 0.0] for v in path]
    speed = dev.dynamics.translational_mobility * dev.force_per_area
    t0 = float(dev.pitch.max()) / speed
    check = Prediction(np.array(targets), part.symmetry_order(), pos_tol, ang_tol)
    for j in range(int(2 * math.log2(MOVE_CAP)) + 1):
        t = t0 * 2.0 ** (0.5 * j)
        world = ContactWorld([part] * len(starts), starts, dev.workspace, dev.boundary,
                             dev.dynamics, fences=dev.fences, independent=True)
        res = run_contacts([world], Schedule(fields, (t,) * len(fields)),
                           tau=lambda f: characteristic_time(f, part, dev.dynamics))[0]
        if all(check.only(i).within(part, r.final).all() for i, r in enumerate(res)):
            return t * (1.0 + opts.duration_margin)
    raise PlanningError(
        f"parking: the moving trap does not carry {part.name} along its path without "
        f"losing it or turning it, even at {t:.1f} s per pixel"
    )


def plan_parking(part: Part, device, single: Strategy, options: PlanOptions | None = None):
    """Plan a parked layout of oriented ``part`` on ``device``.

    Parameters
    ----------
    part : Part
    device : str or DeviceProfile
        A pixel-controlled array.
    single : Strategy
        The single-part strategy the inlet cell runs, planned on the device commanding
        one frame per field (:func:`pff_ros.core.planning.planner.plan_for_cells`).
    options : PlanOptions, optional

    Returns
    -------
    ParkingPlan

    Raises
    ------
    PlanningError
        Naming what the device or the part does not allow.
    """
    opts = options or PlanOptions()
    dev = device if isinstance(device, DeviceProfile) else load_device(device)
    refusal = trap_array_refusal(dev)
    if refusal:
        raise PlanningError(refusal.replace("batch:", "parking:", 1))
    bp = plan_batch(part, dev, single, opts, capacity=False)
    inlet = _inlet(bp.trap, dev)
    centre = np.asarray(dev.origin, float) + np.asarray(inlet.vertex) * dev.pitch
    oriented = _oriented_pose(bp, centre)
    w = part.world_points(part.edges[0], oriented[None])[0]
    span = w.max(axis=0) - w.min(axis=0)
    size = (_even_pixels(span[0], float(dev.pitch[0]), CELL_MARGIN),
            _even_pixels(span[1], float(dev.pitch[1]), CELL_MARGIN))
    slots, paths = slot_order(dev.rows, dev.cols, size, inlet)
    if len(slots) <= 1:
        raise PlanningError(
            f"parking: slots of {size[0]} x {size[1]} pixels leave {len(slots)} slot(s) on "
            f"{dev.name}"
        )
    half = (size[0] // 2, size[1] // 2)
    bad = path_conflicts(slots, paths, half)
    if bad:  # the fill order guarantees none; a layout that breaks it is refused
        raise PlanningError(f"parking: slot {bad[0][0]}'s path crosses a filled slot")
    forces, durations = _orienting(bp, inlet)
    pos_tol, ang_tol = single.predicted.position_tol, single.predicted.angle_tol
    shift = [np.r_[dev.origin + np.asarray(s.vertex) * dev.pitch - centre, 0.0] for s in slots]
    prediction = Prediction(np.array([oriented + d for d in shift]), part.symmetry_order(),
                            pos_tol, ang_tol)
    plan = ParkingPlan(part, dev, inlet, forces, durations, oriented, slots, paths, 0.0,
                       prediction, [], bp.cells)
    plan.move_duration = _size_move(part, dev, plan, opts)
    cell_area = float(np.prod(bp.trap.field.cell)) * 1e6
    slot_area = size[0] * size[1] * float(np.prod(dev.pitch)) * 1e6
    denser = ("" if plan.capacity > bp.cells else
              "; no more parts than the trap array: the slots do not tile this device better")
    plan.notes = [
        f"inlet: the trap array's top-left cell ({bp.trap.cell_pixels} x "
        f"{bp.trap.cell_pixels} pixels); each part is oriented there by the batch "
        f"strategy's {len(durations)} trap, turn and orienting steps "
        f"({sum(durations):.1f} s) at {plan.orientation_deg:.1f} deg",
        f"slots: {len(slots)} of {size[0]} x {size[1]} pixels ({slot_area:.3g} mm^2 each, "
        f"against {cell_area:.3g} mm^2 per trap cell), fitted to the oriented footprint "
        f"{span[0] * 1e3:.2f} mm x {span[1] * 1e3:.2f} mm; {plan.parts_per_mm2:.4f} parts per "
        f"mm^2 against {bp.cells / (np.prod(dev.size) * 1e6):.4f} for the "
        f"{bp.cells} cells of the trap array{denser}",
        f"moving trap: one pixel per {plan.move_duration:.2f} s from the inlet down to the "
        f"corridor, along it and along the slot's column; slots fill right to left, each "
        "column towards the corridor, so it only crosses free slots",
        f"filling every slot takes {plan.total_time:.0f} s simulated, one part after "
        "another",
    ]
    return plan
