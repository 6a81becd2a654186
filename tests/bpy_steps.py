"""The Blender side of the tests: run with a Python that has the ``bpy`` wheel (blendsynth[blender]).

python bpy_steps.py export SPEC.json     # build each spec'd scene from its .npz and export it with Blender's USD exporter
python bpy_steps.py inspect RESULT.usd   # import a stage into Blender; print what Blender sees (one JSON line)
python bpy_steps.py addon OUT.json       # register, unregister, register again: what Blender has at each step
python bpy_steps.py synthesize SPEC.json # the add-on's synthesize on an imported sculpt, twice; the result to an .npz
python bpy_steps.py collection SPEC.json # synthesize from a collection of multi-mesh avatars for a multi-mesh sculpt
python bpy_steps.py publish SPEC.json    # publish(filepath=...) from an imported sculpt and a training folder
python bpy_steps.py live SPEC.json       # live on, an edit of the sculpt, live off; the results to an .npz
python bpy_steps.py rig SPEC.json        # Synthesize twice from a skinned library: armature, modifier, groups
python bpy_steps.py rigged SPEC.json     # the same for avatars skinned to an armature, from a folder and a collection
python bpy_steps.py live_rig SPEC.json   # live on a result of rigged avatars, an edit: the bones before and after
python bpy_steps.py install ZIP          # install and enable the extension zip, then disable it (one JSON line)

A scene's .npz holds, per object NAME: ``NAME.points`` (n, 3) in the object's space,
``NAME.counts`` / ``NAME.indices`` (its faces), ``NAME.location`` (3,), and
``NAME.key.<expression>`` (n, 3) for each shape key; ``objects`` lists the names.
"""

import json
import os
import sys

import bpy
import numpy as np


def fresh():
    bpy.ops.wm.read_factory_settings(use_empty=True)


def build(npz: str, collection=None) -> list:
    """One Blender object per part of the scene, each with its shape keys (Basis first), linked
    to ``collection`` (default: the scene's); returns them."""
    data = np.load(npz)
    made = []
    for name in [str(n) for n in data["objects"]]:
        pts = data[f"{name}.points"]
        counts, indices = data[f"{name}.counts"], data[f"{name}.indices"]
        starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
        faces = [indices[s : s + c].tolist() for s, c in zip(starts, counts)]
        mesh = bpy.data.meshes.new(name)
        mesh.from_pydata(pts.tolist(), [], faces)
        obj = bpy.data.objects.new(name, mesh)
        obj.location = data[f"{name}.location"].tolist()
        (collection or bpy.context.scene.collection).objects.link(obj)
        made.append(obj)
        keys = sorted(k for k in data.files if k.startswith(f"{name}.key."))
        if keys:
            obj.shape_key_add(name="Basis")
            for k in keys:
                block = obj.shape_key_add(name=k.split(".key.", 1)[1], from_mix=False)
                block.data.foreach_set("co", data[k].astype(np.float32).ravel())
    if "bones" in data.files:
        made.append(_armature(data, made, collection))
    bpy.context.view_layer.update()
    return made


def _armature(data, meshes: list, collection=None):
    """The scene's armature ``Rig`` (``bone.B.head`` / ``.tail`` / ``.parent``) skinning ``meshes``
    as an artist does: each parented to it, with an Armature modifier and a vertex group per bone
    that weighs on it (``NAME.group.B``)."""
    arm = bpy.data.armatures.new("Rig")
    rig = bpy.data.objects.new("Rig", arm)
    (collection or bpy.context.scene.collection).objects.link(rig)
    bpy.context.view_layer.objects.active = rig
    bpy.ops.object.mode_set(mode="EDIT")
    for bone in [str(b) for b in data["bones"]]:
        eb = arm.edit_bones.new(bone)
        eb.head, eb.tail = data[f"bone.{bone}.head"].tolist(), data[f"bone.{bone}.tail"].tolist()
        parent = str(data[f"bone.{bone}.parent"])
        if parent:
            eb.parent = arm.edit_bones[parent]
    bpy.ops.object.mode_set(mode="OBJECT")
    for name, obj in zip([str(n) for n in data["objects"]], meshes):  # (in one file Head, Head.001, ...)
        obj.parent = rig
        obj.modifiers.new("Armature", "ARMATURE").object = rig
        for key in [k for k in data.files if k.startswith(f"{name}.group.")]:
            weights = data[key]
            group = obj.vertex_groups.new(name=key.split(".group.", 1)[1])
            for w in np.unique(weights[weights > 0]):
                group.add(np.flatnonzero(weights == w).tolist(), float(w), "REPLACE")
    return rig


