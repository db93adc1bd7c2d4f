"""Pushing a part against a wall (a fence) with a constant field: the push function.

A constant field ``F d`` (force per area, unit direction ``d``) acts at the part's area
centroid.  Pushed against a straight wall across ``d``, the part pivots about its contact
until a hull edge lies flat: its orientation descends the height of the centroid above the
wall, which is the support function of the convex hull about the centroid,
``h(phi) = max_i v_i . (cos phi, sin phi)``, ``phi`` the push direction in the body frame.
Stable orientations are the hull edges whose outward normal is ``d`` and onto which the
centroid projects strictly inside (kinks of ``h`` where it turns up); unstable ones are
vertices straight ahead of the centroid (smooth maxima of ``h``).  Each start orientation
ends at the one stable edge of its basin between two maxima: a push function of period
2 pi, unlike the squeeze functions of the paper's §3.3, whose period pi leaves parts
oriented only modulo a half turn.  Like a squeeze function it is a monotone step function,
so Goldberg's (1993) planner applies to it (§3.3); pushes against walls are issue 24.

Orientation convention: a pose's ``theta`` rotates the body frame (``world = R(theta) body
+ (x, y)``), so the push direction in the body frame is ``phi = angle(d) - theta``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import shapely

from ..fields.fields import Constant, Field, Scaled
from ..geometry.part import Part

TWO_PI = 2.0 * math.pi


def _wrap(a):
    """Angles in [0, 2 pi)."""
    return np.mod(a, TWO_PI)


@dataclass(frozen=True)
class PushFunction:
    """The push function of one part against a wall (all angles in rad).

    Attributes
    ----------
    stable : ndarray (S,)
        Body-frame push directions ``phi`` in [0, 2 pi), ascending, at which a hull edge
        lies flat on the wall with the centroid over it: the orientations a push ends in.
    unstable : ndarray (S,)
        Basin boundaries: ``stable[k]`` is the rest of every start in
        ``(unstable[k - 1], unstable[k])`` (cyclically, ``unstable[-1]`` before
        ``stable[0]``): the vertex straight ahead of the centroid.
    edges : ndarray (S, 2, 2)
        The flat hull edge of each stable orientation (body frame about the centroid, m).
    heights : ndarray (S,)
        Height of the centroid above the wall there (m).
    """

    stable: np.ndarray
    unstable: np.ndarray
    edges: np.ndarray
    heights: np.ndarray

    def final_phi(self, phi):
        """Body-frame push direction at rest from starts ``phi`` (array_like, rad)."""
        # measured from stable[0], the boundaries ascend (one in each arc after it)
        rel = _wrap(np.asarray(phi, dtype=float) - self.stable[0])
        k = np.searchsorted(_wrap(self.unstable - self.stable[0]), rel, side="left")
        return self.stable[np.mod(k, len(self.stable))]

    def final_theta(self, theta, push_angle):
        """Orientations at rest (rad, [0, 2 pi)) after a push in world direction
        ``push_angle`` (rad) from orientations ``theta``."""
        theta = np.asarray(theta, dtype=float)
        return _wrap(push_angle - self.final_phi(push_angle - theta))

    def stable_thetas(self, push_angle):
        """Every orientation a push in world direction ``push_angle`` can end in."""
        return np.sort(_wrap(push_angle - self.stable))

    def clearance(self):
        """Smallest angular distance of a stable orientation from its basin's edges (rad):
        orientation errors below it never change where a push ends."""
        before = _wrap(self.stable - np.roll(self.unstable, 1))
        after = _wrap(self.unstable - self.stable)
        return float(min(before.min(), after.min()))


def _hull_about_centroid(part: Part, tol):
    """Counter-clockwise convex-hull vertices of ``part`` about its area centroid (m),
    edges of no length dropped."""
    ring = shapely.get_exterior_ring(shapely.convex_hull(part.geometry))
    v = np.asarray(shapely.get_coordinates(ring))[:-1]
    if not shapely.is_ccw(ring):
        v = v[::-1]
    v = v - part.mass.centroid
    e = np.roll(v, -1, axis=0) - v
    length = np.hypot(e[:, 0], e[:, 1])
    return v[length > tol * float(length.max())]


def push_function(part: Part, tol=1e-9) -> PushFunction:
    """The push function of ``part`` against a wall (its convex hull about its centroid).

    O(n log n) in the part's vertices (the hull), then O(m log m) in the hull's: a
    1,000-vertex part takes about a millisecond (``benchmarks/bench_pushing.py``).
    """
    v = _hull_about_centroid(part, tol)
    e = np.roll(v, -1, axis=0) - v  # edge k: v[k] -> v[k + 1]
    # outward normal of a CCW edge is (e_y, -e_x): the push direction that lays it flat
    alpha = _wrap(np.arctan2(-e[:, 0], e[:, 1]))
    foot = -(v * e).sum(axis=1) / (e * e).sum(axis=1)  # centroid's foot on edge k
    flat = (foot > tol) & (foot < 1.0 - tol)
    # h on vertex k's normal cone [alpha_{k-1}, alpha_k] is |v_k| cos(phi - beta_k): its
    # largest value on the cone is at beta_k clipped into the cone
    lo = np.roll(alpha, 1)
    width = _wrap(alpha - lo)
    beta_in = np.clip(_wrap(np.arctan2(v[:, 1], v[:, 0]) - lo), 0.0, width)
    peak_at = _wrap(lo + beta_in)
    peak_h = np.einsum("ij,ij->i", v, np.stack([np.cos(peak_at), np.sin(peak_at)], 1))
    order = np.argsort(alpha[flat])
    stable = alpha[flat][order]
    edges = np.stack([v, v + e], axis=1)[flat][order]
    heights = np.einsum("ij,ij->i", edges[:, 0], np.stack([np.cos(stable), np.sin(stable)], 1))
    # between stable[k] and stable[k + 1] the highest peak is the basin boundary
    arc = np.searchsorted(stable, peak_at, side="right") - 1  # arc k starts at stable[k]
    arc = np.mod(arc, len(stable))
    best = np.lexsort((-peak_h, arc))  # by arc, highest first
    first = best[np.r_[True, arc[best][1:] != arc[best][:-1]]]
    unstable = np.empty(len(stable))
    unstable[arc[first]] = peak_at[first]
    # every arc holds a peak: h rises out of each minimum on both sides
    return PushFunction(stable, unstable, edges, heights)


def is_push(field: Field) -> bool:
    """A constant field (or a multiple of one): a push, when the device has a wall ahead."""
    while isinstance(field, Scaled):
        field = field.field
    return isinstance(field, Constant)


def has_walls(device) -> bool:
    return device.boundary == "wall" or bool(device.fences)


def strategy_pushes(strategy, device) -> bool:
    """Does running ``strategy`` on ``device`` need contacts with walls (a push step on a
    device with a rim or fences)?"""
    return has_walls(device) and any(is_push(s.field) for s in strategy.steps)
