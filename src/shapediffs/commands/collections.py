"""``shapediffs compute``, ``pca`` and ``variability``: collections at scale.

``compute`` reads a collection (folder or manifest, :mod:`shapediffs.sources`)
into a store (:mod:`shapediffs.store`) in parallel (:mod:`shapediffs.parallel`);
``pca`` and ``variability`` analyse a store (Section 7.1 of the paper).
Every output names shapes by name.
"""

from __future__ import annotations

import os
import statistics

import click

from ..opening import SOURCE_KINDS, open_collection
from ._common import (
    ERRORS,
    base_option,
    cli_errors,
    difference_options,
    dominance,
    echo_coords,
    echo_explained,
    echo_json,
    json_option,
    kind_option,
    maps_option,
    out_option,
    parse_views,
    quiet_option,
    source_options,
    time_option,
    view_options,
    warn,
)

__all__ = ["compute", "pca", "pca_summary", "register", "variability", "variability_summary"]

# ---------------------------------------------------------------------------
# compute
# ---------------------------------------------------------------------------


@click.command()
@click.argument("source", type=click.Path(path_type=str))
@click.option(
    "--store",
    required=True,
    type=str,
    help="Zarr store to write (a folder path, or an fsspec URL); created if missing, resumed if present.",
)
@base_option(
    "Name of the base shape (default: the manifest's base, else the first shape); 'limit' (with --maps "
    "estimate): no base, the differences to the limit shape of the collection's map network."
)
@click.option(
    "--workers",
    type=click.IntRange(1, 1024),
    default=None,
    help="Local worker processes (default: the number of CPUs; 1 = this process).",
)
@click.option(
    "--scheduler",
    default=None,
    envvar="DASK_SCHEDULER_ADDRESS",
    help="Dask scheduler address tcp://HOST:PORT (or $DASK_SCHEDULER_ADDRESS); workers must reach the store.",
)
@difference_options
@maps_option()
@click.option(
    "--network",
    is_flag=True,
    help="With --maps estimate: estimate the maps through a map network over the whole collection "
    "(Consistent ZoomOut; each member's map then through the faithful refinement, --faithful) and store each "
    "map's ground-truth-free quality score; bad maps are refused.",
)
@click.option("--overwrite", is_flag=True, help="Discard an existing store made with other parameters or version.")
@quiet_option("No progress bar and no messages.")
@json_option("Print the run report (computed / reused shapes by name) as JSON.")
def compute(source, store, base, workers, scheduler, options, maps, network, overwrite, quiet, as_json):
    """Compute the shape differences of a collection into a store.

    SOURCE is a folder of meshes (.off/.obj/.ply/.stl; shape name = file stem) or a manifest
    (.toml/.yaml) naming shapes, base and correspondence (identical, p2p, template, fuzzy,
    estimate). The meshes of a folder are taken as one tessellation (vertex i of every mesh
    corresponds); for meshes that differ, --maps estimate estimates every member's map to the
    base (in the workers, stored with the differences), ending with the faithful refinement
    (--no-faithful: the spectral maps). Re-running the same command resumes: only shapes without
    a valid entry (missing, interrupted, corrupted, or whose inputs or options changed) are computed.
    """
    from ..parallel import compute_store, sigterm_as_interrupt
    from ..sources import load_source

    log = (lambda m: None) if quiet else (lambda m: click.echo(m, err=True))
    with cli_errors():
        limit = base == "limit"
        if limit and maps != "estimate":
            raise click.UsageError(
                "--base limit is the limit shape of a map network estimated over the collection; add --maps estimate"
            )
        src = load_source(source, base=None if limit else base, maps=maps)
        _check_one_tessellation(src)
        if network and src.correspondence_kind != "estimate":
            raise click.UsageError(
                f"--network estimates maps, but {source} gives them ({src.correspondence_kind}); add --maps estimate"
            )
        net_options = None
        if network:
            from ..matching.network import NetworkOptions

            net_options = NetworkOptions()
        with sigterm_as_interrupt():  # `kill PID` stops the workers and releases the lock, as Ctrl-C does
            report = compute_store(
                src,
                store,
                options=options,
                workers=workers,
                scheduler=scheduler,
                progress=not quiet,
                overwrite=overwrite,
                network=net_options,
                log=log,
                base="limit" if limit else None,
            )
    from ..collection import basis_note, limit_note

    note = basis_note(report.basis, src.correspondence_kind)
    if report.display is not None:
        note = limit_note(report.display)
    if as_json:
        echo_json(dict(report.to_dict(), basis_note=note))
    elif not quiet:
        click.echo(
            f"{report.store}: {len(report.names)} shapes, "
            + (note if report.display is not None else f"base {report.base!r}, {note}")
            + "; "
            f"computed {len(report.computed)}, reused {len(report.reused)} in {report.seconds:.1f} s"
        )
        if report.quality:
            click.echo(quality_line(report.quality))


