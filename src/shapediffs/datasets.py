"""Generated shape collections.

:func:`sphere_bumps` rebuilds the data set of Figure 3(a) of the paper: unit
spheres with two protrusions added by normal displacement, the two bump
sizes on an equally spaced ``n x n`` grid, all with one tessellation.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .mesh import Mesh

__all__ = ["GeneratedCollection", "sphere_bumps", "icosphere", "BUMP_CENTERS"]

#: Unit directions of the two bumps (90 degrees apart).
BUMP_CENTERS = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])


@dataclass
class GeneratedCollection:
    """Meshes of a generated collection and the parameters that made them.

    Attributes
    ----------
    meshes : list of Mesh
        In shape order; ``meshes[s]`` is shape number ``s + 1``.
    grid : (n_shapes, 2) array
        The two bump sizes of each shape (bump one, bump two).
    grid_index : (n_shapes, 2) int array
        Row and column of each shape on the grid (row = bump one).
    params : dict
        Everything needed to regenerate the collection.
    """

    meshes: list
    grid: np.ndarray
    grid_index: np.ndarray
    params: dict = field(default_factory=dict)

    @property
    def names(self):
        return [m.name for m in self.meshes]

    def __len__(self):
        return len(self.meshes)


def icosphere(subdivisions: int = 4):
    """Vertices ``(n, 3)`` on the unit sphere and faces ``(m, 3)`` of an icosphere."""
    import trimesh

    ico = trimesh.creation.icosphere(subdivisions=subdivisions, radius=1.0)
    v = np.asarray(ico.vertices, dtype=np.float64)
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    return v, np.asarray(ico.faces, dtype=np.int64)


def _bump_profile(cos_angle, width):
    """Smooth compactly supported bump ``cos^2(pi theta / (2 width))`` for ``theta < width``."""
    theta = np.arccos(np.clip(cos_angle, -1.0, 1.0))
    out = np.cos(0.5 * np.pi * theta / width) ** 2
    out[theta >= width] = 0.0
    return out


def _rotation(seed):
    rng = np.random.default_rng(seed)
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q *= np.sign(np.diag(r))
    if np.linalg.det(q) < 0:
        q[:, 0] *= -1
    return q


def sphere_bumps(
    n: int = 8,
    *,
    sizes=(0.1, 0.45),
    width: float = 0.6,
    subdivisions: int = 4,
    axes=(1.0, 1.0, 1.0),
    tessellation_seed: int | None = None,
    prefix: str = "sphere",
) -> GeneratedCollection:
    """The two-bump sphere collection of Figure 3(a).

    Shape ``s`` (numbered ``1..n*n`` row by row) has bump one of size
    ``sizes[0] + i * step`` and bump two of size ``sizes[0] + j * step``,
    ``s = 1 + n * i + j``, ``step = (sizes[1] - sizes[0]) / (n - 1)``.  A bump of
    size ``h`` displaces the surface along its normal by ``h`` at its centre,
    with a smooth ``cos^2`` profile of angular radius ``width``.

    Parameters
    ----------
    n : int
        Grid side (64 shapes for the paper's ``n = 8``).
    sizes : (float, float)
        Smallest and largest bump height.
    width : float
        Angular radius of each bump, in radians.
    subdivisions : int
        Icosphere subdivision level (4: 2562 vertices, 5: 10242).
    axes : (float, float, float)
        Semi-axes of the base surface (``(1, 1, 1)``: unit sphere; other values
        give an ellipsoid base, e.g. for collections without a cross map).
    tessellation_seed : int, optional
        Rotate the icosphere's tessellation randomly (against the bump
        positions), giving a differently tessellated but geometrically
        equivalent collection.
    prefix : str
        Shape names are ``f"{prefix}_{s:02d}"``.

    Returns
    -------
    GeneratedCollection
    """
    if n < 2:
        raise ValueError("sphere_bumps needs a grid side n >= 2")
    v, faces = icosphere(subdivisions)
    if tessellation_seed is not None:
        v = v @ _rotation(tessellation_seed).T
    axes = np.asarray(axes, dtype=np.float64)
    base = v * axes
    # outward normals of the ellipsoid x^2/a^2 + ... = 1
    normals = v / axes
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    profiles = [_bump_profile(v @ c, width) for c in BUMP_CENTERS]
    levels = np.linspace(sizes[0], sizes[1], n)
    meshes, grid, index = [], [], []
    for i in range(n):
        for j in range(n):
            h = levels[i] * profiles[0] + levels[j] * profiles[1]
            s = 1 + n * i + j
            meshes.append(Mesh(base + h[:, None] * normals, faces, name=f"{prefix}_{s:02d}"))
            grid.append((levels[i], levels[j]))
            index.append((i, j))
    params = dict(
        n=n,
        sizes=list(map(float, sizes)),
        width=float(width),
        subdivisions=int(subdivisions),
        axes=axes.tolist(),
        tessellation_seed=tessellation_seed,
        bump_centers=BUMP_CENTERS.tolist(),
    )
    return GeneratedCollection(meshes, np.asarray(grid), np.asarray(index), params)
