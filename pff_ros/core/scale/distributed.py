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
        Local worker processes; 1 runs in this process (yields None); default: one per
        core (:func:`local_workers`), in process when that is 1.
    scheduler : str, optional
        Address of a running Dask scheduler (``tcp://127.0.0.1:8786``); ``jobs`` is then
        ignored: the cluster's workers do the work.
    connect_timeout : float, optional
        Longest wait for that scheduler to answer, s (default ``CONNECT_TIMEOUT``).
    """
    if jobs is not None and int(jobs) < 1:
        raise ValueError(f"jobs must be a whole number >= 1, got {jobs}")
    if scheduler is None and (jobs or local_workers()) == 1:
        yield None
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
                n_workers=int(jobs or local_workers()),
                threads_per_worker=1,
                processes=True,
                host="127.0.0.1",
                dashboard_address=None,
            )
        client = Client(cluster)
    client.run(_warm)
    try:
        yield client.get_executor(pure=False)
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
