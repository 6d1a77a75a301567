"""The shape pairs of ``bench_matching.py``, each with its ground truth.

A :class:`Pair` names two mesh files (source ``M`` first, target ``N``
second, as in the data sets' ``test_pairs`` files and pyfmaps' ``mesh1`` /
``mesh2``) and the ground truth of the map ``T: N -> M``:
``target_vertices[j]`` of ``N`` truly corresponds to ``truth[j]`` of ``M``,
and ``sym[j]`` of ``M`` is its left/right mirror (None where the data set has
no ``.sym.vts``).

* FAUST_r / TOSCA humans / SCAPE_r: the meshes as shipped, ground truth from
  ``.vts`` (1-based, read by ``shapediffs.correspondence.read_vts``): template point
  ``k`` gives ``B.vts[k] -> A.vts[k]``.
* ``subdivided``: a FAUST pair with every mesh refined by
  ``trimesh.remesh.subdivide_to_size`` (edges split until shorter than a
  fraction of the mean edge); refinement keeps the original vertices first,
  so the ``.vts`` ground truth still holds. Near-isometric, 15K-50K vertices.
* ``shuffled``: a source and a target of one tessellation (horse poses, or a
  mesh against a perturbed copy), the target's vertices randomly permuted
  (faces renumbered): vertex ``i`` of the target is vertex ``perm[i]`` of the
  source's tessellation.
* ``generated``: two shapes of ``_meshes.deformed_family`` (quick mode only).

Generated meshes are written as OFF files under the work folder, so that
both tools' loading is a real, timed stage.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import _meshes
import numpy as np

REPO = Path(__file__).resolve().parents[1]
DATA = REPO / ".." / "shared" / "data"
FAUST = DATA / "FAUST_r5k_BCICP"
SCAPE = DATA / "SCAPE_a_test_DUOFM"
TOSCA = DATA / "TOSCA_humans_r5k_BCICP"
HORSE = DATA / "horse_poses"
BUNNY = DATA / "stanford_bunny"


@dataclass(frozen=True)
class Pair:
    name: str
    source: Path
    target: Path
    target_vertices: np.ndarray
    truth: np.ndarray
    sym: np.ndarray | None
    how: str


def missing(folder: Path) -> str | None:
    """A skip message naming the folder when it is absent, else None."""
    return None if folder.is_dir() else f"data folder {folder} (../shared/data/{folder.name}) not found: skipped"


def _vts(folder: Path, name: str, n: int, sym: bool):
    from shapediffs.correspondence import read_vts

    f = folder / "corres" / (f"{name}.sym.vts" if sym else f"{name}.vts")
    return read_vts(f, n) if f.exists() else None


def _n_vertices(path: Path) -> int:
    with open(path, "rb") as fh:
        fh.readline()
        return int(fh.readline().split()[0])


def vts_pair(folder: Path, a: str, b: str, *, how: str, source: Path | None = None, target: Path | None = None):
    """The pair (``a`` source, ``b`` target) of a ``.vts`` data set; ``source`` / ``target`` override the files."""
    from shapediffs.matching.evaluate import vts_pairs

    src = source or folder / f"{a}.off"
    tgt = target or folder / f"{b}.off"
    na, nb = _n_vertices(src), _n_vertices(tgt)
    va, vb = _vts(folder, a, na, False), _vts(folder, b, nb, False)
    at, truth = vts_pairs(va, vb)
    sa = _vts(folder, a, na, True)
    sym = vts_pairs(sa, vb)[1] if sa is not None else None
    return Pair(f"{a}-{b}", src, tgt, at, truth, sym, how)


def read_pairs(path: Path) -> list[tuple[str, str]]:
    return [tuple(line.split()[:2]) for line in path.read_text().splitlines() if line.strip()]


def faust_pairs(n: int) -> list[Pair]:
    """The first ``n`` pairs of FAUST_r's ``test_pairs.txt``."""
    return [vts_pair(FAUST, a, b, how="FAUST_r test_pairs.txt") for a, b in read_pairs(FAUST / "test_pairs.txt")[:n]]


def tosca_pairs(n: int) -> list[Pair]:
    """``n`` within-class pairs of ``test_pairs_humans.txt``, taken round-robin over david / michael / victoria."""
    by_class: dict[str, list] = {}
    for a, b in read_pairs(TOSCA / "test_pairs_humans.txt"):
        by_class.setdefault(a.rstrip("0123456789"), []).append((a, b))
    order = [p for group in zip(*by_class.values(), strict=False) for p in group]
    return [vts_pair(TOSCA, a, b, how="TOSCA humans test_pairs_humans.txt") for a, b in order[:n]]


