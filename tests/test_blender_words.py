"""The artist's seat in words and edges (issue 40's findings 7 and 9): every option has an artist's
label, tooltip and range as data (the panel's limits, the command line's check); Blender's error
lines name what the artist chose; the panel shows live's state and a legend no click edits; the
extension command's bad --output is one line; the manifest's Blender bound; register twice."""

from __future__ import annotations

import importlib.util
import math
import os
import tempfile
import tomllib
from types import SimpleNamespace

import pytest

from blender_helpers import bpy_spec_step, needs_bpy
from blendsynth.options import JobOptions, RunFlags, SynthOptions, specs
from blendsynth.palette import character_colour
from usd_helpers import ROOT, SAMPLES, run_cli

STEPS = os.path.join(os.path.dirname(os.path.abspath(__file__)), "bpy_words_steps.py")
CHARACTERS = ("Ada", "Bram", "Cleo", "Dov", "Esme")
#: what an artist's words never hold: a flag, an option's field name, a formula's symbol, the paper
NOT_ARTISTS_WORDS = ("--", "n_k", "paper", "_")


def _not_artists(text: str) -> list[str]:
    return [w for w in NOT_ARTISTS_WORDS if w in text]


def test_every_option_on_the_command_line_has_an_artists_label_and_tooltip_naming_no_flag_field_or_formula():
    offered = [(name, spec) for _, name, _, spec in specs() if spec.flag]
    assert len(offered) > 20
    for name, spec in offered:
        assert spec.label and spec.tooltip, f"{name}: no label or tooltip for Blender's panel"
        assert not _not_artists(spec.label) and not _not_artists(spec.tooltip), (name, _not_artists(spec.label + spec.tooltip))
        assert spec.label[0].isupper() and not spec.tooltip.endswith("."), name  # Blender adds the tooltip's full stop
    labels = [spec.label for _, spec in offered]
    assert len(set(labels)) == len(labels)  # no two options look alike in the panel


def _number_options():
    return [
        (c, name, default, spec)
        for c, name, default, spec in specs()
        if isinstance(default, (int, float)) and not isinstance(default, bool)
    ]


def test_every_number_option_has_its_range_as_data_and_that_range_is_its_check():
    for _, name, default, spec in _number_options():
        lim = spec.limits
        assert lim is not None and spec.check == lim.check, name  # the check is the data's, not a closure of its own
        assert lim.check(default) is None, name
        assert lim.check(lim.min) is None and lim.check(lim.panel_min) is None, name
        if not lim.below_max and (math.isfinite(lim.panel_max) or lim.off == math.inf):
            assert lim.check(lim.panel_max) is None, name
        step = 1 if lim.whole else max(abs(lim.min) * 1e-3, 1e-12)
        below = lim.min - step if lim.off is None or lim.off >= lim.min else (lim.off + lim.min) / 2
        assert lim.check(int(below) if lim.whole else below), (name, below)
        if math.isfinite(lim.max):
            assert lim.check(lim.max * 2 + 1 if lim.whole else lim.max * 1.5), name
        assert lim.check(True) and lim.check(float("nan")), name  # never a bool, never nan
    with pytest.raises(ValueError, match="set_size must be a whole number from 1 to 6, got 7"):
        SynthOptions(set_size=7)
    with pytest.raises(ValueError, match="texture_resolution must be 0 \\(the characters' size\\) or a whole number from 16 to 8192"):
        JobOptions(texture_resolution=8)
    with pytest.raises(ValueError, match="threads must be a whole number from 1 to 256, got 257"):
        RunFlags(threads=257)


def _work(*parts: str) -> str:
    return os.path.join(tempfile.gettempdir(), "blendsynth-k2x9", *parts)