def export(spec_path: str) -> None:
    for scene in json.load(open(spec_path)):
        fresh()
        build(scene["npz"])
        bpy.ops.wm.usd_export(filepath=scene["out"], export_armatures=True, export_shapekeys=True, selected_objects_only=False)


def inspect(path: str) -> None:
    fresh()
    bpy.ops.wm.usd_import(filepath=path, import_skeletons=True, import_blendshapes=True)
    out = {"armatures": {}, "meshes": {}}
    for o in bpy.data.objects:
        if o.type == "ARMATURE":
            out["armatures"][o.name] = [b.name for b in o.data.bones]
        elif o.type == "MESH":
            keys = o.data.shape_keys.key_blocks if o.data.shape_keys else []
            co = np.zeros(3 * len(o.data.vertices))
            o.data.vertices.foreach_get("co", co)
            world = np.array(o.matrix_world)
            pts = co.reshape(-1, 3) @ world[:3, :3].T + world[:3, 3]
            out["meshes"][o.name] = {
                "vertices": len(o.data.vertices),
                "shape_keys": [k.name for k in keys],
                "points": pts.tolist(),
            }
    print("BLENDSYNTH_INSPECT " + json.dumps(out))


def _with_sculpt(spec: dict):
    """A fresh Blender with the add-on, the sculpt ``spec["sculpt"]`` imported by Blender's USD
    importer and ``spec["training_dir"]`` as the library: (the add-on module, the settings, the sculpt)."""
    fresh()
    from blendsynth.hosts.blender import addon as ours

    ours.register()
    before = set(bpy.data.objects)
    bpy.ops.wm.usd_import(filepath=spec["sculpt"])
    settings = bpy.context.scene.blendsynth
    settings.sculpt = next(o for o in bpy.data.objects if o not in before and o.type == "MESH")
    settings.training_dir = spec["training_dir"]
    return ours, settings, settings.sculpt


def _state() -> dict:
    scene = bpy.context.scene
    return {
        "types": sorted(n for n in dir(bpy.types) if n.startswith("BLENDSYNTH")),
        "scene_props": sorted(p.identifier for p in scene.bl_rna.properties),
        "scene_has_settings": hasattr(bpy.types.Scene, "blendsynth"),
        "operator": "BLENDSYNTH_OT_synthesize" in dir(bpy.types),
        "load_handlers": [h.__name__ for h in bpy.app.handlers.load_pre],
    }


def addon(out_path: str) -> None:
    from blendsynth.hosts.blender import addon as ours
    from blendsynth.hosts.blender.settings import options_from_settings

    states = {"before": _state()}
    ours.register()
    states["registered"] = _state()
    opts, job = options_from_settings(bpy.context.scene.blendsynth)
    states["options"] = {"synth": opts.to_dict(), "job": {k: v for k, v in vars(job).items()}}
    ours.unregister()
    states["unregistered"] = _state()
    ours.register()
    states["again"] = _state()
    # the settings save with the .blend file and come back when it is opened again
    settings = bpy.context.scene.blendsynth
    settings.training_dir, settings.alpha, settings.descriptor, settings.expressions = "//library", 0.01, "cotangent", "jawOpen smile"
    bpy.ops.mesh.primitive_cube_add()
    settings.sculpt = bpy.context.active_object
    states["saved_sculpt"] = settings.sculpt.name
    blend = out_path[: -len(".json")] + ".blend"
    bpy.ops.wm.save_as_mainfile(filepath=blend)
    bpy.ops.wm.read_factory_settings(use_empty=True)
    bpy.ops.wm.open_mainfile(filepath=blend)
    settings = bpy.context.scene.blendsynth
    opts, job = options_from_settings(settings)
    states["reopened"] = {
        "training_dir": settings.training_dir,
        "sculpt": settings.sculpt.name if settings.sculpt else None,
        "alpha": opts.alpha,
        "descriptor": opts.descriptor,
        "expressions": job.expressions,
    }
    ours.unregister()
    json.dump(states, open(out_path, "w"), default=list)


