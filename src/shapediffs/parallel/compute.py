"""The run of :func:`compute_store`: a collection's differences into a resumable store.

The steps (hashing, the writer lock, the base, the members still to compute)
are described in :mod:`shapediffs.parallel`; the members are computed by
:mod:`.member` on one of the executors of :mod:`.executors`.
"""

from __future__ import annotations

import os
import time
import uuid
import warnings
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

from .._workers import default_workers
from .executors import LocalPool, run_dask, run_local, run_serial
from .member import faults_by_name, forget_base, rewarn

__all__ = ["ComputeReport", "compute_store"]


def _prepare_root(loc, meta_new, overwrite):
    """Open (or create) the root group and check the existing store's identity."""
    from .. import store as st

    existing = st.read_metadata(loc)
    if existing is None and not st.is_url(loc):
        p = Path(loc)
        if p.exists() and (not p.is_dir() or any(p.iterdir())):
            raise st.StoreError(
                f"{loc}: exists and is not a shapediffs store; choose a new --store path "
                "(--overwrite only replaces shapediffs stores)"
            )
    if existing is not None and overwrite:
        st.open_group(loc, mode="w")  # empty the store
        existing = None
    if existing is not None:
        faults = []
        if existing.get("format") != st.FORMAT or existing.get("format_version") != st.FORMAT_VERSION:
            faults.append(
                f"store format {existing.get('format')} v{existing.get('format_version')} "
                f"(this version writes v{st.FORMAT_VERSION})"
            )
        if existing.get("package_version") != meta_new["package_version"]:
            faults.append(
                f"written by shapediffs {existing.get('package_version')}, this is {meta_new['package_version']}"
            )
        old_p = existing.get("parameters", {})
        if old_p.get("basis") != meta_new["parameters"]["basis"]:
            faults.append(f"basis {old_p.get('basis')!r}, asked {meta_new['parameters']['basis']!r}")
        asked = meta_new["parameters"]["kinds"]
        if "kinds" in old_p and old_p["kinds"] != asked:  # stores written before the option hold any kinds
            faults.append(f"kinds {','.join(old_p['kinds'])}, asked {','.join(asked)}")
        if existing.get("limit"):
            faults.append(f"base 'limit' (the limit shape), asked {meta_new['base']!r}")
        elif existing.get("base") != meta_new["base"]:
            faults.append(f"base {existing.get('base')!r}, asked {meta_new['base']!r}")
        if faults:
            raise st.StoreError(
                f"{loc}: this store was made differently ({'; '.join(faults)}); use a new --store, or "
                "--overwrite to discard it"
            )
    root = st.open_group(loc, mode="a")
    return root, existing


def _inputs_of(src, name, hashes) -> dict:
    """The files a member's worker reads, with the SHA-256 they had when the run started."""
    files = [src.mesh_files[src.base], *src.inputs(name)]
    return {str(p): hashes[p] for p in files if p in hashes}


#: collection metadata that must match for a store to be complete for a run
_IDENTITY = (
    "format",
    "format_version",
    "package_version",
    "parameters",
    "base",
    "names",
    "keys",
    "correspondence",
    "one_based",
    "inputs",
)


