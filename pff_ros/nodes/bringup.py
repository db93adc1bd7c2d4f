"""``pff_bringup``: the three nodes in one process (one executor thread per node) and a client
that does what other robot software would: ``~/plan``, wait for the compiled strategy,
``~/execute``, wait for ``done``, then report the predicted and the simulated final poses
(and draw the run).  The simulated array publishes ``/clock`` and runs ``--time-scale``
times faster than real time; the planner and the compiler use sim time."""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import threading
import time

import numpy as np
import rclpy
from geometry_msgs.msg import PoseArray
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.signals import SignalHandlerOptions
from std_msgs.msg import String
from std_srvs.srv import Trigger

from ..argtypes import SEED, number, output_file
from ..core.devices import DEFAULT_DEVICE, load_device
from ..core.geometry.library import default_part_name, load_part
from ..core.run.engine import step_starts
from ..core.run.execution import run_report
from ..core.run.strategy import Strategy
from ..progress import Progress, stop_all
from .array_sim_node import MAX_PARTS, ArraySimNode
from .common import STREAM_QOS, network_guard, poses_from_msg
from .field_compiler_node import FieldCompilerNode
from .harness import NodeGroup, Terminated, check_stop, request_stop, wait_on
from .parameters import MAX_TICK_SIM_S, MAX_TIME_SCALE, plan_options, planner_parameters
from .planner_node import PlannerNode


class Client(Node):
    """What another robot program does: call the services and watch the topics."""

    def __init__(self, **kwargs):
        super().__init__("pff_client", **kwargs)
        self.status = {}
        self.poses = []
        self.recording = False
        self.cv = threading.Condition()
        self.create_subscription(String, "strategy/status", self._on_status, STREAM_QOS)
        self.create_subscription(PoseArray, "parts/poses", self._on_poses, STREAM_QOS)
        self.plan = self.create_client(Trigger, "/pff_planner/plan")
        self.execute = self.create_client(Trigger, "/pff_field_compiler/execute")
        self.reset = self.create_client(Trigger, "/pff_array/reset")
        self.last_poses = None
        self.pose_count = 0

    def _on_status(self, msg):
        with self.cv:
            self.status = json.loads(msg.data)
            self.cv.notify_all()

    def _on_poses(self, msg):
        arr = poses_from_msg(msg)
        t = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
        with self.cv:
            self.last_poses = arr
            self.pose_count += 1
            if self.recording:
                self.poses.append((t, arr))
            self.cv.notify_all()

    def call(self, client, timeout=120.0, request=None):
        """Call a service and wait (without polling) for its answer."""
        if not client.wait_for_service(timeout_sec=timeout):
            raise RuntimeError(f"service {client.srv_name} not available")
        done = threading.Event()
        fut = client.call_async(request if request is not None else client.srv_type.Request())
        fut.add_done_callback(lambda _: done.set())
        end = time.monotonic() + timeout
        while not done.wait(min(max(end - time.monotonic(), 0.0), 0.5)):
            check_stop()
            if time.monotonic() >= end:
                raise RuntimeError(f"service {client.srv_name} timed out")
        return fut.result()

    def wait_poses(self, n=3, timeout=30.0):
        """Wait until ``n`` more ``parts/poses`` messages have arrived."""
        with self.cv:
            target = self.pose_count + n
        return self.wait_for(lambda: self.pose_count >= target, timeout)

    def wait_for(self, predicate, timeout):
        return wait_on(self.cv, predicate, timeout)


#: Simulated seconds per wall second of a bringup run.  Each step must get its simulated
#: time under the field: at 20x the pipeline's latency (the command's delivery, a tick of
#: 0.2 s of simulated time) ate most of a 2.2 s step's 25 % margin on a loaded machine, and
#: 2 of 6 batch dies ended still turning; at 5x all 6 arrived.
DEFAULT_TIME_SCALE = 5.0


