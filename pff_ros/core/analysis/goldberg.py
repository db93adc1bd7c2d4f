"""Goldberg's sensorless orienting planner for monotone step squeeze functions (1993),
with the clearance of a plan against orientation error.

Backward chaining over pre-image intervals: ``Theta_1`` is the widest run of steps a
single squeeze collapses to one orientation; ``Theta_(i+1)`` is the widest run whose image
spreads over less than ``|Theta_i| - 2 eps``; the plan ends when a run covers a whole
period.  For a fixed margin ``eps`` this greedy chain is the shortest (a wider target
admits more predecessors), so the largest margin a plan of a given length can keep is
found by bisection on ``eps``.  Each step's angle puts the previous image in the middle
of the next run.

The *clearance* of a plan is the largest orientation error ``eps`` such that, whatever
the part's orientation is off by (up to ``eps``) before every step, the plan still ends
in its one final orientation modulo the period.  :func:`plan_clearance` computes it
from the squeeze function's step intervals: the set of orientations that still lead to
the final one before step i is a union of step intervals, eroded by ``eps`` for the
error at step i.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .equilibria import SqueezeFunction

BISECTION_STEPS = 60


class ClearanceError(ValueError):
    """No plan within the allowed extra squeezes keeps the requested clearance;
    ``largest`` (rad) is the most one can keep."""

    def __init__(self, message, largest):
        super().__init__(message)
        self.largest = float(largest)


@dataclass
class OrientingPlan:
    """Squeeze-line angles (rad, absolute) and the final relative orientation.

    After squeezing at ``angles[0], ..., angles[-1]`` a part that started anywhere has
    body rotation ``angles[-1] + final_psi`` modulo ``period``.

    Attributes
    ----------
    clearance : float
        The plan's clearance (rad): orientation errors up to it before every step do not
        change the outcome.  ``period / 2`` (every error) for a one-step plan.
    step_clearance : list of float
        Per step, the largest error (rad) before that step alone that leaves the outcome
        unchanged; the first squeeze accepts any orientation (``period / 2``).
    note : str
        Why the plan keeps less clearance than was asked for ("" when it keeps it).
    """

    angles: list
    final_psi: float
    period: float
    clearance: float
    step_clearance: list
    note: str = ""

    @property
    def final_theta(self):
        return float(np.mod(self.angles[-1] + self.final_psi, self.period))

    def clearance_json(self):
        """``{"min": clearance, "steps": [per step]}`` (rad), as strategies carry it."""
        return {"min": self.clearance, "steps": list(self.step_clearance)}


def _spans(func: SqueezeFunction):
    """All runs of consecutive steps: start index j, count c, domain width, image spread."""
    u, _, s = func.intervals()
    n, period = func.n, func.period
    j = np.repeat(np.arange(n), n)
    c = np.tile(np.arange(1, n + 1), n)
    end = j + c  # exclusive step index, may wrap
    u_ext = np.concatenate([u, u + period, u + 2 * period])
    s_ext = np.concatenate([s, s + period, s + 2 * period])
    domain = u_ext[end] - u_ext[j]
    spread = s_ext[j + c - 1] - s_ext[j]
    return j, c, domain, spread, u_ext, s_ext


def _chain(spans, period, eps, limit):
    """Greedy backward chain of runs keeping margin ``eps`` (rad) at every step, first
    step first; None when it needs more than ``limit`` steps or cannot progress."""
    _, c, domain, spread, _, _ = spans
    chain, width = [], None
    while len(chain) < limit:
        ok = c == 1 if width is None else spread + 2.0 * eps < width - 1e-12
        if not ok.any():
            return None
        cand = np.flatnonzero(ok)
        best = cand[np.argmax(domain[cand])]
        if width is not None and domain[best] <= width + 1e-12:
            return None  # widths stopped growing
        chain.append(best)
        width = domain[best]
        if width >= period - 1e-12:
            return chain[::-1]
    return None


def _angles(spans, chain, period):
    """Absolute squeeze angles that centre each image in the next run, and final_psi."""
    j, _, domain, spread, u_ext, s_ext = spans
    angles = [0.0]
    for prev, nxt in zip(chain, chain[1:]):
        slack = domain[nxt] - spread[prev]
        alpha = angles[-1] + s_ext[j[prev]] - u_ext[j[nxt]] - 0.5 * slack
        angles.append(float(np.mod(alpha, period)))
    return angles, float(np.mod(s_ext[j[chain[-1]]], period))


def plan_orienting(func: SqueezeFunction, min_clearance=None, max_extra_steps=2, max_steps=None):
    """The squeeze sequence that orients the part up to ``func.period`` with the largest
    clearance among the shortest plans.

    Parameters
    ----------
    func : SqueezeFunction
        Step map in relative orientation (already reduced by the part's symmetry).
    min_clearance : float, optional
        Required clearance (rad).  The plan may then take up to ``max_extra_steps``
        more squeezes than the shortest plan; among plans of the length that first
        reaches it, the clearance is again the largest.
    max_steps : int, optional
        Longest plan considered (default ``4 n + 4``).

    Raises
    ------
    ValueError
        If no progress is possible (a degenerate squeeze function); ClearanceError (a
        ValueError) if no plan within ``max_extra_steps`` extra squeezes keeps
        ``min_clearance`` (the message and ``largest`` give the most that can be kept).
    """
    period = func.period
    spans = _spans(func)
    limit = max_steps or 4 * func.n + 4
    shortest = _chain(spans, period, 0.0, limit)
    if shortest is None:
        raise ValueError(
            "Goldberg planner: no interval can make progress (degenerate squeeze function)"
        )
    length, lo = len(shortest), 0.0
    if min_clearance is not None and min_clearance > 0:
        allowed = len(shortest) + max_extra_steps
        need = _chain(spans, period, min_clearance, min(allowed, limit))
        if need is None:
            best = _largest_margin(spans, period, allowed, 0.0)
            raise ClearanceError(
                f"no orienting plan of at most {allowed} squeezes keeps a clearance of "
                f"{np.degrees(min_clearance):.3g} deg; the largest is "
                f"{np.degrees(best):.3g} deg",
                best,
            )
        length, lo = len(need), min_clearance
    eps = _largest_margin(spans, period, length, lo)
    chain = _chain(spans, period, eps, length)
    candidates = [chain]
    if min_clearance is None and shortest != chain:
        candidates.append(shortest)  # the plain shortest chain, should it clear more
    plans = []
    for ch in candidates:
        angles, final_psi = _angles(spans, ch, period)
        total, steps = plan_clearance(func, angles, final_psi)
        plans.append(OrientingPlan(angles, final_psi, period, total, steps))
    return max(plans, key=lambda p: p.clearance)


def _largest_margin(spans, period, length, lo):
    """Largest margin (rad) that a chain of at most ``length`` runs keeps, >= ``lo``."""
    hi = 0.5 * period
    if _chain(spans, period, hi, length) is not None:
        return hi
    for _ in range(BISECTION_STEPS):
        mid = 0.5 * (lo + hi)
        if _chain(spans, period, mid, length) is not None:
            lo = mid
        else:
            hi = mid
    return lo


def _next_level(level, angles, squeeze, seen, max_candidates):
    """One breadth-first step: every set of orientations ``level`` holds (but one
    orientation) squeezed at every angle; ``{new set: sequences (at most max_candidates)}``
    for the sets not reached sooner."""
    nxt = {}
    for state, seqs in level.items():
        if len(state) == 1:
            continue
        theta = np.array(state)
        for a in angles:
            new = squeeze(theta, a)
            if new in seen and new not in nxt:
                continue  # reached sooner by another sequence
            room = nxt.setdefault(new, [])
            room.extend(seq + [float(a)] for seq in seqs[: max(0, max_candidates - len(room))])
    return nxt


def plan_orienting_on(func: SqueezeFunction, allowed, min_clearance=None, max_steps=8,
                      max_candidates=256):
    """The shortest squeeze sequence using only the squeeze-line angles ``allowed`` (rad,
    absolute: what a device realises exactly, e.g. multiples of 45 deg on a binary
    four-direction array) that orients the part up to ``func.period``; among the shortest,
    the one of largest clearance (:func:`plan_clearance`).

    Breadth-first search over the sets of orientations the part may have: the first
    squeeze leaves the stable orientations of its angle, each further one maps the set
    through the step function.  ``min_clearance`` (rad) may lengthen the plan by up to two
    squeezes.  Raises ValueError when no sequence of at most ``max_steps`` squeezes leaves
    one orientation (naming the smallest set reached), or none keeps ``min_clearance``.
    """
    period = func.period
    angles = np.unique(np.round(np.mod(np.asarray(allowed, dtype=float), period), 12))
    if angles.size == 0:
        raise ValueError("no squeeze angle to plan with")

    def key(theta):
        return tuple(np.unique(np.round(np.mod(theta, period), 9)))

    stable = func.intervals()[2]
    level = {}
    for a in angles:
        level.setdefault(key(a + stable), []).append([float(a)])
    best_size = min(len(k) for k in level)
    seen = set(level)
    found = []  # per depth that reaches one orientation: (sequence, final orientation)
    shortest = None
    for depth in range(1, max_steps + 1):
        done = [(seq, state[0]) for state, seqs in level.items() if len(state) == 1
                for seq in seqs]
        if done:
            found.append(done[:max_candidates])
            shortest = shortest or depth
        if shortest and (min_clearance is None or depth == shortest + 2):
            break
        if depth == max_steps:
            break
        nxt = _next_level(level, angles, lambda theta, a: key(a + func(theta - a)), seen,
                          max_candidates)
        best_size = min([best_size] + [len(state) for state in nxt])
        seen.update(nxt)
        level = nxt
        if not level:
            break
    if not found:
        raise ValueError(
            f"no sequence of at most {max_steps} squeezes at "
            f"{', '.join(f'{math.degrees(a):g}' for a in angles)} deg leaves one orientation "
            f"(the smallest set reached has {best_size})"
        )
    largest = 0.0
    for seqs in found:
        plans = []
        for seq, final in seqs:
            psi = float(np.mod(final - seq[-1], period))
            total, steps = plan_clearance(func, seq, psi)
            plans.append(OrientingPlan(list(seq), psi, period, total, steps))
        best = max(plans, key=lambda p: p.clearance)
        largest = max(largest, best.clearance)
        if min_clearance is None or best.clearance >= min_clearance:
            return best
    raise ClearanceError(
        f"no orienting plan of at most {len(found[-1][0][0])} squeezes at the device's angles "
        f"keeps a clearance of {np.degrees(min_clearance):.3g} deg; the largest is "
        f"{np.degrees(largest):.3g} deg",
        largest,
    )


# ------------------------------------------------------------------ clearance
def _merge(starts, widths, period):
    """Maximal arcs of a union of half-open arcs ``[start, start + width)`` on a circle
    of ``period``: ``(starts, widths)``, or the whole circle as ``([0], [period])``."""
    if len(starts) == 0:
        return np.array([]), np.array([])
    order = np.argsort(np.mod(starts, period))
    s = np.mod(np.asarray(starts)[order], period)
    e = s + np.asarray(widths)[order]
    out_s, out_e = [s[0]], [e[0]]
    for a, b in zip(s[1:], e[1:]):
        if a <= out_e[-1] + 1e-15:
            out_e[-1] = max(out_e[-1], b)
        else:
            out_s.append(a)
            out_e.append(b)
    if len(out_s) > 1 and out_e[-1] >= out_s[0] + period - 1e-15:
        last_s, last_e = out_s.pop() - period, out_e.pop() - period
        out_s[0], out_e[0] = last_s, max(out_e[0], last_e)
    out_s, out_e = np.array(out_s), np.array(out_e)
    if (out_e - out_s).max() >= period - 1e-15:
        return np.array([0.0]), np.array([period])
    return out_s, out_e - out_s


def _depth(points, arcs, period):
    """Distance (rad) of each point from the outside of the union of ``arcs``: 0 where
    it is outside, ``period / 2`` where the arcs cover the circle."""
    starts, widths = arcs
    points = np.atleast_1d(points)
    if len(starts) == 0:
        return np.zeros(len(points))
    if widths[0] >= period:
        return np.full(len(points), 0.5 * period)
    rel = np.mod(points[:, None] - starts[None, :], period)
    inside = rel < widths[None, :]
    depth = np.where(inside, np.minimum(rel, widths[None, :] - rel), 0.0)
    return depth.max(axis=1)


def _good_sets(func, angles, final_psi, eps):
    """For each step i, the arcs of orientations before it that end in the final
    orientation when every later step's input may be off by up to ``eps`` (rad)."""
    period = func.period
    u, width, s = func.intervals()
    target = np.mod(angles[-1] + final_psi, period)
    last = np.abs(np.mod(angles[-1] + s - target + 0.5 * period, period) - 0.5 * period)
    keep = last < 1e-9
    sets = [None] * len(angles)
    sets[-1] = _merge(angles[-1] + u[keep], width[keep], period)
    for i in range(len(angles) - 2, -1, -1):
        nxt = sets[i + 1]
        images = angles[i] + s
        # an image leads to the final orientation if its eps-neighbourhood does
        keep = _depth(images, nxt, period) > eps
        sets[i] = _merge(angles[i] + u[keep], width[keep], period)
    return sets


def _survives(func, angles, final_psi, eps):
    if len(angles) == 1:
        return True
    good = _good_sets(func, angles, final_psi, eps)
    images = angles[0] + func.intervals()[2]
    return bool(np.all(_depth(images, good[1], func.period) > eps))


def plan_clearance(func: SqueezeFunction, angles, final_psi):
    """Clearance of a squeeze plan (rad): the largest orientation error before every step
    that still ends every start in the final orientation, by bisection on the exact
    interval test (60 halvings of ``period / 2``), and the clearance of each step alone.

    Returns
    -------
    clearance : float
    step_clearance : list of float
        ``period / 2`` for the first step (it accepts any orientation).
    """
    period = func.period
    half = 0.5 * period
    if len(angles) == 1:
        return half, [half]
    if not _survives(func, angles, final_psi, 0.0):
        raise ValueError("the plan does not orient the part: it has no clearance")
    lo, hi = 0.0, half
    for _ in range(BISECTION_STEPS):
        mid = 0.5 * (lo + hi)
        if _survives(func, angles, final_psi, mid):
            lo = mid
        else:
            hi = mid
    good = _good_sets(func, angles, final_psi, 0.0)
    steps = [half]
    expected = np.mod(angles[0] + func.intervals()[2], period)
    for i in range(1, len(angles)):
        steps.append(float(_depth(expected, good[i], period).min()))
        expected = np.unique(np.mod(angles[i] + func(expected - angles[i]), period))
    return float(lo), steps


def apply_plan(func: SqueezeFunction, plan: OrientingPlan, theta0):
    """Push absolute start orientations ``theta0`` through the plan (2Phase model)."""
    theta = np.asarray(theta0, dtype=float)
    for alpha in plan.angles:
        theta = alpha + func(theta - alpha)
    return np.mod(theta, plan.period)
