"""The matching tables of ``docs/benchmarks.md``, rendered from a ``bench_matching.py`` results file."""

from __future__ import annotations

from pathlib import Path

STAGES = ("load", "bases", "descriptors", "fit", "refine", "p2p")
NAMES = {"faust": "FAUST_r", "scape": "SCAPE_r", "tosca": "TOSCA humans", "large": "larger meshes (8K-35K)"}


def _f(x, nd=2):
    if x is None:
        return "-"
    if isinstance(x, bool):
        return "yes" if x else "no"
    return f"{x:.{nd}f}" if isinstance(x, float) else str(x)


def _acc(s):
    return f"{_f(s['mean_x100'])} / {_f(s['median_x100'])} / {_f(s['max_x100'])}"


def speedup(c):
    """pyfmaps' total time over ours on the pairs both ran (in one run: None when pyfmaps' records are reused)."""
    if c.get("pyfmaps_from"):
        return None
    both = [r for r in c.get("pairs", []) if all("total_s" in r.get(t, {}) for t in ("ours", "pyfmaps"))]
    return sum(r["pyfmaps"]["total_s"] for r in both) / sum(r["ours"]["total_s"] for r in both) if both else None


def accuracy_table(cases) -> list[str]:
    lines = [
        (
            "| data set | pairs | ours: mean / median / max | pyfmaps: mean / median / max "
            "| pairs > 8 (ours, pyfmaps) | flips (ours, pyfmaps) | s per pair (ours, pyfmaps) | pyfmaps / ours time |"
        ),
        "|---|---|---|---|---|---|---|---|",
    ]
    for key, label in NAMES.items():
        c = cases.get(key)
        if not c or "summary" not in c:
            if c:
                lines.append(f"| {label} | {c.get('skipped') or c.get('error', 'not run')} |||||||")
            continue
        o, p = c["summary"].get("ours"), c["summary"].get("pyfmaps")
        if o is None:
            continue
        if c.get("partial"):
            label += f" (stopped after {c['partial']})"
        pp = dict(p or {})
        if c.get("pyfmaps_from"):  # a saved run's times, under another load: not comparable with ours
            pp["mean_total_s"] = None
        lines.append(
            f"| {label} | {o['n_pairs']} | {_acc(o)} | {_acc(p) if p else '-'} | {o['pairs_above_8']}, "
            f"{pp.get('pairs_above_8', '-')} | {_f(o['flips'])}, {_f(pp.get('flips'))} | {_f(o['mean_total_s'], 1)}, "
            f"{_f(pp.get('mean_total_s'), 1)} | {_f(speedup(c), 1) + 'x' if speedup(c) else '-'} |"
        )
    return lines


def large_table(c) -> list[str]:
    if not c or "pairs" not in c:
        return []
    lines = [
        "| pair | vertices (source / target) | ours: error x100, s | pyfmaps: error x100, s | pyfmaps / ours time |",
        "|---|---|---|---|---|",
    ]
    for r in c["pairs"]:
        o, p = r["ours"], r.get("pyfmaps", {})

        def cell(t):
            return t.get("error", "")[:60] if "error" in t else f"{_f(t.get('mean_x100'))}, {_f(t.get('total_s'), 1)}"

        ratio = (p["total_s"] / o["total_s"]) if "total_s" in p and "total_s" in o else None
        lines.append(
            f"| {r['pair']} | {r['n_source']} / {r['n_target']} | {cell(o)} | {cell(p) if p else '-'} | "
            f"{_f(ratio, 1)}x |"
        )
    return lines


def speed_table(c) -> list[str]:
    if not c or "ours" not in c:
        return []
    o, fl, p = c["ours"]["stages_s"], c["floor"]["stages_s"], c.get("pyfmaps", {}).get("stages_s", {})
    head = (
        f"Pair {c['pair']} ({c['n_source']} / {c['n_target']} vertices), best of {c.get('repeat', 1)} run(s) per tool:"
    )
    lines = [
        head,
        "",
        "| stage | ours (s) | floor (s) | ours / floor | pyfmaps (s) | pyfmaps / ours | floor is |",
        "|---|---|---|---|---|---|---|",
    ]
    for s in STAGES:
        ov, fv, pv = o.get(s), fl.get(s), p.get(s)
        lines.append(
            f"| {s} | {_f(ov, 3)} | {_f(fv, 3)} | {_f(ov / fv if ov and fv else None, 1)} | {_f(pv, 3)} | "
            f"{_f(pv / ov if pv and ov else None, 1)} | {c['floor']['definitions'][s]} |"
        )
    extra = sorted(set(o) - set(STAGES))
    for s in extra:
        lines.append(f"| {s} | {_f(o[s], 3)} | - | - | - | - | |")
    pt = c.get("pyfmaps", {}).get("total_s")
    lines.append(
        f"| **end to end** | **{_f(c['ours']['total_s'], 2)}** | {_f(c['floor']['total_s'], 3)} | "
        f"{_f(c['ours']['total_s'] / c['floor']['total_s'], 1)} | {_f(pt, 2)} | "
        f"**{_f(c.get('speedup_pyfmaps_over_ours'), 2)}x** | sum of the floors |"
    )
    return lines


