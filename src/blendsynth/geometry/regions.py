"""The pruned search's shared sets with the region as the unit (decision 016, issue 39).

A labelling's regions are the connected runs of samples with one set. Every sample of a region
weighs the same list: its region's set, every n_k-subset of the characters of its set and a
neighbouring region's (what the boundary between them could become) and its samples' best sets
of their own lists. So a region can flip whole to a set only its boundary sees (what a list per
boundary sample could not do: commit d603f02), while the lists stay as long as a region's
boundaries, not as the whole labelling's (the shared pool weighed every set at every sample: its
cost grew with the library's boundaries, 1,900 sets at K = 50 on ICT identities).

``list_bp`` (the first step's) is belief propagation over each sample's own list, each sample a
region of its own; ``region_bp`` is the same loop over the regions' lists: the message from s to t at t's set q is the
least of min b_s + 2 alpha n_k and, for each o-subset of q, the minimum of b_s over s's labels
holding it + 2 alpha (n_k - o) (the lattice of ``LabelSpace.min_convolve``, one per region: the
o-subsets of its list's sets), O(M n_k^2) per message; compiled in ``_bp_kernel.region_messages``,
the same bits as numpy. ``region_swaps`` moves whole regions instead, each swapping one of its characters
(iterated conditional modes over the regions as nodes): each round's start, which its belief
propagation keeps unless it finds lower; belief propagation from the labelling settles above a
region's whole swap (a sample alone pays its boundary for it).
"""

from __future__ import annotations

from dataclasses import dataclass
from itertools import combinations

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from . import kernels
from .bp import BPResult, greedy_coloring
from .candidates import _directed, _ListMessages, _run, _update

#: The most sets a region's list holds (its parts in order: its set, the sets between it and its
#: neighbours, its and its neighbours' samples' best own sets, the sets chosen elsewhere), so a
#: sample's labels do not grow with the library.
LIST_SETS = 64
#: A padded label's unary cost (never chosen: above any real label's cost plus its smoothness).
PADDING_COST = 1e20


@dataclass(frozen=True)
class RegionLists:
    """Every sample's labels as its region's list (``region_lists``).

    region : (S,) each sample's region (a connected run of one set)
    sets : (S, M, n_k) its labels as sorted character sets, padded with copies of its first
    count : (S,) how many of them are real (the rest is padding)
    """

    region: np.ndarray
    sets: np.ndarray
    count: np.ndarray

    def index(self, chosen: np.ndarray) -> np.ndarray:
        """(S,) each sample's label that is its set ``chosen`` (S, n_k) (each must be in its list)."""
        hit = (self.sets == chosen[:, None, :]).all(axis=2)
        if not hit.any(axis=1).all():
            raise ValueError("a sample's set is not in its region's list")
        return hit.argmax(axis=1)


def _first_samples(region: np.ndarray) -> np.ndarray:
    """(R,) each region's first sample (``region`` (S,) every sample's region, 0..R-1): a region's
    samples share its list, so its list is its first sample's."""
    n = len(region)
    first = np.full(int(region.max()) + 1 if n else 0, n, dtype=np.int64)
    np.minimum.at(first, region, np.arange(n))
    return first


def regions_of(chosen: np.ndarray, edges: np.ndarray) -> np.ndarray:
    """(S,) the region of every sample: the connected runs of samples with one set ``chosen`` (S, n_k)."""
    n = len(chosen)
    edges = np.asarray(edges, dtype=np.int64).reshape(-1, 2)
    same = (chosen[edges[:, 0]] == chosen[edges[:, 1]]).all(axis=1)
    a, b = edges[same, 0], edges[same, 1]
    graph = coo_matrix((np.ones(len(a)), (a, b)), shape=(n, n))
    return connected_components(graph, directed=False)[1].astype(np.int64)


