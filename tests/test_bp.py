import numpy as np
import pytest

from blendsynth.geometry import kernels
from blendsynth.geometry.bp import LabelSpace, greedy_coloring, labelling_energy, min_sum_bp, sequential_bp


def pairwise(space, alpha):
    lab = np.arange(space.n_labels)
    return alpha * space.hamming(lab[:, None], lab[None, :])


@pytest.mark.parametrize("k,nk", [(4, 1), (5, 2), (6, 3), (7, 4), (4, 4), (9, 3)])
def test_fast_message_equals_the_quadratic_one(k, nk):
    space = LabelSpace(k, nk)
    a = np.random.default_rng(k * 10 + nk).random((space.n_labels, 6))
    brute = (a[:, None, :] + pairwise(space, 0.3)[:, :, None]).min(axis=0)
    assert np.allclose(space.min_convolve(a, 0.3), brute)


def test_hamming_counts_characters_in_one_set_and_not_the_other():
    space = LabelSpace(5, 3)
    s = [tuple(x) for x in space.subsets.tolist()]
    p, q = s.index((0, 1, 2)), s.index((0, 3, 4))
    assert space.hamming(np.array(p), np.array(q)) == 4
    assert space.hamming(np.array(p), np.array(p)) == 0


@pytest.mark.parametrize("k,nk", [(5, 1), (6, 3), (20, 3)])
def test_the_hamming_table_and_the_set_intersection_agree(k, nk, monkeypatch):
    import blendsynth.geometry.bp as bp

    space = LabelSpace(k, nk)
    p, q = np.random.default_rng(k).integers(0, space.n_labels, (2, 3000))
    sets = [set(r) for r in space.subsets.tolist()]
    want = np.array([len(sets[a] ^ sets[b]) for a, b in zip(p, q)])
    assert space.hamming_table is not None
    assert np.array_equal(space.hamming(p, q), want)
    monkeypatch.setattr(bp, "HAMMING_TABLE_LABELS", 0)  # past the table's size: the intersections
    big = LabelSpace(k, nk)
    assert big.hamming_table is None and np.array_equal(big.hamming(p, q), want)


def tree_dp(unary, edges, pw):
    """Exact min-sum by dynamic programming on a tree rooted at node 0; ``pw`` is the (L, L)
    pairwise cost, or ``pw(child, parent)`` giving each edge's (child labels, parent labels) one."""
    n = len(unary)
    nbrs = [[] for _ in range(n)]
    for a, b in edges:
        nbrs[a].append(b)
        nbrs[b].append(a)
    order, parent, seen = [0], {0: -1}, {0}
    for node in order:
        for c in nbrs[node]:
            if c not in seen:
                seen.add(c)
                parent[c] = node
                order.append(c)
    cost = unary.astype(float).copy()
    choice = {}
    for node in reversed(order[1:]):
        tot = cost[node][:, None] + (pw(node, parent[node]) if callable(pw) else pw)  # child label x parent label
        choice[node] = tot.argmin(axis=0)
        cost[parent[node]] += tot.min(axis=0)
    labels = np.zeros(n, dtype=int)
    labels[0] = cost[0].argmin()
    for node in order[1:]:
        labels[node] = choice[node][labels[parent[node]]]
    return labels, cost[0].min()


def results_on_trees(shape, space, n, trials, seed, solve):
    """Each trial's (result, DP labels, DP energy) of ``solve(unary, edges, alpha)`` on a chain or a random tree."""
    rng = np.random.default_rng(seed)
    if shape == "chain":
        edges = np.stack([np.arange(n - 1), np.arange(1, n)], axis=1)
    else:
        edges = np.stack([np.arange(1, n), rng.integers(0, np.arange(1, n))], axis=1)
    for trial in range(trials):
        unary = rng.random((n, space.n_labels))
        alpha = 0.05 + 0.1 * trial
        dp_labels, dp_energy = tree_dp(unary, edges, pairwise(space, alpha))
        yield solve(unary, edges, alpha), dp_labels, dp_energy


@pytest.mark.parametrize("shape", ["chain", "tree"])
def test_bp_is_exact_on_trees(shape):
    space = LabelSpace(5, 2)
    solve = lambda u, e, a: min_sum_bp(u, e, space, a, max_iterations=200, damping=0.0, dtype=np.float64)  # noqa: E731
    for res, dp_labels, dp_energy in results_on_trees(shape, space, 25, 5, 5, solve):
        assert res.energy == pytest.approx(dp_energy, rel=1e-12)
        assert np.array_equal(res.labels, dp_labels)
        assert res.converged


