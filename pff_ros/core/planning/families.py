"""The planner families: squeeze (Goldberg), radial + squeeze (§6.1), elliptic, the
universal feeder-orienter R + delta G (§7) and the manipulation grammar (§6.2).  Each
takes a part, a :class:`~pff_ros.core.planning.plan_context.DeviceContext` and options and
returns a sized :class:`~pff_ros.core.run.strategy.Strategy`, or raises PlanningError."""

from __future__ import annotations

import math

import numpy as np

from ..analysis.equilibria import (
    elliptic_equilibria,
    radial_squeeze_analysis,
    squeeze_analysis,
    symmetry_period,
)
from ..analysis.goldberg import ClearanceError, plan_orienting, plan_orienting_on
from ..fields.fields import CoarseRadial, Constant, Elliptic, Morph, Radial, Squeeze
from ..geometry.part import Part
from ..geometry.workspace import Workspace
from ..physics.dynamics import PLANNING_SETTLE, Dynamics, simulate
from ..run.strategy import Prediction, Step, Strategy
from .durations import (
    cluster_poses,
    near_unstable_starts,
    predict_poses,
    size_strategy,
    unstable_orientations,
)
from .plan_context import DeviceContext, PlanningError, PlanOptions, plan_tolerances


def orienting_plan(part, analysis, family, opts=PlanOptions(), allowed=None):
    """Goldberg's plan on an analysis' squeeze function, reduced by the part's symmetry,
    keeping ``opts.min_clearance`` where up to two extra squeezes buy it (else the most
    clearance within reach, said in the plan's ``note``, or PlanningError when
    ``opts.clearance_required``), with squeeze lines at any angle or, given ``allowed``
    (rad), only at those: ``(period, k, reduced function, plan)``."""
    if analysis.neutral:
        raise PlanningError(f"{family}: the part has no isolated orientation equilibria (neutral)")
    period, k = symmetry_period(part)
    func = analysis.function.reduced(period)

    def planned(clearance):
        if allowed is None:
            return plan_orienting(func, clearance)
        return plan_orienting_on(func, allowed, clearance)

    want = opts.min_clearance or None
    try:
        return period, k, func, planned(want)
    except ClearanceError as exc:
        if opts.clearance_required:
            raise PlanningError(f"{family}: {exc}") from None
        plan_ = planned(exc.largest or None)
        plan_.note = (
            f"cannot keep {math.degrees(want):.3g} deg of clearance within two extra "
            f"squeezes; keeps the largest within reach, {math.degrees(plan_.clearance):.3g} deg"
        )
        return period, k, func, plan_
    except ValueError as exc:
        raise PlanningError(f"{family}: {exc}") from None


#: Squeeze-line angles tried on a device (deg): a device that realises all of them
#: faithfully is taken to realise any angle.
CANDIDATE_ANGLES_DEG = tuple(range(0, 180, 15))


def exact_squeeze_angles(ctx: DeviceContext):
    """The squeeze-line angles (rad) a device commands exactly, or None when it realises
    every candidate faithfully (any angle: the ideal device, continuous arrays).

    Returns ``(faithful, approximate)``: angles whose realised field is the ideal one
    (lines along pixel edges), and angles commanded exactly up to a scale whose realised
    field still departs from the ideal, with that field's relative rms error (a diagonal
    line through binary pixels leaves a band of pixels with no force)."""
    from ..devices.compiler import FAITHFUL_RMS, NotRealisableError, compile_field, single_command

    if ctx.device.realises_any_field:
        return None
    cache = ctx.cache.setdefault("exact_angles", {})
    if "angles" not in cache:
        c, m = tuple(ctx.centre), ctx.magnitude
        faithful, approximate = [], []
        # one command per squeeze: a duty cycle would let every angle through, each with
        # its ripple, where the pixel-aligned lines already orient every part
        single = single_command(ctx.device)
        for deg in CANDIDATE_ANGLES_DEG:
            try:
                compiled = compile_field(Squeeze(math.radians(deg), c, m), single)
            except NotRealisableError:
                continue
            rel = compiled.errors.get("relative_rms", 0.0)
            if rel <= FAITHFUL_RMS:
                faithful.append(math.radians(deg))
            else:
                approximate.append((math.radians(deg), float(rel)))
        cache["angles"] = (
            None if len(faithful) == len(CANDIDATE_ANGLES_DEG) else (faithful, approximate)
        )
    return cache["angles"]


