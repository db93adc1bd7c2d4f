"""Partial-pose strategies for devices that cannot fix the whole pose.

A row-controlled array (the first-generation M-CHIP, §2.1, §6.2) gives every pixel of a
row the same command, so its fields vary only across the rows: ``f = f(y)``.  It
realises squeezes whose line runs along the rows (and skewed squeezes on the same line,
Def. 5), never a field that fixes x.  What it can still do is what such chips were used
for: align a part on a line - its orientation known (up to the part's symmetry, or up to
a small set), its offset across the line known, its position along the line free.

The planner here is the manipulation grammar of §6.2 (Prop. 14) on the fields the device
realises, with equilibria compared modulo translation along the line
(:func:`~pff_ros.core.planning.grammar.build_table` with ``fixed``): the shortest operator
sequence that leaves one orientation, or, when none does, the smallest reachable set.
"""

from __future__ import annotations

import math

import numpy as np

from ..fields.fields import Squeeze
from ..run.strategy import Prediction, Strategy
from .grammar import Operator, plan_table, search
from .plan_context import DeviceContext, PlanningError, PlanOptions, plan_tolerances

#: What a plan may aim for: a unique pose, or a unique orientation (position free where
#: the device cannot fix it).
GOALS = ("pose", "orientation")


def check_goal(goal):
    """``goal`` if it is one of :data:`GOALS`; PlanningError (a ValueError) otherwise."""
    if goal not in GOALS:
        raise PlanningError(f"unknown goal {goal!r} (choose {', '.join(GOALS)})")
    return goal


def free_line_angle(device):
    """Direction (rad) of the squeeze lines a device with one-axis control realises, or
    None when it controls every pixel.  Row control: fields vary only across rows (in y),
    lines run along x (0); column control: along y (pi / 2)."""
    return device.free_line_angle


def partial_device(device):
    """Whether the device can fix only part of the pose: one-axis arrays, and plates (a
    nodal line leaves the part free along it)."""
    return device.partial_reason() is not None


def cannot_fix_reason(device):
    """One sentence: why the device cannot fix the whole pose."""
    return device.partial_reason()


def line_vocabulary(ctx: DeviceContext):
    """Operators the device realises exactly on its one line direction: the squeeze
    ``S`` through the device centre.  Returns (operators, refused).

    Skewed squeezes on the same line (Def. 5; the pushes of two actuators of a pixel at
    once) are realisable too, but were left out: they turn parts so slowly that sizing
    them took over 300 s for the L-shape, and they reached no smaller set than ``S``."""
    a = free_line_angle(ctx.device)
    c, m = tuple(ctx.centre), ctx.magnitude
    from .families import realise_operators

    return realise_operators(ctx, [Operator("S", [Squeeze(a, c, m)])])


def node_vocabulary(ctx: DeviceContext, pos_tol):
    """A plate's operators: each vocabulary field on its own (a part settles on its nodal
    line, free along it), the direction (rad) of each line (its chord), and notes on
    nodes that bend by more than the position tolerance (a part's orientation on such a
    node depends on where along it it rests).  Returns (operators, refused, angles,
    notes)."""
    from ..fields.fields import Nodal
    from .families import realise_operators

    cands, angles, notes, refused = [], [], [], []
    for entry in ctx.device.vocabulary:
        if not isinstance(entry.field, Nodal):
            refused.append(f"{entry.name}: not a nodal-line field")
            continue
        curve = entry.field.curve
        chord = curve[-1] - curve[0]
        angle = math.atan2(chord[1], chord[0])
        normal = np.array([-math.sin(angle), math.cos(angle)])
        bend = float(np.ptp((curve - curve[0]) @ normal))
        if bend > pos_tol:
            notes.append(
                f"node {entry.name} bends {bend * 1e3:.3g} mm off its chord (more than the "
                f"position tolerance {pos_tol * 1e3:.3g} mm): the orientation a part takes on "
                "it depends on where along it it rests"
            )
        cands.append(Operator(entry.name, [entry.field]))
        angles.append(angle)
    ops, more = realise_operators(ctx, cands)
    kept = {op.name for op in ops}
    angles = [a for c, a in zip(cands, angles) if c.name in kept]
    return ops, refused + more, angles, notes


