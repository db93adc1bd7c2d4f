"""Field compiler: an ideal field and a device -> actuator commands, the realised field,
and honest error figures (§7 "Abstraction barriers").

Arrays: each pixel's target is the cell average of the ideal field (exact for piecewise-
constant terms, a 2 x 2 Gauss rule otherwise) divided by the device's force per area;
the control granularity averages it over rows, columns or the whole array (the least-
squares best field that depends on the unit alone); the vector is split into a non-
negative combination of the pixel's actuator directions (the two directions whose cone
holds it); magnitudes are clipped to [0, 1] and quantised to the device's levels, with
error diffusion along rows where that lowers the lifted-force error on a reference part.
A field the device cannot realise is refused with a reason naming field and device,
unless ``nearest=True``.

The compiler may realise a positive multiple ``scale * field`` exactly (for example a
45 degree squeeze on a binary array, whose unit squeeze components are 0.707): the same
equilibria, with speeds multiplied by ``scale``.  ``allow_scale=False`` forbids it.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from dataclasses import field as dc_field

import numpy as np

from .devices import DeviceProfile
from .fields import Field
from .grid import GridField
from .part import Part


class NotRealisableError(ValueError):
    """The device cannot realise the field; the message names both and says why."""


@dataclass
class CompiledField:
    """Result of :func:`compile_field`.

    Attributes
    ----------
    command : ndarray
        Actuator command tensor, values in [0, 1], shape ``device.unit_shape()``.
    labels : tuple
        Axis labels of ``command`` (``("row", "col", "direction")`` for pixel arrays,
        ``("row", "direction")`` for row arrays, ``("mode",)`` for plates).
    realised : Field
        The field the device produces (a GridField on arrays).
    scale : float
        The realised field approximates ``scale * field``.
    exact : bool
        Every control unit got exactly its target (no direction, granularity,
        saturation or quantisation error; only the array's discreteness remains).
    errors : dict
        ``realisation_rms``/``realisation_max``: command vs target (N/m^2);
        ``rms_vector_error``/``max_vector_error``: realised vs ideal over the array
        (N/m^2, includes discreteness); ``relative_rms``: rms over force per area;
        ``lifted_force_error``/``lifted_moment_error``: relative errors on the
        reference part; ``error_diffusion``: whether it was used.
    """

    device: DeviceProfile
    field: Field
    command: np.ndarray
    labels: tuple
    realised: Field
    scale: float = 1.0
    exact: bool = True
    nearest: bool = False
    errors: dict = dc_field(default_factory=dict)

    def analyse(self, part_radius, s=None):
        """The field analysis (potential, inward criterion, Lemma 4) of the realised field
        over the device area, for parts of ``part_radius``."""
        from .analysis import analyse

        field = getattr(self.realised, "average", self.realised)  # a duty cycle: its mean
        return analyse(field, self.device.workspace, part_radius, s=s)

    def summary(self):
        return {
            "device": self.device.name,
            "field": self.field.to_json(),
            "labels": list(self.labels),
            "shape": list(self.command.shape),
            "scale": self.scale,
            "exact": self.exact,
            "nearest": self.nearest,
            "errors": self.errors,
        }


def exact_errors(**extra):
    """The error figures of an exact realisation (all zero), with ``extra`` entries."""
    return dict(rms_vector_error=0.0, max_vector_error=0.0, relative_rms=0.0, realisation_rms=0.0,
                realisation_max=0.0, **extra)


def _describe(field: Field):
    j = field.to_json()
    kind = j["type"]
    if kind in ("squeeze", "skewed"):
        return f"{kind} field at {math.degrees(j['angle']):.1f} deg"
    return f"{kind} field"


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


def cell_targets(field: Field, device: DeviceProfile, s=None):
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
    from .fields import CoarseRadial, Constant, Morph, Scaled, Skewed, Squeeze, Sum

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
        return combine([_cell_targets(t, device, s) for t in field._parts], [1.0, 1.0])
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


def quantise(coef, device: DeviceProfile, diffuse=False, steps=None):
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


def _realised_grid(device, cmd_pixels):
    forces = device.force_per_area * (cmd_pixels @ device.directions)
    return GridField(device.origin, device.pitch, forces)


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


def default_reference_part(device: DeviceProfile) -> Part:
    """A square of about four pixels' width (or 1/20 of the workspace), the scale of
    parts these devices move."""
    if device.is_array:
        half = 2.0 * float(device.pitch.max())
    else:
        half = 0.025 * float(min(device.size))
    return Part(
        [[[-half, -half], [half, -half], [half, half], [-half, half]]], name="reference square"
    )


def compile_field(
    field: Field,
    device: DeviceProfile,
    s=None,
    nearest=False,
    allow_scale=True,
    reference_part: Part | None = None,
    tol=1e-9,
) -> CompiledField:
    """Compile ``field`` (at step fraction ``s`` for morphs) for ``device``.

    Raises
    ------
    NotRealisableError
        When the device cannot realise the field and ``nearest`` is False.
    """
    if device.kind == "ideal":
        return CompiledField(
            device,
            field,
            np.zeros((0,)),
            ("field",),
            field,
            1.0,
            True,
            False,
            exact_errors(),
        )
    if device.kind == "plate":
        return _compile_plate(field, device, s, nearest)
    ref = reference_part or default_reference_part(device)
    fpa = device.force_per_area
    averages, samples = _cell_targets(field, device, s)
    target = averages / fpa  # (rows, cols, 2), in actuator units
    peak = float(np.abs(target).max()) or 1.0
    reasons = []
    # control granularity
    if device.control == "pixel":
        unit_target = target
    else:
        axis = {"row": 1, "column": 0, "global": (0, 1)}[device.control]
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
                f"{_describe(field)} needs {need} control; {device.name} is {word[device.control]}"
            )
        unit_target = np.broadcast_to(mean, target.shape)
    coef = decompose(unit_target, device.directions)
    axis_pixel = len(device.directions) == 4 and np.allclose(
        device.directions, [[1, 0], [0, 1], [-1, 0], [0, -1]]
    )
    # the +-x, +-y split is exact by construction; other direction sets are checked
    if not axis_pixel and np.abs(coef @ device.directions - unit_target).max() > 1e-9 * peak:
        reasons.append(
            f"{_describe(field)} points where {device.name}'s actuator directions "
            f"({', '.join(device.direction_names)}) cannot push"
        )
    scale = 1.0
    top = float(coef.max()) if coef.size else 0.0
    levels = (
        None
        if device.magnitude_mode == "continuous"
        else (1 if device.magnitude_mode == "binary" else device.levels - 1)
    )

    def on_levels(c):
        return levels is None or np.abs(np.round(c * levels) / levels - c).max() <= 1e-9

    if top > 1.0 + 1e-12 and not allow_scale:
        reasons.append(f"{_describe(field)} asks {top:.3g} times the force {device.name} can give")
    if allow_scale and top > 0 and (top > 1.0 + 1e-12 or not on_levels(coef)):
        if on_levels(coef / top) or top > 1.0 + 1e-12:
            scale = 1.0 / top
    scaled = coef * scale
    if device.duty_cycle_frames and not reasons and not on_levels(scaled):
        return _compile_duty_cycle(field, device, ref, scale, scaled, unit_target, samples)
    if not on_levels(scaled):
        mode = "binary" if device.magnitude_mode == "binary" else f"{device.levels}-level"
        reasons.append(
            f"{_describe(field)} needs finer magnitude control; {device.name} is {mode}"
        )
    variants = [False] + (
        [True]
        if levels is not None and device.control == "pixel" and not on_levels(scaled)
        else []
    )
    best = None
    ideal_scaled = scale * field if scale != 1.0 else field
    for diffuse in variants:
        q = quantise(scaled, device, diffuse)
        grid = _realised_grid(device, q)
        ferr, merr = _lifted_errors(ideal_scaled, grid, ref, _reference_poses(device, ref))
        if best is None or ferr < best[2]:
            best = (q, grid, ferr, merr, diffuse)
    q, grid, ferr, merr, diffuse = best
    real_cells = (q @ device.directions) * fpa
    diff = np.hypot(*np.moveaxis(real_cells - scale * unit_target * fpa, -1, 0))
    exact = not reasons and float(diff.max()) <= 1e-9 * fpa * max(peak, 1e-300)
    if reasons and not nearest:
        raise NotRealisableError(
            reasons[0] + " (ask for the nearest realisable field to approximate it)"
        )
    # one command per control unit (units with a shared command are identical in q)
    command = {"pixel": q, "row": q[:, 0, :], "column": q[0, :, :], "global": q[:1, 0, :]}[
        device.control
    ]
    shape, labels = device.unit_shape()
    command = np.asarray(command, dtype=float).reshape(shape)
    errors = _error_figures(grid, ideal_scaled, samples, scale, s, diff, fpa,
                            (ferr, merr, diffuse, ref.name))
    if reasons:
        errors["approximations"] = reasons
    return CompiledField(device, field, command, labels, grid, scale, exact, bool(reasons), errors)


def _error_figures(grid, ideal_scaled, samples, scale, s, diff, fpa, lifted):
    """The ``errors`` of a compiled field: command vs target (``diff``, N/m^2), realised
    grid vs ideal field over the array (at the Gauss points where those were evaluated,
    else at the pixel centres), and ``lifted = (force, moment, diffusion, part name)``."""
    if samples is None:
        vdiff = grid.forces - ideal_scaled(grid.cell_centres(), s)
    else:
        vdiff = grid.forces[:, None, :, None, :] - scale * samples
    vec2 = np.einsum("...i,...i->...", vdiff, vdiff)
    ferr, merr, diffuse, ref_name = lifted
    return {
        "realisation_rms": float(np.sqrt((diff**2).mean())),
        "realisation_max": float(diff.max()),
        "rms_vector_error": float(np.sqrt(vec2.mean())),
        "max_vector_error": float(np.sqrt(vec2.max())),
        "relative_rms": float(np.sqrt(vec2.mean()) / fpa),
        "lifted_force_error": ferr,
        "lifted_moment_error": merr,
        "error_diffusion": bool(diffuse),
        "reference_part": ref_name,
    }


def _compile_duty_cycle(field, device, ref, scale, scaled, unit_target, samples):
    """A field that needs finer magnitude than a binary pixel array has, as a repeating
    sequence of ``device.duty_cycle_frames`` frames (:mod:`~pff_ros.core.duty`): each
    actuator on for the rounded share of the frames its coefficient asks for."""
    from .duty import duty_cycle_from_levels, ripple

    n = device.duty_cycle_frames
    ideal_scaled = scale * field if scale != 1.0 else field
    poses = _reference_poses(device, ref)
    best = None
    for diffuse in (False, True):
        q = quantise(scaled, device, diffuse, steps=n)
        grid = _realised_grid(device, q)
        ferr, merr = _lifted_errors(ideal_scaled, grid, ref, poses)
        if best is None or ferr < best[2]:
            best = (q, grid, ferr, merr, diffuse)
    q, grid, ferr, merr, diffuse = best
    cycle, frames = duty_cycle_from_levels(device, np.round(q * n).astype(np.int64), n)
    ripple_m, ripple_rad = ripple(cycle, ref, poses, device.dynamics)
    fpa = device.force_per_area
    real_cells = (q @ device.directions) * fpa
    diff = np.hypot(*np.moveaxis(real_cells - scale * unit_target * fpa, -1, 0))
    shape, labels = device.frames_shape(n)
    errors = _error_figures(grid, ideal_scaled, samples, scale, None, diff, fpa,
                            (ferr, merr, diffuse, ref.name))
    errors["duty_cycle"] = {"frames": n, "frame_s": cycle.frame_s, "period_s": cycle.period_s,
                            "ripple_m": ripple_m, "ripple_rad": ripple_rad}
    return CompiledField(device, field, frames.reshape(shape), labels, cycle, scale,
                         False, False, errors)


def _compile_plate(field, device, s, nearest):
    mine = field.to_json()
    for i, entry in enumerate(device.vocabulary):
        if entry.field.to_json() == mine:
            cmd = np.zeros(len(device.vocabulary))
            cmd[i] = 1.0
            return CompiledField(
                device,
                field,
                cmd,
                ("mode",),
                entry.field,
                1.0,
                True,
                False,
                exact_errors(mode=entry.name),
            )
    names = ", ".join(v.name for v in device.vocabulary)
    ws = device.workspace
    xs = np.linspace(ws.xmin, ws.xmax, 41)
    ys = np.linspace(ws.ymin, ws.ymax, 33)
    pts = np.stack(np.meshgrid(xs, ys), -1)
    target = field(pts, s)
    errs = [
        float(np.sqrt((np.hypot(*np.moveaxis(v.field(pts) - target, -1, 0)) ** 2).mean()))
        for v in device.vocabulary
    ]
    if not nearest:
        raise NotRealisableError(
            f"{_describe(field)} is not in {device.name}'s vocabulary ({names}); "
            "a plate realises only its vocabulary"
        )
    i = int(np.argmin(errs))
    cmd = np.zeros(len(device.vocabulary))
    cmd[i] = 1.0
    vec = np.hypot(*np.moveaxis(device.vocabulary[i].field(pts) - target, -1, 0))
    return CompiledField(
        device,
        field,
        cmd,
        ("mode",),
        device.vocabulary[i].field,
        1.0,
        False,
        True,
        {
            "rms_vector_error": errs[i],
            "max_vector_error": float(vec.max()),
            "relative_rms": errs[i] / device.force_per_area,
            "mode": device.vocabulary[i].name,
            "approximations": [f"nearest vocabulary field {device.vocabulary[i].name}"],
        },
    )


def morph_refusal(device: DeviceProfile):
    """Why ``device`` cannot stream a morph step (a field interpolated in time), or None.

    A morph needs continuous magnitudes: the ideal device and arrays with continuous
    actuators stream it; binary or N-level arrays and plates (a finite vocabulary) do
    not.  The planner and the field compiler both ask this one question."""
    if device.kind == "ideal" or (
        device.kind == "array" and device.magnitude_mode == "continuous"
    ):
        return None
    what = (
        "a plate realises only its vocabulary"
        if device.kind == "plate"
        else f"its actuators are {device.magnitude_mode}"
    )
    return (
        f"{device.name} cannot stream a morph step exactly "
        f"(a morph needs continuous magnitudes; {what})"
    )


def single_command(device: DeviceProfile) -> DeviceProfile:
    """``device`` commanding one frame per field (no duty cycle): what tiled batch
    strategies and the squeeze family's exact angles are planned on."""
    return dataclasses.replace(device, duty_cycle_frames=0) if device.duty_cycle_frames \
        else device


#: Relative rms vector error (realised grid against the ideal field over the array) below
#: which a realisation counts as faithful: the grid is the field.
FAITHFUL_RMS = 1e-9


def realise_exactly(device: DeviceProfile, fields, planning=False):
    """``(strategy_fields, realised_fields)``: the multiple of each field that ``device``
    realises exactly, and what it produces (a :class:`~pff_ros.core.duty.DutyCycle`
    where it cycles binary actuators for magnitude).  For ``planning``, a duty cycle
    stands for its time average, and a field the grid reproduces faithfully on a walled
    device (a squeeze along pixel edges: parts never leave the grid) for itself: its
    closed-form lift is 2-4 times as fast as the cell sum and agrees with it to rounding.

    Raises
    ------
    NotRealisableError
        Naming the first field the device cannot realise (or a morph it cannot stream).
    """
    if device.kind == "ideal":
        return list(fields), list(fields)
    out, real = [], []
    for f in fields:
        if f.time_varying:
            reason = morph_refusal(device)
            if reason:
                raise NotRealisableError(reason)
            ends = (compile_field(f.start, device), compile_field(f.end, device))
            if any(c.scale != 1.0 for c in ends):
                raise NotRealisableError(
                    f"{device.name} realises the ends of a morph step only scaled"
                )
            out.append(f)
            real.append(type(f)(ends[0].realised, ends[1].realised))
            continue
        c = compile_field(f, device)
        out.append(f if c.scale == 1.0 else c.scale * f)
        faithful = (planning and c.exact and device.boundary == "wall"
                    and c.errors.get("relative_rms", 1.0) <= FAITHFUL_RMS)
        duty = planning and "duty_cycle" in c.errors
        real.append(out[-1] if faithful else c.realised.average if duty else c.realised)
    return out, real


# ------------------------------------------------------------------ command encoding
def command_layout(shape, labels):
    """``[(label, size, stride), ...]`` per the MultiArrayLayout rules: the stride of a
    dimension is the product of its size and the sizes of all later dimensions."""
    if len(shape) != len(labels):
        raise ValueError(f"command has {len(shape)} axes but {len(labels)} labels")
    strides = []
    acc = 1
    for size in reversed(shape):
        acc *= int(size)
        strides.append(acc)
    return [(lab, int(n), st) for lab, n, st in zip(labels, shape, reversed(strides))]


def decode_command(layout, data, expected_labels, expected_shape):
    """Check a received command against the receiver's own device and return the tensor.

    ``layout`` is ``[(label, size, stride), ...]`` and ``data_offset`` must be 0 (checked
    by the caller).  Raises ValueError naming the first mismatch.
    """
    labels = tuple(d[0] for d in layout)
    if labels != tuple(expected_labels):
        raise ValueError(
            f"command layout labels {list(labels)} do not match the device's "
            f"{list(expected_labels)}"
        )
    sizes = tuple(int(d[1]) for d in layout)
    if sizes != tuple(int(x) for x in expected_shape):
        raise ValueError(
            f"command sizes {list(sizes)} do not match the device's {list(expected_shape)}"
        )
    want = command_layout(expected_shape, expected_labels)
    for (lab, _, stride), (_, _, good) in zip(layout, want):
        if int(stride) != good:
            raise ValueError(f"command stride of {lab!r} is {stride}, expected {good}")
    arr = np.asarray(data, dtype=float)
    total = int(np.prod(expected_shape)) if len(expected_shape) else 0
    if arr.size != total:
        raise ValueError(f"command has {arr.size} values, expected {total}")
    if not np.all(np.isfinite(arr)):
        raise ValueError("command contains NaN or infinite values")
    if arr.size and (arr.min() < 0.0 or arr.max() > 1.0):
        raise ValueError(
            f"command values must lie in [0, 1], got [{arr.min():.3g}, {arr.max():.3g}]"
        )
    return arr.reshape(expected_shape)


def realised_from_command(device: DeviceProfile, command):
    """The field a device produces from a command tensor (what the array driver applies);
    a tensor with one more leading axis than the device's unit shape is a duty cycle of
    frames (a :class:`~pff_ros.core.duty.DutyCycle`)."""
    command = np.asarray(command, dtype=float)
    if device.is_array and command.ndim == len(device.unit_shape()[0]) + 1:
        from .duty import DutyCycle

        frames = [realised_from_command(device, c) for c in command]
        average = realised_from_command(device, command.mean(axis=0))
        return DutyCycle(frames, 1.0 / device.update_rate_hz, average)
    if device.kind == "plate":
        i = int(np.argmax(command)) if command.size else 0
        return None if not command.size or command[i] <= 0 else device.vocabulary[i].field
    if device.control == "pixel":
        pixels = command
    elif device.control == "row":
        pixels = np.broadcast_to(
            command[:, None, :], (device.rows, device.cols, command.shape[-1])
        )
    elif device.control == "column":
        pixels = np.broadcast_to(
            command[None, :, :], (device.rows, device.cols, command.shape[-1])
        )
    else:
        pixels = np.broadcast_to(
            command.reshape(1, 1, -1), (device.rows, device.cols, command.shape[-1])
        )
    return _realised_grid(device, np.asarray(pixels))
