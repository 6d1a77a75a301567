"""Functional-map estimation: pyfmaps oracle (energy, gradient, optimum), solvers, known maps, bad input."""

import numpy as np
import pytest
from conftest import shared_data

from shapediffs.bases import lb_basis
from shapediffs.matching import FitOptions, fit_fmap, fmap_energy, wks
from shapediffs.matching.energy import orientation_operators
from shapediffs.matching.fit import initial_fmap
from shapediffs.mesh import Mesh, load_mesh

K_DESCR = 128  # eigenpairs pyfmaps uses for descriptors (its k_descr default)


@pytest.fixture(scope="module")
def faust():
    """Two FAUST poses (different people and tessellations), their bases and pyfmaps' README descriptors."""
    folder = shared_data("FAUST_r5k_BCICP")
    M = load_mesh(folder / "tr_reg_000.off")
    N = load_mesh(folder / "tr_reg_011.off")
    bM, bN = lb_basis(M, K_DESCR), lb_basis(N, K_DESCR)
    dM, dN = wks(bM, 100)[:, ::2], wks(bN, 100)[:, ::2]
    return bM, bN, dM, dN


def _trimesh(basis):
    """A pyfmaps TriMesh carrying exactly our operators and eigenpairs."""
    from pyFM.mesh import TriMesh

    t = TriMesh(np.array(basis.mesh.vertices), np.array(basis.mesh.faces))
    t.mass = basis.operators.mass.tocsc()
    t.stiffness = basis.operators.stiffness.tocsc()
    t.eigenvalues = basis.eigenvalues.copy()
    t.eigenvectors = basis.eigenvectors.copy()
    return t


def _pyfm_model(faust):
    pytest.importorskip("pyFM")
    from pyFM.functional import FunctionalMapping

    bM, bN, dM, dN = faust
    model = FunctionalMapping(_trimesh(bM), _trimesh(bN))  # mesh1 = source M, mesh2 = target N
    model.descr1, model.descr2 = dM.copy(), dN.copy()
    return model


def _pyfm_energy_args(model, k1, k2, w, *, resolvent=True, reversing=False):
    """The arguments pyfmaps' fit passes to ``energy_and_grad_std`` (built by its own functions)."""
    from pyFM.optimize.weights import canonical_taus, resolvent_mask

    model._set_k((k1, k2))
    w = np.asarray(w, float) / np.sum(w)
    a = model.mesh1.project(model.descr1, k=k1)
    b = model.mesh2.project(model.descr2, k=k2)
    dop = model._compute_descr_op() if w[2] > 0 else []
    oop = model._compute_orientation_op(reversing=reversing) if w[3] > 0 else []
    ev1, ev2 = model.mesh1.eigenvalues[:k1], model.mesh2.eigenvalues[:k2]
    mask = resolvent_mask(ev1, ev2) if resolvent else np.square(ev1[None, :] - ev2[:, None])
    taus = canonical_taus(a, b, dop, oop, mask)
    return (w[0] / taus[0], w[1] / taus[1], w[2] / taus[2], w[3] / taus[3], a, b, dop, oop, mask)


CASES = [
    # (k_source, k_target, weights, laplacian, orientation)
    (30, 30, (1, 0.1, 1, 1), "resolvent", "preserving"),  # pyfmaps' README fit
    (12, 20, (1, 0.1, 1, 1), "resolvent", "preserving"),  # rectangular: (k_N, k_M) = (20, 12)
    (16, 12, (1, 1e-3, 0.5, 0), "plain", "preserving"),
    (12, 12, (0.3, 0.2, 0, 2), "resolvent", "reversing"),
]


