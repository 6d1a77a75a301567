"""The spectrum-slicing path (``method="slice"``): shift-invert ARPACK band by band
with inertia checks at the edges (docs/eigensolver.md)."""

from __future__ import annotations

import math
import time

import numpy as np
import scipy.linalg as la
import scipy.sparse as sp
import scipy.sparse.linalg as sla

from .factor import ShiftedLDL, SPDSolver
from .pencil import EPS, orthonormalize

SLICE_BAND = 40  # target number of eigenvalues per band (tuned, see bench)

SLICE_LOOKAHEAD = 6  # extra eigenvalues per band: room to put the edge in a gap


def slice_edge(th, res, lo):
    """``j`` (keep ``th[:j]``) at the widest separating gap with ``j >= lo``.

    A gap ``th[j] - th[j-1]`` separates clusters when it exceeds both a
    relative ``1e-6`` and four times the two residuals (as in
    :func:`cluster_end`); ``None`` when no such gap exists in the window.
    """
    m = th.size
    scale = max(abs(th[-1]), np.finfo(float).tiny)
    best, best_gap = None, -1.0
    for j in range(max(lo, 1), m):
        gap = th[j] - th[j - 1]
        need = max(1e-6 * scale, 4.0 * (res[j] + res[j - 1]))
        if gap > need and gap > best_gap:
            best, best_gap = j, gap
    return best


def orth_band(P, Ys, Yb):
    """Orthonormalise a new band against the accepted ones and within itself.

    Eigenvectors of eigenvalues separated by a gap ``g`` are orthogonal only
    up to ~ residual / ``g`` (an edge between two sub-clusters of a sphere
    multiplet: ~1e-8), ARPACK's vectors within a band to ~1e-15.  Block
    classical Gram-Schmidt against all previous bands (twice), Cholesky QR
    (twice) and a Rayleigh-Ritz step inside the band (so that the pairs stay
    Ritz pairs: mixing by ~1e-8 across a band of width ~0.2 lam_k would
    otherwise raise their residuals).  Returns ``(theta, Y, res, deviation)``.
    """
    Yb = np.array(Yb, order="F", copy=True)
    dev = 0.0
    if Ys:
        Qp = Ys[0] if len(Ys) == 1 else np.hstack(Ys)
        for it in range(2):
            Cb = Qp.T @ Yb
            if it == 0:
                dev = float(np.abs(Cb).max())
            Yb -= Qp @ Cb
    for it in range(2):
        G = Yb.T @ Yb
        if it == 0:
            dev = max(dev, float(np.abs(G - np.eye(G.shape[0])).max()))
        try:
            Rc = la.cholesky(0.5 * (G + G.T), lower=False)
        except la.LinAlgError:
            Yb = orthonormalize(Yb)
            break
        Yb = la.solve_triangular(Rc, Yb.T, trans="T", lower=False).T
    # Rayleigh-Ritz inside the band; divide and conquer keeps the rotation
    # orthogonal to ~1e-16 (MRRR, eigh's default, loses ~1e-14 on clusters)
    CY = P.C(Yb)
    H = Yb.T @ CY
    th, U = la.eigh(0.5 * (H + H.T), driver="evd")
    Yb = Yb @ U
    return th, Yb, P.residual_norms(Yb, th), dev


