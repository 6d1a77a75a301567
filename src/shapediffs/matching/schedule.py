"""The refine stage of :func:`~shapediffs.matching.pipeline.match`: candidate initial maps and their refinements.

:func:`candidate_maps` fits the candidate initial maps ``C: L2(M) -> L2(N)`` (``(k_N, k_M)``) of one pair;
:func:`refine_candidates` takes them through the refinements of :class:`~shapediffs.matching.pipeline.MatchOptions`
and keeps one, chosen without ground truth (:mod:`~shapediffs.matching.candidates`,
:func:`~shapediffs.matching.quality.coverage`). Both run on the unit-area bases of ``M`` (``BM``) and ``N``
(``BN``); ``T: N -> M`` is ``(n_N,)`` int64; ``options`` is always a ``MatchOptions``.
"""

from __future__ import annotations

from dataclasses import replace

from .candidates import reversed_area, self_symmetry, spectral_residual
from .convert import fmap_to_p2p
from .deform import align_refine
from .discrete import discrete_zoomout
from .faithful import faithful_refine
from .fit import fit_fmaps
from .quality import coverage
from .refine import icp, zoomout
from .sampling import sample_pair

__all__ = ["candidate_maps", "refine_candidates"]


def candidate_maps(BM, BN, D, kernels, options) -> dict:
    """Name -> ``(k_N, k_M)`` candidate initial map: the fit (``"fit"``), the fit with a heavier orientation
    term (``"orient5"`` for a factor 5; one build of the descriptor operators), the mirror image."""
    fit, f = options.fit, options.candidate_orient
    reweighted = [] if f is None else [replace(fit, w_orient=f * fit.w_orient)]
    maps = fit_fmaps(BM, BN, *D, [fit, *reweighted], landmark_descr=kernels)
    out = {"fit": maps[0]}
    if f is not None:
        out[f"orient{f:g}"] = maps[1]
    if options.mirror:
        out["mirror"] = maps[0] @ self_symmetry(BM, D[0], fit)
    return out


def _choose(scores: dict) -> str:
    """The candidate with the lowest residual among those preserving orientation on most of the area.

    The residual alone cannot tell a map from its mirror image on a symmetric shape (it prefers a flip
    as often as not, docs/matching.md); a reversed area above one half is a flip.
    """
    kept = [name for name, s in scores.items() if s["reversed"] < 0.5] or list(scores)
    return min(kept, key=lambda name: scores[name]["residual"])


def _to_k_final(C, T, BM, BN, options, how: str, samples, count, p2p=None):
    """Refinement ``how`` after its first stage's ``(C, T or None)``: ZoomOut (its iterations on ``count``
    samples per mesh but the last; ``p2p`` the conversion of ``C`` if already made; after Discrete Optimization
    its searches local, ``continuation_ring``) to ``k_final``, ICP, or nothing."""
    if how == "zoomout" or (how == "discrete" and T is None):
        zo, ring = samples(count), options.continuation_ring if how == "discrete" else None
        return zoomout(
            C, BM, BN, options.k_final, step=options.step, conversion=options.conversion, samples=zo, p2p=p2p, ring=ring
        )
    if how == "icp":
        return icp(C, BM, BN, max_iter=options.icp_max_iter, conversion=options.conversion)
    return C, T


def _first_stage(C, BM, BN, options, how: str, samples):
    """``(C, T or None)`` after the first stage of ``how``: Discrete Optimization to ``k_discrete``, or nothing."""
    if how != "discrete":
        return C, None
    k, smp, last = options.k_discrete, samples(options.samples), options.k_final == options.k_discrete
    return discrete_zoomout(
        C, BM, BN, k, step=options.discrete_step, weights=options.discrete, samples=smp, final_map=last
    )


