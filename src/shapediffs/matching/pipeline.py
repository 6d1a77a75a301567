"""The whole map estimation between two meshes: :class:`MatchOptions`, :func:`match`, :class:`MatchResult`.

Stages (each reported to ``log`` when it starts and timed in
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
    ZoomOut alone, ICP, or nothing (with ``MatchOptions.competing``, the first
    stages of several refinements of the candidates compete, ``refine_for`` saying which candidate goes
    through which, :mod:`~shapediffs.matching.schedule`);
    then, with ``MatchOptions.faithful``, the
    refinement that assumes no isometry and its vertex-to-point map
    (:func:`~shapediffs.matching.faithful.faithful_refine`, :attr:`MatchResult.soft`).
``convert``
    The point-to-point map ``T: N -> M`` of the final ``C``
    (:func:`~shapediffs.matching.convert.fmap_to_p2p`; the discrete refinement
    returns its own).

Every stage after ``bases`` runs on the unit-area versions of the two bases
(:func:`unit_area_basis`: each mesh centred and scaled to total area 1), so the
result does not depend on the meshes' units or position; ``fmap`` is returned
in the original bases (``soft``, a vertex map, does not depend on them).

Directions: source ``M`` (the base), target ``N``; ``T`` is ``(n_N,)`` int64,
vertices of ``M``; ``C`` is ``(k_N, k_M)``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace

import numpy as np
import scipy.sparse as sp

from .._checks import field_integer
from ..bases import LBBasis, lb_basis
from ..mesh import Mesh
from .candidates import orientation
from .convert import CONVERSIONS, check_fmap, check_lb_basis, fmap_to_p2p
from .deform import ArapOptions
from .descriptors import hks, wks
from .discrete import DiscreteWeights
from .faithful import FaithfulOptions
from .fit import FitOptions
from .landmarks import check_landmarks
from .schedule import candidate_maps, refine_candidates

__all__ = ["DESCRIPTORS", "REFINEMENTS", "MatchOptions", "MatchResult", "match", "refine_fmap", "unit_area_basis"]

REFINEMENTS = ("discrete", "zoomout", "icp", "none")
DESCRIPTORS = ("wks", "hks")
STAGES = ("bases", "descriptors", "fit", "refine", "convert")


@dataclass(frozen=True)
class MatchOptions:
    """How :func:`match` estimates a map.

    Defaults: WKS (100 energies, every 2nd used, 128 eigenpairs) and pyfmaps' README fit (``k = 30``,
    ``w_descr=1, w_lap=0.1, w_dcomm=1, w_orient=1``) and a second fit with 5 times the orientation weight;
    both through ZoomOut 30 -> 60 (5 functions per iteration), the first fit also through Discrete
    Optimization 30 -> 60 (2 per iteration), all on 1000 farthest-point samples per mesh; of those three
    maps the one covering the most of the source (orientation preserved on most of the area) goes on by
    ZoomOut 60 -> 110 (5 per iteration) over all vertices (on 10000 farthest-point samples of larger
    meshes, but for its last iteration).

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
    continuation_ring : int or None
        ``discrete`` only, opt-in: the iterations of the ZoomOut that continues the Discrete Optimization map
        from ``k_discrete`` to ``k_final`` over every vertex, but the last, search for each target vertex only
        the source vertices within this many edges of its match in the iteration before; the last iteration
        and the final conversion search every vertex. Faster, and not as good on some pairs (2 or 3:
        docs/matching.md). Default None: every vertex in every iteration.
    zoomout_samples : int or None
        ``discrete`` and ``zoomout``: farthest-point samples per mesh the final ZoomOut iterations run on, all
        but the last, on meshes with more vertices than that (default 10000: meshes up to 10K vertices use
        every vertex in every iteration, larger ones iterate at a cost that no longer grows with their size);
        None: every vertex always.
    discrete_step : int
        Functions added per Discrete Optimization iteration.
    samples : int or None
        ``discrete``, and ``zoomout`` among ``competing``: farthest-point samples per mesh the first stage's
        iterations run on (None: all vertices; ZoomOut's last one on all vertices unless ``sampled_last``).
        The final pointwise map always searches all vertices.
    sampled_last : bool
        ``zoomout`` among ``competing``, opt-in: the last iteration of its first stage (to ``k_discrete``) runs
        on the ``samples`` too, as Discrete Optimization's do (:func:`~shapediffs.matching.refine.zoomout`
        ``sampled_last``): two searches over every vertex fewer per match, and less accurate on every data
        set measured (docs/matching_speed.md). Default False: that iteration searches every vertex.
    discrete : DiscreteWeights
        ``discrete`` only: weights of its energies.
    icp_max_iter : int
        ``icp`` only: at most this many ICP iterations (:func:`~shapediffs.matching.refine.icp` ``max_iter``).
    candidate_orient : float or None
        A second candidate initial map: the fit with its orientation weight ``w_orient`` multiplied by this
        factor (default 5: a heavier orientation term lands in another basin when the first fit confuses
        limbs; it shares the fit's descriptor operators); None: the fitted map alone.
    mirror : bool
        Also let the fitted map's mirror image ``C S`` compete (``S`` the source's orientation-reversing
        self-map, :func:`~shapediffs.matching.candidates.self_symmetry`), for pairs whose fit is flipped.
        Each candidate goes through the first stages ``refine_for`` gives it, and among the maps whose
        :func:`~shapediffs.matching.candidates.reversed_area` is below 1/2 the one of largest
        :func:`~shapediffs.matching.quality.coverage` goes on (with one refinement: the lowest
        :func:`~shapediffs.matching.candidates.spectral_residual`; docs/matching.md).
    competing : tuple of {"discrete", "zoomout"}
        More first stages besides ``refine``'s, each to ``k_discrete`` functions on ``samples``
        farthest-point samples per mesh (``"zoomout"``: ZoomOut, ``step`` functions per iteration;
        ``"discrete"``: Discrete Optimization); every candidate goes through them, and the map of largest
        coverage (reversed area below 1/2) of all goes on by ZoomOut to ``k_final`` (default
        ``("zoomout",)``: each refinement ends in the better basin on other pairs, docs/matching.md). ``()``:
        the first stage of ``refine`` alone for every candidate, the lowest residual going on (the pairwise
        maps of :class:`~shapediffs.matching.network.NetworkOptions`). With ``refine="icp"`` or ``"none"``
        there is nothing to compete with and ``competing`` is not used.
    refine_for : tuple of str or None
        The candidates (names of :meth:`candidate_names`) that go through the first stage of ``refine``
        besides the ``competing`` ones; the others go through the ``competing`` first stages only
        (default ``("fit",)``: the three maps ``fit/discrete``, ``fit/zoomout``, ``orient5/zoomout``, as
        accurate as the four or more on every set measured in docs/matching.md, for one Discrete
        Optimization stage fewer; ``()``: every candidate through the competing stages only, coverage
        choosing among them; None: every candidate through every first stage, the four maps). Every
        candidate goes through ``refine``'s first stage when ``competing`` is ``()`` or ``refine`` is
        ``"icp"`` / ``"none"``.
    faithful : FaithfulOptions or None
        A last refinement that assumes no isometry (:func:`~shapediffs.matching.faithful.faithful_refine`:
        proper-map and bijectivity iterations to ``faithful.k``, then a vertex-to-point map,
        :attr:`MatchResult.soft`), for maps whose shape differences matter; None: none.
    align : ArapOptions or None
        After everything else: the target deformed as rigidly as possible onto the source from the map,
        then closest points (:func:`~shapediffs.matching.deform.align_refine`), a vertex-to-point map
        :attr:`MatchResult.soft`, for shapes that are poses of one surface; None: none.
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
    continuation_ring: int | None = None
    discrete_step: int = 2
    samples: int | None = 1000
    sampled_last: bool = False
    zoomout_samples: int | None = 10000
    discrete: DiscreteWeights = field(default_factory=DiscreteWeights)
    icp_max_iter: int = 10
    faithful: FaithfulOptions | None = None
    align: ArapOptions | None = None
    conversion: str = "nn"
    candidate_orient: float | None = 5.0
    mirror: bool = False
    competing: tuple[str, ...] = ("zoomout",)
    refine_for: tuple[str, ...] | None = ("fit",)

    def __post_init__(self):
        if not isinstance(self.fit, FitOptions):
            raise TypeError(f"MatchOptions.fit must be a FitOptions, got {type(self.fit).__name__}")
        if not isinstance(self.discrete, DiscreteWeights):
            raise TypeError(f"MatchOptions.discrete must be a DiscreteWeights, got {type(self.discrete).__name__}")
        if self.faithful is not None and not isinstance(self.faithful, FaithfulOptions):
            raise TypeError(f"MatchOptions.faithful must be a FaithfulOptions or None, got {self.faithful!r}")
        if self.align is not None and not isinstance(self.align, ArapOptions):
            raise TypeError(f"MatchOptions.align must be an ArapOptions or None, got {self.align!r}")
        for name, allowed in (("descriptor", DESCRIPTORS), ("refine", REFINEMENTS), ("conversion", CONVERSIONS)):
            if getattr(self, name) not in allowed:
                raise ValueError(f"MatchOptions.{name} must be one of {allowed}, got {getattr(self, name)!r}")
        for name in ("n_descriptors", "descriptor_stride", "step", "discrete_step", "icp_max_iter"):
            field_integer(self, name)
        field_integer(self, "descriptor_k", 2)
        field_integer(self, "k_final", 2)
        for name in ("samples", "zoomout_samples", "continuation_ring"):
            if getattr(self, name) is not None:
                field_integer(self, name)
        if self.refine in ("discrete", "zoomout"):
            k0 = max(self.fit.k_source, self.fit.k_target)
            if self.k_final < k0:
                raise ValueError(f"MatchOptions.k_final ({self.k_final}) is smaller than the fitted map ({k0})")
        for name in ("mirror", "sampled_last"):
            if not isinstance(getattr(self, name), bool):
                raise TypeError(f"MatchOptions.{name} must be True or False, got {getattr(self, name)!r}")
        f = self.candidate_orient
        if f is not None and (isinstance(f, bool) or not isinstance(f, (int, float)) or not np.isfinite(f) or f < 0):
            raise ValueError(f"MatchOptions.candidate_orient must be a factor >= 0 or None, got {f!r}")
        if not isinstance(self.competing, tuple) or not set(self.competing) <= {"discrete", "zoomout"}:
            raise ValueError(
                f"MatchOptions.competing must be a tuple of 'discrete' / 'zoomout', got {self.competing!r}"
            )
        names = self.candidate_names()
        given = self.refine_for
        if given is not None and (not isinstance(given, tuple) or not all(name in names for name in given)):
            raise ValueError(
                f"MatchOptions.refine_for must be None or a tuple of candidate names among {names}, got {given!r}"
            )
        if self.refine == "discrete" or "discrete" in self.competing:
            if self.fit.k_source != self.fit.k_target:
                raise ValueError("MatchOptions: Discrete Optimization needs fit.k_source == fit.k_target")
            if not self.fit.k_source <= self.k_discrete <= self.k_final:
                raise ValueError(
                    f"MatchOptions.k_discrete ({self.k_discrete}) must lie between the fitted map's size "
                    f"({self.fit.k_source}) and k_final ({self.k_final})"
                )

    def candidate_names(self) -> tuple[str, ...]:
        """The candidate initial maps these options make: ``"fit"``, ``"orient5"`` for ``candidate_orient=5``
        (``f"orient{factor:g}"``), ``"mirror"`` with ``mirror``."""
        f = self.candidate_orient
        return ("fit",) + (() if f is None else (f"orient{f:g}",)) + (("mirror",) if self.mirror else ())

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
    candidates : dict
        Per candidate initial map (``"fit"``, ``"orient5"`` for ``candidate_orient=5``, ``"mirror"``) and first
        stage it went through (``"fit/discrete"``, ``"orient5/zoomout"``, ...: :attr:`MatchOptions.refine_for`;
        the candidate's name alone without ``MatchOptions.competing``), after that stage: ``{"coverage":
        coverage, "reversed": reversed_area, "residual": spectral_residual}``
        (:func:`~shapediffs.matching.quality.coverage`, :mod:`~shapediffs.matching.candidates`); empty when
        there was one map.
    chosen : str
        The map refined to the end: among those whose reversed area is below 1/2, the largest coverage (one
        refinement: the lowest residual).
    soft : (n_N, n_M) sparse matrix or None
        With :attr:`MatchOptions.faithful` or ``align``: the vertex-to-point map (row ``i``: barycentric weights of
        the image of vertex ``i`` of ``N`` at a triangle of ``M``), of which ``p2p`` is the corner of
        largest weight and ``fmap`` the functional map; None otherwise.
    """

    p2p: np.ndarray
    fmap: np.ndarray
    source_basis: LBBasis
    target_basis: LBBasis
    seconds: dict
    candidates: dict
    chosen: str
    soft: object = None


def unit_area_basis(basis: LBBasis) -> LBBasis:
    """The same eigenpairs on the mesh moved to its area centroid and scaled to total area 1.

    With ``s = 1 / sqrt(area)``: vertices ``(x - centroid) s``, mass ``A s^2``, eigenvalues ``lambda / s^2``,
    eigenvectors ``Phi / s`` (still ``A``-orthonormal); the stiffness (cotangent or robust weights) does not
    change with scale. The faces are turned outward when they all point inward
    (:func:`~shapediffs.matching.candidates.orientation`; the eigenpairs do not depend on it). Every stage of
    :func:`match` runs on these, so its maps do not depend on the meshes' units, position or face orientation.
    """
    a = basis.operators.mass_diagonal
    area = float(a.sum())
    s = 1.0 / np.sqrt(area)
    mesh = basis.mesh
    centre = (a @ mesh.vertices) / area
    ops = replace(basis.operators, mass=(basis.operators.mass * s**2).tocsr())
    moved = mesh.copy(vertices=(mesh.vertices - centre) * s)
    if orientation(moved) < 0:
        moved = Mesh(moved.vertices, moved.faces[:, ::-1], name=mesh.name, validate=False)
    return LBBasis(
        moved,
        ops,
        basis.eigenvalues * area,
        basis.eigenvectors * np.sqrt(area),
        info=basis.info,
    )


def _to_original(C, source_basis: LBBasis, target_basis: LBBasis) -> np.ndarray:
    """A map between unit-area bases expressed in the original bases: ``C sqrt(area_N / area_M)``."""
    ratio = target_basis.operators.mass_diagonal.sum() / source_basis.operators.mass_diagonal.sum()
    return C * np.sqrt(ratio)


def _descriptors(basis: LBBasis, options: MatchOptions, landmarks, *, spectral: bool = True) -> np.ndarray:
    """``(n, d)`` spectral descriptors (if ``spectral``) and landmark kernels (if ``landmarks``), strided."""
    sub = basis.truncate(min(options.descriptor_k, basis.size))
    func = wks if options.descriptor == "wks" else hks
    step = options.descriptor_stride
    parts = [func(sub, options.n_descriptors)[:, ::step]] if spectral else []
    if landmarks is None:
        return np.hstack(parts)
    # one landmark at a time, strided into its columns at once: the L kernels at every energy are never held
    d = len(range(0, options.n_descriptors, step))
    out = np.empty((basis.n_vertices, len(landmarks) * d))
    for i, v in enumerate(landmarks):
        out[:, i * d : (i + 1) * d] = func(sub, options.n_descriptors, landmarks=[v])[:, ::step]
    return np.hstack([*parts, out]) if parts else out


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


class _Clock:
    """Reports each stage to ``log`` when it starts and records its seconds."""

    def __init__(self, log):
        self.seconds: dict[str, float] = {}
        self._report = log if log is not None else (lambda stage: None)

    def start(self, name: str) -> None:
        self._report(name)
        self.seconds[name] = time.perf_counter()

    def stop(self, name: str) -> None:
        self.seconds[name] = time.perf_counter() - self.seconds[name]


def _check_inputs(source, target, options, landmarks, descriptors):
    options = options if options is not None else MatchOptions()
    if not isinstance(options, MatchOptions):
        raise TypeError(f"match: options must be a MatchOptions, got {type(options).__name__}")
    for mesh, what in ((source, "source"), (target, "target")):
        if not isinstance(mesh, Mesh):
            raise TypeError(f"match: {what} must be a Mesh (load_mesh(path)), got {type(mesh).__name__}")
    lm = None if landmarks is None else check_landmarks(landmarks, source.n_vertices, target.n_vertices)
    features = None if descriptors is None else _check_features(descriptors, source.n_vertices, target.n_vertices)
    return options, lm, features


def _bases(meshes, given, sizes) -> list[LBBasis]:
    """The bases of ``(source, target)``: the given ones checked, the missing ones computed."""
    bases = []
    for mesh, basis, k, what in zip(meshes, given, sizes, ("source", "target"), strict=True):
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
    return bases


def _descriptor_pair(BM, BN, options: MatchOptions, lm, features):
    """``((D_M, D_N), landmark kernels (K_M, K_N) or None)``: spectral or given features ``(n, d)``, and with
    landmarks their kernels ``(n, L d')``, which enter the fit's descriptor-preservation term only."""
    if features is None:
        D = (_descriptors(BM, options, None), _descriptors(BN, options, None))
    else:
        D = features
    if lm is None:
        return D, None
    return D, (
        _descriptors(BM, options, lm[:, 0], spectral=False),
        _descriptors(BN, options, lm[:, 1], spectral=False),
    )


def _honour(T, soft, lm):
    """``T`` and the vertex-to-point map ``soft`` (or None) with every landmark pair imposed:
    ``T[lm[:, 1]] = lm[:, 0]``, and the rows ``lm[:, 1]`` of ``soft`` one-hot at ``lm[:, 0]``."""
    if lm is None:
        return T, soft
    T = T.copy()
    T[lm[:, 1]] = lm[:, 0]
    if soft is not None:
        keep = np.ones(soft.shape[0])
        keep[lm[:, 1]] = 0.0
        rows = sp.csr_matrix((np.ones(len(lm)), (lm[:, 1], lm[:, 0])), shape=soft.shape)
        soft = (sp.diags(keep) @ soft + rows).tocsr()
        soft.eliminate_zeros()
    return T, soft


def refine_fmap(C, source_basis: LBBasis, target_basis: LBBasis, options: MatchOptions | None = None):
    """The refine and convert stages of :func:`match` on a given map (e.g. one composed along a route).

    Parameters
    ----------
    C : (k_N, k_M) array
        ``C: L2(M) -> L2(N)`` in the first functions of the two bases, of the size ``options.fit`` gives.
    source_basis, target_basis : LBBasis
        Bases of ``M`` and ``N`` with at least :meth:`MatchOptions.basis_sizes` ``(with_descriptors=False)``
        functions; like :func:`match`, the refinement runs on their unit-area versions.
    options : MatchOptions, optional

    Returns
    -------
    C : (k_N', k_M') array, the refined map in the given bases.
    T : (n_N,) int64 array, ``T: N -> M`` (with ``options.faithful``: the corner of largest weight of
        the vertex-to-point map, whose functional map ``C`` is; :func:`match` returns the map itself).
    """
    options = options if options is not None else MatchOptions()
    k_M, k_N = options.basis_sizes(with_descriptors=False)
    check_lb_basis(source_basis, k_M, "refine_fmap: source_basis")
    check_lb_basis(target_basis, k_N, "refine_fmap: target_basis")
    BM, BN = unit_area_basis(source_basis), unit_area_basis(target_basis)
    C = check_fmap(C, BM, BN) / _to_original(1.0, source_basis, target_basis)
    C, T, _, _, _ = refine_candidates({"fit": C}, BM, BN, options)
    if T is None:
        T = fmap_to_p2p(C, BM, BN, conversion=options.conversion)
    return _to_original(C, source_basis, target_basis), T


def match(
    source: Mesh,
    target: Mesh,
    *,
    options: MatchOptions | None = None,
    landmarks=None,
    descriptors=None,
    source_basis: LBBasis | None = None,
    target_basis: LBBasis | None = None,
    log=None,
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
        descriptors are added to the spectral ones, every functional map the refinement fits keeps the
        pairs (:func:`~shapediffs.matching.landmarks.fit_with_landmarks`), and the returned ``p2p`` maps
        each pair exactly (``p2p[landmarks[:, 1]] == landmarks[:, 0]``).
    descriptors : pair of (n_M, d) and (n_N, d) arrays, optional
        One's own corresponding per-vertex features, used instead of the spectral
        descriptors (landmark descriptors are still added when ``landmarks`` is given).
    source_basis, target_basis : LBBasis, optional
        Bases to reuse (e.g. the ones a collection computes anyway); they must
        belong to ``source`` / ``target`` and have at least
        :meth:`MatchOptions.basis_sizes` functions.
    log : callable, optional
        Called as ``log(stage)`` with the stage's name when each stage starts.

    Returns
    -------
    MatchResult
    """
    options, lm, features = _check_inputs(source, target, options, landmarks, descriptors)
    sizes = options.basis_sizes(with_descriptors=features is None or lm is not None)
    clock = _Clock(log)

    clock.start("bases")
    BM0, BN0 = _bases((source, target), (source_basis, target_basis), sizes)
    BM, BN = unit_area_basis(BM0), unit_area_basis(BN0)
    clock.stop("bases")

    clock.start("descriptors")
    (D_M, D_N), kernels = _descriptor_pair(BM, BN, options, lm, features)
    clock.stop("descriptors")

    clock.start("fit")
    candidates = candidate_maps(BM, BN, (D_M, D_N), kernels, options)
    clock.stop("fit")

    clock.start("refine")
    C, T, soft, scores, chosen = refine_candidates(candidates, BM, BN, options, lm)
    clock.stop("refine")

    clock.start("convert")
    if T is None:
        T = fmap_to_p2p(C, BM, BN, conversion=options.conversion)
    T, soft = _honour(T, soft, lm)
    clock.stop("convert")
    return MatchResult(
        p2p=T,
        fmap=_to_original(C, BM0, BN0),
        source_basis=BM0,
        target_basis=BN0,
        seconds=clock.seconds,
        candidates=scores,
        chosen=chosen,
        soft=soft,
    )
