"""The pencil ``W phi = lam A phi`` in symmetric standard form, and the dense steps on it.

``C = A^-1/2 W A^-1/2`` (``A`` diagonal): Ritz pairs and residuals of blocks ``Y`` with
orthonormal columns in that form; eigenvectors of the pencil are ``A^-1/2 Y``.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg as la
import scipy.linalg.blas as fblas
import scipy.linalg.lapack as flapack
import scipy.sparse as sp

EPS = np.finfo(float).eps


# Dense kernels of the block methods, called through scipy's BLAS/LAPACK wrappers on
# Fortran-ordered blocks (no copies, the update in place): for the tall-skinny shapes here
# (an n x 12 block against an n x 300 basis) they beat ``@`` / ``np.linalg.qr`` on numpy's
# bundled OpenBLAS (docs/eigensolver.md, "Measured choices").


def gemm_tn(Q, Z):
    """``Q.T @ Z`` for Fortran-ordered ``(n, a)`` and ``(n, b)`` blocks; ``(a, b)``."""
    return fblas.dgemm(1.0, Q, Z, trans_a=1)


def gemm_nn(Q, C):
    """``Q @ C``; Fortran-ordered result."""
    return fblas.dgemm(1.0, Q, C)


def sub_gemm(Z, Q, C):
    """``Z - Q @ C``, in place when ``Z`` is a Fortran-ordered float64 block; returns it."""
    return fblas.dgemm(-1.0, Q, C, 1.0, Z, overwrite_c=1)


def thin_qr(Z):
    """Householder QR of a tall ``(n, b)`` block (LAPACK ``geqrf`` / ``orgqr``): ``(Q, R)``,
    the same factors as ``np.linalg.qr(Z)``."""
    b = Z.shape[1]
    qr, tau, _work, info = flapack.dgeqrf(Z)
    if info != 0:
        raise np.linalg.LinAlgError(f"dgeqrf failed (info={info})")
    R = np.triu(qr[:b])
    Q, _work, info = flapack.dorgqr(qr, tau)
    if info != 0:
        raise np.linalg.LinAlgError(f"dorgqr failed (info={info})")
    return Q, R


def mass_diagonal(A, n):
    """The diagonal ``(n,)`` of the lumped mass ``A`` (sparse, dense or already a vector), checked."""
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


def norm_estimate(W, d):
    """Cheap upper bound of ||C||_2, C = A^-1/2 W A^-1/2 (Gershgorin)."""
    Wa = abs(W)
    s = 1.0 / np.sqrt(d)
    rows = s * (Wa @ s)
    return float(rows.max()) if rows.size else 1.0


class Timer:
    """Seconds per stage, summed (``info["seconds"]``)."""

    def __init__(self):
        self.t = {}

    def add(self, key, dt):
        self.t[key] = self.t.get(key, 0.0) + dt


class Pencil:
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
        """``C Y``."""
        return self.Cmat @ Y

    def residual_norms(self, Y, theta, CY=None):
        """Ritz residuals ``||C y_j - theta_j y_j||_2`` per column (``CY = C Y`` when known).

        Through the sparse operator: 2 nnz(W) flops per column instead of a dense
        ``(n x m x m)`` product.
        """
        R = (self.C(Y) if CY is None else CY) - Y * theta
        return np.sqrt(np.einsum("ij,ij->j", R, R))

    def ritz_pairs(self, Y):
        """Rayleigh quotients of the (orthonormal) columns of ``Y``, ascending, with residuals.

        Returns ``(theta, Y, res)``: ``Y`` (C-ordered) reordered like ``theta`` (stable sort).
        """
        # row-major blocks: the sparse product would copy a column-major one anyway, and the
        # column reductions below run several times faster on it
        Y = np.ascontiguousarray(Y)
        CY = self.C(Y)
        th = np.einsum("ij,ij->j", Y, CY)
        order = np.argsort(th, kind="stable")
        if np.any(order != np.arange(order.size)):  # (Ritz values usually come sorted)
            th, Y, CY = th[order], Y[:, order], CY[:, order]
        # residual C y - theta y in place, in row blocks that stay in cache
        step = max(1, (1 << 18) // max(Y.shape[1], 1))
        for a in range(0, Y.shape[0], step):
            CY[a : a + step] -= Y[a : a + step] * th
        return th, Y, np.sqrt(np.einsum("ij,ij->j", CY, CY))


def rayleigh_ritz(P, Y0, nwant=None):
    """RR of C on span(Y0) (Y0 orthonormal). Returns theta, Y, res (norms)."""
    CY0 = P.C(Y0)
    G = Y0.T @ CY0
    G = 0.5 * (G + G.T)
    # divide and conquer on the whole (small) matrix: faster than MRRR ("evr") on a subset
    th, U = la.eigh(G, driver="evd")
    if nwant is not None and nwant < G.shape[0]:
        th, U = th[:nwant], U[:, :nwant]
    Y = Y0 @ U
    return th, Y, P.residual_norms(Y, th)


def orthonormalize(X):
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
