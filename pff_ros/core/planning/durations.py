"""Step durations and predicted poses by batch simulation on what the device realises.

A dense sample of arbitrary starts on the device is pushed through the steps, each step
lasting the longest settle time (plus its dwell) over the states the previous step left,
times ``1 + margin``.  The predicted poses are the clusters of the final states
(cross-checked against the analytic equilibria in the tests).
"""

from __future__ import annotations

import math

import numpy as np

from ..devices import ArrayDevice
from ..devices.duty import ripple
from ..geometry.part import Part
from ..physics.dynamics import simulate
from ..run.execution import execute
from ..run.strategy import Prediction, Step, Strategy, pose_errors
from .plan_context import DeviceContext, PlanningError, plan_tolerances


def cluster_poses(part: Part, poses, k, pos_tol, ang_tol, weights=None):
    """Representatives of poses that agree within tolerances (angles modulo 2 pi / k):
    ``[pose, centroid, count, weight]`` each (``weight``: the sum of ``weights``, by
    default the count), greedily in input order (a pose joins the first representative
    it matches, else it starts a new one)."""
    poses = np.asarray(poses, dtype=float)
    w = np.ones(len(poses)) if weights is None else np.asarray(weights, dtype=float)
    cents = part.centroid_world(poses)
    period = 2.0 * math.pi / k
    free = np.ones(len(poses), dtype=bool)
    reps = []
    while free.any():
        i = int(np.argmax(free))
        d_ang = np.abs(np.mod(poses[:, 2] - poses[i, 2] + 0.5 * period, period) - 0.5 * period)
        near = free & (np.hypot(*(cents - cents[i]).T) <= pos_tol) & (d_ang <= ang_tol)
        reps.append([poses[i].copy(), cents[i], int(near.sum()), float(w[near].sum())])
        free &= ~near
    return reps


def served_clusters(reps, share):
    """The most common representatives that together hold at least ``share`` of the
    weight, and the rest (rarer outcomes): ``(kept, rare)``."""
    order = sorted(reps, key=lambda r: -r[3])
    total = sum(r[3] for r in order)
    kept, held = [], 0.0
    for r in order:
        if kept and held >= share * total:
            break
        kept.append(r)
        held += r[3]
    return kept, order[len(kept):]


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


#: A step has done its work once the part stays within this share of the prediction
#: tolerances of the pose it settles at: its duration does not wait for a slow creep
#: inside that band (a neutral orientation drifting by micro-radians), which floating-
#: point noise in the part could stretch or shorten a hundredfold.
ARRIVAL_BAND = 0.25
#: States a later step is sized on when the previous step leaves a continuum (a squeeze
#: leaves the position along its line free): the farthest from the centre (the slowest to
#: arrive) and a random share of the rest, each weighted for the states it stands for.
LATER_STEP_STATES = 128


def _spread_subset(part, poses, weights, centre, rng):
    far = np.argsort(-np.hypot(*(part.centroid_world(poses) - centre).T))
    n_far = LATER_STEP_STATES // 4
    rest = rng.choice(far[n_far:], LATER_STEP_STATES - n_far, replace=False)
    pick = np.concatenate([far[:n_far], rest])
    w = weights[pick] * (weights.sum() / max(weights[pick].sum(), 1e-300))
    return poses[pick], w


def ready_times(trajectories, ready):
    """Per start, the time (s) from which it stays where ``ready`` says the next step
    needs it: the recorded sample after its last one that is not ready (0 when every
    sample is; inf when the last is not).  ``trajectories``: ``[t, x, y, theta]`` rows per
    start; ``ready(poses) -> bool array``."""
    out = np.empty(len(trajectories))
    for i, rows in enumerate(trajectories):
        bad = np.flatnonzero(~ready(rows[:, 1:4]))
        if not len(bad):
            out[i] = 0.0
        elif bad[-1] + 1 >= len(rows):
            out[i] = np.inf
        else:
            out[i] = rows[bad[-1] + 1, 0]
    return out


def poses_at(trajectories, t):
    """Poses ``(P, 3)`` at time ``t`` (s) on recorded ``[t, x, y, theta]`` rows: linear
    between the samples around it, the last sample after a run's end."""
    out = np.empty((len(trajectories), 3))
    for i, rows in enumerate(trajectories):
        ts = rows[:, 0]
        out[i] = [np.interp(t, ts, rows[:, j]) for j in (1, 2, 3)]
    out[:, 2] = np.mod(out[:, 2], 2.0 * math.pi)
    return out


