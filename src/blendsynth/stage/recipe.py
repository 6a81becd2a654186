"""Recipes on stages: read the BlendsynthRecipeAPI, and write one from a command line.

A recipe stage written by ``--save-recipe`` looks like::

    def "Sculpt" (references = @./sculpt.usdc@</Sculpt>, apiSchemas = ["BlendsynthRecipeAPI"])
        rel blendsynth:recipe:training = [</Training/Ada>, </Training/Bram>, ...]
        uniform asset blendsynth:recipe:output = @./out/New.usdc@
        (every option of the table in blendsynth.options, explicitly)
    def Scope "Training" (invisible)
        def "Ada" (references = @./Ada.usdc@</Ada>)
        ...

The sculpt and training prims are typeless ``def``s, so the referenced
prims' own types (SkelRoot, Mesh) compose through. Asset paths are written
relative to the recipe's folder, so a recipe moves with its assets. The
training prims are named after the characters' names (``load.assign_names``),
which are what the result's weight primvars show.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Hashable, Iterable, Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, TypeAlias, TypeVar

from pxr import Sdf, Usd, UsdGeom, Vt

from ..errors import StageError
from ..options import JobOptions, SynthOptions, check_value, recipe_attribute, specs, usd_type
from . import tokens
from .schema import has_api
from .read import CharacterSource
from .refs import StageRef, time_code
from .write import export_layer

if TYPE_CHECKING:  # load reads recipes' characters through this module
    from .load import Inputs

T = TypeVar("T")
O = TypeVar("O", SynthOptions, JobOptions)

#: The USD objects the job and the hosts hold without importing pxr (only this layer does): a stage,
#: and a recipe prim on it.
UsdStage: TypeAlias = Usd.Stage
UsdPrim: TypeAlias = Usd.Prim


@dataclass(kw_only=True)
class Recipe:
    """One BlendsynthRecipeAPI prim, read into plain data."""

    where: str  # file:/prim, for messages
    prim_path: str
    training: list[str]  # prim paths on the same stage
    options: SynthOptions
    job: JobOptions
    output: str | None  # absolute path, or None when unauthored


def find_recipes(stage: Usd.Stage) -> list[Usd.Prim]:
    """Every prim with the recipe API applied (in traversal order)."""
    return [p for p in stage.Traverse() if has_api(p, tokens.RECIPE_API)]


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


def _authoring_folder(attr) -> str | None:
    for spec in attr.GetPropertyStack(Usd.TimeCode.Default()):
        if spec.HasDefaultValue() and spec.layer.realPath:
            return os.path.dirname(spec.layer.realPath)
    return None


def confined_output(prim: Usd.Prim, where: str, output_root: str | None = None, allow_any: bool = False) -> str | None:
    """The recipe's output, refused unless it lies inside the folder of the layer that
    authored it (or ``output_root``), after links are followed; ``allow_any`` lifts that."""
    attr = prim.GetAttribute(tokens.RECIPE_OUTPUT)
    path = recipe_output(prim)
    if path is None or allow_any:
        return path
    root = output_root or _authoring_folder(attr)
    if root is None:
        raise StageError(
            f"{where}: blendsynth:recipe:output {path} comes from a layer with no folder; pass --output-root DIR or --allow-any-output"
        )
    real, allowed = os.path.realpath(path), os.path.realpath(root)
    if real != allowed and not real.startswith(allowed.rstrip(os.sep) + os.sep):
        flag = "--output-root DIR" if output_root is None else "another --output-root"
        raise StageError(
            f"{where}: blendsynth:recipe:output {path} is outside {allowed}, where this recipe may write; "
            f"pass {flag} or --allow-any-output for a trusted stage"
        )
    return path


def shared_outputs(items: Iterable[tuple[T, str | None]], key: Callable[[str], str] = os.path.realpath) -> Mapping[str, list[T]]:
    """{real output path: [items]} for the outputs that more than one of ``items`` writes.

    items : (item, output path) pairs (recipe prims, tasks, ...); paths compare after links.
    key : what two items must not share, from an output path (default: the file; the folder of
        its textures, ``outputs.texture_folder``, for out/A.usdc and out/A.usda).
    """
    by_output: dict[str, list[T]] = {}
    for item, output in items:
        if output:
            by_output.setdefault(key(output), []).append(item)
    return {real: group for real, group in by_output.items() if len(group) > 1}


def recipe_output(prim: Usd.Prim, name: str = tokens.RECIPE_OUTPUT) -> str | None:
    """The recipe's output path (absolute), even when the rest of the recipe is broken
    (StageError when it is not an asset path to a file)."""
    attr = prim.GetAttribute(name)
    if not attr or not attr.HasAuthoredValue():
        return None
    where = f"{prim.GetStage().GetRootLayer().identifier}:{prim.GetPath()}"
    if _authored_type(attr) != "asset":
        raise StageError(
            f"{where}: {name} is authored as {_authored_type(attr) or 'an untyped value'}; "
            f"the schema's type is asset (author `uniform asset {name} = @./result.usdc@`)"
        )
    return _asset_file(attr, where)


def _authored_type(attr) -> str:
    """The type the strongest opinion authors (with the schema registered, ``GetTypeName``
    gives the schema's type whatever was authored, and ``Get`` returns the authored value)."""
    stack = attr.GetPropertyStack(Usd.TimeCode.Default())
    return str(stack[0].typeName) if stack else str(attr.GetTypeName())


def declared_output(prim: Usd.Prim) -> str | None:
    """``recipe_output``, or None where it is unusable (that recipe's own check reports why):
    for the checks over all of a stage's recipes (clashes, protected paths)."""
    try:
        return recipe_output(prim)
    except StageError:
        return None


#: USD types a recipe attribute may be authored as, per the schema's type: the schema's own,
#: and the few that convert without loss (a TD's ``float alpha`` or ``string regionCharacter``).
#: Anything else is refused, never converted ("false" as a bool, 2.5 as a whole number).
ACCEPTED_TYPES = {
    "bool": ("bool",),
    "int": ("int", "int64", "uint", "uchar"),
    "double": ("double", "float", "half", "int"),
    "token": ("token", "string"),
    "string": ("string", "token"),
    "string[]": ("string[]", "token[]"),
    "asset": ("asset",),
}


def _asset_file(attr, where: str) -> str | None:
    """An asset attribute's file, anchored to the layer that authored it; a URL or other
    resolver scheme is refused (blendsynth reads and writes files)."""
    value = attr.Get()
    if value is None or not value.path:
        return None
    scheme = value.path.split(":", 1)[0] if "://" in value.path or value.path.startswith("file:") else None
    if scheme:
        raise StageError(
            f"{where}: {attr.GetName()} is @{value.path}@, a {scheme}: URL; give a file path (relative to the layer that authors it)"
        )
    return _authored_asset_path(attr)


def _option_value(prim: Usd.Prim, default, spec, where: str):
    """The authored value of one option attribute in the option's Python type, or None;
    an attribute of the wrong USD type is refused in one line that names it."""
    name = recipe_attribute(spec)
    attr = prim.GetAttribute(name)
    if not attr or not attr.HasAuthoredValue():
        return None
    kind = usd_type(default, spec)
    authored = _authored_type(attr)
    if authored not in ACCEPTED_TYPES[kind]:
        raise StageError(
            f"{where}: {name} is authored as {authored or 'an untyped value'}; the schema's type is {kind} (author `uniform {kind} {name}`)"
        )
    if kind == "asset":
        return _asset_file(attr, where)
    value = attr.Get()
    if kind == "string[]":
        return tuple(value) or None
    if kind == "string":
        return value or None
    if kind == "double":
        return float(value)
    return value


def read_options(prim: Usd.Prim, where: str) -> tuple[SynthOptions, JobOptions]:
    """Both option sets of a recipe prim (unauthored = the default); bad values name the attribute."""
    return _option_set(SynthOptions, prim, where), _option_set(JobOptions, prim, where)


def _option_set(cls: type[O], prim: Usd.Prim, where: str) -> O:
    """One option set of a recipe prim: its authored values, checked, over the defaults."""
    values = {}
    for _, name, default, spec in specs(cls):
        if not spec.recipe:
            continue
        value = _option_value(prim, default, spec, where)
        if value is None:
            continue
        bad = check_value(name, spec, value)
        if bad:
            raise StageError(f"{where}: {recipe_attribute(spec)} {bad}")
        values[name] = value
    return cls(**values)


def read_recipe(stage: Usd.Stage, prim: Usd.Prim, file: str) -> Recipe:
    where = f"{file}:{prim.GetPath()}"
    options, job = read_options(prim, where)
    rel = prim.GetRelationship(tokens.RECIPE_TRAINING)
    targets = [str(t) for t in rel.GetForwardedTargets()] if rel else []
    if len(targets) < 2:
        raise StageError(f"{where}: {tokens.RECIPE_TRAINING} names {len(targets)} characters; a recipe needs at least 2")
    for t in targets:
        p = stage.GetPrimAtPath(t)
        if not p or not p.IsValid():
            raise StageError(f"{where}: training character {t} does not exist on the stage (check the relationship and the references)")
    return Recipe(where=where, prim_path=str(prim.GetPath()), training=targets, options=options, job=job, output=recipe_output(prim))


def recipe_characters(
    stage: Usd.Stage, file: str, recipe: Recipe, time_code: Usd.TimeCode | None = None
) -> tuple[CharacterSource, list[CharacterSource]]:
    """The recipe's target (its own prim) and training characters, as sources on ``stage``."""
    tc = Usd.TimeCode.Default() if time_code is None else time_code
    tgt = CharacterSource(StageRef(text=recipe.where, file=file, prim=recipe.prim_path), tc, "target", stage=stage)
    chars = [CharacterSource(StageRef(text=f"{file}:{t}", file=file, prim=t), tc, "character", stage=stage) for t in recipe.training]
    return tgt, chars


def recipe_inputs(stage: Usd.Stage, prim: Usd.Prim, file: str, frame: float | None = None) -> tuple[Recipe, Inputs]:
    """Read one recipe prim and gather its target and training characters: (Recipe, Inputs)."""
    from .load import assemble_inputs

    recipe = read_recipe(stage, prim, file)
    tgt, chars = recipe_characters(stage, file, recipe, time_code(frame))
    return recipe, assemble_inputs(tgt, chars, convert_units=recipe.job.convert_units, expressions=recipe.job.expressions)


def _relative(path: str, folder: str) -> str:
    rel = os.path.relpath(os.path.abspath(path), folder)
    return rel if rel.startswith("..") else f"./{rel}"


def _referencing_prim(layer: Sdf.Layer, path: str, asset: str, prim_path: str, type_name: str = "") -> Sdf.PrimSpec:
    spec = Sdf.CreatePrimInLayer(layer, path)
    spec.specifier = Sdf.SpecifierDef
    if type_name:
        spec.typeName = type_name
    spec.referenceList.Prepend(Sdf.Reference(asset, prim_path))
    return spec


def _set(prim: Sdf.PrimSpec, name: str, kind: str, value) -> None:
    type_name = Sdf.ValueTypeNames.Find(kind)
    attr = Sdf.AttributeSpec(prim, name, type_name, Sdf.VariabilityUniform)
    attr.default = value


def _usd_value(kind: str, value, folder: str):
    if kind == "asset":
        return Sdf.AssetPath(_relative(value, folder))
    if kind == "string[]":
        return Vt.StringArray(list(value))
    return value


def write_recipe(path: str, inputs: Inputs, output: str, options: SynthOptions, job: JobOptions, at: str | None = None) -> None:
    """Write the recipe stage equivalent to a ``synth`` command line.

    inputs : the ``load.Inputs`` of that command line (their files, prims and character names)
    at : where the recipe will finally live, when ``path`` is a temporary file
        elsewhere (asset paths are written relative to it)

    Authored with Sdf alone: nothing composes (or warns about relative paths)
    while it is written.
    """
    folder = os.path.dirname(os.path.abspath(at or path))
    tgt = inputs.target
    layer = Sdf.Layer.CreateAnonymous(".usda")
    layer.pseudoRoot.SetInfo(UsdGeom.Tokens.upAxis, tgt.up_axis)
    layer.pseudoRoot.SetInfo(UsdGeom.Tokens.metersPerUnit, float(tgt.meters_per_unit))
    root = _referencing_prim(layer, f"/{tokens.RECIPE_TARGET_PRIM}", _relative(tgt.ref.file, folder), str(tgt.root.GetPath()))
    layer.defaultPrim = tokens.RECIPE_TARGET_PRIM
    scope = Sdf.CreatePrimInLayer(layer, f"/{tokens.RECIPE_TRAINING_SCOPE}")
    scope.specifier, scope.typeName = Sdf.SpecifierDef, "Scope"
    _set(scope, UsdGeom.Tokens.visibility, "token", UsdGeom.Tokens.invisible)
    paths = []
    for c in inputs.training:
        p = f"/{tokens.RECIPE_TRAINING_SCOPE}/{c.name}"
        _referencing_prim(layer, p, _relative(c.ref.file, folder), str(c.root.GetPath()))
        paths.append(Sdf.Path(p))
    root.SetInfo("apiSchemas", Sdf.TokenListOp.Create(prependedItems=[tokens.RECIPE_API]))
    rel = Sdf.RelationshipSpec(root, tokens.RECIPE_TRAINING, custom=False)
    rel.targetPathList.explicitItems = paths
    for obj in (options, job):
        for _, name, default, spec in specs(type(obj)):
            value = getattr(obj, name)
            attribute = recipe_attribute(spec)
            if attribute and value is not None:
                kind = usd_type(default, spec)
                _set(root, attribute, kind, _usd_value(kind, value, folder))
    _set(root, tokens.RECIPE_OUTPUT, "asset", Sdf.AssetPath(_relative(output, folder)))
    export_layer(layer, path)


def _layer_signature(layer) -> tuple:
    path = layer.realPath
    if path and os.path.exists(path):
        st = os.stat(path)
        return (path, st.st_mtime_ns, st.st_size)
    return (layer.identifier,)


def _spec_text(spec) -> str:
    """The text of one prim spec (with its children and variants), to key a recipe stage's own opinions."""
    anon = Sdf.Layer.CreateAnonymous()
    Sdf.CreatePrimInLayer(anon, spec.path.StripAllVariantSelections())
    Sdf.CopySpec(spec.layer, spec.path, anon, spec.path.StripAllVariantSelections())
    return anon.ExportToString()


def training_key(stage: Usd.Stage, recipe: Recipe, target: CharacterSource, frame: float | None) -> Hashable:
    """What composes a recipe's training characters, as a hashable key (a batch worker keeps one
    prepared training set per key: the assets' files as they are on disk, the recipe stage's own
    opinions on the characters, the frame, the units)."""
    local = set(stage.GetLayerStack(includeSessionLayers=True))
    parts = []
    for path in recipe.training:
        prim = stage.GetPrimAtPath(path)
        assets, opinions = set(), []
        for p in Usd.PrimRange(prim):
            for spec in p.GetPrimStack():
                if spec.layer in local:
                    opinions.append(_spec_text(spec))
                else:
                    assets.add(_layer_signature(spec.layer))
        parts.append((prim.GetName(), tuple(sorted(assets)), tuple(opinions)))
    units = (target.meters_per_unit, target.up_axis)
    return (tuple(parts), frame, bool(recipe.job.convert_units), units)
