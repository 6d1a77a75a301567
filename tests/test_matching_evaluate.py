"""Geodesic-error evaluation of maps (shapediffs.matching.evaluate).

Oracles: on a flat triangulated square the polyhedral geodesic distance is the
Euclidean distance; on an icosphere it approaches the great-circle distance;
the three geodesic back-ends agree with each other where they should.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from shapediffs.correspondence import read_vts
from shapediffs.matching.evaluate import (
    cumulative_curve,
    error_summary,
    evaluate_vts,
    geodesic_errors,
    pairwise_geodesics,
    read_vts_pairs,
    vts_pairs,
)
from shapediffs.mesh import Mesh

FAUST = Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "FAUST_r5k_BCICP"


def grid(n=21, size=1.0, seed=0):
    """Flat n x n grid on [0, size]^2, each square split along a random diagonal."""
    x, y = np.meshgrid(np.linspace(0, size, n), np.linspace(0, size, n), indexing="ij")
    v = np.stack([x.ravel(), y.ravel(), np.zeros(n * n)], axis=1)
    idx = np.arange(n * n).reshape(n, n)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
    flip = np.random.default_rng(seed).random(a.size) < 0.5
    f1 = np.where(flip[:, None], np.stack([a, b, d], 1), np.stack([a, b, c], 1))
    f2 = np.where(flip[:, None], np.stack([b, c, d], 1), np.stack([a, c, d], 1))
    return Mesh(v, np.concatenate([f1, f2]), name="grid"), idx


def sphere():
    import trimesh

    s = trimesh.creation.icosphere(subdivisions=4, radius=1.0)
    return Mesh(s.vertices / np.linalg.norm(s.vertices, axis=1, keepdims=True), s.faces, name="sphere")


def random_pairs(n, k, seed=1):
    rng = np.random.default_rng(seed)
    return rng.integers(0, n, k), rng.integers(0, n, k)


@pytest.mark.parametrize("geodesics", ["flip", "exact"])
def test_plane_geodesics_are_euclidean(geodesics):
    m, _ = grid()
    a, b = random_pairs(m.n_vertices, 60)
    d = pairwise_geodesics(m, a, b, geodesics=geodesics)
    np.testing.assert_allclose(d, np.linalg.norm(m.vertices[a] - m.vertices[b], axis=1), rtol=1e-9, atol=1e-12)


@pytest.mark.slow
def test_sphere_geodesics_match_great_circles():
    m = sphere()
    a, b = random_pairs(m.n_vertices, 40)
    keep = a != b
    a, b = a[keep], b[keep]
    truth = np.arccos(np.clip(np.sum(m.vertices[a] * m.vertices[b], axis=1), -1, 1))
    exact = pairwise_geodesics(m, a, b, geodesics="exact")
    # The inscribed polyhedron is slightly shorter than the sphere, never longer.
    assert np.all(exact <= truth * (1 + 1e-9))
    np.testing.assert_allclose(exact, truth, rtol=5e-3)
    flip = pairwise_geodesics(m, a, b, geodesics="flip")
    assert np.all(flip >= exact * (1 - 1e-9))  # a locally shortest path is never shorter than the shortest
    np.testing.assert_allclose(flip, exact, rtol=2e-2)
    heat = pairwise_geodesics(m, a, b, geodesics="heat")
    np.testing.assert_allclose(heat, exact, rtol=5e-2)


@pytest.mark.slow
def test_flip_is_exact_for_nearby_points():
    m = sphere()
    rng = np.random.default_rng(3)
    a = rng.integers(0, m.n_vertices, 50)
    # Near pairs: a vertex a few rings away (the regime of a good map's errors).
    near = np.argsort(np.linalg.norm(m.vertices[a, None] - m.vertices[None], axis=2), axis=1)[:, 5:40]
    b = near[np.arange(a.size), rng.integers(0, near.shape[1], a.size)]
    np.testing.assert_allclose(
        pairwise_geodesics(m, a, b, geodesics="flip"), pairwise_geodesics(m, a, b, geodesics="exact"), rtol=1e-9
    )


def test_identity_map_has_zero_error():
    m = sphere()
    ident = np.arange(m.n_vertices)
    for geodesics in ("flip", "exact", "heat"):
        assert np.all(geodesic_errors(m, ident, ident, geodesics=geodesics) == 0)


def test_shifted_map_error_is_the_shift():
    n, size = 21, 2.0
    m, idx = grid(n, size)
    h = size / (n - 1)
    T = idx.copy()
    T[:-3] = idx[3:]  # every vertex sent three columns on (the last three rows stay)
    err = geodesic_errors(m, T.ravel(), idx.ravel())
    expected = np.zeros((n, n))
    expected[:-3] = 3 * h / np.sqrt(m.area)
    np.testing.assert_allclose(err, expected.ravel(), atol=1e-12)
    # m.area is size^2: the normalisation is by sqrt(area).
    assert m.area == pytest.approx(size**2)


def test_errors_are_measured_on_the_source_at_the_target_vertices():
    m, _ = grid(11)
    n_target = 7
    T = np.array([0, 1, 2, 3, 4, 5, 6])  # target vertex i -> source vertex i
    at = np.array([6, 2, 2])
    truth = np.array([6, 2 + 11, 2 + 22])  # source vertices 0, 1, 2 rows away
    err = geodesic_errors(m, T, truth, target_vertices=at)
    np.testing.assert_allclose(err * np.sqrt(m.area), [0.0, 0.1, 0.2], atol=1e-12)
    assert len(T) == n_target


def write_vts(path, zero_based):
    path.write_text("".join(f"{k + 1}\n" for k in zero_based))
    return path


def test_vts_one_based_and_symmetric_ground_truth(tmp_path):
    """Source M: a grid; target N: the same grid with vertices permuted; a template of 30 points.

    The true map T is scored 0 against the direct ground truth; the left/right
    mirrored map is scored 0 against the symmetric ground truth and flagged flipped.
    """
    n = 11
    m, idx = grid(n)
    perm = np.random.default_rng(5).permutation(m.n_vertices)  # N vertex i is M vertex perm[i]
    inv = np.argsort(perm)
    target = Mesh(m.vertices[perm], inv[m.faces], name="target")
    template = np.random.default_rng(6).choice(m.n_vertices, 30, replace=False)  # template points = M vertices
    mirror = idx[::-1].ravel()  # (i, j) -> (n - 1 - i, j)
    a_vts = write_vts(tmp_path / "A.vts", template)
    a_sym = write_vts(tmp_path / "A.sym.vts", mirror[template])
    b_vts = write_vts(tmp_path / "B.vts", inv[template])
    assert a_vts.read_text().split()[0] == str(template[0] + 1)  # 1-based on disk

    at, truth = read_vts_pairs(a_vts, b_vts, m.n_vertices, target.n_vertices)
    np.testing.assert_array_equal(at, inv[template])
    np.testing.assert_array_equal(truth, template)
    va, sa, vb = (read_vts(p) for p in (a_vts, a_sym, b_vts))

    good = evaluate_vts(m, perm, va, vb, sym_source=sa)
    assert np.all(good.errors == 0)
    assert good.flipped is False
    assert good.sym_summary["mean"] > 0.1

    flipped_map = mirror[perm]
    bad = evaluate_vts(m, flipped_map, va, vb, sym_source=sa)
    assert np.all(bad.sym_errors == 0)
    assert bad.flipped is True
    x = m.vertices[template, 0]
    np.testing.assert_allclose(bad.errors, np.abs(1 - 2 * x) / np.sqrt(m.area), atol=1e-12)
    d = bad.to_dict()
    assert d["flipped"] is True and d["sym"]["max"] == 0.0


def test_vts_pairs_checks_lengths():
    with pytest.raises(ValueError, match="template points"):
        vts_pairs([0, 1, 2], [0, 1])


def test_read_vts_pairs_rejects_zero_based_file(tmp_path):
    p = tmp_path / "bad.vts"
    p.write_text("0\n1\n")
    with pytest.raises(ValueError, match="1-based"):
        read_vts_pairs(p, p, 5, 5)


def test_summary_and_curve():
    e = np.array([0.0, 0.01, 0.02, 0.04, 0.2])
    s = error_summary(e, thresholds=(0.01, 0.05))
    assert s["n"] == 5 and s["median"] == 0.02 and s["max"] == 0.2
    assert s["mean"] == pytest.approx(0.054)
    assert s["under"] == {"0.01": 0.4, "0.05": 0.8}
    np.testing.assert_allclose(cumulative_curve(e, [0, 0.01, 0.1, 1]), [0.2, 0.4, 0.8, 1.0])
    with pytest.raises(ValueError, match="no errors"):
        cumulative_curve([], [0.1])


def test_bad_input_is_named():
    m, _ = grid(5)
    with pytest.raises(ValueError, match="geodesics="):
        geodesic_errors(m, np.zeros(3, int), np.zeros(3, int), geodesics="dijkstra")
    with pytest.raises(ValueError, match="outside"):
        geodesic_errors(m, np.array([0, 99]), np.array([0, 1]))
    with pytest.raises(ValueError, match="target_vertices"):
        geodesic_errors(m, np.zeros(3, int), np.zeros(4, int))
    with pytest.raises(ValueError, match="target_vertices"):
        geodesic_errors(m, np.zeros(3, int), np.zeros(2, int), target_vertices=[0, 5])


def test_flip_on_a_non_manifold_mesh_is_a_clear_error():
    m, _ = grid(5)
    e = np.sort(np.concatenate([m.faces[:, [0, 1]], m.faces[:, [1, 2]], m.faces[:, [2, 0]]]), axis=1)
    edges, counts = np.unique(e, axis=0, return_counts=True)
    i, j = edges[np.flatnonzero(counts == 2)[0]]  # an interior edge; a fin on it makes it non-manifold
    v = np.concatenate([m.vertices, [[0.1, 0.1, 1.0]]])
    f = np.concatenate([m.faces, [[i, j, len(m.vertices)]]])
    with pytest.warns(Warning, match="non-manifold"):
        bad = Mesh(v, f)
    with pytest.raises(ValueError, match="edge-manifold"):
        pairwise_geodesics(bad, [0], [24])
    assert np.isfinite(pairwise_geodesics(bad, [0], [24], geodesics="heat")).all()


def test_disconnected_components_are_infinitely_far():
    m, _ = grid(5)
    v = np.concatenate([m.vertices, m.vertices + [5.0, 0, 0]])
    f = np.concatenate([m.faces, m.faces + m.n_vertices])
    with pytest.warns(Warning):
        two = Mesh(v, f)
    d = pairwise_geodesics(two, [0, 0], [1, 25 + 1])
    assert np.isfinite(d[0]) and np.isinf(d[1])


@pytest.mark.slow
@pytest.mark.skipif(not FAUST.is_dir(), reason=f"needs {FAUST} (../shared/data/FAUST_r5k_BCICP)")
def test_faust_flip_and_heat_agree_with_exact():
    """On a real FAUST pair, default (flip) and heat errors against MMP on a sample of template points."""
    from scipy.spatial import cKDTree

    from shapediffs.mesh import load_mesh

    a, b = (load_mesh(FAUST / f"tr_reg_00{i}.off") for i in (0, 1))
    va = read_vts(FAUST / "corres" / "tr_reg_000.vts", a.n_vertices)
    vb = read_vts(FAUST / "corres" / "tr_reg_001.vts", b.n_vertices)
    T = cKDTree(a.vertices).query(b.vertices)[1]  # a crude map with small and large errors
    at, truth = vts_pairs(va, vb)
    sub = np.random.default_rng(0).choice(at.size, 25, replace=False)
    exact = geodesic_errors(a, T, truth[sub], target_vertices=at[sub], geodesics="exact")
    flip = geodesic_errors(a, T, truth[sub], target_vertices=at[sub], geodesics="flip")
    heat = geodesic_errors(a, T, truth[sub], target_vertices=at[sub], geodesics="heat")
    assert np.all(flip >= exact - 1e-9)
    np.testing.assert_allclose(flip, exact, rtol=0.05, atol=1e-9)
    assert abs(heat.mean() - exact.mean()) < 0.05 * exact.mean()