def _world_keys(obj) -> dict:
    world = np.array(obj.matrix_world)
    n = len(obj.data.vertices)
    out = {}
    blocks = obj.data.shape_keys.key_blocks if obj.data.shape_keys else []
    for key in blocks:
        co = np.empty(3 * n, dtype=np.float64)
        key.data.foreach_get("co", co)
        out[key.name] = co.reshape(n, 3) @ world[:3, :3].T + world[:3, 3]
    return out


def _evaluated_at(obj, key: str, values) -> dict:
    """{"KEY@V": (n, 3) world points} of ``obj`` as Blender shows it with shape key ``key`` at each value (drivers evaluated)."""
    out = {}
    block = obj.data.shape_keys.key_blocks[key]
    world = np.array(obj.matrix_world)
    for v in values:
        block.value = v
        depsgraph = bpy.context.evaluated_depsgraph_get()
        depsgraph.update()
        shown = obj.evaluated_get(depsgraph).to_mesh()
        co = np.empty(3 * len(shown.vertices))
        shown.vertices.foreach_get("co", co)
        obj.evaluated_get(depsgraph).to_mesh_clear()
        out[f"{key}@{v}"] = co.reshape(-1, 3) @ world[:3, :3].T + world[:3, 3]
    block.value = 0.0
    return out


def _background(spec: dict) -> dict:
    """The panel's path (a BackgroundJob on a worker thread, polled as the modal operator's timer
    does): its result against the last Synthesize's, and a job cancelled at once."""
    import os
    import time

    from blendsynth.hosts.blender.operators import BackgroundJob, bring_in
    from blendsynth.hosts.blender.request import job_request

    settings = bpy.context.scene.blendsynth
    before = _world_keys(settings.result)
    out = {}
    for cancel in (False, True):
        folder = os.path.join(spec["job_folder"], f"background{int(cancel)}")
        os.makedirs(folder)
        job = BackgroundJob(job_request(bpy.context, folder))
        if cancel:
            job.cancel()
        while not job.done:
            time.sleep(0.05)
        if cancel:
            out["cancelled"] = str(job.error)
            out["cancelled_wrote"] = os.path.exists(job.req.output)
        else:
            out["error"] = None if job.error is None else str(job.error)
            bring_in(bpy.context, job.req)
            after = _world_keys(settings.result)
            out["same_as_synthesize"] = sorted(after) == sorted(before) and all(np.array_equal(after[k], before[k]) for k in after)
    return out


def synthesize(spec_path: str) -> None:
    spec = json.load(open(spec_path))
    ours, settings, sculpt = _with_sculpt(spec)
    from blendsynth.hosts.blender.request import job_request

    req = job_request(bpy.context, spec["job_folder"])  # the job Synthesize runs: its sculpt as exported, kept here
    out = {"runs": [], "job": {"target": req.target, "training": list(req.training), "convert_units": req.job.convert_units}}
    first = None
    for _ in range(2):
        bpy.ops.blendsynth.synthesize()
        first = first or settings.result
        out["runs"].append({"result": settings.result.name, "same_object": settings.result == first, "objects": len(bpy.data.objects)})
    keys = _world_keys(settings.result)
    keys.update(_evaluated_at(settings.result, "jawOpen", (0.25, 0.5, 0.75)))
    np.savez(spec["npz"], **keys)
    out["background"] = _background(spec)
    out["attributes"] = sorted(a.name for a in settings.result.data.attributes if not a.name.startswith("."))
    out["legend"] = [[e.name, list(e.colour)] for e in settings.legend]
    shown = {}
    for mode in ("CHARACTERS", "RESIDUAL"):
        bpy.ops.blendsynth.show_composition(mode=mode)
        shown[mode] = settings.result.data.color_attributes.active_color.name
    out["shown"] = shown
    settings.training_dir = spec["bad_training_dir"]
    try:
        bpy.ops.blendsynth.synthesize()
        out["error"] = None
    except RuntimeError as e:  # what bpy.ops raises for an operator's {'ERROR'} report
        out["error"] = str(e)
    out["objects_after_error"] = len(bpy.data.objects)
    ours.unregister()  # the bpy module (4.2.23) crashes on exit with any Python operator still registered
    print("BLENDSYNTH_SYNTHESIZE " + json.dumps(out))


