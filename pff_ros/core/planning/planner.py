"""The planner's front door: :func:`plan` tries the families a device can realise, sizes
and verifies them, and returns the shortest verified strategy (or says why there is
none).  The families live in :mod:`.families`, durations and predictions in
:mod:`.durations`, verification in :mod:`pff_ros.core.run.verification`."""

from __future__ import annotations

from concurrent.futures import Future
from dataclasses import dataclass, replace
from dataclasses import field as dc_field

from ..geometry.part import Part
from ..physics.dynamics import Workers
from ..run.strategy import Strategy
from ..run.verification import Verification, verify
from . import registry
from .plan_context import DeviceContext, PlanningError, PlanOptions, device_context
from .registry import AUTO_FAMILIES, AUTO_LAST, FAMILIES, REGISTRY


def _family_phases(part, ctx, families, auto):
    """``auto``'s order: phases of families, each planned only while no earlier phase
    left one verified pose.

    A part of odd symmetry order: the families whose fields can tell it from its half
    turn first - pushes (on a device with walls) before the magnitude families a binary
    device plays as duty cycles (the held pendulum) - and the half-turn-symmetric ones
    last, as they cannot leave one pose.  Any other part: every family at once, except
    pushes (sized and verified with contacts, the costliest) and, on a device that plays
    magnitude as duty cycles, the radial, elliptic and UFO families (a binary grid's
    ripple and rounding seldom beat the fields it commands exactly), which come after.
    The families planned last (``auto="last"``, the unbalanced squeezes) come in a phase
    of their own after all of these, and only for a part of odd symmetry order."""
    if not auto:
        return [list(families)]
    last = [f for f in families if REGISTRY[f].auto == "last"]
    families = [f for f in families if f not in last]
    if part.symmetry_order() % 2 == 0:
        last = []
    late = {f for f in families if REGISTRY[f].duty_cycled} if ctx.device.duty_cycle_frames \
        else set()
    if part.symmetry_order() % 2 == 1:
        breaking = [f for f in families if not REGISTRY[f].half_turn_symmetric]
        return [p for p in ([f for f in breaking if f not in late],
                            [f for f in breaking if f in late],
                            [f for f in families if f not in breaking], last) if p]
    late.update(f for f in families if REGISTRY[f].pushes)
    return [p for p in ([f for f in families if f not in late],
                        [f for f in families if f in late]) if p]


def _why_not_planned(part, family, found):
    """Why ``auto`` did not plan ``family`` once the ``found`` family left one pose."""
    if part.symmetry_order() % 2 == 0:
        return "another family leaves one pose"
    if REGISTRY[family].half_turn_symmetric:
        return (f"its fields are symmetric under the half turn, and {part.name} has no "
                f"2-fold symmetry: the {found} plan leaves one pose")
    return f"the {found} plan leaves one pose"


__all__ = ["FAMILIES", "PlanOptions", "PlanResult", "PlanningError", "plan"]


@dataclass
class PlanResult:
    """What :func:`plan` returns.

    Attributes
    ----------
    strategy : Strategy
        The shortest verified strategy (fewest predicted poses first).
    verification : Verification or BatchVerification or None
        How it did from random starts on the realised device (None: not verified).
    notes : list of str
        What the planner tried and why it chose this one.
    """

    strategy: Strategy
    verification: Verification | None
    notes: list = dc_field(default_factory=list)


def _most_robust(best, results, opts, ctx):
    """Among verified strategies as short as ``best``, the one with the highest Monte Carlo
    success under ``opts.robustness``; then lengthened to ``opts.target_success``."""
    from ..run.robustness import harden, monte_carlo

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


def _plan_whole(name, part, ctx, opts, progress, **kwargs):
    """A family planned on its own, outside ``auto``'s rounds (``batch``, ``partial``):
    its plan, then its own verification, with its notes."""
    fam = REGISTRY[name]
    split = 0.5 if opts.verify else 1.0  # the plan first, then verification
    strategy = fam.plan(part, ctx, opts, _phase(progress, 0.0, split), **kwargs)
    notes = list(strategy.metadata["notes"])
    result = PlanResult(strategy, None, notes)
    if opts.verify:
        _verified(result, fam.verify(strategy, ctx, opts, _phase(progress, split, 1.0 - split)))
    return result


