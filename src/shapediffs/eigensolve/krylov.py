"""The Chebyshev-filtered block Krylov path (``solver="krylov"``, docs/eigensolver.md)."""

from __future__ import annotations

import math
import time

import numpy as np
import scipy.linalg as la
import scipy.linalg.blas as fblas
import scipy.sparse as sp

from .factor import SPDSolver, inertia
from .pencil import EPS, Pencil, gemm_nn, gemm_tn, orthonormalize, rayleigh_ritz, sub_gemm, thin_qr

CUT_MARGIN = (0.12, 0.25, 0.5)  # relative (low, target, high) extra count


def pick_cut(W, d, k, rng, timer, info, lam_hint=None):
    """Find tau_cut with nu(tau_cut) ~ (1 + CUT_MARGIN[1]) k by inertia counts.

    Returns ``(tau_cut, count, nnz)``, ``nnz`` the fill of the last ``LDL^T``
    formed (it predicts the cost of a solve); ``(None, None, 0)`` when no
    count reached the lower target.
    """
    t0 = time.perf_counter()
    area = float(d.sum())
    lo_t = k + max(3, int(math.ceil(CUT_MARGIN[0] * k)))
    hi_t = k + max(14, int(math.ceil(CUT_MARGIN[2] * k)))
    target = k + max(6, int(math.ceil(CUT_MARGIN[1] * k)))
    if lam_hint is not None and lam_hint > 0:
        tau = lam_hint * target / k
    else:
        tau = 4.0 * math.pi * target / area  # Weyl's law (closed surface)
    counts = []
    best = None
    nnz = 0
    for _ in range(8):
        cnt, _eps, fill = inertia(W, d, tau, rng)
        if cnt is None:  # unlucky shift: move a little
            tau *= 1.0 + 1e-3 * (1 + rng.random())
            continue
        nnz = fill
        counts.append((float(tau), int(cnt)))
        if cnt >= lo_t and (best is None or cnt < best[1]):
            best = (tau, cnt)
        if lo_t <= cnt <= hi_t:
            break
        ratio = target / max(cnt, 0.5)
        ratio = min(max(ratio, 0.3), 3.0)
        if cnt < lo_t and best is not None:
            # bracketed: geometric interpolation between best and current
            tau = math.sqrt(tau * best[0])
        else:
            tau *= ratio
    timer.add("cut", time.perf_counter() - t0)
    info["cut_counts"] = counts
    if best is None:
        return None, None, 0
    return float(best[0]), int(best[1]), nnz


def cheb_value(deg, x):
    """The Chebyshev polynomial ``T_deg(x)`` at a scalar ``x``."""
    if abs(x) <= 1:
        return math.cos(deg * math.acos(x))
    return math.cosh(deg * math.acosh(abs(x))) * (1 if x > 0 or deg % 2 == 0 else -1)


def chebyshev_filter(Tapply, X, deg, c, scale):
    """scale * T_deg(2 T / c - I) X (three-term recurrence)."""
    if deg == 1:
        return scale * ((2.0 / c) * Tapply(X) - X)
    X = np.ascontiguousarray(X, dtype=np.float64)  # the solves' layout: every step stays row-major
    y0 = X
    y1 = Tapply(X)
    y1 *= 2.0 / c
    y1 -= X
    for _ in range(deg - 1):
        # y2 = 2 ((2/c) T y1 - y1) - y0 in place, one BLAS pass per term (the factors 2 and 4
        # scale exactly: the same bits as the expression)
        v = np.ascontiguousarray(Tapply(y1)).reshape(-1)
        v = fblas.dscal(4.0 / c, v)
        v = fblas.daxpy(y1.reshape(-1), v, a=-2.0)
        v = fblas.daxpy(y0.reshape(-1), v, a=-1.0)
        y0, y1 = y1, v.reshape(y1.shape)
    y1 *= scale
    return y1


