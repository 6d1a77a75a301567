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
    ``"lb"`` otherwise (p2p, template, fuzzy maps, estimated maps): a hat basis
    on the members carries every error of such a map into the difference,
    while a member's own LB basis smooths it (:func:`resolve_option`).
"""

from __future__ import annotations

import contextlib
import time
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from .bases import Basis, hat_basis, lb_basis
from .differences import difference_from_gram, gram, shape_differences
from .maps import FunctionalMap
from .mesh import Mesh
from .operators import laplacian_operators

__all__ = [
    "BASIS_OPTIONS",
    "DifferenceOptions",
    "DifferenceSet",
    "base_basis",
    "check_k_target",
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


def check_k_target(k: int, k_target: int) -> None:
    """Option ``lb``: refuse member bases smaller than the base's (rank-deficient differences)."""
    if int(k_target) < int(k):
        raise ValueError(
            f"k_target={k_target} is smaller than k={k}: with option 'lb' every member needs at least as many "
            "eigenfunctions as the base, else its functional map has rank < k and the differences are "
            "rank-deficient; use k_target >= k (default 3 k; --k-target on the command line)"
        )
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


@dataclass(frozen=True)
class DifferenceOptions:
    """How a collection's differences are computed: one object from the entry
    points (:func:`compute_differences`, :func:`shapediffs.parallel.compute_store`,
    the CLI) to every member task, local or remote.

    Attributes
    ----------
    option : {"auto", "lb", "lb-hat", "hat"}
        Basis option of Section 5 (see the module docstring); ``"auto"`` is
        resolved per collection by :func:`resolve_option`.
    k : int
        Eigenfunctions on the base (LB options).
    k_target : int, optional
        Eigenfunctions on the members for option ``"lb"`` (default ``3 k``,
        capped at a member's vertex count minus one).
    laplacian : str
        Operator method of :func:`~shapediffs.operators.laplacian_operators`
        (``"auto"``, ``"cotan"``, ``"robust"``).
    mass : {"voronoi", "barycentric"}
    solver : str
        Eigen-solver method (:func:`shapediffs.eigensolve.eigs_laplacian`).
    cache_dir : str, optional
        Eigenpair cache of :func:`~shapediffs.bases.lb_basis` (kept absolute,
        so that workers in other directories find it).
    matching : MatchOptions, optional
        Options of :func:`shapediffs.matching.match` for the members whose map
        is estimated (:class:`Estimate`); default ``MatchOptions()``.
    """

    option: str = "auto"
    k: int = 64
    k_target: int | None = None
    laplacian: str = "auto"
    mass: str = "voronoi"
    solver: str = "auto"
    cache_dir: str | None = None
    matching: object = None

    def __post_init__(self):
        _check_option(self.option)
        if int(self.k) <= 0:
            raise ValueError(f"k must be positive, got {self.k}")
        object.__setattr__(self, "k", int(self.k))
        if self.k_target is not None:
            if int(self.k_target) <= 0:
                raise ValueError(f"k_target must be positive, got {self.k_target}")
            object.__setattr__(self, "k_target", int(self.k_target))
        if self.cache_dir is not None:
            object.__setattr__(self, "cache_dir", str(Path(self.cache_dir).absolute()))

    @classmethod
    def of(cls, options: DifferenceOptions | None = None, **fields) -> DifferenceOptions:
        """``options`` (default: the defaults) with ``fields`` replaced; unknown names raise ``TypeError``."""
        base = cls() if options is None else options
        if not isinstance(base, cls):
            raise TypeError(f"options must be a {cls.__name__}, got {type(base).__name__}")
        return replace(base, **fields) if fields else base

    def member_k(self, base_size: int, n_vertices: int) -> int:
        """Eigenfunctions on a member of ``n_vertices`` vertices for option ``"lb"``:
        ``k_target`` (default three times the base basis size), below ``n_vertices``."""
        kt = self.k_target if self.k_target is not None else 3 * base_size
        check_k_target(base_size, kt)
        if n_vertices - 1 < base_size:
            raise ValueError(f"a member has {n_vertices} vertices: at most {n_vertices - 1} eigenfunctions, fewer than "
                             f"the base's k={base_size}, so its differences would be rank-deficient; use a smaller k "
                             "or option lb-hat")
        return min(kt, n_vertices - 1)

    def parameters(self, *, estimate: bool = False) -> dict:
        """The options that define the results, as JSON (store metadata and keys); with
        ``estimate``, also the matching options (``matching``) and the LB sizes
        they need (``match_k``: source, target)."""
        p = dict(option=self.option, k=None if self.option == "hat" else self.k,
                 k_target=None if self.option != "lb" else (self.k_target if self.k_target is not None
                                                            else 3 * self.k),
                 laplacian=self.laplacian, mass=self.mass, solver=self.solver)
        if estimate:
            import json
            from dataclasses import asdict

            from .matching.pipeline import MatchOptions

            m = MatchOptions() if self.matching is None else self.matching
            p["matching"] = json.loads(json.dumps(asdict(m), sort_keys=True, default=str))
            p["match_k"] = [int(x) for x in match_sizes(m)]
        return p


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
    maps : dict
        Name -> estimated map ``T: name -> base`` (``(n_name,)`` int array) of
        the shapes whose correspondence was an :class:`Estimate` (and the base,
        the identity); empty when every map was given.
    """

    names: list
    base: str
    basis: Basis
    area: list
    conformal: list
    seconds: dict = field(default_factory=dict)
    params: dict = field(default_factory=dict)
    maps: dict = field(default_factory=dict)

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


@dataclass(frozen=True, eq=False)
class Estimate:
    """A member's correspondence to the base that is estimated, not given:
    :func:`shapediffs.matching.match` from the base ``M`` (source) to the
    member ``N`` (target), with the LB bases the differences use.

    Attributes
    ----------
    landmarks : (L, 2) int array, optional
        Known pairs: column 0 a vertex of the base, column 1 the vertex of the
        member matching it (0-based).
    """

    landmarks: np.ndarray | None = None


def base_bases(mesh: Mesh, options: DifferenceOptions | None = None, *, estimate: bool = False, **fields):
    """The base's basis for the differences and, when maps are estimated, its LB basis for matching.

    With ``estimate`` the base's eigenproblem is solved once with
    ``max(k, k_source)`` eigenpairs (``k_source``: what the matching options
    need, :func:`match_sizes`): the differences use its first ``k`` (option
    ``"hat"``: the hat basis), matching all of them.

    Returns
    -------
    (Basis, LBBasis or None)
    """
    o = DifferenceOptions.of(options, **fields)
    ops = laplacian_operators(mesh, laplacian=o.laplacian, mass=o.mass)
    if not estimate:
        B = hat_basis(mesh, operators=ops) if o.option == "hat" else lb_basis(
            mesh, o.k, operators=ops, solver=o.solver, cache_dir=o.cache_dir)
        return B, None
    ks = _check_match_size(mesh, match_sizes(o.matching)[0])
    kk = ks if o.option == "hat" else max(o.k, ks)
    L = lb_basis(mesh, min(kk, mesh.n_vertices - 1), operators=ops, solver=o.solver, cache_dir=o.cache_dir)
    if o.option == "hat":
        return hat_basis(mesh, operators=ops), L
    return (L if L.size == o.k else L.truncate(o.k)), L


def base_basis(mesh: Mesh, options: DifferenceOptions | None = None, **fields) -> Basis:
    """The basis of the base shape for the options (``fields``: as in :meth:`DifferenceOptions.of`)."""
    return base_bases(mesh, options, **fields)[0]


def match_sizes(matching) -> tuple:
    """``(k_source, k_target)``: the LB basis sizes that :func:`shapediffs.matching.match`
    needs with these :class:`~shapediffs.matching.MatchOptions` (``None``: the defaults)."""
    from .matching.pipeline import MatchOptions

    o = MatchOptions() if matching is None else matching
    return o.basis_sizes()


def _check_match_size(mesh: Mesh, k: int) -> int:
    if k >= mesh.n_vertices:
        raise ValueError(f"mesh {mesh.name!r} has {mesh.n_vertices} vertices, too few for the {k} eigenfunctions "
                         "map estimation needs; lower MatchOptions.k_final / descriptor_k")
    return k


@dataclass(frozen=True, eq=False)
class MemberResult:
    """One member's differences and the correspondence they were computed from.

    Attributes
    ----------
    area, conformal : ShapeDifference
        ``V_{M,N}`` and ``R_{M,N}``.
    fmap : FunctionalMap
        ``F: L2(M) -> L2(N)``.
    correspondence : None, (n_N,) int array or sparse matrix
        As given, or for an :class:`Estimate` the estimated ``T: N -> M``.
    match_seconds : dict
        Per-stage time of the estimation (empty when the map was given).
    """

    area: object
    conformal: object
    fmap: FunctionalMap
    correspondence: object
    match_seconds: dict


def member_result(base: Basis, mesh: Mesh, correspondence=None, options: DifferenceOptions | None = None, *,
                  match_basis=None, **fields) -> MemberResult:
    """A member's differences, its map estimated first when ``correspondence`` is an :class:`Estimate`.

    Parameters
    ----------
    base : Basis
        The base's basis for the differences (:func:`base_bases`).
    mesh : Mesh
        The member ``N``.
    correspondence : None, (n_N,) int array, (n_N, n_M) sparse matrix or Estimate
        As in :func:`member_differences`; an :class:`Estimate` is replaced by
        ``T = match(M, N).p2p``, computed with the member's LB basis (solved
        once: for option ``"lb"`` it also gives the member's basis of the
        differences, ``max(k_target, k_target of matching)`` eigenpairs).
    options : DifferenceOptions, optional
    match_basis : LBBasis, optional
        The base's LB basis for matching (:func:`base_bases`); needed for an
        :class:`Estimate`.
    """
    fmap, corr, seconds = _member_map(base, mesh, correspondence, DifferenceOptions.of(options, **fields),
                                      match_basis)
    V, R = shape_differences(fmap)
    return MemberResult(V, R, fmap, corr, seconds)


def _member_map(base, mesh, correspondence, o, match_basis):
    """``(F, correspondence, match seconds)`` of one member (see :func:`member_result`)."""
    if o.option == "auto":
        o = replace(o, option=resolve_option("auto", "identical" if correspondence is None else "map"))
    ops = laplacian_operators(mesh, laplacian=o.laplacian, mass=o.mass)
    try:
        kt = o.member_k(base.size, mesh.n_vertices) if o.option == "lb" else None
    except ValueError as exc:
        raise ValueError(f"mesh {mesh.name!r}: {exc}") from None
    target = None
    seconds = {}
    if isinstance(correspondence, Estimate):
        from .matching.pipeline import match

        if match_basis is None:
            raise ValueError("estimating a member's map needs the base's LB basis for matching (match_basis=)")
        km = _check_match_size(mesh, match_sizes(o.matching)[1])
        L = lb_basis(mesh, min(max(km, kt or 0), mesh.n_vertices - 1), operators=ops, solver=o.solver,
                     cache_dir=o.cache_dir)
        res = match(match_basis.mesh, mesh, options=o.matching, landmarks=correspondence.landmarks,
                    source_basis=match_basis, target_basis=L)
        correspondence, seconds = np.asarray(res.p2p, dtype=np.int64), dict(res.seconds)
        if kt is not None:
            target = L if L.size == kt else L.truncate(kt)
    if target is None:
        target = lb_basis(mesh, kt, operators=ops, solver=o.solver, cache_dir=o.cache_dir) if kt is not None \
            else hat_basis(mesh, operators=ops)
    return FunctionalMap.from_correspondence(correspondence, base, target), correspondence, seconds


def member_differences(base: Basis, mesh: Mesh, correspondence=None, options: DifferenceOptions | None = None,
                       **fields):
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
    options : DifferenceOptions, optional
        Default :class:`DifferenceOptions()`; ``fields`` replace some of its
        fields (e.g. ``option="lb", k_target=90``).

    Returns
    -------
    (ShapeDifference, ShapeDifference, FunctionalMap)
        ``V_{M,N}``, ``R_{M,N}`` and the functional map ``F: L2(M) -> L2(N)``.
    """
    r = member_result(base, mesh, correspondence, DifferenceOptions.of(options, **fields))
    return r.area, r.conformal, r.fmap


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
    base, match_basis = _POOL_BASES[path]
    mesh = task["mesh"]
    if not isinstance(mesh, Mesh):
        mesh = load_mesh(mesh)
    fmap, corr, _ = _member_map(base, mesh, task["correspondence"], task["options"], match_basis)
    return {"index": task["index"], "area": gram(fmap, "area"), "conformal": gram(fmap, "conformal"),
            "estimated": corr if isinstance(task["correspondence"], Estimate) else None,
            "seconds": time.perf_counter() - t0}


