"""Progress bars for long runs on a terminal (tqdm), shared by ``pff`` and ``pff_bringup``."""

from __future__ import annotations

import sys


class Progress:
    """A tqdm progress bar (percent, rate, elapsed time and ETA) on a terminal's stderr,
    fed with fractions; silent in ``--json`` mode and when stderr is not a terminal.  The
    elapsed time keeps moving (a refresh every half second) even while a long first
    phase reports nothing yet."""

    def __init__(self, label, enabled=True):
        self.enabled = enabled and sys.stderr.isatty()
        self.bar = None
        if not self.enabled:
            return
        import threading

        from tqdm import tqdm

        self.bar = tqdm(total=100.0, desc=label, unit="%", file=sys.stderr, leave=False,
                        bar_format="{desc}: {percentage:5.1f}%|{bar}| {elapsed} elapsed, "
                                   "ETA {remaining}")
        self._stop = threading.Event()
        self._lock = threading.Lock()
        threading.Thread(target=self._tick, daemon=True).start()

    def _tick(self):
        while not self._stop.wait(0.5):
            with self._lock:
                self.bar.refresh()

    def __call__(self, fraction):
        if self.bar is None:
            return
        with self._lock:
            self.bar.n = round(100.0 * min(max(float(fraction), 0.0), 1.0), 2)
            self.bar.refresh()

    def done(self):
        if self.bar is not None:
            self._stop.set()
            with self._lock:
                self.bar.close()
            self.bar = None