class Bringup:
    """Owns a Context, the three nodes, a client and the executor thread."""

    def __init__(
        self,
        part=None,
        device=None,
        parts=1,
        seed=0,
        time_scale=DEFAULT_TIME_SCALE,
        rate_hz=100.0,
        start_poses=None,
        extra_array=None,
        verbose=True,
        family="auto",
    ):
        network_guard()
        self.context = rclpy.Context()
        # no rclpy signal handlers: Ctrl-C is Python's KeyboardInterrupt in the main thread,
        # and close() shuts the nodes down (under load rclpy's handler could swallow it)
        rclpy.init(context=self.context, signal_handler_options=SignalHandlerOptions.NO)
        self.nodes = []
        self.group = None
        self.closed = False
        try:  # a Ctrl-C or SIGTERM while the nodes start must not leave them running
            self._create(part, device, parts, seed, time_scale, rate_hz, start_poses,
                         extra_array, verbose, family)
            self.group = NodeGroup(self.context, self.nodes, start=False)
            self.group.start()
        except BaseException:
            self.close()
            raise

    def _create(self, part, device, parts, seed, time_scale, rate_hz, start_poses,
                extra_array, verbose, family):
        sim = [Parameter("use_sim_time", value=True)]
        part = part or default_part_name()
        device = device or DEFAULT_DEVICE
        self.planner = PlannerNode(
            context=self.context,
            parameter_overrides=sim
            + [
                Parameter("device", value=device),
                Parameter("part.name", value=part),
                Parameter("seed", value=seed),
                Parameter("family", value=family),
            ],
        )
        self.nodes.append(self.planner)
        # sim-time timers run time_scale times faster in wall time: a slow heartbeat
        self.compiler = FieldCompilerNode(
            context=self.context,
            parameter_overrides=sim
            + [
                Parameter("device", value=device),
                Parameter("heartbeat_hz", value=2.0),
                # all nodes share this process: allow for a stall of the array's thread
                Parameter("array_timeout", value=10.0),
            ],
        )
        self.nodes.append(self.compiler)
        array_params = [
            Parameter("device", value=device),
            Parameter("part.name", value=part),
            Parameter("parts", value=int(parts)),
            Parameter("seed", value=int(seed)),
            Parameter("publish_clock", value=True),
            Parameter("time_scale", value=float(time_scale)),
            # a tick may advance at most MAX_TICK_SIM_S of simulated time
            Parameter("rate_hz", value=max(float(rate_hz), float(time_scale) / MAX_TICK_SIM_S)),
            Parameter("watchdog_timeout", value=2.0),  # s of wall time
        ]
        if start_poses is not None:
            array_params.append(
                Parameter("start_poses", value=[float(v) for v in np.ravel(start_poses)])
            )
        self.array = ArraySimNode(
            context=self.context, parameter_overrides=array_params + list(extra_array or [])
        )
        self.nodes.append(self.array)
        self.client = Client(context=self.context)
        self.nodes.append(self.client)
        if not verbose:
            from rclpy.logging import LoggingSeverity

            for n in self.nodes:
                n.get_logger().set_level(LoggingSeverity.WARN)

    def close(self):
        """Stop the executors, destroy the nodes (closing the plan worker) and shut the
        context down; also what a half-built bringup undoes.  Idempotent."""
        if self.closed:
            return
        self.closed = True
        if self.group is not None:
            self.group.close()
            return
        for n in self.nodes:
            n.destroy_node()
        rclpy.try_shutdown(context=self.context)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def run_once(self, timeout=600.0, progress=None):
        """Plan, execute, and return (strategy, start poses, final poses, trajectory).
        The execution may take ``timeout`` s of wall time beyond its simulated length at
        the array's time scale.  ``progress(fraction)``: planning is the first tenth,
        execution the rest (from ``strategy/status``)."""
        c = self.client
        report = progress or (lambda fraction: None)
        report(0.0)
        res = c.call(c.plan, timeout)
        report(0.1)
        if not res.success:
            raise RuntimeError(f"planning failed: {res.message}")
        strategy = Strategy.loads(res.message)
        # execute at once, as robot software does: ~/plan answers once the compiler has
        # the strategy, and ~/execute runs the newest (msg_docs/nodes.md)
        if not c.wait_for(lambda: c.last_poses is not None, 60.0):
            raise RuntimeError("the array publishes no parts/poses")
        with c.cv:
            c.poses = []
            c.recording = True
            starts = c.last_poses.copy()
        res = c.call(c.execute, 60.0)
        if res.success and not res.message.startswith("executing"):
            raise RuntimeError(f"execute answered {res.message!r}")
        if not res.success:
            raise RuntimeError(f"execute failed: {res.message}")
        # a short strategy at a high time scale may be done before "running" is seen
        if not c.wait_for(
            lambda: c.status.get("state") in ("running", "done", "aborted", "failed"), 60.0
        ):
            raise RuntimeError("execution did not start")
        run_wall = strategy.total_duration / float(self.array.time_scale)
        total = max(strategy.total_duration, 1e-9)

        def finished():
            left = c.status.get("total_time_left")
            if left is not None:
                report(0.1 + 0.9 * (1.0 - float(left) / total))
            return c.status.get("state") in ("done", "aborted", "failed")

        if not c.wait_for(finished, timeout + 1.5 * run_wall):
            raise RuntimeError(f"execution did not finish in {timeout:.0f} s (status {c.status})")
        if c.status.get("state") == "failed":
            raise RuntimeError(f"execution failed: {c.status.get('message')}")
        # a few more ticks so the last poses reflect the final command
        c.wait_poses(3)
        with c.cv:
            c.recording = False
            final = c.last_poses.copy()
            trajectory = list(c.poses)
        return strategy, starts, final, trajectory


