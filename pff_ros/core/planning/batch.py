"""Batches of parts (§1, §2, §7 "massively parallel"): a trap array that singulates
parts into cells, the orienting strategy realised in every cell at once, and a
continuous feeder whose orienting strategy is laid out in space along a transport lane.

Everything runs with contact physics (:mod:`pff_ros.core.physics.contact`, run by
:mod:`pff_ros.core.run.batches`): parts never pass through each other or through the
device's rim.
"""

from __future__ import annotations

import hashlib
import json
import math
from functools import partial

import numpy as np

from ..devices import DeviceProfile, load_device
from ..devices.compiler import NotRealisableError, compile_field, realise_exactly, single_command
from ..fields.field_json import field_from_json
from ..fields.fields import CoarseRadial, Constant, Squeeze
from ..fields.layouts import Tiled, Zoned
from ..geometry.part import Part
from ..physics.dynamics import PLANNING_SETTLE, characteristic_time, simulate
from ..run.batches import BatchPlan, FeederPlan, TrapArray, run_drops
from ..run.strategy import Prediction, Step, Strategy
from .plan_context import DeviceContext, PlanningError, PlanOptions, plan_tolerances

#: Room around a part in its cell: the cell is at least (1 + margin) part diameters.
CELL_MARGIN = 0.05


def translate_field_json(obj, offset):
    """A field's JSON with every ``through``/``center`` point moved by ``-offset`` (m):
    the field about the origin instead of about ``offset``."""
    if isinstance(obj, dict):
        out = {}
        for k, v in obj.items():
            if k in ("through", "center") and isinstance(v, list) and len(v) == 2:
                out[k] = [float(v[0]) - float(offset[0]), float(v[1]) - float(offset[1])]
            else:
                out[k] = translate_field_json(v, offset)
        return out
    if isinstance(obj, list):
        return [translate_field_json(v, offset) for v in obj]
    return obj


def trap_array_refusal(device: DeviceProfile):
    """Why ``device`` cannot hold a trap array (None when it can): every cell is a sink
    of its own, so every pixel needs a command of its own."""
    if getattr(device, "controls_each_pixel", False):
        return None
    return (f"batch: a trap array needs per-pixel control; {device.name} is "
            f"{device.controlled_as}")


def plan_trap_array(part: Part, device: DeviceProfile, margin=CELL_MARGIN) -> TrapArray:
    """The densest trap array for ``part`` on ``device``: square cells of whole pixels, at
    least ``(1 + margin)`` part diameters across so a part turns freely in its cell.

    Raises
    ------
    PlanningError
        When the device is not a pixel-controlled array or the part does not fit a cell.
    """
    refusal = trap_array_refusal(device)
    if refusal:
        raise PlanningError(refusal)
    need = 2.0 * part.mass.radius * (1.0 + margin)
    k = int(math.ceil(need / float(device.pitch.max()) - 1e-9))
    k += (
        k % 2
    )  # even: the cell centre is a pixel corner, so every line of the field runs along pixel edges
    cols, rows = device.cols // k, device.rows // k
    if rows < 1 or cols < 1:
        raise PlanningError(
            f"batch: {part.name} (diameter {2e3 * part.mass.radius:.2f} mm) needs cells of "
            f"{k} pixels; "
            f"{device.name} has {device.rows} x {device.cols}"
        )
    cell = device.pitch * k
    used = np.array([cols, rows]) * cell
    origin = device.grid_node_near(np.asarray(device.origin) + 0.5 * (device.size - used))
    trap = Tiled(CoarseRadial((0.0, 0.0), device.force_per_area), origin, cell, (rows, cols))
    return TrapArray(trap, k)


