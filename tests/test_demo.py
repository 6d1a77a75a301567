"""The main job: Figure 3(a) of the paper on the generated sphere collection."""

import json
import subprocess
import sys

import numpy as np
import pytest
from click.testing import CliRunner

from shapediffs.analysis.shape_space import DifferencePCA
from shapediffs.cli import main
from shapediffs.datasets import sphere_bumps


def test_sphere_bumps_grid():
    c = sphere_bumps()
    assert len(c) == 64
    assert c.grid.shape == (64, 2) and c.grid_index.shape == (64, 2)
    # equally spaced 8x8 grid, numbered row by row: shape s = 1 + 8 i + j
    levels = np.unique(c.grid[:, 0])
    assert len(levels) == 8 and np.allclose(np.diff(levels), np.diff(levels)[0])
    i, j = c.grid_index[27]  # shape 28
    assert (i, j) == (3, 3)
    # one tessellation, and the bumps really displace the surface
    assert all((m.faces == c.meshes[0].faces).all() for m in c.meshes)
    r = np.linalg.norm(c.meshes[63].vertices, axis=1)
    assert r.max() == pytest.approx(1 + c.grid[63].max(), rel=1e-3) and r.min() == pytest.approx(1.0)


def _grid_fit_r2(coords, grid_index):
    """R^2 of the best affine map from grid position (i, j) to the 2-D embedding."""
    X = np.column_stack([grid_index, np.ones(len(grid_index))])
    beta, *_ = np.linalg.lstsq(X, coords, rcond=None)
    res = coords - X @ beta
    return 1 - (res**2).sum() / ((coords - coords.mean(0)) ** 2).sum()


@pytest.fixture(scope="module")
def demo_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("demo")
    res = CliRunner().invoke(main, ["demo", "--out", str(out)])
    assert res.exit_code == 0, res.output
    return out, json.loads((out / "summary.json").read_text()), res.output


@pytest.mark.slow
def test_demo_outcome_matches_paper(demo_run):
    out, summary, output = demo_run
    grid_index = sphere_bumps().grid_index
    for kind in ("area", "conformal"):
        s = summary[kind]
        r = s["explained_variance_ratio"]
        assert len(r) == 5
        assert r[0] + r[1] > 0.95, (kind, r)  # two degrees of freedom
        assert abs(r[0] - r[1]) < 0.15, (kind, r)  # both bumps of similar strength range
        assert sorted(s["nearest_mean"]) == ["sphere_28", "sphere_29", "sphere_36", "sphere_37"]
        coords = np.asarray(s["coords"])
        assert coords.shape == (64, 2)
        assert _grid_fit_r2(coords, grid_index) > 0.97, kind
    assert np.asarray(summary["grid"]).shape == (64, 2)
    assert set(summary["seconds"]) >= {"generate", "base_basis", "differences", "pca"}
    for name in ("pca_area.png", "pca_conformal.png"):
        data = (out / name).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000
    assert "[28, 29, 36, 37]" in output or "nearest the mean" in output


@pytest.mark.slow
def test_demo_console_script(tmp_path):
    """The installed command runs as a user would type it."""
    res = subprocess.run(
        [sys.executable, "-m", "shapediffs.cli", "demo", "--out", str(tmp_path), "--no-plots", "--json"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert res.returncode == 0, res.stderr
    summary = json.loads(res.stdout)
    assert sorted(summary["area"]["nearest_mean"]) == ["sphere_28", "sphere_29", "sphere_36", "sphere_37"]


def test_pca_components_unit_frobenius():
    rng = np.random.default_rng(0)
    X = rng.normal(size=(12, 5, 5))
    pca = DifferencePCA().fit(X)
    norms = np.linalg.norm(pca.components_.reshape(len(pca.components_), -1), axis=1)
    assert np.allclose(norms, 1.0)
    # coordinates reproduce the data from the mean and components
    recon = pca.mean_ + np.einsum("nc,cab->nab", pca.coords_, pca.components_)
    assert np.allclose(recon, X, atol=1e-10)
    assert pca.explained_variance_ratio_.sum() == pytest.approx(1.0)
    assert np.allclose(pca.explained_variance_, pca.coords_.var(axis=0, ddof=1)[: len(pca.explained_variance_)])
