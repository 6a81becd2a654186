"""The job of ``scene.blendsynth``: its sculpt and training characters written as stages, its options.

``job_request`` is what Synthesize, Publish and live run (``pipeline.SynthRequest``); no operator
lives here, so the operators and live mode both build on it.
"""

from __future__ import annotations

import os
from collections.abc import Sequence

import bpy

from ...errors import InputError
from ...job import SynthRequest
from ...log import LOGGER
from ...stage.library import LibraryCharacter
from ...stage.read import character_mesh_names
from ...stage.units import UNIT_RTOL
from . import scene_io
from .settings import options_from_settings


def result_name(sculpt: bpy.types.Object) -> str:
    """The result's name (its stage's root prim and its object): the sculpt's, marked."""
    return f"{scene_io.stem(sculpt.name)}_blendsynth"


def refuse_result(s: bpy.types.PropertyGroup) -> None:
    """An InputError when the result setting points at the sculpt, at a training character, at an
    object sharing its mesh with another one (a linked duplicate, Alt+D: the sculpt's, say), or at
    a mesh with shape keys blendsynth did not write (an imported training character): Synthesize
    and live overwrite the result in place, so the artist's sculpt or library would be lost."""
    if s.result is None:
        return
    mine = {s.result, *s.result.children_recursive}
    if s.sculpt is not None and mine & {s.sculpt, *s.sculpt.children_recursive}:
        raise InputError(f"the result {s.result.name!r} must not be the sculpt; clear the Result field or choose another object")
    training = set(s.training_collection.all_objects) if s.training_collection is not None else set()
    if mine & training:
        name = sorted(o.name for o in mine & training)[0]
        raise InputError(f"the result must not be one of the training characters ({name}); clear the Result field or choose another object")
    for obj in sorted((o for o in mine if o.type == "MESH"), key=lambda o: o.name):
        _refuse_shared(s, obj, mine)
        if scene_io.has_keys(obj) and scene_io.KEYS_MARK not in obj:
            raise InputError(
                f"the result {s.result.name!r}: its mesh {obj.name!r} has shape keys blendsynth did not write (a training "
                "character?), which Synthesize would overwrite; clear the Result field or choose blendsynth's result"
            )


def _refuse_shared(s: bpy.types.PropertyGroup, obj: bpy.types.Object, mine: set[bpy.types.Object]) -> None:
    """An InputError when the result's mesh object ``obj`` shares its mesh with an object not the
    result's (``mine``): setting its points would move that object's too."""
    sculpt = {s.sculpt, *s.sculpt.children_recursive} if s.sculpt is not None else set()
    others = sorted((o for o in bpy.data.objects if o.data == obj.data and o not in mine), key=lambda o: (o not in sculpt, o.name))
    if not others:
        return
    whose = f"the sculpt {others[0].name!r}" if others[0] in sculpt else repr(others[0].name)
    raise InputError(
        f"the result {s.result.name!r} shares its mesh {obj.data.name!r} with {whose} (a linked duplicate), whose points "
        "Synthesize would move too; make the result single-user (Object > Relations > Make Single User) or clear the Result field"
    )


def sculpt_meshes(s: bpy.types.PropertyGroup, training: Sequence[str]) -> list[tuple[bpy.types.Object, str]]:
    """The sculpt's mesh objects and the names (paths) they are written under, in the job's order:
    its parts (``sculpt_parts``: of a sculpt of several meshes, those named as the first training
    character's ``training[0]``), with the meshes it lacks from beside it, at a training folder's
    characters' mesh paths, which Blender's exports name by the objects' Xforms (``Head/Head``); a
    collection's by name (``scene_io.placed_meshes``); the meshes left out named in a warning."""
    paths: tuple[str, ...] = ()
    if s.training_collection is None and s.training_dir:
        paths = scene_io.training_library(s.training_dir)[0].mesh_paths
    result = frozenset([s.result, *s.result.children_recursive]) if s.result is not None else frozenset()
    return scene_io.placed_meshes(s.sculpt, sculpt_parts(s.sculpt, training), paths, result)


