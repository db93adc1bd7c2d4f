"""The main job on the built-in default: plan a strategy for the default part on the
default device, execute it from random start poses on the fields the device realises,
compare the simulated final poses with the predicted ones, and draw the run."""

from __future__ import annotations

import numpy as np

from .core.devices import DEFAULT_DEVICE, load_device
from .core.fields.fields import field_label
from .core.geometry.library import default_part_name, load_part
from .core.planning.planner import PlanOptions, plan
from .core.run.engine import realised_fields
from .core.run.execution import execute, run_report


def run_main_job(
    part_name=None, device_name=None, starts=5, seed=1, picture="pff_demo.png", progress=None
):
    """Plan, execute and report; returns a JSON-ready dict (``summary`` is the text)."""
    part = load_part(part_name or default_part_name())
    device = load_device(device_name or DEFAULT_DEVICE)
    result = plan(part, device=device, options=PlanOptions(seed=seed))
    strategy = result.strategy
    fields = realised_fields(strategy)
    rng = np.random.default_rng(seed)
    start_poses = device.workspace.random_starts(part, starts, rng)
    final, runs = execute(
        strategy, start_poses, fields=fields, record=picture is not None, progress=progress
    )
    if progress is not None and hasattr(progress, "done"):
        progress.done()
    text, ok = run_report(
        strategy, start_poses, final, f"pff_ros main job: part {part.name} on device {device.name}"
    )
    dpos, dang = strategy.predicted.errors(part, final)
    head = [
        f"strategy: family {strategy.family}, {len(strategy.steps)} steps, "
        f"{strategy.total_duration:.2f} s simulated",
        f"  ({strategy.time_basis()})",
    ]
    head += [
        f"  step {i + 1}: {st.duration:7.2f} s  {field_label(st.field)}"
        for i, st in enumerate(strategy.steps)
    ]
    ver = result.verification
    if ver is not None:
        head.append(
            f"verification: {ver.successes}/{ver.trials} random starts reach the prediction"
        )
    title, rest = text.split("\n", 1)
    lines = [title, *head, "executed on the realised device field:", rest]
    out = {
        "part": part.name,
        "device": device.name,
        "strategy": strategy.to_json(),
        "verification": None if ver is None else ver.to_json(),
        "runs": [
            {
                "start": s.tolist(),
                "final": f.tolist(),
                "position_error_m": float(e),
                "angle_error_rad": float(a),
                "within_tolerance": bool(g),
            }
            for s, f, e, a, g in zip(start_poses, final, dpos, dang, ok)
        ],
        "all_within_tolerance": bool(ok.all()),
    }
    if picture:
        from .viz import free_line_of, plot_run

        labels = [
            (field_label(st.field), fld if fld is not None else st.field)
            for st, fld in zip(strategy.steps, fields or [None] * len(strategy.steps))
        ]
        ws = device.workspace
        plot_run(
            part,
            labels,
            start_poses,
            final,
            [r.trajectories for r in runs],
            picture,
            title=f"{part.name} on {device.name}: {strategy.family} strategy from {starts} "
            "random starts "
            f"(dashed red: predicted, {strategy.predicted.describe()})",
            extent=(ws.xmin, ws.ymin, ws.xmax, ws.ymax),
            predicted=strategy.predicted.poses,
            free_line=free_line_of(strategy.predicted),
        )
        out["picture"] = picture
        lines.append(f"picture written to {picture}")
    out["summary"] = "\n".join(lines)
    return out
