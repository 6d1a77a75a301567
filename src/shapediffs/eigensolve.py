"""Smallest eigenpairs of a mesh Laplacian pencil ``W phi = lam A phi``.

``W`` is a sparse symmetric positive semidefinite stiffness matrix (e.g. the
cotangent Laplacian, kernel = constants on each connected component) and ``A``
a sparse *diagonal* positive mass matrix (lumped / barycentric mass).  We want
the ``k`` smallest eigenpairs, ``k`` ~ 30-200, ``n`` ~ 2K-100K.

Methods
-------
``"eigsh"``
    The reference: :func:`scipy.sparse.linalg.eigsh` in shift-invert mode with a
    tiny negative shift (ARPACK, single-vector implicitly restarted Lanczos).
``"krylov"``
    Chebyshev-filtered *block* Krylov method, BLAS-3 throughout:

    1. **Spectrum slicing by inertia.**  A sparse ``LDL^T`` factorisation of
       ``W - tau A`` (qdldl when installed, otherwise SuperLU with diagonal
       pivoting) gives, by Sylvester's law of inertia, the exact number
       ``nu(tau)`` of eigenvalues below ``tau``.  A couple of such counts place
       a cut ``tau_cut`` with ``nu(tau_cut)`` ~ 1.25 k (start: Weyl's law).
    2. **Operator.**  One sparse Cholesky factorisation of the SPD matrix
       ``W - sigma A`` (``sigma = -0.3 tau_cut``; cholespy/CHOLMOD when installed,
       otherwise SuperLU) gives ``T = A^{1/2} (W - sigma A)^{-1} A^{1/2}``,
       symmetric with spectrum ``1/(lam - sigma)``.  A Chebyshev polynomial
       ``p(T)`` of degree ``d`` damps the unwanted part ``lam >= tau_cut`` to
       ``[-1, 1]`` and amplifies the wanted part; ``d`` is chosen from a cost
       model (measured solve time vs. dense-BLAS time).
    3. **Block Lanczos** on ``p(T)`` with full (block classical Gram-Schmidt,
       twice) reorthogonalisation; Ritz convergence is monitored cheaply on the
       projected block-tridiagonal matrix.
    4. **Pencil check**: ``p`` is monotone on the wanted part, so the
       ``p(T)``-Ritz vectors are Ritz vectors of the pencil; their Rayleigh
       quotients and explicit residuals ``||W x - lam A x||`` (sparse) decide
       convergence (the cheap monitor is calibrated on a few of them).
    5. **Completeness certificate** (see below).

    A failed certificate triggers one re-run with a doubled block and a new
    seed, then a fall back to ``"eigsh"`` (recorded in ``method``/``info``).
``"slice"``
    Spectrum slicing with shift-invert ARPACK, band by band from the bottom:

    1. **Bands of ~``SLICE_BAND`` (40) eigenvalues**: ``nb = round((k + 6) /
       40)`` bands of ``ceil(k / nb)`` eigenvalues each, plus
       ``SLICE_LOOKAHEAD`` (6) look-ahead values per band.
    2. **Band 0** (the one containing 0) uses ``sigma = -1e-8 ||C||``: ``W -
       sigma A`` is SPD and factored by cholespy; ARPACK (``which="LM"`` of
       ``T = A^{1/2} (W - sigma A)^{-1} A^{1/2}``) returns the smallest pairs.
    3. **Edges in gaps**: the next edge ``e`` is the midpoint of the widest
       gap among the band's look-ahead Ritz values (a gap must exceed a relative
       ``1e-6`` and four residuals, so clusters -- the exact multiplets of a
       sphere -- are never cut).  When the look-ahead holds no gap of a third
       of the mean spacing (inside a multiplet), the upper half of the band is
       searched too (an edge next to an eigenvalue would make the next band's
       operator ill-conditioned); with no gap at all more values are asked
       for.  The last band's edge is the widest gap after the k-th cluster.
       Edges are thus chosen from computed eigenvalues, not from Weyl's law
       and trial counts (no factorisation is spent on placing them; Weyl's
       estimate only sets the tolerance scale).  The pairs below ``e`` are
       accepted.
    4. **Inertia check**: the ``LDL^T`` of ``W - e A`` (qdldl, the symbolic
       analysis reused through ``update``; SuperLU with diagonal pivoting
       otherwise) must have exactly ``#(accepted so far)`` negative pivots
       (Sylvester) with the gap to ``e`` dominating residuals and the
       factorisation's backward error; otherwise the band is recomputed (new
       start vector, larger subspace) and finally the solver falls back to
       ``"eigsh"``.
    5. **The next band** reuses that factorisation: ARPACK ``which="LA"`` of
       the shift-invert operator at ``e`` gives the eigenvalues just above
       ``e``; the previous band is deflated (projected out of the operator's
       input), so the eigenvalues just below ``e`` do not compete.  As pivot
       growth of an unpivoted ``LDL^T`` of an indefinite matrix varies
       erratically with the shift, up to three points of the gap are tried
       and, if the backward error still exceeds the residual target, the band
       is run with one step of iterative refinement per solve.
    6. **Orthonormality across bands** holds only to ``~ residual / gap``
       (1e-8 at an edge between two sub-clusters of a sphere multiplet), so
       each accepted band is orthogonalised against all previous ones (block
       classical Gram-Schmidt, twice), within itself (Cholesky QR, twice) and
       Rayleigh-Ritz'ed inside its span (``info["orth_deviation"]`` records
       the largest deviation found).  The last edge (in a gap after the k-th
       cluster) is the completeness certificate of below, at no extra
       factorisation.
``"dense"``
    LAPACK on the dense matrix, for small ``n``.
``"auto"``
    ``"dense"`` for tiny problems (n <= 1200 or k > n/4); ``"slice"`` for
    k < 48, ``"krylov"`` for k >= 48 (and whenever a warm start is given).
    Measured (``benchmarks/bench_eigensolve.py``, n = 5K-14K, one BLAS
    thread): both beat ARPACK (cholespy / qdldl solves instead of scipy's
    SuperLU); slicing and the block method tie at k ~ 32; from k ~ 48 on the
    block method wins (its BLAS-3 block solves are several times cheaper per
    right-hand side than the single-vector indefinite ``LDL^T`` solves ARPACK
    needs), 1.5x at k = 64, n = 13692, with block 8 (12 from k = 96) and the
    Chebyshev degree (4-6) from the cost model.

Accuracy / residual
-------------------
All pairs are returned with ``V.T @ A @ V = I`` (to ~1e-14; slice: <= 1e-12) and

    residual = max_i ||W v_i - lam_i A v_i||_{A^{-1}} / max(|lam_k|, tiny)

(``||v_i||_A = 1``; ``||r||_{A^{-1}} = sqrt(r^T A^{-1} r)``), i.e. the
backward error in the symmetric standard form ``C = A^{-1/2} W A^{-1/2}``
relative to the largest returned eigenvalue.  The krylov and slice paths
require (slice: ARPACK converges to machine precision, then checks)
``residual <= tol`` (``tol`` is raised to the round-off floor ``~ 1e3 eps
||C|| / lam_k`` when the requested one is unreachable, see
``info["tol_effective"]``).  By the standard ``sin theta <= ||r|| / gap``
bound, eigenvectors of clusters separated by a relative gap ``g`` are accurate
to ``~ tol / g``; eigenvalues to ``~ tol^2 / g``.

Completeness guarantee (``info["certified"]``)
---------------------------------------------
Let ``k' >= k`` be the end of the cluster containing the k-th Ritz value, and
``tau`` the midpoint of the gap between Ritz values ``k'`` and ``k'+1``.  We
factor ``W - tau A = P L D L^T P^T + E`` and require

* ``#(D < 0) == k'`` (Sylvester: exactly ``k'`` eigenvalues of the pencil with
  the backward-error perturbation ``E`` lie below ``tau``), and
* ``theta_{k'} + ||R||_F + eps_E < tau`` where ``R`` is the residual block of
  the ``k'`` returned vectors and ``eps_E`` a (4-probe stochastic) estimate of
  ``||A^{-1/2} E A^{-1/2}||_F``.

By Kahan's theorem the ``k'`` orthonormal Ritz vectors certify ``k'`` distinct
eigenvalues within ``||R||_2`` of the Ritz values, all below ``tau``; the
inertia says there are no more (up to eigenvalues within ``eps_E`` of
``tau``, i.e. above every returned value).  Hence no eigenvalue is missed or
doubled and the returned ones are the ``k`` smallest (the cut inside a
cluster of numerically equal eigenvalues is arbitrary, as for any method).
The "slice" path places its last edge ``tau`` exactly at such a gap and
checks the same two conditions with that edge's factorisation.  The "eigsh"
and "dense" paths are certified in the same way when ``certify=True`` is
passed explicitly (default: only the krylov and slice paths).

Warm start
----------
``warm_start`` (an ``(n, k')`` array of approximate eigenvectors, e.g. of a
shape with the same tessellation) is Rayleigh-Ritz'ed on the pencil first.
If that already meets ``tol`` (+ certificate): done without a single solve.
If the residual is moderate, a short block-Krylov run started from the warm
block is tried; otherwise (or if that fails) the cold krylov solve is run,
re-using the warm Ritz values to place the cut (``method`` says which).

No threads are spawned; BLAS threads are used as configured by the caller.
"""

