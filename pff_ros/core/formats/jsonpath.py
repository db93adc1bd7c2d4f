"""Small helpers that read JSON values (from JSON or YAML text that anyone could have
written) and name the JSON path of anything wrong."""

from __future__ import annotations

import json
import math

import yaml


def require(obj, key, path):
    """``obj[key]``, or a ValueError naming ``path.key`` when it is missing."""
    if not isinstance(obj, dict):
        raise ValueError(f"{path}: expected an object, got {type(obj).__name__}")
    if key not in obj:
        raise ValueError(f"{path}.{key}: missing")
    return obj[key]


def number(value, path, positive=False, nonnegative=False):
    """A finite float, or a ValueError naming ``path``."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError(f"{path}: expected a number, got {type(value).__name__}")
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f"{path}: not finite ({value})")
    if positive and not value > 0:
        raise ValueError(f"{path}: must be > 0, got {value}")
    if nonnegative and value < 0:
        raise ValueError(f"{path}: must be >= 0, got {value}")
    return value


def vector(value, path, size=2):
    """A list of ``size`` finite floats."""
    if not isinstance(value, (list, tuple)) or len(value) != size:
        raise ValueError(f"{path}: expected a list of {size} numbers")
    return [number(v, f"{path}[{i}]") for i, v in enumerate(value)]


def points(value, path, minimum=2):
    """A list of ``[x, y]`` points (at least ``minimum``)."""
    if not isinstance(value, (list, tuple)) or len(value) < minimum:
        raise ValueError(f"{path}: expected a list of at least {minimum} [x, y] points")
    return [vector(p, f"{path}[{i}]") for i, p in enumerate(value)]


def check_keys(obj, allowed, path):
    """Reject keys outside ``allowed`` (typos should not pass silently)."""
    if not isinstance(obj, dict):
        raise ValueError(f"{path}: expected an object, got {type(obj).__name__}")
    extra = sorted(set(obj) - set(allowed))
    if extra:
        raise ValueError(f"{path}.{extra[0]}: unknown key (allowed: {', '.join(sorted(allowed))})")


# ---------------------------------------------------------------- untrusted text
#: Largest JSON text read from a message or a file (bytes of UTF-8).
MAX_JSON_BYTES = 2_000_000
#: Deepest nesting of arrays and objects (a strategy needs about 10).
MAX_JSON_DEPTH = 40
#: Longest integer literal (digits); longer ones are refused before conversion.
MAX_INT_DIGITS = 20


def _bounded_int(text):
    if len(text.lstrip("-")) > MAX_INT_DIGITS:
        digits = len(text.lstrip("-"))
        raise ValueError(f"an integer with {digits} digits (at most {MAX_INT_DIGITS})")
    return int(text)


def _no_constant(text):
    raise ValueError(f"{text} is not a JSON number")


def nesting_depth(obj):
    """Nesting depth of lists and dicts in ``obj`` (0 for a scalar), without recursion."""
    deepest, stack = 0, [(obj, 1)]
    while stack:
        node, depth = stack.pop()
        if isinstance(node, dict):
            node = node.values()
        elif not isinstance(node, list):
            continue
        deepest = max(deepest, depth)
        stack.extend((v, depth + 1) for v in node if isinstance(v, (list, dict)))
    return deepest


def loads_untrusted(text, what, max_bytes=MAX_JSON_BYTES, max_depth=MAX_JSON_DEPTH):
    """Parse JSON from a message or file that anyone could have written.

    Refuses, with a ValueError that starts with ``what``: a text of more than
    ``max_bytes``, nesting deeper than ``max_depth``, integer literals of more than
    ``MAX_INT_DIGITS`` digits, ``NaN``/``Infinity`` literals and invalid JSON (with line
    and column).  Types inside are the caller's to check (see :func:`require`,
    :func:`number`)."""
    if isinstance(text, (bytes, bytearray)):
        try:
            text = bytes(text).decode("utf-8")
        except UnicodeDecodeError as exc:
            raise ValueError(f"{what}: not UTF-8 ({exc.reason} at byte {exc.start})") from None
    if not isinstance(text, str):
        raise ValueError(f"{what}: expected JSON text, got {type(text).__name__}")
    if len(text) > max_bytes:
        raise ValueError(f"{what}: {len(text)} characters, more than the {max_bytes} allowed")
    try:
        obj = json.loads(text, parse_int=_bounded_int, parse_constant=_no_constant)
    except json.JSONDecodeError as exc:
        raise ValueError(
            f"{what}: invalid JSON at line {exc.lineno} column {exc.colno}: {exc.msg}"
        ) from None
    except RecursionError:
        raise ValueError(f"{what}: nested deeper than {max_depth} levels") from None
    except ValueError as exc:  # from the hooks above
        raise ValueError(f"{what}: {exc}") from None
    if nesting_depth(obj) > max_depth:
        raise ValueError(f"{what}: nested deeper than {max_depth} levels")
    return obj


def parse_error(exc):
    """Where a JSON or YAML text is malformed (line, column, problem), never its content."""
    if isinstance(exc, json.JSONDecodeError):
        return f"line {exc.lineno} column {exc.colno}: {exc.msg}"
    mark = getattr(exc, "problem_mark", None)
    problem = getattr(exc, "problem", None) or "malformed YAML"
    if mark is not None:
        return f"line {mark.line + 1} column {mark.column + 1}: {problem}"
    return str(problem)


class _PlainYamlLoader(yaml.SafeLoader):
    """PyYAML's safe loader without anchors and aliases: an alias makes a document a graph
    that a walk expands exponentially (an "alias bomb" of 500 bytes holds 10^9 nodes), and
    none of our files needs one.  Refused where the parser meets the first."""

    def compose_node(self, parent, index):
        event = self.peek_event()
        if isinstance(event, yaml.AliasEvent) or getattr(event, "anchor", None) is not None:
            raise yaml.composer.ComposerError(
                None, None, "YAML anchors and aliases (& and *) are not allowed",
                event.start_mark)
        return super().compose_node(parent, index)


def load_yaml(text, what):
    """Parse YAML text (a str or an open text file) as untrusted input: anchors and
    aliases are refused, and so is nesting deeper than :data:`MAX_JSON_DEPTH`.  ValueError
    starts with ``what`` and names the line and column, never the content."""
    try:
        obj = yaml.load(text, Loader=_PlainYamlLoader)  # noqa: S506 - a safe loader
    except yaml.YAMLError as exc:
        raise ValueError(f"{what}: cannot parse YAML at {parse_error(exc)}") from None
    except RecursionError:
        raise ValueError(f"{what}: nested deeper than {MAX_JSON_DEPTH} levels") from None
    if nesting_depth(obj) > MAX_JSON_DEPTH:
        raise ValueError(f"{what}: nested deeper than {MAX_JSON_DEPTH} levels")
    return obj
