"""Pictures of fields, parts and runs (matplotlib, headless)."""
from __future__ import annotations

import math

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import PathPatch  # noqa: E402
from matplotlib.path import Path as MplPath  # noqa: E402

from .core.fields import Field  # noqa: E402
from .core.part import Part  # noqa: E402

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


def draw_field(ax, field: Field, extent, n=21, s=None, **kw):
    """Quiver of ``field`` over ``extent = (xmin, ymin, xmax, ymax)`` (m)."""
    xs = np.linspace(extent[0], extent[2], n)
    ys = np.linspace(extent[1], extent[3], n)
    gx, gy = np.meshgrid(xs, ys)
    f = field(np.stack([gx, gy], -1), s)
    norm = np.hypot(f[..., 0], f[..., 1])
    scale = norm.max() if norm.max() > 0 else 1.0
    ax.quiver(gx * MM, gy * MM, f[..., 0] / scale, f[..., 1] / scale, color=kw.get("color", "0.6"),
              angles="xy", scale_units="xy", scale=kw.get("arrow_scale", 1.2 / ((xs[1] - xs[0]) * MM)),
              width=0.003, zorder=1)


def plot_run(part: Part, steps, starts, finals, trajectories, path, title="", extent=None,
             predicted=None):
    """Snapshots of a strategy run: one panel per step with the step's field,
    the part at the step's start poses (light) and end poses (dark), and the
    centroid paths.  ``steps`` is a list of ``(label, field)``; ``trajectories``
    a list per step of per-start ``[t, x, y, theta]`` arrays.  Writes ``path``."""
    n = len(steps)
    fig, axes = plt.subplots(1, n, figsize=(4.2 * n, 4.4), squeeze=False)
    colors = plt.cm.viridis(np.linspace(0, 0.9, len(starts)))
    if extent is None:
        pts = np.vstack([t[:, 1:3] for tr in trajectories for t in tr])
        pad = 1.5 * part.mass.radius
        extent = (pts[:, 0].min() - pad, pts[:, 1].min() - pad, pts[:, 0].max() + pad, pts[:, 1].max() + pad)
    for k, (ax, (label, fld)) in enumerate(zip(axes[0], steps)):
        draw_field(ax, fld, extent, s=0.5 if fld.time_varying else None)
        for i in range(len(starts)):
            tr = trajectories[k][i]
            ax.add_patch(part_patch(part, tr[0, 1:], facecolor=colors[i], alpha=0.2, edgecolor=colors[i]))
            ax.add_patch(part_patch(part, tr[-1, 1:], facecolor=colors[i], alpha=0.75, edgecolor="k", lw=0.6))
            c = part.centroid_world(tr[:, 1:])
            ax.plot(c[:, 0] * MM, c[:, 1] * MM, "-", color=colors[i], lw=1.0)
        if predicted is not None and k == n - 1:
            for pose in np.atleast_2d(predicted):
                ax.add_patch(part_patch(part, pose, fill=False, edgecolor="red", lw=1.5, ls="--"))
        ax.set_xlim(extent[0] * MM, extent[2] * MM)
        ax.set_ylim(extent[1] * MM, extent[3] * MM)
        ax.set_aspect("equal")
        ax.set_title(f"step {k + 1}: {label}", fontsize=9)
        ax.set_xlabel("x (mm)")
        if k == 0:
            ax.set_ylabel("y (mm)")
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def deg(rad):
    """Degrees in [0, 360) for display (2 pi - 1e-12 shows as 0)."""
    d = math.degrees(rad) % 360.0
    return 0.0 if d > 360.0 - 5e-4 else d


def field_label(field):
    j = field.to_json()
    t = j["type"]
    if t == "squeeze":
        return f"squeeze at {math.degrees(j['angle']) % 180:.0f} deg"
    if t == "scaled":
        return f"{j['factor']:.3g} x {field_label(field.field)}"
    if t == "sum":
        return " + ".join(field_label(f) for f in field.terms)
    return t.replace("_", " ")
