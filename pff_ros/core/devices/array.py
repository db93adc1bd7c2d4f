"""Actuator arrays (the M-CHIP, the microcilia array): ``rows x cols`` pixels of
``pitch``, each with a set of actuator directions, controlled per pixel, per row, per
column or globally, with binary, N-level or continuous magnitudes (§7 "Abstraction
barriers").

Realising a field: each pixel's target is the cell average of the ideal field (exact for
piecewise-constant terms, a 2 x 2 Gauss rule otherwise) divided by the force per area;
the control granularity averages it over rows, columns or the whole array; the vector is
split into a non-negative combination of the pixel's actuator directions (the two whose
cone holds it); magnitudes are clipped to [0, 1] and quantised to the device's levels,
with error diffusion along rows where that lowers the lifted-force error on a reference
part.  A positive multiple ``scale * field`` may be realised exactly instead (a 45 degree
squeeze on a binary array, whose unit components are 0.707): the same equilibria, with
speeds multiplied by ``scale``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..fields.fields import Field
from ..fields.grid import GridField
from ..geometry import integrals
from .profile import DeviceProfile
from .realisation import CompiledField, NotRealisableError, describe_field


@dataclass(frozen=True)
class ArrayDevice(DeviceProfile):
    """An actuator array; its command has one entry per control unit and direction.

    A field is realised per pixel, row, column or globally (``control``), with binary,
    N-level or continuous magnitude, optionally as a duty cycle of ``duty_cycle_frames``
    frames at ``update_rate_hz``.

    See Also
    --------
    DeviceProfile : the attributes every device has
    """

    kind = "array"
    line_angle_step_deg = 45.0  # pixel edges and diagonals

    @property
    def n_actuators(self):
        return self.rows * self.cols * len(self.directions)

    @property
    def magnitude_steps(self):
        """Steps of an actuator's magnitude above off (1 binary, N - 1 for N levels), or
        None when it is continuous."""
        if self.magnitude_mode == "continuous":
            return None
        return 1 if self.magnitude_mode == "binary" else self.levels - 1

    @property
    def controlled_as(self):
        return f"{self.control}-controlled"

    @property
    def controls_each_pixel(self):
        """Whether every pixel has a command of its own (trap arrays need it)."""
        return self.control == "pixel"

    @property
    def free_line_angle(self):
        return {"row": 0.0, "column": 0.5 * math.pi}.get(self.control)

    def partial_reason(self):
        axis = {"row": ("rows", "x"), "column": ("columns", "y")}.get(self.control)
        if axis is None:
            return None
        return (
            f"{self.name} is {self.control}-controlled: every field varies only across the "
            f"{axis[0]}, so no field can fix {axis[1]} (the position along the line is free)"
        )

    def grid_node_near(self, point):
        k = np.round((np.asarray(point) - self.origin) / self.pitch)
        k = np.clip(k, 0, [self.cols, self.rows])
        return self.origin + k * self.pitch

    def cell_centre_near(self, point):
        k = np.floor((np.asarray(point, dtype=float) - self.origin) / self.pitch)
        k = np.clip(k, 0, [self.cols - 1, self.rows - 1])
        return self.origin + (k + 0.5) * self.pitch

    def unit_shape(self):
        d = len(self.directions)
        if self.control == "pixel":
            return (self.rows, self.cols, d), ("row", "col", "direction")
        if self.control == "row":
            return (self.rows, d), ("row", "direction")
        if self.control == "column":
            return (self.cols, d), ("col", "direction")
        return (1, d), ("unit", "direction")

    def display_points(self, stride=1):
        """Every ``stride``-th pixel centre, and the spacing of those (m)."""
        xs = self.origin[0] + (np.arange(self.cols) + 0.5) * self.pitch[0]
        ys = self.origin[1] + (np.arange(self.rows) + 0.5) * self.pitch[1]
        centres = np.stack(np.meshgrid(xs, ys), -1)
        return (centres[::stride, ::stride].reshape(-1, 2),
                float(self.pitch.min()) * stride)

    def default_reference_part(self):
        """A square of about four pixels' width, the scale of parts arrays move."""
        from ..geometry.part import Part

        half = 2.0 * float(self.pitch.max())
        return Part(
            [[[-half, -half], [half, -half], [half, half], [-half, half]]],
            name="reference square",
        )

    def _morph_obstacle(self):
        return None if self.magnitude_mode == "continuous" else super()._morph_obstacle()

    # ---------------------------------------------------------------- commands
    def pixel_commands(self, command):
        """A command tensor of the device's unit shape, spread to ``(rows, cols, D)``."""
        command = np.asarray(command, dtype=float)
        shape = (self.rows, self.cols, command.shape[-1])
        if self.control == "pixel":
            return command
        if self.control == "row":
            return np.broadcast_to(command[:, None, :], shape)
        if self.control == "column":
            return np.broadcast_to(command[None, :, :], shape)
        return np.broadcast_to(command.reshape(1, 1, -1), shape)

    def grid_from_pixels(self, pixels):
        """The GridField that per-pixel commands ``(rows, cols, D)`` in [0, 1] produce."""
        forces = self.force_per_area * (np.asarray(pixels) @ self.directions)
        return GridField(self.origin, self.pitch, forces)

    def realised_from_command(self, command):
        """A tensor with one more leading axis than the unit shape is a duty cycle of
        frames (a :class:`~pff_ros.core.devices.duty.DutyCycle`)."""
        command = np.asarray(command, dtype=float)
        if command.ndim == len(self.unit_shape()[0]) + 1:
            from .duty import DutyCycle

            frames = [self.realised_from_command(c) for c in command]
            average = self.realised_from_command(command.mean(axis=0))
            return DutyCycle(frames, 1.0 / self.update_rate_hz, average)
        return self.grid_from_pixels(self.pixel_commands(command))

    def summary(self):
        out = {
            **super().summary(),
            "rows": self.rows,
            "cols": self.cols,
            "pitch": self.pitch.tolist(),
            "directions": list(self.direction_names),
            "actuators": self.n_actuators,
        }
        if self.magnitude_mode == "levels":
            out["levels"] = self.levels
        return out

    # ---------------------------------------------------------------- realising fields
    def compile(self, field, s=None, nearest=False, allow_scale=True, reference_part=None,
                tol=1e-9):
        """Each pixel's target is the cell average of the field over the force per area;
        the control granularity averages it over units; the vector is split over the
        actuator directions, clipped, scaled where a multiple realises exactly, and
        quantised to the magnitude levels (with error diffusion where that lowers the
        lifted-force error on ``reference_part``), or duty-cycled where the profile
        declares it.  See :meth:`DeviceProfile.compile`."""
        ref = reference_part or self.default_reference_part()
        fpa = self.force_per_area
        averages, samples = _cell_targets(field, self, s)
        target = averages / fpa  # (rows, cols, 2), in actuator units
        peak = float(np.abs(target).max()) or 1.0
        reasons = []
        unit_target = self._per_unit(target, field, tol, peak, reasons)
        coef = decompose(unit_target, self.directions)
        axis_pixel = len(self.directions) == 4 and np.allclose(
            self.directions, [[1, 0], [0, 1], [-1, 0], [0, -1]]
        )
        # the +-x, +-y split is exact by construction; other direction sets are checked
        if not axis_pixel and np.abs(coef @ self.directions - unit_target).max() > 1e-9 * peak:
            reasons.append(
                f"{describe_field(field)} points where {self.name}'s actuator directions "
                f"({', '.join(self.direction_names)}) cannot push"
            )
        scale = 1.0
        top = float(coef.max()) if coef.size else 0.0
        levels = self.magnitude_steps

        def on_levels(c):
            return levels is None or np.abs(np.round(c * levels) / levels - c).max() <= 1e-9

        if top > 1.0 + 1e-12 and not allow_scale:
            reasons.append(
            f"{describe_field(field)} asks {top:.3g} times the force {self.name} can give")
        if allow_scale and top > 0 and (top > 1.0 + 1e-12 or not on_levels(coef)):
            if on_levels(coef / top) or top > 1.0 + 1e-12:
                scale = 1.0 / top
        scaled = coef * scale
        if self.duty_cycle_frames and not reasons and not on_levels(scaled):
            return self._compile_duty_cycle(field, ref, scale, scaled, unit_target, samples)
        if not on_levels(scaled):
            mode = "binary" if self.magnitude_mode == "binary" else f"{self.levels}-level"
            reasons.append(
                f"{describe_field(field)} needs finer magnitude control; {self.name} is {mode}"
            )
        diffusable = levels is not None and self.control == "pixel" and not on_levels(scaled)
        variants = [False, True] if diffusable else [False]
        best = None
        ideal_scaled = scale * field if scale != 1.0 else field
        for diffuse in variants:
            q = quantise(scaled, self, diffuse)
            grid = self.grid_from_pixels(q)
            ferr, merr = _lifted_errors(ideal_scaled, grid, ref, _reference_poses(self, ref))
            if best is None or ferr < best[2]:
                best = (q, grid, ferr, merr, diffuse)
        q, grid, ferr, merr, diffuse = best
        real_cells = (q @ self.directions) * fpa
        diff = np.hypot(*np.moveaxis(real_cells - scale * unit_target * fpa, -1, 0))
        exact = not reasons and float(diff.max()) <= 1e-9 * fpa * max(peak, 1e-300)
        if reasons and not nearest:
            raise NotRealisableError(
                reasons[0] + " (ask for the nearest realisable field to approximate it)"
            )
        # one command per control unit (units with a shared command are identical in q)
        command = {"pixel": q, "row": q[:, 0, :], "column": q[0, :, :], "global": q[:1, 0, :]}[
            self.control
        ]
        shape, labels = self.unit_shape()
        command = np.asarray(command, dtype=float).reshape(shape)
        errors = _error_figures(grid, ideal_scaled, samples, scale, s, diff, fpa,
                                (ferr, merr, diffuse, ref.name))
        if reasons:
            errors["approximations"] = reasons
        return CompiledField(self, field, command, labels, grid, scale, exact, bool(reasons),
                             errors)



    def _per_unit(self, target, field, tol, peak, reasons):
        """The target each control unit can have: per pixel as it is; per row, column or
        for the whole array its mean (the least-squares best field that depends on the
        unit alone).  A field that varies within a unit adds its reason to ``reasons``."""
        if self.control == "pixel":
            return target
        else:
            axis = {"row": 1, "column": 0, "global": (0, 1)}[self.control]
            mean = target.mean(axis=axis, keepdims=True)
            spread = float(np.abs(target - mean).max())
            if spread > tol * peak:
                row_ok = np.abs(target - target.mean(axis=1, keepdims=True)).max() <= tol * peak
                col_ok = np.abs(target - target.mean(axis=0, keepdims=True)).max() <= tol * peak
                need = "per-row" if row_ok else "per-column" if col_ok else "per-pixel"
                word = {
                    "row": "row-controlled",
                    "column": "column-controlled",
                    "global": "globally controlled",
                }
                reasons.append(
                    f"{describe_field(field)} needs {need} control; {self.name} is "
                f"{word[self.control]}"
                )
        return np.broadcast_to(mean, target.shape)

    def _compile_duty_cycle(self, field, ref, scale, scaled, unit_target, samples):
        """A field that needs finer magnitude than a binary pixel array has, as a repeating
        sequence of ``self.duty_cycle_frames`` frames (`pff_ros.core.devices.duty`): each
        actuator on for the rounded share of the frames its coefficient asks for."""
        from .duty import duty_cycle_from_levels, ripple

        n = self.duty_cycle_frames
        ideal_scaled = scale * field if scale != 1.0 else field
        poses = _reference_poses(self, ref)
        best = None
        for diffuse in (False, True):
            q = quantise(scaled, self, diffuse, steps=n)
            grid = self.grid_from_pixels(q)
            ferr, merr = _lifted_errors(ideal_scaled, grid, ref, poses)
            if best is None or ferr < best[2]:
                best = (q, grid, ferr, merr, diffuse)
        q, grid, ferr, merr, diffuse = best
        cycle, frames = duty_cycle_from_levels(self, np.round(q * n).astype(np.int64), n)
        ripple_m, ripple_rad = ripple(cycle, ref, poses, self.dynamics)
        fpa = self.force_per_area
        real_cells = (q @ self.directions) * fpa
        diff = np.hypot(*np.moveaxis(real_cells - scale * unit_target * fpa, -1, 0))
        shape, labels = self.frames_shape(n)
        errors = _error_figures(grid, ideal_scaled, samples, scale, None, diff, fpa,
                                (ferr, merr, diffuse, ref.name))
        errors["duty_cycle"] = {"frames": n, "frame_s": cycle.frame_s, "period_s": cycle.period_s,
                                "ripple_m": ripple_m, "ripple_rad": ripple_rad}
        return CompiledField(self, field, frames.reshape(shape), labels, cycle, scale,
                             False, False, errors)


