"""The tree passes ruff (pyflakes, pycodestyle at 99 columns, import order, complexity at
most 15; ruff.toml)."""

import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_ruff_check_passes():
    ruff = shutil.which("ruff") or str(Path(sys.executable).with_name("ruff"))
    out = subprocess.run(
        [ruff, "check", "--no-cache", "--output-format", "concise", str(ROOT)],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=120,
    )
    assert out.returncode == 0, out.stdout + out.stderr


def device_branches(root=ROOT / "pff_ros"):
    """``(file, line, expression)`` wherever code outside ``core/devices`` reads a
    device's ``kind`` or ``control`` (an expression ending in ``device`` or ``dev``)."""
    import ast

    found = []
    for path in sorted(root.rglob("*.py")):
        if "devices" in path.relative_to(root).parts[:2]:
            continue
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for node in ast.walk(tree):
            if isinstance(node, ast.Attribute) and node.attr in ("kind", "control"):
                owner = ast.unparse(node.value)
                if owner.split(".")[-1] in ("device", "dev"):
                    found.append((path.relative_to(root).as_posix(), node.lineno,
                                  ast.unparse(node)))
    return found


def test_no_code_outside_the_devices_package_asks_a_device_its_kind_or_control(tmp_path):
    assert device_branches() == []
    # the check sees such a branch where one is written
    (tmp_path / "core").mkdir()
    (tmp_path / "core" / "m.py").write_text("def f(ctx):\n    return ctx.device.kind == 'x'\n")
    (tmp_path / "core" / "devices").mkdir()
    (tmp_path / "core" / "devices" / "ok.py").write_text("def g(dev):\n    return dev.kind\n")
    assert device_branches(tmp_path) == [("core/m.py", 2, "ctx.device.kind")]


def long_functions(roots=("pff_ros", "benchmarks", "scripts", "launch"), limit=80):
    """``(file, function, lines)`` of every function longer than ``limit`` lines
    (docstring included) outside the tests."""
    import ast

    found = []
    for name in roots:
        for path in sorted((ROOT / name).rglob("*.py")):
            for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
                if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                    n = node.end_lineno - node.lineno + 1
                    if n > limit:
                        found.append((path.relative_to(ROOT).as_posix(), node.name, n))
    return found


def test_no_function_outside_the_tests_is_over_80_lines():
    assert long_functions() == []
    assert long_functions(limit=20), "the check finds functions over a lower limit"


def import_cycles(package=ROOT / "pff_ros"):
    """Groups of modules of ``package`` that import each other, directly or through
    others (module-level and function-level imports alike): strongly connected
    components of the import graph with more than one module."""
    import ast

    modules = {}
    for path in package.rglob("*.py"):
        parts = list(path.relative_to(package.parent).with_suffix("").parts)
        modules[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    graph = {name: set() for name in modules}
    for name, path in modules.items():
        base = name.split(".") if path.name == "__init__.py" else name.split(".")[:-1]
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.ImportFrom):
                head = base[:len(base) - node.level + 1] if node.level else []
                target = ".".join(head + ([node.module] if node.module else []))
                names = [target] + [f"{target}.{a.name}" for a in node.names]
            elif isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            else:
                continue
            graph[name].update(n for n in names if n in modules and n != name)
    # Tarjan's strongly connected components
    index, low, stack, on, out = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            group = set()
            while not group or v not in group:
                group.add(stack.pop())
            on.difference_update(group)
            if len(group) > 1:
                out.append(sorted(group))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def planted_package(pkg, modules):
    """A package at ``pkg`` with an empty ``__init__`` and ``modules`` (file name ->
    source): what a lint test plants to show that its check sees a fault."""
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    for name, source in modules.items():
        (pkg / name).write_text(source)
    return pkg


def test_the_import_graph_has_no_circles(tmp_path):
    assert import_cycles() == []
    # the check sees a circle through a function-level import
    pkg = planted_package(tmp_path / "demo", {
        "a.py": "from .b import x\n",
        "b.py": "x = 1\n\n\ndef f():\n    from .a import x\n    return x\n",
    })
    assert import_cycles(pkg) == [["demo.a", "demo.b"]]


def test_core_messages_name_concepts_not_command_line_flags():
    """The core's refusals reach planner-node and library users too: none names a
    ``--flag`` of the pff command line."""
    import re

    flag = re.compile(r"""["'][^"'\n]*\s--[a-z][a-z-]+""")
    core = sorted((ROOT / "pff_ros" / "core").rglob("*.py"))
    found = [f"{p.relative_to(ROOT)}:{i}" for p in core
             for i, line in enumerate(p.read_text(encoding="utf-8").splitlines(), 1)
             if flag.search(line) and not line.lstrip().startswith(("#", '"""'))
             and "``pff " not in line]
    assert found == []
    assert flag.search('raise ValueError(f"Use --family grammar")')


