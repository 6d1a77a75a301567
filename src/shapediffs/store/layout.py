"""A collection in a store: base and member entries from computed objects and back, :class:`CollectionStore`.

The store's layout is described in :mod:`shapediffs.store`.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from ..difference_sets import STORED_KINDS, extra_kinds
from .entries import (
    FORMAT,
    FORMAT_VERSION,
    META,
    InvalidEntry,
    StoreError,
    get_matrix,
    normalize_location,
    open_group,
    put_matrix,
    read_entry,
)

# ---------------------------------------------------------------------------
# conversions between computed objects and entries
# ---------------------------------------------------------------------------


def _mesh_arrays(mesh, arrays):
    arrays["vertices"] = np.asarray(mesh.vertices, dtype=np.float64)
    arrays["faces"] = np.asarray(mesh.faces, dtype=np.int64)


def _operator_arrays(ops, arrays, attrs):
    W = sp.csr_matrix(ops.stiffness, dtype=np.float64, copy=True)
    W.sum_duplicates()
    W.sort_indices()
    arrays["W_data"] = W.data
    arrays["W_indices"] = W.indices.astype(np.int64)
    arrays["W_indptr"] = W.indptr.astype(np.int64)
    arrays["A"] = np.asarray(ops.mass_diagonal, dtype=np.float64)
    attrs["operators"] = {"laplacian": ops.laplacian, "lumping": ops.lumping, "reasons": list(ops.reasons)}


def operators_from(arrays, attrs):
    """:class:`~shapediffs.operators.Operators` from an entry's arrays."""
    from ..operators import Operators

    n = arrays["A"].size
    W = sp.csr_matrix((arrays["W_data"], arrays["W_indices"], arrays["W_indptr"]), shape=(n, n))
    A = sp.diags(arrays["A"], format="csr")
    o = attrs["operators"]
    return Operators(W, A, o["laplacian"], o["lumping"], tuple(o.get("reasons", ())))


def mesh_from(arrays, name):
    from ..mesh import Mesh

    return Mesh(arrays["vertices"], arrays["faces"], name=name, validate=False)


def base_entry(basis, match_basis=None):
    """Arrays and attributes of the base entry of a basis (LB or hat).

    ``match_basis``: the base's LB basis for matching when maps are estimated
    (:func:`shapediffs.collection.base_bases`); its eigenpairs are stored in
    place of the basis' own (which are its first ``size``), attribute
    ``match_size`` their count.
    """
    arrays, attrs = {}, {"name": basis.mesh.name, "family": basis.family, "size": int(basis.size)}
    _mesh_arrays(basis.mesh, arrays)
    _operator_arrays(basis.operators, arrays, attrs)
    lb = match_basis if match_basis is not None else basis if basis.family == "lb" else None
    if lb is not None:
        arrays["eigenvalues"] = lb.eigenvalues
        arrays["eigenvectors"] = lb.eigenvectors
        info = {k: v for k, v in getattr(lb, "info", {}).items() if isinstance(v, (str, int, float, bool))}
        attrs["solver"] = info
    if match_basis is not None:
        attrs["match_size"] = int(match_basis.size)
    return arrays, attrs


def basis_from(arrays, attrs):
    """The base :class:`~shapediffs.bases.Basis` of a base entry."""
    from ..bases import HatBasis, LBBasis

    mesh = mesh_from(arrays, attrs["name"])
    ops = operators_from(arrays, attrs)
    if attrs["family"] == "lb":
        k = int(attrs["size"])
        return LBBasis(mesh, ops, arrays["eigenvalues"][:k], arrays["eigenvectors"][:, :k], info={"store": True})
    return HatBasis(mesh, ops)


def match_basis_from(arrays, attrs):
    """The base's LB basis for matching of a base entry (``None`` when maps are not estimated)."""
    from ..bases import LBBasis

    if "match_size" not in attrs:
        return None
    return LBBasis(
        mesh_from(arrays, attrs["name"]),
        operators_from(arrays, attrs),
        arrays["eigenvalues"],
        arrays["eigenvectors"],
        info={"store": True},
    )


