"""Run every benchmark and print one table: figure, target, measured, baseline ratio, pass/fail.

python -m benchmarks.run [--quick] [--json]
"""

from __future__ import annotations

import argparse
import importlib
import json
import sys

from benchmarks.common import machine

MODULES = [
    "benchmarks.bench_core",
    "benchmarks.bench_planning",
    "benchmarks.bench_orienting",
    "benchmarks.bench_devices",
    "benchmarks.bench_plate",
    "benchmarks.bench_nodes",
    "benchmarks.bench_robustness",
    "benchmarks.bench_batch",
    "benchmarks.bench_distributed",
    "benchmarks.bench_pushing",
    "benchmarks.bench_push_plans",
    "benchmarks.bench_unbalanced",
    "benchmarks.bench_durations",
    "benchmarks.bench_capacity",
]


def collect(quick=False, only=None):
    rows = []
    chosen = [m for m in MODULES if not only or any(o in m for o in only)]
    for k, name in enumerate(chosen):
        if sys.stderr.isatty():
            sys.stderr.write(f"\rbenchmarks [{k}/{len(chosen)}] {name} ...")
            sys.stderr.flush()
        rows.extend(importlib.import_module(name).run(quick=quick))
    if sys.stderr.isatty():
        sys.stderr.write("\r" + " " * 60 + "\r")
    return rows


def print_table(rows, out=sys.stdout):
    head = (
        f"{'issue':>5}  {'figure':<72} {'target':>10} {'measured':>10} {'vs baseline':>12}  result"
    )
    print(head, file=out)
    print("-" * len(head), file=out)
    for r in rows:
        cmp = "~" if r.report_only else ">=" if r.higher_is_better else "<="
        ratio = (
            "" if r.ratio is None else f"{r.ratio:,.0f}x" if r.ratio >= 10 else f"{r.ratio:.1f}x"
        )
        print(
            f"{r.issue:>5}  {r.figure:<72} {cmp}{r.target:>7g} {r.unit:<2}{r.measured:>8.3g} "
            f"{r.unit:<2}"
            f"{ratio:>11}  {'REPORT' if r.report_only else 'PASS' if r.passed else 'FAIL'}",
            file=out,
        )
        if r.baseline_name or r.note:
            base = (
                f"baseline: {r.baseline_name} {r.baseline:.3g} {r.unit}"
                if r.baseline is not None
                else ""
            )
            print(f"{'':>7}{base}{'; ' if base and r.note else ''}{r.note}", file=out)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--quick", action="store_true", help="smaller baselines (faster)")
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--only", nargs="*", help="substrings of benchmark module names")
    args = ap.parse_args(argv)
    rows = collect(args.quick, args.only)
    if args.json:
        print(json.dumps({"machine": machine(), "rows": [r.to_json() for r in rows]}, indent=1))
    else:
        print("machine:", ", ".join(f"{k} {v}" for k, v in machine().items()))
        print_table(rows)
    return 0 if all(r.passed for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
