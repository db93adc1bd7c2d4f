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

from .dynamics import Dynamics, SettleRule, characteristic_time, simulate
from .equilibria import (radial_squeeze_analysis, squeeze_analysis, symmetry_period, elliptic_equilibria)
from .fields import Constant, Elliptic, Field, Radial, Squeeze
from .goldberg import plan_orienting
from .part import Part
from .strategy import Prediction, Step, Strategy, execute, pose_errors

FAMILIES = ("squeeze", "radial", "elliptic", "ufo")


class PlanningError(ValueError):
    """A family cannot produce a strategy for this part (the message says why)."""


@dataclass(frozen=True)
class Workspace:
    """The device's active area (m): part centroids start inside it, shrunk by r_P."""

    xmin: float = -0.01
    ymin: float = -0.01
    xmax: float = 0.01
    ymax: float = 0.01

    @property
    def centre(self):
        return np.array([0.5 * (self.xmin + self.xmax), 0.5 * (self.ymin + self.ymax)])

    def random_starts(self, part: Part, n, rng):
        """``n`` body-origin poses with the whole part on the device, any orientation."""
        r = part.mass.radius
        lo = np.array([self.xmin + r, self.ymin + r])
        hi = np.array([self.xmax - r, self.ymax - r])
        if np.any(hi <= lo):
            raise PlanningError(f"part {part.name!r} (radius {r * 1e3:.2f} mm) does not fit on the device")
        c = lo + (hi - lo) * rng.random((n, 2))
        th = rng.uniform(0.0, 2.0 * math.pi, n)
        return part.pose_from_centroid(c, th)


IDEAL_WORKSPACE = Workspace()


@dataclass
class PlanOptions:
    """Planner settings.

    Attributes
    ----------
    delta : float
        Squeeze (or G) weight relative to the unit radial field, R + delta S.
    duration_margin : float
        Each duration is (longest settle time + dwell) * (1 + margin).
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
    duration_samples: int = 48
    position_tol: float | None = None
    angle_tol: float | None = None
    verify: bool = True
    trials: int = 200
    seed: int = 0
    dynamics: Dynamics = dc_field(default_factory=Dynamics)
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


def _finish(part, fields, family, device, workspace, opts, notes, progress=None, first_extra=None):
    """Durations by simulation, predicted poses by clustering, a Strategy."""
    rng = np.random.default_rng(opts.seed + 7919)
    poses = workspace.random_starts(part, opts.duration_samples, rng)
    if first_extra is not None and len(first_extra):
        poses = np.vstack([poses, first_extra])
    durations = []
    k = part.symmetry_order()
    pos_tol, ang_tol = _tolerances(part, opts)
    for i, fld in enumerate(fields):
        res = simulate(fld, part, poses, None, opts.dynamics, opts.settle)
        if not res.settled.all():
            bad = int((~res.settled).sum())
            raise PlanningError(f"{family}: step {i + 1} does not settle from {bad} of {len(poses)} states "
                                f"within {opts.settle.max_time_factor:g} characteristic times")
        tau = characteristic_time(fld, part, opts.dynamics)
        dwell = opts.settle.dwell if opts.settle.dwell is not None else 2.0 * tau
        durations.append(float((np.nanmax(res.settle_times) + dwell) * (1.0 + opts.duration_margin)))
        poses = res.final
        if i + 1 < len(fields):
            # the states a step leaves: its equilibria.  Where they collapse to a few, the
            # next step starts from each of them and from perturbed copies
            reps = _cluster(part, poses, k, 0.1 * pos_tol, 0.1 * ang_tol)
            if len(reps) * 5 <= len(poses):
                rep = np.array([r[0] for r in reps])
                jitter = np.array([[0, 0, 0], [0, 0, 1], [0, 0, -1], [1, 0, 0], [0, 1, 0]], dtype=float)
                jitter *= np.array([0.5 * pos_tol, 0.5 * pos_tol, 0.5 * ang_tol])
                poses = (rep[:, None, :] + jitter[None]).reshape(-1, 3)
        if progress:
            progress((i + 1) / len(fields))
    reps = _cluster(part, poses, k, pos_tol, ang_tol)
    predicted = Prediction(np.array([r[0] for r in reps]), k, pos_tol, ang_tol)
    strategy = Strategy(part, [Step(f, d) for f, d in zip(fields, durations)], device, family,
                        opts.dynamics, predicted, {"notes": notes})
    return strategy


# ------------------------------------------------------------------ families
def squeeze_family(part: Part, workspace=IDEAL_WORKSPACE, opts=PlanOptions(), device="ideal"):
    """Goldberg's plan on the field squeeze function (2Phase), plus the orthogonal squeeze
    of §6.2 footnote 6 so that the position is unique too."""
    analysis = squeeze_analysis(part)
    if analysis.neutral:
        raise PlanningError("squeeze: the part has no isolated orientation equilibria in a squeeze (neutral)")
    period, k = symmetry_period(part)
    func = analysis.function.reduced(period)
    plan = plan_orienting(func)
    c = workspace.centre
    fields = [Squeeze(a, tuple(c)) for a in plan.angles]
    extra = near_unstable_starts(part, workspace, _unstable_orientations(func, plan.angles[0], period))
    fields.append(Squeeze(plan.angles[-1] + 0.5 * math.pi, tuple(c)))
    notes = [f"Goldberg plan of {len(plan.angles)} squeeze(s) on a squeeze function with {analysis.function.n} "
             f"stable orientations per pi; orientation known modulo {math.degrees(period):.1f} deg",
             "orthogonal squeeze appended: position unique (footnote 6)"]
    return _finish(part, fields, "squeeze", device, workspace, opts, notes, first_extra=extra)


def _pendulum_field(part, centre, delta, direction=(1.0, 0.0)):
    return Radial(tuple(centre)) + Constant(tuple(delta * np.asarray(direction, dtype=float)))


def pendulum_weight(part: Part, pivot, stiffness, delta, dynamics=Dynamics(), max_time_factor=3000.0):
    """Weight of G in the gravity-like step R + delta_G G, or ``(None, reason)``.

    R + delta_G G is in equilibrium where the line from the centroid to the field centre
    is parallel to G.  For small delta_G the pivot stays at the centre and the part hangs
    like a pendulum of arm rho = |p_c - v|: one stable orientation.  The push of G moves
    the pivot by up to delta_G A / stiffness, and across the arm by as much when the
    stiffness is anisotropic, so delta_G <= rho * stiffness / (2 A) keeps that shift
    under half the arm and the pendulum unique.  Its time constant is about
    J / (mr delta_G A rho); slower than ``max_time_factor`` characteristic times is
    refused.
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
                      f"delta_G <= {weight:.2g} and would take about {t_rot:.0f} s per e-fold")
    return weight, f"delta_G = {weight:.3g}, pendulum time constant about {t_rot:.1f} s"