def _discrete_plan(part, analysis, opts, ctx, angles):
    """Goldberg on the angles a device commands: the faithful ones first, then with the
    approximate ones too (noted: the verification on the realised grid says what they
    do).  ``(period, k, func, plan, notes)``."""
    faithful, approximate = angles
    notes = []
    try:
        if not faithful:
            raise PlanningError("squeeze: no faithful angle")
        return (*orienting_plan(part, analysis, "squeeze", opts, faithful), notes)
    except PlanningError as exc:
        if not approximate:
            raise
        first = str(exc)
    every = sorted(faithful + [a for a, _ in approximate])
    out = orienting_plan(part, analysis, "squeeze", opts, every)
    used = {round(a, 9) for a in out[3].angles}
    rough = [(a, r) for a, r in approximate if round(a, 9) in used]
    if rough:
        notes.append(
            f"{first.removeprefix('squeeze: ')}; the plan also squeezes at "
            + ", ".join(f"{math.degrees(a):g} deg (realised with {r:.0%} rms field error)"
                        for a, r in rough)
            + ": the verification on the realised grid gives the outcome"
        )
    return (*out, notes)


def _clearance_note(plan_):
    return (
        f"clearance {np.degrees(plan_.clearance):.3g} deg: orientation errors up to it "
        "before every squeeze leave the outcome unchanged"
        + (f" ({plan_.note})" if plan_.note else "")
    )


def squeeze_family(part: Part, ctx: DeviceContext, opts=PlanOptions()):
    """Goldberg's plan on the field squeeze function (2Phase), plus the orthogonal squeeze
    of §6.2 footnote 6 so that the position is unique too."""
    analysis = squeeze_analysis(part)
    angles = exact_squeeze_angles(ctx)
    extra_notes = []
    if angles is None:
        period, k, func, plan_ = orienting_plan(part, analysis, "squeeze", opts)
    elif not angles[0] and not angles[1]:
        raise PlanningError(f"squeeze: {ctx.name} realises no squeeze field exactly")
    else:
        period, k, func, plan_, extra_notes = _discrete_plan(part, analysis, opts, ctx, angles)
    c, m = tuple(ctx.centre), ctx.magnitude
    fields = [Squeeze(a, c, m) for a in plan_.angles]
    extra = near_unstable_starts(
        part, ctx.workspace, unstable_orientations(func, plan_.angles[0], period)
    )
    alpha = plan_.angles[-1]
    extra_fields, how = _positioning(part, ctx, opts, analysis, alpha, alpha + plan_.final_psi)
    fields.extend(extra_fields)
    notes = [
        f"Goldberg plan of {len(plan_.angles)} squeeze(s) on a squeeze function with "
        f"{analysis.function.n} "
        f"stable orientations per pi; orientation known modulo {math.degrees(period):.1f} deg",
        _clearance_note(plan_),
        how,
    ]
    if angles is not None:
        every = sorted(angles[0] + [a for a, _ in angles[1]])
        notes[1:1] = [
            f"squeeze lines only at the angles {ctx.name} commands exactly: "
            f"{', '.join(f'{math.degrees(a):g}' for a in every)} deg"
        ] + extra_notes
    strategy = size_strategy(part, fields, "squeeze", ctx, opts, notes, first_extra=extra)
    strategy.metadata["clearance"] = plan_.clearance_json()
    return strategy


MIN_MARGIN = math.radians(5.0)


