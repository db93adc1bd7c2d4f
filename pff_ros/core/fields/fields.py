"""Force fields on the plane, their potentials, and their lifted forces on parts.

Every field maps points ``(N, 2)`` (metres) to forces per unit area ``(N, 2)``
(N/m^2).  ``lift(part, poses)`` integrates the field over the part at each pose
(Def. 6, eqs. 12-15): the force ``F = int f dA`` (N) and the moment
``M = int (p - p_c) x f dA`` about the part's centroid (N m).  ``lifted_potential``
gives ``U_P = int U dA`` (J) where a potential exists.  Fields compose: ``f + g``,
``s * f``, :func:`morph`.  Lifting is linear, so composite fields lift exactly when
their terms do.

Exactness: constant, squeeze, skewed, coarse radial (half-plane clipping, Green's
theorem), linear radial, elliptic (closed-form polygon moments) and unit radial
(closed-form boundary integrals of ``|p - c|``) are exact to rounding.  The nodal
attractor's force, moment and potential are closed forms over the curve's nearest-feature
regions (:mod:`pff_ros.core.fields.nodal`), with adaptive quadrature (and its error bound) only
where a strongly bent curve's regions meet in a parabola.
"""

from __future__ import annotations

import math
from functools import cached_property
from typing import NamedTuple

import numpy as np

from ..geometry import integrals
from ..geometry.part import Part, cross2, dot2


class NoPotentialError(ValueError):
    """Raised when a potential is asked of a field that has none (e.g. skewed)."""


class Wrench(NamedTuple):
    """Lifted force ``(P, 2)`` (N), moment ``(P,)`` (N m) and an error bound ``(P,)``
    on the force (N; the moment's bound is ``error * part radius``); zero when exact.

    Attributes
    ----------
    force : ndarray (P, 2)
    moment : ndarray (P,)
    error : ndarray (P,)
    """

    force: np.ndarray
    moment: np.ndarray
    error: np.ndarray


def _poses(poses):
    poses = np.atleast_2d(np.asarray(poses, dtype=float))
    if poses.ndim != 2 or poses.shape[1] != 3:
        raise ValueError(f"poses must have shape (P, 3), got {poses.shape}")
    return poses


def _points(points):
    pts = np.asarray(points, dtype=float)
    if pts.shape[-1] != 2:
        raise ValueError(f"points must have shape (..., 2), got {pts.shape}")
    return pts


def _zeros_wrench(n):
    return Wrench(np.zeros((n, 2)), np.zeros(n), np.zeros(n))


