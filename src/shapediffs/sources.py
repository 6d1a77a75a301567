"""Reading a shape collection from disk: a folder of meshes or a manifest.

A *source* names the shapes of a collection (in order), the base shape and
how every shape corresponds to the base.  :func:`load_source` reads one and
returns a :class:`Source`; meshes and correspondence files are read lazily,
shape by shape (:meth:`Source.mesh`, :meth:`Source.correspondence`), so a
worker process only reads what it needs.

Folder
------
Every ``.off``, ``.obj``, ``.ply`` and ``.stl`` file of the folder (not of its
subfolders), sorted by name with numbers compared as numbers (``2.obj``
before ``10.obj``); the shape name is the file stem.  The correspondence is
``identical``: every mesh must have the base's vertex count and faces.

Manifest (TOML or YAML)
-----------------------
A ``.toml``, ``.yaml`` or ``.yml`` file; paths are relative to the manifest::

    correspondence = "template"   # identical (default) | p2p | template | fuzzy | estimate
    one_based = true              # index files count from 1 (.vts files do)
    base = "mesh052"              # default: the first shape
    map = "corres/{name}.vts"     # per-shape correspondence file (optional pattern)
    shapes = [                    # in order; strings are paths or glob patterns
        "mesh052.off",
        "mesh05[3-9].off",
        { name = "last", file = "mesh060.off", map = "corres/mesh060.vts" },
    ]

    [[maps]]                      # p2p only: pair maps, composed to the base
    from = "camel-gallop-02"
    to = "camel-gallop-01"
    file = "maps/2_to_1"

Top-level keys: ``shapes`` (required), ``base``, ``correspondence``,
``one_based``, ``map``, ``maps``, ``landmarks``, ``description``.  Shape
tables have ``file`` (required), ``name`` (default: the file stem), ``map``
and ``landmarks``.  Unknown keys are errors.

Correspondence kinds (``T: N -> base`` as in ``docs/conventions.md``)
---------------------------------------------------------------------
``identical``
    Same vertex order: every shape must have the same vertex count *and* the
    same face array as the base.  :meth:`Source.correspondence` gives ``None``.
``p2p``
    Text files of vertex indices, one line per vertex of the *from* shape
    giving its image vertex on the *to* shape (0-based unless ``one_based``).
    A shape's own ``map`` is a map to the base; ``maps`` entries are maps
    between any two shapes.  A shape's map to the base is composed along the
    shortest directed chain of maps (fewest files; ties by the order of the
    entries), e.g. ``4 -> 2 -> 3 -> 1``.
``template``
    Per-shape files where line ``k`` is the shape's vertex matching template
    point ``k`` (the ``.vts`` layout, set ``one_based = true`` for ``.vts``).
    Every shape, the base included, needs one, all with the same line count.
    ``T: N -> base``: a vertex of ``N`` matched to template points takes the
    base vertex of the first such point; an unmatched vertex takes the image
    of the nearest matched vertex of ``N`` (Euclidean distance between the
    vertex positions of ``N``, :class:`scipy.spatial.cKDTree`).
``fuzzy``
    A ``scipy.sparse.save_npz`` file per shape: an ``(n_shape, n_base)``
    row-stochastic matrix (row ``i``: a distribution over base vertices for
    vertex ``i`` of the shape).  The base's own file may be omitted (identity).
``estimate``
    No map files: each member's map to the base is estimated by
    :func:`shapediffs.matching.match` (base = source, member = target) when
    the differences are computed; :meth:`Source.correspondence` gives an
    :class:`~shapediffs.collection.Estimate`.  Optional landmarks: a
    per-shape file (``landmarks`` in a shape table, or a top-level pattern
    ``landmarks = "lm/{name}.txt"``) lists ``L`` vertices of that shape, one
    per line (0-based unless ``one_based``), in an order common to the
    collection: landmark ``j`` of a member matches landmark ``j`` of the base.
    When any member has landmarks the base needs a file too, with as many
    lines.  ``load_source(..., maps="estimate")`` (``--maps estimate``) turns
    any folder or manifest into this kind: its map files are then ignored.

Errors are :class:`SourceError` (a :class:`ValueError`) naming the file, the
fault and what to do.
"""

from __future__ import annotations

import glob
import hashlib
import io
import os
import re
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import scipy.sparse as sp

from .correspondence import template_to_base
from .mesh import SUPPORTED_SUFFIXES, Mesh, load_mesh

