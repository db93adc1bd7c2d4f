"""Device profiles, the field compiler, command encoding and manipulation grammars."""

import dataclasses
import math

import numpy as np
import pytest

from pff_ros.core.devices import device_names, load_device, parse_device, rect_fraction_positive
from pff_ros.core.devices.compiler import (
    NotRealisableError,
    command_layout,
    compile_field,
    decode_command,
    realised_from_command,
)
from pff_ros.core.fields.fields import CoarseRadial, Radial, Squeeze
from pff_ros.core.geometry.library import library_part
from pff_ros.core.planning.families import grammar_family
from pff_ros.core.planning.grammar import Operator, TransitionTable, search
from pff_ros.core.planning.plan_context import DeviceContext
from pff_ros.core.planning.planner import PlanningError, plan
from pff_ros.core.run.verification import verify


def test_shipped_profiles_load_with_their_geometry():
    assert set(device_names()) >= {
        "microcilia",
        "m_chip_gen1",
        "m_chip_pixel",
        "vibratory_plate",
        "ideal",
    }
    mc = load_device("microcilia")
    assert (mc.rows, mc.cols, mc.control) == (16, 16, "pixel")
    assert mc.size == pytest.approx([0.02, 0.02])
    mg = load_device("m_chip_gen1")
    assert mg.control == "row" and mg.n_actuators > 15_000
    assert mg.size[0] * mg.size[1] == pytest.approx(0.0254**2, rel=0.02)  # about 1 in^2
    assert mg.pitch.tolist() == [0.00024, 0.00018]
    assert load_device("m_chip_pixel").control == "pixel"
    assert len(load_device("vibratory_plate").vocabulary) >= 2


@pytest.mark.parametrize(
    "edit, message",
    [
        (lambda d: d.pop("control"), "missing key 'control'"),
        (lambda d: d.update(control="hexel"), "control: 'hexel' is not one of"),
        (lambda d: d["geometry"].update(pitch=[0.001, -1]), "geometry.pitch[1]: must be > 0"),
        (lambda d: d.update(directions=[[1, 0], [0, 2]]), "unit vector"),
        (lambda d: d["magnitude"].update(mode="analog"), "magnitude.mode"),
    ],
)
def test_bad_profiles_name_the_key(edit, message):
    import yaml

    from pff_ros.core.devices import devices_dir

    data = yaml.safe_load((devices_dir() / "microcilia.yaml").read_text())
    edit(data)
    with pytest.raises(ValueError) as err:
        parse_device(data, "microcilia.yaml")
    assert message in str(err.value)


def test_unknown_device_lists_the_known_ones():
    with pytest.raises(ValueError, match="unknown device 'nanobot'.*microcilia"):
        load_device("nanobot")


@pytest.mark.parametrize(
    "field, scale",
    [
        (Squeeze(0.0), 1.0),
        (Squeeze(math.pi / 2), 1.0),
        (Squeeze(math.pi / 4), math.sqrt(2)),
        (CoarseRadial(), 1.0),
    ],
)
def test_microcilia_realises_axis_and_diagonal_squeezes_and_coarse_radial_exactly(field, scale):
    c = compile_field(field, load_device("microcilia"))
    assert c.exact and c.scale == pytest.approx(scale)
    assert c.errors["realisation_max"] < 1e-12
    assert c.command.shape == (16, 16, 4) and set(np.unique(c.command)) <= {0.0, 1.0}


def test_arbitrary_squeeze_on_a_binary_array_is_refused_or_approximated():
    # microcilia cycles its actuators for magnitude (test_duty_cycle.py); without that, a
    # binary array refuses what needs finer magnitude, or approximates it when asked
    cycling = load_device("microcilia")
    mc = dataclasses.replace(cycling, duty_cycle_frames=0)
    field = Squeeze(math.radians(30.0))
    assert compile_field(field, cycling).command.shape == (8, 16, 16, 4)
    with pytest.raises(
        NotRealisableError,
        match="squeeze field at 30.0 deg needs finer magnitude control; microcilia is binary",
    ):
        compile_field(field, mc)
    c = compile_field(field, mc, nearest=True)
    assert not c.exact and c.nearest
    assert c.errors["rms_vector_error"] > 0.05 and 0 < c.errors["lifted_force_error"] < 1.0


def test_row_controlled_m_chip():
    mg = load_device("m_chip_gen1")
    with pytest.raises(NotRealisableError) as err:
        compile_field(Radial(), mg)
    assert str(err.value).startswith(
        "radial field needs per-pixel control; m_chip_gen1 is row-controlled"
    )
    centre = mg.grid_node_near((0.0, 0.0))
    c = compile_field(Squeeze(0.0, centre, mg.force_per_area), mg)
    assert c.exact and c.command.shape == (141, 4) and c.labels == ("row", "direction")
    # the realised field is the ideal squeeze: rows below push +y, rows above push -y
    pts = np.array([[0.001, centre[1] - 0.002], [-0.004, centre[1] + 0.003]])
    np.testing.assert_allclose(c.realised(pts), [[0, 231.0], [0, -231.0]])