def radial_family(part: Part, workspace=IDEAL_WORKSPACE, opts=PlanOptions(), device="ideal", morph=False):
    """(R + delta S_1) * ... * (R + delta S_k) * R (§6.1).  R + delta S is symmetric under
    a half turn about the centre, so without 2-fold part symmetry two poses remain; a
    gravity-like step R + delta G (its pendulum equilibrium is unique when the pivot is off
    the centroid) then picks one, and a last R centres the pivot."""
    from .fields import Morph

    analysis = radial_squeeze_analysis(part)
    if analysis.neutral:
        raise PlanningError("radial: the part is neutral in R + delta S (no isolated orientations)")
    period, k = symmetry_period(part)
    func = analysis.function.reduced(period)
    plan = plan_orienting(func)
    c = workspace.centre
    d = opts.delta
    extra = near_unstable_starts(part, workspace, _unstable_orientations(func, plan.angles[0], period))
    steps = [Radial(tuple(c)) + d * Squeeze(a, tuple(c)) for a in plan.angles]
    eps = analysis.pivot_bound(d)
    notes = [f"Goldberg plan of {len(plan.angles)} R + {d:g} S step(s); pivot at body point "
             f"{np.round(analysis.pivot * 1e3, 4).tolist()} mm, kept within {eps * 1e3:.4f} mm of the centre "
             f"(delta * A / stiffness)"]
    offset = np.linalg.norm(analysis.pivot - part.mass.centroid)
    if k % 2 == 1:
        dg, why = pendulum_weight(part, analysis.pivot, analysis.stiffness, d, opts.dynamics)
        if dg is None:
            notes.append(f"no 2-fold symmetry, but {why}: the half-turn ambiguity remains (two predicted poses)")
        else:
            # aim G across the pivot->centroid arm of the predicted orientation, so that
            # both half-turn candidates start a quarter turn from the stable pendulum pose
            th = plan.final_theta
            arm = analysis.pivot - part.mass.centroid
            world_arm = np.array([math.cos(th) * arm[0] - math.sin(th) * arm[1],
                                  math.sin(th) * arm[0] + math.cos(th) * arm[1]])
            direction = np.array([-world_arm[1], world_arm[0]]) / np.linalg.norm(world_arm)
            steps.append(_pendulum_field(part, c, dg, direction))
            notes.append(f"R + delta_G G appended: the pivot is {offset * 1e3:.3f} mm off the centroid, so the "
                         f"gravity-like step has one stable orientation and removes the half-turn ambiguity ({why})")
    steps.append(Radial(tuple(c)))
    strategy = _finish(part, steps, "radial", device, workspace, opts, notes, first_extra=extra)
    if not morph:
        return strategy
    # (R + d S_1) ~> ... ~> (R + d S_k) ~> R: each step morphs into the next, same durations
    morphed = [Step(Morph(a.field, b.field), a.duration) for a, b in zip(strategy.steps, strategy.steps[1:])]
    morphed.append(strategy.steps[-1])
    strategy.steps = morphed
    strategy.family = "radial_morph"
    notes.append("morph variant: each step morphs continuously into the next")
    strategy.predicted = _predict(part, strategy, workspace, opts)
    return strategy


