"""What every planner family shares: the error type, the options and the device
context (workspace, centre, magnitude, mobilities, exact realisation)."""

from __future__ import annotations

from dataclasses import dataclass
from dataclasses import field as dc_field

from .compiler import NotRealisableError, realise_exactly
from .devices import DeviceProfile, Workspace, load_device
from .dynamics import PLANNING_SETTLE, Dynamics, SettleRule

#: Every family ``plan`` knows; ``auto`` tries the first four and falls back on the grammar.
#: ``batch`` (many parts: a trap array and the orienting strategy in every cell) is
#: only planned when asked for.
FAMILIES = ("squeeze", "radial", "elliptic", "ufo", "push", "grammar", "batch")
AUTO_FAMILIES = ("squeeze", "radial", "elliptic", "ufo", "push")


class PlanningError(ValueError):
    """A family cannot produce a strategy for this part (the message says why)."""


@dataclass
class PlanOptions:
    """Planner settings.

    Attributes
    ----------
    delta : float
        Squeeze (or G) weight relative to the unit radial field, R + delta S.
    duration_margin : float
        Each duration is the longest settle time * (1 + margin).
    duration_samples : int
        Arbitrary starts pushed through the steps to size the durations.
    position_tol, angle_tol : float or None
        Prediction tolerances (m, rad); default 2% of r_P and 0.02 rad.
    verify : bool
        Verify every strategy before returning it.
    trials : int
        Random starts of the verification (>= 200 by default).
    seed : int
    min_clearance : float or None
        Clearance (rad) that squeeze-based plans must keep against orientation error
        before every squeeze; they may take up to two more squeezes for it.  None:
        the largest clearance of the shortest plans.
    success_share : float
        Push plans size each push for this share of uniformly random starts (the
        slowest start is reported separately).
    goal : {"pose", "orientation"}
        A unique pose (default), or a unique orientation modulo symmetry with the
        position free where the device cannot fix it.  On a row- or column-controlled
        device both give the best reachable result (``metadata.complete`` says whether
        the goal is met).
    """

    delta: float = 0.1
    duration_margin: float = 0.25
    duration_samples: int = 32
    position_tol: float | None = None
    angle_tol: float | None = None
    verify: bool = True
    trials: int = 200
    seed: int = 0
    dynamics: Dynamics = dc_field(default_factory=Dynamics)
    robustness: object = None  # an Uncertainty: prefer the most robust of equal length
    target_success: float | None = None  # with robustness: lengthen steps until reached
    robustness_runs: int = 200
    settle: SettleRule = dc_field(default_factory=lambda: PLANNING_SETTLE)
    goal: str = "pose"  # "pose" or "orientation" (position free where it cannot be fixed)
    min_clearance: float | None = None  # rad
    success_share: float = 0.999  # push durations: share of uniformly random starts served


def plan_tolerances(part, opts):
    return (
        opts.position_tol if opts.position_tol is not None else 0.02 * part.mass.radius,
        opts.angle_tol if opts.angle_tol is not None else 0.02,
    )


class DeviceContext:
    """What a family needs to know of the device: its workspace, the centre (snapped to a
    pixel corner so squeeze lines run along cell edges), the force per area that a unit
    field maps to, the mobilities, and how to realise fields on it."""

    def __init__(self, device: DeviceProfile, workspace: Workspace | None = None):
        self.device = device
        self.workspace = workspace or device.workspace
        self.centre = device.grid_node_near(self.workspace.centre)
        self.magnitude = device.force_per_area
        self.dynamics = device.dynamics

    @property
    def name(self):
        return self.device.name

    def realise(self, fields):
        """``(strategy_fields, realised_fields)``: the multiple of each field the device
        realises exactly, and what it produces.  PlanningError names the first refusal."""
        try:
            return realise_exactly(self.device, fields)
        except NotRealisableError as exc:
            raise PlanningError(str(exc)) from None


def device_context(device, workspace=None):
    if isinstance(device, DeviceContext):
        return device
    return DeviceContext(load_device(device), workspace)
