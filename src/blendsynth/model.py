"""Plain data that flows through blendsynth (no USD objects inside).

read → ``CharacterSet`` + target points → compose → ``Composition`` →
synthesize → neutral + ``SynthesizedExpression``s → author.
"""

from __future__ import annotations

from collections.abc import Mapping, MutableMapping, Sequence
from dataclasses import dataclass, field, fields
from typing import TYPE_CHECKING, Any

import numpy as np

from .errors import InputError
from .geometry.sampling import Sampling
from .geometry.topology import Topology, first_topology_difference

if TYPE_CHECKING:
    from .geometry.descriptors import DescriptorTerm
    from .geometry.symmetry import Mirror


def check_points(points, n_points: int, what: str) -> np.ndarray:
    """(n, 3) finite float64 copy of ``points`` or an InputError naming ``what``."""
    arr = np.asarray(points, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise InputError(f"{what}: points should have shape ({n_points}, 3), shape is {arr.shape}")
    if arr.shape[0] != n_points:
        raise InputError(f"{what}: has {arr.shape[0]} points, the topology has {n_points}")
    problem = unusable_points(arr)
    if problem is not None:
        text, guess = problem
        raise InputError(f"{what}: {text}" + (f"; {guess}move it back" if guess else ""))
    return arr


def unusable_points(points: np.ndarray) -> tuple[str, str] | None:
    """What makes (n, 3) ``points`` unusable, in words, with a guess at why ("a stray point? "), or
    None: the first point not finite, else the first beyond ``MAX_COORDINATE``, and how many such."""
    bad = ~np.isfinite(points).all(axis=1)
    if bad.any():
        return f"point {int(np.argmax(bad))} is not finite ({int(bad.sum())} such points)", ""
    far = (np.abs(points) > MAX_COORDINATE).any(axis=1)
    if far.any():
        return (
            f"point {int(np.argmax(far))} is beyond +-{MAX_COORDINATE:g} from the origin ({int(far.sum())} such points)",
            "a stray point? ",
        )
    return None


#: how far from the origin a point may be (in any unit): beyond, its squares and products overflow
#: the solver's float32 and float64 sums (a vertex dragged off to 1e30 in a modeller, say)
MAX_COORDINATE = 1e12


@dataclass(frozen=True, eq=False)
class CharacterSet:
    """Training characters on one shared topology.

    names : K unique names, neutrals : (K, n, 3) float64
    """

    names: tuple[str, ...]
    neutrals: np.ndarray
    topology: Topology

    @classmethod
    def build(cls, names: Sequence[str], neutrals, topology: Topology | Sequence[Topology]) -> CharacterSet:
        """Validate and assemble. ``topology`` may be one per character; they must agree."""
        names = tuple(str(n) for n in names)
        if len(names) < 2:
            raise InputError(f"need at least 2 training characters, got {len(names)}")
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise InputError(f"training character names must be unique; repeated: {', '.join(dup)}")
        if any(not n for n in names):
            raise InputError("a training character has an empty name")
        if isinstance(topology, Topology):
            topo = topology
        else:
            topos = list(topology)
            if len(topos) != len(names):
                raise InputError(f"got {len(topos)} topologies for {len(names)} characters")
            topo = topos[0]
            for name, t in zip(names[1:], topos[1:]):
                diff = first_topology_difference(topo, t)
                if diff:
                    raise InputError(f"character {name!r} does not share the topology of {names[0]!r}: {diff}")
        if len(neutrals) != len(names):
            raise InputError(f"got {len(neutrals)} neutrals for {len(names)} characters")
        pts = np.stack([check_points(p, topo.n_points, f"character {n!r} neutral") for n, p in zip(names, neutrals)])
        return cls(names, pts, topo)

    @property
    def n_characters(self) -> int:
        return len(self.names)

    def index(self, name: str) -> int:
        try:
            return self.names.index(name)
        except ValueError:
            raise InputError(f"unknown character {name!r}; the characters are {', '.join(self.names)}") from None


def repeated_index(indices: np.ndarray | None) -> int | None:
    """The smallest point index listed twice (in a BlendShape's pointIndices UsdSkel would add their offsets), or None."""
    if indices is None or len(indices) < 2:
        return None
    if (np.diff(indices) > 0).all():  # increasing, as writers list them: no repeat, in one pass
        return None
    counts = np.bincount(indices)  # linear in the points too: no sort per shape (decision 018)
    dup = np.flatnonzero(counts > 1)
    return int(dup[0]) if dup.size else None


@dataclass(frozen=True, eq=False)
class SparseOffsets:
    """(n, 3) offsets that are zero but at ``indices``: what a UsdSkel BlendShape
    with ``pointIndices`` holds, without the dense array.

    Accepted wherever an expression's (n, 3) offsets are; ``np.asarray(s)``
    (or ``s.dense()``) gives the dense array. The Synthesizer works on the
    listed rows alone, and its result is the dense array's, bit for bit.

    n_points : the mesh's point count; indices : (m,) distinct point indices in
    [0, n_points); values : (m, 3) the offsets at those points.
    """

    n_points: int
    indices: np.ndarray
    values: np.ndarray

    def __post_init__(self):
        idx = np.asarray(self.indices)
        if idx.ndim != 1 or (idx.size and not np.issubdtype(idx.dtype, np.integer)):
            raise InputError(f"sparse offsets: indices should be a 1-D integer array, got shape {idx.shape} of {idx.dtype}")
        idx = idx.astype(np.int64, copy=False)
        val = np.asarray(self.values, dtype=np.float64)
        if val.shape != (idx.size, 3):
            raise InputError(f"sparse offsets: values should have shape ({idx.size}, 3) for {idx.size} indices, shape is {val.shape}")
        if idx.size and (idx.min() < 0 or idx.max() >= self.n_points):
            bad = int(idx[(idx < 0) | (idx >= self.n_points)][0])
            raise InputError(f"sparse offsets: index {bad} is outside 0..{self.n_points - 1}")
        twice = repeated_index(idx)
        if twice is not None:
            raise InputError(f"sparse offsets: point {twice} is listed more than once")
        object.__setattr__(self, "n_points", int(self.n_points))
        object.__setattr__(self, "indices", idx)
        object.__setattr__(self, "values", val)

    @classmethod
    def checked_by_caller(cls, n_points: int, indices: np.ndarray, values: np.ndarray) -> SparseOffsets:
        """Without the checks, for a reader that made them itself (int64 indices, in range,
        distinct; (m, 3) float64 values): they cost a sort per shape."""
        out = object.__new__(cls)
        for name, value in (("n_points", int(n_points)), ("indices", indices), ("values", values)):
            object.__setattr__(out, name, value)
        return out

    @property
    def shape(self) -> tuple[int, int]:
        return (self.n_points, 3)

    @property
    def nbytes(self) -> int:
        return self.indices.nbytes + self.values.nbytes

    def dense(self) -> np.ndarray:
        """The (n, 3) float64 array (zero at the points not listed)."""
        out = np.zeros((self.n_points, 3))
        out[self.indices] = self.values
        return out

    def __array__(self, dtype=None, copy=None):
        out = self.dense()
        return out if dtype is None else out.astype(dtype, copy=False)


@dataclass(frozen=True, eq=False)
class Inbetween:
    """An inbetween of an expression: its offsets at ``weight`` of the shape.

    offsets : {character name: (n, 3) array or ``SparseOffsets``} for the characters that have it
    """

    name: str
    weight: float
    offsets: Mapping[str, np.ndarray | SparseOffsets]


@dataclass(frozen=True, eq=False)
class Expression:
    """One blendshape across the training characters (those lacking it are left out).

    offsets : {character name: (n, 3) offsets from that character's neutral, an
        array or ``SparseOffsets``}
    """

    name: str
    offsets: Mapping[str, np.ndarray | SparseOffsets]
    inbetweens: tuple[Inbetween, ...] = ()

    @classmethod
    def from_points(
        cls,
        name: str,
        points: Mapping[str, np.ndarray],
        characters: CharacterSet,
        inbetweens: Sequence[tuple[str, float, Mapping[str, np.ndarray]]] = (),
    ) -> Expression:
        """Build from absolute shapes (and absolute inbetween shapes)."""

        def offsets(shapes):
            return {c: np.asarray(p, dtype=np.float64) - characters.neutrals[characters.index(c)] for c, p in shapes.items()}

        return cls(name, offsets(points), tuple(Inbetween(n, float(w), offsets(s)) for n, w, s in inbetweens))


@dataclass(frozen=True)
class PoolStats:
    """What the pruned search's rounds over the regions' lists did: its rounds, those of them with
    belief propagation (the others only swap regions' characters), the samples it searched and
    the (sample, set) pairs they weighed (summed over the rounds), the longest list (sets), the
    (sample, set) fits made and its seconds."""

    rounds: int = 0
    propagated: int = 0
    samples: int = 0
    weighed: int = 0
    sets: int = 0
    fitted: int = 0
    seconds: float = 0.0

    def to_json(self) -> dict[str, float]:
        """Every figure as a float, in the fields' order (the report's "pool")."""
        return {f.name: float(getattr(self, f.name)) for f in fields(self)}


@dataclass
class SolverReport:
    """What the composition solver did, for logs and for the result's provenance."""

    n_vertices: int = 0
    n_components: int = 0
    n_samples: int = 0
    n_confident_samples: int = 0
    n_unary_solved: int = 0  # samples whose candidate sets were fitted (all, unless warm-started)
    n_locked_vertices: int = 0  # vertices whose weights and labels a --lock kept
    n_labels: int = 0
    bp_iterations: int = 0
    bp_converged: bool = False
    bp_stop_reason: str = ""
    bp_energy: float = 0.0
    bp_message_updates: int = 0
    energies: list[float] = field(default_factory=list)
    frame_shift: list[float] | None = None  # the position term's frame translation (Composition.frame_shift)
    timings: MutableMapping[str, float] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)  # worth knowing, never a failure
    #: the pruned search's rounds over the regions' lists (None without them: ``{}`` in to_dict): its
    #: rounds, the samples it searched and the (sample, set) pairs they weighed (summed over the
    #: rounds), the longest list (sets), the (sample, set) fits made and its seconds
    pool: PoolStats | None = None
    #: where belief propagation started: "warm" (the last solve's messages: an edit) or "cold"
    #: (afresh: a cold solve, or a warm one of a new sculpt). Not in to_dict: an exact
    #: result's provenance is ``synth``'s.
    bp_start: str = "cold"

    def to_dict(self) -> dict[str, Any]:
        """The report as JSON (a job report's and the provenance's "solver")."""
        return {
            "n_vertices": self.n_vertices,
            "n_components": self.n_components,
            "n_samples": self.n_samples,
            "n_confident_samples": self.n_confident_samples,
            "n_unary_solved": self.n_unary_solved,
            "n_locked_vertices": self.n_locked_vertices,
            "n_labels": self.n_labels,
            "bp_iterations": self.bp_iterations,
            "bp_converged": self.bp_converged,
            "bp_stop_reason": self.bp_stop_reason,
            "bp_energy": float(self.bp_energy),
            "bp_message_updates": int(self.bp_message_updates),
            "energies": [float(e) for e in self.energies],
            "frame_shift": None if self.frame_shift is None else [float(v) for v in self.frame_shift],
            "timings": {k: float(v) for k, v in self.timings.items()},
            "warnings": list(self.warnings),
            "notes": list(self.notes),
            "pool": {} if self.pool is None else self.pool.to_json(),
        }


