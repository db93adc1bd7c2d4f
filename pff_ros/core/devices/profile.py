"""Device profiles (``config/devices/*.yaml``): what an actuator array or plate can realise.

A profile declares geometry (origin, pitch, rows x cols, or a plate size), control
granularity (``field`` for the ideal device, ``global``, ``row``, ``column``, ``pixel``),
the actuator directions of a pixel, magnitude control (``binary``, ``levels`` with N
levels, ``continuous``), the force per area of one fully-on actuator direction, the
command update rate, the mobilities of its parts, and, for plates, a finite vocabulary
of realisable fields.  See ``msg_docs/devices.md``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from dataclasses import field as dc_field
from functools import lru_cache
from pathlib import Path

import numpy as np

from .dynamics import Dynamics
from .fields import Field, field_from_json
from .jsonpath import load_yaml, number
from .library import config_dir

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
    """A validated device profile.  Arrays have ``rows x cols`` pixels of ``pitch``;
    plates and the ideal device have a ``size`` and realise fields directly."""

    name: str
    description: str
    kind: str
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
    def is_array(self):
        return self.kind == "array"

    @property
    def n_actuators(self):
        return self.rows * self.cols * (len(self.directions) if self.directions is not None else 0)

    def grid_node_near(self, point):
        """The pixel corner nearest to ``point`` (squeeze lines through it run along cell
        edges)."""
        if not self.is_array:
            return np.asarray(point, dtype=float)
        k = np.round((np.asarray(point) - self.origin) / self.pitch)
        k = np.clip(k, 0, [self.cols, self.rows])
        return self.origin + k * self.pitch

    def frames_shape(self, n_frames):
        """Shape and labels of a duty-cycled command: ``n_frames`` commands in a row."""
        shape, labels = self.unit_shape()
        return (int(n_frames), *shape), ("frame", *labels)

    def unit_shape(self):
        """Shape of the command tensor (control units x directions) and its labels."""
        d = len(self.directions) if self.directions is not None else 0
        if self.control == "pixel":
            return (self.rows, self.cols, d), ("row", "col", "direction")
        if self.control == "row":
            return (self.rows, d), ("row", "direction")
        if self.control == "column":
            return (self.cols, d), ("col", "direction")
        if self.control == "global" and self.kind == "array":
            return (1, d), ("unit", "direction")
        if self.kind == "plate":
            return (len(self.vocabulary),), ("mode",)
        return (0,), ("field",)

    def summary(self):
        out = {
            "name": self.name,
            "description": self.description,
            "kind": self.kind,
            "control": self.control,
            "magnitude": self.magnitude_mode,
            "force_per_area": self.force_per_area,
            "update_rate_hz": self.update_rate_hz,
            "workspace": list(
                map(
                    float,
                    (
                        self.workspace.xmin,
                        self.workspace.ymin,
                        self.workspace.xmax,
                        self.workspace.ymax,
                    ),
                )
            ),
        }
        if self.is_array:
            out.update(
                rows=self.rows,
                cols=self.cols,
                pitch=self.pitch.tolist(),
                directions=list(self.direction_names),
                actuators=self.n_actuators,
            )
            if self.magnitude_mode == "levels":
                out["levels"] = self.levels
        if self.kind == "plate":
            out["vocabulary"] = [v.name for v in self.vocabulary]
        return out


def _req(obj, key, where):
    if not isinstance(obj, dict) or key not in obj:
        raise ValueError(f"{where}: missing key {key!r}")
    return obj[key]


def parse_device(data, where="device") -> DeviceProfile:
    """Validate a profile mapping; ValueError names the file and key at fault."""
    if not isinstance(data, dict):
        raise ValueError(f"{where}: expected a mapping")
    name = _req(data, "name", where)
    kind = _req(data, "kind", where)
    if kind not in KINDS:
        raise ValueError(f"{where}.kind: {kind!r} is not one of {', '.join(KINDS)}")
    control = _req(data, "control", where)
    if control not in CONTROLS:
        raise ValueError(f"{where}.control: {control!r} is not one of {', '.join(CONTROLS)}")
    geo = _req(data, "geometry", where)
    origin = np.array(
        [
            number(v, f"{where}.geometry.origin[{i}]")
            for i, v in enumerate(_req(geo, "origin", f"{where}.geometry"))
        ]
    )
    if origin.shape != (2,):
        raise ValueError(f"{where}.geometry.origin: expected [x, y]")
    mag = _req(data, "magnitude", where)
    mode = _req(mag, "mode", f"{where}.magnitude")
    if mode not in MAGNITUDE_MODES:
        raise ValueError(
            f"{where}.magnitude.mode: {mode!r} is not one of {', '.join(MAGNITUDE_MODES)}"
        )
    levels = 2
    if mode == "levels":
        levels = int(_req(mag, "levels", f"{where}.magnitude"))
        if levels < 2:
            raise ValueError(f"{where}.magnitude.levels: need at least 2, got {levels}")
    fpa = number(_req(data, "force_per_area", where), f"{where}.force_per_area", positive=True)
    rate = number(_req(data, "update_rate_hz", where), f"{where}.update_rate_hz", positive=True)
    dyn = Dynamics.from_json(_req(data, "dynamics", where), f"{where}.dynamics")
    boundary = data.get("boundary", "open")
    if boundary not in BOUNDARIES:
        raise ValueError(
            f"{where}.boundary: {boundary!r} is not one of {', '.join(BOUNDARIES)} (wall: the rim "
            "stops parts; open: a part whose centroid leaves the active area is lost)"
        )
    try:
        fences = fence_segments(data.get("fences", []))
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{where}.fences: {exc}") from None
    duty = data.get("duty_cycle")
    frames = 0
    if duty is not None:
        if not isinstance(duty, dict):
            raise ValueError(f"{where}.duty_cycle: expected a mapping {{frames: N}}")
        if kind != "array" or control != "pixel" or mode != "binary":
            raise ValueError(f"{where}.duty_cycle: only binary pixel-controlled arrays cycle "
                             "their actuators for magnitude")
        from .duty import DEFAULT_FRAMES, MAX_FRAMES

        frames = duty.get("frames", DEFAULT_FRAMES)
        whole = isinstance(frames, int) and not isinstance(frames, bool)
        if not whole or not 2 <= frames <= MAX_FRAMES:
            raise ValueError(f"{where}.duty_cycle.frames: an integer from 2 to {MAX_FRAMES}, "
                             f"got {frames!r}")
    scale = data.get("part_scale", {})
    if not isinstance(scale, dict):
        raise ValueError(f"{where}.part_scale: expected a mapping {{min_size: m, hint: text}}")
    min_part_size = (
        number(scale["min_size"], f"{where}.part_scale.min_size", positive=True)
        if "min_size" in scale
        else 0.0
    )
    common = dict(
        min_part_size=min_part_size,
        scale_hint=str(scale.get("hint", "")),
        name=str(name),
        description=str(data.get("description", "")),
        kind=kind,
        origin=origin,
        control=control,
        magnitude_mode=mode,
        force_per_area=fpa,
        update_rate_hz=rate,
        dynamics=dyn,
        levels=levels,
        boundary=boundary,
        fences=fences,
        duty_cycle_frames=frames,
    )
    if kind == "array":
        pitch = np.array(
            [
                number(v, f"{where}.geometry.pitch[{i}]", positive=True)
                for i, v in enumerate(_req(geo, "pitch", f"{where}.geometry"))
            ]
        )
        rows, cols = (
            int(_req(geo, "rows", f"{where}.geometry")),
            int(_req(geo, "cols", f"{where}.geometry")),
        )
        if pitch.shape != (2,) or rows < 1 or cols < 1:
            raise ValueError(f"{where}.geometry: need pitch [px, py] and rows, cols >= 1")
        dirs = np.asarray(_req(data, "directions", where), dtype=float)
        if dirs.ndim != 2 or dirs.shape[1] != 2 or len(dirs) < 1 or not np.all(np.isfinite(dirs)):
            raise ValueError(f"{where}.directions: expected a list of [dx, dy] unit vectors")
        norms = np.hypot(dirs[:, 0], dirs[:, 1])
        if np.any(np.abs(norms - 1) > 1e-9):
            raise ValueError(f"{where}.directions: every direction must be a unit vector")
        names = tuple(data.get("direction_names", [f"d{i}" for i in range(len(dirs))]))
        if len(names) != len(dirs):
            raise ValueError(
                f"{where}.direction_names: {len(names)} names for {len(dirs)} directions"
            )
        if control == "field":
            raise ValueError(
                f"{where}.control: an array is controlled by pixel, row, column or global"
            )
        if "min_size" not in scale:
            # a part within one pixel feels one force: no field turns or centres it
            common.update(min_part_size=float(pitch.max()), scale_hint=(
                f"an array moves parts that span at least one pixel, "
                f"{_length(float(pitch.max()))}; the parts are in metres"))
        return DeviceProfile(
            size=pitch * [cols, rows],
            pitch=pitch,
            rows=rows,
            cols=cols,
            directions=dirs,
            direction_names=names,
            **common,
        )
    size = np.array(
        [
            number(v, f"{where}.geometry.size[{i}]", positive=True)
            for i, v in enumerate(_req(geo, "size", f"{where}.geometry"))
        ]
    )
    vocab = ()
    if kind == "plate":
        entries = _req(data, "vocabulary", where)
        if not isinstance(entries, list) or not entries:
            raise ValueError(f"{where}.vocabulary: a plate needs a non-empty list of fields")
        vocab = tuple(
            VocabularyEntry(
                str(_req(e, "name", f"{where}.vocabulary[{i}]")),
                str(e.get("description", "")),
                field_from_json(
                    _req(e, "field", f"{where}.vocabulary[{i}]"), f"{where}.vocabulary[{i}].field"
                ),
            )
            for i, e in enumerate(entries)
        )
    return DeviceProfile(size=size, vocabulary=vocab, **common)


def devices_dir() -> Path:
    return config_dir() / "devices"


@lru_cache(maxsize=32)
def _load(path: str) -> DeviceProfile:
    with open(path, encoding="utf-8") as fh:
        data = load_yaml(fh, Path(path).name)
    return parse_device(data, Path(path).name)


def device_names():
    return sorted(p.stem for p in devices_dir().glob("*.yaml"))


def load_device(name_or_path, *, files=True) -> DeviceProfile:
    """A device by profile name (``config/devices/NAME.yaml``) or by a YAML path
    (``files=False``, as the nodes ask: profile names only)."""
    if isinstance(name_or_path, DeviceProfile):
        return name_or_path
    from .library import check_name

    spec = check_name(str(name_or_path), "device")
    p = Path(spec)
    try:
        if files and p.suffix in (".yaml", ".yml") and p.is_file():
            return _load(str(p.resolve()))
        path = devices_dir() / f"{spec}.yaml"
        known = path.is_file() and "/" not in spec
    except OSError as exc:
        why = exc.strerror or type(exc).__name__
        raise ValueError(f"device {spec!r}: cannot open ({why})") from None
    if not known:
        raise ValueError(f"unknown device {spec!r} (devices: {', '.join(device_names())})")
    return _load(str(path))
