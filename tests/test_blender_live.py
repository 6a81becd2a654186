"""Live mode and the artist's modes in Blender (issue 40's review findings 4, 5 and the live part
of 10), headless through the bpy wheel: live driven through its own depsgraph handler and timer
function, an edit during a running solve, the ticks by wall clock and CPU; Synthesize and live
with the sculpt or the result in Edit Mode and from Sculpt Mode; the panel's changes, a deleted
result and a second scene while live is on. The Blender side is tests/bpy_live_steps.py."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys

import numpy as np
import pytest

from blender_helpers import needs_bpy, step_json
from usd_helpers import SAMPLES

STEPS = os.path.join(os.path.dirname(os.path.abspath(__file__)), "bpy_live_steps.py")
CHARACTERS = ("Ada", "Bram", "Cleo", "Dov", "Esme")
#: the main thread's longest tick, CPU and wall clock (s): the target of issue 40
TICK_TARGET = 0.05
#: the wall clock bound asserted: on the shared 2-core machine other processes' turns land in a
#: tick's wall time too (the figure is printed; bench/blender_live.py measures it unloaded)
TICK_WALL_BOUND = 0.25


def _live_step(tmp_path, step: str) -> tuple[dict, dict]:
    """bpy_live_steps.py ``step`` on the sample sculpt with the sample library (and the library
    less Esme): (its JSON, the arrays it saved)."""
    library, fewer = tmp_path / "library", tmp_path / "fewer"
    library.mkdir()
    fewer.mkdir()
    for name in CHARACTERS:
        shutil.copy(os.path.join(SAMPLES, f"{name}.usdc"), library)
        if name != "Esme":
            shutil.copy(os.path.join(SAMPLES, f"{name}.usdc"), fewer)
    spec = {
        "sculpt": os.path.join(SAMPLES, "sculpt.usdc"),
        "training_dir": str(library),
        "fewer_dir": str(fewer),
        "npz": str(tmp_path / f"{step}.npz"),
    }
    (tmp_path / "spec.json").write_text(json.dumps(spec))
    res = subprocess.run([sys.executable, STEPS, step, str(tmp_path / "spec.json")], capture_output=True, text=True)
    if res.returncode:
        raise AssertionError(f"Blender step {step} failed:\n{res.stdout[-2000:]}\n{res.stderr[-3000:]}")
    return step_json(res.stdout, f"BLENDSYNTH_{step.upper()}"), dict(np.load(spec["npz"]))


def _keys(arrays: dict, prefix: str) -> dict:
    return {k.split(":", 1)[1]: v for k, v in arrays.items() if k.startswith(f"{prefix}:")}


def _diagonal(points: np.ndarray) -> float:
    return float(np.linalg.norm(np.ptp(points, axis=0)))


@pytest.mark.slow
@needs_bpy
def test_live_hears_edits_through_its_depsgraph_handler_and_a_newer_edit_cancels_a_running_solve_within_short_ticks(tmp_path):
    """Nothing sets ``dirty`` by hand: the timer's own function steps live, and an edit of the
    sculpt reaches it through the depsgraph handler when Blender evaluates (another object moving
    does not). An edit made while the worker solves the previous one cancels that work (no answer
    of the older edit goes in after the newer one reached the worker) and the result is
    Synthesize's of the newest points; every tick under 50 ms of the main thread's CPU."""
    seen, arrays = _live_step(tmp_path, "handler")
    assert seen["first"] and seen["clean_after_first"] and not seen["dirty_after_other"]
    assert not seen["dirty_before_update"] and seen["dirty_after_edit"] and seen["edited"]
    assert seen["older_was_running"] and seen["done"]
    older, newer = seen["older"], seen["newer"]
    assert newer == older + 1
    applied = [(g, exact) for g, exact, _ in seen["applied"]]
    assert applied[-1] == (newer, True)
    assert (older, True) not in applied  # the older edit's exact solve was dropped
    after = applied[applied.index(next(a for a in applied if a[0] == newer)) :]
    assert all(g == newer for g, _ in after)
    live, synth = _keys(arrays, "live"), _keys(arrays, "synth")
    diagonal = _diagonal(synth["Basis"])
    assert sorted(live) == sorted(synth)
    for name in synth:
        assert np.abs(live[name] - synth[name]).max() < 1e-6 * diagonal, name
    wall, cpu = max(seen["ticks"]), max(seen["tick_cpu"])
    print(f"live ticks: {len(seen['ticks'])}, longest {1e3 * wall:.1f} ms wall, {1e3 * cpu:.1f} ms CPU")
    assert cpu < TICK_TARGET and wall < TICK_WALL_BOUND, (wall, cpu)


@pytest.mark.slow
@needs_bpy
def test_synthesize_and_live_take_edit_mode_edits_update_a_result_in_edit_mode_and_leave_the_artists_mode_and_selection(tmp_path):
    """The sculpt edited in Edit Mode: Synthesize takes the edit and the sculpt stays in Edit
    Mode, active and selected. The result in Edit Mode: Synthesize updates it (the new points stay
    once it leaves Edit Mode), it is back in Edit Mode after, nothing is left behind; live refuses
    it in one line saying what to do. From Sculpt Mode: the mode, the active object and the
    selection are as they were. Live with the sculpt in Edit Mode follows an Edit Mode edit to
    Synthesize's answer for it. Bringing a result in that fails after the import leaves none of
    what the import made behind."""
    seen, arrays = _live_step(tmp_path, "modes")
    for case in ("sculpt_edit", "result_edit", "sculpt_mode"):
        assert seen[f"{case}_error"] is None, seen[f"{case}_error"]
        before, after = seen[f"{case}_view"]
        assert after == before, case
    assert seen["sculpt_edit_view"][0]["modes"]["Face"] == "EDIT" and seen["result_edit_view"][0]["modes"]["Face_blendsynth"] == "EDIT"
    assert seen["sculpt_mode_view"][0]["mode"] == "SCULPT"
    assert seen["objects_same"] and seen["objects_same_after_live"] and seen["objects_same_after_sculpt_mode"]
    line = (
        "live: the result 'Face_blendsynth' is in Edit Mode, where live cannot set its points; leave Edit Mode (Tab) and turn live on again"
    )
    assert seen["live_result_edit"] == f"Error: {line}" and not seen["live_after_refusal"]
    assert seen["failed_bring_in"] == "Error: blendsynth failed: RuntimeError: made to fail" and seen["objects_same_after_failure"]
    edit, result_edit, live, synth = (_keys(arrays, p) for p in ("edit", "result_edit", "live_edit", "synth"))
    first = _keys(arrays, "first")
    diagonal = _diagonal(synth["Basis"])
    assert np.abs(edit["Basis"] - first["Basis"]).max() > 1e-3 * diagonal  # the Edit Mode edit was taken
    assert np.abs(result_edit["Basis"] - edit["Basis"]).max() > 1e-4 * diagonal  # ... and the result in Edit Mode updated
    assert seen["live_first"] and seen["live_edit_mode_dirty"] and seen["live_edit_mode_followed"]
    assert seen["sculpt_still_in_edit_mode"] == "EDIT"
    assert sorted(live) == sorted(synth)
    for name in synth:
        assert np.abs(live[name] - synth[name]).max() < 1e-6 * diagonal, name


@pytest.mark.slow
@needs_bpy
def test_live_takes_the_panels_changes_remakes_a_deleted_result_updates_the_composition_and_keeps_each_scenes_settings(tmp_path):
    """While live is on: a change of the expressions option and of the training folder is taken
    at the next solve (the session restarts: the keys and the legend follow), a change undone
    within the settling time restarts nothing; the result deleted while an answer goes in (by
    the viewport's Delete, or removed from the file) is made again, with no error; each answer updates the composition's
    attributes (weights per character, labels, residual) to Synthesize's; a second scene's live
    reads that scene's sculpt and settings and puts its result in that scene, while
    ``bpy.context`` is the first scene's."""
    seen, arrays = _live_step(tmp_path, "changes")
    assert seen["first"] and seen["options_taken"] and seen["library_taken"] and seen["restarts"] == 2
    assert seen["keys_after_option"] == ["Basis", "jawOpen", "jawOpen/half", "mouthSmile_L"]
    assert seen["legend_after_library"] == ["Ada", "Bram", "Cleo", "Dov"]
    assert seen["weights_after_library"] == [f"blendsynth:weight:{n}" for n in ("Ada", "Bram", "Cleo", "Dov")]
    print("the tick that restarted live's session: {:.1f} ms wall, {:.1f} ms CPU".format(*(1e3 * t for t in seen["restart_tick"])))
    assert seen["restarts_after_flicker"] == 0  # a change undone within SETTLE_SECONDS restarts nothing
    for how in ("ui_delete", "data_delete"):
        assert seen[how] == {"was_applying": True, "done": True, "error": None, "remade": True}, how
    assert seen["attributes_moved"] > 0
    live, synth = _keys(arrays, "live"), _keys(arrays, "synth")
    diagonal = _diagonal(synth["Basis"])
    assert sorted(live) == sorted(synth)
    for name in synth:
        assert np.abs(live[name] - synth[name]).max() < 1e-6 * diagonal, name
    live_attr, synth_attr = _keys(arrays, "live_attr"), _keys(arrays, "synth_attr")
    assert "blendsynth:weights" not in synth_attr  # Blender cannot hold K values a point: one attribute per character
    assert sorted(live_attr) == sorted(synth_attr) and "blendsynth:residual" in synth_attr
    assert np.array_equal(live_attr["blendsynth:label"], synth_attr["blendsynth:label"])
    for name in synth_attr:
        assert np.abs(live_attr[name] - synth_attr[name]).max() < 1e-5, name
    assert seen["context_scene"] == "Scene" and seen["b_result"] == "Twin_blendsynth" and seen["b_result_scenes"] == ["B"]
    assert seen["b_keys"] == ["Basis", "mouthSmile_L"] and seen["b_legend"] == list(CHARACTERS)
    assert seen["a_result_scenes"] == ["Scene"] and seen["a_legend"] == ["Ada", "Bram", "Cleo", "Dov"]
