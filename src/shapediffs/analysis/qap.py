"""Best permutations between two collections' pair descriptors (exhaustive or QAP).

Minimises ``S(pi) = sum_{i != j} |d^A_{ij} - d^B_{pi(i) pi(j)}|^2`` over permutations
``pi`` (:mod:`.alignment` builds the descriptors).

    ``n <= 8``: every permutation is scored (exhaustive, exact top-``k``).
    Larger ``n``: the problem is a quadratic assignment problem.  Expanding
    the square, ``S(pi) = const - 2 sum_c tr(A_c^T P B_c P^T)`` with one
    matrix pair per descriptor component ``c``; it is solved by Frank-Wolfe
    on doubly stochastic matrices (the FAQ algorithm of Vogelstein et al.
    2015, which :func:`scipy.optimize.quadratic_assignment` implements for one
    matrix pair, here for the sum over components) from several starts,
    each projected to a permutation and polished by best-improvement 2-opt
    (pairwise swaps).  The top-``k`` list is the best of all local optima
    found and their single swaps: exact for the first place whenever a
    start reaches the optimum (checked against the exhaustive result in
    ``tests/test_align.py``), heuristic for the others.
"""

from __future__ import annotations

import itertools
import time

import numpy as np
from scipy.optimize import linear_sum_assignment

__all__ = ["permutation_scores", "exhaustive_alignment", "qap_alignment", "QAP", "cost_tensor", "check_descriptor_pair"]


def check_descriptor_pair(dA, dB):
    dA = np.asarray(dA, dtype=np.float64)
    dB = np.asarray(dB, dtype=np.float64)
    if dA.ndim == 2:
        dA = dA[:, :, None]
    if dB.ndim == 2:
        dB = dB[:, :, None]
    if dA.shape != dB.shape or dA.shape[0] != dA.shape[1]:
        raise ValueError(f"pair descriptors must both be (n, n, c), got {dA.shape} and {dB.shape}")
    return dA, dB


def cost_tensor(dA, dB) -> np.ndarray:
    """``C[i, j, k, l] = |dA_ij - dB_kl|^2`` with the diagonal pairs zeroed."""
    n = dA.shape[0]
    sa = (dA**2).sum(-1)
    sb = (dB**2).sum(-1)
    C = sa[:, :, None, None] + sb[None, None] - 2 * np.einsum("ijc,klc->ijkl", dA, dB)
    off = ~np.eye(n, dtype=bool)
    C *= off[:, :, None, None] * off[None, None]
    return np.maximum(C, 0.0)


def permutation_scores(dA, dB, perms) -> np.ndarray:
    """Scores ``S(pi) = sum_{i != j} |dA_ij - dB_{pi(i) pi(j)}|^2`` of permutations.

    Parameters
    ----------
    dA, dB : (n, n, c) arrays (:func:`pair_descriptors`)
    perms : (m, n) int array (or one permutation ``(n,)``)
        ``perms[r, i]``: the member of the second collection matched to member
        ``i`` of the first.

    Returns
    -------
    (m,) array (a float for one permutation).
    """
    dA, dB = check_descriptor_pair(dA, dB)
    P = np.asarray(perms, dtype=np.int64)
    one = P.ndim == 1
    P = np.atleast_2d(P)
    n = dA.shape[0]
    I, J = np.nonzero(~np.eye(n, dtype=bool))
    out = np.empty(P.shape[0])
    for s in range(0, P.shape[0], 4096):
        Q = P[s : s + 4096]
        diff = dA[I, J][None] - dB[Q[:, I], Q[:, J]]
        out[s : s + 4096] = (diff**2).sum(axis=(1, 2))
    return float(out[0]) if one else out


def exhaustive_alignment(dA, dB, top):
    n = dA.shape[0]
    C = cost_tensor(dA, dB)
    I, J = np.nonzero(~np.eye(n, dtype=bool))
    CIJ = C[I, J]  # (pairs, n, n)
    perms = np.array(list(itertools.permutations(range(n))), dtype=np.int64)
    scores = np.empty(len(perms))
    pidx = np.arange(len(I))
    for s in range(0, len(perms), 8192):
        Q = perms[s : s + 8192]
        scores[s : s + 8192] = CIJ[pidx[None], Q[:, I], Q[:, J]].sum(axis=1)
    k = min(top, len(perms))
    best = np.argpartition(scores, k - 1)[:k] if k < len(perms) else np.arange(len(perms))
    best = best[np.lexsort((np.arange(len(best)), scores[best]))]
    return perms[best], scores[best], {"permutations_scored": int(len(perms))}


