"""The pruned search's second step, a pool of sets shared between neighbours (decision 016):
rounds of belief propagation in which every sample may take any set of the pool (``pool_of``:
the sets chosen, each sample's best own set, the sets between neighbours' different sets), each
round started from the last labelling and kept only where it lowers the energy; the rounds stop
when one gains less than ``POOL_RTOL`` (at most ``POOL_ROUNDS``). Per-sample lists alone ended
0.6-6% above the exhaustive search's energy; with the rounds, at or below it."""

from __future__ import annotations

import time

import numpy as np

from ...geometry.bp import LabelSpace
from ...geometry.candidates import POOL_ROUNDS, POOL_RTOL, PoolSpace, pool_bp, pool_energy, pool_index, pool_of
from ...model import PoolStats
from ..problem import Problem, over_characters
from ..unary import unary_costs
from .base import LabellingTask
from .pruned import Pick, PrunedLists


class SharedPool(PrunedLists):
    """The lists, then the shared pool's rounds."""

    def _improve(self, task: LabellingTask, pick: Pick, own: np.ndarray) -> Pick:
        n, edges, alpha = len(task.unary), task.layout.sampling.edges, self.settings.options.alpha
        rows = np.arange(n)
        best_own = own[rows, np.argmin(task.unary, axis=1)]
        costs = _PoolCosts(self, task)
        t0 = time.perf_counter()
        rounds = samples = weighed = sets = 0
        for r in range(POOL_ROUNDS):
            task.progress(f"compose: labelling, shared sets, round {r + 1} of at most {POOL_ROUNDS}", 0.7 + 0.15 * r / POOL_ROUNDS)
            pool = pool_of(pick.chosen, edges, best_own)
            u = costs.of(pool)
            start = pool_index(pool, pick.chosen)
            before = pool_energy(u, edges, pool, alpha, start)
            res = pool_bp(u, edges, pool, alpha, start, max_iterations=self.settings.options.bp_iterations)
            rounds, samples, weighed, sets = r + 1, samples + n, weighed + u.size, max(sets, len(pool))
            pick.add(res)
            gain = before - res.energy
            if gain > 1e-12 * abs(before):  # lower, beyond the rounding of fits made from other Gram blocks
                pick.chosen, pick.cost, pick.energy = pool[res.labels], u[rows, res.labels], res.energy
            if gain <= POOL_RTOL * abs(before):
                break
        pick.over = costs.over
        pick.pool = PoolStats(
            rounds=rounds, samples=samples, weighed=weighed, sets=sets, fitted=len(costs.fitted) * n, seconds=time.perf_counter() - t0
        )
        return pick

    def _chosen_problem(self, task: LabellingTask, pick: Pick) -> Problem:
        """The chosen sets' problems, taken from those over the pools' characters."""
        over = pick.over
        if over is None or over.cand is None:
            return super()._chosen_problem(task, pick)
        nk, rows = task.problem.space.set_size, np.arange(len(pick.chosen))
        idx = np.searchsorted(over.cand[0], pick.chosen)
        gram, linear = over.gram[rows[:, None, None], idx[:, :, None], idx[:, None, :]], over.linear[rows[:, None], idx]
        moving = None if over.moving is None else over.moving.over(idx)
        return Problem(
            gram=gram,
            linear=linear,
            constant=over.constant,
            moving=moving,
            space=LabelSpace(n_characters=nk, set_size=nk),
            cand=pick.chosen,
            shift=task.problem.shift,
        )


class _PoolCosts:
    """The unary costs of the pools' sets: the problems over the characters the pools use (grown
    as they need more), and each set's costs, fitted once (a set's fit does not depend on the
    pool it is in)."""

    def __init__(self, search: SharedPool, task: LabellingTask):
        self.search, self.task = search, task
        self.over: Problem | None = None
        self.chars: np.ndarray | None = None  # (C,) the characters ``over`` is over
        self.fitted: dict[tuple[int, ...], np.ndarray] = {}

    def of(self, pool: np.ndarray) -> np.ndarray:
        """(S, P) every sample's cost of every set of ``pool`` (P, n_k)."""
        over, chars = self._over(pool)
        keys = [tuple(c) for c in pool.tolist()]
        new = [i for i, key in enumerate(keys) if key not in self.fitted]
        if new:  # a set's fit does not depend on the pool it is in: only new sets are fitted
            space = PoolSpace(subsets=np.searchsorted(chars, pool[new]))
            costs = unary_costs(over.gram, over.linear, over.constant, space, threads=self.search.threads, transitions=over.moving)
            self.fitted.update(zip((keys[i] for i in new), costs.T))
        return np.stack([self.fitted[key] for key in keys], axis=1)

    def _over(self, pool: np.ndarray) -> tuple[Problem, np.ndarray]:
        """(the problems over every character of ``pool`` and of the earlier pools, those characters)."""
        over, known, task = self.over, self.chars, self.task
        if over is not None and known is not None and np.isin(pool, known).all():
            return over, known
        chars = np.unique(pool) if known is None else np.union1d(known, pool)
        every = np.tile(chars, (len(task.unary), 1))
        gram, linear, constant, moving = over_characters(task.layout, task.forms, task.target, task.problem.shift, every, shared=True)
        self.over = Problem(gram=gram, linear=linear, constant=constant, moving=moving, space=task.problem.space, cand=every)
        self.chars = chars
        return self.over, chars
