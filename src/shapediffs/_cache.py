"""The one small in-memory cache: least recently used, safe to use from several threads."""

from __future__ import annotations

import threading
from collections import OrderedDict
from collections.abc import Callable, Hashable

__all__ = ["LockedLRU"]


class LockedLRU:
    """A least-recently-used cache of at most ``maxsize`` values, with a lock.

    :meth:`get` returns the value of ``key``, made by ``make()`` when it is not
    cached. The lock guards the bookkeeping only: ``make`` runs outside it (it
    may take long), so two threads missing the same key at once both make a
    value and the first one stored is kept and returned to both.
    """

    def __init__(self, maxsize: int):
        if maxsize < 1:
            raise ValueError(f"maxsize must be >= 1, got {maxsize}")
        self.maxsize = int(maxsize)
        self._values: OrderedDict = OrderedDict()
        self._lock = threading.Lock()

    def get(self, key: Hashable, make: Callable[[], object]):
        with self._lock:
            if key in self._values:
                self._values.move_to_end(key)
                return self._values[key]
        value = make()
        with self._lock:
            value = self._values.setdefault(key, value)
            self._values.move_to_end(key)
            while len(self._values) > self.maxsize:
                self._values.popitem(last=False)
            return value

    def __len__(self) -> int:
        with self._lock:
            return len(self._values)

    def clear(self) -> None:
        with self._lock:
            self._values.clear()
