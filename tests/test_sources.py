"""Reading collections: folders and manifests, every correspondence kind, and their errors.

Each correspondence format is round-tripped on real data (horse poses: identical; SCAPE:
1-based .vts templates; camel: 0-based p2p map chains) through a store, and compared with
the differences computed directly with the library API.
"""

from __future__ import annotations

import shutil
import textwrap

import numpy as np
import pytest
import scipy.sparse as sp
from conftest import shared_data

from shapediffs import Mesh, load_mesh, save_mesh
from shapediffs.collection import base_basis, member_differences
from shapediffs.datasets import icosphere, sphere_bumps
from shapediffs.fuzzy import write_fuzzy_collection
from shapediffs.parallel import compute_store
from shapediffs.sources import SourceError, load_source, natural_key, template_to_base
from shapediffs.store import open_store

K = 20

# SCAPE and camel meshes have a few non-manifold edges (the robust Laplacian is used)
pytestmark = pytest.mark.filterwarnings("ignore::shapediffs.MeshWarning")


def _direct(source, store, cache, names, corr_of, basis=None):
    """Compare every stored difference with base_basis + member_differences (the store's basis by default)."""
    basis = basis or open_store(store).parameters["basis"]
    ds = open_store(store).differences()
    assert ds.names == list(names)
    base_mesh = load_mesh(source.mesh_files[source.base], name=source.base)
    B = base_basis(base_mesh, basis=basis, k=K, cache_dir=cache)
    np.testing.assert_array_equal(ds.basis.eigenvectors, B.eigenvectors)
    for i, n in enumerate(names):
        mesh = load_mesh(source.mesh_files[n], name=n)
        V, R, _ = member_differences(B, mesh, corr_of(n), basis=basis)
        scale = np.abs(V.dense).max()
        np.testing.assert_allclose(ds.area[i].dense, V.dense, rtol=0, atol=1e-12 * scale)
        np.testing.assert_allclose(ds.conformal[i].dense, R.dense, rtol=0, atol=1e-12 * np.abs(R.dense).max())
        assert ds.area[i].target == n


# ---------------------------------------------------------------------------
# real data round trips
# ---------------------------------------------------------------------------


@pytest.mark.slow
def test_folder_identical_horse(tmp_path, eig_cache):
    data = shared_data("horse_poses")
    src = load_source(data)
    assert src.names == [str(i) for i in range(1, 11)]  # natural order: 2 before 10
    assert src.base == "1" and src.correspondence_kind == "identical"
    assert len(src.files) == 10
    assert src.correspondence("7") is None  # checked: same vertex count and faces
    # a manifest naming a subset, another base, paths relative to the manifest
    (tmp_path / "m").mkdir()
    for n in ("3", "5", "8"):
        shutil.copy(data / f"{n}.obj", tmp_path / "m" / f"{n}.obj")
    man = tmp_path / "horses.toml"
    man.write_text(
        'base = "5"\nshapes = ["m/8.obj", "m/3.obj", {name = "five", file = "m/5.obj"}]\ncorrespondence = "identical"\n'
    )
    with pytest.raises(SourceError, match="'5' is not one of the shapes"):
        load_source(man)
    man.write_text(man.read_text().replace('base = "5"', 'base = "five"'))
    src = load_source(man)
    assert src.names == ["8", "3", "five"] and src.base == "five"
    store = tmp_path / "s.zarr"
    compute_store(src, store, k=K, workers=1, progress=False, cache_dir=eig_cache)
    st = open_store(store)
    assert st.names == ["8", "3", "five"] and st.base == "five"
    assert st.correspondence("3") is None
    np.testing.assert_array_equal(st.base_mesh().vertices, load_mesh(data / "5.obj").vertices)
    _direct(src, store, eig_cache, src.names, lambda n: None)
    # the base's own differences are the identity (V = I, R = I off constants)
    ds = st.differences()
    np.testing.assert_allclose(ds.area[2].dense, np.eye(K), atol=1e-10)


