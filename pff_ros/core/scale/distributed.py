"""Where work runs beyond one process: in this process, on a Dask ``LocalCluster``
sized to the machine, or on an existing Dask cluster (``tcp://HOST:PORT`` of a
``dask scheduler`` with ``dask worker`` processes).  Callers get a
``concurrent.futures``-style executor (``submit``/``map``) or None (in process)."""

from __future__ import annotations

import contextlib
import os
import threading


def local_workers():
    """Cores this process may use (at least 1)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


def default_jobs():
    """Local worker processes when none are asked for: ``PFF_JOBS`` if set, else one per
    core (:func:`local_workers`).  The test suite sets 1: its two pytest workers already
    fill two cores, and a pool beside them only competes (a die's capacity search beside
    one busy process: 92 s on a pool of 2, 73 s in process)."""
    env = os.environ.get("PFF_JOBS", "").strip()
    if not env:
        return local_workers()
    try:
        n = int(env)
    except ValueError:
        n = 0
    if n < 1:
        raise ValueError(f"PFF_JOBS must be a whole number >= 1, got {env!r}")
    return n


def _warm():
    """Import the planner and simulator on a worker once, at start-up, in parallel (a
    cold import of scipy, shapely and the core costs each worker about a second)."""
    from ..planning import planner  # noqa: F401
    from ..run import robustness  # noqa: F401
    from . import catalogue  # noqa: F401

    return True


#: Longest wait for a Dask scheduler to answer, s.
CONNECT_TIMEOUT = 20.0


def connect(client_class, scheduler, timeout=CONNECT_TIMEOUT):
    """A Dask client of ``scheduler``, or a ValueError within ``timeout`` s.  Dask's own
    ``timeout`` covers the TCP connection, not the handshake after it: a peer that accepts
    and never answers held ``Client()`` for ever.  The attempt runs in a thread of its own
    and is abandoned (a daemon thread) when it does not finish in time."""
    box = {}

    def attempt():
        try:
            box["client"] = client_class(scheduler, timeout=f"{timeout:g}s")
        except Exception as exc:  # noqa: BLE001 - handed to the caller below
            box["error"] = exc

    thread = threading.Thread(target=attempt, name="pff_dask_connect", daemon=True)
    thread.start()
    thread.join(timeout + 1.0)
    if "client" in box:
        return box["client"]
    if "error" in box:
        exc = box["error"]
        raise ValueError(f"cannot reach the Dask scheduler at {scheduler}: "
                         f"{type(exc).__name__}: {exc}") from None
    raise ValueError(f"the Dask scheduler at {scheduler} accepted the connection but did not "
                     f"answer within {timeout:g} s (is it a Dask scheduler?)")


@contextlib.contextmanager
def work_executor(jobs=None, scheduler=None, connect_timeout=None):
    """An executor for independent jobs, closed on exit.

    Parameters
    ----------
    jobs : int, optional
        Local worker processes; 1 runs in this process (yields None); default:
        :func:`default_jobs` (``PFF_JOBS``, else one per core), in process when that is 1.
    scheduler : str, optional
        Address of a running Dask scheduler (``tcp://127.0.0.1:8786``); ``jobs`` is then
        ignored: the cluster's workers do the work.
    connect_timeout : float, optional
        Longest wait for that scheduler to answer, s (default ``CONNECT_TIMEOUT``).
    """
    with work_pool(jobs, scheduler, connect_timeout) as (executor, _):
        yield executor


@contextlib.contextmanager
def work_pool(jobs=None, scheduler=None, connect_timeout=None):
    """:func:`work_executor` and how many jobs it runs at once: ``(executor, workers)``,
    ``(None, 1)`` in this process; for work that splits itself into one piece per
    worker (the seeded drops of a capacity check)."""
    if jobs is not None and int(jobs) < 1:
        raise ValueError(f"jobs must be a whole number >= 1, got {jobs}")
    jobs = jobs or default_jobs()
    if scheduler is None and jobs == 1:
        yield None, 1
        return
    import dask
    from distributed import Client, LocalCluster

    if scheduler is not None:
        client = connect(Client, scheduler, connect_timeout or CONNECT_TIMEOUT)
        cluster = None
    else:
        # loopback only, no dashboard: nothing listens beyond this machine.  Without the
        # workers' statistical profiler (a stack sample every 10 ms), which slowed planning
        # by a fifth: a catalogue on 2 workers went from 23 s to 19 s
        with dask.config.set({"distributed.worker.profile.enabled": False}):
            cluster = LocalCluster(
                n_workers=int(jobs),
                threads_per_worker=1,
                processes=True,
                host="127.0.0.1",
                dashboard_address=None,
            )
        client = Client(cluster)
    client.run(_warm)
    try:
        yield client.get_executor(pure=False), max(1, sum(client.nthreads().values()))
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


class _StartedOnFirstJob:
    """An executor of :func:`work_pool` that starts only when the first job is submitted
    (a run that finds every capacity it needs in the cache starts no worker)."""

    def __init__(self, jobs, stack):
        self.jobs, self.stack, self.executor = jobs, stack, None

    def submit(self, fn, *args, **kwargs):
        if self.executor is None:
            self.executor, _ = self.stack.enter_context(work_pool(self.jobs))
        return self.executor.submit(fn, *args, **kwargs)


@contextlib.contextmanager
def work_pool_when_needed(jobs=None, scheduler=None, connect_timeout=None):
    """:func:`work_pool`, ``(executor, workers)``, whose local workers start with the
    first job submitted; a scheduler is connected to at once (its worker count is what
    it says)."""
    if jobs is not None and int(jobs) < 1:
        raise ValueError(f"jobs must be a whole number >= 1, got {jobs}")
    jobs = jobs or default_jobs()
    if scheduler is not None or jobs == 1:
        with work_pool(jobs, scheduler, connect_timeout) as pool:
            yield pool
        return
    with contextlib.ExitStack() as stack:
        yield _StartedOnFirstJob(jobs, stack), int(jobs)
