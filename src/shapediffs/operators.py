"""Discrete Laplace-Beltrami operators of a triangle mesh.

One plain function per geometric concept, libigl style:

* :func:`stiffness_matrix` -- the cotangent stiffness matrix ``W`` (positive
  semidefinite: ``W = -igl.cotmatrix``), the conformal inner product of the
  hat basis, ``h_c(f, g) = f^T W g``;
* :func:`massmatrix` -- the lumped mass matrix ``A`` (diagonal; mixed Voronoi
  after Meyer et al. 2003, or barycentric), the area inner product of the hat
  basis, ``h_a(f, g) = f^T A g``;
* :func:`robust_operators` -- the intrinsic-Delaunay "tufted cover" Laplacian
  of Sharp and Crane 2020 (the ``robust-laplacian`` package), valid on
  non-manifold and degenerate meshes.

:func:`laplacian_operators` picks between them (``laplacian="auto"``) and says
which one it used and why, as an :class:`Operators` record.
"""

from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

from .mesh import Mesh, row_norms

__all__ = [
    "Operators",
    "stiffness_matrix",
    "massmatrix",
    "robust_operators",
    "laplacian_operators",
    "robust_reasons",
]


def _corner_geometry(vertices, faces):
    """Edge vectors, squared lengths and cotangents of every triangle corner.

    Returns
    -------
    cot : (m, 3) float
        ``cot[f, i]`` is the cotangent of the angle at corner ``i`` of face ``f``.
    sq : (m, 3) float
        ``sq[f, i]`` is the squared length of the edge *opposite* corner ``i``.
    dbl_area : (m,) float
        Twice the area of each face.
    """
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    p0, p1, p2 = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    # edge opposite corner i
    e0 = p2 - p1
    e1 = p0 - p2
    e2 = p1 - p0
    sq = np.stack([(e0 * e0).sum(1), (e1 * e1).sum(1), (e2 * e2).sum(1)], axis=1)
    cr = np.cross(e2, -e1)
    with np.errstate(over="ignore", under="ignore"):
        dbl_area = row_norms(cr, np.linalg.norm(cr, axis=1))
    # cot(angle_i) = (|a|^2 + |b|^2 - |opp|^2) / (4 * area) = dot / |cross|
    with np.errstate(divide="ignore", invalid="ignore"):
        cot = np.stack(
            [
                (sq[:, 1] + sq[:, 2] - sq[:, 0]),
                (sq[:, 2] + sq[:, 0] - sq[:, 1]),
                (sq[:, 0] + sq[:, 1] - sq[:, 2]),
            ],
            axis=1,
        ) / (2.0 * dbl_area[:, None])
    return cot, sq, dbl_area


#: Sparsity patterns of the stiffness matrix of the last few triangulations, by
#: :func:`shapediffs.mesh.faces_key`: the meshes of a collection usually share one,
#: and scattering the weights into a known pattern (a bincount) is ~3x cheaper
#: than assembling COO -> CSR with sorting and duplicate summation.
_PATTERNS: OrderedDict[tuple, tuple] = OrderedDict()
_PATTERNS_SIZE = 4


