"""The on-disk store of a collection's differences (a Zarr v3 group).

A store holds, per shape, everything computed for it, so that analyses run
from the store alone (the input files may be gone) and a killed run resumes
where it stopped.

Layout
------
::

    STORE/                       root group; attribute "shapediffs" = collection metadata
      base/                      the base shape's basis
        vertices (n, 3), faces (m, 3)
        W_data, W_indices, W_indptr   stiffness W (CSR), A (n,) lumped mass diagonal
        eigenvalues (k,), eigenvectors (n, k)          [options lb, lb-hat; estimated maps: the
                                                        base's LB basis for matching, k' >= k
                                                        eigenpairs, attribute match_size = k']
      shapes/<key>/              one group per shape (the base included), <key> from the name
        vertices, faces, W_*, A                           the member's operators
        eigenvalues, eigenvectors                         [option lb: k_target eigenpairs]
        fmap (k_N, k_M)                                   [lb] functional map L2(base) -> L2(shape)
        area (k, k), conformal (k, k)                     [lb, lb-hat] V and R
        area_data/..., conformal_gram_data/...            [hat] V (CSR) and K = F^T W_N F
                                                          (R = W_base^+ K, kept as an operator)
        T (n_shape,)                                      [p2p, template, estimate] T: shape -> base
        P_data/_indices/_indptr                           [fuzzy] the row-stochastic map

These are the *logical* arrays of an entry (what :func:`read_entry`
returns).  On disk an entry group holds them packed into at most two 1-D
Zarr arrays, ``float64`` and ``int32`` (``int64`` when an integer does not
fit), smallest arrays first, in chunks of :data:`CHUNK` values; the
completion record's ``layout`` gives, per logical array, its dtype, shape,
packed array, offset and SHA-256.  Zarr spends milliseconds per array it
creates and per megabyte it writes, so an entry of a dozen separate arrays
took longer to write than to compute at 14K vertices.
Reading only the differences (:meth:`CollectionStore.differences`) touches
the first chunk of an entry.

For a hat target (options ``lb-hat`` and ``hat``) the functional map is not
stored densely: it is the correspondence written in the base's basis (``F =
P Phi_base``), so the entry keeps it factored (attribute ``fmap =
"factored"``: the correspondence ``T`` / ``P`` here, ``Phi_base`` in the base
entry) and :meth:`CollectionStore.functional_map` rebuilds it exactly; dense
it would be ``n_shape x k`` floats, most of the store.

Collection metadata (root attribute ``shapediffs``): ``format``,
``format_version``, ``package_version``, ``parameters`` (option, k,
k_target, laplacian, mass, solver), ``base``, ``names`` (in order), ``keys``
(name -> group), ``correspondence``, ``source``, ``inputs`` (file path ->
sha256 of its bytes), ``updated``.

Completion records and validity
-------------------------------
Every entry (``base`` and each shape) is written in one go: the group is
recreated empty, its packed arrays are written, and *last* its attribute
``complete`` is set: ``{"key", "layout", "checksum", "arrays",
"format_version"}`` and, for shapes, ``base_key`` and ``base_checksum``
(the base entry they were computed against: a member is valid only with
that very base).  ``key`` hashes the entry's inputs and parameters
(:func:`base_key`, :func:`member_key`); each layout item carries the SHA-256
of its array (name, dtype, shape, bytes) and ``checksum`` is a SHA-256 of the
layout and of the other attributes.  An entry is valid only if the record
exists, its key is the expected one and every array read back matches its
SHA-256; anything else (a run killed mid-entry, a truncated or edited chunk,
changed inputs) is recomputed by ``shapediffs compute`` and never used by
:meth:`CollectionStore.differences`, which verifies what it reads.

Keys
----
* base: sha256 of the base mesh file, option, ``k`` (LB options),
  laplacian and mass;
* member: the base key, the sha256 of the member's mesh file and of its
  correspondence files (for a p2p chain: every map file and the meshes it
  passes through; for ``estimate``: its and the base's landmark files), the
  correspondence kind and ``one_based``, option, ``k_target`` (option
  ``lb``), laplacian and mass, and for ``estimate`` the matching options
  and the basis sizes they need (the base key then includes the base's
  matching size too).

So changing ``k`` or the base file recomputes everything, changing one
member's mesh or map file recomputes that member only.  A store written by
another package version, for another basis option or another base is
refused (:class:`StoreError`): use a new ``--store`` or ``--overwrite``.

URLs
----
``STORE`` is a local path or any URL zarr opens through fsspec
(``s3://bucket/coll.zarr``, ``memory://``...; workers of a distributed run
must all reach it).
"""

