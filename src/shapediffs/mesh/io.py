"""Reading and writing OFF, OBJ, PLY and STL files."""

from __future__ import annotations

import io
import os
import warnings
from collections.abc import Callable
from pathlib import Path

import numpy as np

from .._atomic import atomic_open
from .core import Mesh
from .errors import MeshError, MeshWarning, plural
from .obj import read_obj
from .textparse import c_parse, check_face_range, parse_float_rows, strip_comments, triangulate

#: File suffixes understood by :func:`load_mesh` and :func:`save_mesh`.
SUPPORTED_SUFFIXES = (".off", ".obj", ".ply", ".stl")


#: Bytes that make a file need the line-by-line canonical form: comments, and line
#: ends other than ``\n`` (``str.splitlines`` also splits on these).
_OFF_ODD_BYTES = (b"#", b"\r", b"\x0b", b"\x0c", b"\x1c", b"\x1d", b"\x1e")


def _newlines(buf: bytes) -> np.ndarray:
    return np.flatnonzero(np.frombuffer(buf, dtype=np.uint8) == 10)


def _has_blank_line(buf: bytes, ends: np.ndarray) -> bool:
    """Whether a ``\n``-ended buffer has an empty or whitespace-only line."""
    if ends.size == 0:
        return False
    starts = np.r_[0, ends[:-1] + 1]
    if (ends == starts).any():
        return True
    first = np.frombuffer(buf, dtype=np.uint8)[starts]
    cand = np.flatnonzero((first == 32) | (first == 9))  # lines starting with a blank
    return any(not buf[starts[i] : ends[i]].strip() for i in cand)


def _off_canonical(data: bytes) -> tuple[bytes, np.ndarray, Callable[[int], int]]:
    """The OFF file as its data lines only, and where each came from.

    Returns ``(canon, ends, lineno)``: ``canon`` holds the non-blank lines with
    comments removed, each ended by ``\n`` (at the offsets ``ends``);
    ``lineno(i)`` is the 1-based line of the file that canonical line ``i``
    comes from.  An ASCII file with ``\n`` line ends, no comment and no blank
    line (the common case) is its own canonical form.
    """
    if data.isascii() and not any(b in data for b in _OFF_ODD_BYTES):
        trailing_blank = not data.endswith(b"\n") or data[-2:-1] == b"\n"
        canon = data.rstrip() + b"\n" if trailing_blank else data
        ends = _newlines(canon)
        if not _has_blank_line(canon, ends):
            return canon, ends, (lambda i: i + 1)
    text = data.decode("utf-8", errors="replace")
    lines = text.splitlines()
    if "#" in text:
        lines = strip_comments(lines)
    keep = [i for i, ln in enumerate(lines) if ln and not ln.isspace()]
    canon = "".join(lines[i] + "\n" for i in keep).encode("utf-8")
    return canon, _newlines(canon), (lambda i: keep[i] + 1)


def _off_header(path: str, first: list[str], second: list[str] | None) -> tuple[int, int, int]:
    """``(n_vertices, n_faces, n_header_lines)`` from the first two data lines' tokens."""
    kw = first[0]
    if not kw.upper().endswith("OFF"):
        raise MeshError(
            f"{path}: not an OFF file (first line {' '.join(first)[:40]!r}, "
            "expected 'OFF'); check the file or its suffix"
        )
    if "4" in kw or kw.startswith("n") or (len(first) > 1 and first[1].upper() == "BINARY"):
        raise MeshError(
            f"{path}: unsupported OFF variant {' '.join(first[:2])!r}; only ASCII "
            "3D OFF is supported -> convert the file (e.g. with meshio or MeshLab)"
        )
    rest, n_head = first[1:], 1
    if not rest:
        if second is None:
            raise MeshError(f"{path}: OFF header has no counts line; file truncated?")
        rest, n_head = second, 2
    try:
        nv, nf = int(rest[0]), int(rest[1])
    except (ValueError, IndexError):
        raise MeshError(
            f"{path}: OFF counts line {' '.join(rest)!r} should be "
            "'<n_vertices> <n_faces> <n_edges>'; the file is malformed"
        ) from None
    if nv < 0 or nf < 0:
        raise MeshError(f"{path}: OFF header has negative counts ({nv}, {nf})")
    return nv, nf, n_head


