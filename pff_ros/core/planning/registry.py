"""Planner families as a registry: every family :func:`~pff_ros.core.planning.planner.plan`
knows, in one place, with what ``auto`` needs to know of it.

A :class:`Family` names its planning function (``plan(part, ctx, opts, progress)`` returns
a :class:`~pff_ros.core.run.strategy.Strategy`), its verification (``verify(strategy, ctx,
opts, progress, stop_at_failure)`` returns a verification with ``success_rate`` and
``to_json``), the devices it applies to, and its place in ``auto``: planned in the first
round, late, only as the fall-back, or only when asked for.

Examples
--------
>>> from pff_ros.core.planning.registry import FAMILIES, family
>>> FAMILIES[:3]
('squeeze', 'radial', 'elliptic')
>>> family("push").screened
False
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

from .plan_context import PlanningError


def _random_starts(strategy, ctx, opts, progress=None, stop_at_failure=False):
    """The verification of a single-part strategy: ``opts.trials`` random starts on the
    fields the device realises (with contacts where the strategy pushes)."""
    from ..run.verification import verify

    return verify(strategy, opts.trials, opts.seed, ctx.workspace, settle=opts.settle,
                  stop_at_failure=stop_at_failure, progress=progress)


def _one_drop(strategy, ctx, opts, progress=None, stop_at_failure=False):
    """The verification of a batch strategy (a trap array or a row packing): one seeded
    drop of as many parts as it holds (at most 8), run with contacts."""
    from ..run.batches import batch_plan_from_strategy, run_batch
    from ..run.row_packing import row_packing_from_strategy, run_row_packing
    from ..run.verification import BatchVerification

    if strategy.family == "row_packing":
        plan_ = row_packing_from_strategy(strategy, ctx.device)
        n = max(1, min(plan_.capacity or plan_.slots, 8))
        out = run_row_packing(plan_, n, [opts.seed])[0]
    else:
        plan_ = batch_plan_from_strategy(strategy, ctx.device)
        n = max(1, min(plan_.capacity or plan_.cells, 8))
        out = run_batch(plan_, n, seed=opts.seed)
    return BatchVerification(parts=n, oriented=int(out.oriented.sum()),
                             jammed=int(out.jammed.sum()), between_cells=int(out.between.sum()),
                             max_overlap=out.max_overlap, seed=opts.seed, summary=out.summary())


def _whole_pose(ctx):
    from .partial import cannot_fix_reason, partial_device

    return cannot_fix_reason(ctx.device) if partial_device(ctx.device) else None


def _walls(ctx):
    from .push_plans import no_walls

    return _whole_pose(ctx) or no_walls(ctx)


def _partial_pose(ctx):
    from .partial import partial_device

    return None if partial_device(ctx.device) else f"{ctx.name} can fix the whole pose"


def _trap_array(ctx):
    from .batch import trap_array_refusal

    return trap_array_refusal(ctx.device)


@dataclass(frozen=True)
class Family:
    """One planner family.

    Attributes
    ----------
    name : str
        As ``--family`` and the planner node's ``family`` parameter take it.
    plan : callable
        ``plan(part, ctx, opts, progress=None) -> Strategy``; raises PlanningError (or
        ValueError) saying why it has no strategy.
    refusal : callable
        ``refusal(ctx) -> str or None``: why the family does not apply to the device.
    verify : callable
        ``verify(strategy, ctx, opts, progress=None, stop_at_failure=False)``.
    auto : {"first", "last", "fallback", "never"}
        ``first``: ``auto`` plans it with the others (some of them late, see
        ``half_turn_symmetric``, ``duty_cycled`` and ``pushes``); ``last``: for a part
        without 2-fold symmetry, after all of those, when none left one verified pose;
        ``fallback``: only when no other verifies; ``never``: only when asked for.
    screened : bool
        ``auto`` sizes it on a small sample first, and on the full one only when it is
        verified or returned.
    half_turn_symmetric : bool
        Its fields are symmetric under the half turn: no plan of it leaves one pose for a
        part without 2-fold symmetry.
    duty_cycled : bool
        It needs magnitude control: on binary pixel arrays its fields are duty cycles.
    pushes : bool
        It pushes parts against walls (sized and verified with contacts, the costliest).
    selectable : bool
        A user may ask for it by name (``partial`` is what the others become on a device
        that cannot fix the whole pose).
    """

    name: str
    plan: Callable
    refusal: Callable = _whole_pose
    verify: Callable = _random_starts
    auto: str = "first"
    screened: bool = True
    half_turn_symmetric: bool = False
    duty_cycled: bool = False
    pushes: bool = False
    selectable: bool = True


def _squeeze(part, ctx, opts, progress=None):
    from .families import squeeze_family

    return squeeze_family(part, ctx, opts)


def _radial(part, ctx, opts, progress=None):
    from .families import radial_family

    return radial_family(part, ctx, opts)


def _elliptic(part, ctx, opts, progress=None):
    from .families import elliptic_family

    return elliptic_family(part, ctx, opts)


def _ufo(part, ctx, opts, progress=None):
    from .families import ufo_family

    return ufo_family(part, ctx, opts)


def _push(part, ctx, opts, progress=None):
    from .push_plans import push_family

    return push_family(part, ctx, opts)


def _unbalanced(part, ctx, opts, progress=None):
    from .unbalanced import unbalanced_family

    return unbalanced_family(part, ctx, opts)


def _grammar(part, ctx, opts, progress=None):
    from .families import grammar_family

    return grammar_family(part, ctx, opts, progress=progress)


def _batch(part, ctx, opts, progress=None, *, plan_single):
    """The batch layout that holds more parts, as far as the capacity cache knows
    (:func:`~pff_ros.core.planning.batch_layout.plan_batch_layout`): the trap array with
    the single-part strategy in every cell, or the row packing.  ``plan_single(part,
    device, opts, progress)`` plans the single-part strategy (the planner passes its own:
    a family does not import the planner)."""
    from .batch_layout import plan_batch_layout

    layout = plan_batch_layout(part, ctx.device,
                               lambda p, d, o: plan_single(p, d, o, progress), opts,
                               capacity="cached")
    strategy = layout.plan.strategy
    strategy.metadata["notes"] = [f"layout: {why}" for why in layout.choice] + list(
        layout.plan.notes)
    return strategy


def _partial(part, ctx, opts, progress=None, family="auto"):
    from .partial import plan_partial

    return plan_partial(part, ctx, opts, family, opts.goal, progress)


REGISTRY = {
    f.name: f
    for f in (
        Family("squeeze", _squeeze, half_turn_symmetric=True),
        Family("radial", _radial, half_turn_symmetric=True, duty_cycled=True),
        Family("elliptic", _elliptic, half_turn_symmetric=True, duty_cycled=True),
        Family("ufo", _ufo, duty_cycled=True),
        Family("push", _push, refusal=_walls, screened=False, pushes=True),
        # last: its search counts each step's transient band against its clearance, so
        # it finds fewer plans than the others, and each costs more to find (the bands
        # and ripples are simulated); it is planned where they leave more than one pose
        Family("unbalanced", _unbalanced, auto="last", duty_cycled=True),
        Family("grammar", _grammar, auto="fallback"),
        Family("batch", _batch, refusal=_trap_array, verify=_one_drop, auto="never"),
        Family("partial", _partial, refusal=_partial_pose, auto="never", selectable=False),
    )
}

#: Every family a user may ask for, in the order ``auto`` considers them.
FAMILIES = tuple(name for name, f in REGISTRY.items() if f.selectable)
#: The families ``auto`` plans (the grammar is its fall-back).
AUTO_FAMILIES = tuple(name for name, f in REGISTRY.items() if f.auto == "first")
#: The families ``auto`` plans last, for a part without 2-fold symmetry, when the others
#: leave more than one verified pose.
AUTO_LAST = tuple(name for name, f in REGISTRY.items() if f.auto == "last")


def family(name) -> Family:
    """The registered family ``name``.

    Raises
    ------
    PlanningError
        Naming the families there are.
    """
    f = REGISTRY.get(name)
    if f is None or not f.selectable:
        raise PlanningError(f"unknown family {name!r} (choose auto, {', '.join(FAMILIES)})")
    return f
