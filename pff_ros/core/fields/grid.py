"""Discrete force fields: one force vector per cell of an actuator array (§2, §7).

A :class:`GridField` is what an actuator array realises: cells of ``pitch`` metres
in ``rows x cols`` (row index along +y, column index along +x) from ``origin``,
the lower-left corner of cell (0, 0).  Nothing acts outside the grid.

Lifted force and moment are exact: the areas and first moments of every
cell-part intersection follow from Green's theorem on the part's boundary split
at the cell lines.  A boundary piece inside cell (r, c) contributes partially to
that cell and fully to every cell below it in column c; column prefix sums of
the force grid turn the "every cell below" into one lookup, so a pose costs
O(number of boundary-cell crossings), independent of the grid size.
"""

from __future__ import annotations

import math

import numpy as np

from ..geometry import integrals
from ..geometry.part import Part, dot2
from .fields import Field, NoPotentialError, Wrench, _poses


class GridField(Field):
    """Piecewise-constant field on an actuator grid.

    Parameters
    ----------
    origin : (2,) array_like
        World position of the lower-left corner of cell (0, 0) (m).
    pitch : float or (2,) array_like
        Cell size ``(px, py)`` (m).
    forces : ndarray (rows, cols, 2)
        Force per area in each cell (N/m^2).
    """

    type_name = "grid"
    has_potential = False

    def __init__(self, origin, pitch, forces):
        self.origin = np.asarray(origin, dtype=float).reshape(2)
        pitch = np.broadcast_to(np.asarray(pitch, dtype=float), (2,)).copy()
        if not np.all(pitch > 0) or not np.all(np.isfinite(pitch)):
            raise ValueError(f"grid pitch must be positive and finite, got {pitch.tolist()}")
        self.pitch = pitch
        forces = np.asarray(forces, dtype=float)
        if forces.ndim != 3 or forces.shape[2] != 2 or forces.shape[0] < 1 or forces.shape[1] < 1:
            raise ValueError(f"grid forces must have shape (rows, cols, 2), got {forces.shape}")
        if not np.all(np.isfinite(forces)):
            raise ValueError("grid forces contain non-finite values")
        self.forces = forces
        self._scale = None  # magnitude_scale, once asked
        self.rows, self.cols = forces.shape[:2]
        centre = (np.arange(self.rows) + 0.5)[:, None, None]
        # per cell (and a row of zero force above the grid) its force f, below[r, c] =
        # sum_{i<r} f[i, c] and below_y[r, c] = sum_{i<r} (i + 1/2) f[i, c]: one lookup
        # per boundary piece in the cell sum
        table = np.empty((self.rows + 1, self.cols, 6))
        table[:-1, :, 0:2] = forces
        table[-1, :, 0:2] = 0.0
        table[0, :, 2:6] = 0.0
        np.cumsum(forces, axis=0, out=table[1:, :, 2:4])
        np.cumsum(forces * centre, axis=0, out=table[1:, :, 4:6])
        self._table = table
        # one force in every cell (a push on a binary array), or one on each side of a
        # cell line (a squeeze along pixel edges): the lift of a part wholly on the grid
        # then follows from its area and first moment on either side of that line
        self._halves = _two_halves(forces, self.origin, self.pitch)
        # the same field on the fewest equal cells, for the poses hanging over the edge
        coarse = None if self._halves is None else self._halves[4]
        self._coarse = (None if coarse is None or coarse.shape == forces.shape else GridField(
            self.origin, self.pitch * [self.cols / coarse.shape[1], self.rows / coarse.shape[0]],
            coarse))
        # x forces set by the column and y forces by the row (a coarse radial field): the
        # lift of a part wholly on the grid sums half-plane integrals at the few cell
        # lines where a force changes
        self._separable = None if self._halves is not None else _separable(
            forces, self.origin, self.pitch)

    @classmethod
    def sample(cls, field, origin, pitch, shape, s=None):
        """Grid whose cells carry ``field`` at their centres (ideal pixel device)."""
        rows, cols = shape
        pitch = np.broadcast_to(np.asarray(pitch, dtype=float), (2,))
        origin = np.asarray(origin, dtype=float)
        xs = origin[0] + (np.arange(cols) + 0.5) * pitch[0]
        ys = origin[1] + (np.arange(rows) + 0.5) * pitch[1]
        gx, gy = np.meshgrid(xs, ys)
        return cls(origin, pitch, field(np.stack([gx, gy], -1), s))

    @property
    def extent(self):
        """``(xmin, ymin, xmax, ymax)`` of the grid (m)."""
        x0, y0 = self.origin
        return (x0, y0, x0 + self.cols * self.pitch[0], y0 + self.rows * self.pitch[1])

    def cell_centres(self):
        """Cell centres ``(rows, cols, 2)`` (m)."""
        xs = self.origin[0] + (np.arange(self.cols) + 0.5) * self.pitch[0]
        ys = self.origin[1] + (np.arange(self.rows) + 0.5) * self.pitch[1]
        gx, gy = np.meshgrid(xs, ys)
        return np.stack([gx, gy], -1)

    def __call__(self, points, s=None):
        pts = np.asarray(points, dtype=float)
        cell = np.floor((pts - self.origin) / self.pitch).astype(np.int64)
        c, r = cell[..., 0], cell[..., 1]
        inside = (c >= 0) & (c < self.cols) & (r >= 0) & (r < self.rows)
        out = np.zeros(pts.shape)
        out[inside] = self.forces[r[inside], c[inside]]
        return out

    def potential(self, points, s=None):
        raise NoPotentialError("a grid (actuator-array) field is not assumed to have a potential")

    def lifted_potential(self, part, poses, s=None):
        raise NoPotentialError("a grid (actuator-array) field is not assumed to have a potential")

    def magnitude_scale(self, part):
        """The largest cell force (N/m^2), worked out once: the contact engine asks for it
        every tick, and the forces are fixed when the field is made (its tables are)."""
        if self._scale is None:
            self._scale = float(np.sqrt((self.forces**2).sum(-1)).max())
        return self._scale

    def to_json(self):
        raise TypeError(
            "grid fields are realised by devices; they are not part of the strategy schema"
        )

    def __repr__(self):
        return f"GridField(rows={self.rows}, cols={self.cols}, pitch={self.pitch.tolist()})"

    # -------------------------------------------------------------- lifting
    def cell_pieces(self, part: Part, pose):
        """Exact area and first moments of the part inside every cell at one pose.

        Returns
        -------
        area, mx, my : ndarray (rows, cols)
            Area (m^2) and world first moments ``int x dA``, ``int y dA`` (m^3).
        """
        pose = _poses(pose)[:1]
        seg = self._segments(self._cell_units(part, pose))
        rows, cols = self.rows, self.cols
        area = np.zeros((rows + 1, cols))
        mxx = np.zeros((rows + 1, cols))
        myy = np.zeros((rows + 1, cols))
        _, r, c, pa, px_, py_, fa, fx_ = seg
        part_rows = r < rows
        np.add.at(area, (r[part_rows], c[part_rows]), pa[part_rows])
        np.add.at(mxx, (r[part_rows], c[part_rows]), px_[part_rows])
        np.add.at(myy, (r[part_rows], c[part_rows]), py_[part_rows])
        # full contributions to every row below r: difference array, reverse cumsum
        full_a = np.zeros((rows + 1, cols))
        full_x = np.zeros((rows + 1, cols))
        np.add.at(full_a, (r, c), fa)
        np.add.at(full_x, (r, c), fx_)
        below_a = np.cumsum(full_a[::-1], axis=0)[::-1]
        below_x = np.cumsum(full_x[::-1], axis=0)[::-1]
        area[:rows] += below_a[1:]
        mxx[:rows] += below_x[1:]
        myy[:rows] += below_a[1:] * (np.arange(rows) + 0.5)[:, None]
        a, mx, my = area[:rows], mxx[:rows], myy[:rows]
        px, py = self.pitch
        ox, oy = self.origin
        return px * py * a, px * py * (ox * a + px * mx), px * py * (oy * a + py * my)

    def _cell_units(self, part, poses):
        """Both ends of every edge in cell units, in one transform: ``(P, 2E, 2)``, every
        edge's start, then every edge's end."""
        return (part.world_points(part.edge_ends, poses) - self.origin) / self.pitch

    def _segments(self, u):
        """Split the part's boundary at every cell line, for all poses: ``u`` is
        :meth:`_cell_units`.

        Returns pose ids, rows (clamped to ``rows`` above the grid), columns, the
        partial integrals of each piece in its own cell (area, int X, int Y in cell
        units) and its full contributions to each cell below (area, int X).
        """
        n_poses, n_edges = u.shape[0], u.shape[1] // 2
        pose_id = np.repeat(np.arange(n_poses), n_edges)
        x0, y0 = u[:, :n_edges, 0].ravel(), u[:, :n_edges, 1].ravel()
        x1, y1 = u[:, n_edges:, 0].ravel(), u[:, n_edges:, 1].ravel()
        # clip each edge to 0 <= X <= cols; drop edges wholly left, right or below
        dx = x1 - x0
        safe = np.where(dx != 0, dx, 1.0)
        ta = np.where(dx != 0, (0.0 - x0) / safe, -np.inf)
        tb = np.where(dx != 0, (self.cols - x0) / safe, np.inf)
        t_lo = np.clip(np.where(dx != 0, np.minimum(ta, tb), 0.0), 0.0, 1.0)
        t_hi = np.clip(np.where(dx != 0, np.maximum(ta, tb), 1.0), 0.0, 1.0)
        keep = (
            (t_hi > t_lo) & ~((dx == 0) & ((x0 < 0) | (x0 > self.cols))) & ~((y0 < 0) & (y1 < 0))
        )
        x0, y0, x1, y1, t_lo, t_hi, pose_id = (
            v[keep] for v in (x0, y0, x1, y1, t_lo, t_hi, pose_id)
        )
        dx, dy = x1 - x0, y1 - y0
        cx0, cx1 = x0 + t_lo * dx, x0 + t_hi * dx
        cy0, cy1 = y0 + t_lo * dy, y0 + t_hi * dy
        n = len(x0)
        # interior crossing parameters of integer X and integer Y in [0, rows]
        xlo = np.floor(np.minimum(cx0, cx1)) + 1
        xhi = np.ceil(np.maximum(cx0, cx1)) - 1
        ylo = np.maximum(np.floor(np.minimum(cy0, cy1)) + 1, 0)
        yhi = np.minimum(np.ceil(np.maximum(cy0, cy1)) - 1, self.rows)
        nx = np.maximum(xhi - xlo + 1, 0).astype(np.int64)
        ny = np.maximum(yhi - ylo + 1, 0).astype(np.int64)
        eids = np.arange(n)

        def crossings(count, lo, start, delta):
            idx = np.repeat(eids, count)
            k = np.repeat(lo, count) + (
                np.arange(count.sum()) - np.repeat(np.cumsum(count) - count, count)
            )
            return idx, (k - start[idx]) / delta[idx]

        ix, tx = crossings(nx, xlo, x0, np.where(dx != 0, dx, 1.0))
        iy, ty = crossings(ny, ylo, y0, np.where(dy != 0, dy, 1.0))
        eid = np.concatenate([eids, eids, ix, iy])
        t = np.concatenate([t_lo, t_hi, tx, ty])
        order = np.argsort(2.0 * eid + t, kind="stable")  # by edge, then t (t in [0, 1])
        eid, t = eid[order], t[order]
        same = eid[1:] == eid[:-1]
        e = eid[:-1][same]
        ta_, tb_ = t[:-1][same], t[1:][same]
        xa, ya = x0[e] + ta_ * dx[e], y0[e] + ta_ * dy[e]
        xb, yb = x0[e] + tb_ * dx[e], y0[e] + tb_ * dy[e]
        col = np.floor(0.5 * (xa + xb)).astype(np.int64)
        row = np.floor(0.5 * (ya + yb)).astype(np.int64)
        ok = (col >= 0) & (col < self.cols) & (row >= 0) & (xb != xa)
        e, xa, ya, xb, yb, col, row = (v[ok] for v in (e, xa, ya, xb, yb, col, row))
        row = np.minimum(row, self.rows)
        sdx = xb - xa
        base = row.astype(float)
        inside = row < self.rows
        part_a = np.where(inside, -sdx * (0.5 * (ya + yb) - base), 0.0)
        part_x = np.where(
            inside,
            -sdx
            * ((2 * xa * ya + xa * yb + xb * ya + 2 * xb * yb) / 6.0 - base * 0.5 * (xa + xb)),
            0.0,
        )
        part_y = np.where(
            inside, -0.5 * sdx * ((ya * ya + ya * yb + yb * yb) / 3.0 - base * base), 0.0
        )
        full_a = -sdx
        full_x = -0.5 * (xb * xb - xa * xa)
        return pose_id[e], row, col, part_a, part_x, part_y, full_a, full_x

    def lift(self, part: Part, poses, s=None) -> Wrench:
        poses = _poses(poses)
        if self._halves is not None:
            return self._halves_lift(part, poses)
        if self._separable is not None:
            return self._separable_lift(part, poses)
        return self._cell_lift(part, poses)

    def _separable_lift(self, part, poses):
        """x forces that change only across columns, y forces only across rows: on the
        grid, ``F_x = f_x,last A + sum_k (f_x,k-1 - f_x,k) A_left(x_k)`` with the moment
        of each left part, and the same over the rows with the parts above each line.
        Poses hanging over the grid's edge take the cell sum."""
        lines, axes, jumps, base = self._separable
        n = len(poses)
        out = self._overhanging(part, poses)
        if out.all():
            return self._cell_lift(part, poses)
        force, moment = np.empty((n, 2)), np.empty(n)
        on = ~out
        area, q = _lines_left_of(part, poses[on], lines, axes)  # (P, L), (P, L, 2)
        x_lines = axes == 0
        force[on] = base * part.mass.area
        # sums over the lines row by row (BLAS's ``@`` rounds a row by its place in the
        # batch, so a split batch would differ)
        force[on, 0] += (area[:, x_lines] * jumps[x_lines]).sum(axis=1)
        force[on, 1] += (area[:, ~x_lines] * jumps[~x_lines]).sum(axis=1)
        # moments q x f of forces (f, 0) across vertical lines and (0, f) across
        # horizontal ones: -q_y f and q_x f
        moment[on] = ((q[:, ~x_lines, 0] * jumps[~x_lines]).sum(axis=1)
                      - (q[:, x_lines, 1] * jumps[x_lines]).sum(axis=1))
        if out.any():
            rest = self._cell_lift(part, poses[out])
            force[out], moment[out] = rest.force, rest.moment
        return Wrench(force, moment, np.zeros(n))

    def _overhanging(self, part, poses):
        """Per pose, whether a vertex lies beyond the grid's edge (the bounding circle
        decides the poses well inside)."""
        end = self.origin + np.array([self.cols, self.rows]) * self.pitch
        c = part.centroid_world(poses)
        r = part.mass.radius
        near = np.any((c - r < self.origin) | (c + r > end), axis=1)
        out = np.zeros(len(poses), dtype=bool)
        if near.any():
            w = part.world_points(part.edges[0], poses[near])  # (P', E, 2)
            out[near] = np.any((w < self.origin) | (w > end), axis=(1, 2))
        return out

    def _halves_lift(self, part, poses):
        """A grid of one force on each side of a cell line (or one force): where the
        whole part lies on the grid (every vertex inside), ``F_left A_left + F_right
        A_right`` and the moment ``Q_left x (F_left - F_right)`` of the left side's first
        moment about the centroid.  A uniform grid takes off what lies beyond its edges
        the same way (a part pressed on a wall); other poses take the cell sum."""
        angle, through, f_left, f_right, _ = self._halves
        n = len(poses)
        w = part.world_points(part.edges[0], poses)  # (P, E, 2)
        end = self.origin + np.array([self.cols, self.rows]) * self.pitch
        below, above = w < self.origin, w > end  # (P, E, 2): beyond each edge
        uniform = np.all(f_left == f_right)
        if uniform:  # one force: no split line to integrate over
            force, moment = np.tile(f_left * part.mass.area, (n, 1)), np.zeros(n)
        else:
            area_l, q = _left_of(part, poses, angle, through)
            force = area_l[:, None] * f_left + (part.mass.area - area_l)[:, None] * f_right
            moment = _cross(q, f_left - f_right)
        out = np.any(below | above, axis=(1, 2))
        if uniform and out.any():
            # beyond one edge: its sliver off; beyond two (into a corner, where the
            # slivers may overlap): the cell sum, below
            sides = ((0, below, self.origin, -1.0), (0, above, end, 1.0),
                     (1, below, self.origin, -1.0), (1, above, end, 1.0))
            over = np.column_stack([np.any(beyond[:, :, axis], axis=1)
                                    for axis, beyond, _, _ in sides])  # (P, 4)
            corner = over.sum(axis=1) > 1
            for j, (axis, beyond, at, sign) in enumerate(sides):
                k = np.flatnonzero(over[:, j] & ~corner)
                if not len(k):
                    continue
                outward = np.zeros(2)
                outward[axis] = sign
                # the line whose left normal points out of the grid
                area, q = _left_of(part, poses[k], math.atan2(-outward[0], outward[1]), at)
                force[k] -= area[:, None] * f_left
                moment[k] -= _cross(q, f_left)
            out = corner
        if out.any():
            rest = (self if self._coarse is None else self._coarse)._cell_lift(part, poses[out])
            force[out], moment[out] = rest.force, rest.moment
        return Wrench(force, moment, np.zeros(n))

    def _cell_sums(self, part, poses):
        """Per pose the cell sums of area and of the x and y integrals weighted by the
        cell forces, each ``(P, 2)``: compiled (:mod:`..geometry.compiled`) where
        numba is installed, else the numpy form."""
        u = self._cell_units(part, poses)
        fast = integrals.compiled()
        sums = None if fast is None else fast.cell_sums(u, u.shape[1] // 2, self.rows,
                                                        self.cols, self._table)
        if sums is not None:
            return sums[:, 0:2], sums[:, 2:4], sums[:, 4:6]
        return self._cell_sums_numpy(u, len(poses))

    def _cell_sums_numpy(self, u, n):
        """:meth:`_cell_sums` in numpy, from edge ends ``u`` in cell units."""
        pid, row, col, pa, px_, py_, fa, fx_ = self._segments(u)
        cell = self._table[row, col]  # (N, 6): force (zero above the grid), below, below_y
        f, below, below_y = cell[:, 0:2], cell[:, 2:4], cell[:, 4:6]
        s_a = pa[:, None] * f + fa[:, None] * below
        s_x = px_[:, None] * f + fx_[:, None] * below
        s_y = py_[:, None] * f + fa[:, None] * below_y

        def total(v):
            return np.column_stack([np.bincount(pid, v[:, 0], n), np.bincount(pid, v[:, 1], n)])

        return total(s_a), total(s_x), total(s_y)

    def _cell_lift(self, part, poses):
        n = len(poses)
        sa, sx, sy = self._cell_sums(part, poses)
        px, py = self.pitch
        pc = part.centroid_world(poses)
        force = px * py * sa
        moment = (
            px
            * py
            * (
                (self.origin[0] - pc[:, 0]) * sa[:, 1]
                - (self.origin[1] - pc[:, 1]) * sa[:, 0]
                + px * sx[:, 1]
                - py * sy[:, 0]
            )
        )
        return Wrench(force, moment, np.zeros(n))



