"""`blendsynth diff A B`: what changed between two characters (two results, or any two on one topology).

The neutral and every expression and inbetween are compared point by point
(RMS and largest distance, where it is), in A's units and up axis: B's points
are converted by the two stages' metersPerUnit and upAxis first (as
``--convert-units`` converts a character), so the same numbers in metres
instead of centimetres, or Z up instead of Y, differ; for
results, each character's weight: on how many vertices it moved by more
than the weight tolerance, and by how much at most. A pipeline gates on the
exit code: 1 when anything differs beyond the tolerances.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np
from pxr import Usd, UsdGeom

from ..errors import StageError
from ..geometry.topology import Topology, first_topology_difference
from . import tokens
from .layer_data import JSONObject, JSONValue
from .load import concatenate_meshes
from .read import CharacterSource
from .refs import StageRef
from .shapes import Expressions
from .units import UNIT_RTOL, Units
from .schema import has_api


@dataclass(frozen=True)
class Distance:
    """How far one side's points are from the other's: RMS and largest distance, and where that is."""

    rms: float
    largest: float
    at_point: int

    def to_json(self) -> JSONObject:
        return {"rms": self.rms, "largest": self.largest, "at_point": self.at_point}

    def text(self) -> str:
        return f"RMS {self.rms:.4g}, largest {self.largest:.4g} (point {self.at_point})"


@dataclass(frozen=True)
class WeightChange:
    """How one character's weight changed: on how many vertices beyond the tolerance, by how much at most, where."""

    vertices: int
    largest: float  # signed: B's weight minus A's
    at_point: int

    def to_json(self) -> JSONObject:
        return {"vertices": self.vertices, "largest": self.largest, "at_point": self.at_point}


@dataclass(frozen=True, kw_only=True)
class StageDiff:
    """What differs between the characters of stages ``a`` and ``b`` (``differ``: beyond the tolerances)."""

    a: str
    b: str
    tolerance: float
    weight_tolerance: float
    units_a: Units
    units_b: Units
    converted: bool  # B's points compared in A's units and up axis
    neutral: Distance
    expressions: Mapping[str, Distance]  # "expr" and "expr/inbetween"
    only_in_a: list[str]
    only_in_b: list[str]
    weights: Mapping[str, WeightChange] | None  # character -> change, when both are results
    differ: bool

    def to_json(self) -> JSONObject:
        out: dict[str, JSONValue] = {
            "a": self.a,
            "b": self.b,
            "tolerance": self.tolerance,
            "weight_tolerance": self.weight_tolerance,
            "units": {"a": self.units_a.to_json(), "b": self.units_b.to_json(), "converted": self.converted},
            "neutral": self.neutral.to_json(),
            "expressions": {name: d.to_json() for name, d in self.expressions.items()},
            "only_in_a": self.only_in_a,
            "only_in_b": self.only_in_b,
        }
        if self.weights is not None:
            out["weights"] = {c: w.to_json() for c, w in self.weights.items()}
        out["differ"] = self.differ
        return out


@dataclass(kw_only=True)
class _Side:
    src: CharacterSource
    points: np.ndarray
    starts: np.ndarray
    topology: Topology
    plan: Expressions
    weights: dict[str, np.ndarray] | None = None  # character -> (n,) weight, for results

    def shapes(self, name: str) -> dict[str, np.ndarray]:
        """{"expr": (n, 3) offsets, "expr/inbetween": ...} of one expression (read when asked)."""
        off, ibs = self.src.joined_shape(self.starts, name, self.plan[name])
        return {name: off, **{f"{name}/{ib}": o for ib, o in ibs.items()}}


def _read(arg: str, like: _Side | None = None) -> _Side:
    """One side, its points in ``like``'s units and up axis when given."""
    src = CharacterSource(StageRef.parse(arg), Usd.TimeCode.Default(), "character")
    if like is not None:
        src.set_conversion(like.src, convert=True)
    src.find_meshes()
    topo, starts = concatenate_meshes(src.meshes)
    side = _Side(src=src, points=np.concatenate([m.points for m in src.meshes]), starts=starts, topology=topo, plan=src.find_expressions())
    prims = [src.stage.GetPrimAtPath(m.prim_path) for m in src.meshes]
    if all(has_api(p, tokens.RESULT_API) for p in prims):
        side.weights = {}
        for i, (p, ms) in enumerate(zip(prims, src.meshes)):
            chars = list(p.GetAttribute(tokens.CHARACTERS_ATTR).Get() or [])
            w = np.asarray(UsdGeom.PrimvarsAPI(p).GetPrimvar(tokens.WEIGHTS_PRIMVAR).Get(), dtype=np.float64)
            w = w.reshape(ms.topology.n_points, len(chars))
            sl = slice(int(starts[i]), int(starts[i + 1]))
            for j, c in enumerate(chars):
                side.weights.setdefault(c, np.zeros(topo.n_points))[sl] = w[:, j]
    return side