def test_the_jobs_lines_name_the_chosen_sculpt_character_and_labels_never_the_temporary_files_or_flags():
    from blendsynth.hosts.blender.words import artist_line

    chosen = SimpleNamespace(sculpt=SimpleNamespace(name="Hero"), training_collection=SimpleNamespace(name="Library"))
    said = {
        f"{_work('sculpt.usdc')}:/Sculpt/Hero: the target does not share the topology of 'Ada': 8 points instead of 9409": (
            "the sculpt 'Hero' does not share the topology of 'Ada': 8 points instead of 9409"
        ),
        f"{_work('sculpt.usdc')}:/Sculpt/EyeL: the Mesh has no faces": "the sculpt 'Hero' (its mesh 'EyeL'): the Mesh has no faces",
        f"{_work('training', 'Ball.usdc')}:/Ball/Ball: character 'Ball' does not share the topology of 'Brick'": (
            "the training character 'Ball' of the collection 'Library' does not share the topology of 'Brick'"
        ),
        f"{_work('Hero_blendsynth.usdc')}: Blender imported no mesh from the result": "the result: Blender imported no mesh from the result",
        "--lock and --lock-mask go together: the previous result, and the region of it to keep": (
            "'Keep from result' and 'Keep mask' go together: the previous result, and the region of it to keep"
        ),
        "set_size must be a whole number from 1 to 6, got 9": "'Characters per blend' must be a whole number from 1 to 6, got 9",
        "in another metersPerUnit; pass --convert-units": "in another metersPerUnit; pass unit conversion (always on in Blender)",
        "use fewer characters, points or expressions (--expressions), smaller masks, or raise --max-memory": (
            "use fewer characters, points or expressions ('Expressions'), smaller masks, or raise the memory allowed (75% of this "
            "machine's)"
        ),
    }
    for line, want in said.items():
        assert artist_line(line, chosen) == want
    # what Publish writes beside the asset: its sculpt and characters, where the line is about their prims
    published = {
        "/pub/Hero.sculpt.usdc:/Sculpt/Hero: the target does not share the topology of 'Ada'": (
            "the sculpt 'Hero' does not share the topology of 'Ada'"
        ),
        "/pub/Hero.training/Ball.usdc:/Ball/Ball: character 'Ball' does not share the topology of 'Brick'": (
            "the training character 'Ball' of the collection 'Library' does not share the topology of 'Brick'"
        ),
    }
    for line, want in published.items():
        assert artist_line(line, chosen) == want
    # a real file the artist chose stays as it is (a training folder's file, a published asset, a file not written)
    for line in ("/studio/lib/Ada.usdc: no Mesh", "/studio/lib/x.sculpt.usdc:/Head: no faces", "/pub/Hero.sculpt.usdc: cannot write it"):
        assert artist_line(line, chosen) == line


def _bpy_step(tmp_path, step: str, spec: dict) -> dict:
    return bpy_spec_step(STEPS, tmp_path, step, spec)


def _library(tmp_path) -> str:
    import shutil

    library = tmp_path / "library"
    library.mkdir()
    for name in CHARACTERS:
        shutil.copy(os.path.join(SAMPLES, f"{name}.usdc"), library)
    return str(library)


