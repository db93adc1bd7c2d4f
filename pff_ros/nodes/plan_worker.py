"""The planner node's worker process: reads one JSON request per line on stdin
(``{"part": {...}, "device": str, "family": str, "options": {...}}``) and answers one JSON
line on stdout (``{"ok": bool, "payload": strategy JSON or reason, "verification": ...}``).
Planning is CPU-bound; in its own process it uses the second core and cannot stall the
node's executor."""

from __future__ import annotations

import json
import os
import select
import signal
import subprocess
import sys
import threading
import time
from concurrent.futures.process import BrokenProcessPool

from ..core.geometry.part import Part
from ..core.planning.planner import PlanningError, PlanOptions, plan
from ..core.scale.distributed import default_jobs, local_workers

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
    return local_workers()


def split_workers():
    """Processes of the pool that the worker's own sizing and verification split their
    batches over: the pool's, at most ``PFF_JOBS`` when that is set (the test suite sets
    1: its pytest workers fill the cores, and a split batch repeats each integration
    step's fixed cost in every piece)."""
    return min(pool_size(), default_jobs())


def pool():
    """Processes that plan families concurrently, one per core (:func:`pool_size`);
    started once and warmed, since a spawned interpreter takes a second to import."""
    global _POOL
    if _POOL is None:
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor

        n = pool_size()
        fresh = ProcessPoolExecutor(max_workers=n, mp_context=multiprocessing.get_context("spawn"))
        try:
            list(fresh.map(_warm, range(n)))
        except BrokenProcessPool:  # a process died while it started: the next call tries again
            fresh.shutdown(wait=False, cancel_futures=True)
            raise
        _POOL = fresh
    return _POOL


def _warm(_):
    return True


def _plan(request):
    part_json = request["part"]
    part = Part.from_json(part_json, name=part_json.get("name"))
    return plan(
        part,
        device=request["device"],
        family=request["family"],
        options=PlanOptions(**request.get("options", {})),
        executor=pool(),
        workers=split_workers(),
    )


def _drop_pool():
    """Forget a broken pool (a process of it died): the next plan starts a fresh one."""
    global _POOL
    if _POOL is not None:
        _POOL.shutdown(wait=False, cancel_futures=True)
    _POOL = None


def handle(request):
    """One request's reply.  A pool process that died (killed, out of memory) breaks the
    pool, which is not the request's fault: the plan runs once more on a fresh pool."""
    for attempt in (1, 2):
        try:
            result = _plan(request)
            break
        except BrokenProcessPool as exc:
            _drop_pool()
            if attempt == 2:
                return {"ok": False, "verification": None, "payload": (
                    f"a process of the planning pool died twice ({exc}); the next "
                    "request starts a fresh pool")}
        except (PlanningError, ValueError, KeyError, TypeError) as exc:
            return {"ok": False, "payload": str(exc), "verification": None}
        except Exception as exc:  # noqa: BLE001 - one bad request must not end the worker
            return {"ok": False, "payload": f"internal error {type(exc).__name__}: {exc}",
                    "verification": None}
    v = result.verification  # a single part's or a batch's: both say their success rate
    ver = {**v.to_json(), "success_rate": v.success_rate} if v is not None else None
    return {"ok": True, "payload": result.strategy.dumps(), "verification": ver}


def _orphan_watch(parent, period=0.5):
    """End this worker's process group (the worker and its pool) once the node that
    started it is gone, whatever killed it (SIGTERM, SIGKILL): a plan in progress would
    otherwise run on for minutes with nobody to answer."""
    while os.getppid() == parent:
        time.sleep(period)
    if os.getpgrp() == os.getpid():  # started by PlanWorker: the group is ours alone
        os.killpg(os.getpgrp(), signal.SIGKILL)
    os._exit(1)


def serve(stdin=sys.stdin, stdout=sys.stdout):
    threading.Thread(target=_orphan_watch, args=(os.getppid(),), daemon=True).start()
    try:
        pool()  # warm before the first request
    except BrokenProcessPool:
        pass  # the first request starts it again
    for line in stdin:
        if not line.strip():
            continue
        try:
            reply = handle(json.loads(line))
        except json.JSONDecodeError as exc:
            reply = {"ok": False, "payload": f"bad request: {exc}", "verification": None}
        try:
            stdout.write(json.dumps(reply) + "\n")
            stdout.flush()
        except BrokenPipeError:  # the node went away meanwhile: nobody to answer
            return


