"""The ``pff`` command line: one console script with subcommands.

JSON outputs are contracts (``msg_docs/cli.md``).  Errors are one line on stderr and
exit code 2 (``--debug`` shows the traceback).
"""

from __future__ import annotations

import argparse
import functools
import json
import math
import os
import sys
from pathlib import Path

import numpy as np

from .argtypes import (
    CLEARANCE,
    COUNT,
    FEED_DURATION,
    FEED_RATE,
    FINITE,
    FRACTION,
    FRAMES,
    MAX_FEED_DURATION,
    MAX_FEED_RATE,
    NONNEGATIVE,
    PARTS,
    POSITIVE,
    RUNS,
    SEED,
    STARTS,
    TRIALS,
)
from .core.devices import DEFAULT_DEVICE
from .core.library import default_part_name, load_part, part_library
from .progress import Progress


def _emit(args, obj, text):
    if getattr(args, "json", False):
        print(json.dumps(obj))
    else:
        print(text)


def _load_strategy(path):
    """A strategy file, refused in one line when its part cannot fit its device (a part
    in millimetres where metres are expected)."""
    from .core.execution import strategy_workspace
    from .core.strategy import Strategy

    try:
        with open(path, encoding="utf-8") as fh:
            strategy = Strategy.loads(fh.read())
    except OSError as exc:
        raise ValueError(f"cannot read strategy {path}: {exc.strerror}") from None
    too_big = strategy_workspace(strategy).fit_refusal(strategy.part, strategy.device)
    if too_big:
        raise ValueError(too_big)
    return strategy


#: A part larger than this (m) is taken for one given in millimetres.
MAX_PART_SIZE = 1.0


def _load_sized_part(spec):
    """A part for the commands without a device (``equilibria``): refused in one line
    when it is over a metre across - coordinates in millimetres, most likely."""
    part = load_part(spec)
    size = 2.0 * part.mass.radius
    if size > MAX_PART_SIZE:
        raise ValueError(
            f"part {part.name} is {size:.3g} m across: are the coordinates in millimetres? "
            "parts are in metres"
        )
    return part


# ------------------------------------------------------------------ subcommands
def cmd_parts(args):
    names, default = part_library()
    rows = []
    for name, desc in names.items():
        p = load_part(name)
        rows.append(
            {
                "name": name,
                "description": desc,
                "vertices": p.n_vertices,
                "area_m2": p.mass.area,
                "radius_m": p.mass.radius,
                "symmetry_order": p.symmetry_order(),
                "default": name == default,
            }
        )
    width = max(len(r["name"]) for r in rows)
    text = "\n".join(
        f"{'*' if r['default'] else ' '} {r['name']:<{width}} {r['vertices']:>5} vertices  "
        f"r_P {r['radius_m'] * 1e3:6.3f} mm  k={r['symmetry_order']:<3} {r['description']}"
        for r in rows
    )
    _emit(args, {"parts": rows}, text + "\n(* default)")
    return 0


def cmd_equilibria(args):
    from .core.equilibria import elliptic_equilibria, radial_squeeze_equilibria, squeeze_analysis

    part = _load_sized_part(args.part)
    a = args.angle_rad if args.angle_rad is not None else math.radians(args.angle)
    if args.angle_rad is not None and abs(args.angle_rad) > 2 * math.pi:
        print(f"pff: warning: --angle-rad {args.angle_rad:g} is more than a full turn (2 pi); "
              "degrees are --angle", file=sys.stderr)
    if args.field == "squeeze":
        an = squeeze_analysis(part)
        if an.neutral:
            raise ValueError(f"part {part.name} is neutral in a squeeze: no isolated equilibria")
        eqs = [
            (math.fmod(a + e.psi, 2 * math.pi) % (2 * math.pi), e.offset, e.stable)
            for e in an.equilibria
        ]
    elif args.field == "radial-squeeze":
        if args.delta is None or not args.delta > 0:
            raise ValueError("--field radial-squeeze needs --delta D > 0")
        eqs = [(e.psi, e.offset, e.stable) for e in radial_squeeze_equilibria(part, args.delta, a)]
    else:
        if not args.gains:
            raise ValueError("--field elliptic needs --gains a b")
        found, neutral = elliptic_equilibria(part, args.gains, a)
        if neutral:
            raise ValueError(
                f"part {part.name} is neutral in this elliptic field (isotropic second moments)"
            )
        eqs = [(e.psi, 0.0, e.stable) for e in found]
    eqs.sort(key=lambda e: e[0])
    out = {
        "equilibria": [
            {"theta": float(t), "offset": float(o), "stable": bool(s)} for t, o, s in eqs
        ]
    }
    text = "\n".join(
        f"theta {math.degrees(t):9.4f} deg  offset {o * 1e3:+.6f} mm  "
        f"{'stable' if s else 'unstable'}"
        for t, o, s in eqs
    )
    _emit(args, out, f"{part.name} in {args.field} at {math.degrees(a):.2f} deg:\n{text}")
    return 0


