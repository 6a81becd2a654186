"""Sculpts as artists make them (issue 40, review finding 8), headless through the bpy wheel:
under a Subdivision or a sculpted Multires, with a mesh of their own under them, and training
collections holding meshes that are no character's."""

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
from blender_helpers import HERE, avatar_files, mesh_shapes, needs_bpy, step_json
from usd_helpers import SAMPLES

CHARACTERS = ("Ada", "Bram", "Cleo", "Dov", "Esme")


def run_sculpt_step(step: str, spec: dict, tmp_path) -> dict:
    """Run one step of bpy_sculpt_steps.py in a fresh Blender; the JSON it printed."""
    (tmp_path / "job").mkdir(exist_ok=True)
    spec = {
        "sculpt": os.path.join(SAMPLES, "sculpt.usdc"),
        "training_dir": str(_library(tmp_path)),
        "job_folder": str(tmp_path / "job"),
        **spec,
    }
    (tmp_path / "spec.json").write_text(json.dumps(spec))
    res = subprocess.run(
        [sys.executable, os.path.join(HERE, "bpy_sculpt_steps.py"), step, str(tmp_path / "spec.json")], capture_output=True, text=True
    )
    assert res.returncode == 0, res.stdout[-2000:] + res.stderr[-3000:]
    return {**step_json(res.stdout, f"BLENDSYNTH_{step.upper()}"), "stdout": res.stdout}


def _library(tmp_path):
    library = tmp_path / "library"
    if not library.exists():
        library.mkdir()
        for name in CHARACTERS:
            shutil.copy(os.path.join(SAMPLES, f"{name}.usdc"), library)
    return library


def _meshes(path: str) -> dict[str, np.ndarray]:
    """{Mesh prim name: (n, 3) points} of a stage."""
    stage = Usd.Stage.Open(path)
    return {
        p.GetName(): np.asarray(UsdGeom.Mesh(p).GetPointsAttr().Get(), dtype=np.float64) for p in stage.Traverse() if p.IsA(UsdGeom.Mesh)
    }


@pytest.mark.slow
@needs_bpy
def test_a_sculpt_under_a_subdivision_or_a_multires_is_read_at_its_cage_with_the_multires_sculpting_and_the_artists_object_untouched(
    tmp_path,
):
    """Under a Subdivision of 2 levels the job's sculpt is the bare mesh's, to the float; under a
    Multires of 2 levels not yet sculpted, too; sculpted (Blender's own Reshape moves its top level
    by a bump), the sculpt is the mesh moved by that bump where its surface passes each point
    (1e-5 of the diagonal), the same in Sculpt Mode and with the viewport at level 0, the mesh's
    points, modifiers and levels as the artist left them, and
    Synthesize makes the result, live follows it (reading it is no edit: live does not read it
    again and again); a Decimate is still one line naming it."""
    seen = run_sculpt_step("subdivided", {}, tmp_path)
    targets = {k: _meshes(v) for k, v in seen["targets"].items()}
    (bare,) = targets["bare"].values()
    (subdivision,) = targets["subdivision"].values()
    (multires,) = targets["multires"].values()
    (sculpted,) = targets["sculpted"].values()
    diagonal = float(np.linalg.norm(np.ptp(bare, axis=0)))
    assert seen["subdivision_shown"] > 4 * len(bare) and seen["subdivision_kept"]
    assert np.array_equal(subdivision, bare)
    assert np.abs(multires - bare).max() < 1e-6 * diagonal  # a Multires with nothing sculpted is its base mesh
    stroke = seen["stroke"]
    assert stroke["reshaped"] < 1e-5  # Blender's Reshape sculpted the top level as asked
    world = np.array(seen["world"])
    top = np.array(stroke["top"])[: len(bare)]  # the top level starts with the base mesh's points, on its surface
    d2 = ((top - np.array(stroke["centre"])) ** 2).sum(axis=1) / stroke["radius"] ** 2
    bump = np.zeros_like(top)
    bump[:, 2] = stroke["height"] * np.exp(-d2)  # in the sculpt's object space
    moved = bump @ world[:3, :3].T  # the job's stage has Blender's numbers, world space (decision 022)
    assert np.abs(sculpted - bare - moved).max() < 1e-5 * diagonal
    assert np.count_nonzero(np.linalg.norm(sculpted - bare, axis=1) > 1e-3 * diagonal) > 10
    assert seen["sculpted_kept"] and seen["sculpted_kept_by_synthesize"]
    (in_sculpt_mode,) = targets["sculpt_mode"].values()
    assert np.abs(in_sculpt_mode - sculpted).max() < 1e-6 * diagonal and seen["sculpt_mode_kept"]  # read in Sculpt Mode too
    (at_level_0,) = targets["level_0"].values()
    assert np.abs(at_level_0 - sculpted).max() < 1e-6 * diagonal  # and with the viewport at the base level
    assert seen["error"] is None and seen["result"] == "Face_blendsynth"
    assert seen["live_done"] and not seen["live_dirty_after_a_read"]
    assert "Decimate" in seen["decimate_error"] and "apply or disable the modifiers that change its topology" in seen["decimate_error"]


