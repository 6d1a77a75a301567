"""One name per concept: ``kind`` is the area or conformal difference, nothing else (docs/conventions.md).

The attributes that once shared the name (``Basis.kind`` lb/hat, ``Source.kind`` the correspondence,
``OpenedCollection.kind`` store/source) are ``Basis.family``, ``Source.correspondence_kind`` and
``OpenedCollection.origin``; the old names still read, with a DeprecationWarning, and return the same
value.  Stores keep their keys: a store's base entry says ``"basis"`` as before.
"""

from __future__ import annotations

import numpy as np
import pytest

from shapediffs.bases import Basis, hat_basis, lb_basis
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


def _renamed(obj, old, new):
    """The value of ``obj.<old>`` read under a DeprecationWarning naming ``new``; it equals ``obj.<new>``."""
    with pytest.warns(DeprecationWarning, match=rf"\.{old} is renamed .*\.{new}"):
        value = getattr(obj, old)
    assert value == getattr(obj, new)
    return value


def test_basis_family_is_lb_or_hat_and_kind_is_its_deprecated_name():
    mesh = sphere_bumps(2, subdivisions=1).meshes[0]
    lb, hat = lb_basis(mesh, K), hat_basis(mesh)
    assert (lb.family, hat.family) == ("lb", "hat")
    assert _renamed(lb, "kind", "family") == "lb" and _renamed(hat, "kind", "family") == "hat"
    text = repr(FunctionalMap.identity(lb, hat))  # the map's repr names each side's family
    assert f"[lb, {K}]" in text and f"[hat, {mesh.n_vertices}]" in text
    with pytest.raises(AttributeError):
        lb.kind = "hat"  # read-only: the alias never replaces the family
    assert isinstance(Basis.kind, property)
    np.testing.assert_array_equal(lb.inner_product("conformal"), np.diag(lb.eigenvalues))  # kind: area/conformal


def test_source_correspondence_kind_and_its_deprecated_name(folder):
    src = load_source(folder)
    assert src.correspondence_kind == "identical" and "correspondence='identical'" in repr(src)
    assert _renamed(src, "kind", "correspondence_kind") == "identical"
    assert load_source(folder, maps="estimate").correspondence_kind == "estimate"


def test_opened_collection_origin_and_its_deprecated_name(folder, tmp_path):
    coll = open_collection(folder, k=K)
    assert (coll.origin, coll.correspondence_kind) == ("source", "identical")
    assert _renamed(coll, "kind", "origin") == "source"
    store = tmp_path / "s.zarr"
    compute_store(folder, store, k=K, workers=1, progress=False)
    st = open_collection(store)
    assert (st.origin, st.correspondence_kind) == ("store", "identical")
    assert _renamed(st, "kind", "origin") == "store"
    # the store's keys are unchanged: the base entry names its basis family under "basis"
    stored = open_store(store)
    assert stored.parameters["option"] == "lb-hat"  # auto on one tessellation: LB on the base
    assert read_entry(stored.location, "base")[1]["basis"] == "lb" == stored.basis().family


def test_member_key_takes_correspondence_and_kind_as_its_deprecated_name():
    params = {"option": "lb", "k_target": 24, "laplacian": "auto", "mass": "voronoi"}
    args = ("b" * 64, ["a" * 64], params)
    key = member_key(*args, correspondence="p2p", one_based=False, is_base=False)
    with pytest.warns(DeprecationWarning, match="kind= is renamed correspondence="):
        assert member_key(*args, kind="p2p", one_based=False, is_base=False) == key
    assert member_key(*args, correspondence="template", one_based=False, is_base=False) != key
    with pytest.raises(TypeError, match="correspondence="):
        member_key(*args, one_based=False, is_base=False)
