"""Reading a folder of meshes or a TOML / YAML manifest into a :class:`~shapediffs.sources.Source`."""

from __future__ import annotations

import glob
import os
from pathlib import Path

from ..mesh import SUPPORTED_SUFFIXES
from .files import SourceError, natural_key
from .source import Source

#: Correspondence kinds of a manifest.
CORRESPONDENCES = ("identical", "p2p", "template", "fuzzy", "estimate")

_TOP_KEYS = {"shapes", "base", "correspondence", "one_based", "map", "maps", "landmarks", "description"}
_SHAPE_KEYS = {"name", "file", "map", "landmarks"}
_MAP_KEYS = {"from", "to", "file"}


# ---------------------------------------------------------------------------
# loading
# ---------------------------------------------------------------------------


def folder_source(path: Path, base) -> Source:
    """The :class:`Source` of a folder of meshes (correspondence ``identical``; see :mod:`shapediffs.sources`)."""
    files = [p for p in path.iterdir() if p.is_file() and p.suffix.lower() in SUPPORTED_SUFFIXES]
    if not files:
        raise SourceError(
            f"{path}: no mesh files ({', '.join(SUPPORTED_SUFFIXES)}) in this folder; point SOURCE at a "
            "folder of meshes or at a manifest (.toml / .yaml)"
        )
    files.sort(key=lambda p: (natural_key(p.stem), p.suffix))
    mesh_files = {}
    for p in files:
        if p.stem in mesh_files:
            raise SourceError(
                f"{path}: two meshes named {p.stem!r} ({mesh_files[p.stem].name}, {p.name}); shape names are "
                "file stems and must be unique -> remove or rename one"
            )
        mesh_files[p.stem] = p
    names = list(mesh_files)
    return Source(path, names, _pick_base(path, names, base), "identical", False, mesh_files)


def _pick_base(path, names, base):
    if base is None:
        return names[0]
    base = str(base)
    if base not in names:
        raise SourceError(
            f"{path}: base {base!r} is not one of the shapes ({', '.join(names[:10])}"
            f"{', ...' if len(names) > 10 else ''}); pick a shape name (a file stem)"
        )
    return base


def _read_manifest(path: Path) -> dict:
    suf = path.suffix.lower()
    try:
        if suf == ".toml":
            import tomllib

            raw = path.read_bytes()
            if raw.startswith(b"\xef\xbb\xbf"):  # a UTF-8 byte-order mark, as some Windows editors write
                raw = raw[3:]
            try:
                text = raw.decode("utf-8")
            except UnicodeDecodeError as exc:
                raise SourceError(f"{path}: manifest is not UTF-8 text ({exc}); save it as UTF-8") from None
            data = tomllib.loads(text)
        else:
            import yaml

            with open(path, "rb") as fh:
                data = yaml.safe_load(fh)
    except SourceError:
        raise
    except OSError as exc:
        raise SourceError(f"{path}: cannot read manifest ({exc.strerror or exc})") from exc
    except Exception as exc:  # tomllib.TOMLDecodeError, yaml.YAMLError
        raise SourceError(f"{path}: manifest is not valid {suf[1:].upper()} ({exc})") from exc
    if not isinstance(data, dict):
        raise SourceError(f"{path}: manifest must be a table/mapping with a 'shapes' list, got {type(data).__name__}")
    return data


def _unknown(path, keys, allowed, where):
    extra = sorted(set(keys) - allowed)
    if extra:
        raise SourceError(
            f"{path}: unknown key{'s' if len(extra) > 1 else ''} {', '.join(map(repr, extra))} in {where}; "
            f"allowed: {', '.join(sorted(allowed))}"
        )


