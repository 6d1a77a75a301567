"""``compute --base limit``: the differences to a map network's limit shape in a store (``parallel.limit``):
independent of the order of the files, resumable, read by ``pca`` / ``variability`` / the explorer."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest
from click.testing import CliRunner
from test_collection_estimate import blob, shuffled
from test_limit_shape import BUMPS, NET

from shapediffs import save_mesh
from shapediffs.analysis.shape_space import DifferencePCA
from shapediffs.cli import main
from shapediffs.matching.quality import BAD_SCORE
from shapediffs.mesh import Mesh
from shapediffs.parallel import compute_store
from shapediffs.sources import load_source
from shapediffs.store import StoreError, open_store

ORDER = [3, 0, 5, 1, 4, 2]


def _manifest(folder, order, name):
    path = folder / name
    shapes = ", ".join(f'"b{i}.off"' for i in order)
    path.write_text(f'correspondence = "estimate"\nshapes = [{shapes}]\n')
    return path


def _compute(source, store, log=None):
    return compute_store(str(source), str(store), base="limit", network=NET, progress=False, log=log)


@pytest.fixture(scope="module")
def limit_stores(tmp_path_factory):
    """Six bulged blobs (vertices shuffled: maps unknown), computed into two limit stores from two manifests
    listing the files in two orders."""
    tmp = tmp_path_factory.mktemp("limit")
    folder = tmp / "coll"
    folder.mkdir()
    perms = {}
    for t, b in enumerate(BUMPS):
        mesh, perms[f"b{t}"] = shuffled(blob(bump=b, name=f"b{t}"), t, f"b{t}")
        save_mesh(mesh, folder / f"b{t}.off")
    a = _manifest(folder, range(len(BUMPS)), "a.toml")
    b = _manifest(folder, ORDER, "b.toml")
    ra, rb = _compute(a, tmp / "a.zarr"), _compute(b, tmp / "b.zarr")
    return {
        "tmp": tmp,
        "folder": folder,
        "manifests": (a, b),
        "stores": (tmp / "a.zarr", tmp / "b.zarr"),
        "reports": (ra, rb),
        "perms": perms,
    }


@pytest.mark.parametrize("kind", ["area", "conformal"])
def test_limit_store_pca_does_not_depend_on_the_order_of_the_files(limit_stores, kind):
    sa, sb = (open_store(s).differences() for s in limit_stores["stores"])
    assert sb.names == [f"b{i}" for i in ORDER]
    ca = DifferencePCA(n_components=3).fit(sa.arrays(kind)).coords_
    cb = DifferencePCA(n_components=3).fit(sb.arrays(kind)).coords_
    cb = cb[[sb.names.index(n) for n in sa.names]]
    sign = np.sign((ca * cb).sum(0))
    assert np.allclose(ca, cb * sign, atol=1e-6 * np.abs(ca).max())
    # one variation in the collection, the bump: the first component orders the shapes by it
    assert abs(np.corrcoef(ca[:, 0], BUMPS)[0, 1]) > 0.9
    # both are drawn on the same member, the one nearest the limit shape
    assert sa.base == sb.base
    dist = [np.linalg.norm(V - np.eye(V.shape[0])) for V in sa.arrays("area")]
    assert sa.base in [sa.names[i] for i in np.argsort(dist)[:2]]


def test_limit_store_holds_the_limit_identities_and_every_score(limit_stores):
    ra, _ = limit_stores["reports"]
    st = open_store(limit_stores["stores"][0])
    ds = st.differences()
    area = ds.arrays("area")
    m = area.shape[1]
    assert np.allclose(area.mean(0), np.eye(m), atol=1e-8)  # sum_i Y_i^T Y_i = n I
    # the base basis has the limit's inner products: area I, conformal diag(lambda_L)
    assert ds.basis.size == m and np.all(np.diff(ds.basis.eigenvalues) >= -1e-12)
    assert ra.base == "limit" and ra.display == ds.base
    # every member but the display one has the score of its consistent map to the display member
    assert set(ds.quality) == set(ds.names) - {ds.base} and set(ra.quality) == set(ds.quality)
    # the maps are right, and scored so: none judged bad, all above the bad threshold
    assert all(BAD_SCORE < q["score"] <= 1 and not q["bad"] for q in ds.quality.values()), ds.quality
    perms = limit_stores["perms"]
    inv = np.argsort(perms[ds.base])  # vertex of the original blob -> vertex of the display member
    for n in ds.quality:  # the stored map S_n -> S_display against the true one (the same blob shuffled)
        assert np.mean(st.correspondence(n) == inv[perms[n]]) > 0.9, n
    # the functional map from the limit to a member is its Y_i: Y_i^T Y_i is its area difference
    F = st.functional_map("b4").matrix
    assert F.shape[1] == m and np.allclose(F.T @ F, area[ds.names.index("b4")], atol=1e-10)
    # the display member's map to itself is the identity
    assert np.array_equal(st.correspondence(ds.base), np.arange(st.mesh(ds.base).n_vertices))


def test_a_resumed_limit_store_equals_the_one_shot_run(limit_stores):
    tmp = limit_stores["tmp"]
    whole, part = limit_stores["stores"][0], tmp / "part.zarr"
    shutil.copytree(whole, part)
    # a run killed while matching: no latent basis, no base nor member entries, two edges missing
    for g in ("network/latent", "base", "shapes/b1", "shapes/b4"):
        shutil.rmtree(part / g)
    edges = sorted(p for p in (part / "network" / "edges").iterdir() if p.is_dir())
    for e in edges[:2]:
        shutil.rmtree(e)
    said = []
    r = _compute(limit_stores["manifests"][0], part, log=said.append)
    assert any(f"{len(edges) - 2} read from the store, 2 matched" in s for s in said), said
    assert any("6 read from the store" in s for s in said), said  # the bases were not solved again
    a, b = open_store(whole).differences(), open_store(part).differences()
    for kind in ("area", "conformal"):
        assert np.allclose(a.arrays(kind), b.arrays(kind), atol=1e-10)
    assert a.quality == b.quality
    # the latent basis kept: members written again from it, nothing of the network recomputed
    shutil.rmtree(part / "shapes" / "b2")
    said.clear()
    r = _compute(limit_stores["manifests"][0], part, log=said.append)
    assert r.computed == ["b2"] and "latent basis read from the store" in " ".join(said)
    assert np.allclose(open_store(part).differences().arrays("area"), a.arrays("area"), atol=1e-12)


def test_limit_store_is_refused_by_a_run_with_a_base(limit_stores):
    src = load_source(limit_stores["folder"], maps="estimate")
    with pytest.raises(StoreError, match="base 'limit'"):
        compute_store(src, str(limit_stores["stores"][0]), progress=False)


def test_a_store_with_a_base_is_refused_by_a_limit_run(tmp_path):
    folder = tmp_path / "one"
    folder.mkdir()
    for t, b in enumerate(BUMPS[:3]):
        save_mesh(blob(subdivisions=2, bump=b, name=f"c{t}"), folder / f"c{t}.off")
    store = str(tmp_path / "s.zarr")
    compute_store(str(folder), store, basis="lb-hat", k=8, workers=1, progress=False)
    with pytest.raises(StoreError, match="base 'c0', asked the limit shape"):
        compute_store(load_source(folder, maps="estimate"), store, base="limit", network=NET)


def test_bad_input_for_base_limit(tmp_path, limit_stores):
    folder = limit_stores["folder"]
    r = CliRunner().invoke(main, ["compute", str(folder), "--store", str(tmp_path / "s.zarr"), "--base", "limit"])
    assert r.exit_code != 0 and "add --maps estimate" in r.output and "Traceback" not in r.output
    two = tmp_path / "two"
    two.mkdir()
    for n in ("b0", "b1"):
        shutil.copy(folder / f"{n}.off", two)
    args = ["compute", str(two), "--store", str(tmp_path / "t.zarr"), "--maps", "estimate", "--base", "limit"]
    r = CliRunner().invoke(main, args)
    assert r.exit_code != 0 and "at least 3 shapes" in r.output and len(r.output.strip().splitlines()) == 1
    args[1] = str(folder)
    r = CliRunner().invoke(main, [*args, "--basis", "lb-hat"])
    assert r.exit_code != 0 and "--basis lb-hat does not apply" in r.output
    assert not (tmp_path / "t.zarr").exists()  # refused before anything is written
    with pytest.raises(ValueError, match="base must be None"):
        compute_store(str(folder), str(tmp_path / "u.zarr"), base="b0")


def test_pca_variability_and_explorer_on_a_limit_store(limit_stores, tmp_path):
    from shapediffs.explorer.server import ExplorerApp
    from shapediffs.explorer.state import Explorer

    store = str(limit_stores["stores"][0])
    r = CliRunner().invoke(main, ["pca", store, "--json"])
    assert r.exit_code == 0, r.output
    s = json.loads(r.stdout)
    assert "limit shape" in s["basis_note"] and set(s["quality"]) == set(s["names"]) - {s["base"]}
    r = CliRunner().invoke(main, ["pca", store, "--kind", "conformal"])
    assert r.exit_code == 0 and "map quality (no ground truth" in r.output and "limit shape" in r.output
    out = tmp_path / "var.png"
    r = CliRunner().invoke(main, ["variability", store, "--out", str(out), "--json"])
    assert r.exit_code == 0, r.output
    v = json.loads(r.stdout)
    assert out.stat().st_size > 0 and v["n_vertices"] == open_store(store).mesh(v["base"]).n_vertices
    r = CliRunner().invoke(main, ["variability", store, "--out", str(out)])
    assert r.exit_code == 0 and "map quality (no ground truth" in r.output
    app = ExplorerApp(Explorer(store))
    meta = app.get("/api/meta", {})
    assert meta["limit"] is True and meta["base"] == v["base"] and set(meta["quality"]) == set(s["quality"])
    assert len(app.get("/api/pca", {"kind": ["area"]})["coords"]) == len(BUMPS)
    assert len(app.get("/api/member", {"name": ["b5"]})["vertices"]) > 0


def _odd_collection(folder):
    """Five bulged blobs and the first blob stretched 3x along x and squashed to half along z, all shuffled.
    The stretched one is far from isometric to the others, as the network's maps assume: its true map to
    them (vertex to vertex of the same blob) is a bijection, its estimated ones leave most of them uncovered."""
    folder.mkdir()
    for t, b in enumerate(BUMPS[:5]):
        save_mesh(shuffled(blob(bump=b, name=f"b{t}"), t, f"b{t}")[0], folder / f"b{t}.off")
    m = blob(bump=BUMPS[0], name="stretched")
    m = Mesh(m.vertices * np.array([3.0, 1.0, 0.5]), m.faces, name="stretched")
    save_mesh(shuffled(m, 9, "stretched")[0], folder / "stretched.off")
    return folder


def test_a_limit_store_whose_member_map_is_bad_is_refused_naming_it(tmp_path):
    folder = _odd_collection(tmp_path / "m")
    store = tmp_path / "m.zarr"
    with pytest.raises(ValueError, match=r"1 estimated map\(s\) judged bad .*: stretched \(score 0\.\d\d") as e:
        _compute(folder, store)
    assert "leave these members out" in str(e.value) and "\n" not in str(e.value)
    assert not (store / "shapes").exists() and not (store / "base").exists()  # no member written
    with pytest.raises(ValueError, match=r": stretched \(score"):  # the same run again: refused from the store
        _compute(folder, store)


@pytest.mark.slow
def test_compute_base_limit_command_refuses_a_bad_member_map(tmp_path):
    """The command with its default network: exit code 1 and one line naming the member."""
    folder = _odd_collection(tmp_path / "m")
    args = ["compute", str(folder), "--store", str(tmp_path / "m.zarr"), "--maps", "estimate", "--base", "limit"]
    r = CliRunner().invoke(main, [*args, "--quiet"])
    assert r.exit_code != 0 and "Traceback" not in r.output, r.output
    assert len(r.output.strip().splitlines()) == 1 and "stretched (score" in r.output


@pytest.mark.slow
def test_compute_base_limit_command(limit_stores, tmp_path):
    """The command with its default network, then re-run: everything read back."""
    folder = tmp_path / "c"
    folder.mkdir()
    for n in ("b0", "b2", "b5"):
        shutil.copy(limit_stores["folder"] / f"{n}.off", folder)
    args = ["compute", str(folder), "--store", str(tmp_path / "c.zarr"), "--maps", "estimate", "--base", "limit"]
    r = CliRunner().invoke(main, [*args, "--json"])
    assert r.exit_code == 0, r.output
    rep = json.loads(r.stdout)
    assert rep["base"] == "limit" and rep["display"] in {"b0", "b2", "b5"} and len(rep["computed"]) == 3
    r = CliRunner().invoke(main, args)
    assert r.exit_code == 0 and "reused 3" in r.output and "map quality" in r.output


@pytest.mark.slow
def test_the_scores_of_a_faust_limit_store_follow_the_true_errors(tmp_path):
    """FAUST persons 0-2 (the quality benchmark's ``faust_test``) into a limit store with the default network:
    the stored maps to the display member, scored without ground truth, against their mean geodesic error x100
    on 500 ``.vts`` template points. No map of error <= 5 is judged bad (the store is written), every map of
    error > 5 is at least named (below the doubtful score), and the score tells the maps of error < 2 from
    those of error > 5 (ROC AUC >= 0.9)."""
    from conftest import shared_data
    from sklearn.metrics import roc_auc_score

    from shapediffs.correspondence import read_vts
    from shapediffs.matching import evaluate_vts
    from shapediffs.matching.quality import DOUBTFUL_SCORE

    folder = shared_data("FAUST_r5k_BCICP")
    stems = ["tr_reg_000", "tr_reg_001", "tr_reg_002", "tr_reg_010", "tr_reg_011", "tr_reg_020", "tr_reg_021"]
    manifest = tmp_path / "faust.toml"
    shapes = ", ".join(f'"{folder / s}.off"' for s in stems)
    manifest.write_text(f'correspondence = "estimate"\nshapes = [{shapes}]\n')
    compute_store(str(manifest), str(tmp_path / "f.zarr"), base="limit", progress=False)
    st = open_store(tmp_path / "f.zarr")
    ds = st.differences()
    vts = {s: read_vts(folder / "corres" / f"{s}.vts") for s in stems}
    points = np.random.default_rng(0).choice(len(vts[ds.base]), 500, replace=False)
    base = st.mesh(ds.base)
    errors = {
        n: 100 * evaluate_vts(base, st.correspondence(n), vts[ds.base][points], vts[n][points]).errors.mean()
        for n in ds.quality
    }
    assert not any(q["bad"] for q in ds.quality.values())
    assert all(ds.quality[n]["score"] < DOUBTFUL_SCORE for n, e in errors.items() if e > 5)
    kept = [n for n, e in errors.items() if e < 2 or e > 5]
    labels = [errors[n] < 2 for n in kept]
    assert 0 < sum(labels) < len(labels), errors
    assert roc_auc_score(labels, [ds.quality[n]["score"] for n in kept]) >= 0.9
