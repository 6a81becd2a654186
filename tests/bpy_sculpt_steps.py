"""The Blender side of tests/test_blender_sculpt.py (a Python with the ``bpy`` wheel): sculpts as
artists make them, under Subdivision and Multires modifiers and with meshes under them.

python bpy_sculpt_steps.py subdivided SPEC.json  # the sample sculpt bare, under a Subdivision, under a sculpted Multires
python bpy_sculpt_steps.py parts SPEC.json       # a sculpt with a mesh of its own under it; a collection with meshes left out
python bpy_sculpt_steps.py numpy SPEC.json       # Synthesize from a textured library; which numpy, scipy and OpenImageIO ran it
"""

import json
import logging
import os
import sys

import bpy
import numpy as np

from bpy_steps import _avatar_scene, _try, _with_sculpt, _world_keys, build, fresh


def _state(obj) -> dict:
    """What the artist has of ``obj``: its modifiers' settings, its mesh's points, the objects in the file."""
    mods = [
        {p: getattr(m, p) for p in ("name", "type", "show_viewport", "levels", "sculpt_levels", "render_levels") if hasattr(m, p)}
        for m in obj.modifiers
    ]
    co = np.empty(3 * len(obj.data.vertices))
    obj.data.vertices.foreach_get("co", co)
    return {"modifiers": mods, "points": co.tolist(), "objects": sorted(o.name for o in bpy.data.objects), "meshes": len(bpy.data.meshes)}


def _target(folder: str, name: str) -> str:
    """The sculpt's stage as the job writes it (``request.job_request``), into ``folder/name``."""
    from blendsynth.hosts.blender.request import job_request

    os.makedirs(os.path.join(folder, name))
    return job_request(bpy.context, os.path.join(folder, name)).target


def _shown(obj) -> np.ndarray:
    """(m, 3) object-space points of ``obj`` as the viewport shows it."""
    depsgraph = bpy.context.evaluated_depsgraph_get()
    evaluated = obj.evaluated_get(depsgraph)
    mesh = evaluated.to_mesh()
    co = np.empty(3 * len(mesh.vertices))
    mesh.vertices.foreach_get("co", co)
    evaluated.to_mesh_clear()
    return co.reshape(-1, 3)


def _bump(points: np.ndarray, centre: np.ndarray, radius: float, height: float) -> np.ndarray:
    """(m, 3) a smooth bump along +Z (Blender's up) around ``centre``: the artist's stroke."""
    d2 = ((points - centre) ** 2).sum(axis=1) / radius**2
    out = np.zeros_like(points)
    out[:, 2] = height * np.exp(-d2)
    return out


def _sculpt_multires(sculpt, levels: int) -> dict:
    """A Multires of ``levels`` on ``sculpt``, sculpted with Blender's own Reshape (its top level
    copied from an object whose points are the top level moved by a bump); the bump's numbers."""
    multires = sculpt.modifiers.new("Multires", "MULTIRES")
    with bpy.context.temp_override(object=sculpt, active_object=sculpt):
        for _ in range(levels):
            bpy.ops.object.multires_subdivide(modifier=multires.name, mode="CATMULL_CLARK")
    top = _shown(sculpt)
    lo, hi = top.min(axis=0), top.max(axis=0)
    centre, radius, height = (
        (lo + hi) / 2 + np.array([0.0, -(hi - lo)[1] / 2, 0.0]),
        0.25 * float(np.linalg.norm(hi - lo)),
        0.05 * float((hi - lo)[2]),
    )
    stroke = bpy.data.objects.new("Stroke", bpy.data.meshes.new_from_object(sculpt.evaluated_get(bpy.context.evaluated_depsgraph_get())))
    bpy.context.scene.collection.objects.link(stroke)
    moved = (top + _bump(top, centre, radius, height)).astype(np.float32)
    stroke.data.vertices.foreach_set("co", moved.ravel())
    stroke.data.update()
    with bpy.context.temp_override(
        object=sculpt, active_object=sculpt, selected_objects=[sculpt, stroke], selected_editable_objects=[sculpt, stroke]
    ):
        bpy.ops.object.multires_reshape(modifier=multires.name)
    mesh = stroke.data
    bpy.data.objects.remove(stroke)
    bpy.data.meshes.remove(mesh)
    shown = _shown(sculpt)
    return {
        "centre": centre.tolist(),
        "radius": radius,
        "height": height,
        "top": top.tolist(),
        "reshaped": float(np.abs(shown - moved).max()),
    }