def manifest_source(path: Path, base, estimate: bool = False) -> Source:
    """The :class:`Source` of a TOML / YAML manifest (``estimate``: maps estimated, map files ignored)."""
    data = _read_manifest(path)
    _unknown(path, data, _TOP_KEYS, "the manifest")
    root = path.parent
    correspondence = data.get("correspondence", "identical")
    if correspondence not in CORRESPONDENCES:
        raise SourceError(
            f"{path}: correspondence = {correspondence!r} is unknown; use one of {', '.join(CORRESPONDENCES)}"
        )
    given = correspondence
    if estimate:
        correspondence = "estimate"
    one_based = data.get("one_based", False)
    if not isinstance(one_based, bool):
        raise SourceError(f"{path}: one_based must be true or false, got {one_based!r}")
    shapes = data.get("shapes")
    if shapes is None:
        raise SourceError(f"{path}: the manifest has no 'shapes' list; list the mesh files (paths relative to it)")
    if isinstance(shapes, str):
        shapes = [shapes]
    if not isinstance(shapes, list) or not shapes:
        raise SourceError(f"{path}: 'shapes' must be a non-empty list of paths or tables")
    pattern = data.get("map")
    if pattern is not None and not isinstance(pattern, str):
        raise SourceError(f"{path}: 'map' must be a path pattern such as 'corres/{{name}}.vts'")
    lm_pattern = data.get("landmarks")
    if lm_pattern is not None and not isinstance(lm_pattern, str):
        raise SourceError(f"{path}: 'landmarks' must be a path pattern such as 'landmarks/{{name}}.txt'")
    mesh_files, map_files, landmark_files, unmatched = {}, {}, {}, {}

    def add_landmarks(name, stem, lmfile, where):
        if lmfile is None and lm_pattern is not None:
            try:
                lmfile = lm_pattern.format(name=name, stem=stem)
            except (KeyError, IndexError, ValueError) as exc:
                raise SourceError(
                    f"{path}: 'landmarks' pattern {lm_pattern!r} is invalid ({exc}); use {{name}} or {{stem}}"
                ) from None
        if lmfile is None:
            return
        if correspondence != "estimate":
            raise SourceError(
                f"{path}: {where}: landmarks are used when maps are estimated; set correspondence = "
                "'estimate' (or pass --maps estimate), or remove them"
            )
        q = (root / lmfile) if not os.path.isabs(lmfile) else Path(lmfile)
        if not q.is_file():
            raise SourceError(f"{path}: {where}: landmark file {q} (of shape {name!r}) not found")
        landmark_files[name] = q

    def add(name, file, mapfile, where, lmfile=None):
        p = (root / file) if not os.path.isabs(file) else Path(file)
        if p.suffix.lower() not in SUPPORTED_SUFFIXES:
            raise SourceError(f"{path}: {where}: {file!r} is not a mesh file ({', '.join(SUPPORTED_SUFFIXES)})")
        if not p.is_file():
            raise SourceError(f"{path}: {where}: mesh file {p} not found; paths are relative to the manifest")
        name = p.stem if name is None else str(name)
        if name in mesh_files:
            raise SourceError(f"{path}: {where}: shape name {name!r} appears twice; names must be unique")
        mesh_files[name] = p
        add_landmarks(name, p.stem, lmfile, where)
        if correspondence == "estimate":
            return  # maps are estimated: map files (of the manifest's own correspondence) are not read
        from_pattern = mapfile is None and pattern is not None
        if from_pattern:
            try:
                mapfile = pattern.format(name=name, stem=p.stem)
            except (KeyError, IndexError, ValueError) as exc:
                raise SourceError(
                    f"{path}: 'map' pattern {pattern!r} is invalid ({exc}); use {{name}} or {{stem}}"
                ) from None
        if mapfile is not None:
            if correspondence == "identical":
                raise SourceError(
                    f"{path}: {where}: 'map' given but correspondence = 'identical'; set the correspondence"
                )
            q = (root / mapfile) if not os.path.isabs(mapfile) else Path(mapfile)
            if from_pattern and correspondence == "fuzzy" and not q.is_file():
                unmatched[name] = q  # allowed for the base only (identity), checked below
                return
            if not q.is_file():
                raise SourceError(f"{path}: {where}: correspondence file {q} (of shape {name!r}) not found")
            map_files[name] = q

    for i, entry in enumerate(shapes):
        where = f"shapes[{i}]"
        if isinstance(entry, str):
            if glob.has_magic(entry):
                hits = sorted(glob.glob(str(root / entry)), key=lambda s: natural_key(Path(s).name))
                hits = [h for h in hits if Path(h).suffix.lower() in SUPPORTED_SUFFIXES]
                if not hits:
                    raise SourceError(f"{path}: {where}: pattern {entry!r} matches no mesh file")
                for h in hits:
                    add(None, h, None, where)
            else:
                add(None, entry, None, where)
        elif isinstance(entry, dict):
            _unknown(path, entry, _SHAPE_KEYS, where)
            if "file" not in entry:
                raise SourceError(f"{path}: {where} has no 'file' (the mesh path)")
            add(
                entry.get("name"),
                str(entry["file"]),
                entry.get("map"),
                where,
                None if entry.get("landmarks") is None else str(entry["landmarks"]),
            )
        else:
            raise SourceError(f"{path}: {where} must be a path or a table, got {entry!r}")
    names = list(mesh_files)
    base = _pick_base(path, names, data.get("base") if base is None else base)
    pair_maps = []
    maps = [] if estimate else data.get("maps", [])
    if maps and correspondence != "p2p":
        raise SourceError(f"{path}: 'maps' entries need correspondence = 'p2p' (it is {correspondence!r})")
    if not isinstance(maps, list):
        raise SourceError(f"{path}: 'maps' must be a list of {{from, to, file}} entries")
    for i, e in enumerate(maps):
        where = f"maps[{i}]"
        if not isinstance(e, dict):
            raise SourceError(f"{path}: {where} must be a table {{from, to, file}}, got {e!r}")
        _unknown(path, e, _MAP_KEYS, where)
        miss = [k for k in ("from", "to", "file") if k not in e]
        if miss:
            raise SourceError(f"{path}: {where} lacks {', '.join(miss)}")
        frm, to = str(e["from"]), str(e["to"])
        for s in (frm, to):
            if s not in mesh_files:
                raise SourceError(f"{path}: {where} names shape {s!r}, which is not in 'shapes'")
        q = root / str(e["file"])
        if not q.is_file():
            raise SourceError(f"{path}: {where}: map file {q} ({frm} -> {to}) not found")
        pair_maps.append((frm, to, q))
    if landmark_files and base not in landmark_files:
        raise SourceError(
            f"{path}: {len(landmark_files)} shape(s) have landmark files but the base {base!r} has none; "
            "give the base one (its landmark j matches landmark j of every shape)"
        )
    if given == "estimate" and (pattern is not None or any(isinstance(e, dict) and "map" in e for e in shapes)):
        raise SourceError(
            f"{path}: 'map' given but correspondence = 'estimate' (maps are estimated); remove it or "
            "set the correspondence it belongs to"
        )
    src = Source(path, names, base, correspondence, one_based, mesh_files, map_files, pair_maps, landmark_files)
    if correspondence == "template":
        missing = [n for n in names if n not in map_files]
        if missing:
            raise SourceError(
                f"{path}: correspondence = 'template' but {len(missing)} shape(s) have no template file "
                f"(first: {missing[0]!r}); give 'map' per shape or a pattern map = 'corres/{{name}}.vts'"
            )
    elif correspondence == "fuzzy":
        missing = [n for n in names if n not in map_files and n != base]
        if missing:
            raise SourceError(
                f"{path}: correspondence = 'fuzzy' but shape {missing[0]!r} has no .npz map file "
                + (f"({unmatched[missing[0]]} not found) " if missing[0] in unmatched else "")
                + f"({len(missing)} missing); give 'map' per shape or a pattern (only the base's may be omitted)"
            )
    elif correspondence == "p2p":
        src.chains()  # every shape must reach the base
    return src
