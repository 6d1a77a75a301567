"""``shapediffs manifest`` and ``export``: files in and out.

``manifest`` writes a collection manifest (:mod:`shapediffs.manifest`) from a
folder and a map-file pattern; ``export`` writes a store's differences and
per-vertex functions for other tools (:mod:`shapediffs.export`).
"""

from __future__ import annotations

import os

import click

from ._common import cli_errors, echo_json, json_option

__all__ = ["manifest", "register"]


@click.command()
@click.argument("folder", type=click.Path(file_okay=False, path_type=str))
@click.option("--out", required=True, type=click.Path(dir_okay=False, path_type=str),
              help="Manifest to write (.toml, .yaml or .yml); its paths are relative to it.")
@click.option("--shapes", default="*", show_default=True, help="Glob pattern of the mesh files inside FOLDER.")
@click.option("--map", "map_pattern", default=None,
              help="Per-shape correspondence file, relative to FOLDER, with {name} (the file stem), "
                   "e.g. 'corres/{name}.vts'.")
@click.option("--pairs", default=None,
              help="Point-to-point maps between shapes, relative to FOLDER, with {from} and {to} (a shape name "
                   "or the number in it), e.g. 'maps/{from}_to_{to}'.")
@click.option("--correspondence", type=click.Choice(["identical", "p2p", "template", "fuzzy"]), default=None,
              help="Default: template for .vts maps, fuzzy for .npz, p2p for other maps, identical without maps.")
@click.option("--one-based/--zero-based", default=None, help="Index files count from 1 (default: .vts files do).")
@click.option("--base", default=None, help="Name of the base shape (default: the first).")
@json_option("Print the manifest as JSON.")
def manifest(folder, out, shapes, map_pattern, pairs, correspondence, one_based, base, as_json):
    """Write a collection manifest for the meshes of FOLDER (and check that it reads back).

    \b
    shapediffs manifest ../shared/data/TOSCA_humans_r5k_BCICP --shapes 'michael*.off' \\
        --map 'corres/{name}.vts' --out build/michael.toml
    shapediffs manifest ../shared/data/camel_gallop_pyfm --pairs 'maps/{from}_to_{to}' --out build/camel.toml
    """
    from ..manifest import make_manifest, write_manifest
    from ..sources import load_source

    with cli_errors():
        m = make_manifest(folder, out, shapes=shapes, map=map_pattern, pairs=pairs, correspondence=correspondence,
                          one_based=one_based, base=base)
        write_manifest(out, m)
        src = load_source(out)
    if as_json:
        echo_json(m)
        return
    click.echo(f"wrote {os.fspath(out)}: {len(src.names)} shapes, correspondence {src.kind}"
               f"{' (1-based)' if src.one_based else ''}, base {src.base!r}")


def register(main):
    """Add ``manifest`` to the ``shapediffs`` group."""
    main.add_command(manifest, "manifest")