def cmd_orient(args):
    import time

    import scipy.spatial  # noqa: F401 - loaded once here, not inside the first part's time

    from .core.orienting import orient

    results = []
    for spec in args.parts:
        start = time.perf_counter()
        part = _load_sized_part(spec)
        o = orient(
            part,
            args.model,
            None if args.min_clearance is None else math.radians(args.min_clearance),
        )
        results.append(
            {
                "part": spec,
                "model": o.model,
                "symmetry_order": o.symmetry_order,
                "angles": [float(a) for a in o.plan.angles],
                "final": o.plan.final_theta,
                "clearance": o.plan.clearance,
                "time_s": time.perf_counter() - start,
            }
        )
    lines = []
    for r in results:
        angles = ", ".join(f"{math.degrees(a):.3f}" for a in r["angles"])
        lines.append(
            f"{r['part']} ({r['model']}, symmetry {r['symmetry_order']}): squeeze at "
            f"[{angles}] deg -> {math.degrees(r['final']):.3f} deg mod "
            f"{360 / math.lcm(r['symmetry_order'], 2):g}, clearance "
            f"{math.degrees(r['clearance']):.3f} deg, {r['time_s'] * 1e3:.1f} ms"
        )
    _emit(args, {"results": results}, "\n".join(lines))
    return 0


def cmd_plan(args):
    from .core.devices import load_device
    from .core.planner import PlanOptions, plan

    part = load_part(args.part or default_part_name())
    device = load_device(args.device)
    opts = PlanOptions(
        verify=not args.no_verify,
        trials=args.trials,
        seed=args.seed,
        goal=args.goal,
        **(
            {}
            if args.min_clearance is None
            else {"min_clearance": math.radians(args.min_clearance), "clearance_required": True}
        ),
    )
    bar = Progress("plan", not args.json)
    result = plan(part, device=device, family=args.family, options=opts, progress=bar)
    bar.done()
    s = result.strategy
    if args.output:
        with open(args.output, "w", encoding="utf-8") as fh:
            fh.write(s.dumps(indent=1))
    if args.json:
        print(s.dumps())
        return 0
    print(
        f"{part.name} on {s.device}: family {s.family}, {len(s.steps)} steps, "
        f"{s.total_duration:.2f} s simulated"
    )
    print(f"  ({s.time_basis()})")
    for i, st in enumerate(s.steps):
        print(f"  {i + 1}. {st.duration:8.2f} s  {json.dumps(st.field.to_json())}")
    print(f"  predicted: {s.predicted.describe()}")
    reach = s.metadata.get("reachable", {}).get("poses", [])
    shares = {tuple(p["pose"]): p["share"] for p in reach}
    for pose in s.predicted.poses:
        share = shares.get(tuple(float(v) for v in pose))
        print(
            f"  predicted pose x {pose[0] * 1e3:+.4f} mm  y {pose[1] * 1e3:+.4f} mm  "
            f"theta {math.degrees(pose[2]):.3f} deg (mod {360 / s.predicted.symmetry_order:g})"
            + ("" if share is None else f"  share {share:.1%}")
        )
    clearance = s.metadata.get("clearance")
    if clearance:
        print(
            f"  clearance: {math.degrees(clearance['min']):.3f} deg of orientation error "
            + ("before every step" if s.family == "push" else "before every squeeze")
        )
    if s.metadata.get("complete") is False:
        print(f"  incomplete: {s.metadata.get('reason')}")
    if result.verification:
        v = result.verification
        print(
            f"  verified: {v.successes}/{v.trials} random starts, worst error "
            f"{v.worst_position_error * 1e3:.4f} mm / {math.degrees(v.worst_angle_error):.3f} deg"
        )
    for note in result.notes:
        print(f"  note: {note}")
    if args.output:
        print(f"strategy written to {args.output}")
    return 0


def cmd_simulate(args):
    from .core.execution import execute, run_report

    strategy = _load_strategy(args.strategy)
    if not args.start:
        raise ValueError("give at least one --start x y theta")
    starts = np.array(args.start, dtype=float)  # finite: argparse checked each value
    from .core.execution import strategy_workspace

    ws = strategy_workspace(strategy)
    inside = ws.contains(strategy.part.centroid_world(starts))
    if not inside.all():
        k = int(np.flatnonzero(~inside)[0])
        raise ValueError(
            f"--start {' '.join(f'{v:g}' for v in starts[k])} puts the part's centroid outside "
            f"{strategy.device}'s area (x {ws.xmin * 1e3:g} to {ws.xmax * 1e3:g} mm, y "
            f"{ws.ymin * 1e3:g} to {ws.ymax * 1e3:g} mm; --start is in metres and radians)"
        )
    final, results = execute(strategy, starts)
    before = sum(s.duration for s in strategy.steps[:-1])
    last = results[-1]
    settle = [
        None if not ok else float(before + t) for ok, t in zip(last.settled, last.settle_times)
    ]
    out = {"final": final.tolist(), "settle_times": settle}
    text, _ = run_report(strategy, starts, final,
                         f"{strategy.family} strategy on the ideal fields, {len(starts)} start(s)")
    _emit(args, out, text)
    return 0


def cmd_verify(args):
    from .core.verification import verify

    strategy = _load_strategy(args.strategy)
    bar = Progress("verify", not args.json)
    v = verify(strategy, trials=args.trials, seed=args.seed, progress=bar)
    bar.done()
    _emit(
        args,
        v.to_json(),
        f"{v.successes}/{v.trials} random starts reached the predicted pose; worst error "
        f"{v.worst_position_error * 1e3:.4f} mm, {math.degrees(v.worst_angle_error):.3f} deg",
    )
    return 0 if v.success_rate == 1.0 else 1