class Field:
    """Base class: a force-per-area field ``f(p)`` with optional potential ``U``
    (``f = -grad U``).  Time-varying fields (morph) take ``s`` in [0, 1], the
    fraction of the step elapsed; others ignore it.

    Every field is called on points, ``field(points, s=None) -> (N, 2)`` forces per
    area (N/m^2) at ``points`` ``(N, 2)`` (m), and lifted onto parts,
    :meth:`lift` ``(part, poses, s=None) -> Wrench``; ``to_json`` gives its
    ``pff_ros/strategy/1`` form (:func:`~pff_ros.core.fields.field_json.field_from_json`
    reads it back).

    See Also
    --------
    Squeeze, Radial, Constant : the paper's fields
    pff_ros.core.fields.grid.GridField : what an actuator array realises
    """

    type_name = "field"
    has_potential = True
    time_varying = False

    def __call__(self, points, s=None):
        """The force per area at ``points``.

        Parameters
        ----------
        points : array_like (..., 2)
            World coordinates (m).
        s : float, optional
            Fraction of the step elapsed, in [0, 1] (time-varying fields only).

        Returns
        -------
        ndarray (..., 2)
            Force per area (N/m^2).
        """
        raise NotImplementedError

    def potential(self, points, s=None):
        """The potential ``U`` with ``f = -grad U`` at ``points`` (m): ``(...,)`` in N/m.

        Raises
        ------
        NoPotentialError
            For a field without one (skewed fields, grids, ...).
        """
        raise NoPotentialError(f"{self.type_name} field has no potential")

    def lift(self, part: Part, poses, s=None) -> Wrench:
        """The field integrated over the part at each pose (Def. 6, eqs. 12-15).

        Parameters
        ----------
        part : Part
        poses : array_like (P, 3)
            Body-origin poses ``(x, y, theta)`` (m, rad).
        s : float, optional
            Fraction of the step elapsed (time-varying fields only).

        Returns
        -------
        Wrench
            ``force`` (P, 2) in N, ``moment`` (P,) in N m about the part's centroid, and
            ``error`` (P,), a bound on the integration error where it is not exact.

        Examples
        --------
        >>> import numpy as np
        >>> from pff_ros.core import Squeeze, load_part
        >>> w = Squeeze(0.0).lift(load_part("square"), np.array([[0.0, 1e-3, 0.0]]))
        >>> bool(w.force[0, 1] < 0)  # above the line: pushed down towards it
        True
        """
        raise NotImplementedError

    def lifted_potential(self, part: Part, poses, s=None):
        """The potential integrated over the part at each pose (P,), in N m: its
        minima are the stable poses (§5).

        Raises
        ------
        NoPotentialError
            For a field without a potential.
        """
        raise NoPotentialError(f"{self.type_name} field has no potential")

    def magnitude_scale(self, part: Part) -> float:
        """Typical force per area over the part (N/m^2): sets speed and time scales."""
        raise NotImplementedError

    def to_json(self) -> dict:
        """The field's object of the strategy schema (``#/$defs/field``); read back with
        :func:`pff_ros.core.fields.field_json.field_from_json`."""
        raise NotImplementedError

    @property
    def children(self):
        """The fields this one is built of (none for a basic field)."""
        return ()

    def sample_count(self) -> int:
        """Samples of the grid this field's own lift samples it on (0: lifted in closed
        form or through its children).  What a strategy costs to compile or simulate is
        bounded with it before any grid is made."""
        return 0

    # composition ------------------------------------------------------------
    def __add__(self, other):
        if isinstance(other, (int, float)) and other == 0:
            return self
        if not isinstance(other, Field):
            return NotImplemented
        terms = (self.terms if isinstance(self, Sum) else [self]) + (
            other.terms if isinstance(other, Sum) else [other]
        )
        return Sum(terms)

    __radd__ = __add__

    def __mul__(self, factor):
        if isinstance(factor, (int, float, np.floating)) and not isinstance(factor, bool):
            return Scaled(float(factor), self)
        return NotImplemented

    __rmul__ = __mul__

    def __neg__(self):
        return Scaled(-1.0, self)

    def __repr__(self):
        return f"{type(self).__name__}({self.to_json()})"


#: Most samples of sampled-lift grids (tiled and zoned fields) one strategy may ask for:
#: 2^22 samples are 64 MB of forces.  A batch strategy asks for a few thousand; a 2 kB
#: message with micrometre cells would ask for gigabytes.
MAX_STRATEGY_SAMPLES = 1 << 22


def field_samples(field: Field) -> int:
    """Samples of every sampled-lift grid in ``field`` and the fields it is built of."""
    todo, total = [field], 0
    while todo:
        f = todo.pop()
        total += f.sample_count()
        todo.extend(f.children)
    return total


def samples_refusal(fields, limit=MAX_STRATEGY_SAMPLES):
    """Why ``fields`` (one per step) would cost too much to lift, simulate or compile,
    before any grid is made (None when they would not): the sampled-lift grids of all
    steps together must stay within ``limit`` samples."""
    per_step = [field_samples(f) for f in fields]
    total = sum(per_step)
    if total <= limit:
        return None
    worst = int(np.argmax(per_step))
    return (
        f"the steps ask for {total:,} field samples ({per_step[worst]:,} in step "
        f"{worst + 1}, a {fields[worst].type_name} field), more than the {limit:,} allowed: "
        "tiled or zoned fields with cells or zones this fine are no device's fields"
    )


class Constant(Field):
    """Uniform force per area: the gravity-like G of R + delta G, and a push against a
    wall.

    Parameters
    ----------
    force : array_like (2,)
        Force per area (N/m^2), the same everywhere.
    """

    type_name = "constant"

    def __init__(self, force):
        self.force = np.asarray(force, dtype=float).reshape(2)

    def __call__(self, points, s=None):
        pts = _points(points)
        return np.broadcast_to(self.force, pts.shape).copy()

    def potential(self, points, s=None):
        return -(_points(points) @ self.force)

    def lift(self, part, poses, s=None):
        poses = _poses(poses)
        n = len(poses)
        force = np.tile(part.mass.area * self.force, (n, 1))
        return Wrench(force, np.zeros(n), np.zeros(n))

    def lifted_potential(self, part, poses, s=None):
        return -part.mass.area * dot2(part.centroid_world(_poses(poses)), self.force)

    def magnitude_scale(self, part):
        return float(np.hypot(*self.force))

    def to_json(self):
        return {"type": "constant", "force": self.force.tolist()}