def _left_of(part, poses, angle, through):
    """Area ``(P,)`` of the part left of the line through ``through`` (world, m) at
    ``angle`` (rad), and its first moment ``(P, 2)`` about the part's centroid."""
    d = np.array([math.cos(angle), math.sin(angle)])
    normal = np.array([-d[1], d[0]])
    offset = dot2(part.centroid_world(poses) - np.asarray(through, float), normal)
    a, b = part.centered_edges
    area, qu, qv = integrals.halfplane_moments(a, b, angle - poses[:, 2], offset)
    return area, qu[:, None] * d + qv[:, None] * normal


def _lines_left_of(part, poses, lines, axes):
    """:func:`_left_of` for several axis-parallel lines at once: world coordinates
    ``lines`` (L,) along ``axes`` (L,: 0 a vertical line at x, direction +y, left =
    smaller x; 1 a horizontal line at y, direction +x, left = larger y).  Returns area
    (P, L) and first moments about the centroid (P, L, 2)."""
    n, n_lines = len(poses), len(lines)
    angle = np.where(axes == 0, 0.5 * np.pi, 0.0)
    d = np.column_stack([np.cos(angle), np.sin(angle)])  # (L, 2)
    normal = np.column_stack([-d[:, 1], d[:, 0]])
    c = part.centroid_world(poses)  # (P, 2)
    # signed distance of each centroid from each line, positive on its left: x_k - x
    # for vertical lines, y - y_k for horizontal ones
    offset = np.where(axes == 0, lines[None, :] - c[:, :1], c[:, 1:] - lines[None, :])
    a, b = part.centered_edges
    phi = (angle[None, :] - poses[:, 2:3]).ravel()
    area, qu, qv = integrals.halfplane_moments(a, b, phi, offset.ravel())
    qu, qv = qu.reshape(n, n_lines, 1), qv.reshape(n, n_lines, 1)
    return area.reshape(n, n_lines), qu * d[None] + qv * normal[None]


