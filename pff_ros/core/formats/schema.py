"""The published JSON Schema of strategies and part files (``msg_docs/strategy.schema.json``)
and its validators (draft 2020-12).  Errors become one-line ValueErrors that start with the
JSON path of the defect, e.g. ``steps[0].field.magnitud: unknown key``.

A document is first checked by jsonschema-rs (compiled, about 300 times faster: 0.07 ms
against 12-23 ms for a batch strategy); only one it finds invalid goes through jsonschema,
whose error tree names the defect.  jsonschema then descends only into the members and
items that jsonschema-rs finds invalid (:func:`describing_validator`): the others would
add no error, so the errors, and the message chosen from them, are the same.  The two
validators agree on every document the untrusted-input test makes, and so do the
messages (``test/test_untrusted_input.py`` checks both)."""

from __future__ import annotations

import json
from functools import lru_cache

from .resources import schema_path


@lru_cache(maxsize=1)
def _schema():
    with open(schema_path(), encoding="utf-8") as fh:
        return json.load(fh)


@lru_cache(maxsize=8)
def validator(ref=None):
    """A validator of the whole strategy, or of one definition (``ref``: ``"part"``,
    ``"field"``)."""
    from jsonschema import Draft202012Validator

    schema = _schema()
    if ref is not None:
        schema = {"$ref": f"#/$defs/{ref}", "$defs": schema["$defs"]}
    return Draft202012Validator(schema)


@lru_cache(maxsize=8)
def fast_validator(ref=None):
    """The same schema compiled by jsonschema-rs: a yes/no answer only (``is_valid``);
    None where jsonschema-rs is not installed (it has no rosdep key), and jsonschema
    checks every document."""
    try:
        import jsonschema_rs
    except ImportError:
        return None

    schema = _schema()
    if ref is not None:
        schema = {"$ref": f"#/$defs/{ref}", "$defs": schema["$defs"]}
    return jsonschema_rs.validator_for(schema)


_COMPILED = {}  # id(sub-schema) -> (the sub-schema, kept alive; jsonschema-rs for it)


def _fast_valid(subschema, instance):
    """Is ``instance`` valid against ``subschema`` (a part of the published schema, its
    ``$ref``s into ``$defs``) by jsonschema-rs?  False when in doubt."""
    if not isinstance(subschema, dict):
        return False
    hit = _COMPILED.get(id(subschema))
    if hit is None:
        import jsonschema_rs

        compiled = jsonschema_rs.validator_for({**subschema, "$defs": _schema()["$defs"]})
        hit = _COMPILED[id(subschema)] = (subschema, compiled)
    try:
        return hit[1].is_valid(instance)
    except (ValueError, TypeError, OverflowError):
        return False


def _properties(validator, properties, instance, schema):
    """jsonschema's ``properties``, descending only into members jsonschema-rs refuses."""
    if not validator.is_type(instance, "object"):
        return
    for name, subschema in properties.items():
        if name in instance and not _fast_valid(subschema, instance[name]):
            yield from validator.descend(instance[name], subschema, path=name,
                                         schema_path=name)


def _items(validator, items, instance, schema):
    """jsonschema's ``items``, descending only into items jsonschema-rs refuses."""
    from jsonschema import Draft202012Validator

    if (not validator.is_type(instance, "array") or "prefixItems" in schema
            or not isinstance(items, dict)):
        yield from Draft202012Validator.VALIDATORS["items"](validator, items, instance, schema)
        return
    for index, item in enumerate(instance):
        if not _fast_valid(items, item):
            yield from validator.descend(instance=item, schema=items, path=index)


@lru_cache(maxsize=8)
def describing_validator(ref=None):
    """The validator whose errors name a defect: jsonschema, skipping what jsonschema-rs
    finds valid (:func:`_properties`, :func:`_items`); plain jsonschema without
    jsonschema-rs."""
    if fast_validator(ref) is None:
        return validator(ref)
    from jsonschema import Draft202012Validator, validators

    cls = validators.extend(Draft202012Validator, {"properties": _properties, "items": _items})
    schema = _schema()
    if ref is not None:
        schema = {"$ref": f"#/$defs/{ref}", "$defs": schema["$defs"]}
    return cls(schema)


