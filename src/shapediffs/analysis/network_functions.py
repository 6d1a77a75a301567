"""Functions most preserved, most variable, or most contrasting over a collection's differences.

The differences ``D_i`` ``(m, m)`` of a collection, all in one basis (a base's, or the latent basis of a
limit shape, :mod:`shapediffs.limit_shape`), act on the same functions: ``D_i f`` says how shape ``i``
changes the inner products of ``f`` (Section 3). Quadratic forms over the collection single out
functions (Section 8):

* :func:`variation_functions`: the eigenvectors of ``S = (1/n) sum_i (D_i - Dbar)^T (D_i - Dbar)``
  (``D`` symmetrised, ``Dbar`` their mean): ``f^T S f`` is how differently the shapes act on a unit
  ``f``; the smallest eigenvalues give the functions most preserved over the collection, the largest
  the most variable;
* :func:`contrast_functions`: the eigenvectors of ``mean_{i in A} D_i - mean_{i in B} D_i``: the largest
  positive eigenvalues give the functions whose area (or Dirichlet energy) is larger on the shapes of
  group ``A`` than on those of ``B``, the most negative ones the other way.

The functions come back as coefficients in the differences' basis; on a mesh they are ``Phi c`` (the
base's basis), or ``Phi_i Y_i c`` on each shape of a network
(:meth:`~shapediffs.matching.network.MapNetwork.embedding`).
"""

from __future__ import annotations

import numpy as np

__all__ = ["contrast_functions", "variation_functions"]


def _stack(diffs) -> np.ndarray:
    D = np.asarray(diffs, dtype=np.float64)
    if D.ndim != 3 or D.shape[1] != D.shape[2] or D.shape[0] < 2:
        raise ValueError(f"expected at least two (m, m) differences as an (n, m, m) array, got shape {D.shape}")
    return (D + D.transpose(0, 2, 1)) / 2


def variation_functions(diffs):
    """Functions ordered from the most preserved to the most variable over a collection.

    Parameters
    ----------
    diffs : (n, m, m) array

    Returns
    -------
    values : (m,) array
        ``f^T S f`` of each function, ascending.
    functions : (m, m) array
        Column ``c``: the unit coefficients of the function of ``values[c]``.
    """
    D = _stack(diffs)
    X = D - D.mean(0)
    S = np.einsum("iab,iac->bc", X, X) / D.shape[0]
    return np.linalg.eigh((S + S.T) / 2)


def contrast_functions(diffs, group_a, group_b):
    """Functions ordered by how much more the shapes of ``group_a`` than of ``group_b`` grow them.

    Parameters
    ----------
    diffs : (n, m, m) array
    group_a, group_b : sequences of int
        Indices of the two groups' shapes (disjoint, non-empty).

    Returns
    -------
    values : (m,) array
        ``f^T (mean_A D - mean_B D) f``, descending (positive: larger on ``A``).
    functions : (m, m) array
        Column ``c``: the unit coefficients of the function of ``values[c]``.
    """
    D = _stack(diffs)
    a, b = (np.asarray(g, dtype=np.int64) for g in (group_a, group_b))
    if a.size == 0 or b.size == 0 or np.intersect1d(a, b).size:
        raise ValueError("contrast_functions: the two groups must be non-empty and disjoint")
    if min(a.min(), b.min()) < 0 or max(a.max(), b.max()) >= D.shape[0]:
        raise ValueError(f"contrast_functions: group indices must lie in [0, {D.shape[0]})")
    vals, vecs = np.linalg.eigh(D[a].mean(0) - D[b].mean(0))
    return vals[::-1], vecs[:, ::-1]
