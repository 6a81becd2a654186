"""From the labelling to every vertex's weights: each sample's convex weights over its chosen set
(``sample_fit``), the samples trusted as seeds (``confident_samples``), their harmonic
interpolation (``interpolate``), isolated vertices, and each vertex's residual."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..geometry.bp import BPResult
from ..geometry.descriptors import DescriptorTerm, vertex_residuals
from ..geometry.frame import CONFIDENT_MISFIT
from ..geometry.interpolate import RESEED_MAX_CHANGE, HarmonicInterpolator, Reseeded
from ..geometry.simplex import simplex_lstsq
from ..geometry.topology import Topology
from ..model import SolverReport
from .layout import Layout
from .lock import Lock
from .problem import Problem


#: What ``interpolate`` extends the weights with: a factorization, or one updated for other seeds.
Interpolator = HarmonicInterpolator | Reseeded


@dataclass
class SampleFit:
    """Each sample's chosen set and its weights (``sample_fit``)."""

    table: np.ndarray  # the label table (every set, or the sets the pruned search chose)
    sample_label: np.ndarray  # (S,) rows of the table
    weights: np.ndarray  # (S, K)
    maps: np.ndarray | None  # (S, 3, 3) the transition maps
    keep: np.ndarray  # (S,) bool: trusted as seeds of the interpolation


def confident_samples(misfit: np.ndarray, component: np.ndarray, tau: float, constrained: np.ndarray | None = None) -> np.ndarray:
    """(S,) bool: samples whose own fit is trusted as a seed of the interpolation.

    Where no candidate set reproduces the sculpt locally (a seam between
    characters, a detail no character has), the fitted weights are the least
    reliable; such samples (misfit > tau x the median, and above
    ``CONFIDENT_MISFIT``) take their weights from better-fitting neighbours
    along the surface instead. Every component keeps its best sample, and
    samples a region mask constrains always keep theirs.
    """
    keep = np.ones(len(misfit), dtype=bool)
    if tau <= 0 or len(misfit) == 0:
        return keep
    keep = misfit <= max(tau * float(np.median(misfit)), CONFIDENT_MISFIT)
    if constrained is not None:
        keep |= constrained
    order = np.lexsort((misfit, component))
    first = order[np.concatenate([[True], component[order][1:] != component[order][:-1]])]
    keep[first] = True
    return keep


def sample_fit(
    layout: Layout, problem: Problem, unary: np.ndarray, bp: BPResult, topo: Topology, n_characters: int, confidence: float
) -> SampleFit:
    """Each sample's chosen set, its convex weights (and transition map), and whether it is trusted."""
    space, cand, moving = problem.space, problem.cand, problem.moving
    idx = space.subsets[bp.labels]  # (S, n_k) in the (local) indices of gram and linear
    chosen = idx if cand is None else np.take_along_axis(cand, idx, axis=1)  # as character indices
    if cand is None:
        table, sample_label = space.subsets, bp.labels
    else:  # the pruned search's label table: the sets the samples chose
        table, sample_label = np.unique(np.sort(chosen, axis=1), axis=0, return_inverse=True)
        sample_label = sample_label.ravel()
    g = problem.gram[np.arange(len(idx))[:, None, None], idx[:, :, None], idx[:, None, :]]
    b = problem.linear[np.arange(len(idx))[:, None], idx]
    if moving is None:
        w_sub, _ = simplex_lstsq(g, b, problem.constant)
    else:
        w_sub, _ = simplex_lstsq(*moving.reduce(g, b, problem.constant, idx))
    sample_weights = np.zeros((layout.sampling.n_samples, n_characters))
    np.put_along_axis(sample_weights, chosen, w_sub, axis=1)
    maps = None if moving is None else moving.maps(idx, w_sub)
    keep = confident_samples(
        unary[np.arange(len(idx)), bp.labels],
        topo.component[layout.sampling.seeds],
        confidence,
        constrained=layout.constrained,
    )
    return SampleFit(table=table, sample_label=sample_label, weights=sample_weights, maps=maps, keep=keep)


def interpolate(
    layout: Layout, fit: SampleFit, topo: Topology, last: Interpolator | None, warm: bool, locked: Lock | None
) -> tuple[np.ndarray, Interpolator]:
    """(every vertex's weights, the interpolator): the trusted samples' weights extended
    harmonically (a lock's vertices seed it too), reusing the ``last`` solve's factorization
    where it can (a ``warm`` solve: the extension from every sample updated with a memo)."""
    sampling = layout.sampling
    seeds, seed_weights = sampling.seeds[fit.keep], fit.weights[fit.keep]
    if locked is not None:  # the kept region's vertices are seeds too, with their previous weights
        seeds, seed_weights = _with_locked_seeds(layout, fit, locked, seeds, seed_weights)
    interpolator: Interpolator | None = None
    if last is not None:  # the last factorization, updated if few seeds moved
        interpolator = last.reseeded(seeds)
    if interpolator is None and len(np.setxor1d(sampling.seeds, seeds)) <= RESEED_MAX_CHANGE:
        # the extension from every sample (made in the background when threads allow), updated
        full = layout.interpolation.get("all", lambda: HarmonicInterpolator(topo, sampling.seeds))
        interpolator = full.reseeded(seeds, memo=warm)  # a cold solve depends on its seeds alone
    if interpolator is None:
        interpolator = HarmonicInterpolator(topo, seeds)
    return interpolator.weights(seed_weights), interpolator


def _with_locked_seeds(
    layout: Layout, fit: SampleFit, locked: Lock, seeds: np.ndarray, seed_weights: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The seeds with a lock's vertices and their previous weights: samples reaching into it leave
    their seeds to the interpolation, so the re-solved rest meets the kept weights over a
    sample's width instead of across one edge."""
    free_seed = locked.inside(layout.sampling)[np.flatnonzero(fit.keep)] == 0
    held = np.flatnonzero(locked.mask)
    seeds = np.concatenate([seeds[free_seed], held])
    seed_weights = np.concatenate([seed_weights[free_seed], locked.weights[held]])
    order = np.argsort(seeds, kind="stable")
    return seeds[order], seed_weights[order]


def borrow_for_isolated_vertices(topo: Topology, target: np.ndarray, weights: np.ndarray, labels: np.ndarray, report: SolverReport) -> None:
    """Vertices on no edge have no local shape to fit: they take the weights and
    label of the nearest vertex (in the sculpt) that has, in place."""
    lonely = np.flatnonzero(topo.degree == 0)
    informed = np.flatnonzero(topo.degree > 0)
    if not lonely.size or not informed.size:
        return
    from scipy.spatial import cKDTree

    _, nearest = cKDTree(target[informed]).query(target[lonely])
    src = informed[nearest]
    weights[lonely] = weights[src]
    labels[lonely] = labels[src]
    report.warnings.append(f"{lonely.size} vertices belong to no face; they follow the weights of the nearest vertex that does")


def vertex_residual(terms: list[DescriptorTerm], weights: np.ndarray) -> np.ndarray:
    """(n,) each vertex's descriptor misfit with its weights, in the descriptor's units."""
    return np.sqrt(np.maximum(vertex_residuals(terms, weights), 0.0) / sum(t.weight for t in terms))
