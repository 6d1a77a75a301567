"""Plumbing shared by the ``shapediffs`` subcommands.

Errors become one-line messages (:func:`cli_errors`), ``--json`` prints one
JSON document on stdout (:func:`json_option`, :func:`echo_json`), and the
options that several commands take are declared once, here: :func:`source_options`
(``--basis``, ``-k``: how a source given where a store is expected is computed
in memory), :func:`difference_options` (the fields of ``DifferenceOptions``, as
one object), :func:`out_option` (``--out``), :func:`view_options`
(``--view``, ``--up``), :func:`cross_map_options` (``--cross-map``, ``--one-based``)
and one function per other shared option.
"""

from __future__ import annotations

import contextlib
import functools
import json
import math
import warnings

import click

from .._optional import MissingDependency
from ..analysis.weights import KindWeights
from ..difference_sets import STORED_KINDS
from ..plots import UP_AXES

__all__ = [
    "ERRORS",
    "base_option",
    "basis_option",
    "cli_errors",
    "cross_map_options",
    "difference_options",
    "echo_json",
    "faithful_option",
    "fail",
    "invariant_option",
    "json_option",
    "k_option",
    "kind_option",
    "maps_option",
    "out_option",
    "parse_view",
    "parse_views",
    "quiet_option",
    "roi_option",
    "second_option",
    "source_options",
    "stored_extrinsic",
    "stored_offset",
    "weighted_differences",
    "time_option",
    "top_option",
    "view_options",
    "weight_options",
]

#: the ``--basis`` choices (:data:`shapediffs.collection.BASIS_CHOICES`), ``auto`` first
BASIS_CHOICES = ("auto", "lb", "lb-hat", "hat")

#: exceptions that the library raises for bad input (and a missing optional package); shown as one-line messages
ERRORS = (ValueError, RuntimeError, OSError, KeyError, IndexError, OverflowError, MissingDependency)


def fail(exc: BaseException):
    """Raise ``exc`` as a :class:`click.ClickException` (its message and notes, no traceback)."""
    msg = str(exc.args[0] if exc.args else exc) if isinstance(exc, KeyError) else str(exc)
    notes = getattr(exc, "__notes__", None)
    if notes:
        msg += "\n" + "\n".join(notes)
    raise click.ClickException(msg) from None


@contextlib.contextmanager
def cli_errors():
    """Turn the library's input errors (:data:`ERRORS`) into one-line ``Error: ...`` messages."""
    try:
        yield
    except click.ClickException:
        raise
    except ERRORS as exc:
        fail(exc)


def _finite(obj, bad: list):
    """``obj`` with every non-finite float replaced by ``None`` (their count appended to ``bad``)."""
    if isinstance(obj, float) and not math.isfinite(obj):
        bad.append(obj)
        return None
    if isinstance(obj, dict):
        return {k: _finite(v, bad) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_finite(v, bad) for v in obj]
    return obj


def echo_json(obj) -> None:
    """Print ``obj`` as one standard JSON document on stdout.

    Standard JSON has no NaN or infinity: such values are printed as ``null``,
    with a warning on stderr saying how many."""
    bad: list = []
    text = json.dumps(_finite(obj, bad), allow_nan=False)
    if bad:
        click.echo(
            f"Warning: {len(bad)} value(s) of this result are not finite numbers (NaN or infinite); "
            "printed as null in the JSON",
            err=True,
        )
    click.echo(text)


def kind_option(help: str = "Which shape differences to analyse.", *, default: str = "area", both: bool = False):
    """The ``--kind`` choice of the stored kinds (:data:`~shapediffs.difference_sets.STORED_KINDS`, parameter
    ``kind``); ``both``: also ``both`` (area and conformal)."""
    return click.option(
        "--kind",
        type=click.Choice([*STORED_KINDS, "both"] if both else list(STORED_KINDS)),
        default=default,
        show_default=True,
        help=help,
    )


