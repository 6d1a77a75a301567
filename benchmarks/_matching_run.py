"""Running both matchers on a pair, the stage floors, and scoring the maps (for ``bench_matching.py``).

* ours: ``shapediffs.load_mesh`` on both files, then ``shapediffs.matching.match``
  with its defaults but for :data:`OURS_OPTIONS` (``MatchResult.seconds`` gives its stages);
* pyfmaps: the README pipeline, call for call: ``TriMesh.load(area_normalize=True,
  center=True)``, ``FunctionalMapping``, ``preprocess(descr_type="WKS",
  subsample_step=2)`` (its defaults: 200 eigenpairs, 100 WKS energies, every
  second one kept), ``fit(K=30, w_descr=1, w_lap=0.1, w_dcomm=1, w_orient=1)``,
  ``zoomout_refine(nit=16, step=5)`` (30 -> 110) and ``get_p2p`` of the result.
  The spectrum is computed by ``TriMesh.process(200)`` first (what
  ``preprocess`` runs), so that bases and descriptors are timed apart.

Both maps are ``T: N -> M`` (pyfmaps' ``p2p_21``: mesh2 -> mesh1, mesh1 = source).
:func:`speed_run` times one tool in a fresh process (this file run as a script).
"""

from __future__ import annotations

import json
import subprocess
import sys
import time
import traceback
from pathlib import Path
from types import SimpleNamespace

import numpy as np

STAGES = ("load", "bases", "descriptors", "fit", "refine", "p2p")
PYFMAPS = {
    "K": 30,
    "w_descr": 1.0,
    "w_lap": 0.1,
    "w_dcomm": 1.0,
    "w_orient": 1.0,
    "nit": 16,
    "step": 5,
    "k_process": 200,
}
#: ``--quick`` only (smoke test on tiny meshes): smaller sizes, same calls.
PYFMAPS_QUICK = {**PYFMAPS, "K": 10, "nit": 4, "k_process": 40}


class _Clock:
    def __init__(self):
        self.seconds: dict[str, float] = {}
        self._t = time.perf_counter()

    def lap(self, name):
        t = time.perf_counter()
        self.seconds[name] = self.seconds.get(name, 0.0) + t - self._t
        self._t = t


def _stage_of(name: str) -> str:
    """Our pipeline's stage names mapped onto the benchmark's six (unknown names kept)."""
    n = name.lower()
    for key, stage in (
        ("load", "load"),
        ("basis", "bases"),
        ("bases", "bases"),
        ("eig", "bases"),
        ("descr", "descriptors"),
        ("fit", "fit"),
        ("refine", "refine"),
        ("zoom", "refine"),
        ("icp", "refine"),
        ("p2p", "p2p"),
        ("convert", "p2p"),
    ):
        if key in n:
            return stage
    return name


#: ``MatchOptions`` fields ``run_ours`` changes from the defaults (``bench_matching.py --competing``,
#: ``--refine-for``).
OURS_OPTIONS: dict = {}


def run_ours(pair) -> dict:
    from shapediffs.matching.pipeline import MatchOptions, match
    from shapediffs.mesh import load_mesh

    t0 = time.perf_counter()
    clock = _Clock()
    a, b = load_mesh(pair.source), load_mesh(pair.target)
    clock.lap("load")
    res = match(a, b, options=MatchOptions(**OURS_OPTIONS))
    total = time.perf_counter() - t0
    stages = dict(clock.seconds)
    for k, v in res.seconds.items():
        s = _stage_of(k)
        stages[s] = stages.get(s, 0.0) + float(v)
    return {
        "T": np.asarray(res.p2p),
        "stages_s": stages,
        "total_s": total,
        "raw_stages_s": dict(res.seconds),
        "k": [int(res.fmap.shape[0]), int(res.fmap.shape[1])],
    }


