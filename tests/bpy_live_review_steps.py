"""The Blender side of tests/test_blender_live_review.py: run with a Python that has the ``bpy`` wheel.

python bpy_live_review_steps.py panel SPEC.json   # live takes an option and the folder's new file; Edit Mode; a moved result
python bpy_live_review_steps.py beside SPEC.json  # live hears an edit of a mesh beside the sculpt (Blender's import)
python bpy_live_review_steps.py keys SPEC.json    # an inbetween's key removed takes its driver with it
python bpy_live_review_steps.py scene SPEC.json   # a textured result's attributes and packed images, the file saved and unpacked

Each prints one line ``BLENDSYNTH_<STEP> <json>`` and writes the arrays it compares to ``spec["npz"]``.
The spec: ``sculpt`` (a USD file Blender imports), ``training_dir`` (the library's folder),
``extra`` (a character's file ``panel`` copies into the folder while live is on), ``npz``;
``beside``: ``part`` (the mesh beside the sculpt it edits), ``sculpt_object``.
"""

import json
import shutil
import sys

import bpy
import numpy as np

from bpy_live_steps import TIMEOUT, _edit, _ticks_until_exact, _with_sculpt


def _local(obj) -> dict:
    """{shape key: (n, 3) points in the object's own space} of a result mesh ('Basis' its reference key)."""
    keys = obj.data.shape_keys
    out = {}
    for block in keys.key_blocks if keys else []:
        co = np.empty(3 * len(obj.data.vertices), dtype=np.float32)
        block.points.foreach_get("co", co)
        out["Basis" if block == keys.reference_key else block.name] = co.reshape(-1, 3)
    return out


def _line(op) -> str | None:
    """The one line an operator or call failed with (None: it did not)."""
    try:
        op()
        return None
    except Exception as e:  # noqa: BLE001 - the line is what the test asserts
        return str(e).strip()


def panel(spec_path: str) -> None:
    spec = json.load(open(spec_path))
    from blendsynth.hosts.blender import live as live_mode
    from blendsynth.hosts.blender.panel import live_state

    addon, s, sculpt = _with_sculpt(spec)
    scene = bpy.context.scene
    out, arrays = {}, {}
    bpy.ops.blendsynth.live(enable=True)
    state = live_mode.get(scene)
    out["first"] = live_mode.wait(TIMEOUT)
    # an option changed: wait() waits for it to settle, the session restarts, its exact answer goes in
    s.set_size = 2
    out["option_waited"] = live_mode.wait(TIMEOUT)
    out["restarts_after_option"] = state.restarts
    # a character saved into the training folder: the session restarts on it
    shutil.copy(spec["extra"], spec["training_dir"])
    out["file_waited"] = live_mode.wait(TIMEOUT)
    out["restarts_after_file"] = state.restarts
    out["legend_after_file"] = [e.name for e in s.legend]
    # the result moved by the artist: live's answers stay with it (the result's own space, as Synthesize)
    s.result.location = (30.0, 0.0, 0.0)
    _edit(sculpt, +1, 1.02)
    out["moved_waited"] = live_mode.wait(TIMEOUT)
    out["moved_location"] = list(s.result.location)
    arrays.update({f"moved:{k}": v for k, v in _local(s.result).items()})
    # the result in Edit Mode while live is on: the answer waits (one line), live stays on, and goes in after
    layer = bpy.context.view_layer
    for o in layer.objects:
        o.select_set(o == s.result)
    layer.objects.active = s.result
    before = _local(s.result)["Basis"]
    bpy.ops.object.mode_set(mode="EDIT")
    _edit(sculpt, -1, 1.02)
    out["edit_wait"] = _line(lambda: live_mode.wait(TIMEOUT))
    out["edit_panel"] = live_state(scene)[0]
    out["edit_off"] = _line(lambda: live_mode.disable(bpy.context))
    out["edit_still_on"] = live_mode.get(scene) is state
    bpy.ops.object.mode_set(mode="OBJECT")
    out["edit_untouched"] = bool(np.array_equal(_local(s.result)["Basis"], before))
    out["after_edit_waited"] = live_mode.wait(TIMEOUT)
    out["after_edit_moved"] = float(np.abs(_local(s.result)["Basis"] - before).max())
    arrays.update({f"live:{k}": v for k, v in _local(s.result).items()})
    # live off right after a change of an option: the result is not the exact one for the panel
    s.set_size = 3
    out["exact_after_change"] = live_mode.disable(bpy.context)
    s.set_size = 2
    # Synthesize in place keeps the moved result where it is, with live's answer
    bpy.ops.blendsynth.synthesize()
    out["synth_location"] = list(s.result.location)
    arrays.update({f"synth:{k}": v for k, v in _local(s.result).items()})
    np.savez(spec["npz"], **arrays)
    addon.unregister()
    print("BLENDSYNTH_PANEL " + json.dumps(out))


