"""The science core's layout, read from its source: its layers (the subpackages of
``pff_ros.core``, in the order its docstring lists them), their modules, and the imports
from one layer into another.  What the layering lint test checks and ``pff plot layers``
draws."""

from __future__ import annotations

import ast
import re
from collections import Counter
from pathlib import Path

CORE = Path(__file__).resolve().parent / "core"


def layer_order(core=CORE):
    """The layers, first (the one every other may import) to last, as the core's
    docstring lists them (``- :mod:`.name```)."""
    doc = ast.get_docstring(ast.parse((core / "__init__.py").read_text(encoding="utf-8")))
    return re.findall(r"^- :mod:`\.(\w+)`", doc or "", flags=re.M)


def layer_descriptions(core=CORE):
    """``{layer: what it holds}``, from the core's docstring."""
    doc = ast.get_docstring(ast.parse((core / "__init__.py").read_text(encoding="utf-8")))
    found = re.findall(r"^- :mod:`\.(\w+)`: (.*(?:\n  .*)*)", doc or "", flags=re.M)
    return {name: " ".join(text.split()) for name, text in found}


def _imported_layer(node):
    """The core layer an import statement names (None: not a layer of the core)."""
    if isinstance(node, ast.ImportFrom) and node.level >= 2 and node.module:
        return node.module.split(".")[0]
    if isinstance(node, ast.ImportFrom) and not node.level and node.module:
        names = node.module.split(".")
        if names[:2] == ["pff_ros", "core"] and len(names) >= 3:
            return names[2]
    return None


def core_layout(core=CORE):
    """``(order, modules, imports, violations)``: the layers in order; ``{layer: [module
    names]}``; ``Counter((from_layer, to_layer))`` of import statements between layers;
    and ``["layer/module.py:line imports layer", ...]`` for every import of a layer that
    is not before the importing one."""
    order = layer_order(core)
    rank = {name: i for i, name in enumerate(order)}
    modules, imports, violations = {}, Counter(), []
    for path in sorted(core.rglob("*.py")):
        rel = path.relative_to(core).parts
        if len(rel) == 1:
            continue
        layer = rel[0]
        if path.stem != "__init__":
            modules.setdefault(layer, []).append(path.stem)
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            target = _imported_layer(node)
            if target is None or target == layer:
                continue
            imports[(layer, target)] += 1
            if rank.get(target, len(order)) >= rank.get(layer, -1):
                violations.append(f"{'/'.join(rel)}:{node.lineno} imports {target}")
    return order, modules, imports, violations
