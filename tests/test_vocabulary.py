"""One name per concept: ``kind`` is the area or conformal difference, nothing else (docs/conventions.md).

The attributes that once shared the name are ``Basis.family`` (lb/hat), ``Source.correspondence_kind`` and
``OpenedCollection.origin`` (store/source); version 0.1.0 is unreleased, so the old names are gone, not
aliased.  Stores keep their keys: a store's base entry says ``"basis"``.
"""

from __future__ import annotations

import inspect

import numpy as np
import pytest

import shapediffs
from shapediffs.bases import hat_basis, lb_basis
from shapediffs.datasets import sphere_bumps
from shapediffs.maps import FunctionalMap
from shapediffs.mesh import save_mesh
from shapediffs.opening import open_collection
from shapediffs.parallel import compute_store
from shapediffs.sources import load_source
from shapediffs.store import member_key, open_store, read_entry

K = 8


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    """Four generated two-bump spheres on one tessellation, as OFF files (correspondence ``identical``)."""
    path = tmp_path_factory.mktemp("spheres")
    for mesh in sphere_bumps(2, subdivisions=2).meshes:
        save_mesh(mesh, path / f"{mesh.name}.off")
    return path


def test_basis_family_is_lb_or_hat():
    mesh = sphere_bumps(2, subdivisions=1).meshes[0]
    lb, hat = lb_basis(mesh, K), hat_basis(mesh)
    assert (lb.family, hat.family) == ("lb", "hat")
    assert not hasattr(lb, "kind") and not hasattr(hat, "kind")
    text = repr(FunctionalMap.identity(lb, hat))  # the map's repr names each side's family
    assert f"[lb, {K}]" in text and f"[hat, {mesh.n_vertices}]" in text
    np.testing.assert_array_equal(lb.inner_product("conformal"), np.diag(lb.eigenvalues))  # kind: area/conformal


def test_source_correspondence_kind(folder):
    src = load_source(folder)
    assert src.correspondence_kind == "identical" and "correspondence='identical'" in repr(src)
    assert not hasattr(src, "kind")
    assert load_source(folder, maps="estimate").correspondence_kind == "estimate"


def test_opened_collection_origin(folder, tmp_path):
    coll = open_collection(folder, k=K)
    assert (coll.origin, coll.correspondence_kind) == ("source", "identical")
    assert not hasattr(coll, "kind")
    store = tmp_path / "s.zarr"
    compute_store(folder, store, k=K, workers=1, progress=False)
    st = open_collection(store)
    assert (st.origin, st.correspondence_kind) == ("store", "identical")
    # the store's keys: the base entry names its basis family under "basis"
    stored = open_store(store)
    assert stored.parameters["option"] == "lb-hat"  # auto on one tessellation: LB on the base
    assert read_entry(stored.location, "base")[1]["basis"] == "lb" == stored.basis().family


def test_member_key_takes_the_correspondence_kind():
    params = {"option": "lb", "k_target": 24, "laplacian": "auto", "mass": "voronoi"}
    args = ("b" * 64, ["a" * 64], params)
    key = member_key(*args, correspondence="p2p", one_based=False, is_base=False)
    assert member_key(*args, correspondence="template", one_based=False, is_base=False) != key
    with pytest.raises(TypeError, match="correspondence"):
        member_key(*args, one_based=False, is_base=False)
    with pytest.raises(TypeError, match="kind"):
        member_key(*args, kind="p2p", one_based=False, is_base=False)


#: (function, its parameters that were once spelled otherwise, the old spellings)
RENAMED = [
    ("shapediffs.operators.laplacian_operators", {"laplacian", "mass"}, {"method", "kind"}),
    ("shapediffs.operators.massmatrix", {"mass"}, {"kind"}),
    ("shapediffs.bases.lb_basis", {"laplacian", "mass", "solver"}, {"method"}),
    ("shapediffs.bases.hat_basis", {"laplacian", "mass"}, {"method"}),
    ("shapediffs.eigensolve.eigs_laplacian", {"solver"}, {"method"}),
    ("shapediffs.analysis.invariants.invariant_descriptor", {"invariant"}, {"method"}),
    ("shapediffs.analysis.analogies.invariant_analogy_scores", {"invariant"}, {"method"}),
    ("shapediffs.analysis.alignment.pair_descriptors", {"invariant"}, {"method"}),
    ("shapediffs.analysis.alignment.align_difference_sets", {"invariant"}, {"descriptor"}),
    ("shapediffs.analysis.multiple.invariant_multiple_analogies", {"invariant"}, {"method"}),
    ("shapediffs.analysis.multiple.multiple_analogies", {"metric"}, {"method"}),
    ("shapediffs.analysis.alignment.align_collections", {"solver"}, {"method"}),
    ("shapediffs.analysis.alignment.align_difference_sets", {"solver"}, {"method"}),
    ("shapediffs.analysis.alignment.align_pairwise", {"solver", "invariant"}, {"method", "descriptor"}),
    ("shapediffs.routes.route_maps", {"log"}, {"progress"}),
    ("shapediffs.matching.fmap_to_p2p", {"conversion"}, {"method"}),
    ("shapediffs.matching.convert.conversion_embeddings", {"conversion"}, {"method"}),
    ("shapediffs.matching.refine.icp", {"max_iter"}, {"n_iter"}),
    ("shapediffs.matching.match", {"log"}, {"progress"}),
]


