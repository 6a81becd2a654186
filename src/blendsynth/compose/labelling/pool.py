"""The pruned search's second step, the sets shared between neighbouring regions (decision 016):
rounds of belief propagation in which every sample of a region (a connected run of one set) may
take any set of its region's list (``geometry.regions``: its set, the sets between it and each
neighbouring region, its samples' best own sets), each round started from the last labelling with
whole regions that swap one character where that lowers the energy (``region_swaps``), and its
belief propagation's labelling kept only where it is lower still; after a round whose belief
propagation found nothing lower than the swaps, the next round only swaps (and the one after it
propagates again). Another round runs while the gain forecast from the last rounds pays for its
work in (sample, set) pairs (``POOL_GAIN``; at most ``POOL_ROUNDS``): counts, not seconds, so the
result does not depend on the machine's load.
A (sample, set) fit is made once over the lists and all rounds."""

from __future__ import annotations

import time

import numpy as np

from ...geometry.candidates import POOL_GAIN, POOL_ROUNDS, PoolSpace, _energy
from ...geometry.bp import BPResult
from ...geometry.regions import PADDING_COST, RegionLists, region_bp, region_lists, region_swaps, set_codes, swap_labels
from ...model import PoolStats
from ..problem import over_characters
from ..settings import refuse_set_codes
from ..unary import unary_costs
from .base import LabellingTask
from .pruned import Pick, PrunedLists


class SharedPool(PrunedLists):
    """The lists, then the rounds over the regions' lists."""

    def _improve(self, task: LabellingTask, pick: Pick, own: np.ndarray) -> Pick:
        n, edges = len(task.unary), np.asarray(task.layout.sampling.edges, dtype=np.int64).reshape(-1, 2)
        rows = np.arange(n)
        best_own = own[rows, np.argmin(task.unary, axis=1)]
        costs = _RegionCosts(self, task)
        costs.seed(own, task.unary)  # the lists' fits: a fifth to a third of the first round's pairs
        t0, stats = time.perf_counter(), dict(rounds=0, propagated=0, samples=0, weighed=0, sets=0)
        worth, propagate = _Worth(n), True
        for r in range(POOL_ROUNDS):
            task.progress(f"compose: labelling, shared sets, round {r + 1} of at most {POOL_ROUNDS}", 0.7 + 0.15 * r / POOL_ROUNDS)
            lists = region_lists(pick.chosen, edges, best_own)
            fitted = costs.fitted
            only = None if propagate else swap_labels(lists)  # the swaps' sets alone: nothing else is weighed
            u = costs.of(lists, only)
            before = _energy(u, edges, lists.sets, self.settings.options.alpha, lists.index(pick.chosen))
            labels, energy, bp, propagate = self._round(u, edges, lists, propagate)
            weighed = int(lists.count.sum()) if only is None else int(only.sum())
            stats.update(
                rounds=r + 1,
                propagated=stats["propagated"] + (bp is not None),
                samples=stats["samples"] + n,
                weighed=stats["weighed"] + weighed,
                sets=max(stats["sets"], int(lists.count.max())),
            )
            if bp is not None:  # a round that only swapped leaves the last propagation's iterations, energies and stop
                pick.add(bp)
            gain = before - energy
            if gain > 1e-12 * abs(before):  # lower, beyond the rounding of fits made from other Gram blocks
                pick.chosen, pick.cost, pick.energy = lists.sets[rows, labels], u[rows, labels], energy
            if not worth.another(gain / abs(before) if before else 0.0, weighed + costs.fitted - fitted):
                break
        pick.pool = PoolStats(**stats, fitted=costs.fitted, seconds=time.perf_counter() - t0)
        return pick

    def _round(
        self, u: np.ndarray, edges: np.ndarray, lists: RegionLists, propagate: bool
    ) -> tuple[np.ndarray, float, BPResult | None, bool]:
        """One round from the labelling (every sample's label 0, its region's set): the regions'
        swaps, then, when ``propagate``, belief propagation from them; (the round's labels, their
        energy, its belief propagation or None, whether the next round propagates). After a round
        whose belief propagation ended no lower than its swaps, the next round only swaps,
        weighing and fitting only the swaps' sets, and the one after propagates again (decision
        016: on the benchmark's faces it never ends lower; on ICT identities at K = 20 it did in
        the third round, not in the second, which swapping only from then on missed)."""
        alpha = self.settings.options.alpha
        swapped = region_swaps(u, edges, lists, alpha)  # no higher than the start: BP keeps it unless it finds lower
        e = _energy(u, edges, lists.sets, alpha, swapped)
        if not propagate:
            return swapped, e, None, True
        res = region_bp(u, edges, lists, alpha, swapped, max_iterations=self.settings.options.bp_iterations)
        return res.labels, res.energy, res, res.energy < e