@dataclass(frozen=True)
class ComputeReport:
    """What one :func:`compute_store` run did.

    Attributes
    ----------
    store : str
        The store's location (normalized).
    base : str
        The base shape's name (``"limit"``: the limit shape of the map network, see ``display``).
    names : list of str
        Every shape of the collection, in the source's order.
    basis : str
        The basis used (``"auto"`` resolved).
    mesh_faults : dict
        Shape name -> the fault its mesh warned about (one
        :class:`~shapediffs.mesh.MeshWarning` summarises them at the end instead of one per mesh).
    base_computed : bool
        Whether the base's basis was computed (else read from the store).
    computed, reused : list of str
        Members computed by this run, and those whose valid entries were kept (source order).
    invalid : dict
        Name -> why its entry was recomputed (missing entries are not listed).
    processes : list of int
        Ids of the processes that computed members.
    seconds : float
        Wall time of the whole run.
    seconds_per_shape : dict
        Name -> seconds its member took, for the members computed.
    quality : dict
        Name -> the ground-truth-free quality of its estimated map
        (:meth:`~shapediffs.matching.quality.MapQuality.to_dict`), for every member whose map was
        estimated, computed in this run or reused from the store (``base="limit"``: every member's
        consistent map to the display member).
    display : str or None
        ``base="limit"``: the member the limit shape's latent functions are drawn on (the store's base
        entry, :mod:`shapediffs.parallel.limit`); else None.
    """

    store: str
    base: str
    names: list[str]
    basis: str
    mesh_faults: dict[str, str] = field(default_factory=dict)
    base_computed: bool = False
    computed: list[str] = field(default_factory=list)
    reused: list[str] = field(default_factory=list)
    invalid: dict[str, str] = field(default_factory=dict)
    processes: list[int] = field(default_factory=list)
    seconds: float = 0.0
    seconds_per_shape: dict[str, float] = field(default_factory=dict)
    quality: dict[str, dict] = field(default_factory=dict)
    display: str | None = None

    def to_dict(self) -> dict:
        """The report as JSON-able data (what ``shapediffs compute --json`` prints)."""
        return asdict(self)


@dataclass(frozen=True)
class _Plan:
    """A run's inputs resolved: the source, options, store location, file hashes and entry keys."""

    src: object  # Source
    opts: object  # DifferenceOptions, basis resolved
    loc: str
    params: dict
    estimate: bool
    run: str
    hashes: dict  # input file -> SHA-256
    keys: dict  # shape name -> store group key
    meta: dict  # the collection's metadata, status "running"
    bkey: str  # the base entry's key
    mkeys: dict  # shape name -> its member entry's key


def _plan(source, store, options, fields) -> _Plan:
    """Resolve the source and options, hash every input file and derive the entries' keys."""
    from .. import store as st
    from .._version import __version__
    from ..collection import DifferenceOptions, check_k_target, resolve_basis
    from ..sources import Source, file_sha256, load_source

    src = source if isinstance(source, Source) else load_source(source)
    opts = DifferenceOptions.of(options, **fields)
    opts = replace(opts, basis=resolve_basis(opts.basis, src.correspondence_kind))
    if opts.basis == "lb" and opts.k_target is not None:
        check_k_target(opts.k, opts.k_target)  # before anything is written
    estimate = src.correspondence_kind == "estimate"
    if estimate and opts.network is not None and len(src.names) < 2:
        raise ValueError(
            f"{src.path}: a map network (--network) needs at least 2 shapes, this source has {len(src.names)}; "
            "add shapes, or leave out --network"
        )
    params = opts.parameters(estimate=estimate)
    src.reset()  # files may have changed since the Source was used
    hashes = {p: file_sha256(p) for p in src.files}
    keys = {n: st.group_key(n) for n in src.names}
    if len(set(keys.values())) != len(keys):  # pragma: no cover - hash collision
        raise st.StoreError("two shape names map to one store group; rename one")
    meta = dict(
        format=st.FORMAT,
        format_version=st.FORMAT_VERSION,
        package_version=__version__,
        parameters=params,
        base=src.base,
        names=list(src.names),
        keys=keys,
        correspondence=src.correspondence_kind,
        one_based=src.one_based,
        source=str(src.path),
        inputs={str(p): h for p, h in hashes.items()},
        updated=st.now(),
        status="running",
    )
    bkey = st.base_key(hashes[src.mesh_files[src.base]], params)
    mkeys = {
        n: st.member_key(
            bkey,
            [hashes[f] for f in src.inputs(n)],
            params,
            correspondence=src.correspondence_kind,
            one_based=src.one_based,
            is_base=(n == src.base),
        )
        for n in src.names
    }
    return _Plan(
        src=src,
        opts=opts,
        loc=st.normalize_location(store),
        params=params,
        estimate=estimate,
        run=uuid.uuid4().hex,
        hashes=hashes,
        keys=keys,
        meta=meta,
        bkey=bkey,
        mkeys=mkeys,
    )