def region_lists(chosen: np.ndarray, edges: np.ndarray, best_own: np.ndarray) -> RegionLists:
    """Each region's list, in this order up to ``LIST_SETS``: its set, every n_k-subset of the
    characters of its set and a neighbouring region's, the best own sets ``best_own`` (S, n_k) of
    its samples and of its neighbouring regions' samples, the sets chosen anywhere, and the sets
    between its neighbours and theirs (decision 016: without the best sets and the sets chosen
    elsewhere ICT identities at K = 20 ended at 19.10 and 18.55 against the shared pool's 18.33;
    without the last, featured K = 50 at 133.46 against its 133.29). Every part is built for all
    regions at once, as one stream of (region, set) in list order (``_padded`` keeps each set's
    first place)."""
    n, nk = chosen.shape
    edges = np.asarray(edges, dtype=np.int64).reshape(-1, 2)
    region = regions_of(chosen, edges)
    first = _first_samples(region)
    n_regions = len(first)
    own = chosen[first]  # (R, n_k) each region's set
    pairs = _neighbours(region, edges, n_regions)[0]  # (P, 2) sorted: each region's neighbours in order
    between, of_pair = _between(own, pairs)  # the sets between each pair's two regions, pair by pair
    b_start, b_count = _runs(pairs[of_pair, 0], n_regions)
    mine, m_region = _best_sets(region, best_own)
    m_start, m_count = _runs(m_region, n_regions)
    near = _ragged(m_start[pairs[:, 1]], m_count[pairs[:, 1]])  # each neighbour's samples' best sets
    # the sets as places in one catalogue: the regions', the sets between them, the best own sets
    catalogue = np.concatenate([own, between, mine]).reshape(-1, nk)
    b0, m0 = n_regions, n_regions + len(between)
    sizes = np.bincount(region, minlength=n_regions)
    every = _first_places(np.argsort(-sizes, kind="stable"), catalogue)  # the sets chosen anywhere, widest-held first
    # the first LIST_SETS distinct sets chosen anywhere fill any list (at most as many as it
    # already holds are in it): the sets past them, and the last part, never reach a list then
    every = every[:LIST_SETS]
    parts = [
        (np.arange(n_regions), np.arange(n_regions)),
        (pairs[of_pair, 0], b0 + np.arange(len(between))),
        (m_region, m0 + np.arange(len(mine))),
        (np.repeat(pairs[:, 0], m_count[pairs[:, 1]]), m0 + near),
        (np.repeat(np.arange(n_regions), len(every)), np.tile(every, n_regions)),
    ]
    if len(every) < LIST_SETS:  # last: the sets between a neighbour and its own neighbours
        beyond = _ragged(b_start[pairs[:, 1]], b_count[pairs[:, 1]])
        parts.append((np.repeat(pairs[:, 0], b_count[pairs[:, 1]]), b0 + beyond))
    at = np.concatenate([p[0] for p in parts]).astype(np.int64)
    order = np.argsort(at, kind="stable")  # region by region, each in the parts' order
    return _padded(region, own, at[order], np.concatenate([p[1] for p in parts]).astype(np.int64)[order], catalogue)


