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
``"auto"`` (the default)
    ``"lb-hat"`` for one tessellation (every correspondence the identity:
    ``None``, a folder or manifest with ``correspondence = "identical"``),
    ``"lb"`` otherwise (p2p, template, fuzzy maps): a hat basis on the
    members carries every error of such a map into the difference, while a
    member's own LB basis smooths it (:func:`resolve_option`).
"""

from __future__ import annotations

import contextlib
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .bases import Basis, hat_basis, lb_basis
from .differences import difference_from_gram, gram, shape_differences
from .maps import FunctionalMap
from .mesh import Mesh
from .operators import laplacian_operators

__all__ = [
    "BASIS_OPTIONS",
    "DifferenceSet",
    "base_basis",
    "compute_differences",
    "member_differences",
    "mesh_fault",
    "mesh_warning_summary",
    "option_note",
    "resolve_option",
]

BASIS_OPTIONS = ("auto", "lb", "lb-hat", "hat")


def _check_option(option: str) -> str:
    if option not in BASIS_OPTIONS:
        raise ValueError(f"unknown basis option {option!r}: use one of {', '.join(BASIS_OPTIONS)}")
    return option


def resolve_option(option: str, correspondence: str) -> str:
    """The basis option used for a collection: ``"auto"`` becomes ``"lb-hat"`` or ``"lb"``.

    Parameters
    ----------
    option : {"auto", "lb", "lb-hat", "hat"}
    correspondence : str
        The collection's correspondence kind: ``"identical"`` (one
        tessellation) or any map kind (``"p2p"``, ``"template"``, ``"fuzzy"``, ...).
    """
    _check_option(option)
    if option != "auto":
        return option
    return "lb-hat" if correspondence == "identical" else "lb"


def option_note(option: str, correspondence: str) -> str:
    """One line saying which basis option a collection uses and how it relates to ``auto``."""
    auto = resolve_option("auto", correspondence)
    why = "one tessellation" if correspondence == "identical" else f"{correspondence} maps between meshes"
    if option == auto:
        return f"basis {option} (auto: {why})"
    return f"basis {option} (given; auto would use {auto} for {why})"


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
        Wall time per stage (``base_basis``, ``differences``) and, when
        computed by workers, ``members_in_workers``: the members' summed time
        in the workers.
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


def mesh_fault(message: str) -> str:
    """The fault named by a :class:`~shapediffs.mesh.MeshWarning` message, without its file and advice."""
    head, sep, rest = message.partition(": ")
    text = rest if sep else head
    return text.split(". ", 1)[0].rstrip(".")


def mesh_warning_summary(faults: dict, n_shapes: int, laplacian: str = "auto", *, where: str = "",
                         first: int = 3) -> str:
    """One line summarising the mesh warnings of a collection: counts, the first few names, what was done.

    Parameters
    ----------
    faults : dict
        Shape name -> fault (:func:`mesh_fault`), for the shapes that warned, in collection order.
    n_shapes : int
        Shapes in the collection.
    laplacian : str
        The ``laplacian`` option used: the line says what it did about non-manifold meshes.
    where : str
        The collection (e.g. its path), put first.
    """
    def names(group):
        return ", ".join(group[:first]) + (f" and {len(group) - first} more" if len(group) > first else "")

    nonmanifold = [n for n, f in faults.items() if "non-manifold" in f]
    split = [n for n, f in faults.items() if "component" in f]
    other = [n for n in faults if n not in nonmanifold and n not in split]
    parts = []
    if nonmanifold:
        did = {"auto": "--laplacian auto used the robust Laplacian on them",
               "robust": "the robust Laplacian handles them"}.get(
            laplacian, f"their --laplacian {laplacian} operators may be unreliable (use --laplacian auto)")
        parts.append(f"{len(nonmanifold)} of {n_shapes} meshes are non-manifold ({names(nonmanifold)}; e.g. "
                     f"{nonmanifold[0]}: {faults[nonmanifold[0]]}): {did}")
    if split:
        parts.append(f"{len(split)} of {n_shapes} meshes have several connected components ({names(split)}): "
                     "each has one zero eigenvalue per component")
    if other:
        parts.append(f"{len(other)} of {n_shapes} meshes warn ({names(other)}; e.g. {other[0]}: {faults[other[0]]})")
    return (f"{where}: " if where else "") + "; ".join(parts)


def base_basis(mesh: Mesh, option: str = "auto", k: int = 64, *, laplacian="auto", mass="voronoi",
               solver="auto", cache_dir=None) -> Basis:
    """The basis of the base shape for a basis option (LB with ``k`` functions unless ``"hat"``)."""
    _check_option(option)
    ops = laplacian_operators(mesh, method=laplacian, mass=mass)
    if option == "hat":
        return hat_basis(mesh, operators=ops)
    return lb_basis(mesh, k, operators=ops, solver=solver, cache_dir=cache_dir)


def member_map(
    base: Basis,
    mesh: Mesh,
    correspondence=None,
    *,
    option: str = "auto",
    k_target: int | None = None,
    laplacian="auto",
    mass="voronoi",
    solver="auto",
    warm_start=None,
    cache_dir=None,
) -> FunctionalMap:
    """The functional map ``F: L2(M) -> L2(N)`` from the base to one member.

    Computes the member's operators and basis (LB with ``k_target``
    eigenpairs for option ``"lb"``, hat otherwise) and the map of the
    correspondence; arguments as in :func:`member_differences`.
    """
    option = resolve_option(option, "identical" if correspondence is None else "map")
    ops = laplacian_operators(mesh, method=laplacian, mass=mass)
    if option == "lb":
        kt = k_target if k_target is not None else 3 * base.size
        kt = min(kt, mesh.n_vertices - 1)
        target = lb_basis(mesh, kt, operators=ops, solver=solver, warm_start=warm_start, cache_dir=cache_dir)
    else:
        target = hat_basis(mesh, operators=ops)
    return FunctionalMap.from_correspondence(correspondence, base, target)


def member_differences(
    base: Basis,
    mesh: Mesh,
    correspondence=None,
    *,
    option: str = "auto",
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
    option : {"auto", "lb", "lb-hat", "hat"}
        ``"auto"``: ``"lb-hat"`` when ``correspondence`` is ``None``, else ``"lb"``.
    k_target : int, optional
        Basis size on ``N`` for ``option="lb"`` (default ``3 * base.size``).

    Returns
    -------
    (ShapeDifference, ShapeDifference, FunctionalMap)
        ``V_{M,N}``, ``R_{M,N}`` and the functional map ``F: L2(M) -> L2(N)``.
    """
    fmap = member_map(base, mesh, correspondence, option=option, k_target=k_target, laplacian=laplacian,
                      mass=mass, solver=solver, warm_start=warm_start, cache_dir=cache_dir)
    V, R = shape_differences(fmap)
    return V, R, fmap


