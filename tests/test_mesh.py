"""Tests for shapediffs.mesh: I/O, validation, diagnostics and geometry."""

from __future__ import annotations

import time
import warnings

import numpy as np
import pytest

from shapediffs.mesh import (
    Mesh,
    MeshError,
    MeshReport,
    MeshWarning,
    check_mesh,
    load_mesh,
    save_mesh,
)
from shapediffs.mesh import checks as mesh_checks
from shapediffs.mesh import io as mesh_io

# ---------------------------------------------------------------------------
# helpers
# ---------------------------------------------------------------------------

SQUARE_V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]], dtype=float)
SQUARE_F = np.array([[0, 1, 2], [1, 3, 2]])
SQUARE_VTXT = "0 0 0\n1 0 0\n0 1 0\n1 1 0\n"


def tetra() -> tuple[np.ndarray, np.ndarray]:
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], dtype=float)
    f = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])  # outward
    return v, f


def sphere(subdivisions: int = 2, seed: int = 0) -> Mesh:
    """A closed mesh with 'awkward' coordinates (random scale and offsets)."""
    import trimesh

    s = trimesh.creation.icosphere(subdivisions=subdivisions)
    rng = np.random.default_rng(seed)
    v = np.asarray(s.vertices) * (1 + 0.1 * rng.standard_normal((len(s.vertices), 1)))
    v = v * np.array([1e-3, 1.0, 1e3]) + np.array([0.1, -7.0, 12345.678])
    return Mesh(v, np.asarray(s.faces), name="sphere")


def write(tmp_path, name: str, text: str | bytes):
    p = tmp_path / name
    if isinstance(text, str):
        p.write_text(text)
    else:
        p.write_bytes(text)
    return p


def off(nv: int, nf: int, body: str) -> str:
    return f"OFF\n{nv} {nf} 0\n{body}"


def ply_ascii(vertices, faces) -> str:
    head = (
        "ply\nformat ascii 1.0\n"
        f"element vertex {len(vertices)}\n"
        "property double x\nproperty double y\nproperty double z\n"
        f"element face {len(faces)}\n"
        "property list uchar int vertex_indices\nend_header\n"
    )
    vs = "".join(" ".join(str(c) for c in v) + "\n" for v in vertices)
    fs = "".join(f"{len(f)} " + " ".join(str(i) for i in f) + "\n" for f in faces)
    return head + vs + fs


# ---------------------------------------------------------------------------
# round trips and format details
# ---------------------------------------------------------------------------


@pytest.mark.parametrize("suffix", [".off", ".obj", ".ply", ".OFF"])
def test_round_trip_exact(tmp_path, suffix):
    m = sphere()
    p = tmp_path / f"shape{suffix}"
    save_mesh(m, p)
    m2 = load_mesh(p)
    np.testing.assert_array_equal(m2.vertices, m.vertices)  # bit-exact
    np.testing.assert_array_equal(m2.faces, m.faces)
    assert m2.vertices.dtype == np.float64 and m2.faces.dtype == np.int64
    assert m2.name == "shape"
    assert m2.source == str(p)
    assert m2.content_hash == m.content_hash


def test_stl_loads_and_merges(tmp_path):
    m = sphere(subdivisions=1)
    p = tmp_path / "s.stl"
    save_mesh(m, p)
    m2 = load_mesh(p)
    # coincident corners merged back into shared vertices
    assert m2.n_vertices == m.n_vertices
    assert m2.n_faces == m.n_faces
    assert m2.report == m.report
    # same triangles (float32 precision), vertex order = first appearance
    rel = np.abs(m2.vertices[m2.faces] - m.vertices[m.faces]) / (1 + np.abs(m.vertices[m.faces]))
    assert rel.max() < 1e-6
    first = m2.faces.ravel()
    _, idx = np.unique(first, return_index=True)
    assert np.all(np.diff(first[np.sort(idx)]) == 1)


def test_stl_from_trimesh_ascii(tmp_path):
    import trimesh

    v, f = tetra()
    data = trimesh.Trimesh(v, f, process=False).export(file_type="stl_ascii")
    p = write(tmp_path, "t.stl", data)
    m = load_mesh(p)
    assert (m.n_vertices, m.n_faces) == (4, 4)
    assert m.report.is_closed and m.report.is_manifold
    np.testing.assert_allclose(m.area, Mesh(v, f).area)