def _read_off(path: str, data: bytes) -> tuple[np.ndarray, np.ndarray]:
    """Vertices ``(n, 3)`` and triangles ``(m, 3)`` of an ASCII OFF file.

    The data lines (:func:`_off_canonical`) are the header, ``nv`` vertex lines
    and ``nf`` face lines; each block gets one C parse, and only when that does
    not give the expected array is it read line by line, for a message naming
    the line.
    """
    canon, ends, lineno = _off_canonical(data)
    if ends.size == 0:
        raise MeshError(f"{path}: file is empty; expected an OFF mesh")

    def line(i):
        return canon[(ends[i - 1] + 1 if i else 0) : ends[i]].decode("utf-8")

    nv, nf, pos = _off_header(path, line(0).split(), line(1).split() if ends.size > 1 else None)
    n_data = ends.size - pos
    if n_data < nv + nf:
        raise MeshError(
            f"{path}: file truncated: header declares {nv} vertices and {nf} faces "
            f"but only {n_data} data lines follow -> re-export the file"
        )
    if n_data > nv + nf:
        warnings.warn(
            f"{path}: ignored {n_data - nv - nf} line(s) after the {nf} faces declared in the OFF header",
            MeshWarning,
            stacklevel=3,
        )

    def block(i, j):  # canonical lines i .. j - 1
        return canon[int(ends[i - 1]) + 1 : int(ends[j - 1]) + 1] if j > i else b""

    vblock, fblock = block(pos, pos + nv), block(pos + nv, pos + nv + nf)
    v = c_parse(vblock, np.float64) if nv else np.empty((0, 3))
    if v is None or v.shape[0] != nv or v.shape[1] < 3:
        vlines = vblock.decode("utf-8").splitlines()
        v = parse_float_rows(vlines, lambda k: lineno(pos + k), path, "vertex")
    v = v[:, :3]
    if nf == 0:
        return v, np.empty((0, 3), dtype=np.int64)
    flineno = lambda k: lineno(pos + nv + k)  # noqa: E731
    arr = c_parse(fblock, np.int64)
    if arr is not None and arr.shape == (nf, 4) and (arr[:, 0] == 3).all():
        f = arr[:, 1:]
        rep = (f[:, 0] == f[:, 1]) | (f[:, 1] == f[:, 2]) | (f[:, 0] == f[:, 2])
        if not rep.any():  # repeated indices -> the precise per-line message
            check_face_range(f, flineno, path, nv, 0)
            return v, np.ascontiguousarray(f)
    polys = []
    for k, ln in enumerate(fblock.decode("utf-8").splitlines()):
        tok = ln.split()
        try:
            cnt = int(tok[0])
            if len(tok) < cnt + 1:
                raise ValueError
            polys.append([int(t) for t in tok[1 : cnt + 1]])
        except ValueError:
            raise MeshError(
                f"{path}: line {flineno(k)}: face {k} is not '<count> <i1> <i2> ...' "
                f"with integer indices ({ln.strip()[:60]!r}); the file is malformed"
            ) from None
    return v, triangulate(polys, flineno, path, nv, 0)


def _ply_header_counts(data: bytes) -> dict[str, int]:
    end = data.find(b"end_header")
    counts: dict[str, int] = {}
    if end < 0:
        return counts
    for ln in data[:end].decode("ascii", errors="replace").splitlines():
        tok = ln.split()
        if len(tok) == 3 and tok[0] == "element":
            try:
                counts[tok[1]] = int(tok[2])
            except ValueError:
                pass
    return counts


def _trimesh_load(path: str, data: bytes, file_type: str):
    import trimesh

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            m = trimesh.load(io.BytesIO(data), file_type=file_type, process=False, force="mesh")
    except Exception as exc:
        raise MeshError(
            f"{path}: could not parse {file_type.upper()} file ({type(exc).__name__}: "
            f"{exc}); check that the file is a valid {file_type.upper()} mesh"
        ) from exc
    if not hasattr(m, "faces") or not hasattr(m, "vertices"):
        raise MeshError(
            f"{path}: {file_type.upper()} file holds no triangle mesh "
            f"(got {type(m).__name__}); a triangle mesh is needed"
        )
    v = np.asarray(m.vertices, dtype=np.float64)
    f = np.asarray(m.faces, dtype=np.int64).reshape(-1, 3)
    return v, f


def _read_ply(path: str, data: bytes) -> tuple[np.ndarray, np.ndarray]:
    if not data.startswith(b"ply"):
        raise MeshError(f"{path}: not a PLY file (no 'ply' magic); check the file")
    counts = _ply_header_counts(data)
    v, f = _trimesh_load(path, data, "ply")
    nv, nf = counts.get("vertex"), counts.get("face", 0)
    if nv is not None and nv > 0 and nf == 0:
        raise MeshError(
            f"{path}: PLY has {plural(nv, 'vertex')} but no faces (a point cloud?); a triangle mesh is needed"
        )
    if nv is not None and v.shape[0] != nv:
        raise MeshError(
            f"{path}: PLY header declares {nv} vertices but {v.shape[0]} were read; "
            "the file may be corrupt -> re-export it"
        )
    if f.shape[0] < nf:
        raise MeshError(
            f"{path}: PLY header declares {nf} faces but only {f.shape[0]} triangles "
            "were read: some faces have fewer than 3 vertices (cannot be "
            "triangulated) -> remove them"
        )
    return v, f