def member_entry(name, mesh, V, R, fmap, correspondence, *, basis, estimated=None, extra=None, quality=None):
    """Arrays and attributes of one member entry.

    ``estimated``: for a map estimated by matching, its per-stage seconds
    (the entry's correspondence is then ``"estimate"``: ``T`` as for p2p, or ``P`` as for fuzzy
    when the estimate is a vertex-to-point map).
    ``extra``: kind -> :class:`~shapediffs.differences.ShapeDifference` of the kinds beyond area and
    conformal (``DifferenceOptions.kinds``: a Laplace-Beltrami base), each stored as ``<kind> (k, k)``.
    ``quality``: the estimated map's ground-truth-free quality
    (:meth:`~shapediffs.matching.quality.MapQuality.to_dict`), kept as the attribute ``quality``.
    """
    arrays, attrs = {}, {"name": name, "basis": basis, "n_vertices": int(mesh.n_vertices)}
    _mesh_arrays(mesh, arrays)
    target = fmap.target
    _operator_arrays(target.operators, arrays, attrs)
    if target.family == "lb":
        arrays["eigenvalues"] = target.eigenvalues
        arrays["eigenvectors"] = target.eigenvectors
    if target.family == "hat":
        # F = P Phi_base (or P for basis hat) is the correspondence itself in the base's
        # basis: kept in factored form (the correspondence below and the base entry) and
        # rebuilt bit for bit by CollectionStore.functional_map; dense, it would be
        # n_shape x k floats per shape (7 MB at 14K vertices, k = 64), most of the store
        attrs["fmap"] = "factored"
    else:
        put_matrix(arrays, attrs, "fmap", fmap.matrix)
    if basis == "hat":
        put_matrix(arrays, attrs, "area", sp.csr_matrix(V.matrix) if sp.issparse(V.matrix) else V.dense)
        from ..differences import gram

        put_matrix(arrays, attrs, "conformal_gram", R.gram if R.gram is not None else gram(fmap, "conformal"))
    else:
        arrays["area"] = np.asarray(V.dense, dtype=np.float64)
        arrays["conformal"] = np.asarray(R.dense, dtype=np.float64)
    for kind, D in (extra or {}).items():
        arrays[kind] = np.asarray(D.dense, dtype=np.float64)
    if correspondence is None:
        attrs["correspondence"] = "identical"
    elif sp.issparse(correspondence):
        attrs["correspondence"] = "fuzzy" if estimated is None else "estimate"
        put_matrix(arrays, attrs, "P", correspondence)
    else:
        attrs["correspondence"] = "p2p" if estimated is None else "estimate"
        arrays["T"] = np.asarray(correspondence, dtype=np.int64)
    if estimated is not None:
        attrs["match_seconds"] = {str(k): round(float(v), 4) for k, v in estimated.items()}
    if quality is not None:
        attrs["quality"] = dict(quality)
    return arrays, attrs


def _correspondence(arrays, attrs):
    correspondence = attrs.get("correspondence")
    if correspondence == "fuzzy" or (correspondence == "estimate" and "T" not in arrays):
        return get_matrix(arrays, attrs, "P")  # an estimated vertex-to-point map is stored as P
    if correspondence in ("p2p", "estimate"):
        return arrays["T"]
    return None


#: The kinds beyond area and conformal an entry may hold, one ``(k, k)`` array each, named by the kind.
EXTRA_KINDS = tuple(k for k in STORED_KINDS if k not in ("area", "conformal"))

#: Arrays :func:`differences_from` and :func:`extra_from` need (the rest of an entry is not read).
DIFFERENCE_ARRAYS = (
    "area",
    "conformal",
    *EXTRA_KINDS,
    "area_data",
    "area_indices",
    "area_indptr",
    "conformal_gram",
    "conformal_gram_data",
    "conformal_gram_indices",
    "conformal_gram_indptr",
)


def extra_from(arrays, basis, name) -> dict:
    """Kind -> :class:`~shapediffs.differences.ShapeDifference` of the kinds beyond area and conformal a member
    entry holds (none for a hat base, or kinds not asked when it was computed)."""
    from ..differences import ShapeDifference

    return {kind: ShapeDifference(arrays[kind], kind, basis, target=name) for kind in EXTRA_KINDS if kind in arrays}


def differences_from(arrays, attrs, basis, name):
    """``(V, R)`` :class:`~shapediffs.differences.ShapeDifference` of a member entry."""
    from ..differences import ShapeDifference, difference_from_gram

    if "conformal_gram" in attrs.get("sparse", {}) or "conformal_gram" in arrays:
        V = get_matrix(arrays, attrs, "area")
        K = get_matrix(arrays, attrs, "conformal_gram")
        return (
            ShapeDifference(V, "area", basis, target=name),
            difference_from_gram(basis, "conformal", K, target=name),
        )
    return (
        ShapeDifference(arrays["area"], "area", basis, target=name),
        ShapeDifference(arrays["conformal"], "conformal", basis, target=name),
    )


# ---------------------------------------------------------------------------
# reading a store
# ---------------------------------------------------------------------------


def read_metadata(location) -> dict | None:
    """The collection metadata of a store, ``None`` if there is no store there."""
    try:
        root = open_group(location, mode="r")
    except Exception:
        return None
    meta = root.attrs.get(META)
    return dict(meta) if isinstance(meta, dict) else None


