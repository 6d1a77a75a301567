"""``shapediffs serve STORE``: the interactive explorer in the browser.

Reads a store written by ``shapediffs compute`` (read-only, completed
entries only) and serves the single-page app of :mod:`shapediffs.explorer`
on 127.0.0.1 (``--host`` to listen elsewhere, IPv6 ``::1`` included). The
printed URL carries a per-launch token (``?token=...``, as Jupyter's) that
every API request must send; requests naming another ``Host`` than the bound
address or localhost, and cross-origin POSTs, are refused (see
:class:`shapediffs.explorer.server.Access`). ``--demo DIR`` first writes the embedded
demo collection (the 64 two-bump spheres of ``shapediffs demo``) as meshes
and computes its store under DIR (reused when already complete).
"""

from __future__ import annotations

import os
from pathlib import Path

import click

from ._common import second_option, time_option

__all__ = ["demo_store", "register", "serve"]

_ERRORS = (ValueError, RuntimeError, OSError, KeyError)


def demo_store(folder, *, k: int = 40, subdivisions: int = 4, workers: int | None = None, quiet: bool = False) -> str:
    """Write the demo's sphere collection to ``folder/meshes`` and compute ``folder/store`` from it.

    Returns
    -------
    The store's location.
    """
    from ..datasets import sphere_bumps
    from ..mesh import save_mesh
    from ..parallel import compute_store

    folder = Path(folder)
    meshes = folder / "meshes"
    meshes.mkdir(parents=True, exist_ok=True)
    for m in sphere_bumps(8, subdivisions=subdivisions).meshes:
        p = meshes / f"{m.name}.off"
        if not p.exists():
            save_mesh(m, p)
    store = os.fspath(folder / "store")
    log = (lambda m: None) if quiet else (lambda m: click.echo(m, err=True))
    compute_store(
        os.fspath(meshes),
        store,
        basis="lb-hat",
        k=k,
        kinds=("area", "conformal", "extrinsic"),  # the explorer's synthesis panel needs the extrinsic kind
        workers=workers,
        progress=not quiet,
        log=log,
    )
    return store


@click.command()
@click.argument("store", type=str, required=False)
@click.option(
    "--host",
    default="127.0.0.1",
    show_default=True,
    help="Address to listen on; anything but loopback exposes the explorer to the network.",
)
@click.option("--port", type=click.IntRange(0, 65535), default=8080, show_default=True, help="Port (0: any free port).")
@click.option("--open", "open_browser", is_flag=True, help="Open the page in the default browser.")
@second_option("A second store, for analogies and alignment.")
@time_option("ROI diffusion time (default ln(10)/lambda_max of the base's LB basis, as in `explore`).")
@click.option(
    "--demo",
    "demo_dir",
    type=click.Path(file_okay=False, path_type=str),
    default=None,
    help="Serve the embedded demo collection: write its meshes and store under this folder first.",
)
@click.option(
    "--base-faces",
    type=click.IntRange(100),
    default=60000,
    show_default=True,
    help="Faces above which the base is decimated for display (numbers use the full mesh).",
)
@click.option(
    "--member-faces",
    type=click.IntRange(100),
    default=6000,
    show_default=True,
    help="Faces above which the members' small views are decimated.",
)
@click.option("--verbose", is_flag=True, help="Log every request.")
def serve(store, host, port, open_browser, second, t, demo_dir, base_faces, member_faces, verbose):
    """Explore STORE interactively in the browser: paint a region, sort, magnify, shape space.

    \b
    shapediffs serve build/horse.zarr            then open the printed http://127.0.0.1:8080/?token=...
    shapediffs serve --demo build/demo           the embedded 64 spheres, no input files
    On a remote machine: ssh -L 8080:127.0.0.1:8080 HOST, then open the printed URL locally.
    """
    from ..explorer.server import LOOPBACK, ExplorerApp, make_server
    from ..explorer.state import Explorer

    if (store is None) == (demo_dir is None):
        raise click.UsageError("give a STORE or --demo DIR (not both)")
    try:
        if demo_dir is not None:
            store = demo_store(demo_dir)
        app = ExplorerApp(Explorer(store, t=t, second=second), base_faces=base_faces, member_faces=member_faces)
        srv = make_server(app, host, port, verbose=verbose)
    except _ERRORS as exc:
        msg = str(exc.args[0]) if isinstance(exc, KeyError) and exc.args else str(exc)
        if isinstance(exc, OSError) and exc.errno in (98, 48):
            msg = f"port {port} on {host} is in use: pick another with --port (or --port 0)"
        raise click.ClickException(msg) from None
    ex = app.ex
    url = srv.url
    if host not in LOOPBACK:
        click.echo(
            f"warning: listening on {host}: anyone who reaches this port and has the URL's token can browse "
            "the collection (use the default 127.0.0.1 and an SSH tunnel instead)",
            err=True,
        )
    click.echo(
        f"{ex.store.location}: {len(ex.names)} shapes, base {ex.base!r}"
        + (f"; {len(ex.skipped)} left out: {_left_out(ex.skipped, ex.store.refused)}" if ex.skipped else "")
    )
    click.echo(f"serving the explorer on {url}  (Ctrl-C stops)", err=False)
    if open_browser:
        import webbrowser

        webbrowser.open(url)
    try:
        srv.serve_forever()
    except KeyboardInterrupt:
        pass
    finally:
        srv.server_close()


def _left_out(skipped: dict, refused: dict) -> str:
    """``a (not completed), b (refused by compute: its estimated map judged bad, score 0.05)``, five at most."""
    from ..matching.quality import score_text

    parts = [
        f"{n} (refused by compute: its estimated map judged bad, score {score_text(refused[n]['score'])})"
        if n in refused
        else f"{n} (not completed)"
        for n in list(skipped)[:5]
    ]
    return ", ".join(parts) + (" ..." if len(skipped) > 5 else "")


def register(main):
    """Add ``serve`` to the ``shapediffs`` group."""
    main.add_command(serve, "serve")
