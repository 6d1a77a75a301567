"""Shape analogies (Section 7.3): with and without a cross map.

Synthetic checks of the formulas, the two-bump spheres (exact answers known
from the grid) and FAUST (``../shared/data/FAUST_r5k_BCICP``, cross maps from
the ``.vts`` files).  The FAUST experiment uses people 0-4 (50 meshes, every
pose): 5 x 4 ordered person pairs x 10 x 9 ordered pose pairs = 1800 analogies.
"""

import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import shared_data
from scipy.spatial import cKDTree
from scipy.stats import ortho_group

from shapediffs.analysis.analogies import (
    analogy_scores,
    collection_analogy,
    invariant_analogy_scores,
    pairwise_analogy,
    rank_analogy,
)
from shapediffs.analysis.invariants import invariant_descriptor
from shapediffs.analysis.multiple import invariant_multiple_analogies, multiple_analogies
from shapediffs.analysis.weights import KindWeights
from shapediffs.bases import lb_basis
from shapediffs.collection import compute_differences
from shapediffs.correspondence import read_vts, template_correspondence
from shapediffs.datasets import sphere_bumps
from shapediffs.difference_sets import pairwise_differences
from shapediffs.maps import FunctionalMap

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "benchmarks"))
from faust_experiments import (  # noqa: E402
    FaustBases,
    analogy_benchmark,
    load_faust,
    multiple_analogy_benchmark,
    person_pose,
)

FAUST_PEOPLE = range(5)


def _spd(rng, k):
    X = rng.normal(size=(k, k))
    return np.eye(k) + 0.1 * (X @ X.T) / k


# ---------------------------------------------------------------------------
# formulas
# ---------------------------------------------------------------------------


def test_analogy_scores_find_the_conjugate():
    rng = np.random.default_rng(0)
    k = 12
    G = rng.normal(size=(k, k)) + 3 * np.eye(k)  # L2(A) -> L2(C)
    V_AB, R_AB = _spd(rng, k), _spd(rng, k)
    Gi = np.linalg.inv(G)
    V_CX = np.stack([_spd(rng, k) for _ in range(6)])
    R_CX = np.stack([_spd(rng, k) for _ in range(6)])
    V_CX[4], R_CX[4] = G @ V_AB @ Gi, G @ R_AB @ Gi  # D = "B seen from C"
    s = analogy_scores(V_AB, R_AB, V_CX, R_CX, G)
    assert s[4] == pytest.approx(0, abs=1e-18 + 1e-12 * s.max())
    assert np.argmin(s) == 4
    r = rank_analogy(s, [f"x{i}" for i in range(6)])
    assert r.best == "x4" and r.to_dict()["ranking"][0]["name"] == "x4"
    # area only / conformal only
    assert np.argmin(analogy_scores(V_AB, None, V_CX, None, G, weights=KindWeights(conformal=0))) == 4
    with pytest.raises(ValueError, match="cross map"):
        analogy_scores(V_AB, R_AB, V_CX, R_CX, G[:, :-1])


def test_invariant_descriptors():
    rng = np.random.default_rng(1)
    k = 10
    V = _spd(rng, k) @ _spd(rng, k)  # a non-symmetric product, like V_i^-1 V_j
    Q = ortho_group.rvs(k, random_state=2)
    P = rng.normal(size=(k, k)) + 3 * np.eye(k)
    s = invariant_descriptor(V)
    assert np.allclose(s, invariant_descriptor(Q.T @ V @ Q))  # orthogonal conjugation
    e = invariant_descriptor(V, invariant="spectrum")
    assert np.allclose(e, invariant_descriptor(np.linalg.solve(P, V @ P), invariant="spectrum"))  # any conjugation
    assert (np.diff(s) <= 0).all() and (np.diff(e) <= 0).all()
    R = np.diag(np.r_[0.0, np.linspace(2, 1, k - 1)])
    assert invariant_descriptor(R, kind="conformal").size == k - 1  # the constant mode is dropped
    assert invariant_descriptor(V, n_values=3).size == 3
    X = np.stack([Q.T @ V @ Q, _spd(rng, k)])
    assert np.argmin(invariant_analogy_scores(V, None, X, None, weights=KindWeights(conformal=0))) == 0


