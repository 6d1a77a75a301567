"""Bad arguments to the public functions give a TypeError or ValueError naming the argument,
never a raw numpy / attribute / index error from inside, nor a silently wrong result."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

from shapediffs.analysis.shape_space import DifferencePCA, default_heat_time, variability
from shapediffs.bases import hat_basis, lb_basis, normalize_signs
from shapediffs.collection import compute_differences
from shapediffs.datasets import sphere_bumps
from shapediffs.differences import (
    ShapeDifference,
    area_difference,
    area_distortion,
    commutation_residual,
    compose,
    difference_from_gram,
    gram,
    inverse,
    localize,
    relative_difference,
    shape_difference,
    shape_differences,
    stack,
    transport,
)
from shapediffs.fuzzy import gaussian_fuzzy_map
from shapediffs.maps import FunctionalMap, check_p2p, least_scores, nearest_neighbors, p2p_matrix

K = 8


@pytest.fixture(scope="module")
def W():
    """Three spheres; bases on the first two; differences from each of them."""
    meshes = sphere_bumps(2, subdivisions=2).meshes
    M, N, P = meshes[:3]
    BM, BN, BP = lb_basis(M, K), lb_basis(N, K), lb_basis(P, 3 * K)
    F = FunctionalMap.identity(BM, BP)
    G = FunctionalMap.identity(BN, BP)
    VM, RM = shape_differences(F)
    VN, _ = shape_differences(G)
    pca = DifferencePCA().fit([VM, RM, VM])
    return {
        "M": M,
        "N": N,
        "BM": BM,
        "BN": BN,
        "BP": BP,
        "HM": hat_basis(M),
        "F": F,
        "G": G,
        "VM": VM,
        "RM": RM,
        "VN": VN,
        "pca": pca,
        "n": M.n_vertices,
    }


NAN = np.full((K, K), np.nan)
INF = np.diag(np.full(K, np.inf))
CPLX = np.eye(K) * (1 + 1j)

CASES = {
    # maps.py
    "fmap nan": (lambda w: FunctionalMap(np.full((3 * K, K), np.nan), w["BM"], w["BP"]), ValueError, "matrix.*NaN"),
    "fmap inf": (
        lambda w: FunctionalMap(np.full((3 * K, K), np.inf), w["BM"], w["BP"]),
        ValueError,
        "matrix.*infinite",
    ),
    "fmap complex": (lambda w: FunctionalMap(np.ones((3 * K, K)) * 1j, w["BM"], w["BP"]), TypeError, "matrix.*complex"),
    "fmap string": (lambda w: FunctionalMap("F", w["BM"], w["BP"]), TypeError, "matrix"),
    "fmap list": (lambda w: FunctionalMap([[1.0]], w["BM"], w["BP"]), ValueError, "matrix.*shape"),
    "fmap source": (lambda w: FunctionalMap(np.eye(K), "M", w["BN"]), TypeError, "source"),
    "fmap target": (lambda w: FunctionalMap(np.eye(K), w["BM"], None), TypeError, "target"),
    "p2p bool": (lambda w: FunctionalMap.from_p2p(np.ones(w["n"], bool), w["BM"], w["BP"]), TypeError, "T.*boolean"),
    "p2p string": (lambda w: FunctionalMap.from_p2p("0 1 2", w["BM"], w["BP"]), TypeError, "T"),
    "p2p nan": (lambda w: FunctionalMap.from_p2p(np.full(w["n"], np.nan), w["BM"], w["BP"]), ValueError, "NaN"),
    "p2p source": (lambda w: FunctionalMap.from_p2p(np.arange(w["n"]), w["M"], w["BP"]), TypeError, "source"),
    "p2p uint64 2**63": (
        lambda w: FunctionalMap.from_p2p(np.full(w["n"], 2**63, dtype=np.uint64), w["BM"], w["BP"]),
        ValueError,
        "T: entry 0 is 9223372036854775808, outside",
    ),
    "p2p uint64 2**63 hat": (
        lambda w: FunctionalMap.from_p2p(np.full(w["n"], 2**63, dtype=np.uint64), w["HM"], w["BP"]),
        ValueError,
        "T: entry 0 is 9223372036854775808, outside",
    ),
    # collection/executor.py: the base and the collection
    "collection base bool": (lambda w: compute_differences([w["M"], w["N"]], base=True, k=K), TypeError, "base"),
    "collection base range": (lambda w: compute_differences([w["M"], w["N"]], base=7, k=K), ValueError, "base=7"),
    "collection base name": (
        lambda w: compute_differences([w["M"], w["N"]], base="nope", k=K),
        ValueError,
        r"base='nope' is not a shape name.*names: '",
    ),
    "collection empty": (lambda w: compute_differences([], k=K), ValueError, "meshes is empty"),
    # fuzzy.py: the generated fuzzy maps
    "fuzzy map complex T": (
        lambda w: gaussian_fuzzy_map(w["M"], np.arange(w["n"]) + 0.5j, 0.1),
        TypeError,
        "T.*complex",
    ),
    "fuzzy map T uint64 2**63": (
        lambda w: gaussian_fuzzy_map(w["M"], np.full(w["n"], 2**63, dtype=np.uint64), 0.1),
        ValueError,
        "T: entry 0",
    ),
    "fuzzy map T range": (lambda w: gaussian_fuzzy_map(w["M"], np.full(3, w["n"]), 0.1), ValueError, "T: entry 0"),
    "fuzzy map complex sigma": (lambda w: gaussian_fuzzy_map(w["M"], np.arange(3), 0.1 + 1j), TypeError, "sigma"),
    "fuzzy map nan sigma": (lambda w: gaussian_fuzzy_map(w["M"], np.arange(3), np.nan), ValueError, "sigma"),
    "check_p2p bool": (lambda w: check_p2p(np.ones(5, bool), 5, 5), TypeError, "boolean"),
    "p2p_matrix string": (lambda w: p2p_matrix("abc", 5), TypeError, "T"),
    "p2p_matrix range": (lambda w: p2p_matrix(np.array([0, 7]), 5), ValueError, "T"),
    "fuzzy string": (lambda w: FunctionalMap.from_fuzzy("P", w["BM"], w["BP"]), TypeError, "P"),
    "fuzzy target": (lambda w: FunctionalMap.from_fuzzy(sp.identity(w["n"]), w["BM"], 3), TypeError, "target"),
    "identity source": (lambda w: FunctionalMap.identity("BM", w["BP"]), TypeError, "source"),
    "correspondence string": (
        lambda w: FunctionalMap.from_correspondence("T.txt", w["BM"], w["BP"]),
        TypeError,
        "correspondence",
    ),
    "compose other": (lambda w: w["F"].compose(np.eye(K)), TypeError, "other"),
    "compose meshes": (
        lambda w: FunctionalMap.identity(w["BN"], w["BN"]).compose(FunctionalMap.identity(w["BM"], w["BP"])),
        ValueError,
        "other.*mesh",
    ),
    "transfer string": (lambda w: w["F"].transfer("f"), TypeError, "f"),
    "transfer length": (lambda w: w["F"].transfer(np.ones(5)), ValueError, "f"),
    "nn string": (lambda w: nearest_neighbors("q", np.ones((3, 2))), TypeError, "queries"),
    "nn dims": (lambda w: nearest_neighbors(np.ones((3, 2)), np.ones((3, 4))), ValueError, "points"),
    "scores offsets": (lambda w: least_scores(np.ones((3, 2)), np.ones((4, 2)), np.ones(3)), ValueError, "offsets"),
    # bases.py
    "lb mesh": (lambda w: lb_basis("mesh.off", K), TypeError, "mesh"),
    "lb k string": (lambda w: lb_basis(w["M"], "8"), TypeError, "k"),
    "lb k float": (lambda w: lb_basis(w["M"], 8.5), TypeError, "k"),
    "lb k bool": (lambda w: lb_basis(w["M"], True), TypeError, "k"),
    "hat mesh": (lambda w: hat_basis(np.ones((3, 3))), TypeError, "mesh"),
    "project string": (lambda w: w["BM"].project("f"), TypeError, "f"),
    "project length": (lambda w: w["BM"].project(np.ones(5)), ValueError, "f"),
    "hat project length": (lambda w: w["HM"].project(np.ones(5)), ValueError, "f"),
    "reconstruct length": (lambda w: w["BM"].reconstruct(np.ones(3)), ValueError, "c"),
    "truncate string": (lambda w: w["BM"].truncate("3"), TypeError, "k"),
    "heat nan": (lambda w: w["BM"].heat_kernel(np.nan), ValueError, "t"),
    "heat vertices": (lambda w: w["BM"].heat_kernel(1.0, vertices=[10**6]), ValueError, "vertices"),
    "signs string": (lambda w: normalize_signs("phi", np.ones(3)), TypeError, "eigenvectors"),
    # differences.py
    "diff string": (lambda w: ShapeDifference("V", "area", w["BM"]), TypeError, "matrix"),
    "diff basis": (lambda w: ShapeDifference(np.eye(K), "area", "BM"), TypeError, "basis"),
    "diff nan": (lambda w: ShapeDifference(NAN, "area", w["BM"]), ValueError, "matrix.*NaN"),
    "diff complex": (lambda w: ShapeDifference(CPLX, "area", w["BM"]), TypeError, "complex"),
    "shape_difference fmap": (lambda w: shape_difference("F", "area"), TypeError, "fmap"),
    "area_difference array": (lambda w: area_difference(np.eye(K)), TypeError, "fmap"),
    "gram fmap": (lambda w: gram(np.eye(K), "area"), TypeError, "fmap"),
    "gram kind": (lambda w: gram(w["F"], "volume"), ValueError, "kind"),
    "from_gram basis": (lambda w: difference_from_gram("B", "area", np.eye(K)), TypeError, "basis"),
    "from_gram nan": (lambda w: difference_from_gram(w["BM"], "area", NAN), ValueError, "G"),
    "compose meshes D": (lambda w: compose(w["VM"], w["VN"]), ValueError, "D2.*different mesh"),
    "relative meshes": (lambda w: relative_difference(w["VM"], w["VN"]), ValueError, "D_j.*different mesh"),
    "compose string": (lambda w: compose(w["VM"], "V"), TypeError, "D2"),
    "compose nan": (lambda w: compose(w["VM"], NAN), ValueError, "D2.*NaN"),
    "compose inf": (lambda w: compose(INF, w["VM"]), ValueError, "D1.*infinite"),
    "compose size": (lambda w: compose(np.eye(3), np.eye(4)), ValueError, "D2"),
    "inverse string": (lambda w: inverse("V"), TypeError, "D"),
    "inverse square": (lambda w: inverse(np.ones((3, 4))), ValueError, "D.*square"),
    "transport G": (lambda w: transport(w["VM"], "G"), TypeError, "G"),
    "transport basis": (lambda w: transport(w["VM"], np.eye(K), basis="B"), TypeError, "basis"),
    "transport nan": (lambda w: transport(w["VM"], NAN), ValueError, "G.*NaN"),
    "residual G": (lambda w: commutation_residual(w["VM"], w["VM"], "G"), TypeError, "G"),
    "residual shapes": (lambda w: commutation_residual(w["VM"], w["VM"], np.eye(3)), ValueError, "G"),
    "localize D": (lambda w: localize(np.eye(K), np.ones(K)), TypeError, "D"),
    "localize rho": (lambda w: localize(w["VM"], np.ones(3)), ValueError, "rho"),
    "distortion V": (lambda w: area_distortion("V", np.ones(K)), TypeError, "V"),
    "distortion chi": (lambda w: area_distortion(w["VM"], np.ones(3)), ValueError, "chi"),
    "stack empty": (lambda w: stack([]), ValueError, "diffs"),
    "stack meshes": (lambda w: stack([w["VM"], w["VN"]]), ValueError, "different mesh"),
    # analysis/shape_space.py
    "pca meshes": (lambda w: DifferencePCA().fit([w["VM"], w["VN"], w["VM"]]), ValueError, "diffs.*different mesh"),
    "pca nan": (lambda w: DifferencePCA().fit(np.full((3, K, K), np.nan)), ValueError, "diffs.*NaN"),
    "pca complex": (lambda w: DifferencePCA().fit(np.ones((3, K, K)) * 1j), TypeError, "diffs.*complex"),
    "pca string": (lambda w: DifferencePCA().fit("diffs"), TypeError, "diffs"),
    "pca n_components": (lambda w: DifferencePCA(n_components="2").fit(np.ones((3, K, K))), TypeError, "n_components"),
    "pca n_components 0": (lambda w: DifferencePCA(n_components=0).fit(np.ones((3, K, K))), ValueError, "n_components"),
    "pca unfitted": (lambda w: DifferencePCA().transform(np.ones((3, K, K))), ValueError, "fit"),
    "pca transform k": (lambda w: w["pca"].transform(np.ones((3, 4, 4))), ValueError, "diffs"),
    "pca nearest": (lambda w: w["pca"].nearest_origin("2"), TypeError, "count"),
    "variability pca": (lambda w: variability("pca", w["BM"]), TypeError, "pca"),
    "variability unfitted": (lambda w: variability(DifferencePCA(), w["BM"]), ValueError, "fit"),
    "variability t": (lambda w: variability(w["pca"], w["BM"], t=-1.0), ValueError, "t"),
    "heat time basis": (lambda w: default_heat_time(w["HM"]), TypeError, "basis"),
}


@pytest.mark.parametrize("case", list(CASES))
def test_bad_argument_is_named(case, W):
    call, exc, match = CASES[case]
    with pytest.raises(exc, match=match) as err:
        call(W)
    assert type(err.value) in (TypeError, ValueError), type(err.value)


def test_good_arguments_still_work(W):
    """The checks refuse nothing valid: numpy integers, integral floats, lists, sparse maps."""
    n = W["n"]
    F1 = FunctionalMap.from_p2p(np.arange(n, dtype=np.float64), W["BM"], W["BP"])
    F2 = FunctionalMap.from_p2p(list(range(n)), W["BM"], W["BP"])
    np.testing.assert_array_equal(F1.matrix, F2.matrix)
    assert lb_basis(W["M"], np.int64(4)).size == 4
    V = compose(W["VM"], inverse(W["VM"]))
    np.testing.assert_allclose(V.dense, np.eye(K), atol=1e-8)
    assert DifferencePCA(n_components=np.int32(2)).fit([W["VM"], W["RM"], W["VM"]]).coords_.shape == (3, 2)
    assert np.isfinite(variability(W["pca"], W["BM"])).all()
    # the base by index (also from the end) or by name: the same shape
    names = [W["M"].name, W["N"].name]
    for base in (1, -1, np.int64(1), names[1]):
        assert compute_differences([W["M"], W["N"]], base=base, k=K).base == names[1]
