"""Strategies: sequences of (field, duration) steps, their predictions and JSON form.

The JSON schema ``pff_ros/strategy/1`` is a public contract (``msg_docs/strategy.md``):
other nodes and external tools read and write it.
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass
from dataclasses import field as dc_field

import numpy as np

from ..fields.field_json import field_from_json
from ..fields.fields import Field, samples_refusal
from ..formats.jsonpath import loads_untrusted, number, vector
from ..formats.schema import check
from ..geometry.part import Part
from ..physics.dynamics import Dynamics

SCHEMA = "pff_ros/strategy/1"
#: Most steps a strategy may hold (planned strategies hold a handful).
MAX_STEPS = 1000
#: Longest step, s of model time (about 11.6 days; planned steps last seconds to minutes).
MAX_STEP_DURATION = 1e6


@dataclass
class Step:
    """One field applied for ``duration`` seconds.

    Parameters
    ----------
    field : Field
        What the step asks for (the device realises it: :mod:`pff_ros.core.run.engine`).
    duration : float
        Seconds of simulated time at the strategy's mobilities.
    """

    field: Field
    duration: float

    def __post_init__(self):
        if not (
            isinstance(self.duration, (int, float))
            and math.isfinite(self.duration)
            and 0 < self.duration <= MAX_STEP_DURATION
        ):
            raise ValueError(
                f"step duration must be a positive number of seconds up to {MAX_STEP_DURATION:g}"
                f", got {self.duration!r}"
            )

    def to_json(self):
        return {"field": self.field.to_json(), "duration": float(self.duration)}


#: Coordinates a prediction may leave free (``predicted.free``).
FREE_COORDINATES = ("x", "y", "along_line")


@dataclass
class Prediction:
    """Where a strategy leaves the part: equilibrium poses (body origin, world frame),
    the part's rotational symmetry order k (angles count modulo 2 pi / k) and the
    tolerances within which a final pose counts as the predicted one.

    Parameters
    ----------
    poses : ndarray (K, 3)
        The predicted poses ``(x, y, theta)`` (m, rad).
    symmetry_order : int
        k: angles count modulo ``2 pi / k``.
    position_tol : float
        How far (m) a final position may be from a predicted one.
    angle_tol : float
        How far (rad) a final angle may be from a predicted one.
    free : tuple of str
        What the strategy does not fix (empty: the pose is unique up to the listed
        poses): ``"x"``, ``"y"``, or ``"along_line"`` - translation along the last
        squeeze line, whose direction is ``free_line_angle`` (rad, world frame).
        Tolerances apply to the rest.
    free_line_angle : float, optional
    """

    poses: np.ndarray
    symmetry_order: int = 1
    position_tol: float = 1e-4
    angle_tol: float = 0.05
    free: tuple = ()
    free_line_angle: float | None = None

    def __post_init__(self):
        self.free = tuple(self.free)
        bad = [f for f in self.free if f not in FREE_COORDINATES]
        if bad:
            raise ValueError(
                f"predicted.free: {bad[0]!r} is not one of {', '.join(FREE_COORDINATES)}"
            )
        if "along_line" in self.free and self.free_line_angle is None:
            raise ValueError("predicted.free_line_angle: needed with free 'along_line'")

    def to_json(self):
        out = {
            "poses": np.asarray(self.poses, dtype=float).tolist(),
            "symmetry_order": int(self.symmetry_order),
            "tolerance": {"position": float(self.position_tol), "angle": float(self.angle_tol)},
            "free": list(self.free),
        }
        if "along_line" in self.free:
            out["free_line_angle"] = float(self.free_line_angle)
        return out

    @classmethod
    def from_json(cls, obj, path="predicted", validated=False):
        """Parse ``predicted``; the structure is checked against the JSON Schema
        (``#/$defs/prediction``) unless the caller ``validated`` it already."""
        if not validated:
            check(obj, "prediction", path)
        tol = obj["tolerance"]
        line = obj.get("free_line_angle")
        return cls(
            np.array([vector(p, f"{path}.poses[{i}]", 3) for i, p in enumerate(obj["poses"])]),
            int(obj["symmetry_order"]),
            number(tol["position"], f"{path}.tolerance.position", positive=True),
            number(tol["angle"], f"{path}.tolerance.angle", positive=True),
            tuple(obj.get("free", [])),
            None if line is None else number(line, f"{path}.free_line_angle"),
        )

    def errors(self, part: Part, poses):
        """Position (m) and angle (rad) error of each pose to the nearest predicted pose,
        up to symmetry; see :func:`pose_errors`."""
        return pose_errors(part, poses, self)

    def within(self, part: Part, poses):
        """Which poses count as the predicted result: within ``position_tol`` and
        ``angle_tol`` of a predicted pose, up to symmetry; NaN poses never do.

        Returns
        -------
        ndarray (P,) of bool
        """
        dpos, dang = pose_errors(part, poses, self)
        return (dpos <= self.position_tol) & (dang <= self.angle_tol)

    def only(self, i):
        """The prediction of pose ``i`` alone, with the same symmetry and tolerances: for
        checking a pose against its own predicted pose rather than the nearest."""
        return Prediction(np.asarray(self.poses)[i:i + 1], self.symmetry_order,
                          self.position_tol, self.angle_tol, self.free, self.free_line_angle)

    def describe(self):
        """The outcome in words: one pose, or how many (and a half turn apart when so),
        and what is left free."""
        n = len(self.poses)
        if n == 1:
            text = "one orientation" if self.free else "one pose"
        else:
            text = f"{n} orientations" if self.free else f"{n} poses"
            if n == 2:
                d = abs(math.remainder(float(self.poses[1][2] - self.poses[0][2]), 2.0 * math.pi))
                if abs(d - math.pi) <= max(self.angle_tol, 1e-6):
                    text += ", a half turn apart"
        return text + self.describe_free()

    def describe_free(self):
        """``""`` or ``", position free along the line at 0 deg"`` and the like."""
        if "along_line" in self.free:
            deg = math.degrees(float(self.free_line_angle)) % 180.0
            return f", position free along the line at {deg:.0f} deg"
        if self.free:
            return ", " + " and ".join(self.free) + " free"
        return ""


@dataclass(frozen=True)
class PlanReport:
    """What the planner reports about a strategy, typed: a read-only view of
    ``Strategy.metadata`` (its JSON keys, msg_docs/strategy.md, are the contract).

    Attributes
    ----------
    notes : tuple of str
    clearance : float or None
        Orientation error (rad) tolerated before every step (``clearance.min``).
    step_orientations : tuple of tuple or None
        The orientations (rad) each step leaves, modulo the part's symmetry.
    durations_sample : int or None
        Uniformly random starts the first step was sized on.
    complete : bool or None
        Whether the goal is met (partial-pose devices); ``reason`` why not.
    reason : str or None
    pose_shares : dict
        Predicted pose ``(x, y, theta)`` -> share of the verification's random starts.
    cells, slots, capacity : int or None
        A batch strategy's trap cells, a row packing's slots, and the parts either holds
        one per place in every drop.
    """

    notes: tuple = ()
    clearance: float | None = None
    step_orientations: tuple | None = None
    durations_sample: int | None = None
    complete: bool | None = None
    reason: str | None = None
    pose_shares: dict = dc_field(default_factory=dict)
    cells: int | None = None
    slots: int | None = None
    capacity: int | None = None

    @property
    def places(self):
        """The cells or slots of a batch layout (None for a single-part strategy)."""
        return self.cells if self.cells is not None else self.slots

    @classmethod
    def of(cls, metadata):
        """The report in ``metadata`` (missing keys: None or empty)."""
        m = metadata or {}
        steps = m.get("step_orientations")
        return cls(
            notes=tuple(m.get("notes", ())),
            clearance=(m.get("clearance") or {}).get("min"),
            step_orientations=None if steps is None else tuple(tuple(s) for s in steps),
            durations_sample=(m.get("durations") or {}).get("sample"),
            complete=m.get("complete"),
            reason=m.get("reason"),
            pose_shares={tuple(float(v) for v in p["pose"]): p["share"]
                         for p in (m.get("reachable") or {}).get("poses", [])},
            cells=m.get("cells"),
            slots=m.get("slots"),
            capacity=m.get("capacity") if isinstance(m.get("capacity"), int) else None,
        )


@dataclass
class Strategy:
    """A field sequence for one part on one device: what the planner makes, the field
    compiler streams and the engine runs; ``to_json``/``from_json`` are the
    ``pff_ros/strategy/1`` contract (msg_docs/strategy.md).

    Parameters
    ----------
    part : Part
    steps : list of Step
    device : str
        The device profile it was planned for.
    family : str
        The planner family that made it (``custom`` for hand-made ones).
    dynamics : Dynamics
        The mobilities its durations are simulated seconds at.
    predicted : Prediction, optional
        Where it leaves the part.
    metadata : dict
        What the planner reports (:attr:`report` reads it typed).

    Examples
    --------
    >>> from pff_ros.core import Squeeze, Step, Strategy, load_part
    >>> s = Strategy(load_part("rect_3x1"), [Step(Squeeze(0.0), 2.0), Step(Squeeze(1.0), 3.0)])
    >>> s.total_duration
    5.0
    """

    part: Part
    steps: list
    device: str = "ideal"
    family: str = "custom"
    dynamics: Dynamics = dc_field(default_factory=Dynamics)
    predicted: Prediction | None = None
    metadata: dict = dc_field(default_factory=dict)
    #: What devices produce for the steps, once computed
    #: (:func:`~pff_ros.core.run.engine.realised_fields`): ``id(device) -> (device,
    #: step fields, realised fields)``.  Not part of the strategy's value or JSON.
    realised: dict = dc_field(default_factory=dict, init=False, repr=False, compare=False)

    @property
    def total_duration(self):
        return float(sum(s.duration for s in self.steps))

    def __getstate__(self):  # pickles (plan workers, Dask) travel without the realised
        state = dict(self.__dict__)
        state["realised"] = {}
        return state

    @property
    def report(self) -> PlanReport:
        """What the planner reported (``metadata``), typed."""
        return PlanReport.of(self.metadata)

    def time_basis(self):
        """What the durations mean, in one line: simulated seconds at the mobilities the
        strategy records (its device profile's nominal ``dynamics``), and how to
        calibrate them for a real device."""
        d = self.dynamics
        return (
            f"times are simulated seconds at {self.device}'s nominal mobilities (profile "
            f"dynamics: translational {d.translational_mobility:g} (m/s)/(N/m^2), rotational "
            f"{d.rotational_mobility:g}); on a device whose parts move k times as fast, "
            "divide them by k"
        )

    def to_json(self):
        out = {
            "schema": SCHEMA,
            "part": self.part.to_json(),
            "device": self.device,
            "family": self.family,
            "dynamics": self.dynamics.to_json(),
            "steps": [s.to_json() for s in self.steps],
            "predicted": None if self.predicted is None else self.predicted.to_json(),
        }
        if self.metadata:
            out["metadata"] = self.metadata
        return out

    def dumps(self, **kw):
        return json.dumps(self.to_json(), **kw)

    @classmethod
    def from_json(cls, obj):
        """Parse a strategy object: its structure is checked against the published JSON
        Schema (``msg_docs/strategy.schema.json``, :mod:`pff_ros.core.formats.schema`), then
        numbers for finiteness and the part's geometry; ValueError messages start with the
        JSON path."""
        check(obj)
        part = Part.from_json(obj["part"], path="part", validated=True)
        dynamics = Dynamics.from_json(obj["dynamics"])
        steps = []
        for i, st in enumerate(obj["steps"]):
            p = f"steps[{i}]"
            fld = field_from_json(st["field"], f"{p}.field", validated=True)
            steps.append(Step(fld, number(st["duration"], f"{p}.duration", positive=True)))
        too_costly = samples_refusal([s.field for s in steps])
        if too_costly:
            raise ValueError(f"steps: {too_costly}")
        pred = obj["predicted"]
        predicted = None if pred is None else Prediction.from_json(pred, validated=True)
        return cls(part, steps, obj["device"], obj["family"], dynamics, predicted,
                   obj.get("metadata", {}))

    @classmethod
    def loads(cls, text):
        """Parse strategy JSON text as untrusted input (size, depth and number limits of
        :func:`~pff_ros.core.formats.jsonpath.loads_untrusted`); ValueError names what is wrong."""
        return cls.from_json(loads_untrusted(text, "strategy"))


def strategy_id(text):
    """The id of a strategy message: the first 16 hex digits of the SHA-256 of its text
    (UTF-8), as the planner and the field compilers name it in acknowledgements."""
    return hashlib.sha256(str(text).encode("utf-8", "surrogatepass")).hexdigest()[:16]


def nearest_prediction(part: Part, final, predicted: Prediction):
    """Distance of final poses to the nearest predicted pose, up to symmetry.

    Positions compare world centroids (m), only in the coordinates the prediction fixes
    (``predicted.free``); angles compare modulo ``2 pi / k``.

    Returns
    -------
    position_error, angle_error : ndarray (P,)
    index : ndarray (P,) of int
        The predicted pose each final pose is nearest to (scaled by the tolerances).
    """
    final = np.atleast_2d(final)
    pred = np.atleast_2d(predicted.poses)
    cf = part.centroid_world(final)
    cp = part.centroid_world(pred)
    period = 2.0 * math.pi / predicted.symmetry_order
    gap = cf[:, None, :] - cp[None, :, :]
    free = predicted.free
    if "along_line" in free:  # only the offset across the line counts
        a = float(predicted.free_line_angle)
        dpos = np.abs(gap @ np.array([-math.sin(a), math.cos(a)]))
    elif "x" in free and "y" in free:
        dpos = np.zeros(gap.shape[:2])
    elif "x" in free:
        dpos = np.abs(gap[..., 1])
    elif "y" in free:
        dpos = np.abs(gap[..., 0])
    else:
        dpos = np.linalg.norm(gap, axis=-1)
    dang = np.mod(final[:, None, 2] - pred[None, :, 2] + 0.5 * period, period) - 0.5 * period
    dang = np.abs(dang)
    scale_pos = predicted.position_tol
    scale_ang = predicted.angle_tol
    best = np.argmin(np.maximum(dpos / scale_pos, dang / scale_ang), axis=1)
    rows = np.arange(len(final))
    return dpos[rows, best], dang[rows, best], best


def pose_errors(part: Part, final, predicted: Prediction):
    """Distance of final poses to the nearest predicted pose, up to symmetry and in the
    coordinates the prediction fixes: ``(position_error, angle_error)``, each (P,); see
    :func:`nearest_prediction`."""
    dpos, dang, _ = nearest_prediction(part, final, predicted)
    return dpos, dang


__all__ = [
    "FREE_COORDINATES",
    "MAX_STEPS",
    "MAX_STEP_DURATION",
    "SCHEMA",
    "Step",
    "Prediction",
    "Strategy",
    "nearest_prediction",
    "pose_errors",
    "strategy_id",
]
