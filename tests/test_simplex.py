from itertools import combinations

import numpy as np
import pytest

from blendsynth.geometry import kernels
from blendsynth.geometry.simplex import project_rows_to_simplex, simplex_lstsq


def brute_force(g, b, c):
    """Every active set, solved as the full KKT system by least squares."""
    m = len(b)
    best = (np.inf, None)
    for size in range(1, m + 1):
        for s in combinations(range(m), size):
            s = list(s)
            kkt = np.zeros((size + 1, size + 1))
            kkt[:size, :size] = 2 * g[np.ix_(s, s)]
            kkt[:size, size] = 1
            kkt[size, :size] = 1
            rhs = np.concatenate([2 * b[s], [1.0]])
            sol = np.linalg.lstsq(kkt, rhs, rcond=None)[0]
            w = np.zeros(m)
            w[s] = sol[:size]
            if w.min() < -1e-9 or not np.isclose(w.sum(), 1):
                continue
            f = w @ g @ w - 2 * b @ w + c
            if f < best[0]:
                best = (f, w)
    return best


def random_problem(rng, m, rank=None):
    a = rng.normal(size=(rank or m + 2, m))
    y = rng.normal(size=rank or m + 2)
    return a.T @ a, a.T @ y, y @ y


@pytest.mark.slow
@pytest.mark.parametrize("m", [1, 2, 3, 4, 5])
def test_matches_brute_force_over_active_sets(m):
    rng = np.random.default_rng(m)
    problems = [random_problem(rng, m, rank=rng.integers(1, m + 3)) for _ in range(200)]
    g = np.stack([p[0] for p in problems])
    b = np.stack([p[1] for p in problems])
    c = np.array([p[2] for p in problems])
    w, f = simplex_lstsq(g, b, c)
    assert np.all(w >= 0) and np.allclose(w.sum(axis=1), 1)
    for i, (gi, bi, ci) in enumerate(problems):
        fb, _ = brute_force(gi, bi, ci)
        assert f[i] == pytest.approx(fb, rel=1e-9, abs=1e-9)
        assert f[i] == pytest.approx(w[i] @ gi @ w[i] - 2 * bi @ w[i] + ci, rel=1e-9, abs=1e-9)


def test_solutions_satisfy_the_kkt_conditions():
    rng = np.random.default_rng(7)
    g, b, _ = zip(*[random_problem(rng, 3) for _ in range(500)])
    g, b = np.stack(g), np.stack(b)
    w, _ = simplex_lstsq(g, b)
    grad = 2 * (np.einsum("nij,nj->ni", g, w) - b)
    for wi, gi in zip(w, grad):
        active = wi > 1e-9
        lam = gi[active].mean()
        assert np.allclose(gi[active], lam, atol=1e-7)
        assert np.all(gi[~active] >= lam - 1e-7)


def test_no_point_of_a_fine_grid_beats_the_solution():
    rng = np.random.default_rng(3)
    g, b, c = random_problem(rng, 3)
    _, f = simplex_lstsq(g[None], b[None], np.array([c]))
    t = np.linspace(0, 1, 201)
    a, bb = np.meshgrid(t, t)
    ok = a + bb <= 1
    pts = np.stack([a[ok], bb[ok], 1 - a[ok] - bb[ok]], axis=1)
    grid = np.einsum("ni,ij,nj->n", pts, g, pts) - 2 * pts @ b + c
    assert f[0] <= grid.min() + 1e-12


def test_exact_ties_prefer_the_sparsest_weights():
    # two identical characters and the target equal to them: any split is optimal
    d = np.array([[1.0, 2.0, 0.5]])
    chars = np.stack([d[0], d[0], -d[0]])
    g = chars @ chars.T
    b = chars @ d[0]
    w, f = simplex_lstsq(g[None], b[None], np.array([d[0] @ d[0]]))
    assert f[0] == pytest.approx(0, abs=1e-12)
    assert w[0].tolist() == [1.0, 0.0, 0.0]


def test_projection_onto_the_simplex():
    rng = np.random.default_rng(0)
    x = rng.normal(size=(100, 4))
    p = project_rows_to_simplex(x)
    assert np.all(p >= 0) and np.allclose(p.sum(axis=1), 1)
    convex = rng.dirichlet(np.ones(4), size=10)
    assert np.allclose(project_rows_to_simplex(convex), convex)
    # projection is the closest simplex point: compare with the exact QP
    eye = np.broadcast_to(np.eye(4), (100, 4, 4))
    w, _ = simplex_lstsq(eye, x)
    assert np.allclose(p, w, atol=1e-9)


