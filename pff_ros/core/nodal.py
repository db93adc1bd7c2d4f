"""Exact lifted force and moment of a vibratory plate's nodal-line field (§2.2).

The field pulls with unit force toward the nearest point of a polyline, so its potential
is ``U = m dist(p, curve)`` and, for any part, ``F = -oint U n ds`` and
``M = -oint U (p - p_c) x n ds`` (boundary integrals, exact for a Lipschitz potential).

The plane splits into the polyline's nearest-feature regions: a half-slab on each side
of every segment (U is the distance to the segment's line, linear) and a wedge at every
vertex (U is the distance to the vertex).  Each boundary edge of the part is cut where it
crosses a region boundary - the perpendiculars at the segments' ends, the segments' lines
and the bisectors between adjacent segments - and on each piece the integrals of U and
t U are closed forms (polynomials; for a vertex, ``int sqrt(tau^2 + k^2)``).  That is
exact wherever the regions of adjacent features are all that meet: outside the *overlap
zone*, where candidate regions of non-adjacent features overlap (far on the inner side of
a strongly bent curve, computed once per curve with shapely).  Poses whose part reaches
into that zone are reported so the caller can integrate them otherwise.
"""

from __future__ import annotations

import numpy as np
import shapely
from shapely.geometry import Polygon

from .part import Part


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
        self.zone = []
        for nu, kappa in self._ties():
            normals.append(nu)
            offsets.append(kappa)
        self.line_normals = np.array(normals)
        self.line_offsets = np.array(offsets)
        self.zone = np.array(self.zone, dtype=object)  # convex pieces (they may overlap)

    def _ties(self):
        """Lines where two features whose candidate regions overlap are equally far
        (two segments: a bisector of their lines; two vertices: the perpendicular
        bisector).  A vertex region overlapping a segment region (a parabolic tie) goes
        into the overlap zone instead."""
        c, d, n = self.vertices, self.d, self.n
        extent = float(np.ptp(c, axis=0).max())
        lo, hi = c.min(axis=0) - 2.0 * extent, c.max(axis=0) + 2.0 * extent
        self.box = (lo, hi)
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
                        yield nu, sa * n[ia] @ c[ia] - sb * n[ib] @ c[ib]
                elif ka == kb == "vertex":  # |p - v_a| = |p - v_b|
                    va, vb = c[ia], c[ib]
                    yield 2.0 * (vb - va), vb @ vb - va @ va
                else:
                    self.zone.append(Polygon(overlap))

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
    def lift(self, part: Part, poses, magnitude=1.0):
        """Force (P, 2) and moment (P,) of the unit-force nodal field times ``magnitude``,
        exact for the poses :meth:`exact_for` accepts."""
        poses = np.atleast_2d(np.asarray(poses, dtype=float))
        n_poses = len(poses)
        a, b = part.edges
        wa = part.world_points(a, poses)  # (P, E, 2)
        e = part.world_points(b, poses) - wa
        n_edges = wa.shape[1]
        # where each edge crosses each region boundary
        num = self.line_offsets[None, None, :] - wa @ self.line_normals.T
        den = e @ self.line_normals.T
        with np.errstate(divide="ignore", invalid="ignore"):
            t = num / den
        cut = (t > 0.0) & (t < 1.0)
        pe = np.arange(n_poses * n_edges).reshape(n_poses, n_edges)
        t_all = np.concatenate([np.zeros(pe.size), np.ones(pe.size), t[cut]])
        crossed = np.broadcast_to(pe[..., None], t.shape)[cut]
        pe_all = np.concatenate([pe.ravel(), pe.ravel(), crossed])
        order = np.lexsort((t_all, pe_all))
        t_all, pe_all = t_all[order], pe_all[order]
        piece = np.flatnonzero(pe_all[:-1] == pe_all[1:])
        t0, t1, k = t_all[piece], t_all[piece + 1], pe_all[piece]
        wa_f = wa.reshape(-1, 2)[k]
        e_f = e.reshape(-1, 2)[k]
        mid = wa_f + (0.5 * (t0 + t1))[:, None] * e_f
        kind, index = self._nearest(mid)
        i0, i1 = self._integrals(wa_f, e_f, t0, t1, kind, index)
        p_idx = k // n_edges
        pc = part.centroid_world(poses)[p_idx]
        alpha = ((wa_f - pc) * e_f).sum(-1)
        beta = (e_f * e_f).sum(-1)
        fx = np.bincount(p_idx, -i0 * e_f[:, 1], minlength=n_poses)
        fy = np.bincount(p_idx, i0 * e_f[:, 0], minlength=n_poses)
        mz = np.bincount(p_idx, alpha * i0 + beta * i1, minlength=n_poses)
        return magnitude * np.column_stack([fx, fy]), magnitude * mz

    def _nearest(self, q):
        """Nearest feature of points ``q`` (N, 2): kind 0 a segment's left side, 1 its
        right side, 2 a vertex; and the segment or vertex index."""
        rel = q[:, None, :] - self.vertices[None, :-1, :]
        along = (rel * self.d[None]).sum(-1)
        lam = np.clip(along, 0.0, self.length[None])
        near = self.vertices[None, :-1, :] + lam[..., None] * self.d[None]
        d2 = ((q[:, None, :] - near) ** 2).sum(-1)
        seg = d2.argmin(axis=1)
        rows = np.arange(len(q))
        lam_s = lam[rows, seg]
        at_start = lam_s <= 0.0
        at_end = lam_s >= self.length[seg]
        side = (rel[rows, seg] * self.n[seg]).sum(-1)
        kind = np.where(at_start | at_end, 2, np.where(side >= 0, 0, 1))
        index = np.where(at_start, seg, np.where(at_end, seg + 1, seg))
        return kind, index

    def _integrals(self, a, e, t0, t1, kind, index):
        """``int U dt`` and ``int t U dt`` over [t0, t1] of ``p = a + t e`` (U without m)."""
        i0 = np.zeros(len(t0))
        i1 = np.zeros(len(t0))
        seg = kind < 2
        if seg.any():
            j = index[seg]
            sign = np.where(kind[seg] == 0, 1.0, -1.0)
            s0 = ((a[seg] - self.vertices[j]) * self.n[j]).sum(-1)
            s1 = (e[seg] * self.n[j]).sum(-1)
            u, v = t0[seg], t1[seg]
            d1, d2, d3 = v - u, v * v - u * u, v**3 - u**3
            i0[seg] = sign * (s0 * d1 + 0.5 * s1 * d2)
            i1[seg] = sign * (0.5 * s0 * d2 + s1 * d3 / 3.0)
        vert = ~seg
        if vert.any():
            w = a[vert] - self.vertices[index[vert]]
            ev = e[vert]
            ll = (ev * ev).sum(-1)
            length = np.sqrt(ll)
            centre = (w * ev).sum(-1) / ll
            k2 = np.maximum((w * w).sum(-1) / ll - centre * centre, 0.0)
            k = np.sqrt(k2)
            safe_k = np.where(k > 0, k, 1.0)

            def g(tau):
                root = np.sqrt(tau * tau + k2)
                log = np.where(k > 0, k2 * np.arcsinh(tau / safe_k), 0.0)
                return 0.5 * (tau * root + log), (tau * tau + k2) * root / 3.0

            g0, h0 = g(t0[vert] + centre)
            g1, h1 = g(t1[vert] + centre)
            i0[vert] = length * (g1 - g0)
            i1[vert] = length * ((h1 - h0) - centre * (g1 - g0))
        return i0, i1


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
