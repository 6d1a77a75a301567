"""The base's bases and one member's differences: :class:`Estimate`, :func:`member_result`."""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from ..bases import Basis, hat_basis, lb_basis
from ..differences import difference_from_gram, gram, shape_difference, shape_differences
from ..maps import FunctionalMap
from ..mesh import Mesh
from ..offset import INTRINSIC, OFFSET_KINDS
from ..operators import laplacian_operators
from .options import DifferenceOptions, resolve_basis, too_few_vertices


@dataclass(frozen=True, eq=False)
class Estimate:
    """A member's correspondence to the base that is estimated, not given:
    :func:`shapediffs.matching.match` from the base ``M`` (source) to the
    member ``N`` (target), with the LB bases the differences use.

    Attributes
    ----------
    landmarks : (L, 2) int array, optional
        Known pairs: column 0 a vertex of the base, column 1 the vertex of the
        member matching it (0-based).
    """

    landmarks: np.ndarray | None = None


def base_bases(mesh: Mesh, options: DifferenceOptions | None = None, *, estimate: bool = False, **fields):
    """The base's basis for the differences and, when maps are estimated, its LB basis for matching.

    With ``estimate`` the base's eigenproblem is solved once with
    ``max(k, k_source)`` eigenpairs (``k_source``: what the members' matching
    needs, ``basis_sizes()`` of :meth:`DifferenceOptions.member_matching`): the differences use its first ``k`` (basis
    ``"hat"``: the hat basis), matching all of them.

    Returns
    -------
    (Basis, LBBasis or None)
    """
    o = DifferenceOptions.of(options, **fields)
    ops = laplacian_operators(mesh, laplacian=o.laplacian, mass=o.mass)
    if not estimate:
        B = (
            hat_basis(mesh, operators=ops)
            if o.basis == "hat"
            else lb_basis(mesh, o.k, operators=ops, solver=o.solver, cache_dir=o.cache_dir)
        )
        return B, None
    matching = o.member_matching()
    ks = _check_match_size(mesh, matching.basis_sizes()[0], matching)
    kk = ks if o.basis == "hat" else max(o.k, ks)
    L = lb_basis(mesh, min(kk, mesh.n_vertices - 1), operators=ops, solver=o.solver, cache_dir=o.cache_dir)
    if o.basis == "hat":
        return hat_basis(mesh, operators=ops), L
    return (L if L.size == o.k else L.truncate(o.k)), L


def base_basis(mesh: Mesh, options: DifferenceOptions | None = None, **fields) -> Basis:
    """The basis of the base shape for the options (``fields``: as in :meth:`DifferenceOptions.of`)."""
    return base_bases(mesh, options, **fields)[0]


def _check_match_size(mesh: Mesh, k: int, matching) -> int:
    if k >= mesh.n_vertices:
        raise ValueError(
            too_few_vertices(mesh, k, "map estimation", "lower MatchOptions.k_final / descriptor_k", matching)
        )
    return k


@dataclass(frozen=True, eq=False)
class MemberResult:
    """One member's differences and the correspondence they were computed from.

    Attributes
    ----------
    area, conformal : ShapeDifference
        ``V_{M,N}`` and ``R_{M,N}``.
    fmap : FunctionalMap
        ``F: L2(M) -> L2(N)``.
    correspondence : None, (n_N,) int array or sparse matrix
        As given, or for an :class:`Estimate` the estimated ``T: N -> M`` (its vertex-to-point map,
        ``(n_N, n_M)`` sparse, with ``DifferenceOptions.faithful``, the default).
    match_seconds : dict
        Per-stage time of the estimation (the kept estimate's, plus ``reestimate``: all the
        re-estimation attempts, when there were some; empty when the map was given).
    quality : dict or None
        For an estimated map, its ground-truth-free score
        (:meth:`~shapediffs.matching.quality.MapQuality.to_dict` of
        :func:`~shapediffs.matching.quality.map_quality` between the two LB bases matching used; no
        network, so no ``cycle``), with the estimate kept and every estimate's score when a first map
        judged bad was estimated again (:func:`~shapediffs.collection.reestimate.estimate_map`); None
        when the map was given.
    extra : dict
        Kind -> :class:`~shapediffs.differences.ShapeDifference` for the kinds of
        ``DifferenceOptions.kinds`` beyond area and conformal (``extrinsic``: :mod:`shapediffs.extrinsic`;
        ``offset-area``, ``offset-conformal``: :mod:`shapediffs.offset`).
    """

    area: object
    conformal: object
    fmap: FunctionalMap
    correspondence: object
    match_seconds: dict
    quality: dict | None
    extra: dict


