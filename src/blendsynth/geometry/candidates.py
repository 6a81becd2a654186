"""Per-sample candidate sets and belief propagation over them (studio libraries).

With K training characters every n_k-subset is a label: C(K, 3) is 120 at
K = 10 but 19,600 at K = 50 and 1.3 million at K = 200, and both the per-sample
fits and belief propagation's label tables grow with it (at K = 50 past what a
workstation holds: decision 016). The model stays the paper's; only the search is pruned, as
large-label MRFs are (per-node label lists):

- ``candidate_characters``: each sample keeps the ``T`` characters that fit it
  best alone, ranked on its costs added to its neighbours' (so neighbours
  keep mostly the same characters and can agree on a set);
- ``candidate_sets``: its labels are the n_k-subsets of those, C(T, n_k) of them
  (56 for T = 8, n_k = 3), fitted exactly as the exhaustive search fits every set;
- ``regions.list_bp``: min-sum belief propagation with each node's own label list; the
  cost between two neighbours' labels is the same set Hamming distance
  (2 (n_k - |p & q|)), never as a labels x labels table (its loop, ``_run``, and its
  numpy messages, ``_ListMessages``, are here).

Memory and time are then linear in the number of samples and edges and in K
only through the (S, K) single-character costs.
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from dataclasses import dataclass
from itertools import combinations

import numpy as np

from . import kernels
from .bp import BPResult, greedy_coloring

#: Characters kept per sample: C(8, 3) = 56 candidate sets, whatever K: on procedural faces
#: (K = 10-20) the labelling energy stays within about 1% of the exhaustive search's, at a
#: cost that does not grow with K (decision 018 has the figures).
CANDIDATE_CHARACTERS = 8
#: Above this many labels (C(K, n_k)) the search is pruned by default: C(20, 3) = 1,140. Up to
#: K = 20 the exhaustive search is the exact model's minimum at the same or less time than the
#: pruned search with its shared pool on the libraries whose labelling has many boundaries
#: (issue 39, decision 016: featured faces and ICT identities at K = 20, energies 0.01% / 1.4%
#: lower, and the quality cases at K = 16 / 20); from K = 30 it is the slower. K <= 15 results
#: are as they were. The timings are in decision 018.
EXHAUSTIVE_LABELS = 1140
#: Rounds of the region search (``regions``) after the list search, at most (decision 016).
POOL_ROUNDS = 4
#: Another round runs while its forecast gain (relative to the energy: the last round's, times its
#: ratio to the one before when the gains shrink) is at least this per (sample, set) pair the last
#: round weighed or fitted, per sample: a round of 64 sets and 20 new fits per sample must forecast
#: 1.7e-3 of the energy (decision 016: anny's rounds 3-4 gain 1e-3, ICT's 2-4e-2). Counts, not
#: seconds: the result does not depend on the machine's load (a rule on seconds did).
POOL_GAIN = 2e-5
#: Message changes below this (times 2 alpha n_k) leave a node clean, as in ``sequential_bp``.
MESSAGE_TOLERANCE = 1e-3
#: Stop when the best energy improved by less than this (relative) over ``PATIENCE`` iterations.
STALL_RTOL = 1e-6
PATIENCE = 6


def use_pruned(search: str, n_labels: int) -> bool:
    """Whether the label search is pruned: "pruned", "exhaustive", or "auto" (above EXHAUSTIVE_LABELS)."""
    return search == "pruned" or (search == "auto" and n_labels > EXHAUSTIVE_LABELS)


def candidate_characters(single: np.ndarray, edges: np.ndarray, count: int) -> np.ndarray:
    """(S, T) each sample's ``count`` best characters, best first.

    single : (S, K) each sample's misfit with all its weight on one character
    edges : (E, 2) the sample graph: a sample ranks on its cost plus its neighbours'
    """
    single = np.asarray(single, dtype=np.float64)
    n, k = single.shape
    count = min(count, k)
    ranked = single.copy()
    if len(edges):
        np.add.at(ranked, edges[:, 0], single[edges[:, 1]])
        np.add.at(ranked, edges[:, 1], single[edges[:, 0]])
    part = np.argpartition(ranked, count - 1, axis=1)[:, :count] if count < k else np.tile(np.arange(k), (n, 1))
    order = np.argsort(np.take_along_axis(ranked, part, axis=1), axis=1, kind="stable")
    return np.take_along_axis(part, order, axis=1)


#: Features (entries x T x 3) gathered at once in ``SubGram.block``, and (u^2 / 8 at a site) in
#: ``SubGram.shared``: 16 MB.
_BLOCK_PRODUCTS = 32768 * 64


def _by_width(count: np.ndarray, t: int) -> Iterator[np.ndarray]:
    """The rows of ``SubGram.block`` in parts of about as many sites ``count`` (within a factor
    of sqrt 2: the padding to a part's most stays small), each part's features at most
    ``_BLOCK_PRODUCTS``."""
    order = np.argsort(count, kind="stable")
    bins = np.ceil(2.0 * np.log2(np.maximum(count[order], 1)))
    edges = np.r_[0, np.flatnonzero(np.diff(bins)) + 1, len(order)]
    for lo, hi in zip(edges[:-1], edges[1:]):
        step = max(1, _BLOCK_PRODUCTS // max(1, 3 * t * int(count[order[hi - 1]])))
        for a in range(lo, hi, step):
            yield order[a : min(a + step, hi)]


class SubGram:
    """The samples' Gram matrices sum_terms (1 / scale) op F^T F without the (S, K, K) array:
    their diagonals, and the (S, T, T) blocks of any T characters per sample.

    bases, ops, scales : the descriptor terms' bases, their (S, m) region operators and scales;
    ``positions`` = (mass (S,), means (S, K, 3)) and ``penalty`` (S, K) (a region mask's
    diagonal) are added when set.
    """

    def __init__(self, bases, ops, scales):
        self.terms = []
        self.ops = [op.tocsc() for op in ops]  # column slices, for ``shared``
        self.n_samples = ops[0].shape[0]
        for b, op, sc in zip(bases, ops, scales):
            coo = op.tocsr().tocoo()
            order = np.lexsort((coo.col, coo.row))
            row = coo.row[order].astype(np.int64)
            starts = np.searchsorted(row, np.arange(self.n_samples + 1))  # each sample's run of entries
            self.terms.append((row, starts, coo.col[order], coo.data[order], np.ascontiguousarray(b.features), 1.0 / sc))
        self.positions = None
        self.penalty = None

    def diagonal(self) -> np.ndarray:
        """(S, K) the diagonals (the position term and the penalty are added by their owners)."""
        out: float | np.ndarray = 0.0  # 0.0 + the first term: its dtype (as a Python float is weak)
        for rows, _, cols, vals, feats, weight in self.terms:
            sq = np.einsum("kmc,kmc->mk", feats, feats)  # (m, K)
            out = out + weight * np.stack(
                [np.bincount(rows, weights=vals * sq[cols, j], minlength=self.n_samples) for j in range(feats.shape[0])], axis=1
            )
        assert isinstance(out, np.ndarray), "a SubGram has a term at least (its n_samples is ops[0]'s)"
        return out

    def block(self, cand: np.ndarray, rows: np.ndarray | None = None) -> np.ndarray:
        """(S, T, T) each sample's Gram matrix over its characters ``cand`` (S, T); with ``rows``
        (a sample may repeat, each time with other characters), the Gram matrix of sample
        ``rows[i]`` over ``cand[i]`` (cand (len(rows), T)).

        Per sample, G = A^T (v A) with A (3 W, T) its characters' features at the W sites its
        operator reads (v their weights; rows padded to the most sites with weight 0): one
        batched product over all its sites, not a (T, T) product per site summed after."""
        s, t = cand.shape
        at = np.arange(s) if rows is None else np.asarray(rows)
        out = np.zeros((s, t, t))
        for _, starts, cols, vals, feats, weight in self.terms:
            count = starts[at + 1] - starts[at]
            sites = feats.reshape(-1, 3)  # (K m, 3): character k's site c at k m + c
            for part in _by_width(count, t):
                w = np.arange(count[part[-1]])[None, :]
                real = w < count[part, None]
                e = np.where(real, starts[at[part], None] + w, 0)  # (b, W) each row's entries
                f = sites.take(cand[part, :, None] * feats.shape[1] + cols[e][:, None, :], axis=0)  # (b, T, W, 3)
                v = np.where(real, weight * vals[e], 0.0)[:, None, :, None]
                fa = f.reshape(len(e), t, -1)
                out[part] += np.matmul(fa, (f * v).reshape(len(e), t, -1).transpose(0, 2, 1))
        return self._finish(out, cand, rows)

    def shared(self, chars: np.ndarray) -> np.ndarray:
        """(S, u, u) every sample's Gram matrix over the same characters ``chars`` (u,): each
        site's products formed once, summed over the regions by the operators (as
        ``aggregate_gram``), instead of once per region entry as ``block``."""
        u = len(chars)
        out = np.zeros((self.n_samples, u * u))
        for op, (_, _, _, _, feats, weight) in zip(self.ops, self.terms):
            f = feats[chars]  # (u, m, 3)
            step = max(1, _BLOCK_PRODUCTS // (8 * u * u))
            for a in range(0, f.shape[1], step):
                g = np.ascontiguousarray(f[:, a : a + step].transpose(1, 0, 2))  # (sites, u, 3)
                out += op[:, a : a + step] @ (weight * np.matmul(g, g.transpose(0, 2, 1)).reshape(-1, u * u))
        return self._finish(out.reshape(-1, u, u), np.broadcast_to(chars, (self.n_samples, u)))

    def _finish(self, out: np.ndarray, cand: np.ndarray, rows: np.ndarray | None = None) -> np.ndarray:
        """The blocks with the position term and the penalty added (when set); ``rows``: the
        samples they are of (None: all)."""
        s, t = cand.shape
        idx = np.arange(s) if rows is None else rows
        if self.positions is not None:
            mass, means = self.positions
            m = means[idx[:, None], cand]
            out += mass[idx][:, None, None] * np.matmul(m, m.transpose(0, 2, 1))
        if self.penalty is not None:
            d = np.arange(t)
            out[:, d, d] += self.penalty[idx[:, None], cand]
        return out


def candidate_sets(chars: np.ndarray, set_size: int) -> np.ndarray:
    """(S, M, n_k) every n_k-subset of each sample's candidate characters, as sorted
    character indices (M = C(T, n_k), the same order of subsets for every sample)."""
    t = chars.shape[1]
    local = np.array(list(combinations(range(t), min(set_size, t))), dtype=np.int64)  # (M, n_k)
    return np.sort(chars[:, local], axis=2)


class _LocalLattice:
    """The message's tables over one node's T candidate characters (the lattice of ``LabelSpace``,
    local): for every o-subset of the T (o < n_k), the labels containing it; for n_k-subsets,
    the label itself. Labels are the n_k-subsets of range(T) in ``combinations`` order."""

    def __init__(self, t: int, set_size: int):
        self.t, self.nk = t, set_size
        labels = list(combinations(range(t), set_size))
        self.index = {c: i for i, c in enumerate(labels)}
        self.containing = {}  # o -> ({o-subset: id}, (C(T, o), C(T - o, n_k - o)) ids of the labels containing it)
        for o in range(1, set_size):
            subs = list(combinations(range(t), o))
            table = np.array([[i for i, lab in enumerate(labels) if set(sub) <= set(lab)] for sub in subs], dtype=np.int64)
            self.containing[o] = ({sub: j for j, sub in enumerate(subs)}, table)

    def sub_id(self, local: np.ndarray, o: int) -> np.ndarray:
        """Ids of the o-subsets ``local`` (..., o) of sorted local indices (-1: absent, the padding id)."""
        ids = self.containing[o][0] if o < self.nk else self.index
        lut = np.full((self.t + 1,) * o, len(ids), dtype=np.int64)
        for sub, j in ids.items():
            lut[sub] = j
        safe = np.where(local < 0, self.t, local)
        return lut[tuple(safe[..., q] for q in range(o))]


def _directed(edges: np.ndarray):
    """(src, dst, rev) of the messages over ``edges`` both ways: column e is s -> t, e + E is t -> s."""
    ne = len(edges)
    return np.r_[edges[:, 0], edges[:, 1]], np.r_[edges[:, 1], edges[:, 0]], np.r_[np.arange(ne, 2 * ne), np.arange(ne)]


class _ListMessages:
    """The directed messages of ``regions.list_bp`` on the numpy path (no kernel built), over
    ``edges`` (both ways: column e is s -> t, column e + E is t -> s) and, per message,
    receiver label and o, the ids of the o-subsets of the receiver label's characters that the
    sender also has (its ``_LocalLattice`` ids; the padding id where the sender lacks one)."""

    def __init__(self, edges: np.ndarray, sets: np.ndarray, chars: np.ndarray, alpha: float):
        n, m, nk = sets.shape
        t = chars.shape[1]
        ne = len(edges)
        self.src, self.dst, self.rev = _directed(edges)
        self.lattice = _LocalLattice(t, nk)
        self.nk, self.m = nk, m
        self.step = np.float32(2.0 * alpha)
        n_chars = int(chars.max()) + 1 if chars.size else 1
        # each receiver label's characters as the sender's local indices (-1: the sender lacks it)
        rank = np.full((n, n_chars), -1, dtype=np.int64)
        rank[np.arange(n)[:, None], chars] = np.arange(t)
        self.sub_ids = {}
        for o in range(1, nk + 1):
            picks = np.array(list(combinations(range(nk), o)), dtype=np.int64)  # which of q's positions
            local = rank[self.src[:, None, None], sets[self.dst][:, :, picks].reshape(2 * ne, m, -1)].reshape(2 * ne, m, len(picks), o)
            local = np.where((local < 0).any(axis=-1, keepdims=True), -1, np.sort(local, axis=-1))
            self.sub_ids[o] = self.lattice.sub_id(local, o).astype(np.int32)  # (2E, M, C(n_k, o))

    def update(self, belief: np.ndarray, messages: np.ndarray, d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``_update``: the messages ``d`` sent into ``messages``, their changes and largest changes."""
        return _update(self, belief, messages, d)

    def send(self, pre: np.ndarray, d: np.ndarray) -> np.ndarray:
        """(D, M) the messages ``d``, from ``pre`` (D, M): each sender's belief without the
        receiver's message; normalized to a minimum of 0."""
        nk, m, step = self.nk, self.m, self.step
        out = np.repeat((pre.min(axis=1) + step * nk)[:, None], m, axis=1)  # nothing shared
        for o in range(1, nk + 1):
            if o < nk:
                _, table = self.lattice.containing[o]
                mins = pre[:, table].min(axis=2)  # (D, C(T, o)): min over the labels containing each o-subset
            else:
                mins = pre
            mins = np.concatenate([mins, np.full((len(d), 1), np.float32(np.inf), np.float32)], axis=1)  # the padding id
            flat = self.sub_ids[o][d] + (np.arange(len(d), dtype=np.int64) * mins.shape[1])[:, None, None]
            got = mins.ravel()[flat].min(axis=2)  # (D, M)
            np.minimum(out, got + step * (nk - o), out=out)
        return out - out.min(axis=1, keepdims=True)


