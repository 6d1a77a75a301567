"""Spectral point descriptors on a Laplace-Beltrami basis: HKS and WKS.

Both are computed from the eigenpairs ``(lambda_j, phi_j)`` of an
:class:`~shapediffs.bases.LBBasis` (all of its ``k`` eigenpairs: pass
``basis.truncate(k)`` to use fewer) and follow pyfmaps' conventions, so that
the same basis gives the same numbers:

* **HKS** (Sun, Ovsjanikov, Guibas 2009), at ``n_scales`` times
  ``t`` log-spaced from ``4 ln 10 / lambda_max`` to ``4 ln 10 / lambda_1``
  (``lambda_1`` the smallest positive eigenvalue)::

      hks_t(x) = sum_j exp(-t lambda_j) phi_j(x)^2 / sum_j exp(-t lambda_j)

* **WKS** (Aubry, Schlickewei, Cremers 2011), at ``n_energies`` log-energies
  ``e`` evenly spaced in ``[log lambda_1 + 2 sigma, log lambda_max - 2 sigma]``
  with ``sigma = 7 (log lambda_max - log lambda_1) / n_energies``, over the
  positive eigenvalues only::

      wks_e(x) = sum_j g_e(lambda_j) phi_j(x)^2 / sum_j g_e(lambda_j),
      g_e(lambda) = exp(-(e - log lambda)^2 / (2 sigma^2))

* **Landmark** versions replace ``phi_j(x)^2`` by ``phi_j(l) phi_j(x)``
  (the heat / wave kernel centred at a landmark vertex ``l``): one column per
  (landmark, scale), landmark-major (column ``i * n_scales + s``).

Every column is then divided by its ``L2(A)`` norm ``sqrt(sum_i a_i f_i^2)``
(pyfmaps' ``normalization="l2"``), so that descriptors of shapes of different
size and resolution are comparable. pyfmaps' ``subsample_step=s`` is
``wks(basis, n)[:, ::s]``. One's own per-vertex features are any ``(n, d)``
array; :func:`l2_normalize` gives them the same column scaling.
"""

from __future__ import annotations

import numpy as np

from ..bases import LBBasis

__all__ = ["heat_times", "hks", "l2_normalize", "wave_energies", "wks"]


def _spectrum(basis: LBBasis, what: str) -> tuple[np.ndarray, np.ndarray]:
    if not isinstance(basis, LBBasis):
        raise TypeError(f"{what} needs an LBBasis (Laplace-Beltrami eigenpairs), got {type(basis).__name__}")
    lam = np.abs(basis.eigenvalues)
    if np.count_nonzero(lam > 0) < 2:
        raise ValueError(
            f"{what}: the basis of mesh {basis.mesh.name!r} has fewer than 2 positive eigenvalues "
            f"(size {basis.size}); use a basis with more eigenpairs"
        )
    return lam, basis.eigenvectors


def _check_count(n: int, name: str) -> int:
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise ValueError(f"{name} must be a positive integer, got {n!r}")
    return int(n)


def _check_vertices(landmarks, n: int) -> np.ndarray:
    lm = np.asarray(landmarks)
    if lm.ndim != 1 or lm.size == 0 or not np.issubdtype(lm.dtype, np.integer):
        raise ValueError(f"landmarks must be a non-empty (L,) integer array of vertices, got {lm.dtype} {lm.shape}")
    if lm.min() < 0 or lm.max() >= n:
        raise ValueError(f"landmarks: vertex indices must lie in [0, {n}), got {lm.min()} to {lm.max()}")
    return lm.astype(np.int64)


def heat_times(eigenvalues, n_scales: int) -> np.ndarray:
    """The HKS times: ``n_scales`` values log-spaced in ``[4 ln 10 / lambda_max, 4 ln 10 / lambda_1]``.

    ``lambda_1`` is the smallest positive eigenvalue (``eigenvalues``: ``(k,)``, ascending or not).
    """
    lam = np.abs(np.asarray(eigenvalues, dtype=np.float64))
    pos = lam[lam > 0]
    return np.geomspace(4 * np.log(10) / pos.max(), 4 * np.log(10) / pos.min(), _check_count(n_scales, "n_scales"))


