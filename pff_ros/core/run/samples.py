"""A strategy run from a seeded sample of starts and recorded, whatever kind of strategy it
is: what ``pff plot run`` and ``pff animate`` draw."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .batches import batch_plan_from_strategy, run_batch
from .engine import realised_fields
from .execution import execute, strategy_workspace
from .row_packing import row_packing_from_strategy, run_row_packing
from .strategy import Strategy


@dataclass
class SampleRun:
    """A strategy run from a sample of starts, recorded (what ``pff plot run`` and
    ``pff animate`` draw): the starts and final poses (P, 3), per start its trajectory
    per step, and the fields the device realised."""

    starts: np.ndarray
    final: np.ndarray
    trajectories: list
    realised: list


def run_sample(strategy: Strategy, n, seed=0, progress=None) -> SampleRun:
    """Run ``strategy`` from ``n`` random starts (seeded) on what its device realises,
    recording every trajectory.  A trap array's batch strategy drops ``n`` parts at once
    and runs them with contacts (:func:`~pff_ros.core.run.batches.run_batch`), a row
    packing too (:func:`~pff_ros.core.run.row_packing.run_row_packing`); any other runs
    each start as :func:`execute` does."""
    if strategy.family == "row_packing":
        plan = row_packing_from_strategy(strategy)
        out = run_row_packing(plan, n, [seed], record=True, progress=progress)[0]
        return SampleRun(out.starts, out.final, out.trajectories, list(plan.realised))
    if strategy.family == "batch":
        bp = batch_plan_from_strategy(strategy)
        out = run_batch(bp, n, seed=seed, record=True, progress=progress)
        return SampleRun(out.starts, out.final, out.trajectories, bp.realised)
    ws = strategy_workspace(strategy)
    starts = ws.random_starts(strategy.part, n, np.random.default_rng(seed))
    fields = realised_fields(strategy)
    final, runs = execute(strategy, starts, fields=fields, record=True, progress=progress)
    return SampleRun(starts, final, [r.trajectories for r in runs], fields)