def _step_time(fld, part, poses, ctx, opts, band, ready):
    """How long one step runs from ``poses``: per state the time it arrives (stays within
    ``band`` of where it settles), or with ``ready`` the time from which it stays ready
    for the next step; and the run's result."""
    res = simulate(fld, part, poses, None, ctx.dynamics, opts.settle, arrival_band=band,
                   record=ready is not None, workers=ctx.workers)
    if ready is None:
        return res.arrival_times, res
    return ready_times(res.trajectories, ready), res


def size_strategy(
    part, fields, family, ctx: DeviceContext, opts, notes, progress=None, first_extra=None,
    ready=None,
):
    """Realise the fields on the device, size the durations by simulation on what the
    device produces, predict the final poses by clustering, and build the Strategy.

    The first step runs from ``opts.sizing_starts`` uniformly random starts plus
    ``first_extra`` (starts just off its unstable orientations); it lasts until
    ``opts.success_share`` of the uniform starts have arrived (stay within
    ``ARRIVAL_BAND`` of the tolerances of their final pose), plus the margin.  Each later
    step starts from the states the previous one left (their clusters, jittered, or
    ``LATER_STEP_STATES`` of them where they spread along a line) and lasts until all of
    them have arrived.  ``ready`` (one entry per step, None or ``ready(poses) -> bool``)
    ends a step instead once its states lie where the next step needs them (a pendulum
    that only has to bring the part into the next squeeze's basin), and passes on where
    they are then.  ``metadata.durations.worst_case`` keeps the
    slowest sampled arrival of every step."""
    fields, realised = ctx.realise(fields)
    rng = np.random.default_rng(opts.seed + 7919)
    uniform = opts.sizing_starts
    poses = ctx.workspace.random_starts(part, uniform, rng)
    weights = np.ones(uniform)  # uniform starts count; the near-unstable extras do not
    if first_extra is not None and len(first_extra):
        poses = np.vstack([poses, first_extra])
        weights = np.concatenate([weights, np.zeros(len(first_extra))])
    durations, worst = [], []
    step_orientations = []
    k = part.symmetry_order()
    pos_tol, ang_tol = plan_tolerances(part, opts)
    band = (ARRIVAL_BAND * pos_tol, ARRIVAL_BAND * ang_tol)
    ready = ready or [None] * len(realised)
    for i, fld in enumerate(realised):
        arrive, res = _step_time(fld, part, poses, ctx, opts, band, ready[i])
        if not res.settled.all() or not np.isfinite(arrive).all():
            bad = int((~res.settled | ~np.isfinite(arrive)).sum())
            raise PlanningError(
                f"{family}: step {i + 1} does not settle from {bad} of {len(poses)} states "
                f"within {opts.settle.max_time_factor:g} characteristic times"
            )
        need = np.quantile(arrive[:uniform], opts.success_share) if i == 0 else arrive.max()
        durations.append(float(need * (1.0 + opts.duration_margin)))
        worst.append(float(arrive.max()))
        poses = res.final
        if ready[i] is not None:  # the states as the step, ended early, leaves them
            poses = poses_at(res.trajectories, durations[-1])
        if i == 0:  # the share the step serves goes on
            poses, weights = poses[arrive <= need], weights[arrive <= need]
        step_orientations.append(orientation_set(poses[:, 2], k, ang_tol))
        if i + 1 < len(realised):
            poses, weights = _next_step_states(part, poses, weights, k, pos_tol, ang_tol,
                                               ctx.centre, rng)
        if progress:
            progress((i + 1) / len(realised))
    reps, rare = served_clusters(
        cluster_poses(part, poses, k, pos_tol, ang_tol, weights), opts.success_share
    )
    finals = np.array([r[0] for r in reps])
    notes = notes + [duration_note(ctx, uniform, opts, worst[0])]
    cycles = ctx.duty_cycles(fields)
    if any(c is not None for c in cycles):
        last = cycles[-1] is not None
        strays = ripple(next(c for c in cycles if c is not None), part, finals, ctx.dynamics)
        if last:  # the part rides the last step's ripple: the prediction is known only to it
            pos_tol, ang_tol = pos_tol + strays[0], ang_tol + strays[1]
        notes.append(duty_note(cycles, strays, ctx))
    predicted = Prediction(finals, k, pos_tol, ang_tol)
    if rare:
        notes.append(rare_note(rare, weights.sum()))
    meta = {
        "notes": notes,
        "analysis": step_analysis(part, fields, ctx.workspace),
        "step_orientations": step_orientations,
        "durations": durations_json(opts.success_share, worst, uniform),
    }
    if isinstance(ctx.device, ArrayDevice):  # how its pixel grid changes the plan
        meta["notes"] = notes + [discrete_report(part, fields, durations, predicted, ctx, opts)]
    return Strategy(part, [Step(f, d) for f, d in zip(fields, durations)], ctx.name, family,
                    ctx.dynamics, predicted, meta)


