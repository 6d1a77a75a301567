"""HKS / WKS descriptors and landmark files: pyfmaps oracle, invariances, kernel identities, bad input."""

import numpy as np
import pytest
from conftest import shared_data

from shapediffs.bases import hat_basis, lb_basis
from shapediffs.datasets import sphere_bumps
from shapediffs.matching import check_landmarks, hks, l2_normalize, read_landmarks, wks
from shapediffs.matching.descriptors import heat_times
from shapediffs.mesh import Mesh, load_mesh


@pytest.fixture(scope="module")
def small():
    """A 642-vertex bumpy sphere and its 40-eigenpair basis (no data needed)."""
    mesh = sphere_bumps(2, subdivisions=3).meshes[1]
    return lb_basis(mesh, 40)


@pytest.fixture(scope="module")
def faust_basis():
    mesh = load_mesh(shared_data("FAUST_r5k_BCICP") / "tr_reg_000.off")
    return lb_basis(mesh, 128)


@pytest.mark.slow
def test_descriptors_match_pyfmaps(faust_basis):
    """Same eigenpairs in, pyfmaps' mesh_HKS / mesh_WKS (k_descr=128) and its L2 normalisation out."""
    pytest.importorskip("pyFM")
    import pyFM.signatures as sg
    from pyFM.mesh import TriMesh

    b = faust_basis
    t = TriMesh(np.array(b.mesh.vertices), np.array(b.mesh.faces))
    t.mass = b.operators.mass.tocsc()
    t.eigenvalues, t.eigenvectors = b.eigenvalues.copy(), b.eigenvectors.copy()
    lm = np.array([7, 1200, 4000])

    def normalised(x):
        return x / np.sqrt(t.l2_sqnorm(x))[None, :]

    pairs = [
        (wks(b, 100), normalised(sg.mesh_WKS(t, 100, k=128))),
        (hks(b, 50), normalised(sg.mesh_HKS(t, 50, k=128))),
        (wks(b, 12, landmarks=lm), normalised(sg.mesh_WKS(t, 12, landmarks=lm, k=128))),
        (hks(b, 9, landmarks=lm), normalised(sg.mesh_HKS(t, 9, landmarks=lm, k=128))),
        (wks(b.truncate(60), 20, normalize=False), sg.mesh_WKS(t, 20, k=60)),
    ]
    for ours, theirs in pairs:
        assert ours.shape == theirs.shape
        assert np.abs(ours - theirs).max() < 1e-12 * np.abs(theirs).max()


@pytest.mark.slow
def test_descriptors_invariant_under_vertex_permutation(faust_basis):
    """Reindexing vertices (faces reindexed) permutes the descriptors and nothing else (independent eigen-solves)."""
    M = faust_basis.mesh
    perm = np.random.default_rng(3).permutation(M.n_vertices)
    inv = np.argsort(perm)
    N = Mesh(M.vertices[perm], inv[M.faces], name="permuted")  # vertex i of N is vertex perm[i] of M
    bM, bN = faust_basis.truncate(50), lb_basis(N, 50)
    lm = np.array([10, 2500])
    for f in (hks, wks):
        a, b = f(bM, 30), f(bN, 30)
        assert np.abs(a[perm] - b).max() < 1e-9 * np.abs(a).max()
        a, b = f(bM, 6, landmarks=lm), f(bN, 6, landmarks=inv[lm])
        assert np.abs(a[perm] - b).max() < 1e-9 * np.abs(a).max()


@pytest.mark.slow
def test_descriptors_nearly_invariant_under_isometry():
    """Two horse poses (one tessellation): descriptors agree at corresponding vertices, not at random ones."""
    folder = shared_data("horse_poses")
    m1, m2 = load_mesh(folder / "1.obj"), load_mesh(folder / "5.obj")
    assert np.array_equal(m1.faces, m2.faces)
    b1, b2 = lb_basis(m1, 60), lb_basis(m2, 60)
    shuffled = np.random.default_rng(0).permutation(m1.n_vertices)
    for f in (hks, wks):
        d1, d2 = f(b1, 40), f(b2, 40)
        norm = np.linalg.norm(d1, axis=1)
        err = np.linalg.norm(d1 - d2, axis=1) / norm
        base = np.linalg.norm(d1 - d2[shuffled], axis=1) / norm
        assert np.median(err) < 0.05 and np.mean(err) < 0.08
        assert np.mean(base) > 8 * np.mean(err)


def test_columns_are_unit_l2(small):
    a = small.operators.mass_diagonal
    for d in (hks(small, 12), wks(small, 12), hks(small, 4, landmarks=[0, 5, 9]), wks(small, 4, landmarks=[3])):
        assert np.allclose(np.einsum("n,nd,nd->d", a, d, d), 1.0, rtol=1e-12)
    raw = hks(small, 12, normalize=False)
    assert np.allclose(l2_normalize(small, raw), hks(small, 12), rtol=1e-13, atol=0)
    # own features: any (n, d) array, columns scaled the same way; zero columns stay zero
    feats = np.column_stack([small.mesh.vertices[:, 2], np.zeros(small.n_vertices)])
    out = l2_normalize(small, feats)
    assert np.einsum("n,n,n->", a, out[:, 0], out[:, 0]) == pytest.approx(1.0) and np.all(out[:, 1] == 0)


