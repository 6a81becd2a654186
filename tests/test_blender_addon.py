"""blendsynth inside Blender (issue 40 items 1-3), headless through the bpy wheel (blendsynth[blender]):
the extension zip installs and enables in Blender 4.2, register and unregister undo each other, and
Synthesize brings the command line's result into the scene."""

from __future__ import annotations

import json
import os
import shutil
import sys

import numpy as np
import pytest
from pxr import Usd, UsdGeom

from import_scan import importers
from blender_helpers import blender_python_env, mesh_shapes, needs_bpy, published_as_the_command_line, run_bpy, step_json
from blendsynth.options import JobOptions, SynthOptions
from blendsynth.palette import character_colour
from blendsynth.stage.arrays import read_inbetweens
from usd_helpers import ROOT, SAMPLES, run_cli

PACKAGE = os.path.join(ROOT, "src", "blendsynth")
CHARACTERS = ("Ada", "Bram", "Cleo", "Dov", "Esme")


@pytest.mark.slow  # reads every module of the package
def test_only_the_blender_package_imports_bpy():
    offenders = importers(
        PACKAGE, os.path.join("hosts", "blender"), lambda n: n.split(".")[0] in ("bpy", "bmesh", "addon_utils", "mathutils")
    )
    assert not offenders, offenders


WITHOUT_BPY = r"""
import sys

class NoBlender:
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in ("bpy", "mathutils", "addon_utils"):
            raise ImportError(f"{name} is blocked in this test")

sys.meta_path.insert(0, NoBlender())
from blendsynth.hosts.blender import extension

print(len(extension.runtime_distributions()), extension.blender_platform())
from blendsynth.cli import main

sys.exit(main(["blender-extension", "--help"]))
"""


@pytest.mark.slow
def test_the_extension_command_needs_nothing_of_blender():
    """The zip is built on a machine without Blender: the command and its module never import bpy."""
    import subprocess

    res = subprocess.run([sys.executable, "-c", WITHOUT_BPY], capture_output=True, text=True, cwd="/")
    assert res.returncode == 0 and "--output DIR" in res.stdout, res.stderr


@pytest.mark.slow
@needs_bpy
def test_register_and_unregister_undo_each_other_and_the_settings_are_the_command_lines_defaults_and_save_with_the_file(tmp_path):
    out = tmp_path / "states.json"
    run_bpy("addon", str(out))
    states = json.loads(out.read_text())
    assert states["unregistered"] == states["before"] and states["again"] == states["registered"]
    reg = states["registered"]
    assert reg["types"] == [
        "BLENDSYNTH_OT_live",
        "BLENDSYNTH_OT_publish",
        "BLENDSYNTH_OT_show_composition",
        "BLENDSYNTH_OT_synthesize",
        "BLENDSYNTH_PT_main",
        "BLENDSYNTH_PT_options",
    ]
    assert reg["scene_has_settings"] and "blendsynth" in reg["scene_props"] and "blendsynth" not in states["before"]["scene_props"]
    assert states["options"]["synth"] == SynthOptions().to_dict()
    job = JobOptions(convert_units=True)  # the panel's library is converted into the sculpt's units, as Blender's importer does
    assert states["reopened"] == {
        "training_dir": "//library",
        "sculpt": states["saved_sculpt"],
        "alpha": 0.01,
        "descriptor": "cotangent",
        "expressions": ["jawOpen", "smile"],
    }
    assert states["options"]["job"] == {k: (list(v) if isinstance(v, tuple) else v) for k, v in vars(job).items()}


def _cli_result(path: str) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    stage = Usd.Stage.Open(path)
    return mesh_shapes(stage, next(p for p in stage.Traverse() if p.IsA(UsdGeom.Mesh)))


