"""Equilibria of parts in squeeze-type fields, turn and squeeze functions (§3.2-3.4, §6.1).

Orientation conventions: for a squeeze line at angle ``alpha`` and a part at body
rotation ``theta``, the *relative orientation* is ``psi = theta - alpha``; every
function here works in ``psi`` (the line through the origin along +x), so an
absolute equilibrium is ``theta = alpha + psi``.  The moment, turn and squeeze
functions of a squeeze field have period pi in ``psi``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..fields.fields import Radial, Squeeze
from ..geometry import integrals
from ..geometry.part import Part, cross2

TWO_PI = 2.0 * math.pi


# ------------------------------------------------------------------ bisectors
def bisector_offsets(part: Part, psi, guess=None, rtol=1e-13, max_iter=80):
    """Translation equilibria in a squeeze (Lemma 5): for each relative orientation
    ``psi`` the signed centroid offset ``s`` (m, positive left of the line) at which the
    line bisects the part's area.

    Safeguarded Newton on ``A+(s) = A / 2`` with the exact derivative
    ``dA+/ds = chord length``; a bracket keeps it global.  Where the line can lie in a
    gap between pads (a range of bisectors), some point of that range is returned.

    Returns
    -------
    offset, chord : ndarray (P,)
    """
    offset, chord, _ = _bisect(part, psi, guess, rtol, max_iter)
    return offset, chord


def _bisect(part, psi, guess, rtol, max_iter, fraction=0.5):
    """Bisector offsets and chords, and ``qu`` at the bisector, computed in blocks of
    poses that keep the heights of every edge in cache (``fraction``: the share of the
    area left of the line, one half for a bisector)."""
    psi = np.atleast_1d(np.asarray(psi, dtype=float))
    guess = None if guess is None else np.broadcast_to(np.asarray(guess, dtype=float), psi.shape)
    clip = part.line_clip
    s = np.empty_like(psi)
    chord = np.empty_like(psi)
    q = np.empty_like(psi)
    for blk in integrals.pose_blocks(len(psi), len(clip.ax)):
        s[blk], chord[blk], q[blk] = _newton_bisector(
            part, clip, clip.heights(-psi[blk]), None if guess is None else guess[blk],
            rtol, max_iter, fraction,
        )
    return s, chord, q


def _newton_bisector(part, clip, lines, guess, rtol, max_iter, fraction=0.5):
    """Safeguarded Newton on the piecewise quadratic area.  A step that meets no vertex
    (the count of vertices above the line is unchanged) lands on the bisector exactly, and
    the chord and ``qu`` there follow from the crossed edges without another clip."""
    v0 = lines[2]
    area = part.mass.area
    lo = -v0.max(axis=1)
    hi = -v0.min(axis=1)
    s = np.zeros(len(lo)) if guess is None else np.clip(guess, lo, hi)
    chord = np.zeros(len(lo))
    q = np.zeros(len(lo))
    active = np.arange(len(lo))
    for _ in range(max_iter):
        if active.size == 0:
            break
        everyone = active.size == len(lo)  # no copies of the heights while all are open
        ap, length, bend, qu, cross = clip.moments(
            lines, s[active], rows=None if everyone else active, qu=True, detail=True
        )
        g = ap - fraction * area
        chord[active], q[active] = length, qu
        done = np.abs(g) <= rtol * area
        pos = g > 0
        hi[active] = np.where(pos, s[active], hi[active])
        lo[active] = np.where(~pos, s[active], lo[active])
        # the area is quadratic in the offset until the line meets a vertex: solve
        # g + L d + bend d^2 / 2 = 0 for the root next to Newton's
        disc = length * length - 2.0 * g * bend
        root = length + np.sqrt(np.maximum(disc, 0.0))
        quadratic = (disc >= 0) & (root > 0)
        step = np.where(quadratic, -2.0 * g / np.where(root > 0, root, 1.0), 0.0)
        step = np.where(quadratic, step, -g / np.where(length > 0, length, np.inf))
        newton = s[active] + step
        inside = (length > 0) & (newton > lo[active]) & (newton < hi[active])
        exact = inside & quadratic & ~done
        if exact.any():
            if everyone:
                above = np.count_nonzero(v0 >= -newton[:, None], axis=1)
                exact &= above == cross.above
            else:
                rows = active[exact]
                above = np.count_nonzero(v0[rows] >= -newton[exact][:, None], axis=1)
                exact[exact] = above == cross.above[exact]
            d = np.where(exact, step, 0.0)
            q[active[exact]] = (qu + cross.qu_change(d))[exact]
            chord[active[exact]] = (length + bend * d)[exact]
        s[active] = np.where(
            done, s[active], np.where(inside, newton, 0.5 * (lo[active] + hi[active]))
        )
        narrow = (hi[active] - lo[active]) <= 1e-15 * part.mass.radius
        active = active[~(done | narrow | exact)]
    return s, chord, q


def squeeze_moment(part: Part, psi, magnitude=1.0, guess=None):
    """Moment (N m) about the centroid at the bisector offset, for orientations ``psi``:
    the turn function is its sign (Def. 4).  Returns ``(moment, offset)``."""
    offset, _, qu = _bisect(part, psi, guess, 1e-13, 80)
    return -2.0 * magnitude * qu, offset


# ------------------------------------------------------------------ roots
@dataclass
class Roots:
    """Roots of a periodic function: positions, slope signs (-1 decreasing, +1 increasing),
    and whether the function vanished identically (neutral)."""

    x: np.ndarray
    slope: np.ndarray
    neutral: bool = False


def periodic_roots(fn, period, samples, breaks=None, levels=4, xtol=1e-10, scale=None):
    """All sign changes of a continuous ``period``-periodic function, refined to ``xtol``.

    ``fn(x)`` is vectorised.  The period is sampled uniformly; an interval whose two end
    values have one sign is subdivided (8 ways, up to ``levels`` times) when both are small
    against the local variation (1.5 times the largest neighbouring step), or 6 times
    when it contains a combinatorial break (``breaks`` returns a boolean per interval of
    its sample points, e.g. the bisector crossing a vertex, where the slope can jump), so
    that a pair of close roots cannot hide between two samples of equal sign.  Brackets are refined
    together by the Illinois method.
    """
    x = np.arange(samples) * (period / samples)
    y = fn(x)
    if scale is None:
        scale = np.abs(y).max()
    if not scale > 0 or np.abs(y).max() <= 1e-12 * scale:
        return Roots(np.array([]), np.array([]), neutral=True)
    for level in range(levels):
        xw = np.append(x, period)
        yw = np.append(y, y[0])
        dx = np.diff(xw)
        dy = np.abs(np.diff(yw))
        slope = np.maximum.reduce([dy, np.roll(dy, 1), np.roll(dy, -1)])
        same = yw[:-1] * yw[1:] > 0
        small = np.minimum(np.abs(yw[:-1]), np.abs(yw[1:]))
        suspicious = same & (small < 1.5 * slope)
        if breaks is not None and level == 0:
            # across a combinatorial break the slope may change abruptly: be 4x warier
            suspicious |= same & breaks(xw) & (small < 6.0 * slope)
        idx = np.flatnonzero(suspicious)
        if idx.size == 0:
            break
        t = np.arange(1, 8) / 8.0
        new_x = (xw[idx][:, None] + dx[idx][:, None] * t[None, :]).ravel()
        new_y = fn(new_x)
        x = np.concatenate([x, new_x])
        y = np.concatenate([y, new_y])
        order = np.argsort(x)
        x, y = x[order], y[order]
    xw = np.append(x, period)
    yw = np.append(y, y[0])
    zero = yw[:-1] == 0.0
    change = yw[:-1] * yw[1:] < 0
    roots = list(x[zero])
    slopes = list(np.sign(yw[1:][zero] - np.roll(yw, 1)[:-1][zero]))
    ia = np.flatnonzero(change)
    if ia.size:
        a, b = xw[ia].copy(), xw[ia + 1].copy()
        fa, fb = yw[ia].copy(), yw[ia + 1].copy()
        slope_sign = np.sign(fb - fa)
        side = np.zeros(len(a))
        for _ in range(200):
            open_ = (b - a) > xtol
            if not open_.any():
                break
            k = np.flatnonzero(open_)
            c = (a[k] * fb[k] - b[k] * fa[k]) / (fb[k] - fa[k])
            c = np.where((c > a[k]) & (c < b[k]), c, 0.5 * (a[k] + b[k]))
            fc = fn(np.mod(c, period))
            left = fa[k] * fc < 0
            exact = fc == 0
            # Illinois: halve the stale endpoint's value when the same side is kept twice
            b_new = np.where(left, c, b[k])
            a_new = np.where(left, a[k], c)
            fb_new = np.where(left, fc, np.where(side[k] == -1, 0.5 * fb[k], fb[k]))
            fa_new = np.where(left, np.where(side[k] == 1, 0.5 * fa[k], fa[k]), fc)
            side[k] = np.where(left, 1, -1)
            a_new = np.where(exact, c, a_new)
            b_new = np.where(exact, c, b_new)
            a[k], b[k], fa[k], fb[k] = a_new, b_new, fa_new, fb_new
        roots.extend(np.mod(0.5 * (a + b), period))
        slopes.extend(slope_sign)
    roots = np.asarray(roots, dtype=float)
    slopes = np.asarray(slopes, dtype=float)
    order = np.argsort(roots)
    return Roots(roots[order], slopes[order])


# ------------------------------------------------------------------ step squeeze functions
@dataclass
class SqueezeFunction:
    """A monotone step map of relative orientations (Lemma 3, Goldberg 1993).

    ``unstable[j] <= psi < unstable[j+1]`` maps to ``stable[j]``, which lies strictly
    between (the paper's convention sends an unstable orientation to the nearest
    counter-clockwise stable one).  Angles are in ``[0, period)``.
    """

    stable: np.ndarray
    unstable: np.ndarray
    period: float

    def __post_init__(self):
        self.stable = np.asarray(self.stable, dtype=float)
        self.unstable = np.asarray(self.unstable, dtype=float)
        if len(self.stable) != len(self.unstable) or len(self.stable) == 0:
            raise ValueError(
                "a squeeze function needs as many stable as unstable orientations (>= 1)"
            )

    @classmethod
    def from_roots(cls, roots: np.ndarray, slopes: np.ndarray, period: float, stable_slope=-1.0):
        """From alternating roots of a turn function; ``stable_slope`` is the slope sign
        of a stable root (-1: the moment decreases through zero)."""
        roots = np.mod(np.asarray(roots, dtype=float), period)
        order = np.argsort(roots)
        roots, slopes = roots[order], np.asarray(slopes)[order]
        stable_mask = slopes == stable_slope
        if not stable_mask.any() or stable_mask.all():
            raise ValueError("turn function has no alternating stable/unstable equilibria")
        # keep strict alternation (drop repeated kinds from numerically doubled roots)
        kinds = stable_mask.astype(int)
        start = int(np.flatnonzero(kinds == 0)[0])
        seq_r, seq_k = np.roll(roots, -start), np.roll(kinds, -start)
        keep = [0]
        for i in range(1, len(seq_k)):
            if seq_k[i] != seq_k[keep[-1]]:
                keep.append(i)
        if seq_k[keep[-1]] == 0:
            keep.pop()
        seq_r, seq_k = seq_r[keep], seq_k[keep]
        unstable = seq_r[seq_k == 0]
        stable = seq_r[seq_k == 1]
        # stable[j] follows unstable[j] counter-clockwise
        return cls(stable, unstable, period)

    @property
    def n(self):
        return len(self.stable)

    def __call__(self, psi):
        """Image orientations of ``psi`` (same shape), in ``[0, period)``."""
        p = np.mod(np.asarray(psi, dtype=float), self.period)
        j = np.searchsorted(self.unstable, p, side="right") - 1  # -1 wraps to the last
        return self.stable[j]

    def unstable_gap(self, psi):
        """Distance (rad) of each relative orientation ``psi`` (any shape) from the
        nearest unstable orientation, modulo the period: how far an orientation error may
        go before it changes where the squeeze ends."""
        p = np.mod(np.asarray(psi, dtype=float), self.period)[..., None]
        return np.abs(np.mod(p - self.unstable + 0.5 * self.period, self.period)
                      - 0.5 * self.period).min(axis=-1)

    def reduced(self, period, tol=1e-3):
        """The same map modulo a smaller period dividing ``self.period`` (part symmetry).

        Orientations that coincide modulo ``period`` within ``tol`` rad are merged (their
        circular mean), so that a nearly symmetric part keeps its symmetry.
        """
        ratio = self.period / period
        if abs(ratio - round(ratio)) > 1e-9:
            raise ValueError("the reduced period must divide the period")

        def merge(values):
            v = np.sort(np.mod(values, period))
            groups = [[v[0]]]
            for x in v[1:]:
                if x - groups[-1][-1] <= tol:
                    groups[-1].append(x)
                else:
                    groups.append([x])
            if len(groups) > 1 and groups[0][0] + period - groups[-1][-1] <= tol:
                groups[0] = [g - period for g in groups.pop()] + groups[0]
            return np.mod([np.mean(g) for g in groups], period)

        stable, unstable = merge(self.stable), merge(self.unstable)
        roots = np.concatenate([stable, unstable])
        slopes = np.concatenate([-np.ones(len(stable)), np.ones(len(unstable))])
        return SqueezeFunction.from_roots(roots, slopes, period)

    def intervals(self):
        """``(start, width, image)`` of each step (its full pre-image); the image is
        unwrapped to lie in ``(start, start + period)``, so images increase with the index."""
        u = self.unstable
        nxt = np.append(u[1:], u[0] + self.period)
        return u, nxt - u, u + np.mod(self.stable - u, self.period)


# ------------------------------------------------------------------ analyses
@dataclass
class Equilibrium:
    """An orientation equilibrium: relative orientation ``psi`` (rad, in [0, 2 pi)),
    centroid ``offset`` from the squeeze line (m, positive on its left) and stability."""

    psi: float
    offset: float
    stable: bool


@dataclass
class SqueezeAnalysis:
    """Turn and squeeze function of a part in a unit squeeze (§3.2-3.4)."""

    part: Part
    equilibria: list
    function: SqueezeFunction | None
    neutral: bool
    magnitude: float = 1.0

    def moment(self, psi):
        return squeeze_moment(self.part, psi, self.magnitude)[0]

    def turn(self, psi):
        """Turn function t(psi) in {-1, 0, 1} (Def. 4)."""
        m = self.moment(psi)
        scale = self.magnitude * self.part.mass.area * self.part.mass.radius
        return np.where(np.abs(m) <= 1e-12 * scale, 0, np.sign(m)).astype(int)


def _vertex_break_detector(part, offsets_of):
    clip = part.line_clip

    def breaks(xw):
        # a vertex changes side of the bisector between consecutive samples
        off = offsets_of(xw)
        out = np.zeros(len(xw) - 1, dtype=bool)
        n = len(xw)
        step = max(2, integrals.BLOCK_ELEMENTS // max(1, len(clip.ax)))
        for start in range(0, n - 1, step - 1):
            stop = min(n, start + step)
            v = clip.heights(-xw[start:stop])[2]
            side = v >= -off[start:stop, None]
            out[start : stop - 1] = np.any(side[:-1] != side[1:], axis=1)
        return out

    return breaks


def squeeze_analysis(part: Part, magnitude=1.0, samples=None) -> SqueezeAnalysis:
    """All orientation equilibria of ``part`` in a unit squeeze, over ``[0, 2 pi)``.

    Sampled over one period (pi) with at least ``samples`` points (default
    ``max(720, 4 n)``), subdivided where the bisector crosses a vertex or where a pair
    of roots could hide, refined to 1e-10 rad.

    Parameters
    ----------
    part : Part
    magnitude : float
        Force per area of the squeeze (N/m^2).
    samples : int, optional

    Returns
    -------
    SqueezeAnalysis
        The equilibria, their stability, and the turn and squeeze functions.

    Examples
    --------
    >>> from pff_ros.core import load_part, squeeze_analysis
    >>> a = squeeze_analysis(load_part("rect_3x1"))
    >>> a.part.name
    'rect_3x1'
    """
    n_samples = samples or max(720, 2 * part.n_vertices)
    known_x, known_off = [], []
    last = {}

    def guess(psi):
        if not known_x:
            return None
        x = np.concatenate(known_x)
        o = np.concatenate(known_off)
        # the bisector offset is anti-periodic: offset(psi + pi) = -offset(psi)
        xs = np.concatenate([x, x + math.pi])
        os_ = np.concatenate([o, -o])
        order = np.argsort(xs)
        return np.interp(np.mod(psi, 2 * math.pi), xs[order], os_[order], period=2 * math.pi)

    def fn(psi):
        if not known_x and len(psi) > 64:  # coarse pass first: continuation guesses for the rest
            fn(psi[::16])
        m, off = squeeze_moment(part, psi, magnitude, guess(psi))
        known_x.append(np.mod(psi, math.pi))
        known_off.append(np.where(np.mod(psi, 2 * math.pi) < math.pi, off, -off))
        last["x"], last["off"] = psi, off
        return m

    def offsets_of(xw):
        # the break test runs right after fn() on the sample grid: reuse its offsets;
        # the offset at psi + pi is minus the offset at psi
        if "x" in last and len(last["x"]) == len(xw) - 1 and np.array_equal(last["x"], xw[:-1]):
            return np.append(last["off"], -last["off"][0])
        return bisector_offsets(part, xw, guess(xw))[0]

    roots = periodic_roots(
        fn,
        math.pi,
        n_samples,
        breaks=_vertex_break_detector(part, offsets_of),
        scale=abs(magnitude) * part.mass.area * part.mass.radius,
    )
    if roots.neutral:
        return SqueezeAnalysis(part, [], None, True, magnitude)
    offsets = bisector_offsets(part, roots.x, guess(roots.x))[0]
    eqs = []
    for shift, sign in ((0.0, 1.0), (math.pi, -1.0)):
        for x, sl, off in zip(roots.x, roots.slope, offsets):
            eqs.append(Equilibrium(float(x + shift), float(sign * off), bool(sl < 0)))
    eqs.sort(key=lambda e: e.psi)
    func = SqueezeFunction.from_roots(roots.x, roots.slope, math.pi)
    return SqueezeAnalysis(part, eqs, func, False, magnitude)


def unbalanced_offsets(part: Part, psi, imbalance, guess=None):
    """Translation equilibria in an unbalanced squeeze of ``imbalance`` ``c``
    (:func:`~pff_ros.core.fields.fields.unbalanced_squeeze`): the centroid offsets (m,
    positive left of the line) at which the line leaves ``(1 - c) / 2`` of the area on
    its left, the stronger side's when ``c > 0``.  ``(offset, qu)`` per orientation."""
    offset, _, qu = _bisect(part, psi, guess, 1e-13, 80, 0.5 * (1.0 - float(imbalance)))
    return offset, qu


