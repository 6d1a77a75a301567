"""Mesh warnings are summarised once per collection, after the progress bar, worded for what was done."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from shapediffs.collection import mesh_warning_summary
from shapediffs.datasets import sphere_bumps
from shapediffs.mesh import Mesh, save_mesh


def _with_fin(mesh):
    """The mesh plus one triangle on an existing edge: that edge is shared by three faces (non-manifold)."""
    a, b = mesh.faces[0][:2]
    v = np.vstack([mesh.vertices, mesh.vertices[[a, b]].mean(0) + 0.05 * mesh.vertices[a]])
    f = np.vstack([mesh.faces, [[a, b, len(mesh.vertices)]]])
    return Mesh(v, f, name=mesh.name)


def _run(*args, cwd):
    env = dict(os.environ, PYTHONWARNINGS="default")
    return subprocess.run(
        [sys.executable, "-m", "shapediffs.cli", *map(str, args)],
        capture_output=True,
        text=True,
        cwd=cwd,
        env=env,
        timeout=600,
        check=False,
    )


@pytest.mark.slow
@pytest.mark.filterwarnings("ignore::shapediffs.MeshWarning")  # the fins made here
def test_one_summary_per_collection_from_workers_and_in_memory(tmp_path):
    coll = sphere_bumps(3, subdivisions=2)
    (tmp_path / "fins").mkdir()
    for m in coll.meshes:
        save_mesh(_with_fin(m), tmp_path / "fins" / f"{m.name}.off")
    res = _run("compute", "fins", "--store", "s.zarr", "-k", 8, "--workers", 2, "--json", cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    warn = [ln for ln in res.stderr.splitlines() if "non-manifold" in ln]
    assert len(warn) == 1, res.stderr
    assert (
        warn[0].startswith("Warning: ")
        and "9 of 9 meshes are non-manifold (sphere_01, sphere_02, sphere_03 and 6 more" in warn[0]
        and "--laplacian auto used the robust Laplacian on them" in warn[0]
    )
    assert "MeshWarning" not in res.stderr and "load_mesh(" not in res.stderr  # no source lines
    report = json.loads(res.stdout)
    assert sorted(report["mesh_faults"]) == sorted(m.name for m in coll.meshes)
    # the same collection computed in memory by another command
    res = _run("pca", "fins", "-k", 8, "--json", cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    assert sum("non-manifold" in ln for ln in res.stderr.splitlines()) == 1 and "MeshWarning" not in res.stderr


def test_summary_wording_follows_the_laplacian():
    faults = {"a": "2 non-manifold edges (shared by more than 2 faces)", "b": "3 connected components"}
    auto = mesh_warning_summary(faults, 5, "auto", where="coll")
    assert auto.startswith("coll: 1 of 5 meshes are non-manifold (a; e.g. a: 2 non-manifold edges")
    assert "--laplacian auto used the robust Laplacian on them" in auto
    assert "1 of 5 meshes have several connected components (b)" in auto
    assert "may be unreliable (use --laplacian auto)" in mesh_warning_summary(faults, 5, "cotan")
    many = mesh_warning_summary({f"s{i}": "1 non-manifold vertex" for i in range(7)}, 7)
    assert "(s0, s1, s2 and 4 more;" in many


def test_long_in_memory_steps_show_progress(tmp_path):
    from click.testing import CliRunner

    from shapediffs.cli import main

    coll = sphere_bumps(3, subdivisions=2)
    (tmp_path / "s").mkdir()
    for m in coll.meshes:
        save_mesh(m, tmp_path / "s" / f"{m.name}.off")
    res = CliRunner().invoke(
        main, ["explore", str(tmp_path / "s"), "--roi", "ball:0:0.5", "--like", "sphere_02", "-k", "8", "--json"]
    )
    assert res.exit_code == 0, res.output
    assert "differences: 100%" in res.stderr and "9/9" in res.stderr
    json.loads(res.stdout)  # progress goes to stderr only
    res = CliRunner().invoke(main, ["align", str(tmp_path / "s"), str(tmp_path / "s"), "-k", "8", "--block", "6"])
    assert res.exit_code == 0, res.output
    assert "aligning 9 x 9 shapes" in res.stderr and "done in" in res.stderr