from __future__ import annotations

import errno
import hashlib
import json
import os
import re
import time
from pathlib import Path

import numpy as np
import scipy.sparse as sp

__all__ = [
    "StoreError",
    "InvalidEntry",
    "CollectionStore",
    "open_store",
    "FORMAT",
    "FORMAT_VERSION",
    "group_key",
    "base_key",
    "member_key",
    "checksum",
    "write_entry",
    "read_entry",
]

FORMAT = "shapediffs-store"
FORMAT_VERSION = 2
#: Elements per chunk of an entry's packed arrays (2 MiB of float64).
CHUNK = 1 << 18
META = "shapediffs"


class StoreError(ValueError):
    """A store cannot be used as asked (other version / parameters, missing or invalid entries)."""


class InvalidEntry(Exception):
    """An entry of a store is missing, incomplete, stale or corrupted (``reason`` says which)."""

    def __init__(self, path, reason):
        super().__init__(f"{path}: {reason}")
        self.path = path
        self.reason = reason


# ---------------------------------------------------------------------------
# locations
# ---------------------------------------------------------------------------


def is_url(store) -> bool:
    return isinstance(store, str) and "://" in store and not store.startswith("file://")


def normalize_location(store) -> str:
    """A store location every process can open: URLs as given, local paths absolute."""
    s = os.fspath(store)
    if is_url(s):
        return s
    if s.startswith("file://"):
        s = s[len("file://"):]
    return str(Path(s).absolute())


def open_group(location, path=None, mode="r", attributes=None):
    """The zarr (format 3) group ``path`` of the store at ``location`` (default its root), opened with ``mode``."""
    import zarr

    kw = {} if attributes is None else {"attributes": attributes}
    return zarr.open_group(location, path=path, mode=mode, zarr_format=3, **kw)


#: names zarr gives its own files in a group folder: never a shape's group
_RESERVED = ("zarr.json", ".zgroup", ".zattrs", ".zarray", ".zmetadata")
_SAFE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,63}$")


def group_key(name: str) -> str:
    """The group name of a shape: the name itself when it is a safe path
    component, else a cleaned prefix and a hash of the name."""
    if _SAFE.match(name) and name not in (".", "..") and name.lower() not in _RESERVED:
        return name
    clean = re.sub(r"[^A-Za-z0-9_.-]", "_", name)[:40].lstrip("._") or "shape"
    return f"{clean}-{hashlib.sha256(name.encode()).hexdigest()[:10]}"


# ---------------------------------------------------------------------------
# keys and checksums
# ---------------------------------------------------------------------------


def _hash_json(obj) -> str:
    return hashlib.sha256(json.dumps(obj, sort_keys=True, separators=(",", ":")).encode()).hexdigest()


def base_key(mesh_sha256: str, params: dict) -> str:
    """Key of the base entry: base mesh file + option + k + Laplacian options (+ the LB
    size matching needs, ``params["match_k"]``, when maps are estimated)."""
    option = params["option"]
    fields = {
        "role": "base", "format_version": FORMAT_VERSION, "mesh": mesh_sha256, "option": option,
        "k": None if option == "hat" else int(params["k"]),
        "laplacian": params["laplacian"], "mass": params["mass"],
    }
    if params.get("match_k") is not None:
        fields["match_k"] = int(params["match_k"][0])
    return _hash_json(fields)


def member_key(bkey: str, input_sha256: list, params: dict, *, kind: str, one_based: bool, is_base: bool) -> str:
    """Key of a member entry: base key, member input files, correspondence kind, options
    (for ``estimate``: also the matching options, ``params["matching"]``)."""
    option = params["option"]
    fields = {
        "role": "member", "format_version": FORMAT_VERSION, "base_key": bkey, "inputs": list(input_sha256),
        "correspondence": kind, "one_based": bool(one_based) if kind in ("p2p", "template", "estimate") else None,
        "is_base": bool(is_base), "option": option,
        "k_target": params.get("k_target") if option == "lb" else None,
        "laplacian": params["laplacian"], "mass": params["mass"],
    }
    if kind == "estimate":
        fields["matching"] = params["matching"]
        fields["match_k"] = params["match_k"]
    return _hash_json(fields)