class _LineField(Field):
    """Shared geometry of fields split by a line through ``through`` at ``angle``."""

    def __init__(self, angle, through=(0.0, 0.0), magnitude=1.0):
        self.angle = float(angle)
        self.through = np.asarray(through, dtype=float).reshape(2)
        self.magnitude = float(magnitude)
        self.direction = np.array([math.cos(self.angle), math.sin(self.angle)])
        self.normal = np.array([-math.sin(self.angle), math.cos(self.angle)])

    def signed_distance(self, points):
        """Distance of points from the line, positive on its left (m)."""
        return (_points(points) - self.through) @ self.normal

    def _halfplane(self, part, poses):
        poses = _poses(poses)
        offset = dot2(part.centroid_world(poses) - self.through, self.normal)
        a, b = part.centered_edges
        area_pos, qu, qv = integrals.halfplane_moments(a, b, self.angle - poses[:, 2], offset)
        return offset, area_pos, qu, qv


class Squeeze(_LineField):
    """Unit squeeze (Def. 1) scaled by ``magnitude``: ``f = -m sign(s) n``, where
    ``s`` is the signed distance to the line and ``n`` its left normal; zero on the
    line.  Potential ``U = m |s|``.

    Parameters
    ----------
    angle : float
        Direction of the squeeze line (rad).
    through : array_like (2,)
        A point of the line (m).
    magnitude : float
        ``m``: force per area (N/m^2).
    """

    type_name = "squeeze"

    def __call__(self, points, s=None):
        sd = self.signed_distance(points)
        return -self.magnitude * np.sign(sd)[..., None] * self.normal

    def potential(self, points, s=None):
        return self.magnitude * np.abs(self.signed_distance(points))

    def lift(self, part, poses, s=None):
        offset, area_pos, qu, _ = self._halfplane(part, poses)
        m = self.magnitude
        force = -m * (2.0 * area_pos - part.mass.area)[:, None] * self.normal
        return Wrench(force, -2.0 * m * qu, np.zeros(len(offset)))

    def lifted_potential(self, part, poses, s=None):
        offset, area_pos, _, qv = self._halfplane(part, poses)
        return self.magnitude * (2.0 * qv + 2.0 * offset * area_pos - part.mass.area * offset)

    def magnitude_scale(self, part):
        return abs(self.magnitude)

    def to_json(self):
        return {
            "type": "squeeze",
            "angle": self.angle,
            "through": self.through.tolist(),
            "magnitude": self.magnitude,
        }


class Skewed(_LineField):
    """Skewed squeeze (Def. 5): ``f = -m sign(s) (n - epsilon d)``, ``d`` the line
    direction.  With ``angle = pi/2`` this is the paper's ``-sign(x) (1, epsilon)``.
    It has no potential (Prop. 11).

    Parameters
    ----------
    angle : float
        Direction of the line (rad).
    through : array_like (2,)
        A point of the line (m).
    epsilon : float
        The skew: the share of force along the line.
    magnitude : float
        ``m``: force per area (N/m^2).
    """

    type_name = "skewed"
    has_potential = False

    def __init__(self, angle, through=(0.0, 0.0), epsilon=1.0, magnitude=1.0):
        super().__init__(angle, through, magnitude)
        self.epsilon = float(epsilon)
        if self.epsilon == 0.0:
            raise ValueError("skewed field: epsilon must be nonzero (epsilon = 0 is a squeeze)")
        self.push = self.normal - self.epsilon * self.direction

    def __call__(self, points, s=None):
        return -self.magnitude * np.sign(self.signed_distance(points))[..., None] * self.push

    def potential(self, points, s=None):
        raise NoPotentialError("skewed field has no potential (Prop. 11)")

    def lifted_potential(self, part, poses, s=None):
        raise NoPotentialError("skewed field has no potential (Prop. 11)")

    def lift(self, part, poses, s=None):
        offset, area_pos, qu, qv = self._halfplane(part, poses)
        m = self.magnitude
        force = -m * (2.0 * area_pos - part.mass.area)[:, None] * self.push
        return Wrench(force, -2.0 * m * (qu + self.epsilon * qv), np.zeros(len(offset)))

    def magnitude_scale(self, part):
        return abs(self.magnitude) * math.hypot(1.0, self.epsilon)

    def to_json(self):
        return {
            "type": "skewed",
            "angle": self.angle,
            "through": self.through.tolist(),
            "epsilon": self.epsilon,
            "magnitude": self.magnitude,
        }


