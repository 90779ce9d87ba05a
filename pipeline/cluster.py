"""The Dask side of a sweep: a local cluster or a scheduler's address (or a client passed in),
futures waited on with a bounded patience (a lost scheduler or an empty cluster is an error,
not a hang), and an orderly shutdown that survives a half-closed connection."""

from __future__ import annotations

import contextlib
import logging
import os
import signal
import threading
import time
from pathlib import Path

from .errors import SchedulerLost


CONNECT_TIMEOUT = 20.0  # seconds to reach a --scheduler
LOST_TIMEOUT = 60.0  # seconds a sweep waits with no worker before it gives up
POLL_SECONDS = 1.0


@contextlib.contextmanager
def signals_ignored():
    """SIGINT and SIGTERM ignored (inherited by the worker processes started inside, so that a
    Ctrl-C, which the terminal sends to every process of the group, reaches only this one, which
    then shuts the workers down in order; and so that a second Ctrl-C cannot break a cleanup)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = {s: signal.signal(s, signal.SIG_IGN) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h)


def connect(address: str, timeout: float = CONNECT_TIMEOUT):
    """A Dask client of the scheduler at ``address``: :class:`~pipeline.inputs.InputError` if
    that is not an address, :class:`SchedulerLost` if nothing answers within ``timeout`` s."""
    from dask.distributed import Client

    from .inputs import InputError

    try:
        # reached first by a client that is not the process's default: a default client sets
        # dask's scheduler, and one that failed to connect kept it set until it was collected (a
        # later dask computation in the process found "no Client active")
        Client(address, timeout=f"{timeout}s", set_as_default=False).close()
        return Client(address, timeout=f"{timeout}s")  # the default: distributed.wait needs one
    except (ValueError, TypeError) as e:
        raise InputError(f"--scheduler {address!r}: not a scheduler address ({e}); "
                         f"e.g. tcp://127.0.0.1:8786") from None
    except OSError as e:  # TimeoutError is an OSError
        raise SchedulerLost(f"cannot reach the Dask scheduler at {address} within {timeout:g} s "
                            f"({type(e).__name__}: {e})") from None


def connect_client(workers: int | None, scheduler, log, memory_limit: str | None = None):
    """``(client, cluster, owned)``: ``scheduler`` a ``distributed.Client`` (used as is, never
    closed here), an address, or ``None``/``"local"`` for a private LocalCluster."""
    from dask.distributed import Client, LocalCluster

    if isinstance(scheduler, Client):
        return scheduler, None, False
    if scheduler and scheduler != "local":
        client = connect(scheduler)
        services = client.scheduler_info().get("services", {})
        try:
            served = "dashboard" in services and client.run_on_scheduler(_has_bokeh)
        except Exception:  # noqa: BLE001 - only for a message
            served = False
        board = f"; dashboard {client.dashboard_link}" if served else "; it serves no dashboard (none, or without bokeh)"
        log(f"connected to Dask scheduler {scheduler} ({len(client.scheduler_info()['workers'])} workers){board}")
        return client, None, True
    n = workers or os.cpu_count() or 1
    import dask

    # worker-saturation 1: a worker holds one task at a time and the rest wait at the scheduler,
    # which hands them out in the order submitted (longest first, run.submission_order).  Dask's
    # default (1.1) lets a single-threaded worker hold two, so a long task could wait behind
    # another long one while the other worker ran dry, until work stealing moved it.
    with signals_ignored(), dask.config.set({"distributed.scheduler.worker-saturation": 1.0}):
        # silence_logs=CRITICAL: a worker whose heartbeat races the shutdown logs a traceback;
        # what matters (a failed task, a worker killed over its memory) the sweep reports itself
        cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                               dashboard_address="127.0.0.1:0" if _has_bokeh() else None,
                               silence_logs=logging.CRITICAL,
                               memory_limit=memory_limit if memory_limit is not None else "auto")
    client = Client(cluster)
    board = (f"dashboard {client.dashboard_link}" if _has_bokeh() else
             "no dashboard (it needs bokeh: pip install 'qmodel-pipeline[dashboard]')")
    log(f"Dask LocalCluster: {n} single-threaded worker process(es); {board}")
    return client, cluster, True


def _has_bokeh() -> bool:
    """Whether Dask's dashboard can be served: it needs bokeh, an optional extra (``[dashboard]``)
    since loading it adds ~1 s to every cluster's start (1.8-2.2 s -> 2.9-3.9 s measured); without
    it Dask serves a page that only says so, and no such link is printed."""
    import importlib.util

    return importlib.util.find_spec("bokeh") is not None


def memory_limits(client) -> str:
    try:
        limits = {w.get("memory_limit") for w in client.scheduler_info()["workers"].values()}
    except Exception:  # noqa: BLE001 - only for a message
        return "unknown"
    return ", ".join(f"{x / 2**30:.3g} GiB" if x else "none" for x in sorted(limits, key=lambda v: v or 0)) or "unknown"


class WorkerWatch:
    """Whether a scheduler has been left without workers for ``lost_timeout`` seconds, from polls
    of its worker count.  A worker that joined since the last poll counts as one present: a nanny
    restarting workers that a task kills (memory limit) may leave none alive at a poll, and a worker
    living less than a poll interval is never counted; the sampled count alone could take that for
    a cluster with no workers at all."""

    def __init__(self, lost_timeout: float):
        self.lost_timeout = lost_timeout
        self.idle_since: float | None = None
        self.joined: int | None = None

    def busy(self) -> None:
        """A task finished: workers are there."""
        self.idle_since = None

    def lost(self, n_workers: int, joined: int | None, now: float) -> bool:
        """One poll: ``n_workers`` present, ``joined`` workers ever added (``None``: unknown)."""
        if n_workers or (joined is not None and self.joined is not None and joined > self.joined):
            self.idle_since = None
        self.joined = joined if joined is not None else self.joined
        if n_workers:
            return False
        if self.idle_since is None:
            self.idle_since = now
            return False
        return now - self.idle_since > self.lost_timeout


def _workers_joined(client) -> int | None:
    """How many workers have ever joined the scheduler (its ``add-worker`` events), or ``None``."""
    try:
        return sum(1 for _, msg in client.get_events("all")
                   if isinstance(msg, dict) and msg.get("action") == "add-worker")
    except Exception:  # an older or remote scheduler without the event log: the count alone decides
        return None


def completed(client, futures, address: str, lost_timeout: float):
    """Yield the futures as they finish; :class:`SchedulerLost` when the scheduler goes away
    (its futures are cancelled at once) or no worker is left for ``lost_timeout`` seconds."""
    from concurrent.futures import CancelledError

    from distributed import wait
    from distributed.client import FuturesCancelledError

    pending = set(futures)
    watch = WorkerWatch(lost_timeout)
    while pending:
        try:
            done, pending = wait(pending, timeout=POLL_SECONDS, return_when="FIRST_COMPLETED")
        except TimeoutError:
            done = set()
        except (FuturesCancelledError, OSError) as e:  # the client cancels every future when the
            # scheduler goes (CommClosedError is an OSError)
            raise SchedulerLost(f"lost the connection to the Dask scheduler at {address} "
                                f"({type(e).__name__}): its running tasks are gone") from None
        for fut in done:
            info = None
            try:
                if fut.status == "finished":
                    # a bounded wait: the result may live on a worker that has just died
                    info = fut.result(timeout=lost_timeout)
                elif fut.status == "cancelled":
                    raise CancelledError
            except TimeoutError:
                raise SchedulerLost(f"no worker of the Dask scheduler at {address} delivered a finished "
                                    f"task's result within {lost_timeout:g} s (its worker died?)") from None
            except (CancelledError, OSError) as e:
                raise SchedulerLost(f"lost the connection to the Dask scheduler at {address} "
                                    f"({type(e).__name__}): its running tasks are gone") from None
            yield fut, info
        if done:
            watch.busy()
            continue
        try:
            n_workers = len(client.nthreads())
        except (OSError, TimeoutError, RuntimeError) as e:
            raise SchedulerLost(f"lost the connection to the Dask scheduler at {address} "
                                f"({type(e).__name__}: {e})") from None
        if watch.lost(n_workers, _workers_joined(client) if not n_workers else None, time.monotonic()):
            raise SchedulerLost(f"the Dask scheduler at {address} has had no worker for {lost_timeout:g} s")


def shut_down(client, cluster, futures, owned: bool = True) -> None:
    """Cancel what is left and stop the workers, quietly: after an interrupt or a lost scheduler
    the connection may already be half closed (and distributed would log the failed
    reconnection as an error with a traceback; the sweep reports what happened itself)."""
    with quiet_log("distributed"):
        _close(client, cluster, futures, owned)


@contextlib.contextmanager
def quiet_log(name: str):
    """The logger ``name`` silenced (CRITICAL only) inside: distributed logs a lost or closing
    connection as an error with a traceback, where the sweep says itself what was lost and kept."""
    quiet = logging.getLogger(name)
    level = quiet.level
    quiet.setLevel(logging.CRITICAL)
    try:
        yield
    finally:
        quiet.setLevel(level)


def _close(client, cluster, futures, owned: bool) -> None:
    with contextlib.suppress(Exception):
        client.cancel(list(futures), force=True)
    if not owned:  # the caller's client: its cluster stays up
        return
    with contextlib.suppress(Exception):
        client.close(timeout=10)
    if cluster is not None:
        with contextlib.suppress(Exception):
            cluster.close(timeout=20)


def _run_job(job):
    """``job = (function, *arguments)``: one function for every task of a sweep, so that they are
    submitted together, as one graph (:func:`run_on_dask`)."""
    fn, *args = job
    return fn(*args)


def _quiet_exit(client) -> None:
    """Leave the objects of this sweep's own workers out of their last garbage collection, which
    is most of a worker's exit with numba, xarray and distributed loaded: closing a 2-worker
    cluster then takes ~0.05 s instead of ~0.4 (measured).  Only on the normal way out, with
    every task done."""
    import gc

    with contextlib.suppress(Exception):
        client.run(gc.freeze)


def run_on_dask(jobs, *, workers: int | None, scheduler, memory_limit: str | None, lost_timeout: float,
                progress: bool, log, on_submitted, warm, on_result, on_failure, postfix, scratch=()) -> int | None:
    """Run ``jobs`` (``[(key, (function, task, *arguments))]``, in the order given) on a Dask
    cluster (:func:`connect_client`) and shut it down in order.  Each outcome goes to
    ``on_result(info)`` or ``on_failure(task, message, traceback)``; ``postfix()`` is the progress
    bar's note.  ``warm``: starts the kernels' warming and returns what waits for it (called
    before any job is sent).  Returns the signal that stopped it (SIGINT, SIGTERM) or ``None``;
    temporary files left in the ``scratch`` folders by the cluster's own workers are removed."""
    import dask
    import distributed  # noqa: F401  (its defaults enter dask.config now: imported inside the
    # config.set below, they would be dropped with the key that set restores on the way out)

    # Dask's LocalCluster closes a nanny whose worker is not registered when it looks, 15 s
    # (distributed.deploy.lost-worker-timeout) after that worker's removal: with a task that kills
    # every worker running it (memory limit), that look can fall between two restarts, and the
    # cluster was left with no nanny at all.  Whether workers are lost is the sweep's to say
    # (lost_timeout, WorkerWatch).
    with dask.config.set({"distributed.deploy.lost-worker-timeout": f"{max(lost_timeout, 1.0) * 10:g}s"}):
        return _run_on_dask(jobs, workers=workers, scheduler=scheduler, memory_limit=memory_limit,
                            lost_timeout=lost_timeout, progress=progress, log=log, on_submitted=on_submitted,
                            warm=warm, on_result=on_result, on_failure=on_failure, postfix=postfix, scratch=scratch)


