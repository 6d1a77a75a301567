"""Estimated maps end with the faithful refinement by default (``DifferenceOptions.faithful``, ``--faithful``).

On the shuffled collection of ``test_collection_estimate`` (a base, two shuffled copies whose true map is
the shuffle, a bulged shuffled copy): the default stores a vertex-to-point map ``P`` for every estimated
member, from the API and the CLI; the opt-out (``faithful=None``, ``--no-faithful``) stores the spectral
maps of ``match`` bit for bit; a store resumed with the other refinement recomputes its members instead of
mixing them; and the options that would mix the refinement into the wrong place are refused.
"""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
import scipy.sparse as sp
from click.testing import CliRunner
from test_collection_estimate import SMALL, K, blob, shuffled_collection

from shapediffs import save_mesh
from shapediffs.analysis.shape_space import DifferencePCA
from shapediffs.bases import lb_basis
from shapediffs.cli import main
from shapediffs.collection import DifferenceOptions
from shapediffs.matching.faithful import FaithfulOptions
from shapediffs.matching.network import NetworkOptions
from shapediffs.matching.pipeline import MatchOptions, match
from shapediffs.opening import open_collection
from shapediffs.operators import laplacian_operators
from shapediffs.parallel import compute_store
from shapediffs.sources import load_source
from shapediffs.store import member_key, open_store

MEMBERS = ("a1", "a2", "a3")


@pytest.fixture(scope="module")
def collection(tmp_path_factory):
    folder = tmp_path_factory.mktemp("faithful") / "coll"
    return folder, shuffled_collection(folder)


def _compute(folder, store, **fields):
    return compute_store(load_source(folder, maps="estimate"), store, k=K, workers=1, progress=False, **fields)


def _check_soft(P, n_member, n_base, truth=None):
    """``P`` is a row-stochastic ``(n_member, n_base)`` sparse map, its largest weights the true map when known."""
    assert sp.issparse(P) and P.shape == (n_member, n_base)
    assert np.allclose(np.asarray(P.sum(axis=1)).ravel(), 1.0)
    if truth is not None:
        assert np.mean(np.asarray(P.argmax(axis=1)).ravel() == truth) > 0.99


def _direct_match(folder, name):
    """``match(a0, name)`` with the small options and the bases the pipeline solves (the spectral map)."""
    src = load_source(folder)
    base, member = src.mesh("a0"), src.mesh(name)
    o = DifferenceOptions()
    ks, kt = SMALL.basis_sizes()
    B = lb_basis(base, max(K, ks), operators=laplacian_operators(base, laplacian=o.laplacian, mass=o.mass))
    L = lb_basis(member, kt, operators=laplacian_operators(member, laplacian=o.laplacian, mass=o.mass))
    return match(base, member, options=SMALL, source_basis=B, target_basis=L).p2p


def test_the_default_stores_faithful_maps_and_the_opt_out_the_spectral_ones_without_mixing(collection, tmp_path):
    folder, truth = collection
    store = tmp_path / "st"
    rep = _compute(folder, store, matching=SMALL)  # DifferenceOptions.faithful left at its default
    assert rep.computed == ["a0", *MEMBERS]
    st = open_store(store)
    assert st.parameters["faithful"] == dataclasses.asdict(FaithfulOptions())
    n0 = st.mesh("a0").n_vertices
    soft = {n: st.correspondence(n) for n in MEMBERS}
    for n in MEMBERS:
        _check_soft(soft[n], st.mesh(n).n_vertices, n0, truth.get(n))
        assert "P_data" in st.entry(n, names=["P_data"])[0]  # kind estimate, stored as P
    # the opt-out on the same store: every entry recomputed (other keys; the base: a smaller basis for
    # matching without the refinement), the spectral maps of match
    spectral = _compute(folder, store, matching=SMALL, faithful=None)
    assert set(spectral.computed) == {"a0", *MEMBERS}
    st = open_store(store)
    assert st.parameters["faithful"] is None
    for n in MEMBERS:
        T = st.correspondence(n)
        assert isinstance(T, np.ndarray) and T.dtype.kind == "i"
    np.testing.assert_array_equal(st.correspondence("a3"), _direct_match(folder, "a3"))
    for n in ("a1", "a2"):
        np.testing.assert_array_equal(st.correspondence(n), truth[n])
    # back to the default: recomputed again, the same vertex-to-point maps bit for bit (never the spectral ones)
    again = _compute(folder, store, matching=SMALL)
    assert set(again.computed) == {"a0", *MEMBERS}
    st = open_store(store)
    for n in MEMBERS:
        P = st.correspondence(n)
        assert sp.issparse(P) and (P != soft[n]).nnz == 0
    assert _compute(folder, store, matching=SMALL).computed == []