def test_the_core_exports_its_public_api_and_says_what_it_needs():
    import importlib

    import pff_ros.core as core

    for name in core.__all__:
        module = importlib.import_module(f"pff_ros.core.{core._EXPORTS[name]}")
        assert getattr(core, name) is getattr(module, name), name
    # what it imports from outside the standard library is what its docstring names
    import ast
    import sys

    named = {"numpy": "numpy", "shapely": "shapely", "scipy": "scipy", "yaml": "PyYAML",
             "jsonschema": "jsonschema", "jsonschema_rs": "jsonschema-rs", "pymunk": "pymunk",
             "dask": "Dask",
             "distributed": "Dask", "ament_index_python": "ament", "numba": "numba"}
    used = set()
    for path in (ROOT / "pff_ros" / "core").rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Import):
                used.update(a.name.split(".")[0] for a in node.names)
            elif isinstance(node, ast.ImportFrom) and not node.level:
                used.add(node.module.split(".")[0])
    third_party = used - set(sys.stdlib_module_names) - {"pff_ros", "__future__"}
    assert third_party <= set(named), third_party - set(named)
    for need in {named[m] for m in third_party} - {"ament"}:
        assert need in core.__doc__, need
    assert "rclpy" in core.__doc__ and "matplotlib" in core.__doc__  # "never ..."


def test_the_examples_in_the_core_docstrings_run():
    import doctest
    import importlib

    attempted = 0
    for path in sorted((ROOT / "pff_ros" / "core").rglob("*.py")):
        parts = path.relative_to(ROOT).with_suffix("").parts
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        result = doctest.testmod(importlib.import_module(name))
        assert result.failed == 0, name
        attempted += result.attempted
    assert attempted >= 5  # the examples of the core, the registry and Field.lift


def layer_violations(core=ROOT / "pff_ros" / "core"):
    """Imports from one subpackage of the core into another that is not above it in the
    layer order the core's docstring lists (``- :mod:`.name```, top first): each layer
    builds only on the ones before it, so the folders read as the architecture."""
    from pff_ros.layout import core_layout

    order, _, _, found = core_layout(core)
    return order, found


def test_each_layer_of_the_core_imports_only_the_layers_above_it(tmp_path):
    order, found = layer_violations()
    assert found == []
    subpackages = sorted(p.parent.name for p in (ROOT / "pff_ros" / "core").glob("*/__init__.py"))
    assert sorted(order) == subpackages  # every subpackage has its place in the order
    # the check sees an import of a lower layer
    core = tmp_path / "core"
    for name in ("geometry", "run"):
        (core / name).mkdir(parents=True)
        (core / name / "__init__.py").write_text("")
    (core / "__init__.py").write_text('"""\n- :mod:`.geometry`: a\n- :mod:`.run`: b\n"""\n')
    (core / "geometry" / "part.py").write_text("from ..run.strategy import Strategy\n")
    assert layer_violations(core) == (["geometry", "run"], ["geometry/part.py:1 imports run"])


def test_every_module_of_the_package_imports():
    """A name imported from a module that no longer defines it fails here, in the fast
    tests, not first in a node process."""
    import importlib

    names = []
    for path in sorted((ROOT / "pff_ros").rglob("*.py")):
        parts = path.relative_to(ROOT).with_suffix("").parts
        if parts[-1] == "__main__":  # runs the command line
            continue
        names.append(".".join(parts[:-1] if parts[-1] == "__init__" else parts))
    for name in names:
        importlib.import_module(name)
    assert "pff_ros.nodes.bringup" in names and len(names) > 60


def stepping_outside_the_engine(package=ROOT / "pff_ros"):
    """Calls that step parts through time (a contact world's tick, worlds together, a
    duty cycle's frames) outside the run engine and the physics below it: every run of a
    strategy, and the simulated array's live ticks, go through ``core/run/engine.py``."""
    import ast

    stepping = {"advance", "advance_together", "run_frames"}
    allowed = {"core/run/engine.py", "core/physics/contact.py", "core/devices/duty.py"}
    found = []
    for path in sorted(package.rglob("*.py")):
        rel = path.relative_to(package).as_posix()
        if rel in allowed:
            continue
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Call):
                f = node.func
                name = f.attr if isinstance(f, ast.Attribute) else getattr(f, "id", None)
                if name in stepping:
                    found.append(f"{rel}:{node.lineno} {name}")
    return found


