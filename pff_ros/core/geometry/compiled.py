"""The integration kernels of :mod:`.integrals` and the actuator grid's cell sum,
compiled with numba: bitwise the numpy forms.

The numpy forms cost a few dozen array passes per call: the contact engine asks a grid
for a few dozen poses at a time, where each pass's overhead, not the arithmetic, sets
the cost, and the sizing of a plan lifts thousands of poses of a part with a hundred
edges, where every pass writes a temporary of that size.  Each loop here runs the same
arithmetic as its numpy form, element by element in the same order, and adds the
edges up the way numpy's ``sum`` does (pairwise, in blocks of eight), so both give
bitwise the same results (``test_grid``, ``test_fields``, ``test_devices``).

The numpy forms import this module at their first call and keep to themselves where
numba is not installed.  numba compiles the loops once and keeps them in its cache
(a few seconds; about 0.4 s to load them in a new process).  The cosines and sines of
the poses' angles come in from numpy (its ``sin``/``cos`` may round differently from
the C library's).  A large radial lift runs as runs of poses on
:func:`kernel_threads` threads: the loops release the GIL, and each pose's result is
its own, so the split changes no bit.

- :func:`cell_sums`: :meth:`GridField._cell_sums <pff_ros.core.fields.grid.GridField>`
- :func:`halfplane_moments`: :func:`.integrals.halfplane_moments`
- :func:`radial_edge_sums`: the sums over edges of
  :func:`.integrals.distance_edge_integrals` that a radial field's lift takes
- :func:`sample_errors`: the field compiler's vector error figures over Gauss samples
- :func:`placed_points`, :func:`origin_poses`: :meth:`Part.world_points
  <pff_ros.core.geometry.part.Part.world_points>` and :meth:`Part.pose_from_centroid
  <pff_ros.core.geometry.part.Part.pose_from_centroid>`, called at every integrator stage
"""

from __future__ import annotations

import math
import os
from concurrent.futures import ThreadPoolExecutor

import numba
import numpy as np

#: Most crossing parameters one edge may have (its two ends plus every cell line it
#: crosses); an edge with more sends the whole call to the numpy form.
MAX_CROSSINGS = 512

_jit = numba.njit(cache=True, nogil=True)


@_jit
def _clipped(x0, x1, cols):
    """The edge parameters ``(t_lo, t_hi)`` where it enters and leaves ``0 <= X <= cols``."""
    dx = x1 - x0
    if dx == 0:
        return 0.0, 1.0
    ta = (0.0 - x0) / dx
    tb = (cols - x0) / dx
    return min(max(min(ta, tb), 0.0), 1.0), min(max(max(ta, tb), 0.0), 1.0)


@_jit
def _crossings(x0, y0, x1, y1, t_lo, t_hi, rows, ts):
    """Write the edge's clipped ends and its interior crossings of integer X and of
    integer Y in [0, rows] into ``ts`` (that order, as the numpy form concatenates
    them); their number, or -1 for more than ``len(ts)``."""
    dx, dy = x1 - x0, y1 - y0
    cx0, cx1 = x0 + t_lo * dx, x0 + t_hi * dx
    cy0, cy1 = y0 + t_lo * dy, y0 + t_hi * dy
    xlo = math.floor(min(cx0, cx1)) + 1.0
    xhi = math.ceil(max(cx0, cx1)) - 1.0
    ylo = max(math.floor(min(cy0, cy1)) + 1.0, 0.0)
    yhi = min(math.ceil(max(cy0, cy1)) - 1.0, float(rows))
    nx = int(max(xhi - xlo + 1.0, 0.0))
    ny = int(max(yhi - ylo + 1.0, 0.0))
    m = 2 + nx + ny
    if m > len(ts):
        return -1
    sx = dx if dx != 0 else 1.0
    sy = dy if dy != 0 else 1.0
    ts[0], ts[1] = t_lo, t_hi
    for j in range(nx):
        ts[2 + j] = ((xlo + j) - x0) / sx
    for j in range(ny):
        ts[2 + nx + j] = ((ylo + j) - y0) / sy
    return m


@_jit
def _sort_by_key(ts, keys, m, base):
    """Sort ``ts[:m]`` stably by ``base + t``: the numpy form's key ``2 * edge + t``,
    rounding and ties included."""
    for i in range(m):
        keys[i] = base + ts[i]
    for i in range(1, m):
        k, t = keys[i], ts[i]
        j = i - 1
        while j >= 0 and keys[j] > k:
            keys[j + 1], ts[j + 1] = keys[j], ts[j]
            j -= 1
        keys[j + 1], ts[j + 1] = k, t


