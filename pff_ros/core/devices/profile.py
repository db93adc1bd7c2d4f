"""What every device is: its workspace, its fences, and the questions the planner, the
field compiler and the simulated array ask of it (:class:`DeviceProfile`).  The three
kinds of device answer them in :mod:`.ideal`, :mod:`.array` and :mod:`.plate`."""

from __future__ import annotations

import math
from dataclasses import dataclass
from dataclasses import field as dc_field
from typing import ClassVar

import numpy as np

from ..dynamics import Dynamics
from ..fields import Field
from .realisation import FAITHFUL_RMS, CompiledField, NotRealisableError

CONTROLS = ("field", "global", "row", "column", "pixel")
MAGNITUDE_MODES = ("binary", "levels", "continuous")
BOUNDARIES = ("wall", "open")

#: Most fences a world (or a device profile) takes.
MAX_FENCES = 64


def fence_segments(fences):
    """Fences as a tuple of ``((x0, y0), (x1, y1))`` float pairs (m).

    Raises
    ------
    ValueError
        Naming the fence that is not two distinct finite points.
    """
    out = []
    fences = list(fences)
    if len(fences) > MAX_FENCES:
        raise ValueError(f"{len(fences)} fences; a device takes at most {MAX_FENCES}")
    for i, f in enumerate(fences):
        a = np.asarray(f, dtype=float)
        if a.shape != (2, 2) or not np.all(np.isfinite(a)):
            raise ValueError(f"fence {i}: needs two finite points [[x0, y0], [x1, y1]] (m)")
        if np.hypot(*(a[1] - a[0])) <= 0:
            raise ValueError(f"fence {i}: its two ends coincide")
        out.append((tuple(map(float, a[0])), tuple(map(float, a[1]))))
    return tuple(out)


KINDS = ("ideal", "array", "plate")
DEFAULT_DEVICE = "microcilia"


def _length(metres):
    """A length for people: mm below a metre, m above."""
    return f"{metres * 1e3:.3g} mm" if metres < 1.0 else f"{metres:.3g} m"


@dataclass(frozen=True)
class Workspace:
    """The device's active area (m): part centroids start inside it, shrunk by r_P."""

    xmin: float = -0.01
    ymin: float = -0.01
    xmax: float = 0.01
    ymax: float = 0.01
    min_part_size: float = 0.0  # m: smaller parts are of another scale (the profile's)
    scale_hint: str = ""  # what to use instead, for the refusal

    @property
    def centre(self):
        return np.array([0.5 * (self.xmin + self.xmax), 0.5 * (self.ymin + self.ymax)])

    def random_starts(self, part, n, rng):
        """``n`` body-origin poses with the whole part on the device, any orientation."""
        r = part.mass.radius
        lo = np.array([self.xmin + r, self.ymin + r])
        hi = np.array([self.xmax - r, self.ymax - r])
        if np.any(hi <= lo):
            raise ValueError(
                f"part {part.name!r} (radius {r * 1e3:.2f} mm) does not fit on the device"
            )
        c = lo + (hi - lo) * rng.random((n, 2))
        th = rng.uniform(0.0, 2.0 * math.pi, n)
        return part.pose_from_centroid(c, th)

    def fit_refusal(self, part, device_name="the device"):
        """One line when ``part`` cannot fit this area (None when it can), with the sizes
        and, for a part hundreds of times too large, the likely cause: coordinates in
        millimetres where metres are expected."""
        size = 2.0 * part.mass.radius
        w, h = self.xmax - self.xmin, self.ymax - self.ymin
        if size < self.min_part_size:
            return (
                f"part {part.name} is {_length(size)} across, 1/{min(w, h) / size:.0f} of "
                f"{device_name} ({_length(w)} x {_length(h)}), which moves parts of "
                f"{_length(self.min_part_size)} and more: another scale"
                + (f" ({self.scale_hint})" if self.scale_hint else "")
            )
        if size < min(w, h):
            return None
        text = (
            f"part {part.name} is {_length(size)} across; {device_name} is "
            f"{_length(w)} x {_length(h)}: it does not fit"
        )
        if size > 50.0 * min(w, h) or size > 1.0:
            text += " - are the coordinates in millimetres? parts are in metres"
        return text

    def contains(self, points):
        p = np.atleast_2d(points)
        return (
            (p[:, 0] >= self.xmin)
            & (p[:, 0] <= self.xmax)
            & (p[:, 1] >= self.ymin)
            & (p[:, 1] <= self.ymax)
        )


