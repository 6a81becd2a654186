"""The Blender side of tests/test_blender_safe_review.py (the hostile and newcomer reviews: what
Synthesize and Publish must never overwrite, the inputs they refuse in one line): run with a Python
that has the ``bpy`` wheel (blendsynth[blender]).

python bpy_safe_steps.py publish SPEC.json  # Publish onto files it did not write: refused, each byte kept
python bpy_safe_steps.py result SPEC.json   # a result sharing its mesh, a library head as the result, bad sculpts
python bpy_safe_steps.py keys SPEC.json     # a training collection's shape keys as Blender shows them
python bpy_safe_steps.py live_result SPEC.json  # the Result field changed while live is on: never into the sculpt or a head
"""

import hashlib
import json
import os
import shutil
import sys

import bpy
import numpy as np

from bpy_steps import _try, _with_sculpt


def tried(op) -> str | None:
    line = _try(op)
    return None if line is None else line.strip()


def digest(folder: str) -> dict:
    """{path under ``folder``: md5 of its bytes (a folder: None)}."""
    out = {}
    for root, dirs, files in os.walk(folder):
        out.update({os.path.relpath(os.path.join(root, d), folder): None for d in dirs})
        for f in files:
            with open(os.path.join(root, f), "rb") as fh:
                out[os.path.relpath(os.path.join(root, f), folder)] = hashlib.md5(fh.read()).hexdigest()
    return out


def imported(path: str) -> list:
    before = set(bpy.data.objects)
    bpy.ops.wm.usd_import(filepath=path)
    return [o for o in bpy.data.objects if o not in before]


def points(obj) -> np.ndarray:
    co = np.empty(3 * len(obj.data.vertices), dtype=np.float32)
    obj.data.vertices.foreach_get("co", co)
    return co


def publish(spec_path: str) -> None:
    """Publish (folder mode) onto the sculpt's own file, beside a sculpt file of the artist's, with an
    empty path, with a folder of the artist's named as a collection's characters; then (collection mode)
    over a ``NAME.training/`` holding the artist's notes, and twice over its own files."""
    spec = json.load(open(spec_path))
    out = spec["out"]
    shutil.copy(spec["sculpt"], os.path.join(out, "mysculpt.usdc"))
    shutil.copy(spec["sculpt"], os.path.join(out, "A.sculpt.usdc"))
    with open(os.path.join(out, "Hero.sculpt.usdc"), "w") as f:
        f.write("mine")
    os.makedirs(os.path.join(out, "Own.training"))
    with open(os.path.join(out, "Own.training", "notes.txt"), "w") as f:
        f.write("precious")
    ours, s, sculpt = _with_sculpt({"sculpt": os.path.join(out, "mysculpt.usdc"), "training_dir": spec["training_dir"]})
    before = digest(out)
    seen = {"refused": {}}
    for name in ("mysculpt.usdc", "Hero.usdc", "A.usdc"):
        seen["refused"][name] = tried(lambda name=name: bpy.ops.blendsynth.publish(filepath=os.path.join(out, name)))
    seen["empty"] = tried(lambda: bpy.ops.blendsynth.publish(filepath=""))
    seen["refused_same"] = digest(out) == before
    seen["own"] = [tried(lambda: bpy.ops.blendsynth.publish(filepath=os.path.join(out, "Own.usdc"))) for _ in range(2)]
    seen["own_training_kept"] = digest(os.path.join(out, "Own.training")) == {"notes.txt": before["Own.training/notes.txt"]}
    from blendsynth.stage.library import folder_characters

    library = os.path.join(out, "library_with_asset")
    shutil.copytree(spec["training_dir"], library)
    shutil.copy(os.path.join(out, "Own.usdc"), library)
    seen["characters_beside_an_asset"] = [os.path.basename(c.path) for c in folder_characters(library)]

    collection = bpy.data.collections.new("Lib")
    bpy.context.scene.collection.children.link(collection)
    for name in ("Ada", "Bram", "Cleo"):
        for o in imported(os.path.join(spec["training_dir"], f"{name}.usdc")):
            for c in o.users_collection:
                c.objects.unlink(o)
            collection.objects.link(o)
    s.training_dir, s.training_collection = "", collection
    os.makedirs(os.path.join(out, "Col.training"))
    with open(os.path.join(out, "Col.training", "my_notes.txt"), "w") as f:
        f.write("precious")
    before = digest(out)
    seen["collection_refused"] = tried(lambda: bpy.ops.blendsynth.publish(filepath=os.path.join(out, "Col.usdc")))
    seen["collection_refused_same"] = digest(out) == before
    seen["collection_again"] = [tried(lambda: bpy.ops.blendsynth.publish(filepath=os.path.join(out, "Fresh.usdc"))) for _ in range(2)]
    seen["fresh_training"] = sorted(os.listdir(os.path.join(out, "Fresh.training")))
    with open(os.path.join(out, "Fresh.training", "my_notes.txt"), "w") as f:
        f.write("precious")
    seen["notes_refused"] = tried(lambda: bpy.ops.blendsynth.publish(filepath=os.path.join(out, "Fresh.usdc")))
    seen["notes_kept"] = "my_notes.txt" in os.listdir(os.path.join(out, "Fresh.training"))
    os.remove(os.path.join(out, "Fresh.training", "my_notes.txt"))
    shutil.copy(os.path.join(spec["training_dir"], "Dov.usdc"), os.path.join(out, "Fresh.training", "my_best.usdc"))
    seen["own_usdc_refused"] = tried(lambda: bpy.ops.blendsynth.publish(filepath=os.path.join(out, "Fresh.usdc")))
    seen["own_usdc_kept"] = "my_best.usdc" in os.listdir(os.path.join(out, "Fresh.training"))
    s.training_collection = None
    s.training_dir = "//lib"
    seen["relative_library"] = tried(bpy.ops.blendsynth.synthesize)
    ours.unregister()
    print("BLENDSYNTH_SAFE_PUBLISH " + json.dumps(seen))


