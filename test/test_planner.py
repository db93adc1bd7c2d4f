"""Complete planners: every family orients and positions parts from any start, verified
by batch simulation from random starts (seeded), against the paper's claims."""

import math

import numpy as np
import pytest
from shapes import comet, random_polygon

from pff_ros.core.analysis.equilibria import pivot_point
from pff_ros.core.geometry.library import library_part
from pff_ros.core.geometry.part import Part
from pff_ros.core.physics.dynamics import simulate
from pff_ros.core.planning.families import ufo_equilibria
from pff_ros.core.planning.planner import PlanningError, PlanOptions, plan
from pff_ros.core.run.execution import IDEAL_WORKSPACE, execute
from pff_ros.core.run.strategy import Step, Strategy
from pff_ros.core.run.verification import verify


def check_unique(result, trials=200, seed=11):
    s = result.strategy
    assert len(s.predicted.poses) == 1, s.metadata
    v = verify(s, trials=trials, seed=seed)  # an independent sample, not the planner's
    assert v.success_rate == 1.0, (v, s.metadata)
    return v


@pytest.mark.slow
@pytest.mark.parametrize(
    "make",
    [lambda: library_part("l_shape"), lambda: Part([comet(1)])],
    ids=["L-shape", "random-20-vertex"],
)
def test_radial_squeeze_poses_asymmetric_parts_uniquely(make):
    part = make()
    assert part.symmetry_order() == 1
    result = plan(part, family="radial")
    check_unique(result)
    # the pivot of R + delta S stays within the stated bound of the centre
    final, _ = execute(
        result.strategy, IDEAL_WORKSPACE.random_starts(part, 6, np.random.default_rng(2))
    )
    pivot, stiffness = pivot_point(part)

    def pivot_offset(poses):
        c, s_ = np.cos(poses[:, 2]), np.sin(poses[:, 2])
        rot = np.array([[c, -s_], [s_, c]])
        return np.linalg.norm(np.einsum("ijp,j->pi", rot, pivot) + poses[:, :2], axis=1)

    # the last step is plain R: it ends once the part is within a quarter of the
    # prediction tolerance (0.02 r_P) of its equilibrium, where the pivot is the centre
    assert pivot_offset(final).max() < 0.25 * 0.02 * part.mass.radius
    settled = simulate(result.strategy.steps[-1].field, part, final).final
    assert pivot_offset(settled).max() < 1e-3 * part.mass.radius


@pytest.mark.slow
def test_squeeze_family_leaves_position_open_without_positioning_step():
    part = library_part("rect_3x1")
    result = plan(part, family="squeeze")
    check_unique(result)
    orient_only = Strategy(part, result.strategy.steps[:-1], dynamics=result.strategy.dynamics)
    starts = IDEAL_WORKSPACE.random_starts(part, 40, np.random.default_rng(5))
    final, _ = execute(orient_only, starts)
    line = result.strategy.steps[-2].field
    along = part.centroid_world(final) @ line.direction
    across = part.centroid_world(final) @ line.normal
    assert np.ptp(along) > 5e-3  # position along the final squeeze line unknown
    assert np.ptp(across) < 1e-6  # offset fixed
    assert np.allclose(np.mod(final[:, 2] - line.angle + 0.01, math.pi), 0.01, atol=2e-3)


@pytest.mark.slow
@pytest.mark.parametrize("family", ["squeeze", "radial", "elliptic"])
def test_every_family_orients_random_parts_up_to_symmetry(family):
    rng = np.random.default_rng(21)
    part = Part([random_polygon(rng, 14, 0.4e-3, 1.6e-3)])
    try:
        result = plan(part, family=family)
    except PlanningError as exc:  # elliptic may refuse a nearly isotropic part, with a reason
        assert family == "elliptic" and "elliptic" in str(exc)
        return
    v = verify(result.strategy, trials=200, seed=3)
    assert v.success_rate == 1.0
    assert result.strategy.predicted.symmetry_order == 1


def test_elliptic_field_poses_a_two_fold_part_in_one_step():
    part = library_part("chip_4x2mm")
    result = plan(part, family="elliptic")
    assert len(result.strategy.steps) == 1
    check_unique(result)
    pose = result.strategy.predicted.poses[0]
    np.testing.assert_allclose(part.centroid_world([pose])[0], [0, 0], atol=1e-6)
    # the long axis ends along the weaker gain (field axis 0)
    assert abs(math.remainder(pose[2] + part.mass.principal_angle, math.pi)) < 0.02


