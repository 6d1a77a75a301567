"""Entries of a store: locations, keys and checksums, packed arrays, atomic entry writes and verified reads.

The layout and the collection around the entries: :mod:`shapediffs.store` (``layout``).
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

FORMAT = "shapediffs-store"
FORMAT_VERSION = 4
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
    """A store location every process can open: URLs as given, local paths absolute with symbolic
    links resolved (so that every path to one store folder is one location: one writer lock, and
    ``--overwrite`` empties the folder a link points to)."""
    s = os.fspath(store)
    if is_url(s):
        return s
    if s.startswith("file://"):
        s = s[len("file://") :]
    return str(Path(s).resolve())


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


def entry_key(fields) -> str:
    """SHA-256 of ``fields`` (a JSON-serialisable dict) as canonical JSON (sorted keys, no spaces; objects
    JSON cannot hold written with ``str``): the key of an entry, valid while every field it depends on is
    the same."""
    text = json.dumps(fields, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode()).hexdigest()


def base_key(mesh_sha256: str, params: dict) -> str:
    """Key of the base entry: base mesh file + basis + k + Laplacian options (+ the LB
    size matching needs, ``params["match_k"]``, when maps are estimated)."""
    basis = params["basis"]
    fields = {
        "role": "base",
        "format_version": FORMAT_VERSION,
        "mesh": mesh_sha256,
        "basis": basis,
        "k": None if basis == "hat" else int(params["k"]),
        "laplacian": params["laplacian"],
        "mass": params["mass"],
    }
    if params.get("match_k") is not None:
        fields["match_k"] = int(params["match_k"][0])
    return entry_key(fields)


def member_key(
    bkey: str,
    input_sha256: list,
    params: dict,
    *,
    correspondence: str,
    one_based: bool,
    is_base: bool,
) -> str:
    """Key of a member entry: base key, member input files, correspondence kind, options
    (for ``estimate``: also the matching options, ``params["matching"]``, the last refinement,
    ``params["faithful"]``, and the network's, ``params["network"]``).

    ``correspondence`` is the collection's correspondence kind (``identical``, ``p2p``,
    ``template``, ``fuzzy``, ``estimate``).
    """
    basis = params["basis"]
    fields = {
        "role": "member",
        "format_version": FORMAT_VERSION,
        "base_key": bkey,
        "inputs": list(input_sha256),
        "correspondence": correspondence,
        "one_based": bool(one_based) if correspondence in ("p2p", "template", "estimate") else None,
        "is_base": bool(is_base),
        "basis": basis,
        "k_target": params.get("k_target") if basis == "lb" else None,
        "laplacian": params["laplacian"],
        "mass": params["mass"],
    }
    if correspondence == "estimate":
        fields["matching"] = params["matching"]
        fields["faithful"] = params["faithful"]
        fields["match_k"] = params["match_k"]
        if params.get("network") is not None:
            fields["network"] = params["network"]
    return entry_key(fields)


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
        layout[name] = {
            "dtype": a.dtype.str,
            "shape": list(a.shape),
            "in": packed,
            "offset": fill[packed],
            "sha256": _array_sha256(name, a),
        }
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
            spans[L["in"]] = (
                L["offset"] if lo is None else min(lo, L["offset"]),
                L["offset"] + size if hi is None else max(hi, L["offset"] + size),
            )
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


def now() -> str:
    return time.strftime("%Y-%m-%dT%H:%M:%S%z")
