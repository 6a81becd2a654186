"""What the hostile and newcomer reviews of the Blender add-on found it overwrote or misread
(issue 40; notes/review-hostile.md 1-3, 9-11, 14; notes/review-newcomer.md 4, 5, 7, 8, 24): Publish
never replaces a file it did not write (the sculpt's own file, the artist's notes), Synthesize never
moves a sculpt that shares its mesh with the result nor overwrites a library head, a training folder
skips the assets blendsynth published and names a broken reference, and the inputs it cannot read
are one line each (an empty sculpt, a point at 1e30, an empty --output)."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys

import pytest

from blender_helpers import HERE, needs_bpy, step_json
from usd_helpers import SAMPLES, run_cli

CHARACTERS = ("Ada", "Bram", "Cleo", "Dov", "Esme")
STEPS = os.path.join(HERE, "bpy_safe_steps.py")


def _library(tmp_path):
    library = tmp_path / "library"
    library.mkdir()
    for name in CHARACTERS:
        shutil.copy(os.path.join(SAMPLES, f"{name}.usdc"), library)
    return library


def _safe_step(step: str, spec: dict, tmp_path) -> dict:
    """Run ``bpy_safe_steps.py STEP`` in a fresh Blender (its own working directory); its JSON."""
    (tmp_path / "spec.json").write_text(json.dumps(spec))
    (tmp_path / "cwd").mkdir(exist_ok=True)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([HERE, os.environ.get("PYTHONPATH", "")])}
    res = subprocess.run(
        [sys.executable, STEPS, step, str(tmp_path / "spec.json")], capture_output=True, text=True, env=env, cwd=tmp_path / "cwd"
    )
    if res.returncode:
        raise AssertionError(f"Blender step {step} failed:\n{res.stdout[-2000:]}\n{res.stderr[-3000:]}")
    seen = step_json(res.stdout, f"BLENDSYNTH_SAFE_{step.upper()}")
    seen["stdout"] = res.stdout
    return seen


def test_a_character_whose_reference_is_broken_is_refused_naming_the_reference_not_as_a_file_without_a_mesh(tmp_path):
    from blendsynth.errors import InputError
    from blendsynth.stage.library import folder_characters

    shutil.copy(os.path.join(SAMPLES, "skinned", "Ada.usdc"), tmp_path)  # it references ../Ada.usdc
    with pytest.raises(InputError) as err:
        folder_characters(str(tmp_path))
    line = str(err.value)
    assert line.startswith(f"{tmp_path / 'Ada.usdc'}: not a training character, its composition is broken (Could not open asset @")
    assert line.endswith(f"); fix the file or move it out of the training folder {tmp_path}") and "\n" not in line


def test_the_sample_folder_is_a_training_folder_of_its_five_characters_its_sculpts_skipped_by_their_mark():
    from blendsynth.stage.library import folder_characters

    assert [os.path.basename(c.path) for c in folder_characters(SAMPLES)] == [f"{n}.usdc" for n in CHARACTERS]


@pytest.mark.slow  # the real command in a subprocess
def test_blender_extension_with_an_empty_output_is_bad_usage_naming_it_and_writes_nothing(tmp_path):
    res = run_cli("blender-extension", "--output", "", cwd=tmp_path)
    assert res.returncode == 2 and os.listdir(tmp_path) == []
    assert res.stderr.splitlines()[0] == (
        "blendsynth blender-extension: error: argument --output: an empty path; name the folder the zip is written into"
    )  # (then the house's pointer to --help, as for every usage error)


def test_the_temporary_zip_a_killed_build_left_is_removed_and_a_running_builds_is_kept(tmp_path):
    from blendsynth.hosts.blender.extension import _writable_zip

    gone = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True).stdout.strip()
    (tmp_path / f"blendsynth-1-x.zip.tmp{gone}").write_bytes(b"half a zip")
    (tmp_path / f"blendsynth-1-x.zip.tmp{os.getppid()}").write_bytes(b"a running build's")
    (tmp_path / "blendsynth-1-x.zip.tmp.notes").write_bytes(b"mine")
    path, tmp = _writable_zip(str(tmp_path), "blendsynth-1-x.zip")
    assert sorted(os.listdir(tmp_path)) == sorted(
        [f"blendsynth-1-x.zip.tmp{os.getppid()}", "blendsynth-1-x.zip.tmp.notes", os.path.basename(tmp)]
    )


@pytest.mark.slow
@needs_bpy
def test_publish_refuses_to_replace_a_file_it_did_not_write_and_keeps_every_byte_of_the_folder(tmp_path):
    """The sculpt's own file as the asset, a sculpt file of the artist's where the asset's sculpt would
    go (or a copy of a sculpt), an empty path: one line each and the folder byte for byte as it was.
    Publishing over its own asset again works, and leaves a folder of the artist's named like a
    collection's characters alone in folder mode; a collection's publish refuses a NAME.training/
    holding the artist's notes, and replaces its own characters. An asset published into a training
    folder is skipped as blendsynth's own, never trained on; `//lib` in an unsaved file says to save it."""
    out = tmp_path / "out"
    out.mkdir()
    spec = {"sculpt": os.path.join(SAMPLES, "sculpt.usdc"), "training_dir": str(_library(tmp_path)), "out": str(out)}
    seen = _safe_step("publish", spec, tmp_path)
    replace_it = "and publishing would replace it; publish under another name, or move the file away"
    why = f"(the sculpt's own file, or yours?), {replace_it}"
    assert seen["refused"] == {
        "mysculpt.usdc": f"Error: {out / 'mysculpt.usdc'} is there and is not an asset blendsynth published {why}",
        "Hero.usdc": f"Error: {out / 'Hero.sculpt.usdc'} is there and is not a sculpt blendsynth published with Hero.usdc, {replace_it}",
        "A.usdc": f"Error: {out / 'A.sculpt.usdc'} is there and is not a sculpt blendsynth published with A.usdc, {replace_it}",
    }
    assert seen["empty"] == "Error: no file to publish to: give the path of the USD asset to write (Hero.usdc, say)"
    assert seen["refused_same"]
    assert seen["own"] == [None, None] and seen["own_training_kept"]
    assert seen["characters_beside_an_asset"] == [f"{n}.usdc" for n in CHARACTERS]
    assert seen["collection_refused"] == (
        f"Error: {out / 'Col.training'} is there and is not the characters' folder blendsynth published with Col.usdc, {replace_it}"
    )
    assert seen["notes_refused"] == (
        f"Error: {out / 'Fresh.training'} holds 'my_notes.txt', which Publish did not write, and publishing replaces that folder; "
        "move your files out of it, or publish under another name"
    )
    assert seen["collection_refused_same"] and seen["notes_kept"]
    assert seen["own_usdc_refused"] == (
        f"Error: {out / 'Fresh.training'} holds 'my_best.usdc', which Publish did not write, and publishing replaces that folder; "
        "move your files out of it, or publish under another name"
    )
    assert seen["own_usdc_kept"]  # a .usdc of the artist's beside the characters Publish wrote (the re-check's N2)
    assert seen["collection_again"] == [None, None] and [f[-5:] for f in seen["fresh_training"]] == [".usdc"] * 3
    assert seen["relative_library"] == (
        "Error: training folder '//lib' is relative to the .blend file, which is not saved yet; save the file or give an absolute path"
    )
    assert os.listdir(tmp_path / "cwd") == []