@pytest.mark.parametrize("path, new, old", RENAMED, ids=[r[0].rsplit(".", 1)[1] for r in RENAMED])
def test_one_spelling_per_parameter(path, new, old):
    """The current names only: no second spelling that a shim would translate."""
    import importlib

    module, name = path.rsplit(".", 1)
    params = set(inspect.signature(getattr(importlib.import_module(module), name)).parameters)
    assert new <= params and not old & params, (path, params)


def test_eigen_result_names_its_solver():
    """``EigenResult.solver`` (and an LB basis's ``info["solver"]``) say which path ran, as ``solver=`` chose it."""
    from shapediffs.eigensolve import EigenResult

    assert "solver" in EigenResult.__dataclass_fields__ and "method" not in EigenResult.__dataclass_fields__
    info = lb_basis(sphere_bumps(2, subdivisions=1).meshes[0], 6, solver="eigsh").info
    assert info["solver"] == "eigsh" and "method" not in info


def test_no_rename_debris_in_the_package():
    """No deprecation module, no module ``__getattr__`` redirect, no deprecated alias at the root."""
    import importlib.util

    assert importlib.util.find_spec("shapediffs._deprecation") is None
    assert importlib.util.find_spec("shapediffs.commands.applications") is None
    from shapediffs.analysis import analogies, explore

    assert not hasattr(analogies, "__getattr__") and not hasattr(analogies, "_MOVED")
    assert "cotmatrix" not in shapediffs.__all__ and not hasattr(shapediffs, "cotmatrix")
    assert not {"geodesic_ball", "roi_function"} & set(explore.__all__)
    assert not {"multiple_analogies", "invariant_descriptor"} & set(analogies.__all__)


def test_operators_say_their_laplacian_and_lumping_as_the_parameters_do(folder, tmp_path):
    """``laplacian_operators(laplacian=, mass=)`` gives ``Operators.laplacian`` / ``.lumping``; a store keeps
    them under the same names, and a store of the format before the rename is refused, saying what to do."""
    from shapediffs.operators import Operators, laplacian_operators
    from shapediffs.store import FORMAT_VERSION, META, StoreError

    mesh = sphere_bumps(2, subdivisions=1).meshes[0]
    ops = laplacian_operators(mesh, laplacian="cotan", mass="barycentric")
    assert (ops.laplacian, ops.lumping) == ("cotan", "barycentric")
    assert not {"method", "mass_kind"} & set(Operators.__dataclass_fields__)
    store = tmp_path / "s.zarr"
    compute_store(folder, store, k=K, workers=1, progress=False)
    attrs = read_entry(open_store(store).location, "base")[1]
    assert set(attrs["operators"]) == {"laplacian", "lumping", "reasons"}
    assert open_store(store).basis().operators.lumping == "voronoi"
    import zarr

    root = zarr.open_group(str(store), mode="r+")
    root.attrs[META] = {**root.attrs[META], "format_version": FORMAT_VERSION - 1}
    with pytest.raises(StoreError, match=r"v\d+ is not .*recompute it .*--overwrite"):
        open_store(store)


def test_the_root_and_analysis_surfaces():
    """The root exports what a notebook needs end to end; ``analysis`` lists its analyses in ``__all__``."""
    from shapediffs import analysis

    for name in ("match", "MatchOptions", "open_collection", "compute_store", "DifferenceOptions"):
        assert name in shapediffs.__all__ and hasattr(shapediffs, name), name
    assert all(hasattr(shapediffs, n) for n in shapediffs.__all__)
    assert {"DifferencePCA", "ROIExplorer", "collection_analogy", "align_pairwise"} <= set(analysis.__all__)
    assert all(hasattr(analysis, n) for n in analysis.__all__)
