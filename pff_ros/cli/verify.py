"""``pff verify``."""

from __future__ import annotations

import math

from ..argtypes import SEED, TRIALS
from ..progress import Progress
from .common import emit, load_strategy


def add_parser(sub):
    """The ``verify`` subcommand and its arguments."""
    s = sub.add_parser("verify", help="verify a strategy from random starts")
    s.add_argument("strategy", help="strategy JSON file")
    s.add_argument("--trials", type=TRIALS, default=200, help="random starts")
    s.add_argument("--seed", type=SEED, default=0)
    s.add_argument("--json", action="store_true")
    s.set_defaults(func=run)
    return s


def run(args):
    from ..core.run.verification import verify

    strategy = load_strategy(args.strategy)
    bar = Progress("verify", not args.json)
    v = verify(strategy, trials=args.trials, seed=args.seed, progress=bar)
    bar.done()
    emit(
        args,
        v.to_json(),
        f"{v.successes}/{v.trials} random starts reached the predicted pose; worst error "
        f"{v.worst_position_error * 1e3:.4f} mm, {math.degrees(v.worst_angle_error):.3f} deg",
    )
    return 0 if v.success_rate == 1.0 else 1
