"""Open a collection given either as a store or as a source.

The analyses' commands accept a store written by ``shapediffs compute``
(:mod:`shapediffs.store`) or, for convenience, a source (a folder of meshes or
a manifest, :mod:`shapediffs.sources`) whose differences are then computed in
memory (:func:`shapediffs.collection.compute_differences`).
:func:`open_collection` gives both the same face.
"""

from __future__ import annotations

import os

__all__ = ["OpenedCollection", "open_collection"]


class OpenedCollection:
    """Names, base, differences, correspondences and meshes of a store or a source.

    Attributes
    ----------
    location : str
        The store's location or the source's path.
    names : list of str
        Shape names in collection order.
    base : str
    kind : {"store", "source"}
    """

    def __init__(self, location, names, base, diffs, correspondence, mesh, kind):
        self.location = location
        self.names = list(names)
        self.base = base
        self._diffs = diffs
        self._corr = correspondence
        self._mesh = mesh
        self.kind = kind

    def differences(self):
        """The :class:`~shapediffs.collection.DifferenceSet` (computed on first use for a source)."""
        if callable(self._diffs):
            self._diffs = self._diffs()
        return self._diffs

    def correspondence(self, name):
        """``None`` (identical), an index array ``T: name -> base``, or a sparse fuzzy map."""
        return self._corr(name)

    def mesh(self, name):
        return self._mesh(name)

    def base_mesh(self):
        return self._mesh(self.base)


def open_collection(location, *, option: str = "lb-hat", k: int = 40, base: str | None = None,
                    maps: str = "given") -> OpenedCollection:
    """A store, or a source whose differences are computed in memory.

    Parameters
    ----------
    location : str
        A store (``shapediffs compute --store``) or a folder / manifest.
    option, k, base
        Used only for a source (:func:`shapediffs.collection.compute_differences`).
    maps : {"given", "estimate"}
        For a source: its own correspondences, or maps estimated by matching
        (:func:`shapediffs.sources.load_source`); a store's maps are those it
        was computed with, so ``"estimate"`` with a store is an error.

    Raises
    ------
    SourceError
        ``location`` is neither a store nor a source (the message gives both reasons).
    """
    from .store import StoreError, open_store

    try:
        st = open_store(location)
    except StoreError as exc:
        store_error = exc
    else:
        if maps != "given":
            raise StoreError(f"{st.location}: is a store, whose maps were fixed when it was computed; --maps "
                             f"{maps} applies to a source (recompute with `shapediffs compute SOURCE --maps {maps}`)")
        return OpenedCollection(st.location, st.names, st.base, st.differences, st.correspondence, st.mesh, "store")
    from .collection import compute_differences
    from .sources import SourceError, load_source

    try:
        src = load_source(location, base=base, maps=maps)
    except SourceError as exc:
        raise SourceError(f"{location}: neither a store ({store_error}) nor a source ({exc})") from None

    def diffs():
        names = src.names
        meshes = [src.mesh(n) for n in names]
        corr = [src.correspondence(n) for n in names]
        if src.kind == "identical":
            corr = None
        return compute_differences(meshes, base=src.base, correspondences=corr, option=option, k=k)

    if src.kind == "estimate":
        coll = OpenedCollection(os.fspath(src.path), src.names, src.base, diffs, None, src.mesh, "source")
        coll._corr = lambda name: coll.differences().maps[name]  # known once estimated
        return coll
    return OpenedCollection(os.fspath(src.path), src.names, src.base, diffs, src.correspondence, src.mesh, "source")
