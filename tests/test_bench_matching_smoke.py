"""``benchmarks/bench_matching.py --quick`` runs end to end and writes a complete results file.

No timing assertions (the machine may be busy): every case ran, both tools
produced maps that were scored on the same pairs against the same ground truth,
the flip geodesics are never shorter than the exact ones, and the docs table is
left alone by ``--quick``.
"""

from __future__ import annotations

import itertools
import json
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow

REPO = Path(__file__).resolve().parent.parent
BENCH = REPO / "benchmarks" / "bench_matching.py"
CASES = ("faust", "scape", "tosca", "large", "speed", "scale", "refinements", "geodesics")
STAGES = ("load", "bases", "descriptors", "fit", "refine", "p2p")


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    pytest.importorskip("pyFM")
    tmp = tmp_path_factory.mktemp("bench_matching")
    out = tmp / "quick.json"
    docs = REPO / "docs" / "benchmarks.md"
    before = docs.read_text()
    proc = subprocess.run(
        [sys.executable, str(BENCH), "--quick", "--out", str(out), "--work", str(tmp / "work")],
        check=False,
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert proc.returncode == 0, f"bench_matching.py --quick failed:\n{proc.stderr[-4000:]}"
    assert docs.read_text() == before, "--quick must not rewrite docs/benchmarks.md"
    return json.loads(out.read_text())


def test_every_case_ran(quick):
    assert quick["quick"] is True
    assert quick["command"].startswith("python benchmarks/bench_matching.py --quick")
    for name in CASES:
        assert name in quick["cases"], name
        assert "error" not in quick["cases"][name], quick["cases"][name].get("error")


@pytest.mark.parametrize("name", ["faust", "scape", "tosca", "large"])
def test_pair_cases_score_both_tools(quick, name):
    c = quick["cases"][name]
    for rec in c["pairs"]:
        for tool in ("ours", "pyfmaps"):
            r = rec[tool]
            assert "error" not in r, r.get("error")
            assert 0 <= r["median_x100"] <= r["max_x100"]
            assert r["total_s"] > 0
        # both scored on the same ground truth with the same geodesics
        assert rec["ours"]["geodesics"] == rec["pyfmaps"]["geodesics"]
    for tool in ("ours", "pyfmaps"):
        s = c["summary"][tool]
        assert s["n_pairs"] == len(c["pairs"])
        frac = s["curve"]["fraction"]
        assert all(a <= b for a, b in itertools.pairwise(frac)) and 0 <= frac[0] and frac[-1] <= 1


def test_speed_case_has_every_stage_and_floor(quick):
    c = quick["cases"]["speed"]
    assert c["n_source"] == c["n_target"]  # quick: one generated tessellation, the target's vertices shuffled
    for s in STAGES:
        # ours' p2p (convert) stage is ~0 s when the refinement returns its point map, as the default one does
        assert c["ours"]["stages_s"][s] >= 0 if s == "p2p" else c["ours"]["stages_s"][s] > 0, s
        assert c["pyfmaps"]["stages_s"][s] > 0, s
        assert c["floor"]["stages_s"][s] > 0, s
    assert c["speedup_pyfmaps_over_ours"] > 0


def test_scale_case_reports_time_and_memory(quick):
    o = quick["cases"]["scale"]["ours"]
    assert o["total_s"] > 0 and o["peak_rss_mb"] > 0
    assert o["mean_x100"] >= 0


def test_refinements_case(quick):
    s = quick["cases"]["refinements"]["summary"]
    assert {"discrete", "zoomout", "icp", "none"} <= set(s)
    for v in s.values():
        assert v["mean_x100"] >= 0


def test_geodesics_case(quick):
    g = quick["cases"]["geodesics"]
    assert g["n_points"] > 0
    assert g["flip_minus_exact_max_x100"] >= -1e-9  # a locally shortest path is never shorter than MMP's
