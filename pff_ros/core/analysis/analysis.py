"""Field analysis and guarantees (§4, §5, Lemma 4, Prop. 12).

``analyse(field, region, part_radius)`` answers: does the field have a potential
(path independence, by loop integrals with a stated tolerance)?  Is it inward-directed
on the boundary of the region for every part of radius r (Prop. 12)?  Then Lemma 4
guarantees a stable equilibrium for every such part placed in the region.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from dataclasses import field as dc_field

import numpy as np
from shapely.geometry import Point, Polygon, box

from ..fields.fields import Field


@dataclass
class FieldReport:
    """What :func:`analyse` found.

    Attributes
    ----------
    potential : bool
        No loop integral exceeded ``loop_tolerance`` of |f| times the loop's length.
    loop_integral : float
        The largest normalised loop integral found (0 for a potential field, up to
        discretisation of its jumps).
    inward : bool
        Prop. 12: ``f(p) . n_q < 0`` for every boundary point q and every p within the part
        radius of q (sampled), n_q the outward normal.
    inward_margin : float
        The largest ``f(p) . n_q / max|f|`` found (negative: inward with that margin).
    lemma4 : bool
        potential and inward: every part of radius <= r placed in the region has a stable
        equilibrium (Lemma 4).
    """

    potential: bool
    loop_integral: float
    inward: bool
    inward_margin: float
    lemma4: bool
    loop_tolerance: float = 1e-2
    notes: list = dc_field(default_factory=list)

    def to_json(self):
        return {
            "potential": self.potential,
            "loop_integral": self.loop_integral,
            "inward": self.inward,
            "inward_margin": self.inward_margin,
            "lemma4": self.lemma4,
            "loop_tolerance": self.loop_tolerance,
            "notes": self.notes,
        }


def _region_polygon(region):
    if isinstance(region, Polygon):
        return region
    if hasattr(region, "xmin"):
        return box(region.xmin, region.ymin, region.xmax, region.ymax)
    raise ValueError("region must be a shapely Polygon or a Workspace")


def loop_integrals(field: Field, region, n_loops=24, samples=2000, seed=0, s=None):
    """Normalised circulations ``|oint f . dl| / (max|f| * length)`` of circles of random
    centres and radii inside the region (the midpoint rule on ``samples`` chords)."""
    poly = _region_polygon(region)
    rng = np.random.default_rng(seed)
    x0, y0, x1, y1 = poly.bounds
    size = min(x1 - x0, y1 - y0)
    out = []
    t = (np.arange(samples) + 0.5) / samples * 2 * math.pi
    while len(out) < n_loops:
        c = np.array([rng.uniform(x0, x1), rng.uniform(y0, y1)])
        r = rng.uniform(0.05, 0.45) * size
        if not poly.contains(Point(c).buffer(r)):
            continue
        pts = c + r * np.column_stack([np.cos(t), np.sin(t)])
        tangent = np.column_stack([-np.sin(t), np.cos(t)])
        f = field(pts, s)
        scale = np.hypot(f[:, 0], f[:, 1]).max()
        if scale <= 0:
            out.append(0.0)
            continue
        circulation = (f * tangent).sum() * (2 * math.pi * r / samples)
        out.append(abs(circulation) / (scale * 2 * math.pi * r))
    return np.array(out)


def inward_margin(
    field: Field, region, part_radius, boundary_samples=160, disk_samples=40, s=None
):
    """Prop. 12: the largest ``f(p) . n_q / max|f|`` over boundary points q and points p
    in the disk of radius ``part_radius`` around q (negative: inward-directed)."""
    poly = _region_polygon(region)
    ring = poly.exterior
    d = np.linspace(0, ring.length, boundary_samples, endpoint=False)
    q = np.array([ring.interpolate(x).coords[0] for x in d])
    q2 = np.array([ring.interpolate(x + 1e-6 * ring.length).coords[0] for x in d])
    tangent = q2 - q
    tangent /= np.linalg.norm(tangent, axis=1)[:, None]
    normal = np.column_stack([tangent[:, 1], -tangent[:, 0]])  # right of the tangent
    if not ring.is_ccw:  # outward is on the right of a counter-clockwise exterior only
        normal = -normal
    # sunflower points filling the disk of the part radius
    k = np.arange(disk_samples) + 0.5
    rr = part_radius * np.sqrt(k / disk_samples)
    ang = k * math.pi * (3 - math.sqrt(5))
    disk = np.column_stack([rr * np.cos(ang), rr * np.sin(ang)])
    pts = q[:, None, :] + disk[None, :, :]
    f = field(pts.reshape(-1, 2), s).reshape(pts.shape)
    scale = np.hypot(f[..., 0], f[..., 1]).max()
    if scale <= 0:
        return 0.0
    return float((f * normal[:, None, :]).sum(-1).max() / scale)


def analyse(field: Field, region, part_radius, loop_tolerance=1e-2, s=None) -> FieldReport:
    """Potential test, inward-direction criterion and the Lemma 4 guarantee."""
    loops = loop_integrals(field, region, s=s)
    potential = bool(loops.max() <= loop_tolerance)
    margin = inward_margin(field, region, part_radius, s=s)
    inward = margin < 0.0
    notes = []
    if field.has_potential != potential:
        notes.append(
            f"declared has_potential={field.has_potential} but the loop test says {potential}"
        )
    if not potential:
        notes.append(
            "no potential: allowed only when the preceding step keeps the part out of its bad "
            "limit set"
        )
    return FieldReport(
        potential,
        float(loops.max()),
        bool(inward),
        float(margin),
        bool(potential and inward),
        loop_tolerance,
        notes,
    )


def connector_angles(part, epsilon, thetas):
    """Prop. 4 helper: in the skewed field ``-sign(x) (1, epsilon)`` (squeeze line the y
    axis), for the part at each orientation with the line bisecting it, the angles (rad,
    in [0, pi/2]) between the connector of the two halves' centres of area and (a) the
    force direction, (b) the squeeze line.  An equilibrium needs (a) = 0; for a square
    (b) never drops below 83 deg (the paper's figure), so (a) stays >= 45 - 7 deg."""
    from ..geometry.integrals import halfplane_moments
    from .equilibria import bisector_offsets

    psi = np.asarray(thetas, dtype=float) - math.pi / 2  # relative to a line along +y
    off, _ = bisector_offsets(part, psi)
    a, b = part.centered_edges
    area, qu, qv = halfplane_moments(a, b, -psi, off)
    # the positive side's centre of area relative to the centroid, in (d, n) line axes;
    # the other half's is its negative, so the connector is along (qu, qv)
    connector = np.column_stack([qu, qv])
    # force direction n - eps d written in line axes (d, n) for the paper's convention
    push = np.array([-epsilon, 1.0])  # n - eps d in (d, n) axes; angle pi/2 gives -sign(x)(1, eps)
    norm = np.linalg.norm(connector, axis=1)
    to_force = np.arccos(
        np.clip(np.abs(connector @ push) / (norm * np.linalg.norm(push)), 0.0, 1.0)
    )
    to_line = np.arccos(np.clip(np.abs(connector[:, 0]) / norm, 0.0, 1.0))
    return to_force, to_line
