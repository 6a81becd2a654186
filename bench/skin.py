"""Skin textures against ground truth: the multi-band blend against a per-texel mix.

    python bench/skin.py [--sizes 2048 4096] [--characters 8]

Procedural skins: each of K characters has a base tone, pores (fine noise) and
freckles (coarser blotches) at its own scales and contrasts, and a normal map
and a roughness map made from the same detail. A composition's weights come
from a grid mesh whose vertices carry a patchwork of characters (smooth
random fields, sharpened: transitions a few texels wide, as interpolated
weights are), rasterized through its UV layout as the pipeline does.

The truth is a skin made from the blended *parameters*, each feature changing
over its own size: its tone is the characters' tones mixed by the weights as
seen over the coarsest band's width (``tone_width``; a skin's tone does not change within a
pore's width, so a change of character shows no edge), its pores and its
freckles each character's (at its contrast on its tone) mixed by the weights
as seen at their own sizes.
This is the model of a seamless skin that the multi-band blend realizes; the
benchmark measures how close each method comes to it. Reported, per map size:

- error: RMS against the truth over the texels near a change of mix where the
  characters' tones differ, for the multi-band blend and the per-texel mix;
- seam: the gradient energy there, over the truth's (1.0: no seam added);
- time and peak memory of composing 3 maps (diffuse 8-bit PNG, normal 16-bit
  PNG, roughness half EXR) from K characters' files, read and written in
  bands, as ``blendsynth`` does (in a fresh process each, for its peak RSS):
  the median of ``--repeat`` runs, each beside a run of the I/O alone (the
  files decoded and the three maps encoded, on the same threads), whose
  ratio says how much the blend adds whatever the machine's load.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time

import numpy as np
from scipy import ndimage

import _fixtures  # noqa: F401  (tests/procedural.py as procedural)
from procedural import skin_character as character_maps

from blendsynth.images import skin
from blendsynth.threads import thread_count


def grid_mesh(n: int = 64):
    """A (n+1)^2-vertex grid over the unit UV square, two triangles per cell."""
    ij = np.stack(np.meshgrid(np.arange(n + 1), np.arange(n + 1), indexing="ij"), axis=-1).reshape(-1, 2)
    uv = ij / n
    v = lambda i, j: i * (n + 1) + j  # noqa: E731
    cells = np.array([(i, j) for i in range(n) for j in range(n)])
    a, b, c, d = (
        v(cells[:, 0], cells[:, 1]),
        v(cells[:, 0] + 1, cells[:, 1]),
        v(cells[:, 0] + 1, cells[:, 1] + 1),
        v(cells[:, 0], cells[:, 1] + 1),
    )
    tris = np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])
    return uv, tris


def patchwork_weights(uv: np.ndarray, k: int, seed: int = 0, sharpness: float = 40.0) -> np.ndarray:
    """(m, K) convex weights: a softmax of smooth random fields (patches of each character)."""
    rng = np.random.default_rng(seed)
    fields = np.zeros((len(uv), k))
    for _ in range(5):
        f = rng.normal(size=(2, k)) * 6.0
        fields += np.sin(uv @ f + rng.uniform(0, 6.3, k))
    z = sharpness * (fields - fields.max(axis=1, keepdims=True))
    w = np.exp(z)
    return w / w.sum(axis=1, keepdims=True)


def _mixed(w, sigma):
    """The weights as a feature of size ``sigma`` texels sees them: smoothed over it (a Gaussian,
    by FFT: wide ones on 4096^2 maps are slow as convolutions), convex."""
    if sigma <= 0.5:
        return w
    out = np.empty_like(w)
    for i in range(w.shape[2]):
        # edges padded by reflection (as the blend's filters replicate them), then cropped
        pad = int(min(3 * sigma, w.shape[0] // 2))
        a = np.pad(w[..., i], pad, mode="reflect")
        out[..., i] = np.real(np.fft.ifft2(ndimage.fourier_gaussian(np.fft.fft2(a), sigma)))[pad : pad + w.shape[0], pad : pad + w.shape[1]]
    np.maximum(out, 0.0, out=out)
    return out / out.sum(axis=2, keepdims=True)


def tone_width(levels: int) -> float:
    """The width (a Gaussian's sigma, in texels) over which the blend lets two tones meet: the
    weights reduced ``levels`` times by the 1-4-6-4-1 filter (variance 1 at each level's
    spacing) and expanded back, sigma^2 = 2 (4^levels - 1) / 3. The truth's tones meet over it."""
    return float(np.sqrt(2.0 * (4.0**levels - 1.0) / 3.0))


def truth_and_blends(size: int, k: int, seed: int = 0):
    """The truth: a skin made from the blended parameters, each feature changing over its own
    size: the tone over the coarsest band's width (2**levels texels), pores and freckles over
    theirs, each mixed by the weights as seen at that size. Then the two blends of the maps."""
    uv, tris = grid_mesh()
    pw = patchwork_weights(uv, k, seed)
    tw = skin.TexelWeights(uv, tris, pw)
    w, covered = tw.rows(size, size, 0, size)
    chars = [character_maps(i, size) for i in range(k)]
    diffuse = [c[0] for c in chars]
    lv = skin.levels_for(size, size)
    tones = np.array([c[3] for c in chars])
    tone = _mixed(w, tone_width(lv)) @ tones
    truth = tone.astype(np.float32)
    for f in range(2):  # pores, freckles: each character's own, at its own contrast on its own tone
        for i in range(k):
            scale, pattern = chars[i][4][f]
            truth += (_mixed(w, scale)[..., i] * pattern)[..., None] * tones[i]
    truth = np.clip(truth, 0, 1)
    t = time.perf_counter()
    band = np.zeros_like(diffuse[0])

    def keep(y0, y1, px):
        band[y0:y1] = px

    skin.blend_in_bands([skin.MapJob("colour", lambda k, y0, y1: diffuse[k][y0:y1], keep)], tw, size, size)  # as the job does
    t_band = time.perf_counter() - t
    mix = skin.per_texel_mix(diffuse, w, covered)
    # texels near a change of mix where the characters' tones differ
    sharp = w @ tones
    contrast = np.sqrt(sum(np.square(np.gradient(sharp[..., c])).sum(axis=0) for c in range(3)))
    zone = ndimage.binary_dilation(contrast > 2e-3, iterations=max(2, 1 << (lv - 1)))

    def rms(a):
        return float(np.sqrt(np.mean(np.square(a - truth)[zone])))

    def energy(a):
        gy, gx = np.gradient(a.mean(axis=2))
        return float(np.mean((gx**2 + gy**2)[zone]))

    return (
        {
            "size": size,
            "characters": k,
            "zone_share": float(zone.mean()),
            "error_multiband": rms(band),
            "error_per_texel": rms(mix),
            "error_ratio": rms(band) / rms(mix),
            "seam_multiband": energy(band) / energy(truth),
            "seam_per_texel": energy(mix) / energy(truth),
            "blend_seconds_in_memory": t_band,
        },
        chars,
        (uv, tris, pw),
    )


def write_character_files(folder: str, chars) -> list[dict]:
    from blendsynth.images import oiio

    files = []
    for i, (diffuse, normal, rough, _, _) in enumerate(chars):
        d, n, r = (os.path.join(folder, f"char{i}_{m}") for m in ("diffuse.png", "normal.png", "roughness.exr"))
        oiio.write_image(d, diffuse, ["R", "G", "B"], bits="uint8")
        oiio.write_image(n, normal, ["R", "G", "B"], bits="uint16")
        oiio.write_image(r, rough, ["Y"], bits="half")
        files.append({"diffuse": d, "normal": n, "roughness": r})
    return files


def _peak_rss_mb() -> float:
    """This process's peak RSS: VmHWM (the kernel's ru_maxrss keeps the parent's across fork and exec)."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def compose_files(spec_path: str) -> None:
    """In a fresh process: compose the three maps from the files as ``blendsynth synth`` does
    (``textures.compose_textures``, its threads); print time, peak RSS and the plan's estimate."""
    from blendsynth.images import oiio
    from blendsynth.images.maps import UVLayout
    from blendsynth.stage.materials import TextureMap
    from blendsynth.images.textures import MeshMaps, compose_textures, texture_cost

    with open(spec_path) as f:
        spec = json.load(f)
    mesh = np.load(spec["mesh"])
    layout = UVLayout(mesh["uv"], mesh["tris"], np.arange(len(mesh["uv"])))
    mm = MeshMaps(0, "Face", layout)
    for name, key, output in (("diffuseColor", "diffuse", "rgb"), ("normal", "normal", "rgb"), ("roughness", "roughness", "r")):
        mm.maps[name] = [
            (
                k,
                TextureMap(
                    input=name,
                    file=c[key],
                    tiles=(),
                    output=output,
                    varname="st",
                    scale=None,
                    bias=None,
                    colour_space="raw",
                    where=f"char{k}",
                ),
            )
            for k, c in enumerate(spec["files"])
        ]
    threads = thread_count(None)
    estimate = texture_cost([mm], oiio.image_header, len(spec["files"]), 0, threads).peak
    t = time.perf_counter()
    compose_textures([mm], mesh["weights"], np.array([0]), spec["out"], threads=threads)
    seconds = time.perf_counter() - t
    print(json.dumps({"seconds": seconds, "peak_mb": _peak_rss_mb(), "estimate_mb": estimate / 1e6}))


def io_floor(spec_path: str) -> None:
    """In a fresh process: only the files' I/O of ``compose_files``, on the same threads: every
    character's three files decoded as the job's readers decode them, and three maps the size of
    the first character's encoded as its writers encode them; print the time."""
    from concurrent.futures import ThreadPoolExecutor

    from blendsynth.images import oiio

    with open(spec_path) as f:
        spec = json.load(f)
    files = [c[key] for c in spec["files"] for key in ("diffuse", "normal", "roughness")]

    def read(path):
        r = oiio.ImageRows(path)
        px = r.rows(0, r.height)
        r.close()
        return px, r.format, r.channel_names

    t = time.perf_counter()
    with ThreadPoolExecutor(thread_count(None)) as pool:
        first = list(pool.map(read, files[:3]))
        list(pool.map(lambda p: read(p)[0].shape, files[3:]))  # (each dropped once read)

        def write(i):
            path = os.path.join(spec["out"], "floor_" + os.path.basename(files[i]))
            px, fmt, names = first[i]
            out = oiio.RowWriter(path, px.shape[1], px.shape[0], px.shape[2], fmt, names)
            out.write(0, px.shape[0], px)
            out.close()

        list(pool.map(write, range(3)))
    print(json.dumps({"seconds": time.perf_counter() - t}))


def _fresh(flag: str, spec: str) -> dict:
    r = subprocess.run([sys.executable, __file__, flag, spec], capture_output=True, text=True, check=True)
    return json.loads(r.stdout.strip().splitlines()[-1])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[2048, 4096])
    ap.add_argument("--characters", type=int, default=8)
    ap.add_argument("--repeat", type=int, default=3, help="fresh-process runs of the job (and of its I/O floor, interleaved)")
    ap.add_argument("--compose-files", metavar="SPEC.json", help=argparse.SUPPRESS)
    ap.add_argument("--io-floor", metavar="SPEC.json", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.compose_files:
        compose_files(args.compose_files)
        return 0
    if args.io_floor:
        io_floor(args.io_floor)
        return 0
    rows = []
    for size in args.sizes:
        row, chars, (uv, tris, pw) = truth_and_blends(size, args.characters)
        with tempfile.TemporaryDirectory() as tmp:
            files = write_character_files(tmp, chars)
            del chars
            np.savez(os.path.join(tmp, "mesh.npz"), uv=uv, tris=tris, weights=pw)
            spec = os.path.join(tmp, "spec.json")
            with open(spec, "w") as f:
                json.dump({"mesh": os.path.join(tmp, "mesh.npz"), "size": size, "files": files, "out": tmp}, f)
            runs, floors = [], []
            for _ in range(max(1, args.repeat)):  # interleaved, so that both see the same load
                runs.append(_fresh("--compose-files", spec))
                floors.append(_fresh("--io-floor", spec)["seconds"])
        seconds = sorted(r["seconds"] for r in runs)
        row.update(
            seconds=float(np.median(seconds)),
            seconds_runs=seconds,
            io_floor_seconds=float(np.median(floors)),
            over_io_floor=float(np.median([r["seconds"] / f for r, f in zip(runs, floors)])),
            peak_mb=max(r["peak_mb"] for r in runs),
            estimate_mb=runs[0]["estimate_mb"],
        )
        rows.append(row)
        print(
            f"{size}^2 x {args.characters} characters: error {row['error_multiband']:.4f} multi-band vs "
            f"{row['error_per_texel']:.4f} per-texel mix ({row['error_ratio']:.2f}x) near changes of mix "
            f"({100 * row['zone_share']:.0f}% of texels); seam energy {row['seam_multiband']:.2f}x the truth's "
            f"(per-texel mix {row['seam_per_texel']:.2f}x); 3 maps from files in {row['seconds']:.1f} s "
            f"(median of {len(seconds)}: {', '.join(f'{x:.1f}' for x in seconds)} s; {row['over_io_floor']:.2f}x the "
            f"{row['io_floor_seconds']:.1f} s of only decoding and encoding the files, measured beside each run), "
            f"peak {row['peak_mb']:.0f} MB (the plan counts {row['estimate_mb']:.0f} MB for the textures)",
            flush=True,
        )
    print(json.dumps(rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