class PlanWorker:
    """A persistent worker subprocess, one request at a time.

    The worker runs in a process group of its own (with its planning pool): when it dies
    or overruns its time, the whole group is killed, the request fails with the reason
    and a fresh worker starts.  Death is noticed within ``POLL_S`` seconds even though
    the pool's processes still hold the reply pipe open.  After :meth:`close` no worker
    starts again: a request in flight fails within ``POLL_S`` s and later ones at once."""

    POLL_S = 0.2
    CLOSED = "the planner is shutting down"

    def __init__(self):
        self.lock = threading.Lock()
        self.proc = None
        self.restarts = 0
        self.closed = False
        self._start()

    def _start(self):
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "pff_ros.nodes.plan_worker"],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            text=True,
            bufsize=1,
            start_new_session=True,  # its own process group: killed as one, and a Ctrl-C
            # in the terminal reaches the node only (which then closes the worker)
        )

    def _kill_group(self):
        try:
            os.killpg(self.proc.pid, signal.SIGKILL)
        except (ProcessLookupError, PermissionError):
            pass
        self.proc.wait()
        for stream in (self.proc.stdin, self.proc.stdout):
            try:
                stream.close()
            except OSError:
                pass

    def _restart(self):
        self._kill_group()
        if self.closed:  # closing killed it: a fresh worker would outlive its node
            return
        self.restarts += 1
        self._start()

    @staticmethod
    def _failure(reason):
        return {"ok": False, "payload": reason, "verification": None}

    def request(self, part_json, device, family, options, timeout=None):
        """Plan in the worker; the reply dict, or a failure naming why (worker died,
        timed out after ``timeout`` s; either way a fresh worker is started)."""
        line = json.dumps(
            {"part": part_json, "device": device, "family": family, "options": options}
        )
        with self.lock:
            if self.closed:
                return self._failure(self.CLOSED)
            if self.proc.poll() is not None:
                self._restart()
            deadline = None if timeout is None else time.monotonic() + float(timeout)
            try:
                self.proc.stdin.write(line + "\n")
                self.proc.stdin.flush()
            except (BrokenPipeError, OSError):
                code = self.proc.poll()
                self._restart()
                return self._failure(
                    f"the planning worker had died (exit code {code}); restarted, try again"
                )
            while True:
                try:
                    ready, _, _ = select.select([self.proc.stdout], [], [], self.POLL_S)
                    reply = self.proc.stdout.readline() if ready else None
                except (ValueError, OSError):  # close() closed the pipe meanwhile
                    if self.closed:
                        return self._failure(self.CLOSED)
                    raise
                if ready:
                    if reply:
                        try:
                            return json.loads(reply)
                        except json.JSONDecodeError:
                            self._restart()
                            return self._failure("the planning worker sent a garbled reply; "
                                                 "restarted")
                code = self.proc.poll()
                if code is not None and self.closed:
                    return self._failure(self.CLOSED)
                if code is not None:
                    self._restart()
                    return self._failure(
                        f"the planning worker died while planning (exit code {code}); "
                        "it was restarted and the request failed"
                    )
                if deadline is not None and time.monotonic() > deadline:
                    self._restart()
                    return self._failure(
                        f"planning took longer than {float(timeout):g} s (plan_timeout) and "
                        "was stopped"
                    )

    def close(self):
        """End the worker and its pool for good (a request in flight fails)."""
        self.closed = True
        if self.proc and self.proc.poll() is None:
            try:
                self.proc.stdin.close()
                self.proc.wait(timeout=2)
            except (OSError, subprocess.TimeoutExpired):
                pass
        if self.proc:
            self._kill_group()


if __name__ == "__main__":
    serve()
    if _POOL is not None:  # stdin closed: no request is running; stop the pool cleanly
        # (wait=False raced the interpreter's exit hook: "Bad file descriptor" on stderr)
        _POOL.shutdown(wait=True, cancel_futures=True)
