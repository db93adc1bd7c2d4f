"""Plans that push the part against walls (issue 24): the ``push`` family.

A constant field drives the part into a wall (the device's rim, or a fence a profile
declares) and the part turns until a hull edge lies flat: a push function of period 2 pi
(:mod:`pff_ros.core.physics.pushing`), so pushes orient parts whose convex hull is not
centrally symmetric about the centroid, which squeezes (period pi) cannot.  The planner
searches the sequences of pushes a device realises for the shortest that leaves one
orientation, keeping ``min_clearance`` before every push after the first where up to two
more pushes buy it (Goldberg's planner searches the same monotone step maps, §3.3), then
pushes once more at right angles: the part slides into the corner of the two walls with
both coordinates fixed.

Durations come from contact simulation (:func:`~pff_ros.core.run.engine.run_independent`)
of a large sample, sized for a stated share of uniformly random starts, plus the time to
cross the device, which a uniform field spends without turning the part.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..devices import ArrayDevice, DeviceProfile
from ..fields.fields import Constant
from ..geometry.part import Part
from ..physics.dynamics import characteristic_time
from ..physics.pushing import PushFunction, has_walls, push_function
from ..run.engine import run_independent
from ..run.strategy import Prediction, Step, Strategy
from .durations import cluster_poses, duration_note, durations_json, orientation_set
from .plan_context import DeviceContext, PlanningError, PlanOptions, plan_tolerances

TWO_PI = 2.0 * math.pi
#: The push directions tried (world frame, rad): along the device's axes, where rims and
#: rails run.
AXIS_ANGLES = (0.0, 0.5 * math.pi, math.pi, 1.5 * math.pi)
#: Longest push sequence searched.
MAX_PUSHES = 8
#: Least clearance (rad) a push plan must keep before every step: contact simulation
#: rests within 0.5 deg of the push function's orientations (``test_pushing``), so a plan
#: keeping less than twice that can end elsewhere (a perturbed hexagon's 0.35 deg plan
#: ended in 2 poses; a dumbbell's of 1e-6 deg verified 55 %).
PUSH_CLEARANCE_FLOOR = math.radians(1.0)
#: Distance (m) within which a fence counts as lying on the workspace's edge.
EDGE_TOL = 1e-6
#: Starts per orientation the previous push leaves, sizing the later pushes.
SIZING_PER_STATE = 48
#: Gap between the sampled starts' hull and the wall, in part radii.
SIZING_GAP = 0.05
#: Random starts run through the whole sized plan for its prediction.
PREDICTION_STARTS = 48
#: Longest a sampled start may take to come to rest, in characteristic times.
SIZING_CAP_TAUS = 300.0
#: Offset (rad) of the near-unstable starts from each basin boundary.
NEAR_UNSTABLE = 2e-3


def _frame(ws, angle):
    """A push direction's frame on the workspace: unit ``d`` (the push), ``t`` (along the
    wall ahead), the wall's coordinate along ``d`` and the workspace's span along ``t``."""
    d = np.array([math.cos(angle), math.sin(angle)])
    t = np.array([-d[1], d[0]])
    corners = np.array([[ws.xmin, ws.ymin], [ws.xmax, ws.ymin], [ws.xmax, ws.ymax],
                        [ws.xmin, ws.ymax]])
    return d, t, float((corners @ d).max()), float((corners @ t).min()), float(
        (corners @ t).max())


def _segments(device: DeviceProfile):
    ws = device.workspace
    out = list(device.fences)
    if device.boundary == "wall":
        c = [(ws.xmin, ws.ymin), (ws.xmax, ws.ymin), (ws.xmax, ws.ymax), (ws.xmin, ws.ymax)]
        out += [(c[i], c[(i + 1) % 4]) for i in range(4)]
    return out


def wall_ahead(device: DeviceProfile, angle):
    """Is there a wall across the whole workspace at its far edge in direction ``angle``
    (rad): the rim's side, or a fence along all of that edge?  Every part pushed that way
    then ends against it."""
    d, t, ahead, lo, hi = _frame(device.workspace, angle)
    for a, b in _segments(device):
        a, b = np.asarray(a), np.asarray(b)
        if abs((b - a) @ d) > EDGE_TOL or abs(a @ d - ahead) > EDGE_TOL:
            continue
        s = sorted((a @ t, b @ t))
        if s[0] <= lo + EDGE_TOL and s[1] >= hi - EDGE_TOL:
            return True
    return False


def push_angles(ctx: DeviceContext):
    """The push directions (rad) a device has walls for and realises exactly."""
    out = []
    for a in AXIS_ANGLES:
        if not wall_ahead(ctx.device, a):
            continue
        try:
            ctx.realise([push_field(a, ctx.magnitude)])
        except PlanningError:
            continue
        out.append(a)
    return out


def push_field(angle, magnitude):
    d = (math.cos(angle), math.sin(angle))
    return Constant((magnitude * round(d[0], 12) + 0.0, magnitude * round(d[1], 12) + 0.0))


def _gap(a, b):
    return np.abs(np.mod(np.asarray(a) - b + math.pi, TWO_PI) - math.pi)


@dataclass(frozen=True)
class Operator:
    """One step a push plan may take: a push in world direction ``angle`` (rad) or a
    squeeze onto a line at ``angle``, as a map of orientation sets."""

    kind: str  # "push", "squeeze" or "corner"
    angle: float
    push: PushFunction
    squeeze: object = None  # SqueezeFunction (period pi, 2 pi unbalanced; relative to the line)
    #: a corner push: the direction (rad) of the second wall, at right angles to
    #: ``angle``, the wall the part lies on and slides along
    toward: float = None
    #: an unbalanced squeeze's imbalance (:func:`~pff_ros.core.fields.fields.unbalanced_squeeze`;
    #: its ``squeeze`` function then has period 2 pi); 0: a squeeze
    imbalance: float = 0.0
    #: how far (rad) the part's orientation strays from where the step's averaged field
    #: leaves it, when a binary array plays the step as a duty cycle: the next step's
    #: clearance is counted less this
    ripple: float = 0.0
    #: how far (rad) from the step's basin boundaries a part that comes from either side
    #: of the line may still end elsewhere (a squeeze's transient): its clearance is
    #: counted less this
    band: float = 0.0

    def apply(self, thetas):
        """Orientations (rad) after this step from orientations ``thetas``, and each one's
        distance (rad) from the edge of its basin.  A corner push keeps the part pressed
        on the wall at ``angle`` while it slides along it into the wall at ``toward``:
        the orientations of a push at ``angle``."""
        th = np.asarray(thetas, dtype=float)
        if self.kind in ("push", "corner"):
            edge = _gap((self.angle - th)[:, None], self.push.unstable[None, :]).min(axis=1)
            return self.push.final_theta(th, self.angle), edge
        f = self.squeeze
        psi = np.mod(th - self.angle, f.period)
        j = np.searchsorted(f.unstable, psi, side="right") - 1  # -1: the last basin
        lo = f.unstable[j]
        turn = np.mod(f.stable[j] - lo, f.period) - np.mod(psi - lo, f.period)
        edge = f.unstable_gap(psi)
        return np.mod(th + turn, TWO_PI), edge

    def field(self, magnitude, centre):
        """The field of this step: a constant field of ``magnitude`` into the wall (a
        corner push: full force towards both walls, as binary actuators give it), or a
        squeeze onto the line through ``centre``."""
        from ..fields.fields import Squeeze, unbalanced_squeeze

        if self.kind == "push":
            return push_field(self.angle, magnitude)
        if self.kind == "corner":
            a, b = push_field(self.angle, magnitude), push_field(self.toward, magnitude)
            return Constant(tuple(np.add(a.force, b.force)))
        if self.imbalance:
            return unbalanced_squeeze(self.angle, tuple(centre), magnitude, self.imbalance)
        return Squeeze(self.angle, tuple(centre), magnitude)

    def label(self):
        names = {0.0: "+x", 0.5 * math.pi: "+y", math.pi: "-x", 1.5 * math.pi: "-y"}

        def name(a):
            return names.get(a, f"{math.degrees(a):g} deg")

        if self.kind == "push":
            return "push " + name(self.angle)
        if self.kind == "corner":
            return f"push {name(self.angle)} {name(self.toward)} into the corner"
        if self.imbalance:
            ratio = (1.0 + abs(self.imbalance)) / (1.0 - abs(self.imbalance))
            side = "left" if self.imbalance > 0 else "right"
            return (f"unbalanced squeeze {math.degrees(self.angle):g} deg ({side} side "
                    f"{ratio:.3g}x)")
        return f"squeeze {math.degrees(self.angle):g} deg"


@dataclass(frozen=True)
class PushPlan:
    """A sequence of steps and what it keeps.

    ``orientations[i]`` is the set of orientations (rad, modulo ``period``) the part can
    have after step ``i``; ``step_clearance[i]`` the largest orientation error before step
    ``i`` that leaves its outcome unchanged (the first step takes any start: pi)."""

    steps: tuple  # Operator
    orientations: tuple
    step_clearance: tuple
    period: float

    @property
    def clearance(self):
        return min(self.step_clearance)

    def clearance_json(self):
        return {"min": self.clearance, "steps": list(self.step_clearance)}


def _canon(thetas, period):
    """A set of orientations modulo ``period`` as a sorted tuple (to 1e-7 rad)."""
    vals = np.unique(np.mod(np.round(np.mod(thetas, period), 7), round(period, 7)))
    return tuple(float(v) for v in vals)


def _step(op: Operator, state, period):
    """Apply ``op`` to ``state`` (orientations modulo ``period``): the new state and the
    step's clearance (smallest distance of a start from a basin boundary)."""
    th = np.asarray(state)
    copies = int(round(TWO_PI / period))
    full = (th[:, None] + period * np.arange(copies)[None, :]).ravel()
    out, edge = op.apply(full)
    return _canon(out, period), float(edge.min())


