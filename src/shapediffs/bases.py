"""Function bases on a mesh, each carrying its own inner-product matrices.

A basis ``B`` of ``L^2(S)`` with ``k`` elements represents a function ``f`` on
the ``n`` vertices of ``S`` by a coefficient vector ``c`` (``k,``) with
``f = B.reconstruct(c)``.  Every basis exposes the matrices of the two inner
products of the paper (Definitions 1 and 2) in its own coordinates,

    h_a(f, g) = c_f^T  B.inner_product("area")      c_g
    h_c(f, g) = c_f^T  B.inner_product("conformal") c_g

so that Eq. 3, ``D = (H^M)^+ F^T H^N F``, is written once (in
:mod:`shapediffs.differences`) for every combination of bases:

=================  ======================  ======================
basis              area matrix ``H_a``     conformal ``H_c``
=================  ======================  ======================
:class:`LBBasis`   identity ``(k, k)``     ``diag(lambda)``
:class:`HatBasis`  mass ``A`` ``(n, n)``   stiffness ``W`` ``(n, n)``
=================  ======================  ======================

The conformal matrices are singular (constants); footnote 1 of the paper
defines the conformal difference modulo constants, which is what the
pseudo-inverse :meth:`Basis.solve_inner` computes.
"""

from __future__ import annotations

import warnings
from functools import cached_property
from pathlib import Path

import numpy as np
import scipy.sparse as sp
import scipy.sparse.csgraph as csgraph
import scipy.sparse.linalg as spla

from . import _checks as ck
from ._atomic import atomic_open
from .mesh import Mesh
from .operators import Operators, laplacian_operators

__all__ = ["Basis", "LBBasis", "HatBasis", "lb_basis", "hat_basis", "normalize_signs"]

KINDS = ("area", "conformal")


def _check_kind(kind: str) -> str:
    if not isinstance(kind, str) or kind not in KINDS:
        raise ValueError(f"unknown inner product {kind!r}: use 'area' or 'conformal'")
    return kind


def _check_mesh(mesh):
    ck.instance(mesh, Mesh, "mesh", "a Mesh (shapediffs.load_mesh or Mesh(vertices, faces))")


def _rows(x, name, n, what):
    """``x`` (dense or sparse, 1-D or 2-D) with ``n`` rows of real finite numbers."""
    x = ck.real_array(x, name, ndim=(1, 2), sparse=True)
    if x.shape[0] != n:
        raise ValueError(f"{name} has {x.shape[0]} rows, expected {n} ({what})")
    return x


class Basis:
    """Abstract basis of functions on the vertices of one mesh.

    Attributes
    ----------
    mesh : Mesh
    operators : Operators
        Stiffness ``W`` and mass ``A`` of the mesh (hat-basis inner products).
    size : int
        Number of basis functions ``k``.
    family : str
        The family of the basis functions: ``"lb"`` (Laplace-Beltrami eigenfunctions) or ``"hat"``
        (piecewise-linear hat functions); stored as ``"basis"`` in a store's entries.  (``kind`` is
        the area or conformal inner product, :meth:`inner_product`.)
    """

    family = "abstract"

    def __init__(self, mesh: Mesh, operators: Operators):
        self.mesh = mesh
        self.operators = operators
        self._derived = {}

    def derived(self, key, compute):
        """``compute()``, evaluated once per basis and ``key`` and kept with it: matrices derived from the basis
        that a higher layer needs for every member of a collection (e.g. an extrinsic inner product)."""
        if key not in self._derived:
            self._derived[key] = compute()
        return self._derived[key]

    # -- interface -------------------------------------------------------
    @property
    def size(self) -> int:  # pragma: no cover - abstract
        raise NotImplementedError

    @property
    def n_vertices(self) -> int:
        return self.operators.n_vertices

    def inner_product(self, kind: str):
        """Matrix ``H`` (``size x size``) of the area or conformal inner product."""
        raise NotImplementedError

    def solve_inner(self, kind: str, X):
        """``H^+ X``: apply the pseudo-inverse of the inner-product matrix.

        Parameters
        ----------
        kind : {"area", "conformal"}
        X : (size,) or (size, p) array, or sparse (size, p)
        """
        raise NotImplementedError

    def project(self, f, *, check_input: bool = True):
        """Coefficients of vertex functions ``f`` (``n,`` or ``n, p``) in this basis.

        ``check_input=False`` skips the validation of ``f`` (real, finite, one row per vertex), for callers
        that pass values they made from a basis themselves.
        """
        raise NotImplementedError

    def reconstruct(self, c):
        """Vertex values (``n,`` or ``n, p``) of coefficients ``c`` (``size,`` or ``size, p``)."""
        raise NotImplementedError

    def values(self):
        """The basis functions as columns: (n, size) array (sparse identity for hat)."""
        raise NotImplementedError

    def __repr__(self):
        return f"{type(self).__name__}(mesh={self.mesh.name!r}, size={self.size})"


