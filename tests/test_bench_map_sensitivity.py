"""The map errors of ``benchmarks/bench_map_sensitivity.py``: sizes as asked, and what the differences see.

On a sphere (base) and a stretched copy (member, one tessellation, the truth the identity): the smooth
error is a flow on the base's surface that grows with its amplitude, the calibration hits the asked
mean error, and the differences tell an isometric error from a stretching one of the same size (a
rotation of the sphere keeps them, a field that bunches points together does not): the benchmark's
premise that the size of a map error does not say how unfaithful its differences are.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import scipy.sparse as sp

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "benchmarks"))

import _collection_estimators as cest  # noqa: E402
import bench_estimated_collections as bec  # noqa: E402
import bench_map_sensitivity as bms  # noqa: E402

from shapediffs.bases import lb_basis  # noqa: E402
from shapediffs.collection import compute_differences  # noqa: E402
from shapediffs.datasets import icosphere  # noqa: E402
from shapediffs.mesh import Mesh  # noqa: E402


def _pair():
    v, f = icosphere(3)
    return Mesh(v, f, name="sphere"), Mesh(v * [1.6, 1.0, 0.7], f, name="ellipsoid")


def test_flow_stays_on_the_surface_and_grows_with_its_amplitude():
    M, _ = _pair()
    field = np.cross([0.0, 0.0, 1.0], M.vertices) + 0.3 * M.vertices[:, [1]]
    P0 = bms.flow(M, field, 0.0)
    assert abs(P0 - sp.identity(M.n_vertices)).max() < 1e-12
    T = np.arange(M.n_vertices)
    errs = []
    for a in (0.02, 0.04):
        P = bms.flow(M, field, a)
        assert np.allclose(P.sum(axis=1), 1.0)
        assert np.abs(np.linalg.norm(P @ M.vertices, axis=1) - 1.0).max() < 0.02  # on the (inscribed) sphere
        errs.append(bms.map_error_pct(M, T, P))
    assert 1.8 < errs[1] / errs[0] < 2.2


def test_calibration_reaches_the_asked_mean_error():
    M, N = _pair()
    meshes, maps = [M, N], [None, np.arange(N.n_vertices)]
    rng = np.random.default_rng(0)
    base_basis = lb_basis(M, 12)
    for kind in ("smooth", "jitter"):
        out, errs = bms.perturbed_maps(meshes, maps, kind, (1, 10), 2.0, rng, base_basis)
        assert out[0] is None and abs(errs[0] - 2.0) <= 0.1, (kind, errs)
        assert abs(bms.map_error_pct(M, maps[1], out[1]) - errs[0]) < 1e-3


def _sv_error(true, est, kind):
    a, b = true.arrays(kind)[1], est.arrays(kind)[1]
    sa, sb = np.linalg.svd(a, compute_uv=False), np.linalg.svd(b, compute_uv=False)
    return np.linalg.norm(sb - sa) / np.linalg.norm(sa - 1.0)


def test_an_isometric_error_keeps_the_differences_a_stretching_one_does_not():
    M, N = _pair()
    T = np.arange(N.n_vertices)
    rotation = np.cross([0.3, 0.2, 1.0], M.vertices)  # a Killing field: its flow is a rotation of the sphere
    bunching = np.tile([0.0, 0.0, 1.0], (M.n_vertices, 1))  # tangent part: the gradient of z, toward a pole
    maps = {}
    for name, field in (("rotation", rotation), ("bunching", bunching)):
        field = field / np.linalg.norm(bms.tangent_part(field, M.vertex_normals), axis=1).mean()

        def make(a, d=field):
            P = bms.flow(M, d, a)
            return P, bms.map_error_pct(M, T, P)

        P, err = bms.calibrated(make, 4.0, 1.0)
        assert abs(err - 4.0) < 0.15
        maps[name] = P
    kw = {"basis": "lb", "k": 12, "workers": 1}
    true = compute_differences([M, N], 0, correspondences=[None, T], **kw)
    err = {
        n: _sv_error(true, compute_differences([M, N], 0, correspondences=[None, P], **kw), "area")
        for n, P in maps.items()
    }
    assert err["rotation"] < 0.25 * err["bunching"], err


def test_saved_maps_read_back(tmp_path):
    soft = sp.random(5, 7, density=0.4, format="csr", random_state=1)
    maps = [None, np.array([3, 1, 0], dtype=np.int64), soft]
    bec.save_maps(tmp_path / "x.npz", maps)
    back = bec.load_maps(tmp_path / "x.npz")
    assert back[0] is None and np.array_equal(back[1], maps[1])
    assert sp.issparse(back[2]) and abs(back[2] - soft).max() == 0


def test_figure5_blur_of_the_true_map_is_a_bias_that_grows_with_its_width(monkeypatch):
    """The ``*-fuzzy-S`` estimators blur a map by a Gaussian on the base (the paper's Figure 5 soft maps):
    applied to the true map of the stretched copy, its area differences move away from the true ones, the
    more the wider the Gaussian; a blur is not a neutral denoiser of the differences."""
    M, N = _pair()
    monkeypatch.setitem(cest.ESTIMATORS, "identity (test)", lambda meshes, base: [None, np.arange(N.n_vertices)])

    def area_sv(maps):
        ds = compute_differences([M, N], 0, correspondences=maps, basis="lb", k=20, workers=1)
        return np.linalg.svd(ds.arrays("area")[1], compute_uv=False)

    true = area_sv([None, np.arange(N.n_vertices)])
    errors = []
    for sigma in (0.03, 0.06):  # 0.7 and 1.4 mean edges of the base (sqrt(area) units)
        maps = cest.fuzzy_estimator("identity (test)", sigma)([M, N], 0)
        assert np.allclose(np.asarray(maps[1].sum(axis=1)).ravel(), 1.0)
        errors.append(np.linalg.norm(area_sv(maps) - true) / np.linalg.norm(true - 1))
    assert 0.001 < errors[0] < errors[1], errors