@pytest.mark.skipif(not kernels.compiler_available(), reason="no C compiler here: the install makes the numpy path only")
def test_the_compiled_set_costs_are_built():
    # the README's set-up builds them (a C compiler is part of it); without them the numpy path runs
    assert kernels.built("_simplex_kernel") is not None, "blendsynth.geometry._simplex_kernel was not built: run the README's set-up"


@pytest.mark.parametrize("k,m", [(5, 1), (6, 2), (7, 3), (3, 3)])
def test_compiled_and_numpy_set_costs_give_the_same_bits(k, m, monkeypatch):
    import importlib

    composition = importlib.import_module("blendsynth.compose")
    from blendsynth.geometry.bp import LabelSpace

    rng = np.random.default_rng(k * 10 + m)
    s = 600
    f = rng.normal(size=(s, 4, k)) * rng.choice([1.0, 0.0, 1e-9], size=(s, 1, k))  # rank-deficient, tiny, zero columns
    gram = np.einsum("sik,sil->skl", f, f)
    gram[::5, 1], gram[::5, :, 1] = gram[::5, 0], gram[::5, :, 0]  # a character twice: exact ties
    gram[::5, 1, 1] = gram[::5, 0, 0]
    linear = np.einsum("sik,si->sk", f, rng.normal(size=(s, 4)))
    linear[::11] = np.einsum("skl,l->sk", gram[::11], rng.dirichlet(np.ones(k)))  # exactly representable targets
    constant = rng.random(s) * 2
    space = LabelSpace(k, m)
    out = []
    for use in (True, False):
        monkeypatch.setattr(kernels, "ENABLED", use)
        out.append(composition.unary_parts(gram, linear, constant, space))
        out.append(composition.unary_parts(gram, linear, constant, space, rows=np.arange(0, s, 3)))
    (misfit, purity), (m_rows, p_rows), (misfit_np, purity_np), (m_rows_np, p_rows_np) = out
    assert np.array_equal(misfit, misfit_np) and np.array_equal(purity, purity_np)
    assert np.array_equal(m_rows, m_rows_np) and np.array_equal(p_rows, p_rows_np)
    assert np.array_equal(m_rows, misfit[::3])
    # and the costs are the simplex minima: brute force over a fine grid never beats them
    if m == 3:
        grid = np.array([(a, b, 1 - a - b) for a in np.linspace(0, 1, 41) for b in np.linspace(0, 1, 41) if a + b <= 1 + 1e-12])
        grid = np.clip(grid, 0, None)
        for i in range(0, s, 50):
            sub = space.subsets[i % len(space.subsets)]
            g, b = gram[i][np.ix_(sub, sub)], linear[i][sub]
            brute = np.einsum("ni,ij,nj->n", grid, g, grid) - 2 * grid @ b + constant[i]
            assert misfit[i, i % len(space.subsets)] <= max(brute.min(), 0.0) + 1e-9


def test_the_compiled_set_costs_refuse_a_set_outside_the_characters():
    from blendsynth.geometry import simplex

    costs = simplex.compiled_set_costs(2)
    if costs is None:
        pytest.skip("not built")
    with pytest.raises(IndexError, match="outside"):
        costs(np.eye(3)[None], np.zeros((1, 3)), np.zeros(1), np.array([[0, 3]]), 1e-9)


def test_the_set_costs_split_over_threads_give_the_same_bits():
    from blendsynth.geometry import simplex
    from blendsynth.geometry.bp import LabelSpace

    costs = simplex.compiled_set_costs(3)
    if costs is None:
        pytest.skip("not built")
    rng = np.random.default_rng(9)
    s, k = 3000, 10
    f = rng.normal(size=(s, 4, k))
    gram = np.einsum("sik,sil->skl", f, f)
    linear = np.einsum("sik,si->sk", f, rng.normal(size=(s, 4)))
    subsets = LabelSpace(k, 3).subsets  # 120 sets: 360,000 problems, three threads' worth
    one = costs(gram, linear, np.ones(s), subsets, 1e-9, threads=1)
    three = costs(gram, linear, np.ones(s), subsets, 1e-9, threads=3)
    assert all(np.array_equal(a, b) for a, b in zip(one, three))
