"""Triangle meshes: loading, saving and validation.

The vertex order of a mesh is the point-to-point correspondence in this
project (``vertex i`` of one shape matches ``vertex i`` of another shape with
the same tessellation, and ``.vts`` / map files index vertices by position).
Loading therefore never reorders, merges or drops vertices, with one
exception: STL files store unconnected triangles, so their coincident corners
are merged (see :func:`load_mesh`).

Main entry points
-----------------
:class:`Mesh`
    An immutable, validated triangle mesh with cached geometry.
:func:`load_mesh`, :func:`save_mesh`
    OFF, OBJ, PLY and STL input and output.
:func:`check_mesh`
    Validate plain ``(vertices, faces)`` arrays.

Validation
----------
*Fatal* faults raise :class:`MeshError` (a :class:`ValueError`) whose message
names the file (or ``"<arrays>"`` / the mesh name), the fault, how many
elements are affected, the first one, and what to do about it:

* file missing, unreadable, unparsable or with an unsupported suffix;
* wrong array shapes or dtypes (vertices must be ``(n, 3)`` real numbers,
  faces ``(m, 3)`` integers);
* no vertices or no faces;
* face indices out of range or negative;
* non-finite (NaN / inf) vertex coordinates;
* faces with a repeated vertex index (including polygons that cannot be
  triangulated: fewer than 3 vertices or repeated indices);
* (numerically) zero-area faces, see :data:`ZERO_AREA_RTOL` and
  :data:`NEEDLE_RTOL`;
* unreferenced vertices (they would get zero mass in a Laplacian).

*Non-fatal* conditions produce a :class:`MeshWarning` and are counted in
:class:`MeshReport`; such meshes are still returned (the robust Laplacian
used elsewhere in the package copes with them):

* non-manifold edges (shared by more than two faces);
* non-manifold vertices (incident faces form more than one edge-connected
  fan, e.g. two cones touching at their tips);
* several connected components.

Boundary edges (holes, open surfaces) are counted but not warned about.
"""

from __future__ import annotations

import hashlib
import io
import os
import secrets
import warnings
from collections import OrderedDict
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Callable

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

__all__ = [
    "MeshError",
    "MeshWarning",
    "MeshReport",
    "Mesh",
    "load_mesh",
    "save_mesh",
    "check_mesh",
    "SUPPORTED_SUFFIXES",
    "ZERO_AREA_RTOL",
    "NEEDLE_RTOL",
]

#: File suffixes understood by :func:`load_mesh` and :func:`save_mesh`.
SUPPORTED_SUFFIXES = (".off", ".obj", ".ply", ".stl")

#: A face is degenerate if its area is at most ``ZERO_AREA_RTOL`` times the
#: mean face area of the mesh (it vanishes at the scale of the mesh) ...
ZERO_AREA_RTOL = 1e-14
#: ... or if twice its area (the norm of the edge cross product) is at most
#: ``NEEDLE_RTOL`` times its longest edge squared (collinear or coincident
#: corners up to rounding: a smallest angle below about 1e-10 rad, where
#: cotangent weights are meaningless).
NEEDLE_RTOL = 1e-10


class MeshError(ValueError):
    """A mesh (file or arrays) cannot be used.

    The message names the file (or ``"<arrays>"`` / the mesh name), the fault
    and what to do about it.
    """


class MeshWarning(UserWarning):
    """A mesh is usable but unusual (non-manifold or disconnected)."""


# --------------------------------------------------------------------------
# report
# --------------------------------------------------------------------------


@dataclass(frozen=True)
class MeshReport:
    """Non-fatal topological diagnostics of a triangle mesh.

    Attributes
    ----------
    n_components : int
        Number of connected components (vertices joined by edges; vertices
        not referenced by any face are not counted).
    n_boundary_edges : int
        Edges used by exactly one face (0 for a closed surface).
    n_nonmanifold_edges : int
        Edges shared by more than two faces.
    n_nonmanifold_vertices : int
        Vertices whose incident faces form more than one fan (groups of
        faces connected through edges at that vertex), e.g. the tip shared
        by two cones or the corner shared by a "bowtie" of two triangles.
        Endpoints of non-manifold edges are not counted here (they are
        reported through ``n_nonmanifold_edges``).
    """

    n_components: int
    n_boundary_edges: int
    n_nonmanifold_edges: int
    n_nonmanifold_vertices: int

    @property
    def is_manifold(self) -> bool:
        """True when there are no non-manifold edges or vertices."""
        return self.n_nonmanifold_edges == 0 and self.n_nonmanifold_vertices == 0

    @property
    def is_connected(self) -> bool:
        """True when the mesh has exactly one connected component."""
        return self.n_components == 1

    @property
    def is_closed(self) -> bool:
        """True when there are no boundary edges."""
        return self.n_boundary_edges == 0

    def summary(self) -> str:
        """One-line human readable summary, e.g. for logs and ``repr``."""
        parts = [
            f"{self.n_components} component{'s' if self.n_components != 1 else ''}",
            "closed"
            if self.is_closed
            else f"{self.n_boundary_edges} boundary edge"
            f"{'s' if self.n_boundary_edges != 1 else ''}",
        ]
        if self.is_manifold:
            parts.append("manifold")
        else:
            parts.append(
                f"non-manifold ({self.n_nonmanifold_edges} edges, "
                f"{self.n_nonmanifold_vertices} vertices)"
            )
        return ", ".join(parts)


# --------------------------------------------------------------------------
# array checks
# --------------------------------------------------------------------------


def _plural(k: int, word: str) -> str:
    if k == 1:
        return f"{k} {word}"
    return f"{k} {word[:-2]}ices" if word.endswith("vertex") else f"{k} {word}s"


def _as_vertices(vertices, label: str) -> np.ndarray:
    """Vertices as a fresh C-contiguous float64 (n, 3) array (shape/dtype checks)."""
    try:
        v = np.asarray(vertices)
    except Exception as exc:  # ragged lists etc.
        raise MeshError(
            f"{label}: vertices cannot be converted to an array ({exc}); "
            "pass an (n, 3) array of coordinates"
        ) from exc
    if v.ndim != 2 or v.shape[1] != 3:
        raise MeshError(
            f"{label}: vertices must have shape (n, 3), got {v.shape}; "
            "pass one row of x, y, z coordinates per vertex"
        )
    if v.dtype.kind not in "biuf":
        raise MeshError(
            f"{label}: vertices must be real numbers, got dtype {v.dtype}; "
            "convert them with np.asarray(vertices, dtype=float)"
        )
    if v.shape[0] == 0:
        raise MeshError(f"{label}: mesh is empty (no vertices); check the input")
    return np.array(v, dtype=np.float64, order="C", copy=True)


