"""``pff pack``."""

from __future__ import annotations

import json
import math

from ..progress import Progress
from .common import add_cluster_options, add_drop_arguments, part_and_device


def add_parser(sub):
    """The ``pack`` subcommand and its arguments."""
    s = sub.add_parser(
        "pack",
        help="drop parts at random and pack them one per slot along row lines (a square "
        "part on a walled pixel array, e.g. the 1 mm chip on microcilia)",
        description="Plans a row packing for PART on the device: a squeeze onto lines every "
        "two pixel rows, then each half of the device pushes the parts along the lines "
        "against its rim, so every line fills from its rims one part after another and each "
        "part ends in a slot of its own.  Without --parts, measures the capacity (the most "
        "parts that end one per slot in every one of 20 seeded drops, with contacts; "
        "cached) and drops that many; drops the parts at random (seed --seed) and runs the "
        "packing with contacts.  Durations are "
        "simulated seconds at the profile's nominal mobilities.",
    )
    add_drop_arguments(s, "parts dropped (default: the capacity, "
                   "measured)")
    s.add_argument("--plot", help="PNG of the drop and where the parts ended")
    s.add_argument("--json", action="store_true")
    add_cluster_options(s)
    s.set_defaults(func=run)
    return s


def run(args):
    from ..core.planning.row_packing import packing_capacity, plan_row_packing
    from ..core.run.row_packing import run_row_packing
    from ..core.scale.distributed import work_pool_when_needed

    part, device = part_and_device(args)
    plan = plan_row_packing(part, device)
    if args.parts is None:  # the default number of parts is the capacity: measure it
        bar = Progress("pack: measuring the capacity", not args.json)
        with work_pool_when_needed(args.jobs, args.scheduler, args.connect_timeout) as (
                executor, workers):
            plan.capacity = packing_capacity(plan, progress=bar, executor=executor,
                                             workers=workers)
        bar.done()
    else:  # measured before (cached), or not known
        plan.capacity = packing_capacity(plan, cached_only=True)
    n = args.parts if args.parts is not None else max(1, plan.capacity)
    if n > plan.slots:
        raise ValueError(f"{n} parts are more than the {plan.slots} slots of the row packing "
                         f"for {part.name} on {device.name} (capacity {plan.capacity})")
    bar = Progress(f"pack: {n} parts with contacts", not args.json)
    out = run_row_packing(plan, n, [args.seed])[0]
    bar.done()
    if args.plot:
        from ..viz import plot_row_packing

        plot_row_packing(plan, out, args.plot)
    s = plan.strategy
    if args.json:
        print(json.dumps({
            "part": part.name,
            "device": device.name,
            "slots": plan.slots,
            "lines_y": plan.lines_y.tolist(),
            "slot_pitch_m": plan.slot_pitch,
            "capacity": plan.capacity,
            "parts": int(n),
            "final": out.final.tolist(),
            "slot": out.slot.tolist(),
            "packed": out.packed.tolist(),
            "max_overlap": out.max_overlap,
            "time_s": sum(st.duration for st in s.steps),
            "notes": plan.notes,
            "strategy": s.to_json(),
        }))
        return 0 if out.packed.all() else 1
    lines = [f"{part.name} on {device.name}: {n} parts dropped at random (seed {args.seed})"]
    lines += [f"  {note}" for note in plan.notes]
    if plan.capacity is None:
        lines.append("  capacity not measured yet (pff pack without --parts measures it)")
    else:
        lines.append(f"  capacity {plan.capacity} parts: every one of 20 seeded random drops "
                     f"of {plan.capacity} ends one part per slot")
    if plan.capacity is not None and n > plan.capacity:
        lines.append(f"  warning: {n} parts are more than the tested capacity {plan.capacity}: "
                     "some may stack across a line")
    for k, (f, slot, ok) in enumerate(zip(out.final, out.slot, out.packed)):
        where = plan.describe_slot(slot)
        lines.append(f"  part {k + 1:3d} -> ({f[0] * 1e3:+7.3f}, {f[1] * 1e3:+7.3f}) mm "
                     f"{math.degrees(f[2]):7.2f} deg  {where:18s}  "
                     f"{'packed' if ok else 'NOT PACKED'}")
    lines.append(f"result: {out.summary()}; {sum(st.duration for st in s.steps):g} s simulated")
    if args.plot:
        lines.append(f"picture written to {args.plot}")
    print("\n".join(lines))
    return 0 if out.packed.all() else 1