def _first(op: Operator, period):
    """The orientations a first step leaves from any start."""
    if op.kind == "push":
        return _canon(op.push.stable_thetas(op.angle), period)
    f = op.squeeze
    base = op.angle + np.asarray(f.stable)
    return _canon(np.concatenate([base, base + f.period]), period)


def _right_angle(a, b):
    return abs(abs(math.remainder(a - b, math.pi)) - 0.5 * math.pi) < 1e-9


def may_follow(prev: Operator, op: Operator):
    """Can ``op`` follow ``prev`` without the wall ``prev`` left the part against changing
    what ``op`` does?  After a push the part lies on a wall: a squeeze must draw it away
    from it (its line parallel to the wall).  A squeeze across the wall would slide the
    part along it while turning it, and the rim's friction changes where it ends (seen
    in contact simulation: 46 of 300 starts of a 3 mm L turned the other way).  A push
    may follow a push in any other direction: the part leaves the wall, or slides along
    it with no force pressing it on, and turns against the next wall as its push
    function says (checked against contact simulation in the tests)."""
    if prev.kind == "push" and op.kind == "squeeze":
        return _right_angle(prev.angle, op.angle)
    return True


class _Images:
    """The orientations a search meets, as indices, and each step's image and clearance
    of every single one, worked out once (:func:`_step`): a set's image is the union of
    its members' images, its clearance the least of theirs.  A set is a frozenset of
    indices, equal exactly when the sets of orientations are."""

    def __init__(self, ops, period):
        self.ops, self.period = ops, period
        self.number = {op_id: k for k, op_id in enumerate(map(id, ops))}
        self.values, self.index, self.table = [], {}, {}

    def _number(self, value):
        i = self.index.get(value)
        if i is None:
            i = self.index[value] = len(self.values)
            self.values.append(value)
        return i

    def of(self, orientations):
        """The set of canonical ``orientations`` (as :func:`_canon` gives them)."""
        return frozenset(self._number(v) for v in orientations)

    def step(self, op, state):
        """``op`` applied to ``state``: the new set and the step's clearance."""
        k = self.number[id(op)]
        image, edge = set(), math.inf
        for i in state:
            hit = self.table.get((k, i))
            if hit is None:
                out, e = _step(op, (self.values[i],), self.period)
                hit = self.table[(k, i)] = (self.of(out), e)
            image |= hit[0]
            edge = min(edge, hit[1])
        return frozenset(image), edge - op.band

    def plan(self, path, states, clears):
        """A :class:`PushPlan` with its sets as sorted orientations."""
        sets = tuple(tuple(sorted(self.values[i] for i in st)) for st in states)
        return PushPlan(path, sets, clears, self.period)


