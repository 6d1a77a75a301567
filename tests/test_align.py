"""Aligning two collections without a cross map (Section 7.3, Figures 12 and 13).

Each collection is described by the singular values of its own pairwise
differences; the best permutation is found exhaustively (n <= 8) or by the
quadratic-assignment solver (checked against the exhaustive result).
"""

import itertools
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import shared_data

from shapediffs.analysis.alignment import (
    EXHAUSTIVE_MAX,
    align_collections,
    align_difference_sets,
    align_pairwise,
    leading_block,
    pair_descriptors,
    pair_differences,
    pairwise_descriptors,
)
from shapediffs.analysis.qap import QAP, permutation_scores
from shapediffs.analysis.weights import KindWeights
from shapediffs.bases import lb_basis
from shapediffs.collection import compute_differences
from shapediffs.datasets import sphere_bumps
from shapediffs.difference_sets import pairwise_differences

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "benchmarks"))
from faust_experiments import FaustBases, alignment_benchmark, load_faust  # noqa: E402

FAUST_PEOPLE = range(5)


def _planted(rng, n, c, noise):
    """Descriptors of B = those of A permuted by ``perm`` (dB[perm[i], perm[j]] = dA[i, j]) plus noise."""
    dA = rng.normal(size=(n, n, c))
    perm = rng.permutation(n)
    dB = np.empty_like(dA)
    dB[np.ix_(perm, perm)] = dA
    return dA, dB + noise * rng.normal(size=dB.shape), perm


def test_permutation_scores_definition():
    rng = np.random.default_rng(0)
    dA, dB, perm = _planted(rng, 5, 3, 0.1)
    p = rng.permutation(5)
    brute = sum(((dA[i, j] - dB[p[i], p[j]]) ** 2).sum() for i in range(5) for j in range(5) if i != j)
    assert permutation_scores(dA, dB, p) == pytest.approx(brute)
    assert permutation_scores(dA, dB, [p, perm]).shape == (2,)


def test_exhaustive_top_k_is_exact():
    rng = np.random.default_rng(1)
    dA, dB, perm = _planted(rng, 6, 4, 0.3)
    al = align_collections(dA, dB, top=5)
    assert al.solver == "exhaustive" and (al.best == perm).all()
    allp = np.array(list(itertools.permutations(range(6))))
    s = permutation_scores(dA, dB, allp)
    assert np.allclose(al.scores, np.sort(s)[:5])
    assert (np.diff(al.scores) >= 0).all()


def test_swap_gains_match_brute_force():
    rng = np.random.default_rng(2)
    dA, dB, _ = _planted(rng, 7, 3, 1.0)
    q = QAP(dA, dB)
    p = rng.permutation(7)
    G = q.swap_gains(p)
    for r, s in itertools.combinations(range(7), 2):
        pp = p.copy()
        pp[r], pp[s] = pp[s], pp[r]
        assert q.gain(pp) - q.gain(p) == pytest.approx(G[r, s], abs=1e-9)
        assert q.score(pp) == pytest.approx(permutation_scores(dA, dB, pp))


@pytest.mark.parametrize("seed", [3, 4, 5])
def test_qap_agrees_with_exhaustive(seed):
    rng = np.random.default_rng(seed)
    dA, dB, perm = _planted(rng, EXHAUSTIVE_MAX, 5, 0.8)
    ex = align_collections(dA, dB, top=2, solver="exhaustive")
    qa = align_collections(dA, dB, top=2, solver="qap", seed=seed)
    assert (ex.permutations[0] == qa.permutations[0]).all()
    assert ex.scores[0] == pytest.approx(qa.scores[0])
    assert qa.scores[1] >= ex.scores[1] - 1e-9  # the runner-up is heuristic but never better than exact


@pytest.mark.slow
def test_qap_n50_recovers_the_planted_permutation():
    rng = np.random.default_rng(6)
    dA, dB, perm = _planted(rng, 50, 40, 1.0)
    al = align_collections(dA, dB, top=2)
    assert al.solver == "qap" and (al.best == perm).all()
    assert al.scores[0] == pytest.approx(permutation_scores(dA, dB, perm))


def test_pair_differences_are_relative_differences():
    rng = np.random.default_rng(7)
    X = np.stack([np.eye(4) + 0.1 * rng.normal(size=(4, 4)) for _ in range(3)])
    P = pair_differences(X)
    assert np.allclose(P[1, 2], np.linalg.inv(X[1]) @ X[2])
    assert np.allclose(P[0, 0], np.eye(4))
    d = pair_descriptors(X, X, n_zero=0)
    assert d.shape == (3, 3, 8)
    assert leading_block(X, 2).shape == (3, 2, 2)


# ---------------------------------------------------------------------------
# spheres against differently tessellated ellipsoids
# ---------------------------------------------------------------------------


@pytest.fixture(scope="module")
def grids():
    a = sphere_bumps(8)
    b = sphere_bumps(8, tessellation_seed=1, axes=(1.2, 1.0, 0.9), prefix="ellipsoid")
    # bump one larger than bump two: the swap (i, j) -> (j, i), an isometry of the
    # spheres, does not map the subset to itself
    lower = [s for s in range(64) if a.grid_index[s, 0] > a.grid_index[s, 1]]
    return a, b, lower


def _sphere_sets(grids, subset, seed):
    a, b, _ = grids
    shuffle = np.random.default_rng(seed).permutation(len(subset))
    da = compute_differences([a.meshes[i] for i in subset], basis="lb-hat", k=30)
    db = compute_differences([b.meshes[subset[i]] for i in shuffle], basis="lb-hat", k=30)
    return da, db, np.argsort(shuffle)


