"""ROIs of ``shapediffs explore --roi`` (and ``shapediffs export --roi``), read into masks on the base.

ROI syntax (repeatable option)
------------------------------
``ball:VERTEX:RADIUS[@SHAPE]``
    Geodesic ball (heat method) of ``RADIUS`` (mesh units) around the 0-based
    ``VERTEX`` of ``SHAPE`` (default: the base).
``vertices:FILE[@SHAPE]``
    0-based vertex indices of ``SHAPE`` (default: the base), whitespace or
    newline separated (``#`` comments allowed).

An ROI on a member is carried to the base by the member's correspondence
(``T: member -> base``: the base vertices hit by the ROI's vertices; a fuzzy
map is rounded to its most likely base vertex).
"""

from __future__ import annotations

from pathlib import Path

import click
import numpy as np

__all__ = ["parse_roi"]


def _p2p(corr, n):
    """A correspondence as an index array (``None`` -> ``None``; fuzzy -> most likely vertex)."""
    if corr is None:
        return None
    if hasattr(corr, "nnz") or np.ndim(corr) == 2:
        import scipy.sparse as sp

        P = sp.csr_matrix(corr)
        return np.asarray(P.argmax(axis=1)).ravel().astype(np.int64)
    return np.asarray(corr, dtype=np.int64)


# ---------------------------------------------------------------------------
# ROIs
# ---------------------------------------------------------------------------


def _read_indices(path) -> np.ndarray:
    p = Path(path)
    try:
        text = p.read_text()
    except OSError as exc:
        raise ValueError(f"{p}: cannot read the ROI vertex file ({exc.strerror or exc})") from None
    tokens = []
    for line in text.splitlines():
        line = line.split("#", 1)[0]
        tokens.extend(line.replace(",", " ").split())
    try:
        idx = np.array([int(t) for t in tokens], dtype=np.int64)
    except ValueError:
        raise ValueError(f"{p}: ROI vertex file must hold integer vertex indices (0-based)") from None
    if idx.size == 0:
        raise ValueError(f"{p}: the ROI vertex file is empty")
    return idx


def parse_roi(spec: str, coll) -> tuple[np.ndarray, dict]:
    """Turn one ``--roi`` spec into a mask on the base.

    Returns
    -------
    (mask (n_base,) bool array, info dict for the JSON output)
    """
    from ..analysis.roi import geodesic_ball, roi_on_base

    kind, sep, rest = spec.partition(":")
    if not sep or kind not in ("ball", "vertices"):
        raise click.BadParameter(
            f"{spec!r}: use ball:VERTEX:RADIUS[@SHAPE] or vertices:FILE[@SHAPE]", param_hint="--roi"
        )
    shape = coll.base
    if "@" in rest:
        rest, shape = rest.rsplit("@", 1)
        if shape not in coll.names:
            raise click.BadParameter(f"{spec!r}: no shape named {shape!r}", param_hint="--roi")
    mesh = coll.mesh(shape)
    base_mesh = coll.base_mesh()
    info = {"spec": spec, "shape": shape}
    if kind == "ball":
        v, sep, r = rest.partition(":")
        try:
            vertex, radius = int(v), float(r)
        except ValueError:
            raise click.BadParameter(
                f"{spec!r}: use ball:VERTEX:RADIUS (an integer vertex, a radius)", param_hint="--roi"
            ) from None
        if not 0 <= vertex < mesh.n_vertices:
            raise click.BadParameter(
                f"{spec!r}: vertex {vertex} outside 0..{mesh.n_vertices - 1} of {shape!r}", param_hint="--roi"
            )
        if not radius > 0:
            raise click.BadParameter(f"{spec!r}: the radius must be positive", param_hint="--roi")
        roi = geodesic_ball(mesh, vertex, radius)
        info.update(center=vertex, radius=radius)
    else:
        roi = _read_indices(rest)
        info.update(file=rest)
    corr = None if shape == coll.base else _p2p(coll.correspondence(shape), mesh.n_vertices)
    mask = roi_on_base(roi, base_mesh.n_vertices, correspondence=corr, n_member=mesh.n_vertices)
    info["n_roi_vertices"] = int(np.count_nonzero(roi) if roi.dtype == bool else np.unique(roi).size)
    info["n_base_vertices"] = int(mask.sum())
    return mask, info