def _into_corner(level, pushes, images):
    """Every plan of ``level`` that leaves one orientation after a push, finished by a
    push at right angles into the corner: ``[(steps, clearance, plan), ...]``."""
    out = []
    for (state, _), (path, states, clears) in level.items():
        last = path[-1]
        if len(state) != 1 or last.kind != "push":
            continue
        for b in pushes:
            if not _right_angle(b.angle, last.angle):
                continue
            new, c = images.step(b, state)
            c -= last.ripple
            plan_ = images.plan(path + (b,), states + (new,), clears + (c,))
            out.append((len(plan_.steps), plan_.clearance, plan_))
    return out


def next_level(level, ops, images, key=lambda op: id(op)):
    """One breadth-first step of a search over sets of orientations: every sequence of
    ``level`` followed by every step that may follow its last (:func:`may_follow`, not
    itself); per (set, ``key(step)``: what of the step decides what may come after) the
    sequence of largest clearance.  A step that leaves the set as it was still counts:
    it moves the part (off a wall, onto another line).  A step after a duty-cycled one
    counts its clearance less that one's ripple."""
    nxt = {}
    for (state, _), (path, states, clears) in level.items():
        last = path[-1]
        for op in ops:
            if op is last or not may_follow(last, op):
                continue
            new, c = images.step(op, state)
            c -= last.ripple  # the last step left the part within its ripple
            k = (new, key(op))
            old = nxt.get(k)
            if old is None or min(old[2]) < min(min(clears), c):
                nxt[k] = (path + (op,), states + (new,), clears + (c,))
    return nxt


