"""``--plan``: what a job would do, read and checked as the job would, writing nothing.

``plan_inputs`` gives the ``PlanSummary`` (characters and their files, every expression and inbetween
with the characters that have it, the outputs checked, the memory and time estimates, the textures,
and the refusals the run would give); ``format_plan`` its words, ``PlanSummary.to_json`` its JSON.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from ..errors import BlendsynthError
from ..stage.load import Inputs
from .estimates import size_text, time_text
from .plan import JobPlan, SynthRequest, plan_job


@dataclass(frozen=True)
class PlannedCharacter:
    name: str
    source: str  # its file and prim (``asset_ref``): "from" in the JSON


@dataclass(frozen=True, kw_only=True)
class PlannedExpression:
    """One expression of the plan: the characters that have it and each of its inbetweens (in weight
    order) with theirs, and the warnings the run will give for those some characters lack."""

    name: str
    characters: list[str]
    inbetweens: list[str]
    inbetween_characters: Mapping[str, list[str]]
    warnings: list[str]


@dataclass(frozen=True, kw_only=True)
class PlannedTexture:
    """One map of one mesh the job composes: who has it, where it goes, its size per UDIM tile (capped)."""

    mesh: str
    map: str
    characters: list[str]
    folder: str | None
    sizes: Mapping[str, list[int]]  # {tile: [width, height]}


@dataclass(kw_only=True)
class PlanSummary:
    """What ``--plan`` prints (``format_plan``) or writes as JSON (``to_json``: the same keys as always)."""

    target: str
    characters: list[PlannedCharacter]
    points: int
    meshes: list[str]
    expressions: list[PlannedExpression]
    candidate_sets: str
    outputs: list[str]
    memory_estimate: float
    memory_allowed: float
    time_estimate: float
    fits: bool
    textures: list[PlannedTexture] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    refusals: list[str] = field(default_factory=list)
    recipe: str | None = None  # which recipe (a batch's plan of several)

    def to_json(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "target": self.target,
            "characters": [{"name": c.name, "from": c.source} for c in self.characters],
            "points": self.points,
            "meshes": self.meshes,
            "expressions": [
                {
                    "name": e.name,
                    "characters": e.characters,
                    "inbetweens": e.inbetweens,
                    "inbetween_characters": dict(e.inbetween_characters),
                    "warnings": e.warnings,
                }
                for e in self.expressions
            ],
            "candidate_sets": self.candidate_sets,
            "outputs": self.outputs,
            "memory_estimate": self.memory_estimate,
            "memory_allowed": self.memory_allowed,
            "time_estimate": self.time_estimate,
            "fits": self.fits,
            "textures": [
                {"mesh": t.mesh, "map": t.map, "characters": t.characters, "folder": t.folder, "sizes": dict(t.sizes)}
                for t in self.textures
            ],
            "warnings": self.warnings,
            "notes": self.notes,
            "refusals": self.refusals,
        }
        if self.recipe is not None:
            out["recipe"] = self.recipe
        return out


def plan_stages(req: SynthRequest) -> PlanSummary:
    """What the job would do, read and checked as the job would (inputs, outputs, memory), writing nothing."""
    from ..stage.load import load_inputs

    inputs = load_inputs(req.target, req.training, time=req.run.time, convert_units=req.job.convert_units, expressions=req.job.expressions)
    return plan_inputs(inputs, req)


def plan_inputs(inputs: Inputs, req: SynthRequest) -> PlanSummary:
    """``plan_stages`` from inputs already read: characters and their files, every expression and
    inbetween with the characters that have it, the outputs (checked), the memory estimate."""
    names = list(inputs.characters.names)
    plan = plan_job(inputs, req)  # checked now, as the job checks them; nothing is written
    expressions = [_plan_expression(e, per_char, names, inputs.inbetween_weights.get(e, {})) for e, per_char in inputs.plan.items()]
    warnings = list(inputs.warnings) + [w for e in expressions for w in e.warnings] + plan.textures.warnings
    return PlanSummary(
        target=inputs.target.where(),
        characters=[PlannedCharacter(c.name, c.asset_ref()) for c in inputs.training],
        points=int(inputs.characters.topology.n_points),
        meshes=inputs.mesh_paths,
        expressions=expressions,
        candidate_sets=_candidate_sets(plan, len(names)),
        outputs=plan.outputs.destinations(),
        memory_estimate=plan.memory.need,
        memory_allowed=plan.memory.limit,
        time_estimate=plan.time_estimate,
        fits=plan.fits,
        textures=[
            PlannedTexture(
                mesh=mm.rel_path,
                map=name,
                characters=[names[k] for k, _ in srcs],
                folder=plan.textures.folder,
                sizes={str(tile): list(wh) for tile, wh in mm.sizes.get(name, {}).items()},  # (capped: textures.composed_size)
            )
            for mm in plan.textures.meshes
            for name, srcs in mm.maps.items()
        ],
        warnings=warnings,
        notes=list(inputs.notes) + plan.textures.notes,
        refusals=_plan_refusals(inputs, req, plan, warnings),
    )


def _candidate_sets(plan: JobPlan, n_characters: int) -> str:
    """The label search in words: how many candidate sets, and whether each sample weighs all of them."""
    from math import comb

    from ..geometry.candidates import CANDIDATE_CHARACTERS, POOL_ROUNDS

    search = plan.memory.search
    n_labels = comb(n_characters, search.set_size)
    sets = f"{n_labels:,} set{'s' * (n_labels != 1)} of {search.set_size}"
    if not search.pruned:
        return f"{sets}, all weighed"
    pruned = f"{sets}, pruned to the sets of each sample's {min(CANDIDATE_CHARACTERS, n_characters)} best characters"
    if n_characters <= CANDIDATE_CHARACTERS:  # every sample's list holds every set: no rounds (``pool_cost``)
        return pruned
    return f"{pruned}, then up to {POOL_ROUNDS} rounds in which neighbouring regions share their sets"


def _plan_refusals(inputs: Inputs, req: SynthRequest, plan: JobPlan, warnings: list[str]) -> list[str]:
    """Why the run would refuse the job, as far as the plan knows (``--plan`` exits 1 for any):
    more memory than allowed (the run's own error), or ``--strict`` with warnings already known."""
    out = []
    try:
        plan.check_memory(inputs)
    except BlendsynthError as e:
        out.append(str(e))
    if req.run.strict and warnings:
        out.append(f"--strict: {len(warnings)} warning(s) known before the run, so it would write nothing; first: {warnings[0]}")
    return out


def _plan_expression(name: str, per_char: Mapping[str, Any], names: list[str], weights: Mapping[str, float]) -> PlannedExpression:
    """One expression of the plan: the characters that have it and each of its inbetweens (in
    weight order), and the warnings the run will give for those some characters lack."""
    from ..synthesize import missing_warning

    have = [c for c in names if c in per_char]
    inbetweens = sorted(weights, key=lambda ib: weights[ib])
    ib_have = {ib: [c for c in have if any(ib in src.inbetweens for src in per_char[c].values())] for ib in inbetweens}
    warnings = [
        missing_warning(shape, names, [c for c in names if c not in who])
        for shape, who in [(name, have)] + [(f"{name}/{ib}", ib_have[ib]) for ib in inbetweens]
        if len(who) < len(names)
    ]
    return PlannedExpression(name=name, characters=have, inbetweens=inbetweens, inbetween_characters=ib_have, warnings=warnings)


def format_plan(plan: PlanSummary) -> str:
    """The words of a plan."""
    everyone = len(plan.characters)
    lines = [f"plan for {plan.target}: {plan.points:,} points in {len(plan.meshes)} mesh(es)"]
    lines += [f"  character {c.name}: {c.source}" for c in plan.characters]
    for e in plan.expressions:
        who = "all" if len(e.characters) == everyone else ", ".join(e.characters)
        ibs = [
            ib if len(e.inbetween_characters[ib]) == everyone else f"{ib} (from {', '.join(e.inbetween_characters[ib]) or 'none'})"
            for ib in e.inbetweens
        ]
        ib = f"; inbetweens {', '.join(ibs)}" if ibs else ""
        lines.append(f"  expression {e.name} (from {who}){ib}")
    lines.append(f"  candidate sets: {plan.candidate_sets}")
    for t in plan.textures:
        who = "all" if len(t.characters) == everyone else ", ".join(t.characters)
        sizes = sorted({f"{w}x{h}" for w, h in t.sizes.values()})
        lines.append(f"  texture {t.mesh} {t.map} (from {who}){' at ' + ', '.join(sizes) if sizes else ''} into {t.folder}")
    lines += [f"  writes {o}" for o in plan.outputs]
    fits = "fits" if plan.fits else "does NOT fit: it would be refused"
    lines.append(f"  memory: about {size_text(plan.memory_estimate)} of the {size_text(plan.memory_allowed)} allowed ({fits})")
    lines.append(f"  time: about {time_text(plan.time_estimate)} (rough: from the benchmarks, on a 2-core machine)")
    lines += [f"  warning: {w}" for w in plan.warnings] + [f"  note: {n}" for n in plan.notes]
    return "\n".join(lines) + "\n"