@dataclass(frozen=True)
class VocabularyEntry:
    name: str
    description: str
    field: Field


@dataclass(frozen=True)
class DeviceProfile:
    """A validated device profile: what one device realises, and how it is commanded.

    The profile's kind is its type (:class:`~.ideal.IdealDevice`,
    :class:`~.array.ArrayDevice`, :class:`~.plate.PlateDevice`); code outside this
    package asks the device (``compile``, ``unit_shape``, ``free_line_angle``,
    ``partial_reason``, ...) and never branches on ``kind`` or ``control``.

    Attributes
    ----------
    origin, size : ndarray
        Lower-left corner and extent of the active area (m).
    control : str
        Control granularity: ``field`` (ideal), ``global``, ``row``, ``column``, ``pixel``.
    magnitude_mode : str
        ``binary``, ``levels`` (``levels`` of them) or ``continuous``.
    force_per_area : float
        Force per area of one fully-on actuator direction (N/m^2).
    update_rate_hz : float
        Command frames per second.
    dynamics : Dynamics
        Nominal mobilities of the parts it moves.
    boundary : str
        ``wall`` (a rim stops parts) or ``open`` (a part that leaves is lost).
    fences : tuple
        ``((x0, y0), (x1, y1))`` segments (m): rails bolted on the device.
    """

    kind: ClassVar[str] = ""

    name: str
    description: str
    origin: np.ndarray
    size: np.ndarray
    control: str
    magnitude_mode: str
    force_per_area: float
    update_rate_hz: float
    dynamics: Dynamics
    pitch: np.ndarray | None = None
    rows: int = 0
    cols: int = 0
    directions: np.ndarray | None = None
    direction_names: tuple = ()
    levels: int = 2
    vocabulary: tuple = dc_field(default_factory=tuple)
    boundary: str = "open"
    fences: tuple = ()  # ((x0, y0), (x1, y1)) segments, m: rails bolted on the device
    duty_cycle_frames: int = 0  # binary pixel arrays: frames per duty-cycle period (0: off)
    min_part_size: float = 0.0
    scale_hint: str = ""

    #: The device realises any field exactly, with no command (the ideal device).
    realises_any_field: ClassVar[bool] = False
    #: The squeeze-line angles the device realises best are multiples of this (deg).
    line_angle_step_deg: ClassVar[float] = 5.0

    @property
    def workspace(self) -> Workspace:
        x0, y0 = self.origin
        return Workspace(
            float(x0),
            float(y0),
            float(x0 + self.size[0]),
            float(y0 + self.size[1]),
            self.min_part_size,
            self.scale_hint,
        )

    @property
    def takes_commands(self):
        """Whether the device is driven by a command tensor (all but the ideal device)."""
        return not self.realises_any_field

    @property
    def n_actuators(self):
        return 0

    @property
    def controlled_as(self):
        """How the device is controlled, in a word or two (for refusals)."""
        return self.kind

    @property
    def free_line_angle(self):
        """Direction (rad) of the only squeeze lines the device realises when it controls
        one axis (row control: 0, column control: pi / 2), else None."""
        return None

    def partial_reason(self):
        """One sentence on why no field of the device fixes the whole pose of a part, or
        None when it can."""
        return None

    def grid_node_near(self, point):
        """The point squeeze lines through ``point`` should run through (arrays: the pixel
        corner nearest to it, so lines run along cell edges)."""
        return np.asarray(point, dtype=float)

    def unit_shape(self):
        """Shape of the command tensor (control units x directions) and its labels."""
        raise NotImplementedError(f"{type(self).__name__} defines no command shape")

    def frames_shape(self, n_frames):
        """Shape and labels of a duty-cycled command: ``n_frames`` commands in a row."""
        shape, labels = self.unit_shape()
        return (int(n_frames), *shape), ("frame", *labels)

    def display_points(self, stride=1):
        """``(points (N, 2), spacing)``: where to draw the field's arrows (m), a 16 x 16
        lattice over the workspace, and the lattice spacing (m)."""
        ws = self.workspace
        xs = np.linspace(ws.xmin, ws.xmax, 17)[:-1] + 0.5 * (ws.xmax - ws.xmin) / 16
        ys = np.linspace(ws.ymin, ws.ymax, 17)[:-1] + 0.5 * (ws.ymax - ws.ymin) / 16
        return np.stack(np.meshgrid(xs, ys), -1).reshape(-1, 2), (ws.xmax - ws.xmin) / 16

    def default_reference_part(self):
        """The part whose lifted forces measure a realisation's error: a square of 1/20
        of the workspace."""
        from ..part import Part

        half = 0.025 * float(min(self.size))
        return Part(
            [[[-half, -half], [half, -half], [half, half], [-half, half]]],
            name="reference square",
        )

    # ---------------------------------------------------------------- realising fields
    def compile(self, field: Field, s=None, nearest=False, allow_scale=True,
                reference_part=None, tol=1e-9) -> CompiledField:
        """Realise ``field`` (at step fraction ``s`` for morphs): command, realised field
        and error figures.

        Raises
        ------
        NotRealisableError
            When the device cannot realise the field and ``nearest`` is False.
        """
        raise NotImplementedError(f"{type(self).__name__} realises no field")

    def realised_from_command(self, command):
        """The field the device produces from a command tensor (what its driver applies)."""
        raise NotImplementedError(f"{type(self).__name__} takes no command")

    def morph_refusal(self):
        """Why the device cannot stream a morph step (a field interpolated in time), or
        None.  A morph needs continuous magnitudes."""
        what = self._morph_obstacle()
        if what is None:
            return None
        return (
            f"{self.name} cannot stream a morph step exactly "
            f"(a morph needs continuous magnitudes; {what})"
        )

    def _morph_obstacle(self):
        return f"its actuators are {self.magnitude_mode}"

    def realise_exactly(self, fields, planning=False, realise_one=None):
        """``(strategy_fields, realised_fields)``: the multiple of each field that the
        device realises exactly, and what it produces (a
        :class:`~pff_ros.core.duty.DutyCycle` where it cycles binary actuators for
        magnitude).  For ``planning``, a duty cycle stands for its time average, and a
        field the grid reproduces faithfully on a walled device (a squeeze along pixel
        edges: parts never leave the grid) for itself: its closed-form lift is 2-4 times
        as fast as the cell sum and agrees with it to rounding.

        Raises
        ------
        NotRealisableError
            Naming the first field the device cannot realise (or a morph it cannot
            stream).

        ``realise_one(field)`` realises one field (default :meth:`compile`; a caller that
        asks again for the same fields passes a cached one).
        """
        realise_one = realise_one or self.compile

        out, real = [], []
        for f in fields:
            if f.time_varying:
                reason = self.morph_refusal()
                if reason:
                    raise NotRealisableError(reason)
                ends = (realise_one(f.start), realise_one(f.end))
                if any(c.scale != 1.0 for c in ends):
                    raise NotRealisableError(
                        f"{self.name} realises the ends of a morph step only scaled"
                    )
                out.append(f)
                real.append(type(f)(ends[0].realised, ends[1].realised))
                continue
            c = realise_one(f)
            out.append(f if c.scale == 1.0 else c.scale * f)
            faithful = (planning and c.exact and self.boundary == "wall"
                        and c.errors.get("relative_rms", 1.0) <= FAITHFUL_RMS)
            duty = planning and "duty_cycle" in c.errors
            real.append(out[-1] if faithful else c.realised.average if duty else c.realised)
        return out, real

    def summary(self):
        """The profile as ``pff devices --json`` prints it."""
        ws = self.workspace
        return {
            "name": self.name,
            "description": self.description,
            "kind": self.kind,
            "control": self.control,
            "magnitude": self.magnitude_mode,
            "force_per_area": self.force_per_area,
            "update_rate_hz": self.update_rate_hz,
            "workspace": [float(v) for v in (ws.xmin, ws.ymin, ws.xmax, ws.ymax)],
        }


