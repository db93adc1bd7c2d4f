"""Pictures of fields, parts and runs (matplotlib, headless)."""

from __future__ import annotations

import math
import textwrap

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import PathPatch  # noqa: E402
from matplotlib.path import Path as MplPath  # noqa: E402

from .core.devices import ArrayDevice  # noqa: E402
from .core.fields.fields import Field  # noqa: E402
from .core.geometry.part import Part  # noqa: E402

MM = 1e3  # pictures are drawn in millimetres


def part_patch(part: Part, pose, **kw):
    """A matplotlib patch of the part at ``pose`` (holes drawn as holes), in mm."""
    geom = part.world_geometry(pose)
    polys = [geom] if geom.geom_type == "Polygon" else list(geom.geoms)
    verts, codes = [], []
    for poly in polys:
        for ring in [poly.exterior, *poly.interiors]:
            xy = np.asarray(ring.coords) * MM
            verts.extend(xy.tolist())
            codes.extend([MplPath.MOVETO] + [MplPath.LINETO] * (len(xy) - 2) + [MplPath.CLOSEPOLY])
    return PathPatch(MplPath(verts, codes), **kw)


def sample_grid(extent, n, centres=False):
    """Quiver sample positions (m) over ``extent``: ``n`` per side on the edges, or with
    ``centres`` at the middles of ``n`` equal cells (never on the edges, and for even
    ``n`` never on the centre lines, where squeeze fields change sign)."""
    if centres:
        xs = extent[0] + (np.arange(n) + 0.5) * (extent[2] - extent[0]) / n
        ys = extent[1] + (np.arange(n) + 0.5) * (extent[3] - extent[1]) / n
    else:
        xs = np.linspace(extent[0], extent[2], n)
        ys = np.linspace(extent[1], extent[3], n)
    return xs, ys


def draw_field(ax, field: Field, extent, n=21, s=None, centres=False, reach=0.83, **kw):
    """Quiver of ``field`` over ``extent = (xmin, ymin, xmax, ymax)`` (m).  The longest
    arrow spans ``reach`` sample spacings (below 0.5, arrows of neighbours never meet).
    A duty cycle (a binary array's frames played in turn) is drawn as its time average."""
    from .core.devices.duty import is_duty_cycle

    if is_duty_cycle(field):
        field = field.average
    xs, ys = sample_grid(extent, n, centres)
    gx, gy = np.meshgrid(xs, ys)
    f = field(np.stack([gx, gy], -1), s)
    norm = np.hypot(f[..., 0], f[..., 1])
    scale = norm.max() if norm.max() > 0 else 1.0
    ax.quiver(
        gx * MM,
        gy * MM,
        f[..., 0] / scale,
        f[..., 1] / scale,
        color=kw.get("color", "0.6"),
        angles="xy",
        scale_units="xy",
        scale=kw.get("arrow_scale", 1.0 / (reach * (xs[1] - xs[0]) * MM)),
        width=0.003,
        zorder=1,
    )


def draw_cells(ax, tiled):
    """The lines between the cells of a trap array (a Tiled field), in mm."""
    x0, y0 = tiled.origin * MM
    sx, sy = tiled.cell * MM
    xs = x0 + sx * np.arange(tiled.cols + 1)
    ys = y0 + sy * np.arange(tiled.rows + 1)
    ax.vlines(xs, ys[0], ys[-1], colors="0.75", lw=0.6, ls=":", zorder=0.5)
    ax.hlines(ys, xs[0], xs[-1], colors="0.75", lw=0.6, ls=":", zorder=0.5)


def free_line_of(prediction):
    """The free line's angle (rad) of a prediction that leaves it free, else None."""
    if prediction is not None and "along_line" in prediction.free:
        return float(prediction.free_line_angle)
    return None


