"""The Blender side of tests/test_blender_live.py: run with a Python that has the ``bpy`` wheel.

python bpy_live_steps.py handler SPEC.json  # live driven through its depsgraph handler and timer; an edit during a solve
python bpy_live_steps.py modes SPEC.json    # Synthesize and live with the sculpt or the result in Edit Mode, from Sculpt Mode
python bpy_live_steps.py changes SPEC.json  # live takes the panel's changes, a deleted result, a second scene's settings

Each prints one line ``BLENDSYNTH_<STEP> <json>`` and writes the arrays it compares to ``spec["npz"]``.
The spec: ``sculpt`` (a USD file Blender imports), ``training_dir`` (the library's folder),
``fewer_dir`` (the same library less one character), ``npz``.
"""

import json
import sys
import time

import bpy
import bmesh  # Blender's own module: importable once bpy is
import numpy as np

#: how long a step waits for live's exact answer before it gives up (s)
TIMEOUT = float(__import__("os").environ.get("BLIVE_TIMEOUT", 180))


def _with_sculpt(spec: dict):
    """A fresh Blender with the add-on registered, the sculpt imported, the library chosen:
    (the add-on module, the scene's settings, the sculpt object)."""
    bpy.ops.wm.read_factory_settings(use_empty=True)
    from blendsynth.hosts.blender import addon

    addon.register()
    bpy.ops.wm.usd_import(filepath=spec["sculpt"])
    settings = bpy.context.scene.blendsynth
    settings.sculpt = next(o for o in bpy.data.objects if o.type == "MESH")
    settings.training_dir = spec["training_dir"]
    return addon, settings, settings.sculpt


def _points(obj) -> np.ndarray:
    co = np.empty(3 * len(obj.data.vertices), dtype=np.float32)
    obj.data.vertices.foreach_get("co", co)
    return co.reshape(-1, 3)


def _edit(obj, side: int, scale: float) -> None:
    """A broad stroke in Object Mode: one side of the face (``side`` +1 or -1, by x) scaled by ``scale``."""
    co = _points(obj)
    x = co[:, 0]
    co[(x > np.median(x)) if side > 0 else (x < np.median(x))] *= scale
    obj.data.vertices.foreach_set("co", co.ravel())
    obj.data.update()


def _edit_in_edit_mode(obj, scale: float) -> None:
    """The same stroke (the +x side) made in Edit Mode, through the edit mesh."""
    bm = bmesh.from_edit_mesh(obj.data)
    xs = np.array([v.co.x for v in bm.verts])
    for v, x in zip(bm.verts, xs):
        if x > np.median(xs):
            v.co *= scale
    bmesh.update_edit_mesh(obj.data)


def _keys(obj) -> dict:
    """{shape key: (n, 3) world points} of a result mesh ('Basis' its points)."""
    keys = obj.data.shape_keys
    world = np.array(obj.matrix_world)
    out = {}
    for block in keys.key_blocks if keys else []:
        co = np.empty(3 * len(obj.data.vertices), dtype=np.float32)
        block.data.foreach_get("co", co)
        out["Basis" if block == keys.reference_key else block.name] = co.reshape(-1, 3) @ world[:3, :3].T + world[:3, 3]
    return out


def _attributes(obj) -> dict:
    """{name: (n,) values} of a result's composition attributes (blendsynth:*, per point)."""
    out = {}
    for a in obj.data.attributes:
        if a.name.startswith("blendsynth:") and a.domain == "POINT" and a.data_type in ("FLOAT", "INT"):
            v = np.empty(len(a.data), dtype=np.float32 if a.data_type == "FLOAT" else np.int32)
            a.data.foreach_get("value", v)
            out[a.name] = v
    return out


def _view() -> dict:
    layer = bpy.context.view_layer
    active = layer.objects.active
    return {
        "mode": bpy.context.mode,
        "active": active.name if active else None,
        "selected": sorted(o.name for o in layer.objects if o.select_get()),
        "modes": {o.name: o.mode for o in layer.objects},
    }


def _try(op) -> str | None:
    try:
        op()
        return None
    except RuntimeError as e:
        return str(e).strip()


