"""The regions' lists and messages (geometry/regions.py) against the per-region implementation they
replaced (kept here as the reference): the same lists in the same order, the same message bits."""

from __future__ import annotations

from itertools import combinations

import numpy as np
import pytest

from blendsynth.geometry import kernels
from blendsynth.geometry.regions import (
    DIRECT_IDS,
    LIST_SETS,
    PADDING_COST,
    RegionLists,
    _RegionMessages,
    padded_unary,
    region_bp,
    region_lists,
    region_swaps,
    regions_of,
    set_codes,
    swap_labels,
)


def reference_lists(chosen, edges, best_own):
    """The lists as region_lists built them region by region (main 2c1db94)."""
    n, nk = chosen.shape
    edges = np.asarray(edges, dtype=np.int64).reshape(-1, 2)
    region = regions_of(chosen, edges)
    n_regions = int(region.max()) + 1
    first = np.full(n_regions, n, dtype=np.int64)
    np.minimum.at(first, region, np.arange(n))
    own = chosen[first]
    ra, rb = region[edges[:, 0]], region[edges[:, 1]]
    cross = ra != rb
    pairs = np.unique(np.concatenate([np.stack([ra[cross], rb[cross]], 1), np.stack([rb[cross], ra[cross]], 1)]), axis=0)
    beyond = [[] for _ in range(n_regions)]
    for r, r2 in pairs.tolist():
        chars = tuple(sorted(set(own[r].tolist()) | set(own[r2].tolist())))
        beyond[r].append(np.array(list(combinations(chars, nk)), dtype=np.int64).reshape(-1, nk))
    lists = [[own[r : r + 1], *beyond[r]] for r in range(n_regions)]
    mine = [np.unique(best_own[region == r], axis=0) for r in range(n_regions)]
    for r in range(n_regions):
        lists[r].append(mine[r])
    for r, r2 in pairs.tolist():
        lists[r].append(mine[r2])
    every = own[np.argsort(-np.bincount(region, minlength=n_regions), kind="stable")]
    for r in range(n_regions):
        lists[r].append(every)
    for r, r2 in pairs.tolist():
        lists[r] += beyond[r2]
    uniq = []
    for parts in lists:
        sets = np.concatenate(parts).reshape(-1, nk)
        _, at = np.unique(set_codes(sets), return_index=True)
        uniq.append(sets[np.sort(at)][:LIST_SETS])
    counts = np.array([len(u) for u in uniq], dtype=np.int64)
    table = np.repeat(own[:, None, :], int(counts.max()), axis=1)
    for r, u in enumerate(uniq):
        table[r, : len(u)] = u
    return RegionLists(region=region, sets=table[region], count=counts[region])


def reference_messages(g, lists, pre, d):
    """The messages as _RegionMessages' numpy path sent them with a table per pair of regions (main 2c1db94)."""
    sets, region = lists.sets, lists.region
    n, m, nk = sets.shape
    n_regions = int(region.max()) + 1
    first = np.full(n_regions, n, dtype=np.int64)
    np.minimum.at(first, region, np.arange(n))
    pairs, pair = np.unique(np.stack([region[g.src], region[g.dst]], axis=1), axis=0, return_inverse=True)
    rs, pair = region[g.src][d], pair.ravel()[d]
    base, rows = int(sets.max()) + 2, np.arange(len(d))
    out = np.repeat((pre.min(axis=1) + g.constants[0])[:, None], m, axis=1)
    for o in range(1, nk + 1):
        picks = np.array(list(combinations(range(nk), o)), dtype=np.int64)
        codes = (sets[first][:, :, picks].astype(np.int64) * base ** np.arange(o)).sum(axis=-1)
        span = int(codes.max()) + 1
        uniq, inv = np.unique((np.arange(n_regions)[:, None, None] * span + codes).ravel(), return_inverse=True)
        lo = np.searchsorted(uniq, np.arange(n_regions) * span)
        sender = inv.reshape(codes.shape) - lo[:, None, None]
        width = int(sender.max()) + 1
        want = pairs[:, 0, None, None] * span + codes[pairs[:, 1]]
        at = np.minimum(np.searchsorted(uniq, want), len(uniq) - 1)
        receiver = np.where(uniq[at] == want, at - lo[pairs[:, 0]][:, None, None], width)
        mins = np.full((len(d), width + 1), np.float32(np.inf), np.float32)
        ids = sender[rs]
        np.minimum.at(mins, (rows[:, None, None], ids), np.broadcast_to(pre[:, :, None], ids.shape))
        np.minimum(out, mins[rows[:, None, None], receiver[pair]].min(axis=2) + g.constants[o], out=out)
    return out - out.min(axis=1, keepdims=True)


