"""Issue 6 target: Monte Carlo of 1,000 perturbed runs of a 5-step strategy for a
20-vertex part, with a progress bar, against running the same runs one by one."""

from __future__ import annotations

import sys
import time

from benchmarks.common import Row
from pff_ros.core.fields.fields import Squeeze
from pff_ros.core.geometry.library import random_star
from pff_ros.core.geometry.part import Part
from pff_ros.core.planning.planner import PlanOptions, plan
from pff_ros.core.run.robustness import Uncertainty, monte_carlo
from pff_ros.core.run.strategy import Step, Strategy


def five_step_strategy():
    """A planned squeeze strategy for a 20-vertex part with arbitrary squeezes in front
    (Corollary 6: a prefix never breaks a strategy that works from any start)."""
    part = Part(random_star(20, 0.6e-3, 1.5e-3, 4))
    s = plan(part, family="squeeze", options=PlanOptions(verify=False)).strategy
    prefix = [Step(Squeeze(a), s.steps[0].duration) for a in (0.4, 1.3, 2.2)]
    steps = (prefix + s.steps)[-5:] if len(s.steps) < 5 else s.steps[:5]
    while len(steps) < 5:
        steps.insert(0, prefix[0])
    return Strategy(part, steps, s.device, "squeeze", s.dynamics, s.predicted)


def run(quick=False):
    from pff_ros.progress import Progress

    s = five_step_strategy()
    unc = Uncertainty(
        vertex_tol=2e-6, magnitude_error=0.1, direction_error=0.01, command_loss=0.2, heartbeat=0.5
    )
    bar = Progress("monte carlo", sys.stderr.isatty())
    t = time.perf_counter()
    rep = monte_carlo(s, unc, runs=1000, groups=50, seed=1, progress=bar)
    bar.done()
    t_mc = time.perf_counter() - t
    # baseline: the same kind of run, one start per group (no batching), extrapolated
    t = time.perf_counter()
    monte_carlo(s, unc, runs=10, groups=10, seed=1)
    t_single = (time.perf_counter() - t) / 10 * 1000
    return [
        Row(
            6,
            "Monte Carlo, 1,000 perturbed runs of a 5-step strategy, 20-vertex part",
            "s",
            30.0,
            t_mc,
            t_single,
            "one run at a time (extrapolated)",
            note=f"success {rep.success_probability:.3f}, 95% CI [{rep.ci_low:.3f}, "
            f"{rep.ci_high:.3f}], "
            f"{len(s.steps)} steps",
        )
    ]


if __name__ == "__main__":
    from benchmarks.run import print_table

    print_table(run())