def _monitor(P, H, Qc, R, m, kret, kwant, psi_cut, tol, have_room):
    """Ritz vectors of the projected ``p(T)`` and the estimated worst relative residual.

    ``H``: the ``(nb, nb)`` projected block-tridiagonal matrix, ``Qc`` the ``(n, nb)`` basis,
    ``R`` the last block's QR factor (the residual block of the projection starts at ``m``).
    Returns ``S`` (``(nb, ke)``, the ``ke <= kret`` largest Ritz vectors of ``H``, descending)
    and the worst residual of the first ``kwant``: the cheap estimate, calibrated by the explicit
    pencil residuals of the five least converged ones once it is near ``tol`` (or the space is full).
    """
    nbr = H.shape[0]
    Hs = 0.5 * (H + H.T)
    ke = min(kret, nbr)
    psi, S = la.eigh(Hs, driver="evd")  # all pairs: faster than a subset
    psi, S = psi[nbr - ke :], S[:, nbr - ke :]
    psi = psi[::-1].copy()
    S = np.asfortranarray(S[:, ::-1])  # positive strides: BLAS path
    rp = np.linalg.norm(R @ S[m:nbr, :], axis=0)
    # attainable accuracy: rounding in p(T) is ~ eps * ||p(T)|| = eps
    err = np.maximum(rp, 0.0) / np.maximum(psi - psi_cut, 1e-300)
    floor = 50.0 * EPS / np.maximum(psi - psi_cut, 1e-300)
    err = np.where(err <= floor, 0.0, err)
    worst = float(err[:kwant].max()) if kwant <= ke else np.inf
    if not (kwant <= ke and (worst <= 1e4 * tol or not have_room)):
        return S, worst
    # calibrate the (pessimistic) p(T) estimate with explicit pencil
    # residuals of the few worst Ritz vectors (cheap: 5 columns)
    k_idx = max(kwant - 1, 0)
    idx = np.unique(np.r_[np.argsort(err[:kwant])[-4:], k_idx])
    Ys = Qc @ S[:, idx]
    CYs = P.C(Ys)
    rq = np.einsum("ij,ij->j", Ys, CYs)
    rr = np.linalg.norm(CYs - Ys * rq, axis=0)
    lamk = max(abs(rq[idx == k_idx][0]), np.finfo(float).tiny)
    true_rel = float(rr.max() / lamk)
    calib = true_rel / max(float(err[idx].max()), 1e-300)
    # the sampled explicit residuals bound the worst one from below, also
    # where the estimate is floored to 0 (then calib says nothing)
    return S, max(worst * min(calib, 1.0), true_rel)


def block_krylov(P, Tapply, X0, kwant, kret, deg, c, scale, tol, m_max, timer, rng, info):
    """Block Lanczos on p(T), RR on the pencil. Returns (theta, Y, res) or None.

    ``kwant``: number of Ritz pairs that must converge; ``kret``: how many
    RR pairs (>= kwant + 1) to compute at the end.
    """
    n = P.n
    Q0 = orthonormalize(X0)
    b = Q0.shape[1]
    cap = m_max + b
    Q = np.empty((n, cap), order="F")  # column slices stay contiguous
    H = np.zeros((cap, cap), order="F")
    Q[:, :b] = Q0
    m = 0  # start of the block being applied
    w = b
    wprev = 0
    nsolve = 0
    next_check = max(kret + b, int(1.1 * kret))
    history = []
    result = None
    psi_cut = scale  # |p| <= scale on the damped interval
    while True:
        t0 = time.perf_counter()
        Z = np.asfortranarray(chebyshev_filter(Tapply, Q[:, m : m + w], deg, c, scale))
        nsolve += deg * w
        timer.add("solve", time.perf_counter() - t0)
        t0 = time.perf_counter()
        nb = m + w
        Qc = Q[:, :nb]
        # local block Lanczos recurrence first (removes the large components),
        # then one full classical Gram-Schmidt pass (twice if cancellation).
        lo = max(0, m - wprev)
        Ql = Q[:, lo:nb]
        z0 = np.linalg.norm(Z, axis=0)
        Cl = gemm_tn(Ql, Z)
        Z = sub_gemm(Z, Ql, Cl)
        C1 = gemm_tn(Qc, Z)
        Z = sub_gemm(Z, Qc, C1)
        C1[lo:nb] += Cl
        z1 = np.linalg.norm(Z, axis=0)
        if np.any(z1 < 1e-6 * np.maximum(z0, 1e-300)):
            C2 = gemm_tn(Qc, Z)
            Z = sub_gemm(Z, Qc, C2)
            C1 += C2
        H[:nb, m:nb] = C1
        Qn, R = thin_qr(Z)
        # breakdown: replace (numerically) dependent directions by random ones
        rd = np.abs(np.diag(R))
        bad = rd <= 1e-12 * max(np.abs(C1).max(), 1e-300)
        if bad.any():
            Rn = rng.standard_normal((n, int(bad.sum())))
            for _ in range(2):
                Rn -= Qc @ (Qc.T @ Rn)
            Qn[:, bad] = Rn
            Qn, R2 = np.linalg.qr(Qn)
            R = R2 @ np.where(bad[:, None], 0.0, R)  # keep relation for good rows
        timer.add("orth", time.perf_counter() - t0)
        nbr = nb
        have_room = nb + w <= cap
        if nb >= next_check or not have_room:
            t0 = time.perf_counter()
            S, worst_true = _monitor(P, H[:nbr, :nbr], Qc, R, m, kret, kwant, psi_cut, tol, have_room)
            history.append((nb, worst_true))
            timer.add("monitor", time.perf_counter() - t0)
            if worst_true <= tol or not have_room:
                t0 = time.perf_counter()
                # p is monotone on the wanted part, so the p(T)-Ritz vectors
                # are the pencil's Ritz vectors too: Rayleigh quotients and
                # explicit (sparse) residuals, no second dense projection.
                th, Y, res = P.ritz_pairs(gemm_nn(Qc, S[:, : min(kwant + 1, S.shape[1])]))
                lamk = max(abs(th[min(kwant, th.size) - 1]), np.finfo(float).tiny)
                timer.add("rayleigh_ritz", time.perf_counter() - t0)
                result = (th, Y, res)
                if float(res[:kwant].max()) / lamk <= info["tol_effective"] or not have_room:
                    break
                next_check = nb + w
            else:
                # extrapolate the (log-linear) convergence to the next check
                step = w
                if len(history) >= 2 and history[-1][1] < history[-2][1]:
                    (m1, e1), (m2, e2) = history[-2], history[-1]
                    slope = (math.log(e2) - math.log(e1)) / max(m2 - m1, 1)
                    if slope < 0:
                        need = (math.log(tol) - math.log(e2)) / slope
                        step = int(min(max(0.6 * need, w), 6 * w))
                next_check = nb + step
        Q[:, nb : nb + w] = Qn
        H[nb : nb + w, m:nb] = R
        wprev = w
        m = nb
    info["basis_dim"] = int(nb)
    info["n_solves"] = info.get("n_solves", 0) + nsolve
    info["history"] = history
    return result


