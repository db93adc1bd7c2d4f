"""Small helpers that read JSON values and name the JSON path of anything wrong."""

from __future__ import annotations

import math


def require(obj, key, path):
    """``obj[key]``, or a ValueError naming ``path.key`` when it is missing."""
    if not isinstance(obj, dict):
        raise ValueError(f"{path}: expected an object, got {type(obj).__name__}")
    if key not in obj:
        raise ValueError(f"{path}.{key}: missing")
    return obj[key]


def number(value, path, positive=False, nonnegative=False):
    """A finite float, or a ValueError naming ``path``."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError(f"{path}: expected a number, got {type(value).__name__}")
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f"{path}: not finite ({value})")
    if positive and not value > 0:
        raise ValueError(f"{path}: must be > 0, got {value}")
    if nonnegative and value < 0:
        raise ValueError(f"{path}: must be >= 0, got {value}")
    return value


def vector(value, path, size=2):
    """A list of ``size`` finite floats."""
    if not isinstance(value, (list, tuple)) or len(value) != size:
        raise ValueError(f"{path}: expected a list of {size} numbers")
    return [number(v, f"{path}[{i}]") for i, v in enumerate(value)]


def points(value, path, minimum=2):
    """A list of ``[x, y]`` points (at least ``minimum``)."""
    if not isinstance(value, (list, tuple)) or len(value) < minimum:
        raise ValueError(f"{path}: expected a list of at least {minimum} [x, y] points")
    return [vector(p, f"{path}[{i}]") for i, p in enumerate(value)]


def check_keys(obj, allowed, path):
    """Reject keys outside ``allowed`` (typos should not pass silently)."""
    extra = sorted(set(obj) - set(allowed))
    if extra:
        raise ValueError(f"{path}.{extra[0]}: unknown key (allowed: {', '.join(sorted(allowed))})")