@pytest.mark.slow
@pytest.mark.parametrize("k_m,k_n,w,laplacian,orientation", CASES)
def test_energy_and_gradient_match_pyfmaps(faust, k_m, k_n, w, laplacian, orientation):
    model = _pyfm_model(faust)  # skips without pyfmaps
    from pyFM.optimize import energy_and_grad_std

    args = _pyfm_energy_args(
        model, k_m, k_n, w, resolvent=laplacian == "resolvent", reversing=orientation == "reversing"
    )
    opts = FitOptions(
        k_source=k_m,
        k_target=k_n,
        w_descr=w[0],
        w_lap=w[1],
        w_dcomm=w[2],
        w_orient=w[3],
        laplacian=laplacian,
        orientation=orientation,
    )
    energy = fmap_energy(*faust, opts)
    assert energy.shape == (k_n, k_m)
    rng = np.random.default_rng(0)
    for C in (initial_fmap(faust[0], faust[1], opts), rng.standard_normal((k_n, k_m))):
        e_ref, g_ref = energy_and_grad_std(C.ravel(), *args)
        e, g = energy.value_and_gradient(C)
        assert e == pytest.approx(e_ref, rel=1e-11)
        assert g_ref.reshape(k_n, k_m)[:, 0] == pytest.approx(0.0)  # pyfmaps freezes the constant column
        assert np.allclose(g[:, 1:], g_ref.reshape(k_n, k_m)[:, 1:], rtol=1e-10, atol=1e-12 * np.abs(g).max())


@pytest.mark.slow
def test_lbfgs_reproduces_pyfmaps_fit(faust):
    """Same energy, start and tolerances: the same L-BFGS iterates, hence the same map to round-off."""
    model = _pyfm_model(faust)
    model.fit(K=(12, 16), w_descr=1, w_lap=0.1, w_dcomm=1, w_orient=1)  # FM_12: (k2, k1) = (16, 12)
    opts = FitOptions(k_source=12, k_target=16, solver="lbfgs")
    C = fit_fmap(*faust, opts)
    assert C.shape == model.FM_12.shape == (16, 12)
    assert np.abs(C - model.FM_12).max() < 1e-8 * np.abs(C).max()


@pytest.mark.slow
def test_direct_solve_is_pyfmaps_optimum(faust):
    """The exact minimiser: pyfmaps' L-BFGS run to a tight tolerance converges to it, from above."""
    model = _pyfm_model(faust)
    model.fit(K=12, w_descr=1, w_lap=0.1, w_dcomm=1, w_orient=1, factr=10, pgtol=1e-12)
    opts = FitOptions(k_source=12, k_target=12, solver="direct")
    C = fit_fmap(*faust, opts)
    energy = fmap_energy(*faust, opts)
    e, e_ref = energy.value(C), energy.value(model.FM_12)
    assert e <= e_ref * (1 + 1e-12)
    assert e_ref - e < 1e-7 * e_ref
    assert np.abs(C - model.FM_12).max() < 1e-3 * np.abs(C).max()
    g = energy.gradient(C)
    assert np.abs(g[:, 1:]).max() < 1e-10 * np.abs(energy.gradient(initial_fmap(faust[0], faust[1], opts))).max()


@pytest.mark.slow
@pytest.mark.parametrize("w", [(1, 0.1, 0, 0), (1, 1e-3, 0, 0), (1, 0.1, 1, 1), (0.5, 0.1, 1, 0)])
def test_solvers_agree(faust, w):
    """rows, direct and L-BFGS minimise one energy: the direct minimiser is never beaten and L-BFGS approaches it."""
    base = {"k_source": 12, "k_target": 15, "w_descr": w[0], "w_lap": w[1], "w_dcomm": w[2], "w_orient": w[3]}
    energy = fmap_energy(*faust, FitOptions(**base))
    direct = fit_fmap(*faust, FitOptions(solver="direct", **base))
    lbfgs = fit_fmap(*faust, FitOptions(solver="lbfgs", factr=10, pgtol=1e-10, **base))
    cg = fit_fmap(*faust, FitOptions(solver="cg", **base))
    e_direct, e_lbfgs, e_cg = energy.value(direct), energy.value(lbfgs), energy.value(cg)
    assert e_direct <= e_lbfgs * (1 + 1e-12)
    assert e_lbfgs - e_direct < 1e-6 * e_direct
    assert abs(e_cg - e_direct) < 1e-12 * e_direct
    assert np.abs(cg - direct).max() < 1e-6 * np.abs(direct).max()
    assert np.array_equal(cg[:, 0], direct[:, 0])
    if w[2] == w[3] == 0:
        rows = fit_fmap(*faust, FitOptions(solver="rows", **base))
        assert np.allclose(rows, direct, rtol=1e-8, atol=1e-10)
        auto = fit_fmap(*faust, FitOptions(**base))
        assert np.array_equal(auto, rows)
    else:
        with pytest.raises(ValueError, match="couple the rows"):
            fit_fmap(*faust, FitOptions(solver="rows", **base))


