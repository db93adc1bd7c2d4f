"""One job at a time off the executor thread, the newest first: what a field compiler needs
for strategies that arrive faster than they compile.  No ROS here."""

from __future__ import annotations

import ctypes
import threading

#: Given to ``done`` for a job that a newer one replaced before it started.
SUPERSEDED = object()


try:  # glibc's malloc_trim, looked up once; None elsewhere (nothing to trim)
    _MALLOC_TRIM = ctypes.CDLL(None).malloc_trim
except (OSError, AttributeError):
    _MALLOC_TRIM = None


def _release_memory():
    """Hand freed heap pages back to the system (glibc's ``malloc_trim``): a large compile
    leaves its temporaries in the heap otherwise, and the node's RSS would stay up."""
    if _MALLOC_TRIM is not None:
        _MALLOC_TRIM(0)


class LatestOnly:
    """Runs ``work(*args)`` for one job at a time in a thread of its own.

    A job submitted while another runs waits; a newer submission replaces the waiting one,
    whose ``done(key, SUPERSEDED)`` is called at once (the newest wins, superseded work is
    dropped unstarted).  ``done(key, result)`` is called from the worker thread with what
    ``work`` returned; it must only hand the result over (e.g. trigger a guard condition).
    """

    def __init__(self, work, done, name="pff_latest"):
        self._work, self._done = work, done
        self._cv = threading.Condition()
        self._job = None
        self._closed = False
        self._thread = threading.Thread(target=self._loop, name=name, daemon=True)
        self._thread.start()

    def submit(self, key, *args):
        with self._cv:
            dropped, self._job = self._job, (key, args)
            self._cv.notify()
        if dropped is not None:
            self._done(dropped[0], SUPERSEDED)

    def _loop(self):
        while True:
            with self._cv:
                while self._job is None and not self._closed:
                    self._cv.wait()
                if self._closed:
                    return
                (key, args), self._job = self._job, None
            result = self._work(*args)
            del args
            _release_memory()
            self._done(key, result)

    def close(self, timeout=5.0):
        with self._cv:
            self._closed = True
            self._cv.notify()
        if self._thread is not threading.current_thread():
            self._thread.join(timeout)
