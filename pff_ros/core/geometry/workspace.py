"""The device's active area and its fences, as the contact simulation, the planner and
the devices see them (m)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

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


def describe_length(metres):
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
                f"part {part.name} is {describe_length(size)} across, "
                f"1/{min(w, h) / size:.0f} of {device_name} "
                f"({describe_length(w)} x {describe_length(h)}), which moves parts of "
                f"{describe_length(self.min_part_size)} and more: another scale"
                + (f" ({self.scale_hint})" if self.scale_hint else "")
            )
        if size < min(w, h):
            return None
        text = (
            f"part {part.name} is {describe_length(size)} across; {device_name} is "
            f"{describe_length(w)} x {describe_length(h)}: it does not fit"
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
