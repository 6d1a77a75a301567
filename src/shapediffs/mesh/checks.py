"""Validation and topology of triangle meshes given as arrays (no I/O).

Fatal faults raise :class:`~shapediffs.mesh.MeshError`; non-manifold or
disconnected meshes warn :class:`~shapediffs.mesh.MeshWarning` and are
described by :class:`MeshReport` (see the package docstring).
"""

from __future__ import annotations

import hashlib
import warnings
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from .errors import MeshError, MeshWarning, plural

#: A face is degenerate if its area is at most ``ZERO_AREA_RTOL`` times the
#: mean face area of the mesh (it vanishes at the scale of the mesh) ...
ZERO_AREA_RTOL = 1e-14


#: ... or if twice its area (the norm of the edge cross product) is at most
#: ``NEEDLE_RTOL`` times its longest edge squared (collinear or coincident
#: corners up to rounding: a smallest angle below about 1e-10 rad, where
#: cotangent weights are meaningless).
NEEDLE_RTOL = 1e-10


#: Largest |coordinate| accepted: the longest squared edge, up to 12 max|x|^2, must stay below the
#: largest float (1.8e308).
MAX_COORDINATE = 1e153

#: Squared norms outside ``[SAFE_SQ_MIN, SAFE_SQ_MAX]`` may have under- or overflowed.
SAFE_SQ_MIN, SAFE_SQ_MAX = 1e-290, 1e290


def row_norms(x: np.ndarray, norms: np.ndarray | None = None) -> np.ndarray:
    """Euclidean norm of each row of ``x`` (m, 3), also where the squares under- or overflow.

    ``norms`` (m,), if given, are the plain ``sqrt(sum(x**2))`` values already
    computed; only rows whose squared norm left the safe range (coordinates
    scaled by 1e-100 or 1e+100: cross products of 1e-200 square to 0) are
    recomputed from the row scaled by its largest entry, so that the other rows
    keep their bits.
    """
    with np.errstate(over="ignore", under="ignore", invalid="ignore"):
        if norms is None:
            norms = np.sqrt(np.einsum("ij,ij->i", x, x))
        sq = norms * norms
        redo = np.flatnonzero((sq < SAFE_SQ_MIN) & (sq >= 0) | (sq > SAFE_SQ_MAX))
        redo = redo[np.isfinite(x[redo]).all(axis=1)]  # (few rows: the finiteness test only where needed)
        if redo.size:
            xr = x[redo]
            s = np.abs(xr).max(axis=1)
            nz = s > 0
            fixed = np.zeros(redo.size)
            y = xr[nz] / s[nz, None]
            fixed[nz] = s[nz] * np.sqrt(np.einsum("ij,ij->i", y, y))
            norms = norms.copy()
            norms[redo] = fixed
    return norms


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
            else f"{self.n_boundary_edges} boundary edge{'s' if self.n_boundary_edges != 1 else ''}",
        ]
        if self.is_manifold:
            parts.append("manifold")
        else:
            parts.append(f"non-manifold ({self.n_nonmanifold_edges} edges, {self.n_nonmanifold_vertices} vertices)")
        return ", ".join(parts)


def as_vertices(vertices, label: str) -> np.ndarray:
    """Vertices as a fresh C-contiguous float64 (n, 3) array (shape/dtype checks)."""
    try:
        v = np.asarray(vertices)
    except Exception as exc:  # ragged lists etc.
        raise MeshError(
            f"{label}: vertices cannot be converted to an array ({exc}); pass an (n, 3) array of coordinates"
        ) from exc
    if v.ndim != 2 or v.shape[1] != 3:
        raise MeshError(
            f"{label}: vertices must have shape (n, 3), got {v.shape}; pass one row of x, y, z coordinates per vertex"
        )
    if v.dtype.kind not in "biuf":
        raise MeshError(
            f"{label}: vertices must be real numbers, got dtype {v.dtype}; "
            "convert them with np.asarray(vertices, dtype=float)"
        )
    if v.shape[0] == 0:
        raise MeshError(f"{label}: mesh is empty (no vertices); check the input")
    return np.array(v, dtype=np.float64, order="C", copy=True)


def as_arrays(vertices, faces, label: str) -> tuple[np.ndarray, np.ndarray]:
    """Shape / dtype / emptiness / index-range checks (always performed).

    Returns C-contiguous copies: vertices float64 (n, 3), faces int64 (m, 3).
    """
    v = as_vertices(vertices, label)
    try:
        f = np.asarray(faces)
    except Exception as exc:
        raise MeshError(
            f"{label}: faces cannot be converted to an array ({exc}); pass an (m, 3) integer array of vertex indices"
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
            f"{label}: mesh has {plural(n, 'vertex')} but no faces (a point cloud?); a triangle mesh is needed"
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
            f"{label}: {plural(len(rows), 'face')} with vertex indices outside "
            f"0..{n - 1} (first: face {first} = {f[first].tolist()}); {hint}"
        )
    return v, f


