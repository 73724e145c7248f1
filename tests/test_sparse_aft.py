"""Sparse AFT operators and the folded sample grid (issue 13 item 3).

A sparse product sums the same nonzero terms in the same order as the dense one (only exact
zero terms are skipped), so on the plain grid every residual and Jacobian value must be
identical, not close. The folded grid (even Q) sums in another order: its products and the
functions built on it agree with the plain ones to round-off (1e-14 and 1e-13 of the scale).
"""
import casadi as ca
import numpy as np
import pytest

import gearhbm
from gearhbm import fourier
from gearhbm.model.params import ModelParams
from gearhbm.numerics.aft_grid import FoldedGrid, PlainGrid, fold_levels, sample_grid
from gearhbm.numerics.hb_functions import constant_matrix, triplet_matrix
from gearhbm.numerics.hbm import HarmonicBalance


@pytest.mark.parametrize("R", [1, 2, 3, 5, 8, 15])
def test_product_operator_triplets_are_the_dense_operator(R):
    T = fourier.product_operator(R)
    nc = 2 * R + 1
    rows, cols, vals, shape = fourier.product_operator_triplets(R)
    assert shape == T.shape and np.all(vals != 0)
    S = np.zeros(shape)
    S[rows, cols] = vals
    assert np.array_equal(S, T)
    assert np.array_equal(np.asarray(triplet_matrix(rows, cols, vals, shape)), T)
    # column-major numbering: row b*nc + a holds entry (a, b) of A diag(w) E
    TF = np.asarray(triplet_matrix(*fourier.product_operator_triplets(R, order="F")))
    w = np.random.default_rng(R).standard_normal(4 * R + 1)
    assert np.array_equal((TF @ w).reshape(nc, nc, order="F"), (T @ w).reshape(nc, nc))
    assert len(vals) < 0.2 * T.size or R < 3


def test_triplet_matrix_takes_any_triplet_order():
    M = np.array([[0.0, 2.0, 0.0], [1.0, 0.0, 3.0]])
    rows, cols = np.nonzero(M)            # row-major, not the compressed-column order
    assert np.array_equal(np.asarray(triplet_matrix(rows, cols, M[rows, cols], M.shape)), M)
    perm = [2, 0, 1]
    assert np.array_equal(np.asarray(triplet_matrix(rows[perm], cols[perm], M[rows, cols][perm], M.shape)), M)
    with pytest.raises(ValueError):
        triplet_matrix([0, 0], [1, 1], [1.0, 2.0], (2, 2))
    D = fourier.derivative_matrix(4)
    for sparse in (True, False):
        assert np.array_equal(np.asarray(constant_matrix(D, sparse)), D)
    assert constant_matrix(D).nnz() == 8 and constant_matrix(D, False).nnz() == D.size


def _shaft_params():
    W3 = [[2.0, -0.5, 0.3], [-0.5, 1.5, -0.2], [0.3, -0.2, 1.0]]
    C3 = [[0.1, 0.0, 0.01], [0.0, 0.08, 0.0], [0.01, 0.0, 0.05]]
    return ModelParams(stiffness=W3, damping=C3, force=[0.02, 0.06, 0.03], backlash=[1, 1, 0],
                       mesh_stiffness=[[[0.2, 0]], [[0.2, 0]], [[0, 0]]], mesh_ratios=[1, "3/2", 1],
                       mesh_phases=[0, 0.4, 0], elements=["mesh", "mesh", "shaft"])


def _cases():
    pair = ModelParams(stiffness=[[1.0]], damping=[[0.1]], force=[0.1], backlash=[1.0],
                       mesh_stiffness=[[[0.2, 0.0]]])
    paper = gearhbm.load_parameter_set("al-shyyab-kahraman-2005")
    ratio = paper.replace(mesh_ratio="3/2", force_harmonics=[[[0.01, 0.02]], [[0.0, 0.03]]])
    return {
        "single pair R=15": lambda: HarmonicBalance(gearhbm.GearTrainModel(pair), 15, 256),
        "two meshes": lambda: HarmonicBalance(gearhbm.GearTrainModel(paper), 3, 128),
        "resolved": lambda: HarmonicBalance(gearhbm.GearTrainModel(paper), 3, 64, aft="resolved"),
        "ratio, smooth": lambda: HarmonicBalance(gearhbm.GearTrainModel(ratio, smoothing=1e-2), 6, 64),
        "period two": lambda: HarmonicBalance(gearhbm.GearTrainModel(paper), 4, 64, period_multiple=2),
        "shaft": lambda: HarmonicBalance(gearhbm.GearTrainModel(_shaft_params()), 4, 64),
        "shaft, resolved": lambda: HarmonicBalance(gearhbm.GearTrainModel(_shaft_params()), 4, 64,
                                                   aft="resolved"),
        # folded twice (fold_levels 2): (2R+1) Q >= 2048
        "resolved, two folds": lambda: HarmonicBalance(gearhbm.GearTrainModel(paper), 5, 256, aft="resolved"),
        "shaft, resolved, two folds": lambda: HarmonicBalance(gearhbm.GearTrainModel(_shaft_params()), 4, 512,
                                                              aft="resolved"),
    }