def cmd_demo(args):
    from .main_job import run_main_job

    out = run_main_job(
        part_name=args.part,
        device_name=args.device,
        starts=args.starts,
        seed=args.seed,
        picture=args.output or None,
        progress=Progress("demo", not args.json),
    )
    if args.json:
        print(json.dumps(out))
    else:
        print(out["summary"])
    return 0 if out["all_within_tolerance"] else 1


def parse_field(spec):
    """A field from JSON text, a JSON file, or a shorthand: squeeze[:DEG], skewed[:DEG],
    radial, coarse_radial, linear_radial, elliptic (centred at the origin, unit strength)."""
    from .core.fields import (
        CoarseRadial,
        Elliptic,
        LinearRadial,
        Radial,
        Skewed,
        Squeeze,
        field_from_json,
    )

    text = spec.strip()
    if text.startswith("{"):
        try:
            return field_from_json(json.loads(text))
        except json.JSONDecodeError as exc:
            raise ValueError(f"--field: invalid JSON: {exc.msg}") from None
    name, _, arg = text.partition(":")
    try:
        angle = math.radians(float(arg)) if arg else 0.0
    except ValueError:
        raise ValueError(f"--field {spec}: the angle after ':' must be a number of degrees, "
                         f"got {arg!r}") from None
    if not math.isfinite(angle):
        raise ValueError(f"--field {spec}: the angle must be finite")
    short = {
        "squeeze": lambda: Squeeze(angle),
        "skewed": lambda: Skewed(angle, (0, 0), -2 / 3),
        "radial": Radial,
        "coarse_radial": CoarseRadial,
        "linear_radial": lambda: LinearRadial((0, 0), 500.0),
        "elliptic": lambda: Elliptic((0, 0), (500.0, 1000.0), angle),
    }
    if name in short:
        return short[name]()
    try:
        with open(text, encoding="utf-8") as fh:
            return field_from_json(json.load(fh))
    except OSError:
        raise ValueError(
            f"--field: {spec!r} is neither JSON, a file, nor one of {', '.join(short)}"
        ) from None


def cmd_devices(args):
    from .core.devices import DEFAULT_DEVICE, device_names, load_device

    rows = [dict(load_device(n).summary(), default=n == DEFAULT_DEVICE) for n in device_names()]
    text = "\n".join(
        f"{'*' if r['default'] else ' '} {r['name']:<16} {r['kind']:<6} {r['control']:<6} "
        f"{r['magnitude']:<10} {r['description']}"
        for r in rows
    )
    _emit(args, {"devices": rows}, text + "\n(* default)")
    return 0


def cmd_compile(args):
    from .core.compiler import compile_field
    from .core.devices import load_device

    device = load_device(args.device)
    field = parse_field(args.field)
    compiled = compile_field(field, device, s=args.s, nearest=args.nearest)
    out = compiled.summary()
    if args.plot:
        from .viz import plot_command_map

        plot_command_map(compiled, args.plot)
        out["picture"] = args.plot
    err = compiled.errors
    # what is exact is the decomposition into actuator commands; the realised (pixel)
    # field still differs from the ideal one, by the vector error
    text = (
        f"{field.type_name} field on {device.name}: command decomposition "
        f"{'exact' if compiled.exact else 'approximated'} (realisation rms "
        f"{err.get('realisation_rms', float('nan')):.3g}); realised field vs the ideal field: "
        f"rms vector error {err.get('rms_vector_error', float('nan')):.3g} "
        f"({100 * err.get('relative_rms', float('nan')):.3g} % relative); scale "
        f"{compiled.scale:.4g}, command {list(compiled.command.shape)} {list(compiled.labels)}\n"
        + "\n".join(f"  {k}: {v}" for k, v in err.items())
    )
    _emit(args, out, text)
    return 0


def cmd_plot(args):
    from . import viz

    kind = args.kind
    out = args.output or f"pff_{kind}.png"
    if kind == "architecture":
        viz.plot_architecture(out)
    elif kind == "field":
        part = load_part(args.part or default_part_name())
        field = parse_field(args.field or "squeeze")
        viz.plot_field(part, field, args.pose or [0.0, 0.0, 0.3], out)
    elif kind == "squeeze":
        viz.plot_squeeze_functions(load_part(args.part or default_part_name()), out)
    elif kind == "potential":
        names = [args.part] if args.part else ["s_part_10", "s_part_5", "s_part_1"]
        viz.plot_potential_moment([load_part(n) for n in names], out)
    elif kind == "command":
        from .core.compiler import compile_field
        from .core.devices import DEFAULT_DEVICE, load_device

        dev = load_device(args.device or DEFAULT_DEVICE)
        viz.plot_command_map(
            compile_field(parse_field(args.field or "squeeze"), dev, nearest=True), out
        )
    elif kind == "run":
        return _plot_run(args, out)
    elif kind == "vocabulary":
        from .core.devices import load_device
        from .core.partial import vocabulary_equilibria
        from .core.plan_context import DeviceContext

        dev = load_device(args.device or "vibratory_plate")
        part = load_part(args.part or "plate_trapezoid")
        nodes = vocabulary_equilibria(part, DeviceContext(dev), starts=args.starts,
                                      seed=args.seed)
        viz.plot_vocabulary(part, dev, nodes, out)
    elif kind == "sorting":
        from .core.devices import load_device
        from .core.sorting import fig1_sorter, plan_sorting

        ws = load_device("ideal").workspace
        small, large = load_part(args.part or "chip_1x1mm"), load_part(args.part2 or "die_3x3mm")
        vocabulary, regions = fig1_sorter(small, large, ws)
        result = plan_sorting([small, large], regions, vocabulary, ws, starts=12, seed=args.seed)
        if not result.sorted:
            raise ValueError(f"no sorting sequence found (best {result.success})")
        rng = np.random.default_rng(args.seed)
        starts = [
            ws.random_starts(small, args.starts, rng),
            ws.random_starts(large, args.starts, rng),
        ]
        viz.plot_sorting([small, large], result.sequence, starts, out, ws)
    _emit(args, {"picture": out}, f"picture written to {out}")
    return 0