def _trap_duration(part, trap: TrapArray, trap_real, device, opts):
    """How long the trap step lasts: the shortest of ``T0 * 2^j`` (``T0`` the time to
    cross a cell at full speed) after which one part, from starts all over the device and
    right beside the separating lines, has its centroid within a tenth of a cell of a
    sink; times ``1 + margin``.  The orienting steps after it were sized from anywhere,
    so the trap only has to bring every part into a cell.  ``(seconds, rest, starts)``:
    also the orientations (rad) the first ``REST_SAMPLE`` starts come to rest at in the
    trap, and the starts."""
    rng = np.random.default_rng(opts.seed + 104729)
    ws = device.workspace
    starts = ws.random_starts(part, max(opts.duration_samples, 32), rng)
    # beside the lines between cells (unstable: the slowest departures)
    edges = trap.field.origin[0] + trap.field.cell[0] * np.arange(1, trap.field.cols)
    if edges.size:
        ys = ws.centre[1] + 0.3 * trap.field.cell[1] * rng.uniform(-1, 1, 2 * edges.size)
        xs = np.repeat(edges, 2) + 0.01 * trap.field.cell[0] * np.tile([-1.0, 1.0], edges.size)
        th = rng.uniform(0, 2 * math.pi, xs.size)
        near = part.pose_from_centroid(np.column_stack([xs, ys]), th)
        starts = np.vstack([starts, near[ws.contains(part.centroid_world(near))]])
    centres = trap.centres
    speed = device.dynamics.translational_mobility * device.force_per_area
    t0 = float(trap.field.cell.max()) / speed
    for j in range(8):
        t = t0 * 2**j
        res = simulate(
            trap_real, part, starts, t, device.dynamics, opts.settle, stop_when_settled=False
        )
        c = part.centroid_world(res.final)
        d = np.linalg.norm(c[:, None, :] - centres[None, :, :], axis=-1).min(axis=1)
        if np.all(d <= 0.1 * float(trap.field.cell.min())):
            rest = simulate(trap_real, part, starts[:REST_SAMPLE], None, device.dynamics,
                            opts.settle).final[:, 2]
            return t * (1.0 + opts.duration_margin), rest, starts
    raise PlanningError(
        f"batch: the trap field does not bring every start into a cell within {t:.0f} s"
    )


#: Least distance (rad) the orientations a part rests at in a trap cell must keep from
#: an unstable orientation of the first orienting squeeze; nearer, the cells turn the
#: part first (:func:`turn_in_cells`).
ENTRY_MARGIN = math.radians(10.0)
#: Starts whose orientation at rest in a trap cell the entry check uses.
REST_SAMPLE = 64


def shear_cells(trap: TrapArray, magnitude):
    """A turning field in every trap cell: a squeeze onto the cell's vertical centre
    line (x actuators) and a shear (y actuators: the left half pushes +y, the right half
    -y), every pixel's force realised exactly by binary actuators.  The squeeze holds the
    part on the line; the shear turns it clockwise, against the squeeze's torque, to
    where the two balance, off both axes.  No squeeze or coarse radial field alone can:
    their x force depends on x alone and their y force on y alone, so they give no
    torque to a rectangle lying along the axes - the trap rests a die so, balanced on
    the unstable orientation of a squeeze onto either axis, and it would stay there."""
    half = 0.5 * trap.field.cell
    zones = Zoned([-half[0], 0.0, half[0]],
                  [Constant((0.0, magnitude)), Constant((0.0, -magnitude))],
                  -half[1], half[1])
    held = Squeeze(0.5 * math.pi, (0.0, 0.0), magnitude) + zones
    return Tiled(held, trap.field.origin, trap.field.cell, (trap.field.rows, trap.field.cols))


def turn_in_cells(part, trap: TrapArray, rest, single: Strategy, shear_real, device, opts):
    """How long the cells' shear (:func:`shear_cells`) turns a part resting at the sink
    at orientations ``rest`` so that all of them lie farthest from the unstable
    orientations of the single strategy's first squeeze: ``(seconds, least gap rad)``;
    None when the trap leaves them ``ENTRY_MARGIN`` clear already or the first step is
    no squeeze."""
    from ..analysis.equilibria import squeeze_analysis

    first = single.steps[0].field
    if not isinstance(first, Squeeze):
        return None
    f = squeeze_analysis(part).function
    if f.unstable_gap(np.asarray(rest) - first.angle).min() >= ENTRY_MARGIN:
        return None
    starts = part.pose_from_centroid(np.repeat(trap.centres[:1], len(rest), axis=0), rest)
    tau = characteristic_time(shear_real, part, device.dynamics)
    horizon = 40.0 * tau
    res = simulate(shear_real, part, starts, horizon, device.dynamics, opts.settle,
                   stop_when_settled=False, record=True)
    grid = np.linspace(0.0, horizon, 801)[1:]
    thetas = np.array([np.interp(grid, r[:, 0], r[:, 3]) for r in res.trajectories])
    gap = f.unstable_gap(thetas.T - first.angle).min(axis=1)  # per time, the worst part
    best = int(np.argmax(gap))
    return float(grid[best]), float(gap[best])


#: How much longer the orienting steps run in the cells than one free part needs: a
#: part that starts pressed against another in a crowded cell (or that the
#: singulation steps just moved on) arrives later.  Measured on 20 seeded drops of the
#: 4 x 2 mm die on microcilia: at 1, one drop of 7 and one of 8 left two parts short of
#: their orientation; at 2, every drop of 7, 8 and 14 ended oriented.
CROWD_FACTOR = 2.0


