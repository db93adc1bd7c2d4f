"""Issue 15: catalogues and Monte Carlo beyond one process, on Dask (a LocalCluster and a
real ``dask scheduler`` / ``dask worker`` pair on 127.0.0.1)."""

import json
import os
import socket
import subprocess
import sys
import time

import pytest

from pff_ros.core.geometry.library import load_part
from pff_ros.core.planning.planner import PlanOptions, plan
from pff_ros.core.run.robustness import Uncertainty, monte_carlo
from pff_ros.core.scale.catalogue import Entry, catalogue_entries, plan_entry, run_catalogue
from pff_ros.core.scale.distributed import work_executor

pytestmark = pytest.mark.slow

FIVE = ["chip_1x1mm", "die_3x3mm", "square", "rect_3x1", "chip_4x2mm"]
OPTIONS = {"trials": 40, "seed": 1}


def test_a_catalogue_on_two_workers_gives_the_strategies_of_planning_each_part_alone(tmp_path):
    entries = [e for e in catalogue_entries("library") if e.name in FIVE]
    assert sorted(e.name for e in entries) == sorted(FIVE)
    broken = tmp_path / "broken.json"
    broken.write_text('{"polygons": [[[0, 0], [1, 1], [1, 0], [0, 1]]]}')  # a bow tie
    entries.append(Entry("broken", str(broken)))
    out = tmp_path / "out"
    with work_executor(jobs=2) as ex:
        assert ex is not None
        lines = run_catalogue(entries, out, "microcilia", "auto", OPTIONS, ex)
    by = {line["part"]: line for line in lines}
    assert by["broken"]["status"] == "failed" and "Self-intersection" in by["broken"]["reason"]
    for name in FIVE:  # the others finished, and match planning alone in this process
        assert by[name]["status"] == "planned", by[name]
        alone = plan(load_part(name), device="microcilia", options=PlanOptions(**OPTIONS))
        written = (out / by[name]["strategy"]).read_text()
        assert json.loads(written) == json.loads(alone.strategy.dumps()), name
        assert by[name]["verification_rate"] == alone.verification.success_rate
    lines_before = (out / "results.jsonl").read_text().splitlines()
    assert len(lines_before) == 6
    # a rerun skips every finished part: nothing is planned again
    again = run_catalogue(entries, out, "microcilia", "auto", OPTIONS, None,
                          progress=lambda line: pytest.fail(f"re-planned {line['part']}"))
    assert len(again) == 6
    assert (out / "results.jsonl").read_text().splitlines() == lines_before


def test_an_interrupted_results_line_is_planned_again(tmp_path):
    out = tmp_path / "out"
    entries = [e for e in catalogue_entries("library") if e.name in ("chip_1x1mm", "square")]
    # a real record of chip_1x1mm (with its strategy file), then a line cut off mid-record
    chip = [e for e in entries if e.name == "chip_1x1mm"]
    run_catalogue(chip, out, "microcilia", "auto", {"trials": 20, "verify": False})
    with open(out / "results.jsonl", "a") as fh:
        fh.write('{"part": "sq')
    seen = []
    run_catalogue(entries, out, "microcilia", "auto", {"trials": 20, "verify": False}, None,
                  progress=lambda line: seen.append(line["part"]))
    assert seen == ["square"]


def test_monte_carlo_for_a_seed_is_identical_on_one_and_two_workers():
    strategy = plan(load_part("chip_4x2mm"), device="microcilia",
                    options=PlanOptions(verify=False)).strategy
    unc = Uncertainty(vertex_tol=2e-5, magnitude_error=0.2, dead_fraction=0.05)
    alone = monte_carlo(strategy, unc, runs=240, groups=12, seed=3)
    with work_executor(jobs=2) as ex:
        spread = monte_carlo(strategy, unc, runs=240, groups=12, seed=3, executor=ex)
    assert spread.to_json() == alone.to_json()
    other = monte_carlo(strategy, unc, runs=240, groups=12, seed=4)
    assert other.runs == alone.runs == 240  # and a different seed draws differently:
    assert (other.successes, other.worst_position_error) != (
        alone.successes, alone.worst_position_error)


