"""The Blender side of tests/test_blender_folder.py (a training folder of Blender's own exports):
run with a Python that has the ``bpy`` wheel, as bpy_steps.py is.

python bpy_folder_steps.py folder SPEC.json   # an imported sculpt, a folder of exports: Synthesize, Publish, the folder's refusals
"""

import json
import os
import shutil
import sys

import bpy
import numpy as np

from bpy_steps import _try, _world_keys, fresh


def _imported_sculpt(spec: dict):
    """A fresh Blender with the add-on and the sculpt's export imported as Blender imports it (its
    meshes side by side, no object holding them); the artist picks its Head as the sculpt."""
    fresh()
    from blendsynth.hosts.blender import addon as ours

    ours.register()
    before = set(bpy.data.objects)
    bpy.ops.wm.usd_import(filepath=spec["sculpt"])
    settings = bpy.context.scene.blendsynth
    settings.sculpt = bpy.data.objects["Head"]
    settings.training_dir = spec["training_dir"]
    return ours, settings, sorted(o.name for o in bpy.data.objects if o not in before)


def _result_keys(result) -> dict:
    """{MESH:KEY: (n, 3) world points} of every mesh of the result."""
    out = {}
    for o in [o for o in [result, *result.children_recursive] if o.type == "MESH"]:
        for key, pts in _world_keys(o).items():
            out[f"{o.get('blendsynth_part', o.name.split('.')[0])}:{key}"] = pts
    return out


def _job(folder: str) -> dict:
    from blendsynth.hosts.blender.request import job_request

    os.makedirs(folder)
    req = job_request(bpy.context, folder)
    return {"target": req.target, "training": list(req.training)}


def folder(spec_path: str) -> None:
    """Synthesize twice and Publish from the folder of exports; then the folder with Publish's side
    files in it (skipped), with Blender's export of the sculpt in it (refused), and the folders
    ``mixed_units`` (refused) and ``mixed_up`` (synthesized, its job kept)."""
    spec = json.load(open(spec_path))
    ours, settings, imported = _imported_sculpt(spec)
    out = {"imported": imported, "job": _job(os.path.join(spec["job_folder"], "first"))}
    runs = []
    for _ in range(2):
        bpy.ops.blendsynth.synthesize()
        runs.append({"result": settings.result.name, "objects": len(bpy.data.objects)})
    out["runs"] = runs
    keys = _result_keys(settings.result)
    np.savez(spec["npz"], **keys)
    from blendsynth.hosts.blender import live as live_mode

    bpy.ops.blendsynth.live(enable=True)  # live follows the meshes beside the chosen head too
    out["live_first"] = live_mode.wait(120)
    first = _result_keys(settings.result)
    out["live_largest_difference"] = max(float(np.abs(first[k] - keys[k]).max()) for k in keys) if sorted(first) == sorted(keys) else None
    eye = bpy.data.objects["EyeL"]
    co = np.empty(3 * len(eye.data.vertices), dtype=np.float32)
    eye.data.vertices.foreach_get("co", co)
    eye.data.vertices.foreach_set("co", co * 1.2)  # the left eye 20% larger
    eye.data.update()
    out["live_edited"] = live_mode.wait(120)
    bpy.ops.blendsynth.live(enable=False)
    edited = _result_keys(settings.result)
    out["live_moved"] = sorted({k.split(":")[0] for k in keys if np.abs(edited[k] - keys[k]).max() > 1e-4})
    eye.data.vertices.foreach_set("co", co)
    eye.data.update()
    out["publish_error"] = _try(lambda: bpy.ops.blendsynth.publish(filepath=spec["publish"]))
    pub = os.path.dirname(spec["publish"])
    for name in os.listdir(pub):  # Publish's side files in the training folder: the library skips them
        if name != os.path.basename(spec["publish"]):
            shutil.copy(os.path.join(pub, name), spec["training_dir"])
    out["with_side_files"] = _job(os.path.join(spec["job_folder"], "side"))
    out["with_side_files_error"] = _try(bpy.ops.blendsynth.synthesize)
    shutil.copy(spec["sculpt"], spec["training_dir"])  # Blender's export of the sculpt: no character
    out["with_sculpt_error"] = _try(bpy.ops.blendsynth.synthesize)
    os.unlink(os.path.join(spec["training_dir"], os.path.basename(spec["sculpt"])))
    settings.training_dir = spec["mixed_units"]
    out["mixed_units_error"] = _try(bpy.ops.blendsynth.synthesize)
    settings.training_dir = spec["mixed_up"]
    out["mixed_up"] = _job(os.path.join(spec["job_folder"], "mixed_up"))
    out["mixed_up_error"] = _try(bpy.ops.blendsynth.synthesize)
    np.savez(spec["mixed_up_npz"], **_result_keys(settings.result))
    settings.training_dir, settings.result = spec["training_dir"], None
    bpy.ops.wm.usd_import(filepath=spec["sculpt"])  # the sculpt imported twice: EyeL and EyeL.001 beside the head
    out["twice_error"] = _try(bpy.ops.blendsynth.synthesize)
    ours.unregister()  # the bpy module (4.2.23) crashes on exit with any Python operator still registered
    print("BLENDSYNTH_FOLDER " + json.dumps(out))


if __name__ == "__main__":
    {"folder": folder}[sys.argv[1]](sys.argv[2])
