"""Sensorless orienting by squeezes alone, in either model (§3.3, Fig. 13): the field
model (2Phase: the part turns to its bisector equilibrium in a squeeze field) and
Goldberg's frictionless parallel-jaw gripper (the part turns to decrease its width).

Both give a monotone step squeeze function; Goldberg's planner then finds the squeeze
angles of greatest clearance.  No positioning steps: that is the planner's job
(:mod:`pff_ros.core.planning.planner`)."""

from __future__ import annotations

from dataclasses import dataclass

from ..geometry.part import Part
from .equilibria import gripper_squeeze_function, squeeze_analysis, symmetry_period
from .goldberg import OrientingPlan, plan_orienting

MODELS = ("field", "gripper")


@dataclass
class Orienting:
    """A squeeze plan for one part in one model.  ``symmetry_order`` is the rotational
    symmetry the model sees: the part's for the field, its convex hull's for the
    gripper (jaws touch only the hull); the final orientation is known modulo
    ``2 pi / lcm(symmetry_order, 2)``."""

    model: str
    symmetry_order: int
    plan: OrientingPlan


def squeeze_function(part: Part, model: str):
    """``(reduced squeeze function, symmetry order)`` of the part in ``model``."""
    if model == "field":
        analysis = squeeze_analysis(part)
        if analysis.neutral:
            raise ValueError(
                f"{part.name}: no isolated equilibria in a squeeze field (neutral part)"
            )
        func, seen = analysis.function, part
    elif model == "gripper":
        func = gripper_squeeze_function(part)
        seen = Part(part.geometry.convex_hull, name=part.name)
    else:
        raise ValueError(f"unknown model {model!r} (models: {', '.join(MODELS)})")
    period, k = symmetry_period(seen)
    return func.reduced(period), k


def orient(part: Part, model="field", min_clearance=None) -> Orienting:
    """The maximum-clearance squeeze plan of ``part`` in ``model`` (rad angles; keeps
    ``min_clearance`` rad with up to two extra squeezes when given)."""
    func, k = squeeze_function(part, model)
    try:
        plan = plan_orienting(func, min_clearance)
    except ValueError as exc:
        raise ValueError(f"{part.name} ({model} model): {exc}") from None
    return Orienting(model, k, plan)