class Radial(Field):
    """Unit radial field (Def. 7) scaled by ``magnitude``: ``f = -m (p - c)/|p - c|``,
    zero at the centre; potential ``U = m |p - c|``.  Lifted exactly: by the
    divergence theorem ``F = -m oint |p - c| n ds`` (closed form per edge),
    ``M = (c - p_c) x F`` and ``U_P = (m/3) oint |p - c| (p - c).n ds``.

    Parameters
    ----------
    center : array_like (2,)
        The sink ``c`` (m).
    magnitude : float
        ``m``: force per area (N/m^2).
    """

    type_name = "radial"

    def __init__(self, center=(0.0, 0.0), magnitude=1.0):
        self.center = np.asarray(center, dtype=float).reshape(2)
        self.magnitude = float(magnitude)

    def __call__(self, points, s=None):
        rel = _points(points) - self.center
        r2 = np.einsum("...i,...i->...", rel, rel)
        inv = np.zeros_like(r2)
        np.divide(-self.magnitude, np.sqrt(r2, out=r2), out=inv, where=r2 > 0)
        rel *= inv[..., None]
        return rel

    def potential(self, points, s=None):
        rel = _points(points) - self.center
        return self.magnitude * np.hypot(rel[..., 0], rel[..., 1])

    def _edge_terms(self, part, poses):
        a, b = part.edges
        n = len(poses)
        fast = integrals.compiled()
        if fast is not None and n:
            fx, fy, u = fast.radial_edge_sums(a, b, np.cos(poses[:, 2]), np.sin(poses[:, 2]),
                                              poses[:, 0] - self.center[0],
                                              poses[:, 1] - self.center[1])
            return np.column_stack([fx, fy]), u
        fx, fy, u = np.empty(n), np.empty(n), np.empty(n)
        for blk in integrals.pose_blocks(n, len(a)):
            p = poses[blk]
            c, s = np.cos(p[:, 2])[:, None], np.sin(p[:, 2])[:, None]
            tx, ty = (p[:, 0] - self.center[0])[:, None], (p[:, 1] - self.center[1])[:, None]
            ax = c * a[:, 0] - s * a[:, 1] + tx
            ay = s * a[:, 0] + c * a[:, 1] + ty
            bx = c * b[:, 0] - s * b[:, 1] + tx
            by = s * b[:, 0] + c * b[:, 1] + ty
            integral, k = integrals.distance_edge_integrals(ax, ay, bx, by)
            fx[blk] = (integral * (by - ay)).sum(-1)
            fy[blk] = -(integral * (bx - ax)).sum(-1)
            u[blk] = (integral * k).sum(-1) / 3.0
        return np.column_stack([fx, fy]), u

    def lift(self, part, poses, s=None):
        poses = _poses(poses)
        grad, _ = self._edge_terms(part, poses)
        force = -self.magnitude * grad
        arm = self.center - part.centroid_world(poses)
        return Wrench(force, cross2(arm, force), np.zeros(len(poses)))

    def lifted_potential(self, part, poses, s=None):
        _, u = self._edge_terms(part, _poses(poses))
        return self.magnitude * u

    def magnitude_scale(self, part):
        return abs(self.magnitude)

    def to_json(self):
        return {"type": "radial", "center": self.center.tolist(), "magnitude": self.magnitude}


class _QuadraticField(Field):
    """``f = -K (p - c)`` with a symmetric gain matrix K (N/m^3); exact lifts from
    the part's area, centroid and central second moments."""

    def __init__(self, center, gain_matrix):
        self.center = np.asarray(center, dtype=float).reshape(2)
        self.K = np.asarray(gain_matrix, dtype=float)

    def __call__(self, points, s=None):
        return -(_points(points) - self.center) @ self.K.T

    def potential(self, points, s=None):
        rel = _points(points) - self.center
        return 0.5 * np.einsum("...i,ij,...j->...", rel, self.K, rel)

    def lift(self, part, poses, s=None):
        poses = _poses(poses)
        d = part.centroid_world(poses) - self.center
        # row by row (d @ K.T through BLAS rounds a row by its place in the batch)
        force = -part.mass.area * (d[:, :1] * self.K[:, 0] + d[:, 1:] * self.K[:, 1])
        wxx, wyy, wxy = integrals.world_central_second_moments(
            part.mass.second_moments, poses[:, 2]
        )
        k11, k12, k22 = self.K[0, 0], self.K[0, 1], self.K[1, 1]
        moment = -(k12 * (wxx - wyy) + (k22 - k11) * wxy)
        return Wrench(force, moment, np.zeros(len(poses)))

    def lifted_potential(self, part, poses, s=None):
        poses = _poses(poses)
        d = part.centroid_world(poses) - self.center
        wxx, wyy, wxy = integrals.world_central_second_moments(
            part.mass.second_moments, poses[:, 2]
        )
        k11, k12, k22 = self.K[0, 0], self.K[0, 1], self.K[1, 1]
        trace = k11 * wxx + k22 * wyy + 2.0 * k12 * wxy
        return 0.5 * (trace + part.mass.area * np.einsum("pi,ij,pj->p", d, self.K, d))

    def magnitude_scale(self, part):
        return float(np.abs(np.linalg.eigvalsh(self.K)).max()) * part.mass.radius


