"""The planner node's worker process: reads one JSON request per line on stdin
(``{"part": {...}, "device": str, "family": str, "options": {...}}``) and answers one JSON
line on stdout (``{"ok": bool, "payload": strategy JSON or reason, "verification": ...}``).
Planning is CPU-bound; in its own process it uses the second core and cannot stall the
node's executor."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import threading

from ..core.part import Part
from ..core.planner import PlanningError, PlanOptions, plan

_POOL = None


def pool_size():
    """Processes of the planning pool: ``PFF_PLAN_WORKERS`` if set, else the cores this
    process may use (at least 1)."""
    env = os.environ.get("PFF_PLAN_WORKERS", "").strip()
    if env:
        n = int(env)
        if n < 1:
            raise ValueError(f"PFF_PLAN_WORKERS must be a whole number >= 1, got {env!r}")
        return n
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


def pool():
    """Processes that plan families concurrently, one per core (:func:`pool_size`);
    started once and warmed, since a spawned interpreter takes a second to import."""
    global _POOL
    if _POOL is None:
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor

        n = pool_size()
        _POOL = ProcessPoolExecutor(max_workers=n, mp_context=multiprocessing.get_context("spawn"))
        list(_POOL.map(_warm, range(n)))
    return _POOL


def _warm(_):
    return True


def handle(request):
    try:
        part_json = request["part"]
        part = Part.from_json(part_json, name=part_json.get("name"))
        result = plan(
            part,
            device=request["device"],
            family=request["family"],
            options=PlanOptions(**request.get("options", {})),
            executor=pool(),
        )
    except (PlanningError, ValueError, KeyError, TypeError) as exc:
        return {"ok": False, "payload": str(exc), "verification": None}
    ver = result.verification.to_json() if result.verification else None
    return {"ok": True, "payload": result.strategy.dumps(), "verification": ver}


def serve(stdin=sys.stdin, stdout=sys.stdout):
    pool()
    for line in stdin:
        if not line.strip():
            continue
        try:
            reply = handle(json.loads(line))
        except json.JSONDecodeError as exc:
            reply = {"ok": False, "payload": f"bad request: {exc}", "verification": None}
        stdout.write(json.dumps(reply) + "\n")
        stdout.flush()


class PlanWorker:
    """A persistent worker subprocess, restarted if it dies; one request at a time."""

    def __init__(self):
        self.lock = threading.Lock()
        self.proc = None
        self._start()

    def _start(self):
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "pff_ros.nodes.plan_worker"],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            text=True,
            bufsize=1,
        )

    def request(self, part_json, device, family, options):
        line = json.dumps(
            {"part": part_json, "device": device, "family": family, "options": options}
        )
        with self.lock:
            for attempt in range(2):
                if self.proc.poll() is not None:
                    self._start()
                try:
                    self.proc.stdin.write(line + "\n")
                    self.proc.stdin.flush()
                    reply = self.proc.stdout.readline()
                except (BrokenPipeError, OSError):
                    reply = ""
                if reply:
                    return json.loads(reply)
                self.proc.kill()
                self.proc.wait()
            return {
                "ok": False,
                "payload": "planning worker died twice on this request",
                "verification": None,
            }

    def close(self):
        if self.proc and self.proc.poll() is None:
            self.proc.stdin.close()
            try:
                self.proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                self.proc.kill()


if __name__ == "__main__":
    serve()
    if _POOL is not None:
        _POOL.shutdown(wait=False, cancel_futures=True)
