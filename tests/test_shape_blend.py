"""The per-shape blend (geometry.shape_blend): compiled and numpy paths give the same bits,
and both the blend and the divergence the definitions give."""

import numpy as np
import pytest
import scipy.sparse as sp

from blendsynth import Expression, SparseOffsets, SynthOptions, Synthesizer, compose
from blendsynth.geometry import kernels, shape_blend


def both_paths(monkeypatch, fn, *args):
    """fn(*args) with the compiled kernel and with the numpy path (fresh copies of the arrays each time)."""
    out = []
    for use in (True, False):
        monkeypatch.setattr(kernels, "ENABLED", use)
        out.append(fn(*[a.copy() if isinstance(a, np.ndarray) else a for a in args]))
    return out


@pytest.mark.skipif(not kernels.compiler_available(), reason="no C compiler here: the install makes the numpy path only")
def test_the_compiled_shape_kernel_is_built():
    # the README's set-up builds it (a C compiler is part of it); without it the numpy path runs
    assert kernels.built("_shape_kernel") is not None, "blendsynth.geometry._shape_kernel was not built: run the README's set-up"


@pytest.mark.parametrize("k", [1, 2, 7, 20])
def test_blend_is_the_definition_and_both_paths_give_the_same_bits(k, monkeypatch):
    rng = np.random.default_rng(k)
    t, ne = 300, 900
    d = rng.normal(size=(t, k, 3)) * rng.choice([0.0, 1.0, 1e-9], size=(t, k, 1))
    w = rng.dirichlet(np.ones(k), size=t)
    edges = rng.integers(0, t, size=(ne, 2))  # either orientation, repeated vertices too
    rows = rng.choice(t, 120, replace=False)
    (direct, rhs), (direct_np, rhs_np) = both_paths(monkeypatch, shape_blend.blend, d, w, edges, rows)
    assert np.array_equal(direct, direct_np) and np.array_equal(rhs, rhs_np)
    assert np.allclose(direct, np.einsum("rk,rkc->rc", w[rows], d[rows]), rtol=0, atol=1e-14)
    i, j = edges[:, 0], edges[:, 1]
    e = np.einsum("ek,ekc->ec", 0.5 * (w[i] + w[j]), d[j] - d[i])
    incidence = sp.csr_matrix((np.tile([-1.0, 1.0], ne), (np.repeat(np.arange(ne), 2), edges.ravel())), shape=(ne, t))
    assert np.allclose(rhs, incidence.T @ e, rtol=0, atol=1e-13)


def test_offsets_are_put_where_they_belong_by_both_paths(monkeypatch):
    rng = np.random.default_rng(2)
    n, t, k = 400, 150, 5
    tv = np.sort(rng.choice(n, t, replace=False))
    local = np.full(n, -1, dtype=np.int64)
    local[tv] = np.arange(t)
    indices = rng.choice(n, 90, replace=False)  # some touched, some not
    values = rng.normal(size=(90, 3))
    dense = rng.normal(size=(n, 3))

    def put(d):
        shape_blend.put(d, 1, local, indices, values)
        shape_blend.put(d, 3, local, tv, dense[tv])  # dense offsets: every touched point
        return d

    compiled, numpy = both_paths(monkeypatch, put, np.zeros((t, k, 3)))
    assert np.array_equal(compiled, numpy)
    expected = np.zeros((t, k, 3))
    on = local[indices] >= 0
    expected[local[indices[on]], 1] = values[on]
    expected[:, 3] = dense[tv]
    assert np.array_equal(compiled, expected)


def test_moving_rows_agree_on_both_paths(monkeypatch):
    tol = 1e-3
    v = np.array([[0, 0, 0], [tol, 0, 0], [0, 0, 1.001 * tol], [-0.0, 0, 0], [1e200, 0, 0], [0.6e-3, 0.6e-3, 0.6e-3], [0.5e-3, 0, 0.5e-3]])
    (rows, bad), (rows_np, bad_np) = both_paths(monkeypatch, shape_blend.moving_rows, v, tol)
    assert np.array_equal(rows, rows_np) and bad == bad_np == -1
    assert rows.tolist() == [2, 4, 5]
    for poison in (np.nan, np.inf, -np.inf):
        w = v.copy()
        w[3, 1] = poison
        w[5, 0] = poison
        (_, bad), (_, bad_np) = both_paths(monkeypatch, shape_blend.moving_rows, w, tol)
        assert bad == bad_np == 3


