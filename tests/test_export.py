"""``shapediffs export``: differences as .npz by name, per-vertex functions as coloured PLY; ``pca --components``."""

from __future__ import annotations

import json

import numpy as np
import pytest
import trimesh
from click.testing import CliRunner

from shapediffs.analysis.shape_space import local_distortion
from shapediffs.cli import main
from shapediffs.collection import compute_differences
from shapediffs.datasets import sphere_bumps
from shapediffs.export import load_differences
from shapediffs.mesh import save_mesh
from shapediffs.store import open_store


def _ok(*args):
    res = CliRunner().invoke(main, [str(a) for a in args])
    assert res.exit_code == 0, res.output
    return res


@pytest.fixture(scope="module")
def store(tmp_path_factory):
    root = tmp_path_factory.mktemp("export")
    for m in sphere_bumps(3, subdivisions=2).meshes:
        save_mesh(m, root / f"{m.name}.off")
    _ok("compute", root, "--store", root / "s.zarr", "-k", 12, "--workers", 1, "-q")
    return root / "s.zarr"


def test_local_distortion_identities():
    M = sphere_bumps(2, subdivisions=2).meshes[0]
    s = 1.5
    ds = compute_differences([M, M.copy(name="same"), M.copy(vertices=s * M.vertices, name="big")], k=12)
    for i, (area, conformal) in enumerate([(1.0, 1.0), (1.0, 1.0), (s**2, 1.0)]):
        np.testing.assert_allclose(local_distortion(ds.area[i]), area, rtol=1e-9)
        np.testing.assert_allclose(local_distortion(ds.conformal[i]), conformal, rtol=1e-6)


def test_export_writes_npz_and_ply_that_read_back(store, tmp_path):
    out = tmp_path / "exp"
    res = json.loads(
        _ok("export", store, "--out", out, "--roi", "ball:0:0.6", "--distortion", "sphere_05", "--json").stdout
    )
    files = {f["file"] for f in res["files"]}
    assert files == {
        "differences.npz",
        "variability_area.ply",
        "variability_conformal.ply",
        "region_1.ply",
        "distortion_area_sphere_05.ply",
        "distortion_conformal_sphere_05.ply",
    }
    assert json.loads((out / "export.json").read_text()) == res
    st = open_store(store)
    ds = st.differences()
    back = load_differences(out / "differences.npz")
    assert back["names"] == ds.names and back["base"] == ds.base
    for i, n in enumerate(ds.names):
        np.testing.assert_array_equal(back["area"][n], ds.area[i].dense)
        np.testing.assert_array_equal(back["conformal"][n], ds.conformal[i].dense)
    base = st.base_mesh()
    var = json.loads(_ok("variability", store, "--kind", "conformal", "--json").stdout)["values"]
    for name, values in (
        ("variability_conformal.ply", var),
        ("distortion_area_sphere_05.ply", local_distortion(ds.area[ds.index("sphere_05")])),
    ):
        ply = trimesh.load(out / name, process=False)
        np.testing.assert_allclose(ply.vertices, base.vertices, atol=1e-6)  # float32 in the file, base order
        np.testing.assert_array_equal(ply.faces, base.faces)
        np.testing.assert_allclose(ply.metadata["_ply_raw"]["vertex"]["data"]["quality"], values, rtol=1e-12)
        rgb = ply.visual.vertex_colors[:, :3].astype(int)
        assert len(np.unique(rgb, axis=0)) > 10  # painted, not one colour
    region = trimesh.load(out / "region_1.ply", process=False).metadata["_ply_raw"]["vertex"]["data"]["quality"]
    assert set(np.unique(region)) == {0.0, 1.0} and region[0] == 1.0


def test_export_refuses_unknown_member(store, tmp_path):
    res = CliRunner().invoke(main, ["export", str(store), "--out", str(tmp_path / "e"), "--distortion", "nobody"])
    assert res.exit_code == 1 and "nobody" in res.output and not (tmp_path / "e").exists()


def test_pca_components_choose_the_axes(store, tmp_path):
    js = json.loads(_ok("pca", store, "--components", "1,3", "--json").stdout)
    assert js["components"] == [1, 3]
    text = _ok("pca", store, "--components", "1,3", "--out", tmp_path / "p.png").stdout.splitlines()
    header = next(i for i, ln in enumerate(text) if ln.startswith("shape"))
    assert text[header].split()[1:] == ["PC1", "PC3"]
    for ln in text[header + 1 : header + 1 + len(js["names"])]:
        name, a, b = ln.split()
        np.testing.assert_allclose([float(a), float(b)], np.array(js["coords"][name])[[0, 2]], rtol=1e-3, atol=1e-6)
    res = CliRunner().invoke(main, ["pca", str(store), "--components", "1,1"])
    assert res.exit_code == 2 and "--components" in res.output


@pytest.mark.parametrize("field", ["varying", "constant"])
def test_one_colour_map_for_export_and_explorer(tmp_path, field):
    """The explorer's PLY and `shapediffs export`'s PLY of one field are the same file contents:
    the same colours (a constant field: the map's middle colour in both) and the values as quality."""
    import matplotlib

    from shapediffs.explorer.display import colored_ply
    from shapediffs.export import save_colored_ply

    M = sphere_bumps(2, subdivisions=2).meshes[0]
    v = M.vertices[:, 2].copy() if field == "varying" else np.full(M.n_vertices, 0.3)
    save_colored_ply(tmp_path / "export.ply", M, v, cmap="RdBu_r")
    (tmp_path / "explorer.ply").write_bytes(colored_ply(M, v, name="RdBu_r"))
    plies = [trimesh.load(tmp_path / f"{w}.ply", process=False) for w in ("export", "explorer")]
    for ply in plies:
        np.testing.assert_array_equal(ply.vertices, M.vertices)  # doubles, the mesh's order
        np.testing.assert_array_equal(ply.faces, M.faces)
        np.testing.assert_array_equal(ply.metadata["_ply_raw"]["vertex"]["data"]["quality"], v)
    colours = [ply.visual.vertex_colors for ply in plies]
    np.testing.assert_array_equal(colours[0], colours[1])
    if field == "constant":
        middle = np.round(255 * np.asarray(matplotlib.colormaps["RdBu_r"](0.5))).astype(np.uint8)
        assert (colours[0] == middle).all()
    else:
        assert len(np.unique(colours[0], axis=0)) > 10
