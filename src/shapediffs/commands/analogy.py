"""``shapediffs analogy``: shape analogies in one collection or between two (Section 7.3 of the paper).

One store ranks every shape X for "X is to C as B is to A"; two stores match
every member of the first with one of the second (Figure 10), through a cross
map between the two bases or by conjugation-invariant descriptors
(:mod:`shapediffs.analysis.analogies`).
"""

from __future__ import annotations

import os

import click

from ..opening import open_collection
from ..plots import render_grid, render_row
from ._common import busy, cli_errors, echo_json, json_option, parse_view, source_options, view_options

__all__ = ["analogy", "register"]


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
    from ..analysis import multiple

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
                m = multiple.invariant_multiple_analogies(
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
                m = multiple.multiple_analogies(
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


def register(main):
    """Add ``analogy`` to the ``shapediffs`` group."""
    main.add_command(analogy, "analogy")
