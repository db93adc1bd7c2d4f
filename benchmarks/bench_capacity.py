"""Issue 25 figures: how many parts a device singulates and orients at once, and how
densely oriented parts park.

- the 4 x 2 mm die's batch on microcilia: planning time, the capacity search (target
  <= 60 s per part and device) and the capacity against the cells (target >= 14 of 16),
  with the simulated time of the whole batch strategy;
- the parked layout of oriented dies (``pff park``): slots against the trap array's cells
  (the baseline: the batch's layout on the same device, target more than 16 parts), the
  simulated time to fill it, and 20 seeded arrival sequences of a full layout with
  contacts (every part parked and oriented in every one);
- full run only: the 1 mm chip's capacity (target >= 48 of 64) and its capacity search
  (<= 60 s), and 1 mm chips handed to the inlet one by one and parked (3 sequences;
  reported beside the target, since arrivals one by one are not random drops);
- full run only: the 1 mm chip's row packing (``pff pack``): its capacity from random drops
  (target >= 48; baseline: the trap array's capacity above) and its capacity search
  (target <= 60 s; screened, on one worker per core; baseline: the plain binary search in
  one process).
"""

from __future__ import annotations

import os
import tempfile
import time

from benchmarks.common import Row


def _measured_afresh(search):
    """``(search(), seconds)`` with an empty capacity cache of its own (the user's is
    neither read nor written)."""
    old = os.environ.get("PFF_CACHE_DIR")
    os.environ["PFF_CACHE_DIR"] = tempfile.mkdtemp(prefix="pff_bench_capacity_")
    try:
        t = time.perf_counter()
        out = search()
        return out, time.perf_counter() - t
    finally:
        if old is None:
            os.environ.pop("PFF_CACHE_DIR", None)
        else:
            os.environ["PFF_CACHE_DIR"] = old


def _batch(name, drops):
    """The trap array's plan and its capacity search, in this process and on a local Dask
    pool of one worker per core (start-up included), each with a cache of its own:
    ``(plan, capacity, planning s, search s in one process, search s on the pool,
    workers)``."""
    from pff_ros.core.geometry.library import load_part
    from pff_ros.core.planning.batch import plan_batch, singulation_capacity
    from pff_ros.core.planning.planner import plan_for_cells
    from pff_ros.core.scale.distributed import work_pool

    part = load_part(name)
    t = time.perf_counter()
    bp = plan_batch(part, "microcilia", plan_for_cells(part, "microcilia"), capacity=False)
    t_plan = time.perf_counter() - t
    cap, t_cap = _measured_afresh(lambda: singulation_capacity(bp, drops))

    def pooled():
        with work_pool() as (executor, workers):
            return singulation_capacity(bp, drops, executor=executor, workers=workers), workers

    (cap_pool, workers), t_pool = _measured_afresh(pooled)
    assert cap == cap_pool, (cap, cap_pool)
    return bp, cap, t_plan, t_cap, t_pool, workers


def _parking(sequences, name="chip_4x2mm"):
    from pff_ros.core.geometry.library import load_part
    from pff_ros.core.planning.parking import plan_parking
    from pff_ros.core.planning.planner import plan_for_cells
    from pff_ros.core.run.parking import run_parking

    die = load_part(name)
    t = time.perf_counter()
    lay = plan_parking(die, "microcilia", plan_for_cells(die, "microcilia"))
    t_plan = time.perf_counter() - t
    t = time.perf_counter()
    outs = run_parking(lay, lay.capacity, range(sequences))
    t_run = time.perf_counter() - t
    return lay, outs, t_plan, t_run


def _row_packing(name="chip_1x1mm"):
    """The row packing's plan and its capacity search three ways, each with a cache of
    its own: screened on 2 drops in this process, the same on a local Dask pool of one
    worker per core (its start-up included), and the plain binary search (every passing
    count run 20 times) as the baseline."""
    from functools import partial

    from pff_ros.core.geometry.library import load_part
    from pff_ros.core.planning.batch import measured_capacity
    from pff_ros.core.planning.row_packing import _drops_packed, packing_capacity, plan_row_packing
    from pff_ros.core.scale.distributed import work_pool

    t = time.perf_counter()
    plan = plan_row_packing(load_part(name), "microcilia")
    t_plan = time.perf_counter() - t
    cap, t_cap = _measured_afresh(lambda: packing_capacity(plan))

    def pooled():
        with work_pool() as (executor, workers):
            return packing_capacity(plan, executor=executor, workers=workers), workers

    (cap_pool, workers), t_pool = _measured_afresh(pooled)
    plain, t_plain = _measured_afresh(
        lambda: measured_capacity(plan, plan.slots, partial(_drops_packed, plan)))
    assert cap == cap_pool == plain, (cap, cap_pool, plain)
    return plan, cap, t_plan, t_cap, t_pool, workers, t_plain


