"""``pff park``."""

from __future__ import annotations

import json
import math

from ..progress import Progress
from .common import add_drop_arguments, part_and_device


def add_parser(sub):
    """The ``park`` subcommand and its arguments."""
    s = sub.add_parser(
        "park",
        help="orient parts one after another in an inlet cell and park them in slots fitted "
        "to their oriented footprint (a denser layout than a trap array)",
        description="Plans a parked layout for PART on the device: the batch strategy "
        "orients each part in the trap array's top-left cell, a moving trap carries it to "
        "the next free slot (slots of whole pixels fitted to the oriented part), and each "
        "slot's trap holds its part while the next ones arrive.  Hands --parts parts to the "
        "inlet one after another (seeded arrivals) and runs everything with contacts.  "
        "Durations are simulated seconds at the profile's nominal mobilities.",
    )
    add_drop_arguments(s, "parts handed to the inlet (default: one per "
                   "slot)")
    s.add_argument("--plot", help="PNG of the layout after the run")
    s.add_argument("--json", action="store_true")
    s.set_defaults(func=run)
    return s


def run(args):
    from ..core.planning.parking import plan_parking
    from ..core.planning.planner import PlanOptions, plan_for_cells
    from ..core.run.parking import run_parking

    part, device = part_and_device(args)
    bar = Progress("park: planning", not args.json)
    opts = PlanOptions(seed=args.seed)
    plan = plan_parking(part, device, plan_for_cells(part, device, opts, bar), opts)
    bar.done()
    n = args.parts if args.parts is not None else plan.capacity
    if n > plan.capacity:
        raise ValueError(f"{n} parts are more than the {plan.capacity} slots of the parked "
                         f"layout for {part.name} on {device.name}")
    bar = Progress(f"park: {n} parts with contacts", not args.json)
    out = run_parking(plan, n, [args.seed], progress=bar)[0]
    bar.done()
    if args.plot:
        from ..viz import plot_parking

        plot_parking(plan, out, args.plot)
    if args.json:
        body = plan.to_json()
        body.update({
            "parts": int(n),
            "final": out.final.tolist(),
            "parked": out.parked.tolist(),
            "max_overlap": out.max_overlap,
            "time_s": plan.fill_time(n),
        })
        print(json.dumps(body))
        return 0 if out.parked.all() else 1
    lines = [f"{part.name} on {device.name}: {n} parts handed to the inlet one after another "
             f"(seed {args.seed})"]
    lines += [f"  {note}" for note in plan.notes]
    for k, (f, ok) in enumerate(zip(out.final, out.parked)):
        s = plan.slots[k]
        lines.append(
            f"  part {k + 1:3d} -> ({f[0] * 1e3:+7.3f}, {f[1] * 1e3:+7.3f}) mm "
            f"{math.degrees(f[2]):7.2f} deg  slot {k + 1:3d} (pixels rows {s.rows[0]}-"
            f"{s.rows[1] - 1}, cols {s.cols[0]}-{s.cols[1] - 1})  "
            f"{'parked and oriented' if ok else 'NOT IN ITS SLOT'}"
        )
    lines.append(f"result: {out.summary()}; "
                 f"{plan.fill_time(n):.0f} s simulated")
    if args.plot:
        lines.append(f"picture written to {args.plot}")
    print("\n".join(lines))
    return 0 if out.parked.all() else 1
