"""Tests for shapediffs.mesh I/O: round trips, format details, bad files, atomic saving."""

from __future__ import annotations

import numpy as np
import pytest
from mesh_helpers import SQUARE_F, SQUARE_V, SQUARE_VTXT, off, ply_ascii, sphere, tetra, write

from shapediffs.mesh import (
    Mesh,
    MeshError,
    MeshWarning,
    load_mesh,
    save_mesh,
)
from shapediffs.mesh import checks as mesh_checks
from shapediffs.mesh import io as mesh_io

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


def test_ascii_stl_with_a_latin1_solid_name_loads(tmp_path, monkeypatch):
    """A non-UTF-8 byte in the solid's name (Latin-1 'é') is no reason to fail, nor to need
    charset_normalizer (trimesh's optional encoding guesser, not a dependency)."""
    import sys

    import trimesh

    monkeypatch.setitem(sys.modules, "charset_normalizer", None)  # as where it is not installed
    v, f = tetra()
    text = trimesh.Trimesh(v, f, process=False).export(file_type="stl_ascii")
    data = text.replace("solid", "solid caf\xe9", 1).replace("endsolid", "endsolid caf\xe9", 1).encode("latin-1")
    p = write(tmp_path, "t.stl", data)
    m = load_mesh(p)
    assert (m.n_vertices, m.n_faces) == (4, 4)
    np.testing.assert_allclose(m.area, Mesh(v, f).area)


def test_binary_stl_with_high_bytes_is_left_to_the_binary_reader(tmp_path):
    """A binary STL whose header starts with 'solid' and holds other bytes is still read as binary."""
    import trimesh

    m0 = sphere(subdivisions=1)
    data = bytearray(trimesh.Trimesh(m0.vertices, m0.faces, process=False).export(file_type="stl"))
    data[:10] = b"solid \xe9\xe9\xe9\xe9"
    m = load_mesh(write(tmp_path, "b.stl", bytes(data)))
    assert (m.n_vertices, m.n_faces) == (m0.n_vertices, m0.n_faces)


@pytest.mark.parametrize("scale", [1e154, 1e200])
def test_coordinates_that_overflow_when_squared_say_so(tmp_path, scale):
    """Not 'zero-area faces': the coordinates overflow when squared, and the fix is to rescale."""
    m = sphere(subdivisions=1)
    with pytest.raises(MeshError, match=r"overflow when squared.*rescale") as err:
        Mesh(m.vertices * scale, m.faces)
    assert "zero area" not in str(err.value)
    V = m.vertices * scale
    body = "".join(" ".join(repr(float(x)) for x in row) + "\n" for row in V)
    body += "".join("3 " + " ".join(map(str, t)) + "\n" for t in m.faces)
    p = write(tmp_path, "big.off", off(len(V), len(m.faces), body))
    with pytest.raises(MeshError, match=r"big.off.*overflow when squared.*rescale"):
        load_mesh(p)
    assert Mesh(m.vertices * 1e100, m.faces).n_faces == m.n_faces  # large but safe: accepted


def test_header_counts_of_off_and_ply(tmp_path):
    m = sphere(subdivisions=1)
    for suffix in (".off", ".ply"):
        save_mesh(m, tmp_path / f"s{suffix}")
        assert mesh_io.header_counts(tmp_path / f"s{suffix}") == (m.n_vertices, m.n_faces)
    save_mesh(m, tmp_path / "s.obj")
    assert mesh_io.header_counts(tmp_path / "s.obj") is None
    (tmp_path / "bad.off").write_text("not an off file\n")
    assert mesh_io.header_counts(tmp_path / "bad.off") is None