def subdivided(spec_path: str) -> None:
    """The job's sculpt from the sample sculpt bare, under a Subdivision of 2 levels, under an
    unsculpted Multires of 2 levels and under that Multires sculpted; what stays of the artist's;
    Synthesize from the sculpted Multires."""
    spec = json.load(open(spec_path))
    ours, settings, sculpt = _with_sculpt(spec)
    folder = spec["job_folder"]
    out = {"world": [list(r) for r in sculpt.matrix_world], "targets": {"bare": _target(folder, "bare")}}
    sub = sculpt.modifiers.new("Subdivision", "SUBSURF")
    sub.levels = 2
    before = _state(sculpt)
    out["targets"]["subdivision"] = _target(folder, "subdivision")
    out["subdivision_kept"] = _state(sculpt) == before
    out["subdivision_shown"] = len(_shown(sculpt))
    sculpt.modifiers.remove(sub)
    multires = sculpt.modifiers.new("Multires", "MULTIRES")
    with bpy.context.temp_override(object=sculpt, active_object=sculpt):
        for _ in range(2):
            bpy.ops.object.multires_subdivide(modifier=multires.name, mode="CATMULL_CLARK")
    out["targets"]["multires"] = _target(folder, "multires")
    sculpt.modifiers.remove(multires)
    out["stroke"] = _sculpt_multires(sculpt, 2)
    before, shown = _state(sculpt), _shown(sculpt)
    out["targets"]["sculpted"] = _target(folder, "sculpted")
    out["sculpted_kept"] = _state(sculpt) == before and np.array_equal(_shown(sculpt), shown)
    bpy.context.view_layer.objects.active = sculpt
    bpy.ops.object.mode_set(mode="SCULPT")  # the Multires shows its sculpt levels there
    out["targets"]["sculpt_mode"] = _target(folder, "sculpt_mode")
    out["sculpt_mode_kept"] = sculpt.mode == "SCULPT" and _state(sculpt)["modifiers"] == before["modifiers"]
    bpy.ops.object.mode_set(mode="OBJECT")
    sculpt.modifiers["Multires"].levels = 0  # the viewport shows the base mesh: the sculpting is still the sculpt's
    out["targets"]["level_0"] = _target(folder, "level_0")
    sculpt.modifiers["Multires"].levels = 2
    out["error"] = _try(bpy.ops.blendsynth.synthesize)
    out["result"] = settings.result.name if settings.result else None
    out["sculpted_kept_by_synthesize"] = _state(sculpt)["modifiers"] == before["modifiers"] and np.array_equal(_shown(sculpt), shown)
    from blendsynth.hosts.blender import live

    bpy.ops.blendsynth.live(enable=True)  # live follows the sculpted Multires; reading it is no edit of it
    out["live_done"] = live.wait(120)
    following = live.get(bpy.context.scene)
    following.step(bpy.context)
    out["live_dirty_after_a_read"] = following.dirty
    bpy.ops.blendsynth.live(enable=False)
    decimate = sculpt.modifiers.new("Decimate", "DECIMATE")
    decimate.ratio = 0.5
    out["decimate_error"] = _try(bpy.ops.blendsynth.synthesize)
    ours.unregister()
    print("BLENDSYNTH_SUBDIVIDED " + json.dumps(out))


class _Lines(logging.Handler):
    def __init__(self):
        super().__init__(logging.WARNING)
        self.lines = []

    def emit(self, record):
        self.lines.append(record.getMessage())