def orienting_in_cells(part, starts, before, before_s, orienting, single: Strategy, device,
                       opts):
    """Durations (s) of the orienting steps in the cells, for the states the steps
    ``before`` them (realised fields, lasting ``before_s``) leave one part from
    ``starts``: as long as the single-part strategy's step, or as every state takes to
    settle under it plus the margin if that is longer, times ``CROWD_FACTOR``.  The
    single strategy was sized from uniformly random orientations; a trap rests the part
    at few, which may lie near an unstable orientation of the first squeeze, where the
    part lingers."""
    from ..run.engine import Schedule, run_free

    states, _ = run_free(Schedule(tuple(before), tuple(before_s)), part, starts,
                         device.dynamics, opts.settle)
    out = []
    for fld, st in zip(orienting, single.steps):
        res = simulate(fld, part, states, None, device.dynamics, opts.settle)
        if not res.settled.all():
            raise PlanningError(
                f"batch: the orienting step {len(out) + 1} leaves "
                f"{int((~res.settled).sum())} of {len(states)} states in a cell moving")
        need = float(np.max(res.settle_times)) * (1.0 + opts.duration_margin)
        out.append(CROWD_FACTOR * max(st.duration, need))
        states = res.final
    return out


#: Rounds of singulation after the trap (:func:`singulation_steps`); more did not help
#: (the 1 mm chip's jams of up to four parts per cell stay).
SINGULATION_ROUNDS = 1


def shifted_lattice(trap: TrapArray, axis):
    """The trap lattice shifted by half a cell along ``axis`` (0: x, 1: y), one cell
    more along it so that it covers the trap array."""
    f = trap.field
    step = np.zeros(2)
    step[axis] = 0.5
    return Tiled(f.field, f.origin - step * f.cell, f.cell,
                 (f.rows + axis, f.cols + (1 - axis)))


def singulation_steps(trap: TrapArray, rounds=None):
    """The fields that spread doubly filled cells after the trap: ``rounds`` (default
    ``SINGULATION_ROUNDS``) times the lattice shifted by half a cell in x, the trap,
    shifted in y, the trap.  Two parts pressed together in a cell lie on either side of
    a separating line of a shifted lattice, so they leave for two shifted cells and the
    trap sends them on to two cells; a part alone on the line stays (measured with the
    turn and orienting steps after: 14 dies in each of 20 seeded drops on microcilia's
    16 cells end singulated and oriented; 17 of 20 drops of 14 without the round)."""
    out = []
    for _ in range(SINGULATION_ROUNDS if rounds is None else rounds):
        for axis in (0, 1):
            out += [shifted_lattice(trap, axis), trap.field]
    return out


def _tiled(field, trap, centre):
    """``field`` (planned about the device ``centre``) repeated in every trap cell."""
    return Tiled(field_from_json(translate_field_json(field.to_json(), centre)),
                 trap.field.origin, trap.field.cell, (trap.field.rows, trap.field.cols))


def _cell_steps(part, dev, trap: TrapArray, single: Strategy, opts, centre):
    """The batch strategy's steps and what the device realises for each: the trap, the
    singulation round, the turn where it is needed, the single strategy tiled and sized
    in the cells.  ``(steps, realised, trap_time, spread, turn, roles)``: roles name what
    each step does (``trap``, ``singulation``, ``turn``, ``orienting``)."""
    tiled = [_tiled(s.field, trap, centre) for s in single.steps]
    try:
        fields, realised = realise_exactly(single_command(dev), [trap.field, *tiled])
    except NotRealisableError as exc:
        raise PlanningError(
            f"batch: {dev.name} cannot realise the tiled strategy: {exc}"
        ) from None
    trap_time, rest, starts = _trap_duration(part, trap, realised[0], dev, opts)
    steps = [Step(fields[0], trap_time)]
    spread = singulation_steps(trap)
    if spread:
        sf, sr = realise_exactly(single_command(dev), spread)
        steps += [Step(f, trap_time) for f in sf]
        realised[1:1] = sr
    shear = shear_cells(trap, dev.force_per_area)
    shear_fields, shear_real = realise_exactly(single_command(dev), [shear])
    turn = turn_in_cells(part, trap, rest, single, shear_real[0], dev, opts)
    if turn is not None:
        steps.append(Step(shear_fields[0], turn[0]))
        realised.insert(len(steps) - 1, shear_real[0])
    durations = orienting_in_cells(part, starts, realised[:len(steps)],
                                   [st.duration for st in steps], realised[len(steps):],
                                   single, dev, opts)
    steps += [Step(f, d) for f, d in zip(fields[1:], durations)]
    roles = (["trap"] + ["singulation"] * len(spread) + ["turn"] * (turn is not None)
             + ["orienting"] * len(durations))
    return steps, realised, trap_time, spread, turn, roles


