"""Gather a target and training characters from stages into the core's data.

Meshes are matched by their path relative to each character's root (a
character with a single Mesh matches any other single-Mesh character) and
concatenated (in sorted path order) into one topology, so that a head, its
eyes and its teeth are composed together as separate connected components.
Expressions are streamed: ``Inputs.expressions()`` reads one expression across
all characters at a time.
"""

from __future__ import annotations

import os
from collections import Counter
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from typing import TypeAlias

import numpy as np
from pxr import Tf, UsdSkel

from ..errors import InputError, StageError
from ..geometry.topology import Topology, first_topology_difference
from ..model import CharacterSet, Expression, Inbetween, SparseOffsets
from .read import CharacterSource
from .refs import StageRef, time_code
from .meshes import MeshSource
from .shapes import Offsets, ShapesByMesh
from .skin import SkinSource

#: expression -> character -> {mesh rel path: where the shape lives}
Plan: TypeAlias = Mapping[str, Mapping[str, ShapesByMesh]]
#: expression -> {inbetween: weight}
InbetweenWeights: TypeAlias = Mapping[str, Mapping[str, float]]


@dataclass(kw_only=True)
class Inputs:
    """Everything read from the input stages."""

    target: CharacterSource
    training: list[CharacterSource]
    mesh_paths: list[str]
    starts: np.ndarray  # (M + 1,) point offset of each mesh in the concatenation
    characters: CharacterSet
    target_points: np.ndarray
    plan: Plan  # expression -> character -> mesh -> source
    inbetween_weights: InbetweenWeights  # expression -> inbetween -> weight
    warnings: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)  # worth knowing, never a failure (not --strict's business)
    training_set: TrainingSet | None = None  # what attach_target built the inputs from (always set there)
    training_refs: list[str] | None = None  # as the job names its characters (default: their sources' refs)

    @property
    def skins(self) -> list[SkinSource] | None:
        return self._training().skins

    def _training(self) -> TrainingSet:
        if self.training_set is None:  # (attach_target always sets it)
            raise RuntimeError("Inputs built without their TrainingSet (build them with attach_target)")
        return self.training_set

    @property
    def training_texts(self) -> list[str]:
        return self.training_refs if self.training_refs is not None else [c.ref.text for c in self.training]

    @property
    def expression_names(self) -> list[str]:
        return list(self.plan)

    def shape_sizes(self, sample: int = 64) -> tuple[int, float]:
        """(shapes and inbetweens the job writes, the share of the points they move): from the
        plan, and the pointIndices of up to ``sample`` shapes of the first character (a cheap read)."""
        shapes = sum(1 + len(self.inbetween_weights.get(e, {})) for e in self.plan)
        first = self.training[0]
        n = self.characters.topology.n_points
        moved = []
        for per_char in list(self.plan.values())[:sample]:
            for src in per_char.get(first.name, {}).values():
                idx = None
                if src.kind == "blendshape":
                    idx = UsdSkel.BlendShape(first.stage.GetPrimAtPath(src.prim_path)).GetPointIndicesAttr().Get()
                moved.append(len(idx) if idx is not None and len(idx) else n / len(first.meshes))
        return shapes, (min(1.0, float(np.mean(moved)) * len(first.meshes) / n) if moved else 1.0)

    def mesh_slice(self, i: int) -> slice:
        return slice(int(self.starts[i]), int(self.starts[i + 1]))

    def expressions(self, names: Sequence[str] | None = None) -> Iterator[Expression]:
        """Yield each expression across the characters that have it, one at a time."""
        for name in names if names is not None else self.plan:
            yield self._training().read_expression(name, self._read_expression)

    def _read_expression(self, name: str) -> Expression:
        n = self.characters.topology.n_points
        per_char = self.plan[name]
        offsets: dict[str, Offsets] = {}
        ib_offsets: dict[str, dict[str, Offsets]] = {ib: {} for ib in self.inbetween_weights.get(name, {})}
        for char in self.training:
            meshes = per_char.get(char.name)
            if meshes is None:
                continue
            if len(char.meshes) == 1:  # one mesh: its (n, 3) offsets are the character's, no copy
                off, ibs = char.read_shape(char.meshes[0], meshes[char.meshes[0].rel_path], name)
                offsets[char.name] = off
                for ib, o in ibs.items():
                    ib_offsets[ib][char.name] = o
                continue
            pieces: list[tuple[int, Offsets]] = []
            ib_pieces: dict[str, list[tuple[int, Offsets]]] = {}
            for i, ms in enumerate(char.meshes):
                src = meshes.get(ms.rel_path)
                if src is None:
                    continue
                off, ibs = char.read_shape(ms, src, name)
                start = self.mesh_slice(i).start
                pieces.append((start, off))
                for ib, o in ibs.items():
                    ib_pieces.setdefault(ib, []).append((start, o))
            offsets[char.name] = _joined(pieces, n)
            for ib, parts in ib_pieces.items():
                ib_offsets[ib][char.name] = _joined(parts, n)
        # (model's Expression and Inbetween hold SparseOffsets too, as their docstrings say; their annotations say arrays)
        inbetweens = tuple(
            Inbetween(ib, w, ib_offsets[ib]) for ib, w in sorted(self.inbetween_weights.get(name, {}).items(), key=lambda kv: kv[1])
        )
        return Expression(name, offsets, inbetweens)