def test_off_polygons_are_triangulated_in_order(tmp_path):
    # a quad, then a triangle, then a pentagon (convex), all in one file
    body = "0 0 0\n1 0 0\n1 1 0\n0 1 0\n2 0 0\n3 1 0\n2.5 2 0\n1.5 2 0\n4 0 1 2 3\n3 1 4 2\n5 4 5 6 7 2\n"
    p = write(tmp_path, "poly.off", off(8, 3, body))
    m = load_mesh(p)
    np.testing.assert_array_equal(
        m.faces,
        [[0, 1, 2], [0, 2, 3], [1, 4, 2], [4, 5, 6], [4, 6, 7], [4, 7, 2]],
    )
    assert m.n_vertices == 8


def test_off_variants(tmp_path):
    # comments, counts on the header line, extra columns (colours), blank lines
    text = (
        "# a comment\nCOFF 4 2 0\n\n"
        "0 0 0 255 0 0 255\n1 0 0 0 255 0 255 # red\n0 1 0 0 0 255 255\n1 1 0 1 1 1 1\n"
        "3 0 1 2 10 20 30\n3 1 3 2 10 20 30\n"
    )
    m = load_mesh(write(tmp_path, "c.off", text))
    np.testing.assert_array_equal(m.vertices, SQUARE_V)
    np.testing.assert_array_equal(m.faces, SQUARE_F)


def test_off_trailing_lines_warn(tmp_path):
    p = write(tmp_path, "extra.off", off(4, 2, SQUARE_VTXT + "3 0 1 2\n3 1 3 2\n3 0 1 3\n"))
    with pytest.warns(MeshWarning, match="ignored 1 line"):
        m = load_mesh(p)
    assert m.n_faces == 2


def test_obj_indices_and_polygons(tmp_path):
    text = (
        "# comment\no thing\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\n"
        "vt 0 0\nvn 0 0 1\n"
        "f 1/1/1 2/1/1 3/1/1\n"  # v/vt/vn
        "f -4//1 -2//1 -1//1\n"  # negative (relative) indices
        "v 2 0 0\nv 2 1 0\n"
        "f 2 5 6 3\n"  # quad after more vertices
    )
    m = load_mesh(write(tmp_path, "o.obj", text))
    np.testing.assert_array_equal(m.faces, [[0, 1, 2], [0, 2, 3], [1, 4, 5], [1, 5, 2]])
    assert m.n_vertices == 6


def test_ply_with_quad_and_unreferenced_reaches_checks(tmp_path):
    p = write(tmp_path, "q.ply", ply_ascii(SQUARE_V.tolist(), [[0, 1, 3, 2]]))
    m = load_mesh(p)
    assert m.n_faces == 2 and m.n_vertices == 4
    np.testing.assert_allclose(m.area, 1.0)
    # an unreferenced vertex is not dropped silently by the PLY reader
    p = write(tmp_path, "u.ply", ply_ascii(SQUARE_V.tolist() + [[5, 5, 5]], SQUARE_F.tolist()))
    with pytest.raises(MeshError, match=r"u\.ply.*1 vertex not used"):
        load_mesh(p)
    assert load_mesh(p, validate=False).n_vertices == 5


# ---------------------------------------------------------------------------
# fatal file faults
# ---------------------------------------------------------------------------

F_OK = "3 0 1 2\n3 1 3 2\n"

