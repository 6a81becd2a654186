"""Pipeline hooks in the vocabulary pipeline TDs know (pyblish): collect -> validate -> extract -> integrate.

    from blendsynth import hooks
    results = hooks.publish("shots/sq010/recipes.usda")      # every step's record
    failed = [r for r in results if not r.success]

- ``collect`` finds every recipe (BlendsynthRecipeAPI prim) on a stage: one
  ``Instance`` each.
- ``validate`` reads the recipe and its characters (topology, units, names)
  and runs ``blendsynth validate``'s checks on the stage.
- ``extract`` synthesizes into a staging folder (never the final location).
- ``integrate`` moves the staged result to the recipe's output (atomic rename,
  never over an input).

No step raises for a bad asset: each returns a ``HookResult`` record (a
failing step is a record with ``success=False`` and its one-line messages),
and nothing is extracted after a failed validation, nor integrated after a
failed extraction.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from dataclasses import dataclass, field

from .errors import BlendsynthError


@dataclass
class Instance:
    """One recipe to publish."""

    name: str  # file:/prim
    stage_path: str
    prim_path: str
    output: str | None = None
    staged: str | None = None
    report: dict = field(default_factory=dict)


@dataclass
class HookResult:
    step: str  # "collect", "validate", "extract" or "integrate"
    instance: str
    success: bool
    messages: list[str] = field(default_factory=list)
    data: dict = field(default_factory=dict)


def collect(stage_path: str) -> tuple[list[Instance], HookResult]:
    from .stage.read import open_stage
    from .stage.recipe import find_recipes

    try:
        stage = open_stage(stage_path)
    except BlendsynthError as e:
        return [], HookResult("collect", stage_path, False, [str(e)])
    found = [Instance(f"{stage_path}:{p.GetPath()}", stage_path, str(p.GetPath())) for p in find_recipes(stage)]
    msg = [] if found else [f"{stage_path}: no prim has the BlendsynthRecipeAPI applied"]
    return found, HookResult("collect", stage_path, bool(found), msg, {"instances": [i.name for i in found]})


def validate(instance: Instance) -> HookResult:
    from .stage.recipe import recipe_inputs
    from .stage.read import open_stage
    from .stage.validate import validate_stage

    try:
        stage = open_stage(instance.stage_path)
        recipe, inputs = recipe_inputs(stage, stage.GetPrimAtPath(instance.prim_path), instance.stage_path)
        instance.output = recipe.output
        errors = []
        if not recipe.output:
            errors.append(f"{instance.name}: the recipe authors no blendsynth:recipe:output")
        findings = validate_stage(f"{instance.stage_path}:{instance.prim_path}")
        errors += [f"{f['where']}: {f['message']}" for f in findings if f["severity"] == "error"]
        return HookResult("validate", instance.name, not errors, errors, {"characters": list(inputs.characters.names)})
    except BlendsynthError as e:
        return HookResult("validate", instance.name, False, [str(e)])


def extract(instance: Instance, staging_dir: str) -> HookResult:
    from .pipeline import recipe_request, synth_inputs
    from .stage.recipe import recipe_inputs
    from .stage.read import open_stage

    try:
        stage = open_stage(instance.stage_path)
        recipe, inputs = recipe_inputs(stage, stage.GetPrimAtPath(instance.prim_path), instance.stage_path)
        staged = os.path.join(staging_dir, os.path.basename(recipe.output))
        instance.report = synth_inputs(inputs, recipe_request(recipe, inputs, staged))
        instance.staged = staged
        return HookResult("extract", instance.name, True, list(instance.report["warnings"]), {"staged": staged})
    except BlendsynthError as e:
        return HookResult("extract", instance.name, False, [str(e)])


def integrate(instance: Instance) -> HookResult:
    if not instance.staged or not instance.output:
        return HookResult("integrate", instance.name, False, [f"{instance.name}: nothing was extracted"])
    try:
        folder = os.path.dirname(os.path.abspath(instance.output))
        if not os.path.isdir(folder):
            raise BlendsynthError(f"{instance.output}: the folder {folder} does not exist")
        tmp = os.path.join(folder, f".{os.path.basename(instance.output)}.integrating")
        shutil.copyfile(instance.staged, tmp)
        os.replace(tmp, instance.output)
        return HookResult("integrate", instance.name, True, [], {"output": instance.output})
    except (OSError, BlendsynthError) as e:
        return HookResult("integrate", instance.name, False, [f"{instance.output}: {e}"])


def publish(stage_path: str, staging_dir: str | None = None) -> list[HookResult]:
    """Run every step for every recipe on the stage; returns all the records."""
    instances, record = collect(stage_path)
    results = [record]
    with tempfile.TemporaryDirectory() as tmp:
        staging = staging_dir or tmp
        for inst in instances:
            v = validate(inst)
            results.append(v)
            if not v.success:
                continue
            e = extract(inst, staging)
            results.append(e)
            if e.success:
                results.append(integrate(inst))
    return results
