"""The run of :func:`compute_store`: a collection's differences into a resumable store.

The steps (hashing, the writer lock, the base, the members still to compute)
are described in :mod:`shapediffs.parallel`; the members are computed by
:mod:`.member` on one of the executors of :mod:`.executors`.
"""

from __future__ import annotations

import contextlib
import sys
import time
import uuid
import warnings
from dataclasses import replace
from pathlib import Path

from .._workers import default_workers
from .executors import LocalPool, run_dask, run_local, run_serial
from .member import faults_by_name, forget_base, rewarn

__all__ = ["compute_store"]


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
    from .. import store as st
    from .._lock import store_lock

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
    from .. import store as st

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
    from .. import store as st
    from .._version import __version__
    from ..collection import DifferenceOptions, base_bases, check_k_target, mesh_warning_summary, resolve_option
    from ..mesh import MeshWarning
    from ..sources import Source, file_sha256, load_source

    log = log or (lambda msg: None)
    t_start = time.perf_counter()
    src = source if isinstance(source, Source) else load_source(source)
    opts = DifferenceOptions.of(options, **fields)
    opts = replace(opts, option=resolve_option(opts.option, src.correspondence_kind))
    option = opts.option
    if option == "lb" and opts.k_target is not None:
        check_k_target(opts.k, opts.k_target)  # before anything is written
    loc = st.normalize_location(store)
    estimate = src.correspondence_kind == "estimate"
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
            pool = LocalPool(src, min(n_workers, len(src.names)))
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
            rewarn([w for w in caught if not issubclass(w.category, MeshWarning)])
            faults.update(faults_by_name(src, caught))
            src.check_unchanged({str(src.mesh_files[src.base]): hashes[src.mesh_files[src.base]]})
            B, ML = base_bases(base_mesh, opts, estimate=estimate)
            arrays, attrs = st.base_entry(B, ML)
            bsum = st.write_entry(loc, "base", arrays, attrs, {"key": bkey})["checksum"]
        forget_base()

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
                    run_dask(tasks, src, scheduler, done)
                elif n_workers == 1 or len(tasks) <= 1:
                    run_serial(tasks, src, done)
                elif pool is not None:
                    pool.run(tasks, done)
                else:
                    run_local(tasks, src, min(n_workers, len(tasks)), done)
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
