"""Micro-benchmark of shapediffs.eigensolve: eigsh (ARPACK) vs the filtered block
Krylov method vs spectrum slicing (band-wise shift-invert ARPACK), plus the
krylov floor (one factorisation + the triangular solves the krylov path
performed) and the method ``auto`` picks.

    python benchmarks/bench_eigensolve.py [--out benchmarks/results/eigensolve.json]
        [--ks 64,192,200] [--repeat 3] [--blas-threads 1] [--quick]

Meshes: a randomly perturbed torus at n ~ 6.5K and ~ 14K (trimesh), and FAUST
tr_reg_000 (n = 5K) when /work/shared/data/FAUST_r5k_BCICP is present.
Times are the best of ``--repeat`` rounds, the methods interleaved within each
round (the machine is shared: load drifts); BLAS threads are limited with
threadpoolctl (default 1: on a shared 2-core machine spinning OpenBLAS threads
make ARPACK's BLAS-2 work erratic) and reported in the JSON.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import tempfile
import time

import numpy as np
import scipy
import scipy.sparse as sp

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", "src"))

from shapediffs import eigensolve as es  # noqa: E402
from shapediffs.eigensolve.factor import SPDSolver  # noqa: E402
from shapediffs.eigensolve.solve import auto_choice  # noqa: E402

FAUST = "/work/shared/data/FAUST_r5k_BCICP/tr_reg_000.off"


def cot_mass(V, F):
    V = np.asarray(V, float)
    F = np.asarray(F, np.int64)
    n = len(V)
    i0, i1, i2 = F[:, 0], F[:, 1], F[:, 2]
    e0, e1, e2 = V[i2] - V[i1], V[i0] - V[i2], V[i1] - V[i0]
    dbl = np.linalg.norm(np.cross(e1, e2), axis=1)
    cot = lambda a, b: -(a * b).sum(1) / dbl  # noqa: E731
    c0, c1, c2 = cot(e1, e2), cot(e2, e0), cot(e0, e1)
    rows = np.concatenate([i1, i2, i2, i0, i0, i1])
    cols = np.concatenate([i2, i1, i0, i2, i1, i0])
    w = 0.5 * np.concatenate([c0, c0, c1, c1, c2, c2])
    Wo = sp.coo_matrix((w, (rows, cols)), shape=(n, n)).tocsr()
    W = sp.diags(np.asarray(Wo.sum(1)).ravel()) - Wo
    m = np.bincount(F.ravel(), weights=np.repeat(dbl / 6, 3), minlength=n)
    return sp.csr_matrix(W), sp.diags(m).tocsr()


def meshes(quick=False):
    import trimesh

    out = []
    rng = np.random.default_rng(0)
    sizes = [(100, 65)] if quick else [(100, 65), (200, 70)]
    for ma, mi in sizes:
        m = trimesh.creation.torus(1.0, 0.4, major_sections=ma, minor_sections=mi)
        V = m.vertices + 2e-3 * rng.standard_normal(m.vertices.shape)
        out.append((f"torus_{len(V)}", *cot_mass(V, m.faces)))
    if os.path.exists(FAUST):
        m = trimesh.load(FAUST, process=False)
        out.append((f"faust_{len(m.vertices)}", *cot_mass(m.vertices, m.faces)))
    return out


METHODS = ("eigsh", "krylov", "slice")


def interleaved(W, A, k, repeat):
    """Best time and result of each method, methods interleaved per round."""
    best = {m: (np.inf, None) for m in METHODS}
    for _ in range(repeat):
        for m in METHODS:
            t0 = time.perf_counter()
            r = es.eigs_laplacian(W, A, k, solver=m)
            dt = time.perf_counter() - t0
            if dt < best[m][0]:
                best[m] = (dt, r)
    return best


def best_of(fn, repeat):
    best, res = np.inf, None
    for _ in range(repeat):
        t0 = time.perf_counter()
        r = fn()
        dt = time.perf_counter() - t0
        if dt < best:
            best, res = dt, r
    return best, res


def floor_time(W, A, r, repeat):
    """One Cholesky factorisation + r.info['n_solves'] solves in blocks of 16."""
    sigma = r.info["sigma"]
    d = A.diagonal()
    nsolve = int(r.info["n_solves"])
    B = np.random.default_rng(0).standard_normal((W.shape[0], 16))

    def run():
        s = SPDSolver((W - sigma * sp.diags(d)).tocsr())
        for _ in range(max(1, nsolve // 16)):
            s.solve(B)
        return s.backend

    return best_of(run, repeat)


def compare(r, ref, A):
    lam, lr = r.eigenvalues, ref.eigenvalues
    scale = abs(lr[-1])
    eig = float(np.max(np.abs(lam - lr)) / scale)
    # projector distance on the first kc vectors, kc cut at a gap of lr
    gaps = np.where(np.diff(lr) > 1e-4 * scale)[0]
    kc = int(gaps[-1] + 1) if gaps.size else lr.size
    s = np.linalg.svd(ref.eigenvectors[:, :kc].T @ (A @ r.eigenvectors[:, :kc]), compute_uv=False)
    return eig, float(np.sqrt(max(0.0, 1 - s.min() ** 2)))


def kernels(n, nb=336, b=12, repeat=20):
    """The block Gram-Schmidt kernels of the krylov path, numpy's ``@`` / ``np.linalg.qr`` beside
    the scipy BLAS/LAPACK wrappers it calls (``eigensolve.pencil``): ``Q^T Z`` and ``Z - Q C`` for
    an ``(n, nb)`` basis and an ``(n, b)`` block, the thin QR of the block; best of ``repeat``,
    and the seconds per flop of one Gram-Schmidt pass (the cost model's ``T_FLOP``)."""
    from shapediffs.eigensolve.pencil import gemm_tn, sub_gemm, thin_qr

    rng = np.random.default_rng(0)
    Q = np.asfortranarray(rng.standard_normal((n, nb)))
    Z = np.asfortranarray(rng.standard_normal((n, b)))
    C = Q.T @ Z
    t = {
        "numpy_QtZ_s": best_of(lambda: Q.T @ Z, repeat)[0],
        "numpy_Z_minus_QC_s": best_of(lambda: Z - Q @ C, repeat)[0],
        "numpy_qr_s": best_of(lambda: np.linalg.qr(Z), repeat)[0],
        "scipy_QtZ_s": best_of(lambda: gemm_tn(Q, Z), repeat)[0],
        "scipy_Z_minus_QC_s": best_of(lambda: sub_gemm(Z.copy(order="F"), Q, C), repeat)[0],
        "scipy_qr_s": best_of(lambda: thin_qr(Z), repeat)[0],
    }
    flops = 4.0 * n * nb * b
    t["numpy_s_per_flop"] = (t["numpy_QtZ_s"] + t["numpy_Z_minus_QC_s"]) / flops
    t["scipy_s_per_flop"] = (t["scipy_QtZ_s"] + t["scipy_Z_minus_QC_s"]) / flops
    return dict(n=n, nb=nb, b=b, **t)


def atomic_write_json(path, obj):
    d = os.path.dirname(os.path.abspath(path))
    os.makedirs(d, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=d, suffix=".tmp")
    with os.fdopen(fd, "w") as f:
        json.dump(obj, f, indent=2)
    os.replace(tmp, path)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", default=os.path.join(HERE, "results", "eigensolve.json"))
    ap.add_argument("--ks", default="64,192,200")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--blas-threads", type=int, default=1)
    ap.add_argument("--quick", action="store_true", help="one small mesh only")
    ap.add_argument("--kernels-only", action="store_true", help="only the Gram-Schmidt kernel timings (seconds)")
    args = ap.parse_args(argv)
    from threadpoolctl import threadpool_info, threadpool_limits

    ks = [int(x) for x in args.ks.split(",")]
    rows = []
    with threadpool_limits(args.blas_threads):
        blas = [
            {k: i.get(k) for k in ("internal_api", "num_threads", "version", "architecture")} for i in threadpool_info()
        ]
        kern = kernels(8431)  # the horse poses' size (benchmarks/bench_real.py)
        print(
            "Gram-Schmidt kernels, n={n}, basis {nb}, block {b}: Q^T Z numpy {numpy_QtZ_s:.2e} s / scipy "
            "{scipy_QtZ_s:.2e} s; Z - Q C numpy {numpy_Z_minus_QC_s:.2e} s / scipy {scipy_Z_minus_QC_s:.2e} s; "
            "QR numpy {numpy_qr_s:.2e} s / scipy {scipy_qr_s:.2e} s; s per flop numpy {numpy_s_per_flop:.2e} / "
            "scipy {scipy_s_per_flop:.2e}".format(**kern),
            flush=True,
        )
        for name, W, A in [] if args.kernels_only else meshes(args.quick):
            n = W.shape[0]
            for k in ks:
                best = interleaved(W, A, k, args.repeat)
                (t_ref, ref), (t_kr, kr), (t_sl, sl) = (best[m] for m in METHODS)
                t_fl, backend = floor_time(W, A, kr, args.repeat)
                eig, sub = compare(kr, ref, A)
                eig_sl, sub_sl = compare(sl, ref, A)
                auto = auto_choice(n, k)
                times = dict(eigsh=t_ref, krylov=t_kr, slice=t_sl)
                row = dict(
                    mesh=name,
                    n=n,
                    k=k,
                    eigsh_s=t_ref,
                    krylov_s=t_kr,
                    slice_s=t_sl,
                    floor_s=t_fl,
                    speedup=t_ref / t_kr,
                    slice_speedup=t_ref / t_sl,
                    fastest=min(times, key=times.get),
                    auto=auto,
                    krylov_method=kr.method,
                    slice_method=sl.method,
                    certified=bool(kr.info.get("certified")),
                    slice_certified=bool(sl.info.get("certified")),
                    eig_err_rel=eig,
                    subspace_sin=sub,
                    slice_eig_err_rel=eig_sl,
                    slice_subspace_sin=sub_sl,
                    residual_eigsh=ref.residual,
                    residual_krylov=kr.residual,
                    residual_slice=sl.residual,
                    n_solves=kr.info.get("n_solves"),
                    degree=kr.info.get("degree"),
                    basis_dim=kr.info.get("basis_dim"),
                    slice_n_solves=sl.info.get("n_solves"),
                    slice_bands=sl.info.get("n_bands"),
                    slice_n_factorizations=sl.info.get("n_factorizations"),
                    stages=kr.info.get("seconds"),
                    slice_stages=sl.info.get("seconds"),
                    cholesky_backend=backend,
                )
                rows.append(row)
                print(
                    f"{name} k={k}: eigsh {t_ref:.2f}s krylov {t_kr:.2f}s "
                    f"slice {t_sl:.2f}s (x{t_ref / t_kr:.1f} / x{t_ref / t_sl:.1f}) "
                    f"floor {t_fl:.2f}s auto={auto}",
                    flush=True,
                )
    out = dict(
        benchmark="eigensolve",
        created=time.strftime("%Y-%m-%dT%H:%M:%S"),
        python=platform.python_version(),
        numpy=np.__version__,
        scipy=scipy.__version__,
        blas_threads=args.blas_threads,
        blas=blas,
        cpu_count=os.cpu_count(),
        load_avg=os.getloadavg() if hasattr(os, "getloadavg") else None,
        repeat=args.repeat,
        kernels=kern,
        rows=rows,
    )
    if args.kernels_only:
        print(json.dumps(out, indent=2))
        return
    atomic_write_json(args.out, out)
    print()
    print(
        "| mesh | n | k | eigsh s | krylov s | slice s | fastest | auto | krylov x | slice x "
        "| floor s | solves kr/sl | bands | eig err kr/sl | sin kr/sl | cert kr/sl |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    yn = lambda b: "yes" if b else "no"  # noqa: E731
    for r in rows:
        print(
            f"| {r['mesh']} | {r['n']} | {r['k']} | {r['eigsh_s']:.2f} | {r['krylov_s']:.2f} | "
            f"{r['slice_s']:.2f} | {r['fastest']} | {r['auto']} | {r['speedup']:.1f}x | "
            f"{r['slice_speedup']:.1f}x | {r['floor_s']:.2f} | "
            f"{r['n_solves']}/{r['slice_n_solves']} | {r['slice_bands']} | "
            f"{r['eig_err_rel']:.0e}/{r['slice_eig_err_rel']:.0e} | "
            f"{r['subspace_sin']:.0e}/{r['slice_subspace_sin']:.0e} | "
            f"{yn(r['certified'])}/{yn(r['slice_certified'])} |"
        )
    print(f"\nwritten {args.out}")


if __name__ == "__main__":
    main()
