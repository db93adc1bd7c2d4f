"""Rigid planar parts: validated geometry, mass properties, symmetry and poses.

A part is one or more disjoint polygons ("pads") in its own body frame, in metres.
Each pad is an exterior ring with optional holes.  A pose ``(x, y, theta)`` places
the body frame in the world: ``world = R(theta) @ body + (x, y)``, theta counter-
clockwise in radians.  Every lifted-force routine works on the oriented boundary
edges that :class:`Part` precomputes (exteriors counter-clockwise, holes clockwise).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np
import shapely
from shapely import affinity
from shapely.geometry import MultiPolygon, Polygon
from shapely.geometry.polygon import orient
from shapely.validation import explain_validity

from ..formats.jsonpath import points
from .integrals import compiled

DEFAULT_MAX_VERTICES = 10_000


def cross2(a, b):
    """z-component of the cross product of 2-vectors along the last axis."""
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def dot2(a, b):
    """Dot product of 2-vectors along the last axis, element by element.  Unlike
    ``a @ b`` (BLAS, whose kernels round a row by its place in the array), each row's
    value does not depend on the other rows: a batch of poses split in pieces gives the
    same bits."""
    return a[..., 0] * b[..., 0] + a[..., 1] * b[..., 1]


def wrap_angle(theta):
    """Wrap angles to ``[0, 2*pi)``."""
    return np.mod(theta, 2.0 * math.pi)


def display_degrees(rad):
    """An angle in degrees in [0, 360) for display (2 pi - 1e-12 shows as 0)."""
    d = math.degrees(rad) % 360.0
    return 0.0 if d > 360.0 - 5e-4 else d


def _ring_array(ring, where):
    try:
        arr = np.asarray(ring, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{where}: vertices must be numbers [[x, y], ...] ({exc})") from None
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise ValueError(f"{where}: vertices must have shape (n, 2), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        bad = int(np.argwhere(~np.isfinite(arr))[0][0])
        raise ValueError(f"{where}: vertex {bad} is not finite: {arr[bad].tolist()}")
    if len(arr) >= 2 and np.array_equal(arr[0], arr[-1]):
        arr = arr[:-1]
    if len(arr) < 3:
        raise ValueError(f"{where}: a polygon needs at least 3 vertices, got {len(arr)}")
    return arr


def _is_ring(obj):
    """True when ``obj`` looks like [[x, y], ...] rather than [[[x, y], ...], ...]."""
    try:
        first = obj[0]
        return np.ndim(first) == 1 or (len(first) == 2 and np.isscalar(first[0]))
    except (TypeError, IndexError, KeyError):
        return False


@dataclass(frozen=True)
class MassProperties:
    """Area-weighted mass properties of a part in its body frame (SI units).

    Attributes
    ----------
    area : float
        Area A (m^2).
    centroid : ndarray (2,)
        Centre of area in the body frame (m).
    second_moments : ndarray (3,)
        Central second moments ``(Ixx, Iyy, Ixy)`` = integrals of x^2, y^2, xy about
        the centroid (m^4).
    polar_moment : float
        J = Ixx + Iyy about the centroid (m^4).
    principal_angle : float
        Angle (rad, in [0, pi)) of the major principal axis (direction of largest spread).
    principal_moments : ndarray (2,)
        Second moments along the major and the minor principal axis (m^4).
    radius : float
        r_P, the largest distance from the centroid to a point of the part (Def. 11), m.
    """

    area: float
    centroid: np.ndarray
    second_moments: np.ndarray
    polar_moment: float
    principal_angle: float
    principal_moments: np.ndarray
    radius: float


def json_polygons(value, path):
    """Rings of finite ``[x, y]`` points from a ``polygons`` list whose structure the JSON
    Schema has checked (each entry a ring, or a list of rings ``[exterior, hole, ...]``)."""
    out = []
    for i, entry in enumerate(value):
        p = f"{path}[{i}]"
        if isinstance(entry[0][0], list):  # a list of rings
            out.append([points(r, f"{p}[{k}]", minimum=3) for k, r in enumerate(entry)])
        else:
            out.append(points(entry, p, minimum=3))
    return out


class Part:
    """A rigid planar part made of one or more polygons (body frame, metres).

    Parameters
    ----------
    polygons : sequence
        Each entry is a ring ``[[x, y], ...]`` or a list of rings
        ``[exterior, hole, ...]``.  A ring may repeat its first vertex at the end.
    name : str, optional
        Label used in messages and pictures.
    max_vertices : int
        Largest total vertex count accepted (default 10,000).
    area_tol : float
        Relative area under which an overlap of pads counts as touching (default 1e-9).

    Raises
    ------
    ValueError
        Naming the defect: non-finite numbers, too few vertices, zero area,
        self-intersection (with the location), overlapping pads, too many vertices.
    """

    def __init__(self, polygons, name=None, max_vertices=DEFAULT_MAX_VERTICES, area_tol=1e-9):
        self.name = name or "part"
        if isinstance(polygons, (Polygon, MultiPolygon)):
            polygons = _rings_from_shapely(polygons)
        if not isinstance(polygons, (list, tuple)) or len(polygons) == 0:
            raise ValueError("part: 'polygons' must be a non-empty list of polygons")
        pads = []
        total = 0
        for i, entry in enumerate(polygons):
            rings = [entry] if _is_ring(entry) else list(entry)
            if not rings:
                raise ValueError(f"polygon {i}: no rings")
            arrs = [
                _ring_array(r, f"polygon {i}" + ("" if k == 0 else f" hole {k - 1}"))
                for k, r in enumerate(rings)
            ]
            total += sum(len(a) for a in arrs)
            if total > max_vertices:
                raise ValueError(
                    f"part has more than {max_vertices} vertices (limit max_vertices)"
                )
            centred = arrs[0] - arrs[0].mean(axis=0)
            sv = np.linalg.svd(centred, compute_uv=False)
            if not sv[-1] > 1e-12 * max(sv[0], 1e-300):
                raise ValueError(f"polygon {i} has zero area (all vertices on one line)")
            poly = Polygon(arrs[0], arrs[1:])
            if not poly.is_valid:
                raise ValueError(f"polygon {i}: invalid geometry: {explain_validity(poly)}")
            if not poly.area > 0.0:
                raise ValueError(f"polygon {i} has zero area")
            pads.append(orient(poly, 1.0))
        scale = sum(p.area for p in pads)
        if len(pads) > 1:
            tree = shapely.STRtree(pads)
            for i, j in zip(*tree.query(pads, predicate="intersects")):
                if i < j:
                    overlap = pads[i].intersection(pads[j]).area
                    if overlap > area_tol * scale:
                        raise ValueError(
                            f"polygons {i} and {j} overlap (shared area {overlap:.3g} m^2)"
                        )
        self.pads = tuple(pads)
        self.geometry = pads[0] if len(pads) == 1 else MultiPolygon(pads)
        starts, ends, following = [], [], []
        for poly in pads:
            for ring in [poly.exterior, *poly.interiors]:
                xy = np.asarray(ring.coords)[:-1]
                first = sum(len(x) for x in starts)
                following.append(first + (np.arange(len(xy)) + 1) % len(xy))
                starts.append(xy)
                ends.append(np.roll(xy, -1, axis=0))
        self._next_edge = np.concatenate(following)
        self._edge_a = np.concatenate(starts)
        self._edge_b = np.concatenate(ends)

    # ------------------------------------------------------------------ geometry
    @property
    def n_vertices(self):
        return len(self._edge_a)

    @property
    def edges(self):
        """Oriented boundary edges ``(a, b)`` in the body frame, each ``(E, 2)``."""
        return self._edge_a, self._edge_b

    @cached_property
    def edge_ends(self):
        """Every edge's start, then every edge's end, body frame ``(2E, 2)``: both ends
        placed in one :meth:`world_points` call."""
        return np.concatenate([self._edge_a, self._edge_b])

    @cached_property
    def line_clip(self):
        """The boundary prepared for clipping by many lines (:class:`LineClip`)."""
        from .integrals import LineClip

        return LineClip(*self.centered_edges, self._next_edge)

    @cached_property
    def centered_edges(self):
        """Boundary edges relative to the centroid, body axes, ``(a, b)`` each ``(E, 2)``."""
        c = self.mass.centroid
        return self._edge_a - c, self._edge_b - c

    def to_json(self):
        """``{"polygons": [...]}``: a ring per pad, or ``[exterior, holes...]`` with holes."""
        out = []
        for poly in self.pads:
            ext = np.asarray(poly.exterior.coords)[:-1].tolist()
            if poly.interiors:
                out.append([ext] + [np.asarray(h.coords)[:-1].tolist() for h in poly.interiors])
            else:
                out.append(ext)
        return {"polygons": out}

    @classmethod
    def from_json(cls, obj, name=None, path="part", validated=False):
        """Parse ``{"polygons": [...]}`` or ``{"vertices": [[x, y], ...]}`` (metres).

        The structure is checked against the published JSON Schema (``#/$defs/part`` of
        ``msg_docs/strategy.schema.json``: keys ``polygons``/``vertices``, ``name``,
        ``description``; rings of at least 3 ``[x, y]`` points) unless the caller
        ``validated`` it already; then numbers for finiteness and the geometry.
        ValueError messages start with the JSON path."""
        if not validated:
            from ..formats.schema import check

            check(obj, "part", path)
        if "polygons" in obj:
            polys, where = obj["polygons"], f"{path}.polygons"
        else:
            polys, where = [obj["vertices"]], f"{path}.vertices"
        rings = json_polygons(polys, where)
        try:
            return cls(rings, name=name or obj.get("name"))
        except ValueError as exc:
            raise ValueError(f"{where}: {exc}") from None

    def world_geometry(self, pose):
        """The part as a shapely geometry placed at ``pose = (x, y, theta)``."""
        return self.world_geometries(np.reshape(np.asarray(pose, dtype=float), (1, 3)))[0]

    def world_geometries(self, poses):
        """The part placed at every pose ``(P, 3)``: an object array of ``P`` shapely
        geometries, each bitwise what ``shapely.affinity.rotate`` about the origin and
        ``translate`` give (the same cosines, sines and rounding), in one
        ``shapely.transform`` call instead of two per pose."""
        poses = np.atleast_2d(np.asarray(poses, dtype=float))
        n = len(poses)
        if not n:
            return np.empty(0, dtype=object)
        # shapely.affinity.rotate's cosines and sines: math's, flushed to zero below 2.5e-16
        cs = np.array([[math.cos(t), math.sin(t)] for t in poses[:, 2].tolist()])
        cs[np.abs(cs) < 2.5e-16] = 0.0
        base = self.geometry
        m = shapely.get_num_coordinates(base)

        def place(coords):
            xy = coords.reshape(n, m, 2)
            x, y = xy[..., 0], xy[..., 1]
            c, s = cs[:, 0:1], cs[:, 1:2]
            out = np.empty_like(xy)
            out[..., 0] = (c * x - s * y) + poses[:, 0:1]
            out[..., 1] = (s * x + c * y) + poses[:, 1:2]
            return out.reshape(-1, 2)

        return shapely.transform(np.full(n, base, dtype=object), place)

    def world_points(self, points, poses):
        """Body points ``(N, 2)`` at poses ``(P, 3)`` -> world points ``(P, N, 2)``."""
        poses = np.atleast_2d(np.asarray(poses, dtype=float))
        pts = np.asarray(points, dtype=float)
        fast = compiled()
        if fast is not None and pts.ndim == 2 and poses.ndim == 2:
            return fast.placed_points(pts, poses)
        c = np.cos(poses[:, 2])[:, None]
        s = np.sin(poses[:, 2])[:, None]
        out = np.empty((len(poses), len(pts), 2))
        out[..., 0] = c * pts[:, 0] - s * pts[:, 1] + poses[:, 0:1]
        out[..., 1] = s * pts[:, 0] + c * pts[:, 1] + poses[:, 1:2]
        return out

    def centroid_world(self, poses):
        """World centroid of the part at poses ``(P, 3)`` -> ``(P, 2)``."""
        return self.world_points(self.mass.centroid[None, :], poses)[:, 0, :]

    def pose_from_centroid(self, centroid, theta):
        """Body-origin pose from a world centroid ``(P, 2)`` and angles ``(P,)``."""
        centroid = np.atleast_2d(np.asarray(centroid, dtype=float))
        theta = np.atleast_1d(np.asarray(theta, dtype=float))
        fast = compiled()
        if fast is not None and centroid.ndim == 2 and theta.ndim == 1 and len(theta) == len(
                centroid):
            return fast.origin_poses(centroid, theta, self.mass.centroid)
        cx, cy = self.mass.centroid
        c, s = np.cos(theta), np.sin(theta)
        return np.column_stack(
            [centroid[:, 0] - (c * cx - s * cy), centroid[:, 1] - (s * cx + c * cy), theta]
        )

    # ------------------------------------------------------------ mass properties
    @cached_property
    def mass(self) -> MassProperties:
        a, b = self._edge_a, self._edge_b
        cr = cross2(a, b)
        area = 0.5 * cr.sum()
        cx = ((a[:, 0] + b[:, 0]) * cr).sum() / (6.0 * area)
        cy = ((a[:, 1] + b[:, 1]) * cr).sum() / (6.0 * area)
        c = np.array([cx, cy])
        pa, pb = a - c, b - c
        cr = cross2(pa, pb)
        ixx = (cr * (pa[:, 0] ** 2 + pa[:, 0] * pb[:, 0] + pb[:, 0] ** 2)).sum() / 12.0
        iyy = (cr * (pa[:, 1] ** 2 + pa[:, 1] * pb[:, 1] + pb[:, 1] ** 2)).sum() / 12.0
        ixy = (
            cr
            * (
                pa[:, 0] * pb[:, 1]
                + 2 * pa[:, 0] * pa[:, 1]
                + 2 * pb[:, 0] * pb[:, 1]
                + pb[:, 0] * pa[:, 1]
            )
        ).sum() / 24.0
        phi = 0.5 * math.atan2(2.0 * ixy, ixx - iyy)
        mean, half = 0.5 * (ixx + iyy), math.hypot(0.5 * (ixx - iyy), ixy)
        radius = float(np.sqrt((pa**2).sum(axis=1)).max())
        return MassProperties(
            area=float(area),
            centroid=c,
            second_moments=np.array([ixx, iyy, ixy]),
            polar_moment=float(ixx + iyy),
            principal_angle=float(np.mod(phi, math.pi)),
            principal_moments=np.array([mean + half, mean - half]),
            radius=radius,
        )

    # ------------------------------------------------------------------ symmetry
    def near_symmetry(self, max_order=12):
        """The rotation the part comes closest to being symmetric under, beyond its
        exact symmetry.

        For each k in 2 ... ``max_order`` whose turn 2 pi / k is not a symmetry of the
        part (:meth:`symmetry_order`), the area of the symmetric difference between
        the part and its copy turned by 2 pi / k about the centroid, as a share of the
        part's area (shapely).

        Returns
        -------
        k : int
            The order of the closest rotation (0 when every k up to ``max_order`` is
            an exact symmetry).
        share : float
            Its symmetric difference over the part's area: 0 for a symmetry, about
            2 for a turn that leaves the part nowhere near itself.
        """
        cached = self.__dict__.setdefault("_near_sym_cache", {})
        if max_order not in cached:
            exact = self.symmetry_order()
            g, c = self.geometry, tuple(self.mass.centroid)
            shares = [
                (float(shapely.area(shapely.symmetric_difference(
                    g, affinity.rotate(g, 360.0 / k, origin=c)))) / self.mass.area, k)
                for k in range(2, max_order + 1) if exact % k
            ]
            cached[max_order] = (min(shares)[1], min(shares)[0]) if shares else (0, 0.0)
        return cached[max_order]

    def symmetry_order(self, tol=1e-3, max_order=360):
        """Largest k such that rotating the part by 2*pi/k about its centroid maps it
        onto itself, every vertex landing within ``tol * r_P`` of a vertex.

        A rotation symmetry permutes the corners (collinear vertices dropped) in orbits
        of k, so k divides their number N and only the divisors of N are tried, largest
        first.  For each, the rotated corners are matched to their nearest corners (a
        k-d tree), and the match must be one-to-one and carry every edge to an edge:
        O(N log N) per divisor, O(N log N d(N)) in all.
        """
        cached = self.__dict__.setdefault("_sym_cache", {})
        key = (tol, max_order)
        if key not in cached:
            cached[key] = self._symmetry_order(tol, max_order)
        return cached[key]

    def _symmetry_order(self, tol, max_order):
        from scipy.spatial import cKDTree

        mp = self.mass
        eps = tol * mp.radius
        corners, following = _corners(self.pads, eps)
        n = len(corners)
        rel = corners - mp.centroid
        tree = cKDTree(rel)
        divisors = [k for k in range(min(n, max_order), 1, -1) if n % k == 0]
        probe = np.linspace(0, n - 1, min(n, 8)).astype(int)
        for k in divisors:
            c, s = math.cos(2.0 * math.pi / k), math.sin(2.0 * math.pi / k)
            rot = np.array([[c, -s], [s, c]])
            if tree.query(rel[probe] @ rot.T)[0].max() > eps:
                continue  # a few corners rule most orders out
            dist, mate = tree.query(rel @ rot.T)
            if dist.max() > eps or len(np.unique(mate)) != n:
                continue
            if np.array_equal(mate[following], following[mate]):
                return k
        return 1


def _corners(pads, eps):
    """The corners of every ring of ``pads`` (vertices further than ``eps`` from the
    chord of their neighbours) and, for each, the index of the next corner on its ring."""
    points, following = [], []
    total = 0
    for poly in pads:
        for ring in [poly.exterior, *poly.interiors]:
            xy = np.asarray(ring.coords)[:-1]
            prev, nxt = np.roll(xy, 1, axis=0), np.roll(xy, -1, axis=0)
            chord = nxt - prev
            length = np.hypot(chord[:, 0], chord[:, 1])
            off = np.abs(cross2(chord, xy - prev)) / np.where(length > 0, length, 1.0)
            keep = xy[(off > eps) | (length == 0)]
            if len(keep) < 3:
                keep = xy
            m = len(keep)
            points.append(keep)
            following.append(total + (np.arange(m) + 1) % m)
            total += m
    return np.concatenate(points), np.concatenate(following)


def _rings_from_shapely(geom):
    polys = [geom] if isinstance(geom, Polygon) else list(geom.geoms)
    out = []
    for p in polys:
        ext = np.asarray(p.exterior.coords)[:-1].tolist()
        out.append([ext] + [np.asarray(h.coords)[:-1].tolist() for h in p.interiors])
    return out