@pytest.mark.slow
@needs_bpy
def test_synthesize_refuses_a_result_sharing_its_mesh_or_a_library_head_and_an_empty_sculpt_or_a_character_without_keys(tmp_path):
    """A linked duplicate (Alt+D) of the result as the sculpt, or of the sculpt as the result: refused,
    the sculpt's points unmoved and no shape keys on it; a training character imported from the
    library as the result: refused, its keys as they were; the result Synthesize made still updates
    in place. An empty mesh as the sculpt and a collection character without shape keys: one line each."""
    seen = _safe_step("result", {"sculpt": os.path.join(SAMPLES, "sculpt.usdc"), "training_dir": str(_library(tmp_path))}, tmp_path)
    assert seen["first"] is None and seen["again_into_its_result"] is None
    assert "USD import of '" in seen["stdout"]  # the step's own imports of the library say so, as File > Import does
    assert "blendsynth-" not in seen["stdout"]  # Synthesize's import of its temporary result file says nothing
    make_single = "whose points Synthesize would move too; make the result single-user (Object > Relations > Make Single User) or clear the Result field"
    assert seen["sculpt_shares_result"] == (
        f"Error: the result 'Face_blendsynth' shares its mesh 'Face.001' with the sculpt 'MySculpt2' (a linked duplicate), {make_single}"
    )
    assert seen["result_shares_sculpt"] == (
        f"Error: the result 'FaceDup' shares its mesh 'Face' with the sculpt 'Face' (a linked duplicate), {make_single}"
    )
    assert seen["sculpt_kept"] and seen["face_kept"]
    assert seen["result_is_a_library_head"].startswith("Error: the result '") and seen["result_is_a_library_head"].endswith(
        "has shape keys blendsynth did not write (a training character?), which Synthesize would overwrite; "
        "clear the Result field or choose blendsynth's result"
    )
    assert seen["head_kept"]
    assert seen["empty_sculpt"] == "Error: the sculpt 'EmptyMesh' has no points; choose a mesh object of the training characters' topology"
    assert seen["far_sculpt"] == (
        "Error: the sculpt 'Far' (its mesh 'Face'): point 5 is beyond +-1e+12 from the origin (1 such points); a stray point? fix the asset"
    )
    assert seen["character_without_keys"] == (
        "Error: collection 'Lib': its character 'Cleo' has no shape keys, so no expressions to learn from; "
        "give its meshes shape keys, or move it out of the collection"
    )


