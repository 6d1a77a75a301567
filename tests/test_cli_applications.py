"""``shapediffs explore``, ``analogy`` and ``align`` on stores and sources.

Two small generated collections (4 x 4 bump grid, 642 vertices): spheres,
and ellipsoids with another tessellation whose files are named in a
shuffled order (so that the true alignment is not the file order).
"""

import json

import numpy as np
import pytest
from click.testing import CliRunner
from scipy.spatial import cKDTree

from shapediffs.cli import main
from shapediffs.datasets import BUMP_CENTERS, sphere_bumps
from shapediffs.mesh import save_mesh

AXES = (1.2, 1.0, 0.9)


def _run(args):
    res = CliRunner().invoke(main, [str(a) for a in args])
    return res


def _ok(args):
    res = _run(args)
    assert res.exit_code == 0, res.output
    return res.stdout  # progress bars and warnings go to stderr


@pytest.fixture(scope="module")
def collections(tmp_path_factory):
    root = tmp_path_factory.mktemp("apps")
    sph = sphere_bumps(4, subdivisions=3)
    ell = sphere_bumps(4, subdivisions=3, tessellation_seed=1, axes=AXES, prefix="ellipsoid")
    perm = np.random.default_rng(0).permutation(16)  # sphere s <-> ell_{perm[s]}
    (root / "sph").mkdir()
    (root / "ell").mkdir()
    for m in sph.meshes:
        save_mesh(m, root / "sph" / f"{m.name}.off")
    ell_names = [f"ell_{perm[s] + 1:02d}" for s in range(16)]
    for m, n in zip(ell.meshes, ell_names, strict=False):
        save_mesh(m.copy(name=n), root / "ell" / f"{n}.off")
    _ok(["compute", root / "sph", "--store", root / "sph.zarr", "-k", 30, "--workers", 1, "-q"])
    # the ellipsoid store's base is the ellipsoid version of sphere_01
    _ok(["compute", root / "ell", "--store", root / "ell.zarr", "-k", 30, "--workers", 1, "-q", "--base", ell_names[0]])
    base = sph.meshes[0]
    bump1 = int(np.argmax(base.vertices @ BUMP_CENTERS[0]))
    bump2 = int(np.argmax(base.vertices @ BUMP_CENTERS[1]))
    # cross map T: ellipsoid base -> sphere base, by directions on the unit sphere
    ua = base.vertices / np.linalg.norm(base.vertices, axis=1, keepdims=True)
    ub = ell.meshes[0].vertices / np.array(AXES)
    ub /= np.linalg.norm(ub, axis=1, keepdims=True)
    np.savetxt(root / "cross.txt", cKDTree(ua).query(ub)[1], fmt="%d")
    truth = {sph.names[s]: ell_names[s] for s in range(16)}
    return {"root": root, "sph": sph, "truth": truth, "bump1": bump1, "bump2": bump2, "ell_names": ell_names}


def _row(name):
    """Grid row (bump one index) of sphere_XX in the 4 x 4 grid."""
    return (int(name.split("_")[1]) - 1) // 4


@pytest.mark.slow
def test_explore_sort_by_roi(collections):
    c = collections
    out = _ok(
        [
            "explore",
            c["root"] / "sph.zarr",
            "--roi",
            f"ball:{c['bump1']}:0.5",
            "--like",
            "sphere_06",
            "--top",
            0,
            "--json",
        ]
    )
    res = json.loads(out)
    assert res["base"] == "sphere_01" and res["rois"][0]["n_base_vertices"] > 10
    names = [r["name"] for r in res["similar"]["ranking"]]
    assert len(names) == 16 and names[0] == "sphere_06"
    assert {_row(n) for n in names[:4]} == {1}  # same bump-one size first
    rows = [_row(n) for n in names]
    assert rows[4:8] in ([0] * 4, [2] * 4) and 3 in rows[-4:]
    # text output names the shapes too
    text = _ok(["explore", c["root"] / "sph.zarr", "--roi", f"ball:{c['bump1']}:0.5", "--like", "sphere_06"])
    assert "similar to sphere_06" in text and "sphere_06" in text.splitlines()[2]