from __future__ import annotations

import math
import time
import warnings
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg as la
import scipy.sparse as sp
import scipy.sparse.linalg as sla

try:  # fast sparse Cholesky (CHOLMOD), optional
    import cholespy as _cholespy
except Exception:  # pragma: no cover - optional dependency
    _cholespy = None

try:  # sparse LDL^T giving the inertia, optional
    import qdldl as _qdldl
except Exception:  # pragma: no cover - optional dependency
    _qdldl = None

__all__ = ["EigenResult", "eigs_laplacian", "EigensolveError"]

_EPS = np.finfo(float).eps


class EigensolveError(RuntimeError):
    """Raised when no path produced an acceptable result."""


@dataclass
class EigenResult:
    eigenvalues: np.ndarray  # (k,) ascending
    eigenvectors: np.ndarray  # (n, k), A-orthonormal
    method: str
    residual: float
    info: dict = field(default_factory=dict)


# ---------------------------------------------------------------------------
# small helpers
# ---------------------------------------------------------------------------


def _mass_diagonal(A, n):
    if sp.issparse(A):
        A = sp.csr_matrix(A)
        off = A - sp.diags(A.diagonal())
        if off.nnz and np.abs(off.data).max() > 0:
            raise ValueError("A must be diagonal (lumped mass)")
        d = np.asarray(A.diagonal(), dtype=float)
    else:
        d = np.asarray(A, dtype=float)
        if d.ndim == 2:
            if np.count_nonzero(d - np.diag(np.diag(d))):
                raise ValueError("A must be diagonal (lumped mass)")
            d = np.diag(d).copy()
    if d.shape != (n,):
        raise ValueError(f"A has shape {d.shape}, expected ({n},) diagonal")
    if not np.all(np.isfinite(d)) or np.any(d <= 0):
        raise ValueError("A must have a strictly positive diagonal")
    return d


def _norm_est_C(W, d):
    """Cheap upper bound of ||C||_2, C = A^-1/2 W A^-1/2 (Gershgorin)."""
    Wa = abs(W)
    s = 1.0 / np.sqrt(d)
    rows = s * (Wa @ s)
    return float(rows.max()) if rows.size else 1.0


def _cheb_value(deg, x):
    if abs(x) <= 1:
        return math.cos(deg * math.acos(x))
    return math.cosh(deg * math.acosh(abs(x))) * (1 if x > 0 or deg % 2 == 0 else -1)


class _Timer:
    def __init__(self):
        self.t = {}

    def add(self, key, dt):
        self.t[key] = self.t.get(key, 0.0) + dt


# ---------------------------------------------------------------------------
# sparse factorisations
# ---------------------------------------------------------------------------


class _SPDSolver:
    """Solve ``M X = B`` for SPD sparse ``M`` (cholespy, else SuperLU)."""

    def __init__(self, M):
        M = sp.csr_matrix(M)
        self.n = M.shape[0]
        self.backend = None
        if _cholespy is not None:
            try:
                self._ch = _cholespy.CholeskySolverD(
                    self.n,
                    M.indptr.astype(np.int32),
                    M.indices.astype(np.int32),
                    np.ascontiguousarray(M.data, dtype=np.float64),
                    _cholespy.MatrixType.CSR,
                )
                self.backend = "cholespy"
            except Exception:  # not SPD numerically, or other failure
                self._ch = None
        if self.backend is None:
            self._lu = sla.splu(M.tocsc())
            self.backend = "splu"

    def solve(self, B):
        if self.backend == "cholespy":
            B = np.ascontiguousarray(B, dtype=np.float64)
            X = np.empty_like(B)
            self._ch.solve(B, X)
            return X
        return self._lu.solve(np.asarray(B, dtype=np.float64))