@pytest.mark.slow
@needs_bpy
def test_a_sculpt_leaves_out_a_mesh_of_its_own_no_training_character_has_and_a_collection_names_the_meshes_it_leaves_out(tmp_path):
    """The sample sculpt with a Hair mesh under it synthesizes, the Hair left out in one warning;
    the avatars' sculpt (four meshes under an Empty) with a Hat reads its four parts; a training
    collection names in one line the meshes it leaves out (beside its child collections, or
    without shape keys), and with one character left refuses, naming them."""
    params = procedural.random_params(5, seed=3)
    characters, sculpt = avatar_files(str(tmp_path), params[:4], params[4])
    spec = {"characters": characters, "avatar_sculpt": sculpt, "flat": characters["avatar0"]}
    seen = run_sculpt_step("parts", spec, tmp_path)
    face = seen["face"]
    assert list(_meshes(face["target"])) == ["Face"]
    assert face["warnings"] == [
        "the sculpt 'Face' leaves out Hair: no training character has a mesh of that name (name it as theirs to synthesize it too)"
    ]
    assert face["error"] is None and face["result"] == "Face_blendsynth"
    assert "Warning: the sculpt 'Face' leaves out Hair" in seen["stdout"]  # the operator's report
    avatar = seen["avatar"]
    assert sorted(_meshes(avatar["target"])) == ["EyeL", "EyeR", "Head", "Teeth"]
    assert avatar["warnings"] == [
        "collection 'Library' leaves out Stray: meshes beside its child collections, and each child collection is one character",
        "the sculpt 'Sculpt' leaves out Hat: no training character has a mesh of that name (name it as theirs to synthesize it too)",
    ]
    flat = seen["flat"]
    assert flat["training"] == ["Head.usdc", "Teeth.usdc"]
    assert flat["warnings"] == ["collection 'Flat' leaves out EyeL, EyeR: no shape keys, so no expressions to learn from"]
    assert flat["one_left"].strip() == (
        "Error: collection 'Flat' holds 1 character(s); blendsynth needs at least 2 (child collections of meshes, or mesh objects "
        "with shape keys); collection 'Flat' leaves out EyeL, EyeR, Teeth: no shape keys, so no expressions to learn from"
    )


#: the numpy Blender 4.2 ships in its own Python (its bundled site-packages)
BLENDER_NUMPY = "1.26.4"