def _run_on_dask(jobs, *, workers, scheduler, memory_limit, lost_timeout, progress, log, on_submitted, warm,
                 on_result, on_failure, postfix, scratch) -> int | None:
    import sys
    import traceback

    from tqdm.auto import tqdm

    from .errors import Terminated

    # the warming starts now, with distributed imported: it then shares the interpreter with the
    # cluster's start, which mostly waits for its worker processes (~0.2 s earlier tasks than
    # when it competed with those imports)
    ready = warm() if warm is not None else None
    client, cluster, owned = connect_client(workers, scheduler, log, memory_limit)
    limits = memory_limits(client)  # now, while every worker is up
    futures: dict = {}
    stopped_by = None
    with quiet_log("distributed.client"):
        try:
            # One graph for all of them (one client.map): the scheduler then sees every task group
            # whole, queues the tasks and hands them to free workers in this order.  Submitted one
            # by one, the first of each group were sent to workers at once, two or more to one
            # worker, and a long task could wait there while the other worker ran dry (fig.yaml:
            # one worker idle ~6 s of ~37).
            if ready is not None:
                ready()
            submitted = client.map(_run_job, [job for _, job in jobs], key=[key for key, _ in jobs],
                                   pure=False, retries=2)
            futures = {fut: job[1] for fut, (_, job) in zip(submitted, jobs)}
            if on_submitted is not None:
                on_submitted()
            with tqdm(total=len(futures), unit="task", disable=not progress, file=sys.stderr,
                      dynamic_ncols=True, mininterval=0.5) as bar:
                where = scheduler if isinstance(scheduler, str) and scheduler != "local" else "the cluster"
                for fut, info in completed(client, futures, where, lost_timeout):
                    if fut.status == "error":
                        exc = fut.exception()
                        tb = "".join(traceback.format_tb(fut.traceback())) if fut.traceback() else ""
                        msg = f"{type(exc).__name__}: {exc}"
                        if type(exc).__name__ == "KilledWorker":
                            msg = (f"every worker that ran it died (memory limit per worker: {limits}): the "
                                   f"task needs more memory than that, or crashed; try --worker-memory, "
                                   f"fewer --workers or a smaller task_seconds")
                            tb = ""
                        on_failure(futures[fut], msg, tb)
                    else:
                        on_result(info)
                    bar.set_postfix_str(postfix(), refresh=False)
                    bar.update(1)
            if cluster is not None:
                _quiet_exit(client)
        except KeyboardInterrupt:
            stopped_by = signal.SIGINT
        except Terminated as e:
            stopped_by = e.signum
        finally:
            with signals_ignored():
                shut_down(client, cluster, futures, owned)
                if cluster is not None:  # its workers are gone: any temporary file is an orphan
                    for folder in scratch:
                        for stale in Path(folder).glob(".*.tmp"):
                            stale.unlink(missing_ok=True)
    return None if stopped_by is None else int(stopped_by)