def _positioning(part, ctx, opts, analysis, alpha, theta_f):
    """Steps that fix the position once the orientation is known (theta_f after a squeeze
    at alpha), robust to orientation errors.

    1. The orthogonal squeeze (footnote 6), if the part does not arrive within 5 deg of
       one of its unstable orientations (a rectangle arrives exactly on one).
    2. Else a squeeze at alpha + gamma and then its orthogonal squeeze, gamma chosen (among
       the angles the device realises) to keep both arrivals furthest from instability.
    3. Else a unit radial or a coarse radial on alpha's axes, if simulation from several
       positions along the line and +-2 deg agrees on one outcome.
    4. Else the orthogonal squeeze anyway, flagged FRAGILE in the notes.
    """
    from ..devices.compiler import single_command

    # one command per positioning step: a duty cycle's ripple would blur the position it fixes
    ctx = DeviceContext(single_command(ctx.device), ctx.workspace)
    func = analysis.function
    unstable = np.asarray(func.unstable)
    c, m = tuple(ctx.centre), ctx.magnitude

    def margin(rel):
        return float(np.abs(np.mod(rel - unstable + 0.5 * math.pi, math.pi) - 0.5 * math.pi).min())

    tried = []
    orth = alpha + 0.5 * math.pi
    orth_field = Squeeze(orth, c, m)
    m0 = margin(theta_f - orth)
    try:
        ctx.realise([orth_field])
        orth_error = None
    except PlanningError as exc:
        orth_error = str(exc)
    if orth_error is None and m0 >= MIN_MARGIN:
        return [orth_field], (
            f"orthogonal squeeze appended: position unique (footnote 6); "
            f"arrives {math.degrees(m0):.1f} deg from instability"
        )
    tried.append(
        f"orthogonal squeeze: {orth_error}"
        if orth_error
        else f"orthogonal squeeze: the part arrives {math.degrees(m0):.2f} deg "
        "from its unstable orientation"
    )
    step = ctx.device.line_angle_step_deg  # 45 deg on arrays (edges and diagonals), else 5
    best = _rotated_pair(func, margin, alpha, theta_f, np.radians(np.arange(step, 180.0, step)))
    if best is not None and best[0] >= MIN_MARGIN:
        g = best[1]
        pair = [Squeeze(alpha + g, c, m), Squeeze(alpha + g + 0.5 * math.pi, c, m)]
        try:
            ctx.realise(pair)
            return pair, (
                f"squeeze at +{math.degrees(g):.0f} deg and its orthogonal squeeze appended: "
                "position "
                f"unique, both arrivals {math.degrees(best[0]):.1f} deg or more from instability "
                f"({tried[-1]})"
            )
        except PlanningError as exc:
            tried.append(f"rotated pair: {exc}")
    for name, fld in (("unit radial", Radial(c, m)),
                      ("coarse radial on the last squeeze's axes (Claim 1)",
                       Squeeze(alpha, c, m) + Squeeze(orth, c, m))):
        try:
            _, (real,) = ctx.realise([fld])
        except PlanningError as exc:
            tried.append(f"{name}: {exc}")
            continue
        if _same_outcome(part, ctx, opts, real, alpha, theta_f):
            return [fld], f"{name} appended: position unique ({'; '.join(tried)})"
        tried.append(
            f"{name}: its outcome depends on where along the line or how exactly the part arrives"
        )
    if orth_error is None and m0 > 0.0:
        return [orth_field], (
            f"orthogonal squeeze appended although FRAGILE: the part arrives only "
            f"{math.degrees(m0):.2f} deg from its unstable orientation ({'; '.join(tried)})"
        )
    raise PlanningError("squeeze: no realisable positioning step is robust from the oriented "
                        f"state ({'; '.join(tried)})")


def _rotated_pair(func, margin, alpha, theta_f, gammas):
    """``(margin, gamma)`` of the squeeze pair at ``alpha + gamma`` and its orthogonal
    whose two arrivals stay furthest from instability (``margin(relative angle)``)."""
    best = None
    for g in gammas:
        rel1 = theta_f - (alpha + g)
        m1 = margin(rel1)
        new_theta = alpha + g + float(func(np.array([rel1]))[0])
        m2 = margin(new_theta - (alpha + g + 0.5 * math.pi))
        score = min(m1, m2)
        if best is None or score > best[0]:
            best = (score, g)
    return best


def _same_outcome(part, ctx, opts, field, alpha, theta_f, jitter_deg=2.0):
    """Does ``field`` take the oriented part to one pose from several positions along the
    squeeze line and +-``jitter_deg`` (for each half-turn candidate separately)?"""
    k = part.symmetry_order()
    pos_tol, ang_tol = plan_tolerances(part, opts)
    ws = ctx.workspace
    d = np.array([math.cos(alpha), math.sin(alpha)])
    reach = 0.3 * min(ws.xmax - ws.xmin, ws.ymax - ws.ymin)
    j = math.radians(jitter_deg)
    for th in (theta_f, theta_f + math.pi):
        cents = np.array([ctx.centre + t * reach * d for t in (-1.0, 0.0, 1.0) for _ in (0, 1, 2)])
        angs = np.array([th + dj for _ in (-1.0, 0.0, 1.0) for dj in (-j, 0.0, j)])
        res = simulate(
            field, part, part.pose_from_centroid(cents, angs), None, ctx.dynamics, opts.settle
        )
        if not res.settled.all() or len(cluster_poses(part, res.final, k, pos_tol, ang_tol)) != 1:
            return False
    return True