def _path(root, parts):
    out = root
    for p in parts:
        out += f"[{p}]" if isinstance(p, int) else (f".{p}" if out else str(p))
    return out


_TYPES = {"object": "an object", "array": "a list", "number": "a number",
          "integer": "a whole number", "string": "a string", "null": "null"}


def _describe(error, root):
    path = _path(root, error.absolute_path) or "strategy"
    kind, value, inst = error.validator, error.validator_value, error.instance
    if kind == "additionalProperties":
        allowed = sorted(error.schema.get("properties", {}))
        extra = sorted(set(inst) - set(allowed))[0]
        return f"{path}.{extra}: unknown key (allowed: {', '.join(allowed)})"
    if kind == "required":
        missing = [k for k in value if k not in inst][0]
        return f"{path}.{missing}: missing"
    if kind == "type":
        want = value if isinstance(value, list) else [value]
        return (f"{path}: expected {' or '.join(_TYPES.get(w, w) for w in want)}, got "
                f"{type(inst).__name__}")
    if kind == "enum" and str(path).endswith(".type"):
        return f"{path}: unknown field type {inst!r} (known: {', '.join(value)})"
    if kind == "enum":
        return f"{path}: {inst!r} is not one of {', '.join(map(str, value))}"
    if kind == "const":
        return f"{path}: expected {value!r}, got {inst!r}"
    if kind in ("minItems", "maxItems"):
        return _describe_length(error, path)
    if kind == "exclusiveMinimum":
        return f"{path}: must be > {value:g}, got {inst!r}"
    if kind in ("minimum", "maximum"):
        return f"{path}: must be {'>=' if kind == 'minimum' else '<='} {value:g}, got {inst!r}"
    if kind in ("anyOf", "oneOf"):
        text = _describe_alternatives(error, root, path)
        if text:
            return text
    if kind == "not":
        return f"{path}: must be nonzero"
    return f"{path}: {error.message}"


def _describe_length(error, path):
    """A list of the wrong length: exactly N, at most, at least, or non-empty."""
    kind, value, inst = error.validator, error.validator_value, error.instance
    lo, hi = error.schema.get("minItems"), error.schema.get("maxItems")
    items = error.schema.get("items", {})
    noun = ("numbers" if items.get("type") == "number"
            else "[x, y] points" if items.get("$ref") == "#/$defs/point" else "items")
    if lo == hi:
        return f"{path}: expected a list of {lo} {noun}, got {len(inst)}"
    if kind == "maxItems":
        return f"{path}: {len(inst)} items, more than the {value} allowed"
    if value == 1:
        return f"{path}: expected a non-empty list"
    return f"{path}: expected a list of at least {value} {noun}, got {len(inst)}"


def _describe_alternatives(error, root, path):
    """No alternative matched: what the schema says was expected, or (an object or
    null) why the object failed; None when neither applies."""
    what = error.schema.get("description")
    if what:
        return f"{path}: expected {what}"
    options = [o.get("type") for o in error.validator_value]
    if "null" not in options:
        return None
    inst = error.instance
    if inst is not None and isinstance(inst, dict):  # the object branch failed
        from jsonschema.exceptions import best_match

        null = options.index("null")
        sub = best_match(e for e in error.context if e.relative_schema_path[0] != null)
        if sub is not None:
            return _describe(sub, root)
    return f"{path}: expected an object or null, got {type(inst).__name__}"


def check(obj, ref=None, root=""):
    """Validate ``obj`` against the schema (or its definition ``ref``); ValueError with
    the JSON path (prefixed by ``root``) and the defect, in one line."""
    from jsonschema.exceptions import best_match

    fast = fast_validator(ref)
    try:
        if fast is not None and fast.is_valid(obj):
            return
    except (ValueError, TypeError, OverflowError):  # not JSON data: jsonschema says why
        pass
    error = best_match(describing_validator(ref).iter_errors(obj))
    if error is None:
        return
    # inside a described alternative (a polygon: a ring or a list of rings), say what
    # was expected there rather than where the deepest alternative failed
    up = error
    while up.parent is not None:
        up = up.parent
        if up.validator in ("anyOf", "oneOf") and up.schema.get("description"):
            error = up
    raise ValueError(_describe(error, root))
