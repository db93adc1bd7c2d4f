"""Fields from their JSON form (``#/$defs/field`` of ``msg_docs/strategy.schema.json``):
every field type, validated, with errors that name the JSON path."""

from __future__ import annotations

from ..formats.jsonpath import number, vector
from ..formats.jsonpath import points as json_points
from .fields import (
    CoarseRadial,
    Constant,
    Elliptic,
    Field,
    LinearRadial,
    Morph,
    Nodal,
    Radial,
    Scaled,
    Skewed,
    Squeeze,
    Sum,
)
from .layouts import Tiled, Zoned


def field_from_json(obj, path="field", validated=False) -> Field:
    """Parse a field object of the ``pff_ros/strategy/1`` schema.

    The structure (type, keys, shapes) is checked against the published JSON Schema
    (``#/$defs/field`` of ``msg_docs/strategy.schema.json``) unless the caller
    ``validated`` it already; numbers are then checked for finiteness.

    Parameters
    ----------
    obj : dict
        The field's JSON object.
    path : str
        Its JSON path, for messages.
    validated : bool
        The caller checked it against the schema already.

    Returns
    -------
    Field

    Raises
    ------
    ValueError
        Unknown type, missing or unknown key, wrong shape or non-finite number; the
        message starts with the JSON path (e.g. ``steps[2].field.terms[0].angle``).
    """
    if not validated:
        from ..formats.schema import check

        check(obj, "field", path)
    return _READERS.get(obj["type"], _morph)(obj, _JsonPath(path))


class _JsonPath:
    """Where a field object sits in a document: ``at(key)`` names a key of it, and
    ``sub(obj, key)`` reads a field nested under that key (already validated)."""

    def __init__(self, path):
        self.path = path

    def at(self, key):
        return f"{self.path}.{key}"

    def sub(self, obj, key):
        return field_from_json(obj, self.at(key), validated=True)


def _squeeze(o, p):
    return Squeeze(number(o["angle"], p.at("angle")), vector(o["through"], p.at("through")),
                   number(o["magnitude"], p.at("magnitude")))


def _skewed(o, p):
    eps = number(o["epsilon"], p.at("epsilon"))
    return Skewed(number(o["angle"], p.at("angle")), vector(o["through"], p.at("through")), eps,
                  number(o["magnitude"], p.at("magnitude")))


def _elliptic(o, p):
    return Elliptic(vector(o["center"], p.at("center")), vector(o["gains"], p.at("gains")),
                    number(o["angle"], p.at("angle")))


def _tiled(o, p):
    return Tiled(p.sub(o["field"], "field"), vector(o["origin"], p.at("origin")),
                 vector(o["cell"], p.at("cell")), o["shape"])


def _zoned(o, p):
    zones, edges = o["fields"], o["edges"]
    if len(edges) != len(zones) + 1:
        raise ValueError(
            f"{p.at('edges')}: expected {len(zones) + 1} numbers (one more than the fields)"
        )
    y_range = vector(o["y_range"], p.at("y_range"))
    return Zoned(
        [number(e, f"{p.path}.edges[{i}]") for i, e in enumerate(edges)],
        [p.sub(f, f"fields[{i}]") for i, f in enumerate(zones)],
        y_range[0],
        y_range[1],
    )


def _morph(o, p):
    return Morph(p.sub(o["from"], "from"), p.sub(o["to"], "to"))


def _centred(cls, key):
    """A reader of ``{center, <key>}`` fields (radial, coarse radial, linear radial)."""
    return lambda o, p: cls(vector(o["center"], p.at("center")), number(o[key], p.at(key)))


_READERS = {
    "constant": lambda o, p: Constant(vector(o["force"], p.at("force"))),
    "squeeze": _squeeze,
    "skewed": _skewed,
    "radial": _centred(Radial, "magnitude"),
    "coarse_radial": _centred(CoarseRadial, "magnitude"),
    "linear_radial": _centred(LinearRadial, "gain"),
    "elliptic": _elliptic,
    "nodal": lambda o, p: Nodal(json_points(o["curve"], p.at("curve")),
                                number(o["magnitude"], p.at("magnitude"))),
    "sum": lambda o, p: Sum([p.sub(t, f"terms[{i}]") for i, t in enumerate(o["terms"])]),
    "scaled": lambda o, p: Scaled(number(o["factor"], p.at("factor")), p.sub(o["field"], "field")),
    "tiled": _tiled,
    "zoned": _zoned,
    "morph": _morph,
}
