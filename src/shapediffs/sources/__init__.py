"""Reading a shape collection from disk: a folder of meshes or a manifest.

A *source* names the shapes of a collection (in order), the base shape and
how every shape corresponds to the base.  :func:`load_source` reads one and
returns a :class:`Source`; meshes and correspondence files are read lazily,
shape by shape (:meth:`Source.mesh`, :meth:`Source.correspondence`), so a
worker process only reads what it needs.

Folder
------
Every ``.off``, ``.obj``, ``.ply`` and ``.stl`` file of the folder (not of its
subfolders), sorted by name with numbers compared as numbers (``2.obj``
before ``10.obj``); the shape name is the file stem.  The correspondence is
``identical``: every mesh must have the base's vertex count and faces.

Manifest (TOML or YAML)
-----------------------
A ``.toml``, ``.yaml`` or ``.yml`` file; paths are relative to the manifest::

    correspondence = "template"   # identical (default) | p2p | template | fuzzy | estimate
    one_based = true              # index files count from 1 (.vts files do)
    base = "mesh052"              # default: the first shape
    map = "corres/{name}.vts"     # per-shape correspondence file (optional pattern)
    shapes = [                    # in order; strings are paths or glob patterns
        "mesh052.off",
        "mesh05[3-9].off",
        { name = "last", file = "mesh060.off", map = "corres/mesh060.vts" },
    ]

    [[maps]]                      # p2p only: pair maps, composed to the base
    from = "camel-gallop-02"
    to = "camel-gallop-01"
    file = "maps/2_to_1"

Top-level keys: ``shapes`` (required), ``base``, ``correspondence``,
``one_based``, ``map``, ``maps``, ``landmarks``, ``description``.  Shape
tables have ``file`` (required), ``name`` (default: the file stem), ``map``
and ``landmarks``.  Unknown keys are errors.

Correspondence kinds (``T: N -> base`` as in ``docs/conventions.md``)
---------------------------------------------------------------------
``identical``
    Same vertex order: every shape must have the same vertex count *and* the
    same face array as the base.  :meth:`Source.correspondence` gives ``None``.
``p2p``
    Text files of vertex indices, one line per vertex of the *from* shape
    giving its image vertex on the *to* shape (0-based unless ``one_based``).
    A shape's own ``map`` is a map to the base; ``maps`` entries are maps
    between any two shapes.  A shape's map to the base is composed along the
    shortest directed chain of maps (fewest files; ties by the order of the
    entries), e.g. ``4 -> 2 -> 3 -> 1``.
``template``
    Per-shape files where line ``k`` is the shape's vertex matching template
    point ``k`` (the ``.vts`` layout, set ``one_based = true`` for ``.vts``).
    Every shape, the base included, needs one, all with the same line count.
    ``T: N -> base``: a vertex of ``N`` matched to template points takes the
    base vertex of the first such point; an unmatched vertex takes the image
    of the nearest matched vertex of ``N`` (Euclidean distance between the
    vertex positions of ``N``, :class:`scipy.spatial.cKDTree`).
``fuzzy``
    A ``scipy.sparse.save_npz`` file per shape: an ``(n_shape, n_base)``
    row-stochastic matrix (row ``i``: a distribution over base vertices for
    vertex ``i`` of the shape).  The base's own file may be omitted (identity).
``estimate``
    No map files: each member's map to the base is estimated by
    :func:`shapediffs.matching.match` (base = source, member = target) when
    the differences are computed; :meth:`Source.correspondence` gives an
    :class:`~shapediffs.collection.Estimate`.  Optional landmarks: a
    per-shape file (``landmarks`` in a shape table, or a top-level pattern
    ``landmarks = "lm/{name}.txt"``) lists ``L`` vertices of that shape, one
    per line (0-based unless ``one_based``), in an order common to the
    collection: landmark ``j`` of a member matches landmark ``j`` of the base.
    When any member has landmarks the base needs a file too, with as many
    lines.  ``load_source(..., maps="estimate")`` (``--maps estimate``) turns
    any folder or manifest into this kind: its map files are then ignored.

Errors are :class:`SourceError` (a :class:`ValueError`) naming the file, the
fault and what to do.
"""

from __future__ import annotations

import os
from pathlib import Path

from ..correspondence import template_to_base
from .files import SourceError, file_sha256, natural_key, read_index_file
from .manifest import CORRESPONDENCES, folder_source, manifest_source
from .source import Source

__all__ = [
    "SourceError",
    "Source",
    "load_source",
    "CORRESPONDENCES",
    "MAPS",
    "MANIFEST_SUFFIXES",
    "file_sha256",
    "read_index_file",
    "template_to_base",
    "natural_key",
]

#: What ``maps=`` of :func:`load_source` (``--maps``) accepts: as the source says, or estimated.
MAPS = ("given", "estimate")
#: Suffixes read as manifests.
MANIFEST_SUFFIXES = (".toml", ".yaml", ".yml")


def load_source(path, *, base: str | None = None, maps: str = "given") -> Source:
    """Read a collection: a folder of meshes or a manifest (TOML / YAML).

    Parameters
    ----------
    path : path
        A folder (meshes, correspondence ``identical``) or a ``.toml`` /
        ``.yaml`` / ``.yml`` manifest (see the module docstring).
    base : str, optional
        Name of the base shape; overrides the manifest's ``base``
        (default: the first shape).
    maps : {"given", "estimate"}
        ``"given"``: the correspondence the folder (identical) or manifest
        names; ``"estimate"``: every member's map to the base is estimated
        (correspondence ``estimate``; a manifest's map files are ignored, its
        landmark files used).

    Returns
    -------
    Source

    Raises
    ------
    SourceError
        Missing or unreadable files, unknown keys, a base that is not a shape,
        p2p maps that do not reach the base, ...; the message names the file.
    """
    p = Path(os.fspath(path))
    if not p.exists():
        raise SourceError(f"{p}: not found (current directory: {os.getcwd()}); give a folder of meshes or a manifest")
    if maps not in MAPS:
        raise SourceError(f"maps={maps!r} is unknown; use one of {', '.join(MAPS)}")
    p = Path(os.path.abspath(p))  # workers of another process or machine open the same files
    if p.is_dir():
        src = folder_source(p, base)
        if maps == "estimate":
            src.correspondence_kind = "estimate"
        return src
    if p.suffix.lower() in MANIFEST_SUFFIXES:
        return manifest_source(p, base, estimate=maps == "estimate")
    raise SourceError(
        f"{p}: not a folder and not a manifest ({', '.join(MANIFEST_SUFFIXES)}); point SOURCE at a folder of "
        "meshes or at a collection manifest"
    )
