"""Live and the result in the scene after the review of the merged add-on (issue 40's hostile
review 4-8 and 12, the newcomer's 2, 3, 16 and 17), headless through the bpy wheel: live hears
a mesh beside the sculpt and a new file in the training folder, ``wait`` waits for a change of
the panel to be taken, the result in Edit Mode holds live's answer instead of losing it, a moved
result stays where the artist put it, an inbetween's key removed takes its driver with it. The
Blender side is tests/bpy_live_review_steps.py."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys

import numpy as np
import pytest

import procedural
from blender_helpers import export_avatars, needs_bpy, step_json
from usd_helpers import SAMPLES

STEPS = os.path.join(os.path.dirname(os.path.abspath(__file__)), "bpy_live_review_steps.py")


def _run(tmp_path, step: str, **spec) -> tuple[dict, dict]:
    """bpy_live_review_steps.py ``step`` with ``spec`` (and ``npz``): (its JSON, the arrays it saved)."""
    spec["npz"] = str(tmp_path / f"{step}.npz")
    (tmp_path / "spec.json").write_text(json.dumps(spec))
    res = subprocess.run([sys.executable, STEPS, step, str(tmp_path / "spec.json")], capture_output=True, text=True)
    if res.returncode:
        raise AssertionError(f"Blender step {step} failed:\n{res.stdout[-2000:]}\n{res.stderr[-3000:]}")
    arrays = dict(np.load(spec["npz"])) if os.path.exists(spec["npz"]) else {}
    return step_json(res.stdout, f"BLENDSYNTH_{step.upper()}"), arrays


def _library(tmp_path, names) -> str:
    folder = tmp_path / "library"
    folder.mkdir()
    for name in names:
        shutil.copy(os.path.join(SAMPLES, f"{name}.usdc"), folder)
    return str(folder)


def _keys(arrays: dict, prefix: str) -> dict:
    return {k.split(":", 1)[1]: v for k, v in arrays.items() if k.startswith(f"{prefix}:")}


@pytest.mark.slow
@needs_bpy
def test_live_takes_a_settled_option_and_a_new_training_file_holds_its_answer_for_a_result_in_edit_mode_and_follows_a_moved_result(
    tmp_path,
):
    """``wait`` returns once a changed option has settled and its exact answer is in (not before);
    a character saved into the training folder restarts the session (its legend grows); the
    result moved by the artist stays there and gets the answer in its own space, as Synthesize
    does; the result in Edit Mode makes ``wait`` and live off say so in one line, live stays on,
    and the answer goes in once it leaves Edit Mode; live off right after a change of an option
    does not call the result exact."""
    library = _library(tmp_path, ("Ada", "Bram", "Cleo", "Dov"))
    seen, arrays = _run(
        tmp_path, "panel", sculpt=os.path.join(SAMPLES, "sculpt.usdc"), training_dir=library, extra=os.path.join(SAMPLES, "Esme.usdc")
    )
    assert seen["first"] and seen["option_waited"] and seen["restarts_after_option"] == 1
    assert seen["file_waited"] and seen["restarts_after_file"] == 2
    assert seen["legend_after_file"] == ["Ada", "Bram", "Cleo", "Dov", "Esme"]
    assert seen["moved_waited"] and seen["moved_location"] == [30.0, 0.0, 0.0] and seen["synth_location"] == [30.0, 0.0, 0.0]
    held = "live: the result 'Face_blendsynth' is in Edit Mode, where live cannot set its points"
    assert seen["edit_wait"] == f"{held}; its newest answer goes in when it leaves Edit Mode (Tab)"
    assert seen["edit_off"] == f"{held}; leave Edit Mode (Tab) and turn live off again"
    assert seen["edit_panel"].startswith("Live: the result 'Face_blendsynth' is in Edit Mode")
    assert seen["edit_still_on"] and seen["edit_untouched"] and seen["after_edit_waited"] and seen["after_edit_moved"] > 0
    assert seen["exact_after_change"] is False
    live, synth = _keys(arrays, "live"), _keys(arrays, "synth")
    diagonal = float(np.linalg.norm(np.ptp(synth["Basis"], axis=0)))
    assert sorted(live) == sorted(synth)
    for name in synth:
        assert np.abs(live[name] - synth[name]).max() < 1e-6 * diagonal, name
    moved = _keys(arrays, "moved")
    assert np.abs(moved["Basis"] - synth["Basis"]).max() < 0.1 * diagonal  # in the result's space, not 30 units off


@pytest.mark.slow
@needs_bpy
def test_live_hears_an_edit_of_a_mesh_beside_the_sculpt_as_blender_imports_a_character_of_several_meshes(tmp_path):
    """Blender imports a multi-mesh sculpt as objects side by side; the sculpt chosen is its head.
    Editing an eye (beside it, not under it) reaches live through its depsgraph handler, and the
    result's eye follows. The result's meshes, live's and Synthesize's (made anew and in place),
    are named after the result, apart from the sculpt's."""
    params = procedural.random_params(5, seed=3)
    training, sculpt = export_avatars(str(tmp_path), params[:4], params[4])
    folder = tmp_path / "library"
    folder.mkdir()
    for path in training:
        shutil.copy(path, folder)
    seen, _ = _run(tmp_path, "beside", sculpt=sculpt, training_dir=str(folder), sculpt_object="Head", part="EyeL")
    assert seen["first"] and seen["part_is_beside"]
    assert seen["dirty_after_part_edit"] and seen["edited"]
    assert seen["moved"]["Head_blendsynth_EyeL"] > 1e-4
    parts = ["Head_blendsynth", *(f"Head_blendsynth_{p}" for p in ("EyeL", "EyeR", "Head", "Teeth"))]
    assert seen["live_names"] == parts  # named after the result, never as the sculpt's meshes (Head.001)
    assert seen["synth_names"] == seen["again_names"] == [n.replace("Head_blendsynth", "Head_blendsynth.001") for n in parts]
    assert seen["again_same"] and not any(n.endswith(".002") for n in seen["all_names"])


