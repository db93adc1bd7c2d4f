"""Plans of unbalanced squeezes (issue 24): the ``unbalanced`` family.

A squeeze whose two sides push unequally (:func:`~pff_ros.core.fields.fields.unbalanced_squeeze`)
leaves the part with more of its area on the weaker side, and its squeeze function has
period 2 pi (:func:`~pff_ros.core.analysis.equilibria.unbalanced_squeeze_function`): it
tells a part without 2-fold symmetry from its half turn with no wall and no friction, on
any device that controls magnitude (the ideal device; binary arrays by duty cycle).
Goldberg's planner applies to these monotone step maps as to the paper's squeeze
functions (§3.3): a breadth-first search over the sets of orientations finds the shortest
sequence of squeezes and unbalanced squeezes that leaves one orientation, keeping the
requested clearance before every step (less the step's measured transient band, and a
duty cycle's ripple after a duty-cycled step).  The last two steps squeeze onto
perpendicular lines, so the position is unique too: each fixes the centroid's distance
from its line, and the second moves the part along the first line only.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from ..analysis.equilibria import squeeze_analysis
from ..geometry.part import Part
from .durations import near_unstable_starts, size_strategy
from .plan_context import DeviceContext, PlanningError, PlanOptions
from .push_plans import (
    PUSH_CLEARANCE_FLOOR,
    Operator,
    _first,
    _Images,
    _right_angle,
    next_level,
    pick_plan,
)

#: Longest sequence searched.
MAX_STEPS = 7
#: Most sets of orientations a level of the search keeps (the smallest sets, then those of
#: largest clearance): a part of many near-equal edges on the ideal device (84 steps to
#: choose from) made 9.4 million set steps in 5 levels, 74 s, without a bound.
MAX_LEVEL_SETS = 2000
#: Line angles (deg) tried on a device that realises any field (every 15 deg, as the
#: squeeze family's candidates), and the weaker side's shares there (fewer lines and
#: shares where the device commands few, as a binary array does).
IDEAL_ANGLES_DEG = tuple(range(0, 180, 15))
IDEAL_SHARES = (0.25, 0.5, 0.75)


#: The weaker side's share of the stronger side's push in the unbalanced squeezes a plan
#: may take on an array (a binary array's duty cycle of 8 frames plays each exactly).
UNBALANCED_SHARES = tuple(j / 8 for j in range(1, 8))


def unbalanced_operators(part: Part, ctx: DeviceContext, angles, shares=None):
    """Unbalanced squeezes onto the lines at ``angles`` (rad), the weaker side pushing with
    each of ``shares`` (default :data:`UNBALANCED_SHARES`) of the stronger's push, either
    side the stronger: steps whose squeeze
    functions have period 2 pi, so that sequences of them tell orientations a half turn
    apart.  Each knows its ripple (:func:`duty_ripple`) and its transient band
    (:func:`transient_band`).  None of them when the device cannot play the field (a
    binary array without duty cycles)."""
    from ..analysis.equilibria import unbalanced_squeeze_function

    if not angles:
        return []
    try:  # one share on one line stands for all: the same duty cycles
        ctx.realise([Operator("squeeze", angles[0], None, imbalance=1.0 / 3.0)
                     .field(ctx.magnitude, ctx.centre)])
    except PlanningError:
        return []
    ops = []
    for share in UNBALANCED_SHARES if shares is None else shares:
        c = (1.0 - share) / (1.0 + share)
        band = None
        for imbalance in (c, -c):
            f = unbalanced_squeeze_function(part, imbalance)
            if f is None:
                continue
            if band is None:  # -c on a line is c on the line turned by a half turn
                band = transient_band(
                    part, Operator("squeeze", 0.0, None, f, imbalance=imbalance), ctx.dynamics)
            for a in angles:
                op = Operator("squeeze", a, None, f, imbalance=imbalance, band=band)
                ops.append(replace(op, ripple=duty_ripple(part, op, ctx)))
    return ops


#: Orientations, and offsets from the line (part radii), of the starts that measure a
#: step's transient band.
BAND_ORIENTATIONS = 180
BAND_OFFSETS = (-2.0, -0.5, 0.5, 2.0)


def transient_band(part: Part, op: Operator, dynamics):
    """How far (rad) from a squeeze function's basin boundaries a part may start and
    still end in another basin than the function says, for a part that comes from either
    side of the line.  The squeeze function holds for a part that turns at the line's
    translation equilibrium; one that crosses the line turns on the way, most when the
    stronger side pushes it across (up to 20 deg for an L at ``c = 0.6``).  Free-part
    simulation of ``op`` (a line at 0 rad: the field is the same in every direction on
    the continuous device) from :data:`BAND_ORIENTATIONS` orientations at each of
    :data:`BAND_OFFSETS`; the band is the farthest start from a boundary that ends
    elsewhere, plus the orientations' spacing (0 when none does).  The runs settle as
    the planners' do (``PLANNING_SETTLE``): the same bands as the unit checks' tight
    rule for the library's asymmetric parts, 6 to 16 times faster."""
    from ..physics.dynamics import PLANNING_SETTLE, simulate

    th = np.arange(BAND_ORIENTATIONS) * (2.0 * math.pi / BAND_ORIENTATIONS)
    r = part.mass.radius
    cents = np.array([[0.0, k * r] for k in BAND_OFFSETS for _ in th])
    thetas = np.tile(th, len(BAND_OFFSETS))
    run = simulate(op.field(1.0, (0.0, 0.0)), part, part.pose_from_centroid(cents, thetas),
                   dynamics=dynamics, settle=PLANNING_SETTLE)
    want, edge = op.apply(thetas)
    off = np.abs(np.mod(run.final[:, 2] - want + math.pi, 2.0 * math.pi) - math.pi)
    wrong = off > math.radians(1.0)
    return float(edge[wrong].max()) + 2.0 * math.pi / BAND_ORIENTATIONS if wrong.any() else 0.0


