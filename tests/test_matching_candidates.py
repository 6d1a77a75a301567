"""Candidate initial maps and the energies that choose between them (``shapediffs.matching.candidates``)."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import shared_data

from shapediffs.bases import lb_basis
from shapediffs.correspondence import read_vts
from shapediffs.datasets import sphere_bumps
from shapediffs.matching.candidates import reversed_area, self_symmetry, spectral_residual
from shapediffs.matching.convert import fmap_to_p2p, p2p_to_fmap
from shapediffs.matching.descriptors import wks
from shapediffs.matching.evaluate import geodesic_errors
from shapediffs.matching.pipeline import MatchOptions, match, unit_area_basis
from shapediffs.mesh import Mesh, load_mesh


@pytest.fixture(scope="module")
def faust():
    folder = shared_data("FAUST_r5k_BCICP")
    return folder, load_mesh(folder / "tr_reg_000.off")


@pytest.mark.slow
def test_reversed_area_tells_a_map_from_its_mirror_image(faust):
    _, M = faust
    identity = np.arange(M.n_vertices)
    assert reversed_area(M, M, identity) < 1e-3  # faces whose normal disagrees with their corner's vertex normal
    # the mirror image x -> -x, faces flipped to keep the outward normals: the identity reverses orientation
    mirror = Mesh(M.vertices * np.array([-1.0, 1.0, 1.0]), M.faces[:, ::-1], name="mirror")
    assert reversed_area(M, mirror, identity) > 0.999
    assert reversed_area(mirror, M, identity) > 0.999


@pytest.mark.slow
def test_self_symmetry_is_the_left_right_mirror(faust):
    """On a human, the orientation-reversing self-map is nearer the ``.sym.vts`` symmetry than the identity."""
    folder, M = faust
    B = unit_area_basis(lb_basis(M, 128))
    options = MatchOptions()
    S = self_symmetry(B, wks(B, 100)[:, ::2], options.fit)
    T = fmap_to_p2p(S, B, B)
    vts, sym = read_vts(folder / "corres" / "tr_reg_000.vts"), read_vts(folder / "corres" / "tr_reg_000.sym.vts")
    sub = np.random.default_rng(0).choice(vts.size, 300, replace=False)
    to_sym = geodesic_errors(M, T, sym[sub], target_vertices=vts[sub]).mean()
    to_self = geodesic_errors(M, T, vts[sub], target_vertices=vts[sub]).mean()
    assert to_sym < 0.5 * to_self  # the fitted 30 x 30 map is coarse, but a mirror, not the identity
    assert reversed_area(M, M, T) > 0.5


@pytest.mark.slow
def test_spectral_residual_vanishes_for_a_map_and_its_functional_map(faust):
    _, M = faust
    B = unit_area_basis(lb_basis(M, 40))
    identity = np.arange(M.n_vertices)
    C = p2p_to_fmap(identity, B, B, 40, 40)
    assert spectral_residual(C, identity, B, B) < 1e-12
    shifted = np.roll(identity, 1)
    assert spectral_residual(C, shifted, B, B) > 1e-3


@pytest.mark.slow
def test_match_reports_its_candidates_and_keeps_an_unflipped_one(faust):
    """With the mirror candidate on, a FAUST pair still gets its orientation-preserving map, among the maps
    whose reversed area is below 1/2: with the first stage of ``refine`` alone (``competing=()``, the lowest
    residual kept) and by default (every candidate through the competing ZoomOut stage, the fit also through
    Discrete Optimization's, the largest coverage kept)."""
    folder, M = faust
    N = load_mesh(folder / "tr_reg_001.off")
    BM, BN = lb_basis(M, 128), lb_basis(N, 128)
    res = match(M, N, options=MatchOptions(mirror=True, competing=()), source_basis=BM, target_basis=BN)
    assert set(res.candidates) == {"fit", "orient5", "mirror"}
    assert res.chosen != "mirror"
    assert res.candidates["mirror"]["reversed"] > 0.5 > res.candidates[res.chosen]["reversed"]
    assert reversed_area(M, N, res.p2p) < 0.2
    res = match(M, N, options=MatchOptions(mirror=True), source_basis=BM, target_basis=BN)
    assert set(res.candidates) == {"fit/discrete", "fit/zoomout", "orient5/zoomout", "mirror/zoomout"}
    assert not res.chosen.startswith("mirror")
    assert res.candidates["mirror/zoomout"]["reversed"] > 0.5
    assert reversed_area(M, N, res.p2p) < 0.2


@pytest.mark.slow
def test_competing_first_stages_keep_the_map_of_largest_coverage(faust):
    """With ``refine_for=None`` ``match`` takes both fits through the first stages of both refinements (to
    ``k_discrete`` functions on samples) and refines to the end the one of the four covering the most of the
    source among those whose reversed area is below 1/2; the result does not depend on the order the
    refinements are named in; the default ``refine_for=("fit",)`` leaves out ``orient5``'s Discrete
    Optimization stage, the others scored as among the four; ``competing=()`` scores the first stage of
    ``refine`` alone."""
    folder, M = faust
    N = load_mesh(folder / "tr_reg_002.off")
    BM, BN = lb_basis(M, 128), lb_basis(N, 128)
    four = {f"{c}/{r}" for c in ("fit", "orient5") for r in ("discrete", "zoomout")}
    every = MatchOptions(refine_for=None)
    res = match(M, N, options=every, source_basis=BM, target_basis=BN)
    assert set(res.candidates) == four
    kept = {name: s for name, s in res.candidates.items() if s["reversed"] < 0.5}
    assert res.chosen == max(kept, key=lambda name: kept[name]["coverage"])
    assert reversed_area(M, N, res.p2p) < 0.5
    swapped = match(
        M,
        N,
        options=MatchOptions(refine="zoomout", competing=("discrete",), refine_for=None),
        source_basis=BM,
        target_basis=BN,
    )
    assert swapped.chosen == res.chosen and np.array_equal(swapped.p2p, res.p2p)
    three = match(M, N, source_basis=BM, target_basis=BN)
    assert set(three.candidates) == four - {"orient5/discrete"}
    assert all(three.candidates[name] == res.candidates[name] for name in three.candidates)
    alone = match(M, N, options=MatchOptions(competing=()), source_basis=BM, target_basis=BN)
    assert set(alone.candidates) == {"fit", "orient5"}
    for name in alone.candidates:
        assert alone.candidates[name] == pytest.approx(res.candidates[f"{name}/discrete"], abs=1e-12)


@pytest.mark.parametrize(
    ("refine_for", "left_out"),
    [
        (None, set()),
        (("fit",), {"orient5/discrete"}),
        (("orient5",), {"fit/discrete"}),
        ((), {"fit/discrete", "orient5/discrete"}),
    ],
)
def test_refine_for_restricts_the_first_stages_of_refine(refine_for, left_out):
    """``refine_for`` names the candidates that go through ``refine``'s first stage (Discrete Optimization)
    besides the competing ZoomOut: the scores are those of the maps it makes, each equal bit for bit to the
    same map's among all four (one fit, one draw of samples), the largest coverage of them is refined to the
    end, and where two settings keep the same map they return the same ``p2p``."""
    M, N = sphere_bumps(2, subdivisions=3).meshes[:2]
    BM, BN = lb_basis(M, 50), lb_basis(N, 50)
    small = {"descriptor_k": 40, "k_discrete": 40, "k_final": 50, "samples": 300}
    four = match(M, N, options=MatchOptions(refine_for=None, **small), source_basis=BM, target_basis=BN)
    res = match(M, N, options=MatchOptions(refine_for=refine_for, **small), source_basis=BM, target_basis=BN)
    assert set(four.candidates) == {f"{c}/{r}" for c in ("fit", "orient5") for r in ("discrete", "zoomout")}
    assert set(res.candidates) == set(four.candidates) - left_out
    assert all(res.candidates[name] == four.candidates[name] for name in res.candidates)
    kept = {name: s for name, s in res.candidates.items() if s["reversed"] < 0.5} or res.candidates
    assert res.chosen == max(kept, key=lambda name: kept[name]["coverage"])
    if res.chosen == four.chosen:
        assert np.array_equal(res.p2p, four.p2p) and np.array_equal(res.fmap, four.fmap)


@pytest.mark.parametrize("sampled_last", [False, True])
def test_the_competing_zoomout_stage_and_its_continuation(sampled_last):
    """With one candidate through the competing ZoomOut stage alone, ``match`` is that first stage (its last
    iteration on the samples with ``sampled_last``, over every vertex without), scored on its conversion, then
    the continuation to ``k_final`` from that conversion, unchanged by the flag: the same maps as the two
    ZoomOuts called by hand on the unit-area bases; the Discrete Optimization stage's scores do not depend on
    the flag; a flag that is not a bool is refused."""
    from shapediffs.matching.refine import zoomout
    from shapediffs.matching.sampling import sample_pair

    M, N = sphere_bumps(2, subdivisions=3).meshes[:2]
    BM, BN = lb_basis(M, 50), lb_basis(N, 50)
    small = {"descriptor_k": 40, "k_discrete": 40, "k_final": 50, "samples": 300, "sampled_last": sampled_last}
    one = {"candidate_orient": None, "refine_for": ()}
    res = match(M, N, options=MatchOptions(**small, **one), source_basis=BM, target_basis=BN)
    assert set(res.candidates) == {"fit/zoomout"} and res.chosen == "fit/zoomout"
    fit = match(M, N, options=MatchOptions(**small, **one, refine="none"), source_basis=BM, target_basis=BN)
    UM, UN = unit_area_basis(BM), unit_area_basis(BN)
    ratio = np.sqrt(BM.operators.mass_diagonal.sum() / BN.operators.mass_diagonal.sum())  # to unit-area bases
    smp = sample_pair(UM, UN, 300, "test")
    C, _ = zoomout(fit.fmap * ratio, UM, UN, 40, step=5, samples=smp, final_map=False, sampled_last=sampled_last)
    T = fmap_to_p2p(C, UM, UN)
    C, T = zoomout(C, UM, UN, 50, step=5, p2p=T)
    assert np.array_equal(res.p2p, T)
    both = match(M, N, options=MatchOptions(**small), source_basis=BM, target_basis=BN)
    default = match(M, N, options=MatchOptions(**{**small, "sampled_last": False}), source_basis=BM, target_basis=BN)
    assert both.candidates["fit/discrete"] == default.candidates["fit/discrete"]
    with pytest.raises(TypeError, match="MatchOptions.sampled_last must be True or False"):
        MatchOptions(sampled_last="yes")


def test_refine_for_names_candidates_the_options_make():
    """A name that is not a candidate (``orient5`` without ``candidate_orient``, a typo) or a list is refused
    with the field's name; ``competing=()`` sends every candidate through ``refine``'s stage whatever it says."""
    for bad, other in (
        (("orient5",), {"candidate_orient": None}),
        (("fits",), {}),
        (["fit"], {}),
        ((["fit"],), {}),
        (("mirror",), {}),
    ):
        with pytest.raises(ValueError, match="MatchOptions.refine_for"):
            MatchOptions(refine_for=bad, **other)
    assert MatchOptions(mirror=True, refine_for=("mirror",)).candidate_names() == ("fit", "orient5", "mirror")
    assert MatchOptions(candidate_orient=2.5).candidate_names() == ("fit", "orient2.5")
    M, N = sphere_bumps(2, subdivisions=2).meshes[:2]
    options = MatchOptions(competing=(), refine_for=(), descriptor_k=30, k_discrete=30, k_final=40, samples=None)
    assert set(match(M, N, options=options).candidates) == {"fit", "orient5"}


@pytest.mark.slow
def test_competing_zoomout_is_kept_where_discrete_optimization_fails():
    """SCAPE_r mesh059 <- mesh069: from the same fit, Discrete Optimization ends far off (> 10), ZoomOut near
    the truth (< 5); competing (the default), the ZoomOut stage's map covers more of the source, which needs
    no ground truth, and is the one refined to the end."""
    folder = shared_data("SCAPE_a_test_DUOFM")
    M, N = load_mesh(folder / "mesh059.off"), load_mesh(folder / "mesh069.off")
    at, truth = read_vts(folder / "corres" / "mesh069.vts"), read_vts(folder / "corres" / "mesh059.vts")
    sub = np.random.default_rng(0).choice(at.size, 500, replace=False)
    BM, BN = lb_basis(M, 128), lb_basis(N, 128)

    def error(options):
        res = match(M, N, options=options, source_basis=BM, target_basis=BN)
        return res, geodesic_errors(M, res.p2p, truth[sub], target_vertices=at[sub], geodesics="heat").mean()

    _, alone = error(MatchOptions(candidate_orient=None, competing=()))
    res, chosen = error(MatchOptions(candidate_orient=None))
    assert alone > 0.10
    assert set(res.candidates) == {"fit/discrete", "fit/zoomout"}
    assert res.chosen == "fit/zoomout"
    assert res.candidates["fit/zoomout"]["coverage"] > res.candidates["fit/discrete"]["coverage"]
    assert chosen < 0.05


def test_a_mesh_with_its_faces_turned_inward_keeps_its_orientation():
    """A closed mesh whose faces all point inward (normals flipped on export) has orientation -1, and the
    identity onto it reverses no area: the orientation term (and the choice among candidate maps) sees the
    geometry, not the face order. A flat patch's orientation cannot be told and counts as outward."""
    from shapediffs.datasets import icosphere
    from shapediffs.matching.candidates import orientation

    v, f = icosphere(3)
    M = Mesh(v * np.array([1.3, 1.0, 0.8]), f, name="ellipsoid")
    inward = Mesh(M.vertices, M.faces[:, ::-1], name="inward")
    assert orientation(M) == 1 and orientation(inward) == -1
    identity = np.arange(M.n_vertices)
    assert reversed_area(M, inward, identity) < 1e-3 and reversed_area(inward, M, identity) < 1e-3
    mirror = Mesh(M.vertices * np.array([-1.0, 1.0, 1.0]), M.faces[:, ::-1], name="mirror")  # outward, mirrored
    assert reversed_area(M, mirror, identity) > 0.999 and reversed_area(inward, mirror, identity) > 0.999
    cap = M.vertices[:, 2] > 0.3  # an open cap: faces with all corners on it
    keep = cap[M.faces].all(axis=1)
    used = np.unique(M.faces[keep])
    index = np.full(M.n_vertices, -1)
    index[used] = np.arange(used.size)
    flat = M.vertices[used] * np.array([1.0, 1.0, 0.0])  # the cap pressed flat: no volume
    patch = Mesh(flat, index[M.faces[keep]], name="patch")
    assert orientation(patch) == orientation(Mesh(flat, patch.faces[:, ::-1], name="reversed")) == 1


@pytest.mark.slow
def test_a_pose_with_its_faces_turned_inward_gets_the_map_it_gets_outward(faust):
    """FAUST tr_reg_001 with every face reversed: the orientation-preserving candidate is still the one kept
    (it was the mirror image, error 33), and the map's reversed area stays near 0."""
    folder, M = faust
    N = load_mesh(folder / "tr_reg_001.off")
    inward = Mesh(N.vertices, N.faces[:, ::-1], name="inward")
    BM = lb_basis(M, 128)
    res = match(M, inward, source_basis=BM, target_basis=lb_basis(inward, 128))
    vts, vts_n = read_vts(folder / "corres" / "tr_reg_000.vts"), read_vts(folder / "corres" / "tr_reg_001.vts")
    assert geodesic_errors(M, res.p2p, vts, target_vertices=vts_n).mean() < 0.03
    assert reversed_area(M, inward, res.p2p) < 0.2