def slice_solve(P, W, d, k, normC, tol, seed, timer, info, force_refine=False):
    """Spectrum slicing (docs/eigensolver.md), bands of ``SLICE_BAND`` + ``SLICE_LOOKAHEAD`` values.

    ``force_refine``: one step of iterative refinement in every shifted band's
    solves (otherwise only where an edge's ``LDL^T`` has a large backward error).

    Returns ``(theta, Y, res, cert_ok)`` with ``theta`` ascending (``k' >= k``
    values, the last band's edge in a gap after the k-th cluster), ``Y``
    orthonormal in the symmetric form, or ``None`` (reason in
    ``info["slice_failure"]``).
    """
    n = P.n
    band = int(SLICE_BAND)
    look = int(SLICE_LOOKAHEAD)
    rng = np.random.default_rng(seed)
    sd = P.sd
    nb = max(1, int(round((k + look) / band)))
    mb = int(math.ceil(k / nb))
    sig0 = -1e-8 * normC  # W - sig0 A is SPD: Cholesky for the first band
    t0 = time.perf_counter()
    spd = SPDSolver((W - sig0 * sp.diags(d)).tocsr())
    timer.add("factor", time.perf_counter() - t0)
    info["n_factorizations"] = info.get("n_factorizations", 0) + 1
    info["cholesky_backend"] = spd.backend
    t0 = time.perf_counter()
    ldl = ShiftedLDL(W, d)
    timer.add("edge_factor", time.perf_counter() - t0)
    solve, sigma, cur = spd.solve, sig0, None
    refine = False
    # residual the factorisations must allow (tol relative to ~ lambda_k)
    lam_weyl = 4.0 * math.pi * k / float(d.sum())
    r_target_floor = 1e3 * EPS * normC
    c = 0  # eigenvalues accepted so far (= inertia count at the current edge)
    thetas, Ys, ress = [], [], []
    Qt = None  # previous band (rows), deflated from the operator
    bands = []
    nsolve = [0]
    edge = None
    orth_dev = 0.0
    while True:
        remaining = k - c
        last = remaining <= mb + look // 2
        want = (remaining if last else mb) + look
        accepted = None
        r_target = max(tol * max(sigma, 0.5 * lam_weyl), r_target_floor)
        for attempt in range(3):
            if want > n - c - 2:
                info["slice_failure"] = "problem too small for slicing"
                return None
            ncv = min(n - 1, (2 if attempt == 0 else 3) * want + 1)

            def mv(y, solve=solve, Qt=Qt, refine=refine, sigma=sigma):
                nsolve[0] += 1
                y = np.ravel(y)
                if Qt is not None:
                    y = y - Qt.T @ (Qt @ y)
                b = np.ascontiguousarray(sd * y)
                x = solve(b)
                if refine:  # one step of iterative refinement
                    nsolve[0] += 1
                    x += solve(b - (W @ x - sigma * (d * x)))
                return sd * x

            T = sla.LinearOperator((n, n), matvec=mv, dtype=float)
            v0 = rng.standard_normal(n)
            if Qt is not None:
                v0 -= Qt.T @ (Qt @ v0)
            t0 = time.perf_counter()
            ns0 = nsolve[0]
            try:
                mu, Y = sla.eigsh(T, want, which="LM" if Qt is None else "LA", ncv=ncv, v0=v0, tol=0.0)
            except (sla.ArpackNoConvergence, sla.ArpackError) as exc:
                timer.add("arpack", time.perf_counter() - t0)
                bands.append(dict(sigma=float(sigma), want=int(want), ncv=int(ncv), error=type(exc).__name__))
                continue
            timer.add("arpack", time.perf_counter() - t0)
            t0 = time.perf_counter()
            th, Y, res = P.ritz_pairs(Y)
            j = slice_edge(th, res, remaining if last else want - look)
            if not last:
                # an edge very close to an eigenvalue makes the next band's
                # shift-invert operator ill-conditioned (less accurate pairs
                # at the far end of that band): when the look-ahead holds no
                # gap of at least a third of the mean spacing (inside a
                # multiplet), search the upper half of the band as well
                spacing = (th[-1] - th[0]) / max(th.size - 1, 1)
                if j is None or th[j] - th[j - 1] < spacing / 3.0:
                    j2 = slice_edge(th, res, max(1, want // 2))
                    if j2 is not None and (j is None or th[j2] - th[j2 - 1] > 2.0 * (th[j] - th[j - 1])):
                        j = j2
            timer.add("rayleigh_ritz", time.perf_counter() - t0)
            rec = dict(sigma=float(sigma), want=int(want), ncv=int(ncv), n_solves=int(nsolve[0] - ns0))
            if j is None:  # a cluster wider than the look-ahead: ask for more
                rec["error"] = "no gap in the look-ahead"
                bands.append(rec)
                want += 2 * look
                continue
            nxt = 0 if cur is None else 1 - cur
            # the next band's solves use this factorisation: its backward error
            # ||E|| shows up as a residual ~ 0.4 ||E|| of the next band's pairs.
            # pivot growth varies erratically with the shift: try two more
            # points of the gap before resorting to iterative refinement.
            cand = None
            for frac in (0.5, 0.35, 0.65):
                tau = float(th[j - 1] + frac * (th[j] - th[j - 1]))
                t0 = time.perf_counter()
                cnt, eps, solve_next = ldl.factor(tau, rng, nxt)
                timer.add("edge_factor", time.perf_counter() - t0)
                info["n_factorizations"] = info.get("n_factorizations", 0) + 1
                if cnt is None:
                    continue
                if cand is None or eps < cand[1]:
                    cand = (cnt, eps, frac)
                if last or eps <= r_target:
                    break
            if cand is not None and cand[2] != frac:  # re-factor the best one
                cnt, _, frac = cand
                tau = float(th[j - 1] + frac * (th[j] - th[j - 1]))
                t0 = time.perf_counter()
                cnt, eps, solve_next = ldl.factor(tau, rng, nxt)
                timer.add("edge_factor", time.perf_counter() - t0)
                info["n_factorizations"] = info.get("n_factorizations", 0) + 1
            rnorm = float(np.sqrt(np.sum(res[:j] ** 2)))
            rec.update(accepted=int(j), edge=tau, count=cnt, expected=int(c + j), ldl_backward_error=float(eps))
            bands.append(rec)
            margin_ok = (th[j - 1] + rnorm + 10 * eps < tau) and (tau + 10 * eps < th[j])
            if cnt is not None and cnt == c + j and margin_ok:
                accepted = (th, Y, res, j, tau, cnt, eps, solve_next, nxt)
                rec["refine_next"] = bool(eps > r_target)
                break
            # an eigenvalue was missed (or the edge is unsafe): new start vector,
            # larger subspace
        if accepted is None:
            info["slice_failure"] = "band rejected by the inertia count"
            info["slice_bands"] = bands
            return None
        th, Y, res, j, tau, cnt, eps, solve, cur = accepted
        refine = eps > r_target or force_refine
        t0 = time.perf_counter()
        thb, Yb, resb, dev = orth_band(P, Ys, Y[:, :j])
        timer.add("orth", time.perf_counter() - t0)
        orth_dev = max(orth_dev, dev)
        thetas.append(thb)
        Ys.append(Yb)
        ress.append(resb)
        c = cnt
        sigma = tau
        Qt = np.ascontiguousarray(Yb.T)
        if last:
            edge = dict(tau=tau, count=cnt, eps=eps, hi=float(th[j]), hi_res=float(res[j]))
            break
    info["slice_bands"] = bands
    info["n_bands"] = len(thetas)
    info["orth_deviation"] = orth_dev
    info["n_solves"] = info.get("n_solves", 0) + int(nsolve[0])
    th = np.concatenate(thetas)
    Y = np.hstack(Ys)
    res = np.concatenate(ress)
    # completeness certificate at the last edge (its factorisation is there)
    kp = th.size
    rnorm = float(np.sqrt(np.sum(res**2)))
    cert = dict(
        expected=int(kp),
        residual_bound=rnorm,
        tau=edge["tau"],
        count=edge["count"],
        ldl_backward_error=float(edge["eps"]),
    )
    ok = (
        edge["count"] == kp
        and th[-1] + rnorm + 10 * edge["eps"] < edge["tau"]
        and edge["tau"] + 10 * edge["eps"] < edge["hi"]
    )
    cert["passed"] = bool(ok)
    info["certificate"] = cert
    return th, Y, res, bool(ok)