def pendulum_field(centre, delta, magnitude=1.0, direction=(1.0, 0.0)):
    return Radial(tuple(centre), magnitude) + Constant(
        tuple(magnitude * delta * np.asarray(direction, dtype=float))
    )


def pendulum_weight(
    part: Part, pivot, stiffness, delta, dynamics=Dynamics(), max_time_factor=3000.0
):
    """Weight of G in the gravity-like step R + delta_G G, or ``(None, reason)``.

    R + delta_G G is in equilibrium where the line from the centroid to the field centre
    is parallel to G.  For small delta_G the pivot stays at the centre and the part hangs
    like a pendulum of arm rho = |p_c - v|: one stable orientation.  The push of G moves
    the pivot by up to delta_G A / stiffness, and across the arm by as much when the
    stiffness is anisotropic, so delta_G <= rho * stiffness / (2 A) keeps that shift
    under half the arm and the pendulum unique.  Its time constant is about
    J / (mr delta_G A rho) for a unit field; slower than a tenth of ``max_time_factor``
    characteristic times is refused.
    """
    rho = float(np.linalg.norm(np.asarray(pivot) - part.mass.centroid))
    area, r = part.mass.area, part.mass.radius
    weight = min(delta, 0.5 * rho * stiffness / area)
    if weight <= 0:
        return None, "the pivot coincides with the centroid"
    t_rot = part.mass.polar_moment / (dynamics.rotational_mobility * weight * area * rho)
    tau = r / dynamics.translational_mobility
    if t_rot > max_time_factor * tau / 10.0:
        return None, (
            f"the pivot is only {rho * 1e3:.4f} mm off the centroid: a unique pendulum needs "
            f"delta_G <= {weight:.2g} and would take about {t_rot:.0f} time units per e-fold"
        )
    return (
        weight,
        f"delta_G = {weight:.3g}, pendulum time constant about {t_rot:.1f} s at unit field",
    )


def radial_family(part: Part, ctx: DeviceContext, opts=PlanOptions(), morph=False):
    """(R + delta S_1) * ... * (R + delta S_k) * R (§6.1).  R + delta S is symmetric under
    a half turn about the centre, so without 2-fold part symmetry two poses remain; a
    gravity-like step R + delta_G G (its pendulum equilibrium is unique when the pivot is
    off the centroid), aimed across the pivot arm, then picks one, and a last R centres
    the pivot.  ``morph``: each step morphs continuously into the next (§6.1)."""
    analysis = radial_squeeze_analysis(part)
    period, k, func, plan_ = orienting_plan(part, analysis, "radial", opts)
    c, m, d = tuple(ctx.centre), ctx.magnitude, opts.delta
    steps = [Radial(c, m) + d * Squeeze(a, c, m) for a in plan_.angles]
    extra = near_unstable_starts(
        part, ctx.workspace, unstable_orientations(func, plan_.angles[0], period)
    )
    eps = analysis.pivot_bound(d)
    notes = [
        f"Goldberg plan of {len(plan_.angles)} R + {d:g} S step(s); pivot at body point "
        f"{np.round(analysis.pivot * 1e3, 4).tolist()} mm, kept within {eps * 1e3:.4f} mm of "
        "the centre "
        f"(delta * A / stiffness)",
        _clearance_note(plan_),
    ]
    offset = np.linalg.norm(analysis.pivot - part.mass.centroid)
    if k % 2 == 1:
        dg, why = pendulum_weight(part, analysis.pivot, analysis.stiffness, d, ctx.dynamics)
        if dg is None:
            notes.append(
                f"no 2-fold symmetry, but {why}: the half-turn ambiguity remains (two "
                "predicted poses)"
            )
        else:
            # aim G across the pivot->centroid arm of the predicted orientation, so that
            # both half-turn candidates start a quarter turn from the stable pendulum pose
            th = plan_.final_theta
            arm = analysis.pivot - part.mass.centroid
            world_arm = np.array(
                [
                    math.cos(th) * arm[0] - math.sin(th) * arm[1],
                    math.sin(th) * arm[0] + math.cos(th) * arm[1],
                ]
            )
            direction = np.array([-world_arm[1], world_arm[0]]) / np.linalg.norm(world_arm)
            steps.append(pendulum_field(c, dg, m, direction))
            notes.append(
                f"R + delta_G G appended: the pivot is {offset * 1e3:.3f} mm off the "
                "centroid, so the "
                "gravity-like step has one stable orientation and removes the half-turn "
                f"ambiguity ({why})"
            )
    steps.append(Radial(c, m))
    strategy = size_strategy(part, steps, "radial", ctx, opts, notes, first_extra=extra)
    strategy.metadata["clearance"] = plan_.clearance_json()
    if not morph:
        return strategy
    morphed = [
        Step(Morph(a.field, b.field), a.duration)
        for a, b in zip(strategy.steps, strategy.steps[1:])
    ]
    morphed.append(strategy.steps[-1])
    strategy.steps = morphed
    strategy.family = "radial_morph"
    notes.append("morph variant: each step morphs continuously into the next")
    strategy.predicted = predict_poses(part, strategy, ctx, opts)
    return strategy


