"""A member too small to be matched by spectral methods (a single triangle) gets a remedy that helps: give its
map (with basis lb-hat) or remove it; not a smaller ``k`` or another basis alone, which cannot help it."""

from __future__ import annotations

import pytest
from click.testing import CliRunner
from test_collection_estimate import blob

from shapediffs import save_mesh
from shapediffs.cli import main
from shapediffs.mesh import Mesh
from shapediffs.store import open_store

TRIANGLE = Mesh([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]], [[0, 1, 2]], name="tiny")


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    path = tmp_path_factory.mktemp("tiny") / "coll"
    path.mkdir()
    save_mesh(blob(name="a0"), path / "a0.off")
    save_mesh(blob(bump=0.2, name="a1"), path / "a1.off")
    save_mesh(TRIANGLE, path / "tiny.off")
    return path


def _compute(folder, store, *extra):
    args = ["compute", str(folder), "--store", str(store), "-k", "10", "--workers", "1", "--quiet", *extra]
    return CliRunner().invoke(main, args)


@pytest.mark.parametrize("how", [["--maps", "estimate"], ["--maps", "estimate", "--network"]])
def test_a_member_too_small_to_match_is_told_what_helps(folder, tmp_path, how):
    r = _compute(folder, tmp_path / "st", "--base", "a0", *how)
    assert r.exit_code != 0 and "Traceback" not in r.output, r.output
    said = " ".join(r.output.split())
    assert "mesh 'tiny' has 3 vertices" in said and "cannot be matched by spectral methods" in said, said
    assert "give its map to the base" in said and "--basis lb-hat" in said and "remove it" in said, said
    assert "smaller k" not in said and "k_final" not in said, said


def test_a_limit_run_with_a_member_too_small_to_match_is_told_what_helps(folder, tmp_path):
    r = _compute(folder, tmp_path / "st", "--maps", "estimate", "--base", "limit")
    said = " ".join(r.output.split())
    assert r.exit_code != 0 and "tiny.off: mesh 'tiny' has 3 vertices" in said, said
    assert "cannot be matched by spectral methods" in said and "remove it from the collection" in said, said


def test_the_remedy_works_its_map_given_with_basis_lb_hat(folder, tmp_path):
    """What the message says helps does: the triangle's map to the base given, basis lb-hat, the store completes."""
    (folder / "tiny_to_a0.txt").write_text("0\n1\n2\n")
    manifest = folder / "given.toml"
    manifest.write_text(
        'base = "a0"\ncorrespondence = "p2p"\nshapes = ["a0.off", "tiny.off"]\n'
        '[[maps]]\nfrom = "tiny"\nto = "a0"\nfile = "tiny_to_a0.txt"\n'
    )
    r = _compute(manifest, tmp_path / "st", "--basis", "lb-hat")
    assert r.exit_code == 0, r.output
    assert open_store(tmp_path / "st").differences().names == ["a0", "tiny"]
