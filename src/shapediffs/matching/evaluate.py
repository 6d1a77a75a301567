"""Evaluation of point-to-point maps against ground truth: geodesic errors.

The error of a map ``T: N -> M`` (``T[i]`` the vertex of the source ``M``
matched to vertex ``i`` of the target ``N``) at a target vertex ``i`` whose
true image is ``T_true[i]`` is the geodesic distance on ``M``

    e_i = d_M(T[i], T_true[i]) / sqrt(area(M)),

normalised by the square root of the total surface area of ``M`` so that
errors are comparable across meshes and scales (Kim, Lipman, Funkhouser 2011;
the convention of the functional-map literature). Benchmarks quote ``100 e``.

Geodesic distances (``geodesics=``):

* ``"flip"`` (default): each pair's shortest edge path (Dijkstra) is
  straightened into a geodesic by intrinsic edge flips (Sharp and Crane 2020,
  :class:`potpourri3d.EdgeFlipGeodesicSolver`). The result is the exact
  polyhedral geodesic whenever the shortest geodesic lies in the same homotopy
  class as the edge path, which holds for nearby points (where it equals the
  MMP distance to round-off); for far points it can be a slightly longer
  locally shortest geodesic (at most a few percent). About 0.1 ms per near
  pair, so every ground-truth point of a 5K mesh is evaluated in about a second.
* ``"exact"``: the MMP algorithm (Surazhsky et al. 2005) through
  :func:`igl.exact_geodesic`, one propagation per distinct source vertex: the
  exact polyhedral distance, but about 0.1-0.3 s per source vertex on a 5K
  mesh (libigl rebuilds its mesh structure on every call). The reference; libigl is the optional
  extra ``exact`` (``pip install "shapediffs[exact]"``).
* ``"heat"``: the heat method (Crane, Weischedel, Wardetzky 2013) on the
  intrinsic-Delaunay Laplacian (:class:`potpourri3d.MeshHeatMethodDistanceSolver`),
  one prefactored solve per distinct source vertex (about 1 ms on 5K). It
  smooths the distance near its source: short distances (a few edge lengths)
  come out about 10 % too small.

Distances between vertices of different connected components are ``inf``.
``"flip"`` needs an edge-manifold mesh (a clear ``ValueError`` otherwise);
``"heat"`` (robust Laplacian) also works on non-manifold ones.

Ground truth from ``.vts`` files (FAUST, TOSCA, SCAPE): ``X.vts`` line ``k``
is the 1-based vertex of ``X`` matching template point ``k``
(:func:`shapediffs.correspondence.read_vts` reads it 0-based). For a pair (source
``A`` = M, target ``B`` = N), template point ``k`` gives the true pair
``B.vts[k] -> A.vts[k]`` (:func:`vts_pairs`); errors are averaged over the
template points (a vertex hit by several template points counts several
times). The symmetric ground truth ``A.sym.vts`` (the left/right mirror of
each template point on ``A``) gives, at the same target vertices, the error
against the mirror map: a map with a left/right flip has a small error
against the symmetric ground truth and a large one against the direct one
(:func:`evaluate_vts`, :attr:`MapEvaluation.flipped`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from .._optional import require
from ..correspondence import read_vts
from ..maps import check_p2p
from ..mesh import Mesh

__all__ = [
    "DEFAULT_THRESHOLDS",
    "GEODESICS",
    "MapEvaluation",
    "cumulative_curve",
    "error_summary",
    "evaluate_vts",
    "geodesic_errors",
    "pairwise_geodesics",
    "read_vts_pairs",
    "vts_pairs",
]

GEODESICS = ("flip", "exact", "heat")
#: Error thresholds (fractions of sqrt(area)) reported by :func:`error_summary`.
DEFAULT_THRESHOLDS = (0.01, 0.025, 0.05, 0.1)


def _check_geodesics(geodesics: str) -> str:
    if geodesics not in GEODESICS:
        raise ValueError(f"geodesics={geodesics!r}: expected one of {', '.join(map(repr, GEODESICS))}")
    return geodesics


def _components(mesh: Mesh) -> np.ndarray:
    f = mesh.faces
    i = np.concatenate([f[:, 0], f[:, 1], f[:, 2]])
    j = np.concatenate([f[:, 1], f[:, 2], f[:, 0]])
    g = sp.csr_matrix((np.ones(i.size), (i, j)), shape=(mesh.n_vertices, mesh.n_vertices))
    return connected_components(g, directed=False)[1]


def _check_vertices(a, n: int, what: str) -> np.ndarray:
    a = np.asarray(a)
    if a.ndim != 1:
        raise ValueError(f"{what}: expected a 1-D array of vertex indices, got shape {a.shape}")
    return check_p2p(a, a.size, n, what)


def _by_source(a: np.ndarray, b: np.ndarray, solve) -> np.ndarray:
    """Group the pairs by their source vertex and call ``solve(s, targets) -> distances``."""
    # Distances are symmetric: solve from the side with fewer distinct vertices.
    if np.unique(b).size < np.unique(a).size:
        a, b = b, a
    out = np.empty(a.size)
    order = np.argsort(a, kind="stable")
    starts = np.flatnonzero(np.r_[True, a[order][1:] != a[order][:-1]])
    for lo, hi in zip(starts, np.r_[starts[1:], a.size], strict=False):
        idx = order[lo:hi]
        out[idx] = solve(int(a[idx[0]]), b[idx])
    return out


def pairwise_geodesics(mesh: Mesh, a, b, *, geodesics: str = "flip") -> np.ndarray:
    """Geodesic distances ``d(a[j], b[j])`` between vertex pairs of one mesh.

    Parameters
    ----------
    mesh : Mesh
    a, b : (n,) array_like of int
        0-based vertices of ``mesh``.
    geodesics : {"flip", "exact", "heat"}
        How distances are computed (module docstring).

    Returns
    -------
    (n,) float64 distances in the mesh's units (not normalised); ``0`` where
    ``a[j] == b[j]``, ``inf`` where the two lie on different connected components.
    """
    geodesics = _check_geodesics(geodesics)
    n = mesh.n_vertices
    a = _check_vertices(a, n, "geodesic pairs: first vertices")
    b = _check_vertices(b, n, "geodesic pairs: second vertices")
    if a.size != b.size:
        raise ValueError(f"geodesic pairs: {a.size} first vertices but {b.size} second vertices")
    out = np.zeros(a.size)
    comp = _components(mesh)
    apart = comp[a] != comp[b]
    out[apart] = np.inf
    todo = np.flatnonzero((a != b) & ~apart)
    if todo.size == 0:
        return out
    # Each unordered pair once.
    lo, hi = np.minimum(a[todo], b[todo]), np.maximum(a[todo], b[todo])
    pairs, inverse = np.unique(np.stack([lo, hi], axis=1), axis=0, return_inverse=True)
    v = np.ascontiguousarray(mesh.vertices, dtype=np.float64)
    f = np.ascontiguousarray(mesh.faces, dtype=np.int64)
    if geodesics == "flip":
        import potpourri3d as pp3d

        try:
            solver = pp3d.EdgeFlipGeodesicSolver(v, f)
        except RuntimeError as exc:  # geometry-central needs an edge-manifold surface
            raise ValueError(
                f"{mesh.source or mesh.name}: geodesics='flip' needs an edge-manifold mesh ({str(exc).strip()}); "
                "use geodesics='heat' (robust to non-manifold meshes) or 'exact'"
            ) from exc
        d = np.empty(len(pairs))
        for j, (s, t) in enumerate(pairs):
            path = solver.find_geodesic_path(int(s), int(t))
            d[j] = np.linalg.norm(np.diff(path, axis=0), axis=1).sum()
    elif geodesics == "heat":
        import potpourri3d as pp3d

        solver = pp3d.MeshHeatMethodDistanceSolver(v, f)
        d = _by_source(pairs[:, 0], pairs[:, 1], lambda s, t: solver.compute_distance(s)[t])
    else:
        igl = require("igl", "geodesics='exact'")

        none = np.zeros(0, dtype=np.int64)
        d = _by_source(
            pairs[:, 0],
            pairs[:, 1],
            lambda s, t: igl.exact_geodesic(v, f, np.array([s], dtype=np.int64), none, t.astype(np.int64), none),
        )
    out[todo] = d[inverse.ravel()]
    return out


def geodesic_errors(source_mesh: Mesh, T, T_true, *, target_vertices=None, geodesics: str = "flip") -> np.ndarray:
    """Geodesic errors of a map ``T: N -> M`` on the source ``M``, normalised by ``sqrt(area(M))``.

    Parameters
    ----------
    source_mesh : Mesh
        ``M``, the mesh the map points into (distances are measured on it).
    T : (n_N,) array_like of int
        The map to evaluate: ``T[i]`` is the 0-based vertex of ``M`` matched
        to vertex ``i`` of ``N``.
    T_true : (n,) array_like of int
        True images on ``M``: of every vertex of ``N`` (``n == n_N``) when
        ``target_vertices`` is None, else of ``target_vertices[j]``.
    target_vertices : (n,) array_like of int, optional
        Vertices of ``N`` where the ground truth is known (e.g. from
        :func:`vts_pairs`); repeats allowed.
    geodesics : {"flip", "exact", "heat"}
        How distances on ``M`` are computed (module docstring).

    Returns
    -------
    (n,) float64 errors ``d_M(T[target_vertices[j]], T_true[j]) / sqrt(area(M))``.
    """
    n_m = source_mesh.n_vertices
    T = np.asarray(T)
    T = check_p2p(T, T.size if T.ndim == 1 else -1, n_m, "map T (target -> source)")
    T_true = _check_vertices(T_true, n_m, "ground truth T_true")
    if target_vertices is None:
        if T_true.size != T.size:
            raise ValueError(
                f"ground truth T_true has {T_true.size} entries but the map T has {T.size}: give one true image "
                "per target vertex, or pass target_vertices= naming the target vertices T_true is for"
            )
        at = np.arange(T.size)
    else:
        at = _check_vertices(target_vertices, T.size, "target_vertices (vertices of the target N)")
        if at.size != T_true.size:
            raise ValueError(f"target_vertices has {at.size} entries but T_true has {T_true.size}: give one per pair")
    d = pairwise_geodesics(source_mesh, T[at], T_true, geodesics=geodesics)
    return d / np.sqrt(source_mesh.area)


def vts_pairs(vts_source, vts_target) -> tuple[np.ndarray, np.ndarray]:
    """Ground-truth pairs from two 0-based ``.vts`` arrays (as :func:`shapediffs.correspondence.read_vts` returns).

    Parameters
    ----------
    vts_source, vts_target : (n_template,) array_like of int
        ``vts_source[k]`` / ``vts_target[k]``: the vertex of the source ``M`` /
        target ``N`` matching template point ``k`` (0-based).

    Returns
    -------
    target_vertices : (n_template,) int64
        ``vts_target``: vertices of ``N``.
    T_true : (n_template,) int64
        ``vts_source``: their true images on ``M``. Pass both to
        ``geodesic_errors(M, T, T_true, target_vertices=target_vertices)``.
    """
    s = np.asarray(vts_source)
    t = np.asarray(vts_target)
    if s.ndim != 1 or t.ndim != 1:
        raise ValueError(f".vts arrays must be 1-D, got shapes {s.shape} and {t.shape}")
    if s.size != t.size:
        raise ValueError(
            f".vts ground truth: the source file has {s.size} template points but the target file has {t.size}: "
            "both must list the same template points"
        )
    return t.astype(np.int64), s.astype(np.int64)


def read_vts_pairs(source_vts, target_vts, n_source: int, n_target: int) -> tuple[np.ndarray, np.ndarray]:
    """:func:`vts_pairs` from two ``.vts`` files (1-based on disk), checked against the vertex counts."""
    return vts_pairs(read_vts(source_vts, n_source), read_vts(target_vts, n_target))


def error_summary(errors, thresholds=DEFAULT_THRESHOLDS) -> dict:
    """Summary of (normalised) errors: ``mean``, ``median``, ``max``, ``n`` and ``under``.

    ``under`` maps each threshold (as a string, e.g. ``"0.05"``) to the
    fraction of errors at or below it. Values are floats (JSON-ready).
    """
    e = np.asarray(errors, dtype=np.float64).ravel()
    if e.size == 0:
        raise ValueError("error_summary: no errors given")
    return {
        "n": int(e.size),
        "mean": float(np.mean(e)),
        "median": float(np.median(e)),
        "max": float(np.max(e)),
        "under": {f"{t:g}": float(np.mean(e <= t)) for t in thresholds},
    }


def cumulative_curve(errors, thresholds) -> np.ndarray:
    """Fraction of errors at or below each threshold: ``(len(thresholds),)`` in [0, 1], non-decreasing."""
    e = np.sort(np.asarray(errors, dtype=np.float64).ravel())
    if e.size == 0:
        raise ValueError("cumulative_curve: no errors given")
    t = np.asarray(thresholds, dtype=np.float64)
    return np.searchsorted(e, t, side="right") / e.size


@dataclass(frozen=True)
class MapEvaluation:
    """Errors of one map against ``.vts`` ground truth (see :func:`evaluate_vts`).

    Attributes
    ----------
    errors : (n_template,) float64
        Normalised errors against the direct ground truth.
    sym_errors : (n_template,) float64 or None
        Against the symmetric (left/right mirrored) ground truth, at the same target vertices.
    """

    errors: np.ndarray
    sym_errors: np.ndarray | None = None

    @property
    def summary(self) -> dict:
        return error_summary(self.errors)

    @property
    def sym_summary(self) -> dict | None:
        return None if self.sym_errors is None else error_summary(self.sym_errors)

    @property
    def flipped(self) -> bool | None:
        """True when the map is closer to the mirror ground truth than to the direct one (mean error)."""
        if self.sym_errors is None:
            return None
        return bool(np.mean(self.sym_errors) < np.mean(self.errors))

    def to_dict(self) -> dict:
        """JSON-ready summaries: ``{"direct": ..., "sym": ..., "flipped": ...}``."""
        return {"direct": self.summary, "sym": self.sym_summary, "flipped": self.flipped}


def evaluate_vts(
    source_mesh: Mesh,
    T,
    vts_source,
    vts_target,
    *,
    sym_source=None,
    geodesics: str = "flip",
) -> MapEvaluation:
    """Errors of ``T: N -> M`` against ``.vts`` ground truth, and against the symmetric one.

    Parameters
    ----------
    source_mesh : Mesh
        ``M`` (the source; ``T`` points into it).
    T : (n_N,) int
        The map, target -> source.
    vts_source, vts_target : (n_template,) int
        0-based ``.vts`` arrays of ``M`` and ``N`` (:func:`shapediffs.correspondence.read_vts`).
    sym_source : (n_template,) int, optional
        0-based ``M.sym.vts``: the vertex of ``M`` at the mirror image of each template point.
    geodesics : {"flip", "exact", "heat"}

    Returns
    -------
    MapEvaluation
    """
    at, truth = vts_pairs(vts_source, vts_target)
    errors = geodesic_errors(source_mesh, T, truth, target_vertices=at, geodesics=geodesics)
    sym = None
    if sym_source is not None:
        _, sym_truth = vts_pairs(sym_source, vts_target)
        sym = geodesic_errors(source_mesh, T, sym_truth, target_vertices=at, geodesics=geodesics)
    return MapEvaluation(errors, sym)