def _joined(pieces: list[tuple[int, Offsets]], n: int) -> Offsets:
    """One character's offsets over all its meshes from (first point, mesh offsets) pieces:
    sparse if every piece is (the points of the other meshes are not listed), else dense."""
    sparse = [(start, off) for start, off in pieces if isinstance(off, SparseOffsets)]
    if pieces and len(sparse) == len(pieces):
        return SparseOffsets.checked_by_caller(  # each piece checked by its reader; the meshes do not overlap
            n, np.concatenate([start + off.indices for start, off in sparse]), np.concatenate([off.values for _, off in sparse])
        )
    dense = np.zeros((n, 3))
    for start, off in pieces:
        dense[start : start + off.shape[0]] = np.asarray(off)
    return dense


def _refuse_repeats(chars: list[CharacterSource]) -> None:
    """The same character (file and prim, links resolved) given twice is a slip (it weighed double
    as ``Ada_2``), refused, unless each time it is named on purpose: ``A=ada.usd B=ada.usd``."""
    first: dict[tuple[str, str], CharacterSource] = {}
    for c in chars:
        key = (os.path.realpath(c.stage.GetRootLayer().realPath or c.ref.file), str(c.root.GetPath()))
        if key in first and not (c.ref.name and first[key].ref.name):
            raise InputError(
                f"{c.where()}: given twice as a training character ({first[key].ref.text} and {c.ref.text}); "
                "give each character once, or name both (A=FILE B=FILE) to weigh it twice on purpose"
            )
        first.setdefault(key, c)


def assign_names(chars: list[CharacterSource]) -> list[str]:
    """Give every training character a unique name, in place; returns notes on the renames.

    A character is named NAME when given as ``NAME=file.usd``, else after its
    root prim. Where root prims share a name (Blender exports every file
    under ``/root``; published heads sit at ``/Head``), each of those takes
    its file's stem, and a counter where stems collide too.
    """
    _refuse_repeats(chars)
    explicit = [c for c in chars if c.ref.name]
    seen: dict[str, CharacterSource] = {}
    for c in explicit:
        if c.name in seen:
            raise InputError(
                f"two training characters are given the name {c.name!r} ({seen[c.name].ref.text} and {c.ref.text}); name each once"
            )
        seen[c.name] = c
    implicit = [c for c in chars if not c.ref.name]
    counts = Counter(c.name for c in implicit)
    notes = []
    for c in implicit:
        if counts[c.name] > 1 or c.name in seen:
            stem = Tf.MakeValidIdentifier(os.path.splitext(os.path.basename(c.ref.file))[0])
            if stem != c.name:
                notes.append(f"{c.where()}: named {stem!r} after its file (root prims share the name {c.name!r})")
            c.name = stem
    used: set[str] = set()
    for c in [*explicit, *implicit]:
        base, i = c.name, 2
        while c.name in used:
            c.name = f"{base}_{i}"
            i += 1
        if c.name != base:
            notes.append(f"{c.where()}: named {c.name!r} ({base!r} is taken)")
        used.add(c.name)
    return notes


