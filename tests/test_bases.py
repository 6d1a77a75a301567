"""Bases: Laplace-Beltrami eigenpairs (properties, signs, cache) and the hat basis."""

import numpy as np
import pytest

from shapediffs.bases import hat_basis, lb_basis, normalize_signs
from shapediffs.datasets import sphere_bumps


@pytest.fixture(scope="module")
def pair():
    c = sphere_bumps(3, subdivisions=3)
    return c.meshes[0], c.meshes[8]


def test_lb_basis_properties(pair):
    M = pair[0]
    B = lb_basis(M, 40)
    A = B.operators.mass
    W = B.operators.stiffness
    Phi, lam = B.eigenvectors, B.eigenvalues
    assert Phi.shape == (M.n_vertices, 40)
    assert np.allclose(Phi.T @ (A @ Phi), np.eye(40), atol=1e-9)  # A-orthonormal
    assert np.all(np.diff(lam) >= -1e-12) and lam[0] == 0.0  # ascending, exact zero mode
    resid = W @ Phi - (A @ Phi) * lam
    assert np.abs(resid).max() < 1e-7 * max(1.0, lam.max())
    # first eigenvector is the constant 1/sqrt(area)
    assert np.allclose(np.abs(Phi[:, 0]), 1 / np.sqrt(A.diagonal().sum()), rtol=1e-6)
    # inner products of the basis
    assert np.allclose(B.inner_product("area"), np.eye(40))
    assert np.allclose(np.diag(B.inner_product("conformal")), lam)
    with pytest.raises(ValueError, match="area"):
        B.inner_product("volume")


@pytest.mark.slow
def test_sign_normalisation_is_deterministic(pair):
    M = pair[0]
    B = lb_basis(M, 20)
    flipped = B.eigenvectors * np.where(np.arange(20) % 2, -1.0, 1.0)
    again = normalize_signs(flipped, B.operators.mass_diagonal)
    assert np.array_equal(again, normalize_signs(B.eigenvectors, B.operators.mass_diagonal))


@pytest.mark.slow
def test_eigenpair_cache(pair, tmp_path):
    M = pair[0]
    b1 = lb_basis(M, 25, cache_dir=tmp_path)
    files = list(tmp_path.glob("*.npz"))
    assert len(files) == 1 and M.content_hash[:32] in files[0].name
    b2 = lb_basis(M, 25, cache_dir=tmp_path)
    assert "cache" in b2.info and np.array_equal(b1.eigenvectors, b2.eigenvectors)
    # another k or another mesh is another entry
    lb_basis(M, 26, cache_dir=tmp_path)
    lb_basis(pair[1], 25, cache_dir=tmp_path)
    assert len(list(tmp_path.glob("*.npz"))) == 3
    # a truncated (corrupted) entry is recomputed, not read
    files[0].write_bytes(files[0].read_bytes()[:100])
    with pytest.warns(RuntimeWarning, match="recomputing"):
        b3 = lb_basis(M, 25, cache_dir=tmp_path)
    assert np.allclose(b3.eigenvectors, b1.eigenvectors, atol=1e-8)
    assert "cache" not in b3.info


def test_lb_basis_rejects_bad_k(pair):
    with pytest.raises(ValueError, match="k=0"):
        lb_basis(pair[0], 0)


def test_stiffness_pinv_matches_dense(pair):
    c = sphere_bumps(2, subdivisions=2)
    B = hat_basis(c.meshes[1])
    W = B.operators.stiffness.toarray()
    X = np.random.default_rng(0).normal(size=(W.shape[0], 3))
    assert np.allclose(B.solve_inner("conformal", X), np.linalg.pinv(W) @ X, atol=1e-9)