def result(spec_path: str) -> None:
    """Synthesize where it would overwrite what the artist made: a result and a sculpt sharing one mesh
    (a linked duplicate, either way), a training character imported from the library as the result;
    and sculpts or collections it cannot read (an empty mesh; a character without shape keys)."""
    spec = json.load(open(spec_path))
    ours, s, face = _with_sculpt(spec)
    seen = {"first": tried(bpy.ops.blendsynth.synthesize)}
    made = s.result
    linked = bpy.data.objects.new("MySculpt2", made.data)  # Alt+D of the result, sculpted on
    bpy.context.scene.collection.objects.link(linked)
    mine = points(linked) * 1.1
    linked.data.vertices.foreach_set("co", mine)
    s.sculpt = linked
    seen["sculpt_shares_result"] = tried(bpy.ops.blendsynth.synthesize)
    seen["sculpt_kept"] = bool(np.array_equal(points(linked), mine))
    s.sculpt = face
    twin = bpy.data.objects.new("FaceDup", face.data)  # Alt+D of the sculpt
    bpy.context.scene.collection.objects.link(twin)
    s.result = twin
    face_before = points(face)
    seen["result_shares_sculpt"] = tried(bpy.ops.blendsynth.synthesize)
    seen["face_kept"] = bool(np.array_equal(points(face), face_before)) and face.data.shape_keys is None
    head = next(o for o in imported(os.path.join(spec["training_dir"], "Ada.usdc")) if o.type == "MESH")
    keys_before = {k.name: points_of(k) for k in head.data.shape_keys.key_blocks}
    s.result = head
    seen["result_is_a_library_head"] = tried(bpy.ops.blendsynth.synthesize)
    seen["head_kept"] = {k.name: points_of(k).tolist() for k in head.data.shape_keys.key_blocks} == {
        n: v.tolist() for n, v in keys_before.items()
    }
    s.result = made
    for o in (linked, twin, head):
        bpy.data.objects.remove(o)
    seen["again_into_its_result"] = tried(bpy.ops.blendsynth.synthesize)
    empty = bpy.data.objects.new("EmptyMesh", bpy.data.meshes.new("Empty"))
    bpy.context.scene.collection.objects.link(empty)
    s.sculpt = empty
    seen["empty_sculpt"] = tried(bpy.ops.blendsynth.synthesize)
    far = bpy.data.objects.new("Far", face.data.copy())
    bpy.context.scene.collection.objects.link(far)
    far.data.vertices[5].co.x = 1e30
    s.sculpt = far
    seen["far_sculpt"] = tried(bpy.ops.blendsynth.synthesize)
    s.sculpt = face
    collection = bpy.data.collections.new("Lib")
    bpy.context.scene.collection.children.link(collection)
    for name in ("Ada", "Bram", "Cleo"):
        child = bpy.data.collections.new(name)
        collection.children.link(child)
        for o in imported(os.path.join(spec["training_dir"], f"{name}.usdc")):
            for c in o.users_collection:
                c.objects.unlink(o)
            child.objects.link(o)
            if name == "Cleo" and o.type == "MESH":
                o.shape_key_clear()
    s.training_dir, s.training_collection, s.result = "", collection, None
    seen["character_without_keys"] = tried(bpy.ops.blendsynth.synthesize)
    ours.unregister()
    print("BLENDSYNTH_SAFE_RESULT " + json.dumps(seen))


