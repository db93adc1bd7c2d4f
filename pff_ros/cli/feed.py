"""``pff feed``."""

from __future__ import annotations

import json

from ..argtypes import FEED_DURATION, FEED_RATE, MAX_FEED_DURATION, MAX_FEED_RATE, SEED
from ..progress import Progress
from .common import part_and_device


def add_parser(sub):
    """The ``feed`` subcommand and its arguments."""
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
    s.set_defaults(func=run)
    return s


def run(args):
    from ..core.planning.batch import plan_feeder
    from ..core.planning.planner import PlanOptions
    from ..core.run.batches import run_feeder

    part, device = part_and_device(args)
    fp = plan_feeder(part, device, PlanOptions(seed=args.seed))
    bar = Progress("feed", not args.json)
    out = run_feeder(
        fp, args.rate, args.duration, seed=args.seed, record=bool(args.gif), progress=bar
    )
    bar.done()
    if args.gif:
        from ..viz import animate_feed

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
