"""The main job on the built-in default: plan a strategy for the default part on the
default device, execute it from random start poses on the fields the device realises,
compare the simulated final poses with the predicted ones, and draw the run."""
from __future__ import annotations

import math

import numpy as np

from .core.devices import DEFAULT_DEVICE, load_device
from .core.library import default_part_name, load_part
from .core.planner import PlanOptions, plan, realised_fields
from .core.strategy import execute, pose_errors
from .viz import deg, field_label


def run_main_job(part_name=None, device_name=None, starts=5, seed=1, picture="pff_demo.png", progress=None):
    """Plan, execute and report; returns a JSON-ready dict (``summary`` is the text)."""
    part = load_part(part_name or default_part_name())
    device = load_device(device_name or DEFAULT_DEVICE)
    result = plan(part, device=device, options=PlanOptions(seed=seed))
    strategy = result.strategy
    fields = realised_fields(strategy)
    rng = np.random.default_rng(seed)
    start_poses = device.workspace.random_starts(part, starts, rng)
    final, runs = execute(strategy, start_poses, fields=fields, record=picture is not None, progress=progress)
    if progress is not None and hasattr(progress, "done"):
        progress.done()
    dpos, dang = pose_errors(part, final, strategy.predicted)
    ok = (dpos <= strategy.predicted.position_tol) & (dang <= strategy.predicted.angle_tol)
    lines = [f"pff_ros main job: part {part.name} on device {device.name}",
             f"strategy: family {strategy.family}, {len(strategy.steps)} steps, {strategy.total_duration:.2f} s"]
    for i, st in enumerate(strategy.steps):
        lines.append(f"  step {i + 1}: {st.duration:7.2f} s  {field_label(st.field)}")
    ver = result.verification
    if ver is not None:
        lines.append(f"verification: {ver.successes}/{ver.trials} random starts reach the predicted pose")
    for pose in strategy.predicted.poses:
        lines.append(f"predicted final pose: x {pose[0] * 1e3:+.4f} mm  y {pose[1] * 1e3:+.4f} mm  "
                     f"theta {deg(pose[2]):8.3f} deg (mod {360 / strategy.predicted.symmetry_order:g})")
    lines.append("executed on the realised device field:")
    for s, f, e, a, good in zip(start_poses, final, dpos, dang, ok):
        lines.append(f"  start ({s[0] * 1e3:+6.2f}, {s[1] * 1e3:+6.2f}) mm {deg(s[2]):7.1f} deg -> "
                     f"({f[0] * 1e3:+.4f}, {f[1] * 1e3:+.4f}) mm {deg(f[2]):8.3f} deg   "
                     f"error {e * 1e3:.4f} mm {math.degrees(a):.3f} deg  {'OK' if good else 'MISSED'}")
    out = {"part": part.name, "device": device.name, "strategy": strategy.to_json(),
           "verification": None if ver is None else ver.to_json(),
           "runs": [{"start": s.tolist(), "final": f.tolist(), "position_error_m": float(e),
                     "angle_error_rad": float(a), "within_tolerance": bool(g)}
                    for s, f, e, a, g in zip(start_poses, final, dpos, dang, ok)],
           "all_within_tolerance": bool(ok.all())}
    if picture:
        from .viz import plot_run
        labels = [(field_label(st.field), fld if fld is not None else st.field)
                  for st, fld in zip(strategy.steps, fields or [None] * len(strategy.steps))]
        ws = device.workspace
        plot_run(part, labels, start_poses, final, [r.trajectories for r in runs], picture,
                 title=f"{part.name} on {device.name}: {strategy.family} strategy from {starts} random starts "
                       f"(dashed red: predicted)",
                 extent=(ws.xmin, ws.ymin, ws.xmax, ws.ymax), predicted=strategy.predicted.poses)
        out["picture"] = picture
        lines.append(f"picture written to {picture}")
    lines.append("result: " + ("every run ended at the predicted pose" if ok.all() else
                               f"{int((~ok).sum())} run(s) missed the predicted pose"))
    out["summary"] = "\n".join(lines)
    return out
