"""Rasterizer, UV maps, masks and previews."""

import os

from pathlib import Path

import numpy as np
import pytest

import procedural
from blendsynth import SynthOptions, compose
from blendsynth.errors import InputError, OutputError
from blendsynth.geometry.topology import Topology
from blendsynth.images import oiio
from blendsynth.images.maps import UVLayout, allowances_from_mask, bake, sample_bilinear
from blendsynth.images.preview import PreviewData, write_previews
from blendsynth.images.raster import fan_triangles, rasterize
from blendsynth.images.render import Framing, render

from usd_helpers import SAMPLES, run_cli


def test_rasterizer_covers_exactly_the_pixel_centres_inside_a_hand_computed_triangle():
    f = rasterize(np.array([[0, 0], [4, 0], [0, 4.0]]), np.array([[0, 1, 2]]), 5, 5)
    i, j = np.meshgrid(np.arange(5), np.arange(5))
    assert np.array_equal(f.covered, (i + 0.5) + (j + 0.5) <= 4)
    # barycentrics reproduce the pixel centre
    pts = np.array([[0, 0], [4, 0], [0, 4.0]])
    centre = np.einsum("hwk,kc->hwc", f.bary, pts)
    assert np.allclose(centre[f.covered], np.stack([i + 0.5, j + 0.5], -1)[f.covered])


def test_two_triangles_of_a_quad_interpolate_a_linear_function_exactly_and_cover_once():
    xy = np.array([[1.0, 1.0], [9.0, 1.0], [9.0, 7.0], [1.0, 7.0]])
    tris = np.array([[0, 1, 2], [0, 2, 3]])
    vals = xy[:, 0] + 2 * xy[:, 1]
    f = rasterize(xy, tris, 10, 8)
    i, j = np.meshgrid(np.arange(10) + 0.5, np.arange(8) + 0.5)
    inside = (i > 1) & (i < 9) & (j > 1) & (j < 7)
    assert np.array_equal(f.covered, inside)
    img = f.interpolate(tris, vals)[..., 0]
    assert np.allclose(img[inside], (i + 2 * j)[inside])


def test_nearer_triangle_wins_the_depth_test():
    xy = np.array([[0, 0], [8, 0], [0, 8], [0, 0], [8, 0], [0, 8.0]])
    tris = np.array([[0, 1, 2], [3, 4, 5]])
    depth = np.array([5, 5, 5, 1, 1, 1.0])
    f = rasterize(xy, tris, 8, 8, depth)
    assert set(np.unique(f.triangle[f.covered])) == {1}


def test_exr_channels_round_trip_by_name(tmp_path):
    px = np.random.default_rng(0).random((6, 5, 4)).astype(np.float32)
    names = ["Zed", "Ada", "dominant", "A"]
    oiio.write_image(str(tmp_path / "m.exr"), px, names)
    back, chans = oiio.read_image(str(tmp_path / "m.exr"))
    assert sorted(chans) == sorted(names)
    for j, n in enumerate(names):
        assert np.allclose(back[..., chans.index(n)], px[..., j])


def test_writing_into_a_missing_folder_is_a_clear_error(tmp_path):
    with pytest.raises(OutputError, match="does not exist or is not writable"):
        oiio.write_image(str(tmp_path / "no" / "x.png"), np.zeros((2, 2, 3)), bits="uint8")


def seam_layout():
    """Two quads sharing an edge, whose faceVarying UVs are two separate islands."""
    topo = Topology.from_faces([4, 4], [0, 1, 4, 3, 1, 2, 5, 4], 6)
    uv = np.array([[0.05, 0.05], [0.45, 0.05], [0.45, 0.95], [0.05, 0.95], [0.55, 0.05], [0.95, 0.05], [0.95, 0.95], [0.55, 0.95]])
    corner_tris, _ = fan_triangles(topo.face_counts)
    return topo, UVLayout(uv, corner_tris, topo.face_indices)