@pytest.mark.slow
@needs_bpy
def test_synthesize_in_blender_equals_the_command_line_and_updates_the_result_in_place(tmp_path):
    """The sample sculpt imported into Blender, the sample library as the training folder:
    Synthesize's neutral and shape keys are `blendsynth synth`'s of the sculpt as the add-on
    exported it, to 1e-6 of the diagonal, in Blender's space; a second run updates the same
    object, and a bad folder is one line in the report area."""
    library = tmp_path / "library"
    library.mkdir()
    for name in CHARACTERS:
        shutil.copy(os.path.join(SAMPLES, f"{name}.usdc"), library)
    (tmp_path / "job").mkdir()
    spec = {
        "sculpt": os.path.join(SAMPLES, "sculpt.usdc"),
        "training_dir": str(library),
        "npz": str(tmp_path / "result.npz"),
        "bad_training_dir": str(tmp_path / "none"),
        "job_folder": str(tmp_path / "job"),
    }
    (tmp_path / "spec.json").write_text(json.dumps(spec))
    seen = step_json(run_bpy("synthesize", str(tmp_path / "spec.json")), "BLENDSYNTH_SYNTHESIZE")

    job = seen["job"]
    assert job["training"] == sorted(str(p) for p in library.iterdir()) and job["convert_units"]
    exported = Usd.Stage.Open(job["target"])  # Blender's numbers, in the library's unit, Z up (decision 022)
    assert UsdGeom.GetStageUpAxis(exported) == "Z" and UsdGeom.GetStageMetersPerUnit(exported) == 0.01
    cli = tmp_path / "cli" / "New.usdc"
    res = run_cli("synth", "--target", job["target"], "--training", *job["training"], "--output", str(cli), "--convert-units", "--quiet")
    assert res.returncode == 0, res.stderr
    neutral, offsets = _cli_result(str(cli))
    keys = dict(np.load(spec["npz"]))
    diagonal = float(np.linalg.norm(np.ptp(neutral, axis=0)))
    assert np.abs(keys["Basis"] - neutral).max() < 1e-6 * diagonal
    (half,) = read_inbetweens(str(cli))["Face"]  # the sample library's jawOpen has an inbetween at 0.5
    assert (half.expression, half.name, half.weight) == ("jawOpen", "half", 0.5)
    shown = {k for k in keys if "@" not in k}
    assert sorted(shown) == sorted(["Basis", *offsets, "jawOpen/half"])  # the inbetween: a key its expression drives
    for name, off in offsets.items():
        assert np.abs((keys[name] - keys["Basis"]) - off).max() < 1e-6 * diagonal, name
    jaw = offsets["jawOpen"]
    for v, want in ((0.25, 0.5 * half.offsets), (0.5, half.offsets), (0.75, half.offsets + 0.5 * (jaw - half.offsets))):
        assert np.abs(keys[f"jawOpen@{v}"] - (neutral + want)).max() < 1e-6 * diagonal, v  # UsdSkel's shape at v

    first, second = seen["runs"]
    assert first["result"] == "Face_blendsynth" and second["same_object"] and second["objects"] == first["objects"] == 2
    assert {"blendsynth:label", "blendsynth:residual", "displayColor", "st"} <= set(seen["attributes"])
    assert "blendsynth:weights" not in seen["attributes"]  # Blender cannot hold K values a point: one attribute per character
    assert (
        seen["error"].strip()
        == f"Error: training folder {spec['bad_training_dir']!r} is not a folder; choose the folder of the library's USD characters"
    )
    assert seen["objects_after_error"] == 2
    palette = [[round(float(c), 6) for c in character_colour(k)] for k in range(len(CHARACTERS))]
    assert [[n, [round(c, 6) for c in rgb]] for n, rgb in seen["legend"]] == [[n, p] for n, p in zip(CHARACTERS, palette)]
    assert seen["shown"] == {"CHARACTERS": "displayColor", "RESIDUAL": "blendsynth:residualColor"}
    # the panel's path: the same job on a worker thread; Esc (cancel) stops it with nothing written
    assert seen["background"] == {
        "error": None,
        "same_as_synthesize": True,
        "cancelled": "cancelled: nothing written",
        "cancelled_wrote": False,
    }


