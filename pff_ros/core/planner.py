"""The planner's front door: :func:`plan` tries the families a device can realise, sizes
and verifies them, and returns the shortest verified strategy (or says why there is
none).  The families live in :mod:`.families`, durations and predictions in
:mod:`.durations`, verification in :mod:`.verification`."""

from __future__ import annotations

from concurrent.futures import Future
from dataclasses import dataclass, replace
from dataclasses import field as dc_field

from .families import FAMILY_FUNCTIONS
from .part import Part
from .plan_context import (
    AUTO_FAMILIES,
    FAMILIES,
    DeviceContext,
    PlanningError,
    PlanOptions,
    device_context,
)
from .strategy import Strategy
from .verification import Verification, verify

#: Families whose fields are symmetric under the half turn (squeezes, radial fields,
#: elliptic fields): they cannot leave one pose for a part without 2-fold symmetry.
HALF_TURN_FAMILIES = ("squeeze", "radial", "elliptic")


def _family_phases(part, ctx, families, auto):
    """``auto``'s order: ``(first, second, why)`` - the families planned first, those
    planned only when none of the first leaves one pose, and why they were not.

    Pushes are sized and verified with contacts, the costliest; on a device with walls
    they come first only for a part of odd symmetry order, which the half-turn-symmetric
    families cannot bring to one pose; otherwise last.  On a device that plays the
    magnitude families (radial, elliptic, UFO) as duty cycles, those come last too: a
    binary grid's ripple and rounding seldom beat the fields it commands exactly."""
    from .pushing import has_walls

    if not auto:
        return list(families), [], ""
    late = set(DUTY_FAMILIES) if ctx.device.duty_cycle_frames else set()
    if "push" in families and has_walls(ctx.device) and part.symmetry_order() % 2 == 1:
        first = [f for f in families if f not in HALF_TURN_FAMILIES and f not in late]
        return first, [f for f in families if f not in first], (
            f"its fields are symmetric under the half turn, and {part.name} has no 2-fold "
            "symmetry: the push plan leaves one pose")
    late.add("push")
    first = [f for f in families if f not in late]
    return first, [f for f in families if f in late], "another family leaves one pose"

__all__ = ["FAMILIES", "PlanOptions", "PlanResult", "PlanningError", "plan"]


@dataclass
class PlanResult:
    strategy: Strategy
    verification: Verification | None
    notes: list = dc_field(default_factory=list)


def _most_robust(best, results, opts, ctx):
    """Among verified strategies as short as ``best``, the one with the highest Monte Carlo
    success under ``opts.robustness``; then lengthened to ``opts.target_success``."""
    from .robustness import harden, monte_carlo

    dev = None if ctx.device.realises_any_field else ctx.device
    same = [
        r
        for r in results
        if len(r.strategy.steps) == len(best.strategy.steps)
        and (r.verification is None or r.verification.success_rate >= 1.0)
    ]
    scored = [
        (monte_carlo(r.strategy, opts.robustness, opts.robustness_runs, 20, opts.seed, dev), r)
        for r in same
    ]
    report, chosen = max(scored, key=lambda x: x[0].success_probability)
    chosen.notes.append(
        "robustness: "
        + ", ".join(f"{r.strategy.family} {rep.success_probability:.3f}" for rep, r in scored)
    )
    if opts.target_success is not None and report.success_probability < opts.target_success:
        hardened, report = harden(
            chosen.strategy,
            opts.robustness,
            opts.target_success,
            opts.robustness_runs,
            20,
            opts.seed,
            dev,
        )
        chosen.notes.append(
            f"durations lengthened to reach {report.success_probability:.3f} "
            f"(target {opts.target_success:g})"
        )
        chosen.strategy = hardened
    chosen.strategy.metadata["robustness"] = report.to_json()
    return chosen


