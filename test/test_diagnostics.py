"""The nodes' /diagnostics reporter without ROS processes: a stand-in node records what
it publishes (``pff_ros.nodes.common.Diagnostics``)."""

from types import SimpleNamespace

from builtin_interfaces.msg import Time

from pff_ros.nodes.common import ERROR, OK, WARN, Diagnostics


class _Node:
    """What Diagnostics asks of its node: a publisher, a context, a clock, a logger."""

    def __init__(self):
        self.sent, self.logged = [], []
        self.context = SimpleNamespace(ok=lambda: True)

    def create_publisher(self, _type, _topic, _qos):
        return SimpleNamespace(publish=self.sent.append)

    def get_clock(self):
        return SimpleNamespace(now=lambda: SimpleNamespace(to_msg=Time))

    def get_logger(self):
        return SimpleNamespace(error=self.logged.append)

    def messages(self):
        return [(st.level, st.message) for msg in self.sent for st in msg.status]


def test_a_throttled_rejection_is_published_before_a_report_replaces_it():
    """A burst of bad input logs and publishes its first rejection at once and keeps the
    last of the others for the next publication; a report of something else (a watchdog,
    jammed parts) must not overwrite it unpublished: nothing rejected goes unreported."""
    node = _Node()
    diag = Diagnostics(node, "pff_array", "sim")
    diag.reject("array/command", ValueError("sizes [16, 15, 4] do not match"))
    diag.reject("array/command", ValueError("NaN in the command"))  # within the interval
    assert node.messages() == [(ERROR, "rejected array/command: sizes [16, 15, 4] do not match")]
    diag.report(WARN, "watchdog: no command for 1 s, all actuators off")
    assert node.messages()[1:] == [
        (ERROR, "rejected array/command: NaN in the command"),
        (WARN, "watchdog: no command for 1 s, all actuators off"),
    ]
    assert len(node.logged) == 1  # the burst logs one line
    diag.report(OK, "fine")  # nothing pending: one status
    assert node.messages()[3:] == [(OK, "fine")]
