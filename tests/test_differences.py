"""Shape differences: the paper's identities (Sections 3, 5, 6) and an independent oracle."""

import numpy as np
import pytest
import scipy.sparse as sp
from conftest import shared_data

from shapediffs.bases import HatBasis, LBBasis, hat_basis, lb_basis
from shapediffs.datasets import sphere_bumps
from shapediffs.differences import (
    area_difference,
    area_distortion,
    commutation_residual,
    compose,
    conformal_difference,
    inverse,
    localize,
    relative_difference,
    shape_differences,
    transport,
)
from shapediffs.maps import FunctionalMap
from shapediffs.mesh import Mesh
from shapediffs.operators import Operators, laplacian_operators


@pytest.fixture(scope="module")
def small():
    """Three identically tessellated bumpy spheres (642 vertices)."""
    c = sphere_bumps(3, subdivisions=3)
    return c.meshes[0], c.meshes[4], c.meshes[8]


@pytest.fixture(scope="module")
def tiny():
    """Identically tessellated bumpy spheres small enough for dense pseudo-inverses (162 vertices)."""
    c = sphere_bumps(2, subdivisions=2, sizes=(0.1, 0.3))
    return c.meshes[0], c.meshes[3]


def nonconstant_projector(k):
    P = np.eye(k)
    P[0, 0] = 0.0
    return P


# ---------------------------------------------------------------- identities


def test_identical_meshes_give_identity(small):
    M = small[1]
    k = 30
    BM = lb_basis(M, k)
    for target in (lb_basis(M, k), hat_basis(M)):
        F = FunctionalMap.identity(BM, target)
        V, R = shape_differences(F)
        assert np.allclose(V.dense, np.eye(k), atol=1e-8)
        # conformal difference is defined modulo constants (footnote 1): zero on the constant mode
        assert np.allclose(R.dense, nonconstant_projector(k), atol=1e-8)


def test_identical_meshes_hat_hat(tiny):
    M = tiny[0]
    B = hat_basis(M)
    V, R = shape_differences(FunctionalMap.identity(B, hat_basis(M)))
    n = M.n_vertices
    assert np.allclose(V.dense, np.eye(n), atol=1e-12)
    # W^+ W: the orthogonal projector onto functions with zero mean
    assert np.allclose(R.dense, np.eye(n) - np.ones((n, n)) / n, atol=1e-9)


@pytest.mark.parametrize("s", [0.5, 2.0])
def test_scaled_copy(small, s):
    M = small[1]
    N = M.scaled(s)
    k = 30
    BM = lb_basis(M, k)
    for target in (lb_basis(N, k), hat_basis(N)):
        V, R = shape_differences(FunctionalMap.identity(BM, target))
        assert np.allclose(V.dense, s**2 * np.eye(k), atol=1e-8 * s**2)
        assert np.allclose(R.dense, nonconstant_projector(k), atol=1e-8)


def test_hat_hat_closed_forms(tiny):
    """Option 1 on identical tessellations: V = A_M^-1 A_N, R = W_M^+ W_N."""
    M, N = tiny
    BM, BN = hat_basis(M), hat_basis(N)
    V, R = shape_differences(FunctionalMap.identity(BM, BN))
    AM, AN = BM.operators.mass.toarray(), BN.operators.mass.toarray()
    WM, WN = BM.operators.stiffness.toarray(), BN.operators.stiffness.toarray()
    assert sp.issparse(V.matrix)
    assert np.allclose(V.dense, np.linalg.inv(AM) @ AN, rtol=0, atol=1e-12)
    Rref = np.linalg.pinv(WM) @ WN
    assert np.abs(R.dense - Rref).max() < 1e-9 * np.abs(Rref).max()


