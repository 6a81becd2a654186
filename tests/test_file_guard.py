"""One guard for every file a job reads or writes, and every write checked: textures, reports and
logs hold to what a farm expects of a stage (nothing read is ever written; a full disk is one line
naming the file, and the previous results stay exactly as they were)."""

from __future__ import annotations

import json
import os
import subprocess
import sys

from pathlib import Path

import numpy as np
import pytest

from blendsynth.images import oiio
from blendsynth.outputs import MANIFEST, file_stems
from test_output_safety import snapshot
from usd_helpers import SAMPLES, run_cli, textured_character

SCULPT = os.path.join(SAMPLES, "sculpt.usdc")
TONES = {"Ada": (0.87, 0.68, 0.58), "Bram": (0.55, 0.38, 0.29), "Cleo": (0.95, 0.80, 0.72)}


def textured(folder, udim=False):
    """Three textured characters in ``folder`` (their maps in ``folder/tex``)."""
    return [
        textured_character(os.path.join(SAMPLES, f"{n}.usdc"), str(folder / f"{n}.usda"), tone, seed=i, udim=udim)
        for i, (n, tone) in enumerate(TONES.items())
    ]


def synth(training, output, *extra, env=None):
    args = ["synth", "--target", SCULPT, "--training", *training, "--output", str(output), "--quiet", *extra]
    if env is None:
        return run_cli(*args)
    return subprocess.run([sys.executable, "-m", "blendsynth", *args], capture_output=True, text=True, env=env)


def one_error(res) -> str:
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("blendsynth: error: "), res.stderr
    return lines[0]


def test_mesh_paths_that_would_share_a_file_name_get_names_of_their_own():
    stems = file_stems(["Head/Skin", "Head_Skin", "Body", "Eyes/L"])
    assert len(set(stems)) == 4 and stems[2:] == ["Body", "Eyes_L"]
    assert stems[0].startswith("Head_Skin-") and stems[1].startswith("Head_Skin-")
    assert file_stems(["Head/Skin", "Head_Skin", "Body", "Eyes/L"]) == stems  # the same names every run


def test_a_truncated_png_is_caught_where_its_writer_said_nothing(tmp_path):
    path = tmp_path / "m.png"
    w = oiio.RowWriter(str(path), 64, 64, 3, "uint8")
    w.write(0, 64, np.random.default_rng(0).random((64, 64, 3)).astype(np.float32))
    w.close()
    oiio.verify_written(str(path), 64, 64, 3)  # whole: no error
    path.write_bytes(path.read_bytes()[:-20])
    with pytest.raises(oiio.OutputError, match=r"m.png: cannot be written \(its .* chunk is cut short"):
        oiio.verify_written(str(path), 64, 64, 3)
    whole = tmp_path / "whole.png"
    oiio.write_image(str(whole), np.zeros((64, 64, 3), np.float32), ["R", "G", "B"], bits="uint8")
    with pytest.raises(oiio.OutputError, match="reads back as 64x64x3, not 64x32x3"):
        oiio.verify_written(str(whole), 64, 32, 3)


@pytest.fixture(scope="module")
def chars(tmp_path_factory):
    folder = tmp_path_factory.mktemp("chars")
    return folder, textured(folder)


@pytest.mark.slow
def test_no_output_may_be_a_file_the_job_reads_and_each_refusal_names_both(chars, tmp_path):
    folder, training = chars
    mask = folder / "mask.png"
    oiio.write_image(str(mask), np.ones((16, 16, 1), np.float32), ["Y"], bits="uint8")
    before = snapshot(folder)
    texture = folder / "tex" / "Ada_diffuseColor.png"
    out = tmp_path / "out" / "New.usdc"
    cases = [
        (["--report", str(texture)], f"{texture}: the --report file would overwrite an input texture, Ada's diffuseColor map"),
        (["--region-mask", str(mask), "--region-character", "Ada", "--report", str(mask)], "would overwrite an input, the region mask"),
        (["--report", str(tmp_path / "out" / "New_textures" / "r.json")], "the textures folder holds"),
    ]
    for extra, words in cases:
        res = synth(training, out, *extra)
        assert res.returncode == 1 and words in one_error(res), (extra, res.stderr)
        assert not (tmp_path / "out").exists()
    link = tmp_path / "cleo.log"
    link.symlink_to(training[2])
    for extra in (["--log-file", str(link)], ["--region-mask", str(mask), "--region-character", "Ada", "--log-file", str(mask)]):
        res = synth(training, out, *extra)
        assert res.returncode == 2 and "argument --log-file" in res.stderr, (extra, res.stderr)
    assert snapshot(folder) == before and not (tmp_path / "out").exists()