@pytest.fixture(scope="session")
def blender_numpy(request, tmp_path_factory) -> str:
    """A folder holding only numpy 1.26.4 for this Python (pip install --target, kept in pytest's
    cache between runs, or in a temporary folder with the cache off: ``-p no:cacheprovider``);
    the test skips, saying why, when pip cannot get the wheel."""
    cache = getattr(request.config, "cache", None)
    name = f"blender-numpy-{BLENDER_NUMPY}"
    folder = cache.mkdir(name) if cache is not None else tmp_path_factory.mktemp(name)
    if not (folder / "numpy" / "__init__.py").exists():
        cmd = [
            sys.executable,
            "-m",
            "pip",
            "install",
            "--quiet",
            "--no-deps",
            "--only-binary=:all:",
            "--target",
            str(folder),
            f"numpy=={BLENDER_NUMPY}",
        ]
        res = subprocess.run(cmd, capture_output=True, text=True)
        if res.returncode:
            pytest.skip(
                f"pip could not install numpy {BLENDER_NUMPY} (Blender 4.2's) for this Python: {res.stderr.strip().splitlines()[-1:]}"
            )
    return str(folder)


@pytest.mark.slow
@needs_bpy
def test_synthesize_runs_on_blender_4_2s_own_numpy_1_26_with_the_command_lines_result_and_skin(tmp_path, blender_numpy):
    """Blender 4.2 ships numpy 1.26 and the extension never bundles one: Synthesize from the textured
    samples in a Blender whose numpy is 1.26.4 (ahead of this environment's on the path; scipy,
    OpenImageIO and blendsynth's C kernels loaded against it) gives `blendsynth synth`'s result
    (run here on this environment's numpy) to 1e-6 of the diagonal and its skin maps to half a level."""
    import OpenImageIO as oiio

    from usd_helpers import run_cli

    env = {**os.environ, "PYTHONPATH": os.pathsep.join([blender_numpy, os.environ.get("PYTHONPATH", "")]).rstrip(os.pathsep)}
    (tmp_path / "job").mkdir()
    spec = {
        "sculpt": os.path.join(SAMPLES, "sculpt.usdc"),
        "training_dir": os.path.join(SAMPLES, "textured"),
        "job_folder": str(tmp_path / "job"),
        "npz": str(tmp_path / "numpy.npz"),
    }
    (tmp_path / "spec.json").write_text(json.dumps(spec))
    res = subprocess.run(
        [sys.executable, os.path.join(HERE, "bpy_sculpt_steps.py"), "numpy", str(tmp_path / "spec.json")],
        capture_output=True,
        text=True,
        env=env,
    )
    assert res.returncode == 0, res.stdout[-2000:] + res.stderr[-3000:]
    seen = step_json(res.stdout, "BLENDSYNTH_NUMPY")
    assert seen["numpy"][0] == BLENDER_NUMPY and seen["numpy"][1].startswith(blender_numpy), seen["numpy"]
    assert seen["error"] is None
    assert seen["loaded"] == ["OpenImageIO", "blendsynth.geometry._bp_kernel", "blendsynth.geometry._shape_kernel", "scipy.sparse.linalg"]
    cli = tmp_path / "cli" / "New.usdc"
    done = run_cli("synth", "--target", seen["target"], "--training", *seen["training"], "--output", str(cli), "--convert-units", "--quiet")
    assert done.returncode == 0, done.stderr
    stage = Usd.Stage.Open(str(cli))
    neutral, offsets = mesh_shapes(stage, next(p for p in stage.Traverse() if p.IsA(UsdGeom.Mesh)))
    got = dict(np.load(spec["npz"]))
    diagonal = float(np.linalg.norm(np.ptp(neutral, axis=0)))
    assert np.abs(got["key:Basis"] - neutral).max() < 1e-6 * diagonal
    assert sorted(k[4:] for k in got if k.startswith("key:")) == sorted(["Basis", *offsets, "jawOpen/half"])  # its inbetween too
    for name, off in offsets.items():
        assert np.abs(got[f"key:{name}"] - got["key:Basis"] - off).max() < 1e-6 * diagonal, name
    maps = sorted(f for f in os.listdir(cli.parent / "New_textures") if f.endswith(".png"))
    assert maps and sorted(k[6:] for k in got if k.startswith("image:")) == maps
    for name in maps:
        want = oiio.ImageBuf(str(cli.parent / "New_textures" / name)).get_pixels(oiio.FLOAT)[::-1]  # Blender's rows go up
        assert np.abs(got[f"image:{name}"][..., : want.shape[2]] - want).max() <= 0.5 / 255, name