def unbalanced_squeeze_function(part: Part, imbalance, samples=None):
    """The squeeze function of ``part`` in an unbalanced squeeze: a monotone step map of
    period 2 pi, or None when the moment vanishes at every orientation.

    One side of the line pushes ``(1 + c) / (1 - c)`` times as hard as the other
    (``imbalance`` ``c`` in (-1, 1), 0 a squeeze), so the part comes to rest with the
    line cutting ``(1 - c) / 2`` of its area off on the stronger side.  Turned by a half
    turn the part puts its other side there: unlike a squeeze's (period pi), the map
    tells orientations a half turn apart for a part without 2-fold symmetry, as a push
    against a wall does (the limit ``c -> 1``), with no wall and no friction.  The
    field adds a constant force to a squeeze, which exerts no moment about the centroid:
    the moment is the squeeze's, ``-2 m qu``, at the offset where the forces balance.

    Parameters
    ----------
    part : Part
    imbalance : float
        ``c``, in (-1, 1).
    samples : int, optional
        Orientations sampled over the period (default ``max(1440, 4 n)``), subdivided
        where the line crosses a vertex or where a pair of roots could hide.

    Returns
    -------
    SqueezeFunction or None
        Relative orientations ``psi = theta - alpha`` (rad) for a line at ``alpha``.

    Examples
    --------
    >>> from pff_ros.core import load_part
    >>> f = unbalanced_squeeze_function(load_part("triangle"), 0.5)
    >>> round(f.period, 6), f.n > 0
    (6.283185, True)
    """
    c = float(imbalance)
    if not -1.0 < c < 1.0:
        raise ValueError(f"unbalanced squeeze: the imbalance must lie in (-1, 1), got {c!r}")

    def fn(psi):
        return -2.0 * unbalanced_offsets(part, psi, c)[1]

    def offsets_of(xw):
        return unbalanced_offsets(part, xw, c)[0]

    roots = periodic_roots(fn, TWO_PI, samples or max(1440, 4 * part.n_vertices),
                           breaks=_vertex_break_detector(part, offsets_of),
                           scale=part.mass.area * part.mass.radius)
    if roots.neutral:
        return None
    return SqueezeFunction.from_roots(roots.x, roots.slope, TWO_PI)


