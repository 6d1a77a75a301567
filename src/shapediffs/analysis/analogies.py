"""Shape analogies and collection alignment (Section 7.3 of the paper).

"``D`` is to ``C`` as ``B`` is to ``A``": ``D`` is the shape whose difference
from ``C`` is closest to the difference of ``B`` from ``A``.

With a cross map (:func:`analogy_scores`)
    ``G: L^2(A) -> L^2(C)`` (matrix ``(k_C, k_A)``, e.g.
    ``FunctionalMap.from_p2p(T_CA, basis_A, basis_C).matrix``) brings the
    differences to common ground without inverses (Section 4):

        score(X) = |V_{C,X} G - G V_{A,B}|_F^2 + |R_{C,X} G - G R_{A,B}|_F^2.

    Inside one collection every difference already lives on the base ``M``
    (``V_{N_i,N_j} = V_{M,N_i}^-1 V_{M,N_j}``, transported by the
    collection's maps), so ``G`` is the identity there
    (:func:`collection_analogy`).

Multiple analogies between two parallel collections (:func:`multiple_analogies`, Figure 10)
    Collection 1 (differences ``V^1_i`` from base ``M_1``) and collection 2
    (``V^2_j`` from ``M_2``) with a cross map ``G: L^2(M_1) -> L^2(M_2)``
    between the bases: the second collection's differences are transported
    to ``M_1`` (``G^+ V^2_j G``), all are embedded together by PCA (a few
    components) and matched there: each member of collection 1 to its
    nearest neighbour in collection 2, and one-to-one by
    :func:`scipy.optimize.linear_sum_assignment`.

Without a cross map (:func:`invariant_descriptor`, :func:`invariant_analogy_scores`)
    only quantities invariant under conjugation can be compared: the
    singular values of ``V`` and ``R`` (the paper's choice, exactly invariant
    under orthogonal changes of basis, which a near-isometric functional map
    between orthonormal LB bases approximately is) or the spectrum (sorted
    eigenvalues; exactly invariant under any conjugation).

Aligning two collections without a cross map (:func:`align_collections`, Figures 12, 13)
    Two collections of ``n`` shapes each, each in correspondence internally,
    none between them.  Every pair ``(i, j)`` inside a collection is
    described by the singular values (or spectrum) of
    ``V_{N_i,N_j} = V_{M,N_i}^-1 V_{M,N_j}`` (and of ``R``, pseudo-inverse),
    :func:`pair_descriptors`, and a permutation ``pi`` (shape ``i`` of the
    first collection is shape ``pi[i]`` of the second) is scored by

        S(pi) = sum_{i != j} |d^A_{ij} - d^B_{pi(i) pi(j)}|^2         (lower is better).

    ``n <= 8``: every permutation is scored (exhaustive, exact top-``k``).
    Larger ``n``: the problem is a quadratic assignment problem.  Expanding
    the square, ``S(pi) = const - 2 sum_c tr(A_c^T P B_c P^T)`` with one
    matrix pair per descriptor component ``c``; it is solved by Frank-Wolfe
    on doubly stochastic matrices (the FAQ algorithm of Vogelstein et al.
    2015, which :func:`scipy.optimize.quadratic_assignment` implements for one
    matrix pair, here for the sum over components) from several starts,
    each projected to a permutation and polished by best-improvement 2-opt
    (pairwise swaps).  The top-``k`` list is the best of all local optima
    found and their single swaps: exact for the first place whenever a
    start reaches the optimum (checked against the exhaustive result in
    ``tests/test_align.py``), heuristic for the others.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import linear_sum_assignment

from ..differences import transport

__all__ = [
    "analogy_scores",
    "collection_analogy",
    "invariant_descriptor",
    "invariant_analogy_scores",
    "Analogy",
    "rank_analogy",
    "MultipleAnalogies",
    "multiple_analogies",
    "invariant_multiple_analogies",
    "pair_differences",
    "pair_descriptors",
    "permutation_scores",
    "Alignment",
    "align_collections",
    "align_difference_sets",
    "leading_block",
    "EXHAUSTIVE_MAX",
]

#: Largest collection size aligned by scoring every permutation.
EXHAUSTIVE_MAX = 8


def _mat(D) -> np.ndarray:
    """Dense (k, k) float array of a ShapeDifference or array."""
    if hasattr(D, "dense"):
        return np.asarray(D.dense, dtype=np.float64)
    return np.asarray(D, dtype=np.float64)


def _stack(diffs) -> np.ndarray:
    """Dense (n, k, k) stack of a sequence of differences or an array."""
    if diffs is None:
        return None
    if isinstance(diffs, np.ndarray):
        X = np.asarray(diffs, dtype=np.float64)
        if X.ndim == 2:
            X = X[None]
    else:
        X = np.stack([_mat(D) for D in diffs])
    if X.ndim != 3 or X.shape[1] != X.shape[2]:
        raise ValueError(f"expected square difference matrices (n, k, k), got {X.shape}")
    return X


def _gmat(G) -> np.ndarray:
    m = getattr(G, "matrix", G)
    m = m.toarray() if hasattr(m, "toarray") else m
    return np.asarray(m, dtype=np.float64)


# ---------------------------------------------------------------------------
# One analogy
# ---------------------------------------------------------------------------


def analogy_scores(V_AB, R_AB, V_CX, R_CX, G, *, area_weight: float = 1.0, conformal_weight: float = 1.0) -> np.ndarray:
    """Scores of "X is to C as B is to A" with a cross map (lower is better).

    Parameters
    ----------
    V_AB, R_AB : (k_A, k_A) arrays or ShapeDifference
        Differences from ``A`` to ``B`` (``R_AB`` may be ``None`` when
        ``conformal_weight == 0``, likewise ``V_AB``).
    V_CX, R_CX : (n, k_C, k_C) arrays or sequences of ShapeDifference
        Differences from ``C`` to each candidate ``X``.
    G : (k_C, k_A) array or FunctionalMap
        Cross map ``G: L^2(A) -> L^2(C)``.
    area_weight, conformal_weight : float

    Returns
    -------
    (n,) array: ``w_a |V_CX G - G V_AB|_F^2 + w_c |R_CX G - G R_AB|_F^2``.
    """
    Gm = _gmat(G)
    total = None
    for D_AB, D_CX, w in ((V_AB, V_CX, area_weight), (R_AB, R_CX, conformal_weight)):
        if not w:
            continue
        A = _mat(D_AB)
        X = _stack(D_CX)
        if Gm.shape != (X.shape[1], A.shape[0]):
            raise ValueError(
                f"cross map has shape {Gm.shape}; expected (k_C, k_A) = ({X.shape[1]}, {A.shape[0]}) for G: L2(A) -> L2(C)"
            )
        res = X @ Gm - (Gm @ A)[None]
        s = w * np.einsum("nab,nab->n", res, res)
        total = s if total is None else total + s
    if total is None:
        raise ValueError("both weights are zero")
    return total


def collection_analogy(diffs, a, b, c, *, area_weight: float = 1.0, conformal_weight: float = 1.0,
                       candidates=None, invariant: str | None = None) -> "Analogy":
    """One analogy inside a collection: "? is to C as B is to A".

    All differences are relative differences on the base ``M``
    (``V_{A,B} = V_{M,A}^-1 V_{M,B}``, ``R`` with pseudo-inverses), so the cross
    map from ``A`` to ``C`` is the one induced by the collection's maps and
    :func:`analogy_scores` runs with ``G = I``.

    Parameters
    ----------
    diffs : DifferenceSet
    a, b, c : str or int
        Names (or indices) of ``A``, ``B`` and ``C``.
    candidates : sequence of str or int, optional
        Shapes ``X`` to rank (default: every member).
    invariant : {None, "singular", "spectrum"}
        ``None``: use the collection's maps (``G = I`` on the base); otherwise
        ignore them and compare conjugation-invariant descriptors
        (:func:`invariant_analogy_scores`).

    Returns
    -------
    Analogy
    """
    idx = lambda x: diffs.index(x) if isinstance(x, str) else int(x)  # noqa: E731
    ia, ib, ic = idx(a), idx(b), idx(c)
    cand = list(range(len(diffs.names))) if candidates is None else [idx(x) for x in candidates]
    V = diffs.arrays("area") if area_weight else None
    R = diffs.arrays("conformal") if conformal_weight else None

    def rel(S, i, js, conformal):  # D_{N_i, N_j} = D_i^-1 D_j (pseudo-inverse for R)
        inv = np.linalg.pinv(S[i], rcond=1e-10) if conformal else np.linalg.inv(S[i])
        return inv @ S[js]

    V_AB = rel(V, ia, ib, False) if V is not None else None
    R_AB = rel(R, ia, ib, True) if R is not None else None
    V_CX = rel(V, ic, np.asarray(cand), False) if V is not None else None
    R_CX = rel(R, ic, np.asarray(cand), True) if R is not None else None
    k = diffs.basis.size
    kw = dict(area_weight=area_weight, conformal_weight=conformal_weight)
    if invariant is None:
        scores = analogy_scores(V_AB, R_AB, V_CX, R_CX, np.eye(k), **kw)
    else:
        scores = invariant_analogy_scores(V_AB, R_AB, V_CX, R_CX, method=invariant,
                                          n_zero=_zero_modes(diffs.conformal[0]), **kw)
    names = [diffs.names[i] for i in cand]
    return rank_analogy(scores, names)


def cross_map_analogy(diffs, a, b, c, basis_a, basis_c, T_a, T_c, T_ca, *, area_weight: float = 1.0,
                      conformal_weight: float = 1.0, candidates=None) -> "Analogy":
    """One analogy inside a collection with an explicit cross map from ``A`` to ``C``.

    The collection's differences live on its base ``M``. ``V_{A,B}`` and
    ``V_{C,X}`` are first formed there (relative differences), then carried to
    ``A`` and ``C`` by conjugation with the functional maps ``F_{M,A}`` and
    ``F_{M,C}`` induced by the members' maps to the base
    (``D^A = F_{M,A} D^M F_{M,A}^-1``), and compared through the given cross
    map ``G: L^2(A) -> L^2(C)`` with :func:`analogy_scores`.

    Parameters
    ----------
    diffs : DifferenceSet
        Differences from the base, in an LB basis of size ``k``.
    a, b, c : str
        Names of ``A``, ``B``, ``C``.
    basis_a, basis_c : LBBasis
        Bases of ``A`` and ``C`` with ``k`` functions each.
    T_a, T_c : (n_A,) / (n_C,) int arrays or None
        The members' maps to the base (``A -> M``; ``None``: identical tessellation).
    T_ca : (n_C,) int array
        The cross map as a point-to-point map ``C -> A`` (one entry per vertex of ``C``).

    Returns
    -------
    Analogy
    """
    from ..maps import FunctionalMap

    k = diffs.basis.size
    if basis_a.size != k or basis_c.size != k:
        raise ValueError(f"bases of A and C need {k} functions, like the base's, got {basis_a.size} and {basis_c.size}")
    ident = lambda B: np.arange(B.n_vertices)  # noqa: E731
    F_MA = FunctionalMap.from_p2p(ident(basis_a) if T_a is None else T_a, diffs.basis, basis_a).matrix
    F_MC = FunctionalMap.from_p2p(ident(basis_c) if T_c is None else T_c, diffs.basis, basis_c).matrix
    G = FunctionalMap.from_p2p(T_ca, basis_a, basis_c).matrix
    idx = diffs.index
    ia, ib, ic = idx(a), idx(b), idx(c)
    cand = list(range(len(diffs.names))) if candidates is None else [idx(x) for x in candidates]

    def on(F, D):  # F D F^-1 for D (k, k) or (n, k, k)
        return np.linalg.solve(F.T, (F @ D).swapaxes(-1, -2)).swapaxes(-1, -2)

    parts = {}
    for kind, w, conformal in (("area", area_weight, False), ("conformal", conformal_weight, True)):
        if not w:
            parts[kind] = (None, None)
            continue
        S = diffs.arrays(kind)
        inv = (lambda X: np.linalg.pinv(X, rcond=1e-10)) if conformal else np.linalg.inv
        D_AB = inv(S[ia]) @ S[ib]
        D_CX = inv(S[ic]) @ S[np.asarray(cand)]
        parts[kind] = (on(F_MA, D_AB), on(F_MC, D_CX))
    scores = analogy_scores(parts["area"][0], parts["conformal"][0], parts["area"][1], parts["conformal"][1], G,
                            area_weight=area_weight, conformal_weight=conformal_weight)
    return rank_analogy(scores, [diffs.names[i] for i in cand])


def _zero_modes(D) -> int:
    basis = getattr(D, "basis", None)
    lam = getattr(basis, "eigenvalues", None)
    return int(np.count_nonzero(lam == 0)) if lam is not None else 1


def invariant_descriptor(D, *, kind: str | None = None, method: str = "singular", n_values: int | None = None,
                         n_zero: int | None = None) -> np.ndarray:
    """Conjugation-invariant descriptor of a difference (no cross map needed).

    Parameters
    ----------
    D : (k, k) array or ShapeDifference
    kind : {"area", "conformal"}, optional
        Default ``D.kind`` (arrays: ``"area"``).  Conformal differences vanish
        on constants: their ``n_zero`` smallest values are dropped.
    method : {"singular", "spectrum"}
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
    A = _mat(D)
    kind = kind if kind is not None else getattr(D, "kind", "area")
    if method == "singular":
        vals = np.linalg.svd(A, compute_uv=False)
    elif method == "spectrum":
        vals = np.sort(np.linalg.eigvals(A).real)[::-1]
    else:
        raise ValueError(f"unknown invariant {method!r}: use 'singular' or 'spectrum'")
    if kind == "conformal":
        z = _zero_modes(D) if n_zero is None else int(n_zero)
        vals = vals[: len(vals) - z] if z else vals
    if n_values is not None:
        vals = vals[: int(n_values)]
    return vals