@pytest.mark.slow
def test_cg_is_the_default_beyond_the_direct_size(faust):
    """k_N k_M > 1600: auto runs matrix-free CG to the minimiser (the gradient on the free entries vanishes)."""
    opts = FitOptions(k_source=45, k_target=40)
    C = fit_fmap(*faust, opts)
    assert C.shape == (40, 45)
    energy = fmap_energy(*faust, opts)
    x0 = initial_fmap(faust[0], faust[1], opts)
    assert np.array_equal(C[:, 0], x0[:, 0])
    g0 = np.linalg.norm(energy.gradient(x0)[:, 1:])
    assert np.linalg.norm(energy.gradient(C)[:, 1:]) < 1e-9 * g0


def test_hessian_is_the_kronecker_formula_bit_for_bit():
    """``FmapEnergy.hessian`` (non-square map, both operator terms) equals, entry for entry, the sum of
    Kronecker products it writes out: ``I (x) mu_d a a^T`` plus ``mu_l mask`` on the diagonal plus, per term,
    ``mu (I (x) X X^T + Y^T Y (x) I - Y (x) X - Y^T (x) X^T)`` summed over the stack."""
    from shapediffs.matching.energy import FmapEnergy

    rng = np.random.default_rng(5)
    k_m, k_n, d = 7, 9, 4
    a, b, mask = rng.normal(size=(k_m, 6)), rng.normal(size=(k_n, 6)), rng.random((k_n, k_m))
    ops = [(rng.normal(size=(d, k_m, k_m)), rng.normal(size=(d, k_n, k_n))) for _ in range(2)]
    mu = (0.3, 0.2, 0.7, 1.3)
    H, _ = FmapEnergy(a, b, mask, mu, dcomm=ops[0], orient=ops[1]).hessian()
    ref = np.kron(np.eye(k_n), mu[0] * (a @ a.T))
    ref[np.diag_indices_from(ref)] += mu[1] * mask.ravel()
    for m, (x, y) in zip(mu[2:], ops, strict=True):
        xx = np.einsum("sab,scb->ac", x, x)
        yy = np.einsum("sba,sbc->ac", y, y)
        kron = (y.reshape(d, k_n * k_n).T @ x.reshape(d, k_m * k_m)).reshape(k_n, k_n, k_m, k_m)
        kron = kron.transpose(0, 2, 1, 3).reshape(k_n * k_m, k_n * k_m)
        assert np.allclose(kron, sum(np.kron(y[s], x[s]) for s in range(d)))  # sum_s Y_s (x) X_s
        ref += m * (np.kron(np.eye(k_n), xx) + np.kron(yy, np.eye(k_m)) - kron - kron.T)
    assert np.array_equal(H, ref)


