#!/usr/bin/env python
"""The screenshots of docs/explorer.md, taken by the explorer's browser tests.

    python docs/make_explorer_figures.py

Runs ``tests/test_explorer_browser.py`` (Playwright driving Debian's
Chromium, WebGL through SwiftShader) with ``SHAPEDIFFS_EXPLORER_SHOTS=docs/img``:
the sphere demo (``shapediffs serve --demo build/demo``, run in a temporary
folder), the sphere test store against itself, the horse poses and SCAPE
(``../shared/data``, stores computed by ``shapediffs compute`` in the tests'
temporary folders)
are each painted, sorted and clicked as a user would, and every screen is
saved as ``docs/img/explorer_*.png``. Fails when a test fails or skips (no
Chromium, no data), so that no figure is silently stale.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
FIGURES = (
    "spheres_ranking",
    "spheres_regions",
    "spheres_magnify",
    "spheres_analogies",
    "horse_ranking",
    "horse_variability_pca",
    "scape_ranking",
    "scape_variability_pca",
)


def main():
    out = ROOT / "docs" / "img"
    out.mkdir(parents=True, exist_ok=True)
    env = {**os.environ, "SHAPEDIFFS_EXPLORER_SHOTS": str(out), "MPLBACKEND": "Agg"}
    res = subprocess.run(
        [sys.executable, "-m", "pytest", "-q", "-rs", "tests/test_explorer_browser.py"],
        check=False,
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
    )
    print(res.stdout[-3000:], res.stderr[-2000:], sep="\n")
    if res.returncode != 0 or " skipped" in res.stdout:
        sys.exit("the browser tests did not all pass: figures not (all) made")
    for name in FIGURES:
        p = out / f"explorer_{name}.png"
        print(f"wrote {p.relative_to(ROOT)}" if p.is_file() else f"missing {p}")


if __name__ == "__main__":
    main()
