"""Conversion and refinement of functional maps (shapediffs.matching.convert / refine / discrete)."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import shared_data

from shapediffs.bases import hat_basis, lb_basis
from shapediffs.matching.convert import fmap_to_p2p, p2p_to_fmap
from shapediffs.matching.discrete import DiscreteWeights, discrete_zoomout
from shapediffs.matching.refine import icp, nearest_in_rings, vertex_rings, zoomout, zoomout_sizes
from shapediffs.matching.sampling import farthest_point_samples
from shapediffs.mesh import Mesh, load_mesh


def permuted_copy(mesh: Mesh, seed: int = 0):
    """The mesh with its vertices shuffled (faces reindexed) and ``T: copy -> mesh``."""
    perm = np.random.default_rng(seed).permutation(mesh.n_vertices)  # new vertex i is old vertex perm[i]
    inv = np.empty_like(perm)
    inv[perm] = np.arange(perm.size)
    return Mesh(mesh.vertices[perm], inv[mesh.faces], name=f"{mesh.name}-perm"), perm


@pytest.fixture(scope="module")
def horses():
    """Two horse poses (identical tessellation), LB bases with 60 functions, ground truth identity."""
    folder = shared_data("horse_poses")
    M, N = load_mesh(folder / "1.obj"), load_mesh(folder / "3.obj")
    return lb_basis(M, 60), lb_basis(N, 60)


@pytest.fixture(scope="module")
def bunny():
    mesh = load_mesh(shared_data("stanford_bunny") / "bunny_small_libigl-tests-data.off")
    copy, perm = permuted_copy(mesh)
    return lb_basis(mesh, 40), lb_basis(copy, 40), perm


def noisy_truth(n: int, neighbours: np.ndarray, fraction: float, seed: int = 1) -> np.ndarray:
    """The identity map with ``fraction`` of the vertices sent to a random mesh neighbour."""
    rng = np.random.default_rng(seed)
    T = np.arange(n)
    pick = rng.random(n) < fraction
    T[pick] = neighbours[pick]
    return T


def edge_neighbour(mesh: Mesh) -> np.ndarray:
    nb = np.arange(mesh.n_vertices)
    nb[mesh.faces[:, 0]] = mesh.faces[:, 1]
    return nb


@pytest.mark.slow
def test_conversions_agree_on_the_identity(bunny):
    BM, BN, perm = bunny
    C = p2p_to_fmap(perm, BM, BN, 30, 30)  # the map of the true permutation
    assert np.allclose(C, np.eye(30), atol=1e-6)  # identical bases up to the permutation
    for conversion in ("nn", "adjoint", "bijective"):
        assert np.array_equal(fmap_to_p2p(C, BM, BN, conversion=conversion), perm), conversion


@pytest.mark.slow
def test_p2p_to_fmap_is_functional_map_from_p2p(horses):
    from shapediffs.maps import FunctionalMap

    BM, BN = horses
    T = noisy_truth(BM.n_vertices, edge_neighbour(BM.mesh), 0.3)
    C = p2p_to_fmap(T, BM, BN, 20, 25)
    full = FunctionalMap.from_p2p(T, BM, BN).matrix
    assert C.shape == (25, 20)
    assert np.allclose(C, full[:25, :20])


@pytest.mark.slow
def test_conversion_bad_input(horses):
    BM, BN = horses
    with pytest.raises(ValueError, match="unknown conversion"):
        fmap_to_p2p(np.eye(10), BM, BN, conversion="closest")
    with pytest.raises(ValueError, match="100 are needed"):
        fmap_to_p2p(np.eye(100), BM, BN)
    with pytest.raises(TypeError, match="LBBasis"):
        fmap_to_p2p(np.eye(10), hat_basis(BM.mesh), BN)
    with pytest.raises(ValueError, match="inverse map has shape"):
        fmap_to_p2p(np.eye(10), BM, BN, conversion="bijective", inverse=np.eye(9))


@pytest.mark.slow
def test_zoomout_reproduces_pyfmaps(horses):
    spectral = pytest.importorskip("pyFM.refine.zoomout")
    BM, BN = horses
    T0 = noisy_truth(BM.n_vertices, edge_neighbour(BM.mesh), 0.5)
    C0 = p2p_to_fmap(T0, BM, BN, 20, 20)
    C, T = zoomout(C0, BM, BN, 50, step=5)
    C_ref, T_ref = spectral.zoomout_refine(
        C0, BM.eigenvectors, BN.eigenvectors, nit=6, step=5, A2=BN.operators.mass, return_p2p=True
    )
    assert C.shape == C_ref.shape == (50, 50)
    assert np.mean(T == T_ref) > 0.999  # float32 search vs pyfmaps' float64: rare near-ties only
    assert np.abs(C - C_ref).max() < 1e-2


def test_zoomout_sizes():
    assert zoomout_sizes((30, 30), 110, 5)[-1] == (110, 110)
    assert len(zoomout_sizes((30, 30), 110, 5)) == 16
    assert zoomout_sizes((20, 10), (26, 12), 5) == [(25, 12), (26, 12)]
    with pytest.raises(ValueError, match="smaller than"):
        zoomout_sizes((30, 30), 20, 5)
    with pytest.raises(ValueError, match="step"):
        zoomout_sizes((30, 30), 40, 0)


@pytest.mark.slow
def test_zoomout_needs_enough_functions(horses):
    BM, BN = horses
    with pytest.raises(ValueError, match="80 are needed"):
        zoomout(np.eye(20), BM, BN, 80, step=5)
    with pytest.raises(ValueError, match="80 are needed"):
        discrete_zoomout(np.eye(20), BM, BN, 80, step=5)


@pytest.mark.slow
def test_icp_reproduces_pyfmaps(horses):
    pyfm_icp = pytest.importorskip("pyFM.refine.icp")
    BM, BN = horses
    T0 = noisy_truth(BM.n_vertices, edge_neighbour(BM.mesh), 0.5)
    C0 = p2p_to_fmap(T0, BM, BN, 20, 20)
    C, T = icp(C0, BM, BN, max_iter=5)
    C_ref, T_ref = pyfm_icp.icp_refine(
        C0, BM.eigenvectors[:, :20], BN.eigenvectors[:, :20], A2=BN.operators.mass, nit=5, return_p2p=True
    )
    assert np.allclose(C @ C.T, np.eye(20), atol=1e-10)
    assert np.mean(T == T_ref) > 0.999
    assert np.abs(C - C_ref).max() < 1e-2


@pytest.mark.slow
def test_refinements_recover_an_isometry(horses):
    """Horse poses share one tessellation (truth: the identity): from a perturbed 10x10 map of the truth both
    upsamplings end with a small geodesic error, well below the initial one."""
    from shapediffs.matching.evaluate import geodesic_errors

    BM, BN = horses
    rng = np.random.default_rng(0)
    C0 = p2p_to_fmap(np.arange(BN.n_vertices), BM, BN, 10, 10) + 0.03 * rng.normal(size=(10, 10))
    at = np.random.default_rng(2).choice(BN.n_vertices, 300, replace=False)

    def error(T):
        return geodesic_errors(BM.mesh, T, at, target_vertices=at).mean()

    e0 = error(fmap_to_p2p(C0, BM, BN))
    e_zo = error(zoomout(C0, BM, BN, 50, step=5)[1])
    e_zs = error(zoomout(C0, BM, BN, 50, step=5, samples=800)[1])
    e_do = error(discrete_zoomout(C0, BM, BN, 50, step=5, samples=800)[1])
    assert max(e_zo, e_zs, e_do) < 0.5 * e0
    assert max(e_zo, e_zs, e_do) < 0.03


@pytest.mark.slow
def test_sampled_zoomout_exact_on_a_permuted_copy(bunny):
    """ZoomOut iterating on 300 samples per mesh (the last iteration on every vertex) recovers the permutation; the
    same samples passed explicitly give the same map, and samples covering every vertex give plain ZoomOut's."""
    BM, BN, perm = bunny
    C0 = p2p_to_fmap(perm, BM, BN, 10, 10)
    C, T = zoomout(C0, BM, BN, 40, step=10, samples=300)
    assert np.array_equal(T, perm)
    assert np.allclose(C, np.eye(40), atol=1e-6)
    pair = (farthest_point_samples(BM.mesh.vertices, 300), farthest_point_samples(BN.mesh.vertices, 300))
    C2, T2 = zoomout(C0, BM, BN, 40, step=10, samples=pair)
    assert np.array_equal(T2, T) and np.allclose(C2, C)
    noisy = p2p_to_fmap(perm, BM, BN, 10, 10) + 0.05 * np.random.default_rng(4).normal(size=(10, 10))
    C_all, T_all = zoomout(noisy, BM, BN, 40, step=10, samples=BM.n_vertices + BN.n_vertices)
    C_ref, T_ref = zoomout(noisy, BM, BN, 40, step=10)
    assert np.array_equal(T_all, T_ref) and np.allclose(C_all, C_ref)
    C_none, T_none = zoomout(noisy, BM, BN, 40, step=10, final_map=False)
    assert T_none is None and np.allclose(C_none, C_ref)


