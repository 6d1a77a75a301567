"""The completeness certificate: no eigenvalue below a gap is missed or doubled.

See docs/eigensolver.md ("Completeness guarantee").
"""

from __future__ import annotations

import time

import numpy as np

from .factor import inertia


def cluster_end(theta, k, res, rel_gap=1e-6):
    """Smallest k' >= k such that theta[k'-1] and theta[k'] are well separated."""
    m = theta.size
    scale = max(abs(theta[min(k, m) - 1]), np.finfo(float).tiny)
    j = k
    while j < m:
        gap = theta[j] - theta[j - 1]
        need = max(rel_gap * scale, 4.0 * (res[j] + res[j - 1]))
        if gap > need:
            return j
        j += 1
    return None


def certify_inertia(W, d, theta, res, kp, rng, timer):
    """Inertia certificate that theta[:kp] are *all* eigenvalues below tau."""
    t0 = time.perf_counter()
    lo, hi = theta[kp - 1], theta[kp]
    rnorm = float(np.sqrt(np.sum(res[:kp] ** 2)))
    out = dict(expected=int(kp), residual_bound=rnorm)
    ok = False
    for frac in (0.5, 0.35, 0.65):
        tau = lo + frac * (hi - lo)
        cnt, eps, _nnz = inertia(W, d, tau, rng)
        out.update(tau=float(tau), count=cnt, ldl_backward_error=float(eps))
        if cnt is None:
            continue
        # perturbation safety: the gap to tau must dominate the bounds
        margin_ok = (lo + rnorm + 10 * eps < tau) and (tau + 10 * eps < hi)
        if not margin_ok:
            continue
        ok = cnt == kp
        break
    out["passed"] = bool(ok)
    timer.add("certificate", time.perf_counter() - t0)
    return ok, out