def _is_binary_stl(data: bytes) -> bool:
    """Whether ``data`` is a binary STL: an 80-byte header, a triangle count ``n`` and ``50 n`` bytes."""
    return len(data) >= 84 and len(data) == 84 + 50 * int.from_bytes(data[80:84], "little")


def _read_stl(path: str, data: bytes) -> tuple[np.ndarray, np.ndarray]:
    if not _is_binary_stl(data) and not data.isascii():
        # ASCII STL: only the solid's name may hold other bytes (Latin-1, ...); trimesh would guess
        # their encoding with an optional module, so they are replaced here (numbers are ASCII)
        data = data.decode("utf-8", errors="replace").encode("ascii", errors="replace")
    v, f = _trimesh_load(path, data, "stl")
    if v.shape[0] == 0 or f.shape[0] == 0:
        raise MeshError(
            f"{path}: no triangles could be read from this STL file; check that it "
            "is a valid (ASCII or binary) STL mesh"
        )
    # Merge exactly coincident corners, numbering vertices by first appearance.
    v = v + 0.0  # -0.0 -> 0.0 so that signed zeros merge
    _, first, inv = np.unique(v, axis=0, return_index=True, return_inverse=True)
    rank = np.empty(len(first), dtype=np.int64)
    rank[np.argsort(first, kind="stable")] = np.arange(len(first))
    verts = v[np.sort(first)]
    faces = rank[inv.reshape(-1)][f]
    return verts, faces


READERS: dict[str, Callable[[str, bytes], tuple[np.ndarray, np.ndarray]]] = {
    ".off": _read_off,
    ".obj": read_obj,
    ".ply": _read_ply,
    ".stl": _read_stl,
}


def header_counts(path) -> tuple[int, int] | None:
    """``(n_vertices, n_faces)`` declared by the header of an OFF or PLY file, read from its
    first bytes only; ``None`` for other formats, or when the header does not say (the file is
    then checked when it is loaded)."""
    p = os.fspath(path)
    suffix = Path(p).suffix.lower()
    if suffix not in (".off", ".ply"):
        return None
    try:
        with open(p, "rb") as fh:
            head = fh.read(1 << 16)
    except OSError:
        return None
    if suffix == ".ply":
        counts = _ply_header_counts(head)
        return (counts["vertex"], counts.get("face", 0)) if "vertex" in counts else None
    lines = [ln.split("#", 1)[0].split() for ln in head.decode("ascii", errors="replace").splitlines()[:64]]
    lines = [t for t in lines if t]
    try:
        nv, nf, _ = _off_header(p, lines[0], lines[1] if len(lines) > 1 else None)
    except (MeshError, IndexError):
        return None
    return nv, nf


def checked_suffix(path: str, action: str) -> str:
    suf = Path(path).suffix.lower()
    if suf not in SUPPORTED_SUFFIXES:
        raise MeshError(
            f"{path}: cannot {action} {suf or 'files without a suffix'!r}: "
            f"supported formats are {', '.join(SUPPORTED_SUFFIXES)} (chosen by "
            "suffix) -> convert the file or rename it with the right suffix"
        )
    return suf


def load_mesh(path, name=None, *, validate=True, data: bytes | None = None) -> Mesh:
    """Read a triangle mesh from an OFF, OBJ, PLY or STL file.

    Parameters
    ----------
    path : str or path-like
        File to read; the format is chosen by the suffix (case-insensitive).
    name : str, optional
        Mesh name; default: the file stem.
    validate : bool, default True
        See :class:`Mesh`.
    data : bytes, optional
        The file's content, already read: parsed instead of reading ``path``
        (which then only gives the format, the default name and the messages),
        so that a caller can hash exactly the bytes that are parsed.

    Returns
    -------
    Mesh
        ``vertices`` (n, 3) in file order, ``faces`` (m, 3) 0-based.

    Raises
    ------
    MeshError
        File missing, unreadable or malformed, unsupported suffix, or any
        fatal fault of :func:`check_mesh`; the message names the file.

    Warns
    -----
    MeshWarning
        Non-manifold or disconnected meshes (see :func:`check_mesh`).

    Notes
    -----
    * OFF (ASCII; 0-based) and OBJ (1-based, negative relative indices and
      ``v/vt/vn`` references accepted) are parsed here so that every vertex
      line becomes one vertex, in file order: nothing is merged, dropped or
      reordered. Polygons are fan-triangulated in place (triangles of one
      polygon stay consecutive, in file order); a face with fewer than 3
      vertices or a repeated index raises :class:`MeshError`. OBJ texture
      coordinates, normals, groups and materials are ignored. Extra OFF
      columns (vertex / face colours) are ignored.
    * PLY is read by trimesh with ``process=False`` (vertex order kept); the
      header counts are checked so that dropped vertices or faces are
      detected.
    * STL stores separate triangles: exactly coincident corners are merged
      and vertices are numbered by first appearance in the file. Binary STL
      is float32.
    """
    spath = os.fspath(path)
    suf = checked_suffix(spath, "read")
    p = Path(spath)
    if data is not None:
        if not isinstance(data, (bytes, bytearray, memoryview)):
            raise TypeError(f"data must be the file's bytes, got {type(data).__name__}")
        data = bytes(data)
    elif not p.exists():
        raise MeshError(f"{spath}: file not found (current directory: {os.getcwd()}); check the path")
    elif p.is_dir():
        raise MeshError(f"{spath}: is a directory, not a mesh file")
    else:
        try:
            data = p.read_bytes()
        except OSError as exc:
            raise MeshError(f"{spath}: cannot read file ({exc.strerror or exc}); check permissions") from exc
    if not data.strip():
        raise MeshError(f"{spath}: file is empty (0 bytes of mesh data)")
    v, f = READERS[suf](spath, data)
    return Mesh(v, f, name, source=spath, validate=validate)


