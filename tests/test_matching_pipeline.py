"""The map-estimation pipeline ``shapediffs.matching.pipeline.match`` on real meshes."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import shared_data

from shapediffs.bases import lb_basis
from shapediffs.matching.evaluate import evaluate_vts, geodesic_errors
from shapediffs.matching.fit import FitOptions
from shapediffs.matching.pipeline import MatchOptions, match
from shapediffs.mesh import Mesh, load_mesh

SMALL = MatchOptions(descriptor_k=60, k_discrete=50, k_final=60, samples=1000)  # fewer eigenpairs: seconds per test


def permuted_copy(mesh: Mesh, seed: int = 0):
    """The mesh with its vertices shuffled (faces reindexed) and ``T: copy -> mesh``."""
    perm = np.random.default_rng(seed).permutation(mesh.n_vertices)  # new vertex i is old vertex perm[i]
    inv = np.empty_like(perm)
    inv[perm] = np.arange(perm.size)
    return Mesh(mesh.vertices[perm], inv[mesh.faces], name=f"{mesh.name}-perm"), perm


@pytest.fixture(scope="module")
def bunny():
    """The decimated Stanford bunny: a scan with holes (boundary)."""
    return load_mesh(shared_data("stanford_bunny") / "bunny_small_libigl-tests-data.off")


@pytest.mark.slow
def test_permuted_copy_is_matched_exactly(bunny):
    copy, perm = permuted_copy(bunny)
    stages = []
    res = match(bunny, copy, log=stages.append)  # default options
    assert np.array_equal(res.p2p, perm)
    assert stages == ["bases", "descriptors", "fit", "refine", "convert"]
    assert set(res.seconds) == set(stages) and all(s >= 0 for s in res.seconds.values())
    k = MatchOptions().k_final
    assert res.fmap.shape == (k, k)
    assert np.allclose(res.fmap, np.eye(k), atol=1e-6)


@pytest.mark.parametrize(
    "refine, zoomout_samples", [("zoomout", None), ("zoomout", 300), ("discrete", 300), ("icp", None), ("none", None)]
)
@pytest.mark.slow
def test_every_refinement_matches_a_permuted_copy(bunny, refine, zoomout_samples):
    """Every refinement, with ZoomOut iterating on all vertices or on 300 samples per mesh."""
    copy, perm = permuted_copy(bunny, seed=3)
    BM, BN = lb_basis(bunny, 60), lb_basis(copy, 60)
    options = MatchOptions(
        refine=refine, descriptor_k=60, k_discrete=40, k_final=60, samples=300, zoomout_samples=zoomout_samples
    )
    res = match(bunny, copy, options=options, source_basis=BM, target_basis=BN)
    assert res.source_basis is BM and res.target_basis is BN
    assert np.array_equal(res.p2p, perm)


@pytest.mark.slow
def test_isometric_poses_with_shuffled_vertices():
    """Two horse poses (one tessellation), the target's vertices shuffled: small error, no flip."""
    folder = shared_data("horse_poses")
    M = load_mesh(folder / "1.obj")
    N, perm = permuted_copy(load_mesh(folder / "7.obj"), seed=5)  # truth: T = perm
    res = match(M, N, options=SMALL)
    sample = np.random.default_rng(0).choice(N.n_vertices, 400, replace=False)
    err = geodesic_errors(M, res.p2p, perm[sample], target_vertices=sample)
    assert np.mean(err) < 0.02  # x100: below 2
    assert np.median(err) < 0.01
    assert np.mean(res.p2p == perm) > 0.2  # many vertices exactly right


@pytest.mark.slow
def test_faust_pair_different_sizes_no_flip():
    """A FAUST_r test pair (two people, independent 5K remeshings): accurate and not left/right flipped."""
    folder = shared_data("FAUST_r5k_BCICP")
    from shapediffs.correspondence import read_vts

    a, b = "tr_reg_000", "tr_reg_004"
    M, N = load_mesh(folder / f"{a}.off"), load_mesh(folder / f"{b}.off")
    assert M.n_vertices != N.n_vertices
    res = match(M, N)
    ev = evaluate_vts(
        M,
        res.p2p,
        read_vts(folder / "corres" / f"{a}.vts"),
        read_vts(folder / "corres" / f"{b}.vts"),
        sym_source=read_vts(folder / "corres" / f"{a}.sym.vts"),
    )
    assert ev.errors.mean() < 0.03
    assert ev.errors.mean() < 0.2 * ev.sym_errors.mean()


@pytest.mark.slow
def test_continuation_searching_rings_matches_a_permuted_copy(bunny):
    """The continuation 40 -> 60 with its middle iterations searching 2 edges around the previous matches."""
    copy, perm = permuted_copy(bunny, seed=5)
    options = MatchOptions(descriptor_k=60, k_discrete=40, k_final=60, samples=300, continuation_ring=2)
    assert np.array_equal(match(bunny, copy, options=options).p2p, perm)