def plot_run(
    part: Part,
    steps,
    starts,
    finals,
    trajectories,
    path,
    title="",
    extent=None,
    predicted=None,
    cells=None,
    free_line=None,
):
    """Snapshots of a strategy run: one panel per step with the step's field,
    the part at the step's start poses (light) and end poses (dark), and the
    centroid paths.  ``steps`` is a list of ``(label, field)``; ``trajectories``
    a list per step of per-start ``[t, x, y, theta]`` arrays.  ``predicted`` poses are
    drawn dashed; with ``free_line`` (rad: the prediction leaves the position along a
    line free) each predicted pose is drawn as that line through its centroid instead.
    Writes ``path``."""
    n = len(steps)
    fig, axes = plt.subplots(1, n, figsize=(4.2 * n, 4.4), squeeze=False)
    colors = plt.cm.viridis(np.linspace(0, 0.9, len(starts)))
    if extent is None:
        pts = np.vstack([t[:, 1:3] for tr in trajectories for t in tr])
        pad = 1.5 * part.mass.radius
        extent = (
            pts[:, 0].min() - pad,
            pts[:, 1].min() - pad,
            pts[:, 0].max() + pad,
            pts[:, 1].max() + pad,
        )
    for k, (ax, (label, fld)) in enumerate(zip(axes[0], steps)):
        draw_field(ax, fld, extent, s=0.5 if fld.time_varying else None)
        if cells is not None:
            draw_cells(ax, cells)
        for i in range(len(starts)):
            tr = trajectories[k][i]
            ax.add_patch(
                part_patch(part, tr[0, 1:], facecolor=colors[i], alpha=0.2, edgecolor=colors[i])
            )
            ax.add_patch(
                part_patch(
                    part, tr[-1, 1:], facecolor=colors[i], alpha=0.75, edgecolor="k", lw=0.6
                )
            )
            c = part.centroid_world(tr[:, 1:])
            ax.plot(c[:, 0] * MM, c[:, 1] * MM, "-", color=colors[i], lw=1.0)
        if predicted is not None and k == n - 1:
            for pose in np.atleast_2d(predicted):
                if free_line is None:
                    ax.add_patch(
                        part_patch(part, pose, fill=False, edgecolor="red", lw=1.5, ls="--")
                    )
                    continue
                c = part.centroid_world(pose[None])[0]
                d = np.array([math.cos(free_line), math.sin(free_line)])
                span = 2.0 * max(extent[2] - extent[0], extent[3] - extent[1])
                ends = np.array([c - span * d, c + span * d]) * MM
                ax.plot(ends[:, 0], ends[:, 1], "--", color="red", lw=1.2,
                        label="predicted: free along this line")
        ax.set_xlim(extent[0] * MM, extent[2] * MM)
        ax.set_ylim(extent[1] * MM, extent[3] * MM)
        ax.set_aspect("equal")
        # a long label (a zoned sum) in lines of the panel's width, at most three
        text = textwrap.shorten(f"step {k + 1}: {label}", 150, placeholder=" ...")
        ax.set_title("\n".join(textwrap.wrap(text, 50)), fontsize=9)
        ax.set_xlabel("x (mm)")
        if k == 0:
            ax.set_ylabel("y (mm)")
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return _save(fig, path)


# ------------------------------------------------------------------ figures of issue 5
STABLE_COLOR = "#1a9850"
UNSTABLE_COLOR = "#d73027"
PART_COLOR = "#4575b4"


#: path -> [(pixel box (x0, y0, width, height) from the image's bottom-left, xlim, ylim)]
#: of every axes of the last figure saved there (lets tests read the picture's pixels)
LAYOUT = {}
DPI = 110


def _save(fig, path):
    fig.set_dpi(DPI)
    fig.savefig(path, dpi=DPI)
    fig.canvas.draw()
    LAYOUT[str(path)] = [
        (ax.get_window_extent().bounds, ax.get_xlim(), ax.get_ylim()) for ax in fig.axes
    ]
    plt.close(fig)
    return path


def plot_field(part: Part, field: Field, pose, path, extent=None, title=None):
    """A part on a field: quiver of the field, the part outline (filled), its centroid
    (black x) and its pivot in a unit radial field (white o)."""
    from .core.analysis.equilibria import pivot_point

    pose = np.asarray(pose, dtype=float)
    r = part.mass.radius
    c = part.centroid_world([pose])[0]
    if extent is None:
        extent = (c[0] - 1.6 * r, c[1] - 1.6 * r, c[0] + 1.6 * r, c[1] + 1.6 * r)
    fig, ax = plt.subplots(figsize=(5, 5))
    draw_field(ax, field, extent, n=25)
    ax.add_patch(
        part_patch(part, pose, facecolor=PART_COLOR, alpha=0.85, edgecolor="k", lw=1.0, zorder=2)
    )
    ax.plot(c[0] * MM, c[1] * MM, "x", color="k", ms=10, mew=2, zorder=4, label="centroid")
    v, _ = pivot_point(part)
    pv = part.world_points(v[None], [pose])[0, 0]
    ax.plot(
        pv[0] * MM,
        pv[1] * MM,
        "o",
        mfc="white",
        mec="k",
        ms=8,
        zorder=3,
        label="pivot (radial field)",
    )
    ax.set_xlim(extent[0] * MM, extent[2] * MM)
    ax.set_ylim(extent[1] * MM, extent[3] * MM)
    ax.set_aspect("equal")
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("y (mm)")
    ax.legend(loc="upper right", fontsize=8)
    ax.set_title(title or f"{part.name} on a {field.type_name} field", fontsize=10)
    fig.tight_layout()
    return _save(fig, path)