def _free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_a_catalogue_through_a_real_dask_scheduler_and_worker(tmp_path):
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    bindir = os.path.dirname(sys.executable)
    env = dict(os.environ)
    sched = subprocess.Popen(
        [os.path.join(bindir, "dask"), "scheduler", "--host", "127.0.0.1", "--port", str(port),
         "--no-dashboard"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env)
    worker = subprocess.Popen(
        [os.path.join(bindir, "dask"), "worker", address, "--nworkers", "1", "--nthreads", "1",
         "--host", "127.0.0.1", "--no-dashboard"],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env)
    try:
        from distributed import Client

        deadline = time.monotonic() + 60
        while True:  # the condition: the scheduler answers and has a worker
            try:
                with Client(address, timeout="2s") as c:
                    if c.scheduler_info()["workers"]:
                        break
            except (OSError, TimeoutError):
                pass
            assert time.monotonic() < deadline, "the Dask scheduler or worker did not start"
            time.sleep(0.2)
        out = tmp_path / "cat"
        folder = tmp_path / "parts"
        folder.mkdir()
        (folder / "tri.json").write_text('{"polygons": [[[0, 0], [0.003, 0], [0, 0.002]]]}')
        (folder / "sq.yaml").write_text("vertices: [[0, 0], [0.002, 0], [0.002, 0.002], "
                                        "[0, 0.002]]\n")
        # the squeeze family: what travels is the point here, and auto's push plans of
        # the triangle cost 30 s (auto on workers: the two-worker catalogue test)
        run = subprocess.run(
            [sys.executable, "-m", "pff_ros.cli", "catalogue", str(folder), "--scheduler",
             address, "--output", str(out), "--trials", "20", "--family", "squeeze", "--json"],
            capture_output=True, text=True, env=env, timeout=600)
        assert run.returncode == 0, run.stderr
        assert json.loads(run.stdout) == {"parts": 2, "planned": 2, "refused": 0,
                                          "results": str(out / "results.jsonl")}
        assert sorted(p.name for p in out.glob("*.strategy.json")) == [
            "sq.strategy.json", "tri.strategy.json"]
    finally:
        for proc in (worker, sched):
            proc.terminate()
            try:
                proc.wait(20)
            except subprocess.TimeoutExpired:
                proc.kill()


def test_plan_entry_never_raises():
    line, text = plan_entry(Entry("nothing", "no_such_part"), "microcilia", "auto", {})
    assert line["status"] == "failed" and "unknown part" in line["reason"] and text is None


def test_workers_take_the_parts_that_plan_with_pushes_first():
    """On a device with walls, parts without 2-fold symmetry plan with pushes and
    contact sizing (the longest plans); they go first, the rest by vertex count."""
    from pff_ros.core.scale.catalogue import Entry, planning_cost_hint

    names = ["square", "l_shape", "rect_3x1", "triangle", "s_part_5", "washer"]
    entries = [Entry(n, n) for n in names]
    walled = sorted(entries, key=lambda e: planning_cost_hint(e, "microcilia"), reverse=True)
    first = [e.name for e in walled[:3]]
    assert set(first) == {"l_shape", "triangle", "washer"}, first  # no 2-fold symmetry
    assert walled[3].name == "s_part_5"  # 16 vertices before the 4-vertex ones
    assert planning_cost_hint(Entry("nope", "no_such_part"), "microcilia") == (0, 0)
    open_device = [planning_cost_hint(e, "ideal")[0] for e in entries]
    assert open_device == [0] * len(entries)  # no walls: no pushes


def test_a_capacity_search_on_two_dask_workers_answers_as_in_process(tmp_path, monkeypatch):
    """A 6 x 3 mm plate's trap array (four cells): its capacity searched with each check's
    drops split over a local Dask pool of two equals the search in this process, each
    with an empty cache; ``PFF_JOBS`` sets the default pool and is checked."""
    from pff_ros.core.geometry.part import Part
    from pff_ros.core.planning.batch import plan_batch, singulation_capacity
    from pff_ros.core.planning.planner import plan_for_cells
    from pff_ros.core.scale.distributed import default_jobs, work_pool

    plate = Part.from_json({"polygons": [[[-0.003, -0.0015], [0.003, -0.0015],
                                          [0.003, 0.0015], [-0.003, 0.0015]]]}, name="plate")
    bp = plan_batch(plate, "microcilia", plan_for_cells(plate, "microcilia"), capacity=False)
    answers = {}
    for jobs in (1, 2):
        monkeypatch.setenv("PFF_CACHE_DIR", str(tmp_path / f"jobs{jobs}"))
        with work_pool(jobs) as (executor, workers):
            assert workers == jobs and (executor is None) == (jobs == 1)
            answers[jobs] = singulation_capacity(bp, 4, executor=executor, workers=workers)
    assert answers[1] == answers[2] and 1 <= answers[1] <= 4
    monkeypatch.setenv("PFF_JOBS", "3")
    assert default_jobs() == 3
    monkeypatch.setenv("PFF_JOBS", "none")
    with pytest.raises(ValueError, match="PFF_JOBS must be a whole number >= 1, got 'none'"):
        default_jobs()