def test_landmark_hks_is_the_heat_kernel(small):
    """Column (l, s) of the landmark HKS is k_t(l, x) / sum_j exp(-t lambda_j), t the s-th HKS time."""
    lm = np.array([4, 100, 321])
    n_scales = 5
    out = hks(small, n_scales, landmarks=lm, normalize=False)
    assert out.shape == (small.n_vertices, lm.size * n_scales)
    times = heat_times(small.eigenvalues, n_scales)
    for i, v in enumerate(lm):
        for s, t in enumerate(times):
            kernel = small.reconstruct(small.heat_kernel(t, [v]))[:, 0]
            assert np.allclose(out[:, i * n_scales + s], kernel / np.exp(-t * small.eigenvalues).sum(), rtol=1e-10)
    # the diagonal of the kernel is the plain HKS
    plain = hks(small, n_scales, normalize=False)
    assert np.allclose(out[lm[1], n_scales : 2 * n_scales], plain[lm[1]], rtol=1e-12)


def test_hks_times_and_wks_shapes(small):
    lam = small.eigenvalues
    t = heat_times(lam, 7)
    assert t[0] == pytest.approx(4 * np.log(10) / lam[-1]) and t[-1] == pytest.approx(4 * np.log(10) / lam[1])
    assert np.all(np.diff(np.log(t)) > 0) and np.allclose(np.diff(np.log(t)), np.diff(np.log(t))[0])
    assert wks(small, 17).shape == (small.n_vertices, 17)
    assert np.all(hks(small, 6, normalize=False) > 0)


def test_descriptor_errors(small):
    with pytest.raises(TypeError, match="needs an LBBasis"):
        hks(hat_basis(small.mesh), 5)
    with pytest.raises(ValueError, match="n_scales must be a positive integer"):
        hks(small, 0)
    with pytest.raises(ValueError, match="n_energies must be a positive integer"):
        wks(small, 2.5)
    with pytest.raises(ValueError, match=r"landmarks: vertex indices must lie in \[0, 642\)"):
        wks(small, 5, landmarks=[0, 642])
    with pytest.raises(ValueError, match="non-empty"):
        hks(small, 5, landmarks=np.array([], dtype=int))
    with pytest.raises(ValueError, match="fewer than 2 positive eigenvalues"):
        hks(small.truncate(2), 5)
    with pytest.raises(ValueError, match="642 vertices"):
        l2_normalize(small, np.ones((10, 2)))


# -- landmark files -------------------------------------------------------------------------------


def test_read_landmarks(tmp_path):
    path = tmp_path / "lm.txt"
    path.write_text("# source target\n3 7\n\n10, 0   # trailing comment\n  4\t9\n")
    out = read_landmarks(path, 20, 12)
    assert out.dtype == np.int64 and out.tolist() == [[3, 7], [10, 0], [4, 9]]
    assert np.array_equal(check_landmarks(out, 20, 12), out)
    assert check_landmarks([[1.0, 2.0]], 3, 3).dtype == np.int64


@pytest.mark.parametrize(
    "text,match",
    [
        ("1 2\n3 4\n5 20\n", r"lm.txt line 3: target vertex 20 is out of range, the target mesh has 12 vertices"),
        ("1 2\n-1 4\n", r"lm.txt line 2: source vertex -1 is out of range"),
        ("1 2\n5 6\n1 7\n", r"lm.txt line 3: source vertex 1 is already a landmark at .*lm.txt line 1"),
        ("1 2\n# c\n5 2\n", r"lm.txt line 3: target vertex 2 is already a landmark at .*lm.txt line 1"),
        ("1 2\n7\n", r"lm.txt line 2: expected two vertex indices 'source target', got '7'"),
        ("1 2 3\n", r"lm.txt line 1: expected two vertex indices"),
        ("1 2.5\n", r"lm.txt line 1: '1 2.5' is not two integer vertex indices"),
        ("a b\n", r"lm.txt line 1: 'a b' is not two integer vertex indices"),
        ("# nothing\n\n", r"landmark file .*lm.txt: no landmark pairs"),
        ("1 1\n20 12\n7 3\n", r"lm.txt line 2: source vertex 20 is out of range.*look 1-based.*subtract 1"),
    ],
)
def test_read_landmarks_errors(tmp_path, text, match):
    path = tmp_path / "lm.txt"
    path.write_text(text)
    with pytest.raises(ValueError, match=match) as info:
        read_landmarks(path, 20, 12)
    assert "\n" not in str(info.value)


def test_read_landmarks_missing_file(tmp_path):
    with pytest.raises(ValueError, match=r"landmark file .*nope.txt: cannot read it"):
        read_landmarks(tmp_path / "nope.txt", 5, 5)


@pytest.mark.parametrize(
    "pairs,match",
    [
        (np.array([1, 2, 3]), r"expected an \(L, 2\) array"),
        (np.zeros((2, 3), int), r"expected an \(L, 2\) array"),
        (np.array([[0.5, 1.0]]), r"row 0: \[0.5, 1.0\] are not integer vertex indices"),
        (np.array([["a", "b"]]), "must be integers"),
        (np.array([[True, False]]), "must be integers"),
        (np.zeros((0, 2), int), "no landmark pairs"),
        (np.array([[0, 1], [2, 9]]), r"my_lm: row 1: target vertex 9 is out of range"),
        (np.array([[0, 1], [0, 2]]), r"my_lm: row 1: source vertex 0 is already a landmark at my_lm: row 0"),
        ([[0, 1], [2]], "cannot read"),
    ],
)
def test_check_landmarks_errors(pairs, match):
    with pytest.raises(ValueError, match=match):
        check_landmarks(pairs, 5, 5, what="my_lm")