def chebyshev_argument(alpha, lam_rel=0.8):
    """Chebyshev argument at lam = lam_rel * tau_cut for sigma = -alpha tau_cut."""
    return 2.0 * (1.0 + alpha) / (lam_rel + alpha) - 1.0


def alpha_for_degree(deg, max_log_range=11.0):
    """Smallest shift factor keeping the filter's dynamic range below e^11.

    The range between the amplification of lam = 0 (x_max) and of the k-th
    eigenvalue (~0.8 tau_cut) is cosh(d acosh x_max) / cosh(d acosh x_k);
    the Krylov vectors carry the k-th eigenvectors that much weaker than the
    bottom ones, so these are resolved to ~ eps e^11 ~ 1e-11 only: a margin
    of 10 below the default ``tol`` (a wider range stalls the residuals just
    above ``tol``: docs/eigensolver.md, "Measured choices").
    """
    for alpha in (0.3, 0.4, 0.5, 0.7, 1.0, 1.4, 2.0, 3.0, 4.0):
        xmax = 2.0 * (1.0 + alpha) / alpha - 1.0
        if deg * (math.acosh(xmax) - math.acosh(chebyshev_argument(alpha))) <= max_log_range:
            return alpha
    return 4.0


def cost_degree(k_ret, n, t_solve, t_flop, b, max_deg=6):
    """Chebyshev degree minimising a simple, empirically fitted cost model.

    Krylov dimension (FAUST / torus / sphere, b = 16, alpha = 0.3):
    m(d) ~ k_ret * (1.1 + 2 / d_eff) + 400 / d_eff + 2 b, d_eff = d * rate(alpha) /
    rate(0.3) accounting for the shift needed at high degree.
    Cost: m * d * t_solve (solves) + 6 n m^2 t_flop (Gram-Schmidt twice, the
    convergence monitor and RR; the fit is in docs/eigensolver.md).
    """
    r03 = math.acosh(chebyshev_argument(0.3))
    best = None
    for deg in range(1, max_deg + 1):
        alpha = alpha_for_degree(deg)
        d_eff = deg * math.acosh(chebyshev_argument(alpha)) / r03
        m = min(k_ret * (1.1 + 2.0 / d_eff) + 400.0 / d_eff + 2 * b, n)
        cost = m * deg * t_solve + 6.0 * n * m * m * t_flop
        if best is None or cost < best[0]:
            best = (cost, deg)
    return best[1]


#: Seconds per flop of the block Gram-Schmidt GEMMs in the degree cost model: a fixed,
#: typical one-thread value (docs/eigensolver.md), not a timing taken at run time,
#: so that the method's choices -- hence its results, to the last bit -- do not depend
#: on the machine's load at that moment.
T_FLOP = 7.0e-11