def test_hat_hat_with_permuted_target(tiny):
    """A relabelled target with the matching map gives the same differences."""
    M, N = tiny
    rng = np.random.default_rng(0)
    perm = rng.permutation(N.n_vertices)  # new vertex i is old vertex perm[i]
    inv = np.argsort(perm)
    Np = Mesh(N.vertices[perm], inv[N.faces], name="permuted")
    BM = hat_basis(M)
    V0, R0 = shape_differences(FunctionalMap.identity(BM, hat_basis(N)))
    V1, R1 = shape_differences(FunctionalMap.from_p2p(perm, BM, hat_basis(Np)))
    assert np.allclose(V0.dense, V1.dense, atol=1e-12)
    assert np.allclose(R0.dense, R1.dense, atol=1e-9)


# ---------------------------------------------------------------- functoriality


@pytest.fixture(scope="module")
def lb3(small):
    k = 25
    return [lb_basis(m, k) for m in small]


def test_inverse_identity(lb3):
    BM, BN, _ = lb3
    F1 = FunctionalMap.identity(BM, BN)
    assert np.linalg.cond(F1.matrix) < 1e3  # square and invertible
    V_MN = area_difference(F1)
    # map N -> M with the inverse functional map
    F_inv = FunctionalMap(np.linalg.inv(F1.matrix), BN, BM)
    V_NM = area_difference(F_inv)
    back = transport(V_NM, F1)
    assert np.allclose(back.dense, inverse(V_MN).dense, atol=1e-8)
    assert np.allclose(back.dense @ V_MN.dense, np.eye(BM.size), atol=1e-8)


def test_composition_identity(lb3):
    BM, BN, BK = lb3
    F1 = FunctionalMap.identity(BM, BN)
    F2 = FunctionalMap.identity(BN, BK)
    F21 = F1.compose(F2)
    for diff in (area_difference, conformal_difference):
        D_MK = diff(F21)
        D_MN = diff(F1)
        D_NK_on_M = transport(diff(F2), F1)
        assert np.allclose(compose(D_MN, D_NK_on_M).dense, D_MK.dense, atol=1e-8), diff.__name__


def test_relative_difference(lb3):
    """V_{Ni,Nj} = V_{M,Ni}^-1 V_{M,Nj} after transport to M."""
    BM, BN, BK = lb3
    Fi = FunctionalMap.identity(BM, BN)
    Fj = FunctionalMap.identity(BM, BK)
    F_ij = FunctionalMap(Fj.matrix @ np.linalg.inv(Fi.matrix), BN, BK)
    direct = transport(area_difference(F_ij), Fi)
    rel = relative_difference(area_difference(Fi), area_difference(Fj))
    assert np.allclose(direct.dense, rel.dense, atol=1e-8)


def test_transport_and_commutation_agree(lb3):
    BM, BN, BK = lb3
    G = FunctionalMap.identity(BM, BN)  # cross map M1=M -> M2=N
    D1 = area_difference(FunctionalMap.identity(BM, BK)).dense
    D2 = area_difference(FunctionalMap.identity(BN, BK)).dense
    Gm = G.matrix
    # conjugation and the inverse-free form measure the same discrepancy
    assert commutation_residual(D1, D2, G) == pytest.approx(np.linalg.norm(Gm @ (D1 - transport(D2, G))), rel=1e-10)
    # a difference transported exactly commutes
    D2_exact = Gm @ D1 @ np.linalg.inv(Gm)
    assert commutation_residual(D1, D2_exact, G) < 1e-9
    assert np.allclose(transport(D2_exact, G), D1, atol=1e-9)


def _relabel(mesh, perm, name):
    """The same surface with vertex i of the result being vertex perm[i] of ``mesh``."""
    inv = np.argsort(perm)
    return Mesh(mesh.vertices[perm], inv[mesh.faces], name=name)