def test_baked_maps_interpolate_inside_faces_and_leave_gaps_transparent():
    topo, layout = seam_layout()
    w = np.zeros((6, 2))
    w[[0, 1, 3, 4], 0] = 1  # left face on character 0 ...
    w[[2, 5], 1] = 1  # ... right edge on character 1
    residual = np.arange(6, dtype=float)
    exr, names, dom, res = bake(layout, w, residual, ["Ada", "A"], 64)
    assert names == ["Ada", "char_A", "dominant", "residual", "A"]
    alpha = exr[..., 4]
    assert alpha[:, 30:34].max() == 0  # the gap between the islands: transparent
    assert dom[..., 3][:, 30:34].max() == 0 and exr[..., :4][:, 30:34].max() == 0
    left = exr[32, 5:28, 0]
    assert np.allclose(left, 1)  # vertices 0,1,3,4 all weigh Ada fully on the left face
    right = exr[32, 36:60, 1]
    assert np.all(np.diff(right) > 0)  # interpolates from vertex 1/4 (0) to 2/5 (1)


def test_preview_images_have_the_right_size_and_cover_the_projected_mesh(tmp_path):
    # a flat square facing the camera: its image covers (fraction of the frame)^2
    topo = Topology.from_faces([4], [0, 1, 2, 3], 4)
    pts = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0.0]])
    tris = np.array([[0, 1, 2], [0, 2, 3]])
    framing = Framing.fit([pts], 100, margin=0.1)
    img = render(pts, topo, tris, np.array([1.0, 0.5, 0.2]), framing)
    assert img.shape == (100, 100, 4)
    assert img[..., 3].mean() == pytest.approx(0.8**2, abs=0.02)
    layout = procedural.face_layout(20, 20, eyeballs=True, sphere_res=6)
    params = procedural.random_params(3, seed=2)
    chars, exprs = procedural.character_family(layout, params)
    corner_tris, _ = fan_triangles(layout.topology.face_counts)
    comp = compose(chars, chars.neutrals[1], SynthOptions(set_size=2))
    data = PreviewData(
        layout.topology,
        layout.topology.face_indices[corner_tris],
        chars.neutrals[1],
        characters=list(chars.names),
        weights=comp.weights,
        residual=comp.residual,
        sculpt=chars.neutrals[1],
        training=dict(zip(chars.names, chars.neutrals)),
        expressions={e.name: e.offsets["char1"] for e in exprs},
    )
    files, notes = write_previews(data, str(tmp_path), size=64)
    assert [os.path.basename(f) for f in files] == ["contact_sheet.png", "composition.png", "expressions.png", "residual.png"]
    sheet, _ = oiio.read_image(files[0])
    assert sheet.shape[1] == 64 * 5 and sheet.shape[0] == 24 + 2 * (64 + 24)
    exprs_img, _ = oiio.read_image(files[2])
    assert exprs_img.shape[1] % 64 == 0