def _error_figures(grid, ideal_scaled, samples, scale, s, diff, fpa, lifted):
    """The ``errors`` of a compiled field: command vs target (``diff``, N/m^2), realised
    grid vs ideal field over the array (at the Gauss points where those were evaluated,
    else at the pixel centres), and ``lifted = (force, moment, diffusion, part name)``."""
    fast = integrals.compiled()
    if samples is not None and fast is not None:
        mean2, max2 = fast.sample_errors(grid.forces, samples, scale)
    else:
        if samples is None:
            vdiff = grid.forces - ideal_scaled(grid.cell_centres(), s)
        else:
            vdiff = grid.forces[:, None, :, None, :] - scale * samples
        vec2 = np.einsum("...i,...i->...", vdiff, vdiff)
        mean2, max2 = vec2.mean(), vec2.max()
    ferr, merr, diffuse, ref_name = lifted
    return {
        "realisation_rms": float(np.sqrt((diff**2).mean())),
        "realisation_max": float(diff.max()),
        "rms_vector_error": float(np.sqrt(mean2)),
        "max_vector_error": float(np.sqrt(max2)),
        "relative_rms": float(np.sqrt(mean2) / fpa),
        "lifted_force_error": ferr,
        "lifted_moment_error": merr,
        "error_diffusion": bool(diffuse),
        "reference_part": ref_name,
    }


