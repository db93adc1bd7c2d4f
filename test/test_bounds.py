"""Issue 22: hostile or broken input bounded before it costs anything - alias bombs in every
YAML the project reads, strategies that ask for gigabytes of grid, results files and
caches that lie - and the commands a person types (through ``pff`` in a subprocess)."""

import io
import json
import math
import os
import signal
import socket
import subprocess
import sys
import threading
import time

import numpy as np
import pytest
from runpff import pff

from pff_ros.core.devices import load_device
from pff_ros.core.fields.fields import MAX_STRATEGY_SAMPLES, Squeeze, field_samples
from pff_ros.core.fields.layouts import Tiled
from pff_ros.core.formats.jsonpath import load_yaml
from pff_ros.core.geometry.library import load_part
from pff_ros.core.planning.batch import (
    _cached_capacity,
    _capacity_key,
    _capacity_record,
    plan_batch,
    singulation_capacity,
)
from pff_ros.core.planning.planner import plan_for_cells
from pff_ros.core.run.strategy import Strategy
from pff_ros.core.scale import catalogue
from pff_ros.progress import Progress

#: 511 bytes that expand to 9^9 = 387,420,489 leaves when walked.
ALIAS_BOMB = "\n".join(
    ["a: &a [" + ",".join(["x"] * 9) + "]"]
    + [f"{chr(98 + i)}: &{chr(98 + i)} [" + ",".join([f"*{chr(97 + i)}"] * 9) + "]"
       for i in range(8)]
    + ["polygons: *i"]
) + "\n"

SQUEEZE_JSON = {"type": "squeeze", "angle": 0.0, "through": [0.0, 0.0], "magnitude": 1.0}


def chip_strategy(field_json, steps=1):
    return {
        "schema": "pff_ros/strategy/1",
        "part": {"polygons": [[[-0.002, -0.001], [0.002, -0.001], [0.002, 0.001],
                               [-0.002, 0.001]]]},
        "device": "microcilia", "family": "custom",
        "dynamics": {"translational_mobility": 0.01, "rotational_mobility": 0.01},
        "steps": [{"field": field_json, "duration": 1.0}] * steps, "predicted": None,
    }


# ------------------------------------------------------------------ YAML
def test_the_alias_bomb_is_refused_at_once_by_every_yaml_reader(tmp_path):
    assert len(ALIAS_BOMB) < 600
    t0 = time.monotonic()
    with pytest.raises(ValueError, match="anchors and aliases .* not allowed"):
        load_yaml(ALIAS_BOMB, "x")
    # a part file, a YAML catalogue: the same refusal, naming the file and the line
    part = tmp_path / "bomb.yaml"
    part.write_text(ALIAS_BOMB)
    with pytest.raises(ValueError, match=r"part file .*bomb.yaml: cannot parse YAML at line 1"):
        load_part(str(part))
    with pytest.raises(ValueError, match=r"catalogue .*bomb.yaml: cannot parse YAML at line 1"):
        catalogue.catalogue_entries(str(part))
    assert time.monotonic() - t0 < 5.0
    # without anchors the same structure parses (and shipped files have none)
    plain = load_yaml("polygons: [[[0, 0], [1, 0], [0, 1]]]\n", "x")
    assert plain == {"polygons": [[[0, 0], [1, 0], [0, 1]]]}
    from pff_ros.core.formats.resources import config_dir

    for f in list(config_dir().glob("*.yaml")) + list((config_dir() / "devices").glob("*.yaml")):
        load_yaml(f.read_text(), f.name)


def test_a_device_profile_with_an_alias_is_refused(tmp_path):
    from pff_ros.core.devices.loading import _load
    from pff_ros.core.formats.resources import config_dir

    src = (config_dir() / "devices" / "microcilia.yaml").read_text()
    f = tmp_path / "dev.yaml"
    f.write_text(src.replace("rows: 16", "rows: &r 16").replace("cols: 16", "cols: *r"))
    with pytest.raises(ValueError, match="dev.yaml: cannot parse YAML at line .* anchors"):
        _load(str(f))