class _InlineExecutor:
    """The executor :func:`plan` uses when none is given: ``map`` runs in order in this
    process, and ``submit`` runs a job only when its result is first asked for, so a
    candidate that is never needed is never verified."""

    class _Lazy:
        def __init__(self, fn, args, kwargs):
            self.fn, self.args, self.kwargs = fn, args, kwargs
            self.future = None

        def result(self):
            if self.future is None:
                self.future = Future()
                try:
                    self.future.set_result(self.fn(*self.args, **self.kwargs))
                except Exception as exc:  # noqa: BLE001 - re-raised by result(), as a real future does
                    self.future.set_exception(exc)
            return self.future.result()

    def submit(self, fn, *args, **kwargs):
        return self._Lazy(fn, args, kwargs)

    @staticmethod
    def map(fn, iterable):
        return map(fn, iterable)


def _plan_batch(part, ctx, opts, progress):
    """``family: batch``: the trap array and the single-part strategy in every cell,
    checked by one seeded drop of as many parts as fit (at most 8) with contacts."""
    from .batch import plan_batch, run_batch

    bp = plan_batch(part, ctx.device, opts, progress=progress, capacity="cached")
    notes = list(bp.notes)
    if opts.verify:
        n = max(1, min(bp.capacity or bp.cells, 8))
        out = run_batch(bp, n, seed=opts.seed)
        bp.strategy.metadata["verification"] = {
            "drops": 1,
            "parts": n,
            "oriented": int(out.oriented.sum()),
            "jammed": int(out.jammed.sum()),
            "between_cells": int(out.between.sum()),
            "max_overlap": out.max_overlap,
            "seed": opts.seed,
        }
        notes.append(f"verification: one seeded drop of {n} parts: {out.summary()}")
    bp.strategy.metadata["notes"] = notes
    return PlanResult(bp.strategy, None, notes)


def _plan_partial(part, ctx, family, opts, progress):
    """A one-axis (row- or column-controlled) device: the best partial-pose strategy
    (:mod:`.partial`), verified, with each reachable pose's share."""
    from .partial import plan_partial, reachable

    split = 0.5 if opts.verify else 1.0  # the transition table first, then verification
    strategy = plan_partial(part, ctx, opts, family, opts.goal, _phase(progress, 0.0, split))
    notes = list(strategy.metadata["notes"])
    result = PlanResult(strategy, None, notes)
    if opts.verify:
        ver = verify(strategy, opts.trials, opts.seed, ctx.workspace, settle=opts.settle,
                     progress=_phase(progress, split, 1.0 - split))
        _verified(result, ver)
        strategy.metadata["reachable"] = reachable(strategy, ver)
    return result


def _phase(progress, start, share):
    """``progress`` for one phase of the work: its fractions land in
    ``[start, start + share]`` of the whole (None without a progress callback)."""
    if progress is None:
        return None
    return lambda fraction: progress(start + share * fraction)


#: Sizing sample of each family while ``auto`` screens them (the ones it verifies are
#: then sized on ``PlanOptions.sizing_starts``).
SCREENING_STARTS = 64
#: Families sized on the full sample from the start: a push plan's cost is its later steps
#: and its prediction run, which the screening sample would not make cheaper.
UNSCREENED = ("push",)
#: Families whose fields need magnitude control: duty cycles on binary pixel arrays.
DUTY_FAMILIES = ("radial", "elliptic", "ufo")


def _family_job(job):
    """One family, for an executor: ``(family, strategy or None, reason or None)``."""
    part, device, workspace, fam, opts, progress = job
    kwargs = {"progress": progress} if fam == "grammar" and progress is not None else {}
    try:
        return (
            fam,
            FAMILY_FUNCTIONS[fam](part, DeviceContext(device, workspace), opts, **kwargs),
            None,
        )
    except (PlanningError, ValueError) as exc:
        return fam, None, str(exc)


def _verified(result, verification):
    result.verification = verification
    result.strategy.metadata["verification"] = verification.to_json()
    return verification.success_rate >= 1.0