def pick_plan(found, min_clearance):
    """Of ``found`` ``(length, clearance, plan)``: the shortest keeping ``min_clearance``
    (the largest clearance among those), else the shortest of largest clearance;
    ``(plan, reached)``, plan None when nothing was found."""
    if not found:
        return None, False
    good = [f for f in found if f[1] >= min_clearance - 1e-12]
    if good:
        return min(good, key=lambda f: (f[0], -f[1]))[2], True
    n0 = min(f[0] for f in found)
    return max((f for f in found if f[0] == n0), key=lambda f: f[1])[2], False


def search_pushes(ops, period, min_clearance=0.0, max_steps=MAX_PUSHES, floor=0.0):
    """The step sequences that leave one orientation and then push at right angles to
    the last push (both coordinates fixed by the two walls): the shortest keeping
    ``min_clearance`` (rad) before every step after the first, if one at most two steps
    longer than the shortest exists, else the shortest of largest clearance; sequences
    keeping less than ``floor`` (rad) do not count.
    ``(plan, reached)``; plan None when no sequence of up to ``max_steps`` does.

    Breadth-first over the sets of orientations (each step maps a set to a set); at each
    length a set (with the step that reached it) is kept with the largest clearance of
    the sequences reaching it.  Every orientation's image under
    every step is worked out once (:class:`_Images`)."""
    ops = list(ops)
    pushes = [o for o in ops if o.kind == "push"]
    images = _Images(ops, period)
    level = {}
    for op in ops:
        state = images.of(_first(op, period))
        level[(state, id(op))] = ((op,), (state,), (math.pi,))
    found = []  # (length, clearance, plan)
    shortest = None
    for length in range(1, max_steps):
        found.extend(f for f in _into_corner(level, pushes, images) if f[1] >= floor)
        if found and shortest is None:
            shortest = min(f[0] for f in found)
        if shortest is not None and length + 1 >= shortest + 2:
            break
        if any(f[1] >= min_clearance - 1e-12 for f in found):
            break  # longer plans cannot beat one this short that keeps the clearance
        level = next_level(level, ops, images)
    return pick_plan(found, min_clearance)