def _ticks_until_exact(state, live_mode, timeout: float = TIMEOUT) -> bool:
    """Run the timer's function (``live._tick``, what ``bpy.app.timers`` calls) until the newest
    sculpt's exact answer is in the scene; nothing marks the sculpt changed but the handler."""
    end = time.perf_counter() + timeout
    while time.perf_counter() < end:
        live_mode._tick()
        if state.worker.error:
            raise RuntimeError(state.worker.error)
        last = state.applied[-1] if state.applied else None
        settled = state._changed is None  # no change of the panel waiting to restart the session
        if last and last[1] and last[0] == state.worker.generation and state.worker.idle() and not state.dirty and settled:
            return True
        time.sleep(0.005)
    return False


def _end_with_synthesize(addon, settings, spec: dict, tag: str, out: dict, arrays: dict) -> None:
    """Synthesize of the sculpt as it is now into a new result, for comparison (its shape keys
    ``synth:*``, its attributes ``synth_attr:*``); the arrays saved, the JSON line printed."""
    settings.result = None
    bpy.ops.blendsynth.synthesize()
    arrays.update({f"synth:{k}": v for k, v in _keys(settings.result).items()})
    arrays.update({f"synth_attr:{k}": v for k, v in _attributes(settings.result).items()})
    np.savez(spec["npz"], **arrays)
    addon.unregister()
    print(f"BLENDSYNTH_{tag} " + json.dumps(out))


def handler(spec_path: str) -> None:
    spec = json.load(open(spec_path))
    from blendsynth.hosts.blender import live as live_mode

    addon, settings, sculpt = _with_sculpt(spec)
    other = bpy.data.objects.new("Other", bpy.data.meshes.new("Other"))
    bpy.context.scene.collection.objects.link(other)
    bpy.ops.blendsynth.live(enable=True)
    state = live_mode.get(bpy.context.scene)
    out = {"first": _ticks_until_exact(state, live_mode)}
    arrays = {}
    out["clean_after_first"] = not state.dirty
    other.location = (1.0, 0.0, 0.0)  # an object that is not the sculpt moves
    bpy.context.view_layer.update()
    out["dirty_after_other"] = state.dirty
    _edit(sculpt, +1, 1.02)
    out["dirty_before_update"] = state.dirty
    bpy.context.view_layer.update()  # the depsgraph evaluates: its handler sees the sculpt's geometry change
    out["dirty_after_edit"] = state.dirty
    out["edited"] = _ticks_until_exact(state, live_mode)
    # an edit during a running solve: the newer edit cancels the older work
    _edit(sculpt, -1, 1.02)
    bpy.context.view_layer.update()
    live_mode._tick()  # hands the points to the worker
    older = state.worker.generation
    end = time.perf_counter() + 30
    while not state.worker.busy and time.perf_counter() < end:
        time.sleep(0.001)
    out["older_was_running"] = state.worker.busy
    _edit(sculpt, -1, 1.01)
    bpy.context.view_layer.update()
    live_mode._tick()
    out["newer"] = state.worker.generation
    out["done"] = _ticks_until_exact(state, live_mode)
    out["older"] = older
    out["applied"] = state.applied
    out["ticks"] = state.ticks
    out["tick_cpu"] = state.tick_cpu
    arrays.update({f"live:{k}": v for k, v in _keys(settings.result).items()})
    arrays["sculpt"] = _points(sculpt)
    bpy.ops.blendsynth.live(enable=False)
    _end_with_synthesize(addon, settings, spec, "HANDLER", out, arrays)