def _invariants(stack, kind, method, n_values, n_zero):
    return np.stack([invariant_descriptor(D, kind=kind, method=method, n_values=n_values, n_zero=n_zero)
                     for D in stack])


def invariant_analogy_scores(V_AB, R_AB, V_CX, R_CX, *, method: str = "singular", n_values: int | None = None,
                             area_weight: float = 1.0, conformal_weight: float = 1.0, n_zero: int = 1) -> np.ndarray:
    """Scores of "X is to C as B is to A" without a cross map (lower is better).

    ``w_a |s(V_CX) - s(V_AB)|^2 + w_c |s(R_CX) - s(R_AB)|^2`` with ``s`` the
    :func:`invariant_descriptor` (singular values or spectrum).

    Parameters
    ----------
    V_AB, R_AB : (k_A, k_A) arrays or ShapeDifference
    V_CX, R_CX : (n, k_C, k_C) arrays or sequences
        ``k_C`` may differ from ``k_A``; both are truncated to ``n_values``
        (default ``min(k_A, k_C)``).
    n_zero : int
        Constant modes dropped from conformal descriptors.

    Returns
    -------
    (n,) array.
    """
    total = None
    for D_AB, D_CX, w, kind in ((V_AB, V_CX, area_weight, "area"), (R_AB, R_CX, conformal_weight, "conformal")):
        if not w:
            continue
        X = _stack(D_CX)
        A = _mat(D_AB)
        m = min(A.shape[0], X.shape[1]) - (n_zero if kind == "conformal" else 0)
        m = m if n_values is None else min(m, int(n_values))
        a = invariant_descriptor(A, kind=kind, method=method, n_values=m, n_zero=n_zero)
        x = _invariants(X, kind, method, m, n_zero)
        s = w * ((x - a) ** 2).sum(axis=1)
        total = s if total is None else total + s
    if total is None:
        raise ValueError("both weights are zero")
    return total


