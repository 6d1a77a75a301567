"""The functional-map energy: its terms, operators, weights, value, gradient and Hessian.

Directions as everywhere in the package: ``C`` is ``F: L2(M) -> L2(N)``, a
``(k_N, k_M)`` matrix taking coefficients in the first ``k_M`` eigenfunctions
of the source ``M`` to the first ``k_N`` of the target ``N`` (pyfmaps'
``FM_12`` with mesh1 = ``M``, mesh2 = ``N``). With descriptors
``a = Phi_M^T A_M f_M`` (``(k_M, d)``) and ``b = Phi_N^T A_N f_N``
(``(k_N, d)``), the energy is

    E(C) = mu_descr / 2 * ||C a - b||^2                            descriptor preservation
         + mu_lap   / 2 * sum_ij mask_ij C_ij^2                    Laplacian commutativity
         + mu_dcomm / 2 * sum_s ||C X_s - Y_s C||^2                descriptor commutativity
         + mu_orient/ 2 * sum_s ||C G_s - H_s C||^2                orientation preservation

* ``mask`` ``(k_N, k_M)``: ``(lambda_i^M - lambda_j^N)^2`` ("plain",
  ``||C Lambda_M - Lambda_N C||^2``) or the resolvent mask of Ren et al. 2019
  ("resolvent", bounded: :func:`laplacian_mask`).
* ``X_s = Phi_M^T A_M diag(f_s) Phi_M`` ``(k_M, k_M)``, ``Y_s`` the same on
  ``N``: multiplication by descriptor ``s`` (Nogneng and Ovsjanikov 2017).
* ``G_s = Phi_M^T A_M O_s Phi_M``, where ``O_s g = <n x grad f_s, grad g>``
  averaged at the vertices (Ren, Poulenard, Wonka, Ovsjanikov 2018):
  commuting with it preserves the orientation, so a left/right mirror costs
  energy; ``H_s`` the same on ``N``, negated for orientation-reversing maps.
* ``mu_t = w_t / (sum_u w_u) / tau_t``: the user's weights, normalised to sum 1,
  divided by pyfmaps' "canonical" scales ``tau_t`` (:func:`canonical_scales`),
  which make each term of order 1 for a map of the size of the identity.

Every term is a quadratic form in ``C``: :meth:`FmapEnergy.hessian` gives the
``(k_N k_M, k_N k_M)`` Hessian over ``C.ravel()`` (row-major) for direct solves,
:meth:`FmapEnergy.value_and_gradient` the value and gradient by a few dense
products (no loop over descriptors) for L-BFGS.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

__all__ = [
    "FmapEnergy",
    "canonical_scales",
    "effective_descriptor_count",
    "laplacian_mask",
    "multiplication_operators",
    "orientation_operators",
    "resolvent_mask",
]

_CHUNK_BYTES = 64 * 2**20


def resolvent_mask(source_eigenvalues, target_eigenvalues, gamma: float = 0.5) -> np.ndarray:
    """Resolvent Laplacian mask (Ren et al., SGP 2019) ``(k_N, k_M)``.

    Both spectra are divided by their common maximum; with ``r(l) = (l^gamma - i)^-1``,
    ``mask_ij = |r(lambda_j^M) - r(lambda_i^N)|^2``. Bounded, zero where eigenvalues agree.
    """
    if not 0 < gamma <= 1:
        raise ValueError(f"resolvent gamma must lie in (0, 1], got {gamma}")
    lam_m = np.abs(np.asarray(source_eigenvalues, dtype=np.float64))
    lam_n = np.abs(np.asarray(target_eigenvalues, dtype=np.float64))
    scale = max(lam_m.max(), lam_n.max())
    gm, gn = (lam_m / scale) ** gamma, (lam_n / scale) ** gamma
    re_m, re_n = gm / (gm**2 + 1), gn / (gn**2 + 1)
    im_m, im_n = 1 / (gm**2 + 1), 1 / (gn**2 + 1)
    return np.square(re_m[None, :] - re_n[:, None]) + np.square(im_m[None, :] - im_n[:, None])


def laplacian_mask(source_eigenvalues, target_eigenvalues, laplacian: str = "resolvent", gamma: float = 0.5):
    """The ``(k_N, k_M)`` Laplacian-commutativity mask (``laplacian`` as :attr:`FitOptions.laplacian`).

    ``"plain"``: ``(lambda^M_j - lambda^N_i)^2``; or ``"resolvent"``.
    """
    if laplacian == "resolvent":
        return resolvent_mask(source_eigenvalues, target_eigenvalues, gamma)
    if laplacian == "plain":
        lam_m = np.asarray(source_eigenvalues, dtype=np.float64)
        lam_n = np.asarray(target_eigenvalues, dtype=np.float64)
        return np.square(lam_m[None, :] - lam_n[:, None])
    raise ValueError(f"laplacian must be 'plain' or 'resolvent', got {laplacian!r}")


def _chunk(rows: int, width: int) -> int:
    return max(1, min(rows, _CHUNK_BYTES // max(8 * width, 1)))


def multiplication_operators(eigenvectors, mass_diagonal, descr) -> np.ndarray:
    """``(d, k, k)``: ``X_s = Phi^T A diag(f_s) Phi`` for each descriptor column ``f_s``.

    Parameters
    ----------
    eigenvectors : (n, k) array ``Phi``
    mass_diagonal : (n,) lumped vertex areas ``a``
    descr : (n, d) vertex values
    """
    phi = np.ascontiguousarray(eigenvectors, dtype=np.float64)
    n, k = phi.shape
    iu, ju = np.triu_indices(k)
    out = np.zeros((descr.shape[1], iu.size))
    step = _chunk(n, iu.size)
    for lo in range(0, n, step):
        p = phi[lo : lo + step]
        out += descr[lo : lo + step].T @ (mass_diagonal[lo : lo + step, None] * p[:, iu] * p[:, ju])
    full = np.empty((descr.shape[1], k, k))
    full[:, iu, ju] = out
    full[:, ju, iu] = out
    return full


def _face_coefficients(mesh) -> np.ndarray:
    """``(m, 3, 3)``: ``S[f, c, v]``, the orientation operator's weight of edge slot ``c``
    per unit value at corner ``v``.

    pyfmaps' ``get_orientation_op`` puts, on face ``(i0, i1, i2)`` and for a function ``f``, the weights
    ``s_c = <J_c, n x grad f> / 3`` with ``J_c = n x e_c / 2`` (``e_0 = v2 - v1``, ``e_1 = v0 - v2``,
    ``e_2 = v1 - v0``); ``s_c`` is linear in the corner values of ``f``, with these coefficients.
    """
    v = np.asarray(mesh.vertices, dtype=np.float64)
    f = np.asarray(mesh.faces)
    v0, v1, v2 = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    nrm = np.asarray(mesh.face_normals, dtype=np.float64)
    area = 0.5 * np.linalg.norm(np.cross(v1 - v0, v2 - v0), axis=1)
    jc = np.stack([np.cross(nrm, v2 - v1), np.cross(nrm, v0 - v2), np.cross(nrm, v1 - v0)], axis=1) / 2
    inv = np.divide(1.0, 2 * area, out=np.zeros_like(area), where=area > 0)[:, None]  # degenerate faces: no gradient
    g1 = np.cross(nrm, v0 - v2) * inv
    g2 = np.cross(nrm, v1 - v0) * inv
    grads = np.stack([-(g1 + g2), g1, g2], axis=1)  # gradient of the corner hat functions, (m, 3, 3)
    rot = np.cross(nrm[:, None, :], grads)  # n x grad(hat_v)
    return np.einsum("mcx,mvx->mcv", jc, rot) / 3


def _orientation_pattern(mesh) -> tuple[sp.csr_matrix, sp.csr_matrix]:
    """The orientation operators' fixed sparsity pattern and how its values depend on a function.

    Returns ``coef`` ``(nnz, n)``, so that for a vertex function ``f`` the matrix ``K_f`` has values
    ``coef @ f`` on the pattern, and ``pattern`` ``(n, n)``, a CSR matrix of that pattern (values to be replaced).
    pyfmaps' entries per face and edge slot ``(I, J)`` with weight ``w`` are ``(I, J) += w``, ``(I, I) -= w``.
    """
    faces = np.asarray(mesh.faces, dtype=np.int64)
    n = mesh.n_vertices
    coef = _face_coefficients(mesh)  # (m, slot c, corner v)
    # slot pairs (I, J) and the J-index of the weight: (0, 1) -> c=1, (1, 2) -> c=2, (2, 0) -> c=0; reverse: c=0, 1, 2
    starts, ends, cs = [], [], []
    for (i, j), c_fwd, c_bwd in (((0, 1), 1, 0), ((1, 2), 2, 1), ((2, 0), 0, 2)):
        starts += [faces[:, i], faces[:, j]]
        ends += [faces[:, j], faces[:, i]]
        cs += [c_fwd, c_bwd]
    rows = np.concatenate(starts + starts)
    cols = np.concatenate(ends + starts)
    w = np.concatenate([coef[:, c, :] for c in cs] + [-coef[:, c, :] for c in cs])  # (12m, 3 corners)
    key = rows * n + cols
    uniq, pos = np.unique(key, return_inverse=True)
    corner_idx = np.concatenate([faces] * 12)  # the corners of the face of each raw entry
    coef_mat = sp.csr_matrix((w.ravel(), (np.repeat(pos, 3), corner_idx.ravel())), shape=(uniq.size, n))
    coef_mat.sum_duplicates()
    pattern = sp.csr_matrix((np.zeros(uniq.size), (uniq // n, uniq % n)), shape=(n, n))
    pattern.sort_indices()
    return coef_mat, pattern


def orientation_operators(eigenvectors, mesh, descr, *, reversing: bool = False) -> np.ndarray:
    """``(d, k, k)``: ``G_s = Phi^T A O_s Phi``, the orientation operators of the descriptor columns.

    ``O_s = A^-1 K_s`` (``K_s`` sparse, rows summing to 0), so with a diagonal mass ``G_s = Phi^T K_s Phi``.
    The values of all ``K_s`` come from one sparse product on a shared pattern, and the ``d`` products
    ``Phi^T K_s Phi`` from one dense product. ``reversing=True`` negates them (orientation-reversing maps).

    Parameters
    ----------
    eigenvectors : (n, k) array ``Phi``
    mesh : Mesh (its faces index the rows of ``Phi``)
    descr : (n, d) vertex values
    """
    phi = np.ascontiguousarray(eigenvectors, dtype=np.float64)
    n, k = phi.shape
    d = descr.shape[1]
    coef, pattern = _orientation_pattern(mesh)
    # ``coef`` rows follow the sorted (row, col) keys, which is the CSR order of ``pattern``: stack the d matrices
    # K_s vertically on that pattern and apply them to Phi in one sparse product.
    # Blocks of descriptors keep the (block, n, k) intermediate near _CHUNK_BYTES on large meshes.
    values = np.asarray(coef @ descr)  # (nnz, d)
    nnz = pattern.nnz
    out = np.empty((d, k, k))
    step = _chunk(d, n * k)
    for lo in range(0, d, step):
        c = min(step, d - lo)
        indptr = (pattern.indptr[None, :-1] + nnz * np.arange(c)[:, None]).ravel()
        stacked = sp.csr_matrix(
            (values[:, lo : lo + c].T.ravel(), np.tile(pattern.indices, c), np.append(indptr, c * nnz)),
            shape=(c * n, n),
        )
        out[lo : lo + c] = np.matmul(phi.T[None], (stacked @ phi).reshape(c, n, k))
    return -out if reversing else out


def effective_descriptor_count(*reduced) -> float:
    """pyfmaps' ``p_eff = (tr G)^2 / ||G||_F^2``, ``G = a[1:]^T a[1:]``, averaged over the given ``(k, d)`` arrays."""
    values = []
    for a in reduced:
        gram = a[1:].T @ a[1:]
        denom = np.sum(np.square(gram))
        values.append(np.square(np.trace(gram)) / denom if denom > 0 else 1.0)
    return float(np.mean(values)) if values else 1.0


