"""Index files and hashing for collection sources: :class:`SourceError`, natural sort, SHA-256, index files."""

from __future__ import annotations

import hashlib
import re
from pathlib import Path

import numpy as np


class SourceError(ValueError):
    """A collection source (folder, manifest or one of its files) cannot be used.

    The message names the file, the fault and what to do about it.
    """


def natural_key(name: str):
    """Sort key comparing digit runs as numbers: ``"2" < "10"``, ``"a9" < "a10"``."""
    return [(0, int(t), t) if t.isdigit() else (1, 0, t) for t in re.split(r"(\d+)", name) if t != ""]


def file_sha256(path) -> str:
    """SHA-256 hex digest of a file's bytes."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


# ---------------------------------------------------------------------------
# index files
# ---------------------------------------------------------------------------


def read_index_file(
    path,
    *,
    n_lines: int | None,
    n_range: int,
    one_based: bool = False,
    what: str = "index file",
    fix_lines: str = "",
    digests: dict | None = None,
) -> np.ndarray:
    """Read a text file of vertex indices, one per line, and validate it.

    Lines starting with ``#`` are comments and are skipped (so is a trailing
    ``# ...`` after an index); messages give line numbers in the file.

    Parameters
    ----------
    path : path
    n_lines : int or None
        Required number of indices (``None``: any).
    n_range : int
        Indices must address ``0 .. n_range - 1`` (after the 1-based shift).
    one_based : bool
        The file counts from 1.
    what : str
        Description used in messages (e.g. ``"map camel-02 -> camel-01"``).
    fix_lines : str
        What to say when the line count is wrong.
    digests : dict, optional
        Gets ``str(path)`` -> SHA-256 of exactly the bytes parsed (the file is read once).

    Returns
    -------
    (n,) int64 array, 0-based.
    """
    path = Path(path)
    if not path.is_file():
        raise SourceError(f"{path}: {what}: file not found; check the path in the manifest")
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise SourceError(f"{path}: {what}: cannot read the file ({exc.strerror or exc})") from None
    if digests is not None:
        digests[str(path)] = hashlib.sha256(data).hexdigest()
    raw = data.decode("utf-8", errors="replace").splitlines()
    while raw and not raw[-1].split("#", 1)[0].strip():
        raw.pop()
    linenos = [k + 1 for k, ln in enumerate(raw) if not ln.lstrip().startswith("#")]
    lines = [raw[k - 1].split("#", 1)[0].strip() for k in linenos]
    if any(not ln for ln in lines):
        k = linenos[lines.index("")]
        raise SourceError(f"{path}: {what}: line {k} is empty; expected one vertex index per line")
    try:
        idx = np.array(lines, dtype=np.int64) if lines else np.empty(0, dtype=np.int64)
    except (ValueError, OverflowError):
        for k, ln in zip(linenos, lines, strict=False):
            tok = ln.split()
            ok = len(tok) == 1
            if ok:
                try:
                    v = float(tok[0])
                    ok = v == int(v) and -(2**62) < v < 2**62
                except (ValueError, OverflowError):
                    ok = False
            if not ok:
                raise SourceError(
                    f"{path}: {what}: line {k} is {ln[:40]!r}, not one integer vertex index"
                    + (" (far too large)" if len(tok) == 1 and tok[0].lstrip("+-").isdigit() else "")
                    + "; the file must hold one index per line"
                ) from None
        idx = np.array([int(float(ln)) for ln in lines], dtype=np.int64)
    if n_lines is not None and idx.size != n_lines:
        raise SourceError(
            f"{path}: {what}: has {idx.size} lines, expected {n_lines}"
            + (f" ({fix_lines})" if fix_lines else "")
            + "; is it the right file for this shape?"
        )
    if idx.size == 0:
        raise SourceError(f"{path}: {what}: file is empty")
    lo, hi = int(idx.min()), int(idx.max())
    if one_based:
        if lo == 0:
            raise SourceError(
                f"{path}: {what}: contains index 0 but one_based = true; the file looks 0-based -> "
                "set one_based = false in the manifest"
            )
        if lo < 1 or hi > n_range:
            bad = int(np.flatnonzero((idx < 1) | (idx > n_range))[0])
            raise SourceError(
                f"{path}: {what}: line {linenos[bad]} is {idx[bad]}, outside 1..{n_range} (1-based vertex "
                "indices of the image shape); is the file meant for another mesh?"
            )
        return idx - 1
    if lo < 0 or hi >= n_range:
        bad = int(np.flatnonzero((idx < 0) | (idx >= n_range))[0])
        if hi == n_range and lo >= 1:
            raise SourceError(
                f"{path}: {what}: line {linenos[bad]} is {idx[bad]} == the vertex count {n_range} and no index "
                "is 0: the file looks 1-based -> set one_based = true in the manifest"
            )
        raise SourceError(
            f"{path}: {what}: line {linenos[bad]} is {idx[bad]}, outside 0..{n_range - 1} (0-based vertex indices "
            "of the image shape); is the file meant for another mesh?"
        )
    return idx
