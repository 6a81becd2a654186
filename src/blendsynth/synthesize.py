"""Synthesis (paper eq. 5): the new neutral and its expressions from the composition.

Neutral: the training characters' edge vectors blended with per-edge weights
(the mean of the two vertices' rows) and integrated by least squares with a
proximity term that keeps the sculpt's shape at sizes above
``keep_sculpt_above`` (a fraction of its bounding-box diagonal; a screened
Poisson problem whose crossover wavelength is that size on any mesh
resolution: ``geometry.integrate.sculpt_screen``). With ``inf``, the paper's
pure integration: every connected component placed where the target's is.

Expressions and inbetweens, per ``transfer`` mode, from the characters' offsets
d_k and the (renormalised) weights W:
- ``direct``: d = sum_k W_k d_k at every vertex;
- ``edges``: the paper's integration of blended edge deltas, each component
  moved so its mean offset is the direct blend's;
- ``screened``: min ||D d - blended edge deltas||^2 + mu ||d - direct blend||^2.
All three reproduce offsets that every character shares exactly and translate
each component consistently (its mean offset is the direct blend's). Vertices
that no training character moves for that shape are held exactly at zero.

One ``Integrator`` (one factorization) per distinct system serves the neutral
and every expression and inbetween. Expressions are streamed: a few are in
flight at a time (``threads``; SuperLU's factorizations and solves, and numpy's
array loops, release the GIL, so the shapes of one job run on several cores),
memory does not grow with their number, and the results are the same, bit for
bit, for any number of threads.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable, Hashable, Iterable, Iterator, Mapping, Sequence
from concurrent.futures import Future, ThreadPoolExecutor

import numpy as np

from .compose import compose
from .errors import InputError
from .geometry.align import apply_rigid
from .geometry.frame import extent
from .geometry.integrate import Integrator, sculpt_screen
from .geometry.shape_blend import blend, moving_rows, put
from .geometry.symmetry import Mirror
from .geometry.transitions import transition_divergence
from .model import (
    CharacterSet,
    Composition,
    Expression,
    SparseOffsets,
    SynthesizedExpression,
    SynthesizedInbetween,
    SynthResult,
    check_points,
)
from .options import SynthOptions
from .threads import Factorizations, thread_count

#: An offset shorter than this fraction of the neutral's bounding-box diagonal
#: counts as "does not move" (exported float32 shapes carry ~1e-7 relative noise).
STATIC_OFFSET_TOL = 1e-9

_NO_ROWS = np.zeros(0, dtype=np.int64)
_NO_EDGES = np.zeros((0, 2), dtype=np.int64)


def neutral_system(characters: CharacterSet, keep: float, mirror: Mirror | None = None) -> tuple[Hashable, Callable[[], Integrator]]:
    """(key, maker) of the neutral's system: the proximity term keeping the sculpt above
    ``keep`` x its diagonal (``mirror``: a symmetric composition's ``Mirror``).

    Its per-vertex weights mu_i = a_i (2 pi / lambda)^2 are dimensionless (a_i
    is a squared edge length, lambda a length), so they are taken from the
    training characters' mean neutral with lambda = ``keep`` x *its* diagonal:
    the same for every sculpt of this topology (a sculpt at another scale or
    with other proportions has the same mu to the extent its spacing follows
    the characters'), factorized once per session, and, depending on no
    sculpt, startable before the composition.
    """
    key = ("neutral", keep, None if mirror is None else mirror.pairs.tobytes())

    def make() -> Integrator:
        mean = characters.neutrals.mean(axis=0)
        ref = float(np.linalg.norm(extent(mean))) or 1.0
        mu = sculpt_screen(characters.topology, mean, keep * ref)
        if mirror is not None:  # a symmetric system for a symmetric neutral
            mu = 0.5 * (mu + mu[mirror.pairs])
        return Integrator(characters.topology, mu)

    return key, make


def sculpt_free_systems(characters: CharacterSet, options: SynthOptions) -> list[tuple[Hashable, Callable[[], Integrator]]]:
    """(key, maker) of every system a Synthesizer of these options will integrate with
    that depends on no sculpt, so a caller can ``Factorizations.start`` them before the
    composition: the expressions' and the neutral's (but for a symmetric job, whose
    mirror only the composition finds)."""
    systems: list[tuple[Hashable, Callable[[], Integrator]]] = []
    transfer = transfer_system(characters.topology, options)
    if transfer is not None:
        systems.append(transfer)
    keep = options.keep_sculpt_above
    if not np.isfinite(keep):  # the paper's integration: the anchored system
        systems.append(screened_system(characters.topology, 0.0))
    elif options.symmetry == "none":
        systems.append(neutral_system(characters, keep))
    return systems


def screened_system(topology, screen: float) -> tuple[float, Callable[[], Integrator]]:
    """(key, maker) of the integration with one constant screening weight (0: anchored)."""
    return screen, lambda: Integrator(topology, screen)


def transfer_system(topology, options: SynthOptions) -> tuple[float, Callable[[], Integrator]] | None:
    """(key, maker) of the system the expressions integrate with (None for ``direct``).

    It depends on the topology and the options alone, so a caller may
    ``Factorizations.start`` it before the composition is known.
    """
    if options.transfer == "direct":
        return None
    return screened_system(topology, options.screen if options.transfer == "screened" else 0.0)


def missing_warning(name: str, names: Sequence[str], missing: Sequence[str]) -> str:
    """The warning for an expression (or ``expression/inbetween``) some characters lack (``--plan`` says it too)."""
    return (
        f"expression {name!r}: synthesized from {len(names) - len(missing)} of {len(names)} characters; missing from {', '.join(missing)}"
    )


class Synthesizer:
    """Synthesize the neutral and any number of expressions from one composition.

    cache : optional ``Factorizations`` shared by the Synthesizers of one
        training set (a session's): the factorizations, which depend on the
        topology and the training characters alone, are then made once for
        every sculpt.
    threads : shapes synthesized at once by ``expressions`` (None: the CPUs
        this process may use, up to MAX_THREADS, for meshes of at least
        THREADS_MIN_POINTS points, else 1; 1: one after the other).
    """

    def __init__(
        self,
        characters: CharacterSet,
        composition: Composition,
        target,
        options: SynthOptions = SynthOptions(),
        cache: Factorizations | None = None,
        threads: int | None = None,
    ):
        self.characters = characters
        self.composition = composition
        self.options = options
        topo = characters.topology
        self.topology = topo
        self.target = check_points(target, topo.n_points, "the target")
        self._rotations = composition.rotations
        self._aligned = np.stack(
            [apply_rigid(p, r, t) for p, r, t in zip(characters.neutrals, composition.rotations, composition.translations)]
        )
        self._rotated = not np.allclose(composition.rotations, np.eye(3))
        self._integrators = Factorizations() if cache is None else cache
        self.threads = thread_count(threads, topo.n_points)
        diag = float(np.linalg.norm(extent(self.target)))
        self._diag = diag or 1.0
        self._static_tol = STATIC_OFFSET_TOL * self._diag
        self._edges = topo.edges
        self._edge_ends = (np.ascontiguousarray(topo.edges[:, 0]), np.ascontiguousarray(topo.edges[:, 1]))

    def _moving_rows(self, v: np.ndarray, what: str, points: np.ndarray | None = None) -> np.ndarray:
        """Indices of the rows of (m, 3) C-contiguous float64 offsets ``v`` longer than the static tolerance;
        an InputError naming ``what`` if any row is not finite. ``points``: the
        point index of each row (a ``SparseOffsets``' indices), for the result and the error.
        """
        rows, bad = moving_rows(v, self._static_tol)
        if bad >= 0:
            count = int((~np.isfinite(v).all(axis=1)).sum())
            raise InputError(f"{what}: point {bad if points is None else int(points[bad])} is not finite ({count} such points)")
        return rows if points is None else points[rows]

    def _integrator(self, screen: float) -> Integrator:
        return self._integrators.get(*screened_system(self.topology, screen))

    def _neutral_integrator(self, keep: float) -> Integrator:
        """The proximity term keeping the sculpt above ``keep`` x its diagonal (``neutral_system``)."""
        return self._integrators.get(*neutral_system(self.characters, keep, self.composition.mirror))

    def neutral(self) -> np.ndarray:
        """(n, 3) the synthesized neutral.

        With a symmetric composition (``symmetry``), each training character's
        edges are replaced by the mean of its edges and its mirror image's
        (its own asymmetries averaged out) and the sculpt by its symmetric
        part: the integration then gives a symmetric neutral.
        """
        aligned, guide = self._aligned, self.target
        mirror = self.composition.mirror
        if mirror is not None:
            aligned = np.stack([mirror.symmetrize(c) for c in aligned])
            guide = mirror.symmetrize(guide)
        fields = np.ascontiguousarray(aligned.transpose(1, 0, 2))
        _, rhs = blend(fields, np.ascontiguousarray(self.composition.weights, dtype=np.float64), self._edges, _NO_ROWS)
        maps = self.composition.transition_maps
        if self.options.neutral_transitions and maps is not None:
            extra = transition_divergence(self.topology, self.composition.sampling.region, maps, guide)
            if mirror is not None:  # the samples' maps are not mirrored: their divergence is made symmetric
                extra = mirror.symmetrize_vectors(extra)
            rhs = rhs + extra
        keep = self.options.keep_sculpt_above
        if np.isfinite(keep):
            return self._neutral_integrator(keep).solve_divergence(rhs, guide=guide)
        integ = self._integrator(0.0)
        return integ.solve_divergence(rhs, means=integ.component_means(guide))

    def _offsets(self, name: str, offsets: Mapping[str, np.ndarray | SparseOffsets]) -> tuple[np.ndarray, list[str]]:
        """Synthesized (n, 3) offsets of one shape given {character: offsets}."""
        n = self.topology.n_points
        if not offsets:
            raise InputError(f"expression {name!r}: no training character has it")
        idx = np.array([self.characters.index(c) for c in offsets])
        arrays, moving = self._checked(name, offsets)
        # only vertices that some character moves, and edges touching them, carry
        # anything: work on those ("touched") vertices alone, vertex-major
        e0, e1 = self._edge_ends
        on = moving[e0]
        on |= moving[e1]
        active = self._edges[on]
        touched = moving.copy()
        touched[active.ravel()] = True
        tv = np.flatnonzero(touched)
        local = np.full(n, -1, dtype=np.int64)
        local[tv] = np.arange(tv.size)
        d = np.zeros((tv.size, len(idx), 3))
        for col, v in enumerate(arrays):
            if isinstance(v, tuple):  # the listed rows among the touched ones; the rest are 0, as dense
                put(d, col, local, *v)
            else:
                put(d, col, local, tv, v[tv])
        if self._rotated:
            d = np.ascontiguousarray(np.einsum("nkc,kdc->nkd", d, self._rotations[idx]))
        w, warnings = self._shape_weights(name, idx, offsets)
        mode = self.options.transfer
        lm = local[np.flatnonzero(moving)]
        blended, divergence = blend(d, np.ascontiguousarray(w[tv]), local[active] if mode != "direct" else _NO_EDGES, lm)
        direct = np.zeros((n, 3))
        direct[tv[lm]] = blended
        if mode == "direct":
            return direct, warnings
        rhs = np.zeros((n, 3))
        rhs[tv] = divergence
        if mode == "screened":
            out = self._integrator(self.options.screen).solve_divergence(rhs, guide=direct)
        else:
            integ = self._integrator(0.0)
            out = integ.solve_divergence(rhs, means=integ.component_means(direct))
        out *= moving[:, None]  # a multiply, not a masked assignment (faster: decision 018);
        out += 0.0  # and -0.0 (a negative value times 0) becomes 0.0, as the assignment wrote it
        return out, warnings

    def _checked(
        self, name: str, offsets: Mapping[str, np.ndarray | SparseOffsets]
    ) -> tuple[list[np.ndarray | tuple[np.ndarray, np.ndarray]], np.ndarray]:
        """(each character's offsets, C-contiguous: an (n, 3) array, or a ``SparseOffsets`` as
        (points, values); (n,) the vertices some character moves), an InputError for offsets of
        the wrong shape or not finite."""
        n = self.topology.n_points
        arrays: list[np.ndarray | tuple[np.ndarray, np.ndarray]] = []
        moving = np.zeros(n, dtype=bool)
        for c, v in offsets.items():
            what = f"expression {name!r} of character {c!r}"
            if not isinstance(v, SparseOffsets):
                v = np.ascontiguousarray(v, dtype=np.float64)  # C-contiguous once, for the kernels
            if v.shape != (n, 3):
                raise InputError(f"{what}: offsets should have shape ({n}, 3), shape is {v.shape}")
            if isinstance(v, SparseOffsets):  # as (points, values), C-contiguous once
                pv = (np.ascontiguousarray(v.indices, dtype=np.int64), np.ascontiguousarray(v.values, dtype=np.float64))
                moving[self._moving_rows(pv[1], what, pv[0])] = True
                arrays.append(pv)
            else:
                moving[self._moving_rows(v, what)] = True
                arrays.append(v)
        return arrays, moving

    def _shape_weights(self, name: str, idx: np.ndarray, offsets: Mapping[str, np.ndarray | SparseOffsets]) -> tuple[np.ndarray, list[str]]:
        """((n, len(idx)) the composition's weights of the characters ``idx`` that have the shape,
        renormalized (their plain mean where none has weight), and the warnings saying so)."""
        chars = self.characters
        warnings = []
        if len(idx) == chars.n_characters and np.array_equal(idx, np.arange(len(idx))):
            w = self.composition.weights  # every character has it: rows already convex
        else:
            missing = [c for c in chars.names if c not in offsets]
            if missing:
                warnings.append(missing_warning(name, chars.names, missing))
            w = self.composition.weights[:, idx]
            total = w.sum(axis=1, keepdims=True)
            empty = total[:, 0] <= 0
            if empty.any():
                warnings.append(
                    f"expression {name!r}: at {int(empty.sum())} vertices no character that has it has any weight; "
                    "they use the plain mean of those characters"
                )
            w = np.where(empty[:, None], 1.0 / len(idx), w / np.where(total > 0, total, 1.0))
        return w, warnings

    def expression(self, expression: Expression) -> SynthesizedExpression:
        """Synthesize one expression and its inbetweens."""
        offsets, warnings = self._offsets(expression.name, dict(expression.offsets))
        inbetweens = []
        for ib in expression.inbetweens:
            off, w = self._offsets(f"{expression.name}/{ib.name}", dict(ib.offsets))
            inbetweens.append(SynthesizedInbetween(ib.name, float(ib.weight), off))
            warnings += w
        return SynthesizedExpression(expression.name, offsets, tuple(inbetweens), tuple(warnings))

    def expressions(self, expressions: Iterable[Expression]) -> Iterator[SynthesizedExpression]:
        """Stream: synthesize each expression as it is drawn from ``expressions``, results in order.

        With ``threads`` > 1, up to ``threads`` + 1 expressions are in flight:
        ``expressions`` is drawn from in the calling thread (a reader of USD
        stages stays on it) while workers synthesize the ones before. An
        error in a shape is raised when that shape's turn comes, as it
        would be one after the other.
        """
        if self.threads == 1:
            for e in expressions:
                yield self.expression(e)
            return
        system = transfer_system(self.topology, self.options)
        if system is not None:  # made once, before any worker needs it
            self._integrators.get(*system)
        window: deque[Future] = deque()
        with ThreadPoolExecutor(self.threads, thread_name_prefix="blendsynth-shape") as pool:
            try:
                for e in expressions:
                    window.append(pool.submit(self.expression, e))
                    if len(window) > self.threads:
                        yield window.popleft().result()
                while window:
                    yield window.popleft().result()
            finally:  # abandoned or failed: the shapes not yet started are dropped
                for fut in window:
                    fut.cancel()


def synthesize(
    characters: CharacterSet,
    target,
    expressions: Iterable[Expression] = (),
    options: SynthOptions = SynthOptions(),
    progress=None,
) -> SynthResult:
    """Compose and synthesize in one call, keeping every result in memory."""
    kwargs = {} if progress is None else {"progress": progress}
    composition = compose(characters, target, options, **kwargs)
    synth = Synthesizer(characters, composition, target, options)
    return SynthResult(composition, synth.neutral(), list(synth.expressions(expressions)))
