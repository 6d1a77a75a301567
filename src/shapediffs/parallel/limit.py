"""``compute_store(..., base="limit")``: the differences of every shape to its map network's limit shape, stored.

No shape is the base: the collection's map network
(:func:`~shapediffs.matching.network.build_network`, no base star) and its
canonical consistent latent basis ``Y_i: L2(limit) -> L2(S_i)`` give every
member's area and conformal differences to the limit shape, ``(m, m)`` in the
latent basis (:func:`~shapediffs.limit_shape.limit_differences`).  They are
written into the store like any other, so ``pca``, ``variability`` and
``explore`` read them unchanged.

Drawing on a mesh
-----------------
The limit shape has no mesh.  The store's base entry is the **display
member**: the member nearest the limit (smallest ``||V_i - I||_F + ||R_i -
P||_F``, ``P`` the identity off the constant functions; ties by name), with
the latent functions carried onto it by its own ``Y_d``: eigenvectors
``Phi_d Y_d`` ``(n_d, m)``, eigenvalues the limit's spectrum ``lambda_L``.  So
the base basis has the limit's own inner products (area ``I``, conformal
``diag(lambda_L)``), and a function of the latent basis (a PCA component, the
variance function of Section 7.1) is drawn where the display member has it;
on the mesh these functions are ``A``-orthonormal only up to ``V_d`` (near
``I``: the display member is the one nearest the limit).  Every member's
entry holds ``fmap = Y_i`` ``(k, m)`` (the functional map from the limit to
it) and ``T: member -> display member``: the consistent map (nearest latent
embeddings) refined on its own by ZoomOut to ``NetworkOptions.matching.k_final``
functions (:meth:`~shapediffs.matching.network.MapNetwork.refined_map`, as
``--network`` refines the members' maps to the base).

Scores and refusal
------------------
Each member's map ``T`` is scored (:func:`~shapediffs.matching.quality.member_quality`)
after the refinement: the score's scales and thresholds were fitted on
refined maps and pairwise ZoomOut maps, and the nearest-latent map before
it, at the network's ``k_final`` functions, is pointwise noisy (it covers
less, stretches more and reverses more of the area than the map it rounds),
so its score says little about how right the map is
(``benchmarks/bench_map_quality.py limit``, docs/network.md).  A member
whose refined map is still judged bad (score below
:data:`~shapediffs.matching.quality.BAD_SCORE`) is **refused**: the run stops
before writing the base or any member, naming them
(:func:`~shapediffs.collection.network.refuse_bad_maps`).  Its latent map
``Y_i`` is what its differences come from, and a map that the refinement
cannot make good says ``Y_i`` puts its parts in the wrong places.

Resuming
--------
The run writes, as soon as each is known, under ``network/``:

* ``bases/<key>``: every shape's Laplace-Beltrami basis (the network's size);
* ``edges/<key>``: every edge's pairwise map (``C`` at ``k_start``, both point maps);
* ``latent``: the latent basis ``Y`` (shapes in name order), the limit's
  spectrum, the display member, every member's refined map to it (array
  ``map:NAME``) and the quality of every map (the pairwise maps of the edges
  and the members' refined maps, :mod:`shapediffs.matching.quality`);

then the base entry and the member entries.  A killed run re-run with the
same command reads what is there: with ``latent`` valid nothing of the
network is recomputed; without it the bases and matched edges are read and
only the missing edges are matched, then Consistent ZoomOut (one joint
computation over the whole network, seconds against the minutes of matching)
runs again.  Every key hashes the inputs by shape name, so the entries do not
depend on the order of the files.  The network is built in this process (the
workers of :func:`compute_store` do not apply).

Pairwise maps of the edges judged bad are not refused: the network's cycle
weights route around them; their scores are stored.  The members' scores are
stored and shown (``compute``, ``pca``, ``variability``, the explorer).
The faithful refinement (``DifferenceOptions.faithful``) does not apply: the
differences come from the latent maps ``Y_i``, not from a vertex map, so the
run takes it as None (also in the stored parameters).
Extrinsic differences are not computed (the limit shape has no coordinates),
and landmark files are not used (the network matches the meshes alone).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace

import numpy as np

from .edges import NetworkEdges, network_basis_keys

__all__ = ["LIMIT", "limit_store"]

#: The ``base`` that asks for the limit shape.
LIMIT = "limit"
#: What a refused limit run tells the user to do (the network matches the meshes alone: no landmarks).
LIMIT_REMEDY = (
    "leave these members out of the collection, or compute the differences to a base shape (no --base limit) "
    "with landmark files for them"
)


#: What helps a limit run with a mesh too small to be matched (the limit shape's network matches every mesh).
SMALL_REMEDY = (
    "remove it from the collection, or give the maps in a manifest and compute the differences to a base shape "
    "with --basis lb-hat (no --base limit)"
)


@dataclass(frozen=True)
class _LimitPlan:
    """A limit run's inputs resolved: source, options, store location, entry keys and metadata."""

    src: object  # Source
    opts: object  # DifferenceOptions, basis and network resolved
    network: object  # NetworkOptions
    loc: str
    params: dict
    names: list  # the source's order
    keys: dict  # name -> shape group key
    bkeys: dict  # name -> basis entry key
    latent_key: str
    meta: dict