#: Periods of a duty cycle simulated frame by frame from each equilibrium (the orbit the
#: frames settle into, about the averaged field's equilibrium, included).
RIPPLE_PERIODS = 12
#: Places along the line the equilibria are tried at (the pixels' phases differ).
RIPPLE_PLACES = 8


def duty_ripple(part: Part, op: Operator, ctx: DeviceContext):
    """How far (rad) the part's orientation strays from the equilibria of an unbalanced
    squeeze ``op`` while a binary array plays it as a duty cycle: the frames run
    :data:`RIPPLE_PERIODS` periods from each equilibrium, at :data:`RIPPLE_PLACES` places
    along the line, and the largest angle from the averaged field's equilibrium counts.
    0 where the device applies one command."""
    from ..analysis.equilibria import unbalanced_offsets
    from ..devices.duty import orbit_stray

    cycle = ctx.duty_cycles([op.field(ctx.magnitude, ctx.centre)])[0]
    if cycle is None:
        return 0.0
    psi = np.asarray(op.squeeze.stable)
    offset = unbalanced_offsets(part, psi, op.imbalance)[0]
    d = np.array([math.cos(op.angle), math.sin(op.angle)])
    n = np.array([-d[1], d[0]])
    ws = ctx.workspace
    half = 0.5 * float(np.abs(d) @ np.array([ws.xmax - ws.xmin, ws.ymax - ws.ymin]))
    along = np.linspace(-1.0, 1.0, RIPPLE_PLACES) * max(0.0, half - 2.0 * part.mass.radius)
    centroids = (np.asarray(ctx.centre) + offset[:, None, None] * n
                 + along[None, :, None] * d).reshape(-1, 2)
    thetas = np.repeat(op.angle + psi, RIPPLE_PLACES)
    return orbit_stray(cycle, part, part.pose_from_centroid(centroids, thetas), RIPPLE_PERIODS,
                       ctx.dynamics)


def family_operators(part: Part, ctx: DeviceContext):
    """The steps an unbalanced plan may take: squeezes and unbalanced squeezes onto the
    lines the device commands exactly (every 15 deg where it realises any field).
    PlanningError when the device plays no unbalanced squeeze."""
    from .families import exact_squeeze_angles

    angles = exact_squeeze_angles(ctx)
    shares = None
    if angles is None:
        lines = [math.radians(a) for a in IDEAL_ANGLES_DEG]
        shares = IDEAL_SHARES
    else:
        lines = list(angles[0])
    if not lines:
        raise PlanningError(f"unbalanced: {ctx.name} realises no squeeze line exactly")
    analysis = squeeze_analysis(part)
    ops = []
    if not analysis.neutral:
        band = transient_band(part, Operator("squeeze", 0.0, None, analysis.function),
                              ctx.dynamics)
        ops = [Operator("squeeze", a, None, analysis.function, band=band) for a in lines]
    more = unbalanced_operators(part, ctx, lines, shares)
    if not more:
        raise PlanningError(
            f"unbalanced: {ctx.name} cannot make one side of a squeeze push harder than the "
            "other (it has neither magnitude control nor duty cycles)")
    return ops + more


def _line_key(op: Operator):
    """What of a step decides what may follow it: its line (for the perpendicular pair
    that ends a plan) and its ripple (the next step's clearance is counted less it)."""
    return (round(math.remainder(op.angle, math.pi), 9), op.ripple)


def _ends_plan(path, states):
    """Do the last two steps fix the position: perpendicular lines, one orientation after
    the first of them (its offset from its line, which the second keeps, is then one)."""
    return (len(path) >= 2 and len(states[-2]) == 1
            and _right_angle(path[-1].angle, path[-2].angle))


def _smallest(level):
    """The :data:`MAX_LEVEL_SETS` entries of ``level`` of fewest orientations, then of
    largest clearance."""
    keep = sorted(level, key=lambda k: (len(k[0]), -min(level[k][2])))[:MAX_LEVEL_SETS]
    return {k: level[k] for k in keep}