@pytest.mark.slow
@needs_bpy
def test_the_panel_says_everything_in_the_artists_words_with_the_options_ranges_as_its_limits_live_state_and_legend_swatches(tmp_path):
    """The panels drawn (into a layout that records each call) before and after Synthesize and
    with live on, waiting and failed: no flag, field name or formula in any label or tooltip; each
    option's label, tooltip and limits are the option table's; the legend is its characters'
    names with icons of the palette's colours, no colour field."""
    seen = _bpy_step(tmp_path, "panel", {"sculpt": os.path.join(SAMPLES, "sculpt.usdc"), "training_dir": _library(tmp_path)})
    for state in ("off", "synthesized", "live_failed_drawn"):
        for call in seen[state]:
            text = call["text"] + call.get("tooltip", "")
            assert not [w for w in NOT_ARTISTS_WORDS[:3] if w in text], (state, call)  # (Blender's own names hold _: training_dir)
    by_name = {name: spec for _, name, _, spec in specs()}
    options = [c for c in seen["synthesized"] if c["kind"] == "prop" and c["name"] in by_name]
    assert len(options) == len([s for s in by_name.values() if s.flag]) - 1  # all but convert_units (Blender's job always converts)
    for call in options:
        spec = by_name[call["name"]]
        assert (call["text"], call["tooltip"]) == (spec.label, spec.tooltip)
    for name, (lo, hi, soft_lo, soft_hi) in seen["limits"].items():
        lim = by_name[name].limits
        assert lo == pytest.approx(lim.panel_min, rel=1e-6) and soft_lo == lo, name
        assert hi == pytest.approx(min(lim.panel_max, 2**31 - 1) if lim.whole else lim.panel_max, rel=1e-6), name
        assert soft_hi == pytest.approx(min(lim.slider_max or lim.panel_max, hi), rel=1e-6), name
    assert set(seen["limits"]) == {c["name"] for c in options if by_name[c["name"]].limits}
    # live's state: solving at first, then up to date and waiting, off, and failed in the artist's words
    assert seen["live_starting"] == ["Live: solving...", "TIME"]
    assert seen["live_waiting"] == ["Live: up to date, waiting for an edit of the sculpt", "REC"]
    assert seen["live_off"] == ["Live is off", "PAUSE"]
    # while live is on the sidebar is redrawn (a timer, started by the panel, ending once no scene is live)
    assert not seen["redraws_before_live"] and seen["redraws_while_live"] == [True, 0.25]
    assert seen["redraws_after_live"] is None and not seen["redraws_after_unregister"]
    assert seen["live_failed"] == ["Live failed: the sculpt 'Cube' does not share the topology of 'Ada': 8 points instead of 9409", "ERROR"]
    assert {"kind": "label", "text": seen["live_failed"][0], "icon": "ERROR", "icon_value": 0} in seen["live_failed_drawn"]
    # the legend: a label per character (no colour field to click), with an icon of its palette colour
    assert [n for n, _ in seen["legend"]] == list(CHARACTERS)
    drawn = seen["synthesized"]
    assert not any(c["kind"] == "prop" and c["name"] == "colour" for c in drawn)
    assert [c["text"] for c in drawn if c["kind"] == "label" and c["text"] in CHARACTERS] == list(CHARACTERS)
    assert len(seen["icons"]) == len(CHARACTERS)
    for k, (size, pixel, n) in enumerate(seen["icons"].values()):
        assert size == [16, 16] and n == 16 * 16 * 4
        assert pixel[:3] == pytest.approx([float(c) for c in character_colour(k)], abs=1 / 255) and pixel[3] == 1.0


@pytest.mark.slow
@needs_bpy
def test_real_failures_in_blender_name_the_sculpt_the_collections_character_and_the_panels_labels(tmp_path):
    """Synthesize (and Publish) of a cube for the sample library, a Keep-from-result without its mask, a seam
    repair of 0.5, and a collection of a cube and a sphere: one line each, naming the objects,
    collection and labels, never blendsynth's temporary files, flags or option fields."""
    spec = {
        "sculpt": os.path.join(SAMPLES, "sculpt.usdc"),
        "training_dir": _library(tmp_path),
        "publish": str(tmp_path / "pub" / "Hero.usdc"),
    }
    seen = _bpy_step(tmp_path, "errors", spec)
    assert (
        seen["topology"]
        == seen["published_topology"]
        == ("Error: the sculpt 'Block' does not share the topology of 'Ada': 8 points instead of 9409")
    )
    assert seen["lock"] == "Error: 'Keep from result' and 'Keep mask' go together: the previous result, and the region of it to keep"
    assert seen["confidence"] == "Error: 'Seam repair' must be 0 (off) or a number from 1 to 1e+06, got 0.5"
    assert seen["collection"] == (
        "Error: the training character 'Ball' of the collection 'Library' does not share the topology of 'Brick': 482 points instead of 8"
    )
    for line in (v for k, v in seen.items() if k != "tempdir"):
        assert seen["tempdir"] not in line and "--" not in line and "\n" not in line, line


@pytest.mark.slow
@needs_bpy
def test_register_and_unregister_twice_do_what_once_does(tmp_path):
    states = _bpy_step(tmp_path, "twice", {})
    assert states["register_again"] == states["register"] == states["register_after"]
    assert states["unregister_again"] == states["unregister"] == states["before"]
    assert "BLENDSYNTH_PT_main" in states["register"]["types"] and states["register"]["scene_has_settings"]


