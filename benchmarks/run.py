#!/usr/bin/env python
"""shapediffs benchmarks: the paper's timing cases, pyfmaps side by side, scaling.

    python benchmarks/run.py [--quick] [--out benchmarks/results/latest.json] [--only CASE ...]

Cases (``--only`` takes any of them; default: all):

``paper_a``
    Section 7.3's human collection rebuilt: 64 generated shapes of ~6.5K
    vertices, Laplace-Beltrami basis on every shape (option ``lb``: 64
    eigenfunctions on the base, 192 on the 63 others).
``paper_b``
    The bunny collection rebuilt: 218 shapes of ~14K vertices, LB on the base
    only (64) and the hat basis on the others (option ``lb-hat``).

    Both time the stages load / operators / eigenpairs / maps / differences /
    PCA separately, for shapediffs and for pyfmaps (``pyFM``) doing the same
    work, and give the floor of every stage (the least work any
    implementation must do, measured on the same data).
``parallel``
    The ``paper_a`` work (a prefix of the collection) computed into a store
    serially, on 2 local processes (``--workers 2``) and on a 2-worker Dask
    ``LocalCluster``.
``scale_vertices``
    One shape pair (option ``lb-hat``, k=64), 5K to 100K vertices: time and
    peak memory, each point in a fresh subprocess.
``scale_collection``
    16 to 512 shapes of 2562 vertices (``lb-hat``, k=64): time and peak
    memory, each point in a fresh subprocess.

Results go to a JSON file (written atomically) with the machine's
description; a full run of every case also rewrites the table of
``docs/benchmarks.md`` between its markers.  ``--table-from FILE`` rewrites
the table from an earlier results file without running anything.
"""

from __future__ import annotations

import argparse
import contextlib
import datetime as _dt
import gc
import json
import os
import platform
import resource
import shlex
import shutil
import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
if str(HERE) not in sys.path:  # _meshes, and this module as "run" for worker processes
    sys.path.insert(0, str(HERE))

import numpy as np  # noqa: E402
import scipy  # noqa: E402
import scipy.sparse as sp  # noqa: E402
import scipy.sparse.linalg as spla  # noqa: E402

import _meshes  # noqa: E402

CASES = ("paper_a", "paper_b", "parallel", "scale_vertices", "scale_collection")
DOCS = REPO / "docs" / "benchmarks.md"
BEGIN, END = "<!-- BENCH:BEGIN -->", "<!-- BENCH:END -->"
STAGES = ("load", "operators", "eigenpairs", "maps", "differences", "pca")

#: the paper's timings (Section 7.3, "Compute time": a 2.4 GHz i7-2760QM laptop)
#: and the issue's targets for this 2-core machine.
TARGETS = {
    "paper_a": {"end_to_end_s": 30.0, "paper_s": 320.0, "plain_eigsh_2proc_s": 60.0},
    "paper_b": {"end_to_end_s": 10.0, "paper_s": 50.0},
    "speedup_vs_pyfmaps": 4.0,
}

FULL = {
    "paper_a": dict(n_vertices=6500, n_shapes=64, option="lb", k=64, k_target=192, pyfmaps_sample=16, seed=1,
                    store_workers=2),
    "paper_b": dict(n_vertices=14000, n_shapes=218, option="lb-hat", k=64, k_target=None, pyfmaps_sample=0, seed=2,
                    store_workers=2),
    "parallel": dict(n_shapes=32, workers=2),  # on the paper_a collection
    "scale_vertices": dict(sizes=[5000, 10000, 20000, 50000, 100000], option="lb-hat", k=64),
    "scale_collection": dict(sizes=[16, 32, 64, 128, 256, 512], n_vertices=2562, option="lb-hat", k=64),
}
QUICK = {
    "paper_a": dict(n_vertices=362, n_shapes=5, option="lb", k=12, k_target=36, pyfmaps_sample=0, seed=1,
                    store_workers=2),
    "paper_b": dict(n_vertices=642, n_shapes=6, option="lb-hat", k=12, k_target=None, pyfmaps_sample=0, seed=2,
                    store_workers=2),
    "parallel": dict(n_shapes=4, workers=2),
    "scale_vertices": dict(sizes=[362, 1002], option="lb-hat", k=12),
    "scale_collection": dict(sizes=[4, 8], n_vertices=162, option="lb-hat", k=12),
}


def log(msg: str) -> None:
    print(f"[bench {time.strftime('%H:%M:%S')}] {msg}", file=sys.stderr, flush=True)


# ---------------------------------------------------------------------------
# machine, timing helpers
# ---------------------------------------------------------------------------


def _version(mod):
    try:
        from importlib.metadata import version

        return version(mod)
    except Exception:
        return None


