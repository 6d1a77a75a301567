"""The mesh layer's error and warning types."""

from __future__ import annotations


class MeshError(ValueError):
    """A mesh (file or arrays) cannot be used.

    The message names the file (or ``"<arrays>"`` / the mesh name), the fault
    and what to do about it.
    """


class MeshWarning(UserWarning):
    """A mesh is usable but unusual (non-manifold or disconnected)."""


def plural(k: int, word: str) -> str:
    if k == 1:
        return f"{k} {word}"
    return f"{k} {word[:-2]}ices" if word.endswith("vertex") else f"{k} {word}s"
