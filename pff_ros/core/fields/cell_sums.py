"""The cell sum of :class:`~pff_ros.core.fields.grid.GridField`, compiled with numba.

A grid lift splits every boundary edge at the cell lines it crosses and adds each
piece's Green's-theorem integrals, weighted by its cell's force and by the prefix sums
of the cells below it, into its pose's sums (see :mod:`pff_ros.core.fields.grid`).  In
numpy that is some hundred array operations per call whatever the number of poses; the
contact engine asks for a few dozen poses at a time, so the operations' overhead, not
the arithmetic, sets the cost.  :func:`cell_sums` runs the same arithmetic as one loop,
in the same order, so both give bitwise the same sums (``test_grid``).

The grid imports this module at its first cell sum and uses the numpy form where numba
is not installed.  numba compiles the loop once and keeps it in its cache (about 1.7 s;
0.4 s to load it in a new process).
"""

from __future__ import annotations

import math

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