def elliptic_family(part: Part, ctx: DeviceContext, opts=PlanOptions()):
    """One elliptic step aligns the principal axes (theta and theta + pi); a 2-fold
    symmetric part is then uniquely posed.  Otherwise a gravity-like step R + delta G
    first puts the part in its unique pendulum pose, from which the elliptic step is
    deterministic."""
    r = part.mass.radius
    m = ctx.magnitude
    gains = (m / r, 2.0 * m / r)
    eqs, neutral = elliptic_equilibria(part, gains)
    if neutral:
        raise PlanningError(
            "elliptic: the part's second moments are isotropic, an elliptic field cannot orient it"
        )
    period, k = symmetry_period(part)
    c = tuple(ctx.centre)
    fields = [Elliptic(c, gains, 0.0)]
    notes = ["elliptic field aligns the principal axes with the field axes"]
    if k % 2 == 1:
        from ..analysis.equilibria import pivot_point

        pivot, stiffness = pivot_point(part)
        dg, why = pendulum_weight(part, pivot, stiffness, opts.delta, ctx.dynamics)
        if dg is None:
            raise PlanningError(
                "elliptic: no 2-fold symmetry, and a gravity-like step cannot fix the half "
                f"turn: {why}"
            )
        fields.insert(0, pendulum_field(c, dg, m))
        notes.append(f"no 2-fold symmetry: R + delta_G G first fixes the half turn ({why})")
    else:
        notes.append(f"{k}-fold symmetry makes the elliptic equilibrium unique")
    return size_strategy(part, fields, "elliptic", ctx, opts, notes)


def ufo_equilibria(
    part: Part,
    delta=0.1,
    direction=(1.0, 0.0),
    samples=96,
    seed=0,
    dynamics=Dynamics(),
    settle=PLANNING_SETTLE,
    centre=(0.0, 0.0),
    position_tol=None,
    angle_tol=0.02,
    magnitude=1.0,
):
    """Distinct stable equilibria of the universal feeder-orienter R + delta G, found by
    batch simulation from a dense set of starts (§7; the paper conjectures one); final
    poses within ``position_tol`` (default 2% of r_P) and ``angle_tol`` count as one.
    Returns a list of ``(pose, count)`` and the number of starts that did not settle."""
    field = pendulum_field(centre, delta, magnitude, direction)
    rng = np.random.default_rng(seed)
    r = part.mass.radius
    ws = Workspace(centre[0] - 4 * r, centre[1] - 4 * r, centre[0] + 4 * r, centre[1] + 4 * r)
    starts = ws.random_starts(part, samples, rng)
    res = simulate(field, part, starts, None, dynamics, settle)
    pos_tol = position_tol if position_tol is not None else 0.02 * r
    reps = cluster_poses(part, res.final[res.settled], part.symmetry_order(), pos_tol, angle_tol)
    return [(rp[0], rp[2]) for rp in reps], int((~res.settled).sum())


