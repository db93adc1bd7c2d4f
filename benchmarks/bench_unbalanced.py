"""Issue 24 on the devices without walls: asymmetric parts planned with ``plan`` (auto) on
the pixel M-CHIP without rails (and, in the full run, the issue's seven polygons on the
ideal device), where only fields can tell a part from its half turn.  Auto now ends with
the unbalanced squeezes (duty cycles on the binary array) where the other families leave
more than one pose.  Baseline measured in the same run: the squeeze family alone, the
plan these devices gave before fields other than squeezes could orient there.
Report-only: the issue's one-pose target on m_chip_pixel is met with a declared fence
(``m_chip_pixel_rails``, ``bench_push_plans``); this shows what duty cycles add."""

from __future__ import annotations

import time

from benchmarks.bench_push_plans import LIBRARY, polygons
from benchmarks.common import Row
from pff_ros.core.geometry.library import load_part
from pff_ros.core.geometry.part import Part
from pff_ros.core.planning.plan_context import PlanningError, PlanOptions
from pff_ros.core.planning.planner import plan


def _poses(part, device, family):
    """(poses, family, simulated s, planning s, verified share) of a plan; poses None when
    there is none."""
    t = time.perf_counter()
    try:
        r = plan(part, device=device, family=family,
                 options=None if family == "auto" else PlanOptions(verify=False))
    except PlanningError:
        return None, "-", float("nan"), time.perf_counter() - t, float("nan")
    s = r.strategy
    share = r.verification.success_rate if r.verification is not None else float("nan")
    return (len(s.predicted.poses), s.family, s.total_duration, time.perf_counter() - t,
            share)


def _table(parts, device):
    unique = before = 0
    lines = []
    for part in parts:
        base = _poses(part, device, "squeeze")
        got = _poses(part, device, "auto")
        before += base[0] == 1
        unique += got[0] == 1
        lines.append(f"{part.name}: squeeze {base[0]} pose(s) | auto {got[1]} {got[0]} pose(s), "
                     f"{got[2]:.1f} s simulated, planned in {got[3]:.1f} s, verified "
                     f"{got[4]:.0%}")
    return unique, before, lines


def _row(figure, n, unique, before, lines):
    """A report-only row: parts with one pose under auto, beside the squeeze family's count
    (the baseline; no ratio when it is 0)."""
    return Row(24, figure, "parts", float(n), float(unique),
               baseline=float(before) if before else None,
               baseline_name="the squeeze family alone" if before else "",
               higher_is_better=True, report_only=True,
               note=f"the squeeze family alone: {before} of {n} with one pose; "
                    + "; ".join(lines))


def run(quick=False):
    names = ("trapezoid", "washer") if quick else LIBRARY
    parts = [load_part(n) for n in names]
    unique, before, lines = _table(parts, "m_chip_pixel")
    rows = [_row("asymmetric library parts on m_chip_pixel (no rails) with one pose (auto)",
                 len(parts), unique, before, lines)]
    if not quick:
        shapes = [Part([v], name=k) for k, v in polygons().items()]
        unique, before, lines = _table(shapes, "ideal")
        rows.append(_row("the issue's seven asymmetric polygons on ideal with one pose (auto)",
                         len(shapes), unique, before, lines))
    return rows


if __name__ == "__main__":
    import sys

    from benchmarks.run import print_table

    print_table(run(quick="--quick" in sys.argv))
