"""Skin textures on the stage: read from the characters' UsdPreviewSurface materials, composed by
the job's weights, written beside the result in the characters' formats and bound to it."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest
from pxr import Usd, UsdShade

from blendsynth.images import oiio
from usd_helpers import SAMPLES, run_cli, textured_character

pytestmark = pytest.mark.slow  # whole commands on textured characters

TONES = {
    "Ada": (0.87, 0.68, 0.58),
    "Bram": (0.55, 0.38, 0.29),
    "Cleo": (0.95, 0.80, 0.72),
    "Dov": (0.70, 0.52, 0.40),
    "Esme": (0.40, 0.27, 0.20),
}
SCULPT = os.path.join(SAMPLES, "sculpt.usdc")


def characters(folder, **kw):
    out = []
    for i, (name, tone) in enumerate(TONES.items()):
        each = kw.get(name, {}) if all(isinstance(v, dict) for v in kw.values()) and kw else kw
        out.append(textured_character(os.path.join(SAMPLES, f"{name}.usdc"), str(folder / f"{name}.usda"), tone, seed=i, **each))
    return out


def maps_in(folder):
    """The maps in a textures folder (not the hidden list of what blendsynth wrote there)."""
    return sorted(f for f in os.listdir(folder) if not f.startswith("."))


def bound_maps(result):
    stage = Usd.Stage.Open(str(result))
    mesh = stage.GetPrimAtPath(f"{stage.GetDefaultPrim().GetPath()}/Face")
    material, _ = UsdShade.MaterialBindingAPI(mesh).ComputeBoundMaterial()
    surface = material.ComputeSurfaceSource()[0]
    files = {}
    for name in ("diffuseColor", "normal", "roughness"):
        src = surface.GetInput(name).GetConnectedSources()[0]
        tex = UsdShade.Shader(src[0].source.GetPrim()) if src else None
        if tex is not None:
            files[name] = (tex.GetInput("file").Get(), tex.GetInput("sourceColorSpace").Get())
    return files


def test_the_result_wears_textures_composed_from_the_characters_in_their_formats_and_validates(tmp_path):
    training = characters(tmp_path)
    out = tmp_path / "out" / "New.usdc"
    r = run_cli("synth", "--target", SCULPT, "--training", *training, "--output", str(out), "--report", str(tmp_path / "r.json"))
    assert r.returncode == 0, r.stderr
    folder = tmp_path / "out" / "New_textures"
    assert maps_in(folder) == ["Face_diffuse.png", "Face_normal.png", "Face_roughness.exr"]
    for name, fmt, channels in (("Face_diffuse.png", "uint8", 3), ("Face_normal.png", "uint8", 3), ("Face_roughness.exr", "half", 1)):
        rows = oiio.ImageRows(str(folder / name))
        assert (rows.width, rows.height, rows.channels, rows.format) == (64, 64, channels, fmt)
        rows.close()
    files = bound_maps(out)
    assert files["diffuseColor"][0].path == "./New_textures/Face_diffuse.png" and files["normal"][1] == "raw"
    assert os.path.isfile(files["diffuseColor"][0].resolvedPath)
    normals = oiio.read_image(str(folder / "Face_normal.png"))[0] * 2 - 1
    assert np.abs(np.linalg.norm(normals, axis=2) - 1).max() < 0.02  # normals stay normals (8 bits)
    report = json.loads((tmp_path / "r.json").read_text())
    assert any(f.endswith("New_textures/Face_diffuse.png") for f in report["written"]["files"])
    v = run_cli("validate", str(out))
    assert v.returncode == 0, v.stdout + v.stderr


def test_a_sculpt_that_is_a_training_character_gets_that_characters_skin(tmp_path):
    training = characters(tmp_path)
    out = tmp_path / "Ada_again.usdc"
    r = run_cli("synth", "--target", training[0], "--training", *training, "--output", str(out), "--quiet")
    assert r.returncode == 0, r.stderr
    got = oiio.read_image(str(tmp_path / "Ada_again_textures" / "Face_diffuse.png"))[0]
    ada = oiio.read_image(str(tmp_path / "tex" / "Ada_diffuseColor.png"))[0]
    assert np.abs(got - ada).max() <= 2.5 / 255


def test_textures_off_or_characters_without_materials_write_none(tmp_path):
    training = characters(tmp_path)
    out = tmp_path / "off.usdc"
    assert (
        run_cli("synth", "--target", SCULPT, "--training", *training, "--output", str(out), "--textures", "off", "--quiet").returncode == 0
    )
    assert not (tmp_path / "off_textures").exists()
    assert not Usd.Stage.Open(str(out)).GetPrimAtPath("/off/Looks")
    plain = tmp_path / "plain.usdc"
    assert (
        run_cli(
            "synth",
            "--target",
            SCULPT,
            "--training",
            *[os.path.join(SAMPLES, f"{n}.usdc") for n in TONES],
            "--output",
            str(plain),
            "--quiet",
        ).returncode
        == 0
    )
    assert not (tmp_path / "plain_textures").exists()


def test_a_map_some_characters_lack_is_composed_from_the_others_and_a_missing_file_is_a_warning(tmp_path):
    training = characters(tmp_path, Ada={}, Bram={"maps": ("diffuseColor",)}, Cleo={}, Dov={"missing_file": True}, Esme={})
    out = tmp_path / "New.usdc"
    r = run_cli("synth", "--target", SCULPT, "--training", *training, "--output", str(out), "--report", str(tmp_path / "r.json"))
    assert r.returncode == 0, r.stderr
    report = json.loads((tmp_path / "r.json").read_text())
    assert any("Bram" in n and "no normal texture" in n and "composed from the others" in n for n in report["notes"])
    assert any("Dov.usda" in w and "does not exist" in w and "Dov is left out" in w for w in report["warnings"])
    assert maps_in(tmp_path / "New_textures") == ["Face_diffuse.png", "Face_normal.png", "Face_roughness.exr"]
    strict = tmp_path / "strict.usdc"
    r = run_cli("synth", "--target", SCULPT, "--training", *training, "--output", str(strict), "--strict")
    assert r.returncode == 1 and "--strict" in r.stderr  # (the sample stages' own warning comes first)
    assert not strict.exists() and not (tmp_path / "strict_textures").exists()


def test_udim_tiles_are_composed_tile_by_tile_and_a_resolution_can_be_chosen(tmp_path):
    training = characters(tmp_path, udim=True)
    out = tmp_path / "New.usdc"
    r = run_cli("synth", "--target", SCULPT, "--training", *training, "--output", str(out), "--texture-resolution", "32", "--quiet")
    assert r.returncode == 0, r.stderr
    made = maps_in(tmp_path / "New_textures")
    assert "Face_diffuse.1001.png" in made and "Face_diffuse.1002.png" in made and len(made) == 6
    assert oiio.image_header(str(tmp_path / "New_textures" / "Face_diffuse.1001.png"))[:2] == (32, 32)
    assert bound_maps(out)["diffuseColor"][0].path == "./New_textures/Face_diffuse.<UDIM>.png"


def test_an_unreadable_texture_is_a_warning_and_a_bad_resolution_is_bad_usage(tmp_path):
    training = characters(tmp_path)
    (tmp_path / "tex" / "Cleo_diffuseColor.png").write_bytes(b"not a png at all")
    out = tmp_path / "New.usdc"
    r = run_cli("synth", "--target", SCULPT, "--training", *training, "--output", str(out))
    assert r.returncode == 0 and "Cleo is left out of that map" in r.stderr
    r = run_cli("synth", "--target", SCULPT, "--training", *training, "--output", str(tmp_path / "x.usdc"), "--texture-resolution", "8")
    assert r.returncode == 2 and "--texture-resolution" in r.stderr and len(r.stderr.strip().splitlines()) <= 2


def test_a_png_texture_cut_short_is_a_warning_known_at_the_plan_and_its_character_is_left_out(tmp_path):
    training = characters(tmp_path)
    png = tmp_path / "tex" / "Cleo_normal.png"
    png.write_bytes(png.read_bytes()[:5000])  # (head -c 5000: its header reads, its rows end early)
    warning = f"the normal texture {png} cannot be read (its IDAT chunk is cut short); Cleo is left out of that map"
    out = tmp_path / "out" / "New.usdc"
    args = ("synth", "--target", SCULPT, "--training", *training, "--output", str(out))
    plan = run_cli(*args, "--plan")
    assert plan.returncode == 0 and warning in plan.stdout, plan.stdout
    r = run_cli(*args)
    assert r.returncode == 0 and warning in r.stderr and "libpng" not in r.stderr, r.stderr
    assert maps_in(tmp_path / "out" / "New_textures") == ["Face_diffuse.png", "Face_normal.png", "Face_roughness.exr"]
    assert run_cli("validate", str(out)).returncode == 0
    strict = run_cli(*args[:-1], str(tmp_path / "strict" / "New.usdc"), "--strict", "--quiet")
    lines = strict.stderr.strip().splitlines()  # (the samples' own warning, jawOpen/half missing from Dov, and Cleo's)
    assert strict.returncode == 1 and len(lines) == 1 and lines[0].startswith("blendsynth: error: --strict: 2 warning(s)"), strict.stderr
    assert not (tmp_path / "strict").exists()


def test_an_exr_texture_that_breaks_off_half_way_fails_the_job_in_one_line_naming_its_character_and_writes_nothing(tmp_path):
    training = characters(tmp_path)
    exr = tmp_path / "tex" / "Bram_roughness.exr"
    exr.write_bytes(exr.read_bytes()[: exr.stat().st_size // 2])  # its header reads; its rows end early
    out = tmp_path / "out" / "New.usdc"
    r = run_cli("synth", "--target", SCULPT, "--training", *training, "--output", str(out), "--quiet")
    assert r.returncode == 1 and not (tmp_path / "out").exists()
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"blendsynth: error: {exr}: Bram's roughness map cannot be read (rows "), r.stderr
    assert lines[0].endswith("; fix the file, or remove it to leave Bram out of that map"), r.stderr


def test_previews_show_the_skins_and_find_the_characters_from_any_folder(tmp_path):
    training = characters(tmp_path)
    out = tmp_path / "out" / "New.usdc"
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    r = run_cli(
        "synth",
        "--target",
        SCULPT,
        "--training",
        *training,
        "--output",
        str(out),
        "--preview",
        str(tmp_path / "prev"),
        "--report",
        str(tmp_path / "r.json"),
        "--quiet",
        cwd=str(elsewhere),
    )
    assert r.returncode == 0, r.stderr
    report = json.loads((tmp_path / "r.json").read_text())
    assert not [w for w in report["warnings"] if "left out of the previews" in w or "is not shown" in w]
    sheet = oiio.read_image(str(tmp_path / "prev" / "contact_sheet.png"))[0]
    cell = sheet.shape[1] // 7  # sculpt, result and five characters
    top = 24
    result = sheet[top : top + cell, cell : 2 * cell, :3]
    sculpt = sheet[top : top + cell, :cell, :3]
    drawn = lambda img: img[np.abs(img - img[2, 2]).sum(axis=2) > 0.05]  # noqa: E731  (not the background)
    assert np.abs(drawn(result).mean(axis=0) - drawn(sculpt).mean(axis=0)).max() > 0.1  # skin, not clay


def _nan_roughness(tmp_path, name="Bram", at=(40, 10), value=np.nan):
    """The five characters, ``name``'s roughness (a half EXR) with a NaN (or ``value``) texel at ``at`` (row, column)."""
    from usd_helpers import skin_maps

    diffuse, normal, rough = skin_maps(TONES[name], 64, seed=list(TONES).index(name))
    rough = rough.copy()
    rough[at] = value
    return characters(tmp_path, **{n: ({"pixels": (diffuse, normal, rough)} if n == name else {}) for n in TONES})