def collection(spec_path: str) -> None:
    """The avatars as child collections of a Library collection, the sculpt's meshes under an
    Empty; Synthesize twice from the collection; each result mesh's keys to an .npz."""
    spec = json.load(open(spec_path))
    from blendsynth.hosts.blender import addon as ours
    from blendsynth.hosts.blender.request import job_request

    settings = _avatar_scene(ours, spec, "collection")
    req = job_request(bpy.context, spec["job_folder"])
    out = {"job": {"target": req.target, "training": list(req.training)}, "runs": []}
    for _ in range(2):
        bpy.ops.blendsynth.synthesize()
        out["runs"].append({"result": settings.result.name, "objects": len(bpy.data.objects)})
    meshes = [o for o in [settings.result, *settings.result.children_recursive] if o.type == "MESH"]
    arrays = {}
    for o in meshes:
        for key, pts in _world_keys(o).items():
            arrays[f"{o.get('blendsynth_part', o.name.split('.')[0])}:{key}"] = pts
    np.savez(spec["npz"], **arrays)
    # live on the same scene: the multi-mesh result is updated mesh by mesh, with the exact answer
    from blendsynth.hosts.blender import live as live_mode

    objects = len(bpy.data.objects)
    bpy.ops.blendsynth.live(enable=True)
    out["live_done"] = live_mode.wait(120)
    bpy.ops.blendsynth.live(enable=False)
    live_arrays = {}
    for o in [o for o in [settings.result, *settings.result.children_recursive] if o.type == "MESH"]:
        for key, pts in _world_keys(o).items():
            live_arrays[f"{o.get('blendsynth_part', o.name.split('.')[0])}:{key}"] = pts
    out["live_objects_same"] = len(bpy.data.objects) == objects
    out["live_keys_same"] = sorted(live_arrays) == sorted(arrays)
    out["live_largest_difference"] = max(float(np.abs(live_arrays[k] - arrays[k]).max()) for k in arrays) if out["live_keys_same"] else None
    ours.unregister()
    print("BLENDSYNTH_COLLECTION " + json.dumps(out))


def publish(spec_path: str) -> None:
    """Publish from the imported sculpt and a training folder; then a publish to a bad name."""
    spec = json.load(open(spec_path))
    ours, settings, _ = _with_sculpt(spec)
    bpy.ops.blendsynth.publish(filepath=spec["out"])
    out = {"objects": len(bpy.data.objects)}
    out["error"] = _try(lambda: bpy.ops.blendsynth.publish(filepath=spec["bad_out"]))
    out["library_error"] = _try(lambda: bpy.ops.blendsynth.publish(filepath=spec["library_out"]))
    ours.unregister()
    print("BLENDSYNTH_PUBLISH " + json.dumps(out))


def _edit(sculpt, where, scale: float) -> None:
    """A broad stroke: the points ``where`` selects (of their x) scaled by ``scale``."""
    n = len(sculpt.data.vertices)
    co = np.empty(3 * n, dtype=np.float32)
    sculpt.data.vertices.foreach_get("co", co)
    co = co.reshape(n, 3)
    co[where(co[:, 0])] *= scale
    sculpt.data.vertices.foreach_set("co", co.ravel())
    sculpt.data.update()