def test_faust_reader(tmp_path):
    (tmp_path / "a.vts").write_text("1\n3\n3\n")
    assert read_vts(tmp_path / "a.vts").tolist() == [0, 2, 2]
    with pytest.raises(ValueError, match="1-based"):
        (tmp_path / "b.vts").write_text("0\n1\n")
        read_vts(tmp_path / "b.vts")
    assert person_pose("tr_reg_042") == (4, 2)
    assert person_pose("tr_reg_007.off") == (0, 7)
    with pytest.raises(ValueError):
        person_pose("mesh052")
    # Y has 4 vertices; template points hit vertices 0, 2, 2 of Y and 5, 6, 7 of X
    vy = np.array([[0, 0, 0], [0.1, 0, 0], [1, 0, 0], [1.2, 0, 0]], dtype=float)
    T = template_correspondence([5, 6, 7], [0, 2, 2], vy)
    # vertex 2 takes the first template point hitting it; 1 and 3 their nearest matched vertex's image
    assert T.tolist() == [5, 5, 6, 6]


# ---------------------------------------------------------------------------
# spheres: exact answers from the grid
# ---------------------------------------------------------------------------


@pytest.fixture(scope="module")
def spheres():
    c = sphere_bumps(8)
    return c, compute_differences(c.meshes, basis="lb-hat", k=30)


CASES = [
    ((0, 0), (1, 0), (3, 4)),
    ((0, 0), (0, 2), (5, 1)),
    ((2, 2), (3, 2), (4, 5)),
    ((1, 1), (2, 3), (3, 3)),
    ((4, 4), (3, 4), (6, 2)),
]


@pytest.mark.parametrize("invariant", [None, "singular"])
def test_collection_analogy_on_the_grid(spheres, invariant):
    """(i, j) -> (i + di, j + dj) is to (i', j') as ? is to ...: (i' + di, j' + dj)."""
    c, d = spheres
    s = lambda ij: 8 * ij[0] + ij[1]  # noqa: E731
    for a, b, cc in CASES:
        want = (cc[0] + b[0] - a[0], cc[1] + b[1] - a[1])
        r = collection_analogy(d, d.names[s(a)], d.names[s(b)], d.names[s(cc)], invariant=invariant)
        assert tuple(c.grid_index[r.order[0]]) == want, (a, b, cc, invariant)
        assert r.best == d.names[s(want)]


@pytest.mark.slow
def test_pairwise_analogy_on_the_grid_for_any_order(spheres):
    """Without a cross map, from the differences between the shapes themselves (A the base
    of V_AB, C of V_CX, each in its own basis): the grid answer, whatever the order of the
    shapes (so whichever is first, the base of a DifferenceSet)."""
    c, _ = spheres
    sub = [8 * i + j for i in range(4) for j in range(4)]  # the 4 x 4 corner of the grid
    bases = {i: lb_basis(c.meshes[i], 30) for i in sub}
    # cases that singular values resolve (they cannot tell every bump change from its mirror image)
    cases = [((0, 1), (0, 3), (2, 0)), ((0, 0), (0, 1), (2, 2)), ((1, 1), (2, 2), (0, 1))]
    ref = {}
    for seed in range(3):
        order = [sub[i] for i in np.random.default_rng(seed).permutation(len(sub))]
        pw = pairwise_differences(
            [bases[i] for i in order],
            lambda i, j, o=order: np.arange(c.meshes[o[j]].n_vertices),
            [c.names[i] for i in order],
            k=30,
            basis="lb-hat",
        )
        for a, b, cc in cases:
            want = (cc[0] + b[0] - a[0], cc[1] + b[1] - a[1])
            r = pairwise_analogy(pw, *(c.names[8 * x[0] + x[1]] for x in (a, b, cc)))
            assert r.best == c.names[8 * want[0] + want[1]], (seed, a, b, cc)
            by_name = dict(zip(r.names, np.round(r.scores, 9), strict=True))
            assert ref.setdefault((a, b, cc), by_name) == by_name  # the same scores in every order


