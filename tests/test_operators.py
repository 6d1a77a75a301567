"""Operators: agreement with libigl (the oracle) and the robust fallback."""

import igl  # noqa: E402  (the oracle: part of the test extra)
import numpy as np
import pytest
import scipy.sparse.linalg as spla
from conftest import SHARED_DATA  # noqa: E402

from shapediffs.mesh import Mesh, load_mesh
from shapediffs.operators import laplacian_operators, massmatrix, robust_operators, stiffness_matrix


def _generated_meshes():
    """Meshes made here, so that the oracle always runs: a bumpy sphere, a noisy
    icosphere (obtuse triangles: the Voronoi mass's special case) and an open
    patch (boundary edges)."""
    import trimesh

    from shapediffs.datasets import sphere_bumps

    rng = np.random.default_rng(3)
    ico = trimesh.creation.icosphere(subdivisions=3)
    noisy = np.asarray(ico.vertices) + 0.02 * rng.standard_normal(ico.vertices.shape)
    x, y = np.meshgrid(np.linspace(0, 1, 12), np.linspace(0, 1, 9))
    grid = np.c_[x.ravel(), y.ravel(), 0.1 * np.sin(3 * x.ravel()) * y.ravel()]
    grid[:, :2] += 0.01 * rng.standard_normal((grid.shape[0], 2))
    i = np.arange(11)[None, :] + 12 * np.arange(8)[:, None]
    quads = i.ravel()
    faces = np.r_[np.c_[quads, quads + 1, quads + 12], np.c_[quads + 1, quads + 13, quads + 12]]
    return [sphere_bumps(2, subdivisions=3).meshes[1], Mesh(noisy, ico.faces, "noisy"), Mesh(grid, faces, "patch")]


def _real_meshes():
    """The FAUST and bunny meshes when ../shared/data is there (an addition, never a skip)."""
    faust, bunny = SHARED_DATA / "FAUST_r5k_BCICP", SHARED_DATA / "stanford_bunny"
    paths = [faust / "tr_reg_000.off", faust / "tr_reg_057.off", bunny / "bunny_small_libigl-tests-data.off"]
    return [load_mesh(p, validate=False) for p in paths if p.is_file()]


@pytest.fixture(scope="module")
def real_meshes():
    return _generated_meshes() + _real_meshes()


def test_stiffness_matrix_matches_libigl(real_meshes):
    for mesh in real_meshes:
        V, F = mesh.vertices, mesh.faces
        W = stiffness_matrix(V, F)
        ref = -igl.cotmatrix(V, F)
        diff = abs(W - ref).max()
        assert diff <= 1e-10 * abs(ref).max(), (mesh.name, diff)
        # symmetric, rows sum to zero
        assert abs(W - W.T).max() < 1e-12
        assert np.abs(np.asarray(W.sum(axis=1))).max() < 1e-10


@pytest.mark.parametrize(
    "kind,igl_kind", [("voronoi", "MASSMATRIX_TYPE_VORONOI"), ("barycentric", "MASSMATRIX_TYPE_BARYCENTRIC")]
)
def test_massmatrix_matches_libigl(real_meshes, kind, igl_kind):
    for mesh in real_meshes:
        V, F = mesh.vertices, mesh.faces
        A = massmatrix(V, F, mass=kind).diagonal()
        ref = igl.massmatrix(V, F, getattr(igl, igl_kind)).diagonal()
        assert np.abs(A - ref).max() <= 1e-10 * ref.max(), (mesh.name, kind)
        assert A.sum() == pytest.approx(mesh.area, rel=1e-12)


def _fin_mesh():
    """Two spheres glued at one vertex (a non-manifold vertex), a fin (a third
    face on one edge) and a zero-area sliver face."""
    import trimesh

    ico = trimesh.creation.icosphere(subdivisions=2)
    v, f = np.asarray(ico.vertices, dtype=float), np.asarray(ico.faces)
    n = len(v)
    # second sphere touching the first at vertex 0: reuse index 0 for its vertex 0
    v2 = -v + 2 * v[0]  # point reflection about v[0]: vertex 0 maps onto v[0]
    remap = np.arange(n) + n - 1
    remap[0] = 0
    keep = np.arange(1, n)
    V = np.vstack([v, v2[keep]])
    F = np.vstack([f, remap[f][:, ::-1]])
    a, b = f[5, 0], f[5, 1]
    fin = (V[a] + V[b]) / 2 + 0.5 * (V[a] + V[b])
    V = np.vstack([V, fin[None]])
    F = np.vstack([F, [[a, b, len(V) - 1]]])
    p, q = f[40, 0], f[40, 1]
    V = np.vstack([V, [(V[p] + V[q]) / 2]])
    F = np.vstack([F, [[p, q, len(V) - 1]]])
    return Mesh(V, F, name="fin", validate=False)


