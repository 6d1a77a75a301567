"""``shapediffs match``: a point-to-point map between two meshes, estimated.

``shapediffs match SOURCE TARGET --out T.txt`` runs
:func:`shapediffs.matching.match` (source ``M`` = SOURCE, target ``N`` =
TARGET) and writes ``T: TARGET -> SOURCE`` in the project's p2p convention:
one line per vertex of TARGET, the 0-based vertex of SOURCE matched to it.
``--fmap`` saves the functional map ``(k_N, k_M)`` (``F: L2(M) -> L2(N)``),
``--truth`` measures the mean geodesic error against ground truth.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

import click
import numpy as np

from ._common import cli_errors, echo_json, json_option, out_option, quiet_option

__all__ = ["match", "read_truth", "register", "write_p2p"]


def write_p2p(path, T) -> Path:
    """Write a map ``T`` as text, one 0-based index per line, atomically."""
    from .._atomic import atomic_open

    T = np.asarray(T, dtype=np.int64)
    with atomic_open(path) as fh:
        fh.write("\n".join(map(str, T.tolist())))
        fh.write("\n")
    return Path(path)


def read_truth(files, n_source: int, n_target: int, *, one_based: bool = False):
    """Ground truth of a map ``TARGET -> SOURCE`` from one or two files.

    Parameters
    ----------
    files : sequence of path
        One file: a vertex map, one line per vertex of TARGET, its true vertex
        of SOURCE (0-based unless ``one_based``). Two files: the ``.vts``
        files (1-based) of SOURCE and TARGET, line ``k`` of each being the
        vertex matching template point ``k``.

    Returns
    -------
    (target_vertices or None, T_true): vertices of TARGET where the truth is
    known (``None``: all, in order) and their true images on SOURCE.
    """
    from ..sources import read_index_file

    files = [Path(f) for f in files]
    if len(files) == 1:
        T_true = read_index_file(
            files[0],
            n_lines=n_target,
            n_range=n_source,
            one_based=one_based,
            what="ground-truth map TARGET -> SOURCE",
            fix_lines="one line per vertex of TARGET",
        )
        return None, T_true
    if len(files) == 2:
        vs = read_index_file(
            files[0], n_lines=None, n_range=n_source, one_based=True, what="ground truth (.vts of SOURCE)"
        )
        vt = read_index_file(
            files[1],
            n_lines=vs.size,
            n_range=n_target,
            one_based=True,
            what="ground truth (.vts of TARGET)",
            fix_lines="as many template points as the SOURCE .vts",
        )
        return vt, vs
    raise click.BadParameter("give one vertex-map file or two .vts files (SOURCE.vts TARGET.vts)", param_hint="--truth")


class _Stages:
    """Prints each stage of :func:`match` with the time it took (stderr)."""

    def __init__(self, enabled: bool):
        self.enabled = enabled
        self.current = None
        self.t0 = None

    def __call__(self, stage: str) -> None:
        self.finish()
        self.current, self.t0 = stage, time.perf_counter()
        if self.enabled:
            click.echo(f"  {stage} ...", err=True, nl=False)

    def finish(self) -> None:
        if self.current is not None and self.enabled:
            click.echo(f" {time.perf_counter() - self.t0:.2f} s", err=True)
        self.current = None


@click.command()
@click.argument("source", type=click.Path(dir_okay=False, path_type=str))
@click.argument("target", type=click.Path(dir_okay=False, path_type=str))
@out_option("Write T: TARGET -> SOURCE here: one line per vertex of TARGET, its 0-based vertex of SOURCE.")
@click.option(
    "--fmap",
    "fmap_out",
    type=click.Path(dir_okay=False, path_type=str),
    default=None,
    help="Save the functional map F: L2(SOURCE) -> L2(TARGET), a (k_TARGET, k_SOURCE) array (.npy).",
)
@click.option(
    "--landmarks",
    type=click.Path(dir_okay=False, path_type=str),
    default=None,
    help="Known pairs: a text file, two 0-based vertices per line (SOURCE vertex, TARGET vertex).",
)
@click.option(
    "--truth",
    multiple=True,
    type=click.Path(dir_okay=False, path_type=str),
    help="Ground truth, to print the mean geodesic error: a vertex-map file TARGET -> SOURCE (0-based), "
    "or --truth SOURCE.vts --truth TARGET.vts.",
)
@click.option(
    "--sym",
    type=click.Path(dir_okay=False, path_type=str),
    default=None,
    help="With .vts ground truth: SOURCE.sym.vts (the left/right mirror), to print the error against "
    "the mirrored truth too (a flipped map is close to it).",
)
@click.option(
    "--geodesics",
    type=click.Choice(["flip", "exact", "heat"]),
    default="flip",
    show_default=True,
    help="Geodesic distances of the error (see shapediffs.matching.evaluate).",
)
@quiet_option("No stage display.")
@json_option("Print the result (sizes, files written, seconds per stage, errors) as JSON.")
def match(source, target, out, fmap_out, landmarks, truth, sym, geodesics, quiet, as_json):
    """Estimate the map between two meshes: T: TARGET -> SOURCE (and F: L2(SOURCE) -> L2(TARGET)).

    SOURCE and TARGET are mesh files (.off/.obj/.ply/.stl) of any tessellations. The map
    written by --out has one line per vertex of TARGET: the 0-based vertex of SOURCE matched
    to it (the convention of p2p maps in manifests). Give --out, --fmap and/or --truth (a run
    with none is refused before it starts); an output never replaces an input file.
    """
    from ..matching.pipeline import match as match_meshes
    from ..matching.quality import map_quality
    from ..mesh import load_mesh

    if sym and len(truth) != 2:
        raise click.UsageError("--sym needs .vts ground truth: --truth SOURCE.vts --truth TARGET.vts")
    _refuse_overwriting_inputs(
        {"--out": out, "--fmap": fmap_out},
        [("SOURCE mesh", source), ("TARGET mesh", target), ("--landmarks", landmarks), ("--sym", sym)]
        + [("--truth", t) for t in truth],
    )
    stages = _Stages(not quiet and not as_json)
    t0 = time.perf_counter()
    with cli_errors():
        for label, f in (("SOURCE", source), ("TARGET", target)):
            if not Path(f).is_file():
                raise click.ClickException(f"{f}: {label} mesh file not found")
        M = load_mesh(source)
        N = load_mesh(target)
        pairs = None
        if landmarks:
            from ..matching.landmarks import read_landmarks

            if not Path(landmarks).is_file():
                raise click.ClickException(f"{landmarks}: landmark file not found")
            pairs = read_landmarks(landmarks, M.n_vertices, N.n_vertices)
        gt = read_truth(truth, M.n_vertices, N.n_vertices) if truth else None
        sym_truth = None
        if sym:
            from ..sources import read_index_file

            sym_truth = read_index_file(
                sym,
                n_lines=gt[1].size,
                n_range=M.n_vertices,
                one_based=True,
                what="symmetric ground truth (.sym.vts of SOURCE)",
                fix_lines="as many template points as the SOURCE .vts",
            )
        if not (out or fmap_out or truth):
            raise click.UsageError(
                "nothing to write: give --out T.txt (the map TARGET -> SOURCE), --fmap F.npy (the functional map) "
                "and/or --truth (to print the error against ground truth)"
            )
        if not quiet and not as_json:
            click.echo(
                f"matching {Path(target).name} ({N.n_vertices} vertices) -> {Path(source).name} "
                f"({M.n_vertices} vertices)",
                err=True,
            )
        res = match_meshes(M, N, landmarks=pairs, log=stages)
        stages.finish()
        T = np.asarray(res.p2p, dtype=np.int64)
        report = {
            "source": source,
            "target": target,
            "n_source": M.n_vertices,
            "n_target": N.n_vertices,
            "fmap_shape": list(np.shape(res.fmap)),
            "landmarks": 0 if pairs is None else int(len(pairs)),
            "quality": map_quality(res.source_basis, res.target_basis, T).to_dict(),
            "seconds": {str(k): round(float(v), 4) for k, v in res.seconds.items()},
        }
        if out:
            report["out"] = str(write_p2p(out, T))
        if fmap_out:
            from .._atomic import atomic_open

            with atomic_open(fmap_out, "wb") as fh:
                np.save(fh, np.asarray(res.fmap, dtype=np.float64))
            report["fmap"] = fmap_out
        if gt is not None:
            report["error"] = _errors(M, T, gt, sym_truth, geodesics)
        report["seconds"]["total"] = round(time.perf_counter() - t0, 4)
    if as_json:
        echo_json(report)
    else:
        _print(report)
    warning = _quality_warning(report["quality"])
    if warning:
        click.echo(f"Warning: {warning}", err=True)


def _quality_warning(q: dict) -> str | None:
    """What a map judged bad or doubtful by its ground-truth-free score tells the user (None: neither)."""
    from ..matching.quality import BAD_SCORE, DOUBTFUL_SCORE, score_text

    if q["bad"]:
        return (
            f"the map is judged bad without ground truth (score {score_text(q['score'])}, below {BAD_SCORE}: a flip, a "
            "swapped limb or a collapse); give --landmarks (a few known vertex pairs), or check that the meshes "
            "show one kind of object"
        )
    if q["score"] < DOUBTFUL_SCORE:
        return f"the map is doubtful (score {score_text(q['score'])}, below {DOUBTFUL_SCORE}): check it"
    return None


def _refuse_overwriting_inputs(outputs: dict, inputs: list) -> None:
    """A usage error if an output file (option -> path) is one of the input files ``(what, path)``,
    or two outputs are one file: compared as resolved paths, and as files when both exist."""

    def same(a, b) -> bool:
        pa, pb = Path(a), Path(b)
        if pa.exists() and pb.exists():
            return os.path.samefile(pa, pb)
        return pa.resolve() == pb.resolve()

    outs = [(opt, p) for opt, p in outputs.items() if p]
    for opt, p in outs:
        for what, q in inputs:
            if q and same(p, q):
                raise click.UsageError(
                    f"{opt} {p} is the {what} file: it would be overwritten; write the output to another path"
                )
    if len(outs) == 2 and same(outs[0][1], outs[1][1]):
        raise click.UsageError(f"--out and --fmap name one file ({outs[0][1]}); give two different paths")


def _errors(M, T, gt, sym_truth, geodesics) -> dict:
    from ..matching.evaluate import error_summary, geodesic_errors

    at, T_true = gt
    e = geodesic_errors(M, T, T_true, target_vertices=at, geodesics=geodesics)
    out = {"direct": error_summary(e), "geodesics": geodesics}
    if sym_truth is not None:
        es = geodesic_errors(M, T, sym_truth, target_vertices=at, geodesics=geodesics)
        out["sym"] = error_summary(es)
        out["flipped"] = bool(es.mean() < e.mean())
    return out


def _print(report) -> None:
    from ..matching.quality import score_text

    k = report["fmap_shape"]
    click.echo(
        f"T: {Path(report['target']).name} -> {Path(report['source']).name} ({report['n_target']} lines), "
        f"functional map {k[0]} x {k[1]}, {report['seconds']['total']:.1f} s"
    )
    q = report["quality"]
    terms = ", ".join(
        f"{t} {q[t]:.2f}" for t in ("distortion", "coverage", "stretch", "reversed") if q.get(t) is not None
    )
    click.echo(f"map quality (no ground truth, 1 = best): score {score_text(q['score'])} ({terms})")
    err = report.get("error")
    if err:
        d = err["direct"]
        line = (
            f"mean geodesic error {100 * d['mean']:.2f} (x100, median {100 * d['median']:.2f}, max "
            f"{100 * d['max']:.2f}, over {d['n']} points)"
        )
        if "sym" in err:
            line += f"; against the mirrored truth {100 * err['sym']['mean']:.2f}" + (
                " -- the map looks flipped left/right" if err["flipped"] else ""
            )
        click.echo(line)
    for key, what in (("out", "map"), ("fmap", "functional map")):
        if key in report:
            click.echo(f"wrote {what} {report[key]}")


def register(main):
    """Add ``match`` to the ``shapediffs`` group."""
    main.add_command(match, "match")