@dataclass
class Analogy:
    """Candidates ranked for one analogy.

    Attributes
    ----------
    order : (n,) int array, best first
    scores : (n,) array, in candidate order (lower is better)
    names : list of str or None, candidate names in candidate order
    """

    order: np.ndarray
    scores: np.ndarray
    names: list | None = None

    @property
    def best(self):
        """Index (or name, when names are known) of the best candidate."""
        i = int(self.order[0])
        return self.names[i] if self.names is not None else i

    def to_dict(self) -> dict:
        rows = []
        for i in self.order:
            row = {"index": int(i), "score": float(self.scores[i])}
            if self.names is not None:
                row["name"] = self.names[i]
            rows.append(row)
        return {"ranking": rows}


def rank_analogy(scores, names=None) -> Analogy:
    """Wrap scores (lower is better) as a ranked :class:`Analogy`."""
    s = np.asarray(scores, dtype=np.float64)
    return Analogy(np.argsort(s, kind="stable"), s, None if names is None else list(names))


# ---------------------------------------------------------------------------
# Multiple analogies between two collections
# ---------------------------------------------------------------------------


@dataclass
class MultipleAnalogies:
    """Matches between the members of two parallel collections.

    Attributes
    ----------
    assignment : (n1,) int array
        One-to-one match (linear sum assignment on ``distances``): member
        ``i`` of collection 1 goes to member ``assignment[i]`` of collection
        2 (``-1`` when ``n1 > n2`` leaves it unmatched).
    nearest : (n1,) int array
        Nearest member of collection 2 for each member of collection 1.
    distances : (n1, n2) array
    coords1, coords2 : (n1, c), (n2, c) arrays or None
        PCA coordinates (``method="pca"``).
    names1, names2 : list of str or None
    """

    assignment: np.ndarray
    nearest: np.ndarray
    distances: np.ndarray
    coords1: np.ndarray | None = None
    coords2: np.ndarray | None = None
    names1: list | None = None
    names2: list | None = None

    def to_dict(self) -> dict:
        rows = []
        for i in range(len(self.assignment)):
            j, nn = int(self.assignment[i]), int(self.nearest[i])
            row = {"index": i, "assigned": j, "nearest": nn,
                   "distance": float(self.distances[i, j]) if j >= 0 else None}
            if self.names1 is not None:
                row["name"] = self.names1[i]
            if self.names2 is not None:
                row["assigned_name"] = self.names2[j] if j >= 0 else None
                row["nearest_name"] = self.names2[nn]
            rows.append(row)
        return {"matches": rows}