def _distance(a: np.ndarray, b: np.ndarray) -> Distance:
    d = np.linalg.norm(a - b, axis=1)
    worst = int(np.argmax(d)) if d.size else 0
    return Distance(rms=float(np.sqrt((d**2).mean())) if d.size else 0.0, largest=float(d.max()) if d.size else 0.0, at_point=worst)


@dataclass
class _Shapes:
    expressions: dict[str, Distance] = field(default_factory=dict)
    only_in_a: list[str] = field(default_factory=list)
    only_in_b: list[str] = field(default_factory=list)


def _compare_shapes(A: _Side, B: _Side) -> _Shapes:
    out = _Shapes()
    for expr in dict.fromkeys([*A.plan, *B.plan]):  # one expression of each side in memory at a time
        a_shapes = A.shapes(expr) if expr in A.plan else {}
        b_shapes = B.shapes(expr) if expr in B.plan else {}
        for name in dict.fromkeys([*a_shapes, *b_shapes]):
            if name not in b_shapes:
                out.only_in_a.append(name)
            elif name not in a_shapes:
                out.only_in_b.append(name)
            else:
                out.expressions[name] = _distance(a_shapes[name], b_shapes[name])
    return out


def _compare_weights(A: _Side, B: _Side, weight_tolerance: float) -> dict[str, WeightChange] | None:
    if A.weights is None or B.weights is None:
        return None
    out = {}
    for c in dict.fromkeys([*A.weights, *B.weights]):
        wa = A.weights.get(c, np.zeros(len(A.points)))
        wb = B.weights.get(c, np.zeros(len(B.points)))
        delta = wb - wa
        moved = np.abs(delta) > weight_tolerance
        peak = int(np.argmax(np.abs(delta)))
        out[c] = WeightChange(vertices=int(moved.sum()), largest=float(delta[peak]), at_point=peak)
    return out


def diff_stages(a: str, b: str, tolerance: float = 0.0, weight_tolerance: float = 0.0) -> StageDiff:
    """What differs between the characters of stages ``a`` and ``b`` (see the module docstring)."""
    A = _read(a)
    B = _read(b, like=A)
    diff = first_topology_difference(A.topology, B.topology)
    if diff:
        raise StageError(f"{b}: not the topology of {a} ({diff}); diff compares characters on one topology")
    neutral = _distance(A.points, B.points)
    shapes = _compare_shapes(A, B)
    weights = _compare_weights(A, B, weight_tolerance)
    largest = max([neutral.largest] + [e.largest for e in shapes.expressions.values()])
    weights_moved = sum(w.vertices for w in (weights or {}).values())
    return StageDiff(
        a=a,
        b=b,
        tolerance=tolerance,
        weight_tolerance=weight_tolerance,
        units_a=A.src.units,
        units_b=B.src.units,
        converted=_units_differ(A, B),
        neutral=neutral,
        expressions=shapes.expressions,
        only_in_a=shapes.only_in_a,
        only_in_b=shapes.only_in_b,
        weights=weights,
        differ=bool(largest > tolerance or weights_moved or shapes.only_in_a or shapes.only_in_b),
    )


def _units_differ(a: _Side, b: _Side) -> bool:
    return bool(abs(a.src.meters_per_unit - b.src.meters_per_unit) > UNIT_RTOL * a.src.meters_per_unit or a.src.up_axis != b.src.up_axis)


def format_diff(d: StageDiff) -> str:
    """The words of ``diff_stages``."""
    lines = [f"{d.a} -> {d.b}"]
    if d.converted:
        a, b = d.units_a, d.units_b
        lines.append(
            f"  units: {d.b} (metersPerUnit {b.meters_per_unit:g}, upAxis {b.up_axis}) compared in {d.a}'s "
            f"(metersPerUnit {a.meters_per_unit:g}, upAxis {a.up_axis})"
        )
    lines.append(f"  neutral: {d.neutral.text()}")
    for c, w in (d.weights or {}).items():
        if w.vertices:
            lines.append(
                f"  weight of {c}: {'+' if w.largest > 0 else ''}{w.largest:.3f} at most (point {w.at_point}), moved on {w.vertices:,} vertices"
            )
    for name, e in d.expressions.items():
        if e.largest > d.tolerance:
            lines.append(f"  {name}: {e.text()}")
    same = [name for name, e in d.expressions.items() if e.largest <= d.tolerance]
    if same:
        lines.append(f"  {len(same)} expression(s) the same within {d.tolerance:g}")
    for only, where in ((d.only_in_a, d.a), (d.only_in_b, d.b)):
        if only:
            lines.append(f"  only in {where}: {', '.join(only)}")
    lines.append(
        f"  {'they differ' if d.differ else 'no difference'} beyond the tolerances (points {d.tolerance:g}, weights {d.weight_tolerance:g})"
    )
    return "\n".join(lines) + "\n"
