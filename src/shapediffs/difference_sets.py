"""The differences of a collection, as the analyses take them: :class:`DifferenceSet` (one base to every
member) and :class:`PairwiseDifferences` (every ordered pair, each in its first shape's own basis).

Section 7.3 describes a collection that has no map to another one by "the
singular values of all the possible pairwise maps": for shapes ``N_i`` and
``N_j`` of one collection, the differences ``V_{N_i,N_j}``, ``R_{N_i,N_j}`` of
the map between them, computed with ``N_i`` as the base, in ``N_i``'s own
Laplace-Beltrami basis (``k`` functions; the member ``N_j`` with ``k_target``
LB functions, basis ``lb``, or its hat basis, basis ``lb-hat``):
:func:`pairwise_differences`.  Unlike the relative differences
``V_{M,N_i}^-1 V_{M,N_j}`` of a :class:`DifferenceSet` (all on one base ``M``,
in ``M``'s truncated basis), these depend only on the two shapes and the map
between them.  The map ``T: N_j -> N_i`` of a pair (an int array of length
``n_j``, ``docs/conventions.md``) comes from a callable ``pair_map(i, j)``;
:mod:`shapediffs.pairwise` makes one from a collection's source.

The collections layer builds these (:func:`shapediffs.collection.compute_differences`,
:meth:`shapediffs.store.CollectionStore.differences`,
:func:`shapediffs.pairwise.source_pairwise_differences`); the analyses
(:mod:`shapediffs.analysis`) take them in memory.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from .bases import Basis, LBBasis, hat_basis
from .differences import shape_difference, shape_differences, stack
from .maps import FunctionalMap
from .offset import OFFSET_KINDS

__all__ = ["STORED_KINDS", "DifferenceSet", "PairwiseDifferences", "extra_kinds", "pairwise_differences"]


def _position(names: list, name) -> int:
    """Position of a shape in ``names`` given by name (or an int, returned as is); KeyError naming the shapes."""
    if not isinstance(name, str):
        return int(name)
    try:
        return names.index(name)
    except ValueError:
        shown = ", ".join(names[:8]) + (", ..." if len(names) > 8 else "")
        raise KeyError(f"no shape named {name!r} in this collection (shapes: {shown})") from None


@dataclass
class DifferenceSet:
    """Differences from one base to every member of a collection.

    Attributes
    ----------
    names : list of str
        Member names, in collection order (the base included, its differences
        being the identity).
    base : str
        Name of the base shape.
    basis : Basis
        The base's basis; every difference is a ``(k, k)`` matrix in it.
    area, conformal : list of ShapeDifference
        ``V_{M, N_i}`` and ``R_{M, N_i}`` in the order of ``names``.
    seconds : dict
        Wall time per stage (``base_basis``, ``differences``) and, when
        computed by workers, ``members_in_workers``: the members' summed time
        in the workers.
    params : dict
    maps : dict
        Name -> estimated map ``T: name -> base`` (``(n_name,)`` int array, or the
        ``(n_name, n_base)`` sparse vertex-to-point map with ``DifferenceOptions.faithful``, the default) of
        the shapes whose correspondence was a :class:`~shapediffs.collection.Estimate` (and the base,
        the identity); empty when every map was given.
    extrinsic : list of ShapeDifference or None
        ``E_{M, N_i}`` (:mod:`shapediffs.extrinsic`, kind ``"extrinsic"``) in the order of ``names``;
        ``None`` when they were not computed (not in ``DifferenceOptions.kinds``, a hat basis on the
        base, a store written without them).
    offset_area, offset_conformal : list of ShapeDifference or None
        The offset-surface differences (:mod:`shapediffs.offset`, kinds ``"offset-area"`` and
        ``"offset-conformal"``), likewise.
    quality : dict
        Name -> the ground-truth-free quality of its estimated map
        (:meth:`shapediffs.matching.quality.MapQuality.to_dict`: ``cycle``, ``distortion``,
        ``coverage``, ``routes``, ``stretch``, ``reversed``, ``score``, ``bad``); empty when no map was scored.
    """

    names: list
    base: str
    basis: Basis
    area: list
    conformal: list
    seconds: dict = field(default_factory=dict)
    params: dict = field(default_factory=dict)
    maps: dict = field(default_factory=dict)
    extrinsic: list | None = None
    quality: dict = field(default_factory=dict)
    offset_area: list | None = None
    offset_conformal: list | None = None

    @property
    def kinds(self) -> tuple:
        """The kinds this set holds, in :data:`STORED_KINDS` order."""
        return tuple(k for k in STORED_KINDS if getattr(self, _attribute(k)) is not None)

    def of_kind(self, kind: str) -> list:
        """The differences of ``kind`` (one of :data:`STORED_KINDS`), in the order of ``names``.

        Raises
        ------
        ValueError
            ``kind`` is unknown, or this set has none of it (the message says how to compute them).
        """
        if kind not in STORED_KINDS:
            raise ValueError(f"kind must be one of {', '.join(STORED_KINDS)}, got {kind!r}")
        got = getattr(self, _attribute(kind))
        if got is None:
            raise ValueError(
                f"this collection has no {kind} differences: they need a Laplace-Beltrami basis on the base "
                f"(basis auto, lb or lb-hat) and the kind asked for, e.g. `shapediffs compute SOURCE --store "
                f"STORE --overwrite --kinds {','.join(('area', 'conformal', kind))}`"
            )
        return got

    def arrays(self, kind: str) -> np.ndarray:
        """Dense ``(n, k, k)`` stack of the differences of ``kind`` (:meth:`of_kind`)."""
        return stack(self.of_kind(kind))

    def index(self, name) -> int:
        """Position of a shape given by name (or an int, returned as is)."""
        return _position(self.names, name)


#: Every kind a :class:`DifferenceSet` (and a store) can hold, ``area`` and ``conformal`` always:
#: :data:`shapediffs.differences.KINDS` less OperatorNet's ``distance``, kept in memory only.
STORED_KINDS = ("area", "conformal", "extrinsic", "offset-area", "offset-conformal")


def _attribute(kind: str) -> str:
    """The :class:`DifferenceSet` attribute of a kind (``"offset-area"`` -> ``offset_area``)."""
    return kind.replace("-", "_")


def extra_kinds(extra: dict) -> dict:
    """``{kind: differences}`` of the kinds beyond area and conformal as :class:`DifferenceSet` keywords."""
    return {_attribute(k): v for k, v in extra.items()}


PAIRWISE_BASES = ("lb", "lb-hat")


@dataclass(frozen=True)
class PairwiseDifferences:
    """The differences of every ordered pair of ``n`` shapes, each in its first shape's own basis.

    Attributes
    ----------
    names : tuple of str
        The ``n`` shapes, in collection order.
    area, conformal : (n, n, k, k) arrays
        ``[i, j]``: ``V_{N_i,N_j}`` / ``R_{N_i,N_j}`` in the first ``k`` LB
        functions of ``N_i``; the diagonal holds the differences of the
        identity (``I`` and the projector off the constants), never used.
    n_zero : int
        Constant modes of the conformal differences (zero eigenvalues of the bases).
    params : dict
        How they were computed (``basis``, ``k``, ``k_target``).
    extrinsic : (n, n, k, k) array or None
        ``E_{N_i,N_j}`` (:mod:`shapediffs.extrinsic`) in ``N_i``'s basis, when computed
        (``pairwise_differences(..., extrinsic=True)``); the diagonal holds ``I``.
    offset_area, offset_conformal : (n, n, k, k) arrays or None
        The offset-surface differences of each pair (:mod:`shapediffs.offset`), when computed
        (``pairwise_differences(..., offset=True)``); the diagonal holds ``0``.
    """

    names: tuple
    area: np.ndarray
    conformal: np.ndarray
    n_zero: int = 1
    params: dict = field(default_factory=dict)
    extrinsic: np.ndarray | None = None
    offset_area: np.ndarray | None = None
    offset_conformal: np.ndarray | None = None

    def __post_init__(self):
        n = len(self.names)
        for what in ("area", "conformal", "extrinsic", "offset_area", "offset_conformal"):
            a = getattr(self, what)
            if a is None and what not in ("area", "conformal"):
                continue
            if a.ndim != 4 or a.shape[:2] != (n, n) or a.shape[2] != a.shape[3]:
                raise ValueError(f"{what} must be ({n}, {n}, k, k) for {n} names, got {a.shape}")

    def __len__(self):
        return len(self.names)

    def index(self, name) -> int:
        """Position of a shape given by name (or an int, returned as is)."""
        return _position(self.names, name)


def pairwise_differences(
    bases: Sequence[LBBasis],
    pair_map: Callable[[int, int], np.ndarray],
    names=None,
    *,
    k: int,
    basis: str = "lb",
    pairs=None,
    extrinsic: bool = False,
    offset: bool = False,
) -> PairwiseDifferences:
    """Differences of every ordered pair ``(i, j)``, ``N_i`` the base in its own basis.

    Parameters
    ----------
    bases : sequence of n LBBasis
        Each shape's LB basis, at least ``k`` functions (basis ``lb``: the
        member side uses all of them, ``k_target``).
    pair_map : callable
        ``pair_map(i, j)`` -> ``T: N_j -> N_i``, an int array of length ``n_j``.
    names : sequence of str, optional
        Default: the meshes' names.
    k : int
        Functions of the base side (the first ``k`` of ``bases[i]``).
    basis : {"lb", "lb-hat"}
        The member's basis: its LB basis (``lb``) or its hat basis (``lb-hat``).
    pairs : iterable of (i, j), optional
        Compute only these ordered pairs (e.g. those one analogy compares);
        the other off-diagonal entries are NaN.  Default: every pair.
    extrinsic : bool
        Also the extrinsic differences ``E_{N_i,N_j}`` (:mod:`shapediffs.extrinsic`, one more
        ``O(n_j k^2)`` product per pair), for alignments that tell bends apart.
    offset : bool
        Also both offset-surface differences of every pair (:mod:`shapediffs.offset`, cotangent
        operators needed), likewise.

    Returns
    -------
    PairwiseDifferences
    """
    if basis not in PAIRWISE_BASES:
        raise ValueError(f"unknown basis {basis!r}: use 'lb' or 'lb-hat'")
    n = len(bases)
    if n < 2:
        raise ValueError("pairwise differences need at least two shapes")
    k = int(k)
    if any(b.size < k for b in bases):
        raise ValueError(f"every basis needs at least k={k} functions, sizes are {[b.size for b in bases]}")
    names = tuple(b.mesh.name for b in bases) if names is None else tuple(str(x) for x in names)
    heads = [b.truncate(k) if b.size > k else b for b in bases]
    members = [hat_basis(b.mesh, operators=b.operators) for b in bases] if basis == "lb-hat" else list(bases)
    todo = {(i, j) for i in range(n) for j in range(n)} if pairs is None else {(int(i), int(j)) for i, j in pairs}
    area = np.full((n, n, k, k), np.nan)
    conformal = np.full((n, n, k, k), np.nan)
    ext = np.full((n, n, k, k), np.nan) if extrinsic else None
    off = {kind: np.full((n, n, k, k), np.nan) for kind in OFFSET_KINDS} if offset else {}
    for i in range(n):
        area[i, i] = np.eye(k)
        if ext is not None:
            ext[i, i] = np.eye(k)
        for rates in off.values():
            rates[i, i] = 0.0
        conformal[i, i] = np.diag((heads[i].eigenvalues > 0).astype(float))
        for j in range(n):
            if i == j or (i, j) not in todo:
                continue
            fmap = FunctionalMap.from_p2p(pair_map(i, j), heads[i], members[j])
            V, R = shape_differences(fmap)
            area[i, j] = V.dense
            conformal[i, j] = R.dense
            if ext is not None:
                ext[i, j] = shape_difference(fmap, "extrinsic").dense
            for kind, rates in off.items():
                rates[i, j] = shape_difference(fmap, kind).dense
    n_zero = max(int(np.count_nonzero(h.eigenvalues == 0)) for h in heads)
    k_target = min(b.size for b in bases)
    params = dict(basis=basis, k=k, k_target=k_target if basis == "lb" else None)
    return PairwiseDifferences(names, area, conformal, max(n_zero, 1), params, ext, **extra_kinds(off))