def test_one_module_runs_strategies(tmp_path):
    assert stepping_outside_the_engine() == []
    (tmp_path / "loop.py").write_text("def f(world, g):\n    world.advance(g, 0.1)\n")
    assert stepping_outside_the_engine(tmp_path) == ["loop.py:2 advance"]


def undocumented_public_api(api=None):
    """Names the core exports whose docstring lacks the numpydoc sections of its kind:
    a function's ``Parameters`` and ``Returns``; a class's ``Parameters`` or
    ``Attributes`` (or ``See Also`` to the class that documents them); an exception
    only needs its one line."""
    import inspect

    import pff_ros.core as core

    if api is None:
        api = {name: getattr(core, name) for name in core.__all__}
    missing = []
    for name, obj in api.items():
        doc = inspect.getdoc(obj) or ""
        if not doc.strip():
            missing.append(f"{name}: no docstring")
        elif inspect.isclass(obj) and not issubclass(obj, Exception):
            if not any(f"{h}\n{'-' * len(h)}" in doc for h in ("Parameters", "Attributes",
                                                                "See Also")):
                missing.append(f"{name}: no Parameters/Attributes")
        elif inspect.isfunction(obj):
            for h in ("Parameters", "Returns"):
                if f"{h}\n{'-' * len(h)}" not in doc:
                    missing.append(f"{name}: no {h}")
    return missing


def test_the_public_core_api_is_documented_in_numpydoc_style():
    assert undocumented_public_api() == []

    def area(part):
        """The part's area (m^2)."""

    class Tool:
        """A tool."""

    assert undocumented_public_api({"area": area, "Tool": Tool}) == [
        "area: no Parameters", "area: no Returns", "Tool: no Parameters/Attributes"]


def broken_doc_references(package=ROOT / "pff_ros", docs=None):
    """Sphinx-style references in the package's docstrings and in the docs that name a
    module, function or class that does not exist: ``:mod:`.name``` relative to the
    module's package, and dotted ``pff_ros.core.x.y`` paths anywhere (text inside
    double backquotes is an example, not a reference)."""
    import importlib
    import re

    def resolves(dotted):
        parts = dotted.split(".")
        for k in range(len(parts), 0, -1):
            try:
                obj = importlib.import_module(".".join(parts[:k]))
            except ImportError:
                continue
            for name in parts[k:]:
                if not hasattr(obj, name):
                    return False
                obj = getattr(obj, name)
            return True
        return False

    if docs is None:
        docs = [ROOT / "README.md", *sorted((ROOT / "msg_docs").glob("*.md"))]
    found = []
    for path in [*sorted(package.rglob("*.py")), *docs]:
        text = re.sub(r"``.*?``", "", path.read_text(encoding="utf-8"), flags=re.S)
        for ref in set(re.findall(r"pff_ros\.core(?:\.\w+)+", text)):
            if not resolves(ref):
                found.append(f"{path.name}: {ref}")
        if path.suffix != ".py":
            continue
        parts = path.relative_to(package.parent).with_suffix("").parts
        module = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        pkg = module if path.name == "__init__.py" else module.rsplit(".", 1)[0]
        for dots, name in re.findall(r":(?:mod|func|class|meth):`(\.+)(\w+)", text):
            base = pkg.split(".")[:len(pkg.split(".")) - (len(dots) - 1)]
            if not (resolves(".".join(base + [name])) or resolves(f"{module}.{name}")):
                found.append(f"{path.name}: {dots}{name}")
    return sorted(found)


def test_the_docs_name_modules_and_functions_that_exist(tmp_path, monkeypatch):
    assert broken_doc_references() == []
    # the check sees a relative reference to a module that is not there, and a dotted
    # path to a function that is not there, but not an example in double backquotes
    pkg = planted_package(tmp_path / "demo_refs", {
        "a.py": '"""Uses :mod:`.b` and :mod:`.c`; ``:mod:`.example```."""\n',
        "b.py": "",
    })
    doc = tmp_path / "doc.md"
    doc.write_text("See `pff_ros.core.run.engine.run_contacts` and "
                   "`pff_ros.core.run.engine.run_nothing`.\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    assert broken_doc_references(pkg, [doc]) == [
        "a.py: .c", "doc.md: pff_ros.core.run.engine.run_nothing"]