def _match(Dist, names1, names2, coords1=None, coords2=None) -> MultipleAnalogies:
    rows, cols = linear_sum_assignment(Dist)
    assignment = np.full(Dist.shape[0], -1, dtype=np.int64)
    assignment[rows] = cols
    nearest = np.argmin(Dist, axis=1)
    return MultipleAnalogies(assignment, nearest, Dist, coords1, coords2,
                             None if names1 is None else list(names1), None if names2 is None else list(names2))


def multiple_analogies(V1, V2, G, *, R1=None, R2=None, method: str = "pca", n_components: int | None = None,
                       transport_by: str = "orthogonal", area_weight: float = 1.0, conformal_weight: float = 1.0,
                       names1=None, names2=None) -> MultipleAnalogies:
    """All analogies between two parallel collections with a map between their bases (Figure 10).

    Parameters
    ----------
    V1 : (n1, k1, k1) array or sequence of ShapeDifference
        Differences from the base ``M_1`` of collection 1 to its members.
    V2 : (n2, k2, k2) array or sequence
        Differences from ``M_2`` to the members of collection 2.
    G : (k2, k1) array or FunctionalMap
        Cross map ``G: L^2(M_1) -> L^2(M_2)``.
    R1, R2 : optional conformal differences, used when ``conformal_weight > 0``
    method : {"pca", "commutation"}
        ``"pca"`` (the paper): transport ``V^2_j`` to ``M_1``, embed all
        differences jointly by PCA with ``n_components`` components
        (default: the number explaining 95% of the variance) and use
        Euclidean distances there (area and conformal embeddings are
        concatenated, each weighted).  ``"commutation"``: inverse-free
        distances ``|G V^1_i - V^2_j G|_F^2`` (+ conformal), no embedding
        (Section 4); on FAUST it matches best (``docs/applications.md``).
    transport_by : {"orthogonal", "pinv"}
        How ``"pca"`` transports: ``"pinv"`` is ``G^+ V G`` (Section 4,
        :func:`shapediffs.differences.transport`); ``"orthogonal"`` (default)
        conjugates by the nearest orthogonal matrix ``Q = U W^T`` of
        ``G = U S W^T`` (``Q^T V Q``).  A near-isometric map between two
        orthonormal LB bases is nearly orthogonal, and ``G^+`` amplifies the
        error of its poorly resolved high-frequency part: on FAUST (people
        0-4, 20 person pairs) the nearest-neighbour matches rise from 0.49 to
        0.73 and the one-to-one matches from 0.93 to 0.96.

    Returns
    -------
    MultipleAnalogies
    """
    Gm = _gmat(G)
    pairs = [(_stack(V1), _stack(V2), area_weight)]
    if conformal_weight:
        if R1 is None or R2 is None:
            raise ValueError("conformal_weight > 0 needs R1 and R2 (or pass conformal_weight=0)")
        pairs.append((_stack(R1), _stack(R2), conformal_weight))
    pairs = [p for p in pairs if p[2]]
    if not pairs:
        raise ValueError("both weights are zero")
    n1, n2 = pairs[0][0].shape[0], pairs[0][1].shape[0]
    if method == "commutation":
        Dist = np.zeros((n1, n2))
        for X1, X2, w in pairs:
            GX1 = np.einsum("ab,nbc->nac", Gm, X1)
            X2G = X2 @ Gm
            Dist += w * ((GX1[:, None] - X2G[None]) ** 2).sum(axis=(2, 3))
        return _match(Dist, names1, names2)
    if method != "pca":
        raise ValueError(f"unknown method {method!r}: use 'pca' or 'commutation'")
    from sklearn.decomposition import PCA

    if transport_by == "orthogonal":
        U, _, Wt = np.linalg.svd(Gm, full_matrices=False)
        Q = U @ Wt  # (k2, k1), orthonormal columns
        conj = lambda D: Q.T @ D @ Q  # noqa: E731
    elif transport_by == "pinv":
        conj = lambda D: transport(D, Gm)  # noqa: E731
    else:
        raise ValueError(f"unknown transport_by {transport_by!r}: use 'orthogonal' or 'pinv'")
    c1, c2 = [], []
    for X1, X2, w in pairs:
        T2 = np.stack([conj(D) for D in X2])  # on M_1
        k = X1.shape[1]
        data = np.concatenate([X1.reshape(n1, -1), T2.reshape(n2, -1)])
        c = n_components
        if c is None:
            full = PCA(svd_solver="full").fit(data)
            c = int(np.searchsorted(np.cumsum(full.explained_variance_ratio_), 0.95) + 1)
        c = max(1, min(int(c), data.shape[0] - 1, k * k))
        Y = PCA(n_components=c, svd_solver="full").fit_transform(data)
        c1.append(math.sqrt(w) * Y[:n1])
        c2.append(math.sqrt(w) * Y[n1:])
    Y1, Y2 = np.concatenate(c1, axis=1), np.concatenate(c2, axis=1)
    Dist = ((Y1[:, None] - Y2[None]) ** 2).sum(-1)
    return _match(Dist, names1, names2, Y1, Y2)