def _run_strategy(args, progress=None):
    from .core.execution import execute, realised_fields, strategy_workspace

    strategy = _load_strategy(args.strategy)
    ws = strategy_workspace(strategy)
    if strategy.family == "batch":
        # many parts at once, with contacts: --starts is the number of parts dropped
        from .core.batch import batch_plan_from_strategy, run_batch

        bp = batch_plan_from_strategy(strategy)
        out = run_batch(bp, args.starts, seed=args.seed, record=True, progress=progress)
        return strategy, out.starts, out.final, out.trajectories, bp.realised, ws
    starts = ws.random_starts(strategy.part, args.starts, np.random.default_rng(args.seed))
    fields = realised_fields(strategy)
    final, runs = execute(strategy, starts, fields=fields, record=True, progress=progress)
    return strategy, starts, final, [r.trajectories for r in runs], fields, ws


def _plot_run(args, out):
    from .core.fields import field_label
    from .viz import free_line_of, plot_run

    if not args.strategy:
        raise ValueError("pff plot run needs --strategy FILE")
    strategy, starts, final, runs, fields, ws = _run_strategy(args)
    labels = [
        (field_label(s.field), f if f is not None else s.field)
        for s, f in zip(strategy.steps, fields or [None] * len(strategy.steps))
    ]
    plot_run(
        strategy.part,
        labels,
        starts,
        final,
        runs,
        out,
        extent=(ws.xmin, ws.ymin, ws.xmax, ws.ymax),
        predicted=strategy.predicted.poses if strategy.predicted else None,
        free_line=free_line_of(strategy.predicted),
        title=f"{strategy.family} strategy on {strategy.device}",
    )
    _emit(args, {"picture": out}, f"picture written to {out}")
    return 0


def cmd_animate(args):
    from .viz import animate_run

    bar = Progress("animate: simulating", not args.json)
    strategy, starts, final, runs, fields, ws = _run_strategy(args, bar)
    bar.done()
    bar = Progress(f"animate: drawing {args.frames} frames", not args.json)
    animate_run(
        strategy.part,
        strategy,
        runs,
        args.output,
        fields=fields,
        frames=args.frames,
        extent=(ws.xmin, ws.ymin, ws.xmax, ws.ymax),
        progress=bar,
    )
    bar.done()
    _emit(args, {"animation": args.output}, f"animation written to {args.output}")
    return 0


def cmd_batch(args):
    from .core.batch import plan_batch, run_batch
    from .core.devices import DEFAULT_DEVICE, load_device
    from .core.planner import PlanOptions

    part = load_part(args.part)
    device = load_device(args.device or DEFAULT_DEVICE)
    bar = Progress("batch: planning and measuring the capacity", not args.json)
    bp = plan_batch(part, device, PlanOptions(seed=args.seed), progress=bar)
    bar.done()
    n = args.parts if args.parts is not None else bp.capacity or 1
    bar = Progress(f"batch: {n} parts with contacts", not args.json)
    out = run_batch(bp, n, seed=args.seed, record=bool(args.plot or args.gif), progress=bar)
    bar.done()
    s = bp.strategy
    if args.output:
        with open(args.output, "w", encoding="utf-8") as fh:
            fh.write(s.dumps(indent=1))
    pictures = _batch_pictures(args, s, bp, out, device.workspace)
    if args.json:
        print(
            json.dumps(
                {
                    "part": part.name,
                    "device": device.name,
                    "parts": int(n),
                    "cells": bp.cells,
                    "final": out.final.tolist(),
                    "oriented": out.oriented.tolist(),
                    "max_overlap_m2": out.max_overlap_m2,
                    "strategy": s.to_json(),
                }
            )
        )
        return 0 if out.oriented.all() else 1
    lines = [f"{part.name} on {device.name}: {n} parts dropped at random (seed {args.seed})"]
    lines += [f"  {note}" for note in bp.notes]
    if bp.capacity is not None and n > bp.capacity:
        lines.append(
            f"  warning: {n} parts are more than the tested capacity {bp.capacity}: some may "
            "share a cell"
        )
    for i, (st, f, ok, jam) in enumerate(zip(out.starts, out.final, out.oriented, out.jammed)):
        state = (
            "singulated and oriented"
            if ok
            else "JAMMED (shares a cell)"
            if jam
            else "MISSED (between cells)"
        )
        lines.append(
            f"  part {i + 1:3d}: ({st[0] * 1e3:+7.3f}, {st[1] * 1e3:+7.3f}) mm "
            f"{math.degrees(st[2]):6.1f} deg"
            f" -> ({f[0] * 1e3:+7.3f}, {f[1] * 1e3:+7.3f}) mm {math.degrees(f[2]):7.2f} deg  "
            f"cell {out.cell[i] + 1:3d}  {state}"
        )
    lines.append(f"result: {out.summary()}; largest overlap {out.max_overlap_m2 * 1e6:.4f} mm^2")
    lines += [f"picture written to {p}" for p in pictures]
    print("\n".join(lines))
    return 0 if out.oriented.all() else 1


