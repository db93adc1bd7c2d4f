"""Integration kernels behind the lifted forces: exact where the field allows it.

All kernels are vectorised over poses and boundary edges and work on the part's
oriented boundary (exteriors counter-clockwise, holes clockwise) through Green's
theorem, so holes and disjoint pads need no special cases.
"""

from __future__ import annotations

import contextlib

import numpy as np
import shapely

#: Elements (poses x edges) handled per vectorised block; keeps arrays in cache.
BLOCK_ELEMENTS = 1 << 16


def pose_blocks(n_poses, n_edges):
    """Slices over poses such that each block holds about BLOCK_ELEMENTS pose-edges."""
    step = max(1, BLOCK_ELEMENTS // max(1, n_edges))
    for start in range(0, n_poses, step):
        yield slice(start, min(n_poses, start + step))


_COMPILED = []


def compiled():
    """:mod:`.compiled` (numba imported and its loops loaded at the first call), or None
    where numba is not installed: the numpy forms then run."""
    if not _COMPILED:
        try:
            from . import compiled as module
        except ImportError:
            module = None
        _COMPILED.append(module)
    return _COMPILED[0]


@contextlib.contextmanager
def numpy_forms():
    """Within the block every kernel runs its numpy form, as without numba (the
    benchmarks' baseline; the tests' second method)."""
    saved = list(_COMPILED)
    _COMPILED[:] = [None]
    try:
        yield
    finally:
        _COMPILED[:] = saved


def halfplane_moments(a, b, phi, offset, chord=False):
    """Area and first moments of the part on the positive side of a line, per pose.

    The part is given by its boundary edges ``a -> b`` (``(E, 2)``, relative to the
    centroid).  For pose ``k`` the line coordinates are
    ``u = cos(phi) x + sin(phi) y`` and ``v = -sin(phi) x + cos(phi) y + offset[k]``
    (``phi = line angle - part angle``, ``offset`` = signed distance of the
    centroid from the line, positive on its left).  Green's theorem with the forms
    ``u dv``, ``u^2/2 dv`` and ``u v dv`` vanishes on the line ``v = 0``, so only
    the clipped edges contribute and the result is exact to rounding.

    Parameters
    ----------
    a, b : ndarray (E, 2)
    phi, offset : ndarray (P,)

    chord : bool
        Also return the length of the line inside the part (m), which is
        ``d area / d offset``: upward boundary crossings add ``u``, downward ones
        subtract it.

    Returns
    -------
    area, qu, qv : ndarray (P,)
        Area with ``v >= 0`` (m^2) and the integrals of ``u`` and of
        ``v - offset`` over it (m^3), i.e. first moments about the centroid.
    length : ndarray (P,)
        Only with ``chord=True``.
    """
    phi = np.asarray(phi, dtype=float)
    offset = np.asarray(offset, dtype=float)
    n = phi.shape[0]
    fast = compiled()
    if fast is not None and n:
        area, qu, qv, length = fast.halfplane_moments(a, b, np.cos(phi), np.sin(phi), offset)
        return (area, qu, qv, length) if chord else (area, qu, qv)
    area = np.empty(n)
    qu = np.empty(n)
    qv = np.empty(n)
    length = np.empty(n) if chord else None
    ax, ay, bx, by = a[:, 0], a[:, 1], b[:, 0], b[:, 1]
    for blk in pose_blocks(n, len(ax)):
        c = np.cos(phi[blk])[:, None]
        s = np.sin(phi[blk])[:, None]
        off = offset[blk][:, None]
        ua = c * ax + s * ay
        va = c * ay - s * ax + off
        ub = c * bx + s * by
        vb = c * by - s * bx + off
        ina = va >= 0.0
        inb = vb >= 0.0
        dv = va - vb
        tstar = va / np.where(dv != 0.0, dv, 1.0)
        ux = ua + tstar * (ub - ua)
        u1 = np.where(ina, ua, ux)
        v1 = np.where(ina, va, 0.0)
        u2 = np.where(inb, ub, ux)
        v2 = np.where(inb, vb, 0.0)
        dvc = v2 - v1
        area[blk] = 0.5 * ((u1 + u2) * dvc).sum(axis=1)
        qu[blk] = ((u1 * u1 + u1 * u2 + u2 * u2) * dvc).sum(axis=1) / 6.0
        qvl = ((2.0 * u1 * v1 + u1 * v2 + u2 * v1 + 2.0 * u2 * v2) * dvc).sum(axis=1) / 6.0
        qv[blk] = qvl - offset[blk] * area[blk]
        if chord:
            up = ~ina & inb
            down = ina & ~inb
            length[blk] = (np.where(up, ux, 0.0) - np.where(down, ux, 0.0)).sum(axis=1)
    if chord:
        return area, qu, qv, length
    return area, qu, qv


class LineClip:
    """:func:`halfplane_moments` (area, ``qu`` and chord) for many lines against one
    boundary, at a few elementwise operations per pose-edge.

    An edge wholly on the positive side contributes a trigonometric polynomial of the
    line angle that does not depend on the offset: ``0.5 (u_a + u_b)(v_b - v_a)`` is a
    quadratic and ``(u_a^2 + u_a u_b + u_b^2)(v_b - v_a) / 6`` a cubic form in
    ``(cos phi, sin phi)``, whose coefficients are fixed per edge.  The sum over the edges
    above the line is then one matrix product of the (poses x edges) mask with these
    coefficients; only the few edges the line crosses are clipped one by one.
    """

    def __init__(self, a, b, nxt):
        """``a, b`` (E, 2): edges; ``nxt`` (E,): the index of the edge that starts where
        each ends (the boundary is closed rings)."""
        self.ax, self.ay = a[:, 0].copy(), a[:, 1].copy()
        ax, ay, bx, by = self.ax, self.ay, b[:, 0], b[:, 1]
        nxt = np.asarray(nxt)
        if not np.array_equal(a[nxt], b):
            raise ValueError("LineClip: edge nxt[e] must start where edge e ends")
        self.nxt = nxt
        self.basis = np.vstack([ay, ax])  # heights are [cos, -sin] @ basis
        # columns whose next edge is not the next column (ring ends)
        self.jumps = np.flatnonzero(nxt != np.arange(len(nxt)) + 1)
        dx, dy = bx - ax, by - ay
        sx, sy = ax + bx, ay + by
        # 2 * area term: c^2 sx dy + c s (sy dy - sx dx) - s^2 sy dx
        # the last column counts the edges (vertices) above the line
        self.area_coef = np.column_stack(
            [0.5 * sx * dy, 0.5 * (sy * dy - sx * dx), -0.5 * sy * dx, np.ones(len(ax))]
        )
        al = ax * ax + ax * bx + bx * bx
        be = 2.0 * ax * ay + ax * by + ay * bx + 2.0 * bx * by
        ga = ay * ay + ay * by + by * by
        self.qu_coef = (
            np.column_stack([al * dy, be * dy - al * dx, ga * dy - be * dx, -ga * dx]) / 6.0
        )

    def heights(self, phi):
        """Per pose, ``(cos, sin, v)``: ``v`` (P, E) is the height of each edge's start
        above the line at zero offset."""
        c, s = np.cos(phi), np.sin(phi)
        return c, s, np.column_stack([c, -s]) @ self.basis

    def moments(self, lines, offset, rows=None, qu=False, detail=False):
        """Area above the line, chord length ``L = d area / d offset``, its derivative
        ``d L / d offset`` and (``qu=True``) ``qu``, per pose.

        ``lines`` is :meth:`heights`' result; ``rows`` selects poses of it (default all),
        and ``offset`` is given per selected pose.  The dense part sums the coefficients
        of every edge whose start is above the line; the edges the line crosses are then
        corrected (their full term removed where they start above, the clipped term
        added).  ``detail=True`` appends a :class:`Crossings` (with ``qu``), from which
        the moments at a nearby offset follow while the line meets no vertex.
        """
        c, s, v0 = lines
        if rows is not None:
            c, s, v0 = c[rows], s[rows], v0[rows]
        offset = np.asarray(offset, dtype=float)
        n = len(c)
        ina = v0 >= -offset[:, None]
        cross = np.empty_like(ina)
        np.not_equal(ina[:, :-1], ina[:, 1:], out=cross[:, :-1])
        j = self.jumps
        cross[:, j] = ina[:, j] != ina[:, self.nxt[j]]
        above = ina.astype(float)
        cc, cs, ss = c * c, c * s, s * s
        fa = above @ self.area_coef
        area = fa[:, 0] * cc + fa[:, 1] * cs + fa[:, 2] * ss
        k, e = np.nonzero(cross)
        ck, sk, ok = c[k], s[k], offset[k]
        en = self.nxt[e]
        ua = ck * self.ax[e] + sk * self.ay[e]
        ub = ck * self.ax[en] + sk * self.ay[en]
        va = v0[k, e] + ok
        vb = v0[k, en] + ok
        slope = (ub - ua) / (va - vb)
        ux = ua + va * slope
        a_in = ina[k, e]
        u1 = np.where(a_in, ua, ux)
        v1 = np.where(a_in, va, 0.0)
        u2 = np.where(a_in, ux, ub)
        v2 = np.where(a_in, 0.0, vb)
        dvc = v2 - v1
        whole = np.where(a_in, vb - va, 0.0)  # the full term counted by the dense part
        area += np.bincount(k, 0.5 * ((u1 + u2) * dvc - (ua + ub) * whole), minlength=n)
        sign = np.where(a_in, -1.0, 1.0)
        length = np.bincount(k, sign * ux, minlength=n)
        bend = np.bincount(k, sign * slope, minlength=n)
        if not qu:
            return area, length, bend
        fq = above @ self.qu_coef
        q = fq[:, 0] * cc * c + fq[:, 1] * cc * s + fq[:, 2] * c * ss + fq[:, 3] * ss * s
        clipped = (u1 * u1 + u1 * u2 + u2 * u2) * dvc - (ua * ua + ua * ub + ub * ub) * whole
        q += np.bincount(k, clipped / 6.0, minlength=n)
        if not detail:
            return area, length, bend, q
        return area, length, bend, q, Crossings(k, sign, ux, slope, fa[:, 3], n)


class Crossings:
    """The edges a line crosses (pose index ``k``, ``sign`` +1 going up, the crossing
    abscissa ``u`` and its rate ``slope`` per unit offset) and the number of vertices
    above it per pose: enough to move the line by ``delta`` without meeting a vertex."""

    def __init__(self, k, sign, u, slope, above, n):
        self.k, self.sign, self.u, self.slope, self.above, self.n = k, sign, u, slope, above, n

    def qu_change(self, delta):
        """Change of ``qu`` when each pose's line moves by ``delta`` (m), exact while no
        vertex is met: ``d qu / d offset = sum sign u^2 / 2`` with ``u`` linear."""
        d = delta[self.k]
        u, m = self.u, self.slope
        terms = 0.5 * self.sign * (u * u * d + u * m * d * d + m * m * d * d * d / 3.0)
        return np.bincount(self.k, terms, minlength=self.n)


def distance_edge_integrals(ax, ay, bx, by):
    """For edges from ``a`` to ``b`` (coordinates relative to a centre c, any equal
    shapes), the exact integrals ``I = int_0^1 |p(t) - c| dt`` and the constant
    ``k = (p - c) x (b - a)``.

    With arc-length ``s`` along the edge and ``h`` the distance of its line from c,
    ``int sqrt(s^2 + h^2) ds = (s sqrt(s^2 + h^2) + h^2 asinh(s / h)) / 2``, the
    difference of the two asinh taken as one log.

    Returns
    -------
    integral, k : ndarray
    """
    ex, ey = bx - ax, by - ay
    length = np.sqrt(ex * ex + ey * ey)
    safe_len = np.where(length > 0, length, 1.0)
    k = ax * ey - ay * ex
    s0 = (ax * ex + ay * ey) / safe_len
    s1 = s0 + length
    h2 = (k / safe_len) ** 2
    r0 = np.sqrt(s0 * s0 + h2)
    r1 = np.sqrt(s1 * s1 + h2)
    # asinh(s1 / h) - asinh(s0 / h) = log(g1 / g0) with g = s + r, written h^2 / (r - s)
    # where s < 0 (no cancellation): one log instead of two asinh, 1.5x faster
    g0 = np.where(s0 >= 0, s0 + r0, h2 / np.where(s0 < 0, r0 - s0, 1.0))
    g1 = np.where(s1 >= 0, s1 + r1, h2 / np.where(s1 < 0, r1 - s1, 1.0))
    ok = (h2 > 0) & (g0 > 0)
    log_term = np.where(ok, h2 * np.log(np.where(ok, g1 / np.where(ok, g0, 1.0), 1.0)), 0.0)
    integral = np.where(length > 0, 0.5 * (s1 * r1 - s0 * r0 + log_term) / safe_len, 0.0)
    return integral, k


def world_central_second_moments(second_moments, theta):
    """Rotate central second moments ``(Ixx, Iyy, Ixy)`` by angles ``theta`` (P,)."""
    ixx, iyy, ixy = second_moments
    c, s = np.cos(theta), np.sin(theta)
    wxx = c * c * ixx - 2 * c * s * ixy + s * s * iyy
    wyy = s * s * ixx + 2 * c * s * ixy + c * c * iyy
    wxy = c * s * (ixx - iyy) + (c * c - s * s) * ixy
    return wxx, wyy, wxy


# ------------------------------------------------------------------ quadrature
_GL_T, _GL_W = np.polynomial.legendre.leggauss(4)
_GL_T = 0.5 * (_GL_T + 1.0)
_GL_W = 0.5 * _GL_W

# Degree-5, 7-point rule on the reference triangle (Dunavant / Radon), barycentrics.
_a1, _b1 = 0.059715871789770, 0.470142064105115
_a2, _b2 = 0.797426985353087, 0.101286507323456
_TRI_BARY = np.array(
    [
        [1 / 3, 1 / 3, 1 / 3],
        [_a1, _b1, _b1],
        [_b1, _a1, _b1],
        [_b1, _b1, _a1],
        [_a2, _b2, _b2],
        [_b2, _a2, _b2],
        [_b2, _b2, _a2],
    ]
)
_TRI_W = np.array([0.225] + [0.132394152788506] * 3 + [0.125939180544827] * 3)


def boundary_quadrature(values_fn, wa, wb, tol, max_panels=512):
    """Adaptive composite Gauss-Legendre (4 points a panel) along straight edges.

    Computes ``S_k = sum_edges int_0^1 values_fn(p(t))[k] * weights dt`` where
    ``values_fn(points, edge_vectors)`` returns ``(..., m)`` integrand values already
    multiplied by the edge's measure; panels double until two successive results
    differ by less than ``tol`` (the difference is returned as the error bound).

    Parameters
    ----------
    values_fn : callable
    wa, wb : ndarray (P, E, 2)
    tol : float

    Returns
    -------
    total : ndarray (P, m)
    error : ndarray (P,)
    """

    def composite(panels):
        t = ((np.arange(panels)[:, None] + _GL_T[None, :]) / panels).ravel()
        w = np.tile(_GL_W, panels) / panels
        pts = wa[..., None, :] + (wb - wa)[..., None, :] * t[:, None]
        vals = values_fn(pts, (wb - wa)[..., None, :])
        return (vals * w[:, None]).sum(axis=(1, 2))

    panels = 2
    prev = composite(panels)
    while True:
        panels *= 2
        cur = composite(panels)
        err = np.abs(cur - prev).max(axis=-1)
        if np.all(err <= tol) or panels >= max_panels:
            return cur, err
        prev = cur


def triangulate(geometry):
    """Triangles ``(T, 3, 2)`` of a (multi)polygon with holes (constrained Delaunay)."""
    tris = shapely.constrained_delaunay_triangles(geometry)
    coords = [np.asarray(t.exterior.coords)[:3] for t in tris.geoms]
    return np.asarray(coords, dtype=float)


def _split_triangles(tris):
    a, b, c = tris[:, 0], tris[:, 1], tris[:, 2]
    ab, bc, ca = 0.5 * (a + b), 0.5 * (b + c), 0.5 * (c + a)
    return np.concatenate(
        [
            np.stack([a, ab, ca], 1),
            np.stack([ab, b, bc], 1),
            np.stack([ca, bc, c], 1),
            np.stack([ab, bc, ca], 1),
        ]
    )


def area_quadrature(values_fn, triangles, world_fn, tol, max_levels=7):
    """Uniformly refined degree-5 triangle quadrature of a scalar field, per pose.

    ``world_fn(body_points (N, 2)) -> world points (P, N, 2)``; ``values_fn(world)``
    returns ``(P, N)``.  Every level splits each triangle in four; it stops when the
    Richardson estimate ``|I_L - I_(L-1)| / 3`` (the rate of an integrand with kinks,
    such as a distance function) is below ``tol`` or after ``max_levels`` splits.
    Uniform refinement is used on purpose: locally adaptive acceptance can be fooled
    by a chance agreement of two rules on a triangle that a kink crosses.

    Returns
    -------
    integral, error_estimate : ndarray (P,)
    """

    def rule(tris):
        pts = np.einsum("qk,tkd->tqd", _TRI_BARY, tris).reshape(-1, 2)
        vals = values_fn(world_fn(pts)).reshape(-1, len(tris), len(_TRI_W))
        return ((vals * _TRI_W).sum(-1) * _areas(tris)).sum(-1)

    tris = triangles
    prev = rule(tris)
    for _ in range(max_levels):
        tris = _split_triangles(tris)
        cur = rule(tris)
        err = np.abs(cur - prev) / 3.0
        if np.all(err <= tol):
            break
        prev = cur
    return cur, err


def _areas(tris):
    e1, e2 = tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0]
    return 0.5 * np.abs(e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0])


def polyline_distance(points, curve):
    """Distance from points ``(..., 2)`` to a polyline ``(K, 2)``, and the vector to
    the nearest point of the curve, ``(...)`` and ``(..., 2)``."""
    pts = np.asarray(points, dtype=float)
    shape = pts.shape[:-1]
    flat = pts.reshape(-1, 2)
    a = curve[:-1]
    e = curve[1:] - a
    e2 = np.maximum((e * e).sum(-1), 1e-300)
    best_d2 = np.full(len(flat), np.inf)
    best_vec = np.zeros_like(flat)
    step = max(1, (1 << 18) // max(1, len(a)))
    for start in range(0, len(flat), step):
        q = flat[start : start + step]
        rel = q[:, None, :] - a[None, :, :]
        t = np.clip((rel * e[None]).sum(-1) / e2[None], 0.0, 1.0)
        near = a[None] + t[..., None] * e[None]
        vec = near - q[:, None, :]
        d2 = (vec * vec).sum(-1)
        idx = d2.argmin(axis=1)
        rows = np.arange(len(q))
        best_d2[start : start + step] = d2[rows, idx]
        best_vec[start : start + step] = vec[rows, idx]
    return np.sqrt(best_d2).reshape(shape), best_vec.reshape(shape + (2,))