def _check_one_tessellation(src) -> None:
    """Before anything is written: the meshes of an ``identical`` source must all have the base's
    vertex count (from the OFF / PLY headers; other formats are read); ValueError naming the first
    mesh that does not, and the two ways to use meshes that differ. A mesh that cannot be read
    is left to ``compute_store``, which says why."""
    if src.correspondence_kind != "identical":
        return
    import warnings

    from ..mesh.io import header_counts

    def n_vertices(name):
        counts = header_counts(src.mesh_files[name])
        if counts is not None:
            return counts[0]
        try:
            with warnings.catch_warnings():  # (compute_store reports the meshes' warnings and errors)
                warnings.simplefilter("ignore")
                return src.mesh(name).n_vertices
        except ERRORS:
            return None

    nb = n_vertices(src.base)
    for name in src.names:
        n = n_vertices(name)
        if None not in (n, nb) and n != nb:
            raise ValueError(
                f"{src.mesh_files[name]}: has {n} vertices but the base {src.mesh_files[src.base]} has {nb}: "
                f"these meshes are not one tessellation; run with --maps estimate to estimate every map to the base "
                "(`shapediffs match`), or give a manifest with the maps (`shapediffs manifest`; p2p, template or "
                "fuzzy correspondences). Nothing was written"
            )


# ---------------------------------------------------------------------------
# pca
# ---------------------------------------------------------------------------


def _with_kind(source, kind) -> dict:
    """The keywords of :func:`open_collection` for a source that must hold ``kind`` (a store holds its own)."""
    return {**(source or {}), "kinds": tuple(dict.fromkeys((*SOURCE_KINDS, kind)))}


def _varying(ds, kind, location):
    """The ``(n, k, k)`` differences of ``kind``; ValueError if there are fewer than two or they are all the
    same (the PCA is undefined)."""
    import numpy as np

    X = np.asarray(ds.arrays(kind))
    if len(X) < 2:
        raise ValueError(
            f"{location}: the PCA needs at least two shapes, this collection has {len(X)}; add shapes to it"
        )
    if np.ptp(X, axis=0).max() <= 1e-12 * max(np.abs(X).max(), np.finfo(float).tiny):
        raise ValueError(
            f"{location}: the PCA is undefined: the {kind} differences of all {len(X)} shapes are identical "
            "(no variance to analyse); the collection needs shapes that differ"
        )
    return X


def quality_line(quality: dict) -> str:
    """One line on the estimated maps' quality scores (name -> MapQuality.to_dict), worst first:
    the median, the three lowest, the maps judged bad, the doubtful ones (below ``DOUBTFUL_SCORE``) and
    the re-estimated ones (the attempt kept and the first estimate's score,
    :mod:`shapediffs.collection.reestimate`)."""
    from ..collection.reestimate import reestimated
    from ..matching.quality import DOUBTFUL_SCORE, score_text

    worst = sorted(quality, key=lambda n: quality[n]["score"])
    scores = [quality[n]["score"] for n in worst]
    bad = [n for n in worst if quality[n]["bad"]]
    doubtful = [n for n in worst if not quality[n]["bad"] and quality[n]["score"] < DOUBTFUL_SCORE]
    return (
        f"map quality (no ground truth, 1 = best): median score {statistics.median(scores):.2f}, lowest "
        + ", ".join(f"{n} {score_text(quality[n]['score'])}" for n in worst[:3])
        + (f"; judged bad: {', '.join(bad)}" if bad else "")
        + (f"; doubtful (below {DOUBTFUL_SCORE}, check them): {', '.join(doubtful)}" if doubtful else "")
        + (f"; re-estimated: {again}" if (again := reestimated(quality)) else "")
    )