BAD_FILES = {
    # name: (content, regex that must appear in the message)
    "empty.off": ("", "empty"),
    "blank.off": ("\n\n  \n", "empty"),
    "notoff.off": ("hello world\n1 2 3\n", "not an OFF file"),
    "badcounts.off": ("OFF\nfour two zero\n", "counts line"),
    "truncated.off": ("OFF\n4 2 0\n0 0 0\n1 0 0\n", "truncated"),
    "short_vertex.off": (off(4, 2, "0 0 0\n1 0\n0 1 0\n1 1 0\n" + F_OK), "line 4.*vertex 1 has 2 coordinates"),
    "text_coord.off": (off(4, 2, "0 0 0\n1 x 0\n0 1 0\n1 1 0\n" + F_OK), "non-numeric"),
    "nofaces.off": (off(4, 0, SQUARE_VTXT), "no faces"),
    "novertices.off": ("OFF\n0 0 0\n", "no vertices"),
    "nan.off": (off(4, 2, "0 0 0\nnan 0 0\n0 1 0\n1 1 0\n" + F_OK), r"1 vertex with NaN.*first: vertex 1"),
    "inf.off": (off(4, 2, "0 0 0\n1 0 0\n0 1 0\n1 inf 0\n" + F_OK), r"NaN or infinite.*vertex 3"),
    "range.off": (off(4, 2, SQUARE_VTXT + "3 0 1 2\n3 1 4 2\n"), r"line 8: face 1 refers to vertex 4"),
    "negative.off": (off(4, 2, SQUARE_VTXT + "3 0 1 2\n3 1 -1 2\n"), r"face 1 refers to vertex -1"),
    "repeated.off": (off(4, 2, SQUARE_VTXT + "3 0 1 2\n3 1 1 2\n"), r"face 1 repeats a vertex"),
    "repeated_quad.off": (off(4, 1, SQUARE_VTXT + "4 0 1 1 2\n"), r"face 0 repeats a vertex"),
    "two_vertex_face.off": (off(4, 2, SQUARE_VTXT + "3 0 1 2\n2 1 3\n"), r"face 1 has 2 vertices"),
    "float_index.off": (off(4, 2, SQUARE_VTXT + "3 0 1 2\n3 1.5 3 2\n"), "integer indices"),
    "collinear.off": (
        off(4, 2, "0 0 0\n1 0 0\n0 1 0\n2 0 0\n" + "3 0 1 2\n3 0 1 3\n"),
        r"1 face with \(numerically\) zero area.*face 1",
    ),
    "coincident.off": (off(4, 2, "0 0 0\n1 0 0\n0 1 0\n1 0 0\n" + F_OK), r"zero area.*first: face 1.*validate=False"),
    "unreferenced.off": (
        off(5, 2, "9 9 9\n" + SQUARE_VTXT + "3 1 2 3\n3 2 4 3\n"),
        r"1 vertex not used by any face \(first: vertex 0\)",
    ),
    "binary.off": ("OFF BINARY\n", "unsupported OFF variant"),
    "comment_range.off": (
        "# c\nOFF\n4 2 0\n\n" + SQUARE_VTXT + "3 0 1 2\n3 1 4 2\n",
        r"line 10: face 1 refers to vertex 4",
    ),
    "crlf_short.off": (off(4, 2, "0 0 0\r\n1 0\r\n0 1 0\n1 1 0\n" + F_OK), "line 4.*vertex 1 has 2 coordinates"),
    "range.obj": ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 4\n", r"line 4: face 0 refers to vertex 4.*1-based"),
    "zero.obj": ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 0 1 2\n", "vertex 0.*1-based"),
    "novert.obj": ("# nothing\n", "no vertices"),
    "noface.obj": ("v 0 0 0\nv 1 0 0\nv 0 1 0\n", "no faces"),
    "nan.obj": ("v 0 0 0\nv 1 0 nan\nv 0 1 0\nf 1 2 3\n", "NaN"),
    "edge.obj": ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\nf 1 2\n", "face 1 has 2 vertices"),
    "garbage.ply": ("this is not a ply file", "not a PLY file"),
    "points.ply": (ply_ascii(SQUARE_V.tolist(), []), "no faces"),
    "twoface.ply": (ply_ascii(SQUARE_V.tolist(), [[0, 1, 2], [1, 3]]), "fewer than 3 vertices"),
    "nan.ply": (ply_ascii([[0, 0, 0], ["nan", 0, 0], [0, 1, 0], [1, 1, 0]], SQUARE_F.tolist()), "NaN"),
    "garbage.stl": (b"\x00\x01\x02 definitely not an stl", "STL"),
}


@pytest.mark.parametrize("name", sorted(BAD_FILES))
def test_bad_files_raise_mesh_error_naming_file(tmp_path, name):
    content, pattern = BAD_FILES[name]
    p = write(tmp_path, name, content)
    with pytest.raises(MeshError, match=pattern) as exc:
        load_mesh(p)
    assert name in str(exc.value)
    assert str(tmp_path) in str(exc.value)


def test_missing_file_and_suffix(tmp_path):
    with pytest.raises(MeshError, match=r"nope\.off: file not found"):
        load_mesh(tmp_path / "nope.off")
    p = write(tmp_path, "mesh.xyz", "1 2 3\n")
    with pytest.raises(MeshError, match=r"mesh\.xyz.*supported formats are \.off"):
        load_mesh(p)
    d = tmp_path / "dir.off"
    d.mkdir()
    with pytest.raises(MeshError, match=r"dir\.off: is a directory"):
        load_mesh(d)


def test_unreadable_file(tmp_path, monkeypatch):
    p = write(tmp_path, "locked.off", off(4, 2, SQUARE_VTXT + F_OK))

    def deny(self):
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr(type(p), "read_bytes", deny)
    with pytest.raises(MeshError, match=r"locked\.off: cannot read file"):
        load_mesh(p)


def test_several_faults_reported_together():
    v = np.vstack([SQUARE_V, [np.nan, 0, 0], [7, 7, 7]])
    f = [[0, 1, 2], [1, 3, 2], [1, 3, 4], [0, 1, 1]]
    with pytest.raises(MeshError) as exc:
        Mesh(v, f, name="many")
    msg = str(exc.value)
    assert "'many'" in msg and "3 problems" in msg
    assert "NaN" in msg and "repeated vertex index" in msg and "vertex 5" in msg


