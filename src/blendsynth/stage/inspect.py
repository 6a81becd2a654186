"""``blendsynth inspect``: what blendsynth sees on a stage, as records (``inspection``) and as text.

Works on a training character, a sculpt, a recipe stage (its recipes, their
parameters, and the training characters they resolve to, with which
expressions each lacks) or a result (weights per character, solver report).
Broken assets raise the same one-line StageError the other commands give.
"""

from __future__ import annotations

import numpy as np
from pxr import Usd, UsdGeom, UsdSkel

from ..errors import BlendsynthError
from . import tokens
from .files import open_stage
from .inspection import (
    CharacterInfo,
    ExpressionInfo,
    InspectReport,
    MeshInfo,
    RecipeInfo,
    ResidualStats,
    ResultInfo,
    SolverInfo,
    StageUnits,
    WeightStats,
)
from .layer_data import json_ready
from .read import CharacterSource
from .recipe import find_recipes, read_recipe, recipe_characters
from .refs import StageRef
from .schema import has_api


def describe_character(src: CharacterSource) -> CharacterInfo:
    """The character's meshes and expressions, as ``inspect`` reports them."""
    src.find_meshes()
    meshes = [
        MeshInfo(path=m.rel_path, points=m.topology.n_points, faces=int(m.topology.face_counts.size), components=m.topology.n_components)
        for m in src.meshes
    ]
    expressions = [
        ExpressionInfo(
            name=name,
            meshes=sorted(per_mesh),
            stored_as=sorted({s.kind for s in per_mesh.values()}),
            inbetweens=sorted({(ib, w) for s in per_mesh.values() for ib, w in s.inbetweens.items()}, key=lambda t: t[1]),
        )
        for name, per_mesh in src.find_expressions().items()
    ]
    return CharacterInfo(name=src.name, prim=str(src.root.GetPath()), units=src.units, meshes=meshes, expressions=expressions)


def _result(prim: Usd.Prim) -> ResultInfo:
    chars = list(prim.GetAttribute(tokens.CHARACTERS_ATTR).Get() or [])
    pv = UsdGeom.PrimvarsAPI(prim).GetPrimvar(tokens.WEIGHTS_PRIMVAR)
    w = np.asarray(pv.Get() or [], dtype=np.float64)
    weights = None
    if chars and w.size % len(chars) == 0 and w.size:
        w = w.reshape(-1, len(chars))
        dom = np.bincount(w.argmax(axis=1), minlength=len(chars)) / len(w)
        weights = {
            c: WeightStats(mean=float(w[:, j].mean()), max=float(w[:, j].max()), dominant_share=float(dom[j])) for j, c in enumerate(chars)
        }
    res = UsdGeom.PrimvarsAPI(prim).GetPrimvar(tokens.RESIDUAL_PRIMVAR)
    residual = None
    if res and res.Get() is not None:
        r = np.asarray(res.Get(), dtype=np.float64)
        residual = ResidualStats(mean=float(r.mean()), p99=float(np.percentile(r, 99)), max=float(r.max())) if r.size else ResidualStats()
    solver = SolverInfo(
        iterations=prim.GetAttribute(tokens.RESULT_ITERATIONS).Get(),
        stop_reason=prim.GetAttribute(tokens.RESULT_STOP_REASON).Get(),
        energy=prim.GetAttribute(tokens.RESULT_ENERGY).Get(),
    )
    blend_shapes = list(UsdSkel.BindingAPI(prim).GetBlendShapesAttr().Get() or [])
    return ResultInfo(
        mesh=str(prim.GetPath()), characters=chars, solver=solver, blend_shapes=blend_shapes, weights=weights, residual=residual
    )


def _recipe(stage: Usd.Stage, prim: Usd.Prim, file: str) -> RecipeInfo:
    """One recipe prim as far as it reads (the error that stopped it, if any)."""
    entry = RecipeInfo(prim=str(prim.GetPath()))
    try:
        entry.recipe = read_recipe(stage, prim, file)
        entry.characters = [describe_character(c) for c in recipe_characters(stage, file, entry.recipe)[1]]
    except BlendsynthError as e:
        entry.error = str(e)
    return entry


def inspect_stage(arg: str, check: bool = False) -> InspectReport:
    """What blendsynth sees on the stage ``arg`` (``file[:/prim]``); ``check``: with validate's findings."""
    ref = StageRef.parse(arg)
    stage = open_stage(ref.file)
    crowd = not ref.prim and not stage.GetDefaultPrim() and find_recipes(stage)  # recipes, no defaultPrim: a job file
    src = None if crowd else CharacterSource(ref, Usd.TimeCode.Default(), "character", stage=stage)
    units = StageUnits(
        meters_per_unit=float(UsdGeom.GetStageMetersPerUnit(stage)),
        meters_per_unit_authored=stage.HasAuthoredMetadata("metersPerUnit"),
        up_axis=str(UsdGeom.GetStageUpAxis(stage)),
        up_axis_authored=stage.HasAuthoredMetadata("upAxis"),
    )
    recipes = find_recipes(stage)
    results = [_result(prim) for prim in stage.Traverse() if has_api(prim, tokens.RESULT_API)]
    kind = "result" if results else ("recipe" if recipes else "character")
    default = str(stage.GetDefaultPrim().GetPath()) if stage.GetDefaultPrim() else None
    info = InspectReport(file=ref.file, default_prim=default, stage_units=units, kind=kind, results=results)
    if src is not None:
        info.character = describe_character(src)
    info.recipes = [_recipe(stage, prim, ref.file) for prim in recipes]
    data = stage.GetRootLayer().customLayerData.get(tokens.PROVENANCE_KEY)
    if results and data is not None:
        provenance = json_ready(dict(data))
        info.provenance = provenance if isinstance(provenance, dict) else None
    if check:
        from .validate import validate_stage

        info.findings = validate_stage(arg)
    return info


def format_text(info: InspectReport) -> str:
    """The human-readable form of ``inspect_stage`` (its findings are ``validate.format_findings``')."""
    return "\n".join(info.lines()) + "\n"
