"""``shapediffs explore``: a collection browsed along regions of interest (Section 7.2 of the paper).

The ROIs (``--roi``, syntax in :mod:`shapediffs.commands.roi`) become smoothed
indicators on the base; the command sorts, magnifies and interpolates with
:class:`~shapediffs.analysis.explore.ROIExplorer`.
"""

from __future__ import annotations

import os

import click
import numpy as np

from ..opening import open_collection
from ..plots import render_row
from ._common import (
    cli_errors,
    echo_json,
    json_option,
    out_option,
    parse_view,
    roi_option,
    source_options,
    time_option,
    top_option,
    view_options,
    weight_options,
    weighted_differences,
)
from .collections import quality_line
from .roi import parse_roi

__all__ = ["explore", "register"]


def _roi_on(coll, name, mask):
    """The base ROI pulled back to a member (values in [0, 1]) for painting."""
    corr = coll.correspondence(name) if name != coll.base else None
    m = mask.astype(np.float64)
    if corr is None:
        return m
    if hasattr(corr, "nnz") or np.ndim(corr) == 2:
        return np.asarray(corr @ m).ravel()
    return m[np.asarray(corr)]


def _rows(ranking, top):
    d = ranking.to_dict()["ranking"]
    d = d if not top else d[:top]
    return [{"name": r["name"], "distance": r["distance"]} for r in d]