def plan_partial(part, ctx: DeviceContext, opts=PlanOptions(), family="auto", goal="pose",
                 progress=None) -> Strategy:
    """The best strategy a one-axis device can give: the shortest sequence of its line
    operators that leaves one orientation (modulo symmetry) on the line, or the smallest
    reachable set.  ``predicted.free`` is ``["along_line"]``; ``metadata.complete`` says
    whether ``goal`` is met, ``metadata.reason`` why not.

    Raises
    ------
    PlanningError
        When the device realises no line operator under which the part settles.
    """
    check_goal(goal)
    if not partial_device(ctx.device):
        raise PlanningError(f"{ctx.name} controls every pixel: plan for a unique pose instead")
    pos_tol, ang_tol = plan_tolerances(part, opts)
    table, angles, refused, bends = _line_table(part, ctx, opts, family, progress)
    result = search(table)
    names = [table.operators[i].name for i in result.sequence]
    angle = angles[result.sequence[-1]]
    final = table.final_poses(result)
    steps = table.steps(result.sequence)
    k = part.symmetry_order()
    predicted = Prediction(final, k, pos_tol, ang_tol, ("along_line",), angle)
    complete = goal == "orientation" and result.unique
    sizes = ", ".join(f"{op.name}: {n}" for op, n in zip(table.operators, table.sizes))
    notes = [
        f"{cannot_fix_reason(ctx.device)}; planned for a known orientation and offset across "
        f"the line at {math.degrees(angle):.0f} deg",
        f"line operators (orientations on the line {sizes}); shortest sequence "
        f"{' * '.join(names)} leaves {predicted.describe()}",
    ] + [f"not realisable: {r}" for r in refused] + bends
    if not result.unique and k % 2 == 1 and ctx.device.vocabulary:
        notes.append(
            "every nodal field is symmetric under a half turn about its line, so no sequence "
            "of them tells an orientation from its half turn: a part without 2-fold symmetry "
            "ends in one of two orientations"
        )
    meta = {"notes": notes + table.notes, "goal": goal, "complete": complete}
    if not complete:
        meta["reason"] = (
            cannot_fix_reason(ctx.device) if goal == "pose" and result.unique
            else f"no sequence of {', '.join(op.name for op in table.operators)} leaves one "
                 f"orientation on {ctx.name}; the smallest reachable set has {len(final)}"
            + ("" if goal == "orientation" else f", and {cannot_fix_reason(ctx.device)}")
        )
    family_name = "grammar" if ctx.device.vocabulary else "squeeze"
    return Strategy(part, steps, ctx.name, family_name, ctx.dynamics, predicted, meta)


def _line_table(part, ctx, opts, family, progress=None):
    """The transition table of a partial device's line operators, equilibria compared
    modulo the position along each operator's own line: ``(table, line angles (rad),
    refusals, notes on bent nodes)``."""
    pos_tol, _ = plan_tolerances(part, opts)
    bends = []
    if ctx.device.vocabulary:  # a plate: its nodal fields
        ops, refused, angles, bends = node_vocabulary(ctx, pos_tol)
        what = "nodal-line"
    else:
        ops, refused = line_vocabulary(ctx)
        angles = [free_line_angle(ctx.device)] * len(ops)
        what = "squeeze"
    if not ops:
        raise PlanningError(
            f"{family}: {ctx.name} realises no {what} operator ({'; '.join(refused)})"
        )
    try:
        table = plan_table(part, ops, ctx, opts, progress, fixed=line_normals(angles))
    except ValueError as exc:  # an operator under which some start does not settle
        raise PlanningError(f"{family}: {exc}") from None
    return table, angles, refused, bends


def line_normals(angles):
    """Unit normals (N, 2) of lines at ``angles`` (rad): the direction positions are
    compared along when the position along the line is free."""
    angles = np.asarray(angles, dtype=float)
    return np.column_stack([-np.sin(angles), np.cos(angles)])


def reachable(strategy: Strategy, verification):
    """``metadata.reachable``: the outcome in words and each predicted pose's share of
    the verification's random starts."""
    shares = verification.pose_shares
    return {
        "text": strategy.predicted.describe(),
        "poses": [
            {"pose": [float(v) for v in pose], "share": float(s)}
            for pose, s in zip(strategy.predicted.poses, shares)
        ],
        "trials": verification.trials,
    }


def vocabulary_equilibria(part, ctx: DeviceContext, opts=PlanOptions(), starts=8, seed=0):
    """Fig. 22: where each field of a plate's vocabulary brings the part.  For every node:
    its name, the equilibria of the transition table (orientation and offset across the
    line; the position along it is free), and the final poses of ``starts`` random starts
    with the equilibrium each one is in.  Returns a list of dicts."""
    from ..physics.dynamics import simulate
    from .grammar import _match

    if not ctx.device.vocabulary:
        raise PlanningError(f"{ctx.name} is not a plate: it has no vocabulary of nodal fields")
    refusal = ctx.workspace.fit_refusal(part, ctx.name)
    if refusal:
        raise PlanningError(refusal)
    pos_tol, ang_tol = plan_tolerances(part, opts)
    table, angles, _, _ = _line_table(part, ctx, opts, "vocabulary")
    normals = line_normals(angles)
    rng = np.random.default_rng(seed)
    start_poses = ctx.workspace.random_starts(part, starts, rng)
    out = []
    for j, op in enumerate(table.operators):
        res = simulate(op.sim_fields()[0], part, start_poses, table.durations[j][0],
                       ctx.dynamics, opts.settle)
        eqs = table.equilibria[j]
        which = _match(part, res.final, eqs, part.symmetry_order(), pos_tol, ang_tol,
                       normals[j])
        out.append({"name": op.name, "field": op.fields[0], "line_angle": angles[j],
                    "equilibria": eqs, "starts": start_poses, "final": res.final,
                    "which": which})
    return out