def _fmt_rows(a: np.ndarray, prefix: str, conv=repr) -> str:
    vals = list(map(conv, a.ravel().tolist()))
    k = a.shape[1]
    return "".join(prefix + " ".join(vals[i : i + k]) + "\n" for i in range(0, len(vals), k))


def _write_off(mesh: Mesh, fh) -> None:
    fh.write(f"OFF\n{mesh.n_vertices} {mesh.n_faces} 0\n".encode())
    fh.write(_fmt_rows(mesh.vertices, "").encode())
    fh.write(_fmt_rows(mesh.faces, "3 ", str).encode())


def _write_obj(mesh: Mesh, fh) -> None:
    fh.write(f"# shapediffs: {mesh.n_vertices} vertices, {mesh.n_faces} faces\n".encode())
    fh.write(_fmt_rows(mesh.vertices, "v ").encode())
    fh.write(_fmt_rows(mesh.faces + 1, "f ", str).encode())


def _write_ply(mesh: Mesh, fh) -> None:
    if mesh.n_vertices >= 2**31:
        raise MeshError(f"{mesh.name}: too many vertices for PLY int32 indices")
    header = (
        "ply\nformat binary_little_endian 1.0\ncomment written by shapediffs\n"
        f"element vertex {mesh.n_vertices}\n"
        "property double x\nproperty double y\nproperty double z\n"
        f"element face {mesh.n_faces}\n"
        "property list uchar int vertex_indices\nend_header\n"
    )
    fh.write(header.encode("ascii"))
    fh.write(np.ascontiguousarray(mesh.vertices, dtype="<f8").tobytes())
    rec = np.empty(mesh.n_faces, dtype=[("n", "u1"), ("i", "<i4", (3,))])
    rec["n"] = 3
    rec["i"] = mesh.faces
    fh.write(rec.tobytes())


def _write_stl(mesh: Mesh, fh) -> None:
    data = mesh.to_trimesh().export(file_type="stl")
    fh.write(data)


WRITERS: dict[str, Callable[[Mesh, object], None]] = {
    ".off": _write_off,
    ".obj": _write_obj,
    ".ply": _write_ply,
    ".stl": _write_stl,
}


def save_mesh(mesh: Mesh, path) -> None:
    """Write a mesh to a file; the format is chosen by the suffix.

    Parameters
    ----------
    mesh : Mesh
    path : str or path-like
        Target file (``.off``, ``.obj``, ``.ply`` or ``.stl``). Its directory
        must exist. An existing file is replaced.

    Raises
    ------
    MeshError
        Unsupported suffix or missing directory.
    OSError
        If writing fails (disk full, permissions); the target is untouched.

    Notes
    -----
    The write is atomic (:func:`shapediffs._atomic.atomic_path`): data go to a
    temporary file in the target directory, which is flushed, fsynced and then
    moved over the target with :func:`os.replace`. On any error the temporary
    file is removed and a pre-existing target is left unchanged.

    OFF and OBJ coordinates are written with ``repr`` precision and PLY as
    binary float64, so loading returns identical arrays. STL (binary) stores
    float32 corners without shared vertices; loading merges coincident
    corners, so vertex order is not preserved through STL.
    """
    if not isinstance(mesh, Mesh):
        raise TypeError(f"save_mesh needs a Mesh, got {type(mesh).__name__}")
    spath = os.fspath(path)
    suf = checked_suffix(spath, "write")
    target = Path(spath)
    parent = target.parent
    if not parent.is_dir():
        raise MeshError(f"{spath}: directory {str(parent)!r} does not exist; create it first")
    with atomic_open(target, "wb") as fh:
        WRITERS[suf](mesh, fh)
