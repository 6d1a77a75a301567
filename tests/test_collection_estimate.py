"""Collections whose maps are estimated: correspondence kind ``estimate`` and ``--maps estimate``.

The collection is generated: an asymmetric blob, copies of it with their vertices shuffled
(whose true map is the shuffle, so the estimated maps and the differences can be checked
exactly) and a deformed, shuffled copy (checked against ``match`` run directly with the same
bases). Stores resume, are invalidated by other matching options, and serial equals two workers.
"""

from __future__ import annotations

import dataclasses
import json
import textwrap

import numpy as np
import pytest
from click.testing import CliRunner

from shapediffs import Mesh, save_mesh
from shapediffs.bases import lb_basis
from shapediffs.cli import main
from shapediffs.collection import DifferenceOptions, Estimate, compute_differences
from shapediffs.datasets import icosphere
from shapediffs.matching.fit import FitOptions
from shapediffs.matching.pipeline import MatchOptions, match
from shapediffs.operators import laplacian_operators
from shapediffs.parallel import compute_store
from shapediffs.sources import SourceError, load_source
from shapediffs.store import open_store

K = 12
#: small matching sizes for these 642-vertex meshes (the defaults need 128 eigenpairs per shape)
SMALL = MatchOptions(fit=FitOptions(k_source=20, k_target=20), descriptor_k=40, k_discrete=30, k_final=40)


def blob(subdivisions=3, bump=0.0, name="blob"):
    """An icosphere displaced along its normals into a shape with no symmetry; ``bump``
    adds a smooth local bulge (a non-isometric deformation)."""
    v, f = icosphere(subdivisions)
    x, y, z = v.T
    r = (
        1
        + 0.25 * np.sin(2 * x + 0.5) * np.cos(1.5 * y - 0.3)
        + 0.15 * np.sin(3 * z + 1.1 * x)
        + bump * np.exp(-8 * ((x - 0.6) ** 2 + (y - 0.5) ** 2 + (z - 0.6) ** 2))
    )
    return Mesh(v * r[:, None] * np.array([1.3, 1.0, 0.8]), f, name=name)


def shuffled(mesh, seed, name):
    """``mesh`` with its vertices permuted (faces reindexed) and the true map ``T: copy -> mesh``."""
    perm = np.random.default_rng(seed).permutation(mesh.n_vertices)
    inv = np.empty_like(perm)
    inv[perm] = np.arange(perm.size)
    return Mesh(mesh.vertices[perm], inv[mesh.faces], name=name), perm


def shuffled_collection(folder, bulged: bool = True) -> dict:
    """Write into the new ``folder`` a base ``a0``, two shuffled copies ``a1``, ``a2`` and, with ``bulged``,
    a shuffled bulged copy ``a3``; returns the true maps of ``a1``, ``a2`` (``T: copy -> a0``)."""
    folder.mkdir()
    base = blob(name="a0")
    save_mesh(base, folder / "a0.off")
    truth = {}
    for i in (1, 2):
        m, T = shuffled(base, i, f"a{i}")
        save_mesh(m, folder / f"a{i}.off")
        truth[f"a{i}"] = T
    if bulged:
        save_mesh(shuffled(blob(bump=0.3), 3, "a3")[0], folder / "a3.off")
    return truth


@pytest.fixture(scope="module")
def collection(tmp_path_factory):
    """A folder ``coll`` (:func:`shuffled_collection`) and the true maps of the copies (``a0``: the identity)."""
    folder = tmp_path_factory.mktemp("estimate") / "coll"
    truth = shuffled_collection(folder)
    truth["a0"] = np.arange(blob().n_vertices)
    return folder, truth


def _store(collection, tmp_path, name="st", **kw):
    folder, _ = collection
    store = tmp_path / name
    kw.setdefault("matching", SMALL)
    kw.setdefault("faithful", None)  # the spectral maps, exact on shuffled copies (the default: tests below)
    rep = compute_store(
        load_source(folder, maps="estimate"), store, k=K, workers=kw.pop("workers", 1), progress=False, **kw
    )
    return store, rep


