"""``pff robustness``."""

from __future__ import annotations

import math

from ..argtypes import FRACTION, NONNEGATIVE, RUNS, SEED
from ..progress import Progress
from .common import add_cluster_options, emit, load_strategy


def add_parser(sub):
    """The ``robustness`` subcommand and its arguments."""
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
    add_cluster_options(s)
    s.add_argument("--json", action="store_true")
    s.set_defaults(func=run)
    return s


def run(args):
    from ..core.run.robustness import Uncertainty, monte_carlo

    strategy = load_strategy(args.strategy)
    unc = Uncertainty(
        vertex_tol=args.vertex_tol,
        magnitude_error=args.magnitude_error,
        direction_error=args.direction_error,
        dead_fraction=args.dead_fraction,
        stuck_fraction=args.stuck_fraction,
        command_loss=args.command_loss,
    )
    from ..core.scale.distributed import work_executor

    bar = Progress("monte carlo", not args.json)
    with work_executor(args.jobs, args.scheduler, args.connect_timeout) as executor:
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
    emit(
        args,
        rep.to_json(),
        f"success {rep.success_probability:.3f} (95% CI {rep.ci_low:.3f}-{rep.ci_high:.3f}) "
        f"over {rep.runs} runs; worst error {rep.worst_position_error * 1e3:.4f} mm, "
        f"{math.degrees(rep.worst_angle_error):.2f} deg",
    )
    return 0