def test_spheres_exhaustive_recovers_grid_order(grids):
    _, _, lower = grids
    subset = [lower[i] for i in (0, 3, 7, 11, 15, 19, 23, 27)]
    da, db, truth = _sphere_sets(grids, subset, 0)
    al = align_difference_sets(da, db, top=2)
    assert al.solver == "exhaustive"
    assert (al.best == truth).all()
    d = al.to_dict()
    assert d["alignments"][0]["pairs"] == [[da.names[i], db.names[truth[i]]] for i in range(8)]
    qa = align_difference_sets(da, db, top=2, solver="qap")
    assert (qa.best == truth).all() and qa.scores[0] == pytest.approx(al.scores[0])


def test_spheres_qap_recovers_grid_order(grids):
    _, _, lower = grids
    da, db, truth = _sphere_sets(grids, lower, 1)  # 28 shapes
    al = align_difference_sets(da, db, top=2)
    assert al.solver == "qap" and (al.best == truth).all()


def _ellipsoid_pairs(grids, subset):
    _, b, _ = grids
    meshes = [b.meshes[i] for i in subset]
    bases = [lb_basis(m, 30) for m in meshes]
    return pairwise_differences(bases, lambda i, j: np.arange(meshes[j].n_vertices), k=30, basis="lb-hat")


@pytest.mark.slow
def test_pairwise_alignment_recovers_grid_order_for_any_base(grids):
    """Spheres against ellipsoids, each collection described by its own pairwise
    differences: the truth ranks first, and the ranking is the same whichever
    ellipsoid comes first (the base of a DifferenceSet) and in whatever order."""
    a, _, lower = grids
    subset = [lower[i] for i in (0, 3, 7, 11, 15, 19)]
    meshes = [a.meshes[i] for i in subset]
    pa = pairwise_differences(
        [lb_basis(m, 30) for m in meshes], lambda i, j: np.arange(meshes[j].n_vertices), k=30, basis="lb-hat"
    )
    ref = None
    for seed in range(4):
        order = np.random.default_rng(seed).permutation(len(subset))
        pb = _ellipsoid_pairs(grids, [subset[i] for i in order])
        al = align_pairwise(pa, pb, top=2)
        assert (al.best == np.argsort(order)).all(), seed
        got = _named(al, pa, pb)
        assert ref is None or got == ref
        ref = got
    d = pairwise_descriptors(pa, k=10)
    assert d.shape == (6, 6, 10 + 9)  # conformal part without its constant mode


# ---------------------------------------------------------------------------
# FAUST: 5 people in pose p against the same 5 in pose q
# ---------------------------------------------------------------------------


@pytest.fixture(scope="module")
def faust(eig_cache):
    folder = shared_data("FAUST_r5k_BCICP")
    shapes = load_faust(folder, [10 * p + q for p in FAUST_PEOPLE for q in range(10)])
    return FaustBases(shapes, k=30, k_target=60, cache_dir=eig_cache)  # bases shared with test_analogies


@pytest.mark.slow
def test_faust_alignment_of_people_across_poses(faust, capsys):
    r = alignment_benchmark(faust, FAUST_PEOPLE)
    with capsys.disabled():
        print(
            f"\n[measured] FAUST alignment, 5 people in pose p vs the same 5 in pose q (shuffled, no cross map, "
            f"pairwise differences): best permutation right for {r['rate']:.3f} of {r['n']} pose pairs "
            f"(chance 1/120), second for {r['second_rate']:.3f}"
        )
    assert r["n"] == 90
    assert r["rate"] >= 0.95  # measured 0.978 (88 of 90; relative differences on a base: 0.933)


def _named(al, pa, pb, top=2):
    """The top permutations as sets of (name in A, name in B) pairs, with their scores."""
    return [
        (frozenset((pa.names[i], pb.names[j]) for i, j in enumerate(p)), round(float(s), 9))
        for p, s in zip(al.permutations[:top], al.scores[:top], strict=True)
    ]


@pytest.mark.slow
def test_faust_alignment_does_not_depend_on_base_or_file_order(faust):
    """Every rotation of either collection's file order (hence every choice of the first
    shape, which a DifferenceSet would take as its base) gives the same ranking."""
    people = list(FAUST_PEOPLE)
    for p, q in ((0, 5), (3, 8), (5, 7)):
        ref = None
        for r in range(len(people)):
            a = [10 * s + p for s in people[r:] + people[:r]]
            b = [10 * s + q for s in people[-r:] + people[:-r]][::-1]
            pa, pb = faust.pairwise(a), faust.pairwise(b)
            got = _named(align_pairwise(pa, pb), pa, pb)
            assert ref is None or got == ref, (p, q, r)
            ref = got


@pytest.mark.slow
def test_faust_alignment_with_the_extrinsic_part(faust, capsys):
    """The extrinsic part across poses: each pair's E sees the two people in one pose, which differs between
    the collections; the rates are printed (docs/applications.md, section 4)."""
    both = alignment_benchmark(faust, FAUST_PEOPLE, weights=KindWeights(extrinsic=1.0))
    only = alignment_benchmark(faust, FAUST_PEOPLE, weights=KindWeights(area=0.0, conformal=0.0, extrinsic=1.0))
    with capsys.disabled():
        print(
            f"\n[measured] FAUST alignment across poses with the extrinsic part: V + R + E {both['rate']:.3f}, "
            f"E alone {only['rate']:.3f} of {both['n']} pose pairs (V + R alone: 0.978)"
        )
    assert both["n"] == only["n"] == 90
    assert both["rate"] >= 0.85 and only["rate"] >= 0.4  # measured 0.911 and 0.511 (chance 1/120)
