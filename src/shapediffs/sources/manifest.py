"""Reading a folder of meshes or a TOML / YAML manifest into a :class:`~shapediffs.sources.Source`."""

from __future__ import annotations

import glob
import os
from dataclasses import dataclass, field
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


@dataclass(frozen=True)
class _ShapeEntry:
    """One shape as the manifest lists it (paths as written, relative to the manifest)."""

    where: str  # "shapes[i]", for messages
    file: str
    name: str | None = None
    map: str | None = None
    landmarks: str | None = None


@dataclass(frozen=True)
class _Spec:
    """A manifest parsed and type-checked, before any file is looked up."""

    path: Path
    correspondence: str  # "estimate" when maps are estimated
    given: str  # the manifest's own correspondence
    one_based: bool
    shapes: list[_ShapeEntry]
    map_pattern: str | None
    landmark_pattern: str | None
    maps: list
    base: object

    @property
    def root(self) -> Path:
        return self.path.parent

    def file(self, rel) -> Path:
        """A path of the manifest, relative to its folder unless absolute."""
        return Path(rel) if os.path.isabs(rel) else self.root / rel

    def fill(self, pattern, key, name, stem) -> str:
        try:
            return pattern.format(name=name, stem=stem)
        except (KeyError, IndexError, ValueError) as exc:
            raise SourceError(
                f"{self.path}: {key!r} pattern {pattern!r} is invalid ({exc}); use {{name}} or {{stem}}"
            ) from None


def _parse(path: Path, data: dict, base, estimate: bool) -> _Spec:
    """The manifest's keys checked and its shape entries listed (globs expanded)."""
    _unknown(path, data, _TOP_KEYS, "the manifest")
    given = data.get("correspondence", "identical")
    if given not in CORRESPONDENCES:
        raise SourceError(f"{path}: correspondence = {given!r} is unknown; use one of {', '.join(CORRESPONDENCES)}")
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
    return _Spec(
        path=path,
        correspondence="estimate" if estimate else given,
        given=given,
        one_based=one_based,
        shapes=[e for i, entry in enumerate(shapes) for e in _shape_entries(path, f"shapes[{i}]", entry)],
        map_pattern=pattern,
        landmark_pattern=lm_pattern,
        maps=[] if estimate else data.get("maps", []),
        base=data.get("base") if base is None else base,
    )


def _shape_entries(path: Path, where: str, entry) -> list[_ShapeEntry]:
    """The shapes of one item of ``shapes``: a path, a glob pattern or a table."""
    if isinstance(entry, str):
        if not glob.has_magic(entry):
            return [_ShapeEntry(where, entry)]
        hits = sorted(glob.glob(str(path.parent / entry)), key=lambda s: natural_key(Path(s).name))
        hits = [h for h in hits if Path(h).suffix.lower() in SUPPORTED_SUFFIXES]
        if not hits:
            raise SourceError(f"{path}: {where}: pattern {entry!r} matches no mesh file")
        return [_ShapeEntry(where, h) for h in hits]
    if isinstance(entry, dict):
        _unknown(path, entry, _SHAPE_KEYS, where)
        if "file" not in entry:
            raise SourceError(f"{path}: {where} has no 'file' (the mesh path)")
        lm = entry.get("landmarks")
        return [
            _ShapeEntry(where, str(entry["file"]), entry.get("name"), entry.get("map"), None if lm is None else str(lm))
        ]
    raise SourceError(f"{path}: {where} must be a path or a table, got {entry!r}")


@dataclass
class _Files:
    """The files of a manifest's shapes, by shape name, filled in by :func:`_resolve_shape`."""

    mesh: dict = field(default_factory=dict)
    map: dict = field(default_factory=dict)
    landmarks: dict = field(default_factory=dict)
    unmatched: dict = field(default_factory=dict)  # fuzzy map files a pattern names but that are missing


def _resolve_landmarks(spec: _Spec, e: _ShapeEntry, name: str, stem: str, files: _Files) -> None:
    lmfile = e.landmarks
    if lmfile is None and spec.landmark_pattern is not None:
        lmfile = spec.fill(spec.landmark_pattern, "landmarks", name, stem)
    if lmfile is None:
        return
    if spec.correspondence != "estimate":
        raise SourceError(
            f"{spec.path}: {e.where}: landmarks are used when maps are estimated; set correspondence = "
            "'estimate' (or pass --maps estimate), or remove them"
        )
    q = spec.file(lmfile)
    if not q.is_file():
        raise SourceError(f"{spec.path}: {e.where}: landmark file {q} (of shape {name!r}) not found")
    files.landmarks[name] = q