def invariant_multiple_analogies(V1, V2, *, R1=None, R2=None, method: str = "singular", n_values=None,
                                 area_weight: float = 1.0, conformal_weight: float = 1.0, n_zero: int = 1,
                                 names1=None, names2=None) -> MultipleAnalogies:
    """Matches between two collections without a cross map: invariant descriptors of ``V^1_i``, ``V^2_j``.

    Distances are ``w_a |s(V^1_i) - s(V^2_j)|^2 + w_c |s(R^1_i) - s(R^2_j)|^2`` with
    ``s`` :func:`invariant_descriptor`; see :func:`multiple_analogies` for the rest.
    """
    pairs = [(V1, V2, area_weight, "area")]
    if conformal_weight:
        if R1 is None or R2 is None:
            raise ValueError("conformal_weight > 0 needs R1 and R2 (or pass conformal_weight=0)")
        pairs.append((R1, R2, conformal_weight, "conformal"))
    Dist = None
    for X1, X2, w, kind in pairs:
        if not w:
            continue
        X1, X2 = _stack(X1), _stack(X2)
        m = min(X1.shape[1], X2.shape[1]) - (n_zero if kind == "conformal" else 0)
        m = m if n_values is None else min(m, int(n_values))
        d1 = _invariants(X1, kind, method, m, n_zero)
        d2 = _invariants(X2, kind, method, m, n_zero)
        part = w * ((d1[:, None] - d2[None]) ** 2).sum(-1)
        Dist = part if Dist is None else Dist + part
    if Dist is None:
        raise ValueError("both weights are zero")
    return _match(Dist, names1, names2)


# ---------------------------------------------------------------------------
# Aligning two collections without a cross map
# ---------------------------------------------------------------------------


def pair_differences(diffs, *, kind: str = "area") -> np.ndarray:
    """All pairwise differences ``D_{N_i,N_j} = D_{M,N_i}^-1 D_{M,N_j}`` (on the base).

    Parameters
    ----------
    diffs : (n, k, k) array or sequence of ShapeDifference
        Differences from one base to the ``n`` members.
    kind : {"area", "conformal"}
        Conformal differences use pseudo-inverses (modulo constants).

    Returns
    -------
    (n, n, k, k) array, entry ``[i, j]`` the difference from ``N_i`` to ``N_j``.
    """
    X = _stack(diffs)
    if kind == "conformal":
        inv = np.stack([np.linalg.pinv(D, rcond=1e-10) for D in X])
    elif kind == "area":
        inv = np.linalg.inv(X)
    else:
        raise ValueError(f"unknown kind {kind!r}")
    return np.einsum("iab,jbc->ijac", inv, X)


def pair_descriptors(area, conformal=None, *, method: str = "singular", n_values: int | None = None,
                     area_weight: float = 1.0, conformal_weight: float = 1.0, n_zero: int | None = None) -> np.ndarray:
    """Conjugation-invariant descriptor of every ordered pair of members.

    ``d_{ij} = [sqrt(w_a) s(V_{N_i,N_j}), sqrt(w_c) s(R_{N_i,N_j})]`` with ``s`` the
    singular values (or spectrum) of :func:`pair_differences`, largest first,
    the first ``n_values`` of each (the conformal ones without their
    ``n_zero`` constant modes), so that squared distances weigh the parts by
    ``w_a`` and ``w_c``.

    Parameters
    ----------
    area : (n, k, k) array or sequence of ShapeDifference
    conformal : (n, k, k) array or sequence, optional (needed when ``conformal_weight > 0``)
    method : {"singular", "spectrum"}
    n_values : int, optional
        Values kept per part (default all; fewer, the low frequencies, are
        smoother and often more robust).
    n_zero : int, optional
        Constant modes of the conformal part (default: zero eigenvalues of the
        basis of ``conformal[0]`` when it is a ShapeDifference, else 1).

    Returns
    -------
    (n, n, c) array (the diagonal ``i == j`` is filled but never used).
    """
    parts = []
    if area_weight:
        P = pair_differences(area, kind="area")
        n = P.shape[0]
        vals = np.stack([invariant_descriptor(P[i, j], kind="area", method=method, n_values=n_values)
                         for i in range(n) for j in range(n)]).reshape(n, n, -1)
        parts.append(math.sqrt(area_weight) * vals)
    if conformal_weight:
        if conformal is None:
            raise ValueError("conformal_weight > 0 needs the conformal differences (or pass conformal_weight=0)")
        z = n_zero
        if z is None:
            z = _zero_modes(conformal[0]) if not isinstance(conformal, np.ndarray) else 1
        P = pair_differences(conformal, kind="conformal")
        n = P.shape[0]
        vals = np.stack([invariant_descriptor(P[i, j], kind="conformal", method=method, n_values=n_values, n_zero=z)
                         for i in range(n) for j in range(n)]).reshape(n, n, -1)
        parts.append(math.sqrt(conformal_weight) * vals)
    if not parts:
        raise ValueError("both weights are zero")
    return np.concatenate(parts, axis=2)