@pytest.fixture(scope="module")
def sphere_and_ellipsoid():
    """Two parallel collections on the same grid subset: spheres, and differently
    tessellated ellipsoids; the map between the two bases by nearest neighbour."""
    a = sphere_bumps(8)
    b = sphere_bumps(8, tessellation_seed=1, axes=(1.2, 1.0, 0.9), prefix="ellipsoid")
    subset = [0, 9, 10, 18, 20, 27, 33, 41, 45, 54, 56, 63]
    shuffle = np.random.default_rng(3).permutation(len(subset))
    da = compute_differences([a.meshes[i] for i in subset], basis="lb-hat", k=30)
    # the two bases correspond (shape 1 of each), as the base cat and lion of Figure 10
    base_pos = int(np.flatnonzero(shuffle == 0)[0])
    db = compute_differences([b.meshes[subset[i]] for i in shuffle], base=base_pos, basis="lb-hat", k=30)
    axes = np.array(b.params["axes"])
    base_b = b.meshes[0]
    base_a = a.meshes[0]
    # shapes have bumps: compare directions on the unit sphere
    ua = base_a.vertices / np.linalg.norm(base_a.vertices, axis=1, keepdims=True)
    ub = base_b.vertices / axes
    ub /= np.linalg.norm(ub, axis=1, keepdims=True)
    T = cKDTree(ua).query(ub)[1]  # T: base_b -> base_a
    G = FunctionalMap.from_p2p(T, da.basis, db.basis).matrix  # L2(base_a) -> L2(base_b)
    return da, db, G, np.argsort(shuffle), (a, b, subset, shuffle)


@pytest.mark.slow
def test_multiple_analogies_sphere_to_ellipsoid(sphere_and_ellipsoid):
    da, db, G, truth, _ = sphere_and_ellipsoid
    for metric in ("pca", "commutation"):
        m = multiple_analogies(
            da.area, db.area, G, R1=da.conformal, R2=db.conformal, metric=metric, names1=da.names, names2=db.names
        )
        assert (m.assignment == truth).all(), metric
        assert np.mean(m.nearest == truth) >= 0.75, metric
        rows = m.to_dict()["matches"]
        assert rows[0]["name"] == da.names[0] and rows[0]["assigned_name"] == db.names[truth[0]]
    m = multiple_analogies(da.area, db.area, G, R1=da.conformal, R2=db.conformal, transport_by="pinv")
    assert np.mean(m.assignment == truth) >= 0.75
    # without the cross map: singular values only
    m = invariant_multiple_analogies(da.area, db.area, R1=da.conformal, R2=db.conformal)
    assert np.mean(m.assignment == truth) >= 0.75


def test_multiple_analogies_errors(sphere_and_ellipsoid):
    da, db, G, _, _ = sphere_and_ellipsoid
    with pytest.raises(ValueError, match="R1 and R2"):
        multiple_analogies(da.area, db.area, G)
    with pytest.raises(ValueError, match="metric"):
        multiple_analogies(da.area, db.area, G, weights=KindWeights(conformal=0), metric="nope")


# ---------------------------------------------------------------------------
# FAUST
# ---------------------------------------------------------------------------


@pytest.fixture(scope="module")
def faust(eig_cache):
    folder = shared_data("FAUST_r5k_BCICP")
    shapes = load_faust(folder, [10 * p + q for p in FAUST_PEOPLE for q in range(10)])
    # one eigen-solve per mesh, shared by every FAUST test module of the run (conftest.eig_cache)
    fb = FaustBases(shapes, k=30, k_target=60, cache_dir=eig_cache)
    for s in shapes:
        fb.basis(s.index)
    return fb