def centrally_symmetric_hull(pf: PushFunction, tol=1e-6):
    """Is the convex hull centrally symmetric about the centroid (the support function
    of period pi)?  Pushes then leave orientations a half turn apart."""
    v = pf.edges[:, 0]
    scale = float(np.abs(v).max())
    d = np.linalg.norm(v[:, None, :] + v[None, :, :], axis=2)
    return len(v) % 2 == 0 and bool(d.min(axis=1).max() <= tol * scale)


def _near_wall(part, thetas, cross, angle, ctx):
    """Body-origin poses with orientation ``thetas``, centroid ``SIZING_GAP`` radii plus
    a radius short of the wall ahead in direction ``angle``, at coordinate ``cross``
    along the wall."""
    d, t, ahead, _, _ = _frame(ctx.workspace, angle)
    r = part.mass.radius
    c = (ahead - r * (1.0 + SIZING_GAP)) * d[None, :] + np.asarray(cross)[:, None] * t[None, :]
    return part.pose_from_centroid(c, np.asarray(thetas))


def _travel(part, pf, angle, ctx, field):
    """Longest time (s) the part crosses the device under a push before the sample's
    starts would meet the wall: a uniform field turns no part, so this adds to every
    start's time at the wall."""
    ws = ctx.workspace
    d = np.array([abs(math.cos(angle)), abs(math.sin(angle))])
    extent = float(d @ np.array([ws.xmax - ws.xmin, ws.ymax - ws.ymin]))
    r = part.mass.radius
    speed = r / characteristic_time(field, part, ctx.dynamics)
    return max(0.0, extent - float(pf.heights.min()) - r * (1.0 + SIZING_GAP)) / speed


@dataclass
class PushSizing:
    durations: list
    worst: list  # per step, longest time any sampled start needed (s, before the margin)
    orientations: list  # per step, the sampled orientations (rad) the step left
    finals: list  # per step, the sampled poses the step left

    def prefix(self, n):
        """The sizing of the first ``n`` steps."""
        return PushSizing(self.durations[:n], self.worst[:n], self.orientations[:n],
                          self.finals[:n])


def _sample_states(part, poses, opts, rng):
    """Up to ``SIZING_PER_STATE`` of ``poses`` for each orientation among them."""
    period = TWO_PI / part.symmetry_order()
    ang_tol = plan_tolerances(part, opts)[1]
    pick = []
    for th in orientation_set(poses[:, 2], part.symmetry_order(), ang_tol):
        gap = np.abs(np.mod(poses[:, 2] - th + 0.5 * period, period) - 0.5 * period)
        idx = np.flatnonzero(gap <= ang_tol)
        pick.extend(rng.choice(idx, min(len(idx), SIZING_PER_STATE), replace=False))
    return poses[np.array(pick, dtype=int)]


