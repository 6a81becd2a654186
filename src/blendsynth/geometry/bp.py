"""MAP labelling of the composition MRF by loopy min-sum belief propagation.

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
from dataclasses import dataclass, field
from functools import cached_property
from itertools import combinations
from math import comb

import numpy as np
import scipy.sparse as sp

#: Relative change of the labelling energy that counts as "no change".
ENERGY_RTOL = 1e-7
#: Rows of messages processed at once, to bound temporaries (rows x L x 2^n_k).
_EDGE_CHUNK_BYTES = 64_000_000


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
    def _tables(self) -> dict[int, tuple[np.ndarray, np.ndarray]]:
        """For overlap o: (labels containing each o-subset, o-subsets of each label)."""
        tables = {}
        labels = [tuple(s) for s in self.subsets.tolist()]
        for o in range(1, self.set_size):
            ids = {t: i for i, t in enumerate(combinations(range(self.n_characters), o))}
            sub_of_label = np.array([[ids[t] for t in combinations(p, o)] for p in labels], dtype=np.int64)
            containing = [[] for _ in ids]
            for lab, subs in enumerate(sub_of_label):
                for t in subs:
                    containing[t].append(lab)
            tables[o] = (np.array(containing, dtype=np.int64), sub_of_label)
        return tables

    def hamming(self, p: np.ndarray, q: np.ndarray) -> np.ndarray:
        """Elementwise h(p, q) for arrays of label ids."""
        overlap = (self.membership[p] & self.membership[q]).sum(axis=-1)
        return 2 * (self.set_size - overlap)

    def min_convolve(self, a: np.ndarray, alpha: float) -> np.ndarray:
        """``m[:, q] = min_p a[:, p] + alpha h(p, q)`` for a (B, L) array."""
        nk = self.set_size
        out = np.minimum(a, a.min(axis=1, keepdims=True) + 2.0 * alpha * nk)
        for o, (containing, sub_of_label) in self._tables.items():
            best_t = a[:, containing].min(axis=2)
            level = best_t[:, sub_of_label].min(axis=2)
            np.minimum(out, level + 2.0 * alpha * (nk - o), out=out)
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
    seconds: float = 0.0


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
    """
    start = time.perf_counter()
    unary = np.asarray(unary, dtype=np.float64)
    n_nodes, n_labels = unary.shape
    edges = np.asarray(edges, dtype=np.int64).reshape(-1, 2)
    ne = len(edges)
    src = np.concatenate([edges[:, 0], edges[:, 1]])
    dst = np.concatenate([edges[:, 1], edges[:, 0]])
    rev = np.concatenate([np.arange(ne) + ne, np.arange(ne)])
    inbox = sp.csr_matrix((np.ones(2 * ne, dtype=dtype), (dst, np.arange(2 * ne))), shape=(n_nodes, 2 * ne))
    u = unary.astype(dtype)
    messages = np.zeros((2 * ne, n_labels), dtype=dtype)

    def energy(lab):
        return labelling_energy(unary, edges, space, alpha, lab)

    labels = np.argmin(unary, axis=1)
    best_labels, best_energy = labels, energy(labels)
    energies = [best_energy]
    converged = ne == 0 or alpha == 0.0
    threshold = tolerance * 2.0 * alpha * space.set_size
    chunk = max(1, _EDGE_CHUNK_BYTES // (np.dtype(dtype).itemsize * n_labels * (2 ** space.set_size)))
    iterations = 0
    stable = 0
    while not converged and iterations < max_iterations:
        iterations += 1
        belief = u + inbox @ messages
        new = np.empty_like(messages)
        for s in range(0, 2 * ne, chunk):
            sl = slice(s, s + chunk)
            a = belief[src[sl]] - messages[rev[sl]]
            m = space.min_convolve(a, alpha)
            m -= m.min(axis=1, keepdims=True)
            new[sl] = m
        change = float(np.abs(new - messages).max())
        messages = damping * messages + (1.0 - damping) * new
        labels = np.argmin(u + inbox @ messages, axis=1)
        e = energy(labels)
        stable = stable + 1 if abs(e - energies[-1]) <= ENERGY_RTOL * max(abs(e), 1e-30) else 0
        energies.append(e)
        if e < best_energy:
            best_labels, best_energy = labels, e
        converged = change <= threshold or stable >= patience
    return BPResult(
        labels=best_labels,
        energy=best_energy,
        energies=energies,
        iterations=iterations,
        converged=bool(converged),
        seconds=time.perf_counter() - start,
    )