def _labels(names, how):
    if how == "name" or (how == "auto" and max(len(n) for n in names) <= 10):
        return list(names)
    return [str(i + 1) for i in range(len(names))]


def pca_summary(store, kind="area", *, nearest=4, n_coords=5, source=None):
    """PCA of a store's (or a source's) differences as a JSON-able dict (what ``shapediffs pca --json`` prints).

    ``source``: keywords of :func:`shapediffs.opening.open_collection` for a source computed in memory.

    Returns
    -------
    dict, plus the fitted :class:`~shapediffs.analysis.shape_space.DifferencePCA`
    """
    from ..analysis.shape_space import DifferencePCA

    st = open_collection(store, **_with_kind(source, kind))
    ds = st.differences()
    pca = DifferencePCA().fit(_varying(ds, kind, st.location))
    c = min(n_coords, pca.coords_.shape[1])
    near = pca.nearest_origin(min(nearest, len(ds.names)))
    summary = {
        "store": st.location,
        "kind": kind,
        "base": ds.base,
        "basis": st.basis,
        "basis_note": st.basis_note(),
        "dominant": dominance(pca, ds.names),
        "k": ds.basis.size,
        "names": ds.names,
        "explained_variance_ratio": pca.explained_variance_ratio_.tolist(),
        "explained_variance": pca.explained_variance_.tolist(),
        "coords": {n: pca.coords_[i, :c].tolist() for i, n in enumerate(ds.names)},
        "nearest_mean": [ds.names[i] for i in near],
        "limit": st.limit,
    }
    if ds.quality:
        summary["quality"] = ds.quality
    return summary, pca


@click.command()
@click.argument("store", type=str)
@kind_option()
@out_option("Write the scatter plot of the first two components to this PNG.")
@click.option(
    "--labels",
    type=click.Choice(["auto", "name", "index"]),
    default="auto",
    show_default=True,
    help="Point labels: shape names, 1-based indices, or names when they are short.",
)
@click.option(
    "--nearest",
    type=click.IntRange(1, 1000),
    default=4,
    show_default=True,
    help="How many shapes nearest the mean to report.",
)
@click.option(
    "--components",
    default="1,2",
    show_default=True,
    help="The two principal components (1-based) of the plot and the table, e.g. 1,3.",
)
@source_options
@json_option("Print the result as JSON (coordinates by shape name).")
def pca(store, kind, out, labels, nearest, components, source, as_json):
    """PCA of the area or conformal differences in STORE (Section 7.1).

    STORE is a store written by `shapediffs compute`, or a source (folder or manifest) whose
    differences are computed in memory. Prints the explained variance, every shape's coordinates
    (by name) and the shapes nearest the mean; --out writes the scatter plot of the first two
    components.
    """
    try:
        ci, cj = (int(x) for x in components.split(","))
    except ValueError:
        raise click.BadParameter(
            "use two 1-based component numbers 'I,J', e.g. 1,3", param_hint="--components"
        ) from None
    if min(ci, cj) < 1 or ci == cj:
        raise click.BadParameter("two different component numbers from 1", param_hint="--components")
    with cli_errors():
        summary, fit = pca_summary(store, kind, nearest=nearest, n_coords=max(5, ci, cj), source=source)
        n_comp = fit.coords_.shape[1]
        if max(ci, cj) > n_comp:
            raise click.BadParameter(f"this PCA has {n_comp} components", param_hint="--components")
        summary["components"] = [ci, cj]
        if out:
            from ..plots import pca_scatter

            labs = _labels(summary["names"], labels)
            r = fit.explained_variance_ratio_
            pca_scatter(
                fit.coords_[:, [ci - 1, cj - 1]],
                labs,
                r[[ci - 1, cj - 1]],
                out,
                components=(ci, cj),
                title=f"{kind} differences, {len(labs)} shapes "
                + ("(to the limit shape)" if summary["limit"] else f"(base {summary['base']})"),
            )
            summary["out"] = os.fspath(out)
            summary["labels"] = labs
    warn(summary["dominant"])
    if as_json:
        echo_json(summary)
        return
    r = summary["explained_variance_ratio"]
    click.echo(
        f"{kind} differences: {len(summary['names'])} shapes, base {summary['base']!r}, k={summary['k']}; "
        f"{summary['basis_note']}"
    )
    echo_explained(r)
    click.echo("nearest the mean: " + ", ".join(summary["nearest_mean"]))
    if summary.get("quality"):
        click.echo(quality_line(summary["quality"]))
    echo_coords(summary["coords"], ci, cj)
    if out:
        click.echo(f"wrote {out}")


