"""The newcomer's review of the add-on (issue 40), the house's set: the add-on runs on usd-core's
USD in a real Blender whose own older ``pxr`` comes first on sys.path; the panel's words and
ranges; the extension's manifest; what the docs say."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys

import pytest

from blender_helpers import bpy_spec_step, needs_bpy
from test_blender_words import _library  # the five sample characters in a folder of their own
from usd_helpers import ROOT, SAMPLES, run_cli

STEPS = os.path.join(os.path.dirname(os.path.abspath(__file__)), "bpy_house_steps.py")
CHARACTERS = ("Ada", "Bram", "Cleo", "Dov", "Esme")


def _bpy_step(tmp_path, step: str, spec: dict) -> dict:
    return bpy_spec_step(STEPS, tmp_path, step, spec)


def _blenders_pxr(tmp_path) -> str:
    """A folder holding a ``pxr`` that looks like Blender 4.2's own (USD 24.05, no UsdValidation)."""
    folder = tmp_path / "blender_site"
    (folder / "pxr" / "Usd").mkdir(parents=True)
    (folder / "pxr" / "__init__.py").write_text("__all__ = ['Usd']\n")
    (folder / "pxr" / "Usd" / "__init__.py").write_text("def GetVersion():\n    return (0, 24, 5)\n")
    return str(folder)


@pytest.mark.slow
@needs_bpy
def test_in_a_blender_whose_own_older_pxr_comes_first_the_add_on_runs_on_usd_core(tmp_path):
    import importlib.metadata as metadata

    spec = {"blenders_pxr": _blenders_pxr(tmp_path), "sculpt": os.path.join(SAMPLES, "sculpt.usdc"), "training_dir": _library(tmp_path)}
    seen = _bpy_step(tmp_path, "usd_first", spec)
    usd_core = os.path.dirname(str(metadata.distribution("usd-core").locate_file("pxr/__init__.py")))
    assert os.path.dirname(seen["pxr"]) == usd_core
    assert seen["version"] >= [0, 25, 5] and seen["validation"] == "pxr.UsdValidation"
    assert seen["keys"] > 1  # Synthesize ran on it: the result has its shape keys


@pytest.mark.slow
@needs_bpy
def test_when_another_add_on_loaded_blenders_older_pxr_first_the_add_on_refuses_in_one_line_naming_both(tmp_path):
    folder = _blenders_pxr(tmp_path)
    seen = _bpy_step(tmp_path, "usd_loaded", {"blenders_pxr": folder})
    error = seen["error"]
    assert error is not None and "\n" not in error, error
    assert error.startswith("blendsynth needs usd-core >=25.5, but another add-on loaded the USD 0.24.5 at "), error
    assert os.path.join(folder, "pxr") in error and "enable blendsynth first" in error, error


NOTE = "note: set size 6 is more than the 5 training characters: every set holds all 5"


@pytest.mark.slow
@needs_bpy
def test_synthesize_shows_the_jobs_notes_as_the_command_line_prints_them_from_a_script_and_from_the_panel(tmp_path):
    spec = {"sculpt": os.path.join(SAMPLES, "sculpt.usdc"), "training_dir": _library(tmp_path)}
    path = tmp_path / "notes.json"
    path.write_text(json.dumps(spec))
    res = subprocess.run([sys.executable, STEPS, "notes", str(path)], capture_output=True, text=True)
    assert res.returncode == 0, res.stdout[-2000:] + res.stderr[-3000:]
    script = res.stdout.split("BLENDSYNTH_SCRIPT_BEGINS")[1].split("BLENDSYNTH_SCRIPT_ENDS")[0]
    assert f"Info: {NOTE}" in script, script
    panel = json.loads(res.stdout.split("BLENDSYNTH_NOTES ")[1])["panel"]
    assert ["INFO", NOTE] in panel, panel
    assert panel[-1][0] == "INFO" and panel[-1][1].startswith("Face_blendsynth: 5 expressions from "), panel