def _predict(part, strategy, workspace, opts):
    """Predicted poses of a strategy with fixed durations: clusters of the final states
    of the dense duration sample."""
    rng = np.random.default_rng(opts.seed + 7919)
    final, _ = execute(strategy, workspace.random_starts(part, opts.duration_samples, rng), settle=opts.settle)
    k = part.symmetry_order()
    pos_tol, ang_tol = _tolerances(part, opts)
    return Prediction(np.array([r[0] for r in _cluster(part, final, k, pos_tol, ang_tol)]), k, pos_tol, ang_tol)


def elliptic_family(part: Part, workspace=IDEAL_WORKSPACE, opts=PlanOptions(), device="ideal"):
    """One elliptic step aligns the principal axes (theta and theta + pi); a 2-fold
    symmetric part is then uniquely posed.  Otherwise a gravity-like step R + delta G
    first puts the part in its unique pendulum pose, from which the elliptic step is
    deterministic."""
    r = part.mass.radius
    gains = (1.0 / r, 2.0 / r)
    eqs, neutral = elliptic_equilibria(part, gains)
    if neutral:
        raise PlanningError("elliptic: the part's second moments are isotropic, an elliptic field cannot "
                            "orient it")
    period, k = symmetry_period(part)
    c = workspace.centre
    fields = [Elliptic(tuple(c), gains, 0.0)]
    notes = ["elliptic field aligns the principal axes with the field axes"]
    if k % 2 == 1:
        from .equilibria import pivot_point
        pivot, stiffness = pivot_point(part)
        dg, why = pendulum_weight(part, pivot, stiffness, opts.delta, opts.dynamics)
        if dg is None:
            raise PlanningError(f"elliptic: no 2-fold symmetry, and a gravity-like step cannot fix the half turn: {why}")
        fields.insert(0, _pendulum_field(part, c, dg))
        notes.append(f"no 2-fold symmetry: R + delta_G G first fixes the half turn ({why})")
    else:
        notes.append(f"{k}-fold symmetry makes the elliptic equilibrium unique")
    return _finish(part, fields, "elliptic", device, workspace, opts, notes)


def ufo_equilibria(part: Part, delta=0.1, direction=(1.0, 0.0), samples=96, seed=0,
                   dynamics=Dynamics(), settle=SettleRule(rtol=2e-3, max_time_factor=2000.0), centre=(0.0, 0.0),
                   position_tol=None, angle_tol=0.02):
    """Distinct stable equilibria of the universal feeder-orienter R + delta G, found by
    batch simulation from a dense set of starts (§7; the paper conjectures one); final
    poses within ``position_tol`` (default 2% of r_P) and ``angle_tol`` count as one.
    Returns a list of ``(pose, count)``."""
    field = _pendulum_field(part, centre, delta, direction)
    rng = np.random.default_rng(seed)
    ws = Workspace(centre[0] - 4 * part.mass.radius, centre[1] - 4 * part.mass.radius,
                   centre[0] + 4 * part.mass.radius, centre[1] + 4 * part.mass.radius)
    starts = ws.random_starts(part, samples, rng)
    res = simulate(field, part, starts, None, dynamics, settle)
    pos_tol = position_tol if position_tol is not None else 0.02 * part.mass.radius
    reps = _cluster(part, res.final[res.settled], part.symmetry_order(), pos_tol, angle_tol)
    return [(r[0], r[2]) for r in reps]


