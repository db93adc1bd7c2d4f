"""Exact lifted force, moment and potential of a vibratory plate's nodal-line field (§2.2).

The field pulls with unit force toward the nearest point of a polyline, so its potential
is ``U = m dist(p, curve)`` and, for any part, ``F = -oint U n ds`` and
``M = -oint U (p - p_c) x n ds`` (boundary integrals, exact for a Lipschitz potential).

The plane splits into the polyline's nearest-feature regions: a half-slab on each side
of every segment (U is the distance to the segment's line, linear) and a wedge at every
vertex (U is the distance to the vertex).  Each boundary edge of the part is cut where it
crosses a region boundary - the perpendiculars at the segments' ends, the segments' lines
and the lines where two overlapping candidate regions are equally far (a bisector of two
segments' lines, the perpendicular bisector of two vertices) - and on each piece the
integrals of U and t U are closed forms (polynomials; for a vertex,
``int sqrt(tau^2 + k^2)``).  That is exact outside the *overlap zone*, where a vertex's
candidate region overlaps a segment's and they tie on a parabola (far on the inner side
of a strongly bent curve; found once per curve by clipping convex regions).  Poses whose
part reaches into that zone are reported so the caller can integrate them otherwise.
"""

from __future__ import annotations

import numpy as np
import shapely
from shapely.geometry import Polygon

from ..geometry import integrals
from ..geometry.part import Part, dot2