@pytest.mark.slow
def test_bases_too_small_and_bad_input(bunny):
    small = lb_basis(bunny, 20)
    with pytest.raises(ValueError, match=r"source_basis: has 20 eigenfunctions but 128 are needed"):
        match(bunny, bunny, source_basis=small)
    with pytest.raises(ValueError, match=r"target_basis: has 20 eigenfunctions but 60 are needed"):
        match(bunny, bunny, options=SMALL, target_basis=small)
    with pytest.raises(ValueError, match="vertices but the source mesh"):
        other = lb_basis(permuted_copy(bunny)[0].copy(vertices=None), 60)
        match(load_mesh(shared_data("horse_poses") / "1.obj"), bunny, options=SMALL, source_basis=other)
    with pytest.raises(ValueError, match="k_final"):
        MatchOptions(k_final=10)
    for name in ("samples", "zoomout_samples", "step", "continuation_ring"):
        with pytest.raises(ValueError, match=f"MatchOptions.{name} must be an integer >= 1"):
            MatchOptions(**{name: 0})
    with pytest.raises(ValueError, match="refine must be one of"):
        MatchOptions(refine="smooth")
    with pytest.raises(ValueError, match="k_source == fit.k_target"):
        MatchOptions(fit=FitOptions(k_source=30, k_target=40))
    with pytest.raises(ValueError, match="descriptors have shapes"):
        match(bunny, bunny, options=SMALL, descriptors=(np.ones((5, 2)), np.ones((5, 2))))
    with pytest.raises(ValueError, match="out of range|outside"):
        match(bunny, bunny, options=SMALL, landmarks=[[0, bunny.n_vertices]])


@pytest.mark.slow
def test_own_descriptors_and_landmarks(bunny):
    """Own features (vertex coordinates of a rigid copy) and landmark pairs both reach the exact map."""
    copy, perm = permuted_copy(bunny, seed=7)
    feats = (bunny.vertices, copy.vertices)
    res = match(bunny, copy, options=SMALL, descriptors=feats)
    assert np.array_equal(res.p2p, perm)
    lm = np.stack([perm[:5], np.arange(5)], axis=1)  # (vertex of M, vertex of N)
    res = match(bunny, copy, options=SMALL, landmarks=lm)
    assert np.array_equal(res.p2p, perm)


@pytest.mark.slow
def test_map_does_not_depend_on_scale_or_position():
    """Scaled and moved copies of a horse-pose pair give the map (and fmap) of the originals."""
    folder = shared_data("horse_poses")
    M, N = load_mesh(folder / "1.obj"), load_mesh(folder / "7.obj")
    ref = match(M, N, options=SMALL)
    for s_M, s_N in ((0.01, 0.01), (1000.0, 1000.0), (0.01, 1000.0), (1e8, 1.0)):
        M2 = M.copy(vertices=M.vertices * s_M + 3.0 * s_M)
        N2 = N.copy(vertices=N.vertices * s_N - 7.0)
        res = match(M2, N2, options=SMALL)
        assert np.mean(res.p2p == ref.p2p) > 0.999, (s_M, s_N)
        # the fmap in the original bases scales with sqrt(area_N / area_M): the same map of functions
        assert np.allclose(np.abs(res.fmap) * s_M / s_N, np.abs(ref.fmap), atol=1e-2), (s_M, s_N)


@pytest.mark.slow
@pytest.mark.parametrize("scale", [0.01, 2.0, 10.0, 100.0, 1e8])
def test_scaled_permuted_copy_is_matched_exactly(bunny, scale):
    """A shuffled copy scaled by ``scale`` (once every vertex went to one vertex at x10) is matched exactly."""
    copy, perm = permuted_copy(bunny, seed=2)
    res = match(bunny, copy.copy(vertices=copy.vertices * scale), options=SMALL)
    assert np.array_equal(res.p2p, perm)


@pytest.mark.slow
def test_landmarks_are_honoured_and_lower_the_error():
    """FAUST_r tr_reg_002 -> 007, matched wrongly without help (the arms confused, the held-out points on them),
    10 of 20 known pairs (farthest-point samples) as landmarks: each landmark is mapped exactly, and the error at
    the 10 held-out pairs drops below 3 (x100). (tr_reg_007 -> 008, the legs swapped:
    tests/test_matching_landmarks.py.)
    """
    from shapediffs.correspondence import read_vts
    from shapediffs.matching.evaluate import vts_pairs
    from shapediffs.matching.sampling import farthest_point_samples

    folder = shared_data("FAUST_r5k_BCICP")
    pair = ("tr_reg_002", "tr_reg_007")
    M, N = (load_mesh(folder / f"{name}.off") for name in pair)
    at, truth = vts_pairs(*(read_vts(folder / "corres" / f"{name}.vts") for name in pair))
    keep = np.intersect1d(np.unique(truth, return_index=True)[1], np.unique(at, return_index=True)[1])
    picked = keep[farthest_point_samples(M.vertices[truth[keep]], 20)]
    lm = np.stack([truth[picked[::2]], at[picked[::2]]], axis=1)
    at, truth = at[picked[1::2]], truth[picked[1::2]]
    errors = {}
    for name, given in (("without", None), ("with", lm)):
        res = match(M, N, landmarks=given)
        errors[name] = geodesic_errors(M, res.p2p, truth, target_vertices=at).mean()
    assert np.array_equal(res.p2p[lm[:, 1]], lm[:, 0])
    assert errors["with"] < 0.03 < errors["without"], errors  # x100: the wrong parts (10-17) are repaired
