"""Issue 15 targets: a catalogue of library parts and a Monte Carlo of 10^5 runs on 2
local Dask workers against 1 (in this process), same results."""

from __future__ import annotations

import json
import tempfile
import time

from benchmarks.common import Row
from pff_ros.core.geometry.library import load_part
from pff_ros.core.planning.planner import PlanOptions, plan
from pff_ros.core.run.robustness import Uncertainty, monte_carlo
from pff_ros.core.scale.catalogue import catalogue_entries, run_catalogue
from pff_ros.core.scale.distributed import local_workers, work_executor

#: star_1000 is over the planner's MAX_PLAN_VERTICES (refused at once): left out
SLOW = {"star_1000"}


def _catalogue(entries, jobs):
    """(wall time of the planning, of the cluster's start, strategies by part)."""
    with tempfile.TemporaryDirectory() as out:
        t = time.perf_counter()
        with work_executor(jobs=jobs) as ex:
            started = time.perf_counter() - t
            t = time.perf_counter()
            lines = run_catalogue(entries, out, "microcilia", "auto", {"trials": 200}, ex)
            took = time.perf_counter() - t
        strategies = {}
        for line in lines:
            if line.get("strategy"):
                with open(f"{out}/{line['strategy']}") as fh:
                    strategies[line["part"]] = json.load(fh)
    return took, started, strategies


def run(quick=False):
    rows = []
    workers = min(2, local_workers())
    entries = [e for e in catalogue_entries("library") if e.name not in SLOW]
    if quick:
        entries = entries[:6]
    serial, _, alone = _catalogue(entries, 1)
    parallel, start, spread = _catalogue(entries, workers)
    assert spread == alone, "the catalogue on workers differs from planning in process"
    rows.append(Row(15, f"catalogue of {len(entries)} library parts: {workers} Dask workers vs 1",
                    "x", 1.7, serial / parallel, higher_is_better=True,
                    note=f"{serial:.1f} s -> {parallel:.1f} s (+ {start:.1f} s to start the "
                         "LocalCluster), identical strategies"))
    strategy = plan(load_part("chip_4x2mm"), family="squeeze",
                    options=PlanOptions(verify=False)).strategy
    unc = Uncertainty(vertex_tol=1e-5, magnitude_error=0.1)
    runs = 10_000 if quick else 100_000
    t = time.perf_counter()
    one = monte_carlo(strategy, unc, runs=runs, groups=100, seed=3)
    t1 = time.perf_counter() - t
    with work_executor(jobs=workers) as ex:
        t = time.perf_counter()
        two = monte_carlo(strategy, unc, runs=runs, groups=100, seed=3, executor=ex)
        t2 = time.perf_counter() - t
    assert one.to_json() == two.to_json(), "Monte Carlo differs between 1 and 2 workers"
    rows.append(Row(15, f"Monte Carlo of {runs} runs: {workers} Dask workers vs 1", "x", 1.7,
                    t1 / t2, higher_is_better=True,
                    note=f"{t1:.1f} s -> {t2:.1f} s, identical result "
                         f"({one.successes}/{one.runs})"))
    return rows