def _up_to_date(plan: _Plan) -> bool:
    """Whether the store already holds a valid entry for every shape (nothing to compute)."""
    from .. import store as st

    old = st.read_metadata(plan.loc)
    if old is None or old.get("status") != "complete" or any(old.get(f) != plan.meta[f] for f in _IDENTITY):
        return False
    try:
        bsum = st.read_entry(plan.loc, "base", plan.bkey)[2]["checksum"]
        for n, mkey in plan.mkeys.items():
            if st.read_entry(plan.loc, f"shapes/{plan.keys[n]}", mkey)[2].get("base_checksum") != bsum:
                return False
    except st.InvalidEntry:
        return False
    return True


def _base_checksum(plan: _Plan) -> tuple[str | None, str | None]:
    """The valid base entry's checksum and ``None``, or ``None`` and why the base must be computed."""
    from .. import store as st

    try:
        return st.read_entry(plan.loc, "base", plan.bkey)[2]["checksum"], None
    except st.InvalidEntry as exc:
        return None, exc.reason


def _compute_base(plan: _Plan, why: str, log, faults: dict) -> str:
    """Compute the base's basis in this process, write its entry and return the entry's checksum.

    The base mesh's :class:`~shapediffs.mesh.MeshWarning` faults are added to ``faults``.
    """
    from .. import store as st
    from ..collection import base_bases
    from ..mesh import MeshWarning

    src, opts, params = plan.src, plan.opts, plan.params
    what = "hat" if opts.basis == "hat" else f"{opts.k} eigenpairs"
    if plan.estimate:
        what += (
            f"; {params['match_k'][0]} LB eigenpairs for matching"
            if opts.basis == "hat"
            else f", {max(opts.k, params['match_k'][0])} solved for matching"
        )
    log(f"base {src.base!r}: computing its basis ({what})" + ("" if why.startswith("missing") else f" [entry {why}]"))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", MeshWarning)
        base_mesh = src.mesh(src.base)
    rewarn([w for w in caught if not issubclass(w.category, MeshWarning)])
    faults.update(faults_by_name(src, caught))
    base_file = src.mesh_files[src.base]
    src.check_unchanged({str(base_file): plan.hashes[base_file]})
    B, ML = base_bases(base_mesh, opts, estimate=plan.estimate)
    arrays, attrs = st.base_entry(B, ML)
    return st.write_entry(plan.loc, "base", arrays, attrs, {"key": plan.bkey})["checksum"]


def _pending_members(plan: _Plan, bsum: str) -> tuple[list[dict], list[str], dict]:
    """The members' tasks still to compute, the names of the valid entries kept, and name -> why
    an existing entry is recomputed."""
    from .. import store as st

    tasks, reused, invalid = [], [], {}
    for n in plan.src.names:
        path = f"shapes/{plan.keys[n]}"
        try:
            rec = st.read_entry(plan.loc, path, plan.mkeys[n])[2]  # verifies the checksum
            # members are tied to the base entry's content: a recomputed base that is not
            # bit-identical (e.g. another eigen-solver run) makes them stale
            why = None if rec.get("base_checksum") == bsum else "computed against another base entry"
        except st.InvalidEntry as exc:
            why = exc.reason
        if why is None:
            reused.append(n)
            continue
        if not why.startswith("missing"):
            invalid[n] = why
        tasks.append(
            dict(
                store=plan.loc,
                path=path,
                name=n,
                key=plan.mkeys[n],
                base_key=plan.bkey,
                base_checksum=bsum,
                options=plan.opts,
                run=plan.run,
                inputs=_inputs_of(plan.src, n, plan.hashes),
            )
        )
    return tasks, reused, invalid


