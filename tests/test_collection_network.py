"""Collections whose maps are estimated through a map network: scores in the store, the commands, refusals."""

from __future__ import annotations

import json
import re
from dataclasses import replace

import numpy as np
import pytest
from click.testing import CliRunner
from test_collection_estimate import SMALL, blob, shuffled, shuffled_collection

from shapediffs import save_mesh
from shapediffs.cli import main
from shapediffs.collection import DifferenceOptions, compute_differences
from shapediffs.collection.network import network_maps, refuse_bad_maps
from shapediffs.explorer.stores import completed_differences
from shapediffs.matching.network import NetworkOptions
from shapediffs.mesh import load_mesh
from shapediffs.parallel import compute_store
from shapediffs.sources import load_source
from shapediffs.store import StoreError, open_store

#: the network's edges matched with the small sizes (the faithful refinement: faithful=, not on the edges)
NET = NetworkOptions(neighbors=1, descriptor_size=10, k_start=20, k_final=30, samples=300, matching=SMALL)
K = 12


@pytest.fixture(scope="module")
def collection(tmp_path_factory):
    """A base ``a0``, two shuffled copies ``a1``, ``a2`` (true maps known) and a bulged shuffled copy ``a3``."""
    folder = tmp_path_factory.mktemp("network") / "coll"
    return folder, shuffled_collection(folder)


def test_store_keeps_each_maps_score(collection, tmp_path):
    folder, truth = collection
    store = tmp_path / "st"
    rep = compute_store(
        load_source(folder, maps="estimate"), store, k=K, workers=1, progress=False, network=NET, faithful=None
    )
    assert set(rep.quality) == {"a1", "a2", "a3"}
    st = open_store(store)
    for name, T in truth.items():
        assert np.mean(st.correspondence(name) == T) > 0.99
        assert rep.quality[name]["score"] > 0.9 and not rep.quality[name]["bad"]
    ds = st.differences()
    assert ds.quality == rep.quality
    r = CliRunner().invoke(main, ["explore", str(store), "--roi", "ball:0:0.3", "--like", "a1", "--json"])
    assert r.exit_code == 0 and json.loads(r.stdout)["quality"] == rep.quality, r.output
    r = CliRunner().invoke(main, ["explore", str(store), "--roi", "ball:0:0.3", "--like", "a1"])
    assert "map quality (no ground truth, 1 = best): median score" in r.stdout, r.output
    assert st.metadata["parameters"]["network"]["k_final"] == 30
    # the same run again: nothing to do, the scores read back from the store; without the network the
    # entries are stale (other key)
    again = compute_store(
        load_source(folder, maps="estimate"), store, k=K, workers=1, progress=False, network=NET, faithful=None
    )
    assert again.computed == [] and again.quality == rep.quality
    plain = compute_store(
        load_source(folder, maps="estimate"), store, k=K, workers=1, progress=False, matching=SMALL, faithful=None
    )
    assert set(plain.computed) >= {"a1", "a2", "a3"}
    # pair by pair, every estimated map is scored too: the per-map terms, no routes
    assert set(plain.quality) == {"a1", "a2", "a3"}
    assert all(q["cycle"] is None and q["routes"] == 0 for q in plain.quality.values())
    for name in truth:
        assert plain.quality[name]["score"] > 0.9 and not plain.quality[name]["bad"]
    assert open_store(store).differences().quality == plain.quality
    same = tmp_path / "same"  # one tessellation: the identity is given, nothing is scored
    same.mkdir()
    save_mesh(blob(name="a0"), same / "a0.off")
    save_mesh(blob(bump=0.3, name="b"), same / "b.off")
    given = compute_store(load_source(same), tmp_path / "given", k=K, workers=1, progress=False)
    assert set(given.computed) == {"a0", "b"} and given.quality == {}
    assert open_store(tmp_path / "given").differences().quality == {}