class NodalGeometry:
    """A polyline's region boundaries and overlap zone, for exact nodal lifts.

    Parameters
    ----------
    curve : array_like (K, 2)
        Polyline vertices (m), K >= 2; repeated consecutive points are dropped.
    """

    def __init__(self, curve):
        c = np.asarray(curve, dtype=float)
        keep = np.append(True, np.any(np.diff(c, axis=0) != 0.0, axis=1))
        c = c[keep]
        if len(c) < 2:
            raise ValueError("nodal field: the curve needs two distinct points")
        self.vertices = c
        seg = np.diff(c, axis=0)
        self.length = np.hypot(seg[:, 0], seg[:, 1])
        self.d = seg / self.length[:, None]
        self.n = np.column_stack([-self.d[:, 1], self.d[:, 0]])
        normals, offsets = [], []
        for i in range(len(seg)):
            for point in (c[i], c[i + 1]):  # perpendiculars at both ends
                normals.append(self.d[i])
                offsets.append(self.d[i] @ point)
            normals.append(self.n[i])  # the segment's line: the side changes
            offsets.append(self.n[i] @ c[i])
        self.box, self.ties, zone = self._ties()
        for nu, kappa, _, _ in self.ties:
            normals.append(nu)
            offsets.append(kappa)
        self.line_normals = np.array(normals)
        self.line_offsets = np.array(offsets)
        self.zone = np.array(zone, dtype=object)  # convex pieces (they may overlap)

    def _ties(self):
        """``(frame, ties, zone)``: the frame (lo, hi) the analysis covers; the lines where
        two features whose candidate regions overlap are equally far, as ``(normal, offset,
        feature a, feature b)`` with ``feature = (kind, index, side)`` (two segments: a
        bisector of their lines; two vertices: the perpendicular bisector); and the
        overlaps of a vertex's region with a segment's (parabolic ties) as polygons."""
        c, d, n = self.vertices, self.d, self.n
        extent = float(np.ptp(c, axis=0).max())
        lo, hi = c.min(axis=0) - 2.0 * extent, c.max(axis=0) + 2.0 * extent
        ties, zone = [], []
        # candidate regions as half-planes (normal, point): {p : normal . (p - point) >= 0}
        regions = []  # (kind, index, side, half-planes)
        for i in range(len(d)):
            slab = [(d[i], c[i]), (-d[i], c[i + 1])]
            for side in (1.0, -1.0):
                regions.append(("seg", i, side, slab + [(side * n[i], c[i])]))
        regions.append(("vertex", 0, 0, [(-d[0], c[0])]))
        regions.append(("vertex", len(d), 0, [(d[-1], c[-1])]))
        for i in range(1, len(d)):
            regions.append(("vertex", i, 0, [(d[i - 1], c[i]), (-d[i], c[i])]))
        frame = np.array([lo, [hi[0], lo[1]], hi, [lo[0], hi[1]]])
        tiny = 1e-12 * extent * extent
        for a in range(len(regions)):
            for b in range(a + 1, len(regions)):
                ka, ia, sa, ha = regions[a]
                kb, ib, sb, hb = regions[b]
                overlap = _clip_convex(frame, ha + hb)
                if len(overlap) < 3 or _area(overlap) <= tiny:
                    continue
                if ka == kb == "seg":  # sa n_a . (p - c_a) = sb n_b . (p - c_b)
                    nu = sa * n[ia] - sb * n[ib]
                    if np.linalg.norm(nu) > 1e-12:
                        ties.append((nu, sa * n[ia] @ c[ia] - sb * n[ib] @ c[ib],
                                     (ka, ia, sa), (kb, ib, sb)))
                elif ka == kb == "vertex":  # |p - v_a| = |p - v_b|
                    va, vb = c[ia], c[ib]
                    ties.append((2.0 * (vb - va), vb @ vb - va @ va, (ka, ia, sa), (kb, ib, sb)))
                else:
                    zone.append(Polygon(overlap))
        return (lo, hi), ties, zone

    def exact_for(self, part: Part, poses):
        """Boolean (P,): the part at each pose stays outside the overlap zone and inside
        the frame, so :meth:`lift` is exact there."""
        centre = part.centroid_world(poses)
        r = part.mass.radius * (1.0 + 1e-9)
        lo, hi = self.box
        inside = np.all((centre - r > lo) & (centre + r < hi), axis=1)
        if len(self.zone) == 0:
            return inside
        gap = shapely.distance(shapely.points(centre)[:, None], self.zone[None, :]).min(axis=1)
        return inside & (gap > r)

    # ------------------------------------------------------------ the lift
    def _pieces(self, wa, e):
        """The boundary edges (world starts ``wa`` and vectors ``e``, (P, E, 2)) cut at
        every region boundary: per piece the pose index, the edge's start and vector,
        ``[t0, t1]`` and the nearest feature."""
        n_poses, n_edges = wa.shape[:2]
        # where each edge crosses each region boundary
        num = self.line_offsets[None, None, :] - wa @ self.line_normals.T
        den = e @ self.line_normals.T
        with np.errstate(divide="ignore", invalid="ignore"):
            t = num / den
        cut = (t > 0.0) & (t < 1.0)
        pe = np.arange(n_poses * n_edges).reshape(n_poses, n_edges)
        crossed = np.broadcast_to(pe[..., None], t.shape)[cut]
        t0, t1, k = _split(np.zeros(pe.size), np.ones(pe.size), crossed, t[cut])
        e_f = e.reshape(-1, 2)[k]
        real = np.any(e_f != 0.0, axis=1)  # a repeated vertex makes an edge of no length
        t0, t1, k, e_f = t0[real], t1[real], k[real], e_f[real]
        wa_f = wa.reshape(-1, 2)[k]
        mid = wa_f + (0.5 * (t0 + t1))[:, None] * e_f
        kind, index = self._nearest(mid)
        return k // n_edges, wa_f, e_f, t0, t1, kind, index

    def lift(self, part: Part, poses, magnitude=1.0):
        """Force (P, 2) and moment (P,) of the unit-force nodal field times ``magnitude``,
        exact for the poses :meth:`exact_for` accepts."""
        poses = np.atleast_2d(np.asarray(poses, dtype=float))
        n_poses = len(poses)
        p_idx, wa_f, e_f, t0, t1, kind, index = self._pieces(*_world_edges(part, poses))
        i0, i1 = self._integrals(wa_f, e_f, t0, t1, kind, index)
        pc = part.centroid_world(poses)[p_idx]
        alpha = dot2(wa_f - pc, e_f)
        beta = dot2(e_f, e_f)
        fx = np.bincount(p_idx, -i0 * e_f[:, 1], minlength=n_poses)
        fy = np.bincount(p_idx, i0 * e_f[:, 0], minlength=n_poses)
        mz = np.bincount(p_idx, alpha * i0 + beta * i1, minlength=n_poses)
        return magnitude * np.column_stack([fx, fy]), magnitude * mz

    def potential(self, part: Part, poses, magnitude=1.0):
        """Lifted potential ``U_P = m int_P dist dA`` (J per unit magnitude area), exact
        for the poses :meth:`exact_for` accepts.

        Divergence theorem with ``V = U w / 2`` on a segment's side and ``V = U w / 3`` in
        a vertex's wedge (``w = p - nearest point``, so ``div V = U``): V is continuous
        across the perpendiculars (w runs along them) and the segments' lines (U = 0), so
        ``int_P U dA`` is the flux of V through the boundary plus, where two features tie
        inside the part (a bisector of two lines, the perpendicular bisector of two
        vertices), the flux of its jump: ``U^2 |mu| / 2`` or ``U |v_b - v_a| / 3`` per
        unit length of the tie."""
        poses = np.atleast_2d(np.asarray(poses, dtype=float))
        n_poses = len(poses)
        edges = _world_edges(part, poses)
        p_idx, wa, e, t0, t1, kind, index = self._pieces(*edges)
        nrm = np.column_stack([e[:, 1], -e[:, 0]])  # outward normal times |e|
        flux = np.zeros(len(t0))
        seg = kind < 2
        if seg.any():
            sign, s0, s1, j = self._side_distance(wa, e, kind, index, seg)
            u, v = t0[seg], t1[seg]
            sq = s0 * s0 * (v - u) + s0 * s1 * (v * v - u * u) + s1 * s1 * (v**3 - u**3) / 3.0
            flux[seg] = 0.5 * sign * sq * dot2(self.n[j], nrm[seg])
        vert = ~seg
        if vert.any():
            i0, _ = self._integrals(wa[vert], e[vert], t0[vert], t1[vert], kind[vert],
                                    index[vert])
            kappa = dot2(wa[vert] - self.vertices[index[vert]], nrm[vert])
            flux[vert] = kappa * i0 / 3.0
        total = np.bincount(p_idx, flux, minlength=n_poses)
        for tie in self.ties:
            total += self._tie_flux(*edges, tie)
        return magnitude * total

    def _tie_flux(self, wa, e, tie):
        """Per pose, the flux of V's jump through the part's chords of a tie line (the
        part's world edges: starts ``wa`` and vectors ``e``, (P, E, 2))."""
        nu, kappa, fa, fb = tie
        norm = float(np.hypot(*nu))
        unit = nu / norm
        along = np.array([-unit[1], unit[0]])
        base = unit * (kappa / norm)
        n_poses = len(wa)
        ha = wa @ unit - kappa / norm
        hb = ha + e @ unit
        cross = (ha >= 0) != (hb >= 0)
        pi, ei = np.nonzero(cross)
        if pi.size == 0:
            return np.zeros(n_poses)
        t = ha[pi, ei] / (ha[pi, ei] - hb[pi, ei])
        s = ((wa[pi, ei] + t[:, None] * e[pi, ei]) - base) @ along
        order = np.lexsort((s, pi))
        pi, s = pi[order], s[order]
        first = np.r_[0, np.flatnonzero(np.diff(pi)) + 1]
        rank = np.arange(len(pi)) - np.repeat(first, np.diff(np.r_[first, len(pi)]))
        start = np.flatnonzero((rank % 2 == 0) & (np.r_[pi[1:], -1] == pi))
        lo, hi, owner = s[start], s[start + 1], pi[start]  # inside the part between
        # cut the chords where other region boundaries cross the tie line
        den = self.line_normals @ along
        with np.errstate(divide="ignore", invalid="ignore"):
            marks = (self.line_offsets - self.line_normals @ base) / den
        marks = np.sort(marks[np.isfinite(marks)])
        inner = (marks[None, :] > lo[:, None]) & (marks[None, :] < hi[:, None])
        ci, mi = np.nonzero(inner)
        s0, s1, chord = _split(lo, hi, ci, marks[mi])
        mid = base + (0.5 * (s0 + s1))[:, None] * along
        active = self._tie_active(mid, fa, fb)
        s0, s1, chord = s0[active], s1[active], chord[active]
        if fa[0] == "seg":  # U = side * n_a . (p - c_a), linear in s
            na, ca = fa[2] * self.n[fa[1]], self.vertices[fa[1]]
            u0 = na @ (base - ca)
            u1 = na @ along
            sq = u0 * u0 * (s1 - s0) + u0 * u1 * (s1**2 - s0**2) + u1 * u1 * (s1**3 - s0**3) / 3
            mu = float(np.hypot(*(fa[2] * self.n[fa[1]] - fb[2] * self.n[fb[1]])))
            flux = 0.5 * mu * sq
        else:  # U = |p - v_a|
            va, vb = self.vertices[fa[1]], self.vertices[fb[1]]
            w = base - va
            centre = w @ along
            k2 = max(float(w @ w - centre * centre), 0.0)
            flux = float(np.hypot(*(vb - va))) / 3.0 * (
                _root_integral(s1 + centre, k2) - _root_integral(s0 + centre, k2)
            )
        return np.bincount(owner[chord], flux, minlength=n_poses)

    def _tie_active(self, q, fa, fb):
        """Whether the tie of features ``fa`` and ``fb`` is where the distance is taken at
        points ``q`` on its line: both candidate regions hold q, and nothing is nearer."""
        dist = integrals.polyline_distance(q, self.vertices)[0]
        ok = np.ones(len(q), dtype=bool)
        for kind, i, side in (fa, fb):  # on the tie line both are equally far
            if kind == "seg":
                along = (q - self.vertices[i]) @ self.d[i]
                across = side * ((q - self.vertices[i]) @ self.n[i])
                ok &= (along >= 0) & (along <= self.length[i]) & (across >= 0)
        kind, i, side = fa
        own = (side * ((q - self.vertices[i]) @ self.n[i]) if kind == "seg"
               else np.hypot(*(q - self.vertices[i]).T))
        return ok & (own <= dist * (1.0 + 1e-9) + 1e-15)

    def _nearest(self, q):
        """Nearest feature of points ``q`` (N, 2): kind 0 a segment's left side, 1 its
        right side, 2 a vertex; and the segment or vertex index."""
        rel = q[:, None, :] - self.vertices[None, :-1, :]
        along = dot2(rel, self.d[None])
        lam = np.clip(along, 0.0, self.length[None])
        near = self.vertices[None, :-1, :] + lam[..., None] * self.d[None]
        gap = q[:, None, :] - near
        d2 = dot2(gap, gap)
        seg = d2.argmin(axis=1)
        rows = np.arange(len(q))
        lam_s = lam[rows, seg]
        at_start = lam_s <= 0.0
        at_end = lam_s >= self.length[seg]
        side = dot2(rel[rows, seg], self.n[seg])
        kind = np.where(at_start | at_end, 2, np.where(side >= 0, 0, 1))
        index = np.where(at_start, seg, np.where(at_end, seg + 1, seg))
        return kind, index

    def _side_distance(self, a, e, kind, index, seg):
        """For the pieces ``seg`` beside a segment: the side (+1 left), and the signed
        distance to the segment's line along ``p = a + t e`` as ``s0 + s1 t``."""
        j = index[seg]
        sign = np.where(kind[seg] == 0, 1.0, -1.0)
        s0 = dot2(a[seg] - self.vertices[j], self.n[j])
        s1 = dot2(e[seg], self.n[j])
        return sign, s0, s1, j

    def _integrals(self, a, e, t0, t1, kind, index):
        """``int U dt`` and ``int t U dt`` over [t0, t1] of ``p = a + t e`` (U without m)."""
        i0 = np.zeros(len(t0))
        i1 = np.zeros(len(t0))
        seg = kind < 2
        if seg.any():
            sign, s0, s1, _ = self._side_distance(a, e, kind, index, seg)
            u, v = t0[seg], t1[seg]
            d1, d2, d3 = v - u, v * v - u * u, v**3 - u**3
            i0[seg] = sign * (s0 * d1 + 0.5 * s1 * d2)
            i1[seg] = sign * (0.5 * s0 * d2 + s1 * d3 / 3.0)
        vert = ~seg
        if vert.any():
            w = a[vert] - self.vertices[index[vert]]
            ev = e[vert]
            ll = dot2(ev, ev)
            length = np.sqrt(ll)
            centre = dot2(w, ev) / ll
            k2 = np.maximum(dot2(w, w) / ll - centre * centre, 0.0)
            tau0, tau1 = t0[vert] + centre, t1[vert] + centre
            g = _root_integral(tau1, k2) - _root_integral(tau0, k2)
            r0, r1 = tau0 * tau0 + k2, tau1 * tau1 + k2
            h = r1 * np.sqrt(r1) / 3.0 - r0 * np.sqrt(r0) / 3.0
            i0[vert] = length * g
            i1[vert] = length * (h - centre * g)
        return i0, i1


