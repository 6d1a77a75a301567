"""``shapediffs manifest``: a manifest from a folder and a map-file pattern, read back as the same collection."""

from __future__ import annotations

import numpy as np
import pytest
from click.testing import CliRunner
from conftest import shared_data

from shapediffs.cli import main
from shapediffs.datasets import sphere_bumps
from shapediffs.mesh import save_mesh
from shapediffs.sources import load_source


def _run(*args):
    return CliRunner().invoke(main, [str(a) for a in args])


def _folder(tmp_path, n=3):
    coll = sphere_bumps(2, subdivisions=1)
    d = tmp_path / "data"
    (d / "maps").mkdir(parents=True)
    for i, m in enumerate(coll.meshes[:n], 1):
        save_mesh(m.copy(name=f"shape-{i:02d}"), d / f"shape-{i:02d}.off")
    return d, coll.meshes[0].n_vertices


def test_per_shape_maps_and_order(tmp_path):
    d, nv = _folder(tmp_path)
    perm = np.random.default_rng(0).permutation(nv)
    for i in (1, 2, 3):
        np.savetxt(d / "maps" / f"shape-{i:02d}.txt", perm if i == 2 else np.arange(nv), fmt="%d")
    out = tmp_path / "build" / "m.toml"
    res = _run("manifest", d, "--shapes", "shape-03.off", "--shapes", "*.off", "--map", "maps/{name}.txt", "--out", out)
    assert res.exit_code == 0, res.output
    assert "3 shapes, correspondence p2p, base 'shape-03'" in res.output
    src = load_source(out)
    assert src.names == ["shape-03", "shape-01", "shape-02"] and src.correspondence_kind == "p2p" and not src.one_based
    np.testing.assert_array_equal(src.correspondence("shape-02"), perm)
    assert "../data/shape-01.off" in out.read_text()  # relative to the manifest


def test_pairs_by_number_compose_to_the_base(tmp_path):
    d, nv = _folder(tmp_path)
    rng = np.random.default_rng(1)
    t32, t21 = rng.permutation(nv), rng.permutation(nv)
    np.savetxt(d / "maps" / "3_to_2", t32, fmt="%d")
    np.savetxt(d / "maps" / "2_to_1", t21, fmt="%d")
    out = tmp_path / "c.yaml"
    assert _run("manifest", d, "--pairs", "maps/{from}_to_{to}", "--out", out).exit_code == 0
    src = load_source(out)
    np.testing.assert_array_equal(src.correspondence("shape-03"), t21[t32])  # 3 -> 2 -> 1


def test_errors_name_the_problem(tmp_path):
    d, _ = _folder(tmp_path)
    res = _run("manifest", d, "--map", "maps/{name}.vts", "--out", tmp_path / "x.toml")
    assert res.exit_code == 1 and "maps/shape-01.vts: no such file" in res.output and "3 of 3" in res.output
    res = _run("manifest", d, "--map", "maps/fixed.txt", "--out", tmp_path / "x.toml")
    assert res.exit_code == 1 and "no {name} field" in res.output
    res = _run("manifest", d, "--shapes", "*.obj", "--out", tmp_path / "x.toml")
    assert res.exit_code == 1 and "matches '*.obj'" in res.output
    res = _run("manifest", d, "--out", tmp_path / "x.txt")
    assert res.exit_code == 1 and "must end in .toml, .yaml or .yml" in res.output
    assert not (tmp_path / "x.toml").exists()


@pytest.mark.slow
def test_real_template_and_pair_collections(tmp_path):
    camel = shared_data("camel_gallop_pyfm")
    tosca = shared_data("TOSCA_humans_r5k_BCICP")
    assert _run("manifest", camel, "--pairs", "maps/{from}_to_{to}", "--out", tmp_path / "camel.toml").exit_code == 0
    src = load_source(tmp_path / "camel.toml")
    assert len(src.names) == 10 and src.correspondence_kind == "p2p"
    assert all(len(src.map_chain(n)) >= 1 for n in src.names if n != src.base)
    res = _run(
        "manifest", tosca, "--shapes", "david*.off", "--map", "corres/{name}.vts", "--out", tmp_path / "david.toml"
    )
    assert res.exit_code == 0 and "correspondence template (1-based)" in res.output
    assert load_source(tmp_path / "david.toml").names == [
        "david0",
        "david1",
        "david6",
        "david10",
        "david11",
        "david12",
        "david13",
    ]  # natural order