def concatenate_meshes(meshes: Sequence[MeshSource]) -> tuple[Topology, np.ndarray]:
    """One topology for several meshes (in order), and (M + 1,) the point offset of each."""
    starts = np.concatenate([[0], np.cumsum([m.topology.n_points for m in meshes])]).astype(np.int64)
    counts = np.concatenate([m.topology.face_counts for m in meshes])
    indices = np.concatenate([m.topology.face_indices + s for m, s in zip(meshes, starts[:-1])])
    return Topology.from_faces(counts, indices, int(starts[-1])), starts


def check_training_count(training: Sequence[str]) -> None:
    if len(training) < 2:
        raise InputError(f"need at least 2 training characters, got {len(training)}")


def load_inputs(
    target: str,
    training: Sequence[str],
    *,
    time: float | None = None,
    convert_units: bool = False,
    expressions: Sequence[str] | None = None,
    progress: Callable[[str, float], None] | None = None,
) -> Inputs:
    """Open, check and assemble the stages (see the module docstring); ``progress(stage, fraction)``
    hears of each character read."""
    tc = time_code(time)
    check_training_count(training)
    tgt = CharacterSource(StageRef.parse(target), tc, "target")
    chars = []
    for i, t in enumerate(training):
        if progress is not None:
            progress(f"read: character {i + 1} of {len(training)} ({t})", i / len(training))
        chars.append(CharacterSource(StageRef.parse(t), tc, "character"))
    return assemble_inputs(tgt, chars, convert_units=convert_units, expressions=expressions)


#: Expression offsets a long-lived process (a session, a batch worker) keeps in memory, at most:
#: W1 (25k points, 10 characters, 50 expressions) is ~0.3 GB; larger sets stream the rest.
EXPRESSION_MEMO_BYTES = 2 << 30
#: ... and at most this share of the memory the process may use (a batch worker's Dask
#: memory limit, else the machine's memory over its cores: one worker per core).
EXPRESSION_MEMO_SHARE = 0.25


def expression_memo_budget(memory_limit: float | None = None) -> int:
    """Bytes of expression offsets to memoize in this process (see EXPRESSION_MEMO_BYTES)."""
    if memory_limit is None:
        from ..threads import machine_memory

        memory_limit = machine_memory() / max(1, os.cpu_count() or 1)
    return int(min(EXPRESSION_MEMO_BYTES, EXPRESSION_MEMO_SHARE * memory_limit))


@dataclass(kw_only=True)
class TrainingSet:
    """The training characters read and checked once, reusable by every target in the same units.

    ``batch`` keeps one per worker for all the recipes that share it; ``convert``
    and ``synth`` build one per job. Expressions read once are memoized (up to
    ``memo_budget`` bytes), so later targets do not read them from USD again.
    """

    characters_src: list[CharacterSource]
    paths: list[str]  # the first character's mesh paths, relative to its root
    starts: np.ndarray
    characters: CharacterSet
    plan: Plan
    inbetween_weights: InbetweenWeights
    warnings: list[str]
    notes: list[str]
    units: tuple[float, str]  # the target units the characters were converted to
    skins: list[SkinSource] | None = None  # one per character when they are skinned
    memo_budget: int = 0  # bytes of expression offsets kept in memory (0 = stream from USD every time)
    _memo: dict[str, Expression] = field(default_factory=dict)
    _memo_bytes: int = 0

    def read_expression(self, name: str, reader: Callable[[str], Expression]) -> Expression:
        """The expression ``name``: memoized, else ``reader(name)`` (kept while the memo budget allows)."""
        hit = self._memo.get(name)
        if hit is not None:
            return hit
        expr = reader(name)
        size = sum(o.nbytes for o in expr.offsets.values()) + sum(o.nbytes for ib in expr.inbetweens for o in ib.offsets.values())
        if self._memo_bytes + size <= self.memo_budget:
            self._memo[name] = expr
            self._memo_bytes += size
        return expr


