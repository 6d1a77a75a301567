"""``shapediffs match SOURCE TARGET``: the map it writes, its conventions and its errors."""

from __future__ import annotations

import json

import numpy as np
import pytest
from click.testing import CliRunner

from shapediffs import Mesh, save_mesh
from shapediffs.cli import main
from shapediffs.datasets import icosphere
from shapediffs.matching.pipeline import match
from shapediffs.matching.quality import score_text


def blob(subdivisions=3):
    """An icosphere displaced into a shape with no symmetry."""
    v, f = icosphere(subdivisions)
    x, y, z = v.T
    r = 1 + 0.25 * np.sin(2 * x + 0.5) * np.cos(1.5 * y - 0.3) + 0.15 * np.sin(3 * z + 1.1 * x)
    return Mesh(v * r[:, None] * np.array([1.3, 1.0, 0.8]), f, name="blob")


@pytest.fixture(scope="module")
def pair(tmp_path_factory):
    """SOURCE = the blob, TARGET = its copy with vertices permuted: target vertex j is source vertex perm[j]."""
    root = tmp_path_factory.mktemp("match")
    M = blob()
    perm = np.random.default_rng(7).permutation(M.n_vertices)
    inv = np.empty_like(perm)
    inv[perm] = np.arange(perm.size)
    N = Mesh(M.vertices[perm], inv[M.faces], name="copy")
    save_mesh(M, root / "source.off")
    save_mesh(N, root / "target.off")
    return root, M, N, perm


def run(*args):
    r = CliRunner().invoke(main, ["match", *map(str, args)])
    return r


@pytest.mark.slow
def test_permuted_copy_is_matched_exactly(pair):
    """T: TARGET -> SOURCE, one line per target vertex, 0-based: here the permutation itself."""
    root, M, N, perm = pair
    out = root / "T.txt"
    r = run(root / "source.off", root / "target.off", "--out", out, "--quiet")
    assert r.exit_code == 0, r.output
    lines = out.read_text().splitlines()
    assert len(lines) == N.n_vertices
    T = np.array(lines, dtype=np.int64)
    np.testing.assert_array_equal(T, perm)  # T[j] = the source vertex that target vertex j copies
    assert T.min() == 0 and T.max() == M.n_vertices - 1  # 0-based
    # swapping the roles gives the inverse permutation
    out2 = root / "T_back.txt"
    assert run(root / "target.off", root / "source.off", "--out", out2, "--quiet").exit_code == 0
    np.testing.assert_array_equal(np.loadtxt(out2, dtype=np.int64)[perm], np.arange(M.n_vertices))


@pytest.mark.slow
def test_one_line_per_target_vertex_on_different_meshes(pair, tmp_path):
    root, M, _, _ = pair
    small = blob(2)
    save_mesh(small, tmp_path / "small.off")
    out = tmp_path / "T.txt"
    r = run(root / "source.off", tmp_path / "small.off", "--out", out, "--json")
    assert r.exit_code == 0, r.output
    T = np.loadtxt(out, dtype=np.int64)
    assert T.shape == (small.n_vertices,) and T.min() >= 0 and T.max() < M.n_vertices
    rep = json.loads(r.stdout)
    assert rep["n_source"] == M.n_vertices and rep["n_target"] == small.n_vertices


@pytest.mark.slow
def test_fmap_file_is_the_target_by_source_matrix(pair):
    """--fmap saves F: L2(SOURCE) -> L2(TARGET), (k_TARGET, k_SOURCE), the one match() returns."""
    root, M, N, _ = pair
    F_file = root / "F.npy"
    r = run(root / "source.off", root / "target.off", "--fmap", F_file, "--json")
    assert r.exit_code == 0, r.output
    F = np.load(F_file)
    res = match(M, N)
    assert F.shape == res.fmap.shape
    np.testing.assert_allclose(F, res.fmap, atol=1e-10)
    assert json.loads(r.stdout)["fmap_shape"] == list(F.shape)
    # direction: F takes the coefficients of f on SOURCE to those of f o T on TARGET
    kn, km = F.shape
    phi_m = res.source_basis.eigenvectors[:, :km]
    phi_n = res.target_basis.eigenvectors[:, :kn]
    a_n = res.target_basis.operators.mass_diagonal
    pullback = phi_n.T @ (a_n[:, None] * phi_m[res.p2p])
    np.testing.assert_allclose(F, pullback, atol=1e-6)


@pytest.mark.slow
def test_truth_prints_zero_error_for_the_exact_map(pair):
    root, _, _, perm = pair
    truth = root / "truth.txt"
    truth.write_text("\n".join(map(str, perm)) + "\n")
    r = run(root / "source.off", root / "target.off", "--truth", truth, "--json")
    assert r.exit_code == 0, r.output
    err = json.loads(r.stdout)["error"]["direct"]
    assert err["mean"] == 0.0 and err["n"] == perm.size
    r = run(root / "source.off", root / "target.off", "--truth", truth, "--quiet")
    assert "mean geodesic error 0.00" in r.output


