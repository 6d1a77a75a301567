"""Optional dependencies: imported where a feature needs them, named with the extra that installs them.

=================  ======================  ==========================================================
extra              package                 what needs it
=================  ======================  ==========================================================
``dask``           ``distributed``         ``compute_store(scheduler=...)``, ``shapediffs compute --scheduler``
``exact``          ``igl`` (libigl)        ``geodesics="exact"`` of :mod:`shapediffs.matching.evaluate`
``explorer``       ``fast_simplification`` the explorer's decimated display of meshes over its face limit
=================  ======================  ==========================================================

``pip install "shapediffs[all]"`` installs all of them; the ``test`` extra includes ``all``.
"""

from __future__ import annotations

import importlib

__all__ = ["EXTRAS", "MissingDependency", "require"]

#: import name -> (extra, distribution on PyPI)
EXTRAS = {
    "distributed": ("dask", "dask[distributed]"),
    "igl": ("exact", "libigl"),
    "fast_simplification": ("explorer", "fast-simplification"),
}


class MissingDependency(ImportError):
    """An optional package that a requested feature needs is not installed (the message names the extra)."""


def require(module: str, what: str):
    """The module ``module`` (one of :data:`EXTRAS`), imported; else :class:`MissingDependency`.

    ``what`` names the feature that needs it, for the message: ``"geodesics='exact'"`` gives
    ``geodesics='exact' needs libigl, not installed: pip install "shapediffs[exact]"``.
    """
    extra, dist = EXTRAS[module]
    try:
        return importlib.import_module(module)
    except ImportError:
        raise MissingDependency(f'{what} needs {dist}, not installed: pip install "shapediffs[{extra}]"') from None