def test_store_maps_are_exact_on_shuffled_copies_and_resume(collection, tmp_path):
    folder, truth = collection
    store, rep = _store(collection, tmp_path)
    assert rep.computed == ["a0", "a1", "a2", "a3"]
    st = open_store(store)
    assert st.metadata["correspondence"] == "estimate"
    for n in ("a0", "a1", "a2"):
        np.testing.assert_array_equal(st.correspondence(n), truth[n])
    # the differences equal those of the true maps
    src = load_source(folder)
    meshes = [src.mesh(n) for n in src.names]
    ref = compute_differences(meshes[:3], correspondences=[truth[n] for n in ("a0", "a1", "a2")], k=K)
    ds = st.differences()
    assert ds.basis.size == K
    for i in range(3):
        np.testing.assert_allclose(ds.area[i].dense, ref.area[i].dense, atol=1e-8)
        np.testing.assert_allclose(ds.conformal[i].dense, ref.conformal[i].dense, atol=1e-8)
    # resumable: a second run computes nothing
    again = compute_store(
        load_source(folder, maps="estimate"), store, k=K, workers=1, progress=False, matching=SMALL, faithful=None
    )
    assert again.computed == [] and again.base_computed is False


@pytest.mark.slow
def test_store_maps_equal_match_run_directly(collection, tmp_path):
    """What the store keeps is ``match(base, member)`` with the bases the pipeline solved."""
    folder, _ = collection
    store, _ = _store(collection, tmp_path)
    st = open_store(store)
    src = load_source(folder)
    base, member = src.mesh("a0"), src.mesh("a3")
    ks, kt = SMALL.basis_sizes()
    o = DifferenceOptions()
    B = lb_basis(base, max(K, ks), operators=laplacian_operators(base, laplacian=o.laplacian, mass=o.mass))
    L = lb_basis(member, kt, operators=laplacian_operators(member, laplacian=o.laplacian, mass=o.mass))
    direct = match(base, member, options=SMALL, source_basis=B, target_basis=L)
    np.testing.assert_array_equal(st.correspondence("a3"), direct.p2p)
    # and the in-memory pipeline gives the same maps
    mem = compute_differences(
        [src.mesh(n) for n in src.names], correspondences="estimate", k=K, matching=SMALL, faithful=None
    )
    for n in src.names:
        np.testing.assert_array_equal(mem.maps[n], st.correspondence(n))
    np.testing.assert_allclose(mem.arrays("area"), st.differences().arrays("area"), atol=1e-12)


@pytest.mark.slow
def test_other_matching_options_invalidate_members(collection, tmp_path):
    store, _ = _store(collection, tmp_path)
    changed = _changed_options(SMALL)
    rep = compute_store(
        load_source(collection[0], maps="estimate"),
        store,
        k=K,
        workers=1,
        progress=False,
        matching=changed,
        faithful=None,
    )
    assert set(rep.computed) >= {"a1", "a2", "a3"}
    assert open_store(store).parameters["matching"] == json.loads(json.dumps(dataclasses.asdict(changed)))


def _changed_options(opts):
    """The same matching options with one numeric size changed (a new key for every member)."""
    for f in dataclasses.fields(opts):
        v = getattr(opts, f.name)
        if isinstance(v, int) and not isinstance(v, bool) and v > 4:
            return dataclasses.replace(opts, **{f.name: v - 2})
    pytest.skip("MatchOptions has no integer size to change")


@pytest.mark.slow
def test_serial_equals_two_workers(collection, tmp_path):
    s1, _ = _store(collection, tmp_path, "serial", workers=1)
    s2, rep = _store(collection, tmp_path, "two", workers=2)
    assert rep.computed == ["a0", "a1", "a2", "a3"]
    a, b = open_store(s1), open_store(s2)
    for n in a.names:
        np.testing.assert_array_equal(a.correspondence(n), b.correspondence(n))
    np.testing.assert_array_equal(a.differences().arrays("conformal"), b.differences().arrays("conformal"))


@pytest.mark.slow
def test_dask_cluster_equals_serial(collection, tmp_path):
    """The maps are estimated in the Dask workers too (options and Source shipped to them)."""
    import os

    from distributed import Client, LocalCluster

    s1, _ = _store(collection, tmp_path, "serial", workers=1)
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        s2, rep = _store(collection, tmp_path, "dask", scheduler=cluster.scheduler_address)
        with Client(cluster) as client:
            worker_pids = set(client.run(os.getpid).values())
    assert set(rep.processes) <= worker_pids and os.getpid() not in worker_pids
    a, b = open_store(s1), open_store(s2)
    for n in a.names:
        np.testing.assert_array_equal(a.correspondence(n), b.correspondence(n))
    np.testing.assert_array_equal(a.differences().arrays("area"), b.differences().arrays("area"))