def test_damped_bp_is_exact_on_a_tree_too():
    rng = np.random.default_rng(6)
    space = LabelSpace(6, 3)
    n = 30
    edges = np.stack([np.arange(1, n), rng.integers(0, np.arange(1, n))], axis=1)
    unary = rng.random((n, space.n_labels))
    _, dp_energy = tree_dp(unary, edges, pairwise(space, 0.1))
    res = min_sum_bp(unary, edges, space, 0.1, max_iterations=300, damping=0.5, dtype=np.float64)
    assert res.energy == pytest.approx(dp_energy, rel=1e-12)


def test_on_a_loopy_grid_bp_never_does_worse_than_independent_minima():
    rng = np.random.default_rng(8)
    space = LabelSpace(6, 3)
    side = 12
    g = np.arange(side * side).reshape(side, side)
    edges = np.concatenate([np.stack([g[:, :-1].ravel(), g[:, 1:].ravel()], 1), np.stack([g[:-1].ravel(), g[1:].ravel()], 1)])
    unary = rng.random((side * side, space.n_labels))
    independent = labelling_energy(unary, edges, space, 0.2, unary.argmin(axis=1))
    res = min_sum_bp(unary, edges, space, 0.2)
    assert res.energy <= independent
    assert res.energy < 0.9 * independent  # smoothing must actually pay off here
    assert res.energies[0] == pytest.approx(independent)
    assert res.stop_reason in ("converged", "stalled", "max_iterations")
    assert res.iterations == len(res.energies) - 1


def test_alpha_zero_gives_independent_minima_at_once():
    rng = np.random.default_rng(9)
    space = LabelSpace(4, 2)
    unary = rng.random((10, space.n_labels))
    edges = np.stack([np.arange(9), np.arange(1, 10)], axis=1)
    res = min_sum_bp(unary, edges, space, 0.0)
    assert np.array_equal(res.labels, unary.argmin(axis=1))
    assert res.iterations == 0 and res.converged


def grid_edges(side):
    g = np.arange(side * side).reshape(side, side)
    return np.concatenate([np.stack([g[:, :-1].ravel(), g[:, 1:].ravel()], 1), np.stack([g[:-1].ravel(), g[1:].ravel()], 1)])


def test_greedy_colouring_never_joins_two_nodes_of_one_colour():
    rng = np.random.default_rng(1)
    edges = np.unique(np.sort(rng.integers(0, 300, size=(1500, 2)), axis=1), axis=0)
    edges = edges[edges[:, 0] != edges[:, 1]]
    colour = greedy_coloring(300, edges)
    assert (colour >= 0).all()
    assert (colour[edges[:, 0]] != colour[edges[:, 1]]).all()
    degree = np.bincount(edges.ravel(), minlength=300)
    assert colour.max() <= degree.max()


@pytest.mark.kernels
@pytest.mark.parametrize("shape", ["chain", "tree"])
def test_sequential_schedule_is_exact_on_trees(shape):
    space = LabelSpace(6, 3)

    def solve(u, e, a):
        return sequential_bp(u, e, space, a, max_iterations=200, tolerance=0.0, patience=200, dtype=np.float64)

    for res, dp_labels, dp_energy in results_on_trees(shape, space, 30, 4, 15, solve):
        assert res.energy == pytest.approx(dp_energy, rel=1e-12)
        assert np.array_equal(res.labels, dp_labels)
        assert res.converged and res.stop_reason == "converged"


@pytest.mark.kernels
def test_sequential_schedule_matches_synchronous_energy_on_a_loopy_grid_in_fewer_sweeps():
    rng = np.random.default_rng(8)
    space = LabelSpace(6, 3)
    edges = grid_edges(16)
    unary = rng.random((256, space.n_labels))
    independent = labelling_energy(unary, edges, space, 0.2, unary.argmin(axis=1))
    sync = min_sum_bp(unary, edges, space, 0.2)
    seq = sequential_bp(unary, edges, space, 0.2)
    assert seq.energy == pytest.approx(labelling_energy(unary, edges, space, 0.2, seq.labels))
    assert seq.energy < 0.9 * independent
    assert seq.energy <= sync.energy * 1.01
    assert seq.message_updates < sync.message_updates