def live_result(spec_path: str) -> None:
    """Live on, then the Result field set to the sculpt itself, to a linked duplicate of the sculpt
    and to an imported training head, each followed by an edit of the sculpt: live stops in one line
    and none of them is moved or given keys."""
    from blendsynth.hosts.blender import live

    spec = json.load(open(spec_path))
    seen = {}
    for case in ("sculpt", "linked", "head"):
        ours, s, sculpt = _with_sculpt(spec)
        bpy.ops.blendsynth.live(enable=True)
        live.wait(120)
        if case == "sculpt":
            victim = sculpt
        elif case == "linked":
            victim = sculpt.copy()  # Alt+D: a new object on the sculpt's mesh
            bpy.context.scene.collection.objects.link(victim)
        else:
            victim = next(o for o in imported(os.path.join(spec["training_dir"], "Ada.usdc")) if o.type == "MESH")
        before = points(victim)
        keys_before = victim.data.shape_keys is not None and len(victim.data.shape_keys.key_blocks)
        s.result = victim
        pts = points(sculpt).reshape(-1, 3)
        pts[:, 0] *= 1.02  # the artist's edit of the sculpt
        sculpt.data.vertices.foreach_set("co", pts.astype(np.float32).ravel())
        sculpt.data.update()
        edited = points(sculpt) if case != "head" else before
        try:
            live.wait(120)
            line = None
        except Exception as e:  # noqa: BLE001 - the one line live stops with
            line = str(e)
        after = points(victim)
        seen[case] = {
            "line": line,
            "moved": float(np.abs(after - (edited if case != "head" else before)).max()),
            "keys": (victim.data.shape_keys is not None and len(victim.data.shape_keys.key_blocks)) == keys_before,
            "live_on": live.get(bpy.context.scene) is not None,
        }
        live.disable_all()
        ours.unregister()
    print("BLENDSYNTH_SAFE_LIVE_RESULT " + json.dumps(seen))


def points_of(key) -> np.ndarray:
    co = np.empty(3 * len(key.data), dtype=np.float32)
    key.data.foreach_get("co", co)
    return co


def keys(spec_path: str) -> None:
    """A training character's mesh with a key relative to another key, a key through a vertex group, a
    muted key and an inbetween key blendsynth made (``jawOpen/half``), read as a character: each
    shape as Blender shows it at value 1 alone; the muted key and the inbetween left out."""
    bpy.ops.wm.read_factory_settings(use_empty=True)
    mesh = bpy.data.meshes.new("Quad")
    mesh.from_pydata([(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0)], [], [(0, 1, 2, 3)])
    obj = bpy.data.objects.new("Quad", mesh)
    bpy.context.scene.collection.objects.link(obj)
    basis = obj.shape_key_add(name="Basis")
    lifted = {}
    for name, dz in (("jawOpen", 1.0), ("smile", 3.0), ("browRaise", 2.0), ("sneer", 5.0), ("jawOpen/half", 0.4)):
        key = obj.shape_key_add(name=name, from_mix=False)
        for p in key.data:
            p.co.z += dz
        lifted[name] = dz
    keys = mesh.shape_keys.key_blocks
    keys["smile"].relative_key = keys["jawOpen"]  # smile: 3 above the basis, relative to jawOpen's 1
    group = obj.vertex_groups.new(name="left")
    group.add([0, 3], 0.5, "REPLACE")
    keys["browRaise"].vertex_group = "left"
    keys["sneer"].mute = True
    import logging

    from blendsynth.hosts.blender import scene_io
    from blendsynth.log import LOGGER

    class Lines(logging.Handler):
        lines: list = []

        def emit(self, record):
            self.lines.append(record.getMessage())

    handler = Lines()
    LOGGER.addHandler(handler)
    arrays = scene_io.mesh_arrays(obj, bpy.context.evaluated_depsgraph_get(), shape_keys=True)
    LOGGER.removeHandler(handler)
    seen = {name: co[:, 2].round(6).tolist() for name, co in arrays.shapes.items()}
    print("BLENDSYNTH_SAFE_KEYS " + json.dumps({"shapes": seen, "basis": basis.name, "warnings": handler.lines}))


if __name__ == "__main__":
    {"publish": publish, "result": result, "keys": keys, "live_result": live_result}[sys.argv[1]](sys.argv[2])
