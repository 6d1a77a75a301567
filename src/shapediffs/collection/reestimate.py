"""A member's pairwise map to the base, estimated again when its score judges it bad: :func:`estimate_map`.

:func:`estimate_map` estimates ``T: N -> M`` (the member ``N``, the base ``M``) with
:func:`~shapediffs.matching.match` and scores it without ground truth
(:func:`~shapediffs.matching.quality.map_quality`). A map judged bad (score below
:data:`~shapediffs.matching.quality.BAD_SCORE`) is estimated again by every attempt of
:data:`REESTIMATES`, each a different way to the same map:

``competing``
    The matching options with ``competing=("zoomout",)``: every candidate also refined by ZoomOut,
    the refined map covering most of the base kept (tried only where the options refine by Discrete
    Optimization and do not already let ZoomOut compete, :func:`applies`).
``reverse``
    The base matched to the member (the other direction, so other descriptors' argmins and another
    Discrete Optimization), its map ``M -> N`` inverted
    (:func:`~shapediffs.matching.convert.invert_p2p`) and refined from its functional map by the
    matching options' refinement (:func:`~shapediffs.matching.refine_fmap`).

The map of the highest score among the first and the attempts is kept; it is refused by the caller
(:func:`~shapediffs.collection.network.refuse_bad_maps`) only if it is still bad. Its quality records
the attempt (:data:`QUALITY_ATTEMPT`: ``"first"``, or the attempt's name) and every score
(:data:`QUALITY_ATTEMPTS`: attempt name -> score), so that the store, ``--json``, ``compute``'s lines
and the explorer tell a re-estimated map. Re-estimation is deterministic, like the first estimate, so
a store resumes as before.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace

import numpy as np

__all__ = [
    "QUALITY_ATTEMPT",
    "QUALITY_ATTEMPTS",
    "REESTIMATES",
    "EstimatedMap",
    "applies",
    "estimate_map",
    "reestimated",
    "reverse_estimate",
]

#: The attempts a bad map is estimated again by, in order (module docstring).
REESTIMATES = ("competing", "reverse")
#: Key of a quality dict naming the estimate kept: ``"first"`` or one of :data:`REESTIMATES`.
QUALITY_ATTEMPT = "attempt"
#: Key of a quality dict giving the score of every estimate tried (name -> score).
QUALITY_ATTEMPTS = "attempts"


@dataclass(frozen=True, eq=False)
class EstimatedMap:
    """A member's estimated map to the base.

    Attributes
    ----------
    correspondence : (n_N,) int64 array or (n_N, n_M) sparse matrix
        ``T: N -> M``, or its vertex-to-point map when the matching options ask for one.
    seconds : dict
        The kept estimate's per-stage seconds (:attr:`~shapediffs.matching.MatchResult.seconds`), plus
        ``reestimate``: the seconds of all the attempts, when there were some.
    quality : dict
        :meth:`~shapediffs.matching.quality.MapQuality.to_dict` of the kept map, with
        :data:`QUALITY_ATTEMPT` and :data:`QUALITY_ATTEMPTS`.
    """

    correspondence: object
    seconds: dict
    quality: dict


def estimate_map(source_basis, target_basis, matching, landmarks=None) -> EstimatedMap:
    """The map ``T: N -> M`` of a member, re-estimated when judged bad (module docstring).

    Parameters
    ----------
    source_basis, target_basis : LBBasis
        Of the base ``M`` and the member ``N``, with the sizes ``matching`` needs
        (:meth:`~shapediffs.matching.MatchOptions.basis_sizes`).
    matching : MatchOptions or None
    landmarks : (L, 2) int array, optional
        Pairs (base vertex, member vertex), honoured by every attempt.
    """
    from ..matching.pipeline import MatchOptions
    from ..matching.quality import BAD_SCORE

    o = MatchOptions() if matching is None else matching
    attempt, (corr, seconds, q) = "first", _first(source_basis, target_basis, o, landmarks)
    scores = {"first": q.score}
    if q.score < BAD_SCORE:
        t0 = time.perf_counter()
        for name in (n for n in REESTIMATES if applies(n, o)):
            tried = _ATTEMPTS[name](source_basis, target_basis, o, landmarks)
            scores[name] = tried[2].score
            if tried[2].score > q.score:
                attempt, (corr, seconds, q) = name, tried
        seconds = dict(seconds, reestimate=time.perf_counter() - t0)
    quality = dict(
        q.to_dict(), **{QUALITY_ATTEMPT: attempt, QUALITY_ATTEMPTS: {n: round(s, 5) for n, s in scores.items()}}
    )
    return EstimatedMap(corr, seconds, quality)


def applies(attempt: str, matching) -> bool:
    """Whether ``attempt`` (one of :data:`REESTIMATES`) differs from the first estimate with the
    ``matching`` options: ``competing`` only where Discrete Optimization refines without ZoomOut
    competing already."""
    if attempt == "competing":
        return matching.refine == "discrete" and "zoomout" not in matching.competing
    return True


def reestimated(quality: dict) -> str:
    """``"mesh055 (reverse, score 0.18 -> 0.41), ..."``: the members of ``quality`` (name -> quality dict)
    whose kept map is a re-estimate, with the first estimate's score and the kept one (empty: none)."""
    from ..matching.quality import score_text

    again = [n for n, q in quality.items() if q.get(QUALITY_ATTEMPT, "first") != "first"]
    return ", ".join(
        f"{n} ({quality[n][QUALITY_ATTEMPT]}, score {score_text(quality[n][QUALITY_ATTEMPTS]['first'])} -> "
        f"{score_text(quality[n]['score'])})"
        for n in again
    )


