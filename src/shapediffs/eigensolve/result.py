"""The solver's result and error types, and the final packing of a solution."""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np


class EigensolveError(RuntimeError):
    """Raised when no path produced an acceptable result."""


@dataclass
class EigenResult:
    """Eigenpairs of ``W phi = lam A phi``.

    Attributes
    ----------
    eigenvalues : (k,) array, ascending (values below ``tol * max|lam|`` set to 0)
    eigenvectors : (n, k) array, ``A``-orthonormal columns
    solver : str
        The path that produced them (``"eigsh"``, ``"krylov"``, ``"eigsh(fallback)"``, ...).
    residual : float
        ``max_i ||W v_i - lam_i A v_i||_{A^-1} / max(|lam_k|, tiny)`` (docs/eigensolver.md).
    info : dict
        Diagnostics: counts, timings (``seconds``), certificate, fallbacks.
    """

    eigenvalues: np.ndarray  # (k,) ascending
    eigenvectors: np.ndarray  # (n, k), A-orthonormal
    solver: str
    residual: float
    info: dict = field(default_factory=dict)


def finish(theta, Y, res, k, P, solver, info, timer, t_start, tol):
    """Pack the first ``k`` pairs of ``(theta, Y)`` (symmetric form, :class:`~.pencil.Pencil` ``P``)."""
    lam = np.array(theta[:k], dtype=float)
    X = Y[:, :k] * P.s[:, None]
    lamk = max(abs(lam[-1]), np.finfo(float).tiny)
    lam_max = float(np.max(np.abs(lam))) if lam.size else 0.0
    lam[np.abs(lam) < tol * lam_max] = 0.0
    residual = float(np.max(res[:k]) / lamk) if k else 0.0
    info["seconds"] = dict(timer.t)
    info["seconds"]["total"] = time.perf_counter() - t_start
    return EigenResult(eigenvalues=lam, eigenvectors=X, solver=solver, residual=residual, info=info)