@pytest.mark.slow
def test_option_lb_and_hat_with_estimated_maps(collection, tmp_path):
    folder, truth = collection
    for basis in ("lb", "hat"):
        store, _ = _store(collection, tmp_path, f"st-{basis}", basis=basis)
        st = open_store(store)
        np.testing.assert_array_equal(st.correspondence("a2"), truth["a2"])
        assert st.functional_map("a2").matrix.shape[1] == (K if basis == "lb" else st.basis().size)


# ---------------------------------------------------------------------------
# manifests: kind estimate, landmarks
# ---------------------------------------------------------------------------


def _manifest(root, text):
    p = root / "coll.toml"
    p.write_text(textwrap.dedent(text))
    return p


def test_manifest_estimate_with_landmarks(collection, tmp_path):
    folder, truth = collection
    lm = tmp_path / "lm"
    lm.mkdir()
    base_lm = np.array([5, 77, 300, 410, 600])
    (lm / "a0.txt").write_text("\n".join(map(str, base_lm)) + "\n")
    for n in ("a1", "a2"):
        inv = np.argsort(truth[n])  # the vertex of n at each base vertex
        (lm / f"{n}.txt").write_text("\n".join(map(str, inv[base_lm])) + "\n")
    p = _manifest(
        tmp_path,
        f"""
        correspondence = "estimate"
        landmarks = "lm/{{name}}.txt"
        shapes = ["{folder}/a0.off", "{folder}/a1.off", "{folder}/a2.off"]
    """,
    )
    src = load_source(p)
    assert src.correspondence_kind == "estimate"
    e = src.correspondence("a1")
    assert isinstance(e, Estimate)
    np.testing.assert_array_equal(e.landmarks[:, 0], base_lm)
    np.testing.assert_array_equal(truth["a1"][e.landmarks[:, 1]], e.landmarks[:, 0])  # true pairs
    rep = compute_store(src, tmp_path / "st", k=K, workers=1, progress=False, matching=SMALL, faithful=None)
    assert rep.computed == ["a0", "a1", "a2"]
    st = open_store(tmp_path / "st")
    for n in ("a1", "a2"):
        np.testing.assert_array_equal(st.correspondence(n), truth[n])
    # an edited landmark file recomputes that member only
    with open(lm / "a2.txt", "a") as fh:
        fh.write("# checked by hand\n")
    rep = compute_store(load_source(p), tmp_path / "st", k=K, workers=1, progress=False, matching=SMALL, faithful=None)
    assert rep.computed == ["a2"] and rep.reused == ["a0", "a1"]
    # a landmark file of another length is an error naming it
    (lm / "a1.txt").write_text("1\n2\n3\n4\n")
    with pytest.raises(SourceError, match="a1.txt.*4 lines, expected 5"):
        compute_store(load_source(p), tmp_path / "st", k=K, workers=1, progress=False, matching=SMALL, faithful=None)


@pytest.mark.parametrize(
    "files, message",
    [
        ({"a0": "5\n7\n", "a1": "5\n5\n"}, r"a1.txt: landmark file of 'a1': line 2 repeats vertex 5"),
        ({"a0": "5\n7\n", "a1": "5\n99999\n"}, r"a1.txt: landmark file of 'a1': line 2 is 99999, outside"),
        ({"a0": "5\n7\n", "a1": "5\nx\n"}, r"a1.txt: landmark file of 'a1': line 2 is 'x'"),
    ],
)
def test_bad_landmark_files_name_the_file(collection, tmp_path, files, message):
    folder, _ = collection
    lm = tmp_path / "lm"
    lm.mkdir()
    for n, text in files.items():
        (lm / f"{n}.txt").write_text(text)
    p = _manifest(
        tmp_path,
        f"""
        correspondence = "estimate"
        landmarks = "lm/{{name}}.txt"
        shapes = ["{folder}/a0.off", "{folder}/a1.off"]
    """,
    )
    with pytest.raises(SourceError, match=message):
        load_source(p).correspondence("a1")


def test_manifest_errors(collection, tmp_path):
    folder, _ = collection
    (tmp_path / "a1.txt").write_text("3\n")
    p = _manifest(
        tmp_path,
        f"""
        correspondence = "estimate"
        shapes = ["{folder}/a0.off", {{ file = "{folder}/a1.off", landmarks = "a1.txt" }}]
    """,
    )
    with pytest.raises(SourceError, match="the base 'a0' has none"):
        load_source(p)
    p = _manifest(
        tmp_path,
        f"""
        shapes = ["{folder}/a0.off", {{ file = "{folder}/a1.off", landmarks = "a1.txt" }}]
    """,
    )
    with pytest.raises(SourceError, match="landmarks are used when maps are estimated"):
        load_source(p)
    with pytest.raises(SourceError, match="maps='guess' is unknown"):
        load_source(folder, maps="guess")