def _stiffness_pattern(f: np.ndarray, n: int, key: tuple):
    """``(indptr, indices, slot, used)`` of the cotangent matrix of faces ``f``.

    ``slot[t]`` is the CSR position of triplet ``t`` of the assembly in
    :func:`stiffness_matrix` (off-diagonal ``(i, j)``, ``(j, i)`` per corner, then the
    diagonal of every used vertex).
    """
    pat = _PATTERNS.get(key)
    if pat is not None:
        _PATTERNS.move_to_end(key)
        return pat
    ii = np.concatenate([f[:, 1], f[:, 2], f[:, 0]])
    jj = np.concatenate([f[:, 2], f[:, 0], f[:, 1]])
    used = np.flatnonzero(np.bincount(f.ravel(), minlength=n))
    rows = np.concatenate([ii, jj, used])
    cols = np.concatenate([jj, ii, used])
    uniq, slot = np.unique(rows * np.int64(n) + cols, return_inverse=True)
    idx = np.int32 if uniq.size < 2**31 else np.int64  # scipy's own choice for CSR indices
    indptr = np.zeros(n + 1, dtype=idx)
    np.cumsum(np.bincount(uniq // n, minlength=n), out=indptr[1:])
    pat = (indptr, (uniq % n).astype(idx), slot.ravel(), used)
    for a in pat:
        a.flags.writeable = False
    _PATTERNS[key] = pat
    while len(_PATTERNS) > _PATTERNS_SIZE:
        _PATTERNS.popitem(last=False)
    return pat


def stiffness_matrix(vertices, faces, *, _geometry=None, _key=None) -> sp.csr_matrix:
    """Cotangent stiffness matrix ``W`` (positive semidefinite).

    ``W[i, j] = -(cot a_ij + cot b_ij) / 2`` for an edge ``ij`` with opposite
    angles ``a_ij, b_ij``; ``W[i, i] = -sum_j W[i, j]``.  Equal to
    ``-igl.cotmatrix(V, F)``: libigl's ``cotmatrix`` is negative
    semidefinite, this is its negative.

    Parameters
    ----------
    vertices : (n, 3) array_like of float
    faces : (m, 3) array_like of int, 0-based

    Returns
    -------
    W : (n, n) scipy.sparse.csr_matrix
        Symmetric, positive semidefinite on meshes without obtuse-angle
        pathologies, rows summing to zero (constants in its kernel).
    """
    v = np.asarray(vertices)
    f = np.asarray(faces, dtype=np.int64)
    n = v.shape[0]
    cot = (_geometry if _geometry is not None else _corner_geometry(v, f))[0]
    # corner i is opposite edge (i+1, i+2)
    ii = np.concatenate([f[:, 1], f[:, 2], f[:, 0]])
    jj = np.concatenate([f[:, 2], f[:, 0], f[:, 1]])
    w = 0.5 * np.concatenate([cot[:, 0], cot[:, 1], cot[:, 2]])
    # the diagonal summed here (one entry per vertex of a face) rather than as
    # 6m duplicate entries: half the entries to sort and sum
    with np.errstate(invalid="ignore", over="ignore"):  # degenerate faces: inf - inf; callers check finiteness
        diag = np.bincount(ii, weights=w, minlength=n) + np.bincount(jj, weights=w, minlength=n)
    if _key is not None:  # a known triangulation (laplacian_operators passes the mesh's key)
        indptr, indices, slot, used = _stiffness_pattern(f, n, _key)
        vals = np.concatenate([-w, -w, diag[used]])
        data = np.bincount(slot, weights=vals, minlength=indices.size)
        return sp.csr_matrix((data, indices.copy(), indptr.copy()), shape=(n, n))
    used = np.flatnonzero(np.bincount(f.ravel(), minlength=n))
    rows = np.concatenate([ii, jj, used])
    cols = np.concatenate([jj, ii, used])
    vals = np.concatenate([-w, -w, diag[used]])
    W = sp.coo_matrix((vals, (rows, cols)), shape=(n, n)).tocsr()
    W.sum_duplicates()
    return W


def massmatrix(vertices, faces, mass: str = "voronoi", *, _geometry=None) -> sp.csr_matrix:
    """Lumped (diagonal) mass matrix ``A``.

    Parameters
    ----------
    vertices : (n, 3) array_like of float
    faces : (m, 3) array_like of int, 0-based
    mass : {"voronoi", "barycentric"}
        ``"voronoi"``: mixed Voronoi areas of Meyer et al. 2003 (a corner of
        an obtuse triangle gets half the area if obtuse itself, a quarter
        otherwise), equal to libigl's ``MASSMATRIX_TYPE_VORONOI``;
        ``"barycentric"``: one third of each adjacent face's area.

    Returns
    -------
    A : (n, n) scipy.sparse.csr_matrix, diagonal, entries summing to the
        total surface area.
    """
    v = np.asarray(vertices)
    f = np.asarray(faces, dtype=np.int64)
    n = v.shape[0]
    if mass not in ("voronoi", "barycentric"):
        raise ValueError(f"unknown mass {mass!r}: use 'voronoi' or 'barycentric'")
    cot, sq, dbl_area = _geometry if _geometry is not None else _corner_geometry(v, f)
    area = 0.5 * dbl_area
    if mass == "barycentric":
        corner = np.repeat(area[:, None] / 3.0, 3, axis=1)
    elif mass == "voronoi":
        # Voronoi area of corner i: (|e_ij|^2 cot k + |e_ik|^2 cot j) / 8, where
        # the edge ij is opposite corner k.
        corner = np.empty_like(sq)
        with np.errstate(invalid="ignore"):  # degenerate faces give NaN; callers check finiteness
            corner[:, 0] = (sq[:, 2] * cot[:, 2] + sq[:, 1] * cot[:, 1]) / 8.0
            corner[:, 1] = (sq[:, 0] * cot[:, 0] + sq[:, 2] * cot[:, 2]) / 8.0
            corner[:, 2] = (sq[:, 1] * cot[:, 1] + sq[:, 0] * cot[:, 0]) / 8.0
        obtuse = cot < 0  # angle > 90 degrees at that corner
        any_obtuse = obtuse.any(axis=1)
        if any_obtuse.any():
            quarter = np.repeat(area[:, None] / 4.0, 3, axis=1)
            fix = np.where(obtuse, 2.0 * quarter, quarter)
            corner[any_obtuse] = fix[any_obtuse]
    else:
        raise ValueError(f"unknown mass {mass!r}: use 'voronoi' or 'barycentric'")
    diag = np.bincount(f.ravel(), weights=corner.ravel(), minlength=n)
    return sp.diags(diag, format="csr")


def robust_operators(vertices, faces, mollify_factor: float = 1e-5):
    """Robust Laplacian of Sharp and Crane 2020 (intrinsic Delaunay, tufted cover).

    Valid on non-manifold, degenerate and boundary meshes; on a good
    (Delaunay) mesh it is close to :func:`stiffness_matrix` / :func:`massmatrix`.

    Parameters
    ----------
    vertices : (n, 3) array_like of float
    faces : (m, 3) array_like of int, 0-based
    mollify_factor : float
        Intrinsic mollification of near-degenerate triangles (the package's
        default is 1e-5 times the mean edge length).

    Returns
    -------
    W : (n, n) scipy.sparse.csr_matrix, positive semidefinite stiffness
    A : (n, n) scipy.sparse.csr_matrix, diagonal lumped mass
    """
    import robust_laplacian

    v = np.ascontiguousarray(vertices, dtype=np.float64)
    f = np.ascontiguousarray(faces, dtype=np.int64)
    L, M = robust_laplacian.mesh_laplacian(v, f, mollify_factor=mollify_factor)
    return sp.csr_matrix(L), sp.csr_matrix(M)


@dataclass(frozen=True)
class Operators:
    """The stiffness and mass matrices of one mesh and how they were made.

    Attributes
    ----------
    stiffness : (n, n) csr_matrix
        ``W``, positive semidefinite; the conformal inner product of hat functions.
    mass : (n, n) csr_matrix
        ``A``, diagonal; the area inner product of hat functions.
    laplacian : str
        The Laplacian that made ``W``: ``"cotan"`` or ``"robust"`` (``laplacian="auto"`` resolved).
    lumping : str
        How ``A`` lumps the vertex areas: ``"voronoi"`` or ``"barycentric"`` (the ``mass=`` choice of
        the cotangent Laplacian), ``"robust"`` for the robust Laplacian's own mass.
    reasons : tuple of str
        Why the robust operator was chosen by ``laplacian="auto"`` (empty otherwise).
    """

    stiffness: sp.csr_matrix
    mass: sp.csr_matrix
    laplacian: str
    lumping: str
    reasons: tuple = field(default=())

    @property
    def n_vertices(self) -> int:
        return self.mass.shape[0]

    @property
    def mass_diagonal(self) -> np.ndarray:
        """(n,) the lumped vertex areas."""
        return self.mass.diagonal()


def robust_reasons(mesh: Mesh) -> tuple:
    """Why the plain cotangent Laplacian would be wrong on ``mesh``.

    Checks non-manifold edges and vertices and zero-area faces
    (:attr:`Mesh.zero_area_faces`, the definition of the mesh validation): on
    such meshes cotangent weights silently give a wrong spectrum (or infinities).

    Returns
    -------
    tuple of str
        Empty when the cotangent operators are trustworthy.
    """
    reasons = []
    rep = mesh.report
    if rep.n_nonmanifold_edges:
        reasons.append(f"{rep.n_nonmanifold_edges} non-manifold edge(s)")
    if getattr(rep, "n_nonmanifold_vertices", 0):
        reasons.append(f"{rep.n_nonmanifold_vertices} non-manifold vertex(es)")
    tiny = int(np.count_nonzero(mesh.zero_area_faces))
    if tiny:
        reasons.append(f"{tiny} zero-area face(s)")
    return tuple(reasons)


def laplacian_operators(mesh: Mesh, *, laplacian: str = "auto", mass: str = "voronoi") -> Operators:
    """Stiffness and mass matrices of a mesh, choosing a valid operator.

    Parameters
    ----------
    mesh : Mesh
    laplacian : {"auto", "cotan", "robust"}
        ``"auto"`` uses the cotangent Laplacian unless :func:`robust_reasons`
        finds a fault, then the robust one (and records why); the cotangent
        result is also rejected if any weight is not finite.
    mass : {"voronoi", "barycentric"}
        Lumped mass for the cotangent operator.

    Returns
    -------
    Operators
    """
    if laplacian not in ("auto", "cotan", "robust"):
        raise ValueError(f"unknown laplacian {laplacian!r}: use 'auto', 'cotan' or 'robust'")
    reasons: tuple = ()
    if laplacian == "auto":
        reasons = robust_reasons(mesh)
    if laplacian == "cotan" or (laplacian == "auto" and not reasons):
        geometry = _corner_geometry(mesh.vertices, mesh.faces)  # shared by both matrices
        W = stiffness_matrix(mesh.vertices, mesh.faces, _geometry=geometry, _key=mesh.triangulation_key)
        A = massmatrix(mesh.vertices, mesh.faces, mass, _geometry=geometry)
        finite = np.isfinite(W.data).all() and np.isfinite(A.data).all()
        positive = bool((A.diagonal() > 0).all())
        if finite and positive:
            return Operators(W, A, "cotan", mass)
        if laplacian == "cotan":
            raise ValueError(
                f"mesh {mesh.name!r}: cotangent Laplacian has non-finite weights or "
                "zero vertex areas; use laplacian='robust' (or 'auto')"
            )
        reasons = ("non-finite cotangent weights or zero vertex areas",)
    W, A = robust_operators(mesh.vertices, mesh.faces)
    return Operators(W, A, "robust", "robust", reasons)
