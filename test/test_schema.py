"""The published JSON Schema (msg_docs/strategy.schema.json), checked with jsonschema
itself (an independent validator): every strategy the planner produces is valid, each
malformed example in msg_docs is rejected, and pff_ros refuses the same files."""

import json
import re
from pathlib import Path

import jsonschema
import pytest

from pff_ros.core.fields.fields import Field
from pff_ros.core.geometry.library import load_part
from pff_ros.core.planning.planner import PlanOptions, plan
from pff_ros.core.run.strategy import Strategy

DOCS = Path(__file__).resolve().parents[1] / "msg_docs"
SCHEMA = json.loads((DOCS / "strategy.schema.json").read_text())
VALIDATOR = jsonschema.Draft202012Validator(SCHEMA)


def test_the_schema_is_a_valid_draft_2020_12_schema():
    jsonschema.Draft202012Validator.check_schema(SCHEMA)


@pytest.mark.slow
@pytest.mark.parametrize(
    "part, device, family",
    [
        ("chip_4x2mm", "microcilia", "auto"),
        ("l_shape", "ideal", "radial"),
        ("l_shape", "ideal", "elliptic"),
        ("rect_3x1", "m_chip_gen1", "auto"),  # predicted.free, metadata.reachable
        ("chip_4x2mm", "microcilia", "batch"),  # tiled fields
    ],
)
def test_every_planned_strategy_is_valid(part, device, family):
    s = plan(load_part(part), device=device, family=family, options=PlanOptions(trials=20))
    obj = json.loads(s.strategy.dumps())
    errors = list(VALIDATOR.iter_errors(obj))
    assert not errors, [e.message for e in errors]


def _malformed_examples():
    text = (DOCS / "strategy.md").read_text()
    return re.findall(r"```json malformed\n(.*?)\n```", text, flags=re.S)


def test_the_docs_hold_malformed_examples():
    assert len(_malformed_examples()) >= 7


@pytest.mark.parametrize("example", _malformed_examples())
def test_each_malformed_example_is_rejected_by_the_schema_and_by_pff_ros(example):
    obj = json.loads(example)
    assert not VALIDATOR.is_valid(obj)
    with pytest.raises(ValueError):
        Strategy.loads(example)


def test_part_files_are_checked_against_the_part_definition(tmp_path):
    part_validator = jsonschema.Draft202012Validator(
        {"$ref": "#/$defs/part", "$defs": SCHEMA["$defs"]})
    good = {"polygons": [[[0, 0], [0.002, 0], [0, 0.002]]], "name": "tri"}
    bad = {"polygons": [[[0, 0], [0.002, 0], [0, 0.002]]], "holes": []}
    assert part_validator.is_valid(good) and not part_validator.is_valid(bad)
    f = tmp_path / "bad.json"
    f.write_text(json.dumps(bad))
    with pytest.raises(ValueError, match="bad.json.holes: unknown key"):
        load_part(str(f))


def test_the_schema_bounds_are_the_ones_the_code_enforces():
    from pff_ros.core.run.strategy import MAX_STEP_DURATION, MAX_STEPS

    assert SCHEMA["properties"]["steps"]["maxItems"] == MAX_STEPS
    assert SCHEMA["$defs"]["step"]["properties"]["duration"]["maximum"] == MAX_STEP_DURATION
    # every field type pff_ros.core.fields.fields and .layouts name (their classes are what a
    # strategy holds; abstract helpers name none), and no other, is in the schema
    import pff_ros.core.fields.layouts  # noqa: F401 - its classes must be subclasses by now

    def leaves(cls):
        return {c for sub in cls.__subclasses__() for c in {sub} | leaves(sub)}

    modules = ("pff_ros.core.fields.fields", "pff_ros.core.fields.layouts")
    names = {c.type_name for c in leaves(Field)
             if c.__module__ in modules and "type_name" in vars(c)}
    assert set(SCHEMA["$defs"]["field"]["properties"]["type"]["enum"]) == names