def run_pyfmaps(pair, params=None) -> dict:
    from pyFM.functional import FunctionalMapping
    from pyFM.mesh import TriMesh

    p = params or PYFMAPS
    t0 = time.perf_counter()
    clock = _Clock()
    m1 = TriMesh.load(str(pair.source), area_normalize=True, center=True)
    m2 = TriMesh.load(str(pair.target), area_normalize=True, center=True)
    clock.lap("load")
    m1.process(p["k_process"])
    m2.process(p["k_process"])
    clock.lap("bases")
    model = FunctionalMapping(m1, m2)
    model.preprocess(descr_type="WKS", subsample_step=2, k_process=p["k_process"])
    clock.lap("descriptors")
    model.fit(K=p["K"], w_descr=p["w_descr"], w_lap=p["w_lap"], w_dcomm=p["w_dcomm"], w_orient=p["w_orient"])
    clock.lap("fit")
    fm = model.zoomout_refine(nit=p["nit"], step=p["step"])
    clock.lap("refine")
    T = model.get_p2p(fm)
    clock.lap("p2p")
    return {
        "T": np.asarray(T, dtype=np.int64),
        "stages_s": clock.seconds,
        "total_s": time.perf_counter() - t0,
        "k": list(fm.shape),
    }


def guarded(fn, pair) -> dict:
    """``fn(pair)``; a failure is recorded as ``{"error": ...}`` instead of stopping the run."""
    try:
        return fn(pair)
    except Exception as exc:  # noqa: BLE001  (a tool failing on one pair is a result, not a crash of the benchmark)
        return {"error": f"{type(exc).__name__}: {exc}", "traceback": traceback.format_exc(limit=4)}


SYM_POINTS = 1000


def score(pair, maps: dict, *, geodesics: str = "flip") -> dict:
    """Errors of each map in ``maps`` (name -> T) against the pair's ground truth (and its mirror).

    Direct errors at every ground-truth point; errors against the symmetric
    ground truth (only used to tell a left/right flip) at ``SYM_POINTS`` random
    ones (seeded, the same for every map): far pairs are the slow ones to measure.
    All queries go to one ``pairwise_geodesics`` call, so that a pair of
    vertices common to several maps is measured once.

    Returns name -> ``{"errors", "sym_errors", "eval_s"}`` (normalised errors).
    """
    from shapediffs.matching.evaluate import pairwise_geodesics
    from shapediffs.mesh import load_mesh

    mesh = load_mesh(pair.source)
    at = pair.target_vertices
    sub = np.sort(np.random.default_rng(0).choice(at.size, min(SYM_POINTS, at.size), replace=False))
    a, b, slots = [], [], []
    for name, T in maps.items():
        T = np.asarray(T)
        a.append(T[at])
        b.append(pair.truth)
        slots.append((name, "errors"))
        if pair.sym is not None:
            a.append(T[at[sub]])
            b.append(pair.sym[sub])
            slots.append((name, "sym_errors"))
    t0 = time.perf_counter()
    used = geodesics
    try:
        d = pairwise_geodesics(mesh, np.concatenate(a), np.concatenate(b), geodesics=geodesics)
    except ValueError as exc:  # flip geodesics on a non-manifold mesh (SCAPE_r has some): heat instead, recorded
        if geodesics != "flip" or "edge-manifold" not in str(exc):
            raise
        used = "heat"
        d = pairwise_geodesics(mesh, np.concatenate(a), np.concatenate(b), geodesics="heat")
    d = d / np.sqrt(mesh.area)
    dt = time.perf_counter() - t0
    out = {name: {"errors": None, "sym_errors": None, "eval_s": dt, "geodesics": used} for name in maps}
    ends = np.cumsum([x.size for x in a])
    for (name, key), lo, hi in zip(slots, np.r_[0, ends[:-1]], ends, strict=False):
        out[name][key] = d[lo:hi]
    return out