def member_result(
    base: Basis,
    mesh: Mesh,
    correspondence=None,
    options: DifferenceOptions | None = None,
    *,
    match_basis=None,
    **fields,
) -> MemberResult:
    """A member's differences, its map estimated first when ``correspondence`` is an :class:`Estimate`.

    Parameters
    ----------
    base : Basis
        The base's basis for the differences (:func:`base_bases`).
    mesh : Mesh
        The member ``N``.
    correspondence : None, (n_N,) int array, (n_N, n_M) sparse matrix or Estimate
        As in :func:`member_differences`; an :class:`Estimate` is replaced by
        ``T = match(M, N).p2p`` (``.soft``, a vertex-to-point map, when not None; estimated again
        when judged bad, :func:`~shapediffs.collection.reestimate.estimate_map`),
        computed with the member's LB basis (solved once: for basis ``"lb"`` it
        also gives the member's basis of the differences, ``max(k_target,
        k_target of matching)`` eigenpairs).
    options : DifferenceOptions, optional
    match_basis : LBBasis, optional
        The base's LB basis for matching (:func:`base_bases`); needed for an
        :class:`Estimate`.
    """
    o = DifferenceOptions.of(options, **fields)
    fmap, corr, seconds, quality = member_map(base, mesh, correspondence, o, match_basis)
    V, R = shape_differences(fmap)
    extra = {kind: _extra_difference(fmap, kind, {"area": V, "conformal": R}) for kind in o.extra_kinds}
    return MemberResult(V, R, fmap, corr, seconds, quality, extra)


def _extra_difference(fmap, kind, intrinsic):
    """A difference of a kind beyond area and conformal; an offset kind reuses its intrinsic one (``V`` or ``R``)."""
    if kind not in OFFSET_KINDS:
        return shape_difference(fmap, kind)
    G = gram(fmap, kind, intrinsic=intrinsic[INTRINSIC[kind]].dense)
    return difference_from_gram(fmap.source, kind, G, target=fmap.target.mesh.name)


def member_map(base, mesh, correspondence, o, match_basis):
    """``(F, correspondence, match seconds, quality)`` of one member (see :func:`member_result`;
    ``quality``: the estimated map's score, None for a given map)."""
    o = basis_for(base, o, correspondence)
    ops = laplacian_operators(mesh, laplacian=o.laplacian, mass=o.mass)
    if isinstance(correspondence, Estimate):  # before the basis sizes: a mesh too small to match says so
        matching = o.member_matching()
        km = _check_match_size(mesh, matching.basis_sizes()[1], matching)
    try:
        kt = o.member_k(base.size, mesh.n_vertices) if o.basis == "lb" else None
    except ValueError as exc:
        raise ValueError(f"mesh {mesh.name!r}: {exc}") from None
    target = None
    seconds, quality = {}, None
    if isinstance(correspondence, Estimate):
        from .reestimate import estimate_map

        if match_basis is None:
            raise ValueError("estimating a member's map needs the base's LB basis for matching (match_basis=)")
        L = lb_basis(
            mesh, min(max(km, kt or 0), mesh.n_vertices - 1), operators=ops, solver=o.solver, cache_dir=o.cache_dir
        )
        est = estimate_map(match_basis, L, matching, correspondence.landmarks)
        # a vertex-to-point map with the faithful refinement (DifferenceOptions.faithful), else T
        correspondence, seconds, quality = est.correspondence, est.seconds, est.quality
        if kt is not None:
            target = L if L.size == kt else L.truncate(kt)
    if target is None:
        target = (
            lb_basis(mesh, kt, operators=ops, solver=o.solver, cache_dir=o.cache_dir)
            if kt is not None
            else hat_basis(mesh, operators=ops)
        )
    return FunctionalMap.from_correspondence(correspondence, base, target), correspondence, seconds, quality


def basis_for(base: Basis, o: DifferenceOptions, correspondence=None) -> DifferenceOptions:
    """``o`` with its :attr:`~DifferenceOptions.basis` resolved for the base's ``Basis``: ``"auto"`` is
    ``"hat"`` on a hat base, else :func:`resolve_basis`; a choice the base contradicts (``"hat"`` with an
    LB base, ``"lb"`` / ``"lb-hat"`` with a hat one) raises ``ValueError``."""
    if o.basis == "auto":
        kind = "identical" if correspondence is None else "map"
        return replace(o, basis="hat" if base.family == "hat" else resolve_basis("auto", kind))
    if (o.basis == "hat") != (base.family == "hat"):
        raise ValueError(
            f"basis={o.basis!r} does not fit the {base.family} basis of the base {base.mesh.name!r}: "
            f"build the base's basis with base_basis(mesh, basis={o.basis!r})"
        )
    return o


def member_differences(
    base: Basis, mesh: Mesh, correspondence=None, options: DifferenceOptions | None = None, **fields
):
    """Area and conformal differences from the base to one member.

    Parameters
    ----------
    base : Basis
        Basis of the base shape ``M`` (from :func:`base_basis`).
    mesh : Mesh
        The member ``N``.
    correspondence : None, (n_N,) int array, or (n_N, n_M) sparse matrix
        ``None``: identical tessellation (vertex ``i`` of ``N`` is vertex ``i``
        of ``M``); an index array: the point-to-point map ``T: N -> M``; a
        sparse matrix: a row-stochastic fuzzy map.
    options : DifferenceOptions, optional
        Default :class:`DifferenceOptions()`; ``fields`` replace some of its
        fields (e.g. ``basis="lb", k_target=90``).

    Returns
    -------
    (ShapeDifference, ShapeDifference, FunctionalMap)
        ``V_{M,N}``, ``R_{M,N}`` and the functional map ``F: L2(M) -> L2(N)``.
    """
    r = member_result(base, mesh, correspondence, DifferenceOptions.of(options, **fields))
    return r.area, r.conformal, r.fmap