def scape_pairs(n: int) -> list[Pair]:
    """``n`` pairs ``(mesh{052+i}, mesh{062+i})`` of SCAPE_r's 20 test poses (no ``.sym.vts`` there)."""
    return [
        vts_pair(SCAPE, f"mesh{52 + i:03d}", f"mesh{62 + i:03d}", how="SCAPE_r test poses i, i+10") for i in range(n)
    ]


def write_off(path: Path, vertices, faces) -> Path:
    _meshes.write_off(path, np.asarray(vertices), np.asarray(faces))
    return path


def _refine(path: Path, n_min: int):
    """Refine a mesh by ``subdivide_to_size`` until it has at least ``n_min`` vertices (original vertices first)."""
    import trimesh

    from shapediffs.mesh import load_mesh

    m = load_mesh(path)
    v0, f0 = np.asarray(m.vertices), np.asarray(m.faces)
    edge = np.linalg.norm(v0[f0[:, 0]] - v0[f0[:, 1]], axis=1).mean()
    for factor in np.arange(1.0, 0.2, -0.025):
        v, f = trimesh.remesh.subdivide_to_size(v0, f0, max_edge=edge * factor)
        if len(v) >= n_min:
            break
    assert np.array_equal(v[: len(v0)], v0)  # ground truth on the original vertices stays valid
    return v, f


def subdivided_pair(a: str, b: str, n_min: int, work: Path) -> Pair:
    """A FAUST pair refined to at least ``n_min`` vertices per mesh; ``.vts`` ground truth."""
    out = []
    for name in (a, b):
        p = work / f"{name}_sub{n_min}.off"
        if not p.exists():
            write_off(p, *_refine(FAUST / f"{name}.off", n_min))
        out.append(p)
    pair = vts_pair(
        FAUST, a, b, how=f"FAUST_r refined to >= {n_min} vertices (subdivide_to_size)", source=out[0], target=out[1]
    )
    return pair


def _clean(path: Path):
    """Vertices and faces of a mesh file without unreferenced vertices (the bunny scan has 1113)."""
    import trimesh

    t = trimesh.load(path, process=False, force="mesh")
    used = np.unique(t.faces)
    remap = np.full(len(t.vertices), -1)
    remap[used] = np.arange(used.size)
    return np.asarray(t.vertices)[used], remap[t.faces]


def shuffled_pair(
    source_path: Path,
    target_path: Path,
    work: Path,
    *,
    name: str,
    how: str,
    seed: int,
    noise: float = 0.0,
    n_eval: int = 5000,
) -> Pair:
    """Source and target of one tessellation; the target's vertices permuted (and optionally perturbed).

    ``noise`` moves every target vertex by a Gaussian of that many mean edge
    lengths (a scan of the same object). Ground truth on ``n_eval`` random
    target vertices: target vertex ``i`` is source vertex ``perm[i]``.
    """
    vs, fs = _clean(source_path)
    vt, ft = _clean(target_path)
    if not np.array_equal(fs, ft):
        raise ValueError(f"{source_path} and {target_path} do not share one tessellation")
    rng = np.random.default_rng(seed)
    perm = rng.permutation(len(vt))  # new target vertex i = old vertex perm[i]
    inv = np.argsort(perm)
    if noise:
        edge = np.linalg.norm(vt[ft[:, 0]] - vt[ft[:, 1]], axis=1).mean()
        vt = vt + rng.normal(scale=noise * edge, size=vt.shape)
    src = write_off(work / f"{name}_source.off", vs, fs)
    tgt = write_off(work / f"{name}_target.off", vt[perm], inv[ft])
    at = np.sort(rng.choice(len(vt), min(n_eval, len(vt)), replace=False))
    return Pair(name, src, tgt, at, perm[at], None, how)


def generated_pair(n_vertices: int, work: Path, seed: int = 0) -> Pair:
    """Two shapes of one generated deformed-sphere family, the second shuffled (quick mode)."""
    (v0, v1), faces = _meshes.deformed_family(n_vertices, 2, seed=seed)
    a = write_off(work / f"gen{n_vertices}_a.off", v0, faces)
    b = write_off(work / f"gen{n_vertices}_b.off", v1, faces)
    return shuffled_pair(a, b, work, name=f"generated{n_vertices}", how="generated deformed spheres (quick)", seed=seed)
