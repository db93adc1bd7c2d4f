"""Progress of long runs, shared by ``pff`` and ``pff_bringup``: a tqdm bar on a terminal,
plain lines in a log (stderr not a terminal)."""

from __future__ import annotations

import sys
import threading
import time
import weakref

#: Shown until :meth:`Progress.done`: a bar at 100 % while work goes on would be a lie.
LAST_SHOWN = 99.9

#: Reports still running (their threads may print a line at any moment).
_LIVE = weakref.WeakSet()


def stop_all():
    """Silence every report still running, without a final line: a command that ends on
    Ctrl-C or an error says so last (a report's thread could otherwise print after it)."""
    for report in list(_LIVE):
        report.stop()


class Progress:
    """Fed with fractions of the work done; silent in ``--json`` mode.

    On a terminal's stderr, a tqdm bar (percent, elapsed time and ETA) whose elapsed time
    keeps moving (a refresh every half second) even while a long phase reports nothing.
    Elsewhere (a log, CI), once the work has taken ``QUIET_SECONDS``: one line per
    ``LINE_STEP`` percent and at least one every ``LINE_SECONDS`` seconds while work goes
    on, and one at the end (short work says nothing).  100 % is shown only by
    :meth:`done`."""

    QUIET_SECONDS = 5.0  # s
    LINE_STEP = 10.0     # percent
    LINE_SECONDS = 30.0  # s

    def __init__(self, label, enabled=True, stream=None):
        self.stream = stream or sys.stderr
        self.enabled = enabled
        self.label = label
        self.bar = None
        self.percent = 0.0
        if not enabled:
            return
        self._stop = threading.Event()
        self._lock = threading.Lock()
        self._t0 = time.monotonic()
        if self.stream.isatty():
            from tqdm import tqdm

            self.bar = tqdm(total=100.0, desc=label, unit="%", file=self.stream, leave=False,
                            bar_format="{desc}: {percentage:5.1f}%|{bar}| {elapsed} elapsed, "
                                       "ETA {remaining}")
        else:
            # (percent, time) of the last line; none yet, the first due after QUIET_SECONDS
            self._said = (-self.LINE_STEP, self._t0 + self.QUIET_SECONDS - self.LINE_SECONDS)
            self._spoke = False
        _LIVE.add(self)
        self._thread = threading.Thread(target=self._tick, daemon=True)
        self._thread.start()

    def _line(self, final=False):
        now = time.monotonic()
        shown = 100.0 if final else self.percent
        word = "done" if final else f"{shown:5.1f} %"
        self.stream.write(f"{self.label}: {word} after {now - self._t0:.0f} s\n")
        self.stream.flush()
        self._said, self._spoke = (shown, now), True

    def _tick(self):
        while not self._stop.wait(0.5):
            with self._lock:
                if self._stop.is_set():  # stopped while this tick waited for the lock
                    break
                if self.bar is not None:
                    self.bar.refresh()
                elif time.monotonic() - self._said[1] >= self.LINE_SECONDS:
                    self._line()

    def __call__(self, fraction):
        if not self.enabled:
            return
        with self._lock:
            self.percent = round(min(max(100.0 * float(fraction), 0.0), LAST_SHOWN), 2)
            if self.bar is not None:
                self.bar.n = self.percent
                self.bar.refresh()
            elif (self.percent >= self._said[0] + self.LINE_STEP
                  and time.monotonic() - self._t0 >= self.QUIET_SECONDS):
                self._line()

    def done(self):
        self._finish(final=True)

    def stop(self):
        """End the report without a final line (the work did not finish)."""
        self._finish(final=False)

    def _finish(self, final):
        if not self.enabled:
            return
        self._stop.set()
        with self._lock:
            if self.bar is not None:
                self.bar.close()
                self.bar = None
            elif self._spoke and final:
                self._line(final=True)
            self.enabled = False
        _LIVE.discard(self)
