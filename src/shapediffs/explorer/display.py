"""What the browser draws: decimated copies of meshes, vertex functions sampled on them, PLY exports.

A mesh with more faces than asked is decimated (fast quadric decimation,
``fast-simplification``) for display only; each display vertex keeps the
index of the nearest vertex of the full mesh (``to_full``), through which
every vertex function computed on the full mesh is sampled for drawing, and
stroke points drawn on the display copy are sent back as 3D points.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._optional import require

__all__ = ["DisplayMesh", "colored_ply", "display_mesh"]


@dataclass(frozen=True)
class DisplayMesh:
    """A mesh as drawn: ``vertices (n_d, 3)``, ``faces (m_d, 3)``, ``to_full (n_d,)`` indices into the full mesh."""

    vertices: np.ndarray
    faces: np.ndarray
    to_full: np.ndarray
    n_full: int

    @property
    def decimated(self) -> bool:
        return self.vertices.shape[0] != self.n_full

    def payload(self, values=None) -> dict:
        """JSON-ready ``{"vertices": flat, "faces": flat, "values": flat?}`` (floats rounded to 5 digits)."""
        out = {
            "vertices": np.round(self.vertices.astype(np.float64), 5).ravel().tolist(),
            "faces": self.faces.astype(np.int64).ravel().tolist(),
            "n_full": self.n_full,
            "decimated": self.decimated,
        }
        if values is not None:
            out["values"] = self.sample(values)
        return out

    def sample(self, values) -> list:
        """A full-mesh vertex function at the display vertices (a JSON list)."""
        v = np.asarray(values, dtype=np.float64)
        if v.shape != (self.n_full,):
            raise ValueError(f"expected {self.n_full} vertex values, got shape {v.shape}")
        return np.round(v[self.to_full], 6).tolist()


def display_mesh(mesh, max_faces: int) -> DisplayMesh:
    """The mesh itself if it has at most ``max_faces`` faces, else a decimated copy."""
    V = np.asarray(mesh.vertices, dtype=np.float64)
    F = np.asarray(mesh.faces, dtype=np.int64)
    if F.shape[0] <= max_faces:
        return DisplayMesh(V, F, np.arange(V.shape[0]), V.shape[0])
    from scipy.spatial import cKDTree

    fast_simplification = require("fast_simplification", f"displaying {mesh.name!r} ({F.shape[0]} faces > {max_faces})")

    Vd, Fd = fast_simplification.simplify(
        V.astype(np.float32), F.astype(np.int32), target_reduction=1.0 - max_faces / F.shape[0]
    )
    Vd = np.asarray(Vd, dtype=np.float64)
    to_full = cKDTree(V).query(Vd)[1].astype(np.int64)
    return DisplayMesh(Vd, np.asarray(Fd, dtype=np.int64), to_full, V.shape[0])


def colored_ply(mesh, values, *, name="coolwarm", vmin=None, vmax=None) -> bytes:
    """A binary PLY of the full mesh with per-vertex colours (``name``, the colour map of
    :func:`shapediffs.export.colors_of`) and the values as a ``quality`` property."""
    from ..export import colored_ply_bytes

    return colored_ply_bytes(mesh, values, cmap=name, vmin=vmin, vmax=vmax)
