"""The Blender side of tests/test_blender_words.py: run with a Python that has the ``bpy`` wheel.

python bpy_words_steps.py panel SPEC.json    # the panels drawn into a recording layout: off, after Synthesize, live
python bpy_words_steps.py errors SPEC.json   # the lines Blender shows for real failures of the job
python bpy_words_steps.py twice OUT.json     # register twice, unregister twice: what Blender has at each step
python bpy_words_steps.py bake SPEC.json     # docs/blender_picture.py's baked pose of a keyed cube

Each prints one line ``BLENDSYNTH_<STEP> <json>``.
"""

import json
import os
import sys
import time

import bpy

from blendsynth.hosts.blender import addon, live, panel


class Recorder:
    """A stand-in for ``bpy.types.UILayout`` that keeps what a panel draws: each call's kind,
    its text as Blender would show it (a property's name and tooltip, an operator's label and
    description) and its icon."""

    def __init__(self, drawn: list | None = None):
        self.drawn = [] if drawn is None else drawn
        self.use_property_split = False

    def column(self, **_kw):
        return Recorder(self.drawn)

    row = box = column

    def separator(self, **_kw):
        pass

    def prop(self, data, name, text=None, **kw):
        rna = data.bl_rna.properties[name]
        self.drawn.append({"kind": "prop", "name": name, "text": rna.name if text is None else text, "tooltip": rna.description})

    def operator(self, idname, text=None, icon="NONE", **_kw):
        rna = getattr(bpy.ops, idname.split(".")[0]).__getattr__(idname.split(".")[1]).get_rna_type()
        self.drawn.append({"kind": "operator", "name": idname, "text": rna.name if text is None else text, "tooltip": rna.description})
        return type("Props", (), {})()

    def label(self, text="", icon="NONE", icon_value=0):
        self.drawn.append({"kind": "label", "text": text, "icon": icon, "icon_value": icon_value})


def drawn(context) -> list:
    """Everything the main panel and its Options subpanel draw now."""
    rec = Recorder()
    for cls in panel.CLASSES:
        cls.draw(type("Panel", (), {"layout": rec})(), context)
    return rec.drawn


def _sculpt(path: str):
    before = set(bpy.data.objects)
    bpy.ops.wm.usd_import(filepath=path)
    return next(o for o in bpy.data.objects if o not in before and o.type == "MESH")


def _try(op) -> str | None:
    try:
        op()
    except RuntimeError as e:  # bpy.ops raises the operator's reported error
        return str(e).strip()
    return None


def _fresh(spec_path: str):
    """A fresh Blender with the add-on: (the spec, ``scene.blendsynth``)."""
    spec = json.load(open(spec_path))
    bpy.ops.wm.read_factory_settings(use_empty=True)
    addon.register()
    return spec, bpy.context.scene.blendsynth


def panel_step(spec_path: str) -> None:
    spec, s = _fresh(spec_path)
    s.sculpt, s.training_dir = _sculpt(spec["sculpt"]), spec["training_dir"]
    out = {"off": drawn(bpy.context)}
    bpy.ops.blendsynth.synthesize()
    out["synthesized"] = drawn(bpy.context)
    out["legend"] = [[e.name, list(e.colour)] for e in s.legend]
    out["icons"] = {
        k: [list(p.icon_size), list(p.icon_pixels_float[:4]), len(p.icon_pixels_float)] for k, p in panel._ICONS["legend"].items()
    }
    out["properties"] = {p.identifier: [p.name, p.description, p.type] for p in s.bl_rna.properties if p.identifier != "rna_type"}
    out["limits"] = {
        p.identifier: [p.hard_min, p.hard_max, p.soft_min, p.soft_max]
        for p in s.bl_rna.properties
        if p.type in ("INT", "FLOAT") and not p.is_array
    }
    out["redraws_before_live"] = bpy.app.timers.is_registered(panel.redraw_while_live)
    live.enable(bpy.context)
    out["live_starting"] = panel.live_state(bpy.context.scene)
    drawn(bpy.context)  # the panel drawn with live on: its line is to follow live's state
    out["redraws_while_live"] = [bpy.app.timers.is_registered(panel.redraw_while_live), panel.redraw_while_live()]
    live.wait(120)
    out["live_waiting"] = panel.live_state(bpy.context.scene)
    live.disable(bpy.context)
    out["live_off"] = panel.live_state(bpy.context.scene)
    out["redraws_after_live"] = panel.redraw_while_live()
    # a sculpt the library cannot make (a cube): live fails on its worker, and the panel says so
    bpy.ops.mesh.primitive_cube_add()
    s.sculpt, s.result = bpy.context.active_object, None
    live.enable(bpy.context)
    end = time.perf_counter() + 60
    while not live.error(bpy.context.scene) and time.perf_counter() < end:
        live.get(bpy.context.scene).step(bpy.context)
        time.sleep(0.01)
    out["live_failed"] = panel.live_state(bpy.context.scene)
    out["live_failed_drawn"] = drawn(bpy.context)
    addon.unregister()
    out["redraws_after_unregister"] = bpy.app.timers.is_registered(panel.redraw_while_live)
    print("BLENDSYNTH_PANEL " + json.dumps(out))


