"""Warm starts of :func:`shapediffs.eigensolve.eigs_laplacian` on a real one-tessellation collection
(horse poses): accepted only with a certificate, else a cold solve; either way the eigenpairs are
the cold solve's (ARPACK oracle) to the solver's tolerance."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import shared_data

threadpoolctl = pytest.importorskip("threadpoolctl")

from shapediffs import laplacian_operators, load_mesh  # noqa: E402
from shapediffs.eigensolve import eigs_laplacian  # noqa: E402
from shapediffs.mesh import Mesh  # noqa: E402

K = 24


@pytest.fixture(scope="module")
def horses():
    folder = shared_data("horse_poses")
    with threadpoolctl.threadpool_limits(1):
        meshes = [load_mesh(folder / f"{i}.obj") for i in (1, 2)]
        ops = [laplacian_operators(m) for m in meshes]
        wide = eigs_laplacian(ops[0].stiffness, ops[0].mass, K + 12, solver="eigsh")
        yield meshes, ops, wide


def _assert_same_eigenpairs(res, ref, d):
    """Eigenvalues to 1e-8 relative; the A-orthogonal projection of each eigenvector of ``res`` on the
    span of ``ref``'s eigenvectors of the same cluster leaves a residual below 1e-6."""
    lam, lr = res.eigenvalues, ref.eigenvalues
    assert lam.shape == lr.shape
    scale = abs(lr[-1])
    assert np.max(np.abs(lam - lr) / np.maximum(np.abs(lr), 1e-3 * scale)) < 1e-8
    X, Xr = res.eigenvectors, ref.eigenvectors
    gap = np.flatnonzero(np.diff(lr) > 1e-4 * scale)  # cluster ends (last cluster may be cut by k)
    start = 0
    for end in gap + 1:
        C = Xr[:, start:end].T @ (d[:, None] * X[:, start:end])
        R = X[:, start:end] - Xr[:, start:end] @ C
        assert np.sqrt(np.max(np.einsum("ij,ij->j", R, d[:, None] * R))) < 1e-6, (start, end)
        start = end


@pytest.mark.slow
def test_warm_start_from_another_pose_is_rejected_and_solved_cold(horses):
    # a different pose of the same tessellation: the base's eigenvectors are far from the member's
    # (Rayleigh-Ritz residual of order 1), so the certificate fails and the cold solver runs
    meshes, ops, wide = horses
    W, A = ops[1].stiffness, ops[1].mass
    with threadpoolctl.threadpool_limits(1):
        ref = eigs_laplacian(W, A, K, solver="eigsh")
        res = eigs_laplacian(W, A, K, solver="krylov", warm_start=wide.eigenvectors)
    assert "cold solve" in res.solver
    assert "rejected" in res.info["warm"]["outcome"]
    assert res.info["warm"]["rr_residual"] > 1e-3
    assert res.info["certified"]
    _assert_same_eigenpairs(res, ref, ops[1].mass_diagonal)


@pytest.mark.slow
def test_warm_start_spanning_the_answer_is_accepted_without_solves(horses):
    # the base scaled by 1.7: cotangent weights are scale invariant and the mass scales by 1.7^2, so
    # the base's eigenvectors span the scaled shape's: accepted after Rayleigh-Ritz, certified
    meshes, _, wide = horses
    scaled = Mesh(1.7 * meshes[0].vertices, meshes[0].faces, name="scaled")
    o = laplacian_operators(scaled)
    with threadpoolctl.threadpool_limits(1):
        ref = eigs_laplacian(o.stiffness, o.mass, K, solver="eigsh")
        res = eigs_laplacian(o.stiffness, o.mass, K, solver="krylov", warm_start=wide.eigenvectors)
    assert res.solver == "krylov(warm: Rayleigh-Ritz)"
    assert res.info["n_solves"] == 0 and res.info["certified"]
    _assert_same_eigenpairs(res, ref, o.mass_diagonal)
    np.testing.assert_allclose(res.eigenvalues[1:], wide.eigenvalues[1:K] / 1.7**2, rtol=1e-8)


@pytest.mark.slow
def test_warm_start_from_a_different_mesh_size_is_refused(horses):
    meshes, ops, wide = horses
    with pytest.raises(ValueError, match="warm_start must have shape"):
        eigs_laplacian(ops[1].stiffness, ops[1].mass, K, solver="krylov", warm_start=wide.eigenvectors[:-1])