def _check_pair(dA, dB):
    dA = np.asarray(dA, dtype=np.float64)
    dB = np.asarray(dB, dtype=np.float64)
    if dA.ndim == 2:
        dA = dA[:, :, None]
    if dB.ndim == 2:
        dB = dB[:, :, None]
    if dA.shape != dB.shape or dA.shape[0] != dA.shape[1]:
        raise ValueError(f"pair descriptors must both be (n, n, c), got {dA.shape} and {dB.shape}")
    return dA, dB


def _cost_tensor(dA, dB) -> np.ndarray:
    """``C[i, j, k, l] = |dA_ij - dB_kl|^2`` with the diagonal pairs zeroed."""
    n = dA.shape[0]
    sa = (dA**2).sum(-1)
    sb = (dB**2).sum(-1)
    C = sa[:, :, None, None] + sb[None, None] - 2 * np.einsum("ijc,klc->ijkl", dA, dB)
    off = ~np.eye(n, dtype=bool)
    C *= off[:, :, None, None] * off[None, None]
    return np.maximum(C, 0.0)


def permutation_scores(dA, dB, perms) -> np.ndarray:
    """Scores ``S(pi) = sum_{i != j} |dA_ij - dB_{pi(i) pi(j)}|^2`` of permutations.

    Parameters
    ----------
    dA, dB : (n, n, c) arrays (:func:`pair_descriptors`)
    perms : (m, n) int array (or one permutation ``(n,)``)
        ``perms[r, i]``: the member of the second collection matched to member
        ``i`` of the first.

    Returns
    -------
    (m,) array (a float for one permutation).
    """
    dA, dB = _check_pair(dA, dB)
    P = np.asarray(perms, dtype=np.int64)
    one = P.ndim == 1
    P = np.atleast_2d(P)
    n = dA.shape[0]
    I, J = np.nonzero(~np.eye(n, dtype=bool))
    out = np.empty(P.shape[0])
    for s in range(0, P.shape[0], 4096):
        Q = P[s : s + 4096]
        diff = dA[I, J][None] - dB[Q[:, I], Q[:, J]]
        out[s : s + 4096] = (diff**2).sum(axis=(1, 2))
    return float(out[0]) if one else out


@dataclass
class Alignment:
    """Best permutations aligning two collections.

    Attributes
    ----------
    permutations : (top, n) int array
        Row ``r``: member ``i`` of collection A matches member ``permutations[r, i]`` of B; best first.
    scores : (top,) array, ascending (lower is better)
    method : str
        ``"exhaustive"`` or ``"qap"``.
    names_a, names_b : list of str or None
    info : dict
        Solver details (restarts, permutations scored, seconds).
    """

    permutations: np.ndarray
    scores: np.ndarray
    method: str
    names_a: list | None = None
    names_b: list | None = None
    info: dict = field(default_factory=dict)

    @property
    def best(self) -> np.ndarray:
        return self.permutations[0]

    def to_dict(self) -> dict:
        out = []
        for r, (p, s) in enumerate(zip(self.permutations, self.scores)):
            row = {"rank": r + 1, "score": float(s), "permutation": [int(x) for x in p]}
            if self.names_a is not None and self.names_b is not None:
                row["pairs"] = [[self.names_a[i], self.names_b[j]] for i, j in enumerate(p)]
            out.append(row)
        return {"method": self.method, "alignments": out, "info": self.info}


def _exhaustive(dA, dB, top):
    n = dA.shape[0]
    C = _cost_tensor(dA, dB)
    I, J = np.nonzero(~np.eye(n, dtype=bool))
    CIJ = C[I, J]  # (pairs, n, n)
    perms = np.array(list(itertools.permutations(range(n))), dtype=np.int64)
    scores = np.empty(len(perms))
    pidx = np.arange(len(I))
    for s in range(0, len(perms), 8192):
        Q = perms[s : s + 8192]
        scores[s : s + 8192] = CIJ[pidx[None], Q[:, I], Q[:, J]].sum(axis=1)
    k = min(top, len(perms))
    best = np.argpartition(scores, k - 1)[:k] if k < len(perms) else np.arange(len(perms))
    best = best[np.lexsort((np.arange(len(best)), scores[best]))]
    return perms[best], scores[best], {"permutations_scored": int(len(perms))}