def _plan(source, store, options, fields) -> _LimitPlan:
    from .. import store as st
    from .._version import __version__
    from ..collection import DifferenceOptions, resolve_basis
    from ..matching.network import NetworkOptions
    from ..sources import Source, file_sha256, load_source

    src = source if isinstance(source, Source) else load_source(source, maps="estimate")
    if src.correspondence_kind != "estimate":
        raise ValueError(
            f"{src.path}: base 'limit' is the limit shape of a map network estimated over the collection, but this "
            f"source gives its maps ({src.correspondence_kind}); estimate them (--maps estimate)"
        )
    if len(src.names) < 3:
        raise ValueError(
            f"{src.path}: base 'limit' needs at least 3 shapes for a map network (this source has "
            f"{len(src.names)}); add shapes, or compute the differences to one of them as base"
        )
    opts = DifferenceOptions.of(options, **fields)
    basis = resolve_basis(opts.basis, "estimate")
    if basis != "lb":
        raise ValueError(
            f"base 'limit': the differences are in the latent basis of the map network (Laplace-Beltrami), "
            f"--basis {opts.basis} does not apply; use --basis auto or lb"
        )
    # the differences come from the latent basis, no vertex map to refine: DifferenceOptions.faithful does not apply
    opts = replace(
        opts, basis=basis, faithful=None, network=opts.network if opts.network is not None else NetworkOptions()
    )
    net = opts.network
    params = opts.parameters(estimate=True)
    src.reset()
    hashes = {p: file_sha256(p) for p in src.files}
    names = list(src.names)
    shas = {n: hashes[src.mesh_files[n]] for n in names}  # the network matches meshes only (no landmarks)
    bkeys = network_basis_keys(shas, net.basis_size(), opts)
    # the members' maps in it are the refined ones (a latent entry holding the unrefined maps is stale)
    latent_key = st.entry_key(
        {"role": "limit-latent", "maps": "refined", "shapes": sorted(bkeys.items()), "network": params["network"]}
    )
    keys = {n: st.group_key(n) for n in names}
    meta = dict(
        format=st.FORMAT,
        format_version=st.FORMAT_VERSION,
        package_version=__version__,
        parameters=params,
        base=None,
        limit={"display": None},
        names=names,
        keys=keys,
        correspondence="estimate",
        one_based=src.one_based,
        source=str(src.path),
        inputs={str(p): h for p, h in hashes.items()},
        updated=st.now(),
        status="running",
    )
    return _LimitPlan(src, opts, net, st.normalize_location(store), params, names, keys, bkeys, latent_key, meta)


def _prepare(plan: _LimitPlan, overwrite: bool):
    """Open (or create, or with ``overwrite`` empty) the store; refuse one made differently."""
    from pathlib import Path

    from .. import store as st

    existing = st.read_metadata(plan.loc)
    if existing is None and not st.is_url(plan.loc):
        p = Path(plan.loc)
        if p.exists() and (not p.is_dir() or any(p.iterdir())):
            raise st.StoreError(
                f"{plan.loc}: exists and is not a shapediffs store; choose a new --store path "
                "(--overwrite only replaces shapediffs stores)"
            )
    if existing is not None and overwrite:
        st.open_group(plan.loc, mode="w")
        existing = None
    if existing is not None:
        faults = []
        if existing.get("format_version") != st.FORMAT_VERSION or existing.get("format") != st.FORMAT:
            faults.append(f"store format v{existing.get('format_version')} (this version writes v{st.FORMAT_VERSION})")
        if existing.get("package_version") != plan.meta["package_version"]:
            faults.append(f"written by shapediffs {existing.get('package_version')}")
        if not existing.get("limit"):  # other options change the entries' keys: those entries are recomputed
            faults.append(f"base {existing.get('base')!r}, asked the limit shape")
        if faults:
            raise st.StoreError(
                f"{plan.loc}: this store was made differently ({'; '.join(faults)}); use a new --store, or "
                "--overwrite to discard it"
            )
    root = st.open_group(plan.loc, mode="a")
    root.attrs[st.META] = plan.meta
    return root


def _read(loc, path, key):
    """``(arrays, attrs, record)`` of a valid entry, or ``None``."""
    from .. import store as st

    try:
        return st.read_entry(loc, path, key)
    except st.InvalidEntry:
        return None


