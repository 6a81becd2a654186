"""Recipes on stages: read the BlendsynthRecipeAPI, and write one from a command line.

A recipe stage written by ``--save-recipe`` looks like::

    def Xform "Sculpt" (references = @sculpt.usdc@</Sculpt>, apiSchemas = ["BlendsynthRecipeAPI"])
        rel blendsynth:recipe:training = [</Training/Ada>, </Training/Bram>, ...]
        uniform asset blendsynth:recipe:output = @out/New.usdc@
        (and every option that differs from... all options, explicitly)
    def Scope "Training" (invisible)
        def Xform "Ada" (references = @Ada.usdc@</Ada>)
        ...

Asset paths are written relative to the recipe's folder, so a recipe moves
with its assets.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, fields

from pxr import Sdf, Usd, UsdGeom, Vt

from ..errors import StageError
from ..options import SynthOptions
from . import tokens
from .read import CharacterSource, StageRef, open_stage, time_code
from .write import save_atomically


@dataclass
class Recipe:
    """One BlendsynthRecipeAPI prim, read into plain data."""

    where: str  # file:/prim, for messages
    prim_path: str
    training: list[str]  # prim paths on the same stage
    options: SynthOptions
    expressions: list[str] | None
    convert_units: bool
    output: str | None  # absolute path, or None when unauthored
    region_mask: str | None = None  # absolute path
    region_character: str | None = None


def find_recipes(stage: Usd.Stage) -> list[Usd.Prim]:
    """Every prim with the recipe API applied (in traversal order)."""
    return [p for p in stage.Traverse() if p.HasAPI(tokens.RECIPE_API)]


def _authored_asset_path(attr) -> str | None:
    """An asset attribute's path made absolute against the layer that authored it."""
    value = attr.Get()
    if value is None or not value.path:
        return None
    if value.resolvedPath:
        return value.resolvedPath
    for spec in attr.GetPropertyStack(Usd.TimeCode.Default()):
        if spec.HasDefaultValue():
            return spec.layer.ComputeAbsolutePath(value.path) if not os.path.isabs(value.path) else value.path
    return value.path


def recipe_output(prim: Usd.Prim, name: str = tokens.RECIPE_OUTPUT) -> str | None:
    """The recipe's output path (absolute), even when the rest of the recipe is broken."""
    attr = prim.GetAttribute(name)
    return _authored_asset_path(attr) if attr else None


def read_recipe(stage: Usd.Stage, prim: Usd.Prim, file: str) -> Recipe:
    where = f"{file}:{prim.GetPath()}"
    values = {}
    for name, attr_name in tokens.RECIPE_OPTIONS.items():
        attr = prim.GetAttribute(attr_name)
        value = attr.Get() if attr else None
        if value is not None:
            values[name] = value
    try:
        options = SynthOptions(**{k: (type(getattr(SynthOptions(), k))(v)) for k, v in values.items()})
    except Exception as e:
        raise StageError(f"{where}: {e}") from None
    rel = prim.GetRelationship(tokens.RECIPE_TRAINING)
    targets = [str(t) for t in rel.GetForwardedTargets()] if rel else []
    if len(targets) < 2:
        raise StageError(f"{where}: {tokens.RECIPE_TRAINING} names {len(targets)} characters; a recipe needs at least 2")
    for t in targets:
        p = stage.GetPrimAtPath(t)
        if not p or not p.IsValid():
            raise StageError(f"{where}: training character {t} does not exist on the stage (check the relationship and the references)")
    ex_attr = prim.GetAttribute(tokens.RECIPE_EXPRESSIONS)
    expressions = list(ex_attr.Get()) if ex_attr and ex_attr.Get() else None
    cu = prim.GetAttribute(tokens.RECIPE_CONVERT_UNITS)
    output = recipe_output(prim)
    mask = recipe_output(prim, tokens.RECIPE_REGION_MASK)
    rc = prim.GetAttribute(tokens.RECIPE_REGION_CHARACTER)
    region_character = (rc.Get() or None) if rc else None
    return Recipe(where, str(prim.GetPath()), targets, options, expressions, bool(cu.Get()) if cu else False, output,
                  mask, region_character)