@pytest.mark.slow
def test_hessian_is_the_energy(faust):
    opts = FitOptions(k_source=12, k_target=15)
    energy = fmap_energy(*faust, opts)
    H, r = energy.hessian()
    rng = np.random.default_rng(1)
    C0, C1 = rng.standard_normal((2, 15, 12))
    # E is quadratic: E(x) = x^T H x / 2 - r^T x + E(0)
    for C in (C0, C1):
        x = C.ravel()
        assert energy.value(C) == pytest.approx(0.5 * x @ H @ x - r @ x + energy.value(np.zeros_like(C)), rel=1e-10)
        assert np.allclose(energy.gradient(C).ravel(), H @ x - r, rtol=1e-9, atol=1e-12 * np.abs(r).max())
    assert np.allclose(H, H.T, atol=1e-12 * np.abs(H).max())
    assert np.allclose(energy.hessian_product(C1).ravel(), H @ C1.ravel(), rtol=1e-10, atol=1e-12 * np.abs(H).max())
    blocks = energy.row_blocks()
    for i in range(15):
        assert np.allclose(blocks[i], H[i * 12 : (i + 1) * 12, i * 12 : (i + 1) * 12], rtol=1e-10, atol=1e-14)
    # central finite difference of the value along a direction
    eps = 1e-6
    fd = (energy.value(C0 + eps * C1) - energy.value(C0 - eps * C1)) / (2 * eps)
    assert fd == pytest.approx(np.sum(energy.gradient(C0) * C1), rel=1e-6)


def _permuted_copy(mesh, seed=0):
    perm = np.random.default_rng(seed).permutation(mesh.n_vertices)
    inv = np.argsort(perm)
    return Mesh(mesh.vertices[perm], inv[mesh.faces], name="permuted"), perm


@pytest.mark.slow
def test_fit_recovers_a_permutation():
    """A mesh against its vertex-permuted copy: the fitted map is the true one, C_true = Phi_N^+ Pi Phi_M."""
    M = load_mesh(shared_data("FAUST_r5k_BCICP") / "tr_reg_000.off")
    N, perm = _permuted_copy(M)  # T: N -> M is perm
    bM, bN = lb_basis(M, 60), lb_basis(N, 60)
    dM = wks(bM, 60)
    dN = dM[perm]  # the true descriptors of N
    options = (
        FitOptions(),  # every term: the true map makes each one vanish
        FitOptions(k_source=20, k_target=20, w_orient=0, laplacian="plain"),
        FitOptions(k_source=30, k_target=20, w_dcomm=0, w_orient=0),  # rows: k_N < k_M keeps it exact
    )
    for opts in options:
        C = fit_fmap(bM, bN, dM, dN, opts)
        k_m, k_n = opts.k_source, opts.k_target
        C_true = bN.project(bM.eigenvectors[perm, :k_m])[:k_n]
        assert np.abs(np.abs(np.diag(C_true)[: min(k_m, k_n)]) - 1).max() < 1e-6  # signs only
        assert np.abs(C - C_true).max() < 1e-5


@pytest.mark.slow
def test_orientation_term_separates_a_mirror_image(faust):
    """The mirror image of M (x -> -x, faces flipped to keep outward normals) is matched by reversing maps only."""
    bM = faust[0]
    M = bM.mesh
    mirror = Mesh(M.vertices * np.array([-1.0, 1.0, 1.0]), M.faces[:, ::-1], name="mirror")
    bR = lb_basis(mirror, 30)
    d = wks(bM.truncate(30), 30)
    k = 30
    G = orientation_operators(bM.eigenvectors[:, :k], M, d)
    H = orientation_operators(bR.eigenvectors[:, :k], mirror, d)
    # the identity vertex map is orientation-reversing here: its operators are negated
    C = bR.project(bM.eigenvectors[:, :k])
    resid_pres = np.linalg.norm(C @ G - np.matmul(H, C))
    resid_rev = np.linalg.norm(C @ G + np.matmul(H, C))
    assert resid_rev < 1e-6 * resid_pres


