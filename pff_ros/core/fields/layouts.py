"""Fields laid out in space (§7 "massively parallel"): one field repeated in the cells of
a trap array (:class:`Tiled`), and different fields in zones along a feeder's lane
(:class:`Zoned`).  Both lift through the field sampled on a fine grid."""

from __future__ import annotations

import math

import numpy as np

from .fields import Field
from .grid import GridField


def _without_sampled_grid(self):
    """Pickled without the lift's sampled grid, a cache built again when first needed
    (a zoned push over microcilia samples 6 MB; its definition is a few hundred bytes)."""
    state = self.__dict__.copy()
    state["_grid"] = None
    return state


class Tiled(Field):
    """A field repeated in a grid of cells (a trap array, §7 "massively parallel"): in
    cell ``(i, j)`` (row i, column j) the field is ``field(p - c_ij)``, ``c_ij`` the
    cell's centre; zero outside the ``rows x cols`` cells.

    Parameters
    ----------
    field : Field
        The field of one cell, in coordinates relative to the cell centre (m).
    origin : (2,) array_like
        Lower-left corner of cell (0, 0) (m).
    cell : (2,) array_like
        Cell size ``(sx, sy)`` (m).
    shape : (int, int)
        ``(rows, cols)``.

    The lift is the exact lift of the field sampled on a grid of 16 x 16 samples per
    cell (on an actuator array the compiler's realised grid is what is simulated).
    """

    type_name = "tiled"
    has_potential = False

    def __init__(self, field, origin, cell, shape):
        if field.time_varying:
            raise ValueError("tiled: the field of a cell cannot be time-varying")
        self.field = field
        self.origin = np.asarray(origin, dtype=float).reshape(2)
        self.cell = np.asarray(cell, dtype=float).reshape(2)
        if not np.all(self.cell > 0):
            raise ValueError(f"tiled: cell size must be positive, got {self.cell.tolist()}")
        rows, cols = (int(v) for v in shape)
        if rows < 1 or cols < 1 or rows * cols > 100_000:
            raise ValueError(f"tiled: shape must be 1..100000 cells, got {[rows, cols]}")
        self.rows, self.cols = rows, cols
        self._grid = None

    def centres(self):
        """Cell centres ``(rows * cols, 2)`` (m), row by row."""
        j, i = np.meshgrid(np.arange(self.cols), np.arange(self.rows))
        idx = np.column_stack([j.ravel(), i.ravel()])
        return self.origin + (idx + 0.5) * self.cell

    def cell_of(self, points):
        """Flat cell index of each point (-1 outside the cells)."""
        pts = np.asarray(points, dtype=float)
        ij = np.floor((pts - self.origin) / self.cell).astype(np.int64)
        inside = (
            (ij[..., 0] >= 0)
            & (ij[..., 0] < self.cols)
            & (ij[..., 1] >= 0)
            & (ij[..., 1] < self.rows)
        )
        return np.where(inside, ij[..., 1] * self.cols + ij[..., 0], -1)

    def __call__(self, points, s=None):
        pts = np.asarray(points, dtype=float)
        ij = np.floor((pts - self.origin) / self.cell)
        inside = (
            (ij[..., 0] >= 0)
            & (ij[..., 0] < self.cols)
            & (ij[..., 1] >= 0)
            & (ij[..., 1] < self.rows)
        )
        local = pts - (self.origin + (ij + 0.5) * self.cell)
        return np.where(inside[..., None], self.field(local), 0.0)

    #: Samples per cell side of the lift's grid.
    SAMPLES_PER_CELL = 16

    __getstate__ = _without_sampled_grid

    def _sampled(self):
        if self._grid is None:
            n = self.SAMPLES_PER_CELL
            self._grid = GridField.sample(
                self, self.origin, self.cell / n, (self.rows * n, self.cols * n)
            )
        return self._grid

    def lift(self, part, poses, s=None):
        return self._sampled().lift(part, poses)

    def magnitude_scale(self, part):
        return self.field.magnitude_scale(part)

    @property
    def children(self):
        return (self.field,)

    def sample_count(self):
        return self.rows * self.cols * self.SAMPLES_PER_CELL**2

    def to_json(self):
        return {
            "type": "tiled",
            "field": self.field.to_json(),
            "origin": self.origin.tolist(),
            "cell": self.cell.tolist(),
            "shape": [self.rows, self.cols],
        }


class Zoned(Field):
    """Different fields side by side along x (a feeder laid out in space): zone k holds
    ``fields[k]`` for ``edges[k] <= x < edges[k + 1]``; zero outside.  The lift is that of
    the field sampled on a grid of ``samples`` cells across the zones' height.

    Parameters
    ----------
    edges : array_like (K + 1,)
        Zone boundaries along x (m), increasing.
    fields : sequence of Field
        One per zone.
    ymin, ymax : float
        The zones' extent across the lane (m).
    samples : int
        Grid cells across the height for the lift.
    """

    type_name = "zoned"
    has_potential = False

    def __init__(self, edges, fields, ymin, ymax, samples=256):
        self.edges = np.asarray(edges, dtype=float).reshape(-1)
        self.fields = list(fields)
        if len(self.edges) != len(self.fields) + 1 or np.any(np.diff(self.edges) <= 0):
            raise ValueError("zoned: edges must increase and number one more than the fields")
        if any(f.time_varying for f in self.fields):
            raise ValueError("zoned: a zone's field cannot be time-varying")
        self.ymin, self.ymax = float(ymin), float(ymax)
        if not self.ymax > self.ymin:
            raise ValueError("zoned: ymax must exceed ymin")
        self.samples = int(samples)
        self._grid = None

    def __call__(self, points, s=None):
        pts = np.asarray(points, dtype=float)
        out = np.zeros(pts.shape)
        inside_y = (pts[..., 1] >= self.ymin) & (pts[..., 1] < self.ymax)
        for k, f in enumerate(self.fields):
            sel = inside_y & (pts[..., 0] >= self.edges[k]) & (pts[..., 0] < self.edges[k + 1])
            if sel.any():
                out[sel] = f(pts[sel])
        return out

    __getstate__ = _without_sampled_grid

    def _columns(self):
        """Columns of the lift's grid (square samples across the zones' height)."""
        pitch = (self.ymax - self.ymin) / self.samples
        return int(math.ceil((self.edges[-1] - self.edges[0]) / pitch))

    def _sampled(self):
        if self._grid is None:
            pitch = (self.ymax - self.ymin) / self.samples
            self._grid = GridField.sample(
                self, (self.edges[0], self.ymin), pitch, (self.samples, self._columns())
            )
        return self._grid

    @property
    def children(self):
        return tuple(self.fields)

    def sample_count(self):
        return self.samples * self._columns()

    def lift(self, part, poses, s=None):
        return self._sampled().lift(part, poses)

    def magnitude_scale(self, part):
        return max(f.magnitude_scale(part) for f in self.fields)

    def to_json(self):
        return {
            "type": "zoned",
            "edges": self.edges.tolist(),
            "fields": [f.to_json() for f in self.fields],
            "y_range": [self.ymin, self.ymax],
        }
