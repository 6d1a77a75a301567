"""Sparse factorisations: Cholesky of ``W - sigma A`` (SPD) and ``LDL^T`` of ``W - tau A``.

The ``LDL^T`` gives, by Sylvester's law of inertia, the number of eigenvalues of the
pencil below ``tau`` (:func:`inertia`); cholespy (CHOLMOD) factors the SPD shifts,
SuperLU when cholespy reports the matrix not numerically SPD.
"""

from __future__ import annotations

import cholespy
import numpy as np
import qdldl
import scipy.sparse as sp
import scipy.sparse.linalg as sla


class SPDSolver:
    """Solve ``M X = B`` for SPD sparse ``M`` (cholespy, else SuperLU)."""

    def __init__(self, M):
        M = sp.csr_matrix(M)
        self.n = M.shape[0]
        self.backend = None
        try:
            self._ch = cholespy.CholeskySolverD(
                self.n,
                M.indptr.astype(np.int32),
                M.indices.astype(np.int32),
                np.ascontiguousarray(M.data, dtype=np.float64),
                cholespy.MatrixType.CSR,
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


#: Random probe vectors of the backward-error estimate of an ``LDL^T``.
N_PROBE = 4


def inertia(W, d, tau, rng):
    """Number of eigenvalues of (W, diag d) below ``tau``, via sparse LDL^T.

    Returns ``(count, eps, nnz)``: ``eps`` estimates ``||A^-1/2 E A^-1/2||_F``
    for the backward error ``E`` of the factorisation (the count is exact for
    the pencil ``(W - tau A + E, A)``), ``nnz`` the factor's fill (``nnz(L) +
    n``, which predicts the cost of a solve); ``(None, inf, 0)`` when no
    reliable factorisation could be formed.
    """
    M = (W - tau * sp.diags(d)).tocsc()
    M.sort_indices()
    cnt, eps, _solve, _solver, nnz = ldl_factor(M, d, rng)
    return cnt, eps, nnz


def ldl_factor(M, d, rng, Mu=None, solver=None):
    """Sparse ``LDL^T`` (qdldl) of the symmetric (indefinite) ``M = W - tau A``.

    Returns ``(count, eps, solve, solver, nnz)``: the number of negative pivots,
    the backward-error estimate of :func:`inertia`, a single right-hand-side
    solve ``x = M^-1 b`` with the same factors, the qdldl solver (re-factored
    with ``update`` for a matrix of the same pattern when passed back as
    ``solver``; ``Mu`` is then its upper triangle) and the fill ``nnz(L) + n``.
    ``(None, inf, None, None, 0)`` when no reliable factorisation could be formed.
    """
    n = M.shape[0]
    s = 1.0 / np.sqrt(d)
    Z = rng.standard_normal((n, N_PROBE))
    fail = (None, np.inf, None, None, 0)
    try:
        if Mu is None:
            Mu = sp.triu(M, format="csc")
        if solver is None:
            solver = qdldl.Solver(Mu, upper=True)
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
    return int(np.count_nonzero(D < 0)), eps, solver.solve, solver, int(L.nnz + n)


class ShiftedLDL:
    """Repeated ``LDL^T`` factorisations of ``W - tau A`` for varying ``tau``.

    The pattern (upper triangle, diagonal positions) is built once; two qdldl
    solver slots are kept and re-factored with ``update`` (the symbolic
    analysis / AMD ordering is reused), so that the factorisation of the
    current band's shift stays usable while the next edge is factored.
    """

    def __init__(self, W, d):
        n = W.shape[0]
        Wo = sp.coo_matrix(W)
        # explicit (possibly zero) diagonal entries, so that every shift has
        # the same pattern (coo -> csc sums duplicates without pruning zeros)
        Wc = sp.csc_matrix(
            (np.r_[Wo.data, np.zeros(n)], (np.r_[Wo.row, np.arange(n)], np.r_[Wo.col, np.arange(n)])), shape=(n, n)
        )
        Wc.sum_duplicates()
        Wc.sort_indices()
        up = Wo.row <= Wo.col
        Wu = sp.csc_matrix(
            (np.r_[Wo.data[up], np.zeros(n)], (np.r_[Wo.row[up], np.arange(n)], np.r_[Wo.col[up], np.arange(n)])),
            shape=(n, n),
        )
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
        cnt, eps, solve, obj, _nnz = ldl_factor(M, self.d, rng, Mu=Mu, solver=self.slots[slot])
        self.slots[slot] = obj  # None after a failed update: start afresh next time
        return cnt, eps, solve