def machine_info() -> dict:
    from threadpoolctl import threadpool_info

    cpu = None
    with contextlib.suppress(OSError):
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    mem = None
    with contextlib.suppress(OSError, ValueError, IndexError):
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemTotal"):
                mem = round(int(line.split()[1]) / 2**20, 1)
    try:
        affinity = len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover
        affinity = None
    blas = [
        {k: d.get(k) for k in ("user_api", "internal_api", "num_threads", "version", "threading_layer",
                               "architecture", "prefix")}
        for d in threadpool_info()
    ]
    return {
        "hostname": platform.node(),
        "platform": platform.platform(),
        "cpu_model": cpu,
        "cpu_count": os.cpu_count(),
        "cpu_affinity": affinity,
        "memory_gib": mem,
        "python": platform.python_version(),
        "versions": {m: _version(m) for m in ("shapediffs", "numpy", "scipy", "scikit-learn", "pyfmaps", "dask",
                                               "distributed", "zarr", "threadpoolctl", "libigl", "trimesh")},
        "numpy": np.__version__,
        "scipy": scipy.__version__,
        "blas": blas,
        "blas_env": {v: os.environ.get(v) for v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")},
    }


def loadavg():
    with contextlib.suppress(OSError):
        return [round(x, 2) for x in os.getloadavg()]
    return None


def maxrss_mb() -> float:
    """Peak resident set size of this process so far (MiB; Linux reports KiB)."""
    r = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return round(r / 1024.0 if sys.platform != "darwin" else r / 2**20, 1)


class Stages:
    """Wall time accumulated per named stage."""

    def __init__(self):
        self.seconds: dict = {}

    @contextlib.contextmanager
    def __call__(self, name):
        t0 = time.perf_counter()
        try:
            yield
        finally:
            self.seconds[name] = self.seconds.get(name, 0.0) + time.perf_counter() - t0


def best_of(fn, repeat=3, budget=2.0):
    """Smallest wall time of ``fn()`` over ``repeat`` calls (fewer when one call exceeds ``budget`` s)."""
    best = float("inf")
    for i in range(repeat):
        t0 = time.perf_counter()
        fn()
        dt = time.perf_counter() - t0
        best = min(best, dt)
        if dt > budget:
            break
    return best


def _r(x, nd=4):
    if x is None:
        return None
    if isinstance(x, float):
        return round(x, nd) if abs(x) >= 1e-3 else float(f"{x:.3g}")
    return x


def _rdict(d):
    return {k: _r(v) for k, v in d.items()}


# ---------------------------------------------------------------------------
# eigen-solver choice (recorded in the results)
# ---------------------------------------------------------------------------

_SOLVER = {"requested": "auto", "used": None}


_BLAS_LIMIT = []


def _limit_blas(n):
    """Pin this process's BLAS / OpenMP pools to ``n`` threads (None: leave them)."""
    if not n:
        return
    import scipy.linalg  # noqa: F401  (load the libraries first: threadpoolctl limits loaded ones)
    from threadpoolctl import threadpool_limits

    _BLAS_LIMIT.append(threadpool_limits(limits=int(n)))


def lb(mesh, k, ops):
    """``lb_basis`` with the requested solver, falling back to ``"eigsh"`` on an unknown method name."""
    from shapediffs import lb_basis

    solver = _SOLVER["used"] or _SOLVER["requested"]
    try:
        B = lb_basis(mesh, k, operators=ops, solver=solver)
    except ValueError as exc:
        if "method" not in str(exc) or solver == "eigsh":
            raise
        log(f"solver {solver!r} refused ({exc}); using 'eigsh'")
        _SOLVER["used"] = solver = "eigsh"
        B = lb_basis(mesh, k, operators=ops, solver=solver)
    _SOLVER.setdefault("methods", {})
    m = B.info.get("method", "?")
    _SOLVER["methods"][m] = _SOLVER["methods"].get(m, 0) + 1
    return B


# ---------------------------------------------------------------------------
# the pipelines
# ---------------------------------------------------------------------------


def ours_pipeline(paths, option, k, k_target):
    """shapediffs, stage by stage: base = paths[0], members = paths[1:] (identity correspondence).

    Members are streamed as :func:`shapediffs.compute_differences` does (read,
    operators, basis, map, differences, then dropped), each step's time added
    to its stage; PCA runs on the stacked area and conformal differences.
    """
    from shapediffs import DifferencePCA, FunctionalMap, hat_basis, laplacian_operators, load_mesh, shape_differences
    import sklearn.decomposition  # noqa: F401  imported before the clock (DifferencePCA imports it lazily)

    T = Stages()
    t_all = time.perf_counter()
    with T("load"):
        base = load_mesh(paths[0])
    with T("operators"):
        ops = laplacian_operators(base)
    with T("eigenpairs"):
        B = lb(base, k, ops)
    kt = min(k_target if k_target is not None else 3 * k, base.n_vertices - 1)
    area, conf = [], []
    for p in paths[1:]:
        with T("load"):
            m = load_mesh(p)
        with T("operators"):
            o = laplacian_operators(m)
        with T("eigenpairs"):
            t = lb(m, kt, o) if option == "lb" else hat_basis(m, operators=o)
        with T("maps"):
            f = FunctionalMap.identity(B, t)
        with T("differences"):
            V, R = shape_differences(f)
            area.append(np.asarray(V.dense))
            conf.append(np.asarray(R.dense))
        del m, o, t, f, V, R
    for s in STAGES:
        T.seconds.setdefault(s, 0.0)
    with T("pca"):
        if len(area) >= 2:  # (a pair has nothing to analyse)
            pca_a = DifferencePCA().fit(np.stack(area))
            pca_c = DifferencePCA().fit(np.stack(conf))
            ratio = [float(pca_a.explained_variance_ratio_[0]), float(pca_c.explained_variance_ratio_[0])]
        else:
            ratio = None
    wall = time.perf_counter() - t_all
    out = {
        "stages_s": _rdict(T.seconds),
        "end_to_end_s": _r(wall),
        "pca_first_ratio": ratio,
        "n_vertices": base.n_vertices,
        "operators": ops.method,
    }
    del area, conf, B
    gc.collect()
    return out


def ours_workers_pipeline(paths, option, k, k_target, workers):
    """The same work as :func:`ours_pipeline` through ``compute_differences(paths, workers=N)``:
    the workers read the files and compute the members (pool start-up included), this
    process solves the base meanwhile; then the same PCA. End to end only (no stages)."""
    from shapediffs import DifferencePCA
    from shapediffs.collection import compute_differences
    import sklearn.decomposition  # noqa: F401

    t0 = time.perf_counter()
    ds = compute_differences(paths, base=0, option=option, k=k, k_target=k_target, workers=workers)
    t_diff = time.perf_counter() - t0
    area = ds.arrays("area")[1:]  # as ours_pipeline: the members, not the base's own identity
    conf = ds.arrays("conformal")[1:]
    if len(area) >= 2:
        DifferencePCA().fit(area)
        DifferencePCA().fit(conf)
    wall = time.perf_counter() - t0
    del ds, area, conf
    gc.collect()
    return {"end_to_end_s": _r(wall), "differences_s": _r(t_diff), "workers": workers,
            "how": f"shapediffs.compute_differences(paths, workers={workers}) + DifferencePCA"}


def pyfmaps_pipeline(paths, option, k, k_target, sample=0):
    """The same work with pyfmaps: ``TriMesh.load``, ``compute_operators``, its
    ``laplacian_spectrum`` (what ``TriMesh.process(k)`` runs), ``compute_SD``;
    members streamed like :func:`ours_pipeline`.

    ``sample > 0`` (option ``lb``): the member eigen-solves and differences are
    timed on the first ``sample`` members and scaled to all members (recorded);
    every member is still loaded and gets its operators.
    """
    from pyFM.mesh import TriMesh
    from pyFM.mesh import laplacian as pl
    from pyFM.spectral.shape_difference import compute_SD
    from sklearn.decomposition import PCA

    T = Stages()
    M = Stages()  # member eigen-solves and differences, before scaling
    t_all = time.perf_counter()
    n_members = len(paths) - 1
    n_measured = n_members if (not sample or sample >= n_members or option != "lb") else sample
    scale = n_members / max(n_measured, 1)
    sd_type = "spectral" if option == "lb" else "semican"
    kt = None
    sds = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with T("load"):
            base = TriMesh.load(str(paths[0]))
        with T("operators"):
            base.compute_operators()
        with T("eigenpairs"):
            base.eigenvalues, base.eigenvectors = pl.laplacian_spectrum(base.stiffness, base.mass, spectrum_size=k)
        if option == "lb":
            kt = min(k_target if k_target is not None else 3 * k, base.n_vertices - 1)
        for i, p in enumerate(paths[1:]):
            with T("load"):
                m = TriMesh.load(str(p))
            with T("operators"):
                m.compute_operators()
            if i < n_measured:
                if option == "lb":
                    with M("eigenpairs"):
                        m.eigenvalues, m.eigenvectors = pl.laplacian_spectrum(m.stiffness, m.mass, spectrum_size=kt)
                with M("maps+differences"):
                    sds.append(compute_SD(base, m, k1=k, k2=kt, p2p=None, SD_type=sd_type))
            del m
        T.seconds["eigenpairs"] += M.seconds.get("eigenpairs", 0.0) * scale
        T.seconds["maps+differences"] = M.seconds.get("maps+differences", 0.0) * scale
        with T("pca"):  # pyfmaps has no shape-space PCA: sklearn's, as DifferencePCA uses
            reps = int(np.ceil(scale))
            Xa = np.stack([s[0].ravel() for s in sds] * reps)[:n_members]
            Xc = np.stack([s[1].ravel() for s in sds] * reps)[:n_members]
            if len(Xa) >= 2:
                PCA(svd_solver="full").fit(Xa)
                PCA(svd_solver="full").fit(Xc)
    wall = time.perf_counter() - t_all
    extrapolated = n_measured < n_members
    out = {
        "stages_s": _rdict(T.seconds),
        # scaled: the measured wall plus the scaled-up part of the member work
        "end_to_end_s": _r(wall + (scale - 1.0) * sum(M.seconds.values()) if extrapolated else wall),
        "measured_members": n_measured,
        "members": n_members,
        "extrapolated": extrapolated,
        "base_eigenvalues": np.asarray(base.eigenvalues),
        "first_area": np.asarray(sds[0][0]) if sds else None,
        "how": "TriMesh.load; TriMesh.compute_operators(); pyFM.mesh.laplacian.laplacian_spectrum(W, A, k) "
               "(= TriMesh.process(k) minus its operator rebuild); "
               f"compute_SD(base, m, k1, k2, p2p=None, SD_type={sd_type!r}); sklearn PCA",
    }
    del base, sds
    gc.collect()
    return out


# ---------------------------------------------------------------------------
# floors: the least work of each stage, measured on the same data
# ---------------------------------------------------------------------------


def _parse_floor(path):
    data = Path(path).read_bytes()
    head_end = data.index(b"\n", data.index(b"\n") + 1) + 1
    return np.fromstring(data[head_end:].decode("ascii"), sep=" ")


def _triplets(mesh):
    f = np.asarray(mesh.faces)
    n = mesh.n_vertices
    ii = np.concatenate([f[:, 1], f[:, 2], f[:, 0]])
    jj = np.concatenate([f[:, 2], f[:, 0], f[:, 1]])
    w = np.random.default_rng(0).random(ii.size)
    rows = np.concatenate([ii, jj, ii, jj])
    cols = np.concatenate([jj, ii, ii, jj])
    vals = np.concatenate([-w, -w, w, w])
    return rows, cols, vals, n, f


def _assembly_floor(rows, cols, vals, n, f):
    sp.coo_matrix((vals, (rows, cols)), shape=(n, n)).tocsr()
    np.bincount(f.ravel(), weights=np.ones(f.size), minlength=n)


def eigen_floor(W, A, k, repeat=2):
    """One sparse factorisation of ``W + sigma A`` plus ``3 k`` triangular solve pairs.

    The factorisation is SuperLU with the symmetric (MMD on A^T + A) ordering;
    the solves are one block solve of ``3 k`` right-hand sides.
    """
    d = A.diagonal()
    sigma = 1e-3 * float(W.diagonal().mean() / d.mean())
    S = sp.csc_matrix(W + sigma * A)
    box = {}

    def fact():
        box["lu"] = spla.splu(S, permc_spec="MMD_AT_PLUS_A")

    t_f = best_of(fact, repeat)
    X = np.random.default_rng(0).standard_normal((S.shape[0], 3 * k))
    t_s = best_of(lambda: box["lu"].solve(X), repeat)
    return {"factorization_s": _r(t_f), "solves_s": _r(t_s), "total_s": _r(t_f + t_s), "n_rhs": 3 * k,
            "fill_nnz": int(box["lu"].L.nnz + box["lu"].U.nnz)}


def stage_floors(paths, option, k, k_target):
    """Per-stage floors for the whole case (per-shape floors times the shape count)."""
    from shapediffs import laplacian_operators, load_mesh

    n_files, n_members = len(paths), len(paths) - 1
    mesh = load_mesh(paths[-1])
    n = mesh.n_vertices
    ops = laplacian_operators(mesh)
    W, A = ops.stiffness, ops.mass
    a = ops.mass_diagonal
    rng = np.random.default_rng(0)
    kt = min(k_target if k_target is not None else 3 * k, n - 1) if option == "lb" else None
    t_load = best_of(lambda: _parse_floor(paths[-1]))
    trip = _triplets(mesh)
    t_ops = best_of(lambda: _assembly_floor(*trip))
    eig_base = eigen_floor(W, A, k)
    eig_member = eigen_floor(W, A, kt) if option == "lb" else None
    Pm = rng.standard_normal((n, k))
    T = rng.permutation(n)
    if option == "lb":
        Pn = rng.standard_normal((n, kt))
        t_map = best_of(lambda: (Pn * a[:, None]).T @ Pm[T])
        F = rng.standard_normal((kt, k))
        lam = np.abs(rng.standard_normal(kt))
        t_diff = best_of(lambda: (F.T @ F, F.T @ (lam[:, None] * F)))
    else:
        t_map = best_of(lambda: Pm[T])
        t_diff = best_of(lambda: (Pm.T @ (a[:, None] * Pm), Pm.T @ (W @ Pm)))
    X = rng.standard_normal((max(n_members, 2), k * k))
    t_pca = best_of(lambda: [np.linalg.svd(X - X.mean(0), full_matrices=False) for _ in range(2)])
    eig = eig_base["total_s"] + (n_members * eig_member["total_s"] if eig_member else 0.0)
    floors = {
        "load": t_load * n_files,
        "operators": t_ops * n_files,
        "eigenpairs": eig,
        "maps": t_map * n_members,
        "differences": t_diff * n_members,
        "pca": t_pca,
    }
    return {
        "stages_s": _rdict(floors),
        "end_to_end_s": _r(sum(floors.values())),
        "eigen_base": eig_base,
        "eigen_member": eig_member,
        "definitions": {
            "load": "read the file bytes + numpy parse of every number (np.fromstring), per file",
            "operators": "COO->CSR assembly of the 12m stiffness triplets + mass bincount, per shape",
            "eigenpairs": "SuperLU factorisation of W + sigma A and one block solve of 3k right-hand sides, "
                          "per eigen-solve (base: k, members: k_target)",
            "maps": "lb: one (k_t x n) @ (n x k) product; hat: the row gather Phi[T], per member",
            "differences": "lb: F^T F and F^T diag(lam) F; hat: Phi^T A Phi and Phi^T (W Phi), per member",
            "pca": "two thin SVDs of the centred (members x k^2) matrices",
        },
    }


# ---------------------------------------------------------------------------
# cases
# ---------------------------------------------------------------------------


def _collection(tmp, name, n_vertices, n_shapes, seed, cache):
    key = (name, n_vertices, n_shapes, seed)
    if key not in cache:
        t0 = time.perf_counter()
        folder = Path(tmp) / name
        paths, n = _meshes.write_collection(folder, n_vertices, n_shapes, seed=seed)
        cache[key] = (folder, paths, n)
        log(f"generated {n_shapes} shapes of {n} vertices in {time.perf_counter() - t0:.1f} s -> {folder}")
    return cache[key]


def _agreement(paths, cfg, theirs):
    """Do both packages compute the same thing?  Not a timing.

    pyfmaps' lumped mass is barycentric, shapediffs' default mixed Voronoi, so
    this recomputes the base basis and the first member's area difference with
    ``mass="barycentric"`` and compares the base eigenvalues and the spectrum of
    the first area difference (both invariant to eigenvector signs).
    """
    from shapediffs import laplacian_operators, lb_basis, load_mesh
    from shapediffs.collection import member_differences

    base, first = load_mesh(paths[0]), load_mesh(paths[1])
    B = lb_basis(base, cfg["k"], operators=laplacian_operators(base, mass="barycentric"),
                 solver=_SOLVER["used"] or _SOLVER["requested"])
    V, _, _ = member_differences(B, first, None, option=cfg["option"], k_target=cfg["k_target"], mass="barycentric",
                                 solver=_SOLVER["used"] or _SOLVER["requested"])
    la, lb_ = B.eigenvalues, np.sort(theirs["base_eigenvalues"])
    m = min(la.size, lb_.size)
    nz = slice(1, m)
    out = {"how": "shapediffs with mass='barycentric' (pyfmaps' mass) vs pyfmaps",
           "base_eigenvalues_max_rel_diff": float(np.max(np.abs(la[nz] - lb_[nz]) / np.abs(lb_[nz])))}
    if theirs["first_area"] is not None:
        ea = np.linalg.eigvalsh(0.5 * (V.dense + V.dense.T))
        eb = np.linalg.eigvalsh(0.5 * (theirs["first_area"] + theirs["first_area"].T))
        out["first_area_spectrum_max_abs_diff"] = float(np.max(np.abs(ea - eb)))
    return out


_WARM = {}


def warm_up(tmp, option, with_pyfmaps):
    """Run both pipelines once on a tiny collection, so that no timed stage pays
    for first imports or first calls (lazy imports, BLAS start-up)."""
    key = (option, with_pyfmaps)
    if key in _WARM:
        return
    # 1442 vertices: past the eigen-solver's dense cut-off, so its iterative path is warmed too
    paths, _ = _meshes.write_collection(Path(tmp) / f"warm_{option}", 1442, 3, seed=9)
    ours_pipeline(paths, option, 8, 16)
    if with_pyfmaps:
        pyfmaps_pipeline(paths, option, 8, 16)
    _WARM[key] = True


def case_paper(name, cfg, tmp, cache, args):
    folder, paths, n = _collection(tmp, name, cfg["n_vertices"], cfg["n_shapes"], cfg["seed"], cache)
    warm_up(tmp, cfg["option"], not args.no_pyfmaps)
    res = {"config": dict(cfg, n_vertices_actual=n, members=len(paths) - 1,
                          mesh="geodesic icosphere, smoothly deformed (benchmarks/_meshes.py), ASCII OFF")}
    res["loadavg_before"] = loadavg()
    log(f"{name}: shapediffs ({cfg['option']}, k={cfg['k']}, k_target={cfg['k_target']}, {len(paths)} shapes)")
    ours = ours_pipeline(paths, cfg["option"], cfg["k"], cfg["k_target"])
    log(f"{name}: shapediffs end to end {ours['end_to_end_s']:.2f} s {ours['stages_s']}")
    res["ours"] = ours
    if cfg.get("store_workers"):
        w = cfg["store_workers"]
        res["ours_workers"] = ours_workers_pipeline(paths, cfg["option"], cfg["k"], cfg["k_target"], w)
        log(f"{name}: shapediffs in memory with {w} workers: {res['ours_workers']['end_to_end_s']:.2f} s")
        res["store"] = _store_runs(name, cfg, folder, tmp)
    if not args.no_pyfmaps:
        sample = cfg["pyfmaps_sample"] if args.pyfmaps_sample is None else args.pyfmaps_sample
        log(f"{name}: pyfmaps ({'all members' if not sample else f'{sample} members timed, scaled'})")
        theirs = pyfmaps_pipeline(paths, cfg["option"], cfg["k"], cfg["k_target"], sample=sample)
        log(f"{name}: pyfmaps end to end {theirs['end_to_end_s']:.2f} s {theirs['stages_s']}")
        res["pyfmaps"] = {k: v for k, v in theirs.items() if k not in ("base_eigenvalues", "first_area")}
        so, st = ours["stages_s"], theirs["stages_s"]
        ratio = {s: _r(st[s] / so[s]) if so.get(s) else None for s in ("load", "operators", "eigenpairs", "pca")}
        md = so["maps"] + so["differences"]
        ratio["maps+differences"] = _r(st["maps+differences"] / md) if md > 0 else None
        ratio["end_to_end"] = _r(theirs["end_to_end_s"] / ours["end_to_end_s"])
        if res.get("ours_workers"):
            ratio[f"end_to_end_workers_{res['ours_workers']['workers']}"] = _r(
                theirs["end_to_end_s"] / res["ours_workers"]["end_to_end_s"])
        st_runs = res.get("store") or {}
        for label, run in st_runs.items():
            # pyfmaps (serial, in memory, no store) over our `shapediffs compute --workers N` run, which
            # does more (hashes the inputs, writes the store; no PCA): the comparison a user makes
            if label.startswith("processes_") and run.get("total_s"):
                ratio[f"end_to_end_{label}"] = _r(theirs["end_to_end_s"] / run["total_s"])
        res["ratio_pyfmaps_over_ours"] = ratio
        res["agreement"] = _agreement(paths, cfg, theirs)
    log(f"{name}: floors")
    floors = stage_floors(paths, cfg["option"], cfg["k"], cfg["k_target"])
    res["floor"] = floors
    res["ours_over_floor"] = {s: _r(ours["stages_s"][s] / floors["stages_s"][s]) if floors["stages_s"][s] else None
                              for s in STAGES}
    res["ours_over_floor"]["end_to_end"] = _r(ours["end_to_end_s"] / floors["end_to_end_s"])
    tgt = TARGETS[name]
    res["targets"] = {
        "end_to_end_target_s": tgt["end_to_end_s"],
        "paper_s": tgt["paper_s"],
        **({"plain_eigsh_2proc_s": tgt["plain_eigsh_2proc_s"]} if "plain_eigsh_2proc_s" in tgt else {}),
        "speedup_vs_pyfmaps_target": TARGETS["speedup_vs_pyfmaps"],
        "applies": not args.quick,
        "end_to_end_met": ours["end_to_end_s"] <= tgt["end_to_end_s"],
        **({f"end_to_end_met_in_memory_workers_{res['ours_workers']['workers']}":
            res["ours_workers"]["end_to_end_s"] <= tgt["end_to_end_s"]} if res.get("ours_workers") else {}),
        **({f"end_to_end_met_workers_{cfg['store_workers']}":
            res["store"][f"processes_{cfg['store_workers']}"]["total_s"] <= tgt["end_to_end_s"]}
           if res.get("store") and "error" not in res["store"] else {}),
        "speedup_vs_pyfmaps_met": (res["ratio_pyfmaps_over_ours"]["end_to_end"] >= TARGETS["speedup_vs_pyfmaps"]
                                   if "ratio_pyfmaps_over_ours" in res else None),
        **{f"speedup_vs_pyfmaps_met_{k[len('end_to_end_'):]}": v >= TARGETS["speedup_vs_pyfmaps"]
           for k, v in res.get("ratio_pyfmaps_over_ours", {}).items()
           if k.startswith(("end_to_end_processes_", "end_to_end_workers_"))},
    }
    res["loadavg_after"] = loadavg()
    return res


def _store_runs(name, cfg, folder, tmp):
    """The case's collection through ``shapediffs.parallel.compute_store`` (what ``shapediffs compute``
    runs), end to end from the files (hashing, loading, operators, base basis, maps, differences and
    writing the store; no PCA): serially (``workers=1``) and on ``store_workers`` local processes."""
    try:
        from shapediffs.parallel import compute_store
    except Exception as exc:  # pragma: no cover - older package
        return {"error": f"{type(exc).__name__}: {exc}"}
    workers = cfg["store_workers"]
    out = {"how": "shapediffs.parallel.compute_store(folder, store, option, k, workers=N), end to end from the "
                  "OFF files into a fresh Zarr store (no PCA); `shapediffs compute --workers N`"}
    for label, w in (("serial", 1), (f"processes_{workers}", workers)):
        store = Path(tmp) / f"store_{name}_{label}"
        shutil.rmtree(store, ignore_errors=True)
        t0 = time.perf_counter()
        try:
            r = compute_store(folder, store, option=cfg["option"], k=cfg["k"], k_target=cfg["k_target"],
                              workers=w, progress=False, solver=_SOLVER["used"] or _SOLVER["requested"])
        except Exception as exc:
            import traceback

            traceback.print_exc()
            out["error"] = f"{label}: {type(exc).__name__}: {exc}"
            return out
        finally:
            dt = time.perf_counter() - t0
            shutil.rmtree(store, ignore_errors=True)
        out[label] = {"total_s": _r(dt), "workers": w, "computed": len(r["computed"]),
                      "member_s_sum": _r(sum(r["seconds"]["per_shape"].values()))}
        log(f"{name}: compute_store {label}: {dt:.2f} s ({len(r['computed'])} members)")
    out[f"processes_{workers}"]["speedup_vs_serial"] = _r(out["serial"]["total_s"]
                                                         / out[f"processes_{workers}"]["total_s"])
    return out


# -- parallel -----------------------------------------------------------------

_WSTATE: dict = {}


def _worker_init(payload, limit_threads=True):
    """Worker initializer of the benchmark's own process pool (fallback path)."""
    if limit_threads:
        from threadpoolctl import threadpool_limits

        _WSTATE["limits"] = threadpool_limits(limits=1)
    from shapediffs import LBBasis, laplacian_operators, load_mesh

    mesh = load_mesh(payload["base_path"])
    ops = laplacian_operators(mesh)
    _WSTATE["base"] = LBBasis(mesh, ops, payload["eigenvalues"], payload["eigenvectors"])
    _WSTATE["cfg"] = payload
    return os.getpid()


def _worker_task(path):
    from shapediffs import load_mesh
    from shapediffs.collection import member_differences

    if "base" not in _WSTATE:
        raise RuntimeError("worker not initialised")
    cfg = _WSTATE["cfg"]
    t0 = time.perf_counter()
    m = load_mesh(path)
    V, R, _ = member_differences(_WSTATE["base"], m, None, option=cfg["option"], k_target=cfg["k_target"],
                                 solver=cfg["solver"])
    return np.asarray(V.dense), np.asarray(R.dense), time.perf_counter() - t0


def _dask_task(payload, path):
    from threadpoolctl import threadpool_limits

    if _WSTATE.get("key") != payload["key"]:  # first task on this worker
        _worker_init(payload, limit_threads=False)
        _WSTATE["key"] = payload["key"]
    with threadpool_limits(limits=1):
        return _worker_task(path)


def _self_module():
    """This file imported as the module ``run`` so that worker processes can
    unpickle its functions by reference."""
    import importlib

    return importlib.import_module("run")


def _library_parallel():
    try:
        from shapediffs.parallel import compute_store  # noqa: F401
        from shapediffs.store import open_store  # noqa: F401

        return True
    except ImportError:
        return False


def _dask_cluster(workers):
    import logging

    from distributed import LocalCluster

    return LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None,
                        silence_logs=logging.ERROR)