def plan_batch(part: Part, device, single: Strategy, options: PlanOptions | None = None,
               capacity=True, executor=None, workers=1, progress=None) -> BatchPlan:
    """Plan singulation and parallel orienting of many ``part`` on ``device``.

    Parameters
    ----------
    part : Part
    device : str or DeviceProfile
    single : Strategy
        The single-part strategy to tile, planned on the device commanding one frame per
        field (:func:`pff_ros.core.planning.planner.plan_for_cells`).
    options : PlanOptions, optional
    capacity : bool or "cached"
        Measure the singulation capacity (:func:`singulation_capacity`); ``"cached"``:
        only when it was measured before (the ROS planner does not wait minutes).
    executor, workers
        Where the capacity search runs its drops (:func:`seeds_pass`).
    progress : callable, optional
        ``progress(fraction)`` during the capacity search.

    Returns
    -------
    BatchPlan
        The batch strategy, its trap array, and the measured capacity.

    Raises
    ------
    PlanningError
        Naming what the device cannot do or why no strategy exists.
    """
    opts = options or PlanOptions()
    dev = device if isinstance(device, DeviceProfile) else load_device(device)
    trap = plan_trap_array(part, dev)
    if single.predicted is None:
        raise PlanningError("batch: the single-part strategy has no prediction")
    centre = DeviceContext(dev).centre
    steps, realised, trap_time, spread, turn, roles = _cell_steps(part, dev, trap, single,
                                                                  opts, centre)
    pos_tol, ang_tol = single.predicted.position_tol, single.predicted.angle_tol
    shift = trap.centres - centre
    poses = np.array(
        [p + np.array([d[0], d[1], 0.0]) for d in shift for p in single.predicted.poses]
    )
    predicted = Prediction(poses, single.predicted.symmetry_order, pos_tol, ang_tol)
    notes = [
        f"trap array: {trap.describe()}",
        f"trap step: coarse radial field in every cell, {trap_time:.2f} s (every start, also "
        "beside the lines between cells, reaches a cell)",
        *([f"singulation: {SINGULATION_ROUNDS} round(s) of the trap lattice shifted by "
           "half a cell in x, the trap, shifted in y, the trap: two parts pressed together "
           "in a cell lie on either side of a line of the shifted lattice and leave for two "
           "cells"] if spread else []),
        *([f"turn: a squeeze onto each cell's vertical line with a shear across it (left "
           f"half +y, right half -y) turns the part for {turn[0]:.2f} s: the trap rests it "
           "on or near an unstable orientation of the first orienting squeeze, and the "
           f"turn leaves it {math.degrees(turn[1]):.1f} deg clear"] if turn is not None
          else []),
        f"orienting steps sized in the cells, for the states the steps before leave, times "
        f"{CROWD_FACTOR:g} for crowded cells",
        f"then the {single.family} strategy of {len(single.steps)} step(s) in every cell at once",
        f"each cell ends at {single.predicted.describe()}",
    ]
    meta = {
        "notes": notes,
        "cells": trap.cells,
        "cell_size": trap.field.cell.tolist(),
        "cell_grid": [trap.field.rows, trap.field.cols],
        "single_strategy_family": single.family,
    }
    if "clearance" in single.metadata:  # the cells' squeeze plan tolerates what it did alone
        meta["clearance"] = single.metadata["clearance"]
    strategy = Strategy(part, steps, dev.name, "batch", dev.dynamics, predicted, meta)
    bp = BatchPlan(strategy, trap, single, realised, notes, roles=roles)
    if capacity:
        bp.capacity = singulation_capacity(bp, progress=progress,
                                           cached_only=capacity == "cached",
                                           executor=executor, workers=workers)
    return record_capacity(bp)


def record_capacity(bp: BatchPlan) -> BatchPlan:
    """``bp.capacity``, when known, in the strategy's metadata and second in its notes."""
    if bp.capacity is not None and "capacity" not in bp.strategy.metadata:
        bp.strategy.metadata["capacity"] = bp.capacity
        bp.notes.insert(
            1,
            f"capacity {bp.capacity} parts: every one of {CAPACITY_DROPS} seeded random drops of "
            f"{bp.capacity} ends singulated and oriented (more parts may share a cell)",
        )
    return bp


