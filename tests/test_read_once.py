"""Mesh files are read once: the hash a source records is of exactly the bytes it parsed.

A file edited right after it was read (before any second look at it) must not pair the
hash of one content with the geometry of another: the mesh and the recorded hash both
come from the same bytes, and a run that hashed the file before the edit notices it.
"""

from __future__ import annotations

import hashlib
import pathlib

import numpy as np
import pytest

from shapediffs.datasets import sphere_bumps
from shapediffs.mesh import MeshError, load_mesh, save_mesh
from shapediffs.sources import SourceError, file_sha256, load_source


@pytest.fixture()
def folder(tmp_path):
    coll = sphere_bumps(2, subdivisions=1)
    for m in coll.meshes:
        save_mesh(m, tmp_path / f"{m.name}.off")
    return tmp_path, coll


def _edit_after_first_read(monkeypatch, target, replacement: bytes):
    """Every read of ``target`` returns its bytes as they are, then the file is rewritten once."""
    original = pathlib.Path.read_bytes
    done = []

    def read_bytes(self):
        data = original(self)
        if not done and self.resolve() == target.resolve():
            done.append(True)
            target.write_bytes(replacement)
        return data

    monkeypatch.setattr(pathlib.Path, "read_bytes", read_bytes)


@pytest.mark.parametrize("suffix", [".off", ".obj", ".ply", ".stl"])
def test_load_mesh_parses_given_bytes(tmp_path, suffix):
    m = sphere_bumps(2, subdivisions=1).meshes[1]
    path = tmp_path / f"x{suffix}"
    save_mesh(m, path)
    data = path.read_bytes()
    path.write_bytes(b"not a mesh")  # only the bytes given are parsed
    got = load_mesh(path, data=data)
    assert got.faces.shape == m.faces.shape
    if suffix == ".stl":  # separate triangles: vertices numbered by first appearance, float32
        got_v, want_v = (v[np.lexsort(np.round(v, 5).T)] for v in (got.vertices, m.vertices))
        np.testing.assert_allclose(got_v, want_v, atol=1e-6)
    else:
        np.testing.assert_array_equal(got.vertices, m.vertices)
    assert got.name == "x"


def test_load_mesh_given_bytes_errors_name_the_path(tmp_path):
    with pytest.raises(MeshError, match=r"y\.off: file is empty"):
        load_mesh(tmp_path / "y.off", data=b"  \n")
    with pytest.raises(TypeError, match="data"):
        load_mesh(tmp_path / "y.off", data="OFF\n")


def test_source_hash_and_geometry_come_from_the_same_bytes(folder, monkeypatch):
    root, coll = folder
    target = root / f"{coll.names[1]}.off"
    before = target.read_bytes()
    other = coll.meshes[3].copy(name=coll.names[1])
    save_mesh(other, root / "other.off")
    _edit_after_first_read(monkeypatch, target, (root / "other.off").read_bytes())
    (root / "other.off").unlink()
    src = load_source(root)
    mesh = src.mesh(coll.names[1])  # reads the file, which is then rewritten
    # the geometry parsed is the content hashed (the file as it was), not the edited one
    np.testing.assert_array_equal(mesh.vertices, load_mesh(target, data=before).vertices)
    src.check_unchanged({str(target): hashlib.sha256(before).hexdigest()})  # what a run hashed at its start
    # a run that hashed the file after the edit refuses what was parsed before it
    with pytest.raises(SourceError, match="changed while"):
        src.check_unchanged({str(target): file_sha256(target)})
