"""``pff batch``."""

from __future__ import annotations

import json
import math

from ..argtypes import PARTS, SEED
from ..progress import Progress
from .common import part_and_device


def add_parser(sub):
    """The ``batch`` subcommand and its arguments."""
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
    s.set_defaults(func=run)
    return s


def run(args):
    from ..core.planning.batch import plan_batch
    from ..core.planning.planner import PlanOptions, plan_for_cells
    from ..core.run.batches import run_batch

    part, device = part_and_device(args)
    bar = Progress("batch: planning and measuring the capacity", not args.json)
    opts = PlanOptions(seed=args.seed)
    bp = plan_batch(part, device, plan_for_cells(part, device, opts, bar), opts)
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
    from ..core.fields.fields import field_label

    written = []
    extent = (ws.xmin, ws.ymin, ws.xmax, ws.ymax)
    if args.plot:
        from ..viz import free_line_of, plot_run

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
        from ..viz import animate_run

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