def test_robust_operator_chosen_and_valid_on_bad_mesh():
    mesh = _fin_mesh()
    ops = laplacian_operators(mesh, laplacian="auto")
    assert ops.laplacian == "robust"
    assert any("non-manifold" in r for r in ops.reasons)
    assert any("zero-area" in r for r in ops.reasons)
    lam = spla.eigsh(ops.stiffness, k=4, M=ops.mass, sigma=-1e-6, which="LM")[0]
    # the glued mesh is connected: exactly one zero eigenvalue, positive rest
    assert abs(lam[0]) < 1e-8
    assert lam[1] > 1e-6
    assert np.isfinite(ops.stiffness.data).all() and (ops.mass.diagonal() > 0).all()


def test_plain_cotangent_rejected_on_degenerate_mesh():
    mesh = _fin_mesh()
    with pytest.raises(ValueError, match="robust"):
        laplacian_operators(mesh, laplacian="cotan")


def test_auto_uses_cotan_on_good_mesh(real_meshes):
    ops = laplacian_operators(real_meshes[0])
    assert ops.laplacian == "cotan" and ops.reasons == ()


def test_robust_close_to_cotan_on_good_mesh(real_meshes):
    mesh = real_meshes[0]
    W, A = robust_operators(mesh.vertices, mesh.faces)
    ops = laplacian_operators(mesh, laplacian="cotan")
    lam_r = spla.eigsh(W, k=6, M=A, sigma=-1e-6)[0]
    lam_c = spla.eigsh(ops.stiffness, k=6, M=ops.mass, sigma=-1e-6)[0]
    assert np.allclose(lam_r[1:], lam_c[1:], rtol=0.05)


def test_stiffness_from_a_cached_pattern_equals_assembly():
    """laplacian_operators scatters the weights into a sparsity pattern cached per
    triangulation; it must equal the plain COO assembly, and another triangulation
    (same sizes, other faces) must not reuse the pattern."""
    from shapediffs.datasets import sphere_bumps

    a, b = sphere_bumps(2, subdivisions=3).meshes[:2]  # one tessellation, two shapes
    for m in (a, b):
        W = laplacian_operators(m).stiffness
        ref = stiffness_matrix(m.vertices, m.faces)  # no key: COO -> CSR
        ref.sort_indices()
        assert W.has_sorted_indices
        np.testing.assert_array_equal(W.indptr, ref.indptr)
        np.testing.assert_array_equal(W.indices, ref.indices)
        np.testing.assert_allclose(W.data, ref.data, rtol=0, atol=1e-15 * abs(ref.data).max())
    f = a.faces.copy()
    f[[0, 1]] = f[[1, 0]]  # same triangles, other order: same pattern, other triplet order
    f[2] = f[2, [1, 2, 0]]  # and a rotated face
    c = Mesh(a.vertices, f)
    assert c.triangulation_key != a.triangulation_key
    np.testing.assert_allclose(
        laplacian_operators(c).stiffness.toarray(), laplacian_operators(a).stiffness.toarray(), rtol=0, atol=1e-14
    )


@pytest.mark.parametrize("scale", [1e-100, 1e100])
def test_operators_scale_like_the_mesh(scale):
    """W is scale invariant, A scales by s^2, at scales where squared cross products
    under- or overflow; the auto choice stays the cotangent operator."""
    from shapediffs.datasets import sphere_bumps
    from shapediffs.operators import laplacian_operators

    m = sphere_bumps(2, subdivisions=2).meshes[0]
    a = laplacian_operators(m)
    b = laplacian_operators(Mesh(m.vertices * scale, m.faces))
    assert b.laplacian == "cotan" and not b.reasons
    assert abs(b.stiffness - a.stiffness).max() <= 1e-12 * abs(a.stiffness).max()
    np.testing.assert_allclose(b.mass.diagonal(), a.mass.diagonal() * scale**2, rtol=1e-12)