def beside(spec_path: str) -> None:
    spec = json.load(open(spec_path))
    from blendsynth.hosts.blender import live as live_mode

    bpy.ops.wm.read_factory_settings(use_empty=True)
    from blendsynth.hosts.blender import addon

    addon.register()
    bpy.ops.wm.usd_import(filepath=spec["sculpt"])
    s = bpy.context.scene.blendsynth
    s.sculpt, s.training_dir = bpy.data.objects[spec["sculpt_object"]], spec["training_dir"]
    bpy.ops.blendsynth.live(enable=True)
    state = live_mode.get(bpy.context.scene)
    out = {"first": _ticks_until_exact(state, live_mode)}
    part = bpy.data.objects[spec["part"]]
    out["part_is_beside"] = part.parent is None and part not in s.sculpt.children_recursive
    result = {o.name: o for o in s.result.children_recursive if o.type == "MESH"}
    before = {name: _local(o)["Basis"].copy() for name, o in result.items()}
    co = np.empty(3 * len(part.data.vertices), dtype=np.float32)
    part.data.vertices.foreach_get("co", co)
    part.data.vertices.foreach_set("co", co * 1.3)
    part.data.update()
    bpy.context.view_layer.update()  # the depsgraph evaluates: its handler sees the part change
    out["dirty_after_part_edit"] = state.dirty
    out["edited"] = _ticks_until_exact(state, live_mode)
    out["moved"] = {name: float(np.abs(_local(o)["Basis"] - before[name]).max()) for name, o in result.items()}
    bpy.ops.blendsynth.live(enable=False)

    def names() -> list:
        return sorted([s.result.name, *(o.name for o in s.result.children_recursive)])

    out["live_names"] = names()
    s.result = None
    bpy.ops.blendsynth.synthesize()
    out["synth_names"] = names()
    made = s.result
    bpy.ops.blendsynth.synthesize()  # in place
    out["again_names"], out["again_same"] = names(), s.result == made
    out["all_names"] = sorted(o.name for o in bpy.data.objects)
    addon.unregister()
    print("BLENDSYNTH_BESIDE " + json.dumps(out))


def keys(spec_path: str) -> None:
    spec = json.load(open(spec_path))
    addon, s, sculpt = _with_sculpt(spec)
    bpy.ops.blendsynth.synthesize()

    def drivers() -> list:
        sk = s.result.data.shape_keys
        return [(f.data_path, f.driver.is_valid) for f in (sk.animation_data.drivers if sk.animation_data else [])]

    out = {"drivers_before": drivers()}
    s.expressions = "mouthSmile_L"
    bpy.ops.blendsynth.synthesize()
    out["keys_after"] = [k.name for k in s.result.data.shape_keys.key_blocks]
    out["drivers_after"] = drivers()
    s.expressions = ""
    bpy.ops.blendsynth.synthesize()
    out["drivers_again"] = drivers()
    addon.unregister()
    print("BLENDSYNTH_KEYS " + json.dumps(out))


def scene(spec_path: str) -> None:
    """Synthesize twice from a textured library (the second in place): the result's attributes,
    its images' paths; the file saved into ``spec["blend"]`` and its images unpacked beside it."""
    spec = json.load(open(spec_path))
    addon, s, sculpt = _with_sculpt(spec)
    out = {"runs": []}
    for _ in range(2):
        bpy.ops.blendsynth.synthesize()
        images = [i for i in bpy.data.images if i.source == "FILE"]
        out["runs"].append(
            {
                "attributes": sorted(a.name for a in s.result.data.attributes if a.name.startswith("blendsynth:")),
                "images": sorted((i.name, i.filepath_raw, i.packed_file is not None) for i in images),
            }
        )
    bpy.ops.wm.save_as_mainfile(filepath=spec["blend"])
    bpy.ops.file.unpack_all(method="WRITE_LOCAL")
    out["unpacked"] = sorted((i.name, i.filepath_raw, i.packed_file is not None) for i in bpy.data.images if i.source == "FILE")
    addon.unregister()
    print("BLENDSYNTH_SCENE " + json.dumps(out))


if __name__ == "__main__":
    {"panel": panel, "beside": beside, "keys": keys, "scene": scene}[sys.argv[1]](sys.argv[2])