def test_an_inf_texel_in_a_characters_map_is_refused_in_one_line_naming_it_and_nothing_is_written(tmp_path):
    training = _nan_roughness(tmp_path, value=np.inf)  # (blended, inf - inf made numpy warn "invalid value")
    out = tmp_path / "out" / "New.usdc"
    r = run_cli("synth", "--target", SCULPT, "--training", *training, "--output", str(out))
    exr = tmp_path / "tex" / "Bram_roughness.exr"
    errors = [line for line in r.stderr.splitlines() if "error" in line]
    assert r.returncode == 1 and errors == [
        f"blendsynth: error: {exr}: Bram's roughness map has texels that are not finite or beyond +-65504 (the first at x=10, y=40); "
        "fix the file, or pass --non-finite-texels skip to leave Bram out of that map"
    ], r.stderr
    assert "RuntimeWarning" not in r.stderr and not (tmp_path / "out").exists()


def test_with_non_finite_texels_skip_that_character_is_left_out_of_that_map_and_validate_checks_the_maps(tmp_path):
    training = _nan_roughness(tmp_path)
    out = tmp_path / "New.usdc"
    args = ("synth", "--target", SCULPT, "--training", *training, "--output", str(out), "--non-finite-texels", "skip")
    r = run_cli(*args, "--report", str(tmp_path / "r.json"))
    assert r.returncode == 0, r.stderr
    warnings = json.loads((tmp_path / "r.json").read_text())["warnings"]
    assert any(
        "Bram_roughness.exr: Bram's roughness map has texels that are not finite or beyond +-65504" in w
        and "Bram is left out of that map" in w
        for w in warnings
    )
    rough = tmp_path / "New_textures" / "Face_roughness.exr"
    px, names = oiio.read_image(str(rough))
    assert np.isfinite(px).all()
    assert run_cli("validate", str(out)).returncode == 0
    strict = run_cli(*args[:-4], "--output", str(tmp_path / "strict.usdc"), "--non-finite-texels", "skip", "--strict")
    assert strict.returncode == 1 and "--strict" in strict.stderr and not (tmp_path / "strict.usdc").exists()
    px[3, 5, 0] = np.inf  # a result's map spoilt afterwards: validate fails on it
    oiio.write_image(str(rough), px, names, bits="half")
    v = run_cli("validate", str(out))
    assert v.returncode == 1 and "the roughness texture" in v.stdout and "not finite or beyond +-65504 (the first at x=5, y=3)" in v.stdout