@pytest.mark.slow
def test_zoomout_started_from_the_callers_conversion(bunny):
    """``p2p`` = the conversion of the initial map gives the same refinement as converting it again; with samples
    its first iteration is the projection of ``p2p`` over every vertex; a bad ``p2p`` is refused."""
    BM, BN, perm = bunny
    noisy = p2p_to_fmap(perm, BM, BN, 10, 10) + 0.05 * np.random.default_rng(4).normal(size=(10, 10))
    T0 = fmap_to_p2p(noisy, BM, BN)
    C_ref, T_ref = zoomout(noisy, BM, BN, 40, step=10)
    C, T = zoomout(noisy, BM, BN, 40, step=10, p2p=T0)
    assert np.array_equal(T, T_ref) and np.allclose(C, C_ref)
    C_s, T_s = zoomout(noisy, BM, BN, 40, step=10, samples=300, p2p=T0)
    C_p, T_p = zoomout(p2p_to_fmap(T0, BM, BN, 20, 20), BM, BN, 40, step=10, samples=300)
    assert np.array_equal(T_s, T_p) and np.allclose(C_s, C_p)
    for bad in (T0[:-1], T0 + BM.n_vertices, T0.astype(float)):
        with pytest.raises(ValueError, match="zoomout: p2p must be"):
            zoomout(noisy, BM, BN, 40, step=10, p2p=bad)