def geodesics_check(pair, T, n_points: int, seed: int = 0) -> dict:
    """Default (flip) errors against MMP (``geodesics="exact"``) on ``n_points`` random ground-truth points."""
    from shapediffs.matching.evaluate import geodesic_errors
    from shapediffs.mesh import load_mesh

    mesh = load_mesh(pair.source)
    sub = np.random.default_rng(seed).choice(pair.truth.size, min(n_points, pair.truth.size), replace=False)
    res = {}
    for g in ("flip", "heat", "exact"):
        t0 = time.perf_counter()
        res[g] = geodesic_errors(mesh, T, pair.truth[sub], target_vertices=pair.target_vertices[sub], geodesics=g)
        res[g + "_s"] = time.perf_counter() - t0
    ex = res["exact"]
    near = ex < 0.05
    pos = near & (ex > 0)
    return {
        "n_points": int(sub.size),
        "mean_x100": {g: float(100 * res[g].mean()) for g in ("flip", "heat", "exact")},
        "seconds": {g: float(res[g + "_s"]) for g in ("flip", "heat", "exact")},
        "flip_minus_exact_max_x100": float(100 * np.max(res["flip"] - ex)),
        "flip_minus_exact_max_x100_below_0.05": float(100 * np.max((res["flip"] - ex)[near])) if near.any() else None,
        "heat_over_exact_median_ratio_below_0.05": float(np.median(res["heat"][pos] / ex[pos])) if pos.any() else None,
    }


# ---------------------------------------------------------------------------
# floors: the dominant unavoidable kernel of each stage, on the same pair
# ---------------------------------------------------------------------------


def _best(fn, repeat=3):
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def _parse(path):
    with open(path, "rb") as fh:
        data = fh.read()
    head_end = data.index(b"\n", data.index(b"\n") + 1) + 1
    return np.fromstring(data[head_end:].decode("ascii"), sep=" ")


def floors(pair, k_basis: int, k_final: int, n_descr: int) -> dict:
    """Per-stage floors for one pair (both meshes), with what each one is.

    * load: reading both files and parsing their numbers (``np.fromstring``);
    * bases: per mesh one sparse factorisation of ``W + sigma A`` and ``3 k``
      solve pairs (``bench_pipelines.eigen_floor``, the floor of the collection benchmarks);
    * descriptors: per mesh one GEMM ``(phi**2) @ weights``, ``(n, k) x (k, n_descr)``;
    * fit: per mesh projecting the descriptors, ``phi.T @ (a * D)``, ``(k, n) x (n, n_descr)``;
    * refine and p2p: one nearest-neighbour query of every target vertex among
      the source vertices in ``k_final`` dimensions (``maps.nearest_neighbors``,
      the float32 block kernel).
    """
    from bench_pipelines import eigen_floor

    from shapediffs.maps import nearest_neighbors
    from shapediffs.mesh import load_mesh
    from shapediffs.operators import laplacian_operators

    rng = np.random.default_rng(0)
    out = {"load": _best(lambda: (_parse(pair.source), _parse(pair.target)))}
    bases = descr = fit = 0.0
    sizes = []
    for path in (pair.source, pair.target):
        m = load_mesh(path)
        ops = laplacian_operators(m)
        bases += eigen_floor(ops.stiffness, ops.mass, k_basis, repeat=1)["total_s"]
        phi = rng.standard_normal((m.n_vertices, k_basis))
        w = rng.random((k_basis, n_descr))
        descr += _best(lambda phi=phi, w=w: (phi**2) @ w)
        D = rng.standard_normal((m.n_vertices, n_descr))
        a = ops.mass_diagonal
        fit += _best(lambda phi=phi, a=a, D=D: phi.T @ (a[:, None] * D))
        sizes.append(m.n_vertices)
    out.update(bases=bases, descriptors=descr, fit=fit)
    xs = rng.standard_normal((sizes[0], k_final))
    xt = rng.standard_normal((sizes[1], k_final))
    nn = _best(lambda: nearest_neighbors(xt, xs), repeat=2)
    out.update(refine=nn, p2p=nn)
    return {
        "stages_s": out,
        "total_s": sum(out.values()),
        "definitions": {
            "load": "read + np.fromstring of both files",
            "bases": f"per mesh: one SuperLU factorisation of W + sigma A and {3 * k_basis} solves",
            "descriptors": f"per mesh: (phi**2) @ W, ({'n'}, {k_basis}) x ({k_basis}, {n_descr})",
            "fit": f"per mesh: phi.T @ (a * D), ({k_basis}, n) x (n, {n_descr})",
            "refine": f"one NN query of all target vertices in {k_final} dimensions",
            "p2p": f"one NN query of all target vertices in {k_final} dimensions",
        },
        "k_basis": k_basis,
        "k_final": k_final,
        "n_descr": n_descr,
    }


