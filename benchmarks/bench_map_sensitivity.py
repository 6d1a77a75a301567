"""How faithful are the differences of a map with a known error? Smooth against random map errors.

    python benchmarks/bench_map_sensitivity.py [--sets faust,tosca,scape,horse] [--members 5]
        [--errors 0.25,0.5,1,2,4] [--bands 1-10] [--snapped] [--seeds 2] [-k 64] [--basis lb]
        [--truth-floor] [--estimated DIR --lowpass 30] [--out benchmarks/results/map_sensitivity.json] [--quick]

The collections of ``bench_estimated_collections.py`` (the first ``--members`` shapes, the first one
the base, the other members' vertices shuffled), but instead of estimating the maps it takes the TRUE
maps ``T_i: N_i -> M`` and gives them an error of known size and kind, each member its own:

* ``smooth`` (a low-frequency error): the true map composed with a smooth near-identity self-map
  ``phi`` of the base ``M``, ``phi o T_i``. ``phi`` is the flow of a tangent field: an ambient field
  ``d = sum_j Phi_j c_j`` over the base's Laplace-Beltrami eigenfunctions ``j`` in ``--bands``
  (e.g. ``1-10``, ``c_j`` standard normal in R^3), taken along its tangent part in 4 steps, each
  step projected onto the surface (a vertex-to-point map: barycentric, so that no snapping to
  vertices adds an error of its own). The band sets the error's wavelength: ``1-10`` moves whole
  limbs and the torso's sides, about what a spectral map that is right but biased does.
* ``jitter`` (a random error): every image ``X_M[T_i(v)]`` moved by its own random tangent vector
  (normal in the tangent plane) and projected onto the surface: white noise of the same mean size.
* ``snapped`` (``--snapped``): the jittered image's nearest vertex of ``M``, a point-to-point map, as
  a correspondence between two tessellations snapped to vertices is (the ``.vts`` ground truth of
  FAUST_r, TOSCA and SCAPE is one); on the horse poses (one tessellation) the truth itself is exact.

Each field's amplitude is set so that the mean error over ``N_i``'s vertices, ``|X_M[T_i] - image|``,
is the requested percentage of ``sqrt(area(M))`` (``--errors``): the unit of the map errors of the
estimated-collections table. The differences (``--basis``, ``k``) of the perturbed maps are scored
against the true maps' with that benchmark's measures (``score``: per member
``||sv(D) - sv(D_true)|| / ||sv(D_true) - 1||``, median and worst; pairwise-distance correlation;
top-2 explained variance), ``--seeds`` draws per condition. ``thresholds`` in the JSON: per set,
kind, error kind and target, the largest map error at which the target holds (the median over the
seeds, linear interpolation in ``log(error)`` between the grid's errors; ``<min`` / ``>max`` outside).

``--truth-floor`` (``.vts`` sets): each member's true map against the true map routed through the next
member (``T_j o T_ij``, both from the ``.vts`` files): two equally valid point-to-point truths, each
snapped to vertices, scored against each other: the resolution of the reference itself.

``--estimated DIR`` (maps saved by ``bench_estimated_collections.py --save-maps DIR``): splits each
estimated map's error field ``e = image_est - X_M[T_i]`` (3-D, a function on ``N_i``) into its part in
``N_i``'s first ``--lowpass`` eigenfunctions and the rest, and scores the true map moved by each part
alone (projected onto the surface): which part of an estimated map's error makes its differences
unfaithful; each member's quality score (no ground truth) beside its sv errors; and, per pair of
estimators, the correlation of their smooth error fields (1: the same low-frequency error, a bias both
share, which no averaging of the two removes).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
import scipy.sparse as sp
from bench_estimated_collections import (
    DATA,
    ROOT,
    SETS,
    TARGETS,
    collection_differences,
    load_collection,
    log,
    results_head,
    score,
    truth_floor,
)

HERE = Path(__file__).resolve().parent
CACHE = ROOT / "build" / "bench_estimated_collections" / "eigen_cache"
STEPS = 4  #: steps of the smooth field's flow
NEIGHBOURS = 8  #: nearest vertices searched per closest point


def _project(mesh, points) -> sp.csr_matrix:
    from shapediffs.matching.surface import project_onto_surface

    return project_onto_surface(points, mesh.vertices, mesh.faces, neighbours=NEIGHBOURS)


def tangent_part(vectors, normals):
    """The part of each row of ``vectors`` orthogonal to the unit row of ``normals``."""
    n = normals / np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-300)
    return vectors - (vectors * n).sum(1, keepdims=True) * n


def smooth_field(base_basis, band, rng) -> np.ndarray:
    """``(n_M, 3)`` ambient field ``sum_j Phi_j c_j`` over the eigenfunctions ``band = (lo, hi)`` (inclusive)."""
    lo, hi = band
    phi = base_basis.eigenvectors[:, lo : hi + 1]
    return phi @ rng.standard_normal((phi.shape[1], 3))


def flow(mesh, field, amplitude) -> sp.csr_matrix:
    """``(n_M, n_M)`` vertex-to-point map ``phi``: each vertex of ``mesh`` moved along the tangent part of
    ``amplitude * field`` (interpolated at the moving point) in :data:`STEPS` steps, each projected onto
    the surface."""
    X, normals = mesh.vertices, mesh.vertex_normals
    P = sp.identity(mesh.n_vertices, format="csr")
    p = X.copy()
    for _ in range(STEPS):
        p = p + tangent_part(P @ field, P @ normals) * (amplitude / STEPS)
        P = _project(mesh, p)
        p = P @ X
    return P


def jitter(mesh, T, amplitude, rng) -> sp.csr_matrix:
    """``(n_N, n_M)`` vertex-to-point map: each image ``X_M[T[v]]`` moved by ``amplitude`` times a
    standard normal tangent vector, projected onto the surface."""
    X = mesh.vertices[T]
    step = tangent_part(rng.standard_normal(X.shape), mesh.vertex_normals[T]) * amplitude
    return _project(mesh, X + step)


def snapped(mesh, T, amplitude, rng) -> np.ndarray:
    """``(n_N,)`` point-to-point map: the nearest vertex of ``M`` to each image jittered as in :func:`jitter`."""
    from shapediffs.maps import nearest_neighbors

    X = mesh.vertices[T]
    step = tangent_part(rng.standard_normal(X.shape), mesh.vertex_normals[T]) * amplitude
    return nearest_neighbors(X + step, mesh.vertices)


def map_error_pct(mesh, T, P) -> float:
    """Mean ``|X_M[T] - image|`` over the rows (``P``: sparse ``(n_N, n_M)`` or an ``(n_N,)`` p2p map),
    percent of ``sqrt(area(M))``."""
    X = mesh.vertices
    image = P @ X if sp.issparse(P) else X[P]
    return float(100 * np.linalg.norm(image - X[T], axis=1).mean() / np.sqrt(mesh.area))


def calibrated(make, target_pct, unit) -> tuple[sp.csr_matrix, float]:
    """``make(amplitude) -> (P, error %)`` at the amplitude whose error is ``target_pct`` (within 3 %):
    secant steps on the amplitude from ``target_pct / 100 * unit``."""
    a = target_pct / 100 * unit
    for _ in range(6):
        P, err = make(a)
        if abs(err - target_pct) <= 0.03 * target_pct or err <= 0:
            break
        a *= target_pct / err
    return P, err


def perturbed_maps(meshes, true_maps, kind, band, target_pct, rng, base_basis):
    """One perturbed map per member (``None`` for the base) and their errors in %."""
    M = meshes[0]
    unit = np.sqrt(M.area)
    out, errs = [None], []
    for T in true_maps[1:]:
        if kind == "smooth":
            d = smooth_field(base_basis, band, rng)
            d /= np.linalg.norm(tangent_part(d, M.vertex_normals), axis=1).mean()

            def make(a, d=d, T=T):
                P = flow(M, d, a)[T]
                return P, map_error_pct(M, T, P)
        else:
            how = jitter if kind == "jitter" else snapped

            def make(a, T=T, how=how):
                P = how(M, T, a / np.sqrt(np.pi / 2), rng)  # mean norm of a 2-D standard normal: sqrt(pi/2)
                return P, map_error_pct(M, T, P)

        P, err = calibrated(make, target_pct, unit)
        out.append(P)
        errs.append(round(err, 3))
    return out, errs


def _measures(s) -> dict:
    keep = ("sv_median", "sv_worst", "distance_correlation")
    out = {"map_error_pct": s["map_error_pct"]}
    for kind in ("area", "conformal"):
        r = s[kind]
        out[kind] = {key: r[key] for key in keep}
        out[kind]["sv_error"] = r["sv_error"]
        out[kind]["top2_ev_gap"] = round(
            abs(r["top2_explained_variance_true"] - r["top2_explained_variance_estimate"]), 4
        )
    return out


def thresholds(conditions, errors) -> dict:
    """Per kind and target: the largest map error at which the target holds, the median over seeds of
    each measure interpolated in ``log(error)``; ``"<min"`` / ``">max"`` when it fails / holds on the grid."""
    out = {}
    for kind in ("area", "conformal"):
        out[kind] = {}
        for target in TARGETS:
            key = "top2_ev_gap" if target == "top2_explained_variance" else target
            vals = []
            for e in errors:
                seeds = conditions[str(e)]
                v = [s[kind][key] for s in seeds if s[kind][key] is not None]
                vals.append(float(np.median(v)) if v else np.nan)
            ok = [(v >= TARGETS[target]) if target == "distance_correlation" else (v <= TARGETS[target]) for v in vals]
            if not ok[0]:
                out[kind][target] = "<min"
                continue
            if all(ok):
                out[kind][target] = ">max"
                continue
            i = ok.index(False)  # first failing grid error; i - 1 holds
            t, (v0, v1) = TARGETS[target], (vals[i - 1], vals[i])
            frac = (t - v0) / (v1 - v0) if v1 != v0 else 0.0
            le = np.log(errors[i - 1]) + frac * (np.log(errors[i]) - np.log(errors[i - 1]))
            out[kind][target] = round(float(np.exp(le)), 3)
    return out


def estimated_parts(meshes, true_maps, est_maps, lowpass, args, true) -> dict:
    """The estimated maps' error split into its first ``lowpass`` eigenfunctions of each member and the
    rest; each part alone added to the true images (projected onto the base), scored against the truth.
    Also each member's quality score without ground truth (:func:`shapediffs.matching.quality.map_quality`
    of the map, a soft map's corner of largest weight), to compare with its sv errors."""
    from shapediffs.bases import lb_basis
    from shapediffs.matching.quality import map_quality

    M = meshes[0]
    X = M.vertices
    BM = lb_basis(M, lowpass, cache_dir=CACHE)
    parts = {"estimate": [None], "smooth part": [None], "rest": [None]}
    quality, lows = [], []
    for mesh, T, E in zip(meshes[1:], true_maps[1:], est_maps[1:], strict=True):
        image = E @ X if sp.issparse(E) else X[E]
        e = image - X[T]
        B = lb_basis(mesh, lowpass, cache_dir=CACHE)
        low = B.eigenvectors @ (B.eigenvectors.T @ (B.operators.mass_diagonal[:, None] * e))
        lows.append((low, B.operators.mass_diagonal))
        parts["estimate"].append(E)
        parts["smooth part"].append(_project(M, X[T] + low))
        parts["rest"].append(_project(M, X[T] + (e - low)))
        p2p = np.asarray(E.argmax(axis=1)).ravel() if sp.issparse(E) else E
        quality.append(round(map_quality(BM, B, p2p, k=min(30, lowpass)).score, 3))
    out = {}
    for name, maps in parts.items():
        out[name] = _measures(score(true, collection_differences(meshes, maps, args), true_maps, maps, M))
    out["quality_score"] = quality
    return out, lows