def test_validate_false_skips_quality_checks(tmp_path):
    p = write(tmp_path, "deg.off", off(5, 2, "0 0 0\n1 0 0\n0 1 0\n1 0 0\n9 9 9\n" + F_OK))
    with pytest.raises(MeshError):
        load_mesh(p)
    m = load_mesh(p, validate=False)
    assert m.n_vertices == 5 and m.n_faces == 2
    assert m.face_areas[1] == 0.0
    np.testing.assert_array_equal(m.face_normals[1], 0.0)  # no NaN
    assert m.report.n_components == 1  # unreferenced vertex is not a component
    # index range is always checked: no computation is possible without it
    with pytest.raises(MeshError, match="outside"):
        Mesh(SQUARE_V, [[0, 1, 9]], validate=False)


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


def test_small_bunny(shared_data):
    p = shared_data("stanford_bunny") / "bunny_small_libigl-tests-data.off"
    m = load_mesh(p)
    assert (m.n_vertices, m.n_faces) == header_counts(p) == (3485, 6966)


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


def test_validation_is_fast():
    # 100K-vertex torus grid: full validation (fatal checks + report)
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
    Mesh(*tetra())  # warm-up
    best = np.inf
    for _ in range(2):
        t0 = time.perf_counter()
        m = Mesh(v, f)
        best = min(best, time.perf_counter() - t0)
    assert m.report == MeshReport(1, 0, 0, 0)  # torus: closed, manifold
    assert best < 1.0, f"validation of {len(v)} vertices took {best:.3f} s"


# ---------------------------------------------------------------------------
# saving
# ---------------------------------------------------------------------------


def test_save_is_atomic_when_writer_fails(tmp_path, monkeypatch):
    target = tmp_path / "keep.off"
    target.write_text("ORIGINAL")

    def failing(mesh, fh):
        fh.write(b"OFF\n4 4 0\n0 0")  # half a file ...
        raise RuntimeError("disk on fire")

    monkeypatch.setitem(mesh_io.WRITERS, ".off", failing)
    with pytest.raises(RuntimeError, match="disk on fire"):
        save_mesh(Mesh(*tetra()), target)
    assert target.read_text() == "ORIGINAL"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["keep.off"]


def test_save_is_atomic_when_trimesh_export_fails(tmp_path, monkeypatch):
    import trimesh

    target = tmp_path / "keep.stl"
    target.write_bytes(b"ORIGINAL")

    def boom(self, *args, **kwargs):
        raise OSError("export failed")

    monkeypatch.setattr(trimesh.Trimesh, "export", boom)
    with pytest.raises(OSError, match="export failed"):
        save_mesh(Mesh(*tetra()), target)
    assert target.read_bytes() == b"ORIGINAL"
    assert [p.name for p in tmp_path.iterdir()] == ["keep.stl"]


def test_save_replaces_existing_and_rejects_bad_targets(tmp_path):
    m = Mesh(*tetra())
    target = tmp_path / "t.obj"
    target.write_text("old")
    save_mesh(m, str(target))
    assert load_mesh(target).content_hash == m.content_hash
    assert [p.name for p in tmp_path.iterdir()] == ["t.obj"]
    with pytest.raises(MeshError, match=r"t\.vtk.*supported formats"):
        save_mesh(m, tmp_path / "t.vtk")
    with pytest.raises(MeshError, match="does not exist"):
        save_mesh(m, tmp_path / "missing" / "t.off")
    with pytest.raises(TypeError):
        save_mesh(m.to_trimesh(), tmp_path / "x.off")
    assert [p.name for p in tmp_path.iterdir()] == ["t.obj"]


def test_topology_is_shared_by_identical_tessellations_only():
    """Meshes of one tessellation reuse one topology (a cache keyed by the faces' content),
    and a mesh whose faces differ in one index gets its own, correct report."""
    from shapediffs.datasets import sphere_bumps

    s = sphere_bumps(2, subdivisions=2).meshes[0]
    a = Mesh(s.vertices, s.faces)
    b = Mesh(s.vertices * 2.0, s.faces.copy())
    assert a.report is b.report and a.edges is b.edges
    f = s.faces.copy()
    f[0, 2] = next(x for x in f[5] if x not in f[0])  # re-point one corner: other edges
    c = Mesh(s.vertices, f, validate=False)
    fresh = mesh_checks.topology_of(np.ascontiguousarray(f), s.n_vertices)
    assert c.report == fresh.report and c.report != a.report
    np.testing.assert_array_equal(c.edges, fresh.edges)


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