def test_the_refinement_is_part_of_every_member_key():
    """Two refinements never share an entry key (so a resumed store cannot mix them), and only estimated maps
    carry it."""
    keys = set()
    for faithful in (FaithfulOptions(), FaithfulOptions(k=100), None):
        params = DifferenceOptions(faithful=faithful).parameters(estimate=True)
        keys.add(member_key("b", ["x"], params, correspondence="estimate", one_based=False, is_base=False))
    assert len(keys) == 3
    assert "faithful" not in DifferenceOptions().parameters()


def test_options_that_would_misplace_the_refinement_are_refused():
    with pytest.raises(ValueError, match=r"DifferenceOptions.matching.faithful is set.*DifferenceOptions.faithful"):
        DifferenceOptions(matching=MatchOptions(faithful=FaithfulOptions()))
    with pytest.raises(ValueError, match=r"edges are matched with NetworkOptions.matching"):
        DifferenceOptions(matching=SMALL, network=NetworkOptions())
    with pytest.raises(ValueError, match=r"network.matching.faithful is set"):
        DifferenceOptions(network=NetworkOptions(matching=MatchOptions(competing=(), faithful=FaithfulOptions())))
    with pytest.raises(TypeError, match=r"DifferenceOptions.faithful must be a FaithfulOptions or None"):
        DifferenceOptions(faithful=True)
    # the network keeps its own edge options; the members' refinement is the default one
    o = DifferenceOptions(network=NetworkOptions())
    assert o.network.matching == MatchOptions(competing=()) and o.faithful == FaithfulOptions()
    assert o.network_basis_size() == max(NetworkOptions().basis_size(), FaithfulOptions().k)


@pytest.mark.slow
def test_compute_is_faithful_by_default_and_no_faithful_gives_the_spectral_maps(collection, tmp_path):
    """``compute --maps estimate`` with the matching defaults stores vertex-to-point maps; ``--no-faithful``
    on the same store recomputes every member into the spectral maps, those of the API's ``faithful=None``."""
    folder, truth = collection
    store = str(tmp_path / "cli")
    run = CliRunner()
    args = ["compute", str(folder), "--store", store, "-k", str(K), "--maps", "estimate", "--workers", "1"]
    r = run.invoke(main, [*args, "--quiet", "--json"])
    assert r.exit_code == 0, r.output
    st = open_store(store)
    assert st.parameters["faithful"] == dataclasses.asdict(FaithfulOptions())
    for n in MEMBERS:
        _check_soft(st.correspondence(n), st.mesh(n).n_vertices, st.mesh("a0").n_vertices, truth.get(n))
    r = run.invoke(main, [*args, "--no-faithful", "--quiet", "--json"])
    assert r.exit_code == 0, r.output
    assert set(json.loads(r.output)["computed"]) == {"a0", *MEMBERS}
    st = open_store(store)
    assert st.parameters["faithful"] is None
    api = _compute(folder, tmp_path / "api", faithful=None)
    assert set(api.computed) == {"a0", *MEMBERS}
    ref = open_store(tmp_path / "api")
    for n in MEMBERS:
        np.testing.assert_array_equal(st.correspondence(n), ref.correspondence(n))


def test_no_faithful_with_a_store_is_a_one_line_error(tmp_path):
    """A store's maps were fixed when it was computed: ``--no-faithful`` applies to a source."""
    folder = tmp_path / "same"
    folder.mkdir()
    save_mesh(blob(name="a0"), folder / "a0.off")
    save_mesh(blob(bump=0.3, name="b"), folder / "b.off")
    compute_store(load_source(folder), tmp_path / "st", k=K, workers=1, progress=False)
    r = CliRunner().invoke(main, ["pca", str(tmp_path / "st"), "--no-faithful"])
    assert r.exit_code != 0 and "--no-faithful applies to a source with --maps estimate" in r.output, r.output
    assert "Traceback" not in r.output
    r = CliRunner().invoke(main, ["pca", str(tmp_path / "st")])
    assert r.exit_code == 0, r.output


@pytest.mark.slow
def test_a_source_computed_in_memory_takes_the_choice(collection):
    """``--maps estimate`` on a source read by ``pca`` (``open_collection``): vertex-to-point maps by default,
    the spectral maps with ``--no-faithful``; the PCA of each is that of its own maps."""
    folder, truth = collection
    faithful = open_collection(str(folder), maps="estimate")
    _check_soft(faithful.correspondence("a1"), truth["a1"].size, truth["a1"].size, truth["a1"])
    spectral = open_collection(str(folder), maps="estimate", faithful=False)
    np.testing.assert_array_equal(spectral.correspondence("a1"), truth["a1"])
    for coll, flag in ((faithful, []), (spectral, ["--no-faithful"])):
        r = CliRunner().invoke(main, ["pca", str(folder), "--maps", "estimate", *flag, "--json"])
        assert r.exit_code == 0, r.output
        got = json.loads(r.stdout)["coords"]
        ref = DifferencePCA().fit(coll.differences().arrays("area")).coords_
        np.testing.assert_allclose(np.abs([got[n][0] for n in coll.names]), np.abs(ref[:, 0]), atol=1e-8)
