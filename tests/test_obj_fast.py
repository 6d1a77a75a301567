"""The vectorised OBJ parse (``mesh.obj.read_obj_fast``) against the line-by-line one.

Every OBJ text below is read twice: by :func:`load_mesh` as it is, and with the fast path
switched off; the arrays (or the error message) must be the same, and the fast path must
have been taken where the file is one of the common cases it is meant for.
"""

from __future__ import annotations

import numpy as np
import pytest

from shapediffs import load_mesh
from shapediffs.mesh import MeshError
from shapediffs.mesh import obj as mobj

TRI = "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0.5\n"

#: (text, the fast path applies)
CASES = {
    "plain": (TRI + "f 1 2 3\nf 2 4 3\n", True),
    "no final newline": (TRI + "f 1 2 3\nf 2 4 3", True),
    "tabs": (TRI.replace("v ", "v\t") + "f\t1 2 3\nf\t2 4 3\n", True),
    "whole-line comments": ("####\n# made by hand\n" + TRI + "# faces\nf 1 2 3\nf 2 4 3\n", True),
    "v/vt/vn references": (TRI + "vt 0 0\nvn 0 0 1\nf 1/1/1 2/1/1 3/1/1\nf 2//1 4//1 3//1\n", True),
    "interleaved normals": ("v 0 0 0\nvn 0 0 1\nv 1 0 0\nvn 0 0 1\nv 0 1 0\nvn 0 0 1\nf 1 2 3\n", True),
    "groups and materials": ("mtllib a.mtl\no thing\n" + TRI + "g top\nusemtl red\ns off\nf 1 2 3\nf 2 4 3\n", True),
    "extra vertex columns": (TRI.replace("\n", " 0.5 0.5 0.5\n") + "f 1 2 3\n", True),
    "scientific notation": ("v 1e-3 0 0\nv 1E+0 0 0\nv 0 1.5e0 0\nf 1 2 3\n", True),
    # left to the slow path: each is handled (or refused) there
    "quad": (TRI + "f 1 2 4 3\n", False),
    "negative indices": (TRI + "f -4 -3 -2\n", False),
    "comment after data": (TRI + "f 1 2 3 # a face\n", False),
    "crlf": ((TRI + "f 1 2 3\n").replace("\n", "\r\n"), False),
    "leading blanks": ("  " + TRI.replace("\n", "\n  ") + "f 1 2 3\n", False),
    "mixed separators": ("v 0 0 0\nv\t1 0 0\nv 0 1 0\nf 1 2 3\n", False),
}

BAD = {
    "repeated index": TRI + "f 1 2 2\n",
    "out of range": TRI + "f 1 2 9\n",
    "index 0": TRI + "f 0 1 2\n",
    "two coordinates": "v 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n",
    "a key inside the data": "v v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n",
    "non-numeric": "v 0 0 x\nv 1 0 0\nv 0 1 0\nf 1 2 3\n",
    "face of two": TRI + "f 1 2\n",
    "empty reference": TRI + "f 1 /2 3\n",
    "no vertices": "# nothing\nf 1 2 3\n",
}


def _load_slow(path, monkeypatch):
    with monkeypatch.context() as m:
        m.setattr(mobj, "read_obj_fast", lambda *a: None)
        return load_mesh(path, validate=False)


@pytest.mark.parametrize("name", list(CASES))
def test_fast_parse_equals_line_by_line(name, tmp_path, monkeypatch):
    text, fast_applies = CASES[name]
    p = tmp_path / "m.obj"
    p.write_bytes(text.encode())
    assert (mobj.read_obj_fast(str(p), p.read_bytes()) is not None) == fast_applies
    got, ref = load_mesh(p, validate=False), _load_slow(p, monkeypatch)
    assert got.vertices.dtype == ref.vertices.dtype and got.faces.dtype == ref.faces.dtype
    assert np.array_equal(got.vertices, ref.vertices)
    assert np.array_equal(got.faces, ref.faces)


@pytest.mark.parametrize("name", list(BAD))
def test_malformed_files_keep_their_messages(name, tmp_path, monkeypatch):
    p = tmp_path / "bad.obj"
    p.write_bytes(BAD[name].encode())
    with pytest.raises(MeshError) as fast:
        load_mesh(p)
    with pytest.raises(MeshError) as slow, monkeypatch.context() as m:
        m.setattr(mobj, "read_obj_fast", lambda *a: None)
        load_mesh(p)
    assert str(fast.value) == str(slow.value)
    assert str(p) in str(fast.value)


@pytest.mark.slow
def test_real_obj_files_take_the_fast_path(shared_data, monkeypatch):
    """The horse poses and the Meshlab-written bunny (a comment header) parse fast, identically."""
    for path in [shared_data("horse_poses") / "1.obj", shared_data("stanford_bunny") / "stanford-bunny.obj"]:
        assert mobj.read_obj_fast(str(path), path.read_bytes()) is not None
        got, ref = load_mesh(path, validate=False), _load_slow(path, monkeypatch)
        assert np.array_equal(got.vertices, ref.vertices) and np.array_equal(got.faces, ref.faces)