def _step_plot(ax, func, color, label):
    """A squeeze function as a step graph over [0, 2 pi) (degrees)."""
    psi = np.linspace(0, 2 * math.pi, 2001)
    out = np.mod(func(psi), math.pi)
    # add the period back so the steps rise monotonically over two periods
    out = out + math.pi * np.floor(psi / math.pi)
    out = np.where(out < psi - math.pi / 2, out + math.pi, out)
    ax.plot(np.degrees(psi), np.degrees(out), color=color, lw=1.5, label=label)


def plot_squeeze_functions(part: Part, path):
    """Fig. 12 b, c and Fig. 13: the field's turn function (normalised moment at the
    bisector) with stable (green) and unstable (red) equilibria, its squeeze function, and
    the parallel-jaw gripper's squeeze function beside it."""
    from .core.analysis.equilibria import (
        gripper_squeeze_function,
        squeeze_analysis,
        squeeze_moment,
    )

    an = squeeze_analysis(part)
    psi = np.linspace(0, 2 * math.pi, 1441)
    m, _ = squeeze_moment(part, psi)
    scale = part.mass.area * part.mass.radius
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.8))
    ax = axes[0]
    ax.plot(np.degrees(psi), m / scale, color="0.2", lw=1.2)
    ax.axhline(0, color="0.6", lw=0.8)
    for e in an.equilibria:
        ax.plot(
            math.degrees(e.psi),
            0,
            "o",
            color=STABLE_COLOR if e.stable else UNSTABLE_COLOR,
            ms=7,
            zorder=3,
        )
    ax.set_title("turn function: moment at the bisector / (A r_P)", fontsize=9)
    ax.set_xlabel("orientation (deg)")
    if an.function is not None:
        _step_plot(axes[1], an.function, PART_COLOR, "field")
    axes[1].set_title("squeeze function: unit squeeze field", fontsize=9)
    g = gripper_squeeze_function(part)
    _step_plot(axes[2], g, "#984ea3", "gripper")
    axes[2].set_title("squeeze function: parallel-jaw gripper", fontsize=9)
    for ax in axes[1:]:
        ax.plot([0, 360], [0, 360], color="0.8", lw=0.8, ls="--")
        ax.set_xlabel("initial orientation (deg)")
        ax.set_ylabel("final orientation (deg)")
    for ax in axes:
        ax.set_xlim(0, 360)
    fig.suptitle(f"{part.name}: squeeze field vs gripper (Fig. 12, 13)", fontsize=10)
    fig.tight_layout()
    return _save(fig, path)


def plot_potential_moment(parts, path, colors=("#1b9e77", "#d95f02", "#7570b3")):
    """Fig. 20: lifted potential U and moment M over theta for parts with their reference
    point (centroid) held at the origin of a unit squeeze along the y axis."""
    from .core.fields.fields import Squeeze

    field = Squeeze(math.pi / 2)
    theta = np.linspace(-math.pi, math.pi, 721)
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8))
    for part, col in zip(parts, colors):
        poses = part.pose_from_centroid(np.zeros((len(theta), 2)), theta)
        u = field.lifted_potential(part, poses) / (part.mass.area * part.mass.radius)
        mo = field.lift(part, poses).moment / (part.mass.area * part.mass.radius)
        axes[0].plot(np.degrees(theta), u, color=col, lw=1.5, label=part.name)
        axes[1].plot(np.degrees(theta), mo, color=col, lw=1.5, label=part.name)
    axes[0].set_title("lifted potential U / (A r_P)", fontsize=9)
    axes[1].set_title("lifted moment M / (A r_P)", fontsize=9)
    axes[1].axhline(0, color="0.6", lw=0.8)
    for ax in axes:
        ax.set_xlabel("theta (deg)")
        ax.set_xlim(-180, 180)
        ax.legend(fontsize=8)
    fig.suptitle("S-part with shrinking feet in a squeeze along the y axis (Fig. 20)", fontsize=10)
    fig.tight_layout()
    return _save(fig, path)


