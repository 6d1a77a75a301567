"""The :class:`Mesh` type: immutable, validated, with cached geometry."""

from __future__ import annotations

import hashlib
import os
import sys
from functools import cached_property
from pathlib import Path

import numpy as np

from .checks import (
    MeshReport,
    Topology,
    as_arrays,
    as_vertices,
    cross_and_lengths,
    face_faults,
    faces_key,
    raise_faults,
    row_norms,
    topology,
    vertex_faults,
    warn_report,
    zero_area,
)
from .errors import MeshError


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
        v, f = as_arrays(vertices, faces, label)
        if validate:
            faults, cr = vertex_faults(v, f)
            raise_faults(label, faults + face_faults(f, v.shape[0]))
            if cr is not None:
                self.__dict__["_cross"] = cr
            key = faces_key(f, v.shape[0])
            self.__dict__["triangulation_key"] = key
            topo = topology(f, v.shape[0], key)
            warn_report(topo.report, label, stacklevel=caller_stacklevel())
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
        cr, _ = cross_and_lengths(self._vertices, self._faces)
        return cr

    @cached_property
    def face_areas(self) -> np.ndarray:
        """ndarray, shape (m,): area of each face."""
        cr = self._cross
        a = 0.5 * row_norms(cr)
        a.flags.writeable = False
        return a

    @cached_property
    def zero_area_faces(self) -> np.ndarray:
        """ndarray, shape (m,), bool: faces of (numerically) zero area (:func:`~shapediffs.mesh.checks.zero_area`).

        All False on a validated mesh (validation refuses such faces).
        """
        if self._validate:
            out = np.zeros(self.n_faces, dtype=bool)
        else:
            _, lmax2 = cross_and_lengths(self._vertices, self._faces)
            out = zero_area(self.face_areas, lmax2)
        out.flags.writeable = False
        return out

    @cached_property
    def area(self) -> float:
        """float: total surface area."""
        return float(self.face_areas.sum())

    @cached_property
    def face_normals(self) -> np.ndarray:
        """ndarray, shape (m, 3): unit face normals (right-hand rule on the
        face's vertex order); zero rows for zero-area faces."""
        cr = self._cross
        norm = row_norms(cr)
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
    def _topo(self) -> Topology:
        return topology(self._faces, self.n_vertices, self.triangulation_key)

    @cached_property
    def triangulation_key(self) -> tuple:
        """tuple: key of the faces' content (:func:`faces_key`), equal for the meshes of one tessellation."""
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
    def copy(self, vertices=None, name=None) -> Mesh:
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
            v = as_vertices(vertices, label)
            if v.shape[0] != self.n_vertices:
                raise MeshError(
                    f"{label}: copy() needs {self.n_vertices} vertices (same faces), "
                    f"got {v.shape[0]}; build a new Mesh for a different tessellation"
                )
            if self._validate:
                faults, cr = vertex_faults(v, self._faces)
                raise_faults(label, faults)
                if cr is not None:
                    new.__dict__["_cross"] = cr
            v.flags.writeable = False
        new._vertices = v
        new._faces = self._faces
        new._name = label_name
        new._source = source
        new._validate = self._validate
        new._label = label
        for cached in ("_topo", "triangulation_key"):  # the faces are shared
            if cached in self.__dict__:
                new.__dict__[cached] = self.__dict__[cached]
        return new

    def scaled(self, s) -> Mesh:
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
            raise ValueError(f"{self._label}: scale factor must be positive and finite, got {s}")
        return self.copy(vertices=self._vertices * s)

    def to_trimesh(self):
        """``trimesh.Trimesh`` with the same arrays (``process=False``: no
        merging or reordering).

        Returns
        -------
        trimesh.Trimesh
        """
        import trimesh

        return trimesh.Trimesh(vertices=self._vertices.copy(), faces=self._faces.copy(), process=False)

    def __repr__(self) -> str:
        return f"Mesh(name={self._name!r}, n_vertices={self.n_vertices}, n_faces={self.n_faces})"


def caller_stacklevel() -> int:
    """Stack level for warnings raised in Mesh.__init__ so that they point at
    the first frame outside this package (user code calling Mesh or load_mesh)."""
    frame = sys._getframe(1)  # Mesh.__init__
    level = 1
    here = os.path.dirname(os.path.abspath(__file__)) + os.sep
    while frame is not None and os.path.abspath(frame.f_code.co_filename).startswith(here):
        frame = frame.f_back
        level += 1
    return level
