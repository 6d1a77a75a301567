"""Triangle meshes: loading, saving and validation.

The vertex order of a mesh is the point-to-point correspondence in this
project (``vertex i`` of one shape matches ``vertex i`` of another shape with
the same tessellation, and ``.vts`` / map files index vertices by position).
Loading therefore never reorders, merges or drops vertices, with one
exception: STL files store unconnected triangles, so their coincident corners
are merged (see :func:`load_mesh`).

Main entry points
-----------------
:class:`Mesh`
    An immutable, validated triangle mesh with cached geometry.
:func:`load_mesh`, :func:`save_mesh`
    OFF, OBJ, PLY and STL input and output.
:func:`check_mesh`
    Validate plain ``(vertices, faces)`` arrays.

Validation
----------
*Fatal* faults raise :class:`MeshError` (a :class:`ValueError`) whose message
names the file (or ``"<arrays>"`` / the mesh name), the fault, how many
elements are affected, the first one, and what to do about it:

* file missing, unreadable, unparsable or with an unsupported suffix;
* wrong array shapes or dtypes (vertices must be ``(n, 3)`` real numbers,
  faces ``(m, 3)`` integers);
* no vertices or no faces;
* face indices out of range or negative;
* non-finite (NaN / inf) vertex coordinates;
* faces with a repeated vertex index (including polygons that cannot be
  triangulated: fewer than 3 vertices or repeated indices);
* (numerically) zero-area faces, see :data:`ZERO_AREA_RTOL` and
  :data:`NEEDLE_RTOL`;
* unreferenced vertices (they would get zero mass in a Laplacian).

*Non-fatal* conditions produce a :class:`MeshWarning` and are counted in
:class:`MeshReport`; such meshes are still returned (the robust Laplacian
used elsewhere in the package copes with them):

* non-manifold edges (shared by more than two faces);
* non-manifold vertices (incident faces form more than one edge-connected
  fan, e.g. two cones touching at their tips);
* several connected components.

Boundary edges (holes, open surfaces) are counted but not warned about.
"""

from .checks import NEEDLE_RTOL, ZERO_AREA_RTOL, MeshReport, check_mesh, faces_key, row_norms
from .core import Mesh
from .errors import MeshError, MeshWarning
from .io import SUPPORTED_SUFFIXES, load_mesh, save_mesh

__all__ = [
    "MeshError",
    "MeshWarning",
    "MeshReport",
    "Mesh",
    "load_mesh",
    "save_mesh",
    "check_mesh",
    "faces_key",
    "row_norms",
    "SUPPORTED_SUFFIXES",
    "ZERO_AREA_RTOL",
    "NEEDLE_RTOL",
]