def plot_command_map(compiled, path):
    """Which actuators fire, per direction (black on, white off), and the realised field."""
    dev = compiled.device
    if not isinstance(dev, ArrayDevice):
        raise ValueError("a command map needs an actuator array device")
    shape, labels = dev.unit_shape()
    cmd = np.asarray(compiled.command)
    if cmd.ndim == len(shape) + 1:  # a duty cycle: the share of frames each actuator is on
        cmd = cmd.mean(axis=0)
    cmd = dev.pixel_commands(cmd)
    nd = cmd.shape[-1]
    ws = dev.workspace
    ext = (ws.xmin * MM, ws.xmax * MM, ws.ymin * MM, ws.ymax * MM)
    fig, axes = plt.subplots(1, nd + 1, figsize=(3.2 * (nd + 1), 3.6))
    for d in range(nd):
        axes[d].imshow(
            cmd[..., d],
            origin="lower",
            cmap="Greys",
            vmin=0,
            vmax=1,
            extent=ext,
            interpolation="nearest",
        )
        axes[d].set_title(f"actuators {dev.direction_names[d]}", fontsize=9)
    # arrows at cell middles (no empty edge row or column, none on the squeeze lines)
    # and short enough never to meet across a line where the field changes sign
    n = min(dev.cols, 24) // 2 * 2
    draw_field(axes[-1], compiled.realised, (ws.xmin, ws.ymin, ws.xmax, ws.ymax), n=n,
               centres=True, reach=0.45)
    axes[-1].set_title("realised field", fontsize=9)
    for ax in axes:
        ax.set_aspect("equal")
        ax.set_xlabel("x (mm)")
    fig.suptitle(
        f"{dev.name}: {compiled.field.type_name} field, scale {compiled.scale:.3g}, "
        f"{'exact' if compiled.exact else 'approximated'}",
        fontsize=10,
    )
    fig.tight_layout()
    return _save(fig, path)


def trajectory_sampler(bounds, trajectories):
    """``pose_at(t) -> (step index, poses (P, 3))`` at model time ``t`` from per-step,
    per-start ``[t, x, y, theta]`` trajectories (step ``i`` starts at ``bounds[i]``)."""

    def pose_at(t):
        i = min(int(np.searchsorted(bounds, t, side="right") - 1), len(trajectories) - 1)
        out = []
        for tr in trajectories[i]:
            tt = tr[:, 0] - tr[0, 0] + bounds[i]
            out.append([np.interp(t, tt, tr[:, j]) for j in (1, 2, 3)])
        return i, np.array(out)

    return pose_at


def motion_frame_times(part, bounds, pose_at, frames, samples=2000, rest_share=0.1):
    """Model times (s) of ``frames`` animation frames spaced by motion, not by time: the
    cumulative motion (centroid travel in part radii plus turning in radians, summed over
    the parts) is split evenly, with ``rest_share`` of the frames spread over time so a
    long rest still shows.  A strategy whose one step
    lasts 500 s while parts move for 5 s then gets its frames where the parts move."""
    total = float(bounds[-1])
    t = np.linspace(0.0, total, samples)
    poses = np.array([pose_at(tt)[1] for tt in t])  # (T, P, 3)
    c = np.stack([part.centroid_world(p) for p in poses])  # (T, P, 2)
    step = np.linalg.norm(np.diff(c, axis=0), axis=-1) / part.mass.radius
    step = step + np.abs(np.diff(poses[..., 2], axis=0))
    motion = np.concatenate([[0.0], np.cumsum(step.sum(axis=1))])
    if motion[-1] <= 0:
        return np.linspace(0.0, total, frames)
    warped = (1.0 - rest_share) * motion / motion[-1] + rest_share * t / total
    times = np.interp(np.linspace(0.0, 1.0, frames), warped, t)
    return times


def _write_gif(fig, draw, n_frames, path, fps, progress=None):
    """Draw frames ``draw(0) ... draw(n_frames - 1)`` of ``fig`` into an animated GIF.

    ``draw(k)`` updates the figure and returns ``(moving, new_background)``: the artists
    that change from frame to frame (parts, the title; and the axes' spines, which lie
    over the parts) and whether anything else changed.
    Everything else is rendered once per background and each frame only draws the moving
    artists over it (blitting); ``progress(fraction)`` after each frame."""
    from PIL import Image

    canvas = fig.canvas
    frames, background = [], None
    for k in range(n_frames):
        moving, new_background = draw(k)
        if new_background or background is None:  # the background without what moves
            for artist in moving:
                artist.set_visible(False)
            canvas.draw()
            background = canvas.copy_from_bbox(fig.bbox)
            for artist in moving:
                artist.set_visible(True)
            canvas.draw()  # this frame in full (it also places the title)
        else:
            canvas.restore_region(background)
            for artist in moving:
                artist.axes.draw_artist(artist)
        frames.append(Image.frombuffer("RGBA", canvas.get_width_height(),
                                       bytes(canvas.buffer_rgba()), "raw", "RGBA", 0, 1)
                      .convert("RGB"))
        if progress is not None:
            progress((k + 1) / n_frames)
    frames[0].save(path, save_all=True, append_images=frames[1:], duration=int(1000 / fps),
                   loop=0)