def test_transport_by_cross_map_recovers_difference(small):
    """A pair (M2, N2) that is (M1, N1) relabelled: transporting V_{M2,N2} by the
    cross map G: L2(M1) -> L2(M2) (from the point-to-point relabelling) gives
    V_{M1,N1}, and the inverse-free residual vanishes too."""
    M1, N1 = small[0], small[1]
    rng = np.random.default_rng(7)
    perm = rng.permutation(M1.n_vertices)
    M2, N2 = _relabel(M1, perm, "M2"), _relabel(N1, perm, "N2")
    k = 24
    B1, B2 = lb_basis(M1, k), lb_basis(M2, k)
    for diff in (area_difference, conformal_difference):
        D1 = diff(FunctionalMap.identity(B1, hat_basis(N1)))
        D2 = diff(FunctionalMap.identity(B2, hat_basis(N2)))
        G = FunctionalMap.from_p2p(perm, B1, B2)  # T: M2 -> M1 is perm
        assert np.allclose(transport(D2, G).dense, D1.dense, atol=1e-8), diff.__name__
        assert commutation_residual(D1, D2, G) < 1e-8
        # without transport the matrices differ (different eigenvector signs/rotations)
        assert np.abs(D1.dense - D2.dense).max() > 1e-6 or np.allclose(G.matrix, np.eye(k), atol=1e-6)


# ---------------------------------------------------------------- localisation


def test_area_distortion_equals_measured_ratio(tiny):
    M, N = tiny
    opsM = laplacian_operators(M, mass="barycentric")
    BM = HatBasis(M, opsM)
    rng = np.random.default_rng(1)
    perm = rng.permutation(N.n_vertices)
    inv = np.argsort(perm)
    Np = Mesh(N.vertices[perm], inv[N.faces], name="N permuted")
    BNp = HatBasis(Np, laplacian_operators(Np, mass="barycentric"))
    V = area_difference(FunctionalMap.from_p2p(perm, BM, BNp))
    # region: vertices near the first bump
    omega = M.vertices[:, 0] > 0.6
    chi = omega.astype(float)

    def region_area(mesh, inside):  # barycentric area measured from the faces
        return float((mesh.face_areas * inside[mesh.faces].sum(1) / 3.0).sum())

    T = perm  # T: Np -> M
    pre = omega[T]  # T^-1(Omega) on Np
    measured = region_area(M, omega) / region_area(Np, pre)
    assert area_distortion(V, chi) == pytest.approx(measured, rel=1e-12)
    assert measured < 0.95  # the bump really grew the region


def test_localisation_hat(tiny):
    """Changing T outside a region leaves V rho and R rho unchanged."""
    M, N = tiny
    BM, BN = hat_basis(M), hat_basis(N)
    n = M.n_vertices
    x = M.vertices[:, 0]
    omega = x > 0.2
    inner = x > 0.6  # support of rho, one ring inside Omega
    rows = M.edges
    ring = inner.copy()
    ring[rows[inner[rows[:, 0]], 1]] = True
    ring[rows[inner[rows[:, 1]], 0]] = True
    assert not (ring & ~omega).any()
    rho = np.where(inner, 1.0 + M.vertices[:, 1], 0.0)
    T1 = np.arange(n)
    T2 = T1.copy()
    out = np.flatnonzero(~omega)
    T2[out] = np.random.default_rng(3).permutation(out)  # a different bijection outside Omega
    assert (T1 != T2).sum() > 10
    V1, R1 = shape_differences(FunctionalMap.from_p2p(T1, BM, BN))
    V2, R2 = shape_differences(FunctionalMap.from_p2p(T2, BM, BN))
    assert np.allclose(localize(V1, rho), localize(V2, rho), atol=1e-12)
    assert np.allclose(localize(R1, rho), localize(R2, rho), atol=1e-9)
    # ... while the full operators do change
    assert np.abs(V1.dense - V2.dense).max() > 1e-3
    # V rho is supported inside Omega (first property of V)
    assert np.abs(localize(V1, rho)[~omega]).max() < 1e-12


# ---------------------------------------------------------------- options agree


