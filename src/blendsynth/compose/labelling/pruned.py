"""The pruned search's lists (decision 016): each sample weighs only the sets of its best-fitting
characters (``geometry.candidates``), with list belief propagation; the weights are then
fitted over each sample's chosen set alone. ``SharedPool`` (``pool.py``) adds its rounds."""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from ...errors import InputError
from ...geometry.bp import BPResult, LabelSpace
from ...geometry.candidates import candidate_sets
from ...geometry.regions import list_bp
from ...model import PoolStats
from ..problem import Problem, over_characters
from ..warm import Warm
from .base import Labelling, LabellingTask, LabelSearch, not_converged, on_iteration


@dataclass
class Pick:
    """Each sample's chosen set as the search's steps leave it, and what they did."""

    chosen: np.ndarray  # (S, n_k) character indices
    cost: np.ndarray  # (S,) their unary costs
    energy: float  # the labelling's
    energies: list[float]
    iterations: int
    updates: int  # message updates
    last: BPResult  # the last step's
    pool: PoolStats | None = None  # what the rounds over the regions' lists did (``SolverReport.pool``)

    def add(self, step: BPResult) -> None:
        """Count a later step's iterations (its energies after its start)."""
        self.energies += step.energies[1:]
        self.iterations, self.updates, self.last = self.iterations + step.iterations, self.updates + step.message_updates, step


class PrunedLists(LabelSearch):
    """Per-sample lists of candidate sets; no lock and no imposed labels."""

    def solve(self, task: LabellingTask, warm: Warm | None) -> Labelling:
        self._refuse(task)
        options, problem = self.settings.options, task.problem
        if problem.cand is None:
            raise ValueError("the pruned search needs each sample's candidate characters")
        bp = list_bp(
            task.unary,
            task.layout.sampling.edges,
            candidate_sets(problem.cand, options.set_size),
            problem.cand,
            options.alpha,
            max_iterations=options.bp_iterations,
            on_iteration=on_iteration(task.progress),
        )
        warnings = not_converged(bp)
        t0 = time.perf_counter()
        n, own = len(task.unary), candidate_sets(problem.cand, problem.space.set_size)  # (S, M, n_k) as character indices
        rows = np.arange(n)
        pick = Pick(
            chosen=own[rows, bp.labels],
            cost=task.unary[rows, bp.labels],
            energy=bp.energy,
            energies=list(bp.energies),
            iterations=bp.iterations,
            updates=bp.message_updates,
            last=bp,
        )
        pick = self._improve(task, pick, own)
        result = BPResult(
            labels=np.zeros(n, dtype=np.int64),
            energy=pick.energy,
            energies=pick.energies,
            iterations=pick.iterations,
            converged=pick.last.converged,
            stop_reason=pick.last.stop_reason,
            seconds=bp.seconds + time.perf_counter() - t0,
            message_updates=pick.updates,
        )
        problem = self._chosen_problem(task, pick)
        return Labelling(problem=problem, unary=pick.cost[:, None], bp=result, warnings=warnings, pool=pick.pool)

    def _refuse(self, task: LabellingTask) -> None:
        if task.locked is not None:
            raise InputError(
                f"{task.locked.where}: --lock needs the exhaustive label search ({self.settings.space.n_labels:,} sets "
                "here); pass --label-search exhaustive"
            )
        if task.vertex_labels is not None:
            raise InputError("vertex_labels (imposed candidate sets) need the exhaustive label search")

    def _improve(self, task: LabellingTask, pick: Pick, own: np.ndarray) -> Pick:
        """The labelling after the lists' (a later step's hook; ``own`` (S, M, n_k) each sample's sets)."""
        return pick

    def _chosen_problem(self, task: LabellingTask, pick: Pick) -> Problem:
        """The problems over each sample's chosen set alone (one label per sample)."""
        nk, shift = task.problem.space.set_size, task.problem.shift
        gram, linear, constant, moving = over_characters(task.layout, task.forms, task.target, shift, pick.chosen)
        return Problem(
            gram=gram,
            linear=linear,
            constant=constant,
            moving=moving,
            space=LabelSpace(n_characters=nk, set_size=nk),
            cand=pick.chosen,
            shift=shift,
        )