def report(strategy, starts, final, name=None):
    """The run report (text), per-part success flags and errors."""
    part = strategy.part
    part.name = name or part.name
    dpos, dang = strategy.predicted.errors(part, final)
    text, ok = run_report(
        strategy,
        starts,
        final,
        f"pff_bringup: {part.name} on {strategy.device}, {strategy.family} strategy of "
        f"{len(strategy.steps)} steps ({strategy.total_duration:.2f} s simulated)\n"
        f"({strategy.time_basis()})",
    )
    lines = text.split("\n")
    at = next((i for i, line in enumerate(lines) if line.startswith("result:")), len(lines))
    lines[at:at] = capacity_lines(strategy, len(final))
    return "\n".join(lines), ok, dpos, dang


def measure_batch_capacity(part, device, seed, progress=None):
    """Measure (or find cached) the capacity of the batch layout the planner node will
    plan for ``part`` on ``device`` - planned with the node's default parameters and
    ``seed``, so that the node reads the same cache entry - on one worker per core.
    Returns the :class:`~pff_ros.core.planning.batch_layout.BatchLayout`, or None when
    there is no batch layout (the node then says why)."""
    from ..core.planning.batch_layout import plan_batch_layout
    from ..core.planning.plan_context import PlanningError, PlanOptions
    from ..core.planning.planner import plan_for_cells
    from ..core.scale.distributed import work_pool_when_needed

    defaults = {name: default for name, default, _ in planner_parameters()}
    defaults["seed"] = int(seed)
    opts = PlanOptions(**plan_options(defaults.__getitem__))
    try:
        with work_pool_when_needed() as (executor, workers):
            return plan_batch_layout(part, device, plan_for_cells, opts, executor=executor,
                                     workers=workers, progress=progress)
    except (PlanningError, ValueError):
        return None


def capacity_lines(strategy, parts):
    """What the run report says of a batch layout's capacity (nothing for one part): the
    cached measurement the planner node found, or how to measure it."""
    if not strategy.report.places:
        return []
    cap = strategy.report.capacity
    if cap is None:
        return [f"capacity: not measured on this machine yet (pff batch {strategy.part.name} "
                "measures and caches it; the planner node only reads the cache)"]
    lines = [f"capacity {cap} parts: every one of 20 seeded random drops of {cap} ends one "
             "part per place, with contacts"]
    if parts > cap:
        lines.append(f"  warning: {parts} parts are more than the capacity: some may share a "
                     "place")
    return lines


def draw(strategy, device_name, starts, final, trajectory, path):
    """Per-step snapshots from the recorded parts/poses stream."""
    from ..core.fields.fields import field_label
    from ..core.run.engine import realised_fields
    from ..viz import free_line_of, plot_run

    if not trajectory:
        return None
    t = np.array([tt for tt, _ in trajectory])
    arr = np.array([p for _, p in trajectory])  # (T, P, 3)
    t = t - t[0]
    bounds = step_starts([s.duration for s in strategy.steps])
    fields = realised_fields(strategy) or [s.field for s in strategy.steps]
    per_step = []
    for i in range(len(strategy.steps)):
        sel = (t >= bounds[i] - 1e-9) & (t <= bounds[i + 1] + 1e-9)
        if not sel.any():
            sel = np.zeros(len(t), dtype=bool)
            sel[-1] = True
        per_step.append([np.column_stack([t[sel], arr[sel, k]]) for k in range(arr.shape[1])])
    ws = load_device(device_name).workspace
    labels = [(field_label(s.field), f) for s, f in zip(strategy.steps, fields)]
    first = strategy.steps[0].field
    cells = first if first.type_name == "tiled" else None
    plot_run(
        strategy.part,
        labels,
        starts,
        final,
        per_step,
        path,
        title=f"{strategy.part.name} on {device_name} via ROS 2 (parts/poses; dashed red: "
        "predicted)",
        extent=(ws.xmin, ws.ymin, ws.xmax, ws.ymax),
        predicted=strategy.predicted.poses,
        free_line=free_line_of(strategy.predicted),
        cells=cells,
    )
    return path


#: Slowest demo: the run must end within minutes of wall time.
MIN_DEMO_TIME_SCALE = 1.0