def _attach_network_maps(plan: _Plan, root, tasks: list, log, n_workers: int) -> dict:
    """Estimate the pending members' maps through the collection's map network (every shape takes
    part; built on ``n_workers`` local processes), put each into its task (``map``, ``quality``) and
    return name -> quality; bad maps are refused (:func:`_refuse`), naming the members. Each edge's
    pairwise maps are written to ``network/edges`` as soon as matched, and the valid ones read
    instead of matched (:class:`~.edges.NetworkEdges`): a killed run resumes its network."""
    from ..collection.network import network_maps
    from .edges import NetworkEdges, network_basis_keys

    src = plan.src
    names = list(src.names)
    log(f"map network over {len(names)} shapes: bases, pairwise maps, Consistent ZoomOut")
    meshes = [src.mesh(n) for n in names]
    shas = {n: plan.hashes[src.mesh_files[n]] for n in names}
    bkeys = network_basis_keys(shas, plan.opts.network_basis_size(), plan.opts)
    edges = NetworkEdges(plan.loc, names, bkeys, plan.opts.network)
    net = network_maps(meshes, names.index(src.base), plan.opts, log=log, workers=n_workers, pair_cache=edges)
    log(
        f"map network: {len(net.network.edges)} edges ({edges.read} read from the store, {edges.matched} matched "
        f"in {net.network.seconds['pairwise']:.1f} s; {net.network.seconds['consistent']:.1f} s consistent)"
    )
    quality = {t["name"]: net.quality[t["name"]] for t in tasks if t["name"] in net.quality}
    _refuse(root, plan, quality, network=True)
    for t in tasks:
        if t["name"] in net.maps:
            t["map"], t["quality"] = net.maps[t["name"]], net.quality[t["name"]]
    return quality


def _in_order(d: dict, order: dict) -> dict:
    """``d`` with its keys sorted by ``order`` (name -> position)."""
    return {n: d[n] for n in sorted(d, key=order.get)}


def _stored_quality(plan: _Plan, names) -> dict:
    """Name -> the quality score stored in the valid entries of ``names`` (members with estimated maps)."""
    from .. import store as st

    out = {}
    for n in names:
        attrs = st.read_entry(plan.loc, f"shapes/{plan.keys[n]}", plan.mkeys[n], names=())[1]
        if attrs.get("quality") is not None:
            out[n] = attrs["quality"]
    return out


def _refuse(root, plan: _Plan, quality: dict, *, network: bool) -> None:
    """Stop the run when a map of ``quality`` (name -> score dict) is judged bad, naming the members
    (:func:`~shapediffs.collection.network.refuse_bad_maps`), after recording them in the store's
    metadata (``status`` ``"refused"``, ``refused``: name -> ``score`` and ``network``, whether the map
    came through the map network), so that the commands reading the store name them and the remedy."""
    from .. import store as st
    from ..collection.network import refuse_bad_maps

    bad = {n: dict(score=float(q["score"]), network=network) for n, q in quality.items() if q.get("bad")}
    if bad:
        root.attrs[st.META] = dict(plan.meta, status="refused", updated=st.now(), refused=bad)
    refuse_bad_maps(quality, plan.loc, network=network)


def _pending_line(n_shapes, reused, invalid, n_tasks, where) -> str:
    """``8 shapes: 2 valid in the store, computing 6 on this process (1 invalid: a)``."""
    listed = f"{', '.join(list(invalid)[:3])}{'...' if len(invalid) > 3 else ''}"
    line = f"{n_shapes} shapes: {len(reused)} valid in the store, computing {n_tasks} on {where}"
    return line + (f" ({len(invalid)} invalid: {listed})" if invalid else "")


def _where(scheduler, n_workers, n_tasks) -> str:
    if scheduler:
        return f"Dask scheduler {scheduler}"
    return "this process" if n_workers == 1 or n_tasks <= 1 else f"{min(n_workers, n_tasks)} local processes"


