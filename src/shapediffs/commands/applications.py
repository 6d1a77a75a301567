"""``shapediffs explore``, ``analogy`` and ``align``: Sections 7.2 and 7.3 of the paper.

Each command reads a store written by ``shapediffs compute``
(:mod:`shapediffs.store`) or, for convenience, a source (a folder of meshes or
a manifest, :mod:`shapediffs.sources`) whose differences are then computed in
memory (``--basis``, ``-k``).  Every output names shapes by name.

ROI syntax (``explore --roi``, repeatable)
------------------------------------------
``ball:VERTEX:RADIUS[@SHAPE]``
    Geodesic ball (heat method) of ``RADIUS`` (mesh units) around the 0-based
    ``VERTEX`` of ``SHAPE`` (default: the base).
``vertices:FILE[@SHAPE]``
    0-based vertex indices of ``SHAPE`` (default: the base), whitespace or
    newline separated (``#`` comments allowed).

An ROI on a member is carried to the base by the member's correspondence
(``T: member -> base``: the base vertices hit by the ROI's vertices; a fuzzy
map is rounded to its most likely base vertex).
"""

from __future__ import annotations

import os
from pathlib import Path

import click
import numpy as np

from ..opening import open_collection
from ..plots import render_grid, render_row
from ._common import (
    busy,
    cli_errors,
    echo_json,
    json_option,
    parse_view,
    source_options,
    view_options,
)

__all__ = ["align", "analogy", "explore", "parse_roi", "register"]

# ---------------------------------------------------------------------------
# correspondences
# ---------------------------------------------------------------------------


def _p2p(corr, n):
    """A correspondence as an index array (``None`` -> ``None``; fuzzy -> most likely vertex)."""
    if corr is None:
        return None
    if hasattr(corr, "nnz") or np.ndim(corr) == 2:
        import scipy.sparse as sp

        P = sp.csr_matrix(corr)
        return np.asarray(P.argmax(axis=1)).ravel().astype(np.int64)
    return np.asarray(corr, dtype=np.int64)


# ---------------------------------------------------------------------------
# ROIs
# ---------------------------------------------------------------------------


def _read_indices(path) -> np.ndarray:
    p = Path(path)
    try:
        text = p.read_text()
    except OSError as exc:
        raise ValueError(f"{p}: cannot read the ROI vertex file ({exc.strerror or exc})") from None
    tokens = []
    for line in text.splitlines():
        line = line.split("#", 1)[0]
        tokens.extend(line.replace(",", " ").split())
    try:
        idx = np.array([int(t) for t in tokens], dtype=np.int64)
    except ValueError:
        raise ValueError(f"{p}: ROI vertex file must hold integer vertex indices (0-based)") from None
    if idx.size == 0:
        raise ValueError(f"{p}: the ROI vertex file is empty")
    return idx


