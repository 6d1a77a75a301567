"""How a collection's differences are computed (:class:`DifferenceOptions`, the basis and its resolution) and
mesh-warning summaries.

The bases (``basis=``) are described in :mod:`shapediffs.collection`.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path

from ..difference_sets import STORED_KINDS
from ..matching.faithful import FaithfulOptions
from ..matching.pipeline import MatchOptions

BASIS_CHOICES = ("auto", "lb", "lb-hat", "hat")
#: The kinds computed unless asked otherwise: the paper's two.
DEFAULT_KINDS = ("area", "conformal")


def _check_kinds(kinds) -> tuple:
    """``kinds`` as a tuple in :data:`STORED_KINDS` order; ValueError naming what is wrong."""
    if isinstance(kinds, str) or not all(isinstance(x, str) for x in kinds):
        raise TypeError(f"kinds must be a sequence of kind names such as {DEFAULT_KINDS}, got {kinds!r}")
    unknown = [x for x in kinds if x not in STORED_KINDS]
    if unknown:
        raise ValueError(f"unknown kind(s) {', '.join(map(repr, unknown))} in kinds: use {', '.join(STORED_KINDS)}")
    missing = [x for x in DEFAULT_KINDS if x not in kinds]
    if missing:
        raise ValueError(
            f"kinds must include {' and '.join(DEFAULT_KINDS)} (every analysis uses them); {', '.join(missing)} "
            f"missing from {', '.join(kinds)}"
        )
    return tuple(x for x in STORED_KINDS if x in kinds)


def _check_basis(basis: str) -> str:
    if basis not in BASIS_CHOICES:
        raise ValueError(f"unknown basis {basis!r}: use one of {', '.join(BASIS_CHOICES)}")
    return basis


def check_k_target(k: int, k_target: int) -> None:
    """Basis ``lb``: refuse member bases smaller than the base's (rank-deficient differences)."""
    if int(k_target) < int(k):
        raise ValueError(
            f"k_target={k_target} is smaller than k={k}: with basis 'lb' every member needs at least as many "
            "eigenfunctions as the base, else its functional map has rank < k and the differences are "
            "rank-deficient; use k_target >= k (default 3 k; --k-target on the command line)"
        )


def resolve_basis(basis: str, correspondence: str) -> str:
    """The basis used for a collection: ``"auto"`` becomes ``"lb-hat"`` or ``"lb"``.

    Parameters
    ----------
    basis : {"auto", "lb", "lb-hat", "hat"}
    correspondence : str
        The collection's correspondence kind: ``"identical"`` (one
        tessellation) or any map kind (``"p2p"``, ``"template"``, ``"fuzzy"``, ...).
    """
    _check_basis(basis)
    if basis != "auto":
        return basis
    return "lb-hat" if correspondence == "identical" else "lb"


def limit_note(display: str) -> str:
    """One line saying that a collection's differences are to the limit shape, drawn on ``display``."""
    return f"base: the limit shape of the map network (latent basis), drawn on {display!r}, the member nearest it"


def basis_note(basis: str, correspondence: str) -> str:
    """One line saying which basis a collection uses and how it relates to ``auto``."""
    auto = resolve_basis("auto", correspondence)
    why = "one tessellation" if correspondence == "identical" else f"{correspondence} maps between meshes"
    if basis == auto:
        return f"basis {basis} (auto: {why})"
    return f"basis {basis} (given; auto would use {auto} for {why})"