# -- the in-memory parallel executor ------------------------------------------

_POOL_BASES: dict = {}


def _init_pool_worker() -> None:
    from ._workers import limit_blas_threads

    limit_blas_threads(1)


def _warm_pool_worker() -> int:
    import os

    from . import differences  # noqa: F401

    return os.getpid()


def _pool_member(task: dict) -> dict:
    """One member in a worker: the two Gram matrices ``F^T H^N F`` (small; the parent
    applies ``(H^M)^+``, so no basis travels back)."""
    import pickle

    from .mesh import load_mesh

    t0 = time.perf_counter()
    path = task["base_file"]
    if path not in _POOL_BASES:
        _POOL_BASES.clear()
        with open(path, "rb") as fh:
            _POOL_BASES[path] = pickle.load(fh)
    base = _POOL_BASES[path]
    mesh = task["mesh"]
    if not isinstance(mesh, Mesh):
        mesh = load_mesh(mesh)
    fmap = member_map(base, mesh, task["correspondence"], **task["kw"])
    return {"index": task["index"], "area": gram(fmap, "area"),
            "conformal": gram(fmap, "conformal"), "seconds": time.perf_counter() - t0}


def compute_differences(
    meshes,
    base: int | str = 0,
    *,
    correspondences=None,
    option: str = "auto",
    k: int = 64,
    k_target: int | None = None,
    laplacian="auto",
    mass="voronoi",
    solver="auto",
    cache_dir=None,
    workers: int | None = 1,
    progress: bool = False,
    blas_threads: int | None = 1,
) -> DifferenceSet:
    """Differences from a base shape to every shape of a collection, in memory.

    Parameters
    ----------
    meshes : sequence of Mesh or of mesh file paths
        Paths are read with :func:`~shapediffs.mesh.load_mesh` (by the
        workers when ``workers > 1``); a path's shape name is its file stem.
    base : int or str
        Index or name of the base shape.
    correspondences : sequence, optional
        One entry per mesh as in :func:`member_differences` (``None`` entries
        or ``None`` overall: identical tessellations).
    option : {"auto", "lb", "lb-hat", "hat"}
        ``"auto"``: ``"lb-hat"`` when every correspondence is ``None`` (one
        tessellation), else ``"lb"`` (:func:`resolve_option`); the option used
        is ``params["option"]`` of the result.
    k, k_target, laplacian, mass, solver, cache_dir
        See :func:`base_basis` and :func:`member_differences`.
    workers : int or None
        Local processes for the members (``None``: one per CPU). With more than
        one, the base basis is computed here while the workers start, each
        worker (one BLAS thread) computes a member's operators, basis, map and
        the two Gram matrices ``F^T H^N F``, and this process forms the
        differences: the result equals the serial one to round-off (bit for
        bit on this machine). Nothing is written to disk but a temporary copy
        of the base basis for the workers.
    progress : bool
        Show a progress bar.
    blas_threads : int or None
        BLAS threads for the per-member products in this process (small
        ``k x n`` matrices, where threading gains nothing and spinning threads
        were measured 8-15x slower on a busy 2-core machine); ``None`` leaves
        BLAS alone.

    Returns
    -------
    DifferenceSet
    """
    from ._workers import default_workers
    from .mesh import load_mesh

    items = list(meshes)
    names = [m.name if isinstance(m, Mesh) else Path(m).stem for m in items]
    if len(set(names)) != len(names):
        raise ValueError("shape names must be unique within a collection")
    bi = names.index(base) if isinstance(base, str) else int(base)
    corr = list(correspondences) if correspondences is not None else [None] * len(items)
    if len(corr) != len(items):
        raise ValueError(f"{len(corr)} correspondences for {len(items)} meshes")
    option = resolve_option(option, "identical" if all(c is None for c in corr) else "map")
    n_workers = default_workers() if workers is None else max(1, int(workers))
    kw = dict(option=option, k_target=k_target, laplacian=laplacian, mass=mass, solver=solver, cache_dir=cache_dir)
    seconds = {}
    pool = None
    if n_workers > 1 and len(items) > 2:  # start the workers now: they import while the base is solved
        from ._workers import process_pool

        pool = process_pool(min(n_workers, len(items)), _init_pool_worker, warm=_warm_pool_worker)
    try:
        t0 = time.perf_counter()
        base_mesh = items[bi] if isinstance(items[bi], Mesh) else load_mesh(items[bi])
        B = base_basis(base_mesh, option, k, laplacian=laplacian, mass=mass, solver=solver, cache_dir=cache_dir)
        seconds["base_basis"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        if pool is None:
            area, conf = _members_serial(B, items, corr, kw, progress, blas_threads)
        else:
            area, conf, seconds["members_in_workers"] = _members_pool(pool, B, items, names, corr, kw, progress)
        seconds["differences"] = time.perf_counter() - t0
    finally:
        if pool is not None:
            pool.shutdown(wait=True, cancel_futures=True)
    params = dict(option=option, k=B.size, k_target=k_target, laplacian=laplacian, mass=mass)
    return DifferenceSet(names, names[bi], B, area, conf, seconds, params)


def _members_serial(B, items, corr, kw, progress, blas_threads):
    from threadpoolctl import threadpool_limits

    from .mesh import load_mesh

    area, conf = [], []
    it = range(len(items))
    if progress:
        from tqdm.auto import tqdm

        it = tqdm(it, desc="differences", unit="shape")
    with threadpool_limits(blas_threads) if blas_threads else contextlib.nullcontext():
        for i in it:
            mesh = items[i] if isinstance(items[i], Mesh) else load_mesh(items[i])
            V, R, _ = member_differences(B, mesh, corr[i], **kw)
            area.append(V)
            conf.append(R)
    return area, conf


def _members_pool(pool, B, items, names, corr, kw, progress):
    import pickle
    import tempfile

    from ._workers import drain, submit

    area, conf = [None] * len(items), [None] * len(items)
    cpu = [0.0]
    with tempfile.TemporaryDirectory(prefix="shapediffs-") as tmp:
        base_file = str(Path(tmp) / "base.pickle")
        with open(base_file, "wb") as fh:
            pickle.dump(B, fh, protocol=pickle.HIGHEST_PROTOCOL)
        futs = {submit(pool, _pool_member, dict(index=i, mesh=items[i], correspondence=corr[i], kw=kw,
                                                base_file=base_file)): names[i] for i in range(len(items))}
        bar = None
        if progress:
            from tqdm.auto import tqdm

            bar = tqdm(total=len(items), desc="differences", unit="shape")

        def done(r):
            cpu[0] += r["seconds"]
            i = r["index"]
            area[i] = difference_from_gram(B, "area", r["area"], target=names[i])
            conf[i] = difference_from_gram(B, "conformal", r["conformal"], target=names[i])
            if bar is not None:
                bar.update(1)

        try:
            drain(futs, done, "use fewer workers if memory is short")
        finally:
            if bar is not None:
                bar.close()
    return area, conf, cpu[0]
