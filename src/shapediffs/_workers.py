"""Local worker processes: one BLAS thread each, started with ``spawn``.

Shared by the in-memory (:func:`shapediffs.collection.compute_differences`)
and the store (:func:`shapediffs.parallel.compute_store`) executors.
"""

from __future__ import annotations

import contextlib
import os
import re
import sys
import time
import weakref

#: environment variables that fix the thread count of BLAS / OpenMP libraries
BLAS_ENV = (
    "OMP_NUM_THREADS",
    "OPENBLAS_NUM_THREADS",
    "MKL_NUM_THREADS",
    "BLIS_NUM_THREADS",
    "VECLIB_MAXIMUM_THREADS",
    "NUMEXPR_NUM_THREADS",
)

_LIMITS = []


def default_workers() -> int:
    """Local worker processes by default: the number of CPUs."""
    return os.cpu_count() or 1


def limit_blas_threads(n: int = 1) -> None:
    """Pin this process's BLAS / OpenMP thread pools to ``n`` threads (worker initializer)."""
    for var in BLAS_ENV:
        os.environ[var] = str(n)
    import numpy  # noqa: F401  load the BLAS libraries first: threadpoolctl limits loaded ones
    import scipy.linalg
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


#: seconds between two checks of the worker watchdog that its parent is alive
WATCHDOG_PERIOD = 0.5
_PR_SET_PDEATHSIG = 1


def _die_with_parent(parent: int) -> None:
    """Make this worker end when the process ``parent`` goes, however it goes.

    Linux: the kernel sends SIGKILL when the parent dies (``prctl(PR_SET_PDEATHSIG)``);
    everywhere: a daemon thread checks every :data:`WATCHDOG_PERIOD` s that
    :func:`os.getppid` is still ``parent`` (a dead parent's children are adopted).
    """
    import signal
    import threading

    if sys.platform.startswith("linux"):
        import ctypes

        try:
            ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0)
        except (OSError, AttributeError):  # pragma: no cover - no prctl in this libc
            pass
    if os.getppid() != parent:  # the parent died before prctl took effect
        os._exit(1)

    def watch():
        while True:
            time.sleep(WATCHDOG_PERIOD)
            if os.getppid() != parent:
                os._exit(1)

    threading.Thread(target=watch, name="shapediffs-parent-watchdog", daemon=True).start()


def _worker_init(parent, started, initializer, initargs) -> None:
    """Initializer of every local worker: end with the parent, leave Ctrl-C to the parent
    (which stops the workers), count the started workers, then ``initializer(*initargs)``."""
    import signal

    _die_with_parent(parent)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    with started.get_lock():
        started.value += 1
    initializer(*initargs)


#: executor of each future submitted through :func:`submit` (to diagnose a broken pool)
_POOL_OF: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def process_pool(workers: int, initializer, initargs=(), warm=None):
    """A ``spawn`` :class:`~concurrent.futures.ProcessPoolExecutor` whose workers start
    with one BLAS thread and run ``initializer(*initargs)`` (which should call
    :func:`limit_blas_threads`).

    The workers end when this process ends, even by SIGKILL (see
    :func:`_die_with_parent`), and ignore SIGINT: on Ctrl-C (or SIGTERM turned into
    it, :func:`sigterm_as_interrupt`) :func:`drain` stops them.

    ``warm``: a no-argument picklable function submitted once per worker, so that
    the workers start (and import) now rather than at the first real task.
    """
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor

    ctx = mp.get_context("spawn")
    started = ctx.Value("i", 0)
    with single_thread_env():
        ex = ProcessPoolExecutor(
            max_workers=workers,
            mp_context=ctx,
            initializer=_worker_init,
            initargs=(os.getpid(), started, initializer, tuple(initargs)),
        )
        ex.shapediffs_started = started
        # the worker processes, kept to read their exit codes once the pool broke
        ex.shapediffs_processes = getattr(ex, "_processes", None)
        if warm is not None:
            for _ in range(workers):
                _POOL_OF[ex.submit(warm)] = ex
    return ex


