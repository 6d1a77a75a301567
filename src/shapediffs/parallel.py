"""Computing a collection into a store: serially, on local cores, or with Dask.

:func:`compute_store` is what ``shapediffs compute`` runs:

1. hash every input file (sha256); if the store already holds a valid entry
   for every shape, stop there ("nothing to do": nothing is written, no lock
   taken); else take the store's writer lock (:mod:`shapediffs._lock`: a
   second writer is refused) and open / create the store, refusing one
   written by another package version, basis option or base;
2. compute the base basis once, in this process (all BLAS threads), and
   write it to the store unless a valid entry with the same key is there;
3. find the members without a valid entry (missing, incomplete, stale or
   failing their checksum) and compute only those, each task reading the
   base basis from the store, computing the member's operators, functional
   map and differences and writing its entry (completion record last).

Executors
---------
* ``workers=1``: in this process.
* ``workers=N`` (default ``os.cpu_count()``): a :class:`concurrent.futures.ProcessPoolExecutor`
  with the ``spawn`` start method; every worker pins its BLAS / OpenMP
  libraries to one thread (:func:`threadpoolctl.threadpool_limits`), since N
  processes each running N BLAS threads on N cores are many times slower.
* ``scheduler="tcp://host:port"`` (or the ``DASK_SCHEDULER_ADDRESS``
  environment variable on the command line): tasks go to a
  :mod:`dask.distributed` cluster; workers write straight into the store,
  so its location must be reachable from every worker (a shared file
  system or an fsspec URL) and so must the input files.

A progress bar (tqdm, on stderr) shows shapes done / total and the time left.

Local workers end with this process, even when it is killed with SIGKILL
(:func:`shapediffs._workers.process_pool`); on Ctrl-C (and SIGTERM under
:func:`sigterm_as_interrupt`, as ``shapediffs compute`` runs) they are stopped at
once.  Each worker checks that the files it read are the ones hashed in step 1.
"""

from __future__ import annotations

import contextlib
import logging
import os
import sys
import time
import uuid
import warnings
from dataclasses import replace
from pathlib import Path

from ._workers import (
    BLAS_ENV,
    default_workers,
    drain,
    limit_blas_threads,
    note_shape,
    process_pool,
    sigterm_as_interrupt,
    submit,
)

__all__ = [
    "compute_store",
    "compute_member",
    "default_workers",
    "limit_blas_threads",
    "sigterm_as_interrupt",
    "BLAS_ENV",
]

# ---------------------------------------------------------------------------
# worker side
# ---------------------------------------------------------------------------

_WORKER_SOURCE: list = []
_BASES: dict = {}
_SOURCES: dict = {}


def _base_bases(location, bkey, bsum):
    """The base's basis and its LB basis for matching (or ``None``), read once per process."""
    from .store import StoreError, basis_from, match_basis_from, read_entry

    key = (location, bkey, bsum)
    if key not in _BASES:
        arrays, attrs, rec = read_entry(location, "base", bkey)
        if rec["checksum"] != bsum:
            raise StoreError(
                f"{location}: the base entry changed during the run (another run on this store?); re-run the command"
            )
        _BASES.clear()
        _BASES[key] = (basis_from(arrays, attrs), match_basis_from(arrays, attrs))
    return _BASES[key]


def _source(src, run):
    if run not in _SOURCES:  # one Source per process and run: its base mesh stays loaded
        _SOURCES.clear()
        _SOURCES[run] = src
    return _SOURCES[run]


def _init_local_worker(source) -> None:
    """Initializer of the local worker processes: one BLAS thread, the Source shipped once."""
    limit_blas_threads(1)
    _WORKER_SOURCE.append(source)