def _pair_trace(ops_m, ops_n, skew: bool) -> tuple[float, float]:
    if ops_m is None or len(ops_m) == 0:
        return 0.0, 0.0
    k_m, k_n = ops_m.shape[1], ops_n.shape[1]
    positive = k_n * float(np.sum(np.square(ops_m))) + k_m * float(np.sum(np.square(ops_n)))
    if skew:
        return max(positive, 0.0), positive
    cross = 2 * float(np.trace(ops_m, axis1=1, axis2=2) @ np.trace(ops_n, axis1=1, axis2=2))
    return max(positive - cross, 0.0), positive


def canonical_scales(a, b, mask, dcomm=None, orient=None) -> tuple[float, float, float, float]:
    """pyfmaps' canonical normalisers ``(tau_descr, tau_lap, tau_dcomm, tau_orient)``.

    With ``m = min(k_M, k_N)`` and ``p_eff`` = :func:`effective_descriptor_count` ``(a, b)``::

        tau_descr  = m / k_M * ||a[1:]||^2 / p_eff
        tau_lap    = m / (k_M k_N) * sum(mask)
        tau_dcomm  = m / (k_M k_N) * sum_s (k_N ||X_s||^2 + k_M ||Y_s||^2 - 2 tr X_s tr Y_s) / p_eff
        tau_orient = m / (k_M k_N) * sum_s (k_N ||G_s||^2 + k_M ||H_s||^2) / p_eff

    i.e. each term's mean value over maps ``C`` of the size of the identity. A degenerate term gets 1.

    Parameters
    ----------
    a : (k_M, d), b : (k_N, d) reduced descriptors; mask : (k_N, k_M);
    dcomm, orient : pairs ``((d, k_M, k_M), (d, k_N, k_N))`` of operator stacks, or None.
    """
    k_m, k_n = a.shape[0], b.shape[0]
    m = min(k_m, k_n)
    p_eff = max(effective_descriptor_count(a, b), 1e-12)

    def guard(value):
        return value if value > 0 else 1.0

    def ops_tau(pair, skew):
        if pair is None:
            return 1.0
        total, positive = _pair_trace(pair[0], pair[1], skew)
        if total <= 1e-12 * positive:
            return 1.0
        return total * m / (k_m * k_n) / p_eff

    tau_descr = guard(m * float(np.sum(np.square(a[1:]))) / k_m / p_eff)
    tau_lap = guard(m * float(np.sum(mask)) / (k_m * k_n))
    return tau_descr, tau_lap, ops_tau(dcomm, False), ops_tau(orient, True)


