"""The entry point :func:`eigs_laplacian`: method choice, reference paths, acceptance."""

from __future__ import annotations

import math
import time
import warnings

import numpy as np
import scipy.linalg as la
import scipy.sparse as sp
import scipy.sparse.linalg as sla

from .._deprecation import renamed_argument
from .certificate import certify_inertia, cluster_end
from .krylov import krylov_solve, warm_krylov
from .pencil import (
    EPS,
    Pencil,
    Timer,
    mass_diagonal,
    norm_estimate,
    orthonormalize,
    rayleigh_ritz,
)
from .result import finish
from .slicing import slice_solve

SLICE_AUTO_MAX_K = 48  # "auto" picks slice for k below this, krylov above


def solve_eigsh(W, d, k, seed, normC):
    """The reference: ARPACK shift-invert at ``sigma = -1e-8 ||C||``; ``(lam, X)`` ascending."""
    n = W.shape[0]
    sigma = -1e-8 * normC
    rng = np.random.default_rng(seed)
    v0 = rng.standard_normal(n)
    ev, V = sla.eigsh(W.tocsc(), k, M=sp.diags(d).tocsc(), sigma=sigma, which="LM", v0=v0)
    order = np.argsort(ev)
    return ev[order], V[:, order]


def solve_dense(W, d, k):
    """LAPACK on the dense symmetric form; ``(lam, X)`` ascending."""
    s = 1.0 / np.sqrt(d)
    C = W.toarray() * s[:, None] * s[None, :]
    C = 0.5 * (C + C.T)
    ev, Y = la.eigh(C, subset_by_index=[0, k - 1])
    return ev, Y * s[:, None]


def auto_choice(n, k, warm=False):
    """The method ``"auto"`` runs for an (n, k) problem."""
    if n <= 1200 or k > n // 4:
        return "dense"
    if warm:  # only the krylov path uses a warm start
        return "krylov"
    # crossover measured by benchmarks/bench_eigensolve.py (docs/eigensolver.md)
    return "slice" if k < SLICE_AUTO_MAX_K else "krylov"


def eigs_laplacian(
    W, A, k, *, solver="auto", tol=1e-10, warm_start=None, seed=0, certify=None, blas_threads=1, method=None
):
    """The ``k`` smallest eigenpairs of ``W phi = lam A phi`` (docs/eigensolver.md).

    Parameters
    ----------
    W : (n, n) sparse symmetric PSD matrix.
    A : (n, n) sparse diagonal positive matrix (or its diagonal as an array).
    k : int
        Number of eigenpairs, ``1 <= k < n``.
    solver : {"auto", "slice", "krylov", "eigsh", "dense"}
        The method (docs/eigensolver.md); :attr:`EigenResult.method` says which ran.
    tol : float
        Relative residual target (definition in docs/eigensolver.md).
    warm_start : (n, k') array, optional
        Approximate eigenvectors (``k' > k``), used by the krylov path.
    seed : int
        Seed of the random starting blocks (results are deterministic).
    certify : bool, optional
        Run the inertia completeness certificate.  Default: True for the
        krylov and slice paths (where it is part of the method), False for
        eigsh/dense.  ``certify=False`` lets slice accept an uncertified result.
    blas_threads : int or None
        Cap on BLAS threads while the krylov and slice paths run (``None``:
        leave BLAS alone); their dense work is in blocks of 16-64 columns,
        where threads cost more than they give.
    method : str, optional
        Deprecated name of ``solver``.

    Returns
    -------
    EigenResult
    """
    method = renamed_argument(solver, method, old="method", new="solver", default="auto", where="eigs_laplacian")
    n = W.shape[0]
    resolved = auto_choice(n, int(k), warm_start is not None) if method == "auto" else method
    kwargs = dict(method=method, tol=tol, warm_start=warm_start, seed=seed, certify=certify)
    if blas_threads and resolved in ("krylov", "slice"):
        from threadpoolctl import threadpool_limits

        with threadpool_limits(blas_threads, user_api="blas"):
            return _eigs_laplacian(W, A, k, **kwargs)
    return _eigs_laplacian(W, A, k, **kwargs)