#: At most this many cell lines (both axes together) where a separable grid's forces
#: change.  Measured (CPU time): a coarse radial field (2 lines) ticks 50 dies in 22 ms
#: instead of 31-36 ms by cell sums; the feeder's lanes (up to 16 lines, many parts over
#: the edge) ran 8.0-8.4 s instead of 6.1-7.0 s, so many lines keep the cell sum.
MAX_SEPARABLE_LINES = 4


def _separable(forces, origin, pitch):
    """``(lines, axes, jumps, base)`` when the x forces depend on the column only and
    the y forces on the row only, with at most ``MAX_SEPARABLE_LINES`` change lines:
    each line's world coordinate and axis (0: vertical, where the x force drops by
    ``jump`` from left to right; 1: horizontal, where the y force rises by ``jump`` from
    below to above), and ``base`` = (the last column's x force, the first row's y
    force).  Else None."""
    fx_cols, fy_rows = forces[0, :, 0], forces[:, 0, 1]
    if not (np.all(forces[-1, :, 0] == fx_cols) and np.all(forces[:, -1, 1] == fy_rows)
            and np.all(forces[..., 0] == fx_cols[None, :])
            and np.all(forces[..., 1] == fy_rows[:, None])):
        return None
    kx = np.flatnonzero(fx_cols[1:] != fx_cols[:-1]) + 1
    ky = np.flatnonzero(fy_rows[1:] != fy_rows[:-1]) + 1
    if len(kx) + len(ky) > MAX_SEPARABLE_LINES:
        return None
    lines = np.concatenate([origin[0] + kx * pitch[0], origin[1] + ky * pitch[1]])
    axes = np.concatenate([np.zeros(len(kx), int), np.ones(len(ky), int)])
    jumps = np.concatenate([fx_cols[kx - 1] - fx_cols[kx], fy_rows[ky] - fy_rows[ky - 1]])
    return lines, axes, jumps, np.array([fx_cols[-1], fy_rows[0]])