def case_parallel(cfg, tmp, cache, args):
    pa = (QUICK if args.quick else FULL)["paper_a"]
    folder, paths, n = _collection(tmp, "paper_a", pa["n_vertices"], pa["n_shapes"], pa["seed"], cache)
    n_shapes = min(cfg["n_shapes"] if args.parallel_shapes is None else args.parallel_shapes, len(paths))
    workers = cfg["workers"]
    sub = Path(tmp) / f"parallel_{n_shapes}"
    sub.mkdir(exist_ok=True)
    subpaths = []
    for p in paths[:n_shapes]:
        q = sub / p.name
        if not q.exists():
            try:
                os.link(p, q)
            except OSError:
                shutil.copy(p, q)
        subpaths.append(q)
    res = {"config": dict(option=pa["option"], k=pa["k"], k_target=pa["k_target"], n_shapes=n_shapes,
                          n_vertices=n, workers=workers),
           "loadavg_before": loadavg()}
    internal = ("benchmark-internal: member_differences per task; ProcessPoolExecutor(spawn) + "
                "threadpool_limits(1); dask LocalCluster(n_workers=2, threads_per_worker=1) client.map")
    if _library_parallel() and not args.parallel_internal:
        try:
            res["modes"] = _parallel_library(sub, pa, workers, tmp)
            res["backend"] = ("shapediffs.parallel.compute_store (what `shapediffs compute --workers N` / "
                              "`--scheduler` run): base in-process, members as tasks writing a Zarr store")
        except Exception as exc:
            import traceback

            traceback.print_exc()
            res["library_error"] = f"{type(exc).__name__}: {exc}"
            log(f"parallel: shapediffs.parallel.compute_store failed ({res['library_error'][:120]}); "
                "using the benchmark's own pool")
    if "modes" not in res:
        res["backend"] = internal + (" (shapediffs.parallel failed)" if "library_error" in res else
                                     " (shapediffs.parallel not used)")
        res["modes"] = _parallel_internal(subpaths, pa, workers)
    serial = res["modes"]["serial"]["total_s"]
    for m in res["modes"].values():
        m["speedup_vs_serial"] = _r(serial / m["total_s"]) if m.get("total_s") else None
        m["per_shape_s"] = _r(m["total_s"] / n_shapes) if m.get("total_s") else None
    res["loadavg_after"] = loadavg()
    return res


