"""Batches of free-part starts split over worker processes (``Workers``) give bit for bit
the results of one batch: simulate() on the fields a device realises, run_free through a
schedule with a duty cycle, and a whole plan whose sizing and verification are split."""

import multiprocessing
from concurrent.futures import ProcessPoolExecutor

import numpy as np
import pytest

from pff_ros.core.devices import load_device
from pff_ros.core.devices.compiler import realise_exactly
from pff_ros.core.fields.fields import CoarseRadial, Elliptic, Radial, Skewed, Squeeze, morph
from pff_ros.core.geometry.library import load_part
from pff_ros.core.physics.dynamics import SPLIT_MIN_STARTS, Workers, simulate, split_over
from pff_ros.core.planning.families import pendulum_field
from pff_ros.core.planning.planner import plan
from pff_ros.core.run.engine import Schedule, run_free
from pff_ros.core.run.verification import PLANNING_SETTLE

pytestmark = pytest.mark.slow


class CountingPool(ProcessPoolExecutor):
    """A spawned process pool that counts the jobs handed to it."""

    def __init__(self, n):
        super().__init__(n, mp_context=multiprocessing.get_context("spawn"))
        self.submitted = 0

    def submit(self, fn, /, *args, **kwargs):
        self.submitted += 1
        return super().submit(fn, *args, **kwargs)


@pytest.fixture(scope="module")
def pool():
    ex = CountingPool(2)
    yield ex
    ex.shutdown(wait=True, cancel_futures=True)


def starts(part, n, seed=3, device="microcilia"):
    ws = load_device(device).workspace
    return ws.random_starts(part, n, np.random.default_rng(seed))


def same(a, b):
    assert np.array_equal(a.final, b.final)
    assert np.array_equal(a.settled, b.settled)
    assert np.array_equal(a.settle_times, b.settle_times, equal_nan=True)
    assert a.end_time == b.end_time and a.capped == b.capped
    if a.arrival_times is None:
        assert b.arrival_times is None
    else:
        assert np.array_equal(a.arrival_times, b.arrival_times)
    assert len(a.trajectories) == len(b.trajectories)
    for ta, tb in zip(a.trajectories, b.trajectories):
        assert np.array_equal(ta, tb)


def test_runs_cover_the_starts_in_order_and_small_batches_stay_whole():
    w = Workers(None, 3)
    runs = w.runs(1000)
    assert runs[0][0] == 0 and runs[-1][1] == 1000 and len(runs) == 3
    assert all(a[1] == b[0] for a, b in zip(runs, runs[1:]))
    assert w.runs(SPLIT_MIN_STARTS - 1) == [(0, SPLIT_MIN_STARTS - 1)]
    assert not split_over(None, 10_000) and not split_over(Workers(None, 1), 10_000)
    assert split_over(w, SPLIT_MIN_STARTS)


def test_simulate_split_over_processes_matches_one_batch_bit_for_bit(pool):
    tri = load_part("triangle")
    dev = load_device("microcilia")
    grid = realise_exactly(dev, [Squeeze(0.0, (0.0, 0.0), 1.0)])[1][0]
    cases = [
        (Squeeze(0.7, (0.0, 0.0), 1.0), None, {}),
        (pendulum_field((0.0, 0.0), 0.1, 1.0, (1.0, 0.0)), None,
         {"arrival_band": (1e-6, 1e-3), "settle": PLANNING_SETTLE}),
        (grid, None, {"record": True}),
        (morph(Squeeze(0.0, (0.0, 0.0), 1.0), Radial((0.0, 0.0), 1.0)), 40.0, {}),
    ]
    poses = starts(tri, 300)
    for field, duration, kw in cases:
        before = pool.submitted
        split = simulate(field, tri, poses, duration, workers=Workers(pool, 2), **kw)
        assert pool.submitted == before + 2  # two runs went to the pool
        same(split, simulate(field, tri, poses, duration, **kw))


def test_every_other_kind_of_field_splits_bit_for_bit_too(pool):
    """Skewed lines, quadratic (elliptic) and coarse radial fields, and a vibratory
    plate's nodal-line mode, whose lift is the one that multiplies batches of edges by its
    lines' normals."""
    plate = load_device("vibratory_plate")
    cases = [
        (load_part("l_shape"), Skewed(0.4, (0.0, 0.0), 0.5, 1.0), 30.0, "microcilia"),
        (load_part("l_shape"), Elliptic((0.0, 0.0), (1.0, 0.4), 0.3), 30.0, "microcilia"),
        (load_part("trapezoid"), CoarseRadial((0.0, 0.0), 1.0), None, "microcilia"),
        (load_part("plate_triangle"), plate.vocabulary[0].field, 20.0, "vibratory_plate"),
    ]
    for part, field, duration, device in cases:
        poses = starts(part, 260, seed=11, device=device)
        same(simulate(field, part, poses, duration, workers=Workers(pool, 2)),
             simulate(field, part, poses, duration))


def test_run_free_split_through_a_duty_cycle_matches_one_batch(pool):
    part = load_part("l_shape")
    dev = load_device("microcilia")
    fields = [Radial((0.0, 0.0), 1.0), Squeeze(0.5 * np.pi, (0.0, 0.0), 1.0)]
    real = realise_exactly(dev, fields)[1]
    assert type(real[0]).__name__ == "DutyCycle"
    schedule = Schedule(tuple(real), (3.0, 5.0))
    poses = starts(part, 200, seed=5)
    final_a, res_a = run_free(schedule, part, poses, dev.dynamics, workers=Workers(pool, 2))
    final_b, res_b = run_free(schedule, part, poses, dev.dynamics)
    assert np.array_equal(final_a, final_b)
    for a, b in zip(res_a, res_b, strict=True):
        same(a, b)


def test_a_plan_on_a_pool_with_split_batches_is_the_inline_plan(pool):
    """``plan(executor=..., workers=2)`` sizes the full sample and verifies in batches
    split over the pool; strategy and verification are those of the inline plan."""
    part = load_part("trapezoid")
    before = pool.submitted
    pooled = plan(part, device="ideal", executor=pool, workers=2)
    inline = plan(part, device="ideal")
    assert pool.submitted - before >= 4  # the families, and split sizing and verification
    assert pooled.strategy.dumps() == inline.strategy.dumps()
    assert pooled.verification.to_json() == inline.verification.to_json()
    assert pooled.verification.success_rate == 1.0


def test_the_plan_worker_splits_over_its_pool_at_most_pff_jobs_processes(monkeypatch):
    from pff_ros.nodes.plan_worker import split_workers

    monkeypatch.setenv("PFF_PLAN_WORKERS", "3")
    monkeypatch.setenv("PFF_JOBS", "1")
    assert split_workers() == 1  # the suite's setting: no split
    monkeypatch.setenv("PFF_JOBS", "8")
    assert split_workers() == 3
    monkeypatch.setenv("PFF_JOBS", "zero")
    with pytest.raises(ValueError, match="PFF_JOBS"):
        split_workers()
