"""The stores the explorer reads: what their completed entries hold, how the page names them, a second store.

:func:`completed_differences` reads the completed entries of a store made by ``shapediffs compute``
(read-only; an entry still being written, or corrupted, is skipped and named); :func:`store_label`
names a store without the machine's absolute paths; :class:`SecondStore` is the store given by
``serve STORE --second STORE2``: the matches of the first collection with it
(:func:`~shapediffs.analysis.multiple.invariant_multiple_analogies`, no cross map) and, for complete
collections of equal size, the best alignments (:func:`~shapediffs.analysis.alignment.align_pairwise` of
:meth:`shapediffs.opening.OpenedCollection.pairwise`, as ``shapediffs align``).
"""

from __future__ import annotations

import os
import threading

from ..analysis.weights import KindWeights
from ..store import DIFFERENCE_ARRAYS, StoreError, open_store
from .requests import RequestError

#: Leading LB functions compared by the alignment (``shapediffs align --block``'s default).
ALIGN_BLOCK = 20

__all__ = ["ALIGN_BLOCK", "SecondStore", "completed_differences", "store_label"]


def store_label(location: str) -> str:
    """How the explorer names a store to the page: its path relative to the working folder when
    inside it, else its folder name (no absolute path of the machine); a URL as given."""
    if "://" in location:
        return location
    path = os.path.abspath(location)
    try:
        rel = os.path.relpath(path)
    except ValueError:  # another drive
        rel = os.pardir
    return os.path.basename(path.rstrip(os.sep)) if rel.startswith(os.pardir) else rel


def completed_differences(store, retries: int = 3):
    """The differences of a store's completed entries only.

    Entries that fail verification (being written by a running ``compute``,
    interrupted, corrupted) are left out. An entry rewritten between the check
    and the read is retried.

    Returns
    -------
    (CollectionStore, DifferenceSet, skipped: dict name -> reason)
    """
    from ..matching.quality import score_text

    st = open_store(store)
    refused = st.refused
    last = None
    for _ in range(max(1, retries)):
        skipped, ok = {}, []
        for name in st.names:
            try:
                st.entry(name, names=DIFFERENCE_ARRAYS)
            except StoreError as exc:
                skipped[name] = (
                    f"refused by `shapediffs compute`: its estimated map was judged bad without ground truth "
                    f"(score {score_text(refused[name]['score'])})"
                    if name in refused
                    else str(exc)
                )
                continue
            ok.append(name)
        if len(ok) < 2:
            raise StoreError(
                f"{st.location}: {len(ok)} completed shape(s); the explorer needs at least two "
                f"(run `shapediffs compute SOURCE --store {st.location}`)"
            )
        try:
            return st, st.differences(ok), skipped
        except StoreError as exc:  # an entry changed under us: scan again
            last = exc
    raise last


class SecondStore:
    """A second store beside the explorer's, read on first use (thread-safe; caches filled under a lock).

    Parameters
    ----------
    location : str or path
        The store (opened now, so that a wrong one fails with the store's own message at start).
    """

    def __init__(self, location: str):
        self.location = location
        self.label = store_label(open_store(location).location)
        self._lock = threading.Lock()
        self._cache = {}

    def analogies(self, diffs, weights: KindWeights, *, location: str, complete: bool) -> dict:
        """The matches of the first collection with this one (no cross map; ``V``, ``R``, ``E``, ``O`` weighed by
        ``weights`` as ``shapediffs analogy STORE STORE2 --no-cross-map --*-weight``) and, for equal sizes, the
        best alignments (``V``, ``R``).

        ``diffs`` are the first collection's differences (from the store at ``location``; ``complete``: none
        of its entries left out).
        """
        from ..analysis.multiple import invariant_multiple_analogies

        key = ("analogies", weights)
        with self._lock:
            if key not in self._cache:
                st2, d2, skipped = self._read()
                for kind in weights.extra_kinds:
                    if kind not in d2.kinds:
                        raise RequestError(
                            f"the second store {self.label} has no {kind} differences: pick a facet without them"
                        )
                kw = dict(R1=diffs.conformal, R2=d2.conformal, names1=diffs.names, names2=d2.names)
                if weights.extrinsic:
                    kw.update(E1=diffs.extrinsic, E2=d2.extrinsic)
                if weights.offset:
                    kw.update(O1=(diffs.offset_area, diffs.offset_conformal), O2=(d2.offset_area, d2.offset_conformal))
                m = invariant_multiple_analogies(diffs.area, d2.area, weights=weights, **kw)
                res = {"second": self.label, "second_base": d2.base, "second_names": d2.names}
                res.update(skipped=sorted(skipped), weights=weights.to_dict(), **m.to_dict())
                res["matches"].sort(key=lambda r: (r["distance"] is None, r["distance"]))
                if "alignments" not in self._cache:
                    equal = complete and not skipped and len(diffs.names) == len(d2.names)
                    self._cache["alignments"] = self._alignments(location) if equal else None
                if self._cache["alignments"] is not None:
                    res["alignments"] = self._cache["alignments"]
                self._cache[key] = res
            return self._cache[key]

    def _read(self):
        """``(store, completed differences, skipped)``, read once (call under the lock)."""
        if "read" not in self._cache:
            self._cache["read"] = completed_differences(self.location)
        return self._cache["read"]

    def _alignments(self, location: str):
        """The three best alignments of the collection at ``location`` with this one (as `shapediffs align`),
        each pair's own differences: independent of the bases."""
        from ..analysis.alignment import align_pairwise
        from ..opening import open_collection

        pa = open_collection(location).pairwise(ALIGN_BLOCK)
        pb = open_collection(self.location).pairwise(ALIGN_BLOCK)
        al = align_pairwise(pa, pb, top=3, k=ALIGN_BLOCK).to_dict()["alignments"]
        for row in al:
            row.pop("permutation", None)
        return al

    def mesh(self, name):
        """A shape of this store, as stored (its completed shapes)."""
        with self._lock:
            st2, d2, _ = self._read()
        if not isinstance(name, str) or name not in d2.names:
            raise RequestError(f"no completed shape named {name!r} in the second store {self.label}")
        return st2.mesh(name)