@dataclass(frozen=True)
class DifferenceOptions:
    """How a collection's differences are computed: one object from the entry
    points (:func:`compute_differences`, :func:`shapediffs.parallel.compute_store`,
    the CLI) to every member task, local or remote.

    Attributes
    ----------
    basis : {"auto", "lb", "lb-hat", "hat"}
        Basis of Section 5 (see the module docstring); ``"auto"`` is
        resolved per collection by :func:`resolve_basis`.
    k : int
        Eigenfunctions on the base (LB options).
    k_target : int, optional
        Eigenfunctions on the members for basis ``"lb"`` (default ``3 k``,
        capped at a member's vertex count minus one).
    laplacian : str
        The ``laplacian`` of :func:`~shapediffs.operators.laplacian_operators`
        (``"auto"``, ``"cotan"``, ``"robust"``).
    mass : {"voronoi", "barycentric"}
    solver : str
        The eigen-solver (``solver`` of :func:`shapediffs.eigensolve.eigs_laplacian`).
    cache_dir : str, optional
        Eigenpair cache of :func:`~shapediffs.bases.lb_basis` (kept absolute,
        so that workers in other directories find it).
    matching : MatchOptions
        Options of :func:`shapediffs.matching.match` for the members whose map
        is estimated pair by pair (:class:`Estimate`, no :attr:`network`), without
        their last refinement: ``matching.faithful`` must be None (:attr:`faithful` sets it,
        :meth:`member_matching`). With :attr:`network` the edges are matched with
        ``NetworkOptions.matching`` and this must be left at its default.
    faithful : FaithfulOptions or None
        The last refinement of every estimated map the differences are computed from
        (default ``FaithfulOptions()``, :func:`~shapediffs.matching.faithful.faithful_refine`:
        proper-map and bijectivity iterations, then a vertex-to-point map ``(n_member, n_base)``,
        docs/faithful.md): the pairwise members' ``match`` runs with ``MatchOptions.faithful`` set to
        it, and the network's refined maps go through it (the network's edges never do). None: the
        spectral maps (ZoomOut / Discrete Optimization, biased toward area preservation).
    network : NetworkOptions, optional
        Estimate the members' maps through a map network over the whole
        collection (:func:`shapediffs.matching.network.build_network`, its edges
        matched with ``NetworkOptions.matching``) instead of one match per
        member, and score every map (:mod:`shapediffs.matching.quality`);
        None: one pairwise match per member. ``NetworkOptions.matching.faithful`` must be None.
    kinds : tuple of str
        The kinds of shape difference computed (and stored), from :data:`STORED_KINDS`; always
        ``"area"`` and ``"conformal"``, the others (``"extrinsic"``, ``"offset-area"``,
        ``"offset-conformal"``: :mod:`shapediffs.extrinsic`, :mod:`shapediffs.offset`) on request, since
        each costs an ``O(n k^2)`` product per member and ``k^2`` floats per entry.  Kept in
        :data:`STORED_KINDS` order.
    """

    basis: str = "auto"
    k: int = 64
    k_target: int | None = None
    laplacian: str = "auto"
    mass: str = "voronoi"
    solver: str = "auto"
    cache_dir: str | None = None
    matching: MatchOptions = field(default_factory=MatchOptions)
    faithful: FaithfulOptions | None = field(default_factory=FaithfulOptions)
    network: object = None
    kinds: tuple = DEFAULT_KINDS

    def __post_init__(self):
        _check_basis(self.basis)
        object.__setattr__(self, "kinds", _check_kinds(self.kinds))
        if self.basis == "hat" and len(self.kinds) > len(DEFAULT_KINDS):
            raise ValueError(
                f"kinds {', '.join(self.kinds[2:])} need a Laplace-Beltrami basis on the base: use basis auto, "
                "lb or lb-hat, or only area and conformal"
            )
        if int(self.k) <= 0:
            raise ValueError(f"k must be positive, got {self.k}")
        object.__setattr__(self, "k", int(self.k))
        if self.k_target is not None:
            if int(self.k_target) <= 0:
                raise ValueError(f"k_target must be positive, got {self.k_target}")
            object.__setattr__(self, "k_target", int(self.k_target))
        if self.cache_dir is not None:
            object.__setattr__(self, "cache_dir", str(Path(self.cache_dir).absolute()))
        _check_matching(self.matching, self.faithful, self.network)

    @property
    def extra_kinds(self) -> tuple:
        """The kinds of :attr:`kinds` beyond area and conformal (each a ``DifferenceSet`` list and a stored array)."""
        return tuple(k for k in self.kinds if k not in DEFAULT_KINDS)

    @classmethod
    def of(cls, options: DifferenceOptions | None = None, **fields) -> DifferenceOptions:
        """``options`` (default: the defaults) with ``fields`` replaced; unknown names raise ``TypeError``."""
        base = cls() if options is None else options
        if not isinstance(base, cls):
            raise TypeError(f"options must be a {cls.__name__}, got {type(base).__name__}")
        return replace(base, **fields) if fields else base

    def member_matching(self) -> MatchOptions:
        """The options of :func:`shapediffs.matching.match` for a member matched pair by pair:
        :attr:`matching` with its last refinement ``faithful`` set to :attr:`faithful`."""
        return replace(self.matching, faithful=self.faithful)

    def network_basis_size(self) -> int:
        """Eigenpairs of every shape's basis in the map network (:attr:`network`, which must be set): the
        network's own (:meth:`~shapediffs.matching.network.NetworkOptions.basis_size`) and the size
        :attr:`faithful` grows the members' maps to."""
        return max(self.network.basis_size(), 0 if self.faithful is None else self.faithful.k)

    def member_k(self, base_size: int, n_vertices: int) -> int:
        """Eigenfunctions on a member of ``n_vertices`` vertices for basis ``"lb"``:
        ``k_target`` (default three times the base basis size), below ``n_vertices``."""
        kt = self.k_target if self.k_target is not None else 3 * base_size
        check_k_target(base_size, kt)
        if n_vertices - 1 < base_size:
            raise ValueError(
                f"a member has {n_vertices} vertices: at most {n_vertices - 1} eigenfunctions, fewer than "
                f"the base's k={base_size}, so its differences would be rank-deficient; use a smaller k "
                "or basis lb-hat"
            )
        return min(kt, n_vertices - 1)

    def parameters(self, *, estimate: bool = False) -> dict:
        """The options that define the results, as JSON (store metadata and keys); with
        ``estimate``, also the matching options (``matching``) and the LB sizes
        they need (``match_k``: source, target)."""
        p = dict(
            basis=self.basis,
            k=None if self.basis == "hat" else self.k,
            k_target=None if self.basis != "lb" else (self.k_target if self.k_target is not None else 3 * self.k),
            laplacian=self.laplacian,
            mass=self.mass,
            solver=self.solver,
            kinds=list(self.kinds),
        )
        if estimate:
            import json
            from dataclasses import asdict

            def as_json(obj):
                return None if obj is None else json.loads(json.dumps(asdict(obj), sort_keys=True, default=str))

            p["matching"] = as_json(self.matching)
            p["faithful"] = as_json(self.faithful)
            p["match_k"] = [int(x) for x in self.member_matching().basis_sizes()]
            if self.network is not None:
                p["network"] = as_json(self.network)
        return p