class CollectionStore:
    """A store opened for reading (:func:`open_store`).

    Attributes
    ----------
    location : str
    metadata : dict
        The collection metadata (see the module docstring).
    names : list of str
        Shape names in collection order.
    base : str
        The base shape's name.
    parameters : dict
        basis, k, k_target, laplacian, mass, solver.
    """

    def __init__(self, location, metadata):
        self.location = location
        self.metadata = metadata
        self._base = None
        self._cache = {}

    def __repr__(self):
        return f"CollectionStore({self.location!r}, {len(self.names)} shapes, base={self.base!r})"

    @property
    def names(self) -> list:
        return list(self.metadata["names"])

    @property
    def base(self) -> str:
        return self.metadata["base"]

    @property
    def parameters(self) -> dict:
        return dict(self.metadata["parameters"])

    @property
    def refused(self) -> dict:
        """Name -> ``{"score", "network"}`` of the members the last ``compute`` refused (their estimated maps
        judged bad without ground truth, not written; ``network``: the map came through the map network)."""
        return dict(self.metadata.get("refused", {}))

    def _path(self, name):
        keys = self.metadata["keys"]
        if name not in keys:
            raise KeyError(
                f"no shape named {name!r} in store {self.location} (shapes: {', '.join(self.names[:8])}"
                f"{', ...' if len(self.names) > 8 else ''})"
            )
        return f"shapes/{keys[name]}"

    def _base_entry(self):
        if self._base is None:
            try:
                got = read_entry(self.location, "base")
            except InvalidEntry as exc:
                raise StoreError(
                    f"{self.location}: the base entry is {exc.reason}; re-run `shapediffs compute` with this --store "
                    "to recompute it"
                ) from None
            if got[1].get("name") != self.base:
                raise StoreError(
                    f"{self.location}: the base entry is that of shape {got[1].get('name')!r}, the store's base is "
                    f"{self.base!r} (entries were moved or copied between stores); re-run `shapediffs compute` with "
                    "this --store to recompute it"
                )
            self._base = got
        return self._base

    def entry(self, name, names=None):
        """Verified ``(arrays, attrs, record)`` of a shape (:class:`StoreError` if invalid).

        ``names``: only these arrays (see :func:`read_entry`); default all."""
        path = self._path(name)
        try:
            got = read_entry(self.location, path, names=names)
        except InvalidEntry as exc:
            raise StoreError(
                f"{self.location}: shape {name!r} ({path}) is {exc.reason}; re-run `shapediffs compute` with this "
                "--store to (re)compute it"
            ) from None
        why = self._foreign(name, got[1], got[2])
        if why is not None:
            raise StoreError(
                f"{self.location}: shape {name!r} ({path}) {why}; re-run `shapediffs compute` with this --store "
                "to recompute it"
            )
        return got

    def _foreign(self, name, attrs, record):
        """Why a verified entry read for shape ``name`` is not that shape's (``None``: it is)."""
        owner = attrs.get("name")
        if owner != name:
            return f"holds the entry of another shape ({owner!r}: entries were moved or copied between shapes)"
        if record.get("base_checksum") != self._base_entry()[2]["checksum"]:
            return "was computed against another base entry"
        return None

    def status(self) -> dict:
        """Name -> ``None`` (valid) or the reason the entry is not usable."""
        try:
            self._base_entry()
        except StoreError:
            return {n: "base entry invalid" for n in self.names}
        out = {}
        for n in self.names:
            try:
                _, attrs, rec = read_entry(self.location, self._path(n))
                out[n] = self._foreign(n, attrs, rec)
            except InvalidEntry as exc:
                out[n] = exc.reason
        return out

    def _refused_message(self, refused: dict, n_bad: int, n_shapes: int) -> str:
        """Why the store is incomplete when ``compute`` refused members (name -> ``score``, ``network``, as
        its metadata's ``refused``): their names and scores, and what to do."""
        from ..matching.quality import score_text

        listed = ", ".join(f"{n} (score {score_text(r['score'])})" for n, r in list(refused.items())[:5])
        others = n_bad - len(refused)
        via_network = any(r.get("network") for r in refused.values())
        remedy = "" if via_network else "run compute again with --maps estimate --network, "
        return (
            f"{self.location}: {len(refused)} of {n_shapes} shapes were refused by `shapediffs compute`, their "
            f"estimated maps judged bad without ground truth"
            f"{' (through the map network)' if via_network else ' (matched to the base pair by pair)'}: "
            f"{listed}{' ...' if len(refused) > 5 else ''}"
            f"{f' ({others} other shapes not written)' if others else ''}; "
            f"{remedy}give landmarks for these members, or leave them out of the collection and run compute again"
        )

    def basis(self):
        """The base shape's basis (LB from the stored eigenpairs, or hat)."""
        if "basis" not in self._cache:
            arrays, attrs, _ = self._base_entry()
            self._cache["basis"] = basis_from(arrays, attrs)
        return self._cache["basis"]

    def base_mesh(self):
        """The base :class:`~shapediffs.mesh.Mesh` (from the store)."""
        return self.basis().mesh

    def mesh(self, name):
        """The mesh of a shape, as stored."""
        if name == self.base:
            return self.base_mesh()
        arrays, _, _ = self.entry(name, names=["vertices", "faces"])
        return mesh_from(arrays, name)

    def operators(self, name):
        """Stiffness and mass of a shape (:class:`~shapediffs.operators.Operators`)."""
        arrays, attrs, _ = self.entry(name, names=["W_data", "W_indices", "W_indptr", "A"])
        return operators_from(arrays, attrs)

    def correspondence(self, name):
        """``T: name -> base`` as given by the source: ``None`` (identical tessellation),
        an ``(n_shape,)`` int array, or an ``(n_shape, n_base)`` sparse fuzzy map."""
        arrays, attrs, _ = self.entry(name, names=["T", "P_data", "P_indices", "P_indptr"])
        return _correspondence(arrays, attrs)

    def functional_map(self, name):
        """The functional map ``F: L2(base) -> L2(name)`` as a :class:`~shapediffs.maps.FunctionalMap`."""
        from ..bases import HatBasis, LBBasis
        from ..maps import FunctionalMap

        arrays, attrs, _ = self.entry(name)
        mesh = mesh_from(arrays, name)
        ops = operators_from(arrays, attrs)
        target = (
            LBBasis(mesh, ops, arrays["eigenvalues"], arrays["eigenvectors"])
            if "eigenvalues" in arrays
            else HatBasis(mesh, ops)
        )
        if attrs.get("fmap") == "factored":
            return FunctionalMap.from_correspondence(_correspondence(arrays, attrs), self.basis(), target)
        return FunctionalMap(get_matrix(arrays, attrs, "fmap"), self.basis(), target)

    def differences(self, names=None):
        """All differences as a :class:`~shapediffs.difference_sets.DifferenceSet`.

        Every entry is verified (checksum) first; an invalid or missing one
        raises :class:`StoreError` naming the shape.

        Parameters
        ----------
        names : list of str, optional
            A subset (in this order); default all shapes.
        """
        from ..difference_sets import DifferenceSet

        names = self.names if names is None else list(names)
        basis = self.basis()
        area, conf, extra, bad, quality = [], [], [], {}, {}
        for n in names:  # one verified read per shape, of the differences only
            try:
                arrays, attrs, _ = self.entry(n, names=DIFFERENCE_ARRAYS)
            except StoreError as exc:
                bad[n] = str(exc)
                continue
            V, R = differences_from(arrays, attrs, basis, n)
            if "quality" in attrs:  # stores written before the scores have none
                quality[n] = attrs["quality"]
            area.append(V)
            conf.append(R)
            extra.append(extra_from(arrays, basis, n))
        if bad:
            refused = {n: r for n, r in self.refused.items() if n in bad}
            if refused:
                raise StoreError(self._refused_message(refused, len(bad), len(names)))
            first = next(iter(bad))
            raise StoreError(
                f"{len(bad)} of {len(names)} shapes are not usable; first: {bad[first]}. Running "
                f"`shapediffs compute SOURCE --store {self.location}` completes the store"
            )
        p = self.parameters
        params = dict(
            basis=p["basis"],
            k=basis.size,
            k_target=p.get("k_target"),
            laplacian=p["laplacian"],
            mass=p["mass"],
            store=self.location,
        )
        held = {kind: [e[kind] for e in extra] for kind in EXTRA_KINDS if extra and all(kind in e for e in extra)}
        params["kinds"] = ["area", "conformal", *held]  # those every entry holds (a store's parameters may lack them)
        return DifferenceSet(names, self.base, basis, area, conf, {}, params, quality=quality, **extra_kinds(held))


def open_store(location) -> CollectionStore:
    """Open a store written by ``shapediffs compute`` (or :func:`shapediffs.parallel.compute_store`).

    Raises
    ------
    StoreError
        No store there, or a store of another format version.
    """
    loc = normalize_location(location)
    meta = read_metadata(loc)
    if meta is None:
        raise StoreError(f"{loc}: no shapediffs store here; create one with `shapediffs compute SOURCE --store {loc}`")
    if meta.get("format") != FORMAT or meta.get("format_version") != FORMAT_VERSION:
        raise StoreError(
            f"{loc}: store format {meta.get('format')} v{meta.get('format_version')} is not "
            f"{FORMAT} v{FORMAT_VERSION}; recompute it with this version (`shapediffs compute ... --overwrite`)"
        )
    return CollectionStore(loc, meta)