def test_operator_blocks_do_not_change_the_operators(monkeypatch):
    """Large meshes build the operators in blocks (vertices, descriptors): the same numbers as in one piece."""
    from shapediffs.datasets import sphere_bumps
    from shapediffs.matching import energy as energy_module

    mesh = sphere_bumps(2, subdivisions=3).meshes[1]
    phi = np.linalg.qr(np.random.default_rng(2).standard_normal((mesh.n_vertices, 12)))[0]
    d = np.random.default_rng(3).random((mesh.n_vertices, 7))
    a = np.full(mesh.n_vertices, 0.5)
    whole = (energy_module.orientation_operators(phi, mesh, d), energy_module.multiplication_operators(phi, a, d))
    monkeypatch.setattr(energy_module, "_CHUNK_BYTES", 8 * mesh.n_vertices * 12 * 2)  # 2 descriptors per block
    blocks = (energy_module.orientation_operators(phi, mesh, d), energy_module.multiplication_operators(phi, a, d))
    for x, y in zip(whole, blocks, strict=False):
        assert np.allclose(x, y, rtol=1e-13, atol=1e-15 * np.abs(x).max())
    # the multiplication operators are Phi^T A diag(f) Phi
    assert np.allclose(whole[1][4], phi.T @ (a[:, None] * d[:, 4:5] * phi), rtol=1e-12)


@pytest.mark.slow
def test_fit_does_not_depend_on_arbitrary_choices(faust):
    """Descriptor column order and a common factor on the weights change nothing."""
    bM, bN, dM, dN = faust
    opts = FitOptions(k_source=16, k_target=18)
    C = fit_fmap(bM, bN, dM, dN, opts)
    order = np.random.default_rng(5).permutation(dM.shape[1])
    assert np.allclose(fit_fmap(bM, bN, dM[:, order], dN[:, order], opts), C, rtol=1e-9, atol=1e-12)
    scaled = FitOptions(k_source=16, k_target=18, w_descr=10, w_lap=1, w_dcomm=10, w_orient=10)
    assert np.allclose(fit_fmap(bM, bN, dM, dN, scaled), C, rtol=1e-9, atol=1e-12)


@pytest.mark.slow
def test_initial_map_constant_column(faust):
    bM, bN = faust[0], faust[1]
    x0 = initial_fmap(bM, bN, FitOptions(k_source=10, k_target=12, optinit="identity"))
    ratio = np.sqrt(bN.operators.mass.sum() / bM.operators.mass.sum())
    assert x0.shape == (12, 10)
    assert x0[0, 0] == pytest.approx(ratio) and np.all(x0[1:, 0] == 0)
    assert np.array_equal(x0[:, 1:], np.eye(12, 10)[:, 1:])
    # the constant function of M goes to the constant function of N
    one_m = bM.project(np.ones(bM.n_vertices))[:10]
    assert np.allclose(bN.truncate(12).reconstruct(x0 @ one_m), 1.0, atol=1e-8)


@pytest.mark.parametrize(
    "kwargs,match",
    [
        ({"k_source": 1}, "k_source"),
        ({"k_target": 2.5}, "k_target"),
        ({"w_descr": -1}, "weights"),
        ({"w_descr": 0, "w_lap": 0, "w_dcomm": 0, "w_orient": 0}, "positive"),
        ({"w_lap": float("nan")}, "weights"),
        ({"laplacian": "cotan"}, "laplacian"),
        ({"orientation": "left"}, "orientation"),
        ({"solver": "newton"}, "solver"),
        ({"optinit": "random"}, "optinit"),
        ({"resolvent_gamma": 0}, "gamma"),
        ({"pgtol": 0}, "pgtol"),
    ],
)
def test_fit_options_errors(kwargs, match):
    with pytest.raises(ValueError, match=match):
        FitOptions(**kwargs)


@pytest.mark.slow
def test_fit_input_errors(faust):
    bM, bN, dM, dN = faust
    with pytest.raises(ValueError, match="k_source=200 exceeds the source basis size 128"):
        fit_fmap(bM, bN, dM, dN, FitOptions(k_source=200))
    with pytest.raises(ValueError, match="target descriptors must be"):
        fit_fmap(bM, bN, dM, dN[:-1])
    with pytest.raises(ValueError, match="same number of columns"):
        fit_fmap(bM, bN, dM, dN[:, :-1])
    bad = dM.copy()
    bad[3, 2] = np.nan
    with pytest.raises(ValueError, match="source descriptors contain NaN"):
        fit_fmap(bM, bN, bad, dN)
    with pytest.raises(TypeError, match="LBBasis"):
        fit_fmap(dM, bN, dM, dN)