#: Seeded drops of the singulation test that sets a trap array's capacity.
CAPACITY_DROPS = 20
#: Bumped whenever the contact model or the trap changes what a drop does.
CAPACITY_MODEL = "batch-4"


def _capacity_cache():
    import os
    from pathlib import Path

    base = os.environ.get("PFF_CACHE_DIR") or os.path.join(
        os.environ.get("XDG_CACHE_HOME", os.path.expanduser("~/.cache")), "pff_ros"
    )
    return Path(base) / "capacity.json"


def _capacity_key(plan: BatchPlan, drops):
    """Cache key: a hash of everything a capacity measurement depends on - the contact
    model's version, the drops, the part, the strategy's steps and dynamics, and the
    device profile's content (not only its name)."""
    s = plan.strategy
    try:
        dev = load_device(s.device)
        device = [dev.summary(), dev.dynamics.to_json(), dev.boundary, dev.force_per_area]
    except ValueError:  # a device file that is gone: the name is all there is
        device = s.device
    text = json.dumps([CAPACITY_MODEL, drops, s.part.to_json(), device, s.dynamics.to_json(),
                       [st.to_json() for st in s.steps]], sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:24]


def _capacity_record(key, capacity, cells):
    """A cache entry, with a checksum over its key and values."""
    check = hashlib.sha256(f"{key}:{capacity}:{cells}".encode()).hexdigest()[:16]
    return {"capacity": int(capacity), "cells": int(cells), "check": check}


def _cached_capacity(cache, key, cells):
    """The cached capacity for ``key``, or None when there is none or it is in doubt:
    not a record of this form, a checksum that does not match (edited by hand), another
    cell count, or a capacity outside 0..cells."""
    rec = cache.get(key)
    if not isinstance(rec, dict):
        return None
    cap = rec.get("capacity")
    if (not isinstance(cap, int) or isinstance(cap, bool) or rec.get("cells") != cells
            or not 0 <= cap <= cells or rec != _capacity_record(key, cap, cells)):
        return None
    return cap


#: After a count has failed, the drops of the next check run in these groups, one group
#: after another: a count that fails mostly fails within its first few drops.  The
#: 1 mm chip's search: 87 s with every check's 20 drops at once; the die's checks, which
#: pass up to the last, run all their drops at once (groups made them 12 % slower).
CAPACITY_GROUPS = (4, 16)


def _drops_oriented(plan: BatchPlan, n, seeds):
    """Do the seeded drops of ``seeds`` (run at once) end with every one of ``n`` parts
    singulated and oriented?"""
    return all(o.oriented.all() for o in run_drops(plan, n, seeds))


def _every_drop_passes(plan: BatchPlan, n, drops, groups=()):
    """Does every one of ``drops`` seeded drops of ``n`` parts end singulated and
    oriented?  (:func:`every_drop_passes` with the batch's drops.)"""
    return every_drop_passes(lambda count, seeds: _drops_oriented(plan, count, seeds), n,
                             drops, groups)


def seeds_pass(passes, n, seeds, executor=None, workers=1):
    """``passes(n, seeds)``, the drops of ``seeds`` split into up to ``workers`` runs of
    consecutive seeds on ``executor`` (a ``concurrent.futures``-style executor; None: all
    at once in this process).  A drop ends the same whichever drops run beside it, so the
    answer is the same either way; drops run at once share their integrator calls (8 at
    once took 1.4 s a drop of 63 chips, 1 alone 3.1 s), hence one run per worker."""
    seeds = range(seeds.start, seeds.stop) if isinstance(seeds, range) else list(seeds)
    parts = min(int(workers), len(seeds))
    if executor is None or parts < 2:
        return bool(passes(n, seeds))
    bounds = np.linspace(0, len(seeds), parts + 1).round().astype(int)
    futures = [executor.submit(passes, n, seeds[a:b]) for a, b in zip(bounds, bounds[1:])]
    return all(bool(f.result()) for f in futures)


