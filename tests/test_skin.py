"""The skin textures' blend (images/skin.py): exact references and invariants."""

from __future__ import annotations

import numpy as np
import pytest

from blendsynth.images import skin


def _maps(k, h, w, c=3, seed=0):
    rng = np.random.default_rng(seed)
    return [rng.random((h, w, c)).astype(np.float32) for _ in range(k)]


def _normal_maps(k, h, w, seed=0):
    """k random tangent-space normal maps, encoded as (n + 1) / 2."""
    rng = np.random.default_rng(seed)
    maps = []
    for _ in range(k):
        v = np.dstack([rng.normal(0, 0.4, (h, w)), rng.normal(0, 0.4, (h, w)), np.ones((h, w))])
        maps.append((v / np.linalg.norm(v, axis=2, keepdims=True) * 0.5 + 0.5).astype(np.float32))
    return maps


def _weights(h, w):
    yy, xx = np.mgrid[0:h, 0:w] / max(h, w)
    wts = np.stack([np.sin(6 * xx) + 1.2, np.cos(5 * yy) + 1.2, (xx > 0.5) * 2.0 + 0.1], axis=2).astype(np.float32)
    return wts / wts.sum(axis=2, keepdims=True)


@pytest.mark.kernels
def test_the_pyramid_collapses_back_to_the_image_exactly_at_any_size():
    for h, w in ((64, 64), (61, 37), (5, 300)):
        img = _maps(1, h, w)[0]
        pyr = skin.laplacian_pyramid(img, skin._levels_for((h, w), 5))
        assert np.abs(skin.collapse(pyr) - img).max() < 1e-6


@pytest.mark.kernels
def test_one_character_everywhere_gives_its_map_and_equal_maps_give_that_map():
    maps = _maps(3, 96, 80)
    covered = np.ones((96, 80), bool)
    covered[:, :10] = False  # a gutter: its weights pushed in from the covered texels
    one = np.zeros((96, 80, 3), np.float32)
    one[..., 1] = 1.0
    assert np.abs(skin.multiband_blend(maps, one, covered) - maps[1]).max() < 1e-6
    same = [maps[0]] * 3
    assert np.abs(skin.multiband_blend(same, _weights(96, 80), covered) - maps[0]).max() < 1e-5


@pytest.mark.kernels
def test_the_weights_are_convex_at_every_level_even_in_gutters_no_texel_reaches():
    w = _weights(128, 128)
    covered = np.zeros((128, 128), bool)
    covered[40:60, 40:60] = True
    for level in skin.weight_pyramid(w, covered, 5):
        assert level.min() >= 0.0 and np.abs(level.sum(axis=2) - 1.0).max() < 1e-5


@pytest.mark.kernels
def test_constant_weights_make_the_multiband_blend_the_per_texel_mix():
    maps = _maps(3, 64, 64)
    w = np.broadcast_to(np.array([0.2, 0.5, 0.3], np.float32), (64, 64, 3)).copy()
    covered = np.ones((64, 64), bool)
    assert np.abs(skin.multiband_blend(maps, w, covered) - skin.per_texel_mix(maps, w, covered)).max() < 1e-5


class _Rows:
    """Weights of a whole map, served band by band as TexelWeights serves them (with its fallback)."""

    def __init__(self, w, covered):
        self.w, self.covered = w, covered
        self.fallback = w[covered].mean(axis=0)

    def rows(self, width, height, y0, y1, factor=1):
        assert factor == 1  # whole-map weights: rasterized at the map's own resolution
        return self.w[y0:y1], self.covered[y0:y1]


@pytest.mark.kernels
@pytest.mark.parametrize("levels, band_rows", [(3, 64), (4, 128), (None, 256)])
def test_a_map_blended_in_bands_is_the_whole_maps_blend_bit_for_bit(levels, band_rows):
    h, w = 700, 96
    maps, wts = _maps(3, h, w), _weights(h, w)
    covered = np.ones((h, w), bool)
    covered[:, :12] = False
    whole = skin.blend_with(
        maps, skin.weight_pyramid(wts, covered, skin.levels_for(h, w) if levels is None else levels, wts[covered].mean(axis=0))
    )
    out = np.full_like(whole, np.nan)
    seen = []

    def write(y0, y1, px):
        seen.append((y0, y1))
        out[y0:y1] = px

    skin.blend_in_bands(
        [skin.MapJob("colour", lambda k, y0, y1: maps[k][y0:y1], write)], _Rows(wts, covered), w, h, levels=levels, band_rows=band_rows
    )
    assert seen[0][0] == 0 and seen[-1][1] == h and all(a[1] == b[0] for a, b in zip(seen, seen[1:]))
    assert np.array_equal(out, whole)