def weight_options(extrinsic_help: str, offset_help: str):
    """``--area-weight`` and ``--conformal-weight`` (default 1), ``--extrinsic-weight`` and ``--offset-weight``
    (default 0), each ``>= 0``: the weights of the kinds (the offset weight weighs both offset-surface kinds);
    ``extrinsic_help`` and ``offset_help`` say what those parts do there.

    The decorated command receives them as one keyword ``weights``, a
    :class:`~shapediffs.analysis.weights.KindWeights` (all 0, or not finite: a usage error).
    """
    options = [
        click.option("--area-weight", type=click.FloatRange(0), default=1.0, show_default=True),
        click.option("--conformal-weight", type=click.FloatRange(0), default=1.0, show_default=True),
        click.option(
            "--extrinsic-weight",
            type=click.FloatRange(0),
            default=0.0,
            show_default=True,
            help=extrinsic_help + " (docs/synthesis.md)",
        ),
        click.option(
            "--offset-weight",
            type=click.FloatRange(0),
            default=0.0,
            show_default=True,
            help=offset_help + " (both offset-surface kinds, docs/synthesis.md; a store computed with "
            "--kinds area,conformal,offset-area,offset-conformal)",
        ),
    ]

    def decorate(f):
        @functools.wraps(f)
        def wrapper(*args, area_weight, conformal_weight, extrinsic_weight, offset_weight, **kw):
            try:
                weights = KindWeights(area_weight, conformal_weight, extrinsic_weight, offset_weight)
            except ValueError as exc:
                raise click.UsageError(
                    f"{exc} (--area-weight, --conformal-weight, --extrinsic-weight, --offset-weight)"
                ) from None
            return f(*args, weights=weights, **kw)

        for declare in reversed(options):
            wrapper = declare(wrapper)
        return wrapper

    return decorate


def stored_extrinsic(coll, diffs):
    """``diffs`` when it holds the extrinsic differences, else a one-line error naming the collection and ``--kinds``.

    ``coll`` is the :class:`~shapediffs.opening.OpenedCollection` the differences ``diffs`` came from.
    """
    if diffs.extrinsic is None:
        raise click.ClickException(
            f"{coll.location} has no extrinsic differences (a hat basis on the base, or a store computed without "
            "them): recompute it with `shapediffs compute SOURCE --store STORE --kinds area,conformal,extrinsic "
            "--overwrite` (basis lb or lb-hat), or give --extrinsic-weight 0"
        )
    return diffs


def stored_offset(coll, diffs):
    """``diffs`` when it holds both offset-surface kinds, else a one-line error naming the collection and ``--kinds``.

    ``coll`` is the :class:`~shapediffs.opening.OpenedCollection` the differences ``diffs`` came from.
    """
    if diffs.offset_area is None or diffs.offset_conformal is None:
        raise click.ClickException(
            f"{coll.location} has no offset differences (a SOURCE opened without a store, a hat basis on the base, "
            "or a store computed without them): compute a store with `shapediffs compute SOURCE --store STORE "
            "--kinds area,conformal,offset-area,offset-conformal --overwrite` (basis lb or lb-hat), or give "
            "--offset-weight 0"
        )
    return diffs


def weighted_differences(coll, weights: KindWeights):
    """``coll.differences()`` with the kinds the non-zero ``weights`` need (:func:`stored_extrinsic`,
    :func:`stored_offset`: else a one-line error)."""
    diffs = coll.differences()
    if weights.extrinsic:
        stored_extrinsic(coll, diffs)
    if weights.offset:
        stored_offset(coll, diffs)
    return diffs


def time_option(help: str):
    """The ``--t`` diffusion or heat-kernel time (parameter ``t``, default None: the command's default)."""
    return click.option("--t", "t", type=float, default=None, help=help)


def cross_map_options(help: str):
    """``--cross-map FILE`` (parameter ``cross_map``: a point-to-point map, one line per vertex of the shape
    it maps from; ``help`` says which map) and ``--one-based`` (parameter ``one_based``: the file counts
    vertices from 1)."""

    def decorate(f):
        f = click.option("--one-based", is_flag=True, help="The --cross-map file counts vertices from 1.")(f)
        return click.option(
            "--cross-map", type=click.Path(exists=True, dir_okay=False, path_type=str), default=None, help=help
        )(f)

    return decorate


def base_option(help: str):
    """``--base NAME``: the base shape's name (parameter ``base``; default None: the source's own base)."""
    return click.option("--base", default=None, metavar="NAME", help=help)


def quiet_option(help: str):
    """``--quiet/-q``: no progress display (parameter ``quiet``)."""
    return click.option("--quiet", "-q", is_flag=True, help=help)