def compute_differences(
    meshes,
    base: int | str = 0,
    *,
    correspondences=None,
    options: DifferenceOptions | None = None,
    workers: int | None = 1,
    progress: bool = False,
    blas_threads: int | None = 1,
    **fields,
) -> DifferenceSet:
    """Differences from a base shape to every shape of a collection, in memory.

    Parameters
    ----------
    meshes : sequence of Mesh or of mesh file paths
        Paths are read with :func:`~shapediffs.mesh.load_mesh` (by the
        workers when ``workers > 1``); a path's shape name is its file stem.
    base : int or str
        Index or name of the base shape.
    correspondences : sequence or "estimate", optional
        One entry per mesh as in :func:`member_result` (``None`` entries or
        ``None`` overall: identical tessellations; :class:`Estimate` entries,
        or ``"estimate"`` for all: maps estimated by
        :func:`shapediffs.matching.match`, kept in ``DifferenceSet.maps``).
    options : DifferenceOptions, optional
        Basis option, sizes, Laplacian and solver (default
        :class:`DifferenceOptions()`); option ``"auto"`` becomes ``"lb-hat"``
        when every correspondence is ``None`` (one tessellation), else ``"lb"``
        (:func:`resolve_option`); the option used is ``params["option"]``.
    **fields
        Fields of :class:`DifferenceOptions` replacing those of ``options``
        (``option="lb-hat", k=30``, ...).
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

    opts = DifferenceOptions.of(options, **fields)
    if opts.option == "lb" and opts.k_target is not None:
        check_k_target(opts.k, opts.k_target)  # before any work
    items = list(meshes)
    names = [m.name if isinstance(m, Mesh) else Path(m).stem for m in items]
    if len(set(names)) != len(names):
        raise ValueError("shape names must be unique within a collection")
    bi = names.index(base) if isinstance(base, str) else int(base)
    if isinstance(correspondences, str):
        if correspondences != "estimate":
            raise ValueError(f"correspondences={correspondences!r}: give a sequence, None or 'estimate'")
        correspondences = [Estimate()] * len(items)
    corr = list(correspondences) if correspondences is not None else [None] * len(items)
    if len(corr) != len(items):
        raise ValueError(f"{len(corr)} correspondences for {len(items)} meshes")
    if isinstance(corr[bi], Estimate):
        corr[bi] = None  # the base's map to itself is the identity
    estimate = any(isinstance(c, Estimate) for c in corr)
    opts = replace(opts, option=resolve_option(opts.option, "identical" if all(c is None for c in corr) else "map"))
    n_workers = default_workers() if workers is None else max(1, int(workers))
    seconds = {}
    pool = None
    if n_workers > 1 and len(items) > 2:  # start the workers now: they import while the base is solved
        from ._workers import process_pool

        pool = process_pool(min(n_workers, len(items)), _init_pool_worker, warm=_warm_pool_worker)
    try:
        t0 = time.perf_counter()
        base_mesh = items[bi] if isinstance(items[bi], Mesh) else load_mesh(items[bi])
        B, ML = base_bases(base_mesh, opts, estimate=estimate)
        seconds["base_basis"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        if pool is None:
            area, conf, maps = _members_serial((B, ML), items, corr, opts, progress, blas_threads)
        else:
            area, conf, maps, seconds["members_in_workers"] = _members_pool(pool, (B, ML), items, names, corr, opts,
                                                                            progress)
        seconds["differences"] = time.perf_counter() - t0
    finally:
        if pool is not None:
            pool.shutdown(wait=True, cancel_futures=True)
    params = dict(option=opts.option, k=B.size, k_target=opts.k_target, laplacian=opts.laplacian, mass=opts.mass)
    if estimate:
        maps[bi] = np.arange(B.n_vertices, dtype=np.int64)
    return DifferenceSet(names, names[bi], B, area, conf, seconds, params, {names[i]: maps[i] for i in sorted(maps)})


def _members_serial(bases, items, corr, opts, progress, blas_threads):
    from threadpoolctl import threadpool_limits

    from .mesh import load_mesh

    B, ML = bases
    area, conf, maps = [], [], {}
    it = range(len(items))
    if progress:
        from tqdm.auto import tqdm

        it = tqdm(it, desc="differences", unit="shape")
    with threadpool_limits(blas_threads) if blas_threads else contextlib.nullcontext():
        for i in it:
            mesh = items[i] if isinstance(items[i], Mesh) else load_mesh(items[i])
            r = member_result(B, mesh, corr[i], opts, match_basis=ML)
            area.append(r.area)
            conf.append(r.conformal)
            if isinstance(corr[i], Estimate):
                maps[i] = r.correspondence
    return area, conf, maps


def _members_pool(pool, bases, items, names, corr, opts, progress):
    import pickle
    import tempfile

    from ._workers import drain, submit

    B = bases[0]
    area, conf, maps = [None] * len(items), [None] * len(items), {}
    cpu = [0.0]
    with tempfile.TemporaryDirectory(prefix="shapediffs-") as tmp:
        base_file = str(Path(tmp) / "base.pickle")
        with open(base_file, "wb") as fh:
            pickle.dump(bases, fh, protocol=pickle.HIGHEST_PROTOCOL)
        futs = {submit(pool, _pool_member, dict(index=i, mesh=items[i], correspondence=corr[i], options=opts,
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
            if r["estimated"] is not None:
                maps[i] = r["estimated"]
            if bar is not None:
                bar.update(1)

        try:
            drain(futs, done, "use fewer workers if memory is short")
        finally:
            if bar is not None:
                bar.close()
    return area, conf, maps, cpu[0]