class _QAP:
    """Multi-channel quadratic assignment ``max_P sum_c tr(A_c^T P B_c P^T)``."""

    def __init__(self, dA, dB):
        n = dA.shape[0]
        off = ~np.eye(n, dtype=bool)
        self.A = np.moveaxis(dA * off[:, :, None], 2, 0)  # (c, n, n), zero diagonal
        self.B = np.moveaxis(dB * off[:, :, None], 2, 0)
        self.const = float((dA[off] ** 2).sum() + (dB[off] ** 2).sum())
        self.n = n

    def gain(self, p) -> float:
        Bp = self.B[:, p][:, :, p]
        return float((self.A * Bp).sum())

    def score(self, p) -> float:
        return self.const - 2.0 * self.gain(p)

    def _grad(self, P):
        # d/dP sum_c tr(A_c^T P B_c P^T) = sum_c A_c P B_c^T + A_c^T P B_c
        AP = self.A @ P  # (c, n, n)
        AtP = np.swapaxes(self.A, 1, 2) @ P
        return (AP @ np.swapaxes(self.B, 1, 2) + AtP @ self.B).sum(axis=0)

    def _objective(self, P):
        return float((self.A * (P @ self.B @ P.T)).sum())

    def frank_wolfe(self, P, iters=60, tol=1e-6):
        """FAQ: Frank-Wolfe ascent on doubly stochastic matrices, from ``P``."""
        f = self._objective(P)
        for _ in range(iters):
            g = self._grad(P)
            r, c = linear_sum_assignment(-g)
            Q = np.zeros_like(P)
            Q[r, c] = 1.0
            D = Q - P
            # f(P + a D) = f + a b + a^2 q  (quadratic in the step a)
            q = self._objective(D)
            b = float((g * D).sum())
            if b <= tol * max(abs(f), 1e-300):
                break
            a = 1.0 if q >= 0 else min(1.0, -b / (2 * q))
            P = P + a * D
            f_new = f + a * b + a * a * q
            if abs(f_new - f) <= tol * max(abs(f), 1e-300):
                f = f_new
                break
            f = f_new
        r, c = linear_sum_assignment(-P)
        p = np.empty(self.n, dtype=np.int64)
        p[r] = c
        return p

    def swap_gains(self, p) -> np.ndarray:
        """``G[r, s]``: increase of the gain when ``p[r]`` and ``p[s]`` are exchanged."""
        A = self.A
        Bp = self.B[:, p][:, :, p]  # Bp[c, i, j] = B[c, p(i), p(j)]
        n = self.n
        # swapping r, s exchanges rows and columns r, s of Bp.
        # gain change = sum_k!=r,s [(A_kr - A_ks)(Bp_ks - Bp_kr) + (A_rk - A_sk)(Bp_sk - Bp_rk)]
        #             + (A_rs - A_sr)(Bp_sr - Bp_rs)          (diagonals are zero)
        X = np.einsum("ckr,cks->rs", A, Bp)  # sum_k A_kr Bp_ks
        Y = np.einsum("crk,csk->rs", A, Bp)  # sum_k A_rk Bp_sk
        dX = np.diag(X)
        dY = np.diag(Y)
        T1 = X - dX[:, None] - dX[None, :] + X.T  # sum over all k of (A_kr - A_ks)(Bp_ks - Bp_kr)
        T2 = Y - dY[:, None] - dY[None, :] + Y.T
        # remove k = r and k = s from both sums
        # k = r in T1: (A_rr - A_rs)(Bp_rs - Bp_rr) = -A_rs Bp_rs ; k = s: (A_sr - A_ss)(Bp_ss - Bp_sr) = -A_sr Bp_sr
        # k = r in T2: (A_rr - A_sr)(Bp_sr - Bp_rr) = -A_sr Bp_sr ; k = s: (A_rs - A_ss)(Bp_ss - Bp_rs) = -A_rs Bp_rs
        AB = np.einsum("crs,crs->rs", A, Bp)  # A_rs Bp_rs
        corr = 2 * (AB + AB.T)
        cross = np.einsum("crs,csr->rs", A, Bp)  # A_rs Bp_sr
        exact = cross + cross.T - AB - AB.T  # (A_rs - A_sr)(Bp_sr - Bp_rs)
        G = T1 + T2 + corr + exact
        G[np.arange(n), np.arange(n)] = 0.0
        return G

    def two_opt(self, p, max_iter=10000):
        p = p.copy()
        for _ in range(max_iter):
            G = self.swap_gains(p)
            r, s = np.unravel_index(np.argmax(G), G.shape)
            if G[r, s] <= 1e-12 * max(abs(self.const), 1.0):
                break
            p[r], p[s] = p[s], p[r]
        return p