@pytest.mark.slow
@needs_bpy
def test_publish_writes_what_the_command_line_writes_of_the_sculpt_as_published_byte_for_byte(tmp_path):
    """Publish writes NAME.usdc, NAME.sculpt.usdc and NAME.recipe.usda; `blendsynth synth` of that
    sculpt (same output and recipe paths) writes the same bytes, and so does the farm's
    `blendsynth convert` of the recipe. A name that is not USD is one line, nothing written."""
    library = tmp_path / "library"
    library.mkdir()
    for name in CHARACTERS:
        shutil.copy(os.path.join(SAMPLES, f"{name}.usdc"), library)
    pub = tmp_path / "pub"
    spec = {
        "sculpt": os.path.join(SAMPLES, "sculpt.usdc"),
        "training_dir": str(library),
        "out": str(pub / "Hero.usdc"),
        "bad_out": str(pub / "Hero.txt"),
        "library_out": str(library / "Ada.usdc"),
    }
    (tmp_path / "spec.json").write_text(json.dumps(spec))
    before = {p.name: p.read_bytes() for p in library.iterdir()}
    seen = step_json(run_bpy("publish", str(tmp_path / "spec.json")), "BLENDSYNTH_PUBLISH")
    assert sorted(os.listdir(pub)) == ["Hero.recipe.usda", "Hero.sculpt.usdc", "Hero.usdc"]
    assert seen["error"].strip() == f"Error: {spec['bad_out']}: publish writes a USD file; name it .usd, .usda or .usdc"
    assert seen["library_error"].strip() == (
        f"Error: {spec['library_out']} is inside the training folder {library}: the library would train on it next time; publish elsewhere"
    )
    assert {p.name: p.read_bytes() for p in library.iterdir()} == before  # no training character replaced, nothing added
    published_as_the_command_line(pub, str(pub / "Hero.sculpt.usdc"), sorted(str(p) for p in library.iterdir()))


def _sample_library_step(tmp_path, step: str, library: str) -> dict:
    """Blender step ``step`` (bpy_steps.py) on the sample sculpt with ``sample_stages/<library>`` as the
    training folder; its JSON, the .npz it wrote at ``spec["npz"]`` and the job's sculpt as exported."""
    (tmp_path / "job").mkdir()
    spec = {
        "sculpt": os.path.join(SAMPLES, "sculpt.usdc"),
        "training_dir": os.path.join(SAMPLES, library),
        "job_folder": str(tmp_path / "job"),
        "npz": str(tmp_path / f"{step}.npz"),
    }
    (tmp_path / "spec.json").write_text(json.dumps(spec))
    seen = step_json(run_bpy(step, str(tmp_path / "spec.json")), f"BLENDSYNTH_{step.upper()}")
    return {**seen, "npz": spec["npz"]}


def _cli_of(tmp_path, seen: dict):
    """`blendsynth synth` of the sculpt the Blender step exported, with its training files: the output's path."""
    cli = tmp_path / "cli" / "New.usdc"
    res = run_cli("synth", "--target", seen["target"], "--training", *seen["training"], "--output", str(cli), "--convert-units", "--quiet")
    assert res.returncode == 0, res.stderr
    return cli


