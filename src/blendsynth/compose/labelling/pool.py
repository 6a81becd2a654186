"""The pruned search's second step, the sets shared between neighbouring regions (decision 016):
rounds of belief propagation in which every sample of a region (a connected run of one set) may
take any set of its region's list (``geometry.regions``: its set, the sets between it and each
neighbouring region, its samples' best own sets), each round started from the last labelling
and kept only where it lowers the energy. Another round runs while the gain forecast from the
last rounds pays for its work in (sample, set) pairs (``POOL_GAIN``; at most ``POOL_ROUNDS``):
counts, not seconds, so the result does not depend on the machine's load. A (sample, set) fit is
made once over all rounds."""

from __future__ import annotations

import time

import numpy as np

from ...geometry.candidates import POOL_GAIN, POOL_ROUNDS, PoolSpace, _energy
from ...geometry.regions import PADDING_COST, RegionLists, padded_unary, region_bp, region_lists, set_codes
from ...model import PoolStats
from ..problem import over_characters
from ..unary import unary_costs
from .base import LabellingTask
from .pruned import Pick, PrunedLists


class SharedPool(PrunedLists):
    """The lists, then the rounds over the regions' lists."""

    def _improve(self, task: LabellingTask, pick: Pick, own: np.ndarray) -> Pick:
        n, edges, alpha = len(task.unary), task.layout.sampling.edges, self.settings.options.alpha
        rows = np.arange(n)
        best_own = own[rows, np.argmin(task.unary, axis=1)]
        costs = _RegionCosts(self, task)
        t0, stats = time.perf_counter(), dict(rounds=0, samples=0, weighed=0, sets=0)
        worth = _Worth(n)
        for r in range(POOL_ROUNDS):
            task.progress(f"compose: labelling, shared sets, round {r + 1} of at most {POOL_ROUNDS}", 0.7 + 0.15 * r / POOL_ROUNDS)
            lists = region_lists(pick.chosen, edges, best_own)
            fitted = costs.fitted
            u = costs.of(lists)
            start = lists.index(pick.chosen)
            before = _energy(u, np.asarray(edges).reshape(-1, 2), lists.sets, alpha, start)
            res = region_bp(u, edges, lists, alpha, start, max_iterations=self.settings.options.bp_iterations)
            weighed = int(lists.count.sum())
            stats.update(
                rounds=r + 1,
                samples=stats["samples"] + n,
                weighed=stats["weighed"] + weighed,
                sets=max(stats["sets"], int(lists.count.max())),
            )
            pick.add(res)
            gain = before - res.energy
            if gain > 1e-12 * abs(before):  # lower, beyond the rounding of fits made from other Gram blocks
                pick.chosen, pick.cost, pick.energy = lists.sets[rows, res.labels], u[rows, res.labels], res.energy
            if not worth.another(gain / abs(before) if before else 0.0, weighed + costs.fitted - fitted):
                break
        pick.pool = PoolStats(**stats, fitted=costs.fitted, seconds=time.perf_counter() - t0)
        return pick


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


class _RegionCosts:
    """The unary costs of the regions' lists: each (sample, set) fitted once over all rounds,
    over the Gram blocks of its region's characters."""

    def __init__(self, search: SharedPool, task: LabellingTask):
        self.search, self.task = search, task
        self.known: dict[tuple[int, ...], np.ndarray] = {}  # a set -> (S,) its fits (NaN: not yet)
        self.fitted = 0  # (sample, set) fits made

    def of(self, lists: RegionLists) -> np.ndarray:
        """(S, M) every sample's cost of every label of its list (padded labels: ``PADDING_COST``)."""
        sets = lists.sets
        n, m, nk = sets.shape
        codes = set_codes(sets)
        _, at, inv = np.unique(codes.ravel(), return_index=True, return_inverse=True)
        keys, inv = sets.reshape(-1, nk)[at], inv.reshape(n, m)
        blank = np.full(n, np.nan)
        table = np.stack([self.known.get(tuple(k), blank) for k in keys.tolist()])  # (U, S)
        cost = table[inv, np.arange(n)[:, None]]
        real = np.arange(m)[None, :] < lists.count[:, None]
        missing = np.isnan(cost) & real
        if missing.any():
            self._fit(lists, keys, inv, missing, table)
            cost = table[inv, np.arange(n)[:, None]]
            for i, key in enumerate(keys.tolist()):
                self.known[tuple(key)] = table[i]
        return padded_unary(np.where(real, cost, PADDING_COST), lists.count)

    def _fit(self, lists: RegionLists, keys: np.ndarray, inv: np.ndarray, missing: np.ndarray, table: np.ndarray) -> None:
        """Fit the ``missing`` (S, M) labels into ``table`` (U, S): per region, its samples that
        miss any, over the sets they miss, with Gram matrices over those sets' characters only
        (a region's list names a few of the library's characters: forming every sample's Gram
        over every character any list names grew as K squared)."""
        region, task = lists.region, self.task
        need = np.flatnonzero(missing.any(axis=1))
        for r in np.unique(region[need]).tolist():
            at = need[region[need] == r]
            ids = np.unique(inv[at][missing[at]])
            chars = np.unique(keys[ids])
            cand = np.broadcast_to(chars, (len(at), len(chars)))
            gram, linear, constant, moving = over_characters(task.layout, task.forms, task.target, task.problem.shift, cand, rows=at)
            space = PoolSpace(subsets=np.searchsorted(chars, keys[ids]))
            got = unary_costs(gram, linear, constant, space, threads=self.search.threads, transitions=moving)
            table[ids[:, None], at[None, :]] = got.T
            self.fitted += got.size