def _parallel_library(folder, pa, workers, tmp):
    from shapediffs.parallel import compute_store

    common = dict(option=pa["option"], k=pa["k"], k_target=pa["k_target"], progress=False,
                  solver=_SOLVER["used"] or _SOLVER["requested"])
    modes = {}

    def one(label, **kw):
        store = Path(tmp) / f"store_{label}"
        shutil.rmtree(store, ignore_errors=True)
        t0 = time.perf_counter()
        out = compute_store(folder, store, **common, **kw)
        dt = time.perf_counter() - t0
        shutil.rmtree(store, ignore_errors=True)
        log(f"parallel {label}: {dt:.2f} s ({len(out['computed'])} members)")
        return {"total_s": _r(dt), "computed": len(out["computed"]),
                "member_s_sum": _r(sum(out["seconds"]["per_shape"].values()))}

    modes["serial"] = one("serial", workers=1)
    modes[f"processes_{workers}"] = one(f"processes_{workers}", workers=workers)
    t0 = time.perf_counter()
    cluster = _dask_cluster(workers)
    startup = time.perf_counter() - t0
    try:
        from distributed import Client

        # A default client in this process: early versions of shapediffs.parallel._run_dask called
        # distributed.as_completed(futures) without loop=client.loop ("No clients found"); harmless otherwise.
        with Client(cluster):
            d = one(f"dask_{workers}", scheduler=cluster.scheduler_address)
    finally:
        cluster.close()
    d["cluster_startup_s"] = _r(startup)
    d["note"] = "total_s excludes cluster_startup_s (a cluster is usually already running)"
    modes[f"dask_{workers}"] = d
    return modes