def ufo_family(part: Part, workspace=IDEAL_WORKSPACE, opts=PlanOptions(), device="ideal"):
    """One field, R + delta G: unique pose where its equilibrium is unique."""
    pos_tol, ang_tol = _tolerances(part, opts)
    eqs = ufo_equilibria(part, opts.delta, dynamics=opts.dynamics, settle=opts.settle, seed=opts.seed,
                         centre=tuple(workspace.centre), position_tol=pos_tol, angle_tol=ang_tol)
    notes = [f"R + {opts.delta:g} G has {len(eqs)} distinct stable equilibri{'um' if len(eqs) == 1 else 'a'} "
             "(batch simulation from 96 starts)"]
    if len(eqs) != 1:
        raise PlanningError(f"ufo: R + delta G has {len(eqs)} distinct equilibria for this part, not one")
    return _finish(part, [_pendulum_field(part, workspace.centre, opts.delta)], "ufo", device, workspace,
                   opts, notes)


_FAMILY_FUNCS = {"squeeze": squeeze_family, "radial": radial_family, "elliptic": elliptic_family,
                 "ufo": ufo_family}


# ------------------------------------------------------------------ verification
def verify(strategy: Strategy, trials=200, seed=0, workspace=IDEAL_WORKSPACE, fields=None,
           settle=SettleRule(rtol=2e-3, max_time_factor=2000.0), progress=None) -> Verification:
    """Batch-simulate ``trials`` random starts (positions over the device, all
    orientations) through the strategy; success means the final pose is within the
    predicted tolerances of a predicted pose, up to symmetry."""
    if strategy.predicted is None:
        raise ValueError("verify: the strategy has no prediction to check against")
    rng = np.random.default_rng(seed)
    starts = workspace.random_starts(strategy.part, trials, rng)
    final, _ = execute(strategy, starts, fields=fields, settle=settle, progress=progress)
    dpos, dang = pose_errors(strategy.part, final, strategy.predicted)
    ok = (dpos <= strategy.predicted.position_tol) & (dang <= strategy.predicted.angle_tol)
    return Verification(trials, int(ok.sum()), float(dpos.max()), float(dang.max()), seed)


# ------------------------------------------------------------------ front door
def plan(part: Part, device="ideal", family="auto", workspace=None, options=None) -> PlanResult:
    """Plan a sensorless strategy that brings ``part`` from any start to one known pose.

    Parameters
    ----------
    part : Part
    device : str
        Device the strategy is for (the ideal device realises any field).
    family : {"auto", "squeeze", "radial", "elliptic", "ufo"}
        "auto" plans every family and returns the shortest verified strategy.
    workspace : Workspace, optional
    options : PlanOptions, optional

    Raises
    ------
    PlanningError
        If no family (or not the one asked for) yields a strategy; says why.
    """
    opts = options or PlanOptions()
    ws = workspace or IDEAL_WORKSPACE
    if family != "auto" and family not in _FAMILY_FUNCS:
        raise PlanningError(f"unknown family {family!r} (choose auto, {', '.join(FAMILIES)})")
    families = FAMILIES if family == "auto" else (family,)
    results, reasons = [], []
    for fam in families:
        try:
            strat = _FAMILY_FUNCS[fam](part, ws, opts, device)
        except PlanningError as exc:
            reasons.append(str(exc))
            continue
        ver = verify(strat, opts.trials, opts.seed, ws, settle=opts.settle) if opts.verify else None
        if ver is not None:
            strat.metadata["verification"] = ver.to_json()
        results.append(PlanResult(strat, ver, list(strat.metadata.get("notes", []))))
    if not results:
        raise PlanningError("no strategy: " + "; ".join(reasons))
    if family != "auto":
        return results[0]

    def rank(r):
        rate = r.verification.success_rate if r.verification else 0.0
        return (-(rate >= 1.0), len(r.strategy.steps), r.strategy.total_duration)

    best = min(results, key=rank)
    best.notes.append("auto: chose " + best.strategy.family + " among " +
                      ", ".join(f"{r.strategy.family} ({len(r.strategy.steps)} steps, "
                                f"{(r.verification.success_rate if r.verification else float('nan')):.0%})"
                                for r in results))
    for reason in reasons:
        best.notes.append("skipped: " + reason)
    return best
