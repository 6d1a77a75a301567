"""The on-disk store of a collection's differences (a Zarr v3 group).

A store holds, per shape, everything computed for it, so that analyses run
from the store alone (the input files may be gone) and a killed run resumes
where it stopped.

Layout
------
::

    STORE/                       root group; attribute "shapediffs" = collection metadata
      base/                      the base shape's basis
        vertices (n, 3), faces (m, 3)
        W_data, W_indices, W_indptr   stiffness W (CSR), A (n,) lumped mass diagonal
        eigenvalues (k,), eigenvectors (n, k)          [basis lb, lb-hat; estimated maps: the
                                                        base's LB basis for matching, k' >= k
                                                        eigenpairs, attribute match_size = k']
      shapes/<key>/              one group per shape (the base included), <key> from the name
        vertices, faces, W_*, A                           the member's operators
        eigenvalues, eigenvectors                         [basis lb: k_target eigenpairs]
        fmap (k_N, k_M)                                   [lb] functional map L2(base) -> L2(shape)
        area (k, k), conformal (k, k)                     [lb, lb-hat] V and R
        extrinsic (k, k), offset-area (k, k),             [lb, lb-hat; the kinds of parameters "kinds"
        offset-conformal (k, k)                            beyond area and conformal] shapediffs.extrinsic,
                                                          shapediffs.offset; entries without them read as before
        area_data/..., conformal_gram_data/...            [hat] V (CSR) and K = F^T W_N F
                                                          (R = W_base^+ K, kept as an operator)
        T (n_shape,)                                      [p2p, template, estimate] T: shape -> base
        P_data/_indices/_indptr                           [fuzzy] the row-stochastic map
        attribute quality                                 [estimate] the map's ground-truth-free
                                                          score (matching.quality.MapQuality.to_dict)
      network/                   [base "limit", or estimate with a network] the map network
        bases/<key>/             [limit] each shape's LB basis at the network's size (as a base entry)
        edges/<key>/             one edge's pairwise maps: C (k_start, k_start), T_ij, T_ji, written as
                                 each edge is matched (shapediffs.parallel.edges: a killed run resumes)
        latent/                  [limit] Y (n, k, m) (shapes in name order), eigenvalues (m,) = lambda_L,
                                 map:NAME (n_NAME,) each member's refined map to the display member;
                                 attributes names, display, edges, member_quality, pair_quality

With base ``"limit"`` (``compute --base limit``) the differences are to the limit shape of the
collection's map network, ``(m, m)`` in its latent basis: ``base/`` is then the *display member*
(the member nearest the limit) with eigenvectors ``Phi_d Y_d`` and eigenvalues ``lambda_L``, each
member's ``fmap`` is ``Y_i`` ``(k, m)`` and its ``T`` (refined) maps it to the display member; the metadata
holds ``limit = {display, latent_size, edges}`` and ``base`` = the display member.  Stores without
``limit`` read as before (no format version change).

These are the *logical* arrays of an entry (what :func:`read_entry`
returns).  On disk an entry group holds them packed into at most two 1-D
Zarr arrays, ``float64`` and ``int32`` (``int64`` when an integer does not
fit), smallest arrays first, in chunks of :data:`CHUNK` values; the
completion record's ``layout`` gives, per logical array, its dtype, shape,
packed array, offset and SHA-256.  Zarr spends milliseconds per array it
creates and per megabyte it writes, so an entry of a dozen separate arrays
took longer to write than to compute at 14K vertices.
Reading only the differences (:meth:`CollectionStore.differences`) touches
the first chunk of an entry.

For a hat target (basis ``lb-hat`` or ``hat``) the functional map is not
stored densely: it is the correspondence written in the base's basis (``F =
P Phi_base``), so the entry keeps it factored (attribute ``fmap =
"factored"``: the correspondence ``T`` / ``P`` here, ``Phi_base`` in the base
entry) and :meth:`CollectionStore.functional_map` rebuilds it exactly; dense
it would be ``n_shape x k`` floats, most of the store.

Collection metadata (root attribute ``shapediffs``): ``format``,
``format_version``, ``package_version``, ``parameters`` (basis, k,
k_target, laplacian, mass, solver, kinds: ``DifferenceOptions.kinds``; a resume
asking for other kinds is refused, a store without ``kinds`` is resumed), ``base``, ``names`` (in order), ``keys``
(name -> group), ``correspondence``, ``source``, ``inputs`` (file path ->
sha256 of its bytes), ``updated``.

Completion records and validity
-------------------------------
Every entry (``base`` and each shape) is written in one go: the group is
recreated empty, its packed arrays are written, and *last* its attribute
``complete`` is set: ``{"key", "layout", "checksum", "arrays",
"format_version"}`` and, for shapes, ``base_key`` and ``base_checksum``
(the base entry they were computed against: a member is valid only with
that very base).  ``key`` hashes the entry's inputs and parameters
(:func:`base_key`, :func:`member_key`); each layout item carries the SHA-256
of its array (name, dtype, shape, bytes) and ``checksum`` is a SHA-256 of the
layout and of the other attributes.  An entry is valid only if the record
exists, its key is the expected one and every array read back matches its
SHA-256; anything else (a run killed mid-entry, a truncated or edited chunk,
changed inputs) is recomputed by ``shapediffs compute`` and never used by
:meth:`CollectionStore.differences`, which verifies what it reads.

Keys
----
* base: sha256 of the base mesh file, basis, ``k`` (LB options),
  laplacian and mass;
* member: the base key, the sha256 of the member's mesh file and of its
  correspondence files (for a p2p chain: every map file and the meshes it
  passes through; for ``estimate``: its and the base's landmark files), the
  correspondence kind and ``one_based``, basis, ``k_target`` (basis
  ``lb``), laplacian and mass, and for ``estimate`` the matching options
  and the basis sizes they need (the base key then includes the base's
  matching size too).

So changing ``k`` or the base file recomputes everything, changing one
member's mesh or map file recomputes that member only.  A store written by
another package version, for another basis or another base is
refused (:class:`StoreError`): use a new ``--store`` or ``--overwrite``.

URLs
----
``STORE`` is a local path or any URL zarr opens through fsspec
(``s3://bucket/coll.zarr``, ``memory://``...; workers of a distributed run
must all reach it).
"""

from __future__ import annotations

from .entries import (  # noqa: F401  (the names below __all__: used by the workers and the faces)
    CHUNK,
    FORMAT,
    FORMAT_VERSION,
    META,
    InvalidEntry,
    StoreError,
    base_key,
    checksum,
    entry_key,
    get_matrix,
    group_key,
    is_url,
    member_key,
    normalize_location,
    now,
    open_group,
    put_matrix,
    read_entry,
    write_entry,
)
from .layout import (  # noqa: F401
    DIFFERENCE_ARRAYS,
    CollectionStore,
    base_entry,
    basis_from,
    differences_from,
    match_basis_from,
    member_entry,
    mesh_from,
    open_store,
    operators_from,
    read_metadata,
)

__all__ = [
    "StoreError",
    "InvalidEntry",
    "CollectionStore",
    "open_store",
    "FORMAT",
    "FORMAT_VERSION",
    "group_key",
    "base_key",
    "member_key",
    "entry_key",
    "checksum",
    "write_entry",
    "read_entry",
]
