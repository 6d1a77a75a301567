"""shapediffs: map-based shape difference operators.

Implements Rustamov, Ovsjanikov, Azencot, Ben-Chen, Chazal and Guibas,
"Map-Based Exploration of Intrinsic Shape Differences and Variability",
SIGGRAPH 2013.  See ``docs/conventions.md`` for map directions and shapes.
"""

from ._version import __version__
from .analysis.shape_space import DifferencePCA, variability
from .bases import Basis, HatBasis, LBBasis, hat_basis, lb_basis
from .collection import DifferenceOptions, compute_differences
from .datasets import sphere_bumps
from .difference_sets import DifferenceSet, PairwiseDifferences, pairwise_differences
from .differences import (
    ShapeDifference,
    area_difference,
    area_distortion,
    commutation_residual,
    compose,
    conformal_difference,
    inverse,
    localize,
    relative_difference,
    shape_difference,
    shape_differences,
    transport,
)
from .maps import FunctionalMap
from .matching import MatchOptions, MatchResult, match
from .mesh import Mesh, MeshError, MeshWarning, load_mesh, save_mesh
from .opening import OpenedCollection, open_collection
from .operators import Operators, laplacian_operators, massmatrix, robust_operators, stiffness_matrix
from .parallel import ComputeReport, compute_store

__all__ = [
    "__version__",
    "Mesh",
    "MeshError",
    "MeshWarning",
    "load_mesh",
    "save_mesh",
    "Operators",
    "stiffness_matrix",
    "massmatrix",
    "robust_operators",
    "laplacian_operators",
    "Basis",
    "HatBasis",
    "LBBasis",
    "hat_basis",
    "lb_basis",
    "FunctionalMap",
    "MatchOptions",
    "MatchResult",
    "match",
    "ShapeDifference",
    "shape_difference",
    "shape_differences",
    "area_difference",
    "conformal_difference",
    "inverse",
    "compose",
    "transport",
    "commutation_residual",
    "relative_difference",
    "localize",
    "area_distortion",
    "DifferenceSet",
    "PairwiseDifferences",
    "pairwise_differences",
    "DifferenceOptions",
    "compute_differences",
    "compute_store",
    "ComputeReport",
    "open_collection",
    "OpenedCollection",
    "DifferencePCA",
    "variability",
    "sphere_bumps",
]
