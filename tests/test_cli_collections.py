"""The ``compute``, ``pca`` and ``variability`` commands: outputs by shape name, errors."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest
from click.testing import CliRunner
from conftest import shared_data

from shapediffs import load_mesh
from shapediffs.analysis.shape_space import DifferencePCA
from shapediffs.cli import main
from shapediffs.collection import compute_differences

K = 20
NAMES = ["1", "2", "3", "4", "5", "6"]


def run(*args):
    res = CliRunner().invoke(main, [str(a) for a in args])
    return res


@pytest.fixture(scope="module")
def horse_store(tmp_path_factory, eig_cache):
    data = shared_data("horse_poses")
    tmp = tmp_path_factory.mktemp("cli")
    folder = tmp / "horses"
    folder.mkdir()
    for n in NAMES:
        shutil.copy(data / f"{n}.obj", folder / f"{n}.obj")
    store = tmp / "h.zarr"
    res = run("compute", folder, "--store", store, "-k", K, "--workers", 1, "--cache-dir", eig_cache)
    assert res.exit_code == 0, res.output
    return folder, store, res


@pytest.mark.slow
def test_compute_reports_by_name_with_progress(horse_store, eig_cache):
    folder, store, res = horse_store
    assert f"computed {len(NAMES)}, reused 0" in res.stdout and "base '1'" in res.stdout
    assert f"{len(NAMES)}/{len(NAMES)}" in res.stderr and "differences" in res.stderr  # tqdm bar: done/total
    assert "6 shapes: 0 valid in the store, computing 6" in res.stderr
    res = run("compute", folder, "--store", store, "-k", K, "--cache-dir", eig_cache, "--json", "--quiet")
    assert res.exit_code == 0, res.output
    assert res.stderr == ""  # --quiet: no bar, no messages
    rep = json.loads(res.stdout)
    assert rep["names"] == NAMES and rep["reused"] == NAMES and rep["computed"] == []


@pytest.mark.slow
def test_pca_json_matches_in_memory_analysis(horse_store, eig_cache):
    folder, store, _ = horse_store
    for kind in ("area", "conformal"):
        res = run("pca", store, "--kind", kind, "--json")
        assert res.exit_code == 0, res.output
        out = json.loads(res.stdout)
        assert out["kind"] == kind and out["base"] == "1" and out["names"] == NAMES
        assert list(out["coords"]) == NAMES
        r = np.array(out["explained_variance_ratio"])
        assert np.all(np.diff(r) <= 1e-12) and 0.99 < r.sum() <= 1 + 1e-9
        assert len(out["nearest_mean"]) == 4 and set(out["nearest_mean"]) <= set(NAMES)
        # the same as PCA of differences computed in memory with the library
        meshes = [load_mesh(folder / f"{n}.obj", name=n) for n in NAMES]
        ds = compute_differences(meshes, k=K, cache_dir=eig_cache)
        ref = DifferencePCA().fit(ds.arrays(kind))
        np.testing.assert_allclose(r, ref.explained_variance_ratio_, rtol=1e-8, atol=1e-14)
        coords = np.array([out["coords"][n] for n in NAMES])
        for j in range(2):  # components are defined up to sign
            s = np.sign(coords[:, j] @ ref.coords_[:, j])
            np.testing.assert_allclose(coords[:, j], s * ref.coords_[:, j], atol=1e-8)
        near = np.linalg.norm(ref.coords_[:, :2], axis=1).argsort(kind="stable")[:4]
        assert out["nearest_mean"] == [NAMES[i] for i in near]


@pytest.mark.slow
def test_pca_plot_and_text(horse_store, tmp_path):
    _, store, _ = horse_store
    png = tmp_path / "pca.png"
    res = run("pca", store, "--out", png)
    assert res.exit_code == 0, res.output
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    lines = res.stdout.splitlines()
    assert lines[0] == "area differences: 6 shapes, base '1', k=20; basis lb-hat (auto: one tessellation)"
    assert lines[1].startswith("explained variance: PC1 ")
    assert lines[2].startswith("nearest the mean: ")
    assert [ln.split()[0] for ln in lines[4 : 4 + len(NAMES)]] == NAMES
    assert f"wrote {png}" in res.stdout
    res = run("pca", store, "--out", tmp_path / "idx.png", "--labels", "index", "--json")
    out = json.loads(res.stdout)
    assert out["labels"] == [str(i) for i in range(1, 7)] and out["out"] == str(tmp_path / "idx.png")


@pytest.mark.slow
def test_variability_json_and_picture(horse_store, tmp_path):
    _, store, _ = horse_store
    png = tmp_path / "var.png"
    res = run("variability", store, "--kind", "conformal", "--out", png, "--json", "--views", "10,0;10,180")
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout)
    v = np.array(out["values"])
    assert out["n_vertices"] == v.size == 8431 and out["base"] == "1" and out["names"] == NAMES
    assert np.all(v >= 0) and np.isfinite(v).all()
    assert out["max"]["vertex"] == int(v.argmax()) and out["max"]["value"] == v.max()
    assert out["t"] > 0 and png.read_bytes()[:4] == b"\x89PNG"
    res = run("variability", store, "--out", tmp_path / "v2.png")
    assert res.exit_code == 0 and "area variability on base '1' (8431 vertices" in res.stdout
    # fewer principal components: a smaller variability operator, pointwise smaller values
    one = np.array(json.loads(run("variability", store, "--json", "--components", 1).stdout)["values"])
    full = np.array(json.loads(run("variability", store, "--json").stdout)["values"])
    assert np.all(one <= full + 1e-12) and one.max() < full.max()


@pytest.mark.slow
def test_command_errors_name_the_problem(horse_store, tmp_path):
    folder, store, _ = horse_store
    res = run("compute", tmp_path / "nowhere", "--store", tmp_path / "x.zarr")
    assert res.exit_code == 1 and "nowhere: not found" in res.output
    res = run("compute", folder, "--store", tmp_path / "x.zarr", "--base", "horse99")
    assert res.exit_code == 1 and "base 'horse99' is not one of the shapes (1, 2, 3, 4, 5, 6)" in res.output
    man = tmp_path / "bad.yaml"
    man.write_text(f"shapes: ['{folder}/1.obj']\ncorespondence: p2p\n")
    res = run("compute", man, "--store", tmp_path / "x.zarr")
    assert res.exit_code == 1 and "bad.yaml: unknown key 'corespondence' in the manifest" in res.output
    res = run("compute", folder, "--store", store, "--basis", "lb", "-k", K, "--quiet")
    assert res.exit_code == 1 and "basis 'lb-hat', asked 'lb'" in res.output and "--overwrite" in res.output
    res = run("pca", tmp_path / "none.zarr")
    assert res.exit_code == 1 and "none.zarr: no such store or source" in res.output
    res = run("variability", store)
    assert res.exit_code == 2 and "give --out PNG and/or --json" in res.output
    res = run("variability", store, "--json", "--views", "10")  # the old name still works
    assert res.exit_code != 0 and "--view: use 'ELEV,AZIM;ELEV,AZIM'" in res.output
