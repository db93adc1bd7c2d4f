"""The CLI's JSON outputs for the library parts, compared with those recorded in
``test/golden/`` (issue 23: a redesign keeps every result).  ``pff equilibria``,
``pff orient`` and ``pff plan --json`` must agree to 1e-9 (relative) in every number and
exactly in every string and key; ``pff batch --json`` with a fixed seed must give the same
per-part outcome (where each part ended and whether it is oriented).

A change that alters plans on purpose re-records them, and says so in its commit::

    python test/test_golden_outputs.py --record          # every case
    python test/test_golden_outputs.py --record plan_l_shape
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import os
import sys
from pathlib import Path

import pytest

GOLDEN = Path(__file__).resolve().parent / "golden"
PARTS_MM = ("square", "rect_3x1", "rect_2x1", "triangle", "trapezoid", "l_shape", "dumbbell",
            "s_part_10", "s_part_5", "s_part_1", "chip_4x2mm", "chip_1x1mm", "die_3x3mm",
            "washer", "star_1000")
PARTS_PLATE = ("plate_triangle", "plate_trapezoid", "plate_bar", "plate_l_bracket",
               "plate_hex_nut")
#: keys whose values are wall-clock measurements, not results
TIMING_KEYS = {"time_s"}


def _cases():
    cases = {f"equilibria_{p}": ["equilibria", p, "--json"] for p in PARTS_MM + PARTS_PLATE}
    cases["equilibria_triangle_radial_squeeze"] = [
        "equilibria", "triangle", "--field", "radial-squeeze", "--delta", "0.3", "--json"]
    cases["equilibria_l_shape_squeeze_30"] = ["equilibria", "l_shape", "--angle", "30", "--json"]
    cases["orient_field"] = ["orient", *PARTS_MM, "--json"]
    cases["orient_gripper"] = ["orient", *PARTS_MM, "--model", "gripper", "--json"]
    cases["orient_clearance"] = ["orient", "triangle", "l_shape", "--min-clearance", "2",
                                 "--json"]
    # star_1000 is over the planner's vertex limit (a refusal, not a plan)
    cases.update({f"plan_{p}": ["plan", p, "--json"] for p in PARTS_MM if p != "star_1000"})
    cases.update({f"plan_{p}": ["plan", p, "--device", "vibratory_plate", "--json"]
                  for p in PARTS_PLATE})
    for part, device in (("triangle", "ideal"), ("chip_4x2mm", "ideal"), ("l_shape", "ideal"),
                         ("chip_4x2mm", "m_chip_gen1"), ("triangle", "m_chip_gen1"),
                         ("chip_4x2mm", "m_chip_pixel"), ("l_shape", "m_chip_pixel_rails")):
        cases[f"plan_{part}_{device}"] = ["plan", part, "--device", device, "--json"]
    cases["batch_chip_4x2mm"] = ["batch", "chip_4x2mm", "--parts", "6", "--seed", "3", "--json"]
    return cases


CASES = _cases()
QUICK = {"orient_field", "orient_gripper", "orient_clearance"} | {
    k for k in CASES if k.startswith("equilibria_")}


def run_cli(argv):
    """``pff ARGV`` in this process: its exit code and its stdout parsed as JSON."""
    from pff_ros.cli import main

    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(list(argv))
    assert code == 0, f"pff {' '.join(argv)} exited {code}: {err.getvalue()}"
    return json.loads(out.getvalue())


def _strip(obj):
    if isinstance(obj, dict):
        return {k: _strip(v) for k, v in obj.items() if k not in TIMING_KEYS}
    if isinstance(obj, list):
        return [_strip(v) for v in obj]
    return obj


def differences(got, want, path="$", rel=1e-9, abs_=1e-12):
    """Every place where ``got`` departs from ``want``: numbers beyond ``rel`` (relative)
    plus ``abs_``, any other value that is not equal, keys or lengths that differ."""
    if isinstance(want, bool) or isinstance(got, bool) or want is None or got is None:
        same = type(got) is type(want) and got == want
        return [] if same else [f"{path}: {got!r} != {want!r}"]
    if isinstance(want, (int, float)) and isinstance(got, (int, float)):
        if math.isnan(want) and math.isnan(got):
            return []
        ok = abs(got - want) <= rel * max(abs(got), abs(want)) + abs_
        return [] if ok else [f"{path}: {got!r} != {want!r}"]
    if isinstance(want, dict) and isinstance(got, dict):
        if set(got) != set(want):
            return [f"{path}: keys {sorted(set(got) ^ set(want))} differ"]
        return [d for k in want for d in differences(got[k], want[k], f"{path}.{k}", rel, abs_)]
    if isinstance(want, list) and isinstance(got, list):
        if len(got) != len(want):
            return [f"{path}: {len(got)} items != {len(want)}"]
        return [d for i, (g, w) in enumerate(zip(got, want))
                for d in differences(g, w, f"{path}[{i}]", rel, abs_)]
    return [] if got == want else [f"{path}: {got!r} != {want!r}"]


def batch_outcomes(out):
    """Per part of a ``pff batch --json`` run: its final cell centre (to 1 um), its angle
    modulo a half turn (to 1 mrad) and whether it is oriented."""
    rows = []
    for (x, y, th), ok in zip(out["final"], out["oriented"]):
        rows.append((round(x * 1e6), round(y * 1e6),
                     round(math.remainder(th, math.pi) * 1e3), bool(ok)))
    return rows


def _load(name):
    with open(GOLDEN / f"{name}.json", encoding="utf-8") as fh:
        return json.load(fh)


def _marks(name):
    if name in QUICK:
        return ()
    if name.startswith("batch_"):  # its capacity search is the singulation test's
        return (pytest.mark.slow, pytest.mark.xdist_group("die_capacity_seed3"))
    return (pytest.mark.slow,)


@pytest.mark.parametrize("name", [pytest.param(k, marks=_marks(k)) for k in CASES])
def test_cli_json_output_is_unchanged(name):
    got = _strip(run_cli(CASES[name]))
    want = _load(name)
    if name.startswith("batch_"):
        assert batch_outcomes(got) == batch_outcomes(want)
        assert (got["parts"], got["cells"]) == (want["parts"], want["cells"])
        assert not differences(got["strategy"], want["strategy"])
        return
    diff = differences(got, want)
    assert not diff, f"pff {' '.join(CASES[name])}: {len(diff)} differences, " + "; ".join(
        diff[:5])


def test_the_comparison_sees_a_change_it_must_catch():
    want = {"a": [1.0, 2.0], "s": "x"}
    assert not differences({"a": [1.0, 2.0 * (1 + 1e-12)], "s": "x"}, want)
    assert differences({"a": [1.0, 2.0 * (1 + 1e-8)], "s": "x"}, want)
    assert differences({"a": [1.0], "s": "x"}, want)
    assert differences({"a": [1.0, 2.0], "s": "y"}, want)
    assert differences({"a": [1.0, 2.0], "s": "x", "t": 1}, want)
    assert differences(True, 1) and differences(1, True)


def test_every_case_has_a_recording():
    missing = [k for k in CASES if not (GOLDEN / f"{k}.json").is_file()]
    assert not missing, f"no recording for {missing}: python test/test_golden_outputs.py --record"


def record(names):
    GOLDEN.mkdir(exist_ok=True)
    for name in names:
        data = _strip(run_cli(CASES[name]))
        with open(GOLDEN / f"{name}.json", "w", encoding="utf-8") as fh:
            json.dump(data, fh, indent=1, sort_keys=True)
            fh.write("\n")
        print(f"recorded {name}", file=sys.stderr)


if __name__ == "__main__":
    args = sys.argv[1:]
    if not args or args[0] != "--record":
        sys.exit(__doc__)
    import tempfile

    os.environ.setdefault("PFF_CACHE_DIR", tempfile.mkdtemp(prefix="pff_golden_cache_"))
    record(args[1:] or list(CASES))