def _block_diagonal(block: np.ndarray, count: int) -> np.ndarray:
    """``I_count (x) block``, ``(count k, count k)`` for a ``(k, k)`` block: ``np.kron(np.eye(count), block)``'s
    values without its ``count^2`` block products."""
    k = block.shape[0]
    out = np.zeros((count * k, count * k))
    for i in range(count):
        out[i * k : (i + 1) * k, i * k : (i + 1) * k] = block
    return out


@dataclass(frozen=True, eq=False)
class _OperatorTerm:
    """``mu / 2 sum_s ||C X_s - Y_s C||^2`` with the operator stacks laid out for single products."""

    mu: float
    x: np.ndarray  # (d, k_M, k_M)
    y: np.ndarray  # (d, k_N, k_N)

    def __post_init__(self):
        d, k_m, _ = self.x.shape
        k_n = self.y.shape[1]
        object.__setattr__(self, "_x_cols", np.ascontiguousarray(self.x.transpose(1, 0, 2).reshape(k_m, d * k_m)))
        object.__setattr__(self, "_x_rows", np.ascontiguousarray(self.x.transpose(0, 2, 1).reshape(d * k_m, k_m)))
        object.__setattr__(self, "_y_rows", np.ascontiguousarray(self.y.reshape(d * k_n, k_n)))

    def residual(self, C) -> np.ndarray:
        """``(k_N, d, k_M)``: ``C X_s - Y_s C`` for every ``s``."""
        d, k_m, _ = self.x.shape
        k_n = C.shape[0]
        cx = (C @ self._x_cols).reshape(k_n, d, k_m)
        yc = (self._y_rows @ C).reshape(d, k_n, k_m).transpose(1, 0, 2)
        return cx - yc

    def value_and_gradient(self, C):
        d, k_m, _ = self.x.shape
        k_n = C.shape[0]
        r = self.residual(C)
        grad = r.reshape(k_n, d * k_m) @ self._x_rows
        grad -= self._y_rows.T @ np.ascontiguousarray(r.transpose(1, 0, 2)).reshape(d * k_n, k_m)
        return 0.5 * self.mu * float(np.sum(np.square(r))), self.mu * grad

    def row_blocks(self) -> np.ndarray:
        """``(k_N, k_M, k_M)``: the Hessian's diagonal blocks, one per row ``i`` of ``C``.

        ``mu (sum_s X_s X_s^T + (sum_s Y_s^T Y_s)_ii I - sum_s (Y_s)_ii (X_s + X_s^T))``.
        """
        xx = np.einsum("sab,scb->ac", self.x, self.x)
        yy_diag = np.einsum("sba,sba->a", self.y, self.y)
        y_diag = np.einsum("sii->si", self.y)
        blocks = xx[None] + yy_diag[:, None, None] * np.eye(xx.shape[0])[None]
        blocks -= np.einsum("si,sab->iab", y_diag, self.x + self.x.transpose(0, 2, 1))
        return self.mu * blocks

    def hessian(self) -> np.ndarray:
        """``(k_N k_M, k_N k_M)`` over ``C.ravel()``.

        ``mu sum_s (I (x) X X^T + Y^T Y (x) I - Y (x) X - Y^T (x) X^T)``.
        """
        d, k_m, _ = self.x.shape
        k_n = self.y.shape[1]
        xx = np.einsum("sab,scb->ac", self.x, self.x)
        yy = np.einsum("sba,sbc->ac", self.y, self.y)
        kron = (self.y.reshape(d, k_n * k_n).T @ self.x.reshape(d, k_m * k_m)).reshape(k_n, k_n, k_m, k_m)
        kron = kron.transpose(0, 2, 1, 3).reshape(k_n * k_m, k_n * k_m)
        h = _block_diagonal(xx, k_n)  # I (x) X X^T
        for a in range(k_m):  # + Y^T Y (x) I: Y^T Y on the a-th diagonal of every block
            h[a::k_m, a::k_m] += yy
        h -= kron
        h -= kron.T
        return self.mu * h