def compute_member(task: dict, source=None) -> dict:
    """Compute one member and write its entry; the unit of work of every executor.

    ``task``: ``store`` (location), ``path`` (group), ``name``, ``key``,
    ``base_key``, ``base_checksum``, ``options`` (the
    :class:`~shapediffs.collection.DifferenceOptions`), ``run`` (a token of the run:
    meshes are cached per process within one run only).  ``source`` is the
    :class:`~shapediffs.sources.Source` (default: the one the worker process
    was started with).
    """
    from .collection import Estimate, member_result
    from .mesh import MeshWarning
    from .store import member_entry, write_entry

    t0 = time.perf_counter()
    opts = task["options"]
    name = task["name"]
    src = _source(source if source is not None else _WORKER_SOURCE[-1], task["run"])
    basis, match_basis = _base_bases(task["store"], task["base_key"], task["base_checksum"])
    with warnings.catch_warnings(record=True) as caught:  # summarised once per collection by compute_store
        warnings.simplefilter("always", MeshWarning)
        mesh = src.mesh(name)
        corr = src.correspondence(name)
    _rewarn([w for w in caught if not issubclass(w.category, MeshWarning)])
    faults = _faults_by_name(src, caught)
    src.check_unchanged(task["inputs"])  # the entry's key hashes exactly the bytes just parsed
    r = member_result(basis, mesh, corr, opts, match_basis=match_basis)
    arrays, attrs = member_entry(
        name,
        mesh,
        r.area,
        r.conformal,
        r.fmap,
        r.correspondence,
        option=opts.option,
        estimated=r.match_seconds if isinstance(corr, Estimate) else None,
    )
    write_entry(
        task["store"],
        task["path"],
        arrays,
        attrs,
        {"key": task["key"], "base_key": task["base_key"], "base_checksum": task["base_checksum"]},
    )
    return {"name": name, "seconds": time.perf_counter() - t0, "pid": os.getpid(), "mesh_faults": faults}


def _faults_by_name(src, caught) -> dict:
    """Shape name -> fault of the MeshWarnings in ``caught`` (their messages start with the mesh file)."""
    from .collection import mesh_fault
    from .mesh import MeshWarning

    by_file = {str(p): n for n, p in src.mesh_files.items()}
    return {
        by_file.get(str(w.message).partition(": ")[0], str(w.message).partition(": ")[0]): mesh_fault(str(w.message))
        for w in caught
        if issubclass(w.category, MeshWarning)
    }


def _rewarn(caught) -> None:
    for w in caught:
        warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)


def _compute_member_one_thread(task: dict, source=None) -> dict:
    """:func:`compute_member` with BLAS pinned to one thread (Dask tasks)."""
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1):
        return compute_member(task, source)


# ---------------------------------------------------------------------------
# executors
# ---------------------------------------------------------------------------


_RESUME = "; shapes already in the store are kept: fix the cause and re-run the same command to resume"


def _note(exc, name):
    return note_shape(exc, name, _RESUME)


def _run_serial(tasks, source, done):
    # one BLAS thread for the members, as in the workers: their products are small
    # (k x n by n x k), and a second spinning thread made them several times slower
    # on a busy 2-core machine (the store's serial run took twice the in-memory one)
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1, user_api="blas"):
        for t in tasks:
            try:
                res = compute_member(t, source)
            except Exception as exc:
                raise _note(exc, t["name"])  # noqa: B904 - the caught exception itself, with a note
            done(res)


def _warm_worker() -> int:
    """A no-op task that makes a fresh worker import what members need."""
    from . import collection, store  # noqa: F401

    return os.getpid()


class _LocalPool:
    """Local worker processes (spawned, one BLAS thread each, the Source shipped once).

    Created before the base basis is computed, so that the workers start and
    import while the parent solves the base's eigenproblem; ``warm`` submits one
    no-op per worker to make them start now (a ProcessPoolExecutor otherwise
    starts them at the first real task).
    """

    def __init__(self, source, workers: int, warm: bool = True):
        self.ex = process_pool(workers, _init_local_worker, (source,), warm=_warm_worker if warm else None)

    def run(self, tasks, done):
        drain(
            {submit(self.ex, compute_member, t): t["name"] for t in tasks},
            done,
            "shapes already written are kept: re-run the same command to resume (with fewer --workers if "
            "memory is short)",
            note=_RESUME,
        )

    def close(self):
        self.ex.shutdown(wait=True, cancel_futures=True)


def _run_local(tasks, source, workers, done):
    pool = _LocalPool(source, workers, warm=False)
    try:
        pool.run(tasks, done)
    finally:
        pool.close()