def recipe_characters(stage: Usd.Stage, file: str, recipe: Recipe, time_code=None):
    """The recipe's target (its own prim) and training characters, as sources on ``stage``."""
    tc = Usd.TimeCode.Default() if time_code is None else time_code
    tgt = CharacterSource(StageRef(recipe.where, file, recipe.prim_path), tc, "target", stage=stage)
    chars = [CharacterSource(StageRef(f"{file}:{t}", file, t), tc, "character", stage=stage) for t in recipe.training]
    return tgt, chars


def recipe_inputs(stage: Usd.Stage, prim: Usd.Prim, file: str, frame: float | None = None):
    """Read one recipe prim and gather its target and training characters: (Recipe, Inputs)."""
    from .load import assemble_inputs

    recipe = read_recipe(stage, prim, file)
    tgt, chars = recipe_characters(stage, file, recipe, time_code(frame))
    return recipe, assemble_inputs(tgt, chars, convert_units=recipe.convert_units, expressions=recipe.expressions)


def _relative(path: str, folder: str) -> str:
    rel = os.path.relpath(os.path.abspath(path), folder)
    return rel if rel.startswith("..") else f"./{rel}"


def write_recipe(
    path: str,
    target: str,
    training: list[str],
    output: str,
    options: SynthOptions,
    expressions=None,
    convert_units: bool = False,
    region_mask: str | None = None,
    region_character: str | None = None,
) -> None:
    """Write the recipe stage equivalent to a ``synth`` command line (atomically)."""
    folder = os.path.dirname(os.path.abspath(path))
    tref = StageRef.parse(target)
    tstage = open_stage(tref.file)
    stage = Usd.Stage.CreateInMemory()
    UsdGeom.SetStageUpAxis(stage, UsdGeom.GetStageUpAxis(tstage))
    UsdGeom.SetStageMetersPerUnit(stage, UsdGeom.GetStageMetersPerUnit(tstage))
    root = UsdGeom.Xform.Define(stage, f"/{tokens.RECIPE_TARGET_PRIM}").GetPrim()
    src_prim = tref.prim or (tstage.GetDefaultPrim().GetPath().pathString if tstage.GetDefaultPrim() else None)
    if src_prim is None:
        raise StageError(f"{tref.file}: the stage has no defaultPrim; name the target as {tref.file}:/Path")
    root.GetReferences().AddReference(_relative(tref.file, folder), src_prim)
    stage.SetDefaultPrim(root)
    scope = UsdGeom.Scope.Define(stage, f"/{tokens.RECIPE_TRAINING_SCOPE}")
    scope.CreateVisibilityAttr(UsdGeom.Tokens.invisible)
    paths = []
    for t in training:
        ref = StageRef.parse(t)
        st = open_stage(ref.file)
        prim_path = ref.prim or (st.GetDefaultPrim().GetPath().pathString if st.GetDefaultPrim() else None)
        if prim_path is None:
            raise StageError(f"{ref.file}: the stage has no defaultPrim; set one or name the character as {ref.file}:/Path")
        name = Sdf.Path(prim_path).name
        p = UsdGeom.Xform.Define(stage, scope.GetPath().AppendChild(name)).GetPrim()
        if p.HasAuthoredReferences():
            raise StageError(f"two training characters are named {name!r}; character names are their root prim names and must be unique")
        p.GetReferences().AddReference(_relative(ref.file, folder), prim_path)
        paths.append(p.GetPath())
    root.ApplyAPI(tokens.RECIPE_API)
    root.CreateRelationship(tokens.RECIPE_TRAINING).SetTargets(paths)
    for f in fields(SynthOptions):
        if f.name in tokens.RECIPE_OPTIONS:
            root.GetAttribute(tokens.RECIPE_OPTIONS[f.name]).Set(getattr(options, f.name))
    if expressions:
        root.GetAttribute(tokens.RECIPE_EXPRESSIONS).Set(Vt.StringArray(list(expressions)))
    root.GetAttribute(tokens.RECIPE_CONVERT_UNITS).Set(bool(convert_units))
    root.GetAttribute(tokens.RECIPE_OUTPUT).Set(Sdf.AssetPath(_relative(output, folder)))
    if region_mask:
        root.GetAttribute(tokens.RECIPE_REGION_MASK).Set(Sdf.AssetPath(_relative(region_mask, folder)))
    if region_character:
        root.GetAttribute(tokens.RECIPE_REGION_CHARACTER).Set(region_character)
    save_atomically(stage, path)