def _outputs(f, name, args):
    out = getattr(f, name)(*args)
    return out if isinstance(out, tuple) else (out,)


@pytest.mark.parametrize("case", list(_cases()))
def test_hb_functions_bit_identical_to_dense_operators(case):
    """On the plain grid the sparse operators give the dense operators' doubles."""
    hb = _cases()[case]()
    new, old = hb.build_functions(fold=False), hb.build_functions(sparse_operators=False)
    rng = np.random.default_rng(3)
    P = np.asarray(hb.model.P(0.83), dtype=float).ravel()
    dP = rng.standard_normal(P.size)
    for _ in range(3):
        x = hb.initial_guess(P) + 0.5 * rng.standard_normal(hb.n)     # crosses the clearances
        for name, args in [("residual", (x, P)), ("jacobian_lambda", (x, P)), ("jacobian", (x, P, dP))]:
            a, b = getattr(new, name)(*args), getattr(old, name)(*args)
            for u, v in zip(a if isinstance(a, tuple) else (a,), b if isinstance(b, tuple) else (b,)):
                assert u.sparsity() == v.sparsity(), name
                assert np.array_equal(np.asarray(u), np.asarray(v)), name


@pytest.mark.parametrize("case", list(_cases()))
def test_hb_functions_on_the_folded_grid_agree_with_the_plain_grid(case):
    """What ``functions`` holds (folded, every case here has an even Q) against the dense
    operators on the plain grid: the same sparsity, values to 1e-13 of each output's scale."""
    hb = _cases()[case]()
    old = hb.build_functions(sparse_operators=False)
    rng = np.random.default_rng(3)
    P = np.asarray(hb.model.P(0.83), dtype=float).ravel()
    dP = rng.standard_normal(P.size)
    for _ in range(3):
        x = hb.initial_guess(P) + 0.5 * rng.standard_normal(hb.n)     # crosses the clearances
        for name, args in [("residual", (x, P)), ("jacobian_lambda", (x, P)), ("jacobian", (x, P, dP)),
                           ("jacobian_P", (x, P))]:
            for u, v in zip(_outputs(hb.functions, name, args), _outputs(old, name, args)):
                assert u.sparsity() == v.sparsity(), name
                u, v = np.asarray(u), np.asarray(v)
                np.testing.assert_allclose(u, v, rtol=0, atol=1e-13 * np.abs(v).max(), err_msg=name)
        # through the public wrappers (buffered calls) too
        r, J, jl = hb.jacobian(x, P, np.eye(P.size)[0])
        r1, J1, jl1 = (np.asarray(v) for v in hb.functions.jacobian_lambda(x, P))
        assert np.array_equal(r, r1.ravel()) and np.array_equal(J, J1) and np.array_equal(jl, jl1.ravel())


FOLDS = [(1, 4, 1), (1, 4, 2), (1, 3, 0), (2, 5, 0), (3, 8, 1), (3, 8, 2), (3, 64, 1), (3, 64, 2), (3, 65, 0),
         (5, 12, 2), (5, 14, 1), (6, 64, 1), (15, 256, 1), (15, 256, 2), (15, 255, 0), (4, 512, 2),
         (1, 1024, 2), (2, 1024, 2)]