def modes(spec_path: str) -> None:
    spec = json.load(open(spec_path))
    from blendsynth.hosts.blender import live as live_mode

    addon, settings, sculpt = _with_sculpt(spec)
    layer = bpy.context.view_layer
    out, arrays = {}, {}
    bpy.ops.blendsynth.synthesize()
    result = settings.result
    objects = len(bpy.data.objects)
    arrays.update({f"first:{k}": v for k, v in _keys(result).items()})
    # the sculpt edited in Edit Mode, Synthesize from there: the edit is taken, Edit Mode kept
    for o in layer.objects:
        o.select_set(o == sculpt)
    layer.objects.active = sculpt
    bpy.ops.object.mode_set(mode="EDIT")
    _edit_in_edit_mode(sculpt, 1.02)
    before = _view()
    out["sculpt_edit_error"] = _try(bpy.ops.blendsynth.synthesize)
    out["sculpt_edit_view"] = [before, _view()]
    arrays.update({f"edit:{k}": v for k, v in _keys(result).items()})
    # the result in Edit Mode: updated out of it, back in it after, nothing left behind
    bpy.ops.object.mode_set(mode="OBJECT")
    for o in layer.objects:
        o.select_set(o == result)
    layer.objects.active = result
    bpy.ops.object.mode_set(mode="EDIT")
    _edit(sculpt, +1, 1.01)  # (the sculpt, in Object Mode, changes again)
    before = _view()
    out["result_edit_error"] = _try(bpy.ops.blendsynth.synthesize)
    out["result_edit_view"] = [before, _view()]
    out["objects_same"] = len(bpy.data.objects) == objects and settings.result == result
    bpy.ops.object.mode_set(mode="OBJECT")
    arrays.update({f"result_edit:{k}": v for k, v in _keys(result).items()})
    # live with the result in Edit Mode: one line, live off, nothing left behind
    layer.objects.active = result
    bpy.ops.object.mode_set(mode="EDIT")
    out["live_result_edit"] = _try(lambda: bpy.ops.blendsynth.live(enable=True))
    state = live_mode.get(bpy.context.scene)
    waited = None
    if state is not None:
        try:
            live_mode.wait(TIMEOUT)
        except Exception as e:  # noqa: BLE001 - the line the test asserts
            waited = str(e)
    out["live_result_edit_wait"] = waited
    out["live_after_refusal"] = live_mode.get(bpy.context.scene) is not None
    out["live_error_line"] = live_mode.error(bpy.context.scene)
    out["objects_same_after_live"] = len(bpy.data.objects) == objects
    bpy.ops.object.mode_set(mode="OBJECT")
    # from Sculpt Mode: the artist's mode, active object and selection as they were
    for o in layer.objects:
        o.select_set(o == sculpt)
    layer.objects.active = sculpt
    bpy.ops.object.mode_set(mode="SCULPT")
    before = _view()
    out["sculpt_mode_error"] = _try(bpy.ops.blendsynth.synthesize)
    out["sculpt_mode_view"] = [before, _view()]
    out["objects_same_after_sculpt_mode"] = len(bpy.data.objects) == objects
    # live with the sculpt in Edit Mode: an Edit Mode edit is followed
    bpy.ops.object.mode_set(mode="EDIT")
    bpy.ops.blendsynth.live(enable=True)
    state = live_mode.get(bpy.context.scene)
    out["live_first"] = _ticks_until_exact(state, live_mode)
    _edit_in_edit_mode(sculpt, 1.01)
    bpy.context.view_layer.update()
    out["live_edit_mode_dirty"] = state.dirty
    out["live_edit_mode_followed"] = _ticks_until_exact(state, live_mode)
    out["live_edit_mode_generation"] = state.worker.generation
    arrays.update({f"live_edit:{k}": v for k, v in _keys(result).items()})
    bpy.ops.blendsynth.live(enable=False)
    out["sculpt_still_in_edit_mode"] = sculpt.mode
    bpy.ops.object.mode_set(mode="OBJECT")
    # bringing the result in fails after the import: what the import made goes again
    from blendsynth.hosts.blender import scene_io

    def fail(*_args):
        raise RuntimeError("made to fail")

    kept, scene_io.update_in_place = scene_io.update_in_place, fail
    objects = len(bpy.data.objects)
    out["failed_bring_in"] = _try(bpy.ops.blendsynth.synthesize)
    out["objects_same_after_failure"] = len(bpy.data.objects) == objects
    scene_io.update_in_place = kept
    _end_with_synthesize(addon, settings, spec, "MODES", out, arrays)


def _ui_delete(obj) -> None:
    for o in bpy.context.view_layer.objects:
        o.select_set(o == obj)
    bpy.ops.object.delete()


def _delete_while_applying(state, live_mode, sculpt, side: int, scale: float, delete) -> dict:
    """An edit of the sculpt (``_edit``), then ``delete(result)`` while its answer goes in (one
    array a tick), then the ticks until the exact answer is in: what live did."""
    _edit(sculpt, side, scale)
    bpy.context.view_layer.update()
    settings = bpy.context.scene.blendsynth
    budget, live_mode.STEP_BUDGET = live_mode.STEP_BUDGET, 0.0
    end = time.perf_counter() + TIMEOUT
    while state._applying is None and time.perf_counter() < end:
        live_mode._tick()
        time.sleep(0.002)
    seen = {"was_applying": state._applying is not None}
    live_mode._tick()  # a step more of it in the scene
    delete(settings.result)
    live_mode.STEP_BUDGET = budget
    seen["done"] = _ticks_until_exact(state, live_mode)
    seen["error"] = live_mode.error(bpy.context.scene)
    seen["remade"] = settings.result is not None and settings.result.name in bpy.context.scene.objects
    return seen


