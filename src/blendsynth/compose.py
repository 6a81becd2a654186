"""Composition on the neutral (paper eq. 1-4): which characters, with which weights, where.

1. (optional) rigidly align every character to the target;
2. per-vertex quadratic forms of the chosen local descriptor;
3. resample the target into about ``samples`` surface regions and sum the
   forms over each region;
4. for every sample and every n_k-subset of characters, the exact simplex
   least squares (eq. 3) gives the unary cost;
5. loopy min-sum BP with the Hamming pairwise cost picks one subset per sample;
6. the sample weights of the chosen subsets are interpolated harmonically back
   to every vertex.
"""

from __future__ import annotations

import time

from dataclasses import dataclass, replace

import numpy as np
import scipy.sparse as sp

from .errors import InputError
from .geometry.align import apply_rigid, rigid_fit
from .geometry.bp import BPGraph, BPResult, LabelSpace, labelling_energy, min_sum_bp, sequential_bp
from .geometry.descriptors import (
    QuadraticForms,
    aggregate_gram,
    aggregate_target,
    descriptor_bases,
    region_operators,
    target_terms,
    vertex_residuals,
)
from .geometry.frame import (
    CONFIDENT_MISFIT,
    FRAME_APART,
    FRAME_HOLD,
    FRAME_TOLERANCE,
    PositionTerm,
    extent,
    frame_shift,  # noqa: F401
    frame_spread,
    refined_frame,
)
from .geometry.integrate import sculpt_screen
from .geometry.interpolate import RESEED_MAX_CHANGE, HarmonicInterpolator
from .geometry.sampling import sample_surface
from .geometry.simplex import compiled_set_costs, simplex_lstsq, squared_norm
from .geometry.transitions import levers, moments, reduce_forms, regions_touched, transition_maps
from .geometry.candidates import (
    CANDIDATE_CHARACTERS,
    SubGram,
    candidate_characters,
    candidate_sets,
    list_bp,
    POOL_ROUNDS,
    POOL_RTOL,
    PoolSpace,
    pool_bp,
    pool_energy,
    pool_index,
    pool_of,
    use_pruned,
)
from .geometry.symmetry import MIRROR_TOLERANCE, Mirror, mirror_map, symmetric_composition
from .model import CharacterSet, Composition, SolverReport, check_points
from .log import Progress
from .options import SynthOptions
from .threads import Factorizations, thread_count


#: Among candidate sets that fit equally well (to rounding), prefer the one whose
#: weights are purest: this much (relative to the characters' unit mean detail energy) times
#: the Gini impurity 1 - sum w^2 is added to each unary cost. Exact ties are
#: real: a sphere of radius r2 is exactly a blend of spheres of radii r1 < r2 < r3.
PURITY_TIE_BREAK = 1e-9

#: Cost (in units of the characters' mean detail energy) of putting all the weight
#: on a character a region mask forbids: w_k^2 * MASK_PENALTY * (1 - allowance)^2
#: is added to each sample's form, so forbidden weights end up ~1e-5 or below.
MASK_PENALTY = 1e4

#: A warm solve whose sculpt changed the costs of more than this share of the samples (a new
#: sculpt, not an edit) starts belief propagation afresh (W1: an edit re-fits 9% of the
#: samples, a new sculpt all of them; from that far a warm start ended 0.2% higher and
#: took 1.5-3x the message updates of a fresh one).
WARM_START_SHARE = 0.5
#: Bytes of temporaries allowed per chunk of candidate sets in the unary step.
_UNARY_CHUNK_BYTES = 16_000_000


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
class Transitions:
    """The transition term of every sample (``geometry.transitions``): moments (S, K, 3, 3),
    T (S, 3, 3), levers (S, K, 3) and the cost (> 0, finite)."""

    moments: np.ndarray
    t: np.ndarray
    levers: np.ndarray
    cost: float

    def rows(self, rows: np.ndarray) -> Transitions:
        return Transitions(self.moments[rows], self.t[rows], self.levers[rows], self.cost)

    def reduce(self, gram, linear, constant, idx):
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