@pytest.mark.slow
def test_template_vts_one_based_scape(tmp_path, eig_cache):
    data = shared_data("SCAPE_a_test_DUOFM")
    man = tmp_path / "scape.yaml"
    man.write_text(
        textwrap.dedent(f"""\
        correspondence: template
        one_based: true
        map: "{data}/corres/{{name}}.vts"
        shapes: ["{data}/mesh05[234].off"]
        """)
    )
    src = load_source(man)
    assert src.names == ["mesh052", "mesh053", "mesh054"] and src.base == "mesh052"

    def reference(name):  # independent composition N -> template -> base
        X = load_mesh(data / f"{name}.off").vertices
        vn = np.loadtxt(data / "corres" / f"{name}.vts", dtype=np.int64) - 1
        vb = np.loadtxt(data / "corres" / "mesh052.vts", dtype=np.int64) - 1
        T = np.full(X.shape[0], -1)
        for k in range(vn.size):
            if T[vn[k]] < 0:
                T[vn[k]] = vb[k]
        matched, un = np.flatnonzero(T >= 0), np.flatnonzero(T < 0)
        assert un.size > 0  # SCAPE meshes have vertices no template point hits
        d = ((X[un, None, :] - X[None, matched, :]) ** 2).sum(-1)
        T[un] = T[matched[np.argmin(d, axis=1)]]
        return T

    refs = {n: reference(n) for n in ("mesh053", "mesh054")}
    refs["mesh052"] = np.arange(load_mesh(data / "mesh052.off").n_vertices)
    for n, T in refs.items():
        np.testing.assert_array_equal(src.correspondence(n), T)
    store = tmp_path / "s.zarr"
    compute_store(src, store, k=K, workers=1, progress=False, cache_dir=eig_cache)
    st = open_store(store)
    for n, T in refs.items():
        np.testing.assert_array_equal(st.correspondence(n), T)
    _direct(src, store, eig_cache, src.names, refs.get)
    # read as 0-based, the same .vts files are refused with the fix in the message
    man.write_text(man.read_text().replace("one_based: true", "one_based: false"))
    with pytest.raises(SourceError, match=r"mesh05\d\.vts.*looks 1-based.*one_based = true"):
        load_source(man).correspondence("mesh053")


@pytest.mark.slow
def test_p2p_map_chain_camel(tmp_path, eig_cache):
    data = shared_data("camel_gallop_pyfm")
    names = [f"camel-gallop-{i:02d}" for i in (1, 2, 3, 4)]
    lines = ['correspondence = "p2p"', f"shapes = [{', '.join(repr(str(data / (n + '.off'))) for n in names)}]"]
    for f in sorted((data / "maps").iterdir()):
        i, j = (int(x) for x in f.name.split("_to_"))
        if i <= 4 and j <= 4:
            lines += ["[[maps]]", f'from = "camel-gallop-{i:02d}"', f'to = "camel-gallop-{j:02d}"', f'file = "{f}"']
    man = tmp_path / "camel.toml"
    man.write_text("\n".join(lines) + "\n")
    src = load_source(man)
    assert src.base == "camel-gallop-01"
    chain = [(a[-2:], b[-2:]) for a, b, _ in src.map_chain("camel-gallop-04")]
    assert chain == [("04", "02"), ("02", "03"), ("03", "01")]

    def m(i, j):
        return np.loadtxt(data / "maps" / f"{i}_to_{j}", dtype=np.int64)

    refs = {
        "camel-gallop-01": np.arange(load_mesh(data / "camel-gallop-01.off").n_vertices),
        "camel-gallop-02": m(3, 1)[m(2, 3)],
        "camel-gallop-03": m(3, 1),
        "camel-gallop-04": m(3, 1)[m(2, 3)[m(4, 2)]],
    }
    store = tmp_path / "s.zarr"
    compute_store(src, store, k=K, workers=1, progress=False, cache_dir=eig_cache)
    st = open_store(store)
    for n, T in refs.items():
        np.testing.assert_array_equal(st.correspondence(n), T)
    assert st.basis().operators.laplacian == "robust"
    _direct(src, store, eig_cache, names, refs.get)


def test_fuzzy_npz_round_trip(tmp_path, eig_cache):
    coll = sphere_bumps(2, subdivisions=2)
    man = write_fuzzy_collection(tmp_path / "fz", coll.meshes, sigma=0.2, noise=0.3, seed=3)
    src = load_source(man)
    assert src.correspondence_kind == "fuzzy" and src.names == coll.names
    P = src.correspondence("sphere_03")
    assert sp.issparse(P) and P.shape == (162, 162)
    np.testing.assert_allclose(np.asarray(P.sum(axis=1)).ravel(), 1.0)
    store = tmp_path / "s.zarr"
    compute_store(src, store, k=K, workers=1, progress=False, cache_dir=eig_cache)
    st = open_store(store)
    assert abs(st.correspondence("sphere_03") - P).max() == 0
    _direct(src, store, eig_cache, src.names, lambda n: sp.load_npz(tmp_path / "fz" / "maps" / f"{n}.npz"))


# ---------------------------------------------------------------------------
# small synthetic meshes for the validation errors
# ---------------------------------------------------------------------------


@pytest.fixture()
def spheres(tmp_path):
    """Three OFF meshes: a (42 vertices), b (162), c (42, other faces than a)."""
    v1, f1 = icosphere(1)
    v2, f2 = icosphere(2)
    save_mesh(Mesh(v1, f1, "a"), tmp_path / "a.off")
    save_mesh(Mesh(v2, f2, "b"), tmp_path / "b.off")
    save_mesh(Mesh(v1, np.roll(f1, 1, axis=0), "c"), tmp_path / "c.off")
    return tmp_path


