"""The executors of :func:`~shapediffs.parallel.compute_store`: this process, local workers, a Dask cluster.

Each takes the members' tasks (dicts, see :func:`~shapediffs.parallel.member.compute_member`)
and calls ``done(result)`` as each member is written; a failure is re-raised with a note naming
the shape and saying that the store is resumable.
"""

from __future__ import annotations

import contextlib
import logging
import os
import time

from .._optional import require
from .._workers import drain, note_shape, process_pool, submit
from .member import compute_member, compute_member_one_thread, init_local_worker

__all__ = ["LocalPool", "run_dask", "run_local", "run_serial"]


_RESUME = "; shapes already in the store are kept: fix the cause and re-run the same command to resume"


def _note(exc, name):
    return note_shape(exc, name, _RESUME)


def run_serial(tasks, source, done):
    """Compute the tasks one after the other in this process."""
    # one BLAS thread for the members, as in the workers: their products are small
    # (k x n by n x k), and a second spinning thread made them several times slower
    # on a busy 2-core machine (the store's serial run took twice the in-memory one)
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1, user_api="blas"):
        for t in tasks:
            try:
                res = compute_member(t, source)
            except Exception as exc:
                raise _note(exc, t["name"])  # noqa: B904 - the caught exception itself, with a note
            done(res)


def _warm_worker() -> int:
    """A no-op task that makes a fresh worker import what members need."""
    from .. import collection, store  # noqa: F401

    return os.getpid()


class LocalPool:
    """Local worker processes (spawned, one BLAS thread each, the Source shipped once).

    Created before the base basis is computed, so that the workers start and
    import while the parent solves the base's eigenproblem; ``warm`` submits one
    no-op per worker to make them start now (a ProcessPoolExecutor otherwise
    starts them at the first real task).
    """

    def __init__(self, source, workers: int, warm: bool = True):
        self.ex = process_pool(workers, init_local_worker, (source,), warm=_warm_worker if warm else None)

    def run(self, tasks, done):
        drain(
            {submit(self.ex, compute_member, t): t["name"] for t in tasks},
            done,
            "shapes already written are kept: re-run the same command to resume (with fewer --workers if "
            "memory is short)",
            note=_RESUME,
        )

    def close(self):
        self.ex.shutdown(wait=True, cancel_futures=True)


def run_local(tasks, source, workers, done):
    """Compute the tasks on ``workers`` local processes (a :class:`LocalPool` started for them)."""
    pool = LocalPool(source, workers, warm=False)
    try:
        pool.run(tasks, done)
    finally:
        pool.close()


def run_dask(tasks, source, address, done):
    """Compute the tasks on the Dask cluster of the scheduler at ``address`` (the Source shipped once)."""
    distributed = require("distributed", "a Dask scheduler (--scheduler, DASK_SCHEDULER_ADDRESS)")
    Client, as_completed = distributed.Client, distributed.as_completed

    try:
        client = Client(address, set_as_default=False)
    except (OSError, TimeoutError) as exc:
        raise RuntimeError(
            f"cannot reach the Dask scheduler {address} ({exc}); start it, or run on local processes "
            "(--workers N, without --scheduler and DASK_SCHEDULER_ADDRESS)"
        ) from None
    n_done = 0
    # the client logs its failed reconnections with tracebacks; the loss is reported below in one line
    quiet = logging.getLogger("distributed.client")
    level = quiet.level
    quiet.setLevel(logging.CRITICAL)
    with contextlib.ExitStack() as stack, client:
        stack.callback(quiet.setLevel, level)
        src = client.scatter(source, broadcast=True, hash=False)  # shipped once per worker
        futs = client.map(
            compute_member_one_thread,
            tasks,
            source=src,
            pure=False,
            key=[f"shapediffs-member-{t['key'][:16]}-{i}" for i, t in enumerate(tasks)],
        )
        names = {f.key: t["name"] for f, t in zip(futs, tasks, strict=False)}
        try:
            for f in as_completed(futs, loop=client.loop):
                try:
                    res = f.result()
                except Exception as exc:
                    if _scheduler_gone(client, exc):
                        raise _scheduler_lost(address, n_done, len(tasks)) from None
                    raise _note(exc, names.get(f.key, "?"))  # noqa: B904 - the caught exception itself, with a note
                n_done += 1
                done(res)
        except BaseException:
            with contextlib.suppress(Exception):
                client.cancel(futs)
            raise


def _scheduler_gone(client, exc) -> bool:
    """Whether a future failed because the scheduler went away, not because of its task.

    A lost scheduler cancels the futures (or closes the connection) a moment before the
    client leaves the ``"running"`` state, so a cancelled future waits up to 5 s for it.
    """
    import asyncio
    import concurrent.futures

    from distributed.comm.core import CommClosedError

    if client.status != "running":
        return True
    if not isinstance(exc, (concurrent.futures.CancelledError, asyncio.CancelledError, CommClosedError)):
        return False
    deadline = time.monotonic() + 5.0
    while client.status == "running" and time.monotonic() < deadline:
        time.sleep(0.05)
    return client.status != "running" or isinstance(exc, CommClosedError)


def _scheduler_lost(address, n_done, n_tasks) -> RuntimeError:
    return RuntimeError(
        f"lost the connection to the Dask scheduler {address} ({n_done} of {n_tasks} shapes were reported done); "
        "the store is resumable: shapes already written are kept, so start the scheduler again and re-run the "
        "same command to resume, or re-run it on local processes (--workers N, without --scheduler and "
        "DASK_SCHEDULER_ADDRESS)"
    )