def _array_sha256(name: str, a: np.ndarray) -> str:
    h = hashlib.sha256()
    h.update(f"{name}|{a.dtype.str}|{a.shape}|".encode())
    h.update(np.ascontiguousarray(a).tobytes())
    return h.hexdigest()


def _json(obj) -> bytes:
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), default=str).encode()


def checksum(layout: dict, attrs: dict) -> str:
    """SHA-256 of an entry's layout (which holds every array's own SHA-256 of
    name, dtype, shape and C-order bytes) and of its other attributes."""
    return hashlib.sha256(_json(layout) + b"|" + _json(attrs)).hexdigest()


# ---------------------------------------------------------------------------
# entries
# ---------------------------------------------------------------------------


def put_matrix(arrays: dict, attrs: dict, name: str, M) -> None:
    """Add a dense array or a sparse matrix (as CSR ``name_data``, ``name_indices``,
    ``name_indptr``, its shape in ``attrs["sparse"]``) to an entry's arrays."""
    if sp.issparse(M):
        C = sp.csr_matrix(M, dtype=np.float64, copy=True)
        C.sum_duplicates()
        C.sort_indices()
        arrays[f"{name}_data"] = np.asarray(C.data, dtype=np.float64)
        arrays[f"{name}_indices"] = np.asarray(C.indices, dtype=np.int64)
        arrays[f"{name}_indptr"] = np.asarray(C.indptr, dtype=np.int64)
        attrs.setdefault("sparse", {})[name] = [int(C.shape[0]), int(C.shape[1])]
    else:
        arrays[name] = np.ascontiguousarray(M)


def get_matrix(arrays: dict, attrs: dict, name: str):
    """Inverse of :func:`put_matrix` (``None`` when absent)."""
    shape = attrs.get("sparse", {}).get(name)
    if shape is not None:
        return sp.csr_matrix(
            (arrays[f"{name}_data"], arrays[f"{name}_indices"], arrays[f"{name}_indptr"]), shape=tuple(shape)
        )
    return arrays.get(name)


def _pack_dtype(a: np.ndarray) -> str:
    """The packed array an entry array goes into: ``float64`` or ``int64``."""
    if a.dtype.kind == "f" and a.dtype.itemsize <= 8:
        return "float64"
    if a.dtype.kind in "biu" and (a.dtype.kind != "u" or a.dtype.itemsize < 8):
        return "int64"
    raise TypeError(f"cannot store an array of dtype {a.dtype} (float or integer only)")


def write_entry(location, path: str, arrays: dict, attrs: dict, record: dict) -> dict:
    """Write one entry: recreate the group empty, write its packed arrays, then the
    completion record.

    The arrays are packed into (at most) two 1-D Zarr arrays, ``float64`` and
    ``int32`` (``int64`` if some integer does not fit), small ones first, chunked by :data:`CHUNK` elements; the
    record's ``layout`` says where each array lies (see the module docstring).
    ``record`` (``key`` and extra fields) is completed with ``layout``,
    ``checksum``, ``arrays`` and ``format_version`` and returned.
    """
    attrs = json.loads(json.dumps(attrs))  # plain JSON types, and zarr must not alias the caller's dict
    layout, parts, fill = {}, {"float64": [], "int64": []}, {"float64": 0, "int64": 0}
    # small arrays (the differences, eigenvalues) first: reading them touches one chunk
    for name in sorted(arrays, key=lambda n: (np.size(arrays[n]), n)):
        a = np.ascontiguousarray(arrays[name])
        packed = _pack_dtype(a)
        layout[name] = {"dtype": a.dtype.str, "shape": list(a.shape), "in": packed, "offset": fill[packed],
                        "sha256": _array_sha256(name, a)}
        parts[packed].append(a.ravel())
        fill[packed] += a.size
    # integers (faces, CSR indices, maps) as int32 when they all fit: half the bytes
    ints = parts.pop("int64")
    if ints and all(p.size == 0 or (p.min() >= -(2**31) and p.max() < 2**31) for p in ints):
        parts["int32"] = ints
        for L in layout.values():
            if L["in"] == "int64":
                L["in"] = "int32"
    else:
        parts["int64"] = ints
    rec = dict(record)
    rec["layout"] = layout
    rec["checksum"] = checksum(layout, attrs)
    rec["arrays"] = sorted(arrays)
    rec["format_version"] = FORMAT_VERSION
    try:
        g = open_group(location, path, mode="w", attributes=dict(attrs))
        for packed, pieces in parts.items():
            if not pieces:
                continue
            data = np.concatenate([p.astype(packed, copy=False) for p in pieces])
            # uncompressed: the floating-point results barely compress, and zarr's codecs
            # cost more time than the bytes they save on a local disk
            g.create_array(packed, data=data, chunks=(max(1, min(CHUNK, data.size)),), compressors=None)
        g.attrs["complete"] = rec  # last: the entry is valid from here on
    except OSError as exc:
        if exc.errno in (errno.ENOSPC, getattr(errno, "EDQUOT", errno.ENOSPC)):
            raise StoreError(
                f"{location}: no space left on the device (or over quota) while writing entry {path!r}; free "
                "space and re-run the same command to resume: the shapes already written are kept"
            ) from None
        raise
    return rec