def _batch_pictures(args, strategy, bp, out, ws):
    from .core.fields import field_label

    written = []
    extent = (ws.xmin, ws.ymin, ws.xmax, ws.ymax)
    if args.plot:
        from .viz import free_line_of, plot_run

        labels = [(field_label(st.field), f) for st, f in zip(strategy.steps, bp.realised)]
        plot_run(
            strategy.part,
            labels,
            out.starts,
            out.final,
            out.trajectories,
            args.plot,
            extent=extent,
            predicted=strategy.predicted.poses,
            free_line=free_line_of(strategy.predicted),
            cells=bp.trap.field,
            title=f"{len(out.final)} x {strategy.part.name} on {strategy.device}: {out.summary()}",
        )
        written.append(args.plot)
    if args.gif:
        from .viz import animate_run

        bar = Progress("batch: drawing the animation", not args.json)
        animate_run(
            strategy.part,
            strategy,
            out.trajectories,
            args.gif,
            fields=bp.realised,
            extent=extent,
            cells=bp.trap.field,
            progress=bar,
        )
        bar.done()
        written.append(args.gif)
    return written


def cmd_feed(args):
    from .core.batch import plan_feeder, run_feeder
    from .core.devices import DEFAULT_DEVICE, load_device
    from .core.planner import PlanOptions

    part = load_part(args.part)
    device = load_device(args.device or DEFAULT_DEVICE)
    fp = plan_feeder(part, device, PlanOptions(seed=args.seed))
    bar = Progress("feed", not args.json)
    out = run_feeder(
        fp, args.rate, args.duration, seed=args.seed, record=bool(args.gif), progress=bar
    )
    bar.done()
    if args.gif:
        from .viz import animate_feed

        bar = Progress("feed: drawing the animation", not args.json)
        animate_feed(fp, out, args.gif, progress=bar)
        bar.done()
    if args.json:
        print(
            json.dumps(
                {
                    "part": part.name,
                    "device": device.name,
                    "entered": out.entered,
                    "delivered": out.delivered,
                    "oriented": out.oriented,
                    "jammed": out.jammed,
                    "throughput_per_min": out.throughput_per_min,
                    "field": fp.field.to_json(),
                }
            )
        )
        return 0
    lines = [
        f"{part.name} feeder on {device.name}: {args.rate:g} parts/min for {args.duration:g} "
        f"s (seed {args.seed})"
    ]
    lines += [f"  {note}" for note in fp.notes]
    lines.append(
        f"result: {out.entered} entered, {out.delivered} delivered ({out.oriented} in the outlet "
        f"orientation, {out.delivered - out.oriented} not), {out.jammed} jammed; throughput "
        f"{out.throughput_per_min:.1f} parts/min; largest overlap {100 * out.max_overlap:.2f} "
        "% of a part"
    )
    if args.gif:
        lines.append(f"animation written to {args.gif}")
    print("\n".join(lines))
    return 0


def cmd_analyse(args):
    from .core.analysis import analyse
    from .core.devices import DEFAULT_DEVICE, load_device

    dev = load_device(args.device or DEFAULT_DEVICE)
    ws = dev.workspace
    if 2 * args.radius >= min(ws.xmax - ws.xmin, ws.ymax - ws.ymin):
        raise ValueError(
            f"--radius {args.radius:g} m: a part of that radius does not fit {dev.name} "
            f"({(ws.xmax - ws.xmin) * 1e3:g} mm x {(ws.ymax - ws.ymin) * 1e3:g} mm) - is it in "
            "millimetres? parts are in metres")
    rep = analyse(parse_field(args.field), ws, args.radius)
    _emit(args, rep.to_json(), "\n".join(f"{k}: {v}" for k, v in rep.to_json().items()))
    return 0