@pytest.mark.slow
@needs_bpy
def test_an_inbetween_key_synthesize_removes_takes_its_driver_with_it(tmp_path):
    """Synthesize of fewer expressions in place removes jawOpen's inbetween key and its driver
    (left, it is invalid and Blender warns at every evaluation); all of them again drive it again."""
    library = _library(tmp_path, ("Ada", "Bram", "Cleo", "Dov", "Esme"))
    seen, _ = _run(tmp_path, "keys", sculpt=os.path.join(SAMPLES, "sculpt.usdc"), training_dir=library)
    path = 'key_blocks["jawOpen/half"].value'
    assert seen["drivers_before"] == [[path, True]]
    assert seen["keys_after"] == ["Basis", "mouthSmile_L"] and seen["drivers_after"] == []
    assert seen["drivers_again"] == [[path, True]]


@pytest.mark.slow
@needs_bpy
def test_the_result_has_no_unreadable_weights_attribute_and_its_packed_skin_unpacks_beside_the_saved_file(tmp_path):
    """Blender cannot hold ``blendsynth:weights`` (K values a point): the result has one weight
    attribute per character instead, after a Synthesize in place too. Its packed images name
    ``//textures/``, not the job's deleted folder, so Unpack writes them beside the .blend file."""
    blend = tmp_path / "scene" / "hero.blend"
    blend.parent.mkdir()
    seen, _ = _run(
        tmp_path, "scene", sculpt=os.path.join(SAMPLES, "sculpt.usdc"), training_dir=os.path.join(SAMPLES, "textured"), blend=str(blend)
    )
    characters = ("Ada", "Bram", "Cleo", "Dov", "Esme")
    want = sorted(["blendsynth:label", "blendsynth:residual", *(f"blendsynth:weight:{n}" for n in characters)])
    maps = ["Face_diffuse.png", "Face_normal.png", "Face_roughness.png"]
    for run in seen["runs"]:
        assert run["attributes"] == want
        assert run["images"] == [[m, f"//textures/{m}", True] for m in maps]
    assert seen["unpacked"] == [[m, f"//textures/{m}", False] for m in maps]
    assert sorted(os.listdir(blend.parent / "textures")) == maps
