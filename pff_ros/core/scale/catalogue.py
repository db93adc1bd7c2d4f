"""Plan a catalogue of parts: every part planned and verified independently (on a Dask
cluster when given one), one strategy file per part and a JSON-lines results file
written as each part finishes, so a rerun resumes where the last one stopped."""

from __future__ import annotations

import hashlib
import json
import re
import time
from concurrent.futures import as_completed
from dataclasses import dataclass
from pathlib import Path

from ..formats.jsonpath import load_yaml

#: Name of the results file in the output folder.
RESULTS = "results.jsonl"


@dataclass
class Entry:
    """One part of a catalogue: its name, and how a worker loads it (a library name, a
    file, or a part of a YAML catalogue)."""

    name: str
    spec: str
    catalogue: str | None = None


def catalogue_entries(spec) -> list[Entry]:
    """The parts named by ``spec``: ``library`` (every library part), a folder of part
    files (``*.json``, ``*.yaml``, ``*.yml``), or a YAML catalogue with a ``parts``
    mapping like ``config/parts.yaml``."""
    from ..formats.resources import config_dir

    if spec == "library":
        spec = str(config_dir() / "parts.yaml")
    p = Path(spec)
    if p.is_dir():
        files = sorted(f for f in p.iterdir() if f.suffix.lower() in (".json", ".yaml", ".yml"))
        if not files:
            raise ValueError(f"catalogue {spec}: no part files (*.json, *.yaml) in the folder")
        return [Entry(f.stem, str(f)) for f in files]
    if p.is_file() and p.suffix.lower() in (".yaml", ".yml"):
        data = load_yaml(p.read_text(encoding="utf-8"), f"catalogue {spec}")
        if not isinstance(data, dict) or not isinstance(data.get("parts"), dict):
            raise ValueError(f"catalogue {spec}: expected a mapping with 'parts'")
        return [Entry(str(name), str(name), str(p.resolve())) for name in data["parts"]]
    raise ValueError(
        f"catalogue {spec!r}: not 'library', a folder of part files or a YAML catalogue"
    )


def _load(entry: Entry):
    from ..geometry.library import library_part, load_part

    if entry.catalogue is not None:
        return library_part(entry.spec, entry.catalogue)
    return load_part(entry.spec)


def planning_cost_hint(entry: Entry, device):
    """A sort key, larger for parts that take longer to plan: a part without 2-fold
    symmetry on a device with walls is planned with pushes, sized and verified with
    contacts (several times a squeeze plan's work), then more vertices take longer.
    Workers take the costly parts first, so one does not start the longest part last
    while the other idles (longest processing time first)."""
    from ..devices import load_device
    from ..physics.pushing import has_walls

    try:
        part = _load(entry)
        walls = has_walls(load_device(device))
    except Exception:  # noqa: BLE001 - a part that does not load fails fast anyway
        return (0, 0)
    return (int(walls and part.symmetry_order() % 2 != 0), part.n_vertices)


def plan_entry(entry: Entry, device, family, options):
    """Plan and verify one part (runs on a worker).  Never raises: returns
    ``(result line, strategy JSON or None)``; ``status`` is ``planned``, ``refused``
    (the planner says why) or ``failed`` (anything else, with the error)."""
    from ..planning.planner import PlanningError, PlanOptions, plan

    t0 = time.perf_counter()
    line = {"part": entry.name, "device": device, "family": family}
    try:
        part = _load(entry)
        result = plan(part, device=device, family=family, options=PlanOptions(**options))
    except PlanningError as exc:
        line.update(status="refused", reason=str(exc))
        text = None
    except Exception as exc:  # noqa: BLE001 - one part never loses the others' results
        line.update(status="failed", reason=f"{type(exc).__name__}: {exc}")
        text = None
    else:
        s = result.strategy
        ver = result.verification
        line.update(
            status="planned",
            family=s.family,
            steps=len(s.steps),
            total_duration=s.total_duration,
            verification_rate=None if ver is None else ver.success_rate,
            clearance=s.report.clearance,
            outcome=s.predicted.describe() if s.predicted is not None else None,
        )
        text = s.dumps(indent=1)
    line["planning_time_s"] = time.perf_counter() - t0
    return line, text


def strategy_file(out_dir, name):
    """Where a part's strategy is written: ``<out>/<name>.strategy.json``, the name made
    safe for a file name; a name that had to change gets 8 hex digits of its hash too, so
    that two names never share a file (``a b`` and ``a_b``)."""
    safe = re.sub(r"[^A-Za-z0-9_.-]", "_", name) or "part"
    if safe != name:
        safe += "-" + hashlib.sha256(name.encode("utf-8", "surrogatepass")).hexdigest()[:8]
    return Path(out_dir) / f"{safe}.strategy.json"