def time_scale_arg(text):
    """argparse type of --time-scale: a number in [MIN_DEMO_TIME_SCALE, MAX_TIME_SCALE]."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not MIN_DEMO_TIME_SCALE <= value <= MAX_TIME_SCALE:
        raise argparse.ArgumentTypeError(
            f"{text} is outside {MIN_DEMO_TIME_SCALE:g} to {MAX_TIME_SCALE:g} (simulated "
            "seconds per wall second)"
        )
    return value


def main(argv=None):
    """``pff_bringup``; Ctrl-C ends it quietly (exit 130), SIGTERM too (exit 143), each
    after closing the nodes and their plan worker."""
    signal.signal(signal.SIGTERM, request_stop)
    try:
        try:
            return _main(argv)
        finally:
            stop_all()  # no progress line after the last word
    except KeyboardInterrupt:
        print("pff_bringup: interrupted", file=sys.stderr)
        return 130
    except Terminated:
        print("pff_bringup: terminated", file=sys.stderr)
        return 143


def _parser():
    ap = argparse.ArgumentParser(prog="pff_bringup", description=__doc__)
    ap.add_argument("--part", help="library part (default: the library default)")
    ap.add_argument("--device", help=f"device profile (default: {DEFAULT_DEVICE})")
    ap.add_argument("--parts", type=number(int, 1, MAX_PARTS), default=14,
                    help=f"parts dropped at seeded random poses, 1 to {MAX_PARTS}")
    ap.add_argument(
        "--family",
        default=None,
        help="planner family: batch (one part per place: a trap array's cells or, for a "
        "square part whose row packing capacity is cached and larger, the row packing's "
        "slots; the default for several parts), auto (the default for one part: the best "
        "single-part strategy), or a single-part family",
    )
    ap.add_argument("--seed", type=SEED, default=1)
    ap.add_argument(
        "--time-scale",
        type=time_scale_arg,
        default=DEFAULT_TIME_SCALE,
        help=f"simulated seconds per wall second, {MIN_DEMO_TIME_SCALE:g} to {MAX_TIME_SCALE:g}",
    )
    ap.add_argument("--output", type=output_file, default="pff_demo.png",
                    help="PNG of the run ('' for none); checked before the run starts")
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--cached-capacity", action="store_true",
                    help="batch: do not measure the layout's capacity first (the planner node "
                    "reads only what is cached; the first measurement takes about a minute)")
    ap.add_argument("--verbose", action="store_true", help="show the nodes' INFO logs")
    return ap


def _main(argv=None):
    args, ros_args = _parser().parse_known_args(argv)
    network_guard()
    os.environ.setdefault("ROS_DOMAIN_ID", str(20 + os.getpid() % 80))
    try:
        part = load_part(args.part or default_part_name())
        device = load_device(args.device or DEFAULT_DEVICE)
        too_big = device.workspace.fit_refusal(part, device.name)
        if too_big:
            raise ValueError(too_big)
    except ValueError as exc:
        print(f"pff_bringup: error: {exc}", file=sys.stderr)
        return 2
    if args.part and os.path.isfile(args.part):
        # a part file named on the command line: its folder is a part folder of the nodes
        folder = os.path.dirname(os.path.abspath(args.part))
        os.environ["PFF_PART_DIRS"] = os.pathsep.join(
            [d for d in (os.environ.get("PFF_PART_DIRS", ""), folder) if d]
        )
    t0 = time.monotonic()
    family = args.family or ("batch" if args.parts > 1 else "auto")
    if family == "batch" and not args.cached_capacity:
        bar = Progress("pff_bringup: the batch capacity (measured once, then cached)",
                       not args.json)
        measure_batch_capacity(part, device, args.seed, bar)
        bar.done()
    b = Bringup(
        args.part,
        args.device,
        args.parts,
        args.seed,
        args.time_scale,
        verbose=args.verbose,
        family=family,
    )
    # try/finally, not ``with``: a signal could land in __enter__, before __exit__ is due
    try:
        bar = Progress("pff_bringup: plan and execute", not args.json)
        try:
            strategy, starts, final, traj = b.run_once(progress=bar)
        except RuntimeError as exc:
            bar.done()
            print(f"pff_bringup: error: {exc}", file=sys.stderr)
            return 1
        bar.done()
    finally:
        b.close()
    text, ok, dpos, dang = report(strategy, starts, final, args.part or default_part_name())
    picture = (
        draw(strategy, strategy.device, starts, final, traj, args.output) if args.output else None
    )
    wall = time.monotonic() - t0
    if args.json:
        print(json.dumps({
            "strategy": strategy.to_json(),
            "starts": starts.tolist(),
            "final": final.tolist(),
            "position_errors": dpos.tolist(),
            "angle_errors": dang.tolist(),
            "all_within_tolerance": bool(ok.all()),
            "picture": picture,
            "wall_time_s": wall,
        }))
    else:
        print(text)
        if picture:
            print(f"  picture written to {picture}")
        print(f"  {wall:.1f} s wall clock")
    return 0 if ok.all() else 1


if __name__ == "__main__":
    sys.exit(main())