__all__ = [
    "SourceError",
    "Source",
    "load_source",
    "CORRESPONDENCES",
    "MAPS",
    "MANIFEST_SUFFIXES",
    "file_sha256",
    "read_index_file",
    "template_to_base",
    "natural_key",
]

#: Correspondence kinds of a manifest.
CORRESPONDENCES = ("identical", "p2p", "template", "fuzzy", "estimate")
#: What ``maps=`` of :func:`load_source` (``--maps``) accepts: as the source says, or estimated.
MAPS = ("given", "estimate")
#: Suffixes read as manifests.
MANIFEST_SUFFIXES = (".toml", ".yaml", ".yml")

_TOP_KEYS = {"shapes", "base", "correspondence", "one_based", "map", "maps", "landmarks", "description"}
_SHAPE_KEYS = {"name", "file", "map", "landmarks"}
_MAP_KEYS = {"from", "to", "file"}


class SourceError(ValueError):
    """A collection source (folder, manifest or one of its files) cannot be used.

    The message names the file, the fault and what to do about it.
    """


def natural_key(name: str):
    """Sort key comparing digit runs as numbers: ``"2" < "10"``, ``"a9" < "a10"``."""
    return [(0, int(t), t) if t.isdigit() else (1, 0, t) for t in re.split(r"(\d+)", name) if t != ""]