def live(spec_path: str) -> None:
    """Live on an imported sculpt: the first answer, then an edit of the sculpt's points (wait
    applies each); a second edit solved but not applied when live is turned off (live off applies
    it); the file saved and opened again; then Synthesize of the edited sculpt, for comparison."""
    import time

    spec = json.load(open(spec_path))
    from blendsynth.hosts.blender import live as live_mode

    ours, settings, sculpt = _with_sculpt(spec)
    bpy.ops.blendsynth.live(enable=True)
    out = {"first": live_mode.wait(120)}
    result = settings.result
    arrays = {f"first:{k}": v for k, v in _world_keys(result).items()}
    _edit(sculpt, lambda x: x > np.median(x), 1.02)  # one side of the face 2% wider
    state = live_mode.get(bpy.context.scene)
    out["edited"] = live_mode.wait(120)
    out["same_object"] = settings.result == result
    arrays.update({f"edited:{k}": v for k, v in _world_keys(settings.result).items()})
    _edit(sculpt, lambda x: x < np.median(x), 1.01)  # the other side 1% wider: solved, then live off
    state.dirty = True  # what the depsgraph handler does (no event loop here)
    state.step(bpy.context)  # hands the points to the worker
    while state.worker.solving():
        time.sleep(0.01)
    out["largest_tick"] = max(state.ticks)
    out["largest_tick_cpu"] = max(state.tick_cpu)
    bpy.ops.blendsynth.live(enable=False)
    out["applied"] = state.applied
    out["legend"] = [e.name for e in settings.legend]
    out["live_colours"] = "displayColor" in settings.result.data.color_attributes
    out["live_after_off"] = live_mode.get(bpy.context.scene) is not None
    out["result_kept"] = settings.result == result and len(result.data.vertices) == len(sculpt.data.vertices)
    arrays.update({f"off:{k}": v for k, v in _world_keys(settings.result).items()})
    blend = spec["npz"][: -len(".npz")] + ".blend"
    bpy.ops.wm.save_as_mainfile(filepath=blend)
    bpy.ops.wm.read_factory_settings(use_empty=True)
    bpy.ops.wm.open_mainfile(filepath=blend)
    settings = bpy.context.scene.blendsynth
    out["reopened"] = {"sculpt": settings.sculpt.name, "result": settings.result.name, "legend": [e.name for e in settings.legend]}
    out["result_name"] = result_name = settings.result.name
    arrays.update({f"reopened:{k}": v for k, v in _world_keys(settings.result).items()})
    settings.result = None  # a fresh object for Synthesize: the two results side by side
    bpy.ops.blendsynth.synthesize()
    out["synthesized"] = settings.result.name != result_name
    arrays.update({f"synth:{k}": v for k, v in _world_keys(settings.result).items()})
    np.savez(spec["npz"], **arrays)
    ours.unregister()
    print("BLENDSYNTH_LIVE " + json.dumps(out))


def rig(spec_path: str) -> None:
    """Synthesize twice from a skinned library: the result's armature, modifier and weighted groups."""
    spec = json.load(open(spec_path))
    ours, settings, _ = _with_sculpt(spec)
    from blendsynth.hosts.blender.request import job_request

    req = job_request(bpy.context, spec["job_folder"])  # the sculpt as Synthesize exports it, kept for the command line
    runs = []
    for _ in range(2):
        bpy.ops.blendsynth.synthesize()
        result = settings.result
        rig = next(m.object for m in result.modifiers if m.type == "ARMATURE" and m.object)
        heads = {b.name: list(rig.matrix_world @ b.head_local) for b in rig.data.bones}  # world space, where the bones start
        weights = np.zeros((len(result.data.vertices), len(result.vertex_groups)))
        for v in result.data.vertices:
            for g in v.groups:
                weights[v.index, g.group] = g.weight
        np.savez(spec["npz"], weights=weights, groups=np.array([g.name for g in result.vertex_groups]))
        weighted = {g.name: 0 for g in result.vertex_groups}
        for v in result.data.vertices:
            for g in v.groups:
                if g.weight > 0:
                    weighted[result.vertex_groups[g.group].name] += 1
        runs.append(
            {
                "armatures": {o.name: sorted(b.name for b in o.data.bones) for o in bpy.data.objects if o.type == "ARMATURE"},
                "modifiers": [m.object.name for m in result.modifiers if m.type == "ARMATURE" and m.object],
                "weighted": weighted,
                "objects": len(bpy.data.objects),
                "heads": heads,
            }
        )
    ours.unregister()
    print("BLENDSYNTH_RIG " + json.dumps({"runs": runs, "target": req.target, "training": list(req.training)}))


