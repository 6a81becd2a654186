"""What one solve leaves for the next (a ``Composer`` with ``warm=True``: the same training set,
the same sampling), each step its own part, and the tests of what an edit changed."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..geometry.bp import BPResult
from ..geometry.interpolate import HarmonicInterpolator, Reseeded
from .problem import Forms, Moments, Problem

#: A warm solve whose sculpt changed the costs of more than this share of the samples (a new
#: sculpt, not an edit) starts belief propagation afresh (W1: an edit re-fits 9% of the
#: samples, a new sculpt all of them; from that far a warm start ended 0.2% higher and
#: took 1.5-3x the message updates of a fresh one).
WARM_START_SHARE = 0.5


@dataclass(frozen=True)
class SculptForms:
    """The sculpt's half of the forms, before the frame (``problem.Forms``' linear and constant)."""

    linear: np.ndarray  # (S, K)
    constant: np.ndarray  # (S,)


@dataclass(frozen=True)
class UnaryCache:
    """The unary step's: the forms (and pruned candidates) its costs were fitted to, and the costs."""

    linear: np.ndarray  # (S, K) the samples' forms, as the labelling weighed them
    constant: np.ndarray  # (S,)
    sets: np.ndarray | None  # (S, T) the pruned search's candidate characters
    unary: np.ndarray  # (S, L)


@dataclass(frozen=True)
class Warm:
    """What one solve leaves for the next: each step's own part."""

    forms: Moments | None  # when the transition term is on
    frame: np.ndarray | None  # the frame translation of the position term
    picked_at: np.ndarray | None  # the frame the pruned search picked its candidates at
    sculpt_forms: SculptForms
    unary: UnaryCache
    labelling: BPResult | None  # the sequential schedule's last state
    interpolation: HarmonicInterpolator | Reseeded | None


def changed(
    old_linear: np.ndarray, old_constant: np.ndarray, linear: np.ndarray, constant: np.ndarray, touched: np.ndarray | None
) -> np.ndarray:
    """(S,) bool: the samples whose forms differ from the old ones (or whose transition moments
    a warm solve recomputed, ``touched``)."""
    out = (old_linear != linear).any(axis=1) | (old_constant != constant)
    if touched is not None:
        out[touched] = True
    return out


def remade(prev: Warm, linear: np.ndarray, constant: np.ndarray, touched: np.ndarray | None) -> bool:
    """Whether the sculpt changed the forms of more than WARM_START_SHARE of the samples (a new
    sculpt or a broad edit, not a local one)."""
    moved = changed(prev.sculpt_forms.linear, prev.sculpt_forms.constant, linear, constant, touched)
    return int(moved.sum()) > WARM_START_SHARE * len(moved)


def unary_changed(cache: UnaryCache, problem: Problem, touched: np.ndarray | None) -> np.ndarray:
    """(S,) bool: the samples whose unary costs must be fitted again: their forms (or candidates,
    or transition moments) changed."""
    out = changed(cache.linear, cache.constant, problem.linear, problem.constant, touched)
    if problem.cand is not None and cache.sets is not None:  # a sample whose candidates changed is fitted again
        out |= (cache.sets != problem.cand).any(axis=1)
    return out


def cold_start(prev: Warm | None, refitted: int, n_samples: int) -> bool:
    """Whether belief propagation starts afresh: a cold solve, or a warm one that fitted more than
    WARM_START_SHARE of the samples again (a new sculpt: from far away a warm start ends higher
    and slower, decision 018)."""
    return prev is None or refitted > WARM_START_SHARE * n_samples


def left_by(forms: Forms, problem: Problem, unary: np.ndarray, bp: BPResult, interpolation: HarmonicInterpolator | Reseeded) -> Warm:
    """What a solve of ``forms``, weighing ``problem`` at ``unary`` with the labelling ``bp``
    (and interpolated by ``interpolation``), leaves for the next."""
    moments = (
        None if forms.moving is None or forms.edge_term is None else Moments(transitions=forms.moving, edge_target=forms.edge_term.target)
    )
    return Warm(
        forms=moments,
        frame=problem.shift,
        picked_at=problem.picked_at,
        sculpt_forms=SculptForms(linear=forms.linear, constant=forms.constant),
        unary=UnaryCache(linear=problem.linear, constant=problem.constant, sets=problem.cand, unary=unary),
        labelling=bp if bp.state is not None else None,
        interpolation=interpolation,
    )