class LinearRadial(_QuadraticField):
    """Continuous radial field R'(p) = -k (p - c) (Cor. 5); pivot = centroid.

    Parameters
    ----------
    center : array_like (2,)
        Where the field vanishes (m).
    gain : float
        ``k``: force per area per metre from the centre (N/m^3).
    """

    type_name = "linear_radial"

    def __init__(self, center=(0.0, 0.0), gain=1.0):
        self.gain = float(gain)
        super().__init__(center, self.gain * np.eye(2))

    def to_json(self):
        return {"type": "linear_radial", "center": self.center.tolist(), "gain": self.gain}


class Elliptic(_QuadraticField):
    """Elliptic field (Kavraki): ``f = -K (p - c)``, ``K = R(angle) diag(a, b) R(angle)^T``;
    its equilibria align the part's principal axes with the field's axes.

    Parameters
    ----------
    center : array_like (2,)
        Where the field vanishes (m).
    gains : (float, float)
        ``(a, b)``: force per area per metre along the field's two axes (N/m^3).
    angle : float
        Direction of the first axis (rad).
    """

    type_name = "elliptic"

    def __init__(self, center=(0.0, 0.0), gains=(1.0, 0.5), angle=0.0):
        self.gains = tuple(float(g) for g in gains)
        self.angle = float(angle)
        c, s = math.cos(self.angle), math.sin(self.angle)
        rot = np.array([[c, -s], [s, c]])
        super().__init__(center, rot @ np.diag(self.gains) @ rot.T)

    def to_json(self):
        return {
            "type": "elliptic",
            "center": self.center.tolist(),
            "gains": list(self.gains),
            "angle": self.angle,
        }


class CoarseRadial(Field):
    """Coarse radial field of Fig. 1b: ``m (-sign(x - cx), -sign(y - cy))``, the sum of
    two orthogonal squeezes through ``center``; potential ``m (|x-cx| + |y-cy|)``.

    Parameters
    ----------
    center : array_like (2,)
        The sink (m).
    magnitude : float
        Force per area of each squeeze (N/m^2).
    """

    type_name = "coarse_radial"

    def __init__(self, center=(0.0, 0.0), magnitude=1.0):
        self.center = np.asarray(center, dtype=float).reshape(2)
        self.magnitude = float(magnitude)
        self._parts = (
            Squeeze(0.0, self.center, self.magnitude),
            Squeeze(0.5 * math.pi, self.center, self.magnitude),
        )

    def __call__(self, points, s=None):
        return self._parts[0](points) + self._parts[1](points)

    def potential(self, points, s=None):
        return self._parts[0].potential(points) + self._parts[1].potential(points)

    def lift(self, part, poses, s=None):
        w0, w1 = (p.lift(part, poses) for p in self._parts)
        return Wrench(w0.force + w1.force, w0.moment + w1.moment, w0.error + w1.error)

    def lifted_potential(self, part, poses, s=None):
        return sum(p.lifted_potential(part, poses) for p in self._parts)

    def magnitude_scale(self, part):
        return abs(self.magnitude) * math.sqrt(2.0)

    @property
    def children(self):
        return self._parts

    def to_json(self):
        return {
            "type": "coarse_radial",
            "center": self.center.tolist(),
            "magnitude": self.magnitude,
        }