def _parallel_internal(paths, pa, workers):
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor

    from shapediffs import laplacian_operators, load_mesh

    me = _self_module()
    t0 = time.perf_counter()
    base_mesh = load_mesh(paths[0])
    B = lb(base_mesh, pa["k"], laplacian_operators(base_mesh))
    t_base = time.perf_counter() - t0
    payload = dict(base_path=str(paths[0]), eigenvalues=B.eigenvalues, eigenvectors=B.eigenvectors,
                   option=pa["option"], k_target=pa["k_target"], solver=_SOLVER["used"] or _SOLVER["requested"],
                   key=f"{paths[0]}-{time.time()}")
    modes = {}
    t0 = time.perf_counter()
    me._worker_init(payload, limit_threads=False)
    ref = [me._worker_task(str(p)) for p in paths]
    modes["serial"] = {"total_s": _r(t_base + time.perf_counter() - t0), "base_s": _r(t_base)}
    me._WSTATE.clear()
    log(f"parallel serial: {modes['serial']['total_s']:.2f} s")

    def check(out):
        return float(max(np.abs(a[0] - b[0]).max() for a, b in zip(ref, out)))

    t0 = time.perf_counter()
    with ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn"), initializer=me._worker_init,
                             initargs=(payload,)) as ex:
        out = list(ex.map(me._worker_task, [str(p) for p in paths]))
    modes[f"processes_{workers}"] = {"total_s": _r(t_base + time.perf_counter() - t0),
                                     "max_abs_diff_vs_serial": check(out)}
    log(f"parallel processes: {modes[f'processes_{workers}']['total_s']:.2f} s")
    from distributed import Client

    t0 = time.perf_counter()
    cluster = _dask_cluster(workers)
    client = Client(cluster)
    startup = time.perf_counter() - t0
    try:
        t0 = time.perf_counter()
        fut = client.scatter(payload, broadcast=True)
        futs = client.map(me._dask_task, [fut] * len(paths), [str(p) for p in paths], pure=False)
        out = client.gather(futs)
        modes[f"dask_{workers}"] = {"total_s": _r(t_base + time.perf_counter() - t0), "cluster_startup_s": _r(startup),
                                    "max_abs_diff_vs_serial": check(out),
                                    "note": "total_s excludes cluster_startup_s"}
    finally:
        client.close()
        cluster.close()
    log(f"parallel dask: {modes[f'dask_{workers}']['total_s']:.2f} s")
    return modes


