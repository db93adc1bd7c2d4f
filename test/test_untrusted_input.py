"""Strategies, parts and names from messages and files are untrusted: whatever their
content, parsing and compiling either succeed or raise ValueError naming the problem
(never TypeError, RecursionError, OverflowError or OSError, which would kill a node)."""

import copy
import json
import random

import pytest

from pff_ros.core.devices import load_device
from pff_ros.core.devices.compiler import NotRealisableError
from pff_ros.core.geometry.library import load_part
from pff_ros.core.planning.planner import PlanOptions, plan
from pff_ros.core.run import execution
from pff_ros.core.run.strategy import MAX_STEP_DURATION, MAX_STEPS, Strategy

#: replacement values: wrong types, huge and tiny numbers, empty and nested containers
BAD_VALUES = [
    None, [], {}, [None], "x", "", True, 0, -1, 3, 2**63, 1e308, -1e308, 1e-300, 1e10,
    10**400, -(10**25), [1, 2, 3], [[1, 2]] * 3, [[None, None]], [[0, 0], [0, 0], [0, 0]],
    {"type": "squeeze"}, {"type": ["squeeze"]}, {"type": {}}, "squeeze",
]
DEVICES = ["microcilia", "ideal", "m_chip_pixel", "m_chip_gen1", "vibratory_plate"]


@pytest.fixture(scope="module")
def planned():
    """Real strategies: a squeeze plan and a batch plan on microcilia, an elliptic one."""
    out = []
    for part, device, family in [
        ("chip_4x2mm", "microcilia", "auto"),
        ("l_shape", "ideal", "elliptic"),
        ("chip_4x2mm", "microcilia", "batch"),
    ]:
        r = plan(load_part(part), device=device, family=family, options=PlanOptions(verify=False))
        out.append(json.loads(r.strategy.dumps()))
    return out


def _paths(obj, path=()):
    yield path
    if isinstance(obj, dict):
        for k, v in obj.items():
            yield from _paths(v, path + (k,))
    elif isinstance(obj, list):
        for i, v in enumerate(obj):
            yield from _paths(v, path + (i,))


def _replace(obj, path, value):
    if not path:
        return value
    out = copy.deepcopy(obj)
    cur = out
    for k in path[:-1]:
        cur = cur[k]
    cur[path[-1]] = value
    return out


def _load_and_compile(text, device):
    strategy = Strategy.loads(text)
    compiled = execution.CompiledStrategy(strategy, load_device(device), False)
    for i in range(len(strategy.steps)):
        compiled.command(i, compiled.starts[i])


@pytest.mark.slow
def test_every_mutation_of_a_planned_strategy_is_parsed_or_refused_with_a_value_error(planned):
    rng = random.Random(7)
    cases = crashes = 0
    for obj in planned:
        for path in _paths(obj):
            for value in rng.sample(BAD_VALUES, 4):
                text = json.dumps(_replace(obj, path, value))
                cases += 1
                try:
                    _load_and_compile(text, rng.choice(DEVICES))
                except (ValueError, NotRealisableError):
                    pass
                except Exception as exc:  # noqa: BLE001 - what the test looks for
                    crashes += 1
                    pytest.fail(f"{type(exc).__name__} at {path} = {value!r:.40}: {exc}")
    assert cases > 1000 and crashes == 0


@pytest.mark.slow
def test_the_fast_validator_agrees_with_jsonschema_on_mutated_strategies(planned):
    """jsonschema-rs answers first and jsonschema only describes what it refuses: on a
    seeded sample of the mutations above (valid and invalid, every family) the two give
    the same verdict, so a document jsonschema would refuse is never let through; and
    the describing validator (jsonschema skipping what jsonschema-rs finds valid) picks
    the same error as plain jsonschema, so every message is the same."""
    from jsonschema.exceptions import best_match

    from pff_ros.core.formats.schema import describing_validator, fast_validator, validator

    fast, slow, describing = fast_validator(), validator(), describing_validator()
    assert fast is not None, "jsonschema-rs is in requirements.txt"
    assert describing is not slow
    rng = random.Random(11)
    docs = [_replace(obj, path, value) for obj in planned for path in _paths(obj)
            for value in rng.sample(BAD_VALUES, 1)]
    docs = rng.sample(docs, 150) + planned
    verdicts = [(fast.is_valid(d), slow.is_valid(d)) for d in docs]
    assert [f for f, _ in verdicts] == [s for _, s in verdicts]
    assert 10 < sum(f for f, _ in verdicts) < len(docs) - 10  # both kinds were asked

    def chosen(v, doc):
        e = best_match(v.iter_errors(doc))
        return e and (e.message, list(e.absolute_path), list(e.absolute_schema_path),
                      [c.message for c in e.context])

    for doc, (ok, _) in zip(docs, verdicts):
        if not ok:
            assert chosen(describing, doc) == chosen(slow, doc)