def _inertia(W, d, tau, rng, n_probe=4):
    """Number of eigenvalues of (W, diag d) below ``tau``, via sparse LDL^T.

    Returns ``(count, eps)`` where ``eps`` estimates
    ``||A^-1/2 E A^-1/2||_F`` for the backward error ``E`` of the factorisation
    (the count is exact for the pencil ``(W - tau A + E, A)``), or
    ``(None, inf)`` when no reliable factorisation could be formed.
    """
    M = (W - tau * sp.diags(d)).tocsc()
    M.sort_indices()
    cnt, eps, _solve, _obj = _ldl_factor(M, d, rng, n_probe)
    return cnt, eps


def _ldl_factor(M, d, rng, n_probe=4, Mu=None, solver=None):
    """Sparse ``LDL^T`` of the symmetric (indefinite) ``M = W - tau A``.

    Returns ``(count, eps, solve, obj)``: the number of negative pivots, the
    backward-error estimate of :func:`_inertia`, a single right-hand-side solve
    ``x = M^-1 b`` with the same factors, and the backend object (a qdldl
    solver that can be re-factored with :meth:`update` for a matrix of the
    same pattern, passed back as ``solver``; ``Mu`` is then its upper
    triangle).  ``(None, inf, None, None)`` when no reliable factorisation
    could be formed.
    """
    n = M.shape[0]
    s = 1.0 / np.sqrt(d)
    Z = rng.standard_normal((n, n_probe))
    fail = (None, np.inf, None, None)
    if _qdldl is not None:
        try:
            if Mu is None:
                Mu = sp.triu(M, format="csc")
            if solver is None:
                solver = _qdldl.Solver(Mu, upper=True)
            else:
                solver.update(Mu, upper=True)
            L, D, p = solver.factors()
        except Exception:
            return fail
        if not np.all(np.isfinite(D)) or np.any(D == 0):
            return fail
        Lc = sp.csr_matrix(L)
        # E_scaled z = S (P (I+L) D (I+L)^T P^T - M) S z
        Sz = s[:, None] * Z
        y = Sz[p]
        y = y + Lc.T @ y
        y = D[:, None] * y
        y = y + Lc @ y
        Ez = np.empty_like(y)
        Ez[p] = y
        Ez -= M @ Sz
        Ez *= s[:, None]
        eps = float(np.sqrt(np.mean(np.sum(Ez * Ez, axis=0))))
        _LAST_LDL_NNZ[0] = int(L.nnz + n)
        return int(np.count_nonzero(D < 0)), eps, solver.solve, solver
    # SuperLU with symmetric mode and pure diagonal pivoting -> U = D L^T
    try:
        lu = sla.splu(
            M,
            permc_spec="MMD_AT_PLUS_A",
            diag_pivot_thresh=0.0,
            options=dict(SymmetricMode=True),
        )
    except Exception:
        return fail
    if not np.array_equal(lu.perm_r, lu.perm_c):
        return fail
    D = lu.U.diagonal()
    if not np.all(np.isfinite(D)) or np.any(D == 0):
        return fail
    Sz = s[:, None] * Z
    # scipy convention: A = Pr^T L U Pc^T, Pr = [perm_r, arange], Pc = [arange, perm_c]
    w = np.empty_like(Sz)
    w[lu.perm_c] = Sz  # Pc^T z
    y = lu.L @ (lu.U @ w)
    Ez = y[lu.perm_r] - M @ Sz  # Pr^T y - M z
    Ez *= s[:, None]
    eps = float(np.sqrt(np.mean(np.sum(Ez * Ez, axis=0))))
    _LAST_LDL_NNZ[0] = int(lu.L.nnz)
    return int(np.count_nonzero(D < 0)), eps, lu.solve, lu


class _ShiftedLDL:
    """Repeated ``LDL^T`` factorisations of ``W - tau A`` for varying ``tau``.

    The pattern (upper triangle, diagonal positions) is built once; with qdldl
    two solver slots are kept and re-factored with ``update`` (the symbolic
    analysis / AMD ordering is reused), so that the factorisation of the
    current band's shift stays usable while the next edge is factored.
    """

    def __init__(self, W, d):
        n = W.shape[0]
        Wo = sp.coo_matrix(W)
        # explicit (possibly zero) diagonal entries, so that every shift has
        # the same pattern (coo -> csc sums duplicates without pruning zeros)
        Wc = sp.csc_matrix((np.r_[Wo.data, np.zeros(n)],
                            (np.r_[Wo.row, np.arange(n)], np.r_[Wo.col, np.arange(n)])),
                           shape=(n, n))
        Wc.sum_duplicates()
        Wc.sort_indices()
        up = Wo.row <= Wo.col
        Wu = sp.csc_matrix((np.r_[Wo.data[up], np.zeros(n)],
                            (np.r_[Wo.row[up], np.arange(n)], np.r_[Wo.col[up], np.arange(n)])),
                           shape=(n, n))
        Wu.sum_duplicates()
        Wu.sort_indices()
        self.Wc, self.Wu, self.d = Wc, Wu, d
        self.pos = Wu.indptr[1:] - 1  # the diagonal closes each sorted upper column
        self.full_pos = self._full_diag_pos(Wc)
        self.base_full = Wc.data.copy()
        self.base_up = Wu.data.copy()
        self.slots = [None, None]

    @staticmethod
    def _full_diag_pos(Wc):
        n = Wc.shape[0]
        col = np.repeat(np.arange(n), np.diff(Wc.indptr))
        hit = np.flatnonzero(Wc.indices == col)
        out = np.empty(n, dtype=np.int64)
        out[Wc.indices[hit]] = hit
        return out

    def factor(self, tau, rng, slot):
        """``(count, eps, solve)`` of ``W - tau A`` into solver slot 0 or 1."""
        data = self.base_full.copy()
        data[self.full_pos] -= tau * self.d
        M = sp.csc_matrix((data, self.Wc.indices, self.Wc.indptr), shape=self.Wc.shape)
        du = self.base_up.copy()
        du[self.pos] -= tau * self.d
        Mu = sp.csc_matrix((du, self.Wu.indices, self.Wu.indptr), shape=self.Wu.shape)
        cnt, eps, solve, obj = _ldl_factor(M, self.d, rng, Mu=Mu, solver=self.slots[slot])
        if _qdldl is not None and obj is not None:
            self.slots[slot] = obj
        elif obj is None:
            self.slots[slot] = None  # a failed update: start afresh next time
        return cnt, eps, solve


