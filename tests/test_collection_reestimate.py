"""A member's pairwise map judged bad is estimated again before it is refused (collection.reestimate)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from test_collection_estimate import SMALL, shuffled_collection

from shapediffs.collection import compute_differences
from shapediffs.collection.reestimate import QUALITY_ATTEMPT, QUALITY_ATTEMPTS, REESTIMATES, applies, estimate_map
from shapediffs.matching.convert import invert_p2p
from shapediffs.matching.quality import BAD_SCORE
from shapediffs.parallel import compute_store
from shapediffs.sources import load_source
from shapediffs.store import open_store

K = 12


@pytest.fixture(scope="module")
def collection(tmp_path_factory):
    """A base ``a0`` and two shuffled copies ``a1``, ``a2``, with their true maps to the base."""
    folder = tmp_path_factory.mktemp("reestimate") / "coll"
    return folder, shuffled_collection(folder, bulged=False)


def _first_estimate_fails(monkeypatch, name):
    """Make the first estimate of ``name``'s map (the matching options as given, member as target) a
    scrambled map, which the real score judges bad; the re-estimates run the real matching."""
    import shapediffs.matching.pipeline as pipeline

    real = pipeline.match
    calls = []

    def match(source, target, *, options=None, **kw):
        r = real(source, target, options=options, **kw)
        first = target.name == name and not any(c[1] == name for c in calls)
        calls.append((source.name, target.name, first))
        return replace(r, p2p=np.roll(r.p2p, r.p2p.size // 2)) if first else r

    monkeypatch.setattr(pipeline, "match", match)
    return calls


def test_a_bad_first_map_is_replaced_by_its_good_re_estimate(collection, tmp_path, monkeypatch):
    folder, truth = collection
    calls = _first_estimate_fails(monkeypatch, "a2")
    store = tmp_path / "st"
    rep = compute_store(load_source(folder, maps="estimate"), store, k=K, workers=1, progress=False, matching=SMALL)
    assert set(rep.computed) == {"a0", "a1", "a2"}
    q = rep.quality["a2"]
    assert q[QUALITY_ATTEMPTS]["first"] < BAD_SCORE  # the scrambled first map was judged bad ...
    assert set(q[QUALITY_ATTEMPTS]) == {"first", *(n for n in REESTIMATES if applies(n, SMALL))}
    assert q[QUALITY_ATTEMPT] in REESTIMATES and not q["bad"]  # ... and a re-estimate kept
    assert q["score"] == max(q[QUALITY_ATTEMPTS].values()) > 0.9
    st = open_store(store)
    assert np.mean(st.correspondence("a2") == truth["a2"]) > 0.99  # the re-estimate is the true map
    assert st.entry("a2")[1]["quality"] == q  # the store says so
    assert "reestimate" in st.entry("a2")[1]["match_seconds"]
    # a1's first map is good: estimated once, nothing re-estimated
    assert rep.quality["a1"][QUALITY_ATTEMPT] == "first" and list(rep.quality["a1"][QUALITY_ATTEMPTS]) == ["first"]
    assert [c for c in calls if c[1] == "a1" or c[0] == "a1"] == [("a0", "a1", False)]
    from shapediffs.commands.collections import quality_line

    assert f"re-estimated: a2 ({q[QUALITY_ATTEMPT]}, score " in quality_line(rep.quality)
    from shapediffs.explorer import Explorer
    from shapediffs.explorer.server import ExplorerApp

    meta = ExplorerApp(Explorer(str(store))).meta()  # the explorer's shape lists say it too
    assert meta["reestimated"] == {"a2": q[QUALITY_ATTEMPT]} and meta["quality"]["a2"] == q["score"]
    # resuming: the same run computes nothing and the entries stay as written
    again = compute_store(load_source(folder, maps="estimate"), store, k=K, workers=1, progress=False, matching=SMALL)
    assert again.computed == [] and set(again.reused) == {"a0", "a1", "a2"}
    assert open_store(store).differences().quality == rep.quality


def test_the_re_estimate_in_memory_equals_the_stored_one(collection, monkeypatch):
    folder, truth = collection
    _first_estimate_fails(monkeypatch, "a1")
    ds = compute_differences(sorted(folder.glob("*.off")), 0, correspondences="estimate", k=K, matching=SMALL)
    assert ds.quality["a1"][QUALITY_ATTEMPT] in REESTIMATES
    assert np.mean(ds.maps["a1"] == truth["a1"]) > 0.99


def test_given_maps_are_never_estimated(collection, monkeypatch):
    """Maps given (here the true ones) are used as they are: nothing is matched, nothing scored."""
    import shapediffs.matching.pipeline as pipeline

    folder, truth = collection

    def no_match(*args, **kw):
        raise AssertionError("a given map was estimated")

    monkeypatch.setattr(pipeline, "match", no_match)
    meshes = sorted(folder.glob("*.off"))
    ds = compute_differences(meshes, 0, correspondences=[None, truth["a1"], truth["a2"]], k=K)
    assert ds.quality == {}


def test_a_map_still_bad_after_every_attempt_is_refused(collection, monkeypatch):
    """Every estimate scrambled: the first and every re-estimate are bad, and the member is refused with
    the best of their scores."""
    import shapediffs.matching.pipeline as pipeline

    folder, _ = collection
    real = pipeline.match

    def scrambled(source, target, **kw):
        r = real(source, target, **kw)
        return replace(r, p2p=np.roll(r.p2p, r.p2p.size // 3))

    monkeypatch.setattr(pipeline, "match", scrambled)
    with pytest.raises(
        ValueError, match=r"judged bad .* re-estimated: a1 \(score 0\.[0-2].*; re-estimates: .*reverse 0\.[0-2]"
    ):
        compute_differences(sorted(folder.glob("*.off")), 0, correspondences="estimate", k=K, matching=SMALL)


def test_reverse_attempt_inverts_the_base_to_member_map(collection):
    """The map the other way of the true map is the true inverse, and the reverse attempt recovers it."""
    from shapediffs.bases import lb_basis
    from shapediffs.collection.reestimate import reverse_estimate
    from shapediffs.mesh import load_mesh

    folder, truth = collection
    M, N = load_mesh(folder / "a0.off"), load_mesh(folder / "a1.off")
    T = truth["a1"]  # N -> M, a bijection
    S = invert_p2p(T, M)
    assert np.array_equal(T[S], np.arange(M.n_vertices))
    BM, BN = lb_basis(M, SMALL.basis_sizes()[0]), lb_basis(N, SMALL.basis_sizes()[1])
    T_rev, _, q = reverse_estimate(BM, BN, SMALL)
    assert np.mean(T_rev == T) > 0.99 and q.score > 0.9
    est = estimate_map(BM, BN, SMALL)  # a good first map: kept, nothing else tried
    assert est.quality[QUALITY_ATTEMPT] == "first" and np.mean(est.correspondence == T) > 0.99


def test_competing_is_tried_only_where_the_first_estimate_lacks_it():
    from shapediffs.matching.pipeline import MatchOptions

    assert applies("competing", replace(SMALL, competing=()))
    assert not applies("competing", replace(SMALL, competing=("zoomout",)))
    assert not applies("competing", MatchOptions(refine="icp"))
    assert applies("reverse", replace(SMALL, competing=("zoomout",)))


def test_invert_p2p_rejects_a_map_into_another_mesh(collection):
    from shapediffs.mesh import load_mesh

    folder, _ = collection
    M = load_mesh(folder / "a0.off")
    with pytest.raises(ValueError, match=r"invert_p2p: T must be .* vertices of 'a0'"):
        invert_p2p(np.array([0, M.n_vertices]), M)


@pytest.mark.slow
def test_a_scape_member_judged_bad_is_recovered_right():
    """SCAPE ``mesh068`` to ``mesh052``: the default estimate scores 0.30, judged bad (error 8 x100 or more in the
    benchmark's previous runs); the estimate kept passes the bar and is right against the ``.vts`` templates."""
    from pathlib import Path

    from shapediffs.bases import lb_basis
    from shapediffs.matching.evaluate import geodesic_errors
    from shapediffs.matching.pipeline import MatchOptions
    from shapediffs.mesh import load_mesh
    from shapediffs.sources import read_index_file

    folder = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "SCAPE_a_test_DUOFM"
    if not folder.is_dir():
        pytest.skip("needs ../shared/data/SCAPE_a_test_DUOFM")

    def vts(mesh):
        path = folder / "corres" / f"{mesh.name}.vts"
        return read_index_file(path, n_lines=None, n_range=mesh.n_vertices, one_based=True, what="template")

    M, N = load_mesh(folder / "mesh052.off"), load_mesh(folder / "mesh068.off")
    o = MatchOptions()
    BM, BN = lb_basis(M, max(o.basis_sizes())), lb_basis(N, max(o.basis_sizes()))
    est = estimate_map(BM, BN, o)
    q = est.quality
    assert not q["bad"] and q["score"] == max(q[QUALITY_ATTEMPTS].values())
    if q[QUALITY_ATTEMPTS]["first"] < BAD_SCORE:
        assert q[QUALITY_ATTEMPT] in REESTIMATES
    error = geodesic_errors(M, est.correspondence, vts(M), target_vertices=vts(N), geodesics="heat").mean()
    assert 100 * error < 3.0, 100 * error