@dataclass(frozen=True, eq=False)
class PoolSpace:
    """A label space of the given sets (the unary step's view: ``subsets``, ``set_size``, ``n_labels``).

    subsets : (P, n_k) sorted character indices (local to the characters the fits are over)
    """

    subsets: np.ndarray

    @property
    def set_size(self) -> int:
        return self.subsets.shape[1]

    @property
    def n_labels(self) -> int:
        return len(self.subsets)


def _run(unary, edges, sets, make_messages, alpha: float, max_iterations: int, on_iteration=None, start=None) -> BPResult:
    """The sequential loop of ``regions.list_bp`` and ``regions.region_bp``: ``make_messages(edges)`` makes the message
    object (src, dst, rev, send); ``start`` (S,) a labelling to keep if nothing beats it."""
    t0 = time.perf_counter()
    unary = np.asarray(unary, dtype=np.float64)
    n, m = unary.shape
    nk = sets.shape[2]
    edges = np.asarray(edges, dtype=np.int64).reshape(-1, 2)
    energy = lambda lab: _energy(unary, edges, sets, alpha, lab)  # noqa: E731
    labels = np.argmin(unary, axis=1)
    best, best_e = labels, energy(labels)
    energies, history = [best_e], [best_e]
    # the start is compared only at the end: BP's own progress decides its stall test
    start_e = None if start is None else energy(start)

    def or_start(labels, e):
        return (start, start_e) if start_e is not None and start_e < e else (labels, e)

    if not len(edges) or alpha == 0.0:
        labels, e = or_start(best, best_e)
        return BPResult(
            labels=labels, energy=e, energies=energies, converged=True, stop_reason="converged", seconds=time.perf_counter() - t0
        )
    g = make_messages(edges)
    messages = np.zeros((len(g.src), m), dtype=np.float32)
    belief = unary.astype(np.float32).copy()
    colour = greedy_coloring(n, edges)
    colours = np.unique(colour)
    by_colour = {int(c): np.flatnonzero(colour[g.src] == c) for c in colours}
    dirty = np.ones(n, dtype=bool)
    tol = MESSAGE_TOLERANCE * 2.0 * alpha * nk
    updates, it, converged = 0, 0, False

    for it in range(1, max_iterations + 1):
        updates += _sweep(g, colours, by_colour, dirty, belief, messages, tol)
        labels = np.argmin(belief, axis=1)
        e = energy(labels)
        energies.append(e)
        if e < best_e:
            best, best_e = labels, e
        history.append(best_e)
        if on_iteration is not None:
            on_iteration(it, max_iterations, e)
        if not dirty.any():
            converged = True
            break
        if len(history) > PATIENCE and history[-PATIENCE - 1] - best_e <= STALL_RTOL * abs(best_e):
            break
    polished = _icm(best, unary, edges, sets, alpha, colours, colour)
    pe = energy(polished)
    if pe < best_e:
        best, best_e = polished, pe
    best, best_e = or_start(best, best_e)
    return _result(best, best_e, energies, it, max_iterations, converged, updates, t0)