_LAST_LDL_NNZ = [0]


# ---------------------------------------------------------------------------
# reference / dense paths
# ---------------------------------------------------------------------------


def _solve_eigsh(W, d, k, seed, normC):
    n = W.shape[0]
    sigma = -1e-8 * normC
    rng = np.random.default_rng(seed)
    v0 = rng.standard_normal(n)
    ev, V = sla.eigsh(W.tocsc(), k, M=sp.diags(d).tocsc(), sigma=sigma, which="LM", v0=v0)
    order = np.argsort(ev)
    return ev[order], V[:, order]


def _solve_dense(W, d, k):
    s = 1.0 / np.sqrt(d)
    C = W.toarray() * s[:, None] * s[None, :]
    C = 0.5 * (C + C.T)
    ev, Y = la.eigh(C, subset_by_index=[0, k - 1])
    return ev, Y * s[:, None]


# ---------------------------------------------------------------------------
# Rayleigh-Ritz on the pencil, residuals, certificate
# ---------------------------------------------------------------------------


class _Pencil:
    """The pencil in symmetric standard form C = S W S, S = A^-1/2."""

    def __init__(self, W, d):
        self.W = W
        self.d = d
        self.sd = np.sqrt(d)
        self.s = 1.0 / self.sd
        self.n = W.shape[0]
        self._Cmat = None

    @property
    def Cmat(self):
        """``C`` as a sparse matrix (formed once: applying it then needs no block scaling)."""
        if self._Cmat is None:
            S = sp.diags(self.s)
            self._Cmat = (S @ self.W @ S).tocsr()
        return self._Cmat

    def C(self, Y):
        return self.Cmat @ Y


def _rayleigh_ritz(P, Y0, nwant=None):
    """RR of C on span(Y0) (Y0 orthonormal). Returns theta, Y, res (norms)."""
    CY0 = P.C(Y0)
    G = Y0.T @ CY0
    G = 0.5 * (G + G.T)
    # divide and conquer on the whole (small) matrix: ~3x faster than MRRR
    # ("evr") on a subset of it at m ~ 200-500, one BLAS thread
    th, U = la.eigh(G, driver="evd")
    if nwant is not None and nwant < G.shape[0]:
        th, U = th[:nwant], U[:, :nwant]
    Y = Y0 @ U
    # residuals through the sparse operator: 2 nnz(W) flops per column instead
    # of a dense (n x m x m) product
    R = P.C(Y) - Y * th
    res = np.sqrt(np.einsum("ij,ij->j", R, R))
    return th, Y, res


def _orthonormalize(X):
    """Orthonormal basis of span(X) (QR with rank revealing via R diag)."""
    Q, R = np.linalg.qr(X)
    diag = np.abs(np.diag(R))
    if diag.size == 0:
        return Q
    keep = diag > 1e-10 * diag.max()
    if not keep.all():
        Q = Q[:, keep]
        Q, _ = np.linalg.qr(Q - Q @ (Q.T @ Q - np.eye(Q.shape[1])) * 0.5)
    # second pass for orthogonality to machine precision
    Q2, R2 = np.linalg.qr(Q)
    return Q2 * np.sign(np.diag(R2))[None, :]


def _cluster_end(theta, k, res, rel_gap=1e-6):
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


def _certify(W, d, theta, res, kp, rng, timer):
    """Inertia certificate that theta[:kp] are *all* eigenvalues below tau."""
    t0 = time.perf_counter()
    lo, hi = theta[kp - 1], theta[kp]
    rnorm = float(np.sqrt(np.sum(res[:kp] ** 2)))
    out = dict(expected=int(kp), residual_bound=rnorm)
    ok = False
    for frac in (0.5, 0.35, 0.65):
        tau = lo + frac * (hi - lo)
        cnt, eps = _inertia(W, d, tau, rng)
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


# ---------------------------------------------------------------------------
# the filtered block Krylov core
# ---------------------------------------------------------------------------


CUT_MARGIN = (0.12, 0.25, 0.5)  # relative (low, target, high) extra count


def _pick_cut(W, d, k, rng, timer, info, lam_hint=None):
    """Find tau_cut with nu(tau_cut) ~ (1 + CUT_MARGIN[1]) k by inertia counts."""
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
    for _ in range(8):
        cnt, eps = _inertia(W, d, tau, rng)
        if cnt is None:  # unlucky shift: move a little
            tau *= 1.0 + 1e-3 * (1 + rng.random())
            continue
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
        return None, None
    return float(best[0]), int(best[1])


def _chebyshev_filter(Tapply, X, deg, c, scale):
    """scale * T_deg(2 T / c - I) X (three-term recurrence)."""
    if deg == 1:
        return scale * ((2.0 / c) * Tapply(X) - X)
    y0 = X
    y1 = (2.0 / c) * Tapply(X) - X
    for _ in range(deg - 1):
        y2 = 2.0 * ((2.0 / c) * Tapply(y1) - y1) - y0
        y0, y1 = y1, y2
    return scale * y1