@dataclass
class _Ran:
    """What :func:`_run_tasks` did: the names written (in completion order), name -> seconds, the
    worker process ids, name -> the score of each map estimated in the run, the names refused."""

    computed: list = field(default_factory=list)
    seconds: dict = field(default_factory=dict)
    pids: set = field(default_factory=set)
    quality: dict = field(default_factory=dict)
    refused: list = field(default_factory=list)


def _run_tasks(plan: _Plan, tasks, *, n_workers, scheduler, pool, progress, faults) -> _Ran:
    """Compute the members' tasks on the executor the arguments choose (a progress bar on stderr);
    the members' mesh faults are added to ``faults``."""
    from .._progress import bar as progress_bar

    ran = _Ran()
    if not tasks:
        return ran
    bar = progress_bar(len(tasks), "maps, differences" if plan.estimate else "differences", enabled=progress)

    def done(res):
        (ran.refused if res["refused"] else ran.computed).append(res["name"])
        ran.seconds[res["name"]] = round(res["seconds"], 4)
        ran.pids.add(res["pid"])
        if res["quality"] is not None:
            ran.quality[res["name"]] = res["quality"]
        faults.update(res.get("mesh_faults", {}))
        bar.set_postfix_str(res["name"][-24:], refresh=False)
        bar.update(1)

    try:
        if scheduler:
            run_dask(tasks, plan.src, scheduler, done)
        elif n_workers == 1 or len(tasks) <= 1:
            run_serial(tasks, plan.src, done)
        elif pool is not None:
            pool.run(tasks, done)
        else:
            run_local(tasks, plan.src, min(n_workers, len(tasks)), done)
    finally:
        bar.close()
    return ran


def _limit_report(source, store, options, overwrite, log, base, fields) -> ComputeReport:
    """:func:`compute_store` with ``base="limit"`` (:func:`.limit.limit_store`)."""
    from .limit import LIMIT, limit_store

    if base != LIMIT:
        raise ValueError(
            f"compute_store: base must be None (the source's base) or {LIMIT!r} (the limit shape), got {base!r}; "
            "choose a base shape with load_source(..., base=NAME)"
        )
    r = limit_store(source, store, options=options, overwrite=overwrite, log=log, **fields)
    return ComputeReport(
        store=r["store"],
        base=LIMIT,
        names=r["names"],
        basis="lb",
        computed=r["computed"],
        reused=r["reused"],
        processes=[os.getpid()] if r["computed"] else [],
        seconds=r["seconds"],
        quality=r["quality"],
        display=r["display"],
    )


