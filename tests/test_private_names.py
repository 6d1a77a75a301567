"""No module of the library reaches into another module's private names (issue 11).

Read from the source (``ast``): an import ``from .x import _name``, or an attribute
``m._name`` of a name ``m`` bound by an import in that module (a module or an object of
another module), is a reach into another module's privates.  Private *modules*
(``shapediffs._checks``, ``_atomic``, ...) are the package's own plumbing and hold public
names: importing them is allowed, their underscore names are not.
"""

from __future__ import annotations

import ast
from pathlib import Path

import numpy as np
import pytest
import scipy.sparse as sp

import shapediffs
from shapediffs.datasets import sphere_bumps

SRC = Path(shapediffs.__file__).parent
#: attributes of the standard library that are public despite their underscore
STDLIB = {("os", "_exit"), ("sys", "_getframe")}


def _private(name: str) -> bool:
    return name.startswith("_") and not name.startswith("__")


def _reaches(text: str, label: str) -> list[str]:
    tree = ast.parse(text, filename=label)
    imported = set()
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            for a in node.names:
                imported.add(a.asname or a.name)
                if _private(a.name) and not (node.module is None and node.level):  # `from . import _checks`
                    out.append(f"{label}:{node.lineno}: from {node.module} import {a.name}")
        elif isinstance(node, ast.Import):
            for a in node.names:
                imported.add((a.asname or a.name).split(".")[0])
    for node in ast.walk(tree):
        if isinstance(node, ast.Attribute) and _private(node.attr) and isinstance(node.value, ast.Name):
            who = node.value.id
            if who in imported and (who, node.attr) not in STDLIB:
                out.append(f"{label}:{node.lineno}: {who}.{node.attr}")
    return out


def test_no_module_reaches_into_private_names():
    found = [r for p in sorted(SRC.rglob("*.py")) for r in _reaches(p.read_text(), str(p.relative_to(SRC)))]
    assert not found, "private names used across modules:\n" + "\n".join(found)


def test_the_scan_sees_a_reach():
    text = "from . import _checks, store as st\nfrom .collection import _hidden\n\nst._open('x')\nself._ok = 1\n"
    assert _reaches(text, "probe.py") == ["probe.py:2: from collection import _hidden", "probe.py:4: st._open"]


def test_one_helper_turns_differences_into_matrices():
    """``as_matrix`` is defined once (shapediffs.differences) and used by the analyses."""
    from shapediffs.analysis import analogies, matrices
    from shapediffs.bases import hat_basis, lb_basis
    from shapediffs.differences import as_matrix, shape_differences
    from shapediffs.maps import FunctionalMap

    assert analogies.as_matrix is as_matrix and matrices.as_matrix is as_matrix
    defs = [p for p in SRC.rglob("*.py") if "def as_matrix(" in p.read_text()]
    assert [p.name for p in defs] == ["differences.py"]
    coll = sphere_bumps(2, subdivisions=1)
    M, N = coll.meshes[0], coll.meshes[1]
    V, R = shape_differences(FunctionalMap.from_p2p(np.arange(N.n_vertices), lb_basis(M, 6), hat_basis(N)))
    np.testing.assert_array_equal(as_matrix(V), V.dense)
    np.testing.assert_array_equal(as_matrix(sp.csr_matrix(V.dense)), V.dense)
    np.testing.assert_array_equal(matrices.as_stack([V, R]), np.stack([V.dense, R.dense]))
    with pytest.raises(ValueError, match="D must be a square"):
        as_matrix(np.ones((2, 3)))
    with pytest.raises(TypeError, match="V_AB"):
        as_matrix("x", "V_AB")
