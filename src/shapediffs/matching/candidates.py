"""Several initial maps for one pair, and the energy that picks one without ground truth.

The fitted functional map can land in the wrong basin: a left/right flip, or a
partial symmetry such as two legs matched to each other. :func:`match
<shapediffs.matching.pipeline.match>` therefore refines a few candidate
initial maps ``C: L2(M) -> L2(N)`` (``(k_N, k_M)``) part of the way, each by
the first stage of every refinement of ``MatchOptions`` (Discrete
Optimization, ZoomOut), and refines to the end the map that covers the most of
the source (:func:`~shapediffs.matching.quality.coverage`) among those whose
:func:`reversed_area` is below one half. :func:`spectral_residual` (the energy
ZoomOut decreases) is reported with them.

* :func:`self_symmetry`: the orientation-reversing self-map ``S: L2(M) -> L2(M)``
  of the source (its intrinsic left/right symmetry), fitted from the source's
  own descriptors; ``C S`` is the mirror image of a candidate ``C``.
* :func:`reversed_area`: the fraction of the target's area whose triangles
  ``T`` maps with reversed orientation (the image triangle's normal against
  the source's vertex normal). A map that preserves orientation scores 0, its
  mirror image about 1, and a map that swaps two symmetric limbs scores the
  area of those limbs: a swapped limb is matched to its mirror image. Intrinsic
  energies (Laplacian commutativity, bijectivity, metric distortion) cannot
  tell a map from its mirror image on a symmetric shape; this can. Each
  mesh's faces are taken in its :func:`orientation`, so a mesh whose faces
  all point inward (a scan exported with flipped normals) is matched as if
  they pointed outward.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from ..bases import LBBasis
from ..mesh import Mesh
from .fit import FitOptions, fit_fmap

__all__ = ["ORIENTED_VOLUME", "orientation", "reversed_area", "self_symmetry", "spectral_residual"]

#: ``|signed volume| / area^(3/2)`` from which a mesh's orientation is known (:func:`orientation`): a sphere
#: has 0.094, the closed meshes of the shared data sets 0.024-0.054, an open patch about 0.
ORIENTED_VOLUME = 0.01


def orientation(mesh: Mesh) -> int:
    """``+1`` when ``mesh``'s faces point outward (positive signed volume about the centroid), ``-1`` when
    they all point inward; ``+1`` when the volume is too small to tell (below :data:`ORIENTED_VOLUME` times
    ``area^(3/2)``: an open patch)."""
    x = mesh.vertices - mesh.vertices.mean(axis=0)
    p, q, r = (x[mesh.faces[:, c]] for c in range(3))
    volume = float(np.einsum("ij,ij->i", p, np.cross(q, r)).sum()) / 6
    return -1 if volume < -ORIENTED_VOLUME * float(mesh.face_areas.sum()) ** 1.5 else 1


def reversed_area(source: Mesh, target: Mesh, T) -> float:
    """Fraction of ``target``'s area whose triangles ``T: target -> source`` maps with reversed orientation.

    For each face ``(a, b, c)`` of the target, the image triangle ``(x_T[a], x_T[b], x_T[c])`` on the
    source is reversed when its normal points against the source's vertex normal at ``T[a]``, each mesh's
    faces taken in its :func:`orientation` (outward). Faces whose image is degenerate (two corners on one
    vertex) are left out of both sums.

    Parameters
    ----------
    source : Mesh
        ``M`` (``T`` takes values in its vertices).
    target : Mesh
        ``N``.
    T : (n_N,) int array
        The point-to-point map.

    Returns
    -------
    float in [0, 1]; 0 when no face has a non-degenerate image.
    """
    T = np.asarray(T)
    x = source.vertices
    images = T[target.faces]  # (f, 3) vertices of M
    p, q, r = x[images[:, 0]], x[images[:, 1]], x[images[:, 2]]
    sign = np.einsum("ij,ij->i", np.cross(q - p, r - p), source.vertex_normals[images[:, 0]])
    sign *= orientation(source) * orientation(target)
    area = target.face_areas
    counted = area[sign != 0].sum()
    return float(area[sign < 0].sum() / counted) if counted > 0 else 0.0


def self_symmetry(basis: LBBasis, descr, options: FitOptions) -> np.ndarray:
    """``(k, k)`` orientation-reversing self-map ``S: L2(M) -> L2(M)`` (``k = options.k_source``).

    The functional map of ``M`` to itself fitted with the descriptors ``descr`` ``(n_M, d)`` on both sides
    and the orientation term set to favour reversing maps (``FitOptions(orientation="reversing")``): the
    identity is what the other terms favour, the orientation term excludes it, and the minimiser is the
    shape's intrinsic mirror symmetry where it has one.
    """
    k = options.k_source
    sym = replace(options, k_target=k, orientation="reversing", w_orient=max(options.w_orient, 1.0))
    return fit_fmap(basis, basis, descr, descr, sym)


def spectral_residual(C, T, source_basis: LBBasis, target_basis: LBBasis) -> float:
    """``sum_i a_i ||Phi_N[i] - C Phi_M[T[i]]||^2``: how far ``T`` and ``C`` are from transporting the bases.

    The energy ZoomOut decreases (its pointwise step minimises it over ``T``, its spectral step over ``C``),
    weighted by the target's vertex areas ``a``; with unit-area bases it does not depend on the meshes' scale.

    Parameters
    ----------
    C : (k_N, k_M) array
        ``C: L2(M) -> L2(N)``.
    T : (n_N,) int array
        ``T: N -> M``.
    source_basis, target_basis : LBBasis
        Bases of ``M`` and ``N`` with at least ``k_M`` / ``k_N`` functions.
    """
    k_n, k_m = C.shape
    diff = target_basis.eigenvectors[:, :k_n] - source_basis.eigenvectors[np.asarray(T), :k_m] @ C.T
    return float(np.einsum("i,ij,ij->", target_basis.operators.mass_diagonal, diff, diff))