@pytest.mark.kernels
def test_warm_started_sequential_schedule_recomputes_only_what_changed():
    rng = np.random.default_rng(3)
    space = LabelSpace(5, 2)
    edges = grid_edges(10)
    unary = rng.random((100, space.n_labels))
    cold = sequential_bp(unary, edges, space, 0.15)
    warm = sequential_bp(unary, edges, space, 0.15, warm=cold)
    assert warm.message_updates <= cold.message_updates / 2
    assert warm.energy <= cold.energy + 1e-9
    # a change at one node: only messages downstream of it are recomputed
    bumped = unary.copy()
    bumped[0] += rng.random(space.n_labels)
    local = sequential_bp(bumped, edges, space, 0.15, warm=cold)
    fresh = sequential_bp(bumped, edges, space, 0.15)
    assert local.message_updates < fresh.message_updates / 2
    assert local.energy <= fresh.energy * 1.01


@pytest.mark.skipif(not kernels.compiler_available(), reason="no C compiler here: the install makes the numpy path only")
def test_the_compiled_message_updates_are_built():
    # the README's set-up builds them (a C compiler is part of it); without them BP runs the numpy path
    assert kernels.built("_bp_kernel") is not None, "blendsynth.geometry._bp_kernel was not built: run the README's set-up"


@pytest.mark.parametrize("k,nk", [(7, 1), (6, 2), (6, 3), (11, 3)])
def test_compiled_and_numpy_message_updates_give_the_same_bits(k, nk, monkeypatch):
    import blendsynth.geometry.bp as bp

    rng = np.random.default_rng(10 * k + nk)
    space = LabelSpace(k, nk)
    edges = grid_edges(18)  # groups above and below _FEW_MESSAGES: both belief updates
    unary = rng.random((324, space.n_labels))
    bumped = unary.copy()
    bumped[[5, 200]] += rng.random((2, space.n_labels))  # a warm re-solve: a trickle of messages
    runs = {}
    for use in (True, False):
        monkeypatch.setattr(kernels, "ENABLED", use)
        assert (bp.compiled_messages(space, 0.2, np.float32) is not None) == use
        cold = sequential_bp(unary, edges, space, 0.2, max_iterations=12)
        warm = sequential_bp(bumped, edges, space, 0.2, warm=cold)
        runs[use] = (cold, warm)
    for a, b in zip(runs[True], runs[False]):
        assert np.array_equal(a.state["messages"], b.state["messages"])
        assert np.array_equal(a.state["belief"], b.state["belief"])
        assert np.array_equal(a.labels, b.labels) and a.energies == b.energies and a.message_updates == b.message_updates
    assert runs[True][1].message_updates < runs[True][0].message_updates  # the warm run took the trickle path
    assert bp.compiled_messages(LabelSpace(6, 4), 0.2, np.float32) is None  # set size 4: numpy
    assert bp.compiled_messages(space, 0.2, np.float64) is None  # float64 messages: numpy


@pytest.mark.kernels
def test_past_the_hamming_tables_size_bp_gives_the_same_labels_without_an_l_by_l_table(monkeypatch):
    # above HAMMING_TABLE_LABELS the decode and polish make the few distinct labels' rows when
    # asked: no (L, L) array (at K = 60, n_k = 3 it was 34,220^2 pairs of K memberships, 70 GB)
    import blendsynth.geometry.bp as bp

    rng = np.random.default_rng(11)
    space = LabelSpace(9, 3)
    edges = grid_edges(12)
    unary = rng.random((144, space.n_labels))
    with_table = sequential_bp(unary, edges, space, 0.2)
    monkeypatch.setattr(bp, "HAMMING_TABLE_LABELS", 0)
    big = LabelSpace(9, 3)
    graph = bp.BPGraph(144, edges, big, 0.2)
    assert big.hamming_table is None and graph._hamming_rows is None
    without = sequential_bp(unary, edges, big, 0.2)
    assert np.array_equal(without.labels, with_table.labels)
    assert without.energy == pytest.approx(with_table.energy, rel=1e-12)
    labels = rng.integers(0, big.n_labels, 144)
    st = graph.steps[0]
    want = np.asarray(st.all_incidence @ pairwise(big, 0.2)[labels[graph.src[st.all_in]]])
    assert np.allclose(graph.neighbour_cost(st.all_incidence, labels[graph.src[st.all_in]]), want, rtol=1e-6)