@pytest.mark.parametrize("R, Q, levels", FOLDS)
def test_folded_products_equal_the_plain_ones(R, Q, levels):
    """Synthesis, analysis and the 4R+1 weight coefficients of the grid folded once or twice
    against the plain Q-point products, to 1e-14 of their scale; odd Q is never folded."""
    grid = FoldedGrid(R, Q, levels) if levels else sample_grid(R, Q)
    plain = PlainGrid(R, Q)
    assert grid.levels == levels and isinstance(grid, FoldedGrid) == (levels > 0)
    rng = np.random.default_rng(R * 1000 + Q)
    nc, C = 2 * R + 1, 3
    X = ca.MX.sym("X", nc, C)
    Xv = rng.standard_normal((nc, C))
    p, p0 = (np.asarray(ca.Function("s", [X], [g.synthesis(X)])(Xv)) for g in (grid, plain))
    assert p.shape == (grid.n_samples, C) and p0.shape == (Q, C)
    # row i of the folded samples is the plain sample j[i]
    j = grid.sample_index
    assert sorted(set(j.tolist())) == list(range(Q))
    np.testing.assert_allclose(p, p0[j], rtol=0, atol=1e-14 * np.abs(p0).max())
    # cyclic neighbours; a duplicate row (j = 0, Q/2 mirrored) holds its twin's doubles
    assert np.array_equal(j[grid.nxt], (j + 1) % Q) and np.array_equal(j[grid.prv], (j - 1) % Q)
    first = {}
    for i, ji in enumerate(j):
        assert np.array_equal(p[i], p[first.setdefault(ji, i)])
    # a sample column given on the folded rows (duplicate rows equal) and on the plain grid
    V0 = rng.standard_normal((Q, C))
    V = ca.MX.sym("V", grid.n_samples, C)
    Vp = ca.MX.sym("V", Q, C)
    for method in ("analysis", "weights"):
        out = np.asarray(ca.Function("a", [V], [getattr(grid, method)(V)])(V0[j]))
        ref = np.asarray(ca.Function("a", [Vp], [getattr(plain, method)(Vp)])(V0))
        ref = ref[grid.weight_slots] if method == "weights" else ref
        np.testing.assert_allclose(out, ref, rtol=0, atol=1e-14 * np.abs(ref).max(), err_msg=method)
    # the trigonometric rows of kappa: every copy of a sample holds the same doubles
    c, s = grid.trig_rows([1, 2, 3, 6])
    c0, s0 = plain.trig_rows([1, 2, 3, 6])
    np.testing.assert_allclose(c, c0[j], rtol=0, atol=1e-14)
    np.testing.assert_allclose(s, s0[j], rtol=0, atol=1e-14)
    for i, ji in enumerate(j):
        assert np.array_equal(c[i], c[first[ji]]) and np.array_equal(s[i], s[first[ji]])


def test_fold_levels_follow_the_size():
    assert [fold_levels(R, Q) for R, Q in [(15, 255), (15, 256), (3, 512), (3, 128), (5, 64), (3, 6), (1, 1024)]] \
        == [0, 2, 2, 1, 1, 1, 2]
    assert sample_grid(15, 256, fold=False).levels == 0
    with pytest.raises(ValueError):
        FoldedGrid(3, 10, 2)


@pytest.mark.parametrize("case", ["two meshes", "shaft", "ratio, smooth"])
def test_ad_jacobian_of_residual_unchanged(case):
    """Design NLPs and the CasADi correctors differentiate ``symbolic``: the AD Jacobian keeps its
    sparsity (hence the linear solvers' pivots) and its values; d r/d P too, except the backlash
    columns with several meshes (last bit: B = ones(Q, 1) b^T sums its adjoint in another order).
    On the folded grid the values agree to round-off (1e-13 of the scale)."""
    hb = _cases()[case]()
    rng = np.random.default_rng(5)
    P = np.asarray(hb.model.P(0.83), dtype=float).ravel()
    x = hb.initial_guess(P) + 0.5 * rng.standard_normal(hb.n)
    mu = rng.standard_normal(hb.n)
    out = []
    for f in (hb.build_functions(fold=False), hb.build_functions(sparse_operators=False), hb.functions):
        xs, Ps, res = f.symbolic
        J = ca.jacobian(res, xs)
        H = ca.jacobian(ca.mtimes(J.T, ca.MX(ca.DM(mu))), xs)
        JP = ca.jacobian(res, Ps)
        g = ca.Function("g", [xs, Ps], [J, H, JP])
        out.append([J.sparsity(), H.sparsity()] + [np.asarray(v) for v in g(x, P)])
    (sJ, sH, J, H, JP), (sJ0, sH0, J0, H0, JP0), folded = out
    assert sJ == sJ0 and sH == sH0
    assert np.array_equal(J, J0) and np.array_equal(H, H0)
    keep = [i for name, i in hb.model.layout.index.items() if not name.startswith("b")]
    assert np.array_equal(JP[:, keep], JP0[:, keep])
    np.testing.assert_allclose(JP, JP0, rtol=0, atol=1e-15)
    assert folded[0] == sJ0 and folded[1] == sH0
    for v, v0 in zip(folded[2:], (J0, H0, JP0)):
        np.testing.assert_allclose(v, v0, rtol=0, atol=1e-13 * np.abs(v0).max())
