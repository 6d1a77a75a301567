"""Open a collection given either as a store or as a source.

The analyses' commands accept a store written by ``shapediffs compute``
(:mod:`shapediffs.store`) or, for convenience, a source (a folder of meshes or
a manifest, :mod:`shapediffs.sources`) whose differences are then computed in
memory (:func:`shapediffs.collection.compute_differences`).
:func:`open_collection` gives both the same face.
"""

from __future__ import annotations

import contextlib
import os
import warnings

import numpy as np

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
    origin : {"store", "source"}
        Where the differences come from: read from a store, or computed in memory from a source.
    basis : str
        The basis of the differences (``"auto"`` resolved).
    correspondence_kind : str
        ``"identical"``, ``"p2p"``, ``"template"``, ``"fuzzy"`` or ``"estimate"``.
    limit : bool
        The differences are to the limit shape of a map network (``compute --base limit``), drawn on
        ``base`` (:mod:`shapediffs.parallel.limit`).
    """

    def __init__(
        self,
        location,
        names,
        base,
        diffs,
        correspondence,
        mesh,
        origin,
        basis,
        correspondence_kind,
        pairwise=None,
        *,
        limit=False,
    ):
        self.location = location
        self.limit = bool(limit)
        self._pairwise = pairwise
        self.basis = basis
        self.correspondence_kind = correspondence_kind
        self.names = list(names)
        self.base = base
        self._diffs = diffs
        self._corr = correspondence
        self._mesh = mesh
        self.origin = origin

    def differences(self):
        """The :class:`~shapediffs.difference_sets.DifferenceSet` (computed on first use for a source)."""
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

    def pairwise(self, k: int | None = None, *, pairs=None, extrinsic: bool = False, offset: bool = False):
        """:class:`~shapediffs.difference_sets.PairwiseDifferences` of every ordered pair of shapes (Section 7.3).

        Each pair ``(N_i, N_j)`` gets the differences of the map between the
        two shapes themselves, ``N_i`` the base in the first ``k`` functions
        of its own LB basis (default and at most: the collection's ``k``),
        the member side as the collection's basis (``lb``: its LB basis of
        ``k_target`` functions; ``lb-hat`` and ``hat``: its hat basis).  No
        result depends on which shape is the collection's base.  The map
        ``T: N_j -> N_i`` is

        * the identity for one tessellation;
        * for a template source, the two template files composed directly;
        * otherwise (p2p, template store, estimated maps) through the base:
          :func:`~shapediffs.pairwise.through_base_pair_map` of the shapes'
          maps to the base.

        Fuzzy maps are refused.  ``pairs``: only these ordered pairs of
        indices (the others NaN).  ``extrinsic``: also each pair's extrinsic difference
        (computed from the two meshes: a store need not hold the extrinsic kind); ``offset``: likewise
        both offset-surface differences (:mod:`shapediffs.offset`).
        """
        return self._pairwise(k, pairs, dict(extrinsic=extrinsic, offset=offset))

    def basis_note(self) -> str:
        """One line naming the basis and why (:func:`shapediffs.collection.basis_note`), or the limit
        shape and the member it is drawn on (:func:`shapediffs.collection.limit_note`)."""
        from .collection import basis_note, limit_note

        return limit_note(self.base) if self.limit else basis_note(self.basis, self.correspondence_kind)


#: The kinds a source's differences are computed with in memory unless asked otherwise: the paper's two and
#: the extrinsic one that synthesis and the analogies use (an LB basis on the base; basis hat: the first two).
SOURCE_KINDS = ("area", "conformal", "extrinsic")


def open_collection(
    location,
    *,
    basis: str = "auto",
    k: int = 64,
    base: str | None = None,
    maps: str = "given",
    progress: bool = False,
    kinds: tuple = SOURCE_KINDS,
    faithful: bool = True,
) -> OpenedCollection:
    """A store, or a source whose differences are computed in memory.

    Parameters
    ----------
    location : str
        A store (``shapediffs compute --store``) or a folder / manifest.
    basis, k, base, kinds
        Used only for a source (:func:`shapediffs.collection.compute_differences`;
        ``"auto"``: ``"lb-hat"`` for one tessellation, ``"lb"`` for maps; ``kinds``:
        ``DifferenceOptions.kinds``, reduced to area and conformal for basis ``"hat"``);
        a store holds the kinds it was computed with.
    progress : bool
        Progress bars on stderr while a source is read and its differences computed.
        The meshes' :class:`~shapediffs.mesh.MeshWarning` s come as one summary.
    maps : {"given", "estimate"}
        For a source: its own correspondences, or maps estimated by matching
        (:func:`shapediffs.sources.load_source`); a store's maps are those it
        was computed with, so ``"estimate"`` with a store is an error.
    faithful : bool
        For a source whose maps are estimated: end each with the faithful refinement
        (``DifferenceOptions.faithful = FaithfulOptions()``, the default; docs/faithful.md), or (False)
        keep the spectral maps (``DifferenceOptions.faithful = None``); False with a store is an error.

    Raises
    ------
    SourceError
        ``location`` is neither a store nor a source (the message gives both reasons).
    """
    from .store import StoreError, normalize_location, open_store, read_metadata

    try:
        st = open_store(location)
    except StoreError as exc:
        # no store there at all: do not suggest writing a store into what may be a data folder
        store_error = exc if read_metadata(normalize_location(location)) is not None else None
    else:
        if not faithful:
            raise StoreError(
                f"{st.location}: is a store, whose maps were fixed when it was computed; --no-faithful applies "
                "to a source with --maps estimate (recompute with `shapediffs compute SOURCE --maps estimate "
                "--no-faithful`)"
            )
        if maps != "given":
            raise StoreError(
                f"{st.location}: is a store, whose maps were fixed when it was computed; --maps "
                f"{maps} applies to a source (recompute with `shapediffs compute SOURCE --maps {maps}`)"
            )
        return OpenedCollection(
            st.location,
            st.names,
            st.base,
            st.differences,
            st.correspondence,
            st.mesh,
            "store",
            st.parameters["basis"],
            st.metadata["correspondence"],
            pairwise=lambda kk, pairs, extra: _store_pairwise(st, kk, pairs, extra),
            limit=bool(st.metadata.get("limit")),
        )
    from .collection import resolve_basis

    src = _load_source(location, base, maps, store_error)
    mem = _InMemory(src, resolve_basis(basis, src.correspondence_kind), k, progress, kinds, faithful)
    return OpenedCollection(
        os.fspath(src.path),
        src.names,
        src.base,
        mem.differences,
        mem.correspondence,
        src.mesh,
        "source",
        mem.basis,
        src.correspondence_kind,
        pairwise=mem.pairwise,
    )


def _load_source(location, base, maps, store_error):
    """The source at ``location``, or a SourceError saying why it is neither a store nor a source."""
    from .sources import SourceError, load_source

    try:
        return load_source(location, base=base, maps=maps)
    except SourceError as exc:
        if store_error is not None:
            raise SourceError(f"{location}: neither a store ({store_error}) nor a source ({exc})") from None
        hint = (
            "give a store written by `shapediffs compute SOURCE --store build/NAME.zarr`, or a folder of meshes "
            "or a manifest"
        )
        if not os.path.exists(location):
            raise SourceError(
                f"{location}: no such store or source (current directory: {os.getcwd()}); {hint}"
            ) from None
        raise SourceError(f"{location}: not a store, and not a source ({exc}); {hint}") from None


class _InMemory:
    """A source's differences, maps and pairwise differences, computed in memory on first use."""

    def __init__(self, src, basis, k, progress, kinds, faithful):
        self.src, self.basis, self.k, self.progress, self.faithful = src, basis, k, progress, faithful
        self.kinds = ("area", "conformal") if basis == "hat" else tuple(kinds)
        self._diffs = None

    def differences(self):
        """The :class:`~shapediffs.difference_sets.DifferenceSet`; the meshes' warnings come as one summary."""
        if self._diffs is not None:
            return self._diffs
        from ._progress import bar
        from .collection import compute_differences, mesh_warning_summary
        from .matching.faithful import FaithfulOptions
        from .mesh import MeshWarning
        from .parallel.member import faults_by_name, rewarn

        src, names = self.src, self.src.names
        with warnings.catch_warnings(record=True) as caught:  # one summary instead of one warning per mesh
            warnings.simplefilter("always", MeshWarning)
            meshes, corr = [], []
            with contextlib.closing(bar(len(names), "reading", enabled=self.progress, leave=False)) as reading:
                for n in names:
                    meshes.append(src.mesh(n))
                    corr.append(src.correspondence(n))
                    reading.update(1)
        rewarn([w for w in caught if not issubclass(w.category, MeshWarning)])
        faults = faults_by_name(src, caught)
        if faults:
            warnings.warn(
                mesh_warning_summary(faults, len(names), where=os.fspath(src.path)), MeshWarning, stacklevel=2
            )
        self._diffs = compute_differences(
            meshes,
            base=src.base,
            correspondences=None if src.correspondence_kind == "identical" else corr,
            basis=self.basis,
            k=self.k,
            kinds=self.kinds,
            faithful=FaithfulOptions() if self.faithful else None,
            progress=self.progress,
        )
        return self._diffs

    def correspondence(self, name):
        """A shape's map to the base: the source's, or (estimated maps) known once they are estimated."""
        if self.src.correspondence_kind == "estimate":
            return self.differences().maps[name]
        return self.src.correspondence(name)

    def pairwise(self, block, pairs, extra):
        """:meth:`OpenedCollection.pairwise` of a source (``extra``: its ``extrinsic`` and ``offset`` keywords)."""
        from .pairwise import source_pair_map, through_base_pair_map

        src, names = self.src, list(self.src.names)
        if src.correspondence_kind == "estimate":
            pair_map = through_base_pair_map(src.mesh(src.base).vertices, lambda i: self.correspondence(names[i]))
        else:
            pair_map = source_pair_map(src)
        shapes = [(src.mesh(n), None) for n in names]
        return _pairwise(shapes, pair_map, self.basis, self.k, None, block, pairs, extra)


