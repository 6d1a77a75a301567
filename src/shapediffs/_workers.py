"""Local worker processes: one BLAS thread each, started with ``spawn``.

Shared by the in-memory (:func:`shapediffs.collection.compute_differences`)
and the store (:func:`shapediffs.parallel.compute_store`) executors.
"""

from __future__ import annotations

import contextlib
import os

#: environment variables that fix the thread count of BLAS / OpenMP libraries
BLAS_ENV = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "BLIS_NUM_THREADS",
            "VECLIB_MAXIMUM_THREADS", "NUMEXPR_NUM_THREADS")

_LIMITS = []


def default_workers() -> int:
    """Local worker processes by default: the number of CPUs."""
    return os.cpu_count() or 1


def limit_blas_threads(n: int = 1) -> None:
    """Pin this process's BLAS / OpenMP thread pools to ``n`` threads (worker initializer)."""
    for var in BLAS_ENV:
        os.environ[var] = str(n)
    import numpy  # noqa: F401  load the BLAS libraries first: threadpoolctl limits loaded ones
    import scipy.linalg  # noqa: F401
    import scipy.sparse.linalg  # noqa: F401
    from threadpoolctl import threadpool_limits

    _LIMITS.append(threadpool_limits(limits=n))


@contextlib.contextmanager
def single_thread_env():
    """Children spawned inside this block start with one BLAS thread."""
    old = {v: os.environ.get(v) for v in BLAS_ENV}
    for v in BLAS_ENV:
        os.environ[v] = "1"
    try:
        yield
    finally:
        for v, val in old.items():
            if val is None:
                os.environ.pop(v, None)
            else:
                os.environ[v] = val


def process_pool(workers: int, initializer, initargs=(), warm=None):
    """A ``spawn`` :class:`~concurrent.futures.ProcessPoolExecutor` whose workers start
    with one BLAS thread and run ``initializer(*initargs)`` (which should call
    :func:`limit_blas_threads`).

    ``warm``: a no-argument picklable function submitted once per worker, so that
    the workers start (and import) now rather than at the first real task.
    """
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor

    with single_thread_env():
        ex = ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn"),
                                 initializer=initializer, initargs=tuple(initargs))
        if warm is not None:
            for _ in range(workers):
                ex.submit(warm)
    return ex


def drain(futs: dict, done, died: str, note: str = "") -> None:
    """Collect futures as they finish; on the first failure cancel the rest and raise.

    Parameters
    ----------
    futs : dict
        Future -> shape name.
    done : callable
        Called with each result, in completion order.
    died : str
        What to tell the user when a worker process died (killed, out of memory),
        after "a worker process died ... while computing NAME; ".
    note : str
        Appended to the note naming the shape on a task's exception.

    Raises
    ------
    RuntimeError
        A worker process died.
    Exception
        A task's own exception, with a note naming the shape.
    """
    from concurrent.futures import FIRST_COMPLETED, wait
    from concurrent.futures.process import BrokenProcessPool

    pending = set(futs)
    while pending:
        # FIRST_COMPLETED, not FIRST_EXCEPTION: the latter returns only when every task is
        # done (if none fails), so results -- and the progress bar -- would all come at the end
        finished, pending = wait(pending, return_when=FIRST_COMPLETED)
        for f in finished:
            exc = f.exception()
            if exc is not None:
                for g in pending:
                    g.cancel()
                name = futs[f]
                if isinstance(exc, BrokenProcessPool):
                    raise RuntimeError(f"a worker process died (killed, or out of memory) while computing "
                                       f"{name!r}; {died}") from exc
                raise note_shape(exc, name, note)
            done(f.result())


def note_shape(exc: BaseException, name: str, extra: str = "") -> BaseException:
    """``exc`` with a note naming the shape it was raised for (Python >= 3.11)."""
    if hasattr(exc, "add_note"):
        exc.add_note(f"(while computing shape {name!r}{extra})")
    return exc


def submit(ex, fn, arg):
    """``ex.submit(fn, arg)``, with a clear error when the workers died before any task."""
    from concurrent.futures.process import BrokenProcessPool

    try:
        return ex.submit(fn, arg)
    except BrokenProcessPool as exc:
        raise RuntimeError(
            "the worker processes died before their first task; in a script, keep its top-level code under "
            "`if __name__ == \"__main__\":` (workers are started with spawn, which re-imports the main module), "
            "or run with one worker"
        ) from exc
