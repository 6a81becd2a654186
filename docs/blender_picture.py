"""The README's picture of blendsynth in Blender: docs/images/blender.png.

    python docs/blender_picture.py        # needs blendsynth[blender] (the bpy wheel) in this Python

Blender 4.2 headless: the sample sculpt imported with Blender's USD importer, the five sample
characters as the training folder, Synthesize, Show composition; a Workbench render of the sculpt
(left, grey), the result in its characters' colours (middle) and the result's jawOpen key at 1
(right, the evaluated mesh baked: Workbench in the ``bpy`` module ignores shape-key values), each
vertex coloured by the palette of the panel's legend.
"""

from __future__ import annotations

import math
import os
import shutil
import sys
import tempfile

import bpy
import numpy as np
from mathutils import Vector

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SAMPLES = os.path.join(ROOT, "sample_stages")
OUT = os.path.join(ROOT, "docs", "images", "blender.png")


def baked(obj: bpy.types.Object, key: str, value: float) -> bpy.types.Object:
    """A new object of ``obj`` as Blender evaluates it with shape key ``key`` at ``value`` (the
    inbetweens its drivers move too), baked into plain vertices: Workbench in the ``bpy`` module
    draws a mesh's basis whatever its keys' values, so the pose is in the mesh itself."""
    block = obj.data.shape_keys.key_blocks[key]
    block.value = value
    depsgraph = bpy.context.evaluated_depsgraph_get()
    depsgraph.update()
    mesh = bpy.data.meshes.new_from_object(obj.evaluated_get(depsgraph))
    block.value = 0.0
    active = obj.data.color_attributes.active_color
    if active is not None:  # the composition's colours, shown as the result shows them
        mesh.color_attributes.active_color = mesh.color_attributes[active.name]
    posed = bpy.data.objects.new(f"{obj.name}_{key}", mesh)
    posed.matrix_world = obj.matrix_world
    bpy.context.scene.collection.objects.link(posed)
    return posed


def main() -> int:
    from blendsynth.hosts.blender import addon

    bpy.ops.wm.read_factory_settings(use_empty=True)
    addon.register()
    library = tempfile.mkdtemp(prefix="blendsynth-library-")
    try:
        for name in ("Ada", "Bram", "Cleo", "Dov", "Esme"):
            shutil.copy(os.path.join(SAMPLES, f"{name}.usdc"), library)
        before = set(bpy.data.objects)
        bpy.ops.wm.usd_import(filepath=os.path.join(SAMPLES, "sculpt.usdc"))
        sculpt = next(o for o in bpy.data.objects if o not in before and o.type == "MESH")
        settings = bpy.context.scene.blendsynth
        settings.sculpt, settings.training_dir = sculpt, library
        bpy.ops.blendsynth.synthesize()
        bpy.ops.blendsynth.show_composition(mode="CHARACTERS")
        result = settings.result
        posed = baked(result, "jawOpen", 1.0)
        size = max(result.dimensions)
        for obj, dx in ((sculpt, -1.1), (result, 0.0), (posed, 1.1)):
            obj.location.x += dx * size
        scene = bpy.context.scene
        camera = bpy.data.objects.new("Camera", bpy.data.cameras.new("Camera"))
        scene.collection.objects.link(camera)
        bpy.context.view_layer.update()
        corners = np.array([list(o.matrix_world @ Vector(c)) for o in (sculpt, posed) for c in o.bound_box])
        centre = (corners.min(axis=0) + corners.max(axis=0)) / 2
        camera.data.type = "ORTHO"
        camera.data.ortho_scale = 3.5 * size
        camera.location = (centre[0], centre[1] - 4 * size, centre[2])
        camera.rotation_euler = (math.pi / 2, 0.0, 0.0)  # looking along +Y, at the faces' fronts
        scene.camera = camera
        scene.render.engine = "BLENDER_WORKBENCH"
        scene.display.shading.light = "STUDIO"
        scene.display.shading.color_type = "VERTEX"
        scene.render.resolution_x, scene.render.resolution_y = 900, 360
        scene.render.film_transparent = False
        scene.render.filepath = OUT
        bpy.ops.render.render(write_still=True)
    finally:
        addon.unregister()
        shutil.rmtree(library, ignore_errors=True)
    print(f"wrote {OUT}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
