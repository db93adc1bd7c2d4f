"""Step durations and predicted poses by batch simulation on what the device realises.

A dense sample of arbitrary starts on the device is pushed through the steps, each step
lasting the longest settle time (plus its dwell) over the states the previous step left,
times ``1 + margin``.  The predicted poses are the clusters of the final states
(cross-checked against the analytic equilibria in the tests).
"""

from __future__ import annotations

import math

import numpy as np

from .dynamics import simulate
from .execution import execute
from .part import Part
from .plan_context import DeviceContext, PlanningError, plan_tolerances
from .strategy import Prediction, Step, Strategy, pose_errors


def cluster_poses(part: Part, poses, k, pos_tol, ang_tol):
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


def near_unstable_starts(part, workspace, thetas, offset=2e-3):
    """Starts within ``offset`` rad of each given (unstable) orientation, at the device
    centre and at a far corner: the slowest starts of a step, which a random sample
    rarely contains."""
    r = part.mass.radius
    spots = np.array([workspace.centre, [workspace.xmax - r, workspace.ymax - r]])
    th = np.concatenate([np.asarray(thetas) - offset, np.asarray(thetas) + offset])
    c = np.repeat(spots, len(th), axis=0)
    return part.pose_from_centroid(c, np.tile(th, len(spots)))


def unstable_orientations(func, first_angle, period):
    """Absolute unstable orientations of a first step over the full circle."""
    base = first_angle + np.asarray(func.unstable)
    copies = int(round(2.0 * math.pi / period))
    return np.mod((base[:, None] + period * np.arange(copies)[None, :]).ravel(), 2.0 * math.pi)


def size_strategy(
    part, fields, family, ctx: DeviceContext, opts, notes, progress=None, first_extra=None
):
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
    pos_tol, ang_tol = plan_tolerances(part, opts)
    for i, fld in enumerate(realised):
        res = simulate(fld, part, poses, None, ctx.dynamics, opts.settle)
        if not res.settled.all():
            bad = int((~res.settled).sum())
            raise PlanningError(
                f"{family}: step {i + 1} does not settle from {bad} of {len(poses)} states "
                f"within {opts.settle.max_time_factor:g} characteristic times"
            )
        durations.append(float(np.nanmax(res.settle_times) * (1.0 + opts.duration_margin)))
        poses = res.final
        step_orientations.append(orientation_set(poses[:, 2], k, ang_tol))
        if i + 1 < len(realised):
            # the states a step leaves: its equilibria.  Where they collapse to a few, the
            # next step starts from each of them and from perturbed copies
            reps = cluster_poses(part, poses, k, 0.1 * pos_tol, 0.1 * ang_tol)
            if len(reps) * 5 <= len(poses):
                rep = np.array([r[0] for r in reps])
                jitter = np.array(
                    [[0, 0, 0], [0, 0, 1], [0, 0, -1], [1, 0, 0], [0, 1, 0]], dtype=float
                )
                jitter *= np.array([0.5 * pos_tol, 0.5 * pos_tol, 0.5 * ang_tol])
                poses = (rep[:, None, :] + jitter[None]).reshape(-1, 3)
        if progress:
            progress((i + 1) / len(realised))
    reps = cluster_poses(part, poses, k, pos_tol, ang_tol)
    predicted = Prediction(np.array([r[0] for r in reps]), k, pos_tol, ang_tol)
    meta = {
        "notes": notes,
        "analysis": step_analysis(part, fields, ctx.workspace),
        "step_orientations": step_orientations,
    }
    if ctx.device.kind == "array":
        meta["notes"] = notes + [discrete_report(part, fields, durations, predicted, ctx, opts)]
    return Strategy(
        part,
        [Step(f, d) for f, d in zip(fields, durations)],
        ctx.name,
        family,
        ctx.dynamics,
        predicted,
        meta,
    )


def orientation_set(thetas, k, tol):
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
            rep["notes"].append(
                f"step {i + 1} has no potential: every state the previous step leaves was "
                "simulated to settle, so the part stays out of the bad limit set"
            )
        out.append(rep)
    return out


def discrete_report(part, fields, durations, predicted, ctx, opts):
    """Where the continuous model (density assumption, §3.3) and the realised grid disagree."""
    strat = Strategy(
        part, [Step(f, d) for f, d in zip(fields, durations)], "ideal", "check", ctx.dynamics
    )
    rng = np.random.default_rng(opts.seed + 31)
    starts = ctx.workspace.random_starts(part, 16, rng)
    final, _ = execute(strat, starts, settle=opts.settle)
    dpos, dang = pose_errors(part, final, predicted)
    width = 2 * part.mass.radius / float(ctx.device.pitch.max())
    return (
        f"continuous model vs realised grid ({width:.1f} pixels across the part): final poses "
        "differ by up to "
        f"{dpos.max() * 1e3:.4f} mm and {math.degrees(dang.max()):.3f} deg"
    )


def predict_poses(part, strategy, ctx, opts):
    """Predicted poses of a strategy with fixed durations: clusters of the final states
    of the dense duration sample."""
    rng = np.random.default_rng(opts.seed + 7919)
    final, _ = execute(
        strategy, ctx.workspace.random_starts(part, opts.duration_samples, rng), settle=opts.settle
    )
    k = part.symmetry_order()
    pos_tol, ang_tol = plan_tolerances(part, opts)
    return Prediction(
        np.array([r[0] for r in cluster_poses(part, final, k, pos_tol, ang_tol)]),
        k,
        pos_tol,
        ang_tol,
    )
