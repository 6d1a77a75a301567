"""The commands keep their inputs safe and say up front what they cannot do.

``match`` never writes over an input file and refuses a run that would write nothing;
``compute`` checks that a folder is one tessellation before it creates a store; ``pca`` on
shapes that do not differ is a one-line error, and ``--json`` prints standard JSON only.
"""

from __future__ import annotations

import json
import math
import shutil

import click
import numpy as np
import pytest
from click.testing import CliRunner

from shapediffs import save_mesh
from shapediffs.cli import main
from shapediffs.commands._common import echo_json
from shapediffs.datasets import sphere_bumps


def run(*args):
    return CliRunner().invoke(main, [str(a) for a in args])


@pytest.fixture(scope="module")
def meshes(tmp_path_factory):
    """Two spheres with bumps (one tessellation) and a finer sphere (another one), as OFF files."""
    root = tmp_path_factory.mktemp("inputs")
    a, b = sphere_bumps(2, subdivisions=2).meshes[:2]
    fine = sphere_bumps(2, subdivisions=3).meshes[0]
    paths = {}
    for key, m in (("a", a), ("b", b), ("fine", fine)):
        paths[key] = root / f"{key}.off"
        save_mesh(m, paths[key])
    return root, paths


def _bytes(paths):
    return {k: p.read_bytes() for k, p in paths.items()}


@pytest.mark.parametrize(
    "option, which",
    [("--out", "a"), ("--out", "b"), ("--fmap", "a"), ("--fmap", "b")],
)
def test_match_never_writes_over_an_input_mesh(meshes, option, which):
    root, paths = meshes
    before = _bytes(paths)
    r = run("match", paths["a"], paths["b"], option, paths[which], "--quiet")
    assert r.exit_code == 2, r.output
    assert "would be overwritten" in r.output and f"{'SOURCE' if which == 'a' else 'TARGET'} mesh" in r.output
    assert _bytes(paths) == before


def test_match_compares_resolved_paths_and_links(meshes, tmp_path, monkeypatch):
    """Another spelling of the path, or a symbolic link to the input, is the input too."""
    root, paths = meshes
    before = _bytes(paths)
    monkeypatch.chdir(root)
    assert run("match", paths["a"], "b.off", "--out", f"../{root.name}/b.off", "-q").exit_code == 2
    link = tmp_path / "link.off"
    link.symlink_to(paths["a"])
    r = run("match", paths["a"], paths["b"], "--fmap", link, "-q")
    assert r.exit_code == 2 and "SOURCE mesh" in r.output
    truth = tmp_path / "truth.txt"
    truth.write_text("0\n")
    r = run("match", paths["a"], paths["b"], "--truth", truth, "--out", truth, "-q")
    assert r.exit_code == 2 and "--truth" in r.output and truth.read_text() == "0\n"
    r = run("match", paths["a"], paths["b"], "--out", tmp_path / "x", "--fmap", tmp_path / "x", "-q")
    assert r.exit_code == 2 and "one file" in r.output
    assert _bytes(paths) == before


def test_match_without_an_output_is_refused_before_computing(meshes):
    root, paths = meshes
    r = run("match", paths["a"], paths["b"])
    assert r.exit_code == 2
    assert "nothing to write" in r.output and "--out" in r.output
    assert "matching" not in r.output  # refused before the matching started


@pytest.mark.parametrize("suffix", [".off", ".obj"])
def test_compute_on_two_tessellations_suggests_estimate_and_writes_nothing(meshes, tmp_path, suffix):
    from shapediffs import load_mesh

    root, paths = meshes
    folder = tmp_path / "mixed"
    folder.mkdir()
    save_mesh(load_mesh(paths["a"]), folder / f"a{suffix}")
    save_mesh(load_mesh(paths["fine"]), folder / f"fine{suffix}")
    store = tmp_path / "mixed.zarr"
    r = run("compute", folder, "--store", store, "-k", 8, "--workers", 1, "-q")
    assert r.exit_code == 1
    assert f"fine{suffix}" in r.output and "--maps estimate" in r.output and "Traceback" not in r.output
    assert not store.exists() and not (tmp_path / "mixed.zarr.lock").exists()


def test_compute_help_names_estimate_for_meshes_that_differ():
    r = run("compute", "--help")
    assert r.exit_code == 0
    text = " ".join(r.output.split())
    assert "identical tessellation;" not in text and "--maps estimate" in text


@pytest.mark.parametrize("command", ["pca", "variability"])
def test_pca_of_identical_shapes_is_a_one_line_error(meshes, tmp_path, command):
    """All differences equal: the PCA is undefined (no NaN ratios, no invalid JSON)."""
    root, paths = meshes
    folder = tmp_path / "same"
    folder.mkdir()
    for n in ("x", "y", "z"):
        shutil.copy(paths["a"], folder / f"{n}.off")
    r = run(command, folder, "-k", 8, "--json")
    assert r.exit_code == 1
    last = r.output.strip().splitlines()[-1]
    assert last.startswith("Error:") and "PCA is undefined" in last and "identical" in last
    assert "NaN" not in r.output


def test_json_output_is_standard_json():
    """Standard JSON has no NaN or Infinity: they print as null, with a warning on stderr."""

    @click.command()
    def show():
        echo_json({"a": [1.0, math.nan], "b": {"c": -math.inf}, "d": np.float64(2.5), "e": "x"})

    r = CliRunner().invoke(show, [])
    assert r.exit_code == 0
    assert json.loads(r.stdout, parse_constant=lambda c: pytest.fail(f"non-standard JSON {c}")) == {
        "a": [1.0, None],
        "b": {"c": None},
        "d": 2.5,
        "e": "x",
    }
    assert "2 value(s)" in r.stderr and "null" in r.stderr


def test_complex_fuzzy_map_file_is_refused(tmp_path):
    """A fuzzy map of complex numbers is an error naming the file, not a ComplexWarning and its real part."""
    import warnings

    import scipy.sparse as sp

    from shapediffs.fuzzy import write_fuzzy_collection
    from shapediffs.sources import SourceError, load_source

    manifest = write_fuzzy_collection(tmp_path / "f", sphere_bumps(2, subdivisions=1).meshes[:2], sigma=0.2)
    src = load_source(manifest)
    npz = tmp_path / "f" / "maps" / f"{src.names[1]}.npz"
    P = sp.load_npz(npz)
    sp.save_npz(npz, P.astype(complex) * (1 + 1e-3j))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(SourceError, match=r"\.npz: fuzzy map of .* holds complex128 values"):
            load_source(manifest).correspondence(src.names[1])