def _qap(dA, dB, top, restarts, seed):
    import time

    t0 = time.perf_counter()
    qap = _QAP(dA, dB)
    n = dA.shape[0]
    rng = np.random.default_rng(seed)
    found = {}
    starts = [np.full((n, n), 1.0 / n)]
    for _ in range(max(restarts - 1, 0)):
        # random doubly stochastic start (Sinkhorn-balanced), as scipy's "randomized"
        K = rng.uniform(size=(n, n))
        for _ in range(30):
            K /= K.sum(1, keepdims=True)
            K /= K.sum(0, keepdims=True)
        starts.append(0.5 * K + 0.5 / n)
    starts_perm = [rng.permutation(n) for _ in range(max(restarts // 2, 1))]
    for P0 in starts:
        p = qap.two_opt(qap.frank_wolfe(P0))
        found[tuple(p)] = qap.score(p)
    for p0 in starts_perm:
        p = qap.two_opt(p0)
        found[tuple(p)] = qap.score(p)
    # neighbours (single swaps) of the local optima, for the runners-up
    best_keys = sorted(found, key=found.get)[: max(top, 1)]
    for key in best_keys:
        p = np.array(key)
        base = qap.gain(p)
        G = qap.swap_gains(p)
        for r in range(n):
            for s in range(r + 1, n):
                q = p.copy()
                q[r], q[s] = q[s], q[r]
                t = tuple(q)
                if t not in found:
                    found[t] = qap.const - 2.0 * (base + G[r, s])
    keys = sorted(found, key=lambda k: (found[k], k))[:top]
    perms = np.array(keys, dtype=np.int64)
    scores = permutation_scores(dA, dB, perms)  # exact rescoring
    o = np.lexsort((np.arange(len(scores)), scores))
    info = {"restarts": int(len(starts) + len(starts_perm)), "candidates": int(len(found)),
            "seconds": time.perf_counter() - t0}
    return perms[o], scores[o], info


def align_collections(dA, dB, *, top: int = 2, method: str = "auto", restarts: int = 16, seed: int = 0,
                      names_a=None, names_b=None) -> Alignment:
    """Best permutations aligning two collections from their pair descriptors.

    Parameters
    ----------
    dA, dB : (n, n, c) arrays
        :func:`pair_descriptors` of the two collections (same ``c``).
    top : int
        Number of permutations returned.
    method : {"auto", "exhaustive", "qap"}
        ``"auto"``: exhaustive for ``n <= EXHAUSTIVE_MAX`` (8), else QAP.
    restarts : int
        QAP starts (the barycentre, ``restarts - 1`` random doubly stochastic
        matrices for Frank-Wolfe, and ``restarts // 2`` random permutations
        for plain 2-opt).
    seed : int
        Random seed of the QAP starts.

    Returns
    -------
    Alignment
    """
    dA, dB = _check_pair(dA, dB)
    n = dA.shape[0]
    if n < 2:
        raise ValueError("aligning needs at least two shapes per collection")
    if top < 1:
        raise ValueError("top must be >= 1")
    if method == "auto":
        method = "exhaustive" if n <= EXHAUSTIVE_MAX else "qap"
    if method == "exhaustive":
        if n > 10:
            raise ValueError(f"exhaustive alignment of {n} shapes ({math.factorial(n)} permutations) is too slow; use 'qap'")
        perms, scores, info = _exhaustive(dA, dB, top)
    elif method == "qap":
        perms, scores, info = _qap(dA, dB, top, restarts, seed)
    else:
        raise ValueError(f"unknown method {method!r}: use 'auto', 'exhaustive' or 'qap'")
    return Alignment(perms, scores, method, None if names_a is None else list(names_a),
                     None if names_b is None else list(names_b), info)


def leading_block(diffs, k: int | None) -> np.ndarray:
    """The leading ``k x k`` block of every difference: ``(n, k, k)``.

    For a Laplace-Beltrami basis (options ``lb``, ``lb-hat``) this is exactly
    the difference computed with the ``k`` lowest frequencies only (``V = F^T H F``
    restricted to the first ``k`` columns of ``F``): a smoother, more robust
    comparison.  ``k=None`` keeps everything.
    """
    X = _stack(diffs)
    if k is None or k >= X.shape[1]:
        return X
    if k < 2:
        raise ValueError(f"need k >= 2, got {k}")
    return X[:, :k, :k]


def align_difference_sets(set_a, set_b, *, top: int = 2, method: str = "auto", descriptor: str = "singular",
                          k: int | None = 20, n_values: int | None = None, area_weight: float = 1.0,
                          conformal_weight: float = 1.0, restarts: int = 16, seed: int = 0) -> Alignment:
    """:func:`align_collections` on two :class:`~shapediffs.collection.DifferenceSet` objects.

    No map between the collections is used: each is described by its own
    pairwise differences (:func:`pair_descriptors`).

    Parameters
    ----------
    set_a, set_b : DifferenceSet
        The two collections, ``n`` shapes each (each with its own base).
    k : int or None
        Compare the leading ``k x k`` blocks (:func:`leading_block`, the ``k``
        lowest frequencies of an LB basis; default 20, ``None``: all).  The
        unknown map between the collections is regularised by the truncation
        (Section 4): fewer, smoother functions align better (on FAUST 0.93
        with ``k = 20`` against 0.86 with all 30).
    n_values : int, optional
        Singular values kept per part (default all of the block; the
        conformal part drops its constant mode).
    descriptor, area_weight, conformal_weight
        See :func:`pair_descriptors`.
    top, method, restarts, seed
        See :func:`align_collections`.

    Returns
    -------
    Alignment naming the shapes of both collections.
    """
    if len(set_a.names) != len(set_b.names):
        raise ValueError(f"collections differ in size: {len(set_a.names)} vs {len(set_b.names)} shapes")
    kb = min(set_a.basis.size, set_b.basis.size, k if k is not None else 10**9)
    Va, Vb = leading_block(set_a.area, kb), leading_block(set_b.area, kb)
    Ra = leading_block(set_a.conformal, kb) if conformal_weight else None
    Rb = leading_block(set_b.conformal, kb) if conformal_weight else None
    # the same number of values on both sides, the conformal constant mode dropped
    nz = max(_zero_modes(set_a.conformal[0]), _zero_modes(set_b.conformal[0])) if conformal_weight else 0
    nv = kb - nz if n_values is None else min(int(n_values), kb - nz)
    kw = dict(method=descriptor, n_values=nv, area_weight=area_weight, conformal_weight=conformal_weight, n_zero=nz)
    dA = pair_descriptors(Va, Ra, **kw)
    dB = pair_descriptors(Vb, Rb, **kw)
    return align_collections(dA, dB, top=top, method=method, restarts=restarts, seed=seed,
                             names_a=set_a.names, names_b=set_b.names)