def test_plate_realises_only_its_vocabulary():
    plate = load_device("vibratory_plate")
    entry = plate.vocabulary[0]
    c = compile_field(entry.field, plate)
    assert c.exact and c.command.tolist() == [1.0, 0.0, 0.0]
    with pytest.raises(NotRealisableError, match="not in vibratory_plate's vocabulary"):
        compile_field(Squeeze(0.3), plate)


def test_rect_fraction_matches_sampling(rng):
    for _ in range(20):
        a, b = rng.normal(size=2)
        c = rng.normal() * 0.3
        got = rect_fraction_positive(-0.2, 0.5, -0.1, 0.4, a, b, c)
        xs, ys = np.meshgrid(
            np.linspace(-0.2, 0.5, 801)[:-1] + 0.7 / 1600,
            np.linspace(-0.1, 0.4, 801)[:-1] + 0.5 / 1600,
        )
        assert got == pytest.approx(np.mean(a * xs + b * ys + c > 0), abs=3e-3)


def test_command_layout_round_trip_and_checks():
    mc = load_device("microcilia")
    c = compile_field(CoarseRadial(), mc)
    shape, labels = mc.unit_shape()
    layout = command_layout(shape, labels)
    assert layout == [
        ("row", 16, 1024),
        ("col", 16, 64),
        ("direction", 4, 4),
    ]  # stride = size of the rest
    flat = c.command.ravel().tolist()
    back = decode_command(layout, flat, labels, shape)
    np.testing.assert_array_equal(back, c.command)
    grid = realised_from_command(mc, back)
    np.testing.assert_array_equal(grid.forces, c.realised.forces)
    with pytest.raises(ValueError, match="labels"):
        decode_command([("row", 16, 64), ("direction", 4, 4)], flat[:64], labels, shape)
    with pytest.raises(ValueError, match="sizes"):
        decode_command(command_layout((16, 15, 4), labels), flat[:960], labels, shape)
    with pytest.raises(ValueError, match="NaN"):
        decode_command(layout, [float("nan")] * 1024, labels, shape)
    with pytest.raises(ValueError, match=r"\[0, 1\]"):
        decode_command(layout, [2.0] * 1024, labels, shape)


def test_grammar_search_finds_the_known_optimum_on_a_hand_built_table():
    """A and B leave three equilibria, C two.  B maps A's {0,1,2} to {0,1}; C maps B's
    {0,1} to {0}; no pair of operators reaches one equilibrium, so A*B*C (length 3) is
    the optimum.  Transition 2 of B under C is uncertain: it may end in 0 or 1."""
    part = library_part("square")
    eq = [np.zeros((3, 3)), np.zeros((3, 3)), np.zeros((2, 3))]
    t = lambda *xs: [tuple(x) if isinstance(x, tuple) else (x,) for x in xs]  # noqa: E731
    table = [
        [t(0, 0, 0), t(1, 0, 1), t(2, 1, 1)],  # A's equilibria under A, B, C
        [t(0, 0, 0), t(1, 1, 0), t(2, 2, (0, 1))],  # B's
        [t(0, 0, 0), t(1, 1, 1)],
    ]  # C's
    tt = TransitionTable(
        part, [Operator("A", []), Operator("B", []), Operator("C", [])], eq, table, [[], [], []]
    )
    res = search(tt)
    assert res.unique and [tt.operators[i].name for i in res.sequence] == ["A", "B", "C"]


def test_grammar_reports_no_strategy_with_the_best_set_size():
    """An L-shape with orthogonal squeeze pairs only: the half turn can never be undone."""
    part = library_part("l_shape")
    ctx = DeviceContext(load_device("ideal"))
    ops = [Operator("S0*S90", [Squeeze(0.0), Squeeze(math.pi / 2)])]
    with pytest.raises(PlanningError, match="smallest reachable set has 2"):
        grammar_family(part, ctx, operators=ops)


@pytest.mark.slow
def test_verification_with_contacts_catches_a_grammar_plan_balanced_on_an_unstable_pose():
    """The grammar over microcilia's vocabulary plans the 3 x 1 mm rectangle to one pose
    at 45 deg, but its third operator leaves the part exactly at 45 deg at the centre,
    an unstable equilibrium of the fourth: the free engine, started exactly there,
    keeps it (the plan's own model), 0.01 rad off it ends at 135 deg.  Verification,
    with contacts on a device with a rim, perturbs the part as the contact solver does
    and reports the plan failing - so ``auto`` does not choose it (found with contact
    verification; the grammar's transition table is left as it is, see issue notes)."""
    from pff_ros.core.physics.dynamics import PLANNING_SETTLE
    from pff_ros.core.run.engine import Schedule, realised_fields, run_free

    part = library_part("rect_3x1")
    dev = load_device("microcilia")
    strategy = grammar_family(part, DeviceContext(dev))
    assert strategy.family == "grammar" and len(strategy.predicted.poses) == 1
    real = realised_fields(strategy)
    d = [st.duration for st in strategy.steps]
    starts = dev.workspace.random_starts(part, 8, np.random.default_rng(8))
    before, _ = run_free(Schedule(tuple(real[:-1]), tuple(d[:-1])), part, starts, dev.dynamics,
                         PLANNING_SETTLE)
    exact, _ = run_free(Schedule(real[-1:], d[-1:]), part, before, dev.dynamics,
                        PLANNING_SETTLE, stop_when_settled=False)
    nudged, _ = run_free(Schedule(real[-1:], d[-1:]), part, before + [0.0, 0.0, 1e-2],
                         dev.dynamics, PLANNING_SETTLE, stop_when_settled=False)
    turn = np.abs(np.mod(nudged[:, 2] - exact[:, 2] + math.pi / 2, math.pi) - math.pi / 2)
    assert np.all(turn > math.radians(80))  # a quarter turn apart, modulo the half turn
    assert verify(strategy, trials=200, seed=8).success_rate < 0.5