def grid(rows, cols):
    """The edges of a rows x cols grid of samples, with one diagonal per cell (cycles of three)."""
    at = np.arange(rows * cols).reshape(rows, cols)
    return np.concatenate(
        [
            np.stack([at[:, :-1].ravel(), at[:, 1:].ravel()], 1),
            np.stack([at[:-1].ravel(), at[1:].ravel()], 1),
            np.stack([at[:-1, :-1].ravel(), at[1:, 1:].ravel()], 1),
        ]
    )


def labelling(rng, n, nk, k, n_sets, block):
    """(S, n_k) sorted sets of ``k`` characters from a pool of ``n_sets``, in runs of ``block`` samples (1: mostly 1-sample regions)."""
    pool = np.array([np.sort(rng.choice(k, nk, replace=False)) for _ in range(n_sets)])
    return pool[np.repeat(rng.integers(0, n_sets, -(-n // block)), block)[:n]]


CASES = [  # (n_k, characters, sets in the pool, run length, rows, cols)
    (1, 6, 4, 1, 6, 7),
    (2, 8, 30, 1, 7, 8),
    (2, 12, 5, 4, 6, 9),
    (3, 9, 8, 3, 6, 6),
    (3, 14, 120, 1, 8, 9),  # many regions, 120 distinct sets: every list full at LIST_SETS
    (3, 10, 3, 7, 5, 8),  # three sets: the sets beyond the neighbours reach the lists
    (3, 7000, 40, 2, 6, 7),  # characters past DIRECT_IDS ** (1 / 2): ids by rank
    (4, 11, 30, 2, 6, 7),  # sets of 4 and 5: the compiled path's levels past 3
    (5, 12, 25, 3, 5, 7),
    (6, 13, 20, 3, 5, 6),
]


@pytest.mark.parametrize("nk, k, n_sets, block, rows, cols", CASES)
def test_the_regions_lists_are_those_built_region_by_region_in_the_same_order(nk, k, n_sets, block, rows, cols):
    rng = np.random.default_rng(nk * 100 + n_sets)
    edges, n = grid(rows, cols), rows * cols
    chosen = labelling(rng, n, nk, k, n_sets, block)
    best = labelling(rng, n, nk, k, max(n_sets, 5), 1)
    for e in (edges, edges[rng.permutation(len(edges))][: len(edges) // 2]):  # and a sparser graph, edges unordered
        got, want = region_lists(chosen, e, best), reference_lists(chosen, e, best)
        assert np.array_equal(got.region, want.region)
        assert np.array_equal(got.count, want.count)
        assert np.array_equal(got.sets, want.sets)


def test_the_cases_reach_one_sample_regions_full_lists_and_the_last_part():
    seen = set()
    for nk, k, n_sets, block, rows, cols in CASES:
        rng = np.random.default_rng(nk * 100 + n_sets)
        n = rows * cols
        chosen = labelling(rng, n, nk, k, n_sets, block)
        lists = region_lists(chosen, grid(rows, cols), labelling(rng, n, nk, k, max(n_sets, 5), 1))
        if (np.bincount(lists.region) == 1).any():
            seen.add("one sample")
        if (lists.count == LIST_SETS).all():
            seen.add("full")
        if len(np.unique(chosen, axis=0)) < LIST_SETS:
            seen.add("last part")
        if (int(lists.sets.max()) + 2) ** 2 > DIRECT_IDS:
            seen.add("ids by rank")
    assert seen == {"one sample", "full", "last part", "ids by rank"}


@pytest.mark.kernels
@pytest.mark.parametrize("nk, k, n_sets, block, rows, cols", CASES)
def test_the_region_messages_are_the_bits_of_a_table_per_pair_of_regions_compiled_or_not(nk, k, n_sets, block, rows, cols, monkeypatch):
    rng = np.random.default_rng(nk + n_sets)
    edges, n = grid(rows, cols), rows * cols
    lists = region_lists(labelling(rng, n, nk, k, n_sets, block), edges, labelling(rng, n, nk, k, 6, 1))
    g = _RegionMessages(edges, lists, alpha=0.3)
    assert (g.kernel is not None) == (kernels.get("_bp_kernel") is not None)  # every set size compiled where built
    pre = (rng.random((len(g.src), lists.sets.shape[1])) * 3).astype(np.float32)
    pre[np.arange(pre.shape[1])[None] >= lists.count[g.src][:, None]] = PADDING_COST
    d = rng.permutation(len(g.src))[: len(g.src) * 2 // 3]
    want = reference_messages(g, lists, pre[d], d)
    assert np.array_equal(g.send(pre[d], d), want)
    monkeypatch.setattr(kernels, "ENABLED", False)
    assert np.array_equal(_RegionMessages(edges, lists, alpha=0.3).send(pre[d], d), want)


@pytest.mark.kernels
def test_region_bp_ends_where_the_per_pair_tables_end_compiled_or_not(monkeypatch):
    rng = np.random.default_rng(5)
    edges, n = grid(5, 6), 30
    chosen = labelling(rng, n, 3, 10, 12, 2)
    lists = region_lists(chosen, edges, labelling(rng, n, 3, 10, 12, 1))
    unary = padded_unary(rng.random(lists.sets.shape[:2]) * 2, lists.count)
    start = lists.index(chosen)
    compiled = region_bp(unary, edges, lists, 0.3, start, max_iterations=30)
    monkeypatch.setattr(_RegionMessages, "send", lambda g, pre, d: reference_messages(g, lists, pre, d))
    want = region_bp(unary, edges, lists, 0.3, start, max_iterations=30)
    monkeypatch.undo()
    monkeypatch.setattr(kernels, "ENABLED", False)
    numpy_path = region_bp(unary, edges, lists, 0.3, start, max_iterations=30)
    for got in (compiled, numpy_path):
        assert np.array_equal(got.labels, want.labels) and got.energy == want.energy
        assert got.energies == want.energies and got.message_updates == want.message_updates


def reference_icm(labels, unary, edges, sets, alpha, colours, colour, sweeps=4):
    """Iterated conditional modes as region_bp and list_bp polished with them (main 2c1db94)."""
    labels = labels.copy()
    n, m, nk = sets.shape
    for _ in range(sweeps):
        changed = False
        for c in colours:
            nodes = np.flatnonzero(colour == c)
            local = unary[nodes].copy()
            index = np.full(n, -1)
            index[nodes] = np.arange(len(nodes))
            for a, b in ((0, 1), (1, 0)):
                e = np.flatnonzero(index[edges[:, a]] >= 0)
                theirs = sets[edges[e, b], labels[edges[e, b]]]
                overlap = (sets[edges[e, a]][:, :, :, None] == theirs[:, None, None, :]).sum(axis=(2, 3))
                np.add.at(local, index[edges[e, a]], alpha * 2.0 * (nk - overlap))
            new = np.argmin(local, axis=1)
            if (new != labels[nodes]).any():
                changed = True
                labels[nodes] = new
        if not changed:
            break
    return labels


@pytest.mark.parametrize("nk", [1, 2, 3])
def test_the_polish_by_conditional_modes_ends_where_it_did(nk):
    from blendsynth.geometry.bp import greedy_coloring
    from blendsynth.geometry.candidates import _icm

    rng = np.random.default_rng(nk)
    edges, n = grid(6, 7), 42
    lists = region_lists(labelling(rng, n, nk, 9, 10, 2), edges, labelling(rng, n, nk, 9, 10, 1))
    colour = greedy_coloring(n, edges)
    for trial in range(3):
        unary = padded_unary(rng.random(lists.sets.shape[:2]), lists.count)
        start = rng.integers(0, lists.count)
        args = (start, unary, edges, lists.sets, 0.2 + 0.3 * trial, np.unique(colour), colour)
        want = reference_icm(*args)
        assert (want != start).any()  # it moved
        assert np.array_equal(_icm(*args), want)


@pytest.mark.kernels
def test_the_compiled_region_messages_refuse_a_region_or_column_out_of_range():
    k = kernels.get("_bp_kernel")
    if k is None:
        pytest.skip("the kernels are not built or are switched off")
    f32, i64 = np.float32, np.int64
    levels = (np.zeros(2, np.int32), 1) + (np.zeros(0, np.int32), 1) * 5  # 2 regions of 1 label, n_k = 1; six levels
    count, consts = np.ones(2, i64), np.zeros(2, f32)
    with pytest.raises(ValueError, match="not one of the count's"):
        k.region_messages(np.zeros((1, 1), f32), np.zeros((1, 1), f32), np.array([2]), np.array([0]), count, consts, 1, 1, *levels)
    with pytest.raises(ValueError, match="int32 ids per region and label"):
        k.region_messages(
            np.zeros((1, 1), f32),
            np.zeros((1, 1), f32),
            np.array([0]),
            np.array([0]),
            count,
            consts,
            1,
            1,
            np.zeros(3, np.int32),
            1,
            *levels[2:],
        )
    pair = np.array([0, 1]), np.array([1, 0]), np.array([1, 0])  # src, dst, rev of one edge
    for cols, region in ((np.array([2]), np.array([0, 1])), (np.array([0]), np.array([0, 5]))):
        with pytest.raises(ValueError, match="out of range"):
            args = (np.zeros((1, 1), f32), np.zeros(1, f32), region, count, consts, 1, 1)
            k.region_update(np.zeros((2, 1), f32), np.zeros((2, 1), f32), cols, *pair, *args, *levels)


@pytest.mark.kernels
def test_the_compiled_grouped_sums_are_the_numpy_paths_bits_and_refuse_a_receiver_out_of_range(monkeypatch):
    from blendsynth.geometry.candidates import _add_rows

    k = kernels.get("_bp_kernel")
    if k is None:
        pytest.skip("the kernels are not built or are switched off")
    rng = np.random.default_rng(2)
    belief = (rng.random((9, 5)) * 10).astype(np.float32)
    rows, change = rng.integers(0, 9, 40), (rng.standard_normal((40, 5)) * 3).astype(np.float32)
    compiled = belief.copy()
    _add_rows(compiled, rows, change)
    monkeypatch.setattr(kernels, "ENABLED", False)
    numpy_path = belief.copy()
    _add_rows(numpy_path, rows, change)
    assert np.array_equal(compiled, numpy_path) and not np.array_equal(compiled, belief)
    with pytest.raises(ValueError, match="receiver out of range"):
        k.add_grouped(belief, change, np.r_[rows[:-1], 9], 5)


@pytest.mark.parametrize("nk, k, n_sets, block, rows, cols", CASES[:6])
def test_region_swaps_end_where_no_regions_swap_of_one_character_lowers_the_energy(nk, k, n_sets, block, rows, cols):
    from blendsynth.geometry.candidates import _energy

    rng = np.random.default_rng(nk * 7 + n_sets)
    edges, n = grid(rows, cols), rows * cols
    lists = region_lists(labelling(rng, n, nk, k, n_sets, block), edges, labelling(rng, n, nk, k, max(n_sets, 5), 1))
    unary = padded_unary(rng.random(lists.sets.shape[:2]) * 0.5, lists.count)
    alpha = 0.15
    got = region_swaps(unary, edges, lists, alpha)
    energy = _energy(unary, edges, lists.sets, alpha, got)
    assert energy <= _energy(unary, edges, lists.sets, alpha, np.zeros(n, dtype=np.int64))
    if nk == 1:  # a set of one character: a swap would be a whole flip, so every region keeps its own
        assert not got.any()
        return
    rows_ = np.arange(n)
    kept = (lists.sets[rows_, got][:, :, None] == lists.sets[rows_, 0][:, None, :]).sum(axis=(1, 2))
    assert (kept >= nk - 1).all()  # its set, or one character swapped
    for r in np.unique(lists.region):  # one label per region, and no region's swap lowers the energy
        mine = lists.region == r
        assert len(np.unique(got[mine])) == 1
        own = lists.sets[mine][0, 0]
        for m in range(int(lists.count[mine][0])):
            if np.isin(lists.sets[mine][0, m], own).sum() < nk - 1:
                continue
            moved = got.copy()
            moved[mine] = m
            assert _energy(unary, edges, lists.sets, alpha, moved) >= energy - 1e-9
    assert (got != 0).any()  # it moved


@pytest.mark.parametrize("nk, k, n_sets, block, rows, cols", CASES[:6])
def test_the_swap_labels_are_each_regions_own_set_and_its_real_sets_sharing_all_but_one_character(nk, k, n_sets, block, rows, cols):
    rng = np.random.default_rng(nk * 5 + n_sets)
    edges, n = grid(rows, cols), rows * cols
    lists = region_lists(labelling(rng, n, nk, k, n_sets, block), edges, labelling(rng, n, nk, k, max(n_sets, 5), 1))
    got = swap_labels(lists)
    for s in range(n):  # by the definition, label by label
        for m in range(lists.sets.shape[1]):
            shared = np.isin(lists.sets[s, m], lists.sets[s, 0]).sum()
            want = m == 0 or (nk > 1 and m < lists.count[s] and shared == nk - 1)
            assert got[s, m] == want, (s, m)
    assert got[:, 0].all() and (got[:, 1:].any() if nk > 1 else not got[:, 1:].any())
    # the swaps move only to those labels: the rest may cost anything
    unary = padded_unary(rng.random(lists.sets.shape[:2]) * 0.5, lists.count)
    moved = region_swaps(unary, edges, lists, 0.15)
    assert got[np.arange(n), moved].all()
    assert np.array_equal(region_swaps(np.where(got, unary, PADDING_COST), edges, lists, 0.15), moved)


def test_every_set_size_the_options_allow_runs_the_compiled_region_messages():
    from blendsynth.geometry.regions import REGION_LEVELS
    from blendsynth.options import MAX_SET_SIZE

    assert REGION_LEVELS >= MAX_SET_SIZE
    k = kernels.get("_bp_kernel")
    if k is None:
        pytest.skip("the kernels are not built or are switched off")
    f32 = np.float32
    levels = (np.zeros(2, np.int32), 1) * REGION_LEVELS
    count = np.ones(2, np.int64)
    with pytest.raises(ValueError, match=f"set size must be 1 to {REGION_LEVELS}"):  # the C's REGION_LEVELS is the module's
        nk = REGION_LEVELS + 1
        k.region_messages(
            np.zeros((1, 1), f32), np.zeros((1, 1), f32), np.array([0]), np.array([0]), count, np.zeros(nk + 1, f32), nk, 1, *levels
        )
