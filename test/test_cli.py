"""The `pff` command-line contracts (keep exactly): JSON shapes, exit codes, errors."""

import json
import math
import subprocess
import sys

import numpy as np
import pytest
from runpff import pff as run_pff

from pff_ros.core.analysis.equilibria import squeeze_analysis
from pff_ros.core.geometry.library import library_part
from pff_ros.core.run.strategy import Strategy


def pff(*args, check=True):
    return run_pff(*args, check=check)


def test_equilibria_squeeze_contract():
    out = json.loads(
        pff("equilibria", "l_shape", "--field", "squeeze", "--angle-rad", "0.3", "--json").stdout
    )
    assert list(out) == ["equilibria"]
    eqs = out["equilibria"]
    assert all(set(e) == {"theta", "offset", "stable"} for e in eqs)
    assert all(0 <= e["theta"] < 2 * math.pi for e in eqs)
    assert [e["theta"] for e in eqs] == sorted(e["theta"] for e in eqs)
    ref = squeeze_analysis(library_part("l_shape")).equilibria
    np.testing.assert_allclose(
        sorted(e["theta"] for e in eqs), sorted((0.3 + r.psi) % (2 * math.pi) for r in ref)
    )
    np.testing.assert_allclose(
        sorted(e["offset"] for e in eqs), sorted(r.offset for r in ref), atol=1e-15
    )


@pytest.mark.slow
def test_equilibria_from_a_part_file_and_other_fields(tmp_path):
    f = tmp_path / "rect.json"
    f.write_text(json.dumps({"vertices": [[0, 0], [0.003, 0], [0.003, 0.001], [0, 0.001]]}))
    eqs = json.loads(pff("equilibria", str(f), "--json").stdout)["equilibria"]
    assert [(round(e["theta"], 9), e["stable"]) for e in eqs] == [
        (0.0, True),
        (round(math.pi / 2, 9), False),
        (round(math.pi, 9), True),
        (round(3 * math.pi / 2, 9), False),
    ]
    rs = json.loads(
        pff(
            "equilibria", "l_shape", "--field", "radial-squeeze", "--delta", "0.1", "--json"
        ).stdout
    )
    assert sum(e["stable"] for e in rs["equilibria"]) == 2
    el = json.loads(
        pff(
            "equilibria", "chip_4x2mm", "--field", "elliptic", "--gains", "1", "2", "--json"
        ).stdout
    )
    assert [e["offset"] for e in el["equilibria"]] == [0.0] * 4
    assert [e["stable"] for e in el["equilibria"]].count(True) == 2


@pytest.mark.slow
def test_plan_simulate_verify_contracts(tmp_path):
    text = pff(
        "plan",
        "chip_4x2mm",
        "--family",
        "elliptic",
        "--device",
        "ideal",
        "--trials",
        "60",
        "--json",
    ).stdout
    strategy = Strategy.loads(text)
    obj = json.loads(text)
    assert (
        obj["schema"] == "pff_ros/strategy/1"
        and obj["family"] == "elliptic"
        and obj["device"] == "ideal"
    )
    path = tmp_path / "s.json"
    path.write_text(text)
    sim = json.loads(
        pff(
            "simulate",
            str(path),
            "--start",
            "0.003",
            "-0.002",
            "1.0",
            "--start",
            "-0.004",
            "0.001",
            "2.5",
            "--json",
        ).stdout
    )
    assert (
        set(sim) == {"final", "settle_times"}
        and len(sim["final"]) == 2
        and len(sim["settle_times"]) == 2
    )
    pred = strategy.predicted.poses[0]
    for f in sim["final"]:
        assert np.hypot(f[0] - pred[0], f[1] - pred[1]) < strategy.predicted.position_tol
        assert abs(math.remainder(f[2] - pred[2], math.pi)) < strategy.predicted.angle_tol
    ver = json.loads(pff("verify", str(path), "--trials", "50", "--json").stdout)
    assert set(ver) >= {
        "trials",
        "successes",
        "success_rate",
        "worst_position_error",
        "worst_angle_error",
    }
    assert ver["trials"] == 50 and ver["success_rate"] == 1.0


@pytest.mark.parametrize(
    "args, message",
    [
        (("equilibria", "no_such_part", "--json"), "unknown part 'no_such_part'"),
        (("plan", "square", "--device", "nanobot", "--json"), "unknown device 'nanobot'"),
        (
            ("simulate", "missing.json", "--start", "0", "0", "0"),
            "cannot read strategy missing.json",
        ),
        (("equilibria", "square", "--field", "radial-squeeze"), "needs --delta"),
    ],
)
def test_errors_are_one_line_without_traceback(args, message):
    proc = pff(*args, check=False)
    assert proc.returncode == 2
    assert message in proc.stderr
    assert "Traceback" not in proc.stderr and len(proc.stderr.strip().splitlines()) == 1