def test_universal_feeder_orienter_equilibria():
    eqs, unsettled = ufo_equilibria(library_part("l_shape"))
    assert len(eqs) == 1 and unsettled == 0  # the conjecture holds for the L
    eqs, _ = ufo_equilibria(library_part("square"), samples=24)
    assert len(eqs) > 4  # pivot = centroid: orientation is neutral, no unique pose
    with pytest.raises(PlanningError, match="ufo"):
        plan(library_part("square"), family="ufo")


@pytest.mark.slow
def test_morph_variant_reaches_the_same_pose():
    part = library_part("l_shape")
    from pff_ros.core.devices import load_device
    from pff_ros.core.planning.families import radial_family
    from pff_ros.core.planning.plan_context import DeviceContext

    ctx = DeviceContext(load_device("ideal"))
    static = radial_family(part, ctx)
    morphed = radial_family(part, ctx, morph=True)
    assert morphed.family == "radial_morph"
    assert any(s.field.type_name == "morph" for s in morphed.steps)
    v = verify(morphed, trials=200, seed=4)
    assert v.success_rate == 1.0
    d = part.centroid_world(morphed.predicted.poses[:1]) - part.centroid_world(
        static.predicted.poses[:1]
    )
    assert np.linalg.norm(d) < static.predicted.position_tol


@pytest.mark.slow
def test_auto_prefers_the_shortest_verified_unique_strategy():
    result = plan(library_part("chip_4x2mm"))
    families = result.notes[-1]
    assert result.strategy.family == "elliptic" and len(result.strategy.steps) == 1, families
    assert result.verification.success_rate == 1.0


def test_durations_cover_an_independent_sample_and_shorter_ones_fail():
    part = library_part("triangle")
    s = plan(part, family="squeeze", options=PlanOptions(verify=False)).strategy
    assert verify(s, trials=200, seed=99).success_rate == 1.0
    short = Strategy(
        part,
        [Step(st.field, 0.1 * st.duration) for st in s.steps],
        predicted=s.predicted,
        dynamics=s.dynamics,
    )
    assert verify(short, trials=60, seed=99).success_rate < 1.0


def test_unknown_family_is_refused():
    with pytest.raises(PlanningError, match="unknown family 'spiral'"):
        plan(library_part("square"), family="spiral")


@pytest.mark.slow
def test_binary_array_squeezes_only_at_the_angles_it_commands(tmp_path):
    """A part whose Goldberg plan needs a diagonal squeeze on microcilia (binary, four
    directions): the squeeze family plans on 0/45/90/135 deg, says the diagonal is
    realised with a field error, and the verification on the realised grid holds."""
    from pff_ros.core.geometry.library import random_star

    pts = np.asarray(random_star(16, 0.3e-3, 1.4e-3, 102)[0]) * 3.0
    part = Part([pts], name="star102x3")
    res = plan(part, device="microcilia", family="squeeze", options=PlanOptions(trials=200))
    s = res.strategy
    angles = [st.field.to_json() for st in s.steps]
    deg = []
    for a in angles:
        inner = a["field"] if a["type"] == "scaled" else a
        if inner["type"] == "squeeze":
            deg.append(math.degrees(inner["angle"]) % 180)
    assert deg and all(min(d % 45, 45 - d % 45) < 1e-6 for d in deg)
    assert res.verification.success_rate == 1.0
    assert any("45 deg (realised with" in n for n in s.metadata["notes"])
    assert s.metadata["clearance"]["min"] > math.radians(5)


def test_the_registry_is_the_one_list_of_families_and_what_auto_does_with_them():
    from pff_ros.core.planning import registry
    from pff_ros.core.planning.planner import FAMILIES as planner_families

    assert planner_families == registry.FAMILIES
    assert "partial" in registry.REGISTRY and "partial" not in registry.FAMILIES
    assert set(registry.AUTO_FAMILIES) == {n for n, f in registry.REGISTRY.items()
                                           if f.auto == "first"}
    assert "grammar" not in registry.AUTO_FAMILIES and "batch" not in registry.AUTO_FAMILIES
    # the half-turn-symmetric families are exactly those the paper says cannot tell a pose
    # from its half turn (squeeze S, R + delta S, elliptic fields)
    assert {n for n, f in registry.REGISTRY.items() if f.half_turn_symmetric} == {
        "squeeze", "radial", "elliptic"}
    with pytest.raises(PlanningError, match="unknown family 'partial'"):
        registry.family("partial")