# ---------------------------------------------------------------------------
# the command line
# ---------------------------------------------------------------------------


@pytest.mark.slow
def test_cli_compute_maps_estimate_resumes(collection, tmp_path):
    folder, truth = collection
    store = tmp_path / "cli-store"
    args = [
        "compute",
        str(folder),
        "--store",
        str(store),
        "--maps",
        "estimate",
        "-k",
        str(K),
        "--workers",
        "1",
        "--quiet",
        "--json",
    ]
    r = CliRunner().invoke(main, args)
    assert r.exit_code == 0, r.output
    import json

    assert json.loads(r.stdout)["computed"] == ["a0", "a1", "a2", "a3"]
    P = open_store(store).correspondence("a1")  # the default: the faithful refinement's vertex-to-point map
    assert P.shape == (truth["a1"].size, truth["a1"].size)
    assert np.mean(np.asarray(P.argmax(axis=1)).ravel() == truth["a1"]) > 0.99
    r = CliRunner().invoke(main, args)
    assert r.exit_code == 0 and json.loads(r.stdout)["computed"] == []
    # a store's maps are fixed: --maps estimate applies to sources only
    explore = ["explore", "--roi", "ball:10:0.6@a1", "--like", "a2", "--json"]
    r = CliRunner().invoke(main, [*explore, str(store), "--maps", "estimate"])
    assert r.exit_code != 0 and "applies to a source" in r.output and "Traceback" not in r.output


@pytest.mark.slow
def test_cli_explore_source_with_estimated_maps(collection):
    """A source given to explore with --maps estimate: an ROI on a member travels by the estimated map."""
    import json

    folder, truth = collection
    v2 = int(np.argsort(truth["a2"])[truth["a1"][10]])  # the vertex of a2 at vertex 10 of a1 (both copies of a0)
    out = []
    for roi in ("ball:10:0.6@a1", f"ball:{v2}:0.6@a2"):
        r = CliRunner().invoke(
            main, ["explore", str(folder), "--maps", "estimate", "-k", str(K), "--roi", roi, "--like", "a3", "--json"]
        )
        assert r.exit_code == 0, r.output
        out.append(json.loads(r.stdout))  # progress goes to stderr
    assert out[0]["rois"][0]["n_base_vertices"] == out[1]["rois"][0]["n_base_vertices"] > 0
    d = [[e["distance"] for e in o["similar"]["ranking"]] for o in out]
    np.testing.assert_allclose(d[0], d[1], rtol=1e-9)
    assert d[0][1] > 0  # the bulged a3 differs from the copies along the ROI


# ---------------------------------------------------------------------------
# beyond pairwise: maps routed through neighbours
# ---------------------------------------------------------------------------


def test_route_tree_follows_the_shape_space():
    from shapediffs.routes import route_tree

    eye = np.eye(3)
    steps = [0.0, 1.0, 2.1, 1.2]  # on a line: the tree is 0 - 1 - 3 - 2
    area = np.stack([eye + s * np.diag([1.0, 0, 0]) for s in steps])
    conf = np.stack([eye] * 4)
    np.testing.assert_array_equal(route_tree(area, conf), [-1, 0, 3, 1])


@pytest.mark.slow
def test_route_maps_through_a_neighbour():
    """base -> a1 (small bulge) -> a2 (large bulge): a2 is routed through a1 and matched as well."""
    from shapediffs.routes import route_maps

    base = blob(name="b0")
    a1, t1 = shuffled(blob(bump=0.15), 4, "b1")
    a2, t2 = shuffled(blob(bump=0.4), 5, "b2")
    meshes = [base, a1, a2]
    ds = compute_differences(meshes, correspondences="estimate", basis="lb-hat", k=K, matching=SMALL, faithful=None)
    maps, parent = route_maps(meshes, ds.maps, ds.arrays("area"), ds.arrays("conformal"), options=SMALL)
    np.testing.assert_array_equal(parent, [-1, 0, 1])
    np.testing.assert_array_equal(maps["b1"], ds.maps["b1"])  # a child of the base keeps its pairwise map
    # the bulge is not an isometry: errors (Euclidean, on the base, / sqrt(area)) rather than exact matches
    X, scale = base.vertices, np.sqrt(base.area)
    routed = np.linalg.norm(X[maps["b2"]] - X[t2], axis=1).mean() / scale
    direct = np.linalg.norm(X[ds.maps["b2"]] - X[t2], axis=1).mean() / scale
    assert routed < 0.06 and routed <= direct