def scale_table(c) -> list[str]:
    if not c or "ours" not in c:
        return [f"Scale: {c.get('skipped') or c.get('error', 'not run')}"] if c else []
    o = c["ours"]
    if "error" in o:
        return [f"Scale ({c['pair']}): failed: {o['error']}"]
    return [
        (
            "| pair | vertices (source / target) | end to end (s) | stages (s) | peak RSS (MiB) | "
            "above imports (MiB) | error x100 (mean / median) |"
        ),
        "|---|---|---|---|---|---|---|",
        f"| {c['pair']} ({c['how']}) | {c['n_source']} / {c['n_target']} | {_f(o['total_s'], 1)} | "
        + ", ".join(f"{k} {_f(v, 1)}" for k, v in o["stages_s"].items())
        + f" | {_f(o['peak_rss_mb'], 0)} | {_f(o['peak_rss_delta_mb'], 0)} | {_f(o['mean_x100'])} / "
        f"{_f(o['median_x100'])} |",
    ]


def geodesics_table(c) -> list[str]:
    if not c or "mean_x100" not in c:
        return []
    m, s = c["mean_x100"], c["seconds"]
    return (
        [
            f"Geodesics check on {c['pair']} (our map, {c['n_points']} random ground-truth points):",
            "",
            "| geodesics | mean error x100 | seconds |",
            "|---|---|---|",
        ]
        + [
            f"| {g}{' (default)' if g == 'flip' else ''} | {_f(m[g], 3)} | {_f(s[g], 2)} |"
            for g in ("flip", "exact", "heat")
        ]
        + [
            "",
            (
                f"Largest flip - exact difference x100: {_f(c['flip_minus_exact_max_x100'], 4)} (over all points), "
                f"{_f(c['flip_minus_exact_max_x100_below_0.05'], 6)} (points with an exact error below 0.05); "
                f"heat / exact median ratio below 0.05: {_f(c['heat_over_exact_median_ratio_below_0.05'], 3)}."
            ),
        ]
    )


def refinements_table(c) -> list[str]:
    if not c or "summary" not in c:
        return [f"Refinements: {c.get('skipped') or c.get('error', 'not run')}"] if c else []
    names = ", ".join(p["pair"] for p in c["pairs"])
    lines = [
        f"Ours on {len(c['pairs'])} pairs ({names}), one set of bases per pair, each refinement / conversion:",
        "",
        "| refinement (conversion) | mean / median / max x100 | flips | refine + convert (s per pair) |",
        "|---|---|---|---|",
    ]
    for name, s in c["summary"].items():
        kw = c["variants"][name]
        label = kw["refine"] + (f" ({kw['conversion']})" if "conversion" in kw else "")
        lines.append(
            f"| {label}{' (default)' if name == 'discrete' else ''} | {_acc(s)} | {_f(s['flips'])} | "
            f"{_f(s['refine_convert_s'], 2)} |"
        )
    return lines


def runs_text(res) -> str:
    runs = res.get("runs") or [{"command": res["command"], "started": res["started"], "wall_s": res.get("wall_s")}]
    return " then ".join(f"`{r['command']}` (started {r['started']}, {r.get('wall_s')} s)" for r in runs)


def reused_text(cases) -> list[str]:
    """A note naming the saved run whose pyfmaps records a case reuses (``--pyfmaps-from``)."""
    used = {NAMES[k]: c["pyfmaps_from"] for k, c in cases.items() if isinstance(c, dict) and c.get("pyfmaps_from")}
    if not used:
        return []
    runs = sorted({f"`{v['file']}` started {v['started']}" for v in used.values()})
    return [
        "",
        f"pyfmaps' columns for {', '.join(used)} are its records on the same pairs from the saved run "
        f"{'; '.join(runs)} (`--pyfmaps-from`: its pipeline is unchanged; the time ratio is then measured by "
        "the per-stage case only).",
    ]


def render(res, source) -> str:
    cases = res["cases"]
    m = res["machine"]
    la0, la1 = res.get("loadavg_start"), res.get("loadavg_end")
    parts = [
        (
            f"Made by {runs_text(res)} (results: `{source}`); "
            f"{m.get('cpu_model')}, {m.get('cpu_count')} CPUs; load average {la0 and round(la0[0], 1)} at the start, "
            f"{la1 and round(la1[0], 1)} at the end. **The machine was shared with other jobs**: times are noisy, "
            "both tools ran side by side under the same load. Errors: mean geodesic error x100, normalised by "
            "sqrt(area) of the source, per pair, then mean / median / max over pairs; flips: pairs whose map is "
            "closer to the symmetric (`.sym.vts`) ground truth than to the direct one (SCAPE_r and the larger "
            "meshes have none: `-`)."
        ),
        "",
        "### Accuracy",
        "",
        *accuracy_table(cases),
        *reused_text(cases),
        "",
        "### Larger meshes",
        "",
        *large_table(cases.get("large")),
        "",
        "### One 5K pair, per stage",
        "",
        *speed_table(cases.get("speed")),
        "",
        "### A 50K-vertex pair (ours, fresh process)",
        "",
        *scale_table(cases.get("scale")),
        "",
        "### Refinement methods",
        "",
        *refinements_table(cases.get("refinements")),
        "",
        "### Geodesics used for the errors",
        "",
        *geodesics_table(cases.get("geodesics")),
    ]
    return "\n".join(parts) + "\n"


def rewrite_docs(res, docs: Path, begin: str, end: str, *, source) -> None:
    text = docs.read_text()
    if begin not in text or end not in text:
        raise SystemExit(f"{docs}: markers {begin} / {end} not found: add them where the matching table goes")
    try:
        source = Path(source).resolve().relative_to(docs.resolve().parents[1])
    except ValueError:
        pass
    head, rest = text.split(begin, 1)
    _, tail = rest.split(end, 1)
    docs.write_text(head + begin + "\n" + render(res, source) + end + tail)