def _sample():
    return {
        "schema": "pff_ros/strategy/1",
        "part": {"polygons": [[[0, 0], [0.002, 0], [0.002, 0.001], [0, 0.001]]]},
        "device": "ideal",
        "family": "custom",
        "dynamics": {"translational_mobility": 0.01, "rotational_mobility": 0.01},
        "steps": [{"field": {"type": "radial", "center": [0, 0], "magnitude": 1.0},
                   "duration": 1.0}],
        "predicted": None,
    }


@pytest.mark.parametrize(
    "edit, message",
    [
        (lambda s: s["steps"][0]["field"].update(type=["radial"]), "steps[0].field.type"),
        (lambda s: s["steps"][0]["field"].update(type={"a": 1}), "unknown field type"),
        (lambda s: s["part"].update(polygons=[None]), "part.polygons[0]"),
        (lambda s: s["part"].update(polygons=[[1, 2, 3]]), "part.polygons[0]"),
        (lambda s: s["part"].update(holes=[]), "part.holes: unknown key"),
        (lambda s: s.update(predicted=5), "predicted: expected an object"),
        (lambda s: s["steps"][0].update(duration=1e10), "steps[0].duration: must be <= 1e+06"),
        (lambda s: s.update(steps=s["steps"] * (MAX_STEPS + 1)), "more than the 1000 allowed"),
    ],
)
def test_malformed_strategies_are_refused_naming_the_problem(edit, message):
    s = _sample()
    edit(s)
    with pytest.raises(ValueError, match=None) as info:
        Strategy.loads(json.dumps(s))
    assert message in str(info.value)


def test_sample_strategy_is_valid():  # so that the refusals above are about the edits
    assert Strategy.loads(json.dumps(_sample())).steps[0].duration == 1.0
    assert MAX_STEP_DURATION == 1e6


@pytest.mark.parametrize(
    "text, message",
    [
        ('{"schema": ' + "9" * 400 + "}", "400 digits"),
        ("[" * 100000 + "]" * 100000, "nested deeper than"),
        ('{"a": ' * 60 + "1" + "}" * 60, "nested deeper than 40"),
        ('{"x": NaN}', "NaN is not a JSON number"),
        ('{"x": 1,', "invalid JSON at line 1"),
        (" " * 2_000_001, "more than the 2000000 allowed"),
        (b"\xff\xfe", "not UTF-8"),
    ],
)
def test_untrusted_json_limits(text, message):
    with pytest.raises(ValueError) as info:
        Strategy.loads(text)
    assert message in str(info.value)


def test_long_names_are_refused_not_an_os_error():
    for loader, what in ((load_part, "part"), (load_device, "device")):
        with pytest.raises(ValueError, match=f"{what}: 300 characters, longer than 255"):
            loader("x" * 300)
        with pytest.raises(ValueError):
            loader("a/" + "b" * 250 + ".yaml")  # a path component too long for the OS


def test_node_part_files_only_from_the_part_folders_and_contents_never_echoed(tmp_path):
    secret = tmp_path / "secret.yaml"
    secret.write_text("password: SECRET-LINE-42\n  bad: [indent\n")
    with pytest.raises(ValueError) as outside:
        load_part(str(secret), folders=[tmp_path / "parts"])
    assert "outside the part folders" in str(outside.value)
    assert "SECRET" not in str(outside.value)
    with pytest.raises(ValueError) as inside:  # inside the folder: parsed, errors located
        load_part(str(secret), folders=[tmp_path])
    assert "line 2 column" in str(inside.value) and "SECRET" not in str(inside.value)
    good = tmp_path / "tri.json"
    good.write_text('{"polygons": [[[0, 0], [0.001, 0], [0, 0.001]]]}')
    assert load_part(str(good), folders=[tmp_path]).n_vertices == 3
    assert load_part("chip_4x2mm", folders=[tmp_path]).name == "chip_4x2mm"  # library


def test_compiled_commands_are_finite_or_refused():
    s = _sample()
    s["device"] = "microcilia"
    s["steps"][0]["field"] = {"type": "squeeze", "angle": 0.0, "through": [1e308, -1e308],
                              "magnitude": 1e308}
    strategy = Strategy.loads(json.dumps(s))
    try:
        compiled = execution.CompiledStrategy(strategy, load_device("microcilia"))
    except (ValueError, NotRealisableError):
        return
    import numpy as np

    assert all(np.all(np.isfinite(c.command)) for kind, c in compiled.steps if kind == "static")
