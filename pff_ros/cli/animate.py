"""``pff animate``."""

from __future__ import annotations

from ..argtypes import FRAMES, SEED, STARTS
from ..progress import Progress
from .common import emit, run_strategy


def add_parser(sub):
    """The ``animate`` subcommand and its arguments."""
    s = sub.add_parser("animate", help="animated GIF of a strategy from random starts")
    s.add_argument("strategy")
    s.add_argument("--starts", type=STARTS, default=5)
    s.add_argument("--seed", type=SEED, default=0)
    s.add_argument("--frames", type=FRAMES, default=60)
    s.add_argument("--output", default="pff_run.gif")
    s.add_argument("--json", action="store_true")
    s.set_defaults(func=run)
    return s


def run(args):
    from ..viz import animate_run

    bar = Progress("animate: simulating", not args.json)
    strategy, starts, final, runs, fields, ws = run_strategy(args, bar)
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
    emit(args, {"animation": args.output}, f"animation written to {args.output}")
    return 0