def every_drop_passes(passes, n, drops, groups=(), executor=None, workers=1, first=0):
    """Does every one of ``drops`` seeded drops of ``n`` parts (seeds ``first``,
    ``first + 1``, ...) succeed?  ``passes(n, seeds)`` runs the drops of ``seeds`` at once
    and says whether all succeeded (:func:`seeds_pass`, on ``executor``).  The drops run
    in ``groups`` (each group at once, then the rest at once), the check ending at the
    first group with a failure: a drop's outcome does not depend on the drops run beside
    it, so the answer is that of all the drops at once."""
    start, stop = first, first + drops
    for size in tuple(groups) + (drops,):
        seeds = range(start, min(stop, start + size))
        if not len(seeds):
            break
        if not seeds_pass(passes, n, seeds, executor, workers):
            return False
        start = seeds.stop
    return True


def singulation_capacity(plan: BatchPlan, drops=CAPACITY_DROPS, progress=None, cached_only=False,
                         executor=None, workers=1):
    """The most parts for which the whole batch strategy singulates and orients every
    part in each of ``drops`` seeded random drops (seeds 0, 1, ...), with contacts
    (:func:`measured_capacity` over the trap array's cells; drops on ``executor``, see
    :func:`seeds_pass`).

    Random drops put two parts in one cell more often the fuller the array (the
    orienting steps push a second part out of a cell into a free neighbour while there is
    one), so the capacity is below the number of cells."""
    return measured_capacity(plan, plan.trap.cells, partial(_drops_oriented, plan), drops,
                             progress, cached_only, executor=executor, workers=workers)


class _Search:
    """The checks of one capacity search: ``passes(n, seeds)`` on the executor, each
    (count, seeds) run at most once, and progress as checks are done."""

    def __init__(self, passes, drops, executor, workers, progress, places):
        self.passes, self.drops = passes, drops
        self.executor, self.workers = executor, workers
        self.progress, self.checks = progress, 0
        self.expected = max(1.0, math.log2(places + 1))
        self.known = {}  # (n, first, count) -> bool

    def __call__(self, n, first, count, groups=()):
        key = (n, first, count)
        if key not in self.known:
            self.known[key] = every_drop_passes(self.passes, n, count, groups, self.executor,
                                                self.workers, first)
            self.checks += 1
            if self.progress is not None:
                self.progress(min(0.99, self.checks / self.expected))
        return self.known[key]

    def every_drop(self, n, groups=(), screen=0):
        """All ``drops`` drops of ``n``: the first ``screen`` (when checked before, not
        again), then the rest."""
        if screen and not self(n, 0, screen):
            return False
        return self(n, screen, self.drops - screen, () if screen else groups)


def _binary_search(ok, lo, hi):
    """The largest ``n`` in ``lo..hi`` with ``ok(n)``, ``ok(lo)`` known true, by halving."""
    while lo < hi:
        n = (lo + hi + 1) // 2
        lo, hi = (n, hi) if ok(n, hi) else (lo, n - 1)
    return lo


def measured_capacity(plan, places, passes, drops=CAPACITY_DROPS, progress=None,
                      cached_only=False, screen=0, executor=None, workers=1):
    """The most parts (of 1..``places``) for which every one of ``drops`` seeded drops
    (seeds 0, 1, ...) succeeds, ``passes(n, seeds)`` saying whether the drops of
    ``seeds`` (run at once) all did.

    Without ``screen``: a binary search, each candidate's drops run at once, after a
    failure in ``groups`` (:data:`CAPACITY_GROUPS`, given up at the first group with a
    failure).  With ``screen``: a binary search on the first ``screen`` drops alone
    first, then its answer checked on the other drops, and only if that fails a binary
    search below it on all of them (a layout whose counts fail in their first drops: the
    counts below the answer are not run 20 times each).  Both give the largest count
    that passes every drop when more parts never make a drop succeed that failed with
    fewer; either way the answer passes all ``drops`` and one more part failed.

    The drops of a check run on ``executor`` in ``workers`` parts (:func:`seeds_pass`).
    The answer is cached on disk (``$PFF_CACHE_DIR`` or ``~/.cache/pff_ros``), keyed by
    the content of ``plan.strategy`` it depends on (:func:`_capacity_key`) and checked
    when read (:func:`_cached_capacity`): an entry in doubt is measured again.  With
    ``cached_only`` nothing is measured (None when not cached)."""
    key = _capacity_key(plan, drops)
    cached = _cached_capacity(_read_cache(), key, places)
    if cached is not None or cached_only:
        return cached
    check = _Search(passes, drops, executor, workers, progress, places)
    screen = min(int(screen), drops)
    if screen and screen < drops:
        best = _binary_search(lambda n, hi: check(n, 0, screen), 0, places)
        if best and check.every_drop(best, screen=screen):
            lo = best
        else:
            lo = _binary_search(lambda n, hi: check.every_drop(n, screen=screen), 0,
                                best - 1) if best else 0
    else:
        # below a count that failed, the next may fail as well: its first drops first
        lo = _binary_search(
            lambda n, hi: check.every_drop(n, CAPACITY_GROUPS if hi < places else ()), 0,
            places)
    _write_cache(key, _capacity_record(key, lo, places))
    return lo