def animate_run(
    part: Part,
    strategy,
    trajectories,
    path,
    fields=None,
    frames=60,
    extent=None,
    fps=12,
    cells=None,
    progress=None,
):
    """Animated GIF of a run: parts from every start, the current step's field behind.
    ``trajectories`` is a list per step of per-start ``[t, x, y, theta]`` arrays;
    ``progress(fraction)`` after each frame written."""
    from .core.run.engine import step_starts

    bounds = step_starts([s.duration for s in strategy.steps])
    fields = fields or [s.field for s in strategy.steps]
    if extent is None:
        pts = np.vstack([t[:, 1:3] for tr in trajectories for t in tr])
        pad = 1.5 * part.mass.radius
        extent = (
            pts[:, 0].min() - pad,
            pts[:, 1].min() - pad,
            pts[:, 0].max() + pad,
            pts[:, 1].max() + pad,
        )
    n_starts = len(trajectories[0])
    colors = plt.cm.viridis(np.linspace(0, 0.9, n_starts))
    fig, ax = plt.subplots(figsize=(5, 5))

    pose_at = trajectory_sampler(bounds, trajectories)
    times = motion_frame_times(part, bounds, pose_at, frames)

    shown = {"step": None, "parts": []}  # the field drawn, and this frame's part patches

    def draw(frame):
        t = times[frame]
        i, poses = pose_at(t)
        new_step = shown["step"] != i
        if new_step:  # the field behind changes only at a step boundary
            ax.clear()
            shown["step"], shown["parts"] = i, []
            draw_field(ax, fields[i], extent, n=17)
            if cells is not None:
                draw_cells(ax, cells)
            ax.set_xlim(extent[0] * MM, extent[2] * MM)
            ax.set_ylim(extent[1] * MM, extent[3] * MM)
            ax.set_aspect("equal")
        _replace_patches(ax, shown, [
            part_patch(part, p, facecolor=colors[k], alpha=0.8, edgecolor="k", lw=0.6)
            for k, p in enumerate(poses)])
        title = ax.set_title(f"step {i + 1}/{len(fields)}  model time t = {t:.2f} s",
                             fontsize=9)
        return shown["parts"] + list(ax.spines.values()) + [title], new_step

    _write_gif(fig, draw, frames, path, fps, progress)
    plt.close(fig)
    return path


def _replace_patches(ax, shown, patches):
    """Take the last frame's part patches off ``ax`` and put ``patches`` on: a frame
    redraws only what moved."""
    for old in shown["parts"]:
        old.remove()
    shown["parts"] = [ax.add_patch(p) for p in patches]