def _collection(name: str, objects: list) -> bpy.types.Collection:
    col = bpy.data.collections.new(name)
    bpy.context.scene.collection.children.link(col)
    for obj in objects:
        for c in list(obj.users_collection):
            c.objects.unlink(obj)
        col.objects.link(obj)
    return col


def _keyed(obj, name: str):
    obj.name = name
    obj.shape_key_add(name="Basis")
    key = obj.shape_key_add(name="smile", from_mix=False)
    for p in key.data:  # the key: the basis moved up
        p.co.z += 0.1
    return obj


def errors_step(spec_path: str) -> None:
    spec, s = _fresh(spec_path)
    out = {}
    bpy.ops.mesh.primitive_cube_add()
    s.sculpt, s.training_dir = bpy.context.active_object, spec["training_dir"]
    s.sculpt.name = "Block"
    out["topology"] = _try(bpy.ops.blendsynth.synthesize)
    out["published_topology"] = _try(lambda: bpy.ops.blendsynth.publish(filepath=spec["publish"]))
    s.sculpt = _sculpt(spec["sculpt"])
    s.lock = spec["sculpt"]
    out["lock"] = _try(bpy.ops.blendsynth.synthesize)
    s.property_unset("lock")
    s.confidence = 0.5
    out["confidence"] = _try(bpy.ops.blendsynth.synthesize)
    s.property_unset("confidence")
    # a collection whose characters are not alike: a cube and a sphere, the cube first
    bpy.ops.mesh.primitive_cube_add()
    cube = _keyed(bpy.context.active_object, "Brick")
    bpy.ops.mesh.primitive_uv_sphere_add()
    sphere = _keyed(bpy.context.active_object, "Ball")
    s.training_dir, s.training_collection = "", _collection("Library", [cube, sphere])
    s.sculpt = s.training_collection.objects["Brick"].copy()
    s.sculpt.data = s.sculpt.data.copy()
    s.sculpt.shape_key_clear()
    s.sculpt.name = "Sculpt"
    bpy.context.scene.collection.objects.link(s.sculpt)
    out["collection"] = _try(bpy.ops.blendsynth.synthesize)
    out["tempdir"] = os.path.realpath(__import__("tempfile").gettempdir())
    addon.unregister()
    print("BLENDSYNTH_ERRORS " + json.dumps(out))


def _state() -> dict:
    return {
        "types": sorted(n for n in dir(bpy.types) if n.startswith("BLENDSYNTH")),
        "scene_has_settings": hasattr(bpy.types.Scene, "blendsynth"),
        "load_handlers": [h.__name__ for h in bpy.app.handlers.load_pre],
    }


def twice_step(out_path: str) -> None:  # (its argument: where the spec would be; the states go there too)
    bpy.ops.wm.read_factory_settings(use_empty=True)
    states = {"before": _state()}
    for step in ("register", "register_again", "unregister", "unregister_again", "register_after"):
        try:
            getattr(addon, step.split("_")[0])()
            states[step] = _state()
        except Exception as e:  # noqa: BLE001 - the test says which step raised
            states[step] = f"{type(e).__name__}: {e}"
    addon.unregister()
    json.dump(states, open(out_path, "w"))
    print("BLENDSYNTH_TWICE " + json.dumps(states))


def bake_step(spec_path: str) -> None:
    import importlib.util

    spec = json.load(open(spec_path))
    loader = importlib.util.spec_from_file_location("blender_picture", spec["script"])
    picture = importlib.util.module_from_spec(loader)
    loader.loader.exec_module(picture)
    bpy.ops.wm.read_factory_settings(use_empty=True)
    bpy.ops.mesh.primitive_cube_add()
    cube = _keyed(bpy.context.active_object, "Face")
    cube.data.shape_keys.key_blocks["smile"].name = "jawOpen"
    cube.data.color_attributes.new("other", "FLOAT_COLOR", "POINT")
    cube.data.color_attributes.active_color = cube.data.color_attributes.new("shown", "FLOAT_COLOR", "POINT")
    posed = picture.baked(cube, "jawOpen", 1.0)
    points = lambda data: [[round(c, 6) for c in p.co] for p in data]  # noqa: E731
    print(
        "BLENDSYNTH_BAKE "
        + json.dumps(
            {
                "keys": None if posed.data.shape_keys is None else [k.name for k in posed.data.shape_keys.key_blocks],
                "vertices": points(posed.data.vertices),
                "key_points": points(cube.data.shape_keys.key_blocks["jawOpen"].data),
                "basis_points": points(cube.data.vertices),
                "active_colour": posed.data.color_attributes.active_color.name,
            }
        )
    )


if __name__ == "__main__":
    globals()[f"{sys.argv[1]}_step"](sys.argv[2])