def file_sha256(path) -> str:
    """SHA-256 hex digest of a file's bytes."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


# ---------------------------------------------------------------------------
# index files
# ---------------------------------------------------------------------------


def read_index_file(path, *, n_lines: int | None, n_range: int, one_based: bool = False,
                    what: str = "index file", fix_lines: str = "", digests: dict | None = None) -> np.ndarray:
    """Read a text file of vertex indices, one per line, and validate it.

    Lines starting with ``#`` are comments and are skipped (so is a trailing
    ``# ...`` after an index); messages give line numbers in the file.

    Parameters
    ----------
    path : path
    n_lines : int or None
        Required number of indices (``None``: any).
    n_range : int
        Indices must address ``0 .. n_range - 1`` (after the 1-based shift).
    one_based : bool
        The file counts from 1.
    what : str
        Description used in messages (e.g. ``"map camel-02 -> camel-01"``).
    fix_lines : str
        What to say when the line count is wrong.
    digests : dict, optional
        Gets ``str(path)`` -> SHA-256 of exactly the bytes parsed (the file is read once).

    Returns
    -------
    (n,) int64 array, 0-based.
    """
    path = Path(path)
    if not path.is_file():
        raise SourceError(f"{path}: {what}: file not found; check the path in the manifest")
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise SourceError(f"{path}: {what}: cannot read the file ({exc.strerror or exc})") from None
    if digests is not None:
        digests[str(path)] = hashlib.sha256(data).hexdigest()
    raw = data.decode("utf-8", errors="replace").splitlines()
    while raw and not raw[-1].split("#", 1)[0].strip():
        raw.pop()
    linenos = [k + 1 for k, ln in enumerate(raw) if not ln.lstrip().startswith("#")]
    lines = [raw[k - 1].split("#", 1)[0].strip() for k in linenos]
    if any(not ln for ln in lines):
        k = linenos[lines.index("")]
        raise SourceError(f"{path}: {what}: line {k} is empty; expected one vertex index per line")
    try:
        idx = np.array(lines, dtype=np.int64) if lines else np.empty(0, dtype=np.int64)
    except (ValueError, OverflowError):
        for k, ln in zip(linenos, lines):
            tok = ln.split()
            ok = len(tok) == 1
            if ok:
                try:
                    v = float(tok[0])
                    ok = v == int(v) and -(2**62) < v < 2**62
                except (ValueError, OverflowError):
                    ok = False
            if not ok:
                raise SourceError(
                    f"{path}: {what}: line {k} is {ln[:40]!r}, not one integer vertex index"
                    + (" (far too large)" if len(tok) == 1 and tok[0].lstrip("+-").isdigit() else "")
                    + "; the file must hold one index per line"
                ) from None
        idx = np.array([int(float(ln)) for ln in lines], dtype=np.int64)
    if n_lines is not None and idx.size != n_lines:
        raise SourceError(
            f"{path}: {what}: has {idx.size} lines, expected {n_lines}"
            + (f" ({fix_lines})" if fix_lines else "")
            + "; is it the right file for this shape?"
        )
    if idx.size == 0:
        raise SourceError(f"{path}: {what}: file is empty")
    lo, hi = int(idx.min()), int(idx.max())
    if one_based:
        if lo == 0:
            raise SourceError(
                f"{path}: {what}: contains index 0 but one_based = true; the file looks 0-based -> "
                "set one_based = false in the manifest"
            )
        if lo < 1 or hi > n_range:
            bad = int(np.flatnonzero((idx < 1) | (idx > n_range))[0])
            raise SourceError(
                f"{path}: {what}: line {linenos[bad]} is {idx[bad]}, outside 1..{n_range} (1-based vertex "
                "indices of the image shape); is the file meant for another mesh?"
            )
        return idx - 1
    if lo < 0 or hi >= n_range:
        bad = int(np.flatnonzero((idx < 0) | (idx >= n_range))[0])
        if hi == n_range and lo >= 1:
            raise SourceError(
                f"{path}: {what}: line {linenos[bad]} is {idx[bad]} == the vertex count {n_range} and no index "
                "is 0: the file looks 1-based -> set one_based = true in the manifest"
            )
        raise SourceError(
            f"{path}: {what}: line {linenos[bad]} is {idx[bad]}, outside 0..{n_range - 1} (0-based vertex indices "
            "of the image shape); is the file meant for another mesh?"
        )
    return idx


# ---------------------------------------------------------------------------
# Source
# ---------------------------------------------------------------------------


@dataclass
class Source:
    """A collection on disk: names in order, the base, lazy meshes and correspondences.

    Attributes
    ----------
    path : Path
        The folder or manifest it was read from.
    names : list of str
        Shape names, in collection order.
    base : str
        Name of the base shape.
    kind : str
        Correspondence kind: ``identical``, ``p2p``, ``template``, ``fuzzy``
        or ``estimate``.
    one_based : bool
        Index files count from 1.
    mesh_files : dict
        Name -> mesh file.
    map_files : dict
        Name -> the shape's own correspondence file (``p2p``: to the base;
        ``template``: ``.vts``; ``fuzzy``: ``.npz``).
    pair_maps : list of (from, to, Path)
        ``p2p`` maps between two shapes.
    landmark_files : dict
        Name -> landmark file (``estimate``; see the module docstring).
    """

    path: Path
    names: list
    base: str
    kind: str = "identical"
    one_based: bool = False
    mesh_files: dict = field(default_factory=dict)
    map_files: dict = field(default_factory=dict)
    pair_maps: list = field(default_factory=list)
    landmark_files: dict = field(default_factory=dict)

    #: meshes kept in memory besides the base (those of the p2p chain being read)
    mesh_cache_size = 4

    def __post_init__(self):
        self._meshes: dict = {}
        self._digests: dict = {}  # str(path) -> SHA-256 of the bytes read and parsed

    def __getstate__(self):  # ship without loaded meshes
        state = dict(self.__dict__)
        state["_meshes"] = {}
        state["_digests"] = {}
        return state

    def reset(self) -> None:
        """Forget the meshes read so far (and the digests of what was read): files may have changed."""
        self._meshes.clear()
        self._digests.clear()

    def check_unchanged(self, expected: dict) -> None:
        """Check that the files read so far had the SHA-256 in ``expected`` (``str(path)`` -> digest).

        Raises
        ------
        SourceError
            A file read by this Source is not the one hashed before (edited since).
        """
        for p, h in expected.items():
            got = self._digests.get(p)
            if got is not None and got != h:
                raise SourceError(
                    f"{p}: changed while `shapediffs compute` ran (its content is not the one hashed when the run "
                    "started); re-run the same command once the file is final: shapes already written are kept"
                )

    def __setstate__(self, state):
        self.__dict__.update(state)

    def __len__(self):
        return len(self.names)

    def __repr__(self):
        return (f"Source({str(self.path)!r}, {len(self.names)} shapes, base={self.base!r}, "
                f"correspondence={self.kind!r})")

    # -- files ------------------------------------------------------------
    def _check_name(self, name):
        if name not in self.mesh_files:
            raise KeyError(f"no shape named {name!r} in {self.path} (shapes: {', '.join(self.names[:8])}"
                           f"{', ...' if len(self.names) > 8 else ''})")

    @property
    def files(self) -> list:
        """Every input file (meshes and correspondence files), for hashing."""
        out = list(self.mesh_files.values()) + list(self.map_files.values()) + [p for _, _, p in self.pair_maps]
        out += list(self.landmark_files.values())
        seen, uniq = set(), []
        for p in out:
            if p not in seen:
                seen.add(p)
                uniq.append(p)
        return uniq

    def map_chain(self, name: str) -> list:
        """The ``p2p`` chain of maps from ``name`` to the base: ``[(from, to, Path), ...]``
        (empty for the base itself and for other kinds)."""
        self._check_name(name)
        if self.kind != "p2p" or name == self.base:
            return []
        return self._chains()[name]

    def _chains(self) -> dict:
        if getattr(self, "_chain_cache", None) is None:
            # BFS backwards from the base over directed edges X -> Y
            edges = [(n, self.base, p) for n, p in self.map_files.items() if n != self.base]
            edges += list(self.pair_maps)
            into: dict = {}
            for e in edges:
                into.setdefault(e[1], []).append(e)
            nxt = {self.base: None}
            queue = deque([self.base])
            while queue:
                y = queue.popleft()
                for e in into.get(y, []):
                    if e[0] not in nxt:
                        nxt[e[0]] = e
                        queue.append(e[0])
            chains = {}
            missing = [n for n in self.names if n not in nxt]
            if missing:
                raise SourceError(
                    f"{self.path}: no chain of p2p maps leads from {', '.join(map(repr, missing[:5]))}"
                    f"{' ...' if len(missing) > 5 else ''} to the base {self.base!r}; add a 'map' for the "
                    "shape or a 'maps' entry {from: <shape>, to: <shape already connected>, file: ...}"
                )
            for n in self.names:
                chain, cur = [], n
                while cur != self.base:
                    e = nxt[cur]
                    chain.append(e)
                    cur = e[1]
                chains[n] = chain
            self._chain_cache = chains
        return self._chain_cache

    def inputs(self, name: str) -> list:
        """The files a member's differences depend on (besides the base): its mesh,
        then its correspondence files (in the order they are used)."""
        self._check_name(name)
        files = [self.mesh_files[name]]
        if self.kind == "p2p":
            for frm, _, p in self.map_chain(name):
                if frm != name:
                    files.append(self.mesh_files[frm])  # line counts are checked against it
                files.append(p)
        elif self.kind == "template":
            files += [self.map_files[name], self.map_files[self.base]]
        elif self.kind == "fuzzy" and name in self.map_files:
            files.append(self.map_files[name])
        elif self.kind == "estimate" and name in self.landmark_files:
            files += [self.landmark_files[name], self.landmark_files[self.base]]
        return files

    # -- content ----------------------------------------------------------
    def mesh(self, name: str) -> Mesh:
        """The mesh of a shape (read on first use, then cached); named ``name``."""
        self._check_name(name)
        m = self._meshes.pop(name, None)
        if m is None:
            m = self._load_mesh(name)
        self._meshes[name] = m  # most recent last
        others = [n for n in self._meshes if n != self.base]
        for n in others[: max(0, len(others) - self.mesh_cache_size)]:
            del self._meshes[n]  # keep the base and the last few meshes only
        return m

    def _load_mesh(self, name):
        """Read a mesh file once, record the SHA-256 of its bytes and parse those same bytes."""
        p = self.mesh_files[name]
        try:
            data = Path(p).read_bytes()
        except OSError:
            return load_mesh(p, name=name)  # load_mesh says what is wrong with the path
        m = load_mesh(p, name=name, data=data)
        self._digests[str(p)] = hashlib.sha256(data).hexdigest()
        return m

    def _n(self, name):
        return self.mesh(name).n_vertices

    def correspondence(self, name: str):
        """The correspondence of a shape with the base, ``T: name -> base``.

        Returns
        -------
        None
            ``identical`` (same vertex order; checked: vertex counts and faces).
        (n_shape,) int64 array
            ``p2p`` and ``template``: ``T[i]`` = base vertex matched to vertex ``i``.
        (n_shape, n_base) scipy.sparse.csr_matrix
            ``fuzzy``: row-stochastic.
        Estimate
            ``estimate`` (the base itself: the identity index array), with the
            landmark pairs ``(base vertex, shape vertex)`` when given.
        """
        self._check_name(name)
        kind = self.kind
        if kind == "identical":
            self._check_identical(name)
            return None
        nb = self._n(self.base)
        if kind == "p2p":
            if name == self.base:
                return np.arange(nb, dtype=np.int64)
            T = None
            for frm, to, p in self.map_chain(name):
                t = read_index_file(
                    p, n_lines=self._n(frm), n_range=self._n(to), one_based=self.one_based,
                    what=f"p2p map {frm} -> {to}",
                    fix_lines=f"one line per vertex of {frm!r}, {self.mesh_files[frm].name}", digests=self._digests,
                )
                T = t if T is None else t[T]
            return T
        if kind == "template":
            if name == self.base:
                return np.arange(nb, dtype=np.int64)
            vb = self._vts(self.base, None)
            vn = self._vts(name, vb.size)
            return template_to_base(self.mesh(name).vertices, vn, vb)
        if kind == "estimate":
            if name == self.base:
                return np.arange(nb, dtype=np.int64)
            from .collection import Estimate

            return Estimate(self.landmarks(name))
        if kind == "fuzzy":
            p = self.map_files.get(name)
            if p is None:
                if name == self.base:
                    return sp.identity(nb, format="csr")
                raise SourceError(f"{self.path}: shape {name!r} has no fuzzy map file; add 'map' for it")
            return self._fuzzy(name, p, nb)
        raise SourceError(f"{self.path}: unknown correspondence {kind!r}")  # pragma: no cover

    def landmarks(self, name: str):
        """``(L, 2)`` landmark pairs (column 0: base vertex, column 1: vertex of ``name``),
        or ``None`` when the shape has no landmark file."""
        self._check_name(name)
        p = self.landmark_files.get(name)
        if p is None:
            return None
        if self.base not in self.landmark_files:
            raise SourceError(f"{self.path}: shape {name!r} has landmarks but the base {self.base!r} has none; give "
                              "the base a landmark file (its landmark j matches landmark j of every shape)")
        base_lm = self._landmark_vertices(self.base, None)
        lm = self._landmark_vertices(name, base_lm.size)
        return np.column_stack([base_lm, lm])

    def _landmark_vertices(self, name, n_lines):
        p = self.landmark_files[name]
        idx = read_index_file(p, n_lines=n_lines, n_range=self._n(name), one_based=self.one_based,
                              what=f"landmark file of {name!r}",
                              fix_lines="one line per landmark, as many as the base's landmark file")
        _, first, counts = np.unique(idx, return_index=True, return_counts=True)
        if (counts > 1).any():
            j = int(np.flatnonzero(counts > 1)[0])
            dup = int(np.flatnonzero(idx == idx[first[j]])[1])
            raise SourceError(f"{p}: landmark file of {name!r}: line {dup + 1} repeats vertex {int(idx[dup])} "
                              f"(line {int(first[j]) + 1}); each landmark is a distinct vertex")
        return idx

    def _vts(self, name, n_lines):
        p = self.map_files.get(name)
        if p is None:
            raise SourceError(
                f"{self.path}: shape {name!r} has no template file (.vts); every shape, the base "
                "included, needs a 'map' with correspondence = 'template'"
            )
        return read_index_file(
            p, n_lines=n_lines, n_range=self._n(name), one_based=self.one_based,
            what=f"template file of {name!r}",
            fix_lines="the same number of template points as the base's file", digests=self._digests,
        )

    def _fuzzy(self, name, p, nb):
        if not p.is_file():
            raise SourceError(f"{p}: fuzzy map of {name!r}: file not found; check the path in the manifest")
        try:
            data = p.read_bytes()
            self._digests[str(p)] = hashlib.sha256(data).hexdigest()
            P = sp.load_npz(io.BytesIO(data))
        except Exception as exc:
            raise SourceError(
                f"{p}: fuzzy map of {name!r}: not a scipy sparse .npz file ({type(exc).__name__}: {exc}); "
                "write it with scipy.sparse.save_npz"
            ) from exc
        P = sp.csr_matrix(P, dtype=np.float64)
        want = (self._n(name), nb)
        if P.shape != want:
            raise SourceError(
                f"{p}: fuzzy map of {name!r} has shape {P.shape}, expected (n_shape, n_base) = {want}: "
                "one row per vertex of the shape, one column per base vertex"
            )
        if P.nnz and (not np.isfinite(P.data).all() or P.data.min() < 0):
            raise SourceError(f"{p}: fuzzy map of {name!r} has negative or non-finite entries")
        rows = np.asarray(P.sum(axis=1)).ravel()
        bad = np.flatnonzero(~np.isclose(rows, 1.0, atol=1e-6))
        if bad.size:
            raise SourceError(
                f"{p}: fuzzy map of {name!r}: row {int(bad[0])} sums to {rows[bad[0]]:.6g} ({bad.size} rows "
                "not summing to 1); normalise every row (a distribution over base vertices)"
            )
        return P

    def _check_identical(self, name):
        if name == self.base:
            return
        m, b = self.mesh(name), self.mesh(self.base)
        fm, fb = self.mesh_files[name], self.mesh_files[self.base]
        if m.n_vertices != b.n_vertices:
            raise SourceError(
                f"{fm}: has {m.n_vertices} vertices but the base {fb} has {b.n_vertices}: correspondence "
                "'identical' needs one tessellation; give a manifest with a p2p, template or fuzzy "
                "correspondence instead"
            )
        if m.faces.shape != b.faces.shape or not np.array_equal(m.faces, b.faces):
            nf = "a different number of faces" if m.faces.shape != b.faces.shape else "different faces"
            raise SourceError(
                f"{fm}: has {nf} than the base {fb} (same vertex count, other triangles): correspondence "
                "'identical' needs identical face arrays; give a manifest with a p2p, template or fuzzy "
                "correspondence instead"
            )


# ---------------------------------------------------------------------------
# loading
# ---------------------------------------------------------------------------


def _folder_source(path: Path, base) -> Source:
    files = [p for p in path.iterdir() if p.is_file() and p.suffix.lower() in SUPPORTED_SUFFIXES]
    if not files:
        raise SourceError(
            f"{path}: no mesh files ({', '.join(SUPPORTED_SUFFIXES)}) in this folder; point SOURCE at a "
            "folder of meshes or at a manifest (.toml / .yaml)"
        )
    files.sort(key=lambda p: (natural_key(p.stem), p.suffix))
    mesh_files = {}
    for p in files:
        if p.stem in mesh_files:
            raise SourceError(
                f"{path}: two meshes named {p.stem!r} ({mesh_files[p.stem].name}, {p.name}); shape names are "
                "file stems and must be unique -> remove or rename one"
            )
        mesh_files[p.stem] = p
    names = list(mesh_files)
    return Source(path, names, _pick_base(path, names, base), "identical", False, mesh_files)


def _pick_base(path, names, base):
    if base is None:
        return names[0]
    base = str(base)
    if base not in names:
        raise SourceError(
            f"{path}: base {base!r} is not one of the shapes ({', '.join(names[:10])}"
            f"{', ...' if len(names) > 10 else ''}); pick a shape name (a file stem)"
        )
    return base


def _read_manifest(path: Path) -> dict:
    suf = path.suffix.lower()
    try:
        if suf == ".toml":
            import tomllib

            raw = path.read_bytes()
            if raw.startswith(b"\xef\xbb\xbf"):  # a UTF-8 byte-order mark, as some Windows editors write
                raw = raw[3:]
            try:
                text = raw.decode("utf-8")
            except UnicodeDecodeError as exc:
                raise SourceError(f"{path}: manifest is not UTF-8 text ({exc}); save it as UTF-8") from None
            data = tomllib.loads(text)
        else:
            import yaml

            with open(path, "rb") as fh:
                data = yaml.safe_load(fh)
    except SourceError:
        raise
    except OSError as exc:
        raise SourceError(f"{path}: cannot read manifest ({exc.strerror or exc})") from exc
    except Exception as exc:  # tomllib.TOMLDecodeError, yaml.YAMLError
        raise SourceError(f"{path}: manifest is not valid {suf[1:].upper()} ({exc})") from exc
    if not isinstance(data, dict):
        raise SourceError(f"{path}: manifest must be a table/mapping with a 'shapes' list, got {type(data).__name__}")
    return data


def _unknown(path, keys, allowed, where):
    extra = sorted(set(keys) - allowed)
    if extra:
        raise SourceError(
            f"{path}: unknown key{'s' if len(extra) > 1 else ''} {', '.join(map(repr, extra))} in {where}; "
            f"allowed: {', '.join(sorted(allowed))}"
        )


def _manifest_source(path: Path, base, estimate: bool = False) -> Source:
    data = _read_manifest(path)
    _unknown(path, data, _TOP_KEYS, "the manifest")
    root = path.parent
    kind = data.get("correspondence", "identical")
    if kind not in CORRESPONDENCES:
        raise SourceError(f"{path}: correspondence = {kind!r} is unknown; use one of {', '.join(CORRESPONDENCES)}")
    given = kind
    if estimate:
        kind = "estimate"
    one_based = data.get("one_based", False)
    if not isinstance(one_based, bool):
        raise SourceError(f"{path}: one_based must be true or false, got {one_based!r}")
    shapes = data.get("shapes")
    if shapes is None:
        raise SourceError(f"{path}: the manifest has no 'shapes' list; list the mesh files (paths relative to it)")
    if isinstance(shapes, str):
        shapes = [shapes]
    if not isinstance(shapes, list) or not shapes:
        raise SourceError(f"{path}: 'shapes' must be a non-empty list of paths or tables")
    pattern = data.get("map")
    if pattern is not None and not isinstance(pattern, str):
        raise SourceError(f"{path}: 'map' must be a path pattern such as 'corres/{{name}}.vts'")
    lm_pattern = data.get("landmarks")
    if lm_pattern is not None and not isinstance(lm_pattern, str):
        raise SourceError(f"{path}: 'landmarks' must be a path pattern such as 'landmarks/{{name}}.txt'")
    mesh_files, map_files, landmark_files, unmatched = {}, {}, {}, {}

    def add_landmarks(name, stem, lmfile, where):
        if lmfile is None and lm_pattern is not None:
            try:
                lmfile = lm_pattern.format(name=name, stem=stem)
            except (KeyError, IndexError, ValueError) as exc:
                raise SourceError(f"{path}: 'landmarks' pattern {lm_pattern!r} is invalid ({exc}); use {{name}} or "
                                  "{stem}") from None
        if lmfile is None:
            return
        if kind != "estimate":
            raise SourceError(f"{path}: {where}: landmarks are used when maps are estimated; set correspondence = "
                              "'estimate' (or pass --maps estimate), or remove them")
        q = (root / lmfile) if not os.path.isabs(lmfile) else Path(lmfile)
        if not q.is_file():
            raise SourceError(f"{path}: {where}: landmark file {q} (of shape {name!r}) not found")
        landmark_files[name] = q

    def add(name, file, mapfile, where, lmfile=None):
        p = (root / file) if not os.path.isabs(file) else Path(file)
        if p.suffix.lower() not in SUPPORTED_SUFFIXES:
            raise SourceError(f"{path}: {where}: {file!r} is not a mesh file ({', '.join(SUPPORTED_SUFFIXES)})")
        if not p.is_file():
            raise SourceError(f"{path}: {where}: mesh file {p} not found; paths are relative to the manifest")
        name = p.stem if name is None else str(name)
        if name in mesh_files:
            raise SourceError(f"{path}: {where}: shape name {name!r} appears twice; names must be unique")
        mesh_files[name] = p
        add_landmarks(name, p.stem, lmfile, where)
        if kind == "estimate":
            return  # maps are estimated: map files (of the manifest's own kind) are not read
        from_pattern = mapfile is None and pattern is not None
        if from_pattern:
            try:
                mapfile = pattern.format(name=name, stem=p.stem)
            except (KeyError, IndexError, ValueError) as exc:
                raise SourceError(f"{path}: 'map' pattern {pattern!r} is invalid ({exc}); use {{name}} or {{stem}}") from None
        if mapfile is not None:
            if kind == "identical":
                raise SourceError(f"{path}: {where}: 'map' given but correspondence = 'identical'; set the correspondence")
            q = (root / mapfile) if not os.path.isabs(mapfile) else Path(mapfile)
            if from_pattern and kind == "fuzzy" and not q.is_file():
                unmatched[name] = q  # allowed for the base only (identity), checked below
                return
            if not q.is_file():
                raise SourceError(f"{path}: {where}: correspondence file {q} (of shape {name!r}) not found")
            map_files[name] = q

    for i, entry in enumerate(shapes):
        where = f"shapes[{i}]"
        if isinstance(entry, str):
            if glob.has_magic(entry):
                hits = sorted(glob.glob(str(root / entry)), key=lambda s: natural_key(Path(s).name))
                hits = [h for h in hits if Path(h).suffix.lower() in SUPPORTED_SUFFIXES]
                if not hits:
                    raise SourceError(f"{path}: {where}: pattern {entry!r} matches no mesh file")
                for h in hits:
                    add(None, h, None, where)
            else:
                add(None, entry, None, where)
        elif isinstance(entry, dict):
            _unknown(path, entry, _SHAPE_KEYS, where)
            if "file" not in entry:
                raise SourceError(f"{path}: {where} has no 'file' (the mesh path)")
            add(entry.get("name"), str(entry["file"]), entry.get("map"), where,
                None if entry.get("landmarks") is None else str(entry["landmarks"]))
        else:
            raise SourceError(f"{path}: {where} must be a path or a table, got {entry!r}")
    names = list(mesh_files)
    base = _pick_base(path, names, data.get("base") if base is None else base)
    pair_maps = []
    maps = [] if estimate else data.get("maps", [])
    if maps and kind != "p2p":
        raise SourceError(f"{path}: 'maps' entries need correspondence = 'p2p' (it is {kind!r})")
    if not isinstance(maps, list):
        raise SourceError(f"{path}: 'maps' must be a list of {{from, to, file}} entries")
    for i, e in enumerate(maps):
        where = f"maps[{i}]"
        if not isinstance(e, dict):
            raise SourceError(f"{path}: {where} must be a table {{from, to, file}}, got {e!r}")
        _unknown(path, e, _MAP_KEYS, where)
        miss = [k for k in ("from", "to", "file") if k not in e]
        if miss:
            raise SourceError(f"{path}: {where} lacks {', '.join(miss)}")
        frm, to = str(e["from"]), str(e["to"])
        for s in (frm, to):
            if s not in mesh_files:
                raise SourceError(f"{path}: {where} names shape {s!r}, which is not in 'shapes'")
        q = root / str(e["file"])
        if not q.is_file():
            raise SourceError(f"{path}: {where}: map file {q} ({frm} -> {to}) not found")
        pair_maps.append((frm, to, q))
    if landmark_files and base not in landmark_files:
        raise SourceError(f"{path}: {len(landmark_files)} shape(s) have landmark files but the base {base!r} has none; "
                          "give the base one (its landmark j matches landmark j of every shape)")
    if given == "estimate" and (pattern is not None or any(isinstance(e, dict) and "map" in e for e in shapes)):
        raise SourceError(f"{path}: 'map' given but correspondence = 'estimate' (maps are estimated); remove it or "
                          "set the correspondence it belongs to")
    src = Source(path, names, base, kind, one_based, mesh_files, map_files, pair_maps, landmark_files)
    if kind == "template":
        missing = [n for n in names if n not in map_files]
        if missing:
            raise SourceError(
                f"{path}: correspondence = 'template' but {len(missing)} shape(s) have no template file "
                f"(first: {missing[0]!r}); give 'map' per shape or a pattern map = 'corres/{{name}}.vts'"
            )
    elif kind == "fuzzy":
        missing = [n for n in names if n not in map_files and n != base]
        if missing:
            raise SourceError(
                f"{path}: correspondence = 'fuzzy' but shape {missing[0]!r} has no .npz map file "
                + (f"({unmatched[missing[0]]} not found) " if missing[0] in unmatched else "")
                + f"({len(missing)} missing); give 'map' per shape or a pattern (only the base's may be omitted)"
            )
    elif kind == "p2p":
        src._chains()  # every shape must reach the base
    return src


def load_source(path, *, base: str | None = None, maps: str = "given") -> Source:
    """Read a collection: a folder of meshes or a manifest (TOML / YAML).

    Parameters
    ----------
    path : path
        A folder (meshes, correspondence ``identical``) or a ``.toml`` /
        ``.yaml`` / ``.yml`` manifest (see the module docstring).
    base : str, optional
        Name of the base shape; overrides the manifest's ``base``
        (default: the first shape).
    maps : {"given", "estimate"}
        ``"given"``: the correspondence the folder (identical) or manifest
        names; ``"estimate"``: every member's map to the base is estimated
        (correspondence ``estimate``; a manifest's map files are ignored, its
        landmark files used).

    Returns
    -------
    Source

    Raises
    ------
    SourceError
        Missing or unreadable files, unknown keys, a base that is not a shape,
        p2p maps that do not reach the base, ...; the message names the file.
    """
    p = Path(os.fspath(path))
    if not p.exists():
        raise SourceError(f"{p}: not found (current directory: {os.getcwd()}); give a folder of meshes or a manifest")
    if maps not in MAPS:
        raise SourceError(f"maps={maps!r} is unknown; use one of {', '.join(MAPS)}")
    p = Path(os.path.abspath(p))  # workers of another process or machine open the same files
    if p.is_dir():
        src = _folder_source(p, base)
        if maps == "estimate":
            src.kind = "estimate"
        return src
    if p.suffix.lower() in MANIFEST_SUFFIXES:
        return _manifest_source(p, base, estimate=maps == "estimate")
    raise SourceError(
        f"{p}: not a folder and not a manifest ({', '.join(MANIFEST_SUFFIXES)}); point SOURCE at a folder of "
        "meshes or at a collection manifest"
    )