def _run_dask(tasks, source, address, done):
    from distributed import Client, as_completed

    try:
        client = Client(address, set_as_default=False)
    except (OSError, TimeoutError) as exc:
        raise RuntimeError(
            f"cannot reach the Dask scheduler {address} ({exc}); start it, or run on local processes "
            "(--workers N, without --scheduler and DASK_SCHEDULER_ADDRESS)"
        ) from None
    n_done = 0
    # the client logs its failed reconnections with tracebacks; the loss is reported below in one line
    quiet = logging.getLogger("distributed.client")
    level = quiet.level
    quiet.setLevel(logging.CRITICAL)
    with contextlib.ExitStack() as stack, client:
        stack.callback(quiet.setLevel, level)
        src = client.scatter(source, broadcast=True, hash=False)  # shipped once per worker
        futs = client.map(
            _compute_member_one_thread,
            tasks,
            source=src,
            pure=False,
            key=[f"shapediffs-member-{t['key'][:16]}-{i}" for i, t in enumerate(tasks)],
        )
        names = {f.key: t["name"] for f, t in zip(futs, tasks, strict=False)}
        try:
            for f in as_completed(futs, loop=client.loop):
                try:
                    res = f.result()
                except Exception as exc:
                    if _scheduler_gone(client, exc):
                        raise _scheduler_lost(address, n_done, len(tasks)) from None
                    raise _note(exc, names.get(f.key, "?"))  # noqa: B904 - the caught exception itself, with a note
                n_done += 1
                done(res)
        except BaseException:
            with contextlib.suppress(Exception):
                client.cancel(futs)
            raise


def _scheduler_gone(client, exc) -> bool:
    """Whether a future failed because the scheduler went away, not because of its task.

    A lost scheduler cancels the futures (or closes the connection) a moment before the
    client leaves the ``"running"`` state, so a cancelled future waits up to 5 s for it.
    """
    import asyncio
    import concurrent.futures

    from distributed.comm.core import CommClosedError

    if client.status != "running":
        return True
    if not isinstance(exc, (concurrent.futures.CancelledError, asyncio.CancelledError, CommClosedError)):
        return False
    deadline = time.monotonic() + 5.0
    while client.status == "running" and time.monotonic() < deadline:
        time.sleep(0.05)
    return client.status != "running" or isinstance(exc, CommClosedError)


def _scheduler_lost(address, n_done, n_tasks) -> RuntimeError:
    return RuntimeError(
        f"lost the connection to the Dask scheduler {address} ({n_done} of {n_tasks} shapes were reported done); "
        "the store is resumable: shapes already written are kept, so start the scheduler again and re-run the "
        "same command to resume, or re-run it on local processes (--workers N, without --scheduler and "
        "DASK_SCHEDULER_ADDRESS)"
    )


# ---------------------------------------------------------------------------
# the run
# ---------------------------------------------------------------------------


def _prepare_root(loc, meta_new, overwrite):
    """Open (or create) the root group and check the existing store's identity."""
    from . import store as st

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
        if old_p.get("option") != meta_new["parameters"]["option"]:
            faults.append(f"basis option {old_p.get('option')!r}, asked {meta_new['parameters']['option']!r}")
        if existing.get("base") != meta_new["base"]:
            faults.append(f"base {existing.get('base')!r}, asked {meta_new['base']!r}")
        if faults:
            raise st.StoreError(
                f"{loc}: this store was made differently ({'; '.join(faults)}); use a new --store, or "
                "--overwrite to discard it"
            )
    root = st.open_group(loc, mode="a")
    return root, existing


def _writer_lock(loc, log) -> contextlib.ExitStack:
    """Hold the writer lock of a local store (see :mod:`shapediffs._lock`) until ``.close()``."""
    from . import store as st
    from ._lock import store_lock

    stack = contextlib.ExitStack()
    if not st.is_url(loc):
        try:
            stack.enter_context(store_lock(loc, log))
        except PermissionError as exc:
            raise st.StoreError(
                f"{loc}: cannot write here ({exc.strerror}: {exc.filename}); the store or its "
                "folder is read-only: make it writable or choose another --store"
            ) from None
    return stack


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