@_jit
def _add_pieces(ts, m, x0, y0, x1, y1, rows, cols, table, acc):
    """Add the integrals of the pieces between consecutive ``ts[:m]`` of one edge, times
    their cells' forces, to ``acc`` (``sa_x, sa_y, sx_x, sx_y, sy_x, sy_y``)."""
    dx, dy = x1 - x0, y1 - y0
    for i in range(m - 1):
        xa, ya = x0 + ts[i] * dx, y0 + ts[i] * dy
        xb, yb = x0 + ts[i + 1] * dx, y0 + ts[i + 1] * dy
        col = math.floor(0.5 * (xa + xb))
        row = math.floor(0.5 * (ya + yb))
        if not (col >= 0 and col < cols and row >= 0 and xb != xa):
            continue
        row = min(row, rows)
        sdx = xb - xa
        base = float(row)
        part_a = part_x = part_y = 0.0
        if row < rows:
            part_a = -sdx * (0.5 * (ya + yb) - base)
            part_x = -sdx * ((2 * xa * ya + xa * yb + xb * ya + 2 * xb * yb) / 6.0
                             - base * 0.5 * (xa + xb))
            part_y = -0.5 * sdx * ((ya * ya + ya * yb + yb * yb) / 3.0 - base * base)
        full_a = -sdx
        full_x = -0.5 * (xb * xb - xa * xa)
        c = table[row, col]
        acc[0] += part_a * c[0] + full_a * c[2]
        acc[1] += part_a * c[1] + full_a * c[3]
        acc[2] += part_x * c[0] + full_x * c[2]
        acc[3] += part_x * c[1] + full_x * c[3]
        acc[4] += part_y * c[0] + full_a * c[4]
        acc[5] += part_y * c[1] + full_a * c[5]


@_jit
def _cell_sums(u, n_edges, rows, cols, table, out):
    """Fill ``out (P, 6)`` with every pose's sums; False when an edge has more than
    ``MAX_CROSSINGS`` crossings (``out`` is then not valid)."""
    keys = np.empty(MAX_CROSSINGS)
    ts = np.empty(MAX_CROSSINGS)
    kept = 0  # the numpy form numbers the edges it keeps, over all poses
    for p in range(u.shape[0]):
        acc = out[p]
        acc[:] = 0.0
        for e in range(n_edges):
            x0, y0 = u[p, e, 0], u[p, e, 1]
            x1, y1 = u[p, n_edges + e, 0], u[p, n_edges + e, 1]
            t_lo, t_hi = _clipped(x0, x1, float(cols))
            if not t_hi > t_lo or (x1 == x0 and (x0 < 0 or x0 > cols)) or (y0 < 0 and y1 < 0):
                continue  # wholly left, right or below the grid
            m = _crossings(x0, y0, x1, y1, t_lo, t_hi, rows, ts)
            if m < 0:
                return False
            _sort_by_key(ts, keys, m, 2.0 * kept)
            kept += 1
            _add_pieces(ts, m, x0, y0, x1, y1, rows, cols, table, acc)
    return True


def cell_sums(u, n_edges, rows, cols, table):
    """Per pose the cell sums of area and of the x and y integrals times the cell forces.

    Parameters
    ----------
    u : ndarray (P, 2E, 2)
        Every edge's start, then every edge's end, in cell units (origin at the grid's
        lower-left corner).
    n_edges : int
    rows, cols : int
    table : ndarray (rows + 1, cols, 6)
        Per cell its force, the sum of the forces below it and of (row + 1/2) times
        them; a row of zero force above the grid.

    Returns
    -------
    ndarray (P, 6) or None
        ``sa_x, sa_y, sx_x, sx_y, sy_x, sy_y``; None when an edge crosses more than
        ``MAX_CROSSINGS`` cell lines.
    """
    out = np.empty((u.shape[0], 6))
    if not _cell_sums(np.ascontiguousarray(u, dtype=np.float64), n_edges, rows, cols,
                      np.ascontiguousarray(table), out):
        return None
    return out


# ------------------------------------------------------------- threads
#: Pose-edge elements from which a kernel call is split over threads (about 0.5 ms of
#: work; below it the hand-over costs more than it saves).
PARALLEL_WORK = 50_000
_POOLS = {}


