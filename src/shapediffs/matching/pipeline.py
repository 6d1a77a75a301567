"""The whole map estimation between two meshes: :class:`MatchOptions`, :func:`match`, :class:`MatchResult`.

Stages (each reported to ``progress`` when it starts and timed in
:attr:`MatchResult.seconds`):

``bases``
    Laplace-Beltrami bases of both meshes (the project's eigen-solver,
    ``solver="auto"``), unless passed in.
``descriptors``
    WKS or HKS on each basis (:mod:`~shapediffs.matching.descriptors`), plus
    landmark kernels when landmark pairs are given, or the caller's own features.
``fit``
    The functional map ``C: L2(M) -> L2(N)`` minimising the descriptor,
    Laplacian, descriptor-commutativity and orientation energy
    (:func:`~shapediffs.matching.fit.fit_fmap`).
``refine``
    Discrete Optimization with spectral upsampling on farthest-point samples
    (:func:`~shapediffs.matching.discrete.discrete_zoomout`) up to ``k_discrete``
    functions, then ZoomOut over all vertices up to ``k_final`` (default); or
    ZoomOut alone, ICP, or nothing.
``convert``
    The point-to-point map ``T: N -> M`` of the final ``C``
    (:func:`~shapediffs.matching.convert.fmap_to_p2p`; the discrete refinement
    returns its own).

Directions: source ``M`` (the base), target ``N``; ``T`` is ``(n_N,)`` int64,
vertices of ``M``; ``C`` is ``(k_N, k_M)``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from ..bases import LBBasis, lb_basis
from ..mesh import Mesh
from .convert import CONVERSIONS, check_lb_basis, fmap_to_p2p
from .descriptors import hks, wks
from .discrete import DiscreteWeights, discrete_zoomout
from .faithful import FaithfulOptions, faithful_refine
from .fit import FitOptions, fit_fmap
from .landmarks import check_landmarks
from .refine import icp, zoomout
from .sampling import sample_pair

__all__ = ["DESCRIPTORS", "REFINEMENTS", "MatchOptions", "MatchResult", "match"]

REFINEMENTS = ("discrete", "zoomout", "icp", "none")
DESCRIPTORS = ("wks", "hks")
STAGES = ("bases", "descriptors", "fit", "refine", "convert")


def _positive_int(value, name: str, minimum: int = 1) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise ValueError(f"MatchOptions.{name} must be an integer >= {minimum}, got {value!r}")


@dataclass(frozen=True)
class MatchOptions:
    """How :func:`match` estimates a map.

    Defaults: WKS (100 energies, every 2nd used, 128 eigenpairs) and pyfmaps' README fit (``k = 30``,
    ``w_descr=1, w_lap=0.1, w_dcomm=1, w_orient=1``); Discrete Optimization 30 -> 60 (2 functions per
    iteration) on 1000 farthest-point samples per mesh, then ZoomOut 60 -> 110 (5 per iteration) over all
    vertices (on 10000 farthest-point samples of larger meshes, but for its last iteration).

    Attributes
    ----------
    fit : FitOptions
        Sizes and weights of the functional-map fit (``k_source``, ``k_target``: the initial map's size).
    descriptor : {"wks", "hks"}
        Spectral descriptor.
    n_descriptors : int
        Energies (WKS) or times (HKS) computed ...
    descriptor_stride : int
        ... of which every ``descriptor_stride``-th enters the fit (pyfmaps' ``subsample_step``).
    descriptor_k : int
        Eigenpairs the descriptors use (pyfmaps: 128).
    refine : {"discrete", "zoomout", "icp", "none"}
        Refinement of the fitted map.
    k_final : int
        Size of the refined map (``discrete``, ``zoomout``).
    k_discrete : int
        ``discrete`` only: Discrete Optimization upsamples the fitted map to this size, plain
        ZoomOut (at full resolution) continues to ``k_final``.
    step : int
        Functions added per ZoomOut iteration.
    zoomout_samples : int or None
        ``discrete`` and ``zoomout``: farthest-point samples per mesh the ZoomOut iterations run on, all but
        the last, on meshes with more vertices than that (default 10000: meshes up to 10K vertices use every
        vertex in every iteration, larger ones iterate at a cost that no longer grows with their size);
        None: every vertex always.
    discrete_step : int
        Functions added per Discrete Optimization iteration.
    samples : int or None
        ``discrete`` only: farthest-point samples per mesh the Discrete Optimization iterations run on
        (None: all vertices). The final pointwise map always searches all vertices.
    discrete : DiscreteWeights
        ``discrete`` only: weights of its energies.
    icp_iterations : int
        ``icp`` only.
    faithful : FaithfulOptions or None
        A last refinement that assumes no isometry (:func:`~shapediffs.matching.faithful.faithful_refine`:
        proper-map and bijectivity iterations to ``faithful.k``, then a vertex-to-point map,
        :attr:`MatchResult.soft`), for maps whose shape differences matter; None: none.
    conversion : {"nn", "adjoint", "bijective"}
        How the final ``C`` becomes ``T`` (and each ZoomOut / ICP step; the discrete stage uses its own energy).
        ZoomOut is the alternating minimisation of the orthogonality energy, whose pointwise step is ``"nn"``:
        with the other two it barely refines or diverges (measured in docs/matching.md); they are meant for a
        final conversion of a non-orthogonal map (``refine="none"``) or for ICP.
    """

    fit: FitOptions = field(default_factory=FitOptions)
    descriptor: str = "wks"
    n_descriptors: int = 100
    descriptor_stride: int = 2
    descriptor_k: int = 128
    refine: str = "discrete"
    k_final: int = 110
    k_discrete: int = 60
    step: int = 5
    discrete_step: int = 2
    samples: int | None = 1000
    zoomout_samples: int | None = 10000
    discrete: DiscreteWeights = field(default_factory=DiscreteWeights)
    icp_iterations: int = 10
    faithful: FaithfulOptions | None = None
    conversion: str = "nn"

    def __post_init__(self):
        if not isinstance(self.fit, FitOptions):
            raise TypeError(f"MatchOptions.fit must be a FitOptions, got {type(self.fit).__name__}")
        if not isinstance(self.discrete, DiscreteWeights):
            raise TypeError(f"MatchOptions.discrete must be a DiscreteWeights, got {type(self.discrete).__name__}")
        if self.faithful is not None and not isinstance(self.faithful, FaithfulOptions):
            raise TypeError(f"MatchOptions.faithful must be a FaithfulOptions or None, got {self.faithful!r}")
        for name, allowed in (("descriptor", DESCRIPTORS), ("refine", REFINEMENTS), ("conversion", CONVERSIONS)):
            if getattr(self, name) not in allowed:
                raise ValueError(f"MatchOptions.{name} must be one of {allowed}, got {getattr(self, name)!r}")
        for name in ("n_descriptors", "descriptor_stride", "step", "discrete_step", "icp_iterations"):
            _positive_int(getattr(self, name), name)
        _positive_int(self.descriptor_k, "descriptor_k", 2)
        _positive_int(self.k_final, "k_final", 2)
        for name in ("samples", "zoomout_samples"):
            if getattr(self, name) is not None:
                _positive_int(getattr(self, name), name)
        if self.refine in ("discrete", "zoomout"):
            k0 = max(self.fit.k_source, self.fit.k_target)
            if self.k_final < k0:
                raise ValueError(f"MatchOptions.k_final ({self.k_final}) is smaller than the fitted map ({k0})")
        if self.refine == "discrete":
            if self.fit.k_source != self.fit.k_target:
                raise ValueError("MatchOptions: refine='discrete' needs fit.k_source == fit.k_target")
            if not self.fit.k_source <= self.k_discrete <= self.k_final:
                raise ValueError(
                    f"MatchOptions.k_discrete ({self.k_discrete}) must lie between the fitted map's size "
                    f"({self.fit.k_source}) and k_final ({self.k_final})"
                )

    def basis_sizes(self, with_descriptors: bool = True) -> tuple[int, int]:
        """Eigenpairs ``(k_M, k_N)`` the two bases need for these options."""
        k_M, k_N = self.fit.k_source, self.fit.k_target
        if self.refine in ("discrete", "zoomout"):
            k_M = k_N = max(k_M, k_N, self.k_final)
        if self.faithful is not None:
            k_M = k_N = max(k_M, k_N, self.faithful.k)
        if with_descriptors:
            k_M, k_N = max(k_M, self.descriptor_k), max(k_N, self.descriptor_k)
        return k_M, k_N


@dataclass(frozen=True)
class MatchResult:
    """The outcome of :func:`match`.

    Attributes
    ----------
    p2p : (n_N,) int64 array
        ``T: N -> M``: ``p2p[i]`` the vertex of the source ``M`` matched to vertex ``i`` of the target ``N``.
    fmap : (k_N, k_M) array
        The final functional map ``C: L2(M) -> L2(N)`` in the first functions of the two bases.
    source_basis, target_basis : LBBasis
        The bases of ``M`` and ``N`` used (computed or passed in).
    seconds : dict
        Seconds per stage (``bases``, ``descriptors``, ``fit``, ``refine``, ``convert``).
    soft : (n_N, n_M) sparse matrix or None
        With :attr:`MatchOptions.faithful`: the vertex-to-point map (row ``i``: barycentric weights of
        the image of vertex ``i`` of ``N`` at a triangle of ``M``), of which ``p2p`` is the corner of
        largest weight and ``fmap`` the functional map; None otherwise.
    """

    p2p: np.ndarray
    fmap: np.ndarray
    source_basis: LBBasis
    target_basis: LBBasis
    seconds: dict
    soft: object = None


def _descriptors(basis: LBBasis, options: MatchOptions, landmarks, *, spectral: bool = True) -> np.ndarray:
    """``(n, d)`` spectral descriptors (if ``spectral``) and landmark kernels (if ``landmarks``), strided."""
    sub = basis.truncate(min(options.descriptor_k, basis.size))
    func = wks if options.descriptor == "wks" else hks
    parts = [func(sub, options.n_descriptors)] if spectral else []
    if landmarks is not None:
        parts.append(func(sub, options.n_descriptors, landmarks=landmarks))
    return np.hstack([p[:, :: options.descriptor_stride] for p in parts])


def _check_features(features, n_source: int, n_target: int):
    try:
        F_M, F_N = features
    except (TypeError, ValueError):
        raise ValueError("match: descriptors must be a pair (source (n_M, d), target (n_N, d)) of arrays") from None
    F_M, F_N = np.asarray(F_M, dtype=np.float64), np.asarray(F_N, dtype=np.float64)
    F_M = F_M[:, None] if F_M.ndim == 1 else F_M
    F_N = F_N[:, None] if F_N.ndim == 1 else F_N
    if F_M.ndim != 2 or F_N.ndim != 2 or F_M.shape[0] != n_source or F_N.shape[0] != n_target:
        raise ValueError(
            f"match: descriptors have shapes {F_M.shape} and {F_N.shape}, expected ({n_source}, d) for the source "
            f"and ({n_target}, d) for the target"
        )
    if F_M.shape[1] != F_N.shape[1]:
        raise ValueError(f"match: source and target descriptors have {F_M.shape[1]} and {F_N.shape[1]} columns")
    if not (np.isfinite(F_M).all() and np.isfinite(F_N).all()):
        raise ValueError("match: descriptors have non-finite values")
    return F_M, F_N


def match(
    source: Mesh,
    target: Mesh,
    *,
    options: MatchOptions | None = None,
    landmarks=None,
    descriptors=None,
    source_basis: LBBasis | None = None,
    target_basis: LBBasis | None = None,
    progress=None,
) -> MatchResult:
    """Estimate the map between two meshes: ``T: target -> source`` and ``C: L2(source) -> L2(target)``.

    Parameters
    ----------
    source : Mesh
        ``M``, the base: ``T`` takes values in its vertices.
    target : Mesh
        ``N``: ``T`` has one entry per vertex of it.
    options : MatchOptions, optional
    landmarks : (L, 2) int array_like, optional
        Corresponding vertex pairs (column 0 on ``M``, column 1 on ``N``, 0-based); landmark
        descriptors are added to the spectral ones.
    descriptors : pair of (n_M, d) and (n_N, d) arrays, optional
        One's own corresponding per-vertex features, used instead of the spectral
        descriptors (landmark descriptors are still added when ``landmarks`` is given).
    source_basis, target_basis : LBBasis, optional
        Bases to reuse (e.g. the ones a collection computes anyway); they must
        belong to ``source`` / ``target`` and have at least
        :meth:`MatchOptions.basis_sizes` functions.
    progress : callable, optional
        Called as ``progress(stage)`` when each stage starts.

    Returns
    -------
    MatchResult
    """
    options = options if options is not None else MatchOptions()
    if not isinstance(options, MatchOptions):
        raise TypeError(f"match: options must be a MatchOptions, got {type(options).__name__}")
    for mesh, what in ((source, "source"), (target, "target")):
        if not isinstance(mesh, Mesh):
            raise TypeError(f"match: {what} must be a Mesh (load_mesh(path)), got {type(mesh).__name__}")
    lm = None if landmarks is None else check_landmarks(landmarks, source.n_vertices, target.n_vertices)
    features = None if descriptors is None else _check_features(descriptors, source.n_vertices, target.n_vertices)
    k_M, k_N = options.basis_sizes(with_descriptors=features is None or lm is not None)
    seconds = {}
    report = progress if progress is not None else (lambda stage: None)

    def stage(name):
        report(name)
        seconds[name] = time.perf_counter()

    def done(name):
        seconds[name] = time.perf_counter() - seconds[name]

    stage("bases")
    bases = []
    for mesh, basis, k, what in ((source, source_basis, k_M, "source"), (target, target_basis, k_N, "target")):
        if basis is None:
            n = mesh.n_vertices
            if k >= n:
                raise ValueError(
                    f"match: {what} mesh {mesh.name!r} has {n} vertices, too few for {k} eigenfunctions; "
                    "lower MatchOptions.k_final / descriptor_k"
                )
            basis = lb_basis(mesh, k, solver="auto")
        else:
            check_lb_basis(basis, k, f"match: {what}_basis")
            if basis.n_vertices != mesh.n_vertices:
                raise ValueError(
                    f"match: {what}_basis has {basis.n_vertices} vertices but the {what} mesh {mesh.name!r} "
                    f"has {mesh.n_vertices}; pass the basis of that mesh"
                )
        bases.append(basis)
    BM, BN = bases
    done("bases")

    stage("descriptors")
    if features is None:
        D_M = _descriptors(BM, options, None if lm is None else lm[:, 0])
        D_N = _descriptors(BN, options, None if lm is None else lm[:, 1])
    else:
        D_M, D_N = features
        if lm is not None:
            D_M = np.hstack([D_M, _descriptors(BM, options, lm[:, 0], spectral=False)])
            D_N = np.hstack([D_N, _descriptors(BN, options, lm[:, 1], spectral=False)])
    done("descriptors")

    stage("fit")
    C = fit_fmap(BM, BN, D_M, D_N, options.fit)
    done("fit")

    stage("refine")
    T = None
    drawn = {}  # farthest-point samples per count, drawn once for both stages

    def samples(count):
        if count not in drawn:
            drawn[count] = sample_pair(BM, BN, count, "match")
        return drawn[count]

    if options.refine == "discrete":
        C, T = discrete_zoomout(
            C,
            BM,
            BN,
            options.k_discrete,
            step=options.discrete_step,
            weights=options.discrete,
            samples=samples(options.samples),
            final_map=options.k_final == options.k_discrete,
        )
    if options.refine == "zoomout" or (options.refine == "discrete" and T is None):  # ZoomOut (on) to k_final
        C, T = zoomout(
            C,
            BM,
            BN,
            options.k_final,
            step=options.step,
            conversion=options.conversion,
            samples=samples(options.zoomout_samples),
        )
    elif options.refine == "icp":
        C, T = icp(C, BM, BN, n_iter=options.icp_iterations, conversion=options.conversion)
    soft = None
    if options.faithful is not None:  # a last refinement assuming no isometry (matching/faithful.py)
        C, T, soft = faithful_refine(C, BM, BN, options.faithful, samples=samples(options.zoomout_samples))
    done("refine")

    stage("convert")
    if T is None:
        T = fmap_to_p2p(C, BM, BN, method=options.conversion)
    done("convert")
    return MatchResult(p2p=T, fmap=C, source_basis=BM, target_basis=BN, seconds=seconds, soft=soft)