def _search_row(part, t_plan, t_cap, t_pool, workers, how):
    """The trap array's capacity search + planning on the pool, against the same in one
    process."""
    return Row(25, f"capacity search + planning, {part} on microcilia, {workers} workers", "s",
               60.0, t_plan + t_pool, baseline=t_plan + t_cap,
               baseline_name="the same in 1 process",
               note=f"planning {t_plan:.1f} s, capacity search {t_pool:.1f} s on the pool, "
                    f"{t_cap:.1f} s in 1 process ({how})")


def run(quick=False):
    rows = []
    bp, cap, t_plan, t_cap, t_pool, workers = _batch("chip_4x2mm", 20)
    rows.append(Row(25, "batch capacity, 4 x 2 mm die on microcilia (20 seeded drops)",
                    "parts", 14.0, float(cap), higher_is_better=True,
                    note=f"of {bp.cells} cells; the issue measured 6; whole batch strategy "
                         f"{bp.strategy.total_duration:.1f} s simulated"))
    rows.append(_search_row("4 x 2 mm die", t_plan, t_cap, t_pool, workers,
                            "binary search; every count up to the first failure runs its 20 "
                            "drops at once"))
    sequences = 2 if quick else 20
    lay, outs, t_plan, t_run = _parking(sequences)
    full = sum(bool(o.parked.all()) for o in outs)
    rows.append(Row(25, "parked layout: oriented 4 x 2 mm dies on microcilia", "parts", 16.0,
                    float(lay.capacity), baseline=float(lay.trap_cells),
                    baseline_name="trap array cells", higher_is_better=True,
                    note=f"{lay.parts_per_mm2:.4f} parts/mm^2 against "
                         f"{lay.trap_cells / 400.0:.4f}; {full}/{sequences} seeded arrival "
                         f"sequences of {lay.capacity} all parked and oriented with contacts "
                         f"({t_run:.0f} s CPU); filling takes {lay.total_time:.0f} s "
                         f"simulated; planned in {t_plan:.1f} s"))
    if not quick:
        bp, cap, t_plan, t_cap, t_pool, workers = _batch("chip_1x1mm", 20)
        rows.append(Row(25, "trap array capacity, 1 mm chip on microcilia (20 seeded drops)",
                        "parts", 48.0, float(cap), higher_is_better=True, report_only=True,
                        note=f"of {bp.cells} cells: cells of 2 x 2 pixels hold up to four "
                             "chips and one singulation round does not part them; reported, "
                             "not the target's figure: pff batch runs the row packing below "
                             "for the chip"))
        rows.append(_search_row("1 mm chip", t_plan, t_cap, t_pool, workers,
                                "after a failed count, each check's first 4 drops first"))
        lay, outs, t_plan, t_run = _parking(3, "chip_1x1mm")
        full = sum(bool(o.parked.all()) for o in outs)
        rows.append(Row(25, "1 mm chips handed to the inlet one by one, parked and oriented",
                        "parts", 48.0, float(min(int(o.parked.sum()) for o in outs)),
                        baseline=float(cap), baseline_name="batch capacity (random drops)",
                        higher_is_better=True, report_only=True,
                        note=f"{full}/3 seeded arrival sequences of {lay.capacity} all parked "
                             f"and oriented with contacts ({t_run:.0f} s CPU); slots of 2 x 2 "
                             "pixels, the cells' own size; sequential arrivals, not the "
                             "issue's random drops"))
        plan, pack_cap, t_plan, t_cap, t_pool, workers, t_plain = _row_packing()
        rows.append(Row(25, "1 mm chips from random drops packed one per slot (row packing, "
                        "20 seeded drops)", "parts", 48.0, float(pack_cap), baseline=float(cap),
                        baseline_name="trap array capacity", higher_is_better=True,
                        note=f"{plan.slots} slots on {len(plan.lines_y)} lines; squeeze onto "
                             "the lines, then push each half against its rim; "
                             f"{sum(st.duration for st in plan.strategy.steps):g} s simulated"))
        rows.append(Row(25, "capacity search + planning, row packing of the 1 mm chip, "
                        f"{workers} workers", "s", 60.0, t_plan + t_pool, baseline=t_plain,
                        baseline_name="plain binary search, 1 process",
                        note=f"screened on 2 drops, then its answer on all 20; planning "
                             f"{t_plan:.2f} s; the same search in 1 process {t_cap:.1f} s; "
                             "all three answer the same"))
    return rows


if __name__ == "__main__":
    from benchmarks.run import print_table

    print_table(run())