def _rank(result):
    """Fewest predicted poses (one pose first; two before twelve), then fewest steps,
    then the shortest execution."""
    s = result.strategy
    return (len(s.predicted.poses), len(s.steps), s.total_duration)


#: Most vertices of a part the planner takes.  Sizing and verification simulate the part
#: from thousands of starts on the realised grid, in time that grows with its vertices: a
#: 500-vertex star plans with verification in about 2 minutes on microcilia, within the
#: planner node's default plan_timeout (300 s); 1,000 vertices took over 200 s before
#: verification and 10,000 over half an hour.  Analysis (``pff orient``, ``equilibria``)
#: takes parts of up to ``Part``'s 10,000 vertices.
MAX_PLAN_VERTICES = 500


def vertex_refusal(part: Part):
    """Why the planner refuses ``part`` for its vertex count (None when it does not)."""
    if part.n_vertices <= MAX_PLAN_VERTICES:
        return None
    return (
        f"part {part.name} has {part.n_vertices:,} vertices; the planner takes parts of at "
        f"most {MAX_PLAN_VERTICES:,} (it simulates the part from thousands of starts, in time "
        "that grows with its vertices): simplify the outline, e.g. shapely's simplify to a "
        "fraction of a pixel"
    )


def plan(
    part: Part,
    *,
    device="ideal",
    family="auto",
    workspace=None,
    options=None,
    executor=None,
    progress=None,
) -> PlanResult:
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
        Where the families are planned and the two preferred candidates verified
        (concurrently on a pool); without one, in this process, in order.  The result is
        the same either way.
    progress : callable, optional
        ``progress(fraction)`` during the work done in this process (verification,
        grammar tables).

    Raises
    ------
    PlanningError
        If no family (or not the one asked for) yields a strategy; says why.
    """
    opts = options or PlanOptions()
    ctx = device_context(device, workspace)
    if family != "auto" and family not in FAMILIES:
        raise PlanningError(f"unknown family {family!r} (choose auto, {', '.join(FAMILIES)})")
    from .partial import cannot_fix_reason, check_goal, partial_device

    check_goal(opts.goal)
    too_big = ctx.workspace.fit_refusal(part, ctx.name) or vertex_refusal(part)
    if too_big:
        raise PlanningError(too_big)
    if family == "batch":
        return _plan_batch(part, ctx, opts, progress)
    if partial_device(ctx.device):
        allowed = ("auto", "grammar") if ctx.device.vocabulary else (
            "auto", "squeeze", "grammar")
        if family in allowed:
            return _plan_partial(part, ctx, family, opts, progress)
        raise PlanningError(
            f"{family}: not realisable on {ctx.name}; {cannot_fix_reason(ctx.device)}. "
            f"Use --family {' or '.join(allowed[1:])} or auto for the best partial pose"
        )
    auto = family == "auto"
    pool = executor if executor is not None else _InlineExecutor()
    here = progress if executor is None else None  # callbacks do not cross processes
    families = list(AUTO_FAMILIES) if auto else [family]
    results, reasons = [], []
    # progress: the families are the first half (a step as each one is done), the
    # verification the second
    split = 0.5 if opts.verify else 1.0
    verifying = _phase(progress, split, 1.0 - split)

    def check(result, stop_at_failure):
        return _verified(
            result,
            verify(
                result.strategy,
                opts.trials,
                opts.seed,
                ctx.workspace,
                settle=opts.settle,
                stop_at_failure=stop_at_failure,
                progress=verifying,
            ),
        )

    first, second, why_not = _family_phases(part, ctx, families, auto)
    done = 0
    # several families: each is screened on a small sizing sample, and only those that
    # get verified (or returned) are sized on the full one
    screen = auto and opts.sizing_starts > SCREENING_STARTS
    screening = replace(opts, sizing_starts=SCREENING_STARTS) if screen else opts

    def full_size(result):
        """Size a screened result on the full sample (the same family's plan again);
        False when that fails."""
        if not screen or result.strategy.metadata.get("durations", {}).get(
                "sample", opts.sizing_starts) >= opts.sizing_starts:
            return True
        fam, strat, reason = _family_job(
            (part, ctx.device, ctx.workspace, result.strategy.family, opts, here))
        if strat is None:
            reasons.append(f"{fam}: {reason}")
            results[:] = [r for r in results if r is not result]
            return False
        result.strategy, result.notes = strat, list(strat.metadata.get("notes", []))
        return True

    def plan_families(names):
        nonlocal done
        for fam, strat, reason in pool.map(
            _family_job, [(part, ctx.device, ctx.workspace, fam,
                           opts if fam in UNSCREENED or len(names) == 1 else screening, here)
                          for fam in names]
        ):
            if strat is None:
                reasons.append(reason)
            else:
                results.append(PlanResult(strat, None, list(strat.metadata.get("notes", []))))
            done += 1
            if progress is not None:
                progress(split * done / len(families))

    def one_pose_verified():
        """A first-phase strategy that leaves one pose and verifies (in rank order)."""
        unique = sorted((r for r in results if len(r.strategy.predicted.poses) == 1), key=_rank)
        return any(full_size(r) and (not opts.verify or check(r, True)) for r in unique)

    plan_families(first)
    if second and one_pose_verified():
        reasons.extend(f"{f}: not planned: {why_not}" for f in second)
        second = []
    plan_families(second)
    if progress is not None:
        progress(split)

    if not auto:
        if not results:
            raise PlanningError("no strategy: " + "; ".join(reasons))
        if opts.verify:
            check(results[0], False)
        return results[0]
    # verify in order of preference and stop at the first that reaches 100 %; the two
    # most preferred are submitted together (side by side on a pool; lazily inline)
    ordered = sorted(results, key=_rank)
    pending = {}
    if opts.verify and executor is not None:  # inline, each is verified in turn below
        ahead = {id(r) for r in [r for r in ordered if r.verification is None][:2]}
        ordered = [r for r in ordered if id(r) not in ahead or full_size(r)]
        pending = {
            id(r): pool.submit(
                verify,
                r.strategy,
                opts.trials,
                opts.seed,
                ctx.workspace,
                None,
                opts.settle,
                verifying if here is not None else None,
                None,
                True,
            )
            for r in [r for r in ordered if r.verification is None][:2]
        }
    best = None
    for r in ordered:
        if not full_size(r):
            continue
        if not opts.verify:
            ok = True
        elif r.verification is not None:  # verified while choosing what to plan
            ok = r.verification.success_rate >= 1.0
        elif id(r) in pending:
            ok = _verified(r, pending[id(r)].result())
        else:
            ok = check(r, True)
        if ok:
            best = r
            break
    if best is None:
        # the fall-back where the ideal families cannot be realised
        fam, strat, reason = _family_job(
            (part, ctx.device, ctx.workspace, "grammar", opts, progress)
        )
        if strat is None:
            reasons.append(reason)
        else:
            grammar = PlanResult(strat, None, list(strat.metadata.get("notes", [])))
            results.append(grammar)
            if not opts.verify or check(grammar, True):
                best = grammar
    if best is None:
        if not results:
            raise PlanningError("no strategy: " + "; ".join(reasons))
        best = max(results, key=lambda r: r.verification.success_rate if r.verification else 0.0)
    if opts.robustness is not None:
        results[:] = [r for r in results if r is best or full_size(r)]
        best = _most_robust(best, results, opts, ctx)
    best.notes.append(
        "auto: chose "
        + best.strategy.family
        + " among "
        + ", ".join(
            f"{r.strategy.family} ({len(r.strategy.steps)} steps, "
            f"{len(r.strategy.predicted.poses)} pose(s)"
            + (f", verified {r.verification.success_rate:.1%}" if r.verification else "")
            + ")"
            for r in results
        )
    )
    for reason in reasons:
        best.notes.append("skipped: " + reason)
    best.strategy.metadata["notes"] = best.notes
    return best