def _plan_batch(part, ctx, opts, progress):
    """``family: batch``: the trap array and the single-part strategy in every cell,
    checked by one seeded drop of as many parts as fit (at most 8) with contacts."""
    result = _plan_whole("batch", part, ctx, opts, progress, plan_single=plan_for_cells)
    ver = result.verification
    if ver is not None:
        result.notes.append(f"verification: {ver.describe()}")
    result.strategy.metadata["notes"] = result.notes
    return result


def _plan_partial(part, ctx, family, opts, progress):
    """A one-axis (row- or column-controlled) device: the best partial-pose strategy
    (:mod:`.partial`), verified, with each reachable pose's share."""
    from .partial import reachable

    result = _plan_whole("partial", part, ctx, opts, progress, family=family)
    if result.verification is not None:
        result.strategy.metadata["reachable"] = reachable(result.strategy, result.verification)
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


def _family_job(job, workers=None, cache=None):
    """One family, for an executor: ``(family, strategy or None, reason or None)``;
    ``workers`` share its sizing batches and ``cache`` is the device context's cache of
    the plan's other jobs (both in the process that plans, not on the pool)."""
    part, device, workspace, fam, opts, progress = job
    try:
        strategy = REGISTRY[fam].plan(part, DeviceContext(device, workspace, workers, cache),
                                      opts, progress)
    except (PlanningError, ValueError) as exc:
        return fam, None, str(exc)
    return fam, strategy, None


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


def plan_for_cells(part: Part, device, options=None, progress=None) -> Strategy:
    """The single-part strategy a trap array repeats in every cell
    (:func:`~pff_ros.core.planning.batch.plan_batch`): planned on ``device`` commanding one frame
    per field, since each tiled step is one command."""
    from ..devices import DeviceProfile, load_device
    from ..devices.compiler import single_command

    dev = device if isinstance(device, DeviceProfile) else load_device(device)
    return plan(part, device=single_command(dev), options=options or PlanOptions(),
                progress=progress).strategy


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
    workers=1,
    progress=None,
) -> PlanResult:
    """Plan a sensorless strategy that brings ``part`` from any start to one known pose.

    Parameters
    ----------
    part : Part
    device : str or DeviceProfile
        The strategy is planned, sized and verified on what this device realises.
    family : {"auto"} or one of ``FAMILIES``
        "auto" tries every family the device can realise and returns the shortest
        verified strategy (the grammar is the fall-back on limited devices).
    workspace : Workspace, optional
        Defaults to the device's active area.
    options : PlanOptions, optional
    executor : concurrent.futures.Executor, optional
        Where the families are planned and the two preferred candidates verified
        (concurrently on a pool); without one, in this process, in order.  The result is
        the same either way.
    workers : int
        Processes of ``executor``: above 1, the sizing and verification this process
        does split their large batches of free-part starts over them
        (:class:`~pff_ros.core.physics.dynamics.Workers`; the same result, bit for bit).
    progress : callable, optional
        ``progress(fraction)`` during the work done in this process (verification,
        grammar tables).

    Returns
    -------
    PlanResult

    Raises
    ------
    PlanningError
        If no family (or not the one asked for) yields a strategy; says why.
    """
    opts = options or PlanOptions()
    ctx = device_context(device, workspace)
    if family != "auto":
        registry.family(family)  # refuses a name it does not know
    from .partial import check_goal

    check_goal(opts.goal)
    too_big = ctx.workspace.fit_refusal(part, ctx.name) or vertex_refusal(part)
    if too_big:
        raise PlanningError(too_big)
    if family == "batch":
        refusal = REGISTRY["batch"].refusal(ctx)  # before the single-part plan it tiles
        if refusal:
            raise PlanningError(refusal)
        return _plan_batch(part, ctx, opts, progress)
    if REGISTRY["partial"].refusal(ctx) is None:  # a device that fixes part of the pose
        allowed = ("auto", "grammar") if ctx.device.vocabulary else (
            "auto", "squeeze", "grammar")
        if family in allowed:
            return _plan_partial(part, ctx, family, opts, progress)
        raise PlanningError(
            f"{family}: not realisable on {ctx.name}; {REGISTRY[family].refusal(ctx)}. "
            f"plan with family {' or '.join(allowed[1:])}, or auto, for the best partial pose"
        )
    planning = _Planning(part, ctx, opts, executor, progress, family, workers)
    return planning.auto() if family == "auto" else planning.one()