def test_lb_hat_equals_lb_lb_with_full_target(small):
    """LB on N with as many functions as vertices is the hat basis in disguise."""
    M, N = small[0], small[1]
    k = 20
    BM = lb_basis(M, k)
    V_hat, R_hat = shape_differences(FunctionalMap.identity(BM, hat_basis(N)))
    BN = lb_basis(N, 300)
    V_lb, R_lb = shape_differences(FunctionalMap.identity(BM, BN))
    # truncation on N only removes high frequencies: the low-frequency block agrees closely
    assert np.abs(V_hat.dense - V_lb.dense).max() < 0.02
    assert np.abs(R_hat.dense - R_lb.dense).max() < 0.05


# ---------------------------------------------------------------- oracle: pyFM


@pytest.fixture(scope="module")
def pyfm():
    """The oracle package: only the tests that ask for it skip without pyfmaps; those above always run."""
    return pytest.importorskip("pyFM", reason="the pyFM oracle needs pyfmaps (the test extra)")


def _pyfm_mesh(mesh, k):
    from pyFM.mesh import TriMesh

    tm = TriMesh(np.array(mesh.vertices), np.array(mesh.faces))
    tm.process(k=k, intrinsic=False, verbose=False)
    return tm


@pytest.fixture(scope="module")
def faust_pair():
    from shapediffs.mesh import load_mesh

    root = shared_data("FAUST_r5k_BCICP")
    M = load_mesh(root / "tr_reg_000.off")
    N = load_mesh(root / "tr_reg_001.off")
    vts_M = np.loadtxt(root / "corres" / "tr_reg_000.vts", dtype=np.int64) - 1
    vts_N = np.loadtxt(root / "corres" / "tr_reg_001.vts", dtype=np.int64) - 1
    # T: N -> M from the template correspondences (nearest template point)
    T = np.full(N.n_vertices, -1)
    T[vts_N] = vts_M
    missing = T < 0
    if missing.any():
        from scipy.spatial import cKDTree

        _, nn = cKDTree(N.vertices[vts_N]).query(N.vertices[missing])
        T[missing] = vts_M[nn]
    return M, N, T


def _ours_from_pyfm(mesh, tm, k):
    ops = Operators(sp.csr_matrix(tm.W), sp.csr_matrix(tm.A), "pyfm", "pyfm")
    lam = np.array(tm.eigenvalues[:k])
    return LBBasis(mesh, ops, lam, tm.eigenvectors[:, :k]), ops


@pytest.mark.slow
@pytest.mark.parametrize("sd_type", ["spectral", "semican"])
def test_agrees_with_pyfm_compute_sd(pyfm, faust_pair, sd_type):
    from pyFM.spectral.shape_difference import compute_SD

    M, N, T = faust_pair
    k1, k2 = 40, 120
    tm1, tm2 = _pyfm_mesh(M, k1), _pyfm_mesh(N, k2)
    # footnote 1: the constant mode has eigenvalue exactly 0 (pyFM would invert 1e-13)
    tm1.eigenvalues[0] = 0.0
    tm2.eigenvalues[0] = 0.0
    BM, _ = _ours_from_pyfm(M, tm1, k1)
    if sd_type == "spectral":
        BN, _ = _ours_from_pyfm(N, tm2, k2)
    else:
        BN = HatBasis(N, Operators(sp.csr_matrix(tm2.W), sp.csr_matrix(tm2.A), "pyfm", "pyfm"))
    # pyFM's p2p_21 is our T: one entry per vertex of mesh2 (= N), its image on mesh1 (= M)
    SD_a, SD_c = compute_SD(tm1, tm2, k1=k1, k2=k2, p2p=T, SD_type=sd_type)
    V, R = shape_differences(FunctionalMap.from_p2p(T, BM, BN))
    assert np.abs(V.dense - SD_a).max() < 1e-8 * max(1.0, np.abs(SD_a).max())
    assert np.abs(R.dense - SD_c).max() < 1e-8 * max(1.0, np.abs(SD_c).max())