def size_pushes(part, pf, plan_: PushPlan, realised, ctx, opts, share, rng, known=None):
    """Durations of the steps by contact simulation.  The first step from
    ``opts.sizing_starts`` uniformly random starts (a first push: at the wall, plus starts 2
    mrad off every basin boundary, reported as the worst case), sized for ``share`` of
    them; each later step from samples of the states the previous one left (a push: at
    the new wall), sized for all.  A push adds the time to cross the device, which a
    uniform field spends without turning the part; then the margin.  ``pf``: the part's
    push function; ``known``: the sizing of the plan's first steps (a :class:`PushSizing`),
    kept as it is."""
    ws = ctx.workspace
    r = part.mass.radius
    known = known or PushSizing([], [], [], [])
    durations, worst = list(known.durations), list(known.worst)
    orients, finals = list(known.orientations), list(known.finals)
    poses = finals[-1] if finals else None
    for i, (op, fld) in enumerate(zip(plan_.steps, realised)):
        if i < len(finals):
            continue
        typical = None
        if op.kind == "push":
            _, t, _, lo, hi = _frame(ws, op.angle)
            if poses is None:
                n = opts.sizing_starts
                th = np.concatenate([
                    rng.uniform(0.0, TWO_PI, n),
                    op.angle - pf.unstable - NEAR_UNSTABLE, op.angle - pf.unstable + NEAR_UNSTABLE,
                ])
                cross = rng.uniform(lo + r, hi - r, len(th))
                typical = np.arange(len(th)) < n
            else:
                prev = _sample_states(part, poses, opts, rng)
                th, cross = prev[:, 2], part.centroid_world(prev) @ t
            starts = _near_wall(part, th, cross, op.angle, ctx)
            extra = _travel(part, pf, op.angle, ctx, fld)
        elif op.kind == "corner":  # on the first wall, anywhere along it: slide its length
            starts = _sample_states(part, poses, opts, rng)
            extra = math.sqrt(2.0) * _travel(part, pf, op.toward, ctx, fld)
        else:
            starts = (ws.random_starts(part, opts.sizing_starts, rng) if poses is None
                      else _sample_states(part, poses, opts, rng))
            extra = 0.0
        if typical is None:
            typical = np.ones(len(starts), bool)
        res = run_independent(part, starts, [fld], [None], ws, ctx.device.boundary,
                              ctx.dynamics, ctx.device.fences,
                              cap=extra + SIZING_CAP_TAUS * characteristic_time(
                                  fld, part, ctx.dynamics))[0]
        times = np.where(res.settled, res.settle_times, np.inf)
        if not np.isfinite(np.quantile(times[typical], share if i == 0 else 1.0)):
            raise PlanningError(
                f"push: step {i + 1} ({op.label()}) leaves "
                f"{int((~res.settled[typical]).sum())} of {int(typical.sum())} sampled "
                f"starts moving after {res.end_time:.3g} s of simulated time"
            )
        need = float(np.quantile(times[typical], share)) if i == 0 else float(times.max())
        durations.append((need + extra) * (1.0 + opts.duration_margin))
        worst.append(float(times.max()) + extra)
        poses = res.final[typical]
        orients.append(poses[:, 2])
        finals.append(poses)
    return PushSizing(durations, worst, orients, finals)


def _grid_report(part, fields, durations, predicted, ctx, opts):
    """Where the continuous fields and the realised grid disagree (16 random starts, with
    contacts both times)."""
    from ..run.strategy import pose_errors

    starts = ctx.workspace.random_starts(part, 16, np.random.default_rng(opts.seed + 31))
    ideal = run_independent(part, starts, fields, durations, ctx.workspace,
                            ctx.device.boundary, ctx.dynamics, ctx.device.fences)[-1]
    dpos, dang = pose_errors(part, ideal.final, predicted)
    width = 2 * part.mass.radius / float(ctx.device.pitch.max())
    return (
        f"continuous model vs realised grid ({width:.1f} pixels across the part): final poses "
        f"differ by up to {dpos.max() * 1e3:.4f} mm and {math.degrees(dang.max()):.3f} deg"
    )


