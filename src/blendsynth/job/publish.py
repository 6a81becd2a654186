"""Publishing recipes, one step at a time: collect -> validate -> extract -> integrate.

The one implementation of each step, shared by the pyblish plugins
(``blendsynth.hosts.pyblish``) and the plain hooks (``blendsynth.hosts.hooks``):

- ``collect(stage_path)``: one :class:`Instance` per recipe prim on the stage;
- ``validate(instance)``: the recipe reads (characters, topology, units, names),
  blendsynth's checks pass on it, and its output is a place we may write (never
  an input stage, never a layer of the recipe stage, not a folder);
- ``extract(instance, staging_dir)``: synthesize into the staging folder;
- ``integrate(instance)``: the staged result into the recipe's output, through
  a uniquely named temporary file in the destination folder (created
  exclusively, so a planted link is never followed) renamed into place.

Each step raises :class:`~blendsynth.errors.BlendsynthError` with one line on a
bad asset; the callers turn that into their own records.
"""

from __future__ import annotations

import os
import shutil
from collections.abc import Collection
from dataclasses import dataclass, field

from ..errors import BlendsynthError, OutputError
from ..outputs import NO_RECIPE_OUTPUT, OutputSet, not_a_stage_name, texture_folder
from ..stage.load import Inputs
from .report import JobReport

#: pyblish family of a recipe instance
FAMILY = "blendsynth.recipe"


@dataclass(kw_only=True)
class Instance:
    """One recipe to publish."""

    name: str  # file:/prim
    stage_path: str
    prim_path: str
    output: str | None = None
    staged: str | None = None
    characters: list[str] = field(default_factory=list)
    report: JobReport | None = None  # the job's, once extracted
    output_root: str | None = None  # recipes write only inside it (default: the folder of the layer authoring the output)
    allow_any_output: bool = False


def collect(stage_path: str, output_root: str | None = None, allow_any_output: bool = False) -> list[Instance]:
    """Every recipe prim of the stage, in traversal order."""
    from ..stage.files import open_stage
    from ..stage.recipe import find_recipes

    stage = open_stage(stage_path)
    found = [
        Instance(
            name=f"{stage_path}:{p.GetPath()}",
            stage_path=stage_path,
            prim_path=str(p.GetPath()),
            output_root=output_root,
            allow_any_output=allow_any_output,
        )
        for p in find_recipes(stage)
    ]
    if not found:
        raise BlendsynthError(f"{stage_path}: no prim has the BlendsynthRecipeAPI applied")
    return found


def _read(instance: Instance):
    from ..stage.files import open_stage
    from ..stage.recipe import recipe_inputs

    stage = open_stage(instance.stage_path)
    prim = stage.GetPrimAtPath(instance.prim_path)
    if not prim:
        raise BlendsynthError(f"{instance.name}: no such prim (the stage changed since it was collected)")
    recipe, inputs = recipe_inputs(stage, prim, instance.stage_path)
    return stage, recipe, inputs


def _protected(inputs: Inputs) -> dict[str, str]:
    """Every file the recipe reads: the layers of its inputs (the recipe stage's among them: it is
    the target's stage) and every file they name (textures with their UDIM tiles, masks)."""
    from ..stage.write import input_layer_paths, stage_files

    return {**stage_files(inputs.target.ref.file), **{p: "an input stage" for p in input_layer_paths(inputs)}}


def check_destination(output: str, protected: Collection[str], where: str) -> None:
    """Refuse an output that is an input, a layer of the recipe stage, or a folder."""
    real = os.path.realpath(output)
    if real in protected:
        raise OutputError(f"{where}: blendsynth:recipe:output {output} is an input or the recipe stage itself; choose another output")
    if os.path.isdir(output):
        raise OutputError(f"{where}: blendsynth:recipe:output {output} is a folder; name a .usdc or .usda file")
    if not_a_stage_name(output):
        raise OutputError(f"{where}: blendsynth:recipe:output {output} must end in .usdc, .usda or .usd")


def _confined(stage, instance: Instance) -> str | None:
    from ..stage.recipe import confined_output

    return confined_output(stage.GetPrimAtPath(instance.prim_path), instance.name, instance.output_root, instance.allow_any_output)


def validate(instance: Instance) -> list[str]:
    """What is wrong with the recipe (one line each); empty when it may be extracted."""
    from ..stage.validate import validate_stage

    stage, recipe, inputs = _read(instance)
    instance.output = _confined(stage, instance)
    instance.characters = list(inputs.characters.names)
    errors = []
    if not recipe.output:
        errors.append(f"{instance.name}: {NO_RECIPE_OUTPUT}")
    else:
        try:
            check_destination(recipe.output, _protected(inputs), instance.name)
        except OutputError as e:
            return [str(e)]  # the stage's own checks would read the bad output as one of its assets
    findings = validate_stage(f"{instance.stage_path}:{instance.prim_path}")
    errors += [f"{f.where}: {f.message}" for f in findings if f.is_error]
    return errors


def extract(instance: Instance, staging_dir: str) -> str:
    """Synthesize the recipe into ``staging_dir``; returns the staged file."""
    from .convert import recipe_request
    from .run import run_job

    stage, recipe, inputs = _read(instance)
    output = _confined(stage, instance)
    if not output:
        raise BlendsynthError(f"{instance.name}: {NO_RECIPE_OUTPUT}")
    os.makedirs(staging_dir, exist_ok=True)
    staged = os.path.join(staging_dir, os.path.basename(output))
    instance.report = run_job(inputs, recipe_request(recipe, inputs, staged))
    instance.output, instance.staged = output, staged
    return staged


def place_file(source: str, destination: str, protected: Collection[str] = frozenset()) -> None:
    """Copy ``source`` to ``destination`` through the one output mechanism (``outputs.OutputSet``):
    an unnamed or uniquely named file beside it, renamed into place; nothing left on failure. The
    textures ``source`` wears (its ``_textures`` folder) go with it, into the destination's own
    textures folder (owned: never a link, its stale maps removed), in the same set."""
    textures = texture_folder(source)
    with OutputSet(protected=protected) as out:
        out.add_file(destination, "blendsynth:recipe:output")
        if os.path.isdir(textures):
            out.add_folder(texture_folder(destination), "textures", owned=True)
        try:
            shutil.copyfile(source, out.temp_for(destination))
            if os.path.isdir(textures):
                staging = out.staging_for(texture_folder(destination))
                for name in sorted(os.listdir(textures)):
                    if not name.startswith(".") and os.path.isfile(os.path.join(textures, name)):
                        shutil.copyfile(os.path.join(textures, name), os.path.join(staging, name))
        except OSError as e:
            raise OutputError(f"{out.shown(e.filename or destination)}: cannot write it ({e.strerror or e})") from None
        out.commit()


def integrate(instance: Instance) -> str:
    """Move the staged result into the recipe's output (checked again: the stage may have changed)."""
    if not instance.staged or not instance.output or not os.path.exists(instance.staged):
        raise BlendsynthError(f"{instance.name}: nothing was extracted")
    stage, _, inputs = _read(instance)
    if _confined(stage, instance) != instance.output:
        raise BlendsynthError(f"{instance.name}: the recipe's output changed since it was extracted; publish it again")
    protected = _protected(inputs)
    check_destination(instance.output, protected, instance.name)
    place_file(instance.staged, instance.output, protected)
    return instance.output