# -- scaling (one fresh subprocess per point) ---------------------------------


def run_point(spec: dict) -> dict:
    """Child side: the shapediffs pipeline on ``spec['paths']``, peak RSS, optional eigen floor."""
    _SOLVER["requested"] = spec.get("solver", "auto")
    _limit_blas(spec.get("blas_threads"))
    import shapediffs  # noqa: F401  (import cost is not part of the point)
    from shapediffs import laplacian_operators, load_mesh
    import sklearn.decomposition  # noqa: F401

    with tempfile.TemporaryDirectory() as tmp:  # first calls (lazy imports) outside the measurement
        t0 = time.perf_counter()
        warm_up(tmp, spec["option"], False)
        t_warm = time.perf_counter() - t0
    rss0 = maxrss_mb()
    out = ours_pipeline(spec["paths"], spec["option"], spec["k"], spec.get("k_target"))
    rss1 = maxrss_mb()
    res = {"stages_s": out["stages_s"], "end_to_end_s": out["end_to_end_s"], "n_vertices": out["n_vertices"],
           "n_shapes": len(spec["paths"]), "rss_after_imports_mb": rss0, "peak_rss_mb": rss1,
           "peak_rss_delta_mb": round(rss1 - rss0, 1), "eigen_methods": _SOLVER.get("methods", {}),
           "warm_up_s": _r(t_warm)}
    if spec.get("floor"):
        m = load_mesh(spec["paths"][0])
        ops = laplacian_operators(m)
        res["eigen_floor"] = eigen_floor(ops.stiffness, ops.mass, spec["k"], repeat=1 if m.n_vertices > 30000 else 2)
    return res


def _spawn_point(spec, timeout):
    cmd = [sys.executable, str(Path(__file__).resolve()), "--_point", json.dumps(spec)]
    t0 = time.perf_counter()
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
    wall = time.perf_counter() - t0
    line = [ln for ln in p.stdout.splitlines() if ln.startswith("BENCH_POINT ")]
    if p.returncode != 0 or not line:
        raise RuntimeError(f"benchmark point failed (rc={p.returncode}):\n{p.stderr[-3000:]}")
    res = json.loads(line[-1][len("BENCH_POINT "):])
    res["subprocess_wall_s"] = _r(wall)
    methods = _SOLVER.setdefault("methods", {})
    for m, c in res.get("eigen_methods", {}).items():
        methods[m] = methods.get(m, 0) + c
    return res


def case_scale_vertices(cfg, tmp, args):
    res = {"config": dict(cfg, pair="base + one member, identity map", measure="fresh subprocess per point; "
                          "peak RSS = getrusage(RUSAGE_SELF).ru_maxrss in the child"),
           "loadavg_before": loadavg(), "points": []}
    for n in cfg["sizes"]:
        folder = Path(tmp) / f"scale_v_{n}"
        paths, actual = _meshes.write_collection(folder, n, 2, seed=3)
        log(f"scale_vertices: {actual} vertices")
        pt = _spawn_point(dict(paths=[str(p) for p in paths], option=cfg["option"], k=cfg["k"], floor=True,
                               solver=_SOLVER["requested"], blas_threads=args.blas_threads),
                          timeout=args.point_timeout)
        pt["target_vertices"] = n
        res["points"].append(pt)
        log(f"  -> {pt['end_to_end_s']:.2f} s, peak {pt['peak_rss_mb']:.0f} MiB, eigen floor "
            f"{pt['eigen_floor']['total_s']:.2f} s")
        shutil.rmtree(folder, ignore_errors=True)
    res["loadavg_after"] = loadavg()
    return res


def case_scale_collection(cfg, tmp, args):
    nmax = max(cfg["sizes"])
    folder = Path(tmp) / "scale_c"
    t0 = time.perf_counter()
    paths, actual = _meshes.write_collection(folder, cfg["n_vertices"], nmax, seed=4)
    log(f"scale_collection: generated {nmax} shapes of {actual} vertices in {time.perf_counter() - t0:.1f} s")
    res = {"config": dict(cfg, n_vertices_actual=actual, measure="fresh subprocess per point; peak RSS = "
                          "getrusage(RUSAGE_SELF).ru_maxrss in the child"),
           "loadavg_before": loadavg(), "points": []}
    for n in cfg["sizes"]:
        pt = _spawn_point(dict(paths=[str(p) for p in paths[:n]], option=cfg["option"], k=cfg["k"],
                               solver=_SOLVER["requested"], blas_threads=args.blas_threads),
                          timeout=args.point_timeout)
        pt["per_shape_s"] = _r(pt["end_to_end_s"] / n)
        res["points"].append(pt)
        log(f"scale_collection: {n} shapes -> {pt['end_to_end_s']:.2f} s, peak {pt['peak_rss_mb']:.0f} MiB")
    res["loadavg_after"] = loadavg()
    return res


# ---------------------------------------------------------------------------
# the markdown table
# ---------------------------------------------------------------------------


def _f(x, nd=2):
    if x is None:
        return "–"
    if isinstance(x, bool):
        return "yes" if x else "**no**"
    if abs(x) >= 100:
        return f"{x:.0f}"
    if abs(x) >= 1 or x == 0:
        return f"{x:.{nd}f}"
    return f"{x:.3g}"