def test_bad_strategy_file_names_the_json_path(tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text(
        json.dumps(
            {
                "schema": "pff_ros/strategy/1",
                "part": {"vertices": [[0, 0], [1, 0], [0, 1]]},
                "device": "ideal",
                "family": "custom",
                "dynamics": {"translational_mobility": 0.01, "rotational_mobility": 0.01},
                "steps": [
                    {
                        "field": {
                            "type": "squeeze",
                            "angle": "x",
                            "through": [0, 0],
                            "magnitude": 1,
                        },
                        "duration": 1,
                    }
                ],
                "predicted": None,
            }
        )
    )
    proc = pff("verify", str(bad), check=False)
    assert proc.returncode == 2 and "steps[0].field.angle: expected a number" in proc.stderr


def test_parts_lists_the_library():
    rows = json.loads(pff("parts", "--json").stdout)["parts"]
    names = {r["name"] for r in rows}
    assert {
        "square",
        "rect_3x1",
        "l_shape",
        "dumbbell",
        "s_part_10",
        "chip_4x2mm",
        "star_1000",
    } <= names
    assert sum(r["default"] for r in rows) == 1


def test_angle_is_in_degrees_as_in_the_shorthands():
    deg = json.loads(pff("equilibria", "l_shape", "--angle", "45", "--json").stdout)
    quarter = str(math.pi / 4)
    rad = json.loads(pff("equilibria", "l_shape", "--angle-rad", quarter, "--json").stdout)
    assert deg == rad


@pytest.mark.parametrize(
    "argv, message",
    [
        (["plan", "--trials", "-5"],
         "argument --trials: expected a whole number >= 1 and <= 100000, got -5"),
        (["plan", "--trials", "0"], "argument --trials: expected a whole number >= 1 and <= "),
        (["verify", "x.json", "--trials", "2.5"], "expected a whole number >= 1 and <= 100000, "
                                                  "got '2.5'"),
        # upper bounds: work no command may be asked for (issue 22)
        (["verify", "x.json", "--trials", "1e10"], "argument --trials: expected a whole number"),
        (["verify", "x.json", "--trials", "10000000000"],
         "argument --trials: expected a whole number >= 1 and <= 100000, got 10000000000"),
        (["feed", "chip_4x2mm", "--rate", "1e9"],
         "argument --rate: expected a number > 0 and <= 600, got 1e9"),
        (["feed", "chip_4x2mm", "--duration", "1e9"],
         "argument --duration: expected a number > 0 and <= 3600, got 1e9"),
        (["robustness", "x.json", "--runs", "1000001"], "<= 100000, got 1000001"),
        (["batch", "chip_4x2mm", "--parts", "100000"], "argument --parts: expected a whole "
                                                       "number >= 1 and <= 200"),
        (["animate", "x.json", "--frames", "100000"], "<= 2000, got 100000"),
        (["robustness", "x.json", "--runs", "-3"], "argument --runs: expected a whole number"),
        (["robustness", "x.json", "--dead-fraction", "1.5"],
         "argument --dead-fraction: expected a number >= 0 and <= 1, got 1.5"),
        (["robustness", "x.json", "--command-loss", "-0.2"],
         "argument --command-loss: expected a number >= 0 and <= 1, got -0.2"),
        (["analyse", "--field", "radial", "--radius", "-1"],
         "argument --radius: expected a number > 0, got -1"),
        (["animate", "x.json", "--frames", "0"], "argument --frames: expected a whole number"),
        (["equilibria", "l_shape", "--angle", "nan"], "argument --angle: expected a number, got "
                                                      "'nan' (not finite)"),
        (["equilibria", "l_shape", "--angle", "inf"], "(not finite)"),
        (["catalogue", "library", "--jobs", "0"], "argument --jobs: expected a whole number >= 1"),
    ],
)
def test_out_of_range_options_are_one_argparse_line_and_exit_2(argv, message):
    proc = pff(*argv, check=False)
    assert proc.returncode == 2
    last = proc.stderr.strip().splitlines()[-1]
    assert message in last and "Traceback" not in proc.stderr, proc.stderr


def test_a_part_in_millimetres_is_one_line_naming_both_sizes(tmp_path):
    mm = tmp_path / "mm.json"
    mm.write_text('{"polygons": [[[0, 0], [4, 0], [4, 2], [0, 2]]]}')  # a 4 x 2 mm die, in mm
    proc = pff("plan", str(mm), "--device", "microcilia", check=False)
    assert proc.returncode == 2 and len(proc.stderr.strip().splitlines()) == 1
    line = proc.stderr.strip()
    assert "4.47 m across" in line and "20 mm x 20 mm" in line
    assert "are the coordinates in millimetres? parts are in metres" in line


def test_unknown_keys_in_a_part_file_are_refused_naming_the_key(tmp_path):
    f = tmp_path / "holed.json"
    f.write_text('{"polygons": [[[0, 0], [0.002, 0], [0, 0.002]]], "holes": []}')
    proc = pff("equilibria", str(f), check=False)
    assert proc.returncode == 2
    assert "holed.json.holes: unknown key (allowed: description, name, polygons, vertices)" in (
        proc.stderr)


@pytest.mark.slow
def test_a_start_off_the_device_is_refused(tmp_path):
    out = tmp_path / "c.json"
    pff("plan", "chip_4x2mm", "--device", "microcilia", "--no-verify", "--output", str(out))
    proc = pff("simulate", str(out), "--start", "3", "2", "1.0", check=False)
    assert proc.returncode == 2
    assert "outside microcilia's area (x -10 to 10 mm" in proc.stderr.strip().splitlines()[-1]


def test_compile_says_what_is_exact_and_what_is_not():
    out = pff("compile", "microcilia", "--field", "squeeze:45").stdout.splitlines()[0]
    assert "command decomposition exact" in out
    assert "rms vector error 0.354 (35.4 % relative)" in out  # the pixel field is not the ideal


def test_malformed_yaml_part_files_name_line_and_column(tmp_path):
    f = tmp_path / "bad.yaml"
    f.write_text("polygons:\n  - [[0, 0], [0.001, 0]\n  - x: [\n")
    proc = pff("equilibria", str(f), check=False)
    assert proc.returncode == 2
    assert "cannot parse YAML at line" in proc.stderr and "column" in proc.stderr


@pytest.mark.slow
def test_a_part_in_millimetres_is_refused_by_equilibria_and_simulate(tmp_path):
    mm = tmp_path / "mm.json"
    mm.write_text('{"polygons": [[[0, 0], [4, 0], [4, 2], [0, 2]]]}')
    proc = pff("equilibria", str(mm), check=False)
    assert proc.returncode == 2
    assert "4.47 m across: are the coordinates in millimetres?" in proc.stderr
    good = tmp_path / "c.json"
    pff("plan", "chip_4x2mm", "--no-verify", "--output", str(good))
    strategy = json.loads(good.read_text())
    strategy["part"] = {"polygons": [[[0, 0], [4, 0], [4, 2], [0, 2]]]}
    bad = tmp_path / "mm_strategy.json"
    bad.write_text(json.dumps(strategy))
    proc = pff("simulate", str(bad), "--start", "0", "0", "0", check=False)
    assert proc.returncode == 2 and "are the coordinates in millimetres?" in proc.stderr


def test_a_row_device_plan_is_the_best_partial_pose_not_an_error():
    proc = pff("plan", "l_shape", "--device", "m_chip_gen1", "--trials", "40")
    assert "position free along the line at 0 deg" in proc.stdout
    assert "incomplete: " in proc.stdout and "row-controlled" in proc.stdout


def test_the_demo_refuses_a_part_in_millimetres_in_one_line(tmp_path):
    mm = tmp_path / "mm.json"
    mm.write_text('{"polygons": [[[0, 0], [4, 0], [4, 2], [0, 2]]]}')
    proc = subprocess.run([sys.executable, "-m", "pff_ros.nodes.bringup", "--part", str(mm)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert proc.stderr.strip().splitlines()[-1].startswith("pff_bringup: error: part mm is 4.47 m")


def test_every_family_the_planner_knows_is_a_family_pff_plan_takes():
    """``pff plan --family`` takes what the planner node's ``family`` parameter takes (the
    registry), so ``push``, documented in msg_docs/cli.md, is not refused by argparse;
    ``pff catalogue`` plans one part per entry, so all but ``batch``."""
    from pff_ros.cli import build_parser
    from pff_ros.core.planning.registry import FAMILIES

    parser = build_parser()
    for name in ("auto", *FAMILIES):
        assert parser.parse_args(["plan", "l_shape", "--family", name]).family == name
    for name in ("auto", *(f for f in FAMILIES if f != "batch")):
        assert parser.parse_args(["catalogue", "parts.yaml", "--family", name]).family == name
    assert {"push", "unbalanced"} <= set(FAMILIES)
    with pytest.raises(SystemExit):
        parser.parse_args(["catalogue", "parts.yaml", "--family", "batch"])
