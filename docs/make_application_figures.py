"""Make the pictures and numbers of docs/applications.md (run from the repository root).

    python docs/make_application_figures.py            # everything
    python docs/make_application_figures.py spheres    # ROI exploration on the generated spheres
    python docs/make_application_figures.py scape      # ROI exploration on SCAPE (Section 7.2)
    python docs/make_application_figures.py faust      # analogies and alignment on FAUST (Section 7.3)
    python docs/make_application_figures.py measure    # the accuracy table (all 100 FAUST shapes)

The commands are the ```bash blocks of docs/applications.md itself (those
naming ``spheres``, ``scape`` or ``faust``), run from the repository root:
they make their inputs (generated meshes, manifests naming the data files),
stores and pictures under ``build/``; the pictures the page shows are then
copied from ``build/img/`` to ``docs/img/``.  ``measure`` runs the experiments
of ``benchmarks/faust_experiments.py`` and writes ``docs/img/application_measurements.json``.
Needs ``../shared/data/SCAPE_a_test_DUOFM`` and ``../shared/data/FAUST_r5k_BCICP``.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from make_collection_figures import doc_blocks, publish, run

ROOT = Path(__file__).resolve().parent.parent
DOC = ROOT / "docs" / "applications.md"
DATA = "../../shared/data"  # relative to build/
PARTS = ("spheres", "scape", "faust")

# ROI centres.  Spheres: the vertices nearest the two bump centres (BUMP_CENTERS) of
# the level-4 icosphere.  SCAPE (base mesh058, standing, x up): the front of the
# left knee and the left elbow (the frontmost vertex at 27% and 62% of the height
# on that side), checked by `check_scape_vertices`.
SPHERE_BUMP1, SPHERE_BUMP2 = 32, 12
SCAPE_KNEE, SCAPE_ELBOW = 4476, 4375


def check_scape_vertices():
    """The ROI centres are where the comments say (guards against a changed data set)."""
    import numpy as np

    from shapediffs.mesh import load_mesh

    m = load_mesh(ROOT / "build" / DATA / "SCAPE_a_test_DUOFM" / "mesh058.off")
    v = m.vertices
    h = (v[:, 0] - v[:, 0].min()) / np.ptp(v[:, 0])
    assert abs(h[SCAPE_KNEE] - 0.27) < 0.02 and abs(h[SCAPE_ELBOW] - 0.62) < 0.02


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
    for key, kw in (
        ("analogy_cross_map", {}),
        ("analogy_singular", {"cross_map": False}),
        ("analogy_spectrum", {"cross_map": False, "invariant": "spectrum"}),
    ):
        r = analogy_benchmark(fb, people, **kw)
        res[key] = {"top1": r["top1"], "top3": r["top3"], "n": r["n"]}
        print(key, res[key], flush=True)
    for key, ppl in (("align_people0-4", range(5)), ("align_people5-9", range(5, 10)), ("align_people0-9", range(10))):
        r = alignment_benchmark(fb, ppl)
        res[key] = {"rate": r["rate"], "second_rate": r["second_rate"], "n": r["n"]}
        print(key, res[key], flush=True)
    for key, kw in (
        ("multiple_pca", {"metric": "pca"}),
        ("multiple_commutation", {"metric": "commutation"}),
        ("multiple_singular", {"cross_map": False}),
    ):
        res[key] = multiple_analogy_benchmark(fb, people, **kw)
        print(key, res[key], flush=True)
    res["seconds"] = time.perf_counter() - t0
    (ROOT / "docs" / "img" / "application_measurements.json").write_text(json.dumps(res, indent=1) + "\n")


def main(which):
    (ROOT / "docs" / "img").mkdir(parents=True, exist_ok=True)
    for name in which:
        if name == "measure":
            measure()
            continue
        if name == "scape":
            check_scape_vertices()
        for block in doc_blocks(DOC, name):
            run(block)
    publish(DOC)


if __name__ == "__main__":
    wanted = sys.argv[1:] or [*PARTS, "measure"]
    unknown = [w for w in wanted if w not in (*PARTS, "measure")]
    if unknown:
        sys.exit(f"unknown part(s) {unknown}; choose from {', '.join([*PARTS, 'measure'])}")
    main(wanted)