# ------------------------------------------------------------------ work bounds
def test_sample_bound_counts_every_sampled_grid_and_refuses_before_any_is_made():
    cell = Tiled(Squeeze(0.0), (0, 0), (1e-3, 1e-3), (4, 4))
    assert field_samples(cell) == 4 * 4 * 16 * 16
    assert field_samples(cell + 2.0 * cell) == 2 * 4096
    huge = {"type": "tiled", "field": SQUEEZE_JSON, "origin": [0, 0], "cell": [1e-6, 1e-6],
            "shape": [10000, 10]}
    t0 = time.monotonic()
    with pytest.raises(ValueError, match=r"25,600,000 field samples .* more than the "
                                         r"4,194,304 allowed"):
        Strategy.from_json(chip_strategy(huge))
    assert time.monotonic() - t0 < 2.0
    # a hundred small tilings in a sum add up the same way
    many = {"type": "sum", "terms": [dict(huge, shape=[40, 10])] * 120}
    with pytest.raises(ValueError, match="allowed"):
        Strategy.from_json(chip_strategy(many))
    # a real batch strategy asks for a few thousand
    ok = dict(huge, cell=[2.5e-3, 2.5e-3], shape=[4, 4])
    assert field_samples(Strategy.from_json(chip_strategy(ok, 3)).steps[0].field) < 1e4
    assert MAX_STRATEGY_SAMPLES == 1 << 22


def test_a_zoned_field_with_a_sliver_height_is_bounded_too():
    zoned = {"type": "zoned", "edges": [-0.01, 0.01], "fields": [SQUEEZE_JSON],
             "y_range": [0.0, 1e-9]}
    with pytest.raises(ValueError, match="zoned field"):
        Strategy.from_json(chip_strategy(zoned))


def test_a_part_much_smaller_than_a_pixel_is_refused_in_one_line():
    from pff_ros.core.geometry.part import Part

    tiny = Part([[[-2e-6, -1e-6], [2e-6, -1e-6], [2e-6, 1e-6], [-2e-6, 1e-6]]], name="um")
    for name in ("microcilia", "m_chip_pixel", "m_chip_gen1"):
        dev = load_device(name)
        reason = dev.workspace.fit_refusal(tiny, name)
        assert reason and "at least one pixel" in reason and "\n" not in reason
        # the smallest library chip spans more than a microcilia pixel: accepted
    assert load_device("microcilia").workspace.fit_refusal(load_part("chip_1x1mm")) is None


# ------------------------------------------------------------------ catalogue files
def _results(out):
    return (out / catalogue.RESULTS).read_text().splitlines()


@pytest.mark.slow
def test_corrupt_results_files_warn_by_line_and_those_parts_are_planned_again(tmp_path):
    entries = [catalogue.Entry("square", "square"), catalogue.Entry("rect_3x1", "rect_3x1"),
               catalogue.Entry("rect_2x1", "rect_2x1")]
    opts = {"verify": False}
    first = catalogue.run_catalogue(entries, tmp_path, "ideal", "squeeze", opts)
    assert [r["status"] for r in first] == ["planned"] * 3
    lines = _results(tmp_path)
    # line 1 cut short, line 2 without its status, rect_2x1's strategy file garbled, and
    # a last line cut off without its newline
    bad = [lines[0][: len(lines[0]) // 2], json.dumps({k: v for k, v in
                                                        json.loads(lines[1]).items()
                                                        if k != "status"}), lines[2]]
    (tmp_path / catalogue.RESULTS).write_text("\n".join(bad) + "\n" + '{"part": "sq')
    catalogue.strategy_file(tmp_path, "rect_2x1").write_text('{"schema": 3')
    done, warnings = catalogue.finished(tmp_path)
    assert done == {}
    assert any("line 1: not JSON" in w for w in warnings), warnings
    assert any("line 2: missing status" in w for w in warnings), warnings
    assert any("line 3: strategy file rect_2x1.strategy.json is garbled" in w
               for w in warnings), warnings
    assert any("line 4: not JSON" in w for w in warnings), warnings
    again = catalogue.run_catalogue(entries, tmp_path, "ideal", "squeeze", opts)
    assert [r["status"] for r in again] == ["planned"] * 3
    # the new records start on a line of their own: all three are read back
    done, warnings = catalogue.finished(tmp_path)
    assert sorted(done) == ["rect_2x1", "rect_3x1", "square"]
    # a deleted strategy file: warned and planned again
    catalogue.strategy_file(tmp_path, "square").unlink()
    done, warnings = catalogue.finished(tmp_path)
    assert "square" not in done and any("is missing" in w for w in warnings)