def changes(spec_path: str) -> None:
    spec = json.load(open(spec_path))
    from blendsynth.hosts.blender import live as live_mode

    addon, settings, sculpt = _with_sculpt(spec)
    out, arrays = {}, {}
    bpy.ops.blendsynth.live(enable=True)
    state = live_mode.get(bpy.context.scene)
    out["first"] = _ticks_until_exact(state, live_mode)
    first_attributes = _attributes(settings.result)
    # an option flicks through values and back within the settling time: nothing restarts
    for value in ("jawOpen", "mouthSmile_L", "jawOpen", ""):
        settings.expressions = value
        live_mode._tick()
    out["restarts_after_flicker"] = state.restarts
    # an option changed while live is on: the next solve takes it (the session restarts)
    settings.expressions = "jawOpen mouthSmile_L"
    ticks = len(state.ticks)
    out["options_taken"] = _ticks_until_exact(state, live_mode)
    out["restart_tick"] = [max(state.ticks[ticks:]), max(state.tick_cpu[ticks:])]  # the tick that wrote the sculpt's stage again
    out["keys_after_option"] = sorted(_keys(settings.result))
    # the library changed: the next solve is of the new library
    settings.training_dir = spec["fewer_dir"]
    out["library_taken"] = _ticks_until_exact(state, live_mode)
    out["legend_after_library"] = [e.name for e in settings.legend]
    out["weights_after_library"] = sorted(n for n in _attributes(settings.result) if n.startswith("blendsynth:weight:"))
    out["restarts"] = state.restarts
    # edits, and the result deleted while their answers go in, as the viewport's Delete does (the
    # Result field keeps the object, out of the scene) and for good (removed from the file)
    out["ui_delete"] = _delete_while_applying(state, live_mode, sculpt, +1, 1.03, lambda o: _ui_delete(o))
    out["data_delete"] = _delete_while_applying(state, live_mode, sculpt, -1, 1.01, lambda o: bpy.data.objects.remove(o, do_unlink=True))
    live_attributes = _attributes(settings.result)
    arrays.update({f"live:{k}": v for k, v in _keys(settings.result).items()})
    arrays.update({f"live_attr:{k}": v for k, v in live_attributes.items()})
    out["attributes_moved"] = float(np.abs(live_attributes["blendsynth:residual"] - first_attributes["blendsynth:residual"]).max())
    # a second scene, its own sculpt and settings, live in both: each scene's live reads its own
    a = bpy.context.scene
    b = bpy.data.scenes.new("B")
    twin = bpy.data.objects.new("Twin", sculpt.data.copy())
    b.collection.objects.link(twin)
    sb = b.blendsynth
    sb.sculpt, sb.training_dir, sb.expressions = twin, spec["training_dir"], "mouthSmile_L"
    with bpy.context.temp_override(scene=b, view_layer=b.view_layers[0]):
        live_mode.enable(bpy.context)
    state_b = live_mode.get(b)
    end = time.perf_counter() + TIMEOUT
    while not (state_b.applied and state_b.applied[-1][1] and state_b.worker.idle()) and time.perf_counter() < end:
        live_mode._tick()  # bpy.context.scene is A throughout
        if state_b.worker.error:
            raise RuntimeError(state_b.worker.error)
        time.sleep(0.005)
    out["context_scene"] = bpy.context.scene.name
    out["b_result"] = sb.result.name if sb.result else None
    out["b_result_scenes"] = sorted(s.name for s in sb.result.users_scene) if sb.result else []
    out["b_keys"] = sorted(_keys(sb.result)) if sb.result else []
    out["b_legend"] = [e.name for e in sb.legend]
    out["a_result_scenes"] = sorted(s.name for s in settings.result.users_scene)
    out["a_legend"] = [e.name for e in a.blendsynth.legend]
    with bpy.context.temp_override(scene=b, view_layer=b.view_layers[0]):
        live_mode.disable(bpy.context)
    bpy.ops.blendsynth.live(enable=False)
    _end_with_synthesize(addon, settings, spec, "CHANGES", out, arrays)


if __name__ == "__main__":
    {"handler": handler, "modes": modes, "changes": changes}[sys.argv[1]](sys.argv[2])