def _block_krylov(P, Tapply, X0, kwant, kret, deg, c, scale, tol, m_max, timer, rng, info):
    """Block Lanczos on p(T), RR on the pencil. Returns (theta, Y, res) or None.

    ``kwant``: number of Ritz pairs that must converge; ``kret``: how many
    RR pairs (>= kwant + 1) to compute at the end.
    """
    n = P.n
    Q0 = _orthonormalize(X0)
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
    k_idx = max(kwant - 1, 0)
    while True:
        t0 = time.perf_counter()
        Z = np.asfortranarray(_chebyshev_filter(Tapply, Q[:, m : m + w], deg, c, scale))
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
        Cl = Ql.T @ Z
        Z -= Ql @ Cl
        C1 = Qc.T @ Z
        Z -= Qc @ C1
        C1[lo:nb] += Cl
        z1 = np.linalg.norm(Z, axis=0)
        if np.any(z1 < 1e-6 * np.maximum(z0, 1e-300)):
            C2 = Qc.T @ Z
            Z -= Qc @ C2
            C1 += C2
        H[:nb, m:nb] = C1
        Qn, R = np.linalg.qr(Z)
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
            Hs = H[:nbr, :nbr]
            Hs = 0.5 * (Hs + Hs.T)
            ke = min(kret, nbr)
            psi, S = la.eigh(Hs, driver="evd")  # all pairs: faster than a subset
            psi, S = psi[nbr - ke:], S[:, nbr - ke:]
            psi = psi[::-1].copy()
            S = np.asfortranarray(S[:, ::-1])  # positive strides: BLAS path
            rp = np.linalg.norm(R @ S[m:nb, :], axis=0)
            # attainable accuracy: rounding in p(T) is ~ eps * ||p(T)|| = eps
            err = np.maximum(rp, 0.0) / np.maximum(psi - psi_cut, 1e-300)
            floor = 50.0 * _EPS / np.maximum(psi - psi_cut, 1e-300)
            err = np.where(err <= floor, 0.0, err)
            worst = float(err[:kwant].max()) if kwant <= ke else np.inf
            # calibrate the (pessimistic) p(T) estimate with explicit pencil
            # residuals of the few worst Ritz vectors (cheap: 5 columns)
            if kwant <= ke and (worst <= 1e4 * tol or not have_room):
                idx = np.unique(np.r_[np.argsort(err[:kwant])[-4:], k_idx])
                Ys = Qc @ S[:, idx]
                CYs = P.C(Ys)
                rq = np.einsum("ij,ij->j", Ys, CYs)
                rr = np.linalg.norm(CYs - Ys * rq, axis=0)
                lamk = max(abs(rq[idx == k_idx][0]), np.finfo(float).tiny)
                true_rel = float(rr.max() / lamk)
                calib = true_rel / max(float(err[idx].max()), 1e-300)
                worst_true = worst * min(calib, 1.0)
            else:
                worst_true = worst
            history.append((nb, worst_true))
            timer.add("monitor", time.perf_counter() - t0)
            if worst_true <= tol or not have_room:
                t0 = time.perf_counter()
                # p is monotone on the wanted part, so the p(T)-Ritz vectors
                # are the pencil's Ritz vectors too: Rayleigh quotients and
                # explicit (sparse) residuals, no second dense projection.
                Y = Qc @ S[:, : min(kwant + 1, S.shape[1])]
                CY = P.C(Y)
                th = np.einsum("ij,ij->j", Y, CY)
                order = np.argsort(th, kind="stable")
                th, Y, CY = th[order], Y[:, order], CY[:, order]
                Rm = CY - Y * th
                res = np.sqrt(np.einsum("ij,ij->j", Rm, Rm))
                lamk = max(abs(th[min(kwant, th.size) - 1]), np.finfo(float).tiny)
                del CY, Rm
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


def _xk(alpha, lam_rel=0.8):
    """Chebyshev argument at lam = lam_rel * tau_cut for sigma = -alpha tau_cut."""
    return 2.0 * (1.0 + alpha) / (lam_rel + alpha) - 1.0


def _alpha_for_degree(deg, max_log_range=11.0):
    """Smallest shift factor keeping the filter's dynamic range below e^11.

    The range between the amplification of lam = 0 (x_max) and of the k-th
    eigenvalue (~0.8 tau_cut) is cosh(d acosh x_max) / cosh(d acosh x_k);
    the Krylov vectors carry the k-th eigenvectors that much weaker than the
    bottom ones, so these are resolved to ~ eps e^11 ~ 1e-11 only: a margin
    of 10 below the default ``tol``. (With e^13, degree 6 was measured to
    stall residuals at ~1.3e-10 on a perturbed torus, k = 64, and run to the
    end of the Krylov space; residuals were 1-8e-11 elsewhere, 2-15e-12
    with e^11, at the same speed.)
    """
    for alpha in (0.3, 0.4, 0.5, 0.7, 1.0, 1.4, 2.0, 3.0, 4.0):
        xmax = 2.0 * (1.0 + alpha) / alpha - 1.0
        if deg * (math.acosh(xmax) - math.acosh(_xk(alpha))) <= max_log_range:
            return alpha
    return 4.0


def _cost_degree(k_ret, n, t_solve, t_flop, b, max_deg=6):
    """Chebyshev degree minimising a simple, empirically fitted cost model.

    Krylov dimension (FAUST / torus / sphere, b = 16, alpha = 0.3):
    m(d) ~ k_ret * (1.1 + 2 / d_eff) + 400 / d_eff + 2 b, d_eff = d * rate(alpha) /
    rate(0.3) accounting for the shift needed at high degree.
    Cost: m * d * t_solve (solves) + 6 n m^2 t_flop (Gram-Schmidt twice, the
    convergence monitor and RR; fitted to the stage timers at n = 6252, k = 192,
    one BLAS thread: 3.8e-10 s per n m^2 with t_flop ~ 6-7e-11).
    """
    r03 = math.acosh(_xk(0.3))
    best = None
    for deg in range(1, max_deg + 1):
        alpha = _alpha_for_degree(deg)
        d_eff = deg * math.acosh(_xk(alpha)) / r03
        m = min(k_ret * (1.1 + 2.0 / d_eff) + 400.0 / d_eff + 2 * b, n)
        cost = m * deg * t_solve + 6.0 * n * m * m * t_flop
        if best is None or cost < best[0]:
            best = (cost, deg)
    return best[1]


#: Seconds per flop of the block Gram-Schmidt GEMMs in the degree cost model: a fixed,
#: typical one-thread value (measured 6-8e-11 here), not a timing taken at run time,
#: so that the method's choices -- hence its results, to the last bit -- do not depend
#: on the machine's load at that moment.
T_FLOP = 7.0e-11