def rect_fraction_positive(x0, x1, y0, y1, a, b, c):
    """Fraction of each rectangle ``[x0, x1] x [y0, y1]`` where ``a x + b y + c > 0``.

    Closed form: with ``R(t) = max(t, 0)^2``, ``d2/dxdy R(L) / (2ab) = H(L)``, so the area
    is a signed sum of R at the four corners (used only where the line crosses the cell,
    so no cancellation); 1-D formulas when the line is parallel to an axis.
    """
    x0, x1, y0, y1 = np.broadcast_arrays(*(np.asarray(v, dtype=float) for v in (x0, x1, y0, y1)))
    area = (x1 - x0) * (y1 - y0)
    corners = np.stack(
        [a * x0 + b * y0 + c, a * x1 + b * y0 + c, a * x0 + b * y1 + c, a * x1 + b * y1 + c]
    )
    frac = np.where(corners.min(0) >= 0, 1.0, 0.0)
    crossing = (corners.max(0) > 0) & (corners.min(0) < 0)
    scale = max(abs(a), abs(b))
    if abs(a) > 1e-12 * scale and abs(b) > 1e-12 * scale:
        r = np.maximum(corners, 0.0) ** 2
        val = (r[3] - r[2] - r[1] + r[0]) / (2.0 * a * b) / np.where(area > 0, area, 1.0)
    elif abs(b) > 0:  # the line is horizontal: y = -(c + a x) / b
        ystar = -(c + a * 0.5 * (x0 + x1)) / b
        inside = (
            np.clip((y1 - ystar) / (y1 - y0), 0, 1)
            if b > 0
            else np.clip((ystar - y0) / (y1 - y0), 0, 1)
        )
        val = inside
    else:
        xstar = -c / a
        val = (
            np.clip((x1 - xstar) / (x1 - x0), 0, 1)
            if a > 0
            else np.clip((xstar - x0) / (x1 - x0), 0, 1)
        )
    return np.where(crossing, np.clip(val, 0.0, 1.0), frac)