def _rig_seen(result, arrays: dict, tag: str) -> dict:
    """What a rigged result holds: every armature (its bones), each mesh's Armature modifier's
    armature, the bones' world-space heads; each mesh's vertex-group weights into ``arrays``."""
    meshes = sorted((o for o in [result, *result.children_recursive] if o.type == "MESH"), key=lambda o: o.name)
    rigs = {m.object.name for o in meshes for m in o.modifiers if m.type == "ARMATURE" and m.object}
    for o in meshes:
        weights = np.zeros((len(o.data.vertices), len(o.vertex_groups)))
        for v in o.data.vertices:
            for g in v.groups:
                weights[v.index, g.group] = g.weight
        arrays[f"{tag}:{o.get('blendsynth_part', o.name.split('.')[0])}:weights"] = weights
        arrays[f"{tag}:{o.get('blendsynth_part', o.name.split('.')[0])}:groups"] = np.array([g.name for g in o.vertex_groups])
    rig = bpy.data.objects[next(iter(rigs))] if len(rigs) == 1 else None
    return {
        "armatures": {o.name: sorted(b.name for b in o.data.bones) for o in bpy.data.objects if o.type == "ARMATURE"},
        "deformed_by": {o.get("blendsynth_part", o.name.split(".")[0]): sorted(rigs) for o in meshes},
        "heads": {b.name: list(rig.matrix_world @ b.head_local) for b in rig.data.bones} if rig else {},
        "objects": len(bpy.data.objects),
    }


def _avatar_scene(ours, spec: dict, mode: str):
    """A fresh Blender with the add-on, the library of avatars as ``spec["training_dir"]``
    (``mode`` "folder") or as child collections of ``spec["characters"]`` ("collection"), and the
    sculpt ``spec["sculpt"]`` (four meshes under an Empty ``Sculpt``); the settings."""
    fresh()
    ours.register()
    settings = bpy.context.scene.blendsynth
    if mode == "folder":
        settings.training_dir = spec["training_dir"]
    else:
        library = bpy.data.collections.new("Library")
        bpy.context.scene.collection.children.link(library)
        for name, npz in spec["characters"].items():
            child = bpy.data.collections.new(name)
            library.children.link(child)
            build(npz, child)
        settings.training_collection = library
    sculpt = bpy.data.objects.new("Sculpt", None)
    bpy.context.scene.collection.objects.link(sculpt)
    for o in build(spec["sculpt"]):
        o.parent = sculpt
    settings.sculpt = sculpt
    return settings


def _heads() -> dict:
    """{bone: world head} of the one armature deforming the result's meshes."""
    meshes = [o for o in [bpy.context.scene.blendsynth.result, *bpy.context.scene.blendsynth.result.children_recursive] if o.type == "MESH"]
    (rig,) = {m.object for o in meshes for m in o.modifiers if m.type == "ARMATURE" and m.object}
    return {b.name: list(rig.matrix_world @ b.head_local) for b in rig.data.bones}


def live_rig(spec_path: str) -> None:
    """Synthesize from the rigged avatars' folder, live on, the sculpt's head made 3% wider on one
    side: the bones before and after, and the job of the edited sculpt (for the command line)."""
    spec = json.load(open(spec_path))
    from blendsynth.hosts.blender import addon as ours
    from blendsynth.hosts.blender import live as live_mode
    from blendsynth.hosts.blender.request import job_request

    settings = _avatar_scene(ours, spec, "folder")
    bpy.ops.blendsynth.synthesize()
    out = {"synthesized": _heads()}
    bpy.ops.blendsynth.live(enable=True)
    out["first"] = live_mode.wait(120)
    head = next(o for o in settings.sculpt.children if o.name == "Head")
    _edit(head, lambda x: x > np.median(x), 1.03)
    state = live_mode.get(bpy.context.scene)
    out["edited"] = live_mode.wait(120)
    out["live"] = _heads()
    out["largest_tick_cpu"] = max(state.tick_cpu)
    out["objects_same"] = len(bpy.data.objects)
    req = job_request(bpy.context, spec["job_folder"])
    out.update(target=req.target, training=list(req.training))
    meshes = [o for o in settings.result.children_recursive if o.type == "MESH"]
    (rig,) = {m.object for o in meshes for m in o.modifiers if m.type == "ARMATURE" and m.object}
    rig.hide_set(True)  # an armature the artist hid: the next exact answer cannot move its bones
    _edit(head, lambda x: x < np.median(x), 1.02)
    try:
        live_mode.wait(120)
        out["hidden_error"] = None
    except Exception as e:  # noqa: BLE001 - the line live stops with
        out["hidden_error"] = str(e)
    bpy.ops.blendsynth.live(enable=False)
    ours.unregister()
    print("BLENDSYNTH_LIVE_RIG " + json.dumps(out))


