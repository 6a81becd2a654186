"""The Blender side of bench/blender_roundtrip.py (run with a Python that has the ``bpy`` wheel).

python blender_steps.py export SRC.usd DST.usdc     # import into Blender, export as Blender does
python blender_steps.py check RESULT.usd            # import a result; print what Blender sees (JSON)
"""

import json
import sys

import bpy


def fresh():
    bpy.ops.wm.read_factory_settings(use_empty=True)


def export(src, dst):
    fresh()
    bpy.ops.wm.usd_import(filepath=src, import_skeletons=True, import_blendshapes=True)
    bpy.ops.wm.usd_export(filepath=dst, export_armatures=True, export_shapekeys=True, selected_objects_only=False)


def check(path):
    fresh()
    bpy.ops.wm.usd_import(filepath=path, import_skeletons=True, import_blendshapes=True)
    out = {"armatures": {}, "meshes": {}}
    for o in bpy.data.objects:
        if o.type == "ARMATURE":
            out["armatures"][o.name] = {
                "bones": [b.name for b in o.data.bones],
                "heads": {b.name: list(b.head_local) for b in o.data.bones},
            }
        elif o.type == "MESH":
            keys = o.data.shape_keys.key_blocks if o.data.shape_keys else []
            weighted = {}
            for g in o.vertex_groups:
                weighted[g.name] = 0
            for v in o.data.vertices:
                for ge in v.groups:
                    if ge.weight > 0:
                        weighted[o.vertex_groups[ge.group].name] += 1
            out["meshes"][o.name] = {
                "vertices": len(o.data.vertices),
                "armature_modifiers": [m.object.name for m in o.modifiers if m.type == "ARMATURE" and m.object],
                "vertex_groups": weighted,
                "shape_keys": [k.name for k in keys],
                "first_vertex": list(o.data.vertices[0].co) if len(o.data.vertices) else None,
            }
    print("BLENDSYNTH_CHECK " + json.dumps(out))


if __name__ == "__main__":
    if sys.argv[1] == "export":
        export(sys.argv[2], sys.argv[3])
    else:
        check(sys.argv[2])