def prepare_training(
    chars: list[CharacterSource], reference: CharacterSource, *, convert_units: bool = False, memo_budget: int = 0
) -> TrainingSet:
    """Name, convert (to ``reference``'s units), read and cross-check the training characters."""
    notes = assign_names(chars)
    for src in chars:
        src.set_conversion(reference, convert_units)
        src.find_meshes()
    first = chars[0]
    first.read_templates()  # what the result copies from its meshes, now: never from its file later
    paths = [m.rel_path for m in first.meshes]
    for src in chars[1:]:
        _check_meshes(first, paths, src, f"character {src.name!r}")
    skins = check_skeletons(chars, [c.read_skin() for c in chars])  # may move skinned meshes to their bind pose
    notes += [n for c in chars for n in c.skin_notes]
    if skins and len({s.influences for s in skins}) > 1:
        notes.append(
            f"characters skin with up to {', '.join(str(s.influences) for s in skins)} joints per point; "
            f"the result keeps up to {max(s.influences for s in skins)}"
        )
    topo, starts = concatenate_meshes(first.meshes)
    characters = CharacterSet.build([c.name for c in chars], [np.concatenate([m.points for m in c.meshes]) for c in chars], topo)
    plan: dict[str, dict[str, ShapesByMesh]] = {}
    weights: dict[str, dict[str, float]] = {}
    warnings: list[str] = [w for c in chars for w in c.warnings]
    for c in chars:
        for name, meshes in c.find_expressions().items():
            plan.setdefault(name, {})[c.name] = meshes
            for shape in meshes.values():
                for ib, w in shape.inbetweens.items():
                    known = weights.setdefault(name, {}).setdefault(ib, w)
                    if abs(known - w) > 1e-6:
                        warnings.append(
                            f"{c.where(shape.prim_path)}: inbetween {ib!r} of {name!r} has weight {w:g} where another "
                            f"character uses {known:g}; using {known:g}"
                        )
    return TrainingSet(
        characters_src=chars,
        paths=paths,
        starts=starts,
        characters=characters,
        plan=plan,
        inbetween_weights=weights,
        warnings=warnings,
        notes=notes,
        units=(reference.meters_per_unit, reference.up_axis),
        skins=skins,
        memo_budget=memo_budget,
    )


def check_skeletons(chars: list[CharacterSource], skins: Sequence[SkinSource | None]) -> list[SkinSource] | None:
    """The characters' skins when all are skinned alike; None when none is; else one clear error.

    Joints must have the same names in the same order and one skinning method;
    influence counts may differ (the result keeps the largest).
    """
    if all(s is None for s in skins):
        return None
    first, sa = next((i, s) for i, s in enumerate(skins) if s is not None)
    a = chars[first]
    for c, s in zip(chars, skins):
        if s is None:
            raise StageError(
                f"{c.where()}: character {c.name!r} has no Skeleton but {a.name!r} has one ({a.where(sa.skeleton_path)}); "
                "skin every training character or none"
            )
        if s.joints != sa.joints:
            k = next((i for i, (x, y) in enumerate(zip(s.joints, sa.joints)) if x != y), min(len(s.joints), len(sa.joints)))
            mine = s.joints[k] if k < len(s.joints) else "nothing"
            theirs = sa.joints[k] if k < len(sa.joints) else "nothing"
            raise StageError(
                f"{c.where(s.skeleton_path)}: the skeletons of {a.name!r} and {c.name!r} differ: joint {k} is "
                f"{theirs!r} in {a.name!r} but {mine!r} in {c.name!r} ({len(sa.joints)} vs {len(s.joints)} joints); "
                "give the training characters one skeleton"
            )
        if s.method != sa.method:
            raise StageError(f"{c.where(s.skeleton_path)}: {a.name!r} skins with {sa.method} but {c.name!r} with {s.method}")
    return [s for s in skins if s is not None]  # (every one, checked above)