def test_two_names_that_make_one_file_name_get_two_files(tmp_path):
    a, b = catalogue.strategy_file(tmp_path, "a b"), catalogue.strategy_file(tmp_path, "a_b")
    assert a != b and b.name == "a_b.strategy.json"
    assert a.name.startswith("a_b-") and a.name.endswith(".strategy.json")
    assert catalogue.strategy_file(tmp_path, "a/b") not in (a, b)


# ------------------------------------------------------------------ capacity cache
@pytest.fixture(scope="module")
def die_batch():
    part, dev = load_part("chip_4x2mm"), load_device("microcilia")
    return plan_batch(part, dev, plan_for_cells(part, dev), capacity=False)


@pytest.mark.slow
def test_a_forged_capacity_is_not_believed(die_batch, tmp_path, monkeypatch):
    monkeypatch.setenv("PFF_CACHE_DIR", str(tmp_path))
    key = _capacity_key(die_batch, 20)
    cells = die_batch.cells
    path = tmp_path / "capacity.json"
    honest = _capacity_record(key, 6, cells)
    path.write_text(json.dumps({key: honest}))
    assert singulation_capacity(die_batch, cached_only=True) == 6
    for forged in (dict(honest, capacity=999), dict(honest, capacity=5),  # checksum
                   _capacity_record(key, 999, cells),                      # above the cells
                   _capacity_record(key, 6, cells + 1),                    # another layout
                   999, "6", None):
        path.write_text(json.dumps({key: forged}))
        assert singulation_capacity(die_batch, cached_only=True) is None, forged
        assert _cached_capacity({key: forged}, key, cells) is None
    path.write_text("[1, 2")  # a garbled file: nothing believed
    assert singulation_capacity(die_batch, cached_only=True) is None


WRITER = """
import sys
from pff_ros.core.planning.batch import _capacity_record, _write_cache
who = sys.argv[1]
for i in range(40):
    key = f"{who}-{i}"
    _write_cache(key, _capacity_record(key, i % 7, 7))
"""


def test_processes_writing_the_capacity_cache_at_once_lose_no_entry(tmp_path, monkeypatch):
    """Three processes add 40 entries each while this one keeps reading: every entry is
    there at the end (no write undid another's), and no read ever saw the cache without
    the entry that was there first (a half-written file reads as an empty cache)."""
    from pff_ros.core.planning.batch import _read_cache, _write_cache

    monkeypatch.setenv("PFF_CACHE_DIR", str(tmp_path))
    _write_cache("first", _capacity_record("first", 3, 7))
    writers = [subprocess.Popen([sys.executable, "-c", WRITER, f"w{k}"]) for k in range(3)]
    reads, missing = 0, 0
    while any(w.poll() is None for w in writers):
        reads += 1
        missing += "first" not in _read_cache()
    assert [w.wait() for w in writers] == [0, 0, 0]
    cache = _read_cache()
    assert sorted(cache) == sorted(["first"] + [f"w{k}-{i}" for k in range(3) for i in range(40)])
    for key, rec in cache.items():
        assert _cached_capacity(cache, key, 7) == rec["capacity"]
    assert reads > 0 and missing == 0, f"{missing} of {reads} reads saw no cache"
    assert not [p.name for p in tmp_path.iterdir() if p.suffix == ".tmp"]  # none left over


