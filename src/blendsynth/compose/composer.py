"""The composition's steps in order (``Composer.compose``), and ``compose``, a cold Composer used once."""

from __future__ import annotations

import time
from dataclasses import dataclass, replace

import numpy as np
import numpy.typing as npt

from ..errors import InputError
from ..geometry.align import apply_rigid, rigid_fit
from ..geometry.descriptors import DescriptorTerm, QuadraticForms
from ..geometry.sampling import Sampling
from ..geometry.symmetry import Mirror
from ..log import Progress
from ..model import CharacterSet, Composition, SolverReport, check_points
from ..options import SynthOptions
from ..threads import thread_count
from .frame import at_frame, start_frame
from .labelling import Labelling, LabellingTask, label_search
from .layout import Layout, make_layout
from .lock import Lock, keep_locked
from .problem import Forms, Problem, restrict, sculpt_forms
from .report import Laps, new_report, record_labelling
from .settings import settle
from .symmetry import Symmetry, symmetric_result
from .unary import unary_step
from .warm import Warm, left_by, remade, unary_changed
from .weights import Interpolator, borrow_for_isolated_vertices, interpolate, sample_fit, vertex_residual


def _silent(stage: str, fraction: float) -> None:
    pass


def align_characters(characters: CharacterSet, target: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rigidly fit every neutral to the target.

    Returns aligned neutrals (K, n, 3), rotations (K, 3, 3), translations (K, 3).
    """
    rots, trans, out = [], [], []
    for neutral in characters.neutrals:
        r, t = rigid_fit(neutral, target)
        rots.append(r)
        trans.append(t)
        out.append(apply_rigid(neutral, r, t))
    return np.stack(out), np.stack(rots), np.stack(trans)


@dataclass(frozen=True)
class Aligned:
    """The characters' neutrals as the composition compares them, and the rigid alignment applied."""

    neutrals: np.ndarray  # (K, n, 3)
    rotations: np.ndarray  # (K, 3, 3)
    translations: np.ndarray  # (K, 3)


@dataclass
class VertexWeights:
    """Every vertex's weights and label (``Composer._vertex_weights``), with what made them."""

    table: np.ndarray  # the label table
    labels: np.ndarray  # (n,) rows of the table
    weights: np.ndarray  # (n, K)
    maps: np.ndarray | None  # (S, 3, 3) the samples' transition maps
    interpolator: Interpolator


class Composer:
    """Composition of any number of sculpts against one training set.

    Everything that depends on the characters alone is computed once: the
    descriptor features, the resampling of the surface (made on the mean of
    the training neutrals, so it does not move while a sculpt is edited), the
    regions' Gram matrices and the BP schedule (``BPGraph``). ``compose(target)``
    then does the target's half. With ``warm=True`` it reuses the previous
    solve: unary costs of samples whose forms did not change, the BP messages
    (only messages downstream of changed samples are recomputed) and the
    interpolation's factorization (reused as it is when the same samples are
    trusted, updated exactly when a few of them changed).
    ``compose()`` (the function) is a cold Composer used once.

    allowed : (n, K) optional, in [0, 1]: how much each character may be used
        at each vertex (a region mask); 0 forbids it there.
    threads : with more than one (None: ``threads.thread_count``'s default), the
        interpolation from every sample is factorized in the background while
        the sculpt's half runs; a solve that trusts all but a few samples
        updates it (``Reseeded``). The result does not depend on the count.
    """

    def __init__(
        self,
        characters: CharacterSet,
        options: SynthOptions = SynthOptions(),
        allowed: np.ndarray | None = None,
        threads: int | None = None,
    ):
        self.characters = characters
        self.threads = thread_count(threads, characters.topology.n_points)
        self.topology = topo = characters.topology
        self.settings = settle(characters, options)
        self.options = self.settings.options
        self.search = label_search(self.settings, characters, self.threads)
        if allowed is not None:
            k = characters.n_characters
            allowed = np.asarray(allowed, dtype=np.float64)
            if allowed.shape != (topo.n_points, k) or not np.isfinite(allowed).all():
                raise InputError(f"allowed should have shape ({topo.n_points}, {k}) with finite values, shape is {allowed.shape}")
        self.allowed = allowed
        t = time.perf_counter()
        self._fixed = None if self.options.align else self._layout(characters.neutrals)
        self.layout_seconds = time.perf_counter() - t
        self._warm: Warm | None = None
        self._symmetry = Symmetry(topo, self.options.symmetry)

    def _layout(self, neutrals: np.ndarray) -> Layout:
        return make_layout(self.topology, neutrals, self.settings, self.allowed, self.threads)

    def compose(
        self,
        target: npt.ArrayLike,
        progress: Progress = _silent,
        vertex_labels: np.ndarray | None = None,
        warm: bool = False,
        locked: Lock | None = None,
        residual: bool = True,
    ) -> Composition:
        """Compose the target (n, 3) from the training characters.

        vertex_labels : (n,) optional candidate-set index (row of the label table)
            for every vertex, imposed instead of solving the MRF: each sample takes
            the most common label of its vertices; only the weights are fitted.
        warm : start from the previous call's state (see the class docstring)
        locked : a ``Lock``: inside its mask the previous result's weights and
            labels are kept bit for bit; samples wholly inside it keep their label
            in the labelling, and its vertices seed the interpolation, so the
            re-solved rest meets them without a seam of its own
        residual : compute the per-vertex residual now (False: ``Composition.residual``
            is None until ``residual_of`` fills it; a live session does so when it writes)

        The steps: the sculpt's symmetric part (``symmetry``), the characters as compared
        (``_aligned``), the sculpt's forms and the problems the labelling weighs at the frame
        (``_weighed``: ``problem``, ``frame``, ``unary``), the labelling (``labelling``: the
        strategy the options chose), each sample's weights and their interpolation to every
        vertex (``_vertex_weights``: ``weights``), then symmetry and the lock.
        """
        laps = Laps()
        target = check_points(target, self.topology.n_points, "the target")
        report = new_report(self.topology, self.settings.notes)
        mirror, target = self._symmetry.sculpt(target, report)
        aligned = self._aligned(target)
        neutrals = aligned.neutrals
        laps("align")
        progress("compose: forms", 0.05)
        layout = self._fixed
        if layout is None:
            layout = self._layout(neutrals)
            laps("layout")
        prev = self._warm if warm and self._fixed is not None else None
        forms, problem, unary, rows, prev = self._weighed(layout, target, neutrals, prev, laps, report, progress)
        laps("unary")
        progress("compose: labelling", 0.4)
        task = LabellingTask(
            layout=layout,
            problem=problem,
            unary=unary,
            refitted=int(rows.size),
            forms=forms,
            target=target,
            locked=locked,
            vertex_labels=vertex_labels,
            progress=progress,
        )
        labelling = self._labelling(task, prev, report)
        laps("belief_propagation")
        progress("compose: interpolation", 0.85)
        vertex = self._vertex_weights(layout, labelling, target, prev, locked, report)
        if mirror is not None:  # each disagreeing patch takes the side that fits better (before any lock)
            vertex.labels, vertex.weights = symmetric_result(mirror, self.topology, vertex.labels, vertex.weights, forms.terms)
        if locked is not None:
            keep_locked(locked, vertex.labels, vertex.weights, report)
        composition = self._composition(
            vertex=vertex, aligned=aligned, terms=forms.terms, residual=residual, sampling=layout.sampling, report=report, mirror=mirror
        )
        laps("interpolate")
        progress("compose: done", 1.0)
        if self._fixed is not None:
            self._warm = left_by(forms, problem, unary, labelling.bp, vertex.interpolator)
        record_labelling(report, labelling.bp, problem.space.n_labels, problem.shift, layout.sampling.n_samples)
        report.timings = laps.timings
        return composition

    def _aligned(self, target: np.ndarray) -> Aligned:
        """The characters as the composition compares them (--align: each rigidly aligned to the
        sculpt; else as they are)."""
        if self.options.align:
            neutrals, rots, trans = align_characters(self.characters, target)
            return Aligned(neutrals=neutrals, rotations=rots, translations=trans)
        k = self.characters.n_characters
        return Aligned(neutrals=self.characters.neutrals, rotations=np.repeat(np.eye(3)[None], k, axis=0), translations=np.zeros((k, 3)))

    def _weighed(
        self,
        layout: Layout,
        target: np.ndarray,
        neutrals: np.ndarray,
        prev: Warm | None,
        laps: Laps,
        report: SolverReport,
        progress: Progress,
    ) -> tuple[Forms, Problem, np.ndarray, np.ndarray, Warm | None]:
        """(the sculpt's forms, the problems the labelling weighs at the frame, their unary costs,
        the samples fitted now, the warm state as the rest of the solve uses it)."""
        forms = sculpt_forms(layout, target, self.topology, self.options, None if prev is None else prev.forms, laps, report)
        if prev is not None and prev.frame is not None and remade(prev, forms.linear, forms.constant, forms.touched):
            # most samples are fitted again anyway: take the frame a cold solve finds (not the last
            # one), so the problems, and from them the labelling (BP starts afresh), are the cold solve's
            prev = replace(prev, frame=None, picked_at=None)
        held = None if prev is None else prev.frame
        if self.settings.pruned:  # each sample's problem restricted to its candidate characters
            picked = None if prev is None else prev.picked_at
            problem = restrict(layout, forms, target, self.settings.local_space, start_frame(layout, picked, target, neutrals))
        else:
            problem = Problem(
                gram=layout.gram, linear=forms.linear, constant=forms.constant, moving=forms.moving, space=self.settings.space
            )
        laps("sampling")
        progress("compose: fits of the candidate sets", 0.2)
        problem = at_frame(layout, problem, target, neutrals, held, self.options.confidence, self.threads)
        changed = None if prev is None else unary_changed(prev.unary, problem, forms.touched)
        unary, rows = unary_step(problem, changed, None if prev is None else prev.unary.unary, self.threads)
        report.n_unary_solved = int(rows.size)
        return forms, problem, unary, rows, prev

    def _labelling(self, task: LabellingTask, prev: Warm | None, report: SolverReport) -> Labelling:
        """The MAP labelling of the samples' MRF, by the search the options chose."""
        labelling = self.search.solve(task, prev)
        report.bp_start = labelling.start
        report.pool = labelling.pool
        report.warnings.extend(labelling.warnings)
        return labelling

    def _vertex_weights(
        self, layout: Layout, labelling: Labelling, target: np.ndarray, prev: Warm | None, locked: Lock | None, report: SolverReport
    ) -> VertexWeights:
        """Each sample's weights, extended to every vertex."""
        fit = sample_fit(
            layout, labelling.problem, labelling.unary, labelling.bp, self.topology, self.characters.n_characters, self.options.confidence
        )
        last = None if prev is None else prev.interpolation
        weights, interpolator = interpolate(layout, fit, self.topology, last, prev is not None, locked)
        labels = fit.sample_label[layout.sampling.region]
        report.n_confident_samples = int(fit.keep.sum())
        borrow_for_isolated_vertices(self.topology, target, weights, labels, report)
        return VertexWeights(table=fit.table, labels=labels, weights=weights, maps=fit.maps, interpolator=interpolator)

    def _composition(
        self,
        *,
        vertex: VertexWeights,
        aligned: Aligned,
        terms: list[DescriptorTerm],
        residual: bool,
        sampling: Sampling,
        report: SolverReport,
        mirror: Mirror | None,
    ) -> Composition:
        """The result; its residual now, or (``residual`` False) its terms kept for ``residual_of``."""
        return Composition(
            characters=self.characters.names,
            subsets=vertex.table,
            labels=vertex.labels,
            weights=vertex.weights,
            residual=vertex_residual(terms, vertex.weights) if residual else None,
            sampling=sampling,
            rotations=aligned.rotations,
            translations=aligned.translations,
            report=report,
            mirror=mirror,
            transition_maps=vertex.maps,
            residual_terms=None if residual else terms,
        )

    def sample_forms(self, target: npt.ArrayLike) -> tuple[QuadraticForms, list[DescriptorTerm]]:
        """(every sample's quadratic form for ``target``, the target's descriptor terms), assembled
        as ``compose`` assembles them: the layout's Gram matrices with the sculpt's linear and
        constant parts (before the position term's frame and the transition term's reduction)."""
        target = check_points(target, self.topology.n_points, "the target")
        layout = self._fixed if self._fixed is not None else self._layout(self.characters.neutrals)
        forms = sculpt_forms(layout, target, self.topology, self.options, None, lambda name: None, new_report(self.topology, ()))
        return QuadraticForms(gram=layout.gram, linear=forms.linear, constant=forms.constant), forms.terms

    @staticmethod
    def residual_of(composition: Composition) -> np.ndarray:
        """Fill in (and return) the residual of a composition made with ``residual=False``
        (from its own terms, whatever was composed since)."""
        residual = composition.residual
        if residual is None:
            if composition.residual_terms is None:
                raise ValueError("a composition with neither its residual nor the terms to compute it")
            residual = composition.residual = vertex_residual(composition.residual_terms, composition.weights)
            composition.residual_terms = None
        return residual


def compose(
    characters: CharacterSet,
    target: npt.ArrayLike,
    options: SynthOptions = SynthOptions(),
    progress: Progress = _silent,
    vertex_labels: np.ndarray | None = None,
    allowed: np.ndarray | None = None,
    locked: Lock | None = None,
    threads: int | None = None,
) -> Composition:
    """Compose the target from the training characters (a cold ``Composer`` used once).

    characters : the training set (K characters on one topology)
    target : (n, 3) the artist's sculpt
    vertex_labels : (n,) optional candidate-set index (row of the label table)
        for every vertex, imposed instead of solving the MRF: each sample takes
        the most common label of its vertices; only the weights are fitted.
    allowed : (n, K) optional, in [0, 1]: how much each character may be used
        at each vertex (a region mask); 0 forbids it there.
    locked : optional ``Lock`` (see ``Composer.compose``)
    threads : see ``Composer`` (the result does not depend on it)
    """
    composer = Composer(characters, options, allowed, threads=threads)
    comp = composer.compose(target, progress, vertex_labels, locked=locked)
    # the training set's half (descriptors, resampling, Gram matrices, BP schedule), done once here
    comp.report.timings = {"layout": composer.layout_seconds, **comp.report.timings}
    return comp
