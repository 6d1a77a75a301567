"""Files for other tools: differences as ``.npz``, per-vertex functions as coloured PLY.

:func:`save_differences` writes every shape's area and conformal difference
by name into one NumPy ``.npz``; :func:`save_colored_ply` writes a mesh with
a function painted on its vertices (RGBA colours that MeshLab and Blender
show, and the values themselves as the vertex property ``quality``).
Both write atomically.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from ._atomic import atomic_path

__all__ = ["colors_of", "load_differences", "save_colored_ply", "save_differences"]


def save_differences(path, ds) -> Path:
    """Write a :class:`~shapediffs.difference_sets.DifferenceSet` to ``path`` (``.npz``).

    Keys: ``area/<name>`` and ``conformal/<name>`` (``(k, k)`` each, in the
    base's basis), ``names`` (collection order), ``base``, ``eigenvalues``
    (the base's LB eigenvalues; empty for a hat basis).
    """
    from .differences import stack

    arrays = {
        "names": np.array(ds.names),
        "base": np.array(ds.base),
        "eigenvalues": np.asarray(getattr(ds.basis, "eigenvalues", np.empty(0)), dtype=np.float64),
    }
    for kind in ("area", "conformal"):
        for name, D in zip(ds.names, stack(ds.area if kind == "area" else ds.conformal), strict=False):
            arrays[f"{kind}/{name}"] = D
    path = Path(os.fspath(path))
    with atomic_path(path) as tmp, open(tmp, "wb") as fh:
        np.savez(fh, **arrays)
    return path


def load_differences(path) -> dict:
    """Read a file of :func:`save_differences`.

    Returns ``{"names", "base", "eigenvalues", "area": {name: D}, "conformal": ...}``.
    """
    with np.load(os.fspath(path), allow_pickle=False) as z:
        names = [str(n) for n in z["names"]]
        out = {"names": names, "base": str(z["base"]), "eigenvalues": z["eigenvalues"]}
        for kind in ("area", "conformal"):
            out[kind] = {n: z[f"{kind}/{n}"] for n in names}
    return out


def colors_of(values, *, cmap: str = "coolwarm", vmin=None, vmax=None) -> np.ndarray:
    """``(n, 4)`` uint8 RGBA colours of ``values`` through a matplotlib colour map over ``[vmin, vmax]``."""
    import matplotlib

    v = np.asarray(values, dtype=np.float64)
    lo = np.nanmin(v) if vmin is None else float(vmin)
    hi = np.nanmax(v) if vmax is None else float(vmax)
    x = (v - lo) / (hi - lo) if hi > lo else np.full_like(v, 0.5)
    rgba = matplotlib.colormaps[cmap](np.clip(x, 0.0, 1.0))
    return np.round(255 * rgba).astype(np.uint8)


def save_colored_ply(path, mesh, values, *, cmap: str = "coolwarm", vmin=None, vmax=None, color_values=None) -> Path:
    """Write ``mesh`` as a binary PLY with ``values`` (one per vertex) as colours and as ``quality``.

    ``color_values`` (default ``values``) are what the colours show over
    ``[vmin, vmax]`` (e.g. a logarithm of ratios). Vertex order is the mesh's
    (the base's), so the file lines up with everything else computed on the base.
    """
    import trimesh

    v = np.asarray(values, dtype=np.float64)
    if v.shape != (mesh.n_vertices,):
        raise ValueError(f"values: need one per vertex of {mesh.name!r} ({mesh.n_vertices}), got shape {v.shape}")
    tm = trimesh.Trimesh(
        np.asarray(mesh.vertices),
        np.asarray(mesh.faces),
        process=False,
        vertex_colors=colors_of(v if color_values is None else color_values, cmap=cmap, vmin=vmin, vmax=vmax),
    )
    tm.vertex_attributes["quality"] = v
    path = Path(os.fspath(path))
    data = tm.export(file_type="ply", include_attributes=True)
    with atomic_path(path) as tmp:
        Path(tmp).write_bytes(data)
    return path