def _root_integral(tau, k2):
    """``int sqrt(tau^2 + k^2) d tau`` (an antiderivative; arrays broadcast)."""
    root = np.sqrt(tau * tau + k2)
    k = np.sqrt(k2)
    with np.errstate(divide="ignore", invalid="ignore"):
        log = np.where(k > 0, k2 * np.arcsinh(tau / np.where(k > 0, k, 1.0)), 0.0)
    return 0.5 * (tau * root + log)


def _world_edges(part, poses):
    """The part's boundary edges at each pose: world starts and vectors, (P, E, 2)."""
    a, b = part.edges
    wa = part.world_points(a, poses)
    return wa, part.world_points(b, poses) - wa


def _split(lo, hi, owner, marks):
    """Intervals ``[lo_i, hi_i]`` cut at ``marks`` (each inside interval ``owner``):
    ``(start, end, interval)`` of every piece, in order."""
    n = len(lo)
    val = np.concatenate([lo, hi, marks])
    grp = np.concatenate([np.arange(n), np.arange(n), owner])
    order = np.lexsort((val, grp))
    val, grp = val[order], grp[order]
    piece = np.flatnonzero(grp[:-1] == grp[1:])
    return val[piece], val[piece + 1], grp[piece]


def _clip_convex(poly, halfplanes):
    """A convex polygon (K, 2) clipped by half-planes ``(normal, point)`` keeping
    ``normal . (p - point) >= 0`` (Sutherland-Hodgman)."""
    pts = np.asarray(poly, dtype=float)
    for normal, point in halfplanes:
        if len(pts) == 0:
            break
        h = (pts - point) @ normal
        nxt_pts, nxt_h = np.roll(pts, -1, axis=0), np.roll(h, -1)
        out = []
        for p, q, hp, hq in zip(pts, nxt_pts, h, nxt_h):
            if hp >= 0:
                out.append(p)
            if (hp >= 0) != (hq >= 0):
                out.append(p + (hp / (hp - hq)) * (q - p))
        pts = np.array(out).reshape(-1, 2)
    return pts


def _area(pts):
    x, y = pts[:, 0], pts[:, 1]
    return 0.5 * abs(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))
