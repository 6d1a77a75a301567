"""Tests for shapediffs.mesh: validation, diagnostics and geometry (I/O: test_mesh_io.py)."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from mesh_helpers import SQUARE_F, SQUARE_V, off, sphere, tetra, write

from shapediffs.mesh import (
    Mesh,
    MeshError,
    MeshReport,
    MeshWarning,
    check_mesh,
    load_mesh,
)

# ---------------------------------------------------------------------------
# fatal array faults
# ---------------------------------------------------------------------------

BAD_ARRAYS = {
    "vertices 2d": (np.zeros((4, 2)), SQUARE_F, r"vertices must have shape \(n, 3\)"),
    "vertices 1d": (np.zeros(12), SQUARE_F, r"vertices must have shape"),
    "vertices str": (np.array([["a", "b", "c"]] * 4), SQUARE_F, "real numbers"),
    "quads": (SQUARE_V, [[0, 1, 3, 2]], r"faces must have shape \(m, 3\)"),
    "float faces": (SQUARE_V, SQUARE_F.astype(float), "faces must be integers"),
    "no vertices": (np.zeros((0, 3)), SQUARE_F, "no vertices"),
    "no faces": (SQUARE_V, np.zeros((0, 3), int), "no faces"),
    "out of range": (SQUARE_V, [[0, 1, 2], [1, 4, 2]], r"1 face with vertex indices outside 0\.\.3 \(first: face 1"),
    "one based": (SQUARE_V, SQUARE_F + 1, "subtract 1"),
    "negative": (SQUARE_V, [[0, 1, 2], [-1, 3, 2]], "non-negative"),
    "uint64 huge": (SQUARE_V, np.array([[0, 1, 2], [2**63 + 5, 3, 2]], dtype=np.uint64), "outside"),
    "nan": (np.vstack([SQUARE_V[:3], [np.nan, 0, 0]]), SQUARE_F, r"1 vertex with NaN.*vertex 3"),
    "repeated": (SQUARE_V, [[0, 1, 2], [1, 3, 3]], r"1 face with a repeated vertex index \(first: face 1"),
    "zero area": (np.vstack([SQUARE_V[:3], [2, 0, 0]]), [[0, 1, 2], [0, 1, 3]], "zero area"),
    "unreferenced": (np.vstack([SQUARE_V, [3, 3, 3], [4, 4, 4]]), SQUARE_F, r"2 vertices not used.*first: vertex 4"),
}


@pytest.mark.parametrize("case", sorted(BAD_ARRAYS))
def test_bad_arrays(case):
    v, f, pattern = BAD_ARRAYS[case]
    with pytest.raises(MeshError, match=pattern) as exc:
        Mesh(v, f)
    assert "<arrays>" in str(exc.value)
    with pytest.raises(MeshError, match=pattern):
        check_mesh(v, f)
    with pytest.raises(MeshError, match="thing"):
        Mesh(v, f, name="thing")
    with pytest.raises(MeshError, match=r"my/file\.off"):
        check_mesh(v, f, source="my/file.off")


def test_mesh_error_is_value_error():
    assert issubclass(MeshError, ValueError)
    assert issubclass(MeshWarning, UserWarning)


# ---------------------------------------------------------------------------
# non-fatal diagnostics
# ---------------------------------------------------------------------------


def test_fin_nonmanifold_edge_warns():
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1]], float)
    f = np.array([[0, 1, 2], [1, 0, 3], [0, 1, 4]])
    with pytest.warns(MeshWarning, match="1 non-manifold edge") as rec:
        m = Mesh(v, f)
    assert rec[0].filename == __file__  # points at the caller
    r = m.report
    assert r.n_nonmanifold_edges == 1
    assert r.n_boundary_edges == 6
    assert r.n_nonmanifold_vertices == 0  # endpoints of the fin edge: one fan each
    assert r.n_components == 1
    assert not r.is_manifold and r.is_connected and not r.is_closed
    with pytest.warns(MeshWarning):
        assert check_mesh(v, f) == r


def test_bowtie_nonmanifold_vertex():
    v = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [-1, 0, 0], [-1, -1, 0]], float)
    f = np.array([[0, 1, 2], [0, 3, 4]])
    with pytest.warns(MeshWarning, match="1 non-manifold vertex"):
        m = Mesh(v, f)
    assert m.report == MeshReport(1, 6, 0, 1)
    assert not m.report.is_manifold


def test_two_cones_touching_at_tip():
    # closed double cone pinched at vertex 0: no boundary, edges manifold
    k = 6
    ang = 2 * np.pi * np.arange(k) / k
    ring = np.stack([np.cos(ang), np.sin(ang), np.zeros(k)], 1)
    v = np.vstack([[0, 0, 0], ring + [0, 0, 1], ring - [0, 0, 1], [0, 0, 1], [0, 0, -1]])
    up, lo, cu, cl = 1, 1 + k, 1 + 2 * k, 2 + 2 * k
    f = []
    for i in range(k):
        j = (i + 1) % k
        f += [[0, up + j, up + i], [cu, up + i, up + j]]
        f += [[0, lo + i, lo + j], [cl, lo + j, lo + i]]
    with pytest.warns(MeshWarning, match="non-manifold vertex"):
        m = Mesh(v, f)
    assert m.report == MeshReport(1, 0, 0, 1)


def test_two_components_warns():
    v = np.vstack([SQUARE_V[:3], SQUARE_V[:3] + 5])
    f = np.array([[0, 1, 2], [3, 4, 5]])
    with pytest.warns(MeshWarning, match="2 connected components"):
        r = check_mesh(v, f)
    assert r.n_components == 2 and not r.is_connected
    assert r.is_manifold and r.n_boundary_edges == 6


def test_warning_from_load_points_at_caller(tmp_path):
    p = write(tmp_path, "two.off", off(6, 2, "0 0 0\n1 0 0\n0 1 0\n5 5 5\n6 5 5\n5 6 5\n3 0 1 2\n3 3 4 5\n"))
    with pytest.warns(MeshWarning, match=r"two\.off: 2 connected components") as rec:
        load_mesh(p)
    assert rec[0].filename == __file__


def test_clean_mesh_no_warning_and_summary():
    v, f = tetra()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        m = Mesh(v, f)
        m2 = m.copy()
        m.scaled(2.0)
    assert m2.report is m.report
    r = m.report
    assert r == MeshReport(1, 0, 0, 0)
    assert r.is_manifold and r.is_connected and r.is_closed
    assert r.summary() == "1 component, closed, manifold"
    assert "3 boundary edges" in Mesh(SQUARE_V[:3], [[0, 1, 2]]).report.summary()
    with pytest.raises(AttributeError):
        r.n_components = 3  # frozen


def test_validate_false_does_not_warn():
    v = np.vstack([SQUARE_V[:3], SQUARE_V[:3] + 5])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        m = Mesh(v, [[0, 1, 2], [3, 4, 5]], validate=False)
    assert m.report.n_components == 2  # still computed on request


# ---------------------------------------------------------------------------
# real data
# ---------------------------------------------------------------------------


def header_counts(path) -> tuple[int, int]:
    with open(path) as fh:
        assert fh.readline().strip() == "OFF"
        nv, nf, _ = map(int, fh.readline().split())
    return nv, nf


@pytest.mark.slow
def test_faust_mesh(shared_data):
    p = shared_data("FAUST_r5k_BCICP") / "tr_reg_000.off"
    m = load_mesh(p)
    nv, nf = header_counts(p)
    assert (m.n_vertices, m.n_faces) == (nv, nf)
    assert m.name == "tr_reg_000"
    raw = np.loadtxt(p, skiprows=2, max_rows=nv)
    np.testing.assert_array_equal(m.vertices, raw)  # file order, nothing merged
    assert m.report == MeshReport(1, 0, 0, 0)
    assert m.area > 0
    assert len(m.edges) == 3 * m.n_faces // 2  # closed manifold


@pytest.mark.slow
def test_small_bunny(shared_data):
    p = shared_data("stanford_bunny") / "bunny_small_libigl-tests-data.off"
    m = load_mesh(p)
    assert (m.n_vertices, m.n_faces) == header_counts(p) == (3485, 6966)


@pytest.mark.slow
def test_big_bunny_has_holes_and_unreferenced_vertices(shared_data):
    p = shared_data("stanford_bunny") / "stanford-bunny.obj"
    # the scan has 1113 vertices that no face uses: fatal unless validate=False
    with pytest.raises(MeshError, match=r"stanford-bunny\.obj.*1113 vertices not used"):
        load_mesh(p)
    m = load_mesh(p, validate=False)
    assert (m.n_vertices, m.n_faces) == (35947, 69451)  # "# Vertices/Faces" header
    assert m.report.n_boundary_edges > 0
    assert m.report.n_components == 1 and m.report.is_manifold
    np.testing.assert_array_equal(m.vertices[0], [-0.037830, 0.127940, 0.004475])


# ---------------------------------------------------------------------------
# Mesh object
# ---------------------------------------------------------------------------


def test_mesh_arrays_are_readonly_copies():
    v, f = tetra()
    m = Mesh(v, f.astype(np.int32))
    assert m.vertices.dtype == np.float64 and m.faces.dtype == np.int64
    assert m.vertices.shape == (4, 3) and m.faces.shape == (4, 3)
    with pytest.raises(ValueError):
        m.vertices[0, 0] = 5.0
    with pytest.raises(ValueError):
        m.faces[0, 0] = 1
    v[0, 0] = 99.0  # caller's array is not aliased
    assert m.vertices[0, 0] == 0.0
    with pytest.raises(AttributeError):
        m.vertices = v
    for arr in (m.face_areas, m.face_normals, m.vertex_normals, m.edges):
        assert not arr.flags.writeable


def test_names_and_repr(tmp_path):
    v, f = tetra()
    assert Mesh(v, f).name == "mesh"
    assert Mesh(v, f).source is None
    m = Mesh(v, f, source=tmp_path / "abc.off")
    assert m.name == "abc" and m.source == str(tmp_path / "abc.off")
    assert Mesh(v, f, "x", source="abc.off").name == "x"
    assert repr(Mesh(v, f, "tet")) == "Mesh(name='tet', n_vertices=4, n_faces=4)"


def test_geometry_of_tetrahedron():
    v, f = tetra()
    m = Mesh(v, f)
    assert (m.n_vertices, m.n_faces) == (4, 4)
    np.testing.assert_allclose(m.face_areas, [0.5, 0.5, 0.5, np.sqrt(3) / 2])
    np.testing.assert_allclose(m.area, 1.5 + np.sqrt(3) / 2)
    np.testing.assert_allclose(m.face_normals[:3], [[0, 0, -1], [0, -1, 0], [-1, 0, 0]], atol=1e-15)
    np.testing.assert_allclose(m.face_normals[3], np.ones(3) / np.sqrt(3))
    np.testing.assert_allclose(np.linalg.norm(m.vertex_normals, axis=1), 1.0)
    np.testing.assert_allclose(m.vertex_normals[0], -np.ones(3) / np.sqrt(3))  # equal areas
    np.testing.assert_array_equal(m.edges, [[0, 1], [0, 2], [0, 3], [1, 2], [1, 3], [2, 3]])


def test_vertex_normals_sphere_point_outward():
    import trimesh

    s = trimesh.creation.icosphere(subdivisions=3)
    m = Mesh(s.vertices, s.faces)
    radial = m.vertices / np.linalg.norm(m.vertices, axis=1, keepdims=True)
    assert np.min(np.einsum("ij,ij->i", m.vertex_normals, radial)) > 0.999
    np.testing.assert_allclose(m.area, 4 * np.pi, rtol=1e-2)
    np.testing.assert_allclose(m.area, s.area)


def test_edges_unique_sorted():
    m = sphere(1)
    e = m.edges
    assert e.shape == (len(m.faces) * 3 // 2, 2)
    assert np.all(e[:, 0] < e[:, 1])
    keys = e[:, 0] * m.n_vertices + e[:, 1]
    assert np.all(np.diff(keys) > 0)


def test_content_hash():
    v, f = tetra()
    h = Mesh(v, f).content_hash
    assert h == Mesh(v.copy(), f.copy(), name="other", source="x.off").content_hash
    assert len(h) == 64 and int(h, 16) >= 0
    # stable across runs / platforms (pinned value)
    assert h == Mesh(v, f).content_hash == PINNED_TETRA_HASH
    v2 = v.copy()
    v2[2, 1] += 1e-12
    assert Mesh(v2, f).content_hash != h
    assert Mesh(v, f[:, [1, 2, 0]]).content_hash != h
    assert Mesh(v, f).copy(vertices=v2).content_hash == Mesh(v2, f).content_hash


PINNED_TETRA_HASH = "23466d39dfed7aded20f64cb022a376fb087ce6c39e9b9c4cd080487e3bc6f7e"


def test_copy_and_scaled():
    m = sphere(1)
    c = m.copy()
    assert c.faces is m.faces and c.name == m.name
    np.testing.assert_array_equal(c.vertices, m.vertices)
    moved = m.copy(vertices=m.vertices + 1.0, name="moved")
    assert moved.name == "moved" and moved.faces is m.faces
    np.testing.assert_allclose(moved.area, m.area)
    s = m.scaled(3.0)
    np.testing.assert_allclose(s.area, 9 * m.area)
    np.testing.assert_allclose(s.vertices, 3 * m.vertices)
    with pytest.raises(MeshError, match=f"needs {m.n_vertices} vertices"):
        m.copy(vertices=m.vertices[:10])
    bad = m.vertices.copy()
    bad[7] = np.nan
    with pytest.raises(MeshError, match="vertex 7"):
        m.copy(vertices=bad)
    for s_bad in (0.0, -1.0, np.inf):
        with pytest.raises(ValueError, match="scale factor"):
            m.scaled(s_bad)


def test_to_trimesh_keeps_arrays():
    m = sphere(1)
    t = m.to_trimesh()
    np.testing.assert_array_equal(t.vertices, m.vertices)
    np.testing.assert_array_equal(t.faces, m.faces)
    np.testing.assert_allclose(t.area, m.area)


def test_validation_of_a_large_torus():
    # 100K-vertex torus grid: full validation (fatal checks + report) says closed and manifold
    k = 316
    u, w = np.meshgrid(np.arange(k), np.arange(k), indexing="ij")
    th, ph = 2 * np.pi * u / k, 2 * np.pi * w / k
    v = np.stack([(2 + np.cos(ph)) * np.cos(th), (2 + np.cos(ph)) * np.sin(th), np.sin(ph)], -1).reshape(-1, 3)

    def idx(a, b):
        return (a % k) * k + (b % k)

    a, b = u.ravel(), w.ravel()
    f = np.concatenate(
        [
            np.stack([idx(a, b), idx(a + 1, b), idx(a + 1, b + 1)], 1),
            np.stack([idx(a, b), idx(a + 1, b + 1), idx(a, b + 1)], 1),
        ]
    )
    m = Mesh(v, f)
    assert m.report == MeshReport(1, 0, 0, 0)  # torus: closed, manifold
    assert m.n_vertices == k * k and m.n_faces == 2 * k * k


# ---------------------------------------------------------------------------
# scale invariance
# ---------------------------------------------------------------------------


@pytest.mark.parametrize("scale", [1e-100, 1e100])
def test_validation_and_geometry_are_scale_invariant(scale):
    """A mesh scaled by 1e-100 or 1e+100 is not 'zero area' (the squared cross products
    under- or overflow), and a truly degenerate face is still found at that scale."""
    m = sphere(2)
    s = Mesh(m.vertices * scale, m.faces)
    np.testing.assert_allclose(s.face_areas, m.face_areas * scale**2, rtol=1e-12)
    np.testing.assert_allclose(s.face_normals, m.face_normals, atol=1e-12)
    assert not s.zero_area_faces.any()
    v = m.vertices.copy()
    v[m.faces[0, 2]] = v[m.faces[0, 0]]  # collapse one corner
    with pytest.raises(MeshError, match="zero area"):
        Mesh(v * scale, m.faces)
    assert Mesh(v * scale, m.faces, validate=False).zero_area_faces.any()