@pytest.mark.slow
def test_a_result_trained_on_is_never_overwritten_through_its_textures_folder(chars, tmp_path):
    folder, training = chars
    prev = tmp_path / "prev"
    assert synth(training, prev / "A.usdc").returncode == 0
    kept = snapshot(prev)
    res = synth([str(prev / "A.usdc"), *training[1:]], prev / "A.usda")
    line = one_error(res)
    assert res.returncode == 1 and f"{prev / 'A_textures'}: the textures folder holds {prev / 'A_textures'}" in line, line
    assert "an input texture, A's" in line and snapshot(prev) == kept and not (prev / "A.usda").exists()


@pytest.mark.slow
def test_a_textures_folder_that_is_a_link_is_refused_like_a_link_on_the_output_folder(chars, tmp_path):
    folder, training = chars
    elsewhere = tmp_path / "anywhere"
    elsewhere.mkdir()
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / "New_textures").symlink_to(elsewhere)
    res = synth(training, tmp_path / "out" / "New.usdc")
    assert res.returncode == 1 and "the textures folder is a link" in one_error(res)
    assert os.listdir(elsewhere) == [] and not (tmp_path / "out" / "New.usdc").exists()


@pytest.mark.slow
def test_a_rerun_with_fewer_tiles_removes_only_the_stale_tiles_blendsynth_wrote(tmp_path):
    (tmp_path / "c").mkdir()
    training = textured(tmp_path / "c", udim=True)
    out = tmp_path / "out" / "New.usdc"
    assert synth(training, out).returncode == 0
    textures = tmp_path / "out" / "New_textures"
    listing = json.loads((textures / MANIFEST).read_text())["files"]
    assert "Face_diffuse.1002.png" in listing
    for f in (tmp_path / "c" / "tex").glob("*.1002.*"):  # the characters lose their second tile
        f.unlink()
    mine = textures / "notes.txt"
    mine.write_text("the lighter's notes")
    edited = textures / "Face_normal.1002.png"
    edited.write_bytes(edited.read_bytes() + b"touched up")  # changed since blendsynth wrote it
    assert synth(training, out).returncode == 0
    left = sorted(f for f in os.listdir(textures) if not f.startswith("."))
    assert "Face_diffuse.1002.png" not in left and "Face_roughness.1002.exr" not in left  # stale: gone with the commit
    assert "Face_diffuse.1001.png" in left and mine.read_text() == "the lighter's notes" and edited.exists()


@pytest.mark.slow
def test_two_recipe_outputs_that_would_share_a_textures_folder_are_refused(tmp_path):
    from test_plugin_and_recipes import write_recipe_stage

    recipe = tmp_path / "recipes.usda"
    chars = ["/Chars/Ada", "/Chars/Bram", "/Chars/Third"]
    write_recipe_stage(recipe, [("One", chars, "./A.usdc"), ("Two", chars, "./A.usda")])
    res = run_cli("convert", str(recipe), "--quiet")
    lines = res.stderr.strip().splitlines()
    assert res.returncode == 1 and len(lines) == 2 and all("the textures folder of 2 recipes' outputs" in ln for ln in lines), res.stderr
    assert not (tmp_path / "A.usdc").exists() and not (tmp_path / "A.usda").exists()
    from blendsynth.hosts.batch import collect_tasks

    tasks, failures = collect_tasks([str(recipe)])
    assert tasks == [] and len(failures) == 1 and f"{tmp_path / 'A_textures'}: the textures folder of 2 recipes" in failures[0]


