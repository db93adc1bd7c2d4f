"""Goldberg's sensorless orienting planner for monotone step squeeze functions (1993).

Backward chaining over pre-image intervals: ``Theta_1`` is the widest interval a single
squeeze collapses to one orientation; ``Theta_(i+1)`` is the widest interval whose image
spreads over strictly less than ``|Theta_i|``; the plan ends when an interval covers a
whole period.  Each step's angle is then chosen so that the previous image lands in the
middle of the next interval (the largest margin against orientation error).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .equilibria import SqueezeFunction


@dataclass
class OrientingPlan:
    """Squeeze-line angles (rad, absolute) and the final relative orientation.

    After squeezing at ``angles[0], ..., angles[-1]`` a part that started anywhere has
    body rotation ``angles[-1] + final_psi`` modulo ``period``.  ``margins[i]`` is the
    smallest angular clearance (rad) between step i's image and the edge of the next
    step's interval; orientation errors below it cannot change the outcome.
    """

    angles: list
    final_psi: float
    period: float
    margins: list

    @property
    def final_theta(self):
        return float(np.mod(self.angles[-1] + self.final_psi, self.period))


def _spans(func: SqueezeFunction):
    """All runs of consecutive steps: start index j, count c, domain width, image spread."""
    u, width, s = func.intervals()
    n, period = func.n, func.period
    j = np.repeat(np.arange(n), n)
    c = np.tile(np.arange(1, n + 1), n)
    end = j + c  # exclusive step index, may wrap
    u_ext = np.concatenate([u, u + period, u + 2 * period])
    s_ext = np.concatenate([s, s + period, s + 2 * period])
    domain = u_ext[end] - u_ext[j]
    spread = s_ext[j + c - 1] - s_ext[j]
    return j, c, domain, spread, u_ext, s_ext


def plan_orienting(func: SqueezeFunction, min_margin=1e-6, max_steps=None) -> OrientingPlan:
    """Shortest squeeze sequence that orients the part up to ``func.period``.

    Parameters
    ----------
    func : SqueezeFunction
        Step map in relative orientation (already reduced by the part's symmetry).
    min_margin : float
        An image must fit into the next interval with at least this clearance (rad).

    Raises
    ------
    ValueError
        If no progress is possible (a degenerate squeeze function).
    """
    period = func.period
    j, c, domain, spread, u_ext, s_ext = _spans(func)
    chain = []
    width = None
    limit = max_steps or 4 * func.n + 4
    while True:
        if width is None:
            ok = c == 1
        else:
            ok = spread < width - 2 * min_margin
        if not ok.any():
            raise ValueError(
                "Goldberg planner: no interval can make progress (degenerate squeeze function)"
            )
        cand = np.flatnonzero(ok)
        best = cand[np.argmax(domain[cand])]
        new_width = domain[best]
        if width is not None and new_width <= width + 1e-12:
            raise ValueError("Goldberg planner: interval widths stopped growing; cannot orient")
        chain.append(best)
        width = new_width
        if width >= period - 1e-12 or len(chain) > limit:
            break
    chain = chain[::-1]  # first step covers the whole period
    angles = [0.0]
    margins = []
    prev = chain[0]
    for nxt in chain[1:]:
        img_lo = s_ext[j[prev]]
        img_spread = spread[prev]
        a_next = u_ext[j[nxt]]
        slack = domain[nxt] - img_spread
        alpha = angles[-1] + img_lo - a_next - 0.5 * slack
        angles.append(float(np.mod(alpha, period)))
        margins.append(float(0.5 * slack))
        prev = nxt
    final_psi = float(np.mod(s_ext[j[chain[-1]]], period))
    return OrientingPlan(angles, final_psi, period, margins)


def apply_plan(func: SqueezeFunction, plan: OrientingPlan, theta0):
    """Push absolute start orientations ``theta0`` through the plan (2Phase model)."""
    theta = np.asarray(theta0, dtype=float)
    for alpha in plan.angles:
        theta = alpha + func(theta - alpha)
    return np.mod(theta, plan.period)
