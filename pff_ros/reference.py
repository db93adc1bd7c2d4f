"""Slow, independent reference implementations built on shapely alone.

They share no code with :mod:`pff_ros.core` beyond the part's geometry, so tests use
them as a second method and benchmarks as the simple baseline to beat.
"""

from __future__ import annotations

import math

import numpy as np
from shapely import affinity
from shapely.geometry import box


def _upper_half(line_angle, size):
    return affinity.rotate(
        box(-size, 0.0, size, size), line_angle, origin=(0, 0), use_radians=True
    )


def placed(part, psi, offset):
    """The part at relative orientation ``psi`` with its centroid at ``offset`` on the
    normal of the line y = 0."""
    g = affinity.rotate(part.geometry, psi, origin=tuple(part.mass.centroid), use_radians=True)
    c = part.mass.centroid
    return affinity.translate(g, -c[0], offset - c[1])


def bisector_offset(part, psi, iterations=60):
    """Offset of the centroid from the line y = 0 at which the line bisects the area
    (bisection on shapely clip areas)."""
    upper = _upper_half(0.0, 100.0 * part.mass.radius)
    lo, hi = -2.0 * part.mass.radius, 2.0 * part.mass.radius
    for _ in range(iterations):
        mid = 0.5 * (lo + hi)
        if placed(part, psi, mid).intersection(upper).area > 0.5 * part.mass.area:
            hi = mid
        else:
            lo = mid
    return 0.5 * (lo + hi)


def squeeze_moment(part, psi, iterations=60):
    """Moment about the centroid of a unit squeeze along y = 0 at the bisector offset."""
    off = bisector_offset(part, psi, iterations)
    g = placed(part, psi, off)
    upper = _upper_half(0.0, 100.0 * part.mass.radius)
    pos, neg = g.intersection(upper), g.difference(upper)
    pc = np.array([0.0, off])
    m = 0.0
    for piece, fy in ((pos, -1.0), (neg, 1.0)):
        if piece.area > 0:
            rx = piece.centroid.x - pc[0]
            m += piece.area * rx * fy
    return m


def squeeze_equilibria(part, samples=360, iterations=40):
    """Orientation equilibria in [0, pi) of a unit squeeze by brute force: sample the
    moment, then bisect every sign change.  Returns ``(psi, stable)`` pairs."""
    xs = np.arange(samples) * math.pi / samples
    ms = np.array([squeeze_moment(part, x) for x in xs])
    out = []
    for i in range(samples):
        a, b = xs[i], xs[i + 1] if i + 1 < samples else math.pi
        fa, fb = ms[i], ms[(i + 1) % samples]
        if fa == 0.0:
            out.append((a, bool(ms[i - 1] > 0)))
            continue
        if fa * fb < 0:
            stable = fa > 0
            for _ in range(iterations):
                c = 0.5 * (a + b)
                fc = squeeze_moment(part, c)
                if fa * fc <= 0:
                    b, fb = c, fc
                else:
                    a, fa = c, fc
            out.append((0.5 * (a + b) % math.pi, bool(stable)))
    return sorted(out)