def _bases(plan: _LimitPlan, log) -> tuple[list, list]:
    """Every shape's mesh and LB basis (the network's size), read from ``network/bases`` or solved and written."""
    from .. import store as st
    from ..bases import lb_basis
    from ..collection.network import NETWORK_FEWER
    from ..collection.options import too_few_vertices
    from ..operators import laplacian_operators

    k = plan.network.basis_size()
    meshes, bases, solved = [], [], 0
    for n in plan.names:
        path = f"network/bases/{plan.keys[n]}"
        got = _read(plan.loc, path, plan.bkeys[n])
        if got is not None:
            B = st.match_basis_from(got[0], got[1])
        else:
            m = plan.src.mesh(n)
            if k >= m.n_vertices:
                why = too_few_vertices(m, k, "the map network", NETWORK_FEWER, plan.network.matching, SMALL_REMEDY)
                raise ValueError(f"{plan.src.mesh_files[n]}: {why}")
            ops = laplacian_operators(m, laplacian=plan.opts.laplacian, mass=plan.opts.mass)
            B = lb_basis(m, k, operators=ops, solver=plan.opts.solver, cache_dir=plan.opts.cache_dir)
            arrays, attrs = st.base_entry(B, B)
            st.write_entry(plan.loc, path, arrays, attrs, {"key": plan.bkeys[n]})
            solved += 1
        meshes.append(B.mesh)
        bases.append(B)
    log(f"bases: {solved} solved, {len(plan.names) - solved} read from the store ({k} eigenpairs each)")
    return meshes, bases


def _network_latent(plan: _LimitPlan, meshes, bases, log) -> dict:
    """Build the network (edges read or matched), its latent basis, display member and scores; write ``latent``."""
    from .. import store as st
    from ..limit_shape import limit_differences
    from ..matching.network import build_network
    from ..matching.quality import member_quality, network_quality

    names = plan.names
    log(f"map network over {len(names)} shapes (no base): pairwise maps, Consistent ZoomOut")
    edges = NetworkEdges(plan.loc, names, plan.bkeys, plan.network)
    net = build_network(meshes, options=plan.network, bases=bases, log=log, pair_cache=edges)
    log(
        f"map network: {len(net.edges)} edges ({edges.read} read from the store, {edges.matched} matched in "
        f"{net.seconds['pairwise']:.1f} s; {net.seconds['consistent']:.1f} s consistent)"
    )
    d = limit_differences(net).nearest()
    log(f"maps to the display member {names[d]!r}: the consistent maps refined on their own")
    maps = {j: net.refined_map(d, j, plan.network.matching) for j in range(len(names)) if j != d}
    members = {names[j]: q.to_dict() for j, q in member_quality(net, d, maps).items()}
    pairs = {f"{names[j]}->{names[i]}": q.to_dict() for (i, j), q in network_quality(net).items()}
    bad = sorted(p for p, q in pairs.items() if q["bad"])
    log(
        f"pairwise maps of the edges: median score {np.median([q['score'] for q in pairs.values()]):.2f}"
        + (f"; judged bad (the cycle weights route around them): {', '.join(bad[:6])}" if bad else "")
    )
    order = sorted(range(len(names)), key=names.__getitem__)
    attrs = {
        "names": [names[i] for i in order],
        "display": names[d],
        "edges": sorted(sorted([names[i], names[j]]) for i, j in net.edges),
        "member_quality": members,
        "pair_quality": pairs,
        "seconds": {k: round(float(v), 3) for k, v in net.seconds.items()},
    }
    arrays = {"Y": net.latent[order], "eigenvalues": net.latent_eigenvalues}
    arrays.update({f"map:{names[j]}": T for j, T in maps.items()})
    st.write_entry(plan.loc, "network/latent", arrays, attrs, {"key": plan.latent_key})
    return dict(attrs, **arrays)


def _display_basis(bases, Y, eigenvalues, d):
    """The limit's latent basis drawn on member ``d``: eigenvectors ``Phi_d Y_d``, eigenvalues ``lambda_L``."""
    from ..bases import LBBasis

    B = bases[d]
    k = Y.shape[1]
    return LBBasis(B.mesh, B.operators, eigenvalues, B.eigenvectors[:, :k] @ Y[d], info={"limit": "latent basis"})