def parse_roi(spec: str, coll) -> tuple[np.ndarray, dict]:
    """Turn one ``--roi`` spec into a mask on the base.

    Returns
    -------
    (mask (n_base,) bool array, info dict for the JSON output)
    """
    from ..analysis.explore import geodesic_ball, roi_on_base

    kind, sep, rest = spec.partition(":")
    if not sep or kind not in ("ball", "vertices"):
        raise click.BadParameter(
            f"{spec!r}: use ball:VERTEX:RADIUS[@SHAPE] or vertices:FILE[@SHAPE]", param_hint="--roi"
        )
    shape = coll.base
    if "@" in rest:
        rest, shape = rest.rsplit("@", 1)
        if shape not in coll.names:
            raise click.BadParameter(f"{spec!r}: no shape named {shape!r}", param_hint="--roi")
    mesh = coll.mesh(shape)
    base_mesh = coll.base_mesh()
    info = {"spec": spec, "shape": shape}
    if kind == "ball":
        v, sep, r = rest.partition(":")
        try:
            vertex, radius = int(v), float(r)
        except ValueError:
            raise click.BadParameter(
                f"{spec!r}: use ball:VERTEX:RADIUS (an integer vertex, a radius)", param_hint="--roi"
            ) from None
        if not 0 <= vertex < mesh.n_vertices:
            raise click.BadParameter(
                f"{spec!r}: vertex {vertex} outside 0..{mesh.n_vertices - 1} of {shape!r}", param_hint="--roi"
            )
        if not radius > 0:
            raise click.BadParameter(f"{spec!r}: the radius must be positive", param_hint="--roi")
        roi = geodesic_ball(mesh, vertex, radius)
        info.update(center=vertex, radius=radius)
    else:
        roi = _read_indices(rest)
        info.update(file=rest)
    corr = None if shape == coll.base else _p2p(coll.correspondence(shape), mesh.n_vertices)
    mask = roi_on_base(roi, base_mesh.n_vertices, correspondence=corr, n_member=mesh.n_vertices)
    info["n_roi_vertices"] = int(np.count_nonzero(roi) if roi.dtype == bool else np.unique(roi).size)
    info["n_base_vertices"] = int(mask.sum())
    return mask, info


# ---------------------------------------------------------------------------
# pictures
# ---------------------------------------------------------------------------


def _roi_on(coll, name, mask):
    """The base ROI pulled back to a member (values in [0, 1]) for painting."""
    corr = coll.correspondence(name) if name != coll.base else None
    m = mask.astype(np.float64)
    if corr is None:
        return m
    if hasattr(corr, "nnz") or np.ndim(corr) == 2:
        return np.asarray(corr @ m).ravel()
    return m[np.asarray(corr)]


# ---------------------------------------------------------------------------
# explore
# ---------------------------------------------------------------------------


def _rows(ranking, top):
    d = ranking.to_dict()["ranking"]
    d = d if not top else d[:top]
    return [{"name": r["name"], "distance": r["distance"]} for r in d]


@click.command()
@click.argument("store", type=str)
@click.option(
    "--roi",
    "rois",
    multiple=True,
    required=True,
    help="Region of interest (repeatable): ball:VERTEX:RADIUS[@SHAPE] or vertices:FILE[@SHAPE] "
    "(0-based vertices; default SHAPE: the base).",
)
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
@click.option(
    "--t", "t", type=float, default=None, help="ROI diffusion time (default ln(10)/lambda_max of the base's LB basis)."
)
@click.option("--area-weight", type=click.FloatRange(0), default=1.0, show_default=True)
@click.option("--conformal-weight", type=click.FloatRange(0), default=1.0, show_default=True)
@click.option(
    "--top", type=click.IntRange(0), default=10, show_default=True, help="Shapes listed per ranking (0: all)."
)
@click.option(
    "--out",
    type=click.Path(dir_okay=False, path_type=str),
    default=None,
    help="PNG: the ROI on the base, then the first ranking's shapes (ROI carried to each).",
)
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
    area_weight,
    conformal_weight,
    top,
    out,
    view,
    up,
    source,
    as_json,
):
    """Explore STORE along regions of interest (Section 7.2): sort, magnify, interpolate.

    Each ROI becomes a smoothed indicator rho on the base; shape N_i is described along it by
    [V_i rho, R_i rho]. Give at least one of --like, --magnify, --interpolate.
    """
    from ..analysis.explore import ROIExplorer

    if like is None and magnify_name is None and interp is None:
        raise click.UsageError("give --like NAME, --magnify NAME and/or --interpolate FROM TO")
    if area_weight == 0 and conformal_weight == 0:
        raise click.UsageError("--area-weight and --conformal-weight cannot both be 0")
    with cli_errors():
        vw = parse_view(view)
        coll = open_collection(store, **source)
        parsed = [parse_roi(r, coll) for r in rois]
        masks = [m for m, _ in parsed]
        diffs = coll.differences()
        for n in [like, magnify_name, *(interp or ())]:
            if n is not None:
                diffs.index(n)
        ex = ROIExplorer(diffs, masks, t=t, area_weight=area_weight, conformal_weight=conformal_weight)
        res = {
            "store": coll.location,
            "base": diffs.base,
            "n_shapes": len(diffs.names),
            "option": coll.option,
            "option_note": coll.option_note(),
            "t": ex.t,
            "weights": {"area": area_weight, "conformal": conformal_weight},
            "rois": [info for _, info in parsed],
        }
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
        f"{res['n_shapes']} shapes, base {res['base']!r}, {res['option_note']}; "
        + "; ".join(f"ROI {i['spec']}: {i['n_base_vertices']} base vertices" for i in res["rois"])
    )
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