@pytest.mark.slow
def test_the_plans_count_each_recipe_a_shared_textures_folder_refuses(tmp_path):
    from test_plugin_and_recipes import write_recipe_stage

    chars = ["/Chars/Ada", "/Chars/Bram", "/Chars/Third"]
    write_recipe_stage(tmp_path / "r1.usda", [("One", chars, "./out/A.usdc")])
    write_recipe_stage(tmp_path / "r2.usda", [("Two", chars, "./out/A.usda"), ("Three", chars, "./out/C.usdc")])
    res = run_cli("batch", str(tmp_path / "r1.usda"), str(tmp_path / "r2.usda"), "--workers", "1", "--plan")
    line = one_error(res)  # one line names both recipes ...
    assert res.returncode == 1 and "r1.usda:/One -> " in line and "r2.usda:/Two -> " in line, res.stderr
    assert "batch: 1 recipe(s) to convert, 2 refused;" in res.stdout, res.stdout  # ... and both are counted
    write_recipe_stage(
        tmp_path / "r3.usda", [("One", chars, "./out/A.usdc"), ("Two", chars, "./out/A.usda"), ("Three", chars, "./out/C.usdc")]
    )
    res = run_cli("convert", str(tmp_path / "r3.usda"), "--plan")
    assert res.returncode == 1 and len(res.stderr.strip().splitlines()) == 2, res.stderr
    assert "convert: 1 recipe(s), 2 refused;" in res.stdout, res.stdout
    assert not (tmp_path / "out").exists()


# -- a real full disk ------------------------------------------------------------------------------


@pytest.fixture
def small_disk(tmp_path):
    """A 24 MB tmpfs at ``tmp_path/disk`` (root only; skipped where mounting is not permitted)."""
    disk = tmp_path / "disk"
    disk.mkdir()
    res = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=24m", "tmpfs", str(disk)], capture_output=True, text=True)
    if res.returncode != 0:
        pytest.skip(f"cannot mount a small tmpfs to fill here ({res.stderr.strip() or 'mount failed'})")
    yield disk
    subprocess.run(["umount", "-l", str(disk)], check=False)


def fill(disk, leave: int) -> None:
    """Leave only about ``leave`` bytes free on ``disk`` (none at all for 0)."""
    st = os.statvfs(disk)
    free = st.f_bavail * st.f_frsize
    fd = os.open(disk / "filler", os.O_WRONLY | os.O_CREAT | os.O_APPEND)
    try:
        os.write(fd, b"\0" * max(0, free - leave))
        while not leave:
            os.write(fd, b"\0" * 4096)
    except OSError:
        pass  # full
    finally:
        os.close(fd)


def pages(nbytes: int) -> int:
    return -(-nbytes // 4096) * 4096


@pytest.fixture
def measured(chars, tmp_path):
    """The files of the job the full-disk tests run (written on an ordinary disk): {kind: bytes on a tmpfs}."""
    _, training = chars
    out = tmp_path / "m" / "New.usdc"
    res = synth(
        training, out, "--preview", str(tmp_path / "m" / "p"), "--report", str(tmp_path / "m" / "r.json"), "--texture-resolution", "48"
    )
    assert res.returncode == 0, res.stderr
    m = tmp_path / "m"
    maps = sum(pages(f.stat().st_size) for f in (m / "New_textures").iterdir() if not f.name.startswith("."))
    return {"maps": maps, "stage": pages(out.stat().st_size), "previews": sum(pages(f.stat().st_size) for f in (m / "p").iterdir())}


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["maps", "stage", "previews"])
def test_a_disk_that_fills_while_outputs_are_written_names_the_file_and_keeps_the_previous_set(chars, small_disk, measured, kind):
    """The run's private folder (TMPDIR) on the full disk: each kind of file is the one that does not fit
    (a map: a PNG whose writer reported no error; one page is left for Python's own probe of TMPDIR)."""
    _, training = chars
    out = small_disk.parent / "out"
    args = ["--preview", str(out / "p"), "--report", str(out / "r.json")]
    assert synth(training, out / "New.usdc", *args).returncode == 0  # the previous set
    before = snapshot(out)
    (small_disk / "tmp").mkdir()
    env = dict(os.environ, TMPDIR=str(small_disk / "tmp"))
    room = {"maps": 4096, "stage": measured["maps"] + 64 * 1024, "previews": measured["maps"] + measured["stage"] + 4096}[kind]
    fill(small_disk, room)
    res = synth(training, out / "New.usdc", *args, "--texture-resolution", "48", env=env)
    line = one_error(res)
    where = {"maps": out / "New_textures", "stage": out / "New.usdc", "previews": out / "p"}[kind]
    assert res.returncode == 1 and line.startswith(f"blendsynth: error: {where}") and ("No space left" in line or "disk full" in line), line
    assert line.endswith("previous outputs kept"), line  # and says the previous set is intact, whichever file it was
    assert "blendsynth-run-" not in line  # the file the user named, never the private one
    assert snapshot(out) == before


