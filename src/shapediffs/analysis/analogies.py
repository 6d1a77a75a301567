"""Shape analogies (Section 7.3 of the paper); collection alignment is in :mod:`.alignment`.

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

"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import linear_sum_assignment

from .._deprecation import renamed_argument
from ..differences import as_matrix, transport
from .matrices import as_map_matrix, as_stack, constant_modes

__all__ = [
    "analogy_scores",
    "collection_analogy",
    "cross_map_analogy",
    "invariant_descriptor",
    "invariant_analogy_scores",
    "Analogy",
    "rank_analogy",
    "MultipleAnalogies",
    "multiple_analogies",
    "invariant_multiple_analogies",
    "pairwise_analogy",
]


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
    Gm = as_map_matrix(G)
    total = None
    for D_AB, D_CX, w in ((V_AB, V_CX, area_weight), (R_AB, R_CX, conformal_weight)):
        if not w:
            continue
        A = as_matrix(D_AB)
        X = as_stack(D_CX)
        if Gm.shape != (X.shape[1], A.shape[0]):
            raise ValueError(
                f"cross map has shape {Gm.shape}; expected (k_C, k_A) = ({X.shape[1]}, {A.shape[0]}) "
                "for G: L2(A) -> L2(C)"
            )
        res = X @ Gm - (Gm @ A)[None]
        s = w * np.einsum("nab,nab->n", res, res)
        total = s if total is None else total + s
    if total is None:
        raise ValueError("both weights are zero")
    return total


def collection_analogy(
    diffs,
    a,
    b,
    c,
    *,
    area_weight: float = 1.0,
    conformal_weight: float = 1.0,
    candidates=None,
    invariant: str | None = None,
) -> Analogy:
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
        scores = invariant_analogy_scores(
            V_AB, R_AB, V_CX, R_CX, invariant=invariant, n_zero=constant_modes(diffs.conformal[0]), **kw
        )
    names = [diffs.names[i] for i in cand]
    return rank_analogy(scores, names)


def cross_map_analogy(
    diffs,
    a,
    b,
    c,
    basis_a,
    basis_c,
    T_a,
    T_c,
    T_ca,
    *,
    area_weight: float = 1.0,
    conformal_weight: float = 1.0,
    candidates=None,
) -> Analogy:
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
    scores = analogy_scores(
        parts["area"][0],
        parts["conformal"][0],
        parts["area"][1],
        parts["conformal"][1],
        G,
        area_weight=area_weight,
        conformal_weight=conformal_weight,
    )
    return rank_analogy(scores, [diffs.names[i] for i in cand])


def invariant_descriptor(
    D,
    *,
    kind: str | None = None,
    invariant: str = "singular",
    n_values: int | None = None,
    n_zero: int | None = None,
    method: str | None = None,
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
    method : str, optional
        Deprecated name of ``invariant``.

    Returns
    -------
    (m,) array.
    """
    method = renamed_argument(
        invariant, method, old="method", new="invariant", default="singular", where="invariant_descriptor"
    )
    A = as_matrix(D)
    kind = kind if kind is not None else getattr(D, "kind", "area")
    if method == "singular":
        vals = np.linalg.svd(A, compute_uv=False)
    elif method == "spectrum":
        vals = np.sort(np.linalg.eigvals(A).real)[::-1]
    else:
        raise ValueError(f"unknown invariant {method!r}: use 'singular' or 'spectrum'")
    if kind == "conformal":
        z = constant_modes(D) if n_zero is None else int(n_zero)
        vals = vals[: len(vals) - z] if z else vals
    if n_values is not None:
        vals = vals[: int(n_values)]
    return vals


def _invariants(stack, kind, method, n_values, n_zero):
    return np.stack(
        [invariant_descriptor(D, kind=kind, invariant=method, n_values=n_values, n_zero=n_zero) for D in stack]
    )