def search_unbalanced(ops, period, min_clearance=0.0, max_steps=MAX_STEPS, floor=0.0,
                      bounded=None):
    """The shortest sequence of ``ops`` that leaves one orientation (modulo ``period``)
    and ends with two perpendicular lines, keeping ``min_clearance`` (rad) before every
    step after the first if one at most two steps longer does, else the shortest of
    largest clearance; sequences keeping less than ``floor`` do not count.
    ``(plan, reached)`` (a :class:`~pff_ros.core.planning.push_plans.PushPlan`), plan None
    when no sequence of up to ``max_steps`` does.  Breadth-first over the sets of
    orientations, as :func:`~pff_ros.core.planning.push_plans.search_pushes`, each level
    cut to :data:`MAX_LEVEL_SETS` sets (``bounded``, a list, then gets the lengths at which
    it was cut: the answer is then the best found, not proven shortest)."""
    ops = list(ops)
    images = _Images(ops, period)
    level = {}
    for op in ops:
        state = images.of(_first(op, period))
        level.setdefault((state, _line_key(op)), ((op,), (state,), (math.pi,)))
    found, shortest = [], None
    for length in range(1, max_steps + 1):
        for (state, _), (path, states, clears) in level.items():
            if len(state) == 1 and _ends_plan(path, states) and min(clears) >= floor:
                plan_ = images.plan(path, states, clears)
                found.append((length, plan_.clearance, plan_))
        if found and shortest is None:
            shortest = length
        if shortest is not None and length >= shortest + 2:
            break
        if any(f[1] >= min_clearance - 1e-12 for f in found) or length == max_steps:
            break
        level = next_level(level, ops, images, key=_line_key)
        if len(level) > MAX_LEVEL_SETS:
            level = _smallest(level)
            if bounded is not None:
                bounded.append(length + 1)
    return pick_plan(found, min_clearance)


def unbalanced_family(part: Part, ctx: DeviceContext, opts=PlanOptions()):
    """Squeezes and unbalanced squeezes until one orientation is left, the last two onto
    perpendicular lines: one pose for any part without 2-fold symmetry whose sides
    differ, on a device with magnitude control, with no wall."""
    k = part.symmetry_order()
    if k % 2 == 0:
        raise PlanningError(
            f"unbalanced: {part.name} has {k}-fold symmetry, so its half turn is itself and "
            "an unbalanced squeeze tells nothing a squeeze does not: plan with the squeeze "
            "family")
    ops = family_operators(part, ctx)
    period = 2.0 * math.pi / k
    want = opts.min_clearance or 0.0
    bounded = []
    plan_, reached = search_unbalanced(ops, period, want, floor=PUSH_CLEARANCE_FLOOR,
                                       bounded=bounded)
    cut = (f" (the search kept the {MAX_LEVEL_SETS} smallest sets of orientations at each "
           "length: there may be a longer plan it did not see)") if bounded else ""
    if plan_ is None:
        thin, _ = search_unbalanced(ops, period)
        raise PlanningError(
            f"unbalanced: no sequence of up to {MAX_STEPS} squeezes and unbalanced squeezes "
            "leaves one orientation" + ("" if thin is None else (
                f" keeping {math.degrees(PUSH_CLEARANCE_FLOOR):g} deg of clearance (the best "
                f"keeps {math.degrees(thin.clearance):.3g} deg)")) + cut)
    if not reached and opts.clearance_required:
        raise PlanningError(
            f"unbalanced: no plan within two extra steps keeps a clearance of "
            f"{math.degrees(want):.3g} deg; the largest is "
            f"{math.degrees(plan_.clearance):.3g} deg")
    fields = [op.field(ctx.magnitude, ctx.centre) for op in plan_.steps]
    first = plan_.steps[0]
    extra = near_unstable_starts(part, ctx.workspace,
                                 np.mod(first.angle + first.squeeze.unstable, 2.0 * math.pi))
    clear_deg = math.degrees(plan_.clearance)
    singleton = next(i for i, o in enumerate(plan_.orientations) if len(o) == 1)
    notes = [
        f"unbalanced squeeze plan: {', '.join(o.label() for o in plan_.steps)}: one side of "
        "an unbalanced squeeze's line pushes harder, so the part rests with more of its area "
        "on the weaker side and the step's squeeze function has period 2 pi (it tells "
        f"orientations a half turn apart); one orientation after step {singleton + 1}, "
        "the last two lines perpendicular: position unique",
        f"clearance {clear_deg:.3g} deg: orientation errors up to it before every step leave "
        "the outcome unchanged, counted less each step's transient band (a part that "
        "crosses the line turns on the way: "
        + ", ".join(f"{math.degrees(o.band):.1f}" for o in plan_.steps) + " deg)"
        + (" and the ripple after a duty-cycled step"
           if any(o.ripple for o in plan_.steps) else ""),
    ]
    if not reached:
        notes.append(f"cannot keep the requested clearance {math.degrees(want):.3g} deg "
                     f"within two extra steps; the best is {clear_deg:.3g} deg")
    if bounded:
        notes.append("search bounded" + cut)
    strategy = size_strategy(part, fields, "unbalanced", ctx, opts, notes, first_extra=extra)
    strategy.metadata["clearance"] = plan_.clearance_json()
    return strategy