def _read_cache():
    """The capacity cache's entries (empty when there is none or it is unreadable)."""
    try:
        cache = json.loads(_capacity_cache().read_text())
    except (OSError, ValueError):
        return {}
    return cache if isinstance(cache, dict) else {}


def _write_cache(key, record):
    """One entry into the capacity cache, safe beside other processes doing the same.

    The read, update and write happen under an exclusive lock on a file beside the
    cache (another process may have added its own entry meanwhile: it is kept), and the
    new content replaces the cache in one rename, so a reader never sees a half-written
    file (which it would take for an empty cache)."""
    import fcntl
    import os
    import tempfile

    path = _capacity_cache()
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        with open(path.with_name(path.name + ".lock"), "a") as lock:
            fcntl.flock(lock, fcntl.LOCK_EX)
            cache = _read_cache()
            cache[key] = record
            fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name, suffix=".tmp")
            try:
                with os.fdopen(fd, "w") as fh:
                    json.dump(cache, fh)
                os.replace(tmp, path)
            except BaseException:
                os.unlink(tmp)
                raise
    except OSError:
        pass  # a read-only home: measured again next time


def failing_count(plan, places, drops=CAPACITY_DROPS):
    """The fewest parts known (cached by :func:`record_failing_count`) to fail a seeded
    drop of ``plan``: its capacity is below it.  None when none is known."""
    key = _capacity_key(plan, drops) + ":fails"
    return _cached_capacity(_read_cache(), key, places)


def record_failing_count(plan, places, n, drops=CAPACITY_DROPS):
    """Cache that a seeded drop of ``n`` parts of ``plan`` failed (the capacity is below
    ``n``), checked when read as a capacity is; a smaller count replaces a larger one."""
    known = failing_count(plan, places, drops)
    if known is None or n < known:
        key = _capacity_key(plan, drops) + ":fails"
        _write_cache(key, _capacity_record(key, n, places))


# ------------------------------------------------------------------ continuous feeder


#: Transport pushes tried, fastest first (relative to the squeeze strength).
TRANSPORTS = (1.0, 0.5, 0.25)


def plan_feeder(
    part: Part, device, options: PlanOptions | None = None, transport=None
) -> FeederPlan:
    """Lay Goldberg's squeeze plan for ``part`` out as zones along the device's x axis.

    ``transport`` is the push along the lane relative to the squeeze strength (a squeeze
    line holds the part against the push's normal component).  By default the fastest
    of ``TRANSPORTS`` whose outlet orientation is unique: a part has to cross the device
    no faster than it turns onto the line.  On a binary array a push below 1 is dithered
    over the pixels by the compiler (the notes give the realised error).

    Raises
    ------
    PlanningError
        When the part has no orienting squeeze plan, the device cannot approximate the
        layout, or no transport gives a unique outlet orientation.
    """
    if transport is not None:
        return _plan_feeder(part, device, options, float(transport))
    reasons = []
    for tr in TRANSPORTS:
        try:
            return _plan_feeder(part, device, options, tr)
        except PlanningError as exc:
            reasons.append(f"transport {tr:g}: {exc}")
    raise PlanningError(
        "feed: no transport push gives one outlet orientation (" + "; ".join(reasons) + ")"
    )


def _outlet_orientations(part, realised, dev, inlet, transit, seed, n):
    """``(orientations, n)``: where ``n`` parts, one at a time (no contacts) from random
    states at the inlet, leave the lane's outlet.

    Raises
    ------
    PlanningError
        When some part does not reach the outlet in 1.5 transit times.
    """
    ws, r = dev.workspace, part.mass.radius
    rng = np.random.default_rng(seed)
    th = rng.uniform(0.0, 2.0 * math.pi, n)
    ys = rng.uniform(ws.ymin + r, ws.ymax - r, n)
    cents = np.column_stack([np.full(n, inlet), ys])
    res = simulate(realised, part, part.pose_from_centroid(cents, th), 1.5 * transit,
                   dev.dynamics, PLANNING_SETTLE, stop_when_settled=False, record=True)
    outlet = []
    for traj in res.trajectories:
        cx = part.centroid_world(traj[:, 1:4])[:, 0]
        hit = np.flatnonzero(cx >= ws.xmax - r)
        if hit.size:
            outlet.append(traj[hit[0], 3])
    if len(outlet) < n:
        raise PlanningError(
            f"feed: {n - len(outlet)} of {n} parts did not reach the outlet in "
            f"{1.5 * transit:.1f} s"
        )
    return outlet, n