def _correlations(lows_a, lows_b) -> list:
    """Per member: the correlation (area inner product on the member) of two estimators' smooth error fields."""
    out = []
    for (u, a), (v, _) in zip(lows_a, lows_b, strict=True):
        uv, uu, vv = ((a[:, None] * x * y).sum() for x, y in ((u, v), (u, u), (v, v)))
        out.append(round(float(uv / np.sqrt(uu * vv)), 3))
    return out


def _band(text):
    lo, hi = (int(x) for x in text.split("-"))
    if not 1 <= lo <= hi:
        raise argparse.ArgumentTypeError(f"band {text!r}: need 1 <= lo <= hi (LB eigenfunctions, 0 is constant)")
    return lo, hi


def run_set(name, args, log):
    from shapediffs.bases import lb_basis

    folder_name = SETS[name][0]
    if not (DATA / folder_name).is_dir():
        return {"skipped": f"needs ../shared/data/{folder_name}"}
    meshes, true_maps = load_collection(name, args.members, args.seed)
    true = collection_differences(meshes, true_maps, args)
    base_basis = lb_basis(meshes[0], max(hi for _, hi in args.bands) + 1, cache_dir=CACHE)
    out = {"shapes": [m.name for m in meshes], "n_vertices": [int(m.n_vertices) for m in meshes], "conditions": {}}
    kinds = [("jitter", None)] + [("snapped", None)] * args.snapped + [("smooth", b) for b in args.bands]
    kinds = kinds if args.errors else []
    for kind, band in kinds:
        label = kind if band is None else f"smooth {band[0]}-{band[1]}"
        runs = {}
        for e in args.errors:
            runs[str(e)] = []
            for seed in range(args.seeds):
                rng = np.random.default_rng([seed, int(round(100 * e)), 0 if band is None else band[1]])
                t0 = time.perf_counter()
                maps, errs = perturbed_maps(meshes, true_maps, kind, band, e, rng, base_basis)
                s = _measures(score(true, collection_differences(meshes, maps, args), true_maps, maps, meshes[0]))
                runs[str(e)].append(s)
                log(
                    f"{name} {label} {e}% (seed {seed}): errors {errs}, area sv {s['area']['sv_median']}/"
                    f"{s['area']['sv_worst']}, conformal {s['conformal']['sv_median']}/{s['conformal']['sv_worst']}"
                    f" ({time.perf_counter() - t0:.1f} s)"
                )
        out["conditions"][label] = runs
    out["thresholds"] = {label: thresholds(runs, args.errors) for label, runs in out["conditions"].items()}
    if args.truth_floor:
        floor = truth_floor(name, args)
        out["truth_floor"] = None if floor is None else dict(_measures(floor), routes=floor["routes"])
        if out["truth_floor"] is not None:
            f = out["truth_floor"]
            log(
                f"{name} truth floor: area sv {f['area']['sv_median']}/{f['area']['sv_worst']}, "
                f"conformal {f['conformal']['sv_median']}/{f['conformal']['sv_worst']}, map error {f['map_error_pct']}"
            )
    if args.estimated:
        out["estimated"], lows = {}, {}
        for path in sorted(Path(args.estimated).glob(f"{name}.*.npz")):
            estimator = path.name.split(".")[1]
            est = _load_maps(path, len(meshes))
            r, lows[estimator] = estimated_parts(meshes, true_maps, est, args.lowpass, args, true)
            out["estimated"][estimator] = r
            log(f"{name} {estimator}: " + ", ".join(f"{p} area sv {r[p]['area']['sv_median']}" for p in parts(r)))
        names = sorted(lows)
        out["smooth_error_correlation"] = {
            f"{a} ~ {b}": _correlations(lows[a], lows[b]) for i, a in enumerate(names) for b in names[i + 1 :]
        }
    return out