@pytest.mark.slow
@pytest.mark.parametrize("full", ["report", "everything", "first run"])
def test_a_destination_disk_that_fills_during_the_commit_names_the_file_and_keeps_the_previous_set(chars, small_disk, measured, full):
    """The destinations on the full disk (the report alone, or every output; or every output of a first
    run, with no previous set): the copy beside the destination fails, named, nothing is renamed into
    place, and no folder the commit made (the textures folder, the previews') is left behind."""
    _, training = chars
    out = small_disk / "out" if full != "report" else small_disk.parent / "out"
    report = small_disk / "r.json"
    args = ["--preview", str(out / "p"), "--report", str(report)]
    if full == "first run":
        out.mkdir()
        before = snapshot(out), None
    else:
        assert synth(training, out / "New.usdc", *args).returncode == 0
        before = snapshot(out), report.read_bytes()
    fill(small_disk, measured["stage"] + 2 * 4096 if full == "first run" else 0)  # first run: the stage and report fit, not the maps
    res = synth(training, out / "New.usdc", *args, "--texture-resolution", "48")
    line = one_error(res)
    named = report if full == "report" else out
    assert res.returncode == 1 and line.startswith(f"blendsynth: error: {named}") and "No space left on device" in line, line
    assert line.endswith("previous outputs kept"), line
    assert "an output:" not in line and (snapshot(out), report.read_bytes() if report.exists() else None) == before
    if full == "first run":
        assert os.listdir(out) == [], "a folder the failed commit made was left behind"


# -- the review's defects: hard links, a full log disk, overlays, folders, standalone pictures ------------------


def sha256s(folder) -> dict:
    import hashlib

    return {str(p): hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(folder.rglob("*")) if p.is_file()}


@pytest.mark.slow
def test_a_log_file_hard_linked_to_an_input_is_refused_naming_both(chars, tmp_path):
    folder, training = chars
    before = sha256s(folder)
    out = tmp_path / "o" / "N.usdc"
    for target in (training[2], str(folder / "tex" / "Ada_diffuseColor.png")):
        hard = tmp_path / "hard.log"
        os.link(target, hard)
        res = synth(training, out, "--log-file", str(hard), "--textures", "off")
        errors = [ln for ln in res.stderr.splitlines() if "error:" in ln]
        assert res.returncode == 2 and len(errors) == 1, res.stderr
        assert "hard.log" in errors[0] and os.path.realpath(target) in errors[0], errors[0]
        hard.unlink()
    assert sha256s(folder) == before and not (tmp_path / "o").exists()


@pytest.mark.slow
def test_a_log_file_on_a_full_disk_is_one_line_and_the_previous_outputs_stay(chars, small_disk, tmp_path):
    _, training = chars
    out = tmp_path / "out" / "N.usdc"
    assert synth(training, out, "--textures", "off").returncode == 0  # the previous result
    before = sha256s(tmp_path / "out")
    fill(small_disk, 0)
    log = small_disk / "x.log"
    res = synth(training, out, "--textures", "off", "--log-file", str(log))
    line = one_error(res)
    assert res.returncode == 1 and line.startswith(f"blendsynth: error: {log}: the --log-file file cannot be written (No space left"), line
    assert line.endswith("nothing written, previous outputs kept") and "Traceback" not in res.stderr, line
    assert sha256s(tmp_path / "out") == before


def renamed_map(stage, old: str, new: str) -> None:
    """The character ``stage`` (.usda) reads its map ``tex/old`` as ``tex/new`` instead."""
    tex = os.path.join(os.path.dirname(stage), "tex")
    os.rename(os.path.join(tex, old), os.path.join(tex, new))
    with open(stage) as f:
        text = f.read()
    assert old in text
    with open(stage, "w") as f:
        f.write(text.replace(old, new))