def _early_choice(candidates: dict, BM, BN, options, samples):
    """Candidates through ``refine``'s first stage; the one :func:`_choose` keeps goes on: ``(C, T, scores, chosen)``"""
    first, scores, converted = {}, {}, {}
    for name, C in candidates.items():
        C, T = _first_stage(C, BM, BN, options, options.refine, samples)
        first[name] = (C, T)
        if len(candidates) > 1:
            if T is None:  # the conversion ZoomOut would start from: kept for it
                T = converted[name] = fmap_to_p2p(C, BM, BN, conversion=options.conversion)
            scores[name] = {"residual": spectral_residual(C, T, BM, BN), "reversed": reversed_area(BM.mesh, BN.mesh, T)}
    chosen = _choose(scores) if scores else next(iter(candidates))
    count = options.zoomout_samples
    C, T = _to_k_final(*first[chosen], BM, BN, options, options.refine, samples, count, converted.get(chosen))
    return C, T, scores, chosen


def _compete(candidates: dict, BM, BN, options, samples):
    """Each candidate through ``options.refine`` and every competing refinement, to the end, their ZoomOut
    iterations on ``options.competing_samples``; the refined map of largest coverage among those whose
    reversed area is below 1/2 is kept. With ``competing_samples``, its first ``k_discrete`` functions then go
    on by ZoomOut on ``zoomout_samples`` (every vertex up to that size) to ``k_final``: the sampled fits are
    reliable for the low frequencies, not for the highest. Returns ``(C, T, scores, chosen)``."""
    refined, scores = {}, {}
    for name, C0 in candidates.items():
        for how in dict.fromkeys((options.refine, *options.competing)):
            first = _first_stage(C0, BM, BN, options, how, samples)
            count = options.zoomout_samples if options.competing_samples is None else options.competing_samples
            C, T = _to_k_final(*first, BM, BN, options, how, samples, count)
            refined[key := f"{name}/{how}"] = (C, T)
            cov, rev = coverage(BM, T), reversed_area(BM.mesh, BN.mesh, T)
            scores[key] = {"coverage": cov, "reversed": rev, "residual": spectral_residual(C, T, BM, BN)}
    kept = [name for name, sc in scores.items() if sc["reversed"] < 0.5] or list(scores)
    chosen = max(kept, key=lambda name: scores[name]["coverage"])
    C, T = refined[chosen]
    if options.competing_samples is not None:
        k = options.k_discrete
        zo = samples(options.zoomout_samples)
        o = options
        C, T = zoomout(
            C[:k, :k], BM, BN, o.k_final, step=o.step, conversion=o.conversion, samples=zo, ring=o.continuation_ring
        )
    return C, T, scores, chosen


def refine_candidates(candidates: dict, BM, BN, options):
    """The refine stage on unit-area bases: ``(C, T or None, soft, scores per candidate, chosen name)``.

    By default the candidate of lowest residual after the first stage goes on (:func:`_early_choice`); with
    ``options.competing`` (and ``refine`` "discrete" or "zoomout") every candidate through every refinement,
    the largest coverage kept (:func:`_compete`).
    With ``options.faithful`` the refined map goes on through :func:`~shapediffs.matching.faithful.faithful_refine`
    (``soft`` its vertex-to-point map ``(n_N, n_M)``, ``C`` its functional map in the unit-area bases; else None),
    with ``options.align`` through :func:`~shapediffs.matching.deform.align_refine` (``soft`` its map).
    """
    drawn = {}  # farthest-point samples per count, drawn once for all stages

    def samples(count):
        if count not in drawn:
            drawn[count] = sample_pair(BM, BN, count, "match")
        return drawn[count]

    compete = options.competing and options.refine in ("discrete", "zoomout")
    C, T, scores, chosen = (_compete if compete else _early_choice)(candidates, BM, BN, options, samples)
    soft = None
    if options.faithful is not None:  # a last refinement assuming no isometry (matching/faithful.py)
        C, T, soft = faithful_refine(C, BM, BN, options.faithful, samples=samples(options.zoomout_samples))
    if options.align is not None:  # an extrinsic last alignment (matching/deform.py)
        T = T if T is not None else fmap_to_p2p(C, BM, BN, conversion=options.conversion)
        C, T, soft = align_refine(C, T if soft is None else soft, BM, BN, options.align)
    return C, T, soft, scores, chosen
