"""Reading OBJ files: a vectorised parse of the common files, the line-by-line one for the rest."""

from __future__ import annotations

import numpy as np

from .errors import MeshError
from .textparse import c_parse, check_face_range, loadtxt_rows, parse_float_rows, strip_comments, triangulate

#: Line ends other than ``\n`` (``str.splitlines`` splits on these too): the OBJ slow path.
_OBJ_ODD_BYTES = (b"\r", b"\x0b", b"\x0c", b"\x1c", b"\x1d", b"\x1e")


def _obj_block(data: bytes, starts: np.ndarray, ends: np.ndarray, idx: np.ndarray, key: bytes) -> bytes:
    """The lines ``idx`` (ascending) of ``data``, each without its two-byte ``key`` (``b"v "``),
    joined and ``\n``-ended; one slice and one ``replace`` per run of consecutive lines (a single
    left-to-right pass, so a key is only removed where it opens a line of the file)."""
    brk = np.flatnonzero(np.diff(idx) != 1)
    firsts, lasts = np.r_[idx[0], idx[brk + 1]], np.r_[idx[brk], idx[-1]]
    nl_key = b"\n" + key
    runs = zip(starts[firsts].tolist(), (ends[lasts] + 1).tolist(), strict=True)
    return b"".join(data[a:z].replace(nl_key, b"\n")[2:] for a, z in runs)


def _cut_at_slashes(block: bytes) -> bytes:
    """Every whitespace-separated token cut at its first ``/`` (``3/1/2`` -> ``3``), vectorised."""
    a = np.frombuffer(block, dtype=np.uint8)
    slash = a == 47
    event = slash | (a == 32) | (a == 9) | (a == 10)
    last = np.maximum.accumulate(np.where(event, np.arange(a.size), -1))  # last slash or blank so far
    drop = (last >= 0) & slash[np.maximum(last, 0)]
    return a[~drop].tobytes()


def read_obj_fast(path: str, data: bytes) -> tuple[np.ndarray, np.ndarray] | None:
    """The common OBJ in a few vectorised passes, or None for :func:`read_obj`'s line-by-line path.

    Taken for ASCII files with ``\n`` line ends, comments only as whole lines, no line opened by a blank, one
    separator after every ``v`` / ``f`` key, triangle faces with positive indices (``v/vt/vn``
    references allowed) and no repeated index; the parse is the same as the slow path's
    (one C parse of the vertex and of the face lines). Anything else, and any parse that does
    not give the expected arrays, is left to the slow path, which words the errors.
    """
    if not data.isascii() or any(b in data for b in _OBJ_ODD_BYTES):
        return None
    if data[:1].isspace() or b"\n " in data or b"\n\t" in data:
        return None
    if not data.endswith(b"\n"):
        data = data + b"\n"
    a = np.frombuffer(data + b"\n", dtype=np.uint8)  # one spare byte: a[start + 1] always exists
    ends = np.flatnonzero(a[:-1] == 10)
    starts = np.r_[0, ends[:-1] + 1]
    first, second = a[starts], a[starts + 1]
    hashes = np.flatnonzero(a == 35)
    if hashes.size and not (first[np.searchsorted(ends, hashes)] == 35).all():  # a comment after data
        return None
    blocks = []
    for letter in (b"v", b"f"):
        on = first == ord(letter)
        sp_, tab = on & (second == 32), on & (second == 9)
        if sp_.any() and tab.any():  # mixed separators: the slow path
            return None
        idx = np.flatnonzero(sp_ | tab)
        key = letter + (b"\t" if tab.any() else b" ")
        blocks.append((idx, _obj_block(data, starts, ends, idx, key) if idx.size else b""))
    (vidx, vblock), (fidx, fblock) = blocks
    if not vidx.size:
        return None
    v = c_parse(vblock, np.float64)
    if v is None or v.shape[0] != vidx.size or v.shape[1] < 3:
        return None
    v = np.ascontiguousarray(v[:, :3])
    if not fidx.size:
        return v, np.empty((0, 3), dtype=np.int64)
    if b"-" in fblock:
        return None
    if b"/" in fblock:
        fblock = _cut_at_slashes(fblock)
    arr = c_parse(fblock, np.int64)
    if arr is None or arr.shape != (fidx.size, 3):
        return None
    f = arr - 1
    if ((f[:, 0] == f[:, 1]) | (f[:, 1] == f[:, 2]) | (f[:, 0] == f[:, 2])).any():
        return None
    check_face_range(f, lambda k: int(fidx[k]) + 1, path, v.shape[0], 1)
    return v, np.ascontiguousarray(f)


def read_obj(path: str, data: bytes) -> tuple[np.ndarray, np.ndarray]:
    """Vertices ``(n, 3)`` and triangles ``(m, 3)`` (0-based) of the OBJ file ``path`` whose bytes are ``data``.

    :func:`read_obj_fast` when it applies; else every line is read: ``v`` lines in file order,
    ``f`` lines with ``v/vt/vn`` references and negative (relative) indices, polygons
    fan-triangulated; a malformed line raises :class:`MeshError` naming the file and the line.
    """
    fast = read_obj_fast(path, data)
    if fast is not None:
        return fast
    text = data.decode("utf-8", errors="replace")
    lines = text.splitlines()
    if "#" in text:
        lines = strip_comments(lines)
    if "\n " in text or "\n\t" in text or text[:1].isspace():
        lines = [ln.lstrip() for ln in lines]
    vidx, fidx = [], []
    for i, ln in enumerate(lines):
        key = ln[:2]
        if key == "v " or key == "v\t":
            vidx.append(i)
        elif key == "f " or key == "f\t":
            fidx.append(i)
    vlines = [lines[i][2:] for i in vidx]
    flines = [lines[i][2:] for i in fidx]
    if not vlines:
        raise MeshError(f"{path}: no vertices ('v' lines) found; not an OBJ mesh?")
    v = parse_float_rows(vlines, lambda k: vidx[k] + 1, path, "vertex")
    nv = v.shape[0]
    if not flines:
        return v, np.empty((0, 3), dtype=np.int64)
    flineno = lambda k: fidx[k] + 1  # noqa: E731
    block_has = lambda s: any(s in ln for ln in flines)  # noqa: E731
    if not block_has("-"):
        fl = flines
        if block_has("/"):
            fl = [" ".join(t.split("/", 1)[0] for t in ln.split()) for ln in flines]
        arr = loadtxt_rows(fl, np.int64)
        if arr is not None and arr.shape == (len(fl), 3):
            f = arr - 1
            rep = (f[:, 0] == f[:, 1]) | (f[:, 1] == f[:, 2]) | (f[:, 0] == f[:, 2])
            if not rep.any():
                check_face_range(f, flineno, path, nv, 1)
                return v, np.ascontiguousarray(f)
    # general path: polygons, negative (relative) indices, odd tokens
    vpos = np.searchsorted(np.asarray(vidx), np.asarray(fidx))  # vertices so far
    polys = []
    for k, ln in enumerate(flines):
        poly = []
        for t in ln.split():
            s = t.split("/", 1)[0]
            try:
                i = int(s)
            except ValueError:
                raise MeshError(
                    f"{path}: line {flineno(k)}: face {k} has a non-integer vertex "
                    f"reference {t!r}; the file is malformed"
                ) from None
            if i == 0:
                raise MeshError(
                    f"{path}: line {flineno(k)}: face {k} uses vertex index 0, but "
                    "OBJ indices are 1-based -> repair the face indices"
                )
            poly.append(i - 1 if i > 0 else int(vpos[k]) + i)
        polys.append(poly)
    return v, triangulate(polys, flineno, path, nv, 1)
