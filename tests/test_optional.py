"""Optional dependencies (pyproject's extras): a missing one gives one line naming the extra to install.

The package is hidden by a ``None`` entry in ``sys.modules`` (``import`` then raises ImportError), so
the tests run with everything installed, as the ``test`` extra has it.
"""

from __future__ import annotations

import re
import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from shapediffs._optional import EXTRAS, MissingDependency, require
from shapediffs.cli import main
from shapediffs.datasets import sphere_bumps
from shapediffs.explorer.display import display_mesh
from shapediffs.matching.evaluate import pairwise_geodesics
from shapediffs.mesh import save_mesh

PYPROJECT = tomllib.loads((Path(__file__).resolve().parent.parent / "pyproject.toml").read_text())


@pytest.fixture
def hidden(monkeypatch):
    """``hidden(name)`` makes ``import name`` fail for the rest of the test."""
    return lambda name: monkeypatch.setitem(sys.modules, name, None)


def test_every_extra_is_declared_and_the_test_extra_pulls_them_all():
    extras = PYPROJECT["project"]["optional-dependencies"]
    for module, (extra, dist) in EXTRAS.items():
        assert any(req.startswith(dist) for req in extras[extra]), (module, extra)
        core = {re.split(r"[\[<>=]", req)[0] for req in PYPROJECT["project"]["dependencies"]}
        assert dist.split("[")[0] not in core, f"{dist} is optional, not a core dependency"
    assert "shapediffs[all]" in extras["test"]
    assert set(extras["all"][0].split("[")[1].rstrip("]").split(",")) == {e for e, _ in EXTRAS.values()}


def test_require_names_the_feature_and_the_extra(hidden):
    hidden("igl")
    with pytest.raises(MissingDependency) as info:
        require("igl", "geodesics='exact'")
    message = str(info.value)
    assert message == "geodesics='exact' needs libigl, not installed: pip install \"shapediffs[exact]\""
    assert "\n" not in message and isinstance(info.value, ImportError)


def test_exact_geodesics_without_libigl(hidden):
    mesh = sphere_bumps(2, subdivisions=1).meshes[0]
    assert np.all(pairwise_geodesics(mesh, [0, 1], [5, 6], geodesics="flip") > 0)  # the default needs no extra
    hidden("igl")
    with pytest.raises(MissingDependency, match=r"shapediffs\[exact\]"):
        pairwise_geodesics(mesh, [0, 1], [5, 6], geodesics="exact")


def test_the_explorer_decimates_only_with_its_extra(hidden):
    mesh = sphere_bumps(2, subdivisions=2).meshes[0]
    hidden("fast_simplification")
    assert display_mesh(mesh, mesh.n_faces).n_full == mesh.n_vertices  # small enough: drawn as it is
    with pytest.raises(MissingDependency, match=r"displaying .* needs fast-simplification.*shapediffs\[explorer\]"):
        display_mesh(mesh, mesh.n_faces // 4)


def test_compute_on_a_scheduler_without_dask_is_one_line(hidden, tmp_path):
    for mesh in sphere_bumps(2, subdivisions=1).meshes:
        save_mesh(mesh, tmp_path / f"{mesh.name}.off")
    hidden("distributed")
    res = CliRunner().invoke(
        main, ["compute", str(tmp_path), "--store", str(tmp_path / "s.zarr"), "-k", "6", "--scheduler", "tcp://x:1"]
    )
    assert res.exit_code == 1, res.output
    lines = [line for line in res.output.splitlines() if line.startswith("Error")]
    assert lines == ['Error: a Dask scheduler (--scheduler, DASK_SCHEDULER_ADDRESS) needs dask[distributed], '
                     'not installed: pip install "shapediffs[dask]"']  # fmt: skip
    assert "Traceback" not in res.output


@pytest.mark.slow
def test_without_pyfmaps_only_the_oracle_tests_skip():
    """tests/test_differences.py without pyFM: its identity tests still run, the pyFM oracle alone skips."""
    code = (
        "import sys; sys.modules['pyFM'] = None; import pytest; "
        "sys.exit(pytest.main(['-q', '-rs', '-p', 'no:cacheprovider', 'tests/test_differences.py', "
        "'-k', 'identical_meshes_give_identity or pyfm']))"
    )
    root = Path(__file__).resolve().parent.parent
    proc = subprocess.run([sys.executable, "-c", code], cwd=root, capture_output=True, text=True, timeout=600)
    out = proc.stdout
    assert proc.returncode == 0, out[-3000:]
    assert " passed" in out and "pyfmaps" in out, out[-3000:]  # identity tests passed; the oracle skipped, named