def _blender_ext():
    """Blender 4.2's own extension tool (``blender_ext.py``, in the bpy wheel; standard library only)."""
    here = os.path.dirname(importlib.util.find_spec("bpy").origin)
    path = os.path.join(here, "4.2", "scripts", "addons_core", "bl_pkg", "cli", "blender_ext.py")
    spec = importlib.util.spec_from_file_location("blender_ext", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@needs_bpy
def test_blender_offers_the_extension_to_4_2_through_4_5_and_not_to_5_0_whose_python_differs():
    from blendsynth.hosts.blender.extension import manifest

    item = tomllib.loads(manifest("0.1.0", "LicenseRef-Proprietary", ["a-1.0-py3-none-any.whl"], "linux-x64"))
    assert item["blender_version_max"] == "5.0.0"  # exclusive: the first version it does not support
    ext = _blender_ext()

    def skipped(version):
        errors = []
        skip = ext.repository_filter_skip(
            item,
            filter_blender_version=version,
            filter_platform="linux-x64",
            filter_python_version=(3, 11, 9),
            skip_message_fn=None,
            error_fn=errors.append,
        )
        assert not errors, errors
        return skip

    assert [skipped(v) for v in ((4, 1, 1), (4, 2, 0), (4, 5, 3), (5, 0, 0), (5, 1, 0))] == [True, False, False, True, True]


@pytest.mark.slow  # the command in a subprocess
def test_an_extension_output_that_is_a_file_is_bad_usage_in_one_line_and_the_file_is_untouched(tmp_path):
    file = tmp_path / "dist"
    file.write_text("mine")
    for output in (file, file / "sub"):
        res = run_cli("blender-extension", "--output", str(output))
        errors = [l for l in res.stderr.splitlines() if "error:" in l]
        assert res.returncode == 2 and len(errors) == 1, res.stderr
        assert "internal error" not in res.stderr and "name the folder the zip is written into" in errors[0]
    assert file.read_text() == "mine" and sorted(os.listdir(tmp_path)) == ["dist"]


def _read_only_folder(tmp_path) -> str:
    """A folder this process cannot write into: a read-only one (root writes anywhere: /sys, if it refuses)."""
    folder = tmp_path / "read-only"
    folder.mkdir()
    folder.chmod(0o555)
    for candidate in (str(folder), "/sys"):
        try:
            open(os.path.join(candidate, "probe"), "xb").close()
            os.unlink(os.path.join(candidate, "probe"))
        except OSError:
            return candidate
    pytest.skip("no folder refuses this process's writes")


@pytest.mark.slow  # the command in a subprocess
def test_an_extension_output_folder_that_cannot_be_written_is_one_line_exit_1_and_no_zip(tmp_path):
    folder = _read_only_folder(tmp_path)
    before = sorted(os.listdir(folder))
    try:
        res = run_cli("blender-extension", "--output", folder)
    finally:
        (tmp_path / "read-only").chmod(0o755)
    assert res.returncode == 1 and "internal error" not in res.stderr, res.stderr
    (line,) = res.stderr.strip().splitlines()
    assert line.startswith(f"blendsynth: error: {folder}: cannot write the extension zip there (") and line.endswith(
        "); choose a folder you can write to"
    ), line
    assert sorted(os.listdir(folder)) == before


@pytest.mark.slow
@needs_bpy
def test_the_pictures_jaw_is_open_its_pose_is_baked_from_blenders_evaluated_mesh(tmp_path):
    """docs/blender_picture.py's ``baked``: the posed copy's vertices are the shape key's at 1 (what
    Blender's depsgraph shows), with no shape keys left for Workbench to ignore."""
    seen = _bpy_step(tmp_path, "bake", {"script": os.path.join(ROOT, "docs", "blender_picture.py")})
    assert seen["keys"] is None and seen["vertices"] == seen["key_points"] != seen["basis_points"]
    assert seen["active_colour"] == "shown"
