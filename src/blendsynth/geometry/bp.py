"""MAP labelling of the composition MRF by loopy min-sum belief propagation.

Two schedules: ``sequential_bp`` (the default: colour-ordered forward and
backward passes that recompute only the messages whose inputs moved; about a
quarter of the message updates of the synchronous schedule for the same or a
lower energy, bench/bp_schedules.py) and ``min_sum_bp`` (synchronous and
damped, as 0.1 did; kept as ``bp_schedule = "synchronous"`` and as the
reference of the tests).

Labels are the n_k-subsets of the K training characters. The energy is

    E(l) = sum_s U[s, l_s] + alpha * sum_(s,t) h(l_s, l_t)

with h the Hamming distance between the two sets' indicator vectors,
``h(p, q) = 2 (n_k - |p & q|)``.

A message ``m(q) = min_p a(p) + alpha h(p, q)`` costs O(L^2) done naively. Here
it uses the structure of h: h only depends on the overlap o = |p & q|, and

    m(q) = min_o [ min_{T subset of q, |T| = o}  min_{p contains T} a(p) ] + 2 alpha (n_k - o)

(taking "p contains T" rather than "|p & q| = o" only adds candidates that
already appear at their own, cheaper, overlap). ``min_{p contains T} a(p)`` for
every o-subset T is one gather-and-min over a fixed index table, so a message
costs O(L * 2^n_k) — O(L n_k^2) for the usual n_k <= 3.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import cached_property
from typing import NamedTuple
from itertools import combinations
from math import comb

import numpy as np
import scipy.sparse as sp

from . import kernels

#: Relative change of the labelling energy that counts as "no change".
ENERGY_RTOL = 1e-7
#: BP stops as "stalled" when the best energy found improved by less than this
#: fraction over the last ``patience`` iterations (measured on a 25k-vertex
#: face: after ~20 iterations each further 10 bought < 0.3% energy and no
#: visible change of labels).
STALL_RTOL = 2e-3
#: The sequential schedule's iterations cost only the messages whose inputs
#: moved, so it can afford a 10x tighter stall test (measured on the quality
#: benchmark's cases, bench/bp_schedules.py: 2e-3 stopped 0.1-2.5% above the
#: energy the messages reach; 2e-4 is within 0.05% of 0 at the same cost).
SEQUENTIAL_STALL_RTOL = 2e-4
#: Below this many changed messages, their beliefs are updated by ``np.add.at``
#: (on warm re-solves, cheaper than building the incidence: decision 018).
_FEW_MESSAGES = 64
#: Messages are updated in column blocks of about this many bytes per (L, block)
#: array: small enough that a block's gathers stay in cache (decision 018), large
#: enough to amortise Python overhead.
_EDGE_CHUNK_BYTES = 1_500_000
#: Up to this many labels the Hamming distances of every pair are one (L, L)
#: int8 table (25 MB at most; 1.3 MB for W2's 1,140 labels), looked up instead
#: of intersecting two (m, K) membership rows per pair (decision 018).
HAMMING_TABLE_LABELS = 5000


@dataclass(frozen=True, eq=False)
class LabelSpace:
    """All n_k-subsets of K characters, with the index tables of the fast message.

    subsets : (L, n_k) int, sorted rows, in ``itertools.combinations`` order.
    """

    n_characters: int
    set_size: int

    @cached_property
    def subsets(self) -> np.ndarray:
        return np.array(list(combinations(range(self.n_characters), self.set_size)), dtype=np.int64)

    @property
    def n_labels(self) -> int:
        return comb(self.n_characters, self.set_size)

    @cached_property
    def membership(self) -> np.ndarray:
        """(L, K) bool: does label l contain character k."""
        m = np.zeros((self.n_labels, self.n_characters), dtype=bool)
        m[np.arange(self.n_labels)[:, None], self.subsets] = True
        return m

    @cached_property
    def _tables(self):
        """Index tables of the message (see ``min_convolve``).

        For o = 1..n_k-1, with the o-subsets T of the K characters:
        ``parents[o]`` (C(K,o), K-o): the (o+1)-subsets containing each T
        (for o = n_k-1: the labels containing it); ``children[o]`` (C(K,o), o):
        the (o-1)-subsets of T (for o >= 2); ``label_faces`` (L, n_k): the
        (n_k-1)-subsets of every label.
        """
        nk, k = self.set_size, self.n_characters
        ids = {o: {t: i for i, t in enumerate(combinations(range(k), o))} for o in range(1, nk + 1)}
        parents, children = {}, {}
        for o in range(1, nk):
            up = ids[o + 1]
            parents[o] = np.array([[up[tuple(sorted(t + (c,)))] for c in range(k) if c not in t] for t in ids[o]], dtype=np.int64)
            if o >= 2:
                children[o] = np.array([[ids[o - 1][s] for s in combinations(t, o - 1)] for t in ids[o]], dtype=np.int64)
        label_faces = None
        if nk >= 2:
            label_faces = np.array([[ids[nk - 1][s] for s in combinations(t, nk - 1)] for t in ids[nk]], dtype=np.int64)
        return parents, children, label_faces

    def label_of(self, sets: np.ndarray) -> np.ndarray:
        """Label ids of (m, n_k) character-index sets (in any order within a row)."""
        ids = {tuple(t): i for i, t in enumerate(self.subsets.tolist())}
        return np.array([ids[tuple(sorted(r))] for r in np.asarray(sets).tolist()], dtype=np.int64)

    @cached_property
    def hamming_table(self) -> np.ndarray | None:
        """(L, L) int8 h(p, q) of every pair (2 (n_k - |p & q|), the overlaps one matrix product),
        or None above ``HAMMING_TABLE_LABELS`` labels."""
        if self.n_labels > HAMMING_TABLE_LABELS:
            return None
        m = self.membership.astype(np.float32)
        return (2 * (self.set_size - np.rint(m @ m.T))).astype(np.int8)

    def hamming(self, p: np.ndarray, q: np.ndarray) -> np.ndarray:
        """Elementwise h(p, q) for arrays of label ids."""
        table = self.hamming_table
        if table is not None:
            return table[p, q].astype(np.int64)
        overlap = (self.membership[p] & self.membership[q]).sum(axis=-1)
        return 2 * (self.set_size - overlap)

    def min_convolve(self, a: np.ndarray, alpha: float) -> np.ndarray:
        """``m[q] = min_p a[p] + alpha h(p, q)`` for a label-major (L, B) array.

        With M_o(T) = min of a over the labels containing the o-subset T
        (computed top-down: M_o(T) = min over the (o+1)-subsets containing T),
        and P_o(T) = min(M_o(T) + 2 alpha (n_k - o), P_{o-1} of T's subsets)
        (bottom-up), the message is min(a(q), P_{n_k-1} over q's (n_k-1)-subsets,
        min(a) + 2 alpha n_k). Label-major so that every gather copies whole
        contiguous rows.
        """
        nk = self.set_size
        out = np.minimum(a, a.min(axis=0) + 2.0 * alpha * nk)
        if nk == 1:
            return out
        parents, children, label_faces = self._tables

        def gather_min(src, table):
            acc = src[table[:, 0]]
            for j in range(1, table.shape[1]):
                np.minimum(acc, src[table[:, j]], out=acc)
            return acc

        best = {nk - 1: gather_min(a, parents[nk - 1])}
        for o in range(nk - 2, 0, -1):
            best[o] = gather_min(best[o + 1], parents[o])
        p = best[1] + 2.0 * alpha * (nk - 1)
        for o in range(2, nk):
            p = np.minimum(best[o] + 2.0 * alpha * (nk - o), gather_min(p, children[o]))
        np.minimum(out, gather_min(p, label_faces), out=out)
        return out


def labelling_energy(unary: np.ndarray, edges: np.ndarray, space: LabelSpace, alpha: float, labels) -> float:
    """E(labels) of the MRF (see the module docstring)."""
    labels = np.asarray(labels)
    e = float(unary[np.arange(len(labels)), labels].sum())
    if len(edges):
        e += alpha * float(space.hamming(labels[edges[:, 0]], labels[edges[:, 1]]).sum())
    return e


@dataclass
class BPResult:
    """What belief propagation did.

    converged : messages settled, or the labelling energy stopped changing
    stop_reason : "converged", "stalled" (best energy improving by less than
        ``STALL_RTOL`` per ``patience`` iterations) or "max_iterations"
    labels : (S,) the lowest-energy labelling seen (never worse than the
        independent per-node minima, which are the iteration-0 labelling)
    energies : energy of the argmin-belief labelling after each iteration
        (index 0: independent per-node minima)
    """

    labels: np.ndarray
    energy: float
    energies: list[float] = field(default_factory=list)
    iterations: int = 0
    converged: bool = False
    stop_reason: str = ""
    seconds: float = 0.0
    state: dict | None = field(default=None, repr=False)  # sequential_bp's messages and beliefs, for a warm start
    message_updates: int = 0


class _Trace:
    """The labellings a BP run tried: their energies, the best one, and the stall test."""

    def __init__(self, energy, labels: np.ndarray, on_iteration=None):
        self._energy = energy
        self._on_iteration = on_iteration
        self.best_energy = energy(labels)
        self.best_labels = labels
        self.energies = [self.best_energy]
        self._best_history = [self.best_energy]

    def consider(self, labels: np.ndarray) -> float:
        """Keep ``labels`` if they are the lowest-energy labelling yet; returns their energy."""
        e = self._energy(labels)
        if e < self.best_energy:
            self.best_labels, self.best_energy = labels, e
        return e

    def add(self, labels: np.ndarray, iteration: int, most: int) -> float:
        """One iteration's labelling: recorded, reported, kept if best."""
        e = self.consider(labels)
        self.energies.append(e)
        self._best_history.append(self.best_energy)
        if self._on_iteration is not None:
            self._on_iteration(iteration, most, e)
        return e

    def stalled(self, patience: int, rtol: float) -> bool:
        """The best energy improved by less than ``rtol`` over the last ``patience`` iterations."""
        h = self._best_history
        return len(h) > patience and h[-patience - 1] - self.best_energy <= rtol * abs(self.best_energy)

    def result(self, iterations: int, converged: bool, stalled: bool, start: float, message_updates: int) -> BPResult:
        return BPResult(
            labels=self.best_labels,
            energy=self.best_energy,
            energies=self.energies,
            iterations=iterations,
            converged=bool(converged),
            stop_reason="converged" if converged else ("stalled" if stalled else "max_iterations"),
            seconds=time.perf_counter() - start,
            message_updates=message_updates,
        )


def min_sum_bp(
    unary: np.ndarray,
    edges: np.ndarray,
    space: LabelSpace,
    alpha: float,
    *,
    max_iterations: int = 60,
    damping: float = 0.5,
    tolerance: float = 1e-3,
    patience: int = 10,
    dtype=np.float32,
    on_iteration=None,
) -> BPResult:
    """Loopy min-sum BP with damping on an undirected graph.

    Parameters
    ----------
    unary : (S, L) float array, cost of each label at each node
    edges : (Es, 2) int array, undirected edges (each listed once)
    alpha : weight of the Hamming pairwise cost
    damping : new message = damping * old + (1 - damping) * update
    tolerance : converged when no message moved by more than
        ``tolerance * 2 alpha n_k`` (the largest pairwise cost) in one iteration
    patience : ... or when the energy of the argmin labelling has stayed within
        ``ENERGY_RTOL`` for this many iterations (on loopy graphs, and between
        tied labels, messages can keep circling by tiny amounts while the
        labelling's energy no longer changes)
    dtype : message precision (float32 halves memory and time; use float64 for
        exactness tests)
    on_iteration : optional callback(iteration, max_iterations, energy), for progress
    """
    start = time.perf_counter()
    unary = np.asarray(unary, dtype=np.float64)
    n_nodes, n_labels = unary.shape
    edges = np.asarray(edges, dtype=np.int64).reshape(-1, 2)
    ne = len(edges)
    src = np.concatenate([edges[:, 0], edges[:, 1]])
    dst = np.concatenate([edges[:, 1], edges[:, 0]])
    rev = np.concatenate([np.arange(ne) + ne, np.arange(ne)])  # column of the opposite message
    # (2E, S) incidence of receivers: beliefs = unary + messages @ inbox (faster than reduceat)
    inbox = sp.csr_matrix((np.ones(2 * ne, dtype=dtype), (np.arange(2 * ne), dst)), shape=(2 * ne, n_nodes))
    u = np.ascontiguousarray(unary.T, dtype=dtype)  # (L, S) label-major
    messages = np.zeros((n_labels, 2 * ne), dtype=dtype)

    def beliefs():
        return u + np.asarray(messages @ inbox) if ne else u.copy()

    def energy(lab):
        return labelling_energy(unary, edges, space, alpha, lab)

    trace = _Trace(energy, np.argmin(unary, axis=1), on_iteration)
    converged = ne == 0 or alpha == 0.0
    threshold = tolerance * 2.0 * alpha * space.set_size
    chunk = max(64, _EDGE_CHUNK_BYTES // (np.dtype(dtype).itemsize * n_labels))
    iterations = 0
    stable = 0
    stalled = False
    belief = beliefs()
    while not converged and iterations < max_iterations:
        iterations += 1
        new = np.empty_like(messages)
        for s in range(0, 2 * ne, chunk):
            sl = slice(s, s + chunk)
            m = space.min_convolve(np.take(belief, src[sl], axis=1) - np.take(messages, rev[sl], axis=1), alpha)
            m -= m.min(axis=0)
            new[:, sl] = m
        new -= messages
        change = float(np.abs(new).max())
        messages += (1.0 - damping) * new
        belief = beliefs()
        previous = trace.energies[-1]
        e = trace.add(np.argmin(belief, axis=0), iterations, max_iterations)
        stable = stable + 1 if abs(e - previous) <= ENERGY_RTOL * max(abs(e), 1e-30) else 0
        converged = change <= threshold or stable >= patience
        if not converged and trace.stalled(patience, STALL_RTOL):
            stalled = True
            break
    return trace.result(iterations, converged, stalled, start, 2 * ne * iterations)


def greedy_coloring(n_nodes: int, edges: np.ndarray) -> np.ndarray:
    """(n_nodes,) colours 0..C-1 with no edge joining two nodes of one colour.

    Largest-degree-first greedy: at most max degree + 1 colours (a resampled
    surface, degree ~6, takes 5-8).
    """
    edges = np.asarray(edges, dtype=np.int64).reshape(-1, 2)
    adj = sp.csr_matrix(
        (np.ones(2 * len(edges), dtype=np.int8), (np.r_[edges[:, 0], edges[:, 1]], np.r_[edges[:, 1], edges[:, 0]])),
        shape=(n_nodes, n_nodes),
    )
    indptr, indices = adj.indptr, adj.indices
    colour = np.full(n_nodes, -1, dtype=np.int64)
    for s in np.argsort(-np.diff(indptr), kind="stable").tolist():
        used = set(colour[indices[indptr[s] : indptr[s + 1]]].tolist())
        c = 0
        while c in used:
            c += 1
        colour[s] = c
    return colour


class ColourStep(NamedTuple):
    """One colour of the sequential schedule: its nodes, and the messages they receive from
    earlier colours, from later ones and from all, each with its (nodes x messages) incidence."""

    nodes: np.ndarray
    earlier: np.ndarray
    earlier_incidence: sp.csr_matrix
    later: np.ndarray
    later_incidence: sp.csr_matrix
    all_in: np.ndarray
    all_incidence: sp.csr_matrix


class BPGraph:
    """The sequential schedule of one graph (built once, reused by every solve on it).

    Nodes are coloured (``greedy_coloring``); directed messages are grouped by
    (pass, colour of the sender) so each group is one slice of the message
    array; per colour, the incidences that decode and polish labels.
    """

    def __init__(
        self, n_nodes: int, edges: np.ndarray, space: LabelSpace, alpha: float, dtype=np.float32, colouring: np.ndarray | None = None
    ):
        edges = np.asarray(edges, dtype=np.int64).reshape(-1, 2)
        ne = len(edges)
        colour = greedy_coloring(n_nodes, edges) if colouring is None else np.asarray(colouring)
        src = np.concatenate([edges[:, 0], edges[:, 1]])
        dst = np.concatenate([edges[:, 1], edges[:, 0]])
        forward = colour[src] < colour[dst]
        top = colour.max() if n_nodes else 0
        key = np.where(forward, colour[src], top + 1 + (top - colour[src]))
        order = np.argsort(key, kind="stable")
        src, dst, forward, key = src[order], dst[order], forward[order], key[order]
        position = np.empty(2 * ne, dtype=np.int64)
        position[order] = np.arange(2 * ne)
        self.src, self.dst = src, dst
        self.rev = position[(order + ne) % (2 * ne)]  # column of the opposite message
        bounds = np.flatnonzero(np.diff(key)) + 1
        self.groups = [slice(a, b) for a, b in zip(np.r_[0, bounds], np.r_[bounds, 2 * ne])] if ne else []
        self.group_pass = [int(not forward[g.start]) for g in self.groups]
        # each group's messages by receiver (stable: a receiver's in message order), so the
        # compiled path sums a receiver's deltas in the incidence product's order without a sort
        self.by_receiver = [np.argsort(dst[g], kind="stable") for g in self.groups]
        self.sends = np.zeros((2, n_nodes), dtype=bool)  # has messages in that pass
        self.sends[0, src[forward]] = True
        self.sends[1, src[~forward]] = True
        self.space, self.alpha = space, alpha
        table = space.hamming_table  # None above HAMMING_TABLE_LABELS: rows made when asked for
        self._hamming_rows = None if table is None else (alpha * table).astype(dtype)
        self.dtype = dtype
        self.steps = []
        for c in np.unique(colour):
            nodes = np.flatnonzero(colour == c)
            ein = np.flatnonzero((colour[dst] == c) & (colour[src] < c))
            lin = np.flatnonzero((colour[dst] == c) & (colour[src] > c))
            allin = np.flatnonzero(colour[dst] == c)
            self.steps.append(
                ColourStep(nodes, ein, self.incidence(ein, nodes), lin, self.incidence(lin, nodes), allin, self.incidence(allin, nodes))
            )

    def neighbour_cost(self, incidence: sp.csr_matrix, labels: np.ndarray) -> np.ndarray:
        """(receivers, L) ``incidence @ [alpha h(labels[i], q)]_i,q``: each receiver's pairwise cost of
        every label given its senders' ``labels``. Rows of the (L, L) table where there is one;
        above ``HAMMING_TABLE_LABELS`` the rows of the few distinct labels are made from the
        memberships (h is an exact small integer) and summed by count, so a large label space
        never holds L x L, nor messages x L, numbers."""
        if self._hamming_rows is not None:
            return np.asarray(incidence @ self._hamming_rows[labels])
        uniq, inv = np.unique(labels, return_inverse=True)
        m = self.space.membership
        overlap = m[uniq].astype(np.float32) @ m.T.astype(np.float32)  # exact: at most n_k
        rows = (self.alpha * (2 * (self.space.set_size - np.rint(overlap))).astype(np.int8)).astype(self.dtype)
        pick = sp.csr_matrix((np.ones(len(inv), dtype=self.dtype), (np.arange(len(inv)), inv.ravel())), shape=(len(inv), len(uniq)))
        return np.asarray((incidence @ pick) @ rows)

    def incidence(self, cols: np.ndarray, receivers: np.ndarray) -> sp.csr_matrix:
        """(receivers, cols): which of the messages ``cols`` each of the sorted ``receivers`` gets."""
        rows = np.searchsorted(receivers, self.dst[cols])
        return sp.csr_matrix((np.ones(len(cols), dtype=self.dtype), (rows, np.arange(len(cols)))), shape=(len(receivers), len(cols)))


def compiled_messages(space: LabelSpace, alpha: float, dtype):
    """``f(cols, src, rev, belief, m_all, delta, moved)``: the compiled message updates of
    ``sequential_bp`` for this label space (bit for bit its numpy path's), or None where
    they do not apply (not built, float64 messages, set size above 3)."""
    _bp_kernel = kernels.get("_bp_kernel")  # (the compiled _bp_kernel.c; None: numpy, the same bits)
    if _bp_kernel is None or np.dtype(dtype) != np.float32 or not 1 <= space.set_size <= 3:
        return None
    nk, k = space.set_size, space.n_characters
    parents, children, faces = space._tables
    empty = np.zeros(0, dtype=np.int64)
    tables = [
        np.ascontiguousarray(t, dtype=np.int64) if t is not None else empty
        for t in (parents.get(2), parents.get(1), children.get(2), faces)
    ]
    # the constants as numpy's float32 loops see them: 2 alpha (n_k - o) rounded to float32 once
    c_top, c_mid, c_low = (float(np.float32(2.0 * alpha * (nk - o))) for o in (0, 1, 2))
    n_labels = space.n_labels

    def run(cols, src, rev, belief, m_all, delta, moved):
        for arr in (belief, m_all, delta, moved):
            assert arr.dtype == np.float32 and arr.flags.c_contiguous
        _bp_kernel.messages(
            np.ascontiguousarray(cols, dtype=np.int64), src, rev, belief, m_all, delta, moved, *tables, n_labels, k, nk, c_top, c_mid, c_low
        )

    return run


def sequential_bp(
    unary: np.ndarray,
    edges: np.ndarray,
    space: LabelSpace,
    alpha: float,
    *,
    max_iterations: int = 60,
    tolerance: float = 1e-3,
    patience: int = 6,
    dtype=np.float32,
    stall_rtol: float = SEQUENTIAL_STALL_RTOL,
    graph: BPGraph | None = None,
    warm: BPResult | None = None,
    on_iteration=None,
) -> BPResult:
    """Loopy min-sum BP with a sequential schedule in colour order (BP-S).

    Nodes are ordered by colour (``greedy_coloring``); nodes of one colour
    share no edge, so each colour's messages are computed together and the
    result is exactly sequential BP under that node order (as in Kolmogorov's
    TRW-S, without its reweighting: measured, the reweighted version stopped
    at 1-2% higher energies on our labellings). One iteration is a forward
    pass (colours ascending: messages to later colours) and a backward pass
    (descending); each message sees its sender's newest belief, so no damping
    is needed. Only *dirty* senders recompute: a node is dirty when one of
    its incoming messages moved by more than ``tolerance * 2 alpha n_k`` since
    it last sent, so late iterations cost only where the labelling still moves.

    Labels: after each iteration the argmin of the beliefs; at the end the
    messages are also decoded in the forward order (each node choosing its
    best label given its earlier neighbours' choices and its later
    neighbours' messages), both candidates are polished by iterated
    conditional modes, and the lowest-energy labelling seen is returned.

    Stops as "converged" when no node is dirty, or as "stalled" when the best
    energy improved by less than ``stall_rtol`` over the last ``patience``
    iterations. ``graph`` (a ``BPGraph`` of these edges, dtype and alpha)
    saves building the schedule again; ``warm`` (a previous result on the same
    graph) starts from its messages, and only nodes whose unary moved by more
    than the threshold start dirty, so only messages downstream of them are
    recomputed.
    """
    start = time.perf_counter()
    unary = np.asarray(unary, dtype=np.float64)
    n_nodes, n_labels = unary.shape
    edges = np.asarray(edges, dtype=np.int64).reshape(-1, 2)
    ne = len(edges)

    def energy(lab):
        return labelling_energy(unary, edges, space, alpha, lab)

    trace = _Trace(energy, np.argmin(unary, axis=1), on_iteration)
    if ne == 0 or alpha == 0.0 or n_nodes == 0:
        return trace.result(0, True, False, start, 0)
    gr = BPGraph(n_nodes, edges, space, alpha, dtype) if graph is None else graph
    chunk = max(64, _EDGE_CHUNK_BYTES // (np.dtype(dtype).itemsize * n_labels))
    # node-major storage (rows of L labels): gathers and scatters of whole rows are
    # contiguous; each chunk is transposed to label-major only for the message's
    # own gathers over labels (faster gathers, and row scatters instead of column
    # add.at, which cost as much as the messages: decision 018)
    u = np.ascontiguousarray(unary, dtype=dtype)  # (S, L)
    # messages lie in [0, 2 alpha n_k]: below a few ulps of that, a change is rounding
    threshold = max(tolerance, 16 * float(np.finfo(dtype).eps)) * 2.0 * alpha * space.set_size
    # a node whose incoming messages (or unary) moved by more than the threshold
    # since it last sent is "dirty"; only dirty senders recompute their messages
    m_all, belief, dirty = _start(warm, unary, u, ne, threshold)
    kernel = compiled_messages(space, alpha, dtype)

    def send(gi: int, g: slice, pick: np.ndarray) -> int:
        return _send(gr, gi, g, pick, dirty, belief, m_all, space, alpha, threshold, chunk, kernel)

    iterations, converged, stalled, updates = _iterate(gr, trace, dirty, belief, send, max_iterations, patience, stall_rtol)
    # the last messages decoded in the forward order (each node given its earlier
    # neighbours' choices), then both candidates polished; the lowest energy wins
    for candidate in (_decode(gr, u, m_all), trace.best_labels):
        trace.consider(_polish(gr, u, candidate))
    result = trace.result(iterations, converged, stalled, start, updates)
    result.state = {"messages": m_all, "belief": belief, "u": u, "unary": unary}
    return result


def _iterate(
    gr: BPGraph,
    trace: _Trace,
    dirty: np.ndarray,
    belief: np.ndarray,
    send: Callable[[int, slice, np.ndarray], int],
    max_iterations: int,
    patience: int,
    stall_rtol: float,
) -> tuple[int, bool, bool, int]:
    """(iterations, converged, stalled, messages sent) of ``sequential_bp``'s passes: each
    group's dirty senders ``send`` in the schedule's order, the beliefs' argmin traced after
    each iteration, until no sender is dirty, the best energy stalls, or ``max_iterations``."""
    iterations, updates = 0, 0
    while iterations < max_iterations:
        iterations += 1
        for gi, (g, p) in enumerate(zip(gr.groups, gr.group_pass)):
            pick = np.flatnonzero(dirty[p, gr.src[g]])
            if len(pick):
                updates += send(gi, g, pick)
        trace.add(np.argmin(belief, axis=1), iterations, max_iterations)
        if not (dirty & gr.sends).any():
            return iterations, True, False, updates
        if trace.stalled(patience, stall_rtol):
            return iterations, False, True, updates
    return iterations, False, False, updates


def _start(warm: BPResult | None, unary: np.ndarray, u: np.ndarray, ne: int, threshold: float):
    """(messages, beliefs, dirty) to start from: a warm result's, with only the nodes whose
    unary moved by more than the threshold dirty, else zero messages and every node dirty.
    A node is dirty when its incoming messages (or unary) moved by more than the threshold
    since it last sent; only dirty senders recompute their messages."""
    n_nodes, n_labels = unary.shape
    state = None if warm is None else warm.state
    if state is not None and state["messages"].shape == (2 * ne, n_labels) and state["unary"].shape == unary.shape:
        moved = np.abs(unary - state["unary"]).max(axis=1) > threshold
        return state["messages"].copy(), state["belief"] + (u - state["u"]), np.repeat(moved[None, :], 2, axis=0)
    return np.zeros((2 * ne, n_labels), dtype=u.dtype), u.copy(), np.ones((2, n_nodes), dtype=bool)  # [forward, backward]


def _send(gr: BPGraph, gi: int, g: slice, pick, dirty, belief, m_all, space, alpha, threshold, chunk, kernel) -> int:
    """The messages ``pick`` of group ``gi`` (slice ``g`` of the message columns) sent again:
    their new values, the senders cleaned, the receivers that moved marked dirty and their
    beliefs updated in place. Returns how many messages were sent."""
    src, dst, rev = gr.src, gr.dst, gr.rev
    n_labels = belief.shape[1]
    cols = g.start + pick
    dirty[gr.group_pass[gi], src[cols]] = False
    delta = np.empty((len(cols), n_labels), dtype=belief.dtype)
    if kernel is not None:
        moved = np.empty(len(cols), dtype=belief.dtype)
        kernel(cols, src, rev, belief, m_all, delta, moved)
    else:
        for s in range(0, len(cols), chunk):
            c = cols[s : s + chunk]
            a = np.ascontiguousarray((belief[src[c]] - m_all[rev[c]]).T)  # (L, B) for the label gathers
            m = space.min_convolve(a, alpha)
            m -= m.min(axis=0)
            m = m.T
            np.subtract(m, m_all[c], out=delta[s : s + len(c)])
            m_all[c] = m
        moved = np.abs(delta).max(axis=1)
    dirty[:, dst[cols[moved > threshold]]] = True
    receivers_of = dst[cols]
    _bp_kernel = kernels.get("_bp_kernel") if kernel is not None else None  # (kernel given: it is loaded)
    if len(cols) <= _FEW_MESSAGES:  # a warm start's trickle: building an incidence costs more
        if _bp_kernel is not None:
            _bp_kernel.add_each(belief, delta, receivers_of, n_labels)
        else:
            np.add.at(belief, receivers_of, delta)
    elif _bp_kernel is not None:  # the incidence product's sums, in its order, without building it
        size = g.stop - g.start
        by_receiver = gr.by_receiver[gi]
        if len(pick) < size:  # the picked messages, still by receiver
            picked = np.zeros(size, dtype=bool)
            picked[pick] = True
            by_receiver = by_receiver[picked[by_receiver]]
        row_of = np.empty(size, dtype=np.int64)  # position in the group -> row of delta
        row_of[pick] = np.arange(len(pick))
        r = dst[g.start + by_receiver]
        first = np.flatnonzero(np.concatenate(([True], r[1:] != r[:-1])))
        _bp_kernel.accumulate(belief, delta, r[first], row_of[by_receiver], np.append(first, len(r)), n_labels)
    else:
        receivers = np.unique(receivers_of)
        belief[receivers] += np.asarray(gr.incidence(cols, receivers) @ delta)
    return len(cols)


def _decode(gr: BPGraph, u: np.ndarray, m_all: np.ndarray) -> np.ndarray:
    """Labels in the forward order given earlier choices and later messages."""
    lab = np.empty(len(u), dtype=np.int64)
    for st in gr.steps:
        nodes = st.nodes
        cost = u[nodes] + np.asarray(st.later_incidence @ m_all[st.later]) if len(st.later) else u[nodes].copy()
        if len(st.earlier):
            cost += gr.neighbour_cost(st.earlier_incidence, lab[gr.src[st.earlier]])
        lab[nodes] = np.argmin(cost, axis=1)
    return lab


def _polish(gr: BPGraph, u: np.ndarray, lab: np.ndarray, sweeps: int = 10) -> np.ndarray:
    """Iterated conditional modes by colour: each node takes its best label given
    all its neighbours' (exact coordinate descent; the energy never rises)."""
    lab = lab.copy()
    for _ in range(sweeps):
        changed = 0
        for st in gr.steps:
            nodes = st.nodes
            cost = u[nodes] + gr.neighbour_cost(st.all_incidence, lab[gr.src[st.all_in]])
            best = np.argmin(cost, axis=1)
            rows = np.arange(len(nodes))
            keep = cost[rows, lab[nodes]] <= cost[rows, best]
            best = np.where(keep, lab[nodes], best)
            changed += int((best != lab[nodes]).sum())
            lab[nodes] = best
        if not changed:
            break
    return lab