def cross_and_lengths(v: np.ndarray, f: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per face: cross product (m, 3) of two edges, longest squared edge (m,)."""
    p0, p1, p2 = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    with np.errstate(invalid="ignore", over="ignore"):  # NaN / inf corners
        e1 = p1 - p0
        e2 = p2 - p0
        e3 = p2 - p1
        cr = np.empty_like(e1)  # e1 x e2 by columns (np.cross is several times slower on (m, 3) rows)
        cr[:, 0] = e1[:, 1] * e2[:, 2] - e1[:, 2] * e2[:, 1]
        cr[:, 1] = e1[:, 2] * e2[:, 0] - e1[:, 0] * e2[:, 2]
        cr[:, 2] = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]
        lmax2 = np.maximum(
            np.maximum(np.einsum("ij,ij->i", e1, e1), np.einsum("ij,ij->i", e2, e2)),
            np.einsum("ij,ij->i", e3, e3),
        )
    return cr, lmax2


def zero_area(area: np.ndarray, lmax2: np.ndarray, ok: np.ndarray | None = None) -> np.ndarray:
    """The one definition of a (numerically) zero-area face, (m,) bool.

    ``area`` (m,) face areas, ``lmax2`` (m,) squared longest edges, ``ok`` the
    faces that count for the mean area (default: all).  A face is degenerate if
    its area is at most ``ZERO_AREA_RTOL`` times the mean face area or at most
    ``NEEDLE_RTOL / 2`` times its longest edge squared: both ratios are
    invariant under scaling of the mesh.
    """
    mean_area = float(area[ok].mean() if ok is not None else area.mean()) if area.size else 0.0
    return (area <= ZERO_AREA_RTOL * mean_area) | (area <= 0.5 * NEEDLE_RTOL * lmax2)


def vertex_faults(v: np.ndarray, f: np.ndarray) -> tuple[list[str], np.ndarray | None]:
    """Faults that depend on coordinates: non-finite and zero-area faces.

    Also returns the per-face cross products (m, 3) when they were computed.
    """
    faults: list[str] = []
    cr = None
    finite_v = np.isfinite(v).all(axis=1)
    if not finite_v.all():
        bad = np.flatnonzero(~finite_v)
        faults.append(
            f"{plural(len(bad), 'vertex')} with NaN or infinite coordinates "
            f"(first: vertex {int(bad[0])} = {v[bad[0]].tolist()}) -> fix or "
            "remove them at the source; no operator can use such coordinates"
        )
    big = np.abs(v).max(axis=1) if v.size else np.zeros(0)
    with np.errstate(invalid="ignore"):
        huge = finite_v & (big > MAX_COORDINATE)
    if huge.any():
        i = int(np.argmax(np.where(huge, big, 0.0)))
        faults.append(
            f"{plural(int(huge.sum()), 'vertex')} with coordinates that overflow when squared "
            f"(|coordinate| above {MAX_COORDINATE:g}; largest {big[i]:.3g} at vertex {i}): edge lengths and "
            "areas cannot be computed -> rescale the mesh (divide the vertices by one factor, the same for "
            "every mesh of a collection)"
        )
    # Zero-area test on faces with finite, not too large corners and distinct indices only
    # (repeated indices are reported separately).
    distinct = (f[:, 0] != f[:, 1]) & (f[:, 1] != f[:, 2]) & (f[:, 0] != f[:, 2])
    ok = distinct & (finite_v & ~huge)[f].all(axis=1)
    if ok.any():
        cr, lmax2 = cross_and_lengths(v, f)
        degenerate = ok & zero_area(0.5 * row_norms(cr), lmax2, ok)
        if degenerate.any():
            bad = np.flatnonzero(degenerate)
            faults.append(
                f"{plural(len(bad), 'face')} with (numerically) zero area "
                f"(first: face {int(bad[0])} = {f[bad[0]].tolist()}; tolerance: "
                f"area <= {ZERO_AREA_RTOL:g} x mean face area or <= "
                f"{NEEDLE_RTOL / 2:g} x longest edge^2) -> remove degenerate faces "
                "(e.g. trimesh: m.update_faces(m.nondegenerate_faces())), or load "
                "with validate=False and use the robust Laplacian"
            )
    return faults, cr


def face_faults(f: np.ndarray, n: int) -> list[str]:
    """Faults that depend on faces only: repeated indices, unreferenced vertices."""
    faults: list[str] = []
    rep = (f[:, 0] == f[:, 1]) | (f[:, 1] == f[:, 2]) | (f[:, 0] == f[:, 2])
    if rep.any():
        bad = np.flatnonzero(rep)
        faults.append(
            f"{plural(len(bad), 'face')} with a repeated vertex index "
            f"(first: face {int(bad[0])} = {f[bad[0]].tolist()}) -> remove these "
            "degenerate faces, or load with validate=False and use the robust "
            "Laplacian"
        )
    used = np.bincount(f.ravel(), minlength=n) > 0
    if not used.all():
        bad = np.flatnonzero(~used)
        faults.append(
            f"{plural(len(bad), 'vertex')} not used by any face (first: vertex "
            f"{int(bad[0])}) -> remove unreferenced vertices (e.g. trimesh: "
            "m.remove_unreferenced_vertices(); note that this renumbers vertices "
            "and so changes the vertex correspondence), or load with "
            "validate=False"
        )
    return faults


def raise_faults(label: str, faults: list[str]) -> None:
    if faults:
        if len(faults) == 1:
            raise MeshError(f"{label}: invalid mesh: {faults[0]}")
        lines = "\n".join(f"  - {x}" for x in faults)
        raise MeshError(f"{label}: invalid mesh ({len(faults)} problems):\n{lines}")


@dataclass(frozen=True)
class Topology:
    edges: np.ndarray  # (e, 2) unique undirected, rows sorted, lexicographic
    report: MeshReport


#: Topologies of the last few face arrays seen, by content: the meshes of a
#: collection usually share one tessellation, and the topology (a large part of
#: the cost of loading a mesh) depends on the faces alone.
_TOPOLOGY_CACHE: OrderedDict[tuple, Topology] = OrderedDict()


TOPOLOGY_CACHE_SIZE = 8


def faces_key(f: np.ndarray, n: int) -> tuple:
    """A key of a triangulation's content: ``(n, shape, BLAKE2b digest of the faces)``.

    Equal for the meshes of one tessellation; derived quantities that depend on
    the faces alone (topology, the stiffness matrix's sparsity pattern) are
    cached by it.
    """
    f = np.ascontiguousarray(f, dtype=np.int64)
    return (int(n), f.shape, hashlib.blake2b(memoryview(f).cast("B"), digest_size=20).digest())


def topology(f: np.ndarray, n: int, key: tuple | None = None) -> Topology:
    """:func:`topology_of`, cached by the faces' content (:func:`faces_key`)."""
    f = np.ascontiguousarray(f, dtype=np.int64)
    key = faces_key(f, n) if key is None else key
    topo = _TOPOLOGY_CACHE.get(key)
    if topo is None:
        topo = topology_of(f, n)
        _TOPOLOGY_CACHE[key] = topo
        while len(_TOPOLOGY_CACHE) > TOPOLOGY_CACHE_SIZE:
            _TOPOLOGY_CACHE.popitem(last=False)
    else:
        _TOPOLOGY_CACHE.move_to_end(key)
    return topo


def topology_of(f: np.ndarray, n: int) -> Topology:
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

    gv = sp.coo_matrix((np.ones(edges.shape[0]), (edges[:, 0], edges[:, 1])), shape=(n, n))
    n_comp, _ = connected_components(gv, directed=True, connection="weak")
    n_unref = int((fans == 0).sum())
    report = MeshReport(
        n_components=int(n_comp) - n_unref,
        n_boundary_edges=n_boundary,
        n_nonmanifold_edges=n_nonmanifold_e,
        n_nonmanifold_vertices=n_nonmanifold_v,
    )
    edges.flags.writeable = False
    return Topology(edges=edges, report=report)


def warn_report(report: MeshReport, label: str, stacklevel: int) -> None:
    msgs = []
    if report.n_nonmanifold_edges:
        msgs.append(f"{plural(report.n_nonmanifold_edges, 'non-manifold edge')} (shared by more than 2 faces)")
    if report.n_nonmanifold_vertices:
        msgs.append(f"{plural(report.n_nonmanifold_vertices, 'non-manifold vertex')} (one-ring is not a single fan)")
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
    v, f = as_arrays(vertices, faces, source)
    raise_faults(source, vertex_faults(v, f)[0] + face_faults(f, v.shape[0]))
    topo = topology(f, v.shape[0])
    warn_report(topo.report, source, stacklevel=2)
    return topo.report