def _as_arrays(vertices, faces, label: str) -> tuple[np.ndarray, np.ndarray]:
    """Shape / dtype / emptiness / index-range checks (always performed).

    Returns C-contiguous copies: vertices float64 (n, 3), faces int64 (m, 3).
    """
    v = _as_vertices(vertices, label)
    try:
        f = np.asarray(faces)
    except Exception as exc:
        raise MeshError(
            f"{label}: faces cannot be converted to an array ({exc}); "
            "pass an (m, 3) integer array of vertex indices"
        ) from exc
    if f.ndim != 2 or f.shape[1] != 3:
        raise MeshError(
            f"{label}: faces must have shape (m, 3) (triangles), got {f.shape}; "
            "triangulate polygons first (e.g. split quads into two triangles)"
        )
    if f.dtype.kind not in "iu":
        raise MeshError(
            f"{label}: faces must be integers, got dtype {f.dtype}; "
            "convert them with np.asarray(faces, dtype=np.int64) "
            "(indices are 0-based)"
        )
    n = v.shape[0]
    if f.shape[0] == 0:
        raise MeshError(
            f"{label}: mesh has {_plural(n, 'vertex')} but no faces "
            "(a point cloud?); a triangle mesh is needed"
        )
    if f.dtype == np.uint64:  # huge values must stay out of range, not wrap
        f = np.minimum(f, np.uint64(n))
    f = np.array(f, dtype=np.int64, order="C", copy=True)
    bad = (f < 0) | (f >= n)
    if bad.any():
        rows = np.flatnonzero(bad.any(axis=1))
        first = int(rows[0])
        if (f < 0).any():
            hint = "face indices must be 0-based and non-negative"
        elif f.max() == n and f.min() >= 1:
            hint = "face indices are 0-based here (subtract 1 from 1-based indices)"
        else:
            hint = "check that faces and vertices belong together"
        raise MeshError(
            f"{label}: {_plural(len(rows), 'face')} with vertex indices outside "
            f"0..{n - 1} (first: face {first} = {f[first].tolist()}); {hint}"
        )
    return v, f