def _write(path, text):
    path.write_text(textwrap.dedent(text))
    return path


def test_natural_order_and_template_nearest():
    assert sorted(["10", "2", "1", "a10", "a9"], key=natural_key) == ["1", "2", "10", "a9", "a10"]
    X = np.array([[0.0, 0, 0], [1, 0, 0], [2, 0, 0], [2.9, 0, 0]])
    # vertex 1 matched by template points 0 and 2 (first wins), 3 unmatched -> nearest matched (2)
    T = template_to_base(X, np.array([1, 0, 1, 2]), np.array([7, 5, 9, 4]))
    np.testing.assert_array_equal(T, [5, 7, 4, 4])


def test_identical_checks_vertex_count_and_faces(spheres):
    (spheres / "x").mkdir()
    shutil.copy(spheres / "a.off", spheres / "x" / "a.off")
    shutil.copy(spheres / "b.off", spheres / "x" / "b.off")
    src = load_source(spheres / "x")
    with pytest.raises(SourceError, match=r"b\.off: has 162 vertices but the base .*a\.off has 42"):
        src.correspondence("b")
    (spheres / "x" / "b.off").unlink()
    shutil.copy(spheres / "c.off", spheres / "x" / "c.off")
    with pytest.raises(SourceError, match=r"c\.off: has different faces than the base .*a\.off"):
        load_source(spheres / "x").correspondence("c")


def test_folder_errors(spheres):
    (spheres / "empty").mkdir()
    with pytest.raises(SourceError, match=r"empty: no mesh files"):
        load_source(spheres / "empty")
    (spheres / "dup").mkdir()
    shutil.copy(spheres / "a.off", spheres / "dup" / "a.off")
    save_mesh(load_mesh(spheres / "a.off"), spheres / "dup" / "a.ply")
    with pytest.raises(SourceError, match=r"two meshes named 'a'"):
        load_source(spheres / "dup")
    with pytest.raises(SourceError, match=r"nope: not found"):
        load_source(spheres / "nope")
    with pytest.raises(SourceError, match=r"base 'zz' is not one of the shapes \(a, b, c\)"):
        load_source(spheres, base="zz")
    (spheres / "notes.txt").write_text("x")
    with pytest.raises(SourceError, match=r"notes\.txt: not a folder and not a manifest"):
        load_source(spheres / "notes.txt")


def test_manifest_key_errors(spheres):
    m = spheres / "m.toml"
    _write(m, 'shapes = ["a.off"]\nshapez = 1\n')
    with pytest.raises(SourceError, match=r"m\.toml: unknown key 'shapez' in the manifest; allowed: "):
        load_source(m)
    _write(m, 'shapes = [{file = "a.off", nmae = "x"}]\n')
    with pytest.raises(SourceError, match=r"m\.toml: unknown key 'nmae' in shapes\[0\]"):
        load_source(m)
    _write(m, 'shapes = ["a.off", "missing.off"]\n')
    with pytest.raises(SourceError, match=r"m\.toml: shapes\[1\]: mesh file .*missing\.off not found"):
        load_source(m)
    _write(m, 'shapes = ["a.off"]\nbase = "b"\n')
    with pytest.raises(SourceError, match=r"m\.toml: base 'b' is not one of the shapes \(a\)"):
        load_source(m)
    _write(m, 'shapes = ["a.off"]\ncorrespondence = "magic"\n')
    with pytest.raises(SourceError, match=r"correspondence = 'magic' is unknown"):
        load_source(m)
    _write(m, 'shapes = ["a.off"\n')
    with pytest.raises(SourceError, match=r"m\.toml: manifest is not valid TOML"):
        load_source(m)
    y = _write(
        spheres / "m.yaml", "shapes: [a.off, b.off]\ncorrespondence: p2p\nmaps:\n  - {from: b, to: q, file: x}\n"
    )
    with pytest.raises(SourceError, match=r"m\.yaml: maps\[0\] names shape 'q', which is not in 'shapes'"):
        load_source(y)
    _write(y, "shapes: [a.off, b.off]\ncorrespondence: p2p\nmaps:\n  - {from: b, to: a, file: nothere.txt}\n")
    with pytest.raises(SourceError, match=r"maps\[0\]: map file .*nothere\.txt \(b -> a\) not found"):
        load_source(y)
    _write(y, "shapes: [a.off, b.off]\ncorrespondence: template\nmap: 'corres/{name}.vts'\n")
    with pytest.raises(SourceError, match=r"correspondence file .*corres/a\.vts \(of shape 'a'\) not found"):
        load_source(y)
    _write(y, "shapes: [a.off, b.off]\ncorrespondence: fuzzy\nshapes_extra: 1\n")
    with pytest.raises(SourceError, match=r"unknown key 'shapes_extra'"):
        load_source(y)