def _neighbours(region: np.ndarray, edges: np.ndarray, n_regions: int) -> tuple[np.ndarray, np.ndarray]:
    """((P, 2) the pairs of neighbouring regions both ways, sorted (by region, then neighbour),
    (P,) how many sample edges join each pair)."""
    ra, rb = region[edges[:, 0]], region[edges[:, 1]]
    cross = ra != rb
    keys, weight = np.unique(np.concatenate([ra[cross] * n_regions + rb[cross], rb[cross] * n_regions + ra[cross]]), return_counts=True)
    return np.stack([keys // max(n_regions, 1), keys % max(n_regions, 1)], axis=1).astype(np.int64), weight


def _between(own: np.ndarray, pairs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(B, n_k) every n_k-subset of the characters of each pair's two sets ``own[pairs]``, in
    ``combinations`` order pair by pair, and (B,) the pair each is of."""
    nk = own.shape[1]
    both = np.sort(np.concatenate([own[pairs[:, 0]], own[pairs[:, 1]]], axis=1), axis=1)  # (P, 2 n_k)
    again = np.zeros(both.shape, dtype=bool)
    again[:, 1:] = both[:, 1:] == both[:, :-1]
    chars = np.sort(np.where(again, np.iinfo(np.int64).max, both), axis=1)  # the distinct characters first
    picks = np.array(list(combinations(range(2 * nk), nk)), dtype=np.int64).reshape(-1, nk)
    # the subsets of the first u positions, in the order combinations gives them
    pair, pick = np.nonzero(picks[None, :, -1] < (~again).sum(axis=1)[:, None])
    return chars[pair[:, None], picks[pick]], pair


def _best_sets(region: np.ndarray, best_own: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Each region's distinct best own sets, sorted (as ``np.unique(axis=0)``), region by region,
    and the region each is of."""
    order = np.lexsort((*best_own.T[::-1], region))
    rows, at = best_own[order], region[order]
    new = np.r_[True, (at[1:] != at[:-1]) | (rows[1:] != rows[:-1]).any(axis=1)] if len(at) else np.zeros(0, dtype=bool)
    return rows[new], at[new]


def _first_places(places: np.ndarray, catalogue: np.ndarray) -> np.ndarray:
    """The ``places`` (N,) in ``catalogue`` (C, n_k) without repeated sets, each at its first place."""
    _, first = np.unique(set_codes(catalogue[places]), return_index=True)
    return places[np.sort(first)]


def _runs(at: np.ndarray, n_regions: int) -> tuple[np.ndarray, np.ndarray]:
    """Where each region's run starts in ``at`` (sorted region ids) and how long it is."""
    return np.searchsorted(at, np.arange(n_regions)), np.bincount(at, minlength=n_regions)


def _ragged(starts: np.ndarray, counts: np.ndarray) -> np.ndarray:
    """The indices of the runs ``starts[i] : starts[i] + counts[i]``, one after another."""
    ends = np.cumsum(counts)
    return np.repeat(starts - ends + counts, counts) + np.arange(ends[-1] if len(ends) else 0)


def _padded(region: np.ndarray, own: np.ndarray, at: np.ndarray, places: np.ndarray, catalogue: np.ndarray) -> RegionLists:
    """The lists as (S, M, n_k) from the stream of sets ``catalogue[places]`` of regions ``at`` (L,)
    (sorted, each region's in its list's order, its own set first): each set at its first place
    in its region's, the first ``LIST_SETS``, padded with copies of the region's set."""
    n_regions = len(own)
    _, kind = np.unique(set_codes(catalogue), return_inverse=True)  # (C,) one id per distinct set
    key = at * (int(kind.max()) + 1 if len(kind) else 1) + kind.ravel()[places]  # (region, set): one integer
    order = np.argsort(key, kind="stable")
    dup = np.zeros(len(at), dtype=bool)
    dup[order[1:]] = key[order[1:]] == key[order[:-1]]  # a (region, set) already placed earlier
    at, places = at[~dup], places[~dup]
    rank = np.arange(len(at)) - np.searchsorted(at, at)  # place in its region's list
    keep = rank < LIST_SETS
    counts = np.bincount(at[keep], minlength=n_regions)
    m = int(counts.max()) if len(counts) else 1
    table = np.repeat(own[:, None, :], m, axis=1)
    table[at[keep], rank[keep]] = catalogue[places[keep]]
    return RegionLists(region=region, sets=table[region], count=counts[region])


def padded_unary(unary: np.ndarray, count: np.ndarray) -> np.ndarray:
    """``unary`` (S, M) with the padded labels at ``PADDING_COST``."""
    out = unary.copy()
    out[np.arange(out.shape[1])[None, :] >= count[:, None]] = PADDING_COST
    return out


def set_codes(sets: np.ndarray, base: int | None = None) -> np.ndarray:
    """Integer codes of sorted character sets (..., n_k), one per set (the sets' own order):
    sum c_i base^i, ``base`` above every character (default: the largest + 2)."""
    return _codes(sets, (int(sets.max()) + 2 if sets.size else 1) if base is None else base)


def _codes(sets: np.ndarray, base: int) -> np.ndarray:
    """Integer codes of sorted character sets (..., o): sum c_i base^i; where base^o passes 64-bit
    integers (sets of six of 1,448 characters or more), the sets' ranks in that order instead (the
    sums wrapped: two sets of six of 1,830 characters had one code, so the compiled messages took
    them as one set)."""
    o = sets.shape[-1]
    if base**o > np.iinfo(np.int64).max:  # last place first: the order of the sums
        _, rank = np.unique(sets.reshape(-1, o)[:, ::-1], axis=0, return_inverse=True)
        return rank.reshape(sets.shape[:-1]).astype(np.int64)
    powers = base ** np.arange(o, dtype=np.int64)
    out = np.zeros(sets.shape[:-1], dtype=np.int64)
    for i, power in enumerate(powers):  # a place at a time: a sum over a short last axis is slow
        out += sets[..., i].astype(np.int64) * power
    return out


#: The largest set size the compiled region messages take (``_bp_kernel.c``'s REGION_LEVELS: every
#: ``--set-size``; the sets of 4 to 6 ran the numpy path, most of such a job's time: decision 018).
REGION_LEVELS = 6
#: Up to this many o-subset codes (base^o) a level's ids are the codes themselves, above it their
#: ranks among the lists' (a sort): the compiled messages keep one float per id (256 KB).
DIRECT_IDS = 1 << 16


class _RegionMessages:
    """The directed messages of ``region_bp``. Per level o (1..n_k): every region's labels'
    o-subsets as ids shared by all regions (``ids`` (R, M, C(n_k, o)) int32, one id per o-subset,
    below ``size``), so the message from a sample of region a to one of region b finds b's
    labels' subsets among a's by id: no table per pair of regions."""

    def __init__(self, edges: np.ndarray, lists: RegionLists, alpha: float):
        self.src, self.dst, self.rev = _directed(edges)
        sets, region = lists.sets, lists.region
        _, m, nk = sets.shape
        self.nk, self.m, self.step = nk, m, np.float32(2.0 * alpha)
        first = _first_samples(region)
        table = sets[first]  # (R, M, n_k) each region's list
        self.region, self.counts = region.astype(np.int64), lists.count[first].astype(np.int64)
        self.region_src, self.region_dst = self.region[self.src], self.region[self.dst]
        base = int(sets.max()) + 2
        self.levels = []  # (o, ids (R, M, C), size)
        for o in range(1, nk + 1):
            picks = np.array(list(combinations(range(nk), o)), dtype=np.int64)
            codes = _codes(table[:, :, picks], base)  # (R, M, C)
            if base**o <= DIRECT_IDS:
                ids, size = codes, base**o
            else:
                uniq, ids = np.unique(codes, return_inverse=True)
                size = len(uniq)
            self.levels.append((o, np.ascontiguousarray(ids.reshape(codes.shape), dtype=np.int32), int(size)))
        self.kernel = kernels.get("_bp_kernel") if nk <= REGION_LEVELS else None  # the compiled loop: the same bits
        self.constants = np.array([self.step * (nk - o) for o in range(nk + 1)], dtype=np.float32)
        empty = (np.zeros(0, dtype=np.int32), 1)
        self.tables = [t for _, ids, size in self.levels for t in (ids, size)] + [t for _ in range(REGION_LEVELS - nk) for t in empty]

    def update(self, belief: np.ndarray, messages: np.ndarray, d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``_update``, compiled in one pass when the kernel is built (the same bits)."""
        if self.kernel is None or belief.dtype != np.float32 or messages.dtype != np.float32:
            return _update(self, belief, messages, d)
        change, moved = np.empty((len(d), self.m), dtype=np.float32), np.empty(len(d), dtype=np.float32)
        args = (self.src, self.dst, self.rev, change, moved, self.region, self.counts, self.constants, self.nk, self.m)
        self.kernel.region_update(belief, messages, np.ascontiguousarray(d, dtype=np.int64), *args, *self.tables)
        return change, moved

    def send(self, pre: np.ndarray, d: np.ndarray) -> np.ndarray:
        """(D, M) the messages ``d`` from ``pre`` (D, M), normalized to a minimum of 0."""
        pre = np.ascontiguousarray(pre, dtype=np.float32)
        rs, rd = self.region_src[d], self.region_dst[d]
        if self.kernel is not None:
            out = np.empty_like(pre)
            self.kernel.region_messages(pre, out, rs, rd, self.counts, self.constants, self.nk, self.m, *self.tables)
            return out
        if not len(d):
            return pre.copy()
        real = np.arange(self.m)[None, :] < self.counts[rs][:, None]
        pre = np.where(real, pre, np.float32(np.inf))  # the padded labels are copies: not senders
        rows = np.arange(len(d), dtype=np.int64)[:, None, None]
        out = np.repeat((pre.min(axis=1) + self.constants[0])[:, None], self.m, axis=1)  # nothing shared
        for o, ids, size in self.levels:
            # the minimum of pre over each (row, sender's subset id), then at each receiver subset's
            key = (rows * size + ids[rs]).ravel()
            order = np.argsort(key, kind="stable")
            at = np.r_[0, np.flatnonzero(np.diff(key[order])) + 1]
            keys, mins = key[order][at], np.minimum.reduceat(np.broadcast_to(pre[:, :, None], ids[rs].shape).ravel()[order], at)
            want = rows * size + ids[rd]
            hit = np.minimum(np.searchsorted(keys, want), len(keys) - 1)
            got = np.where(keys[hit] == want, mins[hit], np.float32(np.inf)).min(axis=2)
            np.minimum(out, got + self.constants[o], out=out)
        return out - out.min(axis=1, keepdims=True)


def list_bp(
    unary: np.ndarray, edges: np.ndarray, sets: np.ndarray, chars: np.ndarray, alpha: float, *, max_iterations: int = 60, on_iteration=None
) -> BPResult:
    """Min-sum belief propagation with a label list per node (sequential, in colour order): the
    pruned search's first step.

    unary : (S, M) each node's cost of each of its own labels
    edges : (E, 2) the graph
    sets : (S, M, n_k) each node's labels as character sets; chars : (S, T) its candidate
        characters (its labels are the n_k-subsets of them, in ``candidate_sets`` order)

    The message from s to t at t's label q is min over s's labels p of b_s(p) + alpha h(p, q),
    h = 2 (n_k - |p & q|): the least of min b_s + 2 alpha n_k and, for each o-subset of q's
    characters that s's labels also hold, their minimum of b_s + 2 alpha (n_k - o) (the lattice
    of ``LabelSpace.min_convolve``), O(M n_k^2) per message instead of M^2. Compiled, each node
    is a region of its own of ``region_bp``'s messages; without the kernel, the numpy lattice on
    each node's T characters (``candidates._ListMessages``: the region messages' numpy path
    sorts, slower than it); the same bits either way. One iteration visits the colours forward
    then backward; a node of the colour sends to all its neighbours, so each message sees its
    sender's newest belief; nodes whose incoming messages all moved by less than the tolerance
    stay clean. After every iteration the argmin-belief labelling is scored; at the end it is
    polished by iterated conditional modes; the lowest-energy labelling seen is returned.
    """
    n, m, nk = sets.shape
    if kernels.get("_bp_kernel") is None or nk > REGION_LEVELS:
        return _run(unary, edges, sets, lambda e: _ListMessages(e, sets, chars, alpha), alpha, max_iterations, on_iteration)
    lists = RegionLists(region=np.arange(n, dtype=np.int64), sets=sets, count=np.full(n, m, dtype=np.int64))
    return _run(unary, edges, sets, lambda e: _RegionMessages(e, lists, alpha), alpha, max_iterations, on_iteration)


def region_bp(
    unary: np.ndarray, edges: np.ndarray, lists: RegionLists, alpha: float, start: np.ndarray, *, max_iterations: int = 60
) -> BPResult:
    """``list_bp`` over the regions' lists ``lists`` (unary (S, M), padded labels at
    ``PADDING_COST``); ``start`` (S,) is kept unless BP finds lower."""
    return _run(unary, edges, lists.sets, lambda e: _RegionMessages(e, lists, alpha), alpha, max_iterations, start=start)


#: Sweeps of ``region_swaps`` at most (every region of a colour at once; it stops when none moves).
SWAP_SWEEPS = 50


def region_swaps(unary: np.ndarray, edges: np.ndarray, lists: RegionLists, alpha: float) -> np.ndarray:
    """(S,) labels of ``lists`` where each region, all its samples at once, has kept its set or
    swapped one of its characters for another (a set of its list that shares n_k - 1 of its
    characters): iterated conditional modes over the regions as nodes, from every region's own
    set (label 0). A region's cost of a label is its samples' ``unary`` (S, M) summed plus alpha
    times the set Hamming cost of each sample edge to a neighbouring region's current set; the
    regions of one colour of the regions' graph (no two of them neighbours) move together, each to
    its least cost, so every move lowers the energy and the end is a labelling no single region's
    swap lowers. Any set, not only a swap, lowers the energy further but merges a region whole
    into its neighbour's characters where both fit about as well (decision 016: a patch of the
    quality cases went to its neighbour); so sets of one character keep theirs (swapping their one
    character is such a move)."""
    edges = np.asarray(edges, dtype=np.int64).reshape(-1, 2)
    region, n, nk = lists.region, len(unary), lists.sets.shape[2]
    first = _first_samples(region)
    n_regions = len(first)
    if nk < 2 or not n_regions:
        return np.zeros(n, dtype=np.int64)
    table = lists.sets[first]  # (R, M, n_k): a region's samples share its list
    cost = np.zeros((n_regions, unary.shape[1]))
    np.add.at(cost, region, unary)
    cr, cm = np.nonzero(_swaps_of(table, lists.count[first]))  # each region's own set and its swaps, region by region
    pairs, weight = _neighbours(region, edges, n_regions)
    a, b = pairs[:, 0], pairs[:, 1]
    swaps = _Swaps(cr, cm, cost[cr, cm], table, (a, b, 2.0 * alpha * weight), n_regions)
    labels = np.zeros(n_regions, dtype=np.int64)
    for _ in range(SWAP_SWEEPS):
        if not swaps.sweep(labels):
            break
    return labels[region]


def swap_labels(lists: RegionLists) -> np.ndarray:
    """(S, M) the labels ``region_swaps`` may move a sample to: its region's own set (label 0)
    and the sets of its list that share n_k - 1 of its characters (with n_k = 1: label 0 only)."""
    first = _first_samples(lists.region)
    if lists.sets.shape[2] < 2:
        return np.arange(lists.sets.shape[1])[None, :] == np.zeros((len(lists.region), 1), dtype=np.int64)
    return _swaps_of(lists.sets[first], lists.count[first])[lists.region]


def _swaps_of(table: np.ndarray, count: np.ndarray) -> np.ndarray:
    """(R, M) each region's own set and the real sets of its list ``table`` (R, M, n_k) sharing
    n_k - 1 of its characters."""
    nk = table.shape[2]
    shared = (table[:, :, :, None] == table[:, :1, None, :]).sum(axis=(2, 3))  # characters shared with its own set
    return (shared >= nk - 1) & (np.arange(table.shape[1])[None, :] < count[:, None])


class _Swaps:
    """``region_swaps``' moves: its candidates (region ``cr``, label ``cm``; sorted by region, each
    region's own set among them) with their summed unary ``base``, and for every candidate the
    pairs (a, b, step) from its region, step alpha h per unit of Hamming distance of the pair's
    sample edges; colour by colour of the regions' graph (no two regions of one colour neighbours).
    A region is weighed again only after a neighbour moved (``dirty``): the same moves as weighing
    every region in every sweep."""

    def __init__(self, cr, cm, base, table, pairs, n_regions):
        self.a, self.b, self.step = pairs
        self.cr, self.cm, self.base, self.table = cr, cm, base, table
        counts = np.bincount(self.a, minlength=n_regions)  # ``a`` sorted: each region's pairs one run
        self.q_pair = _ragged(np.searchsorted(self.a, np.arange(n_regions))[cr], counts[cr])
        self.q_cand = np.repeat(np.arange(len(cr)), counts[cr])
        self.mine = table[cr[self.q_cand], cm[self.q_cand]]  # (Q, n_k) each (candidate, pair)'s candidate set
        colour = greedy_coloring(n_regions, np.stack([self.a, self.b], axis=1)[self.a < self.b])
        self.plan = [(np.flatnonzero(colour[cr] == c), np.flatnonzero(colour[cr[self.q_cand]] == c)) for c in np.unique(colour[cr])]
        self.dirty = np.ones(n_regions, dtype=bool)

    def sweep(self, labels: np.ndarray) -> bool:
        """One sweep over the colours, ``labels`` (R,) moved in place: each dirty region of a
        colour to its least cost (its candidates' summed unary plus the smoothness to its
        neighbours' current sets) where that is below its current label's. Whether any moved."""
        nk, moved = self.table.shape[2], False
        for ci, qi in self.plan:
            ci, qi = ci[self.dirty[self.cr[ci]]], qi[self.dirty[self.cr[self.q_cand[qi]]]]
            if not len(ci):
                continue
            pair, regions = self.q_pair[qi], self.cr[ci]
            theirs = self.table[self.b[pair], labels[self.b[pair]]]  # (Q, n_k) each neighbour's current set
            overlap = (self.mine[qi][:, :, None] == theirs[:, None, :]).sum(axis=(1, 2))
            local = self.base[ci] + np.bincount(
                np.searchsorted(ci, self.q_cand[qi]), weights=self.step[pair] * (nk - overlap), minlength=len(ci)
            )
            best = np.lexsort((local, regions))[np.r_[0, np.flatnonzero(np.diff(regions)) + 1]]  # each region's least
            better = local[best] < local[self.cm[ci] == labels[regions]]  # its current label is one candidate
            self.dirty[regions] = False
            if better.any():
                labels[regions[best[better]]], moved = self.cm[ci][best[better]], True
                went = np.zeros(len(labels), dtype=bool)
                went[regions[best[better]]] = True
                self.dirty[self.b[went[self.a]]] = True  # their neighbours weigh again
        return moved
