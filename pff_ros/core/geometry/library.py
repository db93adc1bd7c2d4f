"""The part library (``config/parts.yaml``) and part files."""

from __future__ import annotations

import math
import os
from functools import lru_cache
from pathlib import Path

import numpy as np

from ..formats.jsonpath import load_yaml
from ..formats.resources import config_dir
from .part import Part


def random_star(vertices, r_min, r_max, seed):
    """Star-shaped polygon with ``vertices`` random radii in [r_min, r_max] (m)."""
    rng = np.random.default_rng(seed)
    ang = np.linspace(0.0, 2.0 * math.pi, int(vertices), endpoint=False)
    ang = ang + rng.uniform(0.0, 0.5, len(ang)) * (2.0 * math.pi / len(ang))
    r = rng.uniform(r_min, r_max, len(ang))
    return [np.column_stack([r * np.cos(ang), r * np.sin(ang)]).tolist()]


def s_part(r_a, r_b, phi_deg, foot_area):
    """Fig. 18: square feet centred at +-(r_a, 0) and +-(r_b cos phi, r_b sin phi)."""
    half = 0.5 * math.sqrt(foot_area)
    phi = math.radians(phi_deg)
    centres = [
        (r_a, 0.0),
        (-r_a, 0.0),
        (r_b * math.cos(phi), r_b * math.sin(phi)),
        (-r_b * math.cos(phi), -r_b * math.sin(phi)),
    ]
    return [
        [
            [cx - half, cy - half],
            [cx + half, cy - half],
            [cx + half, cy + half],
            [cx - half, cy + half],
        ]
        for cx, cy in centres
    ]


_GENERATORS = {"random_star": random_star, "s_part": s_part}


def _build(name, spec):
    if "polygons" in spec:
        return Part(spec["polygons"], name=name)
    gen = spec.get("generator")
    if gen not in _GENERATORS:
        raise ValueError(
            f"part library: part {name!r} has neither polygons nor a known generator "
            f"(known: {', '.join(_GENERATORS)})"
        )
    args = {k: v for k, v in spec.items() if k not in ("generator", "description")}
    return Part(_GENERATORS[gen](**args), name=name)


@lru_cache(maxsize=4)
def _library(path: str):
    with open(path, encoding="utf-8") as fh:
        data = load_yaml(fh, path)
    if not isinstance(data, dict) or not isinstance(data.get("parts"), dict):
        raise ValueError(f"{path}: expected a mapping with 'parts'")
    return data


def part_library(path=None):
    """``{name: description}`` of the library, and its default part name."""
    data = _library(str(path or config_dir() / "parts.yaml"))
    return {k: v.get("description", "") for k, v in data["parts"].items()}, data.get("default")


def default_part_name(path=None):
    return part_library(path)[1]


def library_part(name, path=None) -> Part:
    """A part of the library by name; ValueError listing the names otherwise."""
    data = _library(str(path or config_dir() / "parts.yaml"))
    parts = data["parts"]
    if name not in parts:
        raise ValueError(f"unknown part {name!r} (library parts: {', '.join(sorted(parts))})")
    return _build(name, parts[name])


#: Longest part or device name or path accepted (characters).
MAX_NAME_LENGTH = 255


def part_dirs():
    """The folders nodes may read part files from: ``config/parts`` and the folders in
    ``$PFF_PART_DIRS`` (separated by ``os.pathsep``)."""
    extra = [d for d in os.environ.get("PFF_PART_DIRS", "").split(os.pathsep) if d.strip()]
    return [config_dir() / "parts", *map(Path, extra)]


def check_name(spec, what):
    """A name or path as text of at most MAX_NAME_LENGTH characters (ValueError)."""
    if not isinstance(spec, str) or not spec.strip():
        raise ValueError(f"{what}: expected a non-empty name")
    if len(spec) > MAX_NAME_LENGTH:
        raise ValueError(f"{what}: {len(spec)} characters, longer than {MAX_NAME_LENGTH}")
    if "\x00" in spec:
        raise ValueError(f"{what}: contains a NUL character")
    return spec


def read_part_file(p: Path, spec):
    """Parse a part file (JSON or YAML); errors name the place, never echo the file."""
    from ..formats.jsonpath import MAX_JSON_BYTES, loads_untrusted

    try:
        if p.stat().st_size > MAX_JSON_BYTES:
            raise ValueError(f"part file {spec}: larger than {MAX_JSON_BYTES} bytes")
        text = p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ValueError(f"part file {spec}: cannot read ({type(exc).__name__})") from None
    if p.suffix.lower() == ".json":
        return loads_untrusted(text, f"part file {spec}")
    return load_yaml(text, f"part file {spec}")


def load_part(spec, *, folders=None) -> Part:
    """A part from a library name or a JSON/YAML file with ``polygons`` or ``vertices``.

    Parameters
    ----------
    spec : str
        A library name or a file path.
    folders : list of Path, optional
        When given (the nodes pass :func:`part_dirs`), a file must lie inside one of
        them; any other path is refused without reading it.

    Returns
    -------
    Part

    Raises
    ------
    ValueError
        Naming the unknown part, the refused path or what is wrong in the file.
    """
    spec = check_name(spec if isinstance(spec, str) else str(spec), "part")
    p = Path(spec)
    is_path = p.suffix.lower() in (".json", ".yaml", ".yml") or "/" in spec
    try:
        if folders is not None and is_path:
            where = p.resolve()
            if not any(where.is_relative_to(Path(f).resolve()) for f in folders):
                raise ValueError(
                    f"part file {spec}: outside the part folders "
                    f"({', '.join(str(f) for f in folders)}; add folders with PFF_PART_DIRS)"
                )
        if is_path or (folders is None and p.is_file()):
            if not p.is_file():
                raise ValueError(f"part file not found: {spec}")
            return Part.from_json(read_part_file(p, spec), name=p.stem, path=p.name)
    except OSError as exc:
        why = exc.strerror or type(exc).__name__
        raise ValueError(f"part {spec!r}: cannot open ({why})") from None
    return library_part(spec)