def kernel_threads():
    """Threads a large kernel call is split over: ``PFF_JOBS`` if set (the test suite
    sets 1: its pytest workers already fill the cores), else one per core available."""
    env = os.environ.get("PFF_JOBS", "").strip()
    if env:
        try:
            return max(1, int(env))
        except ValueError:
            return 1
    return max(1, len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity")
               else os.cpu_count() or 1)


def _by_pose(kernel, per_pose, shared, rows, work):
    """``kernel(*per_pose, *shared, out)`` filling ``out (rows, P)`` pose by pose; a call
    of at least ``PARALLEL_WORK`` elements runs as consecutive runs of poses on
    :func:`kernel_threads` threads (the loops release the GIL, and every pose's result
    is its own, so the split changes no bit)."""
    per_pose = [np.ascontiguousarray(v, dtype=np.float64) for v in per_pose]
    shared = [np.ascontiguousarray(v, dtype=np.float64) for v in shared]
    n = len(per_pose[0])
    out = np.empty((rows, n))
    k = min(kernel_threads(), n) if work >= PARALLEL_WORK else 1
    if k <= 1:
        kernel(*per_pose, *shared, out)
        return out
    key = (os.getpid(), k)  # a forked child has the pool but not its threads
    # (threads start at the first submit: a pool a racing caller made and lost is idle)
    pool = _POOLS.get(key) or _POOLS.setdefault(
        key, ThreadPoolExecutor(k, thread_name_prefix="pff_kernel"))
    bounds = np.linspace(0, n, k + 1).astype(int)

    def run(lo, hi):
        piece = np.empty((rows, hi - lo))
        kernel(*(v[lo:hi] for v in per_pose), *shared, piece)
        out[:, lo:hi] = piece

    for done in [pool.submit(run, lo, hi) for lo, hi in zip(bounds[:-1], bounds[1:])]:
        done.result()
    return out


# ------------------------------------------------------------- sums over edges
@_jit
def _block_sum(a, lo, n):
    """``a[lo:lo + n].sum()`` for ``n <= 128`` as numpy adds it: in order below eight
    elements, else eight running sums combined pairwise, then the rest in order."""
    if n < 8:
        res = 0.0
        for i in range(n):
            res += a[lo + i]
        return res
    r0, r1, r2, r3 = a[lo], a[lo + 1], a[lo + 2], a[lo + 3]
    r4, r5, r6, r7 = a[lo + 4], a[lo + 5], a[lo + 6], a[lo + 7]
    i = 8
    while i < n - n % 8:
        j = lo + i
        r0 += a[j]
        r1 += a[j + 1]
        r2 += a[j + 2]
        r3 += a[j + 3]
        r4 += a[j + 4]
        r5 += a[j + 5]
        r6 += a[j + 6]
        r7 += a[j + 7]
        i += 8
    res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < n:
        res += a[lo + i]
        i += 1
    return res


@_jit
def _pairwise_sum(a, n):
    """``a[:n].sum()`` as numpy adds a contiguous row: blocks of up to 128 elements
    (:func:`_block_sum`); above, the sum of two halves cut at a multiple of eight.  The
    halves are walked with a stack (numba does not cache recursive functions)."""
    if n <= 128:
        return _block_sum(a, 0, n)
    los = np.empty(64, dtype=np.int64)
    ns = np.empty(64, dtype=np.int64)
    stage = np.zeros(64, dtype=np.int64)  # 0: split, 1: left summed, 2: both summed
    left = np.empty(64)
    los[0], ns[0], sp, total = 0, n, 1, 0.0
    while sp:
        top = sp - 1
        lo, m = los[top], ns[top]
        half = m // 2 - (m // 2) % 8
        if m > 128 and stage[top] < 2:
            if stage[top] == 0:
                los[sp], ns[sp] = lo, half
            else:
                los[sp], ns[sp] = lo + half, m - half
            stage[sp] = 0
            stage[top] += 1
            sp += 1
            continue
        value = _block_sum(a, lo, m) if m <= 128 else left[top] + total
        sp -= 1
        if sp and stage[sp - 1] == 1:
            left[sp - 1] = value  # the left half: the right one is next
        else:
            total = value  # a right half (or the whole): its parent adds it
    return total