def invariant_option(help: str):
    """The ``--invariant singular|spectrum`` choice (parameter ``invariant``, the library's keyword:
    :func:`shapediffs.analysis.invariants.invariant_descriptor`)."""
    return click.option(
        "--invariant", type=click.Choice(["singular", "spectrum"]), default="singular", show_default=True, help=help
    )


def top_option(help: str, *, default: int, low: int = 0, high: int | None = None):
    """The ``--top N`` count of rows listed (parameter ``top``, ``low <= N <= high``)."""
    return click.option("--top", type=click.IntRange(low, high), default=default, show_default=True, help=help)


#: the ``--roi`` syntax (:mod:`shapediffs.commands.roi`)
ROI_SYNTAX = "ball:VERTEX:RADIUS[@SHAPE] or vertices:FILE[@SHAPE] (0-based vertices; default SHAPE: the base)"


def roi_option(help: str, *, required: bool = False):
    """The repeatable ``--roi`` region (parameter ``rois``, a tuple of :data:`ROI_SYNTAX` strings)."""
    return click.option("--roi", "rois", multiple=True, required=required, help=f"{help} (repeatable): {ROI_SYNTAX}.")


def second_option(help: str):
    """The ``--second STORE2`` store or source (parameter ``second``, default None)."""
    return click.option("--second", default=None, type=str, metavar="STORE2", help=help)


def k_option(help: str, *, default: int, high: int = 2000):
    """The ``-k`` number of Laplace-Beltrami eigenfunctions on the base (parameter ``k``)."""
    return click.option("-k", "k", type=click.IntRange(2, high), default=default, show_default=True, help=help)


def basis_option(help: str, *, choices=BASIS_CHOICES, default: str = "auto"):
    """The ``--basis`` choice (parameter ``basis``, :data:`BASIS_CHOICES`)."""
    return click.option(
        "--basis", "basis", type=click.Choice(list(choices)), default=default, show_default=True, help=help
    )


def json_option(help: str = "Print the result as JSON (shapes by name)."):
    """The ``--json`` flag (parameter ``as_json``)."""
    return click.option("--json", "as_json", is_flag=True, help=help)


MAPS_HELP = (
    "'given': the correspondences the folder (identical) or manifest names; 'estimate': each member's "
    "map to the base estimated by matching (as `shapediffs match`, then the faithful refinement: "
    "--faithful), with the manifest's landmarks if any."
)

FAITHFUL_HELP = (
    "With --maps estimate: end every estimated map with the faithful refinement (the default; docs/faithful.md: "
    "proper-map iterations without the orthogonality that biases the maps toward area preservation, then a "
    "vertex-to-point map; about twice the matching time). --no-faithful: the spectral maps of `shapediffs "
    "match` (ZoomOut / Discrete Optimization)."
)


def faithful_option(help: str = FAITHFUL_HELP):
    """The ``--faithful/--no-faithful`` flag (parameter ``faithful``, default on: ``DifferenceOptions.faithful``)."""
    return click.option("--faithful/--no-faithful", "faithful", default=True, show_default=True, help=help)


def maps_option(help: str = MAPS_HELP):
    """The ``--maps given|estimate`` choice (parameter ``maps``; :data:`shapediffs.sources.MAPS`)."""
    return click.option(
        "--maps", "maps", type=click.Choice(["given", "estimate"]), default="given", show_default=True, help=help
    )


def source_options(func=None, *, k: int = 64, choices=BASIS_CHOICES):
    """``--basis``, ``-k``, ``--maps`` and ``--faithful`` for a STORE argument that is a source computed in memory.

    The decorated command receives them as one keyword ``source``, a dict of
    the keywords of :func:`shapediffs.opening.open_collection`.
    """

    def decorate(f):
        @functools.wraps(f)
        def wrapper(*args, basis, k, maps, faithful, **kw):
            source = {"basis": basis, "k": k, "maps": maps, "faithful": faithful, "progress": True}
            return f(*args, source=source, **kw)

        wrapper = faithful_option("When a STORE argument is a source: " + FAITHFUL_HELP)(wrapper)
        wrapper = maps_option("Maps when a STORE argument is a source: " + MAPS_HELP)(wrapper)

        wrapper = k_option("Base eigenfunctions when a STORE argument is a source.", default=k)(wrapper)
        return basis_option(
            "Basis when a STORE argument is a source (folder or manifest) computed in "
            "memory; auto = lb-hat for one tessellation, lb for maps between meshes.",
            choices=choices,
        )(wrapper)

    return decorate if func is None else decorate(func)