def test_the_kernel_refuses_bad_indices_and_layouts():
    if kernels.get("_shape_kernel") is None:
        pytest.skip("not built, or the numpy path chosen (BLENDSYNTH_KERNELS=0)")
    d, w = np.zeros((4, 2, 3)), np.full((4, 2), 0.5)
    with pytest.raises(IndexError, match="edge 0"):
        shape_blend.blend(d, w, np.array([[0, 4]]), np.zeros(0, dtype=np.int64))
    with pytest.raises(IndexError, match="row 0"):
        shape_blend.blend(d, w, np.zeros((0, 2), dtype=np.int64), np.array([-1]))
    with pytest.raises(IndexError):
        shape_blend.put(d, 0, np.zeros(5, dtype=np.int64), np.array([5]), np.zeros((1, 3)))
    with pytest.raises(ValueError, match="C-contiguous float64"):
        shape_blend.blend(d.astype(np.float32), w, np.zeros((0, 2), dtype=np.int64), np.zeros(0, dtype=np.int64))
    with pytest.raises(ValueError):
        shape_blend.blend(d[:3], w, np.zeros((0, 2), dtype=np.int64), np.zeros(0, dtype=np.int64))  # rows disagree


@pytest.mark.parametrize("transfer", ["screened", "edges", "direct"])
def test_synthesis_is_the_same_on_both_paths(family, transfer, monkeypatch):
    _, chars, expressions = family
    rng = np.random.default_rng(4)
    target = chars.neutrals[1:4].mean(axis=0) + 0.002 * rng.normal(size=chars.neutrals.shape[1:])
    opts = SynthOptions(transfer=transfer)
    comp = compose(chars, target, opts)
    n = chars.topology.n_points
    shapes = list(expressions)
    e = shapes[0]  # one character sparse, one missing
    offsets = {c: o for c, o in e.offsets.items() if c != chars.names[-1]}
    moved = np.flatnonzero(np.abs(offsets[chars.names[0]]).max(axis=1) > 0)
    offsets[chars.names[0]] = SparseOffsets(n, moved, offsets[chars.names[0]][moved])
    shapes.append(Expression("partial", offsets))
    results = []
    for use in (True, False):
        monkeypatch.setattr(kernels, "ENABLED", use)
        synth = Synthesizer(chars, comp, target, opts, threads=1)
        results.append((synth.neutral(), [synth.expression(s) for s in shapes]))
    (neutral, exprs), (neutral_np, exprs_np) = results
    assert np.array_equal(neutral, neutral_np)
    for a, b in zip(exprs, exprs_np):
        assert np.array_equal(a.offsets, b.offsets) and a.warnings == b.warnings
        assert all(np.array_equal(x.offsets, y.offsets) for x, y in zip(a.inbetweens, b.inbetweens))


@pytest.mark.parametrize("chunk_bytes", [None, 5_000])
def test_vertex_residuals_are_the_definition_on_both_paths(family, chunk_bytes, monkeypatch):
    from blendsynth.geometry import descriptors

    _, chars, _ = family
    rng = np.random.default_rng(6)
    target = chars.neutrals[2] + 0.003 * rng.normal(size=chars.neutrals.shape[1:])
    terms = descriptors.target_terms(
        descriptors.descriptor_bases(SynthOptions().descriptor, chars.neutrals, chars.topology), target, chars.topology
    )
    weights = rng.dirichlet(np.ones(chars.n_characters), size=chars.topology.n_points)
    if chunk_bytes is not None:  # several chunks: their sums are added as the numpy path adds them
        monkeypatch.setattr(descriptors, "_CHUNK_BYTES", chunk_bytes)
    compiled, numpy = both_paths(monkeypatch, descriptors.vertex_residuals, terms, weights)
    assert np.array_equal(compiled, numpy)
    expected = np.zeros(chars.topology.n_points)
    for t in terms:  # Q_i(W_i) = sum over i's sites of their factor times |sum_k w_ik f_k - t|^2
        a = t.sites_to_vertices.tocoo()
        r = np.einsum("ek,kec->ec", weights[a.row], t.features[:, a.col]) - t.target[a.col]
        expected += np.bincount(a.row, t.weight * a.data * (r * r).sum(axis=1), minlength=len(expected))
    assert np.allclose(compiled, expected, rtol=1e-12, atol=0)