#: Keys of every result line (a planned one also names its ``strategy`` file).
LINE_KEYS = ("part", "device", "family", "status")


def _line_defect(line, out_dir):
    """Why a parsed result line cannot be trusted on a rerun (None when it can)."""
    from ..run.strategy import Strategy

    if not isinstance(line, dict):
        return "not a JSON object"
    missing = [k for k in LINE_KEYS if k not in line]
    if missing:
        return f"missing {', '.join(missing)}"
    if not isinstance(line["part"], str) or line["status"] not in ("planned", "refused",
                                                                      "failed"):
        return "part is not a name or status is not planned, refused or failed"
    if line["status"] != "planned":
        return None
    path = strategy_file(out_dir, line["part"])
    if line.get("strategy") != path.name:
        return f"its strategy file should be {path.name}, the line says {line.get('strategy')!r}"
    try:
        Strategy.loads(path.read_text(encoding="utf-8"))
    except OSError:
        return f"strategy file {path.name} is missing or unreadable"
    except (ValueError, UnicodeDecodeError) as exc:
        return f"strategy file {path.name} is garbled ({str(exc)[:120]})"
    return None


def finished(out_dir):
    """``(done, warnings)``: the result lines of the results file that a rerun can trust,
    by part, and one warning for each line it cannot (cut short, garbled, missing keys, or
    a planned part whose strategy file is gone or garbled, each naming the line): those
    parts are planned again."""
    path = Path(out_dir) / RESULTS
    if not path.is_file():
        return {}, []
    done, warnings = {}, []
    text = path.read_text(encoding="utf-8", errors="replace")
    for n, raw in enumerate(text.splitlines(), 1):
        if not raw.strip():
            continue
        try:
            line = json.loads(raw)
        except json.JSONDecodeError as exc:
            line, defect = None, f"not JSON ({exc.msg}; cut short by an interrupted run?)"
        else:
            defect = _line_defect(line, out_dir)
        if defect is None:
            done[line["part"]] = line
        else:
            warnings.append(f"{path.name} line {n}: {defect}; that part is planned again")
            if isinstance(line, dict) and isinstance(line.get("part"), str):
                done.pop(line["part"], None)
    return done, warnings


def _append_from_new_line(path):
    """Open the results file for appending, on a line of its own (a cut-off last line
    must not swallow the next record)."""
    with open(path, "a+b") as fh:
        if fh.seek(0, 2) > 0:
            fh.seek(-1, 2)
            if fh.read(1) != b"\n":
                fh.write(b"\n")
    return open(path, "a", encoding="utf-8")


def run_catalogue(entries, out_dir, device, family="auto", options=None, executor=None,
                  progress=None, done=None):
    """Plan every entry not yet in ``out_dir``'s results file; returns all result lines
    (earlier and new) in catalogue order.  ``progress(line)`` after each part; ``done``:
    what :func:`finished` found (read again when not given)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    if done is None:
        done, _ = finished(out)
    todo = [e for e in entries if e.name not in done]
    opts = dict(options or {})
    results = dict(done)
    with _append_from_new_line(out / RESULTS) as fh:

        def record(line, text):
            if text is not None:
                strategy_file(out, line["part"]).write_text(text, encoding="utf-8")
                line["strategy"] = strategy_file(out, line["part"]).name
            fh.write(json.dumps(line) + "\n")
            fh.flush()
            results[line["part"]] = line
            if progress:
                progress(line)

        if executor is None:
            for e in todo:
                record(*plan_entry(e, device, family, opts))
        else:
            first = sorted(todo, key=lambda e: planning_cost_hint(e, device), reverse=True)
            futures = {executor.submit(plan_entry, e, device, family, opts): e for e in first}
            for fut in as_completed(futures):
                try:
                    line, text = fut.result()
                except Exception as exc:  # noqa: BLE001 - a worker died: that part failed
                    e = futures[fut]
                    line = {"part": e.name, "device": device, "family": family,
                            "status": "failed", "reason": f"{type(exc).__name__}: {exc}"}
                    text = None
                record(line, text)
    return [results[e.name] for e in entries if e.name in results]


def summary(lines):
    """``{"parts", "planned", "refused", "failed"}`` counts."""
    count = {"planned": 0, "refused": 0, "failed": 0}
    for line in lines:
        count[line["status"]] = count.get(line["status"], 0) + 1
    return {"parts": len(lines), **count}