@pytest.mark.kernels
def test_a_mask_forcing_one_character_in_a_region_is_obeyed_there(tmp_path):
    layout = procedural.face_layout(30, 30, eyeballs=False)
    params = procedural.random_params(4, seed=9)
    chars, _ = procedural.character_family(layout, params)
    target = chars.neutrals[0] * 0.5 + chars.neutrals[1] * 0.5
    uv = (layout.uv + 1) / 2
    # paint "left half must come from char3" as a greyscale mask
    size = 64
    mask = np.zeros((size, size, 1), np.float32)
    mask[:, : size // 2] = 1.0
    oiio.write_image(str(tmp_path / "mask.png"), mask, ["Y"], bits="uint8")
    allowed = allowances_from_mask(str(tmp_path / "mask.png"), list(chars.names), uv, region_character="char3")
    free = compose(chars, target)
    forced = compose(chars, target, allowed=allowed)
    inside = uv[:, 0] < 0.4
    outside = uv[:, 0] > 0.6
    assert free.weights[inside, 3].mean() < 0.2
    assert np.all(forced.weights[inside, 3] > 0.99)
    assert np.allclose(forced.weights[outside], free.weights[outside], atol=0.05)


@pytest.mark.kernels
def test_a_per_character_mask_with_channel_names(tmp_path):
    layout = procedural.face_layout(20, 20, eyeballs=False)
    chars, _ = procedural.character_family(layout, procedural.random_params(3, seed=4))
    uv = (layout.uv + 1) / 2
    px = np.ones((32, 32, 2), np.float32)
    px[:, :16, 0] = 0.0  # char0 forbidden on the left
    oiio.write_image(str(tmp_path / "m.exr"), px, ["char0", "other"])
    allowed = allowances_from_mask(str(tmp_path / "m.exr"), list(chars.names), uv)
    comp = compose(chars, chars.neutrals[0], allowed=allowed)
    assert comp.weights[uv[:, 0] < 0.4, 0].max() < 1e-3
    assert comp.weights[uv[:, 0] > 0.6, 0].min() > 0.99


def test_bad_masks_are_refused_with_a_clear_message(tmp_path):
    uv = np.full((10, 2), 0.5)
    oiio.write_image(str(tmp_path / "wide.png"), np.zeros((32, 64, 1)), ["Y"], bits="uint8")
    with pytest.raises(InputError, match="must be square and at least 16 pixels.*64x32"):
        allowances_from_mask(str(tmp_path / "wide.png"), ["a", "b"], uv, region_character="a")
    oiio.write_image(str(tmp_path / "rgb.exr"), np.zeros((32, 32, 3)), ["R", "G", "B"])
    with pytest.raises(InputError, match="no channel is named after a training character \\(channels: .*R.*; characters: a, b\\)"):
        allowances_from_mask(str(tmp_path / "rgb.exr"), ["a", "b"], uv)
    with pytest.raises(InputError, match="--region-character 'zed' is not a training character"):
        allowances_from_mask(str(tmp_path / "rgb.exr"), ["a", "b"], uv, region_character="zed")
    with pytest.raises(InputError, match="no such file"):
        allowances_from_mask(str(tmp_path / "none.png"), ["a", "b"], uv, region_character="a")


def test_sample_bilinear_reads_texel_centres_exactly():
    img = np.arange(16, dtype=float).reshape(4, 4, 1)
    uv = np.array([[0.125, 0.875], [0.625, 0.375]])  # texel (0,0) and (2,2) centres (v up)
    assert np.allclose(sample_bilinear(img, uv)[:, 0], [0, 10])


# --- through the command line ---------------------------------------------------------------

TRAINING = [os.path.join(SAMPLES, f"{n}.usdc") for n in ("Ada", "Bram", "Cleo")]
SCULPT = os.path.join(SAMPLES, "sculpt.usdc")


@pytest.mark.slow
def test_synth_with_bake_and_preview_writes_maps_and_sheets(tmp_path):
    maps, prev = tmp_path / "maps", tmp_path / "prev"
    maps.mkdir()
    prev.mkdir()
    res = run_cli(
        "synth",
        "--target",
        SCULPT,
        "--training",
        *TRAINING,
        "--output",
        str(tmp_path / "new.usdc"),
        "--bake",
        str(maps),
        "--resolution",
        "128",
        "--preview",
        str(prev),
        "--quiet",
    )
    assert res.returncode == 0, res.stderr
    assert sorted(os.listdir(maps)) == ["Face_dominant.png", "Face_maps.exr", "Face_residual.png"]
    px, chans = oiio.read_image(str(maps / "Face_maps.exr"))
    assert px.shape[:2] == (128, 128)
    w = np.stack([px[..., chans.index(c)] for c in ("Ada", "Bram", "Cleo")], -1)
    a = px[..., chans.index("A")]
    assert np.allclose(w.sum(-1)[a > 0], 1, atol=1e-4) and np.all(w[a == 0] == 0)
    assert sorted(os.listdir(prev)) == ["composition.png", "contact_sheet.png", "expressions.png", "residual.png"]


@pytest.mark.slow
def test_bake_of_a_mesh_without_uvs_fails_and_writes_nothing(tmp_path):
    # the procedural helper characters have UVs on the face only, not on the eyes
    from usd_helpers import write_character

    layout = procedural.face_layout(10, 10, eyeballs=True, sphere_res=4)
    chars, exprs = procedural.character_family(layout, procedural.random_params(2, seed=1))
    paths = [write_character(str(tmp_path / f"{n}.usda"), n, layout, chars.neutrals[k], exprs) for k, n in enumerate(chars.names)]
    out = tmp_path / "maps"
    out.mkdir()
    res = run_cli(
        "synth",
        "--target",
        paths[0],
        "--training",
        *paths,
        "--output",
        str(tmp_path / "o.usdc"),
        "--set-size",
        "1",
        "--bake",
        str(out),
        "--quiet",
    )
    assert res.returncode == 1
    assert "Geo/Eyes: the Mesh has no primvars:st; baking maps needs UVs" in res.stderr
    assert not (tmp_path / "o.usdc").exists() and os.listdir(out) == []


@pytest.mark.slow
def test_missing_picture_folders_are_created_and_a_file_in_their_place_is_refused(tmp_path):
    out = tmp_path / "o.usdc"
    res = run_cli(
        "synth",
        "--target",
        SCULPT,
        "--training",
        *TRAINING,
        "--output",
        str(out),
        "--bake",
        str(tmp_path / "new" / "maps"),
        "--preview",
        str(tmp_path / "new" / "sheets"),
        "--resolution",
        "64",
        "--quiet",
    )
    assert res.returncode == 0, res.stderr
    assert os.listdir(tmp_path / "new" / "maps") and os.listdir(tmp_path / "new" / "sheets")
    assert run_cli("bake", str(out), "--out", str(tmp_path / "b" / "c"), "--resolution", "64", "--quiet").returncode == 0
    assert os.listdir(tmp_path / "b" / "c")
    assert run_cli("preview", str(out), "--out", str(tmp_path / "p" / "q"), "--size", "32", "--quiet").returncode == 0
    assert os.listdir(tmp_path / "p" / "q")
    (tmp_path / "afile").write_text("x")
    res = run_cli("bake", str(out), "--out", str(tmp_path / "afile"), "--quiet")
    assert res.returncode == 1 and "the --out folder is a file; choose a folder" in res.stderr
    res = run_cli(
        "synth",
        "--target",
        SCULPT,
        "--training",
        *TRAINING,
        "--output",
        str(tmp_path / "x.usdc"),
        "--bake",
        str(tmp_path / "afile" / "sub"),
        "--quiet",
    )
    assert res.returncode == 1 and "cannot create the --bake folder" in res.stderr and not (tmp_path / "x.usdc").exists()


@pytest.mark.slow
def test_a_failed_job_creates_no_picture_folder(tmp_path):
    res = run_cli(
        "synth",
        "--target",
        SCULPT,
        "--training",
        *TRAINING,
        "--output",
        str(tmp_path / "o.usdc"),
        "--expressions",
        "sneeze",
        "--bake",
        str(tmp_path / "maps"),
        "--quiet",
    )
    assert res.returncode == 1 and not (tmp_path / "maps").exists()


@pytest.mark.slow
def test_bake_of_a_stage_that_is_not_a_result_is_refused(tmp_path):
    res = run_cli("bake", TRAINING[0], "--out", str(tmp_path), "--quiet")
    assert res.returncode == 1 and "not a blendsynth result (no BlendsynthResultAPI)" in res.stderr


def test_a_mask_with_nan_pixels_is_refused_for_regions_and_locks(tmp_path):
    from blendsynth.images.maps import locked_from_mask

    uv = np.full((10, 2), 0.5)
    px = np.ones((32, 32, 1), np.float32)
    px[3, 5] = np.nan
    oiio.write_image(str(tmp_path / "nan.exr"), px, ["Y"])
    for read in (lambda p: allowances_from_mask(p, ["a", "b"], uv, region_character="a"), lambda p: locked_from_mask(p, uv)):
        with pytest.raises(InputError, match=r"has 1 pixels that are not finite \(NaN or inf; first at x=5, y=3\)"):
            read(str(tmp_path / "nan.exr"))


@pytest.mark.slow
def test_a_fifo_as_a_mask_is_refused_at_once(tmp_path):
    fifo = tmp_path / "mask.png"
    os.mkfifo(fifo)
    res = run_cli(
        "synth",
        "--target",
        SCULPT,
        "--training",
        *TRAINING,
        "--output",
        str(tmp_path / "o.usdc"),
        "--region-mask",
        str(fifo),
        "--region-character",
        "Ada",
        "--quiet",
    )
    assert res.returncode == 1 and res.stderr.strip().splitlines() == [
        f"blendsynth: error: {fifo} (--region-mask): is a FIFO, not a file; name an image file"
    ]


@pytest.mark.slow
def test_a_huge_mask_is_refused_from_its_header_and_counted_by_max_memory(tmp_path):
    from blendsynth.images.maps import MAX_MASK_SIZE

    big = tmp_path / "big.png"
    oiio.write_image(str(big), np.zeros((MAX_MASK_SIZE * 2, MAX_MASK_SIZE * 2, 1), np.float32), ["Y"], bits="uint8")
    res = run_cli(
        "synth",
        "--target",
        SCULPT,
        "--training",
        *TRAINING,
        "--output",
        str(tmp_path / "o.usdc"),
        "--region-mask",
        str(big),
        "--region-character",
        "Ada",
        "--quiet",
    )
    assert res.returncode == 1 and f"larger than the {MAX_MASK_SIZE}x{MAX_MASK_SIZE} blendsynth reads" in res.stderr
    assert res.stderr.count("\n") == 1
    mask = tmp_path / "m.png"
    oiio.write_image(str(mask), np.zeros((4096, 4096, 1), np.float32), ["Y"], bits="uint8")
    res = run_cli(
        "synth",
        "--target",
        SCULPT,
        "--training",
        *TRAINING,
        "--output",
        str(tmp_path / "o.usdc"),
        "--region-mask",
        str(mask),
        "--region-character",
        "Ada",
        "--max-memory",
        "300M",
        "--quiet",
    )
    assert res.returncode == 1 and "MB of masks), more than the 300 MB allowed" in res.stderr, res.stderr
    assert not (tmp_path / "o.usdc").exists()


def test_the_heat_ramp_runs_through_its_three_stops_and_clips():
    from blendsynth.palette import heat

    stops = np.array([[0.05, 0.03, 0.30], [0.13, 0.57, 0.55], [0.99, 0.91, 0.14]])
    got = heat(np.array([0.0, 0.25, 0.5, 0.75, 1.0, -3.0, 7.0]), 1.0)
    want = [stops[0], (stops[0] + stops[1]) / 2, stops[1], (stops[1] + stops[2]) / 2, stops[2], stops[0], stops[2]]
    assert np.allclose(got, want, atol=1e-15)
    assert np.allclose(heat(np.array([2.0, 4.0])), [stops[1], stops[2]])  # vmax: the largest value
    assert heat(np.zeros(0)).shape == (0, 3)


def test_a_finite_texel_beyond_what_a_map_holds_is_refused_as_nan_is_and_half_floats_largest_is_not(tmp_path):
    exr = str(tmp_path / "m.exr")
    px = np.full((8, 6, 3), 0.5, np.float32)
    px[2, 1, 0] = oiio.MAX_TEXEL  # (half-float's largest: in range)
    oiio.write_image(exr, px, ["R", "G", "B"])
    assert oiio.first_non_finite(exr) is None
    for value in (7e4, -3e38):
        px[5, 4, 2] = value
        oiio.write_image(exr, px, ["R", "G", "B"])
        bad = oiio.first_non_finite(exr)
        assert (bad.x, bad.y) == (4, 5) and "not finite or beyond +-65504" in str(bad)


def test_a_writer_refuses_a_band_that_is_not_finite_before_encoding_it(tmp_path):
    for ext, fmt in ((".png", "uint8"), (".exr", "float")):  # (8 bits would take NaN as 0 without a word)
        path = str(tmp_path / f"m{ext}")
        w = oiio.RowWriter(path, 6, 8, 3, fmt)
        w.write(0, 4, np.full((4, 6, 3), 0.5, np.float32))
        band = np.full((4, 6, 3), 0.5, np.float32)
        band[1, 2, 0] = np.nan
        with pytest.raises(oiio.NonFiniteBand, match=r"rows 4-8 came out not finite") as e:
            w.write(4, 8, band)
        assert (e.value.y0, e.value.y1) == (4, 8)
        w.close()  # (unfinished: not verified, the caller drops it)


def test_rows_of_a_float_file_are_checked_as_they_are_read_and_an_integer_file_never_is(tmp_path):
    px = np.random.default_rng(0).random((40, 24, 3)).astype(np.float32)
    px[29, 7, 1] = np.nan
    exr, png = str(tmp_path / "m.exr"), str(tmp_path / "m.png")
    oiio.write_image(exr, px, ["R", "G", "B"], bits="half")
    rows = oiio.ImageRows(exr, finite=True)
    assert rows.rows(0, 20).shape == (20, 24, 3)  # the rows above it are fine
    with pytest.raises(
        oiio.NonFiniteTexels, match=r"m.exr: has texels that are not finite or beyond \+-65504 \(the first at x=7, y=29\)"
    ) as e:
        rows.rows(16, 40)
    assert (e.value.x, e.value.y) == (7, 29)
    rows.close()
    assert oiio.first_non_finite(exr).y == 29
    px[29, 7, 1] = np.inf
    oiio.write_image(exr, px, ["R", "G", "B"])
    assert (oiio.first_non_finite(exr).x, oiio.first_non_finite(exr).y) == (7, 29)
    oiio.write_image(png, np.nan_to_num(px, posinf=1.0), ["R", "G", "B"], bits="uint8")
    assert not oiio.ImageRows(png, finite=True).finite and oiio.first_non_finite(png, integer_files=True) is None


def test_a_corrupt_png_is_one_error_line_and_libpng_prints_nothing(tmp_path, capfd):
    png = str(tmp_path / "c.png")
    oiio.write_image(png, np.random.default_rng(1).random((128, 128, 3)), ["R", "G", "B"], bits="uint8")
    data = bytearray(Path(png).read_bytes())
    data[data.index(b"IDAT") + 300] ^= 0xFF
    Path(png).write_bytes(bytes(data))
    capfd.readouterr()
    for read in (lambda: oiio.ImageRows(png).rows(0, 128), lambda: oiio.read_image(png), lambda: oiio.first_non_finite(png, True)):
        with pytest.raises(InputError) as e:
            read()
        assert "\n" not in str(e.value) and str(e.value).startswith(f"{png}: OpenImageIO") and "IDAT" in str(e.value)
    os.write(2, b"not libpng's\n")  # what others write to descriptor 2 is left alone
    assert capfd.readouterr().err == "not libpng's\n"


def test_a_fifo_a_device_or_a_folder_is_named_as_what_it_is():
    from blendsynth.errors import unreadable_file

    assert unreadable_file("/dev/zero", "an image file") == "/dev/zero: is a character device, not a file; name an image file"
    assert unreadable_file(SAMPLES, "a USD file") == f"{SAMPLES}: is a folder, not a file; name a USD file"
    assert unreadable_file(os.path.join(SAMPLES, "nothing.png"), "an image file").endswith("nothing.png: no such file")
    with pytest.raises(InputError, match="is a character device, not a file"):
        oiio.ImageRows("/dev/zero")


def test_maps_are_composed_at_most_the_largest_resolution_and_at_most_the_asked_one():
    from blendsynth.images.textures import MAX_RESOLUTION, composed_size

    assert composed_size([(16384, 16384)]) == (MAX_RESOLUTION, MAX_RESOLUTION)
    assert composed_size([(16384, 8192), (1024, 1024)]) == (MAX_RESOLUTION, MAX_RESOLUTION // 2)  # the largest, aspect kept
    assert composed_size([(4096, 4096)], resolution=1024) == (1024, 1024)
    assert composed_size([(512, 256)], resolution=1024) == (512, 256)  # a cap: never made larger
    assert composed_size([(16384, 16384)], resolution=16384) == (MAX_RESOLUTION, MAX_RESOLUTION)


def test_the_plan_knows_each_maps_size_from_the_headers_and_notes_a_capped_map():
    from blendsynth.stage.materials import TextureMap
    from blendsynth.images.textures import MAX_RESOLUTION, MeshMaps, plan_maps

    def tex(name, tiles=()):
        return TextureMap(
            input="diffuseColor",
            file=f"/maps/{name}",
            tiles=tiles,
            output="rgb",
            varname="st",
            scale=None,
            bias=None,
            colour_space="auto",
            where="/Looks/Tex",
        )

    mm = MeshMaps(0, "Head", None, names=["Ada", "Bram"])
    mm.maps["diffuseColor"] = [(0, tex("ada.<UDIM>.png", (1001, 1002))), (1, tex("bram.<UDIM>.png", (1001,)))]
    headers = {"/maps/ada.1001.png": (16384, 16384, 3), "/maps/ada.1002.png": (2048, 2048, 3), "/maps/bram.1001.png": (4096, 4096, 3)}
    notes = plan_maps([mm], lambda f: headers[f])
    assert mm.sizes == {"diffuseColor": {1001: (MAX_RESOLUTION, MAX_RESOLUTION), 1002: (2048, 2048)}}
    assert notes == [
        f"Head diffuseColor: Ada's map (tile 1001) is 16384x16384; composed at {MAX_RESOLUTION}x{MAX_RESOLUTION}, "
        "the largest blendsynth composes",
        "Head diffuseColor: UDIM tiles missing for some characters (Bram lacks 1002); those tiles are composed from the others",
    ]

    headers["/maps/bram.1001.png"] = (16384, 16384, 3)  # two characters' maps that large: both named
    assert plan_maps([mm], lambda f: headers[f])[0].startswith("Head diffuseColor: Ada's and Bram's maps (tile 1001) are 16384x16384;")


def test_rows_inside_what_a_reader_keeps_are_served_without_reading_the_file_again(tmp_path, monkeypatch):
    # a band's overlap read in chunks (a resampled map): each chunk inside the kept rows is served from
    # them and leaves them as they are, so the next band continues where the file was read to (a PNG
    # read backwards is decoded again from its first row: 16384^2 composed at 8192 took minutes)
    from blendsynth.images import oiio

    px = np.random.default_rng(1).random((300, 40, 3)).astype(np.float32)
    path = str(tmp_path / "m.png")
    oiio.write_image(path, px, ["R", "G", "B"], bits="uint8")
    whole = oiio.ImageRows(path).rows(0, 300)
    reads = []
    reader = oiio.ImageRows(path, keep=120)
    real = reader._read
    monkeypatch.setattr(reader, "_read", lambda a, b: reads.append((a, b)) or real(a, b))
    got = [reader.rows(0, 150)]
    for a in range(50, 150, 25):  # the next band's first rows, in chunks, all inside what is kept
        got.append(reader.rows(a, a + 25))
    got.append(reader.rows(150, 300))
    assert reads == [(0, 150), (150, 300)]
    assert np.array_equal(np.concatenate([got[0], got[-1]]), whole)
    assert all(np.array_equal(g, whole[a : a + 25]) for g, a in zip(got[1:-1], range(50, 150, 25)))


def test_a_pngs_damage_is_found_by_its_chunks_without_decoding_and_other_files_pass(tmp_path):
    px = np.random.default_rng(1).random((48, 40, 3)).astype(np.float32)
    png, exr = str(tmp_path / "m.png"), str(tmp_path / "m.exr")
    oiio.write_image(png, px, ["R", "G", "B"], bits="uint8")
    oiio.write_image(exr, px, ["R", "G", "B"])
    assert oiio.png_damage(png) is None and oiio.png_damage(exr) is None
    data = Path(png).read_bytes()
    cut = str(tmp_path / "cut.png")
    Path(cut).write_bytes(data[: data.index(b"IDAT") + 100])
    assert oiio.png_damage(cut) == "its IDAT chunk is cut short"
    flipped = bytearray(data)
    flipped[data.index(b"IDAT") + 50] ^= 0xFF
    Path(cut).write_bytes(bytes(flipped))
    assert oiio.png_damage(cut) == "its IDAT chunk is cut short or corrupt (CRC)"
    Path(cut).write_bytes(data[:-12])  # (no IEND)
    assert oiio.png_damage(cut) == "it ends before its last chunk (IEND)"
