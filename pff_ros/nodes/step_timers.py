"""The running step's timers on a node: a one-shot at the step's end, so the switch
happens exactly there whatever the heartbeat, and for a duty-cycled step one timer per
command frame."""

from __future__ import annotations


class StepTimers:
    """Timers of ``node`` that call ``tick()``: at the running step's end (after
    dropping both timers) and at every frame of a duty cycle."""

    def __init__(self, node, tick):
        self.node, self.tick = node, tick
        self.boundary = self.frames = None

    def cancel(self):
        """Drop the timers of the running step: its end, and its frames."""
        for timer in (self.boundary, self.frames):
            if timer is not None:
                self.node.destroy_timer(timer)
        self.boundary = self.frames = None

    def start(self, boundary_in, frame_s=None):
        """Time a new step: it ends in ``boundary_in`` s; frames every ``frame_s`` s."""
        self.cancel()
        self.ensure_boundary(boundary_in)
        if frame_s:
            self.frames = self.node.create_timer(frame_s, self.tick)

    def ensure_boundary(self, boundary_in):
        """A one-shot at the step's end, unless one is set (a boundary that fired early
        is set again)."""
        if self.boundary is None:
            self.boundary = self.node.create_timer(max(boundary_in, 1e-6), self._on_boundary)

    def _on_boundary(self):
        self.cancel()
        self.tick()