@pytest.mark.slow
@needs_bpy
def test_a_number_typed_between_an_options_off_value_and_its_range_is_shown_in_the_panel_at_once_with_the_line_synthesize_refuses_it_with(
    tmp_path,
):
    typed = [["confidence", 0.5], ["texture_resolution", 5], ["confidence", 1.5]]
    spec = {"typed": typed, "sculpt": os.path.join(SAMPLES, "sculpt.usdc"), "training_dir": _library(tmp_path)}
    seen = _bpy_step(tmp_path, "gaps", spec)
    seam = "'Seam repair' must be 0 (off) or a number from 1 to 1e+06, got 0.5"
    size = "'Texture size' must be 0 (the characters' size) or a whole number from 16 to 8192, got 5"
    assert seen["drawn"] == [[seam], [size], []], seen["drawn"]
    assert seen["synthesize"][:2] == [f"Error: {seam}", f"Error: {size}"], seen["synthesize"]
    assert seen["synthesize"][2] is None
    for name, (step, default) in seen["clicks"].items():  # a click of the arrows is no bigger than the default
        assert step <= default or not math.isfinite(default) or default == 0, (name, step, default)
        assert step > default / 10 or default == 0 or not math.isfinite(default), (name, step, default)
    assert abs(seen["clicks"]["alpha"][0] - 0.001) < 1e-9  # Smoothness: 0.002 by default


def _readme_in_blender() -> str:
    with open(os.path.join(ROOT, "README.md")) as f:
        text = f.read()
    return text.split("### In Blender", 1)[1].split("\n## ", 1)[0]


@pytest.mark.slow  # imports bpy in this process (the add-on's settings): over the fast tier's 1 s of CPU with a cold cache
@needs_bpy
def test_the_readme_names_each_option_the_panel_leaves_out_by_its_label():
    from blendsynth.hosts.blender.settings import FIXED_IN_BLENDER
    from blendsynth.options import specs

    labels = {name: spec.label for _, name, _, spec in specs()}
    section = _readme_in_blender()
    assert FIXED_IN_BLENDER and all(f"*{labels[name]}*" in section for name in FIXED_IN_BLENDER)


def test_every_choice_in_the_panel_has_a_name_and_tooltip_in_an_artists_words():
    from blendsynth.options import specs

    offered = [(name, spec) for _, name, _, spec in specs() if spec.flag and spec.choices and spec.label]
    assert len(offered) >= 6
    for name, spec in offered:
        assert spec.choice_words is not None and len(spec.choice_words) == len(spec.choices), name
        for word, tip in spec.choice_words:
            assert word[0].isupper() and tip[0].isupper() and not tip.endswith("."), (name, word, tip)
            assert not [w for w in ("--", "_", "+") if w in word + tip], (name, word, tip)
        assert len({w for w, _ in spec.choice_words}) == len(spec.choices), name


def test_the_lines_blender_shows_set_a_dropdown_back_call_an_inbetween_so_and_say_live_once():
    from blendsynth.hosts.blender.words import artist_line, live_failed_line

    symmetric = "the target: not symmetric across x; use a symmetric mesh, another axis, or leave out --symmetry"
    assert artist_line(symmetric) == "the sculpt: not symmetric across x; use a symmetric mesh, another axis, or set 'Symmetry' to Off"
    assert artist_line("use another, or leave out --align") == "use another, or turn off 'Align characters'"
    missing = "expression 'jawOpen/half': synthesized from 4 of 5 characters; missing from Dov"
    assert artist_line(missing) == "inbetween 'jawOpen/half': synthesized from 4 of 5 characters; missing from Dov"
    assert artist_line("expression 'jawOpen': missing from Dov") == "expression 'jawOpen': missing from Dov"
    gone = "live: the sculpt 'Face' is no longer chosen; choose it again and turn live on"
    assert live_failed_line(gone) == "Live failed: the sculpt 'Face' is no longer chosen; choose it again and turn live on"
    assert live_failed_line("blendsynth live failed: MemoryError: x") == "Live failed: MemoryError: x"


@pytest.mark.slow  # the real command in a subprocess
def test_a_region_character_without_a_region_mask_is_refused_in_one_line_and_nothing_is_written(tmp_path):
    out = tmp_path / "new.usdc"
    training = [os.path.join(SAMPLES, f"{n}.usdc") for n in CHARACTERS]
    res = run_cli(
        "synth",
        "--target",
        os.path.join(SAMPLES, "sculpt.usdc"),
        "--training",
        *training,
        "--output",
        str(out),
        "--region-character",
        "Ada",
    )
    assert res.returncode == 2, res.stderr  # bad usage, as --lock without --lock-mask
    lines = res.stderr.strip().splitlines()
    assert lines[0] == (
        "blendsynth synth: error: --region-character needs --region-mask: the greyscale image whose white regions must "
        "come from that character"
    ), lines
    assert not out.exists()