def wave_energies(eigenvalues, n_energies: int) -> tuple[np.ndarray, float]:
    """The WKS log-energies ``(n_energies,)`` and the Gaussian width ``sigma`` (see the module docstring)."""
    lam = np.abs(np.asarray(eigenvalues, dtype=np.float64))
    pos = lam[lam > 0]
    n_energies = _check_count(n_energies, "n_energies")
    e_min, e_max = np.log(pos.min()), np.log(pos.max())
    sigma = 7 * (e_max - e_min) / n_energies
    return np.linspace(e_min + 2 * sigma, e_max - 2 * sigma, n_energies), float(sigma)


def l2_normalize(basis, X) -> np.ndarray:
    """Divide each column of ``X`` (``(n, d)`` vertex values) by its norm ``sqrt(X^T A X)``.

    ``A`` is the basis' (lumped, diagonal) mass matrix; columns of zero norm are left at zero.
    Returns a new ``(n, d)`` float64 array.
    """
    X = np.array(X, dtype=np.float64)
    if X.ndim == 1:
        X = X[:, None]
    a = basis.operators.mass_diagonal
    if X.shape[0] != a.size:
        raise ValueError(f"descriptors have {X.shape[0]} rows, the mesh {basis.mesh.name!r} has {a.size} vertices")
    norms = np.sqrt(np.einsum("n,nd,nd->d", a, X, X))
    norms[norms == 0] = 1.0
    X /= norms[None, :]
    return X


def _kernel_signature(phi, coefs, landmarks) -> np.ndarray:
    """``(n, T)`` or ``(n, L*T)``: ``sum_j coefs[t, j] phi_j(l) phi_j(x) / sum_j coefs[t, j]``."""
    coefs = coefs / coefs.sum(axis=1, keepdims=True)  # (T, K) scaled as pyfmaps' scaled=True
    if landmarks is None:
        return np.square(phi) @ coefs.T
    weights = phi[landmarks][:, None, :] * coefs[None, :, :]  # (L, T, K)
    return phi @ weights.reshape(-1, phi.shape[1]).T


def hks(basis: LBBasis, n_scales: int = 100, *, landmarks=None, normalize: bool = True) -> np.ndarray:
    """Heat kernel signature at ``n_scales`` log-spaced times (module docstring).

    Parameters
    ----------
    basis : LBBasis
        All its ``k`` eigenpairs are used (pyfmaps uses 128: ``basis.truncate(128)``).
    n_scales : int
        Number of times ``t``.
    landmarks : (L,) int array, optional
        Vertices of ``basis.mesh``; when given, returns the landmark HKS ``k_t(l, x)`` instead.
    normalize : bool
        Divide each column by its ``L2(A)`` norm (as pyfmaps does).

    Returns
    -------
    (n, n_scales) array, or (n, L * n_scales) with landmarks (column ``i * n_scales + s``: landmark ``i``, time ``s``).
    """
    lam, phi = _spectrum(basis, "hks")
    times = heat_times(lam, n_scales)
    lm = None if landmarks is None else _check_vertices(landmarks, phi.shape[0])
    out = _kernel_signature(phi, np.exp(-np.outer(times, lam)), lm)
    return l2_normalize(basis, out) if normalize else out


def wks(basis: LBBasis, n_energies: int = 100, *, landmarks=None, normalize: bool = True) -> np.ndarray:
    """Wave kernel signature at ``n_energies`` log-energies (module docstring).

    Parameters
    ----------
    basis : LBBasis
        Its positive eigenpairs are used (pyfmaps uses 128 eigenpairs: ``basis.truncate(128)``).
    n_energies : int
        Number of energies ``e``; also sets the width ``sigma``.
    landmarks : (L,) int array, optional
        Vertices of ``basis.mesh``; when given, returns the landmark WKS instead.
    normalize : bool
        Divide each column by its ``L2(A)`` norm (as pyfmaps does).

    Returns
    -------
    (n, n_energies) array, or (n, L * n_energies) with landmarks (landmark-major columns).
    """
    lam, phi = _spectrum(basis, "wks")
    keep = lam > 1e-8 * lam.max()
    lam, phi = lam[keep], phi[:, keep]
    energies, sigma = wave_energies(lam, n_energies)
    coefs = np.exp(-np.square(energies[:, None] - np.log(lam)[None, :]) / (2 * sigma**2))
    lm = None if landmarks is None else _check_vertices(landmarks, phi.shape[0])
    out = _kernel_signature(phi, coefs, lm)
    return l2_normalize(basis, out) if normalize else out