@pytest.mark.slow
@needs_bpy
def test_a_collection_characters_keys_are_read_as_blender_shows_them_without_muted_keys_or_blendsynths_inbetweens(tmp_path):
    """A key relative to another key is its difference from that key over the basis, a key with a
    vertex group is weighted by it; a muted key and an inbetween key (``jawOpen/half``) are left out, in one warning."""
    seen = _safe_step("keys", {}, tmp_path)
    assert seen["shapes"] == {"jawOpen": [1.0] * 4, "smile": [2.0] * 4, "browRaise": [1.0, 0.0, 0.0, 1.0]}
    assert seen["warnings"] == [
        "the training character's mesh 'Quad' leaves out its shape keys sneer, jawOpen/half: muted, or inbetweens of another key "
        "(EXPR/NAME), which are no expression of their own"
    ]


@pytest.mark.slow
@needs_bpy
def test_live_never_writes_into_a_result_field_changed_to_the_sculpt_a_linked_duplicate_of_it_or_a_training_head(tmp_path):
    """The re-check's N1: with live on, the Result field set to the sculpt, to an Alt+D duplicate of it
    or to an imported training head, then an edit of the sculpt: live stops in one line (Synthesize's
    refusal) and the object keeps its points and keys."""
    seen = _safe_step("live_result", {"sculpt": os.path.join(SAMPLES, "sculpt.usdc"), "training_dir": str(_library(tmp_path))}, tmp_path)
    for case in ("sculpt", "linked", "head"):
        got = seen[case]
        assert got["line"] and "\n" not in got["line"] and "the result" in got["line"], (case, got)
        assert got["moved"] == 0.0 and got["keys"] and not got["live_on"], (case, got)