def animate_feed(plan, outcome, path, fps=12, max_frames=90, progress=None):
    """Animated GIF of a feeder stream: parts (coloured by arrival) entering at the left,
    turning onto the zone lines and leaving at the right; delivered parts disappear.
    ``progress(fraction)`` after each frame written."""
    part, ws = plan.part, plan.device.workspace
    frames = outcome.trajectories
    if not frames:
        raise ValueError("animate_feed needs a run recorded with record=True")
    step = max(1, len(frames) // max_frames)
    frames = frames[::step]
    fig, ax = plt.subplots(figsize=(6, 6))
    extent = (ws.xmin, ws.ymin, ws.xmax, ws.ymax)
    colors = plt.cm.viridis(np.linspace(0, 0.9, 12))

    draw_field(ax, plan.realised, extent, n=17)  # one field all along: drawn once
    ax.set_xlim(extent[0] * MM, extent[2] * MM)
    ax.set_ylim(extent[1] * MM, extent[3] * MM)
    ax.set_aspect("equal")
    ax.set_xlabel("x (mm): inlet left, outlet right")
    shown = {"parts": []}

    def draw(k):
        t, poses, lost = frames[k]
        _replace_patches(ax, shown, [
            part_patch(part, p, facecolor=colors[i % 12], alpha=0.85, edgecolor="k", lw=0.6)
            for i, (p, gone) in enumerate(zip(poses, lost)) if not gone])
        title = ax.set_title(f"{part.name} feeder on {plan.device.name}, t = {t:.1f} s",
                             fontsize=9)
        return shown["parts"] + list(ax.spines.values()) + [title], False

    _write_gif(fig, draw, len(frames), path, fps, progress)
    plt.close(fig)
    return path


def plot_vocabulary(part: Part, device, nodes, path):
    """Fig. 22: one panel per field of a plate's vocabulary - the plate, the field, its
    nodal line, the part at its random starts (outlines) and where the field brings it
    (filled, one colour per equilibrium: orientation and offset across the line; the
    position along the line is free)."""
    ws = device.workspace
    extent = (ws.xmin, ws.ymin, ws.xmax, ws.ymax)
    fig, axes = plt.subplots(1, len(nodes), figsize=(4.6 * len(nodes), 4.4), squeeze=False)
    colors = plt.get_cmap("tab10")
    for ax, node in zip(axes[0], nodes):
        draw_field(ax, node["field"], extent, n=14, centres=True, reach=0.45)
        curve = node["field"].curve * MM
        ax.plot(curve[:, 0], curve[:, 1], "-", color="#7b3294", lw=2.0, zorder=2,
                label="nodal line")
        for pose in node["starts"]:
            ax.add_patch(part_patch(part, pose, facecolor="none", edgecolor="0.55", lw=0.8,
                                    ls="--", zorder=2))
        for pose, k in zip(node["final"], node["which"]):
            ax.add_patch(part_patch(part, pose, facecolor=colors(int(k) % 10), alpha=0.8,
                                    edgecolor="k", lw=0.8, zorder=3))
        thetas = ", ".join(
            f"{math.degrees(t) % 360:.0f}" for t in node["equilibria"][:, 2]
        )
        ax.set_title(
            f"{node['name']}: {len(node['equilibria'])} equilibria, theta {thetas} deg\n"
            f"(free along the line at {math.degrees(node['line_angle']):.0f} deg)",
            fontsize=9,
        )
        ax.set_xlim(extent[0] * MM, extent[2] * MM)
        ax.set_ylim(extent[1] * MM, extent[3] * MM)
        ax.set_aspect("equal")
        ax.set_xlabel("x (mm)")
        ax.add_patch(plt.Rectangle((extent[0] * MM, extent[1] * MM),
                                   (extent[2] - extent[0]) * MM, (extent[3] - extent[1]) * MM,
                                   fill=False, lw=1.5, color="k"))
    axes[0][0].set_ylabel("y (mm)")
    axes[0][0].legend(loc="lower left", fontsize=8)
    fig.suptitle(f"{part.name} on {device.name}: the vocabulary's equilibria (Fig. 22)",
                 fontsize=11)
    fig.tight_layout()
    return _save(fig, path)


def plot_architecture(path):
    """The three nodes and their topics (the README's architecture picture)."""
    fig, ax = plt.subplots(figsize=(11, 4.2))
    ax.set_xlim(0, 11)
    ax.set_ylim(0, 4.2)
    ax.axis("off")
    boxes = {
        "pff_planner\n(planner_node)": (0.4, 2.2),
        "pff_field_compiler\n(field_compiler_node)": (4.2, 2.2),
        "pff_array\n(array_sim_node)": (8.0, 2.2),
    }
    for text, (x, y) in boxes.items():
        ax.add_patch(
            plt.Rectangle((x, y), 2.6, 1.1, facecolor="#deebf7", edgecolor="#08519c", lw=1.5)
        )
        ax.text(x + 1.3, y + 0.55, text, ha="center", va="center", fontsize=9)

    def arrow(x0, y0, x1, y1, label, dy=0.12):
        ax.annotate(
            "",
            xy=(x1, y1),
            xytext=(x0, y0),
            arrowprops=dict(arrowstyle="->", lw=1.3, color="#333333"),
        )
        ax.text(0.5 * (x0 + x1), 0.5 * (y0 + y1) + dy, label, ha="center", va="bottom", fontsize=8)

    arrow(3.0, 2.9, 4.2, 2.9, "strategy\n(String JSON, latched)")
    arrow(6.8, 2.9, 8.0, 2.9, "array/command\n(Float32MultiArray)")
    arrow(9.3, 2.2, 9.3, 1.2, "", 0)
    ax.text(
        9.4,
        0.85,
        "parts/poses (PoseArray)\npart/pose (PoseStamped)\n/clock (optional)",
        fontsize=8,
        va="center",
    )
    arrow(1.7, 4.05, 1.7, 3.3, "", 0)
    ax.text(1.8, 3.75, "part/shape (PolygonStamped)\n~/plan (Trigger)", fontsize=8, va="center")
    arrow(5.5, 2.2, 5.5, 1.2, "", 0)
    ax.text(
        5.6,
        0.85,
        "strategy/status (String JSON)\nfield/markers (MarkerArray)\n~/execute, ~/abort (Trigger)",
        fontsize=8,
        va="center",
    )
    ax.text(9.4, 3.75, "~/reset (Trigger)\n~/set_enabled (SetBool)", fontsize=8, va="center")
    ax.text(0.4, 0.5, "all nodes -> /diagnostics (DiagnosticArray)", fontsize=8)
    fig.tight_layout()
    return _save(fig, path)


def plot_layers(layout, path, descriptions=None):
    """The science core's layers as they are in the source (``layout``:
    :func:`pff_ros.layout.core_layout`): one band per layer, first at the bottom, with its
    modules; the number beside each band counts the import statements it makes into the
    layers below it."""
    order, modules, imports, violations = layout
    fig, ax = plt.subplots(figsize=(11, 0.62 * len(order) + 1.0))
    ax.set_xlim(0, 11)
    ax.set_ylim(-0.2, len(order) + 0.2)
    ax.axis("off")
    colors = plt.cm.Blues(np.linspace(0.15, 0.5, len(order)))
    for i, name in enumerate(order):
        ax.add_patch(plt.Rectangle((0.2, i + 0.08), 9.0, 0.84, facecolor=colors[i],
                                   edgecolor="#08519c", lw=1.0))
        ax.text(0.35, i + 0.5, name, fontsize=10, fontweight="bold", va="center")
        # the modules, then the description, in lines that stay inside the band
        # (planning has a dozen modules and a long description)
        rows = textwrap.wrap(", ".join(sorted(modules.get(name, []))), 100)
        said = textwrap.wrap((descriptions or {}).get(name, ""), 125)
        lines = [(r, "monospace", "k") for r in rows] + [(d, None, "#333333") for d in said]
        step = 0.72 / max(len(lines), 2)
        for k, (text, family, color) in enumerate(lines):
            y = i + 0.5 + step * (0.5 * (len(lines) - 1) - k) + (0.0 if len(lines) > 2
                                                                 else 0.04 - 0.08 * k)
            ax.text(1.75, y, text, fontsize=7.5 if len(lines) <= 2 else 7, va="center",
                    family=family, color=color)
        below = sum(n for (a, b), n in imports.items() if a == name)
        if below:
            ax.text(9.35, i + 0.5, f"{below} imports of\nlayers below", fontsize=7,
                    va="center")
    verdict = ("every import points down" if not violations
               else f"{len(violations)} imports point up: {violations[0]}")
    ax.set_title(f"pff_ros.core in layers, each importing only from those below it "
                 f"({verdict})", fontsize=9)
    fig.tight_layout()
    return _save(fig, path)


def plot_sorting(parts, sequence, states, path, workspace, colors=("#e66101", "#5e3c99")):
    """Fig. 1: the parts at random starts, then after each field of the sorting sequence
    (``states``: :func:`pff_ros.core.planning.sorting.sorting_stages`)."""
    stages = [("random starts", None)] + [(name, f) for name, f, _ in sequence]
    ext = (workspace.xmin, workspace.ymin, workspace.xmax, workspace.ymax)
    fig, axes = plt.subplots(1, len(stages), figsize=(4.2 * len(stages), 4.4), squeeze=False)
    for k, (ax, (label, f), state) in enumerate(zip(axes[0], stages, states)):
        if f is not None:
            draw_field(ax, f, ext, n=21)
            band = getattr(f, "band", None)
            if band is not None:  # the separating strip: small parts rise inside it
                ax.axvspan(band[0] * MM, band[1] * MM, color="#fdb863", alpha=0.35, lw=0,
                           zorder=0.5, label="separating strip")
                ax.legend(loc="lower right", fontsize=7)
        ax.axhline(workspace.centre[1] * MM, color="0.5", lw=0.8, ls="--")
        # large parts first, small ones on top of them (a small part is never hidden)
        order = sorted(range(len(parts)), key=lambda i: -parts[i].mass.area)
        for z, i in enumerate(order):
            for pose in state[i]:
                ax.add_patch(part_patch(parts[i], pose, facecolor=colors[i], alpha=0.75,
                                        edgecolor="k", lw=0.4, zorder=2 + z))
        ax.set_xlim(ext[0] * MM, ext[2] * MM)
        ax.set_ylim(ext[1] * MM, ext[3] * MM)
        ax.set_aspect("equal")
        ax.set_title(f"({chr(97 + k)}) {label}", fontsize=9)
        ax.set_xlabel("x (mm)")
    fig.suptitle(
        "sensorless sorting by size (Fig. 1): " + ", ".join(p.name for p in parts), fontsize=10
    )
    fig.tight_layout()
    return _save(fig, path)


def _parts_on_device(ax, dev, part, final, ok):
    """Parts where they ended (green where ``ok``, red where not) inside the device's
    outline, axes in mm with half a millimetre of margin."""
    from matplotlib.patches import Rectangle

    for pose, good in zip(final, ok):
        ax.add_patch(part_patch(part, pose, fc="#66c2a5" if good else "#fc8d62",
                                ec="k", lw=0.5, zorder=2))
    ox, oy = np.asarray(dev.origin) * MM
    w, h = np.asarray(dev.size) * MM
    ax.add_patch(Rectangle((ox, oy), w, h, fill=False, ec="k", lw=1.2))
    ax.set_xlim(ox - 0.5, ox + w + 0.5)
    ax.set_ylim(oy - 0.5, oy + h + 0.5)
    ax.set_aspect("equal")
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("y (mm)")


def plot_parking(plan, outcome, path):
    """A parked layout after a run: the slots (filled in order, numbered), the inlet cell
    where parts are oriented, and every part where it ended, green when it is parked and
    oriented in its own slot, red when not.

    Parameters
    ----------
    plan : pff_ros.core.run.parking.ParkingPlan
    outcome : pff_ros.core.run.parking.ParkingOutcome
    path : str
    """
    from matplotlib.patches import Rectangle

    dev = plan.device
    fig, ax = plt.subplots(figsize=(6.4, 6.8))
    ox, oy = np.asarray(dev.origin) * MM
    px, py = np.asarray(dev.pitch) * MM
    for k, s in enumerate(plan.slots):
        ax.add_patch(Rectangle((ox + s.cols[0] * px, oy + s.rows[0] * py),
                               (s.cols[1] - s.cols[0]) * px, (s.rows[1] - s.rows[0]) * py,
                               fill=False, ec="0.6", lw=0.6, zorder=0.5))
        cx, cy = plan.node(s.vertex) * MM
        ax.text(cx, cy, str(k + 1), ha="center", va="center", fontsize=6, color="0.35",
                zorder=3)
    i = plan.inlet
    ax.add_patch(Rectangle((ox + i.cols[0] * px, oy + i.rows[0] * py),
                           (i.cols[1] - i.cols[0]) * px, (i.rows[1] - i.rows[0]) * py,
                           fill=False, ec="#1f78b4", lw=1.4, ls="--", zorder=0.6,
                           label="inlet: parts arrive and are oriented here"))
    _parts_on_device(ax, dev, plan.part, outcome.final, outcome.parked)
    n = len(outcome.parked)
    ax.set_title(f"{int(outcome.parked.sum())} of {n} x {plan.part.name} parked and oriented "
                 f"on {dev.name}\n{plan.capacity} slots, {plan.parts_per_mm2:.3f} parts/mm$^2$",
                 fontsize=9)
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.09), fontsize=7, frameon=False)
    fig.tight_layout()
    return _save(fig, path)


