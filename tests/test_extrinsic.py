"""Extrinsic shape differences (shapediffs.extrinsic) and the reconstruction of a shape from its differences."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as sla
from scipy.spatial.transform import Rotation

from shapediffs import FunctionalMap, LBBasis, Mesh, hat_basis, lb_basis, shape_difference
from shapediffs.analysis.reconstruction import reconstruct
from shapediffs.extrinsic import (
    dense_distance_matrix,
    dense_extrinsic_matrix,
    distance_form,
    extrinsic_form,
)
from shapediffs.operators import laplacian_operators


def strip(nx: int = 24, ny: int = 6, bend: float = 0.0, name: str = "strip") -> Mesh:
    """A flat ``4 x 1`` grid; ``bend`` > 0 rolls it onto a cylinder of radius ``1 / bend`` (an isometry)."""
    u, v = np.meshgrid(np.linspace(0.0, 4.0, nx), np.linspace(0.0, 1.0, ny), indexing="ij")
    u, v = u.ravel(), v.ravel()
    if bend > 0:
        R = 1.0 / bend
        X = np.column_stack([R * np.sin(u / R), v, R * (1 - np.cos(u / R))])
    else:
        X = np.column_stack([u, v, np.zeros_like(u)])
    idx = np.arange(nx * ny).reshape(nx, ny)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel(), idx[:-1, 1:].ravel(), idx[1:, 1:].ravel()
    faces = np.concatenate([np.column_stack([a, b, d]), np.column_stack([a, d, c])])
    return Mesh(X, faces, name=name)


def full_basis(mesh: Mesh) -> LBBasis:
    """Every eigenpair (k = n), by a dense generalized eigen-solve."""
    ops = laplacian_operators(mesh, laplacian="cotan")
    lam, phi = sla.eigh(ops.stiffness.toarray(), ops.mass.toarray())
    phi[:, 0] = 1.0 / np.sqrt(ops.mass_diagonal.sum())
    return LBBasis(mesh, ops, lam, phi)


def identity_fmap(base, mesh):
    return FunctionalMap.from_p2p(np.arange(mesh.n_vertices), base, hat_basis(mesh, laplacian="cotan"))


def moved(mesh: Mesh, seed: int = 0) -> Mesh:
    Q = Rotation.random(random_state=seed).as_matrix()
    return Mesh(mesh.vertices @ Q.T + np.array([3.0, -1.0, 7.0]), mesh.faces, name=mesh.name + "-moved")


@pytest.fixture(scope="module")
def base():
    return lb_basis(strip(), 30, laplacian="cotan")


@pytest.mark.parametrize("kind, identity", [("extrinsic", None), ("distance", "modulo constants")])
def test_identity_map_gives_the_identity(base, kind, identity):
    E = shape_difference(identity_fmap(base, base.mesh), kind).dense
    expected = np.eye(base.size)
    if identity:
        expected[0, 0] = 0.0
    assert np.abs(E - expected).max() < 1e-9


@pytest.mark.parametrize("kind", ["extrinsic", "distance"])
def test_rigid_motion_of_the_member_changes_nothing(base, kind):
    N = strip(bend=0.6)
    E = shape_difference(identity_fmap(base, N), kind).dense
    E_moved = shape_difference(identity_fmap(base, moved(N)), kind).dense
    assert np.abs(E - E_moved).max() < 1e-9 * np.abs(E).max()


@pytest.mark.parametrize("kind", ["extrinsic", "distance"])
def test_isometric_bend_is_seen_by_the_extrinsic_kinds_only(base, kind):
    F = identity_fmap(base, strip(bend=0.6))
    k = base.size
    change = {}
    for what in ("area", "conformal", kind):
        ref = np.eye(k) if what in ("area", "extrinsic") else np.diag([0.0] + [1.0] * (k - 1))
        change[what] = np.linalg.norm(shape_difference(F, what).dense - ref)
    assert change["area"] < 0.01 and change["conformal"] < 0.05
    assert change[kind] > 10 * max(change["area"], change["conformal"]), change


def test_low_rank_forms_equal_the_dense_matrices(base):
    N = strip(bend=0.6)
    ops = laplacian_operators(N, laplacian="cotan")
    a, X = ops.mass_diagonal, N.vertices
    Phi = base.eigenvectors
    for low, dense in ((extrinsic_form, dense_extrinsic_matrix), (distance_form, dense_distance_matrix)):
        full = Phi.T @ dense(X, a) @ Phi
        assert np.abs(low(Phi, X, a) - full).max() < 1e-10 * np.abs(full).max(), low.__name__


def test_extrinsic_kinds_need_a_laplace_beltrami_base():
    M = strip()
    hat = hat_basis(M)
    F = FunctionalMap.from_p2p(np.arange(M.n_vertices), hat, hat)
    with pytest.raises(ValueError, match="Laplace-Beltrami basis on the base"):
        shape_difference(F, "extrinsic")


def test_uniform_scale_gives_s_squared(base):
    N = Mesh(2.0 * base.mesh.vertices, base.mesh.faces, name="scaled")
    E = shape_difference(identity_fmap(base, N), "extrinsic").dense
    assert np.abs(E - 4.0 * np.eye(base.size)).max() < 1e-9


def rigid_error(X, Y) -> float:
    """Largest vertex distance after the best rigid alignment of X onto Y (no scaling)."""
    mx, my = X.mean(0), Y.mean(0)
    U, _, Wt = np.linalg.svd((X - mx).T @ (Y - my))
    Q = U @ Wt
    if np.linalg.det(Q) < 0:
        raise AssertionError("the reconstruction is the mirror image")
    return float(np.linalg.norm((X - mx) @ Q + my - Y, axis=1).max())


def wavy(mesh: Mesh) -> Mesh:
    """A non-isometric smooth deformation of the bent strip, moved rigidly."""
    X = mesh.vertices.copy()
    X[:, 1] *= 1 + 0.3 * np.sin(X[:, 0])
    X[:, 2] += 0.2 * np.cos(2 * X[:, 1])
    return moved(Mesh(X, mesh.faces, name="wavy"), seed=3)


@pytest.mark.parametrize("member", ["bent", "wavy"])
def test_full_basis_recovers_the_member_to_round_off(member):
    M = strip(nx=12, ny=5, bend=0.3)  # not flat: a flat base cannot tell a bend from its mirror image
    B = full_basis(M)
    N = strip(nx=12, ny=5, bend=0.6) if member == "bent" else wavy(strip(nx=12, ny=5, bend=0.9))
    F = identity_fmap(B, N)
    rec = reconstruct(B, shape_difference(F, "area"), shape_difference(F, "extrinsic"))
    assert rec.rank_defect < 1e-10
    assert rigid_error(rec.mesh.vertices, N.vertices) < 1e-8
    assert np.array_equal(rec.mesh.faces, M.faces)