def render_table(results: dict) -> str:
    mach = results.get("machine", {})
    lines = [
        f"Made by `{results.get('command', 'python benchmarks/run.py')}` on {results.get('started', '?')} "
        f"({results.get('wall_s', 0):.0f} s in all{', QUICK sizes' if results.get('quick') else ''}; "
        f"load average {results.get('loadavg_start')} at the start, {results.get('loadavg_end')} at the end: "
        "on a busy machine the numbers are noisy).",
        "",
        f"Machine: {mach.get('cpu_model')}, {mach.get('cpu_count')} CPUs, {mach.get('memory_gib')} GiB; "
        f"Python {mach.get('python')}, numpy {mach.get('numpy')}, scipy {mach.get('scipy')}, BLAS "
        + ", ".join(f"{b.get('internal_api')} {b.get('version')} ({b.get('num_threads')} threads)"
                    for b in mach.get("blas", [])[:2])
        + f"; BLAS threads: {results.get('blas_threads', 'library default')}"
        + f"; eigen-solver: solver={results.get('eigensolver', {}).get('used')!r} (methods used "
          f"{results.get('eigensolver', {}).get('methods')}).",
        "",
    ]
    cases = results.get("cases", {})
    for name in ("paper_a", "paper_b"):
        c = cases.get(name)
        if not c:
            continue
        if "error" in c:
            lines += [f"**{name}**: failed: `{c['error'][:200]}`", ""]
            continue
        cf = c["config"]
        pf = c.get("pyfmaps")
        title = {"paper_a": "(a) 64 shapes x 6.5K vertices, `lb` (64 on the base, 192 on the others)",
                 "paper_b": "(b) 218 shapes x 14K vertices, `lb-hat` (64 on the base, hat on the others)"}[name]
        lines += [
            f"**{title}** — run at {cf['n_shapes']} shapes x {cf['n_vertices_actual']} vertices, k={cf['k']}"
            + (f", k_target={cf['k_target']}" if cf.get("k_target") else "")
            + (f"; pyfmaps timed on {pf['measured_members']} of {pf['members']} members and scaled"
               if pf and pf.get("extrapolated") else ""),
            "",
            "| stage | shapediffs (s) | floor (s) | shapediffs / floor | pyfmaps (s) | pyfmaps / shapediffs |",
            "|---|---:|---:|---:|---:|---:|",
        ]
        o, fl, of = c["ours"]["stages_s"], c["floor"]["stages_s"], c["ours_over_floor"]
        ps = pf["stages_s"] if pf else {}
        rt = c.get("ratio_pyfmaps_over_ours", {})
        for s in STAGES:
            if s in ("maps", "differences"):
                pyf = ps.get("maps+differences") if s == "maps" else None
                rat = rt.get("maps+differences") if s == "maps" else None
                label = s if s == "differences" else "maps"
                lines.append(f"| {label} | {_f(o[s])} | {_f(fl[s])} | {_f(of[s])} | "
                             f"{_f(pyf) + ' (maps+differences)' if pyf is not None else ('↑' if pf else '–')} | "
                             f"{_f(rat) if rat is not None else ('↑' if pf else '–')} |")
                continue
            lines.append(f"| {s} | {_f(o[s])} | {_f(fl[s])} | {_f(of[s])} | {_f(ps.get(s))} | {_f(rt.get(s))} |")
        t = c["targets"]
        lines.append(f"| **end to end** | **{_f(c['ours']['end_to_end_s'])}** | {_f(c['floor']['end_to_end_s'])} | "
                     f"{_f(of['end_to_end'])} | {_f(pf['end_to_end_s']) if pf else '–'} | "
                     f"**{_f(rt.get('end_to_end'))}** |")
        ow = c.get("ours_workers")
        if ow:
            wn = ow["workers"]
            lines.append(f"| **end to end, {wn} workers** (`compute_differences(paths, workers={wn})`) | "
                         f"**{_f(ow['end_to_end_s'])}** | | | {_f(pf['end_to_end_s']) if pf else '–'} | "
                         f"**{_f(rt.get(f'end_to_end_workers_{wn}'))}** |")
        lines += ["",
                  f"Target: end to end < {t['end_to_end_target_s']:.0f} s (paper: ~{t['paper_s']:.0f} s"
                  + (f"; one plain eigsh per shape over 2 processes: ~{t['plain_eigsh_2proc_s']:.0f} s"
                     if t.get("plain_eigsh_2proc_s") else "")
                  + f"): serially {'met' if t['end_to_end_met'] else 'not met'}"
                  + (f", with {ow['workers']} workers "
                     + ("met" if t.get("end_to_end_met_in_memory_workers_%d" % ow["workers"]) else "not met")
                     if ow else "")
                  + f"; >= {t['speedup_vs_pyfmaps_target']:.0f}x faster than pyfmaps: serially "
                  + ("–" if t["speedup_vs_pyfmaps_met"] is None else ("met" if t["speedup_vs_pyfmaps_met"] else "not met"))
                  + (f", with {ow['workers']} workers "
                     + ("met" if t.get("speedup_vs_pyfmaps_met_workers_%d" % ow["workers"]) else "not met")
                     if ow and pf else "")
                  + ("" if t.get("applies", True) else " (quick sizes: targets do not apply)")
                  + _store_sentence(c, t)
                  + (f". Agreement with pyfmaps: base eigenvalues to {c['agreement']['base_eigenvalues_max_rel_diff']:.1e} "
                     f"(relative), first area-difference spectrum to "
                     f"{c['agreement'].get('first_area_spectrum_max_abs_diff', float('nan')):.1e}."
                     if c.get("agreement") else "."),
                  ""]
    c = cases.get("parallel")
    if c and "error" not in c:
        cf = c["config"]
        lines += [f"**Parallel** — `{cf['option']}`, {cf['n_shapes']} shapes x {cf['n_vertices']} vertices, "
                  f"{cf['workers']} workers; backend: {c['backend']}"
                  + (f" — library error: `{c['library_error'][:160]}`" if c.get("library_error") else ""), "",
                  "| mode | total (s) | per shape (s) | speedup vs serial | note |", "|---|---:|---:|---:|---|"]
        for mname, m in c["modes"].items():
            note = (f"cluster start {_f(m['cluster_startup_s'])} s not included" if "cluster_startup_s" in m
                    else "pool start-up included" if mname.startswith("processes") else "")
            lines.append(f"| {mname} | {_f(m['total_s'])} | {_f(m['per_shape_s'])} | {_f(m['speedup_vs_serial'])} | "
                         f"{note} |")
        lines.append("")
    elif c:
        lines += [f"**parallel**: failed: `{c['error'][:200]}`", ""]
    c = cases.get("scale_vertices")
    if c and "error" not in c:
        lines += [f"**Scaling with vertex count** — one pair, `{c['config']['option']}`, k={c['config']['k']}, "
                  "fresh process per point", "",
                  "| vertices | end to end (s) | eigenpairs (s) | eigen floor (s) | eigenpairs / floor | "
                  "peak RSS (MiB) | RSS above imports (MiB) |",
                  "|---:|---:|---:|---:|---:|---:|---:|"]
        for p in c["points"]:
            e, fl = p["stages_s"]["eigenpairs"], p["eigen_floor"]["total_s"]
            lines.append(f"| {p['n_vertices']} | {_f(p['end_to_end_s'])} | {_f(e)} | {_f(fl)} | {_f(e / fl)} | "
                         f"{_f(p['peak_rss_mb'], 0)} | {_f(p['peak_rss_delta_mb'], 0)} |")
        lines.append("")
    elif c:
        lines += [f"**scale_vertices**: failed: `{c['error'][:200]}`", ""]
    c = cases.get("scale_collection")
    if c and "error" not in c:
        lines += [f"**Scaling with collection size** — {c['config']['n_vertices_actual']} vertices, "
                  f"`{c['config']['option']}`, k={c['config']['k']}, fresh process per point", "",
                  "| shapes | end to end (s) | per shape (ms) | load (s) | operators (s) | eigenpairs (s) | "
                  "maps+differences (s) | PCA (s) | peak RSS (MiB) |",
                  "|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
        for p in c["points"]:
            s = p["stages_s"]
            lines.append(f"| {p['n_shapes']} | {_f(p['end_to_end_s'])} | {_f(1e3 * p['per_shape_s'])} | "
                         f"{_f(s['load'])} | {_f(s['operators'])} | {_f(s['eigenpairs'])} | "
                         f"{_f(s['maps'] + s['differences'])} | {_f(s['pca'])} | {_f(p['peak_rss_mb'], 0)} |")
        lines.append("")
    elif c:
        lines += [f"**scale_collection**: failed: `{c['error'][:200]}`", ""]
    return "\n".join(lines).rstrip() + "\n"


def _store_sentence(c, t) -> str:
    st = c.get("store")
    if not st:
        return ""
    if "error" in st:
        return f"; `compute_store`: failed (`{st['error'][:160]}`)"
    w = next(k for k in st if k.startswith("processes_"))
    n = w.split("_", 1)[1]
    met = t.get(f"end_to_end_met_workers_{n}")
    rp = c.get("ratio_pyfmaps_over_ours", {}).get(f"end_to_end_{w}")
    pmet = t.get(f"speedup_vs_pyfmaps_met_{w}")
    return (f"; through `shapediffs.parallel.compute_store` (`shapediffs compute`, end to end from the files "
            f"into a store, no PCA): {_f(st['serial']['total_s'])} s serial, **{_f(st[w]['total_s'])} s with "
            f"--workers {n}** ({_f(st[w].get('speedup_vs_serial'))}x), target < {t['end_to_end_target_s']:.0f} s "
            f"with {n} workers: {'met' if met else 'not met'}"
            + ("" if rp is None else
               f"; pyfmaps (serial, in memory) / `shapediffs compute --workers {n}`: **{_f(rp)}x** "
               f"(>= {t['speedup_vs_pyfmaps_target']:.0f}x: {'met' if pmet else 'not met'})"))


PLACEHOLDER = "(run `python benchmarks/run.py` to fill)\n"


def write_docs_table(table: str, path: Path = DOCS) -> None:
    from shapediffs._atomic import atomic_open

    text = path.read_text() if path.exists() else f"# Benchmarks\n\n{BEGIN}\n{END}\n"
    if BEGIN not in text or END not in text:
        text = text.rstrip() + f"\n\n{BEGIN}\n{END}\n"
    head, rest = text.split(BEGIN, 1)
    _, tail = rest.split(END, 1)
    with atomic_open(path) as fh:
        fh.write(f"{head}{BEGIN}\n{table}{END}{tail}")


# ---------------------------------------------------------------------------
# main
# ---------------------------------------------------------------------------


def _json_default(o):
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, Path):
        return str(o)
    raise TypeError(type(o))


