"""``--network`` never turns a refused map into a used one: a member whose own pairwise map to the base is bad
keeps its network map only when that scores at least ``DOUBTFUL_SCORE``; else it is refused by name."""

from __future__ import annotations

import math
import shutil
from dataclasses import replace

import numpy as np
import pytest
from click.testing import CliRunner
from conftest import shared_data
from test_collection_estimate import shuffled_collection
from test_collection_network import NET

from shapediffs import save_mesh
from shapediffs.cli import main
from shapediffs.collection import DifferenceOptions
from shapediffs.collection.network import network_maps
from shapediffs.matching.quality import BAD_SCORE, DOUBTFUL_SCORE, SCALES, network_map_bad
from shapediffs.mesh import Mesh, load_mesh
from shapediffs.parallel import compute_store
from shapediffs.sources import load_source
from shapediffs.store import StoreError, open_store

K = 12


def test_a_bad_pairwise_map_needs_a_clearly_good_network_map():
    assert network_map_bad(BAD_SCORE - 0.01, 0.9)  # bad on its own
    assert not network_map_bad(DOUBTFUL_SCORE - 0.01, 0.9)  # doubtful, its pairwise map fine: named, used
    assert network_map_bad(DOUBTFUL_SCORE - 0.01, BAD_SCORE - 0.01)  # doubtful after a bad pairwise map
    assert not network_map_bad(DOUBTFUL_SCORE, BAD_SCORE - 0.01)  # clearly good: the rerouting worked


def _doubtful_coverage(score: float) -> float:
    """The coverage that alone gives ``score`` (the other terms perfect)."""
    return 1.0 - SCALES["coverage"] * len(SCALES) * -math.log(score)


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    path = tmp_path_factory.mktemp("refusal") / "coll"
    shuffled_collection(path)
    return path


def _judge(monkeypatch, name, *, pairwise: float, network: float | None):
    """Make ``name``'s scores what the test needs: its pairwise map to the base (scored without routes) gets
    ``pairwise``, its network map (scored against routes) ``network`` (None: as measured)."""
    import shapediffs.matching.quality as quality

    real = quality.map_quality

    def judged(source_basis, target_basis, T, routes=(), **kw):
        q = real(source_basis, target_basis, T, routes, **kw)
        if target_basis.mesh.name != name:
            return q
        score = network if routes else pairwise
        if score is None:
            return q
        return replace(q, distortion=0.0, stretch=1.0, reversed=0.0, coverage=_doubtful_coverage(score))

    monkeypatch.setattr(quality, "map_quality", judged)


def test_a_doubtful_network_map_after_a_bad_pairwise_map_is_refused_by_name(folder, tmp_path, monkeypatch):
    _judge(monkeypatch, "a3", pairwise=0.05, network=0.40)
    meshes = [load_mesh(p) for p in sorted(folder.glob("*.off"))]
    q = network_maps(meshes, 0, DifferenceOptions(k=K, network=NET, faithful=None)).quality
    assert q["a3"]["score"] == pytest.approx(0.40, abs=1e-4) and q["a3"]["pairwise"] == pytest.approx(0.05, abs=1e-4)
    assert q["a3"]["bad"] and not q["a1"]["bad"] and not q["a2"]["bad"]
    store = tmp_path / "st"
    with pytest.raises(
        ValueError, match=r"even through the map network: a3 \(score 0\.40: .*its pairwise map to the base scored 0\.05"
    ):
        compute_store(
            load_source(folder, maps="estimate"), store, k=K, workers=1, progress=False, network=NET, faithful=None
        )
    st = open_store(store)
    assert st.refused == {"a3": {"score": pytest.approx(0.4, abs=1e-4), "network": True}}
    with pytest.raises(StoreError):  # never written
        st.entry("a3")
    with pytest.raises(StoreError, match=r"refused by `shapediffs compute`.*a3"):
        st.differences()


def test_a_clearly_good_network_map_after_a_bad_pairwise_map_is_used(folder, tmp_path, monkeypatch):
    _judge(monkeypatch, "a3", pairwise=0.05, network=None)
    rep = compute_store(
        load_source(folder, maps="estimate"), tmp_path / "st", k=K, workers=1, progress=False, network=NET,
        faithful=None,
    )  # fmt: skip
    q = rep.quality["a3"]
    assert q["pairwise"] == pytest.approx(0.05, abs=1e-4) and q["score"] >= DOUBTFUL_SCORE and not q["bad"]
    assert "a3" in rep.computed


def _arm_cut(mesh, name):
    """``mesh`` without the vertices at ``x >= 0.47`` (a FAUST person's arm on that side) and their faces."""
    keep = mesh.vertices[:, 0] < 0.47
    faces = mesh.faces[keep[mesh.faces].all(axis=1)]
    used = np.unique(faces)
    index = np.full(mesh.n_vertices, -1)
    index[used] = np.arange(used.size)
    return Mesh(mesh.vertices[used], index[faces], name=name)


@pytest.mark.slow
@pytest.mark.parametrize("odd", ["bunny", "cut"])
def test_a_member_that_cannot_be_matched_is_named_through_the_network(odd, tmp_path):
    """Four FAUST people and one member that cannot be matched to them: the Stanford bunny (a different object,
    its network map bad) or a fifth person with an arm cut off (its pairwise map to the base bad, its network
    map only doubtful). ``compute --network`` refuses it by name, writes none of the
    refused, and the store's readers name it."""
    faust = shared_data("FAUST_r5k_BCICP")
    folder = tmp_path / "coll"
    folder.mkdir()
    for i in ("000", "010", "020", "030"):
        shutil.copy(faust / f"tr_reg_{i}.off", folder)
    if odd == "bunny":
        shutil.copy(shared_data("stanford_bunny") / "bunny_small_libigl-tests-data.off", folder / "bunny.off")
    else:
        save_mesh(_arm_cut(load_mesh(faust / "tr_reg_040.off"), "cut"), folder / "cut.off")
    store = tmp_path / "st"
    args = ["compute", str(folder), "--base", "tr_reg_000", "--maps", "estimate", "--network", "-k", "20"]
    r = CliRunner().invoke(main, [*args, "--store", str(store), "--workers", "1", "--quiet"])
    assert r.exit_code != 0 and "Traceback" not in r.output, r.output
    assert f"judged bad without ground truth, even through the map network: {odd} (score" in r.output, r.output
    st = open_store(store)
    assert set(st.refused) == {odd} and st.refused[odd]["network"]
    with pytest.raises(StoreError):
        st.entry(odd)