# ---------------------------------------------------------------------------
# Hat basis
# ---------------------------------------------------------------------------


class _StiffnessPinv:
    """Exact ``W^+ X`` for a symmetric stiffness matrix whose kernel is the
    indicator functions of the mesh's connected components.

    On each component one vertex is pinned, the reduced (positive definite)
    system is factorised once, right-hand sides are first projected onto the
    range of ``W`` and solutions onto the orthogonal complement of the kernel,
    which is the minimum-norm solution, i.e. the Moore-Penrose pseudo-inverse.
    """

    def __init__(self, W: sp.csr_matrix):
        n = W.shape[0]
        n_comp, labels = csgraph.connected_components(W, directed=False)
        self.n = n
        self.labels = labels
        self.n_comp = n_comp
        first = np.full(n_comp, -1)
        order = np.arange(n)[::-1]
        first[labels[order]] = order  # smallest index of each component
        keep = np.ones(n, dtype=bool)
        keep[first] = False
        self.keep = keep
        self.counts = np.bincount(labels, minlength=n_comp).astype(np.float64)
        Wr = sp.csc_matrix(W[keep][:, keep])
        self._solve = spla.factorized(Wr) if Wr.shape[0] else None

    def _remove_component_means(self, X):
        sums = np.zeros((self.n_comp, X.shape[1]))
        np.add.at(sums, self.labels, X)
        return X - (sums / self.counts[:, None])[self.labels]

    def __call__(self, X):
        X = np.asarray(X.toarray() if sp.issparse(X) else X, dtype=np.float64)
        one = X.ndim == 1
        X2 = X[:, None] if one else X
        B = self._remove_component_means(X2)
        Y = np.zeros_like(B)
        if self._solve is not None:
            Br = B[self.keep]
            Y[self.keep] = np.column_stack([self._solve(Br[:, j]) for j in range(Br.shape[1])])
        Y = self._remove_component_means(Y)
        return Y[:, 0] if one else Y


class HatBasis(Basis):
    """The finite-element hat (vertex indicator) basis: ``size == n``.

    Inner products: ``H_a = A`` (mass), ``H_c = W`` (stiffness), both sparse.
    """

    family = "hat"

    @property
    def size(self) -> int:
        return self.n_vertices

    def inner_product(self, kind):
        return self.operators.mass if _check_kind(kind) == "area" else self.operators.stiffness

    @cached_property
    def _stiffness_pinv(self):
        return _StiffnessPinv(self.operators.stiffness)

    def solve_inner(self, kind, X):
        if _check_kind(kind) == "area":
            inv = sp.diags(1.0 / self.operators.mass_diagonal)
            return inv @ X
        return self._stiffness_pinv(X)

    def project(self, f, *, check_input: bool = True):
        return _rows(f, "f", self.n_vertices, f"one per vertex of {self.mesh.name!r}") if check_input else f

    def reconstruct(self, c):
        return _rows(c, "c", self.size, "one per basis function")

    def values(self):
        return sp.identity(self.n_vertices, format="csr")


def hat_basis(
    mesh: Mesh, *, operators: Operators | None = None, laplacian: str = "auto", mass: str = "voronoi"
) -> HatBasis:
    """Hat basis of ``mesh`` (operators computed with ``laplacian`` and ``mass`` unless given)."""
    _check_mesh(mesh)
    ops = operators if operators is not None else laplacian_operators(mesh, laplacian=laplacian, mass=mass)
    return HatBasis(mesh, ops)


