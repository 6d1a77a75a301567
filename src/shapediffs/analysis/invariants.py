"""Conjugation-invariant descriptors of shape differences: comparing them without a cross map.

Two differences in different bases (no map between them) can only be compared
through quantities invariant under conjugation ``D -> G^-1 D G``: the singular
values of ``V`` and ``R`` (the paper's choice, exactly invariant under
orthogonal changes of basis, which a near-isometric functional map between
orthonormal LB bases approximately is) or the spectrum (sorted eigenvalues;
exactly invariant under any conjugation).  Used by the analogies
(:mod:`.analogies`, :mod:`.multiple`) and the alignment (:mod:`.alignment`).
"""

from __future__ import annotations

import numpy as np

from ..differences import as_matrix
from .matrices import constant_modes

__all__ = ["invariant_descriptor", "invariant_descriptors"]


def invariant_descriptor(
    D,
    *,
    kind: str | None = None,
    invariant: str = "singular",
    n_values: int | None = None,
    n_zero: int | None = None,
) -> np.ndarray:
    """Conjugation-invariant descriptor of a difference (no cross map needed).

    Parameters
    ----------
    D : (k, k) array or ShapeDifference
    kind : {"area", "conformal"}, optional
        Default ``D.kind`` (arrays: ``"area"``).  Conformal differences vanish
        on constants: their ``n_zero`` smallest values are dropped.
    invariant : {"singular", "spectrum"}
        Singular values, descending (the paper), or eigenvalues sorted
        descending by real part (real parts; the spectrum of ``V`` is real
        and positive for a map that preserves orientation).
    n_values : int, optional
        Keep the first (largest) ``n_values`` values.
    n_zero : int, optional
        Number of constant modes (default: zero eigenvalues of ``D.basis``, else 1).

    Returns
    -------
    (m,) array.
    """
    A = as_matrix(D)
    kind = kind if kind is not None else getattr(D, "kind", "area")
    if invariant == "singular":
        vals = np.linalg.svd(A, compute_uv=False)
    elif invariant == "spectrum":
        vals = np.sort(np.linalg.eigvals(A).real)[::-1]
    else:
        raise ValueError(f"unknown invariant {invariant!r}: use 'singular' or 'spectrum'")
    if kind == "conformal":
        z = constant_modes(D) if n_zero is None else int(n_zero)
        vals = vals[: len(vals) - z] if z else vals
    if n_values is not None:
        vals = vals[: int(n_values)]
    return vals


def invariant_descriptors(stack, kind, invariant, n_values, n_zero) -> np.ndarray:
    """:func:`invariant_descriptor` of each difference of ``stack``, stacked ``(n, m)``."""
    return np.stack(
        [invariant_descriptor(D, kind=kind, invariant=invariant, n_values=n_values, n_zero=n_zero) for D in stack]
    )