def parts(r) -> list:
    """The names of the error parts in one estimator's ``estimated`` entry."""
    return [p for p in r if p != "quality_score"]


def _load_maps(path, n):
    """The maps of one estimator saved by ``bench_estimated_collections.py --save-maps``."""
    from bench_estimated_collections import load_maps

    maps = load_maps(path)
    if len(maps) != n:
        raise SystemExit(f"{path}: {len(maps)} maps for {n} shapes; rerun with the same --members")
    return maps


def table(res, errors) -> str:
    """Markdown: per set and error kind, area and conformal sv median / worst at each map error."""
    rows = [
        "| collection | map error | " + " | ".join(f"{e} %: area / conformal median (worst)" for e in errors) + " |",
        "|---|---|" + "---|" * len(errors),
    ]
    for name, r in res.items():
        if not isinstance(r, dict) or "conditions" not in r:
            continue
        for label, runs in r["conditions"].items():
            cells = []
            for e in errors:
                a = np.median([s["area"]["sv_median"] for s in runs[str(e)]])
                aw = np.median([s["area"]["sv_worst"] for s in runs[str(e)]])
                c = np.median([s["conformal"]["sv_median"] for s in runs[str(e)]])
                cw = np.median([s["conformal"]["sv_worst"] for s in runs[str(e)]])
                cells.append(f"{a:.2f} ({aw:.2f}) / {c:.2f} ({cw:.2f})")
            rows.append(f"| {name} | {label} | " + " | ".join(cells) + " |")
    return "\n".join(rows)


