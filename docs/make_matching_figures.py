"""Make the pictures of docs/matching.md (run from the repository root).

    python docs/make_matching_figures.py                      # both figures into docs/img/
    python docs/make_matching_figures.py transfer --out build/img
    python docs/make_matching_figures.py curves --results benchmarks/results/matching.json

``transfer``: the first FAUST_r test pair (source ``tr_reg_002``, target
``tr_reg_007``): the source's coordinates as RGB colours, pulled to the target
by a map ``T: target -> source`` (target vertex ``i`` takes the colour of
source vertex ``T[i]``): the ground truth (``.vts`` template correspondence),
``shapediffs.matching.match`` with its defaults and pyfmaps' README pipeline.
Each panel's title gives its mean geodesic error x100 against the ``.vts``
ground truth (and against the mirrored one). Needs ``../shared/data/FAUST_r5k_BCICP``.

``curves``: the fraction of ground-truth points under each geodesic error,
ours against pyfmaps, per data set, from a ``benchmarks/bench_matching.py``
results file (the numbers of the table in docs/benchmarks.md).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "benchmarks"))
FAUST = ROOT / ".." / "shared" / "data" / "FAUST_r5k_BCICP"


def _pyplot():
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    return plt


def _draw(ax, mesh, rgb, title):
    """One mesh, its vertices coloured ``rgb`` ``(n, 3)``, seen from the front (FAUST: y up, facing +z)."""
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    v = np.asarray(mesh.vertices)[:, [0, 2, 1]]  # matplotlib's z is up
    f = np.asarray(mesh.faces)
    n = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
    shade = 0.5 + 0.5 * np.abs(n @ np.array([0.3, -1.0, 0.3]) / np.linalg.norm([0.3, -1.0, 0.3]))
    c = np.clip(rgb[f].mean(axis=1) * shade[:, None], 0, 1)
    ax.add_collection3d(Poly3DCollection(v[f], facecolors=c, edgecolors="none", linewidths=0))
    lo, hi = v.min(0), v.max(0)
    for set_lim, a, b in zip((ax.set_xlim, ax.set_ylim, ax.set_zlim), lo, hi, strict=False):
        set_lim(a, b)
    ax.view_init(elev=5, azim=-90)
    ax.set_box_aspect(hi - lo, zoom=1.05)
    ax.set_axis_off()
    ax.set_title(title, fontsize=8)


def transfer(out: Path):
    import _matching_data as data
    import _matching_run as mr

    from shapediffs.correspondence import read_vts, template_correspondence
    from shapediffs.matching.evaluate import evaluate_vts
    from shapediffs.mesh import load_mesh
    from shapediffs.plots import save_figure

    if msg := data.missing(FAUST):
        raise SystemExit(msg)
    pair = data.faust_pairs(1)[0]
    a, b = load_mesh(pair.source), load_mesh(pair.target)
    va = read_vts(FAUST / "corres" / f"{a.name}.vts", a.n_vertices)
    vb = read_vts(FAUST / "corres" / f"{b.name}.vts", b.n_vertices)
    sa = read_vts(FAUST / "corres" / f"{a.name}.sym.vts", a.n_vertices)
    maps = {
        "ground truth (.vts)": template_correspondence(va, vb, b.vertices),
        "ours": mr.run_ours(pair)["T"],
        "pyfmaps": mr.run_pyfmaps(pair)["T"],
    }
    lo, hi = a.vertices.min(0), a.vertices.max(0)
    rgb = (a.vertices - lo) / (hi - lo)
    plt = _pyplot()
    fig = plt.figure(figsize=(11, 4.6))
    _draw(fig.add_subplot(1, 4, 1, projection="3d"), a, rgb, f"source {a.name}: xyz as RGB")
    for i, (name, T) in enumerate(maps.items()):
        ev = evaluate_vts(a, T, va, vb, sym_source=sa)
        title = (
            f"{b.name}: {name}\nerror x100 {100 * ev.errors.mean():.2f} (vs mirror {100 * ev.sym_errors.mean():.1f})"
        )
        _draw(fig.add_subplot(1, 4, i + 2, projection="3d"), b, rgb[T], title)
    fig.subplots_adjust(wspace=0.0)
    path = save_figure(fig, out / "matching_transfer.png")
    print(f"wrote {path}")


def curves(out: Path, results: Path):
    from shapediffs.plots import save_figure

    res = json.loads(results.read_text())
    names = {"faust": "FAUST_r", "scape": "SCAPE_r", "tosca": "TOSCA humans", "large": "larger meshes"}
    cases = [(k, v) for k, v in res["cases"].items() if k in names and "summary" in v]
    if not cases:
        raise SystemExit(f"{results}: no accuracy cases (faust / scape / tosca / large) to plot")
    plt = _pyplot()
    fig, axes = plt.subplots(1, len(cases), figsize=(3.3 * len(cases), 3.1), sharey=True, squeeze=False)
    for ax, (key, c) in zip(axes[0], cases, strict=False):
        for tool, style in (("ours", "-"), ("pyfmaps", "--")):
            s = c["summary"].get(tool)
            if s is None:
                continue
            t = 100 * np.asarray(s["curve"]["thresholds"])
            ax.plot(t, s["curve"]["fraction"], style, label=f"{tool} (mean {s['mean_x100']:.2f})")
        n_o, n_p = (c["summary"].get(t, {}).get("n_pairs") for t in ("ours", "pyfmaps"))
        extra = f" (pyfmaps {n_p})" if n_p is not None and n_p != n_o else ""
        ax.set_title(f"{names[key]}, {n_o} pairs{extra}", fontsize=9)
        ax.set_xlabel("geodesic error x100 (of sqrt(area))")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="lower right")
        ax.set_xlim(0, t.max())
    axes[0][0].set_ylabel("fraction of points with smaller error")
    axes[0][0].set_ylim(0, 1)
    path = save_figure(fig, out / "matching_curves.png")
    print(f"wrote {path}")


def main(argv=None):
    p = argparse.ArgumentParser(description="pictures of docs/matching.md")
    p.add_argument("what", nargs="*", help="transfer and/or curves (default: both)")
    p.add_argument("--out", type=Path, default=ROOT / "docs" / "img")
    p.add_argument("--results", type=Path, default=ROOT / "benchmarks" / "results" / "matching.json")
    args = p.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    what = args.what or ("transfer", "curves")
    if bad := sorted(set(what) - {"transfer", "curves"}):
        p.error(f"unknown figure(s) {', '.join(bad)}: choose transfer and/or curves")
    if "curves" in what:
        curves(args.out, args.results)
    if "transfer" in what:
        transfer(args.out)


if __name__ == "__main__":
    main()