def _report(capsys, text):
    with capsys.disabled():
        print(f"\n[measured] {text}")


@pytest.mark.slow
def test_faust_cross_map_is_nearly_orthogonal(faust):
    G = faust.cross_map(0, 10)  # person 0 -> person 1, pose 0
    sv = np.linalg.svd(G[:10, :10], compute_uv=False)
    assert sv.max() < 1.2 and sv.min() > 0.5  # a near-isometric map on the low frequencies


@pytest.mark.slow
def test_faust_analogies_with_cross_map(faust, capsys):
    """ "pose q of s is to pose p of s as ? is to pose p of t": pose q of t, among t's 10 poses."""
    r = analogy_benchmark(faust, FAUST_PEOPLE)
    _report(
        capsys,
        f"FAUST analogies with the .vts cross map: top-1 {r['top1']:.3f}, top-3 {r['top3']:.3f} "
        f"over {r['n']} analogies (people 0-4, all pose pairs; chance 0.1 / 0.3)",
    )
    assert r["n"] == 5 * 4 * 10 * 9
    assert r["top3"] >= 0.9  # measured 0.947
    assert r["top1"] >= 0.65  # measured 0.728


@pytest.mark.slow
def test_faust_analogies_without_cross_map(faust, capsys):
    r = analogy_benchmark(faust, FAUST_PEOPLE, cross_map=False)
    _report(
        capsys,
        f"FAUST analogies without a cross map (singular values): top-1 {r['top1']:.3f}, "
        f"top-3 {r['top3']:.3f} over {r['n']} analogies",
    )
    assert r["top3"] >= 0.7  # measured 0.771
    assert r["top1"] >= 0.4  # measured 0.498


@pytest.mark.slow
def test_faust_multiple_analogies(faust, capsys):
    """Figure 10 on FAUST: the 10 poses of person s matched with those of person t."""
    res = {}
    for name, kw in (
        ("pca", dict(metric="pca")),
        ("commutation", dict(metric="commutation")),
        ("no map", dict(cross_map=False)),
    ):
        res[name] = r = multiple_analogy_benchmark(faust, FAUST_PEOPLE, **kw)
        _report(
            capsys,
            f"FAUST multiple analogies ({name}): one-to-one {r['assignment_accuracy']:.3f}, "
            f"nearest {r['nearest_accuracy']:.3f}, all 10 poses right in {r['perfect']:.2f} of "
            f"{r['n_pairs']} person pairs",
        )
    assert res["pca"]["assignment_accuracy"] >= 0.9  # measured 0.96
    assert res["commutation"]["assignment_accuracy"] >= 0.9  # measured 0.98
    assert res["no map"]["assignment_accuracy"] >= 0.6  # measured 0.75


def test_analyses_take_the_value_types_and_name_what_they_got():
    """A DifferenceSet / PairwiseDifferences by type, not anything with names and arrays: a clear TypeError."""
    from shapediffs.analysis.alignment import align_pairwise
    from shapediffs.analysis.explore import ROIExplorer

    d = compute_differences(sphere_bumps(2, subdivisions=2).meshes, k=8)
    stacked = {"names": d.names, "area": d.arrays("area"), "conformal": d.arrays("conformal")}
    with pytest.raises(TypeError, match="diffs must be a DifferenceSet"):
        collection_analogy(stacked, 0, 1, 2)
    with pytest.raises(TypeError, match="pairs must be a PairwiseDifferences"):
        pairwise_analogy(d, 0, 1, 2)
    with pytest.raises(TypeError, match="pairs_a must be a PairwiseDifferences"):
        align_pairwise(d, d)
    with pytest.raises(TypeError, match="diffs must be a DifferenceSet"):
        ROIExplorer(stacked, [np.ones(d.basis.mesh.n_vertices, bool)])
    assert collection_analogy(d, d.names[0], 1, 2).names[0] in d.names  # names and indices alike