def write_results(path, results) -> None:
    from shapediffs._atomic import atomic_open

    with atomic_open(path) as fh:
        json.dump(results, fh, indent=2, default=_json_default)
        fh.write("\n")


def parse_args(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter,
                                 epilog="cases: " + ", ".join(CASES))
    ap.add_argument("--quick", action="store_true", help="tiny versions of every case (smoke test, < 1 minute)")
    ap.add_argument("--out", type=Path, default=None,
                    help="results JSON (default benchmarks/results/latest.json; quick.json with --quick)")
    ap.add_argument("--only", nargs="+", choices=CASES, metavar="CASE", help=f"run only these ({', '.join(CASES)})")
    ap.add_argument("--docs", choices=("auto", "yes", "no"), default="auto",
                    help="rewrite the table in docs/benchmarks.md (auto: on full runs of every case)")
    ap.add_argument("--table-from", type=Path, metavar="JSON", help="only rewrite the docs table from a results file")
    ap.add_argument("--solver", default="auto", help="eigen-solver method for lb_basis (default auto)")
    ap.add_argument("--no-pyfmaps", action="store_true", help="skip the pyfmaps side of paper_a / paper_b")
    ap.add_argument("--pyfmaps-sample", type=int, default=None,
                    help="time pyfmaps' per-member eigen-solves on this many members and scale (0: all; "
                         "default 16 for paper_a, all for paper_b)")
    ap.add_argument("--parallel-shapes", type=int, default=None,
                    help="shapes of the paper_a collection used by the parallel case (default 32)")
    ap.add_argument("--parallel-internal", action="store_true",
                    help="parallel case: use the benchmark's own process pool / Dask map, not shapediffs.parallel")
    ap.add_argument("--blas-threads", type=int, default=None, metavar="N",
                    help="limit BLAS/OpenMP to N threads in the benchmark processes (threadpoolctl; default: "
                         "the libraries' own default, usually one per core)")
    ap.add_argument("--point-timeout", type=float, default=900.0, help="seconds allowed per scaling point")
    ap.add_argument("--keep-meshes", type=Path, default=None, help="write the generated meshes here and keep them")
    ap.add_argument("--_point", help=argparse.SUPPRESS)
    return ap.parse_args(argv)


def main(argv=None) -> int:
    args = parse_args(argv)
    if args._point:
        res = run_point(json.loads(args._point))
        print("BENCH_POINT " + json.dumps(res, default=_json_default), flush=True)
        return 0
    if args.table_from:
        results = json.loads(args.table_from.read_text())
        write_docs_table(render_table(results))
        log(f"wrote the table of {DOCS} from {args.table_from}")
        return 0
    out = args.out or (HERE / "results" / ("quick.json" if args.quick else "latest.json"))
    cases = list(args.only or CASES)
    cfgs = QUICK if args.quick else FULL
    _SOLVER["requested"] = args.solver
    _limit_blas(args.blas_threads)
    warnings.filterwarnings("ignore", category=DeprecationWarning)
    argv_shown = sys.argv[1:] if argv is None else list(argv)
    results = {
        "schema": 1,
        "command": "python benchmarks/run.py" + ("" if not argv_shown else " " + shlex.join(argv_shown)),
        "started": _dt.datetime.now().astimezone().isoformat(timespec="seconds"),
        "quick": bool(args.quick),
        "machine": machine_info(),
        "targets": TARGETS,
        "eigensolver": None,
        "blas_threads": args.blas_threads or "library default",
        "loadavg_start": loadavg(),
        "cases": {},
    }
    t_start = time.perf_counter()
    tmp_ctx = (contextlib.nullcontext(str(args.keep_meshes)) if args.keep_meshes
               else tempfile.TemporaryDirectory(prefix="shapediffs-bench-"))
    cache: dict = {}
    failed = []
    with tmp_ctx as tmp:
        for name in cases:
            t0 = time.perf_counter()
            log(f"=== {name} ===")
            try:
                if name in ("paper_a", "paper_b"):
                    r = case_paper(name, cfgs[name], tmp, cache, args)
                elif name == "parallel":
                    r = case_parallel(cfgs[name], tmp, cache, args)
                elif name == "scale_vertices":
                    r = case_scale_vertices(cfgs[name], tmp, args)
                else:
                    r = case_scale_collection(cfgs[name], tmp, args)
            except Exception as exc:  # keep the other cases' results
                import traceback

                traceback.print_exc()
                r = {"error": f"{type(exc).__name__}: {exc}"}
                failed.append(name)
            r["case_wall_s"] = _r(time.perf_counter() - t0)
            results["cases"][name] = r
            results["wall_s"] = _r(time.perf_counter() - t_start)
            results["loadavg_end"] = loadavg()
            results["eigensolver"] = {"requested": _SOLVER["requested"],
                                      "used": _SOLVER["used"] or _SOLVER["requested"],
                                      "methods": _SOLVER.get("methods", {})}
            write_results(out, results)  # after every case: a partial run keeps what it measured
    log(f"wrote {out} ({results['wall_s']:.0f} s)")
    write_docs = args.docs == "yes" or (args.docs == "auto" and not args.quick and not args.only)
    if write_docs:
        write_docs_table(render_table(results))
        log(f"wrote the table of {DOCS}")
    print(render_table(results))
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