def symmetry_period(part: Part, field_period=math.pi, tol=1e-3):
    """Period of orientation up to the part's and the field's symmetry: 2 pi / lcm(k, 2)
    for a squeeze-type field (field period pi) and a k-fold symmetric part."""
    k = part.symmetry_order(tol)
    f = int(round(TWO_PI / field_period))
    return TWO_PI / (k * f // math.gcd(k, f)), k


# ----------------------------------------------------------- parallel-jaw gripper
def gripper_width(part: Part, psi):
    """Width of the part's convex hull between jaws parallel to the line, for
    relative orientations ``psi`` (the diameter function, Goldberg 1993)."""
    hull = np.asarray(part.geometry.convex_hull.exterior.coords)[:-1] - part.mass.centroid
    psi = np.atleast_1d(np.asarray(psi, dtype=float))
    proj = np.sin(psi)[:, None] * hull[None, :, 0] + np.cos(psi)[:, None] * hull[None, :, 1]
    return proj.max(axis=1) - proj.min(axis=1)


def gripper_squeeze_function(part: Part) -> SqueezeFunction:
    """Squeeze function of a frictionless parallel-jaw gripper (Goldberg 1993): the part
    turns to decrease its width, in O(m log m) for a hull of m vertices.

    The width is ``(h_top - h_bottom) . (sin psi, cos psi)`` for the antipodal pair of
    hull vertices touching the jaws (rotating calipers: each found by binary search over
    the hull's sorted edge normals).  The pair changes only where a hull edge lies flush
    with a jaw; between two such orientations the width is the concave sinusoid
    ``|d| cos(psi - atan2(d_x, d_y))``, so its one interior maximum (unstable) is in
    closed form, and the minima (stable) are the flush orientations where the width
    falls on the left and rises on the right."""
    hull = np.asarray(part.geometry.convex_hull.exterior.coords)[:-1] - part.mass.centroid
    if np.sum(cross2(hull, np.roll(hull, -1, axis=0))) < 0:
        hull = hull[::-1]
    e = np.roll(hull, -1, axis=0) - hull
    # outward normal angle of edge i (from hull[i] to hull[i+1]), unwrapped increasing
    beta = np.unwrap(np.arctan2(-e[:, 0], e[:, 1]))
    flush = np.unique(np.mod(-np.arctan2(e[:, 1], e[:, 0]), math.pi))
    keep = np.append(np.diff(flush) > 1e-12, True)
    if len(flush) > 1 and flush[0] + math.pi - flush[-1] <= 1e-12:
        keep[-1] = False
    flush = flush[keep]
    ends = np.append(flush[1:], flush[0] + math.pi)
    mid = 0.5 * (flush + ends)

    def support_vertex(phi):
        # hull[i + 1] is extreme for normal directions between beta[i] and beta[i + 1]
        rel = beta[0] + np.mod(phi - beta[0], TWO_PI)
        i = np.searchsorted(beta, rel, side="right") - 1
        return hull[(i + 1) % len(hull)]

    phi = 0.5 * math.pi - mid  # the jaw normal (sin psi, cos psi) at angle phi
    d = support_vertex(phi) - support_vertex(phi + math.pi)
    peak = np.arctan2(d[:, 0], d[:, 1])  # width maximum of this piece's sinusoid
    offset = np.mod(peak - mid + math.pi, TWO_PI) - math.pi  # in [-pi, pi)
    half = 0.5 * (ends - flush)
    inside = np.abs(offset) < half
    unstable = np.mod(mid[inside] + offset[inside], math.pi)
    # a piece falls at its right end when its peak is left of it, and rises at its left
    # end when its peak is right of it; a flush orientation is stable between the two
    falls_at_end = offset < half
    rises_at_start = offset > -half
    stable = flush[np.roll(falls_at_end, 1) & rises_at_start]
    roots = np.concatenate([stable, unstable])
    slopes = np.concatenate([-np.ones(len(stable)), np.ones(len(unstable))])
    return SqueezeFunction.from_roots(roots, slopes, math.pi)


# ----------------------------------------------------------- radial + squeeze (§6.1)
def pivot_point(part: Part):
    """The pivot v of the part in a unit radial field (Property 1): the minimiser of
    ``int |p - v| dA`` over body points v (the area's geometric median), by BFGS with
    the exact gradient (the lifted radial force of a field centred at v).

    Returns
    -------
    v : ndarray (2,)
        Body-frame pivot (m).
    stiffness : float
        Smallest eigenvalue of the Hessian ``int (I - u u^T) / |p - v| dA`` (m): a
        displacement d of the pivot from the centre costs a radial force >= stiffness*d
        for small d.
    """
    from scipy.optimize import minimize

    identity = np.zeros((1, 3))

    def value_grad(v):
        # d/dv int |p - v| dA = -int (p - v)/|p - v| dA, which is the lifted unit radial
        # force of a field centred at v
        field = Radial(v)
        return field.lifted_potential(part, identity)[0], field.lift(part, identity).force[0]

    res = minimize(
        value_grad,
        part.mass.centroid.copy(),
        jac=True,
        method="BFGS",
        options={"gtol": 1e-14 * part.mass.area},
    )
    v = res.x
    h = 1e-6 * part.mass.radius
    hess = np.empty((2, 2))
    for i in range(2):
        e = np.zeros(2)
        e[i] = h
        hess[:, i] = (value_grad(v + e)[1] - value_grad(v - e)[1]) / (2 * h)
    return v, float(np.linalg.eigvalsh(0.5 * (hess + hess.T)).min())


def poses_with_pivot_at(part: Part, pivot_body, centre, theta):
    """Body-origin poses that put the body point ``pivot_body`` at ``centre``."""
    theta = np.atleast_1d(np.asarray(theta, dtype=float))
    c, s = np.cos(theta), np.sin(theta)
    rv = np.column_stack(
        [c * pivot_body[0] - s * pivot_body[1], s * pivot_body[0] + c * pivot_body[1]]
    )
    return np.column_stack([np.asarray(centre) - rv, theta])


def radial_squeeze_moment(part: Part, pivot_body, psi, magnitude=1.0):
    """Moment about the pivot of a unit squeeze (line through the origin along +x) on the
    part held with its pivot at the origin, at relative orientations ``psi`` (§6.1):
    ``M_c + (p_c - v) x F`` — the radial field adds no moment about its own centre."""
    poses = poses_with_pivot_at(part, pivot_body, (0.0, 0.0), psi)
    w = Squeeze(0.0, magnitude=magnitude).lift(part, poses)
    arm = part.centroid_world(poses)
    return w.moment + cross2(arm, w.force)


@dataclass
class RadialSqueezeAnalysis:
    part: Part
    pivot: np.ndarray
    stiffness: float
    equilibria: list
    function: SqueezeFunction | None
    neutral: bool

    def pivot_bound(self, delta):
        """Bound on the pivot's distance from the centre in R + delta S (m):
        ``delta * A / stiffness`` (the squeeze force is at most ``delta * A``)."""
        return delta * self.part.mass.area / self.stiffness


def radial_squeeze_analysis(part: Part, samples=None) -> RadialSqueezeAnalysis:
    """Orientation equilibria of the part pinned at its pivot under a squeeze (the
    delta -> 0 limit of R + delta S; Prop. 13), with the squeeze function."""
    pivot, stiffness = pivot_point(part)
    n_samples = samples or max(720, 4 * part.n_vertices)

    def fn(psi):
        return radial_squeeze_moment(part, pivot, psi)

    roots = periodic_roots(fn, math.pi, n_samples, scale=part.mass.area * part.mass.radius)
    if roots.neutral:
        return RadialSqueezeAnalysis(part, pivot, stiffness, [], None, True)
    eqs = []
    for shift in (0.0, math.pi):
        poses = poses_with_pivot_at(part, pivot, (0.0, 0.0), roots.x + shift)
        offs = part.centroid_world(poses)[:, 1]
        for x, sl, off in zip(roots.x, roots.slope, offs):
            eqs.append(Equilibrium(float(x + shift), float(off), bool(sl < 0)))
    eqs.sort(key=lambda e: e.psi)
    return RadialSqueezeAnalysis(
        part,
        pivot,
        stiffness,
        eqs,
        SqueezeFunction.from_roots(roots.x, roots.slope, math.pi),
        False,
    )


# ----------------------------------------------------------- elliptic (§7)
def elliptic_equilibria(part: Part, gains, angle=0.0, tol=1e-9):
    """Equilibrium orientations of a part in an elliptic field: the centroid at the
    centre and the principal axes along the field's axes.  The major axis settles along
    the weaker gain (stable); along the stronger gain it is unstable.  Returns
    ``(equilibria, neutral)``; neutral when the part's second moments are isotropic."""
    a, b = gains
    m1, m2 = part.mass.principal_moments
    if abs(m1 - m2) <= tol * (m1 + m2) or abs(a - b) <= tol * max(abs(a), abs(b)):
        return [], True
    weak_axis = angle if a < b else angle + 0.5 * math.pi
    base = weak_axis - part.mass.principal_angle
    eqs = [
        Equilibrium(float(np.mod(base + k * 0.5 * math.pi, TWO_PI)), 0.0, k % 2 == 0)
        for k in range(4)
    ]
    eqs.sort(key=lambda e: e.psi)
    return eqs, False


# ----------------------------------------------------------- total equilibria
def total_equilibria(field, part: Part, guesses, dynamics=None):
    """Refine approximate equilibrium poses of ``field`` into exact total equilibria
    (lifted force and moment zero) and classify them by the eigenvalues of the
    first-order dynamics' Jacobian (stable: all real parts negative).

    Parameters
    ----------
    field : Field
    part : Part
    guesses : array_like (K, 3)
        Body-origin poses near equilibria.

    Returns
    -------
    list of ``(pose (3,), stable, residual)``
    """
    from scipy.optimize import root

    from ..physics.dynamics import Dynamics

    dyn = dynamics or Dynamics()
    area, r = part.mass.area, part.mass.radius

    def rhs(z):
        pose = part.pose_from_centroid([z[:2]], [z[2]])
        w = field.lift(part, pose)
        return np.array(
            [
                *(dyn.translational_mobility * w.force[0] / area),
                dyn.rotational_mobility * w.moment[0] / part.mass.polar_moment * r,
            ]
        )

    out = []
    for g in np.atleast_2d(guesses):
        z0 = np.array([*part.centroid_world([g])[0], g[2]])
        sol = root(rhs, z0, method="hybr", options={"xtol": 1e-13})
        z = sol.x
        h = np.array([1e-7 * r, 1e-7 * r, 1e-7])
        jac = np.column_stack(
            [
                (rhs(z + h[j] * np.eye(3)[j]) - rhs(z - h[j] * np.eye(3)[j])) / (2 * h[j])
                for j in range(3)
            ]
        )
        stable = bool(np.all(np.linalg.eigvals(jac).real < 0))
        pose = part.pose_from_centroid([z[:2]], [z[2]])[0]
        pose[2] = np.mod(pose[2], TWO_PI)
        out.append((pose, stable, float(np.abs(rhs(z)).max())))
    return out


def radial_squeeze_equilibria(part: Part, delta, angle=0.0):
    """Total equilibria of R + delta S (centre at the origin, squeeze line through it at
    ``angle``): the pinned analysis gives the guesses, :func:`total_equilibria` the exact
    poses.  Returns a list of :class:`Equilibrium` with absolute ``psi`` (body rotation)
    and the centroid's signed offset from the squeeze line."""
    an = radial_squeeze_analysis(part)
    if an.neutral:
        return []
    field = Radial((0.0, 0.0)) + delta * Squeeze(angle)
    guesses = poses_with_pivot_at(
        part, an.pivot, (0.0, 0.0), [e.psi + angle for e in an.equilibria]
    )
    normal = np.array([-math.sin(angle), math.cos(angle)])
    eqs = []
    for pose, stable, _ in total_equilibria(field, part, guesses):
        offset = float(part.centroid_world([pose])[0] @ normal)
        eqs.append(Equilibrium(float(pose[2]), offset, stable))
    eqs.sort(key=lambda e: e.psi)
    return eqs
