"""Readers of template correspondences (the ``.vts`` layout) and their composition.

A template correspondence gives, for each point ``k`` of a common template,
the vertex of a mesh matching it.  On disk (``.vts``, as in FAUST's
``corres/tr_reg_SSP.vts``) it is one **1-based** vertex index per line;
:func:`read_vts` returns it 0-based.  Several template points may hit the same
vertex, and some vertices may be hit by none.

Two template correspondences compose into a point-to-point map
(:func:`template_to_base`, :func:`template_correspondence`), in the package
convention of ``docs/conventions.md``: ``T: Y -> X`` is an int array of length
``n_Y``, ``T[i]`` the vertex of ``X`` matched to vertex ``i`` of ``Y``.

The collection sources (``correspondence = "template"`` in a manifest) and the
``analogy --template`` command use these functions.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

__all__ = ["read_vts", "template_to_base", "template_correspondence"]


def read_vts(path, n_vertices: int | None = None) -> np.ndarray:
    """Read a ``.vts`` file (1-based vertex per template point) as 0-based indices.

    Parameters
    ----------
    path : path-like
    n_vertices : int, optional
        Vertex count of the mesh, to check the range.

    Returns
    -------
    (n_template,) int64 array of 0-based vertex indices.

    Raises
    ------
    ValueError
        The file cannot be read, is empty, holds an index below 1 or beyond ``n_vertices``.
    """
    path = Path(path)
    try:
        vts = np.loadtxt(path, dtype=np.int64, ndmin=1)
    except (OSError, ValueError) as exc:
        raise ValueError(f"{path}: cannot read a .vts file ({exc})") from exc
    if vts.ndim != 1 or vts.size == 0:
        raise ValueError(f"{path}: expected one 1-based vertex index per line")
    if vts.min() < 1:
        raise ValueError(f"{path}: .vts indices are 1-based, found {vts.min()}")
    vts = vts - 1
    if n_vertices is not None and vts.max() >= n_vertices:
        raise ValueError(f"{path}: index {vts.max() + 1} (1-based) beyond the mesh's {n_vertices} vertices")
    return vts


def template_to_base(vertices_N: np.ndarray, vts_N: np.ndarray, vts_base: np.ndarray) -> np.ndarray:
    """Compose two template correspondences into ``T: N -> base``.

    Parameters
    ----------
    vertices_N : (n_N, 3) array
        Vertex positions of ``N``.
    vts_N, vts_base : (p,) int arrays, 0-based
        Line ``k``: the vertex of ``N`` (resp. of the base) matching template point ``k``.

    Returns
    -------
    (n_N,) int64 array: a vertex matched to template points takes the base vertex of
    its first (lowest) template point; an unmatched vertex takes the image of the
    nearest matched vertex of ``N`` (Euclidean, :class:`scipy.spatial.cKDTree`).
    """
    from scipy.spatial import cKDTree

    n = vertices_N.shape[0]
    T = np.full(n, -1, dtype=np.int64)
    # the first template point of each vertex: assign in reverse so the lowest k wins
    T[vts_N[::-1]] = vts_base[::-1]
    matched = np.flatnonzero(T >= 0)
    missing = np.flatnonzero(T < 0)
    if missing.size:
        tree = cKDTree(vertices_N[matched])
        _, nn = tree.query(vertices_N[missing], k=1)
        T[missing] = T[matched[nn]]
    return T


def template_correspondence(vts_x, vts_y, vertices_y) -> np.ndarray:
    """Point-to-point map ``T: Y -> X`` from two template correspondences.

    The rule of :func:`template_to_base` with ``X`` in the role of the base,
    after checking the two correspondences.

    Parameters
    ----------
    vts_x : (n_template,) int array
        0-based vertex of ``X`` for each template point.
    vts_y : (n_template,) int array
        0-based vertex of ``Y`` for each template point.
    vertices_y : (n_Y, 3) array
        Vertex coordinates of ``Y`` (to fill vertices hit by no template point).

    Returns
    -------
    (n_Y,) int64 array: ``T[i]`` is the vertex of ``X`` matched to vertex ``i`` of ``Y``.
    """
    vts_x = np.asarray(vts_x, dtype=np.int64)
    vts_y = np.asarray(vts_y, dtype=np.int64)
    if vts_x.shape != vts_y.shape:
        raise ValueError(f"template correspondences differ in length: {vts_x.shape} vs {vts_y.shape}")
    if vts_y.size == 0:
        raise ValueError("template correspondence matches no vertex")
    return template_to_base(np.asarray(vertices_y, dtype=np.float64), vts_y, vts_x)