def test_in_memory_differences_carry_the_scores(collection):
    folder, truth = collection
    meshes = sorted(folder.glob("*.off"))
    ds = compute_differences(
        meshes, 0, correspondences="estimate", options=DifferenceOptions(k=K, network=NET, faithful=None)
    )
    assert set(ds.quality) == {"a1", "a2", "a3"}
    assert np.mean(ds.maps["a1"] == truth["a1"]) > 0.99
    assert all(0 < q["score"] <= 1 for q in ds.quality.values())


@pytest.mark.parametrize("faithful", [False, True])
def test_the_network_on_worker_processes_is_the_serial_one(collection, faithful):
    """Bases, edges, refined maps and (with ``DifferenceOptions.faithful``) the faithful refinement spread over
    two processes give the serial network bit for bit (one BLAS thread in both, as the workers have)."""
    from threadpoolctl import threadpool_limits

    from shapediffs.matching.faithful import FaithfulOptions

    folder, _ = collection
    meshes = [load_mesh(p) for p in sorted(folder.glob("*.off"))]
    opts = DifferenceOptions(k=K, network=NET, faithful=FaithfulOptions(k=64, step=4) if faithful else None)
    with threadpool_limits(1):
        serial = network_maps(meshes, 0, opts, workers=1)
    pooled = network_maps(meshes, 0, opts, workers=2)
    assert serial.maps.keys() == pooled.maps.keys()
    dense = (lambda P: P.toarray()) if faithful else np.asarray
    assert all(np.array_equal(dense(serial.maps[n]), dense(pooled.maps[n])) for n in serial.maps)
    a, b = serial.network, pooled.network
    assert a.edges == b.edges and list(a.pairwise) == list(b.pairwise)
    assert all(np.array_equal(a.pairwise[e], b.pairwise[e]) for e in a.pairwise)
    assert all(np.array_equal(a.bases[i].eigenvectors, b.bases[i].eigenvectors) for i in range(len(meshes)))
    assert np.array_equal(a.latent, b.latent)
    assert serial.quality == pooled.quality


def _judge_bad(monkeypatch, name):
    """Make the pairwise score of ``name``'s estimated map bad (the refusal's plumbing, not the score)."""
    import shapediffs.matching.quality as quality

    real = quality.map_quality

    def judged(source_basis, target_basis, T, *args, **kw):
        q = real(source_basis, target_basis, T, *args, **kw)
        return replace(q, coverage=0.0, reversed=1.0) if target_basis.mesh.name == name else q

    monkeypatch.setattr(quality, "map_quality", judged)


def test_a_bad_pairwise_map_is_refused_and_the_others_written(collection, tmp_path, monkeypatch):
    folder, _ = collection
    _judge_bad(monkeypatch, "a2")
    store = tmp_path / "st"
    with pytest.raises(
        ValueError,
        match=r"1 estimated map\(s\) judged bad .* re-estimated: a2 \(score .*; re-estimates: .*--network",
    ):
        compute_store(
            load_source(folder, maps="estimate"), store, k=K, workers=1, progress=False, matching=SMALL, faithful=None
        )
    st = open_store(store)
    for name in ("a1", "a3"):
        assert not st.entry(name)[1]["quality"]["bad"]
    with pytest.raises(StoreError):  # never written
        st.entry("a2")
    # the readers name the refused member and the remedy, not "re-run compute" (which refuses it again)
    with pytest.raises(
        StoreError, match=r"refused by `shapediffs compute`.*pair by pair\): a2 \(score 0\.\d\d\).*--network"
    ):
        st.differences()
    _, ds, skipped = completed_differences(store)  # the explorer shows the others and says why a2 is left out
    assert ds.names == ["a0", "a1", "a3"] and re.match(r"refused by .*judged bad.*\(score 0\.\d\d\)", skipped["a2"])
    with pytest.raises(ValueError, match=r"re-estimated: a2 \(score "):
        compute_differences(
            sorted(folder.glob("*.off")), 0, correspondences="estimate", k=K, matching=SMALL, faithful=None
        )
    r = CliRunner().invoke(main, ["compute", str(folder), "--store", str(tmp_path / "cli"), "-k", str(K), "--maps",
                                  "estimate", "--workers", "1", "--quiet"])  # fmt: skip
    assert r.exit_code != 0 and "a2 (score" in r.output and "Traceback" not in r.output, r.output
    r = CliRunner().invoke(main, ["pca", str(tmp_path / "cli")])
    assert r.exit_code != 0 and "refused by `shapediffs compute`" in r.output and "a2 (score" in r.output, r.output
    assert "Traceback" not in r.output and "completes the store" not in r.output, r.output