class QAP:
    """Multi-channel quadratic assignment ``max_P sum_c tr(A_c^T P B_c P^T)``."""

    def __init__(self, dA, dB):
        n = dA.shape[0]
        off = ~np.eye(n, dtype=bool)
        self.A = np.moveaxis(dA * off[:, :, None], 2, 0)  # (c, n, n), zero diagonal
        self.B = np.moveaxis(dB * off[:, :, None], 2, 0)
        self.const = float((dA[off] ** 2).sum() + (dB[off] ** 2).sum())
        self.n = n

    def gain(self, p) -> float:
        Bp = self.B[:, p][:, :, p]
        return float((self.A * Bp).sum())

    def score(self, p) -> float:
        return self.const - 2.0 * self.gain(p)

    def _grad(self, P):
        # d/dP sum_c tr(A_c^T P B_c P^T) = sum_c A_c P B_c^T + A_c^T P B_c
        AP = self.A @ P  # (c, n, n)
        AtP = np.swapaxes(self.A, 1, 2) @ P
        return (AP @ np.swapaxes(self.B, 1, 2) + AtP @ self.B).sum(axis=0)

    def _objective(self, P):
        return float((self.A * (P @ self.B @ P.T)).sum())

    def frank_wolfe(self, P, max_iter=60, tol=1e-6):
        """FAQ: Frank-Wolfe ascent on doubly stochastic matrices, from ``P``."""
        f = self._objective(P)
        for _ in range(max_iter):
            g = self._grad(P)
            r, c = linear_sum_assignment(-g)
            Q = np.zeros_like(P)
            Q[r, c] = 1.0
            D = Q - P
            # f(P + a D) = f + a b + a^2 q  (quadratic in the step a)
            q = self._objective(D)
            b = float((g * D).sum())
            if b <= tol * max(abs(f), 1e-300):
                break
            a = 1.0 if q >= 0 else min(1.0, -b / (2 * q))
            P = P + a * D
            f_new = f + a * b + a * a * q
            if abs(f_new - f) <= tol * max(abs(f), 1e-300):
                f = f_new
                break
            f = f_new
        r, c = linear_sum_assignment(-P)
        p = np.empty(self.n, dtype=np.int64)
        p[r] = c
        return p

    def swap_gains(self, p) -> np.ndarray:
        """``G[r, s]``: increase of the gain when ``p[r]`` and ``p[s]`` are exchanged."""
        A = self.A
        Bp = self.B[:, p][:, :, p]  # Bp[c, i, j] = B[c, p(i), p(j)]
        n = self.n
        # swapping r, s exchanges rows and columns r, s of Bp.
        # gain change = sum_k!=r,s [(A_kr - A_ks)(Bp_ks - Bp_kr) + (A_rk - A_sk)(Bp_sk - Bp_rk)]
        #             + (A_rs - A_sr)(Bp_sr - Bp_rs)          (diagonals are zero)
        X = np.einsum("ckr,cks->rs", A, Bp)  # sum_k A_kr Bp_ks
        Y = np.einsum("crk,csk->rs", A, Bp)  # sum_k A_rk Bp_sk
        dX = np.diag(X)
        dY = np.diag(Y)
        T1 = X - dX[:, None] - dX[None, :] + X.T  # sum over all k of (A_kr - A_ks)(Bp_ks - Bp_kr)
        T2 = Y - dY[:, None] - dY[None, :] + Y.T
        # remove k = r and k = s from both sums
        # k = r in T1: (A_rr - A_rs)(Bp_rs - Bp_rr) = -A_rs Bp_rs ; k = s: (A_sr - A_ss)(Bp_ss - Bp_sr) = -A_sr Bp_sr
        # k = r in T2: (A_rr - A_sr)(Bp_sr - Bp_rr) = -A_sr Bp_sr ; k = s: (A_rs - A_ss)(Bp_ss - Bp_rs) = -A_rs Bp_rs
        AB = np.einsum("crs,crs->rs", A, Bp)  # A_rs Bp_rs
        corr = 2 * (AB + AB.T)
        cross = np.einsum("crs,csr->rs", A, Bp)  # A_rs Bp_sr
        exact = cross + cross.T - AB - AB.T  # (A_rs - A_sr)(Bp_sr - Bp_rs)
        G = T1 + T2 + corr + exact
        G[np.arange(n), np.arange(n)] = 0.0
        return G

    def two_opt(self, p, max_iter=10000):
        p = p.copy()
        for _ in range(max_iter):
            G = self.swap_gains(p)
            r, s = np.unravel_index(np.argmax(G), G.shape)
            if G[r, s] <= 1e-12 * max(abs(self.const), 1.0):
                break
            p[r], p[s] = p[s], p[r]
        return p


def qap_alignment(dA, dB, top, restarts, seed):
    t0 = time.perf_counter()
    qap = QAP(dA, dB)
    n = dA.shape[0]
    rng = np.random.default_rng(seed)
    found = {}
    starts = [np.full((n, n), 1.0 / n)]
    for _ in range(max(restarts - 1, 0)):
        # random doubly stochastic start (Sinkhorn-balanced), as scipy's "randomized"
        K = rng.uniform(size=(n, n))
        for _ in range(30):
            K /= K.sum(1, keepdims=True)
            K /= K.sum(0, keepdims=True)
        starts.append(0.5 * K + 0.5 / n)
    starts_perm = [rng.permutation(n) for _ in range(max(restarts // 2, 1))]
    for P0 in starts:
        p = qap.two_opt(qap.frank_wolfe(P0))
        found[tuple(p)] = qap.score(p)
    for p0 in starts_perm:
        p = qap.two_opt(p0)
        found[tuple(p)] = qap.score(p)
    # neighbours (single swaps) of the local optima, for the runners-up
    best_keys = sorted(found, key=found.get)[: max(top, 1)]
    for key in best_keys:
        p = np.array(key)
        base = qap.gain(p)
        G = qap.swap_gains(p)
        for r in range(n):
            for s in range(r + 1, n):
                q = p.copy()
                q[r], q[s] = q[s], q[r]
                t = tuple(q)
                if t not in found:
                    found[t] = qap.const - 2.0 * (base + G[r, s])
    keys = sorted(found, key=lambda k: (found[k], k))[:top]
    perms = np.array(keys, dtype=np.int64)
    scores = permutation_scores(dA, dB, perms)  # exact rescoring
    o = np.lexsort((np.arange(len(scores)), scores))
    info = {
        "restarts": int(len(starts) + len(starts_perm)),
        "candidates": int(len(found)),
        "seconds": time.perf_counter() - t0,
    }
    return perms[o], scores[o], info
