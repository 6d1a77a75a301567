"""``shapediffs explore``, ``analogy`` and ``align``: the applications of Sections 7.2 and 7.3 of the paper.

Each command reads a store written by ``shapediffs compute``
(:mod:`shapediffs.store`) or, for convenience, a source (a folder of meshes or
a manifest, :mod:`shapediffs.sources`) whose differences are then computed in
memory (``--basis``, ``-k``).  Every output names shapes by name.

This module registers the group; each command is a module of its own:
:mod:`.explore` (with the ROI syntax of :mod:`.roi`), :mod:`.analogy` and
:mod:`.align`.
"""

from __future__ import annotations

from .align import align
from .analogy import analogy
from .explore import explore
from .roi import parse_roi

__all__ = ["align", "analogy", "explore", "parse_roi", "register"]


def register(main):
    """Add ``explore``, ``analogy`` and ``align`` to the ``shapediffs`` group."""
    main.add_command(explore, "explore")
    main.add_command(analogy, "analogy")
    main.add_command(align, "align")