@click.command()
@click.argument("store", type=str)
@roi_option("Region of interest", required=True)
@click.option("--like", default=None, help="Sort the collection by similarity to this shape along the ROIs.")
@click.option(
    "--combine",
    type=click.Choice(["sum", "max"]),
    default="sum",
    show_default=True,
    help="Several ROIs: sum of median-normalised distances, or their maximum (similar along every ROI).",
)
@click.option(
    "--magnify",
    "magnify_name",
    default=None,
    help="Shapes closest to --factor times this shape's deformation (from the base) along the first ROI.",
)
@click.option("--factor", type=float, default=2.0, show_default=True, help="Magnification factor.")
@click.option(
    "--literal",
    is_flag=True,
    help="Magnify s V rho itself instead of the deviation from the identity (see docs/applications.md).",
)
@click.option(
    "--interpolate",
    "interp",
    nargs=2,
    default=None,
    metavar="FROM TO",
    help="Shapes closest to equally spaced descriptors from FROM to TO along the first ROI.",
)
@click.option(
    "--steps",
    type=click.IntRange(2, 1000),
    default=5,
    show_default=True,
    help="Interpolation samples, endpoints included.",
)
@time_option("ROI diffusion time (default ln(10)/lambda_max of the base's LB basis).")
@weight_options(
    "Weight of the E rho part of the ROI descriptor: sees a region bend isometrically",
    "Weight of the two O rho parts of the ROI descriptor: see a region bend, and localise",
)
@top_option("Shapes listed per ranking (0: all).", default=10)
@out_option("PNG: the ROI on the base, then the first ranking's shapes (ROI carried to each).")
@view_options
@source_options
@json_option()
def explore(
    store,
    rois,
    like,
    combine,
    magnify_name,
    factor,
    literal,
    interp,
    steps,
    t,
    weights,
    top,
    out,
    view,
    up,
    source,
    as_json,
):
    """Explore STORE along regions of interest (Section 7.2): sort, magnify, interpolate.

    Each ROI becomes a smoothed indicator rho on the base; shape N_i is described along it by
    [V_i rho, R_i rho] (and E_i rho with --extrinsic-weight, the offset parts O_i rho with
    --offset-weight). Give at least one of --like, --magnify, --interpolate.
    """
    from ..analysis.explore import ROIExplorer

    if like is None and magnify_name is None and interp is None:
        raise click.UsageError("give --like NAME, --magnify NAME and/or --interpolate FROM TO")
    with cli_errors():
        vw = parse_view(view)
        coll = open_collection(store, **source)
        parsed = [parse_roi(r, coll) for r in rois]
        masks = [m for m, _ in parsed]
        diffs = weighted_differences(coll, weights)
        for n in [like, magnify_name, *(interp or ())]:
            if n is not None:
                diffs.index(n)
        ex = ROIExplorer(diffs, masks, t=t, weights=weights)
        res = {
            "store": coll.location,
            "base": diffs.base,
            "n_shapes": len(diffs.names),
            "basis": coll.basis,
            "basis_note": coll.basis_note(),
            "t": ex.t,
            "weights": weights.to_dict(),
            "rois": [info for _, info in parsed],
        }
        if diffs.quality:
            res["quality"] = diffs.quality
        first = None
        if like is not None:
            r = ex.sort(like, combine=combine)
            res["similar"] = {"like": like, "combine": combine if len(masks) > 1 else None, "ranking": _rows(r, top)}
            first = first or (
                "similar to " + like,
                [x["name"] for x in res["similar"]["ranking"]],
                [x["distance"] for x in res["similar"]["ranking"]],
                [],
            )
        if magnify_name is not None:
            mode = "literal" if literal else "deviation"
            r = ex.magnify(magnify_name, factor, mode=mode)
            res["magnify"] = {"like": magnify_name, "factor": factor, "mode": mode, "ranking": _rows(r, top)}
            first = first or (
                f"{factor:g} x the deformation of {magnify_name} (from the base)",
                [x["name"] for x in res["magnify"]["ranking"]],
                [x["distance"] for x in res["magnify"]["ranking"]],
                [magnify_name],
            )
        if interp is not None:
            it = ex.interpolate(interp[0], interp[1], steps)
            rows = [
                {"step": x["step"], "name": x["name"], "distance": x["distance"]} for x in it.to_dict()["interpolation"]
            ]
            res["interpolate"] = {"from": interp[0], "to": interp[1], "steps": steps, "shapes": rows}
            first = first or (
                f"interpolation from {interp[0]} to {interp[1]}",
                [x["name"] for x in rows],
                [x["distance"] for x in rows],
                [],
            )
        if out:
            label, names, dists, given = first
            names = names[: max(top, 1) if top else len(names)][:8]
            union = np.logical_or.reduce(masks)
            meshes = [coll.base_mesh()] + [coll.mesh(n) for n in given + names]
            values = [union.astype(float)] + [_roi_on(coll, n, union) for n in given + names]
            titles = (
                [f"ROI on {diffs.base}"]
                + [f"input {n}" for n in given]
                + [f"{n}\n{d:.3g}" for n, d in zip(names, dists, strict=False)]
            )
            render_row(meshes, out, values=values, titles=titles, view=vw, up=up, suptitle=label, outline=True)
            res["out"] = os.fspath(out)
    if as_json:
        echo_json(res)
        return
    click.echo(
        f"{res['n_shapes']} shapes, base {res['base']!r}, {res['basis_note']}; "
        + "; ".join(f"ROI {i['spec']}: {i['n_base_vertices']} base vertices" for i in res["rois"])
    )
    if res.get("quality"):
        click.echo(quality_line(res["quality"]))
    for key, title in (("similar", "similar to {like}"), ("magnify", "{factor:g} x the deformation of {like}")):
        if key in res:
            click.echo(title.format(**res[key]) + ":")
            for row in res[key]["ranking"]:
                click.echo(f"  {row['name']}  {row['distance']:.4g}")
    if "interpolate" in res:
        click.echo(f"from {res['interpolate']['from']} to {res['interpolate']['to']}:")
        for row in res["interpolate"]["shapes"]:
            click.echo(f"  step {row['step']}: {row['name']}  {row['distance']:.4g}")
    if out:
        click.echo(f"wrote {out}")


def register(main):
    """Add ``explore`` to the ``shapediffs`` group."""
    main.add_command(explore, "explore")
