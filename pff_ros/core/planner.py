"""Complete planners: squeeze (Goldberg), radial + squeeze (§6.1), elliptic and the
universal feeder-orienter R + delta G (§7), with simulated step durations, predicted
final poses and verification from random starts.

Every family returns a :class:`~pff_ros.core.strategy.Strategy`.  Durations come from
batch simulation under the core dynamics: a dense sample of arbitrary starts on the
device is pushed through the steps, each step lasting the longest settle time (plus its
dwell) over the states the previous step left, times ``1 + margin``.  The predicted
poses are the clusters of the final states (cross-checked against the analytic
equilibria in the tests).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field as dc_field

import numpy as np

from .compiler import NotRealisableError, compile_field
from .devices import DeviceProfile, Workspace, load_device
from .dynamics import Dynamics, SettleRule, characteristic_time, simulate
from .equilibria import (radial_squeeze_analysis, squeeze_analysis, symmetry_period, elliptic_equilibria)
from .fields import CoarseRadial, Constant, Elliptic, Morph, Radial, Squeeze
from .goldberg import plan_orienting
from .part import Part
from .strategy import Prediction, Step, Strategy, execute, pose_errors

FAMILIES = ("squeeze", "radial", "elliptic", "ufo", "grammar")


class PlanningError(ValueError):
    """A family cannot produce a strategy for this part (the message says why)."""


IDEAL_WORKSPACE = Workspace()  # the ideal device's 2 cm x 2 cm


@dataclass
class PlanOptions:
    """Planner settings.

    Attributes
    ----------
    delta : float
        Squeeze (or G) weight relative to the unit radial field, R + delta S.
    duration_margin : float
        Each duration is the longest settle time * (1 + margin).
    duration_samples : int
        Arbitrary starts pushed through the steps to size the durations.
    position_tol, angle_tol : float or None
        Prediction tolerances (m, rad); default 2% of r_P and 0.02 rad.
    verify : bool
        Verify every strategy before returning it.
    trials : int
        Random starts of the verification (>= 200 by default).
    seed : int
    """

    delta: float = 0.1
    duration_margin: float = 0.25
    duration_samples: int = 32
    position_tol: float | None = None
    angle_tol: float | None = None
    verify: bool = True
    trials: int = 200
    seed: int = 0
    dynamics: Dynamics = dc_field(default_factory=Dynamics)
    robustness: object = None        # an Uncertainty: prefer the most robust of equal length
    target_success: float | None = None  # with robustness: lengthen steps until reached
    robustness_runs: int = 200
    settle: SettleRule = dc_field(default_factory=lambda: SettleRule(rtol=2e-3, max_time_factor=10000.0))


@dataclass
class Verification:
    """Outcome of :func:`verify`: success rate over random starts and worst errors."""

    trials: int
    successes: int
    worst_position_error: float
    worst_angle_error: float
    seed: int

    @property
    def success_rate(self):
        return self.successes / self.trials if self.trials else 0.0

    def to_json(self):
        return {"trials": self.trials, "successes": self.successes, "success_rate": self.success_rate,
                "worst_position_error": self.worst_position_error,
                "worst_angle_error": self.worst_angle_error, "seed": self.seed}


@dataclass
class PlanResult:
    strategy: Strategy
    verification: Verification | None
    notes: list = dc_field(default_factory=list)


# ------------------------------------------------------------------ helpers
def _cluster(part: Part, poses, k, pos_tol, ang_tol):
    """Representatives of poses that agree within tolerances (angles modulo 2 pi / k)."""
    reps = []
    cents = part.centroid_world(poses)
    period = 2.0 * math.pi / k
    for pose, c in zip(poses, cents):
        for rep in reps:
            d_ang = abs(np.mod(pose[2] - rep[0][2] + 0.5 * period, period) - 0.5 * period)
            if np.linalg.norm(c - rep[1]) <= pos_tol and d_ang <= ang_tol:
                rep[2] += 1
                break
        else:
            reps.append([pose.copy(), c, 1])
    return reps


def _tolerances(part, opts):
    return (opts.position_tol if opts.position_tol is not None else 0.02 * part.mass.radius,
            opts.angle_tol if opts.angle_tol is not None else 0.02)


def near_unstable_starts(part, workspace, thetas, offset=2e-3):
    """Starts within ``offset`` rad of each given (unstable) orientation, at the device
    centre and at a far corner: the slowest starts of a step, which a random sample
    rarely contains."""
    r = part.mass.radius
    spots = np.array([workspace.centre, [workspace.xmax - r, workspace.ymax - r]])
    th = np.concatenate([np.asarray(thetas) - offset, np.asarray(thetas) + offset])
    c = np.repeat(spots, len(th), axis=0)
    return part.pose_from_centroid(c, np.tile(th, len(spots)))


def _unstable_orientations(func, first_angle, period):
    """Absolute unstable orientations of a first step over the full circle."""
    base = first_angle + np.asarray(func.unstable)
    copies = int(round(2.0 * math.pi / period))
    return np.mod((base[:, None] + period * np.arange(copies)[None, :]).ravel(), 2.0 * math.pi)


class DeviceContext:
    """What a family needs to know of the device: its workspace, the centre (snapped to a
    pixel corner so squeeze lines run along cell edges), the force per area that a unit
    field maps to, the mobilities, and how to realise fields on it."""

    def __init__(self, device: DeviceProfile, workspace: Workspace | None = None):
        self.device = device
        self.workspace = workspace or device.workspace
        self.centre = device.grid_node_near(self.workspace.centre)
        self.magnitude = device.force_per_area
        self.dynamics = device.dynamics

    @property
    def name(self):
        return self.device.name

    def realise(self, fields):
        """``(strategy_fields, realised_fields)``: the multiple of each field the device
        realises exactly, and what it produces.  PlanningError names the first refusal."""
        if self.device.kind == "ideal":
            return list(fields), list(fields)
        out, real = [], []
        for f in fields:
            if f.time_varying:
                raise PlanningError(f"{self.name} cannot stream a morph step exactly "
                                    "(a morph needs continuous magnitudes)")
            try:
                c = compile_field(f, self.device)
            except NotRealisableError as exc:
                raise PlanningError(str(exc)) from None
            out.append(f if c.scale == 1.0 else c.scale * f)
            real.append(c.realised)
        return out, real


def _context(device, workspace=None):
    if isinstance(device, DeviceContext):
        return device
    return DeviceContext(load_device(device), workspace)


def _finish(part, fields, family, ctx: DeviceContext, opts, notes, progress=None, first_extra=None):
    """Realise the fields on the device, size the durations by simulation on what the
    device produces, predict the final poses by clustering, and build the Strategy."""
    fields, realised = ctx.realise(fields)
    rng = np.random.default_rng(opts.seed + 7919)
    poses = ctx.workspace.random_starts(part, opts.duration_samples, rng)
    if first_extra is not None and len(first_extra):
        poses = np.vstack([poses, first_extra])
    durations = []
    step_orientations = []
    k = part.symmetry_order()
    pos_tol, ang_tol = _tolerances(part, opts)
    for i, fld in enumerate(realised):
        res = simulate(fld, part, poses, None, ctx.dynamics, opts.settle)
        if not res.settled.all():
            bad = int((~res.settled).sum())
            raise PlanningError(f"{family}: step {i + 1} does not settle from {bad} of {len(poses)} states "
                                f"within {opts.settle.max_time_factor:g} characteristic times")
        durations.append(float(np.nanmax(res.settle_times) * (1.0 + opts.duration_margin)))
        poses = res.final
        step_orientations.append(_orientation_set(poses[:, 2], k, ang_tol))
        if i + 1 < len(realised):
            # the states a step leaves: its equilibria.  Where they collapse to a few, the
            # next step starts from each of them and from perturbed copies
            reps = _cluster(part, poses, k, 0.1 * pos_tol, 0.1 * ang_tol)
            if len(reps) * 5 <= len(poses):
                rep = np.array([r[0] for r in reps])
                jitter = np.array([[0, 0, 0], [0, 0, 1], [0, 0, -1], [1, 0, 0], [0, 1, 0]], dtype=float)
                jitter *= np.array([0.5 * pos_tol, 0.5 * pos_tol, 0.5 * ang_tol])
                poses = (rep[:, None, :] + jitter[None]).reshape(-1, 3)
        if progress:
            progress((i + 1) / len(realised))
    reps = _cluster(part, poses, k, pos_tol, ang_tol)
    predicted = Prediction(np.array([r[0] for r in reps]), k, pos_tol, ang_tol)
    meta = {"notes": notes, "analysis": step_analysis(part, fields, ctx.workspace),
            "step_orientations": step_orientations}
    if ctx.device.kind == "array":
        meta["notes"] = notes + [_discrete_report(part, fields, durations, predicted, ctx, opts)]
    return Strategy(part, [Step(f, d) for f, d in zip(fields, durations)], ctx.name, family,
                    ctx.dynamics, predicted, meta)


def _orientation_set(thetas, k, tol):
    """Distinct orientations (rad, modulo 2 pi / k) among ``thetas``: what a monitor may
    expect after a step (positions along a squeeze line are left free)."""
    period = 2.0 * math.pi / k
    reps = []
    for th in np.mod(thetas, period):
        if all(abs(math.remainder(th - r, period)) > tol for r in reps):
            reps.append(float(th))
    return sorted(reps)


def step_analysis(part, fields, workspace):
    """Per step: potential test, inward criterion on the device area for this part's radius,
    and the Lemma 4 guarantee.  A step without potential is allowed here only because the
    durations pass checked that every state the previous step leaves settles (outside the
    bad limit set, the weak pre-image methodology of §4.2)."""
    from .analysis import analyse
    out = []
    for i, f in enumerate(fields):
        rep = analyse(f, workspace, part.mass.radius, s=0.5 if f.time_varying else None).to_json()
        if not rep["potential"]:
            rep["notes"].append(f"step {i + 1} has no potential: every state the previous step leaves was "
                                "simulated to settle, so the part stays out of the bad limit set")
        out.append(rep)
    return out


def _discrete_report(part, fields, durations, predicted, ctx, opts):
    """Where the continuous model (density assumption, §3.3) and the realised grid disagree."""
    strat = Strategy(part, [Step(f, d) for f, d in zip(fields, durations)], "ideal", "check", ctx.dynamics)
    rng = np.random.default_rng(opts.seed + 31)
    starts = ctx.workspace.random_starts(part, 16, rng)
    final, _ = execute(strat, starts, settle=opts.settle)
    dpos, dang = pose_errors(part, final, predicted)
    width = 2 * part.mass.radius / float(ctx.device.pitch.max())
    return (f"continuous model vs realised grid ({width:.1f} pixels across the part): final poses differ by up to "
            f"{dpos.max() * 1e3:.4f} mm and {math.degrees(dang.max()):.3f} deg")


# ------------------------------------------------------------------ families
def _orienting_plan(part, analysis, family):
    """Goldberg's plan on an analysis' squeeze function, reduced by the part's symmetry:
    ``(period, k, reduced function, plan)``."""
    if analysis.neutral:
        raise PlanningError(f"{family}: the part has no isolated orientation equilibria (neutral)")
    period, k = symmetry_period(part)
    func = analysis.function.reduced(period)
    return period, k, func, plan_orienting(func)


def squeeze_family(part: Part, ctx: DeviceContext, opts=PlanOptions()):
    """Goldberg's plan on the field squeeze function (2Phase), plus the orthogonal squeeze
    of §6.2 footnote 6 so that the position is unique too."""
    analysis = squeeze_analysis(part)
    period, k, func, plan_ = _orienting_plan(part, analysis, "squeeze")
    c, m = tuple(ctx.centre), ctx.magnitude
    fields = [Squeeze(a, c, m) for a in plan_.angles]
    extra = near_unstable_starts(part, ctx.workspace, _unstable_orientations(func, plan_.angles[0], period))
    alpha = plan_.angles[-1]
    extra_fields, how = _positioning(part, ctx, opts, analysis, alpha, alpha + plan_.final_psi)
    fields.extend(extra_fields)
    notes = [f"Goldberg plan of {len(plan_.angles)} squeeze(s) on a squeeze function with {analysis.function.n} "
             f"stable orientations per pi; orientation known modulo {math.degrees(period):.1f} deg", how]
    return _finish(part, fields, "squeeze", ctx, opts, notes, first_extra=extra)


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
        return [orth_field], (f"orthogonal squeeze appended: position unique (footnote 6); "
                              f"arrives {math.degrees(m0):.1f} deg from instability")
    tried.append(f"orthogonal squeeze: {orth_error}" if orth_error else
                 f"orthogonal squeeze: the part arrives {math.degrees(m0):.2f} deg from its unstable orientation")
    gammas = np.radians([45.0, 90.0, 135.0]) if ctx.device.kind != "ideal" else np.radians(np.arange(5.0, 180.0, 5.0))
    best = None
    for g in gammas:
        rel1 = theta_f - (alpha + g)
        m1 = margin(rel1)
        new_theta = alpha + g + float(func(np.array([rel1]))[0])
        m2 = margin(new_theta - (alpha + g + 0.5 * math.pi))
        score = min(m1, m2)
        if best is None or score > best[0]:
            best = (score, g)
    if best is not None and best[0] >= MIN_MARGIN:
        g = best[1]
        pair = [Squeeze(alpha + g, c, m), Squeeze(alpha + g + 0.5 * math.pi, c, m)]
        try:
            ctx.realise(pair)
            return pair, (f"squeeze at +{math.degrees(g):.0f} deg and its orthogonal squeeze appended: position "
                          f"unique, both arrivals {math.degrees(best[0]):.1f} deg or more from instability "
                          f"({tried[-1]})")
        except PlanningError as exc:
            tried.append(f"rotated pair: {exc}")
    for name, fld in (("unit radial", Radial(c, m)),
                      ("coarse radial on the last squeeze's axes (Claim 1)", Squeeze(alpha, c, m) + Squeeze(orth, c, m))):
        try:
            _, (real,) = ctx.realise([fld])
        except PlanningError as exc:
            tried.append(f"{name}: {exc}")
            continue
        if _same_outcome(part, ctx, opts, real, alpha, theta_f):
            return [fld], f"{name} appended: position unique ({'; '.join(tried)})"
        tried.append(f"{name}: its outcome depends on where along the line or how exactly the part arrives")
    if orth_error is None and m0 > 0.0:
        return [orth_field], (f"orthogonal squeeze appended although FRAGILE: the part arrives only "
                              f"{math.degrees(m0):.2f} deg from its unstable orientation ({'; '.join(tried)})")
    raise PlanningError("squeeze: no realisable positioning step is robust from the oriented state ("
                        + "; ".join(tried) + ")")


def _same_outcome(part, ctx, opts, field, alpha, theta_f, jitter_deg=2.0):
    """Does ``field`` take the oriented part to one pose from several positions along the
    squeeze line and +-``jitter_deg`` (for each half-turn candidate separately)?"""
    k = part.symmetry_order()
    pos_tol, ang_tol = _tolerances(part, opts)
    ws = ctx.workspace
    d = np.array([math.cos(alpha), math.sin(alpha)])
    reach = 0.3 * min(ws.xmax - ws.xmin, ws.ymax - ws.ymin)
    j = math.radians(jitter_deg)
    for th in (theta_f, theta_f + math.pi):
        cents = np.array([ctx.centre + t * reach * d for t in (-1.0, 0.0, 1.0) for _ in (0, 1, 2)])
        angs = np.array([th + dj for _ in (-1.0, 0.0, 1.0) for dj in (-j, 0.0, j)])
        res = simulate(field, part, part.pose_from_centroid(cents, angs), None, ctx.dynamics, opts.settle)
        if not res.settled.all() or len(_cluster(part, res.final, k, pos_tol, ang_tol)) != 1:
            return False
    return True


def _pendulum_field(centre, delta, magnitude=1.0, direction=(1.0, 0.0)):
    return Radial(tuple(centre), magnitude) + Constant(tuple(magnitude * delta * np.asarray(direction, dtype=float)))


def pendulum_weight(part: Part, pivot, stiffness, delta, dynamics=Dynamics(), max_time_factor=3000.0):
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
        return None, (f"the pivot is only {rho * 1e3:.4f} mm off the centroid: a unique pendulum needs "
                      f"delta_G <= {weight:.2g} and would take about {t_rot:.0f} time units per e-fold")
    return weight, f"delta_G = {weight:.3g}, pendulum time constant about {t_rot:.1f} s at unit field"


def radial_family(part: Part, ctx: DeviceContext, opts=PlanOptions(), morph=False):
    """(R + delta S_1) * ... * (R + delta S_k) * R (§6.1).  R + delta S is symmetric under
    a half turn about the centre, so without 2-fold part symmetry two poses remain; a
    gravity-like step R + delta_G G (its pendulum equilibrium is unique when the pivot is
    off the centroid), aimed across the pivot arm, then picks one, and a last R centres
    the pivot.  ``morph``: each step morphs continuously into the next (§6.1)."""
    analysis = radial_squeeze_analysis(part)
    period, k, func, plan_ = _orienting_plan(part, analysis, "radial")
    c, m, d = tuple(ctx.centre), ctx.magnitude, opts.delta
    steps = [Radial(c, m) + d * Squeeze(a, c, m) for a in plan_.angles]
    extra = near_unstable_starts(part, ctx.workspace, _unstable_orientations(func, plan_.angles[0], period))
    eps = analysis.pivot_bound(d)
    notes = [f"Goldberg plan of {len(plan_.angles)} R + {d:g} S step(s); pivot at body point "
             f"{np.round(analysis.pivot * 1e3, 4).tolist()} mm, kept within {eps * 1e3:.4f} mm of the centre "
             f"(delta * A / stiffness)"]
    offset = np.linalg.norm(analysis.pivot - part.mass.centroid)
    if k % 2 == 1:
        dg, why = pendulum_weight(part, analysis.pivot, analysis.stiffness, d, ctx.dynamics)
        if dg is None:
            notes.append(f"no 2-fold symmetry, but {why}: the half-turn ambiguity remains (two predicted poses)")
        else:
            # aim G across the pivot->centroid arm of the predicted orientation, so that
            # both half-turn candidates start a quarter turn from the stable pendulum pose
            th = plan_.final_theta
            arm = analysis.pivot - part.mass.centroid
            world_arm = np.array([math.cos(th) * arm[0] - math.sin(th) * arm[1],
                                  math.sin(th) * arm[0] + math.cos(th) * arm[1]])
            direction = np.array([-world_arm[1], world_arm[0]]) / np.linalg.norm(world_arm)
            steps.append(_pendulum_field(c, dg, m, direction))
            notes.append(f"R + delta_G G appended: the pivot is {offset * 1e3:.3f} mm off the centroid, so the "
                         f"gravity-like step has one stable orientation and removes the half-turn ambiguity ({why})")
    steps.append(Radial(c, m))
    strategy = _finish(part, steps, "radial", ctx, opts, notes, first_extra=extra)
    if not morph:
        return strategy
    morphed = [Step(Morph(a.field, b.field), a.duration) for a, b in zip(strategy.steps, strategy.steps[1:])]
    morphed.append(strategy.steps[-1])
    strategy.steps = morphed
    strategy.family = "radial_morph"
    notes.append("morph variant: each step morphs continuously into the next")
    strategy.predicted = _predict(part, strategy, ctx, opts)
    return strategy


def _predict(part, strategy, ctx, opts):
    """Predicted poses of a strategy with fixed durations: clusters of the final states
    of the dense duration sample."""
    rng = np.random.default_rng(opts.seed + 7919)
    final, _ = execute(strategy, ctx.workspace.random_starts(part, opts.duration_samples, rng), settle=opts.settle)
    k = part.symmetry_order()
    pos_tol, ang_tol = _tolerances(part, opts)
    return Prediction(np.array([r[0] for r in _cluster(part, final, k, pos_tol, ang_tol)]), k, pos_tol, ang_tol)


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
        raise PlanningError("elliptic: the part's second moments are isotropic, an elliptic field cannot "
                            "orient it")
    period, k = symmetry_period(part)
    c = tuple(ctx.centre)
    fields = [Elliptic(c, gains, 0.0)]
    notes = ["elliptic field aligns the principal axes with the field axes"]
    if k % 2 == 1:
        from .equilibria import pivot_point
        pivot, stiffness = pivot_point(part)
        dg, why = pendulum_weight(part, pivot, stiffness, opts.delta, ctx.dynamics)
        if dg is None:
            raise PlanningError(f"elliptic: no 2-fold symmetry, and a gravity-like step cannot fix the half turn: {why}")
        fields.insert(0, _pendulum_field(c, dg, m))
        notes.append(f"no 2-fold symmetry: R + delta_G G first fixes the half turn ({why})")
    else:
        notes.append(f"{k}-fold symmetry makes the elliptic equilibrium unique")
    return _finish(part, fields, "elliptic", ctx, opts, notes)


def ufo_equilibria(part: Part, delta=0.1, direction=(1.0, 0.0), samples=96, seed=0,
                   dynamics=Dynamics(), settle=SettleRule(rtol=2e-3, max_time_factor=10000.0), centre=(0.0, 0.0),
                   position_tol=None, angle_tol=0.02, magnitude=1.0):
    """Distinct stable equilibria of the universal feeder-orienter R + delta G, found by
    batch simulation from a dense set of starts (§7; the paper conjectures one); final
    poses within ``position_tol`` (default 2% of r_P) and ``angle_tol`` count as one.
    Returns a list of ``(pose, count)`` and the number of starts that did not settle."""
    field = _pendulum_field(centre, delta, magnitude, direction)
    rng = np.random.default_rng(seed)
    r = part.mass.radius
    ws = Workspace(centre[0] - 4 * r, centre[1] - 4 * r, centre[0] + 4 * r, centre[1] + 4 * r)
    starts = ws.random_starts(part, samples, rng)
    res = simulate(field, part, starts, None, dynamics, settle)
    pos_tol = position_tol if position_tol is not None else 0.02 * r
    reps = _cluster(part, res.final[res.settled], part.symmetry_order(), pos_tol, angle_tol)
    return [(rp[0], rp[2]) for rp in reps], int((~res.settled).sum())


def ufo_family(part: Part, ctx: DeviceContext, opts=PlanOptions()):
    """One field, R + delta G: unique pose where its equilibrium is unique."""
    pos_tol, ang_tol = _tolerances(part, opts)
    eqs, unsettled = ufo_equilibria(part, opts.delta, dynamics=ctx.dynamics, settle=opts.settle, seed=opts.seed,
                                    centre=tuple(ctx.centre), position_tol=pos_tol, angle_tol=ang_tol,
                                    magnitude=ctx.magnitude)
    notes = [f"R + {opts.delta:g} G has {len(eqs)} distinct stable equilibri{'um' if len(eqs) == 1 else 'a'} "
             f"(batch simulation from 96 starts, {unsettled} did not settle)"]
    if len(eqs) != 1 or unsettled:
        raise PlanningError(f"ufo: R + delta G has {len(eqs)} distinct equilibria for this part"
                            + (f" and {unsettled} starts did not settle" if unsettled else "") + ", not one")
    return _finish(part, [_pendulum_field(ctx.centre, opts.delta, ctx.magnitude)], "ufo", ctx, opts, notes)


def device_vocabulary(ctx: DeviceContext):
    """Finite field operators a device realises exactly: orthogonal squeeze pairs at
    multiples of 45 deg and coarse radial fields (Claim 1) on arrays; ordered pairs of
    vocabulary fields on plates."""
    from .grammar import Operator
    c, m = tuple(ctx.centre), ctx.magnitude
    cands = []
    if ctx.device.kind == "plate":
        voc = ctx.device.vocabulary
        for a in voc:
            for b in voc:
                if a is not b:
                    cands.append(Operator(f"{a.name}*{b.name}", [a.field, b.field]))
    else:
        for deg in (0, 45, 90, 135):
            a = math.radians(deg)
            cands.append(Operator(f"S{deg}*S{deg + 90}", [Squeeze(a, c, m), Squeeze(a + 0.5 * math.pi, c, m)]))
        cands.append(Operator("C0", [CoarseRadial(c, m)]))
        cands.append(Operator("C45", [Squeeze(math.pi / 4, c, m) + Squeeze(3 * math.pi / 4, c, m)]))
    ops, refused = [], []
    for op in cands:
        try:
            fields, real = ctx.realise(op.fields)
        except PlanningError as exc:
            refused.append(f"{op.name}: {exc}")
            continue
        ops.append(Operator(op.name, fields, real))
    return ops, refused


def grammar_family(part: Part, ctx: DeviceContext, opts=PlanOptions(), operators=None, progress=None):
    """Shortest sequence of the device's finite field operators that leaves one
    equilibrium (Prop. 14); PlanningError with the smallest reachable set otherwise."""
    from .grammar import build_table, search
    refused = []
    if operators is None:
        operators, refused = device_vocabulary(ctx)
    if not operators:
        raise PlanningError(f"grammar: {ctx.name} realises no finite field operator ({'; '.join(refused)})")
    pos_tol, ang_tol = _tolerances(part, opts)
    table = build_table(part, operators, ctx.workspace, ctx.dynamics, opts.settle, opts.duration_samples,
                        opts.seed, pos_tol, ang_tol, opts.duration_margin, progress)
    result = search(table)
    names = [table.operators[i].name for i in result.sequence]
    sizes = ", ".join(f"{op.name}: {n}" for op, n in zip(table.operators, table.sizes))
    notes = [f"grammar over {len(operators)} operators (equilibria {sizes}); shortest sequence "
             f"{' * '.join(names)}"] + [f"not realisable: {r}" for r in refused] + table.notes
    last = result.sequence[-1]
    final_poses = table.equilibria[last][list(result.final_set)]
    if not result.unique:
        raise PlanningError(f"grammar: no operator sequence leaves one equilibrium; the smallest reachable set "
                            f"has {len(result.final_set)} ({' * '.join(names)})")
    steps = []
    for i in result.sequence:
        op = table.operators[i]
        steps.extend(Step(f, d) for f, d in zip(op.fields, table.durations[i]))
    k = part.symmetry_order()
    strategy = Strategy(part, steps, ctx.name, "grammar", ctx.dynamics,
                        Prediction(final_poses, k, pos_tol, ang_tol), {"notes": notes})
    return strategy


_FAMILY_FUNCS = {"squeeze": squeeze_family, "radial": radial_family, "elliptic": elliptic_family,
                 "ufo": ufo_family, "grammar": grammar_family}


# ------------------------------------------------------------------ verification
def _most_robust(best, results, opts, ctx):
    """Among verified strategies as short as ``best``, the one with the highest Monte Carlo
    success under ``opts.robustness``; then lengthened to ``opts.target_success``."""
    from .robustness import harden, monte_carlo
    dev = None if ctx.device.kind == "ideal" else ctx.device
    same = [r for r in results if len(r.strategy.steps) == len(best.strategy.steps)
            and (r.verification is None or r.verification.success_rate >= 1.0)]
    scored = [(monte_carlo(r.strategy, opts.robustness, opts.robustness_runs, 20, opts.seed, dev), r) for r in same]
    report, chosen = max(scored, key=lambda x: x[0].success_probability)
    chosen.notes.append("robustness: " + ", ".join(f"{r.strategy.family} {rep.success_probability:.3f}"
                                                   for rep, r in scored))
    if opts.target_success is not None and report.success_probability < opts.target_success:
        hardened, report = harden(chosen.strategy, opts.robustness, opts.target_success, opts.robustness_runs, 20,
                                  opts.seed, dev)
        chosen.notes.append(f"durations lengthened to reach {report.success_probability:.3f} "
                            f"(target {opts.target_success:g})")
        chosen.strategy = hardened
    chosen.strategy.metadata["robustness"] = report.to_json()
    return chosen


def realised_fields(strategy: Strategy, device=None):
    """What the strategy's device produces for each step (the ideal fields on the ideal
    device; realised grids on arrays; vocabulary fields on plates)."""
    try:
        dev = load_device(device or strategy.device)
    except ValueError:
        return None
    if dev.kind == "ideal":
        return None
    return DeviceContext(dev).realise([s.field for s in strategy.steps])[1]


def verify(strategy: Strategy, trials=200, seed=0, workspace=None, fields=None,
           settle=SettleRule(rtol=2e-3, max_time_factor=10000.0), progress=None, device=None,
           stop_at_failure=False, chunk=50) -> Verification:
    """Batch-simulate ``trials`` random starts (positions over the device, all
    orientations) through the strategy, on the fields the device realises; success means
    the final pose is within the predicted tolerances of a predicted pose, up to symmetry.

    With ``stop_at_failure`` the starts (drawn all at once) run ``chunk`` at a time and
    the check stops after the first chunk with a failure; ``trials`` in the report is then
    the number actually run."""
    if strategy.predicted is None:
        raise ValueError("verify: the strategy has no prediction to check against")
    if workspace is None:
        try:
            workspace = load_device(device or strategy.device).workspace
        except ValueError:
            workspace = IDEAL_WORKSPACE
    if fields is None:
        fields = realised_fields(strategy, device)
    rng = np.random.default_rng(seed)
    starts = workspace.random_starts(strategy.part, trials, rng)
    size = chunk if stop_at_failure else trials
    done, good, worst_pos, worst_ang = 0, 0, 0.0, 0.0
    for lo in range(0, trials, size):
        part_starts = starts[lo:lo + size]
        cb = None if progress is None else (lambda f, lo=lo: progress((lo + f * len(part_starts)) / trials))
        final, _ = execute(strategy, part_starts, fields=fields, settle=settle, progress=cb)
        dpos, dang = pose_errors(strategy.part, final, strategy.predicted)
        ok = (dpos <= strategy.predicted.position_tol) & (dang <= strategy.predicted.angle_tol)
        done += len(part_starts)
        good += int(ok.sum())
        worst_pos, worst_ang = max(worst_pos, float(dpos.max())), max(worst_ang, float(dang.max()))
        if stop_at_failure and not ok.all():
            break
    return Verification(done, good, worst_pos, worst_ang, seed)


# ------------------------------------------------------------------ front door
def _family_job(job):
    """One family, for an executor: ``(family, strategy or None, reason or None)``."""
    part, device, workspace, fam, opts = job
    try:
        return fam, _FAMILY_FUNCS[fam](part, DeviceContext(device, workspace), opts), None
    except (PlanningError, ValueError) as exc:
        return fam, None, str(exc)


def plan(part: Part, device="ideal", family="auto", workspace=None, options=None, executor=None,
         progress=None) -> PlanResult:
    """Plan a sensorless strategy that brings ``part`` from any start to one known pose.

    Parameters
    ----------
    part : Part
    device : str or DeviceProfile
        The strategy is planned, sized and verified on what this device realises.
    family : {"auto", "squeeze", "radial", "elliptic", "ufo", "grammar"}
        "auto" tries every family the device can realise and returns the shortest
        verified strategy (the grammar is the fall-back on limited devices).
    workspace : Workspace, optional
        Defaults to the device's active area.
    options : PlanOptions, optional
    executor : concurrent.futures.Executor, optional
        With "auto", the families are planned concurrently on it (they are independent);
        ranking and verification are unchanged.
    progress : callable, optional
        ``progress(fraction)`` during verification (and grammar tables).

    Raises
    ------
    PlanningError
        If no family (or not the one asked for) yields a strategy; says why.
    """
    opts = options or PlanOptions()
    ctx = _context(device, workspace)
    if family != "auto" and family not in _FAMILY_FUNCS:
        raise PlanningError(f"unknown family {family!r} (choose auto, {', '.join(FAMILIES)})")
    if family == "auto":
        families = [f for f in FAMILIES if f != "grammar"]
    else:
        families = [family]
    results, reasons = [], []

    def attempt(fam):
        try:
            strat = (grammar_family(part, ctx, opts, progress=progress) if fam == "grammar"
                     else _FAMILY_FUNCS[fam](part, ctx, opts))
        except (PlanningError, ValueError) as exc:
            reasons.append(str(exc))
            return None
        result = PlanResult(strat, None, list(strat.metadata.get("notes", [])))
        results.append(result)
        return result

    def check(result):
        # a candidate auto would reject stops at its first failing chunk of starts
        ver = verify(result.strategy, opts.trials, opts.seed, ctx.workspace, settle=opts.settle,
                     stop_at_failure=family == "auto", progress=progress)
        result.verification = ver
        result.strategy.metadata["verification"] = ver.to_json()
        return ver.success_rate >= 1.0

    def rank(r):
        unique = len(r.strategy.predicted.poses) == 1
        return (-unique, len(r.strategy.steps), r.strategy.total_duration)

    if family != "auto":
        result = attempt(family)
        if result is None:
            raise PlanningError("no strategy: " + "; ".join(reasons))
        if opts.verify:
            check(result)
        return result
    if executor is not None and len(families) > 1:
        jobs = [(part, ctx.device, ctx.workspace, fam, opts) for fam in families]
        for fam, strat, reason in executor.map(_family_job, jobs):
            if strat is None:
                reasons.append(reason)
            else:
                results.append(PlanResult(strat, None, list(strat.metadata.get("notes", []))))
    else:
        for fam in families:
            attempt(fam)
    # verify in order of preference and stop at the first that reaches 100 %
    best = None
    ordered = sorted(results, key=rank)
    if executor is not None and opts.verify and len(ordered) > 1:
        # the two most preferred candidates are verified side by side
        futures = [executor.submit(verify, r.strategy, opts.trials, opts.seed, ctx.workspace, None, opts.settle,
                                   None, None, True) for r in ordered[:2]]
        for r, fut in zip(ordered[:2], futures):
            r.verification = fut.result()
            r.strategy.metadata["verification"] = r.verification.to_json()
    for r in ordered:
        if r.verification is not None:
            ok = r.verification.success_rate >= 1.0
        else:
            ok = not opts.verify or check(r)
        if ok:
            best = r
            break
    if best is None:
        grammar = attempt("grammar")  # the fall-back where the ideal families cannot be realised
        if grammar is not None and (not opts.verify or check(grammar)):
            best = grammar
    if best is None:
        if not results:
            raise PlanningError("no strategy: " + "; ".join(reasons))
        best = max(results, key=lambda r: r.verification.success_rate if r.verification else 0.0)
    if opts.robustness is not None:
        best = _most_robust(best, results, opts, ctx)
    best.notes.append("auto: chose " + best.strategy.family + " among " +
                      ", ".join(f"{r.strategy.family} ({len(r.strategy.steps)} steps, "
                                f"{len(r.strategy.predicted.poses)} pose(s)"
                                + (f", verified {r.verification.success_rate:.1%}" if r.verification else "")
                                + ")" for r in results))
    for reason in reasons:
        best.notes.append("skipped: " + reason)
    best.strategy.metadata["notes"] = best.notes
    return best