@pytest.mark.slow
@needs_bpy
def test_a_skinned_library_gives_the_result_the_re_placed_joints_and_weights_of_the_command_line_that_a_second_synthesize_replaces(
    tmp_path,
):
    """The skinned samples (Neck > Head > Jaw, two eyes): the result is skinned (Armature modifier,
    vertex groups) to an armature of the five bones, which start where `blendsynth synth` of the
    same sculpt places its joints, weighted as its skin; Synthesize again replaces the rig (the
    re-placed joints) instead of adding one, and the result stays the same object."""
    seen = _sample_library_step(tmp_path, "rig", "skinned")
    first, second = seen["runs"]
    bones = ["Head", "Jaw", "LeftEye", "Neck", "RightEye"]
    for run in (first, second):
        assert list(run["armatures"].values()) == [bones] and run["modifiers"] == list(run["armatures"])
        assert all(run["weighted"].get(g, 0) > 0 for g in ("Head", "Neck", "Jaw")), run["weighted"]
    assert second == first  # one armature, of the same name, the same objects
    cli = _cli_of(tmp_path, seen)
    from pxr import UsdSkel

    stage = Usd.Stage.Open(str(cli))
    skel = UsdSkel.Skeleton(next(p for p in stage.Traverse() if p.IsA(UsdSkel.Skeleton)))
    names = [str(j).rsplit("/", 1)[-1] for j in skel.GetJointsAttr().Get()]
    joints = {n: np.array(m.ExtractTranslation()) for n, m in zip(names, skel.GetBindTransformsAttr().Get())}  # world space
    neutral, _ = _cli_result(str(cli))
    diagonal = float(np.linalg.norm(np.ptp(neutral, axis=0)))
    assert sorted(joints) == bones
    for name, head in first["heads"].items():
        assert np.abs(np.array(head) - joints[name]).max() < 1e-5 * diagonal, name
    mesh = UsdSkel.BindingAPI(next(p for p in stage.Traverse() if p.IsA(UsdGeom.Mesh)))
    size = mesh.GetJointIndicesPrimvar().GetElementSize()
    idx = np.asarray(mesh.GetJointIndicesPrimvar().Get()).reshape(-1, size)
    w = np.asarray(mesh.GetJointWeightsPrimvar().Get()).reshape(-1, size)
    want = np.zeros((len(idx), len(names)))
    np.add.at(want, (np.repeat(np.arange(len(idx)), size), idx.ravel()), w.ravel())
    got = dict(np.load(seen["npz"]))
    groups = list(got["groups"])  # a vertex group per joint that weighs on some point
    shown = np.stack([got["weights"][:, groups.index(n)] if n in groups else np.zeros(len(idx)) for n in names], axis=1)
    assert np.abs(shown - want).max() < 1e-5  # Blender holds weights in single precision (it normalizes them as it reads them)


@pytest.mark.slow
@needs_bpy
def test_a_textured_library_gives_the_result_its_composed_skin_as_a_packed_material_that_a_second_synthesize_replaces(tmp_path):
    """The textured samples: the result has one material whose image textures (packed into the
    .blend) feed the Principled BSDF's base colour, roughness and normal, with the pixels
    `blendsynth synth` composes for the same sculpt; Synthesize again replaces the material and
    its images instead of adding them."""
    seen = _sample_library_step(tmp_path, "skin", "textured")
    first, second = seen["runs"]
    maps = ["Face_diffuse.png", "Face_normal.png", "Face_roughness.png"]
    assert first["wired"] == {"Base Color": "Face_diffuse.png", "Roughness": "Face_roughness.png", "Normal": "Face_normal.png"}
    assert first["packed"] == first["images"] == maps and first["materials"] == ["FaceSkin"]
    assert second == first  # replaced, under the same names: nothing added
    cli = _cli_of(tmp_path, seen)
    import OpenImageIO as oiio

    shown = dict(np.load(seen["npz"]))
    for name in maps:
        want = oiio.ImageBuf(str(cli.parent / "New_textures" / name)).get_pixels(oiio.FLOAT)[::-1]  # Blender's rows go up
        got = shown[name][..., : want.shape[2]]
        assert got.shape == want.shape and np.abs(got - want).max() <= 0.5 / 255, name