def _cross_and_lengths(v: np.ndarray, f: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per face: cross product (m, 3) of two edges, longest squared edge (m,)."""
    p0, p1, p2 = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    with np.errstate(invalid="ignore", over="ignore"):  # NaN / inf corners
        e1 = p1 - p0
        e2 = p2 - p0
        e3 = p2 - p1
        cr = np.cross(e1, e2)
        lmax2 = np.maximum(
            np.maximum(np.einsum("ij,ij->i", e1, e1), np.einsum("ij,ij->i", e2, e2)),
            np.einsum("ij,ij->i", e3, e3),
        )
    return cr, lmax2


def _vertex_faults(v: np.ndarray, f: np.ndarray) -> tuple[list[str], np.ndarray | None]:
    """Faults that depend on coordinates: non-finite and zero-area faces.

    Also returns the per-face cross products (m, 3) when they were computed.
    """
    faults: list[str] = []
    cr = None
    finite_v = np.isfinite(v).all(axis=1)
    if not finite_v.all():
        bad = np.flatnonzero(~finite_v)
        faults.append(
            f"{_plural(len(bad), 'vertex')} with NaN or infinite coordinates "
            f"(first: vertex {int(bad[0])} = {v[bad[0]].tolist()}) -> fix or "
            "remove them at the source; no operator can use such coordinates"
        )
    # Zero-area test on faces with finite corners and distinct indices only
    # (repeated indices are reported separately).
    distinct = (f[:, 0] != f[:, 1]) & (f[:, 1] != f[:, 2]) & (f[:, 0] != f[:, 2])
    ok = distinct & finite_v[f].all(axis=1)
    if ok.any():
        cr, lmax2 = _cross_and_lengths(v, f)
        area = 0.5 * np.sqrt(np.einsum("ij,ij->i", cr, cr))
        mean_area = float(area[ok].mean())
        degenerate = ok & (
            (area <= ZERO_AREA_RTOL * mean_area) | (area <= 0.5 * NEEDLE_RTOL * lmax2)
        )
        if degenerate.any():
            bad = np.flatnonzero(degenerate)
            faults.append(
                f"{_plural(len(bad), 'face')} with (numerically) zero area "
                f"(first: face {int(bad[0])} = {f[bad[0]].tolist()}; tolerance: "
                f"area <= {ZERO_AREA_RTOL:g} x mean face area or <= "
                f"{NEEDLE_RTOL / 2:g} x longest edge^2) -> remove degenerate faces "
                "(e.g. trimesh: m.update_faces(m.nondegenerate_faces())), or load "
                "with validate=False and use the robust Laplacian"
            )
    return faults, cr


def _face_faults(f: np.ndarray, n: int) -> list[str]:
    """Faults that depend on faces only: repeated indices, unreferenced vertices."""
    faults: list[str] = []
    rep = (f[:, 0] == f[:, 1]) | (f[:, 1] == f[:, 2]) | (f[:, 0] == f[:, 2])
    if rep.any():
        bad = np.flatnonzero(rep)
        faults.append(
            f"{_plural(len(bad), 'face')} with a repeated vertex index "
            f"(first: face {int(bad[0])} = {f[bad[0]].tolist()}) -> remove these "
            "degenerate faces, or load with validate=False and use the robust "
            "Laplacian"
        )
    used = np.bincount(f.ravel(), minlength=n) > 0
    if not used.all():
        bad = np.flatnonzero(~used)
        faults.append(
            f"{_plural(len(bad), 'vertex')} not used by any face (first: vertex "
            f"{int(bad[0])}) -> remove unreferenced vertices (e.g. trimesh: "
            "m.remove_unreferenced_vertices(); note that this renumbers vertices "
            "and so changes the vertex correspondence), or load with "
            "validate=False"
        )
    return faults


def _raise_faults(label: str, faults: list[str]) -> None:
    if faults:
        if len(faults) == 1:
            raise MeshError(f"{label}: invalid mesh: {faults[0]}")
        lines = "\n".join(f"  - {x}" for x in faults)
        raise MeshError(f"{label}: invalid mesh ({len(faults)} problems):\n{lines}")


@dataclass(frozen=True)
class _Topology:
    edges: np.ndarray  # (e, 2) unique undirected, rows sorted, lexicographic
    report: MeshReport


#: Topologies of the last few face arrays seen, by content: the meshes of a
#: collection usually share one tessellation, and the topology (13 ms of the
#: 29 ms a 14K-vertex OFF file took to load) depends on the faces alone.
_TOPOLOGY_CACHE: "OrderedDict[tuple, _Topology]" = OrderedDict()
_TOPOLOGY_CACHE_SIZE = 8


def faces_key(f: np.ndarray, n: int) -> tuple:
    """A key of a triangulation's content: ``(n, shape, BLAKE2b digest of the faces)``.

    Equal for the meshes of one tessellation; derived quantities that depend on
    the faces alone (topology, the stiffness matrix's sparsity pattern) are
    cached by it.
    """
    f = np.ascontiguousarray(f, dtype=np.int64)
    return (int(n), f.shape, hashlib.blake2b(memoryview(f).cast("B"), digest_size=20).digest())


def _topology(f: np.ndarray, n: int, key: tuple | None = None) -> _Topology:
    """:func:`_topology_of`, cached by the faces' content (:func:`faces_key`)."""
    f = np.ascontiguousarray(f, dtype=np.int64)
    key = faces_key(f, n) if key is None else key
    topo = _TOPOLOGY_CACHE.get(key)
    if topo is None:
        topo = _topology_of(f, n)
        _TOPOLOGY_CACHE[key] = topo
        while len(_TOPOLOGY_CACHE) > _TOPOLOGY_CACHE_SIZE:
            _TOPOLOGY_CACHE.popitem(last=False)
    else:
        _TOPOLOGY_CACHE.move_to_end(key)
    return topo


def _topology_of(f: np.ndarray, n: int) -> _Topology:
    """Edges and :class:`MeshReport` of faces ``f`` (m, 3) over ``n`` vertices.

    Half-edge ``h = i * m + j`` runs from corner ``i`` to corner ``i + 1``
    (mod 3) of face ``j``. Corners use the same numbering, so the corner at
    the start of half-edge ``h`` is ``h`` and the one at its end is
    ``h + m`` (``h - 2m`` for ``i = 2``).

    Non-manifold vertices: corners at the same vertex of two faces that share
    an edge are linked; each connected component of this corner graph is one
    fan, and lies at a single vertex.
    """
    m = f.shape[0]
    start = f.T.reshape(-1)  # (3m,) start vertex of half-edge h
    end = np.concatenate([f[:, 1], f[:, 2], f[:, 0]])
    start_is_lo = start < end
    lo = np.where(start_is_lo, start, end)
    hi = np.where(start_is_lo, end, start)
    key = lo * np.int64(n) + hi
    order = np.argsort(key)
    ks = key[order]
    new = np.empty(ks.shape[0], dtype=bool)
    new[0] = True
    np.not_equal(ks[1:], ks[:-1], out=new[1:])
    starts = np.flatnonzero(new)
    counts = np.diff(np.append(starts, ks.shape[0]))
    first_he = order[starts]
    edges = np.stack([lo[first_he], hi[first_he]], axis=1)
    n_boundary = int((counts == 1).sum())
    n_nonmanifold_e = int((counts > 2).sum())

    # pairs (p, q) of half-edges on the same undirected edge (consecutive in
    # sorted order; k faces on an edge give a chain of k - 1 pairs)
    same = np.flatnonzero(~new[1:])
    p = order[same]
    q = order[same + 1]

    def lo_hi_corners(h):
        endc = h + m
        endc[h >= 2 * m] -= 3 * m
        s_lo = start_is_lo[h]
        return np.where(s_lo, h, endc), np.where(s_lo, endc, h)

    plo, phi = lo_hi_corners(p)
    qlo, qhi = lo_hi_corners(q)
    rows = np.concatenate([plo, phi])
    cols = np.concatenate([qlo, qhi])
    g = sp.coo_matrix((np.ones(rows.shape[0]), (rows, cols)), shape=(3 * m, 3 * m))
    n_lab, labels = connected_components(g, directed=True, connection="weak")
    comp_vertex = np.empty(n_lab, dtype=np.int64)
    comp_vertex[labels] = start
    fans = np.bincount(comp_vertex, minlength=n)
    n_nonmanifold_v = int((fans > 1).sum())

    gv = sp.coo_matrix(
        (np.ones(edges.shape[0]), (edges[:, 0], edges[:, 1])), shape=(n, n)
    )
    n_comp, _ = connected_components(gv, directed=True, connection="weak")
    n_unref = int((fans == 0).sum())
    report = MeshReport(
        n_components=int(n_comp) - n_unref,
        n_boundary_edges=n_boundary,
        n_nonmanifold_edges=n_nonmanifold_e,
        n_nonmanifold_vertices=n_nonmanifold_v,
    )
    edges.flags.writeable = False
    return _Topology(edges=edges, report=report)


def _warn_report(report: MeshReport, label: str, stacklevel: int) -> None:
    msgs = []
    if report.n_nonmanifold_edges:
        msgs.append(
            f"{_plural(report.n_nonmanifold_edges, 'non-manifold edge')} "
            "(shared by more than 2 faces)"
        )
    if report.n_nonmanifold_vertices:
        msgs.append(
            f"{_plural(report.n_nonmanifold_vertices, 'non-manifold vertex')} "
            "(one-ring is not a single fan)"
        )
    if report.n_components > 1:
        msgs.append(f"{report.n_components} connected components")
    if msgs:
        warnings.warn(
            f"{label}: {'; '.join(msgs)}. The mesh is usable, but cotangent "
            "operators may be unreliable; prefer the robust Laplacian, and "
            "expect one zero eigenvalue per component.",
            MeshWarning,
            stacklevel=stacklevel + 1,
        )


def check_mesh(vertices, faces, source: str = "<arrays>") -> MeshReport:
    """Validate a triangle mesh given as arrays.

    Parameters
    ----------
    vertices : array_like, shape (n, 3)
        Vertex coordinates (real numbers).
    faces : array_like, shape (m, 3)
        0-based integer vertex indices of the triangles.
    source : str, optional
        Name used in messages (a file path, a mesh name or ``"<arrays>"``).

    Returns
    -------
    MeshReport
        Non-fatal diagnostics (components, boundary and non-manifold counts).

    Raises
    ------
    MeshError
        For any fatal fault listed in the module docstring (all faults found
        are listed in one message).

    Warns
    -----
    MeshWarning
        For non-manifold edges or vertices and for several components.
    """
    v, f = _as_arrays(vertices, faces, source)
    _raise_faults(source, _vertex_faults(v, f)[0] + _face_faults(f, v.shape[0]))
    topo = _topology(f, v.shape[0])
    _warn_report(topo.report, source, stacklevel=2)
    return topo.report


# --------------------------------------------------------------------------
# Mesh
# --------------------------------------------------------------------------


class Mesh:
    """A validated triangle mesh. vertices (n, 3) float64, faces (m, 3) int64, 0-based.

    Parameters
    ----------
    vertices : array_like, shape (n, 3)
        Vertex coordinates. Copied; the stored array is read-only.
    faces : array_like, shape (m, 3)
        0-based integer vertex indices of the triangles. Copied, read-only.
    name : str, optional
        Display name. Default: the stem of ``source`` if given, else ``"mesh"``.
    source : str or path-like, optional
        File the mesh was read from (used in messages and as provenance).
    validate : bool, default True
        Run all checks of :func:`check_mesh`: raise :class:`MeshError` on
        fatal faults and warn :class:`MeshWarning` for non-manifold or
        disconnected meshes. With ``validate=False`` only the structural
        checks run (shapes and dtypes, non-empty, face indices in range: no
        computation on the mesh is possible without them) and no warnings
        are issued; use this for the robust-Laplacian path on meshes with
        degenerate faces or unreferenced vertices.

    Attributes
    ----------
    vertices : ndarray, shape (n, 3), float64, read-only
    faces : ndarray, shape (m, 3), int64, read-only
    name : str
    source : str or None

    Notes
    -----
    Meshes are immutable: use :meth:`copy` or :meth:`scaled` to derive new
    ones. Geometry (areas, normals, edges, report, hash) is computed lazily
    and cached.
    """

    def __init__(self, vertices, faces, name=None, *, source=None, validate=True):
        source = None if source is None else os.fspath(source)
        if name is None:
            name = Path(source).stem if source else "mesh"
        name = str(name)
        label = source if source else (f"mesh {name!r}" if name != "mesh" else "<arrays>")
        v, f = _as_arrays(vertices, faces, label)
        if validate:
            faults, cr = _vertex_faults(v, f)
            _raise_faults(label, faults + _face_faults(f, v.shape[0]))
            if cr is not None:
                self.__dict__["_cross"] = cr
            key = faces_key(f, v.shape[0])
            self.__dict__["_faces_key"] = key
            topo = _topology(f, v.shape[0], key)
            _warn_report(topo.report, label, stacklevel=_caller_stacklevel())
            self.__dict__["_topo"] = topo
        v.flags.writeable = False
        f.flags.writeable = False
        self._vertices = v
        self._faces = f
        self._name = name
        self._source = source
        self._validate = bool(validate)
        self._label = label

    # ---- basic attributes -------------------------------------------------
    @property
    def vertices(self) -> np.ndarray:
        """ndarray, shape (n, 3): vertex coordinates (float64, read-only)."""
        return self._vertices

    @property
    def faces(self) -> np.ndarray:
        """ndarray, shape (m, 3): 0-based triangle vertex indices (int64, read-only)."""
        return self._faces

    @property
    def name(self) -> str:
        """str: display name."""
        return self._name

    @property
    def source(self) -> str | None:
        """str or None: path of the file the mesh was loaded from."""
        return self._source

    @property
    def n_vertices(self) -> int:
        """int: number of vertices n."""
        return int(self._vertices.shape[0])

    @property
    def n_faces(self) -> int:
        """int: number of faces m."""
        return int(self._faces.shape[0])

    # ---- cached geometry ---------------------------------------------------
    @cached_property
    def _cross(self) -> np.ndarray:
        cr, _ = _cross_and_lengths(self._vertices, self._faces)
        return cr

    @cached_property
    def face_areas(self) -> np.ndarray:
        """ndarray, shape (m,): area of each face."""
        cr = self._cross
        a = 0.5 * np.sqrt(np.einsum("ij,ij->i", cr, cr))
        a.flags.writeable = False
        return a

    @cached_property
    def area(self) -> float:
        """float: total surface area."""
        return float(self.face_areas.sum())

    @cached_property
    def face_normals(self) -> np.ndarray:
        """ndarray, shape (m, 3): unit face normals (right-hand rule on the
        face's vertex order); zero rows for zero-area faces."""
        cr = self._cross
        norm = np.sqrt(np.einsum("ij,ij->i", cr, cr))
        out = np.zeros_like(cr)
        nz = norm > 0
        out[nz] = cr[nz] / norm[nz, None]
        out.flags.writeable = False
        return out

    @cached_property
    def vertex_normals(self) -> np.ndarray:
        """ndarray, shape (n, 3): area-weighted unit vertex normals (sum of
        the incident faces' area vectors, normalised); zero rows where that
        sum vanishes."""
        cr = self._cross
        f = self._faces
        n = self.n_vertices
        acc = np.empty((n, 3))
        idx = f.ravel()
        for k in range(3):
            acc[:, k] = np.bincount(idx, weights=np.repeat(cr[:, k], 3), minlength=n)
        norm = np.sqrt(np.einsum("ij,ij->i", acc, acc))
        nz = norm > 0
        acc[nz] /= norm[nz, None]
        acc[~nz] = 0.0
        acc.flags.writeable = False
        return acc

    @cached_property
    def _topo(self) -> _Topology:
        return _topology(self._faces, self.n_vertices, self._faces_key)

    @cached_property
    def _faces_key(self) -> tuple:
        return faces_key(self._faces, self.n_vertices)

    @property
    def edges(self) -> np.ndarray:
        """ndarray, shape (e, 2), int64: unique undirected edges ``(i, j)``
        with ``i < j``, rows in lexicographic order (read-only)."""
        return self._topo.edges

    @property
    def report(self) -> MeshReport:
        """MeshReport: components, boundary and non-manifold counts."""
        return self._topo.report

    @cached_property
    def content_hash(self) -> str:
        """str: SHA-256 hex digest of the vertex and face arrays (shapes,
        dtypes and bytes; little-endian). Independent of name and source,
        stable across runs and platforms."""
        v = np.ascontiguousarray(self._vertices, dtype="<f8")
        f = np.ascontiguousarray(self._faces, dtype="<i8")
        h = hashlib.sha256()
        h.update(f"shapediffs.Mesh v=<f8{v.shape} f=<i8{f.shape};".encode())
        h.update(v.tobytes())
        h.update(f.tobytes())
        return h.hexdigest()

    # ---- derived meshes ----------------------------------------------------
    def copy(self, vertices=None, name=None) -> "Mesh":
        """A mesh with the same faces and, optionally, new vertex positions.

        Parameters
        ----------
        vertices : array_like, shape (n, 3), optional
            New coordinates (same number of vertices). Default: the current
            ones.
        name : str, optional
            Default: this mesh's name.

        Returns
        -------
        Mesh
            Validated like this mesh (coordinate checks only: the topology is
            shared, so topology warnings are not repeated). ``source`` is kept
            only when the vertices are unchanged.
        """
        new = object.__new__(Mesh)
        label_name = self._name if name is None else str(name)
        if vertices is None:
            v = self._vertices
            source = self._source
            label = self._label
        else:
            source = None
            label = f"mesh {label_name!r}"
            v = _as_vertices(vertices, label)
            if v.shape[0] != self.n_vertices:
                raise MeshError(
                    f"{label}: copy() needs {self.n_vertices} vertices (same faces), "
                    f"got {v.shape[0]}; build a new Mesh for a different tessellation"
                )
            if self._validate:
                faults, cr = _vertex_faults(v, self._faces)
                _raise_faults(label, faults)
                if cr is not None:
                    new.__dict__["_cross"] = cr
            v.flags.writeable = False
        new._vertices = v
        new._faces = self._faces
        new._name = label_name
        new._source = source
        new._validate = self._validate
        new._label = label
        for cached in ("_topo", "_faces_key"):  # the faces are shared
            if cached in self.__dict__:
                new.__dict__[cached] = self.__dict__[cached]
        return new

    def scaled(self, s) -> "Mesh":
        """A copy with all coordinates multiplied by ``s``.

        Parameters
        ----------
        s : float
            Positive, finite scale factor (areas scale by ``s**2``).

        Returns
        -------
        Mesh
        """
        s = float(s)
        if not np.isfinite(s) or s <= 0:
            raise ValueError(
                f"{self._label}: scale factor must be positive and finite, got {s}"
            )
        return self.copy(vertices=self._vertices * s)

    def to_trimesh(self):
        """``trimesh.Trimesh`` with the same arrays (``process=False``: no
        merging or reordering).

        Returns
        -------
        trimesh.Trimesh
        """
        import trimesh

        return trimesh.Trimesh(
            vertices=self._vertices.copy(), faces=self._faces.copy(), process=False
        )

    def __repr__(self) -> str:
        return (
            f"Mesh(name={self._name!r}, n_vertices={self.n_vertices}, "
            f"n_faces={self.n_faces})"
        )


def _caller_stacklevel() -> int:
    """Stack level for warnings raised in Mesh.__init__ so that they point at
    the first frame outside this module (user code calling Mesh or load_mesh)."""
    import sys

    frame = sys._getframe(1)  # Mesh.__init__
    level = 1
    this = __file__
    while frame is not None and frame.f_code.co_filename == this:
        frame = frame.f_back
        level += 1
    return level


# --------------------------------------------------------------------------
# reading
# --------------------------------------------------------------------------


def _strip_comments(lines: list[str]) -> list[str]:
    return [ln.split("#", 1)[0] if "#" in ln else ln for ln in lines]


def _loadtxt(lines: list[str], dtype) -> np.ndarray | None:
    """Fast C parse of whitespace separated rows; None if rows are ragged or
    a token does not parse (the caller then parses line by line for a precise
    message)."""
    if not lines:
        return None
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return np.loadtxt(io.StringIO("\n".join(lines)), dtype=dtype, ndmin=2)
    except ValueError:
        return None


def _parse_floats(lines, lineno, path, what) -> np.ndarray:
    """Rows of >= 3 floats; first three columns kept."""
    arr = _loadtxt(lines, np.float64)
    if arr is not None and arr.shape[1] >= 3 and arr.shape[0] == len(lines):
        return arr[:, :3]
    out = np.empty((len(lines), 3))
    for k, ln in enumerate(lines):
        tok = ln.split()
        if len(tok) < 3:
            raise MeshError(
                f"{path}: line {lineno(k)}: {what} {k} has {len(tok)} coordinates, "
                "expected 3; the file is malformed or truncated"
            )
        try:
            out[k] = [float(t) for t in tok[:3]]
        except ValueError:
            raise MeshError(
                f"{path}: line {lineno(k)}: {what} {k} has a non-numeric coordinate "
                f"({ln.strip()!r}); the file is malformed"
            ) from None
    return out


def _triangulate(polys, lineno, path, n, base) -> np.ndarray:
    """Fan-triangulate polygons (lists of 0-based ints) with checks.

    ``base`` is 0 for OFF and 1 for OBJ (only used to print indices as they
    appear in the file).
    """
    tris = []
    for k, poly in enumerate(polys):
        if len(poly) < 3:
            raise MeshError(
                f"{path}: line {lineno(k)}: face {k} has {len(poly)} vertices; a face "
                "needs at least 3 (cannot be triangulated) -> remove it"
            )
        if len(set(poly)) != len(poly):
            raise MeshError(
                f"{path}: line {lineno(k)}: face {k} repeats a vertex index "
                f"({[i + base for i in poly]}); cannot be triangulated -> remove or "
                "repair this face"
            )
        for i in poly:
            if i < 0 or i >= n:
                raise MeshError(
                    f"{path}: line {lineno(k)}: face {k} refers to vertex {i + base}, "
                    f"but the file has {_plural(n, 'vertex')} (indices are "
                    f"{base}-based here) -> repair the face indices"
                )
        p0 = poly[0]
        tris.extend((p0, poly[j], poly[j + 1]) for j in range(1, len(poly) - 1))
    return np.asarray(tris, dtype=np.int64).reshape(-1, 3)


def _check_range_fast(f, lineno, path, n, base):
    bad = (f < 0) | (f >= n)
    if bad.any():
        k = int(np.flatnonzero(bad.any(axis=1))[0])
        i = int(f[k][bad[k]][0])
        raise MeshError(
            f"{path}: line {lineno(k)}: face {k} refers to vertex {i + base}, but "
            f"the file has {_plural(n, 'vertex')} (indices are {base}-based here) "
            "-> repair the face indices"
        )


_OFF_ODD_BYTES = (b"#", b"\r", b"\x0b", b"\x0c", b"\x1c", b"\x1d", b"\x1e")


def _read_off_fast(path: str, data: bytes):
    """The common OFF file in two C parses, or None when anything does not fit.

    Fits: ASCII, ``\\n`` line ends, no comments, the line ``OFF`` then the
    counts line, then exactly ``nv`` vertex lines (>= 3 numbers each) and
    ``nf`` triangle lines ``3 i j k`` with no blank lines between, and only
    whitespace after them.  Anything else (and every error) goes to the
    careful line-by-line path of :func:`_read_off`, which gives the same
    arrays on the files that fit here.
    """
    if not data.isascii() or any(b in data for b in _OFF_ODD_BYTES):
        return None
    e0 = data.find(b"\n")
    e1 = data.find(b"\n", e0 + 1)
    if e0 < 0 or e1 < 0 or data[:e0].strip() != b"OFF":
        return None
    counts = data[e0 + 1 : e1].split()
    if len(counts) < 2:
        return None
    try:
        nv, nf = int(counts[0]), int(counts[1])
    except ValueError:
        return None
    if nv <= 0 or nf <= 0:
        return None
    nl = np.flatnonzero(np.frombuffer(data, dtype=np.uint8, offset=e1 + 1) == 10)
    if nl.size < nv:
        return None
    fstart = e1 + 1 + int(nl[nv - 1]) + 1
    vblock, fblock = data[e1 + 1 : fstart], data[fstart:]
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            v = np.loadtxt(io.StringIO(vblock.decode("ascii")), dtype=np.float64, ndmin=2)
            f = np.loadtxt(io.StringIO(fblock.decode("ascii")), dtype=np.int64, ndmin=2)
    except ValueError:
        return None
    # blank lines among the vertices make fewer rows; extra lines after the faces more
    if v.shape[0] != nv or v.shape[1] < 3 or f.shape != (nf, 4) or not (f[:, 0] == 3).all():
        return None
    f = f[:, 1:]
    if ((f[:, 0] == f[:, 1]) | (f[:, 1] == f[:, 2]) | (f[:, 0] == f[:, 2])).any():
        return None
    if f.min() < 0 or f.max() >= nv:
        return None
    return v[:, :3], np.ascontiguousarray(f)


def _read_off(path: str, data: bytes) -> tuple[np.ndarray, np.ndarray]:
    fast = _read_off_fast(path, data)
    if fast is not None:
        return fast
    text = data.decode("utf-8", errors="replace")
    lines = text.splitlines()
    if "#" in text:
        lines = _strip_comments(lines)
    nz = [i for i, ln in enumerate(lines) if ln and not ln.isspace()]
    if not nz:
        raise MeshError(f"{path}: file is empty; expected an OFF mesh")
    head = lines[nz[0]].split()
    kw = head[0]
    if not kw.upper().endswith("OFF"):
        raise MeshError(
            f"{path}: not an OFF file (first line {lines[nz[0]].strip()[:40]!r}, "
            "expected 'OFF'); check the file or its suffix"
        )
    if "4" in kw or kw.startswith("n") or (len(head) > 1 and head[1].upper() == "BINARY"):
        raise MeshError(
            f"{path}: unsupported OFF variant {' '.join(head[:2])!r}; only ASCII "
            "3D OFF is supported -> convert the file (e.g. with meshio or MeshLab)"
        )
    rest = head[1:]
    pos = 1
    if not rest:
        if len(nz) < 2:
            raise MeshError(f"{path}: OFF header has no counts line; file truncated?")
        rest = lines[nz[1]].split()
        pos = 2
    try:
        nv, nf = int(rest[0]), int(rest[1])
    except (ValueError, IndexError):
        raise MeshError(
            f"{path}: OFF counts line {' '.join(rest)!r} should be "
            "'<n_vertices> <n_faces> <n_edges>'; the file is malformed"
        ) from None
    if nv < 0 or nf < 0:
        raise MeshError(f"{path}: OFF header has negative counts ({nv}, {nf})")
    body = nz[pos:]
    if len(body) < nv + nf:
        raise MeshError(
            f"{path}: file truncated: header declares {nv} vertices and {nf} faces "
            f"but only {len(body)} data lines follow -> re-export the file"
        )
    vidx, fidx = body[:nv], body[nv : nv + nf]
    if len(body) > nv + nf:
        warnings.warn(
            f"{path}: ignored {len(body) - nv - nf} line(s) after the {nf} faces "
            "declared in the OFF header",
            MeshWarning,
            stacklevel=3,
        )
    vlines = [lines[i] for i in vidx]
    flines = [lines[i] for i in fidx]
    v = _parse_floats(vlines, lambda k: vidx[k] + 1, path, "vertex")
    if nf == 0:
        return v, np.empty((0, 3), dtype=np.int64)
    flineno = lambda k: fidx[k] + 1  # noqa: E731
    arr = _loadtxt(flines, np.int64)
    if arr is not None and arr.shape[0] == nf and arr.shape[1] == 4 and (arr[:, 0] == 3).all():
        f = arr[:, 1:]
        rep = (f[:, 0] == f[:, 1]) | (f[:, 1] == f[:, 2]) | (f[:, 0] == f[:, 2])
        if not rep.any():  # repeated indices -> the precise per-line message
            _check_range_fast(f, flineno, path, nv, 0)
            return v, np.ascontiguousarray(f)
    polys = []
    for k, ln in enumerate(flines):
        tok = ln.split()
        try:
            cnt = int(tok[0])
            if len(tok) < cnt + 1:
                raise ValueError
            polys.append([int(t) for t in tok[1 : cnt + 1]])
        except ValueError:
            raise MeshError(
                f"{path}: line {flineno(k)}: face {k} is not '<count> <i1> <i2> ...' "
                f"with integer indices ({ln.strip()[:60]!r}); the file is malformed"
            ) from None
    return v, _triangulate(polys, flineno, path, nv, 0)


def _read_obj(path: str, data: bytes) -> tuple[np.ndarray, np.ndarray]:
    text = data.decode("utf-8", errors="replace")
    lines = text.splitlines()
    if "#" in text:
        lines = _strip_comments(lines)
    if "\n " in text or "\n\t" in text or text[:1].isspace():
        lines = [ln.lstrip() for ln in lines]
    vidx, fidx = [], []
    for i, ln in enumerate(lines):
        key = ln[:2]
        if key == "v " or key == "v\t":
            vidx.append(i)
        elif key == "f " or key == "f\t":
            fidx.append(i)
    vlines = [lines[i][2:] for i in vidx]
    flines = [lines[i][2:] for i in fidx]
    if not vlines:
        raise MeshError(f"{path}: no vertices ('v' lines) found; not an OBJ mesh?")
    v = _parse_floats(vlines, lambda k: vidx[k] + 1, path, "vertex")
    nv = v.shape[0]
    if not flines:
        return v, np.empty((0, 3), dtype=np.int64)
    flineno = lambda k: fidx[k] + 1  # noqa: E731
    block_has = lambda s: any(s in ln for ln in flines)  # noqa: E731
    if not block_has("-"):
        fl = flines
        if block_has("/"):
            fl = [" ".join(t.split("/", 1)[0] for t in ln.split()) for ln in flines]
        arr = _loadtxt(fl, np.int64)
        if arr is not None and arr.shape == (len(fl), 3):
            f = arr - 1
            rep = (f[:, 0] == f[:, 1]) | (f[:, 1] == f[:, 2]) | (f[:, 0] == f[:, 2])
            if not rep.any():
                _check_range_fast(f, flineno, path, nv, 1)
                return v, np.ascontiguousarray(f)
    # general path: polygons, negative (relative) indices, odd tokens
    vpos = np.searchsorted(np.asarray(vidx), np.asarray(fidx))  # vertices so far
    polys = []
    for k, ln in enumerate(flines):
        poly = []
        for t in ln.split():
            s = t.split("/", 1)[0]
            try:
                i = int(s)
            except ValueError:
                raise MeshError(
                    f"{path}: line {flineno(k)}: face {k} has a non-integer vertex "
                    f"reference {t!r}; the file is malformed"
                ) from None
            if i == 0:
                raise MeshError(
                    f"{path}: line {flineno(k)}: face {k} uses vertex index 0, but "
                    "OBJ indices are 1-based -> repair the face indices"
                )
            poly.append(i - 1 if i > 0 else int(vpos[k]) + i)
        polys.append(poly)
    return v, _triangulate(polys, flineno, path, nv, 1)


def _ply_header_counts(data: bytes) -> dict[str, int]:
    end = data.find(b"end_header")
    counts: dict[str, int] = {}
    if end < 0:
        return counts
    for ln in data[:end].decode("ascii", errors="replace").splitlines():
        tok = ln.split()
        if len(tok) == 3 and tok[0] == "element":
            try:
                counts[tok[1]] = int(tok[2])
            except ValueError:
                pass
    return counts


def _trimesh_load(path: str, data: bytes, file_type: str):
    import trimesh

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            m = trimesh.load(
                io.BytesIO(data), file_type=file_type, process=False, force="mesh"
            )
    except Exception as exc:
        raise MeshError(
            f"{path}: could not parse {file_type.upper()} file ({type(exc).__name__}: "
            f"{exc}); check that the file is a valid {file_type.upper()} mesh"
        ) from exc
    if not hasattr(m, "faces") or not hasattr(m, "vertices"):
        raise MeshError(
            f"{path}: {file_type.upper()} file holds no triangle mesh "
            f"(got {type(m).__name__}); a triangle mesh is needed"
        )
    v = np.asarray(m.vertices, dtype=np.float64)
    f = np.asarray(m.faces, dtype=np.int64).reshape(-1, 3)
    return v, f


def _read_ply(path: str, data: bytes) -> tuple[np.ndarray, np.ndarray]:
    if not data.startswith(b"ply"):
        raise MeshError(f"{path}: not a PLY file (no 'ply' magic); check the file")
    counts = _ply_header_counts(data)
    v, f = _trimesh_load(path, data, "ply")
    nv, nf = counts.get("vertex"), counts.get("face", 0)
    if nv is not None and nv > 0 and nf == 0:
        raise MeshError(
            f"{path}: PLY has {_plural(nv, 'vertex')} but no faces (a point cloud?); "
            "a triangle mesh is needed"
        )
    if nv is not None and v.shape[0] != nv:
        raise MeshError(
            f"{path}: PLY header declares {nv} vertices but {v.shape[0]} were read; "
            "the file may be corrupt -> re-export it"
        )
    if f.shape[0] < nf:
        raise MeshError(
            f"{path}: PLY header declares {nf} faces but only {f.shape[0]} triangles "
            "were read: some faces have fewer than 3 vertices (cannot be "
            "triangulated) -> remove them"
        )
    return v, f


def _read_stl(path: str, data: bytes) -> tuple[np.ndarray, np.ndarray]:
    v, f = _trimesh_load(path, data, "stl")
    if v.shape[0] == 0 or f.shape[0] == 0:
        raise MeshError(
            f"{path}: no triangles could be read from this STL file; check that it "
            "is a valid (ASCII or binary) STL mesh"
        )
    # Merge exactly coincident corners, numbering vertices by first appearance.
    v = v + 0.0  # -0.0 -> 0.0 so that signed zeros merge
    _, first, inv = np.unique(v, axis=0, return_index=True, return_inverse=True)
    rank = np.empty(len(first), dtype=np.int64)
    rank[np.argsort(first, kind="stable")] = np.arange(len(first))
    verts = v[np.sort(first)]
    faces = rank[inv.reshape(-1)][f]
    return verts, faces


_READERS: dict[str, Callable[[str, bytes], tuple[np.ndarray, np.ndarray]]] = {
    ".off": _read_off,
    ".obj": _read_obj,
    ".ply": _read_ply,
    ".stl": _read_stl,
}


def _suffix(path: str, action: str) -> str:
    suf = Path(path).suffix.lower()
    if suf not in SUPPORTED_SUFFIXES:
        raise MeshError(
            f"{path}: cannot {action} {suf or 'files without a suffix'!r}: "
            f"supported formats are {', '.join(SUPPORTED_SUFFIXES)} (chosen by "
            "suffix) -> convert the file or rename it with the right suffix"
        )
    return suf


def load_mesh(path, name=None, *, validate=True) -> Mesh:
    """Read a triangle mesh from an OFF, OBJ, PLY or STL file.

    Parameters
    ----------
    path : str or path-like
        File to read; the format is chosen by the suffix (case-insensitive).
    name : str, optional
        Mesh name; default: the file stem.
    validate : bool, default True
        See :class:`Mesh`.

    Returns
    -------
    Mesh
        ``vertices`` (n, 3) in file order, ``faces`` (m, 3) 0-based.

    Raises
    ------
    MeshError
        File missing, unreadable or malformed, unsupported suffix, or any
        fatal fault of :func:`check_mesh`; the message names the file.

    Warns
    -----
    MeshWarning
        Non-manifold or disconnected meshes (see :func:`check_mesh`).

    Notes
    -----
    * OFF (ASCII; 0-based) and OBJ (1-based, negative relative indices and
      ``v/vt/vn`` references accepted) are parsed here so that every vertex
      line becomes one vertex, in file order: nothing is merged, dropped or
      reordered. Polygons are fan-triangulated in place (triangles of one
      polygon stay consecutive, in file order); a face with fewer than 3
      vertices or a repeated index raises :class:`MeshError`. OBJ texture
      coordinates, normals, groups and materials are ignored. Extra OFF
      columns (vertex / face colours) are ignored.
    * PLY is read by trimesh with ``process=False`` (vertex order kept); the
      header counts are checked so that dropped vertices or faces are
      detected.
    * STL stores separate triangles: exactly coincident corners are merged
      and vertices are numbered by first appearance in the file. Binary STL
      is float32.
    """
    spath = os.fspath(path)
    suf = _suffix(spath, "read")
    p = Path(spath)
    if not p.exists():
        raise MeshError(
            f"{spath}: file not found (current directory: {os.getcwd()}); "
            "check the path"
        )
    if p.is_dir():
        raise MeshError(f"{spath}: is a directory, not a mesh file")
    try:
        data = p.read_bytes()
    except OSError as exc:
        raise MeshError(
            f"{spath}: cannot read file ({exc.strerror or exc}); check permissions"
        ) from exc
    if not data.strip():
        raise MeshError(f"{spath}: file is empty (0 bytes of mesh data)")
    v, f = _READERS[suf](spath, data)
    return Mesh(v, f, name, source=spath, validate=validate)


# --------------------------------------------------------------------------
# writing
# --------------------------------------------------------------------------


def _fmt_rows(a: np.ndarray, prefix: str, conv=repr) -> str:
    vals = list(map(conv, a.ravel().tolist()))
    k = a.shape[1]
    return "".join(
        prefix + " ".join(vals[i : i + k]) + "\n" for i in range(0, len(vals), k)
    )


def _write_off(mesh: Mesh, fh) -> None:
    fh.write(f"OFF\n{mesh.n_vertices} {mesh.n_faces} 0\n".encode())
    fh.write(_fmt_rows(mesh.vertices, "").encode())
    fh.write(_fmt_rows(mesh.faces, "3 ", str).encode())


def _write_obj(mesh: Mesh, fh) -> None:
    fh.write(f"# shapediffs: {mesh.n_vertices} vertices, {mesh.n_faces} faces\n".encode())
    fh.write(_fmt_rows(mesh.vertices, "v ").encode())
    fh.write(_fmt_rows(mesh.faces + 1, "f ", str).encode())


def _write_ply(mesh: Mesh, fh) -> None:
    if mesh.n_vertices >= 2**31:
        raise MeshError(f"{mesh.name}: too many vertices for PLY int32 indices")
    header = (
        "ply\nformat binary_little_endian 1.0\ncomment written by shapediffs\n"
        f"element vertex {mesh.n_vertices}\n"
        "property double x\nproperty double y\nproperty double z\n"
        f"element face {mesh.n_faces}\n"
        "property list uchar int vertex_indices\nend_header\n"
    )
    fh.write(header.encode("ascii"))
    fh.write(np.ascontiguousarray(mesh.vertices, dtype="<f8").tobytes())
    rec = np.empty(mesh.n_faces, dtype=[("n", "u1"), ("i", "<i4", (3,))])
    rec["n"] = 3
    rec["i"] = mesh.faces
    fh.write(rec.tobytes())


def _write_stl(mesh: Mesh, fh) -> None:
    data = mesh.to_trimesh().export(file_type="stl")
    fh.write(data)


_WRITERS: dict[str, Callable[[Mesh, object], None]] = {
    ".off": _write_off,
    ".obj": _write_obj,
    ".ply": _write_ply,
    ".stl": _write_stl,
}


def save_mesh(mesh: Mesh, path) -> None:
    """Write a mesh to a file; the format is chosen by the suffix.

    Parameters
    ----------
    mesh : Mesh
    path : str or path-like
        Target file (``.off``, ``.obj``, ``.ply`` or ``.stl``). Its directory
        must exist. An existing file is replaced.

    Raises
    ------
    MeshError
        Unsupported suffix or missing directory.
    OSError
        If writing fails (disk full, permissions); the target is untouched.

    Notes
    -----
    The write is atomic: data go to a temporary file in the target
    directory, which is flushed, fsynced and then moved over the target with
    :func:`os.replace`. On any error the temporary file is removed and a
    pre-existing target is left unchanged.

    OFF and OBJ coordinates are written with ``repr`` precision and PLY as
    binary float64, so loading returns identical arrays. STL (binary) stores
    float32 corners without shared vertices; loading merges coincident
    corners, so vertex order is not preserved through STL.
    """
    if not isinstance(mesh, Mesh):
        raise TypeError(f"save_mesh needs a Mesh, got {type(mesh).__name__}")
    spath = os.fspath(path)
    suf = _suffix(spath, "write")
    target = Path(spath)
    parent = target.parent
    if not parent.is_dir():
        raise MeshError(f"{spath}: directory {str(parent)!r} does not exist; create it first")
    tmp = parent / f".{target.name}.{secrets.token_hex(6)}.tmp"
    mode = 0o666
    if target.exists():
        mode = target.stat().st_mode & 0o777
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_BINARY", 0), mode)
    try:
        with os.fdopen(fd, "wb") as fh:
            _WRITERS[suf](mesh, fh)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, target)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise
