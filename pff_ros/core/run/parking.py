"""Parked layouts (issue 25): parts oriented one after another in an inlet cell, then
carried by a moving trap to slots fitted to their oriented footprint, where a trap of the
slot's size holds each one.  Slots take about half a trap cell's area, so the device holds
about twice as many oriented parts as a trap array has cells.  What the runs need of a
plan (:class:`ParkingPlan`) is here; how it is made is in
:mod:`pff_ros.core.planning.parking`.

A step's field is a pixel grid: each parked part's slot keeps its trap (a coarse radial
field about the slot centre, over the slot's pixels), the moving trap (the same pattern
over a slot-sized window) or the orienting strategy (over the inlet cell) drives the part
on its way, and every other pixel is off.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..devices import ArrayDevice
from ..fields.grid import GridField
from ..geometry.part import Part
from ..physics.contact import ContactWorld
from ..physics.dynamics import Dynamics, characteristic_time
from .engine import Schedule, run_contacts
from .strategy import Prediction


@dataclass(frozen=True)
class Slot:
    """Pixels ``rows[0] <= r < rows[1]``, ``cols[0] <= c < cols[1]`` holding one parked
    part; its trap's sink is the pixel node ``vertex`` = (column, row) at its centre."""

    rows: tuple
    cols: tuple

    @property
    def vertex(self):
        return ((self.cols[0] + self.cols[1]) // 2, (self.rows[0] + self.rows[1]) // 2)

    def pixels(self):
        """``(slice of rows, slice of columns)``."""
        return slice(*self.rows), slice(*self.cols)


def trap_pixels(shape, vertex, half, force):
    """A coarse radial field about the pixel node ``vertex`` (column, row) over the
    window of ``half`` = (columns, rows) pixels on each side, clipped to the grid: forces
    ``(rows, cols, 2)`` N/m^2, each pixel pushing towards the node along x and along y at
    full ``force``; zero outside the window."""
    rows, cols = shape
    out = np.zeros((rows, cols, 2))
    vx, vy = vertex
    hx, hy = half
    c0, c1 = max(0, vx - hx), min(cols, vx + hx)
    r0, r1 = max(0, vy - hy), min(rows, vy + hy)
    c = np.arange(c0, c1)
    r = np.arange(r0, r1)
    out[r0:r1, c0:c1, 0] = np.where(c < vx, force, -force)[None, :]
    out[r0:r1, c0:c1, 1] = np.where(r < vy, force, -force)[:, None]
    return out


@dataclass
class ParkingPlan:
    """A parked layout and how parts reach it.

    Attributes
    ----------
    part : Part
    device : ArrayDevice
    inlet : Slot
        The trap cell where each part arrives and is oriented.
    orienting : list of ndarray (rows, cols, 2)
        The orienting steps' pixel forces inside the inlet cell (zero elsewhere).
    orienting_durations : list of float
        Seconds of each orienting step.
    oriented : ndarray (3,)
        The pose the orienting steps leave (body origin, world frame; the inlet's centre).
    slots : list of Slot
        In the order they are filled.
    paths : list of list of tuple
        Per slot, the pixel nodes the moving trap steps through, one pixel at a time,
        from the inlet's centre to the slot's.
    move_duration : float
        Seconds of each one-pixel move (the last of a path lasts twice as long).
    prediction : Prediction
        Every slot's pose (the oriented pose moved to the slot's centre) with the
        orienting strategy's tolerances.
    notes : list of str
    trap_cells : int
        Cells of the trap array on the same device (what a batch holds at most).
    """

    part: Part
    device: ArrayDevice
    inlet: Slot
    orienting: list
    orienting_durations: list
    oriented: np.ndarray
    slots: list
    paths: list
    move_duration: float
    prediction: Prediction
    notes: list
    trap_cells: int = 0

    @property
    def capacity(self):
        """Parts the layout holds: one per slot."""
        return len(self.slots)

    @property
    def parts_per_mm2(self):
        """Parked parts per mm^2 of the device."""
        w, h = self.device.size
        return self.capacity / (w * h * 1e6)

    @property
    def orientation_deg(self):
        """The parked parts' orientation (deg) modulo the part's symmetry, in
        ``(-180 / k, 180 / k]``."""
        period = 2.0 * math.pi / self.prediction.symmetry_order
        return math.degrees(math.remainder(float(self.oriented[2]), period))

    @property
    def slot_half(self):
        """Half a slot in pixels: (columns, rows)."""
        s = self.slots[0]
        return ((s.cols[1] - s.cols[0]) // 2, (s.rows[1] - s.rows[0]) // 2)

    def node(self, vertex):
        """World position (m) of a pixel node (column, row)."""
        return np.asarray(self.device.origin, float) + np.asarray(vertex) * self.device.pitch

    def grid(self, forces):
        """The device's pixel grid with ``forces`` (rows, cols, 2), N/m^2."""
        return GridField(self.device.origin, self.device.pitch, forces)

    def trap(self, vertex):
        """Pixel forces of a slot-sized trap about the pixel node ``vertex``: a parked
        part's slot, or the moving trap on its way."""
        return trap_pixels((self.device.rows, self.device.cols), vertex, self.slot_half,
                           self.device.force_per_area)

    def _parked(self, k):
        """Pixel forces of the traps holding the parts in the first ``k`` slots."""
        out = np.zeros((self.device.rows, self.device.cols, 2))
        for s in self.slots[:k]:
            out[s.pixels()] = self.trap(s.vertex)[s.pixels()]
        return out

    def schedule(self, k) -> Schedule:
        """The steps that orient the ``k``-th part (0-based) in the inlet and carry it to
        slot ``k``, with the parts in slots ``0..k-1`` held by their traps."""
        held = self._parked(k)
        fields = [self.grid(held + f) for f in self.orienting]
        fields += [self.grid(held + self.trap(v)) for v in self.paths[k]]
        return Schedule(tuple(fields), tuple(self.orienting_durations)
                        + self._move_durations(len(self.paths[k])))

    def _move_durations(self, moves):
        """Each move's seconds; the last lasts twice as long (the part settles in)."""
        return (self.move_duration,) * max(moves - 1, 0) + (2.0 * self.move_duration,) * (
            moves > 0)

    def fill_time(self, n):
        """Seconds (simulated) for ``n`` parts, one after another, from the first's
        arrival to the last one's parking."""
        return float(sum(sum(self.orienting_durations) + sum(self._move_durations(len(p)))
                         for p in self.paths[:n]))

    @property
    def total_time(self):
        """Seconds (simulated) to fill every slot, one part after another."""
        return self.fill_time(self.capacity)

    def to_json(self):
        return {
            "part": self.part.name,
            "device": self.device.name,
            "slots": self.capacity,
            "slot_pixels": [self.slots[0].cols[1] - self.slots[0].cols[0],
                            self.slots[0].rows[1] - self.slots[0].rows[0]],
            "inlet_pixels": {"rows": list(self.inlet.rows), "cols": list(self.inlet.cols)},
            "parts_per_mm2": self.parts_per_mm2,
            "trap_cells": int(self.trap_cells),
            "orientation_deg": self.orientation_deg,
            "move_duration_s": self.move_duration,
            "total_time_s": self.total_time,
            "layout": [{"rows": list(s.rows), "cols": list(s.cols),
                        "centre": self.node(s.vertex).tolist()} for s in self.slots],
            "notes": list(self.notes),
        }


def inlet_arrivals(plan: ParkingPlan, n, rng):
    """``n`` body-origin poses, each part wholly inside the inlet cell in a uniformly
    random orientation (rejection sampling): how parts are handed to the inlet."""
    part = plan.part
    lo = plan.node((plan.inlet.cols[0], plan.inlet.rows[0]))
    hi = plan.node((plan.inlet.cols[1], plan.inlet.rows[1]))
    out = []
    while len(out) < n:
        th = rng.uniform(0.0, 2.0 * math.pi, 64)
        c = rng.uniform(lo, hi, (64, 2))
        poses = part.pose_from_centroid(c, th)
        w = part.world_points(part.edges[0], poses)  # (64, E, 2)
        inside = np.all((w >= lo) & (w <= hi), axis=(1, 2))
        out.extend(poses[inside])
    return np.array(out[:n])


@dataclass
class ParkingOutcome:
    """What a parking run did, part by part (in the order they arrived).

    Attributes
    ----------
    starts, final : ndarray (N, 3)
    parked : ndarray (N,) of bool
        Within the prediction's tolerances of its own slot's pose.
    max_overlap : float
        Largest overlap over the smaller part's area during the run.
    """

    starts: np.ndarray
    final: np.ndarray
    parked: np.ndarray
    max_overlap: float

    def summary(self):
        n = len(self.parked)
        return (f"{int(self.parked.sum())}/{n} parts parked and oriented in their slots; "
                f"largest overlap {100 * self.max_overlap:.2f} % of a part")


def run_parking(plan: ParkingPlan, n, seeds, progress=None, dynamics: Dynamics = None):
    """Hand ``n`` parts to the inlet one after another (each arrival seeded) and run
    each part's steps with contacts, the parts parked before it on the device: one world
    per seed, all advanced together.

    Parameters
    ----------
    plan : ParkingPlan
    n : int
        Parts handed to the inlet; they fill slots ``0..n-1``.
    seeds : iterable of int
        One arrival sequence (and world) per seed.
    progress : callable, optional
        ``progress(fraction)`` after each part.
    dynamics : Dynamics, optional
        Default: the device's.

    Returns
    -------
    list of ParkingOutcome, one per seed.

    Raises
    ------
    ValueError
        When ``n`` is not a whole number from 1 to the layout's slots.
    """
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or not 1 <= n <= plan.capacity:
        raise ValueError(f"the number of parts must be a whole number from 1 to the "
                         f"{plan.capacity} slots of the layout, got {n!r}")
    part, dev = plan.part, plan.device
    dyn = dynamics or dev.dynamics
    seeds = list(seeds)
    arrivals = [inlet_arrivals(plan, n, np.random.default_rng(s)) for s in seeds]
    worlds = None
    worst = 0.0
    for k in range(n):
        if worlds is None:
            worlds = [ContactWorld([part], a[:1], dev.workspace, dev.boundary, dyn,
                                   fences=dev.fences) for a in arrivals]
        else:
            for w, a in zip(worlds, arrivals):
                w.add(part, a[k])
        res = run_contacts(worlds, plan.schedule(k),
                           tau=lambda f: characteristic_time(f, part, dyn), together=True,
                           check_every=20)
        worst = max([worst] + [r[-1].max_overlap or 0.0 for r in res])
        if progress is not None:
            progress((k + 1) / n)
    out = []
    for w, a in zip(worlds, arrivals):
        final = w.poses
        ok = np.array([bool(plan.prediction.only(k).within(part, final[k:k + 1])[0])
                       for k in range(n)]) & ~w.lost
        out.append(ParkingOutcome(a, final, ok, worst))
    return out
