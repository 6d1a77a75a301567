"""Make the pictures of docs/collections.md (run from the repository root).

    python docs/make_collection_figures.py            # everything
    python docs/make_collection_figures.py horse      # only the horse poses
    python docs/make_collection_figures.py fuzzy      # only the Figure 5 experiment

Every picture comes from a ``shapediffs`` command listed in ``COMMANDS`` below
(the same lines as in docs/collections.md), run in a subprocess; the only
Python step writes the generated fuzzy-map collection of Figure 5.  Stores
and generated inputs go to ``build/`` (not committed); pictures to
``docs/img/``.  Needs ../shared/data/horse_poses.
"""

from __future__ import annotations

import shlex
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

HORSE = [
    "shapediffs compute ../shared/data/horse_poses --store build/horse.zarr -k 64",
    "shapediffs pca build/horse.zarr --kind area --out docs/img/horse_pca_area.png",
    "shapediffs pca build/horse.zarr --kind conformal --out docs/img/horse_pca_conformal.png",
    "shapediffs variability build/horse.zarr --kind area --up y --t 0.02 --views '5,0;5,180;35,45' "
    "--out docs/img/horse_variability_area.png",
    "shapediffs variability build/horse.zarr --kind conformal --up y --t 0.02 --views '5,0;5,180;35,45' "
    "--out docs/img/horse_variability_conformal.png",
]

FUZZY = [
    "shapediffs compute build/fuzzy_spheres/collection.yaml --store build/fuzzy.zarr -k 40",
    "shapediffs pca build/fuzzy.zarr --kind area --labels index --out docs/img/fuzzy_pca_area.png",
    "shapediffs pca build/fuzzy.zarr --kind conformal --labels index --out docs/img/fuzzy_pca_conformal.png",
    "shapediffs variability build/fuzzy.zarr --kind area --views '25,45;90,45' "
    "--out docs/img/fuzzy_variability_area.png",
    "shapediffs variability build/fuzzy.zarr --kind conformal --views '25,45;90,45' "
    "--out docs/img/fuzzy_variability_conformal.png",
]

COMMANDS = {"horse": HORSE, "fuzzy": FUZZY}


def write_fuzzy_spheres():
    """The Figure 5 input: 64 two-bump spheres with noisy Gaussian fuzzy maps to the base,
    and a picture of the distribution of one vertex (the first image of Figure 5)."""
    import numpy as np

    from shapediffs.datasets import sphere_bumps
    from shapediffs.fuzzy import gaussian_fuzzy_map, write_fuzzy_collection
    from shapediffs.plots import render_scalar

    coll = sphere_bumps(8, subdivisions=4)  # 64 spheres, 2562 vertices
    write_fuzzy_collection(ROOT / "build" / "fuzzy_spheres", coll.meshes, sigma=0.06, noise=0.5, seed=1)
    M = coll.meshes[0]
    vertex = int(np.argmax(M.vertices @ np.array([0.6, 0.6, 0.53])))
    P = gaussian_fuzzy_map(M, np.full(1, vertex), 0.06, noise=0.5, seed=7)
    render_scalar(M, P.toarray().ravel(), ROOT / "docs" / "img" / "fuzzy_distribution.png",
                  views=((35, 45),), title=f"fuzzy map of vertex {vertex}")


def run(cmd):
    args = shlex.split(cmd)
    assert args[0] == "shapediffs"
    print(f"$ {cmd}", flush=True)
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "shapediffs.cli", *args[1:]], cwd=ROOT, check=True)
    print(f"  ({time.perf_counter() - t0:.1f} s)", flush=True)


def main(which):
    (ROOT / "docs" / "img").mkdir(parents=True, exist_ok=True)
    (ROOT / "build").mkdir(exist_ok=True)
    for name in which:
        if name == "fuzzy":
            write_fuzzy_spheres()
        for cmd in COMMANDS[name]:
            run(cmd)


if __name__ == "__main__":
    main(sys.argv[1:] or list(COMMANDS))