@pytest.mark.slow
def test_standalone_preview_and_bake_never_write_over_a_training_characters_texture(tmp_path):
    (tmp_path / "c").mkdir()
    training = textured(tmp_path / "c")
    renamed_map(training[0], "Ada_diffuseColor.png", "composition.png")  # a preview's name
    renamed_map(training[1], "Bram_diffuseColor.png", "Face_dominant.png")  # a bake's name
    result = tmp_path / "R.usdc"
    assert synth(training, result, "--textures", "off").returncode == 0
    before = sha256s(tmp_path / "c")
    tex = tmp_path / "c" / "tex"
    for command, clash in (("preview", "composition.png"), ("bake", "Face_dominant.png")):
        res = run_cli(command, str(result), "--out", str(tex), "--quiet")
        line = one_error(res)
        assert res.returncode == 1 and str(tex / clash) in line and "would overwrite" in line, line
        assert "read through the result's provenance" in line, line
    assert sha256s(tmp_path / "c") == before


@pytest.mark.slow
def test_an_overlay_that_is_a_link_to_an_input_crate_file_is_refused_as_an_input(chars, tmp_path):
    _, training = chars
    link = tmp_path / "bl.usda"
    link.symlink_to(SCULPT)  # a .usda name for a .usdc file the job reads
    before = sha256s(Path(SAMPLES))
    res = synth(training, tmp_path / "o" / "N.usdc", "--overlay", str(link), "--textures", "off")
    line = one_error(res)
    assert res.returncode == 1 and f"{link} (really {SCULPT})" in line and "would overwrite an input" in line, line
    assert sha256s(Path(SAMPLES)) == before and not (tmp_path / "o").exists()


@pytest.mark.slow
def test_a_recipe_output_inside_another_recipes_textures_folder_is_refused_in_convert_batch_and_plans(tmp_path):
    from test_plugin_and_recipes import write_recipe_stage

    recipe = tmp_path / "recipes.usda"
    chars = ["/Chars/Ada", "/Chars/Bram", "/Chars/Third"]
    write_recipe_stage(recipe, [("One", chars, "./ob/A.usdc"), ("Two", chars, "./ob/A_textures/B.usdc")])
    words = f"{tmp_path / 'ob' / 'A_textures' / 'B.usdc'}: the output of "
    for extra in ([], ["--plan"]):
        res = run_cli("convert", str(recipe), "--quiet", *extra)
        errors = [ln for ln in res.stderr.strip().splitlines() if "error" in ln]
        assert res.returncode == 1 and len(errors) == 1 and words in errors[0] and "/One" in errors[0] and "/Two" in errors[0], res.stderr
    assert not (tmp_path / "ob" / "A_textures" / "B.usdc").exists()
    res = run_cli("batch", str(recipe), "--plan")
    assert res.returncode == 1 and "1 refused" in res.stdout and words in res.stdout + res.stderr, (res.stdout, res.stderr)


@pytest.mark.slow
def test_bake_and_preview_files_that_would_overwrite_an_input_are_refused_before_any_work_and_by_the_plan(tmp_path):
    (tmp_path / "c").mkdir()
    training = textured(tmp_path / "c")
    renamed_map(training[0], "Ada_diffuseColor.png", "Face_dominant.png")  # what a bake of the mesh Face is called
    renamed_map(training[1], "Bram_diffuseColor.png", "composition.png")
    tex = tmp_path / "c" / "tex"
    before = sha256s(tmp_path / "c")
    out = tmp_path / "o" / "N.usdc"
    for flag, clash in (("--bake", "Face_dominant.png"), ("--preview", "composition.png")):
        for plan in ([], ["--plan"]):
            res = synth(training, out, flag, str(tex), "--textures", "off", *plan)
            line = one_error(res)
            assert res.returncode == 1 and f"{tex / clash}: the {flag} file {clash} would overwrite an input texture" in line, line
            assert "compose" not in res.stderr  # refused before the work
    assert sha256s(tmp_path / "c") == before and not (tmp_path / "o").exists()
    ok = tmp_path / "ok"
    assert synth(training, out, "--bake", str(ok / "b"), "--preview", str(ok / "p"), "--textures", "off").returncode == 0
    from blendsynth.outputs import PREVIEW_FILES

    assert set(os.listdir(ok / "p")) <= set(PREVIEW_FILES) and sorted(os.listdir(ok / "b")) == [
        "Face_dominant.png",
        "Face_maps.exr",
        "Face_residual.png",
    ]
