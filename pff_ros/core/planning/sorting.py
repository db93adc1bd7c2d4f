"""Sensorless sorting and geometric filters (Fig. 1, §7).

Fig. 1: centre the parts, then a separating field (no potential) sends them different ways
by size, then a potential field holds them in their regions.  In general: given parts and
target regions, search a vocabulary of fields (each with a duration) breadth-first for the
shortest sequence that puts every part, from every sampled start, in its own region, or
report that none exists within the search bound.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import shapely
from shapely.geometry import box

from ..fields.fields import CoarseRadial, Constant, Scaled, Skewed, Squeeze, Sum
from ..physics.dynamics import ANALYSIS_SETTLE, Dynamics, simulate
from ..run.engine import Schedule, run_free


def band_push(x0, magnitude=1.0):
    """``y`` force ``magnitude * sign(x - x0)``: a skewed field minus a squeeze through the
    same line along y, whose x components cancel (no potential)."""
    side = Sum(
        [Skewed(math.pi / 2, (x0, 0.0), -2.0 / 3.0), Scaled(-1.0, Squeeze(math.pi / 2, (x0, 0.0)))]
    )
    return Scaled(1.5 * magnitude, side)


def separating_field(half_width, centre=(0.0, 0.0), magnitude=1.0):
    """Fig. 1c: push +y inside the band ``|x - cx| < half_width`` and -y outside.  A part
    centred on the band goes up if it is narrower than about twice the band, down if
    wider: a size filter.  It has no potential."""
    cx = centre[0]
    field = Sum(
        [
            Constant((0.0, -magnitude)),
            band_push(cx - half_width, magnitude),
            Scaled(-1.0, band_push(cx + half_width, magnitude)),
        ]
    )
    field.band = (cx - half_width, cx + half_width)  # the strip, x (m), for pictures
    return field


def two_line_holder(offset, centre=(0.0, 0.0), magnitude=1.0):
    """A potential field with stable lines at ``y = cy +- offset``: parts above ``cy`` settle
    on the upper line, parts below on the lower one (x is left alone)."""
    cx, cy = centre
    return Sum(
        [
            Squeeze(0.0, (cx, cy + offset), magnitude),
            Squeeze(0.0, (cx, cy - offset), magnitude),
            Scaled(-1.0, Squeeze(0.0, (cx, cy), magnitude)),
        ]
    )


@dataclass
class SortingPlan:
    """A field sequence with durations, and the success of every part from every start."""

    sequence: list  # [(name, field, duration)]
    success: dict  # part name -> fraction of starts that ended in its region
    sorted: bool
    explored: int


def _ends_in(part, poses, region):
    c = part.centroid_world(poses)
    return shapely.contains_xy(region, c[:, 0], c[:, 1])


def sorting_step(parts, states, field, duration, dynamics=Dynamics(), settle=ANALYSIS_SETTLE):
    """Where the poses of each part type (``states[i]`` of ``parts[i]``, (P, 3)) end after
    ``field`` for ``duration`` s; a field without potential runs its whole duration."""
    schedule = Schedule((field,), (duration,))
    return [run_free(schedule, part, p, dynamics, settle,
                     stop_when_settled=field.has_potential)[0]
            for part, p in zip(parts, states)]


def sorting_stages(parts, sequence, starts, dynamics=Dynamics()):
    """The poses of every part type at ``starts`` and after each ``(name, field,
    duration)`` of ``sequence``: a list of ``len(sequence) + 1`` states (what Fig. 1
    shows)."""
    states = [list(starts)]
    for _, f, dur in sequence:
        states.append(sorting_step(parts, states[-1], f, dur, dynamics))
    return states


def plan_sorting(
    parts,
    regions,
    vocabulary,
    workspace,
    max_length=3,
    starts=24,
    seed=0,
    dynamics=Dynamics(),
    settle=ANALYSIS_SETTLE,
):
    """Shortest sequence of vocabulary entries ``(name, field, duration)`` after which every
    part ``parts[i]`` ends with its centroid in ``regions[i]`` from all sampled starts.

    Breadth-first over sequences (a field never repeats itself back to back), the states
    after each prefix cached.  Returns a SortingPlan; ``sorted`` is False (with the best
    sequence found) when no sequence up to ``max_length`` works.
    """
    rng = np.random.default_rng(seed)
    level = {(): [workspace.random_starts(p, starts, rng) for p in parts]}
    best, best_score, explored = None, -1.0, 0
    for _ in range(max_length):
        nxt = {}
        for prefix, states in level.items():
            for k, (_, fld, dur) in enumerate(vocabulary):
                if prefix and prefix[-1] == k:
                    continue
                explored += 1
                new = sorting_step(parts, states, fld, dur, dynamics, settle)
                seq = prefix + (k,)
                nxt[seq] = new
                success = {
                    part.name: float(np.mean(_ends_in(part, p, region)))
                    for part, p, region in zip(parts, new, regions)
                }
                score = min(success.values())
                if score > best_score:
                    best, best_score = (seq, success), score
                if score == 1.0:
                    return SortingPlan([vocabulary[i] for i in seq], success, True, explored)
        level = nxt
    return SortingPlan([vocabulary[i] for i in best[0]], best[1], False, explored)


def fig1_sorter(small, large, workspace, dynamics=Dynamics(), magnitude=1.0):
    """The vocabulary and target regions of Fig. 1 for two parts of different size: a coarse
    radial field (centring), a separating field, and a two-line holder; small parts belong
    above the centre line, large ones below.  The band of the separating field is the one
    (among widths from a tenth of the small part's radius to the large part's) whose lifted
    y force, at each part's centred pose, is upward on the small part and downward on the
    large one with the widest margin."""
    c = workspace.centre
    tau = large.mass.radius / (dynamics.translational_mobility * magnitude)
    centre = CoarseRadial(tuple(c), magnitude)
    centred = []
    for part in (small, large):
        start = part.pose_from_centroid(
            [c + [0.3 * part.mass.radius, 0.2 * part.mass.radius]], [0.3]
        )
        centred.append(simulate(centre, part, start, None, dynamics).final)
    best_w, best_margin = None, -np.inf
    for w in np.geomspace(0.1 * small.mass.radius, large.mass.radius, 40):
        sep = separating_field(w, tuple(c), magnitude)
        fs = sep.lift(small, centred[0]).force[0, 1] / small.mass.area
        fl = sep.lift(large, centred[1]).force[0, 1] / large.mass.area
        margin = min(fs, -fl)
        if margin > best_margin:
            best_w, best_margin = w, margin
    if best_margin <= 0:
        raise ValueError("no separating band pushes the small part up and the large part down")
    span = 0.5 * (workspace.ymax - workspace.ymin)
    travel = 0.6 * span / (dynamics.translational_mobility * magnitude * best_margin)
    vocabulary = [
        ("centre", centre, 60.0 * tau),
        ("separate", separating_field(best_w, tuple(c), magnitude), travel),
        ("hold", two_line_holder(0.5 * span, tuple(c), magnitude), 60.0 * tau),
    ]
    w = workspace
    regions = [box(w.xmin, c[1], w.xmax, w.ymax), box(w.xmin, w.ymin, w.xmax, c[1])]
    return vocabulary, regions