def compute_store(
    source,
    store,
    *,
    options=None,
    workers: int | None = None,
    scheduler: str | None = None,
    progress: bool = True,
    overwrite: bool = False,
    log=None,
    base: str | None = None,
    **fields,
) -> ComputeReport:
    """Compute a collection's differences into a store, resuming a previous run.

    Parameters
    ----------
    source : Source or path
        A :class:`~shapediffs.sources.Source` or a folder / manifest for
        :func:`~shapediffs.sources.load_source`.
    store : path or URL
        The Zarr store (created if missing).
    options : DifferenceOptions, optional
        Basis, sizes, Laplacian, solver and eigenpair cache
        (:class:`~shapediffs.collection.DifferenceOptions`; default its defaults;
        basis ``"auto"`` is resolved by the source's correspondence kind).
    **fields
        Fields of :class:`~shapediffs.collection.DifferenceOptions` replacing
        those of ``options`` (``basis="lb", k=30, cache_dir=...``).
    workers : int, optional
        Local processes (default ``os.cpu_count()``; 1: this process); a map network
        (``options.network``) is built on as many.
    scheduler : str, optional
        Address of a Dask scheduler (``tcp://host:port``): run there instead.
    progress : bool
        Progress bar on stderr.
    overwrite : bool
        Discard an existing store of other parameters or version.
    log : callable, optional
        Called with one-line messages (the CLI prints them unless ``--quiet``).
    base : {None, "limit"}
        None: the source's base (choose another with ``load_source(..., base=NAME)``); ``"limit"``: the
        differences of every shape to the limit shape of the collection's map network, in this process
        (``workers`` and ``scheduler`` do not apply; :mod:`shapediffs.parallel.limit`).

    Returns
    -------
    ComputeReport
        What was computed, reused and recomputed, by which processes, in how long.
    """
    from .. import store as st
    from ..collection import mesh_warning_summary
    from ..mesh import MeshWarning

    log = log or (lambda msg: None)
    if base is not None:
        return _limit_report(source, store, options, overwrite, log, base, fields)
    t_start = time.perf_counter()
    plan = _plan(source, store, options, fields)
    src = plan.src
    report = ComputeReport(store=plan.loc, base=src.base, names=list(src.names), basis=plan.opts.basis)
    if not overwrite and _up_to_date(plan):  # a complete store is only read (so a read-only one works too)
        log(f"{len(src.names)} shapes: all valid in the store, nothing to do")
        seconds = round(time.perf_counter() - t_start, 3)
        return replace(report, reused=list(src.names), quality=_stored_quality(plan, src.names), seconds=seconds)
    from .._lock import writer_lock

    lock = writer_lock(plan.loc, log)
    faults = {}  # shape name -> its mesh's fault (MeshWarning), summarised once at the end
    pool = None
    try:
        root, _ = _prepare_root(plan.loc, plan.meta, overwrite)
        root.attrs[st.META] = plan.meta
        n_workers = default_workers() if workers is None else max(1, int(workers))
        bsum, why = _base_checksum(plan)
        if why is not None and not scheduler and n_workers > 1 and len(src.names) > 2:
            # a new or invalidated base: its members will almost surely be computed too, so
            # start the workers now, to import while this process solves the base
            pool = LocalPool(src, min(n_workers, len(src.names)))
        if why is not None:
            bsum = _compute_base(plan, why, log, faults)
        forget_base()
        tasks, reused, invalid = _pending_members(plan, bsum)
        quality = {}
        if tasks and plan.estimate and plan.opts.network is not None:
            quality = _attach_network_maps(plan, root, tasks, log, 1 if scheduler else n_workers)
        log(_pending_line(len(src.names), reused, invalid, len(tasks), _where(scheduler, n_workers, len(tasks))))
        ran = _run_tasks(
            plan, tasks, n_workers=n_workers, scheduler=scheduler, pool=pool, progress=progress, faults=faults
        )
        order = {n: i for i, n in enumerate(src.names)}
        computed = sorted(ran.computed, key=order.get)
        quality = _in_order({**_stored_quality(plan, reused), **quality, **ran.quality}, order)
        faults = {n: faults[n] for n in sorted(faults, key=order.get)}
        if faults:
            warnings.warn(
                mesh_warning_summary(faults, len(src.names), plan.opts.laplacian, where=str(src.path)),
                MeshWarning,
                stacklevel=2,
            )
        if ran.refused:  # the others are written; a rerun resumes with these
            _refuse(root, plan, {n: quality[n] for n in sorted(ran.refused, key=order.get)}, network=False)
        last_run = dict(computed=len(computed), reused=len(reused), base_computed=why is not None)
        root.attrs[st.META] = dict(plan.meta, status="complete", updated=st.now(), last_run=last_run)
        return replace(
            report,
            mesh_faults=faults,
            base_computed=why is not None,
            computed=computed,
            reused=reused,
            invalid=invalid,
            processes=sorted(ran.pids),
            seconds=round(time.perf_counter() - t_start, 3),
            seconds_per_shape=ran.seconds,
            quality=quality,
        )
    finally:
        if pool is not None:
            pool.close()
        lock.close()
