"""What every planner family shares: the error type, the options and the device
context (workspace, centre, magnitude, mobilities, exact realisation)."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from dataclasses import field as dc_field

from ..devices import DeviceProfile, load_device
from ..devices.compiler import NotRealisableError, realise_exactly
from ..geometry.workspace import Workspace
from ..physics.dynamics import PLANNING_SETTLE, Dynamics, SettleRule

# The families plan() knows, and how auto treats each: pff_ros.core.planning.registry.


#: Orientation clearance (rad) plans keep by default before every step (issue 24 sec. 4).
DEFAULT_MIN_CLEARANCE = math.radians(2.0)
#: Uniformly random starts that size a plan's first step (issue 24: at least 2,000); each
#: first step is sized for ``PlanOptions.success_share`` of them.
SIZING_STARTS = 2000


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
        Clearance (rad, default 2 deg) that squeeze-based plans keep against orientation
        error before every squeeze, and push plans before every step after the first,
        where up to two more steps buy it; a plan that cannot keep it keeps the most it
        can and says so in its notes.  0 or None: the largest clearance of the shortest
        plans.
    clearance_required : bool
        Fail (PlanningError naming the largest clearance within reach) instead of
        keeping less than ``min_clearance``.
    success_share : float
        Each plan's first step is sized for this share of ``sizing_starts`` uniformly
        random starts (the slowest start is reported separately).
    sizing_starts : int
        Uniformly random starts that size the first step (2,000).  ``plan`` with
        ``auto`` screens the families on a small sample and sizes the ones it verifies
        on the full one.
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
    min_clearance: float | None = DEFAULT_MIN_CLEARANCE  # rad
    clearance_required: bool = False
    success_share: float = 0.999  # share of uniformly random starts each plan serves
    sizing_starts: int = SIZING_STARTS


def plan_tolerances(part, opts):
    return (
        opts.position_tol if opts.position_tol is not None else 0.02 * part.mass.radius,
        opts.angle_tol if opts.angle_tol is not None else 0.02,
    )


class DeviceContext:
    """What a family needs to know of the device: its workspace, the centre (snapped to a
    pixel corner so squeeze lines run along cell edges), the force per area that a unit
    field maps to, the mobilities, how to realise fields on it, and the worker processes
    (:class:`~pff_ros.core.physics.dynamics.Workers`, or None) that may share its large
    sizing batches."""

    def __init__(self, device: DeviceProfile, workspace: Workspace | None = None,
                 workers=None, cache=None):
        self.device = device
        self.workers = workers
        self.workspace = workspace or device.workspace
        self.centre = device.grid_node_near(self.workspace.centre)
        self.magnitude = device.force_per_area
        self.dynamics = device.dynamics
        #: what families work out once per device and reuse (e.g. the exact squeeze angles);
        #: one plan's jobs in one process may share it
        self.cache = {} if cache is None else cache

    @property
    def name(self):
        return self.device.name

    def realise(self, fields):
        """``(strategy_fields, realised_fields)``: the multiple of each field the device
        realises exactly, and what it produces (the field itself where the grid
        reproduces it faithfully, a duty cycle's time average; verification runs on the
        grid and its frames).  PlanningError names the first refusal."""
        try:
            return realise_exactly(self.device, fields, planning=True, realise_one=self.compile)
        except NotRealisableError as exc:
            raise PlanningError(str(exc)) from None

    def compile(self, field):
        """``device.compile(field)``, once per field for this context: sizing asks for a
        plan's duty cycles after realising its fields, and a duty cycle's ripple is
        simulated."""
        done = self.cache.setdefault("compiled", {})
        key = json.dumps(field.to_json(), sort_keys=True)
        if key not in done:
            done[key] = self.device.compile(field)
        return done[key]


    def duty_cycles(self, fields):
        """Per field, the :class:`~pff_ros.core.devices.duty.DutyCycle` the device plays for it,
        or None where it applies one command."""
        from ..devices.duty import DutyCycle

        if not self.device.duty_cycle_frames:  # only binary pixel arrays declare one
            return [None] * len(fields)
        try:
            real = realise_exactly(self.device, fields, realise_one=self.compile)[1]
        except NotRealisableError as exc:
            raise PlanningError(str(exc)) from None
        return [r if isinstance(r, DutyCycle) else None for r in real]


def device_context(device, workspace=None):
    if isinstance(device, DeviceContext):
        return device
    return DeviceContext(load_device(device), workspace)