def _huge_roughness(tmp_path, value=3e38):
    """The five characters, every texel of Bram's roughness ``value`` in a float EXR (finite, but
    beyond what a roughness map holds: the blend's pyramid overflows into NaN)."""
    training = characters(tmp_path)
    exr = tmp_path / "tex" / "Bram_roughness.exr"
    px, names = oiio.read_image(str(exr))
    oiio.write_image(str(exr), np.full_like(px, value), names)  # (float: a half file cannot hold 3e38)
    return training, exr


def test_a_huge_but_finite_texel_is_refused_as_nan_is_or_with_skip_leaves_its_character_out(tmp_path):
    training, exr = _huge_roughness(tmp_path)
    out = tmp_path / "out" / "New.usdc"
    r = run_cli("synth", "--target", SCULPT, "--training", *training, "--output", str(out))
    errors = [line for line in r.stderr.splitlines() if "error" in line]
    assert r.returncode == 1 and errors == [
        f"blendsynth: error: {exr}: Bram's roughness map has texels that are not finite or beyond +-65504 (the first at x=0, y=0); "
        "fix the file, or pass --non-finite-texels skip to leave Bram out of that map"
    ], r.stderr
    assert not (tmp_path / "out").exists()
    r = run_cli("synth", "--target", SCULPT, "--training", *training, "--output", str(out), "--non-finite-texels", "skip")
    assert r.returncode == 0 and "Bram's roughness map has texels that are not finite or beyond +-65504" in r.stderr, r.stderr
    px, _ = oiio.read_image(str(tmp_path / "out" / "New_textures" / "Face_roughness.exr"))
    assert np.isfinite(px).all() and run_cli("validate", str(out)).returncode == 0