def _cell_edges(device):
    xs = device.origin[0] + np.arange(device.cols + 1) * device.pitch[0]
    ys = device.origin[1] + np.arange(device.rows + 1) * device.pitch[1]
    x0, y0 = np.meshgrid(xs[:-1], ys[:-1])
    x1, y1 = np.meshgrid(xs[1:], ys[1:])
    return x0, x1, y0, y1


def cell_targets(field: Field, device, s=None):
    """Average of the field over every pixel, ``(rows, cols, 2)`` (N/m^2): exact for
    constant, squeeze, skewed and coarse radial terms (area fractions on each side of a
    line), a 2 x 2 Gauss rule for the other terms."""
    return _cell_targets(field, device, s)[0]


def _gauss_points(device):
    g = 0.5 / math.sqrt(3.0)
    q = np.array([0.5 - g, 0.5 + g])
    xs = (
        device.origin[0] + (np.arange(device.cols)[:, None] + q[None, :]).ravel() * device.pitch[0]
    )
    ys = (
        device.origin[1] + (np.arange(device.rows)[:, None] + q[None, :]).ravel() * device.pitch[1]
    )
    gx, gy = np.meshgrid(xs, ys)
    return np.stack([gx, gy], -1)


def _cell_targets(field, device, s=None):
    """``(averages, gauss_samples or None)``: the field at the 2 x 2 Gauss points of every
    pixel, ``(rows, 2, cols, 2, 2)``, when a quadrature was needed (reused for the error
    figures)."""
    from ..fields.fields import CoarseRadial, Constant, Morph, Scaled, Skewed, Squeeze, Sum

    def combine(parts, weights):
        avg = sum(w * p[0] for w, p in zip(weights, parts))
        samples = (
            None
            if any(p[1] is None for p in parts)
            else sum(w * p[1] for w, p in zip(weights, parts))
        )
        return avg, samples

    if isinstance(field, Sum):
        return combine(
            [_cell_targets(t, device, s) for t in field.terms], [1.0] * len(field.terms)
        )
    if isinstance(field, Scaled):
        return combine([_cell_targets(field.field, device, s)], [field.factor])
    if isinstance(field, Morph):
        w = float(np.clip(0.0 if s is None else s, 0.0, 1.0))
        return combine(
            [_cell_targets(field.start, device, s), _cell_targets(field.end, device, s)],
            [1 - w, w],
        )
    if isinstance(field, Constant):
        return np.broadcast_to(field.force, (device.rows, device.cols, 2)).copy(), None
    if isinstance(field, CoarseRadial):
        return combine([_cell_targets(t, device, s) for t in field.children], [1.0, 1.0])
    if isinstance(field, (Squeeze, Skewed)):
        n = field.normal
        frac = rect_fraction_positive(*_cell_edges(device), n[0], n[1], -float(n @ field.through))
        push = field.push if isinstance(field, Skewed) else n
        return -field.magnitude * (2.0 * frac - 1.0)[..., None] * push, None
    f = field(_gauss_points(device), s).reshape(device.rows, 2, device.cols, 2, 2)
    avg = f[:, 0, :, 0] + f[:, 0, :, 1]
    avg += f[:, 1, :, 0]
    avg += f[:, 1, :, 1]
    avg *= 0.25
    return avg, f