def test_blender_says_a_region_character_without_a_region_mask_by_the_panels_labels():
    from blendsynth.hosts.blender.words import artist_line
    from blendsynth.options import JobOptions

    with pytest.raises(Exception) as refused:
        JobOptions(region_character="Ada")
    assert artist_line(str(refused.value)).startswith("'Region character' needs 'Region mask': the greyscale image")


@pytest.mark.slow
@needs_bpy
def test_a_script_that_synthesizes_and_exits_without_unregistering_the_add_on_exits_cleanly(tmp_path):
    spec = {"sculpt": os.path.join(SAMPLES, "sculpt.usdc"), "training_dir": _library(tmp_path)}
    assert _bpy_step(tmp_path, "script", spec) == {"result": "Face_blendsynth"}  # (the step's exit code 0: no crash)


def test_the_manifests_maintainer_is_the_projects_contact_when_its_metadata_has_one(monkeypatch):
    import tomllib

    from blendsynth.hosts.blender import extension

    def with_meta(meta: dict):
        monkeypatch.setattr(extension.metadata, "distribution", lambda name: type("Dist", (), {"metadata": meta})())
        return tomllib.loads(extension.manifest("0.1.0", "MIT", ["a-1.0-py3-none-any.whl"], "linux-x64"))["maintainer"]

    assert with_meta({"Author-email": "Ada Lovelace <ada@example.org>, Bram <b@example.org>"}) == "Ada Lovelace <ada@example.org>"
    assert with_meta({"Maintainer-email": "Cleo <c@example.org>", "Author-email": "Ada <ada@example.org>"}) == "Cleo <c@example.org>"
    assert with_meta({}) == "blendsynth"


def test_the_development_guide_says_what_an_option_needs_for_blenders_panel_and_names_every_module_of_the_add_on():
    with open(os.path.join(ROOT, "docs", "development.md")) as f:
        guide = f.read()
    adding = guide.split("## Adding an option", 1)[1].split("\n## ", 1)[0]
    for needed in ("label=", "tooltip=", "limits=", "choice_words=", "FIXED_IN_BLENDER", "tests/test_blender_words.py"):
        assert needed in adding, needed
    modules = sorted(f for f in os.listdir(os.path.join(ROOT, "src", "blendsynth", "hosts", "blender")) if f.endswith(".py"))
    assert [m for m in modules if m != "__init__.py" and m not in guide] == []


def test_every_module_level_function_of_the_add_on_is_called_somewhere_in_the_package():
    import ast
    import re

    folder = os.path.join(ROOT, "src", "blendsynth")
    sources = {}
    for here, _, names in os.walk(folder):
        for n in names:
            if n.endswith(".py"):
                with open(os.path.join(here, n)) as f:
                    sources[os.path.join(here, n)] = f.read()
    from collections import Counter

    # every name but a def's and a method's on self (live's own sculpt_objects is no use of scene_io's)
    words = Counter(w for t in sources.values() for w in re.findall(r"(?<!self\.)(?<!def )\b\w+", t))
    addon = os.path.join(folder, "hosts", "blender")
    unused = []
    for path, text in sources.items():
        if os.path.dirname(path) != addon:
            continue
        for node in ast.parse(text).body:
            if isinstance(node, ast.FunctionDef) and not words[node.name]:
                unused.append(f"{os.path.basename(path)}:{node.name}")
    assert unused == []


@pytest.mark.slow
@needs_bpy
def test_gradual_blends_and_the_sizes_have_an_inf_toggle_beside_their_field_that_sets_them_to_inf(tmp_path):
    seen = _bpy_step(tmp_path, "inf", {})
    names = ["transition_cost", "compare_positions_above", "keep_sculpt_above"]
    assert [t[0] for t in seen["toggles"]] == [f"{n}_inf" for n in names]
    assert all(t[1] == "inf" and "_" not in t[2] for t in seen["toggles"]), seen["toggles"]
    assert seen["off"] == [1.0, 1.0, 0.5] and seen["on"] == ["inf", "inf", "inf"]


@pytest.mark.slow
@needs_bpy
def test_live_says_once_in_the_panel_that_the_deleted_sculpt_is_gone(tmp_path):
    seen = _bpy_step(tmp_path, "gone", {"sculpt": os.path.join(SAMPLES, "sculpt.usdc"), "training_dir": _library(tmp_path)})
    line = "the sculpt 'Face' was deleted or is no longer the Sculpt; choose the sculpt and turn live on again"
    assert seen["panel"] == [f"Live failed: {line}", "ERROR"], seen