@pytest.mark.slow
def test_a_batch_plan_carries_a_verification_like_every_other_family():
    from pff_ros.core.run.verification import BatchVerification

    r = plan(library_part("chip_4x2mm"), device="microcilia", family="batch")
    ver = r.verification
    assert isinstance(ver, BatchVerification)
    meta = r.strategy.metadata["verification"]
    assert meta == ver.to_json() and set(meta) == {
        "drops", "parts", "oriented", "jammed", "between_cells", "max_overlap", "seed"}
    assert ver.success_rate == meta["oriented"] / meta["parts"]
    assert any(n.startswith(f"verification: one seeded drop of {meta['parts']} parts")
               for n in r.notes)


def test_a_batch_on_a_device_without_per_pixel_control_is_refused_before_any_planning(
        monkeypatch):
    from pff_ros.core.planning import planner

    def never(*args, **kwargs):
        raise AssertionError("the single-part strategy was planned")

    monkeypatch.setattr(planner, "plan_for_cells", never)
    with pytest.raises(PlanningError, match="per-pixel control; m_chip_gen1 is row-controlled"):
        plan(library_part("chip_4x2mm"), device="m_chip_gen1", family="batch")


def test_a_nearly_symmetric_part_left_in_several_poses_is_told_why_in_one_line():
    """The note names the near symmetry of the part with its share, and the best reached;
    an asymmetric part (or a plan of one pose) gets none."""
    from pff_ros.core.fields.fields import Squeeze
    from pff_ros.core.planning.planner import near_symmetry_note
    from pff_ros.core.run.strategy import Prediction

    rng = np.random.default_rng(3)
    ring = np.arange(6) * math.pi / 3
    radii = 1.5e-3 * (1.0 + 0.01 * rng.standard_normal(6))
    hexagon = Part([np.column_stack([radii * np.cos(ring), radii * np.sin(ring)])])
    k, share = hexagon.near_symmetry()

    def strategy(part, n_poses):
        poses = np.zeros((n_poses, 3))
        poses[:, 2] = np.arange(n_poses) * math.pi
        return Strategy(part, [Step(Squeeze(0.0), 1.0)], "ideal", "squeeze",
                        predicted=Prediction(poses, 1, 1e-4, 0.01))

    note = near_symmetry_note(hexagon, strategy(hexagon, 2))
    assert note.startswith("one pose is out of reach: turned by")
    assert f"{360 / k:g} deg" in note and f"{share:.1%}" in note and "2 poses (squeeze" in note
    assert near_symmetry_note(hexagon, strategy(hexagon, 1)) is None
    triangle = library_part("triangle")
    assert near_symmetry_note(triangle, strategy(triangle, 2)) is None


class _RecordingExecutor:
    """Runs jobs in this process and records which families were handed to it."""

    def __init__(self):
        self.families = []

    def map(self, fn, jobs):
        jobs = list(jobs)
        self.families += [job[3] for job in jobs]
        return [fn(job) for job in jobs]

    def submit(self, fn, *args, **kwargs):
        from concurrent.futures import Future

        fut = Future()
        fut.set_result(fn(*args, **kwargs))
        return fut


@pytest.mark.slow
def test_auto_hands_no_refused_family_to_the_pool_and_asks_the_equilibria_once(monkeypatch):
    """On ideal (no walls) ``push`` is refused before any job starts, with the reason it
    gave from its job; the triangle's phase of odd-symmetry families is then UFO alone,
    planned here on the full sample: its equilibria are simulated once, and the plan is
    the inline one."""
    from pff_ros.core.planning import families

    calls = []
    real = families.ufo_equilibria
    monkeypatch.setattr(families, "ufo_equilibria",
                        lambda *a, **k: calls.append(1) or real(*a, **k))
    part = library_part("triangle")
    inline = plan(part, device="ideal")
    assert len(calls) == 1  # screened and sized again in one process: asked once
    assert "skipped: push: ideal has no rim or fences to push parts against" in inline.notes
    rec = _RecordingExecutor()
    pooled = plan(part, device="ideal", executor=rec, workers=2)
    assert "push" not in rec.families
    assert pooled.strategy.dumps() == inline.strategy.dumps()
