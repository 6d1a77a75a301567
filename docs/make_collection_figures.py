"""Make the pictures of docs/collections.md (run from the repository root).

    python docs/make_collection_figures.py            # everything
    python docs/make_collection_figures.py horse      # only the horse poses
    python docs/make_collection_figures.py fuzzy      # only the Figure 5 experiment

The commands are read from the ```bash blocks of docs/collections.md itself
(the lines naming ``horse`` or ``fuzzy``), so the pictures come from exactly
the commands the page shows; they write stores, generated inputs and pictures
under ``build/`` (not committed), and the pictures the page shows are then
copied from ``build/img/`` to ``docs/img/``.  The one picture made in Python
here is the distribution of one vertex's fuzzy map.  Needs
../shared/data/horse_poses.
"""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
DOC = ROOT / "docs" / "collections.md"
PARTS = ("horse", "fuzzy")


def doc_blocks(doc: Path, word: str) -> list:
    """The ```bash blocks of ``doc`` that mention ``word``, as bash scripts (full commands, not docs-test ones)."""
    blocks = re.findall(r"^```bash[^\n]*\n(.*?)^```", doc.read_text(), flags=re.DOTALL | re.MULTILINE)
    return [b for b in blocks if word in b]


def run(script: str) -> None:
    """Run a bash block from the repository root, echoing it."""
    print(f"$ {script.strip()}", flush=True)
    t0 = time.perf_counter()
    subprocess.run(["bash", "-euo", "pipefail", "-c", script], cwd=ROOT, check=True)
    print(f"  ({time.perf_counter() - t0:.1f} s)", flush=True)


def publish(doc: Path) -> None:
    """Copy the pictures ``doc`` shows (img/NAME.png) from build/img/ to docs/img/."""
    for name in sorted(set(re.findall(r"\(img/([\w.-]+\.png)\)", doc.read_text()))):
        src = ROOT / "build" / "img" / name
        if src.is_file():
            shutil.copy2(src, ROOT / "docs" / "img" / name)
            print(f"docs/img/{name} <- build/img/{name}", flush=True)


def write_fuzzy_distribution():
    """The distribution of one vertex's fuzzy map (the first image of Figure 5), to build/img/."""
    import numpy as np

    from shapediffs.datasets import sphere_bumps
    from shapediffs.fuzzy import gaussian_fuzzy_map
    from shapediffs.plots import render_scalar

    coll = sphere_bumps(8, subdivisions=4)  # 64 spheres, 2562 vertices
    M = coll.meshes[0]
    vertex = int(np.argmax(M.vertices @ np.array([0.6, 0.6, 0.53])))
    P = gaussian_fuzzy_map(M, np.full(1, vertex), 0.06, noise=0.5, seed=7)
    render_scalar(
        M,
        P.toarray().ravel(),
        ROOT / "build" / "img" / "fuzzy_distribution.png",
        views=((35, 45),),
        title=f"fuzzy map of vertex {vertex}",
        label="weight of each vertex",
    )


def main(which):
    (ROOT / "docs" / "img").mkdir(parents=True, exist_ok=True)
    for name in which:
        for block in doc_blocks(DOC, name):
            run(block)
        if name == "fuzzy":
            write_fuzzy_distribution()
    publish(DOC)


if __name__ == "__main__":
    wanted = sys.argv[1:] or list(PARTS)
    if set(wanted) - set(PARTS):
        sys.exit(f"unknown part(s) {sorted(set(wanted) - set(PARTS))}; choose from {', '.join(PARTS)}")
    main(wanted)