# ---------------------------------------------------------------------------
# Laplace-Beltrami basis
# ---------------------------------------------------------------------------


def normalize_signs(eigenvectors: np.ndarray, mass_diagonal: np.ndarray) -> np.ndarray:
    """Fix the sign of each eigenvector deterministically.

    The sign makes the area-weighted third moment ``sum_i a_i phi_i^3``
    positive; where that is negligible (symmetric functions) the entry of
    largest magnitude (first such index) is made positive.

    Parameters
    ----------
    eigenvectors : (n, k) array
    mass_diagonal : (n,) array

    Returns
    -------
    (n, k) array, a sign-flipped copy.
    """
    phi = np.array(ck.real_array(eigenvectors, "eigenvectors", ndim=2), dtype=np.float64, copy=True)
    mass_diagonal = ck.real_array(mass_diagonal, "mass_diagonal", ndim=1)
    if mass_diagonal.size != phi.shape[0]:
        raise ValueError(f"mass_diagonal has {mass_diagonal.size} entries, eigenvectors {phi.shape[0]} rows")
    cube = phi * phi  # in-place products, not phi**3: numpy's float power is ~10x slower
    cube *= phi
    third = mass_diagonal @ cube
    scale = mass_diagonal @ np.abs(cube, out=cube)
    sign = np.sign(third)
    weak = np.flatnonzero(~(np.abs(third) > 1e-6 * scale))
    if weak.size:  # (nearly) symmetric functions: the sign of the largest entry
        sub = phi[:, weak]
        sign[weak] = np.sign(sub[np.argmax(np.abs(sub), axis=0), np.arange(weak.size)])
    sign[sign == 0] = 1.0
    phi *= sign
    return phi


class LBBasis(Basis):
    """The ``k`` lowest Laplace-Beltrami eigenfunctions, ``W phi = lambda A phi``.

    Eigenvectors are ``A``-orthonormal (``Phi^T A Phi = I``), so the area
    inner product is the identity and the conformal one ``diag(lambda)``.
    Eigenvalues below ``1e-10 * lambda_max`` are set to exactly 0 (the constant
    mode of each connected component).

    Attributes
    ----------
    eigenvalues : (k,) array, ascending
    eigenvectors : (n, k) array
    """

    family = "lb"

    def __init__(self, mesh, operators, eigenvalues, eigenvectors, *, info=None):
        super().__init__(mesh, operators)
        lam = np.array(eigenvalues, dtype=np.float64)
        lam[lam < 1e-10 * max(abs(lam).max(), 1e-300)] = 0.0
        self.eigenvalues = lam
        self.eigenvectors = np.ascontiguousarray(eigenvectors, dtype=np.float64)
        self.info = dict(info or {})
        if self.eigenvectors.shape != (operators.n_vertices, lam.size):
            raise ValueError(
                f"eigenvectors have shape {self.eigenvectors.shape}, expected ({operators.n_vertices}, {lam.size})"
            )

    @property
    def size(self) -> int:
        return self.eigenvalues.size

    def truncate(self, k: int) -> LBBasis:
        """The first ``k`` eigenfunctions as a new basis."""
        k = ck.integer(k, "k")
        if not 0 < k <= self.size:
            raise ValueError(f"cannot truncate a basis of size {self.size} to {k}")
        return LBBasis(self.mesh, self.operators, self.eigenvalues[:k], self.eigenvectors[:, :k], info=self.info)

    def inner_product(self, kind):
        if _check_kind(kind) == "area":
            return np.eye(self.size)
        return np.diag(self.eigenvalues)

    @cached_property
    def _lam_pinv(self):
        lam = self.eigenvalues
        out = np.zeros_like(lam)
        nz = lam > 0
        out[nz] = 1.0 / lam[nz]
        return out

    def solve_inner(self, kind, X):
        X = X.toarray() if sp.issparse(X) else np.asarray(X)
        if _check_kind(kind) == "area":
            return X
        return self._lam_pinv[:, None] * X if X.ndim == 2 else self._lam_pinv * X

    def project(self, f, *, check_input: bool = True):
        if check_input:
            f = _rows(f, "f", self.n_vertices, f"one per vertex of {self.mesh.name!r}")
        return self.eigenvectors.T @ (self.operators.mass @ f)

    def reconstruct(self, c):
        return self.eigenvectors @ _rows(c, "c", self.size, "one per basis function")

    def values(self):
        return self.eigenvectors

    def heat_kernel(self, t: float, vertices=None) -> np.ndarray:
        """Coefficients of the heat kernel ``k_t(p, .)`` centred at vertices.

        Returns
        -------
        (k, len(vertices)) array: column ``j`` is ``exp(-t lambda) * phi(p_j)``.
        """
        t = ck.real_number(t, "t")
        if vertices is not None:
            vertices = ck.index_array(np.atleast_1d(vertices), "vertices")
            if vertices.size and (vertices.min() < -self.n_vertices or vertices.max() >= self.n_vertices):
                raise ValueError(f"vertices must be vertex indices of {self.mesh.name!r} (0..{self.n_vertices - 1})")
            vertices = vertices.astype(np.int64)
        rows = self.eigenvectors if vertices is None else self.eigenvectors[vertices]
        return np.exp(-t * self.eigenvalues)[:, None] * rows.T