@pytest.mark.slow
@pytest.mark.parametrize("name", ["chip_4x2mm", "l_shape"])
def test_microcilia_strategies_verify_on_the_realised_grid(name):
    part = library_part(name)
    result = plan(part, device="microcilia")
    assert result.strategy.device == "microcilia"
    assert result.verification.success_rate == 1.0
    assert any("realised grid" in n for n in result.notes)  # discrete vs continuous reported


@pytest.mark.parametrize("name", device_names())
def test_each_profile_is_a_device_type_that_answers_for_itself(name):
    from pff_ros.core.devices import ArrayDevice, IdealDevice, PlateDevice

    dev = load_device(name)
    assert isinstance(dev, {"ideal": IdealDevice, "array": ArrayDevice,
                            "plate": PlateDevice}[dev.kind])
    field = dev.vocabulary[0].field if dev.vocabulary else Squeeze(0.0, dev.workspace.centre)
    c = compile_field(field, dev, nearest=True)
    shape, labels = dev.unit_shape()
    assert c.command.shape == shape and c.labels == labels
    if not dev.takes_commands:
        assert dev.realises_any_field and c.realised is field
        with pytest.raises(ValueError, match="takes no command"):
            realised_from_command(dev, c.command)
        return
    again = realised_from_command(dev, c.command)
    pts = np.random.default_rng(0).uniform(dev.origin, dev.origin + dev.size, (50, 2))
    assert np.allclose(again(pts), c.realised(pts))
    # what the profile declares about its control is what the type answers
    one_axis = {"row": 0.0, "column": 0.5 * math.pi}.get(dev.control)
    assert dev.free_line_angle == one_axis
    assert (dev.partial_reason() is not None) == (one_axis is not None or dev.kind == "plate")


@pytest.mark.parametrize("device", ["microcilia", "m_chip_pixel"])
def test_compiled_error_figures_are_bitwise_the_numpy_ones(device):
    """The compiler's error figures over the Gauss samples come from one numba loop
    (no temporaries) where numba is installed: every figure is the one numpy gives, for
    a radial field off the pixel grid and a radial + squeeze sum."""
    pytest.importorskip("numba")
    from pff_ros.core.fields.fields import Scaled, Sum
    from pff_ros.core.geometry import integrals

    dev = load_device(device)
    for field in (Radial((2e-3, 1e-3), 0.5),
                  Sum([Radial((1e-3, 0.0)), Scaled(0.2, Squeeze(0.3))])):
        loop = compile_field(field, dev, nearest=True).errors
        with integrals.numpy_forms():
            numpy_form = compile_field(field, dev, nearest=True).errors
        assert loop == numpy_form
        assert loop["rms_vector_error"] > 0


def test_load_kernels_leaves_nothing_to_load_for_real_work():
    """A node calls ``load_kernels`` while it starts: afterwards real work (a compile on
    microcilia, contact runs, a squeeze lift, a push plan) uses the loops it loaded, with
    no new compile of any of them in the middle of a run."""
    pytest.importorskip("numba")
    from pff_ros.core.devices.compiler import load_kernels
    from pff_ros.core.geometry import compiled
    from pff_ros.core.geometry.library import load_part
    from pff_ros.core.physics.contact import random_drop
    from pff_ros.core.run.engine import run_world

    assert load_kernels()
    loops = (compiled._cell_sums, compiled._halfplane_moments, compiled._radial_edge_sums,
             compiled._squared_differences, compiled._pairwise_sum)
    loaded = [list(f.signatures) for f in loops]
    assert all(len(s) == 1 for s in loaded)
    dev = load_device("microcilia")
    centre = compile_field(CoarseRadial(), dev)
    compile_field(Radial(), dev, nearest=True)
    chip = load_part("chip_1x1mm")
    starts = random_drop([chip] * 6, dev.workspace, np.random.default_rng(1))
    run_world(centre.realised, [chip] * 6, starts, 0.5, dev.workspace, dev.boundary,
              dev.dynamics)
    Squeeze(0.1).lift(library_part("l_shape"), np.zeros((3, 3)))
    assert [list(f.signatures) for f in loops] == loaded
