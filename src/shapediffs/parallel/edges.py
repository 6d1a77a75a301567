"""A map network's pairwise edge maps kept in a store, so that a killed run does not match them again.

Both store runs that build a map network, ``compute_store(..., base="limit")``
(:mod:`.limit`) and ``compute_store`` with ``DifferenceOptions.network`` (the members' maps to the
base through the network, :mod:`.compute`), hand :class:`NetworkEdges` to
:func:`~shapediffs.matching.network.build_network` as its ``pair_cache``: every edge matched is
written at once under ``network/edges/<key>`` (one entry, completion record last, as every entry of
:mod:`shapediffs.store`), and a rerun reads the valid ones instead of matching them.

An edge's key hashes what its pairwise maps depend on: the two shapes' basis keys
(:func:`network_basis_keys`: the mesh file's SHA-256, the network's basis size, Laplacian, mass and
eigensolver) and the network options the edge is matched with. Changed meshes or options give other
keys: those edges are matched again, never read. The keys use the shapes' names, not their positions,
so the entries do not depend on the order of the files.
"""

from __future__ import annotations

import json
from dataclasses import asdict

__all__ = ["NetworkEdges", "network_basis_keys"]


def network_basis_keys(shas: dict, k: int, options) -> dict:
    """Name -> the key of the shape's Laplace-Beltrami basis in a map network.

    Parameters
    ----------
    shas : dict
        Name -> SHA-256 of the shape's mesh file.
    k : int
        Eigenpairs of each basis (:meth:`~shapediffs.matching.network.NetworkOptions.basis_size`).
    options : DifferenceOptions
        Its ``laplacian``, ``mass`` and ``solver`` (what the basis is solved with).
    """
    from ..store import FORMAT_VERSION, entry_key

    params = {"k": int(k), "laplacian": options.laplacian, "mass": options.mass, "solver": options.solver}
    return {
        n: entry_key({"role": "network-basis", "format_version": FORMAT_VERSION, "mesh": sha, **params})
        for n, sha in shas.items()
    }


class NetworkEdges:
    """The ``pair_cache`` of :func:`~shapediffs.matching.network.build_network` in a store's ``network/edges``.

    Parameters
    ----------
    location : str
        The store (normalized location).
    names : list of str
        The network's shapes in the order of its meshes (``get(i, j)`` is about ``names[i]``, ``names[j]``).
    basis_keys : dict
        Name -> :func:`network_basis_keys`.
    network : NetworkOptions
        The options the edges are matched with.

    Attributes
    ----------
    read, matched : int
        Edges read from the store and edges written after being matched, so far.
    """

    def __init__(self, location: str, names: list, basis_keys: dict, network):
        self.location, self.names, self.basis_keys = location, list(names), basis_keys
        self.options = json.loads(json.dumps(asdict(network), sort_keys=True, default=str))
        self.read = self.matched = 0

    def _where(self, i: int, j: int) -> tuple[str, str]:
        from .. import store as st

        a, b = self.names[i], self.names[j]
        key = st.entry_key(
            {"role": "network-edge", "from": self.basis_keys[a], "to": self.basis_keys[b], "network": self.options}
        )
        return f"network/edges/{st.group_key(f'{a}~{b}')}", key

    def get(self, i: int, j: int):
        """``(C_ij, T_ij, T_ji)`` of the edge matched from ``i`` to ``j`` when its entry is valid, else ``None``."""
        from .. import store as st

        try:
            arrays = st.read_entry(self.location, *self._where(i, j))[0]
        except st.InvalidEntry:
            return None
        self.read += 1
        return arrays["C"], arrays["T_ij"], arrays["T_ji"]

    def put(self, i: int, j: int, C, T_ij, T_ji) -> None:
        """Write the edge matched from ``i`` to ``j`` (``C_ij`` ``(k_start, k_start)``, ``T_ij: S_j -> S_i``,
        ``T_ji: S_i -> S_j``)."""
        from .. import store as st

        path, key = self._where(i, j)
        attrs = {"from": self.names[i], "to": self.names[j]}
        st.write_entry(self.location, path, {"C": C, "T_ij": T_ij, "T_ji": T_ji}, attrs, {"key": key})
        self.matched += 1