def _lane_lines(angles, step_deg):
    """The plan's squeeze-line angles (rad, relative to its first) turned as a whole, in
    steps of ``step_deg``, so that every line leans least from the lane (+x): in
    (-pi / 2, pi / 2].

    Raises
    ------
    PlanningError
        When some line would lean more than 60 deg: parts are not transported along it.
    """
    def lean(phi):
        return np.remainder(angles - angles[0] + phi + 0.5 * math.pi, math.pi) - 0.5 * math.pi

    best = None
    for phi in np.radians(np.arange(0.0, 180.0, step_deg)):
        worst = np.abs(lean(phi)).max()
        if best is None or worst < best[0]:
            best = (worst, phi)
    lean_max, phi = best
    if lean_max > math.radians(60.0):
        raise PlanningError(
            f"feed: the plan needs a squeeze line {math.degrees(lean_max):.0f} deg from the lane; "
            "parts cannot be transported along it"
        )
    return lean(phi)


def _plan_feeder(part, device, options, transport):
    from ..analysis.equilibria import squeeze_analysis
    from .families import orienting_plan

    opts = options or PlanOptions()
    dev = device if isinstance(device, DeviceProfile) else load_device(device)
    analysis = squeeze_analysis(part)
    period, k, func, goldberg = orienting_plan(part, analysis, "feed")
    lines = _lane_lines(np.asarray(goldberg.angles, dtype=float), dev.line_angle_step_deg)
    ws = dev.workspace
    m = dev.force_per_area
    r = part.mass.radius
    length = ws.xmax - ws.xmin
    inlet = ws.xmin + 2.0 * r
    edges = np.concatenate(
        [[ws.xmin], inlet + (length - 2.0 * r) * np.arange(1, len(lines) + 1) / len(lines)]
    )
    edges[-1] = ws.xmax
    centre = DeviceContext(dev).centre
    y = float(centre[1])
    zone_fields = []
    for i, a in enumerate(lines):
        x0 = edges[i]
        zone_fields.append(
            Squeeze(float(a), (float(x0), y), m)
            + Constant((transport * m * math.cos(a), transport * m * math.sin(a)))
        )
        y += (edges[i + 1] - x0) * math.tan(a)
        if not (ws.ymin + r <= y <= ws.ymax - r):
            raise PlanningError(
                "feed: the zones' squeeze lines leave the device; it is too short for the plan"
            )
    field = Zoned(edges, zone_fields, ws.ymin, ws.ymax)
    exact = True
    realised = field
    notes = [
        f"feeder: {len(lines)} zone(s) along +x with squeeze lines at "
        f"{', '.join(f'{math.degrees(a):.0f}' for a in lines)} deg and a transport push of "
        f"{transport:g} x the squeeze strength"
    ]
    if not dev.realises_any_field:
        try:
            compiled = compile_field(field, single_command(dev))
        except NotRealisableError:
            compiled = compile_field(field, single_command(dev), nearest=True)
        exact = compiled.exact
        realised = compiled.realised
        if not exact:
            notes.append(
                f"{dev.name} approximates the layout (realised rms error "
                f"{compiled.errors.get('relative_rms', float('nan')):.2f} of full force)"
            )
    speed = dev.dynamics.translational_mobility * transport * m
    transit = length / speed
    _, ang_tol = plan_tolerances(part, opts)
    outlet, n = _outlet_orientations(part, realised, dev, inlet, transit, opts.seed + 7,
                                     max(24, opts.duration_samples))
    period = 2.0 * math.pi / k
    ref = float(np.remainder(outlet[0], period))
    spread = np.abs(np.remainder(np.asarray(outlet) - ref + 0.5 * period, period) - 0.5 * period)
    if spread.max() > 2.0 * ang_tol:
        raise PlanningError(
            f"feed: parts leave the outlet in more than one orientation (spread "
            f"{math.degrees(spread.max()):.1f} deg)"
        )
    notes.append(
        f"outlet orientation {math.degrees(ref):.1f} deg modulo {math.degrees(period):.0f} "
        "deg from "
        f"{n} single-part runs; transit about {transit:.1f} s"
    )
    return FeederPlan(part, dev, field, realised, ref, k, 2.0 * ang_tol, exact, transit, notes)