def decompose(vectors, directions):
    """Non-negative coefficients of ``vectors`` (..., 2) over unit ``directions`` (D, 2):
    each vector is written in the two directions whose cone contains it (exact where the
    directions positively span it; otherwise the projection on the nearest direction)."""
    v = np.asarray(vectors, dtype=float)
    flat = v.reshape(-1, 2)
    d = np.asarray(directions, dtype=float)
    n_dir = len(d)
    if n_dir == 4 and np.allclose(d, [[1, 0], [0, 1], [-1, 0], [0, -1]]):
        # the common +-x, +-y pixel: exact and separable
        out = np.empty((len(flat), 4))
        np.maximum(flat[:, 0], 0, out=out[:, 0])
        np.maximum(flat[:, 1], 0, out=out[:, 1])
        np.maximum(-flat[:, 0], 0, out=out[:, 2])
        np.maximum(-flat[:, 1], 0, out=out[:, 3])
        return out.reshape(v.shape[:-1] + (4,))
    coef = np.zeros((len(flat), n_dir))
    ang = np.mod(np.arctan2(d[:, 1], d[:, 0]), 2 * math.pi)
    order = np.argsort(ang)
    ang_s = ang[order]
    vang = np.mod(np.arctan2(flat[:, 1], flat[:, 0]), 2 * math.pi)
    nonzero = np.hypot(flat[:, 0], flat[:, 1]) > 0
    # index of the last direction at or below the vector's angle (cyclic)
    i0 = (np.searchsorted(ang_s, vang, side="right") - 1) % n_dir
    i1 = (i0 + 1) % n_dir
    a, b = d[order[i0]], d[order[i1]]
    gap = np.mod(ang_s[i1] - ang_s[i0], 2 * math.pi)
    gap = np.where(n_dir == 1, 2 * math.pi, gap)
    det = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
    in_cone = (gap < math.pi - 1e-12) & (np.abs(det) > 1e-12)
    safe = np.where(in_cone, det, 1.0)
    ca = (flat[:, 0] * b[:, 1] - flat[:, 1] * b[:, 0]) / safe
    cb = (a[:, 0] * flat[:, 1] - a[:, 1] * flat[:, 0]) / safe
    rows = np.arange(len(flat))
    ok = in_cone & nonzero & (ca >= -1e-12) & (cb >= -1e-12)
    coef[rows[ok], order[i0[ok]]] += np.maximum(ca[ok], 0.0)
    coef[rows[ok], order[i1[ok]]] += np.maximum(cb[ok], 0.0)
    rest = nonzero & ~ok
    if rest.any():
        proj = flat[rest] @ d.T
        best = np.argmax(proj, axis=1)
        coef[rows[rest], best] = np.maximum(proj[np.arange(rest.sum()), best], 0.0)
    return coef.reshape(v.shape[:-1] + (n_dir,))