def rigged(spec_path: str) -> None:
    """A library of avatars skinned to one armature each: Synthesize twice for a sculpt of four
    meshes under an Empty, from the training folder of Blender's exports, then from a collection
    of the avatars as Blender objects (each child collection an avatar and its armature)."""
    spec = json.load(open(spec_path))
    from blendsynth.hosts.blender import addon as ours
    from blendsynth.hosts.blender.request import job_request

    out, arrays = {}, {}
    for mode in ("folder", "collection"):
        settings = _avatar_scene(ours, spec, mode)
        folder = os.path.join(spec["job_folder"], mode)
        os.makedirs(folder)
        req = job_request(bpy.context, folder)
        runs = []
        for k in range(2):
            bpy.ops.blendsynth.synthesize()
            runs.append(_rig_seen(settings.result, arrays, f"{mode}{k}"))
        out[mode] = {"runs": runs, "target": req.target, "training": list(req.training)}
        ours.unregister()
    np.savez(spec["npz"], **arrays)
    print("BLENDSYNTH_RIGGED " + json.dumps(out))


def skin(spec_path: str) -> None:
    """Synthesize twice from a textured library: the result's material, how its image textures are
    wired into the Principled BSDF, whether they are packed, and their pixels (to an .npz)."""
    spec = json.load(open(spec_path))
    ours, settings, _ = _with_sculpt(spec)
    from blendsynth.hosts.blender.request import job_request

    req = job_request(bpy.context, spec["job_folder"])  # the sculpt as Synthesize exports it, kept for the command line
    runs, pixels = [], {}
    for _ in range(2):
        bpy.ops.blendsynth.synthesize()
        result = settings.result
        (material,) = result.data.materials
        tree = material.node_tree
        wired = {}
        for link in tree.links:  # the Principled BSDF's input each image reaches (through a Normal Map or Separate Color)
            if link.to_node.type != "BSDF_PRINCIPLED":
                continue
            node = link.from_node
            while node.type != "TEX_IMAGE" and any(i.links for i in node.inputs):
                node = next(i for i in node.inputs if i.links).links[0].from_node
            if node.type == "TEX_IMAGE":
                wired[link.to_socket.name] = os.path.basename(node.image.filepath)
                image = node.image
                pixels[os.path.basename(image.filepath)] = np.array(image.pixels[:], dtype=np.float32).reshape(
                    image.size[1], image.size[0], -1
                )
        runs.append(
            {
                "material": material.name,
                "wired": wired,
                "packed": sorted(i.name for i in bpy.data.images if i.packed_file is not None),
                "images": sorted(i.name for i in bpy.data.images),
                "materials": sorted(m.name for m in bpy.data.materials),
                "same_object": result == settings.result,
            }
        )
    np.savez(spec["npz"], **pixels)
    ours.unregister()
    print("BLENDSYNTH_SKIN " + json.dumps({"runs": runs, "target": req.target, "training": list(req.training)}))


def install(zip_path: str) -> None:
    import addon_utils

    module = "bl_ext.user_default.blendsynth"
    out = {"before": hasattr(bpy.types.Scene, "blendsynth")}
    bpy.ops.extensions.package_install_files(filepath=zip_path, repo="user_default", enable_on_install=True)
    out["enabled"] = module in bpy.context.preferences.addons
    out["scene_settings"] = hasattr(bpy.types.Scene, "blendsynth")
    out["panel"] = "BLENDSYNTH_PT_main" in dir(bpy.types)
    import blendsynth
    import numpy
    import OpenImageIO as oiio
    import pxr
    import scipy

    out["files"] = {m.__name__: m.__file__ for m in (blendsynth, pxr, scipy, oiio)}
    out["numpy"] = numpy.__version__
    buf = oiio.ImageBuf(oiio.ImageSpec(2, 2, 3, "float"))
    oiio.ImageBufAlgo.fill(buf, (0.25, 0.5, 1.0))
    out["pixels"] = buf.get_pixels(oiio.FLOAT)[1, 1].tolist()  # OpenImageIO's numpy interop, with Blender's numpy
    out["extensions_dir"] = bpy.utils.user_resource("EXTENSIONS")
    addon_utils.disable(module)
    out["disabled_scene_settings"] = hasattr(bpy.types.Scene, "blendsynth")
    print("BLENDSYNTH_INSTALL " + json.dumps(out))


