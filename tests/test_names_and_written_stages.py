"""Character names never block, and every stage blendsynth writes passes its own validate and UsdValidation."""

from __future__ import annotations

import pytest
import json
import os

import numpy as np
from pxr import Usd, UsdGeom

from usd_helpers import SAMPLES, referencing_stage, run_cli

pytestmark = pytest.mark.slow  # every test here takes seconds: left out of the fast suite (`-m "not slow"`)

SCULPT = os.path.join(SAMPLES, "sculpt.usdc")
NAMES = ("Ada", "Bram", "Cleo")


def blender_like_exports(folder, root="root"):
    """Three heads exported the way Blender does it: every file's content under /root."""
    return [
        referencing_stage(folder / f"{name.lower()}_head.usda", f"/{root}", os.path.join(SAMPLES, f"{name}.usdc"), f"/{name}")
        for name in NAMES
    ]


def weight_names(result):
    stage = Usd.Stage.Open(str(result))
    mesh = next(p for p in stage.Traverse() if p.IsA(UsdGeom.Mesh))
    return list(mesh.GetAttribute("blendsynth:characters").Get())


def test_characters_whose_root_prims_share_a_name_take_their_file_stems(tmp_path):
    paths = blender_like_exports(tmp_path)
    out = tmp_path / "new.usdc"
    res = run_cli("synth", "--target", SCULPT, "--training", *paths, "--output", str(out), "--report", str(tmp_path / "r.json"))
    assert res.returncode == 0, res.stderr
    assert weight_names(out) == ["ada_head", "bram_head", "cleo_head"]
    rep = json.loads((tmp_path / "r.json").read_text())
    assert rep["characters"] == ["ada_head", "bram_head", "cleo_head"]
    assert any("named 'ada_head' after its file (root prims share the name 'root')" in n for n in rep["notes"])


def test_files_with_the_same_stem_get_a_counter_and_explicit_names_win(tmp_path):
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    a = blender_like_exports(tmp_path / "a")
    b = blender_like_exports(tmp_path / "b")
    out = tmp_path / "new.usdc"
    res = run_cli("synth", "--target", SCULPT, "--training", a[0], b[0], f"Third={a[1]}", "--output", str(out), "--quiet")
    assert res.returncode == 0, res.stderr
    assert weight_names(out) == ["Third", "ada_head", "ada_head_2"] or weight_names(out) == ["ada_head", "ada_head_2", "Third"]


def test_explicit_names_must_be_identifiers_and_distinct(tmp_path):
    paths = blender_like_exports(tmp_path)
    res = run_cli("synth", "--target", SCULPT, "--training", f"X={paths[0]}", f"X={paths[1]}", "--output", str(tmp_path / "o.usdc"))
    assert res.returncode == 1 and "are given the name 'X'" in res.stderr
    res = run_cli("synth", "--target", SCULPT, "--training", f"1a={paths[0]}", paths[1], "--output", str(tmp_path / "o.usdc"))
    assert res.returncode == 1 and "'1a' is not a valid character name" in res.stderr


def test_a_named_character_with_a_prim_path(tmp_path):
    out = tmp_path / "new.usdc"
    args = [f"First={SAMPLES}/Ada.usdc:/Ada", f"Second={SAMPLES}/Bram.usdc"]
    assert run_cli("synth", "--target", SCULPT, "--training", *args, "--output", str(out), "--quiet").returncode == 0
    assert weight_names(out) == ["First", "Second"]


def test_every_stage_written_validates_and_nothing_usd_prints_reaches_the_terminal(tmp_path):
    paths = blender_like_exports(tmp_path)
    out, overlay, recipe = tmp_path / "out" / "new.usdc", tmp_path / "new_overlay.usda", tmp_path / "recipe.usda"
    (tmp_path / "out").mkdir()
    res = run_cli(
        "synth", "--target", SCULPT, "--training", *paths, "--output", str(out), "--overlay", str(overlay), "--save-recipe", str(recipe)
    )
    assert res.returncode == 0, res.stderr
    assert all(line.startswith("blendsynth: ") for line in res.stderr.splitlines()), res.stderr
    for written in (out, overlay, recipe):
        v = run_cli("validate", str(written))
        assert v.returncode == 0, (written, v.stdout, v.stderr)
        assert "error" not in v.stdout.lower(), v.stdout
    # the recipe names its training prims as synth named the characters, and converts to the same result
    stage = Usd.Stage.Open(str(recipe))
    assert [p.GetName() for p in stage.GetPrimAtPath("/Training").GetChildren()] == ["ada_head", "bram_head", "cleo_head"]
    assert stage.GetPrimAtPath("/Training/ada_head").GetTypeName() == "SkelRoot"  # typeless def: the asset's type composes
    os.unlink(out)
    res = run_cli("convert", str(recipe))
    assert res.returncode == 0, res.stderr
    assert all(line.startswith("blendsynth: ") for line in res.stderr.splitlines()), res.stderr
    assert weight_names(out) == ["ada_head", "bram_head", "cleo_head"]
    converted = run_cli("validate", str(out))
    assert converted.returncode == 0, converted.stdout


def test_two_characters_with_the_default_set_size_use_both(tmp_path):
    out = tmp_path / "two.usdc"
    res = run_cli("synth", "--target", SCULPT, "--training", f"{SAMPLES}/Ada.usdc", f"{SAMPLES}/Bram.usdc", "--output", str(out))
    assert res.returncode == 0, res.stderr
    assert "note: set size 3 is more than the 2 training characters: every set holds all 2" in res.stderr
    stage = Usd.Stage.Open(str(out))
    mesh = stage.GetPrimAtPath("/two/Face")
    w = np.asarray(mesh.GetAttribute("primvars:blendsynth:weights").Get()).reshape(-1, 2)
    assert np.allclose(w.sum(1), 1) and (w > 0.01).any(0).all()