def _by_mesh_name(paths: list[str], src: CharacterSource) -> bool:
    """Put ``src``'s meshes in the order of ``paths`` by their Mesh prims' names, when their paths
    differ but the names match one to one (unique in each): Blender's USD exporter puts an object
    skinned to an armature under the armature's SkelRoot (``Rig/Head/Head``) and an unrigged one
    under its own (``Head/Head``), and the add-on writes a sculpt's meshes by name (``Head``)."""
    mine = {m.rel_path.rsplit("/", 1)[-1]: m for m in src.meshes}
    names = [p.rsplit("/", 1)[-1] for p in paths]
    if len(mine) == len(src.meshes) == len(set(names)) == len(names) and set(mine) == set(names):
        src.meshes[:] = [mine[n] for n in names]
        return True
    return False


def _check_meshes(first: CharacterSource, paths: list[str], src: CharacterSource, who: str) -> None:
    mine = [m.rel_path for m in src.meshes]
    # one-mesh characters match whatever the mesh is called (e.g. a target
    # given as its Mesh prim, or a recipe applied to the Mesh itself)
    single = (len(mine) == 1 and len(paths) == 1) or (set(mine) != set(paths) and _by_mesh_name(paths, src))
    missing = [] if single else sorted(set(paths) - set(mine))
    extra = [] if single else sorted(set(mine) - set(paths))
    if missing:
        raise StageError(f"{src.where()}: {who} has no Mesh {missing[0]!r} that {first.name!r} has ({first.where()})")
    if extra:
        raise StageError(f"{src.where()}: {who} has a Mesh {extra[0]!r} with no counterpart in {first.name!r}")
    for a, b in zip(first.meshes, src.meshes):
        diff = first_topology_difference(a.topology, b.topology)
        if diff:
            raise StageError(f"{src.where(b.prim_path)}: {who} does not share the topology of {first.name!r}: {diff}")


def attach_target(training: TrainingSet, tgt: CharacterSource, *, expressions: Sequence[str] | None = None) -> Inputs:
    """The Inputs of one job: a target sculpt over a prepared training set."""
    if (tgt.meters_per_unit, tgt.up_axis) != tuple(training.units):
        mpu, up = training.units
        raise StageError(
            f"{tgt.ref.file}: the target is now in metersPerUnit {tgt.meters_per_unit:g}, upAxis {tgt.up_axis}, "
            f"but the training characters were read for metersPerUnit {mpu:g}, upAxis {up}; "
            "save it in those units (or start again for new ones)"
        )
    tgt.set_conversion(tgt, False)
    same = [
        c.name
        for c in training.characters_src
        if c.root.GetPath() == tgt.root.GetPath() and os.path.realpath(c.ref.file) == os.path.realpath(tgt.ref.file)
    ]
    tgt.find_meshes()
    _check_meshes(training.characters_src[0], training.paths, tgt, "the target")
    target_points = np.concatenate([m.points for m in tgt.meshes])
    plan = training.plan
    if expressions is not None:
        unknown = [e for e in expressions if e not in plan]
        if unknown:
            raise InputError(f"no training character has expression {unknown[0]!r}; they have: {', '.join(plan) or 'none'}")
        plan = {e: plan[e] for e in expressions}
    warnings = list(tgt.warnings) + list(training.warnings)
    if same:  # allowed (the result then reproduces it), but never silently
        warnings.append(
            f"{tgt.where()}: the target is also training character {same[0]!r}, so the result reproduces it; "
            "leave it out of --training to synthesize from the others"
        )
    return Inputs(
        target=tgt,
        training=training.characters_src,
        mesh_paths=training.paths,
        starts=training.starts,
        characters=training.characters,
        target_points=target_points,
        plan=plan,
        inbetween_weights=training.inbetween_weights,
        warnings=warnings,
        notes=list(training.notes),
        training_set=training,
    )


def assemble_inputs(
    tgt: CharacterSource,
    chars: list[CharacterSource],
    *,
    convert_units: bool = False,
    expressions: Sequence[str] | None = None,
) -> Inputs:
    """Check a target and characters already found (on their own or a shared stage) and assemble them."""
    return attach_target(prepare_training(chars, tgt, convert_units=convert_units), tgt, expressions=expressions)