def test_zoomout_with_its_last_iteration_on_the_samples():
    """``sampled_last``: the last iteration too matches samples to samples, so the returned ``C`` is the
    mass-weighted least-squares fit on the target's samples of the sampled map of the ``C`` one size before
    (nearest samples found here by brute force); without it the last iteration projects that ``C``'s map over
    every vertex (``p2p_to_fmap`` bit for bit); the final conversion searches every vertex either way; without
    samples ZoomOut is the loop of ``fmap_to_p2p`` and ``p2p_to_fmap`` bit for bit, the flag changing nothing."""
    from shapediffs.datasets import sphere_bumps

    M, N = sphere_bumps(2, subdivisions=3).meshes[:2]
    BM, BN = lb_basis(M, 40), lb_basis(N, 40)
    C0 = p2p_to_fmap(np.arange(N.n_vertices), BM, BN, 10, 10) + 0.05 * np.random.default_rng(0).normal(size=(10, 10))
    sub_M, sub_N = farthest_point_samples(M.vertices, 200), farthest_point_samples(N.vertices, 200)
    kw = {"step": 10, "samples": (sub_M, sub_N), "final_map": False}
    C30, _ = zoomout(C0, BM, BN, 30, sampled_last=True, **kw)
    C40, T = zoomout(C0, BM, BN, 40, sampled_last=True, **kw)
    assert T is None and C40.shape == (40, 40)
    emb_M, emb_N = BM.eigenvectors[sub_M, :30] @ C30.T, BN.eigenvectors[sub_N, :30]
    T_sub = sub_M[((emb_N[:, None, :] - emb_M[None, :, :]) ** 2).sum(-1).argmin(1)]
    A = BN.eigenvectors[sub_N, :40]
    W = A * BN.operators.mass_diagonal[sub_N, None]
    assert np.allclose(C40, np.linalg.solve(W.T @ A, W.T @ BM.eigenvectors[T_sub, :40]), atol=1e-10)
    C40_full, _ = zoomout(C0, BM, BN, 40, **kw)  # the default: the last iteration over every vertex
    assert np.array_equal(C40_full, p2p_to_fmap(fmap_to_p2p(C30, BM, BN), BM, BN, 40, 40))
    assert not np.allclose(C40_full, C40, atol=1e-3)
    C, T = zoomout(C0, BM, BN, 40, step=10, samples=(sub_M, sub_N), sampled_last=True)
    assert np.array_equal(C, C40) and np.array_equal(T, fmap_to_p2p(C40, BM, BN))
    plain = zoomout(C0, BM, BN, 40, step=10)
    C_ref = C0  # plain ZoomOut, bit for bit: convert, project with 10 more functions, ...; convert the last
    for k in (20, 30, 40):
        C_ref = p2p_to_fmap(fmap_to_p2p(C_ref, BM, BN), BM, BN, k, k)
    assert np.array_equal(plain[0], C_ref) and np.array_equal(plain[1], fmap_to_p2p(C_ref, BM, BN))
    every = zoomout(C0, BM, BN, 40, step=10, sampled_last=True)
    assert np.array_equal(plain[0], every[0]) and np.array_equal(plain[1], every[1])
    with pytest.raises(TypeError, match="sampled_last must be True or False"):
        zoomout(C0, BM, BN, 40, step=10, sampled_last=1)