def out_option(help: str, *, folder: bool = False, required: bool = False):
    """The ``--out`` path (parameter ``out``): a file (``folder``: a folder) the command writes."""
    return click.option(
        "--out",
        "out",
        required=required,
        default=None,
        type=click.Path(file_okay=not folder, dir_okay=folder, path_type=str),
        help=help,
    )


def difference_options(func):
    """The fields of :class:`~shapediffs.collection.DifferenceOptions` as options, declared once.

    ``--basis``, ``-k``, ``--k-target``, ``--laplacian``, ``--mass``, ``--solver``,
    ``--cache-dir``, ``--kinds`` and ``--faithful/--no-faithful`` (``faithful``: ``FaithfulOptions()`` or
    None), with the dataclass's defaults; the decorated command receives them as one keyword ``options``, a
    ``DifferenceOptions``.
    """
    from ..collection import DifferenceOptions
    from ..eigensolve.solve import METHODS
    from ..matching.faithful import FaithfulOptions

    d = DifferenceOptions()

    @functools.wraps(func)
    def wrapper(*args, basis, k, k_target, laplacian, mass, solver, cache_dir, kinds, faithful, **kw):
        try:
            opts = DifferenceOptions(
                basis=basis,
                k=k,
                k_target=k_target,
                laplacian=laplacian,
                mass=mass,
                solver=solver,
                cache_dir=cache_dir,
                kinds=kinds,
                faithful=FaithfulOptions() if faithful else None,
            )
        except ValueError as exc:
            raise click.UsageError(str(exc)) from None
        return func(*args, options=opts, **kw)

    declared = [
        basis_option(
            "Basis of Section 5: lb-hat = LB on the base, hat on members; lb = LB on all; hat = hat "
            "on all; auto = lb-hat for one tessellation, lb for maps between meshes (p2p, template, fuzzy).",
            default=d.basis,
        ),
        k_option("Laplace-Beltrami eigenfunctions on the base.", default=d.k),
        click.option(
            "--k-target",
            type=click.IntRange(2, 6000),
            default=d.k_target,
            help="Eigenfunctions on members with --basis lb (default 3k).",
        ),
        click.option(
            "--laplacian",
            type=click.Choice(["auto", "cotan", "robust"]),
            default=d.laplacian,
            show_default=True,
            help="Laplacian: cotangent, robust (Sharp-Crane), or auto (robust where cotangent is unsafe).",
        ),
        click.option(
            "--mass",
            type=click.Choice(["voronoi", "barycentric"]),
            default=d.mass,
            show_default=True,
            help="Lumped mass of the cotangent Laplacian.",
        ),
        click.option(
            "--solver",
            type=click.Choice(METHODS),
            default=d.solver,
            show_default=True,
            help="Eigen-solver (shapediffs.eigensolve, docs/eigensolver.md).",
        ),
        click.option(
            "--cache-dir",
            type=click.Path(file_okay=False, path_type=str),
            default=d.cache_dir,
            help="Cache of eigenpairs keyed by mesh content (reused across stores).",
        ),
        click.option(
            "--kinds",
            callback=lambda ctx, param, value: tuple(x.strip() for x in value.split(",") if x.strip()),
            default=",".join(d.kinds),
            show_default=True,
            help="Kinds of shape difference to compute and store, comma-separated: area and conformal always, "
            f"and any of {', '.join(STORED_KINDS[2:])} (docs/synthesis.md; synthesize and the explorer's "
            "synthesis panel need extrinsic).",
        ),
        faithful_option(
            FAITHFUL_HELP + " Not used with --base limit (its differences come from the network's "
            "latent maps, no vertex map)."
        ),
    ]
    for decorate in reversed(declared):
        wrapper = decorate(wrapper)
    return wrapper


