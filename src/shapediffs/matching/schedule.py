"""The refine stage of :func:`~shapediffs.matching.pipeline.match`: candidate initial maps and their refinements.

:func:`candidate_maps` fits the candidate initial maps ``C: L2(M) -> L2(N)`` (``(k_N, k_M)``) of one pair;
:func:`refine_candidates` takes each through the first stages of the refinements of
:class:`~shapediffs.matching.pipeline.MatchOptions` (``competing``, and ``refine`` for the candidates of
``refine_for``: Discrete Optimization or ZoomOut to ``k_discrete`` functions on farthest-point samples) and
refines one of those maps to the end, chosen without ground truth among the maps whose
:func:`~shapediffs.matching.candidates.reversed_area` is below 1/2: the largest
:func:`~shapediffs.matching.quality.coverage` of the source across refinements, the lowest
:func:`~shapediffs.matching.candidates.spectral_residual` within one. Both run on the unit-area bases of
``M`` (``BM``) and ``N`` (``BN``); ``T: N -> M`` is ``(n_N,)`` int64; ``options`` is always a ``MatchOptions``.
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
    if options.mirror:
        maps.append(maps[0] @ self_symmetry(BM, D[0], fit))
    return dict(zip(options.candidate_names(), maps, strict=True))


def _choose(scores: dict, several: bool) -> str:
    """Among the maps preserving orientation on most of the area: with ``several`` (competing first stages
    run) the one covering the most of the source, within ``refine``'s first stage alone the one of lowest
    residual.

    The residual compares a map with its own functional map, which ranks the maps of one refinement but not
    maps of two refinements that differ in how bijective they are by construction; coverage compares those
    (docs/matching.md). The intrinsic energies cannot tell a map from its mirror image on a symmetric shape; a
    reversed area above one half is a flip.
    """
    kept = [name for name, s in scores.items() if s["reversed"] < 0.5] or list(scores)
    if several:
        return max(kept, key=lambda name: scores[name]["coverage"])
    return min(kept, key=lambda name: scores[name]["residual"])


def _to_k_final(C, T, BM, BN, options, how: str, samples, p2p=None, landmarks=None):
    """Refinement ``how`` after its first stage's ``(C, T or None)``: ZoomOut (its iterations on
    ``zoomout_samples`` per mesh but the last; ``p2p`` the conversion of ``C`` if already made; after Discrete
    Optimization its searches local, ``continuation_ring``) to ``k_final``, ICP, or nothing."""
    if how == "zoomout" or (how == "discrete" and T is None):
        zo, ring = samples(options.zoomout_samples), options.continuation_ring if how == "discrete" else None
        return zoomout(
            C,
            BM,
            BN,
            options.k_final,
            step=options.step,
            conversion=options.conversion,
            samples=zo,
            p2p=p2p,
            ring=ring,
            landmarks=landmarks,
        )
    if how == "icp":
        return icp(C, BM, BN, max_iter=options.icp_max_iter, conversion=options.conversion)
    return C, T


def _first_stage(C, BM, BN, options, how: str, samples, several: bool, landmarks=None):
    """``(C, T or None)`` after the first stage of ``how``: Discrete Optimization to ``k_discrete``; with
    ``several`` (competing stages run), ZoomOut to ``k_discrete`` too (both on ``options.samples`` samples per
    mesh); or nothing."""
    k, smp, last = options.k_discrete, samples(options.samples), options.k_final == options.k_discrete
    if how == "discrete":
        return discrete_zoomout(
            C,
            BM,
            BN,
            k,
            step=options.discrete_step,
            weights=options.discrete,
            samples=smp,
            final_map=last,
            landmarks=landmarks,
        )
    if how == "zoomout" and several:
        zo = {"conversion": options.conversion, "samples": smp, "final_map": last, "sampled_last": options.sampled_last}
        return zoomout(C, BM, BN, k, step=options.step, landmarks=landmarks, **zo)
    return C, None


def _stages(names, options) -> dict:
    """Candidate name -> the refinements whose first stage it goes through: ``refine``'s and the competing ones
    for the candidates of ``options.refine_for`` (None: all), the competing ones only for the others; ``refine``'s
    alone without competing refinements (``competing=()``, or ``refine`` ICP / none)."""
    ways = tuple(dict.fromkeys((options.refine, *options.competing)))
    if options.refine not in ("discrete", "zoomout"):
        ways = ways[:1]
    competing = tuple(how for how in ways if how in options.competing) or ways
    every = names if options.refine_for is None else options.refine_for
    return {name: ways if name in every else competing for name in names}


def _early_choice(candidates: dict, BM, BN, options, samples, landmarks=None):
    """Candidates through the first stages :func:`_stages` gives them; the one :func:`_choose` keeps goes on to
    ``k_final``: ``(C, T, scores, chosen)``."""
    stages = _stages(list(candidates), options)
    several = any(how != options.refine for ways in stages.values() for how in ways)  # competing stages run
    first, scores, converted = {}, {}, {}
    for name, C0 in candidates.items():
        for how in stages[name]:
            C, T = _first_stage(C0, BM, BN, options, how, samples, several, landmarks)
            key = f"{name}/{how}" if several else name
            first[key] = (C, T, how)
            if len(candidates) > 1 or several:
                if T is None:  # the conversion ZoomOut would start from: kept for it
                    T = converted[key] = fmap_to_p2p(C, BM, BN, conversion=options.conversion)
                scores[key] = {
                    "coverage": coverage(BM, T),
                    "reversed": reversed_area(BM.mesh, BN.mesh, T),
                    "residual": spectral_residual(C, T, BM, BN),
                }
    chosen = _choose(scores, several) if scores else next(iter(first))
    C, T, how = first[chosen]
    C, T = _to_k_final(C, T, BM, BN, options, how, samples, converted.get(chosen), landmarks)
    return C, T, scores, chosen


def refine_candidates(candidates: dict, BM, BN, options, landmarks=None):
    """The refine stage on unit-area bases: ``(C, T or None, soft, scores per candidate, chosen name)``.

    Every candidate goes through the first stages :func:`_stages` gives it (``refine``'s for those of
    ``options.refine_for``, each competing refinement's), and the map :func:`_choose` keeps goes on
    (:func:`_early_choice`).
    With ``options.faithful`` the refined map goes on through :func:`~shapediffs.matching.faithful.faithful_refine`
    (``soft`` its vertex-to-point map ``(n_N, n_M)``, ``C`` its functional map in the unit-area bases; else None),
    with ``options.align`` through :func:`~shapediffs.matching.deform.align_refine` (``soft`` its map).
    ``landmarks`` (``(L, 2)``, vertex of ``M``, vertex of ``N``; or None): every functional map the first stages
    and the ZoomOut to ``k_final`` fit from a pointwise map keeps them
    (:func:`~shapediffs.matching.landmarks.fit_with_landmarks`).
    """
    drawn = {}  # farthest-point samples per count, drawn once for all stages

    def samples(count):
        if count not in drawn:
            drawn[count] = sample_pair(BM, BN, count, "match")
        return drawn[count]

    C, T, scores, chosen = _early_choice(candidates, BM, BN, options, samples, landmarks)
    soft = None
    if options.faithful is not None:  # a last refinement assuming no isometry (matching/faithful.py)
        C, T, soft = faithful_refine(C, BM, BN, options.faithful, samples=samples(options.zoomout_samples))
    if options.align is not None:  # an extrinsic last alignment (matching/deform.py)
        T = T if T is not None else fmap_to_p2p(C, BM, BN, conversion=options.conversion)
        C, T, soft = align_refine(C, T if soft is None else soft, BM, BN, options.align)
    return C, T, soft, scores, chosen
