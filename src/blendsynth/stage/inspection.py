"""What ``blendsynth inspect`` reports of a stage, as records: ``to_json()`` is ``inspect --json``'s
output, ``lines()`` its text (``inspect.inspect_stage`` reads them; ``inspect.format_text`` prints them)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field

from .findings import Finding
from .layer_data import JSONObject, JSONValue
from .recipe import Recipe
from .units import Units


@dataclass(frozen=True, kw_only=True)
class MeshInfo:
    """One Mesh of a character: its path under the root and its size."""

    path: str
    points: int
    faces: int
    components: int

    def to_json(self) -> JSONObject:
        return {"path": self.path, "points": self.points, "faces": self.faces, "components": self.components}


@dataclass(frozen=True, kw_only=True)
class ExpressionInfo:
    """One expression of a character: the meshes it moves, how it is stored, its inbetweens (by weight)."""

    name: str
    meshes: list[str]
    stored_as: list[str]  # "blendshape", "mesh"
    inbetweens: list[tuple[str, float]]  # (name, weight), by weight

    def to_json(self) -> JSONObject:
        return {"name": self.name, "meshes": self.meshes, "stored_as": self.stored_as, "inbetweens": [list(t) for t in self.inbetweens]}


@dataclass(frozen=True, kw_only=True)
class CharacterInfo:
    """A character as blendsynth reads it: its prim, units, meshes and expressions."""

    name: str
    prim: str
    units: Units
    meshes: list[MeshInfo]
    expressions: list[ExpressionInfo]

    def to_json(self) -> JSONObject:
        return {
            "name": self.name,
            "prim": self.prim,
            "units": self.units.to_json(),
            "meshes": [m.to_json() for m in self.meshes],
            "expressions": [e.to_json() for e in self.expressions],
        }

    def lines(self, indent: str = "  ") -> list[str]:
        u = self.units
        out = [f"{indent}character {self.name} at {self.prim} ({u.meters_per_unit:g} m/unit, {u.up_axis} up)"]
        for m in self.meshes:
            out.append(f"{indent}  mesh {m.path}: {m.points} points, {m.faces} faces, {m.components} components")
        if not self.expressions:
            return out + [f"{indent}  no expressions"]
        out.append(f"{indent}  {len(self.expressions)} expressions:")
        for e in self.expressions:
            ib = ", ".join(f"{n} @ {w:g}" for n, w in e.inbetweens)
            out.append(f"{indent}    {e.name} ({'/'.join(e.stored_as)} on {', '.join(e.meshes)}){'; inbetweens ' + ib if ib else ''}")
        return out


@dataclass(kw_only=True)
class RecipeInfo:
    """One recipe prim: the recipe read (None where it does not read), the training characters it
    resolves to (None where they do not), and the error that stopped either."""

    prim: str
    recipe: Recipe | None = None
    characters: list[CharacterInfo] | None = None
    error: str | None = None

    def missing_expressions(self) -> Mapping[str, list[str]]:
        """{character: the expressions some other character has and it lacks}."""
        chars = self.characters or []
        union = list(dict.fromkeys(e.name for c in chars for e in c.expressions))
        return {c.name: [e for e in union if e not in {x.name for x in c.expressions}] for c in chars}

    def to_json(self) -> JSONObject:
        out: dict[str, JSONValue] = {"prim": self.prim}
        r = self.recipe
        if r is not None:
            job = {k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(r.job).items()}
            out.update(parameters=r.options.to_dict(), training=r.training, output=r.output, **job)
        if self.characters is not None:
            out["characters"] = [c.to_json() for c in self.characters]
            out["missing_expressions"] = self.missing_expressions()
        if self.error is not None:
            out["error"] = self.error
        return out

    def lines(self) -> list[str]:
        out = [f"  recipe at {self.prim}"]
        if self.error is not None or self.recipe is None:
            return out + [f"    error: {self.error}"]
        out.append("    parameters: " + ", ".join(f"{k}={v}" for k, v in self.recipe.options.to_dict().items()))
        out.append(f"    output: {self.recipe.output}")
        for c in self.characters or []:
            out += c.lines(indent="    ")
        for name, missing in self.missing_expressions().items():
            if missing:
                out.append(f"    {name} lacks: {', '.join(missing)}")
        return out


@dataclass(frozen=True)
class WeightStats:
    """One character's weight over a result mesh."""

    mean: float
    max: float
    dominant_share: float  # of the vertices where it weighs most

    def to_json(self) -> JSONObject:
        return {"mean": self.mean, "max": self.max, "dominant_share": self.dominant_share}


@dataclass(frozen=True)
class ResidualStats:
    """A result mesh's residual (all None: the primvar is authored with no values)."""

    mean: float | None = None
    p99: float | None = None
    max: float | None = None

    def to_json(self) -> JSONObject:
        return {} if self.mean is None else {"mean": self.mean, "p99": self.p99, "max": self.max}


@dataclass(frozen=True)
class SolverInfo:
    """The solver's record on a result mesh (None where unauthored)."""

    iterations: int | None
    stop_reason: str | None
    energy: float | None

    def to_json(self) -> JSONObject:
        return {"iterations": self.iterations, "stop_reason": self.stop_reason, "energy": self.energy}