def test_bad_maps_are_refused_by_name():
    good = dict(cycle=0.01, distortion=0.1, coverage=0.9, routes=2, score=0.7, bad=False)
    refuse_bad_maps({"a": good})
    bad = dict(cycle=0.2, distortion=0.5, coverage=0.6, routes=2, score=0.05, bad=True)
    with pytest.raises(ValueError, match=r"1 estimated map\(s\) judged bad.*tr_reg_012 \(score 0.05"):
        refuse_bad_maps({"a": good, "tr_reg_012": bad}, where="coll")


@pytest.mark.slow
def test_commands_show_the_scores(collection, tmp_path):
    folder, _ = collection
    store = str(tmp_path / "cli")
    run = CliRunner()
    r = run.invoke(main, ["compute", str(folder), "--store", store, "-k", str(K), "--maps", "estimate", "--network",
                          "--workers", "1", "--quiet", "--json"])  # fmt: skip
    assert r.exit_code == 0, r.output
    assert set(json.loads(r.output)["quality"]) == {"a1", "a2", "a3"}
    r = run.invoke(main, ["pca", store])
    assert r.exit_code == 0 and "map quality (no ground truth" in r.output, r.output
    r = run.invoke(main, ["pca", store, "--json"])
    assert set(json.loads(r.output)["quality"]) == {"a1", "a2", "a3"}
    r = run.invoke(main, ["variability", store, "--json"])
    assert r.exit_code == 0 and "quality" in json.loads(r.output), r.output
    r = run.invoke(main, ["compute", str(folder), "--store", str(tmp_path / "x"), "--network"])
    assert r.exit_code != 0 and "--maps estimate" in r.output


def test_network_maps_take_the_faithful_refinement_by_default(collection):
    """By default (``DifferenceOptions.faithful``) the network's refined maps go through the faithful step:
    vertex-to-point maps that keep the right maps right, and whose area difference of the bulged member is
    closer to the true one than the plain network map's (the isometric refinement shrinks the bulge's area
    change). The edges do not: their maps are those the network's own options give on the same bases."""
    import scipy.sparse as sp

    from shapediffs.collection.network import network_maps
    from shapediffs.matching.faithful import FaithfulOptions
    from shapediffs.matching.network import build_network
    from shapediffs.mesh import load_mesh

    folder, truth = collection
    truth = dict(truth, a3=shuffled(blob(bump=0.3), 3, "a3")[1])  # one tessellation: the bulge's truth is known
    meshes = [load_mesh(p) for p in sorted(folder.glob("*.off"))]
    plain = network_maps(meshes, 0, DifferenceOptions(k=K, network=NET, faithful=None))
    assert all(isinstance(T, np.ndarray) for T in plain.maps.values()) and "faithful" not in plain.seconds
    opts = DifferenceOptions(k=K, network=NET)
    assert opts.faithful == FaithfulOptions()
    net = network_maps(meshes, 0, opts)
    assert net.seconds["faithful"] > 0
    edges = build_network(meshes, base=0, options=NET, bases=net.network.bases)
    assert edges.edges == net.network.edges
    assert all(np.array_equal(edges.pairwise[e], net.network.pairwise[e]) for e in edges.pairwise)
    for name in ("a1", "a2"):
        P = net.maps[name]
        assert sp.issparse(P) and np.allclose(np.asarray(P.sum(axis=1)).ravel(), 1.0)
        assert np.mean(np.asarray(P.argmax(axis=1)).ravel() == truth[name]) > 0.99

    def area_sv(maps):
        corr = [None] + [maps[m.name] for m in meshes[1:]]
        ds = compute_differences(meshes, 0, correspondences=corr, basis="lb", k=K, workers=1)
        return np.linalg.svd(ds.arrays("area")[3], compute_uv=False)

    true = area_sv(truth)
    err = {
        n: np.linalg.norm(area_sv(m.maps) - true) / np.linalg.norm(true - 1)
        for n, m in (("plain", plain), ("faithful", net))
    }
    assert err["faithful"] < 0.95 * err["plain"], err


