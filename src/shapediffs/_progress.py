"""The one way progress is shown, on stderr: a bar for counted work, a ticker for one long step.

:func:`bar` (tqdm) counts shapes done of a total, with the time left; :func:`busy` says that
one long in-memory step runs, with its elapsed time (ticking on a terminal, one line at the
start and one at the end otherwise).
"""

from __future__ import annotations

import contextlib
import sys
import threading
import time

__all__ = ["bar", "busy"]


def bar(total: int, desc: str, *, enabled: bool = True, unit: str = "shape", leave: bool = True):
    """A progress bar on stderr for ``total`` items (``update(1)`` per item; ``close()`` at the end)."""
    from tqdm.auto import tqdm

    return tqdm(
        total=total, desc=desc, unit=unit, disable=not enabled, file=sys.stderr, dynamic_ncols=True, leave=leave
    )


@contextlib.contextmanager
def busy(what: str):
    """Say on stderr that the step ``what`` runs, with its elapsed time (ticking on a terminal)."""
    t0 = time.perf_counter()
    err = sys.stderr
    tty = err.isatty()
    stop = threading.Event()

    def tick():
        while not stop.wait(0.5):
            err.write(f"\r{what}: {time.perf_counter() - t0:.0f} s")
            err.flush()

    thread = threading.Thread(target=tick, daemon=True) if tty else None
    if thread is None:
        err.write(f"{what} ...\n")
    else:
        thread.start()
    try:
        yield
    finally:
        stop.set()
        if thread is not None:
            thread.join()
        err.write(f"{chr(13) if tty else ''}{what}: done in {time.perf_counter() - t0:.1f} s\n")
        err.flush()
