"""A base shape, its members and their maps: differences of a whole collection.

This layer composes meshes, operators, bases, maps and differences into the
per-collection computation; analyses (:mod:`shapediffs.analysis`) take its
in-memory result, so they work the same on a notebook's arrays and on a
stored collection.

The basis (Section 5): ``basis=`` here, ``--basis`` on the command line, one of:

``"lb"``
    Laplace-Beltrami on every shape: ``k`` functions on the base, ``k_target``
    (default ``3 k``) on the others (Option 2).
``"lb-hat"``
    Laplace-Beltrami on the base only, hat basis on the others (Option 3):
    one eigen-solve per collection.
``"hat"``
    Hat basis everywhere (Option 1): exact but ``n x n``; differences are kept
    as operators, not stacked.
``"auto"`` (the default)
    ``"lb-hat"`` for one tessellation (every correspondence the identity:
    ``None``, a folder or manifest with ``correspondence = "identical"``),
    ``"lb"`` otherwise (p2p, template, fuzzy maps, estimated maps): a hat basis
    on the members carries every error of such a map into the difference,
    while a member's own LB basis smooths it (:func:`resolve_basis`).
"""

from __future__ import annotations

from .executor import compute_differences
from .members import (  # noqa: F401  (the names below __all__: used by the store, the sources and the workers)
    Estimate,
    MemberResult,
    base_bases,
    base_basis,
    member_differences,
    member_map,
    member_result,
)
from .options import (  # noqa: F401
    BASIS_CHOICES,
    DEFAULT_KINDS,
    STORED_KINDS,
    DifferenceOptions,
    basis_note,
    check_k_target,
    limit_note,
    mesh_fault,
    mesh_warning_summary,
    resolve_basis,
)

__all__ = [
    "BASIS_CHOICES",
    "DEFAULT_KINDS",
    "STORED_KINDS",
    "DifferenceOptions",
    "base_basis",
    "check_k_target",
    "compute_differences",
    "member_differences",
    "mesh_fault",
    "mesh_warning_summary",
    "basis_note",
    "limit_note",
    "resolve_basis",
]