def test_the_network_does_not_depend_on_the_meshes_scales():
    """Members scaled by 10 and 0.01 get the maps they get at scale 1 through the network (the reverse of
    every edge and Consistent ZoomOut work on unit-area bases), and the differences to the limit shape are
    those of scale 1 up to a change of latent basis, the area ones times each shape's area."""
    from shapediffs.limit_shape import limit_differences
    from shapediffs.matching.network import build_network
    from shapediffs.mesh import Mesh

    meshes, truth = [blob(name="a0")], {}
    for i, bump in ((1, 0.15), (2, 0.3), (3, 0.45)):
        m, truth[f"a{i}"] = shuffled(blob(bump=bump), i, f"a{i}")
        meshes.append(m)
    scales = {"a1": 10.0, "a2": 0.01}
    scaled = [Mesh(m.vertices * scales.get(m.name, 1.0), m.faces, name=m.name) for m in meshes]
    opts = DifferenceOptions(k=K, network=NET, faithful=None)
    one, other = (network_maps(ms, 0, opts).maps for ms in (meshes, scaled))
    assert np.mean(one["a1"] == truth["a1"]) > 0.99  # the smallest bulge: the true map
    for name in truth:
        assert np.mean(other[name] == one[name]) > 0.99, name
    one, other = (limit_differences(build_network(ms, options=NET)) for ms in (meshes, scaled))

    def invariants(d, ms):
        """What a common change of latent basis leaves: the spectra of the conformal differences, and those
        of ``V_i V_0^-1`` over the area ratio of the two shapes (the same at every scale)."""
        a = np.array([m.face_areas.sum() for m in ms])
        ratios = [
            np.sort(np.linalg.eigvals(V @ np.linalg.inv(d.area[0])).real) * a[0] / ai
            for V, ai in zip(d.area, a, strict=True)
        ]
        return [np.sort(np.linalg.eigvals(d.conformal).real), np.array(ratios)]

    for a, b in zip(invariants(other, scaled), invariants(one, meshes), strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-3, atol=1e-3)


def test_a_folder_of_one_mesh_gets_one_line_errors(tmp_path):
    """A map network of one shape is refused before anything is written, and the PCA of a one-shape store
    says why it cannot be done, naming the store (not a bare 'needs two differences')."""
    folder = tmp_path / "one"
    folder.mkdir()
    save_mesh(blob(name="a0"), folder / "a0.off")
    run = CliRunner()
    args = ["compute", str(folder), "-k", str(K), "--maps", "estimate", "--workers", "1", "--quiet"]
    r = run.invoke(main, [*args, "--store", str(tmp_path / "net"), "--network"])
    assert r.exit_code != 0 and "needs at least 2 shapes, this source has 1" in r.output, r.output
    assert "Traceback" not in r.output and not (tmp_path / "net").exists()
    r = run.invoke(main, [*args, "--store", str(tmp_path / "st")])
    assert r.exit_code == 0, r.output
    for command in (["pca"], ["variability", "--out", str(tmp_path / "v.png")]):
        r = run.invoke(main, [command[0], str(tmp_path / "st"), *command[1:]])
        assert r.exit_code != 0 and "st: the PCA needs at least two shapes, this collection has 1" in r.output, r.output