def cmd_robustness(args):
    from .core.robustness import Uncertainty, monte_carlo

    strategy = _load_strategy(args.strategy)
    unc = Uncertainty(
        vertex_tol=args.vertex_tol,
        magnitude_error=args.magnitude_error,
        direction_error=args.direction_error,
        dead_fraction=args.dead_fraction,
        stuck_fraction=args.stuck_fraction,
        command_loss=args.command_loss,
    )
    from .core.distributed import work_executor

    bar = Progress("monte carlo", not args.json)
    with work_executor(args.jobs, args.scheduler) as executor:
        rep = monte_carlo(
            strategy,
            unc,
            runs=args.runs,
            groups=max(1, min(50, args.runs // 20)),
            seed=args.seed,
            progress=bar,
            executor=executor,
        )
    bar.done()
    _emit(
        args,
        rep.to_json(),
        f"success {rep.success_probability:.3f} (95% CI {rep.ci_low:.3f}-{rep.ci_high:.3f}) "
        f"over {rep.runs} runs; worst error {rep.worst_position_error * 1e3:.4f} mm, "
        f"{math.degrees(rep.worst_angle_error):.2f} deg",
    )
    return 0


def _add_cluster_options(s):
    g = s.add_mutually_exclusive_group()
    g.add_argument("--jobs", type=COUNT, help="local worker processes (default: one per core; "
                   "1: in this process)")
    g.add_argument("--scheduler", help="address of a running Dask scheduler, tcp://HOST:PORT")


def cmd_catalogue(args):
    from tqdm import tqdm

    from .core.catalogue import RESULTS, catalogue_entries, finished, run_catalogue, summary
    from .core.distributed import work_executor

    entries = catalogue_entries(args.parts)
    device = args.device
    options = {"trials": args.trials, "seed": args.seed}
    done, warnings = finished(args.output)  # read once, not once per part
    for w in warnings:
        print(f"pff catalogue: warning: {w}", file=sys.stderr)
    with work_executor(args.jobs, args.scheduler) as executor:
        bar = tqdm(total=len(entries), desc="catalogue", unit="part", disable=args.json)
        bar.update(sum(e.name in done for e in entries))

        def progress(line):
            bar.update(1)
            bar.set_postfix_str(f"{line['part']}: {line['status']}")

        try:
            lines = run_catalogue(entries, args.output, device, args.family, options,
                                  executor, progress, done)
        finally:
            bar.close()
    count = summary(lines)
    results = str(Path(args.output) / RESULTS)
    if args.json:
        print(json.dumps({"parts": count["parts"], "planned": count["planned"],
                          "refused": count["refused"] + count["failed"], "results": results}))
        return 0
    print(f"{'part':<16} {'status':<8} {'family':<9} {'steps':>5} {'duration s':>10} "
          f"{'verified':>8} {'time s':>7}")
    for line in lines:
        rate = line.get("verification_rate")
        print(f"{line['part']:<16} {line['status']:<8} {line.get('family', ''):<9} "
              f"{line.get('steps', ''):>5} {line.get('total_duration', float('nan')):>10.2f} "
              f"{'' if rate is None else f'{rate:.1%}':>8} "
              f"{line.get('planning_time_s', float('nan')):>7.1f}")
        if line["status"] != "planned":
            print(f"  {line['reason'][:200]}")
    print(f"{count['planned']} planned, {count['refused']} refused, {count['failed']} failed "
          f"of {count['parts']}; results in {results}")
    return 0


def _checkout_benchmarks():
    """The ``benchmarks`` package of the source checkout this pff_ros comes from (an
    editable install: ``benchmarks/`` beside ``pff_ros/``), or of the current folder."""
    import importlib

    here = Path(__file__).resolve().parent.parent
    for root in (here, Path.cwd()):
        if (root / "benchmarks" / "run.py").is_file():
            if str(root) not in sys.path:
                sys.path.insert(0, str(root))
            return importlib.import_module("benchmarks.run")
    raise ValueError(
        f"pff bench runs the benchmarks of a source checkout (benchmarks/ beside pff_ros/); "
        f"this pff_ros is installed from {here}, which has none: run pff from a clone of the "
        "repository (pip install -e CLONE) or from the clone's folder"
    )


def cmd_bench(args):
    bench = _checkout_benchmarks()
    argv = (
        (["--quick"] if args.quick else [])
        + (["--json"] if args.json else [])
        + (["--only", *args.only] if args.only else [])
    )
    return bench.main(argv)


# ------------------------------------------------------------------ parser
def build_parser():
    p = argparse.ArgumentParser(
        prog="pff",
        description=(
            "Programmable force fields for distributed manipulation (Böhringer, Donald, "
            "MacDonald 1999). "
            "A part on an actuator array moves under a force field; sequences of fields bring "
            "it from any "
            "start pose to one known pose with no sensing.  Units: metres, seconds, radians."
        ),
        epilog="PART is a library name (see `pff parts`) or a JSON/YAML file "
        '{"polygons": [[[x, y], ...]]}.',
    )
    p.add_argument("--debug", action="store_true", help="show tracebacks on errors")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")
    # every subcommand's help shows its defaults
    sub.add_parser = functools.partial(
        sub.add_parser, formatter_class=argparse.ArgumentDefaultsHelpFormatter
    )

    s = sub.add_parser("parts", help="list the part library")
    s.add_argument("--json", action="store_true")
    s.set_defaults(func=cmd_parts)

    s = sub.add_parser(
        "equilibria",
        help="orientation equilibria of a part in a field",
        description="Every orientation equilibrium theta in [0, 2 pi) of the part (rotation of "
        "its body frame) in a field through the origin; offset is the centroid's "
        "signed distance from the squeeze line, positive on its left.",
    )
    s.add_argument("part")
    s.add_argument("--field", choices=["squeeze", "radial-squeeze", "elliptic"], default="squeeze")
    g = s.add_mutually_exclusive_group()
    g.add_argument("--angle", type=FINITE, default=0.0,
                   help="squeeze line (or elliptic axis) angle, degrees (as in squeeze:DEG)")
    g.add_argument("--angle-rad", type=FINITE, help="the same angle in radians")
    s.add_argument("--delta", type=POSITIVE, help="squeeze weight of R + delta S (radial-squeeze)")
    s.add_argument(
        "--gains", type=POSITIVE, nargs=2, metavar=("A", "B"), help="elliptic gains (N/m^3)"
    )
    s.add_argument("--json", action="store_true")
    s.set_defaults(func=cmd_equilibria)

    s = sub.add_parser(
        "plan", help="plan a sensorless strategy (prints strategy JSON with --json)"
    )
    s.add_argument("part", nargs="?", help="default: the library default part")
    s.add_argument(
        "--family",
        default="auto",
        choices=["auto", "squeeze", "radial", "elliptic", "ufo", "grammar", "batch"],
    )
    s.add_argument("--device", default=DEFAULT_DEVICE,
                   help="device profile (see msg_docs/devices.md); the same default as pff demo")
    s.add_argument(
        "--goal",
        default="pose",
        choices=["pose", "orientation"],
        help="a unique pose, or a unique orientation with the position free where the device "
        "cannot fix it (row-controlled arrays); out of reach: the best reachable result, "
        "metadata.complete false",
    )
    s.add_argument(
        "--min-clearance",
        type=CLEARANCE,
        metavar="DEG",
        help="orientation error (degrees) the plan must tolerate before every squeeze "
        "(push plans: every step after the first), with up to two extra steps spent on it; "
        "a part that cannot keep it fails naming the largest it can.  Default: 2 where two "
        "extra steps buy it, else the most within reach (said in the notes); 0: the "
        "shortest plan",
    )
    s.add_argument("--trials", type=TRIALS, default=200, help="verification starts")
    s.add_argument("--seed", type=SEED, default=0)
    s.add_argument("--no-verify", action="store_true", help="skip verification")
    s.add_argument("--output", help="also write the strategy JSON to this file")
    s.add_argument("--json", action="store_true")
    s.set_defaults(func=cmd_plan)

    s = sub.add_parser(
        "orient",
        help="squeeze plans that orient parts (field or gripper model), no positioning",
        description="Goldberg's sensorless orienting plans of greatest clearance.  angles: "
        "squeeze-line (jaw) directions in the world frame (rad), in order; final: the body "
        "orientation after the last squeeze, in [0, 2 pi / lcm(k, 2)); clearance: the "
        "orientation error (rad) tolerated before every squeeze.  The gripper model sees "
        "the convex hull, so k is the hull's symmetry there.",
    )
    s.add_argument("parts", nargs="+", metavar="PART")
    s.add_argument("--model", choices=["field", "gripper"], default="field")
    s.add_argument(
        "--min-clearance",
        type=CLEARANCE,
        metavar="DEG",
        help="clearance (degrees) to keep, with up to two extra squeezes",
    )
    s.add_argument("--json", action="store_true")
    s.set_defaults(func=cmd_orient)

    s = sub.add_parser("simulate", help="simulate a strategy from given start poses")
    s.add_argument("strategy", help="strategy JSON file")
    s.add_argument("--start", nargs=3, type=FINITE, action="append", metavar=("X", "Y", "THETA"))
    s.add_argument("--json", action="store_true")
    s.set_defaults(func=cmd_simulate)

    s = sub.add_parser("verify", help="verify a strategy from random starts")
    s.add_argument("strategy", help="strategy JSON file")
    s.add_argument("--trials", type=TRIALS, default=200, help="random starts")
    s.add_argument("--seed", type=SEED, default=0)
    s.add_argument("--json", action="store_true")
    s.set_defaults(func=cmd_verify)

    s = sub.add_parser("devices", help="list the device profiles")
    s.add_argument("--json", action="store_true")
    s.set_defaults(func=cmd_devices)

    s = sub.add_parser(
        "compile",
        help="compile a field for a device: command tensor and error figures",
        description="FIELD is JSON, a JSON file, or squeeze[:DEG], skewed[:DEG], radial, "
        "coarse_radial, linear_radial, elliptic[:DEG].",
    )
    s.add_argument("device")
    s.add_argument("--field", required=True)
    s.add_argument("--s", type=FRACTION, help="step fraction for a morph field")
    s.add_argument(
        "--nearest", action="store_true", help="approximate a field the device cannot realise"
    )
    s.add_argument("--plot", help="also draw the command map and the realised field to this PNG")
    s.add_argument("--json", action="store_true")
    s.set_defaults(func=cmd_compile)

    s = sub.add_parser(
        "plot", help="pictures: field, squeeze, potential, command, run, sorting, architecture, "
        "vocabulary (a plate's nodal fields and their equilibria, Fig. 22)"
    )
    s.add_argument(
        "kind",
        choices=["field", "squeeze", "potential", "command", "run", "sorting", "architecture",
                 "vocabulary"],
    )
    s.add_argument("--part")
    s.add_argument("--part2", help="the large part (plot sorting)")
    s.add_argument("--field", help="as for compile")
    s.add_argument("--pose", type=FINITE, nargs=3, metavar=("X", "Y", "THETA"))
    s.add_argument("--device")
    s.add_argument("--strategy", help="strategy JSON (plot run)")
    s.add_argument("--starts", type=STARTS, default=5)
    s.add_argument("--seed", type=SEED, default=0)
    s.add_argument("--output", help="PNG (default pff_KIND.png)")
    s.add_argument("--json", action="store_true")
    s.set_defaults(func=cmd_plot)

    s = sub.add_parser("animate", help="animated GIF of a strategy from random starts")
    s.add_argument("strategy")
    s.add_argument("--starts", type=STARTS, default=5)
    s.add_argument("--seed", type=SEED, default=0)
    s.add_argument("--frames", type=FRAMES, default=60)
    s.add_argument("--output", default="pff_run.gif")
    s.add_argument("--json", action="store_true")
    s.set_defaults(func=cmd_animate)

    s = sub.add_parser(
        "batch",
        help="singulate many parts dropped at random into a trap array and orient them all at "
        "once",
        description="Plans a trap array for PART on the device (cells of whole pixels, each a "
        "sink), "
        "measures how many parts it singulates in every one of 20 seeded random drops (its "
        "capacity; "
        "cached), drops --parts parts at random and runs the strategy with contacts.",
    )
    s.add_argument("part")
    s.add_argument("--parts", type=PARTS, help="parts dropped (default: the capacity)")
    s.add_argument("--device", help="device profile (default: microcilia)")
    s.add_argument("--seed", type=SEED, default=0)
    s.add_argument("--output", help="write the batch strategy JSON here")
    s.add_argument("--plot", help="PNG of the run, one panel per step")
    s.add_argument("--gif", help="animated GIF of the run")
    s.add_argument("--json", action="store_true")
    s.set_defaults(func=cmd_batch)

    s = sub.add_parser(
        "feed",
        help="a continuous feeder: the orienting strategy laid out in space along a transport "
        "lane",
    )
    s.add_argument("part")
    s.add_argument("--device", help="device profile (default: microcilia)")
    s.add_argument("--rate", type=FEED_RATE, default=30.0,
                   help=f"parts entering per minute (at most {MAX_FEED_RATE:g})")
    s.add_argument("--duration", type=FEED_DURATION, default=90.0,
                   help=f"simulated seconds (at most {MAX_FEED_DURATION:g})")
    s.add_argument("--seed", type=SEED, default=0)
    s.add_argument("--gif", help="animated GIF of the stream")
    s.add_argument("--json", action="store_true")
    s.set_defaults(func=cmd_feed)

    s = sub.add_parser(
        "analyse", help="field analysis: potential, inward-directed criterion, Lemma 4"
    )
    s.add_argument("--field", required=True, help="as for compile")
    s.add_argument("--device", help="its area is the region (default: the default device)")
    s.add_argument("--radius", type=POSITIVE, default=1e-3, help="part radius r (m)")
    s.add_argument("--json", action="store_true")
    s.set_defaults(func=cmd_analyse)

    s = sub.add_parser(
        "robustness", help="Monte Carlo success probability of a strategy under uncertainty"
    )
    s.add_argument("strategy")
    s.add_argument("--runs", type=RUNS, default=1000)
    s.add_argument("--seed", type=SEED, default=0)
    s.add_argument("--vertex-tol", type=NONNEGATIVE, default=0.0, help="m")
    s.add_argument("--magnitude-error", type=NONNEGATIVE, default=0.0, help="relative std")
    s.add_argument("--direction-error", type=NONNEGATIVE, default=0.0, help="rad std")
    s.add_argument("--dead-fraction", type=FRACTION, default=0.0)
    s.add_argument("--stuck-fraction", type=FRACTION, default=0.0)
    s.add_argument(
        "--command-loss", type=FRACTION, default=0.0, help="probability a command is lost"
    )
    _add_cluster_options(s)
    s.add_argument("--json", action="store_true")
    s.set_defaults(func=cmd_robustness)

    s = sub.add_parser(
        "catalogue",
        help="plan and verify a catalogue of parts (on Dask workers); resumable",
        description="PARTS: 'library' (every library part), a folder of part files, or a "
        "YAML catalogue like config/parts.yaml.  One strategy JSON per part and results.jsonl "
        "(one line per part as it finishes) go to --output; a rerun skips finished parts.",
    )
    s.add_argument("parts")
    s.add_argument("--device", default=DEFAULT_DEVICE, help="device profile")
    s.add_argument("--family", default="auto",
                   choices=["auto", "squeeze", "radial", "elliptic", "ufo", "grammar"])
    s.add_argument("--trials", type=TRIALS, default=200, help="verification starts per part")
    s.add_argument("--seed", type=SEED, default=0)
    s.add_argument("--output", default="pff_catalogue", help="output folder")
    _add_cluster_options(s)
    s.add_argument("--json", action="store_true")
    s.set_defaults(func=cmd_catalogue)

    s = sub.add_parser(
        "bench", help="run every benchmark and print one table (from a source checkout)"
    )
    s.add_argument("--quick", action="store_true")
    s.add_argument("--only", nargs="*")
    s.add_argument("--json", action="store_true")
    s.set_defaults(func=cmd_bench)

    s = sub.add_parser(
        "demo", help="the main job: plan + execute for the default part on the default device"
    )
    s.add_argument("--part", help="library part or part file (default: library default)")
    s.add_argument("--device", help="device profile (default: the default device)")
    s.add_argument("--starts", type=STARTS, default=5, help="random start poses to execute from")
    s.add_argument("--seed", type=SEED, default=1)
    s.add_argument("--output", default="pff_demo.png", help="PNG to write ('' for none)")
    s.add_argument("--json", action="store_true")
    s.set_defaults(func=cmd_demo)
    return p


def _quiet_stdout():
    """After a broken pipe (``pff ... | head``): send what is left to /dev/null, so that
    the interpreter's last flush does not complain either."""
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, sys.stdout.fileno())


def main(argv=None):
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except KeyboardInterrupt:
        print("pff: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # the reader went away (| head): nothing more to say
        _quiet_stdout()
        return 141
    except (ValueError, OSError, KeyError) as exc:
        if args.debug:
            raise
        msg = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        print(f"pff: error: {msg}", file=sys.stderr)
        return 2
    except Exception as exc:  # noqa: BLE001 - a user sees one line, --debug shows the traceback
        if args.debug:
            raise
        print(
            f"pff: internal error: {type(exc).__name__}: {exc} (run with --debug for details)",
            file=sys.stderr,
        )
        return 3


if __name__ == "__main__":
    sys.exit(main())
