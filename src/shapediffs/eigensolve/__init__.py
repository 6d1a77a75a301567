"""Smallest eigenpairs of a mesh Laplacian pencil ``W phi = lam A phi``.

``W`` is a sparse symmetric positive semidefinite stiffness matrix (e.g. the
cotangent stiffness, kernel = constants on each connected component), ``A`` a
sparse *diagonal* positive mass matrix.  :func:`eigs_laplacian` returns the
``k`` smallest pairs, ``A``-orthonormal, by one of the methods ``"auto"``,
``"krylov"`` (Chebyshev-filtered block Krylov, with an inertia certificate
that no eigenvalue is missed), ``"eigsh"`` (ARPACK shift-invert on a
cholespy factor) or ``"dense"``.

The methods, the residual definition and the completeness guarantee are
described in docs/eigensolver.md.

Submodules: :mod:`.pencil` (the symmetric form, Ritz steps), :mod:`.factor`
(sparse Cholesky / ``LDL^T`` and inertia), :mod:`.certificate`,
:mod:`.krylov`, :mod:`.solve` (the entry point).
"""

from .result import EigenResult, EigensolveError
from .solve import eigs_laplacian

__all__ = ["EigenResult", "eigs_laplacian", "EigensolveError"]