def _check_matching(matching, faithful, network) -> None:
    """TypeError / ValueError naming the field when the matching fields of :class:`DifferenceOptions` clash."""
    from ..matching.network import NetworkOptions

    if not isinstance(matching, MatchOptions):
        raise TypeError(f"DifferenceOptions.matching must be a MatchOptions, got {type(matching).__name__}")
    if faithful is not None and not isinstance(faithful, FaithfulOptions):
        raise TypeError(f"DifferenceOptions.faithful must be a FaithfulOptions or None, got {faithful!r}")
    if matching.faithful is not None:
        raise ValueError(
            "DifferenceOptions.matching.faithful is set: the last refinement of the members' maps is "
            "DifferenceOptions.faithful (default FaithfulOptions(); None for the spectral maps); give it there "
            "and leave MatchOptions.faithful None"
        )
    if network is None:
        return
    if not isinstance(network, NetworkOptions):
        raise TypeError(f"DifferenceOptions.network must be a NetworkOptions, got {type(network).__name__}")
    if network.matching.faithful is not None:
        raise ValueError(
            "DifferenceOptions.network.matching.faithful is set: the network's edges are matched without the "
            "faithful refinement (their maps only start Consistent ZoomOut); the members' maps take "
            "DifferenceOptions.faithful"
        )
    if matching != MatchOptions():
        raise ValueError(
            "DifferenceOptions.matching is not the default but a map network is asked (network=): the network's "
            "edges are matched with NetworkOptions.matching; give the matching options there"
        )