#: Variants of the refinement case: (name, MatchOptions keywords).
REFINEMENT_VARIANTS = (
    ("discrete", {"refine": "discrete"}),
    ("zoomout", {"refine": "zoomout", "conversion": "nn"}),
    ("zoomout-adjoint", {"refine": "zoomout", "conversion": "adjoint"}),
    ("zoomout-bijective", {"refine": "zoomout", "conversion": "bijective"}),
    ("icp", {"refine": "icp", "conversion": "nn"}),
    ("none", {"refine": "none", "conversion": "nn"}),
)


def run_refinements(pair) -> dict:
    """Ours with each refinement / conversion of :data:`REFINEMENT_VARIANTS` on one pair, from the same bases.

    The bases are computed once (by the first variant, at the largest sizes any
    variant needs) and passed to the others, so that the variants differ only
    in their ``refine`` and ``convert`` stages. Returns name -> ``{"T", "seconds"}``.
    """
    from shapediffs.matching.pipeline import MatchOptions, match
    from shapediffs.mesh import load_mesh

    a, b = load_mesh(pair.source), load_mesh(pair.target)
    out, bases = {}, {}
    for name, kw in REFINEMENT_VARIANTS:
        res = match(a, b, options=MatchOptions(**kw), **bases)
        bases = {"source_basis": res.source_basis, "target_basis": res.target_basis}
        out[name] = {"T": np.asarray(res.p2p), "seconds": {k: float(v) for k, v in res.seconds.items()}}
    return out


def sampled_errors(pair, maps: dict, *, geodesics: str = "flip", count: int = 1000) -> dict:
    """Mean error x100 of each map in ``maps`` (name -> T) at ``count`` ground-truth points drawn
    once (seed 0), without the mirror: the probes' quick comparison of several maps of one pair."""
    import dataclasses

    sub = np.random.default_rng(0).choice(pair.truth.size, min(count, pair.truth.size), replace=False)
    q = dataclasses.replace(pair, target_vertices=pair.target_vertices[sub], truth=pair.truth[sub], sym=None)
    ev = score(q, maps, geodesics=geodesics)
    return {k: round(float(100 * ev[k]["errors"].mean()), 3) for k in maps}


def speed_run(spec: dict) -> dict:
    """One timed run of ``spec["tool"]`` on the speed pair in a fresh process, after one untimed run there: each
    run starts from the same state, whichever tool ran before it (in one process the other tool's arrays and
    heap slow the next run down)."""
    proc = subprocess.run(
        [sys.executable, str(Path(__file__).resolve()), json.dumps(spec, default=list)],
        check=True,
        capture_output=True,
        text=True,
    )
    return json.loads(proc.stdout.strip().splitlines()[-1])


def speed_child_main(spec_json):
    """Child process of :func:`speed_run` (this file run with the spec as its argument): the tool's untimed run,
    then the timed one, as one JSON line on stdout."""
    spec = json.loads(spec_json)
    pair = SimpleNamespace(source=Path(spec["source"]), target=Path(spec["target"]))  # all the runs read
    options = spec["ours_options"]
    OURS_OPTIONS.update({k: tuple(v) if isinstance(v, list) else v for k, v in options.items()})
    fn = run_ours if spec["tool"] == "ours" else lambda p: run_pyfmaps(p, spec["pyfmaps"])
    fn(pair)
    r = fn(pair)
    print(json.dumps({"total_s": r["total_s"], "stages_s": r["stages_s"], "k": r["k"]}))


if __name__ == "__main__":
    speed_child_main(sys.argv[1])
