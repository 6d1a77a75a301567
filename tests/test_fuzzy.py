"""Gaussian fuzzy maps, and the fuzzy-map experiment of Figure 5.

Figure 5: with noisy Gaussian fuzzy maps between the two-bump spheres, the shape differences
still find the two major variabilities (two principal components) and where they are (the
variance function peaks at the two bump centres).
"""

from __future__ import annotations

import json

import numpy as np
import pytest
import scipy.sparse as sp
from click.testing import CliRunner

from shapediffs.cli import main
from shapediffs.datasets import BUMP_CENTERS, sphere_bumps
from shapediffs.fuzzy import gaussian_fuzzy_map, within_radius, write_fuzzy_collection

K = 20


def run(*args):
    res = CliRunner().invoke(main, [str(a) for a in args])
    assert res.exit_code == 0, res.output
    return json.loads(res.stdout) if "--json" in args else res.stdout


def _angles(mesh):
    """Angle of every vertex direction to each bump centre, (n, 2)."""
    X = mesh.vertices / np.linalg.norm(mesh.vertices, axis=1, keepdims=True)
    return np.arccos(np.clip(X @ BUMP_CENTERS.T, -1.0, 1.0))


@pytest.fixture(scope="module")
def spheres():
    return sphere_bumps(5, subdivisions=3)  # 25 shapes, 642 vertices, bump sizes on a 5 x 5 grid


def test_gaussian_fuzzy_map_rows(spheres):
    M = spheres.meshes[0]
    P = gaussian_fuzzy_map(M, np.arange(M.n_vertices), 0.1, noise=0.0)
    assert sp.issparse(P) and P.shape == (642, 642)
    np.testing.assert_allclose(np.asarray(P.sum(axis=1)).ravel(), 1.0)
    assert np.all(P.argmax(axis=1).A.ravel() == np.arange(642))  # peaked at the true image
    D = within_radius(M, [5], 0.3).toarray().ravel()
    w = P[5].toarray().ravel()
    support = np.flatnonzero(w)
    assert set(support) == set(np.flatnonzero(np.linalg.norm(M.vertices - M.vertices[5], axis=1) <= 0.3))
    np.testing.assert_allclose(w[support] / w[5], np.exp(-0.5 * (D[support] / 0.1) ** 2))
    Q = gaussian_fuzzy_map(M, np.arange(642), 0.1, noise=0.5, seed=1)
    assert Q.nnz == P.nnz and abs(Q - P).max() > 0.01  # noise on the same support
    np.testing.assert_allclose(np.asarray(Q.sum(axis=1)).ravel(), 1.0)
    G = gaussian_fuzzy_map(M, np.arange(642), 0.1, metric="geodesic")  # along edges
    np.testing.assert_allclose(np.asarray(G.sum(axis=1)).ravel(), 1.0)
    assert G.nnz <= P.nnz  # edge paths are longer than chords
    with pytest.raises(ValueError, match="unknown metric"):
        gaussian_fuzzy_map(M, np.arange(3), 0.1, metric="manhattan")


@pytest.mark.slow
def test_figure5_fuzzy_maps_find_both_variabilities_and_their_locations(spheres, tmp_path):
    man = write_fuzzy_collection(tmp_path / "fz", spheres.meshes, sigma=0.1, noise=0.5, seed=1)
    store = tmp_path / "fz.zarr"
    rep = run("compute", man, "--store", store, "-k", K, "--workers", 1, "--quiet", "--json")
    assert rep["computed"] == spheres.names
    ang = _angles(spheres.meshes[0])
    near = [ang[:, 0] < 0.4, ang[:, 1] < 0.4]
    far = (ang > 1.0).all(axis=1)
    for kind in ("area", "conformal"):
        pca = run("pca", store, "--kind", kind, "--json")
        r = np.array(pca["explained_variance_ratio"])
        # two major variabilities: two components well above the rest
        assert r[1] > 4 * r[2], (kind, r[:4])
        if kind == "area":
            assert r[0] + r[1] > 0.9, r[:4]
            assert "sphere_13" in pca["nearest_mean"][:2]  # the centre of the 5 x 5 grid
        var = np.array(run("variability", store, "--kind", kind, "--json")["values"])
        peak = var.argmax()
        assert ang[peak].min() < 0.35, (kind, ang[peak])  # the maximum sits on a bump
        factor = 2.5 if kind == "area" else 1.15
        for c in range(2):  # and both bumps stand out against the rest of the sphere
            assert var[near[c]].max() > factor * var[far].max(), (kind, c)
    # the same experiment without noise in the maps is cleaner still
    man = write_fuzzy_collection(tmp_path / "fz0", spheres.meshes, sigma=0.1, noise=0.0, seed=1)
    run("compute", man, "--store", tmp_path / "fz0.zarr", "-k", K, "--workers", 1, "--quiet")
    r0 = np.array(run("pca", tmp_path / "fz0.zarr", "--json")["explained_variance_ratio"])
    assert r0[0] + r0[1] > 0.95