@pytest.mark.slow
def test_the_capacity_key_follows_the_content_it_depends_on(die_batch):
    key = _capacity_key(die_batch, 20)
    assert key == _capacity_key(die_batch, 20)
    assert key != _capacity_key(die_batch, 19)
    part, dev = load_part("rect_3x1"), load_device("microcilia")
    other = plan_batch(part, dev, plan_for_cells(part, dev), capacity=False)
    assert key != _capacity_key(other, 20)


# ------------------------------------------------------------------ progress in a log
class FakeLog(io.StringIO):
    def isatty(self):
        return False


def test_progress_in_a_log_prints_lines_and_never_100_percent_before_done(monkeypatch):
    monkeypatch.setattr(Progress, "QUIET_SECONDS", 0.0)
    log = FakeLog()
    bar = Progress("work", stream=log)
    for f in np.linspace(0, 1, 21):
        bar(f)
    text = log.getvalue()
    assert "100" not in text and "90.0 %" in text and text.count("\n") >= 9
    bar.done()
    assert log.getvalue().splitlines()[-1].startswith("work: done after")
    monkeypatch.undo()
    quiet = FakeLog()  # short work in a log says nothing at all
    short = Progress("short", stream=quiet)
    short(0.5)
    short.done()
    assert quiet.getvalue() == ""


def test_a_stopped_report_prints_nothing_more(monkeypatch):
    """Ctrl-C or an error: ``stop_all`` silences every running report without a final
    line, so the command's own message stays the last (seen under load: a 5 s line
    printed after "pff: interrupted")."""
    from pff_ros.progress import stop_all

    monkeypatch.setattr(Progress, "QUIET_SECONDS", 0.0)
    monkeypatch.setattr(Progress, "LINE_SECONDS", 0.0)  # its thread speaks at every tick
    log = FakeLog()
    bar = Progress("work", stream=log)
    bar(0.3)
    end = time.monotonic() + 30.0
    while log.getvalue().count("\n") < 2 and time.monotonic() < end:  # the thread spoke
        time.sleep(0.05)
    assert log.getvalue().count("\n") >= 2
    stop_all()
    said = log.getvalue()
    bar._thread.join(timeout=30.0)
    assert not bar._thread.is_alive() and log.getvalue() == said
    assert "done" not in said
    bar(0.9)  # a report that was stopped says nothing, however it is fed
    bar.done()
    assert log.getvalue() == said


# ------------------------------------------------------------------ commands
@pytest.mark.slow
def test_broken_pipe_is_quiet():
    proc = subprocess.run(f"{sys.executable} -m pff_ros.cli plan square --device ideal "
                          "--no-verify | head -2", shell=True, capture_output=True, text=True,
                          timeout=300)
    assert len(proc.stdout.splitlines()) == 2
    # nothing but the progress lines a long plan prints when stderr is not a terminal
    assert all(line.startswith("plan: ") for line in proc.stderr.splitlines()), proc.stderr


@pytest.mark.slow
@pytest.mark.ros
def test_ctrl_c_in_a_pff_command_is_one_line_and_130(tmp_path):
    from rosprobe import interruptible

    proc = subprocess.Popen([sys.executable, "-m", "pff_ros.cli", "verify", "--trials", "100000",
                             str(_strategy_file(tmp_path))], stderr=subprocess.PIPE,
                            stdout=subprocess.DEVNULL, text=True, preexec_fn=interruptible)
    # interrupt once the command is at work (its CPU time grows), not after a fixed sleep
    end = time.monotonic() + 120
    while time.monotonic() < end and _cpu_seconds(proc.pid) < 3.0:
        time.sleep(0.1)
    proc.send_signal(signal.SIGINT)
    err = proc.communicate(timeout=60)[1]
    assert proc.returncode == 130, err
    assert err.strip().splitlines()[-1] == "pff: interrupted" and "Traceback" not in err, err