def _cache_path(cache_dir, mesh: Mesh, ops: Operators, k: int) -> Path:
    from ._version import __version__

    major = __version__.split(".")[0]
    key = f"{mesh.content_hash[:32]}-{ops.laplacian}-{ops.lumping}-k{k}-v{major}.npz"
    return Path(cache_dir) / key


def lb_basis(
    mesh: Mesh,
    k: int,
    *,
    operators: Operators | None = None,
    laplacian: str = "auto",
    mass: str = "voronoi",
    solver: str = "auto",
    warm_start=None,
    cache_dir=None,
) -> LBBasis:
    """Laplace-Beltrami basis of ``mesh`` with ``k`` eigenpairs.

    Parameters
    ----------
    mesh : Mesh
    k : int
        Number of eigenpairs (smallest eigenvalues, the zero mode included).
    operators : Operators, optional
        Precomputed stiffness and mass; else :func:`laplacian_operators`
        with ``laplacian`` and ``mass``.
    solver : str
        The eigen-solver (:func:`shapediffs.eigensolve.eigs_laplacian`).
    warm_start : (n, k') array, optional
        Approximate eigenvectors (e.g. of a shape with the same tessellation).
    cache_dir : path, optional
        Eigenpairs are read from / written to ``cache_dir`` keyed by the mesh
        content hash, the operator, the mass kind and ``k``.

    Returns
    -------
    LBBasis
    """
    from .eigensolve import eigs_laplacian

    _check_mesh(mesh)
    k = ck.integer(k, "k")
    n = mesh.n_vertices
    if not 0 < k < n:
        raise ValueError(f"mesh {mesh.name!r}: k={k} eigenpairs requested, need 0 < k < {n} (vertex count)")
    ops = operators if operators is not None else laplacian_operators(mesh, laplacian=laplacian, mass=mass)
    path = _cache_path(cache_dir, mesh, ops, k) if cache_dir is not None else None
    if path is not None and path.exists():
        try:
            with np.load(path) as z:
                lam, phi = z["eigenvalues"], z["eigenvectors"]
            if lam.shape == (k,) and phi.shape == (n, k) and np.isfinite(phi).all():
                return LBBasis(mesh, ops, lam, phi, info={"cache": str(path)})
        except Exception:  # corrupted cache entry: recompute and overwrite
            pass
        warnings.warn(f"eigenpair cache entry {path} is unreadable or stale; recomputing", RuntimeWarning)
    res = eigs_laplacian(ops.stiffness, ops.mass, k, solver=solver, warm_start=warm_start)
    phi = normalize_signs(res.eigenvectors, ops.mass_diagonal)
    basis = LBBasis(mesh, ops, res.eigenvalues, phi, info={"solver": res.solver, "residual": res.residual})
    if path is not None:
        with atomic_open(path, "wb") as fh:
            np.savez(fh, eigenvalues=basis.eigenvalues, eigenvectors=basis.eigenvectors)
    return basis