# ---------------------------------------------------------------------------
# analogy
# ---------------------------------------------------------------------------


def _index(names, name, option):
    """Position of a shape in a collection, or a one-line error naming the option."""
    if name not in names:
        raise click.BadParameter(
            f"no shape named {name!r} (shapes: {', '.join(names[:8])}{', ...' if len(names) > 8 else ''})",
            param_hint=option,
        )
    return names.index(name)


def _cross_map_file(path, n_lines, n_range, one_based):
    from ..sources import read_index_file

    return read_index_file(
        path,
        n_lines=n_lines,
        n_range=n_range,
        one_based=one_based,
        what="cross map (one line per vertex of the second base: its vertex on the first)",
    )


@click.command()
@click.argument("stores", nargs=-1, required=True, type=str)
@click.option("--a", "a", default=None, help="Shape A (one store).")
@click.option("--b", "b", default=None, help="Shape B (one store): B is to A ...")
@click.option("--c", "c", default=None, help="Shape C (one store): ... as ? is to C.")
@click.option(
    "--cross-map",
    type=click.Path(exists=True, dir_okay=False, path_type=str),
    default=None,
    help="Two stores: point-to-point map T: base2 -> base1, one line per vertex of the second base. "
    "One store: the map C -> A, one line per vertex of C (its vertex on A).",
)
@click.option("--one-based", is_flag=True, help="The --cross-map file counts vertices from 1.")
@click.option(
    "--template",
    nargs=2,
    type=click.Path(exists=True, dir_okay=False, path_type=str),
    default=None,
    metavar="VTS1 VTS2",
    help="Two stores: the cross map from the two bases' template files (.vts, 1-based).",
)
@click.option(
    "--no-cross-map",
    is_flag=True,
    help="Compare conjugation-invariant descriptors only (singular values or spectrum); one store: "
    "of each pair's own differences (A -> B, C -> X), independent of the base.",
)
@click.option(
    "--invariant",
    type=click.Choice(["singular", "spectrum"]),
    default="singular",
    show_default=True,
    help="Descriptor used with --no-cross-map.",
)
@click.option(
    "--method",
    type=click.Choice(["pca", "commutation"]),
    default="pca",
    show_default=True,
    help="Two stores with a cross map: PCA of the transported differences, or |G V1 - V2 G| distances.",
)
@click.option("--area-weight", type=click.FloatRange(0), default=1.0, show_default=True)
@click.option("--conformal-weight", type=click.FloatRange(0), default=1.0, show_default=True)
@click.option("--top", type=click.IntRange(0), default=5, show_default=True, help="Candidates listed (0: all).")
@click.option(
    "--out",
    type=click.Path(dir_okay=False, path_type=str),
    default=None,
    help="PNG: A, B, C and the best three candidates (one store); both collections, matched (two).",
)
@view_options
@source_options
@json_option()
def analogy(
    stores,
    a,
    b,
    c,
    cross_map,
    one_based,
    template,
    no_cross_map,
    invariant,
    method,
    area_weight,
    conformal_weight,
    top,
    out,
    view,
    up,
    source,
    as_json,
):
    """Shape analogies (Section 7.3).

    \b
    One store:  shapediffs analogy STORE --a A --b B --c C [--cross-map FILE]
        ranks every shape X for "X is to C as B is to A" (cross map: the store's own maps,
        or FILE: a point-to-point map C -> A, one line per vertex of C).
    Two stores: shapediffs analogy STORE1 STORE2 [--cross-map FILE | --template VTS1 VTS2 | --no-cross-map]
        matches every member of STORE1 with one of STORE2 (Figure 10): their differences from
        their bases are compared through the map between the two bases, or by singular values.
    """
    from ..analysis import analogies as an

    if area_weight == 0 and conformal_weight == 0:
        raise click.UsageError("--area-weight and --conformal-weight cannot both be 0")
    kw = {"area_weight": area_weight, "conformal_weight": conformal_weight}
    with cli_errors():
        if len(stores) == 1:
            if None in (a, b, c):
                raise click.UsageError("one store: give --a, --b and --c")
            if template:
                raise click.UsageError("--template relates two stores; inside one store give --cross-map FILE")
            if cross_map and no_cross_map:
                raise click.UsageError("give --cross-map FILE or --no-cross-map, not both")
            coll = open_collection(stores[0], **source)
            diffs = None if no_cross_map else coll.differences()
            if cross_map:
                from ..bases import LBBasis, lb_basis

                if not isinstance(diffs.basis, LBBasis):
                    raise click.UsageError("--cross-map inside one store needs a Laplace-Beltrami basis on the base")
                mesh_a, mesh_c = coll.mesh(a), coll.mesh(c)
                T_ca = _cross_map_file(cross_map, mesh_c.n_vertices, mesh_a.n_vertices, one_based)
                ka = diffs.basis.size
                r = an.cross_map_analogy(
                    diffs,
                    a,
                    b,
                    c,
                    lb_basis(mesh_a, ka),
                    lb_basis(mesh_c, ka),
                    coll.correspondence(a),
                    coll.correspondence(c),
                    T_ca,
                    **kw,
                )
            elif no_cross_map:  # each pair's own difference: independent of the base
                names = coll.names
                ia, ib, ic = (_index(names, x, "--" + w) for x, w in ((a, "a"), (b, "b"), (c, "c")))
                with busy(f"pairwise differences of {a}->{b} and {c}->every shape"):
                    pairs = coll.pairwise(pairs=[(ia, ib)] + [(ic, j) for j in range(len(names))])
                r = an.pairwise_analogy(pairs, a, b, c, invariant=invariant, **kw)
            else:
                r = an.collection_analogy(diffs, a, b, c, **kw)
            rows = r.to_dict()["ranking"]
            rows = [{"name": x["name"], "distance": x["score"]} for x in (rows[:top] if top else rows)]
            res = {
                "store": coll.location,
                "option": coll.option,
                "option_note": coll.option_note(),
                "a": a,
                "b": b,
                "c": c,
                "cross_map": os.fspath(cross_map) if cross_map else ("none" if no_cross_map else "store"),
                "best": r.best,
                "ranking": rows,
            }
            if out:
                best3 = [x["name"] for x in r.to_dict()["ranking"][:3]]
                meshes = [coll.mesh(x) for x in (a, b, c, *best3)]
                titles = [f"A {a}", f"B {b}", f"C {c}"] + [f"#{i + 1} {x}" for i, x in enumerate(best3)]
                render_row(
                    meshes,
                    out,
                    titles=titles,
                    view=parse_view(view),
                    up=up,
                    suptitle=f"B is to A as ? is to C (cross map: {res['cross_map']})",
                )
        elif len(stores) == 2:
            if any(x is not None for x in (a, b, c)):
                raise click.UsageError("--a/--b/--c are for one store")
            if sum(bool(x) for x in (cross_map, template, no_cross_map)) != 1:
                raise click.UsageError("two stores: give exactly one of --cross-map, --template, --no-cross-map")
            c1 = open_collection(stores[0], **source)
            c2 = open_collection(stores[1], **source)
            d1, d2 = c1.differences(), c2.differences()
            if no_cross_map:
                m = an.invariant_multiple_analogies(
                    d1.area,
                    d2.area,
                    R1=d1.conformal,
                    R2=d2.conformal,
                    invariant=invariant,
                    names1=d1.names,
                    names2=d2.names,
                    **kw,
                )
                how = "none"
            else:
                from ..correspondence import read_vts, template_correspondence
                from ..maps import FunctionalMap

                m1, m2 = c1.base_mesh(), c2.base_mesh()
                if cross_map:
                    T = _cross_map_file(cross_map, m2.n_vertices, m1.n_vertices, one_based)
                    how = os.fspath(cross_map)
                else:
                    v1, v2 = read_vts(template[0], m1.n_vertices), read_vts(template[1], m2.n_vertices)
                    T = template_correspondence(v1, v2, m2.vertices)
                    how = "template"
                G = FunctionalMap.from_p2p(T, d1.basis, d2.basis).matrix
                if hasattr(G, "toarray"):
                    G = G.toarray()
                m = an.multiple_analogies(
                    d1.area,
                    d2.area,
                    G,
                    R1=d1.conformal,
                    R2=d2.conformal,
                    method=method,
                    names1=d1.names,
                    names2=d2.names,
                    **kw,
                )
            res = {
                "stores": [c1.location, c2.location],
                "bases": [d1.base, d2.base],
                "options": [c1.option, c2.option],
                "option_notes": [c1.option_note(), c2.option_note()],
                "cross_map": how,
                "method": None if no_cross_map else method,
                **m.to_dict(),
            }
            if out:
                matched = [d2.names[j] if j >= 0 else None for j in m.assignment]
                rows = [[c1.mesh(x) for x in d1.names], [c2.mesh(x) for x in matched if x is not None]]
                titles = [list(d1.names), [x for x in matched if x is not None]]
                render_grid(
                    rows,
                    out,
                    titles=titles,
                    view=parse_view(view),
                    up=up,
                    row_labels=["first", "matched"],
                    suptitle=f"multiple analogies (cross map: {how}, {res['method'] or 'invariants'})",
                )
        else:
            raise click.UsageError("give one store (with --a --b --c) or two stores")
    if out:
        res["out"] = os.fspath(out)
    if as_json:
        echo_json(res)
        return
    if "ranking" in res:
        click.echo(f"? is to {c} as {b} is to {a}: {res['best']}")
        for row in res["ranking"]:
            click.echo(f"  {row['name']}  {row['distance']:.4g}")
    else:
        for row in res["matches"]:
            click.echo(f"  {row['name']} -> {row['assigned_name']}  (nearest {row['nearest_name']})")
    click.echo("; ".join([res["option_note"]] if "option_note" in res else res["option_notes"]))
    if out:
        click.echo(f"wrote {out}")