def plan_operators(part: Part, ctx: DeviceContext):
    """The steps a push plan may take on this device: pushes against its walls, and
    squeezes on the lines it realises faithfully."""
    from ..analysis.equilibria import squeeze_analysis
    from .families import exact_squeeze_angles

    pf = push_function(part)
    ops = [Operator("push", a, pf) for a in push_angles(ctx)]
    angles = exact_squeeze_angles(ctx)
    faithful = angles[0] if angles is not None else []
    analysis = squeeze_analysis(part)
    if faithful and not analysis.neutral:
        ops += [Operator("squeeze", a, pf, analysis.function) for a in faithful]
    return pf, ops


def _no_push_plan(part, pf, ops, period):
    """Why no push plan keeps the clearance floor: a centrally symmetric hull, plans
    that keep less, or none at all."""
    if centrally_symmetric_hull(pf):
        return (f"push: the convex hull of {part.name} is centrally symmetric about its "
                "centroid, so pushes leave two orientations a half turn apart")
    thin, _ = search_pushes(ops, period)
    if thin is not None:
        return (f"push: the sequences of up to {MAX_PUSHES} pushes and squeezes that leave "
                f"one orientation keep at most {math.degrees(thin.clearance):.3g} deg of "
                f"clearance, under the {math.degrees(PUSH_CLEARANCE_FLOOR):g} deg within "
                "which contact decides the outcome; none is reliable")
    return (f"push: no sequence of up to {MAX_PUSHES} pushes and squeezes leaves one "
            "orientation")


def _sized(part, pf, plan_: PushPlan, ctx, opts, rng, known=None):
    """A push plan's fields as the device realises them, sized by contact simulation
    (``known``: the sizing of its first steps), and its prediction: the whole plan, as
    sized, from random starts (the sizing sample starts each push at its wall; a corner
    remembers how the part came in).  ``(fields, realised, sizing, predicted, runs)``."""
    wanted = [o.field(ctx.magnitude, ctx.centre) for o in plan_.steps]
    fields, realised = ctx.realise(wanted)
    sizing = size_pushes(part, pf, plan_, realised, ctx, opts, opts.success_share, rng,
                         known)
    k = part.symmetry_order()
    pos_tol, ang_tol = plan_tolerances(part, opts)
    starts = ctx.workspace.random_starts(part, PREDICTION_STARTS, rng)
    runs = run_independent(part, starts, realised, sizing.durations, ctx.workspace,
                           ctx.device.boundary, ctx.dynamics, ctx.device.fences)
    reps = cluster_poses(part, runs[-1].final, k, pos_tol, ang_tol)
    predicted = Prediction(np.array([r[0] for r in reps]), k, pos_tol, ang_tol)
    return fields, realised, sizing, predicted, runs


def _corner_plan(plan_: PushPlan, ctx: DeviceContext):
    """The plan with its last push (at right angles to the one before) replaced by a
    corner push: towards both walls at once, so the part stays on the first wall, its
    edge flat, while it slides into the second.  None when the device does not realise
    that field exactly."""
    a, b = plan_.steps[-2], plan_.steps[-1]
    if a.kind != "push" or b.kind != "push":
        return None
    corner = Operator("corner", a.angle, a.push, toward=b.angle)
    try:
        ctx.realise([corner.field(ctx.magnitude, ctx.centre)])
    except PlanningError:
        return None
    state, c = _step(corner, plan_.orientations[-2], plan_.period)
    return PushPlan(plan_.steps[:-1] + (corner,), plan_.orientations[:-1] + (state,),
                    plan_.step_clearance[:-1] + (c,), plan_.period)


def no_walls(ctx: DeviceContext):
    """Why a device has nothing to push parts against (None when it has walls)."""
    return None if has_walls(ctx.device) else (
        f"{ctx.name} has no rim or fences to push parts against")