def threshold_table(res) -> str:
    """Markdown: per set and error kind, the largest map error (%) at which each target holds, area / conformal."""
    rows = [
        "| collection | map error | " + " | ".join(f"{t} (area / conformal)" for t in TARGETS) + " |",
        "|---|---|" + "---|" * len(TARGETS),
    ]
    for name, r in res.items():
        if not isinstance(r, dict) or not r.get("thresholds"):
            continue
        for label, th in r["thresholds"].items():
            cells = [f"{th['area'][t]} / {th['conformal'][t]}" for t in TARGETS]
            rows.append(f"| {name} | {label} | " + " | ".join(cells) + " |")
    rows = rows if len(rows) > 2 else []
    floors = [(name, r["truth_floor"]) for name, r in res.items() if isinstance(r, dict) and r.get("truth_floor")]
    if floors:
        rows += [
            "",
            "| collection | truth against truth routed | map error % | area sv median / worst "
            "| conformal sv median / worst |",
            "|---|---|---|---|---|",
        ]
        for name, f in floors:
            rows.append(
                f"| {name} | {'; '.join(f['routes'])} | {np.mean(f['map_error_pct']):.2f} "
                f"| {f['area']['sv_median']:.2f} / {f['area']['sv_worst']:.2f} "
                f"| {f['conformal']['sv_median']:.2f} / {f['conformal']['sv_worst']:.2f} |"
            )
    return "\n".join(rows)