def library_unit(library: Sequence[LibraryCharacter]) -> float:
    """The metersPerUnit the sculpt is in: its training folder's. Blender's importer keeps a file's
    numbers and ignores its unit (decision 022), so a sculpt made beside imported characters is in
    theirs; a folder that mixes units is refused (the sculpt's would be a guess). Up axes may
    differ: the importer turns a Y-up file Z up, and the job converts each character's (as
    ``blendsynth synth --convert-units`` does)."""
    first = library[0]
    for other in library[1:]:
        if abs(other.units.meters_per_unit - first.units.meters_per_unit) > UNIT_RTOL * first.units.meters_per_unit:
            raise InputError(
                f"the training folder mixes units: {first.path} is in metersPerUnit "
                f"{first.units.meters_per_unit:g} but {other.path} in {other.units.meters_per_unit:g}; "
                "Blender ignores a file's unit when it imports it, so the sculpt's is unknown: keep characters of one unit in the folder"
            )
    return first.units.meters_per_unit


def job_request(
    context: bpy.types.Context, folder: str, output: str | None = None, save_recipe: str | None = None, prefix: str = ""
) -> SynthRequest:
    """The job of ``scene.blendsynth``: the sculpt's stage (and a collection's characters) written
    into ``folder`` (as ``<prefix>sculpt.usdc``, ``<prefix>training/``), the result to ``output``
    (default: into ``folder``, and the result setting refused when it is the sculpt or a training
    character: Synthesize and live overwrite it; publish, which gives ``output``, leaves it alone)."""
    return scene_job(context, folder, output, save_recipe, prefix)[0]


def scene_job(
    context: bpy.types.Context, folder: str, output: str | None = None, save_recipe: str | None = None, prefix: str = ""
) -> tuple[SynthRequest, list[str]]:
    """``job_request``'s job and the names of the sculpt's mesh objects its stage was written from,
    in its order (live reads the same objects, by name, at every tick)."""
    s = context.scene.blendsynth
    if s.sculpt is None:
        raise InputError("no sculpt: choose the mesh object to synthesize for in the blendsynth panel")
    if output is None:
        refuse_result(s)
    if s.training_collection is not None:
        units = context.scene.unit_settings.scale_length  # the scene's characters and sculpt share its unit
        os.makedirs(os.path.join(folder, f"{prefix}training"), exist_ok=True)
        result = frozenset([s.result, *s.result.children_recursive]) if s.result is not None else frozenset()
        training = scene_io.write_collection(context, s.training_collection, os.path.join(folder, f"{prefix}training"), units, result)
    elif s.training_dir:
        library = scene_io.training_library(s.training_dir)
        training = [c.path for c in library]
        units = library_unit(library)
    else:
        raise InputError("no training library: choose a folder of USD characters or a collection in the blendsynth panel")
    objects, names = zip(*sculpt_meshes(s, training))
    target = scene_io.write_scene_character(
        context, objects, os.path.join(folder, f"{prefix}sculpt.usdc"), "Sculpt", units, shape_keys=False, mesh_names=names
    )
    options, job = options_from_settings(s)
    output = output or os.path.join(folder, f"{result_name(s.sculpt)}.usdc")
    request = SynthRequest(target=target, training=training, output=output, options=options, job=job, save_recipe=save_recipe)
    return request, [o.name for o in objects]


def sculpt_parts(sculpt: bpy.types.Object, training: Sequence[str]) -> list[bpy.types.Object]:
    """The sculpt's meshes the job reads (``scene_io.split_sculpt``: of a sculpt of several meshes,
    those named as the first training character's); the others named in one warning (``LOGGER``)."""
    several = len(scene_io.all_meshes(sculpt)) > 1
    parts, left_out = scene_io.split_sculpt(sculpt, character_mesh_names(training[0]) if several else None)
    if left_out:
        LOGGER.warning(
            f"the sculpt {sculpt.name!r} leaves out {', '.join(o.name for o in left_out)}: no training character has a mesh "
            "of that name (name it as theirs to synthesize it too)"
        )
    return parts