def _cpu_seconds(pid):
    with open(f"/proc/{pid}/stat") as fh:
        fields = fh.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _strategy_file(tmp_path):
    path = tmp_path / "s.json"
    out = pff("plan", "chip_4x2mm", "--device", "microcilia", "--no-verify", "--output",
              str(path), check=True)
    assert out.returncode == 0
    return path


def test_field_shorthands_angles_and_radii_name_the_option():
    proc = pff("compile", "microcilia", "--field", "squeeze:abc")
    assert proc.returncode == 2
    assert "--field squeeze:abc: the angle after ':' must be a number of degrees" in proc.stderr
    proc = pff("equilibria", "l_shape", "--angle-rad", "90", "--json")
    assert proc.returncode == 0 and "--angle-rad 90 is more than a full turn" in proc.stderr
    assert json.loads(proc.stdout)  # still answered
    proc = pff("analyse", "--field", "radial", "--radius", "2")
    assert proc.returncode == 2 and "millimetres? parts are in metres" in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1


def test_a_micrometre_part_is_refused_at_once_by_plan(tmp_path):
    f = tmp_path / "um.json"
    f.write_text('{"vertices": [[-2e-6,-1e-6],[2e-6,-1e-6],[2e-6,1e-6],[-2e-6,1e-6]]}')
    t0 = time.monotonic()
    proc = pff("plan", str(f), "--device", "microcilia")
    assert proc.returncode == 2 and "at least one pixel, 1.25 mm" in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1 and time.monotonic() - t0 < 60


def test_pff_bench_runs_from_the_repository_root_and_from_elsewhere(tmp_path):
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    for cwd in (root, str(tmp_path)):
        proc = subprocess.run([os.path.join(os.path.dirname(sys.executable), "pff"), "bench",
                               "--only", "no_such_benchmark", "--json"], cwd=cwd,
                              capture_output=True, text=True, timeout=300)
        assert "run it from the repository root" not in proc.stderr, proc.stderr
        assert proc.returncode in (0, 1) and "Traceback" not in proc.stderr, proc.stderr


@pytest.mark.slow
def test_a_scheduler_that_accepts_and_never_answers_is_one_line(tmp_path):
    listener = socket.socket()
    listener.bind(("127.0.0.1", 0))
    listener.listen(8)
    held = []
    stop = threading.Event()

    def accept():
        listener.settimeout(0.2)
        while not stop.is_set():
            try:
                held.append(listener.accept()[0])
            except OSError:
                pass

    threading.Thread(target=accept, daemon=True).start()
    try:
        t0 = time.monotonic()
        proc = pff("catalogue", "library", "--output", str(tmp_path / "out"), "--scheduler",
                   f"tcp://127.0.0.1:{listener.getsockname()[1]}", "--connect-timeout", "3")
        took = time.monotonic() - t0
    finally:
        stop.set()
        for c in held:
            c.close()
        listener.close()
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.strip().splitlines()[-1].startswith("pff: error: the Dask scheduler at")
    assert "did not answer within 3 s" in proc.stderr and 3 <= took < 60, (took, proc.stderr)
    assert math.isfinite(took)


def test_parts_over_the_planners_vertex_limit_are_refused_at_once():
    from pff_ros.core.planning.planner import MAX_PLAN_VERTICES, PlanningError, plan

    star = load_part("star_1000")
    assert star.n_vertices > MAX_PLAN_VERTICES == 500
    t0 = time.monotonic()
    with pytest.raises(PlanningError, match=r"1,000 vertices; the planner takes parts of at "
                                            r"most 500 .* simplify the outline"):
        plan(star, device="microcilia")
    assert time.monotonic() - t0 < 5.0
    # simplified to within 20 um (a 60th of a pixel), it is a valid part under the limit
    from pff_ros.core.geometry.part import Part

    outline = star.geometry.simplify(2e-5)
    small = Part([np.asarray(outline.exterior.coords)[:-1]], name="star_simplified")
    assert small.n_vertices <= MAX_PLAN_VERTICES
    assert abs(small.geometry.area - star.geometry.area) < 0.1 * star.geometry.area