def parts(spec_path: str) -> None:
    """The sample sculpt (a mesh, ``Face``) with a mesh of its own under it (``Hair``): the job's
    meshes, the warning, Synthesize; the avatars' sculpt (four meshes under an Empty) with a
    ``Hat`` too; a collection of meshes where some have no shape keys, and one where one is left."""
    from blendsynth.hosts.blender.request import job_request
    from blendsynth.log import LOGGER

    spec = json.load(open(spec_path))
    lines = _Lines()
    LOGGER.addHandler(lines)
    ours, settings, sculpt = _with_sculpt(spec)
    bpy.ops.mesh.primitive_cube_add(size=0.02, location=sculpt.matrix_world.translation)
    hair = bpy.context.active_object
    hair.name = "Hair"
    hair.parent = sculpt
    out = {"face": {"target": _target(spec["job_folder"], "face"), "warnings": list(lines.lines)}}
    out["face"]["error"] = _try(bpy.ops.blendsynth.synthesize)
    out["face"]["result"] = settings.result.name if settings.result else None
    ours.unregister()

    lines.lines.clear()
    settings = _avatar_scene(ours, {**spec, "sculpt": spec["avatar_sculpt"]}, "collection")
    stray = bpy.data.objects.new("Stray", bpy.data.meshes.new("Stray"))
    bpy.data.collections["Library"].objects.link(stray)
    bpy.ops.mesh.primitive_cube_add(size=0.02)
    bpy.context.active_object.name = "Hat"
    bpy.context.active_object.parent = settings.sculpt
    os.makedirs(os.path.join(spec["job_folder"], "avatar"))
    req = job_request(bpy.context, os.path.join(spec["job_folder"], "avatar"))
    out["avatar"] = {"target": req.target, "warnings": list(lines.lines)}

    ours.unregister()
    lines.lines.clear()
    fresh()
    ours.register()
    flat = bpy.data.collections.new("Flat")
    bpy.context.scene.collection.children.link(flat)
    made = build(spec["flat"], flat)  # Head, EyeL, EyeR and Teeth of one avatar, each with shape keys
    for o in made:
        if o.name.startswith("Eye"):
            o.shape_key_clear()
    settings = bpy.context.scene.blendsynth
    settings.training_collection, settings.sculpt = flat, bpy.data.objects["Head"]
    os.makedirs(os.path.join(spec["job_folder"], "flat"))
    req = job_request(bpy.context, os.path.join(spec["job_folder"], "flat"))
    out["flat"] = {"training": [os.path.basename(t) for t in req.training], "warnings": list(lines.lines)}
    for o in made:
        if o.name == "Teeth":
            o.shape_key_clear()
    lines.lines.clear()
    out["flat"]["one_left"] = _try(bpy.ops.blendsynth.synthesize)
    out["flat"]["one_left_warnings"] = list(lines.lines)
    ours.unregister()
    print("BLENDSYNTH_PARTS " + json.dumps(out))


def numpy_step(spec_path: str) -> None:
    """Synthesize (the operator: the job and the result brought in) from the textured samples: the
    result's keys and its skin's pixels to an .npz, the job's sculpt kept for the command line, and
    the numpy (version, file) that ran it, with the modules that loaded numpy's C API."""
    spec = json.load(open(spec_path))
    ours, settings, _ = _with_sculpt(spec)
    from blendsynth.hosts.blender.request import job_request

    req = job_request(bpy.context, spec["job_folder"])
    error = _try(bpy.ops.blendsynth.synthesize)
    arrays = {f"key:{k}": v for k, v in _world_keys(settings.result).items()} if error is None else {}
    for image in bpy.data.images:
        arrays[f"image:{image.name}"] = np.array(image.pixels[:], dtype=np.float32).reshape(image.size[1], image.size[0], -1)
    np.savez(spec["npz"], **arrays)
    ours.unregister()
    loaded = sorted(
        m
        for m in ("scipy.sparse.linalg", "OpenImageIO", "blendsynth.geometry._bp_kernel", "blendsynth.geometry._shape_kernel")
        if m in sys.modules
    )
    seen = {"numpy": [np.__version__, np.__file__], "error": error, "target": req.target, "training": list(req.training), "loaded": loaded}
    print("BLENDSYNTH_NUMPY " + json.dumps(seen))


if __name__ == "__main__":
    {"subdivided": subdivided, "parts": parts, "numpy": numpy_step}[sys.argv[1]](sys.argv[2])
