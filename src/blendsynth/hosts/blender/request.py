"""The job of ``scene.blendsynth``: its sculpt and training characters written as stages, its options.

``job_request`` is what Synthesize, Publish and live run (``pipeline.SynthRequest``); no operator
lives here, so the operators and live mode both build on it.
"""

from __future__ import annotations

import os
from typing import TYPE_CHECKING

from ...errors import InputError
from ...job import SynthRequest
from ...log import LOGGER
from ...stage.read import character_mesh_names, character_units
from . import scene_io
from .settings import options_from_settings

if TYPE_CHECKING:  # Blender's module: the host imports it, its tests do not
    import bpy


def result_name(sculpt: bpy.types.Object) -> str:
    """The result's name (its stage's root prim and its object): the sculpt's, marked."""
    return f"{scene_io.stem(sculpt.name)}_blendsynth"


def refuse_result(s: bpy.types.PropertyGroup) -> None:
    """An InputError when the result setting points at the sculpt or at a training character
    (Synthesize and live overwrite the result: the artist's sculpt or library would be lost)."""
    if s.result is None:
        return
    mine = {s.result, *s.result.children_recursive}
    if s.sculpt is not None and mine & {s.sculpt, *s.sculpt.children_recursive}:
        raise InputError(f"the result {s.result.name!r} must not be the sculpt; clear the Result field or choose another object")
    training = set(s.training_collection.all_objects) if s.training_collection is not None else set()
    if mine & training:
        name = sorted(o.name for o in mine & training)[0]
        raise InputError(f"the result must not be one of the training characters ({name}); clear the Result field or choose another object")


def job_request(
    context: bpy.types.Context, folder: str, output: str | None = None, save_recipe: str | None = None, prefix: str = ""
) -> SynthRequest:
    """The job of ``scene.blendsynth``: the sculpt's stage (and a collection's characters) written
    into ``folder`` (as ``<prefix>sculpt.usdc``, ``<prefix>training/``), the result to ``output``
    (default: into ``folder``, and the result setting refused when it is the sculpt or a training
    character: Synthesize and live overwrite it; publish, which gives ``output``, leaves it alone)."""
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
        training = scene_io.training_files(s.training_dir)
        units = character_units(training[0])[0]  # Blender keeps an imported file's numbers: its unit (decision 022)
    else:
        raise InputError("no training library: choose a folder of USD characters or a collection in the blendsynth panel")
    objects = sculpt_parts(s.sculpt, training)
    target = scene_io.write_scene_character(
        context, objects, os.path.join(folder, f"{prefix}sculpt.usdc"), "Sculpt", units, shape_keys=False
    )
    options, job = options_from_settings(s)
    output = output or os.path.join(folder, f"{result_name(s.sculpt)}.usdc")
    return SynthRequest(target=target, training=training, output=output, options=options, job=job, save_recipe=save_recipe)


def sculpt_parts(sculpt: bpy.types.Object, training: list[str]) -> list[bpy.types.Object]:
    """The sculpt's meshes the job reads (``scene_io.sculpt_parts``: of a sculpt of several meshes,
    those named as the first training character's); the others named in one warning (``LOGGER``)."""
    several = len(scene_io.sculpt_meshes(sculpt)) > 1
    parts, left_out = scene_io.sculpt_parts(sculpt, character_mesh_names(training[0]) if several else None)
    if left_out:
        LOGGER.warning(
            f"the sculpt {sculpt.name!r} leaves out {', '.join(o.name for o in left_out)}: no training character has a mesh "
            "of that name (name it as theirs to synthesize it too)"
        )
    return parts
