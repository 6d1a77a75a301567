"""Map estimation: descriptors, functional-map energies and solvers, refinement, evaluation.

A layer between the bases/maps and the shape differences (see MATCHING_API.md and
``docs/conventions.md``): source ``M``, target ``N``; point-to-point maps ``T: N -> M``
are ``(n_N,)`` int64; functional maps ``F: L2(M) -> L2(N)`` are ``(k_N, k_M)``.
"""

from .descriptors import hks, l2_normalize, wks
from .energy import FmapEnergy
from .fit import FitOptions, fit_fmap, fmap_energy
from .landmarks import check_landmarks, read_landmarks

__all__ = [
    "FitOptions",
    "FmapEnergy",
    "check_landmarks",
    "fit_fmap",
    "fmap_energy",
    "hks",
    "l2_normalize",
    "read_landmarks",
    "wks",
]