# ---------------------------------------------------------------------------
# align
# ---------------------------------------------------------------------------


@click.command()
@click.argument("first", type=str)
@click.argument("second", type=str)
@click.option("--top", type=click.IntRange(1, 1000), default=2, show_default=True, help="Permutations listed.")
@click.option(
    "--block",
    type=click.IntRange(2, 2000),
    default=20,
    show_default=True,
    help="Compare the leading BLOCK x BLOCK part of each difference (the lowest LB frequencies).",
)
@click.option("--descriptor", type=click.Choice(["singular", "spectrum"]), default="singular", show_default=True)
@click.option(
    "--method",
    type=click.Choice(["auto", "exhaustive", "qap"]),
    default="auto",
    show_default=True,
    help="auto: every permutation for up to 8 shapes, else the quadratic-assignment solver.",
)
@click.option("--restarts", type=click.IntRange(1, 10000), default=16, show_default=True, help="QAP starts.")
@click.option("--seed", type=int, default=0, show_default=True, help="QAP random seed.")
@click.option("--area-weight", type=click.FloatRange(0), default=1.0, show_default=True)
@click.option("--conformal-weight", type=click.FloatRange(0), default=1.0, show_default=True)
@click.option(
    "--out",
    type=click.Path(dir_okay=False, path_type=str),
    default=None,
    help="PNG: the first collection, then the second one in the order of each listed permutation.",
)
@view_options
@source_options(choices=("auto", "lb", "lb-hat"))
@json_option("Print the result as JSON (pairs of shape names).")
def align(
    first,
    second,
    top,
    block,
    descriptor,
    method,
    restarts,
    seed,
    area_weight,
    conformal_weight,
    out,
    view,
    up,
    source,
    as_json,
):
    """Align two collections of n shapes without a map between them (Section 7.3, Figures 12 and 13).

    FIRST and SECOND are stores or sources, each in correspondence internally. Every ordered pair
    of shapes inside a collection is described by the singular values of the differences of the
    map between the two shapes themselves (the first as base, in its own LB basis), so that
    nothing depends on which shape is a collection's base or on the file order; the
    permutations whose pairs agree best are listed.
    """
    from ..analysis.alignment import align_pairwise

    if area_weight == 0 and conformal_weight == 0:
        raise click.UsageError("--area-weight and --conformal-weight cannot both be 0")
    with cli_errors():
        ca = open_collection(first, **source)
        cb = open_collection(second, **source)
        n = len(ca.names)
        if n != len(cb.names):
            raise click.UsageError(f"the collections differ in size: {n} vs {len(cb.names)} shapes")
        how = (
            "every permutation"
            if method == "exhaustive" or (method == "auto" and n <= 8)
            else f"quadratic assignment, {restarts} starts"
        )
        with busy(f"pairwise differences of {n} x {n - 1} ordered pairs, twice"):
            pa, pb = ca.pairwise(block), cb.pairwise(block)
        with busy(f"aligning {n} x {n} shapes ({how})"):
            al = align_pairwise(
                pa,
                pb,
                top=top,
                method=method,
                invariant=descriptor,
                k=block,
                area_weight=area_weight,
                conformal_weight=conformal_weight,
                restarts=restarts,
                seed=seed,
            )
        res = {
            "first": ca.location,
            "second": cb.location,
            "n": n,
            "options": [ca.option, cb.option],
            "option_notes": [ca.option_note(), cb.option_note()],
            "pairwise": [pa.params, pb.params],
            **al.to_dict(),
        }
        for row in res["alignments"]:
            row.pop("permutation")
            row["distance"] = row.pop("score")
        if out:
            rows = [[ca.mesh(x) for x in pa.names]] + [[cb.mesh(pb.names[j]) for j in p] for p in al.permutations]
            titles = [list(pa.names)] + [[pb.names[j] for j in p] for p in al.permutations]
            labels = ["first"] + [f"#{r + 1} ({s:.3g})" for r, s in enumerate(al.scores)]
            render_grid(
                rows,
                out,
                titles=titles,
                view=parse_view(view),
                up=up,
                row_labels=labels,
                suptitle="alignment without a cross map: best permutations",
            )
            res["out"] = os.fspath(out)
    if as_json:
        echo_json(res)
        return
    for row in res["alignments"]:
        click.echo(
            f"#{row['rank']} distance {row['distance']:.4g}: " + ", ".join(f"{x} = {y}" for x, y in row["pairs"])
        )
    click.echo(f"first: {res['option_notes'][0]}; second: {res['option_notes'][1]}")
    if out:
        click.echo(f"wrote {out}")


def register(main):
    """Add ``explore``, ``analogy`` and ``align`` to the ``shapediffs`` group."""
    main.add_command(explore, "explore")
    main.add_command(analogy, "analogy")
    main.add_command(align, "align")