def stop_pool(ex) -> None:
    """Stop a pool now: cancel what has not started and end its worker processes."""
    import contextlib

    ex.shutdown(wait=False, cancel_futures=True)
    procs = list((getattr(ex, "shapediffs_processes", None) or {}).values())
    for p in procs:
        with contextlib.suppress(Exception):
            p.terminate()
    for p in procs:
        with contextlib.suppress(Exception):
            p.join(5)
            if p.is_alive():
                p.kill()
                p.join(5)


@contextlib.contextmanager
def sigterm_as_interrupt():
    """Within the block, SIGTERM raises :class:`KeyboardInterrupt` in the main thread, so a
    terminated run shuts down (workers stopped, locks released) as on Ctrl-C.  Does
    nothing outside the main thread."""
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum, frame):
        raise KeyboardInterrupt

    old = signal.signal(signal.SIGTERM, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, old)


def _main_unguarded() -> bool:
    """Whether the main module is a script whose top level would run again in a spawned
    worker: a file without an ``if __name__ == "__main__":`` guard."""
    main = sys.modules.get("__main__")
    path = getattr(main, "__file__", None)
    if not path or getattr(main, "__spec__", None) is not None:  # interactive, or `python -m`
        return False
    try:
        with open(path, encoding="utf-8", errors="replace") as fh:
            text = fh.read()
    except OSError:
        return False
    return re.search(r"""__name__\s*==\s*['"]__main__['"]""", text) is None


def _why_died(ex) -> str:
    """What the exit codes of a broken pool's workers say."""
    import signal

    codes = []
    for p in list((getattr(ex, "shapediffs_processes", None) or {}).values()):
        code = p.exitcode
        if code is None:
            continue
        if code < 0:
            try:
                codes.append(f"killed by {signal.Signals(-code).name}")
            except ValueError:
                codes.append(f"killed by signal {-code}")
        elif code > 0:
            codes.append(f"exited with code {code}")
    # the first worker to die broke the pool; the pool then terminated the others (SIGTERM)
    first = [c for c in codes if c != "killed by SIGTERM"] or codes
    return f" ({first[0]})" if first else ""


def _broken(ex, exc, name=None, died: str = "") -> RuntimeError:
    """The error for a pool whose worker died: why, as far as the parent can tell."""
    started = getattr(ex, "shapediffs_started", None)
    never_started = started is not None and started.value == 0
    why = _why_died(ex)
    if never_started and _main_unguarded():
        return RuntimeError(
            "the worker processes died while starting" + why + ": this script's top-level code runs again in "
            "every worker (they are started with spawn, which re-imports the main module); put it under "
            '`if __name__ == "__main__":`, or run with one worker'
        )
    if never_started:
        return RuntimeError(
            "the worker processes died while starting" + why + " (the error a worker printed, if any, is "
            "above; SIGKILL usually means out of memory); " + (died or "run with one worker")
        )
    what = f" while computing {name!r}" if name is not None else ""
    return RuntimeError(f"a worker process died{why or ' (killed, or out of memory)'}{what}; {died}")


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
    pools = {id(p): p for p in (_POOL_OF.get(f) for f in futs) if p is not None}
    try:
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
                        raise _broken(_POOL_OF.get(f), exc, name, died) from exc
                    raise note_shape(exc, name, note)
                done(f.result())
    except BaseException as exc:
        if not isinstance(exc, Exception):  # Ctrl-C, SIGTERM, SystemExit: stop the workers now
            for p in pools.values():
                stop_pool(p)
        raise


def note_shape(exc: BaseException, name: str, extra: str = "") -> BaseException:
    """``exc`` with a note naming the shape it was raised for (Python >= 3.11)."""
    if hasattr(exc, "add_note"):
        exc.add_note(f"(while computing shape {name!r}{extra})")
    return exc


def submit(ex, fn, arg):
    """``ex.submit(fn, arg)``, with a clear error when the workers died before any task."""
    from concurrent.futures.process import BrokenProcessPool

    try:
        fut = ex.submit(fn, arg)
    except BrokenProcessPool as exc:
        raise _broken(ex, exc) from exc
    _POOL_OF[fut] = ex
    return fut