def test_vertex_rings_and_the_search_in_them():
    """Ring 1 is each vertex with its edge neighbours, ring 2 the neighbours of those; a search in rings that
    hold every vertex is the full nearest-neighbour search, in smaller rings the nearest of the ring."""
    from shapediffs.maps import nearest_neighbors

    faces = np.array([[0, 1, 2], [0, 2, 3], [0, 3, 4], [4, 3, 5]])
    mesh = Mesh(np.random.default_rng(0).normal(size=(6, 3)), faces)
    indptr, indices = vertex_rings(mesh, 1)
    assert indices[indptr[1] : indptr[2]].tolist() == [0, 1, 2]
    assert indices[indptr[5] : indptr[6]].tolist() == [3, 4, 5]
    indptr2, indices2 = vertex_rings(mesh, 2)
    assert indices2[indptr2[5] : indptr2[6]].tolist() == [0, 2, 3, 4, 5]
    with pytest.raises(ValueError, match="ring must be a positive integer"):
        vertex_rings(mesh, 0)
    rng = np.random.default_rng(1)
    Q, P = rng.normal(size=(300, 12)), rng.normal(size=(40, 12))
    T = rng.integers(0, 40, 300)
    every = (np.arange(0, 40 * 40 + 1, 40), np.tile(np.arange(40), 40))
    assert np.array_equal(nearest_in_rings(Q, P, T, every), nearest_neighbors(Q, P))
    rings = (np.array([0, 2, 5] + [5] * 38), np.array([7, 3, 1, 30, 9]))  # vertex 0: {7, 3}, 1: {1, 30, 9}
    T = np.array([0, 1, 1])
    found = nearest_in_rings(Q[:3], P, T, rings)
    for i, ring in enumerate(([7, 3], [1, 30, 9], [1, 30, 9])):
        assert found[i] == ring[int(np.argmin(((P[ring] - Q[i]) ** 2).sum(1)))]


@pytest.mark.slow
def test_zoomout_searching_rings_recovers_a_permuted_copy(bunny):
    """The intermediate iterations searching 2 edges around the previous matches still recover the permutation
    from a perturbed map; a bad ring is refused."""
    BM, BN, perm = bunny
    noisy = p2p_to_fmap(perm, BM, BN, 10, 10) + 0.05 * np.random.default_rng(4).normal(size=(10, 10))
    C, T = zoomout(noisy, BM, BN, 40, step=5, ring=2)
    assert np.array_equal(T, perm)
    assert np.allclose(C, np.eye(40), atol=1e-3)  # the map of the last search, a few vertices short of perm
    with pytest.raises(ValueError, match="ring must be a positive integer"):
        zoomout(noisy, BM, BN, 40, step=5, ring=0)


@pytest.mark.parametrize(
    "samples, message",
    [
        (0, "positive integer"),
        (2.5, "positive integer"),
        (True, "positive integer"),
        ((np.arange(5),), "pair"),
        ((np.arange(5), np.array([0, 1, 10**6])), "below"),
        ((np.arange(5), np.array([0, 0, 1])), "distinct"),
        ((np.arange(5), np.array([0.0, 1.0])), "indices"),
    ],
)
@pytest.mark.slow
def test_sampled_refinements_reject_bad_samples(bunny, samples, message):
    BM, BN, perm = bunny
    C0 = p2p_to_fmap(perm, BM, BN, 10, 10)
    for refine in (zoomout, discrete_zoomout):
        with pytest.raises(ValueError, match=message):
            refine(C0, BM, BN, 20, step=10, samples=samples)