# ---------------------------------------------------------------------------
# variability
# ---------------------------------------------------------------------------


def variability_summary(store, kind="area", *, t=None, n_components=None, source=None):
    """The variance function of Section 7.1 on the base of a store (or a source, see :func:`pca_summary`).

    Returns
    -------
    (dict, values, base_mesh): the JSON-able summary (``values``: one per base vertex).
    """
    from ..analysis.shape_space import DifferencePCA, default_heat_time, variability

    st = open_collection(store, **_with_kind(source, kind))
    if st.basis == "hat":
        raise ValueError(
            f"{st.location}: variability needs a Laplace-Beltrami basis on the base; this "
            f"{st.origin} uses --basis hat (use --basis auto, lb-hat or lb)"
        )
    ds = st.differences()
    fit = DifferencePCA().fit(_varying(ds, kind, st.location))
    tt = default_heat_time(ds.basis) if t is None else float(t)
    values = variability(fit, ds.basis, t=tt, n_components=n_components)
    imax, imin = int(values.argmax()), int(values.argmin())
    summary = {
        "store": st.location,
        "kind": kind,
        "base": ds.base,
        "basis": st.basis,
        "basis_note": st.basis_note(),
        "dominant": dominance(fit, ds.names),
        "names": ds.names,
        "n_vertices": int(values.size),
        "t": tt,
        "max": {"vertex": imax, "value": float(values[imax])},
        "min": {"vertex": imin, "value": float(values[imin])},
        "values": values.tolist(),
        "limit": st.limit,
    }
    if ds.quality:
        summary["quality"] = ds.quality
    return summary, values, st.base_mesh()


@click.command()
@click.argument("store", type=str)
@kind_option()
@out_option("PNG of the base mesh coloured blue (low) to red (high variability), from several viewpoints.")
@time_option("Heat-kernel time (default ln(10)/lambda_max of the base basis).")
@click.option(
    "--components",
    type=click.IntRange(1, 10000),
    default=None,
    help="Principal components summed in M = sum sigma_i^2 P_i^T P_i (default all).",
)
@view_options(several="20,-60;20,120;80,0")
@source_options
@json_option("Print the result as JSON (one value per base vertex).")
def variability(store, kind, out, t, components, views, up, source, as_json):
    """Where the collection in STORE varies: the variance function of Section 7.1 on the base shape.

    STORE is a store or a source (computed in memory). Needs --out PNG and/or --json.
    """
    if not out and not as_json:
        raise click.UsageError("give --out PNG and/or --json")
    vw = parse_views(views, "--view")
    with cli_errors():
        summary, values, mesh = variability_summary(store, kind, t=t, n_components=components, source=source)
        if out:
            from ..plots import render_scalar, upright

            render_scalar(
                upright(mesh, up),
                values,
                out,
                views=vw,
                label=f"{kind} variability (t = {summary['t']:.3g})",
                title=f"{kind} variability "
                + (
                    f"to the limit shape, on {summary['base']!r}"
                    if summary["limit"]
                    else f"on base {summary['base']!r}"
                )
                + f" ({len(summary['names'])} shapes)",
            )
            summary["out"] = os.fspath(out)
    warn(summary["dominant"])
    if as_json:
        echo_json(summary)
        return
    click.echo(
        f"{kind} variability on base {summary['base']!r} ({summary['n_vertices']} vertices, t={summary['t']:.4g}): "
        f"max {summary['max']['value']:.4g} at vertex {summary['max']['vertex']}, "
        f"min {summary['min']['value']:.4g} at vertex {summary['min']['vertex']}; {summary['basis_note']}"
    )
    if summary.get("quality"):
        click.echo(quality_line(summary["quality"]))
    if out:
        click.echo(f"wrote {out}")


def register(main):
    """Add ``compute``, ``pca`` and ``variability`` to the ``shapediffs`` group."""
    main.add_command(compute, "compute")
    main.add_command(pca, "pca")
    main.add_command(variability, "variability")