def _try(op) -> str | None:
    """The one line an operator reports as its error (bpy.ops raises it as a RuntimeError), or None."""
    try:
        op()
        return None
    except RuntimeError as e:
        return str(e)


def _artists_rig(result):
    """What an artist adds to a result: an armature of their own (a bone, a custom property), an
    Armature modifier on it, a vertex group of their own and a custom property on the result."""
    data = bpy.data.armatures.new("ArtistRig")
    rig = bpy.data.objects.new("ArtistRig", data)
    bpy.context.scene.collection.objects.link(rig)
    rig["artist"] = "mine"
    bpy.context.view_layer.objects.active = rig
    bpy.ops.object.mode_set(mode="EDIT")
    bone = data.edit_bones.new("Prop")
    bone.head, bone.tail = (0, 0, 0), (0, 0, 1)
    bpy.ops.object.mode_set(mode="OBJECT")
    result.modifiers.new("Artist", "ARMATURE").object = rig
    result.vertex_groups.new(name="Corrective").add(list(range(10)), 0.5, "REPLACE")
    result["note"] = "keep"
    key = result.shape_key_add(name="Corrective", from_mix=False)
    key.data[0].co = (9.0, 9.0, 9.0)


def artist_work(spec_path: str) -> None:
    """Synthesize from the skinned library, the artist rigs the result too, Synthesize again: what
    of the artist's stays; the result set to the sculpt or a training character; a new result
    made while the training collection is the active one."""
    spec = json.load(open(spec_path))
    ours, settings, sculpt = _with_sculpt(spec)
    bpy.ops.blendsynth.synthesize()
    result = settings.result
    _artists_rig(result)
    first_keys = sorted(result.data.shape_keys.key_blocks.keys())
    settings.expressions = "jawOpen"
    bpy.ops.blendsynth.synthesize()
    keys = result.data.shape_keys.key_blocks
    out = {
        "keys": [first_keys, sorted(keys.keys())],
        "corrective_key": list(keys["Corrective"].data[0].co) if "Corrective" in keys else None,
        "armatures": {o.name: sorted(b.name for b in o.data.bones) for o in bpy.data.objects if o.type == "ARMATURE"},
        "modifiers": sorted([m.name, m.object.name] for m in result.modifiers if m.type == "ARMATURE" and m.object),
        "groups": sorted(g.name for g in result.vertex_groups),
        "corrective": sum(1 for v in result.data.vertices for g in v.groups if result.vertex_groups[g.group].name == "Corrective"),
        "props": [bpy.data.objects["ArtistRig"].get("artist"), result.get("note")],
    }
    objects, sculpt_points = len(bpy.data.objects), [tuple(v.co) for v in sculpt.data.vertices]
    settings.result = sculpt
    out["sculpt_errors"] = [_try(bpy.ops.blendsynth.synthesize), _try(lambda: bpy.ops.blendsynth.live(enable=True))]
    library = bpy.data.collections.new("Library")
    bpy.context.scene.collection.children.link(library)
    ada = bpy.data.objects.new("Ada", result.data.copy())
    library.objects.link(ada)
    settings.training_collection, settings.result = library, ada
    out["training_error"] = _try(bpy.ops.blendsynth.synthesize)
    out["untouched"] = len(bpy.data.objects) == objects + 1 and [tuple(v.co) for v in sculpt.data.vertices] == sculpt_points
    settings.training_collection, settings.result = None, None
    layers = bpy.context.view_layer
    layers.active_layer_collection = layers.layer_collection.children["Library"]
    bpy.ops.blendsynth.synthesize()
    out["new_result_in"] = sorted(c.name for c in settings.result.users_collection)
    out["library"] = sorted(o.name for o in library.all_objects)
    ours.unregister()
    print("BLENDSYNTH_ARTIST_WORK " + json.dumps(out))


if __name__ == "__main__":
    {
        "export": export,
        "inspect": inspect,
        "addon": addon,
        "synthesize": synthesize,
        "collection": collection,
        "publish": publish,
        "live": live,
        "skin": skin,
        "rig": rig,
        "rigged": rigged,
        "live_rig": live_rig,
        "install": install,
        "artist_work": artist_work,
    }[sys.argv[1]](sys.argv[2])
