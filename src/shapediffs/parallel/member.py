"""The worker side of :func:`~shapediffs.parallel.compute_store`: one member computed and written.

:func:`compute_member` is the unit of work of every executor (this process,
local workers, Dask tasks).  Each process keeps the base's basis and the
:class:`~shapediffs.sources.Source` it was given, read once per run
(:func:`forget_base` drops the base before a run that may have rewritten it).
"""

from __future__ import annotations

import os
import time
import warnings

from .._workers import limit_blas_threads

__all__ = [
    "compute_member",
    "compute_member_one_thread",
    "faults_by_name",
    "forget_base",
    "init_local_worker",
    "rewarn",
]

_WORKER_SOURCE: list = []
_BASES: dict = {}
_SOURCES: dict = {}


def _base_bases(location, bkey, bsum):
    """The base's basis and its LB basis for matching (or ``None``), read once per process."""
    from ..store import StoreError, basis_from, match_basis_from, read_entry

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


def init_local_worker(source) -> None:
    """Initializer of the local worker processes: one BLAS thread, the Source shipped once."""
    limit_blas_threads(1)
    _WORKER_SOURCE.append(source)


def compute_member(task: dict, source=None) -> dict:
    """Compute one member and write its entry; the unit of work of every executor.

    ``task``: ``store`` (location), ``path`` (group), ``name``, ``key``,
    ``base_key``, ``base_checksum``, ``options`` (the
    :class:`~shapediffs.collection.DifferenceOptions`), ``run`` (a token of the run:
    meshes are cached per process within one run only) and, for a map estimated through the
    collection's map network, ``map`` (``T: name -> base``) and ``quality`` (its score, stored
    in the entry).  A map estimated here, pair by pair, is scored
    (:attr:`~shapediffs.collection.MemberResult.quality`, stored likewise) and estimated again when
    judged bad (:func:`~shapediffs.collection.reestimate.estimate_map`); one still judged bad is
    not written (``refused`` in the result).  ``source`` is the
    :class:`~shapediffs.sources.Source` (default: the one the worker process
    was started with).
    """
    from ..collection import Estimate, member_result
    from ..mesh import MeshWarning
    from ..store import member_entry, write_entry

    t0 = time.perf_counter()
    opts = task["options"]
    name = task["name"]
    src = _source(source if source is not None else _WORKER_SOURCE[-1], task["run"])
    basis, match_basis = _base_bases(task["store"], task["base_key"], task["base_checksum"])
    with warnings.catch_warnings(record=True) as caught:  # summarised once per collection by compute_store
        warnings.simplefilter("always", MeshWarning)
        mesh = src.mesh(name)
        corr = src.correspondence(name)
    rewarn([w for w in caught if not issubclass(w.category, MeshWarning)])
    faults = faults_by_name(src, caught)
    src.check_unchanged(task["inputs"])  # the entry's key hashes exactly the bytes just parsed
    r = member_result(basis, mesh, task.get("map", corr), opts, match_basis=match_basis)
    quality = task.get("quality", r.quality)
    out = {"name": name, "pid": os.getpid(), "mesh_faults": faults, "quality": quality}
    if r.quality is not None and r.quality["bad"]:  # a pairwise estimate judged bad: refused, not written
        return dict(out, seconds=time.perf_counter() - t0, refused=True)
    arrays, attrs = member_entry(
        name,
        mesh,
        r.area,
        r.conformal,
        r.fmap,
        r.correspondence,
        basis=opts.basis,
        estimated=r.match_seconds if isinstance(corr, Estimate) else None,
        extra=r.extra,
        quality=quality,
    )
    write_entry(
        task["store"],
        task["path"],
        arrays,
        attrs,
        {"key": task["key"], "base_key": task["base_key"], "base_checksum": task["base_checksum"]},
    )
    return dict(out, seconds=time.perf_counter() - t0, refused=False)


def faults_by_name(src, caught) -> dict:
    """Shape name -> fault of the MeshWarnings in ``caught`` (their messages start with the mesh file)."""
    from ..collection import mesh_fault
    from ..mesh import MeshWarning

    by_file = {str(p): n for n, p in src.mesh_files.items()}
    return {
        by_file.get(str(w.message).partition(": ")[0], str(w.message).partition(": ")[0]): mesh_fault(str(w.message))
        for w in caught
        if issubclass(w.category, MeshWarning)
    }


def rewarn(caught) -> None:
    """Warn again the warnings ``caught`` (``warnings.catch_warnings(record=True)``), where they were raised."""
    for w in caught:
        warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)


def compute_member_one_thread(task: dict, source=None) -> dict:
    """:func:`compute_member` with BLAS pinned to one thread (Dask tasks)."""
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1):
        return compute_member(task, source)


def forget_base() -> None:
    """Drop the base read by this process (its entry may be rewritten by the next run)."""
    _BASES.clear()