class _Planning:
    """One call of :func:`plan` on a device that fixes the whole pose: the families
    planned (on a pool or inline), the strategies they gave and why the others gave
    none, and the verification of the preferred ones."""

    def __init__(self, part, ctx, opts, executor, progress, family, workers=1):
        self.part, self.ctx, self.opts, self.progress = part, ctx, opts, progress
        self.pool = executor if executor is not None else _InlineExecutor()
        self.inline = executor is None
        #: the pool's processes, for the batches this process sizes and verifies
        self.workers = None if executor is None or workers <= 1 else Workers(executor, workers)
        #: the device context's cache of the jobs planned in this process
        self.cache = {}
        self.here = progress if executor is None else None  # callbacks do not cross processes
        self.is_auto = family == "auto"
        self.families = list(AUTO_FAMILIES + AUTO_LAST) if self.is_auto else [family]
        self.results, self.reasons, self.done = [], [], 0
        # progress: the families are the first half (a step as each one is done), the
        # verification the second
        self.split = 0.5 if opts.verify else 1.0
        self.verifying = _phase(progress, self.split, 1.0 - self.split)
        # several families: each is screened on a small sizing sample, and only those that
        # get verified (or returned) are sized on the full one
        self.screen = self.is_auto and opts.sizing_starts > SCREENING_STARTS
        self.screening = replace(opts, sizing_starts=SCREENING_STARTS) if self.screen else opts

    # ------------------------------------------------------------ steps
    def check(self, result, stop_at_failure):
        o = self.opts
        return _verified(result, verify(result.strategy, o.trials, o.seed, self.ctx.workspace,
                                        settle=o.settle, stop_at_failure=stop_at_failure,
                                        progress=self.verifying, workers=self.workers))

    def full_size(self, result):
        """Size a screened result on the full sample (the same family's plan again);
        False when that fails."""
        sample = result.strategy.report.durations_sample
        full = self.opts.sizing_starts
        if not self.screen or (full if sample is None else sample) >= full:
            return True
        fam, strat, reason = _family_job((self.part, self.ctx.device, self.ctx.workspace,
                                          result.strategy.family, self.opts, self.here),
                                         self.workers, self.cache)
        if strat is None:
            self.reasons.append(f"{fam}: {reason}")
            self.results[:] = [r for r in self.results if r is not result]
            return False
        result.strategy, result.notes = strat, list(strat.metadata.get("notes", []))
        return True

    def plan_families(self, names):
        # a family that does not apply to the device is not handed to the pool
        refused = {f: REGISTRY[f].refusal(self.ctx) for f in names}
        todo = [f for f in names if refused[f] is None]

        def options(fam):
            unscreened = not REGISTRY[fam].screened or len(todo) == 1
            return self.opts if unscreened else self.screening

        jobs = [(self.part, self.ctx.device, self.ctx.workspace, fam, options(fam), self.here)
                for fam in todo]
        # in this process (inline, or one family alone, its batches split over the pool's
        # processes) the jobs share the plan's context cache
        here = self.inline or (self.workers is not None and len(jobs) == 1)
        planned = iter((_family_job(job, self.workers, self.cache) for job in jobs) if here
                       else self.pool.map(_family_job, jobs))
        for fam in names:
            if refused[fam] is not None:
                strat, reason = None, f"{fam}: {refused[fam]}"
            else:
                _, strat, reason = next(planned)
            if strat is None:
                self.reasons.append(reason)
            else:
                self.results.append(
                    PlanResult(strat, None, list(strat.metadata.get("notes", []))))
            self.done += 1
            if self.progress is not None:
                self.progress(self.split * self.done / len(self.families))

    def one_pose_verified(self):
        """The family of a strategy so far that leaves one pose and verifies (the first in
        rank order), or None."""
        unique = sorted((r for r in self.results if len(r.strategy.predicted.poses) == 1),
                        key=_rank)
        return next((r.strategy.family for r in unique if self.full_size(r) and (
            not self.opts.verify or self.check(r, True))), None)

    def plan_rounds(self):
        phases = _family_phases(self.part, self.ctx, self.families, self.is_auto)
        for i, phase in enumerate(phases):
            found = self.one_pose_verified() if i else None
            if found is not None:
                self.reasons.extend(f"{f}: not planned: {_why_not_planned(self.part, f, found)}"
                                    for later in phases[i:] for f in later)
                break
            self.plan_families(phase)
        if self.progress is not None:
            self.progress(self.split)

    # ------------------------------------------------------------ the two ways to plan
    def one(self):
        """One family, as asked for."""
        self.plan_rounds()
        if not self.results:
            raise PlanningError("no strategy: " + "; ".join(self.reasons))
        if self.opts.verify:
            self.check(self.results[0], False)
        return self.results[0]

    def auto(self):
        """Every family the device can realise: the first in rank order that verifies,
        else the grammar, else the best verified; made robust if asked; with notes."""
        self.plan_rounds()
        best = self.first_verified() or self.fallback()
        if best is None:
            if not self.results:
                raise PlanningError("no strategy: " + "; ".join(self.reasons))
            best = max(self.results,
                       key=lambda r: r.verification.success_rate if r.verification else 0.0)
        if self.opts.robustness is not None:
            self.results[:] = [r for r in self.results if r is best or self.full_size(r)]
            best = _most_robust(best, self.results, self.opts, self.ctx)
        best.notes.append("auto: chose " + best.strategy.family + " among " + ", ".join(
            f"{r.strategy.family} ({len(r.strategy.steps)} steps, "
            f"{len(r.strategy.predicted.poses)} pose(s)"
            + (f", verified {r.verification.success_rate:.1%}" if r.verification else "")
            + ")"
            for r in self.results
        ))
        best.notes.extend("skipped: " + reason for reason in self.reasons)
        near = near_symmetry_note(self.part, best.strategy)
        if near:
            best.notes.append(near)
        best.strategy.metadata["notes"] = best.notes
        return best

    def first_verified(self):
        """Verify in rank order and stop at the first that reaches 100 %; the two most
        preferred are submitted together (side by side on a pool; lazily inline)."""
        ordered = sorted(self.results, key=_rank)
        pending, failed = {}, set()
        if self.opts.verify and not self.inline:  # inline, each is verified in turn below
            pending, failed = self.submit_two(ordered)
            ordered = [r for r in ordered if id(r) not in failed]
        for r in ordered:
            if not self.full_size(r):
                continue
            if not self.opts.verify:
                return r
            if r.verification is not None:  # verified while choosing what to plan
                ok = r.verification.success_rate >= 1.0
            elif id(r) in pending:
                ok = _verified(r, pending[id(r)].result())
            else:
                ok = self.check(r, True)
            if ok:
                return r
        return None

    def submit_two(self, ordered):
        """The two most preferred unverified results, sized on the full sample and
        submitted for verification on the pool: ``({id(result): future}, {id(result)
        whose full sizing failed})``."""
        o = self.opts
        ahead = [r for r in ordered if r.verification is None][:2]
        sized = [r for r in ahead if self.full_size(r)]
        pending = {
            id(r): self.pool.submit(verify, r.strategy, o.trials, o.seed, self.ctx.workspace,
                                    None, o.settle,
                                    self.verifying if self.here is not None else None, None,
                                    True)
            for r in sized
        }
        return pending, {id(r) for r in ahead} - set(pending)

    def fallback(self):
        """The grammar, where the ideal families cannot be realised."""
        name = next(n for n, f in REGISTRY.items() if f.auto == "fallback")
        _, strat, reason = _family_job(
            (self.part, self.ctx.device, self.ctx.workspace, name, self.opts, self.progress),
            self.workers, self.cache)
        if strat is None:
            self.reasons.append(reason)
            return None
        grammar = PlanResult(strat, None, list(strat.metadata.get("notes", [])))
        self.results.append(grammar)
        return grammar if not self.opts.verify or self.check(grammar, True) else None


#: A part whose copy turned by 2 pi / k covers it but for less than this share of its
#: area is nearly k-fold symmetric: fields act on its orientations 2 pi / k apart almost
#: alike.  Measured on issue 24's parts: those that reach one pose on microcilia keep
#: at least 21.7 % (the pentagon), the 12-point star and the perturbed hexagon 2.7 %
#: and 2.0 %.
NEAR_SYMMETRY_SHARE = 0.10


def near_symmetry_note(part, strategy):
    """One line for a plan of several poses whose part is nearly symmetric
    (:meth:`Part.near_symmetry` under ``NEAR_SYMMETRY_SHARE``): why one pose is out of
    reach, and the best reached; None otherwise."""
    poses = len(strategy.predicted.poses)
    if poses < 2:
        return None
    k, share = part.near_symmetry()
    if not 0.0 < share < NEAR_SYMMETRY_SHARE:
        return None
    return (
        f"one pose is out of reach: turned by {360.0 / k:g} deg about its centroid the part "
        f"covers itself but for {share:.1%} of its area, so every field acts almost alike on "
        f"orientations {360.0 / k:g} deg apart; the best reached is {poses} poses "
        f"({strategy.family}, {len(strategy.steps)} steps)"
    )