def estimated_table(res) -> str:
    """Markdown: per set and estimator, the sv errors of the estimate and of its error's two parts alone."""
    rows = [
        "| collection | estimator | quality score per member | part of the error | map error % mean "
        "| area sv median / worst | conformal sv median / worst |",
        "|---|---|---|---|---|---|---|",
    ]
    for name, r in res.items():
        if not isinstance(r, dict):
            continue
        for estimator, e in r.get("estimated", {}).items():
            score = ", ".join(f"{q:.2f}" for q in e["quality_score"])
            for part in parts(e):
                m = e[part]
                rows.append(
                    f"| {name} | {estimator} | {score} | {part} | {np.mean(m['map_error_pct']):.2f} "
                    f"| {m['area']['sv_median']:.2f} / {m['area']['sv_worst']:.2f} "
                    f"| {m['conformal']['sv_median']:.2f} / {m['conformal']['sv_worst']:.2f} |"
                )
    return "\n".join(rows)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--sets", default="faust,tosca,scape,horse")
    p.add_argument("--members", type=int, default=5, help="shapes per collection, the base included")
    p.add_argument(
        "--errors", default="0.25,0.5,1,2,4", help="mean map errors, %% of sqrt(area) ('': none, with --estimated)"
    )
    p.add_argument("--bands", default="1-10", help="comma-separated eigenfunction bands of the smooth errors")
    p.add_argument("--snapped", action="store_true", help="also the jittered maps snapped to vertices")
    p.add_argument("--truth-floor", action="store_true", help="also two .vts truths against each other")
    p.add_argument("--seeds", type=int, default=2, help="draws per condition")
    p.add_argument("-k", "--k", type=int, default=64)
    p.add_argument("--basis", choices=("lb", "lb-hat"), default="lb", help="basis of the differences")
    p.add_argument("--seed", type=int, default=0, help="seed of the vertex shuffles")
    p.add_argument("--estimated", default=None, help="folder of maps saved by bench_estimated_collections.py")
    p.add_argument("--lowpass", type=int, default=30, help="eigenfunctions of the estimated errors' smooth part")
    p.add_argument("--out", default=None)
    p.add_argument("--quick", action="store_true", help="FAUST, 3 shapes, errors 0.5 and 2, one seed")
    args = p.parse_args(argv)
    args.errors = [float(x) for x in args.errors.split(",") if x.strip()]
    args.bands = [_band(b.strip()) for b in args.bands.split(",")]
    sets = [s.strip() for s in args.sets.split(",")]
    if args.quick:
        sets, args.members, args.errors, args.seeds = ["faust"], min(args.members, 3), [0.5, 2.0], 1
    for name in sets:
        if name not in SETS:
            p.error(f"unknown set {name!r}; known: {', '.join(SETS)}")
    out_path = Path(args.out or (HERE / "results" / "map_sensitivity.json"))

    from shapediffs._atomic import write_json

    res = results_head(
        "bench_map_sensitivity.py", argv, basis=args.basis, k=args.k, errors=args.errors, targets=TARGETS
    )
    for name in sets:
        res[name] = run_set(name, args, log)
        write_json(out_path, res)
    log(f"wrote {out_path}")
    if args.errors:
        print(table(res, args.errors))
    if args.errors or args.truth_floor:
        print(threshold_table(res))
    if args.estimated:
        print(estimated_table(res))
    return res


if __name__ == "__main__":
    main()
