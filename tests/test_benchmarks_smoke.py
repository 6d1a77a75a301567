"""``benchmarks/run.py --quick`` runs end to end and writes a complete results file.

No timing assertions (the machine may be busy): every case ran, has the documented structure, and
what it reports besides times holds: both packages compute the same eigenvalues, every way of
computing the store computes every shape, the scaling points have the sizes asked for.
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
RUN = REPO / "benchmarks" / "run.py"
CASES = ("paper_a", "paper_b", "parallel", "scale_vertices", "scale_collection")
STAGES = ("load", "operators", "eigenpairs", "maps", "differences", "pca")


@pytest.fixture(scope="module")
def quick_results(tmp_path_factory):
    pytest.importorskip("pyFM")
    pytest.importorskip("distributed")
    out = tmp_path_factory.mktemp("bench") / "quick.json"
    docs = REPO / "docs" / "benchmarks.md"
    before = docs.read_text() if docs.exists() else None
    proc = subprocess.run(
        [sys.executable, str(RUN), "--quick", "--out", str(out)], cwd=REPO, capture_output=True, text=True, timeout=900
    )
    assert proc.returncode == 0, f"benchmarks/run.py --quick failed:\n{proc.stderr[-4000:]}"
    after = docs.read_text() if docs.exists() else None
    assert before == after, "--quick must not rewrite docs/benchmarks.md"
    return json.loads(out.read_text())


def _positive(x):
    return isinstance(x, (int, float)) and x > 0


def test_every_case_present(quick_results):
    assert quick_results["quick"] is True
    assert set(CASES) <= set(quick_results["cases"])
    for name in CASES:
        assert "error" not in quick_results["cases"][name], quick_results["cases"][name].get("error")


def test_machine_info(quick_results):
    m = quick_results["machine"]
    assert m["cpu_count"] >= 1
    assert m["numpy"] and m["scipy"]
    assert isinstance(m["blas"], list)
    assert quick_results["command"].startswith("python benchmarks/run.py")


@pytest.mark.parametrize("name", ["paper_a", "paper_b"])
def test_paper_cases(quick_results, name):
    c = quick_results["cases"][name]
    for stage in STAGES:
        assert _positive(c["ours"]["stages_s"][stage]), (name, stage)
        assert _positive(c["floor"]["stages_s"][stage]), (name, stage)
    assert _positive(c["ours"]["end_to_end_s"])
    p = c["pyfmaps"]
    for stage in ("load", "operators", "eigenpairs", "maps+differences", "pca"):
        assert _positive(p["stages_s"][stage]), (name, stage)
    assert _positive(c["ratio_pyfmaps_over_ours"]["end_to_end"])
    # both packages compute the same eigenvalues and the same first difference's spectrum (same mass matrix)
    assert c["agreement"]["base_eigenvalues_max_rel_diff"] < 1e-6
    assert c["agreement"]["first_area_spectrum_max_abs_diff"] < 1e-6
    assert c["ours"]["n_vertices"] == c["config"]["n_vertices_actual"]
    for mode in ("serial", "processes_2"):  # the store holds every shape, however it was computed
        assert c["store"][mode]["computed"] == c["config"]["n_shapes"], (name, mode)


def test_parallel_case(quick_results):
    modes = quick_results["cases"]["parallel"]["modes"]
    assert {"serial", "processes_2", "dask_2"} <= set(modes)
    n = quick_results["cases"]["parallel"]["config"]["n_shapes"]
    for mode, m in modes.items():
        assert _positive(m["total_s"])
        assert m["computed"] == n, mode  # serial, processes and Dask each compute the whole collection


@pytest.mark.parametrize("name", ["scale_vertices", "scale_collection"])
def test_scaling_cases(quick_results, name):
    case = quick_results["cases"][name]
    pts = case["points"]
    assert len(pts) == len(case["config"]["sizes"]) >= 2
    if name == "scale_collection":  # one point per collection size asked for, all of one mesh size
        assert [p["n_shapes"] for p in pts] == list(case["config"]["sizes"])
        assert {p["n_vertices"] for p in pts} == {case["config"]["n_vertices_actual"]}
    else:  # meshes of increasing size, each near its target
        assert [p["target_vertices"] for p in pts] == list(case["config"]["sizes"])
        assert all(a["n_vertices"] < b["n_vertices"] for a, b in itertools.pairwise(pts))
    for p in pts:
        assert _positive(p["end_to_end_s"])
        assert _positive(p["peak_rss_mb"])
    if name == "scale_vertices":
        assert all(_positive(p["eigen_floor"]["total_s"]) for p in pts)