class _Worth:
    """Whether another round pays (deterministic: counts, never seconds, so the result does not
    depend on the machine's load). A round's work is the (sample, set) pairs it weighs and the fits
    it makes, per sample; the next round's gain is forecast from the last two (the rounds' gains
    shrink about geometrically where they stop paying: anny K = 50 1.4e-2, 4.7e-3, 1.9e-3, 1.1e-3)
    and another round runs only while that forecast is at least ``POOL_GAIN`` per unit of work."""

    def __init__(self, n_samples: int):
        self.n = max(n_samples, 1)
        self.last: float | None = None  # the last round's gain

    def another(self, gain: float, work: int) -> bool:
        """After a round that gained ``gain`` (relative to the energy) for ``work`` pairs and fits."""
        forecast = gain if self.last is None or self.last <= 0.0 else gain * min(1.0, gain / self.last)
        self.last = gain
        return forecast > POOL_GAIN * work / self.n


#: Gram entries (samples x T^2) formed per call of the rounds' fits: 16 MB, and their forms.
_FIT_ENTRIES = 2_000_000


class _RegionCosts:
    """The unary costs of the regions' lists: each (sample, set) costed once over the whole search,
    the first step's lists' own costs (``seed``) or a round's fit from the Gram block of the set's
    own characters at the sample; both are kept as sorted keys (set id * S + sample) and their
    costs, nothing per set the lists name but do not fit."""

    def __init__(self, search: SharedPool, task: LabellingTask):
        self.search, self.task = search, task
        self.n_samples, k = task.forms.linear.shape
        self.base = k + 1
        self.codes = np.empty(0, dtype=np.int64)  # sorted codes of the sets seen
        self.ids = np.empty(0, dtype=np.int64)  # and their ids (in the order first seen)
        self.keys = np.empty(0, dtype=np.int64)  # the fits made, sorted: set id * S + sample
        self.costs = np.empty(0)  # and their costs
        self.fitted = 0  # (sample, set) fits made

    def seed(self, sets: np.ndarray, unary: np.ndarray) -> None:
        """Keep the fits the first step's lists made, before the first round (it replaces what is
        kept): every sample's sets ``sets`` (S, M, n_k) at their costs ``unary`` (S, M), so the
        rounds fit only the sets those lists did not weigh (one cost per (sample, set) over the
        whole search, whichever Gram block it came from; not counted in ``fitted``)."""
        n, m, nk = sets.shape
        self._check(nk)
        codes = set_codes(sets.reshape(-1, nk), self.base)
        keys, first = np.unique(self._set_ids(codes) * n + np.repeat(np.arange(n), m), return_index=True)
        self.keys, self.costs = keys, np.asarray(unary, dtype=float).reshape(-1)[first]

    def _check(self, nk: int) -> None:
        """Refuse sets whose codes 64-bit integers do not hold (``settings.refuse_set_codes``)."""
        refuse_set_codes(self.base - 1, nk)

    def of(self, lists: RegionLists, only: np.ndarray | None = None) -> np.ndarray:
        """(S, M) every sample's cost of every label of its list (padded labels: ``PADDING_COST``);
        ``only`` (S, M): of those labels alone (the others at ``PADDING_COST``, never fitted)."""
        sets = lists.sets
        n, m, nk = sets.shape
        self._check(nk)
        real = np.arange(m)[None, :] < lists.count[:, None]
        if only is not None:
            real = real & only
        wanted = sets[real]  # (P, n_k) the real labels' sets, sample by sample
        keys = self._set_ids(set_codes(wanted, self.base)) * n + np.nonzero(real)[0]
        order = np.argsort(keys)  # searched in order: the kept keys are then read in order too
        keys = keys[order]
        at = np.minimum(np.searchsorted(self.keys, keys), max(len(self.keys) - 1, 0))
        known = self.keys[at] == keys if len(self.keys) else np.zeros(len(keys), dtype=bool)
        if not known.all():
            missing = np.flatnonzero(~known)
            first = missing[np.r_[True, keys[missing[1:]] != keys[missing[:-1]]]]  # each new key once, sorted
            self._fit(keys[first], wanted[order[first]])
            at = np.searchsorted(self.keys, keys)
        found = np.empty(len(keys))
        found[order] = self.costs[at]
        cost = np.full((n, m), PADDING_COST)
        cost[real] = found
        return cost

    def _set_ids(self, codes: np.ndarray) -> np.ndarray:
        """Each set's id (its code ``codes`` first seen in this or an earlier round: the next id)."""
        u, inv = np.unique(codes, return_inverse=True)
        at = np.minimum(np.searchsorted(self.codes, u), max(len(self.codes) - 1, 0))
        fresh = u[self.codes[at] != u] if len(self.codes) else u
        if fresh.size:
            codes, ids = np.r_[self.codes, fresh], np.r_[self.ids, len(self.ids) + np.arange(len(fresh))]
            order = np.argsort(codes, kind="stable")
            self.codes, self.ids = codes[order], ids[order]
        return self.ids[np.searchsorted(self.codes, u)][inv]

    def _fit(self, keys: np.ndarray, sets: np.ndarray) -> None:
        """Fit the (sample, set) pairs ``keys`` (sorted, unique; ``sets`` (P, n_k) their sets) into
        the kept fits: each sample's Gram block over the characters of the sets it misses (a
        region's list names a few of the library's characters), the samples with as many of them
        together (one call per count, in chunks of ``_FIT_ENTRIES``: a Python loop over the
        regions cost more than the fits), then each pair's fit from its sample's block."""
        n, k = self.n_samples, self.base - 1
        samples = keys % n
        pair_chars = samples[:, None] * k + sets  # (sample, character) codes
        held = np.unique(pair_chars)  # each sample's characters, sorted, one run per sample
        first = np.r_[0, np.flatnonzero(np.diff(held // k)) + 1]
        who, width = held[first] // k, np.diff(np.r_[first, len(held)])
        at = np.searchsorted(who, samples)  # each pair's sample among ``who``
        local = np.searchsorted(held, pair_chars) - first[at][:, None]  # its set in its sample's characters
        by = width[at] * len(who) + at  # the pairs by their sample's width, then sample
        order = np.argsort(by, kind="stable")
        by = by[order]
        costs = np.empty(len(keys))
        slot = np.empty(len(who), dtype=np.int64)
        for t in np.unique(width).tolist():
            group = np.flatnonzero(width == t)
            step = max(1, _FIT_ENTRIES // (t * t))
            for a in range(0, len(group), step):
                part = group[a : a + step]
                slot[part] = np.arange(len(part))
                lo, hi = np.searchsorted(by, [t * len(who) + part[0], t * len(who) + part[-1] + 1])
                mine = order[lo:hi]
                costs[mine] = self._fit_block(who[part], held[first[part][:, None] + np.arange(t)] % k, slot[at[mine]], local[mine])
        merged = np.r_[self.keys, keys]
        order = np.argsort(merged, kind="stable")
        self.keys, self.costs = merged[order], np.r_[self.costs, costs][order]
        self.fitted += len(keys)

    def _fit_block(self, rows: np.ndarray, chars: np.ndarray, owner: np.ndarray, local: np.ndarray) -> np.ndarray:
        """(P,) the fits of the pairs of sample ``rows[owner[i]]`` and the set ``chars[owner[i]][local[i]]``,
        from the samples' problems over their characters ``chars`` (len(rows), T)."""
        task = self.task
        gram, linear, constant, moving = over_characters(task.layout, task.forms, task.target, task.problem.shift, chars, rows=rows)
        g = gram[owner[:, None, None], local[:, :, None], local[:, None, :]]
        moving = None if moving is None else moving.at(owner, local)
        one = PoolSpace(subsets=np.arange(local.shape[1])[None, :])  # each pair's one set, in its own characters
        got = unary_costs(g, linear[owner[:, None], local], constant[owner], one, threads=self.search.threads, transitions=moving)
        return got[:, 0]