def test_explore_magnify_interpolate_and_facets(collections, tmp_path):
    c = collections
    store = c["root"] / "sph.zarr"
    res = json.loads(
        _ok(
            [
                "explore",
                store,
                "--roi",
                f"ball:{c['bump1']}:0.5",
                "--magnify",
                "sphere_05",
                "--factor",
                2,
                "--interpolate",
                "sphere_01",
                "sphere_13",
                "--steps",
                4,
                "--json",
            ]
        )
    )
    # bump one: sizes 0.1, 0.217, 0.333, 0.45; sphere_05 is 0.117 above the base, twice that is row 2
    assert _row(res["magnify"]["ranking"][0]["name"]) == 2
    assert res["magnify"]["mode"] == "deviation"
    shapes = [r["name"] for r in res["interpolate"]["shapes"]]
    assert shapes[0] == "sphere_01" and shapes[-1] == "sphere_13"
    assert [_row(n) for n in shapes] == [0, 1, 2, 3]
    # two ROIs, similar along both
    res = json.loads(
        _ok(
            [
                "explore",
                store,
                "--roi",
                f"ball:{c['bump1']}:0.5",
                "--roi",
                f"ball:{c['bump2']}:0.5",
                "--like",
                "sphere_06",
                "--combine",
                "max",
                "--top",
                9,
                "--json",
            ]
        )
    )
    near = {r["name"] for r in res["similar"]["ranking"]}
    grid = {f"sphere_{1 + 4 * i + j:02d}" for i in range(3) for j in range(3)}  # the 3x3 block around (1, 1)
    assert near == grid and res["similar"]["combine"] == "max"
    # an ROI as a vertex file on a member, and a picture
    (tmp_path / "roi.txt").write_text("# bump one\n" + "\n".join(str(v) for v in [c["bump1"]]) + "\n")
    png = tmp_path / "explore.png"
    res = json.loads(
        _ok(
            [
                "explore",
                store,
                "--roi",
                f"vertices:{tmp_path / 'roi.txt'}@sphere_16",
                "--like",
                "sphere_06",
                "--out",
                png,
                "--top",
                3,
                "--json",
            ]
        )
    )
    assert res["rois"][0]["shape"] == "sphere_16" and res["rois"][0]["n_base_vertices"] == 1
    assert png.stat().st_size > 1000 and res["out"] == str(png)


def test_explore_from_a_source_folder(collections):
    c = collections
    res = json.loads(
        _ok(
            [
                "explore",
                c["root"] / "sph",
                "-k",
                30,
                "--roi",
                f"ball:{c['bump1']}:0.5",
                "--like",
                "sphere_11",
                "--top",
                4,
                "--json",
            ]
        )
    )
    assert {_row(r["name"]) for r in res["similar"]["ranking"]} == {2}


def test_explore_errors(collections):
    store = collections["root"] / "sph.zarr"
    for roi, msg in (
        ("disc:1:2", "ball:VERTEX:RADIUS"),
        ("ball:x:0.5", "integer vertex"),
        ("ball:99999:0.5", "outside"),
        ("ball:0:-1", "positive"),
        ("ball:0:0.5@nobody", "nobody"),
    ):
        res = _run(["explore", store, "--roi", roi, "--like", "sphere_02"])
        assert res.exit_code != 0 and msg in res.output, (roi, res.output)
    res = _run(["explore", store, "--roi", "ball:0:0.5"])
    assert res.exit_code != 0 and "--like" in res.output
    res = _run(["explore", store, "--roi", "ball:0:0.5", "--like", "nobody"])
    assert res.exit_code != 0 and "nobody" in res.output
    res = _run(["explore", collections["root"] / "missing.zarr", "--roi", "ball:0:0.5", "--like", "x"])
    assert res.exit_code != 0 and "missing.zarr: no such store or source" in res.output


