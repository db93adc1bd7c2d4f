"""What every device is: its workspace, its fences, and the questions the planner, the
field compiler and the simulated array ask of it (:class:`DeviceProfile`).  The three
kinds of device answer them in :mod:`.ideal`, :mod:`.array` and :mod:`.plate`."""

from __future__ import annotations

from dataclasses import dataclass
from dataclasses import field as dc_field
from typing import ClassVar

import numpy as np

from ..fields.fields import Field
from ..geometry.workspace import Workspace
from ..physics.dynamics import Dynamics
from .realisation import FAITHFUL_RMS, CompiledField, NotRealisableError

CONTROLS = ("field", "global", "row", "column", "pixel")
MAGNITUDE_MODES = ("binary", "levels", "continuous")
BOUNDARIES = ("wall", "open")

KINDS = ("ideal", "array", "plate")
DEFAULT_DEVICE = "microcilia"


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

    def cell_centre_near(self, point):
        """Where the centre of a field about ``point`` sits best on the actuators (arrays:
        the centre of the pixel holding it, so that no four pixels meet under the centre
        of a pendulum R + delta G; elsewhere the point itself)."""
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
        from ..geometry.part import Part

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
        :class:`~pff_ros.core.devices.duty.DutyCycle` where it cycles binary actuators for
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