def _resolve_shape(spec: _Spec, e: _ShapeEntry, files: _Files) -> None:
    """Look up one shape's mesh, landmark and map files and add them to ``files``."""
    path, p = spec.path, spec.file(e.file)
    if p.suffix.lower() not in SUPPORTED_SUFFIXES:
        raise SourceError(f"{path}: {e.where}: {e.file!r} is not a mesh file ({', '.join(SUPPORTED_SUFFIXES)})")
    if not p.is_file():
        raise SourceError(f"{path}: {e.where}: mesh file {p} not found; paths are relative to the manifest")
    name = p.stem if e.name is None else str(e.name)
    if name in files.mesh:
        raise SourceError(f"{path}: {e.where}: shape name {name!r} appears twice; names must be unique")
    files.mesh[name] = p
    _resolve_landmarks(spec, e, name, p.stem, files)
    if spec.correspondence == "estimate":
        return  # maps are estimated: map files (of the manifest's own correspondence) are not read
    mapfile, from_pattern = e.map, e.map is None and spec.map_pattern is not None
    if from_pattern:
        mapfile = spec.fill(spec.map_pattern, "map", name, p.stem)
    if mapfile is None:
        return
    if spec.correspondence == "identical":
        raise SourceError(f"{path}: {e.where}: 'map' given but correspondence = 'identical'; set the correspondence")
    q = spec.file(mapfile)
    if from_pattern and spec.correspondence == "fuzzy" and not q.is_file():
        files.unmatched[name] = q  # allowed for the base only (identity), checked by _check_maps
    elif not q.is_file():
        raise SourceError(f"{path}: {e.where}: correspondence file {q} (of shape {name!r}) not found")
    else:
        files.map[name] = q


def _pair_maps(spec: _Spec, mesh_files: dict) -> list:
    """The ``maps`` entries (p2p maps between two shapes) as ``(from, to, file)``."""
    path, maps = spec.path, spec.maps
    if maps and spec.correspondence != "p2p":
        raise SourceError(f"{path}: 'maps' entries need correspondence = 'p2p' (it is {spec.correspondence!r})")
    if not isinstance(maps, list):
        raise SourceError(f"{path}: 'maps' must be a list of {{from, to, file}} entries")
    out = []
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
        q = spec.root / str(e["file"])
        if not q.is_file():
            raise SourceError(f"{path}: {where}: map file {q} ({frm} -> {to}) not found")
        out.append((frm, to, q))
    return out


def _check_maps(spec: _Spec, names: list, base: str, files: _Files) -> None:
    """Every shape has the files its correspondence needs (template, fuzzy: one each but the base's)."""
    path = spec.path
    if files.landmarks and base not in files.landmarks:
        raise SourceError(
            f"{path}: {len(files.landmarks)} shape(s) have landmark files but the base {base!r} has none; "
            "give the base one (its landmark j matches landmark j of every shape)"
        )
    if spec.given == "estimate" and (spec.map_pattern is not None or any(e.map is not None for e in spec.shapes)):
        raise SourceError(
            f"{path}: 'map' given but correspondence = 'estimate' (maps are estimated); remove it or "
            "set the correspondence it belongs to"
        )
    if spec.correspondence == "template":
        missing = [n for n in names if n not in files.map]
        if missing:
            raise SourceError(
                f"{path}: correspondence = 'template' but {len(missing)} shape(s) have no template file "
                f"(first: {missing[0]!r}); give 'map' per shape or a pattern map = 'corres/{{name}}.vts'"
            )
    elif spec.correspondence == "fuzzy":
        missing = [n for n in names if n not in files.map and n != base]
        if missing:
            raise SourceError(
                f"{path}: correspondence = 'fuzzy' but shape {missing[0]!r} has no .npz map file "
                + (f"({files.unmatched[missing[0]]} not found) " if missing[0] in files.unmatched else "")
                + f"({len(missing)} missing); give 'map' per shape or a pattern (only the base's may be omitted)"
            )


def manifest_source(path: Path, base, estimate: bool = False) -> Source:
    """The :class:`Source` of a TOML / YAML manifest (``estimate``: maps estimated, map files ignored).

    The manifest is parsed into a spec (keys and types checked, globs expanded), then resolved:
    each shape's files looked up, the pair maps read, and every shape checked to have what its
    correspondence needs.
    """
    spec = _parse(path, _read_manifest(path), base, estimate)
    files = _Files()
    for e in spec.shapes:
        _resolve_shape(spec, e, files)
    names = list(files.mesh)
    base = _pick_base(path, names, spec.base)
    pair_maps = _pair_maps(spec, files.mesh)
    _check_maps(spec, names, base, files)
    src = Source(
        path, names, base, spec.correspondence, spec.one_based, files.mesh, files.map, pair_maps, files.landmarks
    )
    if spec.correspondence == "p2p":
        src.chains()  # every shape must reach the base
    return src