def echo_explained(ratios) -> None:
    """The text line of a PCA's explained variance: its first five components, in percent."""
    click.echo("explained variance: " + "  ".join(f"PC{i + 1} {100 * v:.1f}%" for i, v in enumerate(ratios[:5])))


def echo_coords(coords: dict, ci: int = 1, cj: int = 2) -> None:
    """The text table of each shape's PCA coordinates (name -> list) on the components ``ci``, ``cj``
    (1-based; a component the list lacks shows 0)."""
    width = max(len(n) for n in coords)
    click.echo(f"{'shape':<{width}}  {f'PC{ci}':>10}  {f'PC{cj}':>10}")
    for n, c in coords.items():
        x, y = (c[i - 1] if len(c) >= i else 0.0 for i in (ci, cj))
        click.echo(f"{n:<{width}}  {x:10.4g}  {y:10.4g}")


def dominance(pca, names) -> list:
    """The members that dominate a fitted PCA (:meth:`DifferencePCA.dominant_members`), by name, JSON-able."""
    return [
        {
            "name": names[d["index"]],
            "distance_ratio": d["distance_ratio"] if math.isfinite(d["distance_ratio"]) else None,
            "variance_share": d["variance_share"],
        }
        for d in pca.dominant_members()
    ]


def warn(dominant) -> None:
    """Print one warning line on stderr per dominating member (see :func:`dominance`)."""
    for d in dominant:
        ratio = "infinitely" if d["distance_ratio"] is None else f"{d['distance_ratio']:.0f} times"
        click.echo(
            f"Warning: shape {d['name']!r} dominates the PCA ({100 * d['variance_share']:.0f}% of the "
            f"variance; {ratio} farther from the others than they typically are from each other): check "
            "its mesh and map (with maps between different meshes, --basis lb smooths map errors)",
            err=True,
        )


def show_warnings() -> None:
    """Print the library's warnings as ``Warning: message`` lines on stderr (no source lines)."""
    from ..mesh import MeshWarning

    original = warnings.showwarning

    def show(message, category, filename, lineno, file=None, line=None):
        if issubclass(category, MeshWarning):
            click.echo(f"Warning: {message}", err=True)
        else:
            original(message, category, filename, lineno, file, line)

    if getattr(warnings.showwarning, "__module__", None) != __name__:
        warnings.showwarning = show


def view_options(func=None, *, several: str | None = None):
    """``--view`` and ``--up``, shared by the commands that draw meshes.

    ``several``: the default of a command that draws one picture per viewpoint; ``--view`` (alias
    ``--views``, parameter ``views``) then takes ``'ELEV,AZIM;ELEV,AZIM;...'`` (:func:`parse_views`).
    Else ``--view`` (parameter ``view``) is one ``'ELEV,AZIM'`` (:func:`parse_view`).
    """

    def decorate(f):
        f = click.option(
            "--up",
            type=click.Choice(sorted(UP_AXES)),
            default="z",
            show_default=True,
            help="The meshes' up axis, turned upright in the pictures of --out (e.g. y for the horse poses).",
        )(f)
        one = several is None
        return click.option(
            *(("--view",) if one else ("--view", "--views", "views")),
            default="10,-90" if one else several,
            show_default=True,
            help="Viewpoint 'ELEV,AZIM' for --out."
            if one
            else "Viewpoints 'ELEV,AZIM;ELEV,AZIM;...' in degrees for --out, one picture each.",
        )(f)

    return decorate if func is None else decorate(func)


def parse_view(view: str) -> tuple:
    """``'ELEV,AZIM'`` (degrees) -> ``(elev, azim)``."""
    try:
        e, a = (float(x) for x in view.split(","))
    except ValueError:
        raise click.BadParameter("use 'ELEV,AZIM' in degrees", param_hint="--view") from None
    return e, a


def parse_views(views: str, param_hint: str = "--views") -> tuple:
    """``'ELEV,AZIM;ELEV,AZIM;...'`` (degrees) -> tuple of ``(elev, azim)``."""
    try:
        vw = tuple(tuple(float(x) for x in v.split(",")) for v in views.split(";") if v.strip())
    except ValueError:
        vw = ()
    if not vw or any(len(v) != 2 for v in vw):
        raise click.BadParameter("use 'ELEV,AZIM;ELEV,AZIM' in degrees", param_hint=param_hint)
    return vw