def quantise(coef, device, diffuse=False, steps=None):
    """Clip to [0, 1] and round to the device's magnitude levels (or to multiples of
    ``1 / steps``); with ``diffuse`` the rounding error is carried to the next unit along
    the last spatial axis."""
    c = np.clip(coef, 0.0, 1.0)
    if steps is None and device.magnitude_mode == "continuous":
        return c
    if steps is None:
        steps = 1 if device.magnitude_mode == "binary" else device.levels - 1
    if not diffuse or c.ndim < 3:
        return np.round(c * steps) / steps
    out = np.empty_like(c)
    carry = np.zeros(c.shape[:1] + c.shape[2:])
    for j in range(c.shape[1]):  # along columns, vectorised over rows and directions
        want = np.clip(c[:, j] + carry, 0.0, 1.0)
        out[:, j] = np.round(want * steps) / steps
        carry = want - out[:, j]
    return out


def _reference_poses(device, part, n=12, seed=0):
    rng = np.random.default_rng(seed)
    return device.workspace.random_starts(part, n, rng)


def _lifted_errors(ideal, realised, part, poses):
    wi, wr = ideal.lift(part, poses), realised.lift(part, poses)
    fscale = max(np.abs(wi.force).max(), 1e-300)
    mscale = max(np.abs(wi.moment).max(), fscale * part.mass.radius * 1e-3)
    return (
        float(np.abs(wr.force - wi.force).max() / fscale),
        float(np.abs(wr.moment - wi.moment).max() / mscale),
    )