@pytest.mark.slow
def test_discrete_zoomout_exact_on_a_permuted_copy(bunny):
    BM, BN, perm = bunny
    C0 = p2p_to_fmap(perm, BM, BN, 10, 10)
    C, T = discrete_zoomout(C0, BM, BN, 40, step=10, samples=300)
    assert np.array_equal(T, perm)
    assert np.allclose(C, np.eye(40), atol=1e-6)


def test_discrete_weights_and_samples():
    with pytest.raises(ValueError, match="orthogonality \\+ bijectivity"):
        DiscreteWeights(orthogonality=0, bijectivity=0)
    with pytest.raises(ValueError, match=">= 0"):
        DiscreteWeights(proper=-1)
    V = np.random.default_rng(0).normal(size=(500, 3))
    s = farthest_point_samples(V, 50)
    assert len(np.unique(s)) == 50
    perm = np.random.default_rng(1).permutation(500)
    assert np.array_equal(np.sort(perm[farthest_point_samples(V[perm], 50)]), np.sort(s))


@pytest.mark.slow
def test_nearest_neighbors_exact_on_near_identical_embeddings():
    """Large, nearly coincident embeddings (a shape against a copy of itself): the float32 search's near-ties are
    re-checked in float64, so the result is the exact nearest neighbour (scipy's float64 KD-tree)."""
    from scipy.spatial import cKDTree

    from shapediffs.maps import nearest_neighbors

    rng = np.random.default_rng(3)
    P = 10.0 + 0.01 * rng.normal(size=(3000, 40))  # a tight cluster far out: float32 scores lose the differences
    Q = P[rng.permutation(3000)] + 1e-4 * rng.normal(size=(3000, 40))  # (a plain float32 search misses 9 here)
    assert np.array_equal(nearest_neighbors(Q, P), cKDTree(P).query(Q)[1])


@pytest.mark.parametrize("n_q, n_p, d", [(3000, 2500, 20), (10, 1, 3), (1, 10, 5), (5000, 4000, 8)])
def test_nearest_neighbors_agree_with_a_kd_tree(n_q, n_p, d):
    """Random embeddings, several blocks and the one-point edge case: the same indices as scipy's KD-tree."""
    from scipy.spatial import cKDTree

    from shapediffs.maps import nearest_neighbors

    rng = np.random.default_rng(n_q + d)
    P, Q = rng.normal(size=(n_p, d)), rng.normal(size=(n_q, d))
    assert np.array_equal(nearest_neighbors(Q, P, block=1024), cKDTree(P).query(Q)[1])


def test_nearest_neighbors_break_ties_by_lowest_index():
    """Integer grids have exact ties: the lowest point index wins, as numpy's argmin of the exact distances."""
    from shapediffs.maps import nearest_neighbors

    rng = np.random.default_rng(1)
    P, Q = rng.integers(0, 3, (500, 4)).astype(float), rng.integers(0, 3, (800, 4)).astype(float)
    exact = ((Q[:, None] - P[None]) ** 2).sum(-1)
    assert np.array_equal(nearest_neighbors(Q, P), np.argmin(exact, axis=1))


def test_least_scores_break_ties_by_lowest_index():
    """Integer data have exact ties: the lowest point index wins, as numpy's argmin of the exact scores."""
    from shapediffs.maps import least_scores

    rng = np.random.default_rng(2)
    x, W = rng.integers(-2, 3, (700, 5)).astype(float), rng.integers(-2, 3, (400, 5)).astype(float)
    offsets = rng.integers(0, 4, 400).astype(float)
    assert np.array_equal(least_scores(x, W, offsets), np.argmin(offsets[None] - 2.0 * x @ W.T, axis=1))


