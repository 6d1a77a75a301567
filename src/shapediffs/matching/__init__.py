"""Map estimation: descriptors, functional-map energies and solvers, refinement, evaluation.

A layer between the bases/maps and the shape differences (see MATCHING_API.md and
``docs/conventions.md``): source ``M``, target ``N``; point-to-point maps ``T: N -> M``
are ``(n_N,)`` int64; functional maps ``F: L2(M) -> L2(N)`` are ``(k_N, k_M)``.
"""

from .descriptors import hks, l2_normalize, wks
from .energy import FmapEnergy
from .evaluate import MapEvaluation, cumulative_curve, error_summary, evaluate_vts, geodesic_errors, vts_pairs
from .fit import FitOptions, fit_fmap, fmap_energy
from .landmarks import check_landmarks, read_landmarks

__all__ = [
    "FitOptions",
    "FmapEnergy",
    "MapEvaluation",
    "check_landmarks",
    "cumulative_curve",
    "error_summary",
    "evaluate_vts",
    "fit_fmap",
    "fmap_energy",
    "geodesic_errors",
    "hks",
    "l2_normalize",
    "read_landmarks",
    "vts_pairs",
    "wks",
]
