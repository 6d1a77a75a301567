"""Functional-map estimation from descriptors: :class:`FitOptions` and :func:`fit_fmap`.

Minimises the energy of :mod:`shapediffs.matching.energy` over ``C``
``(k_N, k_M)``, ``F: L2(M) -> L2(N)`` (source ``M``, target ``N``), with the
first column fixed as pyfmaps fixes it: the constant function of ``M`` maps to
the constant function of ``N``, ``C[:, 0] = (s sqrt(area_N / area_M), 0, ..., 0)``
(``s`` the sign of the two constant eigenvectors). The energy is quadratic, so

* ``solver="rows"`` (descriptor and Laplacian terms only): each row of ``C`` is
  an independent ``(k_M - 1)``-unknown linear solve;
* ``solver="direct"``: one dense Cholesky solve with the ``(k_N k_M)^2`` Hessian;
* ``solver="cg"``: conjugate gradients with Hessian products computed from the
  operators (never forming the Hessian), preconditioned by its diagonal blocks
  (one per row of ``C``), to a relative residual of ``1e-10``;
* ``solver="lbfgs"``: scipy's L-BFGS-B on the vectorised value and gradient,
  exactly as pyfmaps' ``FunctionalMapping.fit`` (same start, same tolerances:
  the same iterates to round-off);
* ``solver="auto"``: ``rows`` when it applies, else ``direct`` up to
  ``k_N k_M <= 1600`` (e.g. ``k = 40``), else ``cg``.

``rows`` and ``direct`` return the exact minimiser, ``cg`` one to ``1e-10``;
L-BFGS approaches it to its tolerance.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg
from scipy.optimize import fmin_l_bfgs_b
from scipy.sparse.linalg import LinearOperator, cg
from threadpoolctl import threadpool_limits

from ..bases import LBBasis
from .energy import (
    FmapEnergy,
    canonical_scales,
    laplacian_mask,
    multiplication_operators,
    orientation_operators,
)

__all__ = ["FitOptions", "fit_fmap", "fit_fmaps", "fmap_energy", "initial_fmap"]

SOLVERS = ("auto", "rows", "direct", "cg", "lbfgs")
_DIRECT_MAX = 1600
_CG_RTOL = 1e-10


@dataclass(frozen=True)
class FitOptions:
    """How :func:`fit_fmap` estimates a functional map (defaults: pyfmaps' README pipeline).

    Attributes
    ----------
    k_source, k_target : int
        Basis sizes ``k_M`` (columns of ``C``) and ``k_N`` (rows).
    w_descr, w_lap, w_dcomm, w_orient : float
        Relative weights (>= 0, normalised to sum 1) of descriptor preservation, Laplacian commutativity,
        descriptor commutativity and orientation preservation; each term is further divided by its canonical
        scale (:func:`~shapediffs.matching.energy.canonical_scales`), so only the ratios matter.
    laplacian : {"resolvent", "plain"}
        Mask of the Laplacian term: the bounded resolvent mask of Ren et al. 2019, or ``(lambda^M - lambda^N)^2``.
    resolvent_gamma : float
        Exponent of the resolvent mask, in (0, 1].
    orientation : {"preserving", "reversing"}
        Which orientation the ``w_orient`` term favours (reversing: to match a shape with its mirror image).
    solver : {"auto", "rows", "direct", "cg", "lbfgs"}
        See the module docstring.
    optinit : {"zeros", "identity"}
        L-BFGS starting point (its first column is always the fixed constant column).
    factr, pgtol : float
        L-BFGS-B stopping tolerances (scipy's meaning; pyfmaps' defaults).
    """

    k_source: int = 30
    k_target: int = 30
    w_descr: float = 1.0
    w_lap: float = 0.1
    w_dcomm: float = 1.0
    w_orient: float = 1.0
    laplacian: str = "resolvent"
    resolvent_gamma: float = 0.5
    orientation: str = "preserving"
    solver: str = "auto"
    optinit: str = "zeros"
    factr: float = 1e7
    pgtol: float = 1e-5

    def __post_init__(self):
        for name in ("k_source", "k_target"):
            k = getattr(self, name)
            if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or k < 2:
                raise ValueError(f"FitOptions.{name} must be an integer >= 2, got {k!r}")
        weights = self.weights
        if any(not np.isfinite(w) or w < 0 for w in weights) or sum(weights) <= 0:
            raise ValueError(
                f"FitOptions weights (w_descr, w_lap, w_dcomm, w_orient) must be >= 0 with a positive "
                f"sum, got {weights}"
            )
        choices = {
            "laplacian": ("resolvent", "plain"),
            "orientation": ("preserving", "reversing"),
            "solver": SOLVERS,
            "optinit": ("zeros", "identity"),
        }
        for name, allowed in choices.items():
            if getattr(self, name) not in allowed:
                raise ValueError(f"FitOptions.{name} must be one of {allowed}, got {getattr(self, name)!r}")
        if not 0 < self.resolvent_gamma <= 1:
            raise ValueError(f"FitOptions.resolvent_gamma must lie in (0, 1], got {self.resolvent_gamma}")
        if not (self.factr > 0 and self.pgtol > 0):
            raise ValueError(f"FitOptions.factr and pgtol must be positive, got {self.factr}, {self.pgtol}")

    @property
    def weights(self) -> tuple[float, float, float, float]:
        """``(w_descr, w_lap, w_dcomm, w_orient)`` as floats."""
        return (float(self.w_descr), float(self.w_lap), float(self.w_dcomm), float(self.w_orient))


def _check_inputs(source_basis, target_basis, source_descr, target_descr, options: FitOptions):
    for role, basis, k, name in (
        ("source", source_basis, options.k_source, "k_source"),
        ("target", target_basis, options.k_target, "k_target"),
    ):
        if not isinstance(basis, LBBasis):
            raise TypeError(f"fit_fmap: the {role} basis must be an LBBasis, got {type(basis).__name__}")
        if k > basis.size:
            raise ValueError(
                f"fit_fmap: FitOptions.{name}={k} exceeds the {role} basis size {basis.size} "
                f"(mesh {basis.mesh.name!r}); compute more eigenpairs or lower {name}"
            )
    out = []
    for role, basis, descr in (("source", source_basis, source_descr), ("target", target_basis, target_descr)):
        d = np.asarray(descr, dtype=np.float64)
        d = d[:, None] if d.ndim == 1 else d
        if d.ndim != 2 or d.shape[0] != basis.n_vertices:
            raise ValueError(
                f"fit_fmap: {role} descriptors must be ({basis.n_vertices}, d) (one row per vertex of "
                f"{basis.mesh.name!r}), got shape {np.shape(descr)}"
            )
        if not np.isfinite(d).all():
            raise ValueError(f"fit_fmap: {role} descriptors contain NaN or infinite values")
        out.append(d)
    if out[0].shape[1] != out[1].shape[1]:
        raise ValueError(
            f"fit_fmap: source and target descriptors must have the same number of columns, got "
            f"{out[0].shape[1]} and {out[1].shape[1]}"
        )
    return out


def fmap_energy(
    source_basis: LBBasis,
    target_basis: LBBasis,
    source_descr,
    target_descr,
    options: FitOptions | None = None,
    *,
    landmark_descr=None,
) -> FmapEnergy:
    """The energy :func:`fit_fmap` minimises, built as pyfmaps builds it.

    Parameters
    ----------
    source_basis, target_basis : LBBasis
        Bases of ``M`` and ``N``; their first ``k_source`` / ``k_target`` eigenpairs are used.
    source_descr : (n_M, d) array
    target_descr : (n_N, d) array
        Per-vertex descriptors (e.g. :func:`~shapediffs.matching.descriptors.wks`), column ``s`` of one
        corresponding to column ``s`` of the other; used as given (no normalisation here).
    options : FitOptions, optional
    landmark_descr : pair of (n_M, d') and (n_N, d') arrays, optional
        Further corresponding descriptors (landmark kernels) that enter the descriptor-preservation term
        only, not the commutativity and orientation terms (whose operators cost ``O(d k^2 n)`` to build).

    Returns
    -------
    FmapEnergy over ``(k_N, k_M)`` matrices.
    """
    options = options or FitOptions()
    f_m, f_n = _check_inputs(source_basis, target_basis, source_descr, target_descr, options)
    extra = None
    if landmark_descr is not None:
        extra = _check_inputs(source_basis, target_basis, *landmark_descr, options)
    with threadpool_limits(1, user_api="blas"):  # see fit_fmap
        return _build_energy(source_basis, target_basis, f_m, f_n, options, extra)


def _build_energy(source_basis, target_basis, f_m, f_n, options: FitOptions, extra=None) -> FmapEnergy:
    return _weighted_energy(
        source_basis, target_basis, _energy_parts(source_basis, target_basis, f_m, f_n, [options], extra), options
    )


def _energy_parts(source_basis, target_basis, f_m, f_n, options_list, extra=None):
    """``(a, b, dcomm, orient)`` for the sizes and orientation the options share; operators only where used."""
    options = options_list[0]
    k_m, k_n = options.k_source, options.k_target
    phi_m, phi_n = source_basis.eigenvectors[:, :k_m], target_basis.eigenvectors[:, :k_n]
    a_m, a_n = source_basis.operators.mass_diagonal, target_basis.operators.mass_diagonal
    a = phi_m.T @ (a_m[:, None] * f_m)
    b = phi_n.T @ (a_n[:, None] * f_n)
    if extra is not None:  # the further descriptors projected through the weighted bases: no (n, d + d') copies
        a = np.hstack([a, (a_m[:, None] * phi_m).T @ extra[0]])
        b = np.hstack([b, (a_n[:, None] * phi_n).T @ extra[1]])
    dcomm = orient = None
    if any(o.w_dcomm > 0 for o in options_list):
        dcomm = (multiplication_operators(phi_m, a_m, f_m), multiplication_operators(phi_n, a_n, f_n))
    if any(o.w_orient > 0 for o in options_list):
        orient = (
            orientation_operators(phi_m, source_basis.mesh, f_m),
            orientation_operators(phi_n, target_basis.mesh, f_n, reversing=options.orientation == "reversing"),
        )
    return a, b, dcomm, orient


def _weighted_energy(source_basis, target_basis, parts, options: FitOptions) -> FmapEnergy:
    """The energy of ``options``' weights and Laplacian mask on shared ``parts`` (:func:`_energy_parts`)."""
    a, b, dcomm, orient = parts
    k_m, k_n = options.k_source, options.k_target
    w = np.array(options.weights)
    w = w / w.sum()
    dcomm = dcomm if w[2] > 0 else None
    orient = orient if w[3] > 0 else None
    mask = laplacian_mask(
        source_basis.eigenvalues[:k_m], target_basis.eigenvalues[:k_n], options.laplacian, options.resolvent_gamma
    )
    taus = canonical_scales(a, b, mask, dcomm, orient)
    mu = w / np.array(taus)
    return FmapEnergy(a, b, mask, mu, dcomm=dcomm, orient=orient)


def initial_fmap(source_basis: LBBasis, target_basis: LBBasis, options: FitOptions | None = None) -> np.ndarray:
    """``(k_N, k_M)`` starting map: zeros or identity, with the fixed constant column (module docstring)."""
    options = options or FitOptions()
    k_m, k_n = options.k_source, options.k_target
    x0 = np.eye(k_n, k_m) if options.optinit == "identity" else np.zeros((k_n, k_m))
    sign = np.sign(source_basis.eigenvectors[0, 0] * target_basis.eigenvectors[0, 0])
    ratio = np.sqrt(target_basis.operators.mass.sum() / source_basis.operators.mass.sum())
    x0[:, 0] = 0.0
    x0[0, 0] = sign * ratio
    return x0


def _spd_solve(h, r):
    """Solve ``h x = r`` for symmetric positive semidefinite ``h`` (minimum-norm least squares if singular)."""
    try:
        return scipy.linalg.solve(h, r, assume_a="pos", check_finite=False)
    except (np.linalg.LinAlgError, scipy.linalg.LinAlgError):
        return np.linalg.lstsq(h, r, rcond=None)[0]


def _solve_rows(energy: FmapEnergy, x0):
    h, r = energy.row_systems()
    rhs = r[:, 1:] - h[:, 1:, 0] * x0[:, :1]
    sub = h[:, 1:, 1:]
    C = x0.copy()
    try:
        np.linalg.cholesky(sub)
        C[:, 1:] = np.linalg.solve(sub, rhs[:, :, None])[:, :, 0]
    except np.linalg.LinAlgError:
        C[:, 1:] = np.stack([np.linalg.lstsq(s, v, rcond=None)[0] for s, v in zip(sub, rhs, strict=False)])
    return C


def _solve_direct(energy: FmapEnergy, x0):
    h, r = energy.hessian()
    k_n, k_m = energy.shape
    free = np.ones((k_n, k_m), dtype=bool)
    free[:, 0] = False
    free, fixed = free.ravel(), ~free.ravel()
    rhs = r[free] - h[np.ix_(free, fixed)] @ x0.ravel()[fixed]
    C = x0.copy().ravel()
    C[free] = _spd_solve(h[np.ix_(free, free)], rhs)
    return C.reshape(k_n, k_m)


def _solve_cg(energy: FmapEnergy, x0):
    """Block-Jacobi preconditioned conjugate gradients on the free entries (all but column 0), matrix-free."""
    k_n, k_m = energy.shape
    blocks = energy.row_blocks()[:, 1:, 1:]
    try:
        inv_blocks = np.linalg.inv(blocks)
    except np.linalg.LinAlgError:
        inv_blocks = np.linalg.pinv(blocks, hermitian=True)
    n_free = k_n * (k_m - 1)

    def full(v):
        V = np.zeros((k_n, k_m))
        V[:, 1:] = v.reshape(k_n, k_m - 1)
        return V

    hess = LinearOperator((n_free, n_free), matvec=lambda v: energy.hessian_product(full(v))[:, 1:].ravel())
    precond = LinearOperator(
        (n_free, n_free), matvec=lambda v: np.matmul(inv_blocks, v.reshape(k_n, k_m - 1, 1)).ravel()
    )
    rhs = -energy.gradient(x0)[:, 1:].ravel()
    v, _ = cg(hess, rhs, rtol=_CG_RTOL, atol=0.0, maxiter=10 * n_free, M=precond)
    return x0 + full(v)


def _solve_lbfgs(energy: FmapEnergy, x0, options: FitOptions):
    def objective(x):
        e, g = energy.value_and_gradient(x)
        g[:, 0] = 0.0
        return e, g.ravel()

    x, _, _ = fmin_l_bfgs_b(objective, x0.ravel(), factr=options.factr, pgtol=options.pgtol)
    return x.reshape(energy.shape)


def fit_fmap(
    source_basis: LBBasis,
    target_basis: LBBasis,
    source_descr,
    target_descr,
    options: FitOptions | None = None,
    *,
    landmark_descr=None,
) -> np.ndarray:
    """Estimate the functional map ``F: L2(M) -> L2(N)`` from corresponding descriptors.

    Parameters
    ----------
    source_basis : LBBasis
        Basis of the source ``M`` (at least ``options.k_source`` eigenpairs).
    target_basis : LBBasis
        Basis of the target ``N`` (at least ``options.k_target`` eigenpairs).
    source_descr : (n_M, d) array
    target_descr : (n_N, d) array
        Per-vertex descriptors, columns in correspondence: HKS / WKS
        (:mod:`~shapediffs.matching.descriptors`), landmark kernels, or any features of one's own.
    options : FitOptions, optional
    landmark_descr : pair of (n_M, d') and (n_N, d') arrays, optional
        Descriptors for the descriptor-preservation term only (:func:`fmap_energy`).

    Returns
    -------
    (k_N, k_M) array ``C``, ``c_N = C @ c_M`` (pyfmaps' ``FM_12`` with mesh1 = ``M``, mesh2 = ``N``).
    """
    return fit_fmaps(
        source_basis, target_basis, source_descr, target_descr, [options or FitOptions()], landmark_descr=landmark_descr
    )[0]


def fit_fmaps(
    source_basis: LBBasis, target_basis: LBBasis, source_descr, target_descr, options_list, *, landmark_descr=None
) -> list[np.ndarray]:
    """:func:`fit_fmap` for several weightings of one energy, its descriptor operators built once.

    ``options_list`` (a non-empty sequence of FitOptions) must agree on ``k_source``, ``k_target`` and
    ``orientation``; they may differ in weights, Laplacian mask and solver. Returns one ``(k_N, k_M)`` map each.
    """
    options_list = list(options_list)
    first = options_list[0]
    for o in options_list[1:]:
        if (o.k_source, o.k_target, o.orientation) != (first.k_source, first.k_target, first.orientation):
            raise ValueError("fit_fmaps: the options must share k_source, k_target and orientation")
    f_m, f_n = _check_inputs(source_basis, target_basis, source_descr, target_descr, first)
    extra = None if landmark_descr is None else _check_inputs(source_basis, target_basis, *landmark_descr, first)
    # The products here are small or mid-sized (k <= ~60): they run on one BLAS thread, since extra threads gain
    # little on them and, on a busy machine, mostly wait for each other. Run pairs in parallel for throughput.
    with threadpool_limits(1, user_api="blas"):
        parts = _energy_parts(source_basis, target_basis, f_m, f_n, options_list, extra)
        return [
            _solve(_weighted_energy(source_basis, target_basis, parts, o), source_basis, target_basis, o)
            for o in options_list
        ]


def _solve(energy: FmapEnergy, source_basis, target_basis, options: FitOptions) -> np.ndarray:
    x0 = initial_fmap(source_basis, target_basis, options)
    solver = options.solver
    if solver == "auto":
        solver = "rows" if energy.separable else ("direct" if x0.size <= _DIRECT_MAX else "cg")
    if solver == "rows":
        return _solve_rows(energy, x0)
    if solver == "direct":
        return _solve_direct(energy, x0)
    if solver == "cg":
        return _solve_cg(energy, x0)
    return _solve_lbfgs(energy, x0, options)