def plot_row_packing(plan, outcome, path, starts=True):
    """A row packing after a drop: the lines, the slots (outlines), where the parts were
    dropped (faint) and where they ended, green when alone in a slot at its pose, red when
    not.

    Parameters
    ----------
    plan : pff_ros.core.planning.row_packing.RowPacking
    outcome : pff_ros.core.run.row_packing.PackingOutcome
    path : str
    starts : bool
        Draw the drop's start poses too.
    """
    from .core.devices import load_device

    s = plan.strategy
    dev = load_device(s.device)
    fig, ax = plt.subplots(figsize=(6.4, 6.8))
    ox, oy = np.asarray(dev.origin) * MM
    w, h = np.asarray(dev.size) * MM
    for y in plan.lines_y * MM:
        ax.plot([ox, ox + w], [y, y], color="#1f78b4", lw=0.6, ls="--", zorder=0.4)
    for pose in s.predicted.poses:
        ax.add_patch(part_patch(s.part, pose, fill=False, ec="0.7", lw=0.5, zorder=0.5))
    if starts:
        for pose in outcome.starts:
            ax.add_patch(part_patch(s.part, pose, fc="0.85", ec="0.6", lw=0.3, zorder=1))
    _parts_on_device(ax, dev, s.part, outcome.final, outcome.packed)
    n = len(outcome.packed)
    ax.set_title(f"{int(outcome.packed.sum())} of {n} x {s.part.name} dropped at random, packed "
                 f"one per slot on {dev.name}\n{plan.slots} slots on {len(plan.lines_y)} lines "
                 "(dashed), each half filled from its rim; grey: where they were dropped",
                 fontsize=9)
    fig.tight_layout()
    return _save(fig, path)
