"""Many rigid parts at once: the first-order field motion of every part, plus
non-penetration between parts and against the device's rim, by Chipmunk2D (pymunk).

Each tick the one integrator (:class:`~pff_ros.core.physics.dynamics.Stepper`, implicit, so stiff
squeeze lines do not chatter) moves every part as if it were alone; the displacement
over the tick becomes the body's velocity, and pymunk's contact solver changes only what
contacts forbid.  Bodies carry no momentum between ticks (each tick imposes its free
velocity afresh), and a body's mass is ``A / mt`` and its moment ``J / mr``: a contact
impulse then moves parts as a force moves them in the viscous model.  With no contact
the result is the single-part integrator's, to rounding.

Known fault (pinned by two strict ``xfail`` tests): the velocity is imposed once per
tick, and Chipmunk moves bodies before it solves, so a tick's first sub-step carries a
part along a wall unconstrained (it creeps by about 1/n of its free tangential motion,
whatever the friction), and the velocities the solver leaves carry over the tick's
later sub-steps (with sub-steps four times finer than the default, a part flat against
a wall rocks instead of settling).

Length unit inside pymunk: the smallest part radius (so the solver's slop and bias are
relative to the parts); time unit: seconds.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np
import pymunk
import pymunk.batch as bulk
import shapely

from ..geometry.part import Part, wrap_angle
from ..geometry.workspace import Workspace, fence_segments
from .dynamics import Dynamics, Stepper, characteristic_time

#: Penetration the solver allows, in part radii (pymunk's collision slop).
SLOP = 2e-3
#: Solver iterations per sub-step.
ITERATIONS = 20
#: Largest free displacement per contact sub-step, in part radii.
MAX_SUBSTEP_TRAVEL = 0.02
#: Contact skin, in part radii: shapes collide this far out (pymunk's polygon radius), so
#: contacts begin before the true outlines meet and a sub-step cannot carry one part into
#: another; parts at rest against each other keep a gap of about two skins.
SKIN = 0.02
#: Default tick of a batch run, in characteristic times of the fastest part: the free
#: motion over a tick is the implicit integrator's (accurate at any tick); contacts are
#: resolved in the tick's sub-steps.
TICK_TAUS = 0.2


def tick_count(duration, tau, taus=TICK_TAUS):
    """Ticks a contact run takes for ``duration`` s (at least one): ticks of at most
    ``taus`` characteristic times ``tau`` (s); one tick when nothing moves (``tau``
    infinite).  The one tick rule of every contact run: drops, feeders, pushes, the
    simulated array."""
    if not math.isfinite(tau):
        return 1
    return max(1, int(math.ceil(duration / (taus * tau))))

#: Fraction of a penetration left after one sub-step (pymunk's collision bias, per step).
BIAS_REMAINING = 0.1
#: Coulomb friction coefficient of a contact between two parts or a part and the rim.
#: Chipmunk multiplies the coefficients of the two shapes in contact, so each part and
#: the rim carry its square root (0.3).
FRICTION = 0.09
#: Friction of a fence's surface: 0, a smooth rail (its contacts are frictionless).
FENCE_FRICTION = 0.0
#: Half-thickness of the rim and of fences, in part radii.
WALL_RADIUS = 0.05
#: what the world reads and writes of its bodies, all at once (``pymunk.batch``)
_STATE = bulk.BodyFields.POSITION | bulk.BodyFields.ANGLE
_MOTION = bulk.BodyFields.VELOCITY | bulk.BodyFields.ANGULAR_VELOCITY


@lru_cache(maxsize=4)
def _layout(fields):
    """``(float stride, offset of the 2-vector field, offset of the scalar one)`` of a
    ``pymunk.batch`` record of ``_STATE`` or ``_MOTION`` (made once, not every tick)."""
    layout = bulk.get_body_layout(fields)
    vector, scalar = ((bulk.BodyFields.POSITION, bulk.BodyFields.ANGLE) if fields == _STATE
                      else (bulk.BodyFields.VELOCITY, bulk.BodyFields.ANGULAR_VELOCITY))
    return layout.float_stride, layout[vector][0], layout[scalar][0]
#: Copies of the device per row of an ``independent`` world.
TILES_PER_ROW = 64


def convex_pieces(part: Part):
    """Convex polygons (body frame, m) whose union is the part: each convex pad as it
    is, a nonconvex pad or one with holes as the triangles of shapely's constrained
    Delaunay triangulation."""
    out = []
    for pad in part.pads:
        if not pad.interiors and abs(pad.convex_hull.area - pad.area) <= 1e-9 * pad.area:
            out.append(np.asarray(pad.exterior.coords)[:-1])
            continue
        tris = shapely.constrained_delaunay_triangles(pad)
        out.extend(
            np.asarray(t.exterior.coords)[:-1] for t in tris.geoms if t.area > 1e-12 * pad.area
        )
    return out


def max_overlap_fraction(parts, poses):
    """Largest pairwise overlap area over the smaller part's area, and the pair (see
    :func:`overlap_stats` for the area too).

    Parameters
    ----------
    parts : list of Part
        One per pose.
    poses : ndarray (P, 3)

    Returns
    -------
    fraction : float
    pair : tuple of int or None
    """
    frac, _, pair = overlap_stats(parts, poses)
    return frac, pair


def placed_geometries(parts, poses):
    """Every part at its pose: an object array of shapely geometries (one
    ``Part.world_geometries`` call per part type)."""
    poses = np.asarray(poses, dtype=float)
    out = np.empty(len(parts), dtype=object)
    kinds = {}
    for i, p in enumerate(parts):
        kinds.setdefault(id(p), (p, []))[1].append(i)
    for part, idx in kinds.values():
        out[idx] = part.world_geometries(poses[idx])
    return out


def overlap_stats(parts, poses):
    """``(fraction, area_m2, pair)``: the largest pairwise overlap over the smaller part's
    area, the largest overlap area (m^2), and the pair with the largest fraction (None
    when nothing overlaps).  Pairs come from a shapely STRtree, areas from vectorised
    shapely intersections."""
    if len(poses) < 2:
        return 0.0, 0.0, None
    geoms = placed_geometries(parts, poses)
    tree = shapely.STRtree(geoms)
    left, right = tree.query(geoms, predicate="intersects")
    keep = left < right
    left, right = left[keep], right[keep]
    if not left.size:
        return 0.0, 0.0, None
    inter = shapely.area(shapely.intersection(geoms[left], geoms[right]))
    smaller = np.minimum(shapely.area(geoms[left]), shapely.area(geoms[right]))
    frac = inter / smaller
    k = int(np.argmax(frac))
    return float(frac[k]), float(inter.max()), (int(left[k]), int(right[k]))


def jams(parts, poses, lost, previous, elapsed, gap, driven):
    """``(pairs, jammed)``: the touching pairs among the parts still on the device, and
    the parts that touch another and do not move - slower than a thousandth of their
    radius per simulated second since ``previous`` poses, ``elapsed`` s ago, while a field
    ``driven`` them.  What the simulated array reports on ``/diagnostics``."""
    active = np.flatnonzero(~np.asarray(lost, dtype=bool))
    pairs = touching_pairs([parts[i] for i in active], poses[active], gap)
    touching = sorted({int(active[i]) for pair in pairs for i in pair})
    radius = np.array([p.mass.radius for p in parts])
    speed = np.linalg.norm(poses[:, :2] - previous[:, :2], axis=1) / elapsed
    still = (speed < 1e-3 * radius) & driven
    return pairs, [i for i in touching if still[i]]


def touching_pairs(parts, poses, gap):
    """Pairs of parts closer than ``gap`` (m): in contact (``contact_gap`` of a world)."""
    if len(poses) < 2:
        return []
    geoms = placed_geometries(parts, poses)
    tree = shapely.STRtree(geoms)
    left, right = tree.query(geoms, predicate="dwithin", distance=gap)
    keep = left < right
    return sorted(zip(left[keep].tolist(), right[keep].tolist()))


class ContactWorld:
    """Rigid parts of one or several types on a device, under whatever field is applied.

    Parameters
    ----------
    parts : list of Part
        One entry per part (the same Part object for parts of one type).
    poses : array_like (P, 3)
        Start poses; overlapping starts are refused (ValueError naming the pair).
    workspace : Workspace
        The device's active area.
    boundary : {"wall", "open"}
        ``wall``: the rim stops parts; ``open``: a part whose centroid leaves the area is
        lost (and no longer simulated).
    dynamics : Dynamics
    friction : float
        Coulomb friction coefficient of a contact between two parts or a part and the
        rim (default ``FRICTION``): a part pushed into the rim at an angle ``a`` from
        its normal slides only if ``tan a > friction``.  Fences are frictionless.
    open_sides : iterable of str, optional
        With ``wall``, sides without a wall (``"left"``, ``"right"``, ``"bottom"``,
        ``"top"``): a feeder's inlet and outlet.
    overlap_tol : float
        Start poses overlapping by more than this fraction of a part are refused.
    length : float, optional
        pymunk's length unit (m); default the smallest part radius (needed when the world
        starts empty).
    fences : sequence of ((x0, y0), (x1, y1)), optional
        Straight walls (m, world frame) besides the rim, with either boundary: rails
        bolted on the device (a profile's ``fences``).
    independent : bool
        Each part alone on its own copy of the device (its own rim and fences, no
        contact with the other parts): many independent starts of one strategy run in
        one pymunk space, as verification and duration sizing run them.  Start poses
        may then overlap.
    """

    def __init__(
        self,
        parts,
        poses,
        workspace: Workspace,
        boundary="wall",
        dynamics=Dynamics(),
        friction=FRICTION,
        open_sides=(),
        overlap_tol=0.01,
        length=None,
        fences=(),
        independent=False,
    ):
        poses = np.atleast_2d(np.asarray(poses, dtype=float)).reshape(-1, 3)
        if len(parts) != len(poses):
            raise ValueError(f"{len(parts)} part types given for {len(poses)} poses")
        if boundary not in ("wall", "open"):
            raise ValueError(f"boundary must be 'wall' or 'open', got {boundary!r}")
        if not np.all(np.isfinite(poses)):
            raise ValueError("start poses must be finite")
        self.parts = list(parts)
        self.workspace, self.boundary, self.dynamics = workspace, boundary, dynamics
        self.friction = float(friction)
        if not (math.isfinite(self.friction) and self.friction >= 0):
            raise ValueError(f"friction must be a finite coefficient >= 0, got {friction!r}")
        # Chipmunk's contact coefficient is the product of its two shapes'
        self._surface = math.sqrt(self.friction)
        if length is None:
            length = min(p.mass.radius for p in self.parts) if self.parts else None
        if length is None or not length > 0:
            raise ValueError("a world with no parts needs its length scale (the parts' radius, m)")
        self.length = float(length)
        self.space = pymunk.Space()
        self.space.iterations = ITERATIONS
        self.space.collision_slop = SLOP
        self.space.damping = 1.0
        self.bodies, self.lost = [], np.zeros(0, dtype=bool)
        # every body's last position (pymunk units) and angle, read in bulk after each
        # tick; a removed body keeps where it left the device
        self._at, self._angle = np.zeros((0, 2)), np.zeros(0)
        self._rows = None  # body index of each pymunk body in native order (-1: static)
        self._buffer = bulk.Buffer()
        self._motion = None  # (rows they were made for, buffers): _motion_buffers
        self._types = {}  # id(part) -> (part, [indices])
        self._steppers = {}
        self._pieces = {}
        self.time = 0.0
        self.fences = fence_segments(fences)
        self.independent = bool(independent)
        self._open_sides = set(open_sides)
        # pymunk position of each body's copy of the device (independent), length units
        self._offsets = np.zeros((0, 2))
        span = max(workspace.xmax - workspace.xmin, workspace.ymax - workspace.ymin)
        self._tile = 3.0 * span / self.length
        if not self.independent:
            self._add_walls(np.zeros(2))
        if len(poses) and not self.independent:
            frac, pair = max_overlap_fraction(self.parts, poses)
            if frac > overlap_tol:
                raise ValueError(
                    f"start poses overlap: parts {pair[0]} and {pair[1]} share "
                    f"{100 * frac:.1f} % of the "
                    f"smaller one's area (allowed {100 * overlap_tol:g} %); place them apart"
                )
        for part, pose in zip(self.parts, poses):
            self._add_body(part, pose)
        self._rebuild_steppers()

    # -------------------------------------------------------------- building
    def _add_walls(self, offset):
        """The rim (with ``boundary="wall"``) and the fences of one copy of the device
        whose origin is at ``offset`` (pymunk units).  The rim's faces lie on the
        workspace's edges; a fence is a segment ``WALL_RADIUS`` part radii thick
        centred on its line."""
        L = self.length
        ws = self.workspace
        x0, y0, x1, y1 = ws.xmin / L, ws.ymin / L, ws.xmax / L, ws.ymax / L
        r = WALL_RADIUS
        segments = []
        if self.boundary == "wall":
            sides = {
                "bottom": ((x0, y0 - r), (x1, y0 - r)),
                "top": ((x0, y1 + r), (x1, y1 + r)),
                "left": ((x0 - r, y0), (x0 - r, y1)),
                "right": ((x1 + r, y0), (x1 + r, y1)),
            }
            segments = [ab for name, ab in sides.items() if name not in self._open_sides]
        rim = len(segments)
        segments += [(np.asarray(a) / L, np.asarray(b) / L) for a, b in self.fences]
        ox, oy = offset
        for i, (a, b) in enumerate(segments):
            seg = pymunk.Segment(
                self.space.static_body, (a[0] + ox, a[1] + oy), (b[0] + ox, b[1] + oy), r
            )
            seg.friction = self._surface if i < rim else FENCE_FRICTION
            self.space.add(seg)

    def _hull_suffices(self):
        """Alone on its device, a part touches only walls: straight, so only its convex
        hull can touch them, unless a fence ends inside the active area (where a
        concavity could hook it)."""
        ws = self.workspace

        def on_edge(p):
            x, y = p
            inside = ws.xmin < x < ws.xmax and ws.ymin < y < ws.ymax
            return not inside or min(x - ws.xmin, ws.xmax - x, y - ws.ymin, ws.ymax - y) < 1e-9

        return self.independent and all(on_edge(a) and on_edge(b) for a, b in self.fences)

    def _body_pieces(self, part):
        key = id(part)
        if key not in self._pieces:
            c = part.mass.centroid
            if self._hull_suffices():  # one convex shape instead of a triangulation
                ring = shapely.get_exterior_ring(shapely.convex_hull(part.geometry))
                pieces = [np.asarray(shapely.get_coordinates(ring))[:-1]]
            else:
                pieces = convex_pieces(part)
            self._pieces[key] = [(piece - c) / self.length for piece in pieces]
        return self._pieces[key]

    def _add_body(self, part, pose):
        L, dyn = self.length, self.dynamics
        mass = (part.mass.area / L**2) / dyn.translational_mobility
        moment = (
            mass
            * (part.mass.polar_moment / part.mass.area)
            / L**2
            * (dyn.translational_mobility / dyn.rotational_mobility)
        )
        body = pymunk.Body(mass, moment)
        centroid = part.centroid_world(np.asarray(pose)[None])[0]
        offset = np.zeros(2)
        if self.independent:  # copies of the device on a square grid, apart
            i = len(self.bodies)
            offset = self._tile * np.array([i % TILES_PER_ROW, i // TILES_PER_ROW], float)
            self._add_walls(offset)
        self._offsets = np.vstack([self._offsets, offset])
        body.position = tuple(centroid / L + offset)
        body.angle = float(pose[2])
        self._at = np.vstack([self._at, centroid / L + offset])
        self._angle = np.append(self._angle, float(pose[2]))
        self._rows = None
        shapes = []
        for verts in self._body_pieces(part):
            shape = pymunk.Poly(body, [tuple(v) for v in verts], radius=SKIN)
            shape.friction = self._surface
            shape.elasticity = 0.0
            shapes.append(shape)
        self.space.add(body, *shapes)
        self.bodies.append(body)
        self.lost = np.append(self.lost, False)

    def _rebuild_steppers(self):
        self._types = {}
        for i, part in enumerate(self.parts):
            self._types.setdefault(id(part), (part, []))[1].append(i)
        old = self._steppers
        self._steppers = {}
        for key, (part, idx) in self._types.items():
            prev = old.get(key)
            st = Stepper(part, self.poses[idx], self.dynamics)
            if prev is not None and len(prev.y) == len(idx):
                st.h, st.stepper = prev.h, prev.stepper
            self._steppers[key] = st

    def add(self, part: Part, pose, overlap_tol=0.01):
        """Place one more part (a feeder's inlet); False, and nothing added, when it would
        overlap a part already there (never, in an ``independent`` world)."""
        pose = np.asarray(pose, dtype=float).reshape(3)
        if len(self.bodies) and not self.independent:
            new = part.world_geometry(pose)
            for q, p, gone in zip(self.poses, self.parts, self.lost):
                if not gone and new.intersection(p.world_geometry(q)).area > overlap_tol * min(
                    new.area, p.mass.area
                ):
                    return False
        self.parts.append(part)
        self._add_body(part, pose)
        self._rebuild_steppers()
        return True

    def remove(self, index):
        """Take part ``index`` off the device (delivered or lost): it stops being simulated."""
        body = self.bodies[index]
        if body.space is not None:
            self.space.remove(body, *body.shapes)
            self._rows = None
        self.lost[index] = True

    # -------------------------------------------------------------- state
    @property
    def poses(self):
        """Poses ``(P, 3)`` (body origin, world frame, theta in [0, 2 pi))."""
        if not self.bodies:
            return np.zeros((0, 3))
        cents = self.centroids()
        thetas = self.angles()
        out = np.empty((len(self.bodies), 3))
        for part, idx in self._types.values():
            out[idx] = part.pose_from_centroid(cents[idx], thetas[idx])
        out[:, 2] = wrap_angle(out[:, 2])
        return out

    def centroids(self):
        """World centroids ``(P, 2)`` (m)."""
        return (self._at - self._offsets) * self.length

    def angles(self):
        """Body angles ``(P,)`` (rad, unwrapped: as the contact solver turned them)."""
        return self._angle.copy()

    def _native_rows(self):
        """The body index of each pymunk body, in the order ``pymunk.batch`` lists them
        (-1 for a body that is not a part's), and where those that are parts' sit
        (``mine``, ``rows[mine]``); recomputed after an add or remove."""
        if self._rows is None:
            buf = bulk.Buffer()
            bulk.get_space_bodies(self.space, bulk.BodyFields.BODY_ID, buf)
            ids = np.frombuffer(buf.int_buf(), dtype=np.uintp)
            index = {b.id: i for i, b in enumerate(self.bodies)}
            rows = np.array([index.get(int(k), -1) for k in ids], dtype=np.intp)
            mine = rows >= 0
            self._rows = rows, mine, rows[mine]
        return self._rows

    def _read_state(self):
        """Refresh every part's position and angle from the space, in one call."""
        _, mine, parts = self._native_rows()
        stride, at, angle = _layout(_STATE)
        self._buffer.clear()
        bulk.get_space_bodies(self.space, _STATE, self._buffer)
        rec = np.frombuffer(self._buffer.float_buf(), dtype=float).reshape(-1, stride)
        self._at[parts] = rec[mine, at:at + 2]
        self._angle[parts] = rec[mine, angle]

    def _write_motion(self, v, w):
        """Set every part's velocity ``(P, 2)`` and angular velocity ``(P,)`` in one call
        (other bodies: at rest).  The record and the buffer that exports it are made once
        per set of bodies (:meth:`_native_rows`)."""
        _, mine, parts = self._native_rows()
        _, at, angular = _layout(_MOTION)
        rec, buf, _ = self._motion_buffers()
        rec[mine, at:at + 2] = v[parts]
        rec[mine, angular] = w[parts]
        bulk.set_space_bodies(self.space, _MOTION, buf)

    def _stop_motion(self):
        """Set every body at rest, in one call."""
        bulk.set_space_bodies(self.space, _MOTION, self._motion_buffers()[2])

    def _motion_buffers(self):
        """``(record, its buffer, a buffer of zeros)`` for ``_MOTION`` of every body, made
        once per set of bodies (:meth:`_native_rows`)."""
        rows = self._native_rows()
        if self._motion is None or self._motion[0] is not rows:
            shape = (len(rows[0]), _layout(_MOTION)[0])
            rec, zeros = np.zeros(shape), np.zeros(shape)
            buf, still = bulk.Buffer(), bulk.Buffer()
            buf.set_float_buf(rec.reshape(-1))  # views: writing rec writes the buffer
            still.set_float_buf(zeros.reshape(-1))
            self._motion = rows, (rec, buf, still)
        return self._motion[1]

    @property
    def contact_gap(self):
        """Distance (m) under which two parts count as touching: a little over two skins."""
        return 3.0 * SKIN * self.length

    def active(self):
        return np.flatnonzero(~self.lost)

    # -------------------------------------------------------------- motion
    def substeps(self, field, dt):
        """Contact sub-steps of a tick: the free displacement of a sub-step stays below
        ``MAX_SUBSTEP_TRAVEL`` part radii."""
        if field is None or not self.bodies:
            return 1
        worst = 0.0
        for part, _ in self._types.values():
            tau = characteristic_time(field, part, self.dynamics)
            if math.isfinite(tau):
                worst = max(worst, dt / tau)  # radii per tick at full speed
        return max(1, int(math.ceil(worst / MAX_SUBSTEP_TRAVEL)))

    def advance(self, field, dt, s=None, invalidate=True):
        """Move every part ``dt`` seconds under ``field`` (None: nothing moves);
        ``invalidate=False`` keeps the integrator's Jacobians across a change of field
        (the frames of a duty cycle).

        The free (field-only) motion over the tick comes from the implicit integrator;
        its displacement over ``dt`` is the velocity the contact solver starts from in
        each of the tick's sub-steps.  Chipmunk moves a body before it solves, so the
        first sub-step moves unconstrained by at most ``MAX_SUBSTEP_TRAVEL`` radii, which
        the contact skin absorbs; the later ones move with the solved velocities.  With
        no contact every part ends exactly where the integrator put it.
        """
        if field is None or dt <= 0 or not self.bodies:
            self.time += max(dt, 0.0)
            return
        cents = self.centroids()
        thetas = self.angles()
        targets = np.empty((len(self.bodies), 3))
        for key, (part, idx) in self._types.items():
            idx = np.asarray(idx)
            st = self._steppers[key]
            st.y = np.column_stack([cents[idx], thetas[idx]])
            st.advance(field, dt, s, invalidate=invalidate)
            targets[idx] = st.y
        self.move_towards(cents, thetas, targets, field, dt)

    def move_towards(self, cents, thetas, targets, field, dt, substeps=None):
        """The contact-resolved part of a tick: from ``(cents, thetas)`` towards the free
        ``targets`` (rows ``[cx, cy, theta]``), in ``substeps`` sub-steps (default
        :meth:`substeps`)."""
        L = self.length
        v = (targets[:, :2] - cents) / (L * dt)
        w = (targets[:, 2] - thetas) / dt
        self._write_motion(v, w)
        n = self.substeps(field, dt) if substeps is None else substeps
        # penetration of the skin is corrected within a sub-step (pymunk's default takes
        # a second of model time, while a squeeze pushes every tick)
        self.space.collision_bias = BIAS_REMAINING ** (n / dt)
        for _ in range(n):
            self.space.step(dt / n)
        # no momentum: the next tick starts from its own free motion
        self._stop_motion()
        self._read_state()
        self.time += dt
        if self.boundary == "open":
            self._mark_lost()

    def _mark_lost(self):
        inside = self.workspace.contains(self.centroids())
        for i in np.flatnonzero(~inside & ~self.lost):
            self.remove(int(i))

    def overlap(self):
        """``(fraction, area_m2)``: the largest pairwise overlap among the parts still on
        the device (over the smaller part's area, and in m^2)."""
        idx = self.active()
        frac, area, _ = overlap_stats([self.parts[i] for i in idx], self.poses[idx])
        return frac, area


def advance_together(worlds, field, dt, stepper=None, invalidate=True):
    """One tick of several independent worlds of one part type (independent drops): the
    free motion of all their parts is one batched integrator call, the contacts are
    resolved world by world.  Returns the :class:`~pff_ros.core.physics.dynamics.Stepper` to pass
    back next tick (it keeps step sizes and Jacobians; ``invalidate=False`` keeps them
    across a change of field, as the frames of a duty cycle do)."""
    worlds = [w for w in worlds if w.bodies]
    if field is None or dt <= 0 or not worlds:
        for w in worlds:
            w.time += max(dt, 0.0)
        return stepper
    part = worlds[0].parts[0]
    if any(p is not part for w in worlds for p in w.parts):
        raise ValueError("advance_together needs worlds of one part type")
    cents = [w.centroids() for w in worlds]
    thetas = [w.angles() for w in worlds]
    y = np.column_stack([np.vstack(cents), np.concatenate(thetas)])
    if stepper is None or len(stepper.y) != len(y):
        stepper = Stepper(part, part.pose_from_centroid(y[:, :2], y[:, 2]), worlds[0].dynamics)
    stepper.y = y
    stepper.advance(field, dt, invalidate=invalidate)
    n = worlds[0].substeps(field, dt)  # one part type: the same in every world
    lo = 0
    for w, c, th in zip(worlds, cents, thetas):
        hi = lo + len(c)
        w.move_towards(c, th, stepper.y[lo:hi], field, dt, n)
        lo = hi
    return stepper


def random_drop(parts, workspace: Workspace, rng, attempts=2000, margin=0.0):
    """Non-overlapping random poses for ``parts`` on the workspace (random sequential
    placement; any orientation, the whole part on the device).

    Raises
    ------
    ValueError
        When the parts do not fit after ``attempts`` tries for one of them.
    """
    placed, geoms = [], []
    tree_geoms = []
    for i, part in enumerate(parts):
        for _ in range(attempts):
            pose = workspace.random_starts(part, 1, rng)[0]
            g = part.world_geometry(pose)
            if margin > 0:
                g_test = g.buffer(margin)
            else:
                g_test = g
            if not any(g_test.intersects(o) for o in tree_geoms):
                placed.append(pose)
                geoms.append(g)
                tree_geoms.append(g)
                break
        else:
            raise ValueError(
                f"could not drop part {i + 1} of {len(parts)} without overlap: the device is too "
                "crowded"
            )
    return np.array(placed).reshape(-1, 3)


__all__ = [
    "ContactWorld",
    "convex_pieces",
    "max_overlap_fraction",
    "overlap_stats",
    "random_drop",
    "touching_pairs",
]
