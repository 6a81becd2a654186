"""The regions' lists and messages (geometry/regions.py) against the per-region implementation they
replaced (kept here as the reference): the same lists in the same order."""

from __future__ import annotations

from itertools import combinations

import numpy as np
import pytest

from blendsynth.geometry.regions import (
    LIST_SETS,
    RegionLists,
    region_lists,
    regions_of,
    set_codes,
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
    (3, 7000, 40, 2, 6, 7),  # characters far apart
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
    assert seen == {"one sample", "full", "last part"}
