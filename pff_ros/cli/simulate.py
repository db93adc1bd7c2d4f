"""``pff simulate``."""

from __future__ import annotations

import numpy as np

from ..argtypes import FINITE
from .common import emit, load_strategy


def add_parser(sub):
    """The ``simulate`` subcommand and its arguments."""
    s = sub.add_parser("simulate", help="simulate a strategy from given start poses")
    s.add_argument("strategy", help="strategy JSON file")
    s.add_argument("--start", nargs=3, type=FINITE, action="append", metavar=("X", "Y", "THETA"))
    s.add_argument("--json", action="store_true")
    s.set_defaults(func=run)
    return s


def run(args):
    from ..core.run.execution import execute, run_report

    strategy = load_strategy(args.strategy)
    if not args.start:
        raise ValueError("give at least one --start x y theta")
    starts = np.array(args.start, dtype=float)  # finite: argparse checked each value
    from ..core.run.execution import strategy_workspace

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
    emit(args, out, text)
    return 0