def test_a_composed_band_that_comes_out_not_finite_fails_the_job_naming_the_map_and_nothing_is_written(tmp_path):
    """The last guard: with the inputs' range check switched off, Bram's 3e38 texels overflow the
    blend; the writer refuses the band before it is encoded."""
    training, _ = _huge_roughness(tmp_path)
    out = tmp_path / "out" / "New.usdc"
    args = ["synth", "--target", SCULPT, "--training", *training, "--output", str(out)]
    code = (
        "import sys; from blendsynth.images import oiio; oiio.MAX_TEXEL = float('inf'); "
        f"from blendsynth.cli import main; sys.exit(main({args!r}))"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    errors = [line for line in r.stderr.splitlines() if "error" in line]
    assert r.returncode == 1 and len(errors) == 1, r.stderr
    assert errors[0].startswith("blendsynth: error: Face_roughness.exr: Face's composed roughness map came out not finite"), r.stderr
    assert "from Ada, Bram, Cleo, Dov, Esme's maps; nothing is written" in errors[0], r.stderr
    assert not (tmp_path / "out").exists()


def test_a_fifo_or_a_device_as_a_texture_is_named_as_what_it_is(tmp_path):
    training = characters(tmp_path)
    fifo = tmp_path / "tex" / "Cleo_diffuseColor.png"
    fifo.unlink()
    os.mkfifo(fifo)  # never opened: a reader would wait for a writer for ever
    r = run_cli(
        "synth", "--target", SCULPT, "--training", *training, "--output", str(tmp_path / "New.usdc"), "--report", str(tmp_path / "r.json")
    )
    assert r.returncode == 0, r.stderr
    warnings = json.loads((tmp_path / "r.json").read_text())["warnings"]
    assert any(f"the diffuseColor texture {fifo} is a FIFO, not a file; Cleo is left out of that map" in w for w in warnings), warnings
    assert not any("does not exist" in w for w in warnings)


def test_a_corrupt_png_is_a_warning_naming_its_chunk_without_libpngs_own_lines(tmp_path):
    training = characters(tmp_path)
    png = tmp_path / "tex" / "Bram_diffuseColor.png"
    data = bytearray(png.read_bytes())
    data[data.index(b"IDAT") + 200] ^= 0xFF  # its header reads; its rows fail their checksum
    png.write_bytes(bytes(data))
    r = run_cli("synth", "--target", SCULPT, "--training", *training, "--output", str(tmp_path / "out" / "New.usdc"))
    assert r.returncode == 0 and "libpng" not in r.stderr, r.stderr
    assert (
        f"the diffuseColor texture {png} cannot be read (its IDAT chunk is cut short or corrupt (CRC)); Bram is left out of that map"
        in r.stderr
    ), r.stderr


def test_udim_tiles_some_characters_lack_are_noted_by_character(tmp_path):
    training = characters(tmp_path, udim=True)
    (tmp_path / "tex" / "Bram_diffuseColor.1002.png").unlink()
    (tmp_path / "tex" / "Dov_normal.1002.png").unlink()
    r = run_cli("synth", "--target", SCULPT, "--training", *training, "--output", str(tmp_path / "New.usdc"), "--plan", "--json")
    assert r.returncode == 0, r.stderr
    notes = json.loads(r.stdout)["notes"]
    assert "Face diffuseColor: UDIM tiles missing for some characters (Bram lacks 1002); those tiles are composed from the others" in notes
    assert "Face normal: UDIM tiles missing for some characters (Dov lacks 1002); those tiles are composed from the others" in notes


def test_texture_resolution_caps_larger_maps_leaves_smaller_ones_and_the_plan_gives_each_size(tmp_path):
    training = characters(tmp_path)  # 64 x 64 maps
    for cap, side in (("32", 32), ("128", 64)):  # a cap, not a size: a 64 map is never made 128
        out = tmp_path / f"r{cap}.usdc"
        args = ("synth", "--target", SCULPT, "--training", *training, "--output", str(out), "--texture-resolution", cap)
        plan = json.loads(run_cli(*args, "--plan", "--json").stdout)
        assert {t["map"]: t["sizes"] for t in plan["textures"]} == {
            m: {"1001": [side, side]} for m in ("diffuseColor", "normal", "roughness")
        }
        assert not any("composed at" in n for n in plan["notes"])  # (asked for: no news)
        assert run_cli(*args, "--quiet").returncode == 0
        assert oiio.image_header(str(tmp_path / f"r{cap}_textures" / "Face_diffuse.png"))[:2] == (side, side)


def test_a_preview_of_a_character_whose_float_diffuse_map_has_nan_texels_notes_it_without_numpy_warnings(tmp_path):
    training = characters(tmp_path)
    px, names = oiio.read_image(str(tmp_path / "tex" / "Bram_diffuseColor.png"))
    px[10:20, 10:20] = np.nan
    oiio.write_image(str(tmp_path / "tex" / "Bram_diffuseColor.exr"), px, names, bits="half")
    bram = tmp_path / "Bram.usda"
    bram.write_text(bram.read_text().replace("Bram_diffuseColor.png", "Bram_diffuseColor.exr"))
    r = run_cli("preview", training[1], "--out", str(tmp_path / "pv"))
    assert r.returncode == 0, r.stderr
    assert "its diffuse texture is not shown" in r.stderr and "not finite (NaN or inf)" in r.stderr
    assert "RuntimeWarning" not in r.stderr and "invalid value" not in r.stderr, r.stderr


def test_the_plans_texture_count_is_of_the_maps_as_composed_capped_and_never_enlarged():
    from blendsynth.stage.materials import TextureMap
    from blendsynth.images.textures import MAX_RESOLUTION, MeshMaps, texture_cost

    def maps(side):
        tex = TextureMap(
            input="diffuseColor",
            file=f"/x/{side}.png",
            tiles=(),
            output="rgb",
            varname="st",
            scale=None,
            bias=None,
            colour_space="auto",
            where="/Looks/Skin/tex",
        )
        return [MeshMaps(0, "Face", None, {"diffuseColor": [(0, tex), (1, tex)]})]

    def header(path):
        side = int(os.path.basename(path).split(".")[0])
        return side, side, 3

    # a 16384^2 map is composed at MAX_RESOLUTION (8192): its blend is counted at that size, its reading
    # at the file's, for each of the two characters
    assert texture_cost(maps(16384), header, 2).blend == 2 * MAX_RESOLUTION**2
    assert texture_cost(maps(16384), header, 2).read == 2 * 16384**2
    assert texture_cost(maps(16384), header, 2, resolution=1024).blend == 2 * 1024**2  # --texture-resolution caps it
    assert texture_cost(maps(256), header, 2, resolution=1024).blend == 2 * 256**2  # and never enlarges one
    assert texture_cost(maps(256), header, 2, resolution=1024).peak < texture_cost(maps(2048), header, 2, resolution=1024).peak
    # a file resampled to a much smaller map is read in chunks: its memory is bounded, not the file's size
    assert texture_cost(maps(16384), header, 2, resolution=1024).peak < 0.5e9
