"""The store: layout, completion records and checksums, invalidation, identity checks."""

from __future__ import annotations

import hashlib
import shutil

import numpy as np
import pytest
import zarr
from conftest import shared_data, store_contents

from shapediffs import load_mesh, save_mesh
from shapediffs.collection import member_differences
from shapediffs.parallel import compute_store
from shapediffs.sources import load_source
from shapediffs.store import CHUNK, StoreError, group_key, open_store, read_entry

K = 20
NAMES = ["1", "2", "3", "4"]


@pytest.fixture()
def horses(tmp_path):
    """Four horse poses copied into a folder (identical tessellation)."""
    data = shared_data("horse_poses")
    folder = tmp_path / "horses"
    folder.mkdir()
    for n in NAMES:
        shutil.copy(data / f"{n}.obj", folder / f"{n}.obj")
    return folder


def _run(src, store, cache, **kw):
    kw.setdefault("k", K)
    return compute_store(src, store, workers=1, progress=False, cache_dir=cache, **kw)


_contents = store_contents


def _chunk_file(store, name, array, group="shapes"):
    """The chunk file holding (the start of) logical array ``array`` of an entry, and the
    byte offset of that array's middle inside it."""
    rec = zarr.open_group(str(store), path=f"{group}/{name}" if group else name, mode="r").attrs["complete"]
    L = rec["layout"][array]
    size = int(np.prod(L["shape"]))
    mid = L["offset"] + size // 2
    item = np.dtype(L["in"]).itemsize
    path = store / group / name / L["in"] / "c" / str(mid // CHUNK)
    assert path.is_file(), f"no chunk file {path}"
    return path, (mid % CHUNK) * item


@pytest.mark.slow
def test_layout_metadata_and_api(horses, tmp_path, eig_cache):
    store = tmp_path / "s.zarr"
    rep = _run(horses, store, eig_cache, kinds=("area", "conformal", "extrinsic"))
    assert rep.computed == NAMES and rep.reused == [] and rep.base_computed
    st = open_store(store)
    meta = st.metadata
    assert meta["format"] == "shapediffs-store" and meta["package_version"]
    assert meta["names"] == NAMES and meta["base"] == "1" and st.names == NAMES
    assert meta["parameters"]["basis"] == "lb-hat" and meta["parameters"]["k"] == K
    assert meta["parameters"]["kinds"] == ["area", "conformal", "extrinsic"]
    assert meta["correspondence"] == "identical"
    for n in NAMES:  # input hashes: sha256 of the file bytes
        f = horses / f"{n}.obj"
        assert meta["inputs"][str(f)] == hashlib.sha256(f.read_bytes()).hexdigest()
    # per shape: operators, functional map, the three differences, mesh, completion record
    # on disk: the logical arrays packed into one float and one integer Zarr array
    g = zarr.open_group(str(store), path="shapes/3", mode="r")
    assert {name for name, _ in g.arrays()} == {"float64", "int32"}
    rec = g.attrs["complete"]
    assert set(rec) >= {"key", "checksum", "arrays", "layout", "base_key", "base_checksum"}
    arrays, attrs, _ = read_entry(str(store), "shapes/3")
    assert set(arrays) == {
        "W_data",
        "W_indices",
        "W_indptr",
        "A",
        "area",
        "conformal",
        "extrinsic",
        "vertices",
        "faces",
    }
    assert set(arrays) == set(rec["arrays"]) == set(rec["layout"])
    assert arrays["faces"].dtype == np.int64
    np.testing.assert_array_equal(arrays["faces"], load_mesh(horses / "3.obj").faces)
    # the smallest arrays come first: the differences lie in the first chunk
    assert max(rec["layout"][a]["offset"] for a in ("area", "conformal", "extrinsic")) < rec["layout"]["A"]["offset"]
    # only what is asked for is read, and it is verified
    part, _, _ = read_entry(str(store), "shapes/3", names=["area", "nothing"])
    assert list(part) == ["area"]
    np.testing.assert_array_equal(part["area"], arrays["area"])
    base, _, _ = read_entry(str(store), "base")
    assert base["eigenvectors"].shape == (8431, K) and base["eigenvalues"].shape == (K,)
    # the hat-target functional map is kept factored and rebuilt bit for bit
    assert attrs["fmap"] == "factored" and "fmap" not in arrays
    # the API the applications build on
    mesh = load_mesh(horses / "1.obj")
    np.testing.assert_array_equal(st.base_mesh().vertices, mesh.vertices)
    np.testing.assert_array_equal(st.base_mesh().faces, mesh.faces)
    assert st.correspondence("2") is None
    ops = st.operators("3")
    assert ops.stiffness.shape == (8431, 8431) and ops.laplacian == "cotan"
    F = st.functional_map("3")
    assert F.matrix.shape == (8431, K)
    _, _, F_mem = member_differences(st.basis(), mesh_3 := load_mesh(horses / "3.obj"), None, basis="lb-hat")
    np.testing.assert_array_equal(F.matrix, F_mem.matrix)
    assert F.target.n_vertices == mesh_3.n_vertices
    ds = st.differences()
    assert ds.names == NAMES and ds.base == "1" and ds.basis.size == K
    assert ds.arrays("area").shape == (4, K, K)
    assert all(st.status()[n] is None for n in NAMES)
    assert ds.kinds == ("area", "conformal", "extrinsic") and ds.arrays("extrinsic").shape == (4, K, K)
    # re-running recomputes nothing
    rep = _run(horses, store, eig_cache, kinds=("area", "conformal", "extrinsic"))
    assert rep.computed == [] and rep.reused == NAMES and not rep.base_computed
    # a store written before DifferenceOptions.kinds (no "kinds" parameter) is resumed and read as before
    root = zarr.open_group(str(store), mode="a")
    meta = dict(root.attrs["shapediffs"])
    meta["parameters"] = {p: v for p, v in meta["parameters"].items() if p != "kinds"}
    root.attrs["shapediffs"] = meta
    assert open_store(store).differences().kinds == ("area", "conformal", "extrinsic")
    rep = _run(horses, store, eig_cache)
    assert rep.computed == [] and rep.reused == NAMES and open_store(store).parameters["kinds"] == ["area", "conformal"]


@pytest.mark.slow
def test_truncated_and_corrupted_entries_are_detected_and_recomputed(horses, tmp_path, eig_cache):
    store = tmp_path / "s.zarr"
    _run(horses, store, eig_cache)
    before = _contents(store)
    # truncate one chunk of shape 2, flip one byte (same length) in a chunk of shape 4
    f2, _ = _chunk_file(store, "2", "area")
    f2.write_bytes(f2.read_bytes()[: len(f2.read_bytes()) // 2])
    f4, at = _chunk_file(store, "4", "conformal")
    raw = bytearray(f4.read_bytes())
    raw[at] ^= 0xFF
    f4.write_bytes(bytes(raw))
    st = open_store(store)
    status = st.status()
    assert status["1"] is None and status["3"] is None
    assert status["2"] is not None and status["4"] is not None
    with pytest.raises(
        StoreError, match=r"2 of 4 shapes are not usable; first: .*shape '2'.*re-run `shapediffs compute"
    ):
        st.differences()
    with pytest.raises(StoreError, match=r"shape '4' .* is corrupted \(checksum mismatch of array 'conformal'\)"):
        st.entry("4")
    rep = _run(horses, store, eig_cache)
    assert rep.computed == ["2", "4"] and rep.reused == ["1", "3"]
    assert set(rep.invalid) == {"2", "4"}
    after = _contents(store)
    assert after.keys() == before.keys()
    for key in before:
        np.testing.assert_array_equal(after[key], before[key], err_msg=key)
    # an entry without its completion record (a run killed while writing it) is recomputed
    g = zarr.open_group(str(store), path="shapes/3", mode="a")
    del g.attrs["complete"]
    rep = _run(horses, store, eig_cache)
    assert rep.computed == ["3"] and "incomplete" in rep.invalid["3"]
    # a corrupted base is recomputed; the same eigenpairs (cache) keep every member valid
    fb, _ = _chunk_file(store, "base", "eigenvectors", group="")
    fb.write_bytes(fb.read_bytes()[:100])
    with pytest.raises(StoreError, match="base entry"):
        open_store(store).differences()
    rep = _run(horses, store, eig_cache)
    assert rep.base_computed and rep.computed == []


@pytest.mark.slow
def test_changing_one_input_invalidates_exactly_what_depends_on_it(horses, tmp_path, eig_cache):
    store = tmp_path / "s.zarr"
    _run(horses, store, eig_cache)
    old = open_store(store).differences().arrays("area")
    # a member's file: only that member
    m3 = load_mesh(horses / "3.obj")
    save_mesh(m3.copy(vertices=m3.vertices * 1.01), horses / "3.obj")
    rep = _run(horses, store, eig_cache)
    assert rep.computed == ["3"] and rep.reused == ["1", "2", "4"] and not rep.base_computed
    new = open_store(store).differences().arrays("area")
    np.testing.assert_allclose(new[2], 1.01**2 * old[2], rtol=1e-9)  # V scales with area
    np.testing.assert_array_equal(new[[0, 1, 3]], old[[0, 1, 3]])
    # k_target only matters for --basis lb: nothing to do
    rep = _run(horses, store, eig_cache, k_target=33)
    assert rep.computed == []
    # k: the base basis and so every member
    rep = _run(horses, store, eig_cache, k=K - 2)
    assert rep.base_computed and rep.computed == NAMES
    assert open_store(store).differences().basis.size == K - 2
    # the base's file: everything
    m1 = load_mesh(horses / "1.obj")
    save_mesh(m1.copy(vertices=m1.vertices * 1.02), horses / "1.obj")
    rep = _run(horses, store, eig_cache, k=K - 2)
    assert rep.base_computed and rep.computed == NAMES
    # a new shape is added, a removed one is no longer listed
    shutil.copy(shared_data("horse_poses") / "7.obj", horses / "7.obj")
    (horses / "4.obj").unlink()
    rep = _run(horses, store, eig_cache, k=K - 2)
    assert rep.computed == ["7"] and rep.reused == ["1", "2", "3"]
    assert open_store(store).names == ["1", "2", "3", "7"]


@pytest.mark.slow
def test_other_version_option_or_base_is_refused(horses, tmp_path, eig_cache):
    store = tmp_path / "s.zarr"
    _run(horses, store, eig_cache)
    with pytest.raises(StoreError, match=r"basis 'lb-hat', asked 'lb'.*new --store, or --overwrite"):
        _run(horses, store, eig_cache, basis="lb")
    with pytest.raises(StoreError, match=r"kinds area,conformal, asked area,conformal,extrinsic.*--overwrite"):
        _run(horses, store, eig_cache, kinds=("area", "conformal", "extrinsic"))
    with pytest.raises(StoreError, match=r"base '1', asked '2'"):
        compute_store(load_source(horses, base="2"), store, k=K, workers=1, progress=False, cache_dir=eig_cache)
    root = zarr.open_group(str(store), mode="a")
    meta = dict(root.attrs["shapediffs"])
    meta["package_version"] = "0.0.1"
    root.attrs["shapediffs"] = meta
    with pytest.raises(StoreError, match=r"written by shapediffs 0\.0\.1, this is .*--overwrite"):
        _run(horses, store, eig_cache)
    rep = _run(horses, store, eig_cache, overwrite=True)
    assert rep.computed == NAMES
    # a folder that is not a store is never written into, even with --overwrite
    other = tmp_path / "mydata"
    other.mkdir()
    (other / "notes.txt").write_text("keep me")
    with pytest.raises(StoreError, match=r"mydata: exists and is not a shapediffs store"):
        _run(horses, other, eig_cache, overwrite=True)
    assert (other / "notes.txt").read_text() == "keep me"
    with pytest.raises(StoreError, match=r"no shapediffs store here"):
        open_store(tmp_path / "nothing.zarr")


def test_hat_option_and_fsspec_url(tmp_path, eig_cache):
    """Option 1 (hat everywhere) stores sparse matrices; an fsspec URL works like a path."""
    from shapediffs.datasets import sphere_bumps

    coll = sphere_bumps(2, subdivisions=2)
    folder = tmp_path / "sph"
    folder.mkdir()
    for m in coll.meshes:
        save_mesh(m, folder / f"{m.name}.off")
    url = "memory://shapediffs-test/hat.zarr"
    rep = compute_store(folder, url, basis="hat", workers=1, progress=False)
    assert rep.computed == coll.names
    st = open_store(url)
    ds = st.differences()
    from shapediffs.collection import compute_differences

    ref = compute_differences(coll.meshes, basis="hat")
    for i in range(len(coll)):
        np.testing.assert_allclose(ds.area[i].dense, ref.area[i].dense, atol=1e-12)
        np.testing.assert_allclose(ds.conformal[i].dense, ref.conformal[i].dense, atol=1e-9)
    assert compute_store(folder, url, basis="hat", workers=1, progress=False).computed == []


def test_group_keys_are_safe_and_unique():
    assert group_key("mesh052") == "mesh052"
    for name in ("a/b", "..", "__x", "with space", "ünï"):
        key = group_key(name)
        assert "/" not in key and not key.startswith(("_", ".")) and key != name
    assert group_key("a/b") != group_key("a_b")


def _spheres(folder, n=2):
    """``n * n`` two-bump spheres (one tessellation) as OFF files in ``folder``."""
    from shapediffs.datasets import sphere_bumps

    folder.mkdir(parents=True, exist_ok=True)
    for m in sphere_bumps(n, subdivisions=2).meshes:
        save_mesh(m, folder / f"{m.name}.off")
    return folder


def test_entries_moved_between_shapes_are_refused_by_every_read(tmp_path):
    """An entry is valid only under its own shape's name: swapped or copied folders are not
    read as the other shape (pca would print swapped coordinates)."""
    from click.testing import CliRunner

    from shapediffs.cli import main

    src = _spheres(tmp_path / "s")
    store = tmp_path / "x.zarr"
    rep = compute_store(src, store, k=8, workers=1, progress=False)
    a, b, c, d = rep.names
    st = open_store(store)
    assert all(v is None for v in st.status().values())
    keys = st.metadata["keys"]
    shapes = store / "shapes"
    shapes.joinpath(keys[b]).rename(shapes / "tmp")
    shapes.joinpath(keys[c]).rename(shapes / keys[b])
    shapes.joinpath("tmp").rename(shapes / keys[c])
    shutil.rmtree(shapes / keys[d])
    shutil.copytree(shapes / keys[a], shapes / keys[d])
    st = open_store(store)
    status = st.status()
    assert status[a] is None
    for n, other in ((b, c), (c, b), (d, a)):
        assert status[n] is not None and repr(other) in status[n] and "another shape" in status[n]
    for read in (st.mesh, st.operators, st.correspondence, st.functional_map):
        with pytest.raises(StoreError, match=f"shape {c!r}.*holds the entry of another shape \\({b!r}"):
            read(c)
    with pytest.raises(StoreError, match="3 of 4 shapes are not usable"):
        st.differences()
    r = CliRunner().invoke(main, ["pca", str(store), "--json"])
    assert r.exit_code == 1 and "another shape" in r.output and "Traceback" not in r.output
    # compute notices too, and repairs the store
    again = compute_store(src, store, k=8, workers=1, progress=False)
    assert sorted(again.computed) == sorted([b, c, d])
    assert all(v is None for v in open_store(store).status().values())


def test_base_entry_of_another_store_is_refused(tmp_path):
    src = _spheres(tmp_path / "s")
    one, two = tmp_path / "one.zarr", tmp_path / "two.zarr"
    names = compute_store(src, one, k=8, workers=1, progress=False).names
    compute_store(load_source(src, base=names[1]), two, k=8, workers=1, progress=False)
    shutil.rmtree(one / "base")
    shutil.copytree(two / "base", one / "base")
    st = open_store(one)
    with pytest.raises(StoreError, match=f"base entry is that of shape {names[1]!r}"):
        st.basis()
    assert set(st.status().values()) == {"base entry invalid"}


def test_a_symlinked_store_path_is_the_same_store_for_the_lock_and_overwrite(tmp_path):
    """Two paths to one store take one writer lock; --overwrite through a link empties its target."""
    from click.testing import CliRunner

    from shapediffs._lock import StoreLocked, store_lock
    from shapediffs.cli import main

    src = _spheres(tmp_path / "s")
    real, link = tmp_path / "real.zarr", tmp_path / "link.zarr"
    compute_store(src, real, k=8, workers=1, progress=False)
    link.symlink_to(real)
    with store_lock(str(real)):
        with pytest.raises(StoreLocked, match="being written"):
            compute_store(src, link, k=10, workers=1, progress=False)
    r = CliRunner().invoke(main, ["compute", str(src), "--store", str(link), "-k", "6", "--overwrite", "-q"])
    assert r.exit_code == 0, r.output
    assert link.is_symlink() and open_store(link).basis().size == 6 and open_store(real).basis().size == 6