@dataclass(frozen=True, kw_only=True)
class ResultInfo:
    """One result mesh: its characters and their weights, its residual, the solver, its blend shapes."""

    mesh: str
    characters: list[str]
    solver: SolverInfo
    blend_shapes: list[str]
    weights: Mapping[str, WeightStats] | None = None  # None: no weights of the right size
    residual: ResidualStats | None = None  # None: no residual primvar

    def to_json(self) -> JSONObject:
        out: dict[str, JSONValue] = {"mesh": self.mesh, "characters": self.characters}
        if self.weights is not None:
            out["weights"] = {c: w.to_json() for c, w in self.weights.items()}
        if self.residual is not None:
            out["residual"] = self.residual.to_json()
        out["solver"] = self.solver.to_json()
        out["blend_shapes"] = self.blend_shapes
        return out

    def lines(self) -> list[str]:
        out = [f"  result mesh {self.mesh}: {len(self.blend_shapes)} blend shapes"]
        s = self.solver
        out.append(f"    solver: {s.iterations} BP iteration{'s' * (s.iterations != 1)} ({s.stop_reason}), energy {s.energy:.4g}")
        for c, st in (self.weights or {}).items():
            out.append(f"    {c:>12s}: mean weight {st.mean:.3f}, max {st.max:.3f}, dominant on {st.dominant_share * 100:.1f}% of vertices")
        r = self.residual
        if r is not None and r.mean is not None:
            out.append(f"    residual: mean {r.mean:.4g}, 99th percentile {r.p99:.4g}, max {r.max:.4g}")
        return out


@dataclass(frozen=True, kw_only=True)
class StageUnits:
    """The stage's metersPerUnit and upAxis, and whether each is authored (else USD's fallback)."""

    meters_per_unit: float
    meters_per_unit_authored: bool
    up_axis: str
    up_axis_authored: bool

    def to_json(self) -> JSONObject:
        return {
            "metersPerUnit": self.meters_per_unit,
            "metersPerUnit_authored": self.meters_per_unit_authored,
            "upAxis": self.up_axis,
            "upAxis_authored": self.up_axis_authored,
        }


@dataclass(kw_only=True)
class InspectReport:
    """What ``inspect`` sees on a stage: a character, recipes or results, and (``--check``) the findings."""

    file: str
    default_prim: str | None
    stage_units: StageUnits
    kind: str  # "character", "recipe" or "result"
    character: CharacterInfo | None = None
    recipes: list[RecipeInfo] = field(default_factory=list)
    results: list[ResultInfo] = field(default_factory=list)
    provenance: JSONObject | None = None  # a result's, as its layer records it
    findings: list[Finding] | None = None  # validate's, with --check

    def to_json(self) -> JSONObject:
        out: dict[str, JSONValue] = {"file": self.file, "defaultPrim": self.default_prim, "stage_units": self.stage_units.to_json()}
        out["kind"] = self.kind
        if self.character is not None:
            out["character"] = self.character.to_json()
        if self.recipes:
            out["recipes"] = [r.to_json() for r in self.recipes]
        if self.results:
            out["results"] = [r.to_json() for r in self.results]
            if self.provenance is not None:
                out["provenance"] = self.provenance
        if self.findings is not None:
            out["findings"] = [f.to_json() for f in self.findings]
        return out

    def lines(self) -> list[str]:
        lines = [f"{self.file}: a {self.kind} stage (defaultPrim {self.default_prim})"]
        u = self.stage_units
        lines.append(
            f"  units: metersPerUnit {u.meters_per_unit:g}{'' if u.meters_per_unit_authored else ' (not authored: fallback)'}, "
            f"upAxis {u.up_axis}{'' if u.up_axis_authored else ' (not authored: fallback)'}"
        )
        if self.character is not None:
            lines += self.character.lines()
        for r in self.recipes:
            lines += r.lines()
        for res in self.results:
            lines += res.lines()
        if self.provenance:
            lines += _provenance_lines(self.provenance)
        return lines


def _object(value: JSONValue) -> JSONObject:
    return value if isinstance(value, Mapping) else {}


def _list(value: JSONValue) -> Sequence[JSONValue]:
    return value if isinstance(value, Sequence) and not isinstance(value, str) else []


def _provenance_lines(prov: JSONObject) -> list[str]:
    """Who made a result from what, the warnings then, and its skeleton's joints."""
    inputs = _object(prov.get("inputs", {}))
    lines = [
        f"  made by blendsynth {prov.get('blendsynth')} from {inputs.get('target')} and "
        f"{len(_list(inputs.get('training', [])))} training characters"
    ]
    for w in _list(prov.get("warnings", [])):
        lines.append(f"    warning then: {w}")
    rig = _object(prov.get("rig"))
    if rig:
        joints = _object(rig["joints"])
        lines.append(f"  skeleton: {len(joints)} joints, skin {rig['skin']} (up to {rig['influences']} joints per point)")
        for name, value in joints.items():
            j = _object(value)
            moved = ", ".join(f"{c} {d:.3g}" for c, d in _object(j["moved"]).items())
            lines.append(f"    joint {name}: at ({', '.join(f'{x:.3g}' for x in _list(j['position']))}); moved from {moved}")
    return lines
