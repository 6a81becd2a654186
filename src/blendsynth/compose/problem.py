"""The sculpt's half of the composition: its forms (``sculpt_forms``: the descriptor terms, every
sample's linear and constant parts, the transition term) and the problems the labelling weighs
(``restrict``: over every character, or the pruned search's over each sample's candidates;
``over_characters``: over any characters per sample, at a frame)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ..geometry.bp import LabelSpace
from ..geometry.candidates import CANDIDATE_CHARACTERS, candidate_characters
from ..geometry.descriptors import DescriptorTerm, aggregate_target, target_terms
from ..geometry.frame import framed
from ..geometry.topology import Topology
from ..geometry.transitions import moments, reduce_forms, regions_touched, transition_maps
from ..model import SolverReport
from ..options import SynthOptions
from .layout import Layout


@dataclass(frozen=True)
class Transitions:
    """The transition term of every sample (``geometry.transitions``): moments (S, K, 3, 3),
    T (S, 3, 3), levers (S, K, 3) and the cost (> 0, finite)."""

    moments: np.ndarray
    t: np.ndarray
    levers: np.ndarray
    cost: float

    def rows(self, rows: np.ndarray) -> Transitions:
        return Transitions(moments=self.moments[rows], t=self.t[rows], levers=self.levers[rows], cost=self.cost)

    def over(self, cand: np.ndarray) -> Transitions:
        """Each sample's term over its characters ``cand`` (S, T) only."""
        return self.at(np.arange(len(cand)), cand)

    def at(self, rows: np.ndarray, cand: np.ndarray) -> Transitions:
        """The term of sample ``rows[i]`` (a sample may repeat) over its characters ``cand[i]`` (len(rows), T)."""
        return Transitions(
            moments=self.moments[rows[:, None], cand], t=self.t[rows], levers=self.levers[rows[:, None], cand], cost=self.cost
        )

    def reduce(
        self, gram: np.ndarray, linear: np.ndarray, constant: np.ndarray, idx: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The reduced forms of each sample's set ``idx`` ((S, m) or (S, L, m)), broadcast like ``gram``."""
        lead = idx.shape[:-1]
        rows = np.arange(len(self.t)).reshape((-1,) + (1,) * len(lead))
        mk = self.moments[rows, idx]  # (..., m, 3, 3)
        x = self.levers[rows, idx]
        t = np.broadcast_to(self.t.reshape((-1,) + (1,) * (len(lead) - 1) + (3, 3)), lead + (3, 3))
        m = idx.shape[-1]
        c = np.broadcast_to(constant, lead)
        g, b, c = reduce_forms(
            gram.reshape(-1, m, m),
            linear.reshape(-1, m),
            c.reshape(-1),
            mk.reshape(-1, m, 3, 3),
            t.reshape(-1, 3, 3),
            x.reshape(-1, m, 3),
            self.cost,
        )
        return g.reshape(lead + (m, m)), b.reshape(lead + (m,)), c.reshape(lead)

    def maps(self, idx: np.ndarray, w: np.ndarray) -> np.ndarray:
        """(S, 3, 3) each sample's fitted transition map for its set ``idx`` (S, m) at weights ``w`` (S, m)."""
        rows = np.arange(len(self.t))[:, None]
        return transition_maps(self.moments[rows, idx], self.t, self.levers[rows, idx], w, self.cost)


@dataclass
class Forms:
    """The sculpt's half of every sample's quadratic form (``sculpt_forms``)."""

    terms: list[DescriptorTerm]  # the target's descriptor terms
    linear: np.ndarray  # (S, K)
    constant: np.ndarray  # (S,)
    moving: Transitions | None  # the transition term, over every character
    touched: np.ndarray | None  # the samples whose transition moments a warm solve recomputed
    edge_term: DescriptorTerm | None  # the edges term (when the transition term is on)


@dataclass
class Problem:
    """The samples' problems as the labelling weighs them: over every character, or (pruned
    search) over each sample's candidate characters ``cand`` in local indices, with the
    position term at the frame ``shift``."""

    gram: np.ndarray
    linear: np.ndarray
    constant: np.ndarray
    moving: Transitions | None
    space: LabelSpace
    cand: np.ndarray | None = None  # (S, T)
    shift: np.ndarray | None = None
    picked_at: np.ndarray | None = None  # the frame ``cand`` were picked at (``frame.start_frame``)


@dataclass(frozen=True)
class Moments:
    """The transition moments a solve left (``warm.FormsCache``), to update only where an edit reached."""

    transitions: Transitions
    edge_target: np.ndarray  # (m, 3) the target's edge vectors they were made from


def sculpt_forms(
    layout: Layout,
    target: np.ndarray,
    topo: Topology,
    options: SynthOptions,
    last: Moments | None,
    lap: Callable[[str], None],
    report: SolverReport,
) -> Forms:
    """The sculpt's descriptor terms, its half of every sample's form (linear, constant) and the
    transition term (from ``last``, a warm solve recomputes only the moments of regions an edit reached)."""
    terms = target_terms(layout.bases, target, topo, layout.scales)
    lap("descriptors")
    raw = [aggregate_target(t, op) for t, op in zip(terms, layout.ops)]
    linear = np.asarray(sum(t.weight * r[0] for t, r in zip(terms, raw)))
    constant = np.asarray(sum(t.weight * r[1] for t, r in zip(terms, raw)))
    moving = touched = edge_term = None
    if layout.levers is not None and layout.edges_term is not None and layout.moments_op is not None:
        i = layout.edges_term
        edge_term = terms[i]
        if last is not None:  # only the regions reading an edge the edit moved (the same bits as all of them)
            touched = regions_touched(layout.ops[i], (last.edge_target != edge_term.target).any(axis=1))
            mom, tm = last.transitions.moments.copy(), last.transitions.t.copy()
            if touched.size:
                mom[touched], tm[touched] = moments(edge_term.features, edge_term.target, layout.moments_op, edge_term.weight, touched)
        else:
            mom, tm = moments(edge_term.features, edge_term.target, layout.moments_op, edge_term.weight)
        moving = Transitions(moments=mom, t=tm, levers=layout.levers, cost=float(options.transition_cost))
    elif options.neutral_transitions:
        report.notes.append(
            "--neutral-transitions changes nothing here: the transition term is off "
            "(--transition-cost inf, sets of one character, a descriptor without edges, or characters apart)"
        )
    return Forms(terms=terms, linear=linear, constant=constant, moving=moving, touched=touched, edge_term=edge_term)


def restrict(layout: Layout, forms: Forms, target: np.ndarray, space: LabelSpace, start: np.ndarray | None) -> Problem:
    """The pruned search's problems: each sample's restricted to its candidate characters (its
    best characters alone, with the position term at the frame ``start``), in their local indices
    (``space``: the sets over them)."""
    cand = _candidates(layout, forms.linear, forms.constant, target, start)
    gram, linear, moving = restricted(layout, cand, forms.linear, forms.moving)
    return Problem(gram=gram, linear=linear, constant=forms.constant, moving=moving, space=space, cand=cand, picked_at=start)


def over_characters(
    layout: Layout,
    forms: Forms,
    target: np.ndarray,
    shift: np.ndarray | None,
    cand: np.ndarray,
    shared: bool = False,
    rows: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, Transitions | None]:
    """(gram, linear, constant, transitions) of each sample over its characters ``cand`` (S, T),
    with the position term at the frame ``shift`` (as ``restrict`` and ``frame.at_frame`` make
    them); ``shared``: every row of ``cand`` is the same (see ``restricted``); ``rows`` (a sample
    may repeat): the problem of sample ``rows[i]`` over ``cand[i]``."""
    if rows is None:
        gram, linear, moving = restricted(layout, cand, forms.linear, forms.moving, shared)
        constant, at = forms.constant, np.arange(len(cand))
    else:
        if layout.sub_gram is None:
            raise ValueError("restricted problems need the pruned search's layout (its Gram blocks)")
        gram, linear = layout.sub_gram.block(cand, rows), forms.linear[rows[:, None], cand]
        moving = None if forms.moving is None else forms.moving.at(rows, cand)
        constant, at = forms.constant[rows], rows
    pos = layout.positions
    if pos is not None and shift is not None:  # every sample's means (one product), then the rows'
        y = pos.sculpt_means(target, shift)[at]
        linear, constant = framed(linear, constant, pos.mass[at], pos.means[at[:, None], cand], y)
    return gram, linear, constant, moving


def _candidates(layout: Layout, linear: np.ndarray, constant: np.ndarray, target: np.ndarray, shift: np.ndarray | None) -> np.ndarray:
    """(S, T) each sample's best characters alone (the pruned search's candidates), with the
    position term at the frame ``shift`` (the last solve's, or ``frame_shift``'s start)."""
    pos = layout.positions
    if pos is not None and shift is not None:
        linear, constant = pos.with_frame(linear, constant, pos.sculpt_means(target, shift))
    return candidate_characters(layout.gram - 2.0 * linear + constant[:, None], layout.sampling.edges, CANDIDATE_CHARACTERS)


def restricted(
    layout: Layout, cand: np.ndarray, linear: np.ndarray, moving: Transitions | None, shared: bool = False
) -> tuple[np.ndarray, np.ndarray, Transitions | None]:
    """Gram matrices, linear parts and transition terms of each sample over its candidate
    characters only (local indices 0..T-1; the position term's means: ``PositionTerm.over``).
    ``shared``: every row of ``cand`` is the same (the shared pool's characters), formed by
    ``SubGram.shared``."""
    if layout.sub_gram is None:
        raise ValueError("restricted problems need the pruned search's layout (its Gram blocks)")
    rows = np.arange(len(cand))[:, None]
    gram = layout.sub_gram.shared(cand[0]) if shared else layout.sub_gram.block(cand)
    return gram, linear[rows, cand], None if moving is None else moving.over(cand)