def _write_members(plan: _LimitPlan, bases, latent, log) -> tuple[list, list, dict]:
    """The base (display) entry and every member entry not valid yet; returns computed, reused, display name."""
    from .. import store as st
    from ..differences import ShapeDifference
    from ..maps import FunctionalMap

    names = plan.names
    at = {n: i for i, n in enumerate(latent["names"])}
    Y = np.stack([latent["Y"][at[n]] for n in names])  # (n, k, m) in the source's order
    lam = np.asarray(latent["eigenvalues"], dtype=np.float64)
    d = names.index(latent["display"])
    k = Y.shape[1]
    D = _display_basis(bases, Y, lam, d)
    bkey = st.entry_key({"role": "limit-display", "latent": plan.latent_key})
    got = _read(plan.loc, "base", bkey)
    if got is None:
        arrays, attrs = st.base_entry(D)
        bsum = st.write_entry(plan.loc, "base", arrays, attrs, {"key": bkey})["checksum"]
    else:
        bsum = got[2]["checksum"]
    inv = np.where(lam > 1e-8 * max(float(np.abs(lam).max()), 1e-300), 1.0 / np.where(lam == 0, 1, lam), 0.0)
    computed, reused = [], []
    for j, n in enumerate(names):
        path, mkey = (
            f"shapes/{plan.keys[n]}",
            st.entry_key({"role": "limit-member", "latent": plan.latent_key, "name": n}),
        )
        try:
            rec = st.read_entry(plan.loc, path, mkey)[2]
            if rec.get("base_checksum") == bsum:
                reused.append(n)
                continue
        except st.InvalidEntry:
            pass
        B = bases[j].truncate(k)
        V = Y[j].T @ Y[j]
        R = inv[:, None] * (Y[j].T @ (B.eigenvalues[:, None] * Y[j]))
        T = np.arange(B.mesh.n_vertices) if j == d else latent[f"map:{n}"]  # S_j -> S_display
        arrays, attrs = st.member_entry(
            n,
            B.mesh,
            ShapeDifference(V, "area", D, target=n),
            ShapeDifference(R, "conformal", D, target=n),
            FunctionalMap(Y[j], D, B),
            T,
            basis="lb",
            estimated=latent["seconds"],
            quality=latent["member_quality"].get(n),
        )
        st.write_entry(plan.loc, path, arrays, attrs, {"key": mkey, "base_key": bkey, "base_checksum": bsum})
        computed.append(n)
    log(f"{len(names)} shapes: {len(reused)} valid in the store, {len(computed)} written; drawn on {names[d]!r}")
    return computed, reused, names[d]


def limit_store(source, store, *, options=None, overwrite=False, log=None, **fields) -> dict:
    """Compute the differences of every shape of ``source`` to its map network's limit shape into ``store``.

    What :func:`~shapediffs.parallel.compute_store` runs for ``base="limit"`` (module docstring).

    Parameters
    ----------
    source : Source or path
        Its maps must be estimated (``load_source(..., maps="estimate")``); at least 3 shapes.
    store : path or URL
    options : DifferenceOptions, optional
        Its ``laplacian``, ``mass``, ``solver``, ``cache_dir``, ``matching`` and ``network``
        (default ``NetworkOptions()``) are used; ``k`` and ``k_target`` do not apply (the latent
        basis has ``NetworkOptions.latent_size(k_final)`` functions).
    overwrite : bool
    log : callable, optional
    **fields
        Fields of ``options`` replaced.

    Returns
    -------
    dict with ``store``, ``names``, ``display``, ``computed``, ``reused``, ``quality`` (member name ->
    score of its refined map to the display member), ``pair_quality`` and ``seconds``.

    Raises
    ------
    ValueError
        A member's refined map is judged bad (module docstring), naming the members; no base or member entry
        is written.
    """
    from .. import store as st
    from ..collection.network import refuse_bad_maps

    log = log or (lambda msg: None)
    t0 = time.perf_counter()
    plan = _plan(source, store, options, fields)
    from .._lock import writer_lock

    with writer_lock(plan.loc, log):
        root = _prepare(plan, overwrite)
        meshes, bases = _bases(plan, log)
        got = _read(plan.loc, "network/latent", plan.latent_key)
        if got is not None:
            log("map network: latent basis read from the store")
            latent = dict(got[1], **got[0])
        else:
            latent = _network_latent(plan, meshes, bases, log)
        refuse_bad_maps(latent["member_quality"], where=plan.loc, remedy=LIMIT_REMEDY)
        computed, reused, display = _write_members(plan, bases, latent, log)
        m = int(latent["Y"].shape[2])
        root.attrs[st.META] = dict(
            plan.meta,
            base=display,
            limit={"display": display, "latent_size": m, "edges": len(latent["edges"])},
            status="complete",
            updated=st.now(),
        )
    return {
        "store": plan.loc,
        "names": plan.names,
        "display": display,
        "computed": computed,
        "reused": reused,
        "quality": {n: latent["member_quality"][n] for n in plan.names if n in latent["member_quality"]},
        "pair_quality": latent["pair_quality"],
        "seconds": round(time.perf_counter() - t0, 3),
    }
