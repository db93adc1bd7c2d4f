"""msg_docs/nodes.md documents every parameter each node declares, with its type and
default (the tables are kept by hand: this is what keeps them exact)."""

import re
from pathlib import Path

from rclpy.parameter import Parameter

from pff_ros.nodes.parameters import (
    array_parameters,
    field_compiler_parameters,
    planner_parameters,
)

DOC = (Path(__file__).resolve().parents[1] / "msg_docs" / "nodes.md").read_text(encoding="utf-8")
TYPES = {bool: "bool", int: "int", float: "double", str: "string",
         Parameter.Type.STRING_ARRAY: "string[]", Parameter.Type.DOUBLE_ARRAY: "double[]",
         Parameter.Type.INTEGER_ARRAY: "int[]"}


def documented(node):
    """``name -> (type, default)`` from the node's section of nodes.md."""
    section = DOC.split(f"## {node} ")[1].split("\n## ")[0]
    rows = re.findall(r"^\| `([\w.]+)` \| ([\w\[\]]+) \| ([^|]+?) \|", section, flags=re.M)
    return {name: (kind, default.strip("` ")) for name, kind, default in rows}


def declared(table):
    out = {}
    for name, value, _ in table:
        if isinstance(value, Parameter.Type):
            out[name] = (TYPES[value], "unset")
        else:
            text = str(value).lower() if isinstance(value, bool) else str(value)
            out[name] = (TYPES[type(value)], text)
    return out


def test_every_declared_parameter_is_documented_with_its_type_and_default():
    for node, table in (("pff_planner", planner_parameters()),
                        ("pff_field_compiler", field_compiler_parameters()),
                        ("pff_array", array_parameters())):
        assert declared(table) == documented(node), node


def test_the_check_sees_a_parameter_the_docs_miss():
    table = planner_parameters() + [("plan.secret", 1, None)]
    assert declared(table) != documented("pff_planner")