def _result(
    labels: np.ndarray, e: float, energies: list[float], it: int, max_iterations: int, converged: bool, updates: int, t0: float
) -> BPResult:
    """``_run``'s result after ``it`` iterations: stalled when it stopped early without converging."""
    stalled = not converged and it < max_iterations
    return BPResult(
        labels=labels,
        energy=e,
        energies=energies,
        iterations=it,
        converged=converged or stalled,
        stop_reason="converged" if converged else ("stalled" if stalled else "max_iterations"),
        seconds=time.perf_counter() - t0,
        message_updates=updates,
    )


def _sweep(g, colours: np.ndarray, by_colour: dict[int, np.ndarray], dirty, belief, messages, tol: float) -> int:
    """One iteration of ``_run``: the colours forward then backward, each colour's dirty senders
    sending to all their neighbours (``g.update``), the beliefs, messages and dirty flags updated
    in place; returns how many messages were sent."""
    src, dst = g.src, g.dst
    updates = 0
    for order in (colours, colours[::-1]):
        for c in order:
            d = by_colour[int(c)]
            d = d[dirty[src[d]]]
            if not d.size:
                continue
            change, moved = g.update(belief, messages, d)
            _add_rows(belief, dst[d], change)
            dirty[src[d]] = False
            dirty[dst[d[moved > tol]]] = True
            updates += d.size
    return updates


