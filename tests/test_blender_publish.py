"""Publish in Blender (issue 40, finding 6; decision 023): on a worker thread with the job's cancel token,
the sculpt stage and training files it writes beside the asset all or nothing with the asset, a path
relative to an unsaved .blend refused; byte for byte the command line's in collection mode too. And the
job's cancel token itself (``job.Cancel``), without Blender."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys

import pytest

import procedural
from blender_helpers import HERE, avatar_files, needs_bpy, published_as_the_command_line, step_json
from blendsynth.job import Cancel, Cancelled, SynthRequest, synth_stages
from blendsynth.outputs import WrittenInPlace
from usd_helpers import SAMPLES

CHARACTERS = ("Ada", "Bram", "Cleo", "Dov", "Esme")
STEPS = os.path.join(HERE, "bpy_publish_steps.py")


def _tree(folder) -> dict | None:
    """{path under ``folder``: its bytes (a folder: None)}, hidden files too; None when there is no folder."""
    if not os.path.lexists(folder):
        return None
    out: dict = {}
    for root, dirs, files in os.walk(folder):
        out.update({os.path.relpath(os.path.join(root, d), folder): None for d in dirs})
        for f in files:
            with open(os.path.join(root, f), "rb") as fh:
                out[os.path.relpath(os.path.join(root, f), folder)] = fh.read()
    return out


def _sample_request(output) -> SynthRequest:
    return SynthRequest(
        target=os.path.join(SAMPLES, "sculpt.usdc"), training=[os.path.join(SAMPLES, f"{n}.usdc") for n in CHARACTERS], output=str(output)
    )


def test_written_in_place_restores_the_files_and_folders_it_set_aside_and_removes_the_folders_it_made(tmp_path):
    (tmp_path / "pub").mkdir()
    (tmp_path / "pub" / "Hero.sculpt.usdc").write_bytes(b"old sculpt")
    (tmp_path / "pub" / "Hero.training").mkdir()
    (tmp_path / "pub" / "Hero.training" / "Ada.usdc").write_bytes(b"old Ada")
    before = _tree(tmp_path)
    placed = WrittenInPlace([str(tmp_path / "pub" / "Hero.sculpt.usdc"), str(tmp_path / "pub" / "Hero.training")])
    assert sorted(os.listdir(tmp_path / "pub"))[0].startswith(".Hero.")  # set aside beside, hidden
    (tmp_path / "pub" / "Hero.sculpt.usdc").write_bytes(b"new sculpt")
    (tmp_path / "pub" / "Hero.training").mkdir()
    (tmp_path / "pub" / "Hero.training" / "Bram.usdc").write_bytes(b"new Bram")
    placed.restore()
    assert _tree(tmp_path) == before

    fresh = WrittenInPlace([str(tmp_path / "new" / "deeper" / "Hero.sculpt.usdc")])
    (tmp_path / "new" / "deeper" / "Hero.sculpt.usdc").write_bytes(b"new")
    fresh.restore()
    assert _tree(tmp_path) == before  # the folders it made are gone too


def test_written_in_place_commit_keeps_the_new_files_and_drops_what_they_replaced(tmp_path):
    (tmp_path / "Hero.training").mkdir()
    (tmp_path / "Hero.training" / "Ada.usdc").write_bytes(b"old Ada")
    placed = WrittenInPlace([str(tmp_path / "Hero.training"), str(tmp_path / "Hero.sculpt.usdc")])
    (tmp_path / "Hero.training").mkdir()
    (tmp_path / "Hero.training" / "Bram.usdc").write_bytes(b"new Bram")
    (tmp_path / "Hero.sculpt.usdc").write_bytes(b"new sculpt")
    placed.commit()
    assert _tree(tmp_path) == {"Hero.training": None, "Hero.training/Bram.usdc": b"new Bram", "Hero.sculpt.usdc": b"new sculpt"}


@pytest.mark.slow  # two whole jobs on the sample library
@pytest.mark.parametrize("at", ["read", "compose", "synthesize: shape 2", "write"])
def test_a_job_cancelled_at_any_step_raises_cancelled_and_leaves_the_previous_output_as_it_was(tmp_path, at):
    """The token is checked between the steps and at every progress call (the reader's, the
    composer's, each shape's), up to the commit: cancelled there, the job raises Cancelled, the
    output written before is byte for byte as it was and nothing else is in its folder."""
    out = tmp_path / "out" / "New.usdc"
    synth_stages(_sample_request(out))
    before = _tree(tmp_path / "out")
    token = Cancel()

    def progress(stage: str, fraction: float) -> None:
        if stage.startswith(at):
            token.cancel()

    with pytest.raises(Cancelled, match="^cancelled: nothing written$"):
        synth_stages(_sample_request(out), progress, token)
    assert token.cancelled
    assert _tree(tmp_path / "out") == before


def test_a_job_whose_token_was_cancelled_before_it_started_reads_nothing_and_writes_nothing(tmp_path):
    token = Cancel()
    token.cancel()
    req = _sample_request(tmp_path / "New.usdc")
    req.target = str(tmp_path / "no such sculpt.usdc")  # read first, it would fail: the token is looked at before
    with pytest.raises(Cancelled):
        synth_stages(req, cancel=token)
    assert os.listdir(tmp_path) == []


def _publish_step(step: str, spec: dict, tmp_path) -> dict:
    """Run ``bpy_publish_steps.py STEP`` in a fresh Blender (in a working directory of its own, ``cwd``); its JSON."""
    (tmp_path / "spec.json").write_text(json.dumps(spec))
    (tmp_path / "cwd").mkdir()
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([HERE, os.environ.get("PYTHONPATH", "")])}
    res = subprocess.run(
        [sys.executable, STEPS, step, str(tmp_path / "spec.json")], capture_output=True, text=True, env=env, cwd=tmp_path / "cwd"
    )
    if res.returncode:
        raise AssertionError(f"Blender step {step} failed:\n{res.stdout[-2000:]}\n{res.stderr[-3000:]}")
    return step_json(res.stdout, f"BLENDSYNTH_PUBLISH_{step.upper()}")


def _failures_left_each_folder_as_it_was(seen: dict) -> None:
    assert seen["failed"] == "Error: blendsynth failed: OSError: [Errno 28] No space left on device (injected)"
    assert seen["failed_same"], "a failure after the sculpt was written changed the publish folder"
    assert seen["cancelled"] == seen["cancelled_at_once"] == "Cancelled: cancelled: nothing written"
    assert seen["cancelled_same"] and seen["cancelled_at_once_same"], "a cancelled publish changed the publish folder"
    assert seen["fresh_failed"].startswith("Error: blendsynth failed: OSError") and seen["fresh_left"] is None
    second = (
        f"Error: {seen['fresh_out'][: -len('.usdc')]}.usda is being published already; wait for it to finish, or press Esc to cancel it"
    )
    assert seen["while_publishing"] == {"sculpt_written": True, "second": second, "left": False}


@pytest.mark.slow
@needs_bpy
def test_publish_from_a_collection_writes_what_the_command_line_writes_and_a_failed_or_cancelled_one_leaves_the_folder_as_it_was(
    tmp_path,
):
    """Collection mode: Publish writes NAME.usdc, NAME.sculpt.usdc, NAME.recipe.usda and the characters
    in NAME.training/, from a script and on the worker thread the panel uses, byte for byte what the
    command line writes of them; the scene unchanged (so Publish is no undo step). A publish over it
    that fails or is cancelled after its sculpt and characters were written leaves every file as it was."""
    params = procedural.random_params(5, seed=3)
    characters, sculpt = avatar_files(str(tmp_path), params[:4], params[4])
    spec = {
        "characters": characters,
        "sculpt": sculpt,
        "out": str(tmp_path / "pub" / "Hero.usdc"),
        "worker_out": str(tmp_path / "worker" / "Hero.usdc"),
        "fresh_out": str(tmp_path / "fresh" / "Hero.usdc"),
    }
    seen = _publish_step("collection", spec, tmp_path)
    seen["fresh_out"] = spec["fresh_out"]
    assert seen["script"] is None and seen["worker"]["error"] is None and seen["scene_unchanged"]
    _failures_left_each_folder_as_it_was(seen)
    for name in ("pub", "worker"):
        folder = tmp_path / name
        assert sorted(os.listdir(folder)) == ["Hero.recipe.usda", "Hero.sculpt.usdc", "Hero.training", "Hero.usdc"], name
        assert len(os.listdir(folder / "Hero.training")) == 4
    w = seen["worker"]
    published_as_the_command_line(tmp_path / "worker", w["target"], w["training"], w["convert_units"])


@pytest.mark.slow
@needs_bpy
def test_publish_from_a_folder_on_the_worker_thread_writes_what_the_command_line_writes_and_refuses_a_path_relative_to_an_unsaved_file(
    tmp_path,
):
    """Folder mode on the panel's worker thread: the command line's bytes, the scene unchanged; a failure or a cancel leaves
    the folder as it was; `//Hero.usdc` in an unsaved file (and a bare relative path) is one line and
    nothing lands in the process's working directory. The panel's path (the modal operator, driven as
    Blender's event loop drives it) shows the step and Esc cancels, Publish and Synthesize alike."""
    spec = {
        "sculpt": os.path.join(SAMPLES, "sculpt.usdc"),
        "out": str(tmp_path / "pub" / "Hero.usdc"),
        "worker_out": str(tmp_path / "worker" / "Hero.usdc"),
        "fresh_out": str(tmp_path / "fresh" / "Hero.usdc"),
        "panel_out": str(tmp_path / "panel" / "Hero.usdc"),
    }
    library = tmp_path / "library"
    library.mkdir()
    for name in CHARACTERS:
        shutil.copy(os.path.join(SAMPLES, f"{name}.usdc"), library)
    spec["training_dir"] = str(library)  # (a folder of its own: the sample folder holds sculpts too)
    seen = _publish_step("folder", spec, tmp_path)
    seen["fresh_out"] = spec["fresh_out"]
    assert seen["script"] is None and seen["worker"]["error"] is None and seen["scene_unchanged"]
    _failures_left_each_folder_as_it_was(seen)
    assert seen["unsaved_relative"] == (
        "Error: //Hero.usdc: relative to the .blend file, which is not saved yet; save the file or give an absolute path"
    )
    assert (
        seen["plain_relative"] == "Error: Hero.usdc: a relative path; give an absolute path, or one relative to the saved .blend file (//)"
    )
    assert os.listdir(tmp_path / "cwd") == []
    # the panel's path (the modal operator Synthesize and Publish share, driven as Blender's event loop
    # drives it): progress in the status bar, Esc cancels with nothing written and nothing brought in
    panel = seen["panel"]
    assert panel["returned"] == ["RUNNING_MODAL", "FINISHED"] and panel["progress"] == [1, 1, True]
    assert panel["reports"] == [
        ["WARNING", "inbetween 'jawOpen/half': synthesized from 4 of 5 characters; missing from Dov"],  # the job's, as from a script
        ["INFO", f"published {spec['panel_out']} (5 expressions) with Hero.sculpt.usdc and Hero.recipe.usda beside it"],
    ]
    assert panel["status"] == [True, None]
    cancelled = [["WARNING", "cancelled: nothing written"]]
    for esc in (seen["panel_esc"], seen["panel_synthesize_esc"]):
        assert esc["returned"] == ["RUNNING_MODAL", "CANCELLED"] and esc["reports"] == cancelled and esc["status"][1] is None
    assert seen["panel_esc_same"] and not seen["panel_result"]
    assert sorted(os.listdir(tmp_path / "panel")) == ["Hero.recipe.usda", "Hero.sculpt.usdc", "Hero.usdc"]
    assert sorted(os.listdir(tmp_path / "worker")) == ["Hero.recipe.usda", "Hero.sculpt.usdc", "Hero.usdc"]
    w = seen["worker"]
    published_as_the_command_line(tmp_path / "worker", w["target"], w["training"], w["convert_units"])