def _next_step_states(part, poses, weights, k, pos_tol, ang_tol, centre, rng):
    """The states the next step starts from: the equilibria the last one left.  Where
    they collapse to a few, each of them and perturbed copies; where they spread (along a
    line), ``LATER_STEP_STATES`` of them.  Returns ``(poses, weights)``."""
    reps = cluster_poses(part, poses, k, 0.1 * pos_tol, 0.1 * ang_tol, weights)
    if len(reps) * 5 <= len(poses):
        rep = np.array([r[0] for r in reps])
        jitter = np.array([[0, 0, 0], [0, 0, 1], [0, 0, -1], [1, 0, 0], [0, 1, 0]], dtype=float)
        jitter *= np.array([0.5 * pos_tol, 0.5 * pos_tol, 0.5 * ang_tol])
        return ((rep[:, None, :] + jitter[None]).reshape(-1, 3),
                np.repeat([r[3] / len(jitter) for r in reps], len(jitter)))
    if len(poses) > LATER_STEP_STATES:
        return _spread_subset(part, poses, weights, centre, rng)
    return poses, weights


def duty_note(cycles, strays, ctx):
    """What the duty-cycled steps are and how far (``strays``: m, rad) the part strays
    within a period of the first of them."""
    steps = [i + 1 for i, c in enumerate(cycles) if c is not None]
    c = next(c for c in cycles if c is not None)
    ripple_m, ripple_rad = strays
    return (
        f"step(s) {', '.join(map(str, steps))} cycle {ctx.name}'s binary actuators for "
        f"magnitude: {c.n_frames} frames at {1 / c.frame_s:g} Hz (period {c.period_s:.3g} s), "
        "sized on their time average and verified frame by frame; at the predicted pose "
        f"the part strays {ripple_m * 1e6:.1f} um and {math.degrees(ripple_rad):.2f} deg "
        "within a period"
        + (" (added to the prediction tolerance)" if cycles[-1] is not None else "")
    )


def rare_note(rare, total):
    """A note on the sampled starts that end at none of the predicted poses."""
    share = sum(r[3] for r in rare) / total
    where = "; ".join(
        f"x {r[1][0] * 1e3:+.3f} mm, y {r[1][1] * 1e3:+.3f} mm, theta "
        f"{math.degrees(r[0][2]) % 360:.1f} deg" for r in rare[:3]
    )
    return (
        f"{share:.2%} of the sampled starts end at none of the predicted poses ({where}"
        f"{'; ...' if len(rare) > 3 else ''}): rarer than 1 - success_share, they are left "
        "out of the prediction"
    )


def duration_note(ctx, sample, opts, first_worst, how="free-part simulation", extra=""):
    """What a strategy's durations mean: simulated seconds at the profile's nominal
    mobilities, how to calibrate them, and how they were sized."""
    return (
        f"durations: simulated time at {ctx.name}'s nominal mobilities (profile dynamics; "
        f"scale by nominal / measured mobility to calibrate); {how} of {sample} uniformly "
        f"random starts, sized for {opts.success_share:.1%} of them{extra}, plus "
        f"{opts.duration_margin:.0%}; the slowest sampled start needs {first_worst:.3g} s "
        "in step 1"
    )


def durations_json(share, worst, sample):
    """``metadata.durations`` of a strategy (see msg_docs/strategy.md)."""
    return {"success_share": share, "worst_case": [float(w) for w in worst],
            "sample": sample, "unit": "s of simulated time"}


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
    from ..analysis.analysis import analyse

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