def krylov_solve(W, d, k, tol_eff, seed, timer, info, block=None, lam_hint=None):
    """One cold block-Krylov solve: cut, operator, filtered block Lanczos.

    Returns ``(theta, Y, res)`` (symmetric form) or ``None`` (reason in
    ``info["krylov_failure"]``).
    """
    P = Pencil(W, d)
    n = P.n
    rng = np.random.default_rng(seed)
    if block is None:
        # block 8 at k = 64 (fewer Krylov vectors for the same filter than 16), 12 from k = 96
        block = 12 if k >= 96 else 8
    kwant = k + max(4, int(math.ceil(0.03 * k)))  # k + cluster + gap
    kret = kwant + block
    # the cut first (inertia counts); the LDL fill predicts the solve cost
    tau_cut, ncut, nnz = pick_cut(W, d, k, rng, timer, info, lam_hint=lam_hint)
    if tau_cut is None:
        info["krylov_failure"] = "could not place the spectral cut"
        return None
    # per right-hand side in blocks: ~4 nnz(L) flops at a typical ~6 GFlop/s
    t_solve = 4.0 * max(nnz, n) / 6.0e9
    deg = cost_degree(kret, n, t_solve, T_FLOP, block)
    alpha = alpha_for_degree(deg)
    Tapply, sigma, c, xmax = setup_operator(P, tau_cut, ncut, alpha, timer, info)
    X0 = rng.standard_normal((n, block))
    scale = 1.0 / cheb_value(deg, xmax)
    info.update(sigma=float(sigma), degree=int(deg), block=int(block), alpha=float(alpha), t_solve_model=float(t_solve))
    m_max = int(4 * kret + 10 * block)
    m_max = min(m_max, n - block)
    tol_mon = max(tol_eff, 1e-14)
    out = block_krylov(P, Tapply, X0, kwant, kret, deg, c, scale, tol_mon, m_max, timer, rng, info)
    return out


def setup_operator(P, tau_cut, ncut, alpha, timer, info):
    """The filtered operator for the cut ``tau_cut`` (``ncut`` eigenvalues below it).

    Returns ``(Tapply, sigma, c, xmax)``: ``Tapply(Y) = (C - sigma I)^-1 Y`` with
    ``sigma = -alpha tau_cut``, the Chebyshev interval scale ``c`` and the
    filter's argument ``xmax`` at ``lam = 0``.
    """
    info["tau_cut"] = tau_cut
    info["cut_count"] = ncut
    sigma = -alpha * tau_cut
    t0 = time.perf_counter()
    # T = A^1/2 (W - sigma A)^-1 A^1/2 = (C - sigma I)^-1 with C = A^-1/2 W A^-1/2: factor
    # the pencil's scaled matrix (same pattern, same ordering) and apply T without rescaling
    solver = SPDSolver((P.Cmat - sigma * sp.identity(P.n, format="csr")).tocsr())
    timer.add("factor", time.perf_counter() - t0)
    info["n_factorizations"] = info.get("n_factorizations", 0) + 1
    info["cholesky_backend"] = solver.backend

    def Tapply(Y):
        return solver.solve(Y)

    c = 1.0 / (tau_cut - sigma)
    xmax = 2.0 * (1.0 / (-sigma)) / c - 1.0
    return Tapply, sigma, c, xmax


def warm_krylov(P, W, d, Yw, k, wres, tol_eff, seed, timer, info, lam_hint):
    """One Chebyshev-filtered block step from the warm Ritz block + pencil RR."""
    rng = np.random.default_rng(seed)
    cut = pick_cut(W, d, k, rng, timer, info, lam_hint=lam_hint)[:2]
    if cut[0] is None:
        info["krylov_failure"] = "could not place the spectral cut"
        return None
    # error reduction per degree at the k-th eigenvalue ~ exp(-acosh(x_k));
    # Rayleigh-Ritz squares it for the eigenvalues, we need it for vectors.
    lk_rel = min(max((lam_hint or 0.8 * cut[0]) / cut[0], 0.05), 0.95)
    need = math.log(max(wres, tol_eff) / tol_eff)
    deg = 10
    for dd in range(2, 11):
        al = alpha_for_degree(dd)
        if dd * math.acosh(chebyshev_argument(al, lk_rel)) >= need:
            deg = dd
            break
    Tapply, sigma, c, xmax = setup_operator(P, *cut, alpha_for_degree(deg), timer, info)
    scale = 1.0 / cheb_value(deg, xmax)
    info["warm"]["degree"] = deg
    t0 = time.perf_counter()
    Z = chebyshev_filter(Tapply, Yw, deg, c, scale)
    info["n_solves"] = info.get("n_solves", 0) + deg * Yw.shape[1]
    timer.add("solve", time.perf_counter() - t0)
    t0 = time.perf_counter()
    for _ in range(2):
        Z -= Yw @ (Yw.T @ Z)
    Qn = orthonormalize(Z)
    for _ in range(2):
        Qn -= Yw @ (Yw.T @ Qn)
    Qn = orthonormalize(Qn)
    Qb = np.hstack([Yw, Qn])
    timer.add("orth", time.perf_counter() - t0)
    t0 = time.perf_counter()
    out = rayleigh_ritz(P, Qb, nwant=min(Qb.shape[1], Yw.shape[1]))
    timer.add("rayleigh_ritz", time.perf_counter() - t0)
    return out
