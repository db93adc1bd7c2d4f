"""``pff batch``."""

from __future__ import annotations

import json
import math

from ..progress import Progress
from .common import add_cluster_options, add_drop_arguments, part_and_device


def add_parser(sub):
    """The ``batch`` subcommand and its arguments."""
    s = sub.add_parser(
        "batch",
        help="singulate many parts dropped at random and orient them all at once: a trap "
        "array, or for square parts on a walled array a row packing when it holds more",
        description="Plans the batch layouts for PART on the device and chooses the one that "
        "holds more parts: a trap array (cells of whole pixels, each a sink, the single-part "
        "strategy in every cell) or, for a square part on a walled pixel array, a row "
        "packing (slots along lines that hold one part each; see pff pack).  Measures the "
        "capacity (the most parts that end one per place in every one of 20 seeded random "
        "drops, with contacts; cached), drops --parts parts at random and runs the "
        "strategy with contacts.",
    )
    add_drop_arguments(s, "parts dropped (default: the capacity)")
    s.add_argument("--output", help="write the batch strategy JSON here")
    s.add_argument("--plot", help="PNG of the run, one panel per step")
    s.add_argument("--gif", help="animated GIF of the run")
    s.add_argument("--json", action="store_true")
    add_cluster_options(s)
    s.set_defaults(func=run)
    return s


def run(args):
    from ..core.planning.batch_layout import plan_batch_layout
    from ..core.planning.planner import PlanOptions, plan_for_cells
    from ..core.run.row_packing import RowPacking
    from ..core.scale.distributed import work_pool_when_needed

    part, device = part_and_device(args)
    bar = Progress("batch: planning and measuring the capacity", not args.json)
    opts = PlanOptions(seed=args.seed)
    with work_pool_when_needed(args.jobs, args.scheduler, args.connect_timeout) as (
            executor, workers):
        layout = plan_batch_layout(part, device, plan_for_cells, opts, executor=executor,
                                   workers=workers, progress=bar)
    bar.done()
    bp = layout.plan
    packing = isinstance(bp, RowPacking)
    n = args.parts if args.parts is not None else bp.capacity or 1
    if packing and n > bp.slots:  # the trap array's run says so for its cells
        raise ValueError(f"{n} parts are more than the {bp.slots} slots of the row packing "
                         f"for {part.name} on {device.name} (capacity {bp.capacity})")
    bar = Progress(f"batch: {n} parts with contacts", not args.json)
    out = _run(bp, n, args.seed, bool(args.plot or args.gif), bar)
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
                    "cells": bp.places,
                    "final": out.final.tolist(),
                    "oriented": out.oriented.tolist(),
                    "max_overlap_m2": out.max_overlap_m2,
                    "strategy": s.to_json(),
                }
            )
        )
        return 0 if out.oriented.all() else 1
    lines = [f"{part.name} on {device.name}: {n} parts dropped at random (seed {args.seed})"]
    lines += [f"  layout: {why}" for why in layout.choice]
    lines += [f"  {note}" for note in bp.notes]
    if bp.capacity is not None and n > bp.capacity:
        lines.append(
            f"  warning: {n} parts are more than the tested capacity {bp.capacity}: some may "
            + ("stack across a line" if packing else "share a cell")
        )
    for i, (st, f) in enumerate(zip(out.starts, out.final)):
        lines.append(
            f"  part {i + 1:3d}: ({st[0] * 1e3:+7.3f}, {st[1] * 1e3:+7.3f}) mm "
            f"{math.degrees(st[2]):6.1f} deg"
            f" -> ({f[0] * 1e3:+7.3f}, {f[1] * 1e3:+7.3f}) mm {math.degrees(f[2]):7.2f} deg  "
            + (_slot_state(bp, out, i) if packing else _cell_state(out, i))
        )
    lines.append(f"result: {out.summary()}; largest overlap {out.max_overlap_m2 * 1e6:.4f} mm^2")
    lines += [f"picture written to {p}" for p in pictures]
    print("\n".join(lines))
    return 0 if out.oriented.all() else 1


def _run(bp, n, seed, record, progress):
    """One seeded drop of ``n`` parts on the chosen layout, with contacts."""
    from ..core.run.batches import run_batch
    from ..core.run.row_packing import RowPacking, run_row_packing

    if isinstance(bp, RowPacking):
        return run_row_packing(bp, n, [seed], record=record, progress=progress)[0]
    return run_batch(bp, n, seed=seed, record=record, progress=progress)


def _cell_state(out, i):
    state = ("singulated and oriented" if out.oriented[i]
             else "JAMMED (shares a cell)" if out.jammed[i] else "MISSED (between cells)")
    return f"cell {out.cell[i] + 1:3d}  {state}"


def _slot_state(plan, out, i):
    state = ("packed" if out.packed[i] else "SHARES A SLOT" if out.shared[i]
             else "NOT PACKED")
    return f"{plan.describe_slot(out.slot[i]):18s}  {state}"


def _batch_pictures(args, strategy, bp, out, ws):
    from ..core.fields.fields import field_label
    from ..core.run.row_packing import RowPacking

    written = []
    extent = (ws.xmin, ws.ymin, ws.xmax, ws.ymax)
    packing = isinstance(bp, RowPacking)
    cells = None if packing else bp.trap.field
    if args.plot and packing:
        from ..viz import plot_row_packing

        plot_row_packing(bp, out, args.plot)
        written.append(args.plot)
    elif args.plot:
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
            cells=cells,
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
            cells=cells,
            progress=bar,
        )
        bar.done()
        written.append(args.gif)
    return written
