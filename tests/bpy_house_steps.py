"""The Blender side of tests/test_blender_house_review.py: run with a Python that has the ``bpy`` wheel.

python bpy_house_steps.py usd_first SPEC.json    # Blender's older pxr first on sys.path: the add-on runs on usd-core's
python bpy_house_steps.py usd_loaded SPEC.json   # Blender's older pxr imported already (another add-on): refused
python bpy_house_steps.py notes SPEC.json        # Synthesize's notes and warnings in the report area, from a script and the panel
python bpy_house_steps.py script SPEC.json       # a script's Synthesize that never unregisters the add-on: exits cleanly
python bpy_house_steps.py gone SPEC.json         # live on, the sculpt deleted: the panel's line
python bpy_house_steps.py inf SPEC.json          # the inf toggles beside Gradual blends and the sizes
python bpy_house_steps.py gaps SPEC.json         # numbers typed into the gap of a range with an off value: what the panel keeps

Each prints one line ``BLENDSYNTH_<STEP> <json>``.
"""

import json
import sys


def _blenders_pxr_first(folder: str) -> None:
    """``folder`` (a fake USD 24.05 ``pxr``, as Blender 4.2 bundles) first on sys.path, as a real
    Blender has its own site-packages ahead of the extensions' one."""
    sys.path.insert(0, folder)
    import importlib.util

    assert importlib.util.find_spec("pxr").origin.startswith(folder)  # a plain import pxr would get Blender's


def usd_first(spec_path: str) -> None:
    spec = json.load(open(spec_path))
    _blenders_pxr_first(spec["blenders_pxr"])
    import bpy

    addon, settings = _fresh(spec)  # the add-on's first import: before anything imports pxr
    import pxr
    from pxr import Usd, UsdValidation

    bpy.ops.blendsynth.synthesize()
    out = {
        "pxr": pxr.__file__,
        "version": list(Usd.GetVersion()),
        "validation": UsdValidation.__name__,
        "keys": len(settings.result.data.shape_keys.key_blocks),
    }
    addon.unregister()
    print("BLENDSYNTH_USD_FIRST " + json.dumps(out))


def usd_loaded(spec_path: str) -> None:
    spec = json.load(open(spec_path))
    _blenders_pxr_first(spec["blenders_pxr"])
    import pxr.Usd  # noqa: F401  (another add-on's USD hook imported Blender's USD)
    import bpy  # noqa: F401

    try:
        from blendsynth.hosts.blender import addon  # noqa: F401

        out = {"error": None}
    except ImportError as e:
        out = {"error": str(e)}
    print("BLENDSYNTH_USD_LOADED " + json.dumps(out))


def _fresh(spec: dict):
    """A fresh Blender with the add-on, the sculpt imported and chosen, the training folder set."""
    import bpy

    from blendsynth.hosts.blender import addon

    bpy.ops.wm.read_factory_settings(use_empty=True)
    addon.register()
    settings = bpy.context.scene.blendsynth
    before = set(bpy.data.objects)
    bpy.ops.wm.usd_import(filepath=spec["sculpt"])
    settings.sculpt = next(o for o in bpy.data.objects if o not in before and o.type == "MESH")
    settings.training_dir = spec["training_dir"]
    return addon, settings


def notes(spec_path: str) -> None:
    """Characters per blend 6 with five characters: Synthesize from a script (the job here; its
    reports on stdout as Blender prints them) and from the panel (the worker thread's job)."""
    import bpy

    from bpy_publish_steps import modal
    from blendsynth.hosts.blender.operators import BLENDSYNTH_OT_synthesize

    addon, settings = _fresh(json.load(open(spec_path)))
    settings.set_size = 6
    print("BLENDSYNTH_SCRIPT_BEGINS", flush=True)
    bpy.ops.blendsynth.synthesize()
    print("BLENDSYNTH_SCRIPT_ENDS", flush=True)
    out = {"panel": modal(BLENDSYNTH_OT_synthesize, "invoke")["reports"]}
    addon.unregister()
    print("BLENDSYNTH_NOTES " + json.dumps(out))


def gaps(spec_path: str) -> None:
    """Each (option, typed) of the spec set on ``scene.blendsynth`` as the panel sets it: the lines
    the Options panel then draws with an error icon, and Synthesize's error."""
    import bpy

    from bpy_words_steps import drawn

    spec = json.load(open(spec_path))
    addon, s = _fresh(spec)
    out = {"drawn": [], "synthesize": []}
    for name, typed in spec["typed"]:
        default = s.bl_rna.properties[name].default
        setattr(s, name, typed)
        out["drawn"].append([d["text"] for d in drawn(bpy.context) if d["kind"] == "label" and d["icon"] == "ERROR"])
        try:
            bpy.ops.blendsynth.synthesize()
            out["synthesize"].append(None)
        except RuntimeError as e:
            out["synthesize"].append(str(e).strip())
        setattr(s, name, type(typed)(default))
    out["clicks"] = {p.identifier: [p.step / 100, p.default] for p in s.bl_rna.properties if p.type == "FLOAT" and not p.is_array}
    addon.unregister()
    print("BLENDSYNTH_GAPS " + json.dumps(out))


def script(spec_path: str) -> None:
    """What the README's scripting example does: register, Synthesize, and exit (no unregister)."""
    import bpy

    _, settings = _fresh(json.load(open(spec_path)))
    bpy.ops.blendsynth.synthesize()
    print("BLENDSYNTH_SCRIPT " + json.dumps({"result": settings.result.name}))


def inf(spec_path: str) -> None:
    """The Options panel's inf toggles: which it draws, and the options the job gets with them off and on."""
    import bpy

    from bpy_words_steps import drawn
    from blendsynth.hosts.blender import addon
    from blendsynth.hosts.blender.settings import options_from_settings

    bpy.ops.wm.read_factory_settings(use_empty=True)
    addon.register()
    s = bpy.context.scene.blendsynth
    toggles = [[d["name"], d["text"], d["tooltip"]] for d in drawn(bpy.context) if d["kind"] == "prop" and d["name"].endswith("_inf")]
    names = ("transition_cost", "compare_positions_above", "keep_sculpt_above")
    off = options_from_settings(s)[0]
    for name in names:
        setattr(s, f"{name}_inf", True)
    on = options_from_settings(s)[0]
    out = {"toggles": toggles, "off": [getattr(off, n) for n in names], "on": [str(getattr(on, n)) for n in names]}
    addon.unregister()
    print("BLENDSYNTH_INF " + json.dumps(out))


def gone(spec_path: str) -> None:
    import bpy

    from blendsynth.hosts.blender import live, panel

    addon, settings = _fresh(json.load(open(spec_path)))
    live.enable(bpy.context)
    live.wait(120)
    bpy.data.objects.remove(settings.sculpt)
    try:
        live.wait(10)
        error = None
    except Exception as e:  # noqa: BLE001 - the test shows it
        error = str(e)
    out = {"error": error, "panel": list(panel.live_state(bpy.context.scene))}
    addon.unregister()
    print("BLENDSYNTH_GONE " + json.dumps(out))


if __name__ == "__main__":
    steps = {"gone": gone, "usd_first": usd_first, "usd_loaded": usd_loaded, "notes": notes, "gaps": gaps, "script": script, "inf": inf}
    steps[sys.argv[1]](sys.argv[2])
