"""Plumbing shared by the ``shapediffs`` subcommands.

Errors become one-line messages (:func:`cli_errors`), ``--json`` prints one
JSON document on stdout (:func:`json_option`, :func:`echo_json`), and the
options that travel together are declared once: :func:`source_options`
(``--basis``, ``-k``: how a source given where a store is expected is computed
in memory) and :func:`view_options` (``--view``, ``--up``).
"""

from __future__ import annotations

import contextlib
import functools
import json
import math
import warnings

import click

from ..plots import UP_AXES

__all__ = [
    "ERRORS",
    "cli_errors",
    "echo_json",
    "fail",
    "json_option",
    "maps_option",
    "parse_view",
    "parse_views",
    "source_options",
    "view_options",
]

#: the ``--basis`` choices (:data:`shapediffs.collection.BASIS_OPTIONS`), ``auto`` first
BASIS_CHOICES = ("auto", "lb", "lb-hat", "hat")

#: exceptions that the library raises for bad input; shown as one-line messages
ERRORS = (ValueError, RuntimeError, OSError, KeyError, IndexError, OverflowError)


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


def kind_option(help: str = "Which shape differences to analyse."):
    """The ``--kind area|conformal|extrinsic`` choice (parameter ``kind``), default ``area``."""
    return click.option(
        "--kind", type=click.Choice(["area", "conformal", "extrinsic"]), default="area", show_default=True, help=help
    )


def json_option(help: str = "Print the result as JSON (shapes by name)."):
    """The ``--json`` flag (parameter ``as_json``)."""
    return click.option("--json", "as_json", is_flag=True, help=help)


MAPS_HELP = (
    "'given': the correspondences the folder (identical) or manifest names; 'estimate': each member's "
    "map to the base estimated by matching (as `shapediffs match`), with the manifest's landmarks if any."
)


def maps_option(help: str = MAPS_HELP):
    """The ``--maps given|estimate`` choice (parameter ``maps``; :data:`shapediffs.sources.MAPS`)."""
    return click.option(
        "--maps", "maps", type=click.Choice(["given", "estimate"]), default="given", show_default=True, help=help
    )


def source_options(func=None, *, k: int = 64, choices=BASIS_CHOICES):
    """``--basis``, ``-k`` and ``--maps`` for a STORE argument that is a source computed in memory.

    The decorated command receives them as one keyword ``source``, a dict of
    the keywords of :func:`shapediffs.opening.open_collection`.
    """

    def decorate(f):
        @functools.wraps(f)
        def wrapper(*args, option, k, maps, **kw):
            return f(*args, source={"option": option, "k": k, "maps": maps, "progress": True}, **kw)

        wrapper = maps_option("Maps when a STORE argument is a source: " + MAPS_HELP)(wrapper)

        wrapper = click.option(
            "-k",
            "k",
            type=click.IntRange(2, 2000),
            default=k,
            show_default=True,
            help="Base eigenfunctions when a STORE argument is a source.",
        )(wrapper)
        return click.option(
            "--basis",
            "option",
            type=click.Choice(list(choices)),
            default="auto",
            show_default=True,
            help="Basis option when a STORE argument is a source (folder or manifest) computed in "
            "memory; auto = lb-hat for one tessellation, lb for maps between meshes.",
        )(wrapper)

    return decorate if func is None else decorate(func)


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


@contextlib.contextmanager
def busy(what: str):
    """Say on stderr that a long in-memory step runs, with its elapsed time (ticking on a terminal)."""
    import sys
    import threading
    import time

    t0 = time.perf_counter()
    tty = sys.stderr.isatty()
    stop = threading.Event()

    def tick():
        while not stop.wait(0.5):
            click.echo(f"\r{what}: {time.perf_counter() - t0:.0f} s", err=True, nl=False)

    thread = threading.Thread(target=tick, daemon=True) if tty else None
    if thread is None:
        click.echo(f"{what} ...", err=True)
    else:
        thread.start()
    try:
        yield
    finally:
        stop.set()
        if thread is not None:
            thread.join()
        click.echo(f"{chr(13) if tty else ''}{what}: done in {time.perf_counter() - t0:.1f} s", err=True)


def view_options(func):
    """``--view`` and ``--up``, shared by the commands that draw meshes."""
    func = click.option(
        "--up",
        type=click.Choice(sorted(UP_AXES)),
        default="z",
        show_default=True,
        help="The meshes' up axis for --out.",
    )(func)
    return click.option("--view", default="10,-90", show_default=True, help="Viewpoint 'ELEV,AZIM' for --out.")(func)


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
