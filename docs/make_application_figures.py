"""Make the pictures and numbers of docs/applications.md (run from the repository root).

    python docs/make_application_figures.py            # everything
    python docs/make_application_figures.py spheres    # ROI exploration on the generated spheres
    python docs/make_application_figures.py scape      # ROI exploration on SCAPE (Section 7.2)
    python docs/make_application_figures.py faust      # analogies and alignment on FAUST (Section 7.3)
    python docs/make_application_figures.py measure    # the accuracy table (all 100 FAUST shapes)

Every picture comes from a ``shapediffs`` command listed below (the same lines
as in docs/applications.md), run in a subprocess; the Python steps only write
the inputs (generated meshes, manifests naming the data files) and, for
``measure``, run the experiments of ``benchmarks/faust_experiments.py``.  Stores and
manifests go to ``build/`` (not committed); pictures and
``application_measurements.json`` to ``docs/img/``.  Needs
``../shared/data/SCAPE_a_test_DUOFM`` and ``../shared/data/FAUST_r5k_BCICP``.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

from make_collection_figures import run  # noqa: E402  (the same runner: `shapediffs ...` in a subprocess)

ROOT = Path(__file__).resolve().parent.parent
DATA = "../../shared/data"  # relative to build/, where the manifests are written
FAUST = "../shared/data/FAUST_r5k_BCICP"  # relative to the repository root

# ROI centres.  Spheres: the vertices nearest the two bump centres (BUMP_CENTERS) of
# the level-4 icosphere.  SCAPE (base mesh058, standing, x up): the front of the
# left knee and the left elbow (the frontmost vertex at 27% and 62% of the height
# on that side), checked by `check_scape_vertices`.
SPHERE_BUMP1, SPHERE_BUMP2 = 32, 12
SCAPE_KNEE, SCAPE_ELBOW = 4476, 4375

SPHERES = [
    "shapediffs compute build/spheres --store build/spheres.zarr -k 40",
    f"shapediffs explore build/spheres.zarr --roi ball:{SPHERE_BUMP1}:0.5 --like sphere_28 --top 7 "
    "--view 25,45 --out docs/img/explore_spheres_sort.png",
    f"shapediffs explore build/spheres.zarr --roi ball:{SPHERE_BUMP1}:0.5 --magnify sphere_12 --factor 3 --top 4 "
    "--view 25,45 --out docs/img/explore_spheres_magnify.png",
]

SCAPE = [
    "shapediffs compute build/scape.toml --store build/scape.zarr --basis lb -k 30 --k-target 60",
    f"shapediffs explore build/scape.zarr --roi ball:{SCAPE_KNEE}:0.1 --like mesh056 --top 7 --up x "
    "--out docs/img/explore_scape_sort.png",
    f"shapediffs explore build/scape.zarr --roi ball:{SCAPE_KNEE}:0.1 --roi ball:{SCAPE_ELBOW}:0.1 "
    "--like mesh069 --combine max --top 7 --up x --out docs/img/explore_scape_faceted.png",
    f"shapediffs explore build/scape.zarr --roi ball:{SCAPE_KNEE}:0.1 --magnify mesh063 --factor 3 --top 5 --up x "
    "--out docs/img/explore_scape_magnify.png",
    f"shapediffs explore build/scape.zarr --roi ball:{SCAPE_KNEE}:0.1 --interpolate mesh058 mesh057 --steps 5 "
    "--up x --out docs/img/explore_scape_interpolate.png",
]

FAUST_CMDS = [
    "shapediffs compute build/faust_people01.toml --store build/faust01.zarr --basis lb -k 30 --k-target 60 "
    "--cache-dir build/eig",
    "shapediffs analogy build/faust01.zarr --a tr_reg_000 --b tr_reg_003 --c tr_reg_010 --up y "
    "--out docs/img/analogy_faust.png",
    "shapediffs compute build/faust_person0.toml --store build/faust_p0.zarr --basis lb -k 30 --k-target 60 "
    "--cache-dir build/eig",
    "shapediffs compute build/faust_person1.toml --store build/faust_p1.zarr --basis lb -k 30 --k-target 60 "
    "--cache-dir build/eig",
    f"shapediffs analogy build/faust_p0.zarr build/faust_p1.zarr --template {FAUST}/corres/tr_reg_000.vts "
    f"{FAUST}/corres/tr_reg_010.vts --method commutation --up y --out docs/img/analogy_faust_multiple.png",
    "shapediffs compute build/faust_pose0.toml --store build/faust_pose0.zarr --basis lb -k 30 --k-target 60 "
    "--cache-dir build/eig",
    "shapediffs compute build/faust_pose5.toml --store build/faust_pose5.zarr --basis lb -k 30 --k-target 60 "
    "--cache-dir build/eig",
    "shapediffs align build/faust_pose0.zarr build/faust_pose5.zarr --top 2 --up y --out docs/img/align_faust.png",
]

COMMANDS = {"spheres": SPHERES, "scape": SCAPE, "faust": FAUST_CMDS}

#: person order of the shuffled second FAUST alignment collection
POSE5_ORDER = [3, 0, 4, 1, 2]


def write_spheres():
    from shapediffs.datasets import sphere_bumps
    from shapediffs.mesh import save_mesh

    out = ROOT / "build" / "spheres"
    out.mkdir(parents=True, exist_ok=True)
    for m in sphere_bumps(8).meshes:
        save_mesh(m, out / f"{m.name}.off")


def _manifest(path, names, base, folder, corres):
    shapes = ",\n".join(f'    "{DATA}/{folder}/{n}.off"' for n in names)
    path.write_text(
        'correspondence = "template"\none_based = true\n'
        f'base = "{base}"\nmap = "{DATA}/{folder}/{corres}/{{name}}.vts"\nshapes = [\n{shapes},\n]\n'
    )


def write_scape():
    names = [f"mesh{i:03d}" for i in range(52, 72)]
    _manifest(ROOT / "build" / "scape.toml", names, "mesh058", "SCAPE_a_test_DUOFM", "corres")


def check_scape_vertices():
    """The ROI centres are where the comments say (guards against a changed data set)."""
    import numpy as np

    from shapediffs.mesh import load_mesh

    m = load_mesh(ROOT / "build" / DATA / "SCAPE_a_test_DUOFM" / "mesh058.off")
    v = m.vertices
    h = (v[:, 0] - v[:, 0].min()) / np.ptp(v[:, 0])
    assert abs(h[SCAPE_KNEE] - 0.27) < 0.02 and abs(h[SCAPE_ELBOW] - 0.62) < 0.02


def write_faust():
    f = lambda i: f"tr_reg_{i:03d}"  # noqa: E731
    b = ROOT / "build"
    _manifest(b / "faust_people01.toml", [f(i) for i in range(20)], f(0), "FAUST_r5k_BCICP", "corres")
    _manifest(b / "faust_person0.toml", [f(i) for i in range(10)], f(0), "FAUST_r5k_BCICP", "corres")
    _manifest(b / "faust_person1.toml", [f(i) for i in range(10, 20)], f(10), "FAUST_r5k_BCICP", "corres")
    _manifest(b / "faust_pose0.toml", [f(10 * p) for p in range(5)], f(0), "FAUST_r5k_BCICP", "corres")
    order = [f(10 * p + 5) for p in POSE5_ORDER]
    _manifest(b / "faust_pose5.toml", order, order[0], "FAUST_r5k_BCICP", "corres")


def measure():
    """Accuracies on all 100 FAUST shapes (docs/applications.md, table)."""
    sys.path.insert(0, str(ROOT / "benchmarks"))
    from faust_experiments import (
        FaustBases,
        alignment_benchmark,
        analogy_benchmark,
        load_faust,
        multiple_analogy_benchmark,
    )

    t0 = time.perf_counter()
    shapes = load_faust(ROOT / "build" / DATA / "FAUST_r5k_BCICP")
    fb = FaustBases(shapes, k=30, k_target=60, cache_dir=ROOT / "build" / "eig")
    people = range(10)
    res = {"k": 30, "k_target": 60}
    for key, kw in (("analogy_cross_map", {}), ("analogy_singular", dict(cross_map=False)),
                    ("analogy_spectrum", dict(cross_map=False, invariant="spectrum"))):
        r = analogy_benchmark(fb, people, **kw)
        res[key] = {"top1": r["top1"], "top3": r["top3"], "n": r["n"]}
        print(key, res[key], flush=True)
    for key, ppl in (("align_people0-4", range(5)), ("align_people5-9", range(5, 10)),
                     ("align_people0-9", range(10))):
        r = alignment_benchmark(fb, ppl)
        res[key] = {"rate": r["rate"], "second_rate": r["second_rate"], "n": r["n"]}
        print(key, res[key], flush=True)
    for key, kw in (("multiple_pca", dict(method="pca")), ("multiple_commutation", dict(method="commutation")),
                    ("multiple_singular", dict(cross_map=False))):
        res[key] = multiple_analogy_benchmark(fb, people, **kw)
        print(key, res[key], flush=True)
    res["seconds"] = time.perf_counter() - t0
    (ROOT / "docs" / "img" / "application_measurements.json").write_text(json.dumps(res, indent=1) + "\n")


def main(which):
    (ROOT / "docs" / "img").mkdir(parents=True, exist_ok=True)
    (ROOT / "build").mkdir(exist_ok=True)
    for name in which:
        if name == "measure":
            measure()
            continue
        {"spheres": write_spheres, "scape": write_scape, "faust": write_faust}[name]()
        if name == "scape":
            check_scape_vertices()
        for cmd in COMMANDS[name]:
            run(cmd)


if __name__ == "__main__":
    wanted = sys.argv[1:] or ["spheres", "scape", "faust", "measure"]
    unknown = [w for w in wanted if w not in (*COMMANDS, "measure")]
    if unknown:
        sys.exit(f"unknown part(s) {unknown}; choose from {', '.join([*COMMANDS, 'measure'])}")
    main(wanted)