def _pairwise(shapes, pair_map, basis, k, k_target, block, pairs, extra, solver="auto"):
    """Pairwise differences of ``shapes`` (``(mesh, operators or None)``) as a collection of
    basis ``basis`` with ``k`` base and ``k_target`` member functions (default ``3 k``, as
    :class:`~shapediffs.collection.DifferenceOptions`), the base side cut to ``block``; ``extra``:
    the ``extrinsic`` and ``offset`` keywords of :func:`~shapediffs.difference_sets.pairwise_differences`."""
    from .bases import lb_basis
    from .difference_sets import pairwise_differences

    kb = int(k) if block is None else min(int(block), int(k))
    opt = "lb" if basis == "lb" else "lb-hat"
    size = (int(k_target) if k_target is not None else 3 * int(k)) if opt == "lb" else kb
    bases = [lb_basis(m, min(size, m.n_vertices - 1), operators=ops, solver=solver) for m, ops in shapes]
    names = [m.name for m, _ in shapes]
    return pairwise_differences(bases, pair_map, names, k=kb, basis=opt, pairs=pairs, **extra)


def _store_pairwise(st, block, pairs, extra):
    """:meth:`OpenedCollection.pairwise` of a store: each shape's LB basis from its stored mesh and operators."""
    from .pairwise import through_base_pair_map

    p = st.parameters
    kind = st.metadata["correspondence"]
    if kind == "fuzzy":
        raise ValueError(f"{st.location}: pairwise differences need point maps; this store's maps are fuzzy")
    names, base = st.names, st.base
    shapes = [(st.mesh(n), st.basis().operators if n == base else st.operators(n)) for n in names]
    if kind == "identical":

        def pair_map(i, j):
            return np.arange(shapes[j][0].n_vertices, dtype=np.int64)
    else:

        def corr(i):
            return np.arange(shapes[i][0].n_vertices) if names[i] == base else st.correspondence(names[i])

        pair_map = through_base_pair_map(st.base_mesh().vertices, corr)
    k = p["k"] if p.get("k") is not None else (block or 20)
    basis, kt, solver = p["basis"], p.get("k_target"), p.get("solver", "auto")
    return _pairwise(shapes, pair_map, basis, k, kt, block, pairs, extra, solver=solver)
