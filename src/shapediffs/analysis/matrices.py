"""Matrices from what the analyses accept: a ShapeDifference, a FunctionalMap or an array.

One difference becomes a matrix by :func:`shapediffs.differences.as_matrix`.
"""

from __future__ import annotations

import numpy as np

from ..differences import as_matrix

__all__ = ["as_stack", "as_map_matrix", "constant_modes"]


def as_stack(diffs) -> np.ndarray:
    """Dense (n, k, k) stack of a sequence of differences or an array."""
    if diffs is None:
        return None
    if isinstance(diffs, np.ndarray):
        X = np.asarray(diffs, dtype=np.float64)
        if X.ndim == 2:
            X = X[None]
    else:
        X = np.stack([as_matrix(D) for D in diffs])
    if X.ndim != 3 or X.shape[1] != X.shape[2]:
        raise ValueError(f"expected square difference matrices (n, k, k), got {X.shape}")
    return X


def as_map_matrix(G) -> np.ndarray:
    """Dense matrix of a FunctionalMap, a sparse matrix or an array."""
    m = getattr(G, "matrix", G)
    m = m.toarray() if hasattr(m, "toarray") else m
    return np.asarray(m, dtype=np.float64)


def constant_modes(D) -> int:
    """Constant modes of a conformal difference: zero eigenvalues of its LB basis (1 without one)."""
    basis = getattr(D, "basis", None)
    lam = getattr(basis, "eigenvalues", None)
    return int(np.count_nonzero(lam == 0)) if lam is not None else 1