def _eigs_laplacian(W, A, k, *, method="auto", tol=1e-10, warm_start=None, seed=0, certify=None):
    """:func:`eigs_laplacian` with BLAS threads as they are."""
    t_start = time.perf_counter()
    timer = Timer()
    if not sp.issparse(W):
        W = sp.csr_matrix(np.asarray(W, dtype=float))
    W = sp.csr_matrix(W, dtype=float)
    n = W.shape[0]
    if W.shape != (n, n):
        raise ValueError("W must be square")
    d = mass_diagonal(A, n)
    k = int(k)
    if not 1 <= k < n:
        raise ValueError(f"need 1 <= k < n (k={k}, n={n})")
    if method not in ("auto", "krylov", "slice", "eigsh", "dense"):
        raise ValueError(f"unknown method {method!r}")
    P = Pencil(W, d)
    normC = norm_estimate(W, d)
    info = dict(n=n, k=k, requested=method, n_solves=0, n_factorizations=0)
    rng = np.random.default_rng(seed + 7919)

    if method == "auto":
        method = auto_choice(n, k, warm_start is not None)

    def ref_path(name, reason=None):
        t0 = time.perf_counter()
        if name == "dense":
            lam, X = solve_dense(W, d, k)
        else:
            lam, X = solve_eigsh(W, d, k, seed, normC)
            info["n_factorizations"] += 1
        timer.add(name, time.perf_counter() - t0)
        Y = X * P.sd[:, None]
        res = P.residual_norms(Y, lam)
        if reason is not None:
            info["fallback"] = reason
        do_cert = certify if certify is not None else False
        if do_cert:
            kp = cluster_end(lam, k - 1, res) if k >= 2 else None
            # for the reference paths we can only certify up to the last
            # well separated gap below k
            if kp is not None and kp < k:
                ok, cert = certify_inertia(W, d, lam, res, kp, rng, timer)
                info["certificate"] = cert
                info["certified"] = ok
        label = name if reason is None else f"{name}(fallback)"
        return finish(lam, Y, res, k, P, label, info, timer, t_start, tol)

    if method in ("eigsh", "dense"):
        return ref_path(method)

    floor = 1e3 * EPS * normC
    info["normC_bound"] = normC

    def tol_eff_for(lamk):
        return max(tol, floor / max(lamk, np.finfo(float).tiny))

    # --- slice path -----------------------------------------------------------
    if method == "slice":
        do_cert = True if certify is None else bool(certify)
        out = slice_solve(P, W, d, k, normC, tol, seed, timer, info)
        why = info.get("slice_failure")
        if out is not None:
            th, Y, res, cert_ok = out
            lamk = abs(th[k - 1])
            te = tol_eff_for(lamk)
            info["tol_effective"] = te
            info["certified"] = cert_ok
            if float(res[:k].max()) / max(lamk, np.finfo(float).tiny) > te:
                why = "residual"
            elif do_cert and not cert_ok:
                why = "inertia certificate failed"
            else:
                return finish(th, Y, res, k, P, "slice", info, timer, t_start, tol)
        warnings.warn(f"eigs_laplacian: slice path failed ({why}); falling back to eigsh", RuntimeWarning, stacklevel=2)
        return ref_path("eigsh", reason=f"slice failed: {why}")

    # --- krylov path --------------------------------------------------------
    do_cert = True if certify is None else bool(certify)

    def accept(th, Y, res, label):
        kwant_local = min(th.size - 1, k + max(4, int(math.ceil(0.03 * k))))
        lamk = abs(th[k - 1])
        te = tol_eff_for(lamk)
        info["tol_effective"] = te
        if float(res[:k].max()) / max(lamk, np.finfo(float).tiny) > te:
            return None, "residual"
        kp = cluster_end(th, k, res)
        if kp is None or kp > kwant_local:
            return None, "no gap after the k-th eigenvalue"
        if float(res[:kp].max()) / max(lamk, np.finfo(float).tiny) > te:
            return None, "residual (cluster)"
        if do_cert:
            ok, cert = certify_inertia(W, d, th, res, kp, rng, timer)
            info["certificate"] = cert
            info["certified"] = ok
            if not ok:
                return None, "inertia certificate failed"
        else:
            info["certified"] = False
        return finish(th, Y, res, k, P, label, info, timer, t_start, tol), None

    lam_hint = None
    warm_label = None
    if warm_start is not None:
        t0 = time.perf_counter()
        Xw = np.asarray(warm_start, dtype=float)
        if Xw.ndim != 2 or Xw.shape[0] != n:
            raise ValueError(f"warm_start must have shape (n, k'), got {Xw.shape}")
        Xw = Xw[:, np.all(np.isfinite(Xw), axis=0)]
        info["warm"] = {"columns": int(Xw.shape[1])}
        if Xw.shape[1] > k:
            Y0 = orthonormalize(Xw * P.sd[:, None])
            th, Y, res = rayleigh_ritz(P, Y0)
            timer.add("warm_rr", time.perf_counter() - t0)
            lamk = abs(th[k - 1]) if th.size >= k else np.nan
            wres = float(res[:k].max() / max(lamk, 1e-300)) if th.size > k else np.inf
            info["warm"]["rr_residual"] = wres
            if th.size > k:
                info["tol_effective"] = tol_eff_for(lamk)
                out, why = accept(th, Y, res, "krylov(warm: Rayleigh-Ritz)")
                if out is not None:
                    info["warm"]["outcome"] = "accepted after Rayleigh-Ritz"
                    return out
                # the Ritz values are upper bounds: a safe hint for the cut
                if np.isfinite(lamk) and lamk > 0 and wres < 0.1:
                    lam_hint = float(lamk)
                if wres <= 1e-3:
                    info["tol_effective"] = tol_eff_for(lamk)
                    out = warm_krylov(P, W, d, Y, k, wres, info["tol_effective"], seed, timer, info, lam_hint)
                    why = info.get("krylov_failure", "warm Krylov failed")
                    if out is not None:
                        res_ok, why = accept(*out, "krylov(warm: filtered step)")
                        if res_ok is not None:
                            info["warm"]["outcome"] = "accepted after warm filtered step"
                            return res_ok
                    warm_label = "krylov(warm start failed: cold solve)"
                    info["warm"]["outcome"] = f"warm step rejected ({why}); cold solve"
                else:
                    warm_label = "krylov(warm start rejected: cold solve)"
                    info["warm"]["outcome"] = f"rejected (residual {wres:.2e}, {why}); cold solve"
        else:
            warm_label = "krylov(warm start too narrow: cold solve)"
            info["warm"]["outcome"] = "ignored: needs more than k columns"

    label = warm_label or "krylov"
    attempts = [dict(block=None, seed=seed), dict(block=32, seed=seed + 1)]
    why = None
    for i, att in enumerate(attempts):
        info["tol_effective"] = tol_eff_for(lam_hint) if lam_hint else tol_eff_for(4 * math.pi * k / d.sum())
        out = krylov_solve(
            W, d, k, info["tol_effective"], att["seed"], timer, info, block=att["block"], lam_hint=lam_hint
        )
        if out is None:
            why = info.get("krylov_failure", "krylov failed")
            continue
        res_ok, why = accept(*out, label if i == 0 else label + "(retry)")
        if res_ok is not None:
            return res_ok
        info.setdefault("krylov_rejections", []).append(why)
    warnings.warn(f"eigs_laplacian: krylov path failed ({why}); falling back to eigsh", RuntimeWarning, stacklevel=2)
    return ref_path("eigsh", reason=f"krylov failed: {why}")
