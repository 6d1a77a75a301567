"""Re-estimation attempts of SCAPE members' pairwise maps: each attempt's score, true error and agreement.

    python benchmarks/bench_reestimate.py [--members mesh055,mesh056,mesh061,mesh063,mesh069]
        [--out benchmarks/results/reestimate_scape.json]

For each member of ``../shared/data/SCAPE_a_test_DUOFM`` (base ``mesh052``) it estimates the map
``T: member -> base`` the ways :mod:`shapediffs.collection.reestimate` can: ``first`` (the default
:func:`~shapediffs.matching.match`), ``competing`` (``MatchOptions(competing=("zoomout",))``) and
``reverse`` (:func:`~shapediffs.collection.reestimate.reverse_estimate`), and reports per attempt its
score (:func:`~shapediffs.matching.quality.map_quality`), its mean geodesic error x100 at the ``.vts``
template points (heat geodesics, over ``sqrt(area)``) and the seconds, and per pair of attempts their
disagreement (:func:`~shapediffs.matching.quality.route_disagreement`: the area-weighted mean distance on
the base between the two images of each member vertex, over ``sqrt(area)``).
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import replace
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(ROOT / "src"))
FOLDER = ROOT.parent / "shared" / "data" / "SCAPE_a_test_DUOFM"


def main(argv=None):
    from shapediffs._atomic import write_json
    from shapediffs.bases import lb_basis
    from shapediffs.collection.reestimate import reverse_estimate
    from shapediffs.matching.evaluate import geodesic_errors
    from shapediffs.matching.pipeline import MatchOptions, match
    from shapediffs.matching.quality import map_quality, route_disagreement
    from shapediffs.mesh import load_mesh
    from shapediffs.sources import read_index_file

    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--members", default="mesh055,mesh056,mesh061,mesh063,mesh069")
    p.add_argument("--out", default=str(HERE / "results" / "reestimate_scape.json"))
    args = p.parse_args(argv)
    if not FOLDER.is_dir():
        sys.exit(f"needs ../shared/data/{FOLDER.name}")

    def vts(name, mesh):
        path = FOLDER / "corres" / f"{name}.vts"
        return read_index_file(path, n_lines=None, n_range=mesh.n_vertices, one_based=True, what="template")

    o = MatchOptions()
    k = max(o.basis_sizes())
    M = load_mesh(FOLDER / "mesh052.off")
    BM = lb_basis(M, k)
    vb = vts("mesh052", M)
    out = {"command": "python benchmarks/bench_reestimate.py " + " ".join(argv or sys.argv[1:]), "members": {}}
    for name in args.members.split(","):
        N = load_mesh(FOLDER / f"{name}.off")
        BN = lb_basis(N, k)
        maps, row = {}, {}
        for attempt, opts in (("first", o), ("competing", replace(o, competing=("zoomout",)))):
            t0 = time.perf_counter()
            maps[attempt] = match(M, N, options=opts, source_basis=BM, target_basis=BN).p2p
            row[attempt] = {"seconds": round(time.perf_counter() - t0, 2)}
        t0 = time.perf_counter()
        maps["reverse"] = reverse_estimate(BM, BN, o)[0]
        row["reverse"] = {"seconds": round(time.perf_counter() - t0, 2)}
        for attempt, T in maps.items():
            e = geodesic_errors(M, T, vb, target_vertices=vts(name, N), geodesics="heat")
            row[attempt].update(
                score=round(map_quality(BM, BN, T).score, 4), error_x100=round(100 * float(e.mean()), 3)
            )
        row["disagreement"] = {
            f"{a}|{b}": round(route_disagreement(BM, BN, maps[a], maps[b]), 4) for a in maps for b in maps if a < b
        }
        out["members"][name] = row
        print(name, row, file=sys.stderr, flush=True)
        write_json(Path(args.out), out)
    return out


if __name__ == "__main__":
    main()