def read_entry(location, path: str, key: str | None = None, names=None):
    """Read and verify one entry (all of its arrays, or only ``names``).

    Every array read is checked against its SHA-256 in the record, and the
    record against the entry checksum; reading a few arrays reads only the
    chunks they lie in.

    Parameters
    ----------
    names : iterable of str, optional
        The arrays wanted (absent ones are skipped); default all.

    Returns
    -------
    (arrays, attrs, record)

    Raises
    ------
    InvalidEntry
        Missing, incomplete (no record), stale (other key), unreadable or checksum mismatch.
    """
    try:
        g = open_group(location, path, mode="r")
        attrs = dict(g.attrs)
    except Exception as exc:
        raise InvalidEntry(path, f"missing or unreadable ({type(exc).__name__})") from None
    rec = attrs.pop("complete", None)
    if not isinstance(rec, dict) or "checksum" not in rec:
        raise InvalidEntry(path, "incomplete (no completion record)")
    if rec.get("format_version") != FORMAT_VERSION or not isinstance(rec.get("layout"), dict):
        raise InvalidEntry(path, f"of another format version ({rec.get('format_version')})")
    if key is not None and rec.get("key") != key:
        raise InvalidEntry(path, "stale (inputs or parameters changed)")
    layout = rec["layout"]
    if checksum(layout, attrs) != rec["checksum"]:
        raise InvalidEntry(path, "corrupted (checksum mismatch of its attributes)")
    wanted = sorted(layout) if names is None else [n for n in dict.fromkeys(names) if n in layout]
    arrays = {}
    name = None
    try:
        spans = {}
        for name in wanted:
            L = layout[name]
            size = int(np.prod(L["shape"], dtype=np.int64))
            lo, hi = spans.get(L["in"], (None, None))
            spans[L["in"]] = (L["offset"] if lo is None else min(lo, L["offset"]),
                              L["offset"] + size if hi is None else max(hi, L["offset"] + size))
        blocks = {}
        for packed, (lo, hi) in spans.items():
            name = packed
            z = g[packed]
            if z.ndim != 1 or z.shape[0] < hi:
                raise ValueError(f"packed array holds {z.shape[0]} values, the layout needs {hi}")
            blocks[packed] = (lo, z[lo:hi] if hi > lo else np.empty(0, dtype=packed))
        for name in wanted:
            L = layout[name]
            lo, block = blocks[L["in"]]
            size = int(np.prod(L["shape"], dtype=np.int64))
            a = block[L["offset"] - lo : L["offset"] - lo + size].astype(np.dtype(L["dtype"]), copy=False)
            arrays[name] = a.reshape(L["shape"])
    except Exception as exc:
        raise InvalidEntry(path, f"array {name!r} unreadable ({type(exc).__name__}: {exc})") from None
    for name in wanted:
        if _array_sha256(name, arrays[name]) != layout[name]["sha256"]:
            raise InvalidEntry(path, f"corrupted (checksum mismatch of array {name!r})")
    return arrays, attrs, rec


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
    attrs["operators"] = {"method": ops.method, "mass_kind": ops.mass_kind, "reasons": list(ops.reasons)}


def operators_from(arrays, attrs):
    """:class:`~shapediffs.operators.Operators` from an entry's arrays."""
    from .operators import Operators

    n = arrays["A"].size
    W = sp.csr_matrix((arrays["W_data"], arrays["W_indices"], arrays["W_indptr"]), shape=(n, n))
    A = sp.diags(arrays["A"], format="csr")
    o = attrs["operators"]
    return Operators(W, A, o["method"], o["mass_kind"], tuple(o.get("reasons", ())))


