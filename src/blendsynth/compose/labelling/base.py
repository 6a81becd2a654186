"""The labelling's one interface: a ``LabelSearch`` takes what the labelling weighs
(``LabellingTask``) and the last solve's state, and returns a ``Labelling``."""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ...geometry.bp import BPResult
from ...log import Progress
from ...model import CharacterSet, PoolStats
from ..layout import Layout
from ..lock import Lock
from ..problem import Forms, Problem
from ..settings import Settings
from ..warm import Warm


def _silent(stage: str, fraction: float) -> None:
    pass


@dataclass(frozen=True)
class LabellingTask:
    """What the labelling weighs: the samples' problems and their unary costs, with what a
    strategy may need besides (the sculpt's forms and the sculpt, for the problems over other
    characters; a lock; labels imposed instead of solved)."""

    layout: Layout
    problem: Problem
    unary: np.ndarray  # (S, L) the costs of the problem's labels
    refitted: int  # how many samples' costs were fitted now (a warm solve: those an edit changed)
    forms: Forms
    target: np.ndarray  # (n, 3) the sculpt as composed
    locked: Lock | None = None
    vertex_labels: np.ndarray | None = None  # (n,) labels imposed instead of solved
    progress: Progress = _silent


@dataclass(frozen=True)
class Labelling:
    """The MAP labelling of the samples' MRF and the problems its weights are fitted to."""

    problem: Problem  # the problems the samples' weights are fitted to (pruned: each sample's chosen set)
    unary: np.ndarray  # (S, L) their labels' costs
    bp: BPResult  # how the search ran; ``bp.labels`` are labels of ``problem``
    start: str = "cold"  # "warm": belief propagation started from the last solve's messages
    warnings: tuple[str, ...] = ()
    pool: PoolStats | None = None  # what the rounds over the regions' lists did (``SolverReport.pool``)


class LabelSearch(ABC):
    """One way of finding the labelling (``label_search`` picks it from the options)."""

    def __init__(self, settings: Settings, characters: CharacterSet, threads: int):
        self.settings, self.characters, self.threads = settings, characters, threads

    @abstractmethod
    def solve(self, task: LabellingTask, warm: Warm | None) -> Labelling:
        """The labelling of ``task``; ``warm``: what the last solve left (None: a cold solve)."""


def on_iteration(progress: Progress) -> Callable[[int, int, float], None]:
    """Belief propagation's progress callback: its iteration of at most how many."""

    def report(it: int, most: int, energy: float) -> None:
        progress(f"compose: labelling, iteration {it} of at most {most}", 0.4 + 0.45 * it / max(1, most))

    return report


def not_converged(bp: BPResult) -> tuple[str, ...]:
    """The warning of a search that ran out of iterations (none otherwise)."""
    if bp.stop_reason != "max_iterations":
        return ()
    return (
        f"belief propagation did not converge in {bp.iterations} iterations; "
        "using the lowest-energy labelling seen (raise bp_iterations or lower alpha)",
    )
