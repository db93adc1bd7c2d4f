"""Verification of a strategy by batch simulation from random starts, on the fields
its device realises."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..physics.dynamics import PLANNING_SETTLE, split_over
from .engine import realised_fields
from .execution import execute, strategy_workspace, walled_device
from .strategy import Strategy, nearest_prediction


@dataclass
class Verification:
    """Outcome of :func:`verify`: success rate over random starts and worst errors."""

    trials: int
    successes: int
    worst_position_error: float
    worst_angle_error: float
    seed: int
    pose_shares: tuple = ()  # per predicted pose: fraction of the trials that ended there

    @property
    def success_rate(self):
        return self.successes / self.trials if self.trials else 0.0

    def describe(self):
        """One line: how many starts reached the prediction, and the worst errors."""
        return (f"{self.successes}/{self.trials} random starts, worst error "
                f"{self.worst_position_error * 1e3:.4f} mm / "
                f"{math.degrees(self.worst_angle_error):.3f} deg")

    def to_json(self):
        return {
            "trials": self.trials,
            "successes": self.successes,
            "success_rate": self.success_rate,
            "worst_position_error": self.worst_position_error,
            "worst_angle_error": self.worst_angle_error,
            "seed": self.seed,
            "pose_shares": [float(v) for v in self.pose_shares],
        }


@dataclass
class BatchVerification:
    """Outcome of a batch strategy's verification: one seeded drop of ``parts`` parts
    run with contacts; success means every part ends singulated and oriented."""

    parts: int
    oriented: int
    jammed: int
    between_cells: int
    max_overlap: float
    seed: int
    summary: str = ""
    drops: int = 1

    @property
    def trials(self):
        return self.parts

    @property
    def successes(self):
        return self.oriented

    @property
    def success_rate(self):
        return self.oriented / self.parts if self.parts else 0.0

    def describe(self):
        """One line: the drop and where its parts ended."""
        return f"one seeded drop of {self.parts} parts: {self.summary}"

    def to_json(self):
        return {
            "drops": self.drops,
            "parts": self.parts,
            "oriented": self.oriented,
            "jammed": self.jammed,
            "between_cells": self.between_cells,
            "max_overlap": self.max_overlap,
            "seed": self.seed,
        }


def verify(
    strategy: Strategy,
    trials=200,
    seed=0,
    workspace=None,
    fields=None,
    settle=PLANNING_SETTLE,
    progress=None,
    device=None,
    stop_at_failure=False,
    chunk=50,
    workers=None,
) -> Verification:
    """Batch-simulate ``trials`` random starts (positions over the device, all
    orientations) through the strategy, on the fields the device realises; success means
    the final pose is within the predicted tolerances of a predicted pose, up to symmetry.

    With ``stop_at_failure`` the starts (drawn all at once) run as a first ``chunk`` and
    then the rest together, and a failure in the first chunk ends the check; ``trials``
    in the report is then the number actually run (``workers`` that split ``trials``
    starts run them all in one batch instead).  (The rest is one batch: a batch costs
    much per integration step whatever its size; the dumbbell's held pendulum verified
    in 48.8 s of CPU in chunks of 50, 29.2 s in one.)
    On a device with a rim or fences every start runs with contacts, alone on its copy
    of the device, duty cycles frame by frame; elsewhere the free-part engine runs them.

    Parameters
    ----------
    strategy : Strategy
    trials, seed : int
        Random starts, and the seed they are drawn with.
    workspace : Workspace, optional
        Where starts are drawn (default the device's).
    fields : list of Field, optional
        Fields to run instead of the realised ones.
    settle : SettleRule
    progress : callable, optional
    device : str or DeviceProfile, optional (default the strategy's)
    stop_at_failure, chunk : bool, int
    workers : Workers, optional
        Processes that share a large batch of free parts (the same verdict).

    Returns
    -------
    Verification
    """
    if strategy.predicted is None:
        raise ValueError("verify: the strategy has no prediction to check against")
    if workspace is None:
        workspace = strategy_workspace(strategy, device)
    if fields is None:
        fields = realised_fields(strategy, device)
    rng = np.random.default_rng(seed)
    starts = workspace.random_starts(strategy.part, trials, rng)
    # contact runs cost per tick whatever their size: one run
    walls = walled_device(strategy, device, contacts="walls")
    early = stop_at_failure and walls is None and not split_over(workers, trials)
    first = chunk if early else trials
    done, good, worst_pos, worst_ang = 0, 0, 0.0, 0.0
    counts = np.zeros(len(strategy.predicted.poses))
    for lo, hi in ((0, min(first, trials)), (min(first, trials), trials)):
        if hi <= lo:
            continue
        part_starts = starts[lo:hi]
        cb = (
            None
            if progress is None
            else (lambda f, lo=lo: progress((lo + f * len(part_starts)) / trials))
        )
        final, _ = execute(strategy, part_starts, fields=fields, settle=settle, progress=cb,
                           device=device, contacts="walls", workers=workers)
        dpos, dang, nearest = nearest_prediction(strategy.part, final, strategy.predicted)
        ok = strategy.predicted.within(strategy.part, final)
        np.add.at(counts, nearest[ok], 1)
        done += len(part_starts)
        good += int(ok.sum())
        worst_pos, worst_ang = max(worst_pos, float(dpos.max())), max(worst_ang, float(dang.max()))
        if stop_at_failure and not ok.all():
            break
    return Verification(done, good, worst_pos, worst_ang, seed, tuple(counts / max(done, 1)))