def _update(g, belief: np.ndarray, messages: np.ndarray, d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The messages ``d`` sent from the senders' beliefs without the receivers' messages
    (``g.send``) into ``messages`` in place; returns their changes (D, M) and each one's largest
    (D,)."""
    new = g.send(belief[g.src[d]] - messages[g.rev[d]], d)
    change = new - messages[d]
    messages[d] = new
    return change, np.abs(change).max(axis=1)


def _add_rows(belief: np.ndarray, rows: np.ndarray, change: np.ndarray) -> None:
    """belief[rows[i]] += change[i], each receiver's changes first summed from zero in message
    order (float32 compiled: ``_bp_kernel.add_grouped``, the same bits)."""
    kernel = kernels.get("_bp_kernel") if belief.dtype == np.float32 else None
    if kernel is not None:
        kernel.add_grouped(
            belief, np.ascontiguousarray(change, dtype=np.float32), np.ascontiguousarray(rows, dtype=np.int64), belief.shape[1]
        )
        return
    order = np.argsort(rows, kind="stable")
    to = rows[order]
    first = np.r_[0, np.flatnonzero(np.diff(to)) + 1]
    bounds = np.r_[first, len(to)]
    total = change[order[first]]  # rank 0: 0 + the first change is the change
    rank = np.arange(len(to)) - np.repeat(first, np.diff(bounds))
    group = np.repeat(np.arange(len(first)), np.diff(bounds))
    for r in range(1, int(rank.max()) + 1 if len(rank) else 0):
        at = rank == r
        total[group[at]] += change[order[at]]
    belief[to[first]] += total


def _energy(unary, edges, sets, alpha, labels) -> float:
    """E(labels) over the lists: the chosen labels' unary plus alpha times the set Hamming cost of every edge."""
    e = float(unary[np.arange(len(labels)), labels].sum())
    if len(edges):
        chosen = sets[np.arange(len(labels)), labels]  # (S, n_k)
        a, b = chosen[edges[:, 0]], chosen[edges[:, 1]]
        overlap = sum(int(np.count_nonzero(a[:, i] == b[:, j])) for i in range(a.shape[1]) for j in range(b.shape[1]))
        e += alpha * float(2 * (sets.shape[2] * len(edges) - overlap))
    return e


def _icm(
    labels: np.ndarray, unary: np.ndarray, edges: np.ndarray, sets: np.ndarray, alpha: float, colours, colour, sweeps: int = 4
) -> np.ndarray:
    """Iterated conditional modes, one colour at a time (a colour's nodes share no edge); each
    colour's nodes, their edges and their labels' sets gathered once for all sweeps."""
    labels = labels.copy()
    n, m, nk = sets.shape
    sets = sets.astype(np.min_scalar_type(int(sets.max()) if sets.size else 0))  # characters compared in the fewest bytes
    plan = [_icm_colour(c, colour, edges, sets) for c in colours]
    for _ in range(sweeps):
        changed = False
        for nodes, sides in plan:
            local = unary[nodes].copy()
            for rows, theirs_at, mine in sides:
                theirs = sets[theirs_at, labels[theirs_at]]  # (E', n_k) the neighbour's set
                overlap = np.zeros(mine.shape[:2], dtype=np.int64)
                for i in range(nk):  # |mine & theirs| of sorted distinct sets, one pair of places at a time
                    for j in range(nk):
                        overlap += mine[:, :, i] == theirs[:, None, j]
                np.add.at(local, rows, alpha * 2.0 * (nk - overlap))
            new = np.argmin(local, axis=1)
            if (new != labels[nodes]).any():
                changed = True
                labels[nodes] = new
        if not changed:
            break
    return labels


def _icm_colour(c, colour: np.ndarray, edges: np.ndarray, sets: np.ndarray):
    """A colour's nodes and, per side of the edges, the rows of its nodes, the neighbours and the
    nodes' every label (E', M, n_k)."""
    nodes = np.flatnonzero(colour == c)
    index = np.full(len(colour), -1)
    index[nodes] = np.arange(len(nodes))
    sides = []
    for a, b in ((0, 1), (1, 0)):
        e = np.flatnonzero(index[edges[:, a]] >= 0)
        sides.append((index[edges[e, a]], edges[e, b], sets[edges[e, a]]))
    return nodes, sides
