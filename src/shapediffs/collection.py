"""A base shape, its members and their maps: differences of a whole collection.

This layer composes meshes, operators, bases, maps and differences into the
per-collection computation; analyses (:mod:`shapediffs.analysis`) take its
in-memory result, so they work the same on a notebook's arrays and on a
stored collection.

Basis options (Section 5), named as on the command line:

``"lb"``
    Laplace-Beltrami on every shape: ``k`` functions on the base, ``k_target``
    (default ``3 k``) on the others (Option 2).
``"lb-hat"``
    Laplace-Beltrami on the base only, hat basis on the others (Option 3):
    one eigen-solve per collection.
``"hat"``
    Hat basis everywhere (Option 1): exact but ``n x n``; differences are kept
    as operators, not stacked.
"""

from __future__ import annotations

import contextlib
import time
from dataclasses import dataclass, field

import numpy as np

from .bases import Basis, hat_basis, lb_basis
from .differences import shape_differences
from .maps import FunctionalMap
from .mesh import Mesh
from .operators import laplacian_operators

__all__ = ["BASIS_OPTIONS", "DifferenceSet", "base_basis", "member_differences", "compute_differences"]

BASIS_OPTIONS = ("lb", "lb-hat", "hat")


def _check_option(option: str) -> str:
    if option not in BASIS_OPTIONS:
        raise ValueError(f"unknown basis option {option!r}: use one of {', '.join(BASIS_OPTIONS)}")
    return option


@dataclass
class DifferenceSet:
    """Differences from one base to every member of a collection.

    Attributes
    ----------
    names : list of str
        Member names, in collection order (the base included, its differences
        being the identity).
    base : str
        Name of the base shape.
    basis : Basis
        The base's basis; every difference is a ``(k, k)`` matrix in it.
    area, conformal : list of ShapeDifference
        ``V_{M, N_i}`` and ``R_{M, N_i}`` in the order of ``names``.
    seconds : dict
        Wall time per stage.
    params : dict
    """

    names: list
    base: str
    basis: Basis
    area: list
    conformal: list
    seconds: dict = field(default_factory=dict)
    params: dict = field(default_factory=dict)

    def arrays(self, kind: str) -> np.ndarray:
        """Dense ``(n, k, k)`` stack of the ``"area"`` or ``"conformal"`` differences."""
        from .differences import stack

        return stack(self.area if kind == "area" else self.conformal)

    def index(self, name: str) -> int:
        try:
            return self.names.index(name)
        except ValueError:
            raise KeyError(f"no shape named {name!r} in this collection (shapes: {', '.join(self.names[:5])}...)") from None


def base_basis(mesh: Mesh, option: str = "lb-hat", k: int = 64, *, laplacian="auto", mass="voronoi",
               solver="auto", cache_dir=None) -> Basis:
    """The basis of the base shape for a basis option."""
    _check_option(option)
    ops = laplacian_operators(mesh, method=laplacian, mass=mass)
    if option == "hat":
        return hat_basis(mesh, operators=ops)
    return lb_basis(mesh, k, operators=ops, solver=solver, cache_dir=cache_dir)


def member_differences(
    base: Basis,
    mesh: Mesh,
    correspondence=None,
    *,
    option: str = "lb-hat",
    k_target: int | None = None,
    laplacian="auto",
    mass="voronoi",
    solver="auto",
    warm_start=None,
    cache_dir=None,
):
    """Area and conformal differences from the base to one member.

    Parameters
    ----------
    base : Basis
        Basis of the base shape ``M`` (from :func:`base_basis`).
    mesh : Mesh
        The member ``N``.
    correspondence : None, (n_N,) int array, or (n_N, n_M) sparse matrix
        ``None``: identical tessellation (vertex ``i`` of ``N`` is vertex ``i``
        of ``M``); an index array: the point-to-point map ``T: N -> M``; a
        sparse matrix: a row-stochastic fuzzy map.
    option : {"lb", "lb-hat", "hat"}
    k_target : int, optional
        Basis size on ``N`` for ``option="lb"`` (default ``3 * base.size``).

    Returns
    -------
    (ShapeDifference, ShapeDifference, FunctionalMap)
        ``V_{M,N}``, ``R_{M,N}`` and the functional map ``F: L2(M) -> L2(N)``.
    """
    _check_option(option)
    ops = laplacian_operators(mesh, method=laplacian, mass=mass)
    if option == "lb":
        kt = k_target if k_target is not None else 3 * base.size
        kt = min(kt, mesh.n_vertices - 1)
        target = lb_basis(mesh, kt, operators=ops, solver=solver, warm_start=warm_start, cache_dir=cache_dir)
    else:
        target = hat_basis(mesh, operators=ops)
    fmap = FunctionalMap.from_correspondence(correspondence, base, target)
    V, R = shape_differences(fmap)
    return V, R, fmap


def compute_differences(
    meshes,
    base: int | str = 0,
    *,
    correspondences=None,
    option: str = "lb-hat",
    k: int = 64,
    k_target: int | None = None,
    laplacian="auto",
    mass="voronoi",
    solver="auto",
    cache_dir=None,
    progress: bool = False,
    blas_threads: int | None = 1,
) -> DifferenceSet:
    """Differences from a base shape to every shape of a collection, in memory.

    Parameters
    ----------
    meshes : sequence of Mesh
    base : int or str
        Index or name of the base shape.
    correspondences : sequence, optional
        One entry per mesh as in :func:`member_differences` (``None`` entries
        or ``None`` overall: identical tessellations).
    option, k, k_target, laplacian, mass, solver, cache_dir
        See :func:`base_basis` and :func:`member_differences`.
    progress : bool
        Show a progress bar.
    blas_threads : int or None
        BLAS threads for the per-member products (small ``k x n`` matrices,
        where threading gains nothing and spinning threads were measured
        8-15x slower on a busy 2-core machine); ``None`` leaves BLAS alone.

    Returns
    -------
    DifferenceSet
    """
    meshes = list(meshes)
    names = [m.name for m in meshes]
    if len(set(names)) != len(names):
        raise ValueError("shape names must be unique within a collection")
    bi = names.index(base) if isinstance(base, str) else int(base)
    corr = list(correspondences) if correspondences is not None else [None] * len(meshes)
    if len(corr) != len(meshes):
        raise ValueError(f"{len(corr)} correspondences for {len(meshes)} meshes")
    seconds = {}
    t0 = time.perf_counter()
    B = base_basis(meshes[bi], option, k, laplacian=laplacian, mass=mass, solver=solver, cache_dir=cache_dir)
    seconds["base_basis"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    area, conf = [], []
    it = range(len(meshes))
    if progress:
        from tqdm.auto import tqdm

        it = tqdm(it, desc="differences", unit="shape")
    from threadpoolctl import threadpool_limits

    with threadpool_limits(blas_threads) if blas_threads else contextlib.nullcontext():
        for i in it:
            V, R, _ = member_differences(
                B, meshes[i], corr[i], option=option, k_target=k_target, laplacian=laplacian, mass=mass,
                solver=solver, cache_dir=cache_dir,
            )
            area.append(V)
            conf.append(R)
    seconds["differences"] = time.perf_counter() - t0
    params = dict(option=option, k=B.size, k_target=k_target, laplacian=laplacian, mass=mass)
    return DifferenceSet(names, names[bi], B, area, conf, seconds, params)