class FmapEnergy:
    """The quadratic energy of a functional map ``C`` ``(k_N, k_M)`` (see the module docstring).

    Parameters
    ----------
    a : (k_M, d) array
        Source descriptors in the basis of ``M``.
    b : (k_N, d) array
        Target descriptors in the basis of ``N``.
    mask : (k_N, k_M) array
        Laplacian-commutativity mask.
    mu : (4,) floats
        Effective weights ``(mu_descr, mu_lap, mu_dcomm, mu_orient)`` (already divided by the scales).
    dcomm, orient : pairs of ``(d, k_M, k_M)``, ``(d, k_N, k_N)`` operator stacks, or None
        Required when the matching ``mu`` is positive.

    Attributes
    ----------
    shape : (k_N, k_M)
    """

    def __init__(self, a, b, mask, mu, dcomm=None, orient=None):
        self.a = np.ascontiguousarray(a, dtype=np.float64)
        self.b = np.ascontiguousarray(b, dtype=np.float64)
        self.mask = np.ascontiguousarray(mask, dtype=np.float64)
        self.mu = tuple(float(m) for m in mu)
        self.shape = (self.b.shape[0], self.a.shape[0])
        if self.mask.shape != self.shape:
            raise ValueError(f"mask has shape {self.mask.shape}, expected {self.shape}")
        self._ops = {}
        for name, mu_t, pair in (("dcomm", self.mu[2], dcomm), ("orient", self.mu[3], orient)):
            if mu_t > 0:
                if pair is None:
                    raise ValueError(f"the {name} term has a positive weight but no operators")
                self._ops[name] = _OperatorTerm(mu_t, np.asarray(pair[0], np.float64), np.asarray(pair[1], np.float64))

    def _as_matrix(self, C) -> np.ndarray:
        C = np.asarray(C, dtype=np.float64)
        return C.reshape(self.shape)

    def terms(self, C) -> dict:
        """Value of each weighted term at ``C``: ``{"descr", "lap", "dcomm", "orient"}`` -> float."""
        C = self._as_matrix(C)
        mu_d, mu_l = self.mu[0], self.mu[1]
        out = {
            "descr": 0.5 * mu_d * float(np.sum(np.square(C @ self.a - self.b))) if mu_d > 0 else 0.0,
            "lap": 0.5 * mu_l * float(np.sum(self.mask * np.square(C))) if mu_l > 0 else 0.0,
            "dcomm": 0.0,
            "orient": 0.0,
        }
        for name, term in self._ops.items():
            out[name] = term.value_and_gradient(C)[0]
        return out

    def value(self, C) -> float:
        """``E(C)`` for a ``(k_N, k_M)`` (or flattened) ``C``."""
        return float(sum(self.terms(C).values()))

    def value_and_gradient(self, C) -> tuple[float, np.ndarray]:
        """``E(C)`` and ``dE/dC`` ``(k_N, k_M)``."""
        C = self._as_matrix(C)
        energy, grad = 0.0, np.zeros(self.shape)
        mu_d, mu_l = self.mu[0], self.mu[1]
        if mu_d > 0:
            r = C @ self.a - self.b
            energy += 0.5 * mu_d * float(np.sum(np.square(r)))
            grad += mu_d * (r @ self.a.T)
        if mu_l > 0:
            mc = self.mask * C
            energy += 0.5 * mu_l * float(np.sum(mc * C))
            grad += mu_l * mc
        for term in self._ops.values():
            e, g = term.value_and_gradient(C)
            energy += e
            grad += g
        return energy, grad

    def gradient(self, C) -> np.ndarray:
        """``dE/dC`` ``(k_N, k_M)``."""
        return self.value_and_gradient(C)[1]

    def hessian_product(self, V) -> np.ndarray:
        """``H V`` ``(k_N, k_M)`` for a direction ``V`` ``(k_N, k_M)``, without forming ``H``."""
        V = self._as_matrix(V)
        out = self.mu[0] * (V @ self.a) @ self.a.T + self.mu[1] * (self.mask * V)
        for term in self._ops.values():
            out += term.value_and_gradient(V)[1]  # the operator terms are purely quadratic
        return out

    def row_blocks(self) -> np.ndarray:
        """``(k_N, k_M, k_M)``: the diagonal blocks of the Hessian, one per row of ``C``.

        A block-Jacobi preconditioner.
        """
        k_n, k_m = self.shape
        idx = np.arange(k_m)
        blocks = np.broadcast_to(self.mu[0] * (self.a @ self.a.T), (k_n, k_m, k_m)).copy()
        blocks[:, idx, idx] += self.mu[1] * self.mask
        for term in self._ops.values():
            blocks += term.row_blocks()
        return blocks

    @property
    def separable(self) -> bool:
        """True when only the descriptor and Laplacian terms are active: each row of ``C`` is independent."""
        return not self._ops

    def row_systems(self) -> tuple[np.ndarray, np.ndarray]:
        """For a separable energy, ``(k_N, k_M, k_M)`` matrices ``H_i`` and ``(k_N, k_M)`` right-hand sides ``r_i``.

        Row ``i`` of the minimiser solves ``H_i c_i = r_i`` with
        ``H_i = mu_descr a a^T + mu_lap diag(mask_i)``, ``r_i = mu_descr a b_i``.
        """
        if not self.separable:
            raise ValueError("row_systems: the operator terms couple the rows of C")
        mu_d, mu_l = self.mu[0], self.mu[1]
        aat = mu_d * (self.a @ self.a.T)
        h = np.broadcast_to(aat, (self.shape[0],) + aat.shape).copy()
        idx = np.arange(self.shape[1])
        h[:, idx, idx] += mu_l * self.mask
        return h, mu_d * (self.b @ self.a.T)

    def hessian(self) -> tuple[np.ndarray, np.ndarray]:
        """The quadratic form over ``x = C.ravel()``: ``E = x^T H x / 2 - r^T x + const``.

        Returns ``H`` ``(k_N k_M, k_N k_M)`` and ``r`` ``(k_N k_M,)``; memory ``8 (k_N k_M)^2`` bytes.
        """
        k_n = self.shape[0]
        mu_d, mu_l = self.mu[0], self.mu[1]
        h = _block_diagonal(mu_d * (self.a @ self.a.T), k_n)
        h[np.diag_indices_from(h)] += mu_l * self.mask.ravel()
        for term in self._ops.values():
            h += term.hessian()
        return h, (mu_d * (self.b @ self.a.T)).ravel()