def push_family(part: Part, ctx: DeviceContext, opts=PlanOptions()):
    """Pushes against the device's walls (and squeezes) until one orientation is left,
    then one push at right angles into the corner: one pose for any part whose hull is
    not centrally symmetric about its centroid."""
    refusal = no_walls(ctx)
    if refusal:
        raise PlanningError(f"push: {refusal}")
    pf, ops = plan_operators(part, ctx)
    pushes = [o for o in ops if o.kind == "push"]
    if not any(abs(abs(math.remainder(a.angle - b.angle, math.pi)) - 0.5 * math.pi) < 1e-9
               for a in pushes for b in pushes):
        raise PlanningError(
            f"push: {ctx.name} has walls across the whole device in "
            f"{len(pushes)} direction(s) it realises a constant field in; a push plan "
            "needs two at right angles"
        )
    k = part.symmetry_order()
    period = TWO_PI / k
    want = opts.min_clearance or 0.0
    plan_, reached = search_pushes(ops, period, want, floor=PUSH_CLEARANCE_FLOOR)
    if plan_ is not None and not reached and opts.clearance_required:
        raise PlanningError(
            f"push: no plan within two extra steps keeps a clearance of "
            f"{math.degrees(want):.3g} deg; the largest is {math.degrees(plan_.clearance):.3g} deg"
        )
    if plan_ is None:
        raise PlanningError(_no_push_plan(part, pf, ops, period))
    rng = np.random.default_rng(opts.seed + 104729)
    fields, _, sizing, predicted, runs = _sized(part, pf, plan_, ctx, opts, rng)
    corner = _corner_plan(plan_, ctx) if len(predicted.poses) > 1 else None
    if corner is not None:
        # the part turned off the first wall while the last push pressed it on the
        # second, so it ends at more than one place along the second wall
        again = _sized(part, pf, corner, ctx, opts, rng, sizing.prefix(len(corner.steps) - 1))
        if len(again[3].poses) < len(predicted.poses):
            plan_, (fields, _, sizing, predicted, runs) = corner, again
    share = opts.success_share
    ang_tol = plan_tolerances(part, opts)[1]
    orientations = [np.concatenate([o, r.final[:, 2]]) for o, r in zip(sizing.orientations, runs)]
    clear_deg = math.degrees(plan_.clearance)
    singleton = next(i for i, o in enumerate(plan_.orientations) if len(o) == 1)
    notes = [
        f"push plan: {', '.join(o.label() for o in plan_.steps)} on {ctx.name}: pushes "
        f"against its walls (a push function of period 2 pi, {len(pf.stable)} stable "
        f"orientations: hull edges); one orientation after step {singleton + 1}, then "
        "into the corner",
        f"clearance {clear_deg:.3g} deg: orientation errors up to it before every step "
        "leave the outcome unchanged",
        duration_note(ctx, opts.sizing_starts, opts, sizing.worst[0], "contact simulation",
                      ", plus the time to cross the device"),
    ]
    if plan_.steps[-1].kind == "corner":
        notes.insert(1, "last step into the corner: pushed at right angles alone, the part "
                        "turned off the first wall while it met the second and ended at "
                        "more than one place along it; pushed towards both, it keeps its "
                        "edge on the first")
    if isinstance(ctx.device, ArrayDevice):  # how its pixel grid changes the plan
        notes.append(_grid_report(part, fields, sizing.durations, predicted, ctx, opts))
    if not reached:
        notes.insert(2, f"cannot keep the requested clearance {math.degrees(want):.3g} deg "
                        f"within two extra steps; the best is {clear_deg:.3g} deg")
    meta = {
        "notes": notes,
        "clearance": plan_.clearance_json(),
        "step_orientations": [orientation_set(o, k, ang_tol) for o in orientations],
        "durations": durations_json(share, sizing.worst, opts.sizing_starts),
    }
    return Strategy(part, [Step(f, d) for f, d in zip(fields, sizing.durations)], ctx.name,
                    "push", ctx.dynamics, predicted, meta)