@pytest.mark.slow
def test_analogy_in_one_store(collections, tmp_path):
    store = collections["root"] / "sph.zarr"
    # sphere_05 = sphere_01 with bump one grown a step; sphere_07 (1, 2) grown a step is sphere_11 (2, 2)
    for extra in ([], ["--no-cross-map"]):
        res = json.loads(
            _ok(["analogy", store, "--a", "sphere_01", "--b", "sphere_05", "--c", "sphere_07", "--json", *extra])
        )
        assert res["best"] == "sphere_11" and res["ranking"][0]["name"] == "sphere_11"
        assert len(res["ranking"]) == 5
    png = tmp_path / "analogy.png"
    text = _ok(["analogy", store, "--a", "sphere_01", "--b", "sphere_05", "--c", "sphere_07", "--out", png])
    assert "sphere_11" in text.splitlines()[0] and png.stat().st_size > 1000
    res = _run(["analogy", store, "--a", "sphere_01"])
    assert res.exit_code != 0 and "--b" in res.output


def test_analogy_in_one_store_with_cross_map_file(collections, tmp_path):
    """--cross-map FILE inside one store: the map C -> A is read from the file
    (here the identity of the shared tessellation), bases of A and C are
    computed, and the analogy is solved through that map."""
    store = collections["root"] / "sph.zarr"
    from shapediffs.store import open_store

    n = open_store(store).base_mesh().n_vertices
    cm = tmp_path / "c_to_a.txt"
    cm.write_text("\n".join(map(str, range(n))) + "\n")
    res = json.loads(
        _ok(["analogy", store, "--a", "sphere_01", "--b", "sphere_05", "--c", "sphere_07", "--cross-map", cm, "--json"])
    )
    assert res["best"] == "sphere_11" and res["cross_map"] == str(cm)
    bad = tmp_path / "short.txt"
    bad.write_text("0\n1\n")
    res = _run(["analogy", store, "--a", "sphere_01", "--b", "sphere_05", "--c", "sphere_07", "--cross-map", bad])
    assert res.exit_code != 0 and "short.txt" in res.output


@pytest.mark.slow
def test_analogy_between_two_stores(collections, tmp_path):
    c = collections
    sph, ell = c["root"] / "sph.zarr", c["root"] / "ell.zarr"
    for extra in (
        ["--cross-map", c["root"] / "cross.txt"],
        ["--cross-map", c["root"] / "cross.txt", "--metric", "commutation"],
    ):
        res = json.loads(_ok(["analogy", sph, ell, "--json", *extra]))
        got = {r["name"]: r["assigned_name"] for r in res["matches"]}
        assert got == c["truth"], extra
    png = tmp_path / "multiple.png"
    res = json.loads(_ok(["analogy", sph, ell, "--no-cross-map", "--json", "--out", png]))
    assert png.stat().st_size > 1000 and res["out"] == str(png)
    got = {r["name"]: r["assigned_name"] for r in res["matches"]}
    assert sum(got[n] == c["truth"][n] for n in got) >= 12
    res = _run(["analogy", sph, ell])
    assert res.exit_code != 0 and "exactly one" in res.output


@pytest.mark.slow
def test_align_stores_and_sources(collections, tmp_path):
    c = collections
    png = tmp_path / "align.png"
    res = json.loads(_ok(["align", c["root"] / "sph.zarr", c["root"] / "ell.zarr", "--top", 2, "--json", "--out", png]))
    assert png.stat().st_size > 1000
    assert res["n"] == 16 and res["solver"] == "qap"
    best = dict(map(tuple, res["alignments"][0]["pairs"]))
    assert best == c["truth"]
    # the runner-up swaps the two bumps (an isometry of the spheres, broken by the ellipsoid)
    second = dict(map(tuple, res["alignments"][1]["pairs"]))
    assert sum(second[n] != c["truth"][n] for n in second) >= 2
    # sources directly (computed in memory; the bases need not correspond)
    text = _ok(["align", c["root"] / "sph", c["root"] / "ell", "--top", 1])
    assert text.startswith("#1 distance")
    for n, m in c["truth"].items():
        assert f"{n} = {m}" in text