def ufo_family(part: Part, ctx: DeviceContext, opts=PlanOptions()):
    """One field, R + delta G: unique pose where its equilibrium is unique."""
    pos_tol, ang_tol = plan_tolerances(part, opts)
    # auto screens the family on a small sample, then plans it again on the full one:
    # the context's cache, shared by one plan's jobs in this process, answers the same
    # question once (0.22 s for a 50-vertex star)
    key = ("ufo_equilibria", part.geometry.wkb, opts.delta, opts.seed, opts.settle, pos_tol,
           ang_tol)
    if key not in ctx.cache:
        ctx.cache[key] = ufo_equilibria(
            part,
            opts.delta,
            dynamics=ctx.dynamics,
            settle=opts.settle,
            seed=opts.seed,
            centre=tuple(ctx.centre),
            position_tol=pos_tol,
            angle_tol=ang_tol,
            magnitude=ctx.magnitude,
        )
    eqs, unsettled = ctx.cache[key]
    notes = [
        f"R + {opts.delta:g} G has {len(eqs)} distinct stable "
        f"equilibri{'um' if len(eqs) == 1 else 'a'} "
        f"(batch simulation from 96 starts, {unsettled} did not settle)"
    ]
    if len(eqs) != 1 or unsettled:
        raise PlanningError(
            f"ufo: R + delta G has {len(eqs)} distinct equilibria for this part"
            + (f" and {unsettled} starts did not settle" if unsettled else "")
            + ", not one"
        )
    if not np.allclose(ctx.device.cell_centre_near(ctx.centre), ctx.centre):
        # on a pixel grid, whose edges add equilibria to a lone pendulum step (the
        # library dumbbell on microcilia: 6 poses), hold the pendulum
        held = held_pendulum(part, ctx, opts)
        if held is not None:
            return held
    return size_strategy(
        part, [pendulum_field(ctx.centre, opts.delta, ctx.magnitude)], "ufo", ctx, opts, notes
    )


#: Weights of G tried, largest first, for the pendulum a pixel grid has to hold: a heavier
#: pendulum out-turns the torques of the pixels' edges.  The library dumbbell on microcilia
#: keeps a second, inverted equilibrium at delta 0.1 and ends in one pose at 0.2 and 0.3.
HELD_PENDULUM_DELTAS = (0.3, 0.2)


def held_pendulum(part: Part, ctx: DeviceContext, opts):
    """R + delta G on a pixel grid (whose edges add equilibria to the pendulum), held:
    centred on a pixel centre (``cell_centre_near``), as heavy as
    ``HELD_PENDULUM_DELTAS`` allow while the continuous model keeps one equilibrium, then
    a squeeze along G turns the part to the grid's exact equilibrium nearest the
    pendulum's and a coarse radial field (Claim 1) fixes the position.  The strategy, or
    None when no weight keeps one equilibrium."""
    c, m = tuple(ctx.centre), ctx.magnitude
    centre = tuple(ctx.device.cell_centre_near(ctx.centre))
    pos_tol, ang_tol = plan_tolerances(part, opts)
    for delta in HELD_PENDULUM_DELTAS:
        eqs, unsettled = ufo_equilibria(part, delta, dynamics=ctx.dynamics,
                                        settle=opts.settle, seed=opts.seed, centre=centre,
                                        position_tol=pos_tol, angle_tol=ang_tol, magnitude=m)
        if len(eqs) == 1 and not unsettled:
            break
    else:
        return None
    g = (1.0, 0.0)  # G's direction; the squeeze line runs along it
    along = math.atan2(g[1], g[0])
    hang = float(eqs[0][0][2])  # where the continuous pendulum hangs
    basin = squeeze_basin(squeeze_analysis(part).function, along, hang)
    notes = [
        f"pendulum held on {ctx.name}'s pixels: a squeeze across G first (the part then "
        "hangs a quarter turn off, where the pendulum turns it fastest), R + "
        f"{delta:g} G centred on a pixel centre (one stable equilibrium in the continuous "
        "model; a lone R + delta G step about a pixel corner leaves the pixel edges' extra "
        "equilibria) until the part lies well inside the basin of the next squeeze's "
        f"equilibrium at {math.degrees(hang) % 360:.1f} deg (within "
        f"{math.degrees(READY_SHARE * basin[0]):.0f} / "
        f"{math.degrees(READY_SHARE * basin[1]):.0f} deg of it), a squeeze along G to the "
        "grid's exact equilibrium there, and a coarse radial field for the position"
    ]
    fields = [Squeeze(along + 0.5 * math.pi, c, m), pendulum_field(centre, delta, m, g),
              Squeeze(along, c, m), CoarseRadial(c, m)]
    lo, hi = READY_SHARE * basin[0], READY_SHARE * basin[1]

    def in_basin(poses):
        off = np.mod(poses[:, 2] - hang + math.pi, 2.0 * math.pi) - math.pi
        return (off > -lo) & (off < hi)

    return size_strategy(part, fields, "ufo", ctx, opts, notes,
                         ready=[None, in_basin, None, None])


