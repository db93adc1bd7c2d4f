"""Device profiles (``config/devices/*.yaml``): reading and validating them into device
types.

A profile declares geometry (origin, pitch, rows x cols, or a plate size), control
granularity (``field`` for the ideal device, ``global``, ``row``, ``column``, ``pixel``),
the actuator directions of a pixel, magnitude control (``binary``, ``levels`` with N
levels, ``continuous``), the force per area of one fully-on actuator direction, the
command update rate, the mobilities of its parts, and, for plates, a finite vocabulary
of realisable fields.  Its ``kind`` picks the type: :class:`~.ideal.IdealDevice`,
:class:`~.array.ArrayDevice` or :class:`~.plate.PlateDevice`.  See
``msg_docs/devices.md``.
"""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

import numpy as np

from ..fields.field_json import field_from_json
from ..formats.jsonpath import load_yaml, number
from ..formats.resources import config_dir
from ..geometry.workspace import describe_length, fence_segments
from ..physics.dynamics import Dynamics
from .array import ArrayDevice
from .ideal import IdealDevice
from .plate import PlateDevice
from .profile import (
    BOUNDARIES,
    CONTROLS,
    KINDS,
    MAGNITUDE_MODES,
    DeviceProfile,
    VocabularyEntry,
)


def _req(obj, key, where):
    if not isinstance(obj, dict) or key not in obj:
        raise ValueError(f"{where}: missing key {key!r}")
    return obj[key]


def parse_device(data, where="device") -> DeviceProfile:
    """Validate a profile mapping into its device type; ValueError names the file and key
    at fault."""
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
    origin = _vector(_req(geo, "origin", f"{where}.geometry"), f"{where}.geometry.origin")
    if origin.shape != (2,):
        raise ValueError(f"{where}.geometry.origin: expected [x, y]")
    mode, levels = _magnitude(_req(data, "magnitude", where), f"{where}.magnitude")
    fpa = number(_req(data, "force_per_area", where), f"{where}.force_per_area", positive=True)
    rate = number(_req(data, "update_rate_hz", where), f"{where}.update_rate_hz", positive=True)
    dyn = Dynamics.from_json(_req(data, "dynamics", where), f"{where}.dynamics")
    boundary, fences = _walls(data, where)
    frames = _duty_frames(data.get("duty_cycle"), f"{where}.duty_cycle",
                          kind == "array" and control == "pixel" and mode == "binary")
    scale = data.get("part_scale", {})
    if not isinstance(scale, dict):
        raise ValueError(f"{where}.part_scale: expected a mapping {{min_size: m, hint: text}}")
    common = dict(
        min_part_size=(number(scale["min_size"], f"{where}.part_scale.min_size", positive=True)
                       if "min_size" in scale else 0.0),
        scale_hint=str(scale.get("hint", "")),
        name=str(name),
        description=str(data.get("description", "")),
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
        return _array(data, geo, where, common, "min_size" in scale)
    size = _vector(_req(geo, "size", f"{where}.geometry"), f"{where}.geometry.size",
                   positive=True)
    if kind == "plate":
        return PlateDevice(size=size, vocabulary=_vocabulary(data, where), **common)
    return IdealDevice(size=size, **common)


def _vector(values, where, positive=False):
    return np.array([number(v, f"{where}[{i}]", positive=positive)
                     for i, v in enumerate(values)])


def _magnitude(mag, where):
    """``(mode, levels)`` of the ``magnitude`` mapping."""
    mode = _req(mag, "mode", where)
    if mode not in MAGNITUDE_MODES:
        raise ValueError(f"{where}.mode: {mode!r} is not one of {', '.join(MAGNITUDE_MODES)}")
    levels = 2
    if mode == "levels":
        levels = int(_req(mag, "levels", where))
        if levels < 2:
            raise ValueError(f"{where}.levels: need at least 2, got {levels}")
    return mode, levels


def _walls(data, where):
    """``(boundary, fences)``: whether the rim stops parts, and the rails bolted on."""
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
    return boundary, fences


def _duty_frames(duty, where, binary_pixels):
    """Frames per duty-cycle period (0 when the profile declares none)."""
    if duty is None:
        return 0
    if not isinstance(duty, dict):
        raise ValueError(f"{where}: expected a mapping {{frames: N}}")
    if not binary_pixels:
        raise ValueError(f"{where}: only binary pixel-controlled arrays cycle "
                         "their actuators for magnitude")
    from .duty import DEFAULT_FRAMES, MAX_FRAMES

    frames = duty.get("frames", DEFAULT_FRAMES)
    whole = isinstance(frames, int) and not isinstance(frames, bool)
    if not whole or not 2 <= frames <= MAX_FRAMES:
        raise ValueError(f"{where}.frames: an integer from 2 to {MAX_FRAMES}, got {frames!r}")
    return frames


def _array(data, geo, where, common, scale_given):
    pitch = _vector(_req(geo, "pitch", f"{where}.geometry"), f"{where}.geometry.pitch",
                    positive=True)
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
    if common["control"] == "field":
        raise ValueError(
            f"{where}.control: an array is controlled by pixel, row, column or global"
        )
    if not scale_given:
        # a part within one pixel feels one force: no field turns or centres it
        common.update(min_part_size=float(pitch.max()), scale_hint=(
            f"an array moves parts that span at least one pixel, "
            f"{describe_length(float(pitch.max()))}; the parts are in metres"))
    return ArrayDevice(size=pitch * [cols, rows], pitch=pitch, rows=rows, cols=cols,
                       directions=dirs, direction_names=names, **common)


def _vocabulary(data, where):
    entries = _req(data, "vocabulary", where)
    if not isinstance(entries, list) or not entries:
        raise ValueError(f"{where}.vocabulary: a plate needs a non-empty list of fields")
    return tuple(
        VocabularyEntry(
            str(_req(e, "name", f"{where}.vocabulary[{i}]")),
            str(e.get("description", "")),
            field_from_json(
                _req(e, "field", f"{where}.vocabulary[{i}]"), f"{where}.vocabulary[{i}].field"
            ),
        )
        for i, e in enumerate(entries)
    )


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
    (``files=False``, as the nodes ask: profile names only).

    Parameters
    ----------
    name_or_path : str or DeviceProfile
        A profile name, a YAML path, or a device (returned as it is).
    files : bool
        Accept YAML paths.

    Returns
    -------
    DeviceProfile
        An :class:`IdealDevice`, :class:`ArrayDevice` or :class:`PlateDevice`.

    Raises
    ------
    ValueError
        Naming the unknown profile (and the known ones) or what is wrong in the file.
    """
    if isinstance(name_or_path, DeviceProfile):
        return name_or_path
    from ..geometry.library import check_name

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