def unary_parts(
    gram: np.ndarray,
    linear: np.ndarray,
    constant: np.ndarray,
    space: LabelSpace,
    rows: np.ndarray | None = None,
    threads: int = 1,
    transitions: Transitions | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """(S, L) eq. 3 minimum (>= 0) of every sample's form over every candidate set, and
    the purity tie-break of its minimiser; only ``rows`` of the samples if given.
    With ``transitions``, each set's form is first reduced by the transition term."""
    if rows is not None:
        gram, linear, constant = gram[rows], linear[rows], constant[rows]
        transitions = None if transitions is None else transitions.rows(rows)
    n_samples = gram.shape[0]
    nk = space.set_size
    subsets = space.subsets
    compiled = compiled_set_costs(nk)
    if compiled is not None:  # the same bits, faster (decision 018)
        extra = None if transitions is None else (transitions.moments, transitions.t, transitions.levers, transitions.cost)
        return compiled(gram, linear, constant, subsets, PURITY_TIE_BREAK, threads, transitions=extra)
    per_label = n_samples * nk * nk * 8 * 12 * (1 if transitions is None else 12)
    chunk = max(1, _UNARY_CHUNK_BYTES // max(per_label, 1))
    misfit = np.empty((n_samples, space.n_labels))
    purity = np.empty((n_samples, space.n_labels))
    for s in range(0, space.n_labels, chunk):
        idx = subsets[s : s + chunk]
        g = gram[:, idx[:, :, None], idx[:, None, :]]
        b = linear[:, idx]
        c = constant[:, None]
        if transitions is not None:
            g, b, c = transitions.reduce(g, b, c, np.broadcast_to(idx, (n_samples,) + idx.shape))
        w, f = simplex_lstsq(g, b, c)
        misfit[:, s : s + chunk] = np.maximum(f, 0.0)
        purity[:, s : s + chunk] = PURITY_TIE_BREAK * (1.0 - squared_norm(w))
    return misfit, purity


def unary_costs(
    gram: np.ndarray, linear: np.ndarray, constant: np.ndarray, space: LabelSpace, threads: int = 1, transitions: Transitions | None = None
) -> np.ndarray:
    """(S, L) eq. 3 minimum of every sample's form over every candidate set (>= 0),
    plus the purity tie-break."""
    misfit, purity = unary_parts(gram, linear, constant, space, threads=threads, transitions=transitions)
    return misfit + purity


def confident_samples(misfit: np.ndarray, component: np.ndarray, tau: float, constrained=None) -> np.ndarray:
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


def _residual(terms, weights: np.ndarray) -> np.ndarray:
    """(n,) each vertex's descriptor misfit with its weights, in the descriptor's units."""
    return np.sqrt(np.maximum(vertex_residuals(terms, weights), 0.0) / sum(t.weight for t in terms))


def _borrow_for_isolated_vertices(topo, target, weights, labels, report) -> None:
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


def _imposed_labels(vertex_labels, region, unary, edges, space, alpha) -> BPResult:
    if vertex_labels.shape != region.shape or vertex_labels.min() < 0 or vertex_labels.max() >= space.n_labels:
        raise InputError(f"vertex_labels must be {region.shape[0]} label indices in 0..{space.n_labels - 1}")
    n_samples = int(region.max()) + 1
    counts = np.zeros((n_samples, space.n_labels), dtype=np.int64)
    np.add.at(counts, (region, vertex_labels), 1)
    labels = counts.argmax(axis=1)
    e = labelling_energy(unary, edges, space, alpha, labels)
    return BPResult(labels=labels, energy=e, energies=[e], converged=True, stop_reason="imposed")


#: Cost added to every other label of a sample wholly inside a lock mask (in units of
#: the characters' mean detail energy: far above any unary or smoothness cost).
LOCK_COST = 1e6


def _changed(old_linear, old_constant, linear, constant, touched) -> np.ndarray:
    """(S,) bool: the samples whose forms differ from the old ones (or whose transition moments
    a warm solve recomputed, ``touched``)."""
    changed = (old_linear != linear).any(axis=1) | (old_constant != constant)
    if touched is not None:
        changed[touched] = True
    return changed


def _record_labelling(report: SolverReport, bp: BPResult, problem, n_samples: int) -> None:
    """What the report says of the labelling: its size, how BP ran and ended, the frame."""
    report.n_samples = n_samples
    report.n_labels = problem.space.n_labels
    report.bp_iterations = bp.iterations
    report.bp_converged = bp.converged
    report.bp_stop_reason = bp.stop_reason
    report.bp_energy = bp.energy
    report.bp_message_updates = bp.message_updates
    report.energies = bp.energies
    report.frame_shift = None if problem.shift is None else [float(v) for v in problem.shift]


@dataclass(frozen=True)
class Lock:
    """A previous result to keep inside a mask.

    mask : (n,) bool, the vertices kept
    weights : (n, K) the previous result's weights (as read back from its stage)
    labels : (n,) its labels (rows of the label table)
    where : names the previous result in messages
    characters : its characters, in column order
    subsets : its label table
    """

    mask: np.ndarray
    weights: np.ndarray
    labels: np.ndarray
    where: str
    characters: tuple[str, ...]
    subsets: np.ndarray

    def inside(self, sampling) -> np.ndarray:
        """(S,) how many of each sample's region's vertices the mask keeps."""
        return np.bincount(sampling.region, weights=self.mask.astype(np.float64), minlength=sampling.n_samples)

    def check(self, n_points: int, characters, subsets: np.ndarray) -> None:
        if tuple(self.characters) != tuple(characters):
            raise InputError(
                f"{self.where}: the locked result was made from characters {', '.join(self.characters)}; "
                f"this job's are {', '.join(characters)}; lock a result of the same training set"
            )
        if self.subsets.shape != subsets.shape or not np.array_equal(self.subsets, subsets):
            raise InputError(
                f"{self.where}: the locked result used candidate sets of {self.subsets.shape[1]} characters; "
                f"this job uses {subsets.shape[1]} (--set-size must match)"
            )
        if self.mask.shape != (n_points,) or self.weights.shape[0] != n_points:
            raise InputError(f"{self.where}: the locked result has {self.weights.shape[0]} points; this job has {n_points}")


@dataclass
class _FormsCache:
    """The forms step's: the transition term and the target's edge vectors it was made from."""

    transitions: Transitions
    edge_target: np.ndarray  # (m, 3)


@dataclass
class _UnaryCache:
    """The unary step's: the forms (and pruned candidates) its costs were fitted to, and the costs."""

    linear: np.ndarray  # (S, K) the samples' forms, as the labelling weighed them
    constant: np.ndarray  # (S,)
    sets: np.ndarray | None  # (S, T) the pruned search's candidate characters
    unary: np.ndarray  # (S, L)


@dataclass
class _Warm:
    """What one solve leaves for the next (same training set, same sampling): each step's own part."""

    forms: _FormsCache | None  # when the transition term is on
    frame: np.ndarray | None  # the frame translation of the position term
    sculpt_forms: tuple  # (linear (S, K), constant (S,)): the sculpt's half of the forms, before the frame
    unary: _UnaryCache
    labelling: BPResult | None  # the sequential schedule's last state
    interpolation: HarmonicInterpolator | None


@dataclass
class Layout:
    """What depends on the training characters alone (``Composer._layout``): made once per Composer."""

    bases: list  # the descriptor's terms' bases (descriptors.DescriptorBasis)
    scales: list  # their scales (each term's weight is 1 / scale)
    sampling: object  # the resampled graph (sampling.Sampling)
    ops: list  # (S, m) region operators, one per term
    gram: np.ndarray  # (S, K, K) the samples' Gram matrices; (S, K) diagonals for the pruned search
    sub_gram: SubGram | None  # the pruned search's Gram blocks
    constrained: np.ndarray | None  # (S,) samples a region mask constrains
    graph: BPGraph | None  # the sequential schedule's
    interpolation: Factorizations  # the harmonic extension from every sample ("all")
    edges_term: int | None  # which term is the edges'
    levers: np.ndarray | None  # the transition term's (S, K, 3)
    moments_op: sp.csr_matrix | None
    positions: PositionTerm | None


@dataclass
class Forms:
    """The sculpt's half of every sample's quadratic form (``Composer._forms``)."""

    terms: list  # the target's descriptor terms (descriptors.DescriptorTerm)
    linear: np.ndarray  # (S, K)
    constant: np.ndarray  # (S,)
    moving: Transitions | None  # the transition term, over every character
    touched: np.ndarray | None  # the samples whose transition moments a warm solve recomputed
    edge_term: object | None  # the edges term (when the transition term is on)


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


@dataclass
class SampleFit:
    """Each sample's chosen set and its weights (``Composer._sample_weights``)."""

    table: np.ndarray  # the label table (every set, or the sets the pruned search chose)
    sample_label: np.ndarray  # (S,) rows of the table
    weights: np.ndarray  # (S, K)
    maps: np.ndarray | None  # (S, 3, 3) the transition maps
    keep: np.ndarray  # (S,) bool: trusted as seeds of the interpolation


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
        k = characters.n_characters
        self.notes: list[str] = []
        if options.set_size > k:
            self.notes.append(f"set size {options.set_size} is more than the {k} training characters: every set holds all {k}")
            options = replace(options, set_size=k)
        self.options = options
        self.space = LabelSpace(k, options.set_size)
        #: per-sample candidate sets (geometry/candidates.py) instead of every set of n_k characters
        self.pruned = use_pruned(options.label_search, self.space.n_labels)
        self.local_space = LabelSpace(min(CANDIDATE_CHARACTERS, k), min(options.set_size, CANDIDATE_CHARACTERS, k))
        if self.pruned and options.bp_schedule != "sequential":
            raise InputError("the pruned label search runs the sequential schedule only; use --label-search exhaustive")
        if self.pruned and options.label_search == "auto":
            self.notes.append(
                f"{k} characters make {self.space.n_labels:,} candidate sets of {options.set_size}: each sample "
                f"weighs the sets of its {min(CANDIDATE_CHARACTERS, k)} best-fitting characters "
                "(--label-search exhaustive weighs them all)"
            )
        self.transitions = bool(np.isfinite(options.transition_cost) and options.set_size > 1)
        self.positions = bool(np.isfinite(options.compare_positions_above))
        if (self.transitions or self.positions) and not options.align:  # aligned characters share the sculpt's frame
            apart = frame_spread(characters.neutrals)
            if apart > FRAME_APART:
                off = [t for t, on in (("transition", self.transitions), ("position", self.positions)) if on]
                both = len(off) == 2
                self.transitions = self.positions = False
                self.notes.append(
                    f"the training characters do not share one frame (their centres are up to {apart:.2f} of their size "
                    f"from their mean), so the {' and '.join(off)} term{'s are' if both else ' is'} off: "
                    f"{'they read' if both else 'it reads'} the sculpt in the characters' common frame; "
                    "move them together to use it"
                )
        if self.positions and "edges" not in options.descriptor.split("+"):
            self.positions = False
            self.notes.append(
                f"--compare-positions-above is off with the {options.descriptor} descriptor: its sizes are measured against the edges term"
            )
        if allowed is not None:
            allowed = np.asarray(allowed, dtype=np.float64)
            if allowed.shape != (topo.n_points, k) or not np.isfinite(allowed).all():
                raise InputError(f"allowed should have shape ({topo.n_points}, {k}) with finite values, shape is {allowed.shape}")
        self.allowed = allowed
        t = time.perf_counter()
        self._fixed = None if options.align else self._layout(characters.neutrals)
        self.layout_seconds = time.perf_counter() - t
        self._warm: _Warm | None = None
        self._mirror: Mirror | None = None

    def _layout(self, neutrals: np.ndarray) -> Layout:
        """The target-independent state: bases, sampling, region operators, Gram matrices."""
        topo = self.topology
        bases = descriptor_bases(self.options.descriptor, neutrals, topo)
        sampling = sample_surface(neutrals.mean(axis=0), topo, self.options.samples)
        mean = sampling.mean_operator()
        ops = region_operators(bases, mean)
        scales = [b.scale for b in bases]
        # the terms' weights are 1 / scale (see target_terms): the samples' Gram matrices are fixed.
        # The pruned search never forms the (S, K, K) Gram matrices (640 MB at K = 200): only
        # their diagonals, and each solve's (S, T, T) blocks of its candidate characters (SubGram)
        sub = SubGram(bases, ops, scales) if self.pruned else None
        gram = sub.diagonal() if self.pruned else sum(aggregate_gram(b, op) / sc for b, op, sc in zip(bases, ops, scales))
        constrained = None
        if self.allowed is not None:
            share = mean @ self.allowed
            penalty = MASK_PENALTY * (1.0 - np.clip(share, 0.0, 1.0)) ** 2
            if self.pruned:
                gram += penalty
                sub.penalty = penalty
            else:
                idx = np.arange(self.characters.n_characters)
                gram[:, idx, idx] += penalty
            constrained = share.min(axis=1) < 1.0
        graph = None if self.pruned else BPGraph(sampling.n_samples, sampling.edges, self.space, self.options.alpha)
        edges_term = next((i for i, b in enumerate(bases) if b.part == "edges"), None)
        lever = moments_op = None
        if self.transitions and edges_term is not None:
            lever = levers(neutrals, sampling.seeds)
            moments_op = ops[edges_term].tocsr()
        positions = None
        if self.positions:  # the position term (geometry/frame.py), in the edges term's unit
            centre = neutrals.mean(axis=0)
            ref = float(np.linalg.norm(extent(centre))) or 1.0
            screen = 2.0 * sculpt_screen(topo, centre, self.options.compare_positions_above * ref) / scales[edges_term]
            op = (mean @ sp.diags(screen)).tocsr()  # (S, n): each region's vertices with their weights
            mass = np.asarray(op.sum(axis=1)).ravel()
            # on each region's weighted mean: what varies inside a region is the detail the edges read
            means = np.stack([op @ (x - centre) for x in neutrals], axis=1) / mass[:, None, None]  # (S, K, 3)
            if self.pruned:
                gram += mass[:, None] * np.einsum("skc,skc->sk", means, means)
                sub.positions = (mass, means)
            else:
                gram += mass[:, None, None] * np.matmul(means, means.transpose(0, 2, 1))
            positions = PositionTerm(means, mass, centre, op, FRAME_HOLD * ref, FRAME_TOLERANCE * ref)
        interpolation = Factorizations()  # the harmonic extension from every sample: most solves trust all but a few
        if self.threads > 1:
            interpolation.start("all", lambda: HarmonicInterpolator(topo, sampling.seeds))
        return Layout(bases, scales, sampling, ops, gram, sub, constrained, graph, interpolation, edges_term, lever, moments_op, positions)

    def compose(
        self,
        target,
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

        The steps, each a method below: the sculpt's symmetric part (``_symmetric_sculpt``), the
        characters as compared (``_aligned``), the sculpt's forms (``_forms``), the problems the
        labelling weighs (``_restrict``) at the frame (``_frame``), the unary costs (``_unary``),
        the labelling (``_labelling``), each sample's weights (``_sample_weights``), their
        interpolation to every vertex (``_interpolation``), then symmetry and the lock
        (``_symmetry_and_lock``).
        """
        timings: dict[str, float] = {}
        clock = time.perf_counter()

        def lap(name: str):
            nonlocal clock
            now = time.perf_counter()
            timings[name] = now - clock
            clock = now

        characters, topo = self.characters, self.topology
        target = check_points(target, topo.n_points, "target")
        report = SolverReport(n_vertices=topo.n_points, n_components=topo.n_components, notes=list(self.notes))
        mirror, target = self._symmetric_sculpt(target, report)
        neutrals, rots, trans = self._aligned(target)
        lap("align")
        progress("compose: forms", 0.05)

        fixed = self._fixed
        if fixed is None:
            fixed = self._layout(neutrals)
            lap("layout")
        sampling = fixed.sampling
        prev = self._warm if warm and self._fixed is not None else None
        forms = self._forms(fixed, target, prev, lap, report)
        if prev is not None and prev.frame is not None and self._remade(prev, forms):
            # most samples are fitted again anyway: take the frame a cold solve finds (not the last
            # one), so the problems, and from them the labelling (BP starts afresh), are the cold solve's
            prev = replace(prev, frame=None)
        problem = self._restrict(fixed, forms, target, neutrals, prev)
        lap("sampling")
        progress("compose: fits of the candidate sets", 0.2)
        problem = self._frame(fixed, problem, target, neutrals, prev)
        unary, rows = self._unary(problem, forms, prev)
        report.n_unary_solved = int(rows.size)
        lap("unary")
        progress("compose: labelling", 0.4)
        bp = self._labelling(fixed, problem, unary, rows, prev, locked, vertex_labels, report, progress)
        chosen = problem, unary, bp
        if self.pruned:
            chosen = self._pooled(fixed, forms, target, problem, unary, bp, progress)
            bp = chosen[2]
        lap("belief_propagation")
        progress("compose: interpolation", 0.85)
        fit = self._sample_weights(fixed, *chosen)
        weights, interpolator = self._interpolation(fixed, fit, prev, locked)
        labels = fit.sample_label[sampling.region]
        report.n_confident_samples = int(fit.keep.sum())
        _borrow_for_isolated_vertices(topo, target, weights, labels, report)
        labels, weights = self._symmetry_and_lock(mirror, locked, labels, weights, forms, report)
        deferred = not residual
        residual = None if deferred else _residual(forms.terms, weights)
        lap("interpolate")
        progress("compose: done", 1.0)
        if self._fixed is not None:
            self._warm = _Warm(
                forms=None if forms.moving is None else _FormsCache(forms.moving, forms.edge_term.target),
                frame=problem.shift,
                sculpt_forms=(forms.linear, forms.constant),
                unary=_UnaryCache(problem.linear, problem.constant, problem.cand, unary),
                labelling=bp if bp.state is not None else None,
                interpolation=interpolator,
            )
        _record_labelling(report, bp, problem, sampling.n_samples)
        report.timings = timings
        return Composition(
            characters=characters.names,
            subsets=fit.table,
            labels=labels,
            weights=weights,
            residual=residual,
            sampling=sampling,
            rotations=rots,
            translations=trans,
            report=report,
            mirror=mirror,
            transition_maps=fit.maps,
            residual_terms=forms.terms if deferred else None,
        )

    def _symmetric_sculpt(self, target: np.ndarray, report: SolverReport) -> tuple[Mirror | None, np.ndarray]:
        """With --symmetry: the mirror and the sculpt's symmetric part (what is composed); else (None, target)."""
        if self.options.symmetry == "none":
            return None, target
        mirror = self._mirror_of(target)
        if mirror.unpaired:
            report.notes.append(
                f"--symmetry {self.options.symmetry}: {mirror.unpaired} of {self.topology.n_points} vertices have no mirror "
                "(where parts meet off the mirror plane); they keep their own weights and shape"
            )
        return mirror, mirror.symmetrize(target)

    def _aligned(self, target: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The characters' neutrals as the composition compares them, with their rotations and
        translations (--align: each rigidly aligned to the sculpt; else as they are)."""
        if self.options.align:
            return align_characters(self.characters, target)
        k = self.characters.n_characters
        return self.characters.neutrals, np.repeat(np.eye(3)[None], k, axis=0), np.zeros((k, 3))

    def _symmetry_and_lock(self, mirror, locked, labels, weights, forms: Forms, report: SolverReport):
        """The last steps: with a mirror, each disagreeing patch takes the side that fits better
        (before any lock); with a lock, its region keeps the previous result's weights and
        labels bit for bit (the projection onto the simplex only touched rounding)."""
        if mirror is not None:
            labels, weights = symmetric_composition(mirror, self.topology, labels, weights, _residual(forms.terms, weights))
        if locked is not None:
            weights[locked.mask] = locked.weights[locked.mask]
            labels[locked.mask] = locked.labels[locked.mask]
            report.n_locked_vertices = int(locked.mask.sum())
        return labels, weights

    def sample_forms(self, target) -> tuple[QuadraticForms, list]:
        """(every sample's quadratic form for ``target``, the target's descriptor terms), assembled
        as ``compose`` assembles them: the layout's Gram matrices with the sculpt's linear and
        constant parts (before the position term's frame and the transition term's reduction)."""
        target = check_points(target, self.topology.n_points, "target")
        fixed = self._fixed if self._fixed is not None else self._layout(self.characters.neutrals)
        report = SolverReport(n_vertices=self.topology.n_points, n_components=self.topology.n_components)
        forms = self._forms(fixed, target, None, lambda name: None, report)
        return QuadraticForms(fixed.gram, forms.linear, forms.constant), forms.terms

    # -- the steps -------------------------------------------------------------------------
    def _forms(self, fixed: Layout, target: np.ndarray, prev: _Warm | None, lap, report: SolverReport) -> Forms:
        """The sculpt's descriptor terms, its half of every sample's form (linear, constant) and the
        transition term (a warm solve recomputes only the moments of regions an edit reached)."""
        options = self.options
        terms = target_terms(fixed.bases, target, self.topology, fixed.scales)
        lap("descriptors")
        raw = [aggregate_target(t, op) for t, op in zip(terms, fixed.ops)]
        linear = sum(t.weight * r[0] for t, r in zip(terms, raw))
        constant = sum(t.weight * r[1] for t, r in zip(terms, raw))
        moving = touched = edge_term = None
        if fixed.levers is not None:
            i = fixed.edges_term
            edge_term = terms[i]
            cache = None if prev is None else prev.forms
            if cache is not None:  # only the regions reading an edge the edit moved (the same bits as all of them)
                touched = regions_touched(fixed.ops[i], (cache.edge_target != edge_term.target).any(axis=1))
                mom, tm = cache.transitions.moments.copy(), cache.transitions.t.copy()
                if touched.size:
                    mom[touched], tm[touched] = moments(edge_term.features, edge_term.target, fixed.moments_op, edge_term.weight, touched)
            else:
                mom, tm = moments(edge_term.features, edge_term.target, fixed.moments_op, edge_term.weight)
            moving = Transitions(mom, tm, fixed.levers, float(options.transition_cost))
        elif options.neutral_transitions:
            report.notes.append(
                "--neutral-transitions changes nothing here: the transition term is off "
                "(--transition-cost inf, sets of one character, a descriptor without edges, or characters apart)"
            )
        return Forms(terms, linear, constant, moving, touched, edge_term)

    @staticmethod
    def _remade(prev: _Warm, forms: Forms) -> bool:
        """Whether the sculpt changed the forms of more than WARM_START_SHARE of the samples (a new
        sculpt or a broad edit, not a local one)."""
        changed = _changed(*prev.sculpt_forms, forms.linear, forms.constant, forms.touched)
        return int(changed.sum()) > WARM_START_SHARE * len(changed)

    def _restrict(self, fixed: Layout, forms: Forms, target: np.ndarray, neutrals: np.ndarray, prev: _Warm | None) -> Problem:
        """The samples' problems as the labelling weighs them: over every character, or the
        pruned search's over each sample's candidate characters."""
        gram, linear, constant, moving = fixed.gram, forms.linear, forms.constant, forms.moving
        if not self.pruned:
            return Problem(gram, linear, constant, moving, self.space)
        # each sample's problem restricted to its candidate characters, in their local indices
        pos = fixed.positions
        start = None if pos is None else (prev.frame if prev is not None and prev.frame is not None else frame_shift(target, neutrals))
        cand = self._candidates(fixed, gram, linear, constant, target, start, fixed.sampling.edges)
        gram, linear, moving = self._restricted(fixed, cand, linear, moving)
        return Problem(gram, linear, constant, moving, self.local_space, cand)

    def _frame(self, fixed: Layout, problem: Problem, target: np.ndarray, neutrals: np.ndarray, prev: _Warm | None) -> Problem:
        """The problems with the position term at the frame: where the sculpt lies among the
        characters (the last solve's frame kept while the sculpt does not move it, else refined
        afresh; geometry/frame.py)."""
        pos = fixed.positions
        if pos is None:
            return problem
        if problem.cand is not None:
            pos = pos.over(problem.cand)
        gram, linear, constant, moving, space = problem.gram, problem.linear, problem.constant, problem.moving, problem.space

        def frame(start, rounds=0):
            return refined_frame(
                pos,
                gram,
                linear,
                constant,
                moving,
                target,
                start,
                self._fits(space),
                space.subsets,
                self.options.confidence,
                fixed.constrained,
                rounds=rounds,
            )

        # the costs' unit is the characters' (fixed): samples whose forms did not change
        # keep their unary exactly, so a warm solve fits only the samples an edit touched
        shift = None
        held = None if prev is None else prev.frame
        if held is not None:  # the last frame, kept unless one round from it moves it (the sculpt moved it)
            if np.abs(frame(held, rounds=1) - held).max() <= pos.hold:
                shift = held
        if shift is None:  # a cold solve's, or a warm one's whose sculpt moved the frame
            shift = frame(frame_shift(target, neutrals))
        linear, constant = pos.with_frame(linear, constant, pos.sculpt_means(target, shift))
        return replace(problem, linear=linear, constant=constant, shift=shift)

    def _fits(self, space: LabelSpace):
        """``fits(gram, linear, constant, moving)``: every sample's misfit and purity over every set of ``space``."""
        return lambda gram, linear, constant, moving: unary_parts(gram, linear, constant, space, threads=self.threads, transitions=moving)

    def _unary(self, problem: Problem, forms: Forms, prev: _Warm | None) -> tuple[np.ndarray, np.ndarray]:
        """(unary (S, L), the samples fitted now): a warm solve fits again only the samples whose forms
        (or candidates, or transition moments) changed."""
        gram, linear, constant, moving, space = problem.gram, problem.linear, problem.constant, problem.moving, problem.space
        if prev is None:
            return (unary_costs(gram, linear, constant, space, threads=self.threads, transitions=moving), np.arange(len(constant)))
        cache = prev.unary
        changed = _changed(cache.linear, cache.constant, linear, constant, forms.touched)
        if problem.cand is not None:  # a sample whose candidates changed is fitted again
            changed |= (cache.sets != problem.cand).any(axis=1)
        rows = np.flatnonzero(changed)
        unary = cache.unary.copy()
        if rows.size:
            misfit, purity = unary_parts(gram, linear, constant, space, rows, threads=self.threads, transitions=moving)
            unary[rows] = misfit + purity
        return unary, rows

    def _labelling(
        self,
        fixed: Layout,
        problem: Problem,
        unary,
        rows,
        prev: _Warm | None,
        locked,
        vertex_labels,
        report: SolverReport,
        progress: Progress,
    ) -> BPResult:
        """The MAP labelling of the samples' MRF (belief propagation; imposed labels; a lock's samples kept)."""
        options, sampling, space, cand = self.options, fixed.sampling, problem.space, problem.cand
        bp_unary = unary
        if locked is not None:
            if self.pruned:
                raise InputError(
                    f"{locked.where}: --lock needs the exhaustive label search ({self.space.n_labels:,} sets "
                    "here); pass --label-search exhaustive"
                )
            locked.check(self.topology.n_points, self.characters.names, space.subsets)
            whole = np.flatnonzero(locked.inside(sampling) == np.bincount(sampling.region, minlength=sampling.n_samples))
            if whole.size:
                counts = np.zeros((sampling.n_samples, space.n_labels))
                lm = locked.mask
                np.add.at(counts, (sampling.region[lm], locked.labels[lm]), 1.0)
                keep_label = counts[whole].argmax(axis=1)
                bp_unary = unary.copy()
                bp_unary[whole] += LOCK_COST
                bp_unary[whole, keep_label] -= LOCK_COST
        if vertex_labels is None:

            def on_iteration(it, most, e):
                progress(f"compose: labelling, iteration {it} of at most {most}", 0.4 + 0.45 * it / max(1, most))

            if self.pruned:
                report.bp_start = "cold"
                bp = list_bp(
                    bp_unary,
                    sampling.edges,
                    candidate_sets(cand, options.set_size),
                    cand,
                    options.alpha,
                    max_iterations=options.bp_iterations,
                    on_iteration=on_iteration,
                )
            elif options.bp_schedule == "synchronous":
                bp = min_sum_bp(
                    bp_unary,
                    sampling.edges,
                    space,
                    options.alpha,
                    max_iterations=options.bp_iterations,
                    damping=options.bp_damping,
                    on_iteration=on_iteration,
                )
            else:
                # an edit starts from the last solve's messages; a new sculpt (most costs changed)
                # afresh: from far away a warm start ends higher and slower (decision 018)
                warm_bp = None if prev is None or rows.size > WARM_START_SHARE * sampling.n_samples else prev.labelling
                report.bp_start = "cold" if warm_bp is None else "warm"
                bp = sequential_bp(
                    bp_unary,
                    sampling.edges,
                    space,
                    options.alpha,
                    max_iterations=options.bp_iterations,
                    graph=fixed.graph,
                    on_iteration=on_iteration,
                    warm=warm_bp,
                )
        elif self.pruned:
            raise InputError("vertex_labels (imposed candidate sets) need the exhaustive label search")
        else:
            bp = _imposed_labels(np.asarray(vertex_labels), sampling.region, bp_unary, sampling.edges, space, options.alpha)
        if bp.stop_reason == "max_iterations":
            report.warnings.append(
                f"belief propagation did not converge in {bp.iterations} iterations; "
                "using the lowest-energy labelling seen (raise bp_iterations or lower alpha)"
            )
        return bp

    def _pooled(self, fixed: Layout, forms: Forms, target, problem: Problem, unary, bp: BPResult, progress: Progress):
        """The pruned search's second step: rounds of belief propagation in which every sample may
        take any set of a shared pool (``pool_of``: the sets chosen, each sample's best own set, the
        sets between neighbours' different sets), each round started from the last labelling and
        kept only where it lowers the energy; the rounds stop when one gains less than
        ``POOL_RTOL`` (at most ``POOL_ROUNDS``). Per-sample lists alone ended 0.6-6% above the
        exhaustive search's energy; with the rounds, at or below it (decision 016).
        Returns (the problems over each sample's chosen set, their unary (S, 1), the labelling)."""
        t0 = time.perf_counter()
        n, nk = len(unary), problem.space.set_size
        rows, edges, alpha = np.arange(n), fixed.sampling.edges, self.options.alpha
        own = candidate_sets(problem.cand, nk)  # (S, M, n_k) as character indices
        chosen, cost, energy = own[rows, bp.labels], unary[rows, bp.labels], bp.energy
        energies, iterations, updates, last = list(bp.energies), bp.iterations, bp.message_updates, bp
        over, fitted = None, {}  # the problems over the characters the pools use; each set's unary
        if problem.cand.shape[1] < self.characters.n_characters:  # else every list holds every set already
            best_own = own[rows, np.argmin(unary, axis=1)]
            for r in range(POOL_ROUNDS):
                progress(f"compose: labelling, shared sets, round {r + 1} of at most {POOL_ROUNDS}", 0.7 + 0.15 * r / POOL_ROUNDS)
                pool = pool_of(chosen, edges, best_own)
                if over is None or not np.isin(pool, over.cand[0]).all():
                    chars = np.unique(pool) if over is None else np.union1d(over.cand[0], pool)
                    every = np.tile(chars, (n, 1))
                    over = Problem(*self._over(fixed, forms, target, problem.shift, every, shared=True), problem.space, every)
                keys = [tuple(c) for c in pool.tolist()]
                new = [i for i, key in enumerate(keys) if key not in fitted]
                if new:  # a set's fit does not depend on the pool it is in: only new sets are fitted
                    space = PoolSpace(np.searchsorted(over.cand[0], pool[new]))
                    costs = unary_costs(over.gram, over.linear, over.constant, space, threads=self.threads, transitions=over.moving)
                    fitted.update(zip((keys[i] for i in new), costs.T))
                u = np.stack([fitted[key] for key in keys], axis=1)
                start = pool_index(pool, chosen)
                before = pool_energy(u, edges, pool, alpha, start)
                res = pool_bp(u, edges, pool, alpha, start, max_iterations=self.options.bp_iterations)
                energies += res.energies[1:]
                iterations, updates, last = iterations + res.iterations, updates + res.message_updates, res
                gain = before - res.energy
                if gain > 1e-12 * abs(before):  # lower, beyond the rounding of fits made from other Gram blocks
                    chosen, cost, energy = pool[res.labels], u[rows, res.labels], res.energy
                if gain <= POOL_RTOL * abs(before):
                    break
        if over is None:
            gram, linear, constant, moving = self._over(fixed, forms, target, problem.shift, chosen)
        else:  # the chosen sets' problems, taken from those over the pools' characters
            idx = np.searchsorted(over.cand[0], chosen)
            gram, linear = over.gram[rows[:, None, None], idx[:, :, None], idx[:, None, :]], over.linear[rows[:, None], idx]
            constant, moving = over.constant, over.moving
            if moving is not None:
                moving = Transitions(moving.moments[rows[:, None], idx], moving.t, moving.levers[rows[:, None], idx], moving.cost)
        result = BPResult(
            np.zeros(n, dtype=np.int64),
            energy,
            energies,
            iterations,
            last.converged,
            last.stop_reason,
            bp.seconds + time.perf_counter() - t0,
            message_updates=updates,
        )
        return Problem(gram, linear, constant, moving, LabelSpace(nk, nk), chosen, problem.shift), cost[:, None], result

    def _over(self, fixed: Layout, forms: Forms, target, shift, cand: np.ndarray, shared: bool = False):
        """(gram, linear, constant, transitions) of each sample over its characters ``cand`` (S, T),
        with the position term at the frame ``shift`` (as ``_restrict`` and ``_frame`` make them);
        ``shared``: every row of ``cand`` is the same (see ``_restricted``)."""
        gram, linear, moving = self._restricted(fixed, cand, forms.linear, forms.moving, shared)
        constant, pos = forms.constant, fixed.positions
        if pos is not None:
            pos = pos.over(cand)
            linear, constant = pos.with_frame(linear, constant, pos.sculpt_means(target, shift))
        return gram, linear, constant, moving

    def _sample_weights(self, fixed: Layout, problem: Problem, unary, bp: BPResult) -> SampleFit:
        """Each sample's chosen set, its convex weights (and transition map), and whether it is trusted."""
        sampling, space, cand, gram, linear, constant, moving = (
            fixed.sampling,
            problem.space,
            problem.cand,
            problem.gram,
            problem.linear,
            problem.constant,
            problem.moving,
        )
        idx = space.subsets[bp.labels]  # (S, n_k) in the (local) indices of gram and linear
        chosen = idx if cand is None else np.take_along_axis(cand, idx, axis=1)  # as character indices
        if cand is None:
            table, sample_label = space.subsets, bp.labels
        else:  # the pruned search's label table: the sets the samples chose
            table, sample_label = np.unique(np.sort(chosen, axis=1), axis=0, return_inverse=True)
            sample_label = sample_label.ravel()
        g = gram[np.arange(len(idx))[:, None, None], idx[:, :, None], idx[:, None, :]]
        b = linear[np.arange(len(idx))[:, None], idx]
        if moving is None:
            w_sub, _ = simplex_lstsq(g, b, constant)
        else:
            w_sub, _ = simplex_lstsq(*moving.reduce(g, b, constant, idx))
        sample_weights = np.zeros((sampling.n_samples, self.characters.n_characters))
        np.put_along_axis(sample_weights, chosen, w_sub, axis=1)
        maps = None if moving is None else moving.maps(idx, w_sub)
        keep = confident_samples(
            unary[np.arange(len(idx)), bp.labels],
            self.topology.component[sampling.seeds],
            self.options.confidence,
            constrained=fixed.constrained,
        )
        return SampleFit(table, sample_label, sample_weights, maps, keep)

    def _interpolation(self, fixed: Layout, fit: SampleFit, prev: _Warm | None, locked) -> tuple[np.ndarray, object]:
        """(every vertex's weights, the interpolator): the trusted samples' weights extended
        harmonically (a lock's vertices seed it too), reusing the last factorization where it can."""
        sampling, topo = fixed.sampling, self.topology
        seeds, seed_weights = sampling.seeds[fit.keep], fit.weights[fit.keep]
        if locked is not None:  # the kept region's vertices are seeds too, with their previous weights
            # samples reaching into it leave their seeds to the interpolation, so the re-solved rest
            # meets the kept weights over a sample's width instead of across one edge
            free_seed = locked.inside(sampling)[np.flatnonzero(fit.keep)] == 0
            held = np.flatnonzero(locked.mask)
            seeds = np.concatenate([seeds[free_seed], held])
            seed_weights = np.concatenate([seed_weights[free_seed], locked.weights[held]])
            order = np.argsort(seeds, kind="stable")
            seeds, seed_weights = seeds[order], seed_weights[order]
        interpolator = None
        if prev is not None and prev.interpolation is not None:  # the last factorization, updated if few seeds moved
            interpolator = prev.interpolation.reseeded(seeds)
        if interpolator is None and len(np.setxor1d(sampling.seeds, seeds)) <= RESEED_MAX_CHANGE:
            # the extension from every sample (made in the background when threads allow), updated
            full = fixed.interpolation.get("all", lambda: HarmonicInterpolator(topo, sampling.seeds))
            interpolator = full.reseeded(seeds, memo=prev is not None)  # a cold solve depends on its seeds alone
        if interpolator is None:
            interpolator = HarmonicInterpolator(topo, seeds)
        return interpolator.weights(seed_weights), interpolator

    def _candidates(self, fixed: Layout, diagonal, linear, constant, target, shift, edges) -> np.ndarray:
        """(S, T) each sample's best characters alone (the pruned search's candidates), with the
        position term at the frame ``shift`` (the last solve's, or ``frame_shift``'s start)."""
        pos = fixed.positions
        if pos is not None:
            linear, constant = pos.with_frame(linear, constant, pos.sculpt_means(target, shift))
        return candidate_characters(diagonal - 2.0 * linear + constant[:, None], edges, CANDIDATE_CHARACTERS)

    @staticmethod
    def _restricted(fixed: Layout, cand: np.ndarray, linear, moving, shared: bool = False):
        """Gram matrices, linear parts and transition terms of each sample over its candidate
        characters only (local indices 0..T-1; the position term's means: ``PositionTerm.over``).
        ``shared``: every row of ``cand`` is the same (the shared pool's characters), formed by
        ``SubGram.shared``."""
        rows = np.arange(len(cand))[:, None]
        gram = fixed.sub_gram.shared(cand[0]) if shared else fixed.sub_gram.block(cand)
        linear = linear[rows, cand]
        if moving is not None:
            moving = Transitions(moving.moments[rows, cand], moving.t, moving.levers[rows, cand], moving.cost)
        return gram, linear, moving

    @staticmethod
    def residual_of(composition: Composition) -> np.ndarray:
        """Fill in (and return) the residual of a composition made with ``residual=False``
        (from its own terms, whatever was composed since)."""
        if composition.residual is None:
            composition.residual = _residual(composition.residual_terms, composition.weights)
            composition.residual_terms = None
        return composition.residual

    def _mirror_of(self, target: np.ndarray) -> Mirror:
        """The sculpt's mirror map (kept while later sculpts still fit it)."""
        known = self._mirror
        if known is not None:
            diag = float(np.linalg.norm(np.ptp(target, axis=0))) or 1.0
            if known.asymmetry(target).max() <= MIRROR_TOLERANCE * diag:
                return known
        self._mirror = mirror_map(target, self.topology, self.options.symmetry)
        return self._mirror


def compose(
    characters: CharacterSet,
    target,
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