@dataclass(eq=False)
class Composition:
    """Which characters make up the new one, where.

    subsets : (L, n_k) the label table (character indices of each candidate set)
    labels : (n,) label of every vertex (that of its sample)
    weights : (n, K) convex rows
    residual : (n,) descriptor misfit at each vertex with its weights (units of
        the descriptor: a length for ``edges``); None while deferred
        (``Composer.compose(residual=False)``: ``Composer.residual_of`` computes it)
    rotations, translations : (K, 3, 3), (K, 3) the rigid alignment applied to
        each character (identity when alignment is off)
    mirror : the sculpt's ``geometry.symmetry.Mirror`` when the composition was
        made symmetric (``symmetry`` option), else None
    transition_maps : (S, 3, 3) each sample's fitted transition map A (its fit's edges are
        the blend of the characters' plus A times the sculpt's; ``geometry.transitions``),
        or None when the transition term is off
    frame_shift : (3,) the translation that put the sculpt in the characters' frame for the
        position term (``geometry.frame``; the sculpt minus it lies among them), or None when
        the term is off
    """

    characters: tuple[str, ...]
    subsets: np.ndarray
    labels: np.ndarray
    weights: np.ndarray
    residual: np.ndarray | None
    sampling: Sampling
    rotations: np.ndarray
    translations: np.ndarray
    report: SolverReport
    mirror: Mirror | None = None
    transition_maps: np.ndarray | None = None
    #: what ``residual`` is computed from when it is deferred (``Composer.compose(residual=False)``):
    #: this composition's own descriptor terms, never another sculpt's
    residual_terms: list[DescriptorTerm] | None = field(default=None, repr=False, compare=False)

    @property
    def frame_shift(self) -> np.ndarray | None:
        """(3,) or None: the solver report's ``frame_shift`` as an array (see the class docstring)."""
        return None if self.report.frame_shift is None else np.asarray(self.report.frame_shift)

    def dominant(self) -> np.ndarray:
        """(n,) index of the character with the largest weight at each vertex."""
        return np.argmax(self.weights, axis=1)


@dataclass(frozen=True, eq=False)
class SynthesizedInbetween:
    name: str
    weight: float
    offsets: np.ndarray


@dataclass(frozen=True, eq=False)
class SynthesizedExpression:
    """A synthesized blendshape: offsets (n, 3) from the synthesized neutral."""

    name: str
    offsets: np.ndarray
    inbetweens: tuple[SynthesizedInbetween, ...] = ()
    warnings: tuple[str, ...] = ()


@dataclass(eq=False)
class SynthResult:
    """Everything synthesized, held in memory (use ``Synthesizer`` to stream instead)."""

    composition: Composition
    neutral: np.ndarray
    expressions: list[SynthesizedExpression]

    @property
    def warnings(self) -> list[str]:
        return list(self.composition.report.warnings) + [w for e in self.expressions for w in e.warnings]
