"""Map estimation: descriptors, functional-map energies and solvers, refinement, evaluation.

A layer between the bases/maps and the shape differences (see MATCHING_API.md and
``docs/conventions.md``): source ``M``, target ``N``; point-to-point maps ``T: N -> M``
are ``(n_N,)`` int64; functional maps ``F: L2(M) -> L2(N)`` are ``(k_N, k_M)``.
"""

from .candidates import reversed_area, self_symmetry, spectral_residual
from .convert import fmap_to_p2p, p2p_to_fmap
from .descriptors import hks, l2_normalize, wks
from .discrete import DiscreteWeights, discrete_zoomout
from .energy import FmapEnergy
from .evaluate import MapEvaluation, cumulative_curve, error_summary, evaluate_vts, geodesic_errors, vts_pairs
from .fit import FitOptions, fit_fmap, fit_fmaps, fmap_energy
from .landmarks import check_landmarks, read_landmarks
from .pipeline import MatchOptions, MatchResult, match, refine_fmap, unit_area_basis
from .refine import icp, zoomout

__all__ = [
    "DiscreteWeights",
    "FitOptions",
    "FmapEnergy",
    "MapEvaluation",
    "MatchOptions",
    "MatchResult",
    "check_landmarks",
    "cumulative_curve",
    "discrete_zoomout",
    "error_summary",
    "evaluate_vts",
    "fit_fmap",
    "fit_fmaps",
    "fmap_energy",
    "fmap_to_p2p",
    "geodesic_errors",
    "hks",
    "icp",
    "l2_normalize",
    "match",
    "p2p_to_fmap",
    "read_landmarks",
    "refine_fmap",
    "reversed_area",
    "self_symmetry",
    "spectral_residual",
    "unit_area_basis",
    "vts_pairs",
    "wks",
    "zoomout",
]
