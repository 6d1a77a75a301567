"""Generated meshes for the benchmarks.

Every benchmark collection is one tessellation of the sphere (a Class I
geodesic icosahedron of frequency ``nu``: ``10 nu^2 + 2`` vertices, any size,
well-shaped triangles) smoothly deformed per shape: an ellipsoid with
per-shape semi-axes times a radial field of four smooth bumps with per-shape
heights.  Shapes of one collection therefore share vertex order (the
identity is the ground-truth correspondence), as the paper's human and bunny
collections do.

The collections are written as ASCII OFF files so that reading them is a
real, timed stage (``shapediffs.load_mesh`` / ``pyFM.mesh.TriMesh.load``).
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np

__all__ = [
    "geodesic_sphere",
    "frequency_for",
    "vertex_count",
    "deformed_family",
    "write_off",
    "write_collection",
]

#: Bump directions (fixed, so that every collection deforms the same way).
_BUMP_DIRS = np.array([[0.8, 0.5, 0.33], [-0.6, 0.7, -0.39], [0.1, -0.9, 0.42], [-0.3, -0.2, -0.93]])
_BUMP_DIRS = _BUMP_DIRS / np.linalg.norm(_BUMP_DIRS, axis=1, keepdims=True)


def vertex_count(nu: int) -> int:
    """Vertices of the geodesic icosahedron of frequency ``nu``."""
    return 10 * nu * nu + 2


def frequency_for(n_vertices: int) -> int:
    """The frequency whose vertex count is closest to ``n_vertices``."""
    nu = max(1, int(math.sqrt(max(n_vertices - 2, 10) / 10.0)))
    return min((nu, nu + 1), key=lambda f: abs(vertex_count(f) - n_vertices))


def _icosahedron():
    p = (1.0 + 5.0**0.5) / 2.0
    v = np.array(
        [
            [-1, p, 0],
            [1, p, 0],
            [-1, -p, 0],
            [1, -p, 0],
            [0, -1, p],
            [0, 1, p],
            [0, -1, -p],
            [0, 1, -p],
            [p, 0, -1],
            [p, 0, 1],
            [-p, 0, -1],
            [-p, 0, 1],
        ],
        dtype=np.float64,
    )
    f = np.array(
        [
            [0, 11, 5],
            [0, 5, 1],
            [0, 1, 7],
            [0, 7, 10],
            [0, 10, 11],
            [1, 5, 9],
            [5, 11, 4],
            [11, 10, 2],
            [10, 7, 6],
            [7, 1, 8],
            [3, 9, 4],
            [3, 4, 2],
            [3, 2, 6],
            [3, 6, 8],
            [3, 8, 9],
            [4, 9, 5],
            [2, 4, 11],
            [6, 2, 10],
            [8, 6, 7],
            [9, 8, 1],
        ],
        dtype=np.int64,
    )
    return v / np.linalg.norm(v, axis=1, keepdims=True), f


def geodesic_sphere(nu: int):
    """Unit-sphere geodesic icosahedron of frequency ``nu``.

    Each icosahedron face is split into ``nu^2`` triangles on a barycentric
    grid; shared edge points are merged and all points projected to the
    sphere.  Faces are counter-clockwise seen from outside.

    Returns
    -------
    vertices : (10 nu^2 + 2, 3) float64
    faces : (20 nu^2, 3) int64
    """
    nu = int(nu)
    if nu < 1:
        raise ValueError("frequency must be >= 1")
    V, F = _icosahedron()
    # local barycentric grid of one face
    ij = [(i, j) for i in range(nu + 1) for j in range(nu + 1 - i)]
    local = {p: q for q, p in enumerate(ij)}
    ij = np.array(ij, dtype=np.float64)
    tris = []
    for i in range(nu):
        for j in range(nu - i):
            tris.append((local[i, j], local[i + 1, j], local[i, j + 1]))
            if i + j < nu - 1:
                tris.append((local[i + 1, j], local[i + 1, j + 1], local[i, j + 1]))
    tris = np.array(tris, dtype=np.int64)
    a, b, c = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
    wi, wj = ij[:, 0] / nu, ij[:, 1] / nu
    pts = a[:, None, :] + (b - a)[:, None, :] * wi[None, :, None] + (c - a)[:, None, :] * wj[None, :, None]
    pts = pts.reshape(-1, 3)
    faces = (tris[None, :, :] + (np.arange(len(F)) * len(ij))[:, None, None]).reshape(-1, 3)
    key = np.round(pts * 1e9).astype(np.int64)
    _, first, inverse = np.unique(key, axis=0, return_index=True, return_inverse=True)
    inverse = inverse.ravel()
    verts = pts[first]
    verts /= np.linalg.norm(verts, axis=1, keepdims=True)
    faces = inverse[faces]
    assert verts.shape[0] == vertex_count(nu), (verts.shape, nu)
    return verts, faces


def _bump(cos_angle, width):
    theta = np.arccos(np.clip(cos_angle, -1.0, 1.0))
    out = np.cos(0.5 * np.pi * np.minimum(theta / width, 1.0)) ** 2
    return out


def deformed_family(n_vertices: int, n_shapes: int, *, seed: int = 0, width: float = 0.7):
    """Vertex arrays of ``n_shapes`` smooth deformations of one sphere tessellation.

    Shape ``s``: ``x = (axes_s * u) * (1 + sum_j h_sj b_j(u))`` for the unit
    sphere points ``u``, semi-axes ``axes_s`` around ``(1, 0.8, 0.65)`` and
    bump heights ``h_sj`` in ``[0, 0.35]``; star-shaped, so never
    self-intersecting.

    Returns
    -------
    vertices : list of (n, 3) float64 arrays (``n`` the geodesic count nearest ``n_vertices``)
    faces : (m, 3) int64 array shared by all shapes
    """
    u, faces = geodesic_sphere(frequency_for(n_vertices))
    rng = np.random.default_rng(seed)
    profiles = np.stack([_bump(u @ d, width) for d in _BUMP_DIRS], axis=1)  # (n, 4)
    out = []
    for s in range(n_shapes):
        axes = np.array([1.0, 0.8, 0.65]) * (1.0 + 0.15 * (rng.random(3) - 0.5))
        h = 0.35 * rng.random(len(_BUMP_DIRS))
        if s == 0:  # the base: a plain ellipsoid-with-mid-bumps, reproducible
            axes, h = np.array([1.0, 0.8, 0.65]), np.full(len(_BUMP_DIRS), 0.175)
        out.append((u * axes) * (1.0 + profiles @ h)[:, None])
    return out, faces


def write_off(path, vertices, faces) -> None:
    """Write an ASCII OFF file (``%.9g`` coordinates, 0-based faces)."""
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    parts = [f"OFF\n{v.shape[0]} {f.shape[0]} 0\n"]
    parts.append(("%.9g %.9g %.9g\n" * v.shape[0]) % tuple(v.ravel()))
    parts.append(("3 %d %d %d\n" * f.shape[0]) % tuple(f.ravel()))
    tmp = Path(str(path) + ".tmp")
    tmp.write_text("".join(parts))
    os.replace(tmp, path)


def write_collection(folder, n_vertices: int, n_shapes: int, *, seed: int = 0, prefix: str = "shape"):
    """Generate a deformed family and write it as OFF files.

    Returns
    -------
    paths : list of Path, base shape first
    n : int, the actual vertex count
    """
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    verts, faces = deformed_family(n_vertices, n_shapes, seed=seed)
    paths = []
    for s, v in enumerate(verts):
        p = folder / f"{prefix}_{s:03d}.off"
        write_off(p, v, faces)
        paths.append(p)
    return paths, verts[0].shape[0]
