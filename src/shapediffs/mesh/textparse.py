"""Text parsing shared by the OFF and OBJ readers: one C parse of a block of rows, with a
line-by-line fallback that words the error (file, line, what is wrong)."""

from __future__ import annotations

import io
import warnings

import numpy as np

from .errors import MeshError, plural


def strip_comments(lines: list[str]) -> list[str]:
    return [ln.split("#", 1)[0] if "#" in ln else ln for ln in lines]


def loadtxt_rows(lines: list[str], dtype) -> np.ndarray | None:
    """Fast C parse of whitespace separated rows; None if rows are ragged or
    a token does not parse (the caller then parses line by line for a precise
    message)."""
    if not lines:
        return None
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return np.loadtxt(io.StringIO("\n".join(lines)), dtype=dtype, ndmin=2)
    except ValueError:
        return None


def parse_float_rows(lines, lineno, path, what) -> np.ndarray:
    """Rows of >= 3 floats; first three columns kept."""
    arr = loadtxt_rows(lines, np.float64)
    if arr is not None and arr.shape[1] >= 3 and arr.shape[0] == len(lines):
        return arr[:, :3]
    out = np.empty((len(lines), 3))
    for k, ln in enumerate(lines):
        tok = ln.split()
        if len(tok) < 3:
            raise MeshError(
                f"{path}: line {lineno(k)}: {what} {k} has {len(tok)} coordinates, "
                "expected 3; the file is malformed or truncated"
            )
        try:
            out[k] = [float(t) for t in tok[:3]]
        except ValueError:
            raise MeshError(
                f"{path}: line {lineno(k)}: {what} {k} has a non-numeric coordinate "
                f"({ln.strip()!r}); the file is malformed"
            ) from None
    return out


def triangulate(polys, lineno, path, n, base) -> np.ndarray:
    """Fan-triangulate polygons (lists of 0-based ints) with checks.

    ``base`` is 0 for OFF and 1 for OBJ (only used to print indices as they
    appear in the file).
    """
    tris = []
    for k, poly in enumerate(polys):
        if len(poly) < 3:
            raise MeshError(
                f"{path}: line {lineno(k)}: face {k} has {len(poly)} vertices; a face "
                "needs at least 3 (cannot be triangulated) -> remove it"
            )
        if len(set(poly)) != len(poly):
            raise MeshError(
                f"{path}: line {lineno(k)}: face {k} repeats a vertex index "
                f"({[i + base for i in poly]}); cannot be triangulated -> remove or "
                "repair this face"
            )
        for i in poly:
            if i < 0 or i >= n:
                raise MeshError(
                    f"{path}: line {lineno(k)}: face {k} refers to vertex {i + base}, "
                    f"but the file has {plural(n, 'vertex')} (indices are "
                    f"{base}-based here) -> repair the face indices"
                )
        p0 = poly[0]
        tris.extend((p0, poly[j], poly[j + 1]) for j in range(1, len(poly) - 1))
    return np.asarray(tris, dtype=np.int64).reshape(-1, 3)


def check_face_range(f, lineno, path, n, base):
    if f.size == 0 or (f.min() >= 0 and f.max() < n):
        return
    bad = (f < 0) | (f >= n)
    if bad.any():
        k = int(np.flatnonzero(bad.any(axis=1))[0])
        i = int(f[k][bad[k]][0])
        raise MeshError(
            f"{path}: line {lineno(k)}: face {k} refers to vertex {i + base}, but "
            f"the file has {plural(n, 'vertex')} (indices are {base}-based here) "
            "-> repair the face indices"
        )


def c_parse(block: bytes, dtype) -> np.ndarray | None:
    """One C parse of whitespace-separated rows; None if ragged or a token does not parse."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return np.loadtxt(io.StringIO(block.decode("utf-8")), dtype=dtype, ndmin=2)
    except ValueError:
        return None
