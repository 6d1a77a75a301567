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
    """Number of eigenvalues of (W, diag d) below ``tau``, via sparse LDL^T (qdldl).

    Returns ``(count, eps, nnz)``: ``eps`` estimates ``||A^-1/2 E A^-1/2||_F``
    for the backward error ``E`` of the factorisation (the count is exact for
    the pencil ``(W - tau A + E, A)``; :data:`N_PROBE` random probes), ``nnz``
    the factor's fill (``nnz(L) + n``, which predicts the cost of a solve);
    ``(None, inf, 0)`` when no reliable factorisation could be formed.
    """
    M = (W - tau * sp.diags(d)).tocsc()
    M.sort_indices()
    n = M.shape[0]
    s = 1.0 / np.sqrt(d)
    Z = rng.standard_normal((n, N_PROBE))
    try:
        L, D, p = qdldl.Solver(sp.triu(M, format="csc"), upper=True).factors()
    except Exception:
        return None, np.inf, 0
    if not np.all(np.isfinite(D)) or np.any(D == 0):
        return None, np.inf, 0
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
    return int(np.count_nonzero(D < 0)), eps, int(L.nnz + n)
