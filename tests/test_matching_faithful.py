"""The faithful last refinement (matching/faithful.py) and vertex-to-point maps (matching/surface.py)."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

from shapediffs.bases import lb_basis
from shapediffs.datasets import icosphere
from shapediffs.differences import shape_differences
from shapediffs.maps import FunctionalMap
from shapediffs.matching.faithful import FaithfulOptions, smooth_map
from shapediffs.matching.pipeline import MatchOptions, match, unit_area_basis
from shapediffs.matching.surface import closest_on_triangles, project_onto_surface
from shapediffs.mesh import Mesh, load_mesh
from shapediffs.operators import laplacian_operators


def _brute_closest(p, a, b, c, n=121):
    g = np.linspace(0, 1, n)
    u, v = np.meshgrid(g, g)
    keep = u + v <= 1
    u, v = u[keep][:, None, None], v[keep][:, None, None]
    q = (1 - u - v) * a + u * b + v * c
    return ((q - p) ** 2).sum(-1).min(0)


@pytest.mark.parametrize("d", [2, 3, 7])
def test_closest_on_triangles_matches_a_dense_search(d):
    rng = np.random.default_rng(d)
    p, a, b, c = (rng.normal(size=(400, d)) for _ in range(4))
    bary, d2 = closest_on_triangles(p, a, b, c)
    assert np.all(bary >= 0) and np.allclose(bary.sum(1), 1)
    q = bary[:, :1] * a + bary[:, 1:2] * b + bary[:, 2:] * c
    assert np.allclose(((p - q) ** 2).sum(1), d2)
    assert np.all(d2 <= _brute_closest(p, a, b, c) + 1e-12)  # never farther than any grid point of the triangle


def test_project_onto_surface_recovers_points_of_the_surface():
    V, F = icosphere(3)
    rng = np.random.default_rng(0)
    faces = rng.integers(0, F.shape[0], 300)
    w = rng.dirichlet(np.ones(3), 300)
    points = np.einsum("qc,qcd->qd", w, V[F[faces]])
    for neighbours in (1, 8):
        P = project_onto_surface(points, V, F, neighbours=neighbours)
        assert P.shape == (300, V.shape[0]) and np.allclose(np.asarray(P.sum(1)).ravel(), 1)
        assert np.diff(P.indptr).max() <= 3
        assert np.abs(P @ V - points).max() < 1e-9


def test_smooth_map_keeps_a_true_map_and_removes_tears():
    V, F = icosphere(3)
    M = Mesh(V * [1.0, 1.3, 0.8], F, name="M")
    W = M.vertices.copy()
    W[:, 0] *= 1 + 0.4 * np.clip(W[:, 1], 0, None)  # N: M stretched (area x up to 1.5), true map the identity
    N = Mesh(W, F, name="N")
    ops = laplacian_operators(N)
    identity = np.arange(N.n_vertices)
    smoothed = smooth_map(identity, M, ops, 1e-4)
    scale = np.sqrt(laplacian_operators(M).mass_diagonal.sum())
    assert np.abs(smoothed @ M.vertices - M.vertices).max() < 0.02 * scale
    BM, BN = lb_basis(M, 30), lb_basis(N, 90)

    def svs(corr):
        V, R = shape_differences(FunctionalMap.from_correspondence(corr, BM, BN))
        return [np.linalg.svd(D.dense, compute_uv=False) for D in (V, R)]

    for true, est in zip(svs(identity), svs(smoothed), strict=True):  # the true map's differences are kept
        assert np.linalg.norm(est - true) < 0.03 * np.linalg.norm(true - 1)
    torn = identity.copy()
    rng = np.random.default_rng(1)
    bad = rng.choice(N.n_vertices, 20, replace=False)
    torn[bad] = rng.integers(0, M.n_vertices, 20)  # 20 vertices sent anywhere
    err = lambda P: np.linalg.norm(P @ M.vertices - M.vertices, axis=1)  # noqa: E731
    onehot = sp.csr_matrix((np.ones(torn.size), (np.arange(torn.size), torn)), shape=(torn.size, torn.size))
    assert err(smooth_map(torn, M, ops, 1e-3)).max() < 0.5 * err(onehot).max()


def test_faithful_options_are_checked():
    with pytest.raises(ValueError, match="FaithfulOptions.k"):
        FaithfulOptions(k=1)
    with pytest.raises(ValueError, match="smoothing"):
        FaithfulOptions(smoothing=-1.0)
    with pytest.raises(TypeError, match="MatchOptions.faithful"):
        MatchOptions(faithful={"k": 128})
    assert MatchOptions(faithful=FaithfulOptions(k=140)).basis_sizes() == (140, 140)


def _shuffled(mesh, seed):
    perm = np.random.default_rng(seed).permutation(mesh.n_vertices)  # new vertex i is old vertex perm[i]
    inv = np.empty_like(perm)
    inv[perm] = np.arange(perm.size)
    return Mesh(mesh.vertices[perm], inv[mesh.faces], name=mesh.name + "-shuffled"), perm


def test_match_with_faithful_returns_a_vertex_to_point_map():
    V, F = icosphere(3)
    M = Mesh(V * [1.0, 1.4, 0.7], F, name="M")
    W = V * [1.0, 1.4, 0.7]
    W[:, 0] *= 1 + 0.3 * (W[:, 1] > 0) * W[:, 1]  # a non-isometric, asymmetric stretch
    N, _ = _shuffled(Mesh(W, F, name="N"), 0)
    o = MatchOptions(k_final=60, k_discrete=40, descriptor_k=60, faithful=FaithfulOptions(k=64))
    res = match(M, N, options=o)
    P = res.soft
    assert sp.issparse(P) and P.shape == (N.n_vertices, M.n_vertices)
    assert np.allclose(np.asarray(P.sum(1)).ravel(), 1) and np.diff(P.indptr).max() <= 3
    assert np.array_equal(res.p2p, np.asarray(P.argmax(axis=1)).ravel())
    assert res.fmap.shape == (64, 64)
    assert match(M, N, options=MatchOptions(k_final=60, k_discrete=40, descriptor_k=60)).soft is None


def test_faithful_match_is_scale_free_and_honours_landmarks():
    """The vertex-to-point map does not change when the base is centred and scaled to unit area (the
    pipeline's own unit-area basis passed as the base's), the functional map changes by the bases' scale,
    and landmark pairs are imposed on both ``soft`` and ``p2p``."""
    V, F = icosphere(3)
    x, y, z = V.T
    r = 1 + 0.25 * np.sin(2 * x + 0.5) * np.cos(1.5 * y - 0.3) + 0.15 * np.sin(3 * z + 1.1 * x)
    blob = V * r[:, None] * [1.3, 1.0, 0.8]  # no symmetry, so that the estimate is unique
    M = Mesh(3.0 * blob + [5.0, -2.0, 1.0], F, name="M")
    bulge = 1 + 0.3 * np.exp(-8 * ((x - 0.6) ** 2 + (y - 0.5) ** 2 + (z - 0.6) ** 2))
    N, perm = _shuffled(Mesh(blob * bulge[:, None], F, name="N"), 2)
    o = MatchOptions(k_final=60, k_discrete=40, descriptor_k=60, faithful=FaithfulOptions(k=64))
    BM = lb_basis(M, 64)
    BU = unit_area_basis(BM)
    lm = np.stack([perm[:3], np.arange(3)], axis=1)  # true pairs: vertex i of N is vertex perm[i] of M
    one = match(M, N, options=o, source_basis=BM, landmarks=lm)
    unit = match(BU.mesh, N, options=o, source_basis=BU, landmarks=lm)
    assert abs(one.soft - unit.soft).max() < 1e-9
    area = BM.operators.mass_diagonal.sum()
    np.testing.assert_allclose(unit.fmap, one.fmap * np.sqrt(area), atol=1e-6 * np.abs(unit.fmap).max())
    for res in (one, unit):
        np.testing.assert_array_equal(res.p2p[lm[:, 1]], lm[:, 0])
        np.testing.assert_array_equal(res.soft[lm[:, 1]].toarray(), np.eye(M.n_vertices)[lm[:, 0]])
        assert np.array_equal(res.p2p, np.asarray(res.soft.argmax(axis=1)).ravel())


@pytest.mark.slow
def test_faithful_area_difference_is_closer_to_the_true_one(shared_data):
    """A FAUST pose and a copy of it with its upper body inflated (area x up to 1.7), shuffled: the
    faithful refinement's area difference has singular values closer to the true map's than the default."""
    M = load_mesh(shared_data("FAUST_r5k_BCICP") / "tr_reg_000.off")
    X = M.vertices
    h = (X[:, 1] - X[:, 1].min()) / np.ptp(X[:, 1])
    c = X.mean(0)
    Y = c + (X - c) * (1 + 0.3 * np.clip(2 * h - 0.8, 0, 1))[:, None]
    N, perm = _shuffled(Mesh(Y, M.faces, name="inflated"), 3)
    BM, BN = lb_basis(M, 128), lb_basis(N, 192)
    base = BM.truncate(40)

    def svs(corr):
        V, _ = shape_differences(FunctionalMap.from_correspondence(corr, base, BN))
        return np.linalg.svd(V.dense, compute_uv=False)

    true = svs(perm)
    assert true[0] > 1.4  # the inflation is there to be found
    errors = {}
    for name, o in (("default", MatchOptions()), ("faithful", MatchOptions(faithful=FaithfulOptions()))):
        res = match(M, N, options=o, source_basis=BM, target_basis=BN)
        est = svs(res.soft if res.soft is not None else res.p2p)
        errors[name] = np.linalg.norm(est - true) / np.linalg.norm(true - 1)
    assert errors["faithful"] < errors["default"], errors


def test_store_keeps_the_estimated_vertex_to_point_map(tmp_path):
    """With ``MatchOptions.faithful`` a member's estimated correspondence is its vertex-to-point map:
    stored (kind ``estimate``), read back by ``correspondence``, and the same as in memory."""
    from shapediffs import save_mesh
    from shapediffs.collection import compute_differences
    from shapediffs.matching.fit import FitOptions
    from shapediffs.parallel import compute_store
    from shapediffs.sources import load_source
    from shapediffs.store import open_store

    V, F = icosphere(3)
    x, y, z = V.T
    r = 1 + 0.25 * np.sin(2 * x + 0.5) * np.cos(1.5 * y - 0.3) + 0.15 * np.sin(3 * z + 1.1 * x)
    base = Mesh(V * r[:, None] * [1.3, 1.0, 0.8], F, name="a0")
    bulge = 1 + 0.3 * np.exp(-8 * ((x - 0.6) ** 2 + (y - 0.5) ** 2 + (z - 0.6) ** 2))
    member, _ = _shuffled(Mesh(base.vertices * bulge[:, None], F, name="a1"), 1)
    folder = tmp_path / "coll"
    folder.mkdir()
    save_mesh(base, folder / "a0.off")
    save_mesh(member, folder / "a1.off")
    small = MatchOptions(fit=FitOptions(k_source=20, k_target=20), descriptor_k=40, k_discrete=30, k_final=40)
    faithful = FaithfulOptions(k=44, step=2)
    compute_store(
        load_source(folder, maps="estimate"),
        tmp_path / "st",
        k=12,
        workers=1,
        progress=False,
        matching=small,
        faithful=faithful,
    )
    st = open_store(tmp_path / "st")
    P = st.correspondence("a1")
    assert sp.issparse(P) and P.shape == (member.n_vertices, base.n_vertices)
    src = load_source(folder)
    mem = compute_differences(
        [src.mesh(n) for n in src.names], correspondences="estimate", k=12, matching=small, faithful=faithful
    )
    assert abs(mem.maps["a1"] - P).max() < 1e-12
    np.testing.assert_allclose(mem.arrays("area"), st.differences().arrays("area"), atol=1e-12)


def test_pair_maps_through_the_base_take_soft_maps():
    """A one-hot sparse map composes through the base exactly as its index array does."""
    from shapediffs.pairwise import through_base_pair_map

    V, F = icosphere(2)
    rng = np.random.default_rng(4)
    maps = [rng.permutation(V.shape[0]) for _ in range(2)]
    onehot = [sp.csr_matrix((np.ones(T.size), (np.arange(T.size), T)), shape=(T.size, T.size)) for T in maps]
    dense = through_base_pair_map(V, lambda i: maps[i])
    soft = through_base_pair_map(V, lambda i: onehot[i])
    np.testing.assert_array_equal(dense(0, 1), soft(0, 1))
    np.testing.assert_array_equal(soft(0, 1), np.argsort(maps[0])[maps[1]])