def mesh_from(arrays, name):
    from .mesh import Mesh

    return Mesh(arrays["vertices"], arrays["faces"], name=name, validate=False)


def base_entry(basis, match_basis=None):
    """Arrays and attributes of the base entry of a basis (LB or hat).

    ``match_basis``: the base's LB basis for matching when maps are estimated
    (:func:`shapediffs.collection.base_bases`); its eigenpairs are stored in
    place of the basis' own (which are its first ``size``), attribute
    ``match_size`` their count.
    """
    arrays, attrs = {}, {"name": basis.mesh.name, "basis": basis.kind, "size": int(basis.size)}
    _mesh_arrays(basis.mesh, arrays)
    _operator_arrays(basis.operators, arrays, attrs)
    lb = match_basis if match_basis is not None else basis if basis.kind == "lb" else None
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
    from .bases import HatBasis, LBBasis

    mesh = mesh_from(arrays, attrs["name"])
    ops = operators_from(arrays, attrs)
    if attrs["basis"] == "lb":
        k = int(attrs["size"])
        return LBBasis(mesh, ops, arrays["eigenvalues"][:k], arrays["eigenvectors"][:, :k], info={"store": True})
    return HatBasis(mesh, ops)


def match_basis_from(arrays, attrs):
    """The base's LB basis for matching of a base entry (``None`` when maps are not estimated)."""
    from .bases import LBBasis

    if "match_size" not in attrs:
        return None
    return LBBasis(mesh_from(arrays, attrs["name"]), operators_from(arrays, attrs), arrays["eigenvalues"],
                   arrays["eigenvectors"], info={"store": True})


def member_entry(name, mesh, V, R, fmap, correspondence, *, option, estimated=None):
    """Arrays and attributes of one member entry.

    ``estimated``: for a map estimated by matching, its per-stage seconds
    (the entry's correspondence is then ``"estimate"``: ``T`` as for p2p).
    """
    arrays, attrs = {}, {"name": name, "option": option, "n_vertices": int(mesh.n_vertices)}
    _mesh_arrays(mesh, arrays)
    target = fmap.target
    _operator_arrays(target.operators, arrays, attrs)
    if target.kind == "lb":
        arrays["eigenvalues"] = target.eigenvalues
        arrays["eigenvectors"] = target.eigenvectors
    if target.kind == "hat":
        # F = P Phi_base (or P for option hat) is the correspondence itself in the base's
        # basis: kept in factored form (the correspondence below and the base entry) and
        # rebuilt bit for bit by CollectionStore.functional_map; dense, it would be
        # n_shape x k floats per shape (7 MB at 14K vertices, k = 64), most of the store
        attrs["fmap"] = "factored"
    else:
        put_matrix(arrays, attrs, "fmap", fmap.matrix)
    if option == "hat":
        put_matrix(arrays, attrs, "area", sp.csr_matrix(V.matrix) if sp.issparse(V.matrix) else V.dense)
        from .differences import gram

        put_matrix(arrays, attrs, "conformal_gram", R.gram if R.gram is not None else gram(fmap, "conformal"))
    else:
        arrays["area"] = np.asarray(V.dense, dtype=np.float64)
        arrays["conformal"] = np.asarray(R.dense, dtype=np.float64)
    if correspondence is None:
        attrs["correspondence"] = "identical"
    elif sp.issparse(correspondence):
        attrs["correspondence"] = "fuzzy"
        put_matrix(arrays, attrs, "P", correspondence)
    else:
        attrs["correspondence"] = "p2p" if estimated is None else "estimate"
        arrays["T"] = np.asarray(correspondence, dtype=np.int64)
        if estimated is not None:
            attrs["match_seconds"] = {str(k): round(float(v), 4) for k, v in estimated.items()}
    return arrays, attrs


def _correspondence(arrays, attrs):
    kind = attrs.get("correspondence")
    if kind == "fuzzy":
        return get_matrix(arrays, attrs, "P")
    if kind in ("p2p", "estimate"):
        return arrays["T"]
    return None