class Nodal(Field):
    """Nodal-line attractor of a vibratory plate (§2.2): unit force ``m`` toward the
    nearest point of a polyline; potential ``U = m dist(p, curve)``.

    Force and moment are boundary integrals of the potential (``F = -oint U n ds``,
    ``M = -oint U (p - p_c) x n ds``, exact identities for a Lipschitz potential), in
    closed form piece by piece over the curve's nearest-feature regions
    (:class:`~pff_ros.core.fields.nodal.NodalGeometry`), and so is ``U_P``.  Where a part
    reaches the overlap zone of a strongly bent curve they fall back to adaptive
    Gauss-Legendre panels (``U_P``: adaptive triangle quadrature); ``rtol`` bounds those
    errors relative to ``m * area`` (and ``m * area * r_P`` for moment and potential).

    Parameters
    ----------
    curve : array_like (K, 2)
        The nodal line, a polyline (m).
    magnitude : float
        ``m``: force per area toward the line (N/m^2).
    rtol : float
        Bound on the fall-back quadratures' relative error.
    """

    type_name = "nodal"

    def __init__(self, curve, magnitude=1.0, rtol=1e-7):
        self.curve = np.asarray(curve, dtype=float)
        if self.curve.ndim != 2 or self.curve.shape[1] != 2 or len(self.curve) < 2:
            raise ValueError("nodal field: curve must be a list of at least 2 [x, y] points")
        self.magnitude = float(magnitude)
        self.rtol = float(rtol)

    def __call__(self, points, s=None):
        dist, vec = integrals.polyline_distance(_points(points), self.curve)
        return self.magnitude * vec / np.where(dist > 0, dist, 1.0)[..., None]

    def potential(self, points, s=None):
        return self.magnitude * integrals.polyline_distance(_points(points), self.curve)[0]

    @cached_property
    def geometry(self):
        """The curve's nearest-feature regions
        (:class:`~pff_ros.core.fields.nodal.NodalGeometry`)."""
        from .nodal import NodalGeometry

        return NodalGeometry(self.curve)

    def lift(self, part, poses, s=None):
        """Exact (closed-form boundary integrals over the curve's nearest-feature regions,
        :mod:`pff_ros.core.fields.nodal`) wherever the part stays clear of the overlap zone of a
        strongly bent curve; adaptive quadrature with its error bound there."""
        poses = _poses(poses)
        n = len(poses)
        force, moment, error = np.empty((n, 2)), np.empty(n), np.zeros(n)
        exact = self.geometry.exact_for(part, poses)
        block = max(1, integrals.BLOCK_ELEMENTS // (8 * max(1, part.n_vertices)))
        idx = np.flatnonzero(exact)
        for start in range(0, len(idx), block):
            rows = idx[start : start + block]
            force[rows], moment[rows] = self.geometry.lift(part, poses[rows], self.magnitude)
        rest = np.flatnonzero(~exact)
        if rest.size:
            force[rest], moment[rest], error[rest] = self._quadrature_lift(part, poses[rest])
        return Wrench(force, moment, error)

    def _quadrature_lift(self, part, poses):
        a, b = part.edges
        r = part.mass.radius
        m = self.magnitude
        n = len(poses)
        force, moment, error = np.empty((n, 2)), np.empty(n), np.empty(n)
        tol = self.rtol * abs(m) * part.mass.area
        for blk in integrals.pose_blocks(n, 8 * len(a)):
            wa = part.world_points(a, poses[blk])
            wb = part.world_points(b, poses[blk])
            pc = part.centroid_world(poses[blk])[:, None, None, :]

            def values(pts, evec, pc=pc):
                d = m * integrals.polyline_distance(pts, self.curve)[0]
                arm = ((pts - pc) * evec).sum(-1) / r
                return np.stack([-d * evec[..., 1], d * evec[..., 0], d * arm], -1)

            total, err = integrals.boundary_quadrature(values, wa, wb, tol)
            force[blk] = total[:, :2]
            moment[blk] = total[:, 2] * r
            error[blk] = err
        return force, moment, error

    def lifted_potential(self, part, poses, s=None):
        """Closed form (:meth:`~pff_ros.core.fields.nodal.NodalGeometry.potential`) where the lift
        is exact; adaptive triangle quadrature elsewhere."""
        poses = _poses(poses)
        out = np.empty(len(poses))
        exact = self.geometry.exact_for(part, poses)
        if exact.any():
            out[exact] = self.geometry.potential(part, poses[exact], self.magnitude)
        if (~exact).any():
            out[~exact] = self._quadrature_potential(part, poses[~exact])
        return out

    def _quadrature_potential(self, part, poses):
        tris = self.__dict__.setdefault("_tris", {})
        key = id(part)
        if key not in tris:
            tris[key] = (part, integrals.triangulate(part.geometry))
        tol = self.rtol * abs(self.magnitude) * part.mass.area * part.mass.radius
        value, _ = integrals.area_quadrature(
            lambda w: self.magnitude * integrals.polyline_distance(w, self.curve)[0],
            tris[key][1],
            lambda pts: part.world_points(pts, poses),
            tol,
        )
        return value

    def magnitude_scale(self, part):
        return abs(self.magnitude)

    def to_json(self):
        return {"type": "nodal", "curve": self.curve.tolist(), "magnitude": self.magnitude}


class Sum(Field):
    """Superposition of fields: the force at a point is the sum of the terms' forces,
    and so are the lifted force and moment.

    Parameters
    ----------
    terms : sequence of Field
    """

    type_name = "sum"

    def __init__(self, terms):
        self.terms = list(terms)
        if not self.terms:
            raise ValueError("sum field needs at least one term")
        self.has_potential = all(t.has_potential for t in self.terms)
        self.time_varying = any(t.time_varying for t in self.terms)

    def __call__(self, points, s=None):
        return sum(t(points, s) for t in self.terms)

    def potential(self, points, s=None):
        return sum(t.potential(points, s) for t in self.terms)

    def lift(self, part, poses, s=None):
        ws = [t.lift(part, poses, s) for t in self.terms]
        return Wrench(
            sum(w.force for w in ws), sum(w.moment for w in ws), sum(w.error for w in ws)
        )

    def lifted_potential(self, part, poses, s=None):
        return sum(t.lifted_potential(part, poses, s) for t in self.terms)

    def magnitude_scale(self, part):
        return sum(t.magnitude_scale(part) for t in self.terms)

    @property
    def children(self):
        return tuple(self.terms)

    def to_json(self):
        return {"type": "sum", "terms": [t.to_json() for t in self.terms]}


class Scaled(Field):
    """``factor * field``.

    Parameters
    ----------
    factor : float
    field : Field
    """

    type_name = "scaled"

    def __init__(self, factor, field):
        self.factor = float(factor)
        self.field = field
        self.has_potential = field.has_potential
        self.time_varying = field.time_varying

    def __call__(self, points, s=None):
        return self.factor * self.field(points, s)

    def potential(self, points, s=None):
        return self.factor * self.field.potential(points, s)

    def lift(self, part, poses, s=None):
        w = self.field.lift(part, poses, s)
        return Wrench(self.factor * w.force, self.factor * w.moment, abs(self.factor) * w.error)

    def lifted_potential(self, part, poses, s=None):
        return self.factor * self.field.lifted_potential(part, poses, s)

    def magnitude_scale(self, part):
        return abs(self.factor) * self.field.magnitude_scale(part)

    @property
    def children(self):
        return (self.field,)

    def to_json(self):
        return {"type": "scaled", "factor": self.factor, "field": self.field.to_json()}


class Morph(Field):
    """Continuous morph ``(1 - s) from + s to`` over a step, ``s`` the elapsed
    fraction of the step (§5.2, Example 2).

    Parameters
    ----------
    start, end : Field
        The field at the step's start (``s = 0``) and at its end (``s = 1``).
    """

    type_name = "morph"
    time_varying = True

    def __init__(self, start, end):
        self.start = start
        self.end = end
        self.has_potential = start.has_potential and end.has_potential

    @staticmethod
    def _weight(s):
        if s is None:
            raise ValueError("morph field needs the step fraction s in [0, 1]")
        return np.clip(np.asarray(s, dtype=float), 0.0, 1.0)

    def __call__(self, points, s=None):
        w = self._weight(s)
        return (1.0 - w) * self.start(points, s) + w * self.end(points, s)

    def potential(self, points, s=None):
        w = self._weight(s)
        return (1.0 - w) * self.start.potential(points, s) + w * self.end.potential(points, s)

    def lift(self, part, poses, s=None):
        w = np.broadcast_to(self._weight(s), (len(_poses(poses)),))
        a, b = self.start.lift(part, poses, s), self.end.lift(part, poses, s)
        return Wrench(
            (1 - w)[:, None] * a.force + w[:, None] * b.force,
            (1 - w) * a.moment + w * b.moment,
            (1 - w) * a.error + w * b.error,
        )

    def lifted_potential(self, part, poses, s=None):
        w = self._weight(s)
        return (1 - w) * self.start.lifted_potential(
            part, poses, s
        ) + w * self.end.lifted_potential(part, poses, s)

    def magnitude_scale(self, part):
        return max(self.start.magnitude_scale(part), self.end.magnitude_scale(part))

    @property
    def children(self):
        return (self.start, self.end)

    def to_json(self):
        return {"type": "morph", "from": self.start.to_json(), "to": self.end.to_json()}


def morph(start: Field, end: Field) -> Morph:
    """The field ``(1 - s) start + s end`` over a step."""
    return Morph(start, end)


def unbalanced_squeeze(angle, through=(0.0, 0.0), magnitude=1.0, imbalance=0.5) -> Sum:
    """A squeeze whose two sides push unequally: ``(1 + c) m'`` on the left of the line
    (the side its left normal ``n`` points to), ``(1 - c) m'`` on the right, both towards
    the line, with ``m' = magnitude / (1 + |c|)`` so the stronger side pushes with
    ``magnitude``.  It is the squeeze of ``m'`` plus the constant force ``-c m' n``
    (the unbalanced squeeze): a binary array plays the weaker side as a duty
    cycle of ``(1 - |c|) / (1 + |c|)``.  Its squeeze function has period 2 pi
    (:func:`~pff_ros.core.analysis.equilibria.unbalanced_squeeze_function`).

    Parameters
    ----------
    angle : float
        Direction of the line (rad).
    through : array_like (2,)
        A point of the line (m).
    magnitude : float
        Force per area of the stronger side (N/m^2).
    imbalance : float
        ``c`` in (-1, 1), nonzero: positive when the left side is the stronger.

    Returns
    -------
    Sum
        ``Squeeze(angle, through, m') + Constant(-c m' n)``, ``n`` the line's left normal.
    """
    c = float(imbalance)
    if not (-1.0 < c < 1.0) or c == 0.0:
        raise ValueError(f"unbalanced squeeze: the imbalance must lie in (-1, 1) and not be 0 "
                         f"(a squeeze), got {imbalance!r}")
    m = float(magnitude) / (1.0 + abs(c))
    # the left normal, exactly axial for lines along the axes (where arrays command it)
    n = [0.0 if abs(v) < 1e-15 else v for v in (-math.sin(angle), math.cos(angle))]
    return Sum([Squeeze(angle, through, m), Constant((-c * m * n[0] + 0.0, -c * m * n[1] + 0.0))])


def field_label(field):
    """A short human label of a field (squeeze angles in degrees)."""
    j = field.to_json()
    t = j["type"]
    if t == "squeeze":
        return f"squeeze at {math.degrees(j['angle']) % 180:.0f} deg"
    if t == "scaled":
        return f"{j['factor']:.3g} x {field_label(field.field)}"
    if t == "constant":
        fx, fy = j["force"]
        axis = {(1, 0): "+x", (0, 1): "+y", (-1, 0): "-x", (0, -1): "-y"}.get(
            (int(np.sign(fx)) if fy == 0 else 0, int(np.sign(fy)) if fx == 0 else 0))
        return f"constant {axis} (push)" if axis and (fx or fy) else (
            f"constant at {math.degrees(math.atan2(fy, fx)):.0f} deg")
    if t == "tiled":
        return f"{field_label(field.field)} in every cell"
    if t == "zoned":
        return "zones: " + " | ".join(field_label(f) for f in field.fields)
    if t == "sum":
        unbalanced = _unbalanced_label(field.terms)
        return unbalanced or " + ".join(field_label(f) for f in field.terms)
    return t.replace("_", " ")


def _unbalanced_label(terms):
    """The label of a squeeze plus a constant force across its line (an unbalanced
    squeeze, :func:`unbalanced_squeeze`), or None for any other sum."""
    if len(terms) != 2 or not isinstance(terms[0], Squeeze) or type(terms[1]) is not Constant:
        return None
    sq, push = terms
    n = np.array([-math.sin(sq.angle), math.cos(sq.angle)])
    across = float(push.force @ n)
    along = float(n[0] * push.force[1] - n[1] * push.force[0])
    if abs(along) > 1e-9 * max(abs(across), 1e-300) or not (
            0 < abs(across) < sq.magnitude):
        return None
    c = -across / sq.magnitude
    return (f"unbalanced squeeze at {math.degrees(sq.angle) % 180:.0f} deg "
            f"({'left' if c > 0 else 'right'} side {(1 + abs(c)) / (1 - abs(c)):.3g}x)")