def invariant_analogy_scores(
    V_AB,
    R_AB,
    V_CX,
    R_CX,
    *,
    invariant: str = "singular",
    n_values: int | None = None,
    area_weight: float = 1.0,
    conformal_weight: float = 1.0,
    n_zero: int = 1,
    method: str | None = None,
) -> np.ndarray:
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
    invariant : {"singular", "spectrum"}
        See :func:`invariant_descriptor` (``method``: its deprecated name).

    Returns
    -------
    (n,) array.
    """
    method = renamed_argument(
        invariant, method, old="method", new="invariant", default="singular", where="invariant_analogy_scores"
    )
    total = None
    for D_AB, D_CX, w, kind in ((V_AB, V_CX, area_weight, "area"), (R_AB, R_CX, conformal_weight, "conformal")):
        if not w:
            continue
        X = as_stack(D_CX)
        A = as_matrix(D_AB)
        m = min(A.shape[0], X.shape[1]) - (n_zero if kind == "conformal" else 0)
        m = m if n_values is None else min(m, int(n_values))
        a = invariant_descriptor(A, kind=kind, invariant=method, n_values=m, n_zero=n_zero)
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
            row = {
                "index": i,
                "assigned": j,
                "nearest": nn,
                "distance": float(self.distances[i, j]) if j >= 0 else None,
            }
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
    return MultipleAnalogies(
        assignment,
        nearest,
        Dist,
        coords1,
        coords2,
        None if names1 is None else list(names1),
        None if names2 is None else list(names2),
    )


def multiple_analogies(
    V1,
    V2,
    G,
    *,
    R1=None,
    R2=None,
    method: str = "pca",
    n_components: int | None = None,
    transport_by: str = "orthogonal",
    area_weight: float = 1.0,
    conformal_weight: float = 1.0,
    names1=None,
    names2=None,
) -> MultipleAnalogies:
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
    Gm = as_map_matrix(G)
    pairs = [(as_stack(V1), as_stack(V2), area_weight)]
    if conformal_weight:
        if R1 is None or R2 is None:
            raise ValueError("conformal_weight > 0 needs R1 and R2 (or pass conformal_weight=0)")
        pairs.append((as_stack(R1), as_stack(R2), conformal_weight))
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


def invariant_multiple_analogies(
    V1,
    V2,
    *,
    R1=None,
    R2=None,
    invariant: str = "singular",
    n_values=None,
    area_weight: float = 1.0,
    conformal_weight: float = 1.0,
    n_zero: int = 1,
    names1=None,
    names2=None,
    method: str | None = None,
) -> MultipleAnalogies:
    """Matches between two collections without a cross map: invariant descriptors of ``V^1_i``, ``V^2_j``.

    Distances are ``w_a |s(V^1_i) - s(V^2_j)|^2 + w_c |s(R^1_i) - s(R^2_j)|^2`` with
    ``s`` :func:`invariant_descriptor`; see :func:`multiple_analogies` for the rest.
    """
    method = renamed_argument(
        invariant, method, old="method", new="invariant", default="singular", where="invariant_multiple_analogies"
    )
    pairs = [(V1, V2, area_weight, "area")]
    if conformal_weight:
        if R1 is None or R2 is None:
            raise ValueError("conformal_weight > 0 needs R1 and R2 (or pass conformal_weight=0)")
        pairs.append((R1, R2, conformal_weight, "conformal"))
    Dist = None
    for X1, X2, w, kind in pairs:
        if not w:
            continue
        X1, X2 = as_stack(X1), as_stack(X2)
        m = min(X1.shape[1], X2.shape[1]) - (n_zero if kind == "conformal" else 0)
        m = m if n_values is None else min(m, int(n_values))
        d1 = _invariants(X1, kind, method, m, n_zero)
        d2 = _invariants(X2, kind, method, m, n_zero)
        part = w * ((d1[:, None] - d2[None]) ** 2).sum(-1)
        Dist = part if Dist is None else Dist + part
    if Dist is None:
        raise ValueError("both weights are zero")
    return _match(Dist, names1, names2)


def pairwise_analogy(
    pairs,
    a,
    b,
    c,
    *,
    candidates=None,
    invariant: str = "singular",
    k: int | None = None,
    n_values: int | None = None,
    area_weight: float = 1.0,
    conformal_weight: float = 1.0,
) -> Analogy:
    """ "? is to C as B is to A" without a cross map, from the pairs' own differences.

    ``V_{A,B}`` (``A`` the base, in ``A``'s own basis) and ``V_{C,X}`` (``C``
    the base) come from :class:`~shapediffs.pairwise.PairwiseDifferences`, so
    that, unlike ``collection_analogy(..., invariant=...)`` (relative
    differences on the collection's base), nothing depends on which shape is
    the base; they are compared by :func:`invariant_analogy_scores`.

    Parameters
    ----------
    pairs : PairwiseDifferences
    a, b, c : str or int
        Names (or indices) of ``A``, ``B`` and ``C``.
    candidates : sequence of str or int, optional
        Shapes ``X`` to rank (default: every shape).
    invariant : {"singular", "spectrum"}
    k : int, optional
        Leading block compared (default: all).
    n_values : int, optional
        Values kept per part.

    Returns
    -------
    Analogy
    """
    ia, ib, ic = pairs.index(a), pairs.index(b), pairs.index(c)
    cand = list(range(len(pairs.names))) if candidates is None else [pairs.index(x) for x in candidates]
    kb = pairs.area.shape[2] if k is None else min(int(k), pairs.area.shape[2])
    blk = np.s_[:kb, :kb]
    scores = invariant_analogy_scores(
        pairs.area[ia, ib][blk],
        pairs.conformal[ia, ib][blk],
        pairs.area[ic, cand][(slice(None),) + blk],
        pairs.conformal[ic, cand][(slice(None),) + blk],
        invariant=invariant,
        n_values=n_values,
        area_weight=area_weight,
        conformal_weight=conformal_weight,
        n_zero=pairs.n_zero,
    )
    return rank_analogy(scores, [pairs.names[i] for i in cand])


#: Names that moved to :mod:`.alignment` and :mod:`.qap` when this module was split.
_MOVED = {
    name: "alignment"
    for name in (
        "pair_differences",
        "pair_descriptors",
        "Alignment",
        "align_collections",
        "align_difference_sets",
        "leading_block",
        "EXHAUSTIVE_MAX",
    )
}
_MOVED["permutation_scores"] = "qap"


def __getattr__(name):
    """The alignment names under their old module, with a DeprecationWarning."""
    if name in _MOVED:
        import importlib
        import warnings

        warnings.warn(
            f"shapediffs.analysis.analogies.{name} moved to shapediffs.analysis.{_MOVED[name]}",
            DeprecationWarning,
            stacklevel=2,
        )
        return getattr(importlib.import_module(f".{_MOVED[name]}", __package__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
