"""Landmarks in the refinements: the landmark fit (oracle), and maps kept / unchanged (shapediffs.matching)."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import shared_data

from shapediffs.bases import lb_basis
from shapediffs.matching import discrete, landmarks, refine
from shapediffs.matching.convert import p2p_to_fmap
from shapediffs.matching.discrete import discrete_zoomout
from shapediffs.matching.landmarks import fit_with_landmarks
from shapediffs.matching.pipeline import match
from shapediffs.matching.refine import zoomout
from shapediffs.matching.sampling import fit_on_samples
from shapediffs.mesh import load_mesh


@pytest.fixture(scope="module")
def horses():
    """Two horse poses (one tessellation, the identity is the truth), LB bases with 40 functions."""
    folder = shared_data("horse_poses")
    return lb_basis(load_mesh(folder / "1.obj"), 40), lb_basis(load_mesh(folder / "3.obj"), 40)


def weighted_least_squares(B_to, k_to, rows, T, B_from, k_from, lm, weight):
    """The landmark fit written out: a dense weighted least-squares problem over the rows and the pairs."""
    mass = B_to.operators.mass_diagonal
    rows = np.arange(mass.size) if rows is None else rows
    free = ~np.isin(rows, lm[:, 1])
    X = np.vstack([B_to.eigenvectors[rows[free], :k_to], B_to.eigenvectors[lm[:, 1], :k_to]])
    Y = np.vstack([B_from.eigenvectors[T[free], :k_from], B_from.eigenvectors[lm[:, 0], :k_from]])
    w = np.r_[mass[rows[free]], np.full(len(lm), weight * mass[rows].sum() / len(lm))]
    return np.linalg.lstsq(X * np.sqrt(w)[:, None], Y * np.sqrt(w)[:, None], rcond=None)[0]


def test_fit_with_landmarks_is_the_weighted_least_squares(horses):
    """Every vertex or 400 sampled rows; landmarks among the rows (their rows give way) and outside them."""
    BM, BN = horses
    rng = np.random.default_rng(0)
    n = BN.n_vertices
    sampled = np.sort(rng.choice(n, 400, replace=False))
    lm = np.stack(
        [rng.choice(BM.n_vertices, 6, replace=False), np.r_[sampled[:3], np.setdiff1d(np.arange(n), sampled)[:3]]], 1
    )
    for rows in (None, sampled):
        T = rng.integers(0, BM.n_vertices, n if rows is None else rows.size)
        got = fit_with_landmarks(BN, 30, rows, T, BM, 25, lm)
        want = weighted_least_squares(BN, 30, rows, T, BM, 25, lm, landmarks.LANDMARK_WEIGHT)
        assert got.shape == (30, 25)
        np.testing.assert_allclose(got, want, atol=1e-8 * np.abs(want).max())


def test_fit_without_landmarks_is_the_plain_fit(horses):
    """Bit for bit the mass-weighted fit on samples, and on every vertex the projection ``Phi^T A Phi_M[T]``."""
    BM, BN = horses
    rng = np.random.default_rng(1)
    T = rng.integers(0, BM.n_vertices, BN.n_vertices)
    assert np.array_equal(fit_with_landmarks(BN, 30, None, T, BM, 20), p2p_to_fmap(T, BM, BN, 20, 30))
    rows = np.sort(rng.choice(BN.n_vertices, 300, replace=False))
    plain = fit_on_samples(BN, 30, rows, BM.eigenvectors[T[rows], :20])
    assert np.array_equal(fit_with_landmarks(BN, 30, rows, T[rows], BM, 20), plain)


def test_the_landmark_fit_keeps_the_pair(horses):
    """A pointwise map wrong on a patch of 300 vertices around ``v``: with ``(v, v)`` as a landmark, the fitted
    map sends the row of ``v`` nearer to its partner's (``|Phi_N[v] X - Phi_M[v]|``) than the plain fit does."""
    BM, BN = horses  # the identity is the truth
    n, k, v = BN.n_vertices, 40, 123
    X = BN.mesh.vertices
    patch = np.argsort(np.linalg.norm(X - X[v], axis=1))[:300]
    T = np.arange(n)
    T[patch] = np.argsort(np.linalg.norm(X - X[v], axis=1))[-300:]  # sent to the far side
    miss = {}
    for name, lm in (("plain", None), ("landmark", np.array([[v, v]]))):
        fit = fit_with_landmarks(BN, k, None, T, BM, k, lm)
        miss[name] = np.linalg.norm(BN.eigenvectors[v, :k] @ fit - BM.eigenvectors[v, :k])
    assert miss["landmark"] < 0.5 * miss["plain"], miss