def test_p2p_file_errors(spheres):
    m = spheres / "p.toml"
    t = spheres / "b_to_a.txt"
    _write(
        m,
        """\
        correspondence = "p2p"
        shapes = ["a.off", {file = "b.off", map = "b_to_a.txt"}]
        """,
    )
    good = np.arange(162) % 42
    t.write_text("\n".join(map(str, good)) + "\n")
    np.testing.assert_array_equal(load_source(m).correspondence("b"), good)
    t.write_text("\n".join(map(str, good[:100])) + "\n")
    with pytest.raises(
        SourceError,
        match=r"b_to_a\.txt: p2p map b -> a: has 100 lines, expected 162 "
        r"\(one line per vertex of 'b', b\.off\)",
    ):
        load_source(m).correspondence("b")
    bad = good.copy()
    bad[7] = 50
    t.write_text("\n".join(map(str, bad)) + "\n")
    with pytest.raises(SourceError, match=r"b_to_a\.txt: p2p map b -> a: line 8 is 50, outside 0\.\.41"):
        load_source(m).correspondence("b")
    t.write_text("\n".join(map(str, good + 1)) + "\n")  # a 1-based file read as 0-based
    with pytest.raises(
        SourceError,
        match=r"line \d+ is 42 == the vertex count 42 and no index is 0: the file looks "
        r"1-based -> set one_based = true",
    ):
        load_source(m).correspondence("b")
    m.write_text(m.read_text() + "one_based = true\n")
    np.testing.assert_array_equal(load_source(m).correspondence("b"), good)
    t.write_text("\n".join(map(str, good)) + "\n")  # now a 0-based file read as 1-based
    with pytest.raises(SourceError, match=r"contains index 0 but one_based = true; the file looks 0-based"):
        load_source(m).correspondence("b")
    t.write_text("1\n2\nthree\n")
    with pytest.raises(SourceError, match=r"b_to_a\.txt: p2p map b -> a: line 3 is 'three', not one integer"):
        load_source(m).correspondence("b")
    # no chain of maps from c to the base
    _write(
        m,
        """\
        correspondence = "p2p"
        shapes = ["a.off", "b.off", "c.off"]
        [[maps]]
        from = "b"
        to = "a"
        file = "b_to_a.txt"
        [[maps]]
        from = "a"
        to = "c"
        file = "b_to_a.txt"
        """,
    )
    with pytest.raises(SourceError, match=r"p\.toml: no chain of p2p maps leads from 'c' to the base 'a'"):
        load_source(m)


def test_template_and_fuzzy_file_errors(spheres):
    (spheres / "corres").mkdir()
    (spheres / "corres" / "a.vts").write_text("\n".join(str(i) for i in range(1, 43)) + "\n")
    (spheres / "corres" / "b.vts").write_text("\n".join(str(i) for i in range(1, 40)) + "\n")
    y = _write(
        spheres / "t.yaml",
        "shapes: [a.off, b.off]\ncorrespondence: template\none_based: true\nmap: 'corres/{name}.vts'\n",
    )
    with pytest.raises(SourceError, match=r"b\.vts: template file of 'b': has 39 lines, expected 42"):
        load_source(y).correspondence("b")
    _write(y, "shapes: [a.off, {file: b.off, map: corres/b.vts}]\ncorrespondence: template\n")
    with pytest.raises(SourceError, match=r"1 shape\(s\) have no template file \(first: 'a'\)"):
        load_source(y)
    # fuzzy: wrong shape, then not row-stochastic
    sp.save_npz(spheres / "b.npz", sp.random(162, 10, density=0.5, format="csr", random_state=0))
    _write(y, "shapes: [a.off, {file: b.off, map: b.npz}]\ncorrespondence: fuzzy\n")
    with pytest.raises(SourceError, match=r"b\.npz: fuzzy map of 'b' has shape \(162, 10\), expected .* \(162, 42\)"):
        load_source(y).correspondence("b")
    sp.save_npz(spheres / "b.npz", sp.csr_matrix(np.full((162, 42), 0.5)))
    with pytest.raises(SourceError, match=r"b\.npz: fuzzy map of 'b': row 0 sums to 21 .*normalise every row"):
        load_source(y).correspondence("b")
    (spheres / "b.npz").write_text("not an npz")
    with pytest.raises(SourceError, match=r"b\.npz: fuzzy map of 'b': not a scipy sparse \.npz file"):
        load_source(y).correspondence("b")
    _write(y, "shapes: [a.off, b.off]\ncorrespondence: fuzzy\n")
    with pytest.raises(SourceError, match=r"shape 'b' has no \.npz map file"):
        load_source(y)