def _krylov_solve(W, d, k, tol_eff, seed, timer, info, block=None, deg=None,
                  lam_hint=None, X0=None):
    P = _Pencil(W, d)
    n = P.n
    rng = np.random.default_rng(seed)
    if block is None:
        # measured at n = 6252-13692, one BLAS thread: block 8 beats 16 by 1.3-1.5x at
        # k = 64 (fewer Krylov vectors for the same filter), 12 is best at k = 128-192
        block = 12 if k >= 96 else 8
    kwant = k + max(4, int(math.ceil(0.03 * k)))  # k + cluster + gap
    kret = kwant + block
    # the cut first (inertia counts); the LDL fill predicts the solve cost
    tau_cut, ncut = _pick_cut(W, d, k, rng, timer, info, lam_hint=lam_hint)
    if tau_cut is None:
        info["krylov_failure"] = "could not place the spectral cut"
        return None
    # per right-hand side in blocks: ~4 nnz(L) flops at ~6 GFlop/s (the cholespy
    # block solves measured 0.15-0.18 ms at nnz(L) = 243K, n = 6252)
    t_solve = 4.0 * max(_LAST_LDL_NNZ[0], n) / 6.0e9
    if deg is None:
        deg = _cost_degree(kret, n, t_solve, T_FLOP, block)
    alpha = _alpha_for_degree(deg)
    op = _setup_operator(P, W, d, k, rng, timer, info, lam_hint=lam_hint, alpha=alpha,
                         cut=(tau_cut, ncut))
    if op is None:
        return None
    Tapply, sigma, c, xmax = op
    if X0 is None:
        X0 = rng.standard_normal((n, block))
    scale = 1.0 / _cheb_value(deg, xmax)
    info.update(sigma=float(sigma), degree=int(deg), block=int(block),
                alpha=float(alpha), t_solve_model=float(t_solve))
    m_max = int(4 * kret + 10 * block)
    m_max = min(m_max, n - block)
    tol_mon = max(tol_eff, 1e-14)
    out = _block_krylov(P, Tapply, X0, kwant, kret, deg, c, scale, tol_mon, m_max,
                        timer, rng, info)
    return out


def _setup_operator(P, W, d, k, rng, timer, info, lam_hint=None, alpha=0.3, cut=None):
    if cut is None:
        cut = _pick_cut(W, d, k, rng, timer, info, lam_hint=lam_hint)
    tau_cut, ncut = cut
    if tau_cut is None:
        info["krylov_failure"] = "could not place the spectral cut"
        return None
    info["tau_cut"] = tau_cut
    info["cut_count"] = ncut
    sigma = -alpha * tau_cut
    t0 = time.perf_counter()
    # T = A^1/2 (W - sigma A)^-1 A^1/2 = (C - sigma I)^-1 with C = A^-1/2 W A^-1/2: factor
    # the pencil's scaled matrix (same pattern, same ordering) and apply T without rescaling
    solver = _SPDSolver((P.Cmat - sigma * sp.identity(P.n, format="csr")).tocsr())
    timer.add("factor", time.perf_counter() - t0)
    info["n_factorizations"] = info.get("n_factorizations", 0) + 1
    info["cholesky_backend"] = solver.backend

    def Tapply(Y):
        return solver.solve(Y)

    c = 1.0 / (tau_cut - sigma)
    xmax = 2.0 * (1.0 / (-sigma)) / c - 1.0
    return Tapply, sigma, c, xmax


def _warm_krylov(P, W, d, Yw, k, wres, tol_eff, seed, timer, info, lam_hint):
    """One Chebyshev-filtered block step from the warm Ritz block + pencil RR."""
    rng = np.random.default_rng(seed)
    cut = _pick_cut(W, d, k, rng, timer, info, lam_hint=lam_hint)
    if cut[0] is None:
        info["krylov_failure"] = "could not place the spectral cut"
        return None
    # error reduction per degree at the k-th eigenvalue ~ exp(-acosh(x_k));
    # Rayleigh-Ritz squares it for the eigenvalues, we need it for vectors.
    lk_rel = min(max((lam_hint or 0.8 * cut[0]) / cut[0], 0.05), 0.95)
    need = math.log(max(wres, tol_eff) / tol_eff)
    deg = 10
    for dd in range(2, 11):
        al = _alpha_for_degree(dd)
        if dd * math.acosh(_xk(al, lk_rel)) >= need:
            deg = dd
            break
    op = _setup_operator(P, W, d, k, rng, timer, info, alpha=_alpha_for_degree(deg), cut=cut)
    if op is None:
        return None
    Tapply, sigma, c, xmax = op
    scale = 1.0 / _cheb_value(deg, xmax)
    info["warm"]["degree"] = deg
    t0 = time.perf_counter()
    Z = _chebyshev_filter(Tapply, Yw, deg, c, scale)
    info["n_solves"] = info.get("n_solves", 0) + deg * Yw.shape[1]
    timer.add("solve", time.perf_counter() - t0)
    t0 = time.perf_counter()
    for _ in range(2):
        Z -= Yw @ (Yw.T @ Z)
    Qn = _orthonormalize(Z)
    for _ in range(2):
        Qn -= Yw @ (Yw.T @ Qn)
    Qn = _orthonormalize(Qn)
    Qb = np.hstack([Yw, Qn])
    timer.add("orth", time.perf_counter() - t0)
    t0 = time.perf_counter()
    out = _rayleigh_ritz(P, Qb, nwant=min(Qb.shape[1], Yw.shape[1]))
    timer.add("rayleigh_ritz", time.perf_counter() - t0)
    return out


# ---------------------------------------------------------------------------
# spectrum slicing: shift-invert ARPACK band by band
# ---------------------------------------------------------------------------


SLICE_BAND = 40  # target number of eigenvalues per band (tuned, see bench)
SLICE_AUTO_MAX_K = 48  # "auto" picks slice for k below this, krylov above
_SLICE_FORCE_REFINE = False  # tests: iterative refinement in every shifted band
SLICE_LOOKAHEAD = 6  # extra eigenvalues per band: room to put the edge in a gap