@_jit
def _halfplane_terms(c, s, off, ax, ay, bx, by, terms):
    """One pose's per-edge terms of :func:`.integrals.halfplane_moments` into ``terms``
    (4, E): area, qu, qv and chord, before their sums."""
    for e in range(len(ax)):
        ua = c * ax[e] + s * ay[e]
        va = c * ay[e] - s * ax[e] + off
        ub = c * bx[e] + s * by[e]
        vb = c * by[e] - s * bx[e] + off
        ina = va >= 0.0
        inb = vb >= 0.0
        dv = va - vb
        tstar = va / (dv if dv != 0.0 else 1.0)
        ux = ua + tstar * (ub - ua)
        u1 = ua if ina else ux
        v1 = va if ina else 0.0
        u2 = ub if inb else ux
        v2 = vb if inb else 0.0
        dvc = v2 - v1
        terms[0, e] = (u1 + u2) * dvc
        terms[1, e] = (u1 * u1 + u1 * u2 + u2 * u2) * dvc
        terms[2, e] = (2.0 * u1 * v1 + u1 * v2 + u2 * v1 + 2.0 * u2 * v2) * dvc
        terms[3, e] = (ux if (not ina and inb) else 0.0) - (ux if (ina and not inb) else 0.0)


@_jit
def _halfplane_moments(cos_phi, sin_phi, offset, ax, ay, bx, by, out):
    """Fill ``out (4, P)`` with area, qu, qv and chord per pose."""
    n_edges = len(ax)
    terms = np.empty((4, n_edges))
    for p in range(len(offset)):
        _halfplane_terms(cos_phi[p], sin_phi[p], offset[p], ax, ay, bx, by, terms)
        area = 0.5 * _pairwise_sum(terms[0], n_edges)
        out[0, p] = area
        out[1, p] = _pairwise_sum(terms[1], n_edges) / 6.0
        out[2, p] = _pairwise_sum(terms[2], n_edges) / 6.0 - offset[p] * area
        out[3, p] = _pairwise_sum(terms[3], n_edges)


