"""Shared test helpers.

Real data sets live in ``../shared/data/<folder>`` relative to the repository
root (see ``../shared/data/README.md``). Tests that need one call
:func:`shared_data` (or use the fixture of the same name), which skips the
test with a message naming the folder when it is missing.

Run by pytest-xdist (``-n 2 --dist loadgroup``, the README's command):

* every test file is one xdist group, run whole on one worker, so that a module fixture
  (a collection computed once for the file's tests) is computed once; tests marked
  ``spread`` (long, sharing nothing: one per document in test_docs_shell.py) are each
  their own unit and go to whichever worker is free, which evens out the two workers' ends;
* each worker process pins its BLAS / OpenMP thread pools, and through the environment the
  commands and worker pools its tests start, to ``cpu_count // N`` threads (one each for
  ``-n 2`` on two cores): N workers with a thread per core each would run N times more
  threads than cores.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

if os.environ.get("PYTEST_XDIST_WORKER_COUNT"):
    from shapediffs.parallel import limit_blas_threads

    limit_blas_threads(max(1, (os.cpu_count() or 1) // int(os.environ["PYTEST_XDIST_WORKER_COUNT"])))


@pytest.hookimpl(tryfirst=True)
def pytest_collection_modifyitems(config, items):
    """Each test's xdist group is its file (see the module docstring), unless it is marked ``spread``."""
    if not config.pluginmanager.hasplugin("xdist"):
        return
    for item in items:
        if item.get_closest_marker("spread") is None and item.get_closest_marker("xdist_group") is None:
            item.add_marker(pytest.mark.xdist_group(item.path.name))


REPO_ROOT = Path(__file__).resolve().parent.parent
SHARED_DATA = REPO_ROOT.parent / "shared" / "data"


def shared_data(folder: str) -> Path:
    """Path of ``../shared/data/<folder>``; skips the calling test if missing.

    Parameters
    ----------
    folder : str
        Folder name inside ``../shared/data`` (e.g. ``"FAUST_r5k_BCICP"``).

    Returns
    -------
    pathlib.Path
    """
    path = SHARED_DATA / folder
    if not path.is_dir():
        pytest.skip(f"needs ../shared/data/{folder} (not found)")
    return path


@pytest.fixture(name="shared_data")
def shared_data_fixture():
    """Fixture giving the :func:`shared_data` helper: ``shared_data("FAUST_r5k_BCICP")``."""
    return shared_data


def store_contents(store) -> dict:
    """Every logical array of every complete entry of a store, by path (to compare stores)."""
    import zarr

    from shapediffs.store import read_entry

    root = zarr.open_group(str(store), mode="r")
    out = {}

    def walk(g, prefix):
        if "complete" in g.attrs:
            arrays, _, _ = read_entry(str(store), prefix.rstrip("/"))
            for name, a in arrays.items():
                out[f"{prefix}{name}"] = a
        for name, sub in g.groups():
            walk(sub, f"{prefix}{name}/")

    walk(root, "")
    return out


def completed_shapes(store) -> set:
    """Names of the shapes whose completion record is on disk, read without zarr (while a run writes)."""
    import json

    done = set()
    for meta in (Path(store) / "shapes").glob("*/zarr.json"):
        try:
            if "complete" in json.loads(meta.read_text()).get("attributes", {}):
                done.add(meta.parent.name)
        except (OSError, ValueError):
            pass
    return done


@pytest.fixture(scope="session")
def eig_cache(tmp_path_factory):
    """One eigenpair cache directory for the whole run (compute runs reuse its bases), shared by the
    xdist workers: the directory above each worker's own temporary root is the run's. Entries are
    keyed by the mesh's content, the operators and k, and written atomically, so two workers that
    solve the same mesh at once write the same file and a reader never sees half of one."""
    root = tmp_path_factory.getbasetemp()
    path = (root.parent if os.environ.get("PYTEST_XDIST_WORKER") else root) / "eigcache"
    path.mkdir(exist_ok=True)
    return path


def sphere_files(folder: Path, n: int = 2, subdivisions: int = 2) -> list:
    """``n * n`` two-bump spheres (:func:`shapediffs.datasets.sphere_bumps`) written as OFF files into
    ``folder`` (created); their paths."""
    from shapediffs import save_mesh
    from shapediffs.datasets import sphere_bumps

    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for m in sphere_bumps(n, subdivisions=subdivisions).meshes:
        paths.append(folder / f"{m.name}.off")
        save_mesh(m, paths[-1])
    return paths