class _CoarseRows:
    """Weights rasterized ``factor`` times coarser than the map, served band by band from one raster."""

    def __init__(self, w, covered, factor):
        self.w, self.covered, self.factor = w, covered, factor
        self.fallback = w[covered].mean(axis=0)

    def rows(self, width, height, y0, y1, factor=1):
        assert factor == self.factor and y0 % factor == 0
        return self.w[y0 // factor : -(-y1 // factor)], self.covered[y0 // factor : -(-y1 // factor)]


@pytest.mark.kernels
def test_a_large_map_whose_finest_weights_are_expanded_is_blended_in_bands_as_whole_on_any_threads():
    h, w = 2304, 40  # taller than WEIGHT_RASTER: its weights are rasterized 4 times coarser
    lv = skin.levels_for(h, w)
    factor = skin.weight_factor(h, w, lv)
    assert factor == 4
    coarse = _weights(-(-h // factor), -(-w // factor))
    covered = np.ones(coarse.shape[:2], bool)
    covered[:, :2] = False
    maps = _maps(3, h, w, seed=4)
    rows = _CoarseRows(coarse, covered, factor)
    wp = skin.band_weight_pyramid(coarse, covered, (h, w), lv, factor, rows.fallback)
    assert wp.first == 2 and len(wp.kept) == lv - 1  # the two finest levels are never made for all characters
    columns = [wp.columns(k) for k in range(3)]
    for level in range(wp.n_levels):
        col = [c[level] for c in columns]
        assert col[0].shape[:2] == wp.shapes[level] and min(c.min() for c in col) >= 0.0
        assert np.abs(sum(col) - 1.0).max() < 1e-5  # convex at every level
    whole = skin.blend_with(maps, wp)
    for threads in (1, 2):
        out = np.full_like(whole, np.nan)

        def write(y0, y1, px, out=out):
            out[y0:y1] = px

        skin.blend_in_bands([skin.MapJob("colour", lambda k, y0, y1: maps[k][y0:y1], write)], rows, w, h, band_rows=512, threads=threads)
        assert np.array_equal(out, whole), threads


@pytest.mark.kernels
def test_a_normal_map_job_changes_the_rows_it_reads_only_when_they_are_its_own():
    maps = _normal_maps(3, 96, 64, seed=2)
    before = [m.copy() for m in maps]
    covered = np.ones((96, 64), bool)
    outs = {}
    for fresh in (False, True):
        out = np.zeros_like(maps[0])

        def write(y0, y1, px, out=out):
            out[y0:y1] = px

        def read(k, y0, y1, fresh=fresh):
            return maps[k][y0:y1].copy() if fresh else maps[k][y0:y1]  # a view of the caller's maps unless fresh

        skin.blend_in_bands([skin.MapJob("normal", read, write, fresh=fresh)], _Rows(_weights(96, 64), covered), 64, 96, threads=2)
        outs[fresh] = out
        assert all(np.array_equal(a, b) for a, b in zip(maps, before))
    assert np.array_equal(outs[False], outs[True])


@pytest.mark.kernels
def test_normal_maps_are_blended_as_normals_and_come_out_unit_length():
    maps = _normal_maps(3, 64, 64, seed=1)
    out = skin.multiband_blend(maps, _weights(64, 64), np.ones((64, 64), bool), "normal")
    assert np.abs(np.linalg.norm(out * 2 - 1, axis=2) - 1).max() < 1e-5
    # two opposite tilts mixed half and half: straight up, not a shortened vector
    a = np.zeros((8, 8, 3), np.float32) + [0.5 + 0.3, 0.5, 0.5 + 0.4]
    b = np.zeros((8, 8, 3), np.float32) + [0.5 - 0.3, 0.5, 0.5 + 0.4]
    half = np.full((8, 8, 2), 0.5, np.float32)
    n = skin.multiband_blend([a, b], half, np.ones((8, 8), bool), "normal") * 2 - 1
    assert np.allclose(n, [0, 0, 1], atol=1e-5)


def test_texel_weights_interpolate_the_vertices_weights_inside_each_triangle_and_cover_only_the_layout():
    uv = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
    tris = np.array([[0, 1, 2]])
    pw = np.eye(3)
    w, covered = skin.TexelWeights(uv, tris, pw).rows(64, 64, 0, 64)
    assert covered[63, 0] and not covered[0, 63]  # row 0 is v = 1: the lower-left triangle is covered
    y, x = 40, 10  # texel centre (10.5, 40.5): u = 10.5 / 64, v = 1 - 40.5 / 64
    assert np.allclose(w[y, x], [1 - 10.5 / 64 - (1 - 40.5 / 64), 10.5 / 64, 1 - 40.5 / 64], atol=1e-6)
    coarse, cc = skin.TexelWeights(uv, tris, pw).rows(64, 64, 0, 64, factor=4)
    assert coarse.shape == (16, 16, 3) and cc.shape == (16, 16)
    # coarse texel (10, 2) stands for rows 40-43 and columns 8-11: the weights at their centre (10, 42)
    assert np.allclose(coarse[10, 2], [1 - 10 / 64 - (1 - 42 / 64), 10 / 64, 1 - 42 / 64], atol=1e-6)


@pytest.mark.parametrize(
    "name, fmt, tol",
    [("a.png", "uint8", 0.5 / 255), ("b.png", "uint16", 0.5 / 65535), ("c.exr", "half", 1e-3), ("d.tif", "uint16", 0.5 / 65535)],
)
def test_maps_are_written_and_read_band_by_band_in_their_format(tmp_path, name, fmt, tol):
    from blendsynth.images import oiio

    img = _maps(1, 300, 40, 3, seed=3)[0]
    path = str(tmp_path / name)
    out = oiio.RowWriter(path, 40, 300, 3, fmt, ["R", "G", "B"])
    for y0 in range(0, 300, 128):
        out.write(y0, min(300, y0 + 128), img[y0 : y0 + 128])
    out.close()
    rows = oiio.ImageRows(path, keep=96)
    assert (rows.width, rows.height, rows.channels, rows.format) == (40, 300, 3, fmt)
    for y0, y1 in ((0, 150), (60, 220), (200, 300), (100, 140)):  # overlapping bands going down, then one behind
        assert np.abs(rows.rows(y0, y1) - img[y0:y1]).max() <= tol
    rows.close()
    with pytest.raises(ValueError, match="in order"):
        w = oiio.RowWriter(str(tmp_path / ("x" + name)), 40, 300, 3, fmt)
        w.write(128, 256, img[128:256])


def test_the_compiled_pyramid_filters_give_the_numpy_paths_bits():
    from blendsynth.geometry import kernels

    if kernels.get("_pyramid_kernel") is None:
        if kernels.compiler_available() and kernels.ENABLED:
            raise AssertionError("blendsynth.images._pyramid_kernel was not built: run the README's set-up")
        pytest.skip("no compiled kernel here (no C compiler, or BLENDSYNTH_KERNELS=0)")
    rng = np.random.default_rng(5)
    # rows of 1 to 6 texels too: the compiled rows' edges and their interior meet there
    shapes = ((37, 29, 3), (8, 5, 1), (64, 64, 8), (3, 90), (4, 1, 3), (5, 2, 2), (6, 3, 3), (7, 4, 1), (3, 5, 3), (2, 6, 4))
    for shape in shapes:
        x = rng.random(shape).astype(np.float32) * 3 - 1
        for axis in (0, 1):
            compiled = skin._reduce_axis(x, axis)
            ups = {n: skin._expand_axis(x, axis, n) for n in (2 * x.shape[axis] - 1, 2 * x.shape[axis], max(1, x.shape[axis] - 1))}
            kernels.ENABLED = False
            try:
                assert np.array_equal(compiled, skin._reduce_axis(x, axis)), (shape, axis)
                for n, up in ups.items():
                    assert np.array_equal(up, skin._expand_axis(x, axis, n)), (shape, axis, n)
            finally:
                kernels.ENABLED = True
