"""Functional maps: from point-to-point and fuzzy maps, sizes, round trips, errors."""

import numpy as np
import pytest
import scipy.sparse as sp
from conftest import shared_data

from shapediffs.bases import HatBasis, hat_basis, lb_basis
from shapediffs.datasets import sphere_bumps
from shapediffs.differences import shape_differences
from shapediffs.maps import FunctionalMap, nearest_neighbors
from shapediffs.mesh import load_mesh


@pytest.fixture(scope="module")
def pair():
    c = sphere_bumps(3, subdivisions=3)
    return c.meshes[0], c.meshes[8]


def test_functional_map_sizes_differ(pair):
    """64 functions on M and 192 on N: a (192, 64) map and (64, 64) differences."""
    M, N = pair
    F = FunctionalMap.identity(lb_basis(M, 64), lb_basis(N, 192))
    assert F.shape == (192, 64)
    V, R = shape_differences(F)
    assert V.shape == (64, 64) and R.shape == (64, 64)


def test_p2p_round_trip(pair):
    M, N = pair
    BM, BN = lb_basis(M, 60), lb_basis(N, 60)
    T = np.arange(N.n_vertices)
    F = FunctionalMap.from_p2p(T, BM, BN)
    T_back = F.to_p2p()
    assert T_back.shape == (N.n_vertices,)
    # nearest neighbours in the 60-dimensional embedding recover the identity almost everywhere
    assert (T_back == T).mean() > 0.9
    # hat target: the rows of F are the pulled-back embedding
    T_hat = FunctionalMap.from_p2p(T, BM, hat_basis(N)).to_p2p()
    assert (T_hat == T).mean() > 0.99
    # hat source: exact
    T_hh = FunctionalMap.from_p2p(T, hat_basis(M), hat_basis(N)).to_p2p()
    assert np.array_equal(T_hh, T)


def test_fuzzy_map_generalises_p2p(pair):
    M, N = pair
    BM, BN = lb_basis(M, 20), hat_basis(N)
    T = np.arange(N.n_vertices)
    P = sp.csr_matrix((np.ones(T.size), (T, T)), shape=(N.n_vertices, M.n_vertices))
    assert np.allclose(FunctionalMap.from_fuzzy(P, BM, BN).matrix, FunctionalMap.from_p2p(T, BM, BN).matrix)
    # a blurred map: rows mix a vertex with its neighbours
    E = M.edges
    adj = sp.coo_matrix((np.ones(len(E)), (E[:, 0], E[:, 1])), shape=(M.n_vertices,) * 2)
    adj = (adj + adj.T + sp.identity(M.n_vertices)).tocsr()
    P2 = sp.diags(1 / np.asarray(adj.sum(1)).ravel()) @ adj
    Ff = FunctionalMap.from_fuzzy(P2, BM, BN)
    assert np.isfinite(Ff.matrix).all()
    with pytest.raises(ValueError, match="row-stochastic"):
        FunctionalMap.from_fuzzy(adj, BM, BN)
    with pytest.raises(ValueError, match=r"\(n_N, n_M\)"):
        FunctionalMap.from_fuzzy(adj[:10], BM, BN)


def test_p2p_errors(pair):
    M, N = pair
    BM, BN = lb_basis(M, 10), hat_basis(N)
    n = N.n_vertices
    with pytest.raises(ValueError, match="one entry per vertex of N"):
        FunctionalMap.from_p2p(np.arange(n - 1), BM, BN)
    with pytest.raises(ValueError, match="0-based"):
        FunctionalMap.from_p2p(np.arange(n) + 1, BM, BN)  # a 1-based file read as 0-based
    with pytest.raises(ValueError, match="integers"):
        FunctionalMap.from_p2p(np.full(n, 0.5), BM, BN)
    with pytest.raises(ValueError, match="identical tessellations"):
        FunctionalMap.identity(BM, hat_basis(sphere_bumps(2, subdivisions=2).meshes[0]))


def test_nearest_neighbors_matches_bruteforce():
    rng = np.random.default_rng(0)
    P = rng.normal(size=(500, 30))
    Q = P[rng.integers(0, 500, 200)] + 1e-3 * rng.normal(size=(200, 30))
    ref = np.argmin(((Q[:, None, :] - P[None]) ** 2).sum(-1), axis=1)
    assert np.array_equal(nearest_neighbors(Q, P, block=64), ref)
    # default blocks (2048 queries at a time against 300 points: a last partial block), and exact ties
    # (every point twice) resolved to the lower index
    P2 = np.vstack([P[:300], P[:300]])
    Q2 = P[rng.integers(0, 300, 2100)] + 1e-3 * rng.normal(size=(2100, 30))
    ref2 = np.argmin(((Q2[:, None, :] - P2[None]) ** 2).sum(-1), axis=1)
    assert ref2.max() < 300
    assert np.array_equal(nearest_neighbors(Q2, P2), ref2)


def test_the_float64_recheck_ranks_candidates_the_float32_scores_cannot_tell_apart():
    """Points in groups of three a float32 score cannot separate (an exact copy and one moved by 1e-9, which
    float64 ranks): every query's float32 least is ambiguous, and the re-check returns the float64 brute-force
    index, the lowest on exact ties, for queries at a point and near one, in blocks of any size."""
    rng = np.random.default_rng(3)
    P = rng.normal(size=(200, 20))
    moved = P + 1e-9 * rng.normal(size=P.shape)
    P3 = np.vstack([moved, P, P])  # a point's exact copies at i + 200 and i + 400, the moved one at i
    at = rng.integers(0, 200, 300)
    Q = np.vstack([P[at], moved[at], P[at] + 1e-10 * rng.normal(size=(300, 20))])
    d64 = ((Q[:, None, :] - P3[None]) ** 2).sum(-1)
    ref = np.argmin(d64, axis=1)  # the first of the least (ties: the lowest index)
    assert (ref[:300] == at + 200).all() and (ref[300:600] == at).all()
    for block in (None, 7, 64):
        assert np.array_equal(nearest_neighbors(Q, P3, block=block), ref)


@pytest.mark.slow
def test_faust_ground_truth_map_round_trip():
    """A real map (FAUST, from the .vts template files) survives p2p -> F -> p2p
    for most vertices."""
    root = shared_data("FAUST_r5k_BCICP")
    from scipy.spatial import cKDTree

    M = load_mesh(root / "tr_reg_000.off")
    N = load_mesh(root / "tr_reg_002.off")
    vM = np.loadtxt(root / "corres" / "tr_reg_000.vts", dtype=np.int64) - 1
    vN = np.loadtxt(root / "corres" / "tr_reg_002.vts", dtype=np.int64) - 1
    T = vM[cKDTree(N.vertices[vN]).query(N.vertices)[1]]  # T: N -> M
    BM, BN = lb_basis(M, 80), lb_basis(N, 80)
    T_back = FunctionalMap.from_p2p(T, BM, BN).to_p2p()
    err = np.linalg.norm(M.vertices[T_back] - M.vertices[T], axis=1)
    # Euclidean error on M (metres): most vertices land within 5 cm of the true image
    assert np.median(err) < 0.05
    assert isinstance(hat_basis(N), HatBasis)
