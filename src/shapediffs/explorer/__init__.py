"""The interactive explorer (``shapediffs serve STORE``): a face over a store and the analyses.

:mod:`.state` holds the logic (regions, rankings, magnify, interpolate, shape
space, exports) as plain Python; :mod:`.display` the decimated copies drawn in
the browser; :mod:`.server` the HTTP binding and the single-page app.
"""

from .state import Explorer, RequestError, Weights, completed_differences

__all__ = ["Explorer", "RequestError", "Weights", "completed_differences"]