def _scored(source_basis, target_basis, res):
    """``(correspondence, seconds, MapQuality)`` of a :class:`~shapediffs.matching.MatchResult`."""
    from ..matching.quality import map_quality

    corr = res.soft if res.soft is not None else np.asarray(res.p2p, dtype=np.int64)
    return corr, dict(res.seconds), map_quality(source_basis, target_basis, res.p2p)


def _first(source_basis, target_basis, o, landmarks):
    from ..matching.pipeline import match

    res = match(
        source_basis.mesh,
        target_basis.mesh,
        options=o,
        landmarks=landmarks,
        source_basis=source_basis,
        target_basis=target_basis,
    )
    return _scored(source_basis, target_basis, res)


def _competing(source_basis, target_basis, o, landmarks):
    return _first(source_basis, target_basis, replace(o, competing=("zoomout",)), landmarks)


def reverse_estimate(source_basis, target_basis, matching, landmarks=None):
    """The attempt ``reverse``: the base matched to the member, the map inverted and refined.

    :func:`~shapediffs.matching.match` from ``N`` to ``M`` (landmarks' columns swapped; without the
    ``faithful`` and ``align`` steps), its ``M -> N`` map inverted
    (:func:`~shapediffs.matching.convert.invert_p2p`), then ``matching``'s refinement
    (:func:`~shapediffs.matching.refine_fmap`) from that map's functional map of the fit's size, the
    landmarks set again. With ``faithful`` or ``align`` options the result is the point map of that
    refinement (its vertex-to-point map is not kept).

    Returns
    -------
    ``(T, seconds, MapQuality)``: ``T: N -> M`` ``(n_N,)`` int64, the reverse match's seconds plus
    ``reverse`` (all of it), the score of ``T``.
    """
    from ..matching.convert import invert_p2p, p2p_to_fmap
    from ..matching.pipeline import match, refine_fmap
    from ..matching.quality import map_quality

    t0 = time.perf_counter()
    back = match(
        target_basis.mesh,
        source_basis.mesh,
        options=replace(matching, faithful=None, align=None),
        landmarks=None if landmarks is None else np.asarray(landmarks)[:, ::-1],
        source_basis=target_basis,
        target_basis=source_basis,
    )
    T0 = invert_p2p(back.p2p, target_basis.mesh)  # back.p2p: M -> N; T0: N -> M
    C0 = p2p_to_fmap(T0, source_basis, target_basis, matching.fit.k_source, matching.fit.k_target)
    _, T = refine_fmap(C0, source_basis, target_basis, matching)
    T = np.asarray(T, dtype=np.int64)
    if landmarks is not None:
        lm = np.asarray(landmarks, dtype=np.int64)
        T[lm[:, 1]] = lm[:, 0]
    seconds = dict(back.seconds, reverse=time.perf_counter() - t0)
    return T, seconds, map_quality(source_basis, target_basis, T)


_ATTEMPTS = {"competing": _competing, "reverse": reverse_estimate}