def _cross(q, f):
    """z of ``q x f`` for rows ``q`` (P, 2) and one vector ``f`` (2,)."""
    return q[:, 0] * f[1] - q[:, 1] * f[0]


def _two_halves(forces, origin, pitch):
    """``(angle, through, f_left, f_right, coarse)`` when the grid carries one force on
    each side of one cell line (``angle`` the line's direction, ``through`` a point of
    it, world frame; ``f_left`` the force on its left), or one force everywhere; else
    None.  ``coarse`` is the same field's forces on the fewest equal cells: one cell
    for one force, ``gcd(k, n)`` lines wide for a split after line ``k`` of ``n``."""
    rows, cols = forces.shape[:2]
    first = forces[0, 0]
    if np.all(forces[-1, -1] == first) and np.all(forces == first):
        return 0.0, np.asarray(origin, float).copy(), first.copy(), first.copy(), forces[:1, :1]
    for axis in (1, 0):  # a vertical line between columns, then a horizontal one
        lines = forces[0] if axis == 1 else forces[:, 0]  # one force per column (row)
        last = forces[-1] if axis == 1 else forces[:, -1]  # a cheap first test
        if not (np.all(last == lines)
                and np.all(forces == (lines[None] if axis == 1 else lines[:, None]))):
            continue
        change = np.flatnonzero(np.any(lines[1:] != lines[:-1], axis=1)) + 1
        if len(change) != 1:
            continue
        k = int(change[0])
        if axis == 1:  # x = x_k, pointing +y: the columns before k lie on its left
            through = np.array([origin[0] + k * pitch[0], origin[1]])
            coarse = forces[:1, :: math.gcd(k, cols)]
            return 0.5 * np.pi, through, lines[0].copy(), lines[k].copy(), coarse.copy()
        through = np.array([origin[0], origin[1] + k * pitch[1]])  # pointing +x
        coarse = forces[:: math.gcd(k, rows), :1]
        return 0.0, through, lines[k].copy(), lines[0].copy(), coarse.copy()
    return None