@pytest.mark.parametrize("refinement", ["zoomout", "discrete"])
def test_refinements_reject_bad_landmarks(horses, refinement):
    BM, BN = horses
    C = np.eye(20)
    run = zoomout if refinement == "zoomout" else discrete_zoomout
    with pytest.raises(ValueError, match=r"landmarks: row 0: target vertex 99999 is out of range"):
        run(C, BM, BN, 30, step=5, landmarks=[[0, 99999]])


def faust_split(a: str, b: str, n_points: int = 20):
    """``(M, N, landmarks, (held-out target vertices, their truth), (other points, their truth))``: the split of
    benchmarks/bench_matching_landmarks.py (farthest-point samples of the template points, every second a
    landmark)."""
    from shapediffs.correspondence import read_vts
    from shapediffs.matching.evaluate import vts_pairs
    from shapediffs.matching.sampling import farthest_point_samples

    folder = shared_data("FAUST_r5k_BCICP")
    M, N = load_mesh(folder / f"{a}.off"), load_mesh(folder / f"{b}.off")
    at, truth = vts_pairs(*(read_vts(folder / "corres" / f"{name}.vts") for name in (a, b)))
    keep = np.intersect1d(np.unique(truth, return_index=True)[1], np.unique(at, return_index=True)[1])
    picked = keep[farthest_point_samples(M.vertices[truth[keep]], n_points)]
    lm = np.stack([truth[picked[::2]], at[picked[::2]]], axis=1)
    other = ~np.isin(at, lm[:, 1])
    return M, N, lm, (at[picked[1::2]], truth[picked[1::2]]), (at[other], truth[other])


@pytest.mark.slow
def test_landmarks_lower_the_held_out_error_where_they_raised_it():
    """FAUST_r tr_reg_007 -> 008 (legs swapped without landmarks; its held-out points are not on the legs):
    with the landmarks kept in every fit of the refinement, the error at the 10 held-out points is lower than
    without (it rose, 2.14 -> 2.96 x100, when the landmarks entered the fit alone), as is the error at every
    other ground-truth point; every landmark is mapped exactly."""
    from shapediffs.matching.evaluate import geodesic_errors

    M, N, lm, held, other = faust_split("tr_reg_007", "tr_reg_008")
    errors = {}
    for name, given in (("without", None), ("with", lm)):
        res = match(M, N, landmarks=given)
        errors[name] = [geodesic_errors(M, res.p2p, truth, target_vertices=at).mean() for at, truth in (held, other)]
    assert np.array_equal(res.p2p[lm[:, 1]], lm[:, 0])
    assert errors["with"][0] < errors["without"][0], errors
    assert errors["with"][1] < 0.03 < errors["without"][1], errors  # x100: the swapped legs (17) repaired


@pytest.mark.slow
def test_maps_without_landmarks_are_unchanged(monkeypatch):
    """Without landmarks, ``match`` on a real FAUST_r pair is bit for bit the map of the refinements fitting their
    functional maps with the plain fits (``p2p_to_fmap`` over every vertex, ``fit_on_samples`` on samples)."""
    M, N, *_ = faust_split("tr_reg_000", "tr_reg_001")
    ref = match(M, N)

    def plain(basis_to, k_to, rows, T, basis_from, k_from, lm=None):
        assert lm is None
        if rows is None:
            return p2p_to_fmap(T, basis_from, basis_to, k_from, k_to)
        return fit_on_samples(basis_to, k_to, rows, basis_from.eigenvectors[T, :k_from])

    monkeypatch.setattr(refine, "fit_with_landmarks", plain)
    monkeypatch.setattr(discrete, "fit_with_landmarks", plain)
    res = match(M, N)
    assert np.array_equal(res.p2p, ref.p2p) and np.array_equal(res.fmap, ref.fmap)
    assert res.chosen == ref.chosen and res.candidates == ref.candidates