@pytest.mark.slow
@needs_bpy
def test_blender_installs_and_enables_the_extension_zip_and_runs_blendsynth_from_its_wheels(tmp_path):
    """`blendsynth blender-extension` writes one zip that Blender's own validator accepts and
    Blender 4.2 installs from disk and enables, in a Python with nothing but Blender's own modules:
    blendsynth, pxr and scipy then come from the extension's wheels; disabling unregisters it."""
    out = tmp_path / "dist"
    res = run_cli("blender-extension", "--output", str(out))
    assert res.returncode == 0, res.stderr
    (zip_name,) = os.listdir(out)
    assert zip_name.startswith("blendsynth-0.1.0-") and zip_name.endswith(".zip")
    env = blender_python_env(str(tmp_path))
    validator = os.path.join(
        os.path.dirname(__import__("importlib").util.find_spec("bpy").origin),
        "4.2",
        "scripts",
        "addons_core",
        "bl_pkg",
        "cli",
        "blender_ext.py",
    )
    import subprocess
    import sys

    check = subprocess.run([sys.executable, "-S", validator, "validate", str(out / zip_name)], capture_output=True, text=True, env=env)
    assert check.returncode == 0, check.stdout + check.stderr
    seen = step_json(run_bpy("install", str(out / zip_name), env=env, isolated=True), "BLENDSYNTH_INSTALL")
    assert not seen["before"] and seen["enabled"] and seen["scene_settings"] and seen["panel"]
    for module, path in seen["files"].items():
        assert path.startswith(str(tmp_path / "blender")), f"{module} from {path}, not the extension's wheels"
    assert not seen["disabled_scene_settings"]
    assert seen["pixels"] == [0.25, 0.5, 1.0]


def test_a_blender_whose_numpy_is_older_than_the_wheels_need_is_refused_in_one_line():
    from blendsynth.hosts.blender.extension import numpy_refusal

    assert numpy_refusal("1.26.4") is None and numpy_refusal("2.4.6") is None  # Blender 4.2's series, and ours
    assert numpy_refusal("1.24.3") == (
        "blendsynth needs numpy 1.26.4 or later (its scipy and OpenImageIO wheels); this Blender's Python has numpy 1.24.3: "
        "use Blender 4.2 or later"
    )


@pytest.mark.slow
@needs_bpy
def test_live_follows_edits_of_the_sculpt_keeps_what_it_solved_when_turned_off_and_saves_with_the_file(tmp_path):
    """Live on: wait() applies the first (exact) answer; an edit of the sculpt's points gives a
    quick answer then the exact one, into the same object, each main-thread step under 50 ms of work.
    A second edit solved when live is turned off is applied by live off (nothing computed is lost),
    and is Synthesize's of that sculpt to 1e-6 of the diagonal; the .blend file saved then opened
    again has the settings, the result, its shape keys and the legend as live left them."""
    library = tmp_path / "library"
    library.mkdir()
    for name in CHARACTERS:
        shutil.copy(os.path.join(SAMPLES, f"{name}.usdc"), library)
    spec = {"sculpt": os.path.join(SAMPLES, "sculpt.usdc"), "training_dir": str(library), "npz": str(tmp_path / "live.npz")}
    (tmp_path / "spec.json").write_text(json.dumps(spec))
    seen = step_json(run_bpy("live", str(tmp_path / "spec.json")), "BLENDSYNTH_LIVE")
    assert seen["first"] and seen["edited"] and seen["same_object"] and seen["result_kept"] and not seen["live_after_off"]
    (g1, exact1, _), *rest = seen["applied"]
    assert g1 == 1 and exact1  # the first answer is the exact one
    # the edit: quick, then exact; the second edit's exact answer, taken by live off (its quick one dropped)
    assert [(g, e) for g, e, _ in rest] == [(2, False), (2, True), (3, True)]
    # the main thread's own time in each tick (its CPU time: on this shared 2-core machine the wall
    # clock also counts other processes' turns; bench/blender_live.py prints both)
    assert seen["largest_tick_cpu"] < 0.05, seen["largest_tick"]
    assert seen["legend"] == list(CHARACTERS) and seen["live_colours"]  # live shows which character is where too
    assert seen["reopened"] == {"sculpt": "Face", "result": "Face_blendsynth", "legend": list(CHARACTERS)}
    assert seen["synthesized"]
    keys = dict(np.load(spec["npz"]))
    diagonal = float(np.linalg.norm(np.ptp(keys["synth:Basis"], axis=0)))
    names = sorted(k.split(":", 1)[1] for k in keys if k.startswith("synth:"))
    for stage in ("edited", "off", "reopened"):
        assert names == sorted(k.split(":", 1)[1] for k in keys if k.startswith(f"{stage}:")), stage
    assert np.abs(keys["edited:Basis"] - keys["first:Basis"]).max() > 1e-3 * diagonal  # the edit moved the result
    assert np.abs(keys["off:Basis"] - keys["edited:Basis"]).max() > 1e-4 * diagonal  # ... and so did the second
    for name in names:
        assert np.abs(keys[f"off:{name}"] - keys[f"synth:{name}"]).max() < 1e-6 * diagonal, name
        assert np.array_equal(keys[f"reopened:{name}"], keys[f"off:{name}"]), name


