"""shapediffs: map-based shape difference operators.

Implements Rustamov, Ovsjanikov, Azencot, Ben-Chen, Chazal and Guibas,
"Map-Based Exploration of Intrinsic Shape Differences and Variability",
SIGGRAPH 2013.  See ``docs/conventions.md`` for map directions and shapes.
"""

__version__ = "0.1.0"