def _slice_edge(th, res, lo):
    """``j`` (keep ``th[:j]``) at the widest separating gap with ``j >= lo``.

    A gap ``th[j] - th[j-1]`` separates clusters when it exceeds both a
    relative ``1e-6`` and four times the two residuals (as in
    :func:`_cluster_end`); ``None`` when no such gap exists in the window.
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


def _slice_orth_band(P, Ys, Yb):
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
            Yb = _orthonormalize(Yb)
            break
        Yb = la.solve_triangular(Rc, Yb.T, trans="T", lower=False).T
    # Rayleigh-Ritz inside the band; divide and conquer keeps the rotation
    # orthogonal to ~1e-16 (MRRR, eigh's default, loses ~1e-14 on clusters)
    CY = P.C(Yb)
    H = Yb.T @ CY
    th, U = la.eigh(0.5 * (H + H.T), driver="evd")
    Yb = Yb @ U
    R = P.C(Yb) - Yb * th
    res = np.sqrt(np.einsum("ij,ij->j", R, R))
    return th, Yb, res, dev


def _slice_solve(P, W, d, k, normC, tol, seed, timer, info, band=None, lookahead=None):
    """Spectrum slicing (see the module docstring).

    Returns ``(theta, Y, res, cert_ok)`` with ``theta`` ascending (``k' >= k``
    values, the last band's edge in a gap after the k-th cluster), ``Y``
    orthonormal in the symmetric form, or ``None`` (reason in
    ``info["slice_failure"]``).
    """
    n = P.n
    band = int(band or SLICE_BAND)
    look = int(lookahead or SLICE_LOOKAHEAD)
    rng = np.random.default_rng(seed)
    sd = P.sd
    nb = max(1, int(round((k + look) / band)))
    mb = int(math.ceil(k / nb))
    sig0 = -1e-8 * normC  # W - sig0 A is SPD: Cholesky for the first band
    t0 = time.perf_counter()
    spd = _SPDSolver((W - sig0 * sp.diags(d)).tocsr())
    timer.add("factor", time.perf_counter() - t0)
    info["n_factorizations"] = info.get("n_factorizations", 0) + 1
    info["cholesky_backend"] = spd.backend
    t0 = time.perf_counter()
    ldl = _ShiftedLDL(W, d)
    timer.add("edge_factor", time.perf_counter() - t0)
    solve, sigma, cur = spd.solve, sig0, None
    refine = False
    # residual the factorisations must allow (tol relative to ~ lambda_k)
    lam_weyl = 4.0 * math.pi * k / float(d.sum())
    r_target_floor = 1e3 * _EPS * normC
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
                mu, Y = sla.eigsh(T, want, which="LM" if Qt is None else "LA", ncv=ncv,
                                  v0=v0, tol=0.0)
            except (sla.ArpackNoConvergence, sla.ArpackError) as exc:
                timer.add("arpack", time.perf_counter() - t0)
                bands.append(dict(sigma=float(sigma), want=int(want), ncv=int(ncv),
                                  error=type(exc).__name__))
                continue
            timer.add("arpack", time.perf_counter() - t0)
            t0 = time.perf_counter()
            CY = P.C(Y)
            th = np.einsum("ij,ij->j", Y, CY)
            order = np.argsort(th, kind="stable")
            th, Y, CY = th[order], Y[:, order], CY[:, order]
            R = CY - Y * th
            res = np.sqrt(np.einsum("ij,ij->j", R, R))
            del CY, R
            j = _slice_edge(th, res, remaining if last else want - look)
            if not last:
                # an edge very close to an eigenvalue makes the next band's
                # shift-invert operator ill-conditioned (less accurate pairs
                # at the far end of that band): when the look-ahead holds no
                # gap of at least a third of the mean spacing (inside a
                # multiplet), search the upper half of the band as well
                spacing = (th[-1] - th[0]) / max(th.size - 1, 1)
                if j is None or th[j] - th[j - 1] < spacing / 3.0:
                    j2 = _slice_edge(th, res, max(1, want // 2))
                    if j2 is not None and (
                            j is None or th[j2] - th[j2 - 1] > 2.0 * (th[j] - th[j - 1])):
                        j = j2
            timer.add("rayleigh_ritz", time.perf_counter() - t0)
            rec = dict(sigma=float(sigma), want=int(want), ncv=int(ncv),
                       n_solves=int(nsolve[0] - ns0))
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
            rec.update(accepted=int(j), edge=tau, count=cnt, expected=int(c + j),
                       ldl_backward_error=float(eps))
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
        refine = eps > r_target or _SLICE_FORCE_REFINE
        t0 = time.perf_counter()
        thb, Yb, resb, dev = _slice_orth_band(P, Ys, Y[:, :j])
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
    rnorm = float(np.sqrt(np.sum(res ** 2)))
    cert = dict(expected=int(kp), residual_bound=rnorm, tau=edge["tau"], count=edge["count"],
                ldl_backward_error=float(edge["eps"]))
    ok = (edge["count"] == kp and th[-1] + rnorm + 10 * edge["eps"] < edge["tau"]
          and edge["tau"] + 10 * edge["eps"] < edge["hi"])
    cert["passed"] = bool(ok)
    info["certificate"] = cert
    return th, Y, res, bool(ok)


# ---------------------------------------------------------------------------
# public entry point
# ---------------------------------------------------------------------------


def _finish(theta, Y, res, k, P, method, info, timer, t_start, tol):
    lam = np.array(theta[:k], dtype=float)
    X = Y[:, :k] * P.s[:, None]
    lamk = max(abs(lam[-1]), np.finfo(float).tiny)
    lam_max = float(np.max(np.abs(lam))) if lam.size else 0.0
    lam[np.abs(lam) < tol * lam_max] = 0.0
    residual = float(np.max(res[:k]) / lamk) if k else 0.0
    info["seconds"] = dict(timer.t)
    info["seconds"]["total"] = time.perf_counter() - t_start
    return EigenResult(eigenvalues=lam, eigenvectors=X, method=method,
                       residual=residual, info=info)


def _explicit_residuals(P, lam, X):
    Y = X * P.sd[:, None]
    R = P.C(Y) - Y * lam
    return np.sqrt(np.einsum("ij,ij->j", R, R))


def _auto_choice(n, k, warm=False):
    """The method ``"auto"`` runs for an (n, k) problem."""
    if n <= 1200 or k > n // 4:
        return "dense"
    if warm:  # only the krylov path uses a warm start
        return "krylov"
    # measured crossover (benchmarks/bench_eigensolve.py, 2 cores, one BLAS
    # thread, n = 5K-14K): slicing and the block Krylov method tie at k ~ 32,
    # the block method wins from k ~ 48 on (1.5x at k = 64, n = 13692)
    return "slice" if k < SLICE_AUTO_MAX_K else "krylov"


def eigs_laplacian(W, A, k, *, method="auto", tol=1e-10, warm_start=None, seed=0,
                   certify=None, blas_threads=1):
    """k smallest eigenpairs of ``W phi = lam A phi``; see :func:`_eigs_laplacian`.

    ``blas_threads`` caps BLAS threads while the krylov and slice paths run
    (``None``: leave BLAS alone). Their dense work is in blocks of 16-64
    columns, where threads cost more than they give: measured on 2 cores at
    n = 6252, k = 192, krylov took 1.28 s with one thread and 1.81 s with two
    (eigsh, 2.01 s and 1.42 s, keeps the caller's setting).
    """
    n = W.shape[0]
    resolved = _auto_choice(n, int(k), warm_start is not None) if method == "auto" else method
    kwargs = dict(method=method, tol=tol, warm_start=warm_start, seed=seed, certify=certify)
    if blas_threads and resolved in ("krylov", "slice"):
        from threadpoolctl import threadpool_limits

        with threadpool_limits(blas_threads, user_api="blas"):
            return _eigs_laplacian(W, A, k, **kwargs)
    return _eigs_laplacian(W, A, k, **kwargs)


def _eigs_laplacian(W, A, k, *, method="auto", tol=1e-10, warm_start=None, seed=0,
                    certify=None):
    """k smallest eigenpairs of ``W phi = lam A phi`` (see module docstring).

    Parameters
    ----------
    W : (n, n) sparse symmetric PSD matrix.
    A : (n, n) sparse diagonal positive matrix (or its diagonal as an array).
    k : number of eigenpairs.
    method : "auto" | "slice" | "krylov" | "eigsh" | "dense".
    tol : relative residual target (definition in the module docstring).
    warm_start : optional (n, k') approximate eigenvectors.
    seed : seed of the random starting block (results are deterministic).
    certify : run the inertia completeness certificate.  Default: True for the
        krylov and slice paths (where it is part of the method), False for
        eigsh/dense.  ``certify=False`` lets slice accept an uncertified result.
    """
    t_start = time.perf_counter()
    timer = _Timer()
    if not sp.issparse(W):
        W = sp.csr_matrix(np.asarray(W, dtype=float))
    W = sp.csr_matrix(W, dtype=float)
    n = W.shape[0]
    if W.shape != (n, n):
        raise ValueError("W must be square")
    d = _mass_diagonal(A, n)
    k = int(k)
    if not 1 <= k < n:
        raise ValueError(f"need 1 <= k < n (k={k}, n={n})")
    if method not in ("auto", "krylov", "slice", "eigsh", "dense"):
        raise ValueError(f"unknown method {method!r}")
    P = _Pencil(W, d)
    normC = _norm_est_C(W, d)
    info = dict(n=n, k=k, requested=method, n_solves=0, n_factorizations=0)
    rng = np.random.default_rng(seed + 7919)

    if method == "auto":
        method = _auto_choice(n, k, warm_start is not None)

    def ref_path(name, reason=None):
        t0 = time.perf_counter()
        if name == "dense":
            lam, X = _solve_dense(W, d, k)
        else:
            lam, X = _solve_eigsh(W, d, k, seed, normC)
            info["n_factorizations"] += 1
        timer.add(name, time.perf_counter() - t0)
        res = _explicit_residuals(P, lam, X)
        Y = X * P.sd[:, None]
        if reason is not None:
            info["fallback"] = reason
        do_cert = certify if certify is not None else False
        if do_cert:
            kp = _cluster_end(lam, k - 1, res) if k >= 2 else None
            # for the reference paths we can only certify up to the last
            # well separated gap below k
            if kp is not None and kp < k:
                ok, cert = _certify(W, d, lam, res, kp, rng, timer)
                info["certificate"] = cert
                info["certified"] = ok
        label = name if reason is None else f"{name}(fallback)"
        return _finish(lam, Y, res, k, P, label, info, timer, t_start, tol)

    if method in ("eigsh", "dense"):
        return ref_path(method)

    floor = 1e3 * _EPS * normC
    info["normC_bound"] = normC

    def tol_eff_for(lamk):
        return max(tol, floor / max(lamk, np.finfo(float).tiny))

    # --- slice path -----------------------------------------------------------
    if method == "slice":
        do_cert = True if certify is None else bool(certify)
        out = _slice_solve(P, W, d, k, normC, tol, seed, timer, info)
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
                return _finish(th, Y, res, k, P, "slice", info, timer, t_start, tol)
        warnings.warn(f"eigs_laplacian: slice path failed ({why}); falling back to eigsh",
                      RuntimeWarning, stacklevel=2)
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
        kp = _cluster_end(th, k, res)
        if kp is None or kp > kwant_local:
            return None, "no gap after the k-th eigenvalue"
        if float(res[:kp].max()) / max(lamk, np.finfo(float).tiny) > te:
            return None, "residual (cluster)"
        if do_cert:
            ok, cert = _certify(W, d, th, res, kp, rng, timer)
            info["certificate"] = cert
            info["certified"] = ok
            if not ok:
                return None, "inertia certificate failed"
        else:
            info["certified"] = False
        return _finish(th, Y, res, k, P, label, info, timer, t_start, tol), None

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
            Y0 = _orthonormalize(Xw * P.sd[:, None])
            th, Y, res = _rayleigh_ritz(P, Y0)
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
                    out = _warm_krylov(P, W, d, Y, k, wres, info["tol_effective"], seed,
                                       timer, info, lam_hint)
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
        info["tol_effective"] = tol_eff_for(lam_hint) if lam_hint else tol_eff_for(
            4 * math.pi * k / d.sum())
        out = _krylov_solve(W, d, k, info["tol_effective"], att["seed"], timer, info,
                            block=att["block"], lam_hint=lam_hint)
        if out is None:
            why = info.get("krylov_failure", "krylov failed")
            continue
        res_ok, why = accept(*out, label if i == 0 else label + "(retry)")
        if res_ok is not None:
            return res_ok
        info.setdefault("krylov_rejections", []).append(why)
    warnings.warn(f"eigs_laplacian: krylov path failed ({why}); falling back to eigsh",
                  RuntimeWarning, stacklevel=2)
    return ref_path("eigsh", reason=f"krylov failed: {why}")