def halfplane_moments(a, b, cos_phi, sin_phi, offset):
    """:func:`.integrals.halfplane_moments` with ``chord=True``, from the cosines and
    sines of ``phi``: ``(area, qu, qv, length)``, each ``(P,)``."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    # one thread: the loop is as fast as memory feeds it (2 threads: 0.91 ms vs 0.87 ms
    # for 2,000 poses of 100 edges)
    out = _by_pose(_halfplane_moments, (cos_phi, sin_phi, offset),
                   (a[:, 0], a[:, 1], b[:, 0], b[:, 1]), 4, 0)
    return out[0], out[1], out[2], out[3]


@_jit
def _distance_integral(ax, ay, bx, by):
    """:func:`.integrals.distance_edge_integrals` for one edge: ``(integral, k)``."""
    ex = bx - ax
    ey = by - ay
    length = math.sqrt(ex * ex + ey * ey)
    safe_len = length if length > 0 else 1.0
    k = ax * ey - ay * ex
    s0 = (ax * ex + ay * ey) / safe_len
    s1 = s0 + length
    q = k / safe_len
    h2 = q * q
    r0 = math.sqrt(s0 * s0 + h2)
    r1 = math.sqrt(s1 * s1 + h2)
    g0 = s0 + r0 if s0 >= 0 else h2 / (r0 - s0)
    g1 = s1 + r1 if s1 >= 0 else h2 / (r1 - s1)
    log_term = h2 * math.log(g1 / g0) if (h2 > 0 and g0 > 0) else 0.0
    if not length > 0:
        return 0.0, k
    return 0.5 * (s1 * r1 - s0 * r0 + log_term) / safe_len, k


@_jit
def _radial_edge_sums(cos_t, sin_t, tx, ty, a, b, out):
    """Fill ``out (3, P)`` with the sums over edges of ``I (b_y - a_y)``,
    ``-I (b_x - a_x)`` and ``I k / 3``."""
    n_edges = a.shape[0]
    terms = np.empty((3, n_edges))
    for p in range(len(tx)):
        c, s = cos_t[p], sin_t[p]
        for e in range(n_edges):
            ax = c * a[e, 0] - s * a[e, 1] + tx[p]
            ay = s * a[e, 0] + c * a[e, 1] + ty[p]
            bx = c * b[e, 0] - s * b[e, 1] + tx[p]
            by = s * b[e, 0] + c * b[e, 1] + ty[p]
            integral, k = _distance_integral(ax, ay, bx, by)
            terms[0, e] = integral * (by - ay)
            terms[1, e] = integral * (bx - ax)
            terms[2, e] = integral * k
        out[0, p] = _pairwise_sum(terms[0], n_edges)
        out[1, p] = -_pairwise_sum(terms[1], n_edges)
        out[2, p] = _pairwise_sum(terms[2], n_edges) / 3.0


def radial_edge_sums(a, b, cos_t, sin_t, tx, ty):
    """For edges ``a -> b`` (body frame) at poses of angle cosines and sines ``cos_t``,
    ``sin_t`` and offsets ``tx, ty`` from the field's centre: the radial lift's sums
    ``(fx, fy, u)``, each ``(P,)`` (see ``Radial._edge_terms``)."""
    out = _by_pose(_radial_edge_sums, (cos_t, sin_t, tx, ty), (a, b), 3, len(tx) * len(a))
    return out[0], out[1], out[2]


# ------------------------------------------------------------- placed points
@_jit
def _placed_points(cos_t, sin_t, poses, pts, out):
    """``out[p, n] = R(theta_p) pts[n] + (x_p, y_p)``, rounded as the numpy form."""
    for p in range(poses.shape[0]):
        c, s = cos_t[p], sin_t[p]
        tx, ty = poses[p, 0], poses[p, 1]
        for n in range(pts.shape[0]):
            x, y = pts[n, 0], pts[n, 1]
            out[p, n, 0] = c * x - s * y + tx
            out[p, n, 1] = s * x + c * y + ty


def placed_points(points, poses):
    """:meth:`Part.world_points <pff_ros.core.geometry.part.Part.world_points>`: body
    points ``(N, 2)`` at poses ``(P, 3)`` -> world points ``(P, N, 2)``, without the
    numpy form's temporaries (half its time for a grid lift's thousands of edges)."""
    out = np.empty((poses.shape[0], points.shape[0], 2))
    _placed_points(np.cos(poses[:, 2]), np.sin(poses[:, 2]), poses, points, out)
    return out


@_jit
def _origin_poses(cos_t, sin_t, centroid, theta, cx, cy, out):
    """``out[p] = (centroid_p - R(theta_p) c, theta_p)``, rounded as the numpy form."""
    for p in range(theta.shape[0]):
        c, s = cos_t[p], sin_t[p]
        out[p, 0] = centroid[p, 0] - (c * cx - s * cy)
        out[p, 1] = centroid[p, 1] - (s * cx + c * cy)
        out[p, 2] = theta[p]


def origin_poses(centroid, theta, body_centroid):
    """:meth:`Part.pose_from_centroid <pff_ros.core.geometry.part.Part.pose_from_centroid>`:
    body-origin poses ``(P, 3)`` from world centroids ``(P, 2)`` and angles ``(P,)``."""
    out = np.empty((theta.shape[0], 3))
    _origin_poses(np.cos(theta), np.sin(theta), centroid, theta, float(body_centroid[0]),
                  float(body_centroid[1]), out)
    return out


# ------------------------------------------------------------- error figures
@_jit
def _squared_differences(cells, samples, scale, out):
    """``|cells[r, c] - scale * samples[r, i, c, j]|^2`` into ``out`` in the samples'
    order (numpy's ``einsum`` of the difference with itself)."""
    k = 0
    for r in range(samples.shape[0]):
        for i in range(samples.shape[1]):
            for c in range(samples.shape[2]):
                for j in range(samples.shape[3]):
                    d0 = cells[r, c, 0] - scale * samples[r, i, c, j, 0]
                    d1 = cells[r, c, 1] - scale * samples[r, i, c, j, 1]
                    out[k] = d0 * d0 + d1 * d1
                    k += 1


def sample_errors(cells, samples, scale):
    """Mean and largest squared length of ``cells[r, c] - scale * samples[r, i, c, j]``
    for cell vectors ``(R, C, 2)`` and samples ``(R, I, C, J, 2)``: what numpy gives for
    ``vec2.mean()`` and ``vec2.max()`` of the broadcast difference, without its
    temporaries."""
    out = np.empty(samples.shape[0] * samples.shape[1] * samples.shape[2] * samples.shape[3])
    _squared_differences(np.ascontiguousarray(cells, dtype=np.float64),
                         np.ascontiguousarray(samples, dtype=np.float64), float(scale), out)
    return _pairwise_sum(out, len(out)) / len(out), float(out.max())
