"""The panel's training folder (issue 40 review, findings 1-3): a folder of avatars Blender exported
(four meshes each, each its own SkelRoot and Skeleton, Z up, metres) and a sculpt Blender imported
(its four meshes side by side); the files blendsynth writes beside a job, skipped by their marks; a
file that is no character, and a folder that mixes units, refused in one line."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys

import numpy as np
import pytest
from pxr import Usd, UsdGeom

import procedural
from blender_helpers import HERE, export_avatars, mesh_shapes, needs_bpy, step_json
from conftest import grid_points, grid_topology
from usd_helpers import run_cli

STEPS = os.path.join(HERE, "bpy_folder_steps.py")


def _run_steps(step: str, arg: str) -> str:
    res = subprocess.run([sys.executable, STEPS, step, arg], capture_output=True, text=True, cwd=HERE)
    if res.returncode:
        raise AssertionError(f"Blender step {step} failed:\n{res.stdout[-2000:]}\n{res.stderr[-3000:]}")
    return res.stdout


def _with_root_turned_y_up(src: str, dest: str) -> None:
    """A copy of Blender's export ``src`` saved Y up: every object under /root turned -90 degrees
    about X (outermost), so the character is where it was once Y up is read as Blender reads it."""
    stage = Usd.Stage.Open(src)
    stage.GetRootLayer().Export(dest)
    stage = Usd.Stage.Open(dest)
    UsdGeom.SetStageUpAxis(stage, "Y")
    for prim in stage.GetPrimAtPath("/root").GetChildren():
        xf = UsdGeom.Xformable(prim)
        ops = xf.GetOrderedXformOps()
        turn = xf.AddRotateXOp(opSuffix="yUp")
        turn.Set(-90.0)
        xf.SetXformOpOrder([turn, *ops])
    stage.GetRootLayer().Save()


def _largest(keys: dict, want: dict) -> float:
    return max(float(np.abs(keys[k] - want[k]).max()) for k in want)


@pytest.fixture(scope="module")
def folder_run(tmp_path_factory):
    """Blender's exports of four avatars in a training folder ``lib`` (and in ``mixed_units``, one
    re-marked centimetres, and ``mixed_up``, one turned Y up), Blender's export of a sculpt, and
    bpy_folder_steps.folder run on them: (the folder, its spec, what the step saw)."""
    tmp_path = tmp_path_factory.mktemp("blender_folder")
    params = procedural.random_params(5, seed=3)
    training, sculpt = export_avatars(str(tmp_path), params[:4], params[4])
    lib, units, up = (tmp_path / d for d in ("lib", "mixed_units", "mixed_up"))
    for d in (lib, units, up, tmp_path / "job"):
        d.mkdir()
    for path in training:
        for d in (lib, units, up):
            shutil.copy(path, d)
    centimetres = Usd.Stage.Open(str(units / "avatar1.usdc"))
    UsdGeom.SetStageMetersPerUnit(centimetres, 0.01)
    centimetres.GetRootLayer().Save()
    _with_root_turned_y_up(training[1], str(up / "avatar1.usdc"))
    spec = {
        "sculpt": sculpt,
        "training_dir": str(lib),
        "mixed_units": str(units),
        "mixed_up": str(up),
        "job_folder": str(tmp_path / "job"),
        "npz": str(tmp_path / "result.npz"),
        "mixed_up_npz": str(tmp_path / "mixed_up.npz"),
        "publish": str(tmp_path / "pub" / "Hero.usdc"),
    }
    (tmp_path / "spec.json").write_text(json.dumps(spec))
    return tmp_path, spec, step_json(_run_steps("folder", str(tmp_path / "spec.json")), "BLENDSYNTH_FOLDER")


def _diagonal(keys: dict) -> float:
    everything = np.concatenate([keys[k] for k in keys if k.endswith(":Basis")])
    return float(np.linalg.norm(np.ptp(everything, axis=0)))


@pytest.mark.slow
@needs_bpy
def test_a_sculpt_blender_imported_synthesizes_from_a_folder_of_blender_exports_as_the_command_line_and_publishes_its_bytes(folder_run):
    """The artist imports Blender's export of the sculpt (four objects side by side, none holding
    them) and picks its Head; the training folder holds Blender's exports of four avatars. The job's
    sculpt has the characters' mesh paths (Head/Head, ...); Synthesize gives the result `blendsynth
    synth` gives of the job's stages (1e-6 of the diagonal), twice in place; Publish writes what
    `synth` writes of the published sculpt, byte for byte."""
    tmp_path, spec, seen = folder_run
    assert seen["imported"] == ["EyeL", "EyeR", "Head", "Teeth"]
    first, second = seen["runs"]
    assert first == second and first["result"] == "Head_blendsynth"
    job = seen["job"]
    assert [os.path.basename(t) for t in job["training"]] == [f"avatar{k}.usdc" for k in range(4)]
    target = Usd.Stage.Open(job["target"])
    assert sorted(str(p.GetPath()) for p in target.Traverse() if p.IsA(UsdGeom.Mesh)) == [
        f"/Sculpt/{m}/{m}" for m in ("EyeL", "EyeR", "Head", "Teeth")
    ]
    out = tmp_path / "cli" / "New.usdc"
    res = run_cli("synth", "--target", job["target"], "--training", *job["training"], "--output", str(out), "--convert-units", "--quiet")
    assert res.returncode == 0, res.stderr
    stage = Usd.Stage.Open(str(out))
    keys = dict(np.load(spec["npz"]))
    assert sorted({k.split(":")[0] for k in keys}) == ["EyeL", "EyeR", "Head", "Teeth"]
    diagonal = _diagonal(keys)
    cache = UsdGeom.XformCache()
    meshes = [p for p in stage.Traverse() if p.IsA(UsdGeom.Mesh)]
    assert len(meshes) == 4
    for prim in meshes:
        name = prim.GetName()
        neutral, offsets = mesh_shapes(stage, prim)
        m = np.asarray(cache.GetLocalToWorldTransform(prim))
        assert sorted(k.split(":")[1] for k in keys if k.startswith(f"{name}:")) == sorted(["Basis", *offsets]), name
        assert np.abs(keys[f"{name}:Basis"] - (neutral @ m[:3, :3] + m[3, :3])).max() < 1e-6 * diagonal, name
        for shape, off in offsets.items():
            assert np.abs(keys[f"{name}:{shape}"] - keys[f"{name}:Basis"] - off @ m[:3, :3]).max() < 1e-6 * diagonal, (name, shape)

    pub = tmp_path / "pub"
    assert seen["publish_error"] is None
    assert sorted(os.listdir(pub)) == ["Hero.recipe.usda", "Hero.sculpt.usdc", "Hero.usdc"]
    published = {f: (pub / f).read_bytes() for f in ("Hero.usdc", "Hero.recipe.usda")}
    for f in published:
        (pub / f).unlink()
    res = run_cli(
        "synth", "--target", str(pub / "Hero.sculpt.usdc"), "--training", *job["training"], "--output", str(pub / "Hero.usdc"),
        "--save-recipe", str(pub / "Hero.recipe.usda"), "--convert-units", "--quiet",
    )  # fmt: skip
    assert res.returncode == 0, res.stderr
    assert {f: (pub / f).read_bytes() for f in published} == published


@pytest.mark.slow
@needs_bpy
def test_live_on_a_sculpt_blender_imported_follows_the_meshes_beside_the_chosen_head(folder_run):
    """Live reads the same meshes as Synthesize (the chosen head and the eyes and teeth beside it):
    its exact answer is Synthesize's (1e-6 of the diagonal), and the left eye made larger reaches
    the result."""
    _, spec, seen = folder_run
    assert seen["live_first"] and seen["live_edited"]
    assert seen["live_largest_difference"] < 1e-6 * _diagonal(dict(np.load(spec["npz"])))
    assert "EyeL" in seen["live_moved"]


@pytest.mark.slow
@needs_bpy
def test_a_head_with_two_candidates_beside_it_for_one_mesh_is_refused_in_one_line(folder_run):
    """The sculpt imported twice: beside the head are EyeL and EyeL.001 (the result's are named after it); which is the sculpt's is a
    guess, so Synthesize refuses, naming both and what to do."""
    _, _, seen = folder_run
    assert seen["twice_error"].strip() == (
        "Error: the sculpt 'Head' has no EyeL mesh under it and 2 beside it (EyeL, EyeL.001); "
        "parent the sculpt's meshes to one object and choose that"
    )


@pytest.mark.slow
@needs_bpy
def test_the_training_folder_skips_publishs_side_files_and_refuses_blenders_export_of_the_sculpt_in_one_line(folder_run):
    """Publish's Hero.sculpt.usdc and Hero.recipe.usda copied into the training folder are skipped
    (the job's characters are the four avatars); Blender's export of the sculpt there (no shape
    keys: no expressions) is refused in one line that names it."""
    tmp_path, spec, seen = folder_run
    lib = tmp_path / "lib"
    assert sorted(os.listdir(lib)) == sorted(["Hero.recipe.usda", "Hero.sculpt.usdc", *(f"avatar{k}.usdc" for k in range(4))])
    assert seen["with_side_files_error"] is None and seen["with_side_files"]["training"] == seen["job"]["training"]
    assert seen["with_sculpt_error"].strip() == (
        f"Error: {lib / 'sculpt.usdc'}: not a training character (no expressions: no blend shapes, no Expressions scope); "
        f"move it out of the training folder {lib}"
    )


@pytest.mark.slow
@needs_bpy
def test_a_training_folder_in_two_units_is_refused_naming_both_files_and_one_with_a_y_up_character_synthesizes_the_same(folder_run):
    """Blender ignores a file's metersPerUnit on import, so a folder whose characters are in metres
    and centimetres leaves the sculpt's unit unknown: refused in one line naming both files. Up
    axes may differ: Blender turns a Y-up file Z up and the job converts each character (as `synth
    --convert-units` does), so the library with one avatar saved Y up gives the same result."""
    tmp_path, spec, seen = folder_run
    units = tmp_path / "mixed_units"
    assert seen["mixed_units_error"].strip() == (
        f"Error: the training folder mixes units: {units / 'avatar0.usdc'} is in metersPerUnit 1 but {units / 'avatar1.usdc'} in 0.01; "
        "Blender ignores a file's unit when it imports it, so the sculpt's is unknown: keep characters of one unit in the folder"
    )
    assert Usd.Stage.Open(seen["mixed_up"]["training"][1]).GetRootLayer().pseudoRoot.GetInfo("upAxis") == "Y"
    assert seen["mixed_up_error"] is None
    keys = dict(np.load(spec["npz"]))
    assert _largest(dict(np.load(spec["mixed_up_npz"])), keys) < 1e-6 * _diagonal(keys)


def _character(path, k: int, *, sculpt: bool = False) -> str:
    """A small character stage of two meshes (a smile on the first; none when ``sculpt``), as the add-on writes them."""
    from blendsynth.stage.arrays import MeshArrays, write_character

    topo = grid_topology(4, 4)
    pts = grid_points(4, 4, seed=k)
    smile = pts.copy()
    smile[5] += [0.0, 0.1, 0.0]
    meshes = [
        MeshArrays(
            name="Head/Head",
            points=pts,
            face_counts=topo.face_counts,
            face_indices=topo.face_indices,
            shapes={} if sculpt else {"smile": smile},
        ),
        MeshArrays(name="Eye/Eye", points=pts[:4] + 2.0, face_counts=[4], face_indices=[0, 1, 2, 3]),
    ]
    return write_character(str(path), "Sculpt" if sculpt else f"C{k}", meshes, sculpt=sculpt)


@pytest.mark.slow
def test_a_training_folder_skips_the_recipes_overlays_and_sculpts_blendsynth_wrote_and_refuses_a_file_that_is_no_character(tmp_path):
    """stage.library: the characters of a folder, blendsynth's own files by their marks (a recipe's
    API schema, an overlay's overs and provenance, a host's sculpt's customLayerData), whatever
    they are named; a sculpt without the mark (exported by hand) is refused in one line naming it."""
    from blendsynth.errors import InputError
    from blendsynth.stage.library import folder_characters

    lib = tmp_path / "lib"
    lib.mkdir()
    files = [_character(lib / f"c{k}.usdc", k) for k in range(3)]
    sculpt = _character(lib / "take2.usdc", 7, sculpt=True)  # a host's sculpt, not named *.sculpt.usdc
    res = run_cli(
        "synth", "--target", sculpt, "--training", *files, "--output", str(tmp_path / "New.usdc"),
        "--save-recipe", str(lib / "job.usda"), "--overlay", str(lib / "looks.usda"), "--quiet",
    )  # fmt: skip
    assert res.returncode == 0, res.stderr
    found = folder_characters(str(lib))
    assert [c.path for c in found] == files and sorted(os.listdir(lib)) == [
        "c0.usdc",
        "c1.usdc",
        "c2.usdc",
        "job.usda",
        "looks.usda",
        "take2.usdc",
    ]
    assert found[0].mesh_paths == ("Eye/Eye", "Head/Head") and found[0].units.meters_per_unit == 1.0
    hand = Usd.Stage.Open(sculpt)
    hand.GetRootLayer().customLayerData = {}
    hand.GetRootLayer().Export(str(lib / "mine.usda"))
    with pytest.raises(InputError) as err:
        folder_characters(str(lib))
    assert str(err.value) == (
        f"{lib / 'mine.usda'}: not a training character (no expressions: no blend shapes, no Expressions scope); "
        f"move it out of the training folder {lib}"
    )