#: Share of the next squeeze's basin (either side of its equilibrium) the pendulum must
#: bring the part into before the squeeze takes over.
READY_SHARE = 0.5


def squeeze_basin(function, line_angle, theta):
    """How far (rad) below and above orientation ``theta`` the basin of the squeeze
    equilibrium it falls into reaches, for a squeeze onto a line at ``line_angle`` (rad)
    with squeeze function ``function`` (period pi): ``(below, above)``, measured from
    ``theta`` to the unstable orientations on either side (a squeeze leaves a part inside
    them at the stable orientation between them, and one a half turn away at its copy)."""
    period = function.period
    psi = float(np.mod(theta - line_angle, period))
    u = np.sort(np.mod(function.unstable, period))
    j = int(np.searchsorted(u, psi, side="right")) - 1  # -1: the last basin wraps
    below = float(np.mod(psi - u[j], period))
    above = float(np.mod(u[(j + 1) % len(u)] - psi, period)) or period
    return below, above


def device_vocabulary(ctx: DeviceContext):
    """Finite field operators an array realises exactly: orthogonal squeeze pairs at
    multiples of 45 deg and coarse radial fields (Claim 1).  (A plate's nodes leave the
    position along their lines free: :func:`~pff_ros.core.planning.partial.node_vocabulary`.)"""
    from .grammar import Operator

    c, m = tuple(ctx.centre), ctx.magnitude
    cands = []
    for deg in (0, 45, 90, 135):
        a = math.radians(deg)
        cands.append(
            Operator(
                f"S{deg}*S{deg + 90}", [Squeeze(a, c, m), Squeeze(a + 0.5 * math.pi, c, m)]
            )
        )
    cands.append(Operator("C0", [CoarseRadial(c, m)]))
    cands.append(
        Operator("C45", [Squeeze(math.pi / 4, c, m) + Squeeze(3 * math.pi / 4, c, m)])
    )
    return realise_operators(ctx, cands)


def realise_operators(ctx: DeviceContext, candidates):
    """The candidate operators with the fields the device realises exactly, and the
    refusals (``"name: reason"``) of those it cannot: ``(operators, refused)``."""
    from .grammar import Operator

    ops, refused = [], []
    for op in candidates:
        try:
            fields, real = ctx.realise(op.fields)
        except PlanningError as exc:
            refused.append(f"{op.name}: {exc}")
            continue
        ops.append(Operator(op.name, fields, real))
    return ops, refused


def grammar_family(
    part: Part, ctx: DeviceContext, opts=PlanOptions(), operators=None, progress=None
):
    """Shortest sequence of the device's finite field operators that leaves one
    equilibrium (Prop. 14); PlanningError with the smallest reachable set otherwise."""
    from .grammar import plan_table, search

    refused = []
    if operators is None:
        operators, refused = device_vocabulary(ctx)
    if not operators:
        raise PlanningError(
            f"grammar: {ctx.name} realises no finite field operator ({'; '.join(refused)})"
        )
    pos_tol, ang_tol = plan_tolerances(part, opts)
    table = plan_table(part, operators, ctx, opts, progress)
    result = search(table)
    names = [table.operators[i].name for i in result.sequence]
    sizes = ", ".join(f"{op.name}: {n}" for op, n in zip(table.operators, table.sizes))
    notes = (
        [
            f"grammar over {len(operators)} operators (equilibria {sizes}); shortest sequence "
            f"{' * '.join(names)}"
        ]
        + [f"not realisable: {r}" for r in refused]
        + table.notes
    )
    final_poses = table.final_poses(result)
    if not result.unique:
        raise PlanningError(
            f"grammar: no operator sequence leaves one equilibrium; the smallest reachable set "
            f"has {len(result.final_set)} ({' * '.join(names)})"
        )
    k = part.symmetry_order()
    strategy = Strategy(
        part,
        table.steps(result.sequence),
        ctx.name,
        "grammar",
        ctx.dynamics,
        Prediction(final_poses, k, pos_tol, ang_tol),
        {"notes": notes},
    )
    return strategy

