"""Landmark correspondences: pairs of vertices known to match.

A landmark array is ``(L, 2)`` int64: column 0 is a 0-based vertex of the
source ``M``, column 1 the 0-based vertex of the target ``N`` it matches
(the same order as a map ``T: N -> M`` read backwards: ``T[pairs[:, 1]]``
should equal ``pairs[:, 0]``).

A landmark file is plain text, one pair per line, two 0-based integers
(source vertex, target vertex) separated by white space or a comma; ``#``
starts a comment, blank lines are skipped::

    # source target
    412 3977
    1203 88

The refinements (ZoomOut, Discrete Optimization) keep the pairs in every
functional map they fit from a pointwise map: :func:`fit_with_landmarks`.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import scipy.linalg

from .sampling import fit_on_samples

__all__ = ["LANDMARK_WEIGHT", "check_landmarks", "fit_with_landmarks", "read_landmarks"]

_COLUMNS = ("source", "target")


def _validate(arr: np.ndarray, n_source: int, n_target: int, where, what: str) -> np.ndarray:
    """Range and duplicate checks on an ``(L, 2)`` int64 array; ``where(i)`` names row ``i``."""
    if arr.shape[0] == 0:
        raise ValueError(f"{what}: no landmark pairs; give at least one 'source target' pair or no landmarks at all")
    sizes = (int(n_source), int(n_target))
    one_based = [bool(arr[:, c].min() >= 1 and arr[:, c].max() == sizes[c]) for c in range(2)]
    for c in range(2):
        col = arr[:, c]
        bad = np.flatnonzero((col < 0) | (col >= sizes[c]))
        if bad.size:
            i = int(bad[0])
            hint = (
                "; the indices look 1-based (none is 0, the largest equals the vertex count): subtract 1"
                if one_based[c]
                else ""
            )
            raise ValueError(
                f"{where(i)}: {_COLUMNS[c]} vertex {int(col[i])} is out of range, the {_COLUMNS[c]} mesh has "
                f"{sizes[c]} vertices (valid: 0 to {sizes[c] - 1}){hint}"
            )
    for c in range(2):
        col = arr[:, c]
        order = np.argsort(col, kind="stable")
        dup = np.flatnonzero(col[order][1:] == col[order][:-1])
        if dup.size:
            first, second = sorted((int(order[dup[0]]), int(order[dup[0] + 1])))
            raise ValueError(
                f"{where(second)}: {_COLUMNS[c]} vertex {int(col[second])} is already a landmark at "
                f"{where(first)}; each vertex may be used once per side"
            )
    return arr


def check_landmarks(pairs, n_source: int, n_target: int, what: str = "landmarks") -> np.ndarray:
    """Validate landmark pairs against the sizes of the two meshes.

    Parameters
    ----------
    pairs : (L, 2) array_like of int
        Column 0: vertex of the source ``M``; column 1: vertex of the target ``N``; 0-based.
    n_source, n_target : int
        Vertex counts of ``M`` and ``N``.
    what : str
        Name used in error messages (an argument or file name).

    Returns
    -------
    (L, 2) int64 array, a fresh copy.

    Raises
    ------
    ValueError
        One line naming ``what`` and the offending row: wrong shape, non-integer values, an index out of
        range (with a hint when the input looks 1-based), or a vertex used twice on one side.
    """
    try:
        raw = np.asarray(pairs)
    except (TypeError, ValueError) as exc:  # ragged lists
        raise ValueError(f"{what}: cannot read as an (L, 2) integer array ({exc})") from None
    if raw.ndim != 2 or raw.shape[1] != 2:
        raise ValueError(
            f"{what}: expected an (L, 2) array of (source vertex, target vertex) pairs, got shape {raw.shape}"
        )
    if raw.dtype == bool or not (np.issubdtype(raw.dtype, np.integer) or np.issubdtype(raw.dtype, np.floating)):
        raise ValueError(f"{what}: vertex indices must be integers, got dtype {raw.dtype}")
    if np.issubdtype(raw.dtype, np.floating):
        bad = np.flatnonzero(~np.all(np.isfinite(raw) & (raw == np.round(raw)), axis=1))
        if bad.size:
            i = int(bad[0])
            raise ValueError(f"{what}: row {i}: {raw[i].tolist()} are not integer vertex indices")
    arr = raw.astype(np.int64)
    return _validate(arr, n_source, n_target, lambda i: f"{what}: row {i}", what)


def read_landmarks(path, n_source: int, n_target: int) -> np.ndarray:
    """Read a landmark file (two 0-based vertex indices per line: source, target).

    Parameters
    ----------
    path : str or Path
    n_source, n_target : int
        Vertex counts of the source ``M`` and the target ``N``.

    Returns
    -------
    (L, 2) int64 array: column 0 vertices of ``M``, column 1 vertices of ``N``.

    Raises
    ------
    ValueError
        One line naming the file and line: unreadable file, a line without exactly two integers, an index out of
        range (with a hint when the file looks 1-based), a vertex used twice on one side, or no pairs at all.
    """
    path = Path(path)
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise ValueError(f"landmark file {path}: cannot read it ({exc.__class__.__name__}: {exc})") from None
    rows, lines = [], []
    for lineno, line in enumerate(text.splitlines(), start=1):
        body = line.split("#", 1)[0].replace(",", " ").split()
        if not body:
            continue
        if len(body) != 2:
            raise ValueError(f"{path} line {lineno}: expected two vertex indices 'source target', got {line.strip()!r}")
        try:
            pair = (int(body[0]), int(body[1]))
        except ValueError:
            raise ValueError(f"{path} line {lineno}: {line.strip()!r} is not two integer vertex indices") from None
        for c, (v, size) in enumerate(zip(pair, (n_source, n_target), strict=True)):
            if not -(2**63) <= v < 2**63:  # too large for int64 (the smaller ones: _validate)
                raise ValueError(
                    f"{path} line {lineno}: {_COLUMNS[c]} vertex {v} is out of range, the {_COLUMNS[c]} mesh has "
                    f"{size} vertices (valid: 0 to {size - 1})"
                )
        rows.append(pair)
        lines.append(lineno)
    arr = np.array(rows, dtype=np.int64).reshape(-1, 2)
    return _validate(arr, n_source, n_target, lambda i: f"{path} line {lines[i]}", f"landmark file {path}")


#: The landmark pairs' weight in every functional map fitted from a pointwise map (:func:`fit_with_landmarks`):
#: together a fifth of the area of the rows fitted. Their own vertex areas (about ``L / n``) would leave them
#: lost among the other rows; much more makes a few vertex-quantised pairs bend the rest of the map
#: (docs/landmarks.md: 0, 0.2 and 1 measured).
LANDMARK_WEIGHT = 0.2


def fit_with_landmarks(basis_to, k_to: int, rows, T, basis_from, k_from: int, landmarks=None) -> np.ndarray:
    """The functional map ``X`` ``(k_to, k_from)`` of a pointwise map, fitted so that it keeps the landmarks.

    Without landmarks: :func:`~shapediffs.matching.sampling.fit_on_samples` of ``Phi_from[T, :k_from]``
    (``Phi_to[rows, :k_to] X ~ Phi_from[T]``, mass-weighted). With landmarks, the rows of their vertices on the
    fitted side give way to one row per pair, ``Phi_to[l_to] X ~ Phi_from[l_from]``, each weighing
    :data:`LANDMARK_WEIGHT` ``/ L`` of the area of ``rows``.

    Parameters
    ----------
    basis_to, basis_from : LBBasis
        The fitted side (rows of ``X``: ``N`` for ``C: L2(M) -> L2(N)``) and the other side.
    k_to, k_from : int
    rows : (s,) int array or None
        Vertices of ``basis_to.mesh`` the pointwise map is given at (None: every vertex).
    T : (s,) int array
        Their matches, vertices of ``basis_from.mesh`` (``(n_to,)`` with ``rows=None``).
    landmarks : (L, 2) int array, optional
        Column 0: vertices of ``basis_from.mesh``, column 1: their partners on ``basis_to.mesh`` (the
        project's ``(source, target)`` order for ``C: L2(M) -> L2(N)``; reversed columns for the map back).

    Returns
    -------
    (k_to, k_from) array.
    """
    pulled = basis_from.eigenvectors[T, :k_from]
    if landmarks is None:
        return fit_on_samples(basis_to, k_to, rows, pulled)
    frm, to = np.asarray(landmarks)[:, 0], np.asarray(landmarks)[:, 1]
    mass = basis_to.operators.mass_diagonal
    rows = np.arange(mass.size) if rows is None else np.asarray(rows)
    free = ~np.isin(rows, to)
    A = basis_to.eigenvectors[rows[free], :k_to]
    Aw = A * mass[rows[free], None]
    P = basis_to.eigenvectors[to, :k_to]
    w = LANDMARK_WEIGHT * mass[rows].sum() / to.size
    gram = Aw.T @ A + w * (P.T @ P)
    rhs = Aw.T @ pulled[free] + w * (P.T @ basis_from.eigenvectors[frm, :k_from])
    return scipy.linalg.solve(gram, rhs, assume_a="pos")