@pytest.mark.slow
def test_truth_from_vts_files_with_sym(pair):
    """Two .vts files (1-based, one template point per line) and the source's mirror file."""
    root, M, _, perm = pair
    inv = np.argsort(perm)
    pts = np.array([3, 50, 200, 400, 640])
    (root / "s.vts").write_text("\n".join(str(v + 1) for v in pts) + "\n")
    (root / "t.vts").write_text("\n".join(str(inv[v] + 1) for v in pts) + "\n")
    (root / "s.sym.vts").write_text("\n".join(str(v + 1) for v in pts[::-1]) + "\n")
    r = run(
        root / "source.off",
        root / "target.off",
        "--truth",
        root / "s.vts",
        "--truth",
        root / "t.vts",
        "--sym",
        root / "s.sym.vts",
        "--json",
    )
    assert r.exit_code == 0, r.output
    err = json.loads(r.stdout)["error"]
    assert err["direct"]["mean"] == 0.0 and err["sym"]["mean"] > 0 and err["flipped"] is False


@pytest.mark.parametrize(
    "text, message",
    [
        ("1 2\n3\n", "line 2: expected two vertex indices"),
        ("1 2\n1 5\n", "line 2"),  # source vertex 1 used twice
        ("1 2\n5 99999\n", "line 2"),  # out of range
        ("a b\n", "line 1"),
        ("1 2\n0 99999999999999999999999999\n", "line 2: target vertex 99999999999999999999999999 is out of range"),
        ("-99999999999999999999999999 2\n", "line 1: source vertex -99999999999999999999999999 is out of range"),
    ],
)
def test_bad_landmark_files_give_one_line_naming_the_file(pair, tmp_path, text, message):
    root, _, _, _ = pair
    lm = tmp_path / "lm.txt"
    lm.write_text(text)
    r = run(root / "source.off", root / "target.off", "--landmarks", lm)
    assert r.exit_code == 1
    assert str(lm) in r.output and message in r.output and "Traceback" not in r.output
    assert len(r.output.strip().splitlines()) == 1


@pytest.mark.slow
def test_landmarks_are_used(pair, tmp_path):
    root, _, _, perm = pair
    inv = np.argsort(perm)
    lm = tmp_path / "lm.txt"
    lm.write_text("".join(f"{v} {inv[v]}\n" for v in (0, 100, 300, 500)))
    r = run(root / "source.off", root / "target.off", "--landmarks", lm, "--out", tmp_path / "T.txt", "--json")
    assert r.exit_code == 0, r.output
    assert json.loads(r.stdout)["landmarks"] == 4
    np.testing.assert_array_equal(np.loadtxt(tmp_path / "T.txt", dtype=np.int64), perm)


def test_bad_inputs_give_one_line_errors(pair, tmp_path):
    root, _, _, _ = pair
    r = run(tmp_path / "missing.off", root / "target.off")
    assert r.exit_code == 1 and "missing.off" in r.output and "not found" in r.output
    (tmp_path / "empty.off").write_text("OFF\n0 0 0\n")
    r = run(root / "source.off", tmp_path / "empty.off")
    assert r.exit_code == 1 and "empty.off" in r.output and "Traceback" not in r.output
    bad = tmp_path / "truth.txt"
    bad.write_text("0\n1\n")
    r = run(root / "source.off", root / "target.off", "--truth", bad)
    assert r.exit_code == 1 and "truth.txt" in r.output and "lines" in r.output
    r = run(root / "source.off", root / "target.off", "--sym", bad)
    assert r.exit_code == 2 and "--sym needs .vts ground truth" in r.output


@pytest.mark.slow
def test_the_map_shows_its_score_and_a_bad_one_is_named(pair, monkeypatch):
    """Every map ``match`` writes carries its ground-truth-free score (text and --json); the exact map of a
    permuted copy scores near 1 with no warning, and a map judged bad is still written but named on stderr
    with the remedy."""
    from dataclasses import replace

    import shapediffs.matching.quality as quality

    root, _, N, perm = pair
    out = root / "T_scored.txt"
    r = run(root / "source.off", root / "target.off", "--out", out, "--json")
    assert r.exit_code == 0, r.output
    q = json.loads(r.stdout)["quality"]
    assert q["score"] > 0.9 and not q["bad"] and q["coverage"] > 0.99 and q["reversed"] < 0.01
    assert "Warning" not in r.stderr
    r = run(root / "source.off", root / "target.off", "--out", out, "--quiet")
    assert f"map quality (no ground truth, 1 = best): score {score_text(q['score'])} (distortion" in r.stdout
    real = quality.map_quality
    monkeypatch.setattr(quality, "map_quality", lambda *a, **kw: replace(real(*a, **kw), coverage=0.0, reversed=1.0))
    r = run(root / "source.off", root / "target.off", "--out", out, "--quiet")
    assert r.exit_code == 0 and np.array_equal(np.loadtxt(out, dtype=np.int64), perm), r.output
    assert "Warning: the map is judged bad without ground truth (score 0." in r.stderr and "--landmarks" in r.stderr
    assert "Traceback" not in r.output


@pytest.mark.parametrize(
    "score, text", [(0.4176, "0.418"), (0.2996, "0.2996"), (0.55, "0.55"), (0.3, "0.30"), (0.05, "0.05")]
)
def test_scores_are_shown_on_their_side_of_the_thresholds(score, text):
    """A score printed as "0.42" must not be doubtful, one printed as "0.30" not bad: the fewest decimals
    (at least 2) that keep the shown value on the side of both thresholds the score is on."""
    from shapediffs.matching.quality import BAD_SCORE, DOUBTFUL_SCORE

    assert score_text(score) == text
    shown = float(text)
    assert all((shown < t) == (score < t) for t in (BAD_SCORE, DOUBTFUL_SCORE))