#: Arrays :func:`differences_from` needs (the rest of an entry is not read).
DIFFERENCE_ARRAYS = ("area", "conformal", "area_data", "area_indices", "area_indptr", "conformal_gram",
                     "conformal_gram_data", "conformal_gram_indices", "conformal_gram_indptr")


def differences_from(arrays, attrs, basis, name):
    """``(V, R)`` :class:`~shapediffs.differences.ShapeDifference` of a member entry."""
    from .differences import ShapeDifference, difference_from_gram

    if "conformal_gram" in attrs.get("sparse", {}) or "conformal_gram" in arrays:
        V = get_matrix(arrays, attrs, "area")
        K = get_matrix(arrays, attrs, "conformal_gram")
        return (ShapeDifference(V, "area", basis, target=name),
                difference_from_gram(basis, "conformal", K, target=name))
    return (ShapeDifference(arrays["area"], "area", basis, target=name),
            ShapeDifference(arrays["conformal"], "conformal", basis, target=name))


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
        option, k, k_target, laplacian, mass, solver.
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

    def _path(self, name):
        keys = self.metadata["keys"]
        if name not in keys:
            raise KeyError(f"no shape named {name!r} in store {self.location} (shapes: {', '.join(self.names[:8])}"
                           f"{', ...' if len(self.names) > 8 else ''})")
        return f"shapes/{keys[name]}"

    def _base_entry(self):
        if self._base is None:
            try:
                self._base = read_entry(self.location, "base")
            except InvalidEntry as exc:
                raise StoreError(
                    f"{self.location}: the base entry is {exc.reason}; re-run `shapediffs compute` with this --store "
                    "to recompute it"
                ) from None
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
        if got[2].get("base_checksum") != self._base_entry()[2]["checksum"]:
            raise StoreError(
                f"{self.location}: shape {name!r} was computed against another base entry; re-run "
                "`shapediffs compute` with this --store"
            )
        return got

    def status(self) -> dict:
        """Name -> ``None`` (valid) or the reason the entry is not usable."""
        try:
            bsum = self._base_entry()[2]["checksum"]
        except StoreError:
            return {n: "base entry invalid" for n in self.names}
        out = {}
        for n in self.names:
            try:
                rec = read_entry(self.location, self._path(n))[2]
                out[n] = None if rec.get("base_checksum") == bsum else "computed against another base entry"
            except InvalidEntry as exc:
                out[n] = exc.reason
        return out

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
        from .bases import HatBasis, LBBasis
        from .maps import FunctionalMap

        arrays, attrs, _ = self.entry(name)
        mesh = mesh_from(arrays, name)
        ops = operators_from(arrays, attrs)
        target = LBBasis(mesh, ops, arrays["eigenvalues"], arrays["eigenvectors"]) if "eigenvalues" in arrays \
            else HatBasis(mesh, ops)
        if attrs.get("fmap") == "factored":
            return FunctionalMap.from_correspondence(_correspondence(arrays, attrs), self.basis(), target)
        return FunctionalMap(get_matrix(arrays, attrs, "fmap"), self.basis(), target)

    def differences(self, names=None):
        """All differences as a :class:`~shapediffs.collection.DifferenceSet`.

        Every entry is verified (checksum) first; an invalid or missing one
        raises :class:`StoreError` naming the shape.

        Parameters
        ----------
        names : list of str, optional
            A subset (in this order); default all shapes.
        """
        from .collection import DifferenceSet

        names = self.names if names is None else list(names)
        basis = self.basis()
        area, conf, bad = [], [], {}
        for n in names:  # one verified read per shape, of the differences only
            try:
                arrays, attrs, _ = self.entry(n, names=DIFFERENCE_ARRAYS)
            except StoreError as exc:
                bad[n] = str(exc)
                continue
            V, R = differences_from(arrays, attrs, basis, n)
            area.append(V)
            conf.append(R)
        if bad:
            first = next(iter(bad))
            raise StoreError(
                f"{len(bad)} of {len(names)} shapes are not usable; first: {bad[first]}. Running "
                f"`shapediffs compute SOURCE --store {self.location}` completes the store"
            )
        p = self.parameters
        params = dict(option=p["option"], k=basis.size, k_target=p.get("k_target"), laplacian=p["laplacian"],
                      mass=p["mass"], store=self.location)
        return DifferenceSet(names, self.base, basis, area, conf, {}, params)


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


def now() -> str:
    return time.strftime("%Y-%m-%dT%H:%M:%S%z")