def test_the_extension_is_refused_from_a_python_blender_does_not_run_in_one_line_with_nothing_written(tmp_path, monkeypatch, capsys):
    from blendsynth import cli
    from blendsynth.hosts.blender import extension

    monkeypatch.setattr(extension, "BLENDER_PYTHON", (3, 99))
    assert cli.main(["blender-extension", "--output", str(tmp_path / "dist")]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    here = f"{sys.version_info.major}.{sys.version_info.minor}"
    assert err == [
        f"blendsynth: error: this is Python {here}, but Blender 4.2 to 4.5 run Python 3.99, and the extension carries this "
        "Python's compiled wheels; run blendsynth blender-extension from a Python 3.99"
    ]
    assert not (tmp_path / "dist").exists()


def test_the_manifest_lists_the_wheels_blender_installs_and_none_of_blenders_own_modules():
    from blendsynth.hosts.blender.extension import BLENDER_SHIPS, manifest, runtime_distributions

    names = {d.metadata["Name"].lower() for d in runtime_distributions()}
    assert {"blendsynth", "usd-core", "scipy", "openimageio"} <= names and not names & BLENDER_SHIPS
    text = manifest("0.1.0", "LicenseRef-Proprietary", ["a-1.0-py3-none-any.whl"], "linux-x64")
    assert 'blender_version_min = "4.2.0"' in text and '"./wheels/a-1.0-py3-none-any.whl"' in text and 'platforms = ["linux-x64"]' in text


@pytest.mark.slow
@needs_bpy
def test_synthesize_keeps_the_artists_rig_groups_and_properties_and_refuses_a_result_that_is_the_sculpt_or_a_training_character(
    tmp_path,
):
    """Issue 40's artist review: a second Synthesize from a skinned library replaces only the
    armature blendsynth made, the joints' vertex groups and the shape keys it wrote, never an
    armature, modifier, vertex group, shape key or custom property of the artist's; a Result field on the sculpt or on a training
    character is one line before any work; a new result goes into the scene's collection, never
    into the active training collection."""
    seen = _sample_library_step(tmp_path, "artist_work", "skinned")
    bones = ["Head", "Jaw", "LeftEye", "Neck", "RightEye"]
    theirs = {k: v for k, v in seen["armatures"].items() if k != "ArtistRig"}
    assert seen["armatures"]["ArtistRig"] == ["Prop"] and list(theirs.values()) == [bones], seen["armatures"]
    assert sorted(rig for _, rig in seen["modifiers"]) == sorted(["ArtistRig", *theirs]) and ["Artist", "ArtistRig"] in seen["modifiers"]
    assert "Corrective" in seen["groups"] and seen["corrective"] == 10 and {"Head", "Neck", "Jaw"} <= set(seen["groups"])
    assert seen["props"] == ["mine", "keep"]
    first, second = seen["keys"]  # the artist's corrective key stays through a Synthesize of fewer expressions
    assert "eyeBlink_L" in first and "eyeBlink_L" not in second and "jawOpen" in second, seen["keys"]
    assert "Corrective" in second and seen["corrective_key"] == [9.0, 9.0, 9.0]
    assert all(e and e.strip().endswith("clear the Result field or choose another object") for e in seen["sculpt_errors"])
    assert all("must not be the sculpt" in e and "\n" not in e.strip() for e in seen["sculpt_errors"]), seen["sculpt_errors"]
    assert "must not be one of the training characters (Ada)" in seen["training_error"] and seen["untouched"]
    assert seen["new_result_in"] == ["Scene Collection"] and seen["library"] == ["Ada"]
