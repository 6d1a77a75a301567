"""Write a collection manifest from a folder of meshes and a map-file pattern.

:func:`make_manifest` lists a folder's meshes (a glob pattern, natural name
order) and their correspondence files, and :func:`write_manifest` writes the
result as TOML (or YAML) that :func:`shapediffs.sources.load_source` reads
back; paths in the manifest are relative to the manifest itself, so it can be
written anywhere (e.g. under ``build/``) and still find the data.

Correspondence files, given as patterns relative to the folder:

``map="corres/{name}.vts"``
    One file per shape (``{name}``: the file stem). ``.vts`` files are
    template correspondences counted from 1; ``.npz`` files fuzzy maps; any
    other suffix a point-to-point map to the base (0-based).
``pairs="maps/{from}_to_{to}"``
    Point-to-point maps between pairs of shapes, composed to the base. A
    ``{from}`` / ``{to}`` field matches a shape's name, or the number in it
    (``2`` matches ``camel-gallop-02``).
"""

from __future__ import annotations

import glob
import os
import re
from pathlib import Path

from ._atomic import atomic_open
from .mesh import SUPPORTED_SUFFIXES
from .sources import SourceError, natural_key

__all__ = ["make_manifest", "write_manifest"]


def _rel(path: Path, start: Path) -> str:
    return Path(os.path.relpath(os.path.abspath(path), os.path.abspath(start))).as_posix()


def _shape_of(token: str, names: list, where: str) -> str:
    if token in names:
        return token
    if token.isdigit():
        hits = [n for n in names if (m := re.findall(r"\d+", n)) and int(m[-1]) == int(token)]
        if len(hits) == 1:
            return hits[0]
        if len(hits) > 1:
            raise SourceError(
                f"{where}: number {token} matches several shapes ({', '.join(hits[:4])}); "
                "name the shapes in the map files instead"
            )
    raise SourceError(
        f"{where}: {token!r} is not a shape name (nor the number in one); shapes: "
        f"{', '.join(names[:6])}{'...' if len(names) > 6 else ''}"
    )


def make_manifest(
    folder,
    out,
    *,
    shapes=("*",),
    map: str | None = None,
    pairs: str | None = None,
    correspondence: str | None = None,
    one_based: bool | None = None,
    base: str | None = None,
) -> dict:
    """A manifest (as a dict) for the meshes of ``folder``, with paths relative to ``out``'s folder.

    Parameters
    ----------
    folder : path
        Where the meshes are.
    out : path
        Where the manifest will be written (only its folder matters here).
    shapes : str or sequence of str
        Glob patterns of the mesh files inside ``folder`` (default: all of
        ``.off/.obj/.ply/.stl``): the shapes in the order of the patterns,
        each pattern's matches in natural name order.
    map : str, optional
        Per-shape correspondence file pattern, relative to ``folder``, with
        ``{name}`` (the file stem).
    pairs : str, optional
        Pairwise p2p map pattern, relative to ``folder``, with ``{from}`` and ``{to}``.
    correspondence : str, optional
        Default: ``"template"`` for ``.vts`` maps, ``"fuzzy"`` for ``.npz``,
        ``"p2p"`` for other map files or ``pairs``, ``"identical"`` without maps.
    one_based : bool, optional
        Default: true for ``.vts`` files.
    base : str, optional
        Name of the base shape (default: the first).
    """
    folder = Path(os.fspath(folder))
    if not folder.is_dir():
        raise SourceError(f"{folder}: not a folder; give the folder that holds the meshes")
    if map is not None and pairs is not None:
        raise SourceError("give either a per-shape map pattern or a pairs pattern, not both")
    root = Path(os.fspath(out)).parent
    files = []
    for pattern in [shapes] if isinstance(shapes, str) else list(shapes):
        hits = [Path(f) for f in glob.glob(str(folder / pattern))]
        hits = sorted(
            (f for f in hits if f.suffix.lower() in SUPPORTED_SUFFIXES and f.is_file()),
            key=lambda f: natural_key(f.name),
        )
        if not hits:
            raise SourceError(f"{folder}: no mesh file ({', '.join(SUPPORTED_SUFFIXES)}) matches {pattern!r}")
        files += [f for f in hits if f not in files]
    names = [f.stem for f in files]
    if correspondence is None:
        suffix = Path(map).suffix.lower() if map else ""
        correspondence = (
            "template"
            if suffix == ".vts"
            else "fuzzy"
            if suffix == ".npz"
            else "p2p"
            if (map or pairs)
            else "identical"
        )
    if one_based is None:
        one_based = bool(map) and Path(map).suffix.lower() == ".vts"
    manifest = {"description": f"made by shapediffs manifest from {folder}", "correspondence": correspondence}
    if one_based:
        manifest["one_based"] = True
    if base is not None:
        if base not in names:
            raise SourceError(f"{folder}: base {base!r} is not one of the shapes ({', '.join(names[:6])}...)")
        manifest["base"] = base
    if map is not None:
        if "{name}" not in map:
            raise SourceError(f"map pattern {map!r} has no {{name}} field (e.g. 'corres/{{name}}.vts')")
        missing = [n for n in names if not (folder / map.format(name=n)).is_file()]
        if missing and not (correspondence == "fuzzy" and missing == [base or names[0]]):
            raise SourceError(
                f"{folder / map.format(name=missing[0])}: no such file (map of shape {missing[0]!r}; "
                f"{len(missing)} of {len(names)} shapes lack one); check the pattern"
            )
        manifest["map"] = _rel(folder, root) + "/" + map
    manifest["shapes"] = [_rel(f, root) for f in files]
    if pairs is not None:
        if "{from}" not in pairs or "{to}" not in pairs:
            raise SourceError(
                f"pairs pattern {pairs!r} needs {{from}} and {{to}} fields (e.g. 'maps/{{from}}_to_{{to}}')"
            )
        rx = re.compile(
            "^" + re.escape(pairs).replace(r"\{from\}", "(?P<a>.+?)").replace(r"\{to\}", "(?P<b>.+?)") + "$"
        )
        hits = sorted(glob.glob(str(folder / pairs.replace("{from}", "*").replace("{to}", "*"))), key=natural_key)
        entries = []
        for h in hits:
            m = rx.match(Path(h).relative_to(folder).as_posix())
            if m is None:
                continue
            where = f"{h}"
            entries.append(
                {
                    "from": _shape_of(m["a"], names, where),
                    "to": _shape_of(m["b"], names, where),
                    "file": _rel(Path(h), root),
                }
            )
        if not entries:
            raise SourceError(f"{folder}: no file matches the pairs pattern {pairs!r}")
        manifest["maps"] = entries
    return manifest


def write_manifest(path, manifest: dict) -> Path:
    """Write ``manifest`` as TOML (``.toml``) or YAML (``.yaml``, ``.yml``), atomically."""
    path = Path(os.fspath(path))
    suffix = path.suffix.lower()
    if suffix == ".toml":
        import tomli_w

        text = tomli_w.dumps(manifest, multiline_strings=False)
    elif suffix in (".yaml", ".yml"):
        import yaml

        text = yaml.safe_dump(manifest, sort_keys=False)
    else:
        raise SourceError(f"{path}: a manifest must end in .toml, .yaml or .yml")
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_open(path, "w") as fh:
        fh.write(text)
    return path