def _up_to_date(loc, meta, bkey, mkeys) -> dict | None:
    """The run's report if the store already holds a valid entry for every shape (nothing
    to compute, nothing written), else ``None``."""
    from . import store as st

    old = st.read_metadata(loc)
    if old is None or old.get("status") != "complete" or any(old.get(f) != meta[f] for f in _IDENTITY):
        return None
    try:
        bsum = st.read_entry(loc, "base", bkey)[2]["checksum"]
        for n, mkey in mkeys.items():
            if st.read_entry(loc, f"shapes/{meta['keys'][n]}", mkey)[2].get("base_checksum") != bsum:
                return None
    except st.InvalidEntry:
        return None
    return dict(
        store=loc,
        base=meta["base"],
        names=list(meta["names"]),
        base_computed=False,
        computed=[],
        reused=list(meta["names"]),
        invalid={},
        processes=[],
        seconds=dict(total=0.0, per_shape={}),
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
    **fields,
) -> dict:
    """Compute a collection's differences into a store, resuming a previous run.

    Parameters
    ----------
    source : Source or path
        A :class:`~shapediffs.sources.Source` or a folder / manifest for
        :func:`~shapediffs.sources.load_source`.
    store : path or URL
        The Zarr store (created if missing).
    options : DifferenceOptions, optional
        Basis option, sizes, Laplacian, solver and eigenpair cache
        (:class:`~shapediffs.collection.DifferenceOptions`; default its defaults;
        option ``"auto"`` is resolved by the source's correspondence kind).
    **fields
        Fields of :class:`~shapediffs.collection.DifferenceOptions` replacing
        those of ``options`` (``option="lb", k=30, cache_dir=...``).
    workers : int, optional
        Local processes (default ``os.cpu_count()``; 1: this process).
    scheduler : str, optional
        Address of a Dask scheduler (``tcp://host:port``): run there instead.
    progress : bool
        Progress bar on stderr.
    overwrite : bool
        Discard an existing store of other parameters or version.
    log : callable, optional
        Called with one-line messages (the CLI prints them unless ``--quiet``).

    Returns
    -------
    dict
        ``store``, ``base``, ``names``, ``option`` (the basis option used), ``mesh_faults`` (shape
        name -> the fault its mesh warned about: one :class:`~shapediffs.mesh.MeshWarning`
        summarises them at the end instead of one per mesh), ``base_computed`` (bool), ``computed``
        and ``reused`` (names), ``invalid`` (name -> why it was recomputed),
        ``processes`` (ids of the processes that computed shapes), ``seconds``.
    """
    from . import store as st
    from ._version import __version__
    from .collection import DifferenceOptions, base_bases, check_k_target, mesh_warning_summary, resolve_option
    from .mesh import MeshWarning
    from .sources import Source, file_sha256, load_source

    log = log or (lambda msg: None)
    t_start = time.perf_counter()
    src = source if isinstance(source, Source) else load_source(source)
    opts = DifferenceOptions.of(options, **fields)
    opts = replace(opts, option=resolve_option(opts.option, src.kind))
    option = opts.option
    if option == "lb" and opts.k_target is not None:
        check_k_target(opts.k, opts.k_target)  # before anything is written
    loc = st.normalize_location(store)
    estimate = src.kind == "estimate"
    params = opts.parameters(estimate=estimate)
    src.reset()  # files may have changed since the Source was used
    run = uuid.uuid4().hex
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
        correspondence=src.kind,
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
            kind=src.kind,
            one_based=src.one_based,
            is_base=(n == src.base),
        )
        for n in src.names
    }
    if not overwrite:  # a complete store is only read (so a read-only one works too)
        report = _up_to_date(loc, meta, bkey, mkeys)
        if report is not None:
            log(f"{len(src.names)} shapes: all valid in the store, nothing to do")
            report.update(option=option, mesh_faults={})
            report["seconds"]["total"] = round(time.perf_counter() - t_start, 3)
            return report
    lock = _writer_lock(loc, log)
    faults = {}  # shape name -> its mesh's fault (MeshWarning), summarised once at the end
    pool = None
    try:
        root, _ = _prepare_root(loc, meta, overwrite)
        root.attrs[st.META] = meta
        n_workers = default_workers() if workers is None else max(1, int(workers))
        # -- base -------------------------------------------------------------
        try:
            bsum = st.read_entry(loc, "base", bkey)[2]["checksum"]
            why = None
        except st.InvalidEntry as exc:
            why = exc.reason
        base_computed = why is not None
        if base_computed and not scheduler and n_workers > 1 and len(src.names) > 2:
            # a new or invalidated base: its members will almost surely be computed too, so
            # start the workers now, to import while this process solves the base
            pool = _LocalPool(src, min(n_workers, len(src.names)))
        if base_computed:
            what = "hat" if option == "hat" else f"{opts.k} eigenpairs"
            if estimate:
                what += (
                    f"; {params['match_k'][0]} LB eigenpairs for matching"
                    if option == "hat"
                    else f", {max(opts.k, params['match_k'][0])} solved for matching"
                )
            log(
                f"base {src.base!r}: computing its basis ({what})"
                + ("" if why.startswith("missing") else f" [entry {why}]")
            )
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always", MeshWarning)
                base_mesh = src.mesh(src.base)
            _rewarn([w for w in caught if not issubclass(w.category, MeshWarning)])
            faults.update(_faults_by_name(src, caught))
            src.check_unchanged({str(src.mesh_files[src.base]): hashes[src.mesh_files[src.base]]})
            B, ML = base_bases(base_mesh, opts, estimate=estimate)
            arrays, attrs = st.base_entry(B, ML)
            bsum = st.write_entry(loc, "base", arrays, attrs, {"key": bkey})["checksum"]
        _BASES.clear()

        # -- members ----------------------------------------------------------
        tasks, reused, invalid = [], [], {}
        for n in src.names:
            mkey = mkeys[n]
            path = f"shapes/{keys[n]}"
            try:
                rec = st.read_entry(loc, path, mkey)[2]  # verifies the checksum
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
                    store=loc,
                    path=path,
                    name=n,
                    key=mkey,
                    base_key=bkey,
                    base_checksum=bsum,
                    options=opts,
                    run=run,
                    inputs=_inputs_of(src, n, hashes),
                )
            )
        where = (
            f"Dask scheduler {scheduler}"
            if scheduler
            else "this process"
            if n_workers == 1 or len(tasks) <= 1
            else f"{min(n_workers, len(tasks))} local processes"
        )
        log(
            f"{len(src.names)} shapes: {len(reused)} valid in the store, computing {len(tasks)} on {where}"
            + (
                f" ({len(invalid)} invalid: {', '.join(list(invalid)[:3])}{'...' if len(invalid) > 3 else ''})"
                if invalid
                else ""
            )
        )
        computed, seconds, pids = [], {}, set()
        if tasks:
            from tqdm.auto import tqdm

            bar = tqdm(
                total=len(tasks),
                unit="shape",
                desc="maps, differences" if estimate else "differences",
                disable=not progress,
                file=sys.stderr,
                dynamic_ncols=True,
            )

            def done(res):
                computed.append(res["name"])
                seconds[res["name"]] = round(res["seconds"], 4)
                pids.add(res["pid"])
                faults.update(res.get("mesh_faults", {}))
                bar.set_postfix_str(res["name"][-24:], refresh=False)
                bar.update(1)

            try:
                if scheduler:
                    _run_dask(tasks, src, scheduler, done)
                elif n_workers == 1 or len(tasks) <= 1:
                    _run_serial(tasks, src, done)
                elif pool is not None:
                    pool.run(tasks, done)
                else:
                    _run_local(tasks, src, min(n_workers, len(tasks)), done)
            finally:
                bar.close()
        order = {n: i for i, n in enumerate(src.names)}
        computed.sort(key=order.get)
        faults = {n: faults[n] for n in sorted(faults, key=order.get)}
        if faults:
            warnings.warn(
                mesh_warning_summary(faults, len(src.names), opts.laplacian, where=str(src.path)),
                MeshWarning,
                stacklevel=2,
            )
        meta = dict(
            meta,
            status="complete",
            updated=st.now(),
            last_run=dict(computed=len(computed), reused=len(reused), base_computed=base_computed),
        )
        root.attrs[st.META] = meta
        return dict(
            store=loc,
            base=src.base,
            names=list(src.names),
            option=option,
            mesh_faults=faults,
            base_computed=base_computed,
            computed=computed,
            reused=reused,
            invalid=invalid,
            processes=sorted(pids),
            seconds=dict(total=round(time.perf_counter() - t_start, 3), per_shape=seconds),
        )
    finally:
        if pool is not None:
            pool.close()
        lock.close()