def stacked_discrete_search(C_ab, C_ba, phi_a, x, w, lam_a=None, lam_b=None):
    """The Discrete Optimization pointwise search as its energies define it (module docstring of
    matching.discrete): the nearest stacked row ``Y_j`` of each stacked query row ``X_i`` (scipy's KD-tree)."""
    from scipy.spatial import cKDTree

    p, q = phi_a @ C_ab.T, phi_a @ C_ba
    X = [np.sqrt(w.orthogonality) * x, np.sqrt(w.bijectivity) * x, np.sqrt(w.proper) * (x @ C_ab)]
    Y = [np.sqrt(w.orthogonality) * p, np.sqrt(w.bijectivity) * q, np.sqrt(w.proper) * phi_a]
    if w.laplacian > 0:
        X.append(np.sqrt(w.laplacian) * ((x * lam_b) @ C_ab))
        Y.append(np.sqrt(w.laplacian) * (phi_a * lam_a))
    return cKDTree(np.hstack(Y)).query(np.hstack(X))[1]


def discrete_search_case(BM, BN, T, k, seed):
    """``(C12, C21)`` of a slightly wrong map ``T: N -> M`` and of a perturbed inverse, at size ``k``."""
    rng = np.random.default_rng(seed)
    C12 = p2p_to_fmap(T, BM, BN, k, k)
    return C12, C12.T + 0.05 * rng.normal(size=(k, k))


@pytest.mark.parametrize(
    "w", [DiscreteWeights(), DiscreteWeights(2.0, 0.5, 0.3, 0.0), DiscreteWeights(1.0, 1.0, 1.0, 0.4)]
)
def test_discrete_search_in_k_dimensions_is_the_stacked_search(horses, w):
    """Discrete Optimization ranks ``|Y_j|^2 - 2 x . v_j`` in ``k`` dimensions: the same vertices, every vertex of
    both horse poses (8.4K) and on samples, as the nearest-neighbour search of the stacked energies' rows."""
    from shapediffs.matching.discrete import _pointwise

    BM, BN = horses
    T = noisy_truth(BN.n_vertices, edge_neighbour(BN.mesh), 0.3)
    k = 30
    C12, C21 = discrete_search_case(BM, BN, T, k, seed=0)
    lam_M, lam_N = BM.eigenvalues[:k] / BM.eigenvalues[k - 1], BN.eigenvalues[:k] / BM.eigenvalues[k - 1]
    every = np.arange(BN.n_vertices)
    found = _pointwise(C12, C21, BM, BN, k, w, every, None, lam_M, lam_N)
    phi_M, phi_N = BM.eigenvectors[:, :k], BN.eigenvectors[:, :k]
    assert np.array_equal(found, stacked_discrete_search(C12, C21, phi_M, phi_N, w, lam_M, lam_N))
    sub_M, sub_N = farthest_point_samples(BM.mesh.vertices, 700), farthest_point_samples(BN.mesh.vertices, 600)
    found = _pointwise(C21, C12, BN, BM, k, w, sub_M, sub_N, lam_N, lam_M)
    expected = sub_N[stacked_discrete_search(C21, C12, BN.eigenvectors[sub_N, :k], phi_M[sub_M], w, lam_N, lam_M)]
    assert np.array_equal(found, expected)


@pytest.mark.slow
@pytest.mark.filterwarnings("ignore::shapediffs.mesh.MeshWarning")
def test_discrete_search_in_k_dimensions_on_real_pairs(shared_data):
    """FAUST_r and SCAPE_r pairs (5K, 12.5K vertices) at the default match's 60 functions: the k-dimensional
    search returns the stacked search's vertex for every vertex."""
    from shapediffs.matching.discrete import _pointwise

    w = DiscreteWeights()
    for folder, a, b in (("FAUST_r5k_BCICP", "tr_reg_002", "tr_reg_007"), ("SCAPE_a_test_DUOFM", "mesh052", "mesh053")):
        M, N = (load_mesh(shared_data(folder) / f"{name}.off") for name in (a, b))
        BM, BN = lb_basis(M, 60), lb_basis(N, 60)
        T = fmap_to_p2p(np.eye(60), BM, BN)  # the identity functional map's pointwise map: a rough map N -> M
        C12, C21 = discrete_search_case(BM, BN, T, 60, seed=1)
        found = _pointwise(C12, C21, BM, BN, 60, w, np.arange(N.n_vertices), None)
        assert np.unique(found).size > M.n_vertices // 10
        assert np.array_equal(
            found, stacked_discrete_search(C12, C21, BM.eigenvectors[:, :60], BN.eigenvectors[:, :60], w)
        )