#: What helps a mesh too small to be matched when its map to the base may be given instead.
GIVE_OR_REMOVE = (
    "give its map to the base (a manifest with a p2p correspondence, `shapediffs manifest`) with --basis lb-hat "
    "(it has too few eigenfunctions for lb), or remove it from the collection"
)


def too_few_vertices(mesh, k: int, what: str, fewer: str, matching=None, remedy: str = GIVE_OR_REMOVE) -> str:
    """The one-line error for ``mesh`` with fewer vertices than the ``k`` eigenfunctions ``what`` needs, ending
    with what helps: a mesh with no more vertices than the functional map the matching fits
    (``matching.fit``, :class:`~shapediffs.matching.MatchOptions`; default its defaults) cannot be matched by
    spectral methods with any options (``remedy`` says what to do instead); a larger one can be matched with
    fewer eigenfunctions (``fewer`` says which options)."""
    o = MatchOptions() if matching is None else matching
    fit = max(o.fit.k_source, o.fit.k_target)
    head = f"mesh {mesh.name!r} has {mesh.n_vertices} vertices, too few for the {k} eigenfunctions {what} needs"
    if mesh.n_vertices > fit:
        return f"{head}; {fewer}"
    return (
        f"{head}: a mesh this small cannot be matched by spectral methods (the fitted functional map alone has "
        f"{fit} functions); {remedy}"
    )


def mesh_fault(message: str) -> str:
    """The fault named by a :class:`~shapediffs.mesh.MeshWarning` message, without its file and advice."""
    head, sep, rest = message.partition(": ")
    text = rest if sep else head
    return text.split(". ", 1)[0].rstrip(".")


def mesh_warning_summary(
    faults: dict, n_shapes: int, laplacian: str = "auto", *, where: str = "", first: int = 3
) -> str:
    """One line summarising the mesh warnings of a collection: counts, the first few names, what was done.

    Parameters
    ----------
    faults : dict
        Shape name -> fault (:func:`mesh_fault`), for the shapes that warned, in collection order.
    n_shapes : int
        Shapes in the collection.
    laplacian : str
        The ``laplacian`` option used: the line says what it did about non-manifold meshes.
    where : str
        The collection (e.g. its path), put first.
    """

    def names(group):
        return ", ".join(group[:first]) + (f" and {len(group) - first} more" if len(group) > first else "")

    nonmanifold = [n for n, f in faults.items() if "non-manifold" in f]
    split = [n for n, f in faults.items() if "component" in f]
    other = [n for n in faults if n not in nonmanifold and n not in split]
    parts = []
    if nonmanifold:
        did = {
            "auto": "--laplacian auto used the robust Laplacian on them",
            "robust": "the robust Laplacian handles them",
        }.get(laplacian, f"their --laplacian {laplacian} operators may be unreliable (use --laplacian auto)")
        parts.append(
            f"{len(nonmanifold)} of {n_shapes} meshes are non-manifold ({names(nonmanifold)}; e.g. "
            f"{nonmanifold[0]}: {faults[nonmanifold[0]]}): {did}"
        )
    if split:
        parts.append(
            f"{len(split)} of {n_shapes} meshes have several connected components ({names(split)}): "
            "each has one zero eigenvalue per component"
        )
    if other:
        parts.append(f"{len(other)} of {n_shapes} meshes warn ({names(other)}; e.g. {other[0]}: {faults[other[0]]})")
    return (f"{where}: " if where else "") + "; ".join(parts)
