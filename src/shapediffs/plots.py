"""Figures: PCA scatter plots and scalar functions painted on meshes.

Everything renders headless (matplotlib's Agg backend) and is written
atomically: a figure either appears whole or the earlier file stays.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ._atomic import atomic_path

__all__ = ["pca_scatter", "render_scalar", "save_figure"]


def _pyplot():
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    return plt


def save_figure(fig, path, dpi: int = 130) -> Path:
    """Save a matplotlib figure atomically (temporary file, then rename)."""
    try:
        with atomic_path(path) as tmp:
            fig.savefig(tmp, dpi=dpi, bbox_inches="tight", format=Path(path).suffix.lstrip(".") or "png")
    finally:
        _pyplot().close(fig)
    return path


def pca_scatter(coords, labels, explained_variance_ratio, path, *, title: str = "", color=None):
    """Scatter of the first two PCA coordinates with a label at every point.

    Parameters
    ----------
    coords : (n, >=2) array
    labels : sequence of n str/int, drawn next to the points
    explained_variance_ratio : (>=2,) array, shown as percentages on the axes
    path : output PNG path
    color : (n,) array, optional, colours the points
    """
    plt = _pyplot()
    coords = np.asarray(coords)
    fig, ax = plt.subplots(figsize=(5.2, 5.0))
    if color is None:
        ax.scatter(coords[:, 0], coords[:, 1], s=14, color="tab:blue", zorder=2)
    else:
        ax.scatter(coords[:, 0], coords[:, 1], s=14, c=color, cmap="viridis", zorder=2)
    for (x, y), lab in zip(coords[:, :2], labels):
        ax.annotate(str(lab), (x, y), fontsize=6.5, xytext=(2, 2), textcoords="offset points", zorder=3)
    r = np.asarray(explained_variance_ratio)
    ax.set_xlabel(f"PC 1 ({100 * r[0]:.1f}% of variance)")
    ax.set_ylabel(f"PC 2 ({100 * r[1]:.1f}% of variance)")
    ax.axhline(0, color="0.85", lw=0.8, zorder=1)
    ax.axvline(0, color="0.85", lw=0.8, zorder=1)
    ax.set_aspect("equal", adjustable="datalim")
    if title:
        ax.set_title(title)
    return save_figure(fig, path)


def render_scalar(mesh, values, path, *, views=((20, -60), (20, 120), (80, 0)), cmap="coolwarm",
                  title: str = "", vmin=None, vmax=None):
    """Paint a per-vertex function on a mesh from several viewpoints.

    Blue is low, red is high (``coolwarm``). Faces take the mean of their
    vertices' values.

    Parameters
    ----------
    mesh : Mesh
    values : (n_vertices,) array
    path : output PNG path
    views : sequence of (elevation, azimuth) in degrees
    """
    plt = _pyplot()
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    v = np.asarray(mesh.vertices)
    f = np.asarray(mesh.faces)
    values = np.asarray(values, dtype=np.float64)
    fv = values[f].mean(axis=1)
    lo = np.nanmin(values) if vmin is None else vmin
    hi = np.nanmax(values) if vmax is None else vmax
    norm = plt.Normalize(lo, hi if hi > lo else lo + 1e-12)
    cm = plt.get_cmap(cmap)
    colors = cm(norm(fv))
    # simple Lambert shading keeps the shape readable
    n = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
    center = v.mean(0)
    extent = (v.max(0) - v.min(0)).max() / 2
    fig = plt.figure(figsize=(3.4 * len(views), 3.6))
    for i, (elev, azim) in enumerate(views):
        ax = fig.add_subplot(1, len(views), i + 1, projection="3d")
        e, a = np.radians(elev), np.radians(azim)
        eye = np.array([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)])
        shade = 0.55 + 0.45 * np.abs(n @ eye)
        c = colors.copy()
        c[:, :3] *= shade[:, None]
        pc = Poly3DCollection(v[f], facecolors=c, edgecolors="none", linewidths=0)
        ax.add_collection3d(pc)
        ax.set_xlim(center[0] - extent, center[0] + extent)
        ax.set_ylim(center[1] - extent, center[1] + extent)
        ax.set_zlim(center[2] - extent, center[2] + extent)
        ax.view_init(elev=elev, azim=azim)
        ax.set_box_aspect((1, 1, 1))
        ax.set_axis_off()
    sm = plt.cm.ScalarMappable(norm=norm, cmap=cm)
    fig.colorbar(sm, ax=fig.axes, shrink=0.6, pad=0.02)
    if title:
        fig.suptitle(title)
    return save_figure(fig, path)
