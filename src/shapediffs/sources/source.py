"""The :class:`Source`: a collection on disk, lazy meshes and correspondences (formats: :mod:`shapediffs.sources`)."""

from __future__ import annotations

import hashlib
import io
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import scipy.sparse as sp

from ..correspondence import template_to_base
from ..mesh import Mesh, load_mesh
from .files import SourceError, read_index_file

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
    correspondence_kind : str
        How the shapes correspond to the base (the manifest's ``correspondence``):
        ``identical``, ``p2p``, ``template``, ``fuzzy`` or ``estimate``.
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
    correspondence_kind: str = "identical"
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
        return (
            f"Source({str(self.path)!r}, {len(self.names)} shapes, base={self.base!r}, "
            f"correspondence={self.correspondence_kind!r})"
        )

    # -- files ------------------------------------------------------------
    def _check_name(self, name):
        if name not in self.mesh_files:
            raise KeyError(
                f"no shape named {name!r} in {self.path} (shapes: {', '.join(self.names[:8])}"
                f"{', ...' if len(self.names) > 8 else ''})"
            )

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
        if self.correspondence_kind != "p2p" or name == self.base:
            return []
        return self.chains()[name]

    def chains(self) -> dict:
        """Every shape's ``p2p`` chain of maps to the base (name -> ``[(from, to, Path), ...]``); raises
        :class:`SourceError` when a shape cannot reach the base."""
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
        if self.correspondence_kind == "p2p":
            for frm, _, p in self.map_chain(name):
                if frm != name:
                    files.append(self.mesh_files[frm])  # line counts are checked against it
                files.append(p)
        elif self.correspondence_kind == "template":
            files += [self.map_files[name], self.map_files[self.base]]
        elif self.correspondence_kind == "fuzzy" and name in self.map_files:
            files.append(self.map_files[name])
        elif self.correspondence_kind == "estimate" and name in self.landmark_files:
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
        correspondence = self.correspondence_kind
        if correspondence == "identical":
            self._check_identical(name)
            return None
        nb = self._n(self.base)
        if correspondence == "p2p":
            if name == self.base:
                return np.arange(nb, dtype=np.int64)
            T = None
            for frm, to, p in self.map_chain(name):
                t = read_index_file(
                    p,
                    n_lines=self._n(frm),
                    n_range=self._n(to),
                    one_based=self.one_based,
                    what=f"p2p map {frm} -> {to}",
                    fix_lines=f"one line per vertex of {frm!r}, {self.mesh_files[frm].name}",
                    digests=self._digests,
                )
                T = t if T is None else t[T]
            return T
        if correspondence == "template":
            if name == self.base:
                return np.arange(nb, dtype=np.int64)
            vb = self._vts(self.base, None)
            vn = self._vts(name, vb.size)
            return template_to_base(self.mesh(name).vertices, vn, vb)
        if correspondence == "estimate":
            if name == self.base:
                return np.arange(nb, dtype=np.int64)
            from ..collection import Estimate

            return Estimate(self.landmarks(name))
        if correspondence == "fuzzy":
            p = self.map_files.get(name)
            if p is None:
                if name == self.base:
                    return sp.identity(nb, format="csr")
                raise SourceError(f"{self.path}: shape {name!r} has no fuzzy map file; add 'map' for it")
            return self._fuzzy(name, p, nb)
        raise SourceError(f"{self.path}: unknown correspondence {correspondence!r}")  # pragma: no cover

    def landmarks(self, name: str):
        """``(L, 2)`` landmark pairs (column 0: base vertex, column 1: vertex of ``name``),
        or ``None`` when the shape has no landmark file."""
        self._check_name(name)
        p = self.landmark_files.get(name)
        if p is None:
            return None
        if self.base not in self.landmark_files:
            raise SourceError(
                f"{self.path}: shape {name!r} has landmarks but the base {self.base!r} has none; give "
                "the base a landmark file (its landmark j matches landmark j of every shape)"
            )
        base_lm = self._landmark_vertices(self.base, None)
        lm = self._landmark_vertices(name, base_lm.size)
        return np.column_stack([base_lm, lm])

    def _landmark_vertices(self, name, n_lines):
        p = self.landmark_files[name]
        idx = read_index_file(
            p,
            n_lines=n_lines,
            n_range=self._n(name),
            one_based=self.one_based,
            what=f"landmark file of {name!r}",
            fix_lines="one line per landmark, as many as the base's landmark file",
        )
        _, first, counts = np.unique(idx, return_index=True, return_counts=True)
        if (counts > 1).any():
            j = int(np.flatnonzero(counts > 1)[0])
            dup = int(np.flatnonzero(idx == idx[first[j]])[1])
            raise SourceError(
                f"{p}: landmark file of {name!r}: line {dup + 1} repeats vertex {int(idx[dup])} "
                f"(line {int(first[j]) + 1}); each landmark is a distinct vertex"
            )
        return idx

    def _vts(self, name, n_lines):
        p = self.map_files.get(name)
        if p is None:
            raise SourceError(
                f"{self.path}: shape {name!r} has no template file (.vts); every shape, the base "
                "included, needs a 'map' with correspondence = 'template'"
            )
        return read_index_file(
            p,
            n_lines=n_lines,
            n_range=self._n(name),
            one_based=self.one_based,
            what=f"template file of {name!r}",
            fix_lines="the same number of template points as the base's file",
            digests=self._digests,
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
