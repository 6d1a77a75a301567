"""Variability (Section 7.1): from the store equals in memory (Figure 5's fuzzy maps: test_fuzzy.py)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from click.testing import CliRunner

from shapediffs.analysis.shape_space import DifferencePCA, variability
from shapediffs.cli import main
from shapediffs.collection import compute_differences
from shapediffs.datasets import sphere_bumps
from shapediffs.mesh import save_mesh

K = 20


def run(*args):
    res = CliRunner().invoke(main, [str(a) for a in args])
    assert res.exit_code == 0, res.output
    return json.loads(res.stdout) if "--json" in args else res.stdout


@pytest.fixture(scope="module")
def spheres():
    return sphere_bumps(5, subdivisions=3)  # 25 shapes, 642 vertices, bump sizes on a 5 x 5 grid


@pytest.mark.slow
def test_store_variability_equals_in_memory(spheres, tmp_path):
    folder = tmp_path / "sph"
    folder.mkdir()
    for m in spheres.meshes:
        save_mesh(m, folder / f"{m.name}.off")
    store = tmp_path / "s.zarr"
    run("compute", folder, "--store", store, "-k", K, "--workers", 1, "--quiet")
    ds = compute_differences(spheres.meshes, k=K)
    for kind in ("area", "conformal"):
        out = run("variability", store, "--kind", kind, "--json")
        ref_basis = ds.basis
        # the store's basis is the same up to eigenvector signs / rotations in eigenspaces;
        # the variance function is basis independent, so compare values directly
        ref = variability(DifferencePCA().fit(ds.arrays(kind)), ref_basis, t=out["t"])
        np.testing.assert_allclose(out["values"], ref, rtol=1e-6, atol=1e-9 * ref.max())
